//! The layout of a log of the state at each sample, shared by the device end (`sip rig --log`:
//! the simulation's true state) and the host (`sip monitor --log`: its estimate of a standalone
//! device): `t_s`, `seq`, the state's entries ([`Pendulum::state_names`]), `volts`, the encoder
//! counts (`joint_counts` for the double pendulum) and `status`.

use crate::plant::Sample;
use sip_dynamics::Pendulum;
use std::string::{String, ToString};
use std::vec::Vec;

/// The header of a state log of `pendulum`, in the order of [`state_record`].
pub fn state_header(pendulum: Pendulum) -> Vec<&'static str> {
    let mut h = std::vec!["t_s", "seq"];
    h.extend(pendulum.state_names());
    h.extend(["volts", "cart_counts", "pendulum_counts"]);
    if pendulum == Pendulum::Double {
        h.push("joint_counts");
    }
    h.push("status");
    h
}

/// One row of a state log: device time `t_s` (s), the state (4 or 6 entries), the voltage and
/// the sample's counts and flags (numbers as Rust's `Display` writes them: exact round trip).
pub fn state_record(t_s: f64, state: &[f64], volts: &dyn core::fmt::Display, sample: &Sample) -> Vec<String> {
    let mut r = std::vec![std::format!("{t_s:.6}"), sample.seq.to_string()];
    r.extend(state.iter().map(f64::to_string));
    r.extend([volts.to_string(), sample.cart_counts.to_string(), sample.pendulum_counts.to_string()]);
    if state.len() == 6 {
        r.push(sample.joint_counts.unwrap_or(0).to_string());
    }
    r.push(sample.status.to_string());
    r
}
