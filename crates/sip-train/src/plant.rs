//! The plant file (`plant.toml`, format `sip-plant`): the model of one rig, as `sip identify`
//! writes it and `train --plant`, `sip eval --plant`, `sip rig --plant` and `sip_py` read it.
//!
//! ```toml
//! format = "sip-plant"
//! version = 1
//!
//! [params]          # any field of sip_dynamics::Params, SI units; the rest the paper's table
//! lp = 0.1685
//! m = 0.57
//! fc = 0.8
//!
//! [upper]           # a double pendulum's joint and upper link: any field of
//! m2 = 0.127        # sip_dynamics::dip::UpperLink, SI units; the rest its defaults
//! l2 = 0.1778
//!
//! [offsets]
//! alpha_rad = 0.004 # what the pendulum encoder reads beyond the true angle, rad
//! volts = 0.12      # what the amplifier adds to every command, V
//!
//! [fit]             # written by `sip identify`: how the numbers were found
//! ...
//!
//! [upper_fit]       # written by `sip identify --double`: how `[upper]` was found
//! ...
//! ```

use crate::Error;
use crate::output::read_text;
use serde::{Deserialize, Serialize};
use sip_dynamics::Params;
use sip_dynamics::dip::{DipParams, UpperLink};
use std::collections::BTreeMap;

/// The format name of a plant file.
pub const FORMAT: &str = "sip-plant";
/// Largest plant file read, bytes.
pub const MAX_BYTES: u64 = 1 << 20;

/// The sensor and actuator offsets of a rig.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Offsets {
    /// The pendulum encoder's offset, rad: it reads the true angle plus this. Default 0.
    pub alpha_rad: f64,
    /// The amplifier's bias, V: the motor sees the command plus this. Default 0.
    pub volts: f64,
}

impl Offsets {
    /// Check both: finite, `alpha_rad` within +-0.2 rad (11 deg), `volts` within +-2 V.
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.alpha_rad.is_finite() && self.alpha_rad.abs() <= 0.2) {
            return Err(Error::config("offsets.alpha_rad", "must be within +-0.2 rad"));
        }
        if !(self.volts.is_finite() && self.volts.abs() <= 2.0) {
            return Err(Error::config("offsets.volts", "must be within +-2 V"));
        }
        Ok(())
    }
}

/// One identified quantity: its estimate and standard error (same unit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Estimate {
    /// The estimate.
    pub value: f64,
    /// Its standard error (from the fit's Jacobian and residual).
    pub std_error: f64,
}

/// How a plant file's numbers were found (`sip identify`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Fit {
    /// The logs fitted.
    pub logs: Vec<String>,
    /// Samples used.
    pub samples: u64,
    /// The quantities the data determine, each with its standard error (names and units in
    /// docs/identification.md).
    pub estimates: BTreeMap<String, Estimate>,
    /// RMS residual of the fit: cart (m) and pendulum (rad).
    pub residual_rms: [f64; 2],
    /// What the data did not determine (kept at the prior or fixed by convention).
    pub undetermined: Vec<String>,
    /// The relative standard error of each parameter the fit set (`train --plant` draws each
    /// parameter within a multiple of it).
    pub relative_std_error: BTreeMap<String, f64>,
}

/// A plant file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantFile {
    /// Always `sip-plant`.
    pub format: String,
    /// 1.
    pub version: u32,
    /// The parameters (a table of any of `Params`' fields; the rest the paper's).
    #[serde(default)]
    pub params: Params,
    /// A double pendulum's joint and upper link (`[upper]`): the file then describes a double
    /// pendulum, whose cart and lower link are `params`. `None` (no table): a single pendulum.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<UpperLink>,
    /// The offsets (of the pivot's encoder, the double pendulum's lower link's).
    #[serde(default)]
    pub offsets: Offsets,
    /// How they were found, when identified.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<Fit>,
    /// How `[upper]` was found, when identified (`sip identify --double`; its residuals the
    /// cart's and the joint encoder's). Its standard errors are a record: `train --double
    /// --plant` draws the upper link within the lower link's ranges, as without a fit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper_fit: Option<Fit>,
}

impl PlantFile {
    /// A plant file of `params` and `offsets`.
    pub fn new(params: Params, offsets: Offsets) -> Self {
        Self { format: FORMAT.into(), version: 1, params, upper: None, offsets, fit: None, upper_fit: None }
    }

    /// The double pendulum of this file: its cart and lower link, and its `[upper]` (the
    /// defaults of [`UpperLink`] where it has none).
    pub fn double(&self) -> DipParams {
        DipParams { ip02: self.params, upper: self.upper.unwrap_or_default() }
    }

    /// Check the format, the parameters and the offsets.
    pub fn validate(&self) -> Result<(), Error> {
        if self.format != FORMAT {
            return Err(Error::config("format", format!("expected \"{FORMAT}\", got {:?}", self.format)));
        }
        if self.version != 1 {
            return Err(Error::config("version", format!("expected 1, got {}", self.version)));
        }
        self.params.validate()?;
        if self.upper.is_some() {
            self.double().validate().map_err(|e| match e {
                sip_dynamics::Error::InvalidParameter { field } if UpperLink::NAMES.contains(&field) => {
                    Error::config(format!("upper.{field}"), e.to_string())
                }
                _ => Error::config("params", format!("{e} (the double pendulum's cart and lower link)")),
            })?;
        }
        self.offsets.validate()
    }

    /// Parse and check the text of a plant file.
    pub fn from_toml(text: &str) -> Result<Self, Error> {
        let p: PlantFile = toml::from_str(text).map_err(|e| Error::config("(plant file)", e.to_string()))?;
        p.validate()?;
        Ok(p)
    }

    /// Read and check the plant file at `path` (at most 1 MiB, a regular file).
    pub fn load(path: &str) -> Result<Self, Error> {
        let text = read_text(path, MAX_BYTES)?;
        Self::from_toml(&text).map_err(|e| match e {
            Error::Config { field, problem } => Error::config(format!("{path}: {field}"), problem),
            other => other,
        })
    }

    /// The file's text.
    pub fn to_toml(&self) -> Result<String, Error> {
        toml::to_string(self).map_err(|e| Error::config("(plant file)", e.to_string()))
    }
}

/// The smallest half-width of a fitted parameter's randomisation (a fraction): a fit's
/// standard error says how well the logs pinned it, not how much the rig drifts from day to
/// day (temperature, wear, a re-mounted pendulum).
pub const RANDOMIZE_FLOOR: f64 = 0.05;

/// How many standard errors the randomisation spans each side.
pub const RANDOMIZE_SIGMAS: f64 = 3.0;

impl PlantFile {
    /// `base` trained around this plant (`train --plant`): its parameters (and a double
    /// pendulum's `[upper]`) are the nominal plant; each parameter the fit set is drawn per episode within `+-max(3 standard errors,
    /// 5 %)` of it (the rest of `base`'s randomisation is dropped: the fitted groups already say
    /// what the dynamics are); a plant file without a fit keeps `base`'s randomisation. The
    /// rig's other imperfections (encoders, delay, play, taps) stay as `base` has them.
    pub fn training(&self, base: &crate::TrainConfig) -> crate::TrainConfig {
        let mut cfg = base.clone();
        cfg.params = self.params;
        if let Some(u) = self.upper {
            cfg.upper = u;
        }
        if let Some(fit) = &self.fit {
            let mut r = BTreeMap::new();
            for (name, rel) in &fit.relative_std_error {
                let half = (RANDOMIZE_SIGMAS * rel).clamp(RANDOMIZE_FLOOR, 0.5);
                r.insert(name.clone(), [1.0 - half, 1.0 + half]);
            }
            if self.params.fc > 0.0 {
                r.insert("fc".into(), [1.0 - 2.0 * RANDOMIZE_FLOOR, 1.0 + 2.0 * RANDOMIZE_FLOOR]);
            }
            cfg.randomize = crate::train::conditions::RandomizeConfig(r);
        }
        cfg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plant_files_round_trip_and_bad_ones_are_refused_naming_the_key() {
        let mut p =
            PlantFile::new(Params { lp: 0.17, fc: 0.8, ..Params::default() }, Offsets { alpha_rad: 0.01, volts: 0.1 });
        p.fit = Some(Fit { samples: 10, ..Fit::default() });
        let text = p.to_toml().unwrap();
        assert_eq!(PlantFile::from_toml(&text).unwrap(), p);
        // A partial table: the rest is the paper's.
        let q = PlantFile::from_toml("format = \"sip-plant\"\nversion = 1\n[params]\nlp = 0.2\n").unwrap();
        assert_eq!(q.params, Params { lp: 0.2, ..Params::default() });
        for (bad, field) in [
            ("format = \"x\"\nversion = 1\n", "format"),
            ("format = \"sip-plant\"\nversion = 2\n", "version"),
            ("format = \"sip-plant\"\nversion = 1\n[params]\nlp = -1.0\n", "lp"),
            ("format = \"sip-plant\"\nversion = 1\n[params]\nlq = 1.0\n", "lq"),
            ("format = \"sip-plant\"\nversion = 1\n[offsets]\nvolts = 5.0\n", "offsets.volts"),
            ("format = \"sip-plant\"\nversion = 1\n[upper]\nm2 = 0.0\n", "upper.m2"),
            ("format = \"sip-plant\"\nversion = 1\n[upper]\nlength = 0.2\n", "length"),
            ("format = \"sip-plant\"\nversion = 1\n[upper]\ntc2 = -0.1\n", "upper.tc2"),
            // The cart's friction of a double pendulum's file is checked as a single's.
            ("format = \"sip-plant\"\nversion = 1\n[params]\nfc = 0.5\nfs = 0.2\n[upper]\nm2 = 0.1\n", "fs"),
        ] {
            let e = PlantFile::from_toml(bad).unwrap_err().to_string();
            assert!(e.contains(field), "{bad}: {e}");
        }
    }

    #[test]
    fn a_double_pendulums_file_carries_its_upper_link_into_training() {
        let text = "format = \"sip-plant\"\nversion = 1\n[params]\nmp = 0.25\n[upper]\nm2 = 0.2\nl2 = 0.25\n";
        // Dry friction on all three bearings, as `sip identify` fits the cart's and the pivot's.
        let dry = "format = \"sip-plant\"\nversion = 1\n[params]\nfc = 0.5\ntc = 0.001\n[upper]\ntc2 = 0.002\n";
        let d = PlantFile::from_toml(dry).unwrap().double();
        assert_eq!((d.ip02.fc, d.ip02.tc, d.upper.tc2), (0.5, 0.001, 0.002));
        let p = PlantFile::from_toml(text).unwrap();
        let want = UpperLink { m2: 0.2, l2: 0.25, ..UpperLink::default() };
        assert_eq!(p.upper, Some(want));
        assert_eq!(p.double(), DipParams { ip02: Params { mp: 0.25, ..Params::default() }, upper: want });
        assert_eq!(PlantFile::from_toml(&p.to_toml().unwrap()).unwrap(), p);
        let cfg = p.training(&crate::TrainConfig::preset(crate::Preset::Double));
        assert_eq!((cfg.upper, cfg.params.mp), (want, 0.25));
        assert!(cfg.validate().is_ok());
        // A single pendulum's file: no `[upper]` written, the double pendulum's defaults.
        let single = PlantFile::new(Params::default(), Offsets::default());
        assert!(!single.to_toml().unwrap().contains("upper"));
        assert_eq!(single.double(), DipParams::default());
    }
}
