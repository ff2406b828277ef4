//! The proxy store: one small compressed picture per frame ([`super::codec`]),
//! kept in memory under a byte cap.
//!
//! The cap is spent evenly over the video, or over an hour at 25 fps when the
//! video is shorter ([`HOUR_FRAMES`]): each frame's share is the cap over that
//! many frames, so a short file is encoded as an hour-long one would be and
//! its size says what an hour costs. A quality controller aims each frame at
//! its share: over it the next frame's quality drops (in proportion when far
//! over), well under it the quality rises by one, between [`MIN_QUALITY`] and
//! [`MAX_QUALITY`], from [`START_QUALITY`]. A frame is kept when it fits in the
//! shares the frames so far left unused (with an allowance of
//! [`CREDIT_FRAMES`] shares for the first ones) and under the cap; so when even
//! the lowest quality is too large, the frames skipped are spread over the
//! video. A skipped frame has no proxy, and a seek to it waits for the full
//! frame. What the store counts is all it holds: the entropy-coded data, the
//! JPEG headers (one a quality, ~300 bytes) and one slot a frame.
//!
//! Measured on the bench's 1920×1080 phantom (320×180 proxies, `cargo bench
//! --bench frames`): 2.67 KB a frame at quality 30, 2.92 KB at 35, 3.12 KB at
//! 40 over its first 50 frames, against a share of 2.96 KB; over the whole
//! file the controller settled at 26–31, 2.74 KB a frame: 235 MiB an hour.

use std::sync::Mutex;

use super::codec::{self, CodecError, Geometry};
use crate::pipeline::frame::RgbFrame;

/// The default cap: an hour at 25 fps fits at ≤ 2.96 KB a frame.
pub const DEFAULT_CAP_BYTES: usize = 256 << 20;
/// An hour at 25 fps: the least number of frames the cap is shared over.
pub const HOUR_FRAMES: usize = 90_000;
/// JPEG quality of the first frame.
pub const START_QUALITY: u8 = 35;
/// The lowest JPEG quality the controller goes down to before it skips frames.
pub const MIN_QUALITY: u8 = 10;
/// The highest JPEG quality the controller goes up to.
pub const MAX_QUALITY: u8 = 75;
/// Shares a frame may borrow ahead, so that one frame over its share is still kept.
pub const CREDIT_FRAMES: usize = 16;

/// One stored proxy: the entropy-coded data after the header `header`.
struct Entry {
    header: u16,
    data: Box<[u8]>,
}

/// The store's counts, for the app's status line, tests and the bench.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ProxyStats {
    /// Frames with a proxy.
    pub stored: usize,
    /// Frames skipped because the cap was reached.
    pub skipped: usize,
    /// Frames the background pass could not decode or encode.
    pub failed: usize,
    /// Everything the store holds, bytes.
    pub bytes: usize,
    pub cap_bytes: usize,
    /// The quality the next proxy is encoded at, and the lowest used so far.
    pub quality: u8,
    pub min_quality_used: u8,
}

struct Inner {
    frames: Vec<Option<Entry>>,
    headers: Vec<Box<[u8]>>,
    stats: ProxyStats,
    /// Each frame's share of the cap, bytes.
    share: usize,
    /// Bytes the frames so far were allowed and did not use: a frame is kept
    /// when it fits, so frames skipped at the lowest quality are spread evenly.
    credit: usize,
}

/// Proxies of a video's frames, shared between the background pass that
/// fills it and the frame server that reads it.
pub struct ProxyStore {
    geometry: Geometry,
    inner: Mutex<Inner>,
}

impl ProxyStore {
    /// An empty store for `frames` frames of `width`×`height`, holding at most
    /// `cap_bytes`, shared over `max(frames, share_frames)` frames (see the
    /// module doc; [`HOUR_FRAMES`] in the app).
    pub fn new(
        frames: usize,
        width: usize,
        height: usize,
        cap_bytes: usize,
        share_frames: usize,
    ) -> Self {
        let slots = frames * std::mem::size_of::<Option<Entry>>();
        // The allowance comes out of the cap too: all the credit ever given is the cap.
        let share = cap_bytes.saturating_sub(slots) / (frames.max(share_frames) + CREDIT_FRAMES);
        let mut frames_vec = Vec::new();
        frames_vec.resize_with(frames, || None);
        Self {
            geometry: Geometry::of(width, height),
            inner: Mutex::new(Inner {
                frames: frames_vec,
                headers: Vec::new(),
                share,
                credit: share * CREDIT_FRAMES,
                stats: ProxyStats {
                    bytes: slots,
                    cap_bytes,
                    quality: START_QUALITY,
                    min_quality_used: START_QUALITY,
                    ..ProxyStats::default()
                },
            }),
        }
    }

    pub fn geometry(&self) -> Geometry {
        self.geometry
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn stats(&self) -> ProxyStats {
        self.lock().stats
    }

    /// True when frame `index` has a proxy.
    pub fn has(&self, index: usize) -> bool {
        self.lock().frames.get(index).is_some_and(Option::is_some)
    }

    /// Encodes and keeps frame `index`'s proxy, at the quality the byte
    /// budget allows (see the module doc); returns whether it was kept.
    ///
    /// # Errors
    /// [`CodecError`] when the frame cannot be encoded (it is counted as failed).
    pub fn put(&self, index: usize, frame: &RgbFrame) -> Result<bool, CodecError> {
        let quality = self.lock().stats.quality;
        let jpeg = match codec::encode(frame, &self.geometry, quality) {
            Ok(j) => j,
            Err(e) => {
                self.fail(index);
                return Err(e);
            }
        };
        let Some((header, data)) = codec::split_header(&jpeg) else {
            self.fail(index);
            return Err(CodecError::Encode {
                width: frame.width,
                height: frame.height,
                reason: "the encoder wrote no scan".into(),
            });
        };
        let mut inner = self.lock();
        let Inner { frames, headers, stats, share, credit } = &mut *inner;
        let share = *share;
        let Some(slot) = frames.get_mut(index) else { return Ok(false) };
        let old = slot.as_ref().map_or(0, |e| e.data.len());
        let known = headers.iter().position(|h| **h == *header);
        let new_header = if known.is_none() { header.len() } else { 0 };
        let room = stats.cap_bytes.saturating_sub(stats.bytes - old);
        *credit = credit.saturating_add(share);
        stats.min_quality_used = stats.min_quality_used.min(quality);
        // The header is paid once a quality: the controller looks at the data.
        let size = data.len() + new_header;
        stats.quality = if data.len() > share + share / 4 {
            let scaled = usize::from(quality) * share / data.len();
            (scaled as u8).min(quality - 1)
        } else if data.len() > share {
            quality - 1
        } else if data.len() * 8 < share * 7 {
            quality + 1
        } else {
            quality
        }
        .clamp(MIN_QUALITY, MAX_QUALITY);
        if size > room || size > *credit {
            stats.skipped += 1;
            return Ok(false);
        }
        *credit -= size;
        let header_index = match known {
            Some(k) => k,
            None => {
                headers.push(header.into());
                headers.len() - 1
            }
        };
        stats.bytes = stats.bytes - old + size;
        if old == 0 {
            stats.stored += 1;
        }
        *slot = Some(Entry { header: header_index as u16, data: data.into() });
        Ok(true)
    }

    /// Counts frame `index` as one the background pass could not read.
    pub fn fail(&self, index: usize) {
        let mut inner = self.lock();
        if inner.frames.get(index).is_some_and(Option::is_none) {
            inner.stats.failed += 1;
        }
    }

    /// Frame `index`'s proxy at the frame's size, or `None` without one.
    ///
    /// # Errors
    /// [`CodecError::Decode`] when the stored data does not decode.
    pub fn get(&self, index: usize) -> Result<Option<RgbFrame>, CodecError> {
        let jpeg = {
            let inner = self.lock();
            let Some(Some(e)) = inner.frames.get(index) else { return Ok(None) };
            let Some(header) = inner.headers.get(usize::from(e.header)) else {
                return Err(CodecError::Decode { index, reason: "its header is missing".into() });
            };
            [header.as_ref(), e.data.as_ref()].concat()
        };
        codec::decode(&jpeg, &self.geometry, index).map(Some)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noisy(w: usize, h: usize, seed: u32) -> RgbFrame {
        let mut s = seed.wrapping_mul(2_654_435_761).max(1);
        let mut f = RgbFrame::filled(w, h, [0, 0, 0]);
        for v in &mut f.data {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            *v = (s >> 24) as u8;
        }
        f
    }

    #[test]
    fn stores_and_reads_back_each_frame() {
        let store = ProxyStore::new(3, 64, 48, DEFAULT_CAP_BYTES, 3);
        assert!(!store.has(1));
        assert!(store.get(1).unwrap().is_none());
        assert!(store.put(1, &noisy(64, 48, 1)).unwrap());
        assert!(store.has(1));
        let p = store.get(1).unwrap().unwrap();
        assert_eq!((p.width, p.height), (64, 48));
        assert!(!store.put(7, &noisy(64, 48, 1)).unwrap(), "out of range: not kept");
        assert!(store.put(0, &RgbFrame::filled(10, 10, [0; 3])).is_err());
        let s = store.stats();
        assert_eq!((s.stored, s.failed, s.skipped), (1, 1, 0));
    }

    #[test]
    fn the_cap_holds_by_lowering_quality_then_skipping() {
        let frames = 40;
        let cap = 4_000;
        let store = ProxyStore::new(frames, 320, 256, cap, frames);
        for i in 0..frames {
            store.put(i, &noisy(320, 256, i as u32 + 1)).unwrap();
            assert!(store.stats().bytes <= cap, "frame {i}: {:?}", store.stats());
        }
        let s = store.stats();
        assert!(s.min_quality_used < START_QUALITY, "{s:?}");
        assert!(s.skipped > 0, "80x64 of noise, shrunk, cannot fit 54 bytes a frame: {s:?}");
        assert_eq!(s.stored + s.skipped, frames);
        let kept: Vec<bool> = (0..frames).map(|i| store.has(i)).collect();
        assert!(kept[frames - 4..].iter().any(|&k| k), "skips are spread out: {kept:?} {s:?}");
    }
}
