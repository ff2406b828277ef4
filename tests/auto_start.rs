//! The automatic tracking start (`--start auto`, issue 15): on phantoms that
//! begin in the oropharynx it must give a keyframe inside the ground-truth
//! interval where the paper's start (frame 0) ends its track in the pharynx;
//! on procedures that begin in front of the cords it is compared with frame 0.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;
use std::sync::atomic::AtomicBool;

use stenoscope::pipeline::start::StartParams;
use stenoscope::workflow::keyframe::{self, KeyframeOptions, KeyframeParams, StartSpec};

/// (tracking start, keyframe) of the keyframe pass over `input` from `start`.
fn pass(input: &Path, start: StartSpec) -> (usize, Option<usize>) {
    let mut src = stenoscope::io::open(input).unwrap();
    let opts = KeyframeOptions { start, ..KeyframeOptions::default() };
    let never = AtomicBool::new(false);
    let r =
        keyframe::run(src.as_mut(), &KeyframeParams::default(), &opts, &|_, _| {}, &never).unwrap();
    (r.start, r.keyframe)
}

fn pair(gt: &serde_json::Value, key: &str) -> (usize, usize) {
    let a = gt[key].as_array().unwrap_or_else(|| panic!("gt.json has no {key}"));
    (a[0].as_u64().unwrap() as usize, a[1].as_u64().unwrap() as usize)
}

fn inside(k: Option<usize>, (a, b): (usize, usize)) -> bool {
    k.is_some_and(|k| a <= k && k <= b)
}

#[test]
fn auto_start_gives_a_keyframe_inside_the_interval_on_oropharynx_phantoms() {
    let auto = StartSpec::Auto(StartParams::default());
    let mut rows = vec![
        "| phantom | start interval | keyframe interval | auto start | auto keyframe | start 0 keyframe | gt start keyframe |".to_string(),
        "|---|---|---|---|---|---|---|".to_string(),
    ];
    let (mut n, mut auto_ok, mut auto_start_ok, mut zero_ok, mut gt_ok, mut same) =
        (0, 0, 0, 0, 0, 0);
    for (name, params) in common::oropharynx_cases() {
        let dir = common::phantom(&name, &params);
        let gt = common::gt(&dir);
        let kfi = pair(&gt, "keyframe_interval");
        let tsi = pair(&gt, "tracking_start_interval");
        let video = dir.join("video.mp4");
        let (s, k_auto) = pass(&video, auto);
        let (_, k_zero) = pass(&video, StartSpec::Frame(0));
        // The ground truth's own start: tracking from there must find the keyframe.
        let (_, k_gt) = pass(&video, StartSpec::Frame(tsi.0));
        n += 1;
        auto_ok += usize::from(inside(k_auto, kfi));
        auto_start_ok += usize::from(inside(Some(s), tsi));
        zero_ok += usize::from(inside(k_zero, kfi));
        gt_ok += usize::from(inside(k_gt, kfi));
        same += usize::from(k_auto == k_gt);
        let mark = |k: Option<usize>| {
            format!(
                "{}{}",
                k.map_or("none".into(), |k| k.to_string()),
                if inside(k, kfi) { " ✓" } else { " ✗" }
            )
        };
        rows.push(format!(
            "| {name} | [{}, {}] | [{}, {}] | {s}{} | {} | {} | {} |",
            tsi.0,
            tsi.1,
            kfi.0,
            kfi.1,
            if inside(Some(s), tsi) { " ✓" } else { " ✗" },
            mark(k_auto),
            mark(k_zero),
            mark(k_gt)
        ));
    }
    let pct = |k: usize| 100.0 * k as f64 / n as f64;
    rows.push(format!(
        "\nkeyframe inside the interval: auto {auto_ok}/{n} ({:.0} %), --start 0 {zero_ok}/{n} ({:.0} %), the ground truth's start {gt_ok}/{n}; auto and the ground truth's start give the same keyframe {same}/{n}; auto start inside the start interval {auto_start_ok}/{n}",
        pct(auto_ok),
        pct(zero_ok)
    ));
    let table = rows.join("\n");
    eprintln!("{table}");
    assert!(n >= 20, "{n} phantoms");
    assert!(pct(auto_ok) >= 90.0, "{table}");
    // The interval means what it says: starting there finds the keyframe.
    assert!(pct(gt_ok) >= 90.0, "{table}");
    // And auto finds the keyframe that a pedal press there gives. (Its start is
    // the birth of the track, often before the epiglottis's tip, where the
    // interval begins: the track of the glottis can begin further out.)
    assert!(pct(same) >= 90.0, "{table}");
    // The paper's start ends its track in the pharynx on these.
    assert!(pct(zero_ok) <= 50.0, "{table}");
}

#[test]
fn auto_start_matches_frame_0_where_the_procedure_begins_in_front_of_the_cords() {
    let auto = StartSpec::Auto(StartParams::default());
    let mut inputs: Vec<(String, std::path::PathBuf)> = common::cases()
        .into_iter()
        .map(|(name, params)| (name.to_string(), common::phantom(name, &params).join("video.mp4")))
        .collect();
    inputs
        .push(("demo".into(), Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/video.mp4")));
    let damaged_dir = tempfile::tempdir().unwrap();
    inputs.push(("damaged demo".into(), common::damaged(damaged_dir.path(), 30)));
    let dataset = common::bench_dataset();
    for seq in ["seq01", "seq02", "seq03", "seq04"] {
        inputs.push((format!("dataset {seq}"), dataset.join(seq).join("video.mp4")));
    }
    let mut rows = Vec::new();
    let mut differ = Vec::new();
    for (name, video) in &inputs {
        let (s, k_auto) = pass(video, auto);
        let (_, k_zero) = pass(video, StartSpec::Frame(0));
        rows.push(format!(
            "{name}: auto start {s}, keyframe {k_auto:?}; frame 0 keyframe {k_zero:?}"
        ));
        if k_auto != k_zero {
            differ.push(name.clone());
        }
    }
    eprintln!("{}\ndiffer: {differ:?}", rows.join("\n"));
    // Where the recording begins in front of the cords, auto must change nothing.
    assert!(differ.is_empty(), "{}", rows.join("\n"));
}

/// The first oropharynx phantom's video and calibration, copied to a temporary
/// folder (the app writes its sidecar beside the video).
fn oropharynx_copy() -> (tempfile::TempDir, std::path::PathBuf, serde_json::Value) {
    let (name, params) = common::oropharynx_cases().remove(0);
    let src = common::phantom(&name, &params);
    let dir = tempfile::tempdir().unwrap();
    for f in ["video.mp4", "calib.json"] {
        std::fs::copy(src.join(f), dir.path().join(f)).unwrap();
    }
    let v = dir.path().join("video.mp4");
    (dir, v, common::gt(&src))
}

fn keyframe_json(video: &Path, start: Option<&str>) -> serde_json::Value {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_stenoscope"));
    cmd.arg("keyframe").arg(video);
    if let Some(s) = start {
        cmd.args(["--start", s]);
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn the_cli_reports_the_start_and_where_it_came_from() {
    let (_dir, video, gt) = oropharynx_copy();
    let kfi = pair(&gt, "keyframe_interval");
    let auto = keyframe_json(&video, Some("auto"));
    let source = auto["tracking_start_source"].as_str().unwrap();
    assert!(source.starts_with("auto: "), "{source}");
    let start = auto["tracking_start"].as_u64().unwrap();
    assert!(source.contains(&format!("tracked from frame {start}")), "{source}");
    assert!(inside(auto["keyframe"].as_u64().map(|k| k as usize), kfi), "{auto}");
    let user = keyframe_json(&video, Some("0"));
    assert_eq!(
        (user["tracking_start"].as_u64(), user["tracking_start_source"].as_str()),
        (Some(0), Some("user"))
    );
    let default = keyframe_json(&video, None);
    assert_eq!(default["tracking_start_source"].as_str(), Some("default"));
    assert_eq!(default["keyframe"], user["keyframe"], "the default is the paper's frame 0");
    // A start that is neither a frame nor `auto` is refused with the value named.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .args(["keyframe", video.to_str().unwrap(), "--start", "soon"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "clap's usage error");
    assert!(String::from_utf8_lossy(&o.stderr).contains("'soon'"));
}

#[test]
fn the_app_shows_the_automatic_start_and_the_clinician_can_move_it() {
    use stenoscope::app::jobs::{self, JobOptions};
    use stenoscope::app::state::Review;
    use stenoscope::workflow::TrackingStart;
    let (_dir, video, gt) = oropharynx_copy();
    let kfi = pair(&gt, "keyframe_interval");
    let frames = common::oropharynx_cases()[0].1.frames;
    let mut review = Review::open(&video, frames, 25.0).unwrap();
    let options = JobOptions { start: TrackingStart::Auto, ..JobOptions::default() };
    let first =
        jobs::analyse(video.clone(), review.annotations.clone(), options.clone()).wait().unwrap();
    let start = first.analysis.tracking_start;
    assert!(inside(first.analysis.auto_keyframe, kfi), "{:?}", first.analysis.auto_keyframe);
    review.set_analysis(first);
    let (shown, why) = review.tracking_start();
    assert_eq!(shown, start);
    assert!(why.starts_with("auto: "), "{why}");
    // The clinician moves the start; the sidecar keeps it, and it wins over the setting.
    review.seek(start + 5);
    review.set_tracking_start_here().unwrap();
    assert_eq!(review.tracking_start(), (start + 5, "user".to_string()));
    let moved =
        jobs::analyse(video.clone(), review.annotations.clone(), options.clone()).wait().unwrap();
    assert_eq!(moved.analysis.tracking_start, start + 5);
    assert_eq!(moved.analysis.tracking_start_source.describe(), "user");
    let reopened = Review::open(&video, frames, 25.0).unwrap();
    assert_eq!(reopened.annotations.tracking_start, Some(start + 5));
    // Dropping it brings the setting's start back.
    review.set_analysis(moved);
    review.clear_tracking_start().unwrap();
    assert_eq!(review.annotations.tracking_start, None);
    let back = jobs::analyse(video, review.annotations.clone(), options).wait().unwrap();
    assert_eq!(back.analysis.tracking_start, start);
}
