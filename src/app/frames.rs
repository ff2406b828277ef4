//! The frame server behind the timeline: a worker thread owns the procedure's
//! decoder, and draws the frame the playhead asks for with the lumen overlay,
//! so that neither decoding nor segmentation runs on the UI thread. Requests
//! that were overtaken by a newer one before the worker reached them are
//! skipped, so scrubbing never queues up work.

use std::sync::mpsc;
use std::sync::{Arc, Mutex};

use super::state::OverlayToggles;
use crate::io::FrameSource;
use crate::pipeline::fov::FovMask;
use crate::pipeline::frame::{BoxXywh, RgbFrame};
use crate::pipeline::segment::SegmentParams;
use crate::report::overlay;
use crate::workflow::keyframe::{self, KeyframeError};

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

/// A drawn frame, with the request it answers.
pub type Shown = (FrameRequest, Result<RgbFrame, KeyframeError>);

/// The worker that decodes and draws frames.
pub struct FrameServer {
    latest: Arc<Mutex<Option<FrameRequest>>>,
    wake: mpsc::Sender<()>,
    rx: mpsc::Receiver<Shown>,
    /// The last request sent, and whether its answer is still to come.
    last: Option<FrameRequest>,
    waiting: bool,
}

fn draw(source: &mut dyn FrameSource, req: &FrameRequest) -> Result<RgbFrame, KeyframeError> {
    let Some(o) = &req.overlay else { return Ok(source.frame(req.index)?) };
    let t = o.toggles;
    let (frame, s) = keyframe::segment_at(source, req.index, &o.fov, &o.segment)?;
    let s = Some(s);
    let lumen = s.as_ref().map(|s| s.lumen_runs.as_slice()).unwrap_or_default();
    Ok(overlay::draw(
        &frame,
        &overlay::Overlay {
            lumen: if t.lumen { lumen } else { &[] },
            detection: if t.detection {
                s.as_ref().and_then(|s| s.detections.first().copied())
            } else {
                None
            },
            track: if t.track { req.track } else { None },
            darkest: if t.darkest { s.as_ref().and_then(|s| s.darkest) } else { None },
            fov: if t.fov { Some(&o.fov) } else { None },
        },
    ))
}

impl FrameServer {
    /// Starts the worker on `source`; it ends when the server is dropped.
    pub fn start(mut source: Box<dyn FrameSource>) -> Self {
        let latest: Arc<Mutex<Option<FrameRequest>>> = Arc::new(Mutex::new(None));
        let (wake, woken) = mpsc::channel::<()>();
        let (tx, rx) = mpsc::channel();
        let queue = latest.clone();
        std::thread::spawn(move || {
            while woken.recv().is_ok() {
                let Some(req) = queue.lock().unwrap_or_else(|e| e.into_inner()).take() else {
                    continue;
                };
                let shown = draw(source.as_mut(), &req);
                if tx.send((req, shown)).is_err() {
                    break;
                }
            }
        });
        Self { latest, wake, rx, last: None, waiting: false }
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

    /// The newest drawn frame, if one arrived since the last call.
    pub fn poll(&mut self) -> Option<Shown> {
        let newest = self.rx.try_iter().last()?;
        if self.last.as_ref().is_some_and(|p| p.same_picture(&newest.0)) {
            self.waiting = false;
        }
        Some(newest)
    }

    /// True while the last requested frame has not arrived.
    pub fn busy(&self) -> bool {
        self.waiting
    }
}
