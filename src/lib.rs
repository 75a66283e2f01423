//! The `sip` command-line tool: argument parsing (clap) and the conversion of flags into the
//! validated configurations that the library crates consume. Libraries never see clap.
//!
//! Errors take one path: every library error converts into a [`Failure`] (so `?` works at the
//! edge), with the exit status decided by what kind of error it is (bad input: 2; a failed run:
//! 1); [`Flag::flag`] prefixes the flag a bad value came from.

pub mod cli;
pub mod control;
pub mod export;
pub mod hil;
pub mod identify;
pub mod policy;
pub mod rt;
pub mod signals;
pub mod simulate;
pub mod term;
pub mod train;

use std::fmt;

/// A command's failure, carrying the process exit status.
#[derive(Debug)]
pub enum Failure {
    /// Bad input: flags, files, numbers, destinations (exit status 2).
    Usage(anyhow::Error),
    /// The command ran and failed (exit status 1).
    Runtime(anyhow::Error),
    /// Stopped by a signal (SIGINT, SIGTERM, SIGHUP) after writing what it had (exit status 130).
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

/// A usage error (exit status 2) with a message.
pub fn usage(msg: impl fmt::Display) -> Failure {
    Failure::Usage(anyhow::anyhow!("{msg}"))
}

/// A runtime error (exit status 1) with a message.
pub fn runtime(msg: impl fmt::Display) -> Failure {
    Failure::Runtime(anyhow::anyhow!("{msg}"))
}

impl From<sip_train::Error> for Failure {
    fn from(e: sip_train::Error) -> Self {
        use sip_train::Error as E;
        match e {
            E::Config { .. } | E::Dynamics(_) | E::Weights(_) | E::Output { .. } => Failure::Usage(e.into()),
            _ => Failure::Runtime(e.into()),
        }
    }
}

impl From<sip_policy::file::FileError> for Failure {
    fn from(e: sip_policy::file::FileError) -> Self {
        Failure::Usage(e.into())
    }
}

impl From<sip_dynamics::Error> for Failure {
    fn from(e: sip_dynamics::Error) -> Self {
        Failure::Usage(e.into())
    }
}

impl From<std::io::Error> for Failure {
    fn from(e: std::io::Error) -> Self {
        Failure::Runtime(e.into())
    }
}

impl From<serde_json::Error> for Failure {
    fn from(e: serde_json::Error) -> Self {
        Failure::Runtime(e.into())
    }
}

/// Name the flag a bad value came from: `--weights: field W1[3][2]: ...` (exit status 2).
pub trait Flag<T> {
    /// A usage error prefixed with `flag`.
    fn flag(self, flag: &str) -> CmdResult<T>;
}

impl<T, E: fmt::Display> Flag<T> for Result<T, E> {
    fn flag(self, flag: &str) -> CmdResult<T> {
        self.map_err(|e| usage(format!("{flag}: {e}")))
    }
}

/// Result of a command.
pub type CmdResult<T = ()> = Result<T, Failure>;

/// The plant of `--plant FILE` (flag `flag`; the paper's without one) with the `--param
/// NAME=VALUE` overrides, validated, and the file's offsets. A double pendulum's file (one with
/// `[upper]`) is refused: [`dip_plant_of`] reads it.
pub fn plant_of(
    flag: &str,
    file: Option<&str>,
    overrides: &[String],
) -> CmdResult<(sip_dynamics::Params, sip_train::plant::Offsets)> {
    let (mut params, offsets) = match plant_file(flag, file)? {
        Some(p) if p.upper.is_some() => {
            return Err(usage(format!(
                "{flag}: {} describes a double pendulum (it has an [upper] table): give --double",
                file.unwrap_or_default()
            )));
        }
        Some(p) => (p.params, p.offsets),
        None => Default::default(),
    };
    for (name, v) in param_overrides(overrides)? {
        if sip_dynamics::dip::UpperLink::NAMES.contains(&name) {
            return Err(usage(format!("--param: `{name}` is the double pendulum's upper link: give --double")));
        }
        params.set(name, v).map_err(|_| {
            usage(format!("--param: unknown parameter `{name}` (those are {})", sip_dynamics::PARAM_NAMES.join(", ")))
        })?;
    }
    params.validate().map_err(|e| usage(format!("--param: {e}")))?;
    Ok((params, offsets))
}

/// The double pendulum of `--plant FILE` (flag `flag`): the file's cart and lower link
/// (`[params]`) and joint and upper link (`[upper]`, the defaults of
/// [`sip_dynamics::dip::UpperLink`] where it has none, as in a single pendulum's file), with the
/// `--param NAME=VALUE` overrides of either (the single pendulum's names and
/// `joint_at`, `joint_mass`, `m2`, `l2`, `b2`, `tc2`), validated, and the file's offsets.
pub fn dip_plant_of(
    flag: &str,
    file: Option<&str>,
    overrides: &[String],
) -> CmdResult<(sip_dynamics::dip::DipParams, sip_train::plant::Offsets)> {
    use sip_dynamics::dip::UpperLink;
    let (mut params, offsets) = match plant_file(flag, file)? {
        Some(p) => (p.double(), p.offsets),
        None => Default::default(),
    };
    for (name, v) in param_overrides(overrides)? {
        if params.set(name, v).is_err() {
            return Err(usage(format!(
                "--param: unknown parameter `{name}` (those are {}, {})",
                sip_dynamics::PARAM_NAMES.join(", "),
                UpperLink::NAMES.join(", ")
            )));
        }
    }
    let what = if overrides.is_empty() { flag.to_string() } else { format!("{flag}/--param") };
    params.validate().map_err(|e| usage(format!("{what} with --double: {e}")))?;
    Ok((params, offsets))
}

fn plant_file(flag: &str, file: Option<&str>) -> CmdResult<Option<sip_train::plant::PlantFile>> {
    file.map(|path| sip_train::plant::PlantFile::load(path).map_err(|e| usage(format!("{flag}: {e}")))).transpose()
}

/// `--param NAME=VALUE` pairs, parsed.
fn param_overrides(overrides: &[String]) -> CmdResult<Vec<(&str, f64)>> {
    overrides
        .iter()
        .map(|kv| {
            let (name, value) =
                kv.split_once('=').ok_or_else(|| usage(format!("--param: expected NAME=VALUE, got `{kv}`")))?;
            let v: f64 =
                value.trim().parse().map_err(|_| usage(format!("--param {name}: `{value}` is not a number")))?;
            Ok((name.trim(), v))
        })
        .collect()
}

/// The sample period of `seconds` given by flag `flag`.
pub fn period(flag: &str, seconds: f64) -> CmdResult<sip_dynamics::SamplePeriod> {
    sip_dynamics::SamplePeriod::from_seconds(seconds)
        .map_err(|_| usage(format!("{flag}: must be in [1e-6, 1] s, got {seconds}")))
}

/// The sample period of a rate of `hz` given by flag `flag`.
pub fn period_of_rate(flag: &str, hz: u32) -> CmdResult<sip_dynamics::SamplePeriod> {
    sip_dynamics::SamplePeriod::from_hz(hz as f64)
        .map_err(|_| usage(format!("{flag}: must be in 1..=1000000 Hz, got {hz}")))
}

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

/// Parse a comma-separated list of finite numbers (at least one) for flag `flag`.
pub fn parse_list(flag: &str, s: &str) -> CmdResult<Vec<f64>> {
    s.split(',')
        .map(|p| {
            let p = p.trim();
            p.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| usage(format!("{flag}: `{p}` is not a number")))
        })
        .collect()
}

/// End the process with the exit status of `result`: its error on standard error, and standard
/// output flushed first (output that could not be written is a failure, exit status 1, unless
/// the command already failed or was stopped).
pub fn exit(result: CmdResult, out: &mut term::Lenient<impl std::io::Write>) -> ! {
    use std::io::Write as _;
    let flushed = out.flush();
    let code = match (result, flushed) {
        (Ok(()), Ok(())) => 0,
        (Ok(()), Err(e)) => {
            note!("error: {e}");
            1
        }
        (Err(e), _) => {
            note!("error: {e}");
            e.exit_code()
        }
    };
    std::process::exit(code)
}

/// Run the parsed command line, writing results to `out`.
///
/// A command that fails only because its output could not be written after a stop signal
/// (a terminal that hung up) ends as stopped by the signal (exit status 130), not as a failure.
pub fn run(cli: cli::Cli, out: &mut dyn std::io::Write) -> CmdResult {
    // A vector unit the CPU lacks, or a misspelt one, is refused before anything runs.
    sip_dynamics::isa::requested().map_err(usage)?;
    let result = dispatch(cli, out);
    match result {
        Err(Failure::Runtime(_)) if signals::raised() => Err(Failure::Interrupted),
        other => other,
    }
}

/// The command's own function.
fn dispatch(cli: cli::Cli, out: &mut dyn std::io::Write) -> CmdResult {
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
        cli::Command::Monitor(args) => hil::monitor(args, out),
        cli::Command::CheckDevice(args) => hil::check_device(args, out),
        cli::Command::Plot(args) => hil::plot(args, out),
        cli::Command::Excite(args) => identify::excite(args, out),
        cli::Command::Identify(args) => identify::identify(args, out),
        cli::Command::Bringup(args) => identify::bringup(args, out),
    }
}
