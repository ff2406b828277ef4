//! The light model of the EndoMapper photometric calibration, which LightDepth
//! uses (METHOD step 2, "Light model").
//!
//! The light sits at the camera, its principal direction D along the optical
//! axis. For a surface point at distance d in direction L from the light:
//!
//! * radiance: E = σ0 · exp(−μ (1 − D·L)) / d²;
//! * Lambertian reflection: L_o = ρ/π · E · (n·ωi), with ωi = −L the direction to the light;
//! * vignetting V = cos(α)^k, α the angle between the ray and the optical axis;
//! * a per-frame gain g;
//! * response: I = (L_o · V · g)^(1/γ), γ = 2.2.
//!
//! The paper's shorthand is I ≈ (1/d²)^(1/γ).

use serde::{Deserialize, Serialize};

/// Photometric calibration parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LightParams {
    pub gamma: f64,
    /// μ of the spotlight's angular fall-off (calibration example: 2.767).
    pub spot_mu: f64,
    /// k of the cos(α)^k vignetting (0: none).
    pub vignetting_k: f64,
}

impl Default for LightParams {
    fn default() -> Self {
        Self { gamma: 2.2, spot_mu: 2.767, vignetting_k: 0.0 }
    }
}

impl LightParams {
    /// exp(−μ (1 − cos ψ)): the spotlight's angular fall-off.
    pub fn spot(&self, cos_psi: f64) -> f64 {
        (-self.spot_mu * (1.0 - cos_psi)).exp()
    }

    /// cos(α)^k.
    pub fn vignetting(&self, cos_alpha: f64) -> f64 {
        if self.vignetting_k == 0.0 { 1.0 } else { cos_alpha.max(0.0).powf(self.vignetting_k) }
    }

    /// Linear irradiance reaching the sensor for unit albedo and gain:
    /// spot(cos ψ) · cos(α)^k · (n·ωi) / (π d²), with ψ = α for a co-located light.
    pub fn linear(&self, d: f64, cos_psi: f64, n_dot_l: f64) -> f64 {
        self.spot(cos_psi) * self.vignetting(cos_psi) * n_dot_l.max(0.0)
            / (std::f64::consts::PI * d * d)
    }

    /// The camera response: (x)^(1/γ) for x in [0, 1], in [0, 1].
    pub fn response(&self, x: f64) -> f64 {
        x.clamp(0.0, 1.0).powf(1.0 / self.gamma)
    }

    /// The inverse response: y^γ.
    pub fn inverse_response(&self, y: f64) -> f64 {
        y.clamp(0.0, 1.0).powf(self.gamma)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn response_and_inverse_are_inverse() {
        let l = LightParams::default();
        for i in 0..=10 {
            let x = i as f64 / 10.0;
            assert!((l.inverse_response(l.response(x)) - x).abs() < 1e-12);
        }
    }

    #[test]
    fn irradiance_falls_with_square_of_distance() {
        let l = LightParams::default();
        let a = l.linear(10.0, 1.0, 1.0);
        let b = l.linear(20.0, 1.0, 1.0);
        assert!((a / b - 4.0).abs() < 1e-12);
        assert!(l.linear(10.0, 0.5, 1.0) < a);
        assert_eq!(l.linear(10.0, 1.0, -0.2), 0.0);
    }
}
