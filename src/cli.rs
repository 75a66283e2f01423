//! Command-line arguments (clap derive). Each subcommand's arguments are converted into a
//! validated configuration before anything runs. Names (integrators, presets, scenarios,
//! controllers, export formats) are parsed into the library's enums here, at the edge, by
//! [`named`] parsers that list every accepted value in `--help`.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Args, Parser, Subcommand};
use sip_dynamics::{Integrator, SamplePeriod, Task};
use sip_firmware::rig::Break;
use sip_policy::InitScheme;
use sip_train::evaluate::{Classical, Scenario};
use sip_train::export::Format;
use sip_train::train::settings::{Form, SETTINGS, Setting};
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

/// The scenario names (each task takes those of its own, refusing the others by name).
fn scenarios() -> PossibleValuesParser {
    PossibleValuesParser::new(Scenario::ALL.map(Scenario::name))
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
    /// Train a policy: by default the robust recipe (ARS against the rig's imperfections, until
    /// a fresh validation passes); VPG (the paper's Algorithm 1) or PPO with `--algo`; the
    /// swing-up with `--task swingup`.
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
    /// Check a device against the protocol's contract (handshake, version, resolution,
    /// sampling, late, future and non-finite commands, the watchdog, Stop, the latched
    /// limits), the pendulum hanging and the cart centred: each item pass or fail with what was
    /// seen. Exit 0 when every item passes, 1 otherwise.
    CheckDevice(CheckDeviceArgs),
    /// Draw a log (`sip deploy --log`, `sip monitor --log`, `sip rig --log`) in the paper's
    /// four-panel layout as SVG.
    Plot(PlotArgs),
    /// Run the identification experiments on a rig (pendulum hanging): a multisine on the cart,
    /// then a free swing; log every sample for `sip identify`.
    Excite(ExciteArgs),
    /// Fit the plant to a rig's logs: the parameters the data determine, with standard errors;
    /// writes a plant file for `train --plant`, `sip eval --plant`, `sip rig --plant`.
    Identify(IdentifyArgs),
    /// A new rig's whole path: excite, identify, train for the fitted plant, evaluate beside the
    /// LQR designed on it, and a report; resumable.
    Bringup(BringupArgs),
}

/// `sip excite`.
#[derive(Debug, Args)]
pub struct ExciteArgs {
    /// Serial port of the rig, armed with the pendulum hanging at rest.
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// The log to write (CSV, as `sip deploy --log`).
    #[arg(long, value_name = "FILE")]
    pub log: String,
    /// Loop rate, Hz (must match the device's).
    #[arg(long, default_value_t = SamplePeriod::PAPER_HZ, value_name = "HZ")]
    pub rate: u32,
    /// Length of the cart experiment (multisine, pendulum hanging), s.
    #[arg(long, default_value_t = 20.0, value_name = "S")]
    pub cart_seconds: f64,
    /// Length of the pump and free swing, s (the free swing's decay is what determines the
    /// pivot's damping).
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    pub swing_seconds: f64,
    /// Peak of the multisine, V (at most 6).
    #[arg(long, default_value_t = 2.5, value_name = "V")]
    pub amplitude: f64,
    /// Band of the multisine, `LO,HI` Hz.
    #[arg(long, default_value = "0.5,8", value_name = "LO,HI")]
    pub band: String,
    /// Half-width of the box the position loop keeps the cart in, m.
    #[arg(long, default_value_t = 0.12, value_name = "M")]
    pub box_m: f64,
    /// The swing the pump aims at, deg from hanging (it stops at the first turning point there
    /// or beyond, or after 40 % of `--swing-seconds`; the rest is the free swing).
    #[arg(long, default_value_t = 25.0, value_name = "DEG")]
    pub swing_deg: f64,
    /// The safety layer's cart limit, m.
    #[arg(long, default_value_t = 0.3, value_name = "M")]
    pub cart_limit: f64,
    /// Safe stop when no fresh sensor sample arrives for this long, ms.
    #[arg(long, default_value_t = 100, value_name = "MS")]
    pub sensor_timeout_ms: u64,
    /// The double pendulum (the rig's three encoders; both links hanging at rest): the same
    /// experiments, read from the cart and the lower link, for `sip identify --double`.
    #[arg(long)]
    pub double: bool,
    /// Baud rate (ignored by ptys and USB CDC devices).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
}

/// `sip identify`.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// A log to fit (`sip excite --log`, `sip deploy --log`), repeatable.
    #[arg(long = "log", value_name = "FILE", required = true)]
    pub logs: Vec<String>,
    /// The plant file to write.
    #[arg(long, value_name = "FILE")]
    pub out: String,
    /// The plant to start from (a plant file; default the paper's table).
    #[arg(long, value_name = "FILE")]
    pub prior: Option<String>,
    /// Samples per window of output error (1 s at 50 Hz).
    #[arg(long, default_value_t = 50, value_name = "N")]
    pub window: usize,
    /// Fit the double pendulum's joint and upper link (`[upper]`) to logs of `sip excite
    /// --double`, the cart and the lower link held at `--prior`'s (a plant file of the rig
    /// with its upper link removed, as `sip identify` writes it), which is then required; the
    /// file written is the prior's with `[upper]`.
    #[arg(long)]
    pub double: bool,
    /// Measured against simulated, as SVG.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<String>,
}

/// `sip bringup`.
#[derive(Debug, Args)]
pub struct BringupArgs {
    /// Serial port of the rig, armed with the pendulum hanging at rest.
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// The bring-up's directory: every step's files; an interrupted bring-up resumes there.
    #[arg(long, value_name = "DIR")]
    pub out: String,
    /// Loop rate, Hz.
    #[arg(long, default_value_t = SamplePeriod::PAPER_HZ, value_name = "HZ")]
    pub rate: u32,
    /// Training seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episodes per evaluation scenario (the candidates' selection runs three times as many,
    /// seeds of its own): with 100, "at least 99 %" allows one fall in a hundred, where 20 would
    /// allow none.
    #[arg(long, default_value_t = 100, value_name = "N")]
    pub episodes: u32,
    /// Baud rate.
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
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

/// `sip check-device`.
#[derive(Debug, Args)]
pub struct CheckDeviceArgs {
    /// Serial port of the device (or the `PTY` path `sip rig --pty --serve --task swingup`
    /// prints).
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// The sample rate the device must announce, Hz (0: any).
    #[arg(long, default_value_t = SamplePeriod::PAPER_HZ, value_name = "HZ")]
    pub rate: u32,
    /// The device's watchdog window, ms.
    #[arg(long, default_value_t = 100, value_name = "MS")]
    pub watchdog_ms: u64,
    /// The voltage that moves the cart to the device's limit (`latch`), and of the commands the
    /// device must ignore, V (at most 3).
    #[arg(long, default_value_t = 1.5, value_name = "V")]
    pub test_volts: f32,
    /// How long the cart may take to reach the device's limit, s.
    #[arg(long, default_value_t = 15.0, value_name = "S")]
    pub latch_timeout: f64,
    /// Write the items as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub json: Option<String>,
    /// Baud rate (ignored by ptys and USB CDC devices).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
}

/// `sip monitor`.
#[derive(Debug, Args)]
pub struct MonitorArgs {
    /// Serial port of the device (or the `PTY` path `sip rig --pty --standalone` prints).
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// The device's sample rate, Hz (checked against its hello).
    #[arg(long, default_value_t = SamplePeriod::PAPER_HZ, value_name = "HZ")]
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
    /// Run a policy whose weight file records another sample period than this run's (a
    /// warning instead of the refusal): a policy is a discrete-time controller, fit for the
    /// period it was trained at only.
    #[arg(long)]
    pub allow_rate_mismatch: bool,
    /// Design the classical controllers on this plant file instead of the plant they run on
    /// (an LQR designed on a fit, evaluated on the rig's true plant).
    #[arg(long, value_name = "FILE")]
    pub design_plant: Option<String>,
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
    #[arg(long, default_value_t = SamplePeriod::PAPER_HZ, value_name = "HZ")]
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
    /// The double pendulum's balance: a device that announces the joint encoder (protocol
    /// version 2), `--controller lqr` (its discrete LQR) or `--weights FILE` of a double-pendulum
    /// policy (inputs `dip_state`); the pendulum limit holds for both links. A device of the
    /// other pendulum is refused at the handshake, before the motor moves. `--plant FILE`: the
    /// LQR is designed on its double pendulum (its cart and lower link, and its `[upper]` or the
    /// defaults), and its offsets come off as for the single pendulum.
    #[arg(long)]
    pub double: bool,
    /// Swing-up: the cart's speed limit, m/s.
    #[arg(long, default_value_t = 2.0, value_name = "M_PER_S")]
    pub cart_speed_limit: f64,
    /// Safe stop when no fresh sensor sample arrives for this long, ms (at most 60000).
    #[arg(long, default_value_t = 100, value_name = "MS")]
    pub sensor_timeout_ms: u64,
    /// Safe stop (`frame_loss`) when more than N of the last 64 sensor frames never arrived
    /// (0-64; 64: no budget).
    #[arg(long, default_value_t = 16, value_name = "N")]
    pub loss_budget: u32,
    /// Safe stop (`deadline_misses`) when more than N of the last 64 commands missed their
    /// deadline (0-64; 64: no budget).
    #[arg(long, default_value_t = 16, value_name = "N")]
    pub deadline_budget: u32,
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
    /// The rig's plant file (`sip identify`): its pendulum encoder offset is taken off every
    /// reading and its amplifier bias off every command, and `--controller lqr` is designed on
    /// its parameters.
    #[arg(long, value_name = "FILE")]
    pub plant: Option<String>,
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
    #[arg(long, default_value_t = SamplePeriod::PAPER_HZ, value_name = "HZ")]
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
    /// `0,0.02,0,0`, or `0,3.1216,0,0` (1 deg from hanging) for `--task swingup`. With
    /// `--double` six values `X,ALPHA1,ALPHA2,XDOT,ALPHA1DOT,ALPHA2DOT` (both angles from
    /// upright); default `0,0.02,0.02,0,0,0`.
    #[arg(long, value_name = "X,ALPHA,XDOT,ALPHADOT", allow_hyphen_values = true)]
    pub initial: Option<String>,
    /// Simulate the double pendulum (its default plant, docs/double.md) behind three encoders:
    /// the device answers version 2's hello with its joint encoder and sends `Sensor3` samples
    /// (`Telemetry3` with `--standalone lqr` or `--standalone-weights` of a double-pendulum
    /// policy). `--plant` and `--param` set its cart and lower link and, with the plant file's
    /// `[upper]` or `--param joint_at|joint_mass|m2|l2|b2|tc2=VALUE`, its joint and upper link
    /// (default docs/double.md's); `--task swingup` arms it hanging, with no angle limit (the
    /// board `sip check-device` checks).
    #[arg(long)]
    pub double: bool,
    /// The newest protocol version the device speaks: 2 (the default), or 1 to stand in for a
    /// device of before the double pendulum (it refuses version 2's hello; the host then
    /// speaks version 1 to it).
    #[arg(long, default_value_t = sip_hil::protocol::PROTOCOL_VERSION, value_name = "VERSION")]
    pub protocol: u16,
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
    /// Encoder noise before quantisation: `CART_M,PENDULUM_RAD` standard deviations; with
    /// `--double` `CART_M,PIVOT_RAD,JOINT_RAD`.
    #[arg(long, value_name = "CART_M,PENDULUM_RAD")]
    pub noise: Option<String>,
    /// Motor play (dead-band half-width), V.
    #[arg(long, default_value_t = 0.0, value_name = "V", allow_hyphen_values = true)]
    pub play: f64,
    /// The plant the rig simulates: a plant file (`sip identify` writes one; any of the
    /// parameters, friction included, and the offsets). Default the paper's table.
    #[arg(long, value_name = "FILE")]
    pub plant: Option<String>,
    /// A physical parameter of the simulated plant, `NAME=VALUE` in SI units, repeatable, after
    /// `--plant` (e.g. `--param lp=0.1685 --param m=0.57 --param fc=0.8`).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    /// The pendulum encoder's offset, rad (it reads the angle plus this), after `--plant`.
    #[arg(long, value_name = "RAD", allow_hyphen_values = true)]
    pub alpha_offset: Option<f64>,
    /// The amplifier's bias, V (the motor sees the command plus this), after `--plant`.
    #[arg(long, value_name = "V", allow_hyphen_values = true)]
    pub bias: Option<f64>,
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
    /// A deliberately broken board, which breaks one rule of the protocol's contract (for
    /// trying `sip check-device`, which fails the item of the same name): `version`, `late`,
    /// `future`, `non-finite`, `watchdog`, `stop`, `latch`, `clock`.
    #[arg(long = "break", value_name = "NAME", value_parser = named(&Break::ALL, Break::name))]
    pub broken: Option<Break>,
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
    /// Diagonal of Q for `[x, alpha, x_dot, alpha_dot]` (default Quanser's weights,
    /// `0.75,4,0,0`); with `--double` six values for `[x, alpha1, alpha2, x_dot, alpha1_dot,
    /// alpha2_dot]` (default sip's, `10,100,100,1,1,1`).
    #[arg(long, value_name = "Q1,Q2,...", allow_hyphen_values = true)]
    pub q: Option<String>,
    /// R, the weight on the voltage (1/V^2); default 3e-4 (Quanser's), with `--double` 0.1.
    #[arg(long, value_name = "R", allow_hyphen_values = true)]
    pub r: Option<f64>,
    /// Design for the double pendulum (its default plant: docs/double.md).
    #[arg(long)]
    pub double: bool,
    /// Design for the sampled plant (DARE on the zero-order-hold model at `--dt`) instead of CARE.
    #[arg(long)]
    pub discrete: bool,
    /// Sample period of the discrete design, s.
    #[arg(long, default_value_t = SamplePeriod::PAPER.seconds(), value_name = "H", requires = "discrete")]
    pub dt: f64,
}

/// `sip eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The controller.
    #[command(flatten)]
    pub controller: ControllerArgs,
    /// Evaluate on a rig's plant file (`sip identify`; the scenarios' nominal plant, and the
    /// plant `--controller lqr` is designed on). Default the paper's table.
    #[arg(long, value_name = "FILE")]
    pub plant: Option<String>,
    /// The task: `balance` (from near upright) or `swingup` (from near hanging, 15 s episodes;
    /// scenarios nominal, noise, delay, plants within +-10 %, play).
    #[arg(long, default_value = "balance", value_parser = tasks())]
    pub task: Task,
    /// Evaluate on the double pendulum (two links on the IP02's cart; its default plant, two
    /// of whose parameters are assumptions: docs/double.md): `--controller lqr` (its weights
    /// `--q` take six values, x, alpha1, alpha2 and their rates; default `10,100,100,1,1,1` and
    /// `--r 0.1`) and `--weights FILE` of double-pendulum policies (inputs `dip_state`),
    /// scenarios nominal, tap, noise, delay, play, mismatch, plants, sensing, rig, region; with
    /// `--task swingup` its swing-up policies (inputs `dip_sin_cos`) from both links hanging, on
    /// every scenario but region. `--plant FILE` sets its cart and lower link and, with an `[upper]`
    /// table, its joint and upper link. A single-pendulum policy is refused.
    #[arg(long)]
    pub double: bool,
    /// Scenario to run (repeatable). Default all of the task's: those of the balance of the single
    /// pendulum are nominal, long, tap, noise, delay, play, play-1v, mismatch, plants, sensing, rig,
    /// full, family and region; the other tasks take a subset (see `--task` and `--double`), and
    /// refuse the rest by name.
    #[arg(long = "scenario", value_name = "NAME", value_parser = scenarios())]
    pub scenarios: Vec<String>,
    /// Episodes per scenario.
    #[arg(long, default_value_t = 20, value_name = "N")]
    pub episodes: u32,
    /// Seed of the initial states and noise.
    #[arg(long, default_value_t = 0, value_name = "S")]
    pub seed: u64,
    /// Pendulum tap of the `tap` scenario, rad/s.
    #[arg(long, default_value_t = 0.5, value_name = "RAD_S", allow_hyphen_values = true)]
    pub tap: f64,
    /// Sample period of the plant and the controllers, s (a policy must have been trained at
    /// it).
    #[arg(long, default_value_t = SamplePeriod::PAPER.seconds(), value_name = "S")]
    pub dt: f64,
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
    /// Print `{"mean": M, "std": S}` (V) of the f32 inference path for this observation (six
    /// values, `X,ALPHA1,ALPHA2,XDOT,ALPHA1DOT,ALPHA2DOT`, for a double-pendulum policy).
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
    #[arg(long, default_value_t = SamplePeriod::PAPER.seconds(), value_name = "H", allow_hyphen_values = true)]
    pub dt: f64,
    /// Keep going after the pendulum falls or the cart leaves the track.
    #[arg(long)]
    pub no_termination: bool,
}

/// The flags of [`SETTINGS`], as given: each setting with its text, in table order.
#[derive(Debug, Clone, Default)]
pub struct SettingFlags(pub Vec<(&'static Setting, String)>);

impl SettingFlags {
    /// The text given for the flag `flag`, if any.
    pub fn get(&self, flag: &str) -> Option<&str> {
        self.0.iter().find(|(s, _)| s.flag == flag).map(|(_, v)| v.as_str())
    }
}

impl clap::FromArgMatches for SettingFlags {
    fn from_arg_matches(m: &clap::ArgMatches) -> Result<Self, clap::Error> {
        Ok(Self(SETTINGS.iter().filter_map(|s| m.get_one::<String>(s.flag).map(|v| (s, v.clone()))).collect()))
    }
    fn update_from_arg_matches(&mut self, m: &clap::ArgMatches) -> Result<(), clap::Error> {
        *self = Self::from_arg_matches(m)?;
        Ok(())
    }
}

impl Args for SettingFlags {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        SETTINGS.iter().fold(cmd, |cmd, s| {
            let arg = clap::Arg::new(s.flag).long(s.flag).value_name(s.value_name).help(format!(
                "{} (`{}`)",
                s.help,
                s.key_help()
            ));
            cmd.arg(match s.form {
                Form::Word(words) => arg.value_parser(PossibleValuesParser::new(words())),
                Form::Floats(_) => arg.allow_hyphen_values(true),
                Form::Value => arg.allow_negative_numbers(true),
            })
        })
    }
    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}

/// The training settings as flags (override `--config`, which overrides `--preset`). Shared by
/// `sip train`, the `train` binary and `sip sweep`. Each flag sets the `config.toml` setting
/// named in its help.
#[derive(Debug, Clone, Args, Default)]
pub struct TrainArgs {
    /// Starting point: `default` (the robust recipe), `nominal` (the previous default: the
    /// nominal plant, the one-trial criterion), `paper` (the paper's literal reading),
    /// `swingup` (the learned swing-up; the default with `--task swingup`), `family`, `double`
    /// (the double pendulum's balance; the default with `--double`) or `double-swingup` (its
    /// swing-up; the default with `--double --task swingup`).
    #[arg(long, value_parser = presets())]
    pub preset: Option<Preset>,
    /// The task: `balance` (the paper's) or `swingup` (PPO on a full-angle network, from near
    /// hanging; `task`).
    #[arg(long, value_parser = tasks())]
    pub task: Option<Task>,
    /// Train the double pendulum (a second link on the first; `pendulum = "double"`): its
    /// balance (`--preset double`, ARS), or with `--task swingup` its swing-up
    /// (`--preset double-swingup`, PPO); evaluate it with `sip eval --double`.
    #[arg(long)]
    pub double: bool,
    /// TOML file with any of the settings (snake_case names and tables, as in a run's config.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// Train around a rig's plant file (`sip identify`): its parameters are the nominal plant,
    /// each fitted one drawn within +-max(3 standard errors, 5 %) (applied after `--config`,
    /// before the other flags); a double pendulum's file (with `[upper]`) needs `--double`.
    #[arg(long, value_name = "FILE")]
    pub plant: Option<String>,
    /// The algorithm: vpg, ppo or ars (`algo`).
    #[arg(long, value_parser = algos())]
    pub algo: Option<Algo>,
    /// The settings with a flag of their own (`sip_train::train::settings::SETTINGS`).
    #[command(flatten)]
    pub settings: SettingFlags,
    /// A physical parameter of the nominal plant, `NAME=VALUE` in SI units, repeatable
    /// (`params.NAME`; e.g. `--param m=0.57 --param beq=4.3` for the cart without its weight;
    /// with `--double`, `joint_at`, `joint_mass`, `m2`, `l2`, `b2`, `tc2` are `upper.NAME`).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    /// Per-episode range of a parameter's factor, `NAME=LO,HI`, repeatable; `km_kt` draws the
    /// motor constants together (`randomize.NAME`).
    #[arg(long = "randomize", value_name = "NAME=LO,HI")]
    pub randomize: Vec<String>,
    /// No randomisation of the plant at all (clears `[randomize]` before `--randomize`).
    #[arg(long)]
    pub no_randomize: bool,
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
    /// Worker threads of ARS's parallel rollouts, 1 to 1024 (default: all cores; VPG and PPO
    /// run on one). The policy does not depend on it, only the wall time.
    #[arg(long)]
    pub threads: Option<usize>,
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
