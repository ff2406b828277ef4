//! `stenoscope batch` and `merge`: three shards run as three processes at once
//! give, merged, the lines and tables of one process; a batch resumes, keeps a
//! failure as a line and goes on, and takes its shard from Slurm's environment.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stenoscope"))
}

/// The dataset's videos in a manifest, plus `extra` rows.
fn manifest(dir: &Path, extra: &str) -> PathBuf {
    let data = common::bench_dataset();
    let mut text = String::from("path,label\n");
    for s in ["seq01", "seq02", "seq03", "seq04"] {
        text += &format!("{},{s}\n", data.join(s).join("video.mp4").display());
    }
    text += extra;
    let m = dir.join("manifest.csv");
    std::fs::write(&m, text).unwrap();
    m
}

fn batch(m: &Path, out: &Path, extra: &[&str], env: &[(&str, &str)]) -> String {
    let o = bin()
        .args(["batch", "--band", "2", "--manifest"])
        .arg(m)
        .arg("--out")
        .arg(out)
        .args(extra)
        .envs(env.iter().copied())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success() && !stderr.contains("panicked"), "{stderr}");
    stderr
}

/// The lines of a JSON-lines file without their timings, sorted by key.
fn lines(path: &Path) -> Vec<serde_json::Value> {
    let mut v: Vec<serde_json::Value> = std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let mut j: serde_json::Value = serde_json::from_str(l).unwrap();
            j.as_object_mut().unwrap().remove("timings_ms");
            j
        })
        .collect();
    v.sort_by(|a, b| a["key"].as_str().cmp(&b["key"].as_str()));
    v
}

fn merge(inputs: &[PathBuf], out: &Path) {
    let o = bin().arg("merge").args(inputs).arg("--out").arg(out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn three_shards_at_once_merge_to_what_one_process_gives() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path(), "");
    let single = dir.path().join("single.jsonl");
    batch(&m, &single, &[], &[]);
    let shards: Vec<PathBuf> =
        (0..3).map(|i| dir.path().join(format!("results-{i}.jsonl"))).collect();
    let children: Vec<_> = shards
        .iter()
        .enumerate()
        .map(|(i, out)| {
            bin()
                .args(["batch", "--band", "2", "--manifest"])
                .arg(&m)
                .arg("--out")
                .arg(out)
                .args(["--shard", &format!("{i}/3")])
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    // Shard i holds every third procedure from the i-th.
    assert_eq!(lines(&shards[0]).len(), 2);
    assert_eq!(lines(&shards[1]).len(), 1);
    let (one, three) = (dir.path().join("one"), dir.path().join("three"));
    merge(std::slice::from_ref(&single), &one);
    merge(&shards, &three);
    let a = lines(&one.join("merged.jsonl"));
    assert_eq!(a.len(), 4);
    assert!(
        a.iter()
            .all(|l| l["status"] == "ok" && l["psa"].is_number() && l["psa_interval"].is_array()),
        "{a:?}"
    );
    assert_eq!(a, lines(&three.join("merged.jsonl")));
    for t in ["table2.csv", "table3.csv", "per_sequence.csv"] {
        let (x, y) = (
            std::fs::read_to_string(one.join(t)).unwrap(),
            std::fs::read_to_string(three.join(t)).unwrap(),
        );
        assert_eq!(x, y, "{t}");
    }
    let t2 = std::fs::read_to_string(one.join("table2.csv")).unwrap();
    assert!(t2.lines().nth(1).unwrap().starts_with("intensity,100.00"), "{t2}");
}

#[test]
fn a_batch_resumes_keeps_failures_as_lines_and_follows_slurm() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("gone.mp4");
    let m = manifest(dir.path(), &format!("{},gone\n", missing.display()));
    let out = dir.path().join("out.jsonl");
    // Slurm array 1..3 (minimum 1), task 2: shard 1 of 3 -> procedures 1 and 4 (seq02, gone).
    let slurm = [
        ("SLURM_ARRAY_TASK_ID", "2"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_COUNT", "3"),
    ];
    let err = batch(&m, &out, &[], &slurm);
    assert!(err.contains("shard 1/3") && err.contains("1 failed"), "{err}");
    let l = lines(&out);
    let labels: Vec<&str> = l.iter().map(|v| v["label"].as_str().unwrap()).collect();
    assert_eq!(labels.len(), 2);
    assert!(labels.contains(&"seq02") && labels.contains(&"gone"), "{labels:?}");
    let failed = l.iter().find(|v| v["label"] == "gone").unwrap();
    assert_eq!(failed["status"], "failed");
    assert!(failed["error"].as_str().unwrap().contains("gone.mp4"), "{failed}");
    // Run again: nothing to do; with --retry-failed only the failure is tried again.
    let err = batch(&m, &out, &[], &slurm);
    assert!(err.contains("0 analysed, 0 failed, 2 already"), "{err}");
    let err = batch(&m, &out, &["--retry-failed"], &slurm);
    assert!(err.contains("0 analysed, 1 failed, 1 already"), "{err}");
    // A bad manifest is a clear error naming the file and line.
    std::fs::write(&m, "path,start\nv.mp4,soon\n").unwrap();
    let o = bin().args(["batch", "--manifest"]).arg(&m).arg("--out").arg(&out).output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("manifest.csv") && e.contains("line 2"), "{e}");
}
