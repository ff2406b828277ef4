//! Mutation tests of every parser of outside input (issue 15, item 4), on stable Rust.
//!
//! Each target (`fuzzing::targets::TARGETS`) gets 10 000 mutated inputs a run
//! (1 000 for ONNX models) made from the committed seeds in `fuzz/seeds/NAME/`
//! by `fuzzing::mutate`, and every file in `fuzz/corpus/NAME/` (inputs that
//! once broke something) plus the seeds themselves are replayed. Every input
//! must end in an error that names the file or a valid result: a panic, an
//! abort, a single allocation over 1 GiB or no result within 10 s fails the
//! test and names the input (`fuzzing::harness` explains the child processes).
//!
//! Run longer or elsewhere in the input space:
//! `STENOSCOPE_FUZZ_SCALE=20 STENOSCOPE_FUZZ_SEED=7 cargo test --release --test fuzz_parsers`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod fuzzing;

use std::path::{Path, PathBuf};

use fuzzing::harness::{self, CHILD_ENV, Failure};
use fuzzing::mutate::{self, Rng};
use fuzzing::targets::{TARGETS, Target, target};

#[global_allocator]
static GUARD: harness::Guard = harness::Guard;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz")
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_file()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

fn seeds(t: &Target) -> Vec<Vec<u8>> {
    let s: Vec<Vec<u8>> = files_in(&root().join("seeds").join(t.name))
        .iter()
        .map(|p| std::fs::read(p).unwrap())
        .collect();
    assert!(!s.is_empty(), "no seeds in fuzz/seeds/{}", t.name);
    s
}

/// The replayed inputs: the corpus of inputs that once broke something, then the seeds.
fn corpus(t: &Target) -> Vec<PathBuf> {
    let mut v = files_in(&root().join("corpus").join(t.name));
    v.extend(files_in(&root().join("seeds").join(t.name)));
    v
}

fn base_seed() -> u64 {
    std::env::var("STENOSCOPE_FUZZ_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(0)
}

fn inputs(t: &Target) -> usize {
    let scale: f64 =
        std::env::var("STENOSCOPE_FUZZ_SCALE").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    ((t.inputs as f64 * scale).round() as usize).max(1)
}

/// Mutated input `i` of `t`: the same bytes in the parent and in every child.
fn mutated(t: &Target, seeds: &[Vec<u8>], i: usize) -> Vec<u8> {
    let seed =
        mutate::hash_name(t.name) ^ base_seed().wrapping_mul(0xA076_1D64_78BD_642F) ^ (i as u64);
    mutate::mutate(seeds, t.fields, &mut Rng::new(seed))
}

fn report(t: &Target, failures: &[Failure], input_of: impl Fn(usize) -> String) {
    if failures.is_empty() {
        return;
    }
    let lines: Vec<String> = failures
        .iter()
        .map(|f| format!("input {} ({}): {}", f.index, input_of(f.index), f.what))
        .collect();
    panic!(
        "{}: {} failing input(s); once fixed, copy each into fuzz/corpus/{}/\n{}",
        t.name,
        failures.len(),
        t.name,
        lines.join("\n\n")
    );
}

fn fuzz(name: &str) {
    let t = target(name);
    let n = inputs(t);
    let (failures, tally) = harness::run_children(t.name, false, 0, n, t.chunk);
    eprintln!(
        "{}: {n} inputs, {} valid, {} errors, {} failures",
        t.name,
        tally.valid,
        tally.errors,
        failures.len()
    );
    let seeds = seeds(t);
    let dir = harness::failure_dir(t.name);
    report(t, &failures, |i| {
        std::fs::create_dir_all(&dir).unwrap();
        let ext = Path::new(t.file).extension().and_then(|e| e.to_str()).unwrap_or("bin");
        let p = dir.join(format!("{i}.{ext}"));
        std::fs::write(&p, mutated(t, &seeds, i)).unwrap();
        format!("saved as {}", p.display())
    });
}

#[test]
fn corpus_and_seeds_replay() {
    for t in TARGETS {
        let files = corpus(t);
        let (failures, _) = harness::run_children(t.name, true, 0, files.len(), files.len().max(1));
        report(t, &failures, |i| files[i].display().to_string());
    }
}

#[test]
fn mp4_boxes_and_sample_index() {
    fuzz("mp4");
}

#[test]
fn h264_nal_units() {
    fuzz("h264");
}

#[test]
fn dicom_files() {
    fuzz("dicom");
}

#[test]
fn png_folders() {
    fuzz("png");
}

#[test]
fn jpeg_folders() {
    fuzz("jpeg");
}

#[test]
fn calib_json() {
    fuzz("calib_json");
}

#[test]
fn vicalib_xml() {
    fuzz("vicalib_xml");
}

#[test]
fn annotation_sidecar() {
    fuzz("sidecar");
}

#[test]
fn gt_json() {
    fuzz("gt_json");
}

#[test]
fn npy_depth_maps() {
    fuzz("npy");
}

#[test]
fn field_of_view_masks() {
    fuzz("fov_png");
}

#[test]
fn onnx_models() {
    fuzz("onnx");
}

/// The child's side: runs the inputs its parent names, between begin/end marks.
/// Without [`CHILD_ENV`] (a normal test run) it does nothing.
#[test]
fn fuzz_child() {
    let Ok(spec) = std::env::var(CHILD_ENV) else { return };
    let parts: Vec<&str> = spec.split(':').collect();
    let t = target(parts[0]);
    let scratch = tempfile::tempdir().unwrap();
    let file = scratch.path().join(t.file);
    std::fs::create_dir_all(file.parent().unwrap()).unwrap();
    let check = |i: usize, errors: Vec<String>| {
        let valid = errors.is_empty();
        for e in errors {
            assert!(
                e.contains(t.names),
                "input {i}: the error does not name the file ({}): {e}",
                t.names
            );
        }
        valid
    };
    if parts[1] == "corpus" {
        let (first, count): (usize, usize) = (parts[2].parse().unwrap(), parts[3].parse().unwrap());
        let files = corpus(t);
        for (i, p) in files.iter().enumerate().skip(first).take(count) {
            harness::begin(i);
            std::fs::write(&file, std::fs::read(p).unwrap()).unwrap();
            let valid = check(i, (t.run)(scratch.path()));
            harness::end(i, valid);
        }
    } else {
        let (first, count): (usize, usize) = (parts[1].parse().unwrap(), parts[2].parse().unwrap());
        let seeds = seeds(t);
        for i in first..first + count {
            harness::begin(i);
            std::fs::write(&file, mutated(t, &seeds, i)).unwrap();
            let valid = check(i, (t.run)(scratch.path()));
            harness::end(i, valid);
        }
    }
    harness::done();
}

/// Rewrites `fuzz/seeds/mp4/openh264.mp4` and `fuzz/seeds/h264/openh264.mp4`, the
/// seed written by the project's own encoder and muxer (the others come from
/// ffmpeg; see fuzz/README.md). Run by hand: `-- --ignored write_seeds`.
#[test]
#[ignore]
fn write_seeds() {
    use stenoscope::io::mp4_writer::Mp4Encoder;
    use stenoscope::pipeline::frame::RgbFrame;
    let (w, h) = (64, 48);
    for sub in ["mp4", "h264"] {
        let path = root().join("seeds").join(sub).join("openh264.mp4");
        let mut enc = Mp4Encoder::create(&path, w, h, 25.0, 40, 4).unwrap();
        for k in 0..8usize {
            let data = (0..w * h * 3)
                .map(|i| {
                    let (x, y) = ((i / 3) % w, (i / 3) / w);
                    ((x * 4 + y * 2 + k * 16 + (i % 3) * 60) % 256) as u8
                })
                .collect();
            enc.push(&RgbFrame { width: w, height: h, data }).unwrap();
        }
        enc.finish().unwrap();
    }
}
