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
    /// The frame about to be stepped shrinks the jaw's opening, and the last one did not:
    /// the world just before the fingers start to close. A close that pauses for a frame
    /// and goes on begins again (the jaw may come home at any angle, so a close cannot be
    /// told from the opening before it).
    Began,
    /// The jaw first held cable (the gap reached the strands between the fingers): the
    /// world after that frame.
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
    /// The first and last node of each strand the jaw holds (empty when a close begins,
    /// unless a paused close goes on while holding).
    pub held: Vec<(usize, usize)>,
    /// Every cable node (m).
    pub cable: Vec<Point3<f64>>,
}

/// An opening change smaller than this (m) is no change: a jaw holding its angle does not
/// begin a close.
const STILL: f64 = 1e-6;

/// Watches both jaws frame by frame for the two moments of each close: call
/// [`CloseWatch::before_frame`] once the frame's jaw commands are set and
/// [`CloseWatch::after_frame`] once it has been stepped. It only reads the world.
#[derive(Clone, Debug, Default)]
pub struct CloseWatch {
    closing: [bool; 2],
    holding: [bool; 2],
}

impl CloseWatch {
    /// Before a frame (world time `t`, the jaws commanded): a snapshot for each jaw whose
    /// command shrinks its opening when the last frame's did not.
    pub fn before_frame(&mut self, world: &World, t: f64, out: &mut Vec<CloseSnapshot>) {
        for (i, arm) in Arm::BOTH.into_iter().enumerate() {
            let jaw = world.jaw(arm);
            let closing = jaw.target.opening < jaw.pose().opening - STILL;
            if closing && !self.closing[i] {
                out.push(snapshot(world, arm, ClosePhase::Began, t));
            }
            self.closing[i] = closing;
        }
    }

    /// After a frame (world time `t`): a snapshot for each jaw that first held cable in it.
    pub fn after_frame(&mut self, world: &World, t: f64, out: &mut Vec<CloseSnapshot>) {
        for (i, arm) in Arm::BOTH.into_iter().enumerate() {
            let holding = world.jaw(arm).is_holding();
            if holding && !self.holding[i] {
                out.push(snapshot(world, arm, ClosePhase::Caught, t));
            }
            self.holding[i] = holding;
        }
    }
}

fn snapshot(world: &World, arm: Arm, phase: ClosePhase, t: f64) -> CloseSnapshot {
    let gap = world.params().cable.skip_neighbours + 1;
    CloseSnapshot {
        arm,
        phase,
        t,
        jaws: [*world.jaw(Arm::Left).pose(), *world.jaw(Arm::Right).pose()],
        held: world.jaw(arm).strand_spans(gap).collect(),
        cable: world.cable_points().to_vec(),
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

    /// Commands `pose` to the left jaw for one frame and lets the watch look, as the rig
    /// does.
    fn frame(w: &mut World, watch: &mut CloseWatch, p: JawPose, out: &mut Vec<CloseSnapshot>) {
        w.command_jaw(Arm::Left, p).unwrap();
        watch.before_frame(w, w.time(), out);
        let dt = w.params().frame_dt;
        w.step(dt).unwrap();
        watch.after_frame(w, w.time(), out);
    }

    #[test]
    fn a_close_on_a_strand_is_seen_when_it_begins_and_when_it_catches() {
        let mut w = straight_world();
        let (mut watch, mut out) = (CloseWatch::default(), Vec::new());
        // Open above the cable, descend open, hold still, close in steps.
        // (The jaws start at home, whatever their opening: open first, unwatched.)
        w.command_jaw(Arm::Left, pose(0.03, 0.009)).unwrap();
        w.step(w.params().frame_dt).unwrap();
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
        // The world before the first closing frame: the jaw still fully open.
        assert!((began.jaws[0].opening - 0.009).abs() < 1e-9);
        // Holding still or reopening begins no new close; closing again does, after an
        // opening as after a pause (a paused close begins again, documented).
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
