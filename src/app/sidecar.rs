//! The annotations sidecar `VIDEO.stenoscope.json`, written atomically (a
//! temporary file, then a rename) so that no annotation is ever half-written.
//!
//! Schema: `{"version": 2, "tracking_start": N|null, "keyframe_override": N|null,
//! "optimal_interval": [a,b]|null, "section_override": {"stenosis_depth": x|null,
//! "reference_depth": y|null}, "calibration": PATH|null, "fov": SPEC}`, where
//! `fov` (optional, absent when automatic) is the field of view given by hand,
//! written as `--fov` takes it (`circle:cx,cy,r`, `polygon:x1,y1,…`, `mask:PNG`, `none`).
//!
//! Version 2 adds `fov_detected` (optional): the field of view detected on the
//! video, `{"file_size", "file_modified_ns", "detector", "from", "mask": {"kind",
//! "width", "height", "confidence", "rows": [[[x0, x1], …], …]}}`, so that
//! opening the video again does not detect it again. It holds while the file
//! keeps its size and modification time, the detector its version
//! ([`DETECTOR_VERSION`]) and the pass its first frame (`from`). Version 1
//! files are read as they are.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::pipeline::fov::{DETECTOR_VERSION, FovMask, StoredMask};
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
    /// The field of view detected on the video (not an annotation: a cache,
    /// dropped rather than refused when it cannot be read).
    #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "lenient")]
    pub fov_detected: Option<DetectedFov>,
}

/// A field of view detected on a video, with what it depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectedFov {
    pub file_size: u64,
    /// Modification time, nanoseconds since the Unix epoch.
    pub file_modified_ns: u64,
    /// [`DETECTOR_VERSION`] of the detection.
    pub detector: u32,
    /// The first frame it was detected from.
    pub from: usize,
    pub mask: StoredMask,
}

fn lenient<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<DetectedFov>, D::Error> {
    let v = serde_json::Value::deserialize(d)?;
    Ok(serde_json::from_value(v).ok())
}

/// The size and modification time of `video`, `None` when unreadable.
fn stamp(video: &Path) -> Option<(u64, u64)> {
    let meta = std::fs::metadata(video).ok()?;
    let modified = meta.modified().ok()?.duration_since(std::time::UNIX_EPOCH).ok()?;
    Some((meta.len(), u64::try_from(modified.as_nanos()).ok()?))
}

impl DetectedFov {
    /// The record of `mask`, detected on `video` from frame `from` on; `None`
    /// when the file's size or time cannot be read.
    pub fn of(video: &Path, from: usize, mask: &FovMask) -> Option<Self> {
        let (file_size, file_modified_ns) = stamp(video)?;
        Some(Self {
            file_size,
            file_modified_ns,
            detector: DETECTOR_VERSION,
            from,
            mask: mask.stored(),
        })
    }

    /// The first frame and the mask, while they still hold for `video`.
    pub fn valid_for(&self, video: &Path) -> Option<(usize, FovMask)> {
        let fresh = stamp(video)? == (self.file_size, self.file_modified_ns)
            && self.detector == DETECTOR_VERSION;
        fresh.then(|| FovMask::from_stored(&self.mask).ok()).flatten().map(|m| (self.from, m))
    }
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
            fov_detected: None,
        }
    }
}

pub const SCHEMA_VERSION: u32 = 2;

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
    let mut a: Annotations = serde_json::from_str(&text)
        .map_err(|e| SidecarError::Invalid { path: path.clone(), reason: e.to_string() })?;
    if !(1..=SCHEMA_VERSION).contains(&a.version) {
        return Err(SidecarError::Invalid {
            path,
            reason: format!(
                "schema version {} is not one this version reads (1 to {SCHEMA_VERSION})",
                a.version
            ),
        });
    }
    // Saved again, it is written in the current schema.
    a.version = SCHEMA_VERSION;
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
    fn version_1_is_read_and_the_kept_field_of_view_is_lenient() {
        let dir = tempfile::tempdir().unwrap();
        let video = dir.path().join("v.mp4");
        std::fs::write(&video, b"not a video, only its size and time matter").unwrap();
        std::fs::write(path_for(&video), r#"{"version": 1, "tracking_start": 4, "keyframe_override": null, "optimal_interval": null, "calibration": null}"#).unwrap();
        let a = load(&video).unwrap().unwrap();
        assert_eq!((a.version, a.tracking_start, a.fov_detected.clone()), (2, Some(4), None));
        // A kept mask round-trips, and holds while the file is unchanged.
        let mask = FovMask::circle(40, 30, 20.0, 15.0, 12.0).unwrap();
        let kept = Annotations { fov_detected: DetectedFov::of(&video, 3, &mask), ..a };
        save(&video, &kept).unwrap();
        let back = load(&video).unwrap().unwrap();
        assert_eq!(back, kept);
        assert_eq!(back.fov_detected.unwrap().valid_for(&video), Some((3, mask)));
        // A kept mask that cannot be read is dropped; the annotations still load.
        let text =
            std::fs::read_to_string(path_for(&video)).unwrap().replace("\"rows\"", "\"rowz\"");
        std::fs::write(path_for(&video), text).unwrap();
        let a = load(&video).unwrap().unwrap();
        assert_eq!((a.tracking_start, a.fov_detected), (Some(4), None));
        // A later schema is refused, naming the version.
        std::fs::write(path_for(&video), r#"{"version": 3, "tracking_start": null, "keyframe_override": null, "optimal_interval": null, "calibration": null}"#).unwrap();
        assert!(load(&video).unwrap_err().to_string().contains("schema version 3"));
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
