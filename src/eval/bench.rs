//! The dataset benchmark: keyframe selection by each method, step 2 at the
//! keyframe, and the paper's Table 2 (correct keyframes, PSA/PSD MAE), Table 3
//! (consistency between repeated sequences of a patient) and paired t-tests.

use std::sync::atomic::AtomicBool;

use serde::Serialize;

use super::dataset::Sequence;
use super::metrics::{mae, paired_t_test};
use crate::io::FrameSource;
use crate::pipeline::fov::FovMask;
use crate::pipeline::slic::SlicParams;
use crate::workflow::analyze::{ChooseKeyframe, DepthChoice, analyze_with};
use crate::workflow::keyframe::{self, KeyframeParams, Segmenter};
use crate::workflow::{Request, TrackingStart};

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

impl ChooseKeyframe for SamRunner {
    /// The keyframe with SAM as the segmenter, prompted with the darkest pixel:
    /// sequential, as a ViT on a CPU is slow.
    fn choose(
        &mut self,
        src: &mut dyn FrameSource,
        fov: &FovMask,
        params: &KeyframeParams,
        start: usize,
    ) -> Result<Option<usize>, String> {
        let sam = &mut self.sam;
        keyframe::run_prompted(src, fov, params, start, self.stride, &mut |frame, darkest| {
            let mask = sam.segment(frame, darkest).map_err(|e| e.to_string())?;
            Ok(crate::io::sam::mask_box(&mask, frame.width).into_iter().collect())
        })
        .map_err(|e| e.to_string())
    }
}

/// Measures one sequence with one method (`sam` is needed for [`Method::Sam`]).
pub fn run_one(
    seq: &Sequence,
    method: Method,
    depth: &DepthChoice,
    sam: Option<&mut SamRunner>,
) -> SeqResult {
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
    let segmenter = if method == Method::Slic {
        Segmenter::Slic(SlicParams::default())
    } else {
        Segmenter::Intensity
    };
    let req = Request {
        calibration: Some(seq.calib.clone()),
        // The paper's start (frame 0) unless the dataset gives its own, whatever the default.
        start: TrackingStart::Frame(seq.gt.tracking_start.unwrap_or(0)),
        segmenter,
        keyframe: if method == Method::Manual {
            seq.gt.keyframe_interval.map(|(a, _)| a)
        } else {
            None
        },
        depth: depth.clone(),
        // The paper's keyframes only.
        keyframe_fallbacks: false,
        band: 0,
        // Tables 2 and 3 score the point estimate.
        uncertainty: false,
        ..Request::new(&seq.input)
    };
    if method == Method::Manual && req.keyframe.is_none() {
        r.note = Some("no keyframe interval in gt.json".into());
        return r;
    }
    let chooser: Option<&mut dyn ChooseKeyframe> = match (method, sam) {
        (Method::Sam, Some(runner)) => Some(runner),
        (Method::Sam, None) => {
            r.note = Some("SAM models not given".into());
            return r;
        }
        _ => None,
    };
    match analyze_with(&req, chooser, &|_, _, _| {}, &AtomicBool::new(false)) {
        Ok(a) => {
            r.keyframe = a.keyframe();
            r.correct = match (r.keyframe, seq.gt.keyframe_interval) {
                (Some(k), Some((lo, hi))) => lo <= k && k <= hi,
                _ => false,
            };
            match a.measurement() {
                Ok(m) => {
                    r.psa = Some(m.psa);
                    r.psd = Some(m.psd);
                }
                Err(e) => r.note = Some(e),
            }
        }
        Err(e) => r.note = Some(e.to_string()),
    }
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
    let mut patients: Vec<String> =
        results.iter().filter(|r| r.method == method).filter_map(|r| r.patient.clone()).collect();
    patients.sort();
    patients.dedup();
    let range = |v: &[f64]| -> Option<[f64; 2]> {
        (v.len() >= 2).then(|| {
            [
                v.iter().copied().fold(f64::INFINITY, f64::min),
                v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            ]
        })
    };
    patients
        .into_iter()
        .filter_map(|p| {
            let rs: Vec<&SeqResult> = results
                .iter()
                .filter(|r| r.method == method && r.patient.as_deref() == Some(p.as_str()))
                .collect();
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
    let mut s = format!(
        "# Stenoscope benchmark ({n_sequences} sequences)\n\n## Table 2: keyframe selection and step-2 error\n\n"
    );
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
