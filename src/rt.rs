//! `sip deploy --rt-priority` and `--cpu`: real-time scheduling and CPU affinity for the loop's
//! thread (Linux), each a clear message where the system refuses it.

/// Ask for SCHED_FIFO at `priority` (1-99) for the calling thread. `Err` says why not.
pub fn fifo(priority: u8) -> Result<(), String> {
    let param = libc::sched_param { sched_priority: i32::from(priority) };
    // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r == 0 {
        return Ok(());
    }
    let e = std::io::Error::last_os_error();
    Err(match e.raw_os_error() {
        Some(libc::EPERM) => format!(
            "SCHED_FIFO priority {priority} is not permitted for this user ({e}): run as root, grant \
             CAP_SYS_NICE, or raise the rtprio limit (ulimit -r); the loop runs at normal priority"
        ),
        _ => format!("SCHED_FIFO priority {priority} failed ({e}); the loop runs at normal priority"),
    })
}

/// The calling thread's scheduling policy is SCHED_FIFO.
pub fn is_fifo() -> bool {
    // SAFETY: no arguments beyond the pid of the calling thread.
    unsafe { libc::sched_getscheduler(0) == libc::SCHED_FIFO }
}

/// Pin the calling thread to `cpu`. `Err` says why not (e.g. no such CPU).
pub fn pin(cpu: usize) -> Result<(), String> {
    let max = 8 * std::mem::size_of::<libc::cpu_set_t>();
    if cpu >= max {
        return Err(format!("CPU {cpu} is beyond the {max} this build can address"));
    }
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes within it (cpu < max).
    let r = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if r == 0 { Ok(()) } else { Err(format!("cannot pin to CPU {cpu}: {}", std::io::Error::last_os_error())) }
}
