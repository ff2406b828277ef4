//! Keyframe → PSA/PSD at 640×512: depth (photometric with the cosine solved, the
//! closed form for comparison, or the test ONNX model
//! through tract), 3D model, area profile and sections, on a rendered phantom
//! frame. The phantom is rendered once, outside the measurement.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

use stenoscope::io::onnx_depth::OnnxDepth;
use stenoscope::pipeline::cloud::Cloud;
use stenoscope::pipeline::depth::{DepthEstimator, Photometric};
use stenoscope::pipeline::fov::FovMask;
use stenoscope::pipeline::segment::{self, SegmentParams};
use stenoscope::pipeline::stenosis::{self, DarkRegion, MeasureParams};
use stenoscope::synth::{Phantom, SynthParams, render};
use stenoscope::workflow::measure::{self, FrameAnalysis, MeasureContext, MeasureTimings};
use stenoscope::workflow::uncertainty;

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
    let perturbed = uncertainty::perturbations(ph.optics.light, edge);
    let mut g = c.benchmark_group("measure_light_sensitivity");
    g.sample_size(10);
    g.bench_function(BenchmarkId::new(format!("{}_readings", perturbed.len()), "640x512"), |b| {
        b.iter(|| {
            std::hint::black_box(
                uncertainty::photometric_readings(
                    &fa,
                    40,
                    path,
                    &ctx,
                    &perturbed,
                    &Default::default(),
                )
                .unwrap_or_else(|e| panic!("{e}")),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
