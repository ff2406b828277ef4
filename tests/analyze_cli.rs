//! The `analyze` command on the demo procedure, and its bad inputs: each gives a
//! clear error or `measurable: false` with a reason, never a panic or a silent number.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn demo() -> PathBuf {
    root().join("assets/demo/video.mp4")
}

fn analyze(args: &[&str]) -> (bool, serde_json::Value, String) {
    let out =
        Command::new(env!("CARGO_BIN_EXE_stenoscope")).arg("analyze").args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    let json = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (out.status.success(), json, stderr)
}

#[test]
fn demo_analysis_reports_every_field() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("model.ply");
    let d = demo();
    let (ok, j, err) =
        analyze(&[d.to_str().unwrap(), "--band", "2", "--mesh", mesh.to_str().unwrap()]);
    assert!(ok, "{err}");
    for key in [
        "version",
        "params",
        "input",
        "frames",
        "fps",
        "width",
        "height",
        "tracking_start",
        "fov",
        "auto_keyframe",
        "keyframe",
        "keyframe_source",
        "psa",
        "psd",
        "band",
        "myer_cotton",
        "units",
        "stenosis_area",
        "reference_area",
        "stenosis_depth",
        "reference_depth",
        "area_profile",
        "sections",
        "stenosis_plane",
        "depth_model",
        "measurable",
        "timings_ms",
        "psa_interval",
        "psd_interval",
        "grade_range",
        "uncertainty",
    ] {
        assert!(!j[key].is_null(), "missing {key}: {j}");
    }
    assert_eq!(j["keyframe_source"], "auto");
    assert_eq!(j["units"], "relative");
    assert_eq!(j["measurable"], true);
    let gt: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root().join("assets/demo/gt.json")).unwrap())
            .unwrap();
    let (psa, psa_gt) = (j["psa"].as_f64().unwrap(), gt["psa"].as_f64().unwrap());
    assert!((psa - psa_gt).abs() < 10.0, "demo PSA {psa} vs GT {psa_gt}");
    let band = &j["band"];
    let (lo, med, hi) = (
        band["psa"][0].as_f64().unwrap(),
        band["psa"][1].as_f64().unwrap(),
        band["psa"][2].as_f64().unwrap(),
    );
    assert!(lo <= med && med <= hi);
    // The interval covers the point estimate, the band and each light reading.
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let (ilo, ihi) = (f(&j["psa_interval"][0]), f(&j["psa_interval"][1]));
    assert!(ilo <= lo && hi <= ihi && ilo <= psa && psa <= ihi, "{j}");
    let readings = j["uncertainty"]["photometric"].as_array().unwrap();
    assert_eq!(readings.len(), 8, "the corners of γ, spot μ and lens fall-off: {readings:?}");
    for r in readings {
        let p = f(&r["psa"]);
        assert!(ilo <= p && p <= ihi, "{r} outside [{ilo}, {ihi}]");
    }
    assert!(
        readings.iter().any(|r| (f(&r["psa"]) - psa).abs() > 0.1),
        "the light must matter: {readings:?}"
    );
    // The demo's calibration states no range: the light is self-calibrated
    // within the uncalibrated one, and the interval spans what the fit
    // leaves unknown (γ's range, μ as its parts give it).
    let ranges = &j["uncertainty"]["ranges"];
    assert_eq!(ranges["source"], "self", "{ranges}");
    assert_eq!(ranges["gamma"], serde_json::json!([1.8, 2.6]), "{ranges}");
    let (f0, f1) = (f(&ranges["spot_mu_factors"][0]), f(&ranges["spot_mu_factors"][1]));
    assert!(0.6 < f0 && f0 <= 1.0 && (1.0..1.4).contains(&f1), "{ranges}");
    assert_eq!(j["light_calibration"]["at_gamma"].as_array().map(Vec::len), Some(2), "{j}");
    assert_eq!(j["light_calibration"]["outside_bounds"], false, "{j}");
    let gt_psa = gt["psa"].as_f64().unwrap();
    assert!(ilo <= gt_psa && gt_psa <= ihi, "the truth {gt_psa} outside [{ilo}, {ihi}]");
    let (g0, g1) = (j["grade_range"][0].as_u64().unwrap(), j["grade_range"][1].as_u64().unwrap());
    assert!((1..=4).contains(&g0) && g0 <= g1 && g1 <= 4, "{j}");
    assert_eq!(j["uncertainty"]["spans_grade_boundary"], g0 != g1);
    let label = j["uncertainty"]["grade"].as_str().unwrap();
    assert_eq!(label.contains('–'), g0 != g1, "{label}");
    assert!(j["timings_ms"]["step2_stages"]["depth"].as_f64().unwrap() >= 0.0);
    let ply = std::fs::read(&mesh).unwrap();
    assert!(ply.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    // A manual keyframe is measured and reported as such.
    let (ok, j, _) = analyze(&[d.to_str().unwrap(), "--band", "0", "--keyframe", "40"]);
    assert!(ok);
    assert_eq!(j["keyframe_source"], "manual");
    assert_eq!(j["keyframe"], 40);
}

/// `analyze --band 0` of the demo with its calibration's `light.range` set
/// to `range` (the calibration written in `dir`).
fn analyze_with_range(dir: &Path, range: serde_json::Value) -> (bool, serde_json::Value, String) {
    let text = std::fs::read_to_string(root().join("assets/demo/calib.json")).unwrap();
    let mut cal: serde_json::Value = serde_json::from_str(&text).unwrap();
    cal["light"]["range"] = range;
    let path = dir.join("calib.json");
    std::fs::write(&path, cal.to_string()).unwrap();
    let (demo, calib) = (demo(), path.to_str().unwrap().to_string());
    analyze(&[demo.to_str().unwrap(), "--band", "0", "--light", "declared", "--calib", &calib])
}

#[test]
fn a_calibrations_light_range_is_the_one_spanned() {
    let dir = tempfile::tempdir().unwrap();
    let width = |j: &serde_json::Value| {
        j["psa_interval"][1].as_f64().unwrap() - j["psa_interval"][0].as_f64().unwrap()
    };
    let (ok, wide, err) =
        analyze(&[demo().to_str().unwrap(), "--band", "0", "--light", "declared"]);
    assert!(ok, "{err}");
    assert_eq!(wide["uncertainty"]["ranges"]["source"], "uncalibrated");
    // Self-calibrated, μ is known from the frames: the interval is narrower.
    let (ok, own, err) = analyze(&[demo().to_str().unwrap(), "--band", "0"]);
    assert!(ok, "{err}");
    assert!(width(&own) < width(&wide), "{} against {}", width(&own), width(&wide));
    // A measured light, stated as known to ±0.1 in γ, ±10 % in μ and 5 % at the edge.
    let (ok, j, err) = analyze_with_range(
        dir.path(),
        serde_json::json!({"gamma": [2.1, 2.3], "spot_mu_factors": [0.9, 1.1], "edge_falloff": 0.05}),
    );
    assert!(ok, "{err}");
    assert_eq!(j["psa"], wide["psa"], "the point estimate does not depend on the range");
    let ranges = &j["uncertainty"]["ranges"];
    assert_eq!(ranges["source"], "calibration", "{ranges}");
    assert_eq!(ranges["spot_mu_factors"], serde_json::json!([0.9, 1.1]), "{ranges}");
    let readings = j["uncertainty"]["photometric"].as_array().unwrap();
    assert_eq!(readings.len(), 8, "{readings:?}");
    for r in readings {
        let what = r["what"].as_str().unwrap();
        assert!(what.starts_with("gamma 2.1,") || what.starts_with("gamma 2.3,"), "{what}");
        assert!(what.contains("(-10 %)") || what.contains("(+10 %)"), "{what}");
    }
    assert!(width(&j) < width(&wide), "{} against {}", width(&j), width(&wide));
    // A range of no width re-measures nothing: the interval is the point.
    let (ok, j, err) = analyze_with_range(
        dir.path(),
        serde_json::json!({"gamma": [2.2, 2.2], "spot_mu_factors": [1.0, 1.0], "edge_falloff": 0.0}),
    );
    assert!(ok, "{err}");
    assert!(j["uncertainty"]["photometric"].as_array().unwrap().is_empty(), "{j}");
    assert_eq!(j["uncertainty"]["ranges"]["source"], "calibration");
    assert_eq!(j["psa_interval"], serde_json::json!([j["psa"], j["psa"]]));
    // A range that leaves out the declared light is refused, naming the field.
    let (ok, _, err) = analyze_with_range(
        dir.path(),
        serde_json::json!({"gamma": [2.3, 2.6], "spot_mu_factors": [0.9, 1.1], "edge_falloff": 0.05}),
    );
    assert!(!ok && err.contains("light.range.gamma") && err.contains("calib.json"), "{err}");
}

#[test]
fn paper_reading_is_available() {
    let d = demo();
    let (ok, j, err) = analyze(&[d.to_str().unwrap(), "--band", "0", "--reading", "paper"]);
    assert!(ok, "{err}");
    assert_eq!(j["reading"], "paper");
    assert!(j["measurable"].is_boolean());
}

#[test]
fn mismatched_calibration_is_an_error_naming_both_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let cal = dir.path().join("calib.json");
    std::fs::write(&cal, r#"{"model": "pinhole", "width": 640, "height": 480, "fx": 300, "fy": 300, "cx": 320, "cy": 240}"#).unwrap();
    let d = demo();
    let (ok, _, err) = analyze(&[d.to_str().unwrap(), "--calib", cal.to_str().unwrap()]);
    assert!(!ok && err.contains("320x256") && err.contains("640x480"), "{err}");
}

#[test]
fn nan_depth_from_a_model_is_an_error() {
    let d = demo();
    let m = root().join("assets/models/nan_depth.onnx");
    let (ok, _, err) =
        analyze(&[d.to_str().unwrap(), "--band", "0", "--depth", m.to_str().unwrap()]);
    assert!(!ok && err.contains("NaN") && err.contains("nan_depth.onnx"), "{err}");
}

#[test]
fn wrong_output_shape_is_an_error() {
    let d = demo();
    let m = root().join("assets/models/bad_shape.onnx");
    let (ok, _, err) = analyze(&[d.to_str().unwrap(), "--depth", m.to_str().unwrap()]);
    assert!(!ok && err.contains("bad_shape.onnx") && err.contains("shape"), "{err}");
}

#[test]
fn onnx_test_model_runs_through_the_pipeline() {
    let d = demo();
    let m = root().join("assets/models/shorthand_depth.onnx");
    let (ok, j, err) =
        analyze(&[d.to_str().unwrap(), "--band", "0", "--depth", m.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(j["depth_model"].as_str().unwrap().contains("shorthand_depth.onnx"));
    // A learned model has no light model to perturb: without a band the interval is the point.
    if j["measurable"] == true {
        assert!(j["uncertainty"]["photometric"].as_array().unwrap().is_empty(), "{j}");
        assert!(j["uncertainty"]["ranges"].is_null());
        assert_eq!(j["psa_interval"][0], j["psa"]);
        assert_eq!(j["psa_interval"][1], j["psa"]);
    }
}

#[test]
fn keyframe_out_of_range_is_an_error() {
    let d = demo();
    let (ok, _, err) = analyze(&[d.to_str().unwrap(), "--keyframe", "5000"]);
    assert!(!ok && err.contains("5000") && err.contains("video.mp4"), "{err}");
}

#[test]
fn no_dark_region_gives_measurable_false_with_a_reason() {
    // A uniformly lit wall: no lumen anywhere.
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("wall");
    std::fs::create_dir(&frames).unwrap();
    for i in 0..3 {
        image::RgbImage::from_fn(64, 48, |x, y| {
            image::Rgb([180 + ((x + y + i) % 3) as u8, 90, 80])
        })
        .save(frames.join(format!("{i:06}.png")))
        .unwrap();
    }
    std::fs::write(frames.join("calib.json"), r#"{"model": "pinhole", "width": 64, "height": 48, "fx": 30, "fy": 30, "cx": 31.5, "cy": 23.5}"#).unwrap();
    let (ok, j, err) = analyze(&[frames.to_str().unwrap(), "--keyframe", "1", "--band", "0"]);
    assert!(ok, "{err}");
    assert_eq!(j["measurable"], false, "{j}");
    assert!(
        j["reason"].as_str().unwrap().contains("dark region")
            || j["reason"].as_str().unwrap().contains("section"),
        "{j}"
    );
    assert!(j["psa"].is_null(), "no silent number: {j}");
}

#[test]
fn missing_calibration_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let v = dir.path().join("clip.mp4");
    std::fs::copy(demo(), &v).unwrap();
    let (ok, _, err) = analyze(&[v.to_str().unwrap()]);
    assert!(!ok && err.contains("--calib") && err.contains("clip.mp4"), "{err}");
    let _ = Path::new("");
}

/// `calibrate-light` writes the μ it found into a copy of the calibration,
/// and nothing else changes; measuring with that file as declared gives the
/// same PSA as the self-calibrated default, which says what it used.
#[test]
fn calibrate_light_writes_the_light_that_analyze_finds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("calib.json");
    let d = demo();
    let run = Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .args(["calibrate-light", d.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let said: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let mu = said["light_calibration"]["spot_mu"].as_f64().unwrap();
    let [lo, hi] = [0, 1].map(|i| said["light_calibration"]["bounds"][i].as_f64().unwrap());
    assert!(lo <= mu && mu <= hi, "{said}");
    assert_eq!(said["light_calibration"]["outside_bounds"], false, "{said}");
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let (before, after) = (read(&root().join("assets/demo/calib.json")), read(&out));
    assert_eq!(after["light"]["spot_mu"].as_f64(), Some(mu));
    for key in ["model", "width", "height", "fx", "fy", "cx", "cy"] {
        assert_eq!(before[key], after[key], "{key}");
    }
    assert_eq!(before["light"]["gamma"], after["light"]["gamma"]);

    let (ok, found, err) = analyze(&[d.to_str().unwrap(), "--band", "0"]);
    assert!(ok, "{err}");
    assert_eq!(found["light_calibration"]["source"], "self");
    assert_eq!(found["light_calibration"]["spot_mu"].as_f64(), Some(mu));
    assert!(found["depth_model"].as_str().unwrap().contains("light self-calibrated"), "{found}");
    let (ok, declared, err) = analyze(&[
        d.to_str().unwrap(),
        "--band",
        "0",
        "--light",
        "declared",
        "--calib",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert_eq!(declared["light_calibration"]["source"], "declared");
    let (a, b) = (found["psa"].as_f64().unwrap(), declared["psa"].as_f64().unwrap());
    assert!((a - b).abs() < 1e-9, "self {a} against the written light {b}");
}
