//! A simulated arm behind the wire: receives command datagrams, steps the [`SimPsm`],
//! streams state at a fixed rate and emits events. `step(now)` is the whole behaviour
//! (lockstep runs call it with virtual time); `spawn` runs it on a real-time thread.

use super::config::StreamerConfig;
use super::kinematics::JOINTS;
use super::link::RobotTransport;
use super::psm::{OperatingState, PsmParams, SimPsm};
use super::wire::{self, MAX_DATAGRAM, Snapshot, WireError};
use nalgebra::Vector3;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How a simulated arm is served.
#[derive(Clone, Debug)]
pub struct ServerOptions {
    /// The arm's name: `MovingFrame` of `measured_cp`, e.g. "PSM1".
    pub arm: String,
    /// Period of state datagrams (100 Hz by default; down to the 1.5 kHz tick).
    pub state_period: Duration,
    /// Attach a sequence number to state datagrams and require increasing ones on commands
    /// that carry one (the HIL's extension of the streamer protocol).
    pub sequence: bool,
    pub params: PsmParams,
}

impl Default for ServerOptions {
    fn default() -> Self {
        Self {
            arm: "PSM1".into(),
            state_period: Duration::from_millis(10),
            sequence: true,
            params: PsmParams::default(),
        }
    }
}

/// Datagram accounting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ServerCounters {
    pub received: u64,
    pub oversized: u64,
    pub malformed: u64,
    pub out_of_sequence: u64,
    pub unknown_commands: u64,
    pub sent: u64,
    pub send_errors: u64,
}

/// One simulated arm and its transport.
pub struct ArmServer<T: RobotTransport> {
    psm: SimPsm,
    config: StreamerConfig,
    options: ServerOptions,
    transport: T,
    rx_seq: Option<u64>,
    tx_seq: u64,
    next_publish: Duration,
    last_state: OperatingState,
    prev: Option<(Duration, [f64; JOINTS], f64)>,
    /// The force the cable exerts on the tool, base frame (N), as the world last set it.
    contact_force: Vector3<f64>,
    pub counters: ServerCounters,
}

impl<T: RobotTransport> ArmServer<T> {
    pub fn new(config: StreamerConfig, options: ServerOptions, transport: T) -> Self {
        let psm = SimPsm::new(options.params);
        let last_state = psm.operating_state();
        Self {
            psm,
            config,
            options,
            transport,
            rx_seq: None,
            tx_seq: 0,
            next_publish: Duration::ZERO,
            last_state,
            prev: None,
            contact_force: Vector3::zeros(),
            counters: ServerCounters::default(),
        }
    }

    /// The simulated arm: its tool pose and jaw angle are the seam for the cable world.
    pub fn psm(&self) -> &SimPsm {
        &self.psm
    }

    /// Sets the force the environment exerts on the tool (base frame, N), which the arm
    /// reports as `spatial/measured_cf` (a perfect wrist sensor: no noise, bias or lag).
    pub fn set_contact_force(&mut self, force: Vector3<f64>) {
        self.contact_force = force;
    }

    /// What the cable world's jaw holds ([`SimPsm::set_jaw_blocked`]).
    pub fn set_jaw_blocked(&mut self, caught_at: Option<f64>) {
        self.psm.set_jaw_blocked(caught_at);
    }

    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// Handles every waiting datagram, advances the arm to `now`, sends events and state.
    pub fn step(&mut self, now: Duration) {
        let mut buf = [0u8; MAX_DATAGRAM + 1];
        loop {
            match self.transport.try_recv(&mut buf) {
                Ok(Some((n, _from))) => self.handle(&buf[..n], now),
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(error = %e, "simulated arm: receive failed");
                    break;
                }
            }
        }
        self.psm.advance_to(now);
        let state = self.psm.operating_state();
        if state != self.last_state {
            self.last_state = state;
            if self.config.emits("operating_state") {
                let t = self.psm.now().as_secs_f64();
                let seq = self.options.sequence.then(|| {
                    self.tx_seq += 1;
                    self.tx_seq
                });
                let payload = wire::operating_state_json(&state, t);
                let bytes = wire::encode_event("operating_state", payload, seq);
                self.send(&bytes);
            }
        }
        if now >= self.next_publish {
            self.publish();
            // Drift-free and never bursting after a stall.
            self.next_publish += self.options.state_period;
            if self.next_publish <= now {
                self.next_publish = now + self.options.state_period;
            }
        }
    }

    fn handle(&mut self, bytes: &[u8], now: Duration) {
        self.counters.received += 1;
        let decoded = match wire::decode_commands(bytes, &self.config) {
            Ok(d) => d,
            Err(WireError::Oversized(n)) => {
                self.counters.oversized += 1;
                tracing::warn!(bytes = n, "simulated arm: oversized datagram dropped");
                return;
            }
            Err(e) => {
                self.counters.malformed += 1;
                tracing::warn!(error = %e, "simulated arm: datagram dropped");
                return;
            }
        };
        if self.options.sequence
            && let Some(seq) = decoded.seq
        {
            if self.rx_seq.is_some_and(|last| seq <= last) {
                self.counters.out_of_sequence += 1;
                return;
            }
            self.rx_seq = Some(seq);
        }
        for name in &decoded.unknown {
            self.counters.unknown_commands += 1;
            tracing::warn!(command = %name, "simulated arm: command not in the streamer config");
        }
        for cmd in decoded.commands {
            self.psm.command(cmd, now);
        }
    }

    fn publish(&mut self) {
        let now = self.psm.now();
        let q = self.psm.joints();
        let jaw = self.psm.jaw();
        let (qd, jawd) = match self.prev {
            Some((t, pq, pj)) if now > t => {
                let dt = (now - t).as_secs_f64();
                let mut v = [0.0; JOINTS];
                for i in 0..JOINTS {
                    v[i] = (q[i] - pq[i]) / dt;
                }
                (v, (jaw - pj) / dt)
            }
            _ => ([0.0; JOINTS], 0.0),
        };
        self.prev = Some((now, q, jaw));
        let snap = Snapshot {
            arm: &self.options.arm,
            time: now.as_secs_f64(),
            measured: self.psm.tool_pose(),
            setpoint: self.psm.setpoint_pose(),
            joints: q,
            joint_velocity: qd,
            joint_setpoint: self.psm.joint_setpoint(),
            jaw,
            jaw_velocity: jawd,
            jaw_setpoint: self.psm.jaw_setpoint(),
            wrench: {
                let f = self.contact_force;
                [f.x, f.y, f.z, 0.0, 0.0, 0.0]
            },
            operating_state: self.psm.operating_state(),
        };
        let seq = self.options.sequence.then_some(&mut self.tx_seq);
        for d in wire::encode_state(&snap, &self.config, seq) {
            self.send(&d);
        }
    }

    fn send(&mut self, bytes: &[u8]) {
        match self.transport.send(bytes) {
            Ok(()) => self.counters.sent += 1,
            Err(_) => self.counters.send_errors += 1,
        }
    }
}

/// A served arm running on its own thread in real time; stops when dropped.
pub struct RunningArm {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<ServerCounters>>,
}

impl RunningArm {
    /// Stops the thread and returns its datagram counters.
    pub fn stop(mut self) -> ServerCounters {
        self.stop.store(true, Ordering::SeqCst);
        self.handle
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for RunningArm {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Runs `server` on a thread at the arm's internal tick, on the real monotonic clock.
pub fn spawn<T: RobotTransport + 'static>(mut server: ArmServer<T>) -> std::io::Result<RunningArm> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let tick = server.options.params.tick;
    let handle = std::thread::Builder::new()
        .name(format!("hil-{}", server.options.arm))
        .spawn(move || {
            let start = Instant::now();
            let mut next = Duration::ZERO;
            while !flag.load(Ordering::SeqCst) {
                next += tick;
                let now = start.elapsed();
                if next > now {
                    std::thread::sleep(next - now);
                } else if now - next > Duration::from_millis(50) {
                    next = now; // a long stall (debugger, suspended VM): don't replay it
                }
                server.step(start.elapsed());
            }
            server.counters
        })?;
    Ok(RunningArm {
        stop,
        handle: Some(handle),
    })
}

/// Address a UDP-served arm is bound to, and where it sends state.
pub fn describe(local: SocketAddr, config: &StreamerConfig) -> String {
    format!(
        "simulated arm listening for commands on {local}, sending state to {}",
        config.destination
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::link::{PipeEnd, pipe};
    use crate::robot::psm::OpState;

    fn addr(s: &str) -> SocketAddr {
        s.parse().unwrap()
    }

    fn server() -> (ArmServer<PipeEnd>, PipeEnd) {
        let cfg =
            StreamerConfig::parse(include_str!("../../../docs/streamerPSM1.json"), "s").unwrap();
        let (arm_end, host_end) = pipe(addr("10.0.0.2:1"), addr("10.0.0.1:48051"), 64);
        (
            ArmServer::new(cfg, ServerOptions::default(), arm_end),
            host_end,
        )
    }

    fn drain(host: &PipeEnd) -> Vec<serde_json::Value> {
        let mut buf = [0u8; 2048];
        let mut out = Vec::new();
        while let Ok(Some((n, _, _))) = host.try_recv(&mut buf) {
            out.push(serde_json::from_slice(&buf[..n]).unwrap());
        }
        out
    }

    #[test]
    fn streams_state_at_100_hz_and_emits_state_events() {
        let (mut s, host) = server();
        for k in 0..=100u64 {
            s.step(Duration::from_millis(k));
        }
        let grams = drain(&host);
        assert_eq!(grams.len(), 11, "state every 10 ms over 0..=100 ms");
        assert_eq!(grams[0]["operating_state"]["State"], "DISABLED");
        host.send(br#"{"state_command":"enable","seq":1}"#).unwrap();
        s.step(Duration::from_millis(101));
        let grams = drain(&host);
        assert_eq!(grams.len(), 1);
        assert_eq!(grams[0]["operating_state"]["State"], "ENABLED");
        assert!(
            grams[0].get("measured_cp").is_none(),
            "an event carries only the event"
        );
    }

    #[test]
    fn drops_and_counts_bad_and_replayed_command_datagrams() {
        let (mut s, host) = server();
        host.send(b"not json").unwrap();
        host.send(&[b'{'; 1500]).unwrap();
        host.send(br#"{"state_command":"enable","seq":5}"#).unwrap();
        host.send(br#"{"state_command":"disable","seq":5}"#)
            .unwrap();
        host.send(br#"{"state_command":"disable","seq":4}"#)
            .unwrap();
        s.step(Duration::from_millis(1));
        assert_eq!(s.counters.malformed, 1);
        assert_eq!(s.counters.oversized, 1);
        assert_eq!(s.counters.out_of_sequence, 2);
        assert_eq!(s.psm().operating_state().state, OpState::Enabled);
    }

    #[test]
    fn faults_when_the_host_stops_sending() {
        let (mut s, host) = server();
        let mut t = Duration::ZERO;
        let ms = Duration::from_millis(1);
        host.send(br#"{"state_command":"enable"}"#).unwrap();
        host.send(br#"{"state_command":"home"}"#).unwrap();
        while !s.psm().operating_state().is_homed {
            t += ms;
            s.step(t);
            assert!(t < Duration::from_secs(5), "homing never finished");
        }
        let p = s.psm().tool_pose();
        let cmd = format!(
            r#"{{"servo_cp":{{"Goal":{{"Rotation":{:?},"Translation":[{},{},{}]}}}}}}"#,
            [
                [p.rotation[(0, 0)], p.rotation[(0, 1)], p.rotation[(0, 2)]],
                [p.rotation[(1, 0)], p.rotation[(1, 1)], p.rotation[(1, 2)]],
                [p.rotation[(2, 0)], p.rotation[(2, 1)], p.rotation[(2, 2)]]
            ],
            p.translation.x,
            p.translation.y,
            p.translation.z
        );
        for _ in 0..50 {
            host.send(cmd.as_bytes()).unwrap();
            t += ms;
            s.step(t);
            drain(&host);
        }
        assert_eq!(s.psm().operating_state().state, OpState::Enabled);
        let silent_from = t;
        while s.psm().operating_state().state != OpState::Fault {
            t += ms;
            s.step(t);
            assert!(
                t - silent_from <= Duration::from_millis(32),
                "no watchdog fault"
            );
        }
        assert!(t - silent_from > Duration::from_millis(29));
        let events: Vec<_> = drain(&host)
            .into_iter()
            .filter(|g| g["operating_state"]["State"] == "FAULT")
            .collect();
        assert!(!events.is_empty(), "the FAULT is reported on the wire");
    }
}
