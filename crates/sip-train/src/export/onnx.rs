//! ONNX: `sip_policy.onnx`, opset 13 (the input layout's features by Slice, Sin, Cos and
//! Concat, Mul by the feature scales, then Gemm and Relu/Tanh per layer, the head by Slice,
//! Softplus, Mul, Add), input `obs` [N, 4], outputs `mean`, `std` [N, 1], written with prost
//! from the messages of [`super::onnx_pb`].

use super::ExportFile;
use super::header_line;
use super::onnx_pb as pb;
use prost::Message;
use sip_policy::file::Network;
use sip_policy::net::{Activation, InputLayout};

pub(super) fn tensor_f32(name: &str, dims: &[i64], data: impl IntoIterator<Item = f64>) -> pb::TensorProto {
    let raw: Vec<u8> = data.into_iter().flat_map(|v| (v as f32).to_le_bytes()).collect();
    pb::TensorProto { dims: dims.to_vec(), data_type: pb::FLOAT, name: name.into(), raw_data: raw }
}

pub(super) fn tensor_i64(name: &str, data: &[i64]) -> pb::TensorProto {
    let raw: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    pb::TensorProto { dims: vec![data.len() as i64], data_type: pb::INT64, name: name.into(), raw_data: raw }
}

pub(super) fn node(op: &str, inputs: &[&str], output: &str, attrs: Vec<pb::AttributeProto>) -> pb::NodeProto {
    pb::NodeProto {
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        name: format!("{op}_{output}"),
        op_type: op.into(),
        attribute: attrs,
    }
}

pub(super) fn value_info(name: &str, cols: i64) -> pb::ValueInfoProto {
    let dims = vec![
        pb::Dimension { dim_value: None, dim_param: Some("N".into()) },
        pb::Dimension { dim_value: Some(cols), dim_param: None },
    ];
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            tensor_type: Some(pb::TypeProtoTensor {
                elem_type: pb::FLOAT,
                shape: Some(pb::TensorShapeProto { dim: dims }),
            }),
        }),
    }
}

/// The Gaussian head's constants: the scales and the slice indices (beside `obs_scale`, whose
/// length is the input's).
pub(super) fn head_initializers(
    obs_scale: &[f64],
    mean_scale: f64,
    std_scale: f64,
    std_floor: f64,
) -> Vec<pb::TensorProto> {
    vec![
        tensor_f32("obs_scale", &[obs_scale.len() as i64], obs_scale.iter().copied()),
        tensor_f32("mean_scale", &[], [mean_scale]),
        tensor_f32("std_scale", &[], [std_scale]),
        tensor_f32("std_floor", &[], [std_floor]),
        tensor_i64("zero", &[0]),
        tensor_i64("one", &[1]),
        tensor_i64("two", &[2]),
    ]
}

/// The Gaussian head from the last layer's output `z` [N, 2]: `mean = mean_scale z[:, 0]`,
/// `std = std_scale softplus(z[:, 1]) + std_floor`.
pub(super) fn head_nodes() -> Vec<pb::NodeProto> {
    vec![
        node("Slice", &["z", "zero", "one", "one"], "z_mean", vec![]),
        node("Slice", &["z", "one", "two", "one"], "z_std", vec![]),
        node("Mul", &["z_mean", "mean_scale"], "mean", vec![]),
        node("Softplus", &["z_std"], "softplus", vec![]),
        node("Mul", &["softplus", "std_scale"], "std_scaled", vec![]),
        node("Add", &["std_scaled", "std_floor"], "std", vec![]),
    ]
}

/// The `transB` attribute of a Gemm with row-major `out x in` weights.
pub(super) fn trans_b() -> Vec<pb::AttributeProto> {
    vec![pb::AttributeProto { name: "transB".into(), i: 1, r#type: pb::ATTR_INT }]
}

/// The model: input `obs` [N, `state_len`], outputs `mean` and `std` [N, 1], opset 13.
pub(super) fn model_bytes(
    state_len: i64,
    nodes: Vec<pb::NodeProto>,
    initializer: Vec<pb::TensorProto>,
    doc_string: String,
    model_version: i64,
    metadata: (&str, String),
) -> Vec<u8> {
    let model = pb::ModelProto {
        ir_version: 7,
        producer_name: "sip".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        domain: "org.sip".into(),
        model_version,
        doc_string,
        graph: Some(pb::GraphProto {
            node: nodes,
            name: "sip_policy".into(),
            initializer,
            doc_string: String::new(),
            input: vec![value_info("obs", state_len)],
            output: vec![value_info("mean", 1), value_info("std", 1)],
        }),
        opset_import: vec![pb::OperatorSetIdProto { domain: String::new(), version: 13 }],
        metadata_props: vec![pb::StringStringEntryProto { key: metadata.0.into(), value: metadata.1 }],
    };
    model.encode_to_vec()
}

/// `sip_policy.onnx` of `n`.
pub(super) fn file(n: &Network, source: &str) -> ExportFile {
    let mut init = head_initializers(&n.obs_scale, n.head.mean_scale, n.head.std_scale, n.head.std_floor);
    init.push(tensor_i64("four", &[4]));
    let mut nodes = Vec::new();
    match n.inputs {
        InputLayout::State | InputLayout::DipState => nodes.push(node("Mul", &["obs", "obs_scale"], "h0", vec![])),
        InputLayout::SinCos => {
            nodes.push(node("Slice", &["obs", "zero", "one", "one"], "f_x", vec![]));
            nodes.push(node("Slice", &["obs", "one", "two", "one"], "f_alpha", vec![]));
            nodes.push(node("Slice", &["obs", "two", "four", "one"], "f_rates", vec![]));
            nodes.push(node("Sin", &["f_alpha"], "f_sin", vec![]));
            nodes.push(node("Cos", &["f_alpha"], "f_cos", vec![]));
            let axis = vec![pb::AttributeProto { name: "axis".into(), i: 1, r#type: pb::ATTR_INT }];
            nodes.push(node("Concat", &["f_x", "f_sin", "f_cos", "f_rates"], "features", axis));
            nodes.push(node("Mul", &["features", "obs_scale"], "h0", vec![]));
        }
        InputLayout::DipSinCos => {
            init.push(tensor_i64("three", &[3]));
            init.push(tensor_i64("six", &[6]));
            nodes.push(node("Slice", &["obs", "zero", "one", "one"], "f_x", vec![]));
            nodes.push(node("Slice", &["obs", "one", "two", "one"], "f_alpha1", vec![]));
            nodes.push(node("Slice", &["obs", "two", "three", "one"], "f_alpha2", vec![]));
            nodes.push(node("Slice", &["obs", "three", "six", "one"], "f_rates", vec![]));
            for link in ["1", "2"] {
                nodes.push(node("Sin", &[&format!("f_alpha{link}")], &format!("f_sin{link}"), vec![]));
                nodes.push(node("Cos", &[&format!("f_alpha{link}")], &format!("f_cos{link}"), vec![]));
            }
            let axis = vec![pb::AttributeProto { name: "axis".into(), i: 1, r#type: pb::ATTR_INT }];
            let parts = ["f_x", "f_sin1", "f_cos1", "f_sin2", "f_cos2", "f_rates"];
            nodes.push(node("Concat", &parts, "features", axis));
            nodes.push(node("Mul", &["features", "obs_scale"], "h0", vec![]));
        }
    }
    for (l, layer) in n.layers.iter().enumerate() {
        let (rows, cols) = (layer.w.len() as i64, layer.w.first().map_or(0, |r| r.len()) as i64);
        let (wn, bn) = (format!("W{}", l + 1), format!("b{}", l + 1));
        init.push(tensor_f32(&wn, &[rows, cols], layer.w.iter().flatten().copied()));
        init.push(tensor_f32(&bn, &[rows], layer.b.iter().copied()));
        let (input, pre, out) = (format!("h{l}"), format!("z{}", l + 1), format!("h{}", l + 1));
        let last = l + 1 == n.layers.len();
        match layer.activation {
            Activation::Identity => {
                nodes.push(node("Gemm", &[&input, &wn, &bn], if last { "z" } else { &out }, trans_b()))
            }
            a => {
                nodes.push(node("Gemm", &[&input, &wn, &bn], &pre, trans_b()));
                let op = if a == Activation::Relu { "Relu" } else { "Tanh" };
                nodes.push(node(op, &[&pre], &out, vec![]));
            }
        }
    }
    nodes.extend(head_nodes());
    let widths = n.widths().iter().map(|w| w.to_string()).collect::<Vec<_>>().join("-");
    let obs = match n.inputs {
        InputLayout::State | InputLayout::SinCos => {
            "the Quanser IP02 single inverted pendulum ({widths} MLP, inputs `{inputs}` from obs [N, 4] = x, alpha, x_dot, \
             alpha_dot)"
        }
        InputLayout::DipState | InputLayout::DipSinCos => {
            "the double inverted pendulum on the Quanser IP02 ({widths} MLP, inputs `{inputs}` from obs [N, 6] = x, \
             alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot)"
        }
    };
    let obs = obs.replace("{widths}", &widths).replace("{inputs}", n.inputs.name());
    let doc = format!("Gaussian policy for {obs}. Outputs mean and std [N, 1], V. {}", header_line(source));
    ExportFile {
        name: "sip_policy.onnx",
        bytes: model_bytes(n.inputs.state_len() as i64, nodes, init, doc, 2, ("widths", widths)),
    }
}
