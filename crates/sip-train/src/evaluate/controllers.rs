//! The controllers an evaluation or a deployment can run, built by name: the trained policy of
//! a weight file, and the classical baselines of `sip-control`.

use crate::Error;
use sip_control::{Controller, Lqr, LqrDesign, LqrWeights, Pid, PidGains, Sdre, SwingUp, SwingUpGains};
use sip_dynamics::{Params, Pendulum, SamplePeriod, Task};
use sip_policy::file::{NetF32, Network};

/// A boxed controller, as the runner and the real-time loop take it.
pub type BoxedController = Box<dyn Controller + Send>;

/// The classical baselines by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Classical {
    /// The discrete LQR (DARE on the zero-order-hold model at the sample period).
    Lqr,
    /// The cascaded PID with its default gains.
    Pid,
    /// The SDRE controller.
    Sdre,
    /// The energy swing-up with the discrete LQR's catch (the self-erecting pendulum).
    SwingUp,
}

impl Classical {
    /// Every baseline.
    pub const ALL: [Classical; 4] = [Classical::Lqr, Classical::Pid, Classical::Sdre, Classical::SwingUp];

    /// `lqr`, `pid`, `sdre` or `swingup`.
    pub const fn name(self) -> &'static str {
        match self {
            Classical::Lqr => "lqr",
            Classical::Pid => "pid",
            Classical::Sdre => "sdre",
            Classical::SwingUp => "swingup",
        }
    }

    /// Inverse of [`Classical::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == s)
    }

    /// The controller's label in reports: its name, with the LQR weights where they are not
    /// Quanser's (every baseline but the PID designs with them).
    pub fn label(self, weights: &LqrWeights) -> String {
        if *weights == LqrWeights::QUANSER || self == Classical::Pid {
            self.name().to_string()
        } else {
            format!("{} (Q {:?}, R {})", self.name(), weights.q, weights.r)
        }
    }

    /// The controller for `params` sampled every `dt` seconds; LQR and SDRE use `weights`
    /// (Quanser's by default).
    pub fn build(self, params: &Params, dt: SamplePeriod, weights: &LqrWeights) -> Result<BoxedController, Error> {
        let design = |e: sip_control::RiccatiError| Error::config(self.name(), e.to_string());
        Ok(match self {
            Classical::Lqr => Box::new(Lqr::new(params, weights, LqrDesign::Discrete { dt }).map_err(design)?),
            Classical::Pid => {
                Box::new(Pid::new(PidGains::default(), dt).map_err(|f| Error::config("pid", format!("invalid `{f}`")))?)
            }
            Classical::Sdre => Box::new(Sdre::new(params, weights).map_err(design)?),
            Classical::SwingUp => {
                let lqr = Lqr::new(params, weights, LqrDesign::Discrete { dt }).map_err(design)?;
                Box::new(SwingUp::new(params, lqr, SwingUpGains::default()))
            }
        })
    }
}

/// Whether the double pendulum's LQR can run `task`: it is a balance design, so its swing-up is
/// refused, saying what runs it.
pub fn check_dip_lqr(task: Task) -> Result<(), String> {
    match task {
        Task::Balance => Ok(()),
        Task::SwingUp => Err("the double pendulum's LQR is a balance design (it holds both links near upright); the \
             double pendulum's swing-up takes a policy trained by `sip train --double --task swingup`"
            .into()),
    }
}

/// The double pendulum's discrete LQR's label in reports, its weights named.
pub fn dip_lqr_label(weights: &LqrWeights<6>) -> String {
    format!("lqr (double pendulum, Q {:?}, R {})", weights.q, weights.r)
}

/// The trained policy of a weight file as a controller: its mean action, by the f32 no-alloc
/// inference that is deployed.
pub fn policy_controller(net: &Network) -> Result<BoxedController, Error> {
    Ok(Box::new(deployed(net)?))
}

/// The f32 no-alloc inference of a weight file, its layers checked: the policy as it is
/// deployed, a controller of either plant's state.
pub fn deployed(net: &Network) -> Result<NetF32, Error> {
    let f = net.to_f32();
    f.as_ref().check().map_err(|e| Error::config("layers", e.to_string()))?;
    Ok(f)
}

/// The task a weight file was trained for (its `task`, or the `"task"` of the metadata that
/// files from before the field carry): `None` when the file does not say (files from
/// elsewhere, or from before the swing-up).
pub fn trained_task(w: &Network) -> Option<Task> {
    w.task.as_deref().or_else(|| w.metadata.get("task").and_then(|t| t.as_str())).and_then(Task::from_name)
}

/// Whether a policy can run `pendulum`'s `task`: a policy of the other pendulum is refused,
/// naming what it sees; a swing-up needs the full angles (the sin/cos layouts), and a policy
/// trained for one task is refused for the other.
pub fn check_policy(w: &Network, pendulum: Pendulum, task: Task) -> Result<(), String> {
    match pendulum {
        Pendulum::Single => check_single(w, task),
        Pendulum::Double => check_double(w, task),
    }
}

/// [`check_policy`] for the single pendulum.
fn check_single(w: &Network, task: Task) -> Result<(), String> {
    if w.inputs.plant() == "double" {
        return Err(format!(
            "a double-pendulum policy (inputs \"{}\": x, alpha1, alpha2 and their rates); this run is the single \
             pendulum's: run it with --double (`sip eval --double`, `sip deploy --double`)",
            w.inputs.name()
        ));
    }
    let full_circle = w.inputs == sip_policy::net::InputLayout::SinCos;
    match (task, trained_task(w)) {
        (Task::SwingUp, _) if !full_circle => {
            Err("a policy that sees [x, alpha, x_dot, alpha_dot] (inputs \"state\") is a balance policy and \
             cannot swing up; a swing-up policy sees the sin/cos layout (inputs \"sin_cos\"), or use --controller swingup"
                .into())
        }
        (Task::Balance, Some(Task::SwingUp)) => Err("this policy was trained for the swing-up (its metadata says \
             task \"swingup\"): run it with --task swingup, or train a balance policy"
            .into()),
        (Task::SwingUp, Some(Task::Balance)) => Err("this policy was trained to balance (its metadata says task \
             \"balance\"): run it with --task balance, or train one with `sip train --task swingup`"
            .into()),
        _ => Ok(()),
    }
}

/// Whether a double-pendulum policy can run `task`, as [`check_single`] for the single: a
/// single-pendulum policy is refused, a swing-up needs both links' full angles (inputs
/// `dip_sin_cos`), and a policy trained for one task is refused for the other.
fn check_double(w: &Network, task: Task) -> Result<(), String> {
    if w.inputs.plant() != "double" {
        return Err(format!(
            "a single-pendulum policy (its {} inputs are \"{}\", task {}); the double pendulum's policies see its six \
             states (inputs \"dip_state\" or \"dip_sin_cos\"): run it without --double",
            w.inputs.len(),
            w.inputs.name(),
            w.task.as_deref().unwrap_or("unrecorded"),
        ));
    }
    let full_circle = w.inputs == sip_policy::net::InputLayout::DipSinCos;
    match (task, trained_task(w)) {
        (Task::SwingUp, _) if !full_circle => Err("a policy that sees both links' angles as they are (inputs \
             \"dip_state\") is a balance policy and cannot swing up; a double swing-up policy sees their sines and \
             cosines (inputs \"dip_sin_cos\", `sip train --double --task swingup`)"
            .into()),
        (Task::Balance, Some(Task::SwingUp)) => Err("this policy was trained for the double pendulum's swing-up (its \
             task is \"swingup\"): run it with --task swingup"
            .into()),
        (Task::SwingUp, Some(Task::Balance)) => Err("this policy was trained to balance the double pendulum (its \
             task is \"balance\"): run it with --task balance, or train one with `sip train --double --task swingup`"
            .into()),
        _ => Ok(()),
    }
}

/// Whether a policy runs at the period it was trained at (files that do not record a period,
/// from before the field or from elsewhere, are taken at their word: any period).
pub fn check_rate(w: &Network, dt: SamplePeriod) -> Result<(), String> {
    match w.sample_period_s.map(SamplePeriod::from_seconds) {
        Some(Ok(trained)) if !trained.agrees(dt) => {
            Err(format!("the policy was trained at a sample period of {trained}, this run's is {dt}"))
        }
        Some(Err(_)) => Err(format!("its sample_period_s {:?} is not a period in [1e-6, 1] s", w.sample_period_s)),
        _ => Ok(()),
    }
}

/// A policy's label in reports: `policy NAME`, and "(its training did not pass its gate)"
/// where its metadata says so.
pub fn policy_label(name: &str, w: &Network) -> String {
    let failed = w.metadata.get("training").and_then(|t| t.get("success")).and_then(|s| s.as_bool()) == Some(false);
    if failed { format!("policy {name} (its training did not pass its gate)") } else { format!("policy {name}") }
}
