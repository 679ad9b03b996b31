//! Analytic grasp angles, the paper's baselines without LOKI (Sec. IV-B). Angles are in
//! degrees in the image frame (x right, y down), reduced to [0, 180) since a parallel
//! jaw grasp at θ and θ + 180° is the same grasp.

use image::GrayImage;
use nalgebra::{Matrix2, SymmetricEigen};

use super::config::Px;

fn wrap_180(deg: f64) -> f64 {
    let t = deg.rem_euclid(180.0);
    if t >= 180.0 { 0.0 } else { t }
}

/// Node Deletion: θ̂_pull = atan2(p̂_pull − p̂_hold), θ̂_hold = θ̂_pull + 90°.
pub fn node_deletion_angles(pull: Px, hold: Px) -> (f64, f64) {
    let d = pull - hold;
    let pull_deg = wrap_180(d.y.atan2(d.x).to_degrees());
    (pull_deg, wrap_180(pull_deg + 90.0))
}

/// LOKI refines p̂_pull and p̂_hold one window at a time, so both can recentre onto one
/// strand (seen 1 px apart at a tier-2 crossing) although HULK's pair was spaced
/// ([`super::hulk::PULL_HOLD_PX`]): the jaws would then close on one spot (failure A).
/// When the refined points are under `min_px` apart, the one LOKI moved further goes back
/// to HULK's point; if they are still too close, both do. Returns the positions to grasp.
pub fn keep_pull_hold_apart(raw: [Px; 2], refined: [Px; 2], min_px: f64) -> [Px; 2] {
    let apart = |p: [Px; 2]| (p[0] - p[1]).norm() >= min_px;
    if apart(refined) {
        return refined;
    }
    let moved = |i: usize| (refined[i] - raw[i]).norm();
    let one_back = if moved(0) >= moved(1) {
        [raw[0], refined[1]]
    } else {
        [refined[0], raw[1]]
    };
    if apart(one_back) { one_back } else { raw }
}

/// Reidemeister: the angle between (1, 0) and the vector orthogonal to the first
/// principal component of the cable pixels of `mask` (255 = cable) in the square of
/// half-size `radius` around `p`. `None` when fewer than 2 cable pixels are there.
pub fn reidemeister_angle(mask: &GrayImage, p: Px, radius: u32) -> Option<f64> {
    let (w, h) = mask.dimensions();
    let r = f64::from(radius);
    let lo = |v: f64| (v - r).round().max(0.0) as u32;
    let hi = |v: f64, size: u32| ((v + r).round().max(0.0) as u32).min(size.saturating_sub(1));
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for y in lo(p.y)..=hi(p.y, h) {
        for x in lo(p.x)..=hi(p.x, w) {
            if x < w && y < h && mask.get_pixel(x, y).0[0] != 0 {
                pts.push((f64::from(x), f64::from(y)));
            }
        }
    }
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = pts.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (mx / n, my / n);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in &pts {
        let (dx, dy) = (x - mx, y - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let eig = SymmetricEigen::new(Matrix2::new(sxx, sxy, sxy, syy) / n);
    let first = if eig.eigenvalues[0] >= eig.eigenvalues[1] {
        0
    } else {
        1
    };
    let v = eig.eigenvectors.column(first);
    // Orthogonal to the principal axis: rotate by 90°.
    let (ox, oy) = (-v[1], v[0]);
    Some(wrap_180(oy.atan2(ox).to_degrees()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    #[test]
    fn node_deletion_angles_follow_the_pull_vector() {
        let (p, h) = node_deletion_angles(Px::new(110.0, 110.0), Px::new(100.0, 100.0));
        assert!((p - 45.0).abs() < 1e-9 && (h - 135.0).abs() < 1e-9);
        let (p, h) = node_deletion_angles(Px::new(90.0, 100.0), Px::new(100.0, 100.0));
        assert!(p.abs() < 1e-9 && (h - 90.0).abs() < 1e-9);
        let (p, h) = node_deletion_angles(Px::new(100.0, 90.0), Px::new(100.0, 100.0));
        assert!((p - 90.0).abs() < 1e-9 && h.abs() < 1e-9);
    }

    #[test]
    fn refined_pull_and_hold_are_kept_apart() {
        let raw = [Px::new(100.0, 100.0), Px::new(130.0, 100.0)];
        // Spaced refinements are kept as LOKI gave them.
        let spaced = [Px::new(104.0, 102.0), Px::new(127.0, 99.0)];
        assert_eq!(keep_pull_hold_apart(raw, spaced, 20.0), spaced);
        // Hold jumped onto pull's strand (1 px apart): hold, the one that moved further,
        // goes back to HULK's point; pull keeps its refinement.
        let merged = [Px::new(108.0, 100.0), Px::new(109.0, 100.0)];
        assert_eq!(
            keep_pull_hold_apart(raw, merged, 20.0),
            [Px::new(108.0, 100.0), raw[1]]
        );
        // Pull moved further: pull goes back.
        let merged = [Px::new(121.0, 100.0), Px::new(122.0, 100.0)];
        assert_eq!(
            keep_pull_hold_apart(raw, merged, 20.0),
            [raw[0], Px::new(122.0, 100.0)]
        );
        // Both met in the middle and one revert is not enough: both go back.
        let middle = [Px::new(114.0, 100.0), Px::new(115.0, 100.0)];
        assert_eq!(keep_pull_hold_apart(raw, middle, 20.0), raw);
    }

    #[test]
    fn reidemeister_grasp_is_orthogonal_to_the_strand() {
        // A horizontal strand: grasp at 90°. A 45° strand (down-right): grasp at 135°.
        let horiz = GrayImage::from_fn(100, 100, |_, y| {
            Luma([if (48..=52).contains(&y) { 255 } else { 0 }])
        });
        let a = reidemeister_angle(&horiz, Px::new(50.0, 50.0), 20).unwrap();
        assert!((a - 90.0).abs() < 1e-6, "{a}");
        let diag = GrayImage::from_fn(100, 100, |x, y| {
            Luma([if (i64::from(x) - i64::from(y)).abs() <= 2 {
                255
            } else {
                0
            }])
        });
        let a = reidemeister_angle(&diag, Px::new(50.0, 50.0), 20).unwrap();
        assert!((a - 135.0).abs() < 1e-6, "{a}");
        let empty = GrayImage::new(100, 100);
        assert_eq!(reidemeister_angle(&empty, Px::new(50.0, 50.0), 20), None);
        // A crop hanging off the corner is clipped, not a panic.
        assert!(reidemeister_angle(&diag, Px::new(0.0, 0.0), 20).is_some());
    }
}
