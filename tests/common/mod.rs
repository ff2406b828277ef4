//! Shared helpers for end-to-end tests: phantoms rendered once and cached under
//! the target directory, keyed by their parameters and the generator's source.

#![allow(dead_code, clippy::unwrap_used)]

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};

use stenoscope::synth::SynthParams;
use stenoscope::synth::airway::Stenosis;

/// The generator's source: a change to it invalidates every cached phantom.
const GENERATOR: &str = concat!(
    include_str!("../../src/synth/airway.rs"),
    include_str!("../../src/synth/render.rs"),
    include_str!("../../src/synth/mod.rs"),
    include_str!("../../src/synth/output.rs"),
    include_str!("../../src/synth/noise.rs"),
    include_str!("../../src/io/mp4_writer.rs"),
);

/// Small, fast test phantoms: 160×128, 120 frames.
pub fn small(stenosis: Option<Stenosis>) -> SynthParams {
    SynthParams { frames: 120, width: 160, height: 128, stenosis, ..SynthParams::default() }
}

/// The named test cases, mild to severe, eccentric, long and short, pinhole and fisheye, FOV border, healthy.
pub fn cases() -> Vec<(&'static str, SynthParams)> {
    use stenoscope::synth::Lens;
    let s = |ax, ay, ox, oy, length_mm| Some(Stenosis { ax, ay, ox, oy, length_mm });
    vec![
        ("pinhole", small(s(0.5, 0.55, 0.0, 0.0, 5.5))),
        ("fisheye", SynthParams { lens: Lens::Fisheye, fov_deg: 120.0, seed: 2, ..small(s(0.55, 0.5, 0.0, 0.0, 5.5)) }),
        (
            "fov_border",
            SynthParams { lens: Lens::Fisheye, fov_deg: 120.0, fov_border: true, seed: 3, ..small(s(0.6, 0.6, 0.0, 0.0, 5.5)) },
        ),
        ("mild", SynthParams { seed: 4, ..small(s(0.8, 0.85, 0.0, 0.0, 5.5)) }),
        ("severe", SynthParams { seed: 5, ..small(s(0.3, 0.3, 0.1, 0.0, 5.5)) }),
        ("eccentric", SynthParams { seed: 6, ..small(s(0.45, 0.5, 0.3, -0.2, 5.5)) }),
        ("long", SynthParams { seed: 7, ..small(s(0.5, 0.5, 0.0, 0.0, 14.0)) }),
        // Short and steep: its entry faces the scope and shines (specular).
        ("short", SynthParams { seed: 22, ..small(s(0.5, 0.5, 0.0, 0.0, 3.0)) }),
        ("healthy", SynthParams { seed: 8, ..small(None) }),
    ]
}

fn key(params: &SynthParams) -> String {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    GENERATOR.hash(&mut h);
    format!("{params:?}").hash(&mut h);
    format!("{:016x}", h.finish())
}

/// Renders `params` once into the target directory and returns the folder.
pub fn phantom(name: &str, params: &SynthParams) -> PathBuf {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("phantoms");
    let dir = root.join(format!("{name}-{}", key(params)));
    if dir.join("gt.json").exists() {
        return dir;
    }
    std::fs::create_dir_all(&root).unwrap();
    // Render beside, then rename, so parallel tests never see half a phantom.
    let tmp = root.join(format!(".tmp-{name}-{}-{:?}", std::process::id(), std::thread::current().id()));
    let _ = std::fs::remove_dir_all(&tmp);
    stenoscope::synth::output::write(&tmp, params, 30, &|_, _| {}).unwrap();
    if std::fs::rename(&tmp, &dir).is_err() {
        // Another test won the race; its copy is identical.
        let _ = std::fs::remove_dir_all(&tmp);
    }
    dir
}

pub fn gt(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("gt.json")).unwrap()).unwrap()
}

pub fn interval(gt: &serde_json::Value) -> (usize, usize) {
    let a = gt["keyframe_interval"].as_array().unwrap();
    (a[0].as_u64().unwrap() as usize, a[1].as_u64().unwrap() as usize)
}

/// A copy of the committed demo procedure in a temporary folder (sidecars are written beside the video).
pub fn demo_copy() -> (tempfile::TempDir, PathBuf) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/demo");
    let dir = tempfile::tempdir().unwrap();
    for f in ["video.mp4", "calib.json", "gt.json"] {
        std::fs::copy(root.join(f), dir.path().join(f)).unwrap();
    }
    let v = dir.path().join("video.mp4");
    (dir, v)
}
