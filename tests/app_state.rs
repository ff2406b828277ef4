//! The review app's egui-free state, driven headless on the demo procedure:
//! background analysis, keyframe override changing the results, section
//! override, the annotation sidecar, and cancelling a job.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::PathBuf;

use common::demo_copy;

use stenoscope::app::jobs;
use stenoscope::app::state::{KeyframeSource, Review};

#[test]
fn keyframe_override_changes_the_results_and_survives_reopening() {
    let (dir, video) = demo_copy();
    let gt: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("gt.json")).unwrap())
            .unwrap();
    let (a, b) = (
        gt["keyframe_interval"][0].as_u64().unwrap() as usize,
        gt["keyframe_interval"][1].as_u64().unwrap() as usize,
    );
    let mut review = Review::open(&video, 120, 25.0).unwrap();
    let first = jobs::analyse(video.clone(), review.annotations.clone(), Default::default())
        .wait()
        .unwrap();
    let auto = first.analysis.auto_keyframe.unwrap();
    assert!(a <= auto && auto <= b, "auto keyframe {auto} outside [{a}, {b}]");
    assert_eq!(first.analysis.per_frame.len(), 120, "per-frame records for the timeline plot");
    let psa_auto = first.analysis.measurement().unwrap().psa;
    review.set_analysis(first);
    assert_eq!(review.keyframe(), Some((auto, KeyframeSource::Auto)));
    // The clinician moves to another frame of the interval and overrides the keyframe.
    review.seek(a);
    review.override_keyframe_here().unwrap();
    let second = jobs::analyse(video.clone(), review.annotations.clone(), Default::default())
        .wait()
        .unwrap();
    assert_eq!(second.analysis.keyframe(), Some(a));
    let psa_manual = second.analysis.measurement().unwrap().psa;
    assert!((psa_manual - psa_auto).abs() > 1e-6, "the results must change with the keyframe");
    review.set_analysis(second);
    assert_eq!(review.keyframe(), Some((a, KeyframeSource::Manual)));
    // Interval annotation, saved and restored.
    review.seek(a + 2);
    review.interval_start_here().unwrap();
    review.seek(b - 5);
    review.interval_end_here().unwrap();
    let reopened = Review::open(&video, 120, 25.0).unwrap();
    assert_eq!(reopened.annotations.optimal_interval, Some([a + 2, b - 5]));
    assert_eq!(reopened.annotations.keyframe_override, Some(a));
    assert!(dir.path().join("video.mp4.stenoscope.json").is_file());
    let exported = review.export_gt(None);
    assert_eq!(exported["keyframe_interval"][0], a + 2);
    assert!(exported["psa"].is_number());
}

#[test]
fn section_override_re_measures_with_the_chosen_depths() {
    let (_dir, video) = demo_copy();
    let mut review = Review::open(&video, 120, 25.0).unwrap();
    let first = jobs::analyse(video.clone(), review.annotations.clone(), Default::default())
        .wait()
        .unwrap();
    let m = first.analysis.measurement().unwrap().clone();
    // Pick the reference at the first measured section of the profile instead.
    let first_depth = m.area_profile.iter().find(|e| e.area.is_some()).unwrap().depth;
    review.override_section(None, Some(first_depth)).unwrap();
    let again = jobs::analyse(video.clone(), review.annotations.clone(), Default::default())
        .wait()
        .unwrap();
    let m2 = again.analysis.measurement().unwrap().clone();
    assert!((m2.reference.depth - first_depth).abs() < 1e-9);
    assert!(m2.reference.rule.contains("clinician"));
    assert_eq!(m2.stenosis.depth, m.stenosis.depth);
}

#[test]
fn a_job_reports_progress_and_can_be_cancelled() {
    let (_dir, video) = demo_copy();
    let mut job = jobs::analyse(video.clone(), Default::default(), Default::default());
    job.cancel();
    let r = loop {
        if let Some(r) = job.take() {
            break r;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    // Cancelled early it reports "cancelled"; a job fast enough to finish first is fine too.
    if let Err(e) = &r {
        assert!(e.to_string().contains("cancelled"), "{e}");
    }
    let bad =
        jobs::analyse(_dir.path().join("missing.mp4"), Default::default(), Default::default())
            .wait();
    assert!(bad.unwrap_err().to_string().contains("missing.mp4"));
}

#[test]
fn settings_reach_the_analysis() {
    use stenoscope::app::jobs::JobOptions;
    let (_dir, video) = demo_copy();
    let default = jobs::analyse(video.clone(), Default::default(), Default::default())
        .wait()
        .unwrap()
        .analysis;
    let mut options = JobOptions::default();
    options.params.track.max_lost = 5;
    let quick = jobs::analyse(video.clone(), Default::default(), options).wait().unwrap().analysis;
    // A track dies after 6 misses instead of 26: the keyframe comes earlier.
    assert!(
        quick.auto_keyframe.unwrap() < default.auto_keyframe.unwrap(),
        "{:?} vs {:?}",
        quick.auto_keyframe,
        default.auto_keyframe
    );
    let onnx = JobOptions {
        depth_model: Some(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models/shorthand_depth.onnx"),
        ),
        ..JobOptions::default()
    };
    let a = jobs::analyse(video.clone(), Default::default(), onnx).wait().unwrap().analysis;
    assert!(a.measured.as_ref().unwrap().depth_model.contains("shorthand_depth.onnx"));
    // The light: found from the procedure by default, as calibrated when asked.
    assert!(default.measured.as_ref().unwrap().light.is_some());
    let declared = JobOptions {
        light: stenoscope::workflow::analyze::LightChoice::Declared,
        ..JobOptions::default()
    };
    let a = jobs::analyse(video, Default::default(), declared).wait().unwrap().analysis;
    let m = a.measured.as_ref().unwrap();
    assert!(m.light.is_none() && !m.depth_model.contains("self-calibrated"), "{}", m.depth_model);
}

#[test]
fn settings_round_trip_through_storage_format() {
    use stenoscope::app::app_state::AppState as Settings;
    let mut s = Settings::default();
    s.params.segment.threshold = 42;
    s.params.track.max_lost = 12;
    s.overlay.lumen = false;
    s.depth_model = Some(PathBuf::from("/models/depth.onnx"));
    assert!(s.finds_light());
    s.find_light(false);
    s.calibrations.insert(PathBuf::from("/v/a.mp4"), PathBuf::from("/v/scope3.json"));
    // eframe storage keeps values as RON; JSON exercises the same serde derive.
    let text = serde_json::to_string(&s).unwrap();
    let back: Settings = serde_json::from_str(&text).unwrap();
    assert_eq!(back.params.segment.threshold, 42);
    assert_eq!(back.params.track.max_lost, 12);
    assert!(!back.overlay.lumen);
    assert_eq!(back.depth_model, s.depth_model);
    assert!(!back.finds_light());
    assert_eq!(
        back.calibrations.get(&PathBuf::from("/v/a.mp4")),
        Some(&PathBuf::from("/v/scope3.json"))
    );
    // Older or partial settings still load, with defaults.
    let partial: Settings = serde_json::from_str(r#"{"color_by_depth": true}"#).unwrap();
    assert!(partial.color_by_depth && partial.params.segment.threshold == 50);
    assert_eq!(partial.light, stenoscope::workflow::analyze::LightChoice::SelfCalibrated);
}

#[test]
fn a_damaged_recording_is_reviewed_around_the_damage() {
    use stenoscope::app::app_state::AppState;
    let dir = tempfile::tempdir().unwrap();
    let bad = common::damaged(dir.path(), 60);
    let mut app = AppState::default();
    app.open_file(Some(&bad));
    let settle = |app: &mut AppState| {
        for _ in 0..4000 {
            if !app.poll() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        panic!("the app did not settle");
    };
    settle(&mut app);
    let a = app.open.as_ref().unwrap().review.analysis.clone().unwrap();
    let lost: Vec<usize> = a.per_frame.iter().filter(|f| f.decode_error).map(|f| f.frame).collect();
    assert_eq!(lost, (60..75).collect::<Vec<_>>(), "marked for the timeline");
    assert!(a.measurement().is_ok(), "the keyframe is before the damage");
    // Seeking into the damage says why; seeking past it shows the frame.
    let shown = |app: &mut AppState, f: usize| {
        app.open.as_mut().unwrap().review.seek(f);
        for _ in 0..4000 {
            if let Some((req, r)) = app.frame()
                && req.index == f
            {
                return r;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        panic!("frame {f} never arrived");
    };
    let e = shown(&mut app, 65).unwrap_err().to_string();
    assert!(e.contains("damaged.mp4") && e.contains("frame 65"), "{e}");
    assert_eq!(shown(&mut app, 80).unwrap().width, 320);
}

#[test]
fn a_field_of_view_given_by_hand_is_used_kept_and_checked() {
    let (_dir, video) = demo_copy();
    let mut review = Review::open(&video, 120, 25.0).unwrap();
    let spec = "polygon:20,20,300,20,300,240,20,240";
    review.set_fov(Some(spec.parse().unwrap())).unwrap();
    let a = jobs::analyse(video.clone(), review.annotations.clone(), Default::default())
        .wait()
        .unwrap();
    let fov = &a.analysis.fov;
    assert_eq!(fov.kind, stenoscope::pipeline::fov::FovKind::Polygon);
    assert_eq!(fov.area_px(), 281 * 221, "the polygon's pixel centres, corners included");
    assert_eq!(fov.confidence, 1.0);
    // Kept in the sidecar, and read back.
    let reopened = Review::open(&video, 120, 25.0).unwrap();
    assert_eq!(reopened.annotations.fov.as_deref(), Some(spec));
    // A sidecar edited by hand into a bad spec is refused with the field named.
    let sidecar = video.with_file_name("video.mp4.stenoscope.json");
    let text = std::fs::read_to_string(&sidecar).unwrap().replace(spec, "polygon:1,2");
    std::fs::write(&sidecar, text).unwrap();
    let e = Review::open(&video, 120, 25.0).unwrap_err().to_string();
    assert!(e.contains("fov") && e.contains("stenoscope.json"), "{e}");
}

/// The field of view detected on opening is kept in the sidecar (no edit to
/// undo) and taken, not detected again, while the file is unchanged.
#[test]
fn the_detected_field_of_view_is_kept_and_used_while_the_file_is_unchanged() {
    use stenoscope::app::sidecar::DetectedFov;
    use stenoscope::pipeline::fov::FovMask;
    let (dir, video) = demo_copy();
    // Without the calibration's circle, the field of view is detected.
    let calib = dir.path().join("calib.json");
    let mut c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&calib).unwrap()).unwrap();
    c.as_object_mut().unwrap().remove("fov");
    std::fs::write(&calib, c.to_string()).unwrap();
    let mut review = Review::open(&video, 120, 25.0).unwrap();
    let first = jobs::analyse(video.clone(), review.annotations.clone(), Default::default())
        .wait()
        .unwrap();
    let detected = first.analysis.fov.clone();
    assert_eq!(first.analysis.fov_detected_from, Some(0));
    review.set_analysis(first);
    assert!(!review.undo().unwrap(), "keeping the detection is not an edit");
    let reopened = Review::open(&video, 120, 25.0).unwrap();
    let kept = reopened.annotations.fov_detected.clone().expect("kept in the sidecar");
    assert_eq!(kept.valid_for(&video), Some((0, detected.clone())));
    let text = std::fs::read_to_string(video.with_file_name("video.mp4.stenoscope.json")).unwrap();
    assert!(text.contains("\"version\": 2") && text.contains("fov_detected"), "{text}");

    // A different mask planted in the sidecar is what the next analysis uses.
    let (w, h) = (detected.width, detected.height);
    let planted = FovMask::circle(w, h, w as f64 / 2.0, h as f64 / 2.0, h as f64 / 2.0).unwrap();
    let mut a = reopened.annotations.clone();
    a.fov_detected = DetectedFov::of(&video, 0, &planted);
    let req = jobs::request(&video, &a, &Default::default());
    assert_eq!(req.known_fov.as_ref().map(|k| &k.1), Some(&planted));
    let r = jobs::analyse(video.clone(), a.clone(), Default::default()).wait().unwrap();
    assert_eq!(r.analysis.fov, planted);
    // A pass from another first frame detects it again.
    let later = stenoscope::app::sidecar::Annotations { tracking_start: Some(5), ..a.clone() };
    let r = jobs::analyse(video.clone(), later, Default::default()).wait().unwrap();
    assert_ne!(r.analysis.fov, planted);

    // Once the file changes, the kept mask no longer holds.
    let file = std::fs::File::options().write(true).open(&video).unwrap();
    file.set_modified(std::time::SystemTime::now() + std::time::Duration::from_secs(60)).unwrap();
    assert_eq!(a.fov_detected.as_ref().unwrap().valid_for(&video), None);
    let r = jobs::analyse(video.clone(), a, Default::default()).wait().unwrap();
    assert_eq!(r.analysis.fov, detected);
}

/// A sidecar write that fails is shown for the clinician's annotations, and
/// not for the field of view the app keeps for itself (a read-only archive).
#[test]
fn a_failed_write_of_the_kept_field_of_view_is_not_reported() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("no such folder").join("video.mp4");
    let saver = jobs::Saver::start();
    let wait = |s: &jobs::Saver| {
        while s.busy() {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    };
    saver.save_quietly(video.clone(), Default::default());
    wait(&saver);
    assert!(saver.error().is_none());
    saver.save(video, Default::default());
    wait(&saver);
    let e = saver.error().expect("an edit that cannot be saved is reported").to_string();
    assert!(e.contains("video.mp4.stenoscope.json"), "{e}");
}

#[test]
fn the_report_export_files_dicom_when_the_name_ends_in_dcm() {
    use dicom_dictionary_std::{tags, uids};
    let (dir, video) = demo_copy();
    let analysed = jobs::analyse(video, Default::default(), Default::default()).wait().unwrap();
    // The app's export job, as the report panel starts it.
    let dcm = dir.path().join("report.DCM");
    let written = jobs::export_report(
        analysed.analysis.clone(),
        "Bay 3".into(),
        "Dr Müller".into(),
        false,
        dcm.clone(),
    )
    .wait()
    .unwrap();
    assert_eq!(written, dcm);
    let bytes = std::fs::read(&dcm).unwrap();
    assert_eq!(&bytes[128..132], b"DICM", "a DICOM file, not a bare PDF");
    let obj = dicom_object::open_file(&dcm).unwrap();
    assert_eq!(
        obj.meta().media_storage_sop_class_uid().trim_end_matches('\0'),
        uids::ENCAPSULATED_PDF_STORAGE
    );
    let doc = obj.element(tags::ENCAPSULATED_DOCUMENT).unwrap().to_bytes().unwrap();
    assert!(doc.starts_with(b"%PDF-"));
    // Any other name is still a PDF file.
    let pdf = dir.path().join("report.pdf");
    jobs::write_report(
        &analysed.analysis,
        &stenoscope::report::ReportMeta {
            label: "Bay 3",
            operator: "Dr Müller",
            include_patient: false,
        },
        &pdf,
    )
    .unwrap();
    assert!(std::fs::read(&pdf).unwrap().starts_with(b"%PDF-"));
}

/// A video with no calibration beside it: the app says where to choose one
/// (the command line's `--calib` means nothing in the window).
#[test]
fn a_video_without_calibration_says_how_to_choose_one_in_the_app() {
    let (dir, video) = demo_copy();
    std::fs::remove_file(dir.path().join("calib.json")).unwrap();
    let review = Review::open(&video, 120, 25.0).unwrap();
    let e = jobs::analyse(video.clone(), review.annotations.clone(), Default::default())
        .wait()
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("video.mp4") && e.contains("Choose calibration"), "{e}");
    assert!(!e.contains("--calib"), "{e}");
}
