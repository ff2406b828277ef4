//! The middle of the window: the frame with the lumen overlay, the 3D model
//! (orbit, pan, zoom) and the area profile (a click picks a section).

use std::sync::Arc;

use eframe::egui;

use super::super::app_state::AppState;
use super::plot::plot_ui;
use crate::render::offscreen::{Scene, View};

/// The 3D view: drawn on eframe's own device through the renderer's paint
/// callback (built once in [`ModelView::new`]); a drag only changes the view.
pub struct ModelView {
    /// False without a wgpu render state (then the view says so).
    gpu: bool,
}

impl ModelView {
    pub fn new(cc: &eframe::CreationContext<'_>) -> Self {
        if let Some(rs) = cc.wgpu_render_state.as_ref() {
            crate::render::callback::register(rs);
        }
        Self { gpu: cc.wgpu_render_state.is_some() }
    }

    /// Draws `scene`, which `scene_id` names (a new id uploads it again).
    pub fn show(&mut self, ui: &mut egui::Ui, scene: &Arc<Scene>, scene_id: u64, view: &mut View) {
        if !self.gpu {
            ui.label("The 3D view needs a wgpu renderer.");
            return;
        }
        let width = ui.available_width().clamp(160.0, 480.0);
        let size = egui::vec2(width, width * 0.75);
        let (rect, r) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
        ui.painter().add(crate::render::callback::paint_callback(
            rect,
            scene.clone(),
            scene_id,
            *view,
        ));
        orbit(ui, &r, size, view);
    }
}

/// Drag to orbit, right-drag to pan, scroll to zoom.
fn orbit(ui: &egui::Ui, r: &egui::Response, size: egui::Vec2, view: &mut View) {
    let d = r.drag_delta();
    if r.dragged_by(egui::PointerButton::Primary) && d != egui::Vec2::ZERO {
        view.yaw_deg += d.x * 0.4;
        view.pitch_deg = (view.pitch_deg + d.y * 0.4).clamp(-85.0, 85.0);
    }
    if r.dragged_by(egui::PointerButton::Secondary) && d != egui::Vec2::ZERO {
        view.pan[0] -= d.x / size.x;
        view.pan[1] += d.y / size.y;
    }
    if r.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            view.zoom = (view.zoom * (1.0 + scroll * 0.002)).clamp(0.2, 10.0);
        }
    }
}

pub fn views_ui(
    ui: &mut egui::Ui,
    state: &mut AppState,
    frame: Option<&egui::TextureHandle>,
    frame_error: Option<&str>,
    preview: bool,
    model: &mut ModelView,
) {
    ui.horizontal_top(|ui| {
        if let Some(e) = frame_error {
            ui.colored_label(egui::Color32::from_rgb(230, 80, 80), format!("This frame cannot be shown: {e}"));
        } else if let Some(tex) = frame {
            let size = tex.size_vec2();
            let scale = (ui.available_width() * 0.5 / size.x).min(ui.available_height() / size.y).max(0.1);
            if preview {
                // The proxy is drawn without the overlay until the full frame replaces it.
                ui.vertical(|ui| {
                    ui.image((tex.id(), size * scale));
                    ui.weak("preview: decoding the full frame…");
                });
            } else {
                ui.image((tex.id(), size * scale));
            }
        }
        ui.vertical(|ui| {
            ui.horizontal(|ui| {
                ui.checkbox(&mut state.color_by_depth, "Colour the 3D model by depth");
                if ui.button("Reset view").clicked() {
                    state.view = View::default();
                }
            });
            let by_depth = usize::from(state.color_by_depth);
            let scene = state.open.as_ref().and_then(|o| Some((o.review.scenes.as_ref()?[by_depth].clone(), o.review.generation)));
            if let Some((scene, generation)) = scene {
                // Each analysis and colouring is a scene of its own.
                model.show(ui, &scene, generation * 2 + by_depth as u64, &mut state.view);
                ui.label("3D model: stenosis (green), reference (blue), camera field of view (grey); drag to orbit, right-drag to pan, scroll to zoom");
            }
            profile_ui(ui, state);
        });
    });
}

/// The area profile A(z) with both sections; a click overrides one of them.
fn profile_ui(ui: &mut egui::Ui, state: &mut AppState) {
    let Some(a) = state.open.as_ref().and_then(|o| o.review.analysis.clone()) else { return };
    let Ok(m) = a.measurement() else { return };
    let z0 = m.area_profile.first().map_or(0.0, |e| e.depth);
    let z1 =
        (z0 + 1.6 * (m.stenosis.depth - z0)).min(m.area_profile.last().map_or(1.0, |e| e.depth));
    let shown = || m.area_profile.iter().filter(|e| e.depth <= z1);
    let pts: Vec<[f64; 2]> = shown().filter_map(|e| e.area.map(|a| [e.depth, a])).collect();
    let amax = pts.iter().map(|p| p[1]).fold(0.0, f64::max).max(1e-9);
    let cov: Vec<[f64; 2]> = shown().map(|e| [e.depth, e.coverage * amax * 0.2]).collect();
    let marks = [
        (m.stenosis.depth, egui::Color32::from_rgb(40, 200, 90), "stenosis"),
        (m.reference.depth, egui::Color32::from_rgb(60, 130, 255), "reference"),
    ];
    ui.label(
        "Area profile A(z) (white), coverage (grey), sections: stenosis green, reference blue",
    );
    ui.horizontal(|ui| {
        ui.label("A click on the profile sets the");
        ui.radio_value(&mut state.pick_reference, false, "stenosis");
        ui.radio_value(&mut state.pick_reference, true, "reference");
    });
    let series = [(pts.as_slice(), egui::Color32::WHITE), (cov.as_slice(), egui::Color32::GRAY)];
    let Some(z) = plot_ui(ui, 150.0, (z0, z1), (0.0, amax * 1.05), &series, &marks) else { return };
    let pick_reference = state.pick_reference;
    if let Some(o) = state.open.as_mut() {
        let r = if pick_reference {
            o.review.override_section(None, Some(z))
        } else {
            o.review.override_section(Some(z), None)
        };
        state.edited(r);
    }
}
