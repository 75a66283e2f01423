//! Deeper policies: weight file version 2. Any number of dense layers (up to [`MAX_LAYERS`],
//! each at most [`MAX_WIDTH`] wide) with declared activations, and a declared input layout, so
//! that a policy trained elsewhere (Stable-Baselines3's two-layer tanh `MlpPolicy`) or one that
//! sees the full angle (the swing-up) runs here.
//!
//! ```text
//! f      = features(s) .* obs_scale         the input layout's features of s = [x, alpha, x_dot, alpha_dot]
//! h_l    = act_l(W_l h_{l-1} + b_l)         l = 1..L, h_0 = f; the last layer has 2 outputs
//! mean   = h_L[0] * mean_scale              (V)
//! std    = softplus(h_L[1]) * std_scale + std_floor   (V)
//! ```
//!
//! Input layouts ([`InputLayout`]): `state` = `[x, alpha, x_dot, alpha_dot]` (version 1's),
//! `sin_cos` = `[x, sin alpha, cos alpha, x_dot, alpha_dot]` (continuous over the whole circle,
//! for the swing-up).
//!
//! [`NetRef`] is the no_std, allocation-free f32 inference over borrowed slices (a firmware keeps
//! the weights in `static` arrays); with `std`, [`Network`] is the f64 weight file (parsed and
//! validated field by field, version 1 files convert with [`Network::from_v1`]) and [`NetF32`]
//! owns the rounded weights behind a [`NetRef`].

use crate::Error;

/// Widest layer the inference holds, units.
pub const MAX_WIDTH: usize = 256;
/// Most layers (hidden and output) the inference runs.
pub const MAX_LAYERS: usize = 8;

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
        [Activation::Relu, Activation::Tanh, Activation::Identity].into_iter().find(|a| a.name() == s)
    }

    #[inline]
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

/// What the network sees of the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputLayout {
    /// `[x, alpha, x_dot, alpha_dot]` (m, rad, m/s, rad/s), as version 1.
    State,
    /// `[x, sin alpha, cos alpha, x_dot, alpha_dot]`: continuous over the whole circle.
    SinCos,
}

impl InputLayout {
    /// `state` or `sin_cos`.
    pub const fn name(self) -> &'static str {
        match self {
            InputLayout::State => "state",
            InputLayout::SinCos => "sin_cos",
        }
    }

    /// Inverse of [`InputLayout::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        [InputLayout::State, InputLayout::SinCos].into_iter().find(|l| l.name() == s)
    }

    /// Number of features.
    pub const fn len(self) -> usize {
        match self {
            InputLayout::State => 4,
            InputLayout::SinCos => 5,
        }
    }

    /// Never empty.
    pub const fn is_empty(self) -> bool {
        false
    }

    /// The features of `s = [x, alpha, x_dot, alpha_dot]` into `out[..len()]`.
    pub fn features(self, s: [f64; 4], out: &mut [f32]) {
        match self {
            InputLayout::State => {
                for (o, v) in out.iter_mut().zip(s) {
                    *o = v as f32;
                }
            }
            InputLayout::SinCos => {
                let f = [s[0], libm::sin(s[1]), libm::cos(s[1]), s[2], s[3]];
                for (o, v) in out.iter_mut().zip(f) {
                    *o = v as f32;
                }
            }
        }
    }
}

/// A network over borrowed f32 slices: layer `l` maps `widths[l]` to `widths[l + 1]` units;
/// `weights` holds every layer's matrix row-major (`widths[l + 1]` rows of `widths[l]`), one
/// after the other, and `biases` every layer's bias. No allocation; [`NetRef::check`] first.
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
    /// otherwise the result is unspecified but no panic occurs).
    pub fn raw_outputs(&self, s: [f64; 4]) -> [f32; 2] {
        let mut a = [0.0f32; MAX_WIDTH];
        let mut b = [0.0f32; MAX_WIDTH];
        let n0 = self.widths.first().copied().unwrap_or(0).min(MAX_WIDTH);
        self.inputs.features(s, &mut a[..n0]);
        for (v, k) in a[..n0].iter_mut().zip(self.obs_scale) {
            *v *= *k;
        }
        let (mut wi, mut bi) = (0usize, 0usize);
        for (l, act) in self.activations.iter().enumerate() {
            let (n_in, n_out) = match (self.widths.get(l), self.widths.get(l + 1)) {
                (Some(&i), Some(&o)) if i <= MAX_WIDTH && o <= MAX_WIDTH => (i, o),
                _ => return [f32::NAN; 2],
            };
            for (j, out) in b[..n_out].iter_mut().enumerate() {
                let row = self.weights.get(wi + j * n_in..wi + (j + 1) * n_in).unwrap_or(&[]);
                let mut acc = self.biases.get(bi + j).copied().unwrap_or(f32::NAN);
                for (w, x) in row.iter().zip(&a[..n_in]) {
                    acc += w * x;
                }
                *out = act.apply(acc);
            }
            wi += n_in * n_out;
            bi += n_out;
            core::mem::swap(&mut a, &mut b);
        }
        [a[0], a[1]]
    }

    /// The deterministic action (the mean), V.
    pub fn mean_action(&self, s: [f64; 4]) -> f32 {
        self.raw_outputs(s)[0] * self.mean_scale
    }

    /// `(mean, std)` of the action distribution, V.
    pub fn distribution(&self, s: [f64; 4]) -> (f32, f32) {
        let o = self.raw_outputs(s);
        (o[0] * self.mean_scale, crate::softplus(o[1]) * self.std_scale + self.std_floor)
    }
}

#[cfg(feature = "std")]
pub use file::{Dense, NetF32, Network};

#[cfg(feature = "std")]
mod file {
    use super::{Activation, InputLayout, MAX_LAYERS, MAX_WIDTH, NetRef};
    use crate::file::{FORMAT, FileError, Weights};
    use serde_json::{Map, Value, json};

    /// The version of the deeper weight file.
    pub const VERSION_2: u64 = 2;

    /// One dense layer (f64, as in the file).
    #[derive(Debug, Clone, PartialEq)]
    pub struct Dense {
        /// Rows of inputs: `out x in`.
        pub w: Vec<Vec<f64>>,
        /// `out` biases.
        pub b: Vec<f64>,
        /// Activation.
        pub activation: Activation,
    }

    /// A version-2 weight file:
    ///
    /// ```json
    /// {"format": "sip-policy", "version": 2, "inputs": "state" | "sin_cos",
    ///  "layers": [{"W": [[...]], "b": [...], "activation": "tanh"}, ..., {"W": [[...], [...]], "b": [m, s], "activation": "identity"}],
    ///  "obs_scale": [...], "mean_scale": 10.0, "std_scale": 1.0, "std_floor": 0.001, "metadata": {...}}
    /// ```
    #[derive(Debug, Clone, PartialEq)]
    pub struct Network {
        /// Input layout.
        pub inputs: InputLayout,
        /// Layers, first to last (2 outputs, identity).
        pub layers: Vec<Dense>,
        /// Multiplies each feature.
        pub obs_scale: Vec<f64>,
        /// Mean scale, V (> 0).
        pub mean_scale: f64,
        /// Std scale, V (> 0).
        pub std_scale: f64,
        /// Std floor, V (>= 0).
        pub std_floor: f64,
        /// Free-form metadata.
        pub metadata: Map<String, Value>,
    }

    fn err(field: impl Into<String>, problem: impl Into<String>) -> FileError {
        FileError::Field { field: field.into(), problem: problem.into() }
    }

    fn number(v: &Value, field: &str) -> Result<f64, FileError> {
        let x = v.as_f64().ok_or_else(|| err(field, "expected a number"))?;
        if !x.is_finite() {
            return Err(err(field, "not a finite number"));
        }
        if !(x as f32).is_finite() {
            return Err(err(field, format!("{x:e} is beyond the f32 range of the inference")));
        }
        Ok(x)
    }

    fn vector(v: &Value, field: &str, len: usize) -> Result<Vec<f64>, FileError> {
        let a = v.as_array().ok_or_else(|| err(field, "expected an array"))?;
        if a.len() != len {
            return Err(err(field, format!("expected {len} numbers, got {}", a.len())));
        }
        a.iter().enumerate().map(|(i, x)| number(x, &format!("{field}[{i}]"))).collect()
    }

    impl Network {
        /// The version-1 policy as a version-2 network (one ReLU hidden layer, the state
        /// layout).
        pub fn from_v1(w: &Weights) -> Self {
            Self {
                inputs: InputLayout::State,
                layers: vec![
                    Dense {
                        w: w.w1.iter().map(|r| r.to_vec()).collect(),
                        b: w.b1.clone(),
                        activation: Activation::Relu,
                    },
                    Dense { w: w.w2.to_vec(), b: w.b2.to_vec(), activation: Activation::Identity },
                ],
                obs_scale: w.scaling.obs_scale.to_vec(),
                mean_scale: w.scaling.mean_scale,
                std_scale: w.scaling.std_scale,
                std_floor: w.scaling.std_floor,
                metadata: w.metadata.clone(),
            }
        }

        /// Layer widths, inputs first.
        pub fn widths(&self) -> Vec<usize> {
            let mut w = vec![self.inputs.len()];
            w.extend(self.layers.iter().map(|l| l.b.len()));
            w
        }

        /// Parse and validate version-2 JSON text; every error names its field.
        pub fn from_json(text: &str) -> Result<Self, FileError> {
            let v: Value = serde_json::from_str(text)?;
            let o = v.as_object().ok_or_else(|| err("(top level)", "expected a JSON object"))?;
            let get = |k: &str| o.get(k).ok_or_else(|| err(k, "missing"));
            if get("format")?.as_str() != Some(FORMAT) {
                return Err(err("format", format!("expected \"{FORMAT}\"")));
            }
            if get("version")?.as_u64() != Some(VERSION_2) {
                return Err(err("version", format!("expected {VERSION_2} (a deeper network)")));
            }
            let inputs = get("inputs")?
                .as_str()
                .and_then(InputLayout::from_name)
                .ok_or_else(|| err("inputs", "expected \"state\" or \"sin_cos\""))?;
            let layers_v = get("layers")?.as_array().ok_or_else(|| err("layers", "expected an array"))?;
            if layers_v.is_empty() || layers_v.len() > MAX_LAYERS {
                return Err(err("layers", format!("expected 1 to {MAX_LAYERS} layers, got {}", layers_v.len())));
            }
            let mut n_in = inputs.len();
            let mut layers = Vec::with_capacity(layers_v.len());
            for (l, lv) in layers_v.iter().enumerate() {
                let f = |k: &str| format!("layers[{l}].{k}");
                let lo = lv.as_object().ok_or_else(|| err(format!("layers[{l}]"), "expected an object"))?;
                let b_v = lo.get("b").ok_or_else(|| err(f("b"), "missing"))?;
                let n_out = b_v.as_array().map(|a| a.len()).ok_or_else(|| err(f("b"), "expected an array"))?;
                if !(1..=MAX_WIDTH).contains(&n_out) {
                    return Err(err(f("b"), format!("expected 1 to {MAX_WIDTH} units, got {n_out}")));
                }
                let last = l + 1 == layers_v.len();
                if last && n_out != 2 {
                    return Err(err(f("b"), format!("the last layer has 2 outputs (mean, std), got {n_out}")));
                }
                let b = vector(b_v, &f("b"), n_out)?;
                let w_v = lo.get("W").ok_or_else(|| err(f("W"), "missing"))?;
                let rows = w_v.as_array().ok_or_else(|| err(f("W"), "expected an array of rows"))?;
                if rows.len() != n_out {
                    return Err(err(f("W"), format!("expected {n_out} rows, got {}", rows.len())));
                }
                let w = rows
                    .iter()
                    .enumerate()
                    .map(|(i, r)| vector(r, &format!("layers[{l}].W[{i}]"), n_in))
                    .collect::<Result<Vec<_>, _>>()?;
                let activation = lo
                    .get("activation")
                    .and_then(|a| a.as_str())
                    .and_then(Activation::from_name)
                    .ok_or_else(|| err(f("activation"), "expected \"relu\", \"tanh\" or \"identity\""))?;
                if last && activation != Activation::Identity {
                    return Err(err(f("activation"), "the last layer's is \"identity\""));
                }
                layers.push(Dense { w, b, activation });
                n_in = n_out;
            }
            let obs_scale = vector(get("obs_scale")?, "obs_scale", inputs.len())?;
            let mean_scale = number(get("mean_scale")?, "mean_scale")?;
            let std_scale = number(get("std_scale")?, "std_scale")?;
            let std_floor = number(get("std_floor")?, "std_floor")?;
            if mean_scale <= 0.0 {
                return Err(err("mean_scale", "must be > 0"));
            }
            if std_scale <= 0.0 {
                return Err(err("std_scale", "must be > 0"));
            }
            if std_floor < 0.0 {
                return Err(err("std_floor", "must be >= 0"));
            }
            let metadata = match o.get("metadata") {
                None | Some(Value::Null) => Map::new(),
                Some(Value::Object(m)) => m.clone(),
                Some(_) => return Err(err("metadata", "expected an object")),
            };
            Ok(Self { inputs, layers, obs_scale, mean_scale, std_scale, std_floor, metadata })
        }

        /// The JSON text (pretty-printed, shortest round-trip numbers).
        pub fn to_json(&self) -> String {
            let layers: Vec<Value> =
                self.layers.iter().map(|l| json!({"W": l.w, "b": l.b, "activation": l.activation.name()})).collect();
            let v = json!({
                "format": FORMAT,
                "version": VERSION_2,
                "inputs": self.inputs.name(),
                "layers": layers,
                "obs_scale": self.obs_scale,
                "mean_scale": self.mean_scale,
                "std_scale": self.std_scale,
                "std_floor": self.std_floor,
                "metadata": self.metadata,
            });
            let mut s = serde_json::to_string_pretty(&v).unwrap_or_default();
            s.push('\n');
            s
        }

        /// The f32 inference network (weights rounded to f32).
        pub fn to_f32(&self) -> NetF32 {
            let f = |v: &[f64]| v.iter().map(|x| *x as f32).collect::<Vec<f32>>();
            NetF32 {
                inputs: self.inputs,
                widths: self.widths(),
                activations: self.layers.iter().map(|l| l.activation).collect(),
                weights: self.layers.iter().flat_map(|l| l.w.iter().flatten().map(|x| *x as f32)).collect(),
                biases: self.layers.iter().flat_map(|l| l.b.iter().map(|x| *x as f32)).collect(),
                obs_scale: f(&self.obs_scale),
                mean_scale: self.mean_scale as f32,
                std_scale: self.std_scale as f32,
                std_floor: self.std_floor as f32,
            }
        }
    }

    /// A version-2 network's f32 weights, owned; [`NetF32::as_ref`] runs them.
    #[derive(Debug, Clone, PartialEq)]
    pub struct NetF32 {
        /// Input layout.
        pub inputs: InputLayout,
        /// Layer widths, inputs first.
        pub widths: Vec<usize>,
        /// Activations, one per layer.
        pub activations: Vec<Activation>,
        /// Weights, layer after layer, row-major.
        pub weights: Vec<f32>,
        /// Biases, layer after layer.
        pub biases: Vec<f32>,
        /// Feature scales.
        pub obs_scale: Vec<f32>,
        /// Mean scale, V.
        pub mean_scale: f32,
        /// Std scale, V.
        pub std_scale: f32,
        /// Std floor, V.
        pub std_floor: f32,
    }

    impl NetF32 {
        /// The borrowed inference view.
        pub fn as_ref(&self) -> NetRef<'_> {
            NetRef {
                inputs: self.inputs,
                widths: &self.widths,
                activations: &self.activations,
                weights: &self.weights,
                biases: &self.biases,
                obs_scale: &self.obs_scale,
                mean_scale: self.mean_scale,
                std_scale: self.std_scale,
                std_floor: self.std_floor,
            }
        }
    }
}
