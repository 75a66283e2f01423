//! C99: `sip_policy.h` and `sip_policy.c`: flat `static const float` arrays of every layer, one
//! loop over the layers (the input layout's features computed from the state), no allocation,
//! nothing beyond `math.h`. The sums run in the order of the Rust inference (`sip_policy::net`):
//! compiled as ISO C (`-std=c99`, no contraction into fused multiply-adds) the outputs are the
//! Rust inference's bits.

use super::ExportFile;
use super::header_line;
use sip_policy::file::Network;
use sip_policy::net::{Activation, InputLayout};
use std::fmt::Write as _;

pub(super) fn f32_lit(v: f64) -> String {
    let x = v as f32;
    let s = format!("{x:?}");
    // `{:?}` always gives a decimal point or an exponent, both valid C float literals.
    format!("{s}f")
}

/// The observation a layout's policy reads, as the C header documents it, and its length.
fn observation(inputs: InputLayout) -> (&'static str, usize) {
    match inputs {
        InputLayout::State | InputLayout::SinCos => {
            ("the Quanser IP02 single inverted pendulum: {x (m), alpha (rad), x_dot (m/s), alpha_dot (rad/s)}", 4)
        }
        InputLayout::DipState | InputLayout::DipSinCos => (
            "the double inverted pendulum on the Quanser IP02: {x (m), alpha1 (rad), alpha2 (rad), x_dot (m/s), \
             alpha1_dot (rad/s), alpha2_dot (rad/s)}",
            6,
        ),
    }
}

/// `sip_policy.h` for a network described by `what` on `inputs` that calls the `math.h`
/// functions `math`, with `defines` before the declarations.
pub(super) fn header_text(source: &str, what: &str, inputs: InputLayout, math: &str, defines: &str) -> String {
    let (obs, n) = observation(inputs);
    format!(
        "/* {} */\n\
         /* Gaussian policy for {obs}; outputs in volts: {what}.\n\
          * C99, no allocation, no libc beyond math.h ({math}). */\n\
         #ifndef SIP_POLICY_H\n#define SIP_POLICY_H\n\n\
         {defines}\
         #ifdef __cplusplus\nextern \"C\" {{\n#endif\n\n\
         /* The deterministic action: the mean of the Gaussian, V (not clipped: saturate at +-10 V). */\n\
         float sip_policy_mean_action(const float s[{n}]);\n\n\
         /* Mean and standard deviation of the Gaussian, V. */\n\
         void sip_policy_distribution(const float s[{n}], float *mean, float *std_dev);\n\n\
         #ifdef __cplusplus\n}}\n#endif\n\n#endif /* SIP_POLICY_H */\n",
        header_line(source)
    )
}

/// The public functions over `raw_outputs(s, out)` and the scales, for a state of `n` values:
/// softplus, the mean action and the distribution.
pub(super) fn public_functions(n: usize) -> String {
    format!(
        "static float softplus(float z)\n{{\n\
         \x20   /* max(z, 0) + log1p(exp(-|z|)): no overflow for large |z|. */\n\
         \x20   return (z > 0.0f ? z : 0.0f) + log1pf(expf(-fabsf(z)));\n}}\n\n\
         float sip_policy_mean_action(const float s[{n}])\n{{\n    float out[2];\n    raw_outputs(s, out);\n\
         \x20   return MEAN_SCALE * out[0];\n}}\n\n\
         void sip_policy_distribution(const float s[{n}], float *mean, float *std_dev)\n{{\n    float out[2];\n\
         \x20   raw_outputs(s, out);\n    *mean = MEAN_SCALE * out[0];\n\
         \x20   *std_dev = STD_SCALE * softplus(out[1]) + STD_FLOOR;\n}}\n"
    )
}

/// `sip_policy.h` and `sip_policy.c` of `n`.
pub(super) fn files(n: &Network, source: &str) -> Vec<ExportFile> {
    let widths = n.widths();
    let layers = n.layers.len();
    let join = |v: Vec<String>| v.join(", ");
    let what = format!(
        "{} MLP ({}), inputs `{}`",
        widths.iter().map(|w| w.to_string()).collect::<Vec<_>>().join("-"),
        n.layers.iter().map(|l| l.activation.name()).collect::<Vec<_>>().join(", "),
        n.inputs.name()
    );
    let header = header_text(source, &what, n.inputs, "expf, log1pf, tanhf, sinf, cosf", "");
    let state_len = n.inputs.state_len();
    let max_w = widths.iter().copied().max().unwrap_or(1);
    let mut o = format!("/* {} */\n#include \"sip_policy.h\"\n\n#include <math.h>\n\n", header_line(source));
    let _ = writeln!(o, "#define LAYERS {layers}\n#define MAX_WIDTH {max_w}\n#define LANES 8\n");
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
    let weights: Vec<String> = n.layers.iter().flat_map(|l| l.w.iter().flatten().map(|x| f32_lit(*x))).collect();
    let biases: Vec<String> = n.layers.iter().flat_map(|l| l.b.iter().map(|x| f32_lit(*x))).collect();
    let _ = writeln!(o, "static const float WEIGHTS[{}] = {{{}}};", weights.len(), join(weights));
    let _ = writeln!(o, "static const float BIASES[{}] = {{{}}};", biases.len(), join(biases));
    let _ = writeln!(
        o,
        "static const float OBS_SCALE[{}] = {{{}}};",
        n.obs_scale.len(),
        join(n.obs_scale.iter().map(|x| f32_lit(*x)).collect())
    );
    let _ = writeln!(
        o,
        "static const float MEAN_SCALE = {};\nstatic const float STD_SCALE = {};\nstatic const float STD_FLOOR = {};\n",
        f32_lit(n.head.mean_scale),
        f32_lit(n.head.std_scale),
        f32_lit(n.head.std_floor)
    );
    let features: String = match n.inputs {
        InputLayout::State | InputLayout::DipState => {
            (0..state_len).map(|i| format!("    a[{i}] = s[{i}];\n")).collect()
        }
        InputLayout::SinCos => {
            "    a[0] = s[0];\n    a[1] = sinf(s[1]);\n    a[2] = cosf(s[1]);\n    a[3] = s[2];\n    a[4] = s[3];\n"
                .into()
        }
        InputLayout::DipSinCos => "    a[0] = s[0];\n    a[1] = sinf(s[1]);\n    a[2] = cosf(s[1]);\n    \
                                   a[3] = sinf(s[2]);\n    a[4] = cosf(s[2]);\n    a[5] = s[3];\n    a[6] = s[4];\n    \
                                   a[7] = s[5];\n"
            .into(),
    };
    let _ = write!(
        o,
        "static void raw_outputs(const float s[{state_len}], float out[2])\n{{\n\
         \x20   float a[MAX_WIDTH], b[MAX_WIDTH];\n    int l, i, j, wi = 0, bi = 0;\n"
    );
    o += &features;
    o += "    for (i = 0; i < WIDTHS[0]; i++) {\n        a[i] *= OBS_SCALE[i];\n    }\n\
          \x20   for (l = 0; l < LAYERS; l++) {\n\
          \x20       int n_in = WIDTHS[l], n_out = WIDTHS[l + 1];\n\
          \x20       for (j = 0; j < n_out; j++) {\n\
          \x20           const float *w = &WEIGHTS[wi + j * n_in];\n\
          \x20           float acc = BIASES[bi + j];\n\
          \x20           if (n_in < LANES) {\n\
          \x20               for (i = 0; i < n_in; i++) {\n                    acc += w[i] * a[i];\n                }\n\
          \x20           } else {\n\
          \x20               /* LANES partial sums, a fixed tree, then the bias: the Rust inference's order. */\n\
          \x20               float p[LANES] = {0.0f};\n\
          \x20               for (i = 0; i < n_in; i++) {\n                    p[i % LANES] += w[i] * a[i];\n                }\n\
          \x20               acc += ((p[0] + p[4]) + (p[2] + p[6])) + ((p[1] + p[5]) + (p[3] + p[7]));\n\
          \x20           }\n\
          \x20           if (ACTIVATIONS[l] == 1) {\n                acc = acc > 0.0f ? acc : 0.0f;\n\
          \x20           } else if (ACTIVATIONS[l] == 2) {\n                acc = tanhf(acc);\n            }\n\
          \x20           b[j] = acc;\n        }\n\
          \x20       for (j = 0; j < n_out; j++) {\n            a[j] = b[j];\n        }\n\
          \x20       wi += n_in * n_out;\n        bi += n_out;\n    }\n\
          \x20   out[0] = a[0];\n    out[1] = a[1];\n}\n\n";
    o += &public_functions(state_len);
    vec![
        ExportFile { name: "sip_policy.h", bytes: header.into_bytes() },
        ExportFile { name: "sip_policy.c", bytes: o.into_bytes() },
    ]
}
