//! Load-time graph rewrites of a model, on its ONNX proto before tract types it or on
//! tract's typed graph before it is optimised. The files on disk are never changed.
//!
//! Three rewrites, each keeping the model's outputs (see the tests in
//! `fixture_tests.rs`):
//! - [`lift_input_pool`] (on the ONNX proto);
//! - [`convs_as_taps`] (on the ONNX proto): convs with one or two output channels;
//! - [`spatial_max_as_pool`] (on tract's typed graph): global max reductions.
//!
//! The first lifts a leading `AveragePool` out of the graph: when the
//! model's only input feeds exactly one node, an `AveragePool` with a square k×k kernel,
//! stride k, no padding, no dilation and floor mode, that node is removed and its
//! consumers read the input directly. The runtime then pools in Rust
//! ([`super::frame`]), from the frame's bytes when it can. tract's generic pooling
//! kernel walks a patch per output point and costs more than the first convolution
//! after it; the lifted form also spares writing and copying the full-size float image.

use tract_onnx::pb::{GraphProto, ModelProto, NodeProto};
use tract_onnx::prelude::*;
use tract_onnx::tract_core::ops::cnn::{MaxPool, PaddingSpec, PoolSpec};
use tract_onnx::tract_core::ops::nn::{DataFormat, Reduce, Reducer};

mod taps;
#[cfg(test)]
mod tests;

pub use taps::convs_as_taps;

fn ints<'a>(node: &'a NodeProto, name: &str) -> Option<&'a [i64]> {
    node.attribute
        .iter()
        .find(|a| a.name == name)
        .map(|a| a.ints.as_slice())
}

fn int(node: &NodeProto, name: &str) -> Option<i64> {
    node.attribute.iter().find(|a| a.name == name).map(|a| a.i)
}

/// The model's data inputs (graph inputs that are not initializers).
fn data_inputs(graph: &GraphProto) -> Vec<String> {
    graph
        .input
        .iter()
        .filter(|i| !graph.initializer.iter().any(|t| t.name == i.name))
        .map(|i| i.name.clone())
        .collect()
}

/// k if `node` is a pool this runtime can do itself: square k×k, stride k, k ≥ 2.
fn liftable_pool(node: &NodeProto) -> Option<usize> {
    if node.op_type != "AveragePool"
        || !(node.domain.is_empty() || node.domain == "ai.onnx")
        || node.input.len() != 1
        || node.output.len() != 1
    {
        return None;
    }
    let &[kh, kw] = ints(node, "kernel_shape")? else {
        return None;
    };
    if kh != kw || kh < 2 || ints(node, "strides")? != [kh, kw] {
        return None;
    }
    let zero = |name: &str, ok: i64| ints(node, name).is_none_or(|v| v.iter().all(|&x| x == ok));
    if !zero("pads", 0) || !zero("dilations", 1) || int(node, "ceil_mode").unwrap_or(0) != 0 {
        return None;
    }
    if let Some(a) = node.attribute.iter().find(|a| a.name == "auto_pad")
        && !matches!(a.s.as_slice(), b"" | b"NOTSET" | b"VALID")
    {
        return None;
    }
    usize::try_from(kh).ok()
}

/// Lifts a leading `AveragePool` (see the module documentation) out of a one-input
/// model whose input planes are `h` × `w`; returns its k, or `None` (and leaves the model
/// as it was). A k that does not divide both sides is left in the graph: the runtime's
/// pooling takes whole k×k blocks, and tract then reports the shape the file gets wrong.
pub fn lift_input_pool(proto: &mut ModelProto, h: usize, w: usize) -> Option<usize> {
    let graph = proto.graph.as_mut()?;
    let [input] = data_inputs(graph).try_into().ok()?;
    let consumers: Vec<usize> = graph
        .node
        .iter()
        .enumerate()
        .filter(|(_, n)| n.input.contains(&input))
        .map(|(i, _)| i)
        .collect();
    let &[at] = consumers.as_slice() else {
        return None;
    };
    let k = liftable_pool(&graph.node[at])
        .filter(|&k| h.is_multiple_of(k) && w.is_multiple_of(k) && k <= h.min(w))?;
    let pooled = graph.node[at].output[0].clone();
    if graph.output.iter().any(|o| o.name == pooled) {
        return None;
    }
    graph.node.remove(at);
    for node in &mut graph.node {
        for i in &mut node.input {
            if *i == pooled {
                i.clone_from(&input);
            }
        }
    }
    graph.value_info.retain(|v| v.name != pooled);
    Some(k)
}

/// Replaces each `Reduce<Max>` over both spatial axes of a rank-4 f32 tensor of known
/// size (`ReduceMax(axes = [2, 3])`, a global max pool) by a `MaxPool` whose kernel is
/// the whole plane; returns how many. Same values (a max is exact) and same [N, C, 1,
/// 1] output; tract's generic reduction slices the input once per output value
/// (0.089 ms on [1, 128, 8, 10]), its max pool walks the plane (0.025 ms).
pub fn spatial_max_as_pool(model: &mut TypedModel) -> TractResult<usize> {
    let mut rewritten = 0;
    loop {
        let mut found = None;
        for id in model.eval_order()? {
            let node = model.node(id);
            let Some(op) = node.op_as::<Reduce>() else {
                continue;
            };
            if op.reducer != Reducer::Max || op.axes.as_slice() != [2, 3] {
                continue;
            }
            let fact = model.outlet_fact(node.inputs[0])?;
            let Some(shape) = fact.shape.as_concrete() else {
                continue;
            };
            if fact.datum_type != f32::datum_type() || shape.len() != 4 {
                continue;
            }
            let pool = MaxPool {
                pool_spec: PoolSpec {
                    data_format: DataFormat::NCHW,
                    kernel_shape: tvec![shape[2], shape[3]],
                    padding: PaddingSpec::Valid,
                    dilations: None,
                    strides: None,
                    input_channels: shape[1],
                    output_channels: shape[1],
                },
                with_index_outputs: None,
            };
            found = Some(TypedModelPatch::replace_single_op(
                model,
                node,
                &node.inputs,
                pool,
            )?);
            break;
        }
        let Some(patch) = found else {
            return Ok(rewritten);
        };
        patch.apply(model)?;
        rewritten += 1;
    }
}
