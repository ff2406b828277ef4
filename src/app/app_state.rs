//! The whole state of the review app, egui-free: what eframe persists (the
//! settings, the overlay toggles, the recent files, the report fields) and,
//! skipped by serde, the open procedure with its review, its frame server and
//! its background jobs. The window only draws this and calls its methods, so
//! tests drive the app through it without a window.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::frames::{FrameRequest, FrameServer, OverlaySpec, Shown};
use super::jobs::{self, Job, JobError, JobOptions, Opened, Saver};
use super::sidecar::SidecarError;
use super::state::{Analysed, OverlayToggles, Review};
use crate::pipeline::fov::FovSpec;
use crate::render::offscreen::View;
use crate::workflow::TrackingStart;
use crate::workflow::analyze::{DEFAULT_START, LightChoice};
use crate::workflow::keyframe::KeyframeParams;

/// The patient header over the frame, for a DICOM study.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PatientHeader {
    /// Name, ID, study date and description, as one line.
    Shown(String),
    /// The clinician hid it.
    Hidden,
}

/// The open procedure: its review, frames and jobs.
pub struct OpenProcedure {
    pub review: Review,
    pub frames: FrameServer,
    /// The running analysis.
    pub job: Option<Job<Analysed>>,
    /// A running export (report or annotations): it answers with the file written.
    pub export: Option<Job<PathBuf>>,
    /// A calibration being checked before it is kept for this video.
    pub calibration_check: Option<Job<PathBuf>>,
    /// Writes the annotation sidecar off the UI thread.
    pub saver: Saver,
    /// The field-of-view spec as the clinician types it (applied with [`AppState::apply_fov`]).
    pub fov_text: String,
}

/// Everything the app knows.
#[derive(Serialize, Deserialize)]
#[serde(default)]
pub struct AppState {
    pub overlay: OverlayToggles,
    pub recent: Vec<PathBuf>,
    pub depth_model: Option<PathBuf>,
    /// The light the photometric depth inverts: found from the procedure (the
    /// default) or the calibration's as declared.
    pub light: LightChoice,
    pub color_by_depth: bool,
    pub params: KeyframeParams,
    /// Where tracking starts when the video's sidecar sets no start (the
    /// clinician's "set tracking start here" overrides it).
    pub start: TrackingStart,
    /// The calibration chosen for each video (also kept in the video's sidecar).
    pub calibrations: BTreeMap<PathBuf, PathBuf>,
    /// Report fields, as the clinician types them.
    pub label: String,
    pub operator: String,
    /// Show a DICOM study's patient header (the clinician can hide it).
    pub show_patient: bool,
    /// Print the patient ID and study date on the report.
    pub report_patient: bool,
    #[serde(skip)]
    pub open: Option<OpenProcedure>,
    /// A procedure being opened.
    #[serde(skip)]
    pub opening: Option<Job<Opened>>,
    /// The last error opening a file.
    #[serde(skip)]
    pub error: Option<String>,
    /// The last export written, to confirm it.
    #[serde(skip)]
    pub notice: Option<String>,
    #[serde(skip)]
    pub playing: bool,
    /// Which section a click on the area profile sets.
    #[serde(skip)]
    pub pick_reference: bool,
    /// The 3D view's orbit, zoom and pan.
    #[serde(skip)]
    pub view: View,
}

impl Default for AppState {
    fn default() -> Self {
        Self {
            overlay: OverlayToggles::default(),
            recent: Vec::new(),
            depth_model: None,
            light: LightChoice::default(),
            color_by_depth: false,
            params: KeyframeParams::default(),
            start: TrackingStart::Default,
            calibrations: BTreeMap::new(),
            label: "unlabelled".into(),
            operator: "unlabelled".into(),
            show_patient: true,
            report_patient: false,
            open: None,
            opening: None,
            error: None,
            notice: None,
            playing: false,
            pick_reference: false,
            view: View::default(),
        }
    }
}

impl AppState {
    pub fn job_options(&self) -> JobOptions {
        JobOptions {
            params: self.params,
            depth_model: self.depth_model.clone(),
            light: self.light,
            start: self.start,
        }
    }

    /// Whether the light is found from the procedure (the settings' switch).
    pub fn finds_light(&self) -> bool {
        self.light == LightChoice::SelfCalibrated
    }

    /// Finds the light from the procedure, or takes the calibration's as declared.
    pub fn find_light(&mut self, on: bool) {
        self.light = if on { LightChoice::SelfCalibrated } else { LightChoice::Declared };
    }

    /// The tracking-start setting's choices for the settings panel: (label, chosen).
    pub fn start_choices(&self) -> Vec<(String, bool)> {
        let default = match DEFAULT_START {
            TrackingStart::Frame(f) => format!("default (frame {f})"),
            _ => "default (auto)".into(),
        };
        [TrackingStart::Default, TrackingStart::Auto, TrackingStart::Frame(0)]
            .iter()
            .zip([
                default,
                "auto: where the scope faces the glottis".into(),
                "frame 0 (the paper's)".into(),
            ])
            .map(|(t, label)| (label, *t == self.start))
            .collect()
    }

    /// Picks the `i`-th of [`Self::start_choices`].
    pub fn choose_start(&mut self, i: usize) {
        self.start = match i {
            1 => TrackingStart::Auto,
            2 => TrackingStart::Frame(0),
            _ => TrackingStart::Default,
        };
    }

    /// Starts opening a procedure (the embedded demo when `None`); once open it
    /// is analysed. On failure the previous one stays open and the error is shown.
    pub fn open_file(&mut self, path: Option<&Path>) {
        self.opening = Some(jobs::open(path.map(Path::to_path_buf)));
    }

    fn opened(&mut self, opened: Opened) {
        let Opened { path, source, mut review } = opened;
        review.overlay = self.overlay;
        review.deferred_save = true;
        if review.annotations.calibration.is_none()
            && let Some(c) = self.calibrations.get(&path)
        {
            review.annotations.calibration = Some(c.clone());
        }
        let job = Some(jobs::analyse(path.clone(), review.annotations.clone(), self.job_options()));
        let fov_text = review.annotations.fov.clone().unwrap_or_else(|| "auto".into());
        let frames = FrameServer::start(source);
        frames.pause_background(job.is_some());
        // Dropping the previous procedure cancels its jobs and finishes its writes.
        self.open = Some(OpenProcedure {
            review,
            frames,
            job,
            export: None,
            calibration_check: None,
            saver: Saver::start(),
            fov_text,
        });
        self.error = None;
        self.recent.retain(|p| p != &path);
        self.recent.insert(0, path);
        self.recent.truncate(8);
    }

    /// Analyses the open procedure again (annotations or settings changed).
    pub fn reanalyse(&mut self) {
        let options = self.job_options();
        if let Some(o) = self.open.as_mut()
            && let Some(v) = o.review.video.clone()
        {
            o.job = Some(jobs::analyse(v, o.review.annotations.clone(), options));
        }
    }

    /// Applies an annotation edit: queues the sidecar write and analyses again,
    /// or shows its error.
    pub fn edited(&mut self, r: Result<(), SidecarError>) {
        match r {
            Ok(()) => {
                if let Some(o) = self.open.as_mut()
                    && let Some((video, a)) = o.review.take_unsaved()
                {
                    o.saver.save(video, a);
                }
                self.reanalyse();
            }
            Err(e) => self.show_review_error(e.to_string()),
        }
    }

    /// Applies the typed field-of-view spec (`auto` detects it) and analyses again.
    pub fn apply_fov(&mut self) {
        let Some(o) = self.open.as_mut() else { return };
        match o.fov_text.trim().parse::<FovSpec>() {
            Ok(FovSpec::Auto) => {
                let r = o.review.set_fov(None);
                self.edited(r);
            }
            Ok(spec) => {
                let r = o.review.set_fov(Some(spec));
                self.edited(r);
            }
            Err(e) => o.review.error = Some(e.to_string()),
        }
    }

    /// The warning to show when the analysis' field of view is uncertain.
    pub fn fov_warning(&self) -> Option<String> {
        let a = self.open.as_ref()?.review.analysis.as_ref()?;
        a.fov.is_low_confidence().then(|| {
            format!(
                "The field of view was found with low confidence ({:.2}). Check the white \
                 outline on the frame; if it is wrong, type the field of view under \
                 Keyframe → Field of view (circle:cx,cy,r, polygon:x1,y1,x2,y2,… or mask:PNG, \
                 or none for the whole frame) and apply it.",
                a.fov.confidence
            )
        })
    }

    fn show_review_error(&mut self, e: String) {
        if let Some(o) = self.open.as_mut() {
            o.review.error = Some(e);
        }
    }

    /// Collects finished jobs; true while work is still running.
    pub fn poll(&mut self) -> bool {
        if let Some(r) = self.opening.as_mut().and_then(Job::take) {
            self.opening = None;
            match r {
                Ok(opened) => self.opened(opened),
                Err(e) => self.error = Some(e.to_string()),
            }
        }
        let Some(o) = self.open.as_mut() else { return self.busy() };
        // The proxies' background pass waits for the measurement.
        o.frames.pause_background(o.job.is_some());
        if let Some(e) = o.saver.error() {
            o.review.error = Some(e.to_string());
        }
        if let Some(r) = o.job.as_mut().and_then(Job::take) {
            o.job = None;
            match r {
                Ok(a) => {
                    o.review.set_analysis(a);
                    if let Some((video, a)) = o.review.take_cache_unsaved() {
                        o.saver.save_quietly(video, a);
                    }
                }
                Err(e) => o.review.error = Some(e.to_string()),
            }
        }
        if let Some(r) = o.export.as_mut().and_then(Job::take) {
            o.export = None;
            match r {
                Ok(p) => self.notice = Some(format!("written: {}", p.display())),
                Err(e) => o.review.error = Some(e.to_string()),
            }
        }
        if let Some(r) = o.calibration_check.as_mut().and_then(Job::take) {
            o.calibration_check = None;
            match r {
                Ok(p) => {
                    if let Some(v) = o.review.video.clone() {
                        self.calibrations.insert(v, p.clone());
                    }
                    let saved = o.review.set_calibration(Some(p));
                    self.edited(saved);
                }
                Err(e) => o.review.error = Some(e.to_string()),
            }
        }
        self.busy()
    }

    /// True while an analysis, an export or a frame is on its way.
    pub fn busy(&self) -> bool {
        self.opening.is_some()
            || self.open.as_ref().is_some_and(|o| {
                o.job.is_some()
                    || o.export.is_some()
                    || o.calibration_check.is_some()
                    || o.frames.busy()
                    || o.saver.busy()
            })
    }

    /// Asks the frame server for the frame at the playhead, with the overlay
    /// of the latest analysis (its FOV and thresholds); returns a drawn frame
    /// when one arrived: the frame's proxy first when the full frame takes a
    /// while, then the full frame ([`super::frames::Picture::resolution`]).
    pub fn frame(&mut self) -> Option<Shown> {
        let o = self.open.as_mut()?;
        let r = &o.review;
        let overlay = r.analysis.as_ref().map(|a| OverlaySpec {
            fov: std::sync::Arc::new(a.fov.clone()),
            segment: a.params.segment,
            toggles: r.overlay,
            generation: r.generation,
        });
        let track = r
            .analysis
            .as_ref()
            .and_then(|a| a.per_frame.iter().find(|f| f.frame == r.current))
            .and_then(|f| f.track);
        o.frames.set_playing(self.playing);
        o.frames.request(FrameRequest { index: r.current, track, overlay });
        o.frames.poll()
    }

    /// Starts writing the PDF report of the current analysis to `path`.
    pub fn export_report(&mut self, path: PathBuf) {
        let (label, operator) = (self.label.clone(), self.operator.clone());
        let include_patient = self.report_patient;
        let Some(o) = self.open.as_mut() else { return };
        match o.review.analysis.clone() {
            Some(a) => {
                o.export = Some(jobs::export_report(a, label, operator, include_patient, path));
            }
            None => o.review.error = Some("no analysis yet".into()),
        }
    }

    /// Writes the PDF report now (tests and headless use).
    ///
    /// # Errors
    /// [`JobError`] saying why no report could be written.
    pub fn export_report_to(&self, path: &Path) -> Result<(), JobError> {
        let a = self
            .open
            .as_ref()
            .and_then(|o| o.review.analysis.as_ref())
            .ok_or(JobError::Export("no analysis yet".into()))?;
        jobs::write_report(
            a,
            &crate::report::ReportMeta {
                label: &self.label,
                operator: &self.operator,
                include_patient: self.report_patient,
            },
            path,
        )
    }

    /// The patient header of a DICOM study: `None` for other inputs; the
    /// values only while the header is shown.
    pub fn patient_header(&self) -> Option<PatientHeader> {
        let study = self.open.as_ref()?.review.study.as_ref()?;
        Some(if self.show_patient {
            let or_dash = |v: &str| if v.is_empty() { "—".to_string() } else { v.to_string() };
            PatientHeader::Shown(format!(
                "Patient: {}    ID: {}    Study date: {}    {}",
                or_dash(&study.patient_name.replace('^', " ")),
                or_dash(&study.patient_id),
                or_dash(&crate::io::dicom::format_date(&study.study_date)),
                study.study_description
            ))
        } else {
            PatientHeader::Hidden
        })
    }

    /// Starts writing the annotations as a dataset `gt.json` to `path`.
    pub fn export_gt(&mut self, path: PathBuf) {
        if let Some(o) = self.open.as_mut() {
            o.export = Some(jobs::export_json(o.review.export_gt(None), path));
        }
    }

    /// Starts checking `path` as this video's calibration; it is kept and the
    /// procedure analysed again when it loads.
    pub fn choose_calibration(&mut self, path: PathBuf) {
        if let Some(o) = self.open.as_mut() {
            o.calibration_check = Some(jobs::check_calibration(path));
        }
    }

    /// Moves the playhead one frame while playing; false at the end.
    pub fn advance(&mut self) -> bool {
        let Some(o) = self.open.as_mut() else { return false };
        let before = o.review.current;
        o.review.step(1);
        o.review.current != before
    }
}
