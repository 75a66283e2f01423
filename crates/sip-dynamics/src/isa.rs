//! Which x86-64 vector unit sip's batched kernels run on (feature `std`):
//! [`BatchEnv`](crate::BatchEnv)'s plant and the training network's kernels (`sip-policy`,
//! feature `train`). Each kernel is compiled three times (AVX-512, AVX2 and the baseline x86-64
//! or the target's own scalar code) and runs, at every call, the widest build that the CPU has
//! and the limit allows. Every build
//! computes the same IEEE operations in the same order (Rust never contracts `a * b + c` into a
//! fused multiply-add), so the limit changes the speed, never the bits (tested: whole training
//! runs under each unit give the same policies).
//!
//! The limit comes from the environment variable [`ENV_VAR`] (`SIP_ISA=scalar`, `avx2` or
//! `avx512`), read on the first call, or from [`set_limit`]. Like numpy's
//! `NPY_DISABLE_CPU_FEATURES`, it is there to measure and test the narrower builds on a machine
//! that has the wider units. The `sip` CLI refuses a value that names no unit or one the CPU
//! lacks ([`requested`]); the library then uses the CPU's widest.

use core::fmt;
use core::sync::atomic::{AtomicU8, Ordering};

/// The environment variable that limits the vector unit.
pub const ENV_VAR: &str = "SIP_ISA";

/// A build of the batched kernels, narrowest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Isa {
    /// No vector extension beyond the target's baseline (SSE2 on x86-64).
    Scalar,
    /// AVX2 with FMA, BMI1/2, LZCNT and POPCNT (Haswell, Zen and later).
    Avx2,
    /// AVX-512 F, DQ, VL, BW and CD, with everything of [`Isa::Avx2`] (Skylake-SP, Zen 4 and
    /// later).
    Avx512,
}

impl Isa {
    /// Every build, narrowest first.
    pub const ALL: [Isa; 3] = [Isa::Scalar, Isa::Avx2, Isa::Avx512];

    /// The name `SIP_ISA` takes: `scalar`, `avx2` or `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Scalar => "scalar",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// The build of a name ([`Isa::name`], any case, surrounding spaces ignored).
    pub fn parse(s: &str) -> Option<Isa> {
        let s = s.trim();
        Isa::ALL.into_iter().find(|i| i.name().eq_ignore_ascii_case(s))
    }

    /// The widest build this CPU runs: every feature the build is compiled with is present.
    pub fn detected() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            use std::is_x86_feature_detected as has;
            let avx2 = has!("avx2")
                && has!("avx")
                && has!("fma")
                && has!("bmi1")
                && has!("bmi2")
                && has!("lzcnt")
                && has!("popcnt");
            let avx512 =
                has!("avx512f") && has!("avx512dq") && has!("avx512vl") && has!("avx512bw") && has!("avx512cd");
            if avx2 && avx512 {
                return Isa::Avx512;
            }
            if avx2 {
                return Isa::Avx2;
            }
        }
        Isa::Scalar
    }
}

impl fmt::Display for Isa {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A `SIP_ISA` that names no build, or one this CPU cannot run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IsaError {
    /// What the variable held (lossily decoded).
    pub value: std::string::String,
    /// The build it names, when it names one.
    pub named: Option<Isa>,
    /// The widest build this CPU runs.
    pub detected: Isa,
}

impl fmt::Display for IsaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.named {
            Some(isa) => write!(f, "{ENV_VAR}={isa}: this CPU runs {} at most", self.detected),
            None => write!(f, "{ENV_VAR}={:?}: expected scalar, avx2 or avx512", self.value),
        }
    }
}

impl std::error::Error for IsaError {}

/// The build `SIP_ISA` asks for: `None` when it is not set (or empty); an error when it names
/// no build or one this CPU cannot run.
pub fn requested() -> Result<Option<Isa>, IsaError> {
    let Some(raw) = std::env::var_os(ENV_VAR) else { return Ok(None) };
    let value = raw.to_string_lossy().into_owned();
    if value.trim().is_empty() {
        return Ok(None);
    }
    let detected = Isa::detected();
    match Isa::parse(&value) {
        Some(isa) if isa <= detected => Ok(Some(isa)),
        named => Err(IsaError { value, named, detected }),
    }
}

const UNSET: u8 = u8::MAX;

// The build in use, once decided; `UNSET` before the first call.
static ACTIVE: AtomicU8 = AtomicU8::new(UNSET);

// `Isa::ALL` is narrowest first, so a build's code is its index there.
fn decode(c: u8) -> Isa {
    Isa::ALL.get(usize::from(c)).copied().unwrap_or(Isa::Scalar)
}

fn within(limit: Option<Isa>) -> Isa {
    let widest = Isa::detected();
    limit.map_or(widest, |l| l.min(widest))
}

/// The build the kernels run now: the widest the CPU has within the limit (`SIP_ISA` on the
/// first call, unless [`set_limit`] came first; a value [`requested`] refuses counts as none).
#[inline]
pub fn active() -> Isa {
    match ACTIVE.load(Ordering::Relaxed) {
        UNSET => {
            let isa = within(requested().ok().flatten());
            // A concurrent `set_limit` wins over the environment.
            match ACTIVE.compare_exchange(UNSET, isa as u8, Ordering::Relaxed, Ordering::Relaxed) {
                Ok(_) => isa,
                Err(now) => decode(now),
            }
        }
        c => decode(c),
    }
}

/// Limit the kernels to `limit` (`None`: the CPU's widest), process-wide, from their next call
/// on, whatever `SIP_ISA` says; a limit wider than the CPU runs is the CPU's widest. For
/// benchmarks and tests: the bits do not depend on it.
pub fn set_limit(limit: Option<Isa>) -> Isa {
    let isa = within(limit);
    ACTIVE.store(isa as u8, Ordering::Relaxed);
    isa
}
