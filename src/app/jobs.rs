//! Background analysis: step 1 over the whole procedure and step 2 at the
//! keyframe run on a worker thread that reports progress; the window never
//! blocks, and opening another file cancels the running job (dropping it does).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

use super::sidecar::Annotations;
use super::state::Analysis;
use crate::io::{self, calib};
use crate::pipeline::depth::{DepthEstimator, Photometric};
use crate::pipeline::stenosis::{self, MeasureParams};
use crate::workflow::step1::{self, Step1Options, Step1Params};
use crate::workflow::step2;

/// Half-width of the repeatability band, frames.
pub const BAND_HALF: usize = 10;

/// A running analysis.
pub struct Job {
    done: Arc<AtomicUsize>,
    total: Arc<AtomicUsize>,
    cancel: Arc<AtomicBool>,
    rx: mpsc::Receiver<Result<Analysis, String>>,
    result: Option<Result<Analysis, String>>,
}

/// How the app analyses: step-1 parameters and the depth model (photometric when `None`).
#[derive(Clone, Debug, Default)]
pub struct JobOptions {
    pub params: Step1Params,
    pub depth_model: Option<PathBuf>,
}

fn analyze(video: &Path, a: &Annotations, o: &JobOptions, done: &AtomicUsize, total: &AtomicUsize, cancel: &AtomicBool) -> Result<Analysis, String> {
    let cal_path = calib::find_for(video, a.calibration.as_deref()).ok_or_else(|| format!("{}: no calibration (calib.json beside the video, or set one)", video.display()))?;
    let cal = calib::load(&cal_path).map_err(|e| e.to_string())?;
    let mut src = io::open(video).map_err(|e| e.to_string())?;
    let (w, h) = (src.info().width, src.info().height);
    let camera = cal.camera.for_size(w, h).map_err(|e| format!("{}: {e}", cal_path.display()))?;
    let fov = cal.fov_spec(w);
    let opts = Step1Options { start: a.tracking_start.unwrap_or(0), stop_at_keyframe: false, fov, ..Step1Options::default() };
    let params = o.params;
    total.store(src.info().frames, Ordering::Relaxed);
    let s1 = step1::run(src.as_mut(), &params, &opts, &|d, _| done.store(d, Ordering::Relaxed), cancel).map_err(|e| e.to_string())?;
    let keyframe = a.keyframe_override.or(s1.keyframe);
    let mut depth: Box<dyn DepthEstimator> = match &o.depth_model {
        Some(p) => Box::new(io::onnx_depth::OnnxDepth::load(p).map_err(|e| e.to_string())?),
        None => Box::new(Photometric::new(cal.light)),
    };
    let mp = MeasureParams::default();
    let (measurement, frame, band) = match keyframe {
        None => (Err("no keyframe: the track never ended; set one by hand".to_string()), None, None),
        Some(k) => {
            let mut fa = step2::analyze_frame(src.as_mut(), k, &camera, &s1.fov, &params.segment, depth.as_mut(), &mp).map_err(|e| e.to_string())?;
            let o = a.section_override;
            if let Ok(m) = &fa.measurement
                && (o.stenosis_depth.is_some() || o.reference_depth.is_some())
            {
                fa.measurement = stenosis::with_overrides(m, o.stenosis_depth, o.reference_depth, &mp);
            }
            let measurement = fa.measurement.clone().map_err(|e| e.to_string());
            let band = if measurement.is_ok() && !cancel.load(Ordering::Relaxed) {
                step2::band(src.as_mut(), k, BAND_HALF, &camera, &s1.fov, &params.segment, depth.as_mut(), &mp, &|_, _| {}).ok().flatten()
            } else {
                None
            };
            (measurement, Some(fa), band)
        }
    };
    Ok(Analysis {
        per_frame: s1.per_frame,
        auto_keyframe: s1.keyframe,
        keyframe,
        measurement,
        depth_model: depth.name(),
        frame,
        band,
        fov: Some(s1.fov),
        calibration: Some(cal_path),
    })
}

impl Job {
    /// Starts analysing `video` with the clinician's annotations and the default options.
    pub fn spawn(video: PathBuf, annotations: Annotations) -> Self {
        Self::spawn_with(video, annotations, JobOptions::default())
    }

    /// Starts analysing `video` with the clinician's annotations and `options`.
    pub fn spawn_with(video: PathBuf, annotations: Annotations, options: JobOptions) -> Self {
        let (tx, rx) = mpsc::channel();
        let (done, total, cancel) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicUsize::new(0)), Arc::new(AtomicBool::new(false)));
        let (d, t, c) = (done.clone(), total.clone(), cancel.clone());
        std::thread::spawn(move || {
            let _ = tx.send(analyze(&video, &annotations, &options, &d, &t, &c));
        });
        Self { done, total, cancel, rx, result: None }
    }

    /// Frames done and to do.
    pub fn progress(&self) -> (usize, usize) {
        (self.done.load(Ordering::Relaxed), self.total.load(Ordering::Relaxed))
    }

    /// The result once the job has finished (without blocking).
    pub fn poll(&mut self) -> Option<&Result<Analysis, String>> {
        if self.result.is_none() {
            match self.rx.try_recv() {
                Ok(r) => self.result = Some(r),
                Err(mpsc::TryRecvError::Disconnected) => self.result = Some(Err("the analysis stopped unexpectedly".into())),
                Err(mpsc::TryRecvError::Empty) => {}
            }
        }
        self.result.as_ref()
    }

    /// Blocks until the job has finished (tests and headless use).
    pub fn wait(mut self) -> Result<Analysis, String> {
        if let Some(r) = self.result.take() {
            return r;
        }
        self.rx.recv().unwrap_or_else(|_| Err("the analysis stopped unexpectedly".into()))
    }

    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }
}

impl Drop for Job {
    fn drop(&mut self) {
        self.cancel();
    }
}
