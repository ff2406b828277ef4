//! The airway renderer, built once per device and colour format.
//!
//! [`Renderer::new`] compiles `shaders/mesh.wgsl` and creates the bind group layout, the uniform
//! buffer and the three pipelines (mesh, plane, ring). After that the work is split by how often
//! it changes:
//!
//! | when | call | GPU work |
//! |---|---|---|
//! | new scene | [`Renderer::set_scene`] | mesh, index, plane buffers; a ring buffer, sized |
//! | new view | [`Renderer::prepare`] | uniforms and ring bands written; new target on a new size |
//! | each frame | [`Renderer::draw`] | one render pass into its own colour + depth [`Target`] |
//!
//! The mesh wall is cut away where the viewpoint sees its outer side, so the lumen is visible;
//! ring bands face the camera, which is why their vertices are rebuilt (on the CPU, into a
//! reused vector) and rewritten per view. The target has its own depth buffer, so the caller's
//! render pass needs none: [`super::offscreen`] reads the target back, [`super::callback`]
//! draws it into egui's pass.

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::camera::{self, Camera};
use super::geometry::{self, Vertex};
use super::scene::{self, RenderError, Ring, Scene, View};

/// Mirrors `Uniforms` in `shaders/mesh.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Uniforms {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    /// x, y: nearest and farthest distance of the scene from the eye (depth cueing).
    distance_range: [f32; 4],
}

impl Uniforms {
    fn from_camera(camera: &Camera) -> Self {
        let [near, far] = camera.distance_range;
        Self {
            view_proj: camera.view_proj.into(),
            eye: [camera.eye.x, camera.eye.y, camera.eye.z, 1.0],
            distance_range: [near, far, 0.0, 0.0],
        }
    }
}

const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const BACKGROUND: wgpu::Color = wgpu::Color { r: 0.04, g: 0.04, b: 0.06, a: 1.0 };

/// Shader, layouts, pipelines and uniform buffer (built once), the current scene's buffers and
/// the render target.
pub struct Renderer {
    color_format: wgpu::TextureFormat,
    max_side: u32,
    uniform_buffer: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    mesh_pipeline: wgpu::RenderPipeline,
    plane_pipeline: wgpu::RenderPipeline,
    ring_pipeline: wgpu::RenderPipeline,
    scene: Option<SceneBuffers>,
    target: Option<Target>,
    targets_created: u64,
}

/// One scene on the GPU, plus what the view-dependent parts need on the CPU.
struct SceneBuffers {
    /// Every point the camera frames.
    framing: Vec<[f32; 3]>,
    rings: Vec<Ring>,
    /// Vertex buffer, index buffer, index count.
    mesh: Option<(wgpu::Buffer, wgpu::Buffer, u32)>,
    planes: Option<(wgpu::Buffer, u32)>,
    /// Sized for the most band vertices; rewritten per view.
    ring_buffer: Option<wgpu::Buffer>,
    ring_scratch: Vec<Vertex>,
    ring_count: u32,
}

/// The renderer's colour and depth textures, of one size.
pub struct Target {
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    width: u32,
    height: u32,
    generation: u64,
}

impl Target {
    /// The colour texture (usable as render attachment, texture binding and copy source).
    pub fn color(&self) -> &wgpu::Texture {
        &self.color
    }

    pub fn color_view(&self) -> &wgpu::TextureView {
        &self.color_view
    }

    /// Width and height in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Counts the targets this renderer has created; a new value means views of the old
    /// textures (bind groups) are stale.
    pub fn generation(&self) -> u64 {
        self.generation
    }
}

impl Renderer {
    /// Builds the shader, layouts, uniform buffer and pipelines for images in `color_format`
    /// (use a non-sRGB format: colours are written as they are, like the report's RGBA8).
    ///
    /// # Arguments
    /// * `device` - the device every later call must use too.
    /// * `color_format` - format of the render target the pipelines draw into.
    pub fn new(device: &wgpu::Device, color_format: wgpu::TextureFormat) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("airway mesh.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/mesh.wgsl").into()),
        });
        let uniform_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("airway uniforms"),
            size: size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("airway uniforms layout"),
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
            label: Some("airway uniforms bind group"),
            layout: &bgl,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform_buffer.as_entire_binding(),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("airway pipeline layout"),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        let make = |label, entry, depth, blend| {
            PipelineSpec {
                device,
                layout: &layout,
                shader: &shader,
                color_format,
                label,
                fragment_entry: entry,
                depth,
                blend,
            }
            .build()
        };
        let mesh_pipeline = make("airway mesh pipeline", "fs_mesh", (true, true), None);
        let plane_pipeline = make(
            "airway plane pipeline",
            "fs_plane",
            (true, false),
            Some(wgpu::BlendState::ALPHA_BLENDING),
        );
        let ring_pipeline = make("airway ring pipeline", "fs_ring", (false, false), None);
        Self {
            color_format,
            max_side: device.limits().max_texture_dimension_2d,
            uniform_buffer,
            bind_group,
            mesh_pipeline,
            plane_pipeline,
            ring_pipeline,
            scene: None,
            target: None,
            targets_created: 0,
        }
    }

    /// The format the pipelines draw in.
    pub fn color_format(&self) -> wgpu::TextureFormat {
        self.color_format
    }

    /// The largest image side the device allows.
    pub fn max_side(&self) -> u32 {
        self.max_side
    }

    /// Uploads a scene: checks it, then creates and fills its vertex and index buffers. The
    /// previous scene's buffers are dropped first, so after an error no scene is shown.
    ///
    /// # Errors
    /// [`RenderError::EmptyScene`] or [`RenderError::InvalidScene`] (see the scene's rules in
    /// [`super::offscreen::render`]).
    pub fn set_scene(&mut self, device: &wgpu::Device, scene: &Scene) -> Result<(), RenderError> {
        self.scene = None;
        let framing = scene::validate(scene)?;
        let init = |label: &str, contents: &[u8], usage| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        let mesh = (!scene.triangles.is_empty()).then(|| {
            let vertices = geometry::mesh_vertices(scene);
            let vb = init(
                "airway mesh vertices",
                bytemuck::cast_slice(&vertices),
                wgpu::BufferUsages::VERTEX,
            );
            let ib = init(
                "airway mesh indices",
                bytemuck::cast_slice(&scene.triangles),
                wgpu::BufferUsages::INDEX,
            );
            (vb, ib, (scene.triangles.len() * 3) as u32)
        });
        let plane_vertices = geometry::plane_vertices(&scene.planes);
        let planes = (!plane_vertices.is_empty()).then(|| {
            let buffer = init(
                "airway plane vertices",
                bytemuck::cast_slice(&plane_vertices),
                wgpu::BufferUsages::VERTEX,
            );
            (buffer, plane_vertices.len() as u32)
        });
        let rings: Vec<Ring> =
            scene.rings.iter().filter(|r| r.points.len() >= 2).cloned().collect();
        let capacity = geometry::ring_vertex_capacity(&rings);
        let ring_buffer = (capacity > 0).then(|| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("airway ring band vertices"),
                size: (capacity * size_of::<Vertex>()) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        });
        self.scene = Some(SceneBuffers {
            framing,
            rings,
            mesh,
            planes,
            ring_buffer,
            ring_scratch: Vec::with_capacity(capacity),
            ring_count: 0,
        });
        Ok(())
    }

    /// Whether a scene is uploaded.
    pub fn has_scene(&self) -> bool {
        self.scene.is_some()
    }

    /// Gets ready to draw the scene from `view` into a `width`×`height` target: re-creates the
    /// target only if the size changed, frames the camera, writes the uniforms and the ring
    /// bands. Creates no buffer.
    ///
    /// # Errors
    /// [`RenderError::NoScene`] before [`Self::set_scene`], [`RenderError::InvalidSize`] for a
    /// zero size or one past the device's limit, [`RenderError::InvalidScene`] when the scene
    /// cannot be framed.
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        width: u32,
        height: u32,
        view: &View,
    ) -> Result<(), RenderError> {
        scene::check_size(width, height, self.max_side)?;
        let scene = self.scene.as_mut().ok_or(RenderError::NoScene)?;
        let camera = camera::frame(&scene.framing, width, height, view)?;
        let uniforms = Uniforms::from_camera(&camera);
        queue.write_buffer(&self.uniform_buffer, 0, bytemuck::bytes_of(&uniforms));
        geometry::ring_vertices(&scene.rings, &camera, &mut scene.ring_scratch);
        scene.ring_count = scene.ring_scratch.len() as u32;
        if let (Some(buffer), false) = (&scene.ring_buffer, scene.ring_scratch.is_empty()) {
            queue.write_buffer(buffer, 0, bytemuck::cast_slice(&scene.ring_scratch));
        }
        if self.target.as_ref().is_none_or(|t| t.size() != (width, height)) {
            self.targets_created += 1;
            self.target = Some(self.create_target(device, width, height));
        }
        Ok(())
    }

    /// The target of the last [`Self::prepare`], if any.
    pub fn target(&self) -> Option<&Target> {
        self.target.as_ref()
    }

    /// Records one render pass that clears the target and draws the mesh, the planes and the
    /// ring bands, in that order.
    ///
    /// # Errors
    /// [`RenderError::NoScene`] before [`Self::set_scene`] and [`Self::prepare`].
    pub fn draw(&self, encoder: &mut wgpu::CommandEncoder) -> Result<(), RenderError> {
        let (Some(scene), Some(target)) = (&self.scene, &self.target) else {
            return Err(RenderError::NoScene);
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("airway render pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target.color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(BACKGROUND),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &target.depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        pass.set_bind_group(0, &self.bind_group, &[]);
        if let Some((vb, ib, count)) = &scene.mesh {
            pass.set_pipeline(&self.mesh_pipeline);
            pass.set_vertex_buffer(0, vb.slice(..));
            pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..*count, 0, 0..1);
        }
        if let Some((buffer, count)) = &scene.planes {
            pass.set_pipeline(&self.plane_pipeline);
            pass.set_vertex_buffer(0, buffer.slice(..));
            pass.draw(0..*count, 0..1);
        }
        if let (Some(buffer), 1..) = (&scene.ring_buffer, scene.ring_count) {
            pass.set_pipeline(&self.ring_pipeline);
            pass.set_vertex_buffer(0, buffer.slice(..));
            pass.draw(0..scene.ring_count, 0..1);
        }
        Ok(())
    }

    fn create_target(&self, device: &wgpu::Device, width: u32, height: u32) -> Target {
        let size = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
        let texture = |label, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = texture(
            "airway colour target",
            self.color_format,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
        );
        let depth =
            texture("airway depth target", DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let color_view = color.create_view(&wgpu::TextureViewDescriptor {
            label: Some("airway colour target view"),
            ..Default::default()
        });
        let depth_view = depth.create_view(&wgpu::TextureViewDescriptor {
            label: Some("airway depth target view"),
            ..Default::default()
        });
        Target { color, color_view, depth_view, width, height, generation: self.targets_created }
    }
}

/// One of the three scene pipelines. The mesh pipeline tests and writes depth; the plane
/// pipeline tests depth without writing it and blends; the ring pipeline ignores depth so
/// bands stay on top.
struct PipelineSpec<'a> {
    device: &'a wgpu::Device,
    layout: &'a wgpu::PipelineLayout,
    shader: &'a wgpu::ShaderModule,
    color_format: wgpu::TextureFormat,
    label: &'a str,
    fragment_entry: &'a str,
    /// Depth test, depth write.
    depth: (bool, bool),
    blend: Option<wgpu::BlendState>,
}

impl PipelineSpec<'_> {
    fn build(self) -> wgpu::RenderPipeline {
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4];
        let (depth_test, depth_write) = self.depth;
        let compare =
            if depth_test { wgpu::CompareFunction::Less } else { wgpu::CompareFunction::Always };
        self.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(self.label),
            layout: Some(self.layout),
            vertex: wgpu::VertexState {
                module: self.shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attributes,
                })],
            },
            primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(depth_write),
                depth_compare: Some(compare),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: self.shader,
                entry_point: Some(self.fragment_entry),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: self.color_format,
                    blend: self.blend,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
    }
}
