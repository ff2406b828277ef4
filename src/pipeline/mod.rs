//! Pure pipeline stages: no GUI, GPU, inference runtime or codec in here.

pub mod camera;
pub mod fov;
pub mod frame;
pub mod label;
pub mod light;
pub mod segment;
pub mod track;
