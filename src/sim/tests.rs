//! The closed loop's contracts: determinism (two lockstep runs of one seed write the same
//! flight log, byte for byte), replay (replaying a log agrees with it, and a tampered
//! log is caught at the first divergence), the safe stop (a stop raised mid-primitive
//! holds, lifts, opens the jaws and closes the log), and the real-time UDP transport.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use untangle_statechart::PaperPolicy;

use super::perceive::{Eyes, SourceSpec};
use super::replay::replay;
use super::run::{Run, TransportKind, run, run_wrapped, scene_for};
use super::setup::Setup;
use super::trial::{Controls, TrialSpec};
use crate::dvrk::servo::ArmId;
use crate::dvrk::transport::Link;
use crate::operator::gate::{Answer, Gate, GateError, NoGate};
use crate::operator::{StopCause, StopFlag};
use untangle_hil::world::World;

struct Scratch(PathBuf);
impl Scratch {
    fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("untangle-sim-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }
}
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn oracle() -> SourceSpec {
    SourceSpec {
        mode: "oracle".into(),
        oracle_noise: 1.5,
        clearance: None,
        models: "models".into(),
        oracle_soft_tau_px: SourceSpec::DEFAULT_ORACLE_SOFT_TAU_PX,
        oracle_clear_run: SourceSpec::DEFAULT_ORACLE_CLEAR_RUN,
    }
}

/// The tier-1 scene these tests share (base seed 7, trial 0), the oracle's eyes on it,
/// and a run of at most `max_actions` primitives logged to `log_path` over `transport`.
fn tier1_run(
    setup: &Setup,
    max_actions: u32,
    log_path: PathBuf,
    transport: TransportKind,
) -> (Run<'_>, World, Eyes) {
    let (world, seed) = scene_for(1, 7, 0).expect("a tier-1 scene");
    let spec = TrialSpec {
        tier: 1,
        seed,
        policy: PaperPolicy::HLS,
        max_actions,
    };
    let source = oracle();
    let eyes = Eyes::new(source.build(seed).unwrap(), setup.contour.clone());
    let r = Run {
        setup,
        spec,
        source,
        log_path,
        frames: None,
        transport,
    };
    (r, world, eyes)
}

/// A short trial (Reidemeister + two more primitives) on tier 1, logged to `path`.
fn short_trial(setup: &Setup, path: PathBuf) -> super::run::RunOutcome {
    let (r, world, mut eyes) = tier1_run(setup, 3, path, TransportKind::Lockstep);
    let controls = Controls {
        stop: StopFlag::new(),
        gate: &mut NoGate,
    };
    run(&r, world, &mut eyes, controls).unwrap()
}

#[test]
fn the_clearance_check_is_recorded_in_the_perception_spec_and_old_logs_read_as_off() {
    use crate::perception::clearance::ClearanceConfig;
    // A log from before the check: no field, so no check on replay.
    let old = serde_json::json!({"mode": "learned", "oracle_noise": 0.0, "models": "models"});
    let spec: SourceSpec = serde_json::from_value(old).unwrap();
    assert_eq!(spec.clearance, None);
    // Nor a soft-offset oracle: logs from before it read as the most-clearance oracle
    // they ran, and the default oracle records its τ.
    assert_eq!(spec.oracle_soft_tau_px, None);
    assert_eq!(
        serde_json::to_value(oracle()).unwrap()["oracle_soft_tau_px"],
        serde_json::json!(3.0)
    );
    // Off leaves no field (the log reads as before); on round-trips every setting.
    assert!(
        serde_json::to_value(oracle())
            .unwrap()
            .get("clearance")
            .is_none()
    );
    let on = SourceSpec {
        clearance: Some(ClearanceConfig {
            reach_px: 20.0,
            ..ClearanceConfig::default()
        }),
        ..oracle()
    };
    let back: SourceSpec = serde_json::from_value(serde_json::to_value(&on).unwrap()).unwrap();
    assert_eq!(back, on);
    // Logs from before the clear run read as the plain soft mean they ran; the default
    // oracle records which it is only when it is the clear run.
    assert!(!spec.oracle_clear_run);
    assert_eq!(
        serde_json::to_value(oracle())
            .unwrap()
            .get("oracle_clear_run")
            .is_some(),
        SourceSpec::DEFAULT_ORACLE_CLEAR_RUN
    );
    let run = SourceSpec {
        oracle_clear_run: true,
        ..oracle()
    };
    let back: SourceSpec = serde_json::from_value(serde_json::to_value(&run).unwrap()).unwrap();
    assert_eq!(back, run);
    // The clear run without a τ (a hand-edited log) is refused by name.
    let no_tau = SourceSpec {
        oracle_soft_tau_px: None,
        oracle_clear_run: true,
        ..oracle()
    };
    let err = no_tau.build(1).err().expect("refused").to_string();
    assert!(err.contains("oracle_clear_run"), "{err}");
    // A τ no softmax can use (a hand-edited log) is an error naming the field.
    for bad in [0.0, -3.0, f64::NAN] {
        let spec = SourceSpec {
            oracle_soft_tau_px: Some(bad),
            ..oracle()
        };
        let err = spec.build(1).err().expect("a bad τ is refused").to_string();
        assert!(err.contains("oracle_soft_tau_px"), "{err}");
    }
}

#[test]
fn two_lockstep_runs_of_one_seed_write_identical_logs_and_replay_agrees() {
    let dir = Scratch::new("determinism");
    let setup = Setup::hil().unwrap();
    let a = short_trial(&setup, dir.0.join("a.mcap"));
    let b = short_trial(&setup, dir.0.join("b.mcap"));
    assert_eq!(a.summary.dropped, 0, "lockstep recording never drops");
    assert!(a.report.decisions >= 2, "{:?}", a.report);
    // Commands and states were recorded (the servo ran over the protocol).
    assert!(
        a.summary
            .messages
            .get("/dvrk/PSM1/command")
            .copied()
            .unwrap_or(0)
            > 1000
    );
    assert!(
        a.summary
            .messages
            .get("/dvrk/PSM2/state")
            .copied()
            .unwrap_or(0)
            > 100
    );
    let (fa, fb) = (
        std::fs::read(&a.log).unwrap(),
        std::fs::read(&b.log).unwrap(),
    );
    assert!(
        fa == fb,
        "same seed, different flight logs ({} vs {} bytes)",
        fa.len(),
        fb.len()
    );
    assert_eq!(a.report.verdict, b.report.verdict);
    closes_are_recorded_in_pairs(&a.log);
    log_states_are_what_the_oracle_saw(&a.log, &setup);

    let r = replay(&a.log).unwrap();
    assert_eq!(r.divergence, None);
    assert_eq!(r.decisions, a.report.decisions);
    assert!(r.transitions >= 1);
}

/// `dataset --from-logs` labels each picture of the log with the cable logged with it: one
/// state per decision (and the last picture), the scene's knot, and labels that agree
/// with what the oracle's eyes (the same ground truth, 1.5 px noise) saw at each decision.
fn log_states_are_what_the_oracle_saw(log: &std::path::Path, setup: &Setup) {
    let states = crate::dataset::from_logs::states_of_log(log, 4, &setup.camera).unwrap();
    let msgs = crate::record::read(log).unwrap();
    let decisions: Vec<serde_json::Value> = msgs
        .iter()
        .filter(|m| m.topic == super::run::TOPIC_DECISION)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    assert!(states.len() == decisions.len() || states.len() == decisions.len() + 1);
    let (world, _) = scene_for(1, 7, 0).unwrap();
    let knot = world.knots()[0].name();
    for (i, (s, d)) in states.iter().zip(&decisions).enumerate() {
        assert_eq!((s.episode, s.tier, s.truth.knot.as_str()), (4, 1, knot));
        assert_eq!((s.step, s.reidemeister), (i.saturating_sub(1), i > 0));
        for kp in d["seen"]["keypoints"].as_array().unwrap() {
            let label = match kp[0].as_str().unwrap() {
                "left" => s.left,
                "right" => s.right,
                "pull" => s.pull.unwrap(),
                "hold" => s.hold.unwrap(),
                other => panic!("keypoint {other}"),
            };
            let seen = [kp[1][0].as_f64().unwrap(), kp[1][1].as_f64().unwrap()];
            let err = (seen[0] - label.px[0]).hypot(seen[1] - label.px[1]);
            assert!(
                err < 8.0,
                "decision {i}: {kp} against the label {:?}",
                label.px
            );
        }
    }
}

/// The log's jaw closes: every catch follows a start of its jaw's close (taken before the
/// frame, so earlier) since its last catch, and names the strands held; a start names none
/// unless it resumes a paused close of a jaw that caught.
/// And its contact stops (`/servo/guard`): there are some, and each jaw that stopped closes;
/// and its grasp checks, each of which read the jaw as holding exactly when it had caught.
fn closes_are_recorded_in_pairs(log: &std::path::Path) {
    let msgs = crate::record::read(log).unwrap();
    let closes: Vec<serde_json::Value> = msgs
        .iter()
        .filter(|m| m.topic == super::run::TOPIC_CLOSE)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    let mut began = [None, None];
    let mut caught_by = [0u32; 2];
    for c in &closes {
        let arm = usize::from(c["arm"] == "right");
        let t = c["t"].as_f64().unwrap();
        let held = c["held"].as_array().unwrap();
        assert_eq!(c["cable"].as_array().unwrap().len(), 101, "{c}");
        assert_eq!(c["jaws"].as_array().unwrap().len(), 2, "{c}");
        match c["phase"].as_str().unwrap() {
            "began" => {
                // Holding already: a paused close going on, after this jaw's catch.
                assert!(held.is_empty() || caught_by[arm] > 0, "{c}");
                began[arm] = Some(t);
            }
            "caught" => {
                assert!(!held.is_empty(), "{c}");
                assert!(
                    began[arm].is_some_and(|b| b < t),
                    "a catch with no start: {c}"
                );
                // The next catch of this jaw needs a close of its own.
                began[arm] = None;
                caught_by[arm] += 1;
            }
            other => panic!("phase {other}"),
        }
    }
    let caught: u32 = caught_by.iter().sum();
    assert!(caught >= 2, "{caught} catches in {} closes", closes.len());
    // The contact stops: each is followed by its jaw's close (PSM1 is the left arm).
    let stops: Vec<serde_json::Value> = msgs
        .iter()
        .filter(|m| m.topic == super::run::TOPIC_GUARD)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    assert!(
        stops.iter().any(|g| g["event"] == "contact_stop"),
        "no contact stop in {} guard records",
        stops.len()
    );
    let mut checks = 0;
    for g in &stops {
        assert!(g["value"].as_f64().is_some_and(f64::is_finite), "{g}");
        let arm = if g["arm"] == "PSM1" { "left" } else { "right" };
        let t = g["t"].as_f64().unwrap();
        if g["event"] != "contact_stop" {
            // The host's reading of the jaw agrees with what the world's jaw holds: the
            // jaw's last close record before the check is a catch exactly when it held.
            let last = closes
                .iter()
                .rev()
                .find(|c| c["arm"] == arm && c["t"].as_f64().unwrap() < t)
                .unwrap_or_else(|| panic!("a grasp check with no close before it: {g}"));
            match g["event"].as_str().unwrap() {
                "grasp_held" => assert_eq!(last["phase"], "caught", "{g} after {last}"),
                "grasp_empty" | "grasp_retry" => {
                    assert_eq!(last["phase"], "began", "{g} after {last}")
                }
                other => panic!("guard event {other}: {g}"),
            }
            checks += 1;
            continue;
        }
        let closes_after = closes.iter().any(|c| {
            c["arm"] == arm
                && c["phase"] == "began"
                && (t..t + 10.0).contains(&c["t"].as_f64().unwrap())
        });
        assert!(closes_after, "a contact stop with no close after it: {g}");
    }
    assert!(
        checks >= 2,
        "{checks} grasp checks in {} guard records",
        stops.len()
    );
}

/// Copies the flight log `from` to `to` without the servo's topics, passing each JSON
/// message through `edit` (false: leave the message out).
fn rewrite_log(
    from: &std::path::Path,
    to: &std::path::Path,
    mut edit: impl FnMut(&str, &mut serde_json::Value) -> bool,
) {
    use crate::record::{Backpressure, Recorder, read};
    let rec = Recorder::create(to, 1024, Backpressure::Block).unwrap();
    let tx = rec.sender();
    for m in read(from).unwrap() {
        let topic: &'static str = Box::leak(m.topic.clone().into_boxed_str());
        if m.schema == "foxglove.CompressedImage" {
            let img = m.compressed_image().unwrap();
            tx.image(m.log_time, &img.frame_id, img.data);
        } else if !m.topic.starts_with("/dvrk/") {
            let mut v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            if edit(topic, &mut v) {
                tx.json(topic, m.log_time, &v);
            }
        }
    }
    drop(tx);
    rec.finish().unwrap();
}

#[test]
fn replay_reports_the_first_divergence_of_a_tampered_log() {
    let dir = Scratch::new("tamper");
    let setup = Setup::hil().unwrap();
    let a = short_trial(&setup, dir.0.join("a.mcap"));
    // The first decision's grasp moved by 5 px.
    let tampered = dir.0.join("t.mcap");
    let mut changed = false;
    rewrite_log(&a.log, &tampered, |topic, v| {
        if topic == super::run::TOPIC_DECISION && !changed {
            let x = v["seen"]["grasp_log"][0][1][0].as_f64().unwrap();
            v["seen"]["grasp_log"][0][1][0] = serde_json::json!(x + 5.0);
            changed = true;
        }
        true
    });
    assert!(changed);
    let r = replay(&tampered).unwrap();
    let d = r.divergence.expect("the tampered decision is caught");
    assert_eq!((d.index, d.topic), (0, super::run::TOPIC_DECISION));
    assert_eq!(r.other_kernels, None, "the oracle runs no tract kernels");

    // A learned log says which kernels tract ran; replay names both sets when they are
    // not this machine's (the decisions then need not agree bit for bit).
    let here = crate::perception::inference::kernel_isa();
    let as_learned = |isa: Option<&str>, name: &str| {
        let to = dir.0.join(name);
        rewrite_log(&a.log, &to, |topic, v| {
            if topic == super::run::TOPIC_TRIAL {
                v["perception"]["mode"] = serde_json::json!("learned");
                match isa {
                    Some(isa) => v["tract_isa"] = serde_json::json!(isa),
                    None => drop(v.as_object_mut().unwrap().remove("tract_isa")),
                }
            }
            true
        });
        replay(&to).unwrap().other_kernels
    };
    assert_eq!(as_learned(Some(&here), "same.mcap"), None);
    assert_eq!(
        as_learned(Some("x86_64"), "other.mcap"),
        Some((Some("x86_64".to_string()), here.clone()))
    );
    assert_eq!(as_learned(None, "old.mcap"), Some((None, here)));

    // Bad input is named, not replayed as a divergence or as "all identical": the
    // decisions left out (the verdict counts them), or a cable message without points.
    let cut = dir.0.join("cut.mcap");
    rewrite_log(&a.log, &cut, |topic, _| {
        topic != super::run::TOPIC_DECISION && topic != super::run::TOPIC_TRANSITION
    });
    let err = replay(&cut).unwrap_err().to_string();
    assert!(err.contains("counts") && err.contains("decisions"), "{err}");
    let broken = dir.0.join("cable.mcap");
    rewrite_log(&a.log, &broken, |topic, v| {
        if topic == super::run::TOPIC_CABLE {
            v["points"] = serde_json::json!(5);
        }
        true
    });
    let err = replay(&broken).unwrap_err().to_string();
    assert!(
        err.contains("/hil/cable") && err.contains("points"),
        "{err}"
    );
}

/// Passes datagrams through; PSM1's link counts the commands it sends and raises the stop
/// (as SIGINT's handler would) when the count reaches `trip`.
struct TripLink<L: Link> {
    inner: L,
    counts: bool,
    sent: Arc<AtomicU64>,
    trip: Arc<AtomicU64>,
    stop: StopFlag,
}

impl<L: Link> Link for TripLink<L> {
    fn send_to(&mut self, bytes: &[u8], to: SocketAddr) -> std::io::Result<()> {
        self.inner.send_to(bytes, to)?;
        if self.counts {
            let n = self.sent.fetch_add(1, Ordering::SeqCst) + 1;
            if n == self.trip.load(Ordering::SeqCst) {
                self.stop.raise(StopCause::Signal(2));
            }
        }
        Ok(())
    }
    fn try_recv(&mut self, buf: &mut [u8]) -> std::io::Result<Option<(usize, SocketAddr)>> {
        self.inner.try_recv(buf)
    }
}

/// Runs every primitive; the first one arms the trip `after` PSM1 commands (ticks) in.
struct ArmingGate {
    sent: Arc<AtomicU64>,
    trip: Arc<AtomicU64>,
    after: u64,
    asked: Vec<String>,
}

impl Gate for ArmingGate {
    fn confirm(&mut self, primitive: &str, _stop: &StopFlag) -> Result<Answer, GateError> {
        if self.asked.is_empty() {
            let now = self.sent.load(Ordering::SeqCst);
            self.trip.store(now + self.after, Ordering::SeqCst);
        }
        self.asked.push(primitive.to_string());
        Ok(Answer::Go)
    }
}

/// The last JSON datagram on `topic` that has `member`.
fn last_with(msgs: &[crate::record::Message], topic: &str, member: &str) -> serde_json::Value {
    msgs.iter()
        .rev()
        .filter(|m| m.topic == topic)
        .filter_map(|m| serde_json::from_slice::<serde_json::Value>(&m.data).ok())
        .find(|v| v.get(member).is_some())
        .unwrap_or_else(|| panic!("no {member} on {topic}"))
}

#[test]
fn a_stop_mid_primitive_holds_lifts_opens_the_jaws_and_closes_the_log() {
    use crate::record::read;
    let dir = Scratch::new("stop");
    let setup = Setup::hil().unwrap();
    let (r, world, mut eyes) =
        tier1_run(&setup, 5, dir.0.join("stop.mcap"), TransportKind::Lockstep);
    let (sent, trip) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let stop = StopFlag::new();
    // 4.5 s into the 10 s Reidemeister: both jaws closed on the cable, lifted.
    let mut gate = ArmingGate {
        sent: sent.clone(),
        trip: trip.clone(),
        after: 4500,
        asked: Vec::new(),
    };
    let controls = Controls {
        stop: stop.clone(),
        gate: &mut gate,
    };
    let out = run_wrapped(&r, world, &mut eyes, controls, |id, inner| TripLink {
        inner,
        counts: id == ArmId::Psm1,
        sent: sent.clone(),
        trip: trip.clone(),
        stop: stop.clone(),
    })
    .unwrap();
    // The gate was asked once, naming the primitive; nothing ran after the stop.
    assert_eq!(gate.asked.len(), 1, "{:?}", gate.asked);
    assert!(
        gate.asked[0].starts_with("Reidemeister:"),
        "{}",
        gate.asked[0]
    );
    let s = out
        .report
        .stopped
        .as_ref()
        .expect("the trial reports the stop");
    assert_eq!(s.cause, StopCause::Signal(2));
    assert_eq!(s.during, "Reidemeister");
    let open = setup.motion.jaw_open;
    assert!(
        s.jaws_at_stop.iter().flatten().any(|&j| j < open - 0.3),
        "the stop came with a jaw closed on the cable: {:?}",
        s.jaws_at_stop
    );
    assert!(s.jaws_opened, "{}", s.detail);
    assert!(
        out.report.outcome.contains("Aborted"),
        "{}",
        out.report.outcome
    );
    // The log is a finished MCAP (read() checks the summary and CRCs).
    let msgs = read(&out.log).unwrap();
    let text = |topic: &str| -> Vec<String> {
        msgs.iter()
            .filter(|m| m.topic == topic)
            .map(|m| String::from_utf8_lossy(&m.data).into_owned())
            .collect()
    };
    assert!(
        text(super::run::TOPIC_FAULT)
            .iter()
            .any(|f| f.contains("interrupted (SIGINT)"))
    );
    assert!(text(super::run::TOPIC_VERDICT)[0].contains("\"stopped\":{"));
    assert!(
        text(super::run::TOPIC_TRANSITION)
            .last()
            .unwrap()
            .contains("Aborted")
    );
    for id in ArmId::ALL {
        let (state, command) = (
            format!("/dvrk/{}/state", id.name()),
            format!("/dvrk/{}/command", id.name()),
        );
        // What the arm itself last reported: jaw open, tip above the clearance.
        let jaw = last_with(&msgs, &state, "jaw/measured_js")["jaw/measured_js"]["Position"][0]
            .as_f64()
            .unwrap();
        assert!(jaw > open - 0.05, "{}: jaw {jaw} after the stop", id.name());
        let t = &last_with(&msgs, &state, "measured_cp")["measured_cp"]["Position"]["Translation"];
        let p = nalgebra::Vector3::new(
            t[0].as_f64().unwrap(),
            t[1].as_f64().unwrap(),
            t[2].as_f64().unwrap(),
        );
        let h = super::actions::height(&setup, id.index(), &p);
        assert!(
            h > super::actions::clearance(&setup) - 0.003,
            "{}: tip {h} m above the table",
            id.name()
        );
        // The last command the host sent was `hold`.
        assert!(last_with(&msgs, &command, "seq").get("hold").is_some());
    }
}

#[test]
fn a_trial_runs_in_real_time_over_udp_loopback() {
    use crate::record::read;
    let dir = Scratch::new("udp");
    let mut setup = Setup::hil().unwrap();
    // This test is about the transport, not the 30 ms deadman (the servo's virtual-time
    // tests pin that down): on a loaded 2-core machine the HIL thread's state datagrams
    // lagged by 23 ms and once 44 ms, which tripped it while other tests ran beside this.
    setup.servo.deadman = std::time::Duration::from_millis(250);
    // One primitive: bring-up, home, the Reidemeister move, the action cap.
    let (r, world, mut eyes) = tier1_run(&setup, 1, dir.0.join("udp.mcap"), TransportKind::Udp);
    let controls = Controls {
        stop: StopFlag::new(),
        gate: &mut NoGate,
    };
    let out = run(&r, world, &mut eyes, controls).unwrap();
    let rt = out.realtime.clone().expect("real-time statistics");
    eprintln!("real time: {}", serde_json::to_string(&rt).unwrap());
    eprintln!("report: {}", serde_json::to_string(&out.report).unwrap());
    assert!(out.report.faults.is_empty(), "{:?}", out.report.faults);
    assert_eq!(out.report.total, 1, "the Reidemeister move ran to its end");
    assert!(
        out.report.sim_seconds > 10.0,
        "real seconds: {}",
        out.report.sim_seconds
    );
    // The servo ran on its own thread at its rate, the whole time, over real sockets: it
    // kept its schedule (every period either ticked or was counted as an overrun, which
    // `dvrk::runner` skips to stay drift-free), and ticked in most periods. How many it
    // misses is the host's real-time quality, which `untangle bench servo` measures: on
    // this 2-core VM, in a slow spell with nothing else running (2026-12-17), 15-30 % of
    // the periods were overruns, on an unchanged tree too, and ticks + overruns were
    // 12059-12313 against 12011-12091 periods.
    let expected = out.report.sim_seconds * rt.servo_rate_hz;
    let periods = (rt.servo_ticks + rt.servo_overruns) as f64;
    assert!(
        (periods - expected).abs() < 0.05 * expected,
        "{} ticks + {} overruns in {expected:.0} periods",
        rt.servo_ticks,
        rt.servo_overruns
    );
    assert!(
        rt.servo_ticks as f64 > 0.5 * expected,
        "{} ticks in {expected:.0} periods",
        rt.servo_ticks
    );
    for l in &rt.links {
        // One setpoint datagram per tick.
        assert!(l.host.sent as f64 > 0.9 * rt.servo_ticks as f64, "{l:?}");
        // UDP may drop: when the HIL thread stalls (206 ms once, on a loaded 2-core
        // machine) its socket's receive buffer overflows. The stream is idempotent
        // setpoints, so a few lost ones are harmless; most must arrive.
        assert!(
            l.robot_received as f64 >= 0.95 * l.host.sent as f64,
            "{l:?}"
        );
        assert!(l.host.accepted > 500, "{l:?}");
    }
    let msgs = read(&out.log).unwrap();
    let n = msgs
        .iter()
        .filter(|m| m.topic == "/dvrk/PSM2/command")
        .count();
    assert!(n as u64 + out.summary.dropped >= rt.links[1].host.sent);
    assert!(msgs.iter().any(|m| m.topic == super::run::TOPIC_REALTIME));
}
