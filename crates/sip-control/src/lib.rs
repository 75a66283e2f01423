//! # sip-control: controllers for the IP02 pendulum behind one interface
//!
//! The paper's literature review names PID, LQR and SDRE as the controllers that balance real
//! pendulums; this crate puts them beside the trained policy behind one trait, [`Controller`]
//! (observation -> volts, once per sample), which the evaluation (`sip eval`) and the real-time
//! loop (`sip deploy`) drive.
//!
//! * [`Lqr`]: `u = -K s` from the linearisation of the paper's Eq. (EOM) ([`sip_dynamics::linearize`]),
//!   continuous-time (CARE) or discrete-time at the sample period (DARE on the zero-order-hold
//!   model); solvers in [`riccati`].
//! * [`Pid`]: PID on the pendulum angle with a PD outer loop on the cart position, filtered
//!   derivatives and anti-windup.
//! * [`Sdre`]: the state-dependent Riccati equation controller on an exact state-dependent
//!   factorisation of Eq. (EOM), one CARE per call.
//! * [`NetController`]: a trained policy's mean action (the no-alloc f32 inference of
//!   `sip_policy::net`, over borrowed weights; with `std`, `sip_policy::file::NetF32` is one too).
//!
//! Every controller here is `no_std` and allocation-free. Commands are *not* saturated by the
//! controllers (except the PID, whose anti-windup needs to know its limit): the plant (the
//! simulator's `[-10, 10]` V clip) or the safety layer of the real-time loop does that.
#![no_std]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod lqr;
pub mod pid;
pub mod riccati;
pub mod sdre;
pub mod swingup;

pub use lqr::{Lqr, LqrDesign, LqrSolution, LqrWeights};
pub use pid::{Pid, PidGains};
pub use riccati::RiccatiError;
pub use sdre::Sdre;
pub use swingup::{SwingUp, SwingUpGains};

/// A feedback controller: one voltage command per sample from the observation of `N` states,
/// by default the single pendulum's `[x (m), alpha (rad), x_dot (m/s), alpha_dot (rad/s)]` (the
/// order and units of [`sip_dynamics::State`]); `N = 6` is the double pendulum's
/// `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]` ([`sip_dynamics::dip::DipState`]).
///
/// Implementations are called at a fixed sample period chosen when they are built (the PID's
/// filters and integrator depend on it); [`Controller::reset`] clears internal state before a new
/// episode. A controller may return a non-finite number for a non-finite observation; callers
/// (the simulator, the safety layer) treat that as a fault.
pub trait Controller<const N: usize = 4> {
    /// The voltage command (V) for this sample.
    fn control(&mut self, obs: &[f64; N]) -> f64;

    /// Forget integrator and filter state (call before each episode).
    fn reset(&mut self) {}
}

/// Closures `FnMut(&[f64; N]) -> f64` are controllers without internal state to reset.
impl<const N: usize, F: FnMut(&[f64; N]) -> f64> Controller<N> for F {
    fn control(&mut self, obs: &[f64; N]) -> f64 {
        self(obs)
    }
}

#[cfg(feature = "alloc")]
impl Controller for alloc::boxed::Box<dyn Controller + Send> {
    fn control(&mut self, obs: &[f64; 4]) -> f64 {
        (**self).control(obs)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
}

#[cfg(feature = "alloc")]
impl<const N: usize> Controller<N> for alloc::boxed::Box<dyn Controller<N>> {
    fn control(&mut self, obs: &[f64; N]) -> f64 {
        (**self).control(obs)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
}

/// A trained policy as a controller: the mean action of its Gaussian (deterministic), as the
/// paper deploys it, by the no-alloc f32 inference over borrowed weights (a firmware's `static`
/// arrays, [`sip_policy::net::NetRef`]).
#[derive(Debug, Clone, Copy)]
pub struct NetController<'a> {
    net: sip_policy::net::NetRef<'a>,
}

impl<'a> NetController<'a> {
    /// Wrap a network; `Err(InvalidWeights)` unless it passes [`sip_policy::net::NetRef::check`].
    pub fn new(net: sip_policy::net::NetRef<'a>) -> Result<Self, sip_policy::Error> {
        net.check()?;
        Ok(Self { net })
    }
}

/// A policy is a controller of the state its input layout reads: four states for the single
/// pendulum's layouts, six for the double pendulum's; a state of the other length gives NaN
/// (which the plant or the safety layer treats as a fault).
impl<const N: usize> Controller<N> for NetController<'_> {
    fn control(&mut self, obs: &[f64; N]) -> f64 {
        self.net.mean_action(obs) as f64
    }
}

/// The owned f32 weights of a policy are a controller too (its mean action).
#[cfg(feature = "std")]
impl<const N: usize> Controller<N> for sip_policy::file::NetF32 {
    fn control(&mut self, obs: &[f64; N]) -> f64 {
        self.as_ref().mean_action(obs) as f64
    }
}
