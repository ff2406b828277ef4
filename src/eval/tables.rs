//! The benchmark's output files: `tables.md` (Tables 2 and 3 as Markdown),
//! `table2.csv`, `table3.csv` and `per_sequence.csv`.

use std::path::{Path, PathBuf};

use super::bench::{SeqResult, Table2Row, Table3Row, markdown};

#[derive(Debug, thiserror::Error)]
pub enum TablesError {
    #[error("{}: cannot write: {reason}", .path.display())]
    Write { path: PathBuf, reason: String },
}

type Rows<'a> = dyn Fn(&mut csv::Writer<std::fs::File>) -> csv::Result<()> + 'a;

fn write_csv(path: &Path, rows: &Rows<'_>) -> Result<(), TablesError> {
    let err = |e: &dyn std::fmt::Display| TablesError::Write {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    let mut w = csv::Writer::from_path(path).map_err(|e| err(&e))?;
    rows(&mut w).map_err(|e| err(&e))?;
    w.flush().map_err(|e| err(&e))
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.4}"))
}

/// Writes the tables into `out` (created) and returns the Markdown.
///
/// # Errors
/// [`TablesError`] naming the file that could not be written.
pub fn write(
    out: &Path,
    t2: &[Table2Row],
    t3: &[Table3Row],
    results: &[SeqResult],
    n_sequences: usize,
) -> Result<String, TablesError> {
    std::fs::create_dir_all(out)
        .map_err(|e| TablesError::Write { path: out.to_path_buf(), reason: e.to_string() })?;
    let md = markdown(t2, t3, n_sequences);
    let md_path = out.join("tables.md");
    std::fs::write(&md_path, &md)
        .map_err(|e| TablesError::Write { path: md_path, reason: e.to_string() })?;
    write_csv(&out.join("table2.csv"), &|w| {
        w.write_record([
            "method",
            "correct_kf_pct",
            "psa_mae_correct",
            "psa_mae_all",
            "psd_mae_correct",
            "psd_mae_all",
            "psa_p",
            "psd_p",
        ])?;
        for r in t2 {
            w.write_record([
                r.method.name().to_string(),
                format!("{:.2}", r.correct_pct),
                opt(r.psa_mae_correct),
                opt(r.psa_mae_all),
                opt(r.psd_mae_correct),
                opt(r.psd_mae_all),
                opt(r.psa_p),
                opt(r.psd_p),
            ])?;
        }
        Ok(())
    })?;
    write_csv(&out.join("table3.csv"), &|w| {
        w.write_record([
            "method",
            "patient",
            "sequences",
            "psa_min",
            "psa_max",
            "psa_diff",
            "psd_min",
            "psd_max",
            "psd_diff",
        ])?;
        for r in t3 {
            let (a, b) = (r.psa_range.map(|x| x[0]), r.psa_range.map(|x| x[1]));
            let (c, d) = (r.psd_range.map(|x| x[0]), r.psd_range.map(|x| x[1]));
            w.write_record([
                r.method.name().to_string(),
                r.patient.clone(),
                r.sequences.join(" "),
                opt(a),
                opt(b),
                opt(r.psa_diff),
                opt(c),
                opt(d),
                opt(r.psd_diff),
            ])?;
        }
        Ok(())
    })?;
    write_csv(&out.join("per_sequence.csv"), &|w| {
        w.write_record([
            "sequence",
            "patient",
            "method",
            "keyframe",
            "correct",
            "psa",
            "psd",
            "psa_gt",
            "psd_gt",
            "psa_error",
            "psd_error",
            "note",
        ])?;
        for r in results {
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
    Ok(md)
}
