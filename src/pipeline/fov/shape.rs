//! Shapes of the field of view: convex hulls, their fill, circle fits, polygon
//! scan lines, and the name of a detected shape.

use super::{FovKind, FovMask};

/// Names the hull's shape: a circle when a least-squares circle fits its boundary
/// within 1.5 % of the radius, else a rounded rectangle when it fills at least 93 %
/// of its bounding box, else an octagon.
pub(super) fn classify(hull: &[(f64, f64)], mask: &FovMask) -> FovKind {
    let b = mask.bbox();
    let fill = mask.area_px() as f64 / (b.w * b.h).max(1) as f64;
    // Sample the boundary densely along the hull edges for the circle fit.
    let mut pts = Vec::new();
    for i in 0..hull.len() {
        let (x0, y0) = hull[i];
        let (x1, y1) = hull[(i + 1) % hull.len()];
        let steps = ((x1 - x0).abs().max((y1 - y0).abs())).ceil().max(1.0) as usize;
        for s in 0..steps {
            let t = s as f64 / steps as f64;
            pts.push((x0 + t * (x1 - x0), y0 + t * (y1 - y0)));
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
pub(super) fn convex_hull(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.retain(|p| p.0.is_finite() && p.1.is_finite());
    pts.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut lower: Vec<(f64, f64)> = Vec::new();
    for &p in &pts {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0.0 {
            lower.pop();
        }
        lower.push(p);
    }
    let mut upper: Vec<(f64, f64)> = Vec::new();
    for &p in pts.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0.0 {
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
pub(super) fn fill_convex(
    poly: &[(f64, f64)],
    width: usize,
    height: usize,
    margin: f64,
) -> Vec<(u32, u32)> {
    let mut spans = vec![(0u32, 0u32); height];
    if poly.len() < 3 {
        return spans;
    }
    let n = poly.len() as f64;
    let (mx, my) =
        (poly.iter().map(|p| p.0).sum::<f64>() / n, poly.iter().map(|p| p.1).sum::<f64>() / n);
    let (wmax, hmax) = ((width - 1) as f64, (height - 1) as f64);
    let at = |a: f64, b: f64| (a - b).abs() < 1e-6;
    // Constraints a·x + b·y ≤ c.
    let mut cons: Vec<(f64, f64, f64)> = Vec::with_capacity(poly.len());
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        let len = dx.hypot(dy);
        if len == 0.0 {
            continue;
        }
        let (mut a, mut b) = (dy / len, -dx / len);
        let mut c = a * p.0 + b * p.1;
        if a * mx + b * my > c {
            (a, b, c) = (-a, -b, -c);
        }
        let on_border = (at(p.0, q.0) && (at(p.0, 0.0) || at(p.0, wmax)))
            || (at(p.1, q.1) && (at(p.1, 0.0) || at(p.1, hmax)));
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

/// The runs of row `y` inside a polygon by the even-odd rule at pixel centres,
/// its boundary included: the union of the spans just above and just below the
/// row, so that a horizontal edge on the row counts as inside.
pub(super) fn polygon_row(pts: &[(f64, f64)], y: f64, width: usize, out: &mut Vec<(u32, u32)>) {
    let mut runs: Vec<(u32, u32)> = Vec::new();
    for yy in [y - 1e-7, y + 1e-7] {
        let mut xs: Vec<f64> = Vec::new();
        for i in 0..pts.len() {
            let (p, q) = (pts[i], pts[(i + 1) % pts.len()]);
            if (p.1 <= yy) != (q.1 <= yy) {
                xs.push(p.0 + (yy - p.1) / (q.1 - p.1) * (q.0 - p.0));
            }
        }
        xs.sort_unstable_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            // Pixel centres on the boundary are inside.
            let x0 = (pair[0] - 1e-6).ceil().max(0.0);
            let x1 = ((pair[1] + 1e-6).floor() + 1.0).min(width as f64);
            if x1 > x0 {
                runs.push((x0 as u32, x1 as u32));
            }
        }
    }
    runs.sort_unstable();
    let first = out.len();
    for run in runs {
        let in_row = out.len() > first;
        match out.last_mut() {
            Some(last) if in_row && last.1 >= run.0 => last.1 = last.1.max(run.1),
            _ => out.push(run),
        }
    }
}
