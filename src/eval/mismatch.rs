//! Scores the mismatch suite (`synth::mismatch`): each phantom through the
//! analysis service with the calibration as written, not the rendering truth,
//! and the Markdown tables of PSA/PSD error per perturbation and of the depth
//! error binned by true depth (issue 12).
//!
//! Depth error, at the frame measured: with z the estimate and z* the exact
//! depth on the frame's valid pixels (both finite and positive), the scale is
//! s = median(z*/z) and each pixel's relative error |s z − z*| / z*. Pixels
//! whose wall point lies beyond the stenosis's narrowest section form their
//! own bin; the others fall in 5–10, 10–20 or 20–40 mm of z*. Errors are
//! pooled over cases and the bin's median reported.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use serde_json::Value;

use super::dataset::{DatasetError, read_gt};
use crate::pipeline::camera::Camera;
use crate::pipeline::depth::{DepthError, DepthEstimator, DepthMap};
use crate::pipeline::fov::FovMask;
use crate::pipeline::frame::RgbFrame;
pub use crate::synth::mismatch::TrueDepth;
use crate::workflow::measure::{MeasureContext, MeasureTimings, measure_segmented};
use crate::workflow::{AnalysisError, ProcedureAnalysis, Request, analyze};

#[derive(Debug, thiserror::Error)]
pub enum MismatchError {
    #[error(transparent)]
    Gt(#[from] DatasetError),
    #[error("{path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
    #[error("{path}: {source}")]
    Analysis { path: PathBuf, source: AnalysisError },
}

/// The depth bins, by true depth in mm, and the bin beyond the stenosis.
pub const DEPTH_BINS_MM: [(f64, f64); 3] = [(5.0, 10.0), (10.0, 20.0), (20.0, 40.0)];
pub const BIN_NAMES: [&str; 4] = ["5–10 mm", "10–20 mm", "20–40 mm", "beyond the stenosis"];

/// One case measured.
#[derive(Clone, Debug)]
pub struct CaseResult {
    pub name: String,
    /// The perturbations of the case (`gt.json`'s `photometry.perturbed`).
    pub perturbed: Vec<String>,
    pub healthy: bool,
    pub psa_gt: f64,
    pub psd_gt: f64,
    pub psa: Option<f64>,
    pub psd: Option<f64>,
    /// The reported PSA interval, [low, high].
    pub psa_interval: Option<[f64; 2]>,
    pub keyframe: Option<usize>,
    /// The frame measured (the band's median frame), where it is not the keyframe.
    pub measured_frame: Option<usize>,
    /// Whether the keyframe lies in the ground-truth interval.
    pub keyframe_correct: bool,
    /// Why the case was not measured, if it was not.
    pub note: Option<String>,
    /// Relative depth errors per bin of [`BIN_NAMES`].
    pub depth_errors: [Vec<f32>; 4],
    /// PSA at the frame measured, with the same segmentation and the phantom's
    /// exact depth: the reading's own error, without the depth's.
    pub psa_exact_depth: Option<f64>,
}

impl CaseResult {
    pub fn psa_error(&self) -> Option<f64> {
        self.psa.map(|p| (p - self.psa_gt).abs())
    }
    pub fn psa_exact_depth_error(&self) -> Option<f64> {
        self.psa_exact_depth.map(|p| (p - self.psa_gt).abs())
    }
    pub fn psd_error(&self) -> Option<f64> {
        self.psd.map(|p| (p - self.psd_gt).abs())
    }
    /// Whether the ground truth lies inside the reported interval (`None` unmeasured).
    pub fn covered(&self) -> Option<bool> {
        self.psa_interval.map(|[lo, hi]| lo <= self.psa_gt && self.psa_gt <= hi)
    }
    /// The interval's width, points.
    pub fn width(&self) -> Option<f64> {
        self.psa_interval.map(|[lo, hi]| hi - lo)
    }
}

/// The share of measured cases whose interval holds the ground truth, and the
/// median interval width.
pub fn coverage(cases: &[&CaseResult]) -> (Option<f64>, Option<f64>) {
    let covered: Vec<bool> = cases.iter().filter_map(|c| c.covered()).collect();
    let share = (!covered.is_empty())
        .then(|| covered.iter().filter(|&&c| c).count() as f64 / covered.len() as f64);
    let mut widths: Vec<f32> = cases.iter().filter_map(|c| c.width()).map(|w| w as f32).collect();
    (share, median(&mut widths).map(f64::from))
}

/// The relative depth errors of `est` against `truth`, per bin of [`BIN_NAMES`].
pub fn depth_errors(est: &DepthMap, truth: &TrueDepth) -> [Vec<f32>; 4] {
    let mut bins: [Vec<f32>; 4] = Default::default();
    let pairs: Vec<(f32, f32, bool)> = est
        .z
        .iter()
        .zip(&truth.z_mm)
        .zip(&truth.beyond_stenosis)
        .filter(|((z, t), _)| z.is_finite() && t.is_finite() && **z > 0.0 && **t > 0.0)
        .map(|((z, t), b)| (*z, *t, *b))
        .collect();
    let mut ratios: Vec<f32> = pairs.iter().map(|(z, t, _)| t / z).collect();
    if ratios.is_empty() {
        return bins;
    }
    let mid = ratios.len() / 2;
    let (_, &mut s, _) = ratios.select_nth_unstable_by(mid, f32::total_cmp);
    for (z, t, beyond) in pairs {
        let e = (s * z - t).abs() / t;
        let bin = if beyond {
            Some(3)
        } else {
            DEPTH_BINS_MM.iter().position(|(lo, hi)| f64::from(t) >= *lo && f64::from(t) < *hi)
        };
        if let Some(b) = bin.and_then(|b| bins.get_mut(b)) {
            b.push(e);
        }
    }
    bins
}

/// Analyses the phantom in `dir` as a user would (its `video.mp4` with its
/// `calib.json`) and scores it against `gt.json` and `true_depth(keyframe)`.
///
/// # Errors
/// [`MismatchError`] when `gt.json` is unreadable or the analysis fails; a
/// frame that cannot be measured is a result with a note instead.
pub fn score(
    dir: &Path,
    name: &str,
    true_depth: &dyn Fn(usize) -> Option<TrueDepth>,
) -> Result<CaseResult, MismatchError> {
    let gt_path = dir.join("gt.json");
    let gt = read_gt(&gt_path)?;
    let raw: Value = std::fs::read_to_string(&gt_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or_else(|| MismatchError::Invalid {
            path: gt_path.clone(),
            reason: "not JSON".into(),
        })?;
    let (Some(psa_gt), Some(psd_gt)) = (gt.psa, gt.psd) else {
        return Err(MismatchError::Invalid { path: gt_path, reason: "no psa or psd".into() });
    };
    let perturbed = raw["photometry"]["perturbed"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_str().map(String::from)).collect())
        .unwrap_or_default();
    let req = Request {
        calibration: Some(dir.join("calib.json")),
        ..Request::new(&dir.join("video.mp4"))
    };
    let a = analyze(&req, &|_, _, _| {}, &AtomicBool::new(false))
        .map_err(|source| MismatchError::Analysis { path: dir.to_path_buf(), source })?;
    let keyframe = a.keyframe();
    let m = a.measurement();
    let truth = a.measured_frame().and_then(true_depth);
    let depth_errors = match (&truth, a.measured.as_ref().and_then(|m| m.frame.as_ref())) {
        (Some(t), Some(f)) => depth_errors(&f.depth, t),
        _ => Default::default(),
    };
    let psa_exact_depth = truth.and_then(|t| psa_with_exact_depth(&a, t, dir));
    Ok(CaseResult {
        name: name.to_string(),
        perturbed,
        healthy: raw["healthy"].as_bool().unwrap_or(false),
        psa_gt,
        psd_gt,
        psa: m.as_ref().ok().map(|m| m.psa),
        psd: m.as_ref().ok().map(|m| m.psd),
        psa_interval: a.measured.as_ref().and_then(|m| m.interval.as_ref()).map(|i| i.psa),
        keyframe,
        measured_frame: a.frame_off_keyframe(),
        keyframe_correct: match (keyframe, gt.keyframe_interval) {
            (Some(k), Some((lo, hi))) => (lo..=hi).contains(&k),
            _ => false,
        },
        note: m.err(),
        depth_errors,
        psa_exact_depth,
    })
}

/// The phantom's exact depth as an estimator, for one frame.
struct ExactDepth(Option<DepthMap>);

impl DepthEstimator for ExactDepth {
    fn name(&self) -> String {
        "the phantom's exact depth".into()
    }

    fn estimate(
        &mut self,
        _frame: &RgbFrame,
        _camera: &Camera,
        _fov: &FovMask,
    ) -> Result<DepthMap, DepthError> {
        self.0
            .take()
            .ok_or_else(|| DepthError::BadOutput { what: "no depth for a second frame".into() })
    }
}

/// PSA at the frame `a` measured, re-measured on its segmentation with the
/// exact depth `truth`.
fn psa_with_exact_depth(a: &ProcedureAnalysis, truth: TrueDepth, dir: &Path) -> Option<f64> {
    let m = a.measured.as_ref()?;
    let f = m.frame.as_ref()?;
    let camera = a.calibration.as_ref()?.1.camera;
    let ctx = MeasureContext {
        camera: &camera,
        fov: &a.fov,
        segment: &a.params.segment,
        measure: &m.params,
    };
    let depth = DepthMap { width: f.depth.width, height: f.depth.height, z: truth.z_mm };
    let k = a.measured_frame()?;
    let (_, _, r) = measure_segmented(
        &f.frame,
        &f.segmentation,
        k,
        dir,
        &ctx,
        &mut ExactDepth(Some(depth)),
        &mut MeasureTimings::default(),
    )
    .ok()?;
    r.ok().map(|m| m.psa)
}

fn median(v: &mut [f32]) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    let (_, &mut m, _) = v.select_nth_unstable_by(mid, f32::total_cmp);
    Some(m)
}

fn num(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| format!("{x:.2}"))
}

/// One row of the per-perturbation table over `cases`.
fn row(label: &str, cases: &[&CaseResult]) -> String {
    let sten: Vec<&&CaseResult> = cases.iter().filter(|c| !c.healthy).collect();
    let psa_err: Vec<f64> = sten.iter().filter_map(|c| c.psa_error()).collect();
    let psd_err: Vec<f64> = sten.iter().filter_map(|c| c.psd_error()).collect();
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let worst = sten
        .iter()
        .filter_map(|c| c.psa_error().map(|e| (e, &c.name)))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map_or("—".into(), |(e, n)| format!("{e:.2} ({n})"));
    let healthy_max =
        cases.iter().filter(|c| c.healthy).filter_map(|c| c.psa).max_by(f64::total_cmp);
    let unmeasured = cases.iter().filter(|c| c.psa.is_none()).count();
    let wrong_kf = cases.iter().filter(|c| !c.keyframe_correct).count();
    let (share, width) = coverage(cases);
    format!(
        "| {label} | {} | {} | {} | {worst} | {} | {} | {} | {unmeasured} | {wrong_kf} |\n",
        cases.len(),
        num(mean(&psa_err)),
        num(mean(&psd_err)),
        num(healthy_max),
        share.map_or("—".into(), |s| format!("{:.0} %", 100.0 * s)),
        num(width),
    )
}

/// The Markdown tables: per perturbation (a case counts in the row of every
/// perturbation it has; "none" holds the controls), per case, and the depth
/// error by bin pooled over cases.
pub fn markdown(title: &str, cases: &[CaseResult], kinds: &[&str]) -> String {
    let mut md = format!("### {title}\n\n");
    md += "| perturbation | cases | PSA MAE | PSD MAE | worst \\|PSA err\\| | healthy max PSA | GT in interval | median width | unmeasured | KF outside interval |\n";
    md += "|---|---|---|---|---|---|---|---|---|---|\n";
    let controls: Vec<&CaseResult> = cases.iter().filter(|c| c.perturbed.is_empty()).collect();
    md += &row("none (control)", &controls);
    for k in kinds {
        let with: Vec<&CaseResult> =
            cases.iter().filter(|c| c.perturbed.iter().any(|p| p == k)).collect();
        md += &row(k, &with);
    }
    md += &row("**all**", &cases.iter().collect::<Vec<_>>());
    let exact: Vec<f64> =
        cases.iter().filter(|c| !c.healthy).filter_map(CaseResult::psa_exact_depth_error).collect();
    if !exact.is_empty() {
        md += &format!(
            "\nWith the phantoms' exact depth at the frame measured (same segmentation), PSA MAE {:.2} over {} stenoses: the reading's own error, without the depth's.\n",
            exact.iter().sum::<f64>() / exact.len() as f64,
            exact.len()
        );
    }
    md += "\n| case | perturbed | keyframe → frame measured | PSA GT | PSA | PSA, exact depth | interval | PSD GT | PSD | depth error by bin (%) | note |\n|---|---|---|---|---|---|---|---|---|---|---|\n";
    for c in cases {
        let depth: Vec<String> = c
            .depth_errors
            .iter()
            .map(|e| median(&mut e.clone()).map_or("—".into(), |m| format!("{:.1}", 100.0 * m)))
            .collect();
        md += &format!(
            "| {} | {} | {}{}{} | {:.2} | {} | {} | {} | {:.2} | {} | {} | {} |\n",
            c.name,
            if c.perturbed.is_empty() { "—".into() } else { c.perturbed.join(", ") },
            c.keyframe.map_or("—".into(), |k| k.to_string()),
            if c.keyframe_correct { "" } else { " (outside)" },
            c.measured_frame.map_or(String::new(), |f| format!(" → {f}")),
            c.psa_gt,
            num(c.psa),
            num(c.psa_exact_depth),
            c.psa_interval.map_or("—".into(), |[lo, hi]| format!("{lo:.1}–{hi:.1}")),
            c.psd_gt,
            num(c.psd),
            depth.join(" / "),
            c.note.as_deref().unwrap_or(""),
        );
    }
    md +=
        "\n| true depth | pixels | median relative error | 90th percentile |\n|---|---|---|---|\n";
    for (b, name) in BIN_NAMES.iter().enumerate() {
        let mut all: Vec<f32> =
            cases.iter().filter_map(|c| c.depth_errors.get(b)).flatten().copied().collect();
        all.sort_unstable_by(f32::total_cmp);
        let p90 = all.get((0.9 * all.len() as f64) as usize).copied();
        let pct = |v: Option<f32>| v.map_or("—".into(), |x| format!("{:.1} %", 100.0 * x));
        md += &format!("| {name} | {} | {} | {} |\n", all.len(), pct(median(&mut all)), pct(p90));
    }
    md
}

/// The accuracy targets, as the list of what misses them (empty when
/// all hold): |PSA − GT| ≤ 5 on every stenosis, PSA MAE ≤ 3, PSD MAE ≤ 4,
/// healthy PSA ≤ 8, and a median relative depth error ≤ 8 % in every bin.
pub fn missed_targets(cases: &[CaseResult]) -> Vec<String> {
    let mut out = Vec::new();
    let sten: Vec<&CaseResult> = cases.iter().filter(|c| !c.healthy).collect();
    for c in &sten {
        match c.psa_error() {
            Some(e) if e <= 5.0 => {}
            Some(e) => out.push(format!("{}: |PSA − GT| = {e:.2} > 5", c.name)),
            None => {
                out.push(format!("{}: not measured: {}", c.name, c.note.as_deref().unwrap_or("")))
            }
        }
    }
    let mean = |f: &dyn Fn(&CaseResult) -> Option<f64>| {
        let v: Vec<f64> = sten.iter().filter_map(|c| f(c)).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    if let Some(m) = mean(&CaseResult::psa_error).filter(|m| *m > 3.0) {
        out.push(format!("PSA MAE {m:.2} > 3"));
    }
    if let Some(m) = mean(&CaseResult::psd_error).filter(|m| *m > 4.0) {
        out.push(format!("PSD MAE {m:.2} > 4"));
    }
    for c in cases.iter().filter(|c| c.healthy) {
        match c.psa {
            Some(p) if p <= 8.0 => {}
            p => out.push(format!("{}: healthy PSA {} > 8", c.name, num(p))),
        }
    }
    let (share, width) = coverage(&cases.iter().collect::<Vec<_>>());
    if let Some(s) = share.filter(|s| *s < 0.9) {
        out.push(format!(
            "ground truth inside the interval on {:.0} % of the cases < 90 %",
            100.0 * s
        ));
    }
    if let Some(w) = width.filter(|w| *w > 12.0) {
        out.push(format!("median interval width {w:.2} > 12"));
    }
    for (b, name) in BIN_NAMES.iter().enumerate() {
        let mut all: Vec<f32> =
            cases.iter().filter_map(|c| c.depth_errors.get(b)).flatten().copied().collect();
        if let Some(m) = median(&mut all).filter(|m| *m > 0.08) {
            out.push(format!("depth {name}: median relative error {:.1} % > 8 %", 100.0 * m));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_error_cancels_a_global_scale_and_bins_by_true_depth() {
        let z_true = vec![6.0f32, 12.0, 30.0, 35.0, f32::NAN, 50.0];
        let est = DepthMap { width: 6, height: 1, z: z_true.iter().map(|z| z / 7.0).collect() };
        let truth = TrueDepth {
            z_mm: z_true.clone(),
            beyond_stenosis: vec![false, false, false, true, false, false],
        };
        let bins = depth_errors(&est, &truth);
        assert_eq!(bins.each_ref().map(Vec::len), [1, 1, 1, 1]);
        assert!(bins.iter().flatten().all(|e| *e < 1e-6));
    }

    /// Each case's row gives its own median depth error in every bin, "—"
    /// for a bin it has no pixels in (a healthy airway has none beyond a stenosis).
    #[test]
    fn a_case_row_gives_its_depth_error_per_bin() {
        let case = CaseResult {
            name: "healthy_x".into(),
            perturbed: vec!["falloff".into()],
            healthy: true,
            psa_gt: 0.0,
            psd_gt: 0.0,
            psa: Some(1.0),
            psd: Some(0.5),
            psa_interval: Some([0.0, 6.0]),
            keyframe: Some(40),
            measured_frame: Some(31),
            keyframe_correct: true,
            note: None,
            depth_errors: [vec![0.01, 0.03, 0.02], vec![0.05], vec![0.2, 0.1, 0.125], Vec::new()],
            psa_exact_depth: Some(0.25),
        };
        let md = markdown("t", std::slice::from_ref(&case), &["falloff"]);
        let row = md.lines().find(|l| l.starts_with("| healthy_x |"));
        assert!(row.is_some_and(|r| r.contains("| 2.0 / 5.0 / 12.5 / — |")), "{md}");
        assert!(row.is_some_and(|r| r.contains("| 40 → 31 |")), "{md}");
        assert!(row.is_some_and(|r| r.contains("| 1.00 | 0.25 | 0.0–6.0 |")), "{md}");
    }
}
