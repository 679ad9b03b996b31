//! HULK's pull and hold points from its pull and hold heatmaps, chosen together as the
//! two points of one Node Deletion (Sec. IV-B; the rule is [`decode_pull_hold`]'s).

use super::endpoints::{argmax, local_maxima};
use super::{Grid, Keypoint, soft_argmax_at};

/// The pull–hold spacing, image px: BRUCE's two points of one Node Deletion (Sec. IV-A)
/// are never on one spot and never across the frame. Measured on the training labels
/// (`labels.jsonl` of the seed-3 and seed-5 sets, 490 in-view states with a move):
/// 23.6–103.2 px, median 37 px. Two jaws open for a grasp (5.9 mm between the tips,
/// 1.5 mm fingers) need 8.9 mm ≈ 24 px between their centres: a pair decoded 20–24 px
/// apart collided at the pre-grasp in 5 of 12 learned tier-2 trials (2026-12-17).
///
/// The lower end is 40 px (15 mm), above the labels' median, because of what the jaws
/// close on: in the HIL's record of every close (`/hil/close`, learned HL, base seeds 0
/// and 1, 2026-12-18), a Node Deletion jaw closed on two strands (failure A; almost
/// always a crossing, one strand stacked on the other between the fingers) in 11.2 % of
/// the closes with the jaws under 15 mm apart and 3.5 % of those further apart. Decoding
/// at least 40 px apart took the learned HL loop from 84 to 100 of 144 trials (base seeds
/// 0–2, docs/closed-loop.md); 28 px, the previous lower end, is where it was.
pub const PULL_HOLD_PX: (f64, f64) = (40.0, 110.0);

/// p̂_pull and p̂_hold from the pull and hold maps (Sec. IV-B: "the means of the four
/// heatmap outputs"), chosen together: BRUCE's pull and hold are the two points of one
/// Node Deletion, so the pair must be spaced as the loop needs ([`PULL_HOLD_PX`]: the
/// jaws' own clearance, and since 2026-12-18 further than most labels, away from the
/// crossing).
///
/// Taking each map's own peak put pull and hold on the same crossing of the dense knot
/// (under 15 px apart in 27 of 79 held-out states of seed 900) and the jaws collided.
/// The rule, as [`super::endpoints::decode_endpoints`]'s but with a spacing range and no
/// relabelling (pull and hold are distinct roles, not a pixel-x order):
/// 1. candidate pairs: each of the strongest local maxima of the pull map (a cell ≥ its
///    8 neighbours; ties in row-major order) with each of the hold map's, then (the pull
///    map's peak, the hold map's best cell spaced from it) and (the pull map's best cell
///    spaced from the hold map's peak, that peak) — so a lone blob in a flat map still
///    counts;
/// 2. of the pairs whose cell centres are [`PULL_HOLD_PX`] apart, the one with the
///    largest h_pull(a) + h_hold(b), the first in that order on a tie;
/// 3. if no cell pair is so spaced (a map smaller than the range): a = the pull map's
///    peak, b = the hold map's best cell other than a (a = b only on a one-cell map);
/// 4. each point is the soft-argmax of its own map around its cell, its confidence its
///    own map's value there; if the two soft-argmaxes of a spaced pair end up closer than
///    the spacing, each point is its cell's centre instead.
pub(super) fn decode_pull_hold(
    pull_map: &[f32],
    hold_map: &[f32],
    grid: Grid,
    window_px: f64,
) -> (Keypoint, Keypoint) {
    let (lo, hi) = PULL_HOLD_PX;
    let spaced = |a: usize, b: usize| (lo..=hi).contains(&grid.dist_px(a, b));
    let (ca, cb) = (local_maxima(pull_map, grid), local_maxima(hold_map, grid));
    let pull_peak = argmax(pull_map, |_| true).unwrap_or(0);
    let hold_peak = argmax(hold_map, |_| true).unwrap_or(0);
    let extra = [
        argmax(hold_map, |j| spaced(pull_peak, j)).map(|b| (pull_peak, b)),
        argmax(pull_map, |i| spaced(i, hold_peak)).map(|a| (a, hold_peak)),
    ];
    let pairs = ca
        .iter()
        .flat_map(|&a| cb.iter().map(move |&b| (a, b)))
        .chain(extra.into_iter().flatten());
    let mut best: Option<(f32, usize, usize)> = None;
    for (a, b) in pairs {
        let score = pull_map[a] + hold_map[b];
        if spaced(a, b) && best.is_none_or(|(s, _, _)| score > s) {
            best = Some((score, a, b));
        }
    }
    let (a, b) = match best {
        Some((_, a, b)) => (a, b),
        None => (
            pull_peak,
            argmax(hold_map, |j| j != pull_peak).unwrap_or(pull_peak),
        ),
    };
    let soft = (
        soft_argmax_at(pull_map, grid, a, window_px),
        soft_argmax_at(hold_map, grid, b, window_px),
    );
    // Each soft-argmax leans towards the other's blob when both sit on one knot, and can
    // bring a spaced pair of cells back under `lo` (21 px seen in a tier-2 trial, where the
    // jaws then collided): the cells' own centres keep the spacing.
    if best.is_some() && (soft.0.point - soft.1.point).norm() < lo {
        return (
            soft_argmax_at(pull_map, grid, a, 0.0),
            soft_argmax_at(hold_map, grid, b, 0.0),
        );
    }
    soft
}

#[cfg(test)]
mod tests {
    use super::super::tests::{GRID, blob_map, cell_px, dist};
    use super::super::{Tensor, decode, decode_channel};
    use super::*;
    use crate::perception::config::Px;

    fn pull_hold(p: &[(f64, f64, f32)], h: &[(f64, f64, f32)]) -> (Keypoint, Keypoint) {
        decode_pull_hold(&blob_map(p), &blob_map(h), GRID, 12.0)
    }

    /// Within 0.1 px (a far blob's tail moves a soft-argmax by hundredths of a pixel).
    fn near(p: Px, q: Px) -> bool {
        (p.x - q.x).hypot(p.y - q.y) < 0.1
    }

    #[test]
    fn both_maps_peaking_on_the_pull_give_the_pair_spaced_as_a_node_deletion() {
        // A model that half-confuses the roles: the pull map peaks on the true pull
        // (36, 33) and fires weakly on the hold (40, 29), 45 px away; the hold map peaks
        // on the pull too and less on the hold. Per-map peaks: one spot, the jaws collide.
        let p = [(36.0, 33.0, 0.9), (40.0, 29.0, 0.5)];
        let h = [(36.0, 33.0, 0.85), (40.0, 29.0, 0.6)];
        let (pp, ph) = (
            decode_channel(&blob_map(&p), 80, 60, 8, 12.0),
            decode_channel(&blob_map(&h), 80, 60, 8, 12.0),
        );
        assert!(near(pp.point, ph.point), "the fixture shows the bug");
        // Spaced pairs: (pull, hold) 0.9 + 0.6 beats (hold, pull) 0.5 + 0.85.
        let (kp, kh) = pull_hold(&p, &h);
        assert!(near(kp.point, cell_px(36.0, 33.0)), "{:?}", kp.point);
        assert!(near(kh.point, cell_px(40.0, 29.0)), "{:?}", kh.point);
        assert!((kp.confidence - 0.9).abs() < 1e-6 && (kh.confidence - 0.6).abs() < 1e-6);
        let d = dist(kp, kh);
        assert!((PULL_HOLD_PX.0..=PULL_HOLD_PX.1).contains(&d), "{d}");
        // `decode` uses it for channels 2 and 3.
        let ends = [
            blob_map(&[(10.0, 10.0, 1.0)]),
            blob_map(&[(60.0, 50.0, 1.0)]),
        ];
        let data = ends
            .iter()
            .chain([blob_map(&p), blob_map(&h)].iter())
            .flat_map(|m| m.iter().copied())
            .collect();
        let k = decode(&Tensor::new(vec![1, 4, 60, 80], data).unwrap(), 12.0);
        assert_eq!((k.pull, k.hold), (kp, kh));
    }

    #[test]
    fn soft_argmaxes_leaning_together_fall_back_to_the_spaced_cells() {
        // Pull and hold cells 5 apart (40 px), each map with a shoulder towards the other:
        // the soft-argmaxes lean in under the spacing.
        let p = [(20.0, 20.0, 1.0), (21.5, 20.0, 0.9)];
        let h = [(25.0, 20.0, 1.0), (23.5, 20.0, 0.9)];
        let cell = |u: usize, v: usize| v * 80 + u;
        let leaning = (
            soft_argmax_at(&blob_map(&p), GRID, cell(20, 20), 12.0),
            soft_argmax_at(&blob_map(&h), GRID, cell(25, 20), 12.0),
        );
        assert!(
            dist(leaning.0, leaning.1) < PULL_HOLD_PX.0,
            "the fixture shows the bug"
        );
        let (kp, kh) = pull_hold(&p, &h);
        assert_eq!(
            (kp.point, kh.point),
            (cell_px(20.0, 20.0), cell_px(25.0, 20.0))
        );
        assert!((kp.confidence - 1.0).abs() < 1e-6 && (kh.confidence - 1.0).abs() < 1e-6);
    }

    #[test]
    fn a_hold_too_far_or_too_near_loses_to_a_weaker_one_in_range() {
        // Hold map: a strong blob 160 px from the pull (beyond the labels' 110 px), one
        // 8 px away (under 40 px), a weak one 40 px away: only the weak one is admissible.
        let p = [(20.0, 20.0, 1.0)];
        let h = [(40.0, 20.0, 1.0), (21.0, 20.0, 0.95), (20.0, 25.0, 0.3)];
        let (kp, kh) = pull_hold(&p, &h);
        assert!(near(kp.point, cell_px(20.0, 20.0)), "{:?}", kp.point);
        assert!(
            (kh.point.y - cell_px(20.0, 25.0).y).abs() < 1.0,
            "{:?}",
            kh.point
        );
        assert!(
            (kh.point.x - cell_px(20.0, 25.0).x).abs() < 1.0,
            "{:?}",
            kh.point
        );
    }

    #[test]
    fn one_blob_flat_and_tiny_maps_still_give_two_points_without_panic() {
        // One blob in both maps: no pair of local maxima but the flat zeros is spaced,
        // so the pair is (the pull's peak, the hold map's best cell 40..110 px away).
        let b = [(40.0, 30.0, 1.0)];
        let (kp, kh) = pull_hold(&b, &b);
        assert!(near(kp.point, cell_px(40.0, 30.0)), "{:?}", kp.point);
        // The hold's cell is the first best cell ≥ 40 px away in row-major order:
        // (40, 25), 5 cells up, its value e^-12.5 (its soft-argmax is drawn towards the
        // blob, but not onto it).
        assert!((kh.confidence - (-12.5f32).exp()).abs() < 1e-9, "{kh:?}");
        assert!(dist(kp, kh) > 1.0, "{kp:?} {kh:?}");
        // Flat maps: the first cell 40 px or more along the first row (5 cells).
        let z = vec![0.0f32; 80 * 60];
        let (a, b) = decode_pull_hold(&z, &z, GRID, 12.0);
        assert_eq!((a.point, b.point), (Px::new(3.5, 3.5), Px::new(43.5, 3.5)));
        // A 2×2 map (all cells under 40 px apart): the hold map's best cell other than
        // the pull's peak (each soft-argmax window covers the whole map).
        let g = Grid {
            w: 2,
            rows: 2,
            s: 8,
        };
        let (a, b) = decode_pull_hold(&[0.9, 0.1, 0.2, 0.3], &[0.95, 0.1, 0.2, 0.6], g, 12.0);
        assert_eq!((a.confidence, b.confidence), (0.9, 0.6));
        assert_ne!(a.point, b.point);
        // A one-cell map: the same cell twice, no panic.
        let one = Grid {
            w: 1,
            rows: 1,
            s: 8,
        };
        let (a, b) = decode_pull_hold(&[0.5], &[0.5], one, 12.0);
        assert_eq!(a.point, b.point);
    }
}
