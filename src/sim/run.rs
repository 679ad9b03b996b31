//! One recorded trial: the flight recorder wired into the loop (every datagram through a
//! [`RecordingLink`], every frame, decision, transition and fault), the annotated frames,
//! and the scene each trial index gets.

use std::path::PathBuf;
use std::sync::Arc;

use image::RgbImage;
use serde::Serialize;
use serde_json::json;
use untangle_hil::closes::CloseSnapshot;
use untangle_hil::world::World;
use untangle_statechart::{Observation, TransitionRecord};

use super::frames::FrameWriter;
use super::lockstep::Lockstep;
use super::perceive::{Eyes, SourceSpec};
use super::realtime::{RealTime, RealTimeStats};
use super::setup::Setup;
use super::transport::GuardRecord;
use super::trial::{self, Controls, Decision, TrialLog, TrialReport, TrialSpec};
use crate::clock::{Clock, MonotonicClock, VirtualClock};
use crate::dvrk::servo::ArmId;
use crate::dvrk::transport::Link;
use crate::record::{
    Backpressure, RecordError, RecordSender, RecordSummary, Recorder, RecordingLink,
};
use untangle_hil::robot::link::PipeEnd;

/// Topics of the loop's own messages (the datagram and image topics are the recorder's).
pub const TOPIC_TRIAL: &str = "/sim/trial";
pub const TOPIC_CABLE: &str = "/hil/cable";
pub const TOPIC_CLOSE: &str = "/hil/close";
pub const TOPIC_GUARD: &str = "/servo/guard";
pub const TOPIC_DECISION: &str = "/perception/decision";
pub const TOPIC_TRANSITION: &str = "/chart/transition";
pub const TOPIC_FAULT: &str = "/fault";
pub const TOPIC_VERDICT: &str = "/sim/verdict";
pub const TOPIC_REALTIME: &str = "/sim/realtime";
/// The `frame_id` of I_ref on the camera topic (the camera's frames are "camera").
pub const REFERENCE_FRAME_ID: &str = "reference";

/// How the host reaches the HIL arms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TransportKind {
    /// In-process pipes on virtual time: deterministic, faster than real time.
    Lockstep,
    /// UDP loopback in real time: the servo and the HIL world on their own threads.
    Udp,
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Trial(#[from] trial::TrialError),
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("frames: {0}")]
    Frames(String),
}

/// A trial to run and where its outputs go.
pub struct Run<'a> {
    pub setup: &'a Setup,
    pub spec: TrialSpec,
    pub source: SourceSpec,
    pub log_path: PathBuf,
    pub frames: Option<PathBuf>,
    pub transport: TransportKind,
}

/// A finished trial.
pub struct RunOutcome {
    pub report: TrialReport,
    pub log: PathBuf,
    pub summary: RecordSummary,
    /// The real-time behaviour (`--transport udp` only).
    pub realtime: Option<RealTimeStats>,
}

/// The scene of trial `k` of `tier`: the first seed of a fixed sequence that generates
/// (generation may reject a seed; the same arguments always give the same scene).
pub fn scene_for(tier: u8, base_seed: u64, k: u32) -> Option<(World, u64)> {
    (0..32u64).find_map(|attempt| {
        let seed = base_seed
            .wrapping_mul(1_000_003)
            .wrapping_add(u64::from(tier) * 10_007 + u64::from(k) * 101 + attempt * 7_919);
        World::generate(tier, None, seed).ok().map(|w| (w, seed))
    })
}

fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn png(frame: &RgbImage) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    // Writing a PNG into memory cannot fail for an RGB8 image.
    let _ = frame.write_to(&mut out, image::ImageFormat::Png);
    out.into_inner()
}

/// The trial log that feeds the recorder and the frame writer.
struct Recording<'a> {
    tx: RecordSender,
    frames: Option<FrameWriter>,
    setup: &'a Setup,
    cable: Vec<[f64; 3]>,
}

impl TrialLog for Recording<'_> {
    fn frame(&mut self, t: f64, frame: &RgbImage) {
        self.tx.image(ns(t), "camera", png(frame));
        self.tx
            .json(TOPIC_CABLE, ns(t), &json!({ "t": t, "points": self.cable }));
    }
    fn world(&mut self, points: &[nalgebra::Point3<f64>]) {
        self.cable = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    }
    fn decision(&mut self, d: &Decision, frame: &RgbImage) {
        self.tx.json(TOPIC_DECISION, ns(d.t), d);
        if let Some(f) = &mut self.frames {
            f.decision(d, frame, &self.setup.contour);
        }
    }
    fn transition(&mut self, t: f64, r: &TransitionRecord, o: &Observation) {
        self.tx
            .json(TOPIC_TRANSITION, ns(t), &transition_json(t, r, o));
    }
    fn fault(&mut self, t: f64, what: &str) {
        self.tx
            .json(TOPIC_FAULT, ns(t), &json!({ "t": t, "fault": what }));
    }
    fn reference(&mut self, frame: &RgbImage) {
        self.tx.image(0, REFERENCE_FRAME_ID, png(frame));
    }
    fn closes(&mut self, closes: &[CloseSnapshot]) {
        for c in closes {
            self.tx.json(TOPIC_CLOSE, ns(c.t), c);
        }
    }
    fn guards(&mut self, guards: &[GuardRecord]) {
        for g in guards {
            self.tx.json(TOPIC_GUARD, ns(g.t), g);
        }
    }
}

/// A transition as recorded (and compared by replay).
pub fn transition_json(t: f64, r: &TransitionRecord, o: &Observation) -> serde_json::Value {
    json!({
        "t": t,
        "from": format!("{:?}", r.from),
        "to": format!("{:?}", r.to),
        "reason": format!("{:?}", r.reason),
        "actions": r.actions,
        "node_deletions": r.node_deletions,
        "observation": {
            "untangled": o.untangled,
            "denser_than_prev": o.denser_than_prev,
            "denser_than_5_ago": o.denser_than_5_ago,
            "wedged": o.wedged.map(|a| format!("{a:?}")),
            "leaving_workspace": o.leaving_workspace,
            "fault": o.fault.map(|f| format!("{f:?}")),
        },
    })
}

/// Runs one trial, recording it to `run.log_path` and, with `run.frames`, writing the
/// annotated frames and the GIF. Lockstep records losslessly (it blocks rather than
/// drops); real time never blocks the servo thread (drops are counted in the summary).
/// A stopped trial (signal, refusal at the gate) still returns its report, and the log
/// is closed either way — on an error too, before the error is returned.
pub fn run(
    run: &Run<'_>,
    world: World,
    eyes: &mut Eyes,
    controls: Controls<'_>,
) -> Result<RunOutcome, RunError> {
    run_wrapped(run, world, eyes, controls, |_, link| link)
}

/// As [`run`], with `wrap` put around each arm's recording link in lockstep (tests use it
/// to inject faults or to raise a stop at a chosen point; `--transport udp` ignores it).
pub fn run_wrapped<L: Link>(
    run: &Run<'_>,
    world: World,
    eyes: &mut Eyes,
    controls: Controls<'_>,
    mut wrap: impl FnMut(ArmId, RecordingLink<PipeEnd>) -> L,
) -> Result<RunOutcome, RunError> {
    let mode = match run.transport {
        TransportKind::Lockstep => Backpressure::Block,
        TransportKind::Udp => Backpressure::Drop,
    };
    let recorder = Recorder::create(&run.log_path, 4096, mode)?;
    let tx = recorder.sender();
    tx.json(
        TOPIC_TRIAL,
        0,
        &json!({
            "spec": run.spec,
            "perception": run.source,
            "transport": run.transport,
            "planner": run.setup.planner,
            "tract_isa": crate::perception::inference::kernel_isa(),
        }),
    );
    let frames = match &run.frames {
        Some(dir) => Some(FrameWriter::create(dir).map_err(RunError::Frames)?),
        None => None,
    };
    let mut log = Recording {
        tx: tx.clone(),
        frames,
        setup: run.setup,
        cable: Vec::new(),
    };
    let mut realtime = None;
    let report = match run.transport {
        TransportKind::Lockstep => {
            let clock = VirtualClock::new();
            let shared: Arc<dyn Clock> = Arc::new(clock.clone());
            Lockstep::new(world, run.setup.servo, clock, |id, end| {
                wrap(id, RecordingLink::new(end, id, tx.clone(), shared.clone()))
            })
            .map_err(trial::TrialError::from)
            .and_then(|mut rig| trial::run(run.setup, run.spec, &mut rig, eyes, &mut log, controls))
        }
        TransportKind::Udp => {
            let clock = MonotonicClock::new();
            let shared: Arc<dyn Clock> = Arc::new(clock.clone());
            RealTime::start(world, run.setup.servo, clock, |id, link| {
                RecordingLink::new(link, id, tx.clone(), shared.clone())
            })
            .map_err(trial::TrialError::from)
            .and_then(|mut rig| {
                let r = trial::run(run.setup, run.spec, &mut rig, eyes, &mut log, controls);
                realtime = Some(rig.finish());
                r
            })
        }
    };
    let report = match report {
        Ok(r) => r,
        Err(e) => {
            // Keep what was recorded: close the file before reporting the error.
            drop(log);
            drop(tx);
            let _ = recorder.finish();
            return Err(e.into());
        }
    };
    if let Some(rt) = &realtime {
        tx.json(TOPIC_REALTIME, ns(report.sim_seconds), rt);
    }
    tx.json(TOPIC_VERDICT, ns(report.sim_seconds), &report);
    if let Some(f) = log.frames.take() {
        f.finish(&report).map_err(RunError::Frames)?;
    }
    drop(log);
    drop(tx);
    let summary = recorder.finish()?;
    Ok(RunOutcome {
        report,
        log: run.log_path.clone(),
        summary,
        realtime,
    })
}
