//! `sip check-device`: does a device keep the protocol's contract (`docs/protocol.md`, "The
//! contract in full")? A firmware maker runs it against their own board, the pendulum hanging
//! and the cart centred; `sip rig --serve --task swingup` passes it, and each of
//! `sip rig --break NAME` fails the item of that name.
//!
//! The items, in the order they run (two sessions: the second starts with `Arm` after `Stop`):
//!
//! | item | what it checks |
//! |---|---|
//! | `handshake` | a `Hello` of version 2 is answered with a `Hello2` (or, by a version-1 device that refuses it, one of version 1 with a `Hello`), at the expected rate |
//! | `version` | a `Hello` of another version gets `Fault { Protocol }`, no hello, no samples |
//! | `resolution` | the announced encoder resolutions are ones the host can read (positive, at most 0.01 per count) |
//! | `sampling` | after `Arm`: `seq` from 0 without gaps, status `ARMED` and nothing else, `time_us` consistent with `seq` |
//! | `clock` | the samples arrive at the announced rate (within 10 % over one second of the host's clock) |
//! | `late` | a command for an earlier sample sets `LATE_COMMAND` in the next sample |
//! | `watchdog` | with no command, `WATCHDOG` after the watchdog's window, one `Fault { Watchdog }` carrying the first such `seq`, cleared by the next fresh command |
//! | `future` | a command for a future `seq` is not fresh: the watchdog trips as without one |
//! | `non-finite` | a NaN command is not fresh: the watchdog trips as without one |
//! | `stop` | 0 V then `Stop` is acknowledged with `Stop`, and no armed sample follows |
//! | `rearm` | `Arm` after `Stop` starts a new session from `seq` 0 |
//! | `latch` | the cart driven at the test voltage latches at the device's limit: `LATCHED` (or the limit switch's bit), one `Fault`, and the latch holds under further commands |
//!
//! The motor never sees more than the test voltage (default 1.5 V, at most 3 V), and only in
//! `late` (a command the device must ignore), `future` (the same) and `latch`; every other
//! command is 0 V. Every path out, an interruption included, ends with 0 V and `Stop`.

use crate::plant::Clock;
use crate::protocol::{
    CommandFrame, Event, Fault, FaultCode, Frame, FrameReader, Hello, Hello2, Message, OLDEST_VERSION,
    PROTOCOL_VERSION, SensorFrame, status,
};
use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;
use embedded_io::{Error as _, ErrorKind as IoKind, Read, Write};

/// Settings of the check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckConfig {
    /// The sample rate the device must announce, Hz (0: any).
    pub rate_hz: u32,
    /// The device's watchdog window, s (the firmware's default 0.1).
    pub watchdog_s: f64,
    /// The voltage of the commands that move the cart (`latch`) or that the device must ignore
    /// (`late`, `future`), V: in (0, 3]. Default 1.5.
    pub test_volts: f32,
    /// How long to wait for an answer (a hello, the first sample, the acknowledgement), s.
    /// Default 1.
    pub reply_timeout_s: f64,
    /// How long the cart may take to reach the device's limit in `latch`, s. Default 15.
    pub latch_timeout_s: f64,
}

impl Default for CheckConfig {
    fn default() -> Self {
        Self { rate_hz: 50, watchdog_s: 0.1, test_volts: 1.5, reply_timeout_s: 1.0, latch_timeout_s: 15.0 }
    }
}

impl CheckConfig {
    /// Check every setting; the error names the first bad one.
    pub fn validate(&self) -> Result<(), crate::InvalidSetting> {
        let ok = |v: f64, max: f64| v.is_finite() && v > 0.0 && v <= max;
        crate::check(self.rate_hz <= 20_000, "rate_hz", "must be at most 20000 Hz (0: any)")?;
        crate::check(ok(self.watchdog_s, 60.0), "watchdog_s", "must be in (0, 60] s")?;
        crate::check(ok(self.test_volts as f64, 3.0), "test_volts", "must be in (0, 3] V")?;
        crate::check(ok(self.reply_timeout_s, 60.0), "reply_timeout_s", "must be in (0, 60] s")?;
        crate::check(ok(self.latch_timeout_s, 600.0), "latch_timeout_s", "must be in (0, 600] s")
    }
}

/// One item's result.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Item {
    /// The item (see the module's table).
    pub name: &'static str,
    /// Whether the device kept the rule.
    pub passed: bool,
    /// What was seen.
    pub seen: String,
}

/// The result of a check.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CheckReport {
    /// Every item that ran, in order; items that could not run (an earlier one left the device
    /// unusable) are failed with the reason.
    pub items: Vec<Item>,
    /// The device's hello, if it answered.
    pub hello: Option<Hello2>,
    /// The last 0 V and `Stop` were acknowledged.
    pub stop_acknowledged: bool,
    /// Stopped by `interrupted()`.
    pub interrupted: bool,
}

impl CheckReport {
    /// Every item passed.
    pub fn passed(&self) -> bool {
        !self.interrupted && self.items.iter().all(|i| i.passed)
    }
}

/// Every item, in order.
pub const ITEMS: [&str; 12] = [
    "handshake",
    "version",
    "resolution",
    "sampling",
    "clock",
    "late",
    "watchdog",
    "future",
    "non-finite",
    "stop",
    "rearm",
    "latch",
];

/// Why the check cannot go on.
enum Abort {
    /// The link is gone or the device went silent.
    Gone(String),
    /// `interrupted()`.
    Interrupted,
}

/// A sample as received: the frame and its arrival on the host's clock, us.
#[derive(Clone, Copy)]
struct Arrival {
    s: SensorFrame,
    at_us: u64,
}

struct Dev<'a, T: Read + Write, K: Clock> {
    io: T,
    clock: &'a K,
    rx: FrameReader,
    interrupted: &'a dyn Fn() -> bool,
    /// Faults received (an item clears the list before it starts).
    faults: Vec<Fault>,
    /// Hellos received (likewise).
    hellos: Vec<Hello2>,
    /// Frames whose fault code this host does not know.
    unknown_faults: u32,
    last_seq: u32,
    /// The final safe stop: `interrupted()` no longer cuts a wait short.
    stopping: bool,
}

impl<T: Read + Write, K: Clock> Dev<'_, T, K> {
    fn send(&mut self, msg: &Message) -> Result<(), Abort> {
        let f = Frame::new(msg);
        self.io
            .write_all(f.as_bytes())
            .and_then(|_| self.io.flush())
            .map_err(|_| Abort::Gone("the link was lost (a write failed)".into()))
    }

    fn command(&mut self, seq: u32, volts: f32) -> Result<(), Abort> {
        self.send(&Message::Command(CommandFrame { seq, volts }))
    }

    /// The next frame before `deadline_us` (`Ok(None)` when it passes). Faults and hellos are
    /// recorded as they pass.
    fn next(&mut self, deadline_us: u64) -> Result<Option<Message>, Abort> {
        loop {
            while let Some(e) = self.rx.next_event() {
                match e {
                    Event::Frame(m) => {
                        if let Message::Fault(f) = m {
                            self.faults.push(f);
                        } else if let Message::Hello(h) = m {
                            self.hellos.push(Hello2::from(h));
                        } else if let Message::Hello2(h) = m {
                            self.hellos.push(h);
                        }
                        return Ok(Some(m));
                    }
                    Event::UnknownFault(_) => self.unknown_faults += 1,
                    Event::CrcError | Event::Overflow | Event::Garbage => {}
                }
            }
            if !self.stopping && (self.interrupted)() {
                return Err(Abort::Interrupted);
            }
            if self.clock.now_us() > deadline_us {
                return Ok(None);
            }
            let io = &mut self.io;
            match self.rx.refill(|buf| io.read(buf)) {
                Ok(0) => return Err(Abort::Gone("the link was lost (end of stream)".into())),
                Ok(_) => {}
                Err(e) if matches!(e.kind(), IoKind::TimedOut | IoKind::Interrupted) => {}
                Err(_) => return Err(Abort::Gone("the link was lost (a read failed)".into())),
            }
        }
    }

    /// Frames until `deadline_us`, all of them.
    fn drain(&mut self, deadline_us: u64) -> Result<Vec<Message>, Abort> {
        let mut v = Vec::new();
        while let Some(m) = self.next(deadline_us)? {
            v.push(m);
        }
        Ok(v)
    }

    /// The next sample within `timeout_us` (other frames recorded and passed over).
    fn sample(&mut self, timeout_us: u64) -> Result<Option<Arrival>, Abort> {
        let deadline = self.clock.now_us().saturating_add(timeout_us);
        while let Some(m) = self.next(deadline)? {
            if let Some(s) = m.sensor() {
                self.last_seq = s.seq;
                return Ok(Some(Arrival { s, at_us: self.clock.now_us() }));
            }
        }
        Ok(None)
    }

    /// The next sample, or the check cannot go on.
    fn must_sample(&mut self, timeout_us: u64, what: &str) -> Result<Arrival, Abort> {
        self.sample(timeout_us)?.ok_or_else(|| Abort::Gone(format!("no sample within the reply timeout ({what})")))
    }

    /// 0 V for the last sample, then `Stop`; whether `Stop` was acknowledged within
    /// `timeout_us` (samples still on their way are passed over).
    fn safe_stop(&mut self, timeout_us: u64) -> bool {
        self.stopping = true;
        let seq = self.last_seq;
        if self.command(seq, 0.0).and_then(|_| self.send(&Message::Stop)).is_err() {
            return false;
        }
        let deadline = self.clock.now_us().saturating_add(timeout_us);
        loop {
            match self.next(deadline) {
                Ok(Some(Message::Stop)) => return true,
                Ok(Some(_)) => {}
                Ok(None) | Err(_) => return false,
            }
        }
    }
}

/// Run every item against the device on `io` (a port opened with a short read timeout, e.g.
/// 1 ms: reads that time out are how silence is noticed). `interrupted()` is polled between
/// frames; it ends the check with 0 V and `Stop`.
pub fn check_device<T: Read + Write, K: Clock>(
    io: T,
    clock: &K,
    cfg: &CheckConfig,
    interrupted: &dyn Fn() -> bool,
) -> CheckReport {
    let mut dev = Dev {
        io,
        clock,
        rx: FrameReader::new(),
        interrupted,
        faults: Vec::new(),
        hellos: Vec::new(),
        unknown_faults: 0,
        last_seq: 0,
        stopping: false,
    };
    let mut report = CheckReport { items: Vec::new(), hello: None, stop_acknowledged: false, interrupted: false };
    let reply_us = (cfg.reply_timeout_s * 1e6) as u64;
    let outcome = run_items(&mut dev, cfg, &mut report);
    let reason = match outcome {
        Ok(()) => None,
        Err(Abort::Interrupted) => {
            report.interrupted = true;
            Some(String::from("not run: interrupted"))
        }
        Err(Abort::Gone(why)) => Some(format!("not run: {why}")),
    };
    if let Some(why) = reason {
        // The item that was running when it happened fails with the reason, and every later one.
        for name in ITEMS.iter().skip(report.items.len()) {
            report.items.push(Item { name, passed: false, seen: why.clone() });
        }
    }
    report.stop_acknowledged = dev.safe_stop(reply_us);
    if dev.unknown_faults > 0
        && let Some(last) = report.items.last_mut()
    {
        last.seen.push_str(&format!("; {} fault frame(s) of a code this host does not know", dev.unknown_faults));
    }
    report
}

fn item(report: &mut CheckReport, name: &'static str, passed: bool, seen: String) {
    report.items.push(Item { name, passed, seen });
}

/// The IP02's resolutions, for the `resolution` item's remark.
const IP02_CART_M_PER_COUNT: f64 = 22.7485e-6;
const IP02_PENDULUM_RAD_PER_COUNT: f64 = core::f64::consts::TAU / 4096.0;

fn run_items<T: Read + Write, K: Clock>(
    dev: &mut Dev<'_, T, K>,
    cfg: &CheckConfig,
    report: &mut CheckReport,
) -> Result<(), Abort> {
    let reply_us = (cfg.reply_timeout_s * 1e6) as u64;
    let now = |d: &Dev<'_, T, K>| d.clock.now_us();

    // handshake: version 2 first; a device that answers it with `Fault { Protocol }` is
    // greeted again in version 1 (an old single-pendulum device, which the host still runs).
    let mut hello = None;
    let mut refused_v2 = false;
    for version in [PROTOCOL_VERSION, OLDEST_VERSION] {
        dev.faults.clear();
        dev.send(&Message::Hello(Hello {
            version,
            rate_hz: cfg.rate_hz,
            cart_m_per_count: 0.0,
            pendulum_rad_per_count: 0.0,
        }))?;
        let deadline = now(dev) + reply_us;
        while let Some(m) = dev.next(deadline)? {
            match m {
                Message::Hello2(h) => hello = Some(h),
                Message::Hello(h) => hello = Some(Hello2::from(h)),
                Message::Fault(f) if f.code == FaultCode::Protocol => {
                    refused_v2 = true;
                    break;
                }
                _ => continue,
            }
            break;
        }
        if hello.is_some() || !refused_v2 {
            break;
        }
    }
    let Some(h) = hello else {
        return Err(Abort::Gone(format!("no hello within {} s", cfg.reply_timeout_s)));
    };
    report.hello = Some(h);
    let rate_ok = h.rate_hz >= 1 && h.rate_hz <= 20_000 && (cfg.rate_hz == 0 || h.rate_hz == cfg.rate_hz);
    let version_ok = h.version == PROTOCOL_VERSION || (refused_v2 && h.version == OLDEST_VERSION);
    item(
        report,
        "handshake",
        version_ok && rate_ok,
        format!(
            "hello of version {} at {} Hz, {} pendulum (expected version {PROTOCOL_VERSION}, or {OLDEST_VERSION} from a \
             device that refuses {PROTOCOL_VERSION}{})",
            h.version,
            h.rate_hz,
            h.pendulum().name(),
            if cfg.rate_hz == 0 { String::new() } else { format!(", {} Hz", cfg.rate_hz) }
        ),
    );
    if !version_ok || !rate_ok {
        return Err(Abort::Gone("the handshake failed".into()));
    }
    let period_us = 1e6 / h.rate_hz as f64;

    // version
    dev.hellos.clear();
    dev.faults.clear();
    dev.send(&Message::Hello(Hello {
        version: 0xffff,
        rate_hz: cfg.rate_hz,
        cart_m_per_count: 0.0,
        pendulum_rad_per_count: 0.0,
    }))?;
    let got = dev.drain(now(dev) + reply_us / 2)?;
    let protocol_fault = dev.faults.iter().any(|f| f.code == FaultCode::Protocol);
    let samples = got.iter().filter(|m| m.sensor().is_some()).count();
    item(
        report,
        "version",
        protocol_fault && dev.hellos.is_empty() && samples == 0,
        format!(
            "a hello of version 65535: {}, {} hello(s) back, {samples} sample(s)",
            if protocol_fault { "Fault { Protocol }" } else { "no Fault { Protocol }" },
            dev.hellos.len()
        ),
    );

    // resolution
    let usable = |v: f32| v.is_finite() && v > 0.0 && v <= 1e-2;
    let (c, p) = (h.cart_m_per_count, h.pendulum_rad_per_count);
    let remark = |v: f32, ip02: f64| {
        if ((v as f64) / ip02 - 1.0).abs() < 1e-4 { "the IP02's" } else { "not the IP02's; the host reads at it" }
    };
    item(
        report,
        "resolution",
        usable(c) && usable(p),
        format!(
            "cart {:.4e} m/count ({}), pendulum {:.4e} rad/count ({})",
            c,
            remark(c, IP02_CART_M_PER_COUNT),
            p,
            remark(p, IP02_PENDULUM_RAD_PER_COUNT)
        ),
    );

    // sampling and clock: one second of samples, each answered with 0 V.
    dev.send(&Message::Arm)?;
    let n = (h.rate_hz as usize).clamp(10, 200);
    let mut got = Vec::with_capacity(n);
    for _ in 0..n {
        let a = dev.must_sample(reply_us, "after Arm")?;
        dev.command(a.s.seq, 0.0)?;
        got.push(a);
    }
    let first = got[0].s.seq;
    // A gap the device's own stall left (its next sample says DEVICE_OVERRUN) is allowed, as is
    // LATE_COMMAND (this host answered late: a busy host, not the device).
    let overrun = |a: &Arrival| a.s.status & status::DEVICE_OVERRUN != 0;
    let gaps = got.windows(2).filter(|w| w[1].s.seq != w[0].s.seq.wrapping_add(1) && !overrun(&w[1])).count();
    let stalls = got.iter().filter(|a| overrun(a)).count();
    let not_armed = got.iter().filter(|a| a.s.status & status::ARMED == 0).count();
    // WATCHDOG too: a host descheduled past the window (a busy machine) sees the device keep the
    // rule, not break one; the `watchdog` item checks its timing.
    let allowed = status::ARMED | status::DEVICE_OVERRUN | status::LATE_COMMAND | status::WATCHDOG;
    let other_bits = got.iter().filter(|a| a.s.status & !allowed != 0).count();
    let tripped = got.iter().filter(|a| a.s.status & status::WATCHDOG != 0).count();
    let time_bad = got
        .windows(2)
        .filter(|w| {
            let dt = w[1].s.time_us.wrapping_sub(w[0].s.time_us) as i32 as f64;
            let ds = w[1].s.seq.wrapping_sub(w[0].s.seq) as i32 as f64;
            (dt - ds * period_us).abs() > (period_us / 2.0).max(500.0)
        })
        .count();
    let off_nominal =
        got.iter().map(|a| (a.s.time_us as f64 - (a.s.seq as f64 * period_us).round()).abs()).fold(0.0, f64::max);
    let first_status = got[0].s.status;
    item(
        report,
        "sampling",
        first == 0 && gaps == 0 && not_armed == 0 && other_bits == 0 && time_bad == 0,
        format!(
            "{n} samples from seq {first}: {gaps} gap(s), {not_armed} without ARMED, {other_bits} with LIMIT_SWITCH \
             or LATCHED (first status 0x{first_status:02x}), {stalls} device overrun(s), {tripped} with WATCHDOG \
             (this host late), {time_bad} time_us step(s) off by more than half a period, time_us at most \
             {off_nominal:.0} us from k / rate"
        ),
    );
    let span_us = (got[n - 1].at_us - got[0].at_us) as f64;
    let nominal_us = (n - 1) as f64 * period_us;
    let ratio = span_us / nominal_us;
    item(
        report,
        "clock",
        (ratio - 1.0).abs() <= 0.1,
        format!(
            "{} samples in {:.1} ms of the host's clock, {:.1} ms at {} Hz (ratio {ratio:.3}, within 10 % to pass)",
            n - 1,
            span_us / 1e3,
            nominal_us / 1e3,
            h.rate_hz
        ),
    );

    // late: after sample k, a command for k - 1 at the test voltage, then the answer to k.
    let a = dev.must_sample(reply_us, "late")?;
    let k = a.s.seq;
    dev.command(k.wrapping_sub(1), cfg.test_volts)?;
    dev.command(k, 0.0)?;
    let mut bit_at = None;
    for _ in 0..2 {
        let b = dev.must_sample(reply_us, "late")?;
        dev.command(b.s.seq, 0.0)?;
        if b.s.status & status::LATE_COMMAND != 0 && bit_at.is_none() {
            bit_at = Some(b.s.seq);
        }
    }
    item(
        report,
        "late",
        bit_at.is_some(),
        match bit_at {
            Some(s) => {
                format!("a command for seq {} sent after sample {k}: LATE_COMMAND in sample {s}", k.wrapping_sub(1))
            }
            None => format!(
                "a command for seq {} sent after sample {k}: no LATE_COMMAND in the next two",
                k.wrapping_sub(1)
            ),
        },
    );

    // watchdog, future, non-finite: the same trip, three ways of not answering.
    let window = (cfg.watchdog_s * h.rate_hz as f64 - 1e-6).ceil().max(1.0) as u32;
    let expected = window + 1;
    for (name, answer) in
        [("watchdog", None), ("future", Some((10u32, cfg.test_volts))), ("non-finite", Some((0u32, f32::NAN)))]
    {
        let last = dev.must_sample(reply_us, name)?;
        dev.command(last.s.seq, 0.0)?;
        dev.faults.clear();
        let k0 = last.s.seq;
        let mut tripped_at = None;
        let mut seen_after = 0u32;
        let limit = expected + 2 + 10;
        for _ in 0..limit {
            let b = dev.must_sample(reply_us, name)?;
            if let Some((ahead, v)) = answer {
                dev.command(b.s.seq.wrapping_add(ahead), v)?;
            }
            if b.s.status & status::WATCHDOG != 0 {
                tripped_at.get_or_insert(b.s.seq);
                seen_after += 1;
            } else if tripped_at.is_some() {
                break;
            }
            if seen_after > 10 {
                break;
            }
        }
        let wd_faults: Vec<u32> = dev.faults.iter().filter(|f| f.code == FaultCode::Watchdog).map(|f| f.seq).collect();
        // Clear it: fresh 0 V answers until the bit is gone (a second's worth: an answer this
        // host sends late is not fresh).
        let mut cleared_after = None;
        for i in 0..h.rate_hz.clamp(4, 200) {
            let b = dev.must_sample(reply_us, name)?;
            if i > 0 && b.s.status & status::WATCHDOG == 0 {
                cleared_after = Some(i);
                break;
            }
            dev.command(b.s.seq, 0.0)?;
        }
        let what = match answer {
            None => String::from("no command"),
            Some((ahead, v)) if v.is_finite() => format!("commands for seq + {ahead} at {v} V"),
            Some(_) => String::from("NaN commands for the current seq"),
        };
        let (passed, seen) = match tripped_at {
            None => (false, format!("{what} after sample {k0}: no WATCHDOG within {limit} samples")),
            Some(t) => {
                let after = t.wrapping_sub(k0);
                let on_time = after + 1 >= expected && after <= expected + 1;
                let one_fault = wd_faults.len() == 1 && wd_faults[0] == t;
                let held = seen_after > 10 || name != "watchdog";
                let cleared = cleared_after.is_some();
                let timing = format!(
                    "{what} after sample {k0}: WATCHDOG from sample {t} ({after} later; {expected} for {} s at {} Hz)",
                    cfg.watchdog_s, h.rate_hz
                );
                (
                    on_time && one_fault && held && cleared,
                    format!(
                        "{timing}, Fault {{ Watchdog }} at seq {wd_faults:?}{}, {}",
                        if held { "" } else { ", the bit did not hold" },
                        if cleared { "cleared by the next fresh command" } else { "not cleared by fresh commands" }
                    ),
                )
            }
        };
        item(report, name, passed, seen);
    }

    // stop
    let a = dev.must_sample(reply_us, "stop")?;
    dev.command(a.s.seq, 0.0)?;
    dev.send(&Message::Stop)?;
    let deadline = now(dev) + reply_us;
    let mut acked = false;
    while let Some(m) = dev.next(deadline)? {
        if matches!(m, Message::Stop) {
            acked = true;
            break;
        }
    }
    let after: Vec<Message> = if acked { dev.drain(now(dev) + (5.0 * period_us) as u64)? } else { Vec::new() };
    let armed_after = after.iter().filter(|m| m.sensor().is_some_and(|s| s.status & status::ARMED != 0)).count();
    item(
        report,
        "stop",
        acked && armed_after == 0,
        if acked {
            format!("0 V then Stop: acknowledged; {armed_after} armed sample(s) in the 5 periods after")
        } else {
            format!("0 V then Stop: no acknowledgement within {} s", cfg.reply_timeout_s)
        },
    );
    if !acked {
        return Err(Abort::Gone("the device did not acknowledge Stop".into()));
    }

    // rearm
    dev.send(&Message::Arm)?;
    let a = dev.must_sample(reply_us, "Arm after Stop")?;
    dev.command(a.s.seq, 0.0)?;
    item(
        report,
        "rearm",
        a.s.seq == 0 && a.s.status & status::ARMED != 0,
        format!("Arm after Stop: first sample seq {}, status 0x{:02x}", a.s.seq, a.s.status),
    );

    // latch: the cart driven at the test voltage until the device latches.
    dev.faults.clear();
    let m_per_count = h.cart_m_per_count as f64;
    let start = a.s.cart;
    let deadline_us = now(dev) + (cfg.latch_timeout_s * 1e6) as u64;
    let mut latched_at: Option<Arrival> = None;
    let mut window_start = (a.s.cart, a.at_us);
    let mut stuck = false;
    let mut last = a;
    while latched_at.is_none() {
        let b = dev.must_sample(reply_us, "latch")?;
        last = b;
        let x = b.s.cart as f64 * m_per_count;
        if b.s.status & (status::LATCHED | status::LIMIT_SWITCH) != 0 {
            latched_at = Some(b);
            break;
        }
        // The check's own limit: never past the track's end.
        if x.abs() > 0.4 || now(dev) > deadline_us {
            dev.command(b.s.seq, 0.0)?;
            break;
        }
        dev.command(b.s.seq, cfg.test_volts)?;
        if b.at_us - window_start.1 >= 1_000_000 {
            if (b.s.cart - window_start.0).unsigned_abs() <= 2 {
                stuck = true;
                dev.command(b.s.seq, 0.0)?;
                break;
            }
            window_start = (b.s.cart, b.at_us);
        }
    }
    let x_now = last.s.cart as f64 * m_per_count;
    let (passed, seen) = match latched_at {
        None if stuck => (
            false,
            format!(
                "driven at {} V the cart stands at {:.3} m (from {:.3} m) without a latch: a device that zeroed the motor \
                 without saying so, or a cart too stiff for the test voltage (raise --test-volts)",
                cfg.test_volts,
                x_now,
                start as f64 * m_per_count
            ),
        ),
        None => (false, format!("driven at {} V: no latch; the cart reached {x_now:.3} m", cfg.test_volts)),
        Some(b) => {
            // Ten more samples, still commanded: the latch must hold, with no second fault.
            let mut held = true;
            for _ in 0..10 {
                let c = dev.must_sample(reply_us, "latch")?;
                dev.command(c.s.seq, cfg.test_volts)?;
                held &= c.s.status & status::LATCHED != 0 || c.s.status & status::LIMIT_SWITCH != 0;
            }
            let faults: Vec<FaultCode> = dev
                .faults
                .iter()
                .filter(|f| matches!(f.code, FaultCode::SoftLimit | FaultCode::LimitSwitch))
                .map(|f| f.code)
                .collect();
            let x = b.s.cart as f64 * m_per_count;
            (
                held && faults.len() == 1,
                format!(
                    "latched at {x:.3} m (sample {}, status 0x{:02x}), Fault {faults:?}, {}",
                    b.s.seq,
                    b.s.status,
                    if held { "held under 10 further commands" } else { "did not hold under further commands" }
                ),
            )
        }
    };
    item(report, "latch", passed, seen);
    Ok(())
}
