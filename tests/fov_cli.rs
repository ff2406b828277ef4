//! The field of view through the real binary: detected with its confidence, a
//! low-confidence warning that says how to give it by hand, and the hand-given
//! forms `--fov polygon:…` and `--fov mask:PNG`.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;
use std::process::Command;

use common::scope::{self, Scene};
use stenoscope::pipeline::fov::FovMask;

/// Writes `frames` copies of `scene`, the lumen moving, as a PNG folder.
fn folder(dir: &Path, scene: &Scene, frames: usize) {
    std::fs::create_dir_all(dir).unwrap();
    for k in 0..frames {
        let mut s = scene.clone();
        if let Some(l) = s.lumen.as_mut() {
            l.0 += 6.0 * k as f64;
        }
        let f = s.draw();
        image::RgbImage::from_raw(f.width as u32, f.height as u32, f.data)
            .unwrap()
            .save(dir.join(format!("{k:04}.png")))
            .unwrap();
    }
}

/// Runs `stenoscope keyframe DIR ARGS…`: (success, JSON on stdout, stderr).
fn keyframe(dir: &Path, args: &[&str]) -> (bool, serde_json::Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .arg("keyframe")
        .arg(dir)
        .args(args)
        .output()
        .unwrap();
    let json = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (out.status.success(), json, String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn detected_view_reports_its_confidence() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = scope::scenes(1, 31).swap_remove(0);
    folder(tmp.path(), &scene, 4);
    let (ok, json, err) = keyframe(tmp.path(), &[]);
    assert!(ok, "{err}");
    let fov = &json["fov"];
    assert_eq!(fov["kind"], "circle", "{fov}");
    let c = fov["confidence"].as_f64().unwrap();
    assert!((0.5..=1.0).contains(&c), "confidence {c}");
    assert!(!err.contains("low confidence"), "{err}");
}

#[test]
fn a_weak_edge_is_reported_with_the_ways_to_give_it_by_hand() {
    let tmp = tempfile::tempdir().unwrap();
    // A dark gray border and a view whose edge rises only 14 levels above it.
    let scene = Scene {
        border: 40.0,
        tissue: 50.0,
        vignette: 0.0,
        min_step: 12.0,
        overlays: Vec::new(),
        frame_line: None,
        lumen: None,
        ..scope::scenes(1, 31).swap_remove(0)
    };
    folder(tmp.path(), &scene, 3);
    let (ok, json, err) = keyframe(tmp.path(), &[]);
    assert!(ok, "{err}");
    let c = json["fov"]["confidence"].as_f64().unwrap();
    assert!(c < 0.5, "confidence {c}: {}", json["fov"]);
    assert!(err.contains("low confidence"), "{err}");
    for way in ["--fov circle:", "--fov polygon:", "--fov mask:"] {
        assert!(err.contains(way), "the warning lacks {way}: {err}");
    }
    assert!(err.contains(&*tmp.path().to_string_lossy()), "the warning names the input: {err}");
}

#[test]
fn polygon_and_mask_given_by_hand() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = scope::scenes(1, 32).swap_remove(0);
    let (w, h) = (scene.width, scene.height);
    let frames = tmp.path().join("frames");
    folder(&frames, &scene, 3);
    // A concave polygon: the mask need not be convex.
    let pts = [(100.0, 60.0), (540.0, 60.0), (540.0, 450.0), (320.0, 250.0), (100.0, 450.0)];
    let spec: Vec<String> = pts.iter().map(|(x, y)| format!("{x},{y}")).collect();
    let (ok, json, err) = keyframe(&frames, &["--fov", &format!("polygon:{}", spec.join(","))]);
    assert!(ok, "{err}");
    let want = FovMask::polygon(w, h, &pts).unwrap();
    assert_eq!(json["fov"]["kind"], "polygon");
    assert_eq!(json["fov"]["area_px"].as_u64(), Some(want.area_px()));
    assert_eq!(json["fov"]["confidence"].as_f64(), Some(1.0));

    let png = tmp.path().join("view.png");
    let truth = scene.truth();
    image::GrayImage::from_fn(w as u32, h as u32, |x, y| {
        image::Luma([if truth.contains(x as usize, y as usize) { 255 } else { 0 }])
    })
    .save(&png)
    .unwrap();
    let (ok, json, err) = keyframe(&frames, &["--fov", &format!("mask:{}", png.display())]);
    assert!(ok, "{err}");
    assert_eq!(json["fov"]["kind"], "mask");
    assert_eq!(json["fov"]["area_px"].as_u64(), Some(truth.area_px()));

    // A mask of the wrong size, a missing one, and a bad polygon: clear errors.
    let small = tmp.path().join("small.png");
    image::GrayImage::new(10, 10).save(&small).unwrap();
    for (arg, needles) in [
        (format!("mask:{}", small.display()), vec!["small.png", "10x10"]),
        (format!("mask:{}", tmp.path().join("none.png").display()), vec!["none.png"]),
        ("polygon:1,2,3".to_string(), vec!["polygon:x1,y1"]),
    ] {
        let (ok, _, err) = keyframe(&frames, &["--fov", &arg]);
        assert!(!ok, "{arg} should fail");
        assert!(!err.contains("panicked"), "{err}");
        for n in needles {
            assert!(err.contains(n), "{arg}: the error lacks '{n}': {err}");
        }
    }
}
