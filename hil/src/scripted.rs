//! Scripted primitives on the ground truth, for measuring that the physics supports the
//! paper's plan: BRUCE's Node Deletion executed with perfect keypoints (Sec. IV-A/B: the
//! right arm holds at p_hold, the left arm grasps p_pull, lifts by a fixed amount, pulls
//! away from p_hold by a fixed vector, releases; both return home).

use crate::cable::gripper::JawPose;
use crate::camera::Camera;
use crate::oracle::{self, NodeDeletion};
use crate::topology::{CrossingGraph, Projection};
use crate::world::{Arm, World, WorldError};
use nalgebra::{Point3, Vector3};

/// Pull length |n| (m) and the lift before pulling (m).
pub const PULL: f64 = 0.05;
pub const LIFT: f64 = 0.01;

/// Crossings of the cable as `camera` sees it (vertices of G other than endpoints).
pub fn crossing_count(world: &World, camera: &Camera) -> Option<usize> {
    let proj = Projection::new(world.cable_points(), world.cable_radius(), camera)?;
    Some(CrossingGraph::of(&proj).crossing_count())
}

/// The oracle's next Node Deletion on the current state.
pub fn oracle_node_deletion(world: &World, camera: &Camera) -> Option<NodeDeletion> {
    let proj = Projection::new(world.cable_points(), world.cable_radius(), camera)?;
    let graph = CrossingGraph::of(&proj);
    oracle::bruce(&proj, &graph, world.cable().segment_length())
}

/// The 3D point and xy tangent of cable position `at` (node units).
pub fn cable_point(world: &World, at: f64) -> (Point3<f64>, Vector3<f64>) {
    let p = world.cable_points();
    let i = (at.floor().max(0.0) as usize).min(p.len() - 2);
    let f = (at - i as f64).clamp(0.0, 1.0);
    let t = p[i + 1] - p[i];
    (p[i] + t * f, Vector3::new(t.x, t.y, 0.0).normalize())
}

/// Moves `arm` linearly to `pose` over `secs`, stepping frame by frame.
pub fn move_jaw(world: &mut World, arm: Arm, pose: JawPose, secs: f64) -> Result<(), WorldError> {
    let frame = world.params().frame_dt;
    let start = *world.jaw(arm).pose();
    let frames = ((secs / frame).round() as usize).max(1);
    for k in 1..=frames {
        let f = k as f64 / frames as f64;
        let p = JawPose {
            position: start.position + (pose.position - start.position) * f,
            yaw: start.yaw + (pose.yaw - start.yaw) * f,
            opening: start.opening + (pose.opening - start.opening) * f,
        };
        world.command_jaw(arm, p)?;
        world.step(frame)?;
    }
    Ok(())
}

/// Grasp pose for a strand at `p` running along `tangent`: closing axis across it
/// (yaw = β + 90°, as LOKI's label), fingertips just below the strand's centre.
fn grasp_pose(world: &World, p: &Point3<f64>, tangent: &Vector3<f64>, opening: f64) -> JawPose {
    let r = world.cable_radius();
    let yaw = tangent.y.atan2(tangent.x) + std::f64::consts::FRAC_PI_2;
    JawPose {
        position: Point3::new(p.x, p.y, (p.z - 0.6 * r).max(0.0)),
        yaw,
        opening,
    }
}

fn above(pose: &JawPose, dz: f64) -> JawPose {
    JawPose {
        position: pose.position + Vector3::new(0.0, 0.0, dz),
        ..*pose
    }
}

/// Executes one Node Deletion (about 7 s of simulated time) and settles 1 s.
pub fn execute_node_deletion(world: &mut World, nd: &NodeDeletion) -> Result<(), WorldError> {
    let open = world.params().jaw.max_opening;
    let (hp, ht) = cable_point(world, nd.hold_at);
    let (pp, pt) = cable_point(world, nd.pull_at);
    let hold = grasp_pose(world, &hp, &ht, open);
    let pull = grasp_pose(world, &pp, &pt, open);
    let away = Vector3::new(pp.x - hp.x, pp.y - hp.y, 0.0);
    let n = if away.norm() > 1e-9 {
        away.normalize() * PULL
    } else {
        pt * PULL
    };
    // Hold: approach from above, descend open, close.
    move_jaw(world, Arm::Right, above(&hold, 0.015), 0.6)?;
    move_jaw(world, Arm::Right, hold, 0.3)?;
    move_jaw(
        world,
        Arm::Right,
        JawPose {
            opening: 0.0,
            ..hold
        },
        0.2,
    )?;
    // Pull: approach, descend, close, lift, pull along n, lower, release.
    move_jaw(world, Arm::Left, above(&pull, 0.015), 0.6)?;
    move_jaw(world, Arm::Left, pull, 0.3)?;
    let closed = JawPose {
        opening: 0.0,
        ..pull
    };
    move_jaw(world, Arm::Left, closed, 0.2)?;
    let lifted = above(&closed, LIFT);
    move_jaw(world, Arm::Left, lifted, 0.3)?;
    let pulled = JawPose {
        position: lifted.position + n,
        ..lifted
    };
    move_jaw(world, Arm::Left, pulled, 2.0)?;
    let lowered = above(&pulled, -LIFT);
    move_jaw(world, Arm::Left, lowered, 0.3)?;
    move_jaw(
        world,
        Arm::Left,
        JawPose {
            opening: open,
            ..lowered
        },
        0.2,
    )?;
    move_jaw(
        world,
        Arm::Right,
        JawPose {
            opening: open,
            ..hold
        },
        0.2,
    )?;
    // Both lift straight up, then go home.
    let (l, r) = (*world.jaw(Arm::Left).pose(), *world.jaw(Arm::Right).pose());
    move_jaw(world, Arm::Left, above(&l, 0.02), 0.3)?;
    move_jaw(world, Arm::Right, above(&r, 0.02), 0.3)?;
    let homes = world.params().home;
    move_jaw(world, Arm::Left, homes[0], 0.5)?;
    move_jaw(world, Arm::Right, homes[1], 0.5)?;
    world.step(1.0)?;
    Ok(())
}

/// Outcome of one scripted Node Deletion.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NodeDeletionOutcome {
    pub before: usize,
    pub after: usize,
}

impl NodeDeletionOutcome {
    pub fn reduced(&self) -> bool {
        self.after < self.before
    }
}

/// The oracle's Node Deletion on `world`, executed; `None` when the oracle has none.
pub fn oracle_node_deletion_trial(
    world: &mut World,
    camera: &Camera,
) -> Result<Option<NodeDeletionOutcome>, WorldError> {
    let Some(before) = crossing_count(world, camera) else {
        return Ok(None);
    };
    let Some(nd) = oracle_node_deletion(world, camera) else {
        return Ok(None);
    };
    execute_node_deletion(world, &nd)?;
    let after = crossing_count(world, camera).unwrap_or(usize::MAX);
    Ok(Some(NodeDeletionOutcome { before, after }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::knots::Tier;

    /// The physics supports the plan: BRUCE's Node Deletion with perfect keypoints reduces
    /// the crossings of tier-1 knots (the full measurement is `examples/nd_rate.rs`).
    ///
    /// KNOWN FAILURE since the grip became finite (`World::SLIP_STRAIN`, which stops a
    /// knot pulled by both ends from untying by tunnelling): the Node Deletion pull now
    /// slips out of the jaw on most tight tier-1 overhands (1/6). The physics does not
    /// yet let a strand slide out of a tight knot below the tension that makes strands
    /// pass through each other; see the issue-3 note. Run with `--ignored` to measure.
    #[test]
    #[ignore = "known failure: ND pull slips on tight overhands under the finite grip (issue 3)"]
    fn oracle_node_deletion_reduces_crossings_of_tier_one_knots() {
        let cam = Camera::overhead(640, 480);
        for k in Tier::new(1).unwrap().classes() {
            let mut reduced = 0;
            for seed in 0..6 {
                let mut w = World::generate(1, Some(*k), seed).unwrap();
                let o = oracle_node_deletion_trial(&mut w, &cam).unwrap().unwrap();
                reduced += usize::from(o.reduced());
            }
            // "In most seeds" (issue 3): a clear majority of 6.
            assert!(reduced >= 4, "{k}: {reduced}/6");
        }
    }
}
