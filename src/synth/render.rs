//! Renders one phantom frame: rays through the lens, the first wall hit, the
//! METHOD light model (co-located spotlight, Lambertian plus a specular lobe,
//! vignetting, auto-exposure, gamma) and sensor noise.

use nalgebra::{Matrix3, Vector3};

use super::airway::Airway;
use super::approach::Surface;
use super::noise::Rng;
use crate::pipeline::camera::Camera;
use crate::pipeline::frame::RgbFrame;
use crate::pipeline::light::LightParams;

/// A camera pose: camera centre and rotation in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub world_from_camera: Matrix3<f64>,
    pub centre: Vector3<f64>,
}

impl Pose {
    /// The 4×4 camera_from_world matrix, row-major.
    pub fn camera_from_world(&self) -> [[f64; 4]; 4] {
        let r = self.world_from_camera.transpose();
        let t = -(r * self.centre);
        let mut m = [[0.0; 4]; 4];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = r[(i, j)];
            }
            m[i][3] = t[i];
        }
        m[3][3] = 1.0;
        m
    }
}

/// How the image is formed, besides geometry.
#[derive(Clone, Copy, Debug)]
pub struct Optics {
    pub light: LightParams,
    /// Specular lobe strength and exponent.
    pub specular: f64,
    pub shininess: f64,
    /// Sensor noise, standard deviation in 8-bit levels.
    pub noise: f64,
    /// Black outside this circle (cx, cy, r), if any, with a text-like overlay in the border.
    pub fov_circle: Option<[f64; 3]>,
}

/// Unit rays through every pixel centre, camera frame; `None` outside the lens's range.
pub fn rays(camera: &Camera) -> Vec<Option<[f64; 3]>> {
    let mut out = Vec::with_capacity(camera.width * camera.height);
    for v in 0..camera.height {
        for u in 0..camera.width {
            out.push(camera.unproject([u as f64, v as f64]));
        }
    }
    out
}

/// Where the ray of one pixel meets the wall (geometry only, no light).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// The unit ray in the camera frame (its z is cos ψ, the angle off the optical axis).
    pub ray: [f64; 3],
    /// The same ray in the world.
    pub dir: [f64; 3],
    /// Distance from the camera centre along the ray, mm.
    pub t_mm: f64,
    /// Camera-frame z-depth, mm.
    pub z_mm: f64,
    /// The wall point in the world, mm.
    pub point: [f64; 3],
    /// The wall's outward unit normal there.
    pub normal: [f64; 3],
}

/// The first wall hit of pixel `i` (row-major in a `width`-wide image) seen
/// from `pose`; `None` outside `fov_circle`, outside the lens's range, or when
/// the ray leaves the tube. The pharynx's bubbles and epiglottis are not
/// seen here (see [`hit_surface`]).
pub fn hit(
    airway: &Airway,
    rays: &[Option<[f64; 3]>],
    pose: &Pose,
    open: f64,
    fov_circle: Option<[f64; 3]>,
    width: usize,
    i: usize,
) -> Option<Hit> {
    let (u, v) = ((i % width) as f64, (i / width) as f64);
    if let Some([cx, cy, r]) = fov_circle
        && (u - cx).hypot(v - cy) > r
    {
        return None;
    }
    let ray = rays.get(i).copied().flatten()?;
    let dir = pose.world_from_camera * Vector3::new(ray[0], ray[1], ray[2]);
    let o = [pose.centre.x, pose.centre.y, pose.centre.z];
    let dw = [dir.x, dir.y, dir.z];
    let t = airway.intersect(o, dw, open)?;
    let point = [o[0] + t * dw[0], o[1] + t * dw[1], o[2] + t * dw[2]];
    Some(Hit { ray, dir: dw, t_mm: t, z_mm: t * ray[2], point, normal: airway.normal(point, open) })
}

/// As [`hit`], with the pharynx's bubbles and epiglottis in front of the wall
/// when the airway has a pharynx, and what was hit.
pub fn hit_surface(
    airway: &Airway,
    rays: &[Option<[f64; 3]>],
    pose: &Pose,
    open: f64,
    fov_circle: Option<[f64; 3]>,
    width: usize,
    i: usize,
) -> Option<(Hit, Surface)> {
    let wall = hit(airway, rays, pose, open, fov_circle, width, i);
    let Some(ph) = &airway.pharynx else { return wall.map(|h| (h, Surface::Wall)) };
    let (ray, dw) = match &wall {
        Some(h) => (h.ray, h.dir),
        None => {
            let (u, v) = ((i % width) as f64, (i / width) as f64);
            if let Some([cx, cy, r]) = fov_circle
                && (u - cx).hypot(v - cy) > r
            {
                return None;
            }
            let ray = rays.get(i).copied().flatten()?;
            let d = pose.world_from_camera * Vector3::new(ray[0], ray[1], ray[2]);
            (ray, [d.x, d.y, d.z])
        }
    };
    let o = [pose.centre.x, pose.centre.y, pose.centre.z];
    let t_wall = wall.as_ref().map_or(f64::INFINITY, |h| h.t_mm);
    match ph.intersect(o, dw, t_wall) {
        Some((t, normal, surface)) => {
            let point = [o[0] + t * dw[0], o[1] + t * dw[1], o[2] + t * dw[2]];
            Some((Hit { ray, dir: dw, t_mm: t, z_mm: t * ray[2], point, normal }, surface))
        }
        None => wall.map(|h| (h, Surface::Wall)),
    }
}

/// Albedo and specular lobe (strength factor, exponent) of a surface: saliva
/// bubbles are pale and glossy, the pharynx's wall is wet (a sharper, stronger
/// lobe), the rest is as `optics` says.
fn material(
    airway: &Airway,
    hit: &Hit,
    surface: Surface,
    open: f64,
    optics: &Optics,
) -> ([f64; 3], f64, f64) {
    let wet = airway.pharynx.as_ref().is_some_and(|ph| hit.point[2] < ph.inlet_z);
    match surface {
        Surface::Bubble => ([0.55, 0.50, 0.50], optics.specular * 8.0, optics.shininess * 4.0),
        Surface::Epiglottis => {
            (airway.albedo(hit.point, open), optics.specular * 3.0, optics.shininess * 2.0)
        }
        Surface::Wall if wet => {
            (airway.albedo(hit.point, open), optics.specular * 3.0, optics.shininess * 2.0)
        }
        Surface::Wall => (airway.albedo(hit.point, open), optics.specular, optics.shininess),
    }
}

/// `f(i)` for every pixel `i` of a `width × height` image (row-major), in bands of
/// rows over the available cores; `empty` where `f` gives `None`.
pub fn per_pixel<T: Copy + Send>(
    width: usize,
    height: usize,
    empty: T,
    f: impl Fn(usize) -> Option<T> + Sync,
) -> Vec<T> {
    let mut out = vec![empty; width * height];
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).max(1);
    let band = height.div_ceil(threads).max(1) * width;
    let f = &f;
    std::thread::scope(|s| {
        for (chunk, px) in out.chunks_mut(band.max(1)).enumerate() {
            s.spawn(move || {
                for (k, v) in px.iter_mut().enumerate() {
                    if let Some(x) = f(chunk * band + k) {
                        *v = x;
                    }
                }
            });
        }
    });
    out
}

/// The rendered frame and its camera-frame z-depth (mm, `inf` where nothing was hit).
pub struct Rendered {
    pub frame: RgbFrame,
    pub depth: Vec<f32>,
}

/// Renders the frame seen from `pose` with the glottis opened by `open`.
pub fn render(
    airway: &Airway,
    camera: &Camera,
    rays: &[Option<[f64; 3]>],
    pose: &Pose,
    open: f64,
    optics: &Optics,
    seed: u64,
) -> Rendered {
    let (w, h) = (camera.width, camera.height);
    let shaded = per_pixel(w, h, ([0f32; 3], f32::INFINITY), |i| {
        let (hit, surface) = hit_surface(airway, rays, pose, open, optics.fov_circle, w, i)?;
        let (t, ray, dw, n) = (hit.t_mm, hit.ray, hit.dir, hit.normal);
        // Outward normal n; the light sits at the camera, so n·ωi = n·d.
        // (A bubble's or the epiglottis's normal faces the camera: n·d < 0.)
        let n_dot_l = match surface {
            Surface::Wall => (n[0] * dw[0] + n[1] * dw[1] + n[2] * dw[2]).max(0.0),
            _ => (-(n[0] * dw[0] + n[1] * dw[1] + n[2] * dw[2])).max(0.0),
        };
        let cos_psi = ray[2];
        let e = optics.light.linear(t.max(0.5), cos_psi, 1.0);
        let (alb, specular, shininess) = material(airway, &hit, surface, open, optics);
        let spec = specular * n_dot_l.powf(shininess) * e * std::f64::consts::PI;
        let l = alb.map(|a| (a * n_dot_l * e + spec) as f32);
        Some((l, hit.z_mm as f32))
    });
    let (linear, depth): (Vec<[f32; 3]>, Vec<f32>) = shaded.into_iter().unzip();
    // Auto-exposure: the 98th percentile of the brightest channel maps to 0.85 before gamma.
    let mut peaks: Vec<f32> =
        linear.iter().map(|l| l[0].max(l[1]).max(l[2])).filter(|&v| v > 0.0).collect();
    let gain = if peaks.is_empty() {
        1.0
    } else {
        let k = ((peaks.len() as f64 * 0.98) as usize).min(peaks.len() - 1);
        let (_, p98, _) = peaks.select_nth_unstable_by(k, f32::total_cmp);
        0.85 / f64::from(*p98).max(1e-12)
    };
    let mut rng = Rng::new(seed);
    let mut frame = RgbFrame::filled(w, h, [0, 0, 0]);
    for (i, l) in linear.iter().enumerate() {
        let mut px = [0u8; 3];
        for c in 0..3 {
            let y =
                optics.light.response(f64::from(l[c]) * gain) * 255.0 + optics.noise * rng.normal();
            px[c] = y.round().clamp(0.0, 255.0) as u8;
        }
        frame.data[i * 3..i * 3 + 3].copy_from_slice(&px);
    }
    if let Some([cx, cy, r]) = optics.fov_circle {
        overlay_text(&mut frame, cx, cy, r);
    }
    Rendered { frame, depth }
}

/// Draws bright bars in the top-left corner outside the FOV, like a recorder's text overlay
/// (the border is geometry: every renderer draws the same one).
pub fn overlay_text(frame: &mut RgbFrame, cx: f64, cy: f64, r: f64) {
    let (w, h) = (frame.width, frame.height);
    for y in (h / 40).max(1)..(h / 40).max(1) + (h / 30).max(3) {
        for x in (w / 60).max(1)..w / 4 {
            let outside = (x as f64 - cx).hypot(y as f64 - cy) > r + 3.0;
            if outside && (x / 3) % 3 != 2 {
                frame.set(x, y, [235, 235, 235]);
            }
        }
    }
}
