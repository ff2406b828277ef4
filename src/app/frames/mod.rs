//! The frame server behind the timeline: seeking that feels instant.
//!
//! Three parts, each off the UI thread:
//! - a worker thread (`worker`) owns the procedure's decoder and answers the
//!   newest request; requests overtaken before it reached them are skipped,
//!   and a seek notices a newer request within a few frames. While playing it
//!   decodes ahead of the playhead into a bounded [`cache`] of full frames;
//! - a background pass ([`background`]) decodes the whole file once on a second
//!   handle, at idle priority and held while an analysis runs, into a
//!   [`proxy`] store: every frame shrunk ≥ 4× (≤ 320 px wide) and compressed
//!   ([`codec`]), a few KB each, under a byte cap;
//! - so a seek is answered first with the proxy, upscaled to the frame's size
//!   and without overlay, and then with the full frame and the lumen overlay
//!   drawn as the analysis measured it. [`Picture::resolution`] says which.
//!
//! The measurement (step 1, step 2, the band) never goes through here: it
//! decodes full frames from its own source.

pub mod background;
pub mod cache;
pub mod codec;
pub mod proxy;
mod worker;

use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use self::background::{Background, Progress};
use self::cache::FrameCache;
use self::proxy::{ProxyStats, ProxyStore};
use self::worker::{Counters, Worker};
use super::state::OverlayToggles;
use crate::io::FrameSource;
use crate::pipeline::fov::FovMask;
use crate::pipeline::frame::{BoxXywh, RgbFrame};
use crate::pipeline::segment::SegmentParams;
use crate::workflow::keyframe::KeyframeError;

/// What the overlay is drawn from: the analysis' field of view and its step-1
/// thresholds, so the overlay shows what was measured.
#[derive(Clone, Debug)]
pub struct OverlaySpec {
    pub fov: Arc<FovMask>,
    pub segment: SegmentParams,
    pub toggles: OverlayToggles,
    /// The analysis this overlay belongs to (a new analysis redraws the frame).
    pub generation: u64,
}

/// One frame to show.
#[derive(Clone, Debug)]
pub struct FrameRequest {
    pub index: usize,
    /// The tracked box at this frame, when the analysis has one.
    pub track: Option<BoxXywh>,
    /// `None` before the first analysis: the frame without overlay.
    pub overlay: Option<OverlaySpec>,
}

impl FrameRequest {
    /// Two requests that draw the same picture.
    pub fn same_picture(&self, other: &FrameRequest) -> bool {
        let spec = |r: &FrameRequest| r.overlay.as_ref().map(|o| (o.toggles, o.generation));
        self.index == other.index && self.track == other.track && spec(self) == spec(other)
    }
}

/// Whether a shown picture is the frame's proxy or the decoded frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resolution {
    /// The stored proxy upscaled to the frame's size, without overlay.
    Proxy,
    /// The decoded frame with the request's overlay.
    Full,
}

/// A picture to show, always at the video's frame size.
#[derive(Clone, Debug, PartialEq)]
pub struct Picture {
    pub frame: RgbFrame,
    pub resolution: Resolution,
}

impl Picture {
    pub fn is_proxy(&self) -> bool {
        self.resolution == Resolution::Proxy
    }
}

impl std::ops::Deref for Picture {
    type Target = RgbFrame;

    fn deref(&self) -> &RgbFrame {
        &self.frame
    }
}

/// A drawn frame, with the request it answers.
pub type Shown = (FrameRequest, Result<Picture, KeyframeError>);

/// The frame server's bounds.
#[derive(Clone, Copy, Debug)]
pub struct FrameServerParams {
    /// Bytes of decoded full frames kept.
    pub cache_bytes: usize,
    /// The most full frames kept, whatever their size.
    pub cache_frames: usize,
    /// The proxy store's byte cap; `None` runs no background pass.
    pub proxy_cap_bytes: Option<usize>,
    /// The least number of frames the cap is shared over (an hour at 25 fps).
    pub proxy_share_frames: usize,
    /// Frames decoded ahead of the last one shown, while playing and not.
    pub ahead_playing: usize,
    pub ahead_paused: usize,
    /// The longest a seek decodes before it looks for a newer request, ms:
    /// longer strides turn fewer pictures into RGB, shorter ones answer a
    /// scrub sooner.
    pub stride_ms: f64,
}

impl Default for FrameServerParams {
    fn default() -> Self {
        Self {
            cache_bytes: cache::DEFAULT_BUDGET_BYTES,
            cache_frames: cache::DEFAULT_MAX_FRAMES,
            proxy_cap_bytes: Some(proxy::DEFAULT_CAP_BYTES),
            proxy_share_frames: proxy::HOUR_FRAMES,
            ahead_playing: 12,
            // Paused, a seek would wait for the frame being decoded ahead (~20 ms at 1080p).
            ahead_paused: 0,
            stride_ms: worker::STRIDE_MS,
        }
    }
}

/// The full-frame cache's size now.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CacheStats {
    pub frames: usize,
    pub bytes: usize,
}

/// The worker that decodes and draws frames, with its proxies.
pub struct FrameServer {
    latest: Arc<Mutex<Option<FrameRequest>>>,
    wake: mpsc::Sender<()>,
    rx: mpsc::Receiver<Shown>,
    /// The last request sent, and whether its full frame is still to come.
    last: Option<FrameRequest>,
    waiting: bool,
    params: FrameServerParams,
    counters: Arc<Counters>,
    proxies: Option<Arc<ProxyStore>>,
    background: Option<Background>,
}

impl FrameServer {
    /// Starts the worker and the background pass on `source` with the default
    /// bounds; both end when the server is dropped.
    pub fn start(source: Box<dyn FrameSource>) -> Self {
        Self::start_with(source, FrameServerParams::default())
    }

    /// As [`FrameServer::start`], with the given bounds. Without a second
    /// handle on the source ([`FrameSource::reopen`] failed) there are no proxies.
    pub fn start_with(source: Box<dyn FrameSource>, params: FrameServerParams) -> Self {
        let info = source.info().clone();
        let (proxies, background) = match params.proxy_cap_bytes.map(|cap| (cap, source.reopen())) {
            Some((cap, Ok(second))) => {
                let store = Arc::new(ProxyStore::new(
                    info.frames,
                    info.width,
                    info.height,
                    cap,
                    params.proxy_share_frames,
                ));
                (Some(store.clone()), Some(Background::start(second, store)))
            }
            _ => (None, None),
        };
        let mut starts = source.chunk_starts();
        starts.push(0);
        starts.sort_unstable();
        starts.dedup();
        let latest: Arc<Mutex<Option<FrameRequest>>> = Arc::new(Mutex::new(None));
        let (wake, woken) = mpsc::channel::<()>();
        let (tx, rx) = mpsc::channel();
        let counters = Arc::new(Counters::default());
        counters.ahead.store(params.ahead_paused, Ordering::SeqCst);
        let worker = Worker {
            source,
            starts,
            cache: FrameCache::new(params.cache_bytes, params.cache_frames),
            proxies: proxies.clone(),
            queue: latest.clone(),
            tx,
            counters: counters.clone(),
            last_decoded: None,
            ms_per_frame: 10.0,
            stride_ms: params.stride_ms,
        };
        // Without its thread the server answers nothing; `busy` then stays true.
        let _ = std::thread::Builder::new()
            .name("stenoscope-frames".into())
            .spawn(move || worker.run(woken));
        Self { latest, wake, rx, last: None, waiting: false, params, counters, proxies, background }
    }

    /// Asks for `req` unless it draws what was last asked for.
    pub fn request(&mut self, req: FrameRequest) {
        if self.last.as_ref().is_some_and(|p| p.same_picture(&req)) {
            return;
        }
        *self.latest.lock().unwrap_or_else(|e| e.into_inner()) = Some(req.clone());
        self.last = Some(req);
        self.waiting = true;
        let _ = self.wake.send(());
    }

    /// Notes an answer: the full frame (or the error) of the last request ends the wait.
    fn arrived(&mut self, shown: &Shown) {
        let proxy = shown.1.as_ref().is_ok_and(Picture::is_proxy);
        if !proxy && self.last.as_ref().is_some_and(|p| p.same_picture(&shown.0)) {
            self.waiting = false;
        }
    }

    /// The newest drawn frame, if one arrived since the last call.
    pub fn poll(&mut self) -> Option<Shown> {
        let newest = self.rx.try_iter().last()?;
        self.arrived(&newest);
        Some(newest)
    }

    /// The next answer in order (a proxy, then its full frame), waiting up to
    /// `timeout` for it; for headless callers that time or test each answer.
    pub fn next_timeout(&mut self, timeout: Duration) -> Option<Shown> {
        let shown = self.rx.recv_timeout(timeout).ok()?;
        self.arrived(&shown);
        Some(shown)
    }

    /// True while the last requested frame has not arrived in full.
    pub fn busy(&self) -> bool {
        self.waiting
    }

    /// Decodes further ahead while the timeline plays.
    pub fn set_playing(&self, playing: bool) {
        let n = if playing { self.params.ahead_playing } else { self.params.ahead_paused };
        self.counters.ahead.store(n, Ordering::SeqCst);
    }

    /// Holds the background pass (while an analysis runs) or lets it go on.
    pub fn pause_background(&self, paused: bool) {
        if let Some(b) = &self.background {
            b.pause(paused);
        }
    }

    /// How far the background pass is; `None` when there is none.
    pub fn background(&self) -> Option<Progress> {
        self.background.as_ref().map(Background::progress)
    }

    /// The proxy store's counts; `None` without a background pass.
    pub fn proxy_stats(&self) -> Option<ProxyStats> {
        self.proxies.as_ref().map(|p| p.stats())
    }

    /// True when frame `index` has a proxy to show at once.
    pub fn has_proxy(&self, index: usize) -> bool {
        self.proxies.as_ref().is_some_and(|p| p.has(index))
    }

    /// The full-frame cache's size now.
    pub fn cache_stats(&self) -> CacheStats {
        CacheStats {
            frames: self.counters.cache_frames.load(Ordering::SeqCst),
            bytes: self.counters.cache_bytes.load(Ordering::SeqCst),
        }
    }
}
