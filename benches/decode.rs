//! MP4 (H.264) decoding speed through openh264, sequential, one thread, and the
//! YUV→RGB conversion alone: ours (ffmpeg's arithmetic) against openh264's
//! `write_rgb8`. The clip is written once with our encoder under the target directory.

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

/// The colour conversion of one picture decoded by openh264 (a frame encoded
/// here, so that the planes carry openh264's own strides).
fn convert(c: &mut Criterion) {
    use openh264::decoder::Decoder;
    use openh264::formats::YUVSource;
    use stenoscope::io::h264::yuv::{Colour, Yuv420, yuv420_to_gray, yuv420_to_rgb24};
    use stenoscope::pipeline::frame::GrayPlane;
    use stenoscope::pipeline::segment;
    let mut g = c.benchmark_group("yuv_to_rgb");
    for (w, h) in [(640usize, 512usize), (1280, 1024)] {
        let mut enc = openh264::encoder::Encoder::new().unwrap_or_else(|e| panic!("{e}"));
        let mut rgb = vec![0u8; w * h * 3];
        for (i, p) in rgb.iter_mut().enumerate() {
            *p = ((i * 7) % 251) as u8;
        }
        let yuv = openh264::formats::YUVBuffer::from_rgb8_source(
            openh264::formats::RgbSliceU8::new(&rgb, (w, h)),
        );
        let bits = enc.encode(&yuv).unwrap_or_else(|e| panic!("{e}")).to_vec();
        let mut dec = Decoder::new().unwrap_or_else(|e| panic!("{e}"));
        let pic = dec
            .decode(&bits)
            .unwrap_or_else(|e| panic!("{e}"))
            .unwrap_or_else(|| panic!("no picture"));
        let (y_stride, uv_stride, _) = pic.strides();
        let planes =
            Yuv420 { y: pic.y(), u: pic.u(), v: pic.v(), y_stride, uv_stride, width: w, height: h };
        let mut out = vec![0u8; w * h * 3];
        g.throughput(Throughput::Elements((w * h) as u64));
        g.bench_with_input(BenchmarkId::new("ffmpeg_exact", format!("{w}x{h}")), &(), |b, _| {
            b.iter(|| {
                yuv420_to_rgb24(&planes, Colour::default(), &mut out)
                    .unwrap_or_else(|e| panic!("{e}"))
            })
        });
        g.bench_with_input(
            BenchmarkId::new("openh264_write_rgb8", format!("{w}x{h}")),
            &(),
            |b, _| b.iter(|| pic.write_rgb8(&mut out)),
        );
        // Step 1's plane: the gray of the exact RGB, straight from the YUV,
        // against the two passes it replaces.
        let mut gray = GrayPlane { width: w, height: h, data: vec![0u8; w * h] };
        g.bench_with_input(BenchmarkId::new("gray_fused", format!("{w}x{h}")), &(), |b, _| {
            b.iter(|| {
                yuv420_to_gray(&planes, Colour::default(), &mut gray.data)
                    .unwrap_or_else(|e| panic!("{e}"))
            })
        });
        let mut frame = RgbFrame { width: w, height: h, data: vec![0u8; w * h * 3] };
        g.bench_with_input(BenchmarkId::new("gray_via_rgb", format!("{w}x{h}")), &(), |b, _| {
            b.iter(|| {
                yuv420_to_rgb24(&planes, Colour::default(), &mut frame.data)
                    .unwrap_or_else(|e| panic!("{e}"));
                segment::gray_into(&frame, &mut gray);
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench, convert);
criterion_main!(benches);
