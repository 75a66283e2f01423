//! The value network of actor-critic training (feature `train`): `V(s) = w2 . relu(W1 s + b1) + b2`,
//! a 4-H-1 MLP in f64 with its parameters in one flat vector, its squared-error loss and the
//! exact gradient by manual backprop, and its JSON file (`format: "sip-value"`, saved beside a
//! run's policy; not needed to deploy the policy).
//!
//! Layout of `theta`: `W1` (H x 4, row-major) at `[0, 4H)`, `b1` at `[4H, 5H)`, `w2` at
//! `[5H, 6H)`, `b2` at `6H`.

use crate::Error;
use crate::init::InitScheme;
use crate::kernel::{Layer, backward1, forward1};
use rand::Rng;

/// The value network.
#[derive(Debug, Clone, PartialEq)]
pub struct ValueNet {
    hidden: usize,
    /// All parameters, in the layout of the module docs.
    pub theta: Vec<f64>,
}

/// Reusable buffers of [`ValueNet::loss_and_grad`].
#[derive(Debug, Clone, Default)]
pub struct ValueWorkspace {
    d: Vec<[f64; 1]>,
}

impl ValueNet {
    /// A freshly initialised network with `hidden` ReLU units (the output layer starts at zero,
    /// so that the first values are 0).
    pub fn init<R: Rng + ?Sized>(hidden: usize, scheme: InitScheme, rng: &mut R) -> Self {
        let h = hidden;
        let mut theta = vec![0.0; 6 * h + 1];
        let (wb, bb) = scheme.bounds(4, h);
        for (i, v) in theta[..5 * h].iter_mut().enumerate() {
            let u: f64 = rng.random();
            *v = if i < 4 * h { wb } else { bb } * (2.0 * u - 1.0);
        }
        Self { hidden, theta }
    }

    /// A network from its parameters (`theta` of length `6 H + 1`).
    pub fn from_theta(hidden: usize, theta: Vec<f64>) -> Result<Self, Error> {
        if hidden == 0 || theta.len() != 6 * hidden + 1 {
            return Err(Error::HiddenSizeMismatch);
        }
        if !theta.iter().all(|v| v.is_finite()) {
            return Err(Error::InvalidWeights);
        }
        Ok(Self { hidden, theta })
    }

    /// Hidden units.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// Number of parameters, `6 H + 1`.
    pub fn num_params(&self) -> usize {
        self.theta.len()
    }

    #[inline]
    fn unit(&self, j: usize, s: &[f64; 4]) -> f64 {
        let w = &self.theta[4 * j..4 * j + 4];
        let z = self.theta[4 * self.hidden + j] + w[0] * s[0] + w[1] * s[1] + w[2] * s[2] + w[3] * s[3];
        if z > 0.0 { z } else { 0.0 }
    }

    /// `V(s)`.
    pub fn value(&self, s: &[f64; 4]) -> f64 {
        let h = self.hidden;
        let w2 = &self.theta[5 * h..6 * h];
        let mut v = self.theta[6 * h];
        for (j, w) in w2.iter().enumerate() {
            v += w * self.unit(j, s);
        }
        v
    }

    /// `V(s)` of a batch, into `out` (resized to `obs.len()`): the same bits as
    /// [`ValueNet::value`] of each, many samples side by side.
    pub fn values(&self, obs: &[[f64; 4]], out: &mut Vec<f64>, ws: &mut ValueWorkspace) {
        let h = self.hidden;
        let t = &self.theta;
        ws.d.clear();
        ws.d.resize(obs.len(), [0.0]);
        forward1(Layer { w1: &t[..4 * h], b1: &t[4 * h..5 * h] }, obs, &t[5 * h..6 * h], t[6 * h], &mut ws.d);
        out.clear();
        out.extend(ws.d.iter().map(|d| d[0]));
    }

    /// `L = (1/N) sum_t 1/2 (V(s_t) - R_t)^2` and its gradient (into `grad`, layout of `theta`).
    pub fn loss_and_grad(
        &self,
        obs: &[[f64; 4]],
        targets: &[f64],
        grad: &mut [f64],
        ws: &mut ValueWorkspace,
    ) -> Result<f64, Error> {
        let n = obs.len();
        let h = self.hidden;
        if targets.len() != n || grad.len() != self.theta.len() {
            return Err(Error::HiddenSizeMismatch);
        }
        let inv_n = 1.0 / n.max(1) as f64;
        let t = &self.theta;
        let layer = Layer { w1: &t[..4 * h], b1: &t[4 * h..5 * h] };
        let w2 = &t[5 * h..6 * h];
        ws.d.clear();
        ws.d.resize(n, [0.0]);
        let mut loss = 0.0;
        forward1(layer, obs, w2, t[6 * h], &mut ws.d);
        for (d, r) in ws.d.iter_mut().zip(targets) {
            let e = d[0] - r;
            loss += 0.5 * e * e * inv_n;
            *d = [e * inv_n];
        }
        let (gw1, rest) = grad.split_at_mut(4 * h);
        let (gb1, rest) = rest.split_at_mut(h);
        let (gw2, gb2) = rest.split_at_mut(h);
        let mut b2 = [0.0];
        backward1(layer, obs, &ws.d, w2, gw1, gb1, gw2, &mut b2);
        gb2[0] = b2[0];
        if !loss.is_finite() {
            return Err(Error::NonFiniteInput);
        }
        Ok(loss)
    }
}

#[cfg(feature = "std")]
mod file {
    use super::ValueNet;
    use crate::file::FileError;
    use serde_json::{Value, json};

    /// The `format` string of a value-network file.
    pub const FORMAT: &str = "sip-value";

    impl ValueNet {
        /// The JSON text of the value network: its parameters and the observation
        /// normalisation it was trained with (`(s - obs_mean) / obs_std`).
        pub fn to_json(&self, obs_mean: [f64; 4], obs_std: [f64; 4]) -> String {
            let h = self.hidden;
            let t = &self.theta;
            let w1: Vec<&[f64]> = t[..4 * h].chunks_exact(4).collect();
            let v = json!({
                "format": FORMAT,
                "version": 1,
                "hidden": h,
                "activation": "relu",
                "obs_mean": obs_mean,
                "obs_std": obs_std,
                "W1": w1,
                "b1": &t[4 * h..5 * h],
                "w2": &t[5 * h..6 * h],
                "b2": t[6 * h],
            });
            serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
        }

        /// Parse [`ValueNet::to_json`]: the network and its normalisation.
        pub fn from_json(text: &str) -> Result<(Self, [f64; 4], [f64; 4]), FileError> {
            let err = |f: &str, p: &str| FileError::Field { field: f.into(), problem: p.into() };
            let v: Value = serde_json::from_str(text)?;
            if v["format"] != FORMAT {
                return Err(err("format", "expected \"sip-value\""));
            }
            let h = v["hidden"]
                .as_u64()
                .filter(|h| (1..=1 << 16).contains(h))
                .ok_or_else(|| err("hidden", "expected a positive integer"))? as usize;
            let nums = |f: &str, n: usize| -> Result<Vec<f64>, FileError> {
                let a = v[f].as_array().ok_or_else(|| err(f, "expected an array"))?;
                let flat: Vec<f64> = a
                    .iter()
                    .flat_map(|x| match x {
                        Value::Array(r) => r.iter().map(|y| y.as_f64()).collect::<Vec<_>>(),
                        other => vec![other.as_f64()],
                    })
                    .collect::<Option<Vec<f64>>>()
                    .ok_or_else(|| err(f, "expected numbers"))?;
                if flat.len() != n || !flat.iter().all(|x| x.is_finite()) {
                    return Err(err(f, "wrong length or not finite"));
                }
                Ok(flat)
            };
            let mut theta = nums("W1", 4 * h)?;
            theta.extend(nums("b1", h)?);
            theta.extend(nums("w2", h)?);
            theta.push(v["b2"].as_f64().filter(|x| x.is_finite()).ok_or_else(|| err("b2", "expected a number"))?);
            let four = |f: &str| -> Result<[f64; 4], FileError> {
                let x = nums(f, 4)?;
                Ok([x[0], x[1], x[2], x[3]])
            };
            let net = ValueNet::from_theta(h, theta).map_err(|_| err("W1", "invalid"))?;
            Ok((net, four("obs_mean")?, four("obs_std")?))
        }
    }
}
