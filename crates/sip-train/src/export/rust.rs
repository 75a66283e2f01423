//! Rust: `sip_policy_weights.rs`, `const` arrays and a `static POLICY: sip_policy::Policy<H>`
//! built at compile time, bit-identical to loading the weight file.

use super::header_line;
use sip_policy::file::Weights;
use std::fmt::Write as _;

pub(super) fn module(w: &Weights, source: &str) -> String {
    let h = w.hidden();
    let s = w.scaling;
    let lit = |v: f64| format!("{:?}", v as f32);
    let row = |v: &[f64]| v.iter().map(|x| lit(*x)).collect::<Vec<_>>().join(", ");
    let mut o = String::new();
    let _ = writeln!(o, "// {}", header_line(source));
    let _ = writeln!(o, "// The f32 weights of a 4-{h}-2 Gaussian policy for the no_std `sip_policy::Policy`;");
    let _ = writeln!(o, "// `include!` this file (or make it a module) in a crate that depends on sip-policy.");
    let _ =
        writeln!(o, "// `POLICY.mean_action(obs)` is the deployed action, bit-identical to loading the weight file.\n");
    let _ = writeln!(o, "/// Hidden units.\npub const HIDDEN: usize = {h};");
    let _ = writeln!(o, "/// First-layer weights, HIDDEN x 4.\npub const W1: [[f32; 4]; HIDDEN] = [");
    for r in &w.w1 {
        let _ = writeln!(o, "    [{}],", row(r));
    }
    let _ = writeln!(o, "];\n/// First-layer biases.\npub const B1: [f32; HIDDEN] = [{}];", row(&w.b1));
    let _ = writeln!(o, "/// Output-layer weights, 2 x HIDDEN.\npub const W2: [[f32; HIDDEN]; 2] = [");
    for r in &w.w2 {
        let _ = writeln!(o, "    [{}],", row(r));
    }
    let _ = writeln!(o, "];\n/// Output-layer biases.\npub const B2: [f32; 2] = [{}];", row(&w.b2));
    let _ = writeln!(o, "/// Observation scaling.\npub const OBS_SCALE: [f32; 4] = [{}];", row(&s.obs_scale));
    let _ = writeln!(o, "/// Mean output scale, V.\npub const MEAN_SCALE: f32 = {};", lit(s.mean_scale));
    let _ = writeln!(o, "/// Std output scale, V.\npub const STD_SCALE: f32 = {};", lit(s.std_scale));
    let _ = writeln!(o, "/// Std floor, V.\npub const STD_FLOOR: f32 = {};", lit(s.std_floor));
    let _ = writeln!(
        o,
        "/// The policy, built at compile time.\npub static POLICY: sip_policy::Policy<HIDDEN> =\n    \
         sip_policy::Policy::from_const_parts(W1, B1, W2, B2, OBS_SCALE, MEAN_SCALE, STD_SCALE, STD_FLOOR);"
    );
    o
}
