//! The sample index of an Annex-B H.264 stream (a DICOM video's pixel data):
//! the stream is split into access units (H.264 §7.4.1.2.3) and the ones with
//! an IDR picture are its sync samples.
//!
//! A new access unit starts at an access unit delimiter, SEI, SPS, PPS or NAL
//! types 14–18, or at a picture's first slice (`first_mb_in_slice` = 0), when
//! the current unit already holds a picture. NAL units after the last picture
//! (end of sequence, filler) stay with it.
//!
//! A raw stream has no timestamps: sample `i` is given presentation index `i`.
//! Within a closed GOP the decoder emits pictures in presentation order, so the
//! k-th picture out of the GOP that starts at sample `g` is frame `g + k`.

use std::io::{Read, Seek, SeekFrom};

use super::bits::{picture_size, unsupported_format, vui_colour};
use super::yuv::{Colour, Signalled};
use super::{Fragment, Index, MAX_SAMPLE_BYTES, Packets, Sample};

/// What is wrong with a stream.
#[derive(Debug, thiserror::Error)]
pub enum AnnexBError {
    #[error("cannot read the stream: {0}")]
    Read(#[from] std::io::Error),
    #[error("the stream holds no H.264 picture (no start code followed by a slice)")]
    NoPictures,
    #[error("access unit {0} is larger than any picture ({1} bytes)")]
    TooLarge(usize, u64),
    #[error("the stream is {0} H.264, which openh264 cannot decode")]
    Unsupported(String),
}

/// The longest SPS or PPS kept for decoder restarts.
const MAX_HEADER: usize = 4096;

/// Access-unit boundaries found so far, fed one byte range at a time.
#[derive(Default)]
struct Scanner {
    /// Consecutive zero bytes just seen (up to 3).
    zeros: u8,
    /// Stream offset of the start code of the NAL unit whose header is awaited,
    /// and that header once read (its first slice byte is then awaited).
    nal: Option<(u64, Option<u8>)>,
    /// The current access unit: its start and whether it holds a picture (IDR or not).
    unit_start: u64,
    unit_picture: Option<bool>,
    /// Finished units: start, end, IDR.
    units: Vec<(u64, u64, bool)>,
    /// The first SPS and PPS, being captured (the type) and once captured.
    capture: Option<(u8, Vec<u8>)>,
    sps: Option<Vec<u8>>,
    pps: Option<Vec<u8>>,
    /// A picture's first slice is a B slice.
    b_slices: bool,
}

/// Whether the first byte of a slice header whose first_mb_in_slice is 0 (its
/// top bit) goes on with slice_type B (1 or 6, ue(v): `010` or `00111`).
fn is_b_slice(first_byte: u8) -> bool {
    let rest = first_byte << 1;
    rest >> 5 == 0b010 || rest >> 3 == 0b00111
}

impl Scanner {
    fn feed(&mut self, base: u64, bytes: &[u8]) {
        let mut i = 0;
        while i < bytes.len() {
            // Fast path: nothing pending, skip to the next zero byte.
            if self.zeros == 0 && self.nal.is_none() && self.capture.is_none() {
                match bytes[i..].iter().position(|&b| b == 0) {
                    Some(k) => i += k,
                    None => return,
                }
            }
            let b = bytes[i];
            let pos = base + i as u64;
            if let Some((_, buf)) = &mut self.capture
                && buf.len() < MAX_HEADER
            {
                buf.push(b);
            }
            if b == 1 && self.zeros >= 2 {
                self.end_capture();
                self.nal = Some((pos - 2, None));
                self.zeros = 0;
            } else {
                if let Some((start, header)) = self.nal {
                    match header {
                        None => {
                            let t = b & 0x1f;
                            if matches!(t, 1 | 5) {
                                self.nal = Some((start, Some(b)));
                            } else {
                                self.nal = None;
                                self.non_picture(start, b);
                            }
                        }
                        Some(h) => {
                            self.nal = None;
                            // first_mb_in_slice is ue(v): 0 is the single bit 1.
                            let first = b & 0x80 != 0;
                            self.b_slices |= first && is_b_slice(b);
                            self.picture(start, h & 0x1f == 5, first);
                        }
                    }
                }
                self.zeros = if b == 0 { (self.zeros + 1).min(3) } else { 0 };
            }
            i += 1;
        }
    }

    /// A NAL unit that is not a slice of a picture, with header byte `header`, starting at `start`.
    fn non_picture(&mut self, start: u64, header: u8) {
        let t = header & 0x1f;
        if matches!(t, 6..=9 | 14..=18) && self.unit_picture.is_some() {
            self.close(start);
        }
        if (t == 7 && self.sps.is_none()) || (t == 8 && self.pps.is_none()) {
            // The header byte has been read: the NAL unit is that byte onwards.
            self.capture = Some((t, vec![header]));
        }
    }

    fn picture(&mut self, start: u64, idr: bool, first_slice: bool) {
        if first_slice && self.unit_picture.is_some() {
            self.close(start);
        }
        self.unit_picture = Some(self.unit_picture.unwrap_or(false) || idr);
    }

    fn close(&mut self, at: u64) {
        if let Some(idr) = self.unit_picture.take() {
            self.units.push((self.unit_start, at, idr));
        }
        self.unit_start = at;
    }

    /// Ends an SPS or PPS capture at a start code (its bytes, less the start code's zeros).
    fn end_capture(&mut self) {
        if let Some((t, mut buf)) = self.capture.take() {
            if buf.len() >= MAX_HEADER {
                return;
            }
            // The start code (0 0 1) was pushed, and zero bytes before it are
            // padding: a NAL unit ends in its nonzero stop bit.
            buf.truncate(buf.len().saturating_sub(3));
            while buf.last() == Some(&0) {
                buf.pop();
            }
            if t == 7 { self.sps = Some(buf) } else { self.pps = Some(buf) }
        }
    }

    fn finish(mut self, len: u64) -> Self {
        // A header at the very end has no start code after it.
        if let Some((_, buf)) = &mut self.capture {
            buf.extend_from_slice(&[0, 0, 1]);
        }
        self.end_capture();
        match self.unit_picture.take() {
            Some(idr) => self.units.push((self.unit_start, len, idr)),
            // Trailing NAL units with no picture belong to the last unit.
            None => {
                if let Some(last) = self.units.last_mut() {
                    last.1 = len;
                }
            }
        }
        self
    }
}

/// Reads the stream stored in `fragments` of `file` and indexes its access units.
///
/// # Errors
/// [`AnnexBError`] when the stream cannot be read, holds no picture, or is a
/// format openh264 cannot decode.
pub(crate) fn index<R: Read + Seek>(
    file: &mut R,
    fragments: Vec<Fragment>,
) -> Result<Index, AnnexBError> {
    let mut scanner = Scanner::default();
    let mut buf = vec![0u8; 1 << 20];
    let mut len = 0u64;
    for f in &fragments {
        file.seek(SeekFrom::Start(f.file_offset))?;
        let mut left = f.len;
        while left > 0 {
            let n = left.min(buf.len() as u64) as usize;
            file.read_exact(&mut buf[..n])?;
            scanner.feed(f.stream_start + (f.len - left), &buf[..n]);
            left -= n as u64;
        }
        len = len.max(f.stream_start + f.len);
    }
    let scanner = scanner.finish(len);
    if scanner.units.is_empty() {
        return Err(AnnexBError::NoPictures);
    }
    if let Some(format) = scanner.sps.as_deref().and_then(unsupported_format) {
        return Err(AnnexBError::Unsupported(format));
    }
    let mut samples = Vec::with_capacity(scanner.units.len());
    for (i, &(start, end, idr)) in scanner.units.iter().enumerate() {
        let size = end - start;
        if size > u64::from(MAX_SAMPLE_BYTES) {
            return Err(AnnexBError::TooLarge(i, size));
        }
        // A stream that does not open with an IDR still decodes from its start.
        samples.push(Sample { offset: start, size: size as u32, is_sync: idr || i == 0, pres: i });
    }
    let n = samples.len();
    let syncs = (0..n).filter(|&i| samples[i].is_sync).collect();
    let mut headers = Vec::new();
    for nal in [&scanner.sps, &scanner.pps].into_iter().flatten() {
        headers.extend_from_slice(&[0, 0, 0, 1]);
        headers.extend_from_slice(nal);
    }
    Ok(Index {
        b_frames: scanner.b_slices,
        samples,
        decode_of_pres: (0..n).collect(),
        syncs,
        headers,
        packets: Packets::AnnexB(fragments),
        quarter_turns: 0,
        first_shown: 0,
        shown: n,
        size: scanner.sps.as_deref().and_then(picture_size),
        // A raw stream has no container to fall back on.
        colour: Colour::resolve(
            scanner.sps.as_deref().map(vui_colour).unwrap_or_default(),
            Signalled::default(),
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn b_slices_are_told_from_the_first_header_byte() {
        // first_mb_in_slice 0 ("1"), then slice_type ue(v): P 0 "1", B 1 "010",
        // I 2 "011", B 6 "00111", I 7 "0001000".
        assert!(!is_b_slice(0b1100_0000));
        assert!(is_b_slice(0b1010_0000));
        assert!(!is_b_slice(0b1011_0000));
        assert!(is_b_slice(0b1001_1100));
        assert!(!is_b_slice(0b1000_1000));
    }

    fn nal(t: u8, first_slice: bool) -> Vec<u8> {
        let mut v = vec![0, 0, 0, 1, 0x60 | t];
        v.push(if first_slice { 0x88 } else { 0x08 });
        v.extend_from_slice(&[0x42, 0x00, 0x00, 0x03, 0x01, 0x7f]);
        v
    }

    fn stream() -> Vec<u8> {
        let mut s = Vec::new();
        for part in [
            nal(7, true),
            nal(8, true),
            nal(5, true),
            nal(5, false),
            nal(1, true),
            nal(6, true),
            nal(1, true),
            nal(9, true),
            nal(5, true),
            nal(1, true),
            nal(11, true),
        ] {
            s.extend(part);
        }
        s
    }

    #[test]
    fn splits_units_at_first_slices_and_headers() {
        let s = stream();
        // Any split into fragments gives the same units.
        for cut in [1usize, 5, 17, 40] {
            let cut = cut.min(s.len() - 1);
            let fragments = vec![
                Fragment { stream_start: 0, file_offset: 0, len: cut as u64 },
                Fragment {
                    stream_start: cut as u64,
                    file_offset: cut as u64,
                    len: (s.len() - cut) as u64,
                },
            ];
            let idx = index(&mut std::io::Cursor::new(&s), fragments).unwrap();
            let sizes: Vec<u32> = idx.samples.iter().map(|x| x.size).collect();
            let l = nal(1, true).len() as u32;
            // SPS+PPS+2 IDR slices | P | SEI+P | AUD+IDR | P+end of stream; a unit
            // starts at its 3-byte start code (the 4th zero is the unit before's).
            assert_eq!(sizes, vec![4 * l + 1, l, 2 * l, 2 * l, 2 * l - 1], "cut at {cut}");
            assert_eq!(idx.syncs, vec![0, 3]);
            assert_eq!(
                idx.samples.iter().map(|x| x.offset + u64::from(x.size)).next_back(),
                Some(s.len() as u64)
            );
            assert_eq!(&idx.headers[..5], &[0, 0, 0, 1, 0x67]);
            assert!(idx.headers.windows(5).any(|w| w == [0, 0, 0, 1, 0x68]));
        }
    }

    #[test]
    fn a_stream_without_pictures_is_refused() {
        let s = [nal(7, true), nal(8, true)].concat();
        let fragments = vec![Fragment { stream_start: 0, file_offset: 0, len: s.len() as u64 }];
        let e = index(&mut std::io::Cursor::new(&s), fragments).err().map(|e| e.to_string());
        assert!(e.is_some_and(|e| e.contains("no H.264 picture")));
    }
}
