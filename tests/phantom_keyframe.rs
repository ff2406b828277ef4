//! End-to-end step 1 on rendered phantoms: the keyframe must fall inside the
//! ground-truth interval, and the ground truth must agree with itself.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

mod common;

use stenoscope::io::npy;
use stenoscope::io::{self, calib};
use stenoscope::pipeline::fov::FovSpec;
use stenoscope::workflow::keyframe;

fn keyframe_of(dir: &std::path::Path) -> Option<usize> {
    common::keyframe_pass(&dir.join("video.mp4"), FovSpec::Auto).keyframe
}

#[test]
fn keyframe_falls_inside_the_ground_truth_interval_for_every_case() {
    let mut report = Vec::new();
    for (name, params) in common::cases() {
        let dir = common::phantom(name, &params);
        let gt = common::gt(&dir);
        let (a, b) = common::interval(&gt);
        let kf = keyframe_of(&dir);
        report.push(format!("{name}: keyframe {kf:?} in [{a}, {b}]"));
        let k = kf.unwrap_or_else(|| panic!("{name}: no keyframe; {report:?}"));
        assert!(a <= k && k <= b, "{name}: keyframe {k} outside [{a}, {b}]; {report:?}");
    }
    eprintln!("{}", report.join("\n"));
}

#[test]
fn frame_folder_and_mp4_agree_on_the_keyframe() {
    let (name, params) = common::cases().remove(0);
    let dir = common::phantom(name, &params);
    let r = common::keyframe_pass(&dir.join("frames"), FovSpec::Auto);
    let (a, b) = common::interval(&common::gt(&dir));
    let k = r.keyframe.unwrap();
    assert!(a <= k && k <= b);
    // Lossy H.264 may shift the loss of track by a frame or two, no more.
    let k_mp4 = keyframe_of(&dir).unwrap();
    assert!(k.abs_diff(k_mp4) <= 2, "PNG keyframe {k}, MP4 keyframe {k_mp4}");
}

#[test]
fn fov_border_phantom_gets_its_circle_detected() {
    let (name, params) = common::cases().into_iter().find(|c| c.0 == "fov_border").unwrap();
    let dir = common::phantom(name, &params);
    let cal = calib::load(&dir.join("calib.json")).unwrap();
    let [cx, cy, r] = cal.fov_circle.unwrap();
    let mut src = io::open(&dir.join("video.mp4")).unwrap();
    let fov = keyframe::field_of_view(src.as_mut(), &stenoscope::pipeline::fov::FovSpec::Auto, 0)
        .unwrap();
    let truth = stenoscope::pipeline::fov::FovMask::circle(160, 128, cx, cy, r).unwrap();
    assert_eq!(fov.kind, stenoscope::pipeline::fov::FovKind::Circle);
    assert!(fov.iou(&truth) > 0.95, "IoU {}", fov.iou(&truth));
}

/// Camera centre in the world from a row-major camera_from_world matrix: c = −Rᵀ t.
fn centre(m: &serde_json::Value) -> [f64; 3] {
    let g = |i: usize, j: usize| m[i][j].as_f64().unwrap();
    let mut c = [0.0; 3];
    for (k, ck) in c.iter_mut().enumerate() {
        *ck = -(0..3).map(|i| g(i, k) * g(i, 3)).sum::<f64>();
    }
    c
}

#[test]
fn interval_matches_the_camera_path() {
    for (name, params) in common::cases() {
        let dir = common::phantom(name, &params);
        let gt = common::gt(&dir);
        let (a, b) = common::interval(&gt);
        let geo = &gt["geometry_mm"];
        let cords = geo["cords_z"].as_f64().unwrap();
        let limit =
            geo["stenosis_z"].as_f64().unwrap() - 3.0 * geo["length_scale"].as_f64().unwrap();
        let poses = gt["camera_from_world"].as_array().unwrap();
        assert_eq!(poses.len(), params.frames);
        for (i, m) in poses.iter().enumerate() {
            let z = centre(m)[2];
            let inside = z >= cords + 2.5 && z <= limit;
            assert_eq!(
                inside,
                (a..=b).contains(&i),
                "{name}: frame {i} at z {z:.2} mm, interval [{a}, {b}]"
            );
        }
        // The path: about 10 mm before the cords to a few mm before the narrowing.
        let z0 = centre(&poses[0])[2];
        let z1 = centre(&poses[poses.len() - 1])[2];
        assert!((z0 - (cords - 10.0)).abs() < 1.0, "{name}: start {z0}");
        assert!(z1 < geo["narrowing_begin_z"].as_f64().unwrap() - 1.0, "{name}: end {z1}");
    }
}

/// Polygon area of points around their centroid, in 10° sectors (mean radius per sector).
fn ring_area(pts: &[[f64; 2]]) -> f64 {
    let n = pts.len() as f64;
    let (mx, my) =
        (pts.iter().map(|p| p[0]).sum::<f64>() / n, pts.iter().map(|p| p[1]).sum::<f64>() / n);
    let bins = 36;
    let mut sum = vec![0.0; bins];
    let mut cnt = vec![0usize; bins];
    for p in pts {
        let a = (p[1] - my).atan2(p[0] - mx);
        let k = (((a + std::f64::consts::PI) / std::f64::consts::TAU * bins as f64) as usize)
            .min(bins - 1);
        sum[k] += (p[0] - mx).hypot(p[1] - my);
        cnt[k] += 1;
    }
    assert!(cnt.iter().all(|&c| c > 0), "ring not fully visible: {cnt:?}");
    let r: Vec<f64> = sum.iter().zip(&cnt).map(|(s, &c)| s / c as f64).collect();
    let da = std::f64::consts::TAU / bins as f64;
    (0..bins).map(|k| 0.5 * r[k] * r[(k + 1) % bins] * da.sin()).sum()
}

#[test]
fn analytic_areas_match_areas_measured_from_rendered_depth() {
    for name in ["pinhole", "fisheye", "eccentric", "mild"] {
        let (_, params) = common::cases().into_iter().find(|c| c.0 == name).unwrap();
        let dir = common::phantom(name, &params);
        let gt = common::gt(&dir);
        let cal = calib::load(&dir.join("calib.json")).unwrap();
        let frame = gt["depth_frames"][0].as_u64().unwrap() as usize;
        let (w, h, depth) = npy::read_f32(&dir.join(format!("depth/{frame:06}.npy"))).unwrap();
        assert_eq!((w, h), (160, 128));
        assert!(
            depth.iter().any(|d| d.is_infinite()),
            "far trachea is open: some rays hit nothing"
        );
        let m = &gt["camera_from_world"][frame];
        let g = |i: usize, j: usize| m[i][j].as_f64().unwrap();
        let c = centre(m);
        let mut world = vec![None; w * h];
        for v in 0..h {
            for u in 0..w {
                let d = f64::from(depth[v * w + u]);
                if !d.is_finite() {
                    continue;
                }
                let p = cal.camera.backproject_z([u as f64, v as f64], d).unwrap();
                // world = Rᵀ p + c
                let q: Vec<f64> =
                    (0..3).map(|k| (0..3).map(|i| g(i, k) * p[i]).sum::<f64>() + c[k]).collect();
                world[v * w + u] = Some([q[0], q[1], q[2]]);
            }
        }
        // Where the surface crosses the plane z = const between neighbouring pixels
        // (marching squares on the rendered depth), interpolated linearly.
        let slab = |z: f64| -> Vec<[f64; 2]> {
            let mut pts = Vec::new();
            for v in 0..h {
                for u in 0..w {
                    let Some(p) = world[v * w + u] else { continue };
                    for (du, dv) in [(1, 0), (0, 1)] {
                        let (nu, nv) = (u + du, v + dv);
                        if nu >= w || nv >= h {
                            continue;
                        }
                        let Some(q) = world[nv * w + nu] else { continue };
                        // Skip depth discontinuities (occlusion edges), keep the wall.
                        if (p[2] - z) * (q[2] - z) <= 0.0
                            && (p[2] - q[2]).abs() < 1.5
                            && p[2] != q[2]
                        {
                            let t = (z - p[2]) / (q[2] - p[2]);
                            pts.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
                        }
                    }
                }
            }
            pts
        };
        let geo = &gt["geometry_mm"];
        let airway = stenoscope::synth::airway::Airway::new(params.stenosis, params.seed);
        // The reference: the subglottis, fully in view 4 mm before the narrowing.
        let z_ref = geo["narrowing_begin_z"].as_f64().unwrap() - 4.0;
        let a_ref = ring_area(&slab(z_ref));
        let want_ref = airway.section(z_ref, 1.0).area();
        assert!(
            (a_ref - want_ref).abs() / want_ref < 0.03,
            "{name}: reference {a_ref:.1} vs {want_ref:.1} mm²"
        );
        // The throat itself is a silhouette rim; measure the narrowing's visible wall
        // half a length scale before it.
        let z_s = geo["stenosis_z"].as_f64().unwrap() - 0.5 * geo["length_scale"].as_f64().unwrap();
        let a_s = ring_area(&slab(z_s));
        let want_s = airway.section(z_s, 1.0).area();
        assert!(
            (a_s - want_s).abs() / want_s < 0.05,
            "{name}: narrowing {a_s:.1} vs {want_s:.1} mm² at z {z_s:.2}"
        );
        let want_ref = gt["reference_area_mm2"].as_f64().unwrap();
        let want_sten = gt["stenosis_area_mm2"].as_f64().unwrap();
        assert!((airway.reference_area() - want_ref).abs() < 1e-9);
        assert!((airway.stenosis_area().unwrap() - want_sten).abs() < 1e-9);
        eprintln!(
            "{name}: reference {a_ref:.1}/{:.1}, narrowing {a_s:.1}/{want_s:.1} mm²",
            airway.section(z_ref, 1.0).area()
        );
        let psa = gt["psa"].as_f64().unwrap();
        assert!((psa - (1.0 - want_sten / want_ref) * 100.0).abs() < 1e-9);
        let psd = gt["psd"].as_f64().unwrap();
        assert!((psd - (1.0 - (want_sten / want_ref).sqrt()) * 100.0).abs() < 1e-9);
    }
}

#[test]
fn depth_is_written_for_at_least_three_frames_inside_the_interval() {
    let (name, params) = common::cases().remove(0);
    let dir = common::phantom(name, &params);
    let gt = common::gt(&dir);
    let (a, b) = common::interval(&gt);
    let frames: Vec<usize> = gt["depth_frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert!(frames.len() >= 3);
    for f in frames {
        assert!((a..=b).contains(&f));
        let (w, h, d) = npy::read_f32(&dir.join(format!("depth/{f:06}.npy"))).unwrap();
        assert_eq!(d.len(), w * h);
        assert!(d.iter().filter(|x| x.is_finite()).all(|&x| x > 0.0 && x < 120.0));
    }
    assert_eq!(std::fs::read_dir(dir.join("frames")).unwrap().count(), params.frames);
}

#[test]
fn committed_demo_procedure_finds_its_keyframe_in_the_interval() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo");
    let gt = common::gt(&dir);
    let (a, b) = common::interval(&gt);
    let cal = calib::load(&dir.join("calib.json")).unwrap();
    let [cx, cy, r] = cal.fov_circle.unwrap();
    let res = common::keyframe_pass(&dir.join("video.mp4"), FovSpec::Circle { cx, cy, r });
    let k = res.keyframe.unwrap();
    assert!(a <= k && k <= b, "demo keyframe {k} outside [{a}, {b}]");
    assert!(gt["psa"].as_f64().unwrap() > 50.0);
}
