//! How stable BRUCE's label is (issue 6, models/README.md): for every cable state in
//! `untangle sim` flight logs, BRUCE's pull and hold on the logged cable, and again on
//! copies whose nodes moved by a tiny random amount in the table plane. A HULK that
//! reads the picture cannot tell those copies apart, so the spread of the label across
//! them is error no image model can remove from a metric taken against the label.
//!
//! `cargo run --release --example bruce_stability -- [--soft-mean|--clear-run TAU_PX]
//! SIGMA_MM K DIR…` (the most clearance, `OffsetRule::SoftMean` or `OffsetRule::ClearRun`)
//! prints, over all
//! states with a Node Deletion, the median and 90th percentile of the pull and hold
//! moves (px) and the share of copies where each moved more than 8 px (the issue's
//! target), whether those moves kept BRUCE's crossing (another grasp offset or side) or
//! chose another one, and how often the copy had no Node Deletion at all.

use anyhow::{Context, Result, bail};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use untangle::dataset::from_logs::logs_in;
use untangle::record::read;
use untangle::sim::replay::{cable_points, world_of_cable};
use untangle::sim::run::TOPIC_CABLE;
use untangle_hil::camera::Camera;
use untangle_hil::oracle::{OffsetRule, bruce_with};
use untangle_hil::topology::{CrossingGraph, Projection};

/// BRUCE's pull, hold and the pixel of the crossing it deletes.
struct Label {
    pull: [f64; 2],
    hold: [f64; 2],
    crossing: [f64; 2],
    under_at: f64,
    over_at: f64,
}

fn label(pts: &[Point3<f64>], camera: &Camera, rule: OffsetRule) -> Result<Option<Label>> {
    let world = world_of_cable(pts)?;
    let proj = Projection::new(world.cable_points(), world.cable_radius(), camera)
        .context("a cable node is behind the camera")?;
    let graph = CrossingGraph::of(&proj);
    Ok(
        bruce_with(&proj, &graph, world.cable().segment_length(), rule).map(|nd| Label {
            pull: [nd.pull.x, nd.pull.y],
            hold: [nd.hold.x, nd.hold.y],
            crossing: graph.vertices[nd.vertex].px,
            under_at: nd.under_at,
            over_at: nd.over_at,
        }),
    )
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = rng.random_range(f64::EPSILON..1.0);
    let v: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: bruce_stability [--soft-mean|--clear-run TAU_PX] SIGMA_MM K DIR…";
    let (rule, args) = match args.first().map(String::as_str) {
        Some(flag @ ("--soft-mean" | "--clear-run")) => {
            let tau = args.get(1).with_context(|| format!("{flag} TAU_PX"))?;
            let tau_px: f64 = tau.parse().with_context(|| format!("{flag} {tau:?}"))?;
            if !(tau_px.is_finite() && tau_px > 0.0) {
                bail!("{flag} {tau}: τ must be a positive number of pixels");
            }
            let rule = if flag == "--soft-mean" {
                OffsetRule::SoftMean { tau_px }
            } else {
                OffsetRule::ClearRun { tau_px }
            };
            (rule, &args[2..])
        }
        _ => (OffsetRule::MostClearance, &args[..]),
    };
    let [sigma, k, dirs @ ..] = args else {
        bail!("{usage} (got {} arguments)", args.len());
    };
    if dirs.is_empty() {
        bail!("{usage} (no DIR)");
    }
    let sigma_m = sigma
        .parse::<f64>()
        .with_context(|| format!("SIGMA_MM {sigma:?}"))?
        * 1e-3;
    let k: usize = k.parse().with_context(|| format!("K {k:?}"))?;
    let camera = Camera::overhead(640, 480);
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let (mut pull, mut hold) = (Vec::new(), Vec::new());
    let (mut states, mut vanished) = (0usize, 0usize);
    // Copies where pull or hold moved > 8 px: same crossing (another offset or side), or
    // another crossing deleted.
    let (mut same, mut other) = (0usize, 0usize);
    // Of the pull (hold) moves > 8 px: those whose strand passed the crossing within a
    // node of where it did (another offset or side from the same passage).
    let (mut pull_same_passage, mut hold_same_passage) = (0usize, 0usize);
    let logs = logs_in(&dirs.iter().map(PathBuf::from).collect::<Vec<_>>())?;
    for log in &logs {
        for m in read(log)?.iter().filter(|m| m.topic == TOPIC_CABLE) {
            let v: serde_json::Value = serde_json::from_slice(&m.data)?;
            let pts = cable_points(&v).map_err(|e| anyhow::anyhow!("{}: {e}", log.display()))?;
            let Some(base) = label(&pts, &camera, rule)? else {
                continue;
            };
            states += 1;
            for _ in 0..k {
                let moved: Vec<Point3<f64>> = pts
                    .iter()
                    .map(|p| {
                        let (dx, dy) = (normal(&mut rng) * sigma_m, normal(&mut rng) * sigma_m);
                        Point3::new(p.x + dx, p.y + dy, p.z)
                    })
                    .collect();
                match label(&moved, &camera, rule)? {
                    Some(l) => {
                        let (dp, dh) = (dist(l.pull, base.pull), dist(l.hold, base.hold));
                        pull.push(dp);
                        hold.push(dh);
                        pull_same_passage +=
                            usize::from(dp > 8.0 && (l.under_at - base.under_at).abs() < 1.0);
                        hold_same_passage +=
                            usize::from(dh > 8.0 && (l.over_at - base.over_at).abs() < 1.0);
                        if dp > 8.0 || dh > 8.0 {
                            if dist(l.crossing, base.crossing) < 4.0 {
                                same += 1;
                            } else {
                                other += 1;
                            }
                        }
                    }
                    None => vanished += 1,
                }
            }
        }
    }
    let over = |v: &[f64]| v.iter().filter(|&&d| d > 8.0).count() as f64 / v.len().max(1) as f64;
    let (po, ho) = (over(&pull), over(&hold));
    println!(
        "{rule:?}: {} logs, {states} states with a Node Deletion, {k} copies each at sigma {sigma} mm",
        logs.len()
    );
    println!(
        "pull: median {:.2} px, p90 {:.2} px, moved > 8 px in {:.1} %",
        quantile(&mut pull, 0.5),
        quantile(&mut pull, 0.9),
        100.0 * po
    );
    println!(
        "hold: median {:.2} px, p90 {:.2} px, moved > 8 px in {:.1} %",
        quantile(&mut hold, 0.5),
        quantile(&mut hold, 0.9),
        100.0 * ho
    );
    println!(
        "copies with pull or hold > 8 px away: {same} at the same crossing (another offset \
         or side), {other} deleting another crossing"
    );
    println!(
        "of those moves, from the same passage of the crossing: pull {pull_same_passage} of {}, \
         hold {hold_same_passage} of {}",
        (po * pull.len() as f64).round(),
        (ho * hold.len() as f64).round()
    );
    println!("copies with no Node Deletion: {vanished} of {}", states * k);
    Ok(())
}
