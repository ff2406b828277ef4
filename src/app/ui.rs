//! The review window (eframe/egui): a thin layer over [`Review`] and [`Job`].
//!
//! Panels: the menu and notice on top; the results, keyframe work and
//! annotations on the right; the timeline with the IoU plot at the bottom; the
//! frame with the lumen overlay, the 3D model and the area profile in the middle.

use std::path::{Path, PathBuf};

use eframe::egui;

use super::jobs::Job;
use super::state::{KeyframeSource, OverlayToggles, Review};
use crate::io::{self, FrameSource};
use crate::pipeline::fov::FovMask;
use crate::pipeline::segment::{self, SegmentParams};
use crate::report::{overlay, pdf, scene};

/// Settings that persist through eframe storage.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Settings {
    pub overlay: OverlayToggles,
    pub recent: Vec<PathBuf>,
    pub depth_model: Option<PathBuf>,
    pub color_by_depth: bool,
    pub params: crate::workflow::step1::Step1Params,
    /// The calibration chosen for each video (also kept in the video's sidecar).
    pub calibrations: std::collections::BTreeMap<PathBuf, PathBuf>,
}

const SETTINGS_KEY: &str = "stenoscope-settings";

/// The demo procedure, embedded in the binary.
const DEMO_VIDEO: &[u8] = include_bytes!("../../assets/demo/video.mp4");
const DEMO_CALIB: &[u8] = include_bytes!("../../assets/demo/calib.json");
const DEMO_GT: &[u8] = include_bytes!("../../assets/demo/gt.json");

/// Writes the embedded demo procedure to a temporary folder and returns its video.
///
/// # Errors
/// An I/O error naming the folder.
pub fn demo_procedure() -> Result<PathBuf, String> {
    let dir = std::env::temp_dir().join(format!("stenoscope-demo-{}", env!("CARGO_PKG_VERSION")));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for (name, bytes) in [("video.mp4", DEMO_VIDEO), ("calib.json", DEMO_CALIB), ("gt.json", DEMO_GT)] {
        let p = dir.join(name);
        if std::fs::read(&p).ok().as_deref() != Some(bytes) {
            std::fs::write(&p, bytes).map_err(|e| format!("{}: {e}", p.display()))?;
        }
    }
    Ok(dir.join("video.mp4"))
}

/// The open procedure: its frames and the review state.
struct Open {
    source: Box<dyn FrameSource>,
    review: Review,
    job: Option<Job>,
    fov: Option<FovMask>,
    texture: Option<(usize, bool, egui::TextureHandle)>,
    model: Option<egui::TextureHandle>,
}

/// The application.
pub struct ReviewApp {
    open: Option<Open>,
    /// The 3D view's orbit, zoom and pan.
    view: crate::render::offscreen::View,
    settings: Settings,
    playing: bool,
    error: Option<String>,
    /// Report fields, as the clinician types them.
    label: String,
    operator: String,
    /// Which section a click on the area profile sets.
    pick_reference: bool,
}

impl ReviewApp {
    /// Builds the app, restoring settings, and opens `path` (or the demo).
    pub fn new(cc: &eframe::CreationContext<'_>, path: Option<PathBuf>) -> Self {
        let settings = cc.storage.and_then(|s| eframe::get_value(s, SETTINGS_KEY)).unwrap_or_default();
        let mut app = Self {
            open: None,
            view: Default::default(),
            settings,
            playing: false,
            error: None,
            label: "unlabelled".into(),
            operator: "unlabelled".into(),
            pick_reference: false,
        };
        match path.map_or_else(demo_procedure, Ok) {
            Ok(p) => app.open_file(&p),
            Err(e) => app.error = Some(e),
        }
        app
    }

    /// Opens a procedure; on failure the previous one stays open and the error is shown.
    pub fn open_file(&mut self, path: &Path) {
        let opened = io::open(path).map_err(|e| e.to_string()).and_then(|source| {
            let info = source.info().clone();
            let review = Review::open(path, info.frames, info.fps).map_err(|e| e.to_string())?;
            Ok((source, review))
        });
        match opened {
            Ok((source, mut review)) => {
                review.overlay = self.settings.overlay;
                if review.annotations.calibration.is_none()
                    && let Some(c) = self.settings.calibrations.get(path)
                {
                    review.annotations.calibration = Some(c.clone());
                }
                let job = Some(Job::spawn_with(path.to_path_buf(), review.annotations.clone(), self.job_options()));
                // Dropping the previous job cancels it.
                self.open = Some(Open { source, review, job, fov: None, texture: None, model: None });
                self.error = None;
                self.settings.recent.retain(|p| p != path);
                self.settings.recent.insert(0, path.to_path_buf());
                self.settings.recent.truncate(8);
            }
            Err(e) => self.error = Some(e),
        }
    }

    /// The review state, for tests.
    pub fn review(&self) -> Option<&Review> {
        self.open.as_ref().map(|o| &o.review)
    }

    /// The review state, mutable, for tests.
    pub fn review_mut(&mut self) -> Option<&mut Review> {
        self.open.as_mut().map(|o| &mut o.review)
    }

    /// Writes the PDF report of the current analysis (the button's action, without the dialog).
    ///
    /// # Errors
    /// A message saying why no report could be written.
    pub fn export_report_to(&self, path: &Path) -> Result<(), String> {
        let o = self.open.as_ref().ok_or("no procedure open")?;
        Self::export_report(o, path, &self.label, &self.operator)
    }

    /// The last error shown in the window.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// True while an analysis runs.
    pub fn busy(&self) -> bool {
        self.open.as_ref().is_some_and(|o| o.job.is_some())
    }

    fn job_options(&self) -> super::jobs::JobOptions {
        super::jobs::JobOptions { params: self.settings.params, depth_model: self.settings.depth_model.clone() }
    }

    fn reanalyse(o: &mut Open, options: super::jobs::JobOptions) {
        if let Some(v) = o.review.video.clone() {
            o.job = Some(Job::spawn_with(v, o.review.annotations.clone(), options));
            o.model = None;
        }
    }

    fn poll_job(o: &mut Open, ctx: &egui::Context) {
        let Some(job) = o.job.as_mut() else { return };
        match job.poll() {
            None => ctx.request_repaint_after(std::time::Duration::from_millis(50)),
            Some(r) => {
                match r.clone() {
                    Ok(a) => {
                        o.review.analysis = Some(a);
                        o.review.error = None;
                    }
                    Err(e) => o.review.error = Some(e),
                }
                o.job = None;
                o.model = None;
            }
        }
    }

    fn frame_texture(o: &mut Open, ctx: &egui::Context, show_overlay: bool) -> Option<egui::TextureHandle> {
        let k = o.review.current;
        if let Some((f, ov, t)) = &o.texture
            && *f == k
            && *ov == show_overlay
        {
            return Some(t.clone());
        }
        let frame = o.source.frame(k).ok()?;
        if o.fov.is_none() {
            o.fov = crate::workflow::step1::field_of_view(o.source.as_mut(), crate::pipeline::fov::FovSpec::Auto, 0).ok();
        }
        let shown = match (&o.fov, show_overlay) {
            (Some(fov), true) => {
                let s = segment::lumen(&frame, fov, &SegmentParams::default()).ok();
                let t = o.review.overlay;
                let rec = o.review.analysis.as_ref().and_then(|a| a.per_frame.iter().find(|r| r.frame == k).copied());
                let lumen = s.as_ref().map(|s| s.lumen_runs.clone()).unwrap_or_default();
                overlay::draw(
                    &frame,
                    &overlay::Overlay {
                        lumen: if t.lumen { &lumen } else { &[] },
                        detection: if t.detection { s.as_ref().and_then(|s| s.detections.first().copied()) } else { None },
                        track: if t.track { rec.and_then(|r| r.track) } else { None },
                        darkest: if t.darkest { s.as_ref().and_then(|s| s.darkest) } else { None },
                        fov: if t.fov { Some(fov) } else { None },
                    },
                )
            }
            _ => frame,
        };
        let img = egui::ColorImage::from_rgb([shown.width, shown.height], &shown.data);
        let tex = ctx.load_texture("frame", img, egui::TextureOptions::LINEAR);
        o.texture = Some((k, show_overlay, tex.clone()));
        Some(tex)
    }

    fn model_texture(o: &mut Open, ctx: &egui::Context, by_depth: bool, view: &crate::render::offscreen::View) -> Option<egui::TextureHandle> {
        if let Some(t) = &o.model {
            return Some(t.clone());
        }
        let a = o.review.analysis.as_ref()?;
        let fa = a.frame.as_ref()?;
        let camera = a
            .calibration
            .as_ref()
            .and_then(|p| crate::io::calib::load(p).ok())
            .and_then(|c| c.camera.for_size(fa.frame.width, fa.frame.height).ok());
        let sc = scene::build(&fa.cloud, &fa.frame, fa.measurement.as_ref().ok(), by_depth, camera.as_ref());
        let rgba = crate::render::offscreen::render_view(&sc, 480, 360, view).ok()?;
        let img = egui::ColorImage::from_rgba_unmultiplied([480, 360], &rgba);
        let tex = ctx.load_texture("model", img, egui::TextureOptions::LINEAR);
        o.model = Some(tex.clone());
        Some(tex)
    }

    /// Writes the PDF report of the current analysis to `path`.
    fn export_report(o: &Open, path: &Path, label: &str, operator: &str) -> Result<(), String> {
        let a = o.review.analysis.as_ref().ok_or("no analysis yet")?;
        let fa = a.frame.as_ref().ok_or("no keyframe to report")?;
        let cal_path = a.calibration.as_ref().ok_or("no calibration")?;
        let cal = crate::io::calib::load(cal_path).map_err(|e| e.to_string())?;
        let fov = a.fov.clone().unwrap_or_else(|| FovMask::full(fa.frame.width, fa.frame.height));
        let (k, source) = o.review.keyframe().ok_or("no keyframe")?;
        let request = crate::report::ReportRequest {
            label,
            operator,
            calibration: &cal,
            fov: &fov,
            keyframe: k,
            keyframe_source: match source {
                KeyframeSource::Auto => "auto",
                KeyframeSource::Manual => "manual",
            },
            depth_model: &a.depth_model,
            band: a.band.as_ref(),
        };
        let (bytes, _) = crate::report::build(fa, &request).map_err(|e| e.to_string())?;
        std::fs::write(path, bytes).map_err(|e| format!("{}: {e}", path.display()))
    }
}

impl eframe::App for ReviewApp {
    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if let Some(o) = &self.open {
            self.settings.overlay = o.review.overlay;
        }
        eframe::set_value(storage, SETTINGS_KEY, &self.settings);
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        // Files dropped on the window open like File → Open.
        let dropped: Option<PathBuf> = ctx.input(|i| i.raw.dropped_files.first().map(|f| f.path().to_path_buf()).filter(|p| !p.as_os_str().is_empty()));
        if let Some(p) = dropped {
            self.open_file(&p);
        }
        if let Some(o) = self.open.as_mut() {
            Self::poll_job(o, &ctx);
            // Keyboard: ←/→ one frame, ↑/↓ ten frames, space plays.
            let (l, r, u, d, space) = ctx.input(|i| {
                (i.key_pressed(egui::Key::ArrowLeft), i.key_pressed(egui::Key::ArrowRight), i.key_pressed(egui::Key::ArrowUp), i.key_pressed(egui::Key::ArrowDown), i.key_pressed(egui::Key::Space))
            });
            for (pressed, delta) in [(l, -1), (r, 1), (u, 10), (d, -10)] {
                if pressed {
                    o.review.step(delta);
                }
            }
            if space {
                self.playing = !self.playing;
            }
            if self.playing {
                o.review.step(1);
                ctx.request_repaint_after(std::time::Duration::from_secs_f64(1.0 / o.review.fps.max(1.0)));
            }
        }
        egui::Panel::top("menu").show(ui, |ui| self.menu_ui(ui));
        egui::Panel::right("results").min_size(300.0).show(ui, |ui| self.results_ui(ui));
        egui::Panel::bottom("timeline").show(ui, |ui| self.timeline_ui(ui));
        egui::CentralPanel::default().show(ui, |ui| self.views_ui(ui, &ctx));
    }
}

impl ReviewApp {
    fn menu_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.menu_button("File", |ui| {
                if ui.button("Open…").clicked() {
                    if let Some(p) = rfd::FileDialog::new().pick_file() {
                        self.open_file(&p);
                    }
                    ui.close();
                }
                if ui.button("Open folder of frames…").clicked() {
                    if let Some(p) = rfd::FileDialog::new().pick_folder() {
                        self.open_file(&p);
                    }
                    ui.close();
                }
                ui.separator();
                let recent = self.settings.recent.clone();
                for p in recent {
                    if ui.button(p.display().to_string()).clicked() {
                        self.open_file(&p);
                        ui.close();
                    }
                }
            });
            ui.separator();
            ui.colored_label(egui::Color32::from_rgb(220, 60, 60), pdf::NOTICE);
            if let Some(o) = &self.open
                && let Some(v) = &o.review.video
            {
                ui.label(v.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
            }
        });
        if let Some(e) = &self.error {
            ui.colored_label(egui::Color32::from_rgb(230, 80, 80), format!("Could not open: {e}"));
        }
    }

    fn results_ui(&mut self, ui: &mut egui::Ui) {
        let options = self.job_options();
        let Some(o) = self.open.as_mut() else {
            ui.label("Open a procedure (File → Open, or drop a file here).");
            return;
        };
        ui.heading("Results");
        if let Some(job) = &o.job {
            let (d, t) = job.progress();
            ui.add(egui::ProgressBar::new(if t > 0 { d as f32 / t as f32 } else { 0.0 }).text(format!("analysing {d}/{t} frames")));
        }
        if let Some(e) = &o.review.error {
            ui.colored_label(egui::Color32::from_rgb(230, 80, 80), format!("Not measurable: {e}"));
        }
        if let Some(a) = &o.review.analysis {
            match &a.measurement {
                Ok(m) => {
                    ui.label(egui::RichText::new(format!("PSA {:.1} %", m.psa)).size(22.0));
                    ui.label(egui::RichText::new(format!("PSD {:.1} %", m.psd)).size(18.0));
                    ui.label(format!("Myer-Cotton grade {}", m.myer_cotton.label()));
                    if let Some(b) = &a.band {
                        ui.label(format!("Repeatability (frames {}–{}): PSA {:.1}–{:.1} %, median {:.1}", b.frames[0], b.frames[1], b.psa[0], b.psa[2], b.psa[1]));
                        ui.label(format!("PSD {:.1}–{:.1} %, median {:.1}", b.psd[0], b.psd[2], b.psd[1]));
                    }
                }
                Err(e) => {
                    ui.colored_label(egui::Color32::from_rgb(230, 80, 80), format!("Not measurable: {e}"));
                }
            }
            ui.label(format!("Depth model: {}", a.depth_model));
            ui.label("Areas are in relative units (depth up to scale).");
        }
        match o.review.keyframe() {
            Some((k, KeyframeSource::Auto)) => ui.label(format!("Keyframe {k} (auto)")),
            Some((k, KeyframeSource::Manual)) => ui.label(format!("Keyframe {k} (manual)")),
            None => ui.label("No keyframe yet"),
        };
        ui.separator();
        ui.heading("Keyframe");
        let mut changed = false;
        let mut err = None;
        if let Some(auto) = o.review.analysis.as_ref().and_then(|a| a.auto_keyframe)
            && ui.button(format!("Jump to auto keyframe ({auto})")).clicked()
        {
            o.review.seek(auto);
        }
        let mut act = |r: Result<(), super::sidecar::SidecarError>, changed: &mut bool| match r {
            Ok(()) => *changed = true,
            Err(e) => err = Some(e.to_string()),
        };
        if ui.button("Set keyframe here").clicked() {
            act(o.review.override_keyframe_here(), &mut changed);
        }
        if ui.button("Use auto keyframe").clicked() {
            act(o.review.clear_keyframe_override(), &mut changed);
        }
        if ui.button("Set tracking start here").clicked() {
            act(o.review.set_tracking_start_here(), &mut changed);
        }
        ui.horizontal(|ui| {
            if ui.button("Interval start here").clicked() {
                act(o.review.interval_start_here(), &mut changed);
            }
            if ui.button("Interval end here").clicked() {
                act(o.review.interval_end_here(), &mut changed);
            }
        });
        if ui.button("Undo").clicked() {
            match o.review.undo() {
                Ok(true) => changed = true,
                Ok(false) => {}
                Err(e) => err = Some(e.to_string()),
            }
        }
        if ui.button("Export annotations as gt.json…").clicked()
            && let Some(p) = rfd::FileDialog::new().set_file_name("gt.json").save_file()
        {
            let text = serde_json::to_string_pretty(&o.review.export_gt(None)).unwrap_or_default();
            if let Err(e) = std::fs::write(&p, text) {
                err = Some(format!("{}: {e}", p.display()));
            }
        }
        if let Some(e) = err {
            o.review.error = Some(e);
        }
        if changed {
            Self::reanalyse(o, options.clone());
        }
        let a = &o.review.annotations;
        ui.label(format!(
            "Tracking start: {}   Interval: {}",
            a.tracking_start.map_or("0".into(), |v| v.to_string()),
            a.optimal_interval.map_or("—".into(), |[x, y]| format!("{x}–{y}"))
        ));
        ui.separator();
        ui.heading("Report");
        ui.horizontal(|ui| {
            let l = ui.label("Procedure label");
            ui.text_edit_singleline(&mut self.label).labelled_by(l.id);
        });
        ui.horizontal(|ui| {
            let l = ui.label("Operator");
            ui.text_edit_singleline(&mut self.operator).labelled_by(l.id);
        });
        if ui.button("Export report (PDF)…").clicked()
            && let Some(p) = rfd::FileDialog::new().set_file_name("report.pdf").save_file()
            && let Err(e) = Self::export_report(o, &p, &self.label, &self.operator)
        {
            o.review.error = Some(e);
        }
        ui.separator();
        let mut apply = false;
        egui::CollapsingHeader::new("Settings").show(ui, |ui| {
            let p = &mut self.settings.params;
            ui.add(egui::Slider::new(&mut p.segment.threshold, 1..=254).text("dark threshold (≤)"));
            ui.add(egui::Slider::new(&mut p.track.iou_threshold, 0.05..=0.95).text("IoU threshold (>)"));
            ui.add(egui::Slider::new(&mut p.track.max_lost, 1..=100).text("frames lost allowed"));
            ui.add(egui::Slider::new(&mut p.segment.min_area_fraction, 0.001..=0.1).logarithmic(true).text("minimum area (share of FOV)"));
            let mut model = self.settings.depth_model.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
            ui.horizontal(|ui| {
                let l = ui.label("Depth model (.onnx, empty: photometric)");
                if ui.text_edit_singleline(&mut model).labelled_by(l.id).changed() {
                    self.settings.depth_model = (!model.trim().is_empty()).then(|| PathBuf::from(model.trim()));
                }
            });
            if let Some(o) = self.open.as_mut() {
                let current = o.review.annotations.calibration.as_ref().map_or("calib.json beside the video".to_string(), |p| p.display().to_string());
                ui.label(format!("Calibration for this video: {current}"));
                if ui.button("Choose calibration…").clicked()
                    && let Some(p) = rfd::FileDialog::new().add_filter("calibration", &["json", "xml"]).pick_file()
                {
                    if let Some(v) = o.review.video.clone() {
                        self.settings.calibrations.insert(v, p.clone());
                    }
                    match o.review.set_calibration(Some(p)) {
                        Ok(()) => apply = true,
                        Err(e) => o.review.error = Some(e.to_string()),
                    }
                }
            }
            if ui.button("Apply settings").clicked() {
                apply = true;
            }
        });
        if apply {
            let options = self.job_options();
            if let Some(o) = self.open.as_mut() {
                Self::reanalyse(o, options);
            }
        }
        ui.label(egui::RichText::new(pdf::CAVEAT).small());
    }

    fn timeline_ui(&mut self, ui: &mut egui::Ui) {
        let Some(o) = self.open.as_mut() else { return };
        let last = o.review.frames.saturating_sub(1);
        ui.horizontal(|ui| {
            if ui.button("−10").clicked() {
                o.review.step(-10);
            }
            if ui.button("−1").clicked() {
                o.review.step(-1);
            }
            if ui.button(if self.playing { "Pause" } else { "Play" }).clicked() {
                self.playing = !self.playing;
            }
            if ui.button("+1").clicked() {
                o.review.step(1);
            }
            if ui.button("+10").clicked() {
                o.review.step(10);
            }
            let mut k = o.review.current;
            ui.add(egui::Slider::new(&mut k, 0..=last).text("frame"));
            o.review.seek(k);
            ui.label(format!("{:.2} s", o.review.time_s()));
        });
        ui.horizontal(|ui| {
            let t = &mut o.review.overlay;
            ui.checkbox(&mut t.lumen, "Lumen mask");
            ui.checkbox(&mut t.detection, "Detection box");
            ui.checkbox(&mut t.darkest, "Darkest pixel");
            ui.checkbox(&mut t.fov, "FOV border");
            ui.checkbox(&mut t.track, "Tracked box");
        });
        if let Some(a) = &o.review.analysis {
            let iou: Vec<[f64; 2]> = a.per_frame.iter().map(|r| [r.frame as f64, r.iou]).collect();
            let tracked: Vec<[f64; 2]> = a.per_frame.iter().map(|r| [r.frame as f64, if r.track.is_some() { 1.05 } else { 0.0 }]).collect();
            let ann = &o.review.annotations;
            let mut marks = vec![(o.review.current as f64, egui::Color32::WHITE, "current"), (ann.tracking_start.unwrap_or(0) as f64, egui::Color32::GRAY, "tracking start")];
            if let Some(k) = a.auto_keyframe {
                marks.push((k as f64, egui::Color32::from_rgb(255, 200, 0), "auto keyframe"));
            }
            if let Some(k) = ann.keyframe_override {
                marks.push((k as f64, egui::Color32::from_rgb(255, 90, 200), "manual keyframe"));
            }
            if let Some([x, y]) = ann.optimal_interval {
                marks.push((x as f64, egui::Color32::from_rgb(80, 220, 120), "interval start"));
                marks.push((y as f64, egui::Color32::from_rgb(80, 220, 120), "interval end"));
            }
            ui.label("IoU per frame (blue) and track alive (grey)");
            if let Some(f) = plot_ui(ui, 100.0, (0.0, last.max(1) as f64), (0.0, 1.1), &[(&iou, egui::Color32::from_rgb(90, 160, 255)), (&tracked, egui::Color32::GRAY)], &marks) {
                o.review.seek(f.round().max(0.0) as usize);
            }
        }
    }

    fn views_ui(&mut self, ui: &mut egui::Ui, ctx: &egui::Context) {
        let options = self.job_options();
        let Some(o) = self.open.as_mut() else { return };
        let show_overlay = true;
        ui.horizontal_top(|ui| {
            if let Some(tex) = Self::frame_texture(o, ctx, show_overlay) {
                let size = tex.size_vec2();
                let scale = (ui.available_width() * 0.5 / size.x).min(ui.available_height() / size.y).max(0.1);
                ui.image((tex.id(), size * scale));
            }
            ui.vertical(|ui| {
                ui.horizontal(|ui| {
                    if ui.checkbox(&mut self.settings.color_by_depth, "Colour the 3D model by depth").changed() {
                        o.model = None;
                    }
                    if ui.button("Reset view").clicked() {
                        self.view = Default::default();
                        o.model = None;
                    }
                });
                if let Some(tex) = Self::model_texture(o, ctx, self.settings.color_by_depth, &self.view) {
                    let size = tex.size_vec2();
                    let scale = (ui.available_width() / size.x).clamp(0.1, 1.0);
                    let r = ui.add(egui::Image::new((tex.id(), size * scale)).sense(egui::Sense::click_and_drag()));
                    // Drag to orbit, right-drag to pan, scroll to zoom.
                    let d = r.drag_delta();
                    let mut moved = false;
                    if r.dragged_by(egui::PointerButton::Primary) && d != egui::Vec2::ZERO {
                        self.view.yaw_deg += d.x * 0.4;
                        self.view.pitch_deg = (self.view.pitch_deg + d.y * 0.4).clamp(-85.0, 85.0);
                        moved = true;
                    }
                    if r.dragged_by(egui::PointerButton::Secondary) && d != egui::Vec2::ZERO {
                        self.view.pan[0] -= d.x / (size.x * scale);
                        self.view.pan[1] += d.y / (size.y * scale);
                        moved = true;
                    }
                    if r.hovered() {
                        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
                        if scroll != 0.0 {
                            self.view.zoom = (self.view.zoom * (1.0 + scroll * 0.002)).clamp(0.2, 10.0);
                            moved = true;
                        }
                    }
                    if moved {
                        o.model = None;
                    }
                    ui.label("3D model: stenosis (green), reference (blue), camera field of view (grey); drag to orbit, right-drag to pan, scroll to zoom");
                }
                if let Some(m) = o.review.analysis.as_ref().and_then(|a| a.measurement.as_ref().ok()) {
                    let z0 = m.area_profile.first().map_or(0.0, |e| e.depth);
                    let z1 = (z0 + 1.6 * (m.stenosis.depth - z0)).min(m.area_profile.last().map_or(1.0, |e| e.depth));
                    let shown = || m.area_profile.iter().filter(|e| e.depth <= z1);
                    let pts: Vec<[f64; 2]> = shown().filter_map(|e| e.area.map(|a| [e.depth, a])).collect();
                    let amax = pts.iter().map(|p| p[1]).fold(0.0, f64::max).max(1e-9);
                    let cov: Vec<[f64; 2]> = shown().map(|e| [e.depth, e.coverage * amax * 0.2]).collect();
                    let marks = [(m.stenosis.depth, egui::Color32::from_rgb(40, 200, 90), "stenosis"), (m.reference.depth, egui::Color32::from_rgb(60, 130, 255), "reference")];
                    ui.label("Area profile A(z) (white), coverage (grey), sections: stenosis green, reference blue");
                    ui.horizontal(|ui| {
                        ui.label("A click on the profile sets the");
                        ui.radio_value(&mut self.pick_reference, false, "stenosis");
                        ui.radio_value(&mut self.pick_reference, true, "reference");
                    });
                    let clicked = plot_ui(ui, 150.0, (z0, z1), (0.0, amax * 1.05), &[(&pts, egui::Color32::WHITE), (&cov, egui::Color32::GRAY)], &marks);
                    if let Some(z) = clicked {
                        let r = if self.pick_reference { o.review.override_section(None, Some(z)) } else { o.review.override_section(Some(z), None) };
                        match r {
                            Ok(()) => Self::reanalyse(o, options.clone()),
                            Err(e) => o.review.error = Some(e.to_string()),
                        }
                    }
                }
            });
        });
    }
}

/// A small line plot: series as polylines, marks as labelled vertical lines.
/// Returns the x of a click, if any.
fn plot_ui(ui: &mut egui::Ui, height: f32, x: (f64, f64), y: (f64, f64), series: &[(&[[f64; 2]], egui::Color32)], marks: &[(f64, egui::Color32, &str)]) -> Option<f64> {
    let width = ui.available_width().max(50.0);
    let (rect, response) = ui.allocate_exact_size(egui::vec2(width, height), egui::Sense::click());
    let p = ui.painter_at(rect);
    p.rect_filled(rect, 2.0, egui::Color32::from_gray(24));
    let to = |v: [f64; 2]| {
        let tx = ((v[0] - x.0) / (x.1 - x.0).max(1e-12)) as f32;
        let ty = ((v[1] - y.0) / (y.1 - y.0).max(1e-12)) as f32;
        egui::pos2(rect.left() + tx * rect.width(), rect.bottom() - ty * rect.height())
    };
    for (pts, color) in series {
        let line: Vec<egui::Pos2> = pts.iter().map(|&v| to(v)).collect();
        p.add(egui::Shape::line(line, egui::Stroke::new(1.5, *color)));
    }
    for (i, (mx, color, label)) in marks.iter().enumerate() {
        let top = to([*mx, y.1]);
        p.line_segment([top, to([*mx, y.0])], egui::Stroke::new(1.0, *color));
        p.text(top + egui::vec2(3.0, 2.0 + 11.0 * (i % 4) as f32), egui::Align2::LEFT_TOP, *label, egui::FontId::proportional(10.0), *color);
    }
    let click = response.clicked().then(|| response.interact_pointer_pos()).flatten()?;
    Some(x.0 + f64::from((click.x - rect.left()) / rect.width()) * (x.1 - x.0))
}
