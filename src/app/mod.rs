//! The review application's state and background work, egui-free so that tests
//! drive it headless (the window is a thin layer over this).

pub mod jobs;
pub mod sidecar;
pub mod state;
pub mod ui;
