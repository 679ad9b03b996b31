//! The servo loop's tick: follows the dVRK operating states (enable, home, wait for
//! homed and not busy), interpolates each arm's trajectory, applies the safety limits,
//! sends `servo_cp` + `jaw/servo_jp`, reads state without blocking, runs the deadman
//! and the e-stop, and reports status — all through crossbeam channels, with no
//! allocation, locking or blocking I/O (`tick` is proven allocation-free by a test).
//!
//! Time is an argument: [`Servo::tick`] takes `now`; [`super::runner`] calls it at a
//! fixed rate on a [`crate::clock::Clock`].

use super::codec::{
    CommandDatagram, Frame, Goal, OpState, OperatingState, StateCommand, StateDatagram,
};
use super::pins::{EStop, EStopReading, EnableOutput};
use super::safety::Flags;
use super::transport::{ArmPort, Link};
use crate::motion::follow::{Follow, Sensed};
use crate::motion::guard::GuardEvent;
use crate::motion::trajectory::Setpoint;
use crossbeam_channel::{Receiver, Sender};
use embedded_hal::digital::{InputPin, OutputPin};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use std::time::Duration;

pub use super::servo_config::{ArmId, ServoConfig, ServoConfigError};

pub use super::servo_messages::{
    ArmStatus, Event, Fault, FaultKind, Phase, Refusal, Request, ServoHandle, Status,
};

struct Channels {
    requests: Receiver<Request>,
    status: Sender<Status>,
    events: Sender<Event>,
}

struct Arm<L: Link> {
    id: ArmId,
    port: ArmPort<L>,
    phase: Phase,
    since: Duration,
    last_command: Duration,
    home_acked: bool,
    op: Option<OperatingState>,
    measured: Option<Setpoint>,
    last_feedback: Option<Duration>,
    /// The latest force on the tool (`spatial/measured_cf`, base frame, N) and when it
    /// arrived.
    force: Option<(Vector3<f64>, Duration)>,
    /// The latest jaw angle (`jaw/measured_js`, rad) and when it arrived.
    jaw: Option<(f64, Duration)>,
    setpoint: Option<Setpoint>,
    /// The trajectory being followed.
    trajectory: Option<Follow>,
    flags: Flags,
    flagged_this_trajectory: bool,
}

/// What one state datagram carries beyond the pose.
struct Readings<'a> {
    op: &'a mut Option<OperatingState>,
    measured: &'a mut Option<Setpoint>,
    force: &'a mut Option<(Vector3<f64>, Duration)>,
    jaw: &'a mut Option<(f64, Duration)>,
    last: &'a mut Option<Duration>,
}

/// Feedback from one state datagram, merged into what the arm already knows.
fn merge_feedback(s: &StateDatagram, now: Duration, r: Readings<'_>) {
    let Readings {
        op,
        measured,
        force,
        jaw: jaw_reading,
        last,
    } = r;
    if let Some(o) = s.operating_state {
        *op = Some(o);
    }
    if let Some(cf) = &s.spatial_measured_cf {
        *force = cf.valid_force().map(|f| (Vector3::from(f), now));
    }
    let jaw = s
        .jaw_measured_js
        .as_ref()
        .filter(|j| j.valid)
        .and_then(|j| j.position.as_ref())
        .and_then(|p| p.first().copied())
        .filter(|j| j.is_finite());
    if let Some(j) = jaw {
        *jaw_reading = Some((j, now));
    }
    if let Some(cp) = s.measured_cp.as_ref().filter(|c| c.valid) {
        let f = &cp.position;
        let m = Matrix3::from_fn(|i, j| f.rotation[i][j]);
        let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        let prev_jaw = measured.map_or(0.0, |m| m.jaw);
        *measured = Some(Setpoint {
            translation: Vector3::new(f.translation[0], f.translation[1], f.translation[2]),
            rotation: r,
            jaw: jaw.unwrap_or(prev_jaw),
        });
        *last = Some(now);
    } else if let Some(j) = jaw {
        if let Some(m) = measured.as_mut() {
            m.jaw = j;
        }
        *last = Some(now);
    } else if s.measured_js.as_ref().is_some_and(|j| j.valid) {
        *last = Some(now);
    }
}

fn frame(s: &Setpoint) -> Frame {
    let m = s.rotation.to_rotation_matrix();
    let m = m.matrix();
    Frame {
        rotation: [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ],
        translation: [s.translation.x, s.translation.y, s.translation.z],
    }
}

fn state_command(c: StateCommand) -> CommandDatagram {
    CommandDatagram {
        state_command: Some(c),
        ..CommandDatagram::default()
    }
}

const HOLD: CommandDatagram = CommandDatagram {
    servo_cp: None,
    move_cp: None,
    jaw_servo_jp: None,
    state_command: None,
    hold: Some(()),
    seq: None,
    host_time: None,
};

/// Requests handled per tick (the rest wait for the next tick).
const MAX_REQUESTS_PER_TICK: usize = 8;
/// Homing that shows no sign of starting is accepted as done after this (an arm that
/// was already homed may report homed and not busy throughout).
const HOME_ACK_GRACE: Duration = Duration::from_secs(1);

/// Whether the loop goes on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Shutdown,
}

/// The servo loop's state: two arm ports, the e-stop, the enable output, the channels.
pub struct Servo<L: Link, E: InputPin, O: OutputPin> {
    config: ServoConfig,
    dt: f64,
    arms: [Arm<L>; 2],
    estop: EStop<E>,
    enable: EnableOutput<O>,
    estop_asserted: bool,
    fault: Option<Fault>,
    last_hold: Duration,
    tick: u64,
    dropped_reports: u64,
    ch: Channels,
}

impl<L: Link, E: InputPin, O: OutputPin> Servo<L, E, O> {
    /// A loop over `ports` (PSM1, PSM2). Channel capacities are fixed here, so the tick
    /// never grows a queue.
    pub fn new(
        config: ServoConfig,
        ports: [ArmPort<L>; 2],
        estop: E,
        enable: O,
    ) -> Result<(Self, ServoHandle), ServoConfigError> {
        config.validate()?;
        let (req_tx, req_rx) = crossbeam_channel::bounded(16);
        let (st_tx, st_rx) = crossbeam_channel::bounded(64);
        let (ev_tx, ev_rx) = crossbeam_channel::bounded(256);
        let [p1, p2] = ports;
        let arm = |id, port| Arm {
            id,
            port,
            phase: Phase::Idle,
            since: Duration::ZERO,
            last_command: Duration::ZERO,
            home_acked: false,
            op: None,
            measured: None,
            force: None,
            jaw: None,
            last_feedback: None,
            setpoint: None,
            trajectory: None,
            flags: Flags::default(),
            flagged_this_trajectory: false,
        };
        let servo = Self {
            dt: 1.0 / config.rate_hz,
            estop: EStop::new(estop, config.estop_active),
            enable: EnableOutput::new(enable),
            config,
            arms: [arm(ArmId::Psm1, p1), arm(ArmId::Psm2, p2)],
            estop_asserted: false,
            fault: None,
            last_hold: Duration::ZERO,
            tick: 0,
            dropped_reports: 0,
            ch: Channels {
                requests: req_rx,
                status: st_tx,
                events: ev_tx,
            },
        };
        let handle = ServoHandle {
            requests: req_tx,
            status: st_rx,
            events: ev_rx,
        };
        Ok((servo, handle))
    }

    pub fn config(&self) -> &ServoConfig {
        &self.config
    }
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }
    pub fn phase(&self, arm: ArmId) -> Phase {
        self.arms[arm.index()].phase
    }
    pub fn setpoint(&self, arm: ArmId) -> Option<Setpoint> {
        self.arms[arm.index()].setpoint
    }
    pub fn port(&self, arm: ArmId) -> &ArmPort<L> {
        &self.arms[arm.index()].port
    }

    fn emit(&mut self, e: Event) {
        if self.ch.events.try_send(e).is_err() {
            self.dropped_reports += 1;
        }
    }

    fn raise(&mut self, kind: FaultKind, now: Duration) {
        if self.fault.is_some() {
            return; // latched: the first cause is the one reported
        }
        let f = Fault { kind, at: now };
        self.fault = Some(f);
        for arm in &mut self.arms {
            arm.trajectory = None;
            if arm.port.peer().is_some() {
                arm.port.send(&HOLD, now.as_secs_f64());
            }
        }
        self.last_hold = now;
        self.emit(Event::Faulted(f));
    }

    /// One tick at time `now`.
    pub fn tick(&mut self, now: Duration) -> Flow {
        self.tick += 1;
        let t = now.as_secs_f64();
        // 1. E-stop, first: asserted → hold in this very tick.
        match self.estop.poll() {
            EStopReading::Released => self.estop_asserted = false,
            EStopReading::Asserted => {
                self.estop_asserted = true;
                self.raise(FaultKind::EStop, now);
            }
            EStopReading::ReadError => {
                self.estop_asserted = true;
                self.raise(FaultKind::EStopReadError, now);
            }
        }
        // 2. Requests.
        for _ in 0..MAX_REQUESTS_PER_TICK {
            let Ok(req) = self.ch.requests.try_recv() else {
                break;
            };
            if self.handle(req, now) == Flow::Shutdown {
                for arm in &mut self.arms {
                    arm.port.send(&HOLD, t);
                }
                let _ = self.enable.set(false);
                return Flow::Shutdown;
            }
        }
        // 3. Feedback, without blocking.
        for arm in &mut self.arms {
            let Arm {
                port,
                op,
                measured,
                force,
                jaw,
                last_feedback,
                ..
            } = arm;
            port.poll(|s| {
                let r = Readings {
                    op: &mut *op,
                    measured: &mut *measured,
                    force: &mut *force,
                    jaw: &mut *jaw,
                    last: &mut *last_feedback,
                };
                merge_feedback(s, now, r)
            });
        }
        // 4. Bring-up, deadman and the arms' own faults.
        for i in 0..2 {
            if let Some(kind) = self.supervise(i, now) {
                self.raise(kind, now);
            }
        }
        // 5. Motion, or hold while faulted.
        if self.fault.is_some() {
            if now.saturating_sub(self.last_hold) >= self.config.hold_resend {
                for arm in &mut self.arms {
                    if arm.port.peer().is_some() {
                        arm.port.send(&HOLD, t);
                    }
                }
                self.last_hold = now;
            }
        } else {
            // Whose grasp check is reading the jaw or retrying: an arm that has closed
            // waits for the other's.
            let busy = self
                .arms
                .each_ref()
                .map(|a| a.trajectory.as_ref().is_some_and(Follow::check_busy));
            for i in 0..2 {
                if let Err(kind) = self.servo_arm(i, now, busy[1 - i]) {
                    self.raise(kind, now);
                    break;
                }
            }
        }
        // 6. The "arms may move" output.
        let may_move = self.fault.is_none() && !self.estop_asserted;
        if !self.enable.set(may_move) {
            self.raise(FaultKind::EnableOutput, now);
        }
        // 7. Status.
        if self
            .tick
            .is_multiple_of(u64::from(self.config.status_every))
        {
            let report = self.status(now, may_move);
            for arm in &mut self.arms {
                arm.flags = Flags::default();
            }
            if self.ch.status.try_send(report).is_err() {
                self.dropped_reports += 1;
            }
        }
        Flow::Continue
    }

    fn handle(&mut self, req: Request, now: Duration) -> Flow {
        let t = now.as_secs_f64();
        match req {
            Request::BringUp(id) => {
                if self.fault.is_some() {
                    self.emit(Event::Refused(Refusal::Faulted));
                    return Flow::Continue;
                }
                let arm = &mut self.arms[id.index()];
                if matches!(arm.phase, Phase::Idle | Phase::Disabled) {
                    arm.phase = Phase::Enabling;
                    arm.since = now;
                    arm.last_command = now;
                    arm.port.send(&state_command(StateCommand::Enable), t);
                }
            }
            Request::Disable(id) => {
                let arm = &mut self.arms[id.index()];
                arm.phase = Phase::Disabled;
                arm.trajectory = None;
                arm.setpoint = None;
                arm.port.send(&state_command(StateCommand::Disable), t);
            }
            Request::Follow(id, traj) => {
                if self.fault.is_some() {
                    self.emit(Event::Refused(Refusal::Faulted));
                    return Flow::Continue;
                }
                let arm = &mut self.arms[id.index()];
                match (arm.phase, arm.setpoint) {
                    (Phase::Ready, Some(sp)) => {
                        arm.trajectory = Some(Follow::new(traj, sp, now));
                        arm.flagged_this_trajectory = false;
                    }
                    _ => self.emit(Event::Refused(Refusal::NotReady(id))),
                }
            }
            Request::Stop(id) => self.arms[id.index()].trajectory = None,
            Request::ResetFault => {
                if self.estop_asserted {
                    self.emit(Event::Refused(Refusal::EStopAsserted));
                } else if self.fault.take().is_some() {
                    for arm in &mut self.arms {
                        // Re-synchronise on the measured pose: no jump after a hold.
                        arm.setpoint = if arm.phase == Phase::Ready {
                            arm.measured
                        } else {
                            None
                        };
                        arm.last_feedback = arm.last_feedback.max(Some(now));
                        if arm.phase == Phase::Ready
                            && arm.op.is_some_and(|o| o.state != OpState::Enabled)
                        {
                            arm.phase = Phase::Idle;
                        }
                    }
                    self.emit(Event::FaultReset);
                }
            }
            Request::Shutdown => return Flow::Shutdown,
        }
        Flow::Continue
    }

    /// Advances arm `i`'s bring-up and checks its feedback; `Some` is a new fault.
    fn supervise(&mut self, i: usize, now: Duration) -> Option<FaultKind> {
        let cfg = self.config;
        let arm = &mut self.arms[i];
        let t = now.as_secs_f64();
        let op = arm.op;
        match arm.phase {
            Phase::Idle | Phase::Disabled => None,
            Phase::Enabling | Phase::Homing if now - arm.since > cfg.bringup_timeout => {
                Some(FaultKind::BringUpTimeout(arm.id))
            }
            Phase::Enabling => {
                if op.is_some_and(|o| o.state == OpState::Enabled) {
                    arm.phase = Phase::Homing;
                    arm.home_acked = false;
                    arm.since = now;
                    arm.last_command = now;
                    arm.port.send(&state_command(StateCommand::Home), t);
                } else if now - arm.last_command >= cfg.command_retry {
                    arm.last_command = now;
                    arm.port.send(&state_command(StateCommand::Enable), t);
                }
                None
            }
            Phase::Homing => {
                let o = op?;
                if o.is_busy || !o.is_homed {
                    arm.home_acked = true;
                }
                let done = o.state == OpState::Enabled
                    && o.is_homed
                    && !o.is_busy
                    && (arm.home_acked || now - arm.since >= HOME_ACK_GRACE);
                if !done {
                    return None;
                }
                let m = arm.measured?;
                if let Err(e) = cfg.limits[i].check_start(&m) {
                    return Some(FaultKind::Safety(arm.id, e));
                }
                arm.phase = Phase::Ready;
                arm.setpoint = Some(m);
                arm.last_feedback = arm.last_feedback.max(Some(now));
                let id = arm.id;
                self.emit(Event::Ready(id));
                None
            }
            Phase::Ready => {
                if op.is_some_and(|o| o.state != OpState::Enabled) {
                    return Some(FaultKind::ArmFault(arm.id));
                }
                match arm.last_feedback {
                    Some(last) if now.saturating_sub(last) <= cfg.deadman => None,
                    _ => Some(FaultKind::Deadman(arm.id)),
                }
            }
        }
    }

    /// Sends arm `i`'s setpoint for this tick (trajectory or hold-in-place).
    fn servo_arm(&mut self, i: usize, now: Duration, others_busy: bool) -> Result<(), FaultKind> {
        let limits = self.config.limits[i];
        let dt = self.dt;
        let deadman = self.config.deadman;
        let arm = &mut self.arms[i];
        let (Phase::Ready, Some(prev)) = (arm.phase, arm.setpoint) else {
            return Ok(());
        };
        let (mut guard_event, mut grasp) = (None, None);
        let (target, done) = match &mut arm.trajectory {
            Some(follow) => {
                // A reading older than the deadman is no reading: the guards see it stop.
                let fresh = |t: &Duration| now.saturating_sub(*t) <= deadman;
                let sensed = Sensed {
                    force: arm.force.filter(|(_, t)| fresh(t)).map(|(f, _)| f),
                    jaw: arm.jaw.filter(|(_, t)| fresh(t)).map(|(j, _)| j),
                };
                let step = follow.tick(now, others_busy, &prev, sensed);
                (guard_event, grasp) = (step.guard, step.grasp);
                (step.target, step.over)
            }
            None => (prev, false),
        };
        let (out, flags) = limits
            .filter(&prev, &target, dt)
            .map_err(|e| FaultKind::Safety(arm.id, e))?;
        let cmd = CommandDatagram {
            servo_cp: Some(Goal { goal: frame(&out) }),
            jaw_servo_jp: Some(Goal { goal: [out.jaw] }),
            ..CommandDatagram::default()
        };
        arm.port.send(&cmd, now.as_secs_f64());
        arm.setpoint = Some(out);
        arm.flags = Flags(arm.flags.0 | flags.0);
        let id = arm.id;
        let first_flag = flags.any() && arm.trajectory.is_some() && !arm.flagged_this_trajectory;
        if first_flag {
            arm.flagged_this_trajectory = true;
        }
        // Done only once the filtered setpoint has caught up with the end.
        let finished =
            done && flags.0 & (Flags::SPEED | Flags::ANGULAR_SPEED | Flags::JAW_SPEED) == 0;
        if finished {
            arm.trajectory = None;
        }
        if first_flag {
            self.emit(Event::Clamped(id, flags));
        }
        match guard_event {
            Some(GuardEvent::Contact { floor_m }) => self.emit(Event::ContactStop(id, floor_m)),
            Some(GuardEvent::Blind) => self.emit(Event::GuardBlind(id)),
            Some(GuardEvent::PullStop { change_n }) => self.emit(Event::PullStop(id, change_n)),
            None => {}
        }
        if let Some(g) = grasp {
            self.emit(Event::Grasp(id, g));
        }
        if finished {
            self.emit(Event::TrajectoryDone(id));
        }
        Ok(())
    }

    fn status(&self, now: Duration, may_move: bool) -> Status {
        let arm_status = |a: &Arm<L>| ArmStatus {
            phase: a.phase,
            operating_state: a.op,
            measured: a.measured,
            setpoint: a.setpoint,
            following: a.trajectory.is_some(),
            flags: a.flags,
            feedback_age: a.last_feedback.map(|l| now.saturating_sub(l)),
            link: a.port.counters,
        };
        Status {
            tick: self.tick,
            time: now,
            fault: self.fault,
            may_move,
            arms: [arm_status(&self.arms[0]), arm_status(&self.arms[1])],
            dropped_reports: self.dropped_reports,
        }
    }
}
