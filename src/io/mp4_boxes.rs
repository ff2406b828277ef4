//! The ISO BMFF boxes (ISO 14496-12) that index an MP4's video: the movie
//! header, each track's header, edit list, media header, handler, sample
//! description (avc1/avcC) and sample tables.
//!
//! Replaces the `mp4` crate's header parsing, which the fuzz suite
//! (`tests/fuzz_parsers.rs`) drove into multi-second loops and allocations of
//! gigabytes from a few changed bytes (as signalapp/mp4san#4 reported). Here
//! every box must lie inside its parent and the file, the `moov` is read
//! whole (it is at most [`MAX_MOOV`] and never larger than the file), and
//! every table's entry count is checked against the bytes of its box before
//! anything is allocated, so memory is bounded by the file's size and every
//! loop by its bytes.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};

/// The largest `moov` read (a 10-hour recording at 60 fps has about 30 MB of tables).
pub const MAX_MOOV: u64 = 256 << 20;

/// The movie: its time scale and tracks.
#[derive(Clone, Debug, Default)]
pub struct Movie {
    pub timescale: u32,
    /// A `moof` or `mvex` box was seen: the samples are in movie fragments.
    pub fragmented: bool,
    /// The file ends inside a box after a movie fragment: a recording that
    /// stopped while it was being written, its last fragment partial.
    pub cut_short: bool,
    pub tracks: Vec<Track>,
}

/// A sample entry's colour description (`colr`): ISO/IEC 23091-2 matrix_coefficients
/// and, for `nclx`, the full-range flag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Colr {
    pub matrix: u16,
    pub full_range: Option<bool>,
}

/// One track's header, edit list, media header and sample tables.
#[derive(Clone, Debug, Default)]
pub struct Track {
    pub id: u32,
    /// The handler type (`vide` for video).
    pub handler: [u8; 4],
    /// The display matrix a, b, u, c, d, v, x, y, w (16.16 and 2.30 fixed point).
    pub matrix: [i32; 9],
    pub media_timescale: u32,
    pub media_duration: u64,
    /// The first edit's (segment_duration, media_time) pairs.
    pub edits: Option<Vec<(u64, i64)>>,
    /// The first sample entry's type (`avc1`, `hvc1`, `mp4v`, …).
    pub codec: Option<[u8; 4]>,
    pub avcc: Option<Avcc>,
    /// The sample entry's `colr` box (nclx or nclc), when it has one.
    pub colr: Option<Colr>,
    /// (sample_count, sample_delta).
    pub stts: Vec<(u32, u32)>,
    /// (sample_count, sample_offset).
    pub ctts: Option<Vec<(u32, i64)>>,
    /// 1-based sync sample numbers.
    pub stss: Option<Vec<u32>>,
    /// (first_chunk, samples_per_chunk).
    pub stsc: Vec<(u32, u32)>,
    /// The constant sample size, or 0 when `sample_sizes` holds them.
    pub sample_size: u32,
    pub sample_count: u32,
    pub sample_sizes: Vec<u32>,
    pub chunk_offsets: Option<Vec<u64>>,
}

/// The AVC decoder configuration (ISO 14496-15 §5.3.3).
#[derive(Clone, Debug, Default)]
pub struct Avcc {
    pub length_size: usize,
    pub sps: Vec<Vec<u8>>,
    pub pps: Vec<Vec<u8>>,
}

/// Bounds-checked big-endian reads over one box's bytes.
struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Bytes<'a> {
    fn new(data: &'a [u8], what: &'static str) -> Self {
        Self { data, pos: 0, what }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len());
        let Some(end) = end else {
            return Err(format!("the '{}' box is cut short", self.what));
        };
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }

    fn u16(&mut self) -> Result<u16, String> {
        let b = self.take(2)?;
        Ok(u16::from_be_bytes([b[0], b[1]]))
    }

    fn u32(&mut self) -> Result<u32, String> {
        let b = self.take(4)?;
        Ok(u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self) -> Result<u64, String> {
        let b = self.take(8)?;
        Ok(u64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
    }

    fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    /// A full box's version (the flags are skipped).
    fn version(&mut self) -> Result<u8, String> {
        let v = self.u8()?;
        self.take(3)?;
        Ok(v)
    }

    /// An entry count, checked against the bytes left for entries of `entry` bytes.
    fn count(&mut self, entry: usize) -> Result<usize, String> {
        let n = self.u32()? as usize;
        if n.checked_mul(entry).is_none_or(|b| b > self.remaining()) {
            return Err(format!(
                "the '{}' box counts {n} entries but holds bytes for {}",
                self.what,
                self.remaining() / entry.max(1)
            ));
        }
        Ok(n)
    }
}

/// A box's type and body.
type Child<'a> = ([u8; 4], &'a [u8]);

/// The child boxes of `data` as (type, body), each checked to lie inside `data`.
fn children(data: &[u8]) -> Result<Vec<Child<'_>>, String> {
    let mut out = Vec::new();
    let mut p = 0usize;
    while p < data.len() {
        let rest = &data[p..];
        if rest.len() < 8 {
            // Trailing padding shorter than a header (some muxers leave zeros).
            if rest.iter().all(|&b| b == 0) {
                break;
            }
            return Err("a box header is cut short".into());
        }
        let size32 = u32::from_be_bytes([rest[0], rest[1], rest[2], rest[3]]);
        let ty = [rest[4], rest[5], rest[6], rest[7]];
        let (header, size) = match size32 {
            0 => (8, rest.len() as u64),
            1 => {
                let b = rest.get(8..16).ok_or("a 64-bit box size is cut short")?;
                (16, u64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            }
            s => (8, u64::from(s)),
        };
        if size < header || size > rest.len() as u64 {
            return Err(format!(
                "the '{}' box claims {size} bytes, but {} remain in its parent",
                String::from_utf8_lossy(&ty),
                rest.len()
            ));
        }
        out.push((ty, &rest[header as usize..size as usize]));
        p += size as usize;
    }
    Ok(out)
}

/// Reads the top-level boxes of `reader` (`len` bytes): the `moov` whole, the others skipped.
///
/// # Errors
/// A reason (the caller names the file): a box past the end of the file (truncated),
/// no `moov`, or a malformed table.
pub fn read_movie(reader: &mut BufReader<File>, len: u64) -> Result<Movie, String> {
    let mut pos = 0u64;
    let mut moov: Option<Vec<u8>> = None;
    let mut fragmented = false;
    let mut cut_short = false;
    let io = |e: std::io::Error| format!("cannot read: {e}");
    while pos < len {
        if len - pos < 8 {
            break;
        }
        reader.seek(SeekFrom::Start(pos)).map_err(io)?;
        let mut head = [0u8; 16];
        reader.read_exact(&mut head[..8]).map_err(io)?;
        let size32 = u32::from_be_bytes([head[0], head[1], head[2], head[3]]);
        let ty = [head[4], head[5], head[6], head[7]];
        let name = String::from_utf8_lossy(&ty).into_owned();
        let (header, size) = match size32 {
            0 => (8u64, len - pos),
            1 => {
                reader.read_exact(&mut head[8..16]).map_err(|_| {
                    format!("the '{name}' box's 64-bit size is cut short; the file is truncated")
                })?;
                let b = &head[8..16];
                (16, u64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            }
            s => (8, u64::from(s)),
        };
        if size < header {
            return Err(format!("the '{name}' box at byte {pos} has an impossible size {size}"));
        }
        if size > len - pos && fragmented && moov.is_some() {
            cut_short = true;
            break;
        }
        if size > len - pos {
            return Err(format!(
                "the '{name}' box at byte {pos} runs to byte {}, but the file has {len} bytes; the file is truncated",
                pos.saturating_add(size)
            ));
        }
        match &ty {
            b"moov" if moov.is_none() => {
                let body = size - header;
                if body > MAX_MOOV {
                    return Err(format!(
                        "the 'moov' box is {body} bytes, more than any index needs"
                    ));
                }
                let mut buf = vec![0u8; body as usize];
                reader.read_exact(&mut buf).map_err(io)?;
                moov = Some(buf);
            }
            b"moof" => fragmented = true,
            _ => {}
        }
        pos += size;
    }
    let moov = moov.ok_or("no 'moov' box (the index); the file may be truncated or damaged")?;
    let mut movie = parse_moov(&moov)?;
    movie.fragmented |= fragmented;
    movie.cut_short = cut_short;
    Ok(movie)
}

fn parse_moov(data: &[u8]) -> Result<Movie, String> {
    let mut movie = Movie::default();
    let mut header = false;
    for (ty, body) in children(data)? {
        match &ty {
            b"mvhd" => {
                let mut b = Bytes::new(body, "mvhd");
                let v = b.version()?;
                b.take(if v == 1 { 16 } else { 8 })?;
                movie.timescale = b.u32()?;
                header = true;
            }
            b"trak" => movie.tracks.push(parse_trak(body)?),
            b"mvex" => movie.fragmented = true,
            _ => {}
        }
    }
    if !header {
        return Err("the 'moov' box has no movie header ('mvhd')".into());
    }
    Ok(movie)
}

fn parse_trak(data: &[u8]) -> Result<Track, String> {
    let mut t = Track::default();
    let mut header = false;
    for (ty, body) in children(data)? {
        match &ty {
            b"tkhd" => {
                let mut b = Bytes::new(body, "tkhd");
                let v = b.version()?;
                // creation and modification times, then the track id.
                b.take(if v == 1 { 16 } else { 8 })?;
                t.id = b.u32()?;
                // reserved, duration, reserved ×2, layer, alternate group, volume, reserved.
                b.take(4 + if v == 1 { 8 } else { 4 } + 8 + 8)?;
                for m in &mut t.matrix {
                    *m = b.u32()? as i32;
                }
                header = true;
            }
            b"edts" => {
                if let Some((_, elst)) = children(body)?.into_iter().find(|(t, _)| t == b"elst") {
                    t.edits = Some(parse_elst(elst)?);
                }
            }
            b"mdia" => parse_mdia(body, &mut t)?,
            _ => {}
        }
    }
    if !header {
        return Err("a track has no track header ('tkhd')".into());
    }
    Ok(t)
}

fn parse_elst(data: &[u8]) -> Result<Vec<(u64, i64)>, String> {
    let mut b = Bytes::new(data, "elst");
    let v = b.version()?;
    let n = b.count(if v == 1 { 20 } else { 12 })?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let (dur, time) = if v == 1 {
            (b.u64()?, b.u64()? as i64)
        } else {
            (u64::from(b.u32()?), i64::from(b.u32()? as i32))
        };
        b.take(4)?; // media rate
        out.push((dur, time));
    }
    Ok(out)
}

fn parse_mdia(data: &[u8], t: &mut Track) -> Result<(), String> {
    for (ty, body) in children(data)? {
        match &ty {
            b"mdhd" => {
                let mut b = Bytes::new(body, "mdhd");
                let v = b.version()?;
                b.take(if v == 1 { 16 } else { 8 })?;
                t.media_timescale = b.u32()?;
                t.media_duration = if v == 1 { b.u64()? } else { u64::from(b.u32()?) };
            }
            b"hdlr" => {
                let mut b = Bytes::new(body, "hdlr");
                b.version()?;
                b.take(4)?; // pre_defined
                let h = b.take(4)?;
                t.handler = [h[0], h[1], h[2], h[3]];
            }
            b"minf" => {
                if let Some((_, stbl)) = children(body)?.into_iter().find(|(t, _)| t == b"stbl") {
                    parse_stbl(stbl, t)?;
                }
            }
            _ => {}
        }
    }
    Ok(())
}

fn parse_stbl(data: &[u8], t: &mut Track) -> Result<(), String> {
    for (ty, body) in children(data)? {
        match &ty {
            b"stsd" => parse_stsd(body, t)?,
            b"stts" => {
                let mut b = Bytes::new(body, "stts");
                b.version()?;
                let n = b.count(8)?;
                t.stts = (0..n).map(|_| Ok((b.u32()?, b.u32()?))).collect::<Result<_, String>>()?;
            }
            b"ctts" => {
                let mut b = Bytes::new(body, "ctts");
                b.version()?;
                let n = b.count(8)?;
                let entries = (0..n)
                    .map(|_| {
                        let count = b.u32()?;
                        // Signed in version 1; writers put negative offsets in version 0 too.
                        let off = i64::from(b.u32()? as i32);
                        Ok((count, off))
                    })
                    .collect::<Result<_, String>>()?;
                t.ctts = Some(entries);
            }
            b"stss" => {
                let mut b = Bytes::new(body, "stss");
                b.version()?;
                let n = b.count(4)?;
                t.stss = Some((0..n).map(|_| b.u32()).collect::<Result<_, String>>()?);
            }
            b"stsc" => {
                let mut b = Bytes::new(body, "stsc");
                b.version()?;
                let n = b.count(12)?;
                t.stsc = (0..n)
                    .map(|_| {
                        let first = b.u32()?;
                        let per = b.u32()?;
                        b.u32()?; // sample description index
                        Ok((first, per))
                    })
                    .collect::<Result<_, String>>()?;
            }
            b"stsz" => {
                let mut b = Bytes::new(body, "stsz");
                b.version()?;
                t.sample_size = b.u32()?;
                if t.sample_size == 0 {
                    let n = b.count(4)?;
                    t.sample_count = n as u32;
                    t.sample_sizes = (0..n).map(|_| b.u32()).collect::<Result<_, String>>()?;
                } else {
                    t.sample_count = b.u32()?;
                }
            }
            b"stco" => {
                let mut b = Bytes::new(body, "stco");
                b.version()?;
                let n = b.count(4)?;
                t.chunk_offsets =
                    Some((0..n).map(|_| b.u32().map(u64::from)).collect::<Result<_, String>>()?);
            }
            b"co64" => {
                let mut b = Bytes::new(body, "co64");
                b.version()?;
                let n = b.count(8)?;
                t.chunk_offsets = Some((0..n).map(|_| b.u64()).collect::<Result<_, String>>()?);
            }
            _ => {}
        }
    }
    Ok(())
}

/// The first sample entry: its type and, for AVC, the decoder configuration.
fn parse_stsd(data: &[u8], t: &mut Track) -> Result<(), String> {
    let mut b = Bytes::new(data, "stsd");
    b.version()?;
    b.u32()?; // entry count: only the first entry is used
    let entries = children(&data[b.pos..])?;
    let Some((ty, body)) = entries.first() else { return Ok(()) };
    t.codec = Some(*ty);
    if !matches!(ty, b"avc1" | b"avc3") {
        return Ok(());
    }
    // The visual sample entry: 78 bytes before its child boxes.
    let Some(rest) = body.get(78..) else {
        return Err("the 'avc1' sample entry is cut short".into());
    };
    let boxes = children(rest)?;
    if let Some((_, avcc)) = boxes.iter().find(|(t, _)| t == b"avcC") {
        t.avcc = Some(parse_avcc(avcc)?);
    }
    t.colr = boxes.iter().find(|(t, _)| t == b"colr").and_then(|(_, body)| parse_colr(body));
    Ok(())
}

/// An ISO 14496-12 `colr` box: `nclx` (matrix and range) or QuickTime's `nclc`
/// (matrix only); `None` for an ICC profile or a box cut short, which ffmpeg
/// ignores too.
fn parse_colr(data: &[u8]) -> Option<Colr> {
    let kind = data.get(..4)?;
    // colour_primaries, transfer_characteristics, matrix_coefficients: u16 each.
    let matrix = u16::from_be_bytes([*data.get(8)?, *data.get(9)?]);
    match kind {
        b"nclx" => Some(Colr { matrix, full_range: Some(data.get(10)? & 0x80 != 0) }),
        b"nclc" => Some(Colr { matrix, full_range: None }),
        _ => None,
    }
}

fn parse_avcc(data: &[u8]) -> Result<Avcc, String> {
    let mut b = Bytes::new(data, "avcC");
    b.take(4)?; // version, profile, compatibility, level
    let length_size = usize::from(b.u8()? & 3) + 1;
    let sets = |count: usize, b: &mut Bytes<'_>| -> Result<Vec<Vec<u8>>, String> {
        (0..count)
            .map(|_| {
                let n = usize::from(b.u16()?);
                Ok(b.take(n)?.to_vec())
            })
            .collect()
    };
    let n_sps = usize::from(b.u8()? & 0x1F);
    let sps = sets(n_sps, &mut b)?;
    let n_pps = usize::from(b.u8()?);
    let pps = sets(n_pps, &mut b)?;
    Ok(Avcc { length_size, sps, pps })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed(ty: &[u8; 4], body: &[u8]) -> Vec<u8> {
        let mut v = ((body.len() + 8) as u32).to_be_bytes().to_vec();
        v.extend_from_slice(ty);
        v.extend_from_slice(body);
        v
    }

    #[test]
    fn a_box_larger_than_its_parent_is_refused() {
        let mut inner = boxed(b"trak", &[0; 8]);
        inner[..4].copy_from_slice(&1000u32.to_be_bytes());
        let e = children(&inner).unwrap_err();
        assert!(e.contains("'trak'") && e.contains("1000"), "{e}");
    }

    #[test]
    fn a_count_beyond_its_box_is_refused_before_allocating() {
        // stsz: version/flags, sample_size 0, sample_count u32::MAX, no entries.
        let mut body = vec![0u8; 8];
        body.extend_from_slice(&u32::MAX.to_be_bytes());
        let stbl = boxed(b"stsz", &body);
        let e = parse_stbl(&stbl, &mut Track::default()).unwrap_err();
        assert!(e.contains("'stsz'") && e.contains("4294967295"), "{e}");
    }
}
