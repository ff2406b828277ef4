//! H.264 through openh264 behind our own sample index, for MP4 (samples of
//! length-prefixed NAL units, [`super::mp4`]) and for the Annex-B streams of
//! DICOM video ([`annexb`], [`super::dicom`]).
//!
//! Frame `n` is the n-th sample in presentation order. To read it, the decoder
//! restarts at the last sync sample at or before it in decode order and decodes
//! forward; with B-frames the decoder emits pictures in presentation order, so
//! the k-th picture out is the k-th frame of the GOP.
//!
//! A GOP starts only at an IDR picture (and at the first sample). An MP4's
//! sync-sample table may also list pictures a decoder cannot start from
//! exactly: muxers mark the recovery points of intra refresh (P-pictures whose
//! intra column sweeps the image over the following frames) and the I-pictures
//! of an open GOP as sync samples. Started at such a point, openh264 stopped
//! with an error on an intra-refresh recording, and where a decoder goes on
//! it shows pictures it could not reconstruct; such a sync sample joins the
//! GOP before it.

pub mod annexb;
pub(crate) mod bits;
pub mod yuv;

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};

use openh264::OpenH264API;
use openh264::decoder::{DecodeOptions, Decoder, DecoderConfig, Flush};
use openh264::formats::YUVSource;

use self::yuv::{Colour, Yuv420, yuv420_to_gray, yuv420_to_rgb24};
use super::source::{FrameSource, SourceError, SourceInfo};
use crate::pipeline::frame::{GrayPlane, RgbFrame};

/// The largest sample read: no H.264 picture comes near it.
const MAX_SAMPLE_BYTES: u32 = 256 << 20;

/// A piece of an Annex-B stream stored contiguously in the file (a DICOM fragment).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Fragment {
    /// Offset of the piece in the stream.
    pub stream_start: u64,
    /// Offset of the piece in the file.
    pub file_offset: u64,
    pub len: u64,
}

/// How the bytes of a sample are stored.
#[derive(Clone, Debug)]
pub(crate) enum Packets {
    /// NAL units with big-endian length prefixes of this many bytes, at file offsets (MP4 `avcC`).
    LengthPrefixed(usize),
    /// Annex-B access units at stream offsets; the stream is these pieces of the file, in order.
    AnnexB(Vec<Fragment>),
}

/// One sample of the video track, in decode order.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Sample {
    /// Where the sample starts: a file offset (MP4) or a stream offset (Annex B).
    pub offset: u64,
    pub size: u32,
    pub is_sync: bool,
    /// Presentation index of this sample.
    pub pres: usize,
}

/// The per-track index: samples in decode order and the decode index of each presentation index.
#[derive(Clone, Debug)]
pub(crate) struct Index {
    pub samples: Vec<Sample>,
    pub decode_of_pres: Vec<usize>,
    /// Decode indices of sync samples, ascending.
    pub syncs: Vec<usize>,
    /// SPS and PPS in Annex B form, fed at every decoder restart.
    pub headers: Vec<u8>,
    /// How the samples' bytes are laid out in the file.
    pub packets: Packets,
    /// Clockwise quarter turns of the track's display matrix (tkhd): frames are
    /// turned as a player shows them.
    pub quarter_turns: u32,
    /// The presentation frames the edit list shows: `shown` from `first_shown`.
    /// Frame i of the source is presentation frame `first_shown + i`.
    pub first_shown: usize,
    pub shown: usize,
    /// The picture size the SPS codes, before any turn (`None`: the SPS does
    /// not tell, and the first frame is decoded to learn it).
    pub size: Option<(usize, usize)>,
    /// The YUV → RGB conversion ffmpeg would apply (the SPS's VUI, then the container's `colr`).
    pub colour: Colour,
    /// The stream has B-pictures: MP4 frames out of decode order, or an Annex-B
    /// picture whose first slice is a B slice. openh264 then decodes some
    /// macroblocks a level or so off ffmpeg's ([`H264Source::has_b_frames`]).
    pub b_frames: bool,
}

/// Decoder state between reads.
struct Cursor {
    decoder: Decoder,
    /// Next sample to feed, in decode order.
    next_sample: usize,
    /// Presentation index of the next picture the decoder will emit.
    next_pres: usize,
    /// Pictures already emitted but not yet asked for; `None` for one before
    /// the frame asked for, which was not converted.
    pending: std::collections::VecDeque<(usize, Option<Picture>)>,
    /// The decoder has been flushed at the end of the stream.
    drained: bool,
    /// Pictures fed and not yet emitted: a decoder with an output delay (a VUI
    /// that allows reordering, even without B-frames) still holds them.
    held: usize,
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

/// What a picture is converted to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Want {
    Rgb,
    /// OpenCV gray straight from the YUV ([`yuv420_to_gray`]).
    Gray,
}

/// A decoded picture as it was converted.
enum Picture {
    Rgb(RgbFrame),
    Gray(GrayPlane),
}

/// H.264 frames with frame-exact random access, decoded by openh264.
pub struct H264Source {
    info: SourceInfo,
    index: std::sync::Arc<Index>,
    /// Unbuffered: each sample is one seek and one read of its own size (a
    /// buffer would be refilled whole after every seek).
    reader: File,
    cursor: Option<Cursor>,
    buf: Vec<u8>,
    /// Buffers handed back through [`FrameSource::frame_into`] and
    /// [`FrameSource::gray_into`], converted into again: a fresh frame-sized
    /// buffer costs a page fault per 4 KiB.
    spare: Vec<Vec<u8>>,
    /// Per GOP (one entry a sync sample), whether its sync sample starts with
    /// an IDR picture (a decoder may be kept across a seek only to one), once read.
    idr: Vec<Option<bool>>,
    /// The container marks as sync samples pictures that are not IDR (left
    /// out of the GOP starts).
    non_idr_syncs: bool,
}

impl H264Source {
    /// A source over `index` of the file at `info.path`. The picture size is
    /// the SPS's, and no frame is decoded until one is read, so that the
    /// passes' decoders all start at once on their own threads (a decoder's
    /// set-up and first picture, 8–10 ms at 640×512, cost as much as four or
    /// five frames after them).
    /// Where the SPS does not tell the size, the first frame is decoded to
    /// learn it and kept for the first read.
    ///
    /// # Errors
    /// [`SourceError`] naming the file when it cannot be read, or decoded
    /// where the first frame is.
    pub(crate) fn new(mut info: SourceInfo, mut index: Index) -> Result<Self, SourceError> {
        let mut file = File::open(&info.path)
            .map_err(|e| SourceError::Io { path: info.path.clone(), source: e })?;
        info.frames = index.shown;
        let marked = index.syncs.len();
        let idr = match index.packets {
            Packets::LengthPrefixed(ls) => {
                let first_is_idr = first_picture_nal(&mut file, &index, 0, ls) == Some(5);
                let syncs = std::mem::take(&mut index.syncs);
                index.syncs = syncs
                    .into_iter()
                    .filter(|&d| d == 0 || first_picture_nal(&mut file, &index, d, ls) == Some(5))
                    .collect();
                let mut idr = vec![Some(true); index.syncs.len()];
                if let Some(first) = idr.first_mut() {
                    *first = Some(first_is_idr);
                }
                idr
            }
            // An Annex-B index counts only IDR pictures as sync samples.
            Packets::AnnexB(_) => vec![None; index.syncs.len()],
        };
        let non_idr_syncs = index.syncs.len() < marked;
        let mut source = Self {
            info,
            index: std::sync::Arc::new(index),
            reader: file,
            cursor: None,
            buf: Vec::new(),
            spare: Vec::new(),
            idr,
            non_idr_syncs,
        };
        let (width, height) = match source.index.size {
            Some(size) => size,
            None => {
                let first = source.picture(0, Want::Rgb)?;
                let size = match &first {
                    Picture::Rgb(f) => (f.width, f.height),
                    Picture::Gray(g) => (g.width, g.height),
                };
                // The picture waits for the first read, so that a pass from
                // frame 0 does not decode it again.
                let index = source.index.first_shown;
                if let Some(cursor) = source.cursor.as_mut() {
                    cursor.pending.push_front((index, Some(first)));
                }
                size
            }
        };
        // The size a player shows, after the track's quarter turns.
        (source.info.width, source.info.height) =
            if source.index.quarter_turns % 2 == 1 { (height, width) } else { (width, height) };
        Ok(source)
    }

    /// A decoding error at presentation frame `frame` of the media, named as
    /// the source's own frame (after the edit list).
    fn decode_error(&self, frame: usize, reason: impl std::fmt::Display) -> SourceError {
        let frame = frame.saturating_sub(self.index.first_shown);
        SourceError::Decode { path: self.info.path.clone(), frame, reason: reason.to_string() }
    }

    /// Restarts the decoder at the sync sample that precedes frame `pres`.
    ///
    /// The decoder in use is kept when the sync sample is an IDR picture, which
    /// empties the decoder's references, and no picture waits in it (no
    /// B-frames, every picture fed emitted: [`Cursor::held`], not flushed, no
    /// error since: an error drops the cursor); a new decoder would allocate
    /// and clear its picture buffers again, the larger part of a seek's cost.
    /// The same IDR fed twice in a row decodes as the same picture
    /// (`tests/sources.rs`).
    fn seek_to(&mut self, pres: usize) -> Result<(), SourceError> {
        let d = self.index.decode_of_pres[pres];
        let gop = self.index.gop_of(d);
        let g = self.index.syncs[gop];
        let reusable = !self.index.b_frames
            && self.cursor.as_ref().is_some_and(|c| !c.drained && c.held == 0)
            && self.sync_is_idr(gop);
        let decoder = match self.cursor.take() {
            Some(c) if reusable => c.decoder,
            _ => {
                let config = DecoderConfig::new().flush_after_decode(Flush::NoFlush);
                let mut decoder = Decoder::with_api_config(OpenH264API::from_source(), config)
                    .map_err(|e| self.decode_error(pres, e))?;
                decoder.decode(&self.index.headers).map_err(|e| self.decode_error(pres, e))?;
                decoder
            }
        };
        self.cursor = Some(Cursor {
            decoder,
            next_sample: g,
            next_pres: self.index.samples[g].pres,
            pending: Default::default(),
            drained: false,
            held: 0,
        });
        Ok(())
    }

    /// Whether GOP `gop`'s sync sample starts with an IDR picture, read once
    /// (the seek then feeds the same sample again, to the decoder). An
    /// unreadable sample counts as not IDR: the seek takes a fresh decoder.
    fn sync_is_idr(&mut self, gop: usize) -> bool {
        if let Some(known) = self.idr[gop] {
            return known;
        }
        let idr = read_packet(&mut self.reader, &mut self.buf, &self.index, self.index.syncs[gop])
            .is_ok_and(|au| starts_with_idr(&au));
        self.idr[gop] = Some(idr);
        idr
    }

    /// Feeds samples until the decoder has emitted frame `target`, converted as `want`.
    fn advance_to(&mut self, target: usize, want: Want) -> Result<Option<Picture>, SourceError> {
        let mut cur =
            self.cursor.take().ok_or_else(|| self.decode_error(target, "decoder not started"))?;
        let result = self.advance_cursor(&mut cur, target, want);
        if result.is_ok() {
            self.cursor = Some(cur);
        }
        result
    }

    fn advance_cursor(
        &mut self,
        cur: &mut Cursor,
        target: usize,
        want: Want,
    ) -> Result<Option<Picture>, SourceError> {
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
            let emitted: Vec<Option<Picture>> =
                if cur.next_sample >= n {
                    // End of stream: drain what the decoder still holds.
                    cur.drained = true;
                    let frames =
                        cur.decoder.flush_remaining().map_err(|e| self.decode_error(target, e))?;
                    let colour = self.index.colour;
                    frames
                        .iter()
                        .map(|f| {
                            convert(f, colour, want, self.spare.pop().unwrap_or_default()).map(Some)
                        })
                        .collect::<Result<_, _>>()
                        .map_err(|e| self.decode_error(target, e))?
                } else {
                    let i = cur.next_sample;
                    cur.next_sample += 1;
                    let packet = read_packet(&mut self.reader, &mut self.buf, &self.index, i)
                        .map_err(|e| match e {
                            PacketError::Read(e) => {
                                SourceError::Io { path: self.info.path.clone(), source: e }
                            }
                            // A length field past the sample's end is a damaged packet, not a damaged file.
                            PacketError::Damaged(reason) => self.decode_error(target, reason),
                        })?;
                    cur.held += 1;
                    let options = DecodeOptions::new().flush_after_decode(Flush::NoFlush);
                    let decoded = cur.decoder.decode_with_options(&packet, options);
                    if matches!(decoded, Ok(Some(_))) {
                        cur.held = cur.held.saturating_sub(1);
                    }
                    match decoded {
                        // Pictures before the target need no colour conversion.
                        Ok(Some(_)) if cur.next_pres < target => vec![None],
                        Ok(Some(yuv)) => vec![Some(
                            convert(
                                &yuv,
                                self.index.colour,
                                want,
                                self.spare.pop().unwrap_or_default(),
                            )
                            .map_err(|e| self.decode_error(target, e))?,
                        )],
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

enum PacketError {
    Read(std::io::Error),
    Damaged(String),
}

/// Reads sample `i` as an Annex-B access unit.
fn read_packet(
    reader: &mut File,
    buf: &mut Vec<u8>,
    index: &Index,
    i: usize,
) -> Result<Vec<u8>, PacketError> {
    let s = index.samples[i];
    if s.size > MAX_SAMPLE_BYTES {
        return Err(PacketError::Damaged(format!(
            "sample {i} claims {} bytes of NAL units, more than any picture holds",
            s.size
        )));
    }
    let read_err = |e: std::io::Error| {
        PacketError::Read(std::io::Error::new(e.kind(), format!("sample {i}: {e}")))
    };
    match &index.packets {
        Packets::LengthPrefixed(ls) => {
            buf.resize(s.size as usize, 0);
            reader
                .seek(SeekFrom::Start(s.offset))
                .and_then(|_| reader.read_exact(buf))
                .map_err(read_err)?;
            length_prefixed_to_annex_b(buf, *ls).ok_or_else(|| {
                PacketError::Damaged(format!("sample {i} has a NAL unit running past its end"))
            })
        }
        Packets::AnnexB(fragments) => {
            let mut out = vec![0u8; s.size as usize];
            let (start, end) = (s.offset, s.offset + u64::from(s.size));
            let first = fragments.partition_point(|f| f.stream_start + f.len <= start);
            let mut filled = 0usize;
            for f in fragments.iter().skip(first).take_while(|f| f.stream_start < end) {
                let from = start.max(f.stream_start);
                let to = end.min(f.stream_start + f.len);
                let n = (to - from) as usize;
                reader
                    .seek(SeekFrom::Start(f.file_offset + (from - f.stream_start)))
                    .and_then(|_| reader.read_exact(&mut out[filled..filled + n]))
                    .map_err(read_err)?;
                filled += n;
            }
            if filled != out.len() {
                return Err(PacketError::Damaged(format!(
                    "sample {i} runs past the end of the stream"
                )));
            }
            Ok(out)
        }
    }
}

/// Rewrites length-prefixed NAL units as Annex B; `None` when a length runs past the end.
fn length_prefixed_to_annex_b(buf: &[u8], ls: usize) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(buf.len() + 16);
    let mut p = 0usize;
    while p + ls <= buf.len() {
        let len = buf[p..p + ls].iter().fold(0usize, |a, &b| (a << 8) | usize::from(b));
        p += ls;
        let end = p.checked_add(len).filter(|&e| e <= buf.len())?;
        out.extend_from_slice(&[0, 0, 0, 1]);
        out.extend_from_slice(&buf[p..end]);
        p = end;
    }
    Some(out)
}

/// The type (1–5) of the first picture NAL unit of MP4 sample `i`, NAL units
/// of `ls`-byte lengths, read one NAL header at a time (a sync sample's
/// slices are most of its bytes, and a long recording has thousands); `None`
/// when the sample holds none or cannot be read.
fn first_picture_nal(reader: &mut File, index: &Index, i: usize, ls: usize) -> Option<u8> {
    let s = index.samples.get(i)?;
    let end = s.offset.checked_add(u64::from(s.size))?;
    let mut head = [0u8; 5];
    let head = head.get_mut(..ls + 1)?;
    let mut at = s.offset;
    while at.checked_add(head.len() as u64)? <= end {
        reader.seek(SeekFrom::Start(at)).ok()?;
        reader.read_exact(head).ok()?;
        let len = head[..ls].iter().fold(0u64, |a, &b| (a << 8) | u64::from(b));
        let t = head[ls] & 0x1f;
        if (1..=5).contains(&t) {
            return Some(t);
        }
        at = at.checked_add(ls as u64)?.checked_add(len)?;
    }
    None
}

/// True when the first picture NAL unit of an Annex-B access unit is an IDR slice.
fn starts_with_idr(au: &[u8]) -> bool {
    let mut i = 0;
    while i + 3 < au.len() {
        if au[i..i + 3] == [0, 0, 1] {
            let t = au[i + 3] & 0x1f;
            if (1..=5).contains(&t) {
                return t == 5;
            }
            i += 3;
        } else {
            i += 1;
        }
    }
    false
}

/// A decoded picture in RGB, converted as the ffmpeg CLI converts it
/// ([`yuv`]), or in the gray of that RGB, into the buffer `data`.
fn convert(
    pic: &openh264::decoder::DecodedYUV<'_>,
    colour: Colour,
    want: Want,
    mut data: Vec<u8>,
) -> Result<Picture, yuv::YuvError> {
    let (width, height) = pic.dimensions();
    let (y_stride, uv_stride, _) = pic.strides();
    let planes = Yuv420 { y: pic.y(), u: pic.u(), v: pic.v(), y_stride, uv_stride, width, height };
    let channels = if want == Want::Rgb { 3 } else { 1 };
    // Every byte is written below: a recycled buffer of the right size is not cleared first.
    if data.len() != width * height * channels {
        data.clear();
        data.resize(width * height * channels, 0);
    }
    Ok(match want {
        Want::Rgb => {
            yuv420_to_rgb24(&planes, colour, &mut data)?;
            Picture::Rgb(RgbFrame { width, height, data })
        }
        Want::Gray => {
            yuv420_to_gray(&planes, colour, &mut data)?;
            Picture::Gray(GrayPlane { width, height, data })
        }
    })
}

impl H264Source {
    /// Frame `shown` of the edit, converted as `want` (a picture already
    /// converted otherwise may come back as it is), its size checked.
    fn picture(&mut self, shown: usize, want: Want) -> Result<Picture, SourceError> {
        self.check_index(shown)?;
        // Presentation frame `index` of the media is frame `shown` of the edit.
        let index = shown + self.index.first_shown;
        let d = self.index.decode_of_pres[index];
        let reuse = self.cursor.as_ref().is_some_and(|c| {
            // A gray picture cannot give RGB back.
            let pending = c.pending.iter().any(|(p, pic)| {
                *p == index
                    && match pic {
                        Some(Picture::Rgb(_)) => true,
                        Some(Picture::Gray(_)) => want == Want::Gray,
                        None => false,
                    }
            });
            let ahead = index >= c.next_pres;
            // Within the GOP being decoded, or the very next frame: keep decoding.
            let fed_gop = self.index.gop_of(c.next_sample.saturating_sub(1));
            pending || (ahead && (index == c.next_pres || self.index.gop_of(d) <= fed_gop))
        });
        if !reuse {
            self.seek_to(index)?;
        }
        let Some(picture) = self.advance_to(index, want)? else {
            return Err(self.decode_error(index, "no picture"));
        };
        let (width, height) = match &picture {
            Picture::Rgb(f) => (f.width, f.height),
            Picture::Gray(g) => (g.width, g.height),
        };
        // The size is the picture's before any turn, as `info` holds it after.
        let (want_w, want_h) = if self.index.quarter_turns % 2 == 1 {
            (self.info.height, self.info.width)
        } else {
            (self.info.width, self.info.height)
        };
        if want_w != 0 && (width != want_w || height != want_h) {
            return Err(
                self.decode_error(index, format!("picture size changed to {width}x{height}"))
            );
        }
        Ok(picture)
    }

    /// Keeps a buffer handed back for the next conversion.
    fn recycle(&mut self, data: Vec<u8>) {
        if data.capacity() > 0 && self.spare.len() < 4 {
            self.spare.push(data);
        }
    }

    /// Whether the stream has B-pictures. openh264's YUV equals ffmpeg's on
    /// streams without them; with them, its deblocking of some direct-predicted
    /// macroblocks in B-pictures differs by a few levels (measured on x264
    /// streams: none with `direct=none` or no deblocking), so the colour
    /// conversion alone cannot make its frames ffmpeg's.
    #[must_use]
    pub fn has_b_frames(&self) -> bool {
        self.index.b_frames
    }

    /// Whether the container marks as sync samples pictures that are not IDR
    /// (intra refresh's recovery points, an open GOP's I-pictures): a decoder
    /// that starts at them, as the ffmpeg CLI's seek does, shows pictures it
    /// could not reconstruct. [`FrameSource::chunk_starts`] holds only IDR
    /// pictures.
    #[must_use]
    pub fn has_non_idr_syncs(&self) -> bool {
        self.non_idr_syncs
    }

    /// The YUV → RGB conversion applied to this stream's pictures.
    #[must_use]
    pub fn colour(&self) -> Colour {
        self.index.colour
    }
}

impl FrameSource for H264Source {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn frame(&mut self, shown: usize) -> Result<RgbFrame, SourceError> {
        match self.picture(shown, Want::Rgb)? {
            Picture::Rgb(frame) if self.index.quarter_turns != 0 => {
                Ok(frame.rotated_cw(self.index.quarter_turns))
            }
            Picture::Rgb(frame) => Ok(frame),
            // A gray picture is reused only for a gray request; should one come
            // back here all the same, it is an error, not a panic.
            Picture::Gray(_) => {
                Err(self.decode_error(shown + self.index.first_shown, "no RGB picture"))
            }
        }
    }

    fn frame_into(&mut self, index: usize, dst: &mut RgbFrame) -> Result<(), SourceError> {
        self.recycle(std::mem::take(&mut dst.data));
        *dst = self.frame(index)?;
        Ok(())
    }

    fn gray_into(&mut self, index: usize, dst: &mut GrayPlane) -> Result<(), SourceError> {
        // A turned track turns its RGB frames; its gray comes from those.
        if self.index.quarter_turns != 0 {
            crate::pipeline::segment::gray_into(&self.frame(index)?, dst);
            return Ok(());
        }
        self.recycle(std::mem::take(&mut dst.data));
        match self.picture(index, Want::Gray)? {
            Picture::Gray(gray) => *dst = gray,
            // A picture the end-of-stream flush converted for an RGB request.
            Picture::Rgb(frame) => crate::pipeline::segment::gray_into(&frame, dst),
        }
        Ok(())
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
            reader: file,
            cursor: None,
            buf: Vec::new(),
            spare: Vec::new(),
            idr: self.idr.clone(),
            non_idr_syncs: self.non_idr_syncs,
        }))
    }
}
