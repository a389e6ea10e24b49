//! The session registry and a run's shared memory let no one else in, and `asv swap` checks
//! what it is given at both ends. Every test has its own registry (`XDG_RUNTIME_DIR` points
//! at a private temp folder), so parallel tests never see each other's sessions.

mod support;

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use asv::live::registry::{self, SessionInfo};
use asv_ipc::samples::{SwapReply, SwapRequest};
use support::{asv_run, repo, run_files, spawn_loop, KillOnDrop};

/// An unprivileged user for the second-user checks (when the tests run as root).
const OTHER_UID: u32 = 65534;

fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() }
}

/// A private folder to serve as `XDG_RUNTIME_DIR` (tempfile makes them 0755 under umask 022).
fn runtime_dir() -> tempfile::TempDir {
    let d = tempfile::tempdir().expect("temp dir");
    std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o700)).expect("chmod");
    d
}

/// `asv ARGS` with its registry under `runtime`.
fn asv_in(runtime: &Path, args: &[&str]) -> Output {
    support::asv_command()
        .args(args)
        .current_dir(repo())
        .env("XDG_RUNTIME_DIR", runtime)
        .env_remove("RUST_LOG")
        .stdin(Stdio::null())
        .output()
        .expect("the asv binary starts")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn entry_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("registry folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A registry entry naming `pid`, otherwise as this process would write it.
fn entry(run: &str, pid: u32) -> SessionInfo {
    SessionInfo {
        pid,
        ..SessionInfo::for_this_process(run, "circular", "pid#1").expect("own /proc entry")
    }
}

#[test]
fn status_lists_only_entries_whose_process_is_the_one_that_wrote_them() {
    let rt = runtime_dir();
    let reg = rt.path().join("asv");
    asv_ipc::ensure_private_dir(&reg).expect("registry folder");
    let mut sleep = Command::new("sleep")
        .arg("30")
        .spawn()
        .expect("sleep starts");
    let sleep_pid = sleep.id();
    let sleep_start = registry::process_start_time(sleep_pid).expect("sleep's start time");
    let asv_exe = PathBuf::from(env!("CARGO_BIN_EXE_asv"));
    let not_sessions = [
        entry("asv_0000000000000001_", 0),
        entry("asv_0000000000000002_", 4_294_967_295),
        entry("asv_0000000000000003_", i32::MAX as u32 + 1),
        // A live process of another program, with its true start time.
        SessionInfo {
            start_time: sleep_start,
            exe: asv_exe.clone(),
            ..entry("asv_0000000000000004_", sleep_pid)
        },
        // A live pid, but not the process that registered (it started at another time).
        SessionInfo {
            start_time: sleep_start + 1,
            exe: registry::process_exe(sleep_pid).expect("sleep's exe"),
            ..entry("asv_0000000000000005_", sleep_pid)
        },
    ];
    for info in &not_sessions {
        registry::write_entry(&reg, info).expect("entry written");
    }
    // This test process is alive and wrote its own entry: a session as far as the registry
    // can tell.
    let me = entry("asv_0000000000000006_", std::process::id());
    registry::write_entry(&reg, &me).expect("entry written");

    let o = asv_in(rt.path(), &["status"]);
    let _ = sleep.kill();
    let _ = sleep.wait();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let listed = text(&o.stdout);
    let rows: Vec<Vec<&str>> = listed
        .lines()
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(rows.len(), 2, "a header and one session: {listed}");
    let pid = std::process::id().to_string();
    assert_eq!(
        rows[1][..4],
        ["asv_0000000000000006_", pid.as_str(), "circular", "pid#1"],
        "{listed}"
    );
    let o = asv_in(rt.path(), &["status", "--json"]);
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("a JSON array");
    let runs: Vec<&str> = json
        .as_array()
        .expect("an array")
        .iter()
        .filter_map(|s| s["run"].as_str())
        .collect();
    assert_eq!(runs, ["asv_0000000000000006_"]);
    assert_eq!(
        entry_names(&reg),
        vec!["asv_0000000000000006_.json".to_string()],
        "entries of pid 0, pid 4294967295, pid 2^31 and of a live `sleep` are removed"
    );
}

#[test]
fn an_unsafe_registry_folder_is_refused() {
    let rt = runtime_dir();
    let reg = rt.path().join("asv");
    let elsewhere = rt.path().join("elsewhere");
    std::fs::create_dir(&elsewhere).expect("mkdir");
    std::os::unix::fs::symlink(&elsewhere, &reg).expect("symlink");
    for args in [&["status"][..], &["swap", "pid"][..]] {
        let o = asv_in(rt.path(), args);
        assert_eq!(o.status.code(), Some(1), "asv {args:?}");
        assert_eq!(
            text(&o.stderr),
            format!("error: session registry: {}: is a symlink\n", reg.display())
        );
    }
    assert!(
        entry_names(&elsewhere).is_empty(),
        "nothing written through the symlink"
    );

    std::fs::remove_file(&reg).expect("rm symlink");
    std::fs::create_dir(&reg).expect("mkdir");
    std::fs::set_permissions(&reg, std::fs::Permissions::from_mode(0o777)).expect("chmod");
    let o = asv_in(rt.path(), &["status"]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(
        text(&o.stderr),
        format!(
            "error: session registry: {}: is open to group or others (mode 777); expected 700\n",
            reg.display()
        )
    );
}

#[test]
fn a_runtime_dir_that_is_not_a_real_folder_of_ours_is_not_used() {
    let rt = runtime_dir();
    let tmp = runtime_dir();
    let link = rt.path().join("runtime-link");
    let target = rt.path().join("target");
    std::fs::create_dir(&target).expect("mkdir");
    std::os::unix::fs::symlink(&target, &link).expect("symlink");
    let o = support::asv_command()
        .arg("status")
        .env("XDG_RUNTIME_DIR", &link)
        .env("TMPDIR", tmp.path())
        .output()
        .expect("asv starts");
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(text(&o.stdout), "no running sessions\n");
    assert!(
        entry_names(&target).is_empty(),
        "no registry behind a symlink"
    );
    let fallback = tmp.path().join(format!("asv-{}", euid()));
    let meta = std::fs::symlink_metadata(&fallback).expect("fallback registry created");
    assert!(meta.is_dir());
    assert_eq!(meta.mode() & 0o7777, 0o700);
    assert_eq!(meta.uid(), euid());
}

#[test]
fn malformed_run_ids_are_usage_errors() {
    let rt = runtime_dir();
    for bad in [
        "../../etc",
        "",
        "asv_0123456789ABCDEF_",
        "asv_0123456789abcdef_x",
    ] {
        let o = asv_in(rt.path(), &["swap", "pid", "--run", bad]);
        assert_eq!(o.status.code(), Some(2), "--run {bad:?}");
        assert_eq!(
            text(&o.stderr),
            format!(
                "error: --run: {bad:?} is not a run id (they look like asv_0123456789abcdef_; \
                 see asv status)\n"
            )
        );
    }
}

#[test]
fn a_swap_to_a_run_that_does_not_exist_fails_at_once_and_leaves_nothing() {
    let rt = runtime_dir();
    let run = asv_ipc::unique_prefix("asv");
    let o = asv_in(rt.path(), &["swap", "fuzzy-pid", "--run", &run]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert_eq!(
        text(&o.stderr),
        format!("error: --run: no running session {run} (see asv status)\n")
    );
    assert_eq!(run_files(&run), Vec::<String>::new());
}

/// A realtime run registered under `runtime`; returns it once `asv status` lists it.
fn start_session(runtime: &Path, out: &Path, duration: &str) -> (KillOnDrop, String) {
    let (guard, prefix) = spawn_loop(
        asv_run(&[
            "config/circular.toml",
            "--duration",
            duration,
            "--out",
            out.to_str().expect("UTF-8 temp path"),
        ])
        .env("XDG_RUNTIME_DIR", runtime),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let o = asv_in(runtime, &["status"]);
        if text(&o.stdout).contains(&prefix) {
            return (guard, prefix);
        }
        assert!(
            Instant::now() < deadline,
            "asv status never listed {prefix}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits for the run to end; returns its output.
fn finish(mut guard: KillOnDrop) -> Output {
    guard
        .0
        .take()
        .expect("child")
        .wait_with_output()
        .expect("run ends")
}

/// Sends a raw swap request (bypassing the `asv swap` client's own checks) and returns the
/// supervisor's answer.
fn raw_swap(prefix: &str, bin: &str) -> String {
    let session = asv_ipc::Session::open(prefix, "perm-test").expect("join the run");
    let replies = session.receiver::<SwapReply>().expect("replies");
    let requests = session.sender::<SwapRequest>().expect("requests");
    let mut req = SwapRequest {
        id: 0x5eed ^ asv_ipc::monotonic_ns(),
        kind: asv::live::swap::kind_to_wire(asv_controller::ControllerKind::FuzzyPid),
        ..SwapRequest::default()
    };
    req.bin[..bin.len()].copy_from_slice(bin.as_bytes());
    req.bin_len = bin.len() as u32;
    requests.send(req).expect("request sent");
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let r = replies
            .recv_until_ns(asv_ipc::monotonic_ns() + 50_000_000)
            .expect("receive");
        if let Some(r) = r.filter(|r| r.id == req.id) {
            assert_eq!(r.status, 1, "the supervisor refuses --bin {bin}");
            return text(&r.message[..r.message_len as usize]);
        }
        assert!(Instant::now() < deadline, "no answer to the raw request");
    }
}

#[test]
fn swaps_with_a_bad_bin_are_refused_at_both_ends_and_the_run_goes_on() {
    let rt = runtime_dir();
    let out = tempfile::tempdir().expect("temp dir");
    let (guard, prefix) = start_session(rt.path(), out.path(), "10");
    let dir = tempfile::tempdir().expect("temp dir");
    let missing = dir.path().join("missing");
    let missing = missing.to_str().expect("UTF-8");
    for (bin, why) in [
        ("/etc/passwd", "not executable".to_string()),
        ("/etc", "not a regular file".to_string()),
        (
            missing,
            "No such file or directory (os error 2)".to_string(),
        ),
    ] {
        let o = asv_in(
            rt.path(),
            &["swap", "fuzzy-pid", "--run", &prefix, "--bin", bin],
        );
        assert_eq!(o.status.code(), Some(2), "--bin {bin}: {}", text(&o.stderr));
        assert_eq!(text(&o.stderr), format!("error: --bin {bin}: {why}\n"));
        assert_eq!(
            raw_swap(&prefix, bin),
            format!("--bin {bin}: {why}"),
            "the supervisor checks the request itself"
        );
    }

    // A valid swap still goes through (after a restart the slow machine may force, asked
    // again as the refusal says).
    let deadline = Instant::now() + Duration::from_secs(20);
    let o = loop {
        let o = asv_in(rt.path(), &["swap", "fuzzy-pid", "--run", &prefix]);
        if o.status.success() || !text(&o.stderr).ends_with("try again\n") {
            break o;
        }
        assert!(Instant::now() < deadline, "{}", text(&o.stderr));
        std::thread::sleep(Duration::from_millis(200));
    };
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert!(
        // Epoch 2, or later if the machine was slow enough for a restart first.
        text(&o.stdout).starts_with(&format!("{prefix}: fuzzy-pid#"))
            && text(&o.stdout).contains(" active from tick "),
        "{}",
        text(&o.stdout)
    );
    let o = finish(guard);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let t = support::timing(out.path());
    assert_eq!(t["ticks"], 1000);
    assert_eq!(
        t["swaps"].as_array().expect("swaps").len(),
        1,
        "only the valid request swapped: {t}"
    );
    assert_eq!(run_files(&prefix), Vec::<String>::new());
}

/// Whether `uid` may open `path` for writing (a child process that switches to `uid`).
fn writable_by(uid: u32, path: &str) -> bool {
    as_uid(uid, "exec 3>>\"$1\"", &[Path::new(path)])
}

/// The binaries `asv run` starts as another user, copied with the scenario into a folder of
/// their own that every user may read and enter: the clone may sit under a folder closed to
/// them (a 0700 home, `/root`, `mktemp -d`). Removed when dropped, also when the test fails.
struct SharedInstall(tempfile::TempDir);

impl SharedInstall {
    /// The loop binaries beside `asv`, as `asv` looks for them.
    const BINARIES: [&'static str; 4] = ["asv", "asv-plant", "asv-controller", "asv-reference"];
    const SCENARIO: &'static str = "config/circular.toml";

    /// Copies them for `uid` under `/tmp` (not `$TMPDIR`, which may be private too); fails
    /// with what to do where `uid` still cannot reach them.
    fn for_uid(uid: u32) -> Self {
        let dir = tempfile::Builder::new()
            .prefix("asv-shared-install-")
            .tempdir_in("/tmp")
            .expect("a folder under /tmp");
        let bins = support::process_binaries();
        for name in Self::BINARIES {
            let to = dir.path().join(name);
            std::fs::copy(bins.join(name), &to)
                .unwrap_or_else(|e| panic!("copying {} to {}: {e}", name, to.display()));
            std::fs::set_permissions(&to, std::fs::Permissions::from_mode(0o755)).expect("chmod");
        }
        let config = dir.path().join("config");
        std::fs::create_dir(&config).expect("mkdir config");
        std::fs::set_permissions(&config, std::fs::Permissions::from_mode(0o755)).expect("chmod");
        let scenario = dir.path().join(Self::SCENARIO);
        std::fs::copy(repo().join(Self::SCENARIO), &scenario).expect("copying the scenario");
        std::fs::set_permissions(&scenario, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        // Last, so that nobody else can see the folder before it is complete.
        std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755))
            .expect("chmod");
        let asv = dir.path().join("asv");
        assert!(
            as_uid(uid, "test -x \"$1\" && test -r \"$2\"", &[&asv, &scenario]),
            "uid {uid} cannot execute {} or read {}: /tmp must be open to every user",
            asv.display(),
            scenario.display()
        );
        SharedInstall(dir)
    }

    /// `asv ARGS` as `uid` from this folder, with none of our registry, temp or log settings.
    fn asv_as(&self, uid: u32, args: &[&str]) -> Command {
        use std::os::unix::process::CommandExt;
        let mut c = Command::new(self.0.path().join("asv"));
        c.args(args)
            .current_dir(self.0.path())
            .env_remove("XDG_RUNTIME_DIR")
            .env_remove("TMPDIR")
            .env_remove("RUST_LOG")
            .uid(uid)
            .gid(uid)
            .stdin(Stdio::null());
        c
    }
}

/// Whether `sh -c SCRIPT sh ARGS…` succeeds as `uid`.
fn as_uid(uid: u32, script: &str, args: &[&Path]) -> bool {
    use std::os::unix::process::CommandExt;
    Command::new("/bin/sh")
        .args(["-c", script, "sh"])
        .args(args)
        .uid(uid)
        .gid(uid)
        .stderr(Stdio::null())
        .status()
        .expect("sh starts")
        .success()
}

/// A folder under `/tmp` that belongs to `uid` (0700), removed when dropped.
fn folder_of(uid: u32) -> tempfile::TempDir {
    let d = tempfile::Builder::new()
        .prefix("asv-perm-")
        .tempdir_in("/tmp")
        .expect("a folder under /tmp");
    std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o700)).expect("chmod");
    std::os::unix::fs::chown(d.path(), Some(uid), Some(uid)).expect("chown");
    d
}

#[test]
fn every_file_of_a_run_is_private_and_another_user_runs_beside_it() {
    let rt = runtime_dir();
    let out = tempfile::tempdir().expect("temp dir");
    let (guard, prefix) = start_session(rt.path(), out.path(), "4");
    let root = asv_ipc::iceoryx2_root();
    // (path, mode, owner) of every file of the run; files a restart or a status query
    // removes while we look are gone, not wrong.
    let files: Vec<(String, u32, u32)> = run_files(&prefix)
        .into_iter()
        .filter_map(|f| {
            let m = std::fs::symlink_metadata(&f).ok()?;
            Some((f, m.mode() & 0o7777, m.uid()))
        })
        .collect();
    let segment = files
        .iter()
        .map(|(f, _, _)| f.clone())
        .find(|f| f.starts_with("/dev/shm/") && f.ends_with(".global_mgmt"))
        .unwrap_or_else(|| panic!("the run's global_mgmt segment: {files:#?}"));
    assert!(
        files
            .iter()
            .any(|(f, _, _)| Path::new(f).starts_with(&root)),
        "files under {}: {files:#?}",
        root.display()
    );
    for (f, mode, uid) in &files {
        assert_eq!(*uid, euid(), "owned by us: {mode:o} {uid} {f}");
        assert_eq!(
            mode & 0o077,
            0,
            "nothing for group or others: {mode:o} {uid} {f}"
        );
    }
    let mut dirs = vec![root.clone()];
    dirs.extend(["services", "nodes"].map(|d| root.join(d)));
    for d in &dirs {
        let m = std::fs::symlink_metadata(d).expect("root folder");
        assert!(m.is_dir() && m.uid() == euid(), "{}", d.display());
        assert_eq!(m.mode() & 0o7777, 0o700, "{}", d.display());
    }

    if euid() == 0 {
        // Root: check the second user for real.
        assert!(
            !writable_by(OTHER_UID, &segment),
            "as root: uid {OTHER_UID} must not open {segment} for writing"
        );
        let theirs = folder_of(OTHER_UID);
        let install = SharedInstall::for_uid(OTHER_UID);
        let o = install
            .asv_as(
                OTHER_UID,
                &[
                    "run",
                    SharedInstall::SCENARIO,
                    "--lockstep",
                    "--duration",
                    "2",
                    "-q",
                    "--out",
                ],
            )
            .arg(theirs.path())
            .output()
            .expect("asv starts as another user");
        assert_eq!(
            o.status.code(),
            Some(0),
            "as root: uid {OTHER_UID} runs while our run holds {}: {}",
            root.display(),
            text(&o.stderr)
        );
        assert!(theirs.path().join("metrics.json").is_file());
        let their_root = std::fs::symlink_metadata(format!("/dev/shm/ix2-{OTHER_UID}/"))
            .expect("their own iceoryx2 root");
        assert_eq!(their_root.uid(), OTHER_UID);
        assert_eq!(their_root.mode() & 0o7777, 0o700);
    } else {
        // Not root: no second user to become; the modes and owners above are the check.
        let m = std::fs::metadata(&segment).expect("segment");
        assert_eq!(
            m.mode() & 0o777,
            0o600,
            "not root (uid {}): {segment} is 0600",
            euid()
        );
    }

    let o = finish(guard);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(run_files(&prefix), Vec::<String>::new());
}

/// A symlink planted as another user's iceoryx2 root, `/dev/shm/ix2-<uid>`; removed when
/// dropped if it is still the one planted here. Never replaces what is there already.
struct PlantedRoot {
    link: PathBuf,
    target: PathBuf,
}

impl PlantedRoot {
    fn plant(uid: u32, target: &Path) -> Self {
        let link = PathBuf::from(format!("/dev/shm/ix2-{uid}"));
        // symlink(2) fails on anything there already: a live root is never touched.
        std::os::unix::fs::symlink(target, &link).unwrap_or_else(|e| {
            panic!(
                "planting {} -> {}: {e} (uid {uid} is taken here; nothing was changed)",
                link.display(),
                target.display()
            )
        });
        PlantedRoot {
            link,
            target: target.to_owned(),
        }
    }
}

impl Drop for PlantedRoot {
    fn drop(&mut self) {
        if std::fs::read_link(&self.link).is_ok_and(|t| t == self.target) {
            let _ = std::fs::remove_file(&self.link);
        }
    }
}

#[test]
fn a_symlink_planted_as_the_iceoryx2_root_is_refused() {
    assert_eq!(
        euid(),
        0,
        "this test plants /dev/shm/ix2-<uid> for a uid of its own and runs asv as that uid: \
         run it as root (CI does)"
    );
    // A uid nobody has, one per test process: the root of a user with live runs, or of
    // this test in another checkout at the same time, is never planted over.
    let uid = 3_000_000_000 + std::process::id();
    // Owned by the victim and private, so the old checks (which followed the link) passed
    // and the run wrote its folders there.
    let target = folder_of(uid);
    let out = folder_of(uid);
    let runtime = folder_of(uid);
    let install = SharedInstall::for_uid(uid);
    let planted = PlantedRoot::plant(uid, target.path());
    let o = install
        .asv_as(
            uid,
            &[
                "run",
                SharedInstall::SCENARIO,
                "--lockstep",
                "--duration",
                "1",
                "-q",
                "--out",
            ],
        )
        .arg(out.path())
        .env("XDG_RUNTIME_DIR", runtime.path())
        .output()
        .expect("asv starts as another user");
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("{}/: is a symlink", planted.link.display())),
        "the error names the planted root: {stderr}"
    );
    assert_eq!(
        entry_names(target.path()),
        Vec::<String>::new(),
        "nothing written through the symlink"
    );
    assert_eq!(
        entry_names(out.path()),
        Vec::<String>::new(),
        "no run folder for a run that never started"
    );
    let litter: Vec<String> = entry_names(Path::new("/dev/shm"))
        .into_iter()
        .filter(|n| {
            std::fs::symlink_metadata(Path::new("/dev/shm").join(n))
                .is_ok_and(|m| m.uid() == uid && !m.file_type().is_symlink())
        })
        .collect();
    assert_eq!(
        litter,
        Vec::<String>::new(),
        "nothing of uid {uid} in /dev/shm"
    );
}
