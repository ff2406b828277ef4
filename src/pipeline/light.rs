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

/// How far the scope's light may plausibly be from the declared
/// [`LightParams`]: the range that the uncertainty interval re-measures over
/// (every corner of it). A calibration can state its own, narrower range
/// (`calib.json`, `light.range`); without one it is [`LightRange::UNCALIBRATED`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightRange {
    /// The response exponents at the ends of the range.
    pub gamma: [f64; 2],
    /// The spot's μ at the ends of the range, as factors of the declared μ.
    pub spot_mu_factors: [f64; 2],
    /// The largest extra dimming at the edge of the view, in [0, 1) (0: the
    /// lens as declared).
    pub edge_falloff: f64,
}

impl LightRange {
    /// The range of a scope whose light was never measured, fixed from physics
    /// and the literature (`workflow::uncertainty` gives the reasons): γ
    /// 1.8–2.6, μ ±40 %, up to 35 % extra fall-off at the view's edge.
    pub const UNCALIBRATED: Self =
        Self { gamma: [1.8, 2.6], spot_mu_factors: [0.6, 1.4], edge_falloff: 0.35 };

    /// The extra vignetting exponent k with cos(α_edge)^k = 1 − `edge_falloff`,
    /// at the view's edge half-angle `edge_half_angle` (radians).
    pub fn edge_vignetting_k(&self, edge_half_angle: f64) -> f64 {
        let cos_edge = edge_half_angle.cos().clamp(1e-3, 1.0 - 1e-9);
        (1.0 - self.edge_falloff).ln() / cos_edge.ln()
    }

    /// Why the range cannot be used with `declared`, if it cannot: the ends of
    /// each parameter must be finite and in order, the declared γ and μ (factor
    /// 1) inside them, and the fall-off in [0, 1).
    pub fn check(&self, declared: &LightParams) -> Result<(), String> {
        let [g0, g1] = self.gamma;
        let [f0, f1] = self.spot_mu_factors;
        let finite = [g0, g1, f0, f1, self.edge_falloff].iter().all(|x| x.is_finite());
        if !finite {
            return Err("'light.range' needs finite values".into());
        }
        if !(0.0 < g0 && g0 <= declared.gamma && declared.gamma <= g1) {
            return Err(format!(
                "'light.range.gamma' [{g0}, {g1}] must be [low, high] with 0 < low ≤ the declared gamma {} ≤ high",
                declared.gamma
            ));
        }
        if !(0.0 < f0 && f0 <= 1.0 && 1.0 <= f1) {
            return Err(format!(
                "'light.range.spot_mu_factors' [{f0}, {f1}] must be [low, high] with 0 < low ≤ 1 ≤ high (factors of the declared spot_mu)"
            ));
        }
        if !(0.0..1.0).contains(&self.edge_falloff) {
            return Err(format!(
                "'light.range.edge_falloff' must be in [0, 1) (a share of the edge's brightness), got {}",
                self.edge_falloff
            ));
        }
        Ok(())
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
