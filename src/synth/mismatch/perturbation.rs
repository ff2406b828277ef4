//! The knobs of a mismatch phantom's photometry, and the perturbations they name.

use serde::Serialize;

use super::super::airway::Airway;

/// One photometric perturbation, for grouping results.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// The lens fall-off polynomial 1 − a r² − b r⁴.
    Falloff,
    /// μ of the spotlight off the declared 2.767.
    SpotMu,
    /// γ of the response off the declared 2.2.
    Gamma,
    /// Specular strength or exponent off the default lobe.
    Specular,
    /// One bounce of inter-reflection.
    Interreflection,
    /// Sub-surface blur.
    Subsurface,
    /// Stronger albedo texture.
    Texture,
    /// Low-bitrate H.264.
    H264,
}

impl Kind {
    /// Every perturbation, in table order.
    pub const ALL: [Kind; 8] = [
        Kind::Falloff,
        Kind::SpotMu,
        Kind::Gamma,
        Kind::Specular,
        Kind::Interreflection,
        Kind::Subsurface,
        Kind::Texture,
        Kind::H264,
    ];

    /// The name used in tables and in `gt.json`.
    pub fn name(&self) -> &'static str {
        match self {
            Kind::Falloff => "falloff",
            Kind::SpotMu => "spot_mu",
            Kind::Gamma => "gamma",
            Kind::Specular => "specular",
            Kind::Interreflection => "interreflection",
            Kind::Subsurface => "subsurface",
            Kind::Texture => "texture",
            Kind::H264 => "h264",
        }
    }
}

/// The μ every phantom's `calib.json` declares (the calibration example).
pub const DECLARED_SPOT_MU: f64 = 2.767;
/// The γ every phantom's `calib.json` declares.
pub const DECLARED_GAMMA: f64 = 2.2;
/// The default specular strength k_s and exponent n.
pub const BASE_SPECULAR: f64 = 0.12;
pub const BASE_SHININESS: f64 = 30.0;
/// The H.264 quantiser of the test phantoms (and of a clean mismatch case).
pub const BASE_MAX_QP: u8 = 30;
/// The mucosa's mean albedo (linear RGB), about which texture is scaled.
const MUCOSA_MEAN: [f64; 3] = [0.663, 0.34, 0.306];

/// The photometric truth of a mismatch phantom. The default perturbs nothing:
/// it is the declared calibration, the default lobe, no bounce, blur or
/// extra texture, and the test phantoms' H.264 quantiser.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Perturbation {
    /// μ_true of the spotlight's exp(−μ (1 − cos ψ)).
    pub spot_mu: f64,
    /// (a, b) of the lens fall-off 1 − a r² − b r⁴ (r = 1 at the visible edge).
    pub falloff: [f64; 2],
    /// γ_true of the response.
    pub gamma: f64,
    /// Multiplies the default specular strength (0 = matte).
    pub specular_scale: f64,
    /// The lobe's exponent n of (cos θ)^n.
    pub shininess: f64,
    /// Scales the one-bounce inter-reflection (0 = none, 1 = one physical bounce).
    pub interreflection: f64,
    /// σ of the sub-surface blur, pixels (0 = none).
    pub subsurface_px: f64,
    /// Scales the albedo's variation about the mucosa's mean (1 = the airway's own).
    pub texture_scale: f64,
    /// The largest H.264 quantiser of `video.mp4`.
    pub h264_max_qp: u8,
}

impl Default for Perturbation {
    fn default() -> Self {
        Self {
            spot_mu: DECLARED_SPOT_MU,
            falloff: [0.0, 0.0],
            gamma: DECLARED_GAMMA,
            specular_scale: 1.0,
            shininess: BASE_SHININESS,
            interreflection: 0.0,
            subsurface_px: 0.0,
            texture_scale: 1.0,
            h264_max_qp: BASE_MAX_QP,
        }
    }
}

impl Perturbation {
    /// The perturbations this differs from the default by, in [`Kind::ALL`] order.
    pub fn kinds(&self) -> Vec<Kind> {
        let d = Self::default();
        let differs = |k: &Kind| match k {
            Kind::Falloff => self.falloff != d.falloff,
            Kind::SpotMu => self.spot_mu != d.spot_mu,
            Kind::Gamma => self.gamma != d.gamma,
            Kind::Specular => {
                self.specular_scale != d.specular_scale || self.shininess != d.shininess
            }
            Kind::Interreflection => self.interreflection != d.interreflection,
            Kind::Subsurface => self.subsurface_px != d.subsurface_px,
            Kind::Texture => self.texture_scale != d.texture_scale,
            Kind::H264 => self.h264_max_qp != d.h264_max_qp,
        };
        Kind::ALL.iter().copied().filter(differs).collect()
    }

    /// The lens fall-off at normalised image radius `r`: max(1 − a r² − b r⁴, 0.05).
    pub fn lens_falloff(&self, r: f64) -> f64 {
        let r2 = r * r;
        (1.0 - self.falloff[0] * r2 - self.falloff[1] * r2 * r2).max(0.05)
    }

    /// The spotlight's angular fall-off S(ψ) = exp(−μ_true (1 − cos ψ)), 0 behind the scope.
    pub fn spot(&self, cos_psi: f64) -> f64 {
        if cos_psi <= 0.0 { 0.0 } else { (-self.spot_mu * (1.0 - cos_psi)).exp() }
    }

    /// The wall's albedo at `p` with its variation scaled by `texture_scale`, in [0.02, 0.98].
    pub fn albedo(&self, airway: &Airway, p: [f64; 3], open: f64) -> [f64; 3] {
        let own = airway.albedo(p, open);
        let mut out = [0.0; 3];
        for ((o, a), m) in out.iter_mut().zip(own).zip(MUCOSA_MEAN) {
            *o = (m + self.texture_scale * (a - m)).clamp(0.02, 0.98);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_perturbs_nothing_and_kinds_name_what_changed() {
        assert!(Perturbation::default().kinds().is_empty());
        let p = Perturbation { gamma: 2.6, h264_max_qp: 46, ..Perturbation::default() };
        assert_eq!(p.kinds(), vec![Kind::Gamma, Kind::H264]);
    }

    #[test]
    fn falloff_reaches_its_coefficients_at_the_edge() {
        let p = Perturbation { falloff: [0.25, 0.1], ..Perturbation::default() };
        assert!((p.lens_falloff(1.0) - 0.65).abs() < 1e-12);
        assert_eq!(p.lens_falloff(0.0), 1.0);
    }
}
