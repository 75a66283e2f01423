//! Integration tests of the `sip` and `train` binaries (one test binary).

mod cli;
mod eval;
mod export;
mod hil;
mod regression;
mod reliability;
