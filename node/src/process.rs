//! What a loop process does for itself at start-up: logging, the parent-death guard,
//! real-time scheduling where permitted, and clean-up when orphaned.

use std::time::Duration;

/// Logs to stderr at `warn` unless `RUST_LOG` says otherwise, in colour only where
/// [`colour_on_stderr`] allows.
pub fn init_process_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn,iceoryx2=error"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(colour_on_stderr())
        .try_init();
}

/// Whether stderr may carry colour: a terminal, and `NO_COLOR` unset or empty
/// (<https://no-color.org>). Logs piped to a file or read by a test carry no escapes.
pub fn colour_on_stderr() -> bool {
    use std::io::IsTerminal;
    let no_color = std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty());
    !no_color && std::io::stderr().is_terminal()
}

/// The supervisor's pid, as it was when this process started.
static PARENT: std::sync::OnceLock<i32> = std::sync::OnceLock::new();

/// Exits this process (SIGTERM, which iceoryx2 turns into a termination request) when the
/// supervisor that started it dies, so a killed supervisor leaves no orphans.
pub fn die_with_parent() {
    // SAFETY: getppid has no preconditions.
    let _ = PARENT.set(unsafe { libc::getppid() });
    // SAFETY: prctl(PR_SET_PDEATHSIG) only sets a flag of the calling process.
    unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGTERM as libc::c_ulong,
            0,
            0,
            0,
        );
    }
    // Timer wake-ups as precise as the kernel allows (the default slack is 50 µs).
    // SAFETY: prctl(PR_SET_TIMERSLACK) only sets a value of the calling thread.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
    }
    // The parent may have died before the call: then we were re-parented already.
    // SAFETY: getppid has no preconditions.
    if unsafe { libc::getppid() } == 1 {
        std::process::exit(1);
    }
}

/// When the supervisor died (this process was re-parented), nobody else will remove the
/// run's iceoryx2 files: the plant does, once its peers have had a moment to exit.
pub fn clean_up_if_orphaned(prefix: &str) {
    // SAFETY: getppid has no preconditions.
    let now = unsafe { libc::getppid() };
    if PARENT.get().is_none_or(|p| *p == now) {
        return;
    }
    std::thread::sleep(Duration::from_millis(300));
    let _ = asv_ipc::cleanup_dead_nodes(prefix);
    let _ = asv_ipc::remove_prefix_files(prefix);
}

/// Applies SCHED_FIFO at `priority` and locks memory, warning (not failing) where the
/// system does not permit it.
pub fn apply_rt_priority(priority: Option<i32>, who: &str) {
    let Some(priority) = priority else { return };
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: valid pointer to a sched_param; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        tracing::warn!(
            "{who}: SCHED_FIFO priority {priority} not permitted ({}); running with normal scheduling",
            std::io::Error::last_os_error()
        );
    } else {
        tracing::info!("{who}: SCHED_FIFO priority {priority}");
    }
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        tracing::warn!(
            "{who}: mlockall not permitted ({}); pages may fault",
            std::io::Error::last_os_error()
        );
    }
}

/// The CPUs this process may run on (`sched_getaffinity`), ascending.
pub fn allowed_cpus() -> std::io::Result<Vec<usize>> {
    // SAFETY: cpu_set_t is plain data; all zeros is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: a valid pointer to a set of the size given; pid 0 is the calling thread.
    if unsafe { libc::sched_getaffinity(0, std::mem::size_of_val(&set), &mut set) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok((0..libc::CPU_SETSIZE as usize)
        // SAFETY: CPU_ISSET reads the set only, within its size.
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect())
}

/// Pins every thread of this process (so those it starts later too) to `cpus`; returns the
/// CPUs it then may run on, as the kernel reads them back.
pub fn pin_to_cpus(cpus: &[usize]) -> std::io::Result<Vec<usize>> {
    // SAFETY: cpu_set_t is plain data; all zeros is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        if c >= libc::CPU_SETSIZE as usize {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("CPU {c} is beyond the largest this system numbers"),
            ));
        }
        // SAFETY: c is within the set's size (checked above).
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // Every thread: one started before this call (a runtime's helper) would otherwise stay
    // where it was.
    let mut tids: Vec<libc::pid_t> = std::fs::read_dir("/proc/self/task")?
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
        .collect();
    if tids.is_empty() {
        tids.push(0);
    }
    for tid in tids {
        // SAFETY: a valid pointer to a set of the size given.
        if unsafe { libc::sched_setaffinity(tid, std::mem::size_of_val(&set), &set) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    allowed_cpus()
}
