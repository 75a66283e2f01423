//! The weight file (feature `std`): one model, [`Network`], in the JSON of version 2; files of
//! version 1 (the paper's 4-H-2 network, written by sip before version 2) are read and converted
//! on loading, so they remain a valid format on disk.
//!
//! Version 2:
//! ```json
//! {"format": "sip-policy", "version": 2, "inputs": "state" | "sin_cos",
//!  "layers": [{"W": [[...], ...], "b": [...], "activation": "relu"}, ...,
//!             {"W": [[...], [...]], "b": [b_mean, b_std], "activation": "identity"}],
//!  "obs_scale": [...], "mean_scale": 10.0, "std_scale": 10.0, "std_floor": 0.001,
//!  "task": "balance", "sample_period_s": 0.02, "metadata": {...}}
//! ```
//! `W` of a layer is `outputs x inputs`, row-major; the network is the one of [`crate::net`].
//! `task` (`balance`, `swingup`) and `sample_period_s` (the control period the policy was
//! trained at, s) are optional: a file without them says nothing about either. `metadata` is
//! free-form (the training run).
//!
//! Version 1 (read only): `"hidden": H, "activation": "relu", "W1": [[4 numbers] x H], "b1": [H],
//! "W2": [[H], [H]], "b2": [2]` with the same `obs_scale` (4 values), scales and `metadata`: the
//! network `relu(W1 s + b1)` then `W2 . + b2` on the `state` layout.
//!
//! Loading checks everything and names what is wrong: a key given twice (JSON parsers keep one
//! of them silently; here it is an error), a key the version does not have, a missing or
//! non-finite number, a number beyond the f32 range of the inference, wrong shapes, and a
//! network whose outputs can overflow the f32 inference for states of the rig (bounded by
//! interval arithmetic over `|x| <= 1 m`, any angle within two turns, `|x_dot| <= 10 m/s`,
//! `|alpha_dot| <= 100 rad/s`; for the double pendulum's layout both links' angles and rates
//! within the same bounds). Files larger than [`MAX_FILE_BYTES`] are refused without
//! being read whole. This module only produces and parses text: writing files (atomically, or
//! to a stream) is the job of `sip_train::output`.

use crate::net::{Activation, GaussianHead, InputLayout, MAX_LAYERS, MAX_WIDTH, NetRef};
use serde_json::{Map, Value, json};
use std::io::Read;
use std::path::{Path, PathBuf};

/// The `format` string.
pub const FORMAT: &str = "sip-policy";
/// The version written.
pub const VERSION: u64 = 2;

/// Largest weight file read, bytes (16 MiB; a 4-256-2 network is ~60 kB).
pub const MAX_FILE_BYTES: u64 = 16 << 20;

/// Errors reading or writing a weight file.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The text is not JSON.
    #[error("not valid JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A field is missing or wrong; names the field.
    #[error("field `{field}`: {problem}")]
    Field {
        /// The field, e.g. `layers[0].W[3][2]`.
        field: String,
        /// What is wrong.
        problem: String,
    },
}

fn err(field: impl Into<String>, problem: impl Into<String>) -> FileError {
    FileError::Field { field: field.into(), problem: problem.into() }
}

/// Read at most `max` bytes of UTF-8 text from `path` (a larger file or an endless stream such
/// as `/dev/zero` is refused after reading that much).
pub fn read_limited(path: &Path, max: u64) -> Result<String, FileError> {
    let io = |source| FileError::Io { path: path.to_path_buf(), source };
    // Only a regular file: a FIFO without a writer would block the reader forever.
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => {}
        Ok(_) => return Err(io(std::io::Error::other("not a regular file (a directory, FIFO or device)"))),
        Err(e) => return Err(io(e)),
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path).and_then(|f| f.take(max + 1).read_to_end(&mut bytes)).map_err(io)?;
    if bytes.len() as u64 > max {
        return Err(io(std::io::Error::other(format!(
            "larger than {} bytes ({:.1} MiB): not a weight file",
            max,
            max as f64 / 1048576.0
        ))));
    }
    String::from_utf8(bytes).map_err(|_| io(std::io::Error::other("not UTF-8 text")))
}

/// A field error with the file named.
fn in_file(e: FileError, path: &Path) -> FileError {
    match e {
        FileError::Field { field, problem } => {
            FileError::Field { field, problem: format!("{problem} (in {})", path.display()) }
        }
        other => other,
    }
}

/// JSON text as a [`Value`], refusing a key given twice in one object (naming it).
pub fn parse_strict(text: &str) -> Result<Value, FileError> {
    use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};

    struct Strict(Value);
    struct V;

    impl<'de> Visitor<'de> for V {
        type Value = Strict;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("JSON")
        }
        fn visit_bool<E>(self, v: bool) -> Result<Strict, E> {
            Ok(Strict(Value::Bool(v)))
        }
        fn visit_i64<E>(self, v: i64) -> Result<Strict, E> {
            Ok(Strict(v.into()))
        }
        fn visit_u64<E>(self, v: u64) -> Result<Strict, E> {
            Ok(Strict(v.into()))
        }
        fn visit_f64<E: de::Error>(self, v: f64) -> Result<Strict, E> {
            serde_json::Number::from_f64(v).map(|n| Strict(Value::Number(n))).ok_or_else(|| E::custom("not finite"))
        }
        fn visit_str<E>(self, v: &str) -> Result<Strict, E> {
            Ok(Strict(Value::String(v.to_string())))
        }
        fn visit_string<E>(self, v: String) -> Result<Strict, E> {
            Ok(Strict(Value::String(v)))
        }
        fn visit_unit<E>(self) -> Result<Strict, E> {
            Ok(Strict(Value::Null))
        }
        fn visit_none<E>(self) -> Result<Strict, E> {
            Ok(Strict(Value::Null))
        }
        fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Strict, D::Error> {
            d.deserialize_any(V)
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Strict, A::Error> {
            let mut v = Vec::new();
            while let Some(Strict(x)) = a.next_element()? {
                v.push(x);
            }
            Ok(Strict(Value::Array(v)))
        }
        fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Strict, A::Error> {
            let mut m = Map::new();
            while let Some(k) = a.next_key::<String>()? {
                let Strict(v) = a.next_value()?;
                if m.contains_key(&k) {
                    return Err(de::Error::custom(format!("the key `{k}` is given twice")));
                }
                m.insert(k, v);
            }
            Ok(Strict(Value::Object(m)))
        }
    }

    impl<'de> serde::Deserialize<'de> for Strict {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            d.deserialize_any(V)
        }
    }

    let mut de = serde_json::Deserializer::from_str(text);
    let Strict(v) = serde::Deserialize::deserialize(&mut de)?;
    de.end()?;
    Ok(v)
}

/// A number that the f32 inference can represent: finite, and within `+-f32::MAX` (a value
/// beyond it would become infinite when the weights are rounded to f32).
fn number(v: &Value, field: &str) -> Result<f64, FileError> {
    let x = v.as_f64().ok_or_else(|| err(field, "expected a number"))?;
    if !x.is_finite() {
        return Err(err(field, "not a finite number"));
    }
    if !(x as f32).is_finite() {
        return Err(err(field, format!("{x:e} is beyond the f32 range of the inference (|v| <= {:e})", f32::MAX)));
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

fn matrix(v: &Value, field: &str, rows: usize, cols: usize) -> Result<Vec<Vec<f64>>, FileError> {
    let a = v.as_array().ok_or_else(|| err(field, "expected an array of rows"))?;
    if a.len() != rows {
        return Err(err(field, format!("expected {rows} rows, got {}", a.len())));
    }
    a.iter().enumerate().map(|(i, r)| vector(r, &format!("{field}[{i}]"), cols)).collect()
}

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

/// A policy as the weight file holds it (f64): the network, its input layout and feature
/// scales, the Gaussian head, and what it was trained for. [`Network::to_f32`] gives the
/// deployed inference.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    /// Input layout.
    pub inputs: InputLayout,
    /// Layers, first to last (2 outputs, identity).
    pub layers: Vec<Dense>,
    /// Multiplies each feature (one per feature of `inputs`).
    pub obs_scale: Vec<f64>,
    /// The Gaussian head.
    pub head: GaussianHead,
    /// The task it was trained for (`balance`, `swingup`), when known.
    pub task: Option<String>,
    /// The control period it was trained at, s, when known.
    pub sample_period_s: Option<f64>,
    /// Free-form metadata.
    pub metadata: Map<String, Value>,
}

/// The keys of a version-2 file.
const V2_KEYS: [&str; 11] = [
    "format",
    "version",
    "inputs",
    "layers",
    "obs_scale",
    "mean_scale",
    "std_scale",
    "std_floor",
    "task",
    "sample_period_s",
    "metadata",
];

/// The keys of a version-1 file.
const V1_KEYS: [&str; 13] = [
    "format",
    "version",
    "hidden",
    "activation",
    "obs_scale",
    "mean_scale",
    "std_scale",
    "std_floor",
    "W1",
    "b1",
    "W2",
    "b2",
    "metadata",
];

/// The rig's states over which the outputs must stay finite (see the module docs).
const STATE_BOUNDS: [f64; 4] = [1.0, 4.0 * std::f64::consts::PI, 10.0, 100.0];

impl Network {
    /// Layer widths, inputs first.
    pub fn widths(&self) -> Vec<usize> {
        let mut w = vec![self.inputs.len()];
        w.extend(self.layers.iter().map(|l| l.b.len()));
        w
    }

    /// Parse and validate a weight file of either version; every error names its field.
    pub fn from_json(text: &str) -> Result<Self, FileError> {
        let v = parse_strict(text)?;
        let o = v.as_object().ok_or_else(|| err("(top level)", "expected a JSON object"))?;
        match o.get("format").ok_or_else(|| err("format", "missing"))?.as_str() {
            Some(FORMAT) => {}
            Some(other) => return Err(err("format", format!("expected \"{FORMAT}\", got \"{other}\""))),
            None => return Err(err("format", "expected a string")),
        }
        let version = o.get("version").ok_or_else(|| err("version", "missing"))?;
        let net = match version.as_u64() {
            Some(1) => Self::from_v1(o)?,
            Some(2) => Self::from_v2(o)?,
            _ => return Err(err("version", format!("expected 1 or 2, got {version}"))),
        };
        net.check_range()?;
        Ok(net)
    }

    fn unknown_keys(o: &Map<String, Value>, known: &[&str], version: u64) -> Result<(), FileError> {
        match o.keys().find(|k| !known.contains(&k.as_str())) {
            Some(k) => Err(err(k.as_str(), format!("is not a key of a version-{version} weight file"))),
            None => Ok(()),
        }
    }

    fn head_of(o: &Map<String, Value>) -> Result<GaussianHead, FileError> {
        let get = |k: &str| o.get(k).ok_or_else(|| err(k, "missing"));
        let head = GaussianHead {
            mean_scale: number(get("mean_scale")?, "mean_scale")?,
            std_scale: number(get("std_scale")?, "std_scale")?,
            std_floor: number(get("std_floor")?, "std_floor")?,
        };
        if head.mean_scale <= 0.0 {
            return Err(err("mean_scale", "must be > 0"));
        }
        if head.std_scale <= 0.0 {
            return Err(err("std_scale", "must be > 0"));
        }
        if head.std_floor < 0.0 {
            return Err(err("std_floor", "must be >= 0"));
        }
        Ok(head)
    }

    fn metadata_of(o: &Map<String, Value>) -> Result<Map<String, Value>, FileError> {
        match o.get("metadata") {
            None | Some(Value::Null) => Ok(Map::new()),
            Some(Value::Object(m)) => Ok(m.clone()),
            Some(_) => Err(err("metadata", "expected an object")),
        }
    }

    /// A version-1 file (the paper's 4-H-2 network) as the one model.
    fn from_v1(o: &Map<String, Value>) -> Result<Self, FileError> {
        Self::unknown_keys(o, &V1_KEYS, 1)?;
        let get = |k: &str| o.get(k).ok_or_else(|| err(k, "missing"));
        let h = get("hidden")?
            .as_u64()
            .filter(|h| (1..=MAX_WIDTH as u64).contains(h))
            .ok_or_else(|| err("hidden", format!("expected an integer in 1..={MAX_WIDTH}")))? as usize;
        match get("activation")?.as_str() {
            Some("relu") => {}
            other => return Err(err("activation", format!("only \"relu\" is supported, got {other:?}"))),
        }
        let obs_scale = vector(get("obs_scale")?, "obs_scale", 4)?;
        let head = Self::head_of(o)?;
        let w1 = matrix(get("W1")?, "W1", h, 4)?;
        let b1 = vector(get("b1")?, "b1", h)?;
        let w2 = matrix(get("W2")?, "W2", 2, h)?;
        let b2 = vector(get("b2")?, "b2", 2)?;
        Ok(Self {
            inputs: InputLayout::State,
            layers: vec![
                Dense { w: w1, b: b1, activation: Activation::Relu },
                Dense { w: w2, b: b2, activation: Activation::Identity },
            ],
            obs_scale,
            head,
            task: None,
            sample_period_s: None,
            metadata: Self::metadata_of(o)?,
        })
    }

    fn from_v2(o: &Map<String, Value>) -> Result<Self, FileError> {
        Self::unknown_keys(o, &V2_KEYS, 2)?;
        let get = |k: &str| o.get(k).ok_or_else(|| err(k, "missing"));
        let inputs = get("inputs")?.as_str().and_then(InputLayout::from_name).ok_or_else(|| {
            let names: Vec<String> = InputLayout::ALL.iter().map(|l| format!("\"{}\"", l.name())).collect();
            err("inputs", format!("expected one of {}", names.join(", ")))
        })?;
        let layers_v = get("layers")?.as_array().ok_or_else(|| err("layers", "expected an array"))?;
        if layers_v.is_empty() || layers_v.len() > MAX_LAYERS {
            return Err(err("layers", format!("expected 1 to {MAX_LAYERS} layers, got {}", layers_v.len())));
        }
        let mut n_in = inputs.len();
        let mut layers = Vec::with_capacity(layers_v.len());
        for (l, lv) in layers_v.iter().enumerate() {
            let f = |k: &str| format!("layers[{l}].{k}");
            let lo = lv.as_object().ok_or_else(|| err(format!("layers[{l}]"), "expected an object"))?;
            if let Some(k) = lo.keys().find(|k| !["W", "b", "activation"].contains(&k.as_str())) {
                return Err(err(f(k), "is not a key of a layer (W, b, activation)"));
            }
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
            let w = matrix(lo.get("W").ok_or_else(|| err(f("W"), "missing"))?, &f("W"), n_out, n_in)?;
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
        let task = match o.get("task") {
            None | Some(Value::Null) => None,
            Some(Value::String(t)) if !t.is_empty() && t.len() <= 64 => Some(t.clone()),
            Some(_) => return Err(err("task", "expected the name of a task (e.g. \"balance\")")),
        };
        let sample_period_s = match o.get("sample_period_s") {
            None | Some(Value::Null) => None,
            Some(v) => {
                let p = number(v, "sample_period_s")?;
                if !(p > 0.0 && p <= 1.0) {
                    return Err(err("sample_period_s", "must be in (0, 1] s"));
                }
                Some(p)
            }
        };
        Ok(Self {
            inputs,
            layers,
            obs_scale,
            head: Self::head_of(o)?,
            task,
            sample_period_s,
            metadata: Self::metadata_of(o)?,
        })
    }

    /// Refuse a network whose outputs can overflow the f32 inference (module docs): interval
    /// bounds layer by layer, then through the head.
    fn check_range(&self) -> Result<(), FileError> {
        let limit = f32::MAX as f64 / 16.0;
        let s = STATE_BOUNDS;
        let (mut lo, mut hi): (Vec<f64>, Vec<f64>) = match self.inputs {
            InputLayout::State => (s.iter().map(|v| -v).collect(), s.to_vec()),
            InputLayout::SinCos => (vec![-s[0], -1.0, -1.0, -s[2], -s[3]], vec![s[0], 1.0, 1.0, s[2], s[3]]),
            // Both links as the pendulum: [x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot].
            InputLayout::DipState => {
                let d = [s[0], s[1], s[1], s[2], s[3], s[3]];
                (d.iter().map(|v| -v).collect(), d.to_vec())
            }
            InputLayout::DipSinCos => (
                vec![-s[0], -1.0, -1.0, -1.0, -1.0, -s[2], -s[3], -s[3]],
                vec![s[0], 1.0, 1.0, 1.0, 1.0, s[2], s[3], s[3]],
            ),
        };
        for ((l, h), k) in lo.iter_mut().zip(hi.iter_mut()).zip(&self.obs_scale) {
            let (a, b) = (*l * k, *h * k);
            (*l, *h) = (a.min(b), a.max(b));
        }
        for (i, layer) in self.layers.iter().enumerate() {
            let mut nlo = Vec::with_capacity(layer.b.len());
            let mut nhi = Vec::with_capacity(layer.b.len());
            for (row, b) in layer.w.iter().zip(&layer.b) {
                let (mut a, mut z) = (*b, *b);
                for ((w, l), h) in row.iter().zip(&lo).zip(&hi) {
                    a += (w * l).min(w * h);
                    z += (w * l).max(w * h);
                }
                if !(a.is_finite() && z.is_finite() && a.abs() <= limit && z.abs() <= limit) {
                    return Err(err(
                        format!("layers[{i}]"),
                        "its outputs can overflow the f32 inference for states of the rig (weights too large)",
                    ));
                }
                let (a, z) = match layer.activation {
                    Activation::Relu => (a.max(0.0), z.max(0.0)),
                    Activation::Tanh => (a.tanh(), z.tanh()),
                    Activation::Identity => (a, z),
                };
                nlo.push(a);
                nhi.push(z);
            }
            (lo, hi) = (nlo, nhi);
        }
        let bound = |v: f64, k: f64| (v.abs() * k).is_finite() && v.abs() * k <= limit;
        if !(bound(lo[0], self.head.mean_scale) && bound(hi[0], self.head.mean_scale)) {
            return Err(err("mean_scale", "the mean can overflow the f32 inference for states of the rig"));
        }
        if !(bound(hi[1].max(0.0) + 1.0, self.head.std_scale)) {
            return Err(err("std_scale", "the std can overflow the f32 inference for states of the rig"));
        }
        Ok(())
    }

    /// Read and validate a weight file of either version (at most [`MAX_FILE_BYTES`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, FileError> {
        let path = path.as_ref();
        let text = read_limited(path, MAX_FILE_BYTES)?;
        Self::from_json(&text).map_err(|e| in_file(e, path))
    }

    /// The JSON text of version 2 (pretty-printed, shortest round-trip numbers).
    pub fn to_json(&self) -> String {
        let layers: Vec<Value> =
            self.layers.iter().map(|l| json!({"W": l.w, "b": l.b, "activation": l.activation.name()})).collect();
        let mut v = json!({
            "format": FORMAT,
            "version": VERSION,
            "inputs": self.inputs.name(),
            "layers": layers,
            "obs_scale": self.obs_scale,
            "mean_scale": self.head.mean_scale,
            "std_scale": self.head.std_scale,
            "std_floor": self.head.std_floor,
        });
        if let Some(t) = &self.task {
            v["task"] = json!(t);
        }
        if let Some(p) = self.sample_period_s {
            v["sample_period_s"] = json!(p);
        }
        v["metadata"] = Value::Object(self.metadata.clone());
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
            mean_scale: self.head.mean_scale as f32,
            std_scale: self.head.std_scale as f32,
            std_floor: self.head.std_floor as f32,
        }
    }

    /// A short description: `4-64-2 (relu, identity), inputs state`.
    pub fn describe(&self) -> String {
        let widths: Vec<String> = self.widths().iter().map(|w| w.to_string()).collect();
        let acts: Vec<&str> = self.layers.iter().map(|l| l.activation.name()).collect();
        format!("{} ({}), inputs {}", widths.join("-"), acts.join(", "), self.inputs.name())
    }
}

/// A network's f32 weights, owned; [`NetF32::as_ref`] runs them.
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
