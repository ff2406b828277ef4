//! The one-page PDF report (A4), drawn with krilla and the embedded DejaVu Sans.

use krilla::Document;
use krilla::color::rgb;
use krilla::geom::{PathBuilder, Point, Rect, Size, Transform};
use krilla::image::Image;
use krilla::num::NormalizedF32;
use krilla::page::PageSettings;
use krilla::paint::{Fill, Stroke};
use krilla::text::{Font, TextDirection};

use crate::pipeline::stenosis::ProfileEntry;

/// The embedded font (DejaVu Sans, Bitstream Vera licence, see assets/fonts).
pub const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The research-use notice, printed on every report.
pub const NOTICE: &str = "Research use only — not a diagnostic device.";
/// The reference caveat, printed on every report.
pub const CAVEAT: &str = "The reference section lies above the stenosis (between the vocal cords and the narrowing), \
as in the method's paper; clinical grading uses the trachea below it, so PSA may be slightly underestimated.";

/// Everything the report shows.
pub struct ReportContent {
    pub label: String,
    pub operator: String,
    /// Patient ID and study date, only when the user asks for them.
    pub patient: Option<String>,
    pub date: String,
    pub version: String,
    pub calibration: String,
    pub keyframe: Option<usize>,
    pub keyframe_source: String,
    /// The frame measured and why, when it is not the keyframe (an automatic
    /// keyframe is measured at its band's median frame).
    pub measured_at: Option<(usize, String)>,
    pub depth_model: String,
    /// The field of view: its shape and confidence, and a warning when it is uncertain.
    pub fov: String,
    /// (PSA %, PSD %, Myer-Cotton grade), or why the keyframe is not measurable.
    pub result: Result<(f64, f64, String), String>,
    /// PSA band: (min, median, max, first frame, last frame).
    pub band: Option<(f64, f64, f64, usize, usize)>,
    /// The interval: PSA [low, high], PSD [low, high], the grade range as read
    /// ("II" or "II–III"), and what it covers.
    pub interval: Option<([f64; 2], [f64; 2], String, String)>,
    pub profile: Vec<ProfileEntry>,
    pub stenosis_depth: Option<f64>,
    pub reference_depth: Option<f64>,
    /// PNG of the frame measured with the overlay.
    pub keyframe_png: Vec<u8>,
    /// PNG of the 3D model, or why it could not be rendered.
    pub model_png: Result<Vec<u8>, String>,
}

#[derive(Debug, thiserror::Error)]
pub enum PdfError {
    #[error("the embedded font could not be loaded")]
    Font,
    #[error("an image could not be embedded: {0}")]
    Image(String),
    #[error("the PDF could not be written: {0}")]
    Pdf(String),
}

const W: f32 = 595.0;
const H: f32 = 842.0;
const MARGIN: f32 = 40.0;

fn fill(c: (u8, u8, u8)) -> Option<Fill> {
    Some(Fill {
        paint: rgb::Color::new(c.0, c.1, c.2).into(),
        opacity: NormalizedF32::ONE,
        rule: Default::default(),
    })
}

fn stroke(c: (u8, u8, u8), width: f32) -> Option<Stroke> {
    Some(Stroke { paint: rgb::Color::new(c.0, c.1, c.2).into(), width, ..Default::default() })
}

/// Splits `text` into lines of at most `max` characters at spaces.
fn wrap(text: &str, max: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split(' ') {
        let cur = lines.last_mut().map_or(0, |l| l.chars().count());
        if cur > 0 && cur + 1 + word.chars().count() > max {
            lines.push(String::new());
        }
        if let Some(l) = lines.last_mut() {
            if !l.is_empty() {
                l.push(' ');
            }
            l.push_str(word);
        }
    }
    lines
}

/// Renders the report.
///
/// # Errors
/// [`PdfError`] when the font, an image or the PDF cannot be produced.
pub fn render(c: &ReportContent) -> Result<Vec<u8>, PdfError> {
    let font = Font::new(FONT.to_vec().into(), 0).ok_or(PdfError::Font)?;
    let mut doc = Document::new();
    let settings = PageSettings::from_wh(W, H).ok_or_else(|| PdfError::Pdf("page size".into()))?;
    let mut page = doc.start_page_with(settings);
    let mut s = page.surface();
    let mut text = |s: &mut krilla::surface::Surface<'_>,
                    x: f32,
                    y: f32,
                    size: f32,
                    color: (u8, u8, u8),
                    t: &str| {
        s.set_stroke(None);
        s.set_fill(fill(color));
        s.draw_text(Point::from_xy(x, y), font.clone(), size, t, false, TextDirection::Auto);
    };
    let ink = (20, 20, 20);
    let grey = (90, 90, 90);
    text(&mut s, MARGIN, 48.0, 17.0, ink, "Stenoscope — subglottic stenosis measurement");
    text(
        &mut s,
        MARGIN,
        68.0,
        10.0,
        ink,
        &format!("Procedure: {}    Operator: {}    Date: {}", c.label, c.operator, c.date),
    );
    let software = format!("Software: stenoscope {}", c.version);
    let line = match &c.patient {
        Some(p) => format!("{p}    {software}"),
        None => software,
    };
    text(&mut s, MARGIN, 82.0, 8.0, grey, &line);
    let mut y = 93.0;
    for line in wrap(&format!("Calibration: {}", c.calibration), 118) {
        text(&mut s, MARGIN, y, 8.0, grey, &line);
        y += 10.0;
    }
    // Notices.
    text(&mut s, MARGIN, y + 8.0, 10.5, (180, 20, 20), NOTICE);
    y += 21.0;
    for line in wrap(CAVEAT, 118) {
        text(&mut s, MARGIN, y, 8.0, grey, &line);
        y += 10.0;
    }
    // Images: keyframe with overlay (left), 3D model (right).
    let img_top = y + 8.0;
    let box_w = (W - 2.0 * MARGIN - 15.0) / 2.0;
    let draw_png =
        |s: &mut krilla::surface::Surface<'_>, png: &[u8], x: f32| -> Result<f32, PdfError> {
            let img = Image::from_png(png.to_vec().into(), true).map_err(PdfError::Image)?;
            let (iw, ih) = img.size();
            let h = box_w * ih as f32 / iw.max(1) as f32;
            let size =
                Size::from_wh(box_w, h).ok_or_else(|| PdfError::Image("empty image".into()))?;
            s.push_transform(&Transform::from_translate(x, img_top));
            s.draw_image(img, size);
            s.pop();
            Ok(h)
        };
    let h1 = draw_png(&mut s, &c.keyframe_png, MARGIN)?;
    let h2 = match &c.model_png {
        Ok(png) => draw_png(&mut s, png, MARGIN + box_w + 15.0)?,
        Err(why) => {
            text(&mut s, MARGIN + box_w + 15.0, img_top + 20.0, 8.0, grey, "3D view unavailable:");
            for (i, line) in wrap(why, 60).iter().enumerate() {
                text(
                    &mut s,
                    MARGIN + box_w + 15.0,
                    img_top + 32.0 + 10.0 * i as f32,
                    8.0,
                    grey,
                    line,
                );
            }
            h1
        }
    };
    let cap_y = img_top + h1.max(h2) + 12.0;
    let kf =
        c.keyframe.map_or("none".to_string(), |k| format!("frame {k} ({})", c.keyframe_source));
    let (first, second) = match (&c.measured_at, c.keyframe) {
        (Some((m, _)), Some(k)) => (
            // The keyframe's source is on the results' "Keyframe:" line.
            format!("Frame {m} (measured; keyframe {k}): lumen (cyan),"),
            "detection (yellow), darkest pixel (red), field of view (white)",
        ),
        // Here too: a fallback's source would run into the 3D caption.
        (_, k) => (
            format!(
                "Keyframe, {}: lumen (cyan), detection (yellow),",
                k.map_or("none".to_string(), |k| format!("frame {k}"))
            ),
            "darkest pixel (red), field of view (white)",
        ),
    };
    text(&mut s, MARGIN, cap_y, 7.5, grey, &first);
    text(&mut s, MARGIN, cap_y + 9.0, 7.5, grey, second);
    text(&mut s, MARGIN + box_w + 15.0, cap_y, 7.5, grey, "3D model: stenosis section (green),");
    text(
        &mut s,
        MARGIN + box_w + 15.0,
        cap_y + 9.0,
        7.5,
        grey,
        "reference section (blue), camera field of view (grey)",
    );
    let cap_y = cap_y + 12.0;
    // Area profile plot.
    let plot = Rect::from_xywh(MARGIN + 30.0, cap_y + 24.0, W - 2.0 * MARGIN - 40.0, 150.0)
        .ok_or_else(|| PdfError::Pdf("plot".into()))?;
    draw_profile(&mut s, &mut text, plot, c);
    // Results.
    let mut ry = plot.bottom() + 40.0;
    match &c.result {
        Ok((psa, psd, grade)) => {
            // The grade as the interval reads it ("II–III" across a boundary).
            let shown = c.interval.as_ref().map_or(grade.as_str(), |i| i.2.as_str());
            text(
                &mut s,
                MARGIN,
                ry,
                15.0,
                ink,
                &format!("PSA {psa:.1} %    PSD {psd:.1} %    Myer-Cotton grade {shown}"),
            );
            ry += 18.0;
            let mut notes = Vec::new();
            if let Some((a, d, _, covers)) = &c.interval {
                notes.push(format!(
                    "Interval: PSA {:.1}–{:.1} %, PSD {:.1}–{:.1} % ({covers})",
                    a[0], a[1], d[0], d[1]
                ));
            }
            if let Some((lo, med, hi, a, b)) = c.band {
                notes.push(format!(
                    "Repeatability: PSA median {med:.1} % (range {lo:.1}–{hi:.1} %) over frames {a}–{b}"
                ));
            }
            if let Some((_, rule)) = &c.measured_at {
                notes.push(format!("Measured at {rule}"));
            }
            for line in notes.iter().flat_map(|n| wrap(n, 100)) {
                text(&mut s, MARGIN, ry, 9.5, ink, &line);
                ry += 14.0;
            }
        }
        Err(why) => {
            text(&mut s, MARGIN, ry, 13.0, (180, 20, 20), "Not measurable at this frame");
            ry += 16.0;
            text(&mut s, MARGIN, ry, 9.5, ink, why);
            ry += 14.0;
        }
    }
    // The depth model, and on a line of its own how its light was found.
    let (model, light) = c.depth_model.split_once("; ").unwrap_or((&c.depth_model, ""));
    text(&mut s, MARGIN, ry, 9.5, ink, &format!("Keyframe: {kf}    Depth: {model}"));
    ry += 14.0;
    if !light.is_empty() {
        // A light fitted outside its plausible range says so, and runs long.
        for line in wrap(&format!("Light: {light}"), 100) {
            text(&mut s, MARGIN, ry, 9.5, ink, &line);
            ry += 14.0;
        }
    }
    text(&mut s, MARGIN, ry, 9.5, ink, &format!("Field of view: {}", c.fov));
    ry += 14.0;
    text(
        &mut s,
        MARGIN,
        ry,
        9.5,
        ink,
        "Areas are in relative units (depth is known up to scale); PSA and PSD are ratios.",
    );
    text(
        &mut s,
        MARGIN,
        H - 30.0,
        7.5,
        grey,
        &format!("{NOTICE}  Generated by stenoscope {}.", c.version),
    );
    s.finish();
    page.finish();
    doc.finish().map_err(|e| PdfError::Pdf(format!("{e:?}")))
}

type TextFn<'a> =
    dyn FnMut(&mut krilla::surface::Surface<'_>, f32, f32, f32, (u8, u8, u8), &str) + 'a;

fn draw_profile(
    s: &mut krilla::surface::Surface<'_>,
    text: &mut TextFn<'_>,
    r: Rect,
    c: &ReportContent,
) {
    let pts: Vec<(f64, f64, f64)> =
        c.profile.iter().filter_map(|e| e.area.map(|a| (e.depth, a, e.coverage))).collect();
    let grey = (90, 90, 90);
    text(
        s,
        r.left() - 30.0,
        r.top() - 10.0,
        9.0,
        (20, 20, 20),
        "Area profile A(z): cross-sections perpendicular to the camera (grey bars: angular coverage)",
    );
    let (Some(z0), Some(z_end)) =
        (c.profile.first().map(|e| e.depth), c.profile.last().map(|e| e.depth))
    else {
        return;
    };
    // Show the camera-to-stenosis part and a little beyond, where the measurement lives.
    let z1 = c.stenosis_depth.map_or(z_end, |d| (z0 + 1.6 * (d - z0)).min(z_end));
    let pts: Vec<(f64, f64, f64)> = pts.into_iter().filter(|p| p.0 <= z1).collect();
    let amax = pts.iter().map(|p| p.1).fold(0.0, f64::max).max(1e-12);
    let x = |z: f64| r.left() + ((z - z0) / (z1 - z0).max(1e-12)) as f32 * r.width();
    let y = |a: f64| r.bottom() - (a / amax) as f32 * r.height();
    // Axes.
    let mut pb = PathBuilder::new();
    pb.move_to(r.left(), r.top());
    pb.line_to(r.left(), r.bottom());
    pb.line_to(r.right(), r.bottom());
    if let Some(p) = pb.finish() {
        s.set_fill(None);
        s.set_stroke(stroke((60, 60, 60), 0.8));
        s.draw_path(&p);
    }
    // Coverage bars along the bottom.
    for e in c.profile.iter().filter(|e| e.depth <= z1) {
        let h = (e.coverage as f32) * 12.0;
        if let Some(rect) = Rect::from_xywh(x(e.depth) - 0.6, r.bottom() - h, 1.2, h.max(0.01)) {
            let mut pb = PathBuilder::new();
            pb.push_rect(rect);
            if let Some(p) = pb.finish() {
                s.set_stroke(None);
                s.set_fill(fill((200, 200, 200)));
                s.draw_path(&p);
            }
        }
    }
    // The profile.
    let mut pb = PathBuilder::new();
    for (i, (z, a, _)) in pts.iter().enumerate() {
        if i == 0 {
            pb.move_to(x(*z), y(*a));
        } else {
            pb.line_to(x(*z), y(*a));
        }
    }
    if let Some(p) = pb.finish() {
        s.set_fill(None);
        s.set_stroke(stroke((30, 30, 30), 1.2));
        s.draw_path(&p);
    }
    // Where the two lines lie close (no narrowing: the same section) the
    // second label goes below the first.
    let close = match (c.stenosis_depth, c.reference_depth) {
        (Some(a), Some(b)) => (x(a) - x(b)).abs() < 45.0,
        _ => false,
    };
    for (depth, color, name, below) in [
        (c.stenosis_depth, (40, 180, 80), "stenosis", false),
        (c.reference_depth, (50, 110, 230), "reference", close),
    ] {
        let Some(d) = depth else { continue };
        let mut pb = PathBuilder::new();
        pb.move_to(x(d), r.top());
        pb.line_to(x(d), r.bottom());
        if let Some(p) = pb.finish() {
            s.set_fill(None);
            s.set_stroke(stroke(color, 1.5));
            s.draw_path(&p);
        }
        text(s, x(d) + 3.0, r.top() + if below { 20.0 } else { 10.0 }, 8.0, color, name);
    }
    text(s, r.left(), r.bottom() + 12.0, 8.0, grey, &format!("{z0:.2}"));
    text(s, r.right() - 20.0, r.bottom() + 12.0, 8.0, grey, &format!("{z1:.2}"));
    text(
        s,
        r.left() + r.width() / 2.0 - 90.0,
        r.bottom() + 12.0,
        8.0,
        grey,
        "depth along the camera axis (relative)",
    );
    text(s, r.left() - 30.0, r.top() + 4.0, 8.0, grey, &format!("{amax:.2}"));
}

/// Today's date (UTC) as YYYY-MM-DD.
pub fn today() -> String {
    let days = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() / 86_400) as i64;
    let (y, m, d) = civil_from_days(days);
    format!("{y:04}-{m:02}-{d:02}")
}

/// The proleptic Gregorian (year, month, day) of `days` since 1970-01-01
/// (Howard Hinnant's civil-from-days).
pub fn civil_from_days(days: i64) -> (i64, i64, i64) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_at_spaces() {
        let l = wrap("aaa bbb ccc ddd", 7);
        assert_eq!(l, vec!["aaa bbb", "ccc ddd"]);
    }

    #[test]
    fn date_is_iso() {
        let d = today();
        assert_eq!(d.len(), 10);
        assert!(d.starts_with("20") && d.as_bytes()[4] == b'-' && d.as_bytes()[7] == b'-');
    }
}
