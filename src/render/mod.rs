//! GPU rendering with wgpu: offscreen images of the reconstructed airway for the stenosis
//! report (and later the app). This module knows nothing about egui or windows; it turns a
//! [`offscreen::Scene`] into RGBA8 pixels.

pub mod offscreen;
