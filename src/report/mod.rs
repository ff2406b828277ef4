//! The clinical report: a one-page PDF a clinician can file (krilla, embedded
//! DejaVu Sans), with the keyframe and its overlay, the 3D model with both
//! sections, the area profile, the results and the research-use notices.
//!
//! Privacy: nothing here names the video file; the label and operator appear
//! only as the user typed them.

pub mod overlay;
pub mod pdf;
pub mod scene;
