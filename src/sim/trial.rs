//! One trial: camera → perception → chart → planner → motion → servo loop → robot, one
//! decision per completed primitive, every picture taken with both arms at home; the
//! referee scores the end state. The same code runs over either [`Transport`].
//!
//! The operator's controls reach the loop as [`Controls`]: the gate is asked before each
//! primitive, and the stop flag after every servo tick. On a stop the arms hold, lift to
//! the primitives' clearance and open their jaws ([`super::actions::retreat`]), the chart
//! ends in `Done(Aborted)`, and the trial returns normally so the flight log is closed.

use image::RgbImage;
use serde::Serialize;
use untangle_hil::closes::CloseSnapshot;
use untangle_hil::referee::{self, Ending, Verdict};
use untangle_hil::render::{Look, Renderer};
use untangle_statechart::{
    Chart, Fault as ChartFault, Halt, Observation, Outcome, PaperPolicy, Policy, RecoveryStep,
    State, TransitionRecord,
};

use super::actions::{describe, go_home, plan, primitive_of, retreat, tuple7};
use super::lockstep::LockstepError;
use super::oracle::Truth;
use super::perceive::{Eyes, Seen};
use super::reference::{ReferenceError, reference_frame};
use super::setup::Setup;
use super::transport::{GuardRecord, Motion, Transport};
use crate::dvrk::servo::ArmId;
use crate::motion::plan::{Primitive, limit_pull, plan_bilateral};
use crate::motion::trajectory::Trajectory;
use crate::operator::gate::{Answer, Gate, GateError};
use crate::operator::{StopCause, StopFlag};
use crate::planner;

#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    #[error(transparent)]
    Lockstep(#[from] LockstepError),
    #[error("render: {0}")]
    Render(#[from] untangle_hil::render::RenderError),
    #[error("operator gate: {0}")]
    Gate(#[from] GateError),
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    #[error("I_ref: {0}")]
    SetReference(String),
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
    /// The world at each jaw close during a motion (the HIL's ground truth, so that a bad
    /// grasp can be traced to where the jaw and the cable were when it closed).
    fn closes(&mut self, _closes: &[CloseSnapshot]) {}
    /// What the motion guards did during a motion (the contact stop, the pull limit).
    fn guards(&mut self, _guards: &[GuardRecord]) {}
    /// I_ref (Eq. 4), rendered at setup for learned SPiDERMan.
    fn reference(&mut self, _frame: &RgbImage) {}
}

/// A log that keeps nothing.
pub struct NoLog;
impl TrialLog for NoLog {}

/// The operator's controls over a trial.
pub struct Controls<'a> {
    /// Raised by a signal (or a refusal at the gate): the trial stops safely.
    pub stop: StopFlag,
    /// Asked before each primitive (`--confirm`), or [`crate::operator::gate::NoGate`].
    pub gate: &'a mut dyn Gate,
}

/// How a stopped trial ended.
#[derive(Clone, Debug, Serialize)]
pub struct StopReport {
    pub cause: StopCause,
    /// The chart state whose primitive was running or about to run.
    pub during: String,
    /// Host time of the stop (s).
    pub at: f64,
    /// The servo's jaw setpoints (rad) when the stop came, PSM1 and PSM2.
    pub jaws_at_stop: [Option<f64>; 2],
    /// Both arms lifted and opened their jaws.
    pub jaws_opened: bool,
    pub detail: String,
}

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
    /// Set when the operator (or a signal) stopped the trial: not a scored trial.
    pub stopped: Option<StopReport>,
}

/// Settle time after each primitive before the picture (s).
const SETTLE: f64 = 0.5;

/// Brings both arms up and home, then lets the cable settle. A stop during the move
/// home leaves the arms holding; the first decision then sees the flag and retreats.
fn prepare(setup: &Setup, rig: &mut impl Transport, stop: &StopFlag) -> Result<(), LockstepError> {
    rig.bring_up()?;
    let home = go_home(setup, rig);
    rig.follow(home, stop)?;
    rig.dwell(SETTLE)?;
    rig.take_events();
    Ok(())
}

/// The safe stop: the arms already hold; unless the servo is faulted (then nothing may
/// move), each lifts to the clearance and opens its jaw, and the cable settles.
fn stop_safely(
    setup: &Setup,
    rig: &mut impl Transport,
    cause: StopCause,
    state: State,
) -> Result<StopReport, LockstepError> {
    let at = rig.now().as_secs_f64();
    let jaws_at_stop = ArmId::ALL.map(|id| rig.setpoint(id).map(|s| s.jaw));
    let (jaws_opened, detail) = match rig.fault() {
        Some(f) => (
            false,
            format!(
                "servo faulted ({:?}): arms hold where they are, jaws not opened",
                f.kind
            ),
        ),
        None => {
            let moves = retreat(setup, rig);
            // A fresh flag: the retreat itself is not interrupted by the stop it serves
            // (a second signal exits at once, see `untangle sim`).
            match rig.follow(moves, &StopFlag::new())? {
                Motion::Done => match rig.dwell(SETTLE)? {
                    None => (true, "arms held, lifted clear and opened their jaws".into()),
                    Some(f) => (
                        false,
                        format!("servo faulted after the retreat: {:?}", f.kind),
                    ),
                },
                Motion::Faulted(f) => (
                    false,
                    format!("servo faulted while retreating: {:?}", f.kind),
                ),
                m => (false, format!("retreat ended early: {m:?}")),
            }
        }
    };
    Ok(StopReport {
        cause,
        during: format!("{state:?}"),
        at,
        jaws_at_stop,
        jaws_opened,
        detail: format!("{}: {detail}", cause.describe()),
    })
}

/// Runs one trial over `rig` (already built around its world) with `eyes`.
pub fn run<T: Transport>(
    setup: &Setup,
    spec: TrialSpec,
    rig: &mut T,
    eyes: &mut Eyes,
    log: &mut dyn TrialLog,
    controls: Controls<'_>,
) -> Result<TrialReport, TrialError> {
    let Controls { stop, gate } = controls;
    let mut renderer = Renderer::new(setup.camera)?;
    let look = Look::from_seed(spec.seed);
    if eyes.wants_reference() {
        let r = reference_frame(&setup.camera, &mut renderer, &look)?;
        eyes.set_reference(&r)
            .map_err(|e| TrialError::SetReference(e.to_string()))?;
        log.reference(&r);
    }
    prepare(setup, rig, &stop)?;
    let policy = Policy {
        max_actions: spec.max_actions,
        ..Policy::paper(spec.policy)
    };
    let mut chart = Chart::new(policy);
    let mut faults = Vec::new();
    let mut stopped_for: Option<String> = None;
    let mut stopped: Option<StopReport> = None;
    let (mut node_deletions, mut recovery, mut reidemeister) = (0u32, 0u32, 0u32);
    let mut decisions = 0usize;
    let (mut penetrated, mut min_gap) = (false, f64::INFINITY);
    let mut frame = rig.with_world(|w| renderer.render_world(w, &look))?;
    rig.with_world(|w| log.world(w.cable_points()));
    log.frame(rig.now().as_secs_f64(), &frame);
    while !chart.state().is_done() {
        let state = chart.state();
        let t = rig.now().as_secs_f64();
        let truth = rig.with_world(|w| Truth::of(w, &setup.camera));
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
                        Ok(mut planned) => {
                            let limited =
                                match (primitive_of(state), setup.motion.reidemeister_pull_limit_n)
                                {
                                    (Primitive::Reidemeister, Some(n)) => planned
                                        .iter_mut()
                                        .flatten()
                                        .try_for_each(|p| limit_pull(p, n)),
                                    _ => Ok(()),
                                };
                            if let Err(e) = limited {
                                faults.push(format!("motion plan: {e}"));
                                fault = Some(ChartFault::InferenceFailed);
                            } else {
                                let [pl, pr] = planned;
                                trajectories = [pl.map(|p| p.trajectory), pr.map(|p| p.trajectory)];
                            }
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
        // The operator gate, then the stop flag (a signal during perception).
        let mut interrupt = stop.raised();
        if fault.is_none() && interrupt.is_none() {
            match gate.confirm(&describe(state, &actions), &stop)? {
                Answer::Go => {}
                Answer::Refuse => {
                    stop.raise(StopCause::Operator);
                    interrupt = stop.raised();
                }
                Answer::Stopped(c) => interrupt = Some(c),
            }
        }
        if fault.is_none() && interrupt.is_none() {
            let motion = rig.follow(trajectories, &stop)?;
            let events = rig.take_events();
            log.closes(&events.closes);
            log.guards(&rig.take_guard_events());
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
                Motion::Interrupted(c) => interrupt = Some(c),
                Motion::Stopped | Motion::Done => {
                    if let Some(why) = referee::collision(&events) {
                        stopped_for = Some(why);
                    }
                }
            }
            if stopped_for.is_none()
                && fault.is_none()
                && interrupt.is_none()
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
        if let Some(cause) = interrupt {
            let report = stop_safely(setup, rig, cause, state)?;
            let t_stop = rig.now().as_secs_f64();
            log.fault(t_stop, &report.detail);
            frame = rig.with_world(|w| renderer.render_world(w, &look))?;
            rig.with_world(|w| log.world(w.cable_points()));
            log.frame(t_stop, &frame);
            let obs = Observation {
                fault: Some(Halt::OperatorAbort),
                ..Observation::default()
            };
            let record = chart.step(&obs);
            log.transition(t_stop, &record, &obs);
            stopped = Some(report);
            break;
        }
        frame = rig.with_world(|w| renderer.render_world(w, &look))?;
        let t_after = rig.now().as_secs_f64();
        rig.with_world(|w| log.world(w.cable_points()));
        log.frame(t_after, &frame);
        let truth = rig.with_world(|w| Truth::of(w, &setup.camera));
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
                    step: RecoveryStep::First,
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
    log.closes(&settle_events.closes);
    log.guards(&rig.take_guard_events());
    penetrated |= settle_events.penetration;
    min_gap = min_gap.min(settle_events.min_gap);
    let verdict = rig.with_world(|w| {
        referee::verdict_with(w, &setup.camera, ending, stopped_for.as_deref(), penetrated)
    });
    let sim_seconds = rig.now().as_secs_f64();
    rig.shutdown()?;
    Ok(TrialReport {
        spec,
        outcome: format!("{:?}", chart.state()),
        verdict,
        node_deletions,
        recovery,
        total: reidemeister + node_deletions + recovery,
        decisions,
        sim_seconds,
        min_gap,
        faults,
        stopped,
    })
}
