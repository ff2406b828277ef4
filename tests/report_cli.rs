//! `stenoscope report` on the demo procedure: the PDF parses, its text holds the
//! numbers and the notices but not the video's file name, the page rasterises,
//! and the JSON and CSV carry the same numbers. Needs poppler-utils (.ci/run installs it).

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::PathBuf;
use std::process::Command;

#[test]
fn report_renders_with_the_numbers_and_without_the_file_name() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    // A file name that could be a patient's: it must not reach the PDF.
    let video = dir.path().join("Jane_Doe_1962.mp4");
    std::fs::copy(root.join("assets/demo/video.mp4"), &video).unwrap();
    std::fs::copy(root.join("assets/demo/calib.json"), dir.path().join("calib.json")).unwrap();
    let (pdf, json, csv) = (
        dir.path().join("report.pdf"),
        dir.path().join("report.json"),
        dir.path().join("report.csv"),
    );
    let out = Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .arg("report")
        .arg(&video)
        .args(["--label", "Bay 3 review", "--operator", "Dr Müller", "--band", "2", "--out"])
        .arg(&pdf)
        .arg("--json")
        .arg(&json)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let bytes = std::fs::read(&pdf).unwrap();
    assert!(bytes.starts_with(b"%PDF-"));
    let text = common::pdf_text(&pdf);
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let psa = j["psa"].as_f64().unwrap();
    let psd = j["psd"].as_f64().unwrap();
    for needle in [
        format!("PSA {psa:.1} %"),
        format!("PSD {psd:.1} %"),
        format!("Myer-Cotton grade {}", j["myer_cotton"].as_str().unwrap()),
        "Bay 3 review".to_string(),
        "Dr Müller".to_string(),
        "Research use only".to_string(),
        "reference section lies above the stenosis".to_string(),
        "light gamma 2.2, spot mu 2.767".to_string(),
        "no light range stated".to_string(),
        env!("CARGO_PKG_VERSION").to_string(),
    ] {
        assert!(text.contains(&needle), "report text lacks '{needle}':\n{text}");
    }
    assert!(
        !text.contains("Jane") && !String::from_utf8_lossy(&bytes).contains("Jane_Doe"),
        "the file name leaked into the PDF"
    );
    // The JSON may carry the input path (for researchers); the CSV carries the same numbers.
    assert!(j["input"].as_str().unwrap().contains("Jane_Doe_1962.mp4"));
    let mut rdr = csv::Reader::from_path(&csv).unwrap();
    let row = rdr.records().next().unwrap().unwrap();
    let headers = rdr.headers().unwrap().clone();
    let col =
        |name: &str| row.get(headers.iter().position(|h| h == name).unwrap()).unwrap().to_string();
    assert_eq!(col("psa"), format!("{psa:.4}"));
    assert_eq!(col("psd"), format!("{psd:.4}"));
    assert_eq!(col("label"), "Bay 3 review");
    assert_eq!(col("light_range"), "self", "the demo's light is self-calibrated, no range stated");
    // The page rasterises, and is not blank.
    let prefix = dir.path().join("page");
    let ok = Command::new("pdftoppm")
        .args(["-png", "-r", "40"])
        .arg(&pdf)
        .arg(&prefix)
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let png = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .find(|e| e.file_name().to_string_lossy().starts_with("page"))
        .unwrap();
    let img = image::open(png.path()).unwrap().to_rgb8();
    let dark =
        img.pixels().filter(|p| p.0.iter().map(|&c| u32::from(c)).sum::<u32>() < 300).count();
    assert!(dark > 500, "the page looks blank ({dark} dark pixels)");
    std::fs::copy(png.path(), std::env::temp_dir().join("stenoscope_report_page.png")).ok();
}
