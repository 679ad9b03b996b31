//! Oracle perception: what perfect HULK, LOKI and SPiDERMan networks would answer,
//! computed from the HIL world's ground truth instead of the image.
//!
//! - HULK: the endpoints and BRUCE's pull/hold points (`untangle_hil::oracle::bruce`),
//!   optionally with seeded Gaussian pixel noise.
//! - LOKI: the strand seen at a pixel (the topmost one within a cable width, else the
//!   nearest), its centre line point and the grasp angle across it, 90° + β (Sec. V-A).
//! - SPiDERMan: d(I1, I2) = density(I1) > density(I2) with the world's scalar density
//!   (`untangle_hil::density`); `untangled` = at most one crossing and no knot.
//!
//! The contour analytics (p̂_c, Eq. 5, Eq. 6) are analytic in the paper and stay on the
//! rendered image in every mode.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use untangle_hil::camera::Camera;
use untangle_hil::topology::{GroundTruth, Projection};
use untangle_hil::world::World;

use crate::perception::Px;

/// The generated cables' segment length (m): they keep the default node spacing, and
/// tight knots get more nodes rather than longer segments.
pub fn default_segment_m() -> f64 {
    let c = untangle_hil::world::WorldParams::default().cable;
    c.length / (c.nodes - 1) as f64
}

/// The ground truth one decision reads.
pub struct Truth {
    pub labels: GroundTruth,
    pub projection: Projection,
}

impl Truth {
    /// `None` when a cable node is behind the camera (never on the default rig).
    pub fn of(world: &World, camera: &Camera) -> Option<Truth> {
        Some(Truth {
            labels: GroundTruth::of(world, camera).ok()?,
            projection: Projection::new(world.cable_points(), world.cable_radius(), camera)?,
        })
    }
}

/// A refined grasp: the strand's centre-line point and the angle across it (deg, [0, 180)).
pub fn refine(proj: &Projection, p: Px) -> (Px, f64) {
    let mut top: Option<(f64, Px, f64)> = None; // (depth, point, strand angle)
    let mut nearest: Option<(f64, Px, f64)> = None; // (distance, point, strand angle)
    // Strands whose image covers p: LOKI recentres "along the cable width" (Sec. V-A) on
    // the strand seen at the keypoint. A wider reach (1.5 radii) let it jump onto a
    // neighbour passing on top and grasp at that crossing (failure A: 3 of 3 HL trials).
    let reach = proj.radius_px;
    for i in 0..proj.px.len().saturating_sub(1) {
        let (a, b) = (proj.px[i], proj.px[i + 1]);
        let ab = b - a;
        let t = ((p - a).dot(&ab) / ab.norm_squared().max(1e-12)).clamp(0.0, 1.0);
        let q = a + ab * t;
        let d = (q - p).norm();
        let beta = ab.y.atan2(ab.x).to_degrees();
        let depth = proj.depth[i] + (proj.depth[i + 1] - proj.depth[i]) * t;
        if d <= reach && top.is_none_or(|(best, _, _)| depth < best) {
            top = Some((depth, q, beta));
        }
        if nearest.is_none_or(|(best, _, _)| d < best) {
            nearest = Some((d, q, beta));
        }
    }
    let (q, beta) = top
        .map(|(_, q, b)| (q, b))
        .or(nearest.map(|(_, q, b)| (q, b)))
        .unwrap_or((p, 0.0));
    (q, (beta + 90.0).rem_euclid(180.0))
}

/// Seeded isotropic Gaussian pixel noise of standard deviation `sigma` (Box–Muller).
pub fn jitter(p: Px, sigma: f64, rng: &mut ChaCha8Rng) -> Px {
    if sigma <= 0.0 {
        return p;
    }
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random::<f64>();
    let r = sigma * (-2.0 * u1.ln()).sqrt();
    let a = std::f64::consts::TAU * u2;
    Px::new(p.x + r * a.cos(), p.y + r * a.sin())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn line(points: &[(f64, f64, f64)]) -> Projection {
        Projection {
            px: points.iter().map(|p| Px::new(p.0, p.1)).collect(),
            depth: points.iter().map(|p| p.2).collect(),
            radius_px: 6.0,
            px_per_m: 2667.0,
        }
    }

    #[test]
    fn refine_recentres_onto_the_top_strand_and_grasps_across_it() {
        // A horizontal strand at depth 0.40 and a vertical one above it (depth 0.39).
        let mut pts = vec![
            (100.0, 200.0, 0.40),
            (200.0, 200.0, 0.40),
            (300.0, 200.0, 0.40),
        ];
        pts.extend([
            (200.0, 300.0, 0.39),
            (200.0, 200.0, 0.39),
            (200.0, 100.0, 0.39),
        ]);
        let proj = line(&pts);
        // Near the crossing: the vertical (upper) strand wins; its angle is 90°, so the
        // grasp closes across it at 0° (mod 180).
        let (q, th) = refine(&proj, Px::new(203.0, 204.0));
        assert!((q.x - 200.0).abs() < 1e-9 && (q.y - 204.0).abs() < 1e-9);
        assert!(th.abs() < 1e-9 || (th - 180.0).abs() < 1e-9, "{th}");
        // Far from the vertical strand: the horizontal one, grasped at 90°.
        let (q, th) = refine(&proj, Px::new(130.0, 196.0));
        assert!((q - Px::new(130.0, 200.0)).norm() < 1e-9);
        assert!((th - 90.0).abs() < 1e-9);
    }

    #[test]
    fn jitter_is_seeded_and_zero_sigma_is_exact() {
        let p = Px::new(10.0, 20.0);
        let mut a = ChaCha8Rng::seed_from_u64(3);
        let mut b = ChaCha8Rng::seed_from_u64(3);
        assert_eq!(jitter(p, 2.0, &mut a), jitter(p, 2.0, &mut b));
        assert_eq!(jitter(p, 0.0, &mut a), p);
        // The spread is about sigma.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let n = 2000;
        let ms: f64 = (0..n)
            .map(|_| (jitter(p, 3.0, &mut rng) - p).norm_squared())
            .sum::<f64>()
            / n as f64;
        assert!((ms / 2.0).sqrt() > 2.7 && (ms / 2.0).sqrt() < 3.3, "{ms}");
    }
}
