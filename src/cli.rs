//! Subcommands: argument parsing, progress bars and JSON output.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use serde_json::json;

use stenoscope::io::Decoder;
use stenoscope::pipeline::fov::FovSpec;
use stenoscope::pipeline::segment::SegmentParams;
use stenoscope::pipeline::stenosis::Reading;
use stenoscope::pipeline::track::TrackParams;
use stenoscope::workflow::analyze::{DepthChoice, Stage};
use stenoscope::workflow::keyframe::KeyframeParams;
use stenoscope::workflow::{ProcedureAnalysis, Request, TrackingStart};

#[derive(Parser)]
#[command(
    name = "stenoscope",
    version,
    about = "Measure subglottic stenosis from bronchoscopy video",
    args_conflicts_with_subcommands = true
)]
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
    /// Analyse many procedures (inputs or a manifest) into one JSON line each; shards for clusters.
    Batch(BatchArgs),
    /// Combine batch outputs (shards) and write the benchmark tables where ground truth is present.
    Merge(MergeArgs),
    /// List the series a DICOMDIR, a folder of DICOM files or a DICOM file holds (no patient values).
    Series(SeriesArgs),
}

#[derive(Args)]
struct SeriesArgs {
    /// A DICOMDIR, a folder of DICOM files, or one DICOM file.
    path: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct BatchArgs {
    /// Procedures to analyse (MP4, frame folder, any video ffmpeg reads).
    inputs: Vec<PathBuf>,
    /// A CSV with a `path` column and optional `calib`, `start`, `keyframe`, `label`.
    #[arg(long, conflicts_with = "inputs")]
    manifest: Option<PathBuf>,
    /// The JSON-lines output; procedures already in it are skipped (resume).
    #[arg(long)]
    out: PathBuf,
    /// Procedures analysed at a time.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// This process's shard, I/N (0-based); else Slurm's or Kubernetes' when set.
    #[arg(long)]
    shard: Option<String>,
    /// The number of shards of a Kubernetes Indexed Job (its completions).
    #[arg(long)]
    shards: Option<usize>,
    /// Analyse procedures that failed before again.
    #[arg(long)]
    retry_failed: bool,
    /// Depth: photometric or an ONNX model file.
    #[arg(long, default_value = "photometric")]
    depth: String,
    /// Half-width of the repeatability band, frames (0: none).
    #[arg(long, default_value_t = 10)]
    band: usize,
    /// Put DICOM inputs' patient and study values in the lines (else only the UIDs).
    #[arg(long)]
    include_patient: bool,
}

#[derive(Args)]
struct MergeArgs {
    /// Batch outputs (e.g. results-*.jsonl).
    inputs: Vec<PathBuf>,
    /// Where merged.jsonl and, with ground truth, the tables go.
    #[arg(long)]
    out: PathBuf,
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
    /// Also file the report as a DICOM Encapsulated PDF (in the source's study when it is DICOM).
    #[arg(long, value_name = "OUT.dcm")]
    dicom: Option<PathBuf>,
    /// Also write the measurement as a DICOM Comprehensive SR (TID 1500 measurement report).
    #[arg(long, value_name = "OUT.dcm")]
    dicom_sr: Option<PathBuf>,
    /// The Patient ID of the new study the DICOM objects go into when the input is not DICOM.
    #[arg(long, value_name = "ID")]
    patient_id: Option<String>,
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
    pass: PassArgs,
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
    /// Begin in the oropharynx (tongue base, epiglottis, bubbles, the scope turning away
    /// and back) before the final approach to the cords; gt.json gains `tracking_start_interval`.
    #[arg(long)]
    oropharynx: bool,
    /// With --oropharynx: frames of the approach, part of --frames (at least 60).
    #[arg(long, default_value_t = 110, requires = "oropharynx")]
    approach_frames: usize,
    /// Write a phantom dataset mirroring the paper's (16 sequences, 11 patients) into OUT instead.
    #[arg(long)]
    dataset: bool,
    /// With --dataset: only the first N sequences.
    #[arg(long, default_value_t = 16)]
    dataset_sequences: usize,
    /// Largest H.264 quantiser of video.mp4 (0–51; lower is larger and closer to the PNG frames).
    #[arg(long, default_value_t = 34)]
    max_qp: u8,
    /// Write the mismatch suite into OUT instead (phantoms whose photometry the calibration
    /// does not declare), analyse every case and print the per-perturbation table.
    #[arg(long, conflicts_with = "dataset")]
    mismatch_suite: bool,
    /// With --mismatch-suite: the unseen seeds (the figures that count; not for tuning).
    #[arg(long, requires = "mismatch_suite")]
    unseen: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum LensArg {
    Pinhole,
    Fisheye,
}

/// Keyframe-pass (step 1) parameters shared by the subcommands.
#[derive(Args, Clone)]
struct PassArgs {
    /// Tracking start: a 0-based frame (the paper's pedal press) or `auto` (where the scope
    /// faces the glottis). Without it, the default (frame 0).
    #[arg(long, value_parser = TrackingStart::parse)]
    start: Option<TrackingStart>,
    /// Field of view: auto, none (the whole frame), circle:cx,cy,r, polygon:x1,y1,x2,y2,… (pixel
    /// centres, any simple polygon) or mask:PNG (of the frame's size; brighter than mid-gray is inside).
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
    /// Video decoder for the pass over the frames: auto (the ffmpeg CLI's frames, fastest: openh264 with ffmpeg's colour conversion for H.264 without B-frames, else ffmpeg when installed), openh264 or ffmpeg.
    #[arg(long, value_enum, default_value = "auto")]
    decoder: DecoderArg,
    /// Camera calibration (calib.json or vicalib XML); its FOV circle replaces auto-detection.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Put a DICOM input's patient name, ID, birth date, sex and study values in the JSON
    /// (and patient ID and study date on a report). Without it only the UIDs are written.
    #[arg(long)]
    include_patient: bool,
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
    pass: PassArgs,
    /// Also write the JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Include per-frame detections, tracks and IoU (runs to the end of the video).
    #[arg(long)]
    per_frame: bool,
}

impl PassArgs {
    fn params(&self) -> anyhow::Result<KeyframeParams> {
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
    fn request(&self, input: &Path) -> anyhow::Result<Request> {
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

impl AnalyzeArgs {
    fn request(&self) -> anyhow::Result<Request> {
        Ok(Request {
            measure: true,
            keyframe: self.keyframe,
            depth: DepthChoice::parse(&self.depth).map_err(anyhow::Error::msg)?,
            reading: match self.reading {
                ReadingArg::Profile => Reading::Profile,
                ReadingArg::Paper => Reading::Paper,
            },
            band: self.band,
            ..self.pass.request(&self.input)?
        })
    }
}

/// A progress bar on stderr when it is a terminal; nothing otherwise.
fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    let style = indicatif::ProgressStyle::with_template(
        "{msg} [{bar:40}] {pos}/{len} frames ({per_sec}, eta {eta})",
    )
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
    .progress_chars("=> ");
    bar.set_style(style);
    bar.set_message(what.to_string());
    bar
}

/// One progress bar per stage of an analysis, each cleared when the next starts.
#[derive(Default)]
struct StageBars(Mutex<Option<(Stage, indicatif::ProgressBar)>>);

impl StageBars {
    fn update(&self, stage: Stage, done: usize, total: usize) {
        let mut current = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if current.as_ref().map(|c| c.0) != Some(stage) {
            if let Some((_, bar)) = current.take() {
                bar.finish_and_clear();
            }
            let name = match stage {
                Stage::Keyframe => "step 1",
                Stage::Measure => "step 2",
                Stage::Band => "band",
                Stage::Uncertainty => "light sensitivity",
            };
            *current = Some((stage, progress_bar(total as u64, name)));
        }
        if let Some((_, bar)) = current.as_ref() {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        }
    }

    fn finish(&self) {
        if let Some((_, bar)) = self.0.lock().unwrap_or_else(|e| e.into_inner()).take() {
            bar.finish_and_clear();
        }
    }
}

/// Runs the analysis service with progress bars on stderr.
fn run(req: &Request) -> anyhow::Result<ProcedureAnalysis> {
    let bars = StageBars::default();
    let a = stenoscope::workflow::analyze(
        req,
        &|s, d, t| bars.update(s, d, t),
        &AtomicBool::new(false),
    );
    bars.finish();
    let a = a?;
    if a.fov.is_low_confidence() {
        eprintln!(
            "warning: {}: the field of view ({}) was found with low confidence; \
             check it, and if it is wrong {}",
            req.input.display(),
            a.fov.summary(),
            stenoscope::pipeline::fov::GIVE_BY_HAND
        );
    }
    Ok(a)
}

/// Prints `value` as pretty JSON and writes it to `out` when given, serialized
/// straight into each stream: no `Value` tree and no text of the whole document.
fn series(args: &SeriesArgs) -> anyhow::Result<()> {
    use stenoscope::io::dicom::series;
    let found = series::list(&args.path)?;
    if args.json {
        return write_json(&found, None);
    }
    if found.is_empty() {
        anyhow::bail!("{}: holds no DICOM files", args.path.display());
    }
    print!("{}", series::describe(&found));
    Ok(())
}

fn write_json(value: &impl serde::Serialize, out: Option<&Path>) -> anyhow::Result<()> {
    use std::io::Write;
    let pretty = |w: &mut dyn Write| -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(w);
        serde_json::to_writer_pretty(&mut w, value)?;
        writeln!(w)?;
        w.flush()
    };
    pretty(&mut std::io::stdout().lock()).context("cannot write to stdout")?;
    if let Some(path) = out {
        std::fs::File::create(path)
            .and_then(|mut f| pretty(&mut f))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// The keyframe JSON: the analysis' fields, then `per_frame` serialized from the
/// records themselves. A 20-minute recording has 30 000 of them; as a `Value`
/// tree, printed to a string and copied once more for the file, they cost tens
/// of megabytes at the end of the run (below the decoding peak on the
/// recordings of `tools/memory-bench.sh`, but growing with the length).
#[derive(serde::Serialize)]
struct KeyframeJson<'a> {
    #[serde(flatten)]
    head: &'a serde_json::Value,
    #[serde(skip_serializing_if = "Option::is_none")]
    per_frame: Option<&'a [stenoscope::workflow::keyframe::FrameRecord]>,
}

/// Measures as `analyze` says, writes the mesh if asked, and returns the analysis and its JSON.
fn analysis(args: &AnalyzeArgs) -> anyhow::Result<(ProcedureAnalysis, serde_json::Value)> {
    let a = run(&args.request()?)?;
    let mut json = serde_json::to_value(&a)?;
    if let (Some(mesh), Some(fa)) = (&args.mesh, a.measured.as_ref().and_then(|m| m.frame.as_ref()))
    {
        stenoscope::io::ply::write(mesh, &fa.cloud, &fa.frame)?;
        json["mesh"] = json!(mesh);
    }
    Ok((a, json))
}

fn analyze(args: &AnalyzeArgs) -> anyhow::Result<()> {
    let (_, json) = analysis(args)?;
    write_json(&json, args.json.as_deref())
}

fn report(args: &ReportArgs) -> anyhow::Result<()> {
    if args.patient_id.is_some() && args.dicom.is_none() && args.dicom_sr.is_none() {
        anyhow::bail!("--patient-id names the patient of DICOM output: give --dicom or --dicom-sr");
    }
    let (a, mut json) = analysis(&args.analysis)?;
    let meta = stenoscope::report::ReportMeta {
        label: &args.label,
        operator: &args.operator,
        include_patient: args.analysis.pass.include_patient,
    };
    let (bytes, date) = stenoscope::report::build(&a, &meta)?;
    // The DICOM objects first: they are checked (patient, measurement) before any file is written.
    let outputs = stenoscope::report::dicom::Outputs {
        pdf: args.dicom.as_deref(),
        sr: args.dicom_sr.as_deref(),
        patient_id: args.patient_id.as_deref(),
    };
    if outputs.pdf.is_some() || outputs.sr.is_some() {
        let filed = stenoscope::report::dicom::file(&a, &bytes, &outputs)?;
        for p in [outputs.pdf, outputs.sr].into_iter().flatten() {
            eprintln!("DICOM written to {} (study {})", p.display(), filed.study_instance_uid);
        }
    }
    std::fs::write(&args.out, bytes)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    json["report"] =
        json!({"pdf": args.out, "label": args.label, "operator": args.operator, "date": date});
    if let Some(p) = &args.dicom {
        json["report"]["dicom"] = json!(p);
    }
    if let Some(p) = &args.dicom_sr {
        json["report"]["dicom_sr"] = json!(p);
    }
    write_json(&json, args.analysis.json.as_deref())?;
    if let Some(csv_path) = &args.csv {
        let mut w = csv::Writer::from_path(csv_path)
            .with_context(|| format!("cannot write {}", csv_path.display()))?;
        let num = |k: &str| json[k].as_f64().map_or(String::new(), |v| format!("{v:.4}"));
        let pair = |k: &str, i: usize| match &json[k][i] {
            serde_json::Value::Number(n) if n.is_u64() => n.to_string(),
            v => v.as_f64().map_or(String::new(), |v| format!("{v:.4}")),
        };
        let band = |k: &str, i: usize| {
            json["band"][k][i].as_f64().map_or(String::new(), |v| format!("{v:.4}"))
        };
        w.write_record([
            "label",
            "operator",
            "date",
            "input",
            "keyframe",
            "keyframe_source",
            "psa",
            "psd",
            "psa_band_min",
            "psa_band_median",
            "psa_band_max",
            "psa_interval_low",
            "psa_interval_high",
            "psd_interval_low",
            "psd_interval_high",
            "grade_range_low",
            "grade_range_high",
            "myer_cotton",
            "depth_model",
            "measurable",
        ])?;
        w.write_record([
            args.label.clone(),
            args.operator.clone(),
            date,
            args.analysis.input.display().to_string(),
            json["keyframe"].as_u64().map_or(String::new(), |k| k.to_string()),
            json["keyframe_source"].as_str().unwrap_or_default().to_string(),
            num("psa"),
            num("psd"),
            band("psa", 0),
            band("psa", 1),
            band("psa", 2),
            pair("psa_interval", 0),
            pair("psa_interval", 1),
            pair("psd_interval", 0),
            pair("psd_interval", 1),
            pair("grade_range", 0),
            pair("grade_range", 1),
            json["myer_cotton"].as_str().unwrap_or_default().to_string(),
            json["depth_model"].as_str().unwrap_or_default().to_string(),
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
                    eprintln!(
                        "sam: skipped: it needs --sam-encoder and --sam-decoder (ONNX exports of SAM or MobileSAM)"
                    );
                } else {
                    methods.push(Method::Sam);
                }
            }
            other => anyhow::bail!(
                "unknown method '{other}' in --methods: expected intensity, slic, sam or manual"
            ),
        }
    }
    let mut sam = match (&args.sam_encoder, &args.sam_decoder) {
        (Some(e), Some(d)) if methods.contains(&Method::Sam) => Some(b::SamRunner {
            sam: stenoscope::io::sam::Sam::load(e, d, stenoscope::io::sam::SamNames::default())?,
            stride: args.sam_stride,
        }),
        _ => None,
    };
    let depth = DepthChoice::parse(&args.depth).map_err(anyhow::Error::msg)?;
    let seqs = stenoscope::eval::dataset::load(&args.dataset)?;
    let bar = progress_bar((seqs.len() * methods.len()) as u64, "bench");
    let mut results = Vec::new();
    for (i, seq) in seqs.iter().enumerate() {
        for (j, &m) in methods.iter().enumerate() {
            bar.set_message(format!("{} {}", seq.name, m.name()));
            results.push(b::run_one(seq, m, &depth, sam.as_mut()));
            bar.set_position((i * methods.len() + j + 1) as u64);
        }
    }
    bar.finish_and_clear();
    let t2: Vec<b::Table2Row> = methods.iter().map(|&m| b::table2(m, &results)).collect();
    let t3: Vec<b::Table3Row> = methods.iter().flat_map(|&m| b::table3(m, &results)).collect();
    let md = stenoscope::eval::tables::write(&args.out, &t2, &t3, &results, seqs.len())?;
    println!("{md}");
    eprintln!("tables written to {}", args.out.display());
    Ok(())
}

fn keyframe(args: &KeyframeArgs) -> anyhow::Result<()> {
    let req = Request { to_end: args.per_frame, ..args.pass.request(&args.input)? };
    let a = run(&req)?;
    let mut head = serde_json::to_value(&a)?;
    head["elapsed_ms"] = json!(a.timings.keyframe);
    let per_frame = args.per_frame.then_some(a.per_frame.as_slice());
    write_json(&KeyframeJson { head: &head, per_frame }, args.json.as_deref())
}

fn batch(args: &BatchArgs) -> anyhow::Result<()> {
    use stenoscope::eval::batch::{self, Item, Shard};
    let items = match &args.manifest {
        Some(m) => batch::read_manifest(m)?,
        None if args.inputs.is_empty() => {
            anyhow::bail!("batch needs INPUT… or --manifest FILE.csv")
        }
        None => args.inputs.iter().map(|p| Item::new(p)).collect(),
    };
    let shard = match &args.shard {
        Some(s) => Shard::parse(s)?,
        None => {
            batch::shard_from_env(&|k| std::env::var(k).ok(), args.shards)?.unwrap_or(Shard::ALL)
        }
    };
    let mine = shard.take(&items);
    let base = Request {
        depth: DepthChoice::parse(&args.depth).map_err(anyhow::Error::msg)?,
        band: args.band,
        include_patient: args.include_patient,
        ..Request::new(Path::new(""))
    };
    let options = format!("depth={}|band={}", args.depth, args.band);
    let bar = progress_bar(mine.len() as u64, &format!("batch {}/{}", shard.index, shard.count));
    let summary =
        batch::run(&mine, &base, &options, &args.out, args.jobs, args.retry_failed, &|d, t| {
            bar.set_length(t as u64);
            bar.set_position(d as u64);
        })?;
    bar.finish_and_clear();
    eprintln!(
        "shard {}/{}: {} analysed, {} failed, {} already in {}",
        shard.index,
        shard.count,
        summary.done,
        summary.failed,
        summary.skipped,
        args.out.display()
    );
    Ok(())
}

fn merge(args: &MergeArgs) -> anyhow::Result<()> {
    use stenoscope::eval::{batch, bench as b};
    if args.inputs.is_empty() {
        anyhow::bail!("merge needs the batch outputs to combine");
    }
    let lines = batch::merge(&args.inputs)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let merged = args.out.join("merged.jsonl");
    let text: String = lines.iter().map(|v| format!("{v}\n")).collect();
    std::fs::write(&merged, text).with_context(|| format!("cannot write {}", merged.display()))?;
    let results = batch::scored(&lines);
    if !results.is_empty() {
        let t2 = vec![b::table2(b::Method::Intensity, &results)];
        let t3 = b::table3(b::Method::Intensity, &results);
        let md = stenoscope::eval::tables::write(&args.out, &t2, &t3, &results, results.len())?;
        println!("{md}");
    }
    eprintln!("{} procedures merged into {}", lines.len(), merged.display());
    Ok(())
}

fn parse_size(s: &str) -> anyhow::Result<(usize, usize)> {
    let (w, h) =
        s.split_once(['x', 'X']).with_context(|| format!("--size must be WxH, got '{s}'"))?;
    Ok((
        w.trim().parse().with_context(|| format!("bad width in --size '{s}'"))?,
        h.trim().parse().with_context(|| format!("bad height in --size '{s}'"))?,
    ))
}

/// Writes the mismatch suite into `args.out`, one folder per case, analyses each
/// with its calibration as written and prints the tables (also `mismatch.md`).
fn mismatch_suite(args: &SynthArgs) -> anyhow::Result<()> {
    use stenoscope::eval::mismatch as em;
    use stenoscope::synth::mismatch::{self as sm, Kind, SeedSet};
    let seeds = if args.unseen { SeedSet::Unseen } else { SeedSet::Working };
    let cases = sm::suite(seeds);
    let bar = progress_bar(cases.len() as u64, "mismatch suite");
    let mut results = Vec::new();
    for c in &cases {
        bar.set_message(c.name.clone());
        let dir = args.out.join(&c.name);
        sm::write(&dir, &c.params, &c.perturbation, &|_, _| {})?;
        let truth = |k| sm::true_depth(&c.params, k).ok();
        results.push(em::score(&dir, &c.name, &truth)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let kinds: Vec<&str> = Kind::ALL.iter().map(Kind::name).collect();
    let md = em::markdown(&format!("Mismatch suite, {} seeds", seeds.name()), &results, &kinds);
    let md_path = args.out.join("mismatch.md");
    std::fs::write(&md_path, &md).with_context(|| format!("cannot write {}", md_path.display()))?;
    println!("{md}");
    Ok(())
}

fn synth(args: &SynthArgs) -> anyhow::Result<()> {
    use stenoscope::synth::{Lens, SynthParams, airway::Stenosis};
    if args.mismatch_suite {
        return mismatch_suite(args);
    }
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
        approach_frames: if args.oropharynx { args.approach_frames } else { 0 },
        ..SynthParams::default()
    };
    if args.dataset {
        let plan = stenoscope::synth::output::dataset_plan(&params);
        let plan: Vec<_> = plan.into_iter().take(args.dataset_sequences).collect();
        let bar = progress_bar((plan.len() * args.frames) as u64, "rendering dataset");
        let mut rows = Vec::new();
        for (k, (name, p)) in plan.iter().enumerate() {
            let w = stenoscope::synth::output::write(
                &args.out.join(name),
                p,
                args.max_qp,
                &|done, _| bar.set_position((k * args.frames + done) as u64),
            )?;
            rows.push(json!({"sequence": name, "patient": p.patient, "psa": w.psa, "keyframe_interval": w.interval.map(|(a, b)| [a, b])}));
        }
        bar.finish_and_clear();
        return write_json(&json!({"out": args.out, "sequences": rows}), None);
    }
    let bar = progress_bar(args.frames as u64, "rendering");
    let written = stenoscope::synth::output::write(&args.out, &params, args.max_qp, &|done, _| {
        bar.set_position(done as u64)
    })?;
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
        viewport: eframe::egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_title("Stenoscope"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "Stenoscope",
        options,
        Box::new(move |cc| Ok(Box::new(stenoscope::app::ui::ReviewApp::new(cc, file)))),
    )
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
        Command::Batch(a) => batch(a),
        Command::Merge(a) => merge(a),
        Command::Series(a) => series(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
