//! Depth from a single frame, behind one trait (paper §3.3, METHOD step 2).
//!
//! The default is a training-free inversion of the METHOD light model. The
//! sensor sees, for a wall point at distance d along the ray r (unit, camera
//! frame), with incidence cosine cos θ = n·ωi and ray angle ψ from the axis
//! (cos ψ = r_z):
//!
//! I = (g · ρ/π · exp(−μ(1 − cos ψ)) · V(ψ) · cos θ / d²)^(1/γ)
//!
//! so, up to the unknown scale √(g ρ/π),
//!
//! d = √( exp(−μ(1 − cos ψ)) · V(ψ) · cos θ / I^γ ),   z = d · cos ψ.
//!
//! cos θ depends on the surface, which depends on d. Setting cos θ = 1 (the
//! closed form, [`Cosine::One`]) inflates the depth of a wall seen at a grazing
//! angle by 1/√cos θ: on a tube seen from its axis by 1/√sin ψ, which turns a
//! straight airway into a funnel and has been measured to collapse PSA. The
//! default ([`Cosine::Solved`]) solves for cos θ from the depth's own gradient,
//! cos θ = 1/√(1 + |∇_S ln d|²), by near-light shape from shading: an eikonal
//! equation propagated from the rim of the view inwards (see [`super::sfs`] for
//! the equations and why it is stable in that direction). On a frame twice
//! [`SOLVE_WIDTH`] wide or more the equation is solved on blocks of pixels
//! (at least that many across) and its solution read back at every pixel: the
//! front's cost falls with the square of the block's side, and the depth and
//! PSA stay within the figures the README gives.
//!
//! Albedo: the red channel is used, where haemoglobin's vessels and the whiter
//! cords differ least from the mucosa; a median filter removes thin vessels that
//! remain. Pixels at or above the saturation level (specular highlights) carry no
//! depth and are filled from their neighbours. Pixels darker than the noise
//! floor are the far lumen: they get no depth (NaN).

use super::camera::Camera;
use super::filter::{box_blur, fill_holes};
use super::fov::FovMask;
use super::frame::RgbFrame;
use super::light::LightParams;
use super::median::median5;
use super::sfs;
use std::sync::Arc;

/// A z-depth map in relative units (up to scale); NaN where no depth is known.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthMap {
    pub width: usize,
    pub height: usize,
    pub z: Vec<f32>,
}

impl DepthMap {
    pub fn get(&self, x: usize, y: usize) -> Option<f32> {
        if x >= self.width || y >= self.height {
            return None;
        }
        self.z.get(y * self.width + x).copied().filter(|v| v.is_finite())
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DepthError {
    #[error("frame of {got_w}x{got_h} does not match the camera's {want_w}x{want_h}")]
    SizeMismatch { got_w: usize, got_h: usize, want_w: usize, want_h: usize },
    #[error("the depth model returned {what}")]
    BadOutput { what: String },
    #[error("the depth model failed: {0}")]
    Model(String),
}

/// Checks that a frame, the camera and the FOV mask agree in size, and that the
/// frame holds its pixels: the precondition of every [`DepthEstimator`].
///
/// # Errors
/// [`DepthError::SizeMismatch`] naming the frame's and the camera's sizes.
pub fn check_sizes(frame: &RgbFrame, camera: &Camera, fov: &FovMask) -> Result<(), DepthError> {
    let (w, h) = (frame.width, frame.height);
    if (w, h) != (camera.width, camera.height)
        || (w, h) != (fov.width, fov.height)
        || frame.data.len() != w * h * 3
        || w == 0
        || h == 0
    {
        return Err(DepthError::SizeMismatch {
            got_w: w,
            got_h: h,
            want_w: camera.width,
            want_h: camera.height,
        });
    }
    Ok(())
}

/// Anything that maps a frame to an up-to-scale z-depth map.
pub trait DepthEstimator: Send {
    /// A short description for reports, e.g. "photometric" or "model.onnx (tract)".
    fn name(&self) -> String;

    /// Estimates z-depth for `frame`, seen through `camera`, inside `fov`.
    ///
    /// # Errors
    /// [`DepthError`] when sizes disagree or a model misbehaves.
    fn estimate(
        &mut self,
        frame: &RgbFrame,
        camera: &Camera,
        fov: &FovMask,
    ) -> Result<DepthMap, DepthError>;

    /// An independent copy for another thread, when the estimator can make one
    /// cheaply; `None` keeps the work on this one.
    fn fork(&self) -> Option<Box<dyn DepthEstimator>> {
        None
    }
}

/// How [`Photometric`] handles the incidence cosine cos θ = n·ωi.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cosine {
    /// cos θ = 1: the naive closed form d = 1/√q.
    One,
    /// cos θ solved from the depth's gradient by near-light shape from shading.
    Solved,
}

/// The training-free photometric estimator.
#[derive(Clone, Debug)]
pub struct Photometric {
    pub light: LightParams,
    /// 8-bit level at or above which a pixel is saturated.
    pub saturation: u8,
    /// 8-bit level below which a pixel is noise (the far lumen).
    pub dark_floor: u8,
    /// How the incidence cosine cos θ is handled.
    pub cosine: Cosine,
    /// Relative red albedo from chromaticity: ρ_R ∝ (G/R)^k in linear RGB, where
    /// shading cancels. Whiter tissue (cords, cartilage rings) has a higher G/R
    /// and a higher red albedo; vessels a lower one. 0 turns it off.
    pub albedo_exponent: f64,
    /// The cosine is solved on a grid of at least this many cells across: on
    /// the pixels themselves up to twice this width, else on blocks of
    /// ⌊width / solve_width⌋² pixels ([`SOLVE_WIDTH`] by default).
    pub solve_width: usize,
    /// What depends only on the camera and the light, kept from frame to frame.
    view: Option<Arc<View>>,
}

/// The default [`Photometric::solve_width`]. The cosine is a property of the
/// surface's orientation, smooth but at the lip; a grid 320 cells across
/// samples the view every 0.35° (110° pinhole), and solving it on the pixels
/// of a 640×512 frame instead changes PSA by under a point on the phantoms
/// at over twice the cost (see the README's figures).
pub const SOLVE_WIDTH: usize = 320;

/// The per-pixel terms of the inversion that depend only on the camera and the
/// light: the same for every frame of a video, so computed once.
#[derive(Debug)]
struct View {
    camera: Camera,
    light: LightParams,
    /// Rays and their neighbour angles (the camera's alone: shared by the
    /// views of one camera under other lights).
    grid: Arc<sfs::Grid>,
    /// I^γ of every 8-bit level.
    linear: [f64; 256],
    /// spot(ψ)·V(ψ) of every pixel.
    falloff: Vec<f64>,
    /// The grid the cosine is solved on, where coarser than the pixels.
    coarse: Option<Arc<Coarse>>,
}

impl View {
    /// The view of `camera` under `light`, with the grid of `same_camera` when
    /// that view is of this camera too.
    fn new(camera: &Camera, light: LightParams, factor: usize, same_camera: Option<&View>) -> Self {
        let grid = match same_camera {
            Some(v) if v.camera == *camera => Arc::clone(&v.grid),
            _ => {
                let rays: Vec<[f32; 3]> = camera
                    .rays()
                    .iter()
                    .map(|r| {
                        let r = r.unwrap_or([0.0, 0.0, 1.0]);
                        [r[0] as f32, r[1] as f32, r[2] as f32]
                    })
                    .collect();
                Arc::new(sfs::Grid::new(camera.width, camera.height, rays))
            }
        };
        let falloff = grid
            .rays
            .iter()
            .map(|r| {
                let cos_psi = f64::from(r[2]);
                light.spot(cos_psi) * light.vignetting(cos_psi)
            })
            .collect();
        let linear = std::array::from_fn(|v| light.inverse_response(v as f64 / 255.0));
        let coarse = match same_camera {
            Some(v) if v.camera == *camera && v.factor() == factor => v.coarse.clone(),
            _ => (factor > 1).then(|| Arc::new(Coarse::new(&grid, factor))),
        };
        Self { camera: *camera, light, grid, linear, falloff, coarse }
    }

    /// The side of the blocks the cosine is solved on (1: the pixels).
    fn factor(&self) -> usize {
        self.coarse.as_ref().map_or(1, |c| c.factor)
    }
}

impl Photometric {
    pub fn new(light: LightParams) -> Self {
        Self {
            light,
            saturation: 250,
            dark_floor: 6,
            cosine: Cosine::Solved,
            albedo_exponent: 0.45,
            solve_width: SOLVE_WIDTH,
            view: None,
        }
    }

    /// The naive closed form (cos θ = 1, no albedo correction), for comparison.
    pub fn closed_form(light: LightParams) -> Self {
        Self { cosine: Cosine::One, albedo_exponent: 0.0, ..Self::new(light) }
    }

    /// The estimator with its per-camera terms computed now rather than at the
    /// first frame, for [`Self::with_light`] to share.
    #[must_use]
    pub fn for_camera(light: LightParams, camera: &Camera) -> Self {
        let mut est = Self::new(light);
        est.view(camera);
        est
    }

    /// The same estimator under another light model. Once this one has seen a
    /// frame (or was made [`Self::for_camera`]), the other shares the camera's
    /// rays and their angles instead of computing them again (13 ms at 640×512),
    /// and under the same light the whole view.
    #[must_use]
    pub fn with_light(&self, light: LightParams) -> Self {
        let view = self.view.as_ref().map(|v| {
            if v.light == light {
                Arc::clone(v)
            } else {
                Arc::new(View::new(&v.camera, light, v.factor(), Some(v)))
            }
        });
        Self { light, view, ..self.clone() }
    }

    fn view(&mut self, camera: &Camera) -> Arc<View> {
        let factor = (camera.width / self.solve_width.max(1)).max(1);
        match &self.view {
            Some(v) if v.camera == *camera && v.light == self.light && v.factor() == factor => {
                Arc::clone(v)
            }
            _ => {
                let v = Arc::new(View::new(camera, self.light, factor, self.view.as_deref()));
                self.view = Some(Arc::clone(&v));
                v
            }
        }
    }
}

/// Divides q by the relative red albedo (G/R / median G/R)^k, with G/R taken in
/// linear RGB over a 5×5 neighbourhood (noise in the dark green channel).
fn correct_albedo(frame: &RgbFrame, fov: &FovMask, linear: &[f64; 256], k: f64, q: &mut [f32]) {
    let (w, h) = (frame.width, frame.height);
    let lin = |v: u8| linear[usize::from(v)] as f32;
    let (mut r, mut g) = (vec![f32::NAN; w * h], vec![f32::NAN; w * h]);
    for y in 0..h {
        for x in fov.xs(y) {
            let i = y * w + x;
            if q[i].is_finite() {
                r[i] = lin(frame.data[i * 3]);
                g[i] = lin(frame.data[i * 3 + 1]);
            }
        }
    }
    let (r, g) = (box_blur(w, h, &r, 2), box_blur(w, h, &g, 2));
    let ratio: Vec<f32> = r
        .iter()
        .zip(&g)
        .map(|(&r, &g)| if r > 0.0 && g > 0.0 { g / r } else { f32::NAN })
        .collect();
    let mut sorted: Vec<f32> = ratio.iter().copied().filter(|v| v.is_finite()).collect();
    if sorted.is_empty() {
        return;
    }
    let mid = sorted.len() / 2;
    let (_, median, _) = sorted.select_nth_unstable_by(mid, f32::total_cmp);
    let median = *median;
    // In f32: q is f32, and the power of a blurred chromaticity needs no more.
    let k = k as f32;
    for (qi, &c) in q.iter_mut().zip(&ratio) {
        if qi.is_finite() && c.is_finite() {
            *qi /= (c / median).powf(k);
        }
    }
}

/// The lumen axis: the mean ray through the darkest 1 % of the field of view.
fn lumen_axis(frame: &RgbFrame, fov: &FovMask, rays: &[[f32; 3]]) -> Option<[f32; 3]> {
    let w = frame.width;
    let mut hist = [0u64; 256];
    let mut total = 0u64;
    for y in 0..frame.height {
        for x in fov.xs(y) {
            hist[usize::from(frame.data[(y * w + x) * 3])] += 1;
            total += 1;
        }
    }
    let mut level = 0usize;
    let mut acc = 0u64;
    while level < 255 && acc + hist[level] < total / 100 {
        acc += hist[level];
        level += 1;
    }
    let mut s = [0f64; 3];
    for y in 0..frame.height {
        for x in fov.xs(y) {
            if usize::from(frame.data[(y * w + x) * 3]) <= level {
                let r = rays[y * w + x];
                for k in 0..3 {
                    s[k] += f64::from(r[k]);
                }
            }
        }
    }
    let n = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
    (n > 0.0).then(|| [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32])
}

/// The closed form `closed` of a pixel on `ray` under the tube prior
/// cos θ = sin(angle to the lumen `axis`), clamped to [0.2, 1].
fn tube_prior(ray: [f32; 3], axis: [f32; 3], closed: f32) -> f32 {
    let c = (ray[0] * axis[0] + ray[1] * axis[1] + ray[2] * axis[2]).clamp(-1.0, 1.0);
    closed + 0.5 * (1.0 - c * c).sqrt().clamp(0.2, 1.0).ln()
}

/// Replaces the closed form's ln d = −½ ln q by the shape-from-shading solution
/// ([`super::sfs`]) on `grid`, started on the rim of `inside` with the tube
/// prior cos θ = sin(angle to the lumen `axis`), clamped to [0.2, 1].
fn solve_cosine(grid: &sfs::Grid, inside: &[bool], axis: [f32; 3], closed: &[f32]) -> Vec<f32> {
    let (w, h) = (grid.width, grid.height);
    let rays = &grid.rays;
    let log_q: Vec<f32> = closed.iter().map(|&d| -2.0 * d).collect();
    let tube = |i: usize| tube_prior(rays[i], axis, closed[i]);
    let mut seeds = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if !inside[i] {
                continue;
            }
            let rim = x == 0
                || x + 1 == w
                || y == 0
                || y + 1 == h
                || !inside[i - 1]
                || !inside[i + 1]
                || !inside[i - w]
                || !inside[i + w];
            if rim && closed[i].is_finite() {
                seeds.push((i, tube(i)));
            }
        }
    }
    let mut out = sfs::propagate(grid, &log_q, &seeds);
    // Islands the front cannot reach (walled in by the dark lumen) keep the tube prior.
    for (i, v) in out.iter_mut().enumerate() {
        if v.is_nan() && closed[i].is_finite() {
            *v = tube(i);
        }
    }
    out
}

/// The grid the cosine is solved on at `factor`× fewer cells a side than the
/// frame has pixels: each cell a block of factor×factor pixels (fewer at the
/// right and lower edges), its ray the block's mean ray.
#[derive(Debug)]
struct Coarse {
    factor: usize,
    grid: sfs::Grid,
}

impl Coarse {
    fn new(fine: &sfs::Grid, factor: usize) -> Self {
        let (w, h) = (fine.width, fine.height);
        let cw = w.div_ceil(factor);
        let mut rays = vec![[0f32; 3]; cw * h.div_ceil(factor)];
        for (i, r) in fine.rays.iter().enumerate().take(w * h) {
            let c = &mut rays[(i / w / factor) * cw + i % w / factor];
            for k in 0..3 {
                c[k] += r[k];
            }
        }
        for r in &mut rays {
            let n = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
            if n > 0.0 {
                r.iter_mut().for_each(|v| *v /= n);
            }
        }
        Self { factor, grid: sfs::Grid::new(cw, h.div_ceil(factor), rays) }
    }

    /// [`solve_cosine`] on the cells, and its solution read back at every
    /// pixel that has a closed form, bilinear between the centres of the cells
    /// that have one. A cell is inside the FOV where half its pixels are, and
    /// has the mean closed form of its pixels where half of those inside have
    /// one. A pixel with no such cell around keeps its closed form under the
    /// tube prior (`rays`: the pixels' own).
    ///
    /// It is the solution that is interpolated, not a correction to the
    /// pixels' closed form: the solution integrates the brightness's slope and
    /// is smooth where the surface is, while the closed form carries each
    /// pixel's noise. (Adding a coarse ½ ln cos θ to the closed form made the
    /// sections of a healthy 640×512 phantom ragged, and it read PSA 4.5
    /// instead of 0.2.)
    fn solve(&self, fov: &FovMask, rays: &[[f32; 3]], axis: [f32; 3], closed: &[f32]) -> Vec<f32> {
        let f = self.factor;
        let (w, h) = (fov.width, fov.height);
        let (cw, ch) = (self.grid.width, self.grid.height);
        // Per cell: pixels inside, pixels with a closed form, their sum.
        let mut count = vec![(0u32, 0u32, 0f64); cw * ch];
        for y in 0..h {
            for x in fov.xs(y) {
                let c = &mut count[(y / f) * cw + x / f];
                c.0 += 1;
                let v = closed[y * w + x];
                if v.is_finite() {
                    c.1 += 1;
                    c.2 += f64::from(v);
                }
            }
        }
        // A block's pixels: f a side, fewer in the last column and row.
        let side = |c: usize, n: usize| f.min(n - c * f);
        let inside: Vec<bool> = (0..cw * ch)
            .map(|c| 2 * count[c].0 as usize >= side(c % cw, w) * side(c / cw, h))
            .collect();
        let cells: Vec<f32> = count
            .iter()
            .zip(&inside)
            .map(|(&(n_in, n, sum), &inside)| {
                if inside && n > 0 && 2 * n >= n_in {
                    (sum / f64::from(n)) as f32
                } else {
                    f32::NAN
                }
            })
            .collect();
        let solved = solve_cosine(&self.grid, &inside, axis, &cells);
        let mut out = vec![f32::NAN; w * h];
        // Pixel x lies at (x − (f − 1)/2) / f in cell centres.
        let centre = |x: usize, n: usize| {
            let u = ((x as f32 - (f as f32 - 1.0) / 2.0) / f as f32).clamp(0.0, (n - 1) as f32);
            let c0 = u as usize;
            (c0, (c0 + 1).min(n - 1), u - c0 as f32)
        };
        for y in 0..h {
            let (y0, y1, ty) = centre(y, ch);
            for x in fov.xs(y) {
                let i = y * w + x;
                if !closed[i].is_finite() {
                    continue;
                }
                let (x0, x1, tx) = centre(x, cw);
                let (mut sum, mut weight) = (0f32, 0f32);
                for (c, wt) in [
                    (y0 * cw + x0, (1.0 - tx) * (1.0 - ty)),
                    (y0 * cw + x1, tx * (1.0 - ty)),
                    (y1 * cw + x0, (1.0 - tx) * ty),
                    (y1 * cw + x1, tx * ty),
                ] {
                    if solved[c].is_finite() && wt > 0.0 {
                        sum += wt * solved[c];
                        weight += wt;
                    }
                }
                out[i] =
                    if weight > 0.0 { sum / weight } else { tube_prior(rays[i], axis, closed[i]) };
            }
        }
        out
    }
}

impl DepthEstimator for Photometric {
    /// Which inversion, and once a frame has been seen, the blocks its
    /// cosine was solved on where they are larger than a pixel.
    fn name(&self) -> String {
        match self.cosine {
            Cosine::One => "photometric (closed form)".into(),
            Cosine::Solved => match self.view.as_ref().map_or(1, |v| v.factor()) {
                1 => "photometric (shape from shading)".into(),
                f => format!("photometric (shape from shading on {f}×{f}-pixel blocks)"),
            },
        }
    }

    fn fork(&self) -> Option<Box<dyn DepthEstimator>> {
        Some(Box::new(self.clone()))
    }

    fn estimate(
        &mut self,
        frame: &RgbFrame,
        camera: &Camera,
        fov: &FovMask,
    ) -> Result<DepthMap, DepthError> {
        check_sizes(frame, camera, fov)?;
        let (w, h) = (frame.width, frame.height);
        let (sat, floor) = (self.saturation, self.dark_floor);
        let view = self.view(camera);
        let rays = &view.grid.rays;
        // Linear radiance of the red channel, corrected for the spotlight and vignetting:
        // q = I^γ / (spot(ψ) V(ψ)), so that d = √(cos θ / q).
        let mut q = vec![f32::NAN; w * h];
        let mut saturated = vec![false; w * h];
        for y in 0..h {
            for x in fov.xs(y) {
                let i = y * w + x;
                let red = frame.data[i * 3];
                if red >= sat {
                    saturated[i] = true;
                    continue;
                }
                if red < floor {
                    continue;
                }
                q[i] = (view.linear[usize::from(red)] / view.falloff[i]) as f32;
            }
        }
        if self.albedo_exponent != 0.0 {
            correct_albedo(frame, fov, &view.linear, self.albedo_exponent, &mut q);
        }
        // The closed form d = 1/√q (cos θ = 1), highlights filled, then filtered.
        let mut logd: Vec<f32> = q
            .iter()
            .map(|&v| if v > 0.0 && v.is_finite() { -0.5 * v.ln() } else { f32::NAN })
            .collect();
        fill_holes(w, h, &mut logd, &saturated);
        median5(w, h, &mut logd);
        if self.cosine == Cosine::Solved {
            let axis = lumen_axis(frame, fov, rays).unwrap_or([0.0, 0.0, 1.0]);
            logd = match &view.coarse {
                Some(c) => c.solve(fov, rays, axis, &logd),
                None => solve_cosine(&view.grid, &fov.to_bitmap(), axis, &logd),
            };
        }
        let z = logd
            .iter()
            .zip(rays)
            .map(|(&l, r)| if l.is_finite() { l.exp() * r[2] } else { f32::NAN })
            .collect();
        Ok(DepthMap { width: w, height: h, z })
    }
}

/// The paper's shorthand I ≈ (1/d²)^(1/γ), inverted per pixel:
/// d = max(I, 1/255)^(−γ/2), with I the red channel in [0, 1].
/// The committed test ONNX model computes exactly this.
pub fn shorthand_depth(red01: f32, gamma: f32) -> f32 {
    red01.max(1.0 / 255.0).powf(-0.5 * gamma)
}

/// Checks a model's depth for NaN, infinite, negative or constant values inside the FOV.
///
/// # Errors
/// [`DepthError::BadOutput`] saying what was wrong.
pub fn validate(depth: &DepthMap, fov: &FovMask) -> Result<(), DepthError> {
    let (mut lo, mut hi, mut bad) = (f32::INFINITY, f32::NEG_INFINITY, 0usize);
    for y in 0..depth.height {
        for x in fov.xs(y) {
            let v = depth.z[y * depth.width + x];
            if !v.is_finite() || v <= 0.0 {
                bad += 1;
            } else {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if bad > 0 {
        return Err(DepthError::BadOutput {
            what: format!(
                "{bad} NaN, infinite or non-positive depth values inside the field of view"
            ),
        });
    }
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return Err(DepthError::BadOutput { what: "a constant depth map".into() });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::camera::LensModel;

    fn camera(w: usize, h: usize) -> Camera {
        Camera {
            model: LensModel::Pinhole,
            width: w,
            height: h,
            fx: 30.0,
            fy: 30.0,
            cx: (w as f64 - 1.0) / 2.0,
            cy: (h as f64 - 1.0) / 2.0,
        }
    }

    /// Renders a tube of radius 1 seen from its axis with the light model (wall
    /// cos θ = sin ψ, d = 1/sin ψ), then checks the estimate's depth up to scale:
    /// the default solves cos θ, the closed form bends the tube into a funnel.
    #[test]
    fn recovers_a_tube_seen_from_its_axis() {
        let (w, h) = (96, 96);
        let cam = camera(w, h);
        let light = LightParams::default();
        let mut f = RgbFrame::filled(w, h, [0, 0, 0]);
        let mut truth = vec![f32::NAN; w * h];
        let mut sines = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let r = cam.unproject([x as f64, y as f64]).unwrap();
                let sin_psi = (1.0 - r[2] * r[2]).sqrt().max(1e-9);
                let d = 1.0 / sin_psi;
                let lin = 0.8 * light.spot(r[2]) * sin_psi / (d * d);
                let v = (light.response(lin) * 255.0).round() as u8;
                f.set(x, y, [v, v / 2, v / 2]);
                truth[y * w + x] = (d * r[2]) as f32;
                sines[y * w + x] = sin_psi;
            }
        }
        let fov = FovMask::full(w, h);
        // 90th-percentile relative error over walls 15°–35° off the axis, after scale alignment.
        let error = |est: &mut Photometric| {
            let d = est.estimate(&f, &cam, &fov).unwrap();
            let pairs: Vec<(f32, f32)> = (0..w * h)
                .filter(|&i| (0.26..0.57).contains(&sines[i]))
                .filter_map(|i| d.z[i].is_finite().then_some((d.z[i], truth[i])))
                .collect();
            let mut ratios: Vec<f32> = pairs.iter().map(|(e, t)| t / e).collect();
            ratios.sort_by(f32::total_cmp);
            let s = ratios[ratios.len() / 2];
            let mut errs: Vec<f32> = pairs.iter().map(|(e, t)| (e * s - t).abs() / t).collect();
            errs.sort_by(f32::total_cmp);
            errs[errs.len() * 9 / 10]
        };
        let solved = error(&mut Photometric::new(light));
        let naive = error(&mut Photometric::closed_form(light));
        assert!(solved < 0.04, "90th-percentile relative error {solved}");
        assert!(naive > 0.15, "the closed form should bend the tube: {naive}");
        // Solved on blocks of 2×2 and of 3×3 pixels (96 = 32·3: none partial),
        // and of 5×5 (the last row and column of blocks partial).
        for (cells, side) in [(48, 2), (32, 3), (19, 5)] {
            let mut est = Photometric { solve_width: cells, ..Photometric::new(light) };
            let coarse = error(&mut est);
            assert!(coarse < 0.04, "on {cells} cells across: 90th-percentile error {coarse}");
            assert!(
                est.name().ends_with(&format!("on {side}×{side}-pixel blocks)")),
                "{}",
                est.name()
            );
        }
        assert_eq!(Photometric::new(light).name(), "photometric (shape from shading)");
    }

    /// Another light through `with_light` shares the camera's grid and gives
    /// the depth a fresh estimator under that light gives, bit for bit.
    #[test]
    fn another_light_shares_the_grid_and_changes_nothing_else() {
        let (w, h) = (48, 40);
        let cam = camera(w, h);
        let fov = FovMask::full(w, h);
        let mut f = RgbFrame::filled(w, h, [0, 0, 0]);
        for y in 0..h {
            for x in 0..w {
                let v = (40 + (x * 3 + y * 2) % 180) as u8;
                f.set(x, y, [v, v / 2, v / 3]);
            }
        }
        let light = LightParams { gamma: 1.9, spot_mu: 1.7, ..LightParams::default() };
        let base = Photometric::for_camera(LightParams::default(), &cam);
        let mut shared = base.with_light(light);
        let grid = |e: &Photometric| Arc::clone(&e.view.as_ref().expect("a view").grid);
        assert!(Arc::ptr_eq(&grid(&base), &grid(&shared)));
        let a = shared.estimate(&f, &cam, &fov).unwrap();
        let b = Photometric::new(light).estimate(&f, &cam, &fov).unwrap();
        assert!(a.z.iter().filter(|v| v.is_finite()).count() > w * h / 2);
        assert!(a.z.iter().zip(&b.z).all(|(p, q)| p.to_bits() == q.to_bits()));
        assert!(Arc::ptr_eq(&grid(&base), &grid(&shared)), "estimating kept the shared grid");
        let same = base.with_light(LightParams::default());
        let view = |e: &Photometric| Arc::clone(e.view.as_ref().expect("a view"));
        assert!(Arc::ptr_eq(&view(&base), &view(&same)), "the same light shares the whole view");
    }

    #[test]
    fn saturated_pixels_are_filled_and_dark_pixels_have_no_depth() {
        let (w, h) = (32, 32);
        let mut f = RgbFrame::filled(w, h, [120, 60, 50]);
        f.set(10, 10, [255, 255, 255]);
        for y in 20..26 {
            for x in 20..26 {
                f.set(x, y, [1, 0, 0]);
            }
        }
        let d = Photometric::new(LightParams::default())
            .estimate(&f, &camera(w, h), &FovMask::full(w, h))
            .unwrap();
        assert!(d.get(10, 10).is_some(), "highlight filled from neighbours");
        assert!(d.get(22, 22).is_none(), "the dark lumen carries no depth");
    }

    #[test]
    fn validate_rejects_nan_and_constant_maps() {
        let fov = FovMask::full(4, 4);
        let mut d = DepthMap { width: 4, height: 4, z: (0..16).map(|i| 1.0 + i as f32).collect() };
        assert!(validate(&d, &fov).is_ok());
        d.z[3] = f32::NAN;
        assert!(validate(&d, &fov).unwrap_err().to_string().contains("NaN"));
        d.z = vec![2.0; 16];
        assert!(validate(&d, &fov).unwrap_err().to_string().contains("constant"));
        assert!(
            Photometric::new(LightParams::default())
                .estimate(&RgbFrame::filled(4, 4, [9, 9, 9]), &camera(5, 4), &FovMask::full(4, 4))
                .is_err()
        );
    }
}
