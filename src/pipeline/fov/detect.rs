//! Field-of-view detection from one frame or many.
//!
//! The border a video processor draws around the scope's image is flat: one
//! gray level (black, or dark gray up to about 45) plus noise, at the frame's
//! corners, with text, scale bars and icons on it. The view inside is textured
//! and, at its edge, brighter than the border by a step a few pixels wide.
//!
//! 1. The per-pixel maximum over the frames removes the moving dark lumen (with
//!    five frames or more, the second largest value, so that one flash does not
//!    light the border).
//! 2. A gray opening with a 5×5 square removes text strokes, thin frame lines
//!    and compression speckle (exact on edge ramps, see [`super::morph`]).
//! 3. The border level b is read in the frame's corners (the second darkest of
//!    the four), its noise σ is the median absolute deviation around it there.
//! 4. Pixels above t₁ = b + max(8, min(4σ, 16)) are lit. A disc opening removes
//!    lit parts narrower than 6 % of the frame (icons and bars touching the view),
//!    and the
//!    largest component's convex hull is the coarse view. Its level v just
//!    inside the edge gives the view's contrast v − b.
//! 5. Along 720 rays the edge is moved onto the half level between the view
//!    just inside and the border, ray by ray. Rays whose inside is dark (a lumen
//!    touching the view's edge), that find no step or a bright rise before it
//!    (an overlay touching the view), and points off their neighbours' line are
//!    dropped. The mask is the convex hull of the rest, 1.5 px inside (JPEG and
//!    H.264 ringing), less the pixels of its rim (2 px deep) darker than the
//!    half level: a dark lumen at the edge stays inside and never merges with
//!    the border.
//! 6. It is accepted only if 3 of the frame's 4 corners are border (all the
//!    shapes scopes draw leave them dark), at least half of the outside is flat
//!    border, and a sharp step is found on at least half of the view's edge off
//!    the frame's edge. Otherwise the mask is the whole frame and the paper's
//!    rules hold.
//!
//! Assumption and failure case: the view's edge is a step of at least 12 gray
//! levels over the border; a view whose edge fades into the border over tens of
//! pixels is taken as border-free, with low confidence when it was a close call.

use super::edge::{MIN_CONTRAST, refine_edge};
use super::morph::{open_disc, open_gray};
use super::shape::{classify, convex_hull, fill_convex};
use super::{FovError, FovKind, FovMask};
use crate::pipeline::frame::GrayPlane;
use crate::pipeline::label::{components_8, runs_of};

/// Half-size of the gray opening's square (5×5).
const OPEN_GRAY_R: usize = 2;
/// The disc opening's radius as a fraction of the frame's smaller side.
const OPEN_DISC_FRACTION: f32 = 0.03;
/// The lit threshold is at least this far above the border level...
const MIN_STEP: f64 = 8.0;
/// ...and this many noise deviations, up to a limit: ringing of JPEG blocks
/// around a frame line in a corner is no noise of the border's.
const NOISE_STEPS: f64 = 4.0;
const MAX_NOISE_STEP: f64 = 16.0;
/// The corner patches' side, as a fraction of the smaller side (at least 3 px).
const CORNER_FRACTION: f64 = 0.012;
/// The border level is at most this (dark gray borders reach about 45).
const MAX_BORDER_LEVEL: usize = 80;
/// At least this fraction of the outside is border or overlay.
const MIN_DARK_OUTSIDE: f64 = 0.5;
/// Overlays on the border are at least this much brighter than the view's edge.
const OVERLAY_ABOVE_VIEW: f64 = 40.0;
/// A border thinner than this fraction of the frame is no border.
const MIN_BORDER_FRACTION: f64 = 0.001;
/// The detected mask stays this far inside the view's hull (pixels).
const EDGE_MARGIN_PX: f64 = 1.5;
/// The confidence of the whole frame when the corners look like a border but no
/// edge of a view could be followed: too close a call to keep silent.
const NO_EDGE_CONFIDENCE: f64 = 0.3;
/// How deep the dark rim of the hull is trimmed (pixels).
const RIM_TRIM_PX: usize = 2;

/// What the border looks like on the frame's outer ring.
struct Border {
    level: f64,
    noise: f64,
}

/// The detector's version: a mask kept from an earlier detection (the app's
/// sidecar) is used only when it came from this version. Raise it whenever
/// [`detect`] can give another mask for the same frames.
pub const DETECTOR_VERSION: u32 = 1;

/// Detects the field of view from grayscale frames sampled over the procedure.
///
/// # Returns
/// The mask, with its [`FovMask::confidence`]; the whole frame when there is no border.
///
/// # Errors
/// [`FovError::NoFrames`] with no frames, [`FovError::SizeMismatch`] when they differ in size.
pub fn detect(frames: &[GrayPlane]) -> Result<FovMask, FovError> {
    let first = frames.first().ok_or(FovError::NoFrames)?;
    let (w, h) = (first.width, first.height);
    for f in frames {
        if f.width != w || f.height != h || f.data.len() != w * h {
            return Err(FovError::SizeMismatch {
                got_w: f.width,
                got_h: f.height,
                want_w: w,
                want_h: h,
            });
        }
    }
    Ok(detect_plane(&upper_envelope(frames), w, h))
}

/// The per-pixel maximum, or the second largest value with five frames or more.
fn upper_envelope(frames: &[GrayPlane]) -> Vec<u8> {
    let n = frames.first().map_or(0, |f| f.data.len());
    let (mut top, mut second) = (vec![0u8; n], vec![0u8; n]);
    for f in frames {
        for ((t, s), &v) in top.iter_mut().zip(second.iter_mut()).zip(&f.data) {
            if v > *t {
                *s = *t;
                *t = v;
            } else if v > *s {
                *s = v;
            }
        }
    }
    if frames.len() >= 5 { second } else { top }
}

fn detect_plane(m: &[u8], w: usize, h: usize) -> FovMask {
    let full = |confidence: f64| FovMask { confidence, ..FovMask::full(w, h) };
    if w < 16 || h < 16 {
        return full(1.0);
    }
    let o = open_gray(m, w, h, OPEN_GRAY_R);
    let Some(border) = border_at_corners(&o, m, w, h) else {
        return full(1.0);
    };
    let t1 = border.level + MIN_STEP.max((NOISE_STEPS * border.noise).min(MAX_NOISE_STEP));
    let disc_r = (OPEN_DISC_FRACTION * w.min(h) as f32).max(2.0);
    let Some(first) = view_hull(&o, w, h, t1, disc_r) else {
        return full(1.0);
    };
    let inner = level_inside_edge(&o, &first, w, h);
    let contrast = inner - border.level;
    if contrast < MIN_CONTRAST {
        return full(1.0 - contrast_score(contrast) * 0.5);
    }
    let coarse = FovMask::from_spans(FovKind::Full, w, h, &fill_convex(&first, w, h, 0.0));
    let edge = refine_edge(&o, &coarse, border.level, t1, contrast);
    let hull = convex_hull(edge.points);
    if hull.len() < 3 {
        return full(NO_EDGE_CONFIDENCE);
    }
    let spans = fill_convex(&hull, w, h, EDGE_MARGIN_PX);
    let hull_mask = FovMask::from_spans(FovKind::Full, w, h, &spans);
    let mut mask = trim_dark_rim(&hull_mask, &o, border.level + 0.5 * contrast);
    let total = (w * h) as f64;
    let outside = total - mask.area_px() as f64;
    if outside < MIN_BORDER_FRACTION * total {
        return full(1.0);
    }
    let dark = border_fraction_outside(&o, &mask, t1, (inner + OVERLAY_ABOVE_VIEW).max(160.0));
    let corners = dark_corners(&o, &mask, t1);
    let support = edge.support;
    let score = support_score(support) * contrast_score(contrast) * darkness_score(dark);
    if corners < 3 || support < 0.5 || dark < MIN_DARK_OUTSIDE {
        return full(1.0 - score);
    }
    mask.kind = classify(&hull, &mask);
    mask.confidence = score;
    mask
}

/// Removes from the mask's rim, up to [`RIM_TRIM_PX`] deep, the pixels darker
/// than `level` that touch the outside: the last of a soft edge, or compression
/// ringing, that the hull took in. A dark lumen touching the view's edge loses
/// at most those pixels, and never merges with the border.
fn trim_dark_rim(mask: &FovMask, o: &[u8], level: f64) -> FovMask {
    let (w, h) = (mask.width, mask.height);
    let mut inside = mask.to_bitmap();
    for _ in 0..RIM_TRIM_PX {
        let rim: Vec<usize> = (0..w * h)
            .filter(|&i| {
                let (x, y) = (i % w, i / w);
                inside[i]
                    && f64::from(o[i]) < level
                    && ((x > 0 && !inside[i - 1])
                        || (x + 1 < w && !inside[i + 1])
                        || (y > 0 && !inside[i - w])
                        || (y + 1 < h && !inside[i + w]))
            })
            .collect();
        for i in rim {
            inside[i] = false;
        }
    }
    FovMask::from_bitmap(FovKind::Full, w, h, &inside)
}

fn support_score(s: f64) -> f64 {
    ((s - 0.3) / 0.5).clamp(0.0, 1.0)
}
fn contrast_score(c: f64) -> f64 {
    ((c - 8.0) / 16.0).clamp(0.0, 1.0)
}
fn darkness_score(d: f64) -> f64 {
    ((d - MIN_DARK_OUTSIDE) / (0.95 - MIN_DARK_OUTSIDE)).clamp(0.0, 1.0)
}

/// The border's level and noise from the frame's corners, where every shape a
/// scope draws leaves border: the second darkest of the four corner patches'
/// medians (one corner may hold a dark lumen, two may hold text), and the
/// median absolute deviation of the raw frame around it in those patches.
/// `None` when the level is too bright for a border.
fn border_at_corners(o: &[u8], m: &[u8], w: usize, h: usize) -> Option<Border> {
    let c = ((CORNER_FRACTION * w.min(h) as f64).round() as usize).max(3);
    let patch_median = |x0: usize, y0: usize| {
        let mut v: Vec<u8> =
            (y0..y0 + c).flat_map(|y| (x0..x0 + c).map(move |x| o[y * w + x])).collect();
        v.sort_unstable();
        v[v.len() / 2]
    };
    let mut medians = [
        patch_median(0, 0),
        patch_median(w - c, 0),
        patch_median(0, h - c),
        patch_median(w - c, h - c),
    ];
    medians.sort_unstable();
    let level = usize::from(medians[1]);
    if level > MAX_BORDER_LEVEL {
        return None;
    }
    // Noise: deviations of the raw frame in the corner patches at the border's level.
    let mut dev = [0u64; 16];
    let mut k = 0u64;
    for (x0, y0) in [(0, 0), (w - c, 0), (0, h - c), (w - c, h - c)] {
        for y in y0..y0 + c {
            for x in x0..x0 + c {
                let d = (i32::from(m[y * w + x]) - level as i32).unsigned_abs() as usize;
                if d < dev.len() {
                    dev[d] += 1;
                    k += 1;
                }
            }
        }
    }
    let mut acc = 0u64;
    let mad = dev
        .iter()
        .position(|&c| {
            acc += c;
            2 * acc >= k
        })
        .unwrap_or(0);
    Some(Border { level: level as f64, noise: 1.4826 * mad as f64 })
}

/// The convex hull of the largest lit component after the disc opening.
fn view_hull(o: &[u8], w: usize, h: usize, t: f64, disc_r: f32) -> Option<Vec<(f64, f64)>> {
    let lit: Vec<bool> = o.iter().map(|&v| f64::from(v) > t).collect();
    let opened = open_disc(&lit, w, h, disc_r);
    let lab = components_8(runs_of(w, h, |x, y| opened[y * w + x]));
    let biggest = lab.components.iter().max_by_key(|c| c.area)?;
    let mut pts: Vec<(f64, f64)> = Vec::with_capacity(biggest.runs.len() * 2);
    for r in biggest.runs.iter().filter_map(|&i| lab.runs.get(i)) {
        pts.push((f64::from(r.x0), f64::from(r.y)));
        pts.push((f64::from(r.x1 - 1), f64::from(r.y)));
    }
    let hull = convex_hull(pts);
    (hull.len() >= 3).then_some(hull)
}

/// The median level of the view 3 to 10 px inside its hull's edge (the frame's
/// edge does not count as the view's edge).
fn level_inside_edge(o: &[u8], hull: &[(f64, f64)], w: usize, h: usize) -> f64 {
    // The ring between the hull moved 2 and 9 px inwards (its edges on the
    // frame's edge stay): 3 to 10 px from the nearest pixel outside it.
    let (outer, inner) = (fill_convex(hull, w, h, 2.0), fill_convex(hull, w, h, 9.0));
    let mut hist = [0u64; 256];
    let mut n = 0u64;
    for (y, (&(a, b), &(c, d))) in outer.iter().zip(&inner).enumerate() {
        let hole = if d > c { c..d } else { 0..0 };
        for x in (a..b).filter(|x| !hole.contains(x)) {
            hist[usize::from(o[y * w + x as usize])] += 1;
            n += 1;
        }
    }
    let mut acc = 0u64;
    hist.iter()
        .position(|&c| {
            acc += c;
            2 * acc >= n
        })
        .unwrap_or(0) as f64
}

/// The fraction of the pixels outside the mask that are border (≤ `dark`) or
/// overlay drawn on it (≥ `bright`: text, scale bars and icons are far brighter
/// than the view); the rest would be image outside the mask.
fn border_fraction_outside(o: &[u8], mask: &FovMask, dark: f64, bright: f64) -> f64 {
    let (mut border, mut n) = (0u64, 0u64);
    for (&inside, &v) in mask.to_bitmap().iter().zip(o) {
        if !inside {
            n += 1;
            let v = f64::from(v);
            border += u64::from(v <= dark || v >= bright);
        }
    }
    if n == 0 { 0.0 } else { border as f64 / n as f64 }
}

/// How many of the frame's four corners are outside the mask and border.
fn dark_corners(o: &[u8], mask: &FovMask, t: f64) -> usize {
    let (w, h) = (mask.width, mask.height);
    [(1, 1), (w - 2, 1), (1, h - 2), (w - 2, h - 2)]
        .iter()
        .filter(|&&(x, y)| !mask.contains(x, y) && f64::from(o[y * w + x]) <= t)
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Draws a frame: `inside` pixels get a textured bright image with a dark
    /// lumen blob, the rest is black with white text-like bars in the corners.
    fn draw(
        w: usize,
        h: usize,
        inside: impl Fn(f64, f64) -> bool,
        lumen: (f64, f64),
        text: bool,
    ) -> GrayPlane {
        let mut data = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let (xf, yf) = (x as f64, y as f64);
                let v = if inside(xf, yf) {
                    let d = (xf - lumen.0).hypot(yf - lumen.1);
                    if d < 30.0 {
                        3
                    } else {
                        (90.0 + 60.0 * ((xf * 0.13).sin() * (yf * 0.07).cos())) as u8
                    }
                } else if text && y > 8 && y < 20 && (x % 9 < 5) && x < 70 {
                    230 // a patient-name-like overlay in the border
                } else if text && y > h - 14 && y < h - 10 && x > w - 90 && x < w - 20 {
                    255 // a scale bar
                } else {
                    (x * 7 + y * 3) as u8 % 9 // compression noise
                };
                data[y * w + x] = v;
            }
        }
        GrayPlane { width: w, height: h, data }
    }

    fn truth(w: usize, h: usize, inside: impl Fn(f64, f64) -> bool) -> FovMask {
        let bits: Vec<bool> = (0..w * h).map(|i| inside((i % w) as f64, (i / w) as f64)).collect();
        FovMask::from_bitmap(FovKind::Mask, w, h, &bits)
    }

    fn frames(w: usize, h: usize, inside: &dyn Fn(f64, f64) -> bool, text: bool) -> Vec<GrayPlane> {
        [(150.0, 120.0), (180.0, 140.0), (120.0, 100.0)]
            .iter()
            .map(|&l| draw(w, h, inside, l, text))
            .collect()
    }

    #[test]
    fn detects_circle_with_text_in_border() {
        let (w, h) = (320, 256);
        let inside = |x: f64, y: f64| (x - 160.0).hypot(y - 128.0) <= 110.0;
        let m = detect(&frames(w, h, &inside, true)).unwrap();
        assert_eq!(m.kind, FovKind::Circle);
        let iou = m.iou(&truth(w, h, inside));
        assert!(iou > 0.97, "iou {iou}");
        assert!(m.confidence > 0.8, "confidence {}", m.confidence);
    }

    #[test]
    fn detects_octagon() {
        let (w, h) = (320, 256);
        let inside = |x: f64, y: f64| {
            let (dx, dy) = ((x - 160.0).abs(), (y - 128.0).abs());
            dx <= 115.0 && dy <= 115.0 && dx + dy <= 165.0
        };
        let m = detect(&frames(w, h, &inside, true)).unwrap();
        assert_eq!(m.kind, FovKind::Octagon);
        assert!(m.iou(&truth(w, h, inside)) > 0.97);
    }

    #[test]
    fn detects_rounded_rectangle_touching_frame_edges() {
        let (w, h) = (320, 256);
        // Fills the frame top to bottom with rounded (black) corners.
        let inside = |x: f64, y: f64| {
            let (dx, dy) =
                (((x - 159.5).abs() - 120.0).max(0.0), ((y - 127.5).abs() - 88.0).max(0.0));
            (x - 159.5).abs() <= 150.0 && dx.hypot(dy) <= 40.0
        };
        let m = detect(&frames(w, h, &inside, false)).unwrap();
        assert_eq!(m.kind, FovKind::RoundedRect);
        assert!(m.iou(&truth(w, h, inside)) > 0.97);
    }

    #[test]
    fn border_free_frame_gives_whole_frame() {
        let (w, h) = (200, 160);
        let m = detect(&frames(w, h, &|_, _| true, false)).unwrap();
        assert_eq!(m.kind, FovKind::Full);
        assert_eq!(m.area_px(), (w * h) as u64);
        assert!(m.confidence > 0.9, "confidence {}", m.confidence);
    }

    #[test]
    fn vignetted_border_free_frame_gives_whole_frame() {
        // Corners fade smoothly to near black: no sharp edge, so no border.
        let (w, h) = (200, 160);
        let mut f = GrayPlane { width: w, height: h, data: vec![0; w * h] };
        for y in 0..h {
            for x in 0..w {
                let r = (x as f64 - 100.0).hypot(y as f64 - 80.0) / 128.0;
                f.data[y * w + x] = (200.0 * (1.0 - r).max(0.0).powf(0.9)) as u8;
            }
        }
        let m = detect(&[f]).unwrap();
        assert_eq!(m.area_px(), (w * h) as u64);
    }

    #[test]
    fn lumen_at_the_frame_corner_of_a_border_free_frame_is_not_a_border() {
        let (w, h) = (200, 160);
        let f = draw(w, h, |_, _| true, (5.0, 5.0), false);
        let m = detect(&[f]).unwrap();
        assert_eq!(m.area_px(), (w * h) as u64);
    }
}
