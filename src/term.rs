//! Standard output and standard error as a long-running command must treat them: a terminal
//! that hangs up, a pipe whose reader has gone or a full disk never stops the work (a rig keeps
//! its safe stop, a training run keeps its files).
//!
//! * [`note!`](crate::note) / [`status!`](crate::status): a line (or a partial line) on
//!   standard error whose failure is ignored (the `eprintln!` of this crate: `eprintln!`
//!   panics when the write fails).
//! * [`Lenient`]: standard output for the commands. A write never fails: the first error is
//!   kept and later output is discarded, so a command goes on to write its files and ends with
//!   its own exit status. [`Lenient::flush`] reports the kept error, for a command whose output
//!   *is* its result (a stream of rows) and which may as well stop.

use std::io::{self, Write};

/// A line on standard error (format arguments as `eprintln!`); a failed write is ignored.
#[macro_export]
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// [`note!`] without the newline (a status line redrawn in place).
#[macro_export]
macro_rules! status {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let mut e = std::io::stderr();
        let _ = write!(e, $($arg)*);
        let _ = e.flush();
    }};
}

/// A writer whose writes never fail (see the [module docs](self)).
#[derive(Debug)]
pub struct Lenient<W> {
    inner: W,
    lost: Option<io::Error>,
    discarded: u64,
}

impl<W: Write> Lenient<W> {
    /// Wrap `inner`.
    pub fn new(inner: W) -> Self {
        Self { inner, lost: None, discarded: 0 }
    }

    /// The first write error, if any (the output after it was discarded).
    pub fn lost(&self) -> Option<&io::Error> {
        self.lost.as_ref()
    }

    /// Bytes discarded after the first error.
    pub fn discarded(&self) -> u64 {
        self.discarded
    }
}

impl<W: Write> Write for Lenient<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.lost.is_none() {
            if let Err(e) = self.inner.write_all(buf) {
                self.lost = Some(e);
            } else {
                return Ok(buf.len());
            }
        }
        self.discarded += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        if self.lost.is_none()
            && let Err(e) = self.inner.flush()
        {
            self.lost = Some(e);
        }
        match &self.lost {
            None => Ok(()),
            Some(e) => Err(io::Error::new(e.kind(), format!("standard output: {e}"))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sink that fails after `ok` bytes.
    struct Failing {
        ok: usize,
    }

    impl Write for Failing {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if buf.len() > self.ok {
                return Err(io::Error::from(io::ErrorKind::BrokenPipe));
            }
            self.ok -= buf.len();
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn writes_never_fail_and_flush_reports_the_first_error() {
        let mut w = Lenient::new(Failing { ok: 4 });
        assert!(writeln!(w, "abc").is_ok());
        assert!(w.lost().is_none() && w.flush().is_ok());
        assert!(writeln!(w, "more than four").is_ok(), "a failed write is not an error");
        assert!(writeln!(w, "and later").is_ok());
        assert_eq!(w.lost().map(|e| e.kind()), Some(io::ErrorKind::BrokenPipe));
        assert_eq!(w.discarded(), 15 + 10);
        assert_eq!(w.flush().unwrap_err().kind(), io::ErrorKind::BrokenPipe);
    }
}
