//! Shared helpers for end-to-end tests: phantoms rendered once and cached under
//! the target directory, keyed by their parameters and the generator's source.

#![allow(dead_code, clippy::unwrap_used)]

use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

pub mod dicom;
pub mod scope;

use stenoscope::synth::SynthParams;
use stenoscope::synth::airway::Stenosis;

/// The generator's source: a change to it invalidates every cached phantom.
const GENERATOR: &str = concat!(
    include_str!("../../src/synth/airway.rs"),
    include_str!("../../src/synth/approach.rs"),
    include_str!("../../src/synth/approach_path.rs"),
    include_str!("../../src/synth/render.rs"),
    include_str!("../../src/synth/mod.rs"),
    include_str!("../../src/synth/output.rs"),
    include_str!("../../src/synth/noise.rs"),
    include_str!("../../src/synth/mismatch/mod.rs"),
    include_str!("../../src/synth/mismatch/shade.rs"),
    include_str!("../../src/synth/mismatch/bounce.rs"),
    include_str!("../../src/synth/mismatch/perturbation.rs"),
    include_str!("../../src/synth/mismatch/suite.rs"),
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
        (
            "fisheye",
            SynthParams {
                lens: Lens::Fisheye,
                fov_deg: 120.0,
                seed: 2,
                ..small(s(0.55, 0.5, 0.0, 0.0, 5.5))
            },
        ),
        (
            "fov_border",
            SynthParams {
                lens: Lens::Fisheye,
                fov_deg: 120.0,
                fov_border: true,
                seed: 3,
                ..small(s(0.6, 0.6, 0.0, 0.0, 5.5))
            },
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

/// Phantoms that begin in the oropharynx (a 72–88-frame approach, then the
/// ordinary 100 frames, 120 for a long stenosis), small: 128×96, with stenoses mild to severe, eccentric,
/// long and short, healthy airways, pinhole and fisheye, with and without a FOV border.
pub fn oropharynx_cases() -> Vec<(String, SynthParams)> {
    use stenoscope::synth::Lens;
    let s = |ax, ay, ox, oy, length_mm| Some(Stenosis { ax, ay, ox, oy, length_mm });
    let stenoses = [
        s(0.5, 0.55, 0.0, 0.0, 5.5),
        s(0.8, 0.85, 0.0, 0.0, 5.5),
        s(0.3, 0.3, 0.1, 0.0, 5.5),
        s(0.45, 0.5, 0.3, -0.2, 5.5),
        s(0.5, 0.5, 0.0, 0.0, 14.0),
        s(0.6, 0.6, 0.0, 0.1, 3.0),
        None,
    ];
    (0..20u64)
        .map(|i| {
            let fisheye = i % 3 == 1;
            let stenosis = stenoses[(i as usize) % stenoses.len()];
            // The ordinary path after the approach; a long stenosis is reached later.
            let ordinary = if stenosis.is_some_and(|s| s.length_mm > 10.0) { 120 } else { 100 };
            let approach = 72 + 4 * (i % 5) as usize;
            let params = SynthParams {
                frames: approach + ordinary,
                approach_frames: approach,
                width: 128,
                height: 96,
                lens: if fisheye { Lens::Fisheye } else { Lens::Pinhole },
                fov_deg: if fisheye { 120.0 } else { 110.0 },
                fov_border: i % 5 == 4,
                stenosis,
                noise: 2.0 + 0.5 * (i % 3) as f64,
                seed: 100 + i,
                ..SynthParams::default()
            };
            (format!("oro{i:02}"), params)
        })
        .collect()
}

/// A hash of the generator's source and `what`: the cache key of a fixture made from `what`.
pub fn key(what: &str) -> String {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    GENERATOR.hash(&mut h);
    what.hash(&mut h);
    format!("{:016x}", h.finish())
}

/// Marks a finished fixture folder (written last, before the rename).
const COMPLETE: &str = ".fixture-complete";

/// The process-wide lock of one fixture folder: threads of one test binary build it once.
fn lock_for(dir: &Path) -> Arc<Mutex<()>> {
    static LOCKS: OnceLock<Mutex<HashMap<PathBuf, Arc<Mutex<()>>>>> = OnceLock::new();
    let mut locks = LOCKS.get_or_init(Default::default).lock().unwrap_or_else(|e| e.into_inner());
    locks.entry(dir.to_path_buf()).or_default().clone()
}

/// The one way to make a cached test fixture: `build` fills an empty folder, once.
///
/// Threads of one process take a lock per fixture, so one builds and the others
/// wait for it. Each builder writes into a temporary folder of its own (process id
/// and a counter) and renames it into place when complete, so separate processes
/// (nextest, two `cargo test` runs) never see half a fixture either: the loser of
/// a rename race drops its identical copy.
pub fn fixture_in(root: &Path, name: &str, key: &str, build: impl FnOnce(&Path)) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = root.join(format!("{name}-{key}"));
    let lock = lock_for(&dir);
    let _guard = lock.lock().unwrap_or_else(|e| e.into_inner());
    if dir.join(COMPLETE).exists() {
        return dir;
    }
    std::fs::create_dir_all(root).unwrap();
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = root.join(format!(".tmp-{name}-{key}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    build(&tmp);
    std::fs::write(tmp.join(COMPLETE), b"").unwrap();
    if let Err(e) = std::fs::rename(&tmp, &dir) {
        // Another process won the race (its copy is identical), or a stale
        // incomplete folder is in the way.
        if !dir.join(COMPLETE).exists() {
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::rename(&tmp, &dir).unwrap_or_else(|e2| {
                panic!("{}: cannot move the fixture into place: {e}; {e2}", dir.display())
            });
        }
        let _ = std::fs::remove_dir_all(&tmp);
    }
    dir
}

/// [`fixture_in`] the tests' cache, `CARGO_TARGET_TMPDIR` (which `.ci/run` wipes).
pub fn fixture(name: &str, key: &str, build: impl FnOnce(&Path)) -> PathBuf {
    fixture_in(Path::new(env!("CARGO_TARGET_TMPDIR")), name, key, build)
}

/// Renders `params` once into the fixture cache and returns the folder.
pub fn phantom(name: &str, params: &SynthParams) -> PathBuf {
    phantom_in(Path::new(env!("CARGO_TARGET_TMPDIR")), name, params)
}

/// Renders `params` once into `root`.
pub fn phantom_in(root: &Path, name: &str, params: &SynthParams) -> PathBuf {
    rendered_in(root, name, &format!("{params:?}"), |tmp| {
        stenoscope::synth::output::write(tmp, params, 30, &|_, _| {}).unwrap();
    })
}

/// A phantom made once by `build` into the fixture cache's `phantoms/`, keyed
/// by the generator's source and `what` (the parameters `build` renders from).
pub fn rendered(name: &str, what: &str, build: impl FnOnce(&Path)) -> PathBuf {
    rendered_in(Path::new(env!("CARGO_TARGET_TMPDIR")), name, what, build)
}

/// [`rendered`] into `root`.
pub fn rendered_in(root: &Path, name: &str, what: &str, build: impl FnOnce(&Path)) -> PathBuf {
    fixture_in(&root.join("phantoms"), name, &key(what), build)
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

/// The demo with the NAL length field of frame `frame`'s sample set past the
/// sample's end (a damaged packet). Its sync samples are frames 0, 25, 50, 75, 100.
pub fn damaged(dir: &Path, frame: u32) -> PathBuf {
    let demo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/demo");
    let src = demo.join("video.mp4");
    let mut data = std::fs::read(&src).unwrap();
    let f = std::fs::File::open(&src).unwrap();
    let size = f.metadata().unwrap().len();
    let mut mp4 = mp4::Mp4Reader::read_header(std::io::BufReader::new(f), size).unwrap();
    let track = *mp4.tracks().keys().next().unwrap();
    let sample = mp4.read_sample(track, frame + 1).unwrap().unwrap();
    let bytes: &[u8] = sample.bytes.as_ref();
    let probe = &bytes[..bytes.len().min(256)];
    let at = data.windows(probe.len()).position(|w| w == probe).unwrap();
    data[at..at + 4].copy_from_slice(&[0xff; 4]);
    let out = dir.join("damaged.mp4");
    std::fs::write(&out, data).unwrap();
    std::fs::copy(demo.join("calib.json"), dir.join("calib.json")).unwrap();
    out
}

/// The first four sequences of the phantom dataset (patients A and B, B repeated), cached.
pub fn bench_dataset() -> PathBuf {
    let args =
        ["synth", "--dataset", "--dataset-sequences", "4", "--frames", "120", "--size", "160x128"];
    fixture("bench-dataset", &key(&args.join(" ")), |tmp| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_stenoscope"))
            .args(args)
            .arg(tmp)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    })
}

/// The keyframe pass over `input` with the default parameters and `fov`.
pub fn keyframe_pass(
    input: &Path,
    fov: stenoscope::pipeline::fov::FovSpec,
) -> stenoscope::workflow::keyframe::KeyframeResult {
    use stenoscope::workflow::keyframe::{self, KeyframeOptions, KeyframeParams};
    let mut src = stenoscope::io::open(input).unwrap();
    let opts = KeyframeOptions { fov, ..KeyframeOptions::default() };
    let never = std::sync::atomic::AtomicBool::new(false);
    keyframe::run(src.as_mut(), &KeyframeParams::default(), &opts, &|_, _| {}, &never).unwrap()
}

/// The text of a PDF, by poppler's `pdftotext` (which must parse it).
pub fn pdf_text(pdf: &Path) -> String {
    let out = std::process::Command::new("pdftotext")
        .arg(pdf)
        .arg("-")
        .output()
        .unwrap_or_else(|e| panic!("pdftotext (poppler-utils) must be installed: {e}"));
    assert!(out.status.success(), "{}: the PDF must parse", pdf.display());
    String::from_utf8_lossy(&out.stdout).into_owned()
}
