//! Every format for a version-2 weight file (a deeper network, `sip_policy::net`): layers
//! `1..L` with their activations, the declared input layout (`state`, or `sin_cos`, computed by
//! the exported code from the state `[x, alpha, x_dot, alpha_dot]`), then the same Gaussian head
//! as version 1. The files carry the same names as version 1's where one exists.
//!
//! | format | files |
//! |---|---|
//! | `matlab` | `sip_policy.m` (`W{l}`, `b{l}` per layer), `sip_policy_action.m`, `sip_policy.mat` (`W1..WL`, `b1..bL`, `obs_scale`, scales, `layers`) |
//! | `c` | `sip_policy.h`, `sip_policy.c` (flat `static const float` arrays, one loop over the layers) |
//! | `rust` | `sip_policy_weights.rs` (`static` arrays and `POLICY: sip_policy::net::NetRef<'static>`) |
//! | `onnx` | `sip_policy.onnx` (opset 13; features, Mul, then Gemm and Relu/Tanh per layer, the head) |
//! | `csv` | `W{l}.csv`, `b{l}.csv` per layer, `layers.csv` (`layer,inputs,outputs,activation`), `scaling.csv` |

use super::onnx_pb as pb;
use super::{ExportFile, Format, header_line};
use crate::Error;
use sip_policy::net::{Activation, InputLayout, Network};
use std::fmt::Write as _;

use super::c::f32_lit as f32_c;

fn c_files(n: &Network, source: &str) -> Vec<ExportFile> {
    let widths = n.widths();
    let layers = n.layers.len();
    let join = |v: Vec<String>| v.join(", ");
    let what = format!(
        "{} MLP ({}), inputs `{}`",
        widths.iter().map(|w| w.to_string()).collect::<Vec<_>>().join("-"),
        n.layers.iter().map(|l| l.activation.name()).collect::<Vec<_>>().join(", "),
        n.inputs.name()
    );
    let header = super::c::header_text(source, &what, "expf, log1pf, tanhf, sinf, cosf", "");
    let max_w = widths.iter().copied().max().unwrap_or(1);
    let mut o = format!("/* {} */\n#include \"sip_policy.h\"\n\n#include <math.h>\n\n", header_line(source));
    let _ = writeln!(o, "#define LAYERS {layers}\n#define MAX_WIDTH {max_w}\n");
    let _ = writeln!(
        o,
        "static const int WIDTHS[LAYERS + 1] = {{{}}};",
        join(widths.iter().map(|w| w.to_string()).collect())
    );
    let act = |a: Activation| match a {
        Activation::Relu => "1",
        Activation::Tanh => "2",
        Activation::Identity => "0",
    };
    let _ = writeln!(
        o,
        "/* 0 identity, 1 relu, 2 tanh */\nstatic const int ACTIVATIONS[LAYERS] = {{{}}};",
        join(n.layers.iter().map(|l| act(l.activation).to_string()).collect())
    );
    let weights: Vec<String> = n.layers.iter().flat_map(|l| l.w.iter().flatten().map(|x| f32_c(*x))).collect();
    let biases: Vec<String> = n.layers.iter().flat_map(|l| l.b.iter().map(|x| f32_c(*x))).collect();
    let _ = writeln!(o, "static const float WEIGHTS[{}] = {{{}}};", weights.len(), join(weights));
    let _ = writeln!(o, "static const float BIASES[{}] = {{{}}};", biases.len(), join(biases));
    let _ = writeln!(
        o,
        "static const float OBS_SCALE[{}] = {{{}}};",
        n.obs_scale.len(),
        join(n.obs_scale.iter().map(|x| f32_c(*x)).collect())
    );
    let _ = writeln!(
        o,
        "static const float MEAN_SCALE = {};\nstatic const float STD_SCALE = {};\nstatic const float STD_FLOOR = {};\n",
        f32_c(n.mean_scale),
        f32_c(n.std_scale),
        f32_c(n.std_floor)
    );
    let features = match n.inputs {
        InputLayout::State => "    a[0] = s[0];\n    a[1] = s[1];\n    a[2] = s[2];\n    a[3] = s[3];\n",
        InputLayout::SinCos => {
            "    a[0] = s[0];\n    a[1] = sinf(s[1]);\n    a[2] = cosf(s[1]);\n    a[3] = s[2];\n    a[4] = s[3];\n"
        }
    };
    o += "static void raw_outputs(const float s[4], float out[2])\n{\n\
          \x20   float a[MAX_WIDTH], b[MAX_WIDTH];\n    int l, i, j, wi = 0, bi = 0;\n";
    o += features;
    o += "    for (i = 0; i < WIDTHS[0]; i++) {\n        a[i] *= OBS_SCALE[i];\n    }\n\
          \x20   for (l = 0; l < LAYERS; l++) {\n\
          \x20       int n_in = WIDTHS[l], n_out = WIDTHS[l + 1];\n\
          \x20       for (j = 0; j < n_out; j++) {\n\
          \x20           float acc = BIASES[bi + j];\n\
          \x20           for (i = 0; i < n_in; i++) {\n                acc += WEIGHTS[wi + j * n_in + i] * a[i];\n            }\n\
          \x20           if (ACTIVATIONS[l] == 1) {\n                acc = acc > 0.0f ? acc : 0.0f;\n\
          \x20           } else if (ACTIVATIONS[l] == 2) {\n                acc = tanhf(acc);\n            }\n\
          \x20           b[j] = acc;\n        }\n\
          \x20       for (j = 0; j < n_out; j++) {\n            a[j] = b[j];\n        }\n\
          \x20       wi += n_in * n_out;\n        bi += n_out;\n    }\n\
          \x20   out[0] = a[0];\n    out[1] = a[1];\n}\n\n";
    o += super::c::PUBLIC_FUNCTIONS;
    vec![
        ExportFile { name: "sip_policy.h", bytes: header.into_bytes() },
        ExportFile { name: "sip_policy.c", bytes: o.into_bytes() },
    ]
}

fn rust_file(n: &Network, source: &str) -> ExportFile {
    let lit = |v: f64| format!("{:?}", v as f32);
    let list = |v: Vec<String>| v.join(", ");
    let widths = n.widths();
    let mut o = String::new();
    let _ = writeln!(o, "// {}", header_line(source));
    let _ = writeln!(
        o,
        "// The f32 weights of a {} network (version 2) for the no_std",
        list(widths.iter().map(|w| w.to_string()).collect()).replace(", ", "-")
    );
    let _ = writeln!(o, "// `sip_policy::net::NetRef`; `include!` this file in a crate that depends on sip-policy.");
    let _ = writeln!(
        o,
        "// `POLICY.mean_action(state)` is the deployed action, bit-identical to loading the weight file.\n"
    );
    let _ = writeln!(
        o,
        "/// Layer widths, inputs first.\npub static WIDTHS: [usize; {}] = [{}];",
        widths.len(),
        list(widths.iter().map(|w| w.to_string()).collect())
    );
    let acts: Vec<String> = n
        .layers
        .iter()
        .map(|l| {
            format!(
                "sip_policy::net::Activation::{}",
                match l.activation {
                    Activation::Relu => "Relu",
                    Activation::Tanh => "Tanh",
                    Activation::Identity => "Identity",
                }
            )
        })
        .collect();
    let _ = writeln!(
        o,
        "/// Activations, one per layer.\npub static ACTIVATIONS: [sip_policy::net::Activation; {}] = [{}];",
        acts.len(),
        list(acts)
    );
    let w: Vec<String> = n.layers.iter().flat_map(|l| l.w.iter().flatten().map(|x| lit(*x))).collect();
    let b: Vec<String> = n.layers.iter().flat_map(|l| l.b.iter().map(|x| lit(*x))).collect();
    let _ = writeln!(
        o,
        "/// Weights, layer after layer, row-major.\npub static WEIGHTS: [f32; {}] = [{}];",
        w.len(),
        list(w)
    );
    let _ = writeln!(o, "/// Biases, layer after layer.\npub static BIASES: [f32; {}] = [{}];", b.len(), list(b));
    let _ = writeln!(
        o,
        "/// Feature scales.\npub static OBS_SCALE: [f32; {}] = [{}];",
        n.obs_scale.len(),
        list(n.obs_scale.iter().map(|x| lit(*x)).collect())
    );
    let layout = match n.inputs {
        InputLayout::State => "State",
        InputLayout::SinCos => "SinCos",
    };
    let _ = writeln!(
        o,
        "/// The policy (check it once with `POLICY.check()`).\npub static POLICY: sip_policy::net::NetRef<'static> = sip_policy::net::NetRef {{\n    \
         inputs: sip_policy::net::InputLayout::{layout},\n    widths: &WIDTHS,\n    activations: &ACTIVATIONS,\n    \
         weights: &WEIGHTS,\n    biases: &BIASES,\n    obs_scale: &OBS_SCALE,\n    mean_scale: {},\n    std_scale: {},\n    std_floor: {},\n}};",
        lit(n.mean_scale),
        lit(n.std_scale),
        lit(n.std_floor)
    );
    ExportFile { name: "sip_policy_weights.rs", bytes: o.into_bytes() }
}

fn m_row(v: &[f64]) -> String {
    super::matlab::m_row(v.iter().copied())
}

fn matlab_files(n: &Network, source: &str) -> Vec<ExportFile> {
    let mut o = String::new();
    let _ = writeln!(o, "function [mu, sigma] = sip_policy(s)");
    let _ =
        writeln!(o, "%SIP_POLICY Gaussian policy for the Quanser IP02 single inverted pendulum (a deeper network).");
    let _ = writeln!(o, "%   [MEAN, STD] = SIP_POLICY(S) for S = [x; alpha; x_dot; alpha_dot] (m, rad, m/s, rad/s)");
    let _ = writeln!(
        o,
        "%   returns the mean and standard deviation of the motor voltage (V); inputs `{}`.",
        n.inputs.name()
    );
    let _ = writeln!(
        o,
        "%   Layers: {}. {}",
        n.layers.iter().map(|l| l.activation.name()).collect::<Vec<_>>().join(", "),
        header_line(source)
    );
    let _ = writeln!(o, "s = s(:);");
    match n.inputs {
        InputLayout::State => {
            let _ = writeln!(o, "h = s;");
        }
        InputLayout::SinCos => {
            let _ = writeln!(o, "h = [s(1); sin(s(2)); cos(s(2)); s(3); s(4)];");
        }
    }
    let _ = writeln!(o, "h = h .* [{}].';", m_row(&n.obs_scale));
    for (l, layer) in n.layers.iter().enumerate() {
        let _ = writeln!(o, "W{} = [ ...", l + 1);
        for r in &layer.w {
            let _ = writeln!(o, "  {};", m_row(r));
        }
        let _ = writeln!(o, "];\nb{} = [{}].';", l + 1, m_row(&layer.b));
        let z = format!("W{} * h + b{}", l + 1, l + 1);
        let _ = match layer.activation {
            Activation::Relu => writeln!(o, "h = max({z}, 0);"),
            Activation::Tanh => writeln!(o, "h = tanh({z});"),
            Activation::Identity => writeln!(o, "h = {z};"),
        };
    }
    let _ = writeln!(o, "mu = {:?} * h(1);", n.mean_scale);
    let _ = writeln!(o, "sigma = {:?} * (max(h(2), 0) + log1p(exp(-abs(h(2))))) + {:?};", n.std_scale, n.std_floor);
    let _ = writeln!(o, "end");
    let action = "function u = sip_policy_action(s)\n\
                  %SIP_POLICY_ACTION Deterministic action (V) of the exported policy: the mean of SIP_POLICY.\n\
                  [u, ~] = sip_policy(s);\nend\n"
        .to_string();
    let mut vars: Vec<(String, usize, usize, Vec<f64>)> = Vec::new();
    for (l, layer) in n.layers.iter().enumerate() {
        let (rows, cols) = (layer.w.len(), layer.w.first().map_or(0, |r| r.len()));
        let col_major: Vec<f64> = (0..cols).flat_map(|c| layer.w.iter().map(move |r| r[c])).collect();
        vars.push((format!("W{}", l + 1), rows, cols, col_major));
        vars.push((format!("b{}", l + 1), layer.b.len(), 1, layer.b.clone()));
    }
    vars.push(("obs_scale".into(), 1, n.obs_scale.len(), n.obs_scale.clone()));
    vars.push(("mean_scale".into(), 1, 1, vec![n.mean_scale]));
    vars.push(("std_scale".into(), 1, 1, vec![n.std_scale]));
    vars.push(("std_floor".into(), 1, 1, vec![n.std_floor]));
    vars.push(("layers".into(), 1, 1, vec![n.layers.len() as f64]));
    let refs: Vec<(&str, usize, usize, &[f64])> =
        vars.iter().map(|(a, r, c, d)| (a.as_str(), *r, *c, d.as_slice())).collect();
    vec![
        ExportFile { name: "sip_policy.m", bytes: o.into_bytes() },
        ExportFile { name: "sip_policy_action.m", bytes: action.into_bytes() },
        ExportFile { name: "sip_policy.mat", bytes: super::matlab::mat5_vars(&refs) },
    ]
}

fn csv_files(n: &Network) -> Result<Vec<ExportFile>, Error> {
    use super::csv::csv_matrix as matrix;
    // File names must be 'static: at most MAX_LAYERS layers.
    const W: [&str; 8] = ["W1.csv", "W2.csv", "W3.csv", "W4.csv", "W5.csv", "W6.csv", "W7.csv", "W8.csv"];
    const B: [&str; 8] = ["b1.csv", "b2.csv", "b3.csv", "b4.csv", "b5.csv", "b6.csv", "b7.csv", "b8.csv"];
    let mut out = Vec::new();
    let mut table = ::csv::Writer::from_writer(Vec::new());
    table.write_record(["layer", "inputs", "outputs", "activation"])?;
    for (l, layer) in n.layers.iter().enumerate() {
        let name_w = W.get(l).ok_or_else(|| Error::config("layers", "more than 8 layers"))?;
        out.push(ExportFile { name: name_w, bytes: matrix(layer.w.iter().cloned())? });
        out.push(ExportFile { name: B[l], bytes: matrix(layer.b.iter().map(|v| vec![*v]))? });
        let cols = layer.w.first().map_or(0, |r| r.len());
        table.write_record([
            (l + 1).to_string(),
            cols.to_string(),
            layer.b.len().to_string(),
            layer.activation.name().into(),
        ])?;
    }
    let mut scaling = ::csv::Writer::from_writer(Vec::new());
    scaling.write_record(["name", "value"])?;
    scaling.write_record(["inputs".to_string(), n.inputs.name().to_string()])?;
    for (i, v) in n.obs_scale.iter().enumerate() {
        scaling.write_record([format!("obs_scale_{i}"), format!("{v:?}")])?;
    }
    for (k, v) in [("mean_scale", n.mean_scale), ("std_scale", n.std_scale), ("std_floor", n.std_floor)] {
        scaling.write_record([k.to_string(), format!("{v:?}")])?;
    }
    let done = |w: ::csv::Writer<Vec<u8>>| w.into_inner().map_err(|e| Error::Csv(e.into_error().into()));
    out.push(ExportFile { name: "layers.csv", bytes: done(table)? });
    out.push(ExportFile { name: "scaling.csv", bytes: done(scaling)? });
    Ok(out)
}

fn onnx_file(n: &Network, source: &str) -> ExportFile {
    use super::onnx::{head_initializers, head_nodes, model_bytes, node, tensor_f32, tensor_i64, trans_b};
    let mut init = head_initializers(&n.obs_scale, n.mean_scale, n.std_scale, n.std_floor);
    init.push(tensor_i64("four", &[4]));
    let mut nodes = Vec::new();
    match n.inputs {
        InputLayout::State => nodes.push(node("Mul", &["obs", "obs_scale"], "h0", vec![])),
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
    let doc = format!(
        "Gaussian policy for the Quanser IP02 single inverted pendulum ({widths} MLP, inputs `{}` from obs [N, 4] = x, \
         alpha, x_dot, alpha_dot). Outputs mean and std [N, 1], V. {}",
        n.inputs.name(),
        header_line(source)
    );
    ExportFile { name: "sip_policy.onnx", bytes: model_bytes(nodes, init, doc, 2, ("widths", widths)) }
}

/// Export the version-2 network `n` in `format`.
pub(super) fn export(n: &Network, format: Format, source: &str) -> Result<Vec<ExportFile>, Error> {
    n.to_f32().as_ref().check().map_err(|e| Error::config("layers", e.to_string()))?;
    Ok(match format {
        Format::Matlab => matlab_files(n, source),
        Format::C => c_files(n, source),
        Format::Rust => vec![rust_file(n, source)],
        Format::Onnx => vec![onnx_file(n, source)],
        Format::Csv => csv_files(n)?,
    })
}
