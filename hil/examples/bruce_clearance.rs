//! Probe: how crowded BRUCE's grasps are. For generated knots of tiers 1–4, the image
//! clearance (`oracle::clearance_px`: px from the grasp's point on the centre line to the
//! nearest centre line more than 1.5 cable widths away along the cable) of the pull and
//! hold BRUCE places, and whether any of the offsets it tries on that side of the
//! crossing had more. Under 0.6 widths (8 px of 13.3) the strands overlap in the picture,
//! so a jaw there may close on two (failure A). BRUCE itself skips only one width, which
//! on a bending strand counts its own cable as crowding.
//! `cargo run --release -p untangle-hil --example bruce_clearance -- [seeds per tier]
//! [soft|clear-run]` (BRUCE's default rule, or `OffsetRule::ClearRun` at τ = 3 px).

use untangle_hil::camera::Camera;
use untangle_hil::oracle::{OFFSETS, OffsetRule, bruce_with, clearance_px};
use untangle_hil::topology::{CrossingGraph, Projection};
use untangle_hil::world::World;

/// The offsets BRUCE tries on the grasp's side of the crossing at `from`: (offset m,
/// cable position in node units).
fn tried(proj: &Projection, from: f64, at: f64, segment: f64) -> impl Iterator<Item = (f64, f64)> {
    let last = (proj.px.len() - 1) as f64;
    let side = if at >= from { 1.0 } else { -1.0 };
    OFFSETS
        .into_iter()
        .map(move |o| (o, (from + side * o / segment).clamp(0.0, last)))
}

/// A grasp's clearance and the best of the offsets on its side of the crossing (px).
fn clearances(proj: &Projection, from: f64, at: f64, segment: f64, skip: f64) -> (f64, f64) {
    let best = tried(proj, from, at, segment)
        .map(|(_, cand)| clearance_px(proj, cand, skip))
        .fold(0.0, f64::max);
    (clearance_px(proj, at, skip), best)
}

/// One crowded grasp: where BRUCE put it (mm from the crossing) and each offset's clearance
/// by this probe's skip and by BRUCE's own (one width), in px.
fn print_offsets(
    proj: &Projection,
    (tier, seed, k): (u8, u64, usize),
    from: f64,
    at: f64,
    segment: f64,
    skip: f64,
) {
    let own = 2.0 * proj.radius_px / proj.px_per_m / segment;
    let row: Vec<String> = tried(proj, from, at, segment)
        .map(|(o, cand)| {
            format!(
                "{:.0}mm {:.1}/{:.1}",
                o * 1e3,
                clearance_px(proj, cand, skip),
                clearance_px(proj, cand, own)
            )
        })
        .collect();
    println!(
        "  tier {tier} seed {seed} {}: at {:.1} mm, clearance {:.1} px; offsets (probe/BRUCE px): {}",
        ["pull", "hold"][k],
        (at - from).abs() * segment * 1e3,
        clearance_px(proj, at, skip),
        row.join(", ")
    );
}

fn main() {
    // BRUCE_CLEARANCE_VERBOSE=1: one line per crowded grasp with its offsets' clearances.
    let verbose = std::env::var_os("BRUCE_CLEARANCE_VERBOSE").is_some();
    let seeds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(25);
    let rule = match std::env::args().nth(2).as_deref() {
        None | Some("soft") => OffsetRule::DEFAULT,
        Some("clear-run") => OffsetRule::ClearRun { tau_px: 3.0 },
        Some(other) => {
            eprintln!("bruce_clearance: rule {other:?}: expected soft or clear-run");
            std::process::exit(2);
        }
    };
    println!("{rule:?}");
    let cam = Camera::overhead(640, 480);
    println!(
        "tier  states  cable px  pull crowded  crowded, a clear offset tried  hold crowded  crowded, a clear offset tried"
    );
    for tier in 1..=4u8 {
        let (mut n, mut width) = (0usize, 0.0);
        let mut counts = [0usize; 4];
        for seed in 0..seeds {
            let Ok(w) = World::generate(tier, None, 990_000_000 + seed) else {
                continue;
            };
            let Some(proj) = Projection::new(w.cable_points(), w.cable_radius(), &cam) else {
                continue;
            };
            let segment = w.cable().segment_length();
            let Some(nd) = bruce_with(&proj, &CrossingGraph::of(&proj), segment, rule) else {
                continue;
            };
            let w_px = 2.0 * proj.radius_px;
            let skip = 1.5 * w_px / proj.px_per_m / segment;
            let crowded = 0.6 * w_px;
            let grasps = [(nd.under_at, nd.pull_at), (nd.over_at, nd.hold_at)];
            for (k, (from, at)) in grasps.into_iter().enumerate() {
                let (c, best) = clearances(&proj, from, at, segment, skip);
                if c < crowded {
                    if verbose {
                        print_offsets(&proj, (tier, seed, k), from, at, segment, skip);
                    }
                    counts[2 * k] += 1;
                    if best >= crowded {
                        counts[2 * k + 1] += 1;
                    }
                }
            }
            n += 1;
            width += w_px;
        }
        let pct = |c: usize| 100.0 * c as f64 / n.max(1) as f64;
        println!(
            "{tier:>4}  {n:>6}  {:>8.1}  {:>11.0}%  {:>28.0}%  {:>11.0}%  {:>28.0}%",
            width / n.max(1) as f64,
            pct(counts[0]),
            pct(counts[1]),
            pct(counts[2]),
            pct(counts[3])
        );
    }
}
