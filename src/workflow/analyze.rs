//! The one analysis service: every consumer (the CLI's `keyframe`, `analyze`
//! and `report`, the review app, the dataset benchmark) describes what to
//! measure in a [`Request`] and gets a [`ProcedureAnalysis`] back, which holds
//! everything they draw, print or score. No consumer runs a stage itself.
//!
//! The order is the paper's: the keyframe pass over the procedure (step 1,
//! §3.2), then the measurement at the keyframe (step 2, §3.3) with the
//! repeatability band before it; an automatic keyframe is measured at the
//! band's median frame ([`Measured::measured_frame`]).

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::keyframe::{
    self, FrameRecord, KeyframeError, KeyframeOptions, KeyframeParams, Segmenter, StartSpec,
};
use super::measure::{self, Band, FrameAnalysis, FrameError, MeasureContext, MeasureTimings};
use super::uncertainty::{self, Interval, SpannedRange};
use crate::io::calib::{self, CalibError, Calibration};
use crate::io::onnx_depth::{OnnxDepth, OnnxError};
use crate::io::{self as fio, Decoder, FrameSource, SourceError, SourceInfo};
use crate::pipeline::camera::Camera;
use crate::pipeline::camera::CameraError;
use crate::pipeline::depth::{DepthEstimator, Photometric};
use crate::pipeline::fov::{FovMask, FovSpec};
use crate::pipeline::frame::RgbFrame;
use crate::pipeline::segment::{self, SegmentParams};
use crate::pipeline::selfcal::{self, RingParams, SelfCalibration};
use crate::pipeline::start::{StartParams, StartReason};
use crate::pipeline::stenosis::{MeasureParams, Measurement, Reading, SectionOverride};

/// The depth estimator to use.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthChoice {
    /// The training-free inversion of the light model (the default).
    #[default]
    Photometric,
    /// An ONNX model file (see `io::onnx_depth` for the contract).
    Onnx(PathBuf),
}

impl DepthChoice {
    /// Reads `photometric` or a path to an `.onnx` file (the CLI's `--depth`).
    ///
    /// # Errors
    /// A message naming the value when it is neither.
    pub fn parse(spec: &str) -> Result<Self, String> {
        if spec == "photometric" {
            return Ok(Self::Photometric);
        }
        let path = Path::new(spec);
        if path.extension().and_then(|e| e.to_str()) != Some("onnx") {
            return Err(format!(
                "--depth must be 'photometric' or a path to an .onnx model, got '{spec}'"
            ));
        }
        Ok(Self::Onnx(path.to_path_buf()))
    }
}

/// Which light the photometric depth inverts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LightChoice {
    /// The calibration's light as declared.
    Declared,
    /// The calibration's light with the spot's μ found from the procedure
    /// ([`crate::pipeline::selfcal`]); the declared light where it finds none.
    #[default]
    SelfCalibrated,
}

impl LightChoice {
    /// `self` or `declared`, as `--light` spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Declared => "declared",
            Self::SelfCalibrated => "self",
        }
    }
}

/// Builds the depth estimator for `choice` with the calibration's light model.
///
/// # Errors
/// [`OnnxError`] naming the model file when it cannot be loaded.
pub fn depth_estimator(
    choice: &DepthChoice,
    cal: &Calibration,
) -> Result<Box<dyn DepthEstimator>, OnnxError> {
    Ok(match choice {
        // With its camera's terms (and the grid its name tells) from the start,
        // shared by the forks that measure the band.
        DepthChoice::Photometric => Box::new(Photometric::for_camera(cal.light, &cal.camera)),
        DepthChoice::Onnx(path) => Box::new(OnnxDepth::load(path)?),
    })
}

/// How step 1 found the automatic keyframe.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoKeyframeRule {
    /// The first frame at which no track remains (paper §3.2).
    #[default]
    Paper,
    /// The track never ended: after the cords nothing qualified for longer
    /// than `max_lost` frames, and the paper's repeated detections kept it
    /// alive. The keyframe is the first frame after that with a lumen of its
    /// own ([`crate::pipeline::track::KeyframeSelector::unseen_keyframe`]).
    Unseen,
    /// The track never ended because it stayed on the lumen beyond the cords
    /// throughout, or that lumen took over its last box. The keyframe is the
    /// paper's rule over a tracker that follows the tracked region when it
    /// merges into a larger dark one, as the lumen seen through the cords
    /// does with the opening between them
    /// ([`crate::pipeline::track::KeyframeSelector::merge_keyframe`]).
    Merge,
    /// The track never ended: no lumen qualified for longer than `max_lost`
    /// frames and none did again, so neither rule above gives a keyframe. It
    /// is the frame at which the track would have been deleted without the
    /// paper's repeated detections, measured on the component that holds the
    /// darkest pixel
    /// ([`crate::pipeline::track::KeyframeSelector::lost_keyframe`]).
    Lost,
}

impl AutoKeyframeRule {
    /// `paper`, `unseen`, `merge` or `lost`, as the JSON spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Unseen => "unseen",
            Self::Merge => "merge",
            Self::Lost => "lost",
        }
    }

    /// In words, for the app and the report.
    pub fn describe(&self) -> &'static str {
        match self {
            Self::Paper => "the first frame with no track (paper)",
            Self::Unseen => {
                "the track never ended: no lumen qualified for over max_lost frames, and the keyframe is the first frame after with one"
            }
            Self::Merge => {
                "the track never ended: the lumen beyond the cords took it over, and the keyframe is the paper's rule with the track following the lumen into the opening between the cords"
            }
            Self::Lost => {
                "the track never ended: no lumen qualified for over max_lost frames nor again, and the keyframe is the frame where the track would have been dropped without the repeated detections"
            }
        }
    }
}

/// Where the measured keyframe came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KeyframeSource {
    Auto,
    Manual,
}

impl Measured {
    /// The frame measured where it is not the keyframe (an automatic
    /// keyframe's band median frame); `None` where the keyframe was measured.
    pub fn frame_off_keyframe(&self) -> Option<usize> {
        self.measured_frame.filter(|&m| Some(m) != self.keyframe.map(|k| k.0))
    }

    /// Which frame was measured, in words: "the keyframe", or for a band's
    /// median frame "frame m, the median PSA over frames a–b (the keyframe
    /// and every second frame of the n before it)".
    pub fn frame_rule(&self) -> String {
        let every = match BAND_STEP {
            1 => "every frame".to_string(),
            2 => "every second frame".to_string(),
            n => format!("every {n}th frame"),
        };
        match (self.frame_off_keyframe(), &self.band) {
            (Some(m), Some(b)) => format!(
                "frame {m}, the median PSA over frames {}–{} (the keyframe and {every} of the {} before it)",
                b.frames[0],
                b.frames[1],
                b.frames[1] - b.frames[0]
            ),
            (Some(m), None) => {
                format!("frame {m}, the median PSA of the band before the keyframe")
            }
            (None, _) => "the keyframe".into(),
        }
    }
}

impl KeyframeSource {
    pub fn name(&self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Manual => "manual",
        }
    }
}

/// Where tracking starts, as a consumer asks for it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackingStart {
    /// Nothing given: [`DEFAULT_START`], the one default of the app and the CLI.
    #[default]
    Default,
    /// A frame given by the user (the paper's pedal press).
    Frame(usize),
    /// Found where the scope faces the glottis ([`crate::pipeline::start`]).
    Auto,
}

/// What [`TrackingStart::Default`] means, for the app and the CLI alike.
///
/// Frame 0 (the paper's behaviour). `auto` may become the default only if it
/// gives the same keyframe as frame 0 on every procedure that starts in front
/// of the cords. It does on the test phantoms, the demo (also with a damaged
/// packet) and the benchmark's phantoms (`tests/auto_start.rs`), but not on 2
/// of the 25 mismatch-suite phantoms (see [`crate::pipeline::start`]), so the
/// default stays the paper's.
pub const DEFAULT_START: TrackingStart = TrackingStart::Frame(0);

impl TrackingStart {
    /// Reads `auto` or a 0-based frame number (the CLI's `--start`).
    ///
    /// # Errors
    /// A message naming the value when it is neither.
    pub fn parse(spec: &str) -> Result<Self, String> {
        if spec == "auto" {
            return Ok(Self::Auto);
        }
        spec.parse::<usize>()
            .map(Self::Frame)
            .map_err(|_| format!("--start must be 'auto' or a frame number, got '{spec}'"))
    }

    /// What the pass runs with: the default resolved.
    pub fn spec(self) -> StartSpec {
        match self {
            Self::Default => match DEFAULT_START {
                Self::Frame(f) => StartSpec::Frame(f),
                _ => StartSpec::Auto(StartParams::default()),
            },
            Self::Frame(f) => StartSpec::Frame(f),
            Self::Auto => StartSpec::Auto(StartParams::default()),
        }
    }
}

/// Where the tracking start of an analysis came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartSource {
    /// Given by the user.
    User,
    /// Nothing given; the default frame.
    Default,
    /// Found automatically, and why.
    Auto(StartReason),
}

impl StartSource {
    /// `user`, `default`, or `auto: ` and the reason (the JSON's `tracking_start_source`).
    pub fn describe(&self) -> String {
        match self {
            Self::User => "user".into(),
            Self::Default => "default".into(),
            Self::Auto(r) => format!("auto: {}", r.describe()),
        }
    }
}

/// What to analyse, and how.
#[derive(Clone, Debug)]
pub struct Request {
    /// An MP4, a folder of frames, or any video ffmpeg reads.
    pub input: PathBuf,
    /// The calibration file; `None` looks for `calib.json` beside the input.
    pub calibration: Option<PathBuf>,
    /// Measure at the keyframe (step 2); `false` runs the keyframe pass only,
    /// which needs no calibration.
    pub measure: bool,
    /// The decoder of the pass over the frames (random access uses openh264).
    pub decoder: Decoder,
    /// The field of view; `Auto` takes the calibration's circle when it has one.
    pub fov: FovSpec,
    /// The tracking start (the paper's pedal press, or found automatically).
    pub start: TrackingStart,
    /// Measure this frame instead of the automatic keyframe.
    pub keyframe: Option<usize>,
    /// Where the paper's keyframe never comes, take a fallback's
    /// ([`AutoKeyframeRule::Unseen`], then [`AutoKeyframeRule::Merge`], then
    /// [`AutoKeyframeRule::Lost`]); off
    /// for the paper's tables.
    pub keyframe_fallbacks: bool,
    /// Run the pass to the end of the video (per-frame records for every frame)
    /// instead of stopping at the keyframe.
    pub to_end: bool,
    /// Worker threads of the pass; 0 picks the number of cores.
    pub threads: usize,
    pub params: KeyframeParams,
    pub segmenter: Segmenter,
    pub depth: DepthChoice,
    /// The light the photometric depth inverts (a learned model has none).
    pub light: LightChoice,
    pub reading: Reading,
    /// The clinician's section choices.
    pub sections: SectionOverride,
    /// The repeatability band: the keyframe and this many frames before it
    /// (0: none), every [`BAND_STEP`]th measured. With an automatic keyframe
    /// the band's median frame is the one measured ([`Measured::measured_frame`]).
    pub band: usize,
    /// Measure the keyframe again with the light model perturbed (photometric
    /// depth) for the interval; the band is always part of it.
    pub uncertainty: bool,
    /// Put a DICOM input's patient and study values in the JSON (`--include-patient`);
    /// without it the JSON names the study and series by their UIDs only.
    pub include_patient: bool,
    /// A field of view detected before on this file, used only when the field
    /// of view is auto (see [`KeyframeOptions::known_fov`]).
    pub known_fov: Option<(usize, FovMask)>,
}

impl Request {
    /// The defaults of the `analyze` command for `input`.
    pub fn new(input: &Path) -> Self {
        Self {
            input: input.to_path_buf(),
            calibration: None,
            measure: true,
            decoder: Decoder::Auto,
            fov: FovSpec::Auto,
            start: TrackingStart::Default,
            keyframe: None,
            keyframe_fallbacks: true,
            to_end: false,
            threads: 0,
            params: KeyframeParams::default(),
            segmenter: Segmenter::Intensity,
            depth: DepthChoice::Photometric,
            light: LightChoice::default(),
            reading: Reading::Profile,
            sections: SectionOverride::default(),
            band: BAND_FRAMES,
            uncertainty: true,
            include_patient: false,
            known_fov: None,
        }
    }
}

/// The stages that report progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// The keyframe pass over the frames.
    Keyframe,
    /// The measurement at the keyframe, with its band and light readings.
    Measure,
}

/// Progress: (stage, done, total), called from the analysing thread.
pub type Progress<'a> = dyn Fn(Stage, usize, usize) + Sync + 'a;

/// A keyframe chosen by another method than the intensity pass (a baseline of
/// the benchmark); the pass still runs for the field of view and the records.
pub trait ChooseKeyframe {
    /// The keyframe, or `None` when the method finds none.
    ///
    /// # Errors
    /// A message saying what failed.
    fn choose(
        &mut self,
        source: &mut dyn FrameSource,
        fov: &FovMask,
        params: &KeyframeParams,
        start: usize,
    ) -> Result<Option<usize>, String>;
}

#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    #[error("{}: no calibration: pass --calib FILE (calib.json or vicalib XML)", .input.display())]
    NoCalibration { input: PathBuf },
    #[error(transparent)]
    Calibration(#[from] CalibError),
    #[error("calibration {} does not fit the video: {source}", .path.display())]
    CalibrationFit { path: PathBuf, source: CameraError },
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error(transparent)]
    Keyframe(#[from] KeyframeError),
    #[error(transparent)]
    Frame(#[from] FrameError),
    #[error(transparent)]
    DepthModel(#[from] OnnxError),
    #[error("{}: --keyframe {keyframe} is out of range (the video has {frames} frames, indexed from 0)", .path.display())]
    KeyframeOutOfRange { path: PathBuf, keyframe: usize, frames: usize },
    #[error("{}: keyframe method: {reason}", .path.display())]
    Method { path: PathBuf, reason: String },
    #[error("cancelled")]
    Cancelled,
}

/// Wall time of the stages, milliseconds.
#[derive(Clone, Copy, Debug, Default)]
pub struct Timings {
    pub keyframe: f64,
    /// The measured frame's own stages, when a frame was measured.
    pub measure: Option<MeasureTimings>,
    /// The pass that measures the keyframe with its band and light readings.
    pub pass: Option<f64>,
    /// The light's self-calibration over the frames up to the keyframe.
    pub light: Option<f64>,
}

/// The frames before the keyframe in the default repeatability band
/// ([`Request::band`]).
pub const BAND_FRAMES: usize = 20;

/// Every second frame of the band is measured: neighbouring frames differ by
/// the scope's small advance, and half the frames keep the point estimate,
/// which needs the band, within 0.5 s at 640×512 on 2 cores (README,
/// "Benchmarks"). On the working mismatch seeds every frame and every second
/// one give the same MAE (2.57) and coverage (21 of 25).
pub const BAND_STEP: usize = 2;

/// The measurement at the keyframe (or its band's median frame), and what it
/// was measured with.
#[derive(Clone, Debug)]
pub struct Measured {
    /// The keyframe and where it came from; `None` when step 1 found none
    /// and none was given.
    pub keyframe: Option<(usize, KeyframeSource)>,
    /// The frame measured in full ([`Measured::frame`]): the keyframe, or for
    /// an automatic keyframe with a band, the band's median frame.
    ///
    /// Why not the keyframe itself: the paper's keyframe comes a fixed 26
    /// frames after the stenosis' lumen first stands alone, and where that is
    /// late (a blurred or low-contrast lumen qualifies late) the camera is
    /// already near the stenosis. From there the healthy airway above it
    /// leaves the view and the near-field light departs most from the model:
    /// PSA falls frame by frame as the camera advances (METHOD, "Pitfalls").
    /// The median over the keyframe and the frames before it is one frame's
    /// reading, so its sections and 3D model are shown as measured.
    pub measured_frame: Option<usize>,
    pub depth_model: String,
    /// The light found from the procedure, when it was self-calibrated.
    pub light: Option<SelfCalibration>,
    pub params: MeasureParams,
    /// The frame, its segmentation, depth, 3D model and measurement.
    pub frame: Option<FrameAnalysis>,
    /// PSA and PSD over the keyframe and the band's frames before it.
    pub band: Option<Band>,
    /// The interval over the band and the photometric readings, when measurable.
    pub interval: Option<Interval>,
}

/// Everything one analysis found: the keyframe pass, the field of view, and
/// the measurement with its frame, depth, 3D model, sections and band.
/// Serialised, it is the JSON of `keyframe` (without `measured`) and `analyze`;
/// the heavy arrays (frame, depth map, mesh, per-frame records) are left out.
#[derive(Clone, Debug)]
pub struct ProcedureAnalysis {
    pub source: SourceInfo,
    pub params: KeyframeParams,
    /// The calibration file and the calibration at the video's size.
    pub calibration: Option<(PathBuf, Calibration)>,
    /// The tracking start used, and where it came from.
    pub tracking_start: usize,
    pub tracking_start_source: StartSource,
    pub fov: FovMask,
    /// The first frame the field of view was detected from, when it was
    /// detected (see [`keyframe::KeyframeResult::fov_detected_from`]).
    pub fov_detected_from: Option<usize>,
    /// The keyframe of the intensity pass (step 1), and by which rule.
    pub auto_keyframe: Option<usize>,
    pub auto_keyframe_rule: AutoKeyframeRule,
    /// Frames from the tracking start to the keyframe (or the end).
    pub per_frame: Vec<FrameRecord>,
    /// `None` when only the keyframe pass was asked for.
    pub measured: Option<Measured>,
    pub timings: Timings,
    /// The JSON carries the patient and study values ([`Request::include_patient`]).
    pub include_patient: bool,
}

impl ProcedureAnalysis {
    /// The measured keyframe (the override, else the automatic one).
    pub fn keyframe(&self) -> Option<usize> {
        match &self.measured {
            Some(m) => m.keyframe.map(|k| k.0),
            None => self.auto_keyframe,
        }
    }

    /// The frame the measurement is from ([`Measured::measured_frame`]).
    pub fn measured_frame(&self) -> Option<usize> {
        self.measured.as_ref().and_then(|m| m.measured_frame)
    }

    /// The frame measured where it is not the keyframe ([`Measured::frame_off_keyframe`]).
    pub fn frame_off_keyframe(&self) -> Option<usize> {
        self.measured.as_ref().and_then(Measured::frame_off_keyframe)
    }

    /// The measurement, or why there is none.
    ///
    /// # Errors
    /// The reason, as a sentence for the user.
    pub fn measurement(&self) -> Result<&Measurement, String> {
        let Some(m) = &self.measured else { return Err("not measured".into()) };
        let Some(f) = &m.frame else {
            return Err("no keyframe: the track never ended; set one by hand (--keyframe N)".into());
        };
        f.measurement.as_ref().map_err(ToString::to_string)
    }
}

/// The calibration for `req`, at the video's size: `None` only when none is
/// needed and none was found.
fn calibration_for(
    req: &Request,
    info: &SourceInfo,
) -> Result<Option<(PathBuf, Calibration)>, AnalysisError> {
    let path = if req.measure {
        Some(
            calib::find_for(&req.input, req.calibration.as_deref())
                .ok_or_else(|| AnalysisError::NoCalibration { input: req.input.clone() })?,
        )
    } else {
        req.calibration.clone()
    };
    let Some(path) = path else { return Ok(None) };
    let cal = calib::load(&path)?;
    let camera = cal
        .camera
        .for_size(info.width, info.height)
        .map_err(|source| AnalysisError::CalibrationFit { path: path.clone(), source })?;
    Ok(Some((path, Calibration { camera, ..cal })))
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Analyses a procedure as `req` says: the keyframe pass, then (when asked)
/// the measurement at the keyframe and the band.
///
/// # Errors
/// [`AnalysisError`] naming the file and the problem; an unmeasurable keyframe
/// is not an error but a reason in the result.
pub fn analyze(
    req: &Request,
    progress: &Progress<'_>,
    cancel: &AtomicBool,
) -> Result<ProcedureAnalysis, AnalysisError> {
    analyze_with(req, None, progress, cancel)
}

/// As [`analyze`], with the keyframe chosen by `method` when given.
///
/// # Errors
/// As [`analyze`].
pub fn analyze_with(
    req: &Request,
    method: Option<&mut dyn ChooseKeyframe>,
    progress: &Progress<'_>,
    cancel: &AtomicBool,
) -> Result<ProcedureAnalysis, AnalysisError> {
    let mut source = fio::open_with(&req.input, req.decoder)?;
    let info = source.info().clone();
    let calibration = calibration_for(req, &info)?;
    let fov = match (&req.fov, &calibration) {
        (FovSpec::Auto, Some((_, cal))) => cal.fov_spec(info.width),
        (spec, _) => spec.clone(),
    };
    // The depth model loads before the long pass, so a bad model fails at once.
    let mut depth = match (&calibration, req.measure) {
        (Some((_, cal)), true) => Some(depth_estimator(&req.depth, cal)?),
        _ => None,
    };
    if let Some(k) = req.keyframe
        && k >= info.frames
    {
        return Err(AnalysisError::KeyframeOutOfRange {
            path: info.path.clone(),
            keyframe: k,
            frames: info.frames,
        });
    }
    let opts = KeyframeOptions {
        start: req.start.spec(),
        stop_at_keyframe: !req.to_end,
        threads: req.threads,
        known_fov: req.known_fov.clone(),
        fov,
        segmenter: req.segmenter,
    };
    let t0 = Instant::now();
    let report = |d, t| progress(Stage::Keyframe, d, t);
    let mut info = info;
    let pass = match keyframe::run(source.as_mut(), &req.params, &opts, &report, cancel) {
        // The ffmpeg CLI drops an undecodable packet, so its frames no longer line
        // up with the file's; openh264 behind our own index loses only the frames
        // up to the next sync sample (marked `decode_error`) and keeps the rest.
        Err(e @ KeyframeError::Source(SourceError::Ffmpeg { .. }))
            if req.decoder == Decoder::Auto =>
        {
            match fio::open_with(&req.input, Decoder::Openh264) {
                Ok(mut fallback) if fallback.info().backend != source.info().backend => {
                    info = fallback.info().clone();
                    keyframe::run(fallback.as_mut(), &req.params, &opts, &report, cancel)
                }
                // No other decoder for this file: ffmpeg's error stands.
                _ => Err(e),
            }
        }
        r => r,
    }
    .map_err(|e| match e {
        KeyframeError::Cancelled => AnalysisError::Cancelled,
        e => e.into(),
    })?;
    let mut timings = Timings { keyframe: ms(t0), ..Timings::default() };
    let (auto_keyframe, auto_keyframe_rule) =
        match (pass.keyframe, pass.unseen_keyframe, pass.merge_keyframe, pass.lost_keyframe) {
            (None, Some(k), ..) if req.keyframe_fallbacks => (Some(k), AutoKeyframeRule::Unseen),
            (None, _, Some(k), _) if req.keyframe_fallbacks => (Some(k), AutoKeyframeRule::Merge),
            (None, _, _, Some(k)) if req.keyframe_fallbacks => (Some(k), AutoKeyframeRule::Lost),
            (k, ..) => (k, AutoKeyframeRule::Paper),
        };
    let mut out = ProcedureAnalysis {
        source: info,
        params: req.params,
        calibration,
        tracking_start: pass.start,
        tracking_start_source: match (req.start, pass.start_reason) {
            (_, Some(reason)) => StartSource::Auto(reason),
            (TrackingStart::Default, None) => StartSource::Default,
            _ => StartSource::User,
        },
        fov: pass.fov,
        fov_detected_from: pass.fov_detected_from,
        auto_keyframe,
        auto_keyframe_rule,
        per_frame: pass.per_frame,
        measured: None,
        timings,
        include_patient: req.include_patient,
    };
    let (Some(depth), Some((_, cal))) = (depth.as_mut(), out.calibration.as_ref()) else {
        return Ok(out);
    };
    let camera = cal.camera;
    // Random access: the pass may have streamed through ffmpeg.
    let mut frames = fio::open(&req.input)?;
    let chosen = match method {
        Some(m) => m
            .choose(frames.as_mut(), &out.fov, &req.params, out.tracking_start)
            .map_err(|reason| AnalysisError::Method { path: req.input.clone(), reason })?,
        None => out.auto_keyframe,
    };
    let keyframe = match req.keyframe {
        Some(k) => Some((k, KeyframeSource::Manual)),
        None => chosen.map(|k| (k, KeyframeSource::Auto)),
    };
    let params = MeasureParams { reading: req.reading, ..MeasureParams::default() };
    let mut measured = Measured {
        keyframe,
        depth_model: depth.name(),
        light: None,
        params,
        measured_frame: None,
        frame: None,
        band: None,
        interval: None,
    };
    if let Some((k, _)) = keyframe {
        let ctx = MeasureContext {
            camera: &camera,
            fov: &out.fov,
            segment: &req.params.segment,
            measure: &params,
        };
        // The light, found from the frames up to the keyframe where asked.
        let mut light = cal.light;
        if req.light == LightChoice::SelfCalibrated && req.depth == DepthChoice::Photometric {
            let t1 = Instant::now();
            let seen = Seen { camera: &camera, fov: &out.fov, segment: &req.params.segment };
            let found =
                self_calibrate(frames.as_mut(), &seen, cal, out.tracking_start.min(k)..=k, cancel)?;
            timings.light = Some(ms(t1));
            if let Some(sc) = found {
                light = sc.light(cal.light);
                *depth = Box::new(Photometric::for_camera(light, &camera));
                measured.depth_model = format!("{}; {}", depth.name(), sc.describe());
                measured.light = Some(sc);
            }
        }
        // The light models of the interval; a learned model has no light
        // parameters to perturb.
        let range = match (&req.depth, req.uncertainty) {
            (DepthChoice::Photometric, true) => Some(SpannedRange::of(cal.light_range)),
            _ => None,
        };
        let edge = uncertainty::edge_half_angle(&camera, &out.fov);
        let (range, perturbed) = match (range, &measured.light) {
            (None, _) => (None, Vec::new()),
            (Some(r), None) => (Some(r), uncertainty::perturbations(light, &r.range, edge)),
            (Some(r), Some(sc)) => {
                let r = r.self_calibrated(sc);
                (Some(r), uncertainty::self_calibrated_perturbations(light, sc, &r, edge))
            }
        };
        // The keyframe, its band and its light readings; an automatic
        // keyframe at the band's median frame.
        progress(Stage::Measure, 0, 1);
        let t2 = Instant::now();
        let report = |d, t| progress(Stage::Measure, d, t);
        let what = measure::Around {
            keyframe: k,
            before: req.band,
            step: BAND_STEP,
            again: uncertainty::estimators(&perturbed, &camera),
        };
        let at_median = matches!(keyframe, Some((_, KeyframeSource::Auto)));
        let measure = match at_median {
            true => measure::measure_at_median,
            false => measure::measure_around,
        };
        let around = measure(frames.as_mut(), what, &ctx, depth.as_mut(), &report, cancel)
            .map_err(|e| match e {
                FrameError::Cancelled => AnalysisError::Cancelled,
                e => e.into(),
            })?;
        timings.pass = Some(ms(t2));
        measured.measured_frame =
            Some(around.band.as_ref().filter(|_| at_median).map_or(k, |b| b.median_frame));
        measured.band = around.band;
        let mut fa = around.keyframe;
        // The band took the readings as measured automatically.
        fa.measurement = req.sections.apply(fa.measurement, &params);
        timings.measure = Some(fa.timings);
        match &fa.measurement {
            Ok(m) => {
                let readings =
                    uncertainty::readings(&perturbed, around.again, &req.sections, &params);
                let mut interval = Interval::new(m.psa, m.psd, measured.band.as_ref(), readings);
                interval.light_range = range;
                measured.interval = Some(interval);
            }
            // Sections given by hand that do not measure: no band either.
            Err(_) => measured.band = None,
        }
        measured.frame = Some(fa);
    }
    out.timings = timings;
    out.measured = Some(measured);
    Ok(out)
}

/// How the frames are seen: the camera at the video's size, the field of
/// view and step 1's segmentation (for the dark region).
pub struct Seen<'a> {
    pub camera: &'a Camera,
    pub fov: &'a FovMask,
    pub segment: &'a SegmentParams,
}

/// The spot's μ from the rings of `frames` ([`selfcal`]); `None` when no
/// window of frames has enough rings. A frame that does not decode counts as
/// one without rings.
///
/// # Errors
/// [`AnalysisError::Cancelled`] only.
pub fn self_calibrate(
    source: &mut dyn FrameSource,
    c: &Seen<'_>,
    cal: &Calibration,
    frames: std::ops::RangeInclusive<usize>,
    cancel: &AtomicBool,
) -> Result<Option<SelfCalibration>, AnalysisError> {
    let p = RingParams::default();
    let first = *frames.start();
    let range = SpannedRange::of(cal.light_range).range;
    // The declared γ, then the range's ends: the interval's corners refit μ at each.
    let mut gammas = vec![cal.light.gamma];
    gammas.extend(range.gamma.iter().filter(|&&g| g != cal.light.gamma));
    let mut buf = RgbFrame::filled(1, 1, [0; 3]);
    let mut rings = Vec::new();
    for i in frames {
        if cancel.load(std::sync::atomic::Ordering::Relaxed) {
            return Err(AnalysisError::Cancelled);
        }
        let found = source.frame_into(i, &mut buf).ok().map(|()| {
            let dark =
                segment::lumen(&buf, c.fov, c.segment).map(|s| s.darkest_runs).unwrap_or_default();
            selfcal::rings(&buf, c.camera, c.fov, &dark, &cal.light, &gammas, &p)
        });
        rings.push(found.unwrap_or_default());
    }
    let edge = uncertainty::edge_half_angle(c.camera, c.fov);
    Ok(selfcal::calibrate(&rings, &gammas, first, &cal.light, &range, edge, &p))
}

#[cfg(test)]
mod tests {
    use super::AutoKeyframeRule;

    #[test]
    fn a_keyframe_rules_name_is_how_the_json_spells_it() {
        use AutoKeyframeRule::*;
        for rule in [Paper, Unseen, Merge, Lost] {
            assert_eq!(serde_json::to_value(rule).ok(), Some(serde_json::json!(rule.name())));
        }
    }
}
