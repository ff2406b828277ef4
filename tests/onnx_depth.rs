//! The ONNX depth estimator against the committed test models (assets/models).

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use stenoscope::io::onnx_depth::{OnnxDepth, OnnxError};
use stenoscope::io::onnx_runtime::{self, ModelError};
use stenoscope::pipeline::camera::{Camera, LensModel};
use stenoscope::pipeline::depth::{DepthEstimator, shorthand_depth};
use stenoscope::pipeline::fov::FovMask;
use stenoscope::pipeline::frame::RgbFrame;

fn model(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models").join(name)
}

fn camera(w: usize, h: usize) -> Camera {
    Camera {
        model: LensModel::Pinhole,
        width: w,
        height: h,
        fx: 200.0,
        fy: 200.0,
        cx: (w as f64 - 1.0) / 2.0,
        cy: (h as f64 - 1.0) / 2.0,
    }
}

/// A frame whose red channel varies over every level (0..=255), green and blue too.
fn pattern(w: usize, h: usize) -> RgbFrame {
    let mut f = RgbFrame::filled(w, h, [0, 0, 0]);
    for y in 0..h {
        for x in 0..w {
            f.set(x, y, [((x * 7 + y * 3) % 256) as u8, (x % 256) as u8, (y % 256) as u8]);
        }
    }
    f
}

#[test]
fn shorthand_model_matches_the_rust_shorthand_at_native_size() {
    let mut est = OnnxDepth::load(&model("shorthand_depth.onnx")).unwrap();
    assert_eq!(est.input_size(), (256, 320));
    let name = est.name();
    assert!(
        name.starts_with("shorthand_depth.onnx (") && name.contains(onnx_runtime::backend()),
        "{name}"
    );
    eprintln!("backend: {} ({:?})", onnx_runtime::backend(), onnx_runtime::backend_note());
    let (w, h) = (320, 256);
    let frame = pattern(w, h);
    let d = est.estimate(&frame, &camera(w, h), &FovMask::full(w, h)).unwrap();
    assert_eq!((d.width, d.height), (w, h));
    for y in 0..h {
        for x in 0..w {
            let red = f32::from(frame.get(x, y).unwrap()[0]) / 255.0;
            let want = shorthand_depth(red, 2.2);
            let got = d.get(x, y).unwrap();
            assert!(
                ((got - want) / want).abs() < 1e-4,
                "({x},{y}) red {red}: got {got}, want {want}"
            );
        }
    }
}

#[test]
fn other_frame_sizes_are_resized_both_ways() {
    let mut est = OnnxDepth::load(&model("shorthand_depth.onnx")).unwrap();
    let (w, h) = (160, 128);
    // A left-to-right ramp: bright (near) on the left, dark (far) on the right.
    let mut frame = RgbFrame::filled(w, h, [0, 0, 0]);
    for y in 0..h {
        for x in 0..w {
            frame.set(x, y, [(250 - x) as u8, 40, 30]);
        }
    }
    let d = est.estimate(&frame, &camera(w, h), &FovMask::full(w, h)).unwrap();
    assert_eq!((d.width, d.height, d.z.len()), (w, h, w * h));
    let left = d.get(2, 64).unwrap();
    let right = d.get(157, 64).unwrap();
    assert!(right > left, "darker is farther: left {left}, right {right}");
    // A smooth ramp survives the round trip: each pixel near the shorthand of its own red.
    let mid = d.get(80, 64).unwrap();
    let want = shorthand_depth(f32::from(250u8 - 80) / 255.0, 2.2);
    assert!(((mid - want) / want).abs() < 0.02, "mid {mid} want {want}");
    // Outside a circular FOV the depth is unknown.
    let fov = FovMask::circle(w, h, 80.0, 64.0, 50.0).unwrap();
    let d = est.estimate(&frame, &camera(w, h), &fov).unwrap();
    assert!(d.get(0, 0).is_none() && d.get(80, 64).is_some());
}

#[test]
fn a_wrong_output_shape_is_an_error_naming_the_shape() {
    let path = model("bad_shape.onnx");
    let msg = match OnnxDepth::load(&path) {
        Err(e) => e.to_string(),
        Ok(mut est) => est
            .estimate(&pattern(320, 256), &camera(320, 256), &FovMask::full(320, 256))
            .unwrap_err()
            .to_string(),
    };
    eprintln!("{msg}");
    assert!(msg.contains("[1, 2, 256, 320]") && msg.contains("[1, 1, h, w]"), "{msg}");
    assert!(msg.contains("bad_shape.onnx"), "{msg}");
}

#[test]
fn nan_depth_is_an_error() {
    let mut est = OnnxDepth::load(&model("nan_depth.onnx")).unwrap();
    let err =
        est.estimate(&pattern(320, 256), &camera(320, 256), &FovMask::full(320, 256)).unwrap_err();
    eprintln!("{err}");
    assert!(err.to_string().contains("NaN"), "{err}");
}

#[test]
fn a_missing_file_or_a_non_onnx_file_is_a_clear_error() {
    let missing = model("no_such_model.onnx");
    let err = OnnxDepth::load(&missing).unwrap_err();
    eprintln!("{err}");
    assert!(matches!(err, OnnxError::Session(ModelError::Missing { .. })), "{err:?}");
    assert!(
        err.to_string().contains("no_such_model.onnx") && err.to_string().contains("no such file"),
        "{err}"
    );

    let dir = tempfile::tempdir().unwrap();
    let text = dir.path().join("notes.onnx");
    std::fs::write(&text, "this is not a protobuf, just some text\n").unwrap();
    let err = OnnxDepth::load(&text).unwrap_err();
    eprintln!("{err}");
    assert!(matches!(err, OnnxError::Session(ModelError::NotOnnx { .. })), "{err:?}");
    assert!(
        err.to_string().contains("notes.onnx")
            && err.to_string().contains("not a usable ONNX model"),
        "{err}"
    );
}

#[test]
fn mismatched_frame_and_camera_sizes_are_rejected() {
    let mut est = OnnxDepth::load(&model("shorthand_depth.onnx")).unwrap();
    let err = est.estimate(&pattern(64, 48), &camera(65, 48), &FovMask::full(64, 48)).unwrap_err();
    assert!(err.to_string().contains("64x48"), "{err}");
}
