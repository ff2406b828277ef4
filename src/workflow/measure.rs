//! Measuring at a frame (paper step 2): depth, 3D model, sections, PSA/PSD and
//! grade, plus the repeatability band over neighbouring frames.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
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
    let MeasureContext { fov, segment: seg, .. } = *ctx;
    let path = source.info().path.clone();
    let mut t = MeasureTimings::default();
    let t0 = Instant::now();
    let frame = source.frame(index)?;
    t.decode = ms(t0);
    let t0 = Instant::now();
    let s = segment::lumen(&frame, fov, seg)
        .map_err(|e| FrameError::Segment { path: path.clone(), source: e })?;
    t.segment = ms(t0);
    let (d, cloud, measurement) = measure_segmented(&frame, &s, index, &path, ctx, depth, &mut t)?;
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

/// Measures the frames of `frames`, spread over the available cores when the
/// source reopens and the estimator forks (each thread then has its own decoder
/// and estimator, and takes the next frame not yet taken, so each decodes
/// forward); progress is reported from the calling thread, and `cancel` stops
/// every thread between frames.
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
    let (a, b) = (keyframe.saturating_sub(half), (keyframe + half).min(n.saturating_sub(1)));
    let total = (b + 1).saturating_sub(a);
    let known = known.filter(|_| (a..=b).contains(&keyframe));
    let todo: Vec<usize> = (a..=b).filter(|&f| known.is_none() || f != keyframe).collect();
    let threads =
        std::thread::available_parallelism().map_or(1, |t| t.get()).min(todo.len().max(1));
    let mut helpers: Vec<(Box<dyn FrameSource>, Box<dyn DepthEstimator>)> = Vec::new();
    // Fork first: a video is only reopened for an estimator that can run beside.
    for _ in 1..threads {
        match depth.fork().map(|d| source.reopen().map(|s| (s, d))) {
            Some(Ok(pair)) => helpers.push(pair),
            _ => break,
        }
    }
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(usize::from(known.is_some()));
    // Each thread returns its (psa, psd) pairs.
    let run = |src: &mut dyn FrameSource,
               est: &mut dyn DepthEstimator,
               report: &dyn Fn()|
     -> Result<Vec<(f64, f64)>, FrameError> {
        let mut out = Vec::new();
        while let Some(&f) = todo.get(next.fetch_add(1, Ordering::Relaxed)) {
            if cancel.load(Ordering::Relaxed) {
                return Err(FrameError::Cancelled);
            }
            match measure_frame(src, f, ctx, est) {
                Ok(r) => {
                    if let Ok(m) = r.measurement {
                        out.push((m.psa, m.psd));
                    }
                }
                // An undecodable frame (a damaged packet) is left out of the band.
                Err(FrameError::Source(SourceError::Decode { .. })) => {}
                Err(e) => return Err(e),
            }
            done.fetch_add(1, Ordering::Relaxed);
            report();
        }
        Ok(out)
    };
    let results: Vec<Result<Vec<(f64, f64)>, FrameError>> = std::thread::scope(|s| {
        let handles: Vec<_> = helpers
            .iter_mut()
            .map(|(src, est)| s.spawn(move || run(src.as_mut(), est.as_mut(), &|| {})))
            .collect();
        let mut all = vec![run(source, depth, &|| progress(done.load(Ordering::Relaxed), total))];
        all.extend(
            handles.into_iter().map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))),
        );
        all
    });
    progress(total, total);
    let mut pairs: Vec<(f64, f64)> = known.into_iter().collect();
    for r in results {
        pairs.extend(r?);
    }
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
