//! The pharynx in front of the supraglottis, for a recording that begins in
//! the oropharynx: what a real recording shows before the clinician presses
//! the pedal in front of the vocal cords.
//!
//! The airway in front of the supraglottis widens into the pharynx (14 mm),
//! with the tongue base bulging from the anterior wall (−y) and the epiglottis
//! leaning over the laryngeal inlet; two dark recesses (the piriform sinuses)
//! sit on its lateral walls, saliva bubbles float in it and its wet wall
//! shines (a sharper, stronger specular lobe). The camera's path through it is
//! [`super::approach_path`].

use nalgebra::{Rotation3, Vector3};

use super::noise::Rng;

/// A sphere (a saliva bubble), mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub centre: [f64; 3],
    pub radius: f64,
}

/// An ellipsoid with its own axes (the epiglottis), mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ellipsoid {
    pub centre: [f64; 3],
    pub semi_axes: [f64; 3],
    /// World from the ellipsoid's axes.
    pub world_from_local: Rotation3<f64>,
}

/// What a ray met.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Surface {
    Wall,
    Epiglottis,
    Bubble,
}

/// The pharynx in front of the supraglottis.
#[derive(Clone, Debug, PartialEq)]
pub struct Pharynx {
    /// The pharynx's radius, mm.
    pub radius: f64,
    /// Where the pharynx has narrowed into the supraglottis (z, mm).
    pub inlet_z: f64,
    /// The tongue base: its centre z, length scale and how far it pushes the anterior wall in, mm.
    pub tongue_z: f64,
    pub tongue_sigma: f64,
    pub tongue_mm: f64,
    pub epiglottis: Ellipsoid,
    pub bubbles: Vec<Sphere>,
    /// Dark recesses of the wall (the piriform sinuses, pooled secretion):
    /// (angle around the axis, z, radius in mm), where the albedo falls to 12 %.
    pub recesses: Vec<(f64, f64, f64)>,
}

impl Pharynx {
    /// A pharynx in front of cords at `cords_z`, drawn from `seed`.
    pub fn new(cords_z: f64, seed: u64) -> Self {
        let mut rng = Rng::new(seed.wrapping_mul(7919).wrapping_add(13));
        let tilt = (25.0 + 15.0 * rng.uniform()).to_radians();
        let epiglottis = Ellipsoid {
            centre: [0.0, -6.8 + 0.6 * rng.uniform(), cords_z - 12.0 - 2.0 * rng.uniform()],
            semi_axes: [5.0 + rng.uniform(), 1.1, 4.5 + rng.uniform()],
            world_from_local: Rotation3::from_euler_angles(-tilt, 0.0, 0.0),
        };
        let n = 7 + (rng.uniform() * 5.0) as usize;
        let bubbles = (0..n)
            .map(|_| {
                let z = cords_z - 8.0 - 34.0 * rng.uniform();
                let ang = std::f64::consts::TAU * rng.uniform();
                let rho = 4.0 + 7.0 * rng.uniform();
                Sphere {
                    centre: [rho * ang.cos(), rho * ang.sin(), z],
                    radius: 0.5 + rng.uniform(),
                }
            })
            .collect();
        let recesses = (0..2)
            .map(|k| {
                let side = if k == 0 { 1.0 } else { -1.0 };
                let phi = std::f64::consts::FRAC_PI_2 + side * (0.8 + 0.4 * rng.uniform());
                (phi, cords_z - 16.0 - 14.0 * rng.uniform(), 3.0 + 2.0 * rng.uniform())
            })
            .collect();
        Self {
            radius: 14.0,
            inlet_z: cords_z - 9.0,
            tongue_z: cords_z - 24.0 - 4.0 * rng.uniform(),
            tongue_sigma: 4.5,
            tongue_mm: 3.0 + 2.0 * rng.uniform(),
            epiglottis,
            bubbles,
            recesses,
        }
    }

    /// How much of the albedo a wall point keeps (1 outside the recesses), given
    /// its angle `phi` around the axis and its z.
    pub fn albedo_factor(&self, phi: f64, z: f64) -> f64 {
        self.recesses.iter().fold(1.0, |k, &(p0, z0, r)| {
            let dphi = (phi - p0 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            let d = (dphi * self.radius).hypot(z - z0) / r;
            k * (1.0 - 0.88 * (1.0 - smoothstep(d - 0.5)))
        })
    }

    /// The nearest bubble or epiglottis hit along o + t·d (d unit) closer than
    /// `t_max`: (t, outward unit normal, surface).
    pub fn intersect(
        &self,
        o: [f64; 3],
        d: [f64; 3],
        t_max: f64,
    ) -> Option<(f64, [f64; 3], Surface)> {
        let mut best: Option<(f64, [f64; 3], Surface)> = None;
        let mut keep = |t: f64, n: [f64; 3], s: Surface| {
            if t > 1e-6 && t < t_max && best.is_none_or(|b| t < b.0) {
                best = Some((t, n, s));
            }
        };
        for b in &self.bubbles {
            if let Some(t) =
                ray_unit_sphere(sub(o, b.centre).map(|v| v / b.radius), d.map(|v| v / b.radius))
            {
                let p = add(o, d.map(|v| v * t));
                keep(t, normalise(sub(p, b.centre)), Surface::Bubble);
            }
        }
        let e = &self.epiglottis;
        let to_local = e.world_from_local.inverse();
        let ol = to_local * Vector3::from(sub(o, e.centre));
        let dl = to_local * Vector3::from(d);
        let s = e.semi_axes;
        let ols = [ol.x / s[0], ol.y / s[1], ol.z / s[2]];
        let dls = [dl.x / s[0], dl.y / s[1], dl.z / s[2]];
        if let Some(t) = ray_unit_sphere(ols, dls) {
            let pl = ol + dl * t;
            let nl = Vector3::new(pl.x / (s[0] * s[0]), pl.y / (s[1] * s[1]), pl.z / (s[2] * s[2]));
            let n = (e.world_from_local * nl).normalize();
            keep(t, [n.x, n.y, n.z], Surface::Epiglottis);
        }
        best
    }

    /// The z of the epiglottis's tip (its end towards the mouth), mm.
    pub fn epiglottis_tip_z(&self) -> f64 {
        let e = &self.epiglottis;
        let axis = e.world_from_local * Vector3::z();
        e.centre[2] - (axis.z * e.semi_axes[2]).abs() - (axis.y * e.semi_axes[1]).abs()
    }
}

fn smoothstep(x: f64) -> f64 {
    let t = x.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn normalise(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt().max(1e-12);
    a.map(|v| v / n)
}

/// The first t > 0 where |o + t·d| = 1 (o outside the unit sphere).
fn ray_unit_sphere(o: [f64; 3], d: [f64; 3]) -> Option<f64> {
    let a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let b = o[0] * d[0] + o[1] * d[1] + o[2] * d[2];
    let c = o[0] * o[0] + o[1] * o[1] + o[2] * o[2] - 1.0;
    if c <= 0.0 || b >= 0.0 {
        return None;
    }
    let disc = b * b - a * c;
    (disc >= 0.0).then(|| (-b - disc.sqrt()) / a)
}
