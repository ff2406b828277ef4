//! Keyframe work: jump to the auto keyframe, override it, set the tracking
//! start, annotate the optimal interval, undo, and export the annotations.

use eframe::egui;

use super::super::app_state::AppState;

pub fn keyframe_ui(ui: &mut egui::Ui, state: &mut AppState) {
    let Some(o) = state.open.as_mut() else { return };
    ui.heading("Keyframe");
    if let Some(auto) = o.review.analysis.as_ref().and_then(|a| a.auto_keyframe)
        && ui.button(format!("Jump to auto keyframe ({auto})")).clicked()
    {
        o.review.seek(auto);
    }
    // An automatic keyframe is measured at its band's median frame.
    if let Some(m) = o.review.analysis.as_ref().and_then(|a| a.frame_off_keyframe())
        && ui.button(format!("Jump to the frame measured ({m})")).clicked()
    {
        o.review.seek(m);
    }
    let r = &mut o.review;
    let mut edit = None;
    if ui.button("Set keyframe here").clicked() {
        edit = Some(r.override_keyframe_here());
    }
    if ui.button("Use auto keyframe").clicked() {
        edit = Some(r.clear_keyframe_override());
    }
    ui.horizontal(|ui| {
        if ui.button("Set tracking start here").clicked() {
            edit = Some(r.set_tracking_start_here());
        }
        if r.annotations.tracking_start.is_some() && ui.button("Use setting's start").clicked() {
            edit = Some(r.clear_tracking_start());
        }
    });
    ui.horizontal(|ui| {
        if ui.button("Interval start here").clicked() {
            edit = Some(r.interval_start_here());
        }
        if ui.button("Interval end here").clicked() {
            edit = Some(r.interval_end_here());
        }
    });
    if ui.button("Undo").clicked() {
        edit = match r.undo() {
            Ok(true) => Some(Ok(())),
            Ok(false) => None,
            Err(e) => Some(Err(e)),
        };
    }
    let a = &r.annotations;
    ui.label(format!(
        "Tracking start: {}   Interval: {}",
        r.tracking_start().0,
        a.optimal_interval.map_or("—".into(), |[x, y]| format!("{x}–{y}"))
    ));
    let mut apply_fov = false;
    ui.horizontal(|ui| {
        let label = ui.label("Field of view:");
        let edit = egui::TextEdit::singleline(&mut o.fov_text)
            .desired_width(150.0)
            .hint_text("auto, circle:cx,cy,r, polygon:…, mask:PNG");
        let typed = ui.add(edit).labelled_by(label.id);
        let enter = typed.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        apply_fov = ui.button("Apply").clicked() || enter;
    });
    let export = ui.button("Export annotations as gt.json…").clicked();
    if let Some(result) = edit {
        state.edited(result);
    }
    if apply_fov {
        state.apply_fov();
    }
    if export && let Some(p) = rfd::FileDialog::new().set_file_name("gt.json").save_file() {
        state.export_gt(p);
    }
}
