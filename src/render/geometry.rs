//! Vertex data built on the CPU: the mesh and the plane fans once per scene, the ring bands once
//! per view (they face the camera, so they follow it).

use bytemuck::{Pod, Zeroable};
use nalgebra::Point3;

use super::camera::Camera;
use super::scene::{Ring, Scene};

/// Mirrors `VertexIn` in `shaders/mesh.wgsl` (colour as unorm8x4).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct Vertex {
    pub position: [f32; 3],
    pub color: [u8; 4],
}

/// Ring band width as a share of the bounding-box diagonal, and its floor in pixels.
const RING_WIDTH_SHARE: f32 = 0.006;
const RING_MIN_PX: f32 = 2.5;

/// The mesh's vertices, opaque.
pub(crate) fn mesh_vertices(scene: &Scene) -> Vec<Vertex> {
    scene
        .positions
        .iter()
        .zip(&scene.colors)
        .map(|(p, c)| Vertex { position: *p, color: [c[0], c[1], c[2], 255] })
        .collect()
}

/// The most vertices [`ring_vertices`] writes for these rings: six per segment.
pub(crate) fn ring_vertex_capacity(rings: &[Ring]) -> usize {
    rings.iter().filter(|r| r.points.len() >= 2).map(|r| 6 * r.points.len()).sum()
}

/// Writes into `out` (cleared first) a triangle list of camera-facing quads, one per ring
/// segment, slightly lengthened to close joints; at most [`ring_vertex_capacity`] vertices.
pub(crate) fn ring_vertices(rings: &[Ring], camera: &Camera, out: &mut Vec<Vertex>) {
    out.clear();
    for ring in rings.iter().filter(|r| r.points.len() >= 2) {
        let color = [ring.color[0], ring.color[1], ring.color[2], 255];
        let n = ring.points.len();
        let next = ring.points.iter().cycle().skip(1);
        for (a, b) in ring.points.iter().zip(next).take(n) {
            let (a, b) = (Point3::from(*a), Point3::from(*b));
            let seg = b - a;
            let len = seg.norm();
            if len < 1e-9 {
                continue;
            }
            let mid = a + seg * 0.5;
            let depth = (mid - camera.eye).dot(&camera.forward).max(0.0);
            let half = (RING_WIDTH_SHARE * camera.diagonal)
                .max(RING_MIN_PX * camera.px_per_depth * depth)
                * 0.5;
            let dir = seg / len;
            let side = dir.cross(&(camera.eye - mid));
            let side_len = side.norm();
            if side_len < 1e-12 {
                continue;
            }
            let off = side * (half / side_len);
            let (a, b) = (a - dir * half, b + dir * half);
            let quad = [a - off, a + off, b + off, a - off, b + off, b - off];
            out.extend(quad.iter().map(|p| Vertex { position: [p.x, p.y, p.z], color }));
        }
    }
}

/// A triangle fan over each polygon (at least 3 points), from its centroid.
pub(crate) fn plane_vertices(planes: &[Ring]) -> Vec<Vertex> {
    let mut out = Vec::new();
    for p in planes.iter().filter(|p| p.points.len() >= 3) {
        let n = p.points.len() as f32;
        let c = [0, 1, 2].map(|k| p.points.iter().map(|q| q[k]).sum::<f32>() / n);
        let color = [p.color[0], p.color[1], p.color[2], 255];
        let next = p.points.iter().cycle().skip(1);
        for (a, b) in p.points.iter().zip(next) {
            for q in [c, *a, *b] {
                out.push(Vertex { position: q, color });
            }
        }
    }
    out
}
