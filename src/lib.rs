//! The `sip` command-line tool: argument parsing (clap) and the conversion of flags into the
//! validated configurations that the library crates consume. Libraries never see clap.

pub mod cli;
pub mod control;
pub mod export;
pub mod hil;
pub mod policy;
pub mod simulate;
pub mod train;

use std::fmt;

/// A command's failure, carrying the process exit status.
#[derive(Debug)]
pub enum Failure {
    /// Bad input: flags, files, numbers (exit status 2).
    Usage(anyhow::Error),
    /// The command ran and failed (exit status 1).
    Runtime(anyhow::Error),
    /// Stopped by Ctrl-C after writing what it had (exit status 130).
    Interrupted,
}

impl Failure {
    /// The exit status for this failure.
    pub fn exit_code(&self) -> i32 {
        match self {
            Failure::Usage(_) => 2,
            Failure::Runtime(_) => 1,
            Failure::Interrupted => 130,
        }
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Failure::Usage(e) | Failure::Runtime(e) => write!(f, "{e:#}"),
            Failure::Interrupted => f.write_str("interrupted"),
        }
    }
}

/// Shorthand for a usage error with a message.
pub fn usage(msg: impl fmt::Display) -> Failure {
    Failure::Usage(anyhow::anyhow!("{msg}"))
}

/// Result of a command.
pub type CmdResult<T = ()> = Result<T, Failure>;

/// Parse a comma-separated list of exactly `N` finite numbers for flag `flag`.
pub fn parse_floats<const N: usize>(flag: &str, s: &str) -> CmdResult<[f64; N]> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(usage(format!("{flag}: expected {N} comma-separated numbers, got {} in `{s}`", parts.len())));
    }
    let mut out = [0.0; N];
    for (i, p) in parts.iter().enumerate() {
        let v: f64 = p.parse().map_err(|_| usage(format!("{flag}: `{p}` is not a number")))?;
        if !v.is_finite() {
            return Err(usage(format!("{flag}: `{p}` is not finite")));
        }
        out[i] = v;
    }
    Ok(out)
}

/// Run the parsed command line, writing results to `out`.
pub fn run(cli: cli::Cli, out: &mut dyn std::io::Write) -> CmdResult {
    match cli.command {
        cli::Command::Simulate(args) => simulate::run(args, out),
        cli::Command::Policy(args) => policy::run(args, out),
        cli::Command::Train(args) => train::run(args, out),
        cli::Command::Sweep(args) => train::sweep(args, out),
        cli::Command::Lqr(args) => control::lqr(args, out),
        cli::Command::Eval(args) => control::eval(args, out),
        cli::Command::Export(args) => export::run(args, out),
        cli::Command::Deploy(args) => hil::deploy(args, out),
        cli::Command::Rig(args) => hil::rig(args, out),
    }
}
