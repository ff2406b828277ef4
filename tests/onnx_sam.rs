//! The SAM plumbing with a tiny encoder/decoder pair of the common export's
//! interface (assets/models/make_sam_tiny.py): a dark disc is segmented at the prompt.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use stenoscope::io::sam::{Sam, SamNames, mask_box};
use stenoscope::pipeline::frame::RgbFrame;

fn models() -> (PathBuf, PathBuf) {
    let m = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models");
    (m.join("sam_tiny_encoder.onnx"), m.join("sam_tiny_decoder.onnx"))
}

#[test]
fn dark_disc_is_segmented_at_the_prompt() {
    let (e, d) = models();
    let mut sam = Sam::load(&e, &d, SamNames::default()).unwrap();
    let mut f = RgbFrame::filled(256, 256, [210, 150, 140]);
    for y in 0..256usize {
        for x in 0..256usize {
            if (x as f64 - 128.0).hypot(y as f64 - 128.0) < 40.0 {
                f.set(x, y, [10, 5, 5]);
            }
        }
    }
    let mask = sam.segment(&f, (128, 128)).unwrap();
    assert_eq!(mask.len(), 256 * 256);
    let n = mask.iter().filter(|m| **m).count();
    let disc = std::f64::consts::PI * 1600.0;
    assert!((n as f64 - disc).abs() / disc < 0.35, "mask of {n} px for a disc of {disc:.0}");
    let b = mask_box(&mask, 256).unwrap();
    assert!(b.holds_point(128, 128) && b.w < 110 && b.h < 110, "{b:?}");
}

#[test]
fn missing_models_and_wrong_names_are_clear_errors() {
    let (e, d) = models();
    let err = Sam::load(&e.with_file_name("nope.onnx"), &d, SamNames::default())
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("nope.onnx"), "{err}");
    let names = SamNames { masks: "low_res_masks".into(), ..SamNames::default() };
    let mut sam = Sam::load(&e, &d, names).unwrap();
    let err =
        sam.segment(&RgbFrame::filled(64, 64, [100, 100, 100]), (3, 3)).unwrap_err().to_string();
    assert!(err.contains("low_res_masks") && err.contains("sam_tiny_decoder.onnx"), "{err}");
}
