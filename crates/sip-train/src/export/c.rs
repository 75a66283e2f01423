//! C99: `sip_policy.h` and `sip_policy.c`, `static const float` weights, no allocation, nothing
//! beyond `math.h`.

use super::header_line;
use sip_policy::file::Weights;
use std::fmt::Write as _;

pub(super) fn f32_lit(v: f64) -> String {
    let x = v as f32;
    let s = format!("{x:?}");
    // `{:?}` always gives a decimal point or an exponent, both valid C float literals.
    format!("{s}f")
}

pub(super) fn header(w: &Weights, source: &str) -> String {
    let h = w.hidden();
    header_text(source, &format!("4-{h}-2 MLP, ReLU"), "expf, log1pf", &format!("#define SIP_POLICY_HIDDEN {h}\n\n"))
}

/// `sip_policy.h` for a network described by `what` that calls the `math.h` functions `math`,
/// with `defines` before the declarations.
pub(super) fn header_text(source: &str, what: &str, math: &str, defines: &str) -> String {
    format!(
        "/* {} */\n\
         /* Gaussian policy for the Quanser IP02 single inverted pendulum: {what}.\n\
          * Observation s = {{x (m), alpha (rad), x_dot (m/s), alpha_dot (rad/s)}}; outputs in volts.\n\
          * C99, no allocation, no libc beyond math.h ({math}). */\n\
         #ifndef SIP_POLICY_H\n#define SIP_POLICY_H\n\n\
         {defines}\
         #ifdef __cplusplus\nextern \"C\" {{\n#endif\n\n\
         /* The deterministic action: the mean of the Gaussian, V (not clipped: saturate at +-10 V). */\n\
         float sip_policy_mean_action(const float s[4]);\n\n\
         /* Mean and standard deviation of the Gaussian, V. */\n\
         void sip_policy_distribution(const float s[4], float *mean, float *std_dev);\n\n\
         #ifdef __cplusplus\n}}\n#endif\n\n#endif /* SIP_POLICY_H */\n",
        header_line(source)
    )
}

/// The public functions over `raw_outputs(s, out)` and the scales: softplus, the mean action
/// and the distribution.
pub(super) const PUBLIC_FUNCTIONS: &str = "static float softplus(float z)\n{\n\
    \x20   /* max(z, 0) + log1p(exp(-|z|)): no overflow for large |z|. */\n\
    \x20   return (z > 0.0f ? z : 0.0f) + log1pf(expf(-fabsf(z)));\n}\n\n\
    float sip_policy_mean_action(const float s[4])\n{\n    float out[2];\n    raw_outputs(s, out);\n\
    \x20   return MEAN_SCALE * out[0];\n}\n\n\
    void sip_policy_distribution(const float s[4], float *mean, float *std_dev)\n{\n    float out[2];\n\
    \x20   raw_outputs(s, out);\n    *mean = MEAN_SCALE * out[0];\n\
    \x20   *std_dev = STD_SCALE * softplus(out[1]) + STD_FLOOR;\n}\n";

pub(super) fn source(w: &Weights, source: &str) -> String {
    let h = w.hidden();
    let s = w.scaling;
    let row = |v: &[f64]| v.iter().map(|x| f32_lit(*x)).collect::<Vec<_>>().join(", ");
    let mut o = format!("/* {} */\n#include \"sip_policy.h\"\n\n#include <math.h>\n\n", header_line(source));
    let _ = writeln!(o, "static const float W1[{h}][4] = {{");
    for r in &w.w1 {
        let _ = writeln!(o, "    {{{}}},", row(r));
    }
    let _ = writeln!(o, "}};\nstatic const float B1[{h}] = {{{}}};", row(&w.b1));
    let _ = writeln!(o, "static const float W2[2][{h}] = {{");
    for r in &w.w2 {
        let _ = writeln!(o, "    {{{}}},", row(r));
    }
    let _ = writeln!(o, "}};\nstatic const float B2[2] = {{{}}};", row(&w.b2));
    let _ = writeln!(o, "static const float OBS_SCALE[4] = {{{}}};", row(&s.obs_scale));
    let _ = writeln!(
        o,
        "static const float MEAN_SCALE = {};\nstatic const float STD_SCALE = {};\nstatic const float STD_FLOOR = {};\n",
        f32_lit(s.mean_scale),
        f32_lit(s.std_scale),
        f32_lit(s.std_floor)
    );
    o += "static void raw_outputs(const float s[4], float out[2])\n{\n\
          \x20   float x[4];\n    int i, j;\n\
          \x20   for (i = 0; i < 4; i++) {\n        x[i] = s[i] * OBS_SCALE[i];\n    }\n\
          \x20   out[0] = B2[0];\n    out[1] = B2[1];\n\
          \x20   for (j = 0; j < SIP_POLICY_HIDDEN; j++) {\n\
          \x20       float a = B1[j] + W1[j][0] * x[0] + W1[j][1] * x[1] + W1[j][2] * x[2] + W1[j][3] * x[3];\n\
          \x20       if (a < 0.0f) {\n            a = 0.0f;\n        }\n\
          \x20       out[0] += W2[0][j] * a;\n        out[1] += W2[1][j] * a;\n    }\n}\n\n";
    o += PUBLIC_FUNCTIONS;
    o
}
