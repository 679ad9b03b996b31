//! The load-time rewrites keep a model's outputs: small models built here as ONNX
//! protos, run through tract with and without the rewrites (the shipped models are
//! checked the same way in `fixture_tests.rs`).

use std::path::Path;

use tract_onnx::pb::{
    AttributeProto, GraphProto, ModelProto, NodeProto, OperatorSetIdProto, TensorProto, TypeProto,
    ValueInfoProto, attribute_proto, tensor_proto, type_proto,
};

use super::convs_as_taps;
use crate::perception::inference::{Dim, Inference, InputSpec, LoadOptions, Tensor, TractModel};

fn ints(name: &str, ints: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: attribute_proto::AttributeType::Ints as i32,
        ints: ints.to_vec(),
        ..AttributeProto::default()
    }
}

fn int(name: &str, i: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: attribute_proto::AttributeType::Int as i32,
        i,
        ..AttributeProto::default()
    }
}

/// Deterministic values in [-0.5, 0.5) (no RNG needed for a fixed pattern).
fn pattern(n: usize, seed: usize) -> Vec<f32> {
    (0..n)
        .map(|i| ((i * 7919 + seed * 104_729) % 1000) as f32 / 1000.0 - 0.5)
        .collect()
}

/// A float initializer; `raw` stores it as little-endian bytes, else as `float_data`.
fn weights(name: &str, dims: &[i64], seed: usize, raw: bool) -> TensorProto {
    let n = dims.iter().product::<i64>() as usize;
    let v = pattern(n, seed);
    TensorProto {
        name: name.into(),
        dims: dims.to_vec(),
        data_type: tensor_proto::DataType::Float as i32,
        raw_data: if raw {
            v.iter().flat_map(|x| x.to_le_bytes()).collect()
        } else {
            Vec::new()
        },
        float_data: if raw { Vec::new() } else { v },
        ..TensorProto::default()
    }
}

fn conv(x: &str, w: &str, b: Option<&str>, y: &str, attrs: Vec<AttributeProto>) -> NodeProto {
    let mut input = vec![x.to_string(), w.to_string()];
    input.extend(b.map(str::to_string));
    NodeProto {
        op_type: "Conv".into(),
        name: y.into(),
        input,
        output: vec![y.into()],
        attribute: attrs,
        ..NodeProto::default()
    }
}

fn model(nodes: Vec<NodeProto>, init: Vec<TensorProto>, outputs: &[&str]) -> ModelProto {
    let info = |n: &str| ValueInfoProto {
        name: n.into(),
        ..ValueInfoProto::default()
    };
    // A float tensor of unknown shape: the test's input spec gives the shape.
    let input = ValueInfoProto {
        r#type: Some(TypeProto {
            value: Some(type_proto::Value::TensorType(type_proto::Tensor {
                elem_type: tensor_proto::DataType::Float as i32,
                shape: None,
            })),
            ..TypeProto::default()
        }),
        ..info("x")
    };
    ModelProto {
        ir_version: 8,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
        graph: Some(GraphProto {
            name: "rewrite-test".into(),
            node: nodes,
            initializer: init,
            input: vec![input],
            output: outputs.iter().map(|o| info(o)).collect(),
            ..GraphProto::default()
        }),
        ..ModelProto::default()
    }
}

/// Runs `proto` on `input` with the default load (rewrites on) and with none.
fn both(proto: &ModelProto, input: &Tensor) -> (Vec<Tensor>, Vec<Tensor>, TractModel) {
    let spec = InputSpec {
        inputs: vec![input.shape.iter().map(|&d| Dim::Fixed(d)).collect()],
    };
    let plain = LoadOptions {
        lift_pool: false,
        graph_rewrites: false,
        transforms: Vec::new(),
    };
    let origin = Path::new("rewrite-test.onnx");
    let mut a = TractModel::from_proto(origin, proto.clone(), &spec, &LoadOptions::default())
        .expect("rewritten model loads");
    let mut b = TractModel::from_proto(origin, proto.clone(), &spec, &plain).expect("plain loads");
    let got = a.run(std::slice::from_ref(input)).unwrap();
    let want = b.run(std::slice::from_ref(input)).unwrap();
    (got, want, a)
}

fn worst(a: &Tensor, b: &Tensor) -> f32 {
    assert_eq!(a.shape, b.shape);
    a.data
        .iter()
        .zip(&b.data)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// C_out = 1 with dilation 2 and uneven pads, C_out = 2 with a bias and a 3×1 kernel
/// and no pads, and a 16-channel conv that stays a conv.
#[test]
fn convs_with_one_or_two_outputs_become_taps_with_the_same_outputs() {
    let nodes = vec![
        conv(
            "x",
            "w1",
            None,
            "y1",
            vec![
                ints("kernel_shape", &[3, 3]),
                ints("dilations", &[2, 2]),
                ints("pads", &[2, 1, 3, 3]),
            ],
        ),
        conv("x", "w2", Some("b2"), "y2", vec![int("group", 1)]),
        conv(
            "x",
            "w3",
            Some("b3"),
            "y3",
            vec![ints("pads", &[1, 1, 1, 1])],
        ),
    ];
    let init = vec![
        weights("w1", &[1, 16, 3, 3], 1, true),
        weights("w2", &[2, 16, 3, 1], 2, false),
        weights("b2", &[2], 3, false),
        weights("w3", &[16, 16, 3, 3], 4, true),
        weights("b3", &[16], 5, true),
    ];
    let proto = model(nodes, init, &["y1", "y2", "y3"]);
    let mut rewritten = proto.clone();
    assert_eq!(convs_as_taps(&mut rewritten), 2, "y1 and y2, not y3");
    let graph = rewritten.graph.as_ref().unwrap();
    assert_eq!(graph.node.iter().filter(|n| n.op_type == "Conv").count(), 3);
    assert_eq!(graph.node.iter().filter(|n| n.op_type == "Sum").count(), 2);

    let input = Tensor::new(vec![1, 16, 13, 11], pattern(16 * 13 * 11, 9)).unwrap();
    let (got, want, _) = both(&proto, &input);
    // y1: 13 + 2 + 3 - 4 = 14 rows, 11 + 1 + 3 - 4 = 11 columns; y2: 11 × 11.
    assert_eq!(want[0].shape, vec![1, 1, 14, 11]);
    assert_eq!(want[1].shape, vec![1, 2, 11, 11]);
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        let d = worst(g, w);
        assert!(d < 1e-5, "output {i} differs by {d}");
    }
    assert_eq!(got[2], want[2], "the 16-channel conv is untouched");
}

/// Strided, grouped, auto-padded and weight-less (input) convs are left alone.
#[test]
fn convs_taps_cannot_express_are_left_alone() {
    let nodes = vec![
        conv("x", "w", None, "s", vec![ints("strides", &[2, 2])]),
        conv("x", "wg", None, "g", vec![int("group", 2)]),
        conv(
            "x",
            "w",
            None,
            "a",
            vec![AttributeProto {
                name: "auto_pad".into(),
                r#type: attribute_proto::AttributeType::String as i32,
                s: b"SAME_UPPER".to_vec(),
                ..AttributeProto::default()
            }],
        ),
        conv("x", "x", None, "i", vec![]),
    ];
    let init = vec![
        weights("w", &[1, 4, 3, 3], 1, true),
        weights("wg", &[2, 2, 3, 3], 2, true),
    ];
    let mut proto = model(nodes, init, &["s", "g", "a", "i"]);
    let before = proto.clone();
    assert_eq!(convs_as_taps(&mut proto), 0);
    assert_eq!(proto, before);
}

/// A crafted file whose weight dims multiply past `usize::MAX` (to the length of its
/// empty data, in wrapping arithmetic) is not rewritten; loading it is an error, not a
/// panic.
#[test]
fn weight_dims_that_overflow_are_not_taken_for_the_data() {
    let huge = TensorProto {
        name: "w".into(),
        dims: vec![1, 1 << 62, 2, 2],
        data_type: tensor_proto::DataType::Float as i32,
        ..TensorProto::default()
    };
    let mut proto = model(vec![conv("x", "w", None, "y", vec![])], vec![huge], &["y"]);
    let before = proto.clone();
    assert_eq!(convs_as_taps(&mut proto), 0);
    assert_eq!(proto, before);
    let spec = InputSpec {
        inputs: vec![vec![
            Dim::Fixed(1),
            Dim::Fixed(4),
            Dim::Fixed(8),
            Dim::Fixed(8),
        ]],
    };
    let loaded = TractModel::from_proto(
        Path::new("overflow.onnx"),
        proto,
        &spec,
        &LoadOptions::default(),
    );
    assert!(loaded.is_err());
}

/// A leading pool is lifted only when its k divides both sides of the input: larger than
/// the input (k = 256 on 200 × 200) or not dividing it (k = 3), it stays in the graph.
#[test]
fn a_pool_that_does_not_tile_the_input_is_not_lifted() {
    let pool = |k: i64| NodeProto {
        op_type: "AveragePool".into(),
        input: vec!["x".into()],
        output: vec!["y".into()],
        attribute: vec![ints("kernel_shape", &[k, k]), ints("strides", &[k, k])],
        ..NodeProto::default()
    };
    for (k, lifted) in [(256, None), (3, None), (4, Some(4))] {
        let mut proto = model(
            vec![pool(k), conv("y", "w", None, "z", vec![])],
            vec![weights("w", &[4, 3, 1, 1], 1, true)],
            &["z"],
        );
        assert_eq!(
            super::lift_input_pool(&mut proto, 200, 200),
            lifted,
            "k = {k}"
        );
    }
}

/// `ReduceMax` over H and W runs as a max pool, with identical values.
#[test]
fn spatial_max_runs_as_a_max_pool_with_the_same_values() {
    let nodes = vec![
        NodeProto {
            op_type: "ReduceMax".into(),
            name: "m".into(),
            input: vec!["x".into()],
            output: vec!["m".into()],
            attribute: vec![ints("axes", &[2, 3]), int("keepdims", 0)],
            ..NodeProto::default()
        },
        NodeProto {
            op_type: "ReduceMax".into(),
            name: "k".into(),
            input: vec!["x".into()],
            output: vec!["k".into()],
            attribute: vec![ints("axes", &[3])],
            ..NodeProto::default()
        },
    ];
    let proto = model(nodes, vec![], &["m", "k"]);
    let input = Tensor::new(vec![2, 8, 5, 7], pattern(2 * 8 * 5 * 7, 4)).unwrap();
    let (got, want, mut m) = both(&proto, &input);
    assert_eq!(got, want);
    assert_eq!(want[0].shape, vec![2, 8]);
    let ops: Vec<String> = m
        .profile(&[input], 1)
        .unwrap()
        .into_iter()
        .map(|n| n.op)
        .collect();
    assert!(ops.iter().any(|o| o.contains("MaxPool")), "{ops:?}");
    // The one-axis reduction is not a global pool and stays a reduction.
    assert_eq!(
        ops.iter().filter(|o| o.contains("Reduce<Max>")).count(),
        1,
        "{ops:?}"
    );
}
