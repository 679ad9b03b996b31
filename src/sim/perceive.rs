//! One decision's perception: the grasps the next primitive needs and, after a
//! primitive, the chart's observation — from the learned models or from the oracle.
//!
//! The policy decides the grasps' source (Sec. VI-A): with LOKI (HL, HLS) each keypoint
//! is refined and LOKI gives its angle; without (H, HS) the keypoint is used as found and
//! the analytic angles of Sec. IV-B apply (Node Deletion: atan2(p_pull − p_hold) and +90°;
//! Reidemeister, Re-Pose and the far hold point: across the first principal component of
//! the cable mask around the point).

use std::collections::VecDeque;

use image::RgbImage;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use untangle_statechart::{Observation, State};

use super::oracle::{self, Truth};
use crate::perception::clearance::{self, ClearanceConfig};
use crate::perception::config::ContourConfig;
use crate::perception::spiderman::denser;
use crate::perception::{
    ContourAnalysis, DensityHistory, DensityKey, DensityModel, LearnedPerception, Perceive,
    PerceptionError, Px, contour, grasp,
};
use crate::planner::{Grasp, Needs};
use untangle_hil::oracle::{OffsetRule, bruce_with};
use untangle_hil::topology::CrossingGraph;

#[derive(Debug, thiserror::Error)]
pub enum SeeError {
    #[error(transparent)]
    Perception(#[from] PerceptionError),
    #[error("oracle perception needs the HIL world's ground truth, and there is none")]
    NoTruth,
    #[error("perception mode `{0}`: expected learned or oracle")]
    Mode(String),
    #[error("the cable contour is needed ({0}) and none was found")]
    NoContour(&'static str),
    #[error(
        "oracle_clear_run is set without oracle_soft_tau_px: the clear run's soft mean needs a τ"
    )]
    ClearRunWithoutTau,
    #[error("oracle_soft_tau_px {0}: the soft offsets' τ must be a positive number of pixels")]
    SoftTau(f64),
}

/// Which perception a run uses, as recorded in its flight log (replay rebuilds it).
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct SourceSpec {
    /// `learned` or `oracle`.
    pub mode: String,
    /// Standard deviation of the oracle's keypoint noise (px).
    pub oracle_noise: f64,
    /// Directory of the learned models.
    pub models: std::path::PathBuf,
    /// The clearance check on learned Node Deletion grasps (`None`: off; logs from before
    /// it have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clearance: Option<ClearanceConfig>,
    /// The oracle places pull and hold by `OffsetRule::SoftMean` with this τ (px);
    /// `None`: by the most clearance (`OffsetRule::MostClearance`), as every log from
    /// before 2026-12-18 did, so they replay as run. `untangle sim` records τ = 3 unless
    /// told `--oracle-argmax-offsets`, and `oracle_clear_run` with the default rule.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oracle_soft_tau_px: Option<f64>,
    /// With `oracle_soft_tau_px`: the soft mean over only the run of clear offsets around
    /// the clearest (`OffsetRule::ClearRun`); logs from before it have none and replay
    /// as the plain soft mean they ran.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub oracle_clear_run: bool,
}

impl SourceSpec {
    /// `oracle_soft_tau_px` for the oracle's default rule, the labels'.
    pub const DEFAULT_ORACLE_SOFT_TAU_PX: Option<f64> = match OffsetRule::DEFAULT {
        OffsetRule::SoftMean { tau_px } | OffsetRule::ClearRun { tau_px } => Some(tau_px),
        OffsetRule::MostClearance => None,
    };
    /// `oracle_clear_run` for the oracle's default rule.
    pub const DEFAULT_ORACLE_CLEAR_RUN: bool =
        matches!(OffsetRule::DEFAULT, OffsetRule::ClearRun { .. });

    /// The perception for one trial; the oracle's noise is seeded with `seed`.
    pub fn build(&self, seed: u64) -> Result<Source, SeeError> {
        match self.mode.as_str() {
            "oracle" => Ok(Source::Oracle {
                noise_px: self.oracle_noise,
                rng: <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed),
                offsets: match (self.oracle_soft_tau_px, self.oracle_clear_run) {
                    (Some(tau_px), clear_run) if tau_px.is_finite() && tau_px > 0.0 => {
                        if clear_run {
                            OffsetRule::ClearRun { tau_px }
                        } else {
                            OffsetRule::SoftMean { tau_px }
                        }
                    }
                    // A log's spec is input: a τ the softmax cannot use is an error.
                    (Some(bad), _) => return Err(SeeError::SoftTau(bad)),
                    (None, true) => return Err(SeeError::ClearRunWithoutTau),
                    (None, false) => OffsetRule::MostClearance,
                },
            }),
            "learned" => {
                let cfg = crate::perception::ModelConfig::default().with_dir(&self.models);
                Ok(Source::Learned {
                    perception: LearnedPerception::load(&cfg)?,
                    density: crate::perception::load_density_model(&cfg)?,
                })
            }
            other => Err(SeeError::Mode(other.to_string())),
        }
    }
}

/// Where keypoints and density verdicts come from (one per trial, so size is no concern).
#[allow(clippy::large_enum_variant)]
pub enum Source {
    Learned {
        perception: LearnedPerception,
        density: Box<dyn DensityModel>,
    },
    Oracle {
        /// Standard deviation of the pixel noise added to every oracle keypoint.
        noise_px: f64,
        rng: ChaCha8Rng,
        /// How pull and hold are placed among BRUCE's offsets.
        offsets: OffsetRule,
    },
}

impl Source {
    pub fn name(&self) -> &'static str {
        match self {
            Source::Learned { .. } => "learned",
            Source::Oracle { .. } => "oracle",
        }
    }
}

/// What one decision saw: every keypoint found and the grasps handed to the planner.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Seen {
    /// Named raw keypoints (HULK or oracle, or the contour's points).
    pub keypoints: Vec<(&'static str, [f64; 2])>,
    /// The grasps in the order the planner takes them.
    #[serde(skip)]
    pub grasps: Vec<Grasp>,
    /// The grasps as (name, x, y, θ°), for the log and the annotated frames.
    pub grasp_log: Vec<(&'static str, [f64; 3])>,
    pub contour: Option<ContourAnalysis>,
    /// Grasps the clearance check moved.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub moved: Vec<Moved>,
}

/// A grasp the clearance check moved ([`clearance::clearest`]).
#[derive(Clone, Debug, Serialize)]
pub struct Moved {
    pub grasp: &'static str,
    /// LOKI's point and the point taken (px).
    pub from: [f64; 2],
    pub to: [f64; 2],
    /// Crowding at each.
    pub crowding: [f64; 2],
}

impl Seen {
    fn push(&mut self, name: &'static str, raw: Px, g: Grasp) {
        self.keypoints.push((name, [raw.x, raw.y]));
        self.grasp_log
            .push((name, [g.point.x, g.point.y, g.theta_deg]));
        self.grasps.push(g);
    }
}

/// Perception for the control loop.
pub struct Eyes {
    pub source: Source,
    pub contour: ContourConfig,
    /// Learned SPiDERMan: I_ref and the post-Node-Deletion history.
    history: DensityHistory,
    reference: Option<DensityKey>,
    /// Oracle SPiDERMan: densities after each Node Deletion, newest first (≤ 6).
    densities: VecDeque<f64>,
    /// Moves learned pull and hold grasps clear of other strands (`None`: as LOKI gave).
    clearance: Option<ClearanceConfig>,
}

impl Eyes {
    pub fn new(source: Source, contour: ContourConfig) -> Self {
        Self {
            source,
            contour,
            history: DensityHistory::new(),
            reference: None,
            densities: VecDeque::with_capacity(6),
            clearance: None,
        }
    }

    /// With the clearance check on learned Node Deletion grasps (the oracle's are BRUCE's,
    /// chosen for clearance already).
    pub fn with_clearance(mut self, clearance: Option<ClearanceConfig>) -> Self {
        self.clearance = clearance;
        self
    }

    /// Whether learned SPiDERMan still needs I_ref (the oracle needs none).
    pub fn wants_reference(&self) -> bool {
        matches!(self.source, Source::Learned { .. }) && self.reference.is_none()
    }

    /// Sets I_ref (Eq. 4) from an image of a knot-free cable with one crossing.
    pub fn set_reference(&mut self, frame: &RgbImage) -> Result<(), SeeError> {
        if let Source::Learned { density, .. } = &mut self.source {
            let key = density.prepare_frame(frame)?;
            self.history.set_reference(key.clone());
            self.reference = Some(key);
        }
        Ok(())
    }

    /// Refines `points` with LOKI (or the oracle's LOKI), or gives them analytic angles.
    fn refine(
        &mut self,
        frame: &RgbImage,
        truth: Option<&Truth>,
        points: &[Px],
        loki: bool,
    ) -> Result<Vec<Grasp>, SeeError> {
        if !loki {
            // One mask for all the points of the decision.
            let mask = contour::cable_mask(frame, &self.contour);
            let radius = self.contour.pca_radius;
            return Ok(points
                .iter()
                .map(|&p| Grasp {
                    point: p,
                    theta_deg: grasp::reidemeister_angle(&mask, p, radius).unwrap_or(0.0),
                })
                .collect());
        }
        match &mut self.source {
            Source::Learned { perception, .. } => Ok(perception
                .refine(frame, points)?
                .into_iter()
                .map(|r| Grasp {
                    point: r.point,
                    theta_deg: r.theta_deg,
                })
                .collect()),
            Source::Oracle { .. } => {
                let t = truth.ok_or(SeeError::NoTruth)?;
                Ok(points
                    .iter()
                    .map(|&p| {
                        let (q, th) = oracle::refine(&t.projection, p);
                        Grasp {
                            point: q,
                            theta_deg: th,
                        }
                    })
                    .collect())
            }
        }
    }

    /// HULK's four keypoints (left, right, pull, hold), learned or oracle (with noise).
    fn keypoints(&mut self, frame: &RgbImage, truth: Option<&Truth>) -> Result<[Px; 4], SeeError> {
        match &mut self.source {
            Source::Learned { perception, .. } => {
                let k = perception.keypoints(frame)?;
                Ok([k.left.point, k.right.point, k.pull.point, k.hold.point])
            }
            Source::Oracle {
                noise_px,
                rng,
                offsets,
            } => {
                let t = truth.ok_or(SeeError::NoTruth)?;
                let l = &t.labels;
                let px = |p: [f64; 2]| Px::new(p[0], p[1]);
                // The labels are BRUCE's by the default rule.
                let oracle = if *offsets == OffsetRule::DEFAULT {
                    l.oracle.map(|o| (px(o.pull), px(o.hold)))
                } else {
                    let graph = CrossingGraph::of(&t.projection);
                    bruce_with(&t.projection, &graph, oracle::default_segment_m(), *offsets)
                        .map(|nd| (nd.pull, nd.hold))
                };
                // No next Node Deletion (no under-crossing from the right end): the
                // endpoints stand in, as a network must answer something.
                let (pull, hold) = oracle.unwrap_or((px(l.endpoints.right), px(l.endpoints.left)));
                let mut out = [px(l.endpoints.left), px(l.endpoints.right), pull, hold];
                for p in &mut out {
                    *p = oracle::jitter(*p, *noise_px, rng);
                }
                Ok(out)
            }
        }
    }

    /// The grasps the primitive needs (`needs`), with LOKI or analytic angles.
    pub fn grasps(
        &mut self,
        needs: Needs,
        frame: &RgbImage,
        truth: Option<&Truth>,
        loki: bool,
    ) -> Result<Seen, SeeError> {
        let mut seen = Seen::default();
        match needs {
            Needs::Endpoints => {
                let [l, r, _, _] = self.keypoints(frame, truth)?;
                let g = self.refine(frame, truth, &[l, r], loki)?;
                seen.push("left", l, g[0]);
                seen.push("right", r, g[1]);
            }
            Needs::PullHold => {
                let [_, _, pull, hold] = self.keypoints(frame, truth)?;
                let mut g = self.refine(frame, truth, &[pull, hold], loki)?;
                if loki {
                    let [p, h] = grasp::keep_pull_hold_apart(
                        [pull, hold],
                        [g[0].point, g[1].point],
                        crate::perception::hulk::PULL_HOLD_PX.0,
                    );
                    if [p, h] != [g[0].point, g[1].point] {
                        tracing::info!(
                            refined_pull = ?[g[0].point.x, g[0].point.y],
                            refined_hold = ?[g[1].point.x, g[1].point.y],
                            "LOKI put pull and hold on one spot; HULK's point kept"
                        );
                    }
                    g[0].point = p;
                    g[1].point = h;
                    seen.moved = self.clear_pull_hold(frame, &mut g);
                } else {
                    // Sec. IV-B: θ_pull = atan2(p_pull − p_hold), θ_hold = θ_pull + 90°.
                    let (tp, th) = grasp::node_deletion_angles(pull, hold);
                    g[0].theta_deg = tp;
                    g[1].theta_deg = th;
                }
                seen.push("pull", pull, g[0]);
                seen.push("hold", hold, g[1]);
            }
            Needs::Centre | Needs::FarPoint(_) => {
                let c = contour::analyse(frame, &self.contour)
                    .map_err(|_| SeeError::NoContour("p̂_c or the far hold point"))?;
                let (name, p) = match needs {
                    Needs::FarPoint(untangle_statechart::Arm::Right) => ("far_right", c.far_right),
                    Needs::FarPoint(untangle_statechart::Arm::Left) => ("far_left", c.far_left),
                    _ => ("centre", c.center),
                };
                let g = self.refine(frame, truth, &[p], loki)?;
                seen.push(name, p, g[0]);
                seen.contour = Some(c);
            }
            Needs::Nothing | Needs::Done => {}
        }
        Ok(seen)
    }

    /// The clearance check (when on, for learned grasps): the pull, then the hold, walked
    /// along its strand to its clearest point, each kept as far from the other as HULK's
    /// pair must be.
    fn clear_pull_hold(&self, frame: &RgbImage, g: &mut [Grasp]) -> Vec<Moved> {
        let mut moved = Vec::new();
        let (Some(cfg), Source::Learned { .. }) = (&self.clearance, &self.source) else {
            return moved;
        };
        let mask = contour::cable_mask(frame, &self.contour);
        let apart = crate::perception::hulk::PULL_HOLD_PX.0;
        for (me, other, name) in [(0, 1, "pull"), (1, 0, "hold")] {
            let from = g[me].point;
            let s = clearance::clearest(
                &mask,
                from,
                g[me].theta_deg,
                Some((g[other].point, apart)),
                cfg,
            );
            if s.moved_px > 0.0 {
                tracing::info!(
                    grasp = name,
                    from = ?[from.x, from.y],
                    to = ?[s.point.x, s.point.y],
                    crowding_before = s.crowding_before,
                    crowding_after = s.crowding_after,
                    "grasp moved along its strand, clear of other strands"
                );
                moved.push(Moved {
                    grasp: name,
                    from: [from.x, from.y],
                    to: [s.point.x, s.point.y],
                    crowding: [s.crowding_before, s.crowding_after],
                });
            }
            g[me].point = s.point;
        }
        moved
    }

    /// The chart's observation after `completed` finished, from the frame taken with both
    /// arms home: Eq. 5 and Eq. 6 from the contour; Eq. 3 and Eq. 4 from SPiDERMan
    /// (after a Node Deletion the frame joins the history; `untangled` after Reidemeister
    /// and Node Deletion, the chart's untangling moves).
    pub fn observe(
        &mut self,
        completed: State,
        frame: &RgbImage,
        truth: Option<&Truth>,
    ) -> Result<(Observation, Option<ContourAnalysis>), SeeError> {
        let analysis = contour::analyse(frame, &self.contour).ok();
        let mut o = Observation {
            wedged: analysis.as_ref().and_then(|a| a.wedged),
            // No cable in view at all: it has left the workspace.
            leaving_workspace: analysis.as_ref().is_none_or(|a| a.leaving_workspace),
            ..Observation::default()
        };
        let untangling = matches!(completed, State::Reidemeister | State::NodeDeletion);
        match &mut self.source {
            Source::Learned { density, .. } => {
                let key = density.prepare_frame(frame)?;
                if completed == State::NodeDeletion {
                    let d = self.history.record(density.as_mut(), key)?;
                    o.untangled = d.untangled.unwrap_or(false);
                    o.denser_than_prev = d.denser_than_prev.unwrap_or(false);
                    o.denser_than_5_ago = d.denser_than_5_ago.unwrap_or(false);
                } else if untangling && let Some(r) = &self.reference {
                    o.untangled = denser(density.as_mut(), r, &key)?;
                }
            }
            Source::Oracle { .. } => {
                let t = truth.ok_or(SeeError::NoTruth)?;
                let now = t.labels.density;
                if completed == State::NodeDeletion {
                    self.densities.push_front(now);
                    self.densities.truncate(6);
                    o.denser_than_prev = self.densities.get(1).is_some_and(|&p| now > p);
                    o.denser_than_5_ago = self.densities.get(5).is_some_and(|&p| now > p);
                }
                o.untangled = untangling && t.labels.untangled;
            }
        }
        Ok((o, analysis))
    }
}
