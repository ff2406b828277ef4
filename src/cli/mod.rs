//! The command line: the subcommands, their arguments and their dispatch.

mod args;
mod commands;
mod output;
mod synth;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use args::{
    AnalyzeArgs, BatchArgs, BenchArgs, CalibrateLightArgs, KeyframeArgs, MergeArgs, ReportArgs,
    SeriesArgs, SynthArgs,
};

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
    /// Find the spot's μ from a procedure and write it into a copy of the calibration.
    CalibrateLight(CalibrateLightArgs),
    /// Measure and write a one-page PDF report a clinician can file.
    Report(ReportArgs),
    /// Analyse many procedures (inputs or a manifest) into one JSON line each; shards for clusters.
    Batch(BatchArgs),
    /// Combine batch outputs (shards) and write the benchmark tables where ground truth is present.
    Merge(MergeArgs),
    /// List the series a DICOMDIR, a folder of DICOM files or a DICOM file holds (no patient values).
    Series(SeriesArgs),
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
            Err(e) => fail(&e),
        };
    };
    let result = match command {
        Command::Review { file } => review(file.clone()),
        Command::Keyframe(a) => commands::keyframe(a),
        Command::Synth(a) => synth::synth(a),
        Command::Analyze(a) => commands::analyze(a),
        Command::Bench(a) => commands::bench(a),
        Command::CalibrateLight(a) => commands::calibrate_light(a),
        Command::Report(a) => commands::report(a),
        Command::Batch(a) => commands::batch(a),
        Command::Merge(a) => commands::merge(a),
        Command::Series(a) => commands::series(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(&e),
    }
}

/// Prints the error with each of its causes once (most of the project's
/// errors already name their cause in their own message: "cannot read: Is a
/// directory" would otherwise repeat it after a colon).
fn fail(e: &anyhow::Error) -> ExitCode {
    eprintln!("error: {}", message(e));
    ExitCode::FAILURE
}

fn message(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}
