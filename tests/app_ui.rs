//! Snapshot tests of the review window on lavapipe (egui_kittest with wgpu),
//! driven through real widgets found by their labels. `UPDATE_SNAPSHOTS=1`
//! rewrites the images in tests/snapshots/.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::PathBuf;

use common::demo_copy;

use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions};
use std::sync::Arc;

use eframe::egui;
use stenoscope::app::jobs;
use stenoscope::app::panels::views::ModelView;
use stenoscope::app::state::KeyframeSource;
use stenoscope::app::ui::ReviewApp;
use stenoscope::render::{Scene, View};
use stenoscope::report::scene::{REFERENCE_BLUE, STENOSIS_GREEN};

fn harness(video: PathBuf) -> Harness<'static, ReviewApp> {
    Harness::builder()
        .with_size([1280.0, 800.0])
        .with_pixels_per_point(1.0)
        .with_render_cursor(false)
        .wgpu()
        .build_eframe(move |cc| ReviewApp::new(cc, Some(video)))
}

/// Steps the window until the background analysis is done.
fn settle(h: &mut Harness<'static, ReviewApp>) {
    for _ in 0..2000 {
        h.step();
        if !h.state().busy() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(!h.state().busy(), "the analysis did not finish");
    h.run_steps(4);
}

/// Lavapipe and Mesa versions differ between machines: allow small differences.
fn tolerance() -> SnapshotOptions {
    SnapshotOptions::new().threshold(2.0).max_failed_pixels(4000)
}

#[test]
fn main_window_with_the_demo_at_a_fixed_frame() {
    let (_dir, video) = demo_copy();
    let mut h = harness(video);
    settle(&mut h);
    h.state_mut().review_mut().unwrap().seek(40);
    settle(&mut h);
    let r = h.state().review().unwrap();
    assert!(r.analysis.as_ref().unwrap().measurement().is_ok());
    assert!(r.overlay.lumen && r.overlay.detection);
    h.snapshot_options("main_window", &tolerance());
}

#[test]
#[should_panic]
fn a_changed_window_fails_the_snapshot() {
    // The same window at another frame with the overlay off must not match the
    // committed main-window snapshot (compared from a copy, so that this test never
    // rewrites the real one).
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        panic!("update mode: nothing to compare against");
    }
    let reference =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots/main_window.png");
    let probe = tempfile::tempdir().unwrap();
    std::fs::copy(&reference, probe.path().join("main_window.png")).unwrap();
    let (_dir, video) = demo_copy();
    let mut h = harness(video);
    settle(&mut h);
    let r = h.state_mut().review_mut().unwrap();
    r.seek(90);
    r.overlay.lumen = false;
    r.overlay.detection = false;
    settle(&mut h);
    h.snapshot_options("main_window", &tolerance().output_path(probe.path()));
}

#[test]
fn keyframe_override_through_the_widgets_changes_the_results() {
    let (_dir, video) = demo_copy();
    let mut h = harness(video);
    settle(&mut h);
    let before = h.state().review().unwrap().analysis.as_ref().unwrap().measurement().unwrap().psa;
    let auto = h.state().review().unwrap().keyframe().unwrap().0;
    // The automatic keyframe is measured at its band's median frame; a button goes there.
    let measured = h.state().review().unwrap().analysis.as_ref().unwrap().measured_frame().unwrap();
    assert!(measured < auto && measured + 20 >= auto, "{measured} for keyframe {auto}");
    h.get_by_label(&format!("Jump to the frame measured ({measured})")).click();
    h.run_steps(2);
    assert_eq!(h.state().review().unwrap().current, measured);
    h.state_mut().review_mut().unwrap().seek(auto - 12);
    h.run_steps(2);
    h.get_by_label("Set keyframe here").click();
    h.run_steps(2);
    settle(&mut h);
    let r = h.state().review().unwrap();
    assert_eq!(r.keyframe(), Some((auto - 12, KeyframeSource::Manual)));
    let after = r.analysis.as_ref().unwrap().measurement().unwrap().psa;
    assert!((after - before).abs() > 1e-6, "PSA {before} → {after}");
    h.snapshot_options("keyframe_override_3d_view", &tolerance());
    // Undo goes back to the automatic keyframe.
    h.get_by_label("Undo").click();
    h.run_steps(2);
    settle(&mut h);
    assert_eq!(h.state().review().unwrap().keyframe().map(|k| k.1), Some(KeyframeSource::Auto));
}

#[test]
fn interval_annotation_is_saved_and_restored() {
    let (_dir, video) = demo_copy();
    let mut h = harness(video.clone());
    settle(&mut h);
    h.state_mut().review_mut().unwrap().seek(35);
    h.run_steps(2);
    h.get_by_label("Interval start here").click();
    h.run_steps(2);
    h.state_mut().review_mut().unwrap().seek(80);
    h.run_steps(2);
    h.get_by_label("Interval end here").click();
    h.run_steps(2);
    settle(&mut h);
    // The interval's markers on the timeline, the annotation in the side panel.
    h.snapshot_options("interval_annotation", &tolerance());
    drop(h);
    let mut again = harness(video);
    settle(&mut again);
    assert_eq!(again.state().review().unwrap().annotations.optimal_interval, Some([35, 80]));
}

#[test]
fn unreadable_file_shows_an_error_and_keeps_the_procedure() {
    let (dir, video) = demo_copy();
    let mut h = harness(video.clone());
    settle(&mut h);
    let bad = dir.path().join("notes.mp4");
    std::fs::write(&bad, "not a video").unwrap();
    h.state_mut().open_file(&bad);
    settle(&mut h);
    assert!(h.state().error().unwrap().contains("notes.mp4"));
    assert_eq!(h.state().review().unwrap().video.as_deref(), Some(video.as_path()));
}

#[test]
fn report_export_from_the_app_writes_a_pdf() {
    let (dir, video) = demo_copy();
    let mut h = harness(video);
    settle(&mut h);
    let band = h
        .state()
        .review()
        .unwrap()
        .analysis
        .as_ref()
        .unwrap()
        .measured
        .as_ref()
        .unwrap()
        .band
        .clone();
    assert!(band.is_some(), "the repeatability band is computed in the background");
    let pdf = dir.path().join("from_app.pdf");
    h.state().export_report_to(&pdf).unwrap();
    assert!(std::fs::read(&pdf).unwrap().starts_with(b"%PDF-"));
}

/// The 3D view alone, as the app draws it (the renderer's paint callback on the
/// harness' own wgpu device).
struct ModelOnly {
    model: ModelView,
    scene: Arc<Scene>,
    view: View,
}

impl eframe::App for ModelOnly {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        egui::CentralPanel::default()
            .show(ui, |ui| self.model.show(ui, &self.scene, 1, &mut self.view));
    }
}

#[test]
fn the_3d_view_on_its_own_shows_both_sections() {
    let (_dir, video) = demo_copy();
    let a = jobs::analyse(video, Default::default(), Default::default()).wait().unwrap();
    let scene = a.scenes.unwrap()[0].clone();
    assert!(
        scene.rings.iter().any(|r| r.color == STENOSIS_GREEN)
            && scene.rings.iter().any(|r| r.color == REFERENCE_BLUE)
    );
    let mut h = Harness::builder()
        .with_size([500.0, 380.0])
        .with_pixels_per_point(1.0)
        .with_render_cursor(false)
        .wgpu()
        .build_eframe(move |cc| ModelOnly {
            model: ModelView::new(cc),
            scene,
            view: View::default(),
        });
    h.run_steps(2);
    h.snapshot_options("model_view", &tolerance());
    // A drag orbits the view: the picture changes, the scene is not rebuilt.
    let before = h.render().unwrap();
    h.state_mut().view.yaw_deg += 40.0;
    h.run_steps(2);
    let after = h.render().unwrap();
    assert_ne!(before.as_raw(), after.as_raw(), "the view did not move");
}
