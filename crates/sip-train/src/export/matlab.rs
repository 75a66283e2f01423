//! MATLAB/Octave: `sip_policy.m` (`[mean, std] = sip_policy(s)`, every layer's `W{l}`, `b{l}`
//! embedded, double precision; works in a Simulink MATLAB Function block),
//! `sip_policy_action.m` (the mean) and a MATLAB level-5 `.mat` file (`W1..WL`, `b1..bL`,
//! `obs_scale`, the scales, `layers`).

use super::ExportFile;
use super::header_line;
use sip_policy::file::Network;
use sip_policy::net::{Activation, InputLayout};
use std::fmt::Write as _;

pub(super) fn m_row(v: impl IntoIterator<Item = f64>) -> String {
    v.into_iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(" ")
}

/// A MATLAB level-5 MAT-file (the documented format of MathWorks' "MAT-File Format", 2019):
/// a 128-byte header (text, subsystem offset, version 0x0100, endian indicator "IM" for
/// little-endian), then one uncompressed `miMATRIX` element per variable: array flags
/// (`mxDOUBLE_CLASS`), dimensions (`miINT32`), name (`miINT8`), real part (`miDOUBLE`,
/// column-major), each sub-element padded to 8 bytes.
///
/// The variables are the named double matrices `(name, rows, cols, column-major data)`.
pub fn mat5_vars(vars: &[(&str, usize, usize, &[f64])]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut text = format!("MATLAB 5.0 MAT-file, Platform: sip {}, Created by: sip export", env!("CARGO_PKG_VERSION"));
    text.truncate(116);
    let mut hdr = text.into_bytes();
    hdr.resize(116, b' ');
    out.extend_from_slice(&hdr);
    out.extend_from_slice(&[0u8; 8]); // subsystem data offset: none
    out.extend_from_slice(&0x0100u16.to_le_bytes());
    out.extend_from_slice(b"IM");
    for (name, rows, cols, data) in vars {
        mat5_matrix(&mut out, name, *rows, *cols, data);
    }
    out
}

fn pad8(v: &mut Vec<u8>) {
    while !v.len().is_multiple_of(8) {
        v.push(0);
    }
}

fn tag(v: &mut Vec<u8>, ty: u32, bytes: usize) {
    v.extend_from_slice(&ty.to_le_bytes());
    v.extend_from_slice(&(bytes as u32).to_le_bytes());
}

fn mat5_matrix(out: &mut Vec<u8>, name: &str, rows: usize, cols: usize, data: &[f64]) {
    const MI_INT8: u32 = 1;
    const MI_INT32: u32 = 5;
    const MI_UINT32: u32 = 6;
    const MI_DOUBLE: u32 = 9;
    const MI_MATRIX: u32 = 14;
    const MX_DOUBLE_CLASS: u32 = 6;
    let mut body = Vec::new();
    tag(&mut body, MI_UINT32, 8);
    body.extend_from_slice(&MX_DOUBLE_CLASS.to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes());
    tag(&mut body, MI_INT32, 8);
    body.extend_from_slice(&(rows as i32).to_le_bytes());
    body.extend_from_slice(&(cols as i32).to_le_bytes());
    tag(&mut body, MI_INT8, name.len());
    body.extend_from_slice(name.as_bytes());
    pad8(&mut body);
    tag(&mut body, MI_DOUBLE, 8 * data.len());
    for v in data {
        body.extend_from_slice(&v.to_le_bytes());
    }
    tag(out, MI_MATRIX, body.len());
    out.extend_from_slice(&body);
}

fn m_row_of(v: &[f64]) -> String {
    m_row(v.iter().copied())
}

/// `sip_policy.m`, `sip_policy_action.m` and `sip_policy.mat` of `n`.
pub(super) fn files(n: &Network, source: &str) -> Vec<ExportFile> {
    let mut o = String::new();
    let _ = writeln!(o, "function [mu, sigma] = sip_policy(s)");
    let _ =
        writeln!(o, "%SIP_POLICY Gaussian policy for the Quanser IP02 single inverted pendulum (a deeper network).");
    let state = match n.inputs {
        InputLayout::State | InputLayout::SinCos => "S = [x; alpha; x_dot; alpha_dot] (m, rad, m/s, rad/s)",
        InputLayout::DipState | InputLayout::DipSinCos => {
            "S = [x; alpha1; alpha2; x_dot; alpha1_dot; alpha2_dot] (m, rad, rad, m/s, rad/s, rad/s; the double pendulum)"
        }
    };
    let _ = writeln!(o, "%   [MEAN, STD] = SIP_POLICY(S) for {state}");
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
        InputLayout::State | InputLayout::DipState => {
            let _ = writeln!(o, "h = s;");
        }
        InputLayout::SinCos => {
            let _ = writeln!(o, "h = [s(1); sin(s(2)); cos(s(2)); s(3); s(4)];");
        }
        InputLayout::DipSinCos => {
            let _ = writeln!(o, "h = [s(1); sin(s(2)); cos(s(2)); sin(s(3)); cos(s(3)); s(4); s(5); s(6)];");
        }
    }
    let _ = writeln!(o, "h = h .* [{}].';", m_row_of(&n.obs_scale));
    for (l, layer) in n.layers.iter().enumerate() {
        let _ = writeln!(o, "W{} = [ ...", l + 1);
        for r in &layer.w {
            let _ = writeln!(o, "  {};", m_row_of(r));
        }
        let _ = writeln!(o, "];\nb{} = [{}].';", l + 1, m_row_of(&layer.b));
        let z = format!("W{} * h + b{}", l + 1, l + 1);
        let _ = match layer.activation {
            Activation::Relu => writeln!(o, "h = max({z}, 0);"),
            Activation::Tanh => writeln!(o, "h = tanh({z});"),
            Activation::Identity => writeln!(o, "h = {z};"),
        };
    }
    let _ = writeln!(o, "mu = {:?} * h(1);", n.head.mean_scale);
    let _ = writeln!(
        o,
        "sigma = {:?} * (max(h(2), 0) + log1p(exp(-abs(h(2))))) + {:?};",
        n.head.std_scale, n.head.std_floor
    );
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
    vars.push(("mean_scale".into(), 1, 1, vec![n.head.mean_scale]));
    vars.push(("std_scale".into(), 1, 1, vec![n.head.std_scale]));
    vars.push(("std_floor".into(), 1, 1, vec![n.head.std_floor]));
    vars.push(("layers".into(), 1, 1, vec![n.layers.len() as f64]));
    let refs: Vec<(&str, usize, usize, &[f64])> =
        vars.iter().map(|(a, r, c, d)| (a.as_str(), *r, *c, d.as_slice())).collect();
    vec![
        ExportFile { name: "sip_policy.m", bytes: o.into_bytes() },
        ExportFile { name: "sip_policy_action.m", bytes: action.into_bytes() },
        ExportFile { name: "sip_policy.mat", bytes: mat5_vars(&refs) },
    ]
}
