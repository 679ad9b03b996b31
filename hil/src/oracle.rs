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
//! points sit a few segments from the crossing, at the offset with the most image
//! clearance from other strands, so a jaw can close on one strand.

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
const OFFSETS: [f64; 7] = [0.006, 0.008, 0.010, 0.012, 0.014, 0.017, 0.020];

/// Least distance between p_pull and p_hold on the table (m): two open jaws (7 mm tips
/// and 1.5 mm fingers each) must fit side by side, or the arms collide (failure A).
pub const MIN_SEPARATION: f64 = 0.012;

/// BRUCE's next Node Deletion; `segment` is the cable's segment length (m).
pub fn bruce(proj: &Projection, graph: &CrossingGraph, segment: f64) -> Option<NodeDeletion> {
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
    let pull_at = best_offset(proj, under.at, &[-toward_right], segment, None);
    let away = Some((point_at(proj, pull_at), MIN_SEPARATION * proj.px_per_m));
    let hold_at = best_offset(proj, over.at, &[-1.0, 1.0], segment, away);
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
