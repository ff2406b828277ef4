//! The dataset benchmark: keyframe selection by each method, step 2 at the
//! keyframe, and the paper's Table 2 (correct keyframes, PSA/PSD MAE), Table 3
//! (consistency between repeated sequences of a patient) and paired t-tests.

use std::sync::atomic::AtomicBool;

use serde::Serialize;

use super::dataset::Sequence;
use super::metrics::{mae, paired_t_test};
use crate::io::{self, calib};
use crate::pipeline::depth::DepthEstimator;
use crate::pipeline::slic::SlicParams;
use crate::pipeline::stenosis::MeasureParams;
use crate::workflow::step1::{self, Segmenter, Step1Options, Step1Params};
use crate::workflow::step2;

/// A keyframe-selection method (paper §4.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    Intensity,
    Slic,
    /// SAM prompted with the darkest pixel, every `stride`-th frame.
    Sam,
    Manual,
}

impl Method {
    pub fn name(&self) -> &'static str {
        match self {
            Self::Intensity => "intensity",
            Self::Slic => "slic",
            Self::Sam => "sam",
            Self::Manual => "manual",
        }
    }
}

/// One sequence measured by one method.
#[derive(Clone, Debug, Serialize)]
pub struct SeqResult {
    pub sequence: String,
    pub patient: Option<String>,
    pub method: Method,
    pub keyframe: Option<usize>,
    pub correct: bool,
    pub psa: Option<f64>,
    pub psd: Option<f64>,
    pub psa_gt: Option<f64>,
    pub psd_gt: Option<f64>,
    /// Why the sequence was not measured, if it was not.
    pub note: Option<String>,
}

impl SeqResult {
    pub fn psa_error(&self) -> Option<f64> {
        Some((self.psa? - self.psa_gt?).abs())
    }
    pub fn psd_error(&self) -> Option<f64> {
        Some((self.psd? - self.psd_gt?).abs())
    }
}

/// SAM for the benchmark: the model pair and how often it runs.
pub struct SamRunner {
    pub sam: crate::io::sam::Sam,
    /// SAM runs on every `stride`-th frame; frames between repeat its detection.
    pub stride: usize,
}

/// The keyframe with SAM as the segmenter: sequential, as a ViT on a CPU is slow.
fn sam_keyframe(
    src: &mut dyn crate::io::FrameSource,
    fov: &crate::pipeline::fov::FovMask,
    params: &Step1Params,
    start: usize,
    runner: &mut SamRunner,
) -> Result<Option<usize>, String> {
    let mut selector = crate::pipeline::track::KeyframeSelector::new(params.track);
    let mut last = Vec::new();
    let stride = runner.stride.max(1);
    for f in start..src.info().frames {
        if (f - start).is_multiple_of(stride) {
            let frame = src.frame(f).map_err(|e| e.to_string())?;
            let s = crate::pipeline::segment::lumen(&frame, fov, &params.segment).map_err(|e| e.to_string())?;
            last = match s.darkest {
                Some(d) => {
                    let mask = runner.sam.segment(&frame, d).map_err(|e| e.to_string())?;
                    crate::io::sam::mask_box(&mask, frame.width).into_iter().collect()
                }
                None => Vec::new(),
            };
        }
        if selector.push(f, &last).is_keyframe {
            return Ok(Some(f));
        }
    }
    Ok(None)
}

/// Measures one sequence with one method (`sam` is needed for [`Method::Sam`]).
pub fn run_one(seq: &Sequence, method: Method, depth: &mut dyn DepthEstimator, sam: Option<&mut SamRunner>) -> SeqResult {
    let mut r = SeqResult {
        sequence: seq.name.clone(),
        patient: seq.gt.patient.clone(),
        method,
        keyframe: None,
        correct: false,
        psa: None,
        psd: None,
        psa_gt: seq.gt.psa,
        psd_gt: seq.gt.psd,
        note: None,
    };
    let outcome = (|| -> Result<(), String> {
        let cal = calib::load(&seq.calib).map_err(|e| e.to_string())?;
        let mut src = io::open_with(&seq.input, io::Decoder::Auto).map_err(|e| e.to_string())?;
        let (w, h) = (src.info().width, src.info().height);
        let camera = cal.camera.for_size(w, h).map_err(|e| format!("{}: {e}", seq.calib.display()))?;
        let fov = cal.fov_spec(w);
        let segmenter = if method == Method::Slic { Segmenter::Slic(SlicParams::default()) } else { Segmenter::Intensity };
        let opts = Step1Options { fov, segmenter, ..Step1Options::default() };
        let params = Step1Params::default();
        let s1 = step1::run(src.as_mut(), &params, &opts, &|_, _| {}, &AtomicBool::new(false)).map_err(|e| e.to_string())?;
        r.keyframe = match (method, sam) {
            (Method::Manual, _) => seq.gt.keyframe_interval.map(|(a, _)| a),
            (Method::Sam, Some(runner)) => {
                let mut frames = io::open(&seq.input).map_err(|e| e.to_string())?;
                sam_keyframe(frames.as_mut(), &s1.fov, &params, 0, runner)?
            }
            (Method::Sam, None) => return Err("SAM models not given".into()),
            _ => s1.keyframe,
        };
        r.correct = match (r.keyframe, seq.gt.keyframe_interval) {
            (Some(k), Some((a, b))) => a <= k && k <= b,
            _ => false,
        };
        let k = r.keyframe.ok_or("no keyframe")?;
        let mut frames = io::open(&seq.input).map_err(|e| e.to_string())?;
        let fa = step2::analyze_frame(frames.as_mut(), k, &camera, &s1.fov, &params.segment, depth, &MeasureParams::default())
            .map_err(|e| e.to_string())?;
        let m = fa.measurement.map_err(|e| e.to_string())?;
        r.psa = Some(m.psa);
        r.psd = Some(m.psd);
        Ok(())
    })();
    r.note = outcome.err();
    r
}

/// One row of Table 2.
#[derive(Clone, Debug, Serialize)]
pub struct Table2Row {
    pub method: Method,
    pub correct_pct: f64,
    pub psa_mae_correct: Option<f64>,
    pub psa_mae_all: Option<f64>,
    pub psd_mae_correct: Option<f64>,
    pub psd_mae_all: Option<f64>,
    pub psa_p: Option<f64>,
    pub psd_p: Option<f64>,
}

/// Table 2 (and the paired t-tests) for one method's results.
pub fn table2(method: Method, results: &[SeqResult]) -> Table2Row {
    let rs: Vec<&SeqResult> = results.iter().filter(|r| r.method == method).collect();
    let n = rs.len().max(1) as f64;
    let pairs = |only_correct: bool, psa: bool| -> Vec<(f64, f64)> {
        rs.iter()
            .filter(|r| !only_correct || r.correct)
            .filter_map(|r| if psa { Some((r.psa?, r.psa_gt?)) } else { Some((r.psd?, r.psd_gt?)) })
            .collect()
    };
    let p = |psa: bool| {
        let v = pairs(false, psa);
        let (a, b): (Vec<f64>, Vec<f64>) = v.into_iter().unzip();
        paired_t_test(&a, &b).map(|t| t.2)
    };
    Table2Row {
        method,
        correct_pct: 100.0 * rs.iter().filter(|r| r.correct).count() as f64 / n,
        psa_mae_correct: mae(&pairs(true, true)),
        psa_mae_all: mae(&pairs(false, true)),
        psd_mae_correct: mae(&pairs(true, false)),
        psd_mae_all: mae(&pairs(false, false)),
        psa_p: p(true),
        psd_p: p(false),
    }
}

/// One row of Table 3: a patient with repeated sequences.
#[derive(Clone, Debug, Serialize)]
pub struct Table3Row {
    pub method: Method,
    pub patient: String,
    pub sequences: Vec<String>,
    pub psa_range: Option<[f64; 2]>,
    pub psa_diff: Option<f64>,
    pub psd_range: Option<[f64; 2]>,
    pub psd_diff: Option<f64>,
}

/// Table 3 for one method: the range and Diff. (max − min) per repeated patient.
pub fn table3(method: Method, results: &[SeqResult]) -> Vec<Table3Row> {
    let mut patients: Vec<String> = results.iter().filter(|r| r.method == method).filter_map(|r| r.patient.clone()).collect();
    patients.sort();
    patients.dedup();
    let range = |v: &[f64]| -> Option<[f64; 2]> {
        (v.len() >= 2).then(|| [v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(f64::NEG_INFINITY, f64::max)])
    };
    patients
        .into_iter()
        .filter_map(|p| {
            let rs: Vec<&SeqResult> = results.iter().filter(|r| r.method == method && r.patient.as_deref() == Some(p.as_str())).collect();
            if rs.len() < 2 {
                return None;
            }
            let psa: Vec<f64> = rs.iter().filter_map(|r| r.psa).collect();
            let psd: Vec<f64> = rs.iter().filter_map(|r| r.psd).collect();
            let (pr, dr) = (range(&psa), range(&psd));
            Some(Table3Row {
                method,
                patient: p,
                sequences: rs.iter().map(|r| r.sequence.clone()).collect(),
                psa_range: pr,
                psa_diff: pr.map(|r| r[1] - r[0]),
                psd_range: dr,
                psd_diff: dr.map(|r| r[1] - r[0]),
            })
        })
        .collect()
}

fn f(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| format!("{x:.2}"))
}

fn p(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| format!("{x:.4}"))
}

/// Both tables as Markdown.
pub fn markdown(t2: &[Table2Row], t3: &[Table3Row], n_sequences: usize) -> String {
    let mut s = format!("# Stenoscope benchmark ({n_sequences} sequences)\n\n## Table 2: keyframe selection and step-2 error\n\n");
    s += "| method | correct KF % | PSA MAE (correct KF) | PSA MAE (all) | PSD MAE (correct KF) | PSD MAE (all) | PSA t-test p | PSD t-test p |\n|---|---|---|---|---|---|---|---|\n";
    for r in t2 {
        s += &format!(
            "| {} | {:.1} | {} | {} | {} | {} | {} | {} |\n",
            r.method.name(),
            r.correct_pct,
            f(r.psa_mae_correct),
            f(r.psa_mae_all),
            f(r.psd_mae_correct),
            f(r.psd_mae_all),
            p(r.psa_p),
            p(r.psd_p)
        );
    }
    s += "\n## Table 3: consistency between repeated sequences of a patient\n\n| method | patient | sequences | PSA range | PSA Diff. | PSD range | PSD Diff. |\n|---|---|---|---|---|---|---|\n";
    let rng = |r: Option<[f64; 2]>| r.map_or("—".into(), |r| format!("{:.2}–{:.2}", r[0], r[1]));
    for r in t3 {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} |\n",
            r.method.name(),
            r.patient,
            r.sequences.join(", "),
            rng(r.psa_range),
            f(r.psa_diff),
            rng(r.psd_range),
            f(r.psd_diff)
        );
    }
    s
}
