//! One recorded trial: the flight recorder wired into the loop (every datagram through a
//! [`RecordingLink`], every frame, decision, transition and fault), the annotated frames,
//! and the scene each trial index gets.

use std::path::PathBuf;
use std::sync::Arc;

use image::RgbImage;
use serde_json::json;
use untangle_hil::world::World;
use untangle_statechart::{Observation, TransitionRecord};

use super::frames::FrameWriter;
use super::perceive::{Eyes, SourceSpec};
use super::setup::Setup;
use super::trial::{self, Decision, TrialLog, TrialReport, TrialSpec};
use crate::clock::{Clock, VirtualClock};
use crate::record::{
    Backpressure, RecordError, RecordSender, RecordSummary, Recorder, RecordingLink,
};

/// Topics of the loop's own messages (the datagram and image topics are the recorder's).
pub const TOPIC_TRIAL: &str = "/sim/trial";
pub const TOPIC_CABLE: &str = "/hil/cable";
pub const TOPIC_DECISION: &str = "/perception/decision";
pub const TOPIC_TRANSITION: &str = "/chart/transition";
pub const TOPIC_FAULT: &str = "/fault";
pub const TOPIC_VERDICT: &str = "/sim/verdict";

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
}

/// A finished trial.
pub struct RunOutcome {
    pub report: TrialReport,
    pub log: PathBuf,
    pub summary: RecordSummary,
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

/// Runs one trial, recording it to `run.log_path` (lossless: lockstep blocks rather than
/// drops) and, with `run.frames`, writing the annotated frames and the GIF.
pub fn run(run: &Run<'_>, world: World, eyes: &mut Eyes) -> Result<RunOutcome, RunError> {
    let recorder = Recorder::create(&run.log_path, 4096, Backpressure::Block)?;
    let tx = recorder.sender();
    tx.json(
        TOPIC_TRIAL,
        0,
        &json!({ "spec": run.spec, "perception": run.source }),
    );
    let frames = match &run.frames {
        Some(dir) => Some(FrameWriter::create(dir).map_err(RunError::Frames)?),
        None => None,
    };
    let clock = VirtualClock::new();
    let shared: Arc<dyn Clock> = Arc::new(clock.clone());
    let mut log = Recording {
        tx: tx.clone(),
        frames,
        setup: run.setup,
        cable: Vec::new(),
    };
    let report = trial::run(
        run.setup,
        run.spec,
        world,
        eyes,
        &mut log,
        clock,
        |id, end| RecordingLink::new(end, id, tx.clone(), shared.clone()),
    );
    let report = match report {
        Ok(r) => r,
        Err(e) => {
            // Keep what was recorded: close the file before reporting the error.
            let _ = recorder.finish();
            return Err(e.into());
        }
    };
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
    })
}
