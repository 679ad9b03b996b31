//! Renders the three cases of `benches/render.rs` a fixed number of times, for
//! instruction counts that do not depend on machine load:
//! `valgrind --tool=callgrind target/release/examples/render_frames [case] [frames]`
//! with case = fixed | random | jaw (default: all three, 5 frames each); a third argument
//! names a directory to write each case's last frame to (`fixed.png`, ...), for looking
//! at the images before and after a change.

use nalgebra::Point3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use untangle_hil::camera::Camera;
use untangle_hil::render::{JawView, Look, Renderer, Scene};

/// The bench's 120-node open trefoil, 2.5 mm radius.
fn trefoil() -> Vec<Point3<f64>> {
    let s = 0.0075;
    let (t0, t1) = (std::f64::consts::PI + 0.5, 3.0 * std::f64::consts::PI - 0.5);
    (0..120)
        .map(|i| {
            let t = t0 + (t1 - t0) * f64::from(i) / 119.0;
            Point3::new(
                s * (t.sin() + 2.0 * (2.0 * t).sin()),
                s * (t.cos() - 2.0 * (2.0 * t).cos()),
                0.0025 + s * 0.4 * (1.0 - (3.0 * t).sin()),
            )
        })
        .collect()
}

fn main() {
    let case = std::env::args().nth(1).unwrap_or_else(|| "all".into());
    let frames: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let cable = trefoil();
    let jaws = [JawView::new(Point3::new(0.04, -0.02, 0.004), 2.5, 0.005)];
    let mut r = Renderer::new(Camera::overhead(640, 480)).expect("overhead camera");
    let scene = Scene {
        cable: &cable,
        cable_radius: 0.0025,
        jaws: &[],
    };
    let with_jaw = Scene {
        jaws: &jaws,
        ..scene
    };
    let out = std::env::args().nth(3);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for f in 0..frames {
        let cases: [(&str, &Scene<'_>, Look); 3] = [
            ("fixed", &scene, Look::canonical()),
            ("random", &scene, Look::sample(&mut rng)),
            ("jaw", &with_jaw, Look::sample(&mut rng)),
        ];
        for (name, s, look) in cases {
            if case != "all" && case != name {
                continue;
            }
            let img = black_box(r.render(s, &look).expect("render"));
            if let Some(dir) = &out
                && f + 1 == frames
            {
                img.save(format!("{dir}/{name}.png")).expect("write png");
            }
        }
    }
}
