//! `--transport udp`: the trial in real time over UDP loopback. The HIL side — two arm
//! servers on loopback sockets (as `untangle hil robot` serves one) and the cable world
//! they move — is stepped on its own thread against the wall clock; the host's servo loop
//! runs on its own thread at its rate ([`crate::dvrk::runner`]) over [`UdpLink`]s, exactly
//! as against a real dVRK. The trial talks to the servo only through its channels.
//!
//! Nothing here is deterministic (the OS schedules three threads and a socket); what a
//! run measured is in [`RealTimeStats`]: the servo loop's overruns and wake-up error, the
//! HIL thread's late steps and its longest step, the datagram counters.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use untangle_hil::pins::{RigPins, SimPin};
use untangle_hil::rig::{Rig, RigEvents};
use untangle_hil::robot::link::UdpTransport;
use untangle_hil::robot::server::ServerCounters;
use untangle_hil::world::{Arm as WorldArm, World};

use super::lockstep::LockstepError;
use super::transport::{
    Following, GuardRecord, Motion, Transport, arm_server, assemble, host_port, stop_both, streamer,
};
use crate::clock::{Clock, MonotonicClock};
use crate::dvrk::runner::{self, LoopStats, RunningServo};
use crate::dvrk::servo::{ArmId, Event, Fault, Request, Servo, ServoConfig, ServoHandle, Status};
use crate::dvrk::transport::{Link, UdpLink};
use crate::motion::trajectory::{Setpoint, Trajectory};
use crate::operator::StopFlag;

pub use super::hil_thread::{ArmLink, HilStats, RealTimeStats};
use super::hil_thread::{HilThread, SharedRig, lock, socket_err, spawn_hil};

/// The servo on its thread, the HIL rig on its thread, UDP loopback between them.
pub struct RealTime<L: Link + 'static> {
    clock: MonotonicClock,
    handle: ServoHandle,
    servo: Option<RunningServo<L, SimPin, SimPin>>,
    hil: Option<HilThread>,
    rig: SharedRig,
    collision: Arc<AtomicBool>,
    pins: RigPins,
    ready: [bool; 2],
    fault: Option<Fault>,
    status: Option<Status>,
    stats: RealTimeStats,
    rate_hz: f64,
    /// What the motion guards did since the trial last asked.
    guards: Vec<GuardRecord>,
}

impl<L: Link + 'static> RealTime<L> {
    /// Binds the four loopback sockets, builds the arm servers and the rig around
    /// `world`, and starts both threads. `wrap` turns each host-side UDP link into the
    /// servo's link (the identity, or a recording wrapper on `clock`).
    pub fn start(
        world: World,
        config: ServoConfig,
        clock: MonotonicClock,
        mut wrap: impl FnMut(ArmId, UdpLink) -> L,
    ) -> Result<Self, LockstepError> {
        let streamer = streamer()?;
        let loopback: SocketAddr = ([127, 0, 0, 1], 0).into();
        let mut arms = Vec::with_capacity(2);
        let mut ports = Vec::with_capacity(2);
        for id in ArmId::ALL {
            let host =
                UdpLink::bind(loopback).map_err(socket_err(format!("{} host", id.name())))?;
            let host_addr = host
                .local_addr()
                .map_err(socket_err(format!("{} host", id.name())))?;
            let robot = UdpTransport::bind(loopback, host_addr)
                .map_err(socket_err(format!("{} arm", id.name())))?;
            let robot_addr = robot
                .local_addr()
                .map_err(socket_err(format!("{} arm", id.name())))?;
            arms.push(arm_server(&streamer, id, robot));
            ports.push(host_port(wrap(id, host), robot_addr));
        }
        let two = "one per arm";
        let parts = assemble(
            config,
            ports.try_into().ok().expect(two),
            arms.try_into().ok().expect(two),
        )?;
        let (servo, handle, pins) = (parts.servo, parts.handle, parts.pins);
        let rig = Arc::new(Mutex::new(Rig::new(world, parts.arms, parts.mounts)));
        let collision = Arc::new(AtomicBool::new(false));
        let hil = spawn_hil(rig.clone(), collision.clone())?;
        let servo =
            runner::spawn(servo, clock.clone(), None).map_err(socket_err("servo thread".into()))?;
        Ok(Self {
            clock,
            handle,
            servo: Some(servo),
            hil: Some(hil),
            rig,
            collision,
            pins,
            ready: [false; 2],
            fault: None,
            status: None,
            stats: RealTimeStats {
                servo_rate_hz: config.rate_hz,
                ..RealTimeStats::default()
            },
            rate_hz: config.rate_hz,
            guards: Vec::new(),
        })
    }

    /// The rig's pins (e-stop, pedal, enable lamp).
    pub fn pins(&self) -> &RigPins {
        &self.pins
    }

    /// What the run measured (complete after [`Transport::shutdown`]).
    pub fn stats(&self) -> &RealTimeStats {
        &self.stats
    }

    /// Ends both threads if the trial did not (an error path) and returns what the run
    /// measured.
    pub fn finish(mut self) -> RealTimeStats {
        if self.servo.is_some() || self.hil.is_some() {
            let _ = self.send(Request::Shutdown);
            self.finish_threads();
        }
        std::mem::take(&mut self.stats)
    }

    fn send(&self, r: Request) -> Result<(), LockstepError> {
        self.handle
            .requests
            .send(r)
            .map_err(|e| LockstepError::Refused(e.to_string()))
    }

    fn alive(&self) -> Result<(), LockstepError> {
        if self.hil.as_ref().is_none_or(|h| h.handle.is_finished()) {
            return Err(LockstepError::Thread("HIL rig"));
        }
        Ok(())
    }

    /// Keeps the newest status report (and so keeps the channel from filling).
    fn drain_status(&mut self) {
        while let Ok(s) = self.handle.status.try_recv() {
            self.status = Some(s);
        }
    }

    /// The next event within `wait`, noting readiness and faults.
    fn next_event(&mut self, wait: Duration) -> Result<Option<Event>, LockstepError> {
        self.drain_status();
        match self.handle.events.recv_timeout(wait) {
            Ok(e) => {
                match e {
                    Event::Ready(id) => self.ready[id.index()] = true,
                    Event::Faulted(f) => {
                        self.fault = Some(f);
                        self.stats.servo_faults.push(format!(
                            "{:?} at {:.3} s",
                            f.kind,
                            f.at.as_secs_f64()
                        ));
                    }
                    Event::FaultReset => self.fault = None,
                    _ => {}
                }
                Ok(Some(e))
            }
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => {
                self.alive()?;
                Ok(None)
            }
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {
                Err(LockstepError::Thread("servo"))
            }
        }
    }

    /// Waits for the servo loop to end (a `Shutdown` request must have been sent: the
    /// loop sends `hold` to both arms in the tick that handles it), then stops the HIL.
    fn finish_threads(&mut self) {
        if let Some(s) = self.servo.take()
            && let Some((servo, loop_stats)) = s.wait()
        {
            self.note_servo(&servo, &loop_stats);
        }
        while let Ok(e) = self.handle.events.try_recv() {
            if let Event::Faulted(f) = e {
                self.stats.servo_faults.push(format!(
                    "{:?} at {:.3} s",
                    f.kind,
                    f.at.as_secs_f64()
                ));
            }
        }
        // Let the arms act on the last `hold` before the HIL side stops.
        std::thread::sleep(Duration::from_millis(20));
        if let Some(h) = self.hil.take() {
            h.stop.store(true, Ordering::SeqCst);
            if let Ok((hil, _)) = h.handle.join() {
                self.stats.hil = hil;
            }
        }
        let r = lock(&self.rig);
        for arm in [WorldArm::Left, WorldArm::Right] {
            let c: ServerCounters = r.arm(arm).counters;
            let l = &mut self.stats.links[usize::from(arm == WorldArm::Right)];
            l.robot_received = c.received;
            l.robot_sent = c.sent;
            l.robot_dropped = c.malformed + c.oversized + c.out_of_sequence;
        }
    }

    fn note_servo(&mut self, servo: &Servo<L, SimPin, SimPin>, s: &LoopStats) {
        self.stats.servo_ticks = s.ticks;
        self.stats.servo_overruns = s.overruns;
        self.stats.servo_wake_p50_us = s.wake_error.quantile_us(0.5);
        self.stats.servo_wake_p99_us = s.wake_error.quantile_us(0.99);
        self.stats.servo_wake_p999_us = s.wake_error.quantile_us(0.999);
        self.stats.servo_wake_max_us = s.wake_error.max_us();
        for id in ArmId::ALL {
            self.stats.links[id.index()].host = servo.port(id).counters;
        }
        self.stats.dropped_reports = self.status.map_or(0, |s| s.dropped_reports);
    }
}

impl<L: Link + 'static> Drop for RealTime<L> {
    fn drop(&mut self) {
        if self.servo.is_some() || self.hil.is_some() {
            let _ = self.send(Request::Shutdown);
            self.finish_threads();
        }
    }
}

impl<L: Link + 'static> Transport for RealTime<L> {
    fn now(&self) -> Duration {
        self.clock.now()
    }

    fn bring_up(&mut self) -> Result<(), LockstepError> {
        for id in ArmId::ALL {
            self.send(Request::BringUp(id))?;
        }
        let limit = Duration::from_secs(60);
        let start = Instant::now();
        while !self.ready.iter().all(|&r| r) {
            if start.elapsed() > limit {
                return Err(LockstepError::BringUp(limit));
            }
            if let Some(Event::Faulted(f)) = self.next_event(Duration::from_millis(5))? {
                return Err(LockstepError::Refused(format!(
                    "bring-up faulted: {:?}",
                    f.kind
                )));
            }
        }
        Ok(())
    }

    /// Stops early when the HIL thread saw the jaws collide.
    fn follow(
        &mut self,
        plan: [Option<Trajectory>; 2],
        stop: &StopFlag,
    ) -> Result<Motion, LockstepError> {
        self.collision.store(false, Ordering::SeqCst);
        let mut following = Following::start(plan, |r| self.send(r))?;
        let start = Instant::now();
        while following.any_pending() {
            if start.elapsed() > following.limit {
                return Err(LockstepError::Timeout(following.limit));
            }
            if let Some(e) = self.next_event(Duration::from_millis(1))?
                && let Some(m) = following.on_event(e, self.clock.now(), &mut self.guards)?
            {
                return Ok(m);
            }
            let outcome = match stop.raised() {
                Some(cause) => Some(Motion::Interrupted(cause)),
                None => self
                    .collision
                    .load(Ordering::SeqCst)
                    .then_some(Motion::Stopped),
            };
            if let Some(m) = outcome {
                stop_both(|r| self.send(r))?;
                // One servo period for the Stop to take effect.
                std::thread::sleep(Duration::from_secs_f64(2.0 / self.rate_hz));
                return Ok(m);
            }
        }
        Ok(Motion::Done)
    }

    fn dwell(&mut self, seconds: f64) -> Result<Option<Fault>, LockstepError> {
        let end = Instant::now() + Duration::from_secs_f64(seconds);
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            if let Some(Event::Faulted(f)) = self.next_event(left.min(Duration::from_millis(5)))? {
                return Ok(Some(f));
            }
        }
        Ok(None)
    }

    fn take_events(&mut self) -> RigEvents {
        lock(&self.rig).take_events()
    }

    fn take_guard_events(&mut self) -> Vec<GuardRecord> {
        std::mem::take(&mut self.guards)
    }

    /// From a status report newer than the call (reports come every few servo ticks).
    fn setpoint(&mut self, id: ArmId) -> Option<Setpoint> {
        self.drain_status();
        if let Ok(s) = self.handle.status.recv_timeout(Duration::from_millis(100)) {
            self.status = Some(s);
        }
        self.status.and_then(|s| s.arms[id.index()].setpoint)
    }

    fn fault(&mut self) -> Option<Fault> {
        self.drain_status();
        while let Ok(Some(_)) = self.next_event(Duration::ZERO) {}
        self.fault.or(self.status.and_then(|s| s.fault))
    }

    /// On a copy taken under the HIL thread's lock, so the world goes on meanwhile.
    fn with_world<R>(&mut self, f: impl FnOnce(&World) -> R) -> R {
        let w = lock(&self.rig).world().clone();
        f(&w)
    }

    fn shutdown(&mut self) -> Result<(), LockstepError> {
        self.drain_status();
        self.send(Request::Shutdown)?;
        self.finish_threads();
        Ok(())
    }
}
