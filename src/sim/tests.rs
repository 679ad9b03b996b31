//! The closed loop's contracts: determinism (two lockstep runs of one seed write the same
//! flight log, byte for byte) and replay (replaying a log agrees with it, and a tampered
//! log is caught at the first divergence).

use std::path::PathBuf;

use untangle_statechart::PaperPolicy;

use super::perceive::{Eyes, SourceSpec};
use super::replay::replay;
use super::run::{Run, run, scene_for};
use super::setup::Setup;
use super::trial::TrialSpec;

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
        models: "models".into(),
    }
}

/// A short trial (Reidemeister + two more primitives) on tier 1, logged to `path`.
fn short_trial(setup: &Setup, path: PathBuf) -> super::run::RunOutcome {
    let (world, seed) = scene_for(1, 7, 0).expect("a tier-1 scene");
    let spec = TrialSpec {
        tier: 1,
        seed,
        policy: PaperPolicy::HLS,
        max_actions: 3,
    };
    let source = oracle();
    let mut eyes = Eyes::new(source.build(seed).unwrap(), setup.contour.clone());
    let r = Run {
        setup,
        spec,
        source,
        log_path: path,
        frames: None,
    };
    run(&r, world, &mut eyes).unwrap()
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

    let r = replay(&a.log).unwrap();
    assert_eq!(r.divergence, None);
    assert_eq!(r.decisions, a.report.decisions);
    assert!(r.transitions >= 1);
}

#[test]
fn replay_reports_the_first_divergence_of_a_tampered_log() {
    use crate::record::{Backpressure, Recorder, read};
    let dir = Scratch::new("tamper");
    let setup = Setup::hil().unwrap();
    let a = short_trial(&setup, dir.0.join("a.mcap"));
    // Rewrite the log with the first decision's grasp moved by 5 px.
    let tampered = dir.0.join("t.mcap");
    let rec = Recorder::create(&tampered, 1024, Backpressure::Block).unwrap();
    let tx = rec.sender();
    let mut changed = false;
    for m in read(&a.log).unwrap() {
        let topic: &'static str = Box::leak(m.topic.clone().into_boxed_str());
        if m.schema == "foxglove.CompressedImage" {
            let img = m.compressed_image().unwrap();
            tx.image(m.log_time, &img.frame_id, img.data);
        } else if m.topic.starts_with("/dvrk/") {
            continue;
        } else {
            let mut v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            if topic == super::run::TOPIC_DECISION && !changed {
                let x = v["seen"]["grasp_log"][0][1][0].as_f64().unwrap();
                v["seen"]["grasp_log"][0][1][0] = serde_json::json!(x + 5.0);
                changed = true;
            }
            tx.json(topic, m.log_time, &v);
        }
    }
    drop(tx);
    rec.finish().unwrap();
    assert!(changed);
    let r = replay(&tampered).unwrap();
    let d = r.divergence.expect("the tampered decision is caught");
    assert_eq!((d.index, d.topic), (0, super::run::TOPIC_DECISION));
}
