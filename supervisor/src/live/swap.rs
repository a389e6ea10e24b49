//! `asv swap`: asks a running supervisor, over its run's iceoryx2 services, to replace the
//! active controller, and waits for the answer. Both ends check what they are given: the
//! client the run id (before anything touches iceoryx2) and its paths, the supervisor every
//! request it receives (anyone who can write to the run's services could send one).

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{anyhow, Result};
use asv_controller::ControllerKind;
use asv_ipc::samples::{SwapReply, SwapRequest, SWAP_TEXT_LEN};
use asv_ipc::{monotonic_ns, Session};

use crate::live::registry::{self, SessionInfo};
use crate::output::BadInput;

pub use crate::live::registry::RUN_TAG;

/// Checks a `--run` value: exactly a run id `asv run` makes (the trailing `_` optional);
/// returns it normalised.
pub fn parse_run_id(run: &str) -> Result<String, BadInput> {
    asv_ipc::parse_unique_prefix(RUN_TAG, run).ok_or_else(|| {
        BadInput(format!(
            "--run: {run:?} is not a run id (they look like asv_0123456789abcdef_; see asv status)"
        ))
    })
}

/// The running session `run` names (default: the only one). Unknown, malformed or ambiguous
/// choices are bad input; an unusable registry is not.
pub fn find_session(run: Option<&str>) -> Result<SessionInfo> {
    let wanted = run.map(parse_run_id).transpose()?;
    let sessions = registry::list()?;
    match (wanted, sessions.as_slice()) {
        (Some(id), _) => sessions
            .iter()
            .find(|s| s.run == id)
            .cloned()
            .ok_or_else(|| {
                BadInput(format!("--run: no running session {id} (see asv status)")).into()
            }),
        (None, [one]) => Ok(one.clone()),
        (None, []) => Err(BadInput("no running session (start one with asv run)".into()).into()),
        (None, _) => Err(BadInput(format!(
            "{} sessions are running; name one with --run (see asv status)",
            sessions.len()
        ))
        .into()),
    }
}

/// Why `path` cannot be started as a controller, if it cannot: it must be a regular file
/// (after symlinks) with an execute bit that this user may execute.
pub fn not_executable(path: &Path) -> Option<String> {
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) => return Some(e.to_string()),
    };
    if !meta.is_file() {
        return Some("not a regular file".into());
    }
    let Ok(c) = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()) else {
        return Some("contains a NUL byte".into());
    };
    // SAFETY: `c` is a valid NUL-terminated path; access only reads it.
    let may_run = unsafe { libc::access(c.as_ptr(), libc::X_OK) } == 0;
    if meta.permissions().mode() & 0o111 == 0 || !may_run {
        return Some("not executable".into());
    }
    not_a_program(path)
}

/// Why the kernel would refuse to execute `path` (ENOEXEC), if it would: it must start with
/// ELF's magic number or a `#!` interpreter line. A script without `#!` runs in a shell
/// from a terminal, but `exec` refuses it.
fn not_a_program(path: &Path) -> Option<String> {
    use std::io::Read;
    use std::os::unix::fs::OpenOptionsExt;
    let mut head = [0u8; 4];
    let read = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .and_then(|f| f.take(4).read(&mut head));
    match read {
        Err(e) => Some(e.to_string()),
        Ok(_) if head == *b"\x7fELF" || head.starts_with(b"#!") => None,
        Ok(_) => Some(
            "not a program: neither an ELF binary nor a script starting with a #! line \
             (add e.g. #!/bin/sh or #!/usr/bin/env python3)"
                .into(),
        ),
    }
}

/// `path` as a controller binary to start: absolute (the supervisor starts it from anywhere)
/// and executable; otherwise bad input naming `flag`.
pub fn controller_bin(path: &Path, flag: &str) -> Result<PathBuf, BadInput> {
    let abs = std::fs::canonicalize(path)
        .map_err(|e| BadInput(format!("{flag} {}: {e}", path.display())))?;
    match not_executable(&abs) {
        Some(why) => Err(BadInput(format!("{flag} {}: {why}", path.display()))),
        None => Ok(abs),
    }
}

/// Largest scenario file a swap may name (real ones are a few KiB).
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// Loads the scenario a swap names without blocking or reading without bound: a regular
/// file (a FIFO or device is refused without waiting on it) of at most
/// [`MAX_SCENARIO_BYTES`]. `Err` is the reason, for the user or the reply.
pub fn check_scenario(path: &Path) -> Result<(), String> {
    use asv_files::read::{read_text, Links};
    let text = read_text(path, MAX_SCENARIO_BYTES, Links::Follow)
        .map_err(|e| format!("--scenario {}: {e}", path.display()))?;
    asv_node::scenario::Scenario::parse(path, &text).map_err(|e| e.to_string())?;
    Ok(())
}

/// `SwapRequest::kind` of a request without a kind: the `--bin` names its own law.
pub const NO_KIND: u32 = 0;

/// Why a swap request without a kind and without a `--bin` is refused (by the client and,
/// for a client that skipped that check, by the supervisor).
const NEITHER_KIND_NOR_BIN: &str = "name a controller kind, or a --bin that names its own";

/// `SwapRequest::kind` for a controller kind ([`NO_KIND`] is "none").
pub fn kind_to_wire(kind: ControllerKind) -> u32 {
    match kind {
        ControllerKind::Pid => 1,
        ControllerKind::FuzzyPid => 2,
    }
}

/// The kind of a request back; `None` for a value no client of ours sends.
pub fn kind_from_wire(kind: u32) -> Option<ControllerKind> {
    match kind {
        1 => Some(ControllerKind::Pid),
        2 => Some(ControllerKind::FuzzyPid),
        _ => None,
    }
}

/// A swap request as the supervisor acts on it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckedSwap {
    /// The new controller's built-in kind; `None` for a `bin` that names its own law.
    pub kind: Option<ControllerKind>,
    /// Another controller binary, absolute, executable.
    pub bin: Option<PathBuf>,
    /// Another scenario file for its settings, absolute and valid.
    pub scenario: Option<String>,
}

/// The supervisor's check of a received request (the client's checks may be bypassed):
/// a known kind, texts within their buffers and UTF-8, absolute paths, an executable
/// regular `--bin` and a loadable `--scenario`. `Err` is the reason sent back.
pub fn check_request(r: &SwapRequest) -> Result<CheckedSwap, String> {
    let kind = match r.kind {
        NO_KIND => None,
        k => Some(kind_from_wire(k).ok_or("unknown controller kind")?),
    };
    let text = |b: &[u8; SWAP_TEXT_LEN], n: u32, what: &str| -> Result<Option<String>, String> {
        let n = usize::try_from(n).ok().filter(|n| *n <= SWAP_TEXT_LEN);
        let n = n.ok_or_else(|| format!("{what}: longer than {SWAP_TEXT_LEN} bytes"))?;
        let t = std::str::from_utf8(&b[..n]).map_err(|_| format!("{what}: not UTF-8"))?;
        if t.is_empty() {
            return Ok(None);
        }
        if !Path::new(t).is_absolute() || t.contains('\0') {
            return Err(format!("{what} {t}: not an absolute path"));
        }
        Ok(Some(t.to_string()))
    };
    let bin = text(&r.bin, r.bin_len, "--bin")?;
    if let Some(why) = bin.as_deref().and_then(|b| not_executable(Path::new(b))) {
        return Err(format!("--bin {}: {why}", bin.unwrap_or_default()));
    }
    if kind.is_none() && bin.is_none() {
        return Err(NEITHER_KIND_NOR_BIN.into());
    }
    let scenario = text(&r.scenario, r.scenario_len, "--scenario")?;
    if let Some(s) = &scenario {
        check_scenario(Path::new(s))?;
    }
    Ok(CheckedSwap {
        kind,
        bin: bin.map(PathBuf::from),
        scenario,
    })
}

/// The outcome of a swap.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Swapped {
    /// Epoch of the new controller.
    pub epoch: u32,
    /// Its first tick.
    pub tick: u64,
    /// The supervisor's words.
    pub message: String,
}

fn put(dst: &mut [u8; SWAP_TEXT_LEN], text: &str, what: &str) -> Result<u32> {
    let b = text.as_bytes();
    if b.len() > SWAP_TEXT_LEN {
        return Err(BadInput(format!("{what}: path longer than {SWAP_TEXT_LEN} bytes")).into());
    }
    dst[..b.len()].copy_from_slice(b);
    Ok(b.len() as u32)
}

/// The request for a swap to `kind`, `bin` and/or `scenario`, checked as the caller's own
/// input first (exit 2), before any session is looked for: a missing binary is the caller's
/// mistake whatever run it names.
pub fn swap_request(
    kind: Option<ControllerKind>,
    bin: Option<&Path>,
    scenario: Option<&Path>,
) -> Result<SwapRequest> {
    let mut req = SwapRequest {
        id: monotonic_ns() ^ u64::from(std::process::id()),
        kind: kind.map_or(NO_KIND, kind_to_wire),
        ..SwapRequest::default()
    };
    if kind.is_none() && bin.is_none() {
        return Err(BadInput(NEITHER_KIND_NOR_BIN.into()).into());
    }
    if let Some(b) = bin {
        let abs = controller_bin(b, "--bin")?;
        req.bin_len = put(&mut req.bin, &abs.display().to_string(), "--bin")?;
    }
    if let Some(s) = scenario {
        check_scenario(s).map_err(BadInput)?;
        let abs = std::fs::canonicalize(s)
            .map_err(|e| BadInput(format!("--scenario {}: {e}", s.display())))?;
        req.scenario_len = put(&mut req.scenario, &abs.display().to_string(), "--scenario")?;
    }
    Ok(req)
}

/// Sends `req` ([`swap_request`]) to `session` and waits up to `timeout` for the reply (or
/// until its supervisor is gone, or a signal: then [`Interrupted`](crate::output::Interrupted)).
pub fn request_swap(session: &SessionInfo, req: SwapRequest, timeout: Duration) -> Result<Swapped> {
    let result = exchange(session, req, timeout);
    // Had the run ended meanwhile, joining it re-created files no one else will remove.
    let run_left = asv_ipc::list_nodes(&session.run).is_ok_and(|n| !n.iter().any(|n| n.alive()));
    if run_left {
        let _ = asv_ipc::remove_prefix_files(&session.run);
    }
    match result {
        Err(e) if asv_ipc::termination_requested() => Err(crate::output::Interrupted(format!(
            "interrupted while waiting for run {}'s answer (the swap may still happen; see asv status): {e:#}",
            session.run
        ))
        .into()),
        r => r,
    }
}

/// Sends `req` over the run's swap services and waits for its reply.
fn exchange(session: &SessionInfo, req: SwapRequest, timeout: Duration) -> Result<Swapped> {
    let run = &session.run;
    let node = Session::open(run, &format!("swap-{}", std::process::id()))?;
    let replies = node.receiver::<SwapReply>()?;
    let requests = node.sender::<SwapRequest>()?;
    // The supervisor's poller sees the request at its next drain (every 10 ms).
    requests.send(req)?;
    let give_up = monotonic_ns() + timeout.as_nanos() as u64;
    loop {
        if asv_ipc::termination_requested() {
            return Err(anyhow!("signal received"));
        }
        match replies.recv_until_ns(give_up.min(monotonic_ns() + 50_000_000))? {
            Some(r) if r.id == req.id => {
                let n = (r.message_len as usize).min(r.message.len());
                let message = String::from_utf8_lossy(&r.message[..n]).to_string();
                return if r.status == 0 {
                    Ok(Swapped {
                        epoch: r.epoch,
                        tick: r.tick,
                        message,
                    })
                } else {
                    Err(anyhow!("swap refused: {message}"))
                };
            }
            Some(_) => {}
            None => {
                if !session.is_live() {
                    return Err(anyhow!("run {run} ended before answering"));
                }
                if monotonic_ns() >= give_up {
                    return Err(anyhow!("no answer from run {run} within {timeout:?}"));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(bin: &str, scenario: &str) -> SwapRequest {
        let mut r = SwapRequest {
            kind: kind_to_wire(ControllerKind::FuzzyPid),
            ..SwapRequest::default()
        };
        r.bin_len = put(&mut r.bin, bin, "--bin").expect("fits");
        r.scenario_len = put(&mut r.scenario, scenario, "--scenario").expect("fits");
        r
    }

    #[test]
    fn run_ids_other_than_the_supervisors_are_bad_input() {
        assert_eq!(
            parse_run_id("asv_0123456789abcdef").expect("valid"),
            "asv_0123456789abcdef_"
        );
        let e = parse_run_id("../../etc").expect_err("refused");
        assert_eq!(
            e.to_string(),
            "--run: \"../../etc\" is not a run id (they look like asv_0123456789abcdef_; see asv status)"
        );
    }

    #[test]
    fn the_supervisor_refuses_requests_it_cannot_act_on() {
        let me = std::env::current_exe().expect("test binary");
        let me = me.to_str().expect("UTF-8 path");
        let ok = check_request(&request(me, "")).expect("an executable is accepted");
        assert_eq!(ok.bin.as_deref(), Some(Path::new(me)));
        assert_eq!(ok.kind, Some(ControllerKind::FuzzyPid));
        assert_eq!(check_request(&request("", "")).expect("defaults").bin, None);
        let mut own = request(me, "");
        own.kind = NO_KIND;
        assert_eq!(
            check_request(&own).expect("a bin names its own law").kind,
            None
        );
        own.bin_len = 0;
        assert_eq!(
            check_request(&own).expect_err("neither"),
            "name a controller kind, or a --bin that names its own"
        );

        let refused = |bin: &str, scenario: &str| {
            check_request(&request(bin, scenario)).expect_err("refused")
        };
        assert_eq!(
            refused("/etc/passwd", ""),
            "--bin /etc/passwd: not executable"
        );
        assert_eq!(refused("/etc", ""), "--bin /etc: not a regular file");
        assert!(refused("/nonexistent/asv-controller", "")
            .starts_with("--bin /nonexistent/asv-controller: No such file or directory"));
        assert_eq!(
            refused("bin/ctl", ""),
            "--bin bin/ctl: not an absolute path"
        );
        assert_eq!(
            refused("", "/nonexistent.toml"),
            "--scenario /nonexistent.toml: No such file or directory (os error 2)"
        );
        // Neither waited on nor read without bound.
        assert_eq!(
            refused("", "/dev/zero"),
            "--scenario /dev/zero: not a regular file (a character device)"
        );
        let dir = tempfile::tempdir().expect("temp dir");
        let fifo = dir.path().join("fifo");
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).expect("no NUL");
        // SAFETY: `c` is a valid path; mkfifo only reads it.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let fifo = fifo.to_str().expect("UTF-8");
        assert_eq!(
            refused("", fifo),
            format!("--scenario {fifo}: not a regular file (a named pipe)")
        );
        let big = dir.path().join("big.toml");
        let f = std::fs::File::create(&big).expect("create");
        f.set_len(MAX_SCENARIO_BYTES + 1).expect("grow");
        let big = big.to_str().expect("UTF-8");
        assert_eq!(
            refused("", big),
            format!("--scenario {big}: larger than {MAX_SCENARIO_BYTES} bytes")
        );

        let mut r = request("", "");
        r.bin_len = SWAP_TEXT_LEN as u32 + 1;
        assert_eq!(
            check_request(&r).expect_err("refused"),
            format!("--bin: longer than {SWAP_TEXT_LEN} bytes")
        );
        let mut r = request("", "");
        r.bin[..2].copy_from_slice(&[0xff, 0xfe]);
        r.bin_len = 2;
        assert_eq!(check_request(&r).expect_err("refused"), "--bin: not UTF-8");
        let mut r = request("", "");
        r.kind = 99;
        assert_eq!(
            check_request(&r).expect_err("refused"),
            "unknown controller kind"
        );
    }
}
