//! The approach from the oropharynx: what a real recording shows before the
//! clinician presses the pedal in front of the vocal cords.
//!
//! The airway in front of the supraglottis widens into the pharynx (14 mm),
//! with the tongue base bulging from the anterior wall (−y) and the epiglottis
//! leaning over the laryngeal inlet; saliva bubbles float in it and its wet
//! wall shines (a sharper, stronger specular lobe). The camera starts about
//! 45 mm before the cords and goes through three phases:
//!
//! 1. *wander*: it advances slowly while its view swings by 15–25° and its
//!    centre drifts sideways, so the dark region wanders over the image;
//! 2. *turn away*: it turns 60–80° towards the pharyngeal wall, holds there
//!    (no lumen in view) and turns back;
//! 3. *final approach*: it faces the glottis, with the ordinary hand tremor,
//!    and advances at the approach speed to the start of the ordinary path
//!    (10 mm before the cords), which it then follows.
//!
//! The ground truth `tracking_start_interval` is the frames of phase 3 in
//! which the scope faces the glottis: from the first frame after the last turn
//! at which the optical axis is within [`FACING_DEG`] of the direction to the
//! glottis centre and stays so, to the last frame before the camera comes
//! within [`CORDS_MARGIN_MM`] of the cords. A tracking start there sees the
//! glottis as the dark region and follows it through the cords, as the
//! paper's pedal press does.

use nalgebra::{Rotation3, Vector3};

use super::noise::Rng;
use super::render::Pose;

/// The scope faces the glottis when its optical axis is within this angle of the
/// direction to the glottis centre, degrees.
pub const FACING_DEG: f64 = 15.0;
/// The tracking-start interval ends this far before the cords, mm.
pub const CORDS_MARGIN_MM: f64 = 3.0;
/// The fewest approach frames a phantom may have.
pub const MIN_FRAMES: usize = 60;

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
                Sphere { centre: [rho * ang.cos(), rho * ang.sin(), z], radius: 0.5 + rng.uniform() }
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
    pub fn intersect(&self, o: [f64; 3], d: [f64; 3], t_max: f64) -> Option<(f64, [f64; 3], Surface)> {
        let mut best: Option<(f64, [f64; 3], Surface)> = None;
        let mut keep = |t: f64, n: [f64; 3], s: Surface| {
            if t > 1e-6 && t < t_max && best.is_none_or(|b| t < b.0) {
                best = Some((t, n, s));
            }
        };
        for b in &self.bubbles {
            if let Some(t) = ray_unit_sphere(sub(o, b.centre).map(|v| v / b.radius), d.map(|v| v / b.radius)) {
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

/// The approach's camera path and ground truth.
#[derive(Clone, Debug)]
pub struct ApproachPath {
    pub poses: Vec<Pose>,
    /// The first frame of the final approach (phase 3).
    pub final_from: usize,
}

fn smoothstep(x: f64) -> f64 {
    let t = x.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Plans `frames` approach frames that end where the ordinary path begins
/// (`end`, its first pose), with the final approach at `v` mm per frame.
pub fn plan(frames: usize, end: &Pose, v: f64, seed: u64) -> ApproachPath {
    use std::f64::consts::TAU;
    let mut rng = Rng::new(seed.wrapping_mul(104_729).wrapping_add(3));
    let n = frames as f64;
    // Phase lengths: the final approach gets 40 %, the turn 32 %, the wander the rest.
    let final_len = (0.40 * n).round();
    let turn_len = (0.32 * n).round();
    let wander_len = n - final_len - turn_len;
    let z_end = end.centre.z;
    let z_final = z_end - v * final_len;
    let z_start = z_final - 6.0 - 4.0 * rng.uniform();
    // Wander: slow swings of the view and a sideways drift.
    let amp = (15.0 + 10.0 * rng.uniform()).to_radians();
    let (f1, f2) = (0.8 + 0.6 * rng.uniform(), 0.6 + 0.6 * rng.uniform());
    let (p1, p2) = (TAU * rng.uniform(), TAU * rng.uniform());
    let turn = (60.0 + 20.0 * rng.uniform()).to_radians();
    let turn_dir = TAU * rng.uniform();
    // A small tremor of the final approach, fading out where the ordinary path takes over.
    let (f3, p3) = (0.03 + 0.03 * rng.uniform(), TAU * rng.uniform());
    let end_rotation = Rotation3::from_matrix_unchecked(end.world_from_camera);
    let mut poses = Vec::with_capacity(frames);
    for i in 0..frames {
        let fi = i as f64;
        let (mut yaw, mut pitch, x, y, z);
        if fi < wander_len + turn_len {
            // Phases 1 and 2 share the swing, which fades over the turn.
            let u = fi / wander_len.max(1.0);
            let fade = 1.0 - smoothstep((fi - wander_len) / turn_len.max(1.0) * 1.5);
            yaw = amp * (TAU * f1 * u + p1).sin() * fade;
            pitch = 0.7 * amp * (TAU * f2 * u + p2).sin() * fade;
            x = 2.5 * (TAU * 0.5 * f2 * u + p2).sin() * fade + end.centre.x * (1.0 - fade);
            y = 1.5 * (TAU * 0.5 * f1 * u + p1).cos() * fade + end.centre.y * (1.0 - fade);
            z = z_start + (z_final - z_start) * fi / (wander_len + turn_len);
            if fi >= wander_len {
                // The turn away and back: up over 30 %, hold 40 %, back over 30 %.
                let s = (fi - wander_len) / turn_len.max(1.0);
                let k = smoothstep(s / 0.3) * (1.0 - smoothstep((s - 0.7) / 0.3));
                yaw += turn * k * turn_dir.cos();
                pitch += turn * k * turn_dir.sin();
            }
        } else {
            let left = (n - fi) / final_len.max(1.0);
            let w = (2.0f64.to_radians()) * (TAU * f3 * fi + p3).sin() * left;
            yaw = w;
            pitch = 0.6 * w;
            x = end.centre.x;
            y = end.centre.y;
            z = z_final + v * (fi - wander_len - turn_len);
        }
        let r = Rotation3::from_euler_angles(pitch, yaw, 0.0) * end_rotation;
        poses.push(Pose { world_from_camera: *r.matrix(), centre: Vector3::new(x, y, z) });
    }
    ApproachPath { poses, final_from: (wander_len + turn_len) as usize }
}

/// The frames of the final approach at which the scope faces the glottis (see
/// the module doc) over the whole path `poses` (approach and ordinary): the run
/// of facing frames that holds the last frame at least [`CORDS_MARGIN_MM`]
/// before the cords, and that frame.
pub fn tracking_start_interval(poses: &[Pose], cords_z: f64) -> Option<(usize, usize)> {
    let facing = |p: &Pose| {
        let axis = p.world_from_camera * Vector3::z();
        let to = Vector3::new(0.0, 0.0, cords_z) - p.centre;
        axis.angle(&to).to_degrees() <= FACING_DEG
    };
    let last = poses.iter().rposition(|p| p.centre.z <= cords_z - CORDS_MARGIN_MM)?;
    let mut first = None;
    for (i, p) in poses.iter().enumerate().take(last + 1) {
        if facing(p) {
            first.get_or_insert(i);
        } else {
            first = None;
        }
    }
    first.map(|a| (a, last))
}
