//! Pure pipeline stages: no GUI, GPU, inference runtime or codec in here.

pub mod camera;
pub mod cloud;
pub mod depth;
pub mod filter;
pub mod fov;
pub mod frame;
pub mod grade;
pub mod label;
pub mod light;
pub mod median;
pub mod section;
pub mod segment;
pub mod selfcal;
pub mod sfs;
pub mod slic;
pub mod start;
pub mod stenosis;
pub mod track;
