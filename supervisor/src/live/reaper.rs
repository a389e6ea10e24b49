//! The last line of defence against orphans: a tiny process that outlives the supervisor
//! just long enough to end the process groups of its children.
//!
//! Every child of a run is the leader of its own process group, and dies with the supervisor
//! through `PR_SET_PDEATHSIG`. That reaches the child alone: a user's controller script that
//! forked (`sleep 300 &`) would leave its grandchildren running after a SIGKILL of the
//! supervisor. So the supervisor forks this reaper once, before its first child, and tells it
//! through a pipe which process groups are live. The reaper holds only the pipe's read end;
//! when the supervisor dies, however it dies, the pipe reaches end-of-file and the reaper
//! sends SIGTERM to every group still listed, then SIGKILL to what is left after
//! [`TERM_GRACE`], and exits.
//! A supervisor that leaves normally has already ended its groups, so the reaper exits at
//! once.
//!
//! The reaper is forked twice (so it is not the supervisor's child and `wait` never sees
//! it), runs in its own session (so no terminal signal reaches it), closes every other file
//! descriptor (so it holds none of the run's files, sockets or locks) and, between `fork`
//! and `_exit`, calls only async-signal-safe functions on stack memory.

use std::os::fd::RawFd;
use std::sync::OnceLock;
use std::time::Duration;

/// How long the groups get between SIGTERM and SIGKILL once the supervisor is gone: our own
/// processes leave their iceoryx2 files clean in that time (an orphaned plant waits 300 ms
/// for its peers, then removes the run's files).
const TERM_GRACE: Duration = Duration::from_secs(3);
/// How often the reaper looks whether the groups have ended during the grace.
const TERM_POLL: Duration = Duration::from_millis(20);
/// Groups the reaper can hold at once; a run has a plant, a reference and a few controllers.
const CAPACITY: usize = 1024;
/// The reaper's name in `ps`.
const NAME: &[u8] = b"asv-reaper\0";

/// The pipe's write end, once the reaper runs (`None`: it could not be started).
static WRITER: OnceLock<Option<RawFd>> = OnceLock::new();

/// Asks the reaper to end process group `pgid` should the supervisor die.
pub fn watch(pgid: i32) {
    send(pgid);
}

/// The group `pgid` is ended (its leader is about to be reaped): no longer the reaper's.
pub fn forget(pgid: i32) {
    send(-pgid);
}

fn send(record: i32) {
    let Some(fd) = *WRITER.get_or_init(start) else {
        return;
    };
    let bytes = record.to_ne_bytes();
    // SAFETY: a valid buffer of 4 bytes; a pipe write of at most PIPE_BUF bytes is atomic.
    // A failed write (the reaper was killed) leaves the children to PR_SET_PDEATHSIG.
    unsafe { libc::write(fd, bytes.as_ptr().cast(), bytes.len()) };
}

/// Forks the reaper; the write end of its pipe, or `None` with a warning.
fn start() -> Option<RawFd> {
    match fork_reaper() {
        Ok(fd) => Some(fd),
        Err(e) => {
            tracing::warn!("no reaper for the children's process groups: {e}");
            None
        }
    }
}

fn fork_reaper() -> std::io::Result<RawFd> {
    let mut fds = [0; 2];
    // SAFETY: fds has room for the two descriptors.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    let (read, write) = (fds[0], fds[1]);
    // SAFETY: the child calls only async-signal-safe functions until it exits (below).
    let first = unsafe { libc::fork() };
    if first == 0 {
        // SAFETY: in the first child: fork again and leave, so the reaper is adopted.
        unsafe {
            if libc::fork() == 0 {
                reaper_main(read, write);
            }
            libc::_exit(0);
        }
    }
    // SAFETY: our own descriptor, not used again.
    unsafe { libc::close(read) };
    if first < 0 {
        let e = std::io::Error::last_os_error();
        // SAFETY: likewise.
        unsafe { libc::close(write) };
        return Err(e);
    }
    let mut status = 0;
    // SAFETY: reaps the first child, which exits at once.
    while unsafe { libc::waitpid(first, &mut status, 0) } < 0
        && std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted
    {}
    Ok(write)
}

/// The reaper: lists groups until end-of-file, then ends them. Async-signal-safe only.
///
/// # Safety
/// Called only in a freshly forked child.
unsafe fn reaper_main(read: RawFd, write: RawFd) -> ! {
    libc::close(write);
    libc::setsid();
    close_all_but(read);
    libc::prctl(libc::PR_SET_NAME, NAME.as_ptr());
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP, libc::SIGQUIT] {
        libc::signal(sig, libc::SIG_DFL);
    }
    let mut groups = [0i32; CAPACITY];
    let mut live = 0usize;
    let mut buf = [0u8; 256];
    loop {
        let n = libc::read(read, buf.as_mut_ptr().cast(), buf.len());
        if n < 0 && *libc::__errno_location() == libc::EINTR {
            continue;
        }
        if n <= 0 {
            break;
        }
        // Records are written whole (4 bytes, atomically), so reads hold whole records.
        for rec in buf[..n as usize].chunks_exact(4) {
            let v = i32::from_ne_bytes([rec[0], rec[1], rec[2], rec[3]]);
            live = update(&mut groups, live, v);
        }
    }
    end_groups(&groups[..live]);
    libc::_exit(0);
}

/// Adds (`v > 0`) or removes (`v < 0`) a group; the new count.
fn update(groups: &mut [i32; CAPACITY], live: usize, v: i32) -> usize {
    if v > 0 {
        if live < CAPACITY {
            groups[live] = v;
            return live + 1;
        }
        return live;
    }
    let pgid = v.saturating_neg();
    match groups[..live].iter().position(|g| *g == pgid) {
        Some(i) => {
            groups[i] = groups[live - 1];
            live - 1
        }
        None => live,
    }
}

/// SIGTERM to every group; SIGKILL to those still there after [`TERM_GRACE`].
///
/// # Safety
/// Async-signal-safe calls only.
unsafe fn end_groups(groups: &[i32]) {
    for g in groups {
        libc::kill(-g, libc::SIGTERM);
    }
    let poll = libc::timespec {
        tv_sec: 0,
        tv_nsec: TERM_POLL.as_nanos() as libc::c_long,
    };
    let mut waited = Duration::ZERO;
    // A group is there while kill(-g, 0) finds a member (zombies included).
    while waited < TERM_GRACE && groups.iter().any(|g| libc::kill(-g, 0) == 0) {
        libc::nanosleep(&poll, std::ptr::null_mut());
        waited += TERM_POLL;
    }
    for g in groups {
        libc::kill(-g, libc::SIGKILL);
    }
}

/// Closes every descriptor but `keep`.
///
/// # Safety
/// Async-signal-safe calls only.
unsafe fn close_all_but(keep: RawFd) {
    let max = libc::c_uint::MAX;
    let keep = keep as libc::c_uint;
    if keep > 0 {
        libc::syscall(libc::SYS_close_range, 0, keep - 1, 0);
    }
    libc::syscall(libc::SYS_close_range, keep + 1, max, 0);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_are_added_removed_and_bounded() {
        let mut g = [0i32; CAPACITY];
        let mut live = 0;
        for v in [10, 20, 30] {
            live = update(&mut g, live, v);
        }
        live = update(&mut g, live, -20);
        assert_eq!(&g[..live], &[10, 30]);
        live = update(&mut g, live, -99);
        assert_eq!(live, 2, "an unknown group changes nothing");
        for v in 0..2 * CAPACITY as i32 {
            live = update(&mut g, live, 1000 + v);
        }
        assert_eq!(live, CAPACITY, "never more than it holds");
        assert_eq!(update(&mut g, live, i32::MIN), CAPACITY, "no overflow");
    }
}
