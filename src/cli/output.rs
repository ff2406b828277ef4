//! Progress bars on stderr, the analysis service run behind them, and JSON output.

use std::io::IsTerminal;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::AtomicBool;

use anyhow::Context;

use stenoscope::workflow::analyze::Stage;
use stenoscope::workflow::{ProcedureAnalysis, Request};

/// A progress bar on stderr when it is a terminal; nothing otherwise.
pub(crate) fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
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
pub(crate) fn run(req: &Request) -> anyhow::Result<ProcedureAnalysis> {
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
pub(crate) fn write_json(value: &impl serde::Serialize, out: Option<&Path>) -> anyhow::Result<()> {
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
