//! The timeline: transport buttons, the frame slider, the overlay toggles,
//! and the IoU plot with the markers (click to seek).

use eframe::egui;

use super::super::app_state::AppState;
use super::plot::{Mark, plot_ui};

pub fn timeline_ui(ui: &mut egui::Ui, state: &mut AppState) {
    let playing = &mut state.playing;
    let Some(o) = state.open.as_mut() else { return };
    let r = &mut o.review;
    let last = r.frames.saturating_sub(1);
    ui.horizontal(|ui| {
        for (label, delta) in [("−10", -10), ("−1", -1)] {
            if ui.button(label).clicked() {
                r.step(delta);
            }
        }
        if ui.button(if *playing { "Pause" } else { "Play" }).clicked() {
            *playing = !*playing;
        }
        for (label, delta) in [("+1", 1), ("+10", 10)] {
            if ui.button(label).clicked() {
                r.step(delta);
            }
        }
        let mut k = r.current;
        ui.add(egui::Slider::new(&mut k, 0..=last).text("frame"));
        r.seek(k);
        ui.label(format!("{:.2} s", r.time_s()));
    });
    ui.horizontal(|ui| {
        let t = &mut r.overlay;
        ui.checkbox(&mut t.lumen, "Lumen mask");
        ui.checkbox(&mut t.detection, "Detection box");
        ui.checkbox(&mut t.darkest, "Darkest pixel");
        ui.checkbox(&mut t.fov, "FOV border");
        ui.checkbox(&mut t.track, "Tracked box");
    });
    let Some(a) = r.analysis.clone() else { return };
    let iou: Vec<[f64; 2]> = a.per_frame.iter().map(|f| [f.frame as f64, f.iou]).collect();
    let tracked: Vec<[f64; 2]> = a
        .per_frame
        .iter()
        .map(|f| [f.frame as f64, if f.track.is_some() { 1.05 } else { 0.0 }])
        .collect();
    let ann = &r.annotations;
    let (start, start_source) = r.tracking_start();
    let mut marks: Vec<Mark<'_>> = vec![
        (r.current as f64, egui::Color32::WHITE, "current"),
        (start as f64, egui::Color32::GRAY, "tracking start"),
    ];
    if let Some(k) = a.auto_keyframe {
        marks.push((k as f64, egui::Color32::from_rgb(255, 200, 0), "auto keyframe"));
    }
    if let Some(k) = ann.keyframe_override {
        marks.push((k as f64, egui::Color32::from_rgb(255, 90, 200), "manual keyframe"));
    }
    if let Some(m) = a.frame_off_keyframe() {
        marks.push((m as f64, egui::Color32::from_rgb(120, 180, 255), "measured"));
    }
    if let Some([x, y]) = ann.optimal_interval {
        marks.push((x as f64, egui::Color32::from_rgb(80, 220, 120), "interval start"));
        marks.push((y as f64, egui::Color32::from_rgb(80, 220, 120), "interval end"));
    }
    // Runs of undecodable frames (a damaged packet to the next sync sample), in red.
    let mut lost: Vec<[[f64; 2]; 2]> = Vec::new();
    for f in a.per_frame.iter().filter(|f| f.decode_error) {
        let x = f.frame as f64;
        match lost.last_mut() {
            Some(run) if run[1][0] + 1.0 >= x => run[1][0] = x + 1.0,
            _ => lost.push([[x, 0.03], [x + 1.0, 0.03]]),
        }
    }
    let legend = if lost.is_empty() { "" } else { ", frames that could not be decoded (red)" };
    ui.label(format!("IoU per frame (blue) and track alive (grey){legend}"));
    ui.label(format!("Tracking start: frame {start} ({start_source})"));
    let mut series = vec![
        (iou.as_slice(), egui::Color32::from_rgb(90, 160, 255)),
        (tracked.as_slice(), egui::Color32::GRAY),
    ];
    series.extend(lost.iter().map(|run| (run.as_slice(), egui::Color32::from_rgb(230, 60, 60))));
    if let Some(f) = plot_ui(ui, 100.0, (0.0, last.max(1) as f64), (0.0, 1.1), &series, &marks) {
        r.seek(f.round().max(0.0) as usize);
    }
}
