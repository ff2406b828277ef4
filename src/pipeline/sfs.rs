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
//!
//! It also assumes the surface is continuous. The lip of a stenosis occludes
//! the airway behind it, a jump in depth that one step of the front cannot
//! make: the step is bounded by the slope the brightness allows, so the front
//! climbs over several pixels and the wall just behind the lip comes out too
//! near. Measured on a mismatch-suite control (160×128, exact light): across
//! the lip the true depth jumps from 14.7 to 33.7 mm in one pixel, and the
//! estimate reads 17.1, 20.0, 23.9, 28.5 mm over the next four; the pixels
//! beyond the stenosis are 25 % too near (median, working seeds). The lip
//! itself, where PSA is read, is not affected. Taking the tube prior as a
//! lower bound on every pixel's depth brought that bin to 17 %, but made a
//! healthy airway (lens fall-off and inter-reflection) read PSA 46 instead of
//! 0, so it is not done.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// A queue key that orders by w, then by pixel: the f32's bits made monotone
/// (negative values flipped), above the index.
fn key(w: f32, i: usize) -> u64 {
    let b = w.to_bits();
    let ordered = if b >> 31 == 1 { !b } else { b | 0x8000_0000 };
    (u64::from(ordered) << 32) | i as u64
}

/// The front's priority queue: keys popped smallest first, exactly in the
/// order of a binary heap, at less cost. The keys' w lie in a range known in
/// advance (from the smallest seed to the largest closed-form w, which no
/// solution exceeds), cut into as many buckets as there are pixels, so that a
/// bucket holds a handful of keys, chained in one array. Buckets are taken in
/// increasing order: the one taken goes into a small binary heap, with every
/// key pushed later into it or an earlier bucket. The order is the heap's:
/// the bucket index never decreases as w grows, so every key in the small heap
/// is below every key still chained. Many pixels of one w (a shiny wall keeps
/// its upwind depth) only make the small heap larger.
struct Buckets {
    lo: f32,
    scale: f32,
    /// First node of each bucket's chain; buckets before `next` are taken.
    head: Vec<u32>,
    next: usize,
    /// (key, next node) of every node; freed nodes are reused. A key taken
    /// out of the queue is marked [`REMOVED`] in its node, which stays in its
    /// chain until the bucket is taken.
    nodes: Vec<(u64, u32)>,
    free: u32,
    /// The keys of the buckets taken.
    taken: BinaryHeap<Reverse<u64>>,
}

const NONE: u32 = u32::MAX;
/// The key of a node taken out of the queue: above every key (a pixel index
/// is below 2³²−1).
const REMOVED: u64 = u64::MAX;

impl Buckets {
    /// A queue for w in [lo, hi] with `count` buckets.
    fn new(lo: f32, hi: f32, count: usize) -> Self {
        let count = count.clamp(1, 1 << 22);
        let span = hi - lo;
        let scale = if span > 0.0 && span.is_finite() { count as f32 / span } else { 0.0 };
        Self {
            lo,
            scale,
            head: vec![NONE; count],
            next: 0,
            nodes: Vec::new(),
            free: NONE,
            taken: BinaryHeap::new(),
        }
    }

    /// The bucket of w: NaN and values below lo go to the first, above hi to the last.
    fn bucket(&self, w: f32) -> usize {
        (((w - self.lo) * self.scale) as usize).min(self.head.len() - 1)
    }

    /// Pushes `k` (of `w`); the node that holds it, or [`NONE`] when it went
    /// into the small heap of a bucket already taken.
    fn push(&mut self, w: f32, k: u64) -> u32 {
        let b = self.bucket(w);
        if b < self.next {
            self.taken.push(Reverse(k));
            return NONE;
        }
        let node = (k, self.head[b]);
        let n = if self.free == NONE {
            self.nodes.push(node);
            (self.nodes.len() - 1) as u32
        } else {
            let n = self.free;
            self.free = self.nodes[n as usize].1;
            self.nodes[n as usize] = node;
            n
        };
        self.head[b] = n;
        n
    }

    /// Takes the key that `push` put in `node` (with `w`) out of the queue,
    /// when its bucket has not been taken yet (a key already in the small heap
    /// stays there). The node keeps its place in the chain, marked, until the
    /// bucket is taken: a store, with no walk along the chain.
    fn remove(&mut self, w: f32, node: u32) {
        if node == NONE || self.bucket(w) < self.next {
            return;
        }
        self.nodes[node as usize].0 = REMOVED;
    }

    fn pop(&mut self) -> Option<u64> {
        loop {
            if let Some(Reverse(k)) = self.taken.pop() {
                return Some(k);
            }
            while *self.head.get(self.next)? == NONE {
                self.next += 1;
            }
            let mut n = std::mem::replace(&mut self.head[self.next], NONE);
            self.next += 1;
            while n != NONE {
                let (k, after) = self.nodes[n as usize];
                if k != REMOVED {
                    self.taken.push(Reverse(k));
                }
                self.nodes[n as usize].1 = self.free;
                self.free = n;
                n = after;
            }
        }
    }
}

/// Angle between two unit rays (the chord, accurate at pixel spacing).
fn angle(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// What the front reads and writes of one pixel, together so that a pixel's
/// neighbours cost few cache lines: its accepted w (+∞ until accepted), its
/// tentative w, log q (NaN: no depth), and the angles to its right and lower
/// neighbours (0: none).
#[derive(Clone, Copy)]
struct Cell {
    acc: f32,
    w: f32,
    lq: f32,
    hx: f32,
    hy: f32,
    /// The queue node of the tentative w ([`Buckets::push`]).
    node: u32,
}

/// What the front needs of the camera: the ray of every pixel and the angles
/// to its right and lower neighbours (0 where there is none). It depends on
/// the camera only, so one grid serves every frame of a video.
///
/// The angles are kept on the padded raster of [`propagate`] (a border one
/// pixel wide, whose links are all 0).
#[derive(Clone, Debug)]
pub struct Grid {
    pub width: usize,
    pub height: usize,
    pub rays: Vec<[f32; 3]>,
    /// (to the right, to the one below) of every padded pixel.
    links: Vec<[f32; 2]>,
}

impl Grid {
    /// The grid of `width`×`height` pixels with these unit rays, row by row.
    pub fn new(width: usize, height: usize, rays: Vec<[f32; 3]>) -> Self {
        let n = rays.len().min(width * height);
        let mut links = vec![[0.0; 2]; (width + 2) * (height + 2)];
        for i in 0..n {
            let p = padded(width, i);
            if i % width + 1 < width {
                links[p][0] = angle(rays[i], rays[i + 1]);
            }
            if i + width < n {
                links[p][1] = angle(rays[i], rays[i + width]);
            }
        }
        Self { width, height, rays, links }
    }

    /// The pixels the grid has rays for.
    fn pixels(&self) -> usize {
        self.rays.len().min(self.width * self.height)
    }
}

/// Pixel i of a raster `width` wide, on the raster padded by one pixel all round.
fn padded(width: usize, i: usize) -> usize {
    (i / width + 1) * (width + 2) + i % width + 1
}

/// Solves Σ ((w − a_i)⁺ g_i)² = e^{−4w − 2 ln q} − 1 for w (g_i = 1/h_i, the
/// upwind pairs are (a_i, g_i)), the left side rising and the right side
/// falling in w.
///
/// With u = w − a₀ (a₀ = min a_i) and e the right side plus one at a₀, the
/// right side is (e − 1) − 4e·u + 8e·u² − R(u), R ≤ (32/3)·e·u³ (the
/// exponential's series). Without R the equation is a quadratic in u, solved
/// exactly ([`start`]); leaving R out moves the root by R divided by the
/// slope of both sides, at least 2·g₀²·u + 4e·(1 − 4u). A step between
/// neighbours is small (about 0.006 rad on a grid 320 cells across a 110°
/// view, the grid `depth` solves a 640×512 frame on), so that bound is
/// about 3e−8: below
/// 1e−7 the quadratic's root is the answer, one exponential a pixel. A larger
/// step goes on by Halley's method kept in a bracket until two iterates agree
/// to 1e−7. Over the few hundred steps from the rim to the lumen the errors
/// add up to under 1e−4 in ln d.
fn solve(upwind: &[(f64, f64)], log_q: f64) -> f64 {
    const TOL: f64 = 1e-7;
    let w_cf = -0.5 * log_q;
    let lo0 = upwind.iter().map(|u| u.0).fold(f64::INFINITY, f64::min);
    if lo0 >= w_cf {
        return lo0;
    }
    let rhs = |w: f64| (-4.0 * w - 2.0 * log_q).exp();
    let e0 = rhs(lo0);
    let series = start(upwind, e0);
    if let Some((w, slope)) = series {
        let u = w - lo0;
        if u >= 0.0 && w <= w_cf && 32.0 / 3.0 * e0 * u * u * u <= TOL * slope {
            return w;
        }
    }
    // f(w) = Σ ((w − a_i)⁺ g_i)² − e + 1, with f′ and f″.
    let f = |w: f64| -> (f64, f64, f64) {
        let (mut v, mut dv, mut ddv) = (0.0, 0.0, 0.0);
        for &(a, g) in upwind {
            if w > a {
                let s = (w - a) * g;
                v += s * s;
                dv += 2.0 * s * g;
                ddv += 2.0 * g * g;
            }
        }
        let e = rhs(w);
        (v - (e - 1.0), dv + 4.0 * e, ddv - 16.0 * e)
    };
    let (mut lo, mut hi) = (lo0, w_cf);
    let mut w = series.map_or(0.5 * (lo0 + w_cf), |s| s.0).clamp(lo0, w_cf);
    for _ in 0..40 {
        let (v, dv, ddv) = f(w);
        if v > 0.0 {
            hi = w;
        } else {
            lo = w;
        }
        let denom = 2.0 * dv * dv - v * ddv;
        let halley = w - 2.0 * v * dv / denom;
        if dv > 0.0 && denom > 0.0 && halley > lo && halley < hi {
            if (halley - w).abs() < TOL {
                return halley;
            }
            w = halley;
        } else {
            let next = 0.5 * (lo + hi);
            if (next - w).abs() < TOL {
                return next;
            }
            w = next;
        }
    }
    w
}

/// The root of Σ ((w − a_i)⁺ g_i)² = (e − 1) − 4e·u + 8e·u², u = w − a₀,
/// a₀ = min a_i: the right side's second-order series at a₀ (e its value
/// there plus one), a quadratic in u, taking the upwind values from the
/// smallest while they lie below the root. Also the lower bound on the slope
/// of both sides at the root that [`solve`] divides the series' remainder by.
/// `None` where the quadratic has no root above a₀ (a step so steep that the
/// series no longer describes it).
fn start(upwind: &[(f64, f64)], e: f64) -> Option<(f64, f64)> {
    let mut sorted = [(0.0, 1.0); 2];
    let n = upwind.len().min(2);
    sorted[..n].copy_from_slice(&upwind[..n]);
    if n == 2 && sorted[1].0 < sorted[0].0 {
        sorted.swap(0, 1);
    }
    let r = (e - 1.0).max(0.0);
    let (a0, g0) = sorted[0];
    let p = g0 * g0;
    let curve = 8.0 * e;
    // (p − 8e) u² + 4e u − r = 0, in the form without cancellation.
    let disc = 16.0 * e * e + 4.0 * (p - curve) * r;
    if disc < 0.0 {
        return None;
    }
    let u = 2.0 * r / (4.0 * e + disc.sqrt());
    if n < 2 || a0 + u <= sorted[1].0 {
        return Some((a0 + u, 2.0 * p * u + 4.0 * e * (1.0 - 4.0 * u)));
    }
    // Both: p u² + q (u − d)² − 8e u² + 4e u − r = 0, d = a1 − a0.
    let (a1, g1) = sorted[1];
    let (q, d) = (g1 * g1, a1 - a0);
    let (sa, sb, sc) = (p + q - curve, 4.0 * e - 2.0 * q * d, q * d * d - r);
    let disc = sb * sb - 4.0 * sa * sc;
    if disc < 0.0 || sa <= 0.0 {
        return None;
    }
    let root = disc.sqrt();
    // The larger root, in the form that does not cancel.
    let u = if sb > 0.0 { -2.0 * sc / (sb + root) } else { (root - sb) / (2.0 * sa) };
    Some((a0 + u, 2.0 * p * u + 2.0 * q * (u - d) + 4.0 * e * (1.0 - 4.0 * u)))
}

/// Propagates w = ln d − ½ ln k over the pixels where `log_q` is finite, from
/// the `seeds` (pixel, w) inwards. Pixels the front cannot reach stay NaN.
///
/// The maps are copied inside a border one pixel wide that is never reached
/// (log q NaN, w +∞), so that every pixel has its four neighbours at fixed
/// offsets: no division to find a pixel's row, no test of the image's edges.
pub fn propagate(grid: &Grid, log_q: &[f32], seeds: &[(usize, f32)]) -> Vec<f32> {
    let width = grid.width;
    let n = grid.pixels().min(log_q.len());
    let pw = width + 2;
    let padded = |i: usize| padded(width, i);
    // log q NaN on the border; the grid's links to it are 0 (no neighbour).
    // An axis's upwind value is the smaller accepted w of its two
    // neighbours, +∞ counting as none: no test of which are accepted.
    let mut cells: Vec<Cell> = grid
        .links
        .iter()
        .map(|&[hx, hy]| Cell {
            acc: f32::INFINITY,
            w: f32::INFINITY,
            lq: f32::NAN,
            hx,
            hy,
            node: NONE,
        })
        .collect();
    for (i, &l) in log_q.iter().take(n).enumerate() {
        cells[padded(i)].lq = l;
    }
    // Every w lies between the smallest seed and the largest of the seeds and
    // the closed-form w = −½ ln q, which a solution never exceeds.
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &(_, v) in seeds {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    for &l in &log_q[..n] {
        if l.is_finite() {
            hi = hi.max(-0.5 * l);
        }
    }
    let mut queue = Buckets::new(lo, hi, n);
    for &(i, v) in seeds {
        if i >= n {
            continue;
        }
        let c = &mut cells[padded(i)];
        if c.lq.is_finite() && v < c.w {
            queue.remove(c.w, c.node);
            c.w = v;
            c.node = queue.push(v, key(v, padded(i)));
        }
    }
    // The upwind (w, 1/h) along one axis from the two neighbours' accepted w
    // and link angles, a link of angle 0 counting as no neighbour; the first
    // wins a tie.
    let upwind_of = |(va, ha): (f32, f32), (vb, hb): (f32, f32)| {
        let va = if ha > 0.0 { va } else { f32::INFINITY };
        let vb = if hb > 0.0 { vb } else { f32::INFINITY };
        let (v, h) = if vb < va { (vb, hb) } else { (va, ha) };
        v.is_finite().then(|| (f64::from(v), 1.0 / f64::from(h)))
    };
    while let Some(k) = queue.pop() {
        let i = (k & 0xffff_ffff) as usize;
        if cells[i].acc.is_finite() {
            continue;
        }
        cells[i].acc = cells[i].w;
        for j in [i - 1, i + 1, i - pw, i + pw] {
            let c = cells[j];
            if c.acc.is_finite() || !c.lq.is_finite() {
                continue;
            }
            let along_x = upwind_of((cells[j - 1].acc, cells[j - 1].hx), (cells[j + 1].acc, c.hx));
            let along_y =
                upwind_of((cells[j - pw].acc, cells[j - pw].hy), (cells[j + pw].acc, c.hy));
            let (upwind, len) = match (along_x, along_y) {
                (Some(a), Some(b)) => ([a, b], 2),
                (Some(a), None) | (None, Some(a)) => ([a, a], 1),
                (None, None) => continue,
            };
            let cand = solve(&upwind[..len], f64::from(c.lq)) as f32;
            if cand < c.w {
                queue.remove(c.w, c.node);
                cells[j].w = cand;
                cells[j].node = queue.push(cand, key(cand, j));
            }
        }
    }
    (0..n)
        .map(|i| {
            let v = cells[padded(i)].acc;
            if v.is_finite() { v } else { f32::NAN }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Keys taken out of their bucket are never popped; the others come out
    /// in increasing order, whether they were removed from a chain or left in
    /// the small heap of a bucket already taken.
    #[test]
    fn the_queue_pops_what_was_not_removed_in_order() {
        let mut q = Buckets::new(0.0, 1.0, 8);
        let ws: Vec<f32> = (0..40).map(|i| ((i * 37) % 40) as f32 / 40.0).collect();
        let nodes: Vec<u32> = ws.iter().enumerate().map(|(i, &w)| q.push(w, key(w, i))).collect();
        // Every third key removed before any pop, then one from a bucket
        // already taken (it stays in the heap: popped stale, as before).
        for (i, &w) in ws.iter().enumerate().filter(|(i, _)| i % 3 == 0) {
            q.remove(w, nodes[i]);
        }
        let first = q.pop().unwrap_or_else(|| unreachable!("keys left"));
        let mut want: Vec<u64> =
            ws.iter().enumerate().filter(|(i, _)| i % 3 != 0).map(|(i, &w)| key(w, i)).collect();
        want.sort_unstable();
        assert_eq!(first, want[0]);
        let (wi, ww) = (want[1] & 0xffff_ffff, ws[(want[1] & 0xffff_ffff) as usize]);
        q.remove(ww, nodes[wi as usize]);
        let mut got = vec![first];
        while let Some(k) = q.pop() {
            got.push(k);
        }
        assert_eq!(got, want);
    }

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
        let est = propagate(&Grid::new(w, h, r.clone()), &log_q, &seeds);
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
    fn queue_keys_order_by_depth_then_pixel() {
        let ws = [-3.5f32, -0.0, 0.0, 1e-6, 2.0, 7.25];
        for pair in ws.windows(2) {
            assert!(key(pair[0], 9) <= key(pair[1], 0), "{pair:?}");
        }
        assert!(key(1.0, 3) < key(1.0, 4));
    }

    /// The bucket queue pops in the order of a binary heap, keys pushed while
    /// it is emptied included (some below the bucket being emptied, some
    /// beyond the range it was made for).
    #[test]
    fn buckets_pop_in_heap_order() {
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng
        };
        let mut queue = Buckets::new(-1.0, 3.0, 50);
        let mut heap = BinaryHeap::new();
        let push = |q: &mut Buckets, h: &mut BinaryHeap<Reverse<u64>>, w: f32, i: usize| {
            q.push(w, key(w, i));
            h.push(Reverse(key(w, i)));
        };
        for i in 0..200 {
            let w = (next() % 4000) as f32 / 1000.0 - 1.0;
            push(&mut queue, &mut heap, w, i);
        }
        let mut popped = 0;
        while let Some(k) = queue.pop() {
            assert_eq!(Some(Reverse(k)), heap.pop());
            popped += 1;
            if popped < 300 {
                // New keys near the last popped one, a few below it or past the range.
                let ordered = (k >> 32) as u32;
                let w = f32::from_bits(if ordered >> 31 == 1 {
                    ordered & 0x7fff_ffff
                } else {
                    !ordered
                });
                let step = (next() % 300) as f32 / 1000.0 - 0.02;
                let wide = if next() % 50 == 0 { 3.0 } else { 0.0 };
                push(&mut queue, &mut heap, w + step + wide, 1000 + popped);
            }
        }
        assert!(heap.is_empty());
        assert!(popped > 400);
    }

    #[test]
    fn a_pixel_brighter_than_lambert_allows_keeps_the_upwind_depth() {
        // Upwind neighbour farther than this pixel's brightness allows (w_cf = 1).
        let w = solve(&[(2.0, 100.0)], -2.0);
        assert!((w - 2.0).abs() < 1e-12);
        // Otherwise the root lies between the neighbour and the closed form.
        let w = solve(&[(0.0, 100.0)], -0.5);
        assert!(w > 0.0 && w < 0.25, "{w}");
    }

    /// Against the root found by bisection to 1e−14, over steps from a pixel's
    /// typical 0.006 rad to the steep ones the series does not describe, with
    /// one and two upwind values.
    #[test]
    fn the_root_is_within_the_tolerance() {
        let exact = |up: &[(f64, f64)], log_q: f64| {
            let f = |w: f64| {
                let lhs: f64 = up.iter().map(|&(a, g)| ((w - a).max(0.0) * g).powi(2)).sum();
                lhs - ((-4.0 * w - 2.0 * log_q).exp() - 1.0)
            };
            let (mut lo, mut hi) =
                (up.iter().map(|u| u.0).fold(f64::INFINITY, f64::min), -0.5 * log_q);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if f(mid) > 0.0 { hi = mid } else { lo = mid }
            }
            0.5 * (lo + hi)
        };
        for &g in &[250.0, 80.0, 20.0, 3.0] {
            for &a0 in &[-1.0, 0.4, 2.5] {
                // cos θ from grazing to facing: e^{−4a₀}/q² = 1/cos²θ at the upwind depth.
                for &cos in &[0.05, 0.2, 0.5, 0.9, 0.999] {
                    let log_q = -2.0 * a0 + f64::ln(cos);
                    for &d in &[0.0, 0.001, 0.004, 0.02] {
                        for up in [vec![(a0, g)], vec![(a0, g), (a0 + d, 0.8 * g)]] {
                            let got = solve(&up, log_q);
                            let want = exact(&up, log_q);
                            assert!(
                                (got - want).abs() < 2e-7,
                                "g {g} a0 {a0} cos {cos} d {d}: {got} vs {want}"
                            );
                        }
                    }
                }
            }
        }
    }
}
