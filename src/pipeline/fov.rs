//! The scope's field-of-view mask (METHOD step 1.2).
//!
//! Real scopes show a black border or black corners around a circular, octagonal
//! or rounded-rectangular image. Pixels outside the field of view are never
//! foreground, and the stretch and darkest pixel are taken inside it only. On
//! frames with no border the mask is the whole frame, so every rule reduces
//! exactly to the paper's.
//!
//! Every shape handled here is convex, so the mask is stored as one span of
//! columns per row.

use serde::Serialize;

use super::frame::{BoxXywh, GrayPlane};
use super::label::{components_8, runs_of};

/// The shape a mask was drawn from or recognised as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FovKind {
    /// No border: the whole frame.
    Full,
    Circle,
    Octagon,
    RoundedRect,
}

/// A convex field-of-view mask: for each row, the columns `[x0, x1)` inside it.
#[derive(Clone, Debug, PartialEq)]
pub struct FovMask {
    pub kind: FovKind,
    pub width: usize,
    pub height: usize,
    spans: Vec<(u32, u32)>,
}

/// How the user asks for the mask (`--fov auto|none|circle:cx,cy,r`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FovSpec {
    Auto,
    None,
    Circle { cx: f64, cy: f64, r: f64 },
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FovError {
    #[error("invalid field-of-view spec '{0}': expected auto, none or circle:cx,cy,r")]
    BadSpec(String),
    #[error(
        "field-of-view circle (cx {cx}, cy {cy}, r {r}) does not overlap the {width}x{height} frame"
    )]
    Empty { cx: f64, cy: f64, r: f64, width: usize, height: usize },
    #[error("no frames to detect the field of view from")]
    NoFrames,
    #[error("frame of {got_w}x{got_h} does not match the field-of-view mask of {want_w}x{want_h}")]
    SizeMismatch { got_w: usize, got_h: usize, want_w: usize, want_h: usize },
}

impl std::str::FromStr for FovSpec {
    type Err = FovError;
    fn from_str(s: &str) -> Result<Self, FovError> {
        let bad = || FovError::BadSpec(s.to_string());
        match s {
            "auto" => Ok(Self::Auto),
            "none" | "full" => Ok(Self::None),
            _ => {
                let rest = s.strip_prefix("circle:").ok_or_else(bad)?;
                let v: Vec<f64> = rest
                    .split(',')
                    .map(|t| t.trim().parse::<f64>().map_err(|_| bad()))
                    .collect::<Result<_, _>>()?;
                match v.as_slice() {
                    [cx, cy, r]
                        if cx.is_finite() && cy.is_finite() && r.is_finite() && *r > 0.0 =>
                    {
                        Ok(Self::Circle { cx: *cx, cy: *cy, r: *r })
                    }
                    _ => Err(bad()),
                }
            }
        }
    }
}

/// The JSON form of a mask: `{"kind", "bbox": [x,y,w,h], "area_px"}`.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FovReport {
    pub kind: FovKind,
    pub bbox: BoxXywh,
    pub area_px: u64,
}

impl FovMask {
    /// The whole frame.
    pub fn full(width: usize, height: usize) -> Self {
        Self { kind: FovKind::Full, width, height, spans: vec![(0, width as u32); height] }
    }

    /// A disc of centre (cx, cy) and radius r, in pixel-centre coordinates:
    /// pixel (x, y) is inside when (x − cx)² + (y − cy)² ≤ r².
    ///
    /// # Errors
    /// [`FovError::Empty`] when the disc covers no pixel of the frame.
    pub fn circle(width: usize, height: usize, cx: f64, cy: f64, r: f64) -> Result<Self, FovError> {
        let mut spans = vec![(0u32, 0u32); height];
        for (y, span) in spans.iter_mut().enumerate() {
            let dy = y as f64 - cy;
            let q = r * r - dy * dy;
            if q < 0.0 {
                continue;
            }
            let half = q.sqrt();
            let x0 = (cx - half).ceil().max(0.0);
            let x1 = ((cx + half).floor() + 1.0).min(width as f64);
            if x1 > x0 {
                *span = (x0 as u32, x1 as u32);
            }
        }
        let mask = Self { kind: FovKind::Circle, width, height, spans };
        if mask.area_px() == 0 {
            return Err(FovError::Empty { cx, cy, r, width, height });
        }
        Ok(mask)
    }

    /// Builds the mask the user asked for; `Auto` needs frames, see [`detect`].
    pub fn from_spec(
        spec: FovSpec,
        width: usize,
        height: usize,
        frames: &[GrayPlane],
    ) -> Result<Self, FovError> {
        match spec {
            FovSpec::None => Ok(Self::full(width, height)),
            FovSpec::Circle { cx, cy, r } => Self::circle(width, height, cx, cy, r),
            FovSpec::Auto => detect(frames),
        }
    }

    /// Columns `[x0, x1)` inside the mask on row `y` (empty outside the frame).
    pub fn span(&self, y: usize) -> (usize, usize) {
        self.spans.get(y).map_or((0, 0), |&(a, b)| (a as usize, b as usize))
    }

    pub fn contains(&self, x: usize, y: usize) -> bool {
        let (a, b) = self.span(y);
        a <= x && x < b
    }

    pub fn area_px(&self) -> u64 {
        self.spans.iter().map(|&(a, b)| u64::from(b.saturating_sub(a))).sum()
    }

    /// The smallest box that holds the mask.
    pub fn bbox(&self) -> BoxXywh {
        let rows: Vec<(usize, &(u32, u32))> =
            self.spans.iter().enumerate().filter(|(_, s)| s.1 > s.0).collect();
        let (Some(first), Some(last)) = (rows.first(), rows.last()) else {
            return BoxXywh::new(0, 0, 0, 0);
        };
        let x0 = rows.iter().map(|(_, s)| s.0).min().unwrap_or(0);
        let x1 = rows.iter().map(|(_, s)| s.1).max().unwrap_or(0);
        BoxXywh::new(
            i64::from(x0),
            first.0 as i64,
            i64::from(x1 - x0),
            (last.0 - first.0 + 1) as i64,
        )
    }

    pub fn report(&self) -> FovReport {
        FovReport { kind: self.kind, bbox: self.bbox(), area_px: self.area_px() }
    }

    /// Checks that a frame has the mask's size.
    pub fn check_size(&self, width: usize, height: usize) -> Result<(), FovError> {
        if width == self.width && height == self.height {
            Ok(())
        } else {
            Err(FovError::SizeMismatch {
                got_w: width,
                got_h: height,
                want_w: self.width,
                want_h: self.height,
            })
        }
    }

    /// Intersection over union with another mask of the same size (for accuracy checks).
    pub fn iou(&self, other: &FovMask) -> f64 {
        let mut inter = 0u64;
        let mut union = 0u64;
        for y in 0..self.height.max(other.height) {
            let (a0, a1) = self.span(y);
            let (b0, b1) = other.span(y);
            let la = a1.saturating_sub(a0) as u64;
            let lb = b1.saturating_sub(b0) as u64;
            let li = a1.min(b1).saturating_sub(a0.max(b0)) as u64;
            inter += li;
            union += la + lb - li;
        }
        if union == 0 { 1.0 } else { inter as f64 / union as f64 }
    }
}

/// A pixel is "lit" in the per-pixel maximum over the sampled frames when brighter than this.
const LIT_LEVEL: u8 = 24;
/// Outside a real mask, at least this fraction of pixels is near black (text and scale bars take the rest).
const BORDER_DARK_FRACTION: f64 = 0.85;
/// A border thinner than this fraction of the frame is no border.
const MIN_BORDER_FRACTION: f64 = 0.004;
/// The detected mask stays this far inside the lit region's hull (pixels)...
const EDGE_MARGIN_PX: f64 = 1.0;
/// ...or this fraction of its equivalent radius, whichever is larger.
const EDGE_MARGIN_FRACTION: f64 = 0.004;
/// The FOV edge is sharp: mean brightness just inside must exceed just outside by this much.
const EDGE_CONTRAST: f64 = 20.0;

/// Detects the field of view from grayscale frames sampled over the procedure.
///
/// The per-pixel maximum over the samples removes the moving dark lumen. The
/// largest lit 8-connected component is the image (text and scale bars in the
/// border form smaller components); its convex hull is the mask. The mask is
/// the whole frame unless the outside is near black and the edge is sharp, so
/// border-free frames, even vignetted ones, keep the paper's rules exactly.
///
/// # Errors
/// [`FovError::NoFrames`] with no frames, [`FovError::SizeMismatch`] when they differ in size.
pub fn detect(frames: &[GrayPlane]) -> Result<FovMask, FovError> {
    let first = frames.first().ok_or(FovError::NoFrames)?;
    let (w, h) = (first.width, first.height);
    let mut max = first.data.clone();
    for f in &frames[1..] {
        if f.width != w || f.height != h {
            return Err(FovError::SizeMismatch {
                got_w: f.width,
                got_h: f.height,
                want_w: w,
                want_h: h,
            });
        }
        for (m, &v) in max.iter_mut().zip(&f.data) {
            *m = (*m).max(v);
        }
    }
    let full = FovMask::full(w, h);
    let lab = components_8(runs_of(w, h, |x, y| max[y * w + x] > LIT_LEVEL));
    let Some(biggest) = lab.components.iter().max_by_key(|c| c.area) else {
        return Ok(full);
    };
    // Extreme points of the image component on each row, then their convex hull.
    let mut ends: Vec<(i64, i64, i64)> = Vec::new(); // (y, xmin, xmax_inclusive)
    for &ri in &biggest.runs {
        let r = lab.runs[ri];
        let (y, a, b) = (i64::from(r.y), i64::from(r.x0), i64::from(r.x1) - 1);
        match ends.iter_mut().find(|e| e.0 == y) {
            Some(e) => {
                e.1 = e.1.min(a);
                e.2 = e.2.max(b);
            }
            None => ends.push((y, a, b)),
        }
    }
    let mut pts: Vec<(i64, i64)> = Vec::with_capacity(ends.len() * 2);
    for &(y, a, b) in &ends {
        pts.push((a, y));
        pts.push((b, y));
    }
    let hull = convex_hull(pts);
    // Shrink the hull away from the FOV edge, where compression ringing and
    // blur light pixels that belong to the black border.
    let r_eq = (biggest.area as f64 / std::f64::consts::PI).sqrt();
    let spans = fill_convex(&hull, w, h, EDGE_MARGIN_PX.max(EDGE_MARGIN_FRACTION * r_eq));
    let mut mask = FovMask { kind: FovKind::Full, width: w, height: h, spans };
    let total = (w * h) as f64;
    let outside = total - mask.area_px() as f64;
    if outside < MIN_BORDER_FRACTION * total {
        return Ok(full);
    }
    // The outside must be near black...
    let mut dark = 0u64;
    for y in 0..h {
        let (a, b) = mask.span(y);
        for x in (0..a).chain(b..w) {
            if max[y * w + x] <= LIT_LEVEL / 2 {
                dark += 1;
            }
        }
    }
    if (dark as f64) < BORDER_DARK_FRACTION * outside {
        return Ok(full);
    }
    // ...and the edge sharp: compare 3 px inside with 3 px outside along each row's ends.
    let (mut inside_sum, mut outside_sum, mut n) = (0f64, 0f64, 0f64);
    for y in 0..h {
        let (a, b) = mask.span(y);
        if b <= a + 8 {
            continue;
        }
        if a >= 3 {
            inside_sum += f64::from(max[y * w + a + 3]);
            outside_sum += f64::from(max[y * w + a - 3]);
            n += 1.0;
        }
        if b + 3 <= w {
            inside_sum += f64::from(max[y * w + b - 4]);
            outside_sum += f64::from(max[y * w + b + 2]);
            n += 1.0;
        }
    }
    if n > 0.0 && (inside_sum - outside_sum) / n < EDGE_CONTRAST {
        return Ok(full);
    }
    mask.kind = classify(&hull, &mask);
    Ok(mask)
}

/// Names the hull's shape: a circle when a least-squares circle fits its boundary
/// within 1.5 % of the radius, else a rounded rectangle when it fills at least 93 %
/// of its bounding box, else an octagon.
fn classify(hull: &[(i64, i64)], mask: &FovMask) -> FovKind {
    let b = mask.bbox();
    let fill = mask.area_px() as f64 / (b.w * b.h).max(1) as f64;
    // Sample the boundary densely along the hull edges for the circle fit.
    let mut pts = Vec::new();
    for i in 0..hull.len() {
        let (x0, y0) = hull[i];
        let (x1, y1) = hull[(i + 1) % hull.len()];
        let steps = ((x1 - x0).abs().max((y1 - y0).abs())).max(1);
        for s in 0..steps {
            let t = s as f64 / steps as f64;
            pts.push((x0 as f64 + t * (x1 - x0) as f64, y0 as f64 + t * (y1 - y0) as f64));
        }
    }
    // Circles that touch the frame edge are cut: only count points off the frame edge.
    let inner: Vec<(f64, f64)> = pts
        .into_iter()
        .filter(|&(x, y)| {
            x > 1.0 && y > 1.0 && x < (mask.width - 2) as f64 && y < (mask.height - 2) as f64
        })
        .collect();
    if let Some((cx, cy, r)) = fit_circle(&inner) {
        let rms = (inner.iter().map(|&(x, y)| ((x - cx).hypot(y - cy) - r).powi(2)).sum::<f64>()
            / inner.len() as f64)
            .sqrt();
        if rms < 0.015 * r && fill < 0.9 {
            return FovKind::Circle;
        }
    }
    if fill >= 0.93 { FovKind::RoundedRect } else { FovKind::Octagon }
}

/// Algebraic (Kåsa) least-squares circle fit: minimises Σ (x² + y² + D x + E y + F)².
/// Returns (cx, cy, r), or `None` with fewer than three points or a degenerate set.
pub fn fit_circle(pts: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) =
        (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let (mut suu, mut svv, mut suv, mut suuu, mut svvv, mut suvv, mut svuu) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y) in pts {
        let (u, v) = (x - mx, y - my);
        suu += u * u;
        svv += v * v;
        suv += u * v;
        suuu += u * u * u;
        svvv += v * v * v;
        suvv += u * v * v;
        svuu += v * u * u;
    }
    let det = suu * svv - suv * suv;
    if det.abs() < 1e-12 {
        return None;
    }
    let bu = 0.5 * (suuu + suvv);
    let bv = 0.5 * (svvv + svuu);
    let uc = (bu * svv - bv * suv) / det;
    let vc = (suu * bv - suv * bu) / det;
    let r = (uc * uc + vc * vc + (suu + svv) / n).sqrt();
    Some((uc + mx, vc + my, r))
}

/// Andrew's monotone chain; returns the hull counter-clockwise without repeats.
fn convex_hull(mut pts: Vec<(i64, i64)>) -> Vec<(i64, i64)> {
    pts.sort_unstable();
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: (i64, i64), a: (i64, i64), b: (i64, i64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut lower: Vec<(i64, i64)> = Vec::new();
    for &p in &pts {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0 {
            lower.pop();
        }
        lower.push(p);
    }
    let mut upper: Vec<(i64, i64)> = Vec::new();
    for &p in pts.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0 {
            upper.pop();
        }
        upper.push(p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

/// Row spans of a convex polygon (vertices at pixel centres) shrunk by `margin`
/// pixels: the intersection of its edges' half-planes, each moved inward, except
/// edges that lie on the frame border, which are the frame's limits and not the FOV's.
fn fill_convex(poly: &[(i64, i64)], width: usize, height: usize, margin: f64) -> Vec<(u32, u32)> {
    let mut spans = vec![(0u32, 0u32); height];
    if poly.len() < 3 {
        return spans;
    }
    let n = poly.len() as f64;
    let (mx, my) = (
        poly.iter().map(|p| p.0 as f64).sum::<f64>() / n,
        poly.iter().map(|p| p.1 as f64).sum::<f64>() / n,
    );
    let (wmax, hmax) = (width as i64 - 1, height as i64 - 1);
    // Constraints a·x + b·y ≤ c.
    let mut cons: Vec<(f64, f64, f64)> = Vec::with_capacity(poly.len());
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        let (dx, dy) = ((q.0 - p.0) as f64, (q.1 - p.1) as f64);
        let len = dx.hypot(dy);
        if len == 0.0 {
            continue;
        }
        let (mut a, mut b) = (dy / len, -dx / len);
        let mut c = a * p.0 as f64 + b * p.1 as f64;
        if a * mx + b * my > c {
            (a, b, c) = (-a, -b, -c);
        }
        let on_border =
            (p.0 == q.0 && (p.0 == 0 || p.0 == wmax)) || (p.1 == q.1 && (p.1 == 0 || p.1 == hmax));
        cons.push((a, b, if on_border { c + 0.5 } else { c - margin }));
    }
    for (y, span) in spans.iter_mut().enumerate() {
        let yf = y as f64;
        let (mut lo, mut hi) = (0.0f64, (width - 1) as f64);
        for &(a, b, c) in &cons {
            let rhs = c - b * yf;
            if a.abs() < 1e-12 {
                if rhs < -1e-9 {
                    lo = f64::INFINITY;
                }
            } else if a > 0.0 {
                hi = hi.min(rhs / a);
            } else {
                lo = lo.max(rhs / a);
            }
        }
        if lo <= hi {
            let x0 = (lo - 1e-9).ceil().max(0.0);
            let x1 = ((hi + 1e-9).floor() + 1.0).min(width as f64);
            if x1 > x0 {
                *span = (x0 as u32, x1 as u32);
            }
        }
    }
    spans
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
        let mut spans = vec![(0u32, 0u32); h];
        for (y, s) in spans.iter_mut().enumerate() {
            let xs: Vec<usize> = (0..w).filter(|&x| inside(x as f64, y as f64)).collect();
            if let (Some(a), Some(b)) = (xs.first(), xs.last()) {
                *s = (*a as u32, *b as u32 + 1);
            }
        }
        FovMask { kind: FovKind::Full, width: w, height: h, spans }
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
        assert_eq!(m, FovMask::full(w, h));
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
        assert_eq!(detect(&[f]).unwrap(), FovMask::full(w, h));
    }

    #[test]
    fn spec_parses_and_rejects() {
        assert_eq!("auto".parse::<FovSpec>().unwrap(), FovSpec::Auto);
        assert_eq!("none".parse::<FovSpec>().unwrap(), FovSpec::None);
        assert_eq!(
            "circle:10,20,30".parse::<FovSpec>().unwrap(),
            FovSpec::Circle { cx: 10.0, cy: 20.0, r: 30.0 }
        );
        assert!("circle:10,20".parse::<FovSpec>().is_err());
        assert!("circle:1,2,-3".parse::<FovSpec>().is_err());
        assert!("square".parse::<FovSpec>().is_err());
    }

    #[test]
    fn circle_mask_area_is_close_to_pi_r_squared() {
        let m = FovMask::circle(400, 400, 199.5, 199.5, 150.0).unwrap();
        let ideal = std::f64::consts::PI * 150.0 * 150.0;
        assert!((m.area_px() as f64 - ideal).abs() / ideal < 0.005);
        assert_eq!(m.report().bbox, BoxXywh::new(50, 50, 300, 300));
        assert!(FovMask::circle(10, 10, -50.0, -50.0, 5.0).is_err());
    }

    #[test]
    fn circle_fit_recovers_circle() {
        let pts: Vec<(f64, f64)> = (0..40)
            .map(|i| {
                let a = i as f64 * 0.1;
                (3.0 + 7.0 * a.cos(), -2.0 + 7.0 * a.sin())
            })
            .collect();
        let (cx, cy, r) = fit_circle(&pts).unwrap();
        assert!((cx - 3.0).abs() < 1e-9 && (cy + 2.0).abs() < 1e-9 && (r - 7.0).abs() < 1e-9);
    }
}
