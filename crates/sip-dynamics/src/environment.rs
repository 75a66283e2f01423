//! What every environment of this crate is to a controller in closed loop, whatever its plant:
//! [`Environment`], `N` observed states in, one voltage out. The single pendulum's [`Env`]
//! (`N = 4`) and the double pendulum's [`DipEnv`] (`N = 6`) are both one, so that one episode
//! runner (`sip_train::evaluate::run_episode`) drives either.

use crate::Result;
use crate::dip::DipState;
use crate::dip_env::DipEnv;
use crate::env::Env;
use crate::eom::State;
use crate::period::SamplePeriod;

/// One step as a closed loop sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition<S, const N: usize> {
    /// What the controller observes next, in the state's order.
    pub obs: [f64; N],
    /// The true state after the step.
    pub state: S,
    /// The voltage applied during the step (clipped; after any delay), V.
    pub voltage: f64,
    /// The episode failed in this step.
    pub terminated: bool,
}

/// An environment of `N` observed states driven by a voltage: what every environment of this
/// crate is to a controller in closed loop, whatever its plant. [`Env`] (`N = 4`) and
/// [`DipEnv`] (`N = 6`) are both one, so that one episode runner
/// (`sip_train::evaluate::run_episode`) drives either.
pub trait Environment<const N: usize> {
    /// The plant's true state.
    type State: Copy;

    /// Start an episode at `initial` (the true state), or at a draw of the reset distribution
    /// when `None`; returns the first observation. Errors: a non-finite `initial`.
    fn begin(&mut self, initial: Option<Self::State>) -> Result<[f64; N]>;

    /// The true state now.
    fn true_state(&self) -> Self::State;

    /// Apply `volts` for one step. Errors as the environment's own `step`.
    fn advance(&mut self, volts: f64) -> Result<Transition<Self::State, N>>;

    /// The sample period.
    fn period(&self) -> SamplePeriod;

    /// The voltage limit, V.
    fn voltage_limit(&self) -> f64;
}

/// Both environments' impls: the same five lines over their own state type.
macro_rules! environment {
    ($env:ty, $state:ty, $n:literal) => {
        impl Environment<$n> for $env {
            type State = $state;

            fn begin(&mut self, initial: Option<$state>) -> Result<[f64; $n]> {
                Ok(match initial {
                    Some(s) => self.reset_to(s)?,
                    None => self.reset(None),
                }
                .to_array())
            }

            fn true_state(&self) -> $state {
                self.state()
            }

            #[inline]
            fn advance(&mut self, volts: f64) -> Result<Transition<$state, $n>> {
                let st = self.step(volts)?;
                Ok(Transition {
                    obs: st.obs.to_array(),
                    state: st.state,
                    voltage: st.voltage,
                    terminated: st.terminated,
                })
            }

            fn period(&self) -> SamplePeriod {
                self.config().dt
            }

            fn voltage_limit(&self) -> f64 {
                self.config().voltage_limit
            }
        }
    };
}

environment!(Env, State, 4);
environment!(DipEnv, DipState, 6);
