//! A recording with one damaged packet keeps working: the frames from the
//! damaged one up to the next sync sample are lost and reported as
//! `decode_error`, the tracker treats them as frames where no component
//! qualifies, every other frame decodes as in the intact file, and seeking past
//! the damage works.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use common::damaged;

use std::path::{Path, PathBuf};
use std::process::Command;

fn demo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/demo")
}

fn run(args: &[&str], input: &Path) -> (bool, serde_json::Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .arg(args[0])
        .arg(input)
        .args(&args[1..])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    (out.status.success(), serde_json::from_slice(&out.stdout).unwrap_or_default(), stderr)
}

/// The frames of `per_frame` records marked `decode_error`.
fn lost(per_frame: &serde_json::Value) -> Vec<u64> {
    per_frame
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["decode_error"] == true)
        .map(|r| r["frame"].as_u64().unwrap())
        .collect()
}

#[test]
fn a_damaged_packet_loses_only_its_gop_remainder_on_both_decoders() {
    let dir = tempfile::tempdir().unwrap();
    let bad = damaged(dir.path(), 60);
    let intact = demo().join("video.mp4");
    // Both decoders give openh264's frames on the damaged file: the ffmpeg CLI drops
    // the bad packet, so the pass falls back to openh264 behind our own index.
    let (ok, good, err) = run(&["keyframe", "--per-frame", "--decoder", "openh264"], &intact);
    assert!(ok, "{err}");
    for decoder in ["openh264", "auto"] {
        let (ok, j, err) = run(&["keyframe", "--per-frame", "--decoder", decoder], &bad);
        assert!(ok, "{decoder}: {err}");
        assert_eq!(j["decoder"], "openh264", "{decoder}");
        assert_eq!(lost(&j["per_frame"]), (60..75).collect::<Vec<u64>>(), "{decoder}");
        assert_eq!(j["keyframe"], good["keyframe"], "{decoder}");
        // Every other frame is the intact file's.
        let (a, b) = (j["per_frame"].as_array().unwrap(), good["per_frame"].as_array().unwrap());
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            let f = x["frame"].as_u64().unwrap();
            if !(60..75).contains(&f) {
                assert_eq!(x["detection"], y["detection"], "{decoder}: frame {f}");
                assert_eq!(x["darkest"], y["darkest"], "{decoder}: frame {f}");
            } else {
                // The tracker sees the frame as one where nothing qualified.
                assert_eq!(x["reused_previous"], true, "{decoder}: frame {f}");
            }
        }
    }
}

#[test]
fn seeking_past_the_damage_works_and_the_damage_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let bad = damaged(dir.path(), 60);
    let mut damaged_src = stenoscope::io::open(&bad).unwrap();
    let mut intact = stenoscope::io::open(&demo().join("video.mp4")).unwrap();
    for f in [80, 10, 59, 75] {
        assert_eq!(damaged_src.frame(f).unwrap().data, intact.frame(f).unwrap().data, "frame {f}");
    }
    // The band leaves the lost frames out; the keyframe itself must decode.
    let (ok, j, err) = run(&["analyze", "--keyframe", "80", "--band", "10"], &bad);
    assert!(ok, "{err}");
    // The keyframe and the 10 frames before it, 70-74 lost.
    assert_eq!(j["band"]["frames"], serde_json::json!([70, 80]));
    assert!(j["band"]["measured"].as_u64().unwrap() <= 6, "{}", j["band"]);
    let (ok, _, err) = run(&["analyze", "--keyframe", "65", "--band", "0"], &bad);
    assert!(!ok && err.contains("damaged.mp4") && err.contains("frame 65"), "{err}");
}

/// A pass over every frame of the demo's five GOPs decodes three at once on
/// two cores (`--threads 0`): the records, the lost GOP remainder among them,
/// are those of one decoder going through the file in order.
#[test]
fn gops_decoded_at_once_give_the_records_of_one_decoder() {
    let dir = tempfile::tempdir().unwrap();
    let bad = damaged(dir.path(), 60);
    let pass = |threads: &str| {
        let (ok, j, err) = run(&["keyframe", "--per-frame", "--threads", threads], &bad);
        assert!(ok, "{err}");
        j["per_frame"].clone()
    };
    let (together, alone) = (pass("0"), pass("1"));
    assert_eq!(together, alone);
    assert_eq!(lost(&alone), (60..75).collect::<Vec<u64>>());
}
