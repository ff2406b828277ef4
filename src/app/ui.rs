//! The review window (eframe/egui): a thin layer over [`AppState`]. It polls
//! the background work, shows the frame the frame server drew, and lays out
//! the panels: the menu and notice on top, the results, keyframe work, report
//! and settings on the right, the timeline at the bottom, the frame, the 3D
//! model and the area profile in the middle.

use std::path::{Path, PathBuf};

use eframe::egui;

use super::app_state::AppState;
use super::jobs::JobError;
use super::panels;
use super::state::Review;

const STATE_KEY: &str = "stenoscope-state";

/// The application: the state, and the textures that show it.
pub struct ReviewApp {
    pub state: AppState,
    /// The frame at the playhead, as the frame server drew it.
    frame: Option<egui::TextureHandle>,
    /// Why the frame at the playhead could not be shown (a damaged packet).
    frame_error: Option<String>,
    /// The frame shown is the playhead's proxy: the full frame is on its way.
    frame_preview: bool,
    /// The 3D view.
    pub model: panels::views::ModelView,
}

impl ReviewApp {
    /// Builds the app, restoring the saved state, and opens `path` (or the demo).
    pub fn new(cc: &eframe::CreationContext<'_>, path: Option<PathBuf>) -> Self {
        let state: AppState =
            cc.storage.and_then(|s| eframe::get_value(s, STATE_KEY)).unwrap_or_default();
        let mut app = Self {
            state,
            frame: None,
            frame_error: None,
            frame_preview: false,
            model: panels::views::ModelView::new(cc),
        };
        app.state.open_file(path.as_deref());
        app
    }

    /// Starts opening a procedure; on failure the previous one stays open and the error is shown.
    pub fn open_file(&mut self, path: &Path) {
        self.state.open_file(Some(path));
    }

    /// The review state, for tests.
    pub fn review(&self) -> Option<&Review> {
        self.state.open.as_ref().map(|o| &o.review)
    }

    /// The review state, mutable, for tests.
    pub fn review_mut(&mut self) -> Option<&mut Review> {
        self.state.open.as_mut().map(|o| &mut o.review)
    }

    /// Writes the PDF report of the current analysis (the button's action, without the dialog).
    ///
    /// # Errors
    /// A [`JobError`] saying why no report could be written.
    pub fn export_report_to(&self, path: &Path) -> Result<(), JobError> {
        self.state.export_report_to(path)
    }

    /// The last error shown in the window.
    pub fn error(&self) -> Option<&str> {
        self.state.error.as_deref()
    }

    /// True while an analysis, an export or a frame is on its way.
    pub fn busy(&self) -> bool {
        self.state.busy()
    }

    fn keys(&mut self, ctx: &egui::Context) {
        // Keyboard: ←/→ one frame, ↑/↓ ten frames, space plays.
        let keys = [
            (egui::Key::ArrowLeft, -1),
            (egui::Key::ArrowRight, 1),
            (egui::Key::ArrowUp, 10),
            (egui::Key::ArrowDown, -10),
        ];
        let pressed: Vec<i64> =
            ctx.input(|i| keys.iter().filter(|k| i.key_pressed(k.0)).map(|k| k.1).collect());
        let space = ctx.input(|i| i.key_pressed(egui::Key::Space));
        if let Some(o) = self.state.open.as_mut() {
            for d in pressed {
                o.review.step(d);
            }
        }
        if space {
            self.state.playing = !self.state.playing;
        }
    }
}

impl eframe::App for ReviewApp {
    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if let Some(o) = &self.state.open {
            self.state.overlay = o.review.overlay;
        }
        eframe::set_value(storage, STATE_KEY, &self.state);
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        // Files dropped on the window open like File → Open.
        let dropped = ctx.input(|i| {
            i.raw
                .dropped_files
                .first()
                .map(|f| f.path().to_path_buf())
                .filter(|p| !p.as_os_str().is_empty())
        });
        if let Some(p) = dropped {
            self.open_file(&p);
        }
        self.keys(&ctx);
        if self.state.playing {
            let fps = self.state.open.as_ref().map_or(25.0, |o| o.review.fps);
            self.state.playing = self.state.advance();
            ctx.request_repaint_after(std::time::Duration::from_secs_f64(1.0 / fps.max(1.0)));
        }
        if self.state.poll() {
            ctx.request_repaint_after(std::time::Duration::from_millis(20));
        }
        if let Some((_, shown)) = self.state.frame() {
            match shown {
                Ok(f) => {
                    let img = egui::ColorImage::from_rgb([f.width, f.height], &f.data);
                    self.frame = Some(ctx.load_texture("frame", img, egui::TextureOptions::LINEAR));
                    self.frame_error = None;
                    self.frame_preview = f.is_proxy();
                }
                // The timeline marks undecodable frames; the others still show.
                Err(e) => self.frame_error = Some(e.to_string()),
            }
            ctx.request_repaint();
        }
        egui::Panel::top("menu").show(ui, |ui| panels::menu::menu_ui(ui, &mut self.state));
        egui::Panel::right("results").min_size(300.0).show(ui, |ui| {
            egui::ScrollArea::vertical()
                .show(ui, |ui| panels::results::side_ui(ui, &mut self.state));
        });
        egui::Panel::bottom("timeline")
            .show(ui, |ui| panels::timeline::timeline_ui(ui, &mut self.state));
        egui::CentralPanel::default().show(ui, |ui| {
            panels::views::views_ui(
                ui,
                &mut self.state,
                self.frame.as_ref(),
                self.frame_error.as_deref(),
                self.frame_preview,
                &mut self.model,
            )
        });
    }
}
