//! H.264 in MP4: the sample index of [`super::h264::H264Source`], built from
//! the container's tables (`stts`, `ctts`, `stss`, `stsc`, `stsz`,
//! `stco`/`co64`, read by [`super::mp4_boxes`]), never from a container seek.
//! Frame `n` is the n-th sample in presentation order (decode time +
//! composition offset), after the edit list.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use super::h264::bits::{picture_size, unsupported_format, vui_colour};
use super::h264::yuv::{Colour, Signalled};
use super::h264::{H264Source, Index, Packets, Sample};
use super::mp4_boxes::{self, Track};
use super::source::{SourceError, SourceInfo};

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
    let b_frames = order.iter().enumerate().any(|(p, &d)| p != d);
    Ok(Index {
        b_frames,
        samples,
        decode_of_pres: order,
        syncs,
        headers,
        packets: Packets::LengthPrefixed(avcc.length_size),
        quarter_turns,
        first_shown,
        shown,
        size: avcc.sps.first().and_then(|sps| picture_size(sps)),
        colour: Colour::resolve(
            avcc.sps.first().map(|sps| vui_colour(sps)).unwrap_or_default(),
            track
                .colr
                .map(|c| Signalled { matrix: Some(c.matrix), full_range: c.full_range })
                .unwrap_or_default(),
        ),
    })
}
/// Opens an MP4 and indexes its first H.264 video track. The picture size is
/// the SPS's; only where the SPS does not tell is the first frame decoded
/// to learn it (`H264Source::new`).
///
/// # Errors
/// [`SourceError`] naming the file: not an MP4, truncated, no H.264 track, undecodable.
pub fn open(path: &Path) -> Result<H264Source, SourceError> {
    let file =
        File::open(path).map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?;
    let size =
        file.metadata().map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?.len();
    let mut reader = BufReader::new(file);
    let movie = mp4_boxes::read_movie(&mut reader, size).map_err(|e| bad(path, e))?;
    if movie.fragmented {
        return Err(SourceError::FragmentedMp4 {
            path: path.to_path_buf(),
            cut_short: movie.cut_short,
        });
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
    let info = SourceInfo {
        path: path.to_path_buf(),
        frames: 0,
        fps,
        width: 0,
        height: 0,
        backend: "openh264",
        study: None,
    };
    H264Source::new(info, index)
}
