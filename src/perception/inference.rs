//! The inference seam: with its submodules (`types`, `run`) and `rewrite`, the only
//! code that imports tract. Everything else sees [`Tensor`] (shape + `f32` data) and
//! the [`Inference`] trait, so a learned model, a HIL oracle or a test double can stand
//! behind the same calls.
//!
//! Each model is loaded once, given fixed input facts, optimised (`into_optimized`)
//! and turned into a runnable plan whose [`SimpleState`](tract_onnx::prelude::SimpleState)
//! is kept and reused on every call (no per-call plan or state allocation).

use std::path::{Path, PathBuf};

use tract_onnx::prelude::*;
use tract_onnx::tract_core::plan::SimpleState;
use tract_onnx::tract_hir::infer::Factoid;
use tract_onnx::tract_hir::internal::DimLike;

mod avx_state;
mod run;
mod types;

pub use run::NodeTime;
pub use types::{Batch, Dim, ErrorKind, InferenceError, InputSpec, Tensor};

/// A model that maps input tensors to output tensors. Implementations check that the
/// inputs have the loaded shape and that every output is finite.
pub trait Inference: Send {
    /// The file (or other origin) the model came from, for error messages.
    fn origin(&self) -> &Path;
    /// Whether the first input's leading dimension may vary per call.
    fn batch(&self) -> Batch;
    /// Output names in order (empty strings where the file names none).
    fn output_names(&self) -> &[String];
    /// k when the model's image input may also be given k×k mean-pooled ([1, C, H/k,
    /// W/k], see [`super::frame`]) because its leading pool was lifted out; else 1.
    fn input_pool(&self) -> usize {
        1
    }
    fn run(&mut self, inputs: &[Tensor]) -> Result<Vec<Tensor>, InferenceError>;
}

type Plan = TypedSimplePlan;
type State = SimpleState<TypedFact, Box<dyn TypedOp>>;

/// The instruction sets tract may dispatch its kernels for on this machine, as tract names
/// them (`x86_64,fma,avx2,avx512f`, ...): what it probed, edited by `TRACT_CPU_ISA`. A
/// machine with AVX-512 runs other matrix kernels than one with only AVX2, whose sums
/// round differently in the last bits, so learned perception is bit-identical only
/// where tract chose the same kernels. The set is a proxy for that choice (it also
/// lists features no f32 kernel uses); the flight log records it for replay.
pub fn kernel_isa() -> String {
    format!("{:?}", tract_linalg::isa::native())
}

/// An ONNX model on tract.
pub struct TractModel {
    path: PathBuf,
    batch: Batch,
    /// Per input: the concrete dims, `None` for the symbolic batch dimension.
    input_dims: Vec<Vec<Option<usize>>>,
    /// k of the leading k×k `AveragePool` lifted out of the graph, if one was.
    pool: Option<usize>,
    output_names: Vec<String>,
    state: State,
}

impl std::fmt::Debug for TractModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TractModel")
            .field("path", &self.path)
            .field("batch", &self.batch)
            .field("input_dims", &self.input_dims)
            .field("pool", &self.pool)
            .finish_non_exhaustive()
    }
}

fn corrupt(path: &Path, e: impl std::fmt::Display) -> InferenceError {
    InferenceError::Corrupt {
        path: path.to_path_buf(),
        reason: format!("{e:#}"),
    }
}

fn fmt_dims(dims: &[Option<usize>]) -> String {
    let parts: Vec<String> = dims
        .iter()
        .map(|d| d.map_or_else(|| "N".to_string(), |v| v.to_string()))
        .collect();
    format!("[{}]", parts.join(","))
}

impl TractModel {
    /// Loads, types and optimises `path` for `spec`. The ONNX file's declared input
    /// shapes must agree with `spec` (a fixed dimension is checked, the batch dimension
    /// is taken symbolic when the file leaves it symbolic). A leading `AveragePool` is
    /// lifted out of the graph (see `rewrite.rs`); [`Inference::run`] still takes the
    /// full-size input, and [`Inference::input_pool`] tells callers that may hand it the
    /// pooled one instead.
    pub fn load(path: &Path, spec: &InputSpec) -> Result<Self, InferenceError> {
        Self::load_with(path, spec, true)
    }

    /// [`TractModel::load`] (`lift_pool` true), or with the graph exactly as the file
    /// has it (false: no load-time rewrite at all).
    pub fn load_with(
        path: &Path,
        spec: &InputSpec,
        lift_pool: bool,
    ) -> Result<Self, InferenceError> {
        let options = LoadOptions {
            lift_pool,
            graph_rewrites: lift_pool,
            ..LoadOptions::default()
        };
        Self::load_with_options(path, spec, &options)
    }

    /// [`TractModel::load`] with explicit [`LoadOptions`].
    pub fn load_with_options(
        path: &Path,
        spec: &InputSpec,
        options: &LoadOptions,
    ) -> Result<Self, InferenceError> {
        if !path.is_file() {
            return Err(InferenceError::Missing {
                path: path.to_path_buf(),
            });
        }
        let proto = tract_onnx::onnx()
            .proto_model_for_path(path)
            .map_err(|e| corrupt(path, e))?;
        Self::from_proto(path, proto, spec, options)
    }

    /// [`TractModel::load_with_options`] on a model already parsed; `path` names it in
    /// errors.
    pub(crate) fn from_proto(
        path: &Path,
        mut proto: tract_onnx::pb::ModelProto,
        spec: &InputSpec,
        options: &LoadOptions,
    ) -> Result<Self, InferenceError> {
        let lift_pool = options.lift_pool;
        let onnx = tract_onnx::onnx();
        // Only an image input of rank 4 with fixed H and W is pooled here.
        let pool = match spec.inputs.as_slice() {
            [d] if lift_pool && d.len() == 4 => match d[2..] {
                [Dim::Fixed(h), Dim::Fixed(w)] => super::rewrite::lift_input_pool(&mut proto, h, w),
                _ => None,
            },
            _ => None,
        };
        if options.graph_rewrites {
            super::rewrite::convs_as_taps(&mut proto);
        }
        let mut model = onnx
            .model_for_proto_model(&proto)
            .map_err(|e| corrupt(path, e))?;
        let declared = model.input_outlets().map_err(|e| corrupt(path, e))?.len();
        if declared != spec.inputs.len() {
            return Err(InferenceError::InputShape {
                path: path.to_path_buf(),
                index: declared.min(spec.inputs.len()),
                expected: format!("{} input(s)", spec.inputs.len()),
                found: format!("{declared} input(s)"),
            });
        }
        let mut batch = Batch::Fixed(1);
        let mut input_dims = Vec::with_capacity(spec.inputs.len());
        for (index, wanted) in spec.inputs.iter().enumerate() {
            let fact = model
                .input_fact(index)
                .map_err(|e| corrupt(path, e))?
                .clone();
            let file_dims = declared_dims(&fact, wanted.len());
            let mut dims: Vec<Option<usize>> = Vec::with_capacity(wanted.len());
            let mut tdims: Vec<TDim> = Vec::with_capacity(wanted.len());
            let mismatch = || InferenceError::InputShape {
                path: path.to_path_buf(),
                index,
                expected: fmt_dims(
                    &wanted
                        .iter()
                        .map(|d| match d {
                            Dim::Fixed(v) => Some(*v),
                            Dim::Batch => None,
                        })
                        .collect::<Vec<_>>(),
                ),
                found: fmt_declared(&file_dims),
            };
            if file_dims.len() != wanted.len() {
                return Err(mismatch());
            }
            for (axis, (wanted_dim, file_dim)) in wanted.iter().zip(&file_dims).enumerate() {
                // The lifted pool's input: the plan reads H/k × W/k.
                let k = if axis >= 2 { pool.unwrap_or(1) } else { 1 };
                match (wanted_dim, file_dim) {
                    (Dim::Fixed(v), Declared::Fixed(f)) if v != f => return Err(mismatch()),
                    (Dim::Fixed(v), _) => {
                        dims.push(Some(*v));
                        tdims.push((*v / k).into());
                    }
                    (Dim::Batch, Declared::Fixed(f)) => {
                        batch = Batch::Fixed(*f);
                        dims.push(Some(*f));
                        tdims.push((*f).into());
                    }
                    (Dim::Batch, Declared::Symbolic | Declared::Unknown) => {
                        batch = Batch::Dynamic;
                        dims.push(None);
                        tdims.push(model.sym("N").into());
                    }
                }
            }
            model = model
                .with_input_fact(index, f32::fact(tdims.clone()).into())
                .map_err(|e| corrupt(path, e))?;
            input_dims.push(dims);
        }
        let typed = optimise(model, options).map_err(|e| corrupt(path, e))?;
        let output_names = typed
            .output_outlets()
            .map_err(|e| corrupt(path, e))?
            .iter()
            .map(|o| {
                typed
                    .outlet_label(*o)
                    .map(str::to_string)
                    .unwrap_or_else(|| typed.node(o.node).name.clone())
            })
            .collect();
        let plan: std::sync::Arc<Plan> = typed.into_runnable().map_err(|e| corrupt(path, e))?;
        let state = SimpleState::new(&plan).map_err(|e| corrupt(path, e))?;
        Ok(TractModel {
            path: path.to_path_buf(),
            batch,
            input_dims,
            pool,
            output_names,
            state,
        })
    }
}

/// How [`TractModel::load_with_options`] turns the file into a plan.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LoadOptions {
    /// Lift a leading `AveragePool` out of the graph (see `rewrite.rs`).
    pub lift_pool: bool,
    /// The other load-time rewrites of `rewrite.rs` (convs with one or two output
    /// channels as taps, global max reductions as max pools). Outputs unchanged.
    pub graph_rewrites: bool,
    /// tract model transforms (by registered name, e.g. `conv_nhwc`) applied, in order,
    /// to the decluttered graph before it is optimised.
    pub transforms: Vec<String>,
}

impl Default for LoadOptions {
    /// What [`TractModel::load`] does.
    fn default() -> Self {
        LoadOptions {
            lift_pool: true,
            graph_rewrites: true,
            transforms: Vec::new(),
        }
    }
}

/// Types, declutters, applies the typed-graph rewrites and `options.transforms`, and
/// optimises.
fn optimise(model: InferenceModel, options: &LoadOptions) -> TractResult<TypedModel> {
    let mut typed = model.into_typed()?;
    typed.declutter()?;
    if options.graph_rewrites {
        super::rewrite::spatial_max_as_pool(&mut typed)?;
    }
    if !options.transforms.is_empty() {
        for name in &options.transforms {
            let Some(t) = tract_onnx::tract_core::transform::get_transform(name)? else {
                return Err(TractError::msg(format!("unknown tract transform {name:?}")));
            };
            typed.transform(&*t)?;
        }
        typed.declutter()?;
    }
    typed.optimize()?;
    Ok(typed)
}

#[derive(Clone, Debug, PartialEq)]
enum Declared {
    Fixed(usize),
    Symbolic,
    Unknown,
}

fn fmt_declared(d: &[Declared]) -> String {
    let parts: Vec<String> = d
        .iter()
        .map(|d| match d {
            Declared::Fixed(v) => v.to_string(),
            Declared::Symbolic => "sym".to_string(),
            Declared::Unknown => "?".to_string(),
        })
        .collect();
    format!("[{}]", parts.join(","))
}

/// The input dims the ONNX file declares. A file without shape information is taken
/// as all-unknown of the wanted rank.
fn declared_dims(fact: &InferenceFact, rank: usize) -> Vec<Declared> {
    if fact.shape.is_open() && fact.shape.dims().count() == 0 {
        return vec![Declared::Unknown; rank];
    }
    fact.shape
        .dims()
        .map(|d| match d.concretize() {
            Some(t) => t.to_usize().map_or(Declared::Symbolic, Declared::Fixed),
            None => Declared::Unknown,
        })
        .collect()
}

/// Checks an output's shape against `expected` (`None` = any size), naming the model.
pub fn check_output(
    model: &dyn Inference,
    outputs: &[Tensor],
    index: usize,
    expected: &[Option<usize>],
) -> Result<(), InferenceError> {
    let Some(t) = outputs.get(index) else {
        return Err(InferenceError::OutputCount {
            path: model.origin().to_path_buf(),
            expected: index + 1,
            found: outputs.len(),
        });
    };
    let fits = t.shape.len() == expected.len()
        && t.shape
            .iter()
            .zip(expected)
            .all(|(s, e)| e.is_none_or(|e| e == *s));
    if fits {
        Ok(())
    } else {
        Err(InferenceError::OutputShape {
            path: model.origin().to_path_buf(),
            index,
            name: model.output_names().get(index).cloned().unwrap_or_default(),
            expected: fmt_dims(expected),
            found: t.shape.clone(),
        })
    }
}
