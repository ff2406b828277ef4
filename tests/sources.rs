//! Frame sources on real files: an H.264 High-profile MP4 with B-frames, frame
//! folders, and the ffmpeg path.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use stenoscope::io::{self, FrameSource};
use stenoscope::pipeline::frame::{GrayPlane, RgbFrame};
use stenoscope::pipeline::segment::gray;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// 8×8 block means of the OpenCV gray image, as in the committed reference.
fn thumb(f: &RgbFrame) -> Vec<f64> {
    let g = gray(f);
    let mut t = vec![0.0; 64];
    for y in 0..g.height {
        for x in 0..g.width {
            t[(y * 8 / g.height) * 8 + x * 8 / g.width] += f64::from(g.data[y * g.width + x]);
        }
    }
    let n = (g.width * g.height) as f64 / 64.0;
    t.iter().map(|v| v / n).collect()
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len() as f64
}

#[test]
fn mp4_reports_count_rate_and_size() {
    let s = io::open(&data("bframes_high.mp4")).unwrap();
    let info = s.info();
    assert_eq!((info.frames, info.width, info.height), (96, 160, 128));
    assert!((info.fps - 25.0).abs() < 1e-6, "fps {}", info.fps);
    assert_eq!(info.backend, "openh264");
    // keyint 24: four GOPs.
    assert_eq!(s.chunk_starts(), vec![0, 24, 48, 72]);
}

#[test]
fn mp4_seek_gives_the_same_pixels_as_sequential_decoding() {
    let mut seq = io::open(&data("bframes_high.mp4")).unwrap();
    let frames: Vec<RgbFrame> = (0..96).map(|i| seq.frame(i).unwrap()).collect();
    // Fresh handles, jumping around: forwards, backwards, across GOPs, onto B-frames.
    let mut jump = io::open(&data("bframes_high.mp4")).unwrap();
    for &n in &[57usize, 3, 95, 24, 23, 1, 0, 70, 71, 47, 48, 12, 94] {
        assert!(jump.frame(n).unwrap() == frames[n], "frame {n} differs after a seek");
    }
    let mut reopened = seq.reopen().unwrap();
    assert!(reopened.frame(50).unwrap() == frames[50]);
}

/// Without B-frames a seek to an IDR keeps the decoder; the pictures are those
/// of sequential decoding, also when the seek lands on the IDR just decoded or
/// on the next one straight after an IDR.
#[test]
fn mp4_seeks_that_keep_the_decoder_give_the_same_pixels() {
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/video.mp4");
    let mut seq = io::mp4::open(&demo).unwrap();
    assert!(!seq.has_b_frames());
    let n = seq.info().frames;
    let frames: Vec<RgbFrame> = (0..n).map(|i| seq.frame(i).unwrap()).collect();
    // Sync samples at 0, 25, 50, 75, 100.
    let mut jump = io::mp4::open(&demo).unwrap();
    for &k in &[37usize, 12, 99, 50, 50, 0, 75, 25, 100, 3, 49, 75, 76, 1, 119, 26, 0] {
        assert!(jump.frame(k).unwrap() == frames[k], "frame {k} differs after a seek");
    }
    // Frames converted into recycled buffers (which still hold other frames) are the same.
    let mut into = io::mp4::open(&demo).unwrap();
    let mut buf = RgbFrame::default();
    for k in (0..n).rev().step_by(3).chain(0..n) {
        into.frame_into(k, &mut buf).unwrap();
        assert!(buf == frames[k], "frame {k} differs through frame_into");
    }
    // Gray and RGB requests mixed on one handle, forwards, backwards and on the
    // same frame twice (a gray picture cannot give RGB back, so it decodes again).
    let mut mixed = io::mp4::open(&demo).unwrap();
    let mut plane = GrayPlane::default();
    for (k, as_gray) in
        [(5usize, false), (5, true), (6, true), (6, false), (7, true), (60, true), (60, false)]
            .into_iter()
            .chain([(30, true), (2, false), (3, true), (119, true), (118, false), (119, false)])
    {
        if as_gray {
            mixed.gray_into(k, &mut plane).unwrap();
            assert!(plane == gray(&frames[k]), "gray frame {k} differs");
        } else {
            mixed.frame_into(k, &mut buf).unwrap();
            assert!(buf == frames[k], "frame {k} differs after gray requests");
        }
    }
}

#[test]
fn mp4_frames_come_in_presentation_order() {
    // Reference thumbnails decoded by ffmpeg; each of our frames must match its
    // own index far better than its neighbours (B-frames reorder decode order).
    let text = std::fs::read_to_string(data("bframes_high.thumbs.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let refs: Vec<Vec<f64>> = v["thumbs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect())
        .collect();
    let mut s = io::open(&data("bframes_high.mp4")).unwrap();
    for i in 0..96 {
        let t = thumb(&s.frame(i).unwrap());
        let own = dist(&t, &refs[i]);
        assert!(own < 1.5, "frame {i}: mean block difference {own} to ffmpeg's frame");
        for j in [i.wrapping_sub(1), i + 1] {
            if let Some(r) = refs.get(j) {
                assert!(own < dist(&t, r), "frame {i} looks more like ffmpeg's frame {j}");
            }
        }
    }
}

#[test]
fn out_of_range_frame_is_an_error_naming_the_file() {
    let mut s = io::open(&data("bframes_high.mp4")).unwrap();
    let e = s.frame(96).unwrap_err().to_string();
    assert!(e.contains("bframes_high.mp4") && e.contains("96"), "{e}");
}

fn write_png(path: &Path, w: u32, h: u32, v: u8) {
    image::RgbImage::from_pixel(w, h, image::Rgb([v, v, v])).save(path).unwrap();
}

#[test]
fn folder_frames_follow_numeric_order_of_names() {
    let dir = tempfile::tempdir().unwrap();
    // Numbers out of lexical order, a prefix, and a start that is not 0.
    for (name, v) in
        [("frame_10.png", 30u8), ("frame_9.png", 20), ("frame_100.png", 40), ("frame_8.png", 10)]
    {
        write_png(&dir.path().join(name), 8, 6, v);
    }
    std::fs::write(dir.path().join("notes.txt"), "not a frame").unwrap();
    let mut s = io::open(dir.path()).unwrap();
    assert_eq!(s.info().frames, 4);
    let values: Vec<u8> = (0..4).map(|i| s.frame(i).unwrap().data[0]).collect();
    assert_eq!(values, vec![10, 20, 30, 40]);

    let dir = tempfile::tempdir().unwrap();
    for (name, v) in [("000124.png", 2u8), ("000123.png", 1), ("000125.jpg", 250)] {
        let p = dir.path().join(name);
        if name.ends_with(".jpg") {
            image::RgbImage::from_pixel(8, 6, image::Rgb([v, v, v])).save(&p).unwrap();
        } else {
            write_png(&p, 8, 6, v);
        }
    }
    let mut s = io::open(dir.path()).unwrap();
    assert_eq!(s.frame(0).unwrap().data[0], 1, "index 0 is the first file, whatever its number");
    assert_eq!(s.frame(1).unwrap().data[0], 2);
    assert!(s.frame(2).unwrap().data[0] > 240);
}

#[test]
fn dataset_folder_with_frames_subfolder_opens() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("frames")).unwrap();
    write_png(&dir.path().join("frames/000001.png"), 4, 4, 9);
    let s = io::open(dir.path()).unwrap();
    assert_eq!(s.info().frames, 1);
}

#[test]
fn ffmpeg_source_reads_mjpeg_avi_frame_exactly() {
    // CI installs ffmpeg (.ci/run); this path is the one for every other container.
    assert!(
        io::ffmpeg::available(),
        "ffmpeg and ffprobe must be installed for this test (see .ci/run)"
    );
    let dir = tempfile::tempdir().unwrap();
    let avi = dir.path().join("clip.avi");
    let ok = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-i"])
        .arg(data("bframes_high.mp4"))
        .args(["-c:v", "mjpeg", "-q:v", "3"])
        .arg(&avi)
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let mut s = io::open(&avi).unwrap();
    assert_eq!(s.info().backend, "ffmpeg");
    assert_eq!((s.info().frames, s.info().width, s.info().height), (96, 160, 128));
    let seq: Vec<RgbFrame> = (0..40).map(|i| s.frame(i).unwrap()).collect();
    let mut jump = s.reopen().unwrap();
    for &n in &[33usize, 5, 0, 39, 17] {
        assert!(jump.frame(n).unwrap() == seq[n], "ffmpeg frame {n} differs after a seek");
    }
}

#[test]
fn encoder_round_trip_through_our_own_mp4_writer() {
    use stenoscope::io::mp4_writer::Mp4Encoder;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("written.mp4");
    let (w, h) = (64usize, 48usize);
    let make = |i: usize| {
        let mut f = RgbFrame::filled(w, h, [20, 20, 20]);
        // A bright square that moves one pixel per frame.
        for y in 10..26 {
            for x in i..i + 16 {
                f.set(x, y, [230, 200, 180]);
            }
        }
        f
    };
    let mut enc = Mp4Encoder::create(&p, w, h, 25.0, 26, 10).unwrap();
    for i in 0..30 {
        enc.push(&make(i)).unwrap();
    }
    enc.finish().unwrap();
    let mut s = io::open(&p).unwrap();
    assert_eq!((s.info().frames, s.info().width, s.info().height), (30, w, h));
    assert!((s.info().fps - 25.0).abs() < 0.01);
    assert_eq!(s.chunk_starts(), vec![0, 10, 20]);
    for i in [0usize, 7, 29, 15] {
        let got = s.frame(i).unwrap();
        let want = make(i);
        let err: f64 = got
            .data
            .iter()
            .zip(&want.data)
            .map(|(a, b)| (f64::from(*a) - f64::from(*b)).abs())
            .sum::<f64>()
            / want.data.len() as f64;
        assert!(err < 6.0, "frame {i}: mean abs error {err}");
    }
    assert!(Mp4Encoder::create(&dir.path().join("odd.mp4"), 63, 48, 25.0, 30, 10).is_err());
}

#[test]
fn committed_calibration_samples_load() {
    use stenoscope::io::calib;
    use stenoscope::pipeline::camera::LensModel;
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/calib");
    let kb = calib::load(&root.join("sample_kb4.json")).unwrap();
    assert!(matches!(kb.camera.model, LensModel::KannalaBrandt { .. }));
    assert_eq!(kb.fov_circle, Some([319.5, 255.5, 250.0]));
    let pin = calib::load(&root.join("sample_pinhole.json")).unwrap();
    assert_eq!(pin.camera.model, LensModel::Pinhole);
    assert_eq!(pin.light.gamma, 2.2);
    let xml = calib::load(&root.join("sample_vicalib.xml")).unwrap();
    assert_eq!((xml.camera.width, xml.camera.height, xml.camera.fx), (1440, 1080, 717.2));
}

/// H.264 that openh264 cannot decode (4:2:2 and 4:4:4, 10-bit, odd sizes with
/// 4:4:4, field-coded interlaced video): the MP4 reader says so clearly, and `open` reads it through ffmpeg
/// with every frame, frame-exact.
#[test]
fn h264_beyond_8_bit_4_2_0_is_read_through_ffmpeg_or_refused_clearly() {
    assert!(io::ffmpeg::available(), "ffmpeg must be installed for this test (see .ci/run)");
    let dir = tempfile::tempdir().unwrap();
    let progressive: &[&str] = &[];
    // Field-coded, as recorders of interlaced video write it.
    let interlaced: &[&str] = &["-flags", "+ilme+ildct", "-x264-params", "tff=1"];
    for (name, pix_fmt, vf, extra, format, size) in [
        ("p422_10.mp4", "yuv422p10le", "null", progressive, "4:2:2 10-bit", (160, 128)),
        ("p422.mp4", "yuv422p", "null", progressive, "4:2:2 8-bit", (160, 128)),
        ("odd444.mp4", "yuv444p", "scale=161:127", progressive, "4:4:4 8-bit", (161, 127)),
        ("fields.mp4", "yuv420p", "null", interlaced, "interlaced 4:2:0 8-bit", (160, 128)),
    ] {
        let out = dir.path().join(name);
        let ok = std::process::Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-i"])
            .arg(data("bframes_high.mp4"))
            .args(["-vf", vf, "-c:v", "libx264", "-pix_fmt", pix_fmt])
            .args(extra)
            .arg(&out)
            .status()
            .unwrap()
            .success();
        assert!(ok, "{name}");
        let e = io::mp4::open(&out).err().unwrap().to_string();
        assert!(e.contains(name) && e.contains(format) && e.contains("install ffmpeg"), "{e}");
        let mut s = io::open(&out).unwrap();
        assert_eq!(s.info().backend, "ffmpeg", "{name}");
        assert_eq!((s.info().frames, s.info().width, s.info().height), (96, size.0, size.1));
        let seq: Vec<RgbFrame> = (0..30).map(|i| s.frame(i).unwrap()).collect();
        let mut jump = s.reopen().unwrap();
        for &n in &[27usize, 3, 14] {
            assert!(jump.frame(n).unwrap() == seq[n], "{name}: frame {n} differs after a seek");
        }
    }
}

/// Rotation metadata (the track's display matrix) is applied as a player shows
/// it, the same way by openh264 behind our index and by the ffmpeg CLI.
#[test]
fn rotation_metadata_turns_the_frames_as_players_do() {
    assert!(io::ffmpeg::available(), "ffmpeg must be installed for this test (see .ci/run)");
    let dir = tempfile::tempdir().unwrap();
    let mut upright = io::mp4::open(&data("bframes_high.mp4")).unwrap();
    let plain = upright.frame(10).unwrap();
    for degrees in [90u32, 180, 270] {
        let out = dir.path().join(format!("rot{degrees}.mp4"));
        let ok = std::process::Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-i"])
            .arg(data("bframes_high.mp4"))
            .args(["-c", "copy", "-metadata:s:v:0", &format!("rotate={degrees}")])
            .arg(&out)
            .status()
            .unwrap()
            .success();
        assert!(ok);
        let mut ours = io::mp4::open(&out).unwrap();
        let mut theirs = io::ffmpeg::FfmpegSource::open(&out).unwrap();
        let quarter = degrees % 180 == 90;
        let want = if quarter { (128, 160) } else { (160, 128) };
        assert_eq!((ours.info().width, ours.info().height), want, "{degrees}°");
        assert_eq!((theirs.info().width, theirs.info().height), want, "{degrees}°");
        let (a, b) = (ours.frame(10).unwrap(), theirs.frame(10).unwrap());
        // openh264's frame is the upright one turned by whole quarter turns…
        let k = (1..4).find(|&k| plain.rotated_cw(k).data == a.data);
        let k = k.unwrap_or_else(|| panic!("{degrees}°: not a turn of the upright frame"));
        assert_eq!(k % 2 == 1, quarter, "{degrees}°");
        // … the way ffmpeg turns it: turned the other way, it matches ffmpeg's far worse.
        let same = dist(&thumb(&a), &thumb(&b));
        let wrong = dist(&thumb(&plain.rotated_cw((k + 2) % 4)), &thumb(&b));
        eprintln!("{degrees}°: {k} turns, same {same:.3}, opposite {wrong:.3}");
        assert!(same < 2.0 && same * 3.0 < wrong, "{degrees}°: {same} vs {wrong}");
        // Step 1's gray plane is the turned frame's.
        let mut plane = GrayPlane::default();
        ours.gray_into(11, &mut plane).unwrap();
        assert!(
            plane == gray(&ours.frame(11).unwrap()),
            "{degrees}°: the gray plane is not turned"
        );
    }
}
