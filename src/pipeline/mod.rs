//! Pure pipeline stages: no GUI, GPU, inference runtime or codec in here.

pub mod fov;
pub mod frame;
pub mod label;
pub mod segment;
pub mod track;
