//! The referee: scores a trial as the paper does (Sec. VI, Table I), from the world's
//! state and the jaws' events — never from the policy's name or what the host believed.
//!
//! Success: when the host's chart reaches Done, the cable shows at most one crossing and
//! no knot (the Alexander-polynomial test of [`crate::invariant`]).
//!
//! Failures, each with its detector:
//! - **A**, gripper collision: during a primitive the jaws' bodies overlapped
//!   ([`World::jaws_collide`]), a tip was commanded below the table, or a jaw closed on
//!   more than one strand at once. The trial stops there, as an operator would stop it.
//! - **B**, wedged jaw: at the end, a jaw parked at home still has cable between its
//!   fingers (a strand trapped when the jaw opened and dragged home); the policy had no
//!   recovery, or its recovery did not free it.
//! - **C**, premature termination: the chart ended `Untangled` while the cable still has
//!   more than one crossing or a knot.
//! - **D**, no progress: the chart ended for lack of progress (Eq. 4's first term) or at
//!   the action cap.
//! - **E**, out of reach: at the end, less than [`REACHABLE_FRACTION`] of the cable is
//!   within either arm's reach.
//!
//! Precedence when several hold: A, then B, then E, then C or D.

use crate::camera::Camera;
use crate::topology::{CrossingGraph, Projection, is_knotted};
use crate::world::{Arm, World};
use serde::Serialize;

/// Below this fraction of nodes within some arm's reach, the cable is out of reach (E).
pub const REACHABLE_FRACTION: f64 = 0.9;

/// How the host's chart ended (the referee's only input from the host).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Ending {
    /// Eq. 4 second term: the host believes the cable is untangled.
    Untangled,
    /// Eq. 4 first term.
    NoProgress,
    /// The action cap.
    ActionCap,
    /// A host fault (servo, planning, perception) stopped the run.
    Fault,
    /// The referee itself stopped the run (failure A).
    Stopped,
}

/// The paper's failure modes (Sec. VI-B).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub enum Failure {
    A,
    B,
    C,
    D,
    E,
}

impl Failure {
    pub const ALL: [Failure; 5] = [Failure::A, Failure::B, Failure::C, Failure::D, Failure::E];
}

/// One trial's score.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Verdict {
    pub success: bool,
    /// Set when the trial failed in one of the paper's modes; `None` with `success` false
    /// means a host fault the paper has no letter for.
    pub failure: Option<Failure>,
    pub crossings: usize,
    pub knotted: bool,
    /// The arms whose jaws were wedged at the end.
    pub wedged: Vec<Arm>,
    pub reachable: f64,
    /// The physics failed during the trial (strands passed through each other): the end
    /// state is not physical, so the trial is neither a success nor a failure.
    pub void: bool,
    /// Why, in words.
    pub detail: String,
}

/// Cable nodes between the fingers of `arm`'s jaw (held or trapped).
pub fn nodes_between_fingers(world: &World, arm: Arm) -> usize {
    let jaw = world.jaw(arm);
    let g = jaw.geometry();
    let r = world.cable_radius();
    world
        .cable_points()
        .iter()
        .filter(|x| {
            let l = jaw.local(x);
            l.z >= -r
                && l.z <= g.finger_length
                && l.y.abs() <= 0.5 * g.finger_width + r
                && l.x.abs() <= jaw.half_gap_at(l.z.max(0.0)) + g.finger_thickness
        })
        .count()
}

/// A jaw is wedged when, parked high above the table, it still carries cable.
pub fn wedged_arms(world: &World) -> Vec<Arm> {
    Arm::BOTH
        .into_iter()
        .filter(|&a| {
            let jaw = world.jaw(a);
            let high = jaw.pose().position.z > 4.0 * world.cable_radius() * 2.0;
            high && (jaw.held_nodes().next().is_some() || nodes_between_fingers(world, a) > 0)
        })
        .collect()
}

/// The fraction of the cable within reach of at least one arm.
pub fn reachable_fraction(world: &World) -> f64 {
    let p = world.params();
    let pts = world.cable_points();
    let n = pts
        .iter()
        .filter(|x| {
            let xy = nalgebra::Point2::new(x.x, x.y);
            p.reach.iter().any(|r| r.contains(&xy))
        })
        .count();
    n as f64 / pts.len() as f64
}

/// Failure A's detector over one primitive's accumulated jaw events: the first incident
/// in time, with when and what (the rig records one whenever a failure-A flag is set).
pub fn collision(events: &crate::rig::RigEvents) -> Option<String> {
    events.first_a.as_ref().map(ToString::to_string)
}

/// Scores the trial's end state.
pub fn verdict(
    world: &World,
    camera: &Camera,
    ending: Ending,
    stopped_for: Option<&str>,
) -> Verdict {
    verdict_with(world, camera, ending, stopped_for, false)
}

/// [`verdict`], void when the strands interpenetrated at any time (`penetrated`): the
/// referee does not score a trial whose physics failed.
pub fn verdict_with(
    world: &World,
    camera: &Camera,
    ending: Ending,
    stopped_for: Option<&str>,
    penetrated: bool,
) -> Verdict {
    let proj = Projection::new(world.cable_points(), world.cable_radius(), camera);
    let (crossings, knotted) = match &proj {
        Some(p) => (CrossingGraph::of(p).crossing_count(), is_knotted(p)),
        None => (usize::MAX, true),
    };
    let untangled = crossings <= 1 && !knotted;
    let wedged = wedged_arms(world);
    let reachable = reachable_fraction(world);
    let (success, failure, detail) = if ending == Ending::Stopped {
        (
            false,
            Some(Failure::A),
            stopped_for.unwrap_or("stopped").to_string(),
        )
    } else if !wedged.is_empty() {
        (
            false,
            Some(Failure::B),
            format!("jaw(s) {wedged:?} wedged at home"),
        )
    } else if untangled && ending != Ending::Fault {
        (true, None, "at most one crossing and no knot".to_string())
    } else if reachable < REACHABLE_FRACTION {
        (
            false,
            Some(Failure::E),
            format!("{:.0} % of the cable within reach", 100.0 * reachable),
        )
    } else {
        match ending {
            Ending::Untangled => (
                false,
                Some(Failure::C),
                format!("ended untangled with {crossings} crossings, knot: {knotted}"),
            ),
            Ending::NoProgress | Ending::ActionCap => (
                false,
                Some(Failure::D),
                format!("{ending:?} with {crossings} crossings, knot: {knotted}"),
            ),
            Ending::Fault | Ending::Stopped => (false, None, "host fault".to_string()),
        }
    };
    if penetrated {
        return Verdict {
            success: false,
            failure: None,
            crossings,
            knotted,
            wedged,
            reachable,
            void: true,
            detail: "VOID: strands passed through each other (physics failure)".into(),
        };
    }
    Verdict {
        success,
        failure,
        crossings,
        knotted,
        wedged,
        reachable,
        void: false,
        detail,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cable::gripper::JawPose;
    use nalgebra::Point3;

    fn straight() -> World {
        let p = crate::world::WorldParams::default();
        let n = p.cable.nodes;
        let seg = p.cable.length / (n - 1) as f64;
        let r = p.cable.radius;
        let pts: Vec<Point3<f64>> = (0..n)
            .map(|i| Point3::new(-0.07 + seg * i as f64, 0.0, r))
            .collect();
        World::with_cable(p, &pts).unwrap()
    }

    #[test]
    fn a_straight_cable_is_a_success_unless_the_host_faulted() {
        let w = straight();
        let cam = Camera::overhead(640, 480);
        let v = verdict(&w, &cam, Ending::Untangled, None);
        assert!(
            v.success && v.failure.is_none() && v.crossings == 0,
            "{v:?}"
        );
        // The referee does not care what the chart believed: NoProgress on a straight
        // cable is still a success.
        assert!(verdict(&w, &cam, Ending::NoProgress, None).success);
        let f = verdict(&w, &cam, Ending::Fault, None);
        assert!(!f.success && f.failure.is_none());
        let a = verdict(&w, &cam, Ending::Stopped, Some("the jaws collided"));
        assert_eq!(a.failure, Some(Failure::A));
        // Strands that passed through each other void the trial, whatever the end state.
        let v = verdict_with(&w, &cam, Ending::Untangled, None, true);
        assert!(v.void && !v.success && v.failure.is_none(), "{v:?}");
        // A straight cable's nodes are never close: no penetration.
        assert!(crate::rig::node_gap(&w, 4) > crate::rig::PENETRATION_GAP);
    }

    #[test]
    fn a_knot_ended_as_untangled_is_premature_c_and_as_no_progress_is_d() {
        // Any tier-1 scene that generates (generation may reject a seed).
        let w = (0..20)
            .find_map(|seed| World::generate(1, None, seed).ok())
            .expect("a tier-1 scene generates");
        let cam = Camera::overhead(640, 480);
        assert_eq!(
            verdict(&w, &cam, Ending::Untangled, None).failure,
            Some(Failure::C)
        );
        assert_eq!(
            verdict(&w, &cam, Ending::NoProgress, None).failure,
            Some(Failure::D)
        );
        assert_eq!(
            verdict(&w, &cam, Ending::ActionCap, None).failure,
            Some(Failure::D)
        );
    }

    #[test]
    fn a_jaw_carrying_cable_home_is_wedged_b() {
        let mut w = straight();
        let r = w.cable_radius();
        // Close the left jaw on the cable, lift it home: it carries the strand.
        let at = w.cable_points()[20];
        let open = w.params().jaw.max_opening;
        let pose = |z: f64, opening: f64| JawPose {
            position: Point3::new(at.x, at.y, z),
            yaw: std::f64::consts::FRAC_PI_2,
            opening,
        };
        for (z, o, t) in [(0.02, open, 0.3), (0.6 * r, open, 0.3), (0.6 * r, 0.0, 0.2)] {
            w.command_jaw(Arm::Left, pose(z, o)).unwrap();
            w.step(t).unwrap();
        }
        w.command_jaw(Arm::Left, pose(0.06, 0.0)).unwrap();
        w.step(1.0).unwrap();
        assert_eq!(wedged_arms(&w), vec![Arm::Left]);
        let v = verdict(&w, &Camera::overhead(640, 480), Ending::Untangled, None);
        assert_eq!(v.failure, Some(Failure::B));
        // The other jaw, empty at home, is not wedged.
        assert_eq!(nodes_between_fingers(&w, Arm::Right), 0);
    }
}
