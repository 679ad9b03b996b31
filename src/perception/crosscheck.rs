//! Cross-checks against the reference implementations in Python: tract vs onnxruntime
//! (1e-4) on every fixture model, and the contour analytics vs OpenCV's findContours
//! pipeline (1 px) on synthetic cable images. With `CI` set a missing python3 or module
//! fails the test; otherwise the test prints a notice and skips.

use std::path::{Path, PathBuf};
use std::process::Command;

use image::{Rgb, RgbImage};
use imageproc::drawing::draw_filled_circle_mut;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::config::ContourConfig;
use super::contour;
use super::fixture_tests::fixtures;
use super::inference::{Inference, InputSpec, Tensor, TractModel};
use super::{hulk, loki};

/// `Some(())` if python3 can import `modules`; panics under CI, skips (None) otherwise.
pub(crate) fn python_with(modules: &str) -> Option<()> {
    let ok = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(());
    }
    let msg =
        format!("python3 with `{modules}` is not available (pip install -r .ci/requirements.txt)");
    assert!(std::env::var_os("CI").is_none(), "{msg}");
    eprintln!("SKIPPED: {msg}");
    None
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("untangle-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_f32(path: &Path, data: &[f32]) {
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

fn read_f32(path: &Path) -> Vec<f32> {
    std::fs::read(path)
        .unwrap()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Runs fixture `file` in tract and in onnxruntime on the same seeded inputs.
fn compare_with_ort(file: &str, spec: &InputSpec, shapes: &[Vec<usize>], seed: u64) {
    compare_path_with_ort(&fixtures().join(file), spec, shapes, seed);
}

/// Runs the model at `path` in tract and in onnxruntime on the same seeded inputs (also
/// used on the shipped models, src/dataset/model_tests.rs).
pub(crate) fn compare_path_with_ort(
    path: &Path,
    spec: &InputSpec,
    shapes: &[Vec<usize>],
    seed: u64,
) {
    let file = path.file_name().unwrap().to_string_lossy().to_string();
    let path = path.to_path_buf();
    let mut m = TractModel::load(&path, spec).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inputs: Vec<Tensor> = shapes
        .iter()
        .map(|s| {
            let n = s.iter().product();
            Tensor::new(s.clone(), (0..n).map(|_| rng.random::<f32>()).collect()).unwrap()
        })
        .collect();
    let ours = m.run(&inputs).unwrap();
    let dir = scratch(&format!("ort-{file}"));
    let mut args = vec![
        fixtures().join("ort_run.py").display().to_string(),
        path.display().to_string(),
        dir.display().to_string(),
    ];
    for (i, t) in inputs.iter().enumerate() {
        let f = dir.join(format!("in{i}.f32"));
        write_f32(&f, &t.data);
        let dims: Vec<String> = t.shape.iter().map(|d| d.to_string()).collect();
        args.push(format!("{}:{}", f.display(), dims.join("x")));
    }
    let out = Command::new("python3").args(&args).output().unwrap();
    assert!(
        out.status.success(),
        "ort_run.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (i, t) in ours.iter().enumerate() {
        let theirs = read_f32(&dir.join(format!("out{i}.f32")));
        assert_eq!(theirs.len(), t.data.len(), "{file} output {i} size");
        // 1e-4 absolute, relative for values above 1: both engines sum in f32 in
        // different orders, so a logit of ~50 (a mean over 300k pixels) differs in
        // its 6th significant digit.
        let worst = t
            .data
            .iter()
            .zip(&theirs)
            .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
            .fold(0.0f32, f32::max);
        assert!(
            worst <= 1e-4,
            "{file} output {i}: max |tract − ort| / max(1, |ort|) = {worst}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn tract_agrees_with_onnxruntime_on_every_fixture() {
    if python_with("numpy, onnxruntime").is_none() {
        return;
    }
    let frame = vec![1, 3, 480, 640];
    compare_with_ort(
        "hulk.onnx",
        &hulk::input_spec(),
        std::slice::from_ref(&frame),
        1,
    );
    compare_with_ort(
        "hulk_s2.onnx",
        &hulk::input_spec(),
        std::slice::from_ref(&frame),
        2,
    );
    compare_with_ort("loki.onnx", &loki::input_spec(), &[vec![4, 3, 200, 200]], 3);
    compare_with_ort(
        "loki_doubled.onnx",
        &loki::input_spec(),
        &[vec![2, 3, 200, 200]],
        4,
    );
    compare_with_ort(
        "spiderman.onnx",
        &super::PairwiseModel::input_spec(),
        &[vec![1, 6, 480, 640]],
        5,
    );
    compare_with_ort(
        "spiderman_embed.onnx",
        &super::EmbeddingModel::embed_spec(),
        std::slice::from_ref(&frame),
        6,
    );
    compare_with_ort(
        "spiderman_compare.onnx",
        &super::EmbeddingModel::compare_spec(4),
        &[vec![1, 8]],
        7,
    );
}

/// A synthetic scene: a 13 px wide cable along a random smooth closed-ish curve with
/// self-crossings, shaded, on a noisy table, plus specks below the area filter.
pub(super) fn synthetic_scene(seed: u64) -> RgbImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut img = RgbImage::from_fn(640, 480, |_, _| {
        let n = rng.random_range(0..40u8);
        Rgb([20 + n, 25 + n, 30 + n])
    });
    let (cx, cy) = (
        rng.random_range(220.0..420.0),
        rng.random_range(160.0..320.0),
    );
    let a: Vec<f64> = (0..6).map(|_| rng.random_range(-1.0..1.0)).collect();
    let radius = rng.random_range(4..8);
    let steps = 600;
    for i in 0..steps {
        let t = std::f64::consts::TAU * 1.3 * f64::from(i) / f64::from(steps);
        let x =
            cx + 150.0 * (t.cos() * a[0] + (2.0 * t).sin() * a[1] + (3.0 * t).cos() * a[2] * 0.5);
        let y =
            cy + 110.0 * (t.sin() * a[3] + (2.0 * t).cos() * a[4] + (3.0 * t).sin() * a[5] * 0.5);
        let shade = 200 + (i % 50) as u8;
        draw_filled_circle_mut(
            &mut img,
            (x as i32, y as i32),
            radius,
            Rgb([shade, shade, shade - 30]),
        );
    }
    for _ in 0..5 {
        let (x, y) = (rng.random_range(5..635), rng.random_range(5..475));
        draw_filled_circle_mut(&mut img, (x, y), 2, Rgb([240, 240, 240]));
    }
    img
}

/// A frame from the HIL renderer (hil/src/render): an open overhand-like curve with
/// tails, yawed and shifted per seed, under a randomised look.
fn rendered_scene(seed: u64) -> RgbImage {
    use nalgebra::Point3;
    use untangle_hil::camera::Camera;
    use untangle_hil::render::{Look, Renderer, Scene};
    let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
    let r = 0.0025;
    let (yaw, ox, oy): (f64, f64, f64) = (
        rng.random_range(0.0..std::f64::consts::TAU),
        rng.random_range(-0.03..0.03),
        rng.random_range(-0.02..0.02),
    );
    let s = rng.random_range(0.006..0.009);
    let (t0, t1) = (std::f64::consts::PI + 0.3, 3.0 * std::f64::consts::PI - 0.3);
    let cable: Vec<Point3<f64>> = (0..160)
        .map(|i| {
            let t = t0 + (t1 - t0) * f64::from(i) / 159.0;
            let x = s * (t.sin() + 2.0 * (2.0 * t).sin());
            let y = s * (t.cos() - 2.0 * (2.0 * t).cos());
            let z = r + s * 0.4 * (1.0 - (3.0 * t).sin());
            let (sy, cy) = yaw.sin_cos();
            Point3::new(cy * x - sy * y + ox, sy * x + cy * y + oy, z)
        })
        .collect();
    let look = Look::sample(&mut rng);
    let mut renderer = Renderer::new(Camera::overhead(640, 480)).unwrap();
    let scene = Scene {
        cable: &cable,
        cable_radius: r,
        jaws: &[],
    };
    renderer.render(&scene, &look).unwrap()
}

#[test]
fn default_threshold_is_the_renderers_segmentation_contract() {
    assert_eq!(
        ContourConfig::default().threshold,
        untangle_hil::render::CABLE_GRAY_THRESHOLD
    );
}

#[test]
fn contour_analytics_agree_with_opencv_within_one_pixel() {
    if python_with("numpy, cv2").is_none() {
        return;
    }
    let dir = scratch("contours");
    let cfg = ContourConfig::default();
    let mut paths = Vec::new();
    let mut ours = Vec::new();
    for seed in 0..12u64 {
        // Synthetic scenes, then frames from the HIL renderer.
        let img = if seed < 6 {
            synthetic_scene(seed)
        } else {
            rendered_scene(seed)
        };
        let p = dir.join(format!("scene{seed}.png"));
        img.save(&p).unwrap();
        paths.push(p.display().to_string());
        ours.push(contour::analyse(&img, &cfg).unwrap());
    }
    let request = serde_json::json!({
        "threshold": cfg.threshold,
        "bright_cable": true,
        "min_area": cfg.min_area,
        "w_l": [cfg.w_l.x, cfg.w_l.y],
        "w_r": [cfg.w_r.x, cfg.w_r.y],
        "images": paths,
    });
    let req_path = dir.join("request.json");
    std::fs::write(&req_path, request.to_string()).unwrap();
    let out = Command::new("python3")
        .arg(fixtures().join("contour_ref.py"))
        .arg(&req_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "contour_ref.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let theirs: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(theirs.len(), ours.len());
    for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        let pt = |k: &str| super::Px::new(b[k][0].as_f64().unwrap(), b[k][1].as_f64().unwrap());
        for (name, p) in [
            ("center", a.center),
            ("far_left", a.far_left),
            ("far_right", a.far_right),
        ] {
            let d = (p - pt(name)).norm();
            assert!(
                d <= 1.0,
                "scene {i} {name}: ours {p:?}, OpenCV {:?}",
                pt(name)
            );
        }
        let area = b["area"].as_f64().unwrap();
        assert!(
            (a.area - area).abs() <= 1e-6 * area.max(1.0),
            "scene {i} area {} vs {area}",
            a.area
        );
        assert_eq!(
            a.points as u64,
            b["points"].as_u64().unwrap(),
            "scene {i} point count"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
