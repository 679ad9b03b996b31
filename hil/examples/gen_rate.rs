//! How often each knot class dresses successfully: `cargo run --release -p untangle-hil
//! --example gen_rate -- [seeds]`. Prints per class: successes, crossings (strand pairs
//! of the projected centre line), determinants, cable nodes; per tier: successes, the
//! classes drawn, and the mean wall time of one `World::generate` (load-dependent).

use untangle_hil::camera::Camera;
use untangle_hil::invariant;
use untangle_hil::knots::{KnotClass, Tier};
use untangle_hil::topology::{Projection, raw_crossings};
use untangle_hil::world::World;

fn main() {
    let seeds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let camera = Camera::overhead(640, 480);
    for k in KnotClass::ALL {
        let tier = Tier::ALL
            .into_iter()
            .find(|t| t.accepts(k))
            .expect("every class has a tier");
        let (mut ok, mut crossings, mut dets, mut errs) = (0, Vec::new(), Vec::new(), Vec::new());
        let mut nodes = Vec::new();
        for seed in 0..seeds {
            match World::generate(tier.number(), Some(k), seed) {
                Ok(w) => {
                    ok += 1;
                    let p = Projection::new(w.cable_points(), w.cable_radius(), &camera).unwrap();
                    crossings.push(raw_crossings(&p).len());
                    dets.push(invariant::of_projection(&p).determinant());
                    nodes.push(w.cable_points().len());
                }
                Err(e) => errs.push(e.to_string()),
            }
        }
        println!(
            "{k} (tier {}): {ok}/{seeds} dressed; crossings {crossings:?}; determinants {dets:?}; nodes {nodes:?}; first error: {}",
            tier.number(),
            errs.first().map(String::as_str).unwrap_or("-")
        );
    }
    for tier in Tier::ALL {
        let start = std::time::Instant::now();
        let mut drawn = Vec::new();
        for s in 0..seeds {
            if let Ok(w) = World::generate(tier.number(), None, s) {
                let names: Vec<_> = w.knots().iter().map(|k| k.name()).collect();
                drawn.push(names.join("+"));
            }
        }
        drawn.sort();
        println!(
            "tier {} (random classes): {}/{seeds} scenes generated, {:.1} s each; drawn {drawn:?}",
            tier.number(),
            drawn.len(),
            start.elapsed().as_secs_f64() / seeds as f64
        );
    }
}
