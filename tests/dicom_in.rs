//! DICOM recordings written by another implementation (pydicom, through
//! tests/dicom/wrap.py): the test clips wrapped as Video Endoscopic H.264 and
//! MPEG-2, as multi-frame JPEG and uncompressed Secondary Capture, and in a
//! DICOMDIR; and damaged or foreign `.dcm` files.
//!
//! CI installs python3 with pydicom and ffmpeg (.ci/run).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::dicom::wrap;
use stenoscope::io::{self, FrameSource};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

fn ffmpeg(args: &[&str]) {
    assert!(io::ffmpeg::available(), "ffmpeg must be installed for this test (see .ci/run)");
    let o = Command::new("ffmpeg").args(["-v", "error", "-y"]).args(args).output().unwrap();
    assert!(o.status.success(), "ffmpeg {args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn cli(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_stenoscope")).args(args).output().unwrap()
}

/// The `keyframe` command's JSON (default decoder, default options).
fn keyframe_json(input: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["keyframe", s(input)];
    args.extend_from_slice(extra);
    let o = cli(&args);
    assert!(
        o.status.success(),
        "keyframe {}: {}",
        input.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn all_frames(src: &mut dyn FrameSource) -> Vec<Vec<u8>> {
    (0..src.info().frames).map(|i| src.frame(i).unwrap().data).collect()
}

/// Frames read in a scrambled order equal the frames read in order.
fn assert_seek_equals_sequential(path: &Path, sequential: &[Vec<u8>]) {
    let mut src = io::open(path).unwrap();
    let n = sequential.len();
    let order: Vec<usize> = (0..n).map(|k| (k * 37 + 11) % n).chain([n - 1, 0, n / 2]).collect();
    for i in order {
        assert!(
            src.frame(i).unwrap().data == sequential[i],
            "{}: frame {i} after a seek",
            path.display()
        );
    }
}

fn pinhole() -> PathBuf {
    let (name, params) = common::cases().into_iter().next().unwrap();
    common::phantom(name, &params)
}

#[test]
fn h264_wrap_gives_the_mp4s_frames_and_keyframe() {
    let dir = tempfile::tempdir().unwrap();
    // B-frames, and the stream cut into 3 fragments mid-NAL unit.
    let clip = data("bframes_high.mp4");
    let dcm = dir.path().join("bframes.dcm");
    wrap(&["h264", s(&clip), s(&dcm), "--fragments", "3", "--frame-time", "33.333"]);
    let mut mp4 = io::mp4::open(&clip).unwrap();
    let mut ours = io::open(&dcm).unwrap();
    assert_eq!(ours.info().frames, mp4.info().frames);
    assert!((ours.info().fps - 30.0).abs() < 0.01, "fps {}", ours.info().fps);
    let want = all_frames(&mut mp4);
    assert!(all_frames(ours.as_mut()) == want, "DICOM frames differ from the MP4's");
    assert_seek_equals_sequential(&dcm, &want);

    // A phantom procedure, whole stream in one fragment and in 4: the same keyframe.
    let phantom = pinhole().join("video.mp4");
    let reference = keyframe_json(&phantom, &[]);
    assert!(reference["keyframe"].is_u64(), "the phantom has a keyframe");
    for fragments in ["1", "4"] {
        let dcm = dir.path().join(format!("procedure-{fragments}.dcm"));
        wrap(&["h264", s(&phantom), s(&dcm), "--fragments", fragments]);
        for decoder in [&[][..], &["--decoder", "openh264"][..]] {
            let got = keyframe_json(&dcm, decoder);
            assert_eq!(
                got["keyframe"], reference["keyframe"],
                "{fragments} fragments, {decoder:?}"
            );
            assert_eq!(got["frames"], reference["frames"]);
            // UIDs link the result back; no patient value is written unless asked.
            assert_eq!(got["study_instance_uid"], "1.2.826.0.1.3680043.8.498.1");
            assert!(got["series_instance_uid"].as_str().is_some_and(|u| u.len() > 10));
            let text = got.to_string();
            assert!(
                !text.contains("Doe") && !text.contains("TEST-123") && !text.contains("19700101")
            );
            assert!(got.get("patient").is_none());
        }
    }
    // A batch over DICOM inputs: one line each, UIDs and no patient values unless asked.
    std::fs::copy(pinhole().join("calib.json"), dir.path().join("calib.json")).unwrap();
    let out = dir.path().join("results.jsonl");
    let p1 = dir.path().join("procedure-1.dcm");
    let p4 = dir.path().join("procedure-4.dcm");
    let o = cli(&["batch", s(&p1), s(&p4), "--out", s(&out), "--band", "0"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.lines().count(), 2);
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(v["keyframe"], reference["keyframe"], "{line}");
        assert!(v["psa"].is_number(), "{line}");
        assert_eq!(v["study_instance_uid"], "1.2.826.0.1.3680043.8.498.1");
    }
    assert!(!text.contains("Doe") && !text.contains("TEST-123"));
    let with = keyframe_json(&p1, &["--include-patient"]);
    assert_eq!(with["patient"]["name"], "Doe^Jane");
    assert_eq!(with["patient"]["id"], "TEST-123");
    assert_eq!(with["patient"]["study_date"], "20261201");
}

#[test]
fn mpeg2_wrap_keyframe_equals_ffmpeg_decoding_the_stream() {
    let dir = tempfile::tempdir().unwrap();
    let phantom = pinhole().join("video.mp4");
    let m2v = dir.path().join("stream.m2v");
    ffmpeg(&[
        "-i",
        s(&phantom),
        "-c:v",
        "mpeg2video",
        "-q:v",
        "2",
        "-g",
        "15",
        "-f",
        "mpeg2video",
        s(&m2v),
    ]);
    let frames_dir = dir.path().join("decoded");
    std::fs::create_dir(&frames_dir).unwrap();
    ffmpeg(&["-i", s(&m2v), "-pix_fmt", "rgb24", s(&frames_dir.join("%05d.png"))]);
    let n = std::fs::read_dir(&frames_dir).unwrap().count();
    let dcm = dir.path().join("mpeg2.dcm");
    wrap(&[
        "mpeg2",
        s(&m2v),
        s(&dcm),
        "--frames",
        &n.to_string(),
        "--size",
        "160x128",
        "--fragments",
        "2",
    ]);
    let mut folder = io::open(&frames_dir).unwrap();
    let want = all_frames(folder.as_mut());
    let mut ours = io::open(&dcm).unwrap();
    assert_eq!(ours.info().backend, "ffmpeg");
    assert!(all_frames(ours.as_mut()) == want, "DICOM MPEG-2 frames differ from ffmpeg's");
    assert_seek_equals_sequential(&dcm, &want);
    let a = keyframe_json(&dcm, &[]);
    let b = keyframe_json(&frames_dir, &[]);
    assert!(b["keyframe"].is_u64());
    assert_eq!(a["keyframe"], b["keyframe"]);
}

#[test]
fn jpeg_and_native_wraps_give_the_frames_decoded_another_way() {
    let dir = tempfile::tempdir().unwrap();
    let phantom = pinhole().join("video.mp4");
    let jpegs = dir.path().join("jpegs");
    std::fs::create_dir(&jpegs).unwrap();
    ffmpeg(&["-i", s(&phantom), "-q:v", "3", s(&jpegs.join("%05d.jpg"))]);
    let dcm = dir.path().join("jpeg.dcm");
    wrap(&["jpeg", s(&jpegs), s(&dcm), "--size", "160x128"]);
    let want = all_frames(io::open(&jpegs).unwrap().as_mut());
    let mut ours = io::open(&dcm).unwrap();
    assert_eq!(ours.info().backend, "dicom-jpeg");
    assert!(all_frames(ours.as_mut()) == want, "DICOM JPEG frames differ from the JPEG files'");
    assert_seek_equals_sequential(&dcm, &want);
    let (a, b) = (keyframe_json(&dcm, &[]), keyframe_json(&jpegs, &[]));
    assert!(b["keyframe"].is_u64());
    assert_eq!(a["keyframe"], b["keyframe"]);

    // Uncompressed RGB: the frames ffmpeg decodes, byte for byte.
    let raw = dir.path().join("frames.rgb");
    ffmpeg(&["-i", s(&phantom), "-frames:v", "20", "-f", "rawvideo", "-pix_fmt", "rgb24", s(&raw)]);
    let dcm = dir.path().join("native.dcm");
    wrap(&["native", s(&raw), s(&dcm), "--frames", "20", "--size", "160x128"]);
    let bytes = std::fs::read(&raw).unwrap();
    let mut ours = io::open(&dcm).unwrap();
    let got = all_frames(ours.as_mut());
    assert_eq!(got.len(), 20);
    assert!(got.concat() == bytes);
    assert_seek_equals_sequential(&dcm, &got);
}

#[test]
fn a_dicomdir_and_a_folder_list_their_series() {
    let dir = tempfile::tempdir().unwrap();
    let clip = data("bframes_high.mp4");
    let src = dir.path().join("src");
    std::fs::create_dir(&src).unwrap();
    wrap(&["h264", s(&clip), s(&src.join("a.dcm"))]);
    wrap(&["h264", s(&clip), s(&src.join("b.dcm")), "--fragments", "2"]);
    let archive = dir.path().join("archive");
    wrap(&["dicomdir", s(&src), s(&archive)]);
    for path in [archive.join("DICOMDIR"), archive.clone(), src.clone()] {
        let listed = stenoscope::io::dicom::series::list(&path).unwrap();
        let videos: usize = listed.iter().map(|s| s.videos().count()).sum();
        assert_eq!(videos, 2, "{}", path.display());
        // Two videos: opening the folder asks which, listing them.
        let e = io::open(&path).err().unwrap().to_string();
        assert!(e.contains("holds 2 videos") && e.contains("Video Endoscopic"), "{e}");
        let o = cli(&["series", s(&path)]);
        assert!(o.status.success());
        let text = String::from_utf8_lossy(&o.stdout);
        assert_eq!(text.matches("Video Endoscopic, 96 frames").count(), 2, "{text}");
        assert!(!text.contains("Doe"), "the listing names no patient");
    }
    // A DICOMDIR under another name is known by its SOP class.
    let renamed = archive.join("index.dcm");
    std::fs::copy(archive.join("DICOMDIR"), &renamed).unwrap();
    let e = io::open(&renamed).err().unwrap().to_string();
    assert!(e.contains("holds 2 videos"), "{e}");
    // One video in a folder: it opens.
    let one = dir.path().join("one");
    std::fs::create_dir(&one).unwrap();
    std::fs::copy(src.join("a.dcm"), one.join("IM0001")).unwrap();
    assert_eq!(io::open(&one).unwrap().info().frames, 96);
}

#[test]
fn bad_dicom_files_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let clip = data("bframes_high.mp4");
    let nopix = dir.path().join("nopixels.dcm");
    wrap(&["nopixels", s(&nopix)]);
    let syntax = dir.path().join("syntax.dcm");
    wrap(&["syntax", s(&clip), s(&syntax)]);
    let good = dir.path().join("good.dcm");
    wrap(&["h264", s(&clip), s(&good), "--fragments", "3"]);
    let bytes = std::fs::read(&good).unwrap();
    let truncated = dir.path().join("truncated.dcm");
    std::fs::write(&truncated, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let foreign = dir.path().join("foreign.dcm");
    std::fs::copy(&clip, &foreign).unwrap();
    let empty_frames = dir.path().join("notes.dcm");
    std::fs::write(&empty_frames, b"not a dicom file at all").unwrap();
    for (path, want) in [
        (&nopix, "no pixel data"),
        (&syntax, "transfer syntax 1.2.840.10008.1.2.4.90 is not one Stenoscope reads"),
        (&truncated, "truncated"),
        (&foreign, "not a DICOM file"),
        (&empty_frames, "not a DICOM file"),
    ] {
        let e = io::open(path).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains(s(path)) && e.contains(want), "{}: {e}", path.display());
        let o = cli(&["keyframe", s(path)]);
        assert_eq!(o.status.code(), Some(1), "{}", path.display());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want) && !err.contains("panicked"), "{err}");
    }
}

#[test]
fn the_app_shows_a_hideable_patient_header_and_keeps_patient_data_out_of_files() {
    use stenoscope::app::app_state::{AppState, PatientHeader};
    let dir = tempfile::tempdir().unwrap();
    let phantom = pinhole();
    let dcm = dir.path().join("procedure.dcm");
    wrap(&["h264", s(&phantom.join("video.mp4")), s(&dcm)]);
    std::fs::copy(phantom.join("calib.json"), dir.path().join("calib.json")).unwrap();
    let mut app = AppState::default();
    app.open_file(Some(&dcm));
    for _ in 0..20_000 {
        if !app.poll() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(app.open.as_ref().unwrap().review.analysis.is_some(), "{:?}", app.error);
    let Some(PatientHeader::Shown(line)) = app.patient_header() else { panic!("no header") };
    assert!(line.contains("Doe Jane") && line.contains("TEST-123") && line.contains("2026-12-01"));
    assert!(line.contains("Laryngotracheoscopy"), "{line}");
    app.show_patient = false;
    assert_eq!(app.patient_header(), Some(PatientHeader::Hidden));
    // An annotation is saved: the sidecar names no patient.
    app.open.as_mut().unwrap().review.seek(5);
    let edit = app.open.as_mut().unwrap().review.interval_start_here();
    app.edited(edit);
    let sidecar = dir.path().join("procedure.dcm.stenoscope.json");
    for _ in 0..2000 {
        if sidecar.is_file() {
            break;
        }
        app.poll();
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let text = std::fs::read_to_string(&sidecar).unwrap();
    assert!(!text.contains("Doe") && !text.contains("TEST-123"), "{text}");
    // The report carries patient ID and study date only when asked.
    let plain = dir.path().join("plain.pdf");
    app.export_report_to(&plain).unwrap();
    let t = common::pdf_text(&plain);
    assert!(t.contains("PSA") && !t.contains("TEST-123") && !t.contains("Doe"), "{t}");
    app.report_patient = true;
    let with = dir.path().join("with.pdf");
    app.export_report_to(&with).unwrap();
    let t = common::pdf_text(&with);
    assert!(t.contains("Patient ID: TEST-123") && t.contains("Study date: 2026-12-01"), "{t}");
    assert!(!t.contains("Doe"), "the name is never printed");
}
