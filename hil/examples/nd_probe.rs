//! Probe: BRUCE's Node Deletion with perfect keypoints on tier-1 knots, watched frame by
//! frame: did the grip slip, how close did strands come (node gap in diameters), did the
//! traced tail slide through the crossing? `cargo run --release -p untangle-hil --example
//! nd_probe -- [tier] [seeds] [png dir]` (every class of the tier; default tier 1).

use untangle_hil::camera::Camera;
use untangle_hil::knots::Tier;
use untangle_hil::render::{Look, Renderer};
use untangle_hil::rig::node_gap;
use untangle_hil::scripted::{
    crossing_count, execute_node_deletion_observed, oracle_node_deletion,
};
use untangle_hil::world::{Arm, World};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tier: u8 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let seeds: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(6);
    let out = args.get(3).cloned();
    let verbose = std::env::var_os("ND_VERBOSE").is_some();
    let cam = Camera::overhead(640, 480);
    let mut renderer = Renderer::new(cam).expect("overhead camera");
    let (mut ok, mut all, mut voids) = (0, 0, 0);
    for &k in Tier::new(tier).expect("tier 1..=5").classes() {
        for seed in 0..seeds {
            let mut w = match World::generate(tier, Some(k), seed) {
                Ok(w) => w,
                Err(e) => {
                    println!("{k} {seed}: not generated: {e}");
                    continue;
                }
            };
            let before = crossing_count(&w, &cam).unwrap_or(0);
            let seg_mm = w.cable().segment_length() * 1e3;
            let Some(nd) = oracle_node_deletion(&w, &cam) else {
                println!("{k} {seed}: no oracle move");
                continue;
            };
            let snap = |w: &World, r: &mut Renderer, tag: &str| {
                if let Some(dir) = &out {
                    let img = r.render_world(w, &Look::canonical()).expect("render");
                    img.save(format!("{dir}/{k}_{seed}_{tag}.png"))
                        .expect("png");
                }
            };
            snap(&w, &mut renderer, "0before");
            let slips0 = w.slips();
            let (mut gap, mut gap_phase) = (f64::INFINITY, String::new());
            let mut slip_phase = String::new();
            let mut multi = String::new();
            let mut last_slips = slips0;
            let mut pulled = None;
            execute_node_deletion_observed(&mut w, &nd, &mut |w, phase| {
                let g = node_gap(w, 4);
                if g < gap {
                    gap = g;
                    gap_phase = phase.to_string();
                    if g < 0.5 && verbose {
                        println!(
                            "  {phase} t {:.3}: gap {g:.2} at {:?}",
                            w.time(),
                            closest_pair(w)
                        );
                    }
                }
                if w.slips() > last_slips && slip_phase.is_empty() {
                    slip_phase = format!("{phase}@{:.2}s", w.time());
                }
                last_slips = w.slips();
                for arm in Arm::BOTH {
                    let e = w.events(arm);
                    if e.strands_held > 1 && multi.is_empty() {
                        let jaw = w.jaw(arm);
                        let held: Vec<String> = jaw
                            .held_nodes()
                            .map(|i| {
                                let l = jaw.local(&w.cable_points()[i]);
                                format!("{i}:({:.1},{:.1},{:.1})", l.x * 1e3, l.y * 1e3, l.z * 1e3)
                            })
                            .collect();
                        multi = format!(
                            " {arm:?} held {} strands in [{phase}] {held:?}",
                            e.strands_held
                        );
                    }
                }
                if phase == "pull lower" && pulled.is_none() {
                    pulled = Some(w.clone());
                }
            })
            .expect("node deletion");
            if let Some(p) = &pulled {
                snap(p, &mut renderer, "1pulled");
            }
            snap(&w, &mut renderer, "2after");
            let after = crossing_count(&w, &cam).unwrap_or(usize::MAX);
            let void = gap < 0.5;
            all += 1;
            ok += usize::from(after < before && !void);
            voids += usize::from(void);
            println!(
                "{k} {seed}: crossings {before}→{after} slips {} first slip [{slip_phase}] min gap {gap:.2} ({gap_phase}){}; pull {:.1} mm, hold {:.1} mm from the crossing",
                w.slips() - slips0,
                if void { " VOID" } else { "" },
                (nd.pull_at - nd.under_at).abs() * seg_mm,
                (nd.hold_at - nd.over_at) * seg_mm,
            );
            if !multi.is_empty() {
                println!("  {multi}");
            }
        }
    }
    println!("reduced without interpenetration: {ok}/{all}; voids {voids}");
}

/// The closest node pair more than 4 apart, and which jaw holds each (L/R/-).
fn closest_pair(w: &World) -> (usize, usize, String, String) {
    let p = w.cable_points();
    let mut best = (f64::INFINITY, 0, 0);
    for i in 0..p.len() {
        for j in (i + 5)..p.len() {
            let d = (p[i] - p[j]).norm();
            if d < best.0 {
                best = (d, i, j);
            }
        }
    }
    let holder = |n: usize| {
        let mut s = String::new();
        for arm in Arm::BOTH {
            if w.jaw(arm).held_nodes().any(|h| h == n) {
                s.push_str(&format!("{arm:?}"));
            }
        }
        if s.is_empty() { "-".into() } else { s }
    };
    (best.1, best.2, holder(best.1), holder(best.2))
}
