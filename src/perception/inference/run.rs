//! Running a loaded [`TractModel`]: the input checks, the [`Inference`] calls and the
//! per-node profile of `bench perception --profile`.

use std::path::Path;

use tract_onnx::prelude::*;
use tract_onnx::tract_core::ops::OpState;
use tract_onnx::tract_core::plan::EvalContext;

use super::{Inference, InferenceError, TractModel, avx_state, corrupt, fmt_dims};
use crate::perception::inference::{Batch, Tensor};
impl Inference for TractModel {
    fn origin(&self) -> &Path {
        &self.path
    }

    fn batch(&self) -> Batch {
        self.batch
    }

    fn output_names(&self) -> &[String] {
        &self.output_names
    }

    fn input_pool(&self) -> usize {
        self.pool.unwrap_or(1)
    }

    fn run(&mut self, inputs: &[Tensor]) -> Result<Vec<Tensor>, InferenceError> {
        let values = self.tract_inputs(inputs)?;
        let outputs = self
            .state
            .run_plan_with_eval(values, eval_node)
            .map_err(|e| InferenceError::Run {
                path: self.path.clone(),
                reason: format!("{e:#}"),
            })?;
        let mut out = Vec::with_capacity(outputs.len());
        for (index, value) in outputs.into_iter().enumerate() {
            let view = value
                .to_plain_array_view::<f32>()
                .map_err(|e| InferenceError::Run {
                    path: self.path.clone(),
                    reason: format!("output {index} is not f32: {e:#}"),
                })?;
            let data: Vec<f32> = view.iter().copied().collect();
            if let Some((at, &value)) = data.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(InferenceError::NonFinite {
                    path: self.path.clone(),
                    index,
                    at,
                    value,
                });
            }
            out.push(Tensor {
                shape: view.shape().to_vec(),
                data,
            });
        }
        Ok(out)
    }
}

/// One node of the plan, as tract's own `SimpleState::run` evaluates it, then the vector
/// registers cleared: between nodes tract runs its own Rust, and after the last one ours
/// (see `avx_state`).
fn eval_node(
    ctx: &EvalContext,
    state: Option<&mut (dyn OpState + 'static)>,
    node: &TypedNode,
    input: TVec<TValue>,
) -> TractResult<TVec<TValue>> {
    let out = tract_onnx::tract_core::plan::eval(ctx, state, node, input);
    avx_state::clear_upper_vector_state();
    out
}

/// Time spent in one node of a loaded model's plan, for `untangle bench perception
/// --profile`.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeTime {
    pub name: String,
    /// The optimised op (e.g. `OptSumPool`, `LazyIm2Col`, `OptMatMul`) and its shape info.
    pub op: String,
    /// Median over the profiled runs, in ms.
    pub ms: f64,
}

impl TractModel {
    /// Checks `inputs` against the loaded shapes and wraps them as tract values.
    fn tract_inputs(&self, inputs: &[Tensor]) -> Result<TVec<TValue>, InferenceError> {
        if inputs.len() != self.input_dims.len() {
            return Err(InferenceError::InputShape {
                path: self.path.clone(),
                index: inputs.len().min(self.input_dims.len()),
                expected: format!("{} input(s)", self.input_dims.len()),
                found: format!("{} input(s)", inputs.len()),
            });
        }
        let mut values: TVec<TValue> = TVec::new();
        for (index, (t, dims)) in inputs.iter().zip(&self.input_dims).enumerate() {
            let fits = |k: usize| {
                t.shape.len() == dims.len()
                    && t.shape.iter().zip(dims).enumerate().all(|(axis, (s, d))| {
                        let k = if axis >= 2 { k } else { 1 };
                        d.is_none_or(|d| d / k == *s)
                    })
            };
            let k = self.pool.unwrap_or(1);
            let shape_error = || InferenceError::InputShape {
                path: self.path.clone(),
                index,
                expected: if k > 1 {
                    let pooled: Vec<Option<usize>> = dims
                        .iter()
                        .enumerate()
                        .map(|(axis, d)| if axis >= 2 { d.map(|d| d / k) } else { *d })
                        .collect();
                    format!(
                        "{} (or {k}×{k}-pooled {})",
                        fmt_dims(dims),
                        fmt_dims(&pooled)
                    )
                } else {
                    fmt_dims(dims)
                },
                found: format!("{:?}", t.shape),
            };
            if t.shape.iter().product::<usize>() != t.data.len() {
                return Err(shape_error());
            }
            let tensor = if k > 1 && fits(1) {
                // Full size in, the lifted pool done here.
                let &[n, c, h, w] = t.shape.as_slice() else {
                    return Err(shape_error());
                };
                let shape = vec![n, c, h / k, w / k];
                let mut pooled = vec![0.0f32; shape.iter().product()];
                crate::perception::frame::pool_nchw(&t.data, [n, c, h, w], k, &mut pooled);
                tract_ndarray::ArrayD::from_shape_vec(shape, pooled)
                    .map_err(|e| corrupt(&self.path, e))?
                    .into_tensor()
            } else if fits(k) {
                tract_onnx::prelude::Tensor::from_shape(&t.shape, &t.data)
                    .map_err(|e| corrupt(&self.path, e))?
            } else {
                return Err(shape_error());
            };
            values.push(tensor.into());
        }
        Ok(values)
    }

    /// Runs the plan `iters` times on `inputs` and reports each node's median time, in
    /// plan order. Diagnostics only: the normal path is [`Inference::run`].
    pub fn profile(
        &mut self,
        inputs: &[Tensor],
        iters: usize,
    ) -> Result<Vec<NodeTime>, InferenceError> {
        let n = self.state.model().nodes().len();
        let mut samples: Vec<Vec<f64>> = vec![Vec::with_capacity(iters); n];
        for _ in 0..iters.max(1) {
            let values = self.tract_inputs(inputs)?;
            self.state
                .run_plan_with_eval(values, |ctx, state, node, input| {
                    let t0 = std::time::Instant::now();
                    let out = eval_node(ctx, state, node, input);
                    samples[node.id].push(t0.elapsed().as_secs_f64() * 1e3);
                    out
                })
                .map_err(|e| InferenceError::Run {
                    path: self.path.clone(),
                    reason: format!("{e:#}"),
                })?;
        }
        let model = self.state.model();
        let mut out = Vec::new();
        for &id in self.state.plan().order_without_consts() {
            let mut s = std::mem::take(&mut samples[id]);
            if s.is_empty() {
                continue;
            }
            s.sort_by(f64::total_cmp);
            let node = model.node(id);
            out.push(NodeTime {
                name: node.name.clone(),
                op: format!(
                    "{} {}",
                    node.op().name(),
                    node.op().info().unwrap_or_default().join(" ")
                ),
                ms: s[s.len() / 2],
            });
        }
        Ok(out)
    }
}
