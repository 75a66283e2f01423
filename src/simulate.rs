//! `sip simulate`: scripted open-loop rollouts as CSV.
//!
//! Memory stays bounded whatever the input: voltage files are read line by line (a line longer
//! than [`MAX_LINE`] bytes, or more than [`MAX_VOLTAGES`] voltages, is an error) and the rows are
//! written as they are computed. All input is read and checked before the first row is printed,
//! so a bad line prints nothing.

use crate::cli::SimulateArgs;
use crate::{CmdResult, Flag, parse_floats, runtime, usage};
use sip_dynamics::rollout::{End, Row, simulate_with};
use sip_dynamics::{EnvConfig, Integrator, State};
use std::io::{BufRead, BufReader, Read, Write};

/// Longest line of a voltage file, bytes.
pub const MAX_LINE: usize = 4096;
/// Most voltages read from a file or stdin (80 MB as f64).
pub const MAX_VOLTAGES: u64 = 10_000_000;
/// Most steps of 0 V with `--steps` and no voltage file (streamed: no memory is needed).
pub const MAX_STEPS: u64 = 1_000_000_000;
/// Largest magnitude of each component of `--initial` (m, rad, m/s, rad/s).
pub const MAX_INITIAL: f64 = 1e6;

/// Where the voltages come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Voltages {
    /// This many steps of 0 V.
    Zeros(u64),
    /// One per line of the file (already read).
    Listed(Vec<f64>),
}

/// The validated form of [`SimulateArgs`], with the voltages already read.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulateConfig {
    /// Initial state.
    pub initial: State,
    /// Voltages, one per step.
    pub volts: Voltages,
    /// Scheme.
    pub integrator: Integrator,
    /// Step, s.
    pub dt: sip_dynamics::SamplePeriod,
    /// Stop at the terminating step.
    pub terminate: bool,
}

/// Parse voltages, one per line, reading at most `limit` of them; the error names the 1-based
/// line number.
pub fn parse_voltages(input: &mut dyn Read, limit: Option<u64>) -> CmdResult<Vec<f64>> {
    let mut reader = BufReader::new(input);
    let mut out = Vec::new();
    let mut line = Vec::new();
    for number in 1u64.. {
        // With --steps, the first that many; without, every voltage (more than the cap is an
        // error below, never a silent stop).
        if limit.is_some_and(|l| out.len() as u64 >= l) {
            break;
        }
        line.clear();
        let n = (&mut reader)
            .take(MAX_LINE as u64 + 1)
            .read_until(b'\n', &mut line)
            .map_err(|e| usage(format!("voltages: line {number}: {e}")))?;
        if n == 0 {
            break;
        }
        if line.len() > MAX_LINE && !line.ends_with(b"\n") {
            return Err(usage(format!("voltages: line {number} is longer than {MAX_LINE} bytes")));
        }
        let text = std::str::from_utf8(&line).map_err(|_| usage(format!("voltages: line {number} is not text")))?;
        let t = text.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let v: f64 = t.parse().map_err(|_| usage(format!("voltages: line {number}: `{t}` is not a number")))?;
        if !v.is_finite() {
            return Err(usage(format!("voltages: line {number}: `{t}` is not finite")));
        }
        if out.len() as u64 >= MAX_VOLTAGES {
            return Err(usage(format!("voltages: more than {MAX_VOLTAGES} (use --steps to read fewer)")));
        }
        out.push(v);
    }
    Ok(out)
}

impl SimulateConfig {
    /// Validate the arguments and read the voltages (`stdin` for `-`).
    pub fn from_args(args: &SimulateArgs, stdin: &mut dyn Read) -> CmdResult<Self> {
        let initial = State::from_array(parse_floats::<4>("--initial", &args.initial)?);
        if initial.to_array().iter().any(|v| v.abs() > MAX_INITIAL) {
            return Err(usage(format!("--initial: each component must be within +-{MAX_INITIAL:e}")));
        }
        let dt = crate::period("--dt", args.dt)?;
        let volts = match (&args.voltages, args.steps) {
            (None, None) => return Err(usage("give --voltages FILE|- or --steps N")),
            (None, Some(n)) => {
                if n > MAX_STEPS {
                    return Err(usage(format!("--steps: at most {MAX_STEPS}")));
                }
                Voltages::Zeros(n)
            }
            (Some(path), limit) => Voltages::Listed(if path == "-" {
                parse_voltages(stdin, limit)?
            } else {
                sip_train::output::check_input(std::path::Path::new(path)).flag(&format!("voltages: {path}"))?;
                let mut f = std::fs::File::open(path).flag(&format!("voltages: {path}"))?;
                parse_voltages(&mut f, limit)?
            }),
        };
        Ok(Self { initial, volts, integrator: args.integrator, dt, terminate: !args.no_termination })
    }
}

/// Run `sip simulate`.
pub fn run(args: SimulateArgs, out: &mut dyn Write) -> CmdResult {
    let cfg = SimulateConfig::from_args(&args, &mut std::io::stdin().lock())?;
    render(&cfg, out)
}

/// Write the CSV of a rollout to `out`, row by row.
pub fn render(cfg: &SimulateConfig, out: &mut dyn Write) -> CmdResult {
    let mut w = std::io::BufWriter::new(out);
    let mut io_error = None;
    writeln!(w, "step,t,x,alpha,x_dot,alpha_dot,voltage")?;
    let mut row = |r: &Row| {
        if io_error.is_none() {
            // `{:?}` is Rust's shortest round-trip representation of an f64.
            if let Err(e) = writeln!(
                w,
                "{},{:?},{:?},{:?},{:?},{:?},{:?}",
                r.step, r.t, r.state.x, r.state.alpha, r.state.x_dot, r.state.alpha_dot, r.voltage
            ) {
                io_error = Some(e);
            }
        }
    };
    let base = EnvConfig::default();
    let end = match &cfg.volts {
        Voltages::Zeros(n) => {
            simulate_with(&base, cfg.integrator, cfg.dt, cfg.initial, (0..*n).map(|_| 0.0), cfg.terminate, &mut row)
        }
        Voltages::Listed(v) => {
            simulate_with(&base, cfg.integrator, cfg.dt, cfg.initial, v.iter().copied(), cfg.terminate, &mut row)
        }
    }
    .map_err(|(i, e)| match i {
        Some(i) => usage(format!("voltage {}: {e}", i + 1)),
        None => usage(e),
    })?;
    if let Some(e) = io_error {
        return Err(e.into());
    }
    w.flush()?;
    match end {
        End::NonFinite(step) => Err(runtime(format!(
            "the state overflowed to a non-finite value at step {step} (rows up to step {} were written); \
             reduce --dt or the initial state",
            step - 1
        ))),
        End::Complete | End::Terminated => Ok(()),
    }
}
