//! `stenoscope bench` on a small phantom dataset: Tables 2 and 3 come out as
//! Markdown and CSV, and our intensity method selects every keyframe correctly.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stenoscope"))
}

fn dataset() -> PathBuf {
    common::bench_dataset()
}

#[test]
fn bench_writes_tables_and_intensity_gets_every_keyframe() {
    let data = dataset();
    let out = tempfile::tempdir().unwrap();
    let o = bin()
        .arg("bench")
        .arg(&data)
        .args(["--methods", "intensity,manual,sam", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("sam: skipped"), "{stderr}");
    let md = std::fs::read_to_string(out.path().join("tables.md")).unwrap();
    assert!(md.contains("Table 2") && md.contains("Table 3"), "{md}");
    let mut rdr = csv::Reader::from_path(out.path().join("table2.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    let intensity = rows.iter().find(|r| &r[0] == "intensity").unwrap();
    assert_eq!(&intensity[1], "100.00", "correct keyframes: {intensity:?}");
    let manual = rows.iter().find(|r| &r[0] == "manual").unwrap();
    assert_eq!(&manual[1], "100.00");
    // Patient B is repeated three times: a Table 3 row with a Diff.
    let t3 = std::fs::read_to_string(out.path().join("table3.csv")).unwrap();
    assert!(t3.lines().any(|l| l.starts_with("intensity,B,seq02 seq03 seq04,")), "{t3}");
    let per = std::fs::read_to_string(out.path().join("per_sequence.csv")).unwrap();
    assert_eq!(per.lines().count(), 1 + 4 * 2, "{per}");
    assert!(
        per.lines().skip(1).all(|l| l.split(',').nth(5).is_some_and(|psa| !psa.is_empty())),
        "every sequence measured: {per}"
    );
}

#[test]
fn bench_on_a_folder_without_sequences_is_a_clear_error() {
    let empty = tempfile::tempdir().unwrap();
    let o = bin().arg("bench").arg(empty.path()).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && stderr.contains("no sequence folders")
            && !stderr.contains("panicked"),
        "{stderr}"
    );
    let o = bin()
        .arg("bench")
        .arg(empty.path())
        .args(["--methods", "intensity,magic"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown method 'magic'"));
}

#[test]
fn sam_baseline_runs_with_a_model_pair() {
    let data = dataset();
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models");
    let out = tempfile::tempdir().unwrap();
    let o = bin()
        .arg("bench")
        .arg(&data)
        .args(["--methods", "sam", "--sam-stride", "10", "--sam-encoder"])
        .arg(models.join("sam_tiny_encoder.onnx"))
        .arg("--sam-decoder")
        .arg(models.join("sam_tiny_decoder.onnx"))
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let per = std::fs::read_to_string(out.path().join("per_sequence.csv")).unwrap();
    assert_eq!(per.lines().filter(|l| l.contains(",sam,")).count(), 4, "{per}");
    let t2 = std::fs::read_to_string(out.path().join("table2.csv")).unwrap();
    assert!(t2.lines().any(|l| l.starts_with("sam,")), "{t2}");
}
