//! The right-hand side: the results, then the keyframe work, the report and the settings.

use eframe::egui;

use super::super::app_state::AppState;
use super::super::state::KeyframeSource;
use crate::report::pdf;

const RED: egui::Color32 = egui::Color32::from_rgb(230, 80, 80);

/// The whole side panel.
pub fn side_ui(ui: &mut egui::Ui, state: &mut AppState) {
    if state.open.is_none() {
        ui.label(if state.opening.is_some() {
            "Opening…"
        } else {
            "Open a procedure (File menu, Open…), or drop a file here."
        });
        return;
    }
    results_ui(ui, state);
    ui.separator();
    super::keyframe::keyframe_ui(ui, state);
    ui.separator();
    super::report::report_ui(ui, state);
    ui.separator();
    super::report::settings_ui(ui, state);
    ui.label(egui::RichText::new(pdf::CAVEAT).small());
}

/// PSA, PSD, grade, band, the depth model and the keyframe measured.
fn results_ui(ui: &mut egui::Ui, state: &AppState) {
    let Some(o) = state.open.as_ref() else { return };
    ui.heading("Results");
    for job in [o.job.as_ref().map(|j| j.progress()), o.export.as_ref().map(|j| j.progress())]
        .into_iter()
        .flatten()
    {
        let (what, d, t) = job;
        let share = if t > 0 { d as f32 / t as f32 } else { 0.0 };
        ui.add(egui::ProgressBar::new(share).text(format!("{what} {d}/{t}")));
    }
    if let Some(e) = &o.review.error {
        ui.colored_label(RED, e);
    }
    if let Some(w) = state.fov_warning() {
        ui.colored_label(RED, w);
    }
    if let Some(a) = &o.review.analysis {
        match a.measurement() {
            Ok(m) => {
                let measured = a.measured.as_ref();
                let interval = measured.and_then(|m| m.interval.as_ref());
                ui.label(egui::RichText::new(format!("PSA {:.1} %", m.psa)).size(22.0));
                ui.label(egui::RichText::new(format!("PSD {:.1} %", m.psd)).size(18.0));
                let grade =
                    interval.map_or_else(|| m.myer_cotton.label().to_string(), |i| i.grade_label());
                ui.label(format!("Myer-Cotton grade {grade}"));
                if let Some(i) = interval {
                    ui.label(format!(
                        "Interval: PSA {:.1}–{:.1} %, PSD {:.1}–{:.1} % ({})",
                        i.psa[0],
                        i.psa[1],
                        i.psd[0],
                        i.psd[1],
                        i.covers()
                    ));
                    if i.spans_grade_boundary() {
                        ui.colored_label(RED, "The interval spans a Myer-Cotton boundary.");
                    }
                }
                if let Some(b) = measured.and_then(|m| m.band.as_ref()) {
                    ui.label(format!(
                        "Repeatability (frames {}–{}): PSA {:.1}–{:.1} %, median {:.1}",
                        b.frames[0], b.frames[1], b.psa[0], b.psa[2], b.psa[1]
                    ));
                }
                if let Some(m) = measured.filter(|m| m.frame_off_keyframe().is_some()) {
                    ui.label(format!("Measured at {}", m.frame_rule()));
                }
            }
            Err(e) => {
                ui.colored_label(RED, format!("Not measurable: {e}"));
            }
        }
        if let Some(m) = &a.measured {
            ui.label(format!("Depth model: {}", m.depth_model));
        }
        ui.label(format!("Field of view: {}", a.fov.summary()));
        ui.label("Areas are in relative units (depth up to scale).");
    }
    match o.review.keyframe() {
        Some((k, KeyframeSource::Auto)) => match o.review.auto_keyframe_note() {
            Some(note) => ui.label(format!("Keyframe {k} (auto; {note})")),
            None => ui.label(format!("Keyframe {k} (auto)")),
        },
        Some((k, KeyframeSource::Manual)) => ui.label(format!("Keyframe {k} (manual)")),
        None => ui.label("No keyframe yet"),
    };
    if let Some(n) = &state.notice {
        ui.label(n);
    }
}
