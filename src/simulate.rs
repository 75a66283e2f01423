//! `sip simulate`: scripted open-loop rollouts as CSV.

use crate::cli::SimulateArgs;
use crate::{CmdResult, Failure, parse_floats, usage};
use sip_dynamics::rollout::simulate;
use sip_dynamics::{EnvConfig, Integrator, State};
use std::io::{Read, Write};

/// The validated form of [`SimulateArgs`], with the voltages already read.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulateConfig {
    /// Initial state.
    pub initial: State,
    /// Voltages, one per step.
    pub volts: Vec<f64>,
    /// Scheme.
    pub integrator: Integrator,
    /// Step, s.
    pub dt: f64,
    /// Stop at the terminating step.
    pub terminate: bool,
}

/// Parse voltages, one per line; the error names the 1-based line number.
pub fn parse_voltages(text: &str, limit: Option<u64>) -> CmdResult<Vec<f64>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if limit.is_some_and(|n| out.len() as u64 >= n) {
            break;
        }
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let v: f64 = t.parse().map_err(|_| usage(format!("voltages: line {}: `{t}` is not a number", i + 1)))?;
        if !v.is_finite() {
            return Err(usage(format!("voltages: line {}: `{t}` is not finite", i + 1)));
        }
        out.push(v);
    }
    Ok(out)
}

impl SimulateConfig {
    /// Validate the arguments and read the voltages (`stdin` for `-`).
    pub fn from_args(args: &SimulateArgs, stdin: &mut dyn Read) -> CmdResult<Self> {
        let initial = State::from_array(parse_floats::<4>("--initial", &args.initial)?);
        let integrator = Integrator::from_name(&args.integrator)
            .ok_or_else(|| usage(format!("--integrator: unknown scheme `{}`", args.integrator)))?;
        if !(args.dt.is_finite() && args.dt > 0.0) {
            return Err(usage(format!("--dt: must be a positive number of seconds, got {}", args.dt)));
        }
        let volts = match (&args.voltages, args.steps) {
            (None, None) => return Err(usage("give --voltages FILE|- or --steps N")),
            (None, Some(n)) => {
                if n > 100_000_000 {
                    return Err(usage("--steps: at most 100000000"));
                }
                vec![0.0; n as usize]
            }
            (Some(path), limit) => {
                let mut text = String::new();
                if path == "-" {
                    stdin.read_to_string(&mut text).map_err(|e| usage(format!("voltages: reading stdin: {e}")))?;
                } else {
                    text = std::fs::read_to_string(path).map_err(|e| usage(format!("voltages: {path}: {e}")))?;
                }
                parse_voltages(&text, limit)?
            }
        };
        Ok(Self { initial, volts, integrator, dt: args.dt, terminate: !args.no_termination })
    }
}

/// Run `sip simulate`: everything is computed before anything is printed.
pub fn run(args: SimulateArgs, out: &mut dyn Write) -> CmdResult {
    let cfg = SimulateConfig::from_args(&args, &mut std::io::stdin().lock())?;
    let text = render(&cfg)?;
    out.write_all(text.as_bytes()).map_err(|e| Failure::Runtime(e.into()))?;
    Ok(())
}

/// The CSV text of a rollout.
pub fn render(cfg: &SimulateConfig) -> CmdResult<String> {
    let rows = simulate(&EnvConfig::default(), cfg.integrator, cfg.dt, cfg.initial, &cfg.volts, cfg.terminate)
        .map_err(|(i, e)| match i {
            Some(i) => usage(format!("voltage {}: {e}", i + 1)),
            None => usage(e),
        })?;
    let mut s = String::with_capacity(64 * rows.len() + 64);
    s.push_str("step,t,x,alpha,x_dot,alpha_dot,voltage\n");
    use std::fmt::Write as _;
    for r in rows {
        // `{:?}` is Rust's shortest round-trip representation of an f64.
        let _ = writeln!(
            s,
            "{},{:?},{:?},{:?},{:?},{:?},{:?}",
            r.step, r.t, r.state.x, r.state.alpha, r.state.x_dot, r.state.alpha_dot, r.voltage
        );
    }
    Ok(s)
}
