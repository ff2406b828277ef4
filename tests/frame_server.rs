//! The frame server behind the timeline, driven without a window on the demo
//! (320×256, 120 frames, a sync sample every 25): after the background pass a
//! seek is answered by the proxy first and then by the exact full frame; the
//! proxy store and the full-frame cache stay within their bounds; the pass
//! holds while paused and stops when the server is dropped. No timings here:
//! `cargo bench --bench frames` measures them.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::time::{Duration, Instant};

use stenoscope::app::frames::{FrameRequest, FrameServer, FrameServerParams, Resolution, Shown};

fn request(index: usize) -> FrameRequest {
    FrameRequest { index, track: None, overlay: None }
}

/// Waits for the background pass to reach the end.
fn wait_for_proxies(server: &FrameServer) {
    let t0 = Instant::now();
    while !server.background().unwrap().finished {
        assert!(t0.elapsed() < Duration::from_secs(120), "the background pass did not finish");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The answers to a seek to `index`, in order, up to and including the full frame.
fn answers(server: &mut FrameServer, index: usize) -> Vec<Shown> {
    server.request(request(index));
    let mut out = Vec::new();
    loop {
        let shown = server.next_timeout(Duration::from_secs(60)).unwrap();
        if shown.0.index != index {
            continue;
        }
        let full = shown.1.as_ref().map_or(true, |p| p.resolution == Resolution::Full);
        out.push(shown);
        if full {
            return out;
        }
    }
}

#[test]
fn a_seek_shows_the_proxy_first_then_the_exact_full_frame() {
    let (_dir, video) = common::demo_copy();
    let mut reference = stenoscope::io::open(&video).unwrap();
    let (w, h, n) = (reference.info().width, reference.info().height, reference.info().frames);
    let mut server = FrameServer::start(stenoscope::io::open(&video).unwrap());
    wait_for_proxies(&server);
    // Playing: the frames after each one shown are decoded ahead.
    server.set_playing(true);
    let stats = server.proxy_stats().unwrap();
    assert_eq!((stats.stored, stats.skipped, stats.failed), (n, 0, 0), "{stats:?}");
    // Far seeks, back and forth, mid-GOP and on sync samples; then a step back and forward.
    for index in [60, 7, 113, 25, 61, 59, 99] {
        let a = answers(&mut server, index);
        let exact = reference.frame(index).unwrap();
        let full = a.last().unwrap().1.as_ref().unwrap();
        assert_eq!(full.resolution, Resolution::Full);
        assert!(full.frame == exact, "frame {index}: the full frame must be the decoded frame");
        if index == 59 {
            // Decoded on the way to 60: cached, no proxy needed.
            assert_eq!(a.len(), 1, "frame {index} comes from the cache");
            continue;
        }
        if index == 61 && a.len() == 1 {
            continue; // decoded ahead of 60 before the seek to 7 stopped it
        }
        assert_eq!(a.len(), 2, "frame {index}: a proxy, then the full frame");
        let proxy = a[0].1.as_ref().unwrap();
        assert!(proxy.is_proxy());
        assert_eq!((proxy.width, proxy.height), (w, h), "shown at the frame's size");
        let err =
            proxy.data.iter().zip(&exact.data).map(|(&p, &e)| p.abs_diff(e) as u64).sum::<u64>()
                as f64
                / exact.data.len() as f64;
        assert!(err < 12.0, "frame {index}: the proxy looks like the frame (mean error {err})");
        assert!(proxy.frame != exact, "a proxy is not the full frame");
    }
    // Playing, the frames after the one shown are decoded ahead, and come from the cache.
    // Nothing was cached in 75..=98 so far: 80 adds itself, 77..=79 on the way and 81..=92.
    let before = server.cache_stats().frames;
    assert_eq!(answers(&mut server, 80).len(), 2);
    let t0 = Instant::now();
    while server.cache_stats().frames < before + 4 + 12 {
        assert!(t0.elapsed() < Duration::from_secs(30), "{:?}", server.cache_stats());
        std::thread::sleep(Duration::from_millis(5));
    }
    for index in 81..=92 {
        let a = answers(&mut server, index);
        assert_eq!(a.len(), 1, "frame {index} was decoded ahead");
        assert!(a[0].1.as_ref().unwrap().frame == reference.frame(index).unwrap());
    }
    assert!(!server.busy());
}

#[test]
fn the_proxy_store_keeps_to_its_byte_cap() {
    let (_dir, video) = common::demo_copy();
    let cap = 16 << 10;
    let params = FrameServerParams {
        proxy_cap_bytes: Some(cap),
        proxy_share_frames: 0,
        ..FrameServerParams::default()
    };
    let mut server = FrameServer::start_with(stenoscope::io::open(&video).unwrap(), params);
    wait_for_proxies(&server);
    let s = server.proxy_stats().unwrap();
    assert!(s.bytes <= cap, "{s:?}");
    assert_eq!(s.cap_bytes, cap);
    assert_eq!(s.stored + s.skipped + s.failed, 120, "{s:?}");
    assert!(s.min_quality_used < stenoscope::app::frames::proxy::START_QUALITY, "{s:?}");
    assert!(s.stored > 0, "{s:?}");
    assert!(s.skipped > 0, "16 KiB cannot hold 120 proxies: {s:?}");
    // The frames skipped are spread over the video, not all at its end.
    let kept: Vec<usize> = (0..120).filter(|&i| server.has_proxy(i)).collect();
    assert!(kept.first() < Some(&20) && kept.last() > Some(&100), "{kept:?}");
    // A frame without a proxy is answered by the full frame alone; one with, by both.
    let without = (0..120).find(|i| !kept.contains(i)).unwrap();
    assert_eq!(answers(&mut server, without).len(), 1, "frame {without}");
    let with = *kept.iter().find(|&&i| i.abs_diff(without) > 10).unwrap();
    assert_eq!(answers(&mut server, with).len(), 2, "frame {with}");
}

#[test]
fn the_full_frame_cache_stays_bounded() {
    let (_dir, video) = common::demo_copy();
    let frame_bytes = 320 * 256 * 3;
    for (bytes, frames, most) in [(usize::MAX, 4, 4), (3 * frame_bytes, 100, 3)] {
        let params = FrameServerParams {
            cache_bytes: bytes,
            cache_frames: frames,
            proxy_cap_bytes: None,
            proxy_share_frames: 0,
            ahead_playing: 12,
            ahead_paused: 6,
            ..FrameServerParams::default()
        };
        let mut server = FrameServer::start_with(stenoscope::io::open(&video).unwrap(), params);
        assert!(server.background().is_none() && server.proxy_stats().is_none());
        server.set_playing(true);
        for k in 0..30 {
            let a = answers(&mut server, (k * 37) % 120);
            assert!(a.last().unwrap().1.is_ok());
            let c = server.cache_stats();
            assert!(c.frames <= most && c.bytes <= most * frame_bytes, "{c:?}");
        }
        // Let the decode-ahead finish, then check again.
        std::thread::sleep(Duration::from_millis(300));
        let c = server.cache_stats();
        assert!(c.frames <= most && c.frames > 0, "{c:?}");
    }
}

#[test]
fn the_background_pass_holds_while_paused_and_stops_when_dropped() {
    let (_dir, video) = common::demo_copy();
    let server = FrameServer::start(stenoscope::io::open(&video).unwrap());
    server.pause_background(true);
    std::thread::sleep(Duration::from_millis(100));
    let held = server.background().unwrap().done;
    std::thread::sleep(Duration::from_millis(300));
    // At most the frame in hand when the pause came is finished after it.
    assert!(server.background().unwrap().done <= held + 1);
    assert!(!server.background().unwrap().finished);
    server.pause_background(false);
    wait_for_proxies(&server);
    // Dropped while running: the pass is told to stop, and the drop does not wait for it.
    let busy = FrameServer::start(stenoscope::io::open(&video).unwrap());
    let t0 = Instant::now();
    drop(busy);
    assert!(t0.elapsed() < Duration::from_secs(1));
}
