//! The review application. Everything but the drawing is egui-free so that
//! tests drive it headless: [`app_state::AppState`] holds the whole state,
//! [`jobs`] and [`frames`] do the work off the UI thread, and [`ui`] with the
//! [`panels`] only draws that state.

pub mod app_state;
pub mod demo;
pub mod frames;
pub mod jobs;
pub mod panels;
pub mod sidecar;
pub mod state;
pub mod ui;
