//! The cached test fixtures under parallel tests and a cold cache: several
//! threads ask for the same phantom at the same moment (a barrier makes them
//! overlap), into an empty cache, and every one gets the same complete folder,
//! rendered once.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::sync::Barrier;
use std::sync::atomic::{AtomicUsize, Ordering};

use stenoscope::synth::SynthParams;
use stenoscope::synth::airway::Stenosis;

#[test]
fn one_fixture_from_several_threads_at_once_into_an_empty_cache() {
    let cache = tempfile::tempdir().unwrap();
    let params = SynthParams {
        frames: 60,
        width: 96,
        height: 80,
        stenosis: Some(Stenosis::default()),
        ..SynthParams::default()
    };
    let threads = 4;
    let barrier = Barrier::new(threads);
    let builds = AtomicUsize::new(0);
    let key = common::key(&format!("{params:?}"));
    let dirs: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    barrier.wait();
                    common::fixture_in(cache.path(), "race", &key, |tmp| {
                        builds.fetch_add(1, Ordering::SeqCst);
                        stenoscope::synth::output::write(tmp, &params, 30, &|_, _| {}).unwrap();
                    })
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(builds.load(Ordering::SeqCst), 1, "the fixture was rendered more than once");
    assert!(dirs.iter().all(|d| d == &dirs[0]), "{dirs:?}");
    // Complete: every frame, the video, the ground truth.
    let frames = std::fs::read_dir(dirs[0].join("frames")).unwrap().count();
    assert_eq!(frames, params.frames);
    let video = stenoscope::io::open(&dirs[0].join("video.mp4")).unwrap();
    assert_eq!(video.info().frames, params.frames);
    assert!(common::gt(&dirs[0])["psa"].as_f64().is_some());
    // No temporary folder is left behind.
    let left: Vec<_> =
        std::fs::read_dir(cache.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 1, "{left:?}");
    // A later call finds it without building.
    let again = common::fixture_in(cache.path(), "race", &key, |_| panic!("built twice"));
    assert_eq!(again, dirs[0]);
}
