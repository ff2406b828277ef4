//! The report fields and export, and the analysis settings.

use std::path::PathBuf;

use eframe::egui;

use super::super::app_state::AppState;

pub fn report_ui(ui: &mut egui::Ui, state: &mut AppState) {
    ui.heading("Report");
    ui.horizontal(|ui| {
        let l = ui.label("Procedure label");
        ui.text_edit_singleline(&mut state.label).labelled_by(l.id);
    });
    ui.horizontal(|ui| {
        let l = ui.label("Operator");
        ui.text_edit_singleline(&mut state.operator).labelled_by(l.id);
    });
    if state.open.as_ref().is_some_and(|o| o.review.study.is_some()) {
        ui.checkbox(&mut state.report_patient, "Patient ID and study date on the report");
    }
    // A name ending in .dcm files the report as a DICOM Encapsulated PDF.
    if ui.button("Export report (PDF)…").on_hover_text("Name it .dcm to file it as DICOM").clicked()
        && let Some(p) = rfd::FileDialog::new()
            .set_file_name("report.pdf")
            .add_filter("PDF", &["pdf"])
            .add_filter("DICOM Encapsulated PDF", &["dcm"])
            .save_file()
    {
        state.export_report(p);
    }
}

/// Step-1 thresholds, the depth model and the calibration of this video.
pub fn settings_ui(ui: &mut egui::Ui, state: &mut AppState) {
    let mut apply = false;
    let mut chosen = None;
    egui::CollapsingHeader::new("Settings").show(ui, |ui| {
        let p = &mut state.params;
        ui.add(egui::Slider::new(&mut p.segment.threshold, 1..=254).text("dark threshold (≤)"));
        ui.add(
            egui::Slider::new(&mut p.track.iou_threshold, 0.05..=0.95).text("IoU threshold (>)"),
        );
        ui.add(egui::Slider::new(&mut p.track.max_lost, 1..=100).text("frames lost allowed"));
        ui.add(
            egui::Slider::new(&mut p.segment.min_area_fraction, 0.001..=0.1)
                .logarithmic(true)
                .text("minimum area (share of FOV)"),
        );
        let mut pick = None;
        ui.horizontal(|ui| {
            ui.label("Tracking start");
            for (i, (label, chosen)) in state.start_choices().into_iter().enumerate() {
                if ui.selectable_label(chosen, label).clicked() {
                    pick = Some(i);
                }
            }
        });
        if let Some(i) = pick {
            state.choose_start(i);
        }
        let mut model =
            state.depth_model.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
        ui.horizontal(|ui| {
            let l = ui.label("Depth model (.onnx, empty: photometric)");
            if ui.text_edit_singleline(&mut model).labelled_by(l.id).changed() {
                state.depth_model = (!model.trim().is_empty()).then(|| PathBuf::from(model.trim()));
            }
        });
        let mut own = state.finds_light();
        if ui
            .checkbox(&mut own, "Find the light's spot μ from the procedure (else as calibrated)")
            .changed()
        {
            state.find_light(own);
        }
        if let Some(o) = state.open.as_ref() {
            let current = o
                .review
                .annotations
                .calibration
                .as_ref()
                .map_or("calib.json beside the video".to_string(), |p| p.display().to_string());
            ui.label(format!("Calibration for this video: {current}"));
            if ui.button("Choose calibration…").clicked() {
                chosen =
                    rfd::FileDialog::new().add_filter("calibration", &["json", "xml"]).pick_file();
            }
        }
        apply = ui.button("Apply settings").clicked();
    });
    if let Some(p) = chosen {
        state.choose_calibration(p);
    }
    if apply {
        state.reanalyse();
    }
}
