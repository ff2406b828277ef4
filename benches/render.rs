//! What a drag of the 3D view costs, at 480×360 (the app's view) on a 160×128-grid tube mesh
//! with two rings:
//! * `cold_render_view`: the old per-call path, kept here as a fresh [`Headless`] per call:
//!   instance, adapter, device, shader, pipelines, scene buffers, draw and readback;
//! * `view_change`: a built renderer with the scene uploaded; one new view: uniforms and ring
//!   bands written, one pass into its target, submit and wait for the GPU; no readback;
//! * `view_change_readback`: as `view_change` plus the copy and map back to the CPU (the
//!   report's cost per image once the context exists);
//! * `scene_upload`: a new scene (what a new analysis costs once).

use std::f32::consts::TAU;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

use stenoscope::render::offscreen::{Headless, Ring, Scene, View};

const W: u32 = 480;
const H: u32 = 360;

/// A tube of radius 1 from z = 1 to z = 6, `around`×`along` vertices, narrowing midway, with a
/// green and a blue ring.
fn scene(around: u32, along: u32) -> Scene {
    let mut scene = Scene::default();
    for j in 0..along {
        let s = j as f32 / (along - 1) as f32;
        let radius = 1.0 - 0.4 * (-((s - 0.5) / 0.15).powi(2)).exp();
        for i in 0..around {
            let t = TAU * i as f32 / around as f32;
            scene.positions.push([radius * t.cos(), radius * t.sin(), 1.0 + 5.0 * s]);
            scene.colors.push([232, 140, 150]);
        }
    }
    for j in 0..along - 1 {
        for i in 0..around {
            let a = j * around + i;
            let b = j * around + (i + 1) % around;
            scene.triangles.push([a, b, b + around]);
            scene.triangles.push([a, b + around, a + around]);
        }
    }
    let ring = |z: f32, radius: f32, color| Ring {
        points: (0..around)
            .map(|i| {
                let t = TAU * i as f32 / around as f32;
                [radius * t.cos(), radius * t.sin(), z]
            })
            .collect(),
        color,
    };
    scene.rings.push(ring(3.5, 0.6, [40, 230, 60]));
    scene.rings.push(ring(1.5, 1.0, [50, 110, 255]));
    scene
}

/// The k-th view of a drag: the yaw sweeps back and forth.
fn drag(k: u32) -> View {
    View { yaw_deg: 25.0 + (k % 40) as f32 - 20.0, ..View::default() }
}

fn bench(c: &mut Criterion) {
    let (around, along) = (160, 128);
    let scene = scene(around, along);
    let size = format!("{W}x{H}, {around}x{along} mesh");
    let mut g = c.benchmark_group("render_drag");
    g.sample_size(10);
    g.bench_function(BenchmarkId::new("cold_render_view", &size), |b| {
        b.iter(|| {
            let mut h = Headless::new().unwrap_or_else(|e| panic!("{e}"));
            std::hint::black_box(h.render(&scene, W, H, &View::default()).map(|p| p.len()))
        })
    });
    let mut headless = Headless::new().unwrap_or_else(|e| panic!("{e}"));
    headless.set_scene(&scene).unwrap_or_else(|e| panic!("{e}"));
    headless.draw(W, H, &View::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut k = 0;
    g.bench_function(BenchmarkId::new("view_change", &size), |b| {
        b.iter(|| {
            k += 1;
            headless.draw(W, H, &drag(k)).unwrap_or_else(|e| panic!("{e}"))
        })
    });
    g.bench_function(BenchmarkId::new("view_change_readback", &size), |b| {
        b.iter(|| {
            k += 1;
            let pixels = headless.render_uploaded(W, H, &drag(k));
            std::hint::black_box(pixels.map(|p| p.len()))
        })
    });
    g.bench_function(BenchmarkId::new("scene_upload", &size), |b| {
        b.iter(|| headless.set_scene(&scene).unwrap_or_else(|e| panic!("{e}")))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
