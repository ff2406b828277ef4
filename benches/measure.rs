//! Keyframe → PSA/PSD at 640×512: depth (photometric with the cosine solved, the
//! closed form for comparison, or the test ONNX model
//! through tract), 3D model, area profile and sections, on a rendered phantom
//! frame. The phantom is rendered once, outside the measurement.
//!
//! Then, on a 120-frame 640×512 phantom video (rendered once under the target
//! directory), what `analyze` runs after step 1, decoding from the file: the
//! keyframe alone, the keyframe with its repeatability band (every second of
//! the 20 frames before it) in one pass (the band's cost is the difference), and the keyframe
//! → PSA with its interval (the band, then its median frame with the light
//! readings, as `analyze` measures an automatic keyframe), and the light's
//! self-calibration over the frames up to the keyframe before it.

use std::sync::atomic::AtomicBool;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

use stenoscope::io::onnx_depth::OnnxDepth;
use stenoscope::io::{self, FrameSource, calib};
use stenoscope::pipeline::cloud::Cloud;
use stenoscope::pipeline::depth::{DepthEstimator, Photometric};
use stenoscope::pipeline::fov::FovMask;
use stenoscope::pipeline::light::LightRange;
use stenoscope::pipeline::segment::{self, SegmentParams};
use stenoscope::pipeline::stenosis::{self, DarkRegion, MeasureParams};
use stenoscope::synth::{Phantom, SynthParams, render};
use stenoscope::workflow::measure::{self, FrameAnalysis, MeasureContext, MeasureTimings};
use stenoscope::workflow::{analyze, uncertainty};

fn bench(c: &mut Criterion) {
    let params = SynthParams { width: 640, height: 512, frames: 120, ..SynthParams::default() };
    let ph = Phantom::plan(&params).unwrap_or_else(|e| panic!("{e}"));
    let rays = render::rays(&ph.camera);
    let frame = ph.render(40, &rays).frame;
    let fov = FovMask::full(640, 512);
    let seg = SegmentParams::default();
    let mp = MeasureParams::default();
    let model =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/shorthand_depth.onnx");
    let mut estimators: Vec<(&str, Box<dyn DepthEstimator>)> = vec![
        ("photometric", Box::new(Photometric::new(ph.optics.light))),
        ("photometric_closed_form", Box::new(Photometric::closed_form(ph.optics.light))),
    ];
    match OnnxDepth::load(&model) {
        Ok(m) => estimators.push(("onnx_test_model", Box::new(m))),
        Err(e) => eprintln!("skipping the ONNX bench: {e}"),
    }
    let mut g = c.benchmark_group("measure_keyframe_to_psa");
    g.sample_size(10);
    for (name, est) in estimators.iter_mut() {
        g.bench_function(BenchmarkId::new(*name, "640x512"), |b| {
            b.iter(|| {
                let s = segment::lumen(&frame, &fov, &seg).unwrap_or_default();
                let d = est.estimate(&frame, &ph.camera, &fov).unwrap_or_else(|e| panic!("{e}"));
                let cloud = Cloud::from_depth(&d, &ph.camera);
                std::hint::black_box(
                    stenosis::measure(&cloud, &DarkRegion { runs: s.lumen_runs }, &ph.camera, &mp)
                        .ok(),
                )
            })
        });
    }
    g.finish();
    sensitivity(c, &ph, frame, &fov);
    band_and_interval(c);
}

/// The 640×512 phantom procedure, rendered on first use (about a minute).
fn phantom_video() -> std::path::PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR").map_or_else(
        || std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target"),
        std::path::PathBuf::from,
    );
    let dir = target.join("bench-data/measure_phantom_640x512");
    if !dir.join("video.mp4").exists() {
        eprintln!("rendering a 120-frame 640x512 phantom (a minute, once)…");
        let tmp = dir.with_extension("tmp");
        let _ = std::fs::remove_dir_all(&tmp);
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_stenoscope"))
            .args(["synth", "--frames", "120", "--size", "640x512"])
            .arg(&tmp)
            .output()
            .unwrap_or_else(|e| panic!("synth: {e}"));
        assert!(out.status.success(), "synth: {}", String::from_utf8_lossy(&out.stderr));
        std::fs::rename(&tmp, &dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    }
    dir
}

fn band_and_interval(c: &mut Criterion) {
    let dir = phantom_video();
    let video = dir.join("video.mp4");
    let cal = calib::load(&dir.join("calib.json")).unwrap_or_else(|e| panic!("{e}"));
    let mut src = io::open(&video).unwrap_or_else(|e| panic!("{e}"));
    let fov = FovMask::full(640, 512);
    let (seg, mp) = (SegmentParams::default(), MeasureParams::default());
    let ctx = MeasureContext { camera: &cal.camera, fov: &fov, segment: &seg, measure: &mp };
    let (k, no) = (50, AtomicBool::new(false));
    let mut est = Photometric::new(cal.light);
    let perturbed = uncertainty::perturbations(
        cal.light,
        &LightRange::UNCALIBRATED,
        uncertainty::edge_half_angle(&cal.camera, &fov),
    );
    let mut g = c.benchmark_group("measure_band");
    g.sample_size(10);
    let around = |src: &mut dyn FrameSource, est: &mut Photometric, before, readings: bool| {
        let again =
            if readings { uncertainty::estimators(&perturbed, &cal.camera) } else { Vec::new() };
        let what = measure::Around { keyframe: k, before, step: analyze::BAND_STEP, again };
        let measure = if readings { measure::measure_at_median } else { measure::measure_around };
        measure(src, what, &ctx, est, &|_, _| {}, &no).unwrap_or_else(|e| panic!("{e}"))
    };
    g.bench_function(BenchmarkId::new("keyframe_alone", "640x512"), |b| {
        b.iter(|| around(src.as_mut(), &mut est, 0, false))
    });
    g.bench_function(BenchmarkId::new("keyframe_and_band_20_before", "640x512"), |b| {
        b.iter(|| around(src.as_mut(), &mut est, analyze::BAND_FRAMES, false))
    });
    // The light's self-calibration that `analyze` runs before its pass: the
    // frames from the tracking start (0) to the keyframe, decoded again.
    g.bench_function(BenchmarkId::new("light_self_calibration", "640x512"), |b| {
        let seen = analyze::Seen { camera: &cal.camera, fov: &fov, segment: &seg };
        b.iter(|| analyze::self_calibrate(src.as_mut(), &seen, &cal, 0..=k, &no))
    });
    g.bench_function(BenchmarkId::new("keyframe_to_psa_with_interval", "640x512"), |b| {
        b.iter(|| {
            let measured = around(src.as_mut(), &mut est, analyze::BAND_FRAMES, true);
            let readings =
                uncertainty::readings(&perturbed, measured.again, &Default::default(), &mp);
            let m = measured.keyframe.measurement.as_ref().ok()?;
            Some(uncertainty::Interval::new(m.psa, m.psd, measured.band.as_ref(), readings))
        })
    });
    g.finish();
}

/// The interval's light readings: the keyframe measured again with each light
/// model at the ends of its plausible range (the frame decoded and segmented once).
fn sensitivity(
    c: &mut Criterion,
    ph: &Phantom,
    frame: stenoscope::pipeline::frame::RgbFrame,
    fov: &FovMask,
) {
    let (seg, mp) = (SegmentParams::default(), MeasureParams::default());
    let ctx = MeasureContext { camera: &ph.camera, fov, segment: &seg, measure: &mp };
    let s = segment::lumen(&frame, fov, &seg).unwrap_or_default();
    let mut t = MeasureTimings::default();
    let path = std::path::Path::new("phantom");
    let mut est = Photometric::new(ph.optics.light);
    let (depth, cloud, measurement) =
        measure::measure_segmented(&frame, &s, 40, path, &ctx, &mut est, &mut t)
            .unwrap_or_else(|e| panic!("{e}"));
    let fa = FrameAnalysis { frame, segmentation: s, depth, cloud, measurement, timings: t };
    let edge = uncertainty::edge_half_angle(&ph.camera, fov);
    let perturbed = uncertainty::perturbations(ph.optics.light, &LightRange::UNCALIBRATED, edge);
    let mut g = c.benchmark_group("measure_light_sensitivity");
    g.sample_size(10);
    // One reading after another, on one core: the cost of a reading.
    g.bench_function(
        BenchmarkId::new(format!("{}_readings_one_core", perturbed.len()), "640x512"),
        |b| {
            b.iter(|| {
                for mut e in uncertainty::estimators(&perturbed, &ph.camera) {
                    let mut t = MeasureTimings::default();
                    let (_, _, m) = measure::measure_segmented(
                        &fa.frame,
                        &fa.segmentation,
                        40,
                        path,
                        &ctx,
                        e.as_mut(),
                        &mut t,
                    )
                    .unwrap_or_else(|e| panic!("{e}"));
                    std::hint::black_box(m.ok());
                }
            })
        },
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
