//! The 3D scene of a measurement: the mesh coloured by the image (or by depth),
//! and the stenosis (green) and reference (blue) sections as rings.

use crate::pipeline::camera::Camera;
use crate::pipeline::cloud::Cloud;
use crate::pipeline::frame::RgbFrame;
use crate::pipeline::section::{self, Plane};
use crate::pipeline::stenosis::Measurement;
use crate::render::offscreen::{Ring, Scene};

/// The stenosis ring's colour.
pub const STENOSIS_GREEN: [u8; 3] = [40, 220, 90];
/// The reference ring's colour.
pub const REFERENCE_BLUE: [u8; 3] = [60, 130, 255];

/// A ring through the model's cut with `plane`: the mean cut point per 5° sector, in order.
pub fn ring(cloud: &Cloud, plane: &Plane, color: [u8; 3]) -> Option<Ring> {
    let pts = section::cut(cloud, plane);
    if pts.len() < 8 {
        return None;
    }
    let n = pts.len() as f64;
    let c = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).sum::<f64>() / n);
    let (u, v) = plane.basis();
    let sectors = 72;
    let mut acc = vec![([0f64; 3], 0usize); sectors];
    for p in &pts {
        let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
        let a = section::dot(d, v).atan2(section::dot(d, u));
        let k = (((a + std::f64::consts::PI) / std::f64::consts::TAU * sectors as f64) as usize)
            .min(sectors - 1);
        for (a, v) in acc[k].0.iter_mut().zip(p) {
            *a += v;
        }
        acc[k].1 += 1;
    }
    let points: Vec<[f32; 3]> = acc
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(s, n)| {
            [(s[0] / *n as f64) as f32, (s[1] / *n as f64) as f32, (s[2] / *n as f64) as f32]
        })
        .collect();
    (points.len() >= 8).then_some(Ring { points, color })
}

/// Colours by depth: near warm, far cool.
fn depth_color(z: f32, lo: f32, hi: f32) -> [u8; 3] {
    let t = ((z - lo) / (hi - lo).max(1e-6)).clamp(0.0, 1.0);
    [
        (255.0 * (1.0 - t)) as u8,
        (80.0 + 100.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8,
        (255.0 * t) as u8,
    ]
}

/// The camera's field of view as five outlines (four sides and the far end) at
/// depth `depth`, drawn in grey.
pub fn frustum(camera: &Camera, depth: f64) -> Vec<Ring> {
    let (w, h) = ((camera.width as f64 - 1.0).max(1.0), (camera.height as f64 - 1.0).max(1.0));
    let corners: Vec<[f32; 3]> = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]
        .iter()
        .filter_map(|&uv| camera.unproject(uv))
        .filter(|r| r[2] > 1e-6)
        .map(|r| {
            let s = depth / r[2];
            [(r[0] * s) as f32, (r[1] * s) as f32, depth as f32]
        })
        .collect();
    if corners.len() < 4 {
        return Vec::new();
    }
    let grey = [150, 150, 150];
    let mut rings: Vec<Ring> = (0..4)
        .map(|i| Ring { points: vec![[0.0; 3], corners[i], corners[(i + 1) % 4]], color: grey })
        .collect();
    rings.push(Ring { points: corners, color: grey });
    rings
}

/// The scene: valid points (coloured by the image, or by depth), the grid
/// triangles between them, and the two sections as rings. With a measurement,
/// only the airway up to a little beyond the stenosis is kept (the far lumen
/// would otherwise shrink the part that matters to a speck).
pub fn build(
    cloud: &Cloud,
    frame: &RgbFrame,
    m: Option<&Measurement>,
    by_depth: bool,
    camera: Option<&Camera>,
) -> Scene {
    let mut index = vec![u32::MAX; cloud.points.len()];
    let mut positions = Vec::new();
    let mut colors = Vec::new();
    let mut zs: Vec<f32> = cloud.points.iter().filter(|p| p[2].is_finite()).map(|p| p[2]).collect();
    zs.sort_by(f32::total_cmp);
    let p90 = zs.get(zs.len() * 9 / 10).copied().unwrap_or(f32::INFINITY);
    let z_max = m.map_or(p90, |m| (m.stenosis.depth.max(m.reference.depth) * 1.4) as f32);
    let (lo, hi) = (zs.first().copied().unwrap_or(0.0), z_max);
    for (i, p) in cloud.points.iter().enumerate() {
        if p[2].is_finite() && p[2] <= z_max {
            index[i] = positions.len() as u32;
            positions.push(*p);
            let c =
                frame.data.get(i * 3..i * 3 + 3).map_or([128, 128, 128], |c| [c[0], c[1], c[2]]);
            colors.push(if by_depth { depth_color(p[2], lo, hi) } else { c });
        }
    }
    let triangles = cloud
        .triangles()
        .into_iter()
        .filter_map(|t| {
            let m = t.map(|v| index[v as usize]);
            m.iter().all(|&v| v != u32::MAX).then_some(m)
        })
        .collect();
    let mut rings = Vec::new();
    let mut planes = Vec::new();
    if let Some(m) = m {
        if let Some(r) = ring(cloud, &m.stenosis_plane, STENOSIS_GREEN) {
            // The stenosis plane, filled and translucent, under its ring.
            planes.push(Ring { points: r.points.clone(), color: STENOSIS_GREEN });
            rings.push(r);
        }
        if let Some(r) = ring(cloud, &Plane::at_depth(m.reference.depth), REFERENCE_BLUE) {
            rings.push(r);
        }
        if let Some(c) = camera {
            rings.extend(frustum(c, m.reference.depth * 0.25));
        }
    }
    Scene { positions, colors, triangles, rings, planes }
}
