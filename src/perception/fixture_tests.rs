//! The decode math end to end on tract, with the fixture models of
//! tests/fixtures/make_fixtures.py whose outputs are known exactly.

use std::path::PathBuf;

use image::{Rgb, RgbImage};

use super::inference::{ErrorKind, InferenceError};
use super::*;

pub(super) fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

pub(super) fn fixture_config() -> ModelConfig {
    ModelConfig::default().with_dir(&fixtures())
}

/// Adds a Gaussian blob (σ = 3 px, peak 255 per channel in `rgb`) centred on an integer
/// pixel, so its weights are symmetric and the soft-argmax is exactly the centre.
fn blob(img: &mut RgbImage, cx: i64, cy: i64, rgb: [bool; 3]) {
    for dy in -12..=12i64 {
        for dx in -12..=12i64 {
            let v = (255.0 * (-((dx * dx + dy * dy) as f64) / 18.0).exp()).round() as u8;
            let (x, y) = ((cx + dx) as u32, (cy + dy) as u32);
            let p = img.get_pixel_mut(x, y);
            for (c, on) in p.0.iter_mut().zip(rgb) {
                if on {
                    *c = (*c).max(v);
                }
            }
        }
    }
}

fn hulk_scene() -> RgbImage {
    let mut img = RgbImage::new(640, 480);
    blob(&mut img, 100, 50, [true, false, false]); // left: red
    blob(&mut img, 520, 400, [false, true, false]); // right: green
    blob(&mut img, 300, 260, [false, false, true]); // pull: blue
    // hold: white, 85 px from the pull (pull and hold are decoded as a pair 20-110 px
    // apart, as the labels' Node Deletions are: perception/hulk/pull_hold.rs).
    blob(&mut img, 360, 200, [true, true, true]);
    img
}

#[test]
fn hulk_fixture_peaks_decode_to_the_known_pixels() {
    let mut p = LearnedPerception::load(&fixture_config()).unwrap();
    let k = p.keypoints(&hulk_scene()).unwrap();
    let want = [
        (100.0, 50.0),
        (520.0, 400.0),
        (300.0, 260.0),
        (360.0, 200.0),
    ];
    for (got, (x, y)) in k.as_array().iter().zip(want) {
        assert!(
            (got.point - Px::new(x, y)).norm() < 1e-3,
            "{got:?} vs ({x}, {y})"
        );
        assert!(got.confidence > 0.99, "{got:?}");
    }
}

#[test]
fn hulk_stride_two_output_maps_back_to_image_pixels() {
    let cfg = ModelConfig {
        hulk: "hulk_s2.onnx".into(),
        ..fixture_config()
    };
    let mut p = LearnedPerception::load(&cfg).unwrap();
    let k = p.keypoints(&hulk_scene()).unwrap();
    // A 2×2 average pool of a blob centred on pixel 100 is symmetric about the cell
    // boundary 99.5/100.5 only approximately: within a quarter pixel.
    let want = [
        (100.0, 50.0),
        (520.0, 400.0),
        (300.0, 260.0),
        (360.0, 200.0),
    ];
    for (got, (x, y)) in k.as_array().iter().zip(want) {
        assert!(
            (got.point - Px::new(x, y)).norm() < 0.75,
            "{got:?} vs ({x}, {y})"
        );
    }
}

#[test]
fn nan_output_is_an_error_naming_the_model() {
    let cfg = ModelConfig {
        hulk: "hulk_nan.onnx".into(),
        ..fixture_config()
    };
    let Err(err) = LearnedPerception::load(&cfg) else {
        panic!("a NaN-producing model must not load");
    };
    let PerceptionError::Inference(e) = &err else {
        panic!("{err}")
    };
    assert_eq!(e.kind(), ErrorKind::NonFinite);
    assert!(err.to_string().contains("hulk_nan.onnx"), "{err}");
}

#[test]
fn missing_corrupt_and_wrong_shape_models_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("untangle-perc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("hulk.onnx"), b"definitely not protobuf \xff\xfe").unwrap();
    let cfg = ModelConfig::default().with_dir(&dir);
    let err = LearnedPerception::load(&cfg).err().unwrap();
    assert!(
        matches!(&err, PerceptionError::Inference(e) if e.kind() == ErrorKind::Corrupt),
        "{err}"
    );
    assert!(err.to_string().contains("hulk.onnx"));

    let missing = ModelConfig::default().with_dir(&dir.join("nowhere"));
    let err = LearnedPerception::load(&missing).err().unwrap();
    assert!(matches!(&err, PerceptionError::Inference(e) if e.kind() == ErrorKind::Missing));

    // LOKI's file given as HULK: its declared input [N,3,200,200] is not [1,3,480,640].
    let swapped = ModelConfig {
        hulk: "loki.onnx".into(),
        ..fixture_config()
    };
    let err = LearnedPerception::load(&swapped).err().unwrap();
    let msg = err.to_string();
    assert!(
        msg.contains("loki.onnx") && msg.contains("[1,3,480,640]") && msg.contains("200"),
        "{msg}"
    );

    // SPiDERMan's embedder given as LOKI's compare head: wrong input shape.
    let e = TractModel::load(
        &fixtures().join("spiderman_embed.onnx"),
        &EmbeddingModel::compare_spec(4),
    )
    .unwrap_err();
    assert!(matches!(e, InferenceError::InputShape { .. }), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// G = 64 on the left half, 128 on the right; one red pixel per target.
fn loki_scene(reds: &[(u32, u32)]) -> RgbImage {
    let mut img = RgbImage::from_fn(640, 480, |x, _| Rgb([0, if x < 320 { 64 } else { 128 }, 0]));
    for &(x, y) in reds {
        img.get_pixel_mut(x, y).0[0] = 255;
    }
    img
}

#[test]
fn loki_fixture_recentres_onto_the_red_pixel_in_one_batch_and_at_the_border() {
    let mut p = LearnedPerception::load(&fixture_config()).unwrap();
    assert_eq!(p.loki.batch(), inference::Batch::Dynamic);
    // Interior: keypoint (200, 150), red pixel 6 px right and 3 px up: argmax (120, 90).
    // Border: keypoint (5, 5) → window centre (30, 30); red at (3, 9): argmax (10, 30).
    // Right half: keypoint (500, 300), red at (491, 306).
    let reds = [(206, 147), (3, 9), (491, 306)];
    let img = loki_scene(&reds);
    let kps = [
        Px::new(200.0, 150.0),
        Px::new(5.0, 5.0),
        Px::new(500.0, 300.0),
    ];
    let r = p.refine(&img, &kps).unwrap();
    assert_eq!(r[0].argmax, (120, 90));
    assert_eq!(r[1].argmax, (10, 30));
    assert_eq!(r[2].argmax, (70, 120));
    for (got, &(x, y)) in r.iter().zip(&reds) {
        assert!(
            (got.point - Px::new(f64::from(x), f64::from(y))).norm() < 1e-9,
            "{got:?}"
        );
    }
    // θ = 360·mean(G) wrapped: G = 64 → 90.35°, G = 128 → 180.7° → 0.7°. (Tolerance:
    // the model's f32 mean over 40 000 pixels carries ~1e-5 relative error.)
    let t64 = 360.0 * 64.0 / 255.0;
    let t128 = 360.0 * 128.0 / 255.0 - 180.0;
    assert!((r[0].theta_deg - t64).abs() < 1e-2, "{}", r[0].theta_deg);
    assert!((r[2].theta_deg - t128).abs() < 1e-2, "{}", r[2].theta_deg);
}

#[test]
fn loki_doubled_angle_output_gives_the_same_angle() {
    let mut p = LearnedPerception::load(&ModelConfig {
        loki: "loki_doubled.onnx".into(),
        ..fixture_config()
    })
    .unwrap();
    let img = loki_scene(&[(206, 147)]);
    let r = p.refine(&img, &[Px::new(200.0, 150.0)]).unwrap();
    let t = r[0].theta_deg;
    assert!((t - 360.0 * 64.0 / 255.0).abs() < 1e-2, "{t}");
}

#[test]
fn pairwise_and_embedding_spiderman_fixtures_agree_on_the_verdicts() {
    let mut pair = load_density_model(&fixture_config()).unwrap();
    let mut emb = load_density_model(&ModelConfig {
        spiderman: "absent.onnx".into(),
        ..fixture_config()
    })
    .unwrap();
    let frame = |v: u8| image_to_nchw(&RgbImage::from_pixel(640, 480, Rgb([v, v, v])));
    for m in [&mut pair, &mut emb] {
        let (dense, sparse) = (
            m.prepare(&frame(120)).unwrap(),
            m.prepare(&frame(100)).unwrap(),
        );
        assert!(spiderman::denser(m.as_mut(), &dense, &sparse).unwrap());
        assert!(!spiderman::denser(m.as_mut(), &sparse, &dense).unwrap());
        // 100·(120 − 100)/255 logits apart: softmax = sigmoid(7.84).
        let p = m.prob_denser(&dense, &sparse).unwrap();
        assert!((p - 0.999_607).abs() < 1e-5, "{p}");
    }
    let none = load_density_model(&ModelConfig {
        spiderman: "absent.onnx".into(),
        spiderman_compare: "absent_too.onnx".into(),
        ..fixture_config()
    });
    assert!(matches!(none, Err(PerceptionError::NoDensityModel { .. })));
}

#[test]
fn frames_of_the_wrong_size_and_non_images_are_refused() {
    let dir = std::env::temp_dir().join(format!("untangle-frame-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let small = dir.join("small.png");
    RgbImage::new(320, 240).save(&small).unwrap();
    let e = load_frame(&small).unwrap_err().to_string();
    assert!(e.contains("small.png") && e.contains("320×240"), "{e}");
    let text = dir.join("scene.png");
    std::fs::write(&text, "not an image").unwrap();
    assert!(
        load_frame(&text)
            .unwrap_err()
            .to_string()
            .contains("scene.png")
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The shipped models with their leading `AveragePool` lifted out (the default) agree
/// with the graph as the file has it, fed full-size or pre-pooled; a fixture without
/// such a pool is loaded as it is.
#[test]
fn lifted_input_pool_gives_the_files_outputs() {
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models");
    let scene = hulk_scene();
    let image = image_to_nchw(&scene);
    let mut crop = vec![0.0; 3 * 200 * 200];
    loki::crop_into(&scene, Px::new(300.0, 260.0), &mut crop);
    let crop = Tensor::new(vec![1, 3, 200, 200], crop).unwrap();
    for (file, spec, input) in [
        ("hulk.onnx", hulk::input_spec(), &image),
        ("loki.onnx", loki::input_spec(), &crop),
        ("spiderman_embed.onnx", EmbeddingModel::embed_spec(), &image),
    ] {
        let path = models.join(file);
        let mut lifted = TractModel::load(&path, &spec).unwrap();
        let mut plain = TractModel::load_with(&path, &spec, false).unwrap();
        // HULK (2026-12-15) and the embedder (2026-12-17) read the frame 2×2-pooled,
        // LOKI 4×4.
        let k = if file == "loki.onnx" { 4 } else { 2 };
        assert_eq!((lifted.input_pool(), plain.input_pool()), (k, 1), "{file}");
        let want = plain.run(std::slice::from_ref(input)).unwrap();
        let got = lifted.run(std::slice::from_ref(input)).unwrap();
        let [n, c, h, w] = input.shape[..] else {
            unreachable!()
        };
        let mut pooled = vec![0.0; n * c * (h / k) * (w / k)];
        frame::pool_nchw(&input.data, [n, c, h, w], k, &mut pooled);
        let pooled = Tensor::new(vec![n, c, h / k, w / k], pooled).unwrap();
        let from_pooled = lifted.run(&[pooled]).unwrap();
        for (g, p) in got.iter().zip(&from_pooled) {
            assert_eq!(g, p, "{file}: full-size and pre-pooled input differ");
        }
        for (g, w) in got.iter().zip(&want) {
            assert_eq!(g.shape, w.shape, "{file}");
            let worst = g
                .data
                .iter()
                .zip(&w.data)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst < 1e-5, "{file}: lifted differs by {worst}");
        }
        // A wrong size is refused, naming both accepted shapes.
        let e = lifted
            .run(&[Tensor::zeros(vec![1, 3, 10, 10])])
            .unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Shape);
        assert!(e.to_string().contains(&format!("{k}×{k}-pooled")), "{e}");
    }
    // The HULK fixture has no leading pool: nothing is lifted.
    let fixture = TractModel::load(&fixtures().join("hulk.onnx"), &hulk::input_spec()).unwrap();
    assert_eq!(fixture.input_pool(), 1);
}
