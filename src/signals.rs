//! One handler for every terminating signal: SIGINT (Ctrl-C), SIGTERM (`kill`, a service
//! manager) and SIGHUP (a closed terminal) all set the same flag, which every long-running
//! command polls to stop safely (0 V on a rig) and keep what it has.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// The process's stop flag, with the handler installed on first use (once per process; a
/// failure to install it, which only happens when something else owns the signals, leaves the
/// default behaviour). The flag is cleared for the command that asks.
pub fn stop_flag() -> Arc<AtomicBool> {
    let flag = FLAG
        .get_or_init(|| {
            let flag = Arc::new(AtomicBool::new(false));
            let f = flag.clone();
            let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
            flag
        })
        .clone();
    flag.store(false, Ordering::SeqCst);
    flag
}

/// True when a stop signal arrived since the last [`stop_flag`] (false before any command
/// asked for the flag).
pub fn raised() -> bool {
    FLAG.get().is_some_and(|f| f.load(Ordering::SeqCst))
}
