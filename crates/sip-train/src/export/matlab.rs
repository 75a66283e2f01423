//! MATLAB/Octave: `sip_policy.m` (`[mean, std] = sip_policy(s)`, weights embedded, double
//! precision), `sip_policy_action.m` (the mean) and a MATLAB level-5 `.mat` file.

use super::header_line;
use sip_policy::file::Weights;
use std::fmt::Write as _;

pub(super) fn m_row(v: impl IntoIterator<Item = f64>) -> String {
    v.into_iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(" ")
}

pub(super) fn function(w: &Weights, source: &str) -> String {
    let h = w.hidden();
    let s = w.scaling;
    let mut o = String::new();
    let _ = writeln!(o, "function [mu, sigma] = sip_policy(s)");
    let _ = writeln!(o, "%SIP_POLICY Gaussian policy for the Quanser IP02 single inverted pendulum.");
    let _ = writeln!(o, "%   [MEAN, STD] = SIP_POLICY(S) for the state S = [x; alpha; x_dot; alpha_dot]");
    let _ = writeln!(o, "%   (m, rad, m/s, rad/s; alpha from upright, counter-clockwise positive) returns the");
    let _ = writeln!(o, "%   mean and standard deviation of the motor voltage (V). The deterministic action is");
    let _ = writeln!(o, "%   the mean (SIP_POLICY_ACTION); clip it to +-10 V in the model.");
    let _ = writeln!(o, "%   Network: 4-{h}-2 MLP, ReLU; mean = mean_scale*z(1),");
    let _ = writeln!(o, "%   std = std_scale*softplus(z(2)) + std_floor. Works in a Simulink MATLAB Function block.");
    let _ = writeln!(o, "%   {}", header_line(source));
    let _ = writeln!(o, "W1 = [ ...  % {h} x 4");
    for r in &w.w1 {
        let _ = writeln!(o, "  {};", m_row(r.iter().copied()));
    }
    let _ = writeln!(o, "];");
    let _ = writeln!(o, "b1 = [{}].';  % {h} x 1", m_row(w.b1.iter().copied()));
    let _ = writeln!(o, "W2 = [ ...  % 2 x {h}");
    for r in &w.w2 {
        let _ = writeln!(o, "  {};", m_row(r.iter().copied()));
    }
    let _ = writeln!(o, "];");
    let _ = writeln!(o, "b2 = [{}].';", m_row(w.b2));
    let _ = writeln!(o, "obs_scale = [{}].';", m_row(s.obs_scale));
    let _ = writeln!(o, "x = s(:) .* obs_scale;");
    let _ = writeln!(o, "h = max(W1 * x + b1, 0);");
    let _ = writeln!(o, "z = W2 * h + b2;");
    let _ = writeln!(o, "mu = {:?} * z(1);", s.mean_scale);
    let _ = writeln!(o, "sigma = {:?} * (max(z(2), 0) + log1p(exp(-abs(z(2))))) + {:?};", s.std_scale, s.std_floor);
    let _ = writeln!(o, "end");
    o
}

pub(super) fn action(w: &Weights) -> String {
    format!(
        "function u = sip_policy_action(s)\n\
         %SIP_POLICY_ACTION Deterministic action (V) of the exported policy: the mean of SIP_POLICY.\n\
         %   U = SIP_POLICY_ACTION(S), S = [x; alpha; x_dot; alpha_dot]. Not clipped (saturate at +-10 V).\n\
         %   Hidden units: {}.\n\
         [u, ~] = sip_policy(s);\n\
         end\n",
        w.hidden()
    )
}

/// A MATLAB level-5 MAT-file (the documented format of MathWorks' "MAT-File Format", 2019):
/// a 128-byte header (text, subsystem offset, version 0x0100, endian indicator "IM" for
/// little-endian), then one uncompressed `miMATRIX` element per variable: array flags
/// (`mxDOUBLE_CLASS`), dimensions (`miINT32`), name (`miINT8`), real part (`miDOUBLE`,
/// column-major), each sub-element padded to 8 bytes.
pub fn mat5(w: &Weights) -> Vec<u8> {
    let h = w.hidden();
    let s = w.scaling;
    // Column-major data of each variable.
    let w1: Vec<f64> = (0..4).flat_map(|c| w.w1.iter().map(move |r| r[c])).collect();
    let w2: Vec<f64> = (0..h).flat_map(|c| [w.w2[0][c], w.w2[1][c]]).collect();
    let vars: [(&str, usize, usize, &[f64]); 9] = [
        ("W1", h, 4, &w1),
        ("b1", h, 1, &w.b1),
        ("W2", 2, h, &w2),
        ("b2", 2, 1, &w.b2),
        ("obs_scale", 1, 4, &s.obs_scale),
        ("mean_scale", 1, 1, &[s.mean_scale]),
        ("std_scale", 1, 1, &[s.std_scale]),
        ("std_floor", 1, 1, &[s.std_floor]),
        ("hidden", 1, 1, &[h as f64]),
    ];
    mat5_vars(&vars)
}

/// A MATLAB level-5 MAT-file of the named double matrices `(name, rows, cols, column-major data)`.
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
    while v.len() % 8 != 0 {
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
