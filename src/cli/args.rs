//! The subcommands' arguments.

use std::path::{Path, PathBuf};

use clap::Args;

use stenoscope::io::Decoder;
use stenoscope::pipeline::fov::FovSpec;
use stenoscope::pipeline::segment::SegmentParams;
use stenoscope::pipeline::stenosis::Reading;
use stenoscope::pipeline::track::TrackParams;
use stenoscope::workflow::analyze::{BAND_FRAMES, DepthChoice, LightChoice};
use stenoscope::workflow::keyframe::KeyframeParams;
use stenoscope::workflow::{Request, TrackingStart};

#[derive(Args)]
pub(crate) struct SeriesArgs {
    /// A DICOMDIR, a folder of DICOM files, or one DICOM file.
    pub(crate) path: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Args)]
pub(crate) struct BatchArgs {
    /// Procedures to analyse (MP4, frame folder, any video ffmpeg reads).
    pub(crate) inputs: Vec<PathBuf>,
    /// A CSV with a `path` column and optional `calib`, `start`, `keyframe`, `label`.
    #[arg(long, conflicts_with = "inputs")]
    pub(crate) manifest: Option<PathBuf>,
    /// The JSON-lines output; procedures already in it are skipped (resume).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Procedures analysed at a time.
    #[arg(long, default_value_t = 1)]
    pub(crate) jobs: usize,
    /// This process's shard, I/N (0-based); else Slurm's or Kubernetes' when set.
    #[arg(long)]
    pub(crate) shard: Option<String>,
    /// The number of shards of a Kubernetes Indexed Job (its completions).
    #[arg(long)]
    pub(crate) shards: Option<usize>,
    /// Analyse procedures that failed before again.
    #[arg(long)]
    pub(crate) retry_failed: bool,
    /// Depth: photometric or an ONNX model file.
    #[arg(long, default_value = "photometric")]
    pub(crate) depth: String,
    /// Repeatability band: the keyframe and this many frames before it, every second one measured (0: none); an automatic keyframe is measured at the band's median frame.
    #[arg(long, default_value_t = BAND_FRAMES)]
    pub(crate) band: usize,
    /// Put DICOM inputs' patient and study values in the lines (else only the UIDs).
    #[arg(long)]
    pub(crate) include_patient: bool,
}

#[derive(Args)]
pub(crate) struct MergeArgs {
    /// Batch outputs (e.g. results-*.jsonl).
    pub(crate) inputs: Vec<PathBuf>,
    /// Where merged.jsonl and, with ground truth, the tables go.
    #[arg(long)]
    pub(crate) out: PathBuf,
}

#[derive(Args)]
pub(crate) struct ReportArgs {
    #[command(flatten)]
    pub(crate) analysis: AnalyzeArgs,
    /// Procedure label printed on the report (no patient identifier unless you type one).
    #[arg(long, default_value = "unlabelled")]
    pub(crate) label: String,
    /// Operator printed on the report.
    #[arg(long, default_value = "unlabelled")]
    pub(crate) operator: String,
    /// The PDF to write.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Also write the numbers as CSV.
    #[arg(long)]
    pub(crate) csv: Option<PathBuf>,
    /// Also file the report as a DICOM Encapsulated PDF (in the source's study when it is DICOM).
    #[arg(long, value_name = "OUT.dcm")]
    pub(crate) dicom: Option<PathBuf>,
    /// Also write the measurement as a DICOM Comprehensive SR (TID 1500 measurement report).
    #[arg(long, value_name = "OUT.dcm")]
    pub(crate) dicom_sr: Option<PathBuf>,
    /// The Patient ID of the new study the DICOM objects go into when the input is not DICOM.
    #[arg(long, value_name = "ID")]
    pub(crate) patient_id: Option<String>,
}

#[derive(Args)]
pub(crate) struct BenchArgs {
    /// One folder per sequence, each with frames/ or a video, gt.json and calib.json (or vicalib XML).
    pub(crate) dataset: PathBuf,
    /// Comma-separated methods: intensity, slic, sam, manual.
    #[arg(long, default_value = "intensity,slic,manual")]
    pub(crate) methods: String,
    /// Depth: photometric or an ONNX model file.
    #[arg(long, default_value = "photometric")]
    pub(crate) depth: String,
    /// SAM image encoder (ONNX).
    #[arg(long)]
    pub(crate) sam_encoder: Option<PathBuf>,
    /// SAM prompt decoder (ONNX).
    #[arg(long)]
    pub(crate) sam_decoder: Option<PathBuf>,
    /// SAM runs on every N-th frame (a ViT on a CPU is slow); frames between repeat its detection.
    #[arg(long, default_value_t = 5)]
    pub(crate) sam_stride: usize,
    /// Where the tables go (Markdown and CSV).
    #[arg(long, default_value = "bench-out")]
    pub(crate) out: PathBuf,
}

#[derive(Args)]
pub(crate) struct AnalyzeArgs {
    /// An MP4 (H.264), a folder of PNG/JPEG frames, or any video ffmpeg reads.
    pub(crate) input: PathBuf,
    #[command(flatten)]
    pub(crate) pass: PassArgs,
    /// Measure this frame instead of the automatic keyframe.
    #[arg(long)]
    pub(crate) keyframe: Option<usize>,
    /// Depth: photometric (training-free, default) or an ONNX model file.
    #[arg(long, default_value = "photometric")]
    pub(crate) depth: String,
    /// The light the photometric depth inverts: self (the calibration's, with the
    /// spot's μ found from the frames up to the keyframe; the default) or declared.
    #[arg(long, value_enum, default_value = "self")]
    pub(crate) light: LightArg,
    /// profile (robust, default) or paper (plane through the dark region's contour).
    #[arg(long, value_enum, default_value = "profile")]
    pub(crate) reading: ReadingArg,
    /// Repeatability band: the keyframe and this many frames before it, every second one measured (0: none); an automatic keyframe is measured at the band's median frame.
    #[arg(long, default_value_t = BAND_FRAMES)]
    pub(crate) band: usize,
    /// Also write the JSON to this file.
    #[arg(long)]
    pub(crate) json: Option<PathBuf>,
    /// Write the 3D model of the frame measured as a PLY mesh coloured by the image.
    #[arg(long)]
    pub(crate) mesh: Option<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum LightArg {
    #[value(name = "self")]
    SelfCalibrated,
    Declared,
}

#[derive(Args)]
pub(crate) struct CalibrateLightArgs {
    /// An MP4 (H.264), a folder of PNG/JPEG frames, or any video ffmpeg reads.
    pub(crate) input: PathBuf,
    #[command(flatten)]
    pub(crate) pass: PassArgs,
    /// Fit up to this frame instead of the automatic keyframe.
    #[arg(long)]
    pub(crate) keyframe: Option<usize>,
    /// Where the calibration with the light found goes (it may be the --calib file itself).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum ReadingArg {
    Profile,
    Paper,
}

#[derive(Args)]
pub(crate) struct SynthArgs {
    /// Output folder (created).
    pub(crate) out: PathBuf,
    #[arg(long, default_value_t = 150)]
    pub(crate) frames: usize,
    /// Frame size, WxH (even); 320x256 by default, the suite's own 160x128 with
    /// --mismatch-suite (intrinsics scale with it).
    #[arg(long)]
    pub(crate) size: Option<String>,
    #[arg(long, value_enum, default_value = "pinhole")]
    pub(crate) lens: LensArg,
    /// Horizontal field of view, degrees.
    #[arg(long, default_value_t = 110.0)]
    pub(crate) fov_deg: f64,
    /// Black border outside a circular field of view, with a text overlay.
    #[arg(long)]
    pub(crate) fov_border: bool,
    /// Relative semi-axes and centre offset of the narrowest section: AX AY OX OY.
    #[arg(long, num_args = 4, value_names = ["AX", "AY", "OX", "OY"], allow_negative_numbers = true)]
    pub(crate) stenosis: Option<Vec<f64>>,
    /// Stenosis length (full width at half narrowing), mm.
    #[arg(long, default_value_t = 5.5)]
    pub(crate) stenosis_length: f64,
    /// No stenosis.
    #[arg(long, conflicts_with = "stenosis")]
    pub(crate) healthy: bool,
    /// Sensor noise, standard deviation in 8-bit levels.
    #[arg(long, default_value_t = 2.0)]
    pub(crate) noise: f64,
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Patient label written to gt.json.
    #[arg(long)]
    pub(crate) patient: Option<String>,
    /// Begin in the oropharynx (tongue base, epiglottis, bubbles, the scope turning away
    /// and back) before the final approach to the cords; gt.json gains `tracking_start_interval`.
    #[arg(long)]
    pub(crate) oropharynx: bool,
    /// With --oropharynx: frames of the approach, part of --frames (at least 60).
    #[arg(long, default_value_t = 110, requires = "oropharynx")]
    pub(crate) approach_frames: usize,
    /// Write a phantom dataset mirroring the paper's (16 sequences, 11 patients) into OUT instead.
    #[arg(long)]
    pub(crate) dataset: bool,
    /// With --dataset: only the first N sequences.
    #[arg(long, default_value_t = 16)]
    pub(crate) dataset_sequences: usize,
    /// Largest H.264 quantiser of video.mp4 (0–51; lower is larger and closer to the PNG frames).
    #[arg(long, default_value_t = 34)]
    pub(crate) max_qp: u8,
    /// Write the mismatch suite into OUT instead (phantoms whose photometry the calibration
    /// does not declare), analyse every case and print the per-perturbation table.
    #[arg(long, conflicts_with = "dataset")]
    pub(crate) mismatch_suite: bool,
    /// With --mismatch-suite: the unseen seeds (the figures that count; not for tuning).
    #[arg(long, requires = "mismatch_suite")]
    pub(crate) unseen: bool,
    /// With --mismatch-suite: draw the grid again with seeds N, N + 7919, … (neither the working
    /// nor the unseen set), to check the figures on phantoms nobody has looked at.
    #[arg(long, value_name = "N", requires = "mismatch_suite", conflicts_with = "unseen")]
    pub(crate) seed_base: Option<u64>,
    /// With --mismatch-suite: only these cases (comma-separated names, as in the tables).
    #[arg(long, value_name = "NAME,…", value_delimiter = ',', requires = "mismatch_suite")]
    pub(crate) cases: Vec<String>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum LensArg {
    Pinhole,
    Fisheye,
}

/// Keyframe-pass (step 1) parameters shared by the subcommands.
#[derive(Args, Clone)]
pub(crate) struct PassArgs {
    /// Tracking start: a 0-based frame (the paper's pedal press) or `auto` (where the scope
    /// faces the glottis). Without it, the default (frame 0).
    #[arg(long, value_parser = TrackingStart::parse)]
    pub(crate) start: Option<TrackingStart>,
    /// Field of view: auto, none (the whole frame), circle:cx,cy,r, polygon:x1,y1,x2,y2,… (pixel
    /// centres, any simple polygon) or mask:PNG (of the frame's size; brighter than mid-gray is inside).
    #[arg(long, default_value = "auto")]
    pub(crate) fov: FovSpec,
    /// Foreground threshold on the stretched gray image (≤ this is dark).
    #[arg(long, default_value_t = 50)]
    pub(crate) threshold: u8,
    /// A detection continues the track when IoU is strictly greater than this.
    #[arg(long, default_value_t = 0.5)]
    pub(crate) iou: f64,
    /// Consecutive misses a track survives; it is deleted on the next one.
    #[arg(long, default_value_t = 25)]
    pub(crate) max_lost: u32,
    /// Minimum component area as a fraction of the FOV area (paper: 10000 px at 1120x800).
    #[arg(long, default_value_t = 10_000.0 / 896_000.0)]
    pub(crate) area_fraction: f64,
    /// Decoding threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub(crate) threads: usize,
    /// Video decoder for the pass over the frames: auto (the ffmpeg CLI's frames, fastest: openh264 with ffmpeg's colour conversion for H.264 without B-frames, else ffmpeg when installed), openh264 or ffmpeg.
    #[arg(long, value_enum, default_value = "auto")]
    pub(crate) decoder: DecoderArg,
    /// Camera calibration (calib.json or vicalib XML); its FOV circle replaces auto-detection.
    #[arg(long)]
    pub(crate) calib: Option<PathBuf>,
    /// Put a DICOM input's patient name, ID, birth date, sex and study values in the JSON
    /// (and patient ID and study date on a report). Without it only the UIDs are written.
    #[arg(long)]
    pub(crate) include_patient: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum DecoderArg {
    Auto,
    Openh264,
    Ffmpeg,
}

impl From<DecoderArg> for Decoder {
    fn from(d: DecoderArg) -> Self {
        match d {
            DecoderArg::Auto => Decoder::Auto,
            DecoderArg::Openh264 => Decoder::Openh264,
            DecoderArg::Ffmpeg => Decoder::Ffmpeg,
        }
    }
}

#[derive(Args)]
pub(crate) struct KeyframeArgs {
    /// An MP4 (H.264), a folder of PNG/JPEG frames, or any video ffmpeg reads.
    pub(crate) input: PathBuf,
    #[command(flatten)]
    pub(crate) pass: PassArgs,
    /// Also write the JSON to this file.
    #[arg(long)]
    pub(crate) json: Option<PathBuf>,
    /// Include per-frame detections, tracks and IoU (runs to the end of the video).
    #[arg(long)]
    pub(crate) per_frame: bool,
}

impl PassArgs {
    pub(crate) fn params(&self) -> anyhow::Result<KeyframeParams> {
        if !(0.0..1.0).contains(&self.iou) {
            anyhow::bail!("--iou must be in [0, 1), got {}", self.iou);
        }
        if !(0.0..1.0).contains(&self.area_fraction) {
            anyhow::bail!("--area-fraction must be in [0, 1), got {}", self.area_fraction);
        }
        Ok(KeyframeParams {
            segment: SegmentParams {
                threshold: self.threshold,
                min_area_fraction: self.area_fraction,
            },
            track: TrackParams { iou_threshold: self.iou, max_lost: self.max_lost },
        })
    }

    /// The request for a keyframe pass (no measurement) over `input`.
    pub(crate) fn request(&self, input: &Path) -> anyhow::Result<Request> {
        Ok(Request {
            calibration: self.calib.clone(),
            measure: false,
            decoder: self.decoder.into(),
            fov: self.fov.clone(),
            start: self.start.unwrap_or_default(),
            threads: self.threads,
            params: self.params()?,
            include_patient: self.include_patient,
            ..Request::new(input)
        })
    }
}

impl CalibrateLightArgs {
    /// The keyframe pass and the self-calibration, with no band and no light readings.
    pub(crate) fn request(&self) -> anyhow::Result<Request> {
        Ok(Request {
            measure: true,
            keyframe: self.keyframe,
            band: 0,
            uncertainty: false,
            light: LightChoice::SelfCalibrated,
            ..self.pass.request(&self.input)?
        })
    }
}

impl AnalyzeArgs {
    pub(crate) fn request(&self) -> anyhow::Result<Request> {
        Ok(Request {
            measure: true,
            keyframe: self.keyframe,
            depth: DepthChoice::parse(&self.depth).map_err(anyhow::Error::msg)?,
            reading: match self.reading {
                ReadingArg::Profile => Reading::Profile,
                ReadingArg::Paper => Reading::Paper,
            },
            band: self.band,
            light: match self.light {
                LightArg::SelfCalibrated => LightChoice::SelfCalibrated,
                LightArg::Declared => LightChoice::Declared,
            },
            ..self.pass.request(&self.input)?
        })
    }
}
