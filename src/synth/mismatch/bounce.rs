//! One bounce of inter-reflection inside the tube, approximated by a few
//! hundred wall patches.
//!
//! Light reflected once by the wall near the scope lands on the far walls,
//! which the direct light reaches weakly (1/d²): the bounce brightens the far
//! walls relative to the near ones, a distance-dependent error no calibration
//! declares.
//!
//! Approximation. Per frame, the wall ahead of the camera is cut into rings at
//! z_c + Δ_k, Δ_k = 0.6 · 1.32^k mm (k = 0..15, 0.6 to 39 mm: dense where the
//! direct light is strong), each split into 12 patches around the section's
//! ellipse. Patch j, at q_j with inward normal m_j and area A_j (arc × ring
//! width / sin of the wall's slope), is lit directly when the ray from the
//! camera reaches it unoccluded:
//! E_j = S(ψ_j) (m_j · ω_j) / d_j², and leaves with Lambertian radiance
//! L_j = ρ_j/π · E_j. A wall point p with inward normal n then receives
//!
//! E_bounce(p) = Σ_j L_j A_j (m_j · ŝ)(n · −ŝ) / max(|p − q_j|², A_j),  ŝ = (p − q_j)/|p − q_j|,
//!
//! the point-to-patch form factor, with the distance clamped at the patch's
//! size so that a patch next to p does not diverge. Occlusion between p and
//! the patches is ignored (the sections are convex; only the stenosis's fold
//! hides part of the wall), as are the patches behind the camera, which the
//! forward-facing light hardly reaches. Cost: at most 192 patches per pixel,
//! 13–21 ms more per 160×128 frame on two cores (about 25–40 ms on one) over
//! the 67 ms of the ray casts (`tests/mismatch.rs` prints it).

use super::super::airway::Airway;
use super::super::render::{Hit, Pose};
use super::perturbation::Perturbation;

/// Rings ahead of the camera and patches per ring.
pub const RINGS: usize = 16;
pub const PATCHES_PER_RING: usize = 12;

/// A lit wall patch: where it is, which way it faces (into the lumen), and
/// its radiance times area L_j A_j per colour channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Source {
    pub point: [f64; 3],
    pub normal_in: [f64; 3],
    pub radiance_area: [f64; 3],
    /// A_j, the clamp of the squared distance, mm².
    pub area_mm2: f64,
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Ramanujan's perimeter of an ellipse of semi-axes a, b.
fn perimeter(a: f64, b: f64) -> f64 {
    std::f64::consts::PI * (3.0 * (a + b) - ((3.0 * a + b) * (a + 3.0 * b)).sqrt())
}

/// The lit wall patches of the frame seen from `pose`.
pub fn sources(airway: &Airway, pert: &Perturbation, pose: &Pose, open: f64) -> Vec<Source> {
    let c = [pose.centre.x, pose.centre.y, pose.centre.z];
    let axis = pose.world_from_camera.column(2);
    let axis = [axis[0], axis[1], axis[2]];
    let ahead = |k: usize| 0.6 * 1.32f64.powi(k as i32);
    let mut out = Vec::with_capacity(RINGS * PATCHES_PER_RING);
    for k in 0..RINGS {
        let z = c[2] + ahead(k);
        if z > airway.end_z {
            break;
        }
        let lo = if k == 0 { 0.0 } else { 0.5 * (ahead(k - 1) + ahead(k)) };
        let width_mm = 0.5 * (ahead(k) + ahead(k + 1)) - lo;
        let s = airway.section(z, open);
        let arc_mm = perimeter(s.a, s.b) / PATCHES_PER_RING as f64;
        for m in 0..PATCHES_PER_RING {
            let phi =
                std::f64::consts::TAU * (m as f64 + 0.5 * (k % 2) as f64) / PATCHES_PER_RING as f64;
            let q = [s.cx + s.a * phi.cos(), s.cy + s.b * phi.sin(), z];
            let n_out = airway.normal(q, open);
            let slope = (1.0 - n_out[2] * n_out[2]).sqrt().max(0.2);
            let area_mm2 = arc_mm * width_mm / slope;
            let v = [q[0] - c[0], q[1] - c[1], q[2] - c[2]];
            let d = dot(v, v).sqrt().max(1e-6);
            let l = [v[0] / d, v[1] / d, v[2] / d];
            // n_in · (−l) = n_out · l.
            let cos_in = dot(n_out, l);
            if cos_in <= 0.0 {
                continue;
            }
            let visible = airway.intersect(c, l, open).is_some_and(|t| t > 0.98 * d - 0.05);
            if !visible {
                continue;
            }
            let e = pert.spot(dot(axis, l)) * cos_in / (d * d);
            let rho = pert.albedo(airway, q, open);
            let radiance_area = rho.map(|r| r / std::f64::consts::PI * e * area_mm2);
            out.push(Source { point: q, normal_in: n_out.map(|x| -x), radiance_area, area_mm2 });
        }
    }
    out
}

/// The one-bounce irradiance at the wall point of `hit`, per colour channel.
pub fn irradiance(sources: &[Source], hit: &Hit) -> [f64; 3] {
    let p = hit.point;
    let n_in = hit.normal.map(|x| -x);
    let mut e = [0.0; 3];
    for s in sources {
        let v = [p[0] - s.point[0], p[1] - s.point[1], p[2] - s.point[2]];
        let r2 = dot(v, v);
        let cos_src = dot(s.normal_in, v);
        let cos_dst = -dot(n_in, v);
        if cos_src <= 0.0 || cos_dst <= 0.0 {
            continue;
        }
        // cos_src · cos_dst / r² with both cosines unnormalised: divide by r² once more.
        let f = cos_src * cos_dst / (r2 * r2.max(s.area_mm2));
        for (o, l) in e.iter_mut().zip(s.radiance_area) {
            *o += l * f;
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn the_bounce_lights_the_far_wall_more_than_the_direct_light_predicts() {
        let airway = Airway::new(None, 3);
        let pose =
            Pose { world_from_camera: Matrix3::identity(), centre: Vector3::new(0.0, 0.0, 8.0) };
        let pert = Perturbation { interreflection: 1.0, ..Perturbation::default() };
        let src = sources(&airway, &pert, &pose, 1.0);
        assert!(src.len() > RINGS * PATCHES_PER_RING / 2, "{} lit patches", src.len());
        // A side-wall point near the camera and one far down the tube.
        let at = |dz: f64| {
            let d = Vector3::new(1.0, 0.0, dz).normalize();
            let t = airway.intersect([0.0, 0.0, 8.0], [d.x, d.y, d.z], 1.0).unwrap();
            let p = [t * d.x, t * d.y, 8.0 + t * d.z];
            let hit = Hit {
                ray: [d.x, d.y, d.z],
                dir: [d.x, d.y, d.z],
                t_mm: t,
                z_mm: t * d.z,
                point: p,
                normal: airway.normal(p, 1.0),
            };
            let direct = pert.spot(d.z) * dot(hit.normal, hit.dir) / (t * t);
            (irradiance(&src, &hit)[0], direct)
        };
        let (near_b, near_d) = at(0.3);
        let (far_b, far_d) = at(3.0);
        assert!(near_b > 0.0 && far_b > 0.0);
        assert!(
            far_b / far_d > 2.0 * near_b / near_d,
            "near {near_b}/{near_d}, far {far_b}/{far_d}"
        );
    }
}
