//! Bad inputs through the real binary: each gives a non-zero exit and a clear
//! message naming the file, never a panic.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// Runs `stenoscope keyframe PATH` and returns (success, stderr).
fn keyframe(path: &Path, path_env: Option<&str>) -> (bool, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_stenoscope"));
    cmd.arg("keyframe").arg(path);
    if let Some(p) = path_env {
        cmd.env("PATH", p);
    }
    let out = cmd.output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn assert_clear_error(path: &Path, needle: &str) {
    let (ok, err) = keyframe(path, None);
    assert!(!ok, "{} should fail", path.display());
    assert!(!err.contains("panicked"), "panic on {}: {err}", path.display());
    let name = path.file_name().unwrap().to_string_lossy();
    assert!(err.contains(&*name), "message does not name the file: {err}");
    assert!(err.to_lowercase().contains(needle), "message lacks '{needle}': {err}");
}

#[test]
fn zero_byte_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("empty.mp4");
    std::fs::write(&p, b"").unwrap();
    assert_clear_error(&p, "empty");
}

#[test]
fn truncated_mp4_with_index_at_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cut.mp4");
    let bytes = std::fs::read(data("bframes_high.mp4")).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 3]).unwrap();
    assert_clear_error(&p, "not a valid mp4");
}

#[test]
fn truncated_mp4_with_index_at_the_start() {
    // Move the index first (as "faststart" files have it), then cut the media data.
    let dir = tempfile::tempdir().unwrap();
    let fast = dir.path().join("fast.mp4");
    let bytes = std::fs::read(data("bframes_high.mp4")).unwrap();
    std::fs::write(&fast, faststart(&bytes)).unwrap();
    assert!(keyframe(&fast, None).0, "the rewritten file must still be valid");
    let cut = dir.path().join("fast_cut.mp4");
    let fb = std::fs::read(&fast).unwrap();
    std::fs::write(&cut, &fb[..fb.len() * 2 / 3]).unwrap();
    assert_clear_error(&cut, "truncated");
}

/// Reorders top-level boxes to ftyp, moov, rest, and shifts chunk offsets (stco) accordingly.
fn faststart(bytes: &[u8]) -> Vec<u8> {
    let mut boxes = Vec::new();
    let mut p = 0;
    while p + 8 <= bytes.len() {
        let size = u32::from_be_bytes(bytes[p..p + 4].try_into().unwrap()) as usize;
        boxes.push((bytes[p + 4..p + 8].to_vec(), p, size));
        p += size;
    }
    let moov = boxes.iter().find(|b| b.0 == b"moov").unwrap().clone();
    let mut moov_bytes = bytes[moov.1..moov.1 + moov.2].to_vec();
    // Every box before moov moves by moov's size when moov goes right after ftyp.
    let shift = moov.2 as u32;
    let mut i = 0;
    while i + 8 < moov_bytes.len() {
        if &moov_bytes[i..i + 4] == b"stco" {
            let count = u32::from_be_bytes(moov_bytes[i + 8..i + 12].try_into().unwrap()) as usize;
            for k in 0..count {
                let o = i + 12 + 4 * k;
                let v = u32::from_be_bytes(moov_bytes[o..o + 4].try_into().unwrap()) + shift;
                moov_bytes[o..o + 4].copy_from_slice(&v.to_be_bytes());
            }
        }
        i += 1;
    }
    let mut out = Vec::new();
    for b in boxes.iter().filter(|b| b.0 == b"ftyp") {
        out.extend_from_slice(&bytes[b.1..b.1 + b.2]);
    }
    out.extend_from_slice(&moov_bytes);
    for b in boxes.iter().filter(|b| b.0 != b"ftyp" && b.0 != b"moov") {
        out.extend_from_slice(&bytes[b.1..b.1 + b.2]);
    }
    out
}

#[test]
fn text_file_renamed_mp4() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("notes.mp4");
    std::fs::write(&p, "patient notes, not a video\n").unwrap();
    assert_clear_error(&p, "renamed");
}

#[test]
fn folder_with_no_images() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("no_frames_here");
    std::fs::create_dir(&sub).unwrap();
    std::fs::write(sub.join("readme.txt"), "x").unwrap();
    assert_clear_error(&sub, "no png or jpeg");
}

#[test]
fn frames_of_mixed_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("mixed");
    std::fs::create_dir(&sub).unwrap();
    image::RgbImage::new(8, 6).save(sub.join("000000.png")).unwrap();
    image::RgbImage::new(8, 6).save(sub.join("000001.png")).unwrap();
    image::RgbImage::new(10, 6).save(sub.join("000002.png")).unwrap();
    let (ok, err) = keyframe(&sub, None);
    assert!(!ok && !err.contains("panicked"));
    assert!(err.contains("000002.png") && err.contains("10x6") && err.contains("8x6"), "{err}");
}

#[test]
fn missing_file() {
    let dir = tempfile::tempdir().unwrap();
    assert_clear_error(&dir.path().join("nowhere.mp4"), "not found");
}

#[test]
fn other_container_without_ffmpeg_says_how_to_enable_it() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("clip.avi");
    std::fs::write(&p, b"RIFF\0\0\0\0AVI LIST").unwrap();
    let empty_path = tempfile::tempdir().unwrap();
    let (ok, err) = keyframe(&p, Some(empty_path.path().to_str().unwrap()));
    assert!(!ok && !err.contains("panicked"));
    assert!(err.contains("clip.avi") && err.contains("ffmpeg") && err.contains("install"), "{err}");
}

#[test]
fn tracking_start_out_of_range() {
    let out = Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .args(["keyframe", "--start", "500"])
        .arg(data("bframes_high.mp4"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("500") && err.contains("bframes_high.mp4"),
        "{err}"
    );
}

/// Runs `keyframe` on the committed clip with a calibration file holding `json`: (success, stderr).
fn keyframe_with_calibration(json: &str) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let cal = dir.path().join("calib.json");
    std::fs::write(&cal, json).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .arg("keyframe")
        .arg(data("bframes_high.mp4"))
        .arg("--calib")
        .arg(&cal)
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn calibration_of_another_aspect_ratio_is_refused_naming_both_sizes() {
    let (ok, err) = keyframe_with_calibration(
        r#"{"model": "pinhole", "width": 640, "height": 640, "fx": 300, "fy": 300, "cx": 320, "cy": 320}"#,
    );
    assert!(
        !ok && err.contains("160x128") && err.contains("640x640") && err.contains("calib.json"),
        "{err}"
    );
}

#[test]
fn invalid_calibration_file_is_a_clear_error() {
    let (ok, err) = keyframe_with_calibration(
        r#"{"model": "pinhole", "width": 160, "height": 128, "fx": -3, "fy": 300, "cx": 80, "cy": 64}"#,
    );
    assert!(!ok && err.contains("'fx' must be positive") && err.contains("calib.json"), "{err}");
}

#[test]
fn calibration_whose_projection_folds_or_collapses_is_refused_naming_the_field() {
    let kb = |k: &str| {
        format!(
            r#"{{"model": "kannala_brandt", "width": 160, "height": 128, "fx": 60, "fy": 60, "cx": 79.5, "cy": 63.5, "distortion": {k}}}"#
        )
    };
    // A distortion term off by orders of magnitude, either way.
    for k in ["[1e9, 0, 0, 0]", "[-1e9, 0, 0, 0]", "[0, -3, 0, 0]"] {
        let (ok, err) = keyframe_with_calibration(&kb(k));
        assert!(!ok && err.contains("calib.json") && err.contains("'distortion'"), "{k}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // A sane lens on the same clip is accepted.
    let (ok, err) = keyframe_with_calibration(&kb("[-0.035, 0.004, -0.0003, 0]"));
    assert!(ok, "{err}");
}

/// An error that names its cause says it once: the message of an unreadable
/// calibration (a folder named calib.json) holds the system's reason a single
/// time.
#[test]
fn a_cause_is_said_once() {
    let dir = tempfile::tempdir().unwrap();
    let clip = data("bframes_high.mp4");
    let calib = dir.path().join("calib.json");
    std::fs::create_dir(&calib).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .arg("analyze")
        .arg(&clip)
        .arg("--calib")
        .arg(&calib)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("calib.json: cannot read"), "{err}");
    assert_eq!(err.matches("os error").count(), 1, "{err}");
}
