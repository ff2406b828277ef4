//! Offscreen renderer: a synthetic pink tube with a green and a blue ring.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

use std::f32::consts::TAU;

use stenoscope::render::offscreen::{RenderError, Ring, Scene, render};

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
        Err(RenderError::NoAdapter(msg)) => panic!("no graphics adapter (install mesa-vulkan-drivers for lavapipe): {msg}"),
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
    assert!(
        reddish * 10 > total,
        "too few mesh-coloured pixels: {reddish} of {total}"
    );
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
    assert!(matches!(
        render(&scene, W, H),
        Err(RenderError::InvalidScene(_))
    ));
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
