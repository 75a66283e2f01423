//! Reading a rig's log (`sip deploy --log`, `sip excite`) for identification: the positions the
//! host read (`x`, `alpha`, from the raw counts at the device's resolutions; a double
//! pendulum's log has `alpha1` and `alpha2` in place of `alpha`), the voltage it sent
//! (`command_v`) and the device's clock (`seq`, `device_time_us`).

use crate::Error;
use crate::output::read_text;
use sip_dynamics::SamplePeriod;

/// Largest log read, bytes (a 50 Hz log of several hours).
pub const MAX_LOG_BYTES: u64 = 256 << 20;

/// The columns identification needs (a double pendulum's log: `alpha1` for `alpha`, and
/// [`UPPER_COLUMN`]).
pub const COLUMNS: [&str; 5] = ["seq", "device_time_us", "x", "alpha", "command_v"];

/// The double pendulum's upper link's angle from upright (`sip deploy --double --log`,
/// `sip excite --double`).
pub const UPPER_COLUMN: &str = "alpha2";

/// One log, as identification reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct RigLog {
    /// Where it came from.
    pub path: String,
    /// The device's sample period (from its time stamps).
    pub period: SamplePeriod,
    /// Cart position per sample, m.
    pub x: Vec<f64>,
    /// Pendulum angle from upright per sample, rad (about pi while it hangs); the double
    /// pendulum's lower link's.
    pub alpha: Vec<f64>,
    /// The double pendulum's upper link's angle from upright per sample, rad (the lower link's
    /// plus the joint encoder's); `None` in a single pendulum's log.
    pub alpha2: Option<Vec<f64>>,
    /// The voltage sent in answer to each sample, V.
    pub volts: Vec<f64>,
}

fn bad(path: &str, line: usize, problem: impl Into<String>) -> Error {
    Error::config(format!("{path}: line {line}"), problem.into())
}

impl RigLog {
    /// Read and check the log at `path`: a header with the [`COLUMNS`] (others are ignored; a
    /// double pendulum's `alpha1` stands for `alpha`, and its `alpha2` is read too),
    /// at least 100 rows of finite numbers, consecutive `seq` (a gap is an error naming its
    /// line), evenly spaced device time (within 1 %), and a voltage that is not saturated
    /// throughout.
    pub fn load(path: &str) -> Result<Self, Error> {
        let text = read_text(path, MAX_LOG_BYTES)?;
        Self::parse(path, &text)
    }

    /// [`RigLog::load`] of the text of a log.
    pub fn parse(path: &str, text: &str) -> Result<Self, Error> {
        let mut rdr = csv::ReaderBuilder::new().has_headers(true).flexible(false).from_reader(text.as_bytes());
        let header = rdr.headers().map_err(|e| bad(path, 1, format!("not a CSV log: {e}")))?.clone();
        let mut idx = [0usize; 5];
        // A double pendulum's log names its lower link `alpha1`.
        let double = !header.iter().any(|h| h == "alpha") && header.iter().any(|h| h == "alpha1");
        for (i, name) in COLUMNS.iter().enumerate() {
            let name = if double && *name == "alpha" { &"alpha1" } else { name };
            idx[i] = header.iter().position(|h| h == *name).ok_or_else(|| {
                bad(
                    path,
                    1,
                    format!(
                        "no `{name}` column (a log of `sip deploy --log` or `sip excite` has {})",
                        COLUMNS.join(", ")
                    ),
                )
            })?;
        }
        let upper = if double {
            Some(header.iter().position(|h| h == UPPER_COLUMN).ok_or_else(|| {
                bad(path, 1, format!("an `alpha1` column but no `{UPPER_COLUMN}` (a double pendulum's log has both)"))
            })?)
        } else {
            None
        };
        let (mut seq, mut time) = (Vec::new(), Vec::new());
        let (mut x, mut alpha, mut volts) = (Vec::new(), Vec::new(), Vec::new());
        let mut alpha2 = Vec::new();
        for (row, rec) in rdr.records().enumerate() {
            let line = row + 2;
            let rec = rec.map_err(|e| bad(path, line, e.to_string()))?;
            let column = |i: usize, what: &str| -> Result<f64, Error> {
                let s = rec.get(i).unwrap_or("");
                s.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| bad(path, line, format!("`{what}` is `{s}`, not a finite number")))
            };
            let num = |i: usize, what: &str| column(idx[i], what);
            let s = num(0, "seq")?;
            if let Some(&prev) = seq.last()
                && s != prev + 1.0
            {
                return Err(bad(
                    path,
                    line,
                    format!("sample {s} follows sample {prev}: the log has a gap (identification needs every sample)"),
                ));
            }
            seq.push(s);
            time.push(num(1, "device_time_us")?);
            x.push(num(2, "x")?);
            alpha.push(num(3, if double { "alpha1" } else { "alpha" })?);
            if let Some(i) = upper {
                alpha2.push(column(i, UPPER_COLUMN)?);
            }
            volts.push(num(4, "command_v")?);
        }
        let n = seq.len();
        if n < 100 {
            return Err(bad(path, n + 1, format!("{n} samples: identification needs at least 100 (2 s at 50 Hz)")));
        }
        let span_us = time[n - 1] - time[0];
        let period_s = span_us * 1e-6 / (n - 1) as f64;
        let period = SamplePeriod::from_seconds(period_s)
            .map_err(|_| bad(path, 2, format!("its device time gives a sample period of {period_s} s")))?;
        for k in 1..n {
            let d = (time[k] - time[k - 1]) * 1e-6;
            if (d - period_s).abs() > 0.01 * period_s + 2e-6 {
                return Err(bad(
                    path,
                    k + 2,
                    format!("device time steps by {d} s where the log's period is {period_s} s"),
                ));
            }
        }
        let saturated = volts.iter().filter(|v| v.abs() >= 9.99).count();
        if saturated * 10 >= n * 9 {
            return Err(bad(
                path,
                2,
                "the voltage is saturated in 90 % of the samples or more: it tells nothing of the plant",
            ));
        }
        Ok(Self { path: path.to_string(), period, x, alpha, alpha2: upper.map(|_| alpha2), volts })
    }

    /// Samples.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True when there are no samples (never, for a loaded log).
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log(rows: usize, f: impl Fn(usize) -> String) -> String {
        let mut s = String::from("t_s,seq,device_time_us,x,alpha,command_v\n");
        for k in 0..rows {
            s.push_str(&f(k));
            s.push('\n');
        }
        s
    }

    #[test]
    fn logs_are_read_and_bad_ones_refused_naming_the_line() {
        let good = log(200, |k| format!("0,{k},{},0.001,3.14,0.5", k * 20_000));
        let l = RigLog::parse("a.csv", &good).unwrap();
        assert_eq!(l.len(), 200);
        assert!(l.period.agrees(SamplePeriod::PAPER));
        let cases = [
            (log(200, |k| format!("0,{k},{},0.001,3.14", k * 20_000)).replace(",command_v", ""), "command_v"),
            (log(50, |k| format!("0,{k},{},0,3.14,0.5", k * 20_000)), "at least 100"),
            (log(200, |k| format!("0,{},{},0,3.14,0.5", if k > 99 { k + 1 } else { k }, k * 20_000)), "line 102"),
            (log(200, |k| format!("0,{k},{},0,nan,0.5", k * 20_000)), "not a finite number"),
            (log(200, |k| format!("0,{k},{},0,3.14,10", k * 20_000)), "saturated"),
            (log(200, |k| format!("0,{k},{},0,3.14,1", k * 20_000 + if k == 150 { 5000 } else { 0 })), "line 152"),
        ];
        for (text, what) in cases {
            let e = RigLog::parse("a.csv", &text).unwrap_err().to_string();
            assert!(e.contains(what) && e.contains("a.csv"), "{what}: {e}");
        }
        assert_eq!(l.alpha2, None);
    }

    #[test]
    fn a_double_pendulums_log_gives_both_links_and_one_without_the_upper_is_refused() {
        // `sip deploy --double --log`'s columns: the lower link's `alpha1`, the upper's `alpha2`.
        let head = "t_s,seq,device_time_us,x,alpha1,alpha2,command_v\n";
        let rows: String =
            (0..200).map(|k| format!("0,{k},{},0.001,3.25,{},0.5\n", k * 20_000, 3.1 + k as f64 * 1e-3)).collect();
        let l = RigLog::parse("d.csv", &format!("{head}{rows}")).unwrap();
        assert_eq!((l.len(), l.alpha[7]), (200, 3.25));
        assert_eq!(l.alpha2.as_ref().map(|a| (a.len(), a[100])), Some((200, 3.2)));
        let e = RigLog::parse("d.csv", &format!("{}{rows}", head.replace(",alpha2", ""))).unwrap_err();
        assert!(e.to_string().contains("no `alpha2`"), "{e}");
        let bad = format!("{head}{rows}").replace("3.25,3.15", "3.25,inf");
        let e = RigLog::parse("d.csv", &bad).unwrap_err().to_string();
        assert!(e.contains("line 52") && e.contains("`alpha2` is `inf`"), "{e}");
    }
}
