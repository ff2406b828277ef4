//! A mismatch suite: the phantom's geometry and camera path, shaded by a light
//! model of its own, with photometric perturbations that `calib.json` does not
//! declare (issue 12, deliverable 1).
//!
//! The phantom renderer ([`super::render`]) and the depth estimator share one
//! light model, so the phantom tests check an inverse crime: a renderer that
//! shares the inverse's code tests only the inversion. The shading here is
//! written apart from the estimator's light model and never calls it (a unit
//! test reads this folder's sources to make sure). Geometry is shared: the
//! [`Airway`](super::airway::Airway), [`Phantom::plan`] (poses, camera,
//! glottis opening, keyframe interval), [`render::hit`] for the ray casts and
//! [`super::noise`] for the seeded generator.
//!
//! What [`Perturbation`] changes, against what every phantom's `calib.json`
//! declares (γ = 2.2, μ = 2.767, no vignetting):
//!
//! * the spotlight's angular fall-off exp(−μ_true (1 − cos ψ)), μ_true off by ±40 %;
//! * a lens fall-off V(r) = 1 − a r² − b r⁴ in the normalised image radius r
//!   (not the cos^k the calibration can say), up to 35 % at the edge;
//! * the response I = x^(1/γ_true), γ_true in 1.8–2.6;
//! * the specular lobe's strength (×0–3) and exponent (broader, sharper);
//! * one bounce of inter-reflection inside the tube ([`bounce`]);
//! * a sub-surface blur of the linear radiance;
//! * a stronger albedo texture;
//! * low-bitrate H.264.
//!
//! [`suite()`] is the committed grid of cases; its two [`SeedSet`]s differ only in
//! the seeds (noise, tremor, texture).

pub mod bounce;
pub mod perturbation;
pub mod shade;
pub mod suite;

use std::path::Path;

use super::output::{self, OutputError, Written};
use super::{Phantom, SynthParams, render};
pub use perturbation::{Kind, Perturbation};
pub use suite::{SeedSet, SuiteCase, suite};

/// Renders frame `i` of `ph` with the mismatch shading of `pert`.
pub fn render_frame(
    ph: &Phantom,
    pert: &Perturbation,
    rays: &[Option<[f64; 3]>],
    i: usize,
) -> render::Rendered {
    let k = i.min(ph.poses.len().saturating_sub(1));
    let (pose, open) = (ph.poses.get(k), ph.opens.get(k).copied().unwrap_or(1.0));
    let Some(pose) = pose else {
        return render::Rendered {
            frame: crate::pipeline::frame::RgbFrame::filled(
                ph.camera.width,
                ph.camera.height,
                [0; 3],
            ),
            depth: vec![f32::INFINITY; ph.camera.width * ph.camera.height],
        };
    };
    let seed = ph.params.seed.wrapping_mul(0x2545_F491).wrapping_add(i as u64 ^ 0x5bd1);
    shade::frame(ph, pert, rays, pose, open, seed)
}

/// Renders and writes the phantom `params` shaded with `pert` to `out`, as
/// [`output::write`] does: `frames/`, `video.mp4` (H.264 at `pert.h264_max_qp`),
/// `calib.json` declaring the default light model (what the user's
/// calibration says, not the truth), `gt.json` with the same fields plus
/// `photometry` (the perturbation, the truth), and `depth/*.npy`.
///
/// # Errors
/// [`OutputError`] for invalid parameters or a file that could not be written.
pub fn write(
    out: &Path,
    params: &SynthParams,
    pert: &Perturbation,
    progress: &dyn Fn(usize, usize),
) -> Result<Written, OutputError> {
    let ph = Phantom::plan(params)?;
    let rays = render::rays(&ph.camera);
    let truth = serde_json::json!({
        "truth": pert,
        "perturbed": pert.kinds().iter().map(Kind::name).collect::<Vec<_>>(),
    });
    output::write_frames(
        out,
        &ph,
        pert.h264_max_qp,
        &|i| render_frame(&ph, pert, &rays, i),
        Some(("photometry", truth)),
        progress,
    )
}

/// The exact geometry seen at frame `k`: camera z-depth (mm, NaN where no wall
/// is hit or outside the FOV) and whether each pixel's wall point lies beyond
/// the stenosis's narrowest section (always `false` in a healthy airway).
#[derive(Clone, Debug, PartialEq)]
pub struct TrueDepth {
    pub z_mm: Vec<f32>,
    pub beyond_stenosis: Vec<bool>,
}

/// The exact depth of frame `k` of the phantom `params`, from the geometry alone.
///
/// # Errors
/// [`super::SynthError`] for invalid parameters.
pub fn true_depth(params: &SynthParams, k: usize) -> Result<TrueDepth, super::SynthError> {
    let ph = Phantom::plan(params)?;
    let rays = render::rays(&ph.camera);
    let k = k.min(ph.poses.len().saturating_sub(1));
    let (w, h) = (ph.camera.width, ph.camera.height);
    let beyond_z = ph.airway.stenosis.map(|_| ph.airway.stenosis_z());
    let (Some(pose), Some(&open)) = (ph.poses.get(k), ph.opens.get(k)) else {
        return Ok(TrueDepth { z_mm: vec![f32::NAN; w * h], beyond_stenosis: vec![false; w * h] });
    };
    let hits = render::per_pixel(w, h, (f32::NAN, false), |i| {
        let hit = render::hit(&ph.airway, &rays, pose, open, ph.optics.fov_circle, w, i)?;
        Some((hit.z_mm as f32, beyond_z.is_some_and(|z| hit.point[2] > z)))
    });
    let (z_mm, beyond_stenosis) = hits.into_iter().unzip();
    Ok(TrueDepth { z_mm, beyond_stenosis })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_shading_never_uses_the_estimators_light_model() {
        let sources = [
            include_str!("mod.rs"),
            include_str!("shade.rs"),
            include_str!("bounce.rs"),
            include_str!("perturbation.rs"),
            include_str!("suite.rs"),
        ];
        let needle = ["pipeline", "::light"].concat();
        let light_params = ["Light", "Params"].concat();
        for s in sources {
            assert!(!s.contains(&needle), "a mismatch source names the estimator's light model");
            assert!(!s.contains(&light_params), "a mismatch source names its parameters");
        }
    }
}
