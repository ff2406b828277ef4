//! The segmenting pass over a video's frames: decoders over the GOPs (each a
//! chunk decoded from its sync sample), step 1 on their frames, and the
//! results handed on in frame order.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

use super::{KeyframeError, KeyframeOptions, KeyframeParams, Pixels, Segmented, detect};
use crate::io::{FrameSource, SourceError};
use crate::pipeline::fov::FovMask;
use crate::pipeline::frame::RgbFrame;
use crate::pipeline::segment;

/// A worker's answer for frame `.0`: its detections, or `None` when it could not be decoded.
type WorkerMsg = Result<(usize, Option<Segmented>), KeyframeError>;

/// What a decoder hands the segmenters.
enum Decoded {
    Frame(usize, Pixels),
    /// Lost to a damaged packet.
    Lost(usize),
    Failed(KeyframeError),
}

/// What a segmenting pass runs with, besides its source and first frame.
#[derive(Clone, Copy)]
pub(super) struct Pass<'a> {
    pub(super) params: &'a KeyframeParams,
    pub(super) opts: &'a KeyframeOptions,
    pub(super) fov: &'a FovMask,
    pub(super) progress: &'a (dyn Fn(usize, usize) + Sync),
    pub(super) cancel: &'a AtomicBool,
}

/// How many of `chunks` (frame ranges, each decoded on its own from its sync
/// sample) to decode at once on `cores` cores in a pass over every frame: the
/// count, from one per core to `most`, whose simulated pass ends first (the
/// chunks claimed in order as decoders finish, the cores shared evenly by the
/// decoders running), the smaller on a tie. One decoder per core leaves a
/// core idle for a whole GOP whenever the GOPs do not divide evenly among the
/// cores: three equal GOPs on two cores take two GOPs' time, where three
/// decoders at once take one and a half (`keyframe --per-frame` on a 1080p
/// recording of three 250-frame GOPs: 1.26× faster, the same CPU time). A
/// pass that may stop at the keyframe keeps one per core: the chunks after it
/// would be decoded for nothing.
fn concurrent_decoders(chunks: &[(usize, usize)], cores: usize, most: usize) -> usize {
    let cores = cores.max(1);
    let sizes: Vec<f64> = chunks.iter().map(|&(a, b)| b.saturating_sub(a) as f64).collect();
    let ends = |decoders: usize| -> f64 {
        let mut running: Vec<f64> = sizes.iter().copied().take(decoders).collect();
        let (mut next, mut t) = (running.len(), 0.0);
        while !running.is_empty() {
            let speed = (cores as f64 / running.len() as f64).min(1.0);
            let least = running.iter().copied().fold(f64::INFINITY, f64::min);
            t += least / speed;
            running.iter_mut().for_each(|r| *r -= least);
            let before = running.len();
            running.retain(|&r| r > 0.0);
            for _ in running.len()..before {
                if let Some(&size) = sizes.get(next) {
                    running.push(size);
                    next += 1;
                }
            }
        }
        t
    };
    let most = most.min(chunks.len()).max(cores);
    let mut best = (ends(cores), cores);
    for d in cores + 1..=most {
        let t = ends(d);
        // Clearly better only: noise in the sizes is no reason for more decoders.
        if t < best.0 * 0.99 {
            best = (t, d);
        }
    }
    best.1
}

/// Decodes and segments frames `from..` on worker threads and hands them to
/// `on_frame` in frame order (`None`: the frame could not be decoded) until it
/// returns `false` or the frames run out. Returns how many frames were handed.
/// `whole`: the pass will want every frame, so the chunks are spread over the
/// cores by [`concurrent_decoders`].
pub(super) fn segment_frames(
    source: &mut dyn FrameSource,
    pass: &Pass<'_>,
    from: usize,
    whole: bool,
    on_frame: &mut dyn FnMut(usize, Option<Segmented>) -> bool,
) -> Result<usize, KeyframeError> {
    let Pass { params, opts, fov, progress, cancel } = *pass;
    let info = source.info().clone();
    // Chunks [a, b) covering from..frames.
    let mut bounds: Vec<usize> =
        source.chunk_starts().into_iter().filter(|&s| s > from && s < info.frames).collect();
    bounds.insert(0, from);
    bounds.push(info.frames);
    let chunks: Vec<(usize, usize)> = bounds.windows(2).map(|w| (w[0], w[1])).collect();
    let threads = if opts.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        opts.threads
    }
    .clamp(1, chunks.len().max(1));
    let total = info.frames - from;
    let next_chunk = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let mut handed = 0;
    let mut outcome: Result<(), KeyframeError> = Ok(());

    // Two stages, so that decoding and step 1 overlap even in a file with one
    // long GOP: decoders (one per chunk at a time, up to one per core) hand
    // frames to segmenters (one per core) through a short queue, and the
    // segmenters hand their results to the receiving loop, which puts them in
    // order. With two chunks or more a decoder, the decoders segment their own
    // frames (`inline` below).
    let (frames_tx, frames_rx) = mpsc::sync_channel::<Decoded>(2 * threads);
    let frames_rx = std::sync::Mutex::new(frames_rx);
    // Frame buffers go back to the decoders: no allocation per frame.
    let pool = std::sync::Mutex::new(Vec::<Pixels>::new());
    let needs_rgb = opts.segmenter.needs_rgb();
    // Each decoder reads through its own handle on the input; the first
    // through the caller's, whose decoder is already set up (and may hold the
    // first frame).
    let decoders = if whole && opts.threads == 0 {
        // Two per core at most, and no more than 1 GiB of decoders: each holds
        // about 20 bytes a pixel (its reference pictures and buffers; 38 MiB
        // more peak memory for a third decoder at 1080p).
        let pixels = (info.width * info.height).max(1);
        concurrent_decoders(&chunks, threads, (2 * threads).min((1 << 30) / (20 * pixels)))
    } else {
        threads.min(chunks.len())
    };
    let mut reopened = Vec::new();
    for _ in 1..decoders {
        match source.reopen() {
            Ok(h) => reopened.push(h),
            Err(e) => {
                outcome = Err(e.into());
                break;
            }
        }
    }
    let sources = std::iter::once(source).chain(reopened.iter_mut().map(|h| h.as_mut()));
    // With at least two GOPs a decoder, the decoders keep every core busy on
    // their own and segment their frames themselves: no hand-over of each
    // frame to another core. Fewer GOPs than that leave cores idle without
    // the segmenters.
    let inline = chunks.len() >= 2 * threads;
    // Step 1 on one decoded frame, wherever it runs.
    let segment_one = |decoded: Decoded| -> WorkerMsg {
        match decoded {
            Decoded::Frame(f, mut px) => {
                if let Some(rgb) = &px.rgb {
                    segment::gray_into(rgb, &mut px.gray);
                }
                let msg = detect(&px, fov, &params.segment, opts.segmenter)
                    .map(|(d, k)| (f, Some((d, k))))
                    .map_err(|source| KeyframeError::Segment { path: info.path.clone(), source });
                pool.lock().unwrap_or_else(|e| e.into_inner()).push(px);
                msg
            }
            Decoded::Lost(g) => Ok((g, None)),
            Decoded::Failed(e) => Err(e),
        }
    };
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::sync_channel::<WorkerMsg>(256);
        let mut handles = Vec::new();
        for src in sources {
            let frames_tx = frames_tx.clone();
            let (chunks, next_chunk, stop, pool) = (&chunks, &next_chunk, &stop, &pool);
            let (results, segment_one) = (tx.clone(), &segment_one);
            // A decoder's frames: segmented here, or handed to the segmenters.
            let hand = move |msg: Decoded| -> bool {
                if inline {
                    let out = segment_one(msg);
                    let failed = out.is_err();
                    if results.send(out).is_err() || failed {
                        stop.store(true, Ordering::SeqCst);
                        return false;
                    }
                    true
                } else {
                    let failed = matches!(msg, Decoded::Failed(_));
                    frames_tx.send(msg).is_ok() && !failed
                }
            };
            handles.push(scope.spawn(move || {
                loop {
                    let c = next_chunk.fetch_add(1, Ordering::SeqCst);
                    let Some(&(a, b)) = chunks.get(c) else { break };
                    let mut f = a;
                    while f < b {
                        if stop.load(Ordering::Relaxed) {
                            return;
                        }
                        let mut px = pool
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .pop()
                            .unwrap_or_default();
                        let read = if needs_rgb {
                            let rgb = px.rgb.get_or_insert_with(RgbFrame::default);
                            src.frame_into(f, rgb)
                        } else {
                            src.gray_into(f, &mut px.gray)
                        };
                        let msg = match read {
                            Ok(()) => Decoded::Frame(f, px),
                            // A damaged packet: the frames up to the next sync sample
                            // depend on it and are lost; the next chunk decodes afresh.
                            Err(SourceError::Decode { .. }) => {
                                for g in f..b {
                                    if !hand(Decoded::Lost(g)) {
                                        return;
                                    }
                                }
                                break;
                            }
                            Err(e) => Decoded::Failed(e.into()),
                        };
                        if !hand(msg) {
                            return;
                        }
                        f += 1;
                    }
                }
            }));
        }
        // The segmenters end when every decoder has dropped its sender.
        drop(frames_tx);
        let segmenters = if inline { 0 } else { threads };
        for _ in 0..segmenters {
            let tx = tx.clone();
            let (frames_rx, stop, segment_one) = (&frames_rx, &stop, &segment_one);
            handles.push(scope.spawn(move || {
                loop {
                    let next = frames_rx.lock().unwrap_or_else(|e| e.into_inner()).recv();
                    let Ok(decoded) = next else { return };
                    // After a stop, frames are only drained so decoders can finish.
                    if stop.load(Ordering::Relaxed) {
                        continue;
                    }
                    let msg = segment_one(decoded);
                    let failed = msg.is_err();
                    if tx.send(msg).is_err() || failed {
                        stop.store(true, Ordering::SeqCst);
                    }
                }
            }));
        }
        drop(tx);
        if outcome.is_err() {
            stop.store(true, Ordering::SeqCst);
        }
        let mut waiting: BTreeMap<usize, Option<Segmented>> = BTreeMap::new();
        let mut next = from;
        'receive: while outcome.is_ok() && next < info.frames {
            if cancel.load(Ordering::Relaxed) {
                outcome = Err(KeyframeError::Cancelled);
                break;
            }
            let Ok(msg) = rx.recv() else { break };
            match msg {
                Ok((f, segmented)) => {
                    waiting.insert(f, segmented);
                }
                Err(e) => {
                    outcome = Err(e);
                    break;
                }
            }
            while let Some(segmented) = waiting.remove(&next) {
                let go_on = on_frame(next, segmented);
                next += 1;
                handed += 1;
                progress(next - from, total);
                if !go_on {
                    break 'receive;
                }
            }
        }
        stop.store(true, Ordering::SeqCst);
        // Unblock workers waiting on a full channel, then join them.
        while rx.try_recv().is_ok() {}
        for h in handles {
            while !h.is_finished() {
                while rx.try_recv().is_ok() {}
                std::thread::yield_now();
            }
            let _ = h.join();
        }
    });
    outcome?;
    Ok(handed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// GOPs that do not divide evenly among the cores get a decoder each, in
    /// a pass over every frame; GOPs that do, one decoder per core.
    #[test]
    fn uneven_gops_are_decoded_at_once() {
        let equal = |n: usize| -> Vec<(usize, usize)> {
            (0..n).map(|i| (i * 250, (i + 1) * 250)).collect()
        };
        assert_eq!(concurrent_decoders(&equal(3), 2, 4), 3);
        assert_eq!(concurrent_decoders(&equal(4), 2, 4), 2);
        assert_eq!(concurrent_decoders(&equal(8), 2, 4), 2);
        // Five on two cores: three at once, then two, end at 2.5 GOPs like five at once.
        assert_eq!(concurrent_decoders(&equal(5), 2, 4), 3);
        // Nine: three rounds of three take 4.5 GOPs, one per core five.
        assert_eq!(concurrent_decoders(&equal(9), 2, 4), 3);
        assert_eq!(concurrent_decoders(&equal(1), 1, 4), 1);
        // Seven: four, then three, end at 3.5 GOPs (one per core: 4).
        assert_eq!(concurrent_decoders(&equal(7), 2, 4), 4);
        // No more than allowed (three at once are no better on seven: 1.5 +
        // 1.5 + 1), and never fewer than one per core.
        assert_eq!(concurrent_decoders(&equal(7), 2, 3), 2);
        assert_eq!(concurrent_decoders(&equal(3), 2, 1), 2);
        // A short last GOP: two long ones and a short one, still three at once.
        assert_eq!(concurrent_decoders(&[(0, 250), (250, 500), (500, 510)], 2, 4), 3);
        // Two long GOPs and many short ones balance on two decoders.
        let mut mixed = vec![(0, 250), (250, 500)];
        mixed.extend((0..50).map(|i| (500 + 5 * i, 505 + 5 * i)));
        assert_eq!(concurrent_decoders(&mixed, 2, 4), 2);
    }
}
