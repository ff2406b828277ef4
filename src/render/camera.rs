//! The oblique camera that frames a scene for a [`View`]: it looks at the scene's bounding-box
//! centre from behind and above the bronchoscope, perspective (40° vertical field of view), at
//! the distance where every point lies inside 92 % of the image, then zoomed and panned.

use nalgebra::{Isometry3, Matrix4, Point3, Rotation3, Vector3};

use super::scene::{RenderError, View};

const FOVY_DEG: f32 = 40.0;

/// A camera framed on a set of points, in scene coordinates.
pub(crate) struct Camera {
    pub eye: Point3<f32>,
    pub forward: Vector3<f32>,
    pub view_proj: Matrix4<f32>,
    /// World size of one pixel at unit distance along `forward`.
    pub px_per_depth: f32,
    pub diagonal: f32,
    /// Nearest and farthest distance of a scene point from the eye.
    pub distance_range: [f32; 2],
}

/// Places the oblique camera so every point fits inside a `width`×`height` image with a small
/// margin.
///
/// # Errors
/// [`RenderError::InvalidScene`] when the projection is not finite (e.g. all points coincide
/// with the eye).
pub(crate) fn frame(
    points: &[[f32; 3]],
    width: u32,
    height: u32,
    v: &View,
) -> Result<Camera, RenderError> {
    let mut lo = Vector3::repeat(f32::INFINITY);
    let mut hi = Vector3::repeat(f32::NEG_INFINITY);
    for p in points {
        let v = Vector3::from(*p);
        lo = lo.inf(&v);
        hi = hi.sup(&v);
    }
    let mut centre = Point3::from((lo + hi) * 0.5);
    let diagonal = (hi - lo).norm().max(1e-6);
    let rot = Rotation3::from_axis_angle(&Vector3::y_axis(), v.yaw_deg.to_radians())
        * Rotation3::from_axis_angle(&Vector3::x_axis(), -v.pitch_deg.to_radians());
    // Forward +z tilted down (+y is down) and sideways; the eye sits behind and above.
    let forward = rot * Vector3::z();
    let up = rot * -Vector3::y();
    let right = forward.cross(&up);
    let aspect = width as f32 / height as f32;
    let tan_y = (FOVY_DEG.to_radians() * 0.5).tan();
    let tan_x = tan_y * aspect;
    let margin = 0.92;
    // Distance from the centre at which each point lies inside the frustum: |s| <= (d + f) tan.
    let mut dist = diagonal * 0.05;
    for p in points {
        let rel = Point3::from(*p) - centre;
        let f = rel.dot(&forward);
        dist = dist
            .max(rel.dot(&right).abs() / (tan_x * margin) - f)
            .max(rel.dot(&up).abs() / (tan_y * margin) - f);
    }
    centre += right * (v.pan[0] * diagonal) + up * (v.pan[1] * diagonal);
    let eye = centre - forward * (dist / v.zoom.clamp(0.1, 20.0));
    let (mut near, mut far) = (f32::INFINITY, 0.0_f32);
    let (mut closest, mut farthest) = (f32::INFINITY, 0.0_f32);
    for p in points {
        let rel = Point3::from(*p) - eye;
        let depth = rel.dot(&forward);
        near = near.min(depth);
        far = far.max(depth);
        closest = closest.min(rel.norm());
        farthest = farthest.max(rel.norm());
    }
    let near = (near * 0.9).max(diagonal * 1e-3);
    let far = (far * 1.1).max(near * 2.0);
    let view = Isometry3::look_at_rh(&eye, &centre, &up).to_homogeneous();
    let view_proj = perspective_zo(tan_y, aspect, near, far) * view;
    if view_proj.iter().any(|v| !v.is_finite()) {
        return Err(RenderError::InvalidScene("the scene cannot be framed".into()));
    }
    Ok(Camera {
        eye,
        forward,
        view_proj,
        px_per_depth: 2.0 * tan_y / height as f32,
        diagonal,
        distance_range: [closest, farthest],
    })
}

/// Right-handed perspective projection with depth mapped to [0, 1] (wgpu clip space).
fn perspective_zo(tan_half_fovy: f32, aspect: f32, near: f32, far: f32) -> Matrix4<f32> {
    let f = 1.0 / tan_half_fovy;
    let a = far / (near - far);
    #[rustfmt::skip]
    let m = Matrix4::new(
        f / aspect, 0.0, 0.0, 0.0,
        0.0, f, 0.0, 0.0,
        0.0, 0.0, a, a * near,
        0.0, 0.0, -1.0, 0.0,
    );
    m
}
