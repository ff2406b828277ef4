//! Offscreen rendering of an airway scene to RGBA8 pixels, for the report: the one place the
//! picture is read back to the CPU.
//!
//! A [`Headless`] context is a device of its own (no window) with a [`Renderer`] built once.
//! [`render`] and [`render_view`] share one such context per process, created on first use and
//! kept in a mutex; it is dropped and rebuilt on the next call only after a device or readback
//! failure. The viewpoint is oblique: behind and above the bronchoscope camera, looking at the
//! scene's bounding-box centre (see [`View`]).

use std::sync::{Mutex, PoisonError, mpsc};

pub use super::renderer::Renderer;
use super::scene;
pub use super::scene::{RenderError, Ring, Scene, View};

/// The report's image format: RGBA8, colours as written by the shader.
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// The process's shared headless context, made on first use.
static CONTEXT: Mutex<Option<Headless>> = Mutex::new(None);

/// Renders the scene to an RGBA8 image (row-major, width*height*4 bytes), from an oblique
/// viewpoint that shows the airway's inside: it looks at the scene's bounding-box centre from a
/// point behind and above the bronchoscope camera, rotated ~35° about the x axis and ~25° about
/// the y axis, perspective with the whole scene framed; dark background.
///
/// # Errors
/// [`RenderError::EmptyScene`] / [`RenderError::InvalidScene`] for a scene with nothing to draw
/// or inconsistent data, [`RenderError::InvalidSize`], [`RenderError::NoAdapter`] with no GPU and
/// no software adapter, [`RenderError::Device`] / [`RenderError::Readback`] when the GPU fails.
pub fn render(scene: &Scene, width: u32, height: u32) -> Result<Vec<u8>, RenderError> {
    render_view(scene, width, height, &View::default())
}

/// As [`render`], from the given [`View`] (orbit, zoom and pan). Uses the process's shared
/// context: the device and pipelines are made once, the scene is uploaded per call.
///
/// # Errors
/// As [`render`].
pub fn render_view(
    scene: &Scene,
    width: u32,
    height: u32,
    view: &View,
) -> Result<Vec<u8>, RenderError> {
    // Checked before any device is opened, so bad input fails the same with or without a GPU.
    scene::validate(scene)?;
    scene::check_size(width, height, u32::MAX)?;
    let mut guard = CONTEXT.lock().unwrap_or_else(PoisonError::into_inner);
    if guard.is_none() {
        *guard = Some(Headless::new()?);
    }
    let Some(context) = guard.as_mut() else {
        return Err(RenderError::Device("the shared render context is missing".into()));
    };
    let result = context.render(scene, width, height, view);
    if matches!(result, Err(RenderError::Device(_) | RenderError::Readback(_))) {
        *guard = None;
    }
    result
}

/// One line naming the adapter [`render`] uses, e.g. `"llvmpipe (LLVM ...) (Vulkan, Cpu)"`.
///
/// # Errors
/// As [`Headless::new`].
pub fn adapter_summary() -> Result<String, RenderError> {
    let mut guard = CONTEXT.lock().unwrap_or_else(PoisonError::into_inner);
    if guard.is_none() {
        *guard = Some(Headless::new()?);
    }
    guard
        .as_ref()
        .map(|c| c.adapter_summary.clone())
        .ok_or_else(|| RenderError::Device("the shared render context is missing".into()))
}

/// A window-less device and queue with a [`Renderer`] built once for RGBA8 images, and the
/// readback buffer of the last size.
pub struct Headless {
    device: wgpu::Device,
    queue: wgpu::Queue,
    renderer: Renderer,
    adapter_summary: String,
    /// Buffer, padded bytes per row, height.
    readback: Option<(wgpu::Buffer, u32, u32)>,
}

impl Headless {
    /// Opens an adapter (a GPU if any, else the software fallback), its device, and builds the
    /// renderer.
    ///
    /// # Errors
    /// [`RenderError::NoAdapter`] with no adapter at all, [`RenderError::Device`] when the
    /// device cannot be opened or the pipelines fail validation.
    pub fn new() -> Result<Self, RenderError> {
        let (adapter, device, queue) = pollster::block_on(open_device())?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let renderer = Renderer::new(&device, COLOR_FORMAT);
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Device(err.to_string()));
        }
        let info = adapter.get_info();
        let adapter_summary = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        Ok(Self { device, queue, renderer, adapter_summary, readback: None })
    }

    /// Uploads `scene` (see [`Renderer::set_scene`]).
    ///
    /// # Errors
    /// As [`Renderer::set_scene`], or [`RenderError::Device`] on a validation failure.
    pub fn set_scene(&mut self, scene: &Scene) -> Result<(), RenderError> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let result = self.renderer.set_scene(&self.device, scene);
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Device(err.to_string()));
        }
        result
    }

    /// Draws the uploaded scene from `view` into the renderer's target and waits for the GPU;
    /// nothing is read back. This is what a view change costs.
    ///
    /// # Errors
    /// As [`Renderer::prepare`], or [`RenderError::Device`] when the GPU fails.
    pub fn draw(&mut self, width: u32, height: u32, view: &View) -> Result<(), RenderError> {
        self.submit(width, height, view, false).map(|_| ())
    }

    /// Uploads `scene` and renders it from `view` to RGBA8 pixels (row-major,
    /// `width*height*4` bytes).
    ///
    /// # Errors
    /// As [`render`].
    pub fn render(
        &mut self,
        scene: &Scene,
        width: u32,
        height: u32,
        view: &View,
    ) -> Result<Vec<u8>, RenderError> {
        self.set_scene(scene)?;
        self.render_uploaded(width, height, view)
    }

    /// Renders the uploaded scene from `view` to RGBA8 pixels.
    ///
    /// # Errors
    /// As [`render`].
    pub fn render_uploaded(
        &mut self,
        width: u32,
        height: u32,
        view: &View,
    ) -> Result<Vec<u8>, RenderError> {
        self.submit(width, height, view, true)?;
        self.read_pixels()
    }

    /// The renderer, e.g. to check its state.
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// Prepares, encodes the pass (and the copy to the readback buffer when `copy`), submits
    /// and waits for the GPU.
    fn submit(
        &mut self,
        width: u32,
        height: u32,
        view: &View,
        copy: bool,
    ) -> Result<(), RenderError> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let encoded = self.encode(width, height, view, copy);
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Device(err.to_string()));
        }
        self.queue.submit([encoded?]);
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(())
    }

    fn encode(
        &mut self,
        width: u32,
        height: u32,
        view: &View,
        copy: bool,
    ) -> Result<wgpu::CommandBuffer, RenderError> {
        self.renderer.prepare(&self.device, &self.queue, width, height, view)?;
        let mut encoder = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("offscreen encoder"),
        });
        self.renderer.draw(&mut encoder)?;
        if copy {
            let target = self.renderer.target().ok_or(RenderError::NoScene)?;
            let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
                * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
            if self.readback.as_ref().is_none_or(|r| (r.1, r.2) != (padded_row, height)) {
                let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("offscreen readback buffer"),
                    size: u64::from(padded_row) * u64::from(height),
                    usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                    mapped_at_creation: false,
                });
                self.readback = Some((buffer, padded_row, height));
            }
            let Some((buffer, _, _)) = &self.readback else {
                return Err(RenderError::Readback("no readback buffer".into()));
            };
            encoder.copy_texture_to_buffer(
                target.color().as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(padded_row),
                        rows_per_image: Some(height),
                    },
                },
                wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
            );
        }
        Ok(encoder.finish())
    }

    /// Maps the readback buffer filled by the last submit and strips the row padding.
    fn read_pixels(&self) -> Result<Vec<u8>, RenderError> {
        let (Some((buffer, padded_row, height)), Some(target)) =
            (&self.readback, self.renderer.target())
        else {
            return Err(RenderError::Readback("nothing was rendered".into()));
        };
        let (width, _) = target.size();
        let (tx, rx) = mpsc::channel();
        buffer.map_async(wgpu::MapMode::Read, .., move |result| {
            // The receiver only goes away if this function already returned.
            let _ = tx.send(result);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|_| RenderError::Readback("the map callback never ran".into()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let row = (width * 4) as usize;
        let mut pixels = Vec::with_capacity(row * *height as usize);
        {
            let mapped =
                buffer.get_mapped_range(..).map_err(|e| RenderError::Readback(e.to_string()))?;
            for chunk in mapped.chunks(*padded_row as usize).take(*height as usize) {
                pixels.extend(chunk.iter().take(row));
            }
        }
        buffer.unmap();
        Ok(pixels)
    }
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
