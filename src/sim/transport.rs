//! The seam between one trial and how its arms are reached: [`super::lockstep::Lockstep`]
//! (in-process pipes, virtual time, deterministic) or [`super::realtime::RealTime`] (UDP
//! loopback to the HIL arm servers, the servo loop on its own thread at its rate, the HIL
//! world stepped in real time). The trial, the referee, the flight log and Table I are
//! the same code over either.

use serde::Serialize;
use std::time::Duration;

use untangle_hil::pins::{RigPins, SimPin};
use untangle_hil::rig::{Mount, RigEvents};
use untangle_hil::robot::config::StreamerConfig;
use untangle_hil::robot::link::RobotTransport;
use untangle_hil::robot::psm::PsmParams;
use untangle_hil::robot::server::{ArmServer, ServerOptions};
use untangle_hil::world::{Arm as WorldArm, World};

use super::lockstep::LockstepError;
use crate::dvrk::servo::{ArmId, Event, Fault, Request, Servo, ServoConfig, ServoHandle};
use crate::dvrk::transport::{ArmPort, Link, PortOptions};
use crate::motion::regrasp::GraspOutcome;
use crate::motion::trajectory::{Setpoint, Trajectory};
use crate::operator::{StopCause, StopFlag};

/// How a commanded motion ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Motion {
    /// Both arms finished their trajectories.
    Done,
    /// The servo loop latched a fault and held the arms.
    Faulted(Fault),
    /// The jaws collided (the referee's failure A): both arms hold where they are.
    Stopped,
    /// The stop flag was raised (a signal): the tick in progress finished, then both
    /// arms hold where they are.
    Interrupted(StopCause),
}

/// The arms and the world of one trial.
pub trait Transport {
    /// The host's time (virtual in lockstep, monotonic in real time).
    fn now(&self) -> Duration;
    /// Enables and homes both arms over the protocol.
    fn bring_up(&mut self) -> Result<(), LockstepError>;
    /// Follows one trajectory per arm (`None`: that arm holds) until both are done, the
    /// servo faults, the jaws collide, or `stop` is raised (asked after every tick).
    fn follow(
        &mut self,
        plan: [Option<Trajectory>; 2],
        stop: &StopFlag,
    ) -> Result<Motion, LockstepError>;
    /// Keeps the arms holding for `seconds` (the cable settles before a picture).
    fn dwell(&mut self, seconds: f64) -> Result<Option<Fault>, LockstepError>;
    /// The jaw events since the last call (the referee reads them after every motion).
    fn take_events(&mut self) -> RigEvents;
    /// What the motion guards did since the last call.
    fn take_guard_events(&mut self) -> Vec<GuardRecord>;
    /// The servo's current setpoint of `id` (after bring-up).
    fn setpoint(&mut self, id: ArmId) -> Option<Setpoint>;
    /// The servo's latched fault, if any.
    fn fault(&mut self) -> Option<Fault>;
    /// `f` on the world as it is now (a consistent snapshot in real time).
    fn with_world<R>(&mut self, f: impl FnOnce(&World) -> R) -> R;
    /// Sends `hold` to both arms and ends the servo loop: nothing moves after this.
    fn shutdown(&mut self) -> Result<(), LockstepError>;
}

/// The dVRK's own PSM streamer file, which both simulated arms read.
pub(super) fn streamer() -> Result<StreamerConfig, LockstepError> {
    StreamerConfig::parse(
        include_str!("../../docs/streamerPSM1.json"),
        "docs/streamerPSM1.json",
    )
    .map_err(|e| LockstepError::Streamer(e.to_string()))
}

/// One simulated arm's server, speaking over `robot_end`.
pub(super) fn arm_server<T: RobotTransport>(
    streamer: &StreamerConfig,
    id: ArmId,
    robot_end: T,
) -> ArmServer<T> {
    let options = ServerOptions {
        arm: id.name().into(),
        // Homing at the dVRK's speed would spend seconds for nothing.
        params: PsmParams {
            move_speed: [2.0, 2.0, 0.5, 4.0, 4.0, 4.0],
            ..PsmParams::default()
        },
        ..ServerOptions::default()
    };
    ArmServer::new(streamer.clone(), options, robot_end)
}

/// The host's port to an arm whose datagrams come from `peer`, sequence numbers on.
pub(super) fn host_port<L: Link>(link: L, peer: std::net::SocketAddr) -> ArmPort<L> {
    ArmPort::new(
        link,
        PortOptions {
            peer: Some(peer),
            require_sequence: true,
            ..PortOptions::default()
        },
    )
}

/// What both transports assemble from their two links per arm: the host's servo over
/// the ports (PSM1, PSM2), the rig's pins, and the two arm servers with their mounts.
pub(super) struct Assembly<L: Link, T: RobotTransport> {
    pub servo: Servo<L, SimPin, SimPin>,
    pub handle: ServoHandle,
    pub pins: RigPins,
    pub arms: [ArmServer<T>; 2],
    pub mounts: [Mount; 2],
}

pub(super) fn assemble<L: Link, T: RobotTransport>(
    config: ServoConfig,
    ports: [ArmPort<L>; 2],
    arms: [ArmServer<T>; 2],
) -> Result<Assembly<L, T>, LockstepError> {
    let pins = RigPins::default();
    let (servo, handle) = Servo::new(config, ports, pins.estop.clone(), pins.enable.clone())?;
    Ok(Assembly {
        servo,
        handle,
        pins,
        arms,
        mounts: [
            Mount::default_for(WorldArm::Left),
            Mount::default_for(WorldArm::Right),
        ],
    })
}

/// What a motion guard did (`motion::guard`), as the flight log records it
/// (`/servo/guard`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GuardRecord {
    /// Transport time when the host saw the event (s).
    pub t: f64,
    pub arm: &'static str,
    /// `contact_stop`, `blind` or `pull_stop`; the grasp check's `grasp_held`,
    /// `grasp_retry`, `grasp_empty` or `grasp_unread` (`motion::regrasp`).
    pub event: &'static str,
    /// The floor's height along the table normal (m, base frame) of a contact stop; the
    /// force change of a pull stop (N); the measured jaw angle of a grasp check (rad).
    pub value: Option<f64>,
}

impl GuardRecord {
    /// The record of a guard's servo event at time `t` (`None`: another event).
    pub fn of(e: &Event, t: Duration) -> Option<Self> {
        let (id, event, value) = match *e {
            Event::ContactStop(id, floor_m) => (id, "contact_stop", Some(floor_m)),
            Event::GuardBlind(id) => (id, "blind", None),
            Event::PullStop(id, change_n) => (id, "pull_stop", Some(change_n)),
            Event::Grasp(id, g) => match g {
                GraspOutcome::Held { jaw_rad } => (id, "grasp_held", Some(jaw_rad)),
                GraspOutcome::Retry { jaw_rad } => (id, "grasp_retry", Some(jaw_rad)),
                GraspOutcome::Empty { jaw_rad } => (id, "grasp_empty", Some(jaw_rad)),
                GraspOutcome::Unread => (id, "grasp_unread", None),
            },
            _ => return None,
        };
        Some(Self {
            t: t.as_secs_f64(),
            arm: id.name(),
            event,
            value,
        })
    }
}

/// Which arms of one follow still have a trajectory to finish.
pub(super) struct Following {
    pending: [bool; 2],
    /// After this long the follow is a timeout. Generous: the safety clamps may slow a
    /// trajectory down, never by this much.
    pub limit: Duration,
}

impl Following {
    /// Sends each arm's trajectory of `plan` through `send`.
    pub fn start(
        plan: [Option<Trajectory>; 2],
        mut send: impl FnMut(Request) -> Result<(), LockstepError>,
    ) -> Result<Self, LockstepError> {
        let mut pending = [false; 2];
        let mut longest = 0.0f64;
        for (id, t) in ArmId::ALL.into_iter().zip(plan) {
            if let Some(t) = t {
                longest = longest.max(t.duration());
                pending[id.index()] = true;
                send(Request::Follow(id, t))?;
            }
        }
        Ok(Self {
            pending,
            limit: Duration::from_secs_f64(2.0 * longest + 5.0),
        })
    }

    /// Whether an arm is still moving.
    pub fn any_pending(&self) -> bool {
        self.pending.iter().any(|&p| p)
    }

    /// Reads one servo event seen at `t`: `Some` when it ends the follow (a fault), an
    /// error when the servo refused the request. A guard's event goes to `guards`.
    pub fn on_event(
        &mut self,
        e: Event,
        t: Duration,
        guards: &mut Vec<GuardRecord>,
    ) -> Result<Option<Motion>, LockstepError> {
        if let Some(g) = GuardRecord::of(&e, t) {
            if g.event == "blind" {
                tracing::warn!(
                    arm = g.arm,
                    "guarded motion without a force reading (spatial/measured_cf)"
                );
            }
            guards.push(g);
        }
        match e {
            Event::TrajectoryDone(id) => self.pending[id.index()] = false,
            Event::Faulted(f) => return Ok(Some(Motion::Faulted(f))),
            Event::Refused(r) => return Err(LockstepError::Refused(format!("{r:?}"))),
            _ => {}
        }
        Ok(None)
    }
}

/// Asks both arms to hold where they are.
pub(super) fn stop_both(
    mut send: impl FnMut(Request) -> Result<(), LockstepError>,
) -> Result<(), LockstepError> {
    for id in ArmId::ALL {
        send(Request::Stop(id))?;
    }
    Ok(())
}
