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
    let mut t = MeasureTimings { decode: decode_ms, ..MeasureTimings::default() };
    let s = segment_timed(&frame, path, ctx, &mut t)?;
    let (d, cloud, measurement) = measure_segmented(&frame, &s, index, path, ctx, depth, &mut t)?;
    Ok(FrameAnalysis { frame, segmentation: s, depth: d, cloud, measurement, timings: t })
}

/// Step 1's segmentation of `frame`, its time in `t`.
fn segment_timed(
    frame: &RgbFrame,
    path: &std::path::Path,
    ctx: &MeasureContext<'_>,
    t: &mut MeasureTimings,
) -> Result<Segmentation, FrameError> {
    let t0 = Instant::now();
    let s = segment::lumen(frame, ctx.fov, ctx.segment)
        .map_err(|e| FrameError::Segment { path: path.to_path_buf(), source: e })?;
    t.segment = ms(t0);
    Ok(s)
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

/// PSA and PSD over the keyframe and the frames before it: [min, the median
/// frame's, max].
#[derive(Clone, Debug, Serialize)]
pub struct Band {
    pub psa: [f64; 3],
    pub psd: [f64; 3],
    pub frames: [usize; 2],
    /// Frames of the band that were measurable.
    pub measured: usize,
    /// The frame whose PSA is the median of the readings that agree with the
    /// keyframe's on whether the airway narrows (PSA > 0), the upper one of
    /// the middle two when their count is even, the one nearest the keyframe
    /// among equal readings. A frame that finds no narrowing where the
    /// keyframe finds one has not resolved it (too far, for a mild stenosis);
    /// it is not a reading of that stenosis. The range (`psa[0]`, `psa[2]`)
    /// still holds every frame's reading: it is the repeatability the
    /// interval reports, and a frame that reads no narrowing is part of what
    /// the method gives over the band.
    pub median_frame: usize,
}

impl Band {
    /// The band of `readings` (frame, PSA, PSD) over frames `[a, b]`, the
    /// keyframe's among them; `None` when the keyframe's is not.
    fn of(readings: &[(usize, f64, f64)], frames: [usize; 2], keyframe: usize) -> Option<Self> {
        let narrows = readings.iter().find(|r| r.0 == keyframe)?.1 > 0.0;
        let mut agree: Vec<_> = readings.iter().filter(|r| (r.1 > 0.0) == narrows).collect();
        agree.sort_by(|x, y| x.1.total_cmp(&y.1));
        let median = agree[agree.len() / 2].1;
        let median_frame = agree.iter().filter(|r| r.1 == median).map(|r| r.0).max()?;
        let (_, psa_med, psd_med) = readings.iter().find(|r| r.0 == median_frame)?;
        let span = |v: fn(&(usize, f64, f64)) -> f64| {
            let lo = readings.iter().map(v).min_by(f64::total_cmp);
            Some((lo?, readings.iter().map(v).max_by(f64::total_cmp)?))
        };
        let ((psa_lo, psa_hi), (psd_lo, psd_hi)) = (span(|r| r.1)?, span(|r| r.2)?);
        Some(Self {
            psa: [psa_lo, *psa_med, psa_hi],
            psd: [psd_lo, *psd_med, psd_hi],
            frames,
            measured: readings.len(),
            median_frame,
        })
    }
}

/// What [`measure_around`] measures: the keyframe, its band, and the
/// keyframe again with other estimators.
pub struct Around {
    pub keyframe: usize,
    /// The band: the keyframe and this many frames before it, clipped to the
    /// video (0: no band). Before, not around: the camera advances, and the
    /// frames after the keyframe come nearer the stenosis, where the healthy
    /// airway above it leaves the view.
    pub before: usize,
    /// Every `step`th frame of the band is measured, counted back from the
    /// keyframe (1: every frame; 0 counts as 1).
    pub step: usize,
    /// Estimators to measure the keyframe with too, on its segmentation (the
    /// light models of the interval).
    pub again: Vec<Box<dyn DepthEstimator>>,
}

/// The keyframe, the frames before it and the keyframe's other readings,
/// measured in one pass.
#[derive(Debug)]
pub struct AroundKeyframe {
    /// Everything measured at the keyframe (from [`measure_at_median`], at
    /// the band's median frame).
    pub keyframe: FrameAnalysis,
    /// PSA and PSD over the keyframe and the `before` frames before it, the
    /// keyframe's own reading among them; `None` with `before` 0, or when the
    /// keyframe is not measurable.
    pub band: Option<Band>,
    /// The keyframe's measurement with each of [`Around::again`], in order.
    pub again: Vec<Result<Measurement, MeasureError>>,
}

/// The keyframe as decoded and segmented, shared by the jobs that measure it.
type Keyframe = Arc<(RgbFrame, Segmentation)>;

/// A job of [`measure_around`]'s workers.
enum Job {
    /// A band frame, decoded in `.2` ms.
    Frame(usize, RgbFrame, f64),
    /// The keyframe, with its decoding and segmentation times.
    Key(Keyframe, MeasureTimings),
    /// The keyframe with the `.0`th estimator of [`Around::again`].
    Again(usize, Box<dyn DepthEstimator>, Keyframe),
}

/// What a worker sends back for a job.
enum Done {
    /// The keyframe's depth, 3D model and measurement, and its timings.
    Keyframe(Box<Result<(Measured, MeasureTimings), FrameError>>),
    /// A band frame's (frame, PSA, PSD), `None` when it is not measurable.
    Reading(Result<Option<(usize, f64, f64)>, FrameError>),
    /// The `.0`th other reading of the keyframe.
    Again(usize, Result<Result<Measurement, MeasureError>, FrameError>),
}

impl Done {
    /// Whether the job failed outright (an unmeasurable frame has not).
    fn failed(&self) -> bool {
        match self {
            Self::Keyframe(r) => r.is_err(),
            Self::Reading(r) => r.is_err(),
            Self::Again(_, r) => r.is_err(),
        }
    }
}

/// Frames a..=b in the order they are decoded. Where a is not a sync sample
/// (`starts`) and one lies inside the band, from that one to b first, then a
/// onwards: the workers start on frames the decoder reaches at once, and the
/// lead-in from the sync sample before a is decoded while they measure. Every
/// frame is decoded once either way.
fn decoding_order(a: usize, b: usize, starts: &[usize]) -> Vec<usize> {
    let inside = starts.iter().copied().filter(|&s| s > a && s <= b).min();
    match inside {
        Some(s) if !starts.contains(&a) => (s..=b).chain(a..s).collect(),
        _ => (a..=b).collect(),
    }
}

/// Measures the keyframe, its band (with `before` > 0) and the keyframe again
/// with each of the `again` estimators, in one pass. Every frame, the keyframe
/// among them, is decoded once, on the calling thread, in `decoding_order`;
/// the keyframe is segmented there too, so that its other readings start as
/// soon as it is decoded. (Measuring the keyframe, then the band, then the
/// other readings decoded the stretch from the sync sample before the band to
/// the keyframe twice, and left a core idle while the keyframe was measured
/// and whenever a stage's jobs did not divide evenly among the cores.) One
/// worker per core takes the jobs, each with its own estimator when the
/// estimator forks (else one worker with `depth`). The keyframe is analysed
/// in full, and its reading is one of the band's; the figures depend neither
/// on the order nor on which worker measures what. Progress (jobs done, jobs)
/// is reported from the calling thread, and `cancel` stops decoding and the
/// workers between jobs.
///
/// # Errors
/// As [`measure_frame`] for the keyframe, and a depth error at any frame or
/// reading (a band frame that cannot be decoded is left out of the band);
/// [`FrameError::Cancelled`] when cancelled.
pub fn measure_around(
    source: &mut dyn FrameSource,
    what: Around,
    ctx: &MeasureContext<'_>,
    depth: &mut dyn DepthEstimator,
    progress: &dyn Fn(usize, usize),
    cancel: &AtomicBool,
) -> Result<AroundKeyframe, FrameError> {
    let Around { keyframe, before, step, mut again } = what;
    source.check_index(keyframe)?;
    let path = source.info().path.clone();
    let (a, b, step, band_jobs) = band_span(keyframe, before, step);
    let others = again.len();
    let total = band_jobs + others;
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get()).min(total);
    let mut forks: Vec<Box<dyn DepthEstimator>> =
        (1..threads).map_while(|_| depth.fork()).collect();
    let stop = AtomicBool::new(false);
    // Jobs to the workers, each job's result back.
    let (jobs_tx, jobs_rx) = mpsc::sync_channel::<Job>(threads);
    // Held by the workers only: should every worker end, a send fails rather than waits.
    let jobs_rx = Arc::new(Mutex::new(jobs_rx));
    let (done_tx, done_rx) = mpsc::channel::<Done>();
    let work = |est: &mut dyn DepthEstimator,
                jobs: Arc<Mutex<mpsc::Receiver<Job>>>,
                done: mpsc::Sender<Done>| loop {
        let next = jobs.lock().unwrap_or_else(|e| e.into_inner()).recv();
        let Ok(job) = next else { return };
        if stop.load(Ordering::Relaxed) || cancel.load(Ordering::Relaxed) {
            continue;
        }
        let result = match job {
            Job::Frame(f, frame, decode_ms) => Done::Reading(
                measure_decoded(frame, decode_ms, f, &path, ctx, est)
                    .map(|r| r.measurement.ok().map(|m| (f, m.psa, m.psd))),
            ),
            Job::Key(key, mut t) => Done::Keyframe(Box::new(
                measure_segmented(&key.0, &key.1, keyframe, &path, ctx, est, &mut t)
                    .map(|m| (m, t)),
            )),
            Job::Again(i, mut other, key) => {
                let mut t = MeasureTimings::default();
                let m =
                    measure_segmented(&key.0, &key.1, keyframe, &path, ctx, other.as_mut(), &mut t);
                Done::Again(i, m.map(|(_, _, m)| m))
            }
        };
        if result.failed() {
            stop.store(true, Ordering::Relaxed);
        }
        if done.send(result).is_err() {
            return;
        }
    };
    let mut readings: Vec<(usize, f64, f64)> = Vec::new();
    let mut measured_key: Option<(Measured, MeasureTimings)> = None;
    let mut other_readings: Vec<Option<Result<Measurement, MeasureError>>> =
        (0..others).map(|_| None).collect();
    let mut outcome: Result<(), FrameError> = Ok(());
    let mut done = 0;
    let mut take = |d: Done, outcome: &mut Result<(), FrameError>| {
        done += 1;
        progress(done, total);
        let reading = match d {
            Done::Keyframe(m) => (*m).map(|m| {
                let reading = m.0.2.as_ref().ok().map(|m| (keyframe, m.psa, m.psd));
                measured_key = Some(m);
                reading
            }),
            Done::Reading(r) => r,
            Done::Again(i, r) => r.map(|m| {
                other_readings[i] = Some(m);
                None
            }),
        };
        match reading {
            Ok(p) => readings.extend(p),
            Err(e) => {
                if outcome.is_ok() {
                    *outcome = Err(e);
                }
            }
        }
    };
    let mut key: Option<Keyframe> = None;
    std::thread::scope(|s| {
        let mut workers = Vec::new();
        for est in std::iter::once(depth).chain(forks.iter_mut().map(|e| e.as_mut())) {
            let (jobs, done) = (Arc::clone(&jobs_rx), done_tx.clone());
            let work = &work;
            workers.push(s.spawn(move || work(est, jobs, done)));
        }
        drop(done_tx);
        drop(jobs_rx);
        let order = decoding_order(a, b, &source.chunk_starts());
        for f in order.into_iter().filter(|f| (b - f) % step == 0) {
            // A cancel becomes the outcome below, once the workers are done.
            if cancel.load(Ordering::Relaxed) || stop.load(Ordering::Relaxed) {
                break;
            }
            let t0 = Instant::now();
            let sent = match source.frame(f) {
                Ok(frame) if f == keyframe => {
                    let mut t = MeasureTimings { decode: ms(t0), ..MeasureTimings::default() };
                    match segment_timed(&frame, &path, ctx, &mut t) {
                        Ok(seg) => {
                            let shared = Arc::new((frame, seg));
                            key = Some(Arc::clone(&shared));
                            std::iter::once(Job::Key(Arc::clone(&shared), t))
                                .chain(
                                    again
                                        .drain(..)
                                        .enumerate()
                                        .map(|(i, e)| Job::Again(i, e, Arc::clone(&shared))),
                                )
                                .all(|job| jobs_tx.send(job).is_ok())
                        }
                        Err(e) => {
                            outcome = Err(e);
                            stop.store(true, Ordering::Relaxed);
                            break;
                        }
                    }
                }
                Ok(frame) => jobs_tx.send(Job::Frame(f, frame, ms(t0))).is_ok(),
                // An undecodable frame (a damaged packet) is left out of the band.
                Err(SourceError::Decode { .. }) if f != keyframe => {
                    take(Done::Reading(Ok(None)), &mut outcome);
                    true
                }
                Err(e) => {
                    outcome = Err(e.into());
                    stop.store(true, Ordering::Relaxed);
                    break;
                }
            };
            if !sent {
                break;
            }
            while let Ok(r) = done_rx.try_recv() {
                take(r, &mut outcome);
            }
        }
        drop(jobs_tx);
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
    // Without an error or a cancel every job was done, the keyframe's too.
    let (Some(key), Some(((d, cloud, measurement), timings))) = (key, measured_key) else {
        return Err(FrameError::Cancelled);
    };
    let Some(again) = other_readings.into_iter().collect::<Option<Vec<_>>>() else {
        return Err(FrameError::Cancelled);
    };
    let (frame, segmentation) = Arc::try_unwrap(key).unwrap_or_else(|shared| (*shared).clone());
    let keyframe = FrameAnalysis { frame, segmentation, depth: d, cloud, measurement, timings };
    progress(total, total);
    let band = match before == 0 || keyframe.measurement.is_err() {
        true => None,
        false => Band::of(&readings, [a, b], b),
    };
    Ok(AroundKeyframe { keyframe, band, again })
}

/// Measures the band of `what` first (the keyframe and the frames before
/// it), then the band's median frame ([`Band::median_frame`]) in full with the
/// `again` estimators: what `analyze` reports for an automatic keyframe
/// ([`crate::workflow::analyze::Measured::measured_frame`]). Without a band
/// (`before` 0, or a keyframe that does not measure), the keyframe with the
/// light readings, as [`measure_around`]. Progress counts both passes.
///
/// # Errors
/// As [`measure_around`].
pub fn measure_at_median(
    source: &mut dyn FrameSource,
    what: Around,
    ctx: &MeasureContext<'_>,
    depth: &mut dyn DepthEstimator,
    progress: &dyn Fn(usize, usize),
    cancel: &AtomicBool,
) -> Result<AroundKeyframe, FrameError> {
    if what.before == 0 {
        return measure_around(source, what, ctx, depth, progress, cancel);
    }
    let Around { keyframe, before, step, again } = what;
    let (_, _, _, band_jobs) = band_span(keyframe, before, step);
    let total = band_jobs + 1 + again.len();
    let first = Around { keyframe, before, step, again: Vec::new() };
    let report = |d, _| progress(d, total);
    let first = measure_around(source, first, ctx, depth, &report, cancel)?;
    // Without a band the keyframe stands, measured again with the light readings.
    let (at, band) = match first.band {
        Some(band) => (band.median_frame, Some(band)),
        None => (keyframe, None),
    };
    let report = |d, _| progress(band_jobs + d, total);
    let at = Around { keyframe: at, before: 0, step, again };
    let at = measure_around(source, at, ctx, depth, &report, cancel)?;
    Ok(AroundKeyframe { band, ..at })
}

/// The band of the keyframe and the `before` frames before it, every `step`th
/// (0 counts as 1) counted back from the keyframe: its first and last frames,
/// both measured, the step, and the number of frames measured.
fn band_span(keyframe: usize, before: usize, step: usize) -> (usize, usize, usize, usize) {
    let step = step.max(1);
    let n = before.min(keyframe) / step;
    (keyframe - n * step, keyframe, step, n + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The band's median frame is the median reading among the frames that
    /// agree with the keyframe on whether the airway narrows; its range is
    /// every frame's.
    #[test]
    fn the_median_frame_is_read_among_the_frames_that_agree_with_the_keyframe() {
        // Frames 10-14 too far to resolve a mild stenosis (PSA 0), 15-20 find it;
        // the keyframe is 20.
        let mut r: Vec<(usize, f64, f64)> = (10..15).map(|f| (f, 0.0, 0.0)).collect();
        r.extend([(15, 41.0, 23.0), (16, 40.0, 22.5), (17, 39.0, 22.0)]);
        r.extend([(18, 38.0, 21.0), (19, 37.0, 20.5), (20, 36.0, 20.0)]);
        let b = Band::of(&r, [10, 20], 20).unwrap();
        // Six readings find it: the upper of the middle two, 39 (frame 17).
        assert_eq!((b.median_frame, b.psa, b.psd), (17, [0.0, 39.0, 41.0], [0.0, 22.0, 23.0]));
        assert_eq!((b.frames, b.measured), ([10, 20], 11));
        // A keyframe that finds no narrowing: the frames that find none, the
        // one nearest the keyframe among equal readings.
        r.push((21, 0.0, 0.0));
        let b = Band::of(&r, [10, 21], 21).unwrap();
        assert_eq!((b.median_frame, b.psa[1]), (21, 0.0));
        // Equal readings: the one nearest the keyframe.
        let same = [(5, 50.0, 30.0), (6, 50.0, 30.0), (7, 50.0, 30.0), (8, 60.0, 35.0)];
        assert_eq!(Band::of(&same, [5, 8], 8).unwrap().median_frame, 7);
        // Without the keyframe's own reading there is no band.
        assert!(Band::of(&same, [5, 9], 9).is_none());
    }

    /// The band's first frame is one it measures: counted back from the
    /// keyframe by the step, clipped at frame 0.
    #[test]
    fn the_band_starts_on_a_frame_it_measures() {
        assert_eq!(band_span(50, 20, 2), (30, 50, 2, 11));
        assert_eq!(band_span(50, 13, 2), (38, 50, 2, 7));
        assert_eq!(band_span(5, 20, 2), (1, 5, 2, 3));
        assert_eq!(band_span(0, 20, 2), (0, 0, 2, 1));
        assert_eq!(band_span(50, 0, 2), (50, 50, 2, 1));
        assert_eq!(band_span(50, 3, 0), (47, 50, 1, 4));
    }

    /// Every frame of the band once; from a sync sample inside the band first
    /// when the band's first frame is not one.
    #[test]
    fn the_band_is_decoded_from_a_sync_sample_inside_it_first() {
        assert_eq!(
            decoding_order(39, 59, &[0, 24, 49, 74]),
            [49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59, 39, 40, 41, 42, 43, 44, 45, 46, 47, 48]
        );
        assert_eq!(decoding_order(40, 44, &[0, 42, 43]), [42, 43, 44, 40, 41]);
        // The first frame a sync sample, or none inside: in order.
        let in_order: Vec<usize> = (24..=34).collect();
        assert_eq!(decoding_order(24, 34, &[0, 24, 30]), in_order);
        assert_eq!(decoding_order(24, 34, &[0, 20, 35]), in_order);
        assert_eq!(decoding_order(5, 5, &[0]), [5]);
    }
}
