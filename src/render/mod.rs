//! GPU rendering of the reconstructed airway with wgpu, built once and fed per scene and view.
//!
//! | file | role |
//! |---|---|
//! | [`scene`] | plain data: [`Scene`], [`Ring`], [`View`], [`RenderError`] |
//! | `camera`, `geometry` | framing for a view; vertices (mesh, planes, view-facing ring bands) |
//! | [`renderer`] | [`Renderer`]: shader, pipelines, uniforms built once; scene buffers; target |
//! | [`offscreen`] | the report's RGBA8 image: a headless device + renderer cached per process |
//! | [`callback`] | the one egui bridge: a paint callback on eframe's device, no readback |
//!
//! Nothing here imports the pipeline, io or app modules.

mod camera;
mod geometry;

pub mod callback;
pub mod offscreen;
pub mod renderer;
pub mod scene;

pub use renderer::Renderer;
pub use scene::{RenderError, Ring, Scene, View};
