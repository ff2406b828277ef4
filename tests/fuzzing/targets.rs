//! The parsers of outside input, one [`Target`] each. Adding a parser is one
//! entry in [`TARGETS`], one `run_*` function and a folder of seeds under
//! `fuzz/seeds/NAME/`.

use std::path::Path;

use stenoscope::io::FrameSource;

use super::mutate::Fields;

pub struct Target {
    pub name: &'static str,
    /// Mutated inputs per run (scaled by `STENOSCOPE_FUZZ_SCALE`).
    pub inputs: usize,
    /// Inputs per child process.
    pub chunk: usize,
    pub fields: Fields,
    /// Where an input is written, relative to the child's scratch folder.
    pub file: &'static str,
    /// What every error message must contain: the name of the file at fault.
    pub names: &'static str,
    /// Parses the input in the scratch folder; returns the error messages that
    /// must name the file (empty: a valid result). Checks on a valid result panic.
    pub run: fn(&Path) -> Vec<String>,
}

pub const TARGETS: &[Target] = &[
    Target {
        name: "mp4",
        inputs: 10_000,
        chunk: 2_500,
        fields: Fields::Mp4,
        file: "input.mp4",
        names: "input.mp4",
        run: run_mp4,
    },
    Target {
        name: "h264",
        inputs: 10_000,
        chunk: 2_500,
        fields: Fields::H264,
        file: "input.mp4",
        names: "input.mp4",
        run: run_mp4,
    },
    Target {
        name: "dicom",
        inputs: 10_000,
        chunk: 2_500,
        fields: Fields::Dicom,
        file: "input.dcm",
        names: "input.dcm",
        run: run_dicom,
    },
    Target {
        name: "png",
        inputs: 10_000,
        chunk: 5_000,
        fields: Fields::Png,
        file: "frames/000000.png",
        names: "frames",
        run: run_folder,
    },
    Target {
        name: "jpeg",
        inputs: 10_000,
        chunk: 5_000,
        fields: Fields::Jpeg,
        file: "frames/000000.jpg",
        names: "frames",
        run: run_folder,
    },
    Target {
        name: "calib_json",
        inputs: 10_000,
        chunk: 5_000,
        fields: Fields::Text,
        file: "calib.json",
        names: "calib.json",
        run: run_calib,
    },
    Target {
        name: "vicalib_xml",
        inputs: 10_000,
        chunk: 5_000,
        fields: Fields::Text,
        file: "calib.xml",
        names: "calib.xml",
        run: run_calib,
    },
    Target {
        name: "sidecar",
        inputs: 10_000,
        chunk: 5_000,
        fields: Fields::Text,
        file: "v.mp4.stenoscope.json",
        names: "v.mp4.stenoscope.json",
        run: run_sidecar,
    },
    Target {
        name: "gt_json",
        inputs: 10_000,
        chunk: 5_000,
        fields: Fields::Text,
        file: "gt.json",
        names: "gt.json",
        run: run_gt,
    },
    Target {
        name: "npy",
        inputs: 10_000,
        chunk: 5_000,
        // The integer fields of an .npy are the shape's numbers in its text header.
        fields: Fields::Text,
        file: "depth.npy",
        names: "depth.npy",
        run: run_npy,
    },
    Target {
        name: "fov_png",
        inputs: 10_000,
        chunk: 5_000,
        fields: Fields::Png,
        file: "mask.png",
        names: "mask.png",
        run: run_fov_png,
    },
    Target {
        name: "onnx",
        inputs: 1_000,
        chunk: 500,
        fields: Fields::Binary,
        file: "model.onnx",
        names: "model.onnx",
        run: run_onnx,
    },
];

pub fn target(name: &str) -> &'static Target {
    TARGETS.iter().find(|t| t.name == name).unwrap_or_else(|| panic!("no fuzz target {name}"))
}

/// Opens the MP4, reads up to 24 frames in order, then seeks back and forth.
fn run_mp4(dir: &Path) -> Vec<String> {
    match stenoscope::io::mp4::open(&dir.join("input.mp4")) {
        Ok(mut s) => read_frames(&mut s),
        Err(e) => vec![e.to_string()],
    }
}

/// Opens the DICOM file as the app and CLI do, then reads it as [`run_mp4`] does.
fn run_dicom(dir: &Path) -> Vec<String> {
    match stenoscope::io::open(&dir.join("input.dcm")) {
        Ok(mut s) => read_frames(s.as_mut()),
        Err(e) => vec![e.to_string()],
    }
}

/// Reads up to 24 frames in order, then seeks back and forth; the errors met.
fn read_frames(source: &mut dyn FrameSource) -> Vec<String> {
    let info = source.info().clone();
    assert!(info.width > 0 && info.height > 0 && info.frames > 0, "{info:?}");
    let starts = source.chunk_starts();
    assert!(starts.first() == Some(&0) && starts.iter().all(|&s| s < info.frames), "{starts:?}");
    let n = info.frames.min(24);
    let mut errors = Vec::new();
    for i in (0..n).chain([n - 1, 0, n / 2]) {
        match source.frame(i) {
            Ok(f) => assert!(
                f.width == info.width
                    && f.height == info.height
                    && f.data.len() == f.width * f.height * 3,
                "frame {i}: {}x{} with {} bytes, source {info:?}",
                f.width,
                f.height,
                f.data.len()
            ),
            Err(e) => errors.push(e.to_string()),
        }
    }
    errors
}

/// Opens the one-frame folder and decodes its frame.
fn run_folder(dir: &Path) -> Vec<String> {
    let mut source = match stenoscope::io::folder::FolderSource::open(&dir.join("frames")) {
        Ok(s) => s,
        Err(e) => return vec![e.to_string()],
    };
    match source.frame(0) {
        Ok(f) => {
            assert_eq!(f.data.len(), f.width * f.height * 3);
            Vec::new()
        }
        Err(e) => vec![e.to_string()],
    }
}

fn run_calib(dir: &Path) -> Vec<String> {
    let file = if dir.join("calib.json").exists() { "calib.json" } else { "calib.xml" };
    match stenoscope::io::calib::load(&dir.join(file)) {
        Ok(c) => {
            let cam = c.camera;
            assert!(cam.width > 0 && cam.height > 0 && cam.fx > 0.0 && cam.fy > 0.0, "{cam:?}");
            assert!(cam.cx.is_finite() && cam.cy.is_finite() && c.light.gamma > 0.0, "{c:?}");
            Vec::new()
        }
        Err(e) => vec![e.to_string()],
    }
}

fn run_sidecar(dir: &Path) -> Vec<String> {
    match stenoscope::app::sidecar::load(&dir.join("v.mp4")) {
        Ok(Some(a)) => {
            assert_eq!(a.version, stenoscope::app::sidecar::SCHEMA_VERSION);
            assert!(a.optimal_interval.is_none_or(|[x, y]| x <= y), "{a:?}");
            Vec::new()
        }
        Ok(None) => panic!("the sidecar was written but not found"),
        Err(e) => vec![e.to_string()],
    }
}

fn run_gt(dir: &Path) -> Vec<String> {
    match stenoscope::eval::dataset::read_gt(&dir.join("gt.json")) {
        Ok(gt) => {
            assert!(gt.keyframe_interval.is_none_or(|(a, b)| a <= b), "{gt:?}");
            Vec::new()
        }
        Err(e) => vec![e.to_string()],
    }
}

/// Reads a `--fov mask:PNG` for a 16×16 video (the seeds' size).
fn run_fov_png(dir: &Path) -> Vec<String> {
    match stenoscope::io::fov_png::read(&dir.join("mask.png"), 16, 16) {
        Ok(m) => {
            assert!(m.area_px() > 0 && m.area_px() <= 256, "{m:?}");
            Vec::new()
        }
        Err(e) => vec![e.to_string()],
    }
}

fn run_npy(dir: &Path) -> Vec<String> {
    match stenoscope::io::npy::read_f32(&dir.join("depth.npy")) {
        Ok((w, h, data)) => {
            assert_eq!(Some(data.len()), w.checked_mul(h), "{w}x{h}");
            Vec::new()
        }
        Err(e) => vec![e.to_string()],
    }
}

/// Loads the model as a depth model and, when it loads, runs it on a small frame.
fn run_onnx(dir: &Path) -> Vec<String> {
    use stenoscope::pipeline::camera::{Camera, LensModel};
    use stenoscope::pipeline::depth::DepthEstimator;
    use stenoscope::pipeline::fov::FovMask;
    use stenoscope::pipeline::frame::RgbFrame;
    let mut model = match stenoscope::io::onnx_depth::OnnxDepth::load(&dir.join("model.onnx")) {
        Ok(m) => m,
        Err(e) => return vec![e.to_string()],
    };
    let (w, h) = (16, 12);
    let frame = RgbFrame {
        width: w,
        height: h,
        data: (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect(),
    };
    let camera = Camera {
        model: LensModel::Pinhole,
        width: w,
        height: h,
        fx: 8.0,
        fy: 8.0,
        cx: 7.5,
        cy: 5.5,
    };
    // A model that loads may still fail at run time: that error is the caller's to
    // put in context, so only its arrival (no panic, abort or hang) is checked.
    if let Ok(d) = model.estimate(&frame, &camera, &FovMask::full(w, h)) {
        assert_eq!((d.width, d.height), (w, h));
    }
    Vec::new()
}
