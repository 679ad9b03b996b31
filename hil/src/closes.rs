//! Every jaw close as the world saw it: the cable and both jaws when a jaw's fingers began
//! to close, and again when they caught the cable.
//!
//! The host's flight log records the cable only when a picture is taken, with both arms
//! at home, and the referee only names the strands a jaw ended up holding. Whether a jaw
//! that closed on two strands landed away from its grasp point, or the cable moved under
//! it (pushed by its own fingers on the way down, or by the other arm) needs the world at
//! the close itself; this is that record.

use crate::cable::gripper::JawPose;
use crate::world::{Arm, World};
use nalgebra::Point3;
use serde::Serialize;

/// Which moment of a close a [`CloseSnapshot`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClosePhase {
    /// The jaw's opening shrank after a frame in which it did not (the fingers start to
    /// close).
    Began,
    /// The jaw first held cable (the gap reached the strands between the fingers).
    Caught,
}

/// The world at one moment of one jaw's close.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CloseSnapshot {
    /// The jaw that is closing.
    pub arm: Arm,
    pub phase: ClosePhase,
    /// World time (s).
    pub t: f64,
    /// Both jaws (left, right) as they were.
    pub jaws: [JawPose; 2],
    /// The first and last node of each strand the jaw holds (empty when it began).
    pub held: Vec<(usize, usize)>,
    /// Every cable node (m).
    pub cable: Vec<Point3<f64>>,
}

/// An opening change smaller than this (m) is no change: a jaw holding its angle does not
/// begin a close.
const STILL: f64 = 1e-6;

/// Watches both jaws frame by frame for the two moments of each close.
#[derive(Clone, Debug, Default)]
pub struct CloseWatch {
    opening: [Option<f64>; 2],
    closing: [bool; 2],
    holding: [bool; 2],
}

impl CloseWatch {
    /// Looks at the world after one frame (at world time `t`), appending a snapshot to
    /// `out` for each jaw that began to close or caught the cable in that frame.
    pub fn observe(&mut self, world: &World, t: f64, out: &mut Vec<CloseSnapshot>) {
        for (i, arm) in Arm::BOTH.into_iter().enumerate() {
            let jaw = world.jaw(arm);
            let opening = jaw.pose().opening;
            // A close begins with the first frame of a shrinking run: the jaw may come
            // home at any angle, so a close is not only one that follows an opening.
            let closing = self.opening[i].is_some_and(|before| opening < before - STILL);
            let began = closing && !self.closing[i];
            self.closing[i] = closing;
            self.opening[i] = Some(opening);
            let holding = jaw.is_holding();
            let caught = holding && !self.holding[i];
            self.holding[i] = holding;
            for (phase, now) in [(ClosePhase::Began, began), (ClosePhase::Caught, caught)] {
                if now {
                    let gap = world.params().cable.skip_neighbours + 1;
                    out.push(CloseSnapshot {
                        arm,
                        phase,
                        t,
                        jaws: [*world.jaw(Arm::Left).pose(), *world.jaw(Arm::Right).pose()],
                        held: jaw.strand_spans(gap).collect(),
                        cable: world.cable_points().to_vec(),
                    });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::WorldParams;

    /// A straight cable along x resting on the table.
    fn straight_world() -> World {
        let p = WorldParams::default();
        let (n, l) = (p.cable.nodes, p.cable.length);
        let points: Vec<_> = (0..n)
            .map(|i| Point3::new(l * (i as f64 / (n - 1) as f64 - 0.5), 0.0, p.cable.radius))
            .collect();
        World::with_cable(p, &points).unwrap()
    }

    fn pose(z: f64, opening: f64) -> JawPose {
        JawPose {
            position: Point3::new(0.0, 0.0, z),
            yaw: std::f64::consts::FRAC_PI_2,
            opening,
        }
    }

    /// Commands `pose` to the left jaw for one frame and lets the watch look.
    fn frame(w: &mut World, watch: &mut CloseWatch, p: JawPose, out: &mut Vec<CloseSnapshot>) {
        w.command_jaw(Arm::Left, p).unwrap();
        let dt = w.params().frame_dt;
        w.step(dt).unwrap();
        watch.observe(w, w.time(), out);
    }

    #[test]
    fn a_close_on_a_strand_is_seen_when_it_begins_and_when_it_catches() {
        let mut w = straight_world();
        let (mut watch, mut out) = (CloseWatch::default(), Vec::new());
        // Open above the cable, descend open, hold still, close in steps.
        for k in 0..10 {
            frame(
                &mut w,
                &mut watch,
                pose(0.03 - 0.0029 * k as f64, 0.009),
                &mut out,
            );
        }
        assert!(out.is_empty(), "descending open is no close: {out:?}");
        for k in 1..=12 {
            let opening = 0.009 - 0.00075 * k as f64;
            frame(&mut w, &mut watch, pose(0.001, opening.max(0.0)), &mut out);
        }
        let phases: Vec<_> = out.iter().map(|s| (s.arm, s.phase)).collect();
        assert_eq!(
            phases,
            [
                (Arm::Left, ClosePhase::Began),
                (Arm::Left, ClosePhase::Caught)
            ]
        );
        let (began, caught) = (&out[0], &out[1]);
        assert!(began.held.is_empty() && began.t < caught.t);
        assert_eq!(caught.held.len(), 1, "one strand: {:?}", caught.held);
        assert_eq!(caught.cable.len(), w.params().cable.nodes);
        assert!((began.jaws[0].opening - 0.00825).abs() < 1e-9);
        // Holding still or reopening begins no new close; closing again does, after a
        // pause as after an opening.
        frame(&mut w, &mut watch, pose(0.001, 0.0), &mut out);
        frame(&mut w, &mut watch, pose(0.001, 0.01), &mut out);
        frame(&mut w, &mut watch, pose(0.001, 0.01), &mut out);
        assert_eq!(out.len(), 2);
        frame(&mut w, &mut watch, pose(0.001, 0.008), &mut out);
        frame(&mut w, &mut watch, pose(0.001, 0.008), &mut out);
        frame(&mut w, &mut watch, pose(0.001, 0.007), &mut out);
        let phases: Vec<_> = out[2..].iter().map(|s| s.phase).collect();
        assert_eq!(phases, [ClosePhase::Began, ClosePhase::Began]);
    }
}
