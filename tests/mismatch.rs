//! The mismatch suite (issue 12): phantoms shaded by a light model of their
//! own, with photometric perturbations `calib.json` does not declare, measured
//! through the analysis service with the calibration as written.
//!
//! What must hold now: the suite's shape, and every phantom renders and
//! analyses. The issue's accuracy targets are `#[ignore]`d until the
//! estimator is made robust to the mismatch; they print the tables:
//!
//! ```sh
//! cargo test --release --test mismatch -- --ignored --nocapture working
//! cargo test --release --test mismatch -- --ignored --nocapture unseen   # the figures that count
//! ```

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::PathBuf;

use stenoscope::eval::mismatch::{self as em, CaseResult};
use stenoscope::synth::Lens;
use stenoscope::synth::mismatch::{self as sm, Kind, SeedSet, SuiteCase};
use stenoscope::workflow::analyze::AutoKeyframeRule;

/// The suite's phantoms, rendered once into the fixture cache.
fn built(seeds: SeedSet) -> Vec<(SuiteCase, PathBuf)> {
    built_where(seeds, |_| true)
}

/// The suite's phantoms that `keep` keeps, rendered once into the fixture cache.
fn built_where(seeds: SeedSet, keep: impl Fn(&SuiteCase) -> bool) -> Vec<(SuiteCase, PathBuf)> {
    sm::suite(seeds)
        .into_iter()
        .filter(|c| keep(c))
        .map(|c| {
            let name = format!("mismatch-{}-{}", seeds.name(), c.name);
            let what = format!("{:?} {:?}", c.params, c.perturbation);
            let dir = common::rendered(&name, &what, |tmp| {
                sm::write(tmp, &c.params, &c.perturbation, &|_, _| {}).unwrap();
            });
            (c, dir)
        })
        .collect()
}

/// Every case through the analysis service, scored; panics on an analysis error.
fn scored(cases: &[(SuiteCase, PathBuf)]) -> Vec<CaseResult> {
    cases
        .iter()
        .map(|(c, dir)| {
            let truth = |k| sm::true_depth(&c.params, k).ok();
            em::score(dir, &c.name, &truth).unwrap_or_else(|e| panic!("{}: {e}", c.name))
        })
        .collect()
}

fn table(seeds: SeedSet, results: &[CaseResult]) -> String {
    let kinds: Vec<&str> = Kind::ALL.iter().map(Kind::name).collect();
    em::markdown(&format!("Mismatch suite, {} seeds", seeds.name()), results, &kinds)
}

#[test]
fn the_suite_has_its_shape_and_every_phantom_renders_and_analyses() {
    let suite = sm::suite(SeedSet::Working);
    assert!(suite.len() >= 24, "{} cases", suite.len());
    assert!(suite.iter().filter(|c| c.params.stenosis.is_none()).count() >= 3);
    for lens in [Lens::Pinhole, Lens::Fisheye] {
        assert!(suite.iter().any(|c| c.params.lens == lens), "no {lens:?} case");
    }
    for border in [false, true] {
        assert!(suite.iter().any(|c| c.params.fov_border == border), "fov_border {border}?");
    }
    for k in Kind::ALL {
        assert!(suite.iter().any(|c| c.perturbation.kinds().contains(&k)), "no {}", k.name());
    }
    let t0 = std::time::Instant::now();
    let cases = built(SeedSet::Working);
    let rendered_s = t0.elapsed().as_secs_f64();
    let results = scored(&cases);
    eprintln!("{}", table(SeedSet::Working, &results));
    eprintln!(
        "suite rendered in {rendered_s:.1} s (0 when cached), analysed in {:.1} s",
        t0.elapsed().as_secs_f64() - rendered_s
    );
    assert_eq!(results.len(), suite.len());
    for ((c, dir), r) in cases.iter().zip(&results) {
        let gt = common::gt(dir);
        let perturbed: Vec<&str> = c.perturbation.kinds().iter().map(Kind::name).collect();
        assert_eq!(gt["photometry"]["perturbed"], serde_json::json!(perturbed), "{}", c.name);
        let calib: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("calib.json")).unwrap())
                .unwrap();
        // The calibration declares the default light model, whatever the truth.
        assert_eq!(calib["light"]["gamma"], 2.2, "{}", c.name);
        assert_eq!(calib["light"]["spot_mu"], 2.767, "{}", c.name);
        // A case without a keyframe (the track never ended) is a finding of the
        // suite, not an error: the table counts it as unmeasured.
        assert!(r.psa.is_some() || r.note.is_some(), "{}: neither measured nor why not", r.name);
    }
}

fn targets(seeds: SeedSet) {
    let results = scored(&built(seeds));
    println!("{}", table(seeds, &results));
    let missed = em::missed_targets(&results);
    assert!(missed.is_empty(), "{} seeds miss the targets:\n{}", seeds.name(), missed.join("\n"));
}

/// The issue's targets on the working seeds (expected to fail until step 2 is made robust).
#[test]
#[ignore = "the issue's accuracy targets: expected to fail until step 2 is robust to the mismatch"]
fn accuracy_targets_working_seeds() {
    targets(SeedSet::Working);
}

/// The issue's targets on the unseen seeds: the figures that count. Not to tune on.
#[test]
#[ignore = "the issue's accuracy targets on the unseen seeds: run once, at the end"]
fn accuracy_targets_unseen_seeds() {
    targets(SeedSet::Unseen);
}

/// The light found from the procedure where only the light is off: the spot's
/// μ (×0.6, ×1.4) or a lens fall-off the calibration does not declare, and a
/// control. Self-calibrated, each reads PSA within the issue's 5 points of the truth,
/// and the spot cases come much closer than with the light as declared
/// (`mu_low` reads 16 against 27.75 with the declared light).
#[test]
fn the_light_found_from_the_procedure_corrects_a_wrong_spot() {
    use std::sync::atomic::AtomicBool;
    use stenoscope::workflow::analyze::LightChoice;
    let want = ["control_pinhole", "mu_low", "mu_high", "falloff_r2"];
    let cases: Vec<(SuiteCase, PathBuf)> = built_only(SeedSet::Working, &want);
    assert_eq!(cases.len(), want.len());
    for (c, dir) in &cases {
        let gt = common::gt(dir)["psa"].as_f64().unwrap();
        let read = |light| {
            let req = stenoscope::workflow::Request {
                calibration: Some(dir.join("calib.json")),
                light,
                band: 0,
                uncertainty: false,
                ..stenoscope::workflow::Request::new(&dir.join("video.mp4"))
            };
            let a = stenoscope::workflow::analyze(&req, &|_, _, _| {}, &AtomicBool::new(false))
                .unwrap_or_else(|e| panic!("{}: {e}", c.name));
            let m = a.measured.as_ref().unwrap();
            (a.measurement().unwrap().psa, m.light.clone(), m.depth_model.clone())
        };
        let (declared, none, _) = read(LightChoice::Declared);
        assert!(none.is_none(), "{}: the declared light was self-calibrated", c.name);
        let (found, sc, name) = read(LightChoice::SelfCalibrated);
        let sc = sc.unwrap_or_else(|| panic!("{}: no light found", c.name));
        assert!(name.contains("light self-calibrated"), "{}: {name}", c.name);
        assert!(
            (found - gt).abs() <= 5.0,
            "{}: PSA {found:.2} against {gt:.2} (μ {:.2})",
            c.name,
            sc.spot_mu
        );
        let truth = c.perturbation.spot_mu;
        if truth != sc.declared_spot_mu {
            assert!(
                (sc.spot_mu - truth).abs() < 0.3,
                "{}: μ {:.2} against {truth:.2}",
                c.name,
                sc.spot_mu
            );
            assert!(
                (found - gt).abs() < 0.5 * (declared - gt).abs(),
                "{}: {found:.2}, declared {declared:.2}, truth {gt:.2}",
                c.name
            );
        }
    }
}

/// `combo_short_bounce_falloff`: the lumen beyond the cords is tracked from
/// the start, and the paper's track follows it to the end of the video. The
/// merge-following tracker moves to the opening between the cords, and its
/// keyframe lies in the ground truth's interval and reads PSA within 5
/// points; the paper's rule alone (the dataset benchmark's) has no keyframe.
#[test]
fn a_track_taken_over_by_the_lumen_beyond_the_cords_gets_the_merge_keyframe() {
    let (a, gt) =
        fallen_back(SeedSet::Working, "combo_short_bounce_falloff", AutoKeyframeRule::Merge);
    let (psa, truth) = (a.measurement().unwrap().psa, gt["psa"].as_f64().unwrap());
    assert!((psa - truth).abs() <= 5.0, "PSA {psa:.2} against {truth:.2}");
}

/// A healthy airway under a steep response (γ 2.6 against a declared 2.2),
/// drawn with seeds neither set uses: its lumen stops qualifying at frame 24
/// and never qualifies again, so the track lives on repeated detections to
/// the end and neither the paper's rule nor the unseen or merge fallback
/// gives a keyframe. The lost fallback takes the frame at which the track
/// would have been deleted without the repetition, 26 frames after its last
/// match, and measures it on the darkest component: inside the ground
/// truth's interval, and no narrowing.
#[test]
fn a_lumen_that_never_qualifies_again_gets_the_lost_keyframe() {
    let (a, _) = fallen_back(SeedSet::Drawn(20_261_222), "healthy_gamma", AutoKeyframeRule::Lost);
    let last_match = a.per_frame.iter().rev().find(|r| r.detection.is_some()).unwrap().frame;
    assert_eq!(a.auto_keyframe, Some(last_match + 26), "deleted 26 frames after its last match");
    let psa = a.measurement().unwrap().psa;
    assert!(psa <= 8.0, "a healthy airway reads PSA {psa:.2}");
}

/// The suite's case `name`: the paper's rule alone gives it no keyframe,
/// and the fallbacks give one by `rule`, inside the ground truth's interval.
/// Returns the analysis with the fallbacks, and the ground truth.
fn fallen_back(
    seeds: SeedSet,
    name: &str,
    rule: AutoKeyframeRule,
) -> (stenoscope::workflow::analyze::ProcedureAnalysis, serde_json::Value) {
    let cases = built_only(seeds, &[name]);
    let (c, dir) = &cases[0];
    let gt = common::gt(dir);
    let paper = analysed(c, dir, false);
    assert_eq!(paper.auto_keyframe, None, "the paper's track never ends");
    let a = analysed(c, dir, true);
    assert_eq!(a.auto_keyframe_rule, rule);
    let k = a.auto_keyframe.unwrap();
    let [lo, hi] = [0, 1].map(|i| gt["keyframe_interval"][i].as_u64().unwrap() as usize);
    assert!((lo..=hi).contains(&k), "keyframe {k} outside {lo}–{hi}");
    (a, gt)
}

/// `c` through the analysis service, measured with or without the keyframe
/// fallbacks (the paper's rule alone has nothing to measure here).
fn analysed(
    c: &SuiteCase,
    dir: &std::path::Path,
    fallbacks: bool,
) -> stenoscope::workflow::analyze::ProcedureAnalysis {
    let req = stenoscope::workflow::Request {
        calibration: Some(dir.join("calib.json")),
        keyframe_fallbacks: fallbacks,
        measure: fallbacks,
        uncertainty: false,
        ..stenoscope::workflow::Request::new(&dir.join("video.mp4"))
    };
    stenoscope::workflow::analyze(&req, &|_, _, _| {}, &std::sync::atomic::AtomicBool::new(false))
        .unwrap_or_else(|e| panic!("{}: {e}", c.name))
}

/// The named cases of the suite, rendered once into the fixture cache.
fn built_only(seeds: SeedSet, names: &[&str]) -> Vec<(SuiteCase, PathBuf)> {
    built_where(seeds, |c| names.contains(&c.name.as_str()))
}

/// `synth --mismatch-suite` draws the grid with seeds of the user's choice,
/// renders only the cases named, at the size asked for, and scores them; an
/// unknown case is an error naming it.
#[test]
fn the_suite_cli_draws_named_cases_at_a_size_with_seeds_of_ones_own() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("suite");
    let run = |cases: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_stenoscope"))
            .args(["synth", out.to_str().unwrap(), "--mismatch-suite", "--seed-base", "7"])
            .args(["--size", "80x64", "--cases", cases])
            .output()
            .unwrap()
    };
    let bad = run("control_pinhole,no_such_case");
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("'no_such_case'"), "{err}");
    let ok = run("control_pinhole");
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let folders: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok().filter(|e| e.path().is_dir()))
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(folders, ["control_pinhole"]);
    let calib: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("control_pinhole/calib.json")).unwrap(),
    )
    .unwrap();
    assert_eq!((calib["width"].as_u64(), calib["height"].as_u64()), (Some(80), Some(64)));
    let md = std::fs::read_to_string(out.join("mismatch.md")).unwrap();
    assert!(md.contains("drawn-7 seeds"), "{md}");
    assert_eq!(md.matches("| control_pinhole |").count(), 1, "{md}");
    assert!(!md.contains("| texture | texture |"), "only the case named: {md}");
}
