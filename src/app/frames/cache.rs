//! The cache of decoded full frames around the playhead: least recently used
//! out first, bounded by a byte budget and a frame count.
//!
//! At 1920×1080 a frame is 6.2 MB, so the default 192 MiB holds 32 of them:
//! the frames decoded ahead while playing, the few before a seek target (for
//! stepping back) and the last ones shown.

use std::collections::HashMap;
use std::sync::Arc;

use crate::pipeline::frame::RgbFrame;

/// The default byte budget.
pub const DEFAULT_BUDGET_BYTES: usize = 192 << 20;
/// The default most frames kept, whatever their size.
pub const DEFAULT_MAX_FRAMES: usize = 256;

/// Decoded frames by index.
pub struct FrameCache {
    budget_bytes: usize,
    max_frames: usize,
    bytes: usize,
    tick: u64,
    entries: HashMap<usize, (Arc<RgbFrame>, u64)>,
}

impl FrameCache {
    /// An empty cache holding at most `budget_bytes` of pixels and `max_frames` frames.
    pub fn new(budget_bytes: usize, max_frames: usize) -> Self {
        Self { budget_bytes, max_frames, bytes: 0, tick: 0, entries: HashMap::new() }
    }

    /// Frame `index`, when cached (it becomes the most recently used).
    pub fn get(&mut self, index: usize) -> Option<Arc<RgbFrame>> {
        self.tick += 1;
        let tick = self.tick;
        self.entries.get_mut(&index).map(|(f, t)| {
            *t = tick;
            f.clone()
        })
    }

    pub fn contains(&self, index: usize) -> bool {
        self.entries.contains_key(&index)
    }

    /// Keeps `frame` as frame `index`, dropping the least recently used
    /// frames until the cache is within its bounds. A frame larger than the
    /// whole budget is not kept.
    pub fn insert(&mut self, index: usize, frame: Arc<RgbFrame>) {
        let size = frame.data.len();
        if size > self.budget_bytes || self.max_frames == 0 {
            return;
        }
        self.tick += 1;
        if let Some((old, _)) = self.entries.insert(index, (frame, self.tick)) {
            self.bytes -= old.data.len();
        }
        self.bytes += size;
        while self.bytes > self.budget_bytes || self.entries.len() > self.max_frames {
            let Some(oldest) = self.entries.iter().min_by_key(|(_, (_, t))| *t).map(|(k, _)| *k)
            else {
                break;
            };
            if let Some((f, _)) = self.entries.remove(&oldest) {
                self.bytes -= f.data.len();
            }
        }
    }

    /// Bytes of pixels held.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Drops every frame (another video, or frames that no longer hold).
    pub fn clear(&mut self) {
        self.entries.clear();
        self.bytes = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(n: usize) -> Arc<RgbFrame> {
        Arc::new(RgbFrame::filled(n, 1, [1, 2, 3]))
    }

    #[test]
    fn least_recently_used_goes_first_within_the_budget() {
        let mut c = FrameCache::new(30, 10);
        c.insert(1, f(4)); // 12 bytes
        c.insert(2, f(4));
        assert!(c.get(1).is_some(), "1 is now newer than 2");
        c.insert(3, f(4));
        assert_eq!(c.len(), 2);
        assert!(c.contains(1) && c.contains(3) && !c.contains(2));
        assert!(c.bytes() <= 30);
        c.insert(4, f(20));
        assert!(!c.contains(4), "larger than the whole budget");
        c.insert(3, f(2));
        assert_eq!(c.bytes(), 18, "a replaced frame's bytes are given back");
    }

    #[test]
    fn the_frame_count_bounds_small_frames() {
        let mut c = FrameCache::new(1 << 20, 3);
        for i in 0..10 {
            c.insert(i, f(1));
        }
        assert_eq!(c.len(), 3);
        assert!(c.contains(9) && c.contains(7) && !c.contains(6));
        c.clear();
        assert!(c.is_empty() && c.bytes() == 0);
    }
}
