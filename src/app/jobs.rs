//! Background work of the review app, off the UI thread: the analysis (through
//! the one service, [`crate::workflow::analyze()`]), the report export and the
//! annotations export. Each job runs on a worker thread, reports progress, and
//! is cancelled when dropped (opening another file drops the running one).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc};

use super::sidecar::{self, Annotations, SidecarError};
use super::state::{Analysed, Review};
use crate::io::calib;
use crate::io::{FrameSource, SourceError};
use crate::pipeline::fov::FovSpec;
use crate::render::offscreen::Scene;
use crate::report::{self, ReportError, ReportMeta, scene};
use crate::workflow::analyze::{AnalysisError, BAND_FRAMES, DepthChoice, LightChoice, Stage};
use crate::workflow::keyframe::KeyframeParams;
use crate::workflow::{ProcedureAnalysis, Request, TrackingStart};

impl From<AnalysisError> for JobError {
    fn from(e: AnalysisError) -> Self {
        match e {
            AnalysisError::NoCalibration { input } => Self::NoCalibration { input },
            e => Self::Analysis(e),
        }
    }
}

/// Why a job of the app failed; every message names the file at fault.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Analysis(AnalysisError),
    /// The analysis's own message tells the command line's flag.
    #[error(
        "{}: no calibration: choose one under Settings (Choose calibration…), or put calib.json beside the video (calib.json or vicalib XML)",
        .input.display()
    )]
    NoCalibration { input: PathBuf },
    #[error(transparent)]
    Report(#[from] ReportError),
    #[error(transparent)]
    Dicom(#[from] report::dicom::DicomError),
    #[error("{}: cannot write: {source}", .path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error(transparent)]
    Sidecar(#[from] SidecarError),
    #[error("{0}")]
    Demo(String),
    #[error("cannot export the annotations: {0}")]
    Export(String),
    #[error("the background work stopped unexpectedly")]
    Stopped,
}

/// How the app analyses: step-1 parameters and the depth model (photometric when `None`).
#[derive(Clone, Debug, Default)]
pub struct JobOptions {
    pub params: KeyframeParams,
    pub depth_model: Option<PathBuf>,
    pub light: LightChoice,
    /// The tracking start when the annotations set none.
    pub start: TrackingStart,
}

/// A running job with progress: (what, done, total).
pub struct Job<T> {
    progress: Arc<Mutex<(&'static str, usize, usize)>>,
    cancel: Arc<AtomicBool>,
    rx: mpsc::Receiver<Result<T, JobError>>,
    result: Option<Result<T, JobError>>,
}

impl<T: Send + 'static> Job<T> {
    /// Runs `work` on a worker thread; it reports progress through its first argument.
    pub fn run(
        work: impl FnOnce(
            &(dyn Fn(&'static str, usize, usize) + Sync),
            &AtomicBool,
        ) -> Result<T, JobError>
        + Send
        + 'static,
    ) -> Self {
        let (tx, rx) = mpsc::channel();
        let progress = Arc::new(Mutex::new(("starting", 0, 0)));
        let cancel = Arc::new(AtomicBool::new(false));
        let (p, c) = (progress.clone(), cancel.clone());
        std::thread::spawn(move || {
            let report = |what, done, total| {
                *p.lock().unwrap_or_else(|e| e.into_inner()) = (what, done, total)
            };
            let _ = tx.send(work(&report, &c));
        });
        Self { progress, cancel, rx, result: None }
    }

    /// What the job is doing, and how far it is: (what, done, total).
    pub fn progress(&self) -> (&'static str, usize, usize) {
        *self.progress.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The result once the job has finished (without blocking).
    pub fn poll(&mut self) -> Option<&Result<T, JobError>> {
        if self.result.is_none() {
            match self.rx.try_recv() {
                Ok(r) => self.result = Some(r),
                Err(mpsc::TryRecvError::Disconnected) => self.result = Some(Err(JobError::Stopped)),
                Err(mpsc::TryRecvError::Empty) => {}
            }
        }
        self.result.as_ref()
    }

    /// Takes the result once the job has finished (without blocking).
    pub fn take(&mut self) -> Option<Result<T, JobError>> {
        self.poll();
        self.result.take()
    }

    /// Blocks until the job has finished (tests and headless use).
    ///
    /// # Errors
    /// The job's error.
    pub fn wait(mut self) -> Result<T, JobError> {
        if let Some(r) = self.result.take() {
            return r;
        }
        self.rx.recv().unwrap_or(Err(JobError::Stopped))
    }

    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }
}

impl<T> Drop for Job<T> {
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
    }
}

/// The service request for the app: the whole procedure (the timeline shows
/// every frame), the clinician's annotations, the settings.
pub fn request(video: &Path, a: &Annotations, o: &JobOptions) -> Request {
    Request {
        calibration: a.calibration.clone(),
        start: a.tracking_start.map_or(o.start, TrackingStart::Frame),
        keyframe: a.keyframe_override,
        to_end: true,
        params: o.params,
        depth: o.depth_model.clone().map_or(DepthChoice::Photometric, DepthChoice::Onnx),
        light: o.light,
        sections: a.section_override,
        band: BAND_FRAMES,
        // The sidecar's spec was checked when it was loaded or set.
        fov: a.fov.as_deref().and_then(|s| s.parse().ok()).unwrap_or(FovSpec::Auto),
        known_fov: a.fov_detected.as_ref().and_then(|d| d.valid_for(video)),
        ..Request::new(video)
    }
}

/// The 3D scenes of an analysis' frame measured, coloured by the image and by depth.
fn scenes(a: &ProcedureAnalysis) -> Option<[Arc<Scene>; 2]> {
    let fa = a.measured.as_ref()?.frame.as_ref()?;
    let m = fa.measurement.as_ref().ok();
    let camera = a.calibration.as_ref().map(|c| &c.1.camera);
    let by = |depth| Arc::new(scene::build(&fa.cloud, &fa.frame, m, depth, camera));
    Some([by(false), by(true)])
}

/// Starts analysing `video` with the clinician's annotations and `options`.
pub fn analyse(video: PathBuf, annotations: Annotations, options: JobOptions) -> Job<Analysed> {
    let req = request(&video, &annotations, &options);
    Job::run(move |report, cancel| {
        let progress = |stage: Stage, done, total| {
            let what = match stage {
                Stage::Keyframe => "tracking",
                Stage::Measure => "measuring the band, its median frame and light readings",
            };
            report(what, done, total);
        };
        let analysis = crate::workflow::analyze(&req, &progress, cancel)?;
        report("3D model", 0, 1);
        let scenes = scenes(&analysis);
        Ok(Analysed { analysis: Arc::new(analysis), scenes })
    })
}

/// Writes the PDF report of `analysis` to `path`, atomically: as a DICOM
/// Encapsulated PDF when `path` ends in `.dcm` (in the source's study when it
/// is DICOM, else a new one), else as a PDF file.
///
/// # Errors
/// [`JobError`] naming what failed.
pub fn write_report(
    analysis: &ProcedureAnalysis,
    meta: &ReportMeta<'_>,
    path: &Path,
) -> Result<(), JobError> {
    let (bytes, _date) = report::build(analysis, meta)?;
    if named_dcm(path) {
        let out = report::dicom::Outputs { pdf: Some(path), ..Default::default() };
        report::dicom::file(analysis, &bytes, &out)?;
        return Ok(());
    }
    write_atomically(path, &bytes)
}

/// True when `path` names a DICOM file (`.dcm`, any case).
pub fn named_dcm(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("dcm"))
}

/// Starts writing the PDF report of `analysis` to `path`; `include_patient`
/// prints a DICOM input's patient ID and study date.
pub fn export_report(
    analysis: Arc<ProcedureAnalysis>,
    label: String,
    operator: String,
    include_patient: bool,
    path: PathBuf,
) -> Job<PathBuf> {
    Job::run(move |report, _| {
        report("writing the report", 0, 1);
        let meta = ReportMeta { label: &label, operator: &operator, include_patient };
        write_report(&analysis, &meta, &path)?;
        Ok(path)
    })
}

/// Starts writing `value` (the annotations as gt.json) to `path`.
pub fn export_json(value: serde_json::Value, path: PathBuf) -> Job<PathBuf> {
    Job::run(move |_, _| {
        let text =
            serde_json::to_string_pretty(&value).map_err(|e| JobError::Export(e.to_string()))?;
        write_atomically(&path, text.as_bytes())?;
        Ok(path)
    })
}

/// Checks a calibration file before it is kept for a video (a worker thread's job).
pub fn check_calibration(path: PathBuf) -> Job<PathBuf> {
    Job::run(move |_, _| {
        calib::load(&path).map_err(AnalysisError::from)?;
        Ok(path)
    })
}

/// No half-written export: see [`crate::io::atomic`].
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), JobError> {
    crate::io::atomic::write(path, bytes)
        .map_err(|source| JobError::Write { path: path.to_path_buf(), source })
}

/// A procedure opened off the UI thread: its frames and its review (the sidecar restored).
pub struct Opened {
    pub path: PathBuf,
    pub source: Box<dyn FrameSource>,
    pub review: Review,
}

/// Starts opening `path`, or the embedded demo when `None` (written out first).
pub fn open(path: Option<PathBuf>) -> Job<Opened> {
    Job::run(move |report, _| {
        report("opening", 0, 1);
        let path = match path {
            Some(p) => p,
            None => super::demo::procedure().map_err(JobError::Demo)?,
        };
        let source = crate::io::open(&path)?;
        let info = source.info().clone();
        let mut review = Review::open(&path, info.frames, info.fps)?;
        review.study = info.study;
        Ok(Opened { path, source, review })
    })
}

/// The writer of the annotation sidecars: one thread that writes them in the
/// order they were edited, so the newest always wins, and that finishes every
/// queued write before it is dropped (no annotation is lost when the window
/// closes or another procedure opens).
pub struct Saver {
    /// The video, its annotations, and whether a failure is reported.
    tx: Option<mpsc::Sender<(PathBuf, Annotations, bool)>>,
    errors: mpsc::Receiver<SidecarError>,
    queued: Arc<std::sync::atomic::AtomicUsize>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Saver {
    pub fn start() -> Self {
        let (tx, rx) = mpsc::channel::<(PathBuf, Annotations, bool)>();
        let (etx, errors) = mpsc::channel();
        let queued = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let q = queued.clone();
        let thread = std::thread::spawn(move || {
            for (video, a, report) in rx {
                if let Err(e) = sidecar::save(&video, &a)
                    && report
                {
                    let _ = etx.send(e);
                }
                q.fetch_sub(1, Ordering::SeqCst);
            }
        });
        Self { tx: Some(tx), errors, queued, thread: Some(thread) }
    }

    /// Queues the annotations of `video` for writing; a failure is reported by [`Saver::error`].
    pub fn save(&self, video: PathBuf, a: Annotations) {
        self.queue(video, a, true);
    }

    /// Queues annotations whose only change is what the app keeps for itself
    /// (the detected field of view): a failure, such as a read-only archive,
    /// only means detecting again next time, and is not reported.
    pub fn save_quietly(&self, video: PathBuf, a: Annotations) {
        self.queue(video, a, false);
    }

    fn queue(&self, video: PathBuf, a: Annotations, report: bool) {
        if let Some(tx) = &self.tx {
            self.queued.fetch_add(1, Ordering::SeqCst);
            if tx.send((video, a, report)).is_err() {
                self.queued.fetch_sub(1, Ordering::SeqCst);
            }
        }
    }

    /// A write that failed since the last call.
    pub fn error(&self) -> Option<SidecarError> {
        self.errors.try_recv().ok()
    }

    /// True while writes are queued.
    pub fn busy(&self) -> bool {
        self.queued.load(Ordering::SeqCst) > 0
    }
}

impl Drop for Saver {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
