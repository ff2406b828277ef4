//! The window's panels, one file each; each draws part of [`super::app_state::AppState`].

pub mod keyframe;
pub mod menu;
pub mod plot;
pub mod report;
pub mod results;
pub mod timeline;
pub mod views;
