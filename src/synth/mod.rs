//! Phantom bronchoscopy procedures with ground truth (physically based, in mm).
//!
//! The camera moves from 10 mm in front of the vocal cords, through the glottis,
//! and stops 3 mm before the narrowing begins, with hand tremor in position and
//! angle. Frames are rendered with the METHOD light model. With an approach
//! ([`SynthParams::approach_frames`]) the recording begins in the oropharynx
//! instead ([`approach`], [`approach_path`]).

pub mod airway;
pub mod approach;
pub mod approach_path;
pub mod mismatch;
pub mod noise;
pub mod output;
pub mod render;

use nalgebra::{Rotation3, Vector3};

use crate::pipeline::camera::{Camera, LensModel, theta_distorted};
use crate::pipeline::light::LightParams;
use airway::{Airway, Stenosis};
use noise::Rng;
use render::{Optics, Pose};

/// The lens of a phantom.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lens {
    Pinhole,
    /// Kannala-Brandt with mild barrel distortion.
    Fisheye,
}

/// What to render.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthParams {
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    pub lens: Lens,
    /// Horizontal field of view across the image width, degrees.
    pub fov_deg: f64,
    pub fov_border: bool,
    /// `None` for a healthy airway.
    pub stenosis: Option<Stenosis>,
    /// Sensor noise, 8-bit levels.
    pub noise: f64,
    pub seed: u64,
    pub fps: f64,
    pub patient: Option<String>,
    /// Scales the tremor (1 = default hand tremor).
    pub tremor: f64,
    /// Frames of an approach from the oropharynx before the ordinary path
    /// (part of `frames`); 0: the recording begins in front of the cords.
    pub approach_frames: usize,
}

impl Default for SynthParams {
    fn default() -> Self {
        Self {
            frames: 150,
            width: 320,
            height: 256,
            lens: Lens::Pinhole,
            fov_deg: 110.0,
            fov_border: false,
            stenosis: Some(Stenosis::default()),
            noise: 2.0,
            seed: 1,
            fps: 25.0,
            patient: None,
            tremor: 1.0,
            approach_frames: 0,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SynthError {
    #[error("invalid phantom parameters: {0}")]
    Invalid(String),
}

/// Fisheye distortion used by phantoms with [`Lens::Fisheye`].
pub const FISHEYE_K: [f64; 4] = [-0.035, 0.004, -0.0003, 0.0];

/// A planned phantom: geometry, camera and path, ready to render frame by frame.
#[derive(Clone, Debug)]
pub struct Phantom {
    pub params: SynthParams,
    pub airway: Airway,
    pub camera: Camera,
    pub optics: Optics,
    pub poses: Vec<Pose>,
    /// Glottis opening in [0, 1] per frame.
    pub opens: Vec<f64>,
    /// Ground-truth keyframe interval [first, last], inclusive.
    pub interval: Option<(usize, usize)>,
    /// With an approach: the frames of the final approach in which the scope
    /// faces the glottis ([`approach_path::tracking_start_interval`]), inclusive.
    pub tracking_start_interval: Option<(usize, usize)>,
}

/// Smooth tremor: a sum of two sinusoids of random frequency and phase.
fn tremor_track(rng: &mut Rng, frames: usize, amplitude: f64) -> Vec<f64> {
    let comps: Vec<(f64, f64, f64)> = (0..2)
        .map(|k| {
            (
                0.015 + 0.05 * rng.uniform(),
                std::f64::consts::TAU * rng.uniform(),
                if k == 0 { 0.7 } else { 0.3 },
            )
        })
        .collect();
    (0..frames)
        .map(|i| {
            amplitude
                * comps
                    .iter()
                    .map(|(f, ph, w)| w * (std::f64::consts::TAU * f * i as f64 + ph).sin())
                    .sum::<f64>()
        })
        .collect()
}

/// Approach speed through the glottis, mm per frame (10 mm/s at 25 fps).
pub const APPROACH_MM_PER_FRAME: f64 = 0.4;
/// Frames over which the camera slows from the approach speed to a stop.
pub const SLOW_DOWN_FRAMES: f64 = 50.0;

/// The camera's depth at frame `i`: constant speed from `z0` to `z_slow`, then a
/// smooth (quadratic) slow-down that stops at `z1`, then a dwell.
fn path_z(i: f64, z0: f64, z1: f64, z_slow: f64) -> f64 {
    let v = APPROACH_MM_PER_FRAME;
    let i_slow = (z_slow - z0) / v;
    if i <= i_slow {
        return z0 + v * i;
    }
    // Over n frames with speed falling linearly from v to 0 the camera covers v·n/2.
    let n = (2.0 * (z1 - z_slow) / v).clamp(1.0, SLOW_DOWN_FRAMES * 2.0);
    let u = ((i - i_slow) / n).min(1.0);
    z_slow + (z1 - z_slow) * (1.0 - (1.0 - u) * (1.0 - u))
}

impl Phantom {
    /// Plans the camera, its path and the ground truth.
    ///
    /// # Errors
    /// [`SynthError::Invalid`] for sizes, counts or stenosis values out of range.
    pub fn plan(params: &SynthParams) -> Result<Self, SynthError> {
        let p = params;
        if p.approach_frames > 0 && p.approach_frames < approach_path::MIN_FRAMES {
            return Err(SynthError::Invalid(format!(
                "--approach-frames must be at least {}, got {}",
                approach_path::MIN_FRAMES,
                p.approach_frames
            )));
        }
        if p.frames < 60 + p.approach_frames {
            return Err(SynthError::Invalid(format!(
                "--frames must be at least 60 plus the approach's {}, got {}",
                p.approach_frames, p.frames
            )));
        }
        if p.width < 64 || p.height < 64 || p.width % 2 == 1 || p.height % 2 == 1 {
            return Err(SynthError::Invalid(format!(
                "--size must be even and at least 64x64, got {}x{}",
                p.width, p.height
            )));
        }
        if !(60.0..=160.0).contains(&p.fov_deg) {
            return Err(SynthError::Invalid(format!(
                "--fov-deg must be in 60..160, got {}",
                p.fov_deg
            )));
        }
        if let Some(s) = &p.stenosis {
            let ok = (0.05..=1.0).contains(&s.ax)
                && (0.05..=1.0).contains(&s.ay)
                && s.ox.abs() + s.ax <= 1.0 + 1e-9
                && s.oy.abs() + s.ay <= 1.0 + 1e-9
                && (1.0..=40.0).contains(&s.length_mm);
            if !ok {
                return Err(SynthError::Invalid(
                    "--stenosis AX AY OX OY needs semi-axes in 0.05..1 with |offset| + axis ≤ 1, and --stenosis-length in 1..40 mm".into(),
                ));
            }
        }
        if !(p.noise >= 0.0 && p.noise <= 50.0) {
            return Err(SynthError::Invalid(format!("--noise must be in 0..50, got {}", p.noise)));
        }
        let mut airway = Airway::new(p.stenosis, p.seed);
        if p.approach_frames > 0 {
            airway = airway.with_pharynx();
        }
        let half = (p.fov_deg / 2.0).to_radians();
        let (model, f) = match p.lens {
            Lens::Pinhole => (LensModel::Pinhole, (p.width as f64 / 2.0) / half.tan()),
            Lens::Fisheye => (
                LensModel::KannalaBrandt { k: FISHEYE_K },
                (p.width as f64 / 2.0) / theta_distorted(half, &FISHEYE_K),
            ),
        };
        let camera = Camera {
            model,
            width: p.width,
            height: p.height,
            fx: f,
            fy: f,
            cx: (p.width as f64 - 1.0) / 2.0,
            cy: (p.height as f64 - 1.0) / 2.0,
        };
        let fov_circle =
            p.fov_border.then(|| [camera.cx, camera.cy, 0.5 * p.width.min(p.height) as f64 - 2.0]);
        let optics = Optics {
            light: LightParams::default(),
            specular: 0.12,
            shininess: 30.0,
            noise: p.noise,
            fov_circle,
        };
        // Path: from 10 mm before the cords to 3 mm before the narrowing, easing out.
        let z0 = airway.cords_z - 10.0;
        let z1 = airway.narrowing_begin_z - 3.0;
        let mut rng = Rng::new(p.seed.wrapping_mul(31).wrapping_add(7));
        let n = p.frames - p.approach_frames;
        let tx = tremor_track(&mut rng, n, 0.45 * p.tremor);
        let ty = tremor_track(&mut rng, n, 0.45 * p.tremor);
        let yaw = tremor_track(&mut rng, n, 2.5f64.to_radians() * p.tremor);
        let pitch = tremor_track(&mut rng, n, 2.5f64.to_radians() * p.tremor);
        let roll = tremor_track(&mut rng, n, 4.0f64.to_radians() * p.tremor);
        let mut poses = Vec::with_capacity(n);
        let mut opens = Vec::with_capacity(n);
        for i in 0..n {
            let z = path_z(i as f64, z0, z1, airway.cords_z + 3.0);
            let r = Rotation3::from_euler_angles(pitch[i], yaw[i], roll[i]);
            poses.push(Pose {
                world_from_camera: *r.matrix(),
                centre: Vector3::new(tx[i], ty[i], z),
            });
        }
        let mut tracking_start_interval = None;
        if p.approach_frames > 0 {
            let a =
                approach_path::plan(p.approach_frames, &poses[0], APPROACH_MM_PER_FRAME, p.seed);
            poses.splice(0..0, a.poses);
            let tip_z = airway.pharynx.as_ref().map_or(airway.cords_z, |ph| ph.epiglottis_tip_z());
            tracking_start_interval =
                approach_path::tracking_start_interval(&poses, airway.cords_z, tip_z);
        }
        for q in &poses {
            let t = ((q.centre.z - (airway.cords_z - 10.0)) / 7.0).clamp(0.0, 1.0);
            opens.push(t * t * (3.0 - 2.0 * t));
        }
        // Interval: from the first frame 2.5 mm past the cords to the last frame at least
        // three length scales before the stenosis centre.
        let first = poses.iter().position(|q| q.centre.z >= airway.cords_z + 2.5);
        let limit = airway.stenosis_z() - 3.0 * airway.sigma();
        let last = poses.iter().rposition(|q| q.centre.z <= limit);
        let interval = match (first, last) {
            (Some(a), Some(b)) if a <= b => Some((a, b)),
            _ => None,
        };
        Ok(Self {
            params: p.clone(),
            airway,
            camera,
            optics,
            poses,
            opens,
            interval,
            tracking_start_interval,
        })
    }

    /// Renders frame `i`.
    pub fn render(&self, i: usize, rays: &[Option<[f64; 3]>]) -> render::Rendered {
        let k = i.min(self.poses.len().saturating_sub(1));
        render::render(
            &self.airway,
            &self.camera,
            rays,
            &self.poses[k],
            self.opens[k],
            &self.optics,
            self.params.seed.wrapping_mul(1_000_003).wrapping_add(i as u64),
        )
    }

    /// PSA = (1 − A_sten/A_ref)·100 with the reference above the stenosis (0 when healthy).
    pub fn psa(&self) -> f64 {
        self.airway
            .stenosis_area()
            .map_or(0.0, |s| (1.0 - s / self.airway.reference_area()) * 100.0)
    }

    /// PSD = (1 − √(A_sten/A_ref))·100.
    pub fn psd(&self) -> f64 {
        self.airway
            .stenosis_area()
            .map_or(0.0, |s| (1.0 - (s / self.airway.reference_area()).sqrt()) * 100.0)
    }
}
