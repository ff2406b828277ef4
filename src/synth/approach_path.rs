//! The camera's path of an approach from the oropharynx (the pharynx itself
//! is [`super::approach`]). The camera starts 30–40 mm before the cords (for
//! 80–110 approach frames) and goes through three phases:
//!
//! 1. *wander*: it advances slowly while its view swings by 15–25° and its
//!    centre drifts sideways, so the dark region wanders over the image;
//! 2. *turn away*: it turns 60–80° towards the pharyngeal wall, holds there
//!    (no lumen in view) and turns back;
//! 3. *final approach*: it faces the glottis, with a small tremor of its own
//!    (2°, fading into the ordinary path's), and advances at the approach speed to the start of the ordinary path
//!    (10 mm before the cords), which it then follows.
//!
//! The ground truth `tracking_start_interval` is the frames of phase 3 in
//! which the scope faces the glottis from inside the laryngeal vestibule: from
//! the first frame after the last turn at which the camera has passed the
//! epiglottis's tip and its optical axis is within [`FACING_DEG`] of the
//! direction to the glottis centre (and stays so), to the last frame before
//! the camera comes within [`CORDS_MARGIN_MM`] of the cords. That is where the
//! paper's clinician presses the pedal ("just before entering the vocal
//! cords"), and where the ordinary phantoms begin (10 mm before the cords).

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

/// The frames of the final approach at which the scope faces the glottis from
/// past the epiglottis's tip at `tip_z` (see the module doc), over the whole
/// path `poses` (approach and ordinary): the run of such frames that holds the
/// last frame at least [`CORDS_MARGIN_MM`] before the cords, and that frame.
pub fn tracking_start_interval(poses: &[Pose], cords_z: f64, tip_z: f64) -> Option<(usize, usize)> {
    let facing = |p: &Pose| {
        let axis = p.world_from_camera * Vector3::z();
        let to = Vector3::new(0.0, 0.0, cords_z) - p.centre;
        p.centre.z >= tip_z && axis.angle(&to).to_degrees() <= FACING_DEG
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
