//! Odd but valid recordings, made by ffmpeg (which `.ci/run` installs): the
//! moov atom at the end, B-frames with an edit list, variable frame rate,
//! 64-bit chunk offsets (`co64`, as files over 4 GiB use), intra refresh
//! (sync samples that are not IDR pictures), movie fragments, HEVC with open
//! GOPs, and an MPEG-TS that ffmpeg cannot seek in. Each opens with the
//! frame count ffprobe reads, gives the same pictures by seeking as by
//! streaming, and the same pictures as the ffmpeg CLI decodes.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use stenoscope::io::{self, FrameSource};
use stenoscope::pipeline::frame::RgbFrame;

fn clip() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/bframes_high.mp4")
}

fn ffmpeg(args: &[&str], out: &Path) {
    assert!(io::ffmpeg::available(), "ffmpeg must be installed for this test (see .ci/run)");
    let o = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-i"])
        .arg(clip())
        .args(args)
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Frames ffprobe decodes (presentation frames, edit lists honoured).
fn ffprobe_frames(path: &Path) -> usize {
    let o = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-count_frames"])
        .args(["-show_entries", "stream=nb_read_frames", "-of", "csv=p=0"])
        .arg(path)
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout).trim().parse().unwrap()
}

/// Mean absolute difference of two frames, 8-bit levels.
fn diff(a: &RgbFrame, b: &RgbFrame) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let s: u64 = a.data.iter().zip(&b.data).map(|(x, y)| u64::from(x.abs_diff(*y))).sum();
    s as f64 / a.data.len() as f64
}

/// The checks every odd file must pass.
fn reads_like_ffmpeg(path: &Path) {
    let name = path.file_name().unwrap().to_string_lossy().into_owned();
    let mut ours = io::mp4::open(path).unwrap_or_else(|e| panic!("{e}"));
    let n = ours.info().frames;
    assert_eq!(n, ffprobe_frames(path), "{name}: frame count");
    // The opener gives ffmpeg the container's own count, as here.
    let mut theirs = io::ffmpeg::FfmpegSource::open(path).unwrap().with_frames(n);
    let seq: Vec<RgbFrame> = (0..n).map(|i| ours.frame(i).unwrap()).collect();
    let mut jump = ours.reopen().unwrap();
    for &k in &[n - 1, n / 2, 3, n / 3] {
        assert!(jump.frame(k).unwrap() == seq[k], "{name}: frame {k} differs after a seek");
    }
    // The same pictures as ffmpeg streams them (their YUV→RGB rounding
    // differs by a level or so; ffmpeg's own seek may start at a keyframe it
    // cannot decode from exactly).
    for (k, ours) in seq.iter().enumerate() {
        let theirs = theirs.frame(k).unwrap();
        if k % 7 == 0 {
            let d = diff(ours, &theirs);
            assert!(d < 2.0, "{name}: frame {k} differs from ffmpeg's by {d:.2} levels");
        }
    }
}

#[test]
fn the_moov_atom_at_the_end_and_b_frames_with_an_edit_list() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("moov_end_bframes.mp4");
    // libx264 with B-frames writes an edit list for the composition delay; the
    // mp4 muxer puts moov after mdat unless asked for faststart.
    ffmpeg(&["-c:v", "libx264", "-bf", "3", "-g", "24"], &out);
    let data = std::fs::read(&out).unwrap();
    let at = |tag: &[u8]| data.windows(4).position(|w| w == tag).unwrap();
    assert!(at(b"moov") > at(b"mdat"), "moov must come last");
    assert!(data.windows(4).any(|w| w == b"elst"), "an edit list must be present");
    reads_like_ffmpeg(&out);
}

#[test]
fn an_edit_list_that_hides_frames_shows_only_the_presentation_frames() {
    let dir = tempfile::tempdir().unwrap();
    let gop = dir.path().join("gop24.mp4");
    ffmpeg(&["-c:v", "libx264", "-g", "24", "-bf", "2"], &gop);
    // A stream copy cut at 0.5 s starts at the sync sample before it and hides
    // the frames up to the cut with an edit list.
    let cut = dir.path().join("cut.mp4");
    let o = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-ss", "0.5", "-i"])
        .arg(&gop)
        .args(["-c", "copy"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(o.status.success());
    let packets = io::ffmpeg::FfmpegSource::open(&cut).unwrap().info().frames;
    let shown = ffprobe_frames(&cut);
    assert!(shown < packets, "the cut must hide frames: {shown} of {packets}");
    reads_like_ffmpeg(&cut);
    // Through the opener, both decoders agree on the count.
    for d in [io::Decoder::Openh264, io::Decoder::Ffmpeg] {
        assert_eq!(io::open_with(&cut, d).unwrap().info().frames, shown, "{d:?}");
    }
}

#[test]
fn variable_frame_rate() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("vfr.mp4");
    // Frame times wobble around 25 fps; every frame is kept.
    ffmpeg(
        &["-vf", "setpts='(N+0.4*sin(N))/(25*TB)'", "-fps_mode", "passthrough", "-c:v", "libx264"],
        &out,
    );
    reads_like_ffmpeg(&out);
    let s = io::open(&out).unwrap();
    assert!((s.info().fps - 25.0).abs() < 2.0, "{}", s.info().fps);
}

/// Intra refresh, as low-latency recorders write it: one IDR picture, then a
/// column of intra blocks sweeping the image, and the muxer marks each
/// recovery point (a P-picture) as a sync sample. Seeks start at the IDR
/// picture instead, so that every frame decodes as it streams, and the pass
/// over the frames splits the file only there.
#[test]
fn intra_refresh_recovery_points_are_not_taken_for_gop_starts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("refresh.mp4");
    ffmpeg(&["-c:v", "libx264", "-bf", "0", "-x264-params", "intra-refresh=1:keyint=10"], &out);
    let marked = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries", "packet=flags"])
        .args(["-of", "csv=p=0"])
        .arg(&out)
        .output()
        .unwrap();
    let marked =
        String::from_utf8_lossy(&marked.stdout).lines().filter(|l| l.contains('K')).count();
    assert!(marked > 5, "the muxer should mark the recovery points: {marked} sync samples");
    let source = io::mp4::open(&out).unwrap();
    assert_eq!(source.chunk_starts(), vec![0], "only the first picture is an IDR");
    assert!(source.has_non_idr_syncs());
    reads_like_ffmpeg(&out);
    // Through the ffmpeg CLI (as a file with B-frames is read), seeks start at
    // the IDR picture too: ffmpeg's own would start at a recovery point and
    // show the frames after it half refreshed.
    let mut piped = io::open_with(&out, io::Decoder::Ffmpeg).unwrap();
    let n = piped.info().frames;
    let seq: Vec<RgbFrame> = (0..n).map(|i| piped.frame(i).unwrap()).collect();
    let mut jump = piped.reopen().unwrap();
    for k in [n / 2, 14, n - 1, 15, 3] {
        let d = diff(&jump.frame(k).unwrap(), &seq[k]);
        assert!(d == 0.0, "frame {k} differs by {d:.2} levels after a seek");
    }
}

/// An MPEG-TS whose only keyframe is its first (x264's default GOP is longer
/// than the clip), as a recorder's stream may be: ffmpeg's own seek into it
/// gives no frame at all, so the source reads such a file forward from its
/// start, and a seek gives the frame that streaming gives.
#[test]
fn an_mpeg_ts_that_ffmpeg_cannot_seek_is_read_forward() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("one_keyframe.ts");
    ffmpeg(&["-c:v", "libx264", "-bf", "0"], &out);
    seeks_as_it_streams(&out, 96);
}

/// Opens `path` through the opener: ffmpeg reads it, with `frames` frames,
/// and frames sought (the last, and some before) are the frames streamed.
fn seeks_as_it_streams(path: &Path, frames: usize) {
    let mut s = io::open(path).unwrap();
    assert_eq!((s.info().backend, s.info().frames), ("ffmpeg", frames));
    let mut jump = s.reopen().unwrap();
    let seq: Vec<RgbFrame> = (0..frames).map(|i| s.frame(i).unwrap()).collect();
    for k in [frames / 2, 3, frames - 1, frames * 5 / 6, frames / 3] {
        assert!(jump.frame(k).unwrap() == seq[k], "frame {k} differs after a seek");
    }
}

/// The committed clip as a fragmented MP4 (a fragment every 25 frames).
fn fragmented(out: &Path) {
    ffmpeg(
        &["-c:v", "libx264", "-bf", "0", "-g", "25", "-movflags", "frag_keyframe+empty_moov"],
        out,
    );
}

/// A fragmented MP4 (movie fragments, as recorders write so that a crash
/// leaves a readable file): the built-in reader says it does not index it,
/// and `open` reads it through ffmpeg, every frame, seeks as streaming.
#[test]
fn a_fragmented_mp4_is_read_through_ffmpeg() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fragments.mp4");
    fragmented(&out);
    let e = io::mp4::open(&out).err().unwrap();
    assert!(matches!(e, io::SourceError::FragmentedMp4 { cut_short: false, .. }), "{e}");
    assert!(e.to_string().contains("install ffmpeg"), "{e}");
    seeks_as_it_streams(&out, 96);
}

/// A fragmented MP4 cut off inside its last fragment, as a recorder that
/// stopped mid-write leaves it: every frame that is whole reads, and only
/// those are counted (ffprobe counts the partial packet too).
#[test]
fn a_fragmented_mp4_cut_short_reads_its_whole_frames() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("fragments.mp4");
    fragmented(&whole);
    let bytes = std::fs::read(&whole).unwrap();
    let cut = dir.path().join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() * 19 / 20]).unwrap();
    let e = io::mp4::open(&cut).err().unwrap();
    assert!(matches!(e, io::SourceError::FragmentedMp4 { cut_short: true, .. }), "{e}");
    let decoded = ffprobe_frames(&cut);
    assert!(
        decoded > 75 && decoded < 96,
        "the cut should fall inside the last fragment: {decoded}"
    );
    seeks_as_it_streams(&cut, decoded);
}

/// HEVC with open GOPs (x265's default: CRA keyframes whose leading
/// pictures refer to the GOP before): ffmpeg's own seek to a frame just
/// after a CRA drops the leading pictures and gives a later frame, so a seek
/// starts at the keyframe itself, and every frame reads as it streams.
#[test]
fn hevc_open_gops_seek_to_the_frame_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("open_gop.mp4");
    let x265 = "keyint=24:min-keyint=24:open-gop=1:log-level=error";
    ffmpeg(&["-c:v", "libx265", "-x265-params", x265], &out);
    let mut s = io::open(&out).unwrap();
    assert_eq!((s.info().backend, s.info().frames), ("ffmpeg", 96));
    let seq: Vec<RgbFrame> = (0..96).map(|i| s.frame(i).unwrap()).collect();
    for (k, streamed) in seq.iter().enumerate() {
        let mut jump = s.reopen().unwrap();
        let d = diff(&jump.frame(k).unwrap(), streamed);
        assert!(d == 0.0, "frame {k} differs by {d:.2} levels after a seek");
    }
}

/// Rewrites a file's `stco` (32-bit chunk offsets) as `co64`; the moov must be
/// last, so that no offset moves.
fn to_co64(data: &[u8]) -> Vec<u8> {
    fn u32_at(d: &[u8], i: usize) -> usize {
        u32::from_be_bytes([d[i], d[i + 1], d[i + 2], d[i + 3]]) as usize
    }
    let stco = data.windows(4).position(|w| w == b"stco").unwrap() - 4;
    let (size, n) = (u32_at(data, stco), u32_at(data, stco + 12));
    let mut co64 = Vec::new();
    co64.extend_from_slice(&((16 + 8 * n) as u32).to_be_bytes());
    co64.extend_from_slice(b"co64");
    co64.extend_from_slice(&data[stco + 8..stco + 16]);
    for k in 0..n {
        co64.extend_from_slice(&(u32_at(data, stco + 16 + 4 * k) as u64).to_be_bytes());
    }
    let grow = co64.len() - size;
    let mut out = Vec::with_capacity(data.len() + grow);
    out.extend_from_slice(&data[..stco]);
    out.extend_from_slice(&co64);
    out.extend_from_slice(&data[stco + size..]);
    // Every box that encloses stco grows by as much.
    for tag in [b"moov", b"trak", b"mdia", b"minf", b"stbl"] {
        let at = out.windows(4).position(|w| w == tag).unwrap() - 4;
        assert!(at < stco);
        let s = u32_at(&out, at) + grow;
        out[at..at + 4].copy_from_slice(&(s as u32).to_be_bytes());
    }
    out
}

#[test]
fn sixty_four_bit_chunk_offsets() {
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("plain.mp4");
    ffmpeg(&["-c:v", "libx264", "-bf", "0"], &plain);
    let data = std::fs::read(&plain).unwrap();
    let moov = data.windows(4).position(|w| w == b"moov").unwrap();
    assert!(moov > data.windows(4).position(|w| w == b"mdat").unwrap());
    assert_eq!(data.windows(4).filter(|w| *w == b"trak").count(), 1, "one track");
    let out = dir.path().join("co64.mp4");
    std::fs::write(&out, to_co64(&data)).unwrap();
    assert!(std::fs::read(&out).unwrap().windows(4).any(|w| w == b"co64"));
    reads_like_ffmpeg(&out);
    let (mut a, mut b) = (io::open(&plain).unwrap(), io::mp4::open(&out).unwrap());
    for k in [0, 40, 95] {
        assert!(a.frame(k).unwrap() == b.frame(k).unwrap(), "frame {k}");
    }
}
