//! Process chores: the parent-death guard (files are written through `asv_files`).

/// Asks the kernel for SIGTERM when the parent (the supervisor) dies, which iceoryx2's
/// handler turns into a termination request: a killed supervisor leaves no bridge behind.
pub fn die_with_parent() {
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
    // The parent may have died before the call: we were re-parented to init already.
    // SAFETY: getppid has no preconditions.
    if unsafe { libc::getppid() } == 1 {
        std::process::exit(1);
    }
}
