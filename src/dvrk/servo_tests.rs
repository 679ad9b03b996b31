//! Servo-loop tests on virtual time (lockstep with in-process HIL arms or a scripted
//! fake arm) and one bounded real-time test over UDP loopback.

use super::codec::{self, CommandDatagram, StateCommand};
use super::runner;
use super::servo::*;
use super::transport::{ArmPort, PortOptions, UdpLink};
use crate::alloc_count;
use crate::clock::{Clock, MonotonicClock, VirtualClock};
use crate::motion::guard::ContactGuard;
use crate::motion::regrasp::{GraspOutcome, test_check};
use crate::motion::trajectory::{Segment, Setpoint, Trajectory, Trapezoid};
use nalgebra::Vector3;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use untangle_hil::pins::{RigPins, SimPin};
use untangle_hil::robot::config::StreamerConfig;
use untangle_hil::robot::link::{PipeEnd, UdpTransport, pipe};
use untangle_hil::robot::psm::{OpState as SimOpState, PsmParams};
use untangle_hil::robot::server::{self, ArmServer, ServerOptions};

fn addr(s: &str) -> SocketAddr {
    s.parse().unwrap()
}

fn sample_config() -> StreamerConfig {
    StreamerConfig::parse(include_str!("../../docs/streamerPSM1.json"), "sample").unwrap()
}

/// Faster homing than the default, to keep tests short.
fn quick_params() -> PsmParams {
    PsmParams {
        move_speed: [1.0, 1.0, 0.2, 2.0, 2.0, 2.0],
        ..PsmParams::default()
    }
}

const ROBOT: [&str; 2] = ["10.0.0.11:5001", "10.0.0.12:5002"];
const HOST: [&str; 2] = ["10.0.0.1:48051", "10.0.0.1:48052"];

/// The host's servo loop in lockstep with two in-process simulated PSMs.
struct Rig {
    servo: Servo<PipeEnd, SimPin, SimPin>,
    handle: ServoHandle,
    arms: Vec<ArmServer<PipeEnd>>,
    pins: RigPins,
    clock: VirtualClock,
    period: Duration,
}

impl Rig {
    fn new() -> Self {
        let mut arms = Vec::new();
        let mut ports = Vec::new();
        for i in 0..2 {
            let (host_end, robot_end) = pipe(addr(HOST[i]), addr(ROBOT[i]), 64);
            let options = ServerOptions {
                arm: ArmId::ALL[i].name().into(),
                params: quick_params(),
                ..ServerOptions::default()
            };
            arms.push(ArmServer::new(sample_config(), options, robot_end));
            ports.push(ArmPort::new(
                host_end,
                PortOptions {
                    peer: Some(addr(ROBOT[i])),
                    require_sequence: true,
                    ..PortOptions::default()
                },
            ));
        }
        let pins = RigPins::default();
        let config = ServoConfig::default();
        let [p1, p2]: [ArmPort<PipeEnd>; 2] = ports.try_into().ok().unwrap();
        let (servo, handle) =
            Servo::new(config, [p1, p2], pins.estop.clone(), pins.enable.clone()).unwrap();
        Rig {
            servo,
            handle,
            arms,
            pins,
            clock: VirtualClock::new(),
            period: config.period(),
        }
    }

    /// One lockstep tick: the arms handle what was sent and publish, then the host ticks.
    fn step(&mut self) -> Flow {
        self.clock.advance(self.period);
        let now = self.clock.now();
        for a in &mut self.arms {
            a.step(now);
        }
        self.servo.tick(now)
    }

    fn events(&self) -> Vec<Event> {
        self.handle.events.try_iter().collect()
    }

    fn bring_up(&mut self) {
        for id in ArmId::ALL {
            self.handle.requests.send(Request::BringUp(id)).unwrap();
        }
        for _ in 0..5000 {
            self.step();
            if ArmId::ALL
                .iter()
                .all(|&a| self.servo.phase(a) == Phase::Ready)
            {
                return;
            }
        }
        panic!(
            "bring-up did not finish in 5 s of virtual time: {:?}",
            self.events()
        );
    }
}

fn nudge(from: &Setpoint, dx: f64, seconds: f64) -> Trajectory {
    let mut t = Trajectory::default();
    let mut target = *from;
    target.translation += Vector3::new(dx, 0.0, 0.0);
    target.jaw = 0.4;
    t.segments
        .push(Segment {
            target,
            profile: Trapezoid::fit(1.0 / seconds * 2.0, 20.0, seconds),
        })
        .unwrap();
    t
}

#[test]
fn brings_up_both_arms_through_the_dvrk_states_and_follows_a_trajectory() {
    let mut rig = Rig::new();
    // Refused before bring-up.
    let sp = Setpoint {
        translation: Vector3::new(0.0, 0.0, -0.1),
        rotation: nalgebra::UnitQuaternion::identity(),
        jaw: 0.0,
    };
    rig.handle
        .requests
        .send(Request::Follow(ArmId::Psm1, nudge(&sp, 0.01, 1.0)))
        .unwrap();
    rig.step();
    assert!(
        rig.events()
            .contains(&Event::Refused(Refusal::NotReady(ArmId::Psm1)))
    );
    rig.bring_up();
    let ev = rig.events();
    assert!(ev.contains(&Event::Ready(ArmId::Psm1)) && ev.contains(&Event::Ready(ArmId::Psm2)));
    for a in &rig.arms {
        let s = a.psm().operating_state();
        assert!(s.is_homed && s.state == SimOpState::Enabled);
    }
    assert!(
        rig.pins.enable.level(),
        "enable output high while the arms may move"
    );
    let start = rig.servo.setpoint(ArmId::Psm1).unwrap();
    rig.handle
        .requests
        .send(Request::Follow(ArmId::Psm1, nudge(&start, 0.01, 1.0)))
        .unwrap();
    let mut done = false;
    for _ in 0..1500 {
        rig.step();
        if rig.events().contains(&Event::TrajectoryDone(ArmId::Psm1)) {
            done = true;
            break;
        }
    }
    assert!(done, "trajectory never finished");
    for _ in 0..100 {
        rig.step(); // let the simulated arm's lag settle
    }
    let tip = rig.arms[0].psm().tool_pose().translation;
    let want = start.translation + Vector3::new(0.01, 0.0, 0.0);
    assert!((tip - want).norm() < 2e-4, "tip {tip} want {want}");
    assert!((rig.arms[0].psm().jaw() - 0.4).abs() < 0.01);
    // PSM2 was held in place the whole time, and nothing faulted.
    let tip2 = rig.arms[1].psm().tool_pose().translation;
    assert!((tip2 - rig.servo.setpoint(ArmId::Psm2).unwrap().translation).norm() < 1e-6);
    assert_eq!(rig.servo.fault(), None);
    let link = rig.servo.port(ArmId::Psm1).counters;
    assert_eq!(link.dropped(), 0);
    assert!(rig.arms[0].counters.out_of_sequence == 0 && rig.arms[0].counters.malformed == 0);
}

#[test]
fn the_servo_tick_allocates_nothing() {
    assert!(
        alloc_count::is_counting(),
        "the counting allocator must be installed"
    );
    let mut rig = Rig::new();
    rig.bring_up();
    let start = rig.servo.setpoint(ArmId::Psm2).unwrap();
    // The trajectory is built (and its request queued) outside the measured ticks. Its
    // move is guarded (as if −x were down) and meets contact halfway: the guard's path
    // runs inside the measured ticks too.
    let mut traj = nudge(&start, -0.02, 1.5);
    traj.guard = Some(ContactGuard {
        segment: 0,
        up: Vector3::x(),
        stop_force_n: 0.1,
        overshoot_m: 0.0,
    });
    rig.handle
        .requests
        .send(Request::Follow(ArmId::Psm2, traj))
        .unwrap();
    let mut allocs = 0;
    let mut ticks = 0;
    for k in 0..2000 {
        rig.clock.advance(rig.period);
        let now = rig.clock.now();
        if k == 700 {
            rig.arms[1].set_contact_force(Vector3::new(0.5, 0.0, 0.0));
        }
        for a in &mut rig.arms {
            a.step(now); // the simulated arms allocate; they are not the host
        }
        let before = alloc_count::thread_allocs();
        rig.servo.tick(now);
        allocs += alloc_count::thread_allocs() - before;
        ticks += 1;
        let _ = rig.handle.status.try_iter().count();
    }
    let events = rig.events();
    assert!(events.contains(&Event::TrajectoryDone(ArmId::Psm2)));
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::ContactStop(ArmId::Psm2, _)))
    );
    assert_eq!(allocs, 0, "{allocs} allocations in {ticks} ticks");
}

/// Segments to each (target, seconds), the descent in `segment` guarded along the base's z
/// at 0.1 N.
fn guarded(steps: &[(Setpoint, f64)], segment: usize) -> Trajectory {
    let mut traj = Trajectory::default();
    for &(target, seconds) in steps {
        traj.segments
            .push(Segment {
                target,
                profile: Trapezoid::fit(2.0 / seconds, 20.0, seconds),
            })
            .unwrap();
    }
    traj.guard = Some(ContactGuard {
        segment,
        up: Vector3::z(),
        stop_force_n: 0.1,
        overshoot_m: 0.0,
    });
    traj
}

/// A descent in segment 1 of a trajectory guarded along the base's z; the HIL arm reports
/// a contact force once its tip is more than `touch_below` under the start (None: never).
/// Returns the servo's events, the start's height and how far below it the setpoint went.
fn guarded_descent(touch_below: Option<f64>) -> (Vec<Event>, f64, f64) {
    let mut rig = Rig::new();
    rig.bring_up();
    let start = rig.servo.setpoint(ArmId::Psm1).unwrap();
    let mut down = start;
    down.translation.z -= 0.02;
    let traj = guarded(&[(start, 0.2), (down, 1.0), (down, 0.2), (start, 1.0)], 1);
    rig.handle
        .requests
        .send(Request::Follow(ArmId::Psm1, traj))
        .unwrap();
    let (mut events, mut lowest) = (Vec::new(), 0.0f64);
    for _ in 0..3000 {
        let depth = start.translation.z - rig.arms[0].psm().tool_pose().translation.z;
        let touching = touch_below.is_some_and(|d| depth > d);
        // A bias the guard must not mistake for contact, plus the cable pushing up.
        let f = Vector3::new(0.2, -0.1, if touching { 0.6 } else { 0.0 });
        rig.arms[0].set_contact_force(f);
        rig.step();
        let z = rig.servo.setpoint(ArmId::Psm1).unwrap().translation.z;
        lowest = lowest.max(start.translation.z - z);
        events.extend(rig.events());
        if events.contains(&Event::TrajectoryDone(ArmId::Psm1)) {
            return (events, start.translation.z, lowest);
        }
    }
    panic!("the guarded trajectory never finished: {events:?}");
}

/// The servo stops a guarded descent where the arm streams a contact force
/// (`spatial/measured_cf` over the HIL's wire), and follows the plan when none comes.
#[test]
fn a_guarded_descent_stops_where_the_arm_feels_contact() {
    let (events, _, lowest) = guarded_descent(None);
    assert!((lowest - 0.02).abs() < 1e-9, "{lowest}");
    assert!(
        !events.iter().any(|e| matches!(e, Event::ContactStop(..))),
        "{events:?}"
    );
    let (events, start_z, lowest) = guarded_descent(Some(0.008));
    let stops: Vec<f64> = events
        .iter()
        .filter_map(|e| match e {
            Event::ContactStop(ArmId::Psm1, h) => Some(*h),
            _ => None,
        })
        .collect();
    assert_eq!(stops.len(), 1, "{events:?}");
    // Felt a few ticks after the tip passed 8 mm (the arm's lag and the state period).
    assert!(lowest > 0.008 && lowest < 0.0095, "stopped {lowest} m down");
    assert!((stops[0] - (start_z - lowest)).abs() < 1e-9, "{stops:?}");
    assert!(!events.iter().any(|e| matches!(e, Event::Faulted(_))));
}

/// A guarded grasp at the HIL arm: contact 8 mm down, a close, a lift. The arm's jaw
/// stalls on a strand (`set_jaw_blocked`, as the cable world tells it) only when it closes
/// more than `catch_below` m down. Returns the servo's grasp events and how deep it went.
fn checked_grasp(catch_below: f64, retries: u8) -> (Vec<GraspOutcome>, f64, Vec<Event>) {
    let mut rig = Rig::new();
    rig.bring_up();
    let start = rig.servo.setpoint(ArmId::Psm1).unwrap();
    let (mut down, mut closed, mut up) = (start, start, start);
    down.translation.z -= 0.02;
    down.jaw = 0.5;
    closed.translation.z -= 0.02;
    closed.jaw = -0.1;
    up.jaw = -0.1;
    let mut traj = guarded(&[(down, 1.2), (closed, 0.4), (up, 1.0)], 0);
    traj.grasp_check = Some(test_check(1, retries));
    rig.handle
        .requests
        .send(Request::Follow(ArmId::Psm1, traj))
        .unwrap();
    let (mut events, mut deepest) = (Vec::new(), 0.0f64);
    for _ in 0..6000 {
        let psm = rig.arms[0].psm();
        let depth = start.translation.z - psm.tool_pose().translation.z;
        deepest = deepest.max(depth);
        let jaw = psm.jaw();
        let touching = depth > 0.008;
        rig.arms[0].set_contact_force(Vector3::new(0.0, 0.0, if touching { 0.6 } else { 0.0 }));
        let caught = rig.arms[0].psm().jaw_stop().is_some() || (jaw < 0.45 && depth > catch_below);
        rig.arms[0].set_jaw_blocked((caught && jaw < 0.46).then_some(0.45));
        rig.step();
        events.extend(rig.events());
        if events.contains(&Event::TrajectoryDone(ArmId::Psm1)) {
            let grasps = events
                .iter()
                .filter_map(|e| match e {
                    Event::Grasp(ArmId::Psm1, g) => Some(*g),
                    _ => None,
                })
                .collect();
            return (grasps, deepest, events);
        }
    }
    panic!("the grasp never finished: {events:?}");
}

/// The servo reads the HIL jaw's stall over the wire (`jaw/measured_js`): a jaw that
/// closed on nothing is tried again 1.5 mm lower and holds there; one that caught holds
/// at once; without retries the empty close is reported and the lift goes on.
#[test]
fn an_empty_close_at_the_hil_arm_is_read_and_tried_again_lower() {
    let (grasps, deepest, events) = checked_grasp(0.0088, 1);
    assert!(
        matches!(grasps[..], [GraspOutcome::Retry { jaw_rad }, GraspOutcome::Held { jaw_rad: held }] if jaw_rad < 0.0 && held > 0.4),
        "{grasps:?}"
    );
    assert!(deepest > 0.0095 && deepest < 0.0105, "{deepest}");
    assert!(
        !events.iter().any(|e| matches!(e, Event::Faulted(_))),
        "{events:?}"
    );
    let (grasps, deepest, _) = checked_grasp(0.007, 1);
    assert!(
        matches!(grasps[..], [GraspOutcome::Held { .. }]),
        "{grasps:?}"
    );
    assert!(deepest < 0.0095, "{deepest}");
    let (grasps, _, _) = checked_grasp(0.0088, 0);
    assert!(
        matches!(grasps[..], [GraspOutcome::Empty { .. }]),
        "{grasps:?}"
    );
}

/// A scripted arm on a raw pipe: sends exactly the state we choose, records commands.
struct FakeArm {
    end: PipeEnd,
    seq: u64,
}

impl FakeArm {
    fn state(&mut self, t: f64) {
        self.seq += 1;
        let d = format!(
            r#"{{"measured_cp":{{"Position":{{"Rotation":[[1,0,0],[0,-1,0],[0,0,-1]],"Translation":[0.0,0.0,-0.1]}},"Timestamp":{t},"Valid":true}},"operating_state":{{"State":"ENABLED","IsHomed":true,"IsBusy":false}},"seq":{}}}"#,
            self.seq
        );
        self.end.send(d.as_bytes()).unwrap();
    }
    fn commands(&self) -> Vec<CommandDatagram> {
        let mut buf = [0u8; 2048];
        let mut out = Vec::new();
        while let Ok(Some((n, _, _))) = self.end.try_recv(&mut buf) {
            out.push(codec::decode_command(&buf[..n]).unwrap());
        }
        out
    }
}

fn fake_rig() -> (
    Servo<PipeEnd, SimPin, SimPin>,
    ServoHandle,
    [FakeArm; 2],
    RigPins,
) {
    let mut fakes = Vec::new();
    let mut ports = Vec::new();
    for i in 0..2 {
        let (host_end, robot_end) = pipe(addr(HOST[i]), addr(ROBOT[i]), 256);
        fakes.push(FakeArm {
            end: robot_end,
            seq: 0,
        });
        ports.push(ArmPort::new(
            host_end,
            PortOptions {
                peer: Some(addr(ROBOT[i])),
                ..PortOptions::default()
            },
        ));
    }
    let pins = RigPins::default();
    let [p1, p2]: [ArmPort<PipeEnd>; 2] = ports.try_into().ok().unwrap();
    let (servo, handle) = Servo::new(
        ServoConfig::default(),
        [p1, p2],
        pins.estop.clone(),
        pins.enable.clone(),
    )
    .unwrap();
    let [f1, f2]: [FakeArm; 2] = fakes.try_into().ok().unwrap();
    (servo, handle, [f1, f2], pins)
}

/// Ticks at 1 kHz from `*t`, the fake arms reporting every `state_every` ticks.
fn run_fake(
    servo: &mut Servo<PipeEnd, SimPin, SimPin>,
    fakes: &mut [FakeArm; 2],
    t: &mut Duration,
    ticks: u32,
    state_every: Option<u32>,
) {
    for k in 0..ticks {
        *t += Duration::from_millis(1);
        if let Some(n) = state_every
            && k % n == 0
        {
            for f in fakes.iter_mut() {
                f.state(t.as_secs_f64());
            }
        }
        servo.tick(*t);
    }
}

fn ready_fake() -> (
    Servo<PipeEnd, SimPin, SimPin>,
    ServoHandle,
    [FakeArm; 2],
    RigPins,
    Duration,
) {
    let (mut servo, handle, mut fakes, pins) = fake_rig();
    for id in ArmId::ALL {
        handle.requests.send(Request::BringUp(id)).unwrap();
    }
    let mut t = Duration::ZERO;
    // Already enabled and homed: the loop sends enable, then home, then accepts the arm
    // after the grace period (it never sees busy).
    run_fake(&mut servo, &mut fakes, &mut t, 1200, Some(10));
    for f in &fakes {
        let cmds = f.commands();
        assert_eq!(cmds[0].state_command, Some(StateCommand::Enable));
        assert_eq!(cmds[1].state_command, Some(StateCommand::Home));
        assert!(cmds.last().unwrap().servo_cp.is_some());
    }
    assert!(ArmId::ALL.iter().all(|&a| servo.phase(a) == Phase::Ready));
    (servo, handle, fakes, pins, t)
}

#[test]
fn e_stop_sends_hold_within_one_tick_and_latches_until_reset() {
    let (mut servo, handle, mut fakes, pins, mut t) = ready_fake();
    assert!(pins.enable.level());
    pins.estop.set(true);
    t += Duration::from_millis(1);
    servo.tick(t);
    for f in &fakes {
        let cmds = f.commands();
        assert_eq!(cmds.len(), 1, "exactly the hold, no servo_cp: {cmds:?}");
        assert_eq!(cmds[0].hold, Some(()));
    }
    assert!(!pins.enable.level(), "arms may not move");
    assert_eq!(servo.fault().map(|f| f.kind), Some(FaultKind::EStop));
    // Released: still latched, no motion commands.
    pins.estop.set(false);
    run_fake(&mut servo, &mut fakes, &mut t, 50, Some(10));
    assert!(fakes[0].commands().iter().all(|c| c.servo_cp.is_none()));
    assert!(!pins.enable.level());
    // Reset refused while asserted, accepted once released.
    pins.estop.set(true);
    handle.requests.send(Request::ResetFault).unwrap();
    run_fake(&mut servo, &mut fakes, &mut t, 1, Some(1));
    assert!(servo.fault().is_some());
    pins.estop.set(false);
    handle.requests.send(Request::ResetFault).unwrap();
    run_fake(&mut servo, &mut fakes, &mut t, 5, Some(1));
    assert_eq!(servo.fault(), None);
    assert!(pins.enable.level());
    assert!(fakes[0].commands().iter().any(|c| c.servo_cp.is_some()));
    let ev: Vec<Event> = handle.events.try_iter().collect();
    assert!(
        ev.contains(&Event::Refused(Refusal::EStopAsserted)) && ev.contains(&Event::FaultReset)
    );
}

#[test]
fn stale_feedback_sends_hold_and_faults_within_30_ms() {
    let (mut servo, handle, mut fakes, _pins, mut t) = ready_fake();
    let _ = fakes[0].commands();
    let _ = handle.events.try_iter().count();
    // PSM2 keeps reporting; PSM1 goes silent after one last datagram.
    fakes[0].state(t.as_secs_f64());
    t += Duration::from_millis(1);
    servo.tick(t);
    let last_feedback = t;
    let mut faulted_at = None;
    for _ in 0..100 {
        t += Duration::from_millis(1);
        fakes[1].state(t.as_secs_f64());
        servo.tick(t);
        if servo.fault().is_some() {
            faulted_at = Some(t);
            break;
        }
    }
    let at = faulted_at.expect("no deadman fault");
    let age = at - last_feedback;
    assert!(
        age > Duration::from_millis(30) && age <= Duration::from_millis(31),
        "{age:?}"
    );
    assert_eq!(servo.fault().unwrap().kind, FaultKind::Deadman(ArmId::Psm1));
    for f in &fakes {
        assert_eq!(
            f.commands().last().unwrap().hold,
            Some(()),
            "hold sent to both arms"
        );
    }
    assert!(
        handle
            .events
            .try_iter()
            .any(|e| matches!(e, Event::Faulted(f) if f.kind == FaultKind::Deadman(ArmId::Psm1)))
    );
}

#[test]
fn an_unsafe_setpoint_faults_instead_of_being_sent() {
    let (mut servo, handle, mut fakes, _pins, mut t) = ready_fake();
    let _ = fakes[1].commands();
    let sp = servo.setpoint(ArmId::Psm2).unwrap();
    let mut traj = nudge(&sp, 0.0, 0.1);
    traj.segments[0].target.translation.z = 1.0; // far outside the box
    handle
        .requests
        .send(Request::Follow(ArmId::Psm2, traj))
        .unwrap();
    run_fake(&mut servo, &mut fakes, &mut t, 500, Some(5));
    assert!(matches!(
        servo.fault().map(|f| f.kind),
        Some(FaultKind::Safety(
            ArmId::Psm2,
            super::safety::SafetyFault::OutsideWorkspace
        ))
    ));
    for c in fakes[1].commands() {
        if let Some(g) = c.servo_cp {
            assert!(
                g.goal.translation[2] <= -0.02,
                "sent {:?}",
                g.goal.translation
            );
        }
    }
}

/// A report made after this call (the queue holds older ones when nobody reads it).
fn fresh_status(handle: &ServoHandle) -> Status {
    let _ = handle.status.try_iter().count();
    let _ = handle.status.recv_timeout(Duration::from_secs(1)).unwrap();
    handle.status.recv_timeout(Duration::from_secs(1)).unwrap()
}

#[test]
fn a_real_time_udp_loop_drives_the_hil_robot_over_loopback() {
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut robots = Vec::new();
    let mut ports = Vec::new();
    for id in ArmId::ALL {
        let host = UdpLink::bind(addr("127.0.0.1:0")).unwrap();
        let host_addr = host.local_addr().unwrap();
        let json = include_str!("../../docs/streamerPSM1.json")
            .replace("48051", &host_addr.port().to_string());
        let cfg = StreamerConfig::parse(&json, "loopback").unwrap();
        let transport = UdpTransport::bind(addr("127.0.0.1:0"), cfg.destination).unwrap();
        let robot_addr = transport.local_addr().unwrap();
        let options = ServerOptions {
            arm: id.name().into(),
            params: quick_params(),
            ..ServerOptions::default()
        };
        robots.push(server::spawn(ArmServer::new(cfg, options, transport)).unwrap());
        ports.push(ArmPort::new(
            host,
            PortOptions {
                peer: Some(robot_addr),
                ..PortOptions::default()
            },
        ));
    }
    let [p1, p2]: [ArmPort<UdpLink>; 2] = ports.try_into().ok().unwrap();
    let pins = RigPins::default();
    // The loopback test runs beside other tests on 2 cores: a generous deadman keeps it
    // from failing on scheduling noise (the deadman itself is tested on virtual time).
    let config = ServoConfig {
        deadman: Duration::from_millis(500),
        ..ServoConfig::default()
    };
    let (servo, handle) =
        Servo::new(config, [p1, p2], pins.estop.clone(), pins.enable.clone()).unwrap();
    let running = runner::spawn(servo, MonotonicClock::with_spin(Duration::ZERO), None).unwrap();
    for id in ArmId::ALL {
        handle.requests.send(Request::BringUp(id)).unwrap();
    }
    let mut ready = 0;
    while ready < 2 {
        assert!(Instant::now() < deadline, "bring-up over UDP timed out");
        if let Ok(e) = handle.events.recv_timeout(Duration::from_millis(100)) {
            assert!(!matches!(e, Event::Faulted(_)), "{e:?}");
            if matches!(e, Event::Ready(_)) {
                ready += 1;
            }
        }
    }
    let status = fresh_status(&handle);
    let start = status.arms[0].setpoint.unwrap();
    handle
        .requests
        .send(Request::Follow(ArmId::Psm1, nudge(&start, 0.005, 0.5)))
        .unwrap();
    loop {
        assert!(Instant::now() < deadline, "trajectory over UDP timed out");
        match handle.events.recv_timeout(Duration::from_millis(100)) {
            Ok(Event::TrajectoryDone(ArmId::Psm1)) => break,
            Ok(Event::Faulted(f)) => panic!("{f:?}"),
            _ => {}
        }
    }
    std::thread::sleep(Duration::from_millis(150));
    let latest = fresh_status(&handle);
    let measured = latest.arms[0].measured.unwrap().translation;
    let want = start.translation + Vector3::new(0.005, 0.0, 0.0);
    assert!(
        (measured - want).norm() < 5e-4,
        "measured {measured} want {want}"
    );
    assert!(latest.arms[0].link.accepted > 10);
    let (_servo, stats) = running.join().unwrap();
    for r in robots {
        let c = r.stop();
        assert_eq!((c.malformed, c.out_of_sequence), (0, 0));
    }
    assert!(stats.ticks > 100);
    assert_eq!(stats.allocs, 0, "allocations in the servo tick over UDP");
}
