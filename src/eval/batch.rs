//! Batch runs over archives: a list of procedures (inputs or a manifest CSV),
//! each analysed through the one service and written as one JSON line with the
//! `analyze` schema plus `input`, `status` and `key`; shards for a cluster, a
//! resumable output, and the merge of the shards' outputs.
//!
//! * **Shards** are 0-based: shard I of N takes every procedure whose position
//!   in the list is I modulo N. A Slurm job array and a Kubernetes Indexed Job
//!   give I (and Slurm N) in their environment; see [`shard_from_env`].
//! * **Resume**: a procedure whose key (input path and options) already has a
//!   line in the output is skipped; a failed one is retried only when asked.
//! * **Failures** become a line with `"status": "failed"` and the error; the
//!   batch goes on.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use serde_json::{Value, json};

use super::bench::{Method, SeqResult};
use super::dataset;
use crate::workflow::{Request, TrackingStart, analyze};

#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error("{}: cannot read: {reason}", .path.display())]
    Read { path: PathBuf, reason: String },
    #[error("{}: cannot write: {reason}", .path.display())]
    Write { path: PathBuf, reason: String },
    #[error("{}: line {line}: {reason}", .path.display())]
    Manifest { path: PathBuf, line: usize, reason: String },
    #[error("bad shard '{0}': expected I/N with 0 ≤ I < N (0-based)")]
    Shard(String),
    #[error("{0}")]
    Environment(String),
}

/// One procedure to analyse, with the manifest's optional columns.
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    pub path: PathBuf,
    pub calib: Option<PathBuf>,
    pub start: Option<usize>,
    pub keyframe: Option<usize>,
    pub label: Option<String>,
}

impl Item {
    pub fn new(path: &Path) -> Self {
        Self { path: path.to_path_buf(), calib: None, start: None, keyframe: None, label: None }
    }

    /// The resume key: the input and every option that changes its result.
    pub fn key(&self, options: &str) -> String {
        let opt = |v: Option<String>| v.unwrap_or_default();
        format!(
            "{}|calib={}|start={}|keyframe={}|{options}",
            self.path.display(),
            opt(self.calib.as_ref().map(|p| p.display().to_string())),
            opt(self.start.map(|s| s.to_string())),
            opt(self.keyframe.map(|k| k.to_string())),
        )
    }
}

/// Reads a manifest CSV: a header with `path` (required) and any of `calib`,
/// `start`, `keyframe`, `label`. Relative paths are relative to the manifest.
///
/// # Errors
/// [`BatchError`] naming the file and line.
pub fn read_manifest(path: &Path) -> Result<Vec<Item>, BatchError> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| BatchError::Read { path: path.to_path_buf(), reason: e.to_string() })?;
    let err = |line: usize, reason: String| BatchError::Manifest {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let headers = rdr.headers().map_err(|e| err(1, e.to_string()))?.clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let path_col = col("path").ok_or_else(|| err(1, "no 'path' column".into()))?;
    for h in headers.iter() {
        if !["path", "calib", "start", "keyframe", "label"].contains(&h) {
            return Err(err(
                1,
                format!("unknown column '{h}': expected path, calib, start, keyframe, label"),
            ));
        }
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let resolve = |s: &str| {
        let p = PathBuf::from(s);
        if p.is_absolute() { p } else { base.join(p) }
    };
    let mut items = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| err(line, e.to_string()))?;
        let field = |c: Option<usize>| c.and_then(|c| rec.get(c)).filter(|s| !s.is_empty());
        let number = |name: &str| -> Result<Option<usize>, BatchError> {
            field(col(name))
                .map(|s| {
                    s.parse::<usize>().map_err(|_| {
                        err(line, format!("'{name}' must be a frame number, got '{s}'"))
                    })
                })
                .transpose()
        };
        let p = field(Some(path_col)).ok_or_else(|| err(line, "empty 'path'".into()))?;
        items.push(Item {
            path: resolve(p),
            calib: field(col("calib")).map(resolve),
            start: number("start")?,
            keyframe: number("keyframe")?,
            label: field(col("label")).map(String::from),
        });
    }
    Ok(items)
}

/// A shard: `index` of `count`, 0-based.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Reads `I/N`.
    ///
    /// # Errors
    /// [`BatchError::Shard`] for anything else.
    pub fn parse(s: &str) -> Result<Self, BatchError> {
        let bad = || BatchError::Shard(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) =
            (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }

    /// The procedures of this shard: every `count`-th from `index`.
    pub fn take<T: Clone>(&self, all: &[T]) -> Vec<T> {
        all.iter().skip(self.index).step_by(self.count.max(1)).cloned().collect()
    }
}

/// The shard a cluster's scheduler gives this process, if any: Slurm's job
/// array (`SLURM_ARRAY_TASK_ID` relative to `SLURM_ARRAY_TASK_MIN`, of
/// `SLURM_ARRAY_TASK_COUNT`) or a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX`,
/// of `shards`, which its manifest passes as `--shards`).
///
/// # Errors
/// [`BatchError::Environment`] when a variable is set but unusable.
pub fn shard_from_env(
    env: &dyn Fn(&str) -> Option<String>,
    shards: Option<usize>,
) -> Result<Option<Shard>, BatchError> {
    let num = |name: &str| -> Result<Option<usize>, BatchError> {
        env(name)
            .map(|v| {
                v.trim()
                    .parse::<usize>()
                    .map_err(|_| BatchError::Environment(format!("{name}={v} is not a number")))
            })
            .transpose()
    };
    if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let count = match (num("SLURM_ARRAY_TASK_COUNT")?, shards) {
            (Some(c), _) | (None, Some(c)) => c,
            (None, None) => {
                return Err(BatchError::Environment(
                    "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not".into(),
                ));
            }
        };
        let index = id.checked_sub(min).ok_or_else(|| {
            BatchError::Environment(format!(
                "SLURM_ARRAY_TASK_ID {id} < SLURM_ARRAY_TASK_MIN {min}"
            ))
        })?;
        return Shard::parse(&format!("{index}/{count}")).map(Some);
    }
    if let Some(index) = num("JOB_COMPLETION_INDEX")? {
        let count = shards.ok_or_else(|| {
            BatchError::Environment(
                "JOB_COMPLETION_INDEX is set: pass the job's completions as --shards N".into(),
            )
        })?;
        return Shard::parse(&format!("{index}/{count}")).map(Some);
    }
    Ok(None)
}

/// The lines already in `out`, by key (the last line of a key wins).
///
/// # Errors
/// [`BatchError::Read`] when the file exists but cannot be read.
pub fn read_lines(out: &Path) -> Result<BTreeMap<String, Value>, BatchError> {
    let text = match std::fs::read_to_string(out) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(BTreeMap::new()),
        Err(e) => return Err(BatchError::Read { path: out.to_path_buf(), reason: e.to_string() }),
    };
    // A line cut short by a killed run is not JSON: it is redone.
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter_map(|v| Some((v["key"].as_str()?.to_string(), v)))
        .collect())
}

/// What a batch did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Summary {
    pub done: usize,
    pub failed: usize,
    pub skipped: usize,
}

/// One procedure through the service, as its JSON line.
fn line(item: &Item, base: &Request, options: &str) -> Value {
    let req = Request {
        calibration: item.calib.clone().or_else(|| base.calibration.clone()),
        start: item.start.map_or(base.start, TrackingStart::Frame),
        keyframe: item.keyframe.or(base.keyframe),
        ..Request { input: item.path.clone(), ..base.clone() }
    };
    let mut v = match analyze(&req, &|_, _, _| {}, &AtomicBool::new(false)) {
        Ok(a) => {
            let mut v =
                serde_json::to_value(&a).unwrap_or_else(|e| json!({"error": e.to_string()}));
            v["status"] = json!("ok");
            v
        }
        Err(e) => json!({"status": "failed", "error": e.to_string()}),
    };
    v["input"] = json!(item.path);
    v["label"] = json!(item.label);
    v["key"] = json!(item.key(options));
    v
}

/// Analyses `items` (already sharded) with `jobs` procedures at a time,
/// appending one line each to `out` as it finishes; skips those already done
/// (and failed ones unless `retry_failed`). `options` names the request's
/// options in the resume key. `progress` gets (finished, to do).
///
/// # Errors
/// [`BatchError`] when the output cannot be read or written; a procedure's
/// own failure is a line, not an error.
pub fn run(
    items: &[Item],
    base: &Request,
    options: &str,
    out: &Path,
    jobs: usize,
    retry_failed: bool,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Summary, BatchError> {
    let done = read_lines(out)?;
    let todo: Vec<&Item> = items
        .iter()
        .filter(|i| match done.get(&i.key(options)) {
            Some(v) => retry_failed && v["status"] == "failed",
            None => true,
        })
        .collect();
    let skipped = items.len() - todo.len();
    let werr = |e: &dyn std::fmt::Display| BatchError::Write {
        path: out.to_path_buf(),
        reason: e.to_string(),
    };
    let file =
        std::fs::OpenOptions::new().create(true).append(true).open(out).map_err(|e| werr(&e))?;
    let file = Mutex::new(file);
    let (next, finished, failed) = (AtomicUsize::new(0), AtomicUsize::new(0), AtomicUsize::new(0));
    let write_error: Mutex<Option<BatchError>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, todo.len().max(1)) {
            s.spawn(|| {
                while let Some(item) = todo.get(next.fetch_add(1, Ordering::SeqCst)) {
                    let v = line(item, base, options);
                    if v["status"] == "failed" {
                        failed.fetch_add(1, Ordering::SeqCst);
                    }
                    // One write per line, so shards and a killed run never interleave half lines.
                    let text = format!("{v}\n");
                    let mut f = file.lock().unwrap_or_else(|e| e.into_inner());
                    if let Err(e) = f.write_all(text.as_bytes()).and_then(|()| f.flush()) {
                        *write_error.lock().unwrap_or_else(|e| e.into_inner()) = Some(werr(&e));
                        return;
                    }
                    drop(f);
                    progress(finished.fetch_add(1, Ordering::SeqCst) + 1, todo.len());
                }
            });
        }
    });
    if let Some(e) = write_error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    let failed = failed.into_inner();
    Ok(Summary { done: finished.into_inner() - failed, failed, skipped })
}

/// Combines shard outputs: every key once (the last line read wins), sorted by key.
///
/// # Errors
/// [`BatchError::Read`] naming an unreadable file.
pub fn merge(inputs: &[PathBuf]) -> Result<Vec<Value>, BatchError> {
    let mut all = BTreeMap::new();
    for p in inputs {
        if !p.is_file() {
            return Err(BatchError::Read { path: p.clone(), reason: "no such file".into() });
        }
        all.extend(read_lines(p)?);
    }
    Ok(all.into_values().collect())
}

/// The benchmark rows of merged lines whose input has a `gt.json` beside it
/// (or inside it, for a frame folder): the intensity method, as `bench` scores it.
pub fn scored(lines: &[Value]) -> Vec<SeqResult> {
    lines
        .iter()
        .filter_map(|v| {
            let input = PathBuf::from(v["input"].as_str()?);
            let dir = if input.is_dir() { input.clone() } else { input.parent()?.to_path_buf() };
            let gt = dataset::read_gt(&dir.join("gt.json")).ok()?;
            let keyframe = v["keyframe"].as_u64().map(|k| k as usize);
            let name = v["label"]
                .as_str()
                .map(String::from)
                .or_else(|| Some(dir.file_name()?.to_string_lossy().into_owned()))?;
            Some(SeqResult {
                sequence: name,
                patient: gt.patient.clone(),
                method: Method::Intensity,
                keyframe,
                correct: match (keyframe, gt.keyframe_interval) {
                    (Some(k), Some((a, b))) => a <= k && k <= b,
                    _ => false,
                },
                psa: v["psa"].as_f64(),
                psd: v["psd"].as_f64(),
                psa_gt: gt.psa,
                psd_gt: gt.psd,
                note: v["error"].as_str().or(v["reason"].as_str()).map(String::from),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_list_and_come_from_the_scheduler() {
        let all: Vec<usize> = (0..10).collect();
        let shards: Vec<Vec<usize>> =
            (0..3).map(|i| Shard { index: i, count: 3 }.take(&all)).collect();
        assert_eq!(shards, vec![vec![0, 3, 6, 9], vec![1, 4, 7], vec![2, 5, 8]]);
        assert!(
            Shard::parse("3/3").is_err()
                && Shard::parse("1/0").is_err()
                && Shard::parse("x").is_err()
        );
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| vars.iter().find(|v| v.0 == k).map(|v| v.1.to_string())
        };
        // Slurm arrays may start at 1: the shard is relative to the array's minimum.
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(shard_from_env(&slurm, None).unwrap(), Some(Shard { index: 2, count: 4 }));
        let k8s = env(&[("JOB_COMPLETION_INDEX", "1")]);
        assert_eq!(shard_from_env(&k8s, Some(3)).unwrap(), Some(Shard { index: 1, count: 3 }));
        assert!(shard_from_env(&k8s, None).is_err(), "a Kubernetes shard needs --shards");
        assert_eq!(shard_from_env(&env(&[]), None).unwrap(), None);
    }

    #[test]
    fn a_manifest_gives_paths_and_options_with_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let m = dir.path().join("m.csv");
        std::fs::write(
            &m,
            "path,calib,start,keyframe,label\na/video.mp4,,3,,first\n/abs/b.mp4,c.json,,40,\n",
        )
        .unwrap();
        let items = read_manifest(&m).unwrap();
        assert_eq!(items[0].path, dir.path().join("a/video.mp4"));
        assert_eq!((items[0].start, items[0].label.as_deref()), (Some(3), Some("first")));
        assert_eq!(items[1].path, PathBuf::from("/abs/b.mp4"));
        assert_eq!(
            (items[1].calib.clone(), items[1].keyframe),
            (Some(dir.path().join("c.json")), Some(40))
        );
        std::fs::write(&m, "path,start\nv.mp4,soon\n").unwrap();
        let e = read_manifest(&m).unwrap_err().to_string();
        assert!(e.contains("m.csv") && e.contains("line 2") && e.contains("'start'"), "{e}");
        std::fs::write(&m, "video\nv.mp4\n").unwrap();
        assert!(read_manifest(&m).unwrap_err().to_string().contains("'path'"));
    }
}
