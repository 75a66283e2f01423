//! Weight initialisation schemes.

/// How fresh weights are drawn (always from a seeded generator).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(rename_all = "kebab-case"))]
pub enum InitScheme {
    /// Keras' default (`glorot_uniform`, zero biases): `W ~ U(-l, l)`,
    /// `l = sqrt(6 / (fan_in + fan_out))`. The paper's network was built in Keras. Default.
    #[default]
    Glorot,
    /// PyTorch's `nn.Linear` default: `W, b ~ U(-1/sqrt(fan_in), 1/sqrt(fan_in))`.
    Pytorch,
}

impl InitScheme {
    /// Every scheme.
    pub const ALL: [InitScheme; 2] = [InitScheme::Glorot, InitScheme::Pytorch];

    /// `glorot` or `pytorch` (the one spelling, on the command line, in files and in Python).
    pub const fn name(self) -> &'static str {
        match self {
            InitScheme::Glorot => "glorot",
            InitScheme::Pytorch => "pytorch",
        }
    }

    /// Inverse of [`InitScheme::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|i| i.name() == s)
    }

    /// `(weight bound, bias bound)` for a layer with the given fan-in and fan-out.
    pub fn bounds(self, fan_in: usize, fan_out: usize) -> (f64, f64) {
        match self {
            InitScheme::Glorot => (libm::sqrt(6.0 / (fan_in + fan_out) as f64), 0.0),
            InitScheme::Pytorch => {
                let b = 1.0 / libm::sqrt(fan_in as f64);
                (b, b)
            }
        }
    }
}
