//! Step 2 at a keyframe: depth, 3D model, sections, PSA/PSD and grade, plus the
//! repeatability band over neighbouring frames.

use std::time::Instant;

use serde::Serialize;

use crate::io::{FrameSource, SourceError};
use crate::pipeline::camera::Camera;
use crate::pipeline::cloud::Cloud;
use crate::pipeline::depth::{DepthError, DepthEstimator, DepthMap};
use crate::pipeline::fov::FovMask;
use crate::pipeline::frame::RgbFrame;
use crate::pipeline::segment::{self, SegmentError, SegmentParams};
use crate::pipeline::stenosis::{self, DarkRegion, MeasureError, MeasureParams, Measurement};

#[derive(Debug, thiserror::Error)]
pub enum Step2Error {
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error("{path}: {source}")]
    Segment { path: std::path::PathBuf, source: SegmentError },
    #[error("{path}: frame {frame}: {source}")]
    Depth { path: std::path::PathBuf, frame: usize, source: DepthError },
}

/// Stage timings of one measurement, milliseconds.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Step2Timings {
    pub decode: f64,
    pub segment: f64,
    pub depth: f64,
    pub cloud: f64,
    pub measure: f64,
}

impl Step2Timings {
    pub fn total(&self) -> f64 {
        self.decode + self.segment + self.depth + self.cloud + self.measure
    }
}

/// Everything measured at one frame.
#[derive(Clone, Debug)]
pub struct FrameAnalysis {
    pub frame: RgbFrame,
    pub depth: DepthMap,
    pub cloud: Cloud,
    /// The measurement, or why this frame is not measurable.
    pub measurement: Result<Measurement, MeasureError>,
    pub timings: Step2Timings,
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
#[allow(clippy::too_many_arguments)]
pub fn analyze_frame(
    source: &mut dyn FrameSource,
    index: usize,
    camera: &Camera,
    fov: &FovMask,
    seg: &SegmentParams,
    depth: &mut dyn DepthEstimator,
    mp: &MeasureParams,
) -> Result<FrameAnalysis, Step2Error> {
    let path = source.info().path.clone();
    let mut t = Step2Timings::default();
    let t0 = Instant::now();
    let frame = source.frame(index)?;
    t.decode = ms(t0);
    let t0 = Instant::now();
    let s = segment::lumen(&frame, fov, seg).map_err(|e| Step2Error::Segment { path: path.clone(), source: e })?;
    t.segment = ms(t0);
    let t0 = Instant::now();
    let d = depth.estimate(&frame, camera, fov).map_err(|e| Step2Error::Depth { path: path.clone(), frame: index, source: e })?;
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
        Some(s.lumen_runs)
    } else if darkest_px >= min_px.max(1) {
        Some(s.darkest_runs)
    } else {
        None
    };
    let measurement = match runs {
        Some(runs) => stenosis::measure(&cloud, &DarkRegion { runs }, camera, mp),
        None => Err(MeasureError::NoDarkRegion),
    };
    t.measure = ms(t0);
    Ok(FrameAnalysis { frame, depth: d, cloud, measurement, timings: t })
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

/// Measures frames keyframe − half … keyframe + half (clipped to the video).
///
/// # Errors
/// As [`analyze_frame`].
#[allow(clippy::too_many_arguments)]
pub fn band(
    source: &mut dyn FrameSource,
    keyframe: usize,
    half: usize,
    camera: &Camera,
    fov: &FovMask,
    seg: &SegmentParams,
    depth: &mut dyn DepthEstimator,
    mp: &MeasureParams,
    progress: &dyn Fn(usize, usize),
) -> Result<Option<Band>, Step2Error> {
    let n = source.info().frames;
    let (a, b) = (keyframe.saturating_sub(half), (keyframe + half).min(n.saturating_sub(1)));
    let (mut psa, mut psd) = (Vec::new(), Vec::new());
    for (i, f) in (a..=b).enumerate() {
        let r = analyze_frame(source, f, camera, fov, seg, depth, mp)?;
        if let Ok(m) = r.measurement {
            psa.push(m.psa);
            psd.push(m.psd);
        }
        progress(i + 1, b - a + 1);
    }
    if psa.is_empty() {
        return Ok(None);
    }
    let measured = psa.len();
    Ok(Some(Band { psa: min_med_max(&mut psa), psd: min_med_max(&mut psd), frames: [a, b], measured }))
}
