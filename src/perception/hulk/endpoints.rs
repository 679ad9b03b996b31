//! HULK's two endpoints from its left and right heatmaps, always two distinct points
//! (Sec. IV-B; the rule is [`decode_endpoints`]'s).

use super::{Grid, Keypoint, soft_argmax_at};

/// Candidate endpoint peaks kept per map: the strongest local maxima.
const ENDPOINT_CANDIDATES: usize = 8;

/// The two endpoints p̂_l, p̂_r from the left and right maps (Sec. IV-B: "the means of
/// the four heatmap outputs"), always two distinct points.
///
/// The shipped HULK fires on both ends in both maps (it cannot tell left from right:
/// the label is a pixel-x comparison, the network is nearly translation-equivariant),
/// so taking each map's own peak put both endpoints on the stronger end in about half
/// of the held-out scenes and both arms went to one spot. The rule:
/// 1. candidates: the [`ENDPOINT_CANDIDATES`] strongest local maxima of each map (a
///    cell ≥ its 8 neighbours; ties in row-major order);
/// 2. the pair (a of the left map, b of the right map) whose cell centres are at least
///    `2·window_px` apart (the two soft-argmax windows are disjoint) with the largest
///    h_l(a) + h_r(b), the first such pair in candidate order on a tie; if no pair of
///    candidates is that far apart, a = the left map's peak and b = the right map's
///    best cell that far from a (a = b only on a map smaller than the separation);
/// 3. each point is the soft-argmax of its own map around its cell, as pull and hold
///    are decoded around their peaks;
/// 4. left/right are then assigned by pixel x, as the paper and our labels define them:
///    the point with the smaller x is p̂_l (on equal x, the left map's point). Each
///    keeps its own map's value at its cell as confidence.
pub(super) fn decode_endpoints(
    left_map: &[f32],
    right_map: &[f32],
    grid: Grid,
    window_px: f64,
) -> (Keypoint, Keypoint) {
    let sep = 2.0 * window_px;
    let (ca, cb) = (local_maxima(left_map, grid), local_maxima(right_map, grid));
    let mut best: Option<(f32, usize, usize)> = None;
    for &a in &ca {
        for &b in &cb {
            let score = left_map[a] + right_map[b];
            if grid.dist_px(a, b) >= sep && best.is_none_or(|(s, _, _)| score > s) {
                best = Some((score, a, b));
            }
        }
    }
    let (a, b) = match best {
        Some((_, a, b)) => (a, b),
        None => {
            let a = argmax(left_map, |_| true).unwrap_or(0);
            let b = argmax(right_map, |j| grid.dist_px(a, j) >= sep).unwrap_or(a);
            (a, b)
        }
    };
    let ka = soft_argmax_at(left_map, grid, a, window_px);
    let kb = soft_argmax_at(right_map, grid, b, window_px);
    if kb.point.x < ka.point.x {
        (kb, ka)
    } else {
        (ka, kb)
    }
}

/// The strongest [`ENDPOINT_CANDIDATES`] local maxima of a map (cell indices, strongest
/// first, ties in row-major order). A NaN cell is never a maximum.
pub(super) fn local_maxima(h: &[f32], g: Grid) -> Vec<usize> {
    let mut found: Vec<usize> = (0..h.len())
        .filter(|&i| {
            let (u, v) = (i % g.w, i / g.w);
            let (u0, u1) = (u.saturating_sub(1), (u + 1).min(g.w - 1));
            let (v0, v1) = (v.saturating_sub(1), (v + 1).min(g.rows - 1));
            (v0..=v1).all(|vv| (u0..=u1).all(|uu| h[i] >= h[vv * g.w + uu]))
        })
        .collect();
    // Stable: equal values keep their row-major order.
    found.sort_by(|&i, &j| h[j].total_cmp(&h[i]));
    found.truncate(ENDPOINT_CANDIDATES);
    found
}

/// The first cell of largest value among those `keep` accepts (None if it accepts none).
pub(super) fn argmax(h: &[f32], keep: impl Fn(usize) -> bool) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, &v) in h.iter().enumerate() {
        if keep(i) && best.is_none_or(|b| v > h[b]) {
            best = Some(i);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::super::tests::{GRID, blob_map, cell_px, dist};
    use super::super::{Tensor, decode, decode_channel};
    use super::*;
    use crate::perception::config::Px;

    fn endpoints(l: &[(f64, f64, f32)], r: &[(f64, f64, f32)]) -> (Keypoint, Keypoint) {
        decode_endpoints(&blob_map(l), &blob_map(r), GRID, 12.0)
    }

    fn near(p: Px, q: Px) -> bool {
        (p.x - q.x).hypot(p.y - q.y) < 1e-6
    }

    fn stack(maps: [&[(f64, f64, f32)]; 4]) -> Tensor {
        let data = maps.iter().flat_map(|b| blob_map(b)).collect();
        Tensor::new(vec![1, 4, 60, 80], data).unwrap()
    }

    #[test]
    fn both_maps_firing_on_the_same_stronger_end_still_give_two_endpoints_by_x() {
        // The shipped model's failure (tier-1 seeds): both maps peak on the end at cell
        // (50, 20) and fire more weakly on the other end at (33, 38). Per-map peaks put
        // both endpoints on (50, 20); the pairing takes one of each, left by pixel x.
        let l = [(50.0, 20.0, 0.92), (33.0, 38.0, 0.85)];
        let r = [(50.0, 20.0, 0.94), (33.0, 38.0, 0.88)];
        let (pl, pr) = (
            decode_channel(&blob_map(&l), 80, 60, 8, 12.0),
            decode_channel(&blob_map(&r), 80, 60, 8, 12.0),
        );
        assert!(near(pl.point, pr.point), "the fixture shows the bug");
        let (kl, kr) = endpoints(&l, &r);
        assert!(near(kl.point, cell_px(33.0, 38.0)), "{:?}", kl.point);
        assert!(near(kr.point, cell_px(50.0, 20.0)), "{:?}", kr.point);
        // The pair is (left map at (50, 20), right map at (33, 38)): 0.92 + 0.88 beats
        // 0.85 + 0.94; each point keeps the value of the map it came from.
        assert!((kl.confidence - 0.88).abs() < 1e-6 && (kr.confidence - 0.92).abs() < 1e-6);
        // `decode` uses it; pull and hold are decoded from their own maps (the pull at
        // (45, 23), the hold map's best blob (50, 20) 47 px away).
        let k = decode(&stack([&l, &r, &[(45.0, 23.0, 0.7)], &l]), 12.0);
        assert_eq!((k.left, k.right), (kl, kr));
        assert!(
            near(k.pull.point, cell_px(45.0, 23.0)),
            "{:?}",
            k.pull.point
        );
        assert!(
            (k.hold.point.x - cell_px(50.0, 20.0).x).abs() < 1.0,
            "{:?}",
            k.hold
        );
        assert!(
            (k.hold.point.y - cell_px(50.0, 20.0).y).abs() < 1.0,
            "{:?}",
            k.hold
        );
    }

    #[test]
    fn the_best_pair_beats_a_blob_both_maps_share_and_labels_follow_pixel_x() {
        // A model that does tell the ends apart, with a crossing both maps half-believe
        // at (40, 30) (0.6 + 0.6 on one cell beats either end's 1.0 + 0 in a summed
        // map): the pair of distinct cells with the largest sum is the two ends.
        let l = [(60.0, 10.0, 1.0), (40.0, 30.0, 0.6)];
        let r = [(10.0, 50.0, 1.0), (40.0, 30.0, 0.6)];
        let (kl, kr) = endpoints(&l, &r);
        // The left map's end has the larger x: it becomes p̂_r.
        assert!(near(kl.point, cell_px(10.0, 50.0)), "{:?}", kl.point);
        assert!(near(kr.point, cell_px(60.0, 10.0)), "{:?}", kr.point);
        assert_eq!((kl.confidence, kr.confidence), (1.0, 1.0));
    }

    #[test]
    fn endpoints_closer_than_two_windows_are_never_both_taken() {
        // The left map has two peaks 16 px apart (< 2·12 px); the right map's strongest
        // cell is one of them. The only admissible pairs use the right map's far blob.
        let l = [(20.0, 20.0, 1.0), (22.0, 20.0, 0.9)];
        let r = [(22.0, 20.0, 1.0), (60.0, 40.0, 0.5)];
        let (kl, kr) = endpoints(&l, &r);
        assert!(dist(kl, kr) >= 24.0, "{kl:?} {kr:?}");
        assert!(near(kr.point, cell_px(60.0, 40.0)), "{:?}", kr.point);
        // The left map's stronger peak, pulled a little by its neighbour.
        assert!(
            (kl.point.x - cell_px(20.0, 20.0).x).abs() < 4.0,
            "{:?}",
            kl.point
        );
        assert!((kl.point.y - cell_px(20.0, 20.0).y).abs() < 1e-6);
    }

    #[test]
    fn one_blob_in_both_maps_still_gives_two_points_apart() {
        // Both ends under one blob (or one out of view): no candidate pair is 24 px
        // apart, so the right map's best cell outside the left peak's disk is taken.
        let l = [(40.0, 30.0, 1.0)];
        let (kl, kr) = endpoints(&l, &l);
        assert!(dist(kl, kr) > 12.0, "{kl:?} {kr:?}");
        // Flat (all-zero) maps: still two cells, the second 3 cells (24 px) along.
        let z = vec![0.0f32; 80 * 60];
        let (a, b) = decode_endpoints(&z, &z, GRID, 12.0);
        assert_eq!((a.point, b.point), (Px::new(3.5, 3.5), Px::new(27.5, 3.5)));
        // A map smaller than the separation: the same cell twice, no panic.
        let tiny = vec![0.5f32; 2 * 2];
        let g = Grid {
            w: 2,
            rows: 2,
            s: 8,
        };
        let (a, b) = decode_endpoints(&tiny, &tiny, g, 12.0);
        assert_eq!(a.point, b.point);
    }
}
