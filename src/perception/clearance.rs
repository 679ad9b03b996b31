//! Grasp clearance in the image: BRUCE's rule for the learned grasps.
//!
//! BRUCE (`hil/src/oracle.rs`) grasps a few cable widths from the crossing, at the offset
//! with the most clearance from other strands, so a jaw closes on one strand. HULK and
//! LOKI learn where to grasp but carry no such rule, and in the closed loop most failed
//! Node Deletions are a jaw that closed on two strands (docs/closed-loop.md). In the
//! flight logs those jaws' closing lines mostly cross a run of cable wider than one
//! strand (median 27 px against 14 px for clean closes): two strands side by side, or a
//! crossing. This module finds such a jaw a point on its own strand, within a few mm,
//! where the line crosses one strand and the fingers land clearest of other cable.
//! Measured in the loop it is not better (51 against 58 of 96 trials), so `untangle sim`
//! runs it only with `--grasp-clearance PX`; most two-strand closes take cable that was
//! not under the jaw in the picture at all (docs/closed-loop.md).
//!
//! Geometry, in the jaw frame at the grasp angle θ (the closing axis `a`; the strand runs
//! along `b`, across it): the fingers close along `a` and sit on both sides of the strand.
//! The *zone* is the rectangle the open fingers sweep plus a margin. Cable in the zone
//! outside the strand's own band (|u| ≤ half the cable width plus a tolerance) is another
//! strand the fingers would push into the gap or close on. A point whose own run along
//! `a` is much wider than the cable (two strands side by side, or a crossing) is no
//! place to grasp at all.

use image::GrayImage;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::config::Px;

/// The clearance check's geometry (px in the frame) and how far it may move a grasp.
/// Defaults: the HIL camera (2.67 px/mm), a 5 mm cable and the jaw as the Node Deletion
/// opens it (8.9 mm between the tips, 1.5 mm fingers, 4 mm wide).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClearanceConfig {
    /// Farthest a grasp moves along its strand, each way (px).
    pub reach_px: f64,
    /// Step of the search along the strand (px).
    pub step_px: f64,
    /// The cable's width in the image (px).
    pub cable_width_px: f64,
    /// Half-length of the zone along the closing axis: half the opening, the finger
    /// thickness and a margin (px).
    pub zone_half_length_px: f64,
    /// Half-width of the zone across the closing axis: half the finger width and the
    /// cable's radius (px).
    pub zone_half_width_px: f64,
    /// A run wider than this many cable widths is two strands or a crossing.
    pub max_run_widths: f64,
    /// Crowding a move must buy per px moved (the learned point is the default).
    pub cost_per_px: f64,
    /// Least gain in crowding before a grasp moves at all.
    pub min_gain: f64,
}

impl Default for ClearanceConfig {
    fn default() -> Self {
        let px_per_mm = 400.0 / 150.0;
        Self {
            reach_px: 12.0,
            step_px: 3.0,
            cable_width_px: 5.0 * px_per_mm,
            zone_half_length_px: (4.45 + 1.5 + 2.0) * px_per_mm,
            zone_half_width_px: (2.0 + 2.5) * px_per_mm,
            max_run_widths: 1.4,
            cost_per_px: 0.004,
            min_gain: 0.02,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ClearanceConfigError {
    #[error("grasp clearance: {field} must be finite and in {range}, got {value}")]
    OutOfRange {
        field: &'static str,
        range: &'static str,
        value: f64,
    },
}

impl ClearanceConfig {
    /// Refuses values that would make the walk meaningless or endless.
    pub fn validate(&self) -> Result<(), ClearanceConfigError> {
        let check = |field, value: f64, lo: f64, hi: f64, range| {
            if value.is_finite() && (lo..=hi).contains(&value) {
                Ok(())
            } else {
                Err(ClearanceConfigError::OutOfRange {
                    field,
                    range,
                    value,
                })
            }
        };
        check("reach_px", self.reach_px, 0.0, 100.0, "[0, 100]")?;
        check("step_px", self.step_px, 0.5, 50.0, "[0.5, 50]")?;
        check(
            "cable_width_px",
            self.cable_width_px,
            1.0,
            100.0,
            "[1, 100]",
        )?;
        check(
            "zone_half_length_px",
            self.zone_half_length_px,
            1.0,
            200.0,
            "[1, 200]",
        )?;
        check(
            "zone_half_width_px",
            self.zone_half_width_px,
            1.0,
            200.0,
            "[1, 200]",
        )?;
        check("max_run_widths", self.max_run_widths, 1.0, 10.0, "[1, 10]")?;
        check("cost_per_px", self.cost_per_px, 0.0, 1.0, "[0, 1]")?;
        check("min_gain", self.min_gain, 0.0, 1.0, "[0, 1]")
    }
}

/// Where a grasp ended up and why.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slide {
    pub point: Px,
    /// How far the grasp moved (px; 0 when it stayed).
    pub moved_px: f64,
    /// Crowding at the learned point and at the chosen one (1 = no place to grasp).
    pub crowding_before: f64,
    pub crowding_after: f64,
}

/// Whether a run `width` px long along the closing axis is one strand: not a speck or a
/// grazed edge (under half the cable's width), not two strands or a crossing.
fn one_strand(width: f64, cfg: &ClearanceConfig) -> bool {
    (0.5 * cfg.cable_width_px..=cfg.max_run_widths * cfg.cable_width_px).contains(&width)
}

/// The jaw frame at grasp angle `theta_deg`: closing axis `a`, strand direction `b`.
fn axes(theta_deg: f64) -> (Vector2<f64>, Vector2<f64>) {
    let (s, c) = theta_deg.to_radians().sin_cos();
    (Vector2::new(c, s), Vector2::new(-s, c))
}

fn is_cable(mask: &GrayImage, p: Px) -> bool {
    let (x, y) = (p.x.round(), p.y.round());
    if !(x >= 0.0 && y >= 0.0 && x < f64::from(mask.width()) && y < f64::from(mask.height())) {
        return false;
    }
    mask.get_pixel(x as u32, y as u32).0[0] != 0
}

/// The cable run along `a` through `q` nearest to it, within the cable's width of `q`:
/// (its midpoint, its length in px). `None` when no cable is that close.
fn run_through(
    mask: &GrayImage,
    q: Px,
    a: Vector2<f64>,
    cfg: &ClearanceConfig,
) -> Option<(Px, f64)> {
    // Far enough to measure a run a few cable widths long.
    let reach = (2.0 * cfg.max_run_widths * cfg.cable_width_px).ceil() as i64;
    let on = |t: i64| is_cable(mask, q + a * t as f64);
    let near = (0.5 * cfg.cable_width_px).ceil() as i64;
    let seed = (0..=near).flat_map(|d| [d, -d]).find(|&t| on(t))?;
    let (mut lo, mut hi) = (seed, seed);
    while lo > -reach && on(lo - 1) {
        lo -= 1;
    }
    while hi < reach && on(hi + 1) {
        hi += 1;
    }
    Some((q + a * (0.5 * (lo + hi) as f64), (hi - lo + 1) as f64))
}

/// How crowded the jaw's zone at `p` is: the share of its samples that are cable outside
/// the strand's own band, or 1 when `p` is on no single strand.
pub fn crowding(mask: &GrayImage, p: Px, theta_deg: f64, cfg: &ClearanceConfig) -> f64 {
    let (a, b) = axes(theta_deg);
    match run_through(mask, p, a, cfg) {
        Some((_, width)) if one_strand(width, cfg) => {}
        _ => return 1.0,
    }
    let band = 0.5 * cfg.cable_width_px + 2.0;
    // About one sample per px along the closing axis and every 2 px across it.
    let nu = (2.0 * cfg.zone_half_length_px).round().max(2.0) as i32;
    let nv = cfg.zone_half_width_px.round().max(2.0) as i32;
    let mut hits = 0u32;
    for i in 0..=nu {
        let u =
            -cfg.zone_half_length_px + 2.0 * cfg.zone_half_length_px * f64::from(i) / f64::from(nu);
        if u.abs() <= band {
            continue;
        }
        for j in 0..=nv {
            let v = -cfg.zone_half_width_px
                + 2.0 * cfg.zone_half_width_px * f64::from(j) / f64::from(nv);
            hits += u32::from(is_cable(mask, p + a * u + b * v));
        }
    }
    f64::from(hits) / f64::from((nu + 1) * (nv + 1))
}

/// Whether the jaw at `p` needs a better place: `p` is off the cable, or its closing
/// line crosses no single strand there (a run wider than one strand: two side by side,
/// or a crossing).
pub fn straddles(mask: &GrayImage, p: Px, theta_deg: f64, cfg: &ClearanceConfig) -> bool {
    let (a, _) = axes(theta_deg);
    !is_cable(mask, p) || run_through(mask, p, a, cfg).is_none_or(|(_, w)| !one_strand(w, cfg))
}

/// Where the jaw at `p` and angle `theta_deg` should close. A jaw whose closing line
/// crosses one strand ([`straddles`] is false) stays: LOKI placed it. Otherwise the
/// candidates are the midpoints of single-strand runs along the closing axis, up to
/// `reach_px` along the strand and within three quarters of a cable width across it (its
/// own strand, not the next), and the one with the least crowding plus `cost_per_px`
/// per px moved is taken, if it beats the learned point by `min_gain`. With
/// `keep_from = (q, d)` only points at least `d` px from `q` count (the other jaw).
pub fn clearest(
    mask: &GrayImage,
    p: Px,
    theta_deg: f64,
    keep_from: Option<(Px, f64)>,
    cfg: &ClearanceConfig,
) -> Slide {
    let (a, b) = axes(theta_deg);
    let before = crowding(mask, p, theta_deg, cfg);
    let mut best = Slide {
        point: p,
        moved_px: 0.0,
        crowding_before: before,
        crowding_after: before,
    };
    if !straddles(mask, p, theta_deg, cfg) {
        return best;
    }
    let far_enough = |q: Px| keep_from.is_none_or(|(o, d)| (q - o).norm() >= d);
    let across = 0.75 * cfg.cable_width_px;
    let steps = (cfg.reach_px / cfg.step_px).floor() as i32;
    let mut best_cost = before - cfg.min_gain;
    for i in -steps..=steps {
        let along = p + b * (f64::from(i) * cfg.step_px);
        // Across the strand in 2 px steps, nearest first.
        let offsets = (0..=(across / 2.0) as i32)
            .flat_map(|k| [k, -k])
            .map(|k| 2.0 * f64::from(k));
        for s in offsets {
            let Some((mid, width)) = run_through(mask, along + a * s, a, cfg) else {
                continue;
            };
            if !one_strand(width, cfg) || (mid - along).norm() > across || !far_enough(mid) {
                continue;
            }
            let moved = (mid - p).norm();
            let c = crowding(mask, mid, theta_deg, cfg);
            if c + cfg.cost_per_px * moved < best_cost {
                best_cost = c + cfg.cost_per_px * moved;
                best = Slide {
                    point: mid,
                    moved_px: moved,
                    crowding_before: before,
                    crowding_after: c,
                };
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    /// A mask with horizontal strands: each (y centre, x from, x to), 13 px wide.
    fn strands(rows: &[(f64, f64, f64)]) -> GrayImage {
        GrayImage::from_fn(200, 120, |x, y| {
            let (x, y) = (f64::from(x), f64::from(y));
            let on = rows
                .iter()
                .any(|&(c, a, b)| (y - c).abs() <= 6.5 && x >= a && x <= b);
            Luma([if on { 255 } else { 0 }])
        })
    }

    #[test]
    fn a_jaw_across_one_strand_stays() {
        let m = strands(&[(60.0, 0.0, 199.0)]);
        let cfg = ClearanceConfig::default();
        // Closing axis vertical (θ = 90°): across the horizontal strand.
        assert_eq!(crowding(&m, Px::new(100.0, 60.0), 90.0, &cfg), 0.0);
        assert!(!straddles(&m, Px::new(100.0, 62.0), 90.0, &cfg));
        let s = clearest(&m, Px::new(100.0, 62.0), 90.0, None, &cfg);
        assert_eq!(s.point, Px::new(100.0, 62.0));
        assert_eq!(s.moved_px, 0.0);
    }

    #[test]
    fn a_jaw_on_two_touching_strands_moves_along_its_strand_to_where_it_is_alone() {
        // Strand A at y = 60 and strand B at y = 73 touch (one 26 px run) up to x = 100;
        // right of it A is alone. A jaw across the pair moves right onto A.
        let m = strands(&[(60.0, 0.0, 199.0), (73.0, 0.0, 100.0)]);
        let cfg = ClearanceConfig::default();
        let p = Px::new(95.0, 66.0);
        assert!(straddles(&m, p, 90.0, &cfg));
        assert_eq!(crowding(&m, p, 90.0, &cfg), 1.0);
        let s = clearest(&m, p, 90.0, None, &cfg);
        assert!(s.point.x > 100.0 && (s.point.y - 60.0).abs() < 1.5, "{s:?}");
        assert!(s.moved_px <= cfg.reach_px + cfg.cable_width_px, "{s:?}");
        assert!(s.crowding_after < 0.2, "{s:?}");
    }

    #[test]
    fn the_move_keeps_away_from_the_other_jaw() {
        let m = strands(&[(60.0, 0.0, 199.0), (73.0, 0.0, 100.0)]);
        let cfg = ClearanceConfig::default();
        // The other jaw waits right of the pair: only points 25 px from it count, and
        // every single-strand point in reach is nearer, so the grasp stays.
        let p = Px::new(95.0, 66.0);
        let s = clearest(&m, p, 90.0, Some((Px::new(115.0, 60.0), 25.0)), &cfg);
        assert_eq!(s.point, p, "{s:?}");
    }

    #[test]
    fn a_jaw_in_the_gap_between_two_strands_moves_onto_one() {
        // 7 px of table between strands at y = 60 and y = 80: a jaw centred in the gap
        // would close on both.
        let m = strands(&[(60.0, 0.0, 199.0), (80.0, 0.0, 199.0)]);
        let cfg = ClearanceConfig::default();
        let p = Px::new(100.0, 70.0);
        assert!(straddles(&m, p, 90.0, &cfg));
        let s = clearest(&m, p, 90.0, None, &cfg);
        let on_one = (s.point.y - 60.0).abs() < 1.5 || (s.point.y - 80.0).abs() < 1.5;
        assert!(on_one && s.crowding_after < s.crowding_before, "{s:?}");
    }

    #[test]
    fn a_speck_beside_the_pair_is_no_strand_to_move_to() {
        // The pair of touching strands everywhere, and a speck of cable 8 px above it: a
        // candidate line off the cable finds the speck first, but its 1 px run is no
        // strand, so the jaw stays rather than move onto it.
        let mut m = strands(&[(60.0, 0.0, 199.0), (73.0, 0.0, 199.0)]);
        for (x, y) in [(100, 46), (101, 46)] {
            m.put_pixel(x, y, Luma([255]));
        }
        let cfg = ClearanceConfig::default();
        let p = Px::new(100.0, 56.0);
        assert!(straddles(&m, p, 90.0, &cfg));
        let s = clearest(&m, p, 90.0, None, &cfg);
        assert_eq!(s.point, p, "{s:?}");
        assert_eq!(crowding(&m, Px::new(100.0, 46.0), 90.0, &cfg), 1.0);
    }

    #[test]
    fn far_off_the_cable_the_grasp_stays_where_it_was() {
        let m = strands(&[(60.0, 0.0, 199.0)]);
        let cfg = ClearanceConfig::default();
        let s = clearest(&m, Px::new(100.0, 20.0), 90.0, None, &cfg);
        assert_eq!(s.point, Px::new(100.0, 20.0));
        assert_eq!(s.crowding_before, 1.0);
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let cfg = ClearanceConfig {
            step_px: 0.0,
            ..ClearanceConfig::default()
        };
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("step_px"), "{e}");
        let cfg = ClearanceConfig {
            reach_px: f64::NAN,
            ..ClearanceConfig::default()
        };
        assert!(cfg.validate().is_err());
        assert!(ClearanceConfig::default().validate().is_ok());
    }
}
