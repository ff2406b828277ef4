//! A small line plot: series as polylines, marks as labelled vertical lines.

use eframe::egui;

/// A series: points and colour.
pub type Series<'a> = (&'a [[f64; 2]], egui::Color32);
/// A mark: x, colour and label.
pub type Mark<'a> = (f64, egui::Color32, &'a str);

/// Draws the plot over `x` × `y`; returns the x of a click, if any.
pub fn plot_ui(
    ui: &mut egui::Ui,
    height: f32,
    x: (f64, f64),
    y: (f64, f64),
    series: &[Series<'_>],
    marks: &[Mark<'_>],
) -> Option<f64> {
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
        p.text(
            top + egui::vec2(3.0, 2.0 + 11.0 * (i % 6) as f32),
            egui::Align2::LEFT_TOP,
            *label,
            egui::FontId::proportional(10.0),
            *color,
        );
    }
    let click = response.clicked().then(|| response.interact_pointer_pos()).flatten()?;
    Some(x.0 + f64::from((click.x - rect.left()) / rect.width()) * (x.1 - x.0))
}
