//! Replay: re-runs perception and the chart on a flight log's recorded frames and checks
//! that every decision and every transition comes out exactly as recorded.
//!
//! The log holds, in order: the trial (`/sim/trial`: scene, policy, perception), then per
//! picture the camera frame and the cable's ground truth (`/hil/cable`, for the oracle),
//! a decision (`/perception/decision`) on each frame the chart acts on, and after each
//! primitive the transition (`/chart/transition`) taken on the next frame.

use std::path::Path;

use image::RgbImage;
use nalgebra::Point3;
use serde_json::Value;
use untangle_hil::world::{World, WorldParams};
use untangle_statechart::{Chart, Fault, Halt, Observation, PaperPolicy, Policy, State};

use super::oracle::Truth;
use super::perceive::{Eyes, SourceSpec};
use super::run::{
    REFERENCE_FRAME_ID, TOPIC_CABLE, TOPIC_DECISION, TOPIC_TRANSITION, TOPIC_TRIAL, TOPIC_VERDICT,
    transition_json,
};
use super::setup::Setup;
use crate::perception::check_frame;
use crate::planner;
use crate::record::{IMAGE_TOPIC, RecordError, read};

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("flight log {path}: {what}")]
    Log { path: String, what: String },
}

/// The first place where the replay disagrees with the log.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// Which decision or transition (0-based) and its topic.
    pub index: usize,
    pub topic: &'static str,
    pub recorded: Value,
    pub replayed: Value,
}

/// What a replay checked.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayReport {
    pub decisions: usize,
    pub transitions: usize,
    pub divergence: Option<Divergence>,
    /// Learned perception only: tract's kernel instruction sets where the log was
    /// recorded (`None` in a log from before they were recorded) and here, when the two
    /// differ ([`crate::perception::inference::kernel_isa`]): the models' outputs can then
    /// differ in the last bits, and a decision near a threshold with them.
    pub other_kernels: Option<(Option<String>, String)>,
}

fn json_of(data: &[u8]) -> Option<Value> {
    serde_json::from_slice(data).ok()
}

/// Replays `path`.
pub fn replay(path: &Path) -> Result<ReplayReport, ReplayError> {
    let bad = |what: String| ReplayError::Log {
        path: path.display().to_string(),
        what,
    };
    let messages = read(path)?;
    let trial = messages
        .iter()
        .find(|m| m.topic == TOPIC_TRIAL)
        .and_then(|m| json_of(&m.data))
        .ok_or_else(|| {
            bad(format!(
                "no {TOPIC_TRIAL} message: not a `untangle sim` log"
            ))
        })?;
    let source: SourceSpec = serde_json::from_value(trial["perception"].clone())
        .map_err(|e| bad(format!("{TOPIC_TRIAL}: perception: {e}")))?;
    if let Some(c) = &source.clearance {
        c.validate()
            .map_err(|e| bad(format!("{TOPIC_TRIAL}: perception: {e}")))?;
    }
    let spec = &trial["spec"];
    let seed = spec["seed"]
        .as_u64()
        .ok_or_else(|| bad(format!("{TOPIC_TRIAL}: no seed")))?;
    let policy = spec["policy"]
        .as_str()
        .and_then(PaperPolicy::from_name)
        .ok_or_else(|| bad(format!("{TOPIC_TRIAL}: no policy")))?;
    let max_actions = spec["max_actions"]
        .as_u64()
        .and_then(|v| u32::try_from(v).ok())
        .ok_or_else(|| bad(format!("{TOPIC_TRIAL}: no max_actions")))?;
    let mut setup = Setup::hil().map_err(|e| bad(format!("calibration: {e}")))?;
    // Logs written before the planner was recorded used the default one.
    if let Some(p) = trial.get("planner") {
        setup.planner = serde_json::from_value(p.clone())
            .map_err(|e| bad(format!("{TOPIC_TRIAL}: planner: {e}")))?;
        setup
            .planner
            .validate()
            .map_err(|e| bad(format!("{TOPIC_TRIAL}: planner: {e}")))?;
    }
    let here = crate::perception::inference::kernel_isa();
    let recorded_isa = trial["tract_isa"].as_str().map(str::to_string);
    let other_kernels = (source.mode == "learned" && recorded_isa.as_deref() != Some(&here))
        .then_some((recorded_isa, here));
    let mut eyes = Eyes::new(
        source
            .build(seed)
            .map_err(|e| bad(format!("perception: {e}")))?,
        setup.contour.clone(),
    )
    .with_clearance(source.clearance.clone());
    let policy = Policy {
        max_actions,
        ..Policy::paper(policy)
    };
    let mut chart = Chart::new(policy);
    let mut frame: Option<RgbImage> = None;
    let mut truth: Option<Truth> = None;
    let (mut decisions, mut transitions) = (0usize, 0usize);
    let mut faulted = false;
    for m in &messages {
        match m.topic.as_str() {
            t if t == IMAGE_TOPIC => {
                let img = m.compressed_image()?;
                let decoded = image::load_from_memory(&img.data)
                    .map_err(|e| bad(format!("frame {}: {e}", m.sequence)))?
                    .to_rgb8();
                check_frame(&decoded).map_err(|e| bad(format!("frame {}: {e}", m.sequence)))?;
                if img.frame_id == REFERENCE_FRAME_ID {
                    // I_ref, as the trial set it (learned SPiDERMan).
                    eyes.set_reference(&decoded)
                        .map_err(|e| bad(format!("I_ref: {e}")))?;
                } else {
                    frame = Some(decoded);
                }
            }
            TOPIC_CABLE => {
                let pts = json_of(&m.data)
                    .ok_or_else(|| "not JSON".to_string())
                    .and_then(|v| cable_points(&v))
                    .map_err(|e| bad(format!("{TOPIC_CABLE} message {}: {e}", m.sequence)))?;
                let world = world_of_cable(&pts)
                    .map_err(|e| bad(format!("{TOPIC_CABLE} message {}: {e}", m.sequence)))?;
                truth = Truth::of(&world, &setup.camera);
            }
            TOPIC_DECISION => {
                let recorded = json_of(&m.data).ok_or_else(|| bad("bad decision".into()))?;
                let f = frame
                    .as_ref()
                    .ok_or_else(|| bad("a decision before any frame".into()))?;
                let state = chart.state();
                let seen = eyes.grasps(planner::needs(state), f, truth.as_ref(), policy.loki);
                faulted = seen.is_err();
                let replayed = serde_json::json!({
                    "state": format!("{state:?}"),
                    "seen": seen.map(|s| serde_json::to_value(s).unwrap_or_default()).unwrap_or_default(),
                });
                let want = serde_json::json!({
                    "state": recorded["state"],
                    "seen": if faulted { Value::Null } else { recorded["seen"].clone() },
                });
                if replayed != want {
                    return Ok(ReplayReport {
                        decisions,
                        transitions,
                        other_kernels,
                        divergence: Some(Divergence {
                            index: decisions,
                            topic: TOPIC_DECISION,
                            recorded: want,
                            replayed,
                        }),
                    });
                }
                decisions += 1;
            }
            TOPIC_TRANSITION => {
                let recorded = json_of(&m.data).ok_or_else(|| bad("bad transition".into()))?;
                let f = frame
                    .as_ref()
                    .ok_or_else(|| bad("a transition before any frame".into()))?;
                let state = chart.state();
                // A recorded fault (servo, planner) is an input to the chart, not a
                // perception result: replay takes it from the log.
                let recorded_fault = recorded["observation"]["fault"].as_str().is_some();
                let obs = if recorded_fault || faulted {
                    Observation {
                        fault: Some(Halt::Fault(fault_named(
                            recorded["observation"]["fault"].as_str().unwrap_or(""),
                        ))),
                        ..Observation::default()
                    }
                } else {
                    eyes.observe(state, f, truth.as_ref())
                        .map(|(o, _)| o)
                        .unwrap_or(Observation {
                            fault: Some(Halt::Fault(Fault::InferenceFailed)),
                            ..Observation::default()
                        })
                };
                let t = recorded["t"].as_f64().unwrap_or(0.0);
                let record = chart.step(&obs);
                let replayed = transition_json(t, &record, &obs);
                if replayed != recorded {
                    return Ok(ReplayReport {
                        decisions,
                        transitions,
                        other_kernels,
                        divergence: Some(Divergence {
                            index: transitions,
                            topic: TOPIC_TRANSITION,
                            recorded,
                            replayed,
                        }),
                    });
                }
                transitions += 1;
                if matches!(chart.state(), State::Done { .. }) {
                    break;
                }
            }
            _ => {}
        }
    }
    // A log whose decisions were lost would otherwise replay as "all identical".
    let verdict = messages
        .iter()
        .find(|m| m.topic == TOPIC_VERDICT)
        .and_then(|m| json_of(&m.data));
    if let Some(made) = verdict.as_ref().and_then(|v| v["decisions"].as_u64())
        && made != decisions as u64
    {
        return Err(bad(format!(
            "{TOPIC_VERDICT} counts {made} decisions, the log holds {decisions}"
        )));
    }
    Ok(ReplayReport {
        decisions,
        transitions,
        other_kernels,
        divergence: None,
    })
}

/// A world holding a logged cable (jaws at home), for labelling it as the HIL did.
pub fn world_of_cable(pts: &[Point3<f64>]) -> Result<World, untangle_hil::world::WorldError> {
    // Generated cables keep the default segment length but may have more nodes than the
    // default (tight knots that do not fit 15 cm).
    let mut params = WorldParams::default();
    let seg = super::oracle::default_segment_m();
    params.cable.nodes = pts.len();
    params.cable.length = seg * pts.len().saturating_sub(1) as f64;
    World::with_cable(params, pts)
}

/// The cable's nodes from a `/hil/cable` message: `{"points": [[x, y, z], ...]}` in m,
/// at least two finite points.
pub fn cable_points(v: &Value) -> Result<Vec<Point3<f64>>, String> {
    let points = v["points"]
        .as_array()
        .ok_or("no \"points\" array")?
        .iter()
        .enumerate()
        .map(|(i, p)| match p.as_array().map(|a| a.as_slice()) {
            Some([x, y, z]) => match (x.as_f64(), y.as_f64(), z.as_f64()) {
                (Some(x), Some(y), Some(z)) if x.is_finite() && y.is_finite() && z.is_finite() => {
                    Ok(Point3::new(x, y, z))
                }
                _ => Err(format!("point {i} is not three finite numbers")),
            },
            _ => Err(format!("point {i} is not [x, y, z]")),
        })
        .collect::<Result<Vec<_>, _>>()?;
    if points.len() < 2 {
        return Err(format!("{} point(s), a cable needs two", points.len()));
    }
    Ok(points)
}

fn fault_named(s: &str) -> Fault {
    if s.contains("RobotFault") {
        Fault::RobotFault
    } else if s.contains("EStop") {
        Fault::EStop
    } else if s.contains("LinkLost") {
        Fault::LinkLost
    } else if s.contains("CameraLost") {
        Fault::CameraLost
    } else if s.contains("Watchdog") {
        Fault::Watchdog
    } else {
        Fault::InferenceFailed
    }
}
