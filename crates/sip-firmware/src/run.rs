//! [`Firmware`]: the main loop of a board: the [`Core`] on a [`Board`], a serial port
//! (`embedded-io` `Read + ReadReady + Write`) and a [`Monotonic`] clock.
//!
//! Call [`Firmware::poll`] as often as the board can (a superloop, or a task woken by the
//! UART and a timer). Each call reads what the host sent (without blocking), acts on every
//! frame, and when a sample deadline has come takes the sample. Deadlines are absolute
//! (`t_arm + k / rate`): a late poll does not shift later samples, and a poll a whole period
//! or more late (the board stalled) skips the missed samples with `DEVICE_OVERRUN` set.

use crate::core::{Core, Tick};
use crate::hal::{Board, Monotonic};
use embedded_io::{Read, ReadReady, Write};
use sip_control::Controller;
use sip_link::protocol::{Frame, FrameReader, Message};

/// Counters of the serial link, device side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkCounters {
    /// Frames written.
    pub frames_sent: u64,
    /// Writes that failed (the frame was lost).
    pub write_errors: u64,
    /// Reads that failed.
    pub read_errors: u64,
}

/// The firmware: core, board, serial port, clock.
pub struct Firmware<B, S, K, C, const N: usize = 4> {
    /// The device logic.
    pub core: Core<C, N>,
    /// The peripherals.
    pub board: B,
    serial: S,
    clock: K,
    rx: FrameReader<64>,
    armed_at_us: Option<u64>,
    next: u64,
    link: LinkCounters,
}

impl<B: Board, S: Read + ReadReady + Write, K: Monotonic, C: Controller<N>, const N: usize> Firmware<B, S, K, C, N> {
    /// The firmware, motor at 0 V, disarmed.
    pub fn new(core: Core<C, N>, mut board: B, serial: S, clock: K) -> Self {
        let _ = board.drive(0.0);
        Self {
            core,
            board,
            serial,
            clock,
            rx: FrameReader::new(),
            armed_at_us: None,
            next: 0,
            link: LinkCounters::default(),
        }
    }

    /// The link counters.
    pub fn link_counters(&self) -> LinkCounters {
        self.link
    }

    /// The decoder's counters of what the host sent.
    pub fn decoder_stats(&self) -> sip_link::protocol::DecoderStats {
        self.rx.stats()
    }

    fn send(&mut self, msg: &Message) {
        let f = Frame::new(msg);
        match self.serial.write_all(f.as_bytes()).and_then(|_| self.serial.flush()) {
            Ok(()) => self.link.frames_sent += 1,
            Err(_) => self.link.write_errors += 1,
        }
    }

    fn send_tick(&mut self, t: &Tick) {
        if let Some(f) = t.fault {
            self.send(&Message::Fault(f));
        }
        self.send(&t.sample);
    }

    /// Arm from the board (a button, or standalone without a host): as if the host sent `Arm`.
    pub fn arm(&mut self) {
        let _ = self.core.on_message(Message::Arm);
        self.after_message();
    }

    fn after_message(&mut self) {
        match (self.core.is_armed(), self.armed_at_us) {
            (true, None) => {
                let now = self.clock.now_us();
                self.armed_at_us = Some(now);
                self.next = 0;
            }
            (false, Some(_)) => self.armed_at_us = None,
            _ => {}
        }
    }

    /// Read and act on what the host sent, then take the sample when its deadline has come.
    /// Returns true when a sample was taken.
    pub fn poll(&mut self) -> bool {
        self.receive();
        let Some(t0) = self.armed_at_us else {
            return false;
        };
        let period_us = 1e6 / self.core.config().rate_hz as f64;
        let due = |k: u64| t0 + libm::round(k as f64 * period_us) as u64;
        let now = self.clock.now_us();
        if now < due(self.next) {
            return false;
        }
        if self.next > 0 {
            let missed = ((now - due(self.next)) as f64 / period_us) as u64;
            if missed > 0 {
                for _ in 0..missed {
                    self.core.end_period_stalled();
                }
                self.core.overrun();
                self.next += missed;
            }
            if let Some(f) = self.core.end_period() {
                self.send(&Message::Fault(f));
            }
            if let Some(f) = self.core.drive(&mut self.board) {
                self.send(&Message::Fault(f));
            }
        }
        let tick = self.core.take_sample(&mut self.board);
        self.send_tick(&tick);
        self.next += 1;
        true
    }

    fn receive(&mut self) {
        loop {
            while let Some(m) = self.rx.next_frame() {
                let (reply, fault) = self.core.on_message_driving(m, &mut self.board);
                if let Some(f) = fault {
                    self.send(&Message::Fault(f));
                }
                if let Some(r) = reply {
                    self.send(&r);
                }
                self.after_message();
            }
            match self.serial.read_ready() {
                Ok(true) => {}
                Ok(false) => return,
                Err(_) => {
                    self.link.read_errors += 1;
                    return;
                }
            }
            let serial = &mut self.serial;
            match self.rx.refill(|buf| serial.read(buf)) {
                Ok(0) => return,
                Ok(_) => {}
                Err(_) => {
                    self.link.read_errors += 1;
                    return;
                }
            }
        }
    }
}
