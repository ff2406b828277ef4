//! MP4 (H.264) decoding speed through openh264, sequential, one thread.
//! The clip is written once with our encoder under the target directory.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::path::PathBuf;

use stenoscope::io::mp4_writer::Mp4Encoder;
use stenoscope::pipeline::frame::RgbFrame;

const FRAMES: usize = 50;

fn clip(w: usize, h: usize) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target").join("bench-data");
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(format!("decode_{w}x{h}.mp4"));
    if path.exists() {
        return path;
    }
    let mut enc = Mp4Encoder::create(&path, w, h, 25.0, 28, 25).unwrap_or_else(|e| panic!("{e}"));
    for i in 0..FRAMES {
        let mut f = RgbFrame::filled(w, h, [0, 0, 0]);
        for y in 0..h {
            for x in 0..w {
                let v = (((x + 3 * i) as f64 * 0.05).sin() * ((y + i) as f64 * 0.04).cos() * 100.0
                    + 120.0) as u8;
                f.set(x, y, [v, v / 2, v / 3]);
            }
        }
        enc.push(&f).unwrap_or_else(|e| panic!("{e}"));
    }
    enc.finish().unwrap_or_else(|e| panic!("{e}"));
    path
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("mp4_decode");
    g.sample_size(10);
    for (w, h) in [(640usize, 512usize), (1280, 1024)] {
        let path = clip(w, h);
        g.throughput(Throughput::Elements(FRAMES as u64));
        g.bench_with_input(
            BenchmarkId::new("openh264_sequential", format!("{w}x{h}")),
            &path,
            |b, path| {
                b.iter(|| {
                    let mut s = stenoscope::io::open(path).unwrap_or_else(|e| panic!("{e}"));
                    for i in 0..FRAMES {
                        std::hint::black_box(s.frame(i).unwrap_or_else(|e| panic!("{e}")));
                    }
                })
            },
        );
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
