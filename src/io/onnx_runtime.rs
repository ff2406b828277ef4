//! The process's one ONNX Runtime selection, serving every ONNX model (depth, SAM).
//!
//! `ort` is built with `alternative-backend`, so the backend is chosen here, once
//! per process: ONNX Runtime when the library named by `ORT_DYLIB_PATH` (or
//! `libonnxruntime.so` on the loader's path) loads and offers the API version
//! `ort` needs; otherwise the pure-Rust tract. A failure to load ONNX Runtime
//! falls back to tract silently; [`backend_note`] says why. Sessions always use
//! graph optimisation level 3 (tract is about 4× slower without it).
//!
//! tract aborts the process on some malformed models: it panics inside ort's
//! C ABI (`CreateSession`), where a panic cannot unwind. The fuzz suite
//! (`tests/fuzz_parsers.rs`) found three: an output name missing from the
//! graph, an error message with a NUL byte (ort's status string), and a
//! convolution whose patch geometry tract cannot lay out. So with tract as the
//! backend, [`open_session`] first takes the model through the steps
//! ort-tract's `CreateSession` takes (read, parse, resolve the inputs,
//! optimise), here in Rust where a panic is caught, and hands ort only a model
//! that passes. It costs one more parse and optimisation per load.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;

/// Why an ONNX model could not be opened; every message names the model and its file.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{what} {}: no such file", .path.display())]
    Missing { what: &'static str, path: PathBuf },
    #[error("{what} {}: not a usable ONNX model ({reason})", .path.display())]
    NotOnnx { what: &'static str, path: PathBuf, reason: String },
    #[error("{what} {}: the {backend} backend failed to start: {reason}", .path.display())]
    Backend { what: &'static str, path: PathBuf, backend: &'static str, reason: String },
}

/// The process-wide backend: which one, why not ONNX Runtime, and the environment.
struct Runtime {
    backend: &'static str,
    note: Option<String>,
    env: Result<Environment, String>,
}

static RUNTIME: OnceLock<Runtime> = OnceLock::new();

/// Loads ONNX Runtime with libloading and returns its API table.
fn load_onnxruntime() -> Result<ort::sys::OrtApi, String> {
    let path = match std::env::var("ORT_DYLIB_PATH") {
        Ok(p) if !p.is_empty() => p,
        _ => format!("{}onnxruntime{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX),
    };
    // SAFETY: loading ONNX Runtime runs its initialisers, which have no preconditions.
    let lib = unsafe { libloading::Library::new(&path) }
        .map_err(|e| format!("cannot load {path}: {e}"))?;
    // SAFETY: the symbol has this signature in every ONNX Runtime release.
    let get_base = unsafe {
        lib.get::<unsafe extern "C" fn() -> *const ort::sys::OrtApiBase>(b"OrtGetApiBase\0")
    }
    .map_err(|e| format!("{path} has no OrtGetApiBase: {e}"))?;
    // SAFETY: OrtGetApiBase returns a pointer to a static table (or null), and GetApi
    // returns a static OrtApi for a supported version, null otherwise.
    let api = unsafe {
        let base = get_base();
        if base.is_null() {
            return Err(format!("{path}: OrtGetApiBase returned null"));
        }
        let api = ((*base).GetApi)(ort::sys::ORT_API_VERSION);
        if api.is_null() {
            return Err(format!(
                "{path} does not offer ONNX Runtime API version {}",
                ort::sys::ORT_API_VERSION
            ));
        }
        (*api).clone()
    };
    // The API's function pointers live in the library: keep it loaded for the process.
    std::mem::forget(lib);
    Ok(api)
}

fn runtime() -> &'static Runtime {
    RUNTIME.get_or_init(|| {
        let (api, backend, note) = match load_onnxruntime() {
            Ok(api) => (api, "onnxruntime", None),
            Err(why) => (ort_tract::api(), "tract", Some(why)),
        };
        // `false` means another caller set an API first; it is the one in use either way.
        let _ = ort::set_api(api);
        let env = ort::init()
            .with_name("stenoscope")
            .with_telemetry(false)
            .build()
            .map_err(|e| e.to_string());
        Runtime { backend, note, env }
    })
}

/// The backend in use: "onnxruntime" or "tract" (chosen on first call).
pub fn backend() -> &'static str {
    runtime().backend
}

/// Why ONNX Runtime is not in use (e.g. no library found), or `None` when it is.
pub fn backend_note() -> Option<&'static str> {
    runtime().note.as_deref()
}

/// Opens an ONNX model with the process's backend, optimised at level 3.
///
/// # Errors
/// [`ModelError`] naming `what` (e.g. "depth model") and the file: missing, not ONNX,
/// or a backend failure.
pub fn open_session(path: &Path, what: &'static str) -> Result<Session, ModelError> {
    let p = || path.to_path_buf();
    if !path.is_file() {
        return Err(ModelError::Missing { what, path: p() });
    }
    let rt = runtime();
    let env = rt.env.as_ref().map_err(|e| ModelError::Backend {
        what,
        path: p(),
        backend: rt.backend,
        reason: e.clone(),
    })?;
    if rt.backend == "tract" {
        check_with_tract(path).map_err(|reason| ModelError::NotOnnx { what, path: p(), reason })?;
    }
    let backend_err =
        |reason: String| ModelError::Backend { what, path: p(), backend: rt.backend, reason };
    Session::builder(env)
        .map_err(|e| backend_err(e.to_string()))?
        .with_optimization_level(GraphOptimizationLevel::Level3)
        .map_err(|e| backend_err(e.to_string()))?
        .commit_from_file(path)
        .map_err(|e| ModelError::NotOnnx { what, path: p(), reason: e.to_string() })
}

/// ort-tract's session steps (`Session::from_buffer`: read, parse with the
/// model's folder for external data, resolve the inputs, optimise), with a
/// panic caught and reported as the reason.
fn check_with_tract(path: &Path) -> Result<(), String> {
    use tract_onnx::prelude::{Framework, InferenceModelExt};
    let data = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
    let dir = path.parent().and_then(Path::to_str).map(str::to_owned);
    let steps = move || -> Result<(), String> {
        let onnx = tract_onnx::onnx();
        let proto = onnx.proto_model_for_read(&mut data.as_slice()).map_err(|e| e.to_string())?;
        let parsed = onnx.parse(&proto, dir.as_deref()).map_err(|e| e.to_string())?;
        if !parsed.unresolved_inputs.is_empty() {
            return Err("failed to resolve some inputs".into());
        }
        parsed.model.into_optimized().map_err(|e| e.to_string())?;
        Ok(())
    };
    match std::panic::catch_unwind(steps) {
        Ok(result) => result.map_err(|e| e.replace('\0', "\\0")),
        Err(panic) => {
            let why = panic
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| panic.downcast_ref::<&str>().copied())
                .unwrap_or("no message");
            Err(format!("tract cannot load it (it failed inside: {why})"))
        }
    }
}
