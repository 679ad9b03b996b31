//! One trial: camera → perception → chart → planner → motion → servo loop → robot, one
//! decision per completed primitive, every picture taken with both arms at home; the
//! referee scores the end state.

use image::RgbImage;
use serde::Serialize;
use untangle_hil::referee::{self, Ending, Verdict};
use untangle_hil::render::{Look, Renderer};
use untangle_hil::robot::link::PipeEnd;
use untangle_hil::world::World;
use untangle_statechart::{
    Chart, Fault as ChartFault, Halt, Observation, Outcome, PaperPolicy, Policy, State,
    TransitionRecord,
};

use super::lockstep::{Lockstep, LockstepError, Motion};
use super::oracle::Truth;
use super::perceive::{Eyes, Seen};
use super::setup::Setup;
use crate::clock::VirtualClock;
use crate::dvrk::servo::ArmId;
use crate::dvrk::transport::Link;
use crate::motion::plan::{Primitive, plan_bilateral};
use crate::motion::trajectory::{Segment, Trajectory, Trapezoid};
use crate::planner::{self, Bilateral};

#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    #[error(transparent)]
    Lockstep(#[from] LockstepError),
    #[error("render: {0}")]
    Render(#[from] untangle_hil::render::RenderError),
}

/// What a trial is: a scene and a policy.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TrialSpec {
    pub tier: u8,
    /// The scene's generation seed (also the camera look's).
    pub seed: u64,
    #[serde(serialize_with = "policy_name")]
    pub policy: PaperPolicy,
    pub max_actions: u32,
}

fn policy_name<S: serde::Serializer>(p: &PaperPolicy, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(p.name())
}

/// One decision, as the log and the pictures see it.
#[derive(Clone, Debug, Serialize)]
pub struct Decision {
    /// Simulated time of the picture (s).
    pub t: f64,
    pub state: String,
    pub seen: Seen,
    /// The action tuples sent, left and right (Eq. 2).
    pub actions: [Option<[f64; 7]>; 2],
}

/// Receives what happens during a trial (the flight recorder, the frame writer, tests).
pub trait TrialLog {
    /// A camera frame taken with both arms at home, at simulated time `t` (s).
    fn frame(&mut self, _t: f64, _frame: &RgbImage) {}
    /// The cable's node positions when the next frame was taken (the HIL ground truth,
    /// recorded so that replay can re-run the oracle).
    fn world(&mut self, _points: &[nalgebra::Point3<f64>]) {}
    fn decision(&mut self, _d: &Decision, _frame: &RgbImage) {}
    fn transition(&mut self, _t: f64, _r: &TransitionRecord, _o: &Observation) {}
    fn fault(&mut self, _t: f64, _what: &str) {}
}

/// A log that keeps nothing.
pub struct NoLog;
impl TrialLog for NoLog {}

/// How a trial went.
#[derive(Clone, Debug, Serialize)]
pub struct TrialReport {
    pub spec: TrialSpec,
    pub verdict: Verdict,
    pub outcome: String,
    pub node_deletions: u32,
    /// Re-Pose and Wedged Recovery moves (a Wedged Recovery counts once).
    pub recovery: u32,
    /// Reidemeister + Node Deletions + recovery moves.
    pub total: u32,
    pub decisions: usize,
    /// Simulated seconds.
    pub sim_seconds: f64,
    /// Smallest node gap between strands seen during the motions (cable diameters).
    pub min_gap: f64,
    /// Host faults (servo, planning, perception), in words.
    pub faults: Vec<String>,
}

fn primitive_of(s: State) -> Primitive {
    match s {
        State::Reidemeister => Primitive::Reidemeister,
        State::NodeDeletion => Primitive::NodeDeletion,
        State::RePose { .. } => Primitive::RePose,
        _ => Primitive::WedgedRecoveryStep,
    }
}

fn tuple7(a: &crate::motion::plan::ActionTuple) -> [f64; 7] {
    [
        a.x,
        a.y,
        a.theta_deg,
        a.dx,
        a.dy,
        a.dtheta_deg,
        f64::from(u8::from(a.grasp)),
    ]
}

/// The bilateral action for `state` from what was seen (Sec. IV-B, V-B2).
fn plan(setup: &Setup, state: State, seen: &Seen) -> Result<Bilateral, String> {
    let p = &setup.planner;
    let g = &seen.grasps;
    let need = |n: usize| {
        if g.len() < n {
            Err(format!(
                "{state:?} needs {n} grasps, perception gave {}",
                g.len()
            ))
        } else {
            Ok(())
        }
    };
    let r = match state {
        State::Reidemeister => {
            need(2).and_then(|_| p.reidemeister(g[0], g[1]).map_err(|e| e.to_string()))
        }
        State::NodeDeletion => {
            need(2).and_then(|_| p.node_deletion(g[0], g[1]).map_err(|e| e.to_string()))
        }
        State::RePose { mode } => {
            need(1).and_then(|_| p.re_pose(g[0], mode).map_err(|e| e.to_string()))
        }
        State::WedgedRecovery { arm, step } => match step {
            untangle_statechart::RecoveryStep::First => Ok(p.wedged_recovery_first(arm)),
            untangle_statechart::RecoveryStep::Second => need(1).and_then(|_| {
                p.wedged_recovery_second(arm, g[0])
                    .map_err(|e| e.to_string())
            }),
        },
        State::Done { .. } => Err("no plan for Done".into()),
    }?;
    Ok(r)
}

/// A straight move from the current setpoint to home (after bring-up).
fn go_home(setup: &Setup, rig: &Lockstep<impl Link>) -> [Option<Trajectory>; 2] {
    ArmId::ALL.map(|id| {
        let from = rig.setpoint(id)?;
        let to = setup.home[id.index()];
        let d = (to.translation - from.translation).norm();
        let v = setup.motion.max_speed / d.max(1e-6);
        let mut t = Trajectory::default();
        t.segments
            .push(Segment {
                target: to,
                profile: Trapezoid::fit(v, v * 5.0, 0.5),
            })
            .ok()?;
        Some(t)
    })
}

/// Settle time after each primitive before the picture (s).
const SETTLE: f64 = 0.5;

/// Runs one trial on `world` with `eyes`; `wrap` chooses the servo's links (identity or
/// recording).
pub fn run<L: Link>(
    setup: &Setup,
    spec: TrialSpec,
    world: World,
    eyes: &mut Eyes,
    log: &mut dyn TrialLog,
    clock: VirtualClock,
    wrap: impl FnMut(ArmId, PipeEnd) -> L,
) -> Result<TrialReport, TrialError> {
    let mut rig = Lockstep::new(world, setup.servo, clock, wrap)?;
    let mut renderer = Renderer::new(setup.camera)?;
    let look = Look::from_seed(spec.seed);
    rig.bring_up()?;
    rig.follow(go_home(setup, &rig), |_| false)?;
    rig.dwell(SETTLE)?;
    rig.take_events();
    let policy = Policy {
        max_actions: spec.max_actions,
        ..Policy::paper(spec.policy)
    };
    let mut chart = Chart::new(policy);
    let mut faults = Vec::new();
    let mut stopped_for: Option<String> = None;
    let (mut node_deletions, mut recovery, mut reidemeister) = (0u32, 0u32, 0u32);
    let mut decisions = 0usize;
    let (mut penetrated, mut min_gap) = (false, f64::INFINITY);
    let mut frame = renderer.render_world(rig.world(), &look)?;
    log.world(rig.world().cable_points());
    log.frame(rig.now().as_secs_f64(), &frame);
    while !chart.state().is_done() {
        let state = chart.state();
        let t = rig.now().as_secs_f64();
        let truth = Truth::of(rig.world(), &setup.camera);
        let mut fault: Option<ChartFault> = None;
        let seen = match eyes.grasps(planner::needs(state), &frame, truth.as_ref(), policy.loki) {
            Ok(s) => s,
            Err(e) => {
                faults.push(format!("perception: {e}"));
                fault = Some(ChartFault::InferenceFailed);
                Seen::default()
            }
        };
        let mut trajectories: [Option<Trajectory>; 2] = [None, None];
        let mut actions = [None, None];
        if fault.is_none() {
            match plan(setup, state, &seen) {
                Ok(b) => {
                    let (l, r) = (setup.arm(0), setup.arm(1));
                    actions = [b.left.as_ref().map(tuple7), b.right.as_ref().map(tuple7)];
                    let duration = setup.motion.durations.of(primitive_of(state));
                    match plan_bilateral(
                        [
                            b.left.as_ref().map(|a| (a, &l)),
                            b.right.as_ref().map(|a| (a, &r)),
                        ],
                        &setup.motion,
                        duration,
                    ) {
                        Ok([pl, pr]) => {
                            trajectories = [pl.map(|p| p.trajectory), pr.map(|p| p.trajectory)];
                        }
                        Err(e) => {
                            faults.push(format!("motion plan: {e}"));
                            fault = Some(ChartFault::InferenceFailed);
                        }
                    }
                }
                Err(e) => {
                    faults.push(format!("planner: {e}"));
                    fault = Some(ChartFault::InferenceFailed);
                }
            }
        }
        decisions += 1;
        log.decision(
            &Decision {
                t,
                state: format!("{state:?}"),
                seen,
                actions,
            },
            &frame,
        );
        if fault.is_none() {
            let motion = rig.follow(trajectories, |r| {
                let e = r.rig().world().events(untangle_hil::world::Arm::Left);
                let f = r.rig().world().events(untangle_hil::world::Arm::Right);
                e.jaw_collision || f.jaw_collision
            })?;
            let events = rig.take_events();
            if events.penetration && !penetrated {
                log.fault(
                    rig.now().as_secs_f64(),
                    &format!(
                        "HIL physics: strands interpenetrated during {state:?} (node gap {:.2} diameters)",
                        events.min_gap
                    ),
                );
            }
            penetrated |= events.penetration;
            min_gap = min_gap.min(events.min_gap);
            match motion {
                Motion::Faulted(f) => {
                    faults.push(format!("servo: {:?}", f.kind));
                    fault = Some(ChartFault::RobotFault);
                }
                Motion::Stopped | Motion::Done => {
                    if let Some(why) = referee::collision(&events) {
                        stopped_for = Some(why);
                    }
                }
            }
            if stopped_for.is_none()
                && fault.is_none()
                && let Some(f) = rig.dwell(SETTLE)?
            {
                faults.push(format!("servo: {:?}", f.kind));
                fault = Some(ChartFault::RobotFault);
            }
        }
        if let Some(why) = &stopped_for {
            log.fault(rig.now().as_secs_f64(), why);
            break;
        }
        frame = renderer.render_world(rig.world(), &look)?;
        let t_after = rig.now().as_secs_f64();
        log.world(rig.world().cable_points());
        log.frame(t_after, &frame);
        let truth = Truth::of(rig.world(), &setup.camera);
        let mut obs = match fault {
            Some(_) => Observation::default(),
            None => match eyes.observe(state, &frame, truth.as_ref()) {
                Ok((o, _)) => o,
                Err(e) => {
                    faults.push(format!("perception: {e}"));
                    fault = Some(ChartFault::InferenceFailed);
                    Observation::default()
                }
            },
        };
        if let Some(f) = fault {
            obs.fault = Some(Halt::Fault(f));
            log.fault(t_after, faults.last().map_or("fault", |s| s.as_str()));
        } else {
            match state {
                State::Reidemeister => reidemeister += 1,
                State::NodeDeletion => node_deletions += 1,
                State::RePose { .. } => recovery += 1,
                State::WedgedRecovery {
                    step: untangle_statechart::RecoveryStep::First,
                    ..
                } => recovery += 1,
                _ => {}
            }
        }
        let record = chart.step(&obs);
        log.transition(t_after, &record, &obs);
    }
    let ending = if stopped_for.is_some() {
        Ending::Stopped
    } else {
        match chart.state() {
            State::Done { outcome } => match outcome {
                Outcome::Untangled => Ending::Untangled,
                Outcome::NoProgress => Ending::NoProgress,
                Outcome::ActionCap => Ending::ActionCap,
                Outcome::Fault(_) | Outcome::Aborted => Ending::Fault,
            },
            _ => Ending::Fault,
        }
    };
    let settle_events = rig.take_events();
    penetrated |= settle_events.penetration;
    min_gap = min_gap.min(settle_events.min_gap);
    let verdict = referee::verdict_with(
        rig.world(),
        &setup.camera,
        ending,
        stopped_for.as_deref(),
        penetrated,
    );
    Ok(TrialReport {
        spec,
        outcome: format!("{:?}", chart.state()),
        verdict,
        node_deletions,
        recovery,
        total: reidemeister + node_deletions + recovery,
        decisions,
        sim_seconds: rig.now().as_secs_f64(),
        min_gap,
        faults,
    })
}
