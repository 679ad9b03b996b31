//! Probe: would BRUCE's pull and hold grasps close on one strand? For the first scenes of
//! `untangle sim --tier T` (trial k's first seed), the image clearance of each grasp point
//! and the strands inside the jaw's capture footprint there (±3.6 mm across the strand,
//! ±3.25 mm along it: the approach opening of 5.9 mm plus the gripper's capture
//! tolerance, and the 4 mm finger width plus half a radius). The measurement behind
//! docs/closed-loop.md. `cargo run --release -p untangle-hil --example grasp_probe --
//! [tier] [trials]` (default tier 1, 12 trials).

use nalgebra::Vector2;
use untangle_hil::camera::Camera;
use untangle_hil::oracle::{bruce, clearance_px, point_at};
use untangle_hil::topology::{CrossingGraph, Projection};
use untangle_hil::world::World;

/// Half the footprint across and along the strand (mm).
const ACROSS_MM: f64 = 3.6;
const ALONG_MM: f64 = 3.25;

/// The nodes inside the footprint at cable position `at`, and how many strands they make
/// (runs of node indices more than 4 apart, as the gripper counts them).
fn strands_in_footprint(proj: &Projection, at: f64) -> (usize, Vec<usize>) {
    let mm = proj.px_per_m / 1000.0;
    let q = point_at(proj, at);
    let i = (at.round() as usize).clamp(1, proj.px.len() - 2);
    let along = (proj.px[i + 1] - proj.px[i - 1]).normalize();
    let across = Vector2::new(-along.y, along.x);
    let nodes: Vec<usize> = (0..proj.px.len())
        .filter(|&j| {
            let v = proj.px[j] - q;
            v.dot(&across).abs() <= ACROSS_MM * mm && v.dot(&along).abs() <= ALONG_MM * mm
        })
        .collect();
    let strands = nodes
        .iter()
        .zip(std::iter::once(None).chain(nodes.iter().map(Some)))
        .filter(|(j, prev)| prev.is_none_or(|p| *j - p > 4))
        .count();
    (strands, nodes)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tier: u8 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let trials: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(12);
    let cam = Camera::overhead(640, 480);
    let (mut two, mut grasps) = (0, 0);
    for k in 0..trials {
        // `untangle sim`'s scene of trial k with base seed 0 (its first attempt).
        let seed = u64::from(tier) * 10_007 + k * 101;
        let Ok(w) = World::generate(tier, None, seed) else {
            println!("{seed}: not generated");
            continue;
        };
        let Some(proj) = Projection::new(w.cable_points(), w.cable_radius(), &cam) else {
            println!("{seed}: behind the camera");
            continue;
        };
        let segment = w.cable().segment_length();
        let Some(nd) = bruce(&proj, &CrossingGraph::of(&proj), segment) else {
            println!("{seed}: no Node Deletion");
            continue;
        };
        let skip = 2.0 * proj.radius_px / proj.px_per_m / segment;
        let mut line = format!("{seed}");
        for (name, at) in [("pull", nd.pull_at), ("hold", nd.hold_at)] {
            let (strands, nodes) = strands_in_footprint(&proj, at);
            grasps += 1;
            two += usize::from(strands > 1);
            line += &format!(
                "  {name} at node {at:.1}: clearance {:.1} px, {strands} strand(s) {nodes:?}",
                clearance_px(&proj, at, skip)
            );
        }
        println!("{line}");
    }
    println!("{two} of {grasps} grasps would close on more than one strand");
}
