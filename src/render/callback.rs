//! The one bridge between egui and the GPU: the app's 3D view drawn on eframe's own device
//! through an egui paint callback, with no readback to the CPU.
//!
//! # Use
//! ```ignore
//! // Once, in the app's `new(cc)`:
//! if let Some(rs) = cc.wgpu_render_state.as_ref() {
//!     stenoscope::render::callback::register(rs);
//! }
//! // Every frame, in the 3D view's `_ui` function:
//! let (rect, _response) = ui.allocate_exact_size(size, egui::Sense::drag());
//! ui.painter().add(callback::paint_callback(rect, scene.clone(), scene_id, view));
//! ```
//! `scene` is an `Arc<Scene>` the app keeps; `scene_id` names its content, so bump it whenever
//! the scene changes (a new analysis, a colour mode): the scene is uploaded only when the id
//! differs from the last frame's. A drag changes only the [`View`], which costs uniform and
//! ring-band writes and one render pass.
//!
//! # How
//! [`register`] puts a [`Renderer`] (built once for `render_state.target_format` without its
//! sRGB suffix) and a small blit pipeline into egui's `callback_resources`. Each frame,
//! [`CallbackTrait::prepare`] uploads the scene if `scene_id` changed, prepares the view for
//! the callback rect's size in pixels (the target is re-created only when that size changes) and
//! records the renderer's pass, with its own depth buffer, into egui's encoder. Then
//! [`CallbackTrait::paint`] draws the target with one triangle into egui's pass, which has no
//! depth buffer by default.
//!
//! # Limits
//! One 3D view per frame: the renderer has one target, so two callbacks in one frame would both
//! show the last one's picture. An app that turns on eframe's depth buffer or multisampling must
//! say so with [`register_with_pass`], as the blit pipeline has to match egui's pass. Errors
//! (an empty scene, a size past the device's limit) draw nothing and are kept for
//! [`last_error`].

use std::sync::Arc;

use eframe::egui;
use eframe::egui_wgpu::{self, CallbackResources, CallbackTrait, ScreenDescriptor};
use egui::epaint::ViewportInPixels;

use super::renderer::Renderer;
use super::scene::{RenderError, Scene, View};

/// What egui's render pass holds besides its colour target; the blit pipeline must match it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PassFormat {
    /// eframe's `NativeOptions::depth_buffer` / `stencil_buffer` as a format, `None` by default.
    pub depth_stencil_format: Option<wgpu::TextureFormat>,
    /// eframe's `NativeOptions::multisampling`, 1 (off) by default.
    pub msaa_samples: u32,
}

impl Default for PassFormat {
    fn default() -> Self {
        Self { depth_stencil_format: None, msaa_samples: 1 }
    }
}

/// Builds the 3D view's renderer on the app's device and stores it in egui's callback
/// resources, for eframe's default pass (no depth buffer, no multisampling) as in kittest.
/// Call once, from the app's `new(cc)` with `cc.wgpu_render_state`.
pub fn register(render_state: &egui_wgpu::RenderState) {
    register_with_pass(render_state, PassFormat::default());
}

/// As [`register`], for an egui pass with a depth buffer or multisampling.
pub fn register_with_pass(render_state: &egui_wgpu::RenderState, pass: PassFormat) {
    let resources = ViewResources::new(&render_state.device, render_state.target_format, pass);
    render_state.renderer.write().callback_resources.insert(resources);
}

/// The paint callback that draws `scene` from `view` into `rect`. Add it with
/// `ui.painter().add(...)` each frame; the scene is uploaded again only when `scene_id`
/// differs from the previous frame's.
pub fn paint_callback(
    rect: egui::Rect,
    scene: Arc<Scene>,
    scene_id: u64,
    view: View,
) -> egui::PaintCallback {
    egui_wgpu::Callback::new_paint_callback(rect, ViewCallback { rect, scene, scene_id, view })
}

/// The error of the last frame's 3D view, if it drew nothing; `None` before [`register`].
pub fn last_error(render_state: &egui_wgpu::RenderState) -> Option<String> {
    let renderer = render_state.renderer.read();
    let resources = renderer.callback_resources.get::<ViewResources>()?;
    resources.error.as_ref().map(ToString::to_string)
}

/// One frame's request, moved into egui's paint list.
struct ViewCallback {
    rect: egui::Rect,
    scene: Arc<Scene>,
    scene_id: u64,
    view: View,
}

impl CallbackTrait for ViewCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        screen_descriptor: &ScreenDescriptor,
        egui_encoder: &mut wgpu::CommandEncoder,
        callback_resources: &mut CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(resources) = callback_resources.get_mut::<ViewResources>() {
            resources.ready = false;
            match resources.prepare(device, queue, screen_descriptor, egui_encoder, self) {
                Ok(()) => {
                    resources.ready = true;
                    resources.error = None;
                }
                Err(e) => resources.error = Some(e),
            }
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        render_pass: &mut wgpu::RenderPass<'static>,
        callback_resources: &CallbackResources,
    ) {
        let Some(resources) = callback_resources.get::<ViewResources>() else {
            return;
        };
        if let (true, Some((bind_group, _))) = (resources.ready, &resources.picture) {
            render_pass.set_pipeline(&resources.blit.pipeline);
            render_pass.set_bind_group(0, bind_group, &[]);
            render_pass.draw(0..3, 0..1);
        }
    }
}

/// What lives in egui's callback resources: the renderer, the blit and the frame's state.
struct ViewResources {
    renderer: Renderer,
    blit: Blit,
    /// The uploaded scene's id (also when its upload failed, so it is not retried per frame).
    scene_id: Option<u64>,
    /// Bind group of the renderer's target and the target generation it views.
    picture: Option<(wgpu::BindGroup, u64)>,
    /// Whether this frame's prepare succeeded, so paint may draw.
    ready: bool,
    error: Option<RenderError>,
}

impl ViewResources {
    fn new(device: &wgpu::Device, target_format: wgpu::TextureFormat, pass: PassFormat) -> Self {
        Self {
            renderer: Renderer::new(device, target_format.remove_srgb_suffix()),
            blit: Blit::new(device, target_format, pass),
            scene_id: None,
            picture: None,
            ready: false,
            error: None,
        }
    }

    fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        screen: &ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        request: &ViewCallback,
    ) -> Result<(), RenderError> {
        if self.scene_id != Some(request.scene_id) {
            self.scene_id = Some(request.scene_id);
            self.renderer.set_scene(device, &request.scene)?;
        }
        if !self.renderer.has_scene() {
            return Err(RenderError::NoScene);
        }
        // The same rounding egui uses for the viewport it sets before `paint`.
        let px = ViewportInPixels::from_points(
            &request.rect,
            screen.pixels_per_point,
            screen.size_in_pixels,
        );
        let (width, height) = (px.width_px.max(0) as u32, px.height_px.max(0) as u32);
        self.renderer.prepare(device, queue, width, height, &request.view)?;
        self.renderer.draw(encoder)?;
        let target = self.renderer.target().ok_or(RenderError::NoScene)?;
        if self.picture.as_ref().is_none_or(|(_, g)| *g != target.generation()) {
            let bind_group = self.blit.bind(device, target.color_view());
            self.picture = Some((bind_group, target.generation()));
        }
        Ok(())
    }
}

/// The pipeline that draws the renderer's target into egui's pass.
struct Blit {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
}

impl Blit {
    fn new(device: &wgpu::Device, target_format: wgpu::TextureFormat, pass: PassFormat) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("3D view blit.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/blit.wgsl").into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("3D view blit layout"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("3D view blit pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let depth_stencil = pass.depth_stencil_format.map(|format| wgpu::DepthStencilState {
            format,
            depth_write_enabled: Some(false),
            depth_compare: Some(wgpu::CompareFunction::Always),
            stencil: Default::default(),
            bias: Default::default(),
        });
        let fragment_entry = if target_format.is_srgb() { "fs_blit_srgb" } else { "fs_blit" };
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("3D view blit pipeline"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_blit"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil,
            multisample: wgpu::MultisampleState {
                count: pass.msaa_samples.max(1),
                ..Default::default()
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some(fragment_entry),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: target_format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("3D view blit sampler"),
            ..Default::default()
        });
        Self { pipeline, layout, sampler }
    }

    fn bind(&self, device: &wgpu::Device, picture: &wgpu::TextureView) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("3D view blit bind group"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(picture),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
            ],
        })
    }
}
