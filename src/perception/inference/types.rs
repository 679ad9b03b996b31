//! The seam's plain types: [`Tensor`], what a model accepts ([`Dim`], [`InputSpec`],
//! [`Batch`]) and the errors ([`InferenceError`], [`ErrorKind`]). No tract here.

use std::path::PathBuf;

use thiserror::Error;
/// A dense row-major `f32` tensor, the currency of the seam.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

impl Tensor {
    /// A tensor from a shape and matching data; `None` if the sizes disagree.
    pub fn new(shape: Vec<usize>, data: Vec<f32>) -> Option<Self> {
        (shape.iter().product::<usize>() == data.len()).then_some(Tensor { shape, data })
    }

    pub fn zeros(shape: Vec<usize>) -> Self {
        let n = shape.iter().product();
        Tensor {
            shape,
            data: vec![0.0; n],
        }
    }
}

/// One dimension of a model input as the caller asks for it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dim {
    Fixed(usize),
    /// The batch dimension: symbolic (`N`) if the ONNX file declares it so, else the
    /// file's own fixed size (normally 1).
    Batch,
}

/// What a model must accept: one entry per input, in ONNX input order.
#[derive(Clone, Debug)]
pub struct InputSpec {
    pub inputs: Vec<Vec<Dim>>,
}

/// Whether a loaded model takes any batch size or a fixed one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Batch {
    Dynamic,
    Fixed(usize),
}

/// The coarse class of an [`InferenceError`], for callers that match on it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    Missing,
    Corrupt,
    Shape,
    NonFinite,
    Run,
}

#[derive(Debug, Error)]
pub enum InferenceError {
    #[error("model file {path} not found (or not a file)")]
    Missing { path: PathBuf },
    #[error("model file {path} could not be loaded: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    #[error("model {path}: input {index} has shape {found}, expected {expected}")]
    InputShape {
        path: PathBuf,
        index: usize,
        expected: String,
        found: String,
    },
    #[error("model {path}: output {index} ({name}) has shape {found:?}, expected {expected}")]
    OutputShape {
        path: PathBuf,
        index: usize,
        name: String,
        expected: String,
        found: Vec<usize>,
    },
    #[error("model {path}: has {found} outputs, expected {expected}")]
    OutputCount {
        path: PathBuf,
        expected: usize,
        found: usize,
    },
    #[error("model {path}: output {index} holds a non-finite value ({value}) at flat index {at}")]
    NonFinite {
        path: PathBuf,
        index: usize,
        at: usize,
        value: f32,
    },
    #[error("model {path}: inference failed: {reason}")]
    Run { path: PathBuf, reason: String },
}

impl InferenceError {
    pub fn kind(&self) -> ErrorKind {
        match self {
            InferenceError::Missing { .. } => ErrorKind::Missing,
            InferenceError::Corrupt { .. } => ErrorKind::Corrupt,
            InferenceError::InputShape { .. }
            | InferenceError::OutputShape { .. }
            | InferenceError::OutputCount { .. } => ErrorKind::Shape,
            InferenceError::NonFinite { .. } => ErrorKind::NonFinite,
            InferenceError::Run { .. } => ErrorKind::Run,
        }
    }
}
