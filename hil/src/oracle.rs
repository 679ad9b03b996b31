//! BRUCE's oracle (Sec. IV-A): the endpoints by pixel x and the pull/hold keypoints of
//! the next Node Deletion, from the ground-truth crossing graph.
//!
//! Trace from the right endpoint to the first vertex the traced strand passes *under*
//! (X = −1 or −2, Eq. 1). Hold = the over-crossing strand (X = +1) at that vertex; pull =
//! the under-crossing edge *exiting* that vertex (the far side from the right endpoint,
//! as the paper words it). The stretch between the endpoint and the vertex only passes
//! over others, so pulling the exiting edge away from the hold draws that free tail back
//! out from under the vertex and deletes it (pulling the tail itself would draw the
//! knot's loops in and tighten it). Both
//! points sit a few segments from the crossing, where the image clearance from other
//! strands is large, so a jaw can close on one strand: by default at the
//! clearance-softmax mean of the clear run of tried offsets around the clearest
//! ([`OffsetRule::DEFAULT`]). That moves with the cable far more smoothly than the offset
//! with the most clearance, which flips between near ties under sub-pixel changes
//! (`examples/bruce_stability.rs`), and, unlike the mean of all the offsets, it does not
//! land on a strand the cable passes between two clear groups of them
//! (`examples/bruce_clearance.rs`).

use crate::topology::{CrossingGraph, Projection};
use nalgebra::Point2;

/// Left and right endpoints by pixel x (ties: the cable's first node is left).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EndpointPair {
    pub left: Point2<f64>,
    pub right: Point2<f64>,
    pub left_node: usize,
    pub right_node: usize,
}

pub fn endpoints(proj: &Projection) -> EndpointPair {
    let last = proj.px.len() - 1;
    let (l, r) = if proj.px[last].x < proj.px[0].x {
        (last, 0)
    } else {
        (0, last)
    };
    EndpointPair {
        left: proj.px[l],
        right: proj.px[r],
        left_node: l,
        right_node: r,
    }
}

/// The next Node Deletion: pixels and positions along the cable (node units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeDeletion {
    pub pull: Point2<f64>,
    pub hold: Point2<f64>,
    pub pull_at: f64,
    pub hold_at: f64,
    /// The crossing being deleted (index into the graph's vertices).
    pub vertex: usize,
    /// Where the under strand (pulled) and the over strand (held) pass that crossing
    /// (node units): the grasps are offsets from these.
    pub under_at: f64,
    pub over_at: f64,
}

const N_OFFSETS: usize = 7;

/// Offsets from the crossing tried for the grasp points (m along the cable): about one
/// to four cable widths, so a jaw closes on the one strand.
pub const OFFSETS: [f64; N_OFFSETS] = [0.006, 0.008, 0.010, 0.012, 0.014, 0.017, 0.020];

/// Least distance between p_pull and p_hold on the table (m): two open jaws (7 mm tips
/// and 1.5 mm fingers each) must fit side by side, or the arms collide (failure A).
pub const MIN_SEPARATION: f64 = 0.012;

/// How BRUCE places a grasp among [`OFFSETS`] from the crossing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OffsetRule {
    /// The offset with the most image clearance (the labels' and the oracle's until
    /// 2026-12-18, and old flight logs'). Near ties flip under sub-pixel changes of the
    /// cable: moving its nodes by 0.1 mm moves the pull more than 8 px in 19 % of states.
    MostClearance,
    /// A label that is continuous in the cable: on the side whose offsets have the
    /// larger softmax sum of clearance / τ (px), the offsets' mean weighted by that
    /// softmax. Offsets too near the pull do not count (if all are, the most clearance).
    SoftMean { tau_px: f64 },
    /// [`OffsetRule::SoftMean`] over only the run of clear offsets around the one with
    /// the most clearance: a strand the cable passes between two clear groups of offsets
    /// no longer pulls the mean onto itself (`examples/bruce_clearance.rs`). Each offset's
    /// weight is its softmax times [`clear_gate`] of every offset from the clearest out to
    /// it, so an offset joins or leaves the run continuously. The mean jumps where the
    /// clearest offset changes: between groups (a discrete choice, like the hold's side),
    /// and within a run by up to (1 − g) / (1 + g) of the offsets' spacing, g the tied
    /// offsets' gate (nothing when they are fully clear). The softmax weighs the soft
    /// mean's clearances (skipping one cable width along the cable); the clearest offset
    /// and the gates use clearances that skip [`CLEAR_RUN_GATE_SKIP_WIDTHS`], since one
    /// width counts a bending strand's own cable as crowding it.
    ClearRun { tau_px: f64 },
}

impl OffsetRule {
    /// The labels' and the oracle's rule since 2026-12-24 (the soft mean of all offsets
    /// from 2026-12-18). Of 80 generated knots' pulls, 4 are crowded (under 0.6 widths
    /// from another strand) against 28 by the soft mean, none of them with a clear offset
    /// left untried. The oracle loop scores 136 of 144 against 130 (failure A 3 against
    /// 9), and open loop its tier-1 Node Deletions reduce 20 of 20, as the soft mean's.
    /// The 0.1 mm test above moves pull / hold more than 8 px in 1.5 / 5.0 % of states
    /// (the soft mean 0.2 / 4.8 %, the most clearance 18.6 / 26.6 % on other states).
    /// See docs/closed-loop.md, "BRUCE's clear run".
    pub const DEFAULT: OffsetRule = OffsetRule::ClearRun { tau_px: 3.0 };
}

/// BRUCE's next Node Deletion by [`OffsetRule::DEFAULT`]; `segment` is the cable's
/// segment length (m).
pub fn bruce(proj: &Projection, graph: &CrossingGraph, segment: f64) -> Option<NodeDeletion> {
    bruce_with(proj, graph, segment, OffsetRule::DEFAULT)
}

/// [`bruce`], placing its grasps by `rule`.
pub fn bruce_with(
    proj: &Projection,
    graph: &CrossingGraph,
    segment: f64,
    rule: OffsetRule,
) -> Option<NodeDeletion> {
    let ends = endpoints(proj);
    let from_start = ends.right_node == 0;
    let (vi, under) = graph
        .trace_from(from_start)
        .into_iter()
        .find(|(_, p)| p.x < 0)?;
    let v = &graph.vertices[vi];
    let over = v.passages.iter().find(|p| p.x == 1)?;
    // Towards the right endpoint along the cable: decreasing index if it is node 0; the
    // pull grasps the edge exiting v on the far side.
    let toward_right = if from_start { -1.0 } else { 1.0 };
    let place = |at, dirs: &[f64], away| match rule {
        OffsetRule::MostClearance => best_offset(proj, at, dirs, segment, away),
        OffsetRule::SoftMean { tau_px } => {
            soft_mean_offset(proj, at, dirs, segment, away, tau_px, false)
                .unwrap_or_else(|| best_offset(proj, at, dirs, segment, away))
        }
        OffsetRule::ClearRun { tau_px } => {
            soft_mean_offset(proj, at, dirs, segment, away, tau_px, true)
                .unwrap_or_else(|| best_offset(proj, at, dirs, segment, away))
        }
    };
    let pull_at = place(under.at, &[-toward_right], None);
    let away = Some((point_at(proj, pull_at), MIN_SEPARATION * proj.px_per_m));
    let hold_at = place(over.at, &[-1.0, 1.0], away);
    Some(NodeDeletion {
        pull: point_at(proj, pull_at),
        hold: point_at(proj, hold_at),
        pull_at,
        hold_at,
        vertex: vi,
        under_at: under.at,
        over_at: over.at,
    })
}

/// The pixel of cable position `at` (node units).
pub fn point_at(proj: &Projection, at: f64) -> Point2<f64> {
    let last = proj.px.len() - 1;
    let at = at.clamp(0.0, last as f64);
    let i = (at.floor() as usize).min(last.saturating_sub(1));
    let f = at - i as f64;
    proj.px[i] + (proj.px[i + 1] - proj.px[i]) * f
}

/// Image distance from cable position `at` to the nearest strand more than `skip`
/// segments away along the cable.
pub fn clearance_px(proj: &Projection, at: f64, skip: f64) -> f64 {
    let q = point_at(proj, at);
    let mut best = f64::INFINITY;
    for i in 0..proj.px.len() - 1 {
        let mid = i as f64 + 0.5;
        if (mid - at).abs() <= skip {
            continue;
        }
        let (a, b) = (proj.px[i], proj.px[i + 1]);
        let ab = b - a;
        let t = ((q - a).dot(&ab) / ab.norm_squared().max(1e-12)).clamp(0.0, 1.0);
        best = best.min((a + ab * t - q).norm());
    }
    best
}

/// Under this many cable widths between centre lines the strands overlap in the picture
/// and a jaw there may close on two ([`clear_gate`] 0).
pub const CROWDED_WIDTHS: f64 = 0.6;
/// From this many cable widths between centre lines up an offset is fully clear
/// ([`clear_gate`] 1).
pub const CLEAR_WIDTHS: f64 = 1.0;

/// Strands nearer than this many cable widths along the cable are the grasp's own when
/// [`OffsetRule::ClearRun`] picks its clearest offset and gates the run. With one width
/// a bending strand's own cable comes within a width and the gates follow its bends: a
/// 0.1 mm change of the cable moved pull / hold more than 8 px in 7.9 / 15.4 % of
/// states (`examples/bruce_stability.rs`). In the softmax weights this skip also moved
/// the hold to the far side of its crossing in 5 of 20 open-loop tier-1 Node Deletions
/// (`examples/nd_probe.rs`), so the weights keep the soft mean's one width.
pub const CLEAR_RUN_GATE_SKIP_WIDTHS: f64 = 1.5;

/// How clear an offset with `clearance_px` is, 0 (crowded) to 1, linear between
/// [`CROWDED_WIDTHS`] and [`CLEAR_WIDTHS`] of a cable `width_px` wide.
pub fn clear_gate(clearance_px: f64, width_px: f64) -> f64 {
    let (lo, hi) = (CROWDED_WIDTHS * width_px, CLEAR_WIDTHS * width_px);
    ((clearance_px - lo) / (hi - lo)).clamp(0.0, 1.0)
}

/// [`OffsetRule::SoftMean`], or with `run_only` [`OffsetRule::ClearRun`]; `None` when no
/// offset on any side is far enough from `away`.
fn soft_mean_offset(
    proj: &Projection,
    at: f64,
    dirs: &[f64],
    segment: f64,
    away: Option<(Point2<f64>, f64)>,
    tau_px: f64,
    run_only: bool,
) -> Option<f64> {
    let last = (proj.px.len() - 1) as f64;
    let width_px = 2.0 * proj.radius_px;
    // Strands within one cable width along the cable are the grasp's own.
    let skip = width_px / proj.px_per_m / segment;
    let gate_skip = CLEAR_RUN_GATE_SKIP_WIDTHS * skip;
    // (weight sum, signed mean offset) of the side with the larger sum so far.
    let mut best: Option<(f64, f64)> = None;
    for &d in dirs {
        // Each offset's cable position, or None when it is too near `away`.
        let cands = OFFSETS.map(|o| {
            let cand = (at + d * o / segment).clamp(0.0, last);
            let near = away.is_some_and(|(p, min)| (point_at(proj, cand) - p).norm() < min);
            (!near).then_some(cand)
        });
        let clear_with = |skip| cands.map(|c| c.map(|c| clearance_px(proj, c, skip).min(1e3)));
        let clear = clear_with(skip);
        let gate_clear = if run_only {
            clear_with(gate_skip)
        } else {
            clear
        };
        if let Some((sum, mean)) = side_mean(&clear, &gate_clear, width_px, tau_px, run_only)
            && best.is_none_or(|(s, _)| sum > s)
        {
            best = Some((sum, d * mean));
        }
    }
    best.map(|(_, mean)| (at + mean / segment).clamp(0.0, last))
}

/// One side's (weight sum, mean offset in m) from its offsets' clearances (`None`:
/// unusable), weighted by softmax(clearance / τ) and, with `run_only`, [`run_gates`] of
/// `gate_clear` (the same offsets' clearances for the run).
fn side_mean(
    clear: &[Option<f64>; N_OFFSETS],
    gate_clear: &[Option<f64>; N_OFFSETS],
    width_px: f64,
    tau_px: f64,
    run_only: bool,
) -> Option<(f64, f64)> {
    let gates = run_gates(gate_clear, width_px, run_only);
    let (mut sum, mut weighted) = (0.0, 0.0);
    for ((o, c), g) in OFFSETS.iter().zip(clear).zip(gates) {
        if let Some(c) = c {
            let w = g * (c / tau_px).exp();
            sum += w;
            weighted += w * o;
        }
    }
    (sum > 0.0).then(|| (sum, weighted / sum))
}

/// Each offset's share of the mean besides its softmax: 1 for all usable offsets, or
/// with `run_only` 1 for the clearest and, going out from it, the product of
/// [`clear_gate`] over the offsets passed (an unusable offset ends the run).
fn run_gates(clear: &[Option<f64>; N_OFFSETS], width_px: f64, run_only: bool) -> [f64; N_OFFSETS] {
    let mut gates = [if run_only { 0.0 } else { 1.0 }; N_OFFSETS];
    if !run_only {
        return gates;
    }
    let Some(anchor) = (0..clear.len())
        .filter(|&i| clear[i].is_some())
        .max_by(|&a, &b| clear[a].unwrap_or(0.0).total_cmp(&clear[b].unwrap_or(0.0)))
    else {
        return gates;
    };
    gates[anchor] = 1.0;
    for step in [-1isize, 1] {
        let mut g = 1.0;
        let mut i = anchor as isize + step;
        while let Some(Some(c)) = usize::try_from(i).ok().and_then(|k| clear.get(k)) {
            g *= clear_gate(*c, width_px);
            gates[i as usize] = g;
            i += step;
        }
    }
    gates
}

/// The offset from `at` with the most clearance; with `away = (p, d)`, only offsets at
/// least `d` px from `p` count (if none is, the farthest from `p`).
fn best_offset(
    proj: &Projection,
    at: f64,
    dirs: &[f64],
    segment: f64,
    away: Option<(Point2<f64>, f64)>,
) -> f64 {
    let last = (proj.px.len() - 1) as f64;
    let mut best = (false, f64::NEG_INFINITY, at);
    // Strands within one cable width (along the cable) of the point are its own.
    let skip = 2.0 * proj.radius_px / proj.px_per_m / segment;
    for &d in dirs {
        for o in OFFSETS {
            let cand = (at + d * o / segment).clamp(0.0, last);
            let (ok, score) = match away {
                None => (true, clearance_px(proj, cand, skip)),
                Some((p, min)) => {
                    let sep = (point_at(proj, cand) - p).norm();
                    if sep >= min {
                        (true, clearance_px(proj, cand, skip))
                    } else {
                        (false, sep)
                    }
                }
            };
            if (ok && !best.0) || (ok == best.0 && score > best.1 + 1e-9) {
                best = (ok, score, cand);
            }
        }
    }
    best.2
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cable crossing itself once: along y = 0 from x = -120 to 120 px, up to y = -60,
    /// back left to x = 60, then down x = 60 to y = 122 over the first strand (so the
    /// crossing's lower side has more clearance); nodes 2 px apart, two of every three
    /// nudged by ±`shift` px.
    fn one_crossing(shift: f64) -> (Projection, f64) {
        let mut pts = Vec::new();
        let mut run = |from: (f64, f64), to: (f64, f64), depth: f64| {
            let n = ((to.0 - from.0).abs() + (to.1 - from.1).abs()) / 2.0;
            for k in 0..n as usize {
                let f = k as f64 / n;
                pts.push((
                    from.0 + (to.0 - from.0) * f,
                    from.1 + (to.1 - from.1) * f,
                    depth,
                ));
            }
        };
        run((-120.0, 0.0), (120.0, 0.0), 2.0);
        run((120.0, 0.0), (120.0, -60.0), 1.5);
        run((120.0, -60.0), (60.0, -60.0), 1.5);
        run((60.0, -60.0), (60.0, 122.0), 1.0);
        let px_per_m = 2666.0;
        let proj = Projection {
            px: pts
                .iter()
                .enumerate()
                .map(|(i, p)| Point2::new(p.0 + shift * ((i % 3) as f64 - 1.0), p.1))
                .collect(),
            depth: pts.iter().map(|p| p.2).collect(),
            radius_px: 6.0,
            px_per_m,
        };
        (proj, 2.0 / px_per_m)
    }

    /// The clearances (px, skipping 1.5 widths: the run's reading) of the offsets 6–20 mm
    /// of the pull of the tier-1 knot of seed 990000001 (`examples/bruce_clearance.rs`):
    /// another strand crosses the pulled one 10–12 mm out.
    const STRAND_BETWEEN: [f64; N_OFFSETS] = [11.5, 7.3, 2.5, 2.6, 7.5, 10.4, 10.4];

    #[test]
    fn the_clear_run_keeps_the_grasp_off_a_strand_between_two_clear_groups() {
        let clear = STRAND_BETWEEN.map(Some);
        let width = 13.3;
        let (_, soft) = side_mean(&clear, &clear, width, 3.0, false).unwrap();
        let (_, run) = side_mean(&clear, &clear, width, 3.0, true).unwrap();
        // The plain soft mean lands on the crossing strand (12.8 mm, as the probe found);
        // the clear run stays on the clearest offset's group.
        assert!((soft * 1e3 - 12.8).abs() < 0.1, "{soft}");
        assert!((run - 0.006).abs() < 1e-4, "{run}");
        // With the 17 and 20 mm offsets the clearest, the run is those two.
        let far = [11.5, 7.3, 2.5, 2.6, 7.5, 12.0, 12.5].map(Some);
        let (_, run) = side_mean(&far, &far, width, 3.0, true).unwrap();
        assert!((0.017..=0.020).contains(&run), "{run}");
        // All crowded: the clearest alone (the most clearance's pick).
        let crowded = [3.0, 4.0, 5.0, 6.0, 5.0, 4.0, 3.0].map(Some);
        let (_, run) = side_mean(&crowded, &crowded, width, 3.0, true).unwrap();
        assert!((run - 0.012).abs() < 1e-9, "{run}");
        // An unusable offset (too near the pull) ends the run.
        let mut cut = [12.0, 12.5, 13.0, 13.3, 13.0, 12.0, 11.0].map(Some);
        let (_, whole) = side_mean(&cut, &cut, width, 3.0, true).unwrap();
        cut[2] = None;
        let (_, part) = side_mean(&cut, &cut, width, 3.0, true).unwrap();
        assert!(part > whole && part >= 0.012, "{whole} {part}");
        assert_eq!(
            side_mean(&[None; N_OFFSETS], &[None; N_OFFSETS], width, 3.0, true),
            None
        );
    }

    /// The run is found in the gate clearances, the softmax weighs the soft mean's: a
    /// bend of the grasped strand that crowds the 6 mm offset in the one-width reading
    /// does not move the run off it.
    #[test]
    fn the_clear_run_finds_its_run_in_the_gate_clearances() {
        let width = 13.3;
        let gate_clear = STRAND_BETWEEN.map(Some);
        let mut clear = gate_clear;
        clear[0] = Some(7.0); // the strand's own bend, under one width along the cable
        let (_, run) = side_mean(&clear, &gate_clear, width, 3.0, true).unwrap();
        assert!((run - 0.006).abs() < 1e-4, "{run}");
        // Read from the one-width clearances alone, the clearest is the far group.
        let (_, own) = side_mean(&clear, &clear, width, 3.0, true).unwrap();
        assert!(own > 0.014, "{own}");
        // Within the run the weights are the soft mean's: with the 8 mm offset in the
        // run, its clearance in the one-width reading draws the mean towards it.
        let mut gates = gate_clear;
        (gates[0], gates[1]) = (Some(14.0), Some(13.3));
        let (_, base) = side_mean(&clear, &gates, width, 3.0, true).unwrap();
        let mut clearer = clear;
        clearer[1] = Some(11.0);
        let (_, drawn) = side_mean(&clearer, &gates, width, 3.0, true).unwrap();
        assert!(
            (0.006..0.008).contains(&base) && drawn > base + 5e-4,
            "{base} {drawn}"
        );
    }

    /// Offsets joining the run as their clearance grows move the mean continuously (while
    /// the clearest stays the clearest: a new clearest in another group is a jump, as
    /// the hold's side choice).
    #[test]
    fn the_clear_run_mean_is_continuous_in_each_clearance() {
        let width = 13.3;
        let mut last = None;
        for k in 0..=400 {
            let mut c = STRAND_BETWEEN;
            c[1] = 5.0 + 6.0 * k as f64 / 400.0;
            c[2] = 2.5 + 8.5 * k as f64 / 400.0;
            let (_, mean) = side_mean(&c.map(Some), &c.map(Some), width, 3.0, true).unwrap();
            if let Some(prev) = last {
                let step: f64 = mean - prev;
                assert!(step.abs() < 5e-5, "k {k}: {prev} -> {mean}");
            }
            last = Some(mean);
        }
        // By the end both have joined: the mean has left the 6 mm offset.
        assert!(last.unwrap() > 0.0065, "{last:?}");
    }

    /// The soft mean grasps on the same strands as BRUCE's rule, within its offsets, and
    /// moves by a fraction of a pixel when the cable does (BRUCE's rule may jump).
    #[test]
    fn the_soft_mean_offset_is_within_the_offsets_and_continuous() {
        for rule in [
            OffsetRule::SoftMean { tau_px: 3.0 },
            OffsetRule::ClearRun { tau_px: 3.0 },
        ] {
            soft_mean_is_within_the_offsets_and_continuous(rule);
        }
    }

    fn soft_mean_is_within_the_offsets_and_continuous(rule: OffsetRule) {
        let (proj, seg) = one_crossing(0.0);
        let graph = CrossingGraph::of(&proj);
        let paper =
            bruce_with(&proj, &graph, seg, OffsetRule::MostClearance).expect("a Node Deletion");
        let soft = bruce_with(&proj, &graph, seg, rule).expect("a Node Deletion");
        assert_eq!(
            (soft.vertex, soft.under_at, soft.over_at),
            (paper.vertex, paper.under_at, paper.over_at)
        );
        for (at, from) in [(soft.pull_at, soft.under_at), (soft.hold_at, soft.over_at)] {
            let off_m = (at - from).abs() * seg;
            assert!(
                (OFFSETS[0] - 1e-9..=OFFSETS[6] + 1e-9).contains(&off_m),
                "{off_m}"
            );
        }
        assert!(
            (soft.pull_at - soft.under_at).signum() == (paper.pull_at - paper.under_at).signum()
        );
        let (moved, _) = one_crossing(0.05);
        let again = bruce_with(&moved, &CrossingGraph::of(&moved), seg, rule).unwrap();
        assert!(
            (again.pull - soft.pull).norm() < 0.5,
            "{:?} {:?}",
            again.pull,
            soft.pull
        );
        assert!(
            (again.hold - soft.hold).norm() < 0.5,
            "{:?} {:?}",
            again.hold,
            soft.hold
        );
    }
}
