//! The frame server behind the timeline, without a window, on a 1920×1080
//! GOP-250 H.264 MP4 (a 750-frame phantom scaled up by ffmpeg/libx264, made
//! once and kept under the target directory): the background pass is timed
//! to its end, then 200 seeks to frames drawn uniformly over the file (seeded)
//! each time the first picture shown (proxy or full) and the full frame.
//!
//! `cargo bench --bench frames` prints the figures; `FRAMES_BENCH_SEEKS=n`
//! changes the number of seeks and `FRAMES_BENCH_OVERLAY=1` draws the lumen
//! overlay on the full frames, as after an analysis. `FRAMES_BENCH_STRIDES=40,150`
//! instead times 40 seeks to the full frame for each stride length (ms).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use stenoscope::app::frames::{FrameRequest, FrameServer, OverlaySpec};
use stenoscope::app::state::OverlayToggles;
use stenoscope::pipeline::fov::FovMask;
use stenoscope::pipeline::segment::SegmentParams;

const FRAMES: usize = 750;

fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target"))
}

fn run(cmd: &mut Command) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(out.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// The 1080p clip, made on first use (the phantom takes minutes to render).
fn clip() -> PathBuf {
    let dir = target_dir().join("bench-data");
    let path = dir.join("frames_1920x1080_gop250.mp4");
    if path.exists() {
        return path;
    }
    let _ = std::fs::create_dir_all(&dir);
    let phantom = dir.join("frames_phantom_640x512");
    if !phantom.join("video.mp4").exists() {
        eprintln!("rendering a {FRAMES}-frame 640x512 phantom (minutes, once)…");
        run(Command::new(env!("CARGO_BIN_EXE_stenoscope"))
            .args(["synth", "--frames", &FRAMES.to_string(), "--size", "640x512"])
            .arg(&phantom));
    }
    let tmp = dir.join("frames_1920x1080_gop250.tmp.mp4");
    run(Command::new("ffmpeg")
        .args(["-y", "-loglevel", "error", "-i"])
        .arg(phantom.join("video.mp4"))
        .args(["-vf", "scale=1920:1080", "-c:v", "libx264", "-pix_fmt", "yuv420p"])
        .args(["-g", "250", "-keyint_min", "250", "-sc_threshold", "0", "-bf", "0"])
        .arg(&tmp));
    let _ = std::fs::rename(&tmp, &path);
    path
}

/// A uniformly drawn frame other than `last` (a seek to the frame already
/// shown asks for nothing).
fn other_frame(rng: &mut u64, frames: usize, last: usize) -> usize {
    loop {
        let i = (next(rng) % frames as u64) as usize;
        if i != last {
            return i;
        }
    }
}

/// splitmix64: a seeded generator for the seek targets.
fn next(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1000.0
}

/// What the background pass spends a frame on, and the proxy's size by quality,
/// over the first `n` frames.
fn costs(path: &Path, n: usize) {
    use stenoscope::app::frames::codec::{self, Geometry};
    let mut source = stenoscope::io::open(path).unwrap_or_else(|e| panic!("{e}"));
    let g = Geometry::of(source.info().width, source.info().height);
    let t = Instant::now();
    let frames: Vec<_> =
        (0..n).map(|i| source.frame(i).unwrap_or_else(|e| panic!("{e}"))).collect();
    let decode = ms(t.elapsed()) / n as f64;
    let t = Instant::now();
    for f in &frames {
        std::hint::black_box(codec::pack(f, &g).unwrap_or_else(|e| panic!("{e}")));
    }
    let pack = ms(t.elapsed()) / n as f64;
    let mut sizes = Vec::new();
    for q in [30u8, 35, 40, 45, 50, 60] {
        let t = Instant::now();
        let bytes: usize = frames
            .iter()
            .map(|f| {
                let j = codec::encode(f, &g, q).unwrap_or_else(|e| panic!("{e}"));
                codec::split_header(&j).map_or(j.len(), |(_, d)| d.len())
            })
            .sum();
        sizes.push(format!("q{q} {} B ({:.1} ms)", bytes / n, ms(t.elapsed()) / n as f64));
    }
    let jpeg = codec::encode(&frames[0], &g, 40).unwrap_or_else(|e| panic!("{e}"));
    let t = Instant::now();
    for _ in 0..n {
        std::hint::black_box(codec::decode(&jpeg, &g, 0).unwrap_or_else(|e| panic!("{e}")));
    }
    let back = ms(t.elapsed()) / n as f64;
    let (pw, ph) = g.proxy_size();
    println!(
        "a frame, over the first {n}: sequential decode to RGB {decode:.1} ms; shrink to {pw}x{ph} \
         and pack {pack:.2} ms; proxy decode and upscale {back:.1} ms"
    );
    println!("proxy data a frame (header apart) and encode time: {}", sizes.join(", "));
}

fn bench(path: &Path, seeks: usize, overlay: bool) {
    let source = stenoscope::io::open(path).unwrap_or_else(|e| panic!("{e}"));
    let info = source.info().clone();
    let gops = source.chunk_starts().len();
    println!(
        "{}: {}x{}, {} frames, {} sync samples ({})",
        path.display(),
        info.width,
        info.height,
        info.frames,
        gops,
        info.backend
    );
    let t0 = Instant::now();
    let mut server = FrameServer::start(source);
    let progress = loop {
        let p = server.background().unwrap_or_else(|| panic!("no background pass"));
        if p.finished {
            break p;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let pass_s = t0.elapsed().as_secs_f64();
    let stats = server.proxy_stats().unwrap_or_else(|| panic!("no proxy store"));
    let per_frame = stats.bytes as f64 / info.frames as f64;
    println!(
        "background pass: {pass_s:.1} s ({:.1} ms a frame; the pass's own clock {:.1} s)",
        pass_s * 1000.0 / info.frames as f64,
        progress.seconds.unwrap_or(f64::NAN)
    );
    println!(
        "proxy store: {} bytes for {} frames ({per_frame:.0} B a frame, {} stored, {} skipped, \
         {} failed, quality {}..{}); an hour at 25 fps: {:.1} MiB",
        stats.bytes,
        info.frames,
        stats.stored,
        stats.skipped,
        stats.failed,
        stats.min_quality_used,
        stats.quality,
        per_frame * 90_000.0 / (1 << 20) as f64
    );
    let spec = overlay.then(|| OverlaySpec {
        fov: Arc::new(FovMask::full(info.width, info.height)),
        segment: SegmentParams::default(),
        toggles: OverlayToggles::default(),
        generation: 1,
    });
    let verbose = std::env::var_os("FRAMES_BENCH_VERBOSE").is_some();
    let mut rng = 13u64;
    let (mut first, mut full, mut proxies) = (Vec::new(), Vec::new(), 0usize);
    let mut index = usize::MAX;
    for _ in 0..seeks {
        index = other_frame(&mut rng, info.frames, index);
        let t = Instant::now();
        server.request(FrameRequest { index, track: None, overlay: spec.clone() });
        let mut shown_at = None;
        loop {
            let Some((req, r)) = server.next_timeout(Duration::from_secs(30)) else {
                panic!("frame {index} never arrived");
            };
            if req.index != index {
                continue;
            }
            let picture = r.unwrap_or_else(|e| panic!("{e}"));
            let at = t.elapsed();
            shown_at.get_or_insert(at);
            if picture.is_proxy() {
                proxies += 1;
            } else {
                full.push(ms(at));
                break;
            }
        }
        first.push(shown_at.map_or(f64::NAN, ms));
        if verbose {
            println!(
                "seek {index}: shown {:.1} ms, full {:.1} ms",
                first[first.len() - 1],
                full[full.len() - 1]
            );
        }
    }
    first.sort_by(f64::total_cmp);
    full.sort_by(f64::total_cmp);
    println!(
        "{seeks} seeks ({}): to a shown frame median {:.1} ms, p99 {:.1} ms, max {:.1} ms \
         ({proxies} answered by a proxy first); to the full frame median {:.1} ms, p99 {:.1} ms",
        if overlay { "full frames with the lumen overlay" } else { "no overlay" },
        percentile(&first, 0.5),
        percentile(&first, 0.99),
        percentile(&first, 1.0),
        percentile(&full, 0.5),
        percentile(&full, 0.99),
    );
    // Scrubbing: the next seek as soon as a picture shows, the full frame still decoding.
    let mut scrub = Vec::new();
    for _ in 0..seeks {
        index = other_frame(&mut rng, info.frames, index);
        let t = Instant::now();
        server.request(FrameRequest { index, track: None, overlay: spec.clone() });
        loop {
            let Some((req, r)) = server.next_timeout(Duration::from_secs(30)) else {
                panic!("frame {index} never arrived");
            };
            if req.index == index {
                r.unwrap_or_else(|e| panic!("{e}"));
                scrub.push(ms(t.elapsed()));
                break;
            }
        }
    }
    scrub.sort_by(f64::total_cmp);
    println!(
        "{seeks} seeks while scrubbing (each as soon as the last shows): to a shown frame median \
         {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        percentile(&scrub, 0.5),
        percentile(&scrub, 0.99),
        percentile(&scrub, 1.0),
    );
    let cache = server.cache_stats();
    println!("full-frame cache after the seeks: {} frames, {} bytes", cache.frames, cache.bytes);
}

/// Time to the full frame alone (no proxies) for each stride length, on the
/// same seeks: what the stride's RGB conversions cost.
fn strides(path: &Path, seeks: usize, strides_ms: &[f64]) {
    use stenoscope::app::frames::FrameServerParams;
    for &stride_ms in strides_ms {
        let source = stenoscope::io::open(path).unwrap_or_else(|e| panic!("{e}"));
        let frames = source.info().frames as u64;
        let params = FrameServerParams {
            proxy_cap_bytes: None,
            ahead_paused: 0,
            stride_ms,
            ..FrameServerParams::default()
        };
        let mut server = FrameServer::start_with(source, params);
        let mut rng = 7u64;
        let mut full = Vec::new();
        for _ in 0..seeks {
            let index = (next(&mut rng) % frames) as usize;
            let t = Instant::now();
            server.request(FrameRequest { index, track: None, overlay: None });
            while let Some((req, r)) = server.next_timeout(Duration::from_secs(30)) {
                if req.index == index && r.is_ok_and(|p| !p.is_proxy()) {
                    full.push(ms(t.elapsed()));
                    break;
                }
            }
        }
        full.sort_by(f64::total_cmp);
        println!(
            "strides of {stride_ms} ms, {} seeks, no proxies: to the full frame median {:.1} ms",
            full.len(),
            percentile(&full, 0.5)
        );
    }
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument other than "frames" skips this bench.
    if std::env::args().skip(1).any(|a| !a.starts_with('-') && !"frames".contains(a.as_str())) {
        return;
    }
    let seeks =
        std::env::var("FRAMES_BENCH_SEEKS").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    let overlay = std::env::var_os("FRAMES_BENCH_OVERLAY").is_some_and(|v| v == "1");
    let path = clip();
    costs(&path, 50);
    if let Ok(list) = std::env::var("FRAMES_BENCH_STRIDES") {
        let list: Vec<f64> = list.split(',').filter_map(|v| v.trim().parse().ok()).collect();
        strides(&path, 40, &list);
        return;
    }
    bench(&path, seeks, overlay);
}
