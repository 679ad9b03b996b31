//! A conv with very few output channels as taps: a 1×1 conv and shifted sums (see
//! [`convs_as_taps`]), on the ONNX proto.

use tract_onnx::pb::{
    AttributeProto, GraphProto, ModelProto, NodeProto, TensorProto, attribute_proto, tensor_proto,
};

use super::{int, ints};

/// The default-domain opset a model imports (0 if none is declared).
fn onnx_opset(proto: &ModelProto) -> i64 {
    proto
        .opset_import
        .iter()
        .filter(|o| o.domain.is_empty() || o.domain == "ai.onnx")
        .map(|o| o.version)
        .max()
        .unwrap_or(0)
}

/// An initializer's values, when it is a float tensor stored in the file.
fn float_initializer(graph: &GraphProto, name: &str) -> Option<(Vec<usize>, Vec<f32>)> {
    let t = graph.initializer.iter().find(|t| t.name == name)?;
    if t.data_type != tensor_proto::DataType::Float as i32
        || t.data_location.is_some_and(|l| l != 0)
    {
        return None;
    }
    let dims: Vec<usize> = t
        .dims
        .iter()
        .map(|&d| usize::try_from(d).ok())
        .collect::<Option<_>>()?;
    let values: Vec<f32> = if !t.raw_data.is_empty() {
        t.raw_data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect()
    } else {
        t.float_data.clone()
    };
    // Checked: a crafted file's dims can overflow a product to the empty data's length.
    let len = dims.iter().try_fold(1usize, |n, &d| n.checked_mul(d))?;
    (values.len() == len).then_some((dims, values))
}

fn tensor(name: String, dims: Vec<i64>, data_type: tensor_proto::DataType) -> TensorProto {
    TensorProto {
        name,
        dims,
        data_type: data_type as i32,
        ..TensorProto::default()
    }
}

fn f32_tensor(name: String, dims: Vec<i64>, values: Vec<f32>) -> TensorProto {
    TensorProto {
        float_data: values,
        ..tensor(name, dims, tensor_proto::DataType::Float)
    }
}

fn i64_tensor(name: String, values: Vec<i64>) -> TensorProto {
    let dims = vec![values.len() as i64];
    TensorProto {
        int64_data: values,
        ..tensor(name, dims, tensor_proto::DataType::Int64)
    }
}

fn node(op: &str, name: String, input: Vec<String>, output: Vec<String>) -> NodeProto {
    NodeProto {
        op_type: op.into(),
        name,
        input,
        output,
        ..NodeProto::default()
    }
}

fn ints_attr(name: &str, ints: Vec<i64>) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: attribute_proto::AttributeType::Ints as i32,
        ints,
        ..AttributeProto::default()
    }
}

/// Whether a conv with `co` output and `ci` input channels runs faster as taps (see
/// [`convs_as_taps`]). Measured on 3×3 convs at 50×50 (`untangle bench onnx`, tract
/// 0.23): taps win for C_out = 1 (0.28× the time at C_in 16, 0.19× at 32), C_out = 2
/// (0.65×, 0.35×) and C_out = 3 at C_in 32 (0.47×); they lose from C_out = 3 at C_in 16
/// (1.16×) and C_out = 4 at C_in 32 (0.96×, a tie) on, and by 2-13× at 12-64 channels.
fn taps_pay(co: usize, ci: usize) -> bool {
    co <= 2 || co * 10 <= ci
}

/// The geometry of a conv [`convs_as_taps`] can rewrite, or `None`.
struct TapsConv {
    co: usize,
    ci: usize,
    kh: usize,
    kw: usize,
    /// Dilation (H, W).
    dil: [i64; 2],
    /// ONNX pads: H begin, W begin, H end, W end.
    pads: [i64; 4],
    weights: Vec<f32>,
    bias: Option<Vec<f32>>,
}

fn taps_conv(graph: &GraphProto, n: &NodeProto) -> Option<TapsConv> {
    if n.op_type != "Conv"
        || !(n.domain.is_empty() || n.domain == "ai.onnx")
        || !(2..=3).contains(&n.input.len())
        || n.output.len() != 1
        || int(n, "group").unwrap_or(1) != 1
    {
        return None;
    }
    if let Some(a) = n.attribute.iter().find(|a| a.name == "auto_pad")
        && !matches!(a.s.as_slice(), b"" | b"NOTSET")
    {
        return None;
    }
    let (wdims, weights) = float_initializer(graph, &n.input[1])?;
    let &[co, ci, kh, kw] = wdims.as_slice() else {
        return None;
    };
    if kh * kw < 2 || !taps_pay(co, ci) {
        return None;
    }
    if ints(n, "strides").is_some_and(|s| s.iter().any(|&s| s != 1)) {
        return None;
    }
    let dil = match ints(n, "dilations") {
        None => [1, 1],
        Some(&[dh, dw]) if dh >= 1 && dw >= 1 => [dh, dw],
        Some(_) => return None,
    };
    let pads = match ints(n, "pads") {
        None => [0; 4],
        Some(&[a, b, c, d]) if [a, b, c, d].iter().all(|&p| p >= 0) => [a, b, c, d],
        Some(_) => return None,
    };
    let bias = match n.input.get(2) {
        None => None,
        Some(b) if b.is_empty() => None,
        Some(b) => {
            let (bdims, bias) = float_initializer(graph, b)?;
            if bdims != [co] {
                return None;
            }
            Some(bias)
        }
    };
    Some(TapsConv {
        co,
        ci,
        kh,
        kw,
        dil,
        pads,
        weights,
        bias,
    })
}

/// Rewrites every stride-1, ungrouped 2-D `Conv` with very few output channels (see
/// `taps_pay`) and weights in the file as taps: one 1×1 conv to kh·kw·C_out channels
/// (block t = ty·kw + tx holds the filters' tap (ty, tx)), zero-padded as the conv,
/// then for each tap the block shifted by (ty·d_h, tx·d_w) (a `Slice`), all summed with
/// the bias. The output is the conv's, up to float summation order: y[c, i, j] =
/// b[c] + Σ_t Σ_ci w[c, ci, ty, tx] · x_pad[ci, i + ty·d_h, j + tx·d_w].
///
/// tract runs a conv as an im2col gather feeding a matrix product whose rows are the
/// output channels; with one or two of them most of every 8- or 16-row tile is wasted
/// and the gather dominates. The 1×1 conv is a plain product with the pixels as rows.
/// The slice ends count from the end of the padded map, so the rewrite needs no
/// spatial size. Needs opset ≥ 11 (`Pad` and `Slice` with tensor inputs); returns the
/// number of convs rewritten.
pub fn convs_as_taps(proto: &mut ModelProto) -> usize {
    if onnx_opset(proto) < 11 {
        return 0;
    }
    let Some(graph) = proto.graph.as_mut() else {
        return 0;
    };
    let mut rewritten = 0;
    let mut nodes = Vec::with_capacity(graph.node.len());
    let old = std::mem::take(&mut graph.node);
    for n in old {
        let Some(c) = taps_conv(graph, &n) else {
            nodes.push(n);
            continue;
        };
        let out = n.output[0].clone();
        // Names derived from the conv's (unique) output, with a marker no exporter uses.
        let name = |s: &str| format!("{out}::untangle_taps::{s}");
        let taps = c.kh * c.kw;
        // [taps·C_out, C_in, 1, 1]: block t = (ty, tx) is w[:, :, ty, tx].
        let mut w1 = Vec::with_capacity(taps * c.co * c.ci);
        for ty in 0..c.kh {
            for tx in 0..c.kw {
                for o in 0..c.co {
                    for i in 0..c.ci {
                        w1.push(c.weights[((o * c.ci + i) * c.kh + ty) * c.kw + tx]);
                    }
                }
            }
        }
        let dims = vec![(taps * c.co) as i64, c.ci as i64, 1, 1];
        graph.initializer.push(f32_tensor(name("w"), dims, w1));
        let mut conv = node(
            "Conv",
            name("conv"),
            vec![n.input[0].clone(), name("w")],
            vec![name("t")],
        );
        conv.attribute.push(ints_attr("kernel_shape", vec![1, 1]));
        nodes.push(conv);
        let [pt, pl, pb, pr] = c.pads;
        let padded = if c.pads.iter().any(|&p| p > 0) {
            graph
                .initializer
                .push(i64_tensor(name("pads"), vec![0, 0, pt, pl, 0, 0, pb, pr]));
            nodes.push(node(
                "Pad",
                name("pad"),
                vec![name("t"), name("pads")],
                vec![name("tp")],
            ));
            name("tp")
        } else {
            name("t")
        };
        graph
            .initializer
            .push(i64_tensor(name("axes"), vec![1, 2, 3]));
        let mut terms = Vec::with_capacity(taps + 1);
        // Exclusive end of a tap's window, counted from the padded map's end: the last
        // tap row ends at the end (i64::MAX), the others (k - 1 - t)·d before it.
        let end = |k: usize, t: usize, d: i64| match (k - 1 - t) as i64 * d {
            0 => i64::MAX,
            back => -back,
        };
        for ty in 0..c.kh {
            for tx in 0..c.kw {
                let t = ty * c.kw + tx;
                let (starts, ends) = (name(&format!("s{t}")), name(&format!("e{t}")));
                graph.initializer.push(i64_tensor(
                    starts.clone(),
                    vec![
                        (t * c.co) as i64,
                        ty as i64 * c.dil[0],
                        tx as i64 * c.dil[1],
                    ],
                ));
                graph.initializer.push(i64_tensor(
                    ends.clone(),
                    vec![
                        ((t + 1) * c.co) as i64,
                        end(c.kh, ty, c.dil[0]),
                        end(c.kw, tx, c.dil[1]),
                    ],
                ));
                let tap = name(&format!("tap{t}"));
                nodes.push(node(
                    "Slice",
                    name(&format!("slice{t}")),
                    vec![padded.clone(), starts, ends, name("axes")],
                    vec![tap.clone()],
                ));
                terms.push(tap);
            }
        }
        if let Some(b) = c.bias {
            let dims = vec![1, c.co as i64, 1, 1];
            graph.initializer.push(f32_tensor(name("b"), dims, b));
            terms.push(name("b"));
        }
        nodes.push(node("Sum", name("sum"), terms, vec![out]));
        rewritten += 1;
    }
    graph.node = nodes;
    rewritten
}
