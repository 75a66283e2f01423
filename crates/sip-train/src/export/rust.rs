//! Rust: `sip_policy_weights.rs`, `static` arrays of every layer and `POLICY:
//! sip_policy::net::NetRef<'static>` for the no_std inference (a firmware `include!`s it),
//! bit-identical to loading the weight file.

use super::{ExportFile, header_line};
use sip_policy::file::Network;
use sip_policy::net::{Activation, InputLayout};
use std::fmt::Write as _;

/// `sip_policy_weights.rs` of `n`.
pub(super) fn file(n: &Network, source: &str) -> ExportFile {
    let lit = |v: f64| format!("{:?}", v as f32);
    let list = |v: Vec<String>| v.join(", ");
    let widths = n.widths();
    let mut o = String::new();
    let _ = writeln!(o, "// {}", header_line(source));
    let _ = writeln!(
        o,
        "// The f32 weights of a {} network for the no_std",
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
        InputLayout::DipState => "DipState",
        InputLayout::DipSinCos => "DipSinCos",
    };
    let _ = writeln!(
        o,
        "/// The policy (check it once with `POLICY.check()`).\npub static POLICY: sip_policy::net::NetRef<'static> = sip_policy::net::NetRef {{\n    \
         inputs: sip_policy::net::InputLayout::{layout},\n    widths: &WIDTHS,\n    activations: &ACTIVATIONS,\n    \
         weights: &WEIGHTS,\n    biases: &BIASES,\n    obs_scale: &OBS_SCALE,\n    mean_scale: {},\n    std_scale: {},\n    std_floor: {},\n}};",
        lit(n.head.mean_scale),
        lit(n.head.std_scale),
        lit(n.head.std_floor)
    );
    ExportFile { name: "sip_policy_weights.rs", bytes: o.into_bytes() }
}
