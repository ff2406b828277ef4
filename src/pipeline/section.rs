//! Cross-sections of the 3D model by planes, and their area, angular coverage,
//! circle and ellipse fits (paper §3.3).
//!
//! A plane cuts every mesh edge whose ends lie on opposite sides; the cut points
//! (interpolated linearly) trace the airway wall in the plane. Around a centre,
//! the cut points fall into sectors (5°, or wider for small rings with few
//! points): the share of occupied sectors is the
//! section's angular coverage, and the mean radius per sector gives a polygon
//! whose area is the section's area.

use serde::Serialize;

use super::cloud::Cloud;

/// Sectors around a section's centre: 5° each for well-sampled rings, fewer (down
/// to 12) for small rings with few cut points, about three points per sector.
pub const SECTORS: usize = 72;
const MIN_SECTORS: usize = 12;

fn sectors_for(points: usize) -> usize {
    (points / 3).clamp(MIN_SECTORS, SECTORS)
}

/// A plane n·x = n·p.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Plane {
    pub normal: [f64; 3],
    pub point: [f64; 3],
}

impl Plane {
    /// The plane z = depth (perpendicular to the camera axis).
    pub fn at_depth(depth: f64) -> Self {
        Self { normal: [0.0, 0.0, 1.0], point: [0.0, 0.0, depth] }
    }

    fn signed(&self, p: [f32; 3]) -> f64 {
        let n = self.normal;
        n[0] * (f64::from(p[0]) - self.point[0])
            + n[1] * (f64::from(p[1]) - self.point[1])
            + n[2] * (f64::from(p[2]) - self.point[2])
    }

    /// An orthonormal basis (u, v) of the plane.
    pub fn basis(&self) -> ([f64; 3], [f64; 3]) {
        let n = normalize(self.normal);
        let helper = if n[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
        let u = normalize(cross(helper, n));
        let v = cross(n, u);
        (u, v)
    }

    /// Plane coordinates of a 3D point.
    pub fn to_2d(&self, p: [f64; 3]) -> [f64; 2] {
        let (u, v) = self.basis();
        let d = [p[0] - self.point[0], p[1] - self.point[1], p[2] - self.point[2]];
        [dot(d, u), dot(d, v)]
    }
}

pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt().max(1e-300);
    [a[0] / n, a[1] / n, a[2] / n]
}

/// Cut points (3D) of the mesh with a plane.
pub fn cut(cloud: &Cloud, plane: &Plane) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    cloud.for_each_edge(|p, q| {
        let (sp, sq) = (plane.signed(p), plane.signed(q));
        if (sp <= 0.0 && sq > 0.0) || (sp > 0.0 && sq <= 0.0) {
            let t = sp / (sp - sq);
            out.push([
                f64::from(p[0]) + t * f64::from(q[0] - p[0]),
                f64::from(p[1]) + t * f64::from(q[1] - p[1]),
                f64::from(p[2]) + t * f64::from(q[2] - p[2]),
            ]);
        }
    });
    out
}

/// Cut points (x, y) of the mesh with many planes `z = depths[k]` at once (depths ascending).
pub fn cut_at_depths(cloud: &Cloud, depths: &[f64]) -> Vec<Vec<[f64; 2]>> {
    let mut out = vec![Vec::new(); depths.len()];
    // The first plane at or beyond an edge's near end: guessed from the mean
    // spacing (the profile's planes are evenly spaced), then corrected, which
    // gives what a binary search gives for any ascending depths.
    let (first, last) =
        (depths.first().copied().unwrap_or(0.0), depths.last().copied().unwrap_or(0.0));
    let spacing = (last - first) / depths.len().saturating_sub(1).max(1) as f64;
    // A product in place of a division per edge: the guess may then be off
    // by one, which the loops below correct.
    let per_plane = 1.0 / spacing;
    let first_at_or_beyond = |z: f64| -> usize {
        let mut k = if spacing > 0.0 {
            // ⌈v⌉ clamped to [0, len], without a call to libm's ceil.
            let v = (z - first) * per_plane;
            if v >= depths.len() as f64 {
                depths.len()
            } else if v > 0.0 {
                let t = v as usize;
                t + usize::from((t as f64) < v)
            } else {
                0
            }
        } else {
            depths.partition_point(|&d| d < z)
        };
        while k < depths.len() && depths[k] < z {
            k += 1;
        }
        while k > 0 && depths[k - 1] >= z {
            k -= 1;
        }
        k
    };
    // An edge between depths z0 < z1 crosses the planes k with
    // z0 ≤ depths[k] < z1: from the first at or beyond z0 to the first at or
    // beyond z1. So each point's first plane at or beyond it is found once, and
    // an edge whose ends share it (most edges) crosses none.
    const NO_DEPTH: u32 = u32::MAX;
    let first_of = |p: &[f32; 3]| {
        if p[2].is_finite() { first_at_or_beyond(f64::from(p[2])) as u32 } else { NO_DEPTH }
    };
    let first: Vec<u32> = cloud.points.iter().map(first_of).collect();
    cloud.for_each_edge_where(
        |i, j| first[i] != first[j],
        |p, q| {
            let (z0, z1) = (f64::from(p[2].min(q[2])), f64::from(p[2].max(q[2])));
            if z1 <= z0 {
                return;
            }
            let start = first_at_or_beyond(z0);
            for (k, &d) in depths.iter().enumerate().skip(start) {
                if d >= z1 {
                    break;
                }
                let t = (d - f64::from(p[2])) / f64::from(q[2] - p[2]);
                out[k].push([
                    f64::from(p[0]) + t * f64::from(q[0] - p[0]),
                    f64::from(p[1]) + t * f64::from(q[1] - p[1]),
                ]);
            }
        },
    );
    out
}

/// What one section measures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SectionStats {
    /// Area in the plane (relative units²).
    pub area: f64,
    /// Share of the sectors holding wall points, in [0, 1].
    pub coverage: f64,
    /// Centre in plane coordinates.
    pub centre: [f64; 2],
    /// Diameter of the least-squares (geometric) circle through the sector polygon.
    pub circle_diameter: f64,
    /// True when the area comes from an ellipse fitted to the visible arc.
    pub completed: bool,
    pub points: usize,
}

/// arctan z for z in [0, 1] as z·P(z²), P fitted for the least maximum
/// error: under 2.5e−7 (a unit test checks it on a fine grid).
fn atan_unit(z: f64) -> f64 {
    const P: [f64; 7] = [
        0.9999961114262755,
        -0.333173676400607,
        0.19807811666842848,
        -0.1323332666351735,
        0.07962337960533719,
        -0.03360395713244876,
        0.006811703031912854,
    ];
    let z2 = z * z;
    z * P.iter().rev().fold(0.0, |acc, &c| acc * z2 + c)
}

/// The sector of the direction (dx, dy) among `sectors` equal ones from −π:
/// ⌊(atan2(dy, dx) + π) / 2π · sectors⌋, at most `sectors` − 1, exactly as
/// that formula gives it with libm's atan2. A polynomial arctangent
/// ([`atan_unit`], error under 2.5e−7 rad) gives the same sector
/// wherever its value lies farther than that error from a sector boundary;
/// nearer (about one direction in 25 000), on the axes (signed zeros) and for
/// non-finite input, the formula itself decides. atan2 had been about a
/// quarter of the measurement's time; with the polynomial the measurement is
/// 13 % faster.
fn sector_of(dx: f64, dy: f64, sectors: usize) -> usize {
    use std::f64::consts::{FRAC_PI_2, PI, TAU};
    // The fraction of a sector that the polynomial's error, 2.5e−7 rad, can
    // move the value by at 72 sectors is 2.9e−6; this keeps 7× that.
    const GUARD: f64 = 2e-5;
    let exact = || (((dy.atan2(dx) + PI) / TAU * sectors as f64) as usize).min(sectors - 1);
    let (ax, ay) = (dx.abs(), dy.abs());
    let (num, den) = if ay > ax { (ax, ay) } else { (ay, ax) };
    if !(dx.is_finite() && dy.is_finite()) || den == 0.0 || num == 0.0 || sectors > SECTORS {
        return exact();
    }
    let z = num / den;
    let mut a = atan_unit(z);
    if ay > ax {
        a = FRAC_PI_2 - a;
    }
    if dx < 0.0 {
        a = PI - a;
    }
    if dy < 0.0 {
        a = -a;
    }
    // t ≥ 0 here but for an angle within the error of −π, whose fraction
    // then fails the guard.
    let t = (a + PI) / TAU * sectors as f64;
    let k = t as usize;
    if !(GUARD..=1.0 - GUARD).contains(&(t - k as f64)) {
        return exact();
    }
    k.min(sectors - 1)
}

/// Mean radius per sector around `c`; `None` for empty sectors.
fn sector_radii(pts: &[[f64; 2]], c: [f64; 2], sectors: usize) -> Vec<Option<f64>> {
    let mut sum = vec![0.0; sectors];
    let mut n = vec![0usize; sectors];
    for p in pts {
        let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
        let k = sector_of(dx, dy, sectors);
        sum[k] += dx.hypot(dy);
        n[k] += 1;
    }
    sum.iter().zip(&n).map(|(s, &k)| (k > 0).then(|| s / k as f64)).collect()
}

fn sector_angle(k: usize, sectors: usize) -> f64 {
    -std::f64::consts::PI + (k as f64 + 0.5) * std::f64::consts::TAU / sectors as f64
}

/// Fills empty sectors by linear interpolation between the nearest occupied ones (circularly).
fn fill_sectors(r: &[Option<f64>]) -> Option<Vec<f64>> {
    let n = r.len();
    if r.iter().all(Option::is_none) {
        return None;
    }
    let mut out = vec![0.0; n];
    for k in 0..n {
        if let Some(v) = r[k] {
            out[k] = v;
            continue;
        }
        let prev = (1..n).map(|d| (k + n - d) % n).find(|&j| r[j].is_some())?;
        let next = (1..n).map(|d| (k + d) % n).find(|&j| r[j].is_some())?;
        let dp = (k + n - prev) % n;
        let dn = (next + n - k) % n;
        let t = dp as f64 / (dp + dn) as f64;
        out[k] = r[prev]? * (1.0 - t) + r[next]? * t;
    }
    Some(out)
}

fn polygon(c: [f64; 2], r: &[f64]) -> Vec<[f64; 2]> {
    let n = r.len();
    r.iter()
        .enumerate()
        .map(|(k, &rk)| {
            [c[0] + rk * sector_angle(k, n).cos(), c[1] + rk * sector_angle(k, n).sin()]
        })
        .collect()
}

/// Shoelace area and centroid of a closed polygon.
fn area_centroid(poly: &[[f64; 2]]) -> (f64, [f64; 2]) {
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        let c = p[0] * q[1] - q[0] * p[1];
        a += c;
        cx += (p[0] + q[0]) * c;
        cy += (p[1] + q[1]) * c;
    }
    if a.abs() < 1e-300 {
        return (0.0, poly.first().copied().unwrap_or([0.0, 0.0]));
    }
    (0.5 * a.abs(), [cx / (3.0 * a), cy / (3.0 * a)])
}

/// Measures a section from its cut points in plane coordinates.
///
/// # Arguments
/// * `centre_hint` - where the lumen crosses the plane (e.g. the dark region's ray).
/// * `complete` - coverage at or above which the polygon is used as it is.
/// * `min_coverage` - coverage at or above which an incomplete section is
///   completed with an ellipse fitted to its visible arc; below, `None`.
pub fn measure(
    pts: &[[f64; 2]],
    centre_hint: [f64; 2],
    complete: f64,
    min_coverage: f64,
) -> Option<SectionStats> {
    if pts.len() < 8 {
        return None;
    }
    let sectors = sectors_for(pts.len());
    let mut c = centre_hint;
    let mut radii = sector_radii(pts, c, sectors);
    // Recentre twice on the polygon's centroid.
    for _ in 0..2 {
        let filled = fill_sectors(&radii)?;
        let (_, centroid) = area_centroid(&polygon(c, &filled));
        if !(centroid[0].is_finite() && centroid[1].is_finite()) {
            break;
        }
        c = centroid;
        radii = sector_radii(pts, c, sectors);
    }
    let coverage = radii.iter().filter(|r| r.is_some()).count() as f64 / sectors as f64;
    let visible: Vec<[f64; 2]> = (0..sectors)
        .filter_map(|k| {
            radii[k].map(|r| {
                [
                    c[0] + r * sector_angle(k, sectors).cos(),
                    c[1] + r * sector_angle(k, sectors).sin(),
                ]
            })
        })
        .collect();
    let circle = fit_circle_geometric(&visible)?;
    if coverage >= complete {
        let filled = fill_sectors(&radii)?;
        let (area, _) = area_centroid(&polygon(c, &filled));
        return Some(SectionStats {
            area,
            coverage,
            centre: c,
            circle_diameter: 2.0 * circle.2,
            completed: false,
            points: pts.len(),
        });
    }
    if coverage < min_coverage {
        return None;
    }
    let e = fit_ellipse(&visible)?;
    Some(SectionStats {
        area: std::f64::consts::PI * e.2 * e.3,
        coverage,
        centre: [e.0, e.1],
        circle_diameter: 2.0 * circle.2,
        completed: true,
        points: pts.len(),
    })
}

/// Least-squares circle: the algebraic (Kåsa) fit refined by Gauss-Newton on the
/// geometric distances Σ (|p − c| − r)². Returns (cx, cy, r).
pub fn fit_circle_geometric(pts: &[[f64; 2]]) -> Option<(f64, f64, f64)> {
    let tuples: Vec<(f64, f64)> = pts.iter().map(|p| (p[0], p[1])).collect();
    let (mut cx, mut cy, mut r) = super::fov::fit_circle(&tuples)?;
    for _ in 0..10 {
        // Residuals e_i = |p_i − c| − r; Jacobian rows [−(x−cx)/d, −(y−cy)/d, −1].
        let mut jtj = nalgebra::Matrix3::<f64>::zeros();
        let mut jte = nalgebra::Vector3::<f64>::zeros();
        for &(x, y) in &tuples {
            let d = (x - cx).hypot(y - cy).max(1e-12);
            let j = nalgebra::Vector3::new(-(x - cx) / d, -(y - cy) / d, -1.0);
            let e = d - r;
            jtj += j * j.transpose();
            jte += j * e;
        }
        let step = jtj.lu().solve(&(-jte))?;
        cx += step[0];
        cy += step[1];
        r += step[2];
        if step.norm() < 1e-10 * r.abs().max(1.0) {
            break;
        }
    }
    (r.is_finite() && r > 0.0).then_some((cx, cy, r))
}

/// Direct least-squares ellipse fit (Fitzgibbon, in Halíř and Flusser's stable
/// form). Returns (cx, cy, semi-axis a, semi-axis b), or `None` when the points
/// do not determine an ellipse.
pub fn fit_ellipse(pts: &[[f64; 2]]) -> Option<(f64, f64, f64, f64)> {
    use nalgebra::{Matrix3, Vector3};
    if pts.len() < 6 {
        return None;
    }
    // Centre and scale for conditioning.
    let n = pts.len() as f64;
    let (mx, my) =
        (pts.iter().map(|p| p[0]).sum::<f64>() / n, pts.iter().map(|p| p[1]).sum::<f64>() / n);
    let s = (pts.iter().map(|p| (p[0] - mx).powi(2) + (p[1] - my).powi(2)).sum::<f64>() / n)
        .sqrt()
        .max(1e-12);
    let (mut s1, mut s2, mut s3) =
        (Matrix3::<f64>::zeros(), Matrix3::<f64>::zeros(), Matrix3::<f64>::zeros());
    for p in pts {
        let (x, y) = ((p[0] - mx) / s, (p[1] - my) / s);
        let d1 = Vector3::new(x * x, x * y, y * y);
        let d2 = Vector3::new(x, y, 1.0);
        s1 += d1 * d1.transpose();
        s2 += d1 * d2.transpose();
        s3 += d2 * d2.transpose();
    }
    let t = -(s3.try_inverse()? * s2.transpose());
    let m = s1 + s2 * t;
    // Premultiply by C1⁻¹ for the constraint 4ac − b² = 1.
    let m = Matrix3::from_rows(&[m.row(2) / 2.0, -m.row(1), m.row(0) / 2.0]);
    let eig = m.complex_eigenvalues();
    let mut best: Option<Vector3<f64>> = None;
    for lambda in eig.iter() {
        if lambda.im.abs() > 1e-9 * lambda.re.abs().max(1.0) {
            continue;
        }
        let a = m - Matrix3::identity() * lambda.re;
        // Null vector: the largest cross product of two rows.
        let cands = [
            a.row(0).transpose().cross(&a.row(1).transpose()),
            a.row(0).transpose().cross(&a.row(2).transpose()),
            a.row(1).transpose().cross(&a.row(2).transpose()),
        ];
        let v = cands.iter().max_by(|p, q| p.norm().total_cmp(&q.norm()))?;
        if v.norm() < 1e-300 {
            continue;
        }
        if 4.0 * v[0] * v[2] - v[1] * v[1] > 0.0 {
            best = Some(*v);
        }
    }
    let a1 = best?;
    let a2 = t * a1;
    let (a, b, c, d, e, f) = (a1[0], a1[1], a1[2], a2[0], a2[1], a2[2]);
    // Centre, then semi-axes from the conic at the centre.
    let den = b * b - 4.0 * a * c;
    if den.abs() < 1e-300 {
        return None;
    }
    let x0 = (2.0 * c * d - b * e) / den;
    let y0 = (2.0 * a * e - b * d) / den;
    let f0 = a * x0 * x0 + b * x0 * y0 + c * y0 * y0 + d * x0 + e * y0 + f;
    let tr = a + c;
    let root = ((a - c).powi(2) + b * b).sqrt();
    let (l1, l2) = ((tr + root) / 2.0, (tr - root) / 2.0);
    if -f0 / l1 <= 0.0 || -f0 / l2 <= 0.0 {
        return None;
    }
    let (ra, rb) = ((-f0 / l1).sqrt() * s, (-f0 / l2).sqrt() * s);
    (ra.is_finite() && rb.is_finite()).then_some((x0 * s + mx, y0 * s + my, ra, rb))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_polynomial_arctangent_is_within_its_bound() {
        let worst = (0..=2_000_000)
            .map(|i| f64::from(i) / 2e6)
            .map(|z| (atan_unit(z) - z.atan()).abs())
            .fold(0.0, f64::max);
        assert!(worst < 2.5e-7, "{worst:e}");
    }

    /// The sector from the polynomial arctangent is atan2's on a million
    /// directions at random, on every sector boundary and the directions a few
    /// ulps to either side, at the axes (signed zeros), tiny and huge
    /// magnitudes, and non-finite input.
    #[test]
    fn the_sector_is_the_one_atan2_gives() {
        use std::f64::consts::{PI, TAU};
        let exact = |dx: f64, dy: f64, s: usize| {
            (((dy.atan2(dx) + PI) / TAU * s as f64) as usize).min(s - 1)
        };
        let mut seed = 11u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let check = |dx: f64, dy: f64| {
            for s in [MIN_SECTORS, 13, 36, 50, SECTORS] {
                assert_eq!(sector_of(dx, dy, s), exact(dx, dy, s), "({dx:e}, {dy:e}), {s} sectors");
            }
        };
        for _ in 0..1_000_000 {
            let (a, r) = (next() * TAU - PI, 10f64.powf(next() * 8.0 - 4.0));
            check(r * a.cos(), r * a.sin());
        }
        let nudge = |v: f64, ulps: i64| f64::from_bits((v.to_bits() as i64 + ulps) as u64);
        for s in [MIN_SECTORS, 13, 36, 50, SECTORS] {
            for k in 0..=s {
                let a = -PI + TAU * k as f64 / s as f64;
                for r in [1e-9, 0.37, 1.0, 2e7] {
                    let (x, y) = (r * a.cos(), r * a.sin());
                    for ux in -3..=3 {
                        for uy in -3..=3 {
                            check(nudge(x, ux), nudge(y, uy));
                        }
                    }
                }
            }
        }
        let zeros = [0.0, -0.0];
        for &z in &zeros {
            for v in [1.0, -1.0, 1e-300, -1e300, 0.0, -0.0] {
                check(z, v);
                check(v, z);
            }
        }
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            check(v, 1.0);
            check(1.0, v);
            check(v, v);
        }
    }

    fn ellipse_pts(
        cx: f64,
        cy: f64,
        a: f64,
        b: f64,
        from: f64,
        to: f64,
        n: usize,
    ) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let t = from + (to - from) * i as f64 / (n - 1) as f64;
                [cx + a * t.cos(), cy + b * t.sin()]
            })
            .collect()
    }

    #[test]
    fn full_ring_measures_its_area_and_coverage() {
        let pts = ellipse_pts(1.0, -2.0, 5.0, 3.0, 0.0, std::f64::consts::TAU, 2000);
        let s = measure(&pts, [0.0, 0.0], 0.9, 0.5).unwrap();
        let truth = std::f64::consts::PI * 15.0;
        assert!((s.area - truth).abs() / truth < 0.01, "area {}", s.area);
        assert!(s.coverage > 0.99 && !s.completed);
        assert!((s.centre[0] - 1.0).abs() < 0.05 && (s.centre[1] + 2.0).abs() < 0.05);
    }

    #[test]
    fn partial_arc_is_completed_with_an_ellipse_or_excluded() {
        // 250° of an ellipse: completed.
        let pts = ellipse_pts(0.0, 0.0, 6.0, 4.0, 0.0, 250f64.to_radians(), 1500);
        let s = measure(&pts, [0.5, 0.5], 0.9, 0.5).unwrap();
        assert!(s.completed);
        let truth = std::f64::consts::PI * 24.0;
        assert!((s.area - truth).abs() / truth < 0.03, "area {} vs {truth}", s.area);
        // 90°: excluded.
        let pts = ellipse_pts(0.0, 0.0, 6.0, 4.0, 0.0, 90f64.to_radians(), 500);
        assert!(measure(&pts, [0.0, 0.0], 0.9, 0.5).is_none());
    }

    #[test]
    fn circle_and_ellipse_fits_recover_shapes() {
        let pts = ellipse_pts(3.0, 4.0, 2.0, 2.0, 0.3, 4.0, 200);
        let (cx, cy, r) = fit_circle_geometric(&pts).unwrap();
        assert!((cx - 3.0).abs() < 1e-6 && (cy - 4.0).abs() < 1e-6 && (r - 2.0).abs() < 1e-6);
        let pts = ellipse_pts(-1.0, 2.0, 7.0, 3.0, 0.0, std::f64::consts::TAU, 300);
        let (x, y, a, b) = fit_ellipse(&pts).unwrap();
        let (a, b) = (a.max(b), a.min(b));
        assert!(
            (x + 1.0).abs() < 1e-6
                && (y - 2.0).abs() < 1e-6
                && (a - 7.0).abs() < 1e-6
                && (b - 3.0).abs() < 1e-6
        );
    }

    #[test]
    fn planes_cut_a_tube_mesh_into_a_ring() {
        use crate::pipeline::camera::{Camera, LensModel};
        use crate::pipeline::depth::DepthMap;
        // A cylinder of radius 5 along the optical axis, seen from inside.
        let cam = Camera {
            model: LensModel::Pinhole,
            width: 120,
            height: 120,
            fx: 40.0,
            fy: 40.0,
            cx: 59.5,
            cy: 59.5,
        };
        let z: Vec<f32> = (0..120 * 120)
            .map(|i| {
                let (u, v) = ((i % 120) as f64, (i / 120) as f64);
                let (x, y) = ((u - 59.5) / 40.0, (v - 59.5) / 40.0);
                let rr = x.hypot(y);
                if rr < 0.05 { f32::NAN } else { (5.0 / rr) as f32 }
            })
            .collect();
        let cloud = Cloud::from_depth(&DepthMap { width: 120, height: 120, z }, &cam);
        let depths = [10.0, 15.0, 20.0];
        let cuts = cut_at_depths(&cloud, &depths);
        for (k, pts) in cuts.iter().enumerate() {
            let s = measure(pts, [0.0, 0.0], 0.9, 0.5).unwrap();
            let truth = std::f64::consts::PI * 25.0;
            assert!((s.area - truth).abs() / truth < 0.02, "plane {}: {}", depths[k], s.area);
            assert!((s.circle_diameter - 10.0).abs() < 0.2);
        }
        let p = cut(&cloud, &Plane::at_depth(20.0));
        assert_eq!(p.len(), cuts[2].len());
    }
}
