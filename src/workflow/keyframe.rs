//! Step 1 over a whole procedure: FOV, segmentation, tracking and the keyframe.
//!
//! Segmentation is independent per frame, so frames are decoded and segmented by
//! several workers, each on its own chunk of the source (GOPs for MP4). Only
//! boxes travel back; the tracker consumes them in frame order.

use std::sync::atomic::AtomicBool;

use serde::Serialize;

use crate::io::{FrameSource, SourceError};
use crate::pipeline::fov::{FovError, FovMask, FovSpec};
use crate::pipeline::frame::{BoxXywh, GrayPlane, RgbFrame};
use crate::pipeline::segment::{self, SegmentError, SegmentParams};
use crate::pipeline::slic::{self, SlicParams};
use crate::pipeline::start::{self as auto, FrameCue, StartParams, StartReason};
use crate::pipeline::track::{KeyframeSelector, TrackParams};

mod pass;
use pass::{Pass, segment_frames};

/// Everything step 1 is configured by.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
#[serde(default)]
pub struct KeyframeParams {
    pub segment: SegmentParams,
    pub track: TrackParams,
}

/// Which segmentation feeds the tracker (paper §4.2: only the segmentation is swapped).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Segmenter {
    /// Ours: the intensity threshold.
    #[default]
    Intensity,
    /// SLIC superpixels; the segment holding the darkest pixel is the lumen.
    Slic(SlicParams),
}

/// Where tracking starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StartSpec {
    /// At this frame (the paper's "pedal press"; frame 0 without one).
    Frame(usize),
    /// Where the scope faces the glottis ([`crate::pipeline::start`]): every
    /// frame is segmented, the start found, and the tracker run from it.
    Auto(StartParams),
}

impl Default for StartSpec {
    fn default() -> Self {
        Self::Frame(0)
    }
}

/// How to run step 1.
#[derive(Clone, Debug)]
pub struct KeyframeOptions {
    /// The tracking start; frame 0 by default.
    pub start: StartSpec,
    /// Stop decoding once the keyframe is known.
    pub stop_at_keyframe: bool,
    /// Worker threads; 0 picks the number of cores.
    pub threads: usize,
    pub fov: FovSpec,
    /// A mask detected before on this file from frames starting at `.0` (the
    /// app's sidecar keeps it): taken instead of detecting again when `fov` is
    /// auto, the pass starts there and the size matches.
    pub known_fov: Option<(usize, FovMask)>,
    pub segmenter: Segmenter,
}

impl Default for KeyframeOptions {
    fn default() -> Self {
        Self {
            start: StartSpec::Frame(0),
            stop_at_keyframe: true,
            threads: 0,
            fov: FovSpec::Auto,
            known_fov: None,
            segmenter: Segmenter::Intensity,
        }
    }
}

/// A frame's detection boxes and its darkest pixel.
type Detections = (Vec<BoxXywh>, Option<(i64, i64)>);

/// A decoded frame: the gray plane step 1 reads, and the RGB frame when the
/// segmenter needs colour too (SLIC); otherwise the source converts straight
/// to gray ([`FrameSource::gray_into`]).
#[derive(Default)]
struct Pixels {
    gray: GrayPlane,
    rgb: Option<RgbFrame>,
}

impl Segmenter {
    /// Whether it reads the RGB frame, not only the gray plane.
    fn needs_rgb(self) -> bool {
        matches!(self, Segmenter::Slic(_))
    }
}

/// One frame's detections and darkest pixel with the chosen segmenter.
fn detect(
    px: &Pixels,
    fov: &FovMask,
    seg: &SegmentParams,
    segmenter: Segmenter,
) -> Result<Detections, SegmentError> {
    let s = segment::lumen_gray(&px.gray, fov, seg)?;
    match segmenter {
        Segmenter::Intensity => Ok((s.detections, s.darkest)),
        // The superpixel is the detection as it is: the area rule belongs to the
        // intensity segmentation, and ~100 superpixels are each about 1 % of the frame.
        Segmenter::Slic(p) => {
            let dets = s
                .darkest
                .zip(px.rgb.as_ref())
                .and_then(|(d, frame)| slic::darkest_segment(frame, fov, d, &p))
                .map(|(b, _)| vec![b])
                .unwrap_or_default();
            Ok((dets, s.darkest))
        }
    }
}

/// One frame's outcome.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FrameRecord {
    pub frame: usize,
    /// The frame's own first qualifying box, `null` when none qualified.
    pub detection: Option<BoxXywh>,
    /// The first live track's box after this frame.
    pub track: Option<BoxXywh>,
    /// IoU of the track's best candidate this frame (0 without a track).
    pub iou: f64,
    pub darkest: Option<(i64, i64)>,
    /// The frame had no qualifying box and reused the previous detections (the paper's quirk).
    pub reused_previous: bool,
    /// The frame could not be decoded (a damaged packet, or a frame after it in
    /// its GOP); the tracker treats it as a frame where no component qualifies.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub decode_error: bool,
}

/// The outcome of step 1.
#[derive(Clone, Debug)]
pub struct KeyframeResult {
    pub fov: FovMask,
    /// The first frame the mask was detected from, when it was detected
    /// (`fov` auto), now or before ([`KeyframeOptions::known_fov`]).
    pub fov_detected_from: Option<usize>,
    /// The tracking start used.
    pub start: usize,
    /// Why, when the start was found automatically.
    pub start_reason: Option<StartReason>,
    pub keyframe: Option<usize>,
    /// Where the paper's keyframe never came: once its track had gone
    /// `max_lost` + 1 frames without a detection of its own (living on the
    /// repeated ones), the next frame with a lumen of its own
    /// ([`KeyframeSelector::unseen_keyframe`]).
    pub unseen_keyframe: Option<usize>,
    /// Where the paper's keyframe never came: its rule over a tracker that
    /// follows a lumen merging into a larger dark region
    /// ([`KeyframeSelector::merge_keyframe`]).
    pub merge_keyframe: Option<usize>,
    /// Where neither fallback gives one: the frame at which the track, living
    /// on repeated detections, would have been deleted without them
    /// ([`KeyframeSelector::lost_keyframe`]).
    pub lost_keyframe: Option<usize>,
    /// Frames from the tracking start up to the keyframe (or the end).
    pub per_frame: Vec<FrameRecord>,
}

#[derive(Debug, thiserror::Error)]
pub enum KeyframeError {
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error("{path}: {source}")]
    Fov { path: std::path::PathBuf, source: FovError },
    #[error(transparent)]
    FovMask(#[from] crate::io::fov_png::FovPngError),
    #[error("{path}: {source}")]
    Segment { path: std::path::PathBuf, source: SegmentError },
    #[error(
        "{path}: tracking start {start} is out of range (the video has {frames} frames, indexed from 0)"
    )]
    StartOutOfRange { path: std::path::PathBuf, start: usize, frames: usize },
    #[error("{path}: {reason}")]
    Prompted { path: std::path::PathBuf, reason: String },
    #[error("cancelled")]
    Cancelled,
}

/// Detects or builds the FOV mask from up to nine frames: the tracking start and
/// sync frames spread over the rest, which are cheap to decode.
///
/// # Errors
/// Decoding or FOV errors, naming the file.
pub fn field_of_view(
    source: &mut dyn FrameSource,
    spec: &FovSpec,
    start: usize,
) -> Result<FovMask, KeyframeError> {
    let info = source.info().clone();
    let fov_err = |source| KeyframeError::Fov { path: info.path.clone(), source };
    match spec {
        FovSpec::Auto => {}
        FovSpec::Mask(path) => return Ok(crate::io::fov_png::read(path, info.width, info.height)?),
        _ => return FovMask::from_spec(spec, info.width, info.height, &[]).map_err(fov_err),
    }
    let starts: Vec<usize> = source.chunk_starts().into_iter().filter(|&s| s > start).collect();
    let mut picks = vec![start];
    let k = starts.len().min(8);
    for i in 0..k {
        picks.push(starts[i * starts.len() / k]);
    }
    if starts.is_empty() {
        // One chunk only: a few consecutive frames after the start still vary a little.
        picks.extend((1..4).map(|d| start + d * 8).filter(|&f| f < info.frames));
    }
    let grays = decode_grays(source, &picks)?;
    crate::pipeline::fov::detect(&grays).map_err(fov_err)
}

/// The gray planes of `picks` (sync samples, each decoded on its own), in
/// order: the second half on a second handle and thread when the input
/// reopens and the machine has the cores (at 1280×1024 the nine frames of
/// [`field_of_view`] take 185 ms on one core).
fn decode_grays(
    source: &mut dyn FrameSource,
    picks: &[usize],
) -> Result<Vec<GrayPlane>, KeyframeError> {
    let decode =
        |src: &mut dyn FrameSource, picks: &[usize]| -> Result<Vec<GrayPlane>, KeyframeError> {
            picks
                .iter()
                .map(|&p| {
                    let mut gray = GrayPlane::default();
                    src.gray_into(p, &mut gray)?;
                    Ok(gray)
                })
                .collect()
        };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let second = if cores > 1 && picks.len() > 1 { source.reopen().ok() } else { None };
    let Some(mut other) = second else {
        return decode(source, picks);
    };
    let (mine, theirs) = picks.split_at(picks.len().div_ceil(2));
    let (a, b) = std::thread::scope(|s| {
        let h = s.spawn(|| decode(other.as_mut(), theirs));
        let a = decode(source, mine);
        (a, h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
    });
    let mut grays = a?;
    grays.extend(b?);
    Ok(grays)
}

/// One segmented frame: its boxes and darkest pixel.
type Segmented = (Vec<BoxXywh>, Option<(i64, i64)>);
/// Feeds frame `f`'s segmentation (or `None`: undecodable) to the tracker and
/// returns its record and whether it is the keyframe.
fn track_frame(
    selector: &mut KeyframeSelector,
    f: usize,
    segmented: Option<&Segmented>,
) -> (FrameRecord, bool) {
    let decode_error = segmented.is_none();
    // An undecodable frame is fed as one where no component qualifies.
    let (dets, darkest) = segmented.map_or((&[][..], None), |s| (s.0.as_slice(), s.1));
    let step = selector.push(f, dets);
    let record = FrameRecord {
        frame: f,
        detection: dets.first().copied(),
        track: step.outcome.track.map(|t| t.bbox),
        iou: step.outcome.iou,
        darkest,
        reused_previous: step.reused_previous,
        decode_error,
    };
    (record, step.is_keyframe)
}

/// Runs step 1: segments every frame from the tracking start (from frame 0
/// when it is found automatically), tracks, and finds the keyframe.
///
/// # Arguments
/// * `progress` - called with (frames done, frames to do) as frames are tracked.
/// * `cancel` - set to stop early; the run then returns [`KeyframeError::Cancelled`].
///
/// # Errors
/// Source, FOV or segmentation errors, each naming the file.
pub fn run(
    source: &mut dyn FrameSource,
    params: &KeyframeParams,
    opts: &KeyframeOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
) -> Result<KeyframeResult, KeyframeError> {
    let info = source.info().clone();
    let from = match opts.start {
        StartSpec::Frame(s) => s,
        StartSpec::Auto(_) => 0,
    };
    if from >= info.frames {
        return Err(KeyframeError::StartOutOfRange {
            path: info.path.clone(),
            start: from,
            frames: info.frames,
        });
    }
    let fov = match &opts.known_fov {
        Some((f, m))
            if opts.fov == FovSpec::Auto
                && *f == from
                && (m.width, m.height) == (info.width, info.height) =>
        {
            m.clone()
        }
        _ => field_of_view(source, &opts.fov, from)?,
    };
    let fov_detected_from = (opts.fov == FovSpec::Auto).then_some(from);
    let pass = Pass { params, opts, fov: &fov, progress, cancel };
    let mut selector = KeyframeSelector::new(params.track);
    let mut per_frame = Vec::new();
    let (keyframe, start, start_reason) = match opts.start {
        StartSpec::Frame(start) => {
            let whole = !opts.stop_at_keyframe;
            let done = segment_frames(source, &pass, start, whole, &mut |f, seg| {
                let (record, is_keyframe) = track_frame(&mut selector, f, seg.as_ref());
                per_frame.push(record);
                !(is_keyframe && opts.stop_at_keyframe)
            })?;
            if done < info.frames - start && selector.keyframe().is_none() {
                // A worker stopped without an error message: treat as a decoding failure.
                return Err(SourceError::Decode {
                    path: info.path,
                    frame: start + done,
                    reason: "decoding stopped".into(),
                }
                .into());
            }
            (selector.keyframe(), start, None)
        }
        StartSpec::Auto(sp) => {
            // Every frame is segmented once; the start is found over the cues and
            // the tracker replayed from it over the same segmentations.
            let mut all: Vec<Option<Segmented>> = Vec::with_capacity(info.frames);
            let done = segment_frames(source, &pass, 0, true, &mut |_, seg| {
                all.push(seg);
                true
            })?;
            if done < info.frames {
                return Err(SourceError::Decode {
                    path: info.path,
                    frame: done,
                    reason: "decoding stopped".into(),
                }
                .into());
            }
            let cues: Vec<FrameCue<'_>> = all
                .iter()
                .map(|s| FrameCue {
                    darkest: s.as_ref().and_then(|s| s.1),
                    detections: s.as_ref().map_or(&[][..], |s| s.0.as_slice()),
                })
                .collect();
            let found = auto::auto_start(&cues, fov.bbox(), info.fps, params.track, &sp);
            for (f, seg) in all.iter().enumerate().skip(found.start) {
                let (record, is_keyframe) = track_frame(&mut selector, f, seg.as_ref());
                per_frame.push(record);
                if is_keyframe && opts.stop_at_keyframe {
                    break;
                }
            }
            (selector.keyframe(), found.start, Some(found.reason))
        }
    };
    let unseen_keyframe = selector.unseen_keyframe().filter(|_| keyframe.is_none());
    let merge_keyframe = selector.merge_keyframe().filter(|_| keyframe.is_none());
    let lost_keyframe = selector.lost_keyframe().filter(|_| keyframe.is_none());
    Ok(KeyframeResult {
        fov,
        fov_detected_from,
        start,
        start_reason,
        keyframe,
        unseen_keyframe,
        merge_keyframe,
        lost_keyframe,
        per_frame,
    })
}

/// One frame and its step-1 segmentation with the given FOV and thresholds
/// (what the review app draws over the frame at its playhead).
///
/// # Errors
/// Decoding or segmentation errors, naming the file.
pub fn segment_at(
    source: &mut dyn FrameSource,
    index: usize,
    fov: &FovMask,
    params: &SegmentParams,
) -> Result<(RgbFrame, segment::Segmentation), KeyframeError> {
    let frame = source.frame(index)?;
    let s = segment::lumen(&frame, fov, params)
        .map_err(|e| KeyframeError::Segment { path: source.info().path.clone(), source: e })?;
    Ok((frame, s))
}

/// A prompted segmenter's boxes for a frame, given the darkest pixel (x, y).
pub type PromptedBoxes<'a> = dyn FnMut(&RgbFrame, (i64, i64)) -> Result<Vec<BoxXywh>, String> + 'a;

/// The keyframe with a prompted segmenter (a baseline such as SAM, paper §4.2)
/// in place of the threshold: sequential from `start`, the segmenter runs on
/// every `stride`-th frame prompted with the darkest pixel, and frames between
/// repeat its boxes; tracking is the paper's.
///
/// # Errors
/// Decoding, segmentation or segmenter errors, naming the file.
pub fn run_prompted(
    source: &mut dyn FrameSource,
    fov: &FovMask,
    params: &KeyframeParams,
    start: usize,
    stride: usize,
    boxes: &mut PromptedBoxes<'_>,
) -> Result<Option<usize>, KeyframeError> {
    let path = source.info().path.clone();
    let mut selector = KeyframeSelector::new(params.track);
    let mut last = Vec::new();
    let stride = stride.max(1);
    for f in start..source.info().frames {
        if (f - start).is_multiple_of(stride) {
            let frame = source.frame(f)?;
            let s = segment::lumen(&frame, fov, &params.segment)
                .map_err(|e| KeyframeError::Segment { path: path.clone(), source: e })?;
            last = match s.darkest {
                Some(d) => boxes(&frame, d)
                    .map_err(|reason| KeyframeError::Prompted { path: path.clone(), reason })?,
                None => Vec::new(),
            };
        }
        if selector.push(f, &last).is_keyframe {
            return Ok(Some(f));
        }
    }
    Ok(None)
}
