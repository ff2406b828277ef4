//! Near-light shape from shading: the incidence cosine solved from the depth
//! itself, by front propagation (fast marching) from the rim of the view inwards.
//!
//! With the light at the camera, write the surface as r = d(ω)·ω over the unit
//! sphere of ray directions ω. Its normal is n ∝ ω − ∇_S ln d (∇_S the gradient
//! on the sphere), so the incidence cosine is
//!
//! cos θ = 1 / √(1 + |∇_S ln d|²).
//!
//! The corrected radiance q = I^γ / (spot(ψ)·V(ψ)) = k·cos θ / d² holds an
//! unknown constant k (gain and albedo). With w = ln d − ½ ln k it disappears:
//!
//! q·e^{2w} = cos θ,   so   |∇_S w| = tan θ = √(e^{−4w} / q² − 1).
//!
//! This eikonal equation fixes the scaled depth e^w without any cosine
//! assumption. Its right side falls as w grows, so an error in w decays along
//! the direction in which w increases: away from the camera, from the rim of the
//! image (the near wall) towards the lumen. On a tube of radius R seen from its
//! axis the error shrinks by about exp(−2(1 + tan²θ)/tan θ · Δψ) per Δψ radians.
//! So the front starts at the rim with the tube prior (cos θ = sin ψ, ψ the
//! angle to the lumen axis), and fast marching carries it inwards, each pixel
//! solved from its upwind neighbours:
//!
//! Σ_i ((w − w_i)⁺ / h_i)² = e^{−4w}/q² − 1,
//!
//! with h_i the angle between the pixel's ray and its neighbour's. A pixel
//! brighter than Lambert allows at its upwind neighbours' depth (w_cf = −½ ln q,
//! where cos θ = 1, lies below them) faces the light and keeps their depth
//! rather than stepping towards the camera: seen from inside an airway such a
//! pixel is far more often a specular highlight on a wall facing the scope than
//! a surface jutting out, and since fast marching takes the minimum over paths,
//! one step down would carry over to everything behind it. Measured on a short
//! (3 mm) stenosis, whose entry faces the scope and shines, stepping down
//! underestimated the throat's depth by 12 %, keeping by 4 %.
//!
//! What it assumes: the view looks along a lumen, so depth grows from the rim
//! inwards. A wall facing the scope squarely with no lumen in view (a plane
//! seen head-on) has its nearest point inside, which the front from the rim
//! cannot reach from below: such a wall comes out bowed.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// A heap key that orders by w (smallest first through `Reverse`), then by pixel:
/// the f32's bits made monotone (negative values flipped), above the index.
fn key(w: f32, i: usize) -> Reverse<u64> {
    let b = w.to_bits();
    let ordered = if b >> 31 == 1 { !b } else { b | 0x8000_0000 };
    Reverse((u64::from(ordered) << 32) | i as u64)
}

/// Angle between two unit rays (the chord, accurate at pixel spacing).
fn angle(a: [f32; 3], b: [f32; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    f64::from((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt())
}

/// Solves Σ ((w − a_i)⁺ / h_i)² = e^{−4w − 2 ln q} − 1 for w, the left side
/// rising and the right side falling in w: Newton's method kept in a bracket.
fn solve(upwind: &[(f64, f64)], log_q: f64) -> f64 {
    let w_cf = -0.5 * log_q;
    let lo0 = upwind.iter().map(|u| u.0).fold(f64::INFINITY, f64::min);
    if lo0 >= w_cf {
        return lo0;
    }
    let g = |w: f64| -> (f64, f64) {
        let mut v = 0.0;
        let mut dv = 0.0;
        for &(a, h) in upwind {
            let s = (w - a).max(0.0) / h;
            v += s * s;
            dv += 2.0 * s / h;
        }
        let e = (-4.0 * w - 2.0 * log_q).exp();
        (v - (e - 1.0), dv + 4.0 * e)
    };
    let (mut lo, mut hi) = (lo0, w_cf);
    let mut w =
        lo0 + 0.5 * upwind.iter().map(|u| u.1).fold(f64::INFINITY, f64::min).min(w_cf - lo0);
    for _ in 0..40 {
        let (v, dv) = g(w);
        if v > 0.0 {
            hi = w;
        } else {
            lo = w;
        }
        let mut next = if dv > 0.0 { w - v / dv } else { 0.5 * (lo + hi) };
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - w).abs() < 1e-7 {
            return next;
        }
        w = next;
    }
    w
}

/// Propagates w = ln d − ½ ln k over the pixels where `log_q` is finite, from
/// the `seeds` (pixel, w) inwards. Pixels the front cannot reach stay NaN.
pub fn propagate(
    width: usize,
    height: usize,
    log_q: &[f32],
    rays: &[[f32; 3]],
    seeds: &[(usize, f32)],
) -> Vec<f32> {
    let n = width * height;
    let mut w = vec![f32::INFINITY; n];
    let mut known = vec![false; n];
    let mut heap = BinaryHeap::new();
    for &(i, v) in seeds {
        if i < n && log_q[i].is_finite() && v < w[i] {
            w[i] = v;
            heap.push(key(v, i));
        }
    }
    // Angular steps to the right and downward neighbour.
    let hx: Vec<f64> = (0..n)
        .map(|i| if i % width + 1 < width { angle(rays[i], rays[i + 1]) } else { 0.0 })
        .collect();
    let hy: Vec<f64> =
        (0..n).map(|i| if i + width < n { angle(rays[i], rays[i + width]) } else { 0.0 }).collect();
    // Neighbours along x and along y, each with the angle to it.
    let axes = |i: usize| -> [[Option<(usize, f64)>; 2]; 2] {
        let (x, y) = (i % width, i / width);
        [
            [(x > 0).then(|| (i - 1, hx[i - 1])), (x + 1 < width).then(|| (i + 1, hx[i]))],
            [
                (y > 0).then(|| (i - width, hy[i - width])),
                (y + 1 < height).then(|| (i + width, hy[i])),
            ],
        ]
    };
    let mut upwind: Vec<(f64, f64)> = Vec::with_capacity(2);
    while let Some(Reverse(k)) = heap.pop() {
        let i = (k & 0xffff_ffff) as usize;
        if known[i] {
            continue;
        }
        known[i] = true;
        for j in axes(i).into_iter().flatten().flatten().map(|(j, _)| j) {
            if known[j] || !log_q[j].is_finite() {
                continue;
            }
            // The smaller known neighbour along each axis is the upwind one.
            upwind.clear();
            for pair in axes(j) {
                let best = pair
                    .into_iter()
                    .flatten()
                    .filter(|&(k, h)| known[k] && h > 0.0)
                    .map(|(k, h)| (f64::from(w[k]), h))
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                upwind.extend(best);
            }
            if upwind.is_empty() {
                continue;
            }
            let cand = solve(&upwind, f64::from(log_q[j])) as f32;
            if cand < w[j] {
                w[j] = cand;
                heap.push(key(cand, j));
            }
        }
    }
    w.into_iter().zip(known).map(|(v, k)| if k { v } else { f32::NAN }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rays of a pinhole camera with focal length f, centred.
    fn rays(w: usize, h: usize, f: f32) -> Vec<[f32; 3]> {
        let mut v = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let (u, vv) = (
                    (x as f32 - (w as f32 - 1.0) / 2.0) / f,
                    (y as f32 - (h as f32 - 1.0) / 2.0) / f,
                );
                let n = (u * u + vv * vv + 1.0).sqrt();
                v.push([u / n, vv / n, 1.0 / n]);
            }
        }
        v
    }

    /// A tube of radius 1 along the optical axis, seen from its axis: q = sin³ψ,
    /// d = 1/sin ψ. The front, started at the rim with a wrong cosine, recovers
    /// the depth inwards; the closed form (cos θ = 1) is off by 1/√sin ψ.
    #[test]
    fn recovers_a_tube_seen_from_its_axis() {
        let (w, h, f) = (96usize, 96usize, 40.0f32);
        let r = rays(w, h, f);
        let truth: Vec<f32> =
            r.iter().map(|r| 1.0 / (1.0 - r[2] * r[2]).sqrt().max(1e-6)).collect();
        let log_q: Vec<f32> = r
            .iter()
            .map(|r| {
                let s = (1.0 - r[2] * r[2]).sqrt();
                // Rays within 8° of the axis see the far, dark lumen: no depth.
                if s < 0.14 { f32::NAN } else { 3.0 * s.ln() }
            })
            .collect();
        // Seeds on the image border, with a 20 % error in cos θ.
        let seeds: Vec<(usize, f32)> = (0..w * h)
            .filter(|&i| i % w == 0 || i % w == w - 1 || i / w == 0 || i / w == h - 1)
            .map(|i| {
                let s = (1.0 - r[i][2] * r[i][2]).sqrt();
                (i, 0.5 * ((0.8 * s).ln() - log_q[i]))
            })
            .collect();
        let est = propagate(w, h, &log_q, &r, &seeds);
        let rel = |i: usize, d: f32| (d - truth[i]) / truth[i];
        let mut worst = 0.0f32;
        let mut worst_cf = 0.0f32;
        for i in 0..w * h {
            let s = (1.0 - r[i][2] * r[i][2]).sqrt();
            if est[i].is_finite() && (0.2..0.5).contains(&s) {
                worst = worst.max(rel(i, est[i].exp()).abs());
                worst_cf = worst_cf.max(rel(i, (-0.5 * log_q[i]).exp()).abs());
            }
        }
        assert!(worst < 0.06, "worst relative depth error {worst}");
        assert!(worst_cf > 0.4, "the closed form should be far off: {worst_cf}");
    }

    #[test]
    fn heap_keys_order_by_depth_then_pixel() {
        let ws = [-3.5f32, -0.0, 0.0, 1e-6, 2.0, 7.25];
        for pair in ws.windows(2) {
            assert!(key(pair[0], 9) >= key(pair[1], 0), "{pair:?}");
        }
        assert!(key(1.0, 3) > key(1.0, 4));
    }

    #[test]
    fn a_pixel_brighter_than_lambert_allows_keeps_the_upwind_depth() {
        // Upwind neighbour farther than this pixel's brightness allows (w_cf = 1).
        let w = solve(&[(2.0, 0.01)], -2.0);
        assert!((w - 2.0).abs() < 1e-12);
        // Otherwise the root lies between the neighbour and the closed form.
        let w = solve(&[(0.0, 0.01)], -0.5);
        assert!(w > 0.0 && w < 0.25, "{w}");
    }
}
