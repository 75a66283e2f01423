//! The controllers an evaluation or a deployment can run, built by name: the trained policy of
//! a weight file, and the classical baselines of `sip-control`.

use crate::Error;
use sip_control::{Controller, Lqr, LqrDesign, LqrWeights, Pid, PidGains, Sdre, SwingUp, SwingUpGains};
use sip_dynamics::{Params, SamplePeriod};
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
