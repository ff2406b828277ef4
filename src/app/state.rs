//! The review state: the open procedure, the current frame, the overlay
//! toggles, the clinician's annotations with undo, and the latest analysis.
//! Every annotation edit is saved to the sidecar at once.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use std::sync::Arc;

use super::sidecar::{self, Annotations, DetectedFov, SidecarError};
use crate::pipeline::fov::FovSpec;
use crate::render::offscreen::Scene;
use crate::workflow::ProcedureAnalysis;
use crate::workflow::analyze::AutoKeyframeRule;
pub use crate::workflow::analyze::KeyframeSource;

/// Which overlay layers are drawn on the frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OverlayToggles {
    pub lumen: bool,
    pub detection: bool,
    pub darkest: bool,
    pub fov: bool,
    pub track: bool,
}

impl Default for OverlayToggles {
    fn default() -> Self {
        Self { lumen: true, detection: true, darkest: true, fov: true, track: true }
    }
}

/// What the analysis job hands back: the analysis, and the 3D scenes of the
/// frame it measured (coloured by the image and by depth), built off the UI thread.
#[derive(Clone, Debug)]
pub struct Analysed {
    pub analysis: Arc<ProcedureAnalysis>,
    pub scenes: Option<[Arc<Scene>; 2]>,
}

/// The review session.
#[derive(Clone, Debug, Default)]
pub struct Review {
    pub video: Option<PathBuf>,
    pub frames: usize,
    pub fps: f64,
    pub current: usize,
    pub overlay: OverlayToggles,
    pub annotations: Annotations,
    undo: Vec<Annotations>,
    /// The latest analysis of the procedure, and the 3D scenes of the frame it measured.
    pub analysis: Option<Arc<ProcedureAnalysis>>,
    pub scenes: Option<[Arc<Scene>; 2]>,
    /// Counts analyses: what was drawn from an older one is redrawn.
    pub generation: u64,
    /// The last error to show, if any.
    pub error: Option<String>,
    /// When set, edits are not written here but kept for [`Review::take_unsaved`]
    /// (the window hands them to a writer thread); otherwise each edit is saved at once.
    pub deferred_save: bool,
    /// The DICOM study of the video (patient header), not kept in the sidecar.
    pub study: Option<std::sync::Arc<crate::io::dicom::StudyInfo>>,
    unsaved: bool,
    /// Only the kept field of view changed since the last write (deferred saving).
    cache_unsaved: bool,
}

impl Review {
    /// A session on `video` with `frames` at `fps`, restoring its sidecar.
    ///
    /// # Errors
    /// [`SidecarError`] when a sidecar exists but is broken (the procedure still opens
    /// in the caller's hands with default annotations if it chooses).
    pub fn open(video: &Path, frames: usize, fps: f64) -> Result<Self, SidecarError> {
        let annotations = sidecar::load(video)?.unwrap_or_default();
        Ok(Self { video: Some(video.to_path_buf()), frames, fps, annotations, ..Self::default() })
    }

    /// Takes a finished analysis, and keeps the field of view it detected in
    /// the sidecar (not as an edit: there is nothing to undo).
    pub fn set_analysis(&mut self, a: Analysed) {
        if let (Some(video), Some(from), None) =
            (&self.video, a.analysis.fov_detected_from, &self.annotations.fov)
        {
            let detected = DetectedFov::of(video, from, &a.analysis.fov);
            if detected.is_some() && detected != self.annotations.fov_detected {
                self.annotations.fov_detected = detected;
                if self.deferred_save {
                    self.cache_unsaved = true;
                } else {
                    // A sidecar that cannot be written only means detecting again next time.
                    let _ = sidecar::save(video, &self.annotations);
                }
            }
        }
        self.analysis = Some(a.analysis);
        self.scenes = a.scenes;
        self.generation += 1;
        self.error = None;
    }

    /// The current time in seconds.
    pub fn time_s(&self) -> f64 {
        if self.fps > 0.0 { self.current as f64 / self.fps } else { 0.0 }
    }

    /// Moves by `delta` frames (±1, ±10 from the keyboard), clamped to the video.
    pub fn step(&mut self, delta: i64) {
        let last = self.frames.saturating_sub(1) as i64;
        self.current = (self.current as i64 + delta).clamp(0, last.max(0)) as usize;
    }

    pub fn seek(&mut self, frame: usize) {
        self.current = frame.min(self.frames.saturating_sub(1));
    }

    /// How the automatic keyframe was found, in words, when not by the
    /// paper's rule.
    pub fn auto_keyframe_note(&self) -> Option<&'static str> {
        let rule = self.analysis.as_ref()?.auto_keyframe_rule;
        (rule != AutoKeyframeRule::Paper).then(|| rule.describe())
    }

    /// The keyframe that is measured: the override, else the automatic one.
    pub fn keyframe(&self) -> Option<(usize, KeyframeSource)> {
        match self.annotations.keyframe_override {
            Some(k) => Some((k, KeyframeSource::Manual)),
            None => self
                .analysis
                .as_ref()
                .and_then(|a| a.auto_keyframe)
                .map(|k| (k, KeyframeSource::Auto)),
        }
    }

    fn edit(&mut self, f: impl FnOnce(&mut Annotations)) -> Result<(), SidecarError> {
        let before = self.annotations.clone();
        f(&mut self.annotations);
        if self.annotations != before {
            self.undo.push(before);
            self.save()?;
        }
        Ok(())
    }

    fn save(&mut self) -> Result<(), SidecarError> {
        if self.deferred_save {
            self.unsaved = true;
            return Ok(());
        }
        match &self.video {
            Some(v) => sidecar::save(v, &self.annotations),
            None => Ok(()),
        }
    }

    /// The annotations to write when only the kept field of view changed since
    /// the last call (with deferred saving), for a write whose failure is not shown.
    pub fn take_cache_unsaved(&mut self) -> Option<(PathBuf, Annotations)> {
        if !std::mem::take(&mut self.cache_unsaved) {
            return None;
        }
        Some((self.video.clone()?, self.annotations.clone()))
    }

    /// The annotations to write, when edits were deferred since the last call.
    pub fn take_unsaved(&mut self) -> Option<(PathBuf, Annotations)> {
        // They hold the kept field of view too.
        self.cache_unsaved &= !self.unsaved;
        if !std::mem::take(&mut self.unsaved) {
            return None;
        }
        Some((self.video.clone()?, self.annotations.clone()))
    }

    /// Sets the tracking start at the current frame.
    ///
    /// # Errors
    /// [`SidecarError`] when the sidecar cannot be saved.
    pub fn set_tracking_start_here(&mut self) -> Result<(), SidecarError> {
        let f = self.current;
        self.edit(|a| a.tracking_start = Some(f))
    }

    /// Drops the clinician's tracking start: the setting's start applies again
    /// (frame 0, or the automatic start).
    ///
    /// # Errors
    /// [`SidecarError`] when the sidecar cannot be saved.
    pub fn clear_tracking_start(&mut self) -> Result<(), SidecarError> {
        self.edit(|a| a.tracking_start = None)
    }

    /// The tracking start to show: the clinician's, else the analysis's, and
    /// where it came from (`user`, `default`, `auto: …`).
    pub fn tracking_start(&self) -> (usize, String) {
        match (self.annotations.tracking_start, &self.analysis) {
            (Some(f), _) => (f, "user".into()),
            (None, Some(a)) => (a.tracking_start, a.tracking_start_source.describe()),
            (None, None) => (0, "default".into()),
        }
    }

    /// Overrides the keyframe with the current frame.
    ///
    /// # Errors
    /// [`SidecarError`] when the sidecar cannot be saved.
    pub fn override_keyframe_here(&mut self) -> Result<(), SidecarError> {
        let f = self.current;
        self.edit(|a| a.keyframe_override = Some(f))
    }

    /// Goes back to the automatic keyframe.
    ///
    /// # Errors
    /// [`SidecarError`] when the sidecar cannot be saved.
    pub fn clear_keyframe_override(&mut self) -> Result<(), SidecarError> {
        self.edit(|a| a.keyframe_override = None)
    }

    /// Marks the start of the optimal keyframe interval at the current frame.
    ///
    /// # Errors
    /// [`SidecarError`] when the sidecar cannot be saved.
    pub fn interval_start_here(&mut self) -> Result<(), SidecarError> {
        let f = self.current;
        self.edit(|a| {
            let end = a.optimal_interval.map_or(f, |[_, b]| b.max(f));
            a.optimal_interval = Some([f, end]);
        })
    }

    /// Marks the end of the optimal keyframe interval at the current frame.
    ///
    /// # Errors
    /// [`SidecarError`] when the sidecar cannot be saved.
    pub fn interval_end_here(&mut self) -> Result<(), SidecarError> {
        let f = self.current;
        self.edit(|a| {
            let start = a.optimal_interval.map_or(f, |[s, _]| s.min(f));
            a.optimal_interval = Some([start, f]);
        })
    }

    /// Picks another depth for the stenosis or the reference section.
    ///
    /// # Errors
    /// [`SidecarError`] when the sidecar cannot be saved.
    pub fn override_section(
        &mut self,
        stenosis_depth: Option<f64>,
        reference_depth: Option<f64>,
    ) -> Result<(), SidecarError> {
        self.edit(|a| {
            if stenosis_depth.is_some() {
                a.section_override.stenosis_depth = stenosis_depth;
            }
            if reference_depth.is_some() {
                a.section_override.reference_depth = reference_depth;
            }
        })
    }

    /// Sets the field of view given by hand (`None` detects it), kept in the sidecar.
    ///
    /// # Errors
    /// [`SidecarError`] when the sidecar cannot be saved.
    pub fn set_fov(&mut self, spec: Option<FovSpec>) -> Result<(), SidecarError> {
        self.edit(|a| a.fov = spec.map(|s| s.to_string()))
    }

    /// Sets the calibration file used for this video (kept in the sidecar).
    ///
    /// # Errors
    /// [`SidecarError`] when the sidecar cannot be saved.
    pub fn set_calibration(&mut self, path: Option<PathBuf>) -> Result<(), SidecarError> {
        self.edit(|a| a.calibration = path)
    }

    /// Undoes the last annotation edit; false when there is nothing to undo.
    ///
    /// # Errors
    /// [`SidecarError`] when the sidecar cannot be saved.
    pub fn undo(&mut self) -> Result<bool, SidecarError> {
        match self.undo.pop() {
            Some(prev) => {
                self.annotations = prev;
                self.save()?;
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// The annotations as a dataset `gt.json` (the phantom format's fields that
    /// a clinician annotates, plus the measured PSA and PSD when there are any).
    pub fn export_gt(&self, patient: Option<&str>) -> serde_json::Value {
        let m = self.analysis.as_ref().and_then(|a| a.measurement().ok());
        serde_json::json!({
            "patient": patient,
            "keyframe_interval": self.annotations.optimal_interval,
            "psa": m.map(|m| m.psa),
            "psd": m.map(|m| m.psd),
            "tracking_start": self.annotations.tracking_start,
            "keyframe": self.keyframe().map(|k| k.0),
            "source": "stenoscope review annotations",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edits_are_saved_restored_and_undone() {
        let dir = tempfile::tempdir().unwrap();
        let video = dir.path().join("p.mp4");
        let mut r = Review::open(&video, 100, 25.0).unwrap();
        r.seek(12);
        r.set_tracking_start_here().unwrap();
        r.step(10);
        r.override_keyframe_here().unwrap();
        assert_eq!(r.keyframe(), Some((22, KeyframeSource::Manual)));
        r.step(-1);
        r.interval_start_here().unwrap();
        r.step(30);
        r.interval_end_here().unwrap();
        assert_eq!(r.annotations.optimal_interval, Some([21, 51]));
        assert!((r.time_s() - 51.0 / 25.0).abs() < 1e-12);
        // Reopened: everything is back.
        let again = Review::open(&video, 100, 25.0).unwrap();
        assert_eq!(again.annotations, r.annotations);
        // Undo, twice, and the sidecar follows.
        assert!(r.undo().unwrap());
        assert_eq!(r.annotations.optimal_interval, Some([21, 21]));
        assert!(r.undo().unwrap());
        assert_eq!(r.annotations.optimal_interval, None);
        assert_eq!(Review::open(&video, 100, 25.0).unwrap().annotations.optimal_interval, None);
        r.clear_keyframe_override().unwrap();
        assert_eq!(r.keyframe(), None, "no analysis yet: no auto keyframe");
        r.step(-1000);
        assert_eq!(r.current, 0);
        r.step(1000);
        assert_eq!(r.current, 99);
        let gt = r.export_gt(Some("B"));
        assert_eq!(gt["patient"], "B");
        assert!(gt["psa"].is_null());
    }
}
