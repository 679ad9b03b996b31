//! Measures how often BRUCE's oracle Node Deletion, executed by scripted grasp-and-pull,
//! reduces the crossing count of a tier-1 knot: `cargo run --release -p untangle-hil
//! --example nd_rate -- [seeds per class]`. Prints one line per class and a total.

use untangle_hil::camera::Camera;
use untangle_hil::knots::{KnotClass, Tier};
use untangle_hil::oracle::OffsetRule;
use untangle_hil::scripted::oracle_node_deletion_trial;
use untangle_hil::world::World;

fn main() {
    let seeds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let camera = Camera::overhead(640, 480);
    let tier = Tier::new(1).expect("tier 1 exists");
    let (mut all_ok, mut all_n) = (0, 0);
    for &k in tier.classes() {
        let (mut ok, mut n, mut gen_fail, mut no_oracle) = (0, 0, 0, 0);
        let mut deltas = Vec::new();
        for seed in 0..seeds {
            let mut w = match World::generate(1, Some(k), seed) {
                Ok(w) => w,
                Err(e) => {
                    gen_fail += 1;
                    eprintln!("{k} seed {seed}: {e}");
                    continue;
                }
            };
            match oracle_node_deletion_trial(&mut w, &camera, OffsetRule::DEFAULT) {
                Ok(Some(o)) => {
                    n += 1;
                    ok += usize::from(o.reduced());
                    deltas.push(format!("{}→{}", o.before, o.after));
                }
                Ok(None) => no_oracle += 1,
                Err(e) => eprintln!("{k} seed {seed}: {e}"),
            }
        }
        all_ok += ok;
        all_n += n;
        println!(
            "{k}: node deletion reduced crossings in {ok}/{n} ({:.0} %); generation failures {gen_fail}, no oracle {no_oracle}; {}",
            100.0 * ok as f64 / n.max(1) as f64,
            deltas.join(" ")
        );
    }
    let _ = KnotClass::ALL;
    println!(
        "tier 1: {all_ok}/{all_n} ({:.0} %)",
        100.0 * all_ok as f64 / all_n.max(1) as f64
    );
}
