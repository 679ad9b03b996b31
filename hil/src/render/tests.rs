//! Renderer behaviour: determinism, over/under at a crossing, the segmentation contract.

use super::*;
use image::Luma;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const R: f64 = 0.0025;

/// An open trefoil (overhand) with straight tails: the feasibility probe's template curve
/// (notes/cable-physics.md), here only as a synthetic test curve.
pub(crate) fn trefoil(nodes: usize, yaw: f64, offset: [f64; 2]) -> Vec<Point3<f64>> {
    let s = 0.0075;
    let (t0, t1) = (std::f64::consts::PI + 0.5, 3.0 * std::f64::consts::PI - 0.5);
    let (sy, cy) = yaw.sin_cos();
    (0..nodes)
        .map(|i| {
            let t = t0 + (t1 - t0) * i as f64 / (nodes - 1) as f64;
            let x = s * (t.sin() + 2.0 * (2.0 * t).sin());
            let y = s * (t.cos() - 2.0 * (2.0 * t).cos());
            let z = R + s * 0.4 * (1.0 - (3.0 * t).sin());
            Point3::new(cy * x - sy * y + offset[0], sy * x + cy * y + offset[1], z)
        })
        .collect()
}

fn renderer() -> Renderer {
    Renderer::new(Camera::overhead(640, 480)).unwrap()
}

#[test]
fn same_scene_and_seed_give_identical_bytes() {
    let cable = trefoil(120, 0.3, [0.0, 0.0]);
    let jaws = [JawView::new(Point3::new(0.05, -0.03, 0.004), -0.5, 0.004)];
    let scene = Scene {
        cable: &cable,
        cable_radius: R,
        jaws: &jaws,
    };
    let look = Look::sample(&mut ChaCha8Rng::seed_from_u64(42));
    let a = renderer().render(&scene, &look).unwrap();
    let mut r = renderer();
    // A renderer reused after another frame gives the same bytes (no state leaks).
    r.render(&scene, &Look::sample(&mut ChaCha8Rng::seed_from_u64(7)))
        .unwrap();
    let b = r.render(&scene, &look).unwrap();
    assert_eq!(a.as_raw(), b.as_raw());
    let c = r
        .render(&scene, &Look::sample(&mut ChaCha8Rng::seed_from_u64(43)))
        .unwrap();
    assert_ne!(a.as_raw(), c.as_raw());
    assert_eq!(a.dimensions(), (640, 480));
}

/// The cached bare table: a frame re-rendered only around the cable, after the cable moved
/// away, equals a fresh renderer's frame byte for byte (nothing of the old cable or its
/// shadow is left behind; noise and blur are on, so the box edges would show).
#[test]
fn a_moved_cable_over_the_cached_table_renders_as_from_scratch() {
    let mut look = Look::sample(&mut ChaCha8Rng::seed_from_u64(5));
    look.noise_sigma = 3.0;
    look.blur_sigma = 1.0;
    let here = trefoil(120, 0.3, [-0.03, 0.02]);
    let there = trefoil(120, 1.1, [0.04, -0.02]);
    let scene = |cable| Scene {
        cable,
        cable_radius: R,
        jaws: &[],
    };
    let mut reused = renderer();
    let first = reused.render(&scene(&here), &look).unwrap();
    let moved = reused.render(&scene(&there), &look).unwrap();
    let fresh = renderer().render(&scene(&there), &look).unwrap();
    assert_eq!(moved.as_raw(), fresh.as_raw());
    assert_ne!(first.as_raw(), moved.as_raw());
}

/// Two straight strands crossing at w_c: A along x resting on the table, B along y lying
/// on A. Returns the image and the pixel of the crossing.
fn crossing(b_on_top: bool) -> (Renderer, RgbImage, (u32, u32)) {
    let (za, zb) = if b_on_top { (R, 3.0 * R) } else { (3.0 * R, R) };
    let a: Vec<_> = (0..=40)
        .map(|i| Point3::new(-0.05 + 0.0025 * f64::from(i), 0.0, za))
        .collect();
    let b: Vec<_> = (0..=40)
        .map(|i| Point3::new(0.0, -0.05 + 0.0025 * f64::from(i), zb))
        .collect();
    // One polyline: A, a detour far outside the image, then B (the renderer draws a chain).
    let mut cable = a.clone();
    cable.push(Point3::new(0.3, 0.3, R));
    cable.push(Point3::new(0.3, -0.3, R));
    cable.extend(b);
    let mut r = renderer();
    let img = r
        .render(
            &Scene {
                cable: &cable,
                cable_radius: R,
                jaws: &[],
            },
            &Look::canonical(),
        )
        .unwrap();
    (r, img, (320, 240))
}

fn gray(img: &RgbImage, x: u32, y: u32) -> f32 {
    let p = img.get_pixel(x, y).0;
    (f32::from(p[0]) + f32::from(p[1]) + f32::from(p[2])) / 3.0
}

#[test]
fn the_over_strand_is_on_top_at_a_crossing() {
    for b_on_top in [true, false] {
        let (r, img, (cx, cy)) = crossing(b_on_top);
        let g = r.buffers();
        let i = cy as usize * 640 + cx as usize;
        // Depth: the top surface at the crossing is the upper strand's (axis 3r + r).
        assert!((g.z[i] - 4.0 * R as f32).abs() < 2e-4, "z {}", g.z[i]);
        // The cable is 2r = 5 mm ≈ 13 px wide. Along the over-strand the crossing is
        // seamless: its axis looks the same at the crossing and 60 px away.
        let r_px = 7;
        let (over_here, over_far, under_near, under_far) = if b_on_top {
            (
                gray(&img, cx, cy),
                gray(&img, cx, cy - 60),
                gray(&img, cx + r_px + 2, cy),
                gray(&img, cx + 60, cy),
            )
        } else {
            (
                gray(&img, cx, cy),
                gray(&img, cx + 60, cy),
                gray(&img, cx, cy + r_px + 2),
                gray(&img, cx, cy + 60),
            )
        };
        assert!(
            (over_here - over_far).abs() < 6.0,
            "over {over_here} vs {over_far}"
        );
        // The under-strand darkens where it disappears below the over-strand.
        assert!(
            under_near < under_far - 10.0,
            "under {under_near} vs {under_far}"
        );
        // And the whole crossing stays cable under the threshold (one contour, not four).
        assert!(under_near > f32::from(CABLE_GRAY_THRESHOLD));
    }
}

/// Pixels within `k` px (square window) of a pixel where `pred` holds, via an integral image.
fn near(g: &GBuffer, k: usize, pred: impl Fn(usize) -> bool) -> Vec<bool> {
    let (w, h) = (g.width, g.height);
    let mut sat = vec![0u32; (w + 1) * (h + 1)];
    for y in 0..h {
        for x in 0..w {
            let v = u32::from(pred(y * w + x));
            sat[(y + 1) * (w + 1) + x + 1] =
                v + sat[y * (w + 1) + x + 1] + sat[(y + 1) * (w + 1) + x] - sat[y * (w + 1) + x];
        }
    }
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let (x0, y0, x1, y1) = (
                x.saturating_sub(k),
                y.saturating_sub(k),
                (x + k + 1).min(w),
                (y + k + 1).min(h),
            );
            let s = sat[y1 * (w + 1) + x1] + sat[y0 * (w + 1) + x0]
                - sat[y0 * (w + 1) + x1]
                - sat[y1 * (w + 1) + x0];
            out[y * w + x] = s > 0;
        }
    }
    out
}

#[test]
fn cable_separates_from_foam_and_jaws_by_the_gray_threshold_under_random_looks() {
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let mut r = renderer();
    let thr = CABLE_GRAY_THRESHOLD;
    for frame in 0..30 {
        let look = Look::sample(&mut rng);
        let cable = trefoil(
            rng.random_range(60..150),
            rng.random_range(0.0..6.3),
            [rng.random_range(-0.04..0.04), rng.random_range(-0.03..0.03)],
        );
        let jaws = [JawView::new(
            Point3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.08..0.08),
                0.003,
            ),
            rng.random_range(0.0..6.3),
            rng.random_range(0.0..0.008),
        )];
        let with_jaw = frame % 2 == 0;
        let scene = Scene {
            cable: &cable,
            cable_radius: R,
            jaws: if with_jaw { &jaws } else { &[] },
        };
        let img = r.render(&scene, &look).unwrap();
        let g = r.buffers();
        // The blur reaches ⌈2.5σ⌉ ≤ 3 px; anti-aliasing 1 px more.
        let not_cable_near = near(g, 4, |i| {
            g.material[i] != Material::Cable || g.coverage[i] < 1.0
        });
        let cable_near = near(g, 4, |i| {
            g.material[i] == Material::Cable && g.coverage[i] > 0.0
        });
        let bt709 = image::DynamicImage::ImageRgb8(img.clone()).to_luma8();
        let (mut inside, mut outside) = (0, 0);
        for (i, p) in img.pixels().enumerate() {
            let (x, y) = ((i % 640) as u32, (i / 640) as u32);
            let [rr, gg, bb] = p.0.map(f32::from);
            let bt601 = (0.299 * rr + 0.587 * gg + 0.114 * bb).round() as u8;
            let Luma([l709]) = *bt709.get_pixel(x, y);
            if !not_cable_near[i] {
                inside += 1;
                assert!(
                    bt601 > thr && l709 > thr,
                    "frame {frame}: cable px ({x},{y}) gray {bt601}/{l709}, {look:?}"
                );
            } else if !cable_near[i] {
                outside += 1;
                assert!(
                    bt601 <= thr && l709 <= thr,
                    "frame {frame}: foam/jaw px ({x},{y}) gray {bt601}/{l709}, {look:?}"
                );
            }
        }
        assert!(
            inside > 800 && outside > 200_000,
            "frame {frame}: {inside} / {outside}"
        );
        if with_jaw {
            let jaw_px = g.material.iter().filter(|m| **m == Material::Jaw).count();
            assert!(
                jaw_px > 0 || jaws[0].tip.x.abs() > 0.09,
                "frame {frame}: jaw not drawn"
            );
        }
    }
}

#[test]
fn a_gripper_in_view_is_drawn_dark_and_above_the_cable() {
    let cable = trefoil(100, 0.0, [0.0, 0.0]);
    let jaws = [JawView::new(Point3::new(0.0, 0.0, 0.02), 0.0, 0.003)];
    let mut r = renderer();
    let img = r
        .render(
            &Scene {
                cable: &cable,
                cable_radius: R,
                jaws: &jaws,
            },
            &Look::canonical(),
        )
        .unwrap();
    let g = r.buffers();
    let jaw: Vec<usize> = (0..g.z.len())
        .filter(|i| g.material[*i] == Material::Jaw)
        .collect();
    assert!(jaw.len() > 500, "{} jaw px", jaw.len());
    for i in jaw {
        let p = img.as_raw()[3 * i..3 * i + 3]
            .iter()
            .map(|v| f32::from(*v))
            .sum::<f32>()
            / 3.0;
        assert!(p <= f32::from(CABLE_GRAY_THRESHOLD));
    }
}

#[test]
fn bad_scenes_and_cameras_are_named_errors() {
    let mut r = renderer();
    let look = Look::canonical();
    let one = [Point3::origin()];
    let s = Scene {
        cable: &one,
        cable_radius: R,
        jaws: &[],
    };
    assert_eq!(
        r.render(&s, &look).unwrap_err(),
        RenderError::TooFewNodes(1)
    );
    let nan = vec![Point3::origin(), Point3::new(f64::NAN, 0.0, 0.0)];
    let s = Scene {
        cable: &nan,
        cable_radius: R,
        jaws: &[],
    };
    assert_eq!(
        r.render(&s, &look).unwrap_err(),
        RenderError::NonFiniteNode(1)
    );
    let ok = trefoil(20, 0.0, [0.0, 0.0]);
    let s = Scene {
        cable: &ok,
        cable_radius: -1.0,
        jaws: &[],
    };
    assert_eq!(
        r.render(&s, &look).unwrap_err(),
        RenderError::BadRadius(-1.0)
    );
    let bad_jaw = [JawView::new(Point3::origin(), 0.0, -0.01)];
    let s = Scene {
        cable: &ok,
        cable_radius: R,
        jaws: &bad_jaw,
    };
    assert_eq!(r.render(&s, &look).unwrap_err(), RenderError::BadJaw(0));
    let above = vec![Point3::new(0.0, 0.0, 0.5), Point3::new(0.01, 0.0, 0.5)];
    let s = Scene {
        cable: &above,
        cable_radius: R,
        jaws: &[],
    };
    assert!(matches!(
        r.render(&s, &look),
        Err(RenderError::BehindCamera(_))
    ));
    let mut side = Camera::overhead(640, 480);
    side.pose.rotation = nalgebra::UnitQuaternion::identity();
    assert!(matches!(
        Renderer::new(side),
        Err(RenderError::UnsupportedCamera)
    ));
    assert!(matches!(
        Renderer::new(Camera::overhead(4, 4)),
        Err(RenderError::UnsupportedCamera)
    ));
}
