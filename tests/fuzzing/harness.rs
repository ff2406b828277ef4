//! Runs a target's inputs in child processes and names every input that panics,
//! aborts, allocates more than 1 GiB at once, hangs, or ends in an error that
//! does not name the file.
//!
//! # Why child processes
//! A panic can be caught in-process, but an abort cannot: C code (openh264), a
//! panic inside an `extern "C"` function (ort's backends), a refused allocation
//! (`handle_alloc_error`) and a stack overflow all end the process. So the
//! parent test re-executes its own binary (`fuzz_child`, selected by
//! [`CHILD_ENV`]) on a chunk of inputs. Before each input the child prints
//! `@@fuzz begin I` and after it `@@fuzz end I`; when the child dies, the last
//! input begun is the culprit. The parent then starts a new child after it, so
//! one run reports every failing input, not only the first.
//!
//! # The allocation guard
//! [`Guard`], the test binary's global allocator, turns any single request
//! above [`MAX_ALLOC`] into an abort with `@@fuzz alloc N` on stderr (refusing
//! it would abort too, through `handle_alloc_error`, but without saying why).
//! It sees every Rust allocation; C code allocates with `malloc`, so the child
//! also runs under `RLIMIT_AS` ([`ADDRESS_LIMIT`]) as a backstop.
//!
//! # Hangs
//! The parent gives each input [`PER_INPUT`] (10 s, generous: inputs take
//! milliseconds) from its `begin` line; past that it kills the child and
//! reports a hang. This is a failure bound, not a speed assertion.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// The largest single allocation an input may cause.
pub const MAX_ALLOC: usize = 1 << 30;
/// The child's address-space limit (a backstop for C allocations; threads and
/// allocator arenas reserve address space too, hence more than `MAX_ALLOC`).
pub const ADDRESS_LIMIT: u64 = 6 << 30;
/// How long one input may run before it counts as a hang.
pub const PER_INPUT: Duration = Duration::from_secs(10);
/// Selects the child mode: `TARGET:FIRST:COUNT` (mutated inputs) or `TARGET:corpus:FIRST`.
pub const CHILD_ENV: &str = "STENOSCOPE_FUZZ_CHILD";

/// The global allocator of the fuzz binary: [`System`], with a size guard.
pub struct Guard;

fn too_big(size: usize) -> ! {
    // No allocation here: format the size into a stack buffer and write(2) it.
    let mut msg = *b"\n@@fuzz alloc                     \n";
    let mut digits = [0u8; 20];
    let (mut n, mut k) = (size, 0);
    loop {
        digits[k] = b'0' + (n % 10) as u8;
        k += 1;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    for (j, d) in digits[..k].iter().rev().enumerate() {
        msg[14 + j] = *d;
    }
    // SAFETY: writing a valid buffer to stderr, then aborting; neither allocates.
    unsafe {
        libc::write(2, msg.as_ptr().cast(), msg.len());
        libc::abort();
    }
}

// SAFETY: every call forwards to `System` with the same arguments, after a size check.
unsafe impl GlobalAlloc for Guard {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ALLOC {
            too_big(layout.size());
        }
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ALLOC {
            too_big(layout.size());
        }
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > MAX_ALLOC {
            too_big(new_size);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Marks the start of input `i` on the child's stdout (the parent reads it).
pub fn begin(i: usize) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "\n@@fuzz begin {i}");
    let _ = out.flush();
}

/// Marks the end of input `i`, which ended in a valid result or an error.
pub fn end(i: usize, valid: bool) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "\n@@fuzz end {i} {}", if valid { "valid" } else { "error" });
    let _ = out.flush();
}

/// Counts of inputs that ended in a valid result and in an error, summed over children.
#[derive(Debug, Default)]
pub struct Tally {
    pub valid: usize,
    pub errors: usize,
}

/// The child's last line.
pub fn done() {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "\n@@fuzz done");
    let _ = out.flush();
}

/// Why an input failed.
#[derive(Debug)]
pub struct Failure {
    pub index: usize,
    pub what: String,
}

/// Runs inputs `first..first + count` of `target` (or, with `corpus`, the
/// corpus files from `first`) in child processes, chunk by chunk, restarting
/// after a failing input. Returns every failure.
pub fn run_children(
    target: &str,
    corpus: bool,
    first: usize,
    count: usize,
    chunk: usize,
) -> (Vec<Failure>, Tally) {
    let mut failures = Vec::new();
    let mut tally = Tally::default();
    let mut next = first;
    let stop = first + count;
    while next < stop && failures.len() < 25 {
        let n = chunk.min(stop - next);
        let spec = if corpus {
            format!("{target}:corpus:{next}:{n}")
        } else {
            format!("{target}:{next}:{n}")
        };
        match run_child(&spec, &mut tally) {
            ChildEnd::Done => next += n,
            ChildEnd::Failed { index, what } => {
                failures.push(Failure { index, what });
                next = index + 1;
            }
            ChildEnd::Broken(what) => {
                failures.push(Failure {
                    index: next,
                    what: format!("the child broke before any input: {what}"),
                });
                break;
            }
        }
    }
    (failures, tally)
}

enum ChildEnd {
    Done,
    Failed { index: usize, what: String },
    Broken(String),
}

fn run_child(spec: &str, tally: &mut Tally) -> ChildEnd {
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => return ChildEnd::Broken(e.to_string()),
    };
    let mut cmd = Command::new(exe);
    cmd.args(["fuzz_child", "--exact", "--nocapture", "--test-threads", "1"])
        .env(CHILD_ENV, spec)
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // SAFETY: setrlimit is async-signal-safe and touches only the child.
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(|| {
            let lim = libc::rlimit { rlim_cur: ADDRESS_LIMIT, rlim_max: ADDRESS_LIMIT };
            libc::setrlimit(libc::RLIMIT_AS, &lim);
            Ok(())
        });
    }
    let mut child = match cmd.spawn() {
        Ok(c) => c,
        Err(e) => return ChildEnd::Broken(e.to_string()),
    };
    let (Some(stdout), Some(mut stderr)) = (child.stdout.take(), child.stderr.take()) else {
        return ChildEnd::Broken("no pipes".into());
    };
    let (tx, rx) = mpsc::channel::<String>();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.starts_with("@@fuzz ") && tx.send(line).is_err() {
                break;
            }
        }
    });
    let err_reader = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = stderr.read_to_end(&mut s);
        String::from_utf8_lossy(&s).into_owned()
    });
    let mut current: Option<usize> = None;
    let mut finished = false;
    let mut hung = false;
    loop {
        match rx.recv_timeout(PER_INPUT) {
            Ok(line) => {
                let mut words = line.split_whitespace().skip(1);
                let (kind, i) = (words.next(), words.next().and_then(|w| w.parse::<usize>().ok()));
                match (kind, i) {
                    (Some("begin"), Some(i)) => current = Some(i),
                    (Some("end"), Some(_)) => {
                        current = None;
                        match words.next() {
                            Some("valid") => tally.valid += 1,
                            _ => tally.errors += 1,
                        }
                    }
                    (Some("done"), _) => finished = true,
                    _ => {}
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if current.is_some() {
                    hung = true;
                    let _ = child.kill();
                    break;
                }
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    let status = child.wait();
    let _ = reader.join();
    let err = err_reader.join().unwrap_or_default();
    let tail: String = {
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        lines[lines.len().saturating_sub(12)..].join("\n")
    };
    let ok = status.as_ref().is_ok_and(|s| s.success());
    match (current, hung) {
        (Some(index), true) => ChildEnd::Failed {
            index,
            what: format!("no result within {} s (a hang)", PER_INPUT.as_secs()),
        },
        (Some(index), false) => {
            let why = if err.contains("@@fuzz alloc") {
                "an allocation over 1 GiB"
            } else if err.contains("panicked") {
                "a panic"
            } else {
                "the process died"
            };
            ChildEnd::Failed { index, what: format!("{why} ({status:?}):\n{tail}") }
        }
        (None, _) if finished && ok => ChildEnd::Done,
        (None, _) => ChildEnd::Broken(format!("exit {status:?}:\n{tail}")),
    }
}

/// Where a failing input is written for the report (and to copy into `fuzz/corpus/`).
pub fn failure_dir(target: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-failures").join(target)
}
