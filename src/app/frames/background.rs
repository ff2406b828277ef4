//! The background pass: once a video is open, a second handle on it
//! ([`FrameSource::reopen`]) is decoded start to end on a thread of its own,
//! at the lowest priority the system gives (`SCHED_IDLE` on Linux, else nice
//! 19), and every frame goes into the [`ProxyStore`].
//!
//! It yields to the measurement: while the app says an analysis runs it waits
//! ([`Background::pause`]), and it stops when dropped (after the frame in hand). A frame that does not
//! decode (a damaged packet) has no proxy; the pass goes on at the next sync
//! sample, since the frames between would fail the same way.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::proxy::ProxyStore;
use crate::io::FrameSource;
use crate::pipeline::frame::RgbFrame;

/// How far the background pass is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Frames read so far (with or without a proxy).
    pub done: usize,
    pub total: usize,
    /// The pass reached the end (it was neither cancelled nor failed to start).
    pub finished: bool,
    /// Seconds the pass took, once finished (pauses included).
    pub seconds: Option<f64>,
}

struct Shared {
    done: AtomicUsize,
    finished: AtomicBool,
    cancel: AtomicBool,
    pause: AtomicBool,
    /// Milliseconds the pass took, once finished.
    took_ms: AtomicUsize,
}

/// The running background pass; dropping it stops the thread.
pub struct Background {
    shared: Arc<Shared>,
    total: usize,
    thread: Option<JoinHandle<()>>,
}

/// Puts the calling thread at the lowest scheduling priority available.
fn lowest_priority() {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: plain syscalls on the calling thread (pid 0) with a valid param.
        let idle = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } == 0;
        if !idle {
            // SAFETY: as above; on Linux the nice value is per thread.
            unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, 19) };
        }
    }
    #[cfg(all(unix, not(target_os = "linux")))]
    {
        // SAFETY: a plain syscall on the calling process.
        unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, 19) };
    }
}

impl Background {
    /// Starts the pass over `source` (a handle of its own) into `store`.
    pub fn start(mut source: Box<dyn FrameSource>, store: Arc<ProxyStore>) -> Self {
        let total = source.info().frames;
        let shared = Arc::new(Shared {
            done: AtomicUsize::new(0),
            finished: AtomicBool::new(false),
            cancel: AtomicBool::new(false),
            pause: AtomicBool::new(false),
            took_ms: AtomicUsize::new(0),
        });
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("stenoscope-proxies".into())
            .spawn(move || {
                lowest_priority();
                let t0 = Instant::now();
                if run(source.as_mut(), &store, &s) {
                    s.took_ms.store(t0.elapsed().as_millis() as usize, Ordering::SeqCst);
                    s.finished.store(true, Ordering::SeqCst);
                }
            })
            .ok();
        Self { shared, total, thread }
    }

    /// Holds the pass (true) or lets it go on (false).
    pub fn pause(&self, paused: bool) {
        self.shared.pause.store(paused, Ordering::SeqCst);
        if !paused && let Some(t) = &self.thread {
            t.thread().unpark();
        }
    }

    pub fn progress(&self) -> Progress {
        let finished = self.shared.finished.load(Ordering::SeqCst);
        Progress {
            done: self.shared.done.load(Ordering::SeqCst),
            total: self.total,
            finished,
            seconds: finished.then(|| self.shared.took_ms.load(Ordering::SeqCst) as f64 / 1000.0),
        }
    }
}

impl Drop for Background {
    /// Tells the pass to stop after the frame in hand, without waiting for it:
    /// at idle priority on a busy machine that frame may take seconds, and the
    /// window must not wait (the thread owns its source and store, and ends alone).
    fn drop(&mut self) {
        self.shared.cancel.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
        }
    }
}

/// Decodes every frame into the store; false when cancelled.
fn run(source: &mut dyn FrameSource, store: &ProxyStore, s: &Shared) -> bool {
    let total = source.info().frames;
    let mut starts = source.chunk_starts();
    starts.sort_unstable();
    let mut frame = RgbFrame::default();
    let mut i = 0usize;
    while i < total {
        while s.pause.load(Ordering::SeqCst) && !s.cancel.load(Ordering::SeqCst) {
            std::thread::park_timeout(Duration::from_millis(100));
        }
        if s.cancel.load(Ordering::SeqCst) {
            return false;
        }
        match source.frame_into(i, &mut frame) {
            Ok(()) => {
                // An encoding failure is counted by the store; the frame is shown in full.
                let _ = store.put(i, &frame);
                i += 1;
            }
            Err(_) => {
                // The frame server shows this error when the frame is asked for.
                let next = starts.iter().copied().find(|&k| k > i).unwrap_or(total);
                for k in i..next {
                    store.fail(k);
                }
                i = next;
            }
        }
        s.done.store(i, Ordering::SeqCst);
    }
    true
}
