//! Field of view on frames drawn as real scopes and processors show them
//! (`common::scope`), through JPEG (quality 50–90) and H.264: the detected mask
//! matches the drawn view (IoU ≥ 0.97), and no lumen component found inside it
//! holds a pixel of the border (outside the view and its soft edge, whose outer
//! half still holds some of the view's light; with a hard edge, outside the view),
//! while the lumen, even where it touches the view's edge, is still found.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;

use common::scope::{self, Scene};
use stenoscope::io::mp4_writer::Mp4Encoder;
use stenoscope::pipeline::fov::{self, FovKind, FovMask};
use stenoscope::pipeline::frame::{GrayPlane, RgbFrame};
use stenoscope::pipeline::segment::{self, SegmentParams};

const BORDERED: usize = 48;

fn jpeg_round_trip(f: &RgbFrame, quality: u8) -> RgbFrame {
    let mut bytes = Vec::new();
    let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality);
    image::ImageEncoder::write_image(
        enc,
        &f.data,
        f.width as u32,
        f.height as u32,
        image::ExtendedColorType::Rgb8,
    )
    .unwrap();
    let img = image::load_from_memory(&bytes).unwrap().into_rgb8();
    RgbFrame { width: f.width, height: f.height, data: img.into_raw() }
}

/// Every scene's frame through H.264 (one intra-coded MP4 per frame size).
fn h264_round_trip(scenes: &[Scene], frames: &[RgbFrame], dir: &Path) -> Vec<RgbFrame> {
    let mut out: Vec<Option<RgbFrame>> = vec![None; frames.len()];
    let mut sizes: Vec<(usize, usize)> = scenes.iter().map(|s| (s.width, s.height)).collect();
    sizes.sort_unstable();
    sizes.dedup();
    for (w, h) in sizes {
        let path = dir.join(format!("scenes-{w}x{h}.mp4"));
        let picks: Vec<usize> =
            (0..scenes.len()).filter(|&i| (scenes[i].width, scenes[i].height) == (w, h)).collect();
        let mut enc = Mp4Encoder::create(&path, w, h, 25.0, 34, 1).unwrap();
        for &i in &picks {
            enc.push(&frames[i]).unwrap();
        }
        enc.finish().unwrap();
        let mut src = stenoscope::io::open::open(&path).unwrap();
        for (k, &i) in picks.iter().enumerate() {
            out[i] = Some(src.frame(k).unwrap());
        }
    }
    out.into_iter().map(Option::unwrap).collect()
}

struct Checked {
    iou: f64,
    confidence: f64,
    kind: FovKind,
    outside_lumen_px: u64,
    /// The share of the drawn lumen's core (inside the view) found as lumen.
    lumen_found: f64,
}

fn check(scene: &Scene, frame: &RgbFrame) -> Checked {
    let gray: GrayPlane = segment::gray(frame);
    let mask = fov::detect(std::slice::from_ref(&gray)).unwrap();
    let truth = scene.truth();
    let lit = scene.lit();
    let s = segment::lumen_gray(&gray, &mask, &SegmentParams::default()).unwrap();
    let outside_lumen_px = s
        .lumen_runs
        .iter()
        .chain(&s.darkest_runs)
        .flat_map(|r| (r.x0..r.x1).map(move |x| (x as usize, r.y as usize)))
        .filter(|&(x, y)| !lit.contains(x, y))
        .count() as u64;
    let found: std::collections::HashSet<(usize, usize)> = s
        .lumen_runs
        .iter()
        .chain(&s.darkest_runs)
        .flat_map(|r| (r.x0..r.x1).map(move |x| (x as usize, r.y as usize)))
        .collect();
    let core: Vec<(usize, usize)> = scene.lumen.map_or(Vec::new(), |(lx, ly, rx, ry, _)| {
        (0..scene.height)
            .flat_map(|y| (0..scene.width).map(move |x| (x, y)))
            .filter(|&(x, y)| ((x as f64 - lx) / rx).hypot((y as f64 - ly) / ry) < 0.5)
            .filter(|&(x, y)| truth.contains(x, y))
            .collect()
    });
    let lumen_found = if core.len() < 200 {
        1.0
    } else {
        core.iter().filter(|p| found.contains(p)).count() as f64 / core.len() as f64
    };
    Checked {
        iou: mask.iou(&truth),
        confidence: mask.confidence,
        kind: mask.kind,
        outside_lumen_px,
        lumen_found,
    }
}

#[test]
fn detects_the_drawn_view_through_jpeg_and_h264() {
    let scenes = scope::scenes(BORDERED, 2026);
    let frames: Vec<RgbFrame> = scenes.iter().map(Scene::draw).collect();
    let dir = tempfile::tempdir().unwrap();
    let h264 = h264_round_trip(&scenes, &frames, dir.path());
    let mut failures = Vec::new();
    println!("{:<90} {:>6} {:>6} {:>5} {:>5} {:>6}", "scene", "q", "IoU", "conf", "H.264", "lumen");
    for (i, scene) in scenes.iter().enumerate() {
        let quality = 50 + (i * 7 % 41) as u8;
        let jpeg = check(scene, &jpeg_round_trip(&frames[i], quality));
        let avc = check(scene, &h264[i]);
        println!(
            "{:<90} {quality:>6} {:>6.3} {:>5.2} {:>5.3} {:>6.2} {:?}",
            scene.name, jpeg.iou, jpeg.confidence, avc.iou, jpeg.lumen_found, jpeg.kind
        );
        for (how, c) in [("JPEG", &jpeg), ("H.264", &avc)] {
            if c.iou < 0.97 || c.outside_lumen_px > 0 || c.lumen_found < 0.5 {
                failures.push(format!(
                    "{} ({how}): IoU {:.3}, {} lumen px on the border, {:.0} % of the lumen's \
                     core found, confidence {:.2}",
                    scene.name,
                    c.iou,
                    c.outside_lumen_px,
                    100.0 * c.lumen_found,
                    c.confidence
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{} of {} frames fail:\n{}", failures.len(), 2 * BORDERED, {
        failures.join("\n")
    });
}

#[test]
fn border_free_frames_keep_the_whole_frame() {
    for scene in scope::border_free(7) {
        let f = jpeg_round_trip(&scene.draw(), 75);
        let gray = segment::gray(&f);
        let mask = fov::detect(std::slice::from_ref(&gray)).unwrap();
        assert_eq!(mask.kind, FovKind::Full, "{}", scene.name);
        assert_eq!(mask.area_px(), FovMask::full(640, 512).area_px(), "{}", scene.name);
        assert!(mask.confidence >= 0.5, "{}: confidence {}", scene.name, mask.confidence);
    }
}

#[test]
fn a_video_lumen_touching_the_edge_moves_and_the_view_is_found() {
    // The same scope over eight frames, the lumen wandering along the view's edge.
    let base = scope::scenes(6, 99).swap_remove(0);
    let shape = base.shape.unwrap();
    let frames: Vec<GrayPlane> = (0..8)
        .map(|k| {
            let (bx, by) = shape.boundary(k as f64 * 0.8);
            let s = Scene { lumen: Some((bx, by, 60.0, 50.0, 5.0)), ..base.clone() };
            segment::gray(&jpeg_round_trip(&s.draw(), 60))
        })
        .collect();
    let mask = fov::detect(&frames).unwrap();
    let iou = mask.iou(&base.truth());
    assert!(iou >= 0.98, "IoU {iou}");
    assert!(mask.confidence >= 0.8, "confidence {}", mask.confidence);
}
