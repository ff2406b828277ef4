//! Step 2 accuracy on phantoms with known ground truth: PSA within 5 points on
//! every case at the auto keyframe and at a manual one, and the depth's relative
//! error between 5 and 40 mm.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::sync::atomic::AtomicBool;

use stenoscope::io::{self, calib, npy};
use stenoscope::pipeline::depth::{DepthEstimator, DepthMap, Photometric};
use stenoscope::pipeline::fov::{FovMask, FovSpec};
use stenoscope::pipeline::segment::SegmentParams;
use stenoscope::pipeline::stenosis::MeasureParams;
use stenoscope::synth::{Phantom, render};
use stenoscope::workflow::keyframe;
use stenoscope::workflow::measure::{self, MeasureContext};

struct Case {
    name: &'static str,
    psa_gt: f64,
    auto: Option<f64>,
    manual: Option<f64>,
    /// With the phantom's exact depth, at the manual and at the auto keyframe.
    exact_manual: Option<f64>,
    exact_auto: Option<f64>,
}

type Frame = stenoscope::pipeline::frame::RgbFrame;
type Cam = stenoscope::pipeline::camera::Camera;
type DepthResult = Result<DepthMap, stenoscope::pipeline::depth::DepthError>;

/// A depth estimator made of a closure, which cannot fork (so a band over it
/// runs on one thread).
struct Using<F>(F);
impl<F: FnMut(&Frame, &Cam, &FovMask) -> DepthResult + Send> DepthEstimator for Using<F> {
    fn name(&self) -> String {
        "test closure".into()
    }
    fn estimate(&mut self, frame: &Frame, camera: &Cam, fov: &FovMask) -> DepthResult {
        (self.0)(frame, camera, fov)
    }
}

/// A depth "estimator" that returns the phantom's rendered depth (to isolate the geometry).
fn exact(depth: DepthMap) -> impl DepthEstimator {
    Using(move |_: &Frame, _: &Cam, _: &FovMask| Ok(depth.clone()))
}

/// The phantom's exact z-depth at frame `k`, rendered again from its plan.
fn exact_depth(ph: &Phantom, k: usize) -> DepthMap {
    let r = ph.render(k, &render::rays(&ph.camera));
    let z = r.depth.into_iter().map(|v| if v.is_finite() { v } else { f32::NAN }).collect();
    DepthMap { width: ph.camera.width, height: ph.camera.height, z }
}

fn run_cases() -> Vec<Case> {
    let mut out = Vec::new();
    for (name, params) in common::cases() {
        let dir = common::phantom(name, &params);
        let gt = common::gt(&dir);
        let cal = calib::load(&dir.join("calib.json")).unwrap();
        let fov_spec =
            cal.fov_circle.map_or(FovSpec::Auto, |[cx, cy, r]| FovSpec::Circle { cx, cy, r });
        let s1 = common::keyframe_pass(&dir.join("video.mp4"), fov_spec);
        let mut src = io::open(&dir.join("video.mp4")).unwrap();
        let (a, _) = common::interval(&gt);
        let mp = MeasureParams::default();
        let seg = SegmentParams::default();
        let mut photo = Photometric::new(cal.light);
        let ctx = MeasureContext { camera: &cal.camera, fov: &s1.fov, segment: &seg, measure: &mp };
        let mut at = |k: usize, est: &mut dyn DepthEstimator| {
            measure::measure_frame(src.as_mut(), k, &ctx, est)
                .unwrap()
                .measurement
                .ok()
                .map(|m| m.psa)
        };
        let k = s1.keyframe.unwrap_or_else(|| panic!("{name}: no auto keyframe"));
        let auto = at(k, &mut photo);
        let manual = at(a, &mut photo);
        let ph = Phantom::plan(&params).unwrap();
        let exact_manual = at(a, &mut exact(exact_depth(&ph, a)));
        let exact_auto = at(k, &mut exact(exact_depth(&ph, k)));
        out.push(Case {
            name,
            psa_gt: gt["psa"].as_f64().unwrap(),
            auto,
            manual,
            exact_manual,
            exact_auto,
        });
    }
    out
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.2}"))
}

/// The table, and the MAE at the auto and at the manual keyframe.
fn report(cases: &[Case]) -> (String, f64, f64) {
    let mut report = String::new();
    let (mut sum_auto, mut sum_manual, mut n) = (0.0, 0.0, 0.0);
    for c in cases {
        report += &format!(
            "{:<10} GT {:6.2}  auto {:>7}  manual {:>7}  exact depth: auto {:>7} manual {:>7}\n",
            c.name,
            c.psa_gt,
            fmt(c.auto),
            fmt(c.manual),
            fmt(c.exact_auto),
            fmt(c.exact_manual),
        );
        if let (Some(a), Some(m)) = (c.auto, c.manual) {
            sum_auto += (a - c.psa_gt).abs();
            sum_manual += (m - c.psa_gt).abs();
            n += 1.0;
        }
    }
    let (mae_auto, mae_manual) = (sum_auto / n, sum_manual / n);
    report += &format!("MAE auto {mae_auto:.2}, manual {mae_manual:.2}\n");
    (report, mae_auto, mae_manual)
}

/// The target: |PSA − GT| ≤ 5 on every case at the auto and a manual
/// keyframe (the first frame of the ground-truth interval) with the default
/// depth; and the same for the geometry alone, with the phantom's exact depth.
#[test]
fn psa_within_five_points_on_every_phantom() {
    let cases = run_cases();
    let (report, _, _) = report(&cases);
    eprintln!("{report}");
    for c in &cases {
        for (what, v) in [
            ("auto", c.auto),
            ("manual", c.manual),
            ("exact-depth auto", c.exact_auto),
            ("exact-depth manual", c.exact_manual),
        ] {
            let v =
                v.unwrap_or_else(|| panic!("{}: {what} keyframe not measurable\n{report}", c.name));
            assert!(
                (v - c.psa_gt).abs() <= 5.0,
                "{}: {what} PSA {v:.2} vs GT {:.2}\n{report}",
                c.name,
                c.psa_gt
            );
        }
    }
}

/// The aim: an MAE of at most 3 points at both keyframes (the paper: 4.84 at its
/// keyframes, 1.21 at manual ones, on real data).
#[test]
fn psa_mae_is_at_most_three_points() {
    let cases = run_cases();
    let (report, mae_auto, mae_manual) = report(&cases);
    eprintln!("{report}");
    assert!(mae_auto <= 3.0, "auto-keyframe MAE {mae_auto:.2}\n{report}");
    assert!(mae_manual <= 3.0, "manual-keyframe MAE {mae_manual:.2}\n{report}");
}

/// Median relative error of a depth map against the truth between 5 and 40 mm,
/// after aligning the scale by the median ratio; also per 5 mm bin.
fn relative_error(est: &DepthMap, truth: &[f32]) -> (f64, Vec<(f64, f64, usize)>) {
    let pairs: Vec<(f64, f64)> = est
        .z
        .iter()
        .zip(truth)
        .filter(|(e, t)| e.is_finite() && t.is_finite() && (5.0..=40.0).contains(&f64::from(**t)))
        .map(|(e, t)| (f64::from(*e), f64::from(*t)))
        .collect();
    let mut ratios: Vec<f64> = pairs.iter().map(|(e, t)| t / e).collect();
    ratios.sort_by(f64::total_cmp);
    let s = ratios[ratios.len() / 2];
    let mut errs: Vec<f64> = pairs.iter().map(|(e, t)| (e * s - t).abs() / t).collect();
    let mut bins = Vec::new();
    for b in 0..7 {
        let (lo, hi) = (5.0 + 5.0 * b as f64, 10.0 + 5.0 * b as f64);
        let mut v: Vec<f64> = pairs
            .iter()
            .filter(|(_, t)| *t >= lo && *t < hi)
            .map(|(e, t)| (e * s - t).abs() / t)
            .collect();
        v.sort_by(f64::total_cmp);
        if !v.is_empty() {
            bins.push((lo, v[v.len() / 2], v.len()));
        }
    }
    errs.sort_by(f64::total_cmp);
    (errs[errs.len() / 2], bins)
}

/// The default depth's median relative error between 5 and 40 mm stays under
/// 0.08 on every depth frame of every phantom, and on average is under 0.6 of
/// the closed form's (cos θ = 1).
#[test]
fn photometric_depth_relative_error_between_5_and_40_mm() {
    let (mut worst, mut sum, mut sum_naive, mut n): (f64, f64, f64, f64) = (0.0, 0.0, 0.0, 0.0);
    let mut lines = String::new();
    for (name, params) in common::cases() {
        let dir = common::phantom(name, &params);
        let gt = common::gt(&dir);
        let cal = calib::load(&dir.join("calib.json")).unwrap();
        let mut src = io::open(&dir.join("video.mp4")).unwrap();
        let fov = keyframe::field_of_view(src.as_mut(), &FovSpec::Auto, 0).unwrap();
        for f in gt["depth_frames"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize)
        {
            let (_, _, truth) = npy::read_f32(&dir.join(format!("depth/{f:06}.npy"))).unwrap();
            let frame = src.frame(f).unwrap();
            let est = Photometric::new(cal.light).estimate(&frame, &cal.camera, &fov).unwrap();
            let naive =
                Photometric::closed_form(cal.light).estimate(&frame, &cal.camera, &fov).unwrap();
            let (e, bins) = relative_error(&est, &truth);
            let (en, _) = relative_error(&naive, &truth);
            worst = worst.max(e);
            sum += e;
            sum_naive += en;
            n += 1.0;
            lines += &format!(
                "{name} frame {f}: median rel. error {e:.3} (closed form {en:.3}); by depth {bins:.3?}\n"
            );
        }
    }
    let (mean, mean_naive) = (sum / n, sum_naive / n);
    lines += &format!("mean {mean:.3}, closed form {mean_naive:.3}\n");
    eprintln!("{lines}");
    assert!(worst < 0.08, "worst median relative depth error {worst:.3}\n{lines}");
    assert!(mean < 0.6 * mean_naive, "no better than the closed form\n{lines}");
}

/// The keyframe and its band in one pass, spread over threads (an estimator
/// each), give exactly what one thread gives and what measuring each frame on
/// its own gives, and report progress up to the number of frames; so do the
/// keyframe's readings with other estimators, and the band's median frame
/// measured in full after the band.
#[test]
fn band_over_threads_matches_one_thread() {
    let (name, params) = common::cases().remove(0);
    let dir = common::phantom(name, &params);
    let cal = calib::load(&dir.join("calib.json")).unwrap();
    let mut src = io::open(&dir.join("video.mp4")).unwrap();
    let fov = keyframe::field_of_view(src.as_mut(), &FovSpec::Auto, 0).unwrap();
    let (seg, mp) = (SegmentParams::default(), MeasureParams::default());
    let last = std::sync::atomic::AtomicUsize::new(0);
    let progress = |d: usize, _: usize| last.store(d, std::sync::atomic::Ordering::Relaxed);
    let ctx = MeasureContext { camera: &cal.camera, fov: &fov, segment: &seg, measure: &mp };
    let no = AtomicBool::new(false);
    // Frame 38 is not a sync sample, so the pass decodes from the sync sample
    // inside the band first.
    let starts = src.chunk_starts();
    assert!(!starts.contains(&38) && starts.iter().any(|s| (39..=50).contains(s)), "{starts:?}");
    let mut photo = Photometric::new(cal.light);
    let around = |before| measure::Around { keyframe: 50, before, step: 1, again: Vec::new() };
    let threaded =
        measure::measure_around(src.as_mut(), around(12), &ctx, &mut photo, &progress, &no)
            .unwrap();
    assert_eq!(last.load(std::sync::atomic::Ordering::Relaxed), 13);
    let band = threaded.band.unwrap();
    assert_eq!((band.frames, band.measured), ([38, 50], 13));
    let mut photo = Photometric::new(cal.light);
    let mut one_thread = Using(move |f: &Frame, c: &Cam, v: &FovMask| photo.estimate(f, c, v));
    let single =
        measure::measure_around(src.as_mut(), around(12), &ctx, &mut one_thread, &|_, _| {}, &no)
            .unwrap();
    let single_band = single.band.unwrap();
    assert_eq!((band.psa, band.psd), (single_band.psa, single_band.psd));
    // Each frame measured on its own, the keyframe as `measure_frame` gives it.
    let mut photo = Photometric::new(cal.light);
    let mut readings: Vec<(usize, f64, f64)> = (38..=50)
        .map(|f| {
            let m = measure::measure_frame(src.as_mut(), f, &ctx, &mut photo).unwrap();
            m.measurement.map(|m| (f, m.psa, m.psd)).unwrap()
        })
        .collect();
    let key = threaded.keyframe.measurement.unwrap();
    assert_eq!((50, key.psa, key.psd), readings[12]);
    // Every second frame, counted back from the keyframe: 50, 48, …, 38.
    let what = measure::Around { keyframe: 50, before: 12, step: 2, again: Vec::new() };
    let strided = measure::measure_around(src.as_mut(), what, &ctx, &mut photo, &progress, &no)
        .unwrap()
        .band
        .unwrap();
    let mut even: Vec<f64> = readings.iter().filter(|r| r.0 % 2 == 0).map(|r| r.1).collect();
    even.sort_by(f64::total_cmp);
    assert_eq!((strided.measured, strided.frames), (7, [38, 50]));
    assert_eq!(strided.psa, [even[0], even[3], even[6]]);
    readings.sort_by(|x, y| x.1.total_cmp(&y.1));
    assert!(readings.iter().all(|r| r.1 > 0.0), "a stenosis at every frame: {readings:?}");
    assert_eq!(
        ([band.psa[0], band.psa[1], band.psa[2]], band.median_frame),
        ([readings[0].1, readings[6].1, readings[12].1], readings[6].0)
    );
    // Without a band, the keyframe alone; measured again with other
    // estimators, what each gives on its own.
    let again = vec![
        Box::new(Photometric::new(cal.light)) as Box<dyn DepthEstimator>,
        Box::new(Photometric::closed_form(cal.light)),
    ];
    let alone = measure::Around { keyframe: 50, before: 0, step: 1, again };
    let alone =
        measure::measure_around(src.as_mut(), alone, &ctx, &mut photo, &|_, _| {}, &no).unwrap();
    assert!(alone.band.is_none());
    assert_eq!(alone.keyframe.measurement.map(|m| m.psa).ok(), Some(key.psa));
    let mut closed_form = Photometric::closed_form(cal.light);
    let closed = measure::measure_frame(src.as_mut(), 50, &ctx, &mut closed_form).unwrap();
    let again: Vec<f64> = alone.again.into_iter().map(|m| m.unwrap().psa).collect();
    assert_eq!(again, [key.psa, closed.measurement.unwrap().psa]);
    // The band, then its median frame in full with the other estimators;
    // progress counts both passes.
    let again = vec![Box::new(Photometric::closed_form(cal.light)) as Box<dyn DepthEstimator>];
    let what = measure::Around { keyframe: 50, before: 12, step: 1, again };
    let at =
        measure::measure_at_median(src.as_mut(), what, &ctx, &mut photo, &progress, &no).unwrap();
    assert_eq!(last.load(std::sync::atomic::Ordering::Relaxed), 13 + 1 + 1);
    let m = band.median_frame;
    assert_eq!(at.band.map(|b| (b.psa, b.median_frame)), Some((band.psa, m)));
    assert_eq!(at.keyframe.measurement.map(|x| x.psa).ok(), Some(band.psa[1]));
    let closed = measure::measure_frame(src.as_mut(), m, &ctx, &mut closed_form).unwrap();
    let again: Vec<f64> = at.again.into_iter().map(|x| x.unwrap().psa).collect();
    assert_eq!(again, [closed.measurement.unwrap().psa]);
}

/// A 640×512 frame's shape from shading runs on 2×2 blocks (the default
/// grid of 320 cells across): on phantoms rendered at that size, a stenosis
/// and a healthy airway, PSA stays within a point of solving on every pixel
/// and within two of the truth, and the depth's relative error between 5 and
/// 40 mm within half a point of the full solve's.
#[test]
fn blocks_of_a_large_frame_measure_as_its_pixels_do() {
    use stenoscope::pipeline::cloud::Cloud;
    use stenoscope::pipeline::segment;
    use stenoscope::pipeline::stenosis::{self, DarkRegion};
    use stenoscope::synth::SynthParams;
    let healthy = SynthParams { stenosis: None, seed: 8, ..SynthParams::default() };
    for params in [SynthParams::default(), healthy] {
        let params = SynthParams { width: 640, height: 512, frames: 120, ..params };
        let ph = Phantom::plan(&params).unwrap();
        let fov = FovMask::full(640, 512);
        let r = ph.render(50, &render::rays(&ph.camera));
        let lumen = segment::lumen(&r.frame, &fov, &SegmentParams::default()).unwrap();
        let truth: Vec<f32> =
            r.depth.iter().map(|v| if v.is_finite() { *v } else { f32::NAN }).collect();
        let measured = |solve_width: usize| {
            let mut est = Photometric::new(ph.optics.light);
            est.solve_width = solve_width;
            let d = est.estimate(&r.frame, &ph.camera, &fov).unwrap();
            let cloud = Cloud::from_depth(&d, &ph.camera);
            let dark = DarkRegion { runs: lumen.lumen_runs.clone() };
            let m = stenosis::measure(&cloud, &dark, &ph.camera, &MeasureParams::default());
            (m.unwrap().psa, relative_error(&d, &truth).0)
        };
        let (blocks, pixels) = (measured(320), measured(usize::MAX));
        let what = format!(
            "{:?}: blocks {blocks:?}, pixels {pixels:?}, truth {}",
            params.stenosis,
            ph.psa()
        );
        assert!((blocks.0 - pixels.0).abs() <= 1.0 && (blocks.0 - ph.psa()).abs() <= 2.0, "{what}");
        assert!((blocks.1 - pixels.1).abs() <= 0.005, "{what}");
    }
}
