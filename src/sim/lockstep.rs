//! The host's real servo loop in lockstep with the HIL rig, on virtual time.
//!
//! Every tick: the clock advances one period, both simulated PSMs handle the datagrams
//! the host sent and publish state, the cable world steps whole frames up to now with
//! each jaw following its arm, then the host's [`Servo::tick`] runs exactly as it does
//! on its own thread against a real dVRK. Nothing here waits on the wall clock, so a
//! trial is a pure function of its seed and much faster than real time.

use std::time::Duration;

use untangle_hil::pins::{RigPins, SimPin};
use untangle_hil::rig::{Mount, Rig, RigEvents};
use untangle_hil::robot::link::{PipeEnd, pipe};
use untangle_hil::world::{Arm as WorldArm, World, WorldError};

use crate::clock::{Clock, VirtualClock};
use crate::dvrk::servo::{ArmId, Event, Fault, Phase, Request, Servo, ServoConfig, ServoHandle};
use crate::dvrk::transport::Link;
use crate::motion::trajectory::{Setpoint, Trajectory};
use crate::operator::StopFlag;

pub use super::transport::Motion;
use super::transport::{
    Following, GuardRecord, Transport, arm_server, assemble, host_port, stop_both, streamer,
};

/// Why the lockstep rig could not go on.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    #[error("servo configuration: {0}")]
    Config(#[from] crate::dvrk::servo::ServoConfigError),
    #[error("the simulated world refused a step: {0}")]
    World(#[from] WorldError),
    #[error("bring-up did not finish within {0:?} of simulated time")]
    BringUp(Duration),
    #[error("a trajectory did not finish within {0:?} of simulated time")]
    Timeout(Duration),
    #[error("the servo loop refused the request: {0}")]
    Refused(String),
    #[error("streamer configuration: {0}")]
    Streamer(String),
    #[error("loopback socket {what}: {error}")]
    Socket { what: String, error: String },
    #[error("the {0} thread ended unexpectedly")]
    Thread(&'static str),
}

/// The in-process addresses of the two arms and the host's ports.
const ROBOT: [&str; 2] = ["127.0.0.2:5001", "127.0.0.2:5002"];
const HOST: [&str; 2] = ["127.0.0.1:48051", "127.0.0.1:48052"];

fn world_arm(id: ArmId) -> WorldArm {
    match id {
        ArmId::Psm1 => WorldArm::Left,
        ArmId::Psm2 => WorldArm::Right,
    }
}

/// The servo loop and the rig, stepped together.
pub struct Lockstep<L: Link> {
    servo: Servo<L, SimPin, SimPin>,
    handle: ServoHandle,
    rig: Rig<PipeEnd>,
    pins: RigPins,
    clock: VirtualClock,
    period: Duration,
    /// What the motion guards did since the trial last asked.
    guards: Vec<GuardRecord>,
}

impl<L: Link> Lockstep<L> {
    /// A rig around `world` with the default mounts, on `clock` (virtual time starting
    /// now); `wrap` turns each host-side pipe end into the servo's link (the identity, or
    /// a recording wrapper that stamps datagrams with the same clock).
    pub fn new(
        world: World,
        config: ServoConfig,
        clock: VirtualClock,
        mut wrap: impl FnMut(ArmId, PipeEnd) -> L,
    ) -> Result<Self, LockstepError> {
        let streamer = streamer()?;
        let addr = |s: &str| s.parse().expect("constant socket address");
        let mut arms = Vec::with_capacity(2);
        let mut ports = Vec::with_capacity(2);
        for (i, id) in ArmId::ALL.into_iter().enumerate() {
            let (host_end, robot_end) = pipe(addr(HOST[i]), addr(ROBOT[i]), 256);
            arms.push(arm_server(&streamer, id, robot_end));
            ports.push(host_port(wrap(id, host_end), addr(ROBOT[i])));
        }
        let two = "one per arm";
        let parts = assemble(
            config,
            ports.try_into().ok().expect(two),
            arms.try_into().ok().expect(two),
        )?;
        Ok(Self {
            servo: parts.servo,
            handle: parts.handle,
            rig: Rig::new(world, parts.arms, parts.mounts),
            pins: parts.pins,
            period: config.period(),
            clock,
            guards: Vec::new(),
        })
    }

    pub fn world(&self) -> &World {
        self.rig.world()
    }

    pub fn rig(&self) -> &Rig<PipeEnd> {
        &self.rig
    }

    pub fn now(&self) -> Duration {
        self.clock.now()
    }

    pub fn pins(&self) -> &RigPins {
        &self.pins
    }

    pub fn mount(&self, id: ArmId) -> &Mount {
        self.rig.mount(world_arm(id))
    }

    pub fn setpoint(&self, id: ArmId) -> Option<Setpoint> {
        self.servo.setpoint(id)
    }

    pub fn servo(&self) -> &Servo<L, SimPin, SimPin> {
        &self.servo
    }

    /// The jaw events since the last call (the referee reads them after every motion).
    pub fn take_events(&mut self) -> RigEvents {
        self.rig.take_events()
    }

    /// One tick: rig first (it answers what was sent last tick), then the host.
    fn tick(&mut self) -> Result<Vec<Event>, LockstepError> {
        self.clock.advance(self.period);
        let now = self.clock.now();
        self.rig.step(now)?;
        self.servo.tick(now);
        Ok(self.handle.events.try_iter().collect())
    }

    /// Enables and homes both arms (the dVRK's operating states, over the protocol).
    pub fn bring_up(&mut self) -> Result<(), LockstepError> {
        for id in ArmId::ALL {
            self.send(Request::BringUp(id))?;
        }
        let limit = Duration::from_secs(60);
        let start = self.now();
        while self.now() - start < limit {
            self.tick()?;
            if ArmId::ALL
                .iter()
                .all(|&a| self.servo.phase(a) == Phase::Ready)
            {
                return Ok(());
            }
        }
        Err(LockstepError::BringUp(limit))
    }

    fn send(&self, r: Request) -> Result<(), LockstepError> {
        self.handle
            .requests
            .send(r)
            .map_err(|e| LockstepError::Refused(e.to_string()))
    }

    /// Follows one trajectory per arm (see [`Transport::follow`]); `stop_if` (asked
    /// after every tick, after the stop flag) stops the motion as a collision would.
    pub fn follow_until(
        &mut self,
        plan: [Option<Trajectory>; 2],
        stop: &StopFlag,
        mut stop_if: impl FnMut(&Self) -> bool,
    ) -> Result<Motion, LockstepError> {
        let mut following = Following::start(plan, |r| self.send(r))?;
        let start = self.now();
        while following.any_pending() {
            if self.now() - start > following.limit {
                return Err(LockstepError::Timeout(following.limit));
            }
            for e in self.tick()? {
                let now = self.clock.now();
                if let Some(m) = following.on_event(e, now, &mut self.guards)? {
                    return Ok(m);
                }
            }
            let outcome = match stop.raised() {
                Some(cause) => Some(Motion::Interrupted(cause)),
                None => stop_if(self).then_some(Motion::Stopped),
            };
            if let Some(m) = outcome {
                stop_both(|r| self.send(r))?;
                self.tick()?;
                return Ok(m);
            }
        }
        Ok(Motion::Done)
    }
}

impl<L: Link> Transport for Lockstep<L> {
    fn now(&self) -> Duration {
        self.clock.now()
    }

    fn bring_up(&mut self) -> Result<(), LockstepError> {
        Lockstep::bring_up(self)
    }

    /// Stops early when either jaw reports a collision in the last world frame.
    fn follow(
        &mut self,
        plan: [Option<Trajectory>; 2],
        stop: &StopFlag,
    ) -> Result<Motion, LockstepError> {
        self.follow_until(plan, stop, |r| {
            let w = r.rig().world();
            w.events(WorldArm::Left).jaw_collision || w.events(WorldArm::Right).jaw_collision
        })
    }

    /// Keeps ticking for `seconds` with the arms holding (the cable settles, the arms'
    /// lag dies out) before a picture is taken.
    fn dwell(&mut self, seconds: f64) -> Result<Option<Fault>, LockstepError> {
        let end = self.now() + Duration::from_secs_f64(seconds);
        while self.now() < end {
            for e in self.tick()? {
                if let Event::Faulted(f) = e {
                    return Ok(Some(f));
                }
            }
        }
        Ok(None)
    }

    fn take_events(&mut self) -> RigEvents {
        self.rig.take_events()
    }

    fn take_guard_events(&mut self) -> Vec<GuardRecord> {
        std::mem::take(&mut self.guards)
    }

    fn setpoint(&mut self, id: ArmId) -> Option<Setpoint> {
        self.servo.setpoint(id)
    }

    fn fault(&mut self) -> Option<Fault> {
        self.servo.fault()
    }

    fn with_world<R>(&mut self, f: impl FnOnce(&World) -> R) -> R {
        f(self.rig.world())
    }

    /// The servo sends `hold` in its tick; the rig then gets one more step to act on it,
    /// and the servo is never ticked again.
    fn shutdown(&mut self) -> Result<(), LockstepError> {
        self.send(Request::Shutdown)?;
        self.clock.advance(self.period);
        let now = self.clock.now();
        self.rig.step(now)?;
        self.servo.tick(now);
        self.clock.advance(self.period);
        self.rig.step(self.clock.now())?;
        Ok(())
    }
}
