//! What the 3D view shows and from where: the [`Scene`] (mesh, rings, planes), the [`View`]
//! (orbit, zoom, pan) and the module's error, [`RenderError`]. Plain data, no GPU objects.

/// A coloured triangle mesh in the camera frame of the bronchoscope (x right, y down, z forward,
/// relative units), plus closed rings (cross-sections) drawn as thick bright bands on top.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    pub positions: Vec<[f32; 3]>,
    /// Per vertex, same length as `positions`.
    pub colors: Vec<[u8; 3]>,
    /// Indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
    pub rings: Vec<Ring>,
    /// Filled polygons drawn translucent over the mesh (the stenosis plane).
    pub planes: Vec<Ring>,
}

/// A closed polyline, points in order (the last point joins the first).
#[derive(Debug, Clone, Default)]
pub struct Ring {
    pub points: Vec<[f32; 3]>,
    pub color: [u8; 3],
}

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no GPU or software (fallback) graphics adapter is available: {0}")]
    NoAdapter(String),
    #[error("the graphics device failed: {0}")]
    Device(String),
    #[error("nothing to render: the scene has no triangles and no ring with at least 2 points")]
    EmptyScene,
    #[error("no scene has been uploaded to the renderer yet")]
    NoScene,
    #[error("invalid scene: {0}")]
    InvalidScene(String),
    #[error("invalid image size {width}x{height}: {reason}")]
    InvalidSize { width: u32, height: u32, reason: String },
    #[error("reading the rendered image back from the GPU failed: {0}")]
    Readback(String),
}

/// Default tilt of the viewpoint about the x axis (from above) and about the y axis.
const TILT_X_DEG: f32 = 35.0;
const TILT_Y_DEG: f32 = 25.0;

/// Where the 3D view looks from: tilts about the y (yaw) and x (pitch) axes,
/// a zoom factor and a pan in units of the scene's size. The default is the
/// oblique view from behind and above the bronchoscope.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub yaw_deg: f32,
    pub pitch_deg: f32,
    pub zoom: f32,
    pub pan: [f32; 2],
}

impl Default for View {
    fn default() -> Self {
        Self { yaw_deg: TILT_Y_DEG, pitch_deg: TILT_X_DEG, zoom: 1.0, pan: [0.0, 0.0] }
    }
}

pub(crate) fn size_error(width: u32, height: u32, reason: &str) -> RenderError {
    RenderError::InvalidSize { width, height, reason: reason.to_owned() }
}

/// Checks an image size against the device's largest texture side.
pub(crate) fn check_size(width: u32, height: u32, max_side: u32) -> Result<(), RenderError> {
    if width == 0 || height == 0 {
        return Err(size_error(width, height, "width and height must be at least 1"));
    }
    if width > max_side || height > max_side {
        return Err(size_error(
            width,
            height,
            &format!("the adapter allows at most {max_side} pixels a side"),
        ));
    }
    Ok(())
}

/// Checks the scene and returns every point that has to be framed: the mesh's positions (when
/// it has triangles) and the points of every ring that is drawn (at least 2 points).
///
/// # Errors
/// [`RenderError::EmptyScene`] when nothing would be drawn, [`RenderError::InvalidScene`] when
/// colours and positions disagree, a triangle indexes past the positions or a coordinate is not
/// finite.
pub(crate) fn validate(scene: &Scene) -> Result<Vec<[f32; 3]>, RenderError> {
    let rings_drawn = scene.rings.iter().filter(|r| r.points.len() >= 2);
    if scene.triangles.is_empty() && rings_drawn.clone().next().is_none() {
        return Err(RenderError::EmptyScene);
    }
    if scene.colors.len() != scene.positions.len() {
        return Err(RenderError::InvalidScene(format!(
            "{} colours for {} positions",
            scene.colors.len(),
            scene.positions.len()
        )));
    }
    let n = scene.positions.len();
    if let Some(t) = scene.triangles.iter().find(|t| t.iter().any(|&i| i as usize >= n)) {
        return Err(RenderError::InvalidScene(format!(
            "triangle {t:?} indexes past {n} positions"
        )));
    }
    let mut points: Vec<[f32; 3]> =
        if scene.triangles.is_empty() { Vec::new() } else { scene.positions.clone() };
    points.extend(rings_drawn.flat_map(|r| r.points.iter().copied()));
    if points.iter().flatten().any(|c| !c.is_finite()) {
        return Err(RenderError::InvalidScene("a coordinate is not finite".into()));
    }
    Ok(points)
}
