//! States from closed-loop flight logs (`untangle dataset hulk --from-logs DIR…`): every
//! picture a trial's loop looked at, with the cable it showed (`/hil/cable`) labelled as
//! the HIL labels a generated state. These are the states the learned loop itself
//! reaches (its own mistakes included), which oracle episodes never visit: training on
//! them is one round of dataset aggregation (DAgger).

use super::{DatasetError, SourceCounts, State, StateMeta, StateSource, TRAIN_TIERS, label_state};
use crate::record::{IMAGE_TOPIC, read};
use crate::sim::replay::{cable_points, world_of_cable};
use crate::sim::run::{REFERENCE_FRAME_ID, TOPIC_CABLE, TOPIC_TRIAL};
use std::path::{Path, PathBuf};
use untangle_hil::camera::Camera;
use untangle_hil::world::World;

/// The trial logs (`*.mcap`) in `dirs`, each directory's sorted by name.
pub fn logs_in(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, DatasetError> {
    let mut all = Vec::new();
    for d in dirs {
        let entries = std::fs::read_dir(d).map_err(|source| DatasetError::Io {
            path: d.display().to_string(),
            source,
        })?;
        let mut logs: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        logs.sort();
        all.extend(logs);
    }
    Ok(all)
}

/// One episode per log, in order; each of its pictures with the cable logged with it.
pub struct LogEpisodes {
    logs: Vec<PathBuf>,
    next: usize,
    camera: Camera,
}

impl LogEpisodes {
    pub fn new(logs: Vec<PathBuf>) -> Self {
        Self {
            logs,
            next: 0,
            camera: Camera::overhead(640, 480),
        }
    }
}

impl StateSource for LogEpisodes {
    fn next_states(&mut self) -> Result<Option<Vec<State>>, DatasetError> {
        let Some(path) = self.logs.get(self.next) else {
            return Ok(None);
        };
        let episode = self.next as u64;
        self.next += 1;
        states_of_log(path, episode, &self.camera).map(Some)
    }

    fn counts(&self) -> SourceCounts {
        SourceCounts::default()
    }
}

fn bad(path: &Path, what: String) -> DatasetError {
    DatasetError::Log {
        path: path.display().to_string(),
        what,
    }
}

/// The labelled states of one trial log: each camera frame the loop saw (not I_ref) with
/// the `/hil/cable` logged at the same time, in the generated sets' convention: the first
/// is the generated knot (step 0); the rest follow the loop's Reidemeister move
/// (`reidemeister`), `step` counting the primitives after it.
pub fn states_of_log(
    path: &Path,
    episode: u64,
    camera: &Camera,
) -> Result<Vec<State>, DatasetError> {
    let messages = read(path).map_err(|e| bad(path, e.to_string()))?;
    let trial = messages
        .iter()
        .find(|m| m.topic == TOPIC_TRIAL)
        .and_then(|m| serde_json::from_slice::<serde_json::Value>(&m.data).ok())
        .ok_or_else(|| bad(path, format!("no readable {TOPIC_TRIAL} message")))?;
    let spec = &trial["spec"];
    let (Some(tier), Some(seed)) = (spec["tier"].as_u64(), spec["seed"].as_u64()) else {
        return Err(bad(
            path,
            format!("{TOPIC_TRIAL}: no spec.tier / spec.seed"),
        ));
    };
    // Tier 5 holds the held-out classes: no training data may come from it.
    let tier = u8::try_from(tier)
        .ok()
        .filter(|t| TRAIN_TIERS.contains(t))
        .ok_or_else(|| {
            bad(
                path,
                format!("tier {tier}: training data comes from tiers 1-4 only"),
            )
        })?;
    let scene = World::generate(tier, None, seed).map_err(|source| DatasetError::World {
        episode,
        tier,
        seed,
        source,
    })?;
    if let Some(k) = scene.knots().iter().find(|k| k.is_held_out()) {
        return Err(DatasetError::HeldOut {
            seed,
            knot: k.name().to_string(),
        });
    }
    let knot = scene
        .knots()
        .iter()
        .map(|k| k.name())
        .collect::<Vec<_>>()
        .join("+");
    let mut frame: Option<(u64, image::RgbImage)> = None;
    let mut states = Vec::new();
    for m in &messages {
        if m.topic == IMAGE_TOPIC {
            let img = m.compressed_image().map_err(|e| bad(path, e.to_string()))?;
            if img.frame_id == REFERENCE_FRAME_ID {
                continue;
            }
            let decoded = image::load_from_memory(&img.data)
                .map_err(|e| bad(path, format!("frame {}: {e}", m.sequence)))?
                .to_rgb8();
            frame = Some((m.log_time, decoded));
        } else if m.topic == TOPIC_CABLE {
            let what = |e: String| bad(path, format!("{TOPIC_CABLE} message {}: {e}", m.sequence));
            let v: serde_json::Value =
                serde_json::from_slice(&m.data).map_err(|e| what(e.to_string()))?;
            let pts = cable_points(&v).map_err(what)?;
            // The cable is logged with the frame that shows it; one without is not a
            // picture the loop saw.
            let Some((_, image)) = frame.take_if(|(t, _)| *t == m.log_time) else {
                continue;
            };
            let world = world_of_cable(&pts).map_err(|e| what(e.to_string()))?;
            let meta = StateMeta {
                episode,
                tier,
                world_seed: seed,
                step: states.len().saturating_sub(1),
                reidemeister: !states.is_empty(),
            };
            let mut state = label_state(&world, camera, image, meta)?;
            state.truth.knot = knot.clone();
            state.truth.tier = Some(tier);
            states.push(state);
        }
    }
    Ok(states)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file that is not a flight log is an error that names it, not a panic.
    #[test]
    fn a_file_that_is_not_a_log_is_named() {
        let path = std::env::temp_dir().join(format!("not-a-log-{}.mcap", std::process::id()));
        std::fs::write(&path, b"hello").unwrap();
        let err = states_of_log(&path, 0, &Camera::overhead(640, 480)).unwrap_err();
        let _ = std::fs::remove_file(&path);
        let msg = err.to_string();
        assert!(msg.contains("not-a-log") && msg.contains("MCAP"), "{msg}");
    }
}
