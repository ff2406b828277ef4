//! Measuring at a frame (paper step 2): depth, 3D model, sections, PSA/PSD and
//! grade, plus the repeatability band over neighbouring frames.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Instant;

use serde::Serialize;

use crate::io::{FrameSource, SourceError};
use crate::pipeline::camera::Camera;
use crate::pipeline::cloud::Cloud;
use crate::pipeline::depth::{DepthError, DepthEstimator, DepthMap};
use crate::pipeline::fov::FovMask;
use crate::pipeline::frame::RgbFrame;
use crate::pipeline::segment::{self, SegmentError, SegmentParams, Segmentation};
use crate::pipeline::stenosis::{self, DarkRegion, MeasureError, MeasureParams, Measurement};

#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error("{path}: {source}")]
    Segment { path: std::path::PathBuf, source: SegmentError },
    #[error("{path}: frame {frame}: {source}")]
    Depth { path: std::path::PathBuf, frame: usize, source: DepthError },
    #[error("cancelled")]
    Cancelled,
}

/// Stage timings of one measurement, milliseconds.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct MeasureTimings {
    pub decode: f64,
    pub segment: f64,
    pub depth: f64,
    pub cloud: f64,
    pub measure: f64,
}

impl MeasureTimings {
    pub fn total(&self) -> f64 {
        self.decode + self.segment + self.depth + self.cloud + self.measure
    }
}

/// What measuring a frame needs besides the frame and the depth estimator.
#[derive(Clone, Copy, Debug)]
pub struct MeasureContext<'a> {
    /// Intrinsics at the video's size.
    pub camera: &'a Camera,
    pub fov: &'a FovMask,
    /// Step-1 thresholds: the dark region is segmented as step 1 segments it.
    pub segment: &'a SegmentParams,
    pub measure: &'a MeasureParams,
}

/// Everything measured at one frame.
#[derive(Clone, Debug)]
pub struct FrameAnalysis {
    pub frame: RgbFrame,
    /// The frame's step-1 segmentation (lumen, detections, darkest pixel).
    pub segmentation: Segmentation,
    pub depth: DepthMap,
    pub cloud: Cloud,
    /// The measurement, or why this frame is not measurable.
    pub measurement: Result<Measurement, MeasureError>,
    pub timings: MeasureTimings,
}

/// The darkest pixel's component serves as the lumen when it covers at least this share of the FOV.
pub const MIN_DARK_FRACTION: f64 = 0.001;

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Measures one frame.
///
/// # Errors
/// Decoding, segmentation or depth-model errors; an unmeasurable frame is not an
/// error but a [`MeasureError`] in the result.
pub fn measure_frame(
    source: &mut dyn FrameSource,
    index: usize,
    ctx: &MeasureContext<'_>,
    depth: &mut dyn DepthEstimator,
) -> Result<FrameAnalysis, FrameError> {
    let path = source.info().path.clone();
    let t0 = Instant::now();
    let frame = source.frame(index)?;
    measure_decoded(frame, ms(t0), index, &path, ctx, depth)
}

/// Measures frame `index` of the video at `path`, already decoded (in
/// `decode_ms` milliseconds).
///
/// # Errors
/// As [`measure_frame`], less decoding.
pub fn measure_decoded(
    frame: RgbFrame,
    decode_ms: f64,
    index: usize,
    path: &std::path::Path,
    ctx: &MeasureContext<'_>,
    depth: &mut dyn DepthEstimator,
) -> Result<FrameAnalysis, FrameError> {
    let MeasureContext { fov, segment: seg, .. } = *ctx;
    let mut t = MeasureTimings { decode: decode_ms, ..MeasureTimings::default() };
    let t0 = Instant::now();
    let s = segment::lumen(&frame, fov, seg)
        .map_err(|e| FrameError::Segment { path: path.to_path_buf(), source: e })?;
    t.segment = ms(t0);
    let (d, cloud, measurement) = measure_segmented(&frame, &s, index, path, ctx, depth, &mut t)?;
    Ok(FrameAnalysis { frame, segmentation: s, depth: d, cloud, measurement, timings: t })
}

/// What [`measure_segmented`] gives: the depth, the 3D model and the measurement.
pub type Measured = (DepthMap, Cloud, Result<Measurement, MeasureError>);

/// Depth, 3D model and measurement of frame `index`, already decoded and
/// segmented (the sensitivity analysis re-measures one frame with other
/// depth estimators this way).
///
/// # Errors
/// Depth-model errors, naming the file and the frame.
pub fn measure_segmented(
    frame: &RgbFrame,
    s: &Segmentation,
    index: usize,
    path: &std::path::Path,
    ctx: &MeasureContext<'_>,
    depth: &mut dyn DepthEstimator,
    t: &mut MeasureTimings,
) -> Result<Measured, FrameError> {
    let MeasureContext { camera, fov, segment: _, measure: mp } = *ctx;
    let t0 = Instant::now();
    let d = depth.estimate(frame, camera, fov).map_err(|e| FrameError::Depth {
        path: path.to_path_buf(),
        frame: index,
        source: e,
    })?;
    t.depth = ms(t0);
    let t0 = Instant::now();
    let cloud = Cloud::from_depth(&d, camera);
    t.cloud = ms(t0);
    let t0 = Instant::now();
    // The lumen: step 1's qualifying components, else the darkest pixel's own
    // component when a narrow lumen falls below the area rule.
    let min_px = (fov.area_px() as f64 * MIN_DARK_FRACTION) as u64;
    let darkest_px: u64 = s.darkest_runs.iter().map(|r| u64::from(r.x1 - r.x0)).sum();
    let runs = if !s.lumen_runs.is_empty() {
        Some(s.lumen_runs.clone())
    } else if darkest_px >= min_px.max(1) {
        Some(s.darkest_runs.clone())
    } else {
        None
    };
    let measurement = match runs {
        Some(runs) => stenosis::measure(&cloud, &DarkRegion { runs }, camera, mp),
        None => Err(MeasureError::NoDarkRegion),
    };
    t.measure = ms(t0);
    Ok((d, cloud, measurement))
}

/// PSA and PSD over the frames around the keyframe: [min, median, max].
#[derive(Clone, Debug, Serialize)]
pub struct Band {
    pub psa: [f64; 3],
    pub psd: [f64; 3],
    pub frames: [usize; 2],
    /// Frames of the band that were measurable.
    pub measured: usize,
}

fn min_med_max(v: &mut [f64]) -> [f64; 3] {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let med = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
    [v[0], med, v[n - 1]]
}

/// The frames of a band: keyframe − half … keyframe + half, clipped to the video.
#[derive(Clone, Copy, Debug)]
pub struct BandFrames {
    pub keyframe: usize,
    pub half: usize,
    /// The keyframe's (PSA, PSD) when it has been measured already: it is
    /// taken as it is rather than measured a second time.
    pub measured: Option<(f64, f64)>,
}

/// Measures the frames of `frames`. They are decoded on the calling thread,
/// each once: those from the keyframe on first, forward from where the
/// keyframe's own measurement left the decoder, then those before it, forward
/// from the sync sample before the first. One worker per core measures them,
/// each with its own estimator when the estimator forks (else one worker with
/// `depth`). Progress is reported from the calling thread as frames are
/// measured, and `cancel` stops decoding and the workers between frames.
///
/// # Errors
/// As [`measure_frame`]; [`FrameError::Cancelled`] when cancelled.
pub fn band(
    source: &mut dyn FrameSource,
    frames: BandFrames,
    ctx: &MeasureContext<'_>,
    depth: &mut dyn DepthEstimator,
    progress: &dyn Fn(usize, usize),
    cancel: &AtomicBool,
) -> Result<Option<Band>, FrameError> {
    let BandFrames { keyframe, half, measured: known } = frames;
    let n = source.info().frames;
    let path = source.info().path.clone();
    let (a, b) = (keyframe.saturating_sub(half), (keyframe + half).min(n.saturating_sub(1)));
    let total = (b + 1).saturating_sub(a);
    let known = known.filter(|_| (a..=b).contains(&keyframe));
    let mut todo: Vec<usize> = (a..=b).filter(|&f| known.is_none() || f != keyframe).collect();
    // From the keyframe on first: its own measurement left the decoder there,
    // so the workers start at once, and the seek back to the sync sample before
    // the band's first frame is decoded while they measure. The band's figures
    // do not depend on the order.
    todo.sort_by_key(|&f| (f < keyframe, f));
    let threads =
        std::thread::available_parallelism().map_or(1, |t| t.get()).min(todo.len().max(1));
    let mut forks: Vec<Box<dyn DepthEstimator>> =
        (1..threads).map_while(|_| depth.fork()).collect();
    let stop = AtomicBool::new(false);
    // Decoded frames to the workers; each worker's readings back (None: the
    // frame was not measurable).
    let (frames_tx, frames_rx) = mpsc::sync_channel::<(usize, RgbFrame, f64)>(threads);
    // Held by the workers only: should every worker end, a send fails rather than waits.
    let frames_rx = Arc::new(Mutex::new(frames_rx));
    let (done_tx, done_rx) = mpsc::channel::<Result<Option<(f64, f64)>, FrameError>>();
    let work = |est: &mut dyn DepthEstimator,
                frames: Arc<Mutex<mpsc::Receiver<(usize, RgbFrame, f64)>>>,
                done: mpsc::Sender<_>| loop {
        let next = frames.lock().unwrap_or_else(|e| e.into_inner()).recv();
        let Ok((f, frame, decode_ms)) = next else { return };
        if stop.load(Ordering::Relaxed) || cancel.load(Ordering::Relaxed) {
            continue;
        }
        let reading = measure_decoded(frame, decode_ms, f, &path, ctx, est)
            .map(|r| r.measurement.ok().map(|m| (m.psa, m.psd)));
        if reading.is_err() {
            stop.store(true, Ordering::Relaxed);
        }
        if done.send(reading).is_err() {
            return;
        }
    };
    let mut pairs: Vec<(f64, f64)> = known.into_iter().collect();
    let mut outcome: Result<(), FrameError> = Ok(());
    let mut measured = usize::from(known.is_some());
    let mut take = |r: Result<Option<(f64, f64)>, FrameError>,
                    outcome: &mut Result<(), FrameError>| {
        measured += 1;
        progress(measured, total);
        match r {
            Ok(p) => pairs.extend(p),
            Err(e) => {
                if outcome.is_ok() {
                    *outcome = Err(e);
                }
            }
        }
    };
    std::thread::scope(|s| {
        let mut workers = Vec::new();
        for est in std::iter::once(depth).chain(forks.iter_mut().map(|e| e.as_mut())) {
            let (frames, done) = (Arc::clone(&frames_rx), done_tx.clone());
            let work = &work;
            workers.push(s.spawn(move || work(est, frames, done)));
        }
        drop(done_tx);
        drop(frames_rx);
        for &f in &todo {
            // A cancel becomes the outcome below, once the workers are done.
            if cancel.load(Ordering::Relaxed) || stop.load(Ordering::Relaxed) {
                break;
            }
            let t0 = Instant::now();
            match source.frame(f) {
                Ok(frame) => {
                    if frames_tx.send((f, frame, ms(t0))).is_err() {
                        break;
                    }
                }
                // An undecodable frame (a damaged packet) is left out of the band.
                Err(SourceError::Decode { .. }) => take(Ok(None), &mut outcome),
                Err(e) => {
                    outcome = Err(e.into());
                    stop.store(true, Ordering::Relaxed);
                    break;
                }
            }
            while let Ok(r) = done_rx.try_recv() {
                take(r, &mut outcome);
            }
        }
        drop(frames_tx);
        while let Ok(r) = done_rx.recv() {
            take(r, &mut outcome);
        }
        for w in workers {
            if let Err(e) = w.join() {
                std::panic::resume_unwind(e);
            }
        }
    });
    if cancel.load(Ordering::Relaxed) {
        outcome = Err(FrameError::Cancelled);
    }
    outcome?;
    progress(total, total);
    if pairs.is_empty() {
        return Ok(None);
    }
    let (mut psa, mut psd): (Vec<f64>, Vec<f64>) = pairs.into_iter().unzip();
    let measured = psa.len();
    Ok(Some(Band {
        psa: min_med_max(&mut psa),
        psd: min_med_max(&mut psd),
        frames: [a, b],
        measured,
    }))
}
