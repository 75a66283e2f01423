//! Command-line arguments (clap derive). Each subcommand's arguments are converted into a
//! validated configuration before anything runs.

use clap::{Args, Parser, Subcommand};

/// sip: train, evaluate and deploy neural policies for the Quanser IP02 single inverted
/// pendulum.
#[derive(Debug, Parser)]
#[command(name = "sip", version, about, propagate_version = true)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Open-loop rollout of the plant: prints CSV `step,t,x,alpha,x_dot,alpha_dot,voltage`.
    Simulate(SimulateArgs),
    /// Evaluate a policy on one observation, or write a freshly initialised policy.
    Policy(PolicyArgs),
}

/// `sip policy`.
#[derive(Debug, Args)]
pub struct PolicyArgs {
    /// Weight file (sip-policy JSON): read with `--obs`, written with `--init`.
    #[arg(long, value_name = "FILE")]
    pub weights: String,
    /// Print `{"mean": M, "std": S}` (V) of the f32 inference path for this observation.
    #[arg(long, value_name = "X,ALPHA,XDOT,ALPHADOT", allow_hyphen_values = true, conflicts_with = "init")]
    pub obs: Option<String>,
    /// Write a freshly initialised policy seeded with SEED.
    #[arg(long, value_name = "SEED")]
    pub init: Option<u64>,
    /// Hidden units of the fresh policy.
    #[arg(long, default_value_t = 64, requires = "init")]
    pub hidden: usize,
    /// Initialisation scheme of the fresh policy.
    #[arg(long, default_value = "glorot", value_parser = ["glorot", "pytorch"], requires = "init")]
    pub init_scheme: String,
    /// Mean output scale of the fresh policy, V (1 = the seed's raw output).
    #[arg(long, default_value_t = 1.0, requires = "init")]
    pub mean_scale: f64,
    /// Std output scale of the fresh policy, V (1 = the seed's raw output).
    #[arg(long, default_value_t = 1.0, requires = "init")]
    pub std_scale: f64,
}

/// `sip simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Initial state `X,ALPHA,XDOT,ALPHADOT` (m, rad, m/s, rad/s).
    #[arg(long, value_name = "X,ALPHA,XDOT,ALPHADOT", allow_hyphen_values = true)]
    pub initial: String,
    /// File with one voltage (V) per line, or `-` for stdin. Blank lines and lines starting with
    /// `#` are skipped. Without it, `--steps` steps of 0 V.
    #[arg(long, value_name = "FILE|-")]
    pub voltages: Option<String>,
    /// Number of steps: with no voltage file, steps of 0 V; with one, at most this many lines.
    #[arg(long, value_name = "N")]
    pub steps: Option<u64>,
    /// Integration scheme.
    #[arg(long, default_value = "semi-implicit", value_parser = ["semi-implicit", "explicit", "rk4"])]
    pub integrator: String,
    /// Step size h, s.
    #[arg(long, default_value_t = 0.02, value_name = "H")]
    pub dt: f64,
    /// Keep going after the pendulum falls or the cart leaves the track.
    #[arg(long)]
    pub no_termination: bool,
}
