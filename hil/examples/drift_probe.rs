//! Probe: does a generated scene stay put when nothing touches it? Steps the world of
//! `untangle sim --tier T` trial k (base seed 0) with the jaws at home and prints how far
//! the cable's centroid and its ends have moved. `cargo run --release -p untangle-hil
//! --example drift_probe -- [tier] [trial] [seconds]`.

use untangle_hil::world::World;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tier: u8 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2);
    let k: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let seconds: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let seed = (0..32u64)
        .map(|a| u64::from(tier) * 10_007 + k * 101 + a * 7_919)
        .find(|&s| World::generate(tier, None, s).is_ok())
        .expect("a scene");
    let mut w = World::generate(tier, None, seed).unwrap();
    let centroid = |w: &World| {
        let p = w.cable_points();
        p.iter()
            .fold(nalgebra::Vector3::zeros(), |a, q| a + q.coords)
            / p.len() as f64
    };
    let (c0, e0) = (centroid(&w), w.cable_points()[0]);
    let mut t = 0.0;
    while t < seconds {
        w.step(0.5).unwrap();
        t += 0.5;
        let c = centroid(&w);
        println!(
            "t {t:5.1} s  centroid moved {:6.2} mm ({:+.2}, {:+.2}, {:+.2})  end 0 {:6.2} mm",
            (c - c0).norm() * 1e3,
            (c - c0).x * 1e3,
            (c - c0).y * 1e3,
            (c - c0).z * 1e3,
            (w.cable_points()[0] - e0).norm() * 1e3
        );
    }
}
