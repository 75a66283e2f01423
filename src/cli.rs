//! Command-line arguments (clap derive). Each subcommand's arguments are converted into a
//! validated configuration before anything runs. Names (integrators, presets, scenarios,
//! controllers, export formats) are parsed into the library's enums here, at the edge, by
//! [`named`] parsers that list every accepted value in `--help`.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Args, Parser, Subcommand};
use sip_dynamics::{Integrator, Task};
use sip_policy::InitScheme;
use sip_train::evaluate::{Classical, Scenario};
use sip_train::export::Format;
use sip_train::{Algo, Preset};

/// A parser for a library enum from its names: `all` lists the values, `name` gives each one's
/// spelling (the one used in files and in Python too).
pub fn named<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(all.iter().map(move |v| name(*v))).try_map(move |s: String| {
        all.iter().copied().find(|v| name(*v) == s).ok_or_else(|| format!("unknown value `{s}`"))
    })
}

fn integrators() -> impl TypedValueParser<Value = Integrator> {
    named(&Integrator::ALL, Integrator::name)
}

fn tasks() -> impl TypedValueParser<Value = Task> {
    named(&Task::ALL, Task::name)
}

fn algos() -> impl TypedValueParser<Value = Algo> {
    named(&Algo::ALL, Algo::name)
}

fn presets() -> impl TypedValueParser<Value = Preset> {
    named(&Preset::ALL, Preset::name)
}

fn init_schemes() -> impl TypedValueParser<Value = InitScheme> {
    named(&InitScheme::ALL, InitScheme::name)
}

fn scenarios() -> impl TypedValueParser<Value = Scenario> {
    named(&Scenario::ALL, Scenario::name)
}

fn classical() -> impl TypedValueParser<Value = Classical> {
    named(&Classical::ALL, Classical::name)
}

/// An export format, or every one (`all`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FormatChoice {
    /// One format.
    One(Format),
    /// `all`.
    All,
}

const FORMAT_CHOICES: [FormatChoice; 6] = [
    FormatChoice::One(Format::Matlab),
    FormatChoice::One(Format::C),
    FormatChoice::One(Format::Rust),
    FormatChoice::One(Format::Onnx),
    FormatChoice::One(Format::Csv),
    FormatChoice::All,
];

fn formats() -> impl TypedValueParser<Value = FormatChoice> {
    named(&FORMAT_CHOICES, |c| match c {
        FormatChoice::One(f) => f.name(),
        FormatChoice::All => "all",
    })
}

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
    /// Train a policy with Vanilla Policy Gradient (the paper's Algorithm 1).
    Train(TrainCommand),
    /// The paper's hyperparameter study: lr x gamma x seeds, in parallel.
    Sweep(SweepArgs),
    /// Design an LQR for the linearised plant: prints `{"K": [...], "closed_loop_eigenvalues": [...]}`.
    Lqr(LqrArgs),
    /// Evaluate a policy or a classical controller on the scenarios (table + JSON).
    Eval(EvalArgs),
    /// Export a policy for MATLAB/Simulink, C or Rust firmware, ONNX, or as CSV matrices.
    Export(ExportArgs),
    /// Run a policy or controller on a rig over a serial port (real-time loop, safety layer).
    Deploy(DeployArgs),
    /// Emulate the rig: the firmware on a simulated board (plant, encoders, PWM) behind the
    /// serial protocol, on a pty or a port.
    Rig(RigArgs),
    /// Record a device that runs its own controller (firmware standalone mode): arm it, log its
    /// telemetry, stop it.
    Monitor(MonitorArgs),
    /// Draw a log (`sip deploy --log`, `sip monitor --log`, `sip rig --log`) in the paper's
    /// four-panel layout as SVG.
    Plot(PlotArgs),
}

/// `sip plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The CSV log (its header names the columns `t_s`, `x`, `alpha`, `x_dot`, `volts`).
    #[arg(long, value_name = "FILE")]
    pub log: String,
    /// Write the SVG to FILE (`-` for stdout).
    #[arg(long, value_name = "FILE")]
    pub out: String,
    /// The figure's title (default: the log's file name).
    #[arg(long, value_name = "TEXT")]
    pub title: Option<String>,
}

/// `sip monitor`.
#[derive(Debug, Args)]
pub struct MonitorArgs {
    /// Serial port of the device (or the `PTY` path `sip rig --pty --standalone` prints).
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// The device's sample rate, Hz (checked against its hello).
    #[arg(long, default_value_t = 50, value_name = "HZ")]
    pub rate: u32,
    /// Session length in device time, s.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub duration: f64,
    /// Write every frame as CSV to FILE (`-` for stdout).
    #[arg(long, value_name = "FILE")]
    pub log: Option<String>,
    /// Draw position, velocity, angle and voltage over time as SVG to FILE.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<String>,
    /// The task the device runs: `balance` or `swingup` (the pendulum encoder reads 0 hanging).
    #[arg(long, default_value = "balance", value_parser = tasks())]
    pub task: Task,
    /// Stop when no telemetry arrives for this long, ms (at most 60000).
    #[arg(long, default_value_t = 100, value_name = "MS")]
    pub sensor_timeout_ms: u64,
    /// Baud rate (ignored by ptys and USB CDC devices).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
}

/// The controller(s) of `sip eval` and `sip deploy`: weight files' policies and classical ones.
#[derive(Debug, Args, Default)]
pub struct ControllerArgs {
    /// Weight file of a trained policy (its mean action is the controller). `sip eval` takes
    /// several (repeat the flag) and compares them.
    #[arg(long = "weights", value_name = "FILE")]
    pub weights: Vec<String>,
    /// A classical controller: `lqr` (discrete LQR at the sample period, Quanser's weights or
    /// `--q`/`--r`), `pid`, `sdre`, `swingup` (energy swing-up with the LQR's catch). `sip eval`
    /// takes several (repeat the flag).
    #[arg(long = "controller", value_name = "NAME", value_parser = classical())]
    pub controller: Vec<Classical>,
    /// LQR weights `Q` (diagonal: x, alpha, x_dot, alpha_dot) for `lqr`, `sdre` and the
    /// swing-up's catch, as in `sip lqr`; default Quanser's `0.75,4,0,0`.
    #[arg(long, value_name = "QX,QA,QXD,QAD")]
    pub q: Option<String>,
    /// LQR weight `R` on the voltage; default Quanser's 3e-4.
    #[arg(long, value_name = "R")]
    pub r: Option<f64>,
}

/// `sip deploy`.
#[derive(Debug, Args)]
pub struct DeployArgs {
    /// Serial port of the rig (e.g. /dev/ttyUSB0, or the `PTY` path `sip rig --pty` prints).
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// The controller.
    #[command(flatten)]
    pub controller: ControllerArgs,
    /// Loop rate, Hz (must match the device's).
    #[arg(long, default_value_t = 50, value_name = "HZ")]
    pub rate: u32,
    /// Run length in device time, s.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub duration: f64,
    /// Write every sample as CSV to FILE (`-` for stdout).
    #[arg(long, value_name = "FILE")]
    pub log: Option<String>,
    /// Saturation, V (at most 10).
    #[arg(long, default_value_t = 10.0, value_name = "V")]
    pub max_volts: f64,
    /// Slew-rate limit, V/s.
    #[arg(long, default_value_t = 500.0, value_name = "V_PER_S")]
    pub slew: f64,
    /// Cart soft limit, m (default 0.30; 0.36 for `--task swingup`).
    #[arg(long, value_name = "M")]
    pub cart_limit: Option<f64>,
    /// Pendulum limit, deg (none for `--task swingup`).
    #[arg(long, default_value_t = 20.0, value_name = "DEG")]
    pub pendulum_limit: f64,
    /// The task: `balance` (the device armed upright) or `swingup` (armed hanging: the
    /// pendulum encoder reads 0 hanging; no pendulum limit; the cart within `--cart-limit` and
    /// `--cart-speed-limit`).
    #[arg(long, default_value = "balance", value_parser = tasks())]
    pub task: Task,
    /// Swing-up: the cart's speed limit, m/s.
    #[arg(long, default_value_t = 2.0, value_name = "M_PER_S")]
    pub cart_speed_limit: f64,
    /// Safe stop when no fresh sensor sample arrives for this long, ms (at most 60000).
    #[arg(long, default_value_t = 100, value_name = "MS")]
    pub sensor_timeout_ms: u64,
    /// Velocity filter cutoff, rad/s (below the Nyquist limit pi * rate).
    #[arg(long, default_value_t = 50.0, value_name = "RAD_S")]
    pub cutoff: f64,
    /// Run the loop at this SCHED_FIFO real-time priority (1-99) where the system permits it
    /// (root, CAP_SYS_NICE or an rtprio limit); a warning and normal scheduling where not.
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: Option<u8>,
    /// Pin the loop to this CPU (0-based).
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
    /// The live status line on stderr: `auto` (when stderr is a terminal), `always`, `never`.
    #[arg(long, default_value = "auto", value_parser = ["auto", "always", "never"])]
    pub status: String,
    /// Baud rate (ignored by ptys and USB CDC devices).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
}

/// `sip rig`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("link").required(true).args(["pty", "port"])))]
pub struct RigArgs {
    /// Create a pseudo-terminal pair and print `PTY <path>` as the first line.
    #[arg(long)]
    pub pty: bool,
    /// Serve on this serial port instead.
    #[arg(long, value_name = "PATH")]
    pub port: Option<String>,
    /// Sample rate, Hz.
    #[arg(long, default_value_t = 50, value_name = "HZ")]
    pub rate: u32,
    /// Sample on the wall clock at absolute deadlines (the default).
    #[arg(long, conflicts_with = "fast")]
    pub realtime: bool,
    /// Lock-step: the next sample as soon as the command for the current one arrives.
    #[arg(long)]
    pub fast: bool,
    /// Longest run after arming, s.
    #[arg(long, default_value_t = 60.0, value_name = "S")]
    pub duration: f64,
    /// Device watchdog: 0 V after this long without a fresh command, ms (at least one sample).
    #[arg(long, default_value_t = 100, value_name = "MS")]
    pub watchdog_ms: u64,
    /// The firmware's own latched cart limit, m (at most 0.407, the track ends).
    #[arg(long, default_value_t = 0.38, value_name = "M")]
    pub device_cart_limit: f64,
    /// The firmware's own latched pendulum limit, deg from upright (off for `--task swingup`).
    #[arg(long, default_value_t = 30.0, value_name = "DEG")]
    pub device_angle_limit: f64,
    /// Initial state `X,ALPHA,XDOT,ALPHADOT` (m, rad from upright, m/s, rad/s); default
    /// `0,0.02,0,0`, or `0,3.1216,0,0` (1 deg from hanging) for `--task swingup`.
    #[arg(long, value_name = "X,ALPHA,XDOT,ALPHADOT", allow_hyphen_values = true)]
    pub initial: Option<String>,
    /// The task: `balance` (armed upright) or `swingup` (armed hanging: the pendulum encoder
    /// reads 0 hanging, as a real device armed there does).
    #[arg(long, default_value = "balance", value_parser = tasks())]
    pub task: Task,
    /// A pendulum tap: the jump in alpha_dot, rad/s (at `--tap-time`).
    #[arg(long, value_name = "RAD_S", allow_hyphen_values = true)]
    pub tap: Option<f64>,
    /// Time of the tap after arming, s.
    #[arg(long, default_value_t = 10.0, value_name = "S", allow_hyphen_values = true)]
    pub tap_time: f64,
    /// Encoder noise before quantisation: `CART_M,PENDULUM_RAD` standard deviations.
    #[arg(long, value_name = "CART_M,PENDULUM_RAD")]
    pub noise: Option<String>,
    /// Motor play (dead-band half-width), V.
    #[arg(long, default_value_t = 0.0, value_name = "V", allow_hyphen_values = true)]
    pub play: f64,
    /// Seed of noise and disturbances.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Fault injection: do not send every Nth sensor frame.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub drop_every: u32,
    /// Fault injection: corrupt a byte of every Nth sensor frame.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub corrupt_every: u32,
    /// Fault injection: delay every Nth sensor frame by `--delay-ms`.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub delay_every: u32,
    /// The injected delay, ms.
    #[arg(long, default_value_t = 0, value_name = "MS")]
    pub delay_ms: u64,
    /// Fault injection: stop sending sensor frames after S seconds (link stays up).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub silent_after: Option<f64>,
    /// Fault injection: hang up the link after S seconds.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub hangup_after: Option<f64>,
    /// How long to wait for the host to connect and arm, s.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    pub connect_timeout: f64,
    /// Keep serving: after a session ends, wait for the next host (until a signal); one JSON
    /// summary line per session.
    #[arg(long)]
    pub serve: bool,
    /// Standalone mode: the firmware runs this classical controller itself (`lqr`, `pid`,
    /// `sdre`, `swingup`) and streams telemetry (`sip monitor` records it).
    #[arg(long, value_name = "NAME", value_parser = classical(), conflicts_with = "standalone_weights")]
    pub standalone: Option<Classical>,
    /// Standalone mode with a trained policy (a weight file) as the firmware's controller.
    #[arg(long, value_name = "FILE")]
    pub standalone_weights: Option<String>,
    /// Write the true state at every sample as CSV to FILE (`-` for stdout).
    #[arg(long, value_name = "FILE")]
    pub log: Option<String>,
    /// Baud rate of `--port`.
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
}

/// `sip export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Weight file (sip-policy JSON).
    #[arg(long, value_name = "FILE")]
    pub weights: String,
    /// matlab, c, rust, onnx, csv or all (repeatable).
    #[arg(long = "format", value_name = "FORMAT", required = true, value_parser = formats())]
    pub formats: Vec<FormatChoice>,
    /// Output directory (created if missing; each file is written atomically).
    #[arg(long, value_name = "DIR")]
    pub out: String,
}

/// `sip lqr`.
#[derive(Debug, Args)]
pub struct LqrArgs {
    /// Diagonal of Q for `[x, alpha, x_dot, alpha_dot]` (Quanser's weights by default).
    #[arg(long, value_name = "Q1,Q2,Q3,Q4", default_value = "0.75,4,0,0", allow_hyphen_values = true)]
    pub q: String,
    /// R, the weight on the voltage (1/V^2).
    #[arg(long, value_name = "R", default_value_t = 3e-4, allow_hyphen_values = true)]
    pub r: f64,
    /// Design for the sampled plant (DARE on the zero-order-hold model at `--dt`) instead of CARE.
    #[arg(long)]
    pub discrete: bool,
    /// Sample period of the discrete design, s.
    #[arg(long, default_value_t = 0.02, value_name = "H", requires = "discrete")]
    pub dt: f64,
}

/// `sip eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The controller.
    #[command(flatten)]
    pub controller: ControllerArgs,
    /// The task: `balance` (from near upright) or `swingup` (from near hanging, 15 s episodes;
    /// scenarios nominal, noise, delay, plants within +-10 %, play).
    #[arg(long, default_value = "balance", value_parser = tasks())]
    pub task: Task,
    /// Scenario to run (repeatable). Default all.
    #[arg(long = "scenario", value_name = "NAME", value_parser = scenarios())]
    pub scenarios: Vec<Scenario>,
    /// Episodes per scenario.
    #[arg(long, default_value_t = 20, value_name = "N")]
    pub episodes: u32,
    /// Seed of the initial states and noise.
    #[arg(long, default_value_t = 0, value_name = "S")]
    pub seed: u64,
    /// Pendulum tap of the `tap` scenario, rad/s.
    #[arg(long, default_value_t = 0.5, value_name = "RAD_S", allow_hyphen_values = true)]
    pub tap: f64,
    /// Write the report as JSON to FILE (`-` for stdout).
    #[arg(long, value_name = "FILE")]
    pub json: Option<String>,
    /// Write one episode per scenario as `<scenario>.svg` (the paper's figure layout) into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<String>,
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
    #[arg(long, default_value = "glorot", value_parser = init_schemes(), requires = "init")]
    pub init_scheme: InitScheme,
    /// Mean output scale of the fresh policy, V (1 = the paper's raw output).
    #[arg(long, default_value_t = 1.0, requires = "init")]
    pub mean_scale: f64,
    /// Std output scale of the fresh policy, V (1 = the paper's raw output).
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
    #[arg(long, default_value = "semi-implicit", value_parser = integrators())]
    pub integrator: Integrator,
    /// Step size h, s (at most 1).
    #[arg(long, default_value_t = 0.02, value_name = "H", allow_hyphen_values = true)]
    pub dt: f64,
    /// Keep going after the pendulum falls or the cart leaves the track.
    #[arg(long)]
    pub no_termination: bool,
}

/// The training settings as flags (override `--config`, which overrides `--preset`). Shared by
/// `sip train`, the `train` binary and `sip sweep`. Each flag sets the `config.toml` setting
/// named in its help.
#[derive(Debug, Clone, Args, Default)]
pub struct TrainArgs {
    /// Starting point: `default` (the robust recipe), `nominal` (the previous default: the
    /// nominal plant, the one-trial criterion), `paper` (the paper's literal reading) or
    /// `swingup` (the learned swing-up; the default with `--task swingup`).
    #[arg(long, value_parser = presets())]
    pub preset: Option<Preset>,
    /// The task: `balance` (the paper's) or `swingup` (PPO on a full-angle network, from near
    /// hanging; `task`).
    #[arg(long, value_parser = tasks())]
    pub task: Option<Task>,
    /// TOML file with any of the settings (snake_case names and tables, as in a run's config.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// The algorithm: vpg, ppo or ars (`algo`).
    #[arg(long, value_parser = algos())]
    pub algo: Option<Algo>,
    /// Run seed (`seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Trial cap, restarts included (`max_trials`).
    #[arg(long)]
    pub max_trials: Option<u32>,
    /// Length of a training episode, steps (`success_steps`).
    #[arg(long)]
    pub success_steps: Option<u32>,
    /// Learning rate of the algorithm (`vpg.lr`).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Discount factor (`vpg.gamma`).
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Entropy bonus coefficient, >= 0, raises the std (`vpg.entropy_coef`).
    #[arg(long)]
    pub entropy_coef: Option<f64>,
    /// Epsilon of the return normalisation (`vpg.norm_eps`).
    #[arg(long)]
    pub norm_eps: Option<f64>,
    /// Episodes per VPG update (`vpg.batch_episodes`).
    #[arg(long)]
    pub batch_episodes: Option<u32>,
    /// VPG's return normalisation: `episode` (the paper's) or `batch` (`vpg.normalize`).
    #[arg(long, value_parser = ["episode", "batch"])]
    pub normalize: Option<String>,
    /// Restart after this many trials without progress, 0 = never (`vpg.restart_after`).
    #[arg(long)]
    pub restart_after: Option<u32>,
    /// Polishing trials after success, 0 = none (`vpg.polish_trials`).
    #[arg(long)]
    pub polish_trials: Option<u32>,
    /// Polishing learning rate (`vpg.polish_lr`).
    #[arg(long)]
    pub polish_lr: Option<f64>,
    /// Hidden units (`hidden`).
    #[arg(long)]
    pub hidden: Option<usize>,
    /// Initialisation scheme (`init`).
    #[arg(long, value_parser = init_schemes())]
    pub init: Option<InitScheme>,
    /// Observation scale `K1,K2,K3,K4` (`obs_scale`).
    #[arg(long, value_name = "K1,K2,K3,K4", allow_hyphen_values = true)]
    pub obs_scale: Option<String>,
    /// Mean output scale, V (`mean_scale`).
    #[arg(long)]
    pub mean_scale: Option<f64>,
    /// Std output scale, V (`std_scale`).
    #[arg(long)]
    pub std_scale: Option<f64>,
    /// Std floor, V (`std_floor`).
    #[arg(long)]
    pub std_floor: Option<f64>,
    /// A physical parameter of the nominal plant, `NAME=VALUE` in SI units, repeatable
    /// (`params.NAME`; e.g. `--param m=0.57 --param beq=4.3` for the cart without its weight).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    /// Step (control period), s (`dt`).
    #[arg(long)]
    pub dt: Option<f64>,
    /// Integration scheme of the plant (`integrator`).
    #[arg(long, value_parser = integrators())]
    pub integrator: Option<Integrator>,
    /// Initial-state box, lower corner `X,ALPHA,XDOT,ALPHADOT` (`reset_low`).
    #[arg(long, allow_hyphen_values = true)]
    pub reset_low: Option<String>,
    /// Initial-state box, upper corner (`reset_high`).
    #[arg(long, allow_hyphen_values = true)]
    pub reset_high: Option<String>,
    /// Grow the reset box from a fifth to all of it over this many trials (`curriculum_trials`).
    #[arg(long)]
    pub curriculum_trials: Option<u32>,
    /// Per-episode range of a parameter's factor, `NAME=LO,HI`, repeatable; `km_kt` draws the
    /// motor constants together (`randomize.NAME`).
    #[arg(long = "randomize", value_name = "NAME=LO,HI")]
    pub randomize: Vec<String>,
    /// No randomisation of the plant at all (clears `[randomize]` before `--randomize`).
    #[arg(long)]
    pub no_randomize: bool,
    /// Quantise the observed positions to encoder counts: true or false (`sensing.quantize`).
    #[arg(long, value_name = "BOOL")]
    pub quantize: Option<bool>,
    /// Velocities from the derivative filter with this corner, rad/s; 0 = true velocities
    /// (`sensing.velocity_filter_rad_s`).
    #[arg(long, value_name = "RAD_S")]
    pub velocity_filter: Option<f64>,
    /// Position noise `X_M,ALPHA_RAD` (`sensing.noise`).
    #[arg(long, value_name = "X_M,ALPHA_RAD", allow_hyphen_values = true)]
    pub sensor_noise: Option<String>,
    /// Actuation delay, whole samples (`actuation.delay_steps`).
    #[arg(long, value_name = "N")]
    pub delay: Option<u32>,
    /// Motor play per episode from `U(LO, HI)`, V (`actuation.play_volts`).
    #[arg(long, value_name = "LO,HI", allow_hyphen_values = true)]
    pub play: Option<String>,
    /// Voltage noise, V (`actuation.voltage_noise_std`).
    #[arg(long, value_name = "V")]
    pub voltage_noise: Option<f64>,
    /// Random taps per second (`taps.rate_hz`).
    #[arg(long, value_name = "HZ")]
    pub tap_rate: Option<f64>,
    /// Largest random tap, rad/s (`taps.max_alpha_dot`).
    #[arg(long, value_name = "RAD_S")]
    pub tap_max: Option<f64>,
    /// Reward of a surviving step (`reward.alive`).
    #[arg(long)]
    pub reward_alive: Option<f64>,
    /// Reward of the failing step (`reward.failure`).
    #[arg(long, allow_hyphen_values = true)]
    pub failure_reward: Option<f64>,
    /// Penalty weight of (x / x_limit)^2 (`reward.x`).
    #[arg(long)]
    pub reward_x: Option<f64>,
    /// Penalty weight of x_dot^2 (`reward.x_dot`).
    #[arg(long)]
    pub reward_x_dot: Option<f64>,
    /// Penalty weight of (alpha / alpha_limit)^2 (`reward.alpha`).
    #[arg(long)]
    pub reward_alpha: Option<f64>,
    /// Penalty weight of alpha_dot^2 (`reward.alpha_dot`).
    #[arg(long)]
    pub reward_alpha_dot: Option<f64>,
    /// Penalty weight of (V / voltage_limit)^2 (`reward.volts`).
    #[arg(long)]
    pub reward_volts: Option<f64>,
    /// Validation episodes of the gate; 0 = the paper's one-trial criterion (`gate.episodes`).
    #[arg(long)]
    pub gate_episodes: Option<u32>,
    /// Length of each validation episode, s (`gate.seconds`).
    #[arg(long)]
    pub gate_seconds: Option<f64>,
    /// Fraction of validation episodes that must survive (`gate.min_survival`).
    #[arg(long)]
    pub gate_min_survival: Option<f64>,
    /// Fewest trials between two validations (`gate.every`).
    #[arg(long)]
    pub gate_every: Option<u32>,
    /// Largest RMS cart position of a validation, m; 0 = no check (`gate.max_rms_x_m`).
    #[arg(long, value_name = "M")]
    pub gate_max_rms_x: Option<f64>,
    /// Episodes of the balance test after training (`eval_episodes`).
    #[arg(long)]
    pub eval_episodes: Option<u32>,
    /// Length of each balance-test episode, s (`eval_seconds`).
    #[arg(long)]
    pub eval_seconds: Option<f64>,
    /// Tap of the tap test, rad/s (`tap_alpha_dot`).
    #[arg(long, allow_hyphen_values = true)]
    pub tap_alpha_dot: Option<f64>,
    /// PPO: clip range of the ratio (`ppo.clip`).
    #[arg(long)]
    pub clip: Option<f64>,
    /// PPO: GAE's lambda (`ppo.gae_lambda`).
    #[arg(long)]
    pub gae_lambda: Option<f64>,
    /// PPO: passes over each rollout (`ppo.epochs`).
    #[arg(long)]
    pub epochs: Option<u32>,
    /// PPO: minibatches per pass (`ppo.minibatches`).
    #[arg(long)]
    pub minibatches: Option<u32>,
    /// PPO: parallel environments (`ppo.n_envs`).
    #[arg(long)]
    pub n_envs: Option<u32>,
    /// PPO: steps per environment per rollout (`ppo.rollout_steps`).
    #[arg(long)]
    pub rollout_steps: Option<u32>,
    /// ARS: the policy searched, linear or mlp (`ars.policy`).
    #[arg(long, value_parser = ["linear", "mlp"])]
    pub ars_policy: Option<String>,
    /// ARS: directions per iteration (`ars.directions`).
    #[arg(long)]
    pub directions: Option<u32>,
    /// ARS: best directions used (`ars.top`).
    #[arg(long)]
    pub top: Option<u32>,
    /// ARS: exploration noise (`ars.noise`).
    #[arg(long)]
    pub noise: Option<f64>,
    /// Any setting by its `config.toml` path, `PATH=VALUE` with the value in TOML (strings bare or
    /// quoted), repeatable; e.g. `--set ppo.max_grad_norm=1.0 --set vpg.normalize=batch`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
}

/// `sip train` / `train`.
#[derive(Debug, Args, Default)]
pub struct TrainCommand {
    /// Output directory (default `runs/seed-<SEED>`); replaced as a whole when the run ends.
    #[arg(long, value_name = "DIR")]
    pub out: Option<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// The settings.
    #[command(flatten)]
    pub settings: TrainArgs,
}

/// `sip sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Algorithms, comma-separated, each with its own grid (default: `--algo`'s, from the
    /// preset when not given).
    #[arg(long, value_parser = algos(), value_delimiter = ',')]
    pub algos: Vec<Algo>,
    /// Learning rates (ARS: step sizes), comma-separated, for every algorithm; `paper` is
    /// 0.001,0.003,0.01,0.03; `own` is each algorithm's setting. Default: `paper` for a sweep of
    /// VPG alone, `own` otherwise.
    #[arg(long)]
    pub lrs: Option<String>,
    /// Discount factors, comma-separated, for every algorithm that discounts (not ARS); `paper`
    /// is 0.9,0.95,0.99,0.995; `own` is each algorithm's setting. Default as for `--lrs`.
    #[arg(long)]
    pub gammas: Option<String>,
    /// Seeds per cell (seed, seed+1, ...).
    #[arg(long, default_value_t = 20)]
    pub seeds: u32,
    /// Worker threads, 1 to 1024 (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output directory (default `runs/sweep`); replaced as a whole when the sweep ends.
    #[arg(long, value_name = "DIR")]
    pub out: Option<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Every other training setting; the preset defaults to `nominal` (the paper's task and
    /// criterion) here. `--lr`, `--gamma` and the post-training test flags do not apply to a
    /// sweep.
    #[command(flatten)]
    pub train: TrainArgs,
}
