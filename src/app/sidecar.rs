//! The annotations sidecar `VIDEO.stenoscope.json`, written atomically (a
//! temporary file, then a rename) so that no annotation is ever half-written.
//!
//! Schema: `{"version": 1, "tracking_start": N|null, "keyframe_override": N|null,
//! "optimal_interval": [a,b]|null, "section_override": {"stenosis_depth": x|null,
//! "reference_depth": y|null}, "calibration": PATH|null, "fov": SPEC}`, where
//! `fov` (optional, absent when automatic) is the field of view given by hand,
//! written as `--fov` takes it (`circle:cx,cy,r`, `polygon:x1,y1,…`, `mask:PNG`, `none`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use crate::pipeline::stenosis::SectionOverride;

/// Everything the clinician annotates on a procedure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Annotations {
    pub version: u32,
    pub tracking_start: Option<usize>,
    pub keyframe_override: Option<usize>,
    pub optimal_interval: Option<[usize; 2]>,
    #[serde(default)]
    pub section_override: SectionOverride,
    pub calibration: Option<PathBuf>,
    /// The field of view given by hand (a `--fov` spec); `None` detects it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fov: Option<String>,
}

impl Default for Annotations {
    fn default() -> Self {
        Self {
            version: SCHEMA_VERSION,
            tracking_start: None,
            keyframe_override: None,
            optimal_interval: None,
            section_override: SectionOverride::default(),
            calibration: None,
            fov: None,
        }
    }
}

pub const SCHEMA_VERSION: u32 = 1;

#[derive(Debug, thiserror::Error)]
pub enum SidecarError {
    #[error("{path}: cannot read annotations: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: the annotations are not valid: {reason}")]
    Invalid { path: PathBuf, reason: String },
    #[error("{path}: cannot save annotations: {source}")]
    Write { path: PathBuf, source: std::io::Error },
}

/// `VIDEO.stenoscope.json` beside the video (for a frame folder, beside the folder).
pub fn path_for(video: &Path) -> PathBuf {
    let name = video
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "procedure".into());
    video.with_file_name(format!("{name}.stenoscope.json"))
}

/// Loads the sidecar of `video`, `None` when there is none.
///
/// # Errors
/// [`SidecarError`] naming the sidecar when it exists but cannot be read or parsed.
pub fn load(video: &Path) -> Result<Option<Annotations>, SidecarError> {
    let path = path_for(video);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(SidecarError::Read { path, source: e }),
    };
    let a: Annotations = serde_json::from_str(&text)
        .map_err(|e| SidecarError::Invalid { path: path.clone(), reason: e.to_string() })?;
    if a.version != SCHEMA_VERSION {
        return Err(SidecarError::Invalid {
            path,
            reason: format!("schema version {} is not {SCHEMA_VERSION}", a.version),
        });
    }
    if let Some([x, y]) = a.optimal_interval
        && x > y
    {
        return Err(SidecarError::Invalid {
            path,
            reason: format!("optimal_interval [{x}, {y}] runs backwards"),
        });
    }
    if let Some(spec) = &a.fov
        && let Err(e) = spec.parse::<crate::pipeline::fov::FovSpec>()
    {
        return Err(SidecarError::Invalid { path, reason: format!("fov: {e}") });
    }
    Ok(Some(a))
}

/// Saves the sidecar of `video` atomically.
///
/// # Errors
/// [`SidecarError::Write`] naming the sidecar.
pub fn save(video: &Path, a: &Annotations) -> Result<(), SidecarError> {
    let path = path_for(video);
    let write = |e| SidecarError::Write { path: path.clone(), source: e };
    let text = serde_json::to_string_pretty(a).map_err(|e| write(std::io::Error::other(e)))?;
    crate::io::atomic::write(&path, (text + "\n").as_bytes()).map_err(write)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_schema() {
        let dir = tempfile::tempdir().unwrap();
        let video = dir.path().join("case7.mp4");
        assert_eq!(load(&video).unwrap(), None);
        let a = Annotations {
            tracking_start: Some(3),
            keyframe_override: Some(40),
            optimal_interval: Some([30, 60]),
            section_override: SectionOverride { stenosis_depth: Some(1.25), reference_depth: None },
            ..Annotations::default()
        };
        save(&video, &a).unwrap();
        assert_eq!(path_for(&video), dir.path().join("case7.mp4.stenoscope.json"));
        assert_eq!(load(&video).unwrap(), Some(a));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path_for(&video)).unwrap()).unwrap();
        for k in [
            "version",
            "tracking_start",
            "keyframe_override",
            "optimal_interval",
            "section_override",
            "calibration",
        ] {
            assert!(v.get(k).is_some(), "{k}");
        }
        // No temporary file is left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn broken_sidecar_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let video = dir.path().join("v.mp4");
        std::fs::write(path_for(&video), "{not json").unwrap();
        assert!(load(&video).unwrap_err().to_string().contains("v.mp4.stenoscope.json"));
        std::fs::write(path_for(&video), r#"{"version": 1, "tracking_start": null, "keyframe_override": null, "optimal_interval": [9, 2], "calibration": null}"#).unwrap();
        assert!(load(&video).unwrap_err().to_string().contains("backwards"));
    }
}
