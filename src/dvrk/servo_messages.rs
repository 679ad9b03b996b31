//! The servo loop's interface: the requests the host sends it and what it reports back
//! (events in order, periodic status, latched faults), carried over crossbeam channels.
//! Kept apart from [`super::servo`], whose job is the tick itself.

use super::codec::OperatingState;
use super::safety::{Flags, SafetyFault};
use super::servo_config::ArmId;
use super::transport::PortCounters;
use crate::motion::regrasp::GraspOutcome;
use crate::motion::trajectory::{Setpoint, Trajectory};
use crossbeam_channel::{Receiver, Sender};
use serde::Serialize;
use std::time::Duration;

/// What the rest of the host asks of the servo loop.
///
/// A trajectory travels by value (a few KB, fixed capacity): nothing on the tick ever
/// allocates or frees it, which a `Box` would.
#[derive(Clone, Debug, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum Request {
    /// Enable, home, wait for homed and not busy, then hold the measured pose.
    BringUp(ArmId),
    Disable(ArmId),
    /// Follow a trajectory from the arm's current setpoint (refused unless ready).
    Follow(ArmId, Trajectory),
    /// Abandon the trajectory and hold the current setpoint.
    Stop(ArmId),
    /// Clear a latched fault (refused while the e-stop is asserted).
    ResetFault,
    /// Send `hold` to both arms and end the loop.
    Shutdown,
}

/// Where an arm is in its bring-up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Phase {
    Idle,
    Enabling,
    Homing,
    Ready,
    Disabled,
}

/// Why the loop stopped the arms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum FaultKind {
    EStop,
    EStopReadError,
    /// No fresh feedback within the deadman time.
    Deadman(ArmId),
    /// A setpoint failed a stop-and-fault limit.
    Safety(ArmId, SafetyFault),
    /// The arm reported FAULT (or left ENABLED) while ready.
    ArmFault(ArmId),
    BringUpTimeout(ArmId),
    /// The "arms may move" output could not be driven.
    EnableOutput,
}

/// A latched fault and when it happened.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Fault {
    pub kind: FaultKind,
    pub at: Duration,
}

/// Why a request was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Refusal {
    NotReady(ArmId),
    Faulted,
    EStopAsserted,
}

/// Things that happened, in order.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Event {
    Ready(ArmId),
    TrajectoryDone(ArmId),
    /// The first clamp of a trajectory (the status carries the running flags).
    Clamped(ArmId, Flags),
    /// A grasp's descent stopped on contact, the tip this high along the table's normal
    /// (m, base frame; `motion::guard`).
    ContactStop(ArmId, f64),
    /// A guarded descent began with no force reading: the arm streams no
    /// `spatial/measured_cf`, so it descends to the planned height.
    GuardBlind(ArmId),
    /// A limited pull stopped short where its force had changed by this much (N;
    /// `motion::guard::PullLimit`).
    PullStop(ArmId, f64),
    /// What a grasp's check found once its close had settled (`motion::regrasp`).
    Grasp(ArmId, GraspOutcome),
    Faulted(Fault),
    FaultReset,
    Refused(Refusal),
}

/// One arm's view in a status report.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ArmStatus {
    pub phase: Phase,
    pub operating_state: Option<OperatingState>,
    #[serde(skip)]
    pub measured: Option<Setpoint>,
    #[serde(skip)]
    pub setpoint: Option<Setpoint>,
    pub following: bool,
    /// Clamp flags raised since the previous report.
    pub flags: Flags,
    pub feedback_age: Option<Duration>,
    pub link: PortCounters,
}

/// A periodic status report.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Status {
    pub tick: u64,
    pub time: Duration,
    pub fault: Option<Fault>,
    pub may_move: bool,
    pub arms: [ArmStatus; 2],
    /// Reports and events dropped because the host did not read them.
    pub dropped_reports: u64,
}

/// The host's ends of the loop's channels.
pub struct ServoHandle {
    pub requests: Sender<Request>,
    pub status: Receiver<Status>,
    pub events: Receiver<Event>,
}
