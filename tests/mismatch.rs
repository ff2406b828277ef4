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

/// The suite's phantoms, rendered once into the fixture cache.
fn built(seeds: SeedSet) -> Vec<(SuiteCase, PathBuf)> {
    sm::suite(seeds)
        .into_iter()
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
