//! The frame server's worker thread: it owns the video's decoder and answers
//! the newest request, first with the frame's proxy when the store has one,
//! then with the full frame and its overlay.
//!
//! A seek decodes forward from the sync sample before the target (or from the
//! frame last decoded, when that is on the way) in strides: the source turns
//! only the last picture of a stride into RGB, and the worker looks at the
//! request queue between strides, so a newer request is noticed within
//! [`STRIDE_MS`] (by default). The stride is that time over the measured
//! decode time of one frame (1920×1080 on the 2-core test machine: ~15–20 ms a
//! frame, strides of 2–3; 320×256: strides of [`MAX_STRIDE`]). The RGB
//! conversions cost little: on the bench's 1080p GOP-250 file, 40 seeks took
//! 1.55 s to the full frame (median) with 40 ms strides and 1.76 s with 150 ms
//! ones (machine noise), while 40 ms keeps a scrub's proxy within ~50 ms. The
//! last [`BACK`] frames before the target are decoded one by one and cached,
//! for stepping back. When nothing is
//! asked the worker decodes ahead of the last frame shown, one frame at a time
//! (a request interrupts it), into the [`FrameCache`].

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, mpsc};

use super::cache::FrameCache;
use super::proxy::ProxyStore;
use super::{FrameRequest, Picture, Resolution, Shown};
use crate::io::{FrameSource, SourceError};
use crate::pipeline::frame::RgbFrame;
use crate::pipeline::segment;
use crate::report::overlay;
use crate::workflow::keyframe::KeyframeError;

/// The longest a seek decodes without looking at the request queue, ms (the
/// default of [`super::FrameServerParams::stride_ms`]).
pub const STRIDE_MS: f64 = 40.0;
/// The most frames in one stride.
pub const MAX_STRIDE: usize = 32;
/// Frames before a seek target decoded one by one and cached.
pub const BACK: usize = 3;
/// The longest walk from a chunk start that is done in strides; a source
/// whose chunks are longer is asked for the frame directly.
const MAX_WALK: usize = 2000;

/// What the worker shares with the server: the cache's size, and how many
/// frames to decode ahead.
#[derive(Default)]
pub struct Counters {
    pub cache_frames: AtomicUsize,
    pub cache_bytes: AtomicUsize,
    pub ahead: AtomicUsize,
}

/// How a request ended.
enum Served {
    Done,
    /// A newer request came first.
    Overtaken,
    /// The server is gone.
    Gone,
}

/// The worker's state; [`Worker::run`] is its thread.
pub struct Worker {
    pub source: Box<dyn FrameSource>,
    /// Chunk starts (sync samples), ascending, starting at 0.
    pub starts: Vec<usize>,
    pub cache: FrameCache,
    pub proxies: Option<Arc<ProxyStore>>,
    pub queue: Arc<Mutex<Option<FrameRequest>>>,
    pub tx: mpsc::Sender<Shown>,
    pub counters: Arc<Counters>,
    /// The frame the decoder produced last: the next ones follow cheaply.
    pub last_decoded: Option<usize>,
    /// Decode time of one frame in a stride, ms (a running mean).
    pub ms_per_frame: f64,
    /// The longest a stride may take, ms.
    pub stride_ms: f64,
}

/// Draws `req`'s overlay on `frame` (the frame itself without an analysis).
fn draw(
    frame: &RgbFrame,
    path: &std::path::Path,
    req: &FrameRequest,
) -> Result<RgbFrame, KeyframeError> {
    let Some(o) = &req.overlay else { return Ok(frame.clone()) };
    let t = o.toggles;
    let s = segment::lumen(frame, &o.fov, &o.segment)
        .map_err(|e| KeyframeError::Segment { path: path.to_path_buf(), source: e })?;
    Ok(overlay::draw(
        frame,
        &overlay::Overlay {
            lumen: if t.lumen { &s.lumen_runs } else { &[] },
            detection: if t.detection { s.detections.first().copied() } else { None },
            track: if t.track { req.track } else { None },
            darkest: if t.darkest { s.darkest } else { None },
            fov: if t.fov { Some(&o.fov) } else { None },
        },
    ))
}

impl Worker {
    /// Serves requests until the server is dropped.
    pub fn run(mut self, woken: mpsc::Receiver<()>) {
        // The next frame to decode ahead, and the first one not to.
        let mut ahead: Option<(usize, usize)> = None;
        loop {
            if ahead.is_some() {
                if let Err(mpsc::TryRecvError::Disconnected) = woken.try_recv() {
                    return;
                }
            } else if woken.recv().is_err() {
                return;
            }
            if let Some(req) = self.take() {
                let index = req.index;
                match self.serve(req) {
                    Served::Done => {
                        let n = self.counters.ahead.load(Ordering::SeqCst);
                        ahead = (n > 0).then_some((index + 1, index + 1 + n));
                    }
                    Served::Overtaken => ahead = None,
                    Served::Gone => return,
                }
                continue;
            }
            if let Some((next, end)) = ahead {
                ahead = (next + 1 < end).then_some((next + 1, end));
                if !self.decode_ahead(next) {
                    ahead = None;
                }
            }
        }
    }

    fn take(&self) -> Option<FrameRequest> {
        self.queue.lock().unwrap_or_else(|e| e.into_inner()).take()
    }

    fn overtaken(&self) -> bool {
        self.queue.lock().unwrap_or_else(|e| e.into_inner()).is_some()
    }

    fn send(&self, req: FrameRequest, r: Result<Picture, KeyframeError>) -> bool {
        self.tx.send((req, r)).is_ok()
    }

    fn keep(&mut self, index: usize, frame: Arc<RgbFrame>) {
        self.cache.insert(index, frame);
        self.counters.cache_frames.store(self.cache.len(), Ordering::SeqCst);
        self.counters.cache_bytes.store(self.cache.bytes(), Ordering::SeqCst);
    }

    fn serve(&mut self, req: FrameRequest) -> Served {
        let path = self.source.info().path.clone();
        let full = |f: &RgbFrame| {
            draw(f, &path, &req).map(|frame| Picture { frame, resolution: Resolution::Full })
        };
        if let Some(f) = self.cache.get(req.index) {
            let r = full(&f);
            return if self.send(req.clone(), r) { Served::Done } else { Served::Gone };
        }
        // A proxy that fails to decode is not shown; the full frame follows anyway.
        if let Some(Ok(Some(p))) = self.proxies.as_ref().map(|s| s.get(req.index)) {
            let shown = Picture { frame: p, resolution: Resolution::Proxy };
            if !self.send(req.clone(), Ok(shown)) {
                return Served::Gone;
            }
        }
        let r = match self.decode(req.index) {
            Ok(Some(f)) => {
                let r = full(&f);
                self.keep(req.index, f);
                r
            }
            Ok(None) => return Served::Overtaken,
            Err(e) => Err(e.into()),
        };
        if self.send(req.clone(), r) { Served::Done } else { Served::Gone }
    }

    /// The chunk start at or before `index`.
    fn chunk_of(&self, index: usize) -> usize {
        let k = self.starts.partition_point(|&s| s <= index);
        self.starts.get(k.saturating_sub(1)).copied().unwrap_or(0)
    }

    /// Where a walk to `index` starts: after the frame decoded last when it is
    /// on the way, else at the chunk start.
    fn walk_from(&self, index: usize) -> usize {
        let s = self.chunk_of(index);
        match self.last_decoded {
            Some(l) if l >= s && l < index => l + 1,
            _ => s,
        }
    }

    /// Asks the source for `index` alone, remembering where the decoder is.
    fn direct(&mut self, index: usize) -> Result<Option<Arc<RgbFrame>>, SourceError> {
        let r = self.source.frame(index);
        self.last_decoded = r.as_ref().ok().map(|_| index);
        r.map(|f| Some(Arc::new(f)))
    }

    /// Decodes frame `index` (see the module doc); `None` when a newer request
    /// came before it was reached.
    fn decode(&mut self, index: usize) -> Result<Option<Arc<RgbFrame>>, SourceError> {
        let from = self.walk_from(index);
        if index - from > MAX_WALK {
            return self.direct(index);
        }
        let back = index.saturating_sub(BACK).max(from);
        let mut p = from;
        while p < back {
            if self.overtaken() {
                return Ok(None);
            }
            // Frames the source decodes for this call: from the last one, or from the chunk start.
            let chunk = self.chunk_of(p);
            let n = match self.last_decoded {
                Some(l) if l < p && l >= chunk => p - l,
                _ => p - chunk + 1,
            };
            let t0 = std::time::Instant::now();
            if self.source.frame(p).is_err() {
                // The frames before it are damaged: the source says what it can of the target.
                return self.direct(index);
            }
            let ms = t0.elapsed().as_secs_f64() * 1000.0 / n as f64;
            self.ms_per_frame = 0.7 * self.ms_per_frame + 0.3 * ms;
            self.last_decoded = Some(p);
            let stride = (self.stride_ms / self.ms_per_frame.max(0.1)) as usize;
            p = (p + stride.clamp(1, MAX_STRIDE)).min(back);
        }
        for p in back..=index {
            if self.overtaken() {
                return Ok(None);
            }
            let f = match self.source.frame(p) {
                Ok(f) => Arc::new(f),
                Err(e) if p == index => {
                    self.last_decoded = None;
                    return Err(e);
                }
                Err(_) => return self.direct(index),
            };
            self.last_decoded = Some(p);
            if p == index {
                return Ok(Some(f));
            }
            self.keep(p, f);
        }
        Ok(None)
    }

    /// Decodes frame `next` into the cache when that is a cheap step forward;
    /// false when it is not (decoding ahead stops).
    fn decode_ahead(&mut self, next: usize) -> bool {
        if next >= self.source.info().frames {
            return false;
        }
        if self.cache.contains(next) {
            return true;
        }
        let cheap = self.chunk_of(next) == next
            || self
                .last_decoded
                .is_some_and(|l| l < next && self.chunk_of(l) == self.chunk_of(next));
        if !cheap {
            return false;
        }
        match self.decode(next) {
            Ok(Some(f)) => {
                self.keep(next, f);
                true
            }
            _ => false,
        }
    }
}
