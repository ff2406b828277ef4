//! Offscreen renderer: a synthetic pink tube with a green and a blue ring.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

use std::f32::consts::TAU;

use std::sync::Arc;

use eframe::egui;
use stenoscope::render::callback;
use stenoscope::render::offscreen::{
    Headless, RenderError, Ring, Scene, View, render, render_view,
};

const W: u32 = 320;
const H: u32 = 240;

/// Cylinder of radius 1 along z from z=1 to z=6, as a grid of vertices, coloured pink.
fn tube() -> Scene {
    let (around, along) = (48u32, 25u32);
    let mut scene = Scene::default();
    for j in 0..along {
        let z = 1.0 + 5.0 * j as f32 / (along - 1) as f32;
        for i in 0..around {
            let t = TAU * i as f32 / around as f32;
            scene.positions.push([t.cos(), t.sin(), z]);
            scene.colors.push([232, 140, 150]);
        }
    }
    for j in 0..along - 1 {
        for i in 0..around {
            let a = j * around + i;
            let b = j * around + (i + 1) % around;
            let (c, d) = (a + around, b + around);
            scene.triangles.push([a, b, d]);
            scene.triangles.push([a, d, c]);
        }
    }
    scene
}

fn ring(z: f32, radius: f32, color: [u8; 3]) -> Ring {
    let points = (0..64)
        .map(|i| {
            let t = TAU * i as f32 / 64.0;
            [radius * t.cos(), radius * t.sin(), z]
        })
        .collect();
    Ring { points, color }
}

/// Renders; the report needs this to work headless, so no adapter is a failure
/// (.ci/run installs lavapipe, mesa-vulkan-drivers).
fn render_or_fail(scene: &Scene) -> Vec<u8> {
    match render(scene, W, H) {
        Ok(pixels) => pixels,
        Err(RenderError::NoAdapter(msg)) => {
            panic!("no graphics adapter (install mesa-vulkan-drivers for lavapipe): {msg}")
        }
        Err(e) => panic!("render failed: {e}"),
    }
}

#[test]
fn tube_with_rings_renders() {
    if let Ok(info) = stenoscope::render::offscreen::adapter_summary() {
        eprintln!("adapter: {info}");
    }
    let mut scene = tube();
    scene.rings.push(ring(5.0, 0.5, [40, 230, 60]));
    scene.rings.push(ring(2.0, 1.0, [50, 110, 255]));
    let pixels = render_or_fail(&scene);
    assert_eq!(pixels.len(), (W * H * 4) as usize);

    let img = image::RgbaImage::from_raw(W, H, pixels.clone()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("render_test.png");
    img.save(&path).unwrap();
    std::fs::copy(&path, "/tmp/render_test.png").unwrap();

    let px = |x: u32, y: u32| img.get_pixel(x, y).0;
    for (x, y) in [(0, 0), (W - 1, 0), (0, H - 1), (W - 1, H - 1)] {
        let [r, g, b, a] = px(x, y);
        assert!(
            r < 40 && g < 40 && b < 40 && a == 255,
            "corner ({x},{y}) not dark: {:?}",
            px(x, y)
        );
    }
    let total = (W * H) as usize;
    let count = |f: &dyn Fn([u8; 4]) -> bool| img.pixels().filter(|p| f(p.0)).count();
    let reddish =
        count(&|[r, g, b, _]| r > 60 && r as i32 > g as i32 + 25 && r as i32 > b as i32 + 15);
    let green =
        count(&|[r, g, b, _]| g > 150 && g as i32 > r as i32 + 80 && g as i32 > b as i32 + 80);
    let blue =
        count(&|[r, g, b, _]| b > 150 && b as i32 > r as i32 + 80 && b as i32 > g as i32 + 60);
    eprintln!("reddish {reddish}, green {green}, blue {blue} of {total}");
    assert!(reddish * 10 > total, "too few mesh-coloured pixels: {reddish} of {total}");
    assert!(green > 100, "green ring not visible: {green} pixels");
    assert!(blue > 150, "blue ring not visible: {blue} pixels");
}

#[test]
fn empty_scene_is_an_error() {
    match render(&Scene::default(), W, H) {
        Err(RenderError::EmptyScene) => {}
        other => panic!("expected EmptyScene, got {:?}", other.map(|p| p.len())),
    }
}

#[test]
fn mismatched_colours_are_an_error() {
    let mut scene = tube();
    scene.colors.pop();
    assert!(matches!(render(&scene, W, H), Err(RenderError::InvalidScene(_))));
}

#[test]
fn stenosis_plane_is_drawn_translucent() {
    let mut scene = tube();
    let disc = ring(3.5, 0.95, [40, 230, 60]);
    scene.planes.push(disc);
    let with = render_or_fail(&scene);
    scene.planes.clear();
    let without = render_or_fail(&scene);
    // Where the plane covers the wall the colour moves towards green without
    // becoming the plane's own colour: the wall shows through.
    let mut tinted = 0;
    let mut opaque = 0;
    for (a, b) in with.chunks_exact(4).zip(without.chunks_exact(4)) {
        if a != b {
            tinted += 1;
            if a[0] < 60 && a[1] > 200 {
                opaque += 1;
            }
        }
    }
    assert!(tinted > 500, "the plane changed {tinted} pixels");
    assert!(opaque * 10 < tinted, "{opaque} of {tinted} pixels are the plane's opaque colour");
}

/// Counts pixels of a green ring colour and of a blue ring colour in RGBA8 pixels.
fn ring_pixels(pixels: &[u8]) -> (usize, usize) {
    let (mut green, mut blue) = (0, 0);
    for p in pixels.chunks_exact(4) {
        let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
        if g > 150 && g > r + 80 && g > b + 80 {
            green += 1;
        }
        if b > 150 && b > r + 80 && b > g + 60 {
            blue += 1;
        }
    }
    (green, blue)
}

fn is_background(p: &[u8]) -> bool {
    p[0] < 40 && p[1] < 40 && p[2] < 40 && p[3] == 255
}

fn headless_or_fail() -> Headless {
    match Headless::new() {
        Ok(h) => h,
        Err(e) => panic!("no headless context (install mesa-vulkan-drivers for lavapipe): {e}"),
    }
}

/// One context (device + renderer built once) renders two scenes from two views each, the
/// second view without uploading the scene again, and every picture equals the one a fresh
/// context makes for the same scene and view: nothing depends on what was drawn before.
#[test]
fn one_renderer_serves_two_views_and_two_scenes() {
    let mut rings_scene = tube();
    rings_scene.rings.push(ring(5.0, 0.5, [40, 230, 60]));
    rings_scene.rings.push(ring(2.0, 1.0, [50, 110, 255]));
    let mut blue_only = tube();
    blue_only.rings.push(ring(3.0, 0.9, [50, 110, 255]));
    let views =
        [View::default(), View { yaw_deg: -30.0, pitch_deg: 20.0, zoom: 0.8, pan: [0.05, 0.0] }];

    let mut shared = headless_or_fail();
    let mut reused = Vec::new();
    for scene in [&rings_scene, &blue_only] {
        shared.set_scene(scene).unwrap();
        for view in &views {
            reused.push(shared.render_uploaded(W, H, view).unwrap());
        }
    }
    let mut k = 0;
    for scene in [&rings_scene, &blue_only] {
        for view in &views {
            let fresh = headless_or_fail().render(scene, W, H, view).unwrap();
            assert!(fresh == reused[k], "picture {k} differs between a reused and a fresh context");
            k += 1;
        }
    }
    // The process-wide context behind `render_view` agrees too.
    assert!(render_view(&blue_only, W, H, &views[1]).unwrap() == reused[3]);

    assert!(reused[0] != reused[1], "the two views gave the same picture");
    let (green, blue) = ring_pixels(&reused[0]);
    assert!(green > 100 && blue > 150, "scene 1: green {green}, blue {blue} ring pixels");
    let (green, blue) = ring_pixels(&reused[3]);
    assert!(green == 0 && blue > 100, "scene 2, view 2: green {green}, blue {blue} ring pixels");
    for pixels in &reused {
        let corners = [0, W - 1, W * (H - 1), W * H - 1].map(|i| i as usize * 4);
        assert!(corners.iter().all(|&i| is_background(&pixels[i..i + 4])), "corner not background");
    }
}

/// A window of one 3D view, drawn through the paint callback on the harness's device.
struct ViewApp {
    scene: Arc<Scene>,
    scene_id: u64,
    view: View,
}

impl eframe::App for ViewApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let rect = egui::Rect::from_min_size(egui::pos2(40.0, 30.0), egui::vec2(240.0, 180.0));
        let cb = callback::paint_callback(rect, self.scene.clone(), self.scene_id, self.view);
        ui.painter().add(cb);
    }
}

/// The callback path draws the same picture inside its rect of the egui window, on egui's own
/// device and format (Rgba8Unorm in kittest), and nothing outside it.
#[test]
fn paint_callback_draws_the_scene_in_its_rect() {
    let mut scene = tube();
    scene.rings.push(ring(5.0, 0.5, [40, 230, 60]));
    scene.rings.push(ring(2.0, 1.0, [50, 110, 255]));
    let scene = Arc::new(scene);
    let mut harness = egui_kittest::Harness::builder()
        .with_size([320.0, 240.0])
        .with_pixels_per_point(1.0)
        .with_render_cursor(false)
        .wgpu()
        .build_eframe(|cc| {
            callback::register(cc.wgpu_render_state.as_ref().unwrap());
            ViewApp { scene: scene.clone(), scene_id: 1, view: View::default() }
        });
    harness.run();
    let first = harness.render().unwrap();
    let inside = |img: &image::RgbaImage| {
        let mut px = Vec::new();
        for y in 30..210 {
            for x in 40..280 {
                px.extend_from_slice(&img.get_pixel(x, y).0);
            }
        }
        px
    };
    let (green, blue) = ring_pixels(&inside(&first));
    assert!(green > 50 && blue > 80, "callback picture: green {green}, blue {blue} ring pixels");
    let (green_all, blue_all) = ring_pixels(first.as_raw());
    assert_eq!((green_all, blue_all), (green, blue), "ring colour outside the callback rect");
    // The same scene and view as the offscreen path at the rect's size.
    let offscreen = render(&scene, 240, 180).unwrap();
    assert!(inside(&first) == offscreen, "the callback picture differs from the offscreen one");

    // A drag: a new view, same scene id; the picture changes and the rings stay visible.
    harness.state_mut().view = View { yaw_deg: -20.0, ..View::default() };
    harness.run();
    let dragged = harness.render().unwrap();
    assert!(inside(&dragged) != inside(&first), "the new view drew the same picture");
    let (green, blue) = ring_pixels(&inside(&dragged));
    assert!(green > 50 && blue > 80, "dragged picture: green {green}, blue {blue} ring pixels");
}
