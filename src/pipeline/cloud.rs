//! The 3D model: back-projected points X = π⁻¹(d̂, K) (paper §3.3), a mesh over
//! the pixel grid that drops edges across depth discontinuities, and normals.

use super::camera::Camera;
use super::depth::DepthMap;

/// Neighbouring pixels are joined when their depths differ by at most this
/// fraction of the nearer one; larger jumps are occlusion edges (the stenosis rim
/// in front of the trachea).
pub const DISCONTINUITY: f32 = 0.2;

/// Camera-frame points on the pixel grid; NaN where there is no depth.
#[derive(Clone, Debug)]
pub struct Cloud {
    pub width: usize,
    pub height: usize,
    pub points: Vec<[f32; 3]>,
}

const MISSING: [f32; 3] = [f32::NAN; 3];

impl Cloud {
    /// Back-projects a z-depth map through the camera.
    pub fn from_depth(depth: &DepthMap, camera: &Camera) -> Self {
        let (w, h) = (depth.width, depth.height);
        let mut points = vec![MISSING; w * h];
        let rays = (camera.width == w && camera.height == h).then(|| camera.rays());
        for y in 0..h {
            for x in 0..w {
                let Some(z) = depth.get(x, y) else { continue };
                let ray = match &rays {
                    Some(r) => r[y * w + x],
                    None => camera.unproject([x as f64, y as f64]),
                };
                if let Some(p) = ray.and_then(|d| Camera::along(d, f64::from(z))) {
                    points[y * w + x] = [p[0] as f32, p[1] as f32, p[2] as f32];
                }
            }
        }
        Self { width: w, height: h, points }
    }

    pub fn point(&self, x: usize, y: usize) -> Option<[f32; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        self.points.get(y * self.width + x).copied().filter(|p| p[2].is_finite())
    }

    /// True when the two points are joined by a mesh edge.
    pub fn joined(p: [f32; 3], q: [f32; 3]) -> bool {
        (p[2] - q[2]).abs() <= DISCONTINUITY * p[2].min(q[2])
    }

    /// Calls `f` on every mesh edge between 4-neighbours that does not cross a
    /// discontinuity, row by row: each pixel's edge to the right, then down.
    pub fn for_each_edge(&self, f: impl FnMut([f32; 3], [f32; 3])) {
        self.for_each_edge_where(|_, _| true, f);
    }

    /// As [`Self::for_each_edge`], only the edges between pixels `i` and `j`
    /// (indices into `points`) for which `wanted(i, j)` holds. It is asked
    /// first, before the depths are compared, so a cheap test that rules out
    /// most edges saves the rest.
    pub fn for_each_edge_where(
        &self,
        mut wanted: impl FnMut(usize, usize) -> bool,
        mut f: impl FnMut([f32; 3], [f32; 3]),
    ) {
        let (w, h) = (self.width, self.height);
        let valid = |p: [f32; 3]| p[2].is_finite();
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let p = self.points[i];
                if !valid(p) {
                    continue;
                }
                if x + 1 < w && wanted(i, i + 1) {
                    let q = self.points[i + 1];
                    if valid(q) && Self::joined(p, q) {
                        f(p, q);
                    }
                }
                if y + 1 < h && wanted(i, i + w) {
                    let q = self.points[i + w];
                    if valid(q) && Self::joined(p, q) {
                        f(p, q);
                    }
                }
            }
        }
    }

    /// Triangles over the grid (vertex indices = pixel indices), two per 2×2 block
    /// where all three edges of a triangle are joined.
    pub fn triangles(&self) -> Vec<[u32; 3]> {
        let (w, h) = (self.width, self.height);
        let mut tris = Vec::new();
        let ok = |a: usize, b: usize| {
            let (p, q) = (self.points[a], self.points[b]);
            p[2].is_finite() && q[2].is_finite() && Self::joined(p, q)
        };
        for y in 0..h.saturating_sub(1) {
            for x in 0..w.saturating_sub(1) {
                let (i00, i10, i01, i11) =
                    (y * w + x, y * w + x + 1, (y + 1) * w + x, (y + 1) * w + x + 1);
                if ok(i00, i10) && ok(i10, i01) && ok(i01, i00) {
                    tris.push([i00 as u32, i01 as u32, i10 as u32]);
                }
                if ok(i10, i11) && ok(i11, i01) && ok(i01, i10) {
                    tris.push([i10 as u32, i01 as u32, i11 as u32]);
                }
            }
        }
        tris
    }

    /// Unit normals facing the camera, from central differences; zero where unknown.
    pub fn normals(&self) -> Vec<[f32; 3]> {
        let (w, h) = (self.width, self.height);
        let mut out = vec![[0.0f32; 3]; w * h];
        for y in 1..h.saturating_sub(1) {
            for x in 1..w.saturating_sub(1) {
                let (Some(c), Some(l), Some(r), Some(u), Some(d)) = (
                    self.point(x, y),
                    self.point(x - 1, y),
                    self.point(x + 1, y),
                    self.point(x, y - 1),
                    self.point(x, y + 1),
                ) else {
                    continue;
                };
                if ![l, r, u, d].iter().all(|&q| Self::joined(c, q)) {
                    continue;
                }
                let a = [r[0] - l[0], r[1] - l[1], r[2] - l[2]];
                let b = [d[0] - u[0], d[1] - u[1], d[2] - u[2]];
                let mut n = [
                    a[1] * b[2] - a[2] * b[1],
                    a[2] * b[0] - a[0] * b[2],
                    a[0] * b[1] - a[1] * b[0],
                ];
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                if len > 0.0 {
                    // Face the camera: n · c < 0.
                    let s = if n[0] * c[0] + n[1] * c[1] + n[2] * c[2] > 0.0 { -1.0 } else { 1.0 };
                    for k in &mut n {
                        *k *= s / len;
                    }
                    out[y * w + x] = n;
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::camera::LensModel;

    fn cam() -> Camera {
        Camera {
            model: LensModel::Pinhole,
            width: 8,
            height: 6,
            fx: 10.0,
            fy: 10.0,
            cx: 3.5,
            cy: 2.5,
        }
    }

    #[test]
    fn step_in_depth_drops_mesh_edges_and_triangles() {
        // Left half at z = 10, right half at z = 30: a discontinuity between columns 3 and 4.
        let z: Vec<f32> = (0..48).map(|i| if i % 8 < 4 { 10.0 } else { 30.0 }).collect();
        let c = Cloud::from_depth(&DepthMap { width: 8, height: 6, z }, &cam());
        let (mut crossing, mut edges) = (0, 0);
        c.for_each_edge(|p, q| {
            edges += 1;
            crossing += usize::from((p[2] - q[2]).abs() > 1.0);
        });
        assert_eq!(crossing, 0);
        assert_eq!(edges, 2 * (3 * 6 + 4 * 5)); // two 4×6 halves
        assert_eq!(c.triangles().len(), 2 * 2 * (3 * 5));
        // A flat plane faces the camera: normal (0, 0, -1).
        let n = c.normals()[2 * 8 + 1];
        assert!((n[2] + 1.0).abs() < 1e-5, "{n:?}");
    }

    #[test]
    fn backprojection_inverts_projection() {
        let z: Vec<f32> = vec![12.0; 48];
        let c = Cloud::from_depth(&DepthMap { width: 8, height: 6, z }, &cam());
        let p = c.point(7, 5).unwrap();
        let uv = cam().project([f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]).unwrap();
        assert!((uv[0] - 7.0).abs() < 1e-4 && (uv[1] - 5.0).abs() < 1e-4);
    }
}
