//! Running sessions, so that `asv status` can list them and `asv swap` can find one: each
//! supervisor keeps a small JSON entry in the user's private registry folder while it runs.
//!
//! The folder ([`dir`]) is `$XDG_RUNTIME_DIR/asv` when that is our own real directory, else
//! `<temp dir>/asv-<uid>`; it is created 0700 and refused if it is a symlink, someone else's
//! or open to group or others, because whoever can write into it can point `asv swap` at
//! any process. Entries are replaced atomically (temp file + rename) and read without
//! following symlinks. An entry names a live session only if its pid is a real pid and that
//! process is the very one that wrote it (same start time, same executable): pids are reused.

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use asv_node::scenario::Scenario;

/// The tag of the run ids `asv run` makes (`asv_<16 hex>_`, see [`asv_ipc::unique_prefix`]).
pub const RUN_TAG: &str = "asv";

/// Longest entry read; a real one is ~300 bytes and [`MAX_LISTED_CONTROLLERS`] controllers of
/// ~100 bytes, anything bigger is not ours.
const MAX_ENTRY_BYTES: u64 = 16 << 10;

/// The suffix of a bridge's counters in the registry folder (not a session entry).
pub const BRIDGE_STATS: &str = ".bridge.json";

/// Controllers an entry lists at most: the active one and the newest others.
pub const MAX_LISTED_CONTROLLERS: usize = 16;

/// A controller of a running session, as `asv status` lists it (as `ros2 control
/// list_controllers` does).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ControllerState {
    /// The instance, e.g. `fuzzy-pid#2`.
    pub controller: String,
    /// `active` (its commands are applied), `standby` (started for a swap or a scheduled
    /// one: shadowing until its tick), `fallback` (the local law shadowing a controller
    /// ashore), `joined` (ashore, waiting for `asv swap --remote`), `leaving` (superseded,
    /// exiting) or `ended` (its process is gone).
    pub state: String,
    /// How it came to be: `initial`, `swap`, `restart`, `remote` or `fallback`.
    pub origin: String,
    /// Its process, on this host (none for a controller ashore).
    pub pid: Option<u32>,
}

/// Why the registry cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// The folder is unsafe or cannot be created (the reason is part of the message, not a
    /// source, so that `{:#}` says it once).
    #[error("session registry: {0}")]
    Dir(asv_ipc::IpcError),
    /// Reading or writing an entry failed.
    #[error("session registry: {path}: {cause}")]
    Io {
        /// The entry or temp file.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// An entry this process wrote cannot be read back (changed by someone else).
    #[error("session registry: {path}: {reason}")]
    Entry {
        /// The entry.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
}

impl From<asv_ipc::IpcError> for RegistryError {
    fn from(e: asv_ipc::IpcError) -> Self {
        RegistryError::Dir(e)
    }
}

/// One running session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionInfo {
    /// The run's id (its iceoryx2 prefix), for `asv swap --run`.
    pub run: String,
    /// The supervisor's pid.
    pub pid: u32,
    /// The supervisor's start time (clock ticks after boot, `/proc/PID/stat` field 22), which
    /// tells it apart from a later process with the same pid.
    pub start_time: u64,
    /// The supervisor's executable (`/proc/PID/exe`).
    pub exe: PathBuf,
    /// Scenario name.
    pub scenario: String,
    /// Active controller, e.g. `fuzzy-pid#2`.
    pub controller: String,
    /// Unix time the run started, s.
    pub started: u64,
    /// `realtime` or `lockstep` (empty in entries of older versions).
    #[serde(default)]
    pub mode: String,
    /// Ticks the run is to last.
    #[serde(default)]
    pub ticks: u64,
    /// Ticks done (applied commands recorded), as of `updated`.
    #[serde(default)]
    pub tick: u64,
    /// Deadline misses so far.
    #[serde(default)]
    pub deadline_misses: u64,
    /// Realtime: the plant's wake-up lateness p99 so far, µs.
    #[serde(default)]
    pub wake_p99_us: f64,
    /// The run's output folder, once its first row is written.
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Unix time of these figures, s (the supervisor updates them every second).
    #[serde(default)]
    pub updated: u64,
    /// The run's controllers and their states, as of `updated` (empty in entries of older
    /// versions, and until the first update).
    #[serde(default)]
    pub controllers: Vec<ControllerState>,
}

impl SessionInfo {
    /// This process's entry for run `run`.
    pub fn for_this_process(run: &str, scenario: &str, controller: &str) -> Option<SessionInfo> {
        let pid = std::process::id();
        Some(SessionInfo {
            run: run.to_string(),
            pid,
            start_time: process_start_time(pid)?,
            exe: process_exe(pid)?,
            scenario: scenario.to_string(),
            controller: controller.to_string(),
            started: unix_now(),
            mode: String::new(),
            ticks: 0,
            tick: 0,
            deadline_misses: 0,
            wake_p99_us: 0.0,
            out: None,
            updated: unix_now(),
            controllers: Vec::new(),
        })
    }

    /// Whether the process that wrote this entry is still running: the pid is a real one
    /// (1..=i32::MAX; 0 and values that wrap to negative would make `kill` address process
    /// groups), it is alive and not a zombie, and it started when the entry says and runs
    /// the same executable.
    pub fn is_live(&self) -> bool {
        if i32::try_from(self.pid).map_or(true, |p| p <= 0) {
            return false;
        }
        process_start_time(self.pid) == Some(self.start_time)
            && process_exe(self.pid).as_deref() == Some(self.exe.as_path())
    }
}

/// Seconds since the Unix epoch.
fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// Field 22 (start time) of `/proc/PID/stat`; `None` if there is no such process or it is a
/// zombie.
pub fn process_start_time(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The name (field 2) is parenthesised and may hold spaces or ')': fields 3.. follow the
    // last ')'.
    let mut rest = stat.rsplit_once(')')?.1.split_whitespace();
    if rest.next()? == "Z" {
        return None;
    }
    rest.nth(22 - 4)?.parse().ok()
}

/// `/proc/PID/exe`, without the ` (deleted)` the kernel appends once the file was replaced
/// (a rebuilt `asv` is still the same program).
pub fn process_exe(pid: u32) -> Option<PathBuf> {
    let exe = std::fs::read_link(format!("/proc/{pid}/exe")).ok()?;
    let text = exe.to_str()?;
    Some(PathBuf::from(
        text.strip_suffix(" (deleted)").unwrap_or(text),
    ))
}

/// The registry folder (see the module docs), created 0700 if missing.
pub fn dir() -> Result<PathBuf, RegistryError> {
    // SAFETY: geteuid has no preconditions and cannot fail.
    let uid = unsafe { libc::geteuid() };
    let runtime = std::env::var_os("XDG_RUNTIME_DIR")
        .map(PathBuf::from)
        .filter(|d| d.is_absolute())
        .filter(|d| std::fs::symlink_metadata(d).is_ok_and(|m| m.is_dir() && m.uid() == uid));
    let d = match runtime {
        Some(r) => r.join("asv"),
        None => std::env::temp_dir().join(format!("asv-{uid}")),
    };
    asv_ipc::ensure_private_dir(&d)?;
    Ok(d)
}

/// Registers this process's run; returns the entry to remove at the end.
pub fn register(
    run: &str,
    scenario: &Scenario,
    controller: &str,
    lockstep: bool,
) -> Result<PathBuf, RegistryError> {
    let d = dir()?;
    let entry = d.join(format!("{run}.json"));
    let mut info = SessionInfo::for_this_process(run, &scenario.name, &format!("{controller}#1"))
        .ok_or_else(|| RegistryError::Entry {
        path: entry,
        reason: "cannot read this process's /proc entry".into(),
    })?;
    info.mode = if lockstep { "lockstep" } else { "realtime" }.into();
    info.ticks = scenario.ticks();
    write_entry(&d, &info)
}

/// Changes this process's entry with `change` (and stamps `updated`).
pub fn update(path: &Path, change: impl FnOnce(&mut SessionInfo)) -> Result<(), RegistryError> {
    let mut info = read_entry(path)?.ok_or_else(|| RegistryError::Entry {
        path: path.to_owned(),
        reason: "not a session entry".into(),
    })?;
    change(&mut info);
    info.updated = unix_now();
    let d = path.parent().ok_or_else(|| RegistryError::Entry {
        path: path.to_owned(),
        reason: "has no folder".into(),
    })?;
    write_entry(d, &info)?;
    Ok(())
}

/// Records a new active controller in this process's entry.
pub fn update_controller(path: &Path, controller: &str) -> Result<(), RegistryError> {
    update(path, |info| info.controller = controller.to_string())
}

/// Writes `info` as `<dir>/<run>.json`, atomically ([`asv_files::replace_file`]: a new 0600
/// file of this writer's own, never a symlink, renamed over the entry), so readers see the old
/// entry or the new.
pub fn write_entry(dir: &Path, info: &SessionInfo) -> Result<PathBuf, RegistryError> {
    // The run id becomes a file name: no '/', no "..".
    asv_ipc::validate_prefix(&info.run)?;
    let entry = dir.join(format!("{}.json", info.run));
    let text = serde_json::to_string(info).map_err(|e| RegistryError::Entry {
        path: entry.clone(),
        reason: e.to_string(),
    })?;
    asv_files::replace_file(&entry, text.as_bytes()).map_err(|e| RegistryError::Io {
        path: e.path,
        cause: e.cause,
    })?;
    Ok(entry)
}

/// Reads an entry without following a symlink; `None` if it is not a regular file, is
/// larger than an entry can be, or is not an entry.
pub fn read_entry(path: &Path) -> Result<Option<SessionInfo>, RegistryError> {
    let io = |cause| RegistryError::Io {
        path: path.to_owned(),
        cause,
    };
    let file = match asv_files::open_regular(path, asv_files::Links::Refuse) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::InvalidInput => return Ok(None),
        Err(e) => return Err(io(e)),
    };
    match asv_files::read_bounded(file, MAX_ENTRY_BYTES) {
        Ok(text) => Ok(serde_json::from_str(&text).ok()),
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::FileTooLarge | std::io::ErrorKind::InvalidData
            ) =>
        {
            Ok(None)
        }
        Err(e) => Err(io(e)),
    }
}

/// The live sessions in `dir`, oldest first; entries that are not live sessions (dead or
/// reused pids, garbage, symlinks) are removed. Temp files of writers are left alone.
pub fn list_in(dir: &Path) -> Result<Vec<SessionInfo>, RegistryError> {
    let entries = std::fs::read_dir(dir).map_err(|cause| RegistryError::Io {
        path: dir.to_owned(),
        cause,
    })?;
    let mut out = Vec::new();
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name();
        let name = name.to_string_lossy();
        // A bridge's counters (`<run>.bridge.json`, live::run::remote::stats_path) live here
        // too until their run reads them: not an entry, and not this lister's to remove (it
        // removed them under another run's `asv status`, and timing.json lost `remote`).
        if name.starts_with('.') || !name.ends_with(".json") || name.ends_with(BRIDGE_STATS) {
            continue;
        }
        match read_entry(&path) {
            Ok(Some(info)) if asv_ipc::parse_unique_prefix(RUN_TAG, &info.run).is_none() => {
                // Not written by asv run (a path, say): named, never used, removed.
                tracing::warn!(
                    "session registry: {}: run id {:?} is not a run id; entry removed",
                    path.display(),
                    info.run
                );
                let _ = std::fs::remove_file(&path);
            }
            Ok(Some(info)) if info.is_live() && format!("{}.json", info.run) == name => {
                out.push(info)
            }
            // Vanished meanwhile (its run ended).
            Err(RegistryError::Io { cause, .. })
                if cause.kind() == std::io::ErrorKind::NotFound => {}
            _ => {
                let _ = std::fs::remove_file(&path);
            }
        }
    }
    out.sort_by_key(|i| (i.started, i.run.clone()));
    Ok(out)
}

/// The live sessions of this user (see [`list_in`]).
pub fn list() -> Result<Vec<SessionInfo>, RegistryError> {
    list_in(&dir()?)
}

/// How long a run's files must have been left unchanged before a run with no live process is
/// taken for dead: a run that is starting up has its first files a moment before its first
/// iceoryx2 node (whose liveness is what counts afterwards).
pub const STALE_AFTER: std::time::Duration = std::time::Duration::from_secs(2);

/// Removes the shared memory of this user's runs whose processes are all dead (killed at
/// once, so nobody cleaned up): iceoryx2 lists none of their nodes alive, no live registry
/// entry names them, and their files are older than [`STALE_AFTER`]. A live run's files and
/// another user's are never touched. Returns the runs removed; failures are warnings, since
/// the caller (`asv run`, `asv status`) has work of its own to do.
pub fn sweep_dead_runs() -> Vec<asv_ipc::StaleRun> {
    let live: Vec<String> = match list() {
        Ok(sessions) => sessions.into_iter().map(|s| s.run).collect(),
        Err(e) => {
            // Said by the caller, which needs the registry too (or only warns without it).
            tracing::debug!("not looking for dead runs' files: {e}");
            return Vec::new();
        }
    };
    let is_live = |p: &str| live.iter().any(|r| r == p);
    match asv_ipc::remove_stale_runs(RUN_TAG, STALE_AFTER, &is_live) {
        Ok(removed) => removed,
        Err(e) => {
            tracing::warn!("could not remove dead runs' files: {e}");
            Vec::new()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch() -> tempfile::TempDir {
        use std::os::unix::fs::PermissionsExt;
        let d = tempfile::tempdir().expect("temp dir");
        std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o700)).expect("chmod");
        asv_ipc::ensure_private_dir(d.path()).expect("tempdir is private");
        d
    }

    fn me(run: &str) -> SessionInfo {
        SessionInfo::for_this_process(run, "circular", "pid#1").expect("own /proc entry")
    }

    #[test]
    fn this_process_is_a_live_session_and_a_reused_pid_is_not() {
        let d = scratch();
        let info = me("asv_00000000000000aa_");
        assert!(info.is_live());
        let path = write_entry(d.path(), &info).expect("written");
        let mode = std::fs::metadata(&path).expect("stat").mode() & 0o7777;
        assert_eq!(mode, 0o600);
        assert_eq!(list_in(d.path()).expect("list"), vec![info.clone()]);

        let other_start = SessionInfo {
            start_time: info.start_time + 1,
            ..info.clone()
        };
        assert!(
            !other_start.is_live(),
            "same pid, later start: another process"
        );
        let other_exe = SessionInfo {
            exe: PathBuf::from("/usr/bin/not-asv"),
            ..info.clone()
        };
        assert!(!other_exe.is_live(), "same pid, other program");
        let escape = SessionInfo {
            run: "../escape".into(),
            ..info.clone()
        };
        let e = write_entry(d.path(), &escape).expect_err("a run id is a file name");
        assert!(
            e.to_string()
                .starts_with("session registry: invalid prefix"),
            "{e}"
        );
        for pid in [0, u32::MAX, i32::MAX as u32 + 1] {
            let bad = SessionInfo {
                pid,
                ..info.clone()
            };
            assert!(!bad.is_live(), "pid {pid} is no process");
        }
    }

    #[test]
    fn updates_are_atomic_so_a_reader_never_misses_the_session() {
        let d = scratch();
        let info = me("asv_00000000000000bb_");
        let path = write_entry(d.path(), &info).expect("written");
        let writer = {
            let path = path.clone();
            std::thread::spawn(move || {
                for i in 0..500 {
                    update_controller(&path, &format!("fuzzy-pid#{i}")).expect("update");
                }
            })
        };
        let mut reads = 0;
        while !writer.is_finished() {
            let seen = list_in(d.path()).expect("list");
            assert_eq!(
                seen.len(),
                1,
                "read {reads}: the entry was seen half written"
            );
            reads += 1;
        }
        writer.join().expect("writer");
        let last = list_in(d.path()).expect("list");
        assert_eq!(last[0].controller, "fuzzy-pid#499");
        let names: Vec<String> = std::fs::read_dir(d.path())
            .expect("read dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            vec!["asv_00000000000000bb_.json".to_string()],
            "no temp file left"
        );
    }

    /// A bridge's counters wait in the registry folder for their run: listing the sessions
    /// (any `asv status`) leaves them alone; a garbage entry beside them is removed.
    #[test]
    fn a_bridges_counters_are_no_entry_and_are_left_alone() {
        let d = scratch();
        let stats = d
            .path()
            .join(format!("asv_00000000000000dd_{BRIDGE_STATS}"));
        std::fs::write(&stats, "{\"forwarded\":{}}").expect("counters");
        std::fs::write(d.path().join("garbage.json"), "{").expect("garbage");
        assert!(list_in(d.path()).expect("list").is_empty());
        assert!(stats.is_file(), "the counters are there still");
        assert!(!d.path().join("garbage.json").exists(), "garbage removed");
    }

    #[test]
    fn symlinked_oversized_and_misnamed_entries_are_removed() {
        let d = scratch();
        let info = me("asv_00000000000000cc_");
        let real = write_entry(d.path(), &info).expect("written");
        let link = d.path().join("asv_00000000000000dd_.json");
        std::os::unix::fs::symlink(&real, &link).expect("symlink");
        let big = d.path().join("asv_00000000000000ee_.json");
        std::fs::write(&big, " ".repeat(5000)).expect("write");
        let renamed = d.path().join("asv_00000000000000ff_.json");
        std::fs::write(&renamed, serde_json::to_string(&info).expect("json")).expect("write");
        assert_eq!(list_in(d.path()).expect("list"), vec![info]);
        for p in [&link, &big, &renamed] {
            assert!(
                std::fs::symlink_metadata(p).is_err(),
                "{} removed",
                p.display()
            );
        }
        assert!(real.exists());
    }
}
