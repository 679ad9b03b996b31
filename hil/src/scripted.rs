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
    oracle_node_deletion_with(world, camera, oracle::OffsetRule::DEFAULT)
}

/// [`oracle_node_deletion`] with its grasps placed by `rule`.
pub fn oracle_node_deletion_with(
    world: &World,
    camera: &Camera,
    rule: oracle::OffsetRule,
) -> Option<NodeDeletion> {
    let proj = Projection::new(world.cable_points(), world.cable_radius(), camera)?;
    let graph = CrossingGraph::of(&proj);
    oracle::bruce_with(&proj, &graph, world.cable().segment_length(), rule)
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
    move_jaw_observed(world, arm, pose, secs, &mut |_| {})
}

/// [`move_jaw`], calling `observe` after every frame (for probes that watch the physics).
pub fn move_jaw_observed(
    world: &mut World,
    arm: Arm,
    pose: JawPose,
    secs: f64,
    observe: &mut dyn FnMut(&World),
) -> Result<(), WorldError> {
    let frame = world.params().frame_dt;
    let start = *world.jaw(arm).pose();
    let frames = ((secs / frame).round() as usize).max(1);
    for k in 1..=frames {
        let f = k as f64 / frames as f64;
        world.command_jaw(arm, lerp(&start, &pose, f))?;
        world.step(frame)?;
        observe(world);
    }
    Ok(())
}

/// The pose a fraction `f` of the way from `a` to `b` (position, yaw and opening).
fn lerp(a: &JawPose, b: &JawPose, f: f64) -> JawPose {
    JawPose {
        position: a.position + (b.position - a.position) * f,
        yaw: a.yaw + (b.yaw - a.yaw) * f,
        opening: a.opening + (b.opening - a.opening) * f,
    }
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
    execute_node_deletion_observed(world, nd, &mut |_, _| {})
}

/// [`execute_node_deletion`], calling `observe(world, phase)` after every frame.
pub fn execute_node_deletion_observed(
    world: &mut World,
    nd: &NodeDeletion,
    observe: &mut dyn FnMut(&World, &str),
) -> Result<(), WorldError> {
    let mut mv = |world: &mut World, arm: Arm, pose: JawPose, secs: f64, phase: &str| {
        move_jaw_observed(world, arm, pose, secs, &mut |w| observe(w, phase))
    };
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
    let closed = |p: &JawPose| JawPose { opening: 0.0, ..*p };
    let opened = |p: &JawPose| JawPose {
        opening: open,
        ..*p
    };
    // Hold: approach from above, descend open, close.
    mv(world, Arm::Right, above(&hold, 0.015), 0.6, "hold approach")?;
    mv(world, Arm::Right, hold, 0.3, "hold descend")?;
    mv(world, Arm::Right, closed(&hold), 0.2, "hold close")?;
    // Pull: approach, descend, close, lift, pull along n, lower, release.
    mv(world, Arm::Left, above(&pull, 0.015), 0.6, "pull approach")?;
    mv(world, Arm::Left, pull, 0.3, "pull descend")?;
    mv(world, Arm::Left, closed(&pull), 0.2, "pull close")?;
    let lifted = above(&closed(&pull), LIFT);
    mv(world, Arm::Left, lifted, 0.3, "pull lift")?;
    let pulled = JawPose {
        position: lifted.position + n,
        ..lifted
    };
    mv(world, Arm::Left, pulled, 2.0, "pull")?;
    let lowered = above(&pulled, -LIFT);
    mv(world, Arm::Left, lowered, 0.3, "pull lower")?;
    mv(world, Arm::Left, opened(&lowered), 0.2, "pull release")?;
    mv(world, Arm::Right, opened(&hold), 0.2, "hold release")?;
    // Both lift straight up, then go home.
    let (l, r) = (*world.jaw(Arm::Left).pose(), *world.jaw(Arm::Right).pose());
    mv(world, Arm::Left, above(&l, 0.02), 0.3, "retreat")?;
    mv(world, Arm::Right, above(&r, 0.02), 0.3, "retreat")?;
    let homes = world.params().home;
    mv(world, Arm::Left, homes[0], 0.5, "home")?;
    mv(world, Arm::Right, homes[1], 0.5, "home")?;
    world.step(1.0)?;
    observe(world, "settle");
    Ok(())
}

/// Moves both arms linearly to `poses` (left, right) together over `secs`.
fn move_jaws(world: &mut World, poses: [JawPose; 2], secs: f64) -> Result<(), WorldError> {
    let frame = world.params().frame_dt;
    let start = Arm::BOTH.map(|arm| *world.jaw(arm).pose());
    let frames = ((secs / frame).round() as usize).max(1);
    for k in 1..=frames {
        let f = k as f64 / frames as f64;
        for (arm, (a, b)) in Arm::BOTH.into_iter().zip(start.iter().zip(&poses)) {
            world.command_jaw(arm, lerp(a, b, f))?;
        }
        world.step(frame)?;
    }
    Ok(())
}

/// Executes BRUCE's Reidemeister move with perfect keypoints (Sec. IV-B): the left arm
/// grasps the endpoint the camera sees on the left and the right arm the other, both
/// lift, pull their endpoints to the table points `goal` (under w_l and w_r), lower,
/// release and go home; then the cable settles 1 s. About 5 s of simulated time.
pub fn execute_reidemeister(
    world: &mut World,
    camera: &Camera,
    goal: [Point3<f64>; 2],
) -> Result<(), WorldError> {
    let pts = world.cable_points();
    let last = pts.len() - 1;
    let px = |i: usize| camera.project(&pts[i]).map(|(q, _)| q.x);
    let first_is_left = match (px(0), px(last)) {
        (Some(a), Some(b)) => a <= b,
        // A tip behind the camera cannot happen on the rig; fall back to the table's x.
        _ => pts[0].x <= pts[last].x,
    };
    // The grasp sits one node in from each tip, as a jaw closing on the end would.
    let (inner_first, inner_last) = (1.0, (last - 1) as f64);
    let ends = if first_is_left {
        [inner_first, inner_last]
    } else {
        [inner_last, inner_first]
    };
    let open = world.params().jaw.max_opening;
    let grasp = ends.map(|at| {
        let (p, t) = cable_point(world, at);
        grasp_pose(world, &p, &t, open)
    });
    let closed = |p: &JawPose| JawPose { opening: 0.0, ..*p };
    move_jaws(world, grasp.map(|g| above(&g, 0.015)), 0.6)?;
    move_jaws(world, grasp, 0.3)?;
    move_jaws(world, grasp.map(|g| closed(&g)), 0.2)?;
    let lifted = grasp.map(|g| above(&closed(&g), LIFT));
    move_jaws(world, lifted, 0.3)?;
    let pulled = [0, 1].map(|i| JawPose {
        position: Point3::new(goal[i].x, goal[i].y, lifted[i].position.z),
        ..lifted[i]
    });
    move_jaws(world, pulled, 2.0)?;
    let lowered = pulled.map(|p| above(&p, -LIFT));
    move_jaws(world, lowered, 0.3)?;
    let released = lowered.map(|p| JawPose { opening: open, ..p });
    move_jaws(world, released, 0.2)?;
    move_jaws(world, released.map(|p| above(&p, 0.02)), 0.3)?;
    move_jaws(world, world.params().home, 0.5)?;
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
    rule: oracle::OffsetRule,
) -> Result<Option<NodeDeletionOutcome>, WorldError> {
    let Some(before) = crossing_count(world, camera) else {
        return Ok(None);
    };
    let Some(nd) = oracle_node_deletion_with(world, camera, rule) else {
        return Ok(None);
    };
    execute_node_deletion(world, &nd)?;
    let after = crossing_count(world, camera).unwrap_or(usize::MAX);
    Ok(Some(NodeDeletionOutcome { before, after }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::knots::{KnotClass, Tier};

    /// The physics supports the plan: BRUCE's Node Deletion with perfect keypoints reduces
    /// the crossings of tier-1 knots in most seeds (the full measurement, with strand
    /// gaps and grip slides, is `examples/nd_probe.rs`: 17/20 at 10 seeds per class).
    /// It failed (1/6) while a grip let go at once when overloaded; the grip now slides
    /// (`World::SLIP_STRAIN`), so the pull keeps drawing the tail through the crossing.
    ///
    /// The grasps are the default rule's (the clear run, 20/20 in the probe, as the soft
    /// mean). The clear run's first version, skipping 1.5 widths, reduced 15/20 there.
    #[test]
    fn oracle_node_deletion_reduces_crossings_of_tier_one_knots() {
        let cam = Camera::overhead(640, 480);
        for k in Tier::new(1).unwrap().classes() {
            let mut reduced = 0;
            for seed in 0..6 {
                let mut w = World::generate(1, Some(*k), seed).unwrap();
                let o = oracle_node_deletion_trial(&mut w, &cam, oracle::OffsetRule::DEFAULT)
                    .unwrap()
                    .unwrap();
                reduced += usize::from(o.reduced());
            }
            // "In most seeds" (issue 3): a clear majority of 6.
            assert!(reduced >= 4, "{k}: {reduced}/6");
        }
    }

    /// A knot pulled apart by both ends tightens; it never unties (its ends are held, so
    /// only strands passing through each other could untie it). The grips slide instead
    /// of squeezing it without limit (`examples/pull_probe.rs` runs 10 seeds).
    #[test]
    fn a_knot_pulled_apart_by_both_ends_stays_tied() {
        let cam = Camera::overhead(640, 480);
        for seed in [0, 3] {
            let mut w = World::generate(1, Some(KnotClass::Overhand), seed).unwrap();
            let n = w.cable_points().len();
            let open = w.params().jaw.max_opening;
            for (arm, i) in [(Arm::Left, 2usize), (Arm::Right, n - 3)] {
                let (p, t) = cable_point(&w, i as f64);
                let at = grasp_pose(&w, &p, &t, open);
                move_jaw(&mut w, arm, above(&at, 0.015), 0.4).unwrap();
                move_jaw(&mut w, arm, at, 0.3).unwrap();
                move_jaw(&mut w, arm, JawPose { opening: 0.0, ..at }, 0.2).unwrap();
            }
            let (l, r) = (*w.jaw(Arm::Left).pose(), *w.jaw(Arm::Right).pose());
            let far = |p: &JawPose, x: f64| JawPose {
                position: Point3::new(x, 0.0, 0.012),
                ..*p
            };
            let mut gap = f64::INFINITY;
            for k in 1..=240 {
                let f = f64::from(k) / 240.0;
                let lerp = |a: &JawPose, b: &JawPose| JawPose {
                    position: a.position + (b.position - a.position) * f,
                    ..*a
                };
                w.command_jaw(Arm::Left, lerp(&l, &far(&l, -0.075)))
                    .unwrap();
                w.command_jaw(Arm::Right, lerp(&r, &far(&r, 0.075)))
                    .unwrap();
                w.step(1.0 / 60.0).unwrap();
                gap = gap.min(crate::rig::node_gap(&w, 4));
            }
            let proj = Projection::new(w.cable_points(), w.cable_radius(), &cam).unwrap();
            assert!(crate::topology::is_knotted(&proj), "seed {seed} untied");
            assert!(gap > crate::rig::PENETRATION_GAP, "seed {seed}: gap {gap}");
            assert!(w.slips() > 0, "seed {seed}: the grips never slid");
        }
    }
}
