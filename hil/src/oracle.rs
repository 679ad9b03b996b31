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
//! clearance-softmax mean of the tried offsets ([`OffsetRule::DEFAULT`]), which moves
//! continuously with the cable, where the offset with the most clearance flips between
//! near ties under sub-pixel changes (`examples/bruce_stability.rs`).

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

/// Offsets from the crossing tried for the grasp points (m along the cable): about one
/// to four cable widths, so a jaw closes on the one strand.
pub const OFFSETS: [f64; 7] = [0.006, 0.008, 0.010, 0.012, 0.014, 0.017, 0.020];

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
}

impl OffsetRule {
    /// The labels' and the oracle's rule: at τ = 3 px the 0.1 mm test above moves pull /
    /// hold more than 8 px in 0.4 / 4.8 % of states (18.6 / 26.6 % by the most
    /// clearance), and the oracle loop scores 113 against 110 of 144 (models/README).
    pub const DEFAULT: OffsetRule = OffsetRule::SoftMean { tau_px: 3.0 };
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
        OffsetRule::SoftMean { tau_px } => soft_mean_offset(proj, at, dirs, segment, away, tau_px)
            .unwrap_or_else(|| best_offset(proj, at, dirs, segment, away)),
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

/// [`OffsetRule::SoftMean`]; `None` when no offset on any side is far enough from `away`.
fn soft_mean_offset(
    proj: &Projection,
    at: f64,
    dirs: &[f64],
    segment: f64,
    away: Option<(Point2<f64>, f64)>,
    tau_px: f64,
) -> Option<f64> {
    let last = (proj.px.len() - 1) as f64;
    let skip = 2.0 * proj.radius_px / proj.px_per_m / segment;
    // (softmax sum, weighted sum of offsets) per side; the side with the larger sum wins.
    let mut best: Option<(f64, f64)> = None;
    for &d in dirs {
        let (mut sum, mut weighted) = (0.0, 0.0);
        for o in OFFSETS {
            let cand = (at + d * o / segment).clamp(0.0, last);
            if away.is_some_and(|(p, min)| (point_at(proj, cand) - p).norm() < min) {
                continue;
            }
            let w = (clearance_px(proj, cand, skip).min(1e3) / tau_px).exp();
            sum += w;
            weighted += w * d * o;
        }
        if sum > 0.0 && best.is_none_or(|(s, _)| sum > s) {
            best = Some((sum, weighted / sum));
        }
    }
    best.map(|(_, mean)| (at + mean / segment).clamp(0.0, last))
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

    /// The soft mean grasps on the same strands as BRUCE's rule, within its offsets, and
    /// moves by a fraction of a pixel when the cable does (BRUCE's rule may jump).
    #[test]
    fn the_soft_mean_offset_is_within_the_offsets_and_continuous() {
        let (proj, seg) = one_crossing(0.0);
        let graph = CrossingGraph::of(&proj);
        let rule = OffsetRule::SoftMean { tau_px: 3.0 };
        assert_eq!(OffsetRule::DEFAULT, rule);
        let paper =
            bruce_with(&proj, &graph, seg, OffsetRule::MostClearance).expect("a Node Deletion");
        let soft = bruce(&proj, &graph, seg).expect("a Node Deletion");
        assert_eq!(bruce_with(&proj, &graph, seg, rule), Some(soft));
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
