//! The phantom airway: a tube along world z, in millimetres, whose cross-section
//! at each z is an ellipse with centre (cx, cy) and semi-axes (a, b).
//!
//! From the camera's start onwards: the supraglottis (radius 9.5 mm), the vocal
//! cords (a slit that opens, at z = 0), the subglottis (7.5 mm), a stenosis of
//! chosen relative semi-axes, centre offset and length, then the trachea
//! (8 mm) with cartilage rings.

use super::approach::Pharynx;
use super::noise::{fbm, value_noise};

/// A stenosis, relative to the subglottic radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stenosis {
    /// Relative semi-axes at the narrowest point (1 = no narrowing).
    pub ax: f64,
    pub ay: f64,
    /// Relative centre offset at the narrowest point.
    pub ox: f64,
    pub oy: f64,
    /// Full width at half narrowing, mm.
    pub length_mm: f64,
}

impl Default for Stenosis {
    fn default() -> Self {
        Self { ax: 0.5, ay: 0.55, ox: 0.0, oy: 0.0, length_mm: 5.5 }
    }
}

/// The airway's shape.
#[derive(Clone, Debug, PartialEq)]
pub struct Airway {
    pub supraglottis_r: f64,
    pub subglottis_r: f64,
    pub trachea_r: f64,
    /// The cords' z (the glottis centre).
    pub cords_z: f64,
    /// Half the glottis's length along z.
    pub glottis_half: f64,
    /// The glottis's anteroposterior semi-axis (y).
    pub glottis_ap: f64,
    /// Where the narrowing begins (3 length scales before its centre).
    pub narrowing_begin_z: f64,
    pub stenosis: Option<Stenosis>,
    /// Where the tube ends (nothing is hit beyond).
    pub end_z: f64,
    pub seed: u64,
    /// The pharynx in front of the supraglottis (an approach from the
    /// oropharynx); `None`: the supraglottis goes on at its radius.
    pub pharynx: Option<Pharynx>,
}

/// The cross-section at one z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section {
    pub cx: f64,
    pub cy: f64,
    pub a: f64,
    pub b: f64,
}

impl Section {
    pub fn area(&self) -> f64 {
        std::f64::consts::PI * self.a * self.b
    }
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + (b - a) * t
}

/// The default stenosis length when there is none (a healthy airway keeps the same positional rule).
pub const DEFAULT_LENGTH_MM: f64 = 5.5;

impl Airway {
    /// An airway with an optional stenosis beginning 18 mm below the cords.
    pub fn new(stenosis: Option<Stenosis>, seed: u64) -> Self {
        let narrowing_begin_z = 18.0;
        let sigma = stenosis.map_or(DEFAULT_LENGTH_MM, |s| s.length_mm) / 2.3548;
        Self {
            supraglottis_r: 9.5,
            subglottis_r: 7.5,
            trachea_r: 8.0,
            cords_z: 0.0,
            glottis_half: 1.5,
            glottis_ap: 7.0,
            narrowing_begin_z,
            stenosis,
            end_z: narrowing_begin_z + 6.0 * sigma + 55.0,
            seed,
            pharynx: None,
        }
    }

    /// The same airway with the pharynx (tongue base, epiglottis, bubbles) in front.
    pub fn with_pharynx(self) -> Self {
        Self { pharynx: Some(Pharynx::new(self.cords_z, self.seed)), ..self }
    }

    /// The lowest z a ray is followed to.
    fn begin_z(&self) -> f64 {
        self.cords_z - if self.pharynx.is_some() { 90.0 } else { 40.0 }
    }

    /// The stenosis length scale σ (Gaussian profile), mm.
    pub fn sigma(&self) -> f64 {
        self.stenosis.map_or(DEFAULT_LENGTH_MM, |s| s.length_mm) / 2.3548
    }

    /// The stenosis centre z (or where it would be in a healthy airway).
    pub fn stenosis_z(&self) -> f64 {
        self.narrowing_begin_z + 3.0 * self.sigma()
    }

    /// Where the trachea (with rings) begins.
    pub fn trachea_z(&self) -> f64 {
        self.stenosis_z() + 3.0 * self.sigma()
    }

    /// The cross-section at z, with the glottis opened by `open` in [0, 1].
    pub fn section(&self, z: f64, open: f64) -> Section {
        let gz0 = self.cords_z - self.glottis_half;
        let gz1 = self.cords_z + self.glottis_half;
        let glottis_a = lerp(1.2, 3.0, open.clamp(0.0, 1.0));
        let (mut a, mut b);
        let mut tongue_shift = 0.0;
        if z < gz0 {
            let t = smoothstep(gz0 - 3.0, gz0, z);
            let mut r = self.supraglottis_r;
            let mut ap = self.supraglottis_r;
            if let Some(ph) = &self.pharynx {
                r = lerp(ph.radius, r, smoothstep(ph.inlet_z - 7.0, ph.inlet_z, z));
                // The tongue base pushes the anterior (−y) wall in.
                let u = (z - ph.tongue_z) / ph.tongue_sigma;
                let push = ph.tongue_mm * (-0.5 * u * u).exp();
                ap = r - 0.5 * push;
                tongue_shift = 0.5 * push;
            }
            a = lerp(r, glottis_a, t);
            b = lerp(ap, self.glottis_ap, t);
        } else if z <= gz1 {
            a = glottis_a;
            b = self.glottis_ap;
        } else {
            let t = smoothstep(gz1, gz1 + 2.5, z);
            a = lerp(glottis_a, self.subglottis_r, t);
            b = lerp(self.glottis_ap, self.subglottis_r, t);
            let tt = smoothstep(self.trachea_z(), self.trachea_z() + 5.0, z);
            a = lerp(a, self.trachea_r, tt);
            b = lerp(b, self.trachea_r, tt);
        }
        let (mut cx, mut cy) = (0.0, 0.0);
        if let Some(s) = self.stenosis {
            let u = (z - self.stenosis_z()) / self.sigma();
            let g = (-0.5 * u * u).exp();
            a *= 1.0 - (1.0 - s.ax) * g;
            b *= 1.0 - (1.0 - s.ay) * g;
            cx = s.ox * self.subglottis_r * g;
            cy = s.oy * self.subglottis_r * g;
        }
        cy += tongue_shift;
        // Cartilage rings: a slight bulge every 4 mm in the trachea.
        if z > self.trachea_z() {
            let ring = (std::f64::consts::TAU * (z - self.trachea_z()) / 4.0).cos();
            let k = 1.0 - 0.02 * ring.max(0.0).powi(4);
            a *= k;
            b *= k;
        }
        Section { cx, cy, a, b }
    }

    /// F(p) = ((x − cx)/a)² + ((y − cy)/b)² − 1: negative inside the lumen.
    pub fn implicit(&self, p: [f64; 3], open: f64) -> f64 {
        let s = self.section(p[2], open);
        let (u, v) = ((p[0] - s.cx) / s.a, (p[1] - s.cy) / s.b);
        u * u + v * v - 1.0
    }

    /// The outward wall normal at p (gradient of F).
    pub fn normal(&self, p: [f64; 3], open: f64) -> [f64; 3] {
        let s = self.section(p[2], open);
        let gx = 2.0 * (p[0] - s.cx) / (s.a * s.a);
        let gy = 2.0 * (p[1] - s.cy) / (s.b * s.b);
        let h = 1e-3;
        let gz = (self.implicit([p[0], p[1], p[2] + h], open)
            - self.implicit([p[0], p[1], p[2] - h], open))
            / (2.0 * h);
        let n = (gx * gx + gy * gy + gz * gz).sqrt().max(1e-12);
        [gx / n, gy / n, gz / n]
    }

    /// The first wall hit along o + t·d (d unit), from inside the lumen.
    pub fn intersect(&self, o: [f64; 3], d: [f64; 3], open: f64) -> Option<f64> {
        let at = |t: f64| [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
        let lateral = d[0].hypot(d[1]).max(0.03);
        let mut t = 0.0;
        let mut f = self.implicit(o, open);
        if f >= 0.0 {
            return Some(0.0);
        }
        for _ in 0..2000 {
            let p = at(t);
            if p[2] > self.end_z || p[2] < self.begin_z() {
                return None;
            }
            let s = self.section(p[2], open);
            let rho = (f + 1.0).max(0.0).sqrt();
            // The wide pharynx has no thin features: longer steps there.
            let max_step = match &self.pharynx {
                Some(ph) if p[2] < ph.inlet_z - 7.0 => 1.2,
                _ => 0.6,
            };
            let step = (0.45 * (1.0 - rho) * s.a.min(s.b) / lateral).clamp(0.02, max_step);
            let t1 = t + step;
            let f1 = self.implicit(at(t1), open);
            if f1 >= 0.0 {
                // Bisection between t (inside) and t1 (outside).
                let (mut lo, mut hi) = (t, t1);
                for _ in 0..30 {
                    let mid = 0.5 * (lo + hi);
                    if self.implicit(at(mid), open) < 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                return Some(0.5 * (lo + hi));
            }
            t = t1;
            f = f1;
        }
        None
    }

    /// Albedo (linear RGB) at a wall point: mucosa with vessels, whiter cords, tracheal rings.
    pub fn albedo(&self, p: [f64; 3], open: f64) -> [f64; 3] {
        let s = self.section(p[2], open);
        let phi = ((p[1] - s.cy) / s.b).atan2((p[0] - s.cx) / s.a);
        let arc = phi * self.subglottis_r; // mm around the wall
        let z = p[2];
        let seed = self.seed;
        let tone = 0.85 + 0.3 * (fbm(arc * 0.15, z * 0.15, seed) - 0.5);
        let mut c = [0.78 * tone, 0.40 * tone, 0.36 * tone];
        // Vessels: thin iso-lines of a smooth noise field.
        let v = fbm(arc * 0.22 + 7.0, z * 0.22, seed + 11);
        let vessel = 1.0 - smoothstep(0.0, 0.025, (v - 0.5).abs());
        let fine = fbm(arc * 0.6, z * 0.6 + 3.0, seed + 23);
        let vessel2 = 0.6 * (1.0 - smoothstep(0.0, 0.02, (fine - 0.5).abs()));
        let w = vessel.max(vessel2);
        c = [lerp(c[0], 0.45, w), lerp(c[1], 0.08, w), lerp(c[2], 0.10, w)];
        // Vocal cords: whitish folds on the left and right of the glottis.
        let cord =
            (1.0 - smoothstep(
                self.glottis_half * 0.6,
                self.glottis_half + 0.8,
                (z - self.cords_z).abs(),
            )) * smoothstep(0.35, 0.75, phi.cos().abs());
        c = [lerp(c[0], 0.93, cord), lerp(c[1], 0.86, cord), lerp(c[2], 0.80, cord)];
        // Tracheal cartilage rings, absent on the posterior membranous wall (y > 0).
        if z > self.trachea_z() {
            let ring =
                (std::f64::consts::TAU * (z - self.trachea_z()) / 4.0).cos().max(0.0).powi(2);
            let anterior = 1.0 - smoothstep(0.4, 0.8, phi.sin());
            let r = 0.55 * ring * anterior * (0.8 + 0.2 * value_noise(arc * 0.3, z, seed + 5));
            c = [lerp(c[0], 0.95, r), lerp(c[1], 0.78, r), lerp(c[2], 0.72, r)];
        }
        if let Some(ph) = &self.pharynx {
            let k = ph.albedo_factor(phi, z);
            c = c.map(|v| v * k);
        }
        c
    }

    /// The smallest cross-section of the narrowing, mm² (None when healthy).
    pub fn stenosis_area(&self) -> Option<f64> {
        self.stenosis.map(|_| self.section(self.stenosis_z(), 1.0).area())
    }

    /// The largest cross-section between the cords and the narrowing, mm².
    pub fn reference_area(&self) -> f64 {
        let (z0, z1) = (self.cords_z + self.glottis_half, self.narrowing_begin_z);
        (0..=400)
            .map(|i| self.section(lerp(z0, z1, i as f64 / 400.0), 1.0).area())
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn areas_follow_the_stenosis_axes() {
        let s = Stenosis { ax: 0.5, ay: 0.6, ox: 0.1, oy: 0.0, length_mm: 5.5 };
        let a = Airway::new(Some(s), 1);
        let sten = a.stenosis_area().unwrap();
        let r = a.subglottis_r;
        assert!((sten - std::f64::consts::PI * r * r * 0.3).abs() < 1e-9);
        assert!((a.reference_area() - std::f64::consts::PI * r * r).abs() / (r * r) < 1e-3);
    }

    #[test]
    fn ray_along_axis_hits_far_wall_and_side_ray_hits_side_wall() {
        let a = Airway::new(Some(Stenosis::default()), 1);
        // From the subglottis straight to the side: hits at the radius.
        let t = a.intersect([0.0, 0.0, 8.0], [1.0, 0.0, 0.0], 1.0).unwrap();
        assert!((t - 7.5).abs() < 1e-6, "t {t}");
        // A slanted ray hits the stenosis's converging wall.
        let d = [0.35f64, 0.0, 1.0];
        let n = (d[0] * d[0] + 1.0f64).sqrt();
        let t = a.intersect([0.0, 0.0, 8.0], [d[0] / n, 0.0, 1.0 / n], 1.0).unwrap();
        let p = [t * d[0] / n, 0.0, 8.0 + t / n];
        assert!(a.implicit(p, 1.0).abs() < 1e-6);
        assert!(p[2] > a.narrowing_begin_z && p[2] < a.stenosis_z(), "hit at z {}", p[2]);
    }
}
