//! The one inference of every policy: a dense network of any depth (up to [`MAX_LAYERS`]
//! layers, each at most [`MAX_WIDTH`] wide) with declared activations and a declared input
//! layout, then the Gaussian head; f32, `no_std`, no allocation, over borrowed weights (a
//! firmware keeps them in `static` arrays).
//!
//! ```text
//! f      = features(s) .* obs_scale         the input layout's features of the state s
//! h_l    = act_l(W_l h_{l-1} + b_l)         l = 1..L, h_0 = f; the last layer has 2 outputs
//! mean   = h_L[0] * mean_scale              (V)
//! std    = softplus(h_L[1]) * std_scale + std_floor   (V), softplus(z) = ln(1 + e^z)
//! ```
//!
//! Input layouts ([`InputLayout`]): `state` = `[x, alpha, x_dot, alpha_dot]`, `sin_cos` =
//! `[x, sin alpha, cos alpha, x_dot, alpha_dot]` (continuous over the whole circle, for the
//! swing-up).
//!
//! ## The order of the sums
//! Every number is the same on every machine: Rust never contracts `a * b + c` into a fused
//! multiply-add, and the order of each sum is fixed. A unit of a layer with fewer than
//! [`LANES`] inputs sums from its bias, input after input: `((b + w0 x0) + w1 x1) + ...`. A unit
//! of a wider layer sums its products in [`LANES`] partial sums (lane `l` takes inputs `l`,
//! `l + 8`, ...), adds them by a fixed pairwise tree and then the bias, so the loop vectorises.
//! (The paper's 4-H-2 network thus gives the bits of the earlier `Policy<H>` inference.)

use crate::Error;

/// Widest layer the inference holds, units.
pub const MAX_WIDTH: usize = 256;
/// Most layers (hidden and output) the inference runs.
pub const MAX_LAYERS: usize = 8;
/// The activation buffers' size for a network no wider than this (every preset's).
const NARROW: usize = 64;
/// Partial sums of a unit with [`LANES`] or more inputs (see the module docs).
pub const LANES: usize = 8;

/// `ln(1 + e^z)`, computed stably as `max(z, 0) + ln(1 + e^-|z|)`.
#[inline]
pub fn softplus(z: f32) -> f32 {
    let a = if z < 0.0 { -z } else { z };
    (if z > 0.0 { z } else { 0.0 }) + libm::log1pf(libm::expf(-a))
}

/// f64 [`softplus`] (its `exp` and `log1p` are [`crate::math`]'s: `libm`'s bits, branch-free,
/// so that the training head's loops over samples vectorise).
#[inline(always)]
pub fn softplus_f64(z: f64) -> f64 {
    let a = if z < 0.0 { -z } else { z };
    (if z > 0.0 { z } else { 0.0 }) + crate::math::log1p(crate::math::exp(-a))
}

/// A layer's activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// `max(0, v)`.
    Relu,
    /// `tanh(v)`.
    Tanh,
    /// `v` (the output layer's).
    Identity,
}

impl Activation {
    /// Every activation.
    pub const ALL: [Activation; 3] = [Activation::Relu, Activation::Tanh, Activation::Identity];

    /// `relu`, `tanh` or `identity`.
    pub const fn name(self) -> &'static str {
        match self {
            Activation::Relu => "relu",
            Activation::Tanh => "tanh",
            Activation::Identity => "identity",
        }
    }

    /// Inverse of [`Activation::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == s)
    }

    /// [`Activation::apply`] on every element, the choice made once.
    #[inline(always)]
    fn apply_all(self, v: &mut [f32]) {
        match self {
            Activation::Relu => v.iter_mut().for_each(|v| *v = Activation::Relu.apply(*v)),
            Activation::Tanh => v.iter_mut().for_each(|v| *v = libm::tanhf(*v)),
            Activation::Identity => {}
        }
    }

    #[inline(always)]
    fn apply(self, v: f32) -> f32 {
        match self {
            Activation::Relu => {
                if v > 0.0 {
                    v
                } else {
                    0.0
                }
            }
            Activation::Tanh => libm::tanhf(v),
            Activation::Identity => v,
        }
    }
}

/// The most features of any [`InputLayout`] (the double pendulum's `dip_sin_cos`, 8).
pub const MAX_FEATURES: usize = 8;

/// What the network sees of the plant's state: the single pendulum's `[x, alpha, x_dot,
/// alpha_dot]` ([`InputLayout::State`], [`InputLayout::SinCos`]) or the double pendulum's
/// `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]` ([`InputLayout::DipState`],
/// [`InputLayout::DipSinCos`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputLayout {
    /// `[x, alpha, x_dot, alpha_dot]` (m, rad, m/s, rad/s): the paper's.
    State,
    /// `[x, sin alpha, cos alpha, x_dot, alpha_dot]`: continuous over the whole circle.
    SinCos,
    /// The double pendulum's state as it is, `[x, alpha1, alpha2, x_dot, alpha1_dot,
    /// alpha2_dot]` (m, rad, rad, m/s, rad/s, rad/s).
    DipState,
    /// The double pendulum's state with each link's angle as its sine and cosine, `[x,
    /// sin alpha1, cos alpha1, sin alpha2, cos alpha2, x_dot, alpha1_dot, alpha2_dot]`:
    /// continuous over both links' whole circles (the double swing-up's).
    DipSinCos,
}

impl InputLayout {
    /// Every layout.
    pub const ALL: [InputLayout; 4] =
        [InputLayout::State, InputLayout::SinCos, InputLayout::DipState, InputLayout::DipSinCos];

    /// `state`, `sin_cos`, `dip_state` or `dip_sin_cos`.
    pub const fn name(self) -> &'static str {
        match self {
            InputLayout::State => "state",
            InputLayout::SinCos => "sin_cos",
            InputLayout::DipState => "dip_state",
            InputLayout::DipSinCos => "dip_sin_cos",
        }
    }

    /// Inverse of [`InputLayout::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.name() == s)
    }

    /// Number of features.
    pub const fn len(self) -> usize {
        match self {
            InputLayout::State => 4,
            InputLayout::SinCos => 5,
            InputLayout::DipState => 6,
            InputLayout::DipSinCos => 8,
        }
    }

    /// Length of the state the features are computed from: 4 for the single pendulum's
    /// layouts, 6 for the double pendulum's.
    pub const fn state_len(self) -> usize {
        match self {
            InputLayout::State | InputLayout::SinCos => 4,
            InputLayout::DipState | InputLayout::DipSinCos => 6,
        }
    }

    /// `single` or `double`: the plant whose state the layout reads.
    pub const fn plant(self) -> &'static str {
        match self {
            InputLayout::State | InputLayout::SinCos => "single",
            InputLayout::DipState | InputLayout::DipSinCos => "double",
        }
    }

    /// Never empty.
    pub const fn is_empty(self) -> bool {
        false
    }

    /// The features of the plant's state `s` in f64 (the angle's sine and cosine by `libm`, the
    /// same bits everywhere), into `out[..len()]`. A state of another length than
    /// [`InputLayout::state_len`] gives NaN features (no panic).
    #[inline]
    pub fn features_f64(self, s: &[f64], out: &mut [f64]) {
        let n = self.len();
        if s.len() != self.state_len() || out.len() < n {
            out.iter_mut().take(n).for_each(|o| *o = f64::NAN);
            return;
        }
        match self {
            InputLayout::State => out[..4].copy_from_slice(&s[..4]),
            InputLayout::DipState => out[..6].copy_from_slice(&s[..6]),
            InputLayout::SinCos => {
                out[..5].copy_from_slice(&[s[0], libm::sin(s[1]), libm::cos(s[1]), s[2], s[3]]);
            }
            InputLayout::DipSinCos => out[..8].copy_from_slice(&[
                s[0],
                libm::sin(s[1]),
                libm::cos(s[1]),
                libm::sin(s[2]),
                libm::cos(s[2]),
                s[3],
                s[4],
                s[5],
            ]),
        }
    }

    /// [`InputLayout::features_f64`] rounded to f32, into `out[..len()]`.
    #[inline]
    pub fn features(self, s: &[f64], out: &mut [f32]) {
        let mut f = [0.0f64; MAX_FEATURES];
        self.features_f64(s, &mut f);
        for (o, v) in out.iter_mut().zip(&f[..self.len()]) {
            *o = *v as f32;
        }
    }
}

/// The Gaussian head's settings (saved in the weight file): the mean and standard deviation of
/// the action from the last layer's two outputs `o`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussianHead {
    /// Multiplies `o0` to give the mean, V (> 0). The paper's network: 1.
    pub mean_scale: f64,
    /// Multiplies `softplus(o1)` to give the standard deviation, V (> 0). The paper's: 1.
    pub std_scale: f64,
    /// Added to the standard deviation so that it never reaches 0, V (>= 0). Default 1e-3.
    pub std_floor: f64,
}

impl GaussianHead {
    /// The paper's literal network: raw outputs (and the 1e-3 V std floor).
    pub const PAPER: GaussianHead = GaussianHead { mean_scale: 1.0, std_scale: 1.0, std_floor: 1e-3 };

    /// Outputs in units of `volts` (e.g. 10 V: mean and std scaled by the voltage limit).
    pub const fn volts(volts: f64) -> Self {
        Self { mean_scale: volts, std_scale: volts, std_floor: 1e-3 }
    }

    /// Scales finite and > 0, the floor finite and >= 0.
    pub fn is_valid(&self) -> bool {
        self.mean_scale.is_finite()
            && self.mean_scale > 0.0
            && self.std_scale.is_finite()
            && self.std_scale > 0.0
            && self.std_floor.is_finite()
            && self.std_floor >= 0.0
    }

    /// `(mean, std)` for the outputs `o`, V (f64).
    #[inline(always)]
    pub fn distribution(&self, o: [f64; 2]) -> (f64, f64) {
        (o[0] * self.mean_scale, softplus_f64(o[1]) * self.std_scale + self.std_floor)
    }
}

impl Default for GaussianHead {
    fn default() -> Self {
        Self::PAPER
    }
}

/// A network over borrowed f32 slices: layer `l` maps `widths[l]` to `widths[l + 1]` units;
/// `weights` holds every layer's matrix row-major (`widths[l + 1]` rows of `widths[l]`), one
/// after the other, and `biases` every layer's bias. No allocation; [`NetRef::check`] first.
///
/// A `NetRef<'static>` can be a `static` (what `sip export --format rust` writes).
#[derive(Debug, Clone, Copy)]
pub struct NetRef<'a> {
    /// The input layout (`widths[0]` is its length).
    pub inputs: InputLayout,
    /// Layer widths, inputs first, 2 last.
    pub widths: &'a [usize],
    /// One activation per layer (the last is `Identity`).
    pub activations: &'a [Activation],
    /// Every weight, layer after layer, row-major.
    pub weights: &'a [f32],
    /// Every bias, layer after layer.
    pub biases: &'a [f32],
    /// Multiplies each feature, `widths[0]` values.
    pub obs_scale: &'a [f32],
    /// Mean scale, V.
    pub mean_scale: f32,
    /// Std scale, V.
    pub std_scale: f32,
    /// Std floor, V.
    pub std_floor: f32,
}

/// `((a0 + a4) + (a2 + a6)) + ((a1 + a5) + (a3 + a7))`.
#[inline(always)]
fn tree_sum(a: &[f32; LANES]) -> f32 {
    ((a[0] + a[4]) + (a[2] + a[6])) + ((a[1] + a[5]) + (a[3] + a[7]))
}

/// A layer of `K < LANES` inputs into `out` (as many units as `out` holds): each unit's sum in
/// [`unit`]'s order (its bias, then input after input), with `K` fixed so that the compiler
/// computes several units at once; the same bits as [`unit`] unit by unit.
#[inline(always)]
fn narrow_layer<const K: usize>(w: &[f32], bias: &[f32], x: &[f32], out: &mut [f32], act: Activation) {
    let Some(x) = x.first_chunk::<K>() else {
        out.fill(f32::NAN);
        return;
    };
    let (rows, _) = w.as_chunks::<K>();
    for ((o, row), b0) in out.iter_mut().zip(rows).zip(bias) {
        let mut acc = *b0;
        for i in 0..K {
            acc += row[i] * x[i];
        }
        *o = acc;
    }
    act.apply_all(out);
}

/// One layer, `out[j] = act(unit(bias[j], row j of w, x))`, each unit's sum in the order of the
/// module docs.
#[inline(always)]
fn layer(w: &[f32], bias: &[f32], x: &[f32], out: &mut [f32], act: Activation) {
    match x.len() {
        1 => narrow_layer::<1>(w, bias, x, out, act),
        2 => narrow_layer::<2>(w, bias, x, out, act),
        3 => narrow_layer::<3>(w, bias, x, out, act),
        4 => narrow_layer::<4>(w, bias, x, out, act),
        5 => narrow_layer::<5>(w, bias, x, out, act),
        6 => narrow_layer::<6>(w, bias, x, out, act),
        7 => narrow_layer::<7>(w, bias, x, out, act),
        n => {
            // Four units at a time where there are partial sums (their chains of additions
            // interleaved, each unit's own order unchanged), then one by one.
            let four = if n >= LANES { out.len() / 4 * 4 } else { 0 };
            let (out4, rest) = out.split_at_mut(four);
            for ((o, rows), b) in
                out4.as_chunks_mut::<4>().0.iter_mut().zip(w.chunks_exact(4 * n)).zip(bias.chunks_exact(4))
            {
                *o = units::<4>(b, rows, x);
            }
            for ((o, row), b0) in rest.iter_mut().zip(w[four * n..].chunks_exact(n)).zip(&bias[four..]) {
                *o = unit(*b0, row, x);
            }
            act.apply_all(out);
        }
    }
}

/// One unit's pre-activation: `b + w . x` in the order of the module docs.
#[inline(always)]
fn unit(b: f32, w: &[f32], x: &[f32]) -> f32 {
    if w.len() < LANES {
        let mut acc = b;
        for (w, x) in w.iter().zip(x) {
            acc += w * x;
        }
        acc
    } else {
        let mut acc = [0.0f32; LANES];
        let (wc, wr) = w.as_chunks::<LANES>();
        let (xc, xr) = x[..w.len()].as_chunks::<LANES>();
        for (w, x) in wc.iter().zip(xc) {
            for l in 0..LANES {
                acc[l] += w[l] * x[l];
            }
        }
        for (l, (w, x)) in wr.iter().zip(xr).enumerate() {
            acc[l] += w * x;
        }
        b + tree_sum(&acc)
    }
}

/// [`unit`] of `U` consecutive units (`rows`: their `U` rows of `x.len() >= LANES` weights),
/// their partial sums advanced side by side: each unit's bits are [`unit`]'s.
#[inline(always)]
fn units<const U: usize>(b: &[f32], rows: &[f32], x: &[f32]) -> [f32; U] {
    let n = x.len();
    let mut acc = [[0.0f32; LANES]; U];
    let full = n / LANES * LANES;
    for c in (0..full).step_by(LANES) {
        let xc = &x[c..c + LANES];
        for (u, acc) in acc.iter_mut().enumerate() {
            let wc = &rows[u * n + c..u * n + c + LANES];
            for l in 0..LANES {
                acc[l] += wc[l] * xc[l];
            }
        }
    }
    let mut out = [0.0f32; U];
    for (u, (o, a)) in out.iter_mut().zip(&mut acc).enumerate() {
        for (l, (w, x)) in rows[u * n + full..(u + 1) * n].iter().zip(&x[full..]).enumerate() {
            a[l] += w * x;
        }
        *o = b[u] + tree_sum(a);
    }
    out
}

impl NetRef<'_> {
    /// Check the shapes and numbers: `InvalidWeights` unless every slice has its length, every
    /// width is within [`MAX_WIDTH`] and the depth within [`MAX_LAYERS`], the last layer has 2
    /// outputs and no activation, and every number is finite (scales positive, floor >= 0).
    pub fn check(&self) -> Result<(), Error> {
        let w = self.widths;
        let layers = w.len().saturating_sub(1);
        let ok_shape = w.len() >= 2
            && layers <= MAX_LAYERS
            && w[0] == self.inputs.len()
            && w.iter().all(|&n| (1..=MAX_WIDTH).contains(&n))
            && w[layers] == 2
            && self.activations.len() == layers
            && self.activations.last() == Some(&Activation::Identity)
            && self.obs_scale.len() == w[0]
            && self.weights.len() == w.windows(2).map(|p| p[0] * p[1]).sum::<usize>()
            && self.biases.len() == w[1..].iter().sum::<usize>();
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        let ok_numbers = finite(self.weights)
            && finite(self.biases)
            && finite(self.obs_scale)
            && self.mean_scale.is_finite()
            && self.mean_scale > 0.0
            && self.std_scale.is_finite()
            && self.std_scale > 0.0
            && self.std_floor.is_finite()
            && self.std_floor >= 0.0;
        if ok_shape && ok_numbers { Ok(()) } else { Err(Error::InvalidWeights) }
    }

    /// The last layer's two outputs for the state `s` (the network must pass [`NetRef::check`];
    /// otherwise the result is unspecified, NaN where a slice is short, but no panic occurs). A
    /// state whose length is not the layout's [`InputLayout::state_len`] gives NaN.
    pub fn raw_outputs(&self, s: &[f64]) -> [f32; 2] {
        // With the training kernels (feature `train`), compiled for the widest vector unit too
        // (the same operations in the same order: the same bits).
        #[cfg(feature = "train")]
        {
            crate::dispatch::widest! {
                fn outputs(net: &NetRef<'_>, s: &[f64]) -> [f32; 2] {
                    net.outputs(s)
                }
            }
            outputs(self, s)
        }
        #[cfg(not(feature = "train"))]
        self.outputs(s)
    }

    /// [`NetRef::raw_outputs`] on the vector unit of the caller's build.
    #[inline(always)]
    fn outputs(&self, s: &[f64]) -> [f32; 2] {
        // A state of the other plant: NaN outputs (a ReLU would turn NaN features into zeros).
        if s.len() != self.inputs.state_len() {
            return [f32::NAN; 2];
        }
        // Buffers of the network's own size where it is narrow (zeroing two of MAX_WIDTH for a
        // 64-unit network cost a tenth of a validation's instructions).
        let widest = self.widths.iter().copied().max().unwrap_or(0).max(self.inputs.len());
        if widest <= NARROW { self.forward::<NARROW>(s) } else { self.forward::<MAX_WIDTH>(s) }
    }

    /// [`NetRef::raw_outputs`] with activation buffers of `W` units (a layer wider is NaN).
    #[inline(always)]
    fn forward<const W: usize>(&self, s: &[f64]) -> [f32; 2] {
        // Two activation buffers, the layers writing into one from the other in turn (the
        // references swap, not the buffers' contents).
        let (mut buf_a, mut buf_b) = ([0.0f32; W], [0.0f32; W]);
        let (mut a, mut b) = (&mut buf_a, &mut buf_b);
        let n0 = self.inputs.len();
        let Some(first) = a.get_mut(..n0) else { return [f32::NAN; 2] };
        self.inputs.features(s, first);
        for (v, k) in a[..n0].iter_mut().zip(self.obs_scale) {
            *v *= *k;
        }
        let (mut wi, mut bi) = (0usize, 0usize);
        for (l, act) in self.activations.iter().enumerate() {
            let (n_in, n_out) = match (self.widths.get(l), self.widths.get(l + 1)) {
                (Some(&i), Some(&o)) if (1..=W).contains(&i) && o <= W => (i, o),
                _ => return [f32::NAN; 2],
            };
            let (Some(w), Some(bias)) = (self.weights.get(wi..wi + n_in * n_out), self.biases.get(bi..bi + n_out))
            else {
                return [f32::NAN; 2];
            };
            layer(w, bias, &a[..n_in], &mut b[..n_out], *act);
            wi += n_in * n_out;
            bi += n_out;
            core::mem::swap(&mut a, &mut b);
        }
        [a[0], a[1]]
    }

    /// The deterministic action for deployment: the mean, V (not clipped; the plant or the
    /// safety layer clips). A non-finite state gives NaN; [`NetRef::try_mean_action`] errs.
    #[inline]
    pub fn mean_action(&self, s: &[f64]) -> f32 {
        self.raw_outputs(s)[0] * self.mean_scale
    }

    /// [`NetRef::mean_action`], rejecting a non-finite state.
    /// A state of another length than the layout's is [`Error::HiddenSizeMismatch`].
    pub fn try_mean_action(&self, s: &[f64]) -> Result<f32, Error> {
        self.check_state(s)?;
        Ok(self.mean_action(s))
    }

    fn check_state(&self, s: &[f64]) -> Result<(), Error> {
        if s.len() != self.inputs.state_len() {
            Err(Error::HiddenSizeMismatch)
        } else if s.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(Error::NonFiniteInput)
        }
    }

    /// `(mean, std)` of the action distribution, V.
    #[inline]
    pub fn distribution(&self, s: &[f64]) -> (f32, f32) {
        let o = self.raw_outputs(s);
        (o[0] * self.mean_scale, softplus(o[1]) * self.std_scale + self.std_floor)
    }

    /// [`NetRef::distribution`], rejecting a non-finite state.
    pub fn try_distribution(&self, s: &[f64]) -> Result<(f32, f32), Error> {
        self.check_state(s)?;
        Ok(self.distribution(s))
    }

    /// A sample `mean + std * z`, `z ~ N(0, 1)` from `rng`, V (not clipped).
    pub fn sample<R: rand::Rng + ?Sized>(&self, s: &[f64], rng: &mut R) -> f32 {
        let (m, sd) = self.distribution(s);
        let z: f32 = rng.sample(rand_distr::StandardNormal);
        m + sd * z
    }
}
