//! One simulated PSM: the dVRK operating states, homing, command acceptance, a 1.5 kHz
//! internal tick with a first-order tracking lag, joint limits, the servo watchdog, the
//! tracking-error fault, and a jaw that stalls on what the cable world says it holds.
//! Pure: time is an argument, no I/O (the wire is `server`).

use super::kinematics::{self, JAW_MAX, JAW_MIN, JOINTS, Pose};
use nalgebra::Vector3;
use std::time::Duration;

/// The dVRK's operating states (`prmOperatingState::State`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OpState {
    Disabled,
    Enabled,
    Paused,
    Fault,
}

impl OpState {
    pub fn as_str(self) -> &'static str {
        match self {
            OpState::Disabled => "DISABLED",
            OpState::Enabled => "ENABLED",
            OpState::Paused => "PAUSED",
            OpState::Fault => "FAULT",
        }
    }
}

/// What `operating_state` reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OperatingState {
    pub state: OpState,
    pub is_homed: bool,
    pub is_busy: bool,
}

/// A command the arm understands (decoded from the wire by `server`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ArmCommand {
    Enable,
    Disable,
    Home,
    Hold,
    ServoCp(Pose),
    ServoJp([f64; JOINTS]),
    MoveCp(Pose),
    JawServoJp(f64),
}

impl ArmCommand {
    fn is_motion(&self) -> bool {
        matches!(
            self,
            ArmCommand::ServoCp(_)
                | ArmCommand::ServoJp(_)
                | ArmCommand::MoveCp(_)
                | ArmCommand::JawServoJp(_)
        )
    }
}

/// Why the arm went to FAULT.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultReason {
    /// Servo commands stopped for longer than the watchdog period.
    Watchdog,
    /// Measured pose too far from the commanded one.
    TrackingError,
}

/// Parameters of the simulated arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PsmParams {
    /// Internal tick (the dVRK's PID runs at 1.5 kHz).
    pub tick: Duration,
    /// First-order lag time constant of the joints and jaw.
    pub lag: Duration,
    /// Servo watchdog: servo commands must keep coming at least this often (30 ms).
    pub watchdog: Duration,
    /// Tracking-error fault threshold on the tool tip (m).
    pub tracking_limit_m: f64,
    /// Tracking-error fault threshold on the jaw (rad).
    pub tracking_limit_jaw: f64,
    /// Joints reached by homing.
    pub home: [f64; JOINTS],
    /// Joint speeds of homing and `move_cp` (rad/s, m/s for insertion).
    pub move_speed: [f64; JOINTS],
}

impl Default for PsmParams {
    fn default() -> Self {
        Self {
            tick: Duration::from_nanos(1_000_000_000 / 1500),
            lag: Duration::from_millis(10),
            watchdog: Duration::from_millis(30),
            tracking_limit_m: 0.010,
            tracking_limit_jaw: 0.35,
            home: [0.0, 0.0, 0.12, 0.0, 0.0, 0.0],
            move_speed: [0.5, 0.5, 0.05, 1.0, 1.0, 1.0],
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    Idle,
    Homing,
    Moving([f64; JOINTS]),
    Servo,
}

/// Counters a test or a status line can read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PsmCounters {
    /// Motion commands refused because the arm was not homed and ready.
    pub refused: u64,
    /// Setpoints clamped to the joint or jaw limits.
    pub clamped: u64,
    pub ticks: u64,
}

/// The simulated arm.
#[derive(Clone, Debug)]
pub struct SimPsm {
    params: PsmParams,
    state: OpState,
    homed: bool,
    mode: Mode,
    fault: Option<FaultReason>,
    q: [f64; JOINTS],
    q_ref: [f64; JOINTS],
    jaw: f64,
    jaw_ref: f64,
    /// The angle below which the jaw cannot close: it holds something there.
    jaw_stop: Option<f64>,
    last_servo: Duration,
    now: Duration,
    last_warning: Option<&'static str>,
    pub counters: PsmCounters,
}

impl SimPsm {
    /// A powered-off arm at rest with its shaft straight down, 5 cm inserted.
    pub fn new(params: PsmParams) -> Self {
        let q = [0.0, 0.0, 0.05, 0.0, 0.0, 0.0];
        Self {
            params,
            state: OpState::Disabled,
            homed: false,
            mode: Mode::Idle,
            fault: None,
            q,
            q_ref: q,
            jaw: 0.0,
            jaw_ref: 0.0,
            jaw_stop: None,
            last_servo: Duration::ZERO,
            now: Duration::ZERO,
            last_warning: None,
            counters: PsmCounters::default(),
        }
    }

    pub fn operating_state(&self) -> OperatingState {
        OperatingState {
            state: self.state,
            is_homed: self.homed,
            is_busy: matches!(self.mode, Mode::Homing | Mode::Moving(_)),
        }
    }

    pub fn fault(&self) -> Option<FaultReason> {
        self.fault
    }
    pub fn joints(&self) -> [f64; JOINTS] {
        self.q
    }
    pub fn joint_setpoint(&self) -> [f64; JOINTS] {
        self.q_ref
    }
    /// Current tool pose in the base frame (the seam for the cable simulation's grippers).
    pub fn tool_pose(&self) -> Pose {
        kinematics::forward(&self.q)
    }
    pub fn setpoint_pose(&self) -> Pose {
        kinematics::forward(&self.q_ref)
    }
    /// Current jaw angle (rad).
    pub fn jaw(&self) -> f64 {
        self.jaw
    }
    pub fn jaw_setpoint(&self) -> f64 {
        self.jaw_ref
    }
    /// The angle the jaw has stalled at on what it holds, if it holds anything.
    pub fn jaw_stop(&self) -> Option<f64> {
        self.jaw_stop
    }

    /// What lies between the fingers (the cable world's seam): `Some(angle)` once the jaw
    /// holds something it caught at `angle`, `None` when it holds nothing. A holding jaw
    /// stalls there, as a real jaw on a cable does, and its measured angle
    /// (`jaw/measured_js`) stays open however far it is told to close; that is how the
    /// host tells an empty close from a grasp. It stalls where it is when told, if it
    /// has already closed past `angle` (the world sees the jaw once a frame), so the
    /// measured angle never jumps.
    pub fn set_jaw_blocked(&mut self, caught_at: Option<f64>) {
        self.jaw_stop = match (self.jaw_stop, caught_at) {
            (_, None) => None,
            (Some(stop), Some(_)) => Some(stop),
            (None, Some(angle)) => Some(angle.min(self.jaw)),
        };
    }
    pub fn now(&self) -> Duration {
        self.now
    }
    /// The last warning (e.g. a refused command), as the dVRK would report it.
    pub fn take_warning(&mut self) -> Option<&'static str> {
        self.last_warning.take()
    }

    fn ready(&self) -> bool {
        self.state == OpState::Enabled && self.homed && !self.operating_state().is_busy
    }

    fn warn(&mut self, what: &'static str) {
        tracing::warn!(what, "simulated PSM");
        self.last_warning = Some(what);
    }

    /// Applies a command at time `now` (the time of the tick it arrived in).
    pub fn command(&mut self, cmd: ArmCommand, now: Duration) {
        if cmd.is_motion() && !self.ready() {
            // As the dVRK: motion is refused until the arm is enabled and homed.
            self.counters.refused += 1;
            self.warn("motion command refused: arm not enabled and homed");
            return;
        }
        match cmd {
            ArmCommand::Enable => {
                if self.state != OpState::Enabled {
                    self.state = OpState::Enabled;
                    self.fault = None;
                    self.mode = Mode::Idle;
                    self.q_ref = self.q;
                    self.jaw_ref = self.jaw;
                }
            }
            ArmCommand::Disable => {
                self.state = OpState::Disabled;
                self.mode = Mode::Idle;
                self.q_ref = self.q;
            }
            ArmCommand::Home => {
                if self.state == OpState::Enabled {
                    self.homed = false;
                    self.mode = Mode::Homing;
                } else {
                    self.counters.refused += 1;
                    self.warn("home refused: arm not enabled");
                }
            }
            ArmCommand::Hold => {
                if self.state == OpState::Enabled {
                    self.mode = Mode::Idle;
                    self.q_ref = self.q;
                    self.jaw_ref = self.jaw;
                }
            }
            ArmCommand::ServoCp(pose) => {
                let mut q = kinematics::inverse(&pose, &self.q_ref);
                self.set_joint_ref(&mut q);
                self.servo_fed(now);
            }
            ArmCommand::ServoJp(mut q) => {
                self.set_joint_ref(&mut q);
                self.servo_fed(now);
            }
            ArmCommand::JawServoJp(jaw) => {
                let c = jaw.clamp(JAW_MIN, JAW_MAX);
                if c != jaw {
                    self.counters.clamped += 1;
                }
                self.jaw_ref = c;
                self.servo_fed(now);
            }
            ArmCommand::MoveCp(pose) => {
                let mut goal = kinematics::inverse(&pose, &self.q_ref);
                if kinematics::clamp_to_limits(&mut goal) {
                    self.counters.clamped += 1;
                }
                self.mode = Mode::Moving(goal);
            }
        }
    }

    fn set_joint_ref(&mut self, q: &mut [f64; JOINTS]) {
        if kinematics::clamp_to_limits(q) {
            self.counters.clamped += 1;
        }
        self.q_ref = *q;
    }

    fn servo_fed(&mut self, now: Duration) {
        self.mode = Mode::Servo;
        self.last_servo = now;
    }

    fn go_fault(&mut self, reason: FaultReason) {
        self.state = OpState::Fault;
        self.fault = Some(reason);
        self.mode = Mode::Idle;
        self.q_ref = self.q;
        self.jaw_ref = self.jaw;
        self.warn(match reason {
            FaultReason::Watchdog => "fault: servo commands stopped (watchdog)",
            FaultReason::TrackingError => "fault: tracking error",
        });
    }

    /// Advances the arm to `now` in fixed internal ticks.
    pub fn advance_to(&mut self, now: Duration) {
        while self.now + self.params.tick <= now {
            self.now += self.params.tick;
            self.tick();
        }
    }

    fn tick(&mut self) {
        self.counters.ticks += 1;
        let dt = self.params.tick.as_secs_f64();
        // Reference generators: homing and move_cp walk q_ref towards a goal at fixed speed.
        let goal = match self.mode {
            Mode::Homing => Some(self.params.home),
            Mode::Moving(g) => Some(g),
            _ => None,
        };
        if let Some(goal) = goal {
            let mut arrived = true;
            for (i, &g) in goal.iter().enumerate() {
                let step = self.params.move_speed[i] * dt;
                let d = g - self.q_ref[i];
                self.q_ref[i] += d.clamp(-step, step);
                arrived &= (g - self.q[i]).abs() < 1e-4;
            }
            if arrived {
                if self.mode == Mode::Homing {
                    self.homed = true;
                }
                self.mode = Mode::Idle;
            }
        }
        if self.state == OpState::Enabled {
            // First-order lag: x += (x_ref − x)·(1 − e^(−dt/τ)).
            let alpha = 1.0 - (-dt / self.params.lag.as_secs_f64()).exp();
            for i in 0..JOINTS {
                self.q[i] += (self.q_ref[i] - self.q[i]) * alpha;
            }
            self.jaw += (self.jaw_ref - self.jaw) * alpha;
            if let Some(stop) = self.jaw_stop {
                self.jaw = self.jaw.max(stop);
            }
        }
        if self.mode == Mode::Servo
            && self.now.saturating_sub(self.last_servo) > self.params.watchdog
        {
            self.go_fault(FaultReason::Watchdog);
            return;
        }
        if self.state == OpState::Enabled {
            let err: Vector3<f64> = self.setpoint_pose().translation - self.tool_pose().translation;
            // A jaw told to close on what it holds grips it (the dVRK closes below the
            // measured angle with a bounded effort): not a tracking error. Its error is
            // against the stop, so a jaw lagging far above it still faults.
            let jaw_ref = self.jaw_stop.map_or(self.jaw_ref, |s| self.jaw_ref.max(s));
            let jaw_err = (jaw_ref - self.jaw).abs();
            if err.norm() > self.params.tracking_limit_m || jaw_err > self.params.tracking_limit_jaw
            {
                self.go_fault(FaultReason::TrackingError);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    fn homed_arm() -> SimPsm {
        let mut arm = SimPsm::new(PsmParams::default());
        arm.command(ArmCommand::Enable, ms(0));
        arm.command(ArmCommand::Home, ms(0));
        assert!(arm.operating_state().is_busy);
        arm.advance_to(Duration::from_secs(3));
        let s = arm.operating_state();
        assert_eq!(
            (s.state, s.is_homed, s.is_busy),
            (OpState::Enabled, true, false)
        );
        arm
    }

    #[test]
    fn motion_is_refused_before_homing() {
        let mut arm = SimPsm::new(PsmParams::default());
        let before = arm.joint_setpoint();
        let target = Pose {
            translation: Vector3::new(0.01, 0.0, -0.1),
            ..arm.tool_pose()
        };
        arm.command(ArmCommand::ServoCp(target), ms(0));
        arm.command(ArmCommand::Enable, ms(0));
        arm.command(ArmCommand::ServoCp(target), ms(1));
        arm.command(ArmCommand::JawServoJp(0.5), ms(1));
        arm.advance_to(ms(100));
        assert_eq!(arm.counters.refused, 3);
        assert_eq!(arm.joint_setpoint(), before);
        assert!(arm.take_warning().is_some());
        // Once homed, the same command is accepted.
        let mut arm = homed_arm();
        arm.command(ArmCommand::ServoCp(arm.tool_pose()), arm.now());
        assert_eq!(arm.counters.refused, 0);
    }

    #[test]
    fn watchdog_faults_when_servo_commands_stop() {
        let mut arm = homed_arm();
        let pose = arm.tool_pose();
        let t0 = arm.now();
        for k in 0..20 {
            arm.command(ArmCommand::ServoCp(pose), t0 + ms(k));
            arm.advance_to(t0 + ms(k + 1));
        }
        assert_eq!(arm.operating_state().state, OpState::Enabled);
        // Silence: still fine at 29 ms, faulted just after 30 ms.
        let last = t0 + ms(19);
        arm.advance_to(last + ms(29));
        assert_eq!(arm.operating_state().state, OpState::Enabled);
        arm.advance_to(last + ms(32));
        assert_eq!(arm.operating_state().state, OpState::Fault);
        assert_eq!(arm.fault(), Some(FaultReason::Watchdog));
        // Motion is refused in FAULT until re-enabled.
        arm.command(ArmCommand::ServoCp(pose), arm.now());
        assert_eq!(arm.counters.refused, 1);
    }

    #[test]
    fn hold_stops_the_watchdog_and_the_lag_tracks_slowly() {
        let mut arm = homed_arm();
        let mut pose = arm.tool_pose();
        pose.translation.x += 0.005;
        let t0 = arm.now();
        arm.command(ArmCommand::ServoCp(pose), t0);
        arm.advance_to(t0 + ms(10));
        // After one time constant the tip has covered about 1 − 1/e of the 5 mm.
        let moved = arm.tool_pose().translation.x;
        assert!(
            (moved - 0.005 * (1.0 - (-1.0f64).exp())).abs() < 3e-4,
            "{moved}"
        );
        arm.command(ArmCommand::Hold, t0 + ms(10));
        arm.advance_to(t0 + ms(200));
        assert_eq!(arm.operating_state().state, OpState::Enabled);
    }

    #[test]
    fn a_large_servo_jump_is_a_tracking_fault() {
        let mut arm = homed_arm();
        let mut pose = arm.tool_pose();
        pose.translation.x += 0.03;
        let t0 = arm.now();
        arm.command(ArmCommand::ServoCp(pose), t0);
        arm.advance_to(t0 + ms(2));
        assert_eq!(arm.fault(), Some(FaultReason::TrackingError));
    }

    /// A jaw told it holds something stalls there however far it is told to close, grips
    /// without a tracking fault, and opens freely; an empty one closes all the way.
    #[test]
    fn a_jaw_stalls_on_what_it_holds_and_an_empty_one_closes() {
        let mut arm = homed_arm();
        let t0 = arm.now();
        // Ramps the jaw command towards `jaw` at 4 rad/s (the host's limit), 1 ms a step.
        let servo_jaw = |arm: &mut SimPsm, jaw: f64, from: u64, to: u64| {
            for k in from..to {
                let step = (jaw - arm.jaw_setpoint()).clamp(-0.004, 0.004);
                arm.command(
                    ArmCommand::JawServoJp(arm.jaw_setpoint() + step),
                    t0 + ms(k),
                );
                arm.advance_to(t0 + ms(k + 1));
            }
        };
        servo_jaw(&mut arm, 0.8, 0, 300);
        assert!((arm.jaw() - 0.8).abs() < 1e-3, "{}", arm.jaw());
        // Closing: the world reports the catch at 0.5 rad once the jaw is already past it.
        servo_jaw(&mut arm, -0.1, 300, 390);
        let when_told = arm.jaw();
        assert!(when_told < 0.5 && when_told > 0.4, "{when_told}");
        arm.set_jaw_blocked(Some(0.5));
        // A later report of the same catch does not move the stop.
        arm.set_jaw_blocked(Some(0.6));
        servo_jaw(&mut arm, -0.1, 390, 700);
        assert_eq!(arm.operating_state().state, OpState::Enabled);
        assert_eq!(arm.jaw_setpoint(), -0.1);
        assert_eq!(arm.jaw_stop(), Some(when_told));
        assert!((arm.jaw() - when_told).abs() < 1e-12, "{}", arm.jaw());
        // Opening is free; once released it closes all the way.
        servo_jaw(&mut arm, 1.0, 700, 1100);
        assert!((arm.jaw() - 1.0).abs() < 1e-3);
        arm.set_jaw_blocked(None);
        servo_jaw(&mut arm, -0.1, 1100, 1500);
        assert!((arm.jaw() + 0.1).abs() < 1e-3, "{}", arm.jaw());
        // Without a catch, a jaw held far from its command is still a tracking fault.
        arm.command(ArmCommand::JawServoJp(1.3), arm.now());
        arm.advance_to(arm.now() + ms(2));
        assert_eq!(arm.fault(), Some(FaultReason::TrackingError));
    }

    #[test]
    fn servo_setpoints_beyond_the_joint_limits_are_clamped() {
        let mut arm = homed_arm();
        let q = [0.0, 0.0, 0.5, 0.0, 0.0, 0.0];
        arm.command(ArmCommand::ServoJp(q), arm.now());
        assert_eq!(arm.joint_setpoint()[2], 0.24);
        arm.command(ArmCommand::JawServoJp(3.0), arm.now());
        assert_eq!(arm.jaw_setpoint(), JAW_MAX);
        assert_eq!(arm.counters.clamped, 2);
    }
}
