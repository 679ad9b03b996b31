//! Perception (paper Sec. IV-B, V-A, V-B): HULK keypoints, LOKI refinement, SPiDERMan
//! density verdicts and the contour analytics, on tract.
//!
//! Module map (one job each):
//! - [`inference`]: with `rewrite`, the only files that import tract; the
//!   [`Inference`] trait and [`TractModel`] (load once, fixed input facts, optimised,
//!   state reused per call).
//! - `rewrite`: load-time graph rewrites that keep the outputs (the leading
//!   `AveragePool` lifted out, 1–2-output convs as taps, global max as a max pool).
//! - [`frame`]: a frame as model input, full-size or pooled straight from its bytes.
//! - [`hulk`]: frame → four heatmaps → p̂_l, p̂_r, p̂_pull, p̂_hold with confidences.
//! - [`loki`]: crop → θ̂ and recentred point, batched over keypoints.
//! - [`spiderman`]: d(I1, I2), pairwise or embedding models, the image history.
//! - [`contour`]: threshold → Suzuki–Abe contours → p̂_c, extremes, Eq. 5, Eq. 6.
//! - [`grasp`]: the analytic (no-LOKI) grasp angles.
//! - [`clearance`]: moves a grasp that would straddle two strands onto one, along its strand.
//! - [`config`]: thresholds, workspace points, model paths (default `models/`).
//!
//! The model I/O contract (names, shapes, layout, normalisation) is in
//! `models/CONTRACT.md`; in short every image input is NCHW float32 RGB in [0, 1]
//! (u8 / 255) and any further normalisation is inside the model graph.
//!
//! The rest of the host uses [`Perceive`] and [`spiderman::DensityModel`]: learned
//! perception ([`LearnedPerception`]) and the HIL oracle implement the same traits.

pub mod clearance;
pub mod config;
pub mod contour;
pub mod frame;
pub mod grasp;
pub mod hulk;
pub mod inference;
pub mod loki;
mod rewrite;
pub mod spiderman;

#[cfg(test)]
pub(crate) mod crosscheck;
#[cfg(test)]
mod fixture_tests;

use std::path::{Path, PathBuf};

use image::RgbImage;
use thiserror::Error;

pub use config::{IMAGE_HEIGHT, IMAGE_WIDTH, ModelConfig, PerceptionConfig, Px};
pub use contour::{Arm, ContourAnalysis, ContourError};
pub use frame::{image_to_nchw, image_to_nchw_pooled};
pub use hulk::{Hulk, HulkKeypoints, Keypoint};
pub use inference::{Inference, InferenceError, Tensor, TractModel};
pub use loki::{Loki, Refined};
pub use spiderman::{
    DensityHistory, DensityKey, DensityModel, DensityObservation, EmbeddingModel, PairwiseModel,
};

#[derive(Debug, Error)]
pub enum PerceptionError {
    #[error(transparent)]
    Inference(#[from] InferenceError),
    #[error(transparent)]
    Contour(#[from] ContourError),
    #[error("image {path}: {reason}")]
    Image { path: PathBuf, reason: String },
    #[error("frame is {width}×{height}, perception needs {IMAGE_WIDTH}×{IMAGE_HEIGHT}")]
    FrameSize { width: u32, height: u32 },
    #[error("no SPiDERMan model in {dir}: need {pairwise}, or both {embed} and {compare}")]
    NoDensityModel {
        dir: PathBuf,
        pairwise: String,
        embed: String,
        compare: String,
    },
}

/// Checks that a frame has the size every model and the thresholds assume.
pub fn check_frame(frame: &RgbImage) -> Result<(), PerceptionError> {
    if frame.dimensions() == (IMAGE_WIDTH, IMAGE_HEIGHT) {
        Ok(())
    } else {
        Err(PerceptionError::FrameSize {
            width: frame.width(),
            height: frame.height(),
        })
    }
}

/// Reads a 640×480 frame from an image file; anything else is an error naming the file
/// (a frame of another size is refused, not resized: the thresholds are in pixels).
pub fn load_frame(path: &Path) -> Result<RgbImage, PerceptionError> {
    let img = image::ImageReader::open(path)
        .map_err(|e| PerceptionError::Image {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?
        .with_guessed_format()
        .map_err(|e| PerceptionError::Image {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?
        .decode()
        .map_err(|e| PerceptionError::Image {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?
        .to_rgb8();
    check_frame(&img).map_err(|e| PerceptionError::Image {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(img)
}

/// The model input for `frame` at the scale `model` takes: 4×4-pooled if the model's
/// leading `AveragePool` was lifted out at load time ([`Inference::input_pool`]), else
/// full resolution.
pub fn frame_input(frame: &RgbImage, model: &dyn Inference) -> Tensor {
    match model.input_pool() {
        1 => image_to_nchw(frame),
        k => image_to_nchw_pooled(frame, k),
    }
}

/// The keypoint half of perception, as the chart's planner needs it.
pub trait Perceive {
    /// HULK: p̂_l, p̂_r, p̂_pull, p̂_hold of a 640×480 frame.
    fn keypoints(&mut self, frame: &RgbImage) -> Result<HulkKeypoints, PerceptionError>;
    /// LOKI: refined points and grasp angles for `points` (one batched call if possible).
    fn refine(&mut self, frame: &RgbImage, points: &[Px]) -> Result<Vec<Refined>, PerceptionError>;
}

/// HULK and LOKI on tract.
pub struct LearnedPerception {
    pub hulk: Hulk,
    pub loki: Loki,
}

impl LearnedPerception {
    /// Loads `hulk.onnx` and `loki.onnx` (names from `cfg`) once.
    pub fn load(cfg: &ModelConfig) -> Result<Self, PerceptionError> {
        let hulk_model = TractModel::load(&cfg.path(&cfg.hulk), &hulk::input_spec())?;
        let loki_model = TractModel::load(&cfg.path(&cfg.loki), &loki::input_spec())?;
        Ok(LearnedPerception {
            hulk: Hulk::new(Box::new(hulk_model), cfg.hulk_window_px)?,
            loki: Loki::new(Box::new(loki_model))?,
        })
    }
}

impl Perceive for LearnedPerception {
    fn keypoints(&mut self, frame: &RgbImage) -> Result<HulkKeypoints, PerceptionError> {
        check_frame(frame)?;
        let input = frame_input(frame, self.hulk.model());
        self.hulk.keypoints(&input)
    }

    fn refine(&mut self, frame: &RgbImage, points: &[Px]) -> Result<Vec<Refined>, PerceptionError> {
        check_frame(frame)?;
        self.loki.refine(frame, points)
    }
}

/// Loads SPiDERMan: the pairwise model if its file exists, else the embedding pair.
pub fn load_density_model(cfg: &ModelConfig) -> Result<Box<dyn DensityModel>, PerceptionError> {
    let pairwise = cfg.path(&cfg.spiderman);
    if pairwise.is_file() {
        let m = TractModel::load(&pairwise, &PairwiseModel::input_spec())?;
        return Ok(Box::new(PairwiseModel::new(Box::new(m))?));
    }
    let (embed, compare) = (
        cfg.path(&cfg.spiderman_embed),
        cfg.path(&cfg.spiderman_compare),
    );
    if embed.is_file() && compare.is_file() {
        let mut e = TractModel::load(&embed, &EmbeddingModel::embed_spec())?;
        let dim = EmbeddingModel::embedding_dim(&mut e)?;
        let c = TractModel::load(&compare, &EmbeddingModel::compare_spec(dim))?;
        return Ok(Box::new(EmbeddingModel::new(Box::new(e), Box::new(c))?));
    }
    Err(PerceptionError::NoDensityModel {
        dir: cfg.dir.clone(),
        pairwise: cfg.spiderman.clone(),
        embed: cfg.spiderman_embed.clone(),
        compare: cfg.spiderman_compare.clone(),
    })
}
