//! openh264 plus our YUV→RGB conversion gives the very bytes of the ffmpeg CLI
//! (`ffmpeg -i FILE -f rawvideo -pix_fmt rgb24 -`, OpenCV's frames): on the
//! committed clips, on a phantom, on streams whose VUI or `colr` box names
//! another matrix or full range, and on random planes for every matrix and
//! range ffmpeg tells apart; and the gray planes step 1 reads straight from
//! the YUV are the gray of those frames. ffmpeg is required (`.ci/run` installs it).

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use stenoscope::io::h264::yuv::{Colour, Matrix, Yuv420, yuv420_to_rgb24};
use stenoscope::io::{self, FrameSource};
use stenoscope::pipeline::frame::GrayPlane;
use stenoscope::pipeline::segment;

fn root(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn require_ffmpeg() {
    assert!(io::ffmpeg::available(), "ffmpeg must be installed for this test (see .ci/run)");
}

/// Runs ffmpeg with `args`, feeding `input`; its standard output.
fn ffmpeg(args: &[&str], input: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut child = Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-y"])
        .args(args)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let input = input.to_vec();
    let writer = std::thread::spawn(move || {
        let _ = stdin.write_all(&input);
    });
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap();
    assert!(out.status.success(), "ffmpeg {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    out.stdout
}

/// Every frame the ffmpeg CLI decodes from `path`, as one rgb24 byte string.
fn ffmpeg_rgb(path: &Path) -> Vec<u8> {
    let p = path.to_str().unwrap();
    ffmpeg(&["-i", p, "-map", "0:v:0", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"], &[])
}

/// ffmpeg's decoded YUV 4:2:0 frames of `path`, planes back to back.
fn ffmpeg_yuv(path: &Path) -> Vec<u8> {
    let p = path.to_str().unwrap();
    // No -pix_fmt: the decoder's own yuv420p or yuvj420p, unconverted.
    ffmpeg(&["-i", p, "-map", "0:v:0", "-f", "rawvideo", "-"], &[])
}

/// What one file's frames gave against ffmpeg's rgb24 frames.
struct Comparison {
    frames: usize,
    /// Frames of ours that differ, with their largest difference and its share of pixels.
    differing: Vec<(usize, u8, f64)>,
}

/// Compares every frame of our MP4 reader with ffmpeg's rgb24 frames, and
/// checks on the way that our conversion of ffmpeg's own YUV gives ffmpeg's
/// RGB exactly, frame by frame (so any difference left is the decoders').
fn compare_with_ffmpeg(path: &Path) -> Comparison {
    let name = path.display();
    let mut s = io::mp4::open(path).unwrap_or_else(|e| panic!("{e}"));
    let (n, w, h) = (s.info().frames, s.info().width, s.info().height);
    let (rgb, yuv) = (ffmpeg_rgb(path), ffmpeg_yuv(path));
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let yuv_len = w * h + 2 * cw * ch;
    assert_eq!(rgb.len(), n * w * h * 3, "{name}: ffmpeg gave another number of frames");
    assert_eq!(yuv.len(), n * yuv_len, "{name}: ffmpeg's YUV is not 8-bit 4:2:0");
    let mut differing = Vec::new();
    // A second handle reads the gray planes in order beside the RGB frames.
    let mut gray_source = s.reopen().unwrap();
    let mut gray = GrayPlane::default();
    for (i, (want, planes)) in
        rgb.chunks_exact(w * h * 3).zip(yuv.chunks_exact(yuv_len)).enumerate()
    {
        let (y, rest) = planes.split_at(w * h);
        let (u, v) = rest.split_at(cw * ch);
        let p = Yuv420 { y, u, v, y_stride: w, uv_stride: cw, width: w, height: h };
        let mut converted = vec![0u8; w * h * 3];
        yuv420_to_rgb24(&p, s.colour(), &mut converted).unwrap();
        assert!(
            converted == want,
            "{name}: frame {i}: our conversion of ffmpeg's YUV is not ffmpeg's RGB"
        );
        let got = s.frame(i).unwrap();
        // The straight YUV → gray of step 1 is the gray of those RGB bytes.
        gray_source.gray_into(i, &mut gray).unwrap();
        assert!(
            gray.data == segment::gray(&got).data,
            "{name}: frame {i}: the gray plane is not the gray of the RGB frame"
        );
        let diff = got.data.iter().zip(want).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0);
        if diff > 0 {
            let px =
                got.data.chunks_exact(3).zip(want.chunks_exact(3)).filter(|(a, b)| a != b).count();
            differing.push((i, diff, px as f64 / (w * h) as f64));
        }
    }
    Comparison { frames: n, differing }
}

/// Every frame of ours is ffmpeg's, byte for byte; returns the frame count.
fn assert_same_as_ffmpeg(path: &Path) -> usize {
    let c = compare_with_ffmpeg(path);
    assert!(
        c.differing.is_empty(),
        "{}: frames differ from ffmpeg's: {:?}",
        path.display(),
        c.differing
    );
    c.frames
}

/// A stream with B-pictures: openh264 decodes a few macroblocks of a few
/// B-pictures a few levels off ffmpeg (its deblocking next to direct-predicted
/// blocks), which no colour conversion can undo. Bounded, and reported.
fn assert_close_to_ffmpeg(path: &Path) -> usize {
    let c = compare_with_ffmpeg(path);
    let name = path.display();
    eprintln!(
        "{name}: {} of {} frames differ from ffmpeg's: {:?}",
        c.differing.len(),
        c.frames,
        c.differing
    );
    assert!(c.differing.len() * 5 <= c.frames, "{name}: too many frames differ: {:?}", c.differing);
    for &(i, diff, share) in &c.differing {
        assert!(
            diff <= 8 && share < 0.01,
            "{name}: frame {i} differs by up to {diff} on {share:.4} of its pixels"
        );
    }
    c.frames
}

#[test]
fn committed_clips_decode_to_ffmpegs_bytes() {
    require_ffmpeg();
    let bframes = root("tests/data/bframes_high.mp4");
    assert!(io::mp4::open(&bframes).unwrap().has_b_frames());
    assert_eq!(assert_close_to_ffmpeg(&bframes), 96);
    let mut checked = 0;
    for entry in std::fs::read_dir(root("fuzz/seeds/mp4")).unwrap() {
        let path = entry.unwrap().path();
        // Seeds openh264 cannot read (4:4:4, fragments) are other tests' business.
        let Ok(s) = io::mp4::open(&path) else { continue };
        let frames = if s.has_b_frames() {
            assert_close_to_ffmpeg(&path)
        } else {
            assert_same_as_ffmpeg(&path)
        };
        assert!(frames > 0);
        checked += 1;
    }
    assert!(checked >= 4, "only {checked} seeds decoded");
}

fn phantom_video() -> PathBuf {
    common::phantom("yuv_exact", &common::small(None)).join("video.mp4")
}

#[test]
fn a_phantom_decodes_to_ffmpegs_bytes() {
    require_ffmpeg();
    assert!(!io::mp4::open(&phantom_video()).unwrap().has_b_frames());
    assert_eq!(assert_same_as_ffmpeg(&phantom_video()), 120);
}

/// The phantom with its SPS rewritten (`bsf`) and the MP4 `colr` box set (`colr`).
fn with_colour(tmp: &Path, name: &str, bsf: &str, colr: &[&str]) -> PathBuf {
    let out = tmp.join(format!("{name}.mp4"));
    let clip = phantom_video();
    let mut args = vec!["-i", clip.to_str().unwrap(), "-c", "copy"];
    if !bsf.is_empty() {
        args.extend(["-bsf:v", bsf]);
    }
    args.extend(colr);
    args.extend(["-movflags", "+write_colr", out.to_str().unwrap()]);
    ffmpeg(&args, &[]);
    out
}

#[test]
fn colour_descriptions_convert_as_ffmpeg_converts_them() {
    require_ffmpeg();
    let tmp = tempfile::tempdir().unwrap();
    let vui = |mc: u8, full: u8| {
        format!(
            "h264_metadata=matrix_coefficients={mc}:video_full_range_flag={full}:colour_primaries=1:transfer_characteristics=1"
        )
    };
    let c = |matrix, full_range| Colour { matrix, full_range };
    let cases: Vec<(&str, String, Vec<&str>, Colour)> = vec![
        ("bt709", vui(1, 0), vec![], c(Matrix::Bt709, false)),
        ("bt709_full", vui(1, 1), vec![], c(Matrix::Bt709, true)),
        ("bt601_full", vui(6, 1), vec![], c(Matrix::Bt601, true)),
        ("fcc", vui(4, 0), vec![], c(Matrix::Fcc, false)),
        ("smpte240m_full", vui(7, 1), vec![], c(Matrix::Smpte240m, true)),
        ("bt2020", vui(9, 0), vec![], c(Matrix::Bt2020, false)),
        ("ycgco_as_601", vui(8, 0), vec![], c(Matrix::Bt601, false)),
        // Only the container says: ffmpeg follows it.
        (
            "colr_709_full",
            String::new(),
            vec!["-colorspace", "bt709", "-color_range", "pc"],
            c(Matrix::Bt709, true),
        ),
        // Both say, and disagree: the stream wins.
        (
            "vui_over_colr",
            vui(1, 0),
            vec!["-colorspace", "bt470bg", "-color_range", "pc"],
            c(Matrix::Bt709, false),
        ),
    ];
    for (name, bsf, colr, colour) in &cases {
        let path = with_colour(tmp.path(), name, bsf, colr);
        assert_eq!(io::mp4::open(&path).unwrap().colour(), *colour, "{name}");
        assert_same_as_ffmpeg(&path);
    }
}

/// Deterministic noise bytes.
fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 56) as u8
        })
        .collect()
}

/// Random planes of `w`×`h`, converted by ffmpeg (as `colour` says, through a
/// lossless H.264 stream that signals it when it is not the default) and by us.
fn check_random_planes(w: usize, h: usize, colour: Colour, seed: u64) {
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let raw = noise(w * h + 2 * cw * ch, seed);
    let (y, rest) = raw.split_at(w * h);
    let (u, v) = rest.split_at(cw * ch);
    let size = format!("{w}x{h}");
    let input = ["-f", "rawvideo", "-pix_fmt", "yuv420p", "-s", &size, "-i", "-"];
    let out = ["-f", "rawvideo", "-pix_fmt", "rgb24", "-"];
    let reference = if colour == Colour::default() {
        ffmpeg(&[&input[..], &out[..]].concat(), &raw)
    } else {
        let tmp = tempfile::tempdir().unwrap();
        let clip = tmp.path().join("lossless.mp4");
        let matrix = match colour.matrix {
            Matrix::Bt601 => "smpte170m",
            Matrix::Bt709 => "bt709",
            Matrix::Fcc => "fcc",
            Matrix::Smpte240m => "smpte240m",
            Matrix::Bt2020 => "bt2020nc",
        };
        let range = if colour.full_range { "pc" } else { "tv" };
        let encode = ["-c:v", "libx264", "-qp", "0", "-preset", "ultrafast"];
        let signal = ["-colorspace", matrix, "-color_range", range, clip.to_str().unwrap()];
        ffmpeg(&[&input[..], &encode[..], &signal[..]].concat(), &raw);
        ffmpeg(&[&["-i", clip.to_str().unwrap()][..], &out[..]].concat(), &[])
    };
    let planes = Yuv420 { y, u, v, y_stride: w, uv_stride: cw, width: w, height: h };
    let mut ours = vec![0u8; w * h * 3];
    yuv420_to_rgb24(&planes, colour, &mut ours).unwrap();
    let diff = ours.iter().zip(&reference).map(|(a, b)| a.abs_diff(*b)).max();
    assert_eq!(reference.len(), ours.len(), "{size} {colour:?}");
    assert_eq!(diff, Some(0), "{size} {colour:?}: largest difference to ffmpeg");
}

#[test]
fn random_planes_convert_to_ffmpegs_bytes_at_even_heights() {
    require_ffmpeg();
    // Widths odd and even, multiples of 8 and 16 or not; heights even (the
    // only ones H.264 4:2:0 has: ffmpeg takes another path for odd ones).
    for (i, (w, h)) in [(2, 2), (6, 2), (33, 32), (64, 48), (161, 90), (640, 482), (1280, 16)]
        .into_iter()
        .enumerate()
    {
        check_random_planes(w, h, Colour::default(), i as u64);
    }
}

#[test]
fn random_planes_convert_to_ffmpegs_bytes_for_every_matrix_and_range() {
    require_ffmpeg();
    let matrices = [Matrix::Bt601, Matrix::Bt709, Matrix::Fcc, Matrix::Smpte240m, Matrix::Bt2020];
    for (i, matrix) in matrices.into_iter().enumerate() {
        for full_range in [false, true] {
            // Enough pixels that every (Y, U, V) region is hit many times.
            check_random_planes(512, 256, Colour { matrix, full_range }, 100 + i as u64);
        }
    }
}

#[test]
fn auto_takes_openh264_where_its_frames_are_ffmpegs() {
    require_ffmpeg();
    use stenoscope::io::Decoder;
    let backend = |path: &Path, d| io::open_with(path, d).unwrap().info().backend;
    let bframes = root("tests/data/bframes_high.mp4");
    assert_eq!(backend(&phantom_video(), Decoder::Auto), "openh264");
    assert_eq!(backend(&bframes, Decoder::Auto), "ffmpeg");
    assert_eq!(backend(&bframes, Decoder::Openh264), "openh264");
    assert_eq!(backend(&phantom_video(), Decoder::Ffmpeg), "ffmpeg");
}
