//! H.264 in MP4 through openh264, behind our own sample index.
//!
//! The index is built from the container's tables (`stts`, `ctts`, `stss`,
//! `stsc`, `stsz`, `stco`/`co64`, read by [`super::mp4_boxes`]), never from a
//! container seek. Frame `n` is the
//! n-th sample in presentation order (decode time + composition offset). To read
//! it, the decoder restarts at the last sync sample at or before it in decode
//! order and decodes forward; with B-frames the decoder emits pictures in
//! presentation order, so the k-th picture out is the k-th frame of the GOP.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use openh264::OpenH264API;
use openh264::decoder::{DecodeOptions, Decoder, DecoderConfig, Flush};
use openh264::formats::YUVSource;

use super::mp4_boxes::{self, Track};
use super::source::{FrameSource, SourceError, SourceInfo};
use crate::pipeline::frame::RgbFrame;

/// One sample of the video track, in decode order.
#[derive(Clone, Copy, Debug)]
struct Sample {
    offset: u64,
    size: u32,
    is_sync: bool,
    /// Presentation index of this sample.
    pres: usize,
}

/// The per-track index: samples in decode order and the decode index of each presentation index.
#[derive(Clone, Debug)]
struct Index {
    samples: Vec<Sample>,
    decode_of_pres: Vec<usize>,
    /// Decode indices of sync samples, ascending.
    syncs: Vec<usize>,
    /// SPS and PPS in Annex B form, fed at every decoder restart.
    headers: Vec<u8>,
    nal_length_size: usize,
    /// Clockwise quarter turns of the track's display matrix (tkhd): frames are
    /// turned as a player shows them.
    quarter_turns: u32,
    /// The presentation frames the edit list shows: `shown` from `first_shown`.
    /// Frame i of the source is presentation frame `first_shown + i`.
    first_shown: usize,
    shown: usize,
}

/// Decoder state between reads.
struct Cursor {
    decoder: Decoder,
    /// Next sample to feed, in decode order.
    next_sample: usize,
    /// Presentation index of the next picture the decoder will emit.
    next_pres: usize,
    /// Pictures already emitted but not yet asked for.
    pending: std::collections::VecDeque<(usize, RgbFrame)>,
    /// The decoder has been flushed at the end of the stream.
    drained: bool,
}

impl Index {
    /// The GOP (position in `syncs`) that holds decode index `d`.
    fn gop_of(&self, d: usize) -> usize {
        match self.syncs.binary_search(&d) {
            Ok(k) => k,
            Err(k) => k.saturating_sub(1),
        }
    }
}

pub struct Mp4Source {
    info: SourceInfo,
    index: std::sync::Arc<Index>,
    reader: BufReader<File>,
    cursor: Option<Cursor>,
    buf: Vec<u8>,
}

/// True when the file starts like an ISO media file (an `ftyp`, `moov`, `mdat`, `free` or `wide` box).
/// Files named `.mp4`/`.m4v`/`.mov` that do not are reported as bad MP4s.
///
/// # Errors
/// An I/O error naming the file, or [`SourceError::BadMp4`] for an `.mp4` without the signature.
pub fn looks_like_mp4(path: &Path) -> Result<bool, SourceError> {
    let mut head = [0u8; 12];
    let mut f =
        File::open(path).map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?;
    let n =
        f.read(&mut head).map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?;
    let is_iso =
        n >= 8 && matches!(&head[4..8], b"ftyp" | b"moov" | b"mdat" | b"free" | b"wide" | b"skip");
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let named_mp4 = matches!(ext.as_deref(), Some("mp4" | "m4v" | "mov"));
    if named_mp4 && !is_iso {
        return Err(SourceError::BadMp4 {
            path: path.to_path_buf(),
            reason: "the file does not start with an MP4 box (no 'ftyp'); it may be another format renamed to .mp4".into(),
        });
    }
    Ok(is_iso)
}

fn bad(path: &Path, reason: impl Into<String>) -> SourceError {
    SourceError::BadMp4 { path: path.to_path_buf(), reason: reason.into() }
}

/// The most samples an index holds (77 hours at 60 fps): with the file-size
/// bound below, it keeps every index table far below a gigabyte.
const MAX_SAMPLES: u64 = 1 << 24;
/// The largest sample read: no H.264 picture comes near it.
const MAX_SAMPLE_BYTES: u32 = 256 << 20;

/// Builds the sample index of `track` from its tables. Every count is checked
/// against the file's `len` bytes before anything is allocated, and every loop
/// is bounded by the sample count, so a damaged table costs an error, never a
/// hang or a huge allocation.
fn build_index(
    path: &Path,
    track: &Track,
    movie_timescale: u32,
    len: u64,
) -> Result<Index, SourceError> {
    let n64 = u64::from(track.sample_count);
    if n64 == 0 {
        return Err(SourceError::NoVideoFrames { path: path.to_path_buf() });
    }
    // Every sample holds at least a NAL length and a NAL header.
    if n64 > MAX_SAMPLES || n64 > len / 2 {
        return Err(bad(
            path,
            format!(
                "the size table (stsz) counts {n64} samples, more than a {len}-byte file holds"
            ),
        ));
    }
    let n = n64 as usize;
    // Sizes.
    let sizes: Vec<u32> = if track.sample_size != 0 {
        if n64 * u64::from(track.sample_size) > len {
            return Err(bad(
                path,
                format!(
                    "the size table (stsz) describes {n} samples of {} bytes, more than the file's {len} bytes",
                    track.sample_size
                ),
            ));
        }
        vec![track.sample_size; n]
    } else if track.sample_sizes.len() == n {
        track.sample_sizes.clone()
    } else {
        return Err(bad(path, "sample size table (stsz) is inconsistent"));
    };
    // Offsets from chunks: the stsc entry in force advances with the chunk number.
    let chunk_offsets = track
        .chunk_offsets
        .as_ref()
        .ok_or_else(|| bad(path, "no chunk offset table (stco/co64)"))?;
    let stsc = &track.stsc;
    if stsc.is_empty() {
        return Err(bad(path, "empty sample-to-chunk table (stsc)"));
    }
    let mut offsets = Vec::with_capacity(n);
    let mut entry = 0usize;
    for (ci, &chunk_off) in chunk_offsets.iter().enumerate() {
        if offsets.len() >= n {
            break;
        }
        let chunk_no = ci as u64 + 1;
        while stsc.get(entry + 1).is_some_and(|e| u64::from(e.0) <= chunk_no) {
            entry += 1;
        }
        let per_chunk = match stsc[entry] {
            (first, per) if u64::from(first) <= chunk_no => per as usize,
            _ => 0,
        };
        let mut off = chunk_off;
        for &size in sizes.iter().skip(offsets.len()).take(per_chunk) {
            offsets.push(off);
            off = off.saturating_add(u64::from(size));
        }
    }
    if offsets.len() != n {
        return Err(bad(
            path,
            format!("chunk tables describe {} samples, the size table {n}", offsets.len()),
        ));
    }
    // Decode times and composition offsets, each run clamped to the samples left.
    let mut dts = Vec::with_capacity(n);
    let mut t = 0i64;
    for &(count, delta) in &track.stts {
        for _ in 0..(count as usize).min(n - dts.len()) {
            dts.push(t);
            t = t.saturating_add(i64::from(delta));
        }
        if dts.len() == n {
            break;
        }
    }
    while dts.len() < n {
        dts.push(t);
    }
    let mut cts: Vec<i64> = dts.clone();
    if let Some(ctts) = &track.ctts {
        let mut i = 0usize;
        for &(count, offset) in ctts {
            let run = (count as usize).min(n - i);
            for c in &mut cts[i..i + run] {
                *c = c.saturating_add(offset);
            }
            i += run;
            if i == n {
                break;
            }
        }
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| (cts[i], i));
    // The edit list (ISO 14496-12 §8.6.6): the first edit that is not empty
    // shows the media from `media_time` for `segment_duration` (movie timescale);
    // frames outside it are decoded (as references) but never presented.
    let (first_shown, shown) = match &track.edits {
        Some(edits) => match edits.iter().find(|e| e.1 >= 0) {
            Some(&(segment_duration, media_time)) => {
                let media_scale = f64::from(track.media_timescale.max(1));
                let start = media_time as f64;
                let end = if segment_duration == 0 {
                    f64::INFINITY
                } else {
                    start
                        + segment_duration as f64 * media_scale / f64::from(movie_timescale.max(1))
                };
                let visible = |d: &usize| {
                    let t = cts[*d] as f64;
                    t >= start - 0.5 && t < end - 0.5
                };
                match (order.iter().position(visible), order.iter().rposition(visible)) {
                    (Some(a), Some(b)) => (a, b + 1 - a),
                    _ => return Err(SourceError::NoVideoFrames { path: path.to_path_buf() }),
                }
            }
            None => (0, n),
        },
        None => (0, n),
    };
    let mut pres = vec![0usize; n];
    for (p, &d) in order.iter().enumerate() {
        pres[d] = p;
    }
    let mut is_sync = vec![track.stss.is_none(); n];
    for &e in track.stss.iter().flatten() {
        if let Some(s) = (e as usize).checked_sub(1).and_then(|i| is_sync.get_mut(i)) {
            *s = true;
        }
    }
    let samples: Vec<Sample> = (0..n)
        .map(|i| Sample { offset: offsets[i], size: sizes[i], is_sync: is_sync[i], pres: pres[i] })
        .collect();
    let syncs: Vec<usize> = (0..n).filter(|&i| samples[i].is_sync).collect();
    if syncs.first() != Some(&0) {
        return Err(bad(path, "the first sample is not a sync sample"));
    }
    let avcc = track.avcc.as_ref().ok_or_else(|| SourceError::NoVideoTrack {
        path: path.to_path_buf(),
        reason: "the track has no avc1 sample description".into(),
    })?;
    if let Some(sps) = avcc.sps.first()
        && let Some(format) = unsupported_format(sps)
    {
        return Err(SourceError::UnsupportedH264 { path: path.to_path_buf(), format });
    }
    let mut headers = Vec::new();
    for nal in avcc.sps.iter().chain(&avcc.pps) {
        headers.extend_from_slice(&[0, 0, 0, 1]);
        headers.extend_from_slice(nal);
    }
    // The display matrix [a b; c d] (16.16) turns the picture by atan2(b, a) in its
    // own convention; as clockwise quarter turns on screen this is the way the
    // ffmpeg CLI and players turn it (tests/sources.rs compares the two).
    let (a, b) = (track.matrix[0], track.matrix[1]);
    let degrees = f64::from(b).atan2(f64::from(a)).to_degrees().rem_euclid(360.0);
    let quarter_turns = ((degrees / 90.0).round() as u32) % 4;
    Ok(Index {
        samples,
        decode_of_pres: order,
        syncs,
        headers,
        nal_length_size: avcc.length_size,
        quarter_turns,
        first_shown,
        shown,
    })
}

/// Reads the bits of an RBSP (emulation-prevention bytes removed).
struct Bits {
    data: Vec<u8>,
    pos: usize,
}

impl Bits {
    fn new(nal: &[u8]) -> Self {
        let mut data = Vec::with_capacity(nal.len());
        let mut zeros = 0;
        for &b in nal {
            if zeros >= 2 && b == 3 {
                zeros = 0;
                continue;
            }
            zeros = if b == 0 { zeros + 1 } else { 0 };
            data.push(b);
        }
        Self { data, pos: 0 }
    }

    fn bit(&mut self) -> Option<u32> {
        let byte = *self.data.get(self.pos / 8)?;
        let b = (byte >> (7 - self.pos % 8)) & 1;
        self.pos += 1;
        Some(u32::from(b))
    }

    fn bits(&mut self, n: u32) -> Option<u32> {
        (0..n).try_fold(0u32, |v, _| Some((v << 1) | self.bit()?))
    }

    /// Exp-Golomb ue(v).
    fn ue(&mut self) -> Option<u32> {
        let mut zeros = 0;
        while self.bit()? == 0 {
            zeros += 1;
            if zeros > 31 {
                return None;
            }
        }
        Some((1u32 << zeros) - 1 + self.bits(zeros)?)
    }
}

/// The format of an SPS that openh264 cannot decode ("High 4:2:2 10-bit"), or
/// `None` for 8-bit 4:2:0 (or an SPS too short to tell: the decoder then says).
/// H.264 §7.3.2.1.1: profile_idc, constraint flags, level_idc, seq_parameter_set_id,
/// then for the high profiles chroma_format_idc and the luma and chroma bit depths.
fn unsupported_format(sps: &[u8]) -> Option<String> {
    let mut b = Bits::new(sps.get(1..)?);
    let profile = b.bits(8)?;
    b.bits(16)?;
    b.ue()?;
    if !matches!(profile, 100 | 110 | 122 | 244 | 44 | 83 | 86 | 118 | 128 | 138 | 139 | 134 | 135)
    {
        return None;
    }
    let chroma = b.ue()?;
    if chroma == 3 {
        b.bit()?;
    }
    // ue(v) reaches 2^32 − 2: saturate rather than wrap.
    let (luma_bits, chroma_bits) = (b.ue()?.saturating_add(8), b.ue()?.saturating_add(8));
    if chroma == 1 && luma_bits == 8 && chroma_bits == 8 {
        return None;
    }
    let sampling = match chroma {
        0 => "monochrome 4:0:0",
        1 => "4:2:0",
        2 => "4:2:2",
        _ => "4:4:4",
    };
    Some(format!("{sampling} {luma_bits}-bit"))
}

impl Mp4Source {
    /// Opens an MP4 and indexes its first H.264 video track. Decodes the first
    /// frame to learn the picture size and to fail early on a broken stream.
    ///
    /// # Errors
    /// [`SourceError`] naming the file: not an MP4, truncated, no H.264 track, undecodable.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let file = File::open(path)
            .map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?;
        let size = file
            .metadata()
            .map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?
            .len();
        let mut reader = BufReader::new(file);
        let movie = mp4_boxes::read_movie(&mut reader, size).map_err(|e| bad(path, e))?;
        if movie.fragmented {
            return Err(bad(
                path,
                "fragmented MP4 is not supported; remux it with `ffmpeg -i IN -c copy OUT.mp4`",
            ));
        }
        let mut tracks: Vec<&Track> = movie.tracks.iter().collect();
        tracks.sort_by_key(|t| t.id);
        let Some(track) = tracks.into_iter().find(|t| &t.handler == b"vide") else {
            return Err(SourceError::NoVideoTrack {
                path: path.to_path_buf(),
                reason: "the file has no video track".into(),
            });
        };
        if track.codec.as_ref() != Some(b"avc1") {
            return Err(SourceError::NoVideoTrack {
                path: path.to_path_buf(),
                reason: "the video track is not H.264".into(),
            });
        }
        let index = build_index(path, track, movie.timescale, size)?;
        let last = index.samples.iter().map(|s| s.offset + u64::from(s.size)).max().unwrap_or(0);
        if last > size {
            return Err(bad(
                path,
                format!(
                    "the file is truncated: samples run to byte {last} but the file has {size} bytes"
                ),
            ));
        }
        let timescale = f64::from(track.media_timescale.max(1));
        let duration = track.media_duration as f64 / timescale;
        let fps = if duration > 0.0 { index.samples.len() as f64 / duration } else { 0.0 };
        let frames = index.shown;
        let file = File::open(path)
            .map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?;
        let mut source = Self {
            info: SourceInfo {
                path: path.to_path_buf(),
                frames,
                fps,
                width: 0,
                height: 0,
                backend: "openh264",
                study: None,
            },
            index: std::sync::Arc::new(index),
            reader: BufReader::with_capacity(1 << 20, file),
            cursor: None,
            buf: Vec::new(),
        };
        let first = source.frame(0)?;
        source.info.width = first.width;
        source.info.height = first.height;
        Ok(source)
    }

    /// A decoding error at presentation frame `frame` of the media, named as
    /// the source's own frame (after the edit list).
    fn decode_error(&self, frame: usize, reason: impl std::fmt::Display) -> SourceError {
        let frame = frame.saturating_sub(self.index.first_shown);
        SourceError::Decode { path: self.info.path.clone(), frame, reason: reason.to_string() }
    }

    /// Restarts the decoder at the sync sample that precedes frame `pres`.
    fn seek_to(&mut self, pres: usize) -> Result<(), SourceError> {
        let d = self.index.decode_of_pres[pres];
        let g = self.index.syncs[self.index.gop_of(d)];
        let config = DecoderConfig::new().flush_after_decode(Flush::NoFlush);
        let mut decoder = Decoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| self.decode_error(pres, e))?;
        decoder.decode(&self.index.headers).map_err(|e| self.decode_error(pres, e))?;
        self.cursor = Some(Cursor {
            decoder,
            next_sample: g,
            next_pres: self.index.samples[g].pres,
            pending: Default::default(),
            drained: false,
        });
        Ok(())
    }

    /// Feeds samples until the decoder has emitted frame `target`.
    fn advance_to(&mut self, target: usize) -> Result<RgbFrame, SourceError> {
        let mut cur =
            self.cursor.take().ok_or_else(|| self.decode_error(target, "decoder not started"))?;
        let result = self.advance_cursor(&mut cur, target);
        if result.is_ok() {
            self.cursor = Some(cur);
        }
        result
    }

    fn advance_cursor(&mut self, cur: &mut Cursor, target: usize) -> Result<RgbFrame, SourceError> {
        let n = self.index.samples.len();
        loop {
            while cur.pending.front().is_some_and(|(p, _)| *p < target) {
                cur.pending.pop_front();
            }
            if cur.pending.front().is_some_and(|(p, _)| *p == target)
                && let Some((_, f)) = cur.pending.pop_front()
            {
                return Ok(f);
            }
            if cur.drained {
                return Err(
                    self.decode_error(target, "the stream ended before this frame was decoded")
                );
            }
            let emitted: Vec<RgbFrame> = if cur.next_sample >= n {
                // End of stream: drain what the decoder still holds.
                cur.drained = true;
                let frames =
                    cur.decoder.flush_remaining().map_err(|e| self.decode_error(target, e))?;
                frames.iter().map(to_rgb).collect()
            } else {
                let i = cur.next_sample;
                cur.next_sample += 1;
                let packet =
                    read_annex_b(&mut self.reader, &mut self.buf, &self.index, i, &self.info.path)
                        // A length field past the sample's end is a damaged packet, not a damaged file.
                        .map_err(|e| match e {
                            SourceError::BadMp4 { reason, .. } if reason.contains("NAL unit") => {
                                self.decode_error(target, reason)
                            }
                            e => e,
                        })?;
                let options = DecodeOptions::new().flush_after_decode(Flush::NoFlush);
                match cur.decoder.decode_with_options(&packet, options) {
                    // Pictures before the target need no colour conversion.
                    Ok(Some(_)) if cur.next_pres < target => {
                        vec![RgbFrame { width: 0, height: 0, data: Vec::new() }]
                    }
                    Ok(Some(yuv)) => vec![to_rgb(&yuv)],
                    Ok(None) => Vec::new(),
                    Err(e) => return Err(self.decode_error(target, e)),
                }
            };
            for f in emitted {
                cur.pending.push_back((cur.next_pres, f));
                cur.next_pres += 1;
            }
        }
    }
}

/// Reads sample `i` and rewrites its length-prefixed NAL units as Annex B.
fn read_annex_b(
    reader: &mut BufReader<File>,
    buf: &mut Vec<u8>,
    index: &Index,
    i: usize,
    path: &Path,
) -> Result<Vec<u8>, SourceError> {
    let s = index.samples[i];
    if s.size > MAX_SAMPLE_BYTES {
        return Err(bad(
            path,
            format!("sample {i} claims {} bytes of NAL units, more than any picture holds", s.size),
        ));
    }
    buf.resize(s.size as usize, 0);
    reader
        .seek(SeekFrom::Start(s.offset))
        .and_then(|_| reader.read_exact(buf))
        .map_err(|e| bad(path, format!("cannot read sample {i}: {e}")))?;
    let ls = index.nal_length_size;
    let mut out = Vec::with_capacity(buf.len() + 16);
    let mut p = 0usize;
    while p + ls <= buf.len() {
        let len = buf[p..p + ls].iter().fold(0usize, |a, &b| (a << 8) | usize::from(b));
        p += ls;
        let end = p
            .checked_add(len)
            .filter(|&e| e <= buf.len())
            .ok_or_else(|| bad(path, format!("sample {i} has a NAL unit running past its end")))?;
        out.extend_from_slice(&[0, 0, 0, 1]);
        out.extend_from_slice(&buf[p..end]);
        p = end;
    }
    Ok(out)
}

fn to_rgb(yuv: &openh264::decoder::DecodedYUV<'_>) -> RgbFrame {
    let (w, h) = yuv.dimensions();
    let mut data = vec![0u8; w * h * 3];
    yuv.write_rgb8(&mut data);
    RgbFrame { width: w, height: h, data }
}

impl FrameSource for Mp4Source {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn frame(&mut self, shown: usize) -> Result<RgbFrame, SourceError> {
        self.check_index(shown)?;
        // Presentation frame `index` of the media is frame `shown` of the edit.
        let index = shown + self.index.first_shown;
        let d = self.index.decode_of_pres[index];
        let reuse = self.cursor.as_ref().is_some_and(|c| {
            let pending = c.pending.iter().any(|(p, _)| *p == index);
            let ahead = index >= c.next_pres;
            // Within the GOP being decoded, or the very next frame: keep decoding.
            let fed_gop = self.index.gop_of(c.next_sample.saturating_sub(1));
            pending || (ahead && (index == c.next_pres || self.index.gop_of(d) <= fed_gop))
        });
        if !reuse {
            self.seek_to(index)?;
        }
        let mut frame = self.advance_to(index)?;
        if frame.data.is_empty() {
            return Err(self.decode_error(index, "no picture"));
        }
        if self.index.quarter_turns != 0 {
            frame = frame.rotated_cw(self.index.quarter_turns);
        }
        if self.info.width != 0
            && (frame.width != self.info.width || frame.height != self.info.height)
        {
            return Err(self.decode_error(
                index,
                format!("picture size changed to {}x{}", frame.width, frame.height),
            ));
        }
        Ok(frame)
    }

    fn chunk_starts(&self) -> Vec<usize> {
        let first = self.index.first_shown;
        let mut starts: Vec<usize> = self
            .index
            .syncs
            .iter()
            .map(|&d| self.index.samples[d].pres)
            .filter(|&p| p > first && p < first + self.index.shown)
            .map(|p| p - first)
            .collect();
        starts.insert(0, 0);
        starts
    }

    fn reopen(&self) -> Result<Box<dyn FrameSource>, SourceError> {
        let file = File::open(&self.info.path)
            .map_err(|e| SourceError::Io { path: self.info.path.clone(), source: e })?;
        Ok(Box::new(Self {
            info: self.info.clone(),
            index: self.index.clone(),
            reader: BufReader::with_capacity(1 << 20, file),
            cursor: None,
            buf: Vec::new(),
        }))
    }
}
