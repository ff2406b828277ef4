//! Offscreen rendering of an airway scene to RGBA8 pixels with wgpu.
//!
//! The viewpoint is oblique: behind and above the bronchoscope camera, looking at the scene's
//! bounding-box centre. The mesh wall is cut away where the viewpoint sees its outer side, so
//! the lumen is visible; rings are drawn on top as bright camera-facing bands.

use std::sync::mpsc;

use bytemuck::{Pod, Zeroable};
use nalgebra::{Isometry3, Matrix4, Point3, Rotation3, Vector3};
use wgpu::util::DeviceExt;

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
    #[error("invalid scene: {0}")]
    InvalidScene(String),
    #[error("invalid image size {width}x{height}: {reason}")]
    InvalidSize {
        width: u32,
        height: u32,
        reason: String,
    },
    #[error("reading the rendered image back from the GPU failed: {0}")]
    Readback(String),
}

/// Mirrors `Uniforms` in `shaders/mesh.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Uniforms {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    /// x, y: nearest and farthest distance of the scene from the eye (depth cueing).
    distance_range: [f32; 4],
}

/// Mirrors `VertexIn` in `shaders/mesh.wgsl` (colour as unorm8x4).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Vertex {
    position: [f32; 3],
    color: [u8; 4],
}

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.04,
    g: 0.04,
    b: 0.06,
    a: 1.0,
};
const FOVY_DEG: f32 = 40.0;
/// Tilt of the viewpoint about the x axis (from above) and about the y axis.
const TILT_X_DEG: f32 = 35.0;
const TILT_Y_DEG: f32 = 25.0;
/// Ring band width as a share of the bounding-box diagonal, and its floor in pixels.
const RING_WIDTH_SHARE: f32 = 0.006;
const RING_MIN_PX: f32 = 2.5;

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

/// The oblique camera that frames the scene.
struct Camera {
    eye: Point3<f32>,
    forward: Vector3<f32>,
    view_proj: Matrix4<f32>,
    /// World size of one pixel at unit distance along `forward`.
    px_per_depth: f32,
    diagonal: f32,
    /// Nearest and farthest distance of a scene point from the eye.
    distance_range: [f32; 2],
}

/// Renders the scene to an RGBA8 image (row-major, width*height*4 bytes), from an oblique
/// viewpoint that shows the airway's inside: it looks at the scene's bounding-box centre from a
/// point behind and above the bronchoscope camera, rotated ~35° about the x axis and ~25° about
/// the y axis, perspective with the whole scene framed; dark background.
pub fn render(scene: &Scene, width: u32, height: u32) -> Result<Vec<u8>, RenderError> {
    render_view(scene, width, height, &View::default())
}

/// As [`render`], from the given [`View`] (orbit, zoom and pan in the app).
pub fn render_view(scene: &Scene, width: u32, height: u32, view: &View) -> Result<Vec<u8>, RenderError> {
    let points = validate(scene)?;
    if width == 0 || height == 0 {
        return Err(size_error(
            width,
            height,
            "width and height must be at least 1",
        ));
    }
    let camera = frame_camera(&points, width, height, view)?;
    let (adapter, device, queue) = pollster::block_on(open_device())?;
    let max = adapter.limits().max_texture_dimension_2d;
    if width > max || height > max {
        return Err(size_error(
            width,
            height,
            &format!("the adapter allows at most {max} pixels a side"),
        ));
    }
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let pixels = draw(&device, &queue, scene, &camera, width, height);
    if let Some(err) = pollster::block_on(scope.pop()) {
        return Err(RenderError::Device(err.to_string()));
    }
    pixels
}

/// One line naming the adapter [`render`] would use, e.g. `"llvmpipe (LLVM ...) (Vulkan, Cpu)"`.
pub fn adapter_summary() -> Result<String, RenderError> {
    let (adapter, _, _) = pollster::block_on(open_device())?;
    let info = adapter.get_info();
    Ok(format!(
        "{} ({:?}, {:?})",
        info.name, info.backend, info.device_type
    ))
}

fn size_error(width: u32, height: u32, reason: &str) -> RenderError {
    RenderError::InvalidSize {
        width,
        height,
        reason: reason.to_owned(),
    }
}

/// Checks the scene and returns every point that has to be framed.
fn validate(scene: &Scene) -> Result<Vec<[f32; 3]>, RenderError> {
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
    if let Some(t) = scene
        .triangles
        .iter()
        .find(|t| t.iter().any(|&i| i as usize >= n))
    {
        return Err(RenderError::InvalidScene(format!(
            "triangle {t:?} indexes past {n} positions"
        )));
    }
    let mut points: Vec<[f32; 3]> = if scene.triangles.is_empty() {
        Vec::new()
    } else {
        scene.positions.clone()
    };
    points.extend(rings_drawn.flat_map(|r| r.points.iter().copied()));
    if points.iter().flatten().any(|c| !c.is_finite()) {
        return Err(RenderError::InvalidScene(
            "a coordinate is not finite".into(),
        ));
    }
    Ok(points)
}

/// Places the oblique camera so every point fits inside the image with a small margin.
fn frame_camera(points: &[[f32; 3]], width: u32, height: u32, v: &View) -> Result<Camera, RenderError> {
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
        return Err(RenderError::InvalidScene(
            "the scene cannot be framed".into(),
        ));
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

/// Triangle list of camera-facing quads, one per ring segment, slightly lengthened to close joints.
fn ring_vertices(rings: &[Ring], camera: &Camera) -> Vec<Vertex> {
    let mut out = Vec::new();
    for ring in rings.iter().filter(|r| r.points.len() >= 2) {
        let color = [ring.color[0], ring.color[1], ring.color[2], 255];
        let n = ring.points.len();
        for i in 0..n {
            let a = Point3::from(ring.points[i]);
            let b = Point3::from(ring.points[(i + 1) % n]);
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
            out.extend(quad.iter().map(|p| Vertex {
                position: [p.x, p.y, p.z],
                color,
            }));
        }
    }
    out
}

async fn open_device() -> Result<(wgpu::Adapter, wgpu::Device, wgpu::Queue), RenderError> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::all();
    let instance = wgpu::Instance::new(desc);
    let mut options = wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::LowPower,
        force_fallback_adapter: false,
        compatible_surface: None,
        ..Default::default()
    };
    let adapter = match instance.request_adapter(&options).await {
        Ok(adapter) => adapter,
        Err(first) => {
            options.force_fallback_adapter = true;
            instance
                .request_adapter(&options)
                .await
                .map_err(|e| RenderError::NoAdapter(format!("{first}; fallback: {e}")))?
        }
    };
    let (device, queue) = adapter
        .request_device(&wgpu::DeviceDescriptor {
            label: Some("stenoscope offscreen device"),
            required_limits: adapter.limits(),
            ..Default::default()
        })
        .await
        .map_err(|e| RenderError::Device(e.to_string()))?;
    Ok((adapter, device, queue))
}

fn draw(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
) -> Result<Vec<u8>, RenderError> {
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("offscreen mesh.wgsl"),
        source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/mesh.wgsl").into()),
    });
    let uniforms = Uniforms {
        view_proj: camera.view_proj.into(),
        eye: [camera.eye.x, camera.eye.y, camera.eye.z, 1.0],
        distance_range: [camera.distance_range[0], camera.distance_range[1], 0.0, 0.0],
    };
    let uniform_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("offscreen uniforms"),
        contents: bytemuck::bytes_of(&uniforms),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("offscreen uniforms layout"),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: wgpu::BufferSize::new(size_of::<Uniforms>() as u64),
            },
            count: None,
        }],
    });
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("offscreen uniforms bind group"),
        layout: &bgl,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: uniform_buf.as_entire_binding(),
        }],
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("offscreen pipeline layout"),
        bind_group_layouts: &[Some(&bgl)],
        immediate_size: 0,
    });
    let mesh_pipeline = pipeline(device, &layout, &shader, "offscreen mesh pipeline", "fs_mesh", (true, true), None);
    let ring_pipeline = pipeline(device, &layout, &shader, "offscreen ring pipeline", "fs_ring", (false, false), None);
    let plane_pipeline = pipeline(
        device,
        &layout,
        &shader,
        "offscreen plane pipeline",
        "fs_plane",
        (true, false),
        Some(wgpu::BlendState::ALPHA_BLENDING),
    );

    let extent = wgpu::Extent3d {
        width,
        height,
        depth_or_array_layers: 1,
    };
    let target = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("offscreen colour target"),
        size: extent,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: COLOR_FORMAT,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let depth = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("offscreen depth buffer"),
        size: extent,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: DEPTH_FORMAT,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        view_formats: &[],
    });
    let target_view = target.create_view(&wgpu::TextureViewDescriptor {
        label: Some("offscreen colour view"),
        ..Default::default()
    });
    let depth_view = depth.create_view(&wgpu::TextureViewDescriptor {
        label: Some("offscreen depth view"),
        ..Default::default()
    });

    let mesh_buffers = (!scene.triangles.is_empty()).then(|| {
        let vertices: Vec<Vertex> = scene
            .positions
            .iter()
            .zip(&scene.colors)
            .map(|(p, c)| Vertex {
                position: *p,
                color: [c[0], c[1], c[2], 255],
            })
            .collect();
        let vb = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("offscreen mesh vertices"),
            contents: bytemuck::cast_slice(&vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let ib = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("offscreen mesh indices"),
            contents: bytemuck::cast_slice(&scene.triangles),
            usage: wgpu::BufferUsages::INDEX,
        });
        (vb, ib)
    });
    let plane_verts = plane_vertices(&scene.planes);
    let plane_buffer = (!plane_verts.is_empty()).then(|| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("offscreen plane vertices"),
            contents: bytemuck::cast_slice(&plane_verts),
            usage: wgpu::BufferUsages::VERTEX,
        })
    });
    let ring_verts = ring_vertices(&scene.rings, camera);
    let ring_buffer = (!ring_verts.is_empty()).then(|| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("offscreen ring band vertices"),
            contents: bytemuck::cast_slice(&ring_verts),
            usage: wgpu::BufferUsages::VERTEX,
        })
    });

    let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
        * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("offscreen readback buffer"),
        size: u64::from(padded_row) * u64::from(height),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });

    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("offscreen encoder"),
    });
    {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("offscreen render pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(BACKGROUND),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        pass.set_bind_group(0, &bind_group, &[]);
        if let Some((vb, ib)) = &mesh_buffers {
            pass.set_pipeline(&mesh_pipeline);
            pass.set_vertex_buffer(0, vb.slice(..));
            pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..(scene.triangles.len() * 3) as u32, 0, 0..1);
        }
        if let Some(pb) = &plane_buffer {
            pass.set_pipeline(&plane_pipeline);
            pass.set_vertex_buffer(0, pb.slice(..));
            pass.draw(0..plane_verts.len() as u32, 0..1);
        }
        if let Some(rb) = &ring_buffer {
            pass.set_pipeline(&ring_pipeline);
            pass.set_vertex_buffer(0, rb.slice(..));
            pass.draw(0..ring_verts.len() as u32, 0..1);
        }
    }
    encoder.copy_texture_to_buffer(
        target.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &readback,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded_row),
                rows_per_image: Some(height),
            },
        },
        extent,
    );
    queue.submit([encoder.finish()]);

    let (tx, rx) = mpsc::channel();
    readback.map_async(wgpu::MapMode::Read, .., move |result| {
        // The receiver only goes away if this function already returned.
        let _ = tx.send(result);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| RenderError::Readback(e.to_string()))?;
    rx.recv()
        .map_err(|_| RenderError::Readback("the map callback never ran".into()))?
        .map_err(|e| RenderError::Readback(e.to_string()))?;
    let mapped = readback
        .get_mapped_range(..)
        .map_err(|e| RenderError::Readback(e.to_string()))?;
    let row = (width * 4) as usize;
    let mut pixels = Vec::with_capacity(row * height as usize);
    for chunk in mapped.chunks(padded_row as usize).take(height as usize) {
        pixels.extend_from_slice(&chunk[..row]);
    }
    drop(mapped);
    readback.unmap();
    Ok(pixels)
}

/// A triangle fan over each polygon, from its centroid.
fn plane_vertices(planes: &[Ring]) -> Vec<Vertex> {
    let mut out = Vec::new();
    for p in planes.iter().filter(|p| p.points.len() >= 3) {
        let n = p.points.len() as f32;
        let c = [0, 1, 2].map(|k| p.points.iter().map(|q| q[k]).sum::<f32>() / n);
        let color = [p.color[0], p.color[1], p.color[2], 255];
        for i in 0..p.points.len() {
            let (a, b) = (p.points[i], p.points[(i + 1) % p.points.len()]);
            for q in [c, a, b] {
                out.push(Vertex { position: q, color });
            }
        }
    }
    out
}

/// The mesh pipeline tests and writes depth; the ring pipeline ignores depth so
/// bands stay on top; the plane pipeline tests depth without writing it and blends.
fn pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    shader: &wgpu::ShaderModule,
    label: &str,
    fragment_entry: &str,
    (depth_test, depth_write): (bool, bool),
    blend: Option<wgpu::BlendState>,
) -> wgpu::RenderPipeline {
    let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attributes,
            })],
        },
        primitive: wgpu::PrimitiveState {
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(depth_write),
            depth_compare: Some(if depth_test {
                wgpu::CompareFunction::Less
            } else {
                wgpu::CompareFunction::Always
            }),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some(fragment_entry),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: COLOR_FORMAT,
                blend,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}
