//! Step 1 per frame: grayscale, FOV stretch, threshold, labelling, qualifying
//! and one tracker update, at 640×512 and 1280×1024; and the field of view's
//! detection from the nine frames a procedure gives it.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;

use stenoscope::pipeline::fov::{self, FovMask};
use stenoscope::pipeline::frame::{GrayPlane, RgbFrame};
use stenoscope::pipeline::segment::{SegmentParams, gray_into, lumen_gray};
use stenoscope::pipeline::track::{KeyframeSelector, TrackParams};

/// A bronchoscopy-like frame: mucosa texture, a dark lumen off-centre and a vignette.
fn frame(w: usize, h: usize) -> RgbFrame {
    let mut f = RgbFrame::filled(w, h, [0, 0, 0]);
    let (cx, cy) = (w as f64 * 0.55, h as f64 * 0.45);
    for y in 0..h {
        for x in 0..w {
            let (xf, yf) = (x as f64, y as f64);
            let r = (xf - cx).hypot(yf - cy) / (w as f64 * 0.12);
            let lit = (1.0 - (-r * r).exp())
                * (1.0 - 0.4 * ((xf - w as f64 / 2.0).hypot(yf - h as f64 / 2.0) / w as f64));
            let tex = 0.85 + 0.15 * ((xf * 0.05).sin() * (yf * 0.07).cos());
            let v = (230.0 * lit * tex) as u8;
            f.set(x, y, [v, (f64::from(v) * 0.55) as u8, (f64::from(v) * 0.45) as u8]);
        }
    }
    f
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("keyframe_per_frame");
    for (w, h) in [(640usize, 512usize), (1280, 1024)] {
        let f = frame(w, h);
        let fov = FovMask::full(w, h);
        let params = SegmentParams::default();
        let mut gray = GrayPlane { width: 0, height: 0, data: Vec::with_capacity(w * h) };
        let mut sel = KeyframeSelector::new(TrackParams::default());
        let mut i = 0usize;
        let mut gray2 = GrayPlane { width: 0, height: 0, data: Vec::with_capacity(w * h) };
        g.bench_with_input(BenchmarkId::new("gray", format!("{w}x{h}")), &f, |b, f| {
            b.iter(|| gray_into(black_box(f), &mut gray2))
        });
        g.bench_with_input(
            BenchmarkId::new("lumen_on_gray", format!("{w}x{h}")),
            &gray2,
            |b, g| {
                b.iter(|| black_box(lumen_gray(black_box(g), &fov, &params).unwrap_or_default()))
            },
        );
        g.bench_with_input(BenchmarkId::new("segment_track", format!("{w}x{h}")), &f, |b, f| {
            b.iter(|| {
                gray_into(black_box(f), &mut gray);
                let s = lumen_gray(&gray, &fov, &params).unwrap_or_default();
                i += 1;
                black_box(sel.push(i, &s.detections))
            })
        });
    }
    g.finish();
}

/// Nine frames of a circular view in a black border with a caption, the lumen moving.
fn bordered(w: usize, h: usize) -> Vec<GrayPlane> {
    let base = frame(w, h);
    (0..9)
        .map(|k| {
            let mut g = GrayPlane::default();
            gray_into(&base, &mut g);
            let r = 0.45 * h as f64;
            for y in 0..h {
                for x in 0..w {
                    let d = (x as f64 - w as f64 / 2.0).hypot(y as f64 - h as f64 / 2.0);
                    let caption = y > 8 && y < 20 && x < 90 && (x + k) % 7 < 3;
                    if d > r {
                        g.data[y * w + x] = if caption { 230 } else { ((x * 7 + y) % 5) as u8 };
                    }
                }
            }
            g
        })
        .collect()
}

fn bench_fov(c: &mut Criterion) {
    let mut g = c.benchmark_group("fov_detect");
    for (w, h) in [(640usize, 512usize), (1280, 1024)] {
        let frames = bordered(w, h);
        g.bench_with_input(BenchmarkId::new("nine_frames", format!("{w}x{h}")), &frames, |b, f| {
            b.iter(|| black_box(fov::detect(black_box(f)).map(|m| m.area_px()).unwrap_or(0)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench, bench_fov);
criterion_main!(benches);
