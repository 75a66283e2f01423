//! The one time base: [`SamplePeriod`], the control period of the plant, the controllers, the
//! real-time loop and the firmware alike (one step of the simulation is one sample of the rig).

use crate::{Error, Result};

/// The control period `h`, s: validated once, given in seconds or as a rate in Hz.
///
/// In files (TOML, JSON, a weight file's `sample_period_s`) it is a number of seconds.
/// `Default` is the paper's 1/50 s.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(try_from = "f64", into = "f64"))]
pub struct SamplePeriod(f64);

impl SamplePeriod {
    /// The paper's period, 1/50 s (50 Hz).
    pub const PAPER: SamplePeriod = SamplePeriod(1.0 / Self::PAPER_HZ as f64);
    /// The paper's rate, Hz (what the rig's protocol carries).
    pub const PAPER_HZ: u32 = 50;
    /// The shortest period, s (1 MHz): below it episodes of any useful length need more steps
    /// than a run can take.
    pub const MIN_S: f64 = 1e-6;
    /// The longest period, s.
    pub const MAX_S: f64 = 1.0;

    /// A period of `seconds`; [`Error::InvalidConfig`] (field `dt`) outside
    /// `[MIN_S, MAX_S]` or not finite.
    pub fn from_seconds(seconds: f64) -> Result<Self> {
        if seconds.is_finite() && (Self::MIN_S..=Self::MAX_S).contains(&seconds) {
            Ok(Self(seconds))
        } else {
            Err(Error::config("dt", "must be in [1e-6, 1] s"))
        }
    }

    /// The period of a rate of `hz` samples per second (`1 / hz`).
    pub fn from_hz(hz: f64) -> Result<Self> {
        if hz.is_finite() && hz > 0.0 {
            Self::from_seconds(1.0 / hz).map_err(|_| Error::config("rate_hz", "must be in [1, 1e6] Hz"))
        } else {
            Err(Error::config("rate_hz", "must be in [1, 1e6] Hz"))
        }
    }

    /// The period, s.
    #[inline(always)]
    pub const fn seconds(self) -> f64 {
        self.0
    }

    /// The rate, Hz.
    #[inline]
    pub fn hz(self) -> f64 {
        1.0 / self.0
    }

    /// The rate as a whole number of Hz, when the period is `1/N` s (what the rig's protocol
    /// carries).
    pub fn whole_hz(self) -> Option<u32> {
        let hz = libm::round(1.0 / self.0);
        (hz >= 1.0 && hz <= u32::MAX as f64 && (1.0 / hz - self.0).abs() <= 1e-9 * self.0).then_some(hz as u32)
    }

    /// The whole number of periods nearest to `seconds` (an episode's length in steps).
    #[inline]
    pub fn steps(self, seconds: f64) -> u32 {
        libm::round(seconds / self.0).clamp(0.0, u32::MAX as f64) as u32
    }

    /// Do two periods agree (within a part in a million)?
    pub fn agrees(self, other: SamplePeriod) -> bool {
        (self.0 - other.0).abs() <= 1e-6 * self.0
    }
}

impl Default for SamplePeriod {
    fn default() -> Self {
        Self::PAPER
    }
}

impl TryFrom<f64> for SamplePeriod {
    type Error = &'static str;
    fn try_from(s: f64) -> core::result::Result<Self, &'static str> {
        Self::from_seconds(s).map_err(|_| "`dt`: a sample period must be in [1e-6, 1] s")
    }
}

impl From<SamplePeriod> for f64 {
    fn from(p: SamplePeriod) -> f64 {
        p.0
    }
}

impl core::fmt::Display for SamplePeriod {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.whole_hz() {
            Some(hz) => write!(f, "{} s ({hz} Hz)", self.0),
            None => write!(f, "{} s", self.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periods_from_seconds_and_hz_agree_and_bad_ones_are_refused() {
        let p = SamplePeriod::from_hz(50.0).unwrap();
        assert!(p.agrees(SamplePeriod::PAPER));
        assert_eq!((p.whole_hz(), p.steps(30.0)), (Some(50), 1500));
        assert_eq!(SamplePeriod::from_seconds(0.003).unwrap().whole_hz(), None);
        for bad in [0.0, -0.02, 2.0, f64::NAN, 1e-9] {
            assert!(SamplePeriod::from_seconds(bad).is_err(), "{bad}");
        }
        assert!(SamplePeriod::from_hz(0.0).is_err() && SamplePeriod::from_hz(f64::INFINITY).is_err());
        assert!(!SamplePeriod::PAPER.agrees(SamplePeriod::from_hz(100.0).unwrap()));
    }
}
