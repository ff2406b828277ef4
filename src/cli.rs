//! Subcommands: argument parsing, progress bars and JSON output.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use serde_json::json;

use stenoscope::io::onnx_depth::OnnxDepth;
use stenoscope::io::{Decoder, SourceInfo};
use stenoscope::pipeline::depth::{DepthEstimator, Photometric};
use stenoscope::pipeline::stenosis::{MeasureParams, Reading};
use stenoscope::workflow::step1::Step1Result;
use stenoscope::workflow::step2;
use stenoscope::io::calib::{self, Calibration};
use stenoscope::pipeline::fov::FovSpec;
use stenoscope::pipeline::segment::SegmentParams;
use stenoscope::pipeline::track::TrackParams;
use stenoscope::workflow::step1::{self, Step1Options, Step1Params};

#[derive(Parser)]
#[command(name = "stenoscope", version, about = "Measure subglottic stenosis from bronchoscopy video", args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// A procedure to open in the review app (the embedded demo when none is given).
    file: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Open a procedure in the review app.
    Review {
        /// An MP4, a folder of frames, or any video ffmpeg reads.
        file: Option<PathBuf>,
    },
    /// Segment and track the lumen, and pick the keyframe (paper step 1).
    Keyframe(KeyframeArgs),
    /// Render a phantom procedure with ground truth.
    Synth(SynthArgs),
    /// Measure the stenosis at the keyframe: PSA, PSD, Myer-Cotton grade (paper step 2).
    Analyze(AnalyzeArgs),
    /// Benchmark keyframe-selection methods on a dataset: the paper's Tables 2 and 3.
    Bench(BenchArgs),
    /// Measure and write a one-page PDF report a clinician can file.
    Report(ReportArgs),
}

#[derive(Args)]
struct ReportArgs {
    #[command(flatten)]
    analysis: AnalyzeArgs,
    /// Procedure label printed on the report (no patient identifier unless you type one).
    #[arg(long, default_value = "unlabelled")]
    label: String,
    /// Operator printed on the report.
    #[arg(long, default_value = "unlabelled")]
    operator: String,
    /// The PDF to write.
    #[arg(long)]
    out: PathBuf,
    /// Also write the numbers as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
}

#[derive(Args)]
struct BenchArgs {
    /// One folder per sequence, each with frames/ or a video, gt.json and calib.json (or vicalib XML).
    dataset: PathBuf,
    /// Comma-separated methods: intensity, slic, sam, manual.
    #[arg(long, default_value = "intensity,slic,manual")]
    methods: String,
    /// Depth: photometric or an ONNX model file.
    #[arg(long, default_value = "photometric")]
    depth: String,
    /// SAM image encoder (ONNX).
    #[arg(long)]
    sam_encoder: Option<PathBuf>,
    /// SAM prompt decoder (ONNX).
    #[arg(long)]
    sam_decoder: Option<PathBuf>,
    /// SAM runs on every N-th frame (a ViT on a CPU is slow); frames between repeat its detection.
    #[arg(long, default_value_t = 5)]
    sam_stride: usize,
    /// Where the tables go (Markdown and CSV).
    #[arg(long, default_value = "bench-out")]
    out: PathBuf,
}

#[derive(Args)]
struct AnalyzeArgs {
    /// An MP4 (H.264), a folder of PNG/JPEG frames, or any video ffmpeg reads.
    input: PathBuf,
    #[command(flatten)]
    step1: Step1Args,
    /// Measure this frame instead of the automatic keyframe.
    #[arg(long)]
    keyframe: Option<usize>,
    /// Depth: photometric (training-free, default) or an ONNX model file.
    #[arg(long, default_value = "photometric")]
    depth: String,
    /// profile (robust, default) or paper (plane through the dark region's contour).
    #[arg(long, value_enum, default_value = "profile")]
    reading: ReadingArg,
    /// Half-width of the repeatability band around the keyframe, frames (0: none).
    #[arg(long, default_value_t = 10)]
    band: usize,
    /// Also write the JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write the keyframe's 3D model as a PLY mesh coloured by the image.
    #[arg(long)]
    mesh: Option<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ReadingArg {
    Profile,
    Paper,
}

#[derive(Args)]
struct SynthArgs {
    /// Output folder (created).
    out: PathBuf,
    #[arg(long, default_value_t = 150)]
    frames: usize,
    /// Frame size, WxH (even).
    #[arg(long, default_value = "320x256")]
    size: String,
    #[arg(long, value_enum, default_value = "pinhole")]
    lens: LensArg,
    /// Horizontal field of view, degrees.
    #[arg(long, default_value_t = 110.0)]
    fov_deg: f64,
    /// Black border outside a circular field of view, with a text overlay.
    #[arg(long)]
    fov_border: bool,
    /// Relative semi-axes and centre offset of the narrowest section: AX AY OX OY.
    #[arg(long, num_args = 4, value_names = ["AX", "AY", "OX", "OY"], allow_negative_numbers = true)]
    stenosis: Option<Vec<f64>>,
    /// Stenosis length (full width at half narrowing), mm.
    #[arg(long, default_value_t = 5.5)]
    stenosis_length: f64,
    /// No stenosis.
    #[arg(long, conflicts_with = "stenosis")]
    healthy: bool,
    /// Sensor noise, standard deviation in 8-bit levels.
    #[arg(long, default_value_t = 2.0)]
    noise: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Patient label written to gt.json.
    #[arg(long)]
    patient: Option<String>,
    /// Write a phantom dataset mirroring the paper's (16 sequences, 11 patients) into OUT instead.
    #[arg(long)]
    dataset: bool,
    /// With --dataset: only the first N sequences.
    #[arg(long, default_value_t = 16)]
    dataset_sequences: usize,
    /// Largest H.264 quantiser of video.mp4 (0–51; lower is larger and closer to the PNG frames).
    #[arg(long, default_value_t = 34)]
    max_qp: u8,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum LensArg {
    Pinhole,
    Fisheye,
}

/// Step-1 parameters shared by the subcommands.
#[derive(Args, Clone)]
struct Step1Args {
    /// Tracking-start frame, 0-based (the paper's pedal press).
    #[arg(long, default_value_t = 0)]
    start: usize,
    /// Field of view: auto, none (the whole frame) or circle:cx,cy,r in pixels.
    #[arg(long, default_value = "auto")]
    fov: FovSpec,
    /// Foreground threshold on the stretched gray image (≤ this is dark).
    #[arg(long, default_value_t = 50)]
    threshold: u8,
    /// A detection continues the track when IoU is strictly greater than this.
    #[arg(long, default_value_t = 0.5)]
    iou: f64,
    /// Consecutive misses a track survives; it is deleted on the next one.
    #[arg(long, default_value_t = 25)]
    max_lost: u32,
    /// Minimum component area as a fraction of the FOV area (paper: 10000 px at 1120x800).
    #[arg(long, default_value_t = 10_000.0 / 896_000.0)]
    area_fraction: f64,
    /// Decoding threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Video decoder for the pass over the frames: auto (ffmpeg when installed, else openh264), openh264 or ffmpeg.
    #[arg(long, value_enum, default_value = "auto")]
    decoder: DecoderArg,
    /// Camera calibration (calib.json or vicalib XML); its FOV circle replaces auto-detection.
    #[arg(long)]
    calib: Option<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum DecoderArg {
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
struct KeyframeArgs {
    /// An MP4 (H.264), a folder of PNG/JPEG frames, or any video ffmpeg reads.
    input: PathBuf,
    #[command(flatten)]
    step1: Step1Args,
    /// Also write the JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Include per-frame detections, tracks and IoU (runs to the end of the video).
    #[arg(long)]
    per_frame: bool,
}

impl Step1Args {
    /// Loads the calibration, checks it against the video size, and resolves the FOV.
    fn calibration(&self, width: usize, height: usize) -> anyhow::Result<(Option<Calibration>, FovSpec)> {
        let Some(path) = &self.calib else { return Ok((None, self.fov)) };
        let cal = calib::load(path)?;
        let camera = cal
            .camera
            .for_size(width, height)
            .with_context(|| format!("calibration {} does not fit the video", path.display()))?;
        let fov = if self.fov == FovSpec::Auto { cal.fov_spec(width) } else { self.fov };
        Ok((Some(Calibration { camera, ..cal }), fov))
    }

    fn params(&self) -> anyhow::Result<Step1Params> {
        if !(0.0..1.0).contains(&self.iou) {
            anyhow::bail!("--iou must be in [0, 1), got {}", self.iou);
        }
        if !(0.0..1.0).contains(&self.area_fraction) {
            anyhow::bail!("--area-fraction must be in [0, 1), got {}", self.area_fraction);
        }
        Ok(Step1Params {
            segment: SegmentParams { threshold: self.threshold, min_area_fraction: self.area_fraction },
            track: TrackParams { iou_threshold: self.iou, max_lost: self.max_lost },
        })
    }
}

/// A progress bar on stderr when it is a terminal; nothing otherwise.
fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    let style = indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames ({per_sec}, eta {eta})")
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_message(what.to_string());
    bar
}

fn write_json(value: &serde_json::Value, out: Option<&Path>) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    println!("{text}");
    if let Some(path) = out {
        std::fs::write(path, format!("{text}\n")).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// The fields the `keyframe` and `analyze` commands share.
fn step1_json(params: &Step1Params, info: &SourceInfo, opts: &Step1Options, calib: Option<&PathBuf>, result: &Step1Result) -> serde_json::Value {
    json!({
        "version": env!("CARGO_PKG_VERSION"),
        "params": {
            "threshold": params.segment.threshold,
            "min_area_fraction": params.segment.min_area_fraction,
            "iou_threshold": params.track.iou_threshold,
            "max_lost": params.track.max_lost,
        },
        "input": info.path,
        "frames": info.frames,
        "fps": info.fps,
        "width": info.width,
        "height": info.height,
        "decoder": info.backend,
        "calibration": calib,
        "tracking_start": opts.start,
        "fov": result.fov.report(),
        "keyframe": result.keyframe,
    })
}

/// The calibration for `analyze`: `--calib`, else `calib.json` beside the input.
fn analyze_calibration(args: &AnalyzeArgs) -> anyhow::Result<PathBuf> {
    calib::find_for(&args.input, args.step1.calib.as_deref())
        .with_context(|| format!("{}: no calibration: pass --calib FILE (calib.json or vicalib XML)", args.input.display()))
}

fn depth_estimator(spec: &str, cal: &Calibration) -> anyhow::Result<Box<dyn DepthEstimator>> {
    if spec == "photometric" {
        return Ok(Box::new(Photometric::new(cal.light)));
    }
    let path = Path::new(spec);
    if path.extension().and_then(|e| e.to_str()) != Some("onnx") {
        anyhow::bail!("--depth must be 'photometric' or a path to an .onnx model, got '{spec}'");
    }
    Ok(Box::new(OnnxDepth::load(path)?))
}

/// What `analyze` computed: the JSON, and what the report draws.
struct Analysis {
    json: serde_json::Value,
    calibration: Calibration,
    keyframe: Option<usize>,
    keyframe_source: &'static str,
    depth_model: String,
    fov: stenoscope::pipeline::fov::FovMask,
    frame: Option<step2::FrameAnalysis>,
    band: Option<step2::Band>,
}

fn analyze(args: &AnalyzeArgs) -> anyhow::Result<()> {
    let a = run_analysis(args)?;
    write_json(&a.json, args.json.as_deref())
}

fn run_analysis(args: &AnalyzeArgs) -> anyhow::Result<Analysis> {
    let params = args.step1.params()?;
    let mut step1_args = args.step1.clone();
    step1_args.calib = Some(analyze_calibration(args)?);
    let mut source = stenoscope::io::open_with(&args.input, args.step1.decoder.into())?;
    let info = source.info().clone();
    let (cal, fov) = step1_args.calibration(info.width, info.height)?;
    let cal = cal.context("calibration missing")?;
    let mut depth = depth_estimator(&args.depth, &cal)?;
    let opts = Step1Options { start: args.step1.start, stop_at_keyframe: true, threads: args.step1.threads, fov, ..Step1Options::default() };
    let bar = progress_bar(info.frames.saturating_sub(opts.start) as u64, "step 1");
    let cancel = AtomicBool::new(false);
    let t1 = std::time::Instant::now();
    let s1 = step1::run(source.as_mut(), &params, &opts, &|done, _| bar.set_position(done as u64), &cancel)?;
    bar.finish_and_clear();
    let step1_ms = t1.elapsed().as_secs_f64() * 1e3;
    let (keyframe, keyframe_source) = match args.keyframe {
        Some(k) if k >= info.frames => {
            anyhow::bail!("{}: --keyframe {k} is out of range (the video has {} frames, indexed from 0)", info.path.display(), info.frames)
        }
        Some(k) => (Some(k), "manual"),
        None => (s1.keyframe, "auto"),
    };
    let mut out = step1_json(&params, &info, &opts, step1_args.calib.as_ref(), &s1);
    out["auto_keyframe"] = json!(s1.keyframe);
    out["keyframe"] = json!(keyframe);
    out["keyframe_source"] = json!(keyframe_source);
    out["depth_model"] = json!(depth.name());
    out["units"] = json!("relative");
    let mp = MeasureParams {
        reading: match args.reading {
            ReadingArg::Profile => Reading::Profile,
            ReadingArg::Paper => Reading::Paper,
        },
        ..MeasureParams::default()
    };
    out["reading"] = json!(mp.reading);
    let Some(k) = keyframe else {
        out["measurable"] = json!(false);
        out["reason"] = json!("no keyframe: the track never ended; pass --keyframe N to measure a frame of your choice");
        out["timings_ms"] = json!({"step1": step1_ms});
        let depth_model = depth.name();
        return Ok(Analysis { json: out, calibration: cal, keyframe: None, keyframe_source, depth_model, fov: s1.fov, frame: None, band: None });
    };
    // Reopen for random access (the step-1 pass may have streamed through ffmpeg).
    let mut frames = stenoscope::io::open(&args.input)?;
    let camera = cal.camera;
    // Camera and frames may have been rescaled: intrinsics follow the video size.
    let fa = step2::analyze_frame(frames.as_mut(), k, &camera, &s1.fov, &params.segment, depth.as_mut(), &mp)?;
    if let Some(mesh) = &args.mesh {
        stenoscope::io::ply::write(mesh, &fa.cloud, &fa.frame)?;
        out["mesh"] = json!(mesh);
    }
    let t2 = std::time::Instant::now();
    let band = if args.band > 0 && fa.measurement.is_ok() {
        let bar = progress_bar((2 * args.band + 1) as u64, "band");
        let b = step2::band(frames.as_mut(), k, args.band, &camera, &s1.fov, &params.segment, depth.as_mut(), &mp, &|d, _| bar.set_position(d as u64))?;
        bar.finish_and_clear();
        b
    } else {
        None
    };
    let band_ms = t2.elapsed().as_secs_f64() * 1e3;
    out["timings_ms"] = json!({
        "step1": step1_ms,
        "step2": fa.timings.total(),
        "step2_stages": fa.timings,
        "band": band_ms,
    });
    match &fa.measurement {
        Ok(m) => {
            out["measurable"] = json!(true);
            out["psa"] = json!(m.psa);
            out["psd"] = json!(m.psd);
            out["band"] = json!(band.as_ref().map(|b| json!({"psa": b.psa, "psd": b.psd, "frames": b.frames, "measured": b.measured})));
            out["myer_cotton"] = json!(m.myer_cotton.label());
            out["stenosis_area"] = json!(m.stenosis.area);
            out["reference_area"] = json!(m.reference.area);
            out["stenosis_depth"] = json!(m.stenosis.depth);
            out["reference_depth"] = json!(m.reference.depth);
            out["sections"] = json!({
                "stenosis": m.stenosis,
                "reference": m.reference,
                "complete_coverage": mp.complete_coverage,
                "incomplete": format!("sections with coverage in [{}, {}) are completed with an ellipse fitted to the visible arc (direct least squares); below {} they are excluded", mp.min_coverage, mp.complete_coverage, mp.min_coverage),
                "diameter_fit": "geometric least-squares circle (Kåsa fit refined by Gauss-Newton) through the section's sector polygon",
            });
            out["stenosis_plane"] = json!(m.stenosis_plane);
            out["area_profile"] = json!(m.area_profile.iter().map(|e| json!([e.depth, e.area, e.coverage])).collect::<Vec<_>>());
        }
        Err(e) => {
            out["measurable"] = json!(false);
            out["reason"] = json!(e.to_string());
        }
    }
    let depth_model = depth.name();
    Ok(Analysis { json: out, calibration: cal, keyframe: Some(k), keyframe_source, depth_model, fov: s1.fov, frame: Some(fa), band })
}

fn report(args: &ReportArgs) -> anyhow::Result<()> {
    let a = run_analysis(&args.analysis)?;
    let fa = a.frame.as_ref().context("no keyframe to report: the track never ended; pass --keyframe N")?;
    let request = stenoscope::report::ReportRequest {
        label: &args.label,
        operator: &args.operator,
        calibration: &a.calibration,
        fov: &a.fov,
        keyframe: a.keyframe.unwrap_or(0),
        keyframe_source: a.keyframe_source,
        depth_model: &a.depth_model,
        band: a.band.as_ref(),
    };
    let (bytes, date) = stenoscope::report::build(fa, &request)?;
    std::fs::write(&args.out, bytes).with_context(|| format!("cannot write {}", args.out.display()))?;
    let mut json = a.json.clone();
    json["report"] = json!({"pdf": args.out, "label": args.label, "operator": args.operator, "date": date});
    write_json(&json, args.analysis.json.as_deref())?;
    if let Some(csv_path) = &args.csv {
        let mut w = csv::Writer::from_path(csv_path).with_context(|| format!("cannot write {}", csv_path.display()))?;
        let num = |k: &str| json[k].as_f64().map_or(String::new(), |v| format!("{v:.4}"));
        let band = |k: &str, i: usize| json["band"][k][i].as_f64().map_or(String::new(), |v| format!("{v:.4}"));
        w.write_record(["label", "operator", "date", "input", "keyframe", "keyframe_source", "psa", "psd", "psa_band_min", "psa_band_median", "psa_band_max", "myer_cotton", "depth_model", "measurable"])?;
        w.write_record([
            args.label.clone(),
            args.operator.clone(),
            date,
            args.analysis.input.display().to_string(),
            a.keyframe.map_or(String::new(), |k| k.to_string()),
            a.keyframe_source.to_string(),
            num("psa"),
            num("psd"),
            band("psa", 0),
            band("psa", 1),
            band("psa", 2),
            json["myer_cotton"].as_str().unwrap_or_default().to_string(),
            a.depth_model.clone(),
            json["measurable"].to_string(),
        ])?;
        w.flush().with_context(|| format!("cannot write {}", csv_path.display()))?;
    }
    eprintln!("report written to {}", args.out.display());
    Ok(())
}

fn bench(args: &BenchArgs) -> anyhow::Result<()> {
    use stenoscope::eval::bench::{self as b, Method};
    let mut methods = Vec::new();
    for m in args.methods.split(',').map(str::trim).filter(|m| !m.is_empty()) {
        match m {
            "intensity" => methods.push(Method::Intensity),
            "slic" => methods.push(Method::Slic),
            "manual" => methods.push(Method::Manual),
            "sam" => {
                if args.sam_encoder.is_none() || args.sam_decoder.is_none() {
                    eprintln!("sam: skipped: it needs --sam-encoder and --sam-decoder (ONNX exports of SAM or MobileSAM)");
                } else {
                    methods.push(Method::Sam);
                }
            }
            other => anyhow::bail!("unknown method '{other}' in --methods: expected intensity, slic, sam or manual"),
        }
    }
    let mut sam = match (&args.sam_encoder, &args.sam_decoder) {
        (Some(e), Some(d)) if methods.contains(&Method::Sam) => Some(b::SamRunner {
            sam: stenoscope::io::sam::Sam::load(e, d, stenoscope::io::sam::SamNames::default())?,
            stride: args.sam_stride,
        }),
        _ => None,
    };
    let seqs = stenoscope::eval::dataset::load(&args.dataset)?;
    let bar = progress_bar((seqs.len() * methods.len()) as u64, "bench");
    let mut results = Vec::new();
    for (i, seq) in seqs.iter().enumerate() {
        let cal = calib::load(&seq.calib)?;
        for (j, &m) in methods.iter().enumerate() {
            let mut depth = depth_estimator(&args.depth, &cal)?;
            bar.set_message(format!("{} {}", seq.name, m.name()));
            results.push(b::run_one(seq, m, depth.as_mut(), sam.as_mut()));
            bar.set_position((i * methods.len() + j + 1) as u64);
        }
    }
    bar.finish_and_clear();
    let t2: Vec<b::Table2Row> = methods.iter().map(|&m| b::table2(m, &results)).collect();
    let t3: Vec<b::Table3Row> = methods.iter().flat_map(|&m| b::table3(m, &results)).collect();
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let md = b::markdown(&t2, &t3, seqs.len());
    std::fs::write(args.out.join("tables.md"), &md).with_context(|| format!("cannot write {}", args.out.display()))?;
    let write_csv = |name: &str, rows: &dyn Fn(&mut csv::Writer<std::fs::File>) -> csv::Result<()>| -> anyhow::Result<()> {
        let path = args.out.join(name);
        let mut w = csv::Writer::from_path(&path).with_context(|| format!("cannot write {}", path.display()))?;
        rows(&mut w).with_context(|| format!("cannot write {}", path.display()))?;
        w.flush().with_context(|| format!("cannot write {}", path.display()))?;
        Ok(())
    };
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.4}"));
    write_csv("table2.csv", &|w| {
        w.write_record(["method", "correct_kf_pct", "psa_mae_correct", "psa_mae_all", "psd_mae_correct", "psd_mae_all", "psa_p", "psd_p"])?;
        for r in &t2 {
            w.write_record([r.method.name().to_string(), format!("{:.2}", r.correct_pct), opt(r.psa_mae_correct), opt(r.psa_mae_all), opt(r.psd_mae_correct), opt(r.psd_mae_all), opt(r.psa_p), opt(r.psd_p)])?;
        }
        Ok(())
    })?;
    write_csv("table3.csv", &|w| {
        w.write_record(["method", "patient", "sequences", "psa_min", "psa_max", "psa_diff", "psd_min", "psd_max", "psd_diff"])?;
        for r in &t3 {
            let (a, bb) = (r.psa_range.map(|x| x[0]), r.psa_range.map(|x| x[1]));
            let (c, d) = (r.psd_range.map(|x| x[0]), r.psd_range.map(|x| x[1]));
            w.write_record([r.method.name().to_string(), r.patient.clone(), r.sequences.join(" "), opt(a), opt(bb), opt(r.psa_diff), opt(c), opt(d), opt(r.psd_diff)])?;
        }
        Ok(())
    })?;
    write_csv("per_sequence.csv", &|w| {
        w.write_record(["sequence", "patient", "method", "keyframe", "correct", "psa", "psd", "psa_gt", "psd_gt", "psa_error", "psd_error", "note"])?;
        for r in &results {
            w.write_record([
                r.sequence.clone(),
                r.patient.clone().unwrap_or_default(),
                r.method.name().to_string(),
                r.keyframe.map_or(String::new(), |k| k.to_string()),
                r.correct.to_string(),
                opt(r.psa),
                opt(r.psd),
                opt(r.psa_gt),
                opt(r.psd_gt),
                opt(r.psa_error()),
                opt(r.psd_error()),
                r.note.clone().unwrap_or_default(),
            ])?;
        }
        Ok(())
    })?;
    println!("{md}");
    eprintln!("tables written to {}", args.out.display());
    Ok(())
}

fn keyframe(args: &KeyframeArgs) -> anyhow::Result<()> {
    let params = args.step1.params()?;
    let mut source = stenoscope::io::open_with(&args.input, args.step1.decoder.into())?;
    let info = source.info().clone();
    let (_calibration, fov) = args.step1.calibration(info.width, info.height)?;
    let opts = Step1Options { start: args.step1.start, stop_at_keyframe: !args.per_frame, threads: args.step1.threads, fov, ..Step1Options::default() };
    let bar = progress_bar(info.frames.saturating_sub(opts.start) as u64, "step 1");
    let cancel = AtomicBool::new(false);
    let result = step1::run(source.as_mut(), &params, &opts, &|done, _| bar.set_position(done as u64), &cancel)?;
    bar.finish_and_clear();
    let mut out = step1_json(&params, &info, &opts, args.step1.calib.as_ref(), &result);
    out["elapsed_ms"] = json!(result.elapsed_ms);
    if args.per_frame {
        out["per_frame"] = serde_json::to_value(&result.per_frame)?;
    }
    write_json(&out, args.json.as_deref())
}

fn parse_size(s: &str) -> anyhow::Result<(usize, usize)> {
    let (w, h) = s.split_once(['x', 'X']).with_context(|| format!("--size must be WxH, got '{s}'"))?;
    Ok((w.trim().parse().with_context(|| format!("bad width in --size '{s}'"))?, h.trim().parse().with_context(|| format!("bad height in --size '{s}'"))?))
}

fn synth(args: &SynthArgs) -> anyhow::Result<()> {
    use stenoscope::synth::{Lens, SynthParams, airway::Stenosis};
    let (width, height) = parse_size(&args.size)?;
    let stenosis = if args.healthy {
        None
    } else {
        let v = args.stenosis.clone().unwrap_or_else(|| {
            let d = Stenosis::default();
            vec![d.ax, d.ay, d.ox, d.oy]
        });
        Some(Stenosis { ax: v[0], ay: v[1], ox: v[2], oy: v[3], length_mm: args.stenosis_length })
    };
    let params = SynthParams {
        frames: args.frames,
        width,
        height,
        lens: match args.lens {
            LensArg::Pinhole => Lens::Pinhole,
            LensArg::Fisheye => Lens::Fisheye,
        },
        fov_deg: args.fov_deg,
        fov_border: args.fov_border,
        stenosis,
        noise: args.noise,
        seed: args.seed,
        patient: args.patient.clone(),
        ..SynthParams::default()
    };
    if args.dataset {
        let plan = stenoscope::synth::output::dataset_plan(&params);
        let plan: Vec<_> = plan.into_iter().take(args.dataset_sequences).collect();
        let bar = progress_bar((plan.len() * args.frames) as u64, "rendering dataset");
        let mut rows = Vec::new();
        for (k, (name, p)) in plan.iter().enumerate() {
            let w = stenoscope::synth::output::write(&args.out.join(name), p, args.max_qp, &|done, _| {
                bar.set_position((k * args.frames + done) as u64)
            })?;
            rows.push(json!({"sequence": name, "patient": p.patient, "psa": w.psa, "keyframe_interval": w.interval.map(|(a, b)| [a, b])}));
        }
        bar.finish_and_clear();
        return write_json(&json!({"out": args.out, "sequences": rows}), None);
    }
    let bar = progress_bar(args.frames as u64, "rendering");
    let written = stenoscope::synth::output::write(&args.out, &params, args.max_qp, &|done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    let out = json!({
        "out": written.dir,
        "frames": written.frames,
        "keyframe_interval": written.interval.map(|(a, b)| [a, b]),
        "psa": written.psa,
    });
    write_json(&out, None)
}

fn review(file: Option<PathBuf>) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default().with_inner_size([1280.0, 800.0]).with_title("Stenoscope"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native("Stenoscope", options, Box::new(move |cc| Ok(Box::new(stenoscope::app::ui::ReviewApp::new(cc, file)))))
        .map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let Some(command) = &cli.command else {
        return match review(cli.file.clone()) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e:#}");
                ExitCode::FAILURE
            }
        };
    };
    let result = match command {
        Command::Review { file } => review(file.clone()),
        Command::Keyframe(a) => keyframe(a),
        Command::Synth(a) => synth(a),
        Command::Analyze(a) => analyze(a),
        Command::Bench(a) => bench(a),
        Command::Report(a) => report(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
