//! The versioned JSON weight file (feature `std`).
//!
//! ```json
//! {
//!   "format": "sip-policy", "version": 1, "hidden": 64, "activation": "relu",
//!   "obs_scale": [1, 1, 1, 1], "mean_scale": 1.0, "std_scale": 1.0, "std_floor": 0.001,
//!   "W1": [[w, w, w, w], ...H rows],  "b1": [...H],
//!   "W2": [[...H], [...H]],           "b2": [b_mean, b_std],
//!   "metadata": { ... free-form, e.g. the training run ... }
//! }
//! ```
//! The network is `hidden = relu(W1 (s .* obs_scale) + b1)`, `out = W2 hidden + b2`,
//! `mean = out[0] * mean_scale`, `std = softplus(out[1]) * std_scale + std_floor`, with
//! `s = [x, alpha, x_dot, alpha_dot]` in m, rad, m/s, rad/s and mean/std in volts. Numbers are
//! written in shortest round-trip form (f64). Loading checks every field and names the one that
//! is wrong, including numbers that are finite in f64 but beyond the f32 range of the inference;
//! files larger than [`MAX_FILE_BYTES`] are refused without being read whole. This module only
//! produces and parses text: writing files (atomically, or to a stream) is the job of
//! `sip_train::output`.

use crate::{Policy, Scaling};
use serde_json::{Map, Value, json};
use std::io::Read;
use std::path::{Path, PathBuf};

/// The `format` string.
pub const FORMAT: &str = "sip-policy";
/// The current `version`.
pub const VERSION: u64 = 1;

/// Largest weight file [`Weights::load`] reads, bytes (16 MiB; an H = 256 policy is ~60 kB).
pub const MAX_FILE_BYTES: u64 = 16 << 20;

/// Read at most [`MAX_FILE_BYTES`] of UTF-8 text.
fn read_limited(path: &Path) -> Result<String, FileError> {
    let io = |source| FileError::Io { path: path.to_path_buf(), source };
    let mut bytes = Vec::new();
    std::fs::File::open(path).and_then(|f| f.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes)).map_err(io)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(io(std::io::Error::other(format!("larger than {} MiB: not a weight file", MAX_FILE_BYTES >> 20))));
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

/// A weight file of either version: version 1 (the paper's 4-H-2 network, [`Weights`]) or
/// version 2 (a deeper network with declared layers, activations and input layout,
/// [`crate::net::Network`]).
#[derive(Debug, Clone, PartialEq)]
pub enum AnyWeights {
    /// Version 1.
    V1(Weights),
    /// Version 2.
    V2(crate::net::Network),
}

impl AnyWeights {
    /// Parse either version (by its `version` field).
    pub fn from_json(text: &str) -> Result<Self, FileError> {
        let v: Value = serde_json::from_str(text)?;
        match v.get("version").and_then(|x| x.as_u64()) {
            Some(2) => Ok(Self::V2(crate::net::Network::from_json(text)?)),
            _ => Ok(Self::V1(Weights::from_json(text)?)),
        }
    }

    /// Read either version (at most [`MAX_FILE_BYTES`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, FileError> {
        let path = path.as_ref();
        let text = read_limited(path)?;
        Self::from_json(&text).map_err(|e| in_file(e, path))
    }

    /// The JSON text.
    pub fn to_json(&self) -> String {
        match self {
            Self::V1(w) => w.to_json(),
            Self::V2(n) => n.to_json(),
        }
    }

    /// The network as version 2 (a version-1 file converted).
    pub fn network(&self) -> crate::net::Network {
        match self {
            Self::V1(w) => crate::net::Network::from_v1(w),
            Self::V2(n) => n.clone(),
        }
    }
}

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
        /// The field, e.g. `W1[3][2]`.
        field: String,
        /// What is wrong.
        problem: String,
    },
}

fn field_err(field: impl Into<String>, problem: impl Into<String>) -> FileError {
    FileError::Field { field: field.into(), problem: problem.into() }
}

/// The contents of a weight file (f64, any hidden size).
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// `W1`, H rows of 4.
    pub w1: Vec<[f64; 4]>,
    /// `b1`, H.
    pub b1: Vec<f64>,
    /// `W2`, 2 rows of H.
    pub w2: [Vec<f64>; 2],
    /// `b2`.
    pub b2: [f64; 2],
    /// Scaling settings.
    pub scaling: Scaling,
    /// Free-form metadata (e.g. the training configuration), kept as JSON.
    pub metadata: Map<String, Value>,
}

/// A number that the f32 inference can represent: finite, and within `+-f32::MAX` (a value
/// beyond it would become infinite when the weights are rounded to f32).
fn number(v: &Value, field: &str) -> Result<f64, FileError> {
    let x = v.as_f64().ok_or_else(|| field_err(field, "expected a number"))?;
    if !x.is_finite() {
        return Err(field_err(field, "not a finite number"));
    }
    if !(x as f32).is_finite() {
        return Err(field_err(
            field,
            format!("{x:e} is beyond the f32 range of the inference (|v| <= {:e})", f32::MAX),
        ));
    }
    Ok(x)
}

fn vector(v: &Value, field: &str, len: usize) -> Result<Vec<f64>, FileError> {
    let a = v.as_array().ok_or_else(|| field_err(field, "expected an array"))?;
    if a.len() != len {
        return Err(field_err(field, format!("expected {len} numbers, got {}", a.len())));
    }
    a.iter().enumerate().map(|(i, x)| number(x, &format!("{field}[{i}]"))).collect()
}

fn matrix(v: &Value, field: &str, rows: usize, cols: usize) -> Result<Vec<Vec<f64>>, FileError> {
    let a = v.as_array().ok_or_else(|| field_err(field, "expected an array of rows"))?;
    if a.len() != rows {
        return Err(field_err(field, format!("expected {rows} rows, got {}", a.len())));
    }
    a.iter().enumerate().map(|(i, r)| vector(r, &format!("{field}[{i}]"), cols)).collect()
}

impl Weights {
    /// Hidden units.
    pub fn hidden(&self) -> usize {
        self.b1.len()
    }

    /// Parse and validate the JSON text of a weight file.
    pub fn from_json(text: &str) -> Result<Self, FileError> {
        let v: Value = serde_json::from_str(text)?;
        let o = v.as_object().ok_or_else(|| field_err("(top level)", "expected a JSON object"))?;
        let get = |k: &str| o.get(k).ok_or_else(|| field_err(k, "missing"));
        match get("format")?.as_str() {
            Some(FORMAT) => {}
            Some(other) => return Err(field_err("format", format!("expected \"{FORMAT}\", got \"{other}\""))),
            None => return Err(field_err("format", "expected a string")),
        }
        match get("version")?.as_u64() {
            Some(VERSION) => {}
            Some(other) => {
                return Err(field_err(
                    "version",
                    format!(
                        "unsupported version {other} here (this reads version {VERSION}; version 2, a deeper network, \
                         is read by `sip eval`, `sip deploy` and sip_py)"
                    ),
                ));
            }
            None => return Err(field_err("version", "expected an integer")),
        }
        let hidden = get("hidden")?.as_u64().filter(|h| *h >= 1 && *h <= 1 << 20);
        let h = hidden.ok_or_else(|| field_err("hidden", "expected a positive integer"))? as usize;
        match get("activation")?.as_str() {
            Some("relu") => {}
            other => return Err(field_err("activation", format!("only \"relu\" is supported, got {other:?}"))),
        }
        let obs_scale = vector(get("obs_scale")?, "obs_scale", 4)?;
        let scaling = Scaling {
            obs_scale: [obs_scale[0], obs_scale[1], obs_scale[2], obs_scale[3]],
            mean_scale: number(get("mean_scale")?, "mean_scale")?,
            std_scale: number(get("std_scale")?, "std_scale")?,
            std_floor: number(get("std_floor")?, "std_floor")?,
        };
        if scaling.mean_scale <= 0.0 {
            return Err(field_err("mean_scale", "must be > 0"));
        }
        if scaling.std_scale <= 0.0 {
            return Err(field_err("std_scale", "must be > 0"));
        }
        if scaling.std_floor < 0.0 {
            return Err(field_err("std_floor", "must be >= 0"));
        }
        let w1 = matrix(get("W1")?, "W1", h, 4)?.into_iter().map(|r| [r[0], r[1], r[2], r[3]]).collect();
        let b1 = vector(get("b1")?, "b1", h)?;
        let mut w2 = matrix(get("W2")?, "W2", 2, h)?;
        let b2 = vector(get("b2")?, "b2", 2)?;
        let metadata = match o.get("metadata") {
            None | Some(Value::Null) => Map::new(),
            Some(Value::Object(m)) => m.clone(),
            Some(_) => return Err(field_err("metadata", "expected an object")),
        };
        let w2_1 = w2.pop().unwrap_or_default();
        let w2_0 = w2.pop().unwrap_or_default();
        Ok(Self { w1, b1, w2: [w2_0, w2_1], b2: [b2[0], b2[1]], scaling, metadata })
    }

    /// The JSON text (pretty-printed, shortest round-trip numbers).
    pub fn to_json(&self) -> String {
        let v = json!({
            "format": FORMAT,
            "version": VERSION,
            "hidden": self.hidden(),
            "activation": "relu",
            "obs_scale": self.scaling.obs_scale,
            "mean_scale": self.scaling.mean_scale,
            "std_scale": self.scaling.std_scale,
            "std_floor": self.scaling.std_floor,
            "W1": self.w1,
            "b1": self.b1,
            "W2": self.w2,
            "b2": self.b2,
            "metadata": self.metadata,
        });
        let mut s = serde_json::to_string_pretty(&v).unwrap_or_default();
        s.push('\n');
        s
    }

    /// Read and validate a weight file (at most [`MAX_FILE_BYTES`]; a larger file or an endless
    /// stream such as `/dev/zero` is refused after reading that much).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, FileError> {
        let path = path.as_ref();
        let text = read_limited(path)?;
        Self::from_json(&text).map_err(|e| in_file(e, path))
    }

    /// The f32 inference policy (weights rounded to f32). Errors unless `H == hidden()`.
    pub fn to_policy<const H: usize>(&self) -> Result<Policy<H>, crate::Error> {
        if self.hidden() != H {
            return Err(crate::Error::HiddenSizeMismatch);
        }
        let mut w1 = [[0.0f32; 4]; H];
        let mut b1 = [0.0f32; H];
        let mut w2 = [[0.0f32; H]; 2];
        for j in 0..H {
            w1[j] = self.w1[j].map(|v| v as f32);
            b1[j] = self.b1[j] as f32;
            w2[0][j] = self.w2[0][j] as f32;
            w2[1][j] = self.w2[1][j] as f32;
        }
        Policy::from_parts(w1, b1, w2, self.b2.map(|v| v as f32), self.scaling)
    }

    /// The weights of an inference policy (f32 widened to f64).
    pub fn from_policy<const H: usize>(p: &Policy<H>) -> Self {
        Self {
            w1: p.w1().iter().map(|r| r.map(f64::from)).collect(),
            b1: p.b1().iter().map(|&v| v as f64).collect(),
            w2: [p.w2()[0].iter().map(|&v| v as f64).collect(), p.w2()[1].iter().map(|&v| v as f64).collect()],
            b2: p.b2().map(f64::from),
            scaling: p.scaling(),
            metadata: Map::new(),
        }
    }

    /// The f32 `(mean, std)` of the inference path for any supported hidden size
    /// (see [`with_policy`]).
    pub fn distribution_f32(&self, obs: [f32; 4]) -> Result<(f32, f32), crate::Error> {
        with_policy!(self, p => p.distribution(obs))
    }
}

/// Hidden sizes the f32 inference path is instantiated for when the size is only known at run
/// time (the CLI, the Python bindings). Firmware instantiates `Policy<H>` for its own `H`.
pub const RUNTIME_HIDDEN_SIZES: [usize; 9] = [8, 16, 24, 32, 48, 64, 96, 128, 256];

/// Run `$body` with `$p` bound to `Policy<H>` for the weights' hidden size, if it is one of
/// [`RUNTIME_HIDDEN_SIZES`]; otherwise evaluates to `Err(Error::HiddenSizeMismatch)`.
#[macro_export]
macro_rules! with_policy {
    ($w:expr, $p:ident => $body:expr) => {{
        let w: &$crate::file::Weights = $w;
        match w.hidden() {
            8 => w.to_policy::<8>().map(|$p| $body),
            16 => w.to_policy::<16>().map(|$p| $body),
            24 => w.to_policy::<24>().map(|$p| $body),
            32 => w.to_policy::<32>().map(|$p| $body),
            48 => w.to_policy::<48>().map(|$p| $body),
            64 => w.to_policy::<64>().map(|$p| $body),
            96 => w.to_policy::<96>().map(|$p| $body),
            128 => w.to_policy::<128>().map(|$p| $body),
            256 => w.to_policy::<256>().map(|$p| $body),
            _ => Err($crate::Error::HiddenSizeMismatch),
        }
    }};
}
pub use with_policy;

#[cfg(feature = "train")]
impl Weights {
    /// The weights of a training policy.
    pub fn from_train(p: &crate::train::TrainPolicy) -> Self {
        let h = p.hidden();
        Self {
            w1: p.w1().chunks_exact(4).map(|r| [r[0], r[1], r[2], r[3]]).collect(),
            b1: p.b1().to_vec(),
            w2: [p.w2()[..h].to_vec(), p.w2()[h..].to_vec()],
            b2: p.b2(),
            scaling: p.scaling,
            metadata: Map::new(),
        }
    }

    /// A training policy with these weights.
    pub fn to_train(&self) -> Result<crate::train::TrainPolicy, crate::Error> {
        crate::train::TrainPolicy::from_parts(&self.w1, &self.b1, [&self.w2[0], &self.w2[1]], self.b2, self.scaling)
    }
}
