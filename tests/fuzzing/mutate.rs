//! The mutation engine: a seeded PRNG and the mutations of issue 15 (bit flips,
//! byte insertions and deletions, truncation, splicing two seeds, integer
//! fields set to 0 or their maximum), with format-aware field finders.
//!
//! Input `i` of a target is a pure function of (base seed, target, i), so the
//! parent process can regenerate exactly the input a child crashed or hung on.

/// The project's SplitMix64 (`synth::noise::Rng`) seeded with the input's number.
pub struct Rng(stenoscope::synth::noise::Rng);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(stenoscope::synth::noise::Rng::from_state(seed))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next_u64() % n as u64) as usize }
    }

    pub fn chance(&mut self, num: usize, den: usize) -> bool {
        self.below(den) < num
    }

    fn byte(&mut self) -> u8 {
        self.next_u64() as u8
    }
}

/// A stable 64-bit hash (FNV-1a) of a name, to give each target its own stream.
pub fn hash_name(name: &str) -> u64 {
    name.bytes()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
}

/// How a format's integer fields are found (for "set to 0 or the maximum").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fields {
    /// ISO BMFF boxes: box sizes, table entry counts and entries, time scales, matrices.
    Mp4,
    /// Only the H.264 bytes of an MP4 (sample data and SPS/PPS), length-preserving,
    /// so that the container stays valid and the NAL handling is what gets hit.
    H264,
    /// PNG chunks: lengths, IHDR fields; CRCs are usually fixed up afterwards.
    Png,
    /// JPEG marker segments: lengths, SOF size and component count.
    Jpeg,
    /// DICOM (explicit VR little endian): element and item lengths, US values.
    Dicom,
    /// Text (JSON, XML): number literals.
    Text,
    /// Anything else: aligned 1/2/4/8-byte windows.
    Binary,
}

/// A field to overwrite: (offset, width in bytes, big-endian).
type Field = (usize, usize);

/// One mutated input made from `seeds` (1 to 3 stacked mutations).
pub fn mutate(seeds: &[Vec<u8>], fields: Fields, rng: &mut Rng) -> Vec<u8> {
    let mut buf = seeds[rng.below(seeds.len())].clone();
    if fields == Fields::H264 {
        return h264(buf, seeds, rng);
    }
    let ops = 1 + rng.below(3);
    for _ in 0..ops {
        match rng.below(6) {
            0 => bit_flips(&mut buf, rng),
            1 => insert(&mut buf, rng),
            2 => delete(&mut buf, rng),
            3 => truncate(&mut buf, rng),
            4 => buf = splice(&buf, &seeds[rng.below(seeds.len())], rng),
            _ => int_field(&mut buf, fields, rng),
        }
    }
    if fields == Fields::Png && rng.chance(4, 5) {
        fix_png_crcs(&mut buf);
    }
    buf
}

fn bit_flips(buf: &mut [u8], rng: &mut Rng) {
    if buf.is_empty() {
        return;
    }
    for _ in 0..1 + rng.below(8) {
        let i = rng.below(buf.len());
        buf[i] ^= 1 << rng.below(8);
    }
}

fn insert(buf: &mut Vec<u8>, rng: &mut Rng) {
    let at = rng.below(buf.len() + 1);
    let n = 1 + rng.below(16);
    let fill: Vec<u8> = if rng.chance(1, 2) {
        (0..n).map(|_| rng.byte()).collect()
    } else {
        vec![[0x00, 0xFF, 0x01, 0x80][rng.below(4)]; n]
    };
    buf.splice(at..at, fill);
}

fn delete(buf: &mut Vec<u8>, rng: &mut Rng) {
    if buf.is_empty() {
        return;
    }
    let at = rng.below(buf.len());
    let n = (1 + rng.below(16)).min(buf.len() - at);
    buf.drain(at..at + n);
}

fn truncate(buf: &mut Vec<u8>, rng: &mut Rng) {
    let keep = rng.below(buf.len() + 1);
    buf.truncate(keep);
}

/// A prefix of `a` and a suffix of `b`, cut at independent random points.
fn splice(a: &[u8], b: &[u8], rng: &mut Rng) -> Vec<u8> {
    let (i, j) = (rng.below(a.len() + 1), rng.below(b.len() + 1));
    let mut out = a[..i].to_vec();
    out.extend_from_slice(&b[j..]);
    out
}

/// Sets a field to 0 or its maximum (now and then to 1 or off by one).
fn int_field(buf: &mut Vec<u8>, fields: Fields, rng: &mut Rng) {
    if fields == Fields::Text {
        return text_number(buf, rng);
    }
    let mut found: Vec<Field> = match fields {
        Fields::Mp4 => {
            let mut v = Vec::new();
            mp4_fields(buf, 0, buf.len(), 0, &mut v);
            v
        }
        Fields::Png => png_fields(buf),
        Fields::Jpeg => jpeg_fields(buf),
        Fields::Dicom => dicom_fields(buf),
        _ => Vec::new(),
    };
    // A generic aligned window now and then, and always when nothing was found.
    if found.is_empty() || rng.chance(1, 4) {
        let w = [1usize, 2, 4, 8][rng.below(4)];
        if buf.len() >= w {
            found = vec![(rng.below(buf.len() / w) * w, w)];
        }
    }
    if found.is_empty() {
        return;
    }
    let (at, w) = found[rng.below(found.len())];
    let Some(field) = buf.get_mut(at..at + w) else { return };
    match rng.below(8) {
        0..=2 => field.fill(0),
        3..=5 => field.fill(0xFF),
        6 => {
            field.fill(0);
            if let Some(last) = field.last_mut() {
                *last = 1;
            }
        }
        _ => {
            // Off by one: the value ±1, big-endian.
            let up = rng.chance(1, 2);
            for b in field.iter_mut().rev() {
                let (v, carry) = if up { b.overflowing_add(1) } else { b.overflowing_sub(1) };
                *b = v;
                if !carry {
                    break;
                }
            }
        }
    }
}

fn be32(buf: &[u8], at: usize) -> Option<u64> {
    buf.get(at..at + 4).map(|b| u64::from(u32::from_be_bytes([b[0], b[1], b[2], b[3]])))
}

fn be64(buf: &[u8], at: usize) -> Option<u64> {
    let b = buf.get(at..at + 8)?;
    Some(u64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
}

/// The integer fields of the ISO BMFF boxes in `buf[start..end]`, walked tolerantly.
pub fn mp4_fields(buf: &[u8], start: usize, end: usize, depth: usize, out: &mut Vec<Field>) {
    const CONTAINERS: [&[u8; 4]; 11] = [
        b"moov", b"trak", b"mdia", b"minf", b"stbl", b"edts", b"dinf", b"mvex", b"moof", b"traf",
        b"udta",
    ];
    let mut p = start;
    while depth < 10 && p + 8 <= end {
        let Some(size32) = be32(buf, p) else { return };
        let typ = &buf[p + 4..p + 8];
        out.push((p, 4));
        let (hdr, size): (usize, u64) = match size32 {
            1 => {
                out.push((p + 8, 8));
                (16, be64(buf, p + 8).unwrap_or(0))
            }
            0 => (8, (end - p) as u64),
            s => (8, s),
        };
        if size < hdr as u64 || size > (end - p) as u64 {
            return;
        }
        let (body, bend) = (p + hdr, p + size as usize);
        let version = buf.get(body).copied().unwrap_or(0);
        match typ {
            t if CONTAINERS.iter().any(|c| t == *c) => mp4_fields(buf, body, bend, depth + 1, out),
            b"stsd" => {
                out.push((body + 4, 4));
                mp4_fields(buf, body + 8, bend, depth + 1, out);
            }
            b"avc1" | b"avc3" => {
                out.extend([(body + 24, 2), (body + 26, 2)]);
                mp4_fields(buf, body + 78, bend, depth + 1, out);
            }
            b"avcC" => {
                out.extend([(body + 4, 1), (body + 5, 1), (body + 6, 2)]);
                let sps = buf
                    .get(body + 6..body + 8)
                    .map_or(0, |b| usize::from(u16::from_be_bytes([b[0], b[1]])));
                out.extend([(body + 8 + sps, 1), (body + 9 + sps, 2)]);
            }
            b"stts" | b"ctts" => {
                out.push((body + 4, 4));
                table(out, bend, body + 8, &[4, 4]);
            }
            b"stss" | b"stco" => {
                out.push((body + 4, 4));
                table(out, bend, body + 8, &[4]);
            }
            b"co64" => {
                out.push((body + 4, 4));
                table(out, bend, body + 8, &[8]);
            }
            b"stsc" => {
                out.push((body + 4, 4));
                table(out, bend, body + 8, &[4, 4, 4]);
            }
            b"stsz" => {
                out.extend([(body + 4, 4), (body + 8, 4)]);
                table(out, bend, body + 12, &[4]);
            }
            b"elst" => {
                out.push((body + 4, 4));
                if version == 1 {
                    table(out, bend, body + 8, &[8, 8, 4])
                } else {
                    table(out, bend, body + 8, &[4, 4, 4])
                }
            }
            b"mvhd" | b"mdhd" => {
                if version == 1 {
                    out.extend([(body + 20, 4), (body + 24, 8)]);
                } else {
                    out.extend([(body + 12, 4), (body + 16, 4)]);
                }
            }
            b"tkhd" => {
                let m = if version == 1 { body + 52 } else { body + 40 };
                out.extend((0..9).map(|k| (m + 4 * k, 4)));
                out.extend([(m + 36, 4), (m + 40, 4)]);
            }
            _ => {}
        }
        if size32 == 0 {
            return;
        }
        p = bend;
    }
}

/// The fields of a table's entries from `first` to `end` (at most 4096 fields in all).
fn table(out: &mut Vec<Field>, end: usize, first: usize, entry: &[usize]) {
    let mut q = first;
    let stride: usize = entry.iter().sum();
    while q + stride <= end && out.len() < 4096 {
        let mut f = q;
        for &w in entry {
            out.push((f, w));
            f += w;
        }
        q += stride;
    }
}

/// PNG chunk lengths and the IHDR fields (width, height, depth, colour type, interlace).
fn png_fields(buf: &[u8]) -> Vec<Field> {
    let mut out = Vec::new();
    let mut p = 8;
    while let Some(len) = be32(buf, p) {
        out.push((p, 4));
        if buf.get(p + 4..p + 8) == Some(b"IHDR") {
            out.extend([(p + 8, 4), (p + 12, 4), (p + 16, 1), (p + 17, 1), (p + 20, 1)]);
        }
        p = match (p as u64).checked_add(12 + len) {
            Some(n) if n <= buf.len() as u64 => n as usize,
            _ => break,
        };
    }
    out
}

/// Recomputes every PNG chunk CRC, so that mutations reach past the CRC check.
fn fix_png_crcs(buf: &mut [u8]) {
    let mut p = 8;
    while let Some(len) = be32(buf, p) {
        let end = p as u64 + 8 + len;
        if end + 4 > buf.len() as u64 {
            break;
        }
        let end = end as usize;
        let crc = crc32(&buf[p + 4..end]);
        buf[end..end + 4].copy_from_slice(&crc.to_be_bytes());
        p = end + 4;
    }
}

fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in data {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

/// JPEG segment lengths and the SOF size and component count (up to the scan data).
fn jpeg_fields(buf: &[u8]) -> Vec<Field> {
    let mut out = Vec::new();
    let mut p = 2;
    while buf.get(p) == Some(&0xFF) {
        let Some(&m) = buf.get(p + 1) else { break };
        if m == 0xD8 || m == 0x01 || (0xD0..=0xD7).contains(&m) {
            p += 2;
            continue;
        }
        let Some(len) =
            buf.get(p + 2..p + 4).map(|b| usize::from(u16::from_be_bytes([b[0], b[1]])))
        else {
            break;
        };
        out.push((p + 2, 2));
        if (0xC0..=0xCF).contains(&m) && ![0xC4, 0xC8, 0xCC].contains(&m) {
            out.extend([(p + 4, 1), (p + 5, 2), (p + 7, 2), (p + 9, 1)]);
        }
        if m == 0xDA {
            out.push((p + 4, 1));
            break;
        }
        p += 2 + len;
    }
    out
}

/// The length fields of a DICOM file's elements and items (explicit VR little
/// endian, walked linearly from the preamble; fragments are skipped) and the
/// values of its US elements (rows, columns, bits).
fn dicom_fields(buf: &[u8]) -> Vec<Field> {
    const LONG: [&[u8; 2]; 13] =
        [b"OB", b"OW", b"OF", b"SQ", b"UT", b"UN", b"UC", b"UR", b"OD", b"OL", b"OV", b"SV", b"UV"];
    let le32 =
        |at: usize| buf.get(at..at + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    let mut out = Vec::new();
    let mut p = 132;
    let mut in_pixels = false;
    while p + 8 <= buf.len() && out.len() < 4096 {
        let group = u16::from_le_bytes([buf[p], buf[p + 1]]);
        if group == 0xFFFE {
            out.push((p + 4, 4));
            let len = le32(p + 4).unwrap_or(0);
            let is_item = buf[p + 2] == 0x00 && buf[p + 3] == 0xE0;
            p += 8;
            if is_item && in_pixels && len != u32::MAX {
                p += len as usize;
            }
            continue;
        }
        let vr = &buf[p + 4..p + 6];
        let (len_at, width, header) =
            if LONG.iter().any(|v| v.as_slice() == vr) { (p + 8, 4, 12) } else { (p + 6, 2, 8) };
        out.push((len_at, width));
        let len = if width == 4 {
            le32(len_at).unwrap_or(0)
        } else {
            buf.get(len_at..len_at + 2).map_or(0, |b| u32::from(u16::from_le_bytes([b[0], b[1]])))
        };
        if vr == b"US" {
            out.push((p + header, 2));
        }
        in_pixels = buf[p..p + 4] == [0xE0, 0x7F, 0x10, 0x00];
        p += header;
        if len != u32::MAX && vr != b"SQ" {
            p += len as usize;
        }
    }
    out
}

/// Replaces one number literal with 0, −1 or a maximum (u32, u64, f64, beyond f64),
/// or 2⁶², which wraps to 0 when multiplied by 4.
fn text_number(buf: &mut Vec<u8>, rng: &mut Rng) {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < buf.len() {
        if buf[i].is_ascii_digit()
            || (buf[i] == b'-' && buf.get(i + 1).is_some_and(u8::is_ascii_digit))
        {
            let s = i;
            i += 1;
            while i < buf.len()
                && (buf[i].is_ascii_digit() || matches!(buf[i], b'.' | b'e' | b'E' | b'+' | b'-'))
            {
                i += 1;
            }
            spans.push((s, i));
        } else {
            i += 1;
        }
    }
    if spans.is_empty() {
        return;
    }
    const VALUES: [&str; 10] = [
        "0",
        "4611686018427387904",
        "-1",
        "4294967295",
        "18446744073709551615",
        "1.7976931348623157e308",
        "-1.7976931348623157e308",
        "1e999",
        "9007199254740993",
        "5e-324",
    ];
    let (s, e) = spans[rng.below(spans.len())];
    buf.splice(s..e, VALUES[rng.below(VALUES.len())].bytes());
}

/// A byte range [start, end).
type Span = (usize, usize);

/// The byte ranges of an MP4 that hold H.264: every `mdat` payload and the avcC body.
fn h264_regions(buf: &[u8]) -> (Vec<Span>, Vec<Span>) {
    let (mut mdat, mut avcc) = (Vec::new(), Vec::new());
    let mut stack = vec![(0usize, buf.len())];
    while let Some((start, end)) = stack.pop() {
        let mut p = start;
        while p + 8 <= end {
            let Some(size) = be32(buf, p).map(|s| s as usize) else { break };
            if size < 8 || p + size > end {
                break;
            }
            match &buf[p + 4..p + 8] {
                b"mdat" => mdat.push((p + 8, p + size)),
                b"avcC" => avcc.push((p + 8, p + size)),
                b"moov" | b"trak" | b"mdia" | b"minf" | b"stbl" => stack.push((p + 8, p + size)),
                b"stsd" => stack.push((p + 16, p + size)),
                b"avc1" => stack.push((p + 8 + 78, p + size)),
                _ => {}
            }
            p += size;
        }
    }
    (mdat, avcc)
}

/// The 4-byte NAL length fields of an mdat payload whose samples lie back to back.
fn nal_lengths(buf: &[u8], (start, end): Span) -> Vec<usize> {
    let mut out = Vec::new();
    let mut p = start;
    while let Some(len) = be32(buf, p) {
        if p + 4 + len as usize > end {
            break;
        }
        out.push(p);
        p += 4 + len as usize;
    }
    out
}

/// Length-preserving mutations of the H.264 bytes only.
fn h264(mut buf: Vec<u8>, seeds: &[Vec<u8>], rng: &mut Rng) -> Vec<u8> {
    let (mdat, avcc) = h264_regions(&buf);
    let Some(&region) = mdat.first() else { return buf };
    let lengths = nal_lengths(&buf, region);
    let ops = 1 + rng.below(3);
    for _ in 0..ops {
        let (start, end) =
            if !avcc.is_empty() && rng.chance(1, 6) { avcc[rng.below(avcc.len())] } else { region };
        if end <= start {
            continue;
        }
        let pick = |rng: &mut Rng| start + rng.below(end - start);
        match rng.below(7) {
            0 => {
                for _ in 0..1 + rng.below(8) {
                    let i = pick(rng);
                    buf[i] ^= 1 << rng.below(8);
                }
            }
            // A NAL length field to 0, the maximum, or a little off.
            1 if !lengths.is_empty() => {
                let at = lengths[rng.below(lengths.len())];
                let v: u32 = match rng.below(4) {
                    0 => 0,
                    1 => u32::MAX,
                    2 => be32(&buf, at).unwrap_or(0) as u32 + 1 + rng.below(64) as u32,
                    _ => (be32(&buf, at).unwrap_or(0) as u32)
                        .saturating_sub(1 + rng.below(64) as u32),
                };
                buf[at..at + 4].copy_from_slice(&v.to_be_bytes());
            }
            // The NAL header (forbidden bit, nal_ref_idc, type).
            2 if !lengths.is_empty() => {
                let at = lengths[rng.below(lengths.len())] + 4;
                if at < end {
                    buf[at] = rng.byte();
                }
            }
            // Insert here, delete further on: later NAL boundaries shift, the file length does not.
            3 => {
                let n = 1 + rng.below(16).min(end - start - 1);
                let a = pick(rng);
                let fill: Vec<u8> = (0..n).map(|_| rng.byte()).collect();
                buf.splice(a..a, fill);
                let b = (a + rng.below(end + n - a)).min(end + n - n);
                buf.drain(b..b + n);
            }
            // Splice: bytes of another seed's H.264 over ours.
            4 => {
                let other = &seeds[rng.below(seeds.len())];
                let (om, _) = h264_regions(other);
                if let Some(&(os, oe)) = om.first()
                    && oe > os
                {
                    let from = os + rng.below(oe - os);
                    let n = (1 + rng.below(256)).min(oe - from);
                    let at = pick(rng);
                    let n = n.min(end - at);
                    buf[at..at + n].copy_from_slice(&other[from..from + n]);
                }
            }
            // Truncation inside a packet: its tail zeroed.
            5 => {
                let at = pick(rng);
                let n = rng.below(end - at + 1).min(512);
                buf[at..at + n].fill(0);
            }
            // An aligned window to 0 or 0xFF.
            _ => {
                let w = [1usize, 2, 4, 8][rng.below(4)];
                let at = pick(rng);
                let n = w.min(end - at);
                buf[at..at + n].fill(if rng.chance(1, 2) { 0 } else { 0xFF });
            }
        }
    }
    buf
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_are_reproducible_and_varied() {
        let seeds = vec![b"{\"a\": 12, \"b\": [1, 2.5]}".to_vec()];
        let make = |i: u64| mutate(&seeds, Fields::Text, &mut Rng::new(i));
        assert_eq!(make(7), make(7));
        let distinct: std::collections::HashSet<Vec<u8>> = (0..200).map(make).collect();
        assert!(distinct.len() > 150, "{}", distinct.len());
    }
}
