//! Adam (feature `train`), the optimiser of every gradient algorithm.

use crate::Error;
use crate::kernel::AdamStep;
use crate::mlp::{Scalar, all_finite};

/// Adam (Kingma & Ba), as in Keras and PyTorch:
/// `m = b1 m + (1 - b1) g`, `v = b2 v + (1 - b2) g^2`,
/// `theta -= lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam<T: Scalar = f64> {
    /// Learning rate. Default 0.01 (the paper's).
    pub lr: f64,
    /// First-moment decay. Default 0.9.
    pub beta1: f64,
    /// Second-moment decay. Default 0.999.
    pub beta2: f64,
    /// Denominator epsilon. Default 1e-8.
    pub eps: f64,
    m: Vec<T>,
    v: Vec<T>,
    t: u64,
}

impl<T: Scalar> Adam<T> {
    /// Adam for `n` parameters with the given learning rate and the default betas and epsilon.
    pub fn new(n: usize, lr: f64) -> Self {
        Self { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, m: vec![T::ZERO; n], v: vec![T::ZERO; n], t: 0 }
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// Forget the moments (e.g. after re-initialising the network).
    pub fn reset(&mut self) {
        self.m.iter_mut().for_each(|x| *x = T::ZERO);
        self.v.iter_mut().for_each(|x| *x = T::ZERO);
        self.t = 0;
    }

    /// One update of `theta` with gradient `grad` (lengths must equal `n`; else
    /// [`Error::HiddenSizeMismatch`]; a non-finite gradient is rejected with
    /// [`Error::NonFiniteInput`] and nothing changes).
    pub fn step(&mut self, theta: &mut [T], grad: &[T]) -> Result<(), Error> {
        if theta.len() != self.m.len() || grad.len() != self.m.len() {
            return Err(Error::HiddenSizeMismatch);
        }
        if !all_finite(grad) {
            return Err(Error::NonFiniteInput);
        }
        self.t += 1;
        let bc1 = 1.0 - libm::pow(self.beta1, self.t as f64);
        let bc2 = 1.0 - libm::pow(self.beta2, self.t as f64);
        let step = AdamStep { beta1: self.beta1, beta2: self.beta2, bc1, bc2, lr: self.lr, eps: self.eps };
        T::adam(theta, grad, &mut self.m, &mut self.v, step);
        Ok(())
    }
}
