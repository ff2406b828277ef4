//! The menu bar: File → Open, recent files, the research-use notice and the
//! open file's name; under it, a DICOM study's patient header, which the
//! clinician can hide.

use eframe::egui;

use super::super::app_state::{AppState, PatientHeader};
use crate::report::pdf;

pub fn menu_ui(ui: &mut egui::Ui, app: &mut AppState) {
    let mut open = None;
    ui.horizontal(|ui| {
        ui.menu_button("File", |ui| {
            if ui.button("Open…").clicked() {
                open = rfd::FileDialog::new().pick_file();
                ui.close();
            }
            if ui.button("Open folder of frames or DICOM files…").clicked() {
                open = rfd::FileDialog::new().pick_folder();
                ui.close();
            }
            ui.separator();
            for p in &app.recent {
                if ui.button(p.display().to_string()).clicked() {
                    open = Some(p.clone());
                    ui.close();
                }
            }
        });
        ui.separator();
        ui.colored_label(egui::Color32::from_rgb(220, 60, 60), pdf::NOTICE);
        if let Some(name) =
            app.open.as_ref().and_then(|o| o.review.video.as_ref()).and_then(|v| v.file_name())
        {
            ui.label(name.to_string_lossy());
        }
    });
    match app.patient_header() {
        Some(PatientHeader::Shown(line)) => {
            ui.horizontal(|ui| {
                ui.strong(line);
                if ui.small_button("Hide patient details").clicked() {
                    app.show_patient = false;
                }
            });
        }
        Some(PatientHeader::Hidden) if ui.small_button("Show patient details").clicked() => {
            app.show_patient = true;
        }
        Some(PatientHeader::Hidden) | None => {}
    }
    if let Some(e) = &app.error {
        ui.colored_label(egui::Color32::from_rgb(230, 80, 80), format!("Could not open: {e}"));
    }
    if let Some(p) = open {
        app.open_file(Some(&p));
    }
}
