//! A dataset laid out as the paper's: one folder per sequence, holding
//! `frames/` or else the first video file by name, a `gt.json` and a
//! calibration (`calib.json` or a vicalib XML).

use std::path::{Path, PathBuf};

use serde_json::Value;

/// A sequence's ground truth: at least `{"patient", "keyframe_interval": [a, b], "psa", "psd"}`.
#[derive(Clone, Debug, PartialEq)]
pub struct GroundTruth {
    pub patient: Option<String>,
    pub keyframe_interval: Option<(usize, usize)>,
    pub psa: Option<f64>,
    pub psd: Option<f64>,
    /// The sequence's own tracking start (its pedal press), when it gives one.
    pub tracking_start: Option<usize>,
}

/// One sequence of the dataset.
#[derive(Clone, Debug)]
pub struct Sequence {
    pub name: String,
    pub input: PathBuf,
    pub calib: PathBuf,
    pub gt: GroundTruth,
}

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: cannot read: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(
        "{path}: no sequence folders (each needs frames/ or a video, gt.json and a calibration)"
    )]
    Empty { path: PathBuf },
    #[error("{path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
}

const VIDEO_EXTENSIONS: [&str; 10] =
    ["mp4", "m4v", "mov", "avi", "mkv", "mpg", "mpeg", "webm", "dcm", "dicom"];

fn has_ext(p: &Path, exts: &[&str]) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| exts.contains(&e.to_ascii_lowercase().as_str()))
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| DatasetError::Io { path: dir.to_path_buf(), source: e })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    v.sort();
    Ok(v)
}

/// Reads `gt.json`.
///
/// # Errors
/// [`DatasetError`] naming the file.
pub fn read_gt(path: &Path) -> Result<GroundTruth, DatasetError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| DatasetError::Io { path: path.to_path_buf(), source: e })?;
    let v: Value = serde_json::from_str(&text).map_err(|e| DatasetError::Invalid {
        path: path.to_path_buf(),
        reason: format!("not valid JSON: {e}"),
    })?;
    let interval = match v.get("keyframe_interval") {
        None | Some(Value::Null) => None,
        Some(a) => {
            let pair: Vec<u64> = a
                .as_array()
                .map(|a| a.iter().filter_map(Value::as_u64).collect())
                .unwrap_or_default();
            match pair.as_slice() {
                [x, y] if x <= y => Some((*x as usize, *y as usize)),
                _ => {
                    return Err(DatasetError::Invalid {
                        path: path.to_path_buf(),
                        reason: "'keyframe_interval' must be [first, last] with first ≤ last"
                            .into(),
                    });
                }
            }
        }
    };
    Ok(GroundTruth {
        patient: v.get("patient").and_then(Value::as_str).map(str::to_string),
        keyframe_interval: interval,
        psa: v.get("psa").and_then(Value::as_f64),
        psd: v.get("psd").and_then(Value::as_f64),
        tracking_start: v.get("tracking_start").and_then(Value::as_u64).map(|s| s as usize),
    })
}

/// Loads every sequence folder of `dir`, in name order.
///
/// # Errors
/// [`DatasetError`] naming the folder or file at fault.
pub fn load(dir: &Path) -> Result<Vec<Sequence>, DatasetError> {
    let mut out = Vec::new();
    for sub in sorted_entries(dir)?.into_iter().filter(|p| p.is_dir()) {
        let gt_path = sub.join("gt.json");
        if !gt_path.is_file() {
            continue;
        }
        let entries = sorted_entries(&sub)?;
        let input = if sub.join("frames").is_dir() {
            sub.join("frames")
        } else {
            entries
                .iter()
                .find(|p| p.is_file() && has_ext(p, &VIDEO_EXTENSIONS))
                .cloned()
                .ok_or_else(|| DatasetError::Invalid {
                    path: sub.clone(),
                    reason: "no frames/ folder and no video file".into(),
                })?
        };
        let calib = if sub.join("calib.json").is_file() {
            sub.join("calib.json")
        } else {
            entries.iter().find(|p| p.is_file() && has_ext(p, &["xml"])).cloned().ok_or_else(
                || DatasetError::Invalid {
                    path: sub.clone(),
                    reason: "no calib.json and no vicalib .xml".into(),
                },
            )?
        };
        let name = sub.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        out.push(Sequence { name, input, calib, gt: read_gt(&gt_path)? });
    }
    if out.is_empty() {
        return Err(DatasetError::Empty { path: dir.to_path_buf() });
    }
    Ok(out)
}
