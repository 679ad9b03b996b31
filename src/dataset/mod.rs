//! Training data from the HIL world (issue 6): seeded scenes of tiers 1–4, the states an
//! oracle untangling passes through, rendered with randomised looks and labelled from the
//! ground truth. The on-disk format is documented in `models/README.md`.
//!
//! One job each: this file draws the episodes (scene → oracle Node Deletions → states);
//! [`write`] turns states into the three datasets (HULK scenes, LOKI crops, SPiDERMan
//! scenes + pairs).

pub mod from_logs;
#[cfg(test)]
mod model_tests;
pub mod write;

use nalgebra::Point2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use untangle_hil::camera::Camera;
use untangle_hil::render::{Look, RenderError, Renderer};
use untangle_hil::scripted::{execute_node_deletion, execute_reidemeister, oracle_node_deletion};
use untangle_hil::topology::{GroundTruth, GroundTruthError, Projection};
use untangle_hil::world::{World, WorldError};

pub use write::{DatasetKind, Summary, write_dataset, write_states};

/// Tiers the training data draws from. Tier 5 holds the held-out classes (Sec. V-B).
pub const TRAIN_TIERS: [u8; 4] = [1, 2, 3, 4];

/// World seed of episode `j` of a dataset with seed `s`: disjoint ranges per dataset seed,
/// so a held-out evaluation picks an `s` no training set used.
pub fn world_seed(s: u64, j: u64) -> u64 {
    s.wrapping_mul(1_000_000).wrapping_add(j)
}

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("dataset: episode {episode} (tier {tier}, world seed {seed}): {source}")]
    World {
        episode: u64,
        tier: u8,
        seed: u64,
        source: WorldError,
    },
    #[error("dataset: world seed {seed}: rendering: {source}")]
    Render { seed: u64, source: RenderError },
    #[error("dataset: world seed {seed}: labelling: {source}")]
    Label { seed: u64, source: GroundTruthError },
    #[error("dataset: world seed {seed} drew held-out knot class {knot}")]
    HeldOut { seed: u64, knot: String },
    #[error("dataset: writing {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("dataset: encoding {path}: {source}")]
    Image {
        path: String,
        source: image::ImageError,
    },
    #[error("dataset: the Reidemeister targets {w:?} (px) do not meet the table")]
    Target { w: [[f64; 2]; 2] },
    #[error("dataset: --n must be at least 1")]
    Empty,
    #[error("dataset: flight log {path}: {what}")]
    Log { path: String, what: String },
}

/// Where a keypoint sits on the cable and which way the cable runs there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CablePoint {
    /// Pixel (origin top-left, x right, y down).
    pub px: [f64; 2],
    /// Image-frame orientation β of the strand there (degrees, [0, 180)).
    pub beta_deg: f64,
}

/// One labelled state of the cable as the camera sees it.
#[derive(Clone, Debug, Serialize)]
pub struct State {
    pub episode: u64,
    pub tier: u8,
    pub world_seed: u64,
    /// Oracle Node Deletions executed before this state (0 = the generated knot, or the
    /// state right after the Reidemeister move).
    pub step: usize,
    /// Whether the episode's Reidemeister move ran before this state.
    pub reidemeister: bool,
    pub truth: GroundTruth,
    /// Left/right endpoints with the end segment's orientation.
    pub left: CablePoint,
    pub right: CablePoint,
    /// BRUCE's pull and hold, on their strands (None when the oracle has no move).
    pub pull: Option<CablePoint>,
    pub hold: Option<CablePoint>,
    /// The projected cable centre line (node pixels, in order along the cable).
    pub polyline: Vec<[f64; 2]>,
    #[serde(skip)]
    pub image: image::RgbImage,
}

/// Generation settings shared by the three datasets.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeConfig {
    /// Dataset seed: world seeds are [`world_seed`]`(seed, j)`, looks are drawn from it.
    pub seed: u64,
    /// Oracle Node Deletions recorded after the initial state (partly loosened states).
    pub steps: usize,
    /// The pixels w_l and w_r when each episode starts as the closed loop does, with a
    /// Reidemeister move that pulls the endpoints there (Alg. 1's first line), recorded
    /// after the generated knot and before the Node Deletions. `None`: Node Deletions
    /// straight from the generated knot (how the shipped models' data was made).
    pub reidemeister: Option<[[f64; 2]; 2]>,
}

/// Draws episodes in order j = 0, 1, … and hands each state to `sink` until it has
/// `n` states. A (tier, seed) that fails to generate is skipped and counted, not fatal.
pub struct Episodes {
    cfg: EpisodeConfig,
    camera: Camera,
    renderer: Renderer,
    look_rng: ChaCha8Rng,
    next_episode: u64,
    /// (tier, failed generations) per tier 1..=4.
    pub skipped: [usize; 4],
    /// Node Deletions whose execution failed in the physics (the episode stops there).
    pub failed_steps: usize,
    /// Reidemeister moves whose execution failed (the episode stops at its first state).
    pub failed_reidemeisters: usize,
}

/// The looks (lighting, textures, camera noise) of a dataset of seed `seed` come, one per
/// state in order, from this stream; a tool that renders more images in a dataset's looks
/// (I_ref in each scene's look, `examples/spiderman_references.rs`) replays it.
pub fn look_stream(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_100c)
}

impl Episodes {
    pub fn new(cfg: EpisodeConfig) -> Result<Self, DatasetError> {
        let camera = Camera::overhead(640, 480);
        let renderer =
            Renderer::new(camera).map_err(|source| DatasetError::Render { seed: 0, source })?;
        Ok(Self {
            cfg,
            camera,
            renderer,
            look_rng: look_stream(cfg.seed),
            next_episode: 0,
            skipped: [0; 4],
            failed_steps: 0,
            failed_reidemeisters: 0,
        })
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The next episode's states (initial knot, then after each oracle Node Deletion);
    /// empty when its scene failed to generate.
    pub fn next_episode(&mut self) -> Result<Vec<State>, DatasetError> {
        let j = self.next_episode;
        self.next_episode += 1;
        let tier = TRAIN_TIERS[(j % TRAIN_TIERS.len() as u64) as usize];
        let seed = world_seed(self.cfg.seed, j);
        let mut world = match World::generate(tier, None, seed) {
            Ok(w) => w,
            Err(WorldError::Generation { .. }) => {
                self.skipped[usize::from(tier - 1)] += 1;
                return Ok(Vec::new());
            }
            Err(source) => {
                return Err(DatasetError::World {
                    episode: j,
                    tier,
                    seed,
                    source,
                });
            }
        };
        if let Some(k) = world.knots().iter().find(|k| k.is_held_out()) {
            return Err(DatasetError::HeldOut {
                seed,
                knot: k.name().to_string(),
            });
        }
        let mut states = vec![self.state(&world, j, tier, seed, 0, false)?];
        if let Some(w) = self.cfg.reidemeister {
            let goal = w.map(|[x, y]| self.camera.unproject_to_plane(&Point2::new(x, y), 0.0));
            let [Some(l), Some(r)] = goal else {
                return Err(DatasetError::Target { w });
            };
            if execute_reidemeister(&mut world, &self.camera, [l, r]).is_err() {
                self.failed_reidemeisters += 1;
                return Ok(states);
            }
            states.push(self.state(&world, j, tier, seed, 0, true)?);
        }
        let reidemeister = self.cfg.reidemeister.is_some();
        for step in 1..=self.cfg.steps {
            let Some(nd) = oracle_node_deletion(&world, &self.camera) else {
                break;
            };
            if execute_node_deletion(&mut world, &nd).is_err() {
                self.failed_steps += 1;
                break;
            }
            states.push(self.state(&world, j, tier, seed, step, reidemeister)?);
        }
        Ok(states)
    }

    fn state(
        &mut self,
        world: &World,
        episode: u64,
        tier: u8,
        seed: u64,
        step: usize,
        reidemeister: bool,
    ) -> Result<State, DatasetError> {
        let look = Look::sample(&mut self.look_rng);
        let image = self
            .renderer
            .render_world(world, &look)
            .map_err(|source| DatasetError::Render { seed, source })?;
        let meta = StateMeta {
            episode,
            tier,
            world_seed: seed,
            step,
            reidemeister,
        };
        label_state(world, &self.camera, image, meta)
    }
}

impl StateSource for Episodes {
    fn next_states(&mut self) -> Result<Option<Vec<State>>, DatasetError> {
        self.next_episode().map(Some)
    }

    fn counts(&self) -> SourceCounts {
        SourceCounts {
            skipped_per_tier: self.skipped,
            failed_node_deletions: self.failed_steps,
            failed_reidemeisters: self.failed_reidemeisters,
        }
    }
}

/// Where a state came from (the label line's bookkeeping fields).
#[derive(Clone, Copy, Debug)]
pub struct StateMeta {
    pub episode: u64,
    pub tier: u8,
    pub world_seed: u64,
    pub step: usize,
    pub reidemeister: bool,
}

/// The labels of `world`'s cable as `camera` sees it, with the picture `image` of it:
/// ground truth, endpoints, BRUCE's pull and hold, the projected centre line.
pub fn label_state(
    world: &World,
    camera: &Camera,
    image: image::RgbImage,
    meta: StateMeta,
) -> Result<State, DatasetError> {
    let seed = meta.world_seed;
    let truth =
        GroundTruth::of(world, camera).map_err(|source| DatasetError::Label { seed, source })?;
    let proj = Projection::new(world.cable_points(), world.cable_radius(), camera).ok_or(
        DatasetError::Label {
            seed,
            source: GroundTruthError::BehindCamera,
        },
    )?;
    let nd = oracle_node_deletion(world, camera);
    let last = proj.px.len() - 1;
    let end = |node: usize| {
        let inner = if node == 0 { 1 } else { last - 1 };
        point_on(&proj, node as f64, proj.px[inner] - proj.px[node])
    };
    let (l, r) = if proj.px[last].x < proj.px[0].x {
        (last, 0)
    } else {
        (0, last)
    };
    let along = |at: f64| {
        let i = (at.floor().max(0.0) as usize).min(last - 1);
        point_on(&proj, at, proj.px[i + 1] - proj.px[i])
    };
    Ok(State {
        episode: meta.episode,
        tier: meta.tier,
        world_seed: seed,
        step: meta.step,
        reidemeister: meta.reidemeister,
        left: end(l),
        right: end(r),
        pull: nd.map(|n| along(n.pull_at)),
        hold: nd.map(|n| along(n.hold_at)),
        polyline: proj.px.iter().map(|p| [p.x, p.y]).collect(),
        truth,
        image,
    })
}

/// Failures a state source counted and went past.
#[derive(Clone, Copy, Debug, Default)]
pub struct SourceCounts {
    pub skipped_per_tier: [usize; 4],
    pub failed_node_deletions: usize,
    pub failed_reidemeisters: usize,
}

/// Where a dataset's states come from: oracle episodes in the HIL world ([`Episodes`]) or
/// closed-loop flight logs ([`from_logs::LogEpisodes`]).
pub trait StateSource {
    /// The next episode's states (empty when its scene was skipped); `None` when the
    /// source has no more.
    fn next_states(&mut self) -> Result<Option<Vec<State>>, DatasetError>;
    fn counts(&self) -> SourceCounts;
}

/// The pixel of cable position `at` (node units) and the orientation of `dir` there.
fn point_on(proj: &Projection, at: f64, dir: nalgebra::Vector2<f64>) -> CablePoint {
    let p: Point2<f64> = untangle_hil::oracle::point_at(proj, at);
    CablePoint {
        px: [p.x, p.y],
        beta_deg: wrap180(dir.y.atan2(dir.x).to_degrees()),
    }
}

/// An angle in degrees wrapped into [0, 180) (a strand or a grasp has no direction).
pub fn wrap180(deg: f64) -> f64 {
    let w = deg.rem_euclid(180.0);
    if w >= 180.0 { 0.0 } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap180_folds_directions() {
        assert_eq!(wrap180(-90.0), 90.0);
        assert_eq!(wrap180(270.0), 90.0);
        assert_eq!(wrap180(180.0), 0.0);
        assert!((0.0..180.0).contains(&wrap180(-1e-12)));
    }

    #[test]
    fn world_seeds_of_different_dataset_seeds_are_disjoint() {
        assert_eq!(world_seed(3, 7), 3_000_007);
        assert!(world_seed(1, 999_999) < world_seed(2, 0));
    }

    /// With a Reidemeister move, the second state of an episode is the cable pulled out
    /// between w_l and w_r, as the closed loop's first decision leaves it: its endpoints
    /// near the targets and far apart, and the Node Deletions start from there.
    #[test]
    fn a_reidemeister_episode_records_the_cable_pulled_to_w_l_and_w_r() {
        let w = [[200.0, 240.0], [440.0, 240.0]];
        let mut eps = Episodes::new(EpisodeConfig {
            seed: 4,
            steps: 1,
            reidemeister: Some(w),
        })
        .unwrap();
        let states = eps.next_episode().unwrap();
        assert_eq!(eps.failed_reidemeisters, 0);
        assert!(states.len() >= 2, "skipped: {:?}", eps.skipped);
        let flags: Vec<(usize, bool)> = states.iter().map(|s| (s.step, s.reidemeister)).collect();
        assert_eq!(flags[..2], [(0, false), (0, true)]);
        if states.len() > 2 {
            assert_eq!(flags[2], (1, true));
        }
        let (before, after) = (&states[0], &states[1]);
        let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        assert!(
            d(after.left.px, w[0]) < 30.0,
            "left end at {:?}",
            after.left.px
        );
        assert!(
            d(after.right.px, w[1]) < 30.0,
            "right end at {:?}",
            after.right.px
        );
        assert!(d(after.left.px, after.right.px) > d(before.left.px, before.right.px));
    }

    /// An episode of a tier-1 scene: the states carry the ground truth, the keypoints lie
    /// on the centre line, and the oracle's moves change the scene.
    #[test]
    fn episode_states_are_labelled_from_the_ground_truth() {
        let mut eps = Episodes::new(EpisodeConfig {
            seed: 4,
            steps: 1,
            reidemeister: None,
        })
        .unwrap();
        let states = eps.next_episode().unwrap();
        assert!(!states.is_empty(), "skipped: {:?}", eps.skipped);
        let s = &states[0];
        assert_eq!((s.tier, s.step, s.world_seed), (1, 0, 4_000_000));
        assert_eq!(s.image.dimensions(), (640, 480));
        let near = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) < 1e-9;
        assert!(near(s.left.px, s.truth.endpoints.left));
        assert!(near(s.right.px, s.truth.endpoints.right));
        let o = s.truth.oracle.expect("a tier-1 knot has a Node Deletion");
        assert_eq!(s.pull.unwrap().px, o.pull);
        assert_eq!(s.hold.unwrap().px, o.hold);
        let ends = [s.polyline[0], s.polyline[s.polyline.len() - 1]];
        assert!(ends.iter().any(|p| near(*p, s.left.px)));
        assert!(ends.iter().any(|p| near(*p, s.right.px)));
        if states.len() > 1 {
            assert_ne!(states[1].polyline, s.polyline);
        }
    }
}
