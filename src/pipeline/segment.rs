//! Lumen segmentation by intensity (paper §3.2, METHOD step 1.2–1.6).
//!
//! Grayscale with OpenCV's fixed-point weights, a min-max stretch inside the field
//! of view, a threshold at ≤ 50, 8-connected components, and the qualifying rule:
//! a component counts when its area exceeds a fraction of the analysed area and
//! its box holds the darkest pixel.

use serde::Serialize;

use super::fov::{FovError, FovMask};
use super::frame::{BoxXywh, GrayPlane, RgbFrame};
use super::label::{Labelling, Run, components_8};

/// Segmentation parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SegmentParams {
    /// A pixel is foreground when its stretched value is ≤ this (paper: 50).
    pub threshold: u8,
    /// A component qualifies when its area is more than this fraction of the FOV's
    /// pixel count (paper: 10 000 px at 1120×800, i.e. 10 000 / 896 000).
    pub min_area_fraction: f64,
}

impl Default for SegmentParams {
    fn default() -> Self {
        Self { threshold: 50, min_area_fraction: 10_000.0 / 896_000.0 }
    }
}

/// The outcome of segmenting one frame.
#[derive(Clone, Debug, Default)]
pub struct Segmentation {
    /// The darkest pixel: the first minimum of the stretched image inside the FOV, row-major.
    pub darkest: Option<(i64, i64)>,
    /// Qualifying component boxes, in label order (the tracker's detections).
    pub detections: Vec<BoxXywh>,
    /// Runs of the qualifying components, for drawing the lumen mask.
    pub lumen_runs: Vec<Run>,
    /// Runs of the component that holds the darkest pixel, qualifying or not
    /// (step 2 looks there when a narrow lumen is below the area rule).
    pub darkest_runs: Vec<Run>,
    /// Gray minimum and maximum inside the FOV, before the stretch.
    pub gray_range: (u8, u8),
}

#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    #[error(transparent)]
    Fov(#[from] FovError),
}

/// OpenCV's BGR→GRAY with fixed-point rounding:
/// Y = (4899 R + 9617 G + 1868 B + 8192) >> 14 (0.299, 0.587, 0.114 at 14 bits).
#[inline]
pub fn gray_pixel(r: u8, g: u8, b: u8) -> u8 {
    ((4899 * u32::from(r) + 9617 * u32::from(g) + 1868 * u32::from(b) + 8192) >> 14) as u8
}

/// Converts a frame to gray into `dst`, reusing its buffer.
pub fn gray_into(frame: &RgbFrame, dst: &mut GrayPlane) {
    dst.width = frame.width;
    dst.height = frame.height;
    dst.data.resize(frame.data.len() / 3, 0);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, as checked just above.
        unsafe { gray_avx2(&frame.data, &mut dst.data) };
        return;
    }
    gray_pixels(&frame.data, &mut dst.data);
}

/// The gray loop; with AVX2 the compiler turns its stride-3 loads into
/// shuffles and the weighted sum into vector multiplies (6× fewer instructions).
#[inline(always)]
fn gray_pixels(rgb: &[u8], gray: &mut [u8]) {
    for (g, p) in gray.iter_mut().zip(rgb.as_chunks::<3>().0) {
        *g = gray_pixel(p[0], p[1], p[2]);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gray_avx2(rgb: &[u8], gray: &mut [u8]) {
    gray_pixels(rgb, gray);
}

/// Converts a frame to gray.
pub fn gray(frame: &RgbFrame) -> GrayPlane {
    let mut g = GrayPlane::default();
    gray_into(frame, &mut g);
    g
}

/// The min-max stretch as OpenCV's `normalize(…, 0, 255, NORM_MINMAX)` computes it
/// on 8-bit images: scale = 255/(max − min), shift = −min·scale, and
/// v' = round_half_even(v·scale + shift) in single precision. A flat image
/// (max = min) maps to 0.
pub fn stretch_lut(min: u8, max: u8) -> [u8; 256] {
    let mut lut = [0u8; 256];
    if max <= min {
        return lut;
    }
    let scale = 255.0f64 / f64::from(max - min);
    let shift = -f64::from(min) * scale;
    let (a, b) = (scale as f32, shift as f32);
    for (v, out) in lut.iter_mut().enumerate() {
        let y = (v as f32) * a + b;
        *out = y.round_ties_even().clamp(0.0, 255.0) as u8;
    }
    lut
}

/// Segments the lumen of one grayscale frame.
///
/// # Arguments
/// * `gray` - the frame in OpenCV gray, see [`gray_into`].
/// * `fov` - the field of view; pixels outside it are never foreground.
/// * `params` - threshold and area fraction.
///
/// # Returns
/// The darkest pixel and the qualifying boxes in label order.
///
/// # Errors
/// [`SegmentError::Fov`] when the frame and the mask differ in size.
pub fn lumen_gray(
    gray: &GrayPlane,
    fov: &FovMask,
    params: &SegmentParams,
) -> Result<Segmentation, SegmentError> {
    fov.check_size(gray.width, gray.height)?;
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, as checked just above.
        return Ok(unsafe { lumen_checked_avx2(gray, fov, params) });
    }
    Ok(lumen_checked(gray, fov, params))
}

/// [`lumen_checked`] compiled for AVX2 (wider reductions over the rows).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn lumen_checked_avx2(gray: &GrayPlane, fov: &FovMask, params: &SegmentParams) -> Segmentation {
    lumen_checked(gray, fov, params)
}

/// [`lumen_gray`] once the sizes are checked.
#[inline(always)]
fn lumen_checked(gray: &GrayPlane, fov: &FovMask, params: &SegmentParams) -> Segmentation {
    let w = gray.width;
    // Min, max and first minimum inside the FOV, row-major.
    let (mut lo, mut hi) = (u8::MAX, u8::MIN);
    let mut darkest: Option<(i64, i64)> = None;
    for y in 0..gray.height {
        for &(a, b) in fov.row(y) {
            let (a, b) = (a as usize, b as usize);
            let Some(row) = gray.data.get(y * w + a..y * w + b) else { continue };
            // Vector reductions per run (folds: `Iterator::min` on references
            // does not vectorise); the first minimum is looked for only when the
            // run holds a new one.
            if row.is_empty() {
                continue;
            }
            let (rmin, rmax) = (min_of(row), max_of(row));
            if rmin < lo {
                lo = rmin;
                let i = row.iter().position(|&v| v == rmin).unwrap_or(0);
                darkest = Some(((a + i) as i64, y as i64));
            }
            hi = hi.max(rmax);
        }
    }
    let Some(darkest_px) = darkest else {
        return Segmentation::default();
    };
    // The stretch is monotonic, so "stretched ≤ threshold" is one gray
    // threshold: v ≤ t, with t the largest gray level that stretches to at most
    // the threshold (the darkest pixel always qualifies, so t exists).
    let lut = stretch_lut(lo, hi);
    let t = (0..=255u8).rev().find(|&v| lut[usize::from(v)] <= params.threshold).unwrap_or(lo);
    // Runs of foreground inside the FOV.
    let mut runs = Vec::new();
    for y in 0..gray.height {
        for &(a, b) in fov.row(y) {
            let a = a as usize;
            let Some(row) = gray.data.get(y * w + a..y * w + b as usize) else { continue };
            let mut x = 0;
            while let Some(k) = first_where(&row[x..], |b| min_of(b) <= t, |v| v <= t) {
                let x0 = x + k;
                let x1 = x0
                    + first_where(&row[x0..], |b| max_of(b) > t, |v| v > t)
                        .unwrap_or(row.len() - x0);
                runs.push(Run { y: y as u32, x0: (a + x0) as u32, x1: (a + x1) as u32 });
                x = x1;
            }
        }
    }
    let Labelling { runs, components } = components_8(runs);
    let min_area = qualifying_area(fov.area_px(), params.min_area_fraction);
    let mut detections = Vec::new();
    let mut lumen_runs = Vec::new();
    let mut darkest_runs = Vec::new();
    for c in &components {
        let holds = c.runs.iter().filter_map(|&i| runs.get(i)).any(|r| {
            i64::from(r.y) == darkest_px.1
                && i64::from(r.x0) <= darkest_px.0
                && darkest_px.0 < i64::from(r.x1)
        });
        if holds {
            darkest_runs.extend(c.runs.iter().filter_map(|&i| runs.get(i).copied()));
        }
        if c.area as f64 > min_area && c.bbox.holds_point(darkest_px.0, darkest_px.1) {
            detections.push(c.bbox);
            lumen_runs.extend(c.runs.iter().filter_map(|&i| runs.get(i).copied()));
        }
    }
    lumen_runs.sort_unstable_by_key(|r| (r.y, r.x0));
    darkest_runs.sort_unstable_by_key(|r| (r.y, r.x0));
    Segmentation { darkest, detections, lumen_runs, darkest_runs, gray_range: (lo, hi) }
}

#[inline(always)]
fn min_of(v: &[u8]) -> u8 {
    v.iter().fold(u8::MAX, |a, &b| a.min(b))
}

#[inline(always)]
fn max_of(v: &[u8]) -> u8 {
    v.iter().fold(u8::MIN, |a, &b| a.max(b))
}

/// The first index of `row` where `pred` holds. Whole blocks of 32 are tested
/// first with `block_has` (a vector reduction that says whether any pixel of
/// the block satisfies `pred`), so long runs of background cost little.
#[inline(always)]
fn first_where(
    row: &[u8],
    block_has: impl Fn(&[u8]) -> bool,
    pred: impl Fn(u8) -> bool + Copy,
) -> Option<usize> {
    const BLOCK: usize = 32;
    let mut blocks = row.chunks_exact(BLOCK);
    for (i, block) in (&mut blocks).enumerate() {
        if block_has(block) {
            return block.iter().position(|&v| pred(v)).map(|k| i * BLOCK + k);
        }
    }
    let tail = blocks.remainder();
    tail.iter().position(|&v| pred(v)).map(|k| row.len() - tail.len() + k)
}

/// Segments the lumen of an RGB frame; see [`lumen_gray`].
pub fn lumen(
    frame: &RgbFrame,
    fov: &FovMask,
    params: &SegmentParams,
) -> Result<Segmentation, SegmentError> {
    lumen_gray(&gray(frame), fov, params)
}

/// The area a component must exceed: fraction × analysed area, rounded to 1e-6 px
/// so that the paper's 10 000 px at 1120×800 comes out exactly.
pub fn qualifying_area(fov_area_px: u64, fraction: f64) -> f64 {
    (fraction * fov_area_px as f64 * 1e6).round() / 1e6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gray_matches_opencv_fixed_point() {
        // Values computed by hand from (4899 R + 9617 G + 1868 B + 8192) >> 14.
        assert_eq!(gray_pixel(255, 255, 255), 255);
        assert_eq!(gray_pixel(0, 0, 0), 0);
        assert_eq!(gray_pixel(255, 0, 0), 76); // 0.299·255 = 76.2
        assert_eq!(gray_pixel(0, 255, 0), 150); // 0.587·255 = 149.7
        assert_eq!(gray_pixel(0, 0, 255), 29); // 0.114·255 = 29.07
        assert_eq!(gray_pixel(10, 20, 30), 18); // (48990+192340+56040+8192)>>14 = 18
        // Fixed point differs from rounding 0.299R + 0.587G + 0.114B in floats here:
        // 0.114·250 = 28.5 → 28, but (1868·250 + 8192) >> 14 = 29.
        assert_eq!(gray_pixel(0, 0, 250), 29);
    }

    #[test]
    fn whole_frame_gray_equals_the_pixel_formula_on_every_path() {
        // 1 000 003 pixels: the vector path (AVX2 where the CPU has it) and its tail.
        let (w, h) = (1_000_003, 1);
        let mut state = 7u64;
        let data: Vec<u8> = (0..w * h * 3)
            .map(|_| {
                state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                (state >> 56) as u8
            })
            .collect();
        let frame = RgbFrame { width: w, height: h, data };
        let g = gray(&frame);
        let want: Vec<u8> =
            frame.data.chunks_exact(3).map(|p| gray_pixel(p[0], p[1], p[2])).collect();
        assert!(g.data == want);
        let mut scalar = vec![0u8; w * h];
        gray_pixels(&frame.data, &mut scalar);
        assert!(scalar == want);
    }

    #[test]
    fn stretch_maps_range_to_full_scale_with_half_even_rounding() {
        let lut = stretch_lut(10, 112); // range 102: scale 2.5
        assert_eq!(lut[10], 0);
        assert_eq!(lut[112], 255);
        assert_eq!(lut[11], 2); // 2.5 rounds to even
        assert_eq!(lut[12], 5);
        assert_eq!(lut[13], 8); // 7.5 rounds to even
        assert_eq!(stretch_lut(7, 7), [0; 256]);
    }

    fn plane(w: usize, h: usize, f: impl Fn(usize, usize) -> u8) -> GrayPlane {
        let data = (0..w * h).map(|i| f(i % w, i / w)).collect();
        GrayPlane { width: w, height: h, data }
    }

    #[test]
    fn threshold_is_inclusive_at_fifty() {
        // Stretch is the identity on 0..=255; a blob at exactly 50 is foreground, 51 is not.
        // The darkest pixel sits inside the blob so the blob's box holds it.
        for (v, expect) in [(50u8, 1usize), (51, 0)] {
            let g2 = plane(100, 100, |x, y| match (x, y) {
                (30, 30) => 0,
                (99, 99) => 255,
                (10..=59, 10..=59) => v,
                _ => 200,
            });
            let s = lumen_gray(
                &g2,
                &FovMask::full(100, 100),
                &SegmentParams { threshold: 50, min_area_fraction: 0.1 },
            )
            .unwrap();
            assert_eq!(s.detections.len(), expect, "value {v}");
        }
    }

    #[test]
    fn stretch_and_darkest_pixel_are_taken_inside_the_fov() {
        // Outside the circle the frame is black (0); inside, values 100..=200 and a
        // blob at 120. Stretched over the FOV only, 120 maps to 51 → not foreground;
        // over the whole frame it would map to 153 → also not; so use a blob at 115:
        // FOV stretch (115−100)·255/100 = 38.25 → foreground, and the black border is never foreground.
        let w = 120;
        let fov = FovMask::circle(w, w, 59.5, 59.5, 50.0).unwrap();
        let g = plane(w, w, |x, y| {
            if !fov.contains(x, y) {
                0
            } else if (x, y) == (60, 100) {
                200
            } else if (40..80).contains(&x) && (40..80).contains(&y) {
                if (x, y) == (41, 41) { 100 } else { 115 }
            } else {
                190
            }
        });
        let s = lumen_gray(&g, &fov, &SegmentParams::default()).unwrap();
        assert_eq!(s.gray_range, (100, 200));
        assert_eq!(s.darkest, Some((41, 41)));
        assert_eq!(s.detections, vec![BoxXywh::new(40, 40, 40, 40)]);
        // With the whole frame as FOV, the black border is the darkest and the
        // largest foreground region; its box holds the darkest pixel.
        let full = lumen_gray(&g, &FovMask::full(w, w), &SegmentParams::default()).unwrap();
        assert_eq!(full.darkest, Some((0, 0)));
        assert_eq!(full.detections, vec![BoxXywh::new(0, 0, 120, 120)]);
    }

    #[test]
    fn area_fraction_is_strictly_greater() {
        // 1120×800 frame: the paper's 10 000 px limit exactly.
        assert_eq!(
            qualifying_area(1120 * 800, SegmentParams::default().min_area_fraction),
            10_000.0
        );
        let (w, h) = (200usize, 100usize); // 20 000 px; fraction 0.05 → 1000 px
        let params = SegmentParams { threshold: 50, min_area_fraction: 0.05 };
        for (side_w, expect) in [(10usize, 0usize), (11, 1)] {
            // A 100×side_w blob: 1000 px does not qualify, 1100 does.
            let g = plane(w, h, |x, y| {
                if x < side_w && y < 100 { if (x, y) == (0, 0) { 0 } else { 10 } } else { 255 }
            });
            let s = lumen_gray(&g, &FovMask::full(w, h), &params).unwrap();
            assert_eq!(s.detections.len(), expect, "blob width {side_w}");
        }
    }

    #[test]
    fn component_must_hold_the_darkest_pixel() {
        let (w, h) = (100, 100);
        let params = SegmentParams { threshold: 50, min_area_fraction: 0.01 };
        // Two big dark blobs; the darkest pixel is a lone pixel outside both boxes.
        let g = plane(w, h, |x, y| match (x, y) {
            (90, 5) => 0,
            (5..=30, 5..=30) | (5..=30, 60..=90) => 20,
            _ => 250,
        });
        let s = lumen_gray(&g, &FovMask::full(w, h), &params).unwrap();
        assert_eq!(s.darkest, Some((90, 5)));
        assert!(s.detections.is_empty());
        // An L-shaped blob with box (5, 60, 26, 31): the darkest pixel at its far
        // corner (x+w, y+h) = (31, 91) touches no blob pixel, yet the box holds it.
        for (px, expect) in [(31usize, 1usize), (32, 0)] {
            let g = plane(w, h, |x, y| match (x, y) {
                (x, 91) if x == px => 0,
                (5..=30, 5..=30) | (5..=30, 60..=75) | (5..=10, 76..=90) => 20,
                _ => 250,
            });
            let s = lumen_gray(&g, &FovMask::full(w, h), &params).unwrap();
            assert_eq!(s.detections.len(), expect, "darkest at x {px}");
            if expect == 1 {
                assert_eq!(s.detections, vec![BoxXywh::new(5, 60, 26, 31)]);
            }
        }
    }

    #[test]
    fn diagonal_touch_makes_one_component() {
        let (w, h) = (60, 60);
        let params = SegmentParams { threshold: 50, min_area_fraction: 0.05 };
        // Two 15×15 squares touching only at a corner: 8-connected, so one 450 px component
        // (> 180 px) whose box holds the darkest pixel.
        let g = plane(w, h, |x, y| match (x, y) {
            (5, 5) => 0,
            (0..=14, 0..=14) | (15..=29, 15..=29) => 30,
            _ => 200,
        });
        let s = lumen_gray(&g, &FovMask::full(w, h), &params).unwrap();
        assert_eq!(s.detections, vec![BoxXywh::new(0, 0, 30, 30)]);
    }

    #[test]
    fn size_mismatch_is_an_error() {
        let g = plane(10, 10, |_, _| 0);
        assert!(lumen_gray(&g, &FovMask::full(11, 10), &SegmentParams::default()).is_err());
    }
}
