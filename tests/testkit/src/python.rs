//! A Python for the cross-language tests: an interpreter that imports `iceoryx2` 0.10.0,
//! numpy, `zenoh` (eclipse-zenoh 1.10) and `mcap` (Foxglove's reader, for `run.mcap`), with the
//! repository's `python/` package on its path.
//!
//! `ASV_PYTHON` names one (CI makes a virtual environment and installs the package there).
//! Without it the tests make their own once, `target/asv-python/` (`python3 -m venv`, then
//! `pip install` from the package registry), under a file lock so that parallel test binaries
//! share it. A machine without `python3`, or without a registry, fails the tests that need it
//! with what to do; it never skips them.

use std::ffi::OsString;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// What the tests' environment installs: the package's own dependency, the LQR example's,
/// the independent Zenoh client of `examples/python/zenoh_tap.py`, and the independent MCAP
/// reader of `tests/scripts/read_mcap.py`.
pub const REQUIREMENTS: &[&str] = &[
    "iceoryx2==0.10.0",
    "numpy",
    "pytest",
    "eclipse-zenoh==1.10.2",
    "mcap",
];

/// The check that an interpreter is usable.
const PROBE: &str = "import iceoryx2, numpy, pytest, tomllib, zenoh, mcap.reader";

fn works(python: &Path) -> bool {
    Command::new(python)
        .args(["-c", PROBE])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::process::repo().join("target"))
}

fn run(cmd: &mut Command, what: &str) {
    let o = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot start {cmd:?}: {e}{}", help()));
    assert!(
        o.status.success(),
        "{what} failed: {}{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
        help()
    );
}

fn help() -> &'static str {
    "\nThe Python tests need Python 3.11+ with the packages iceoryx2==0.10.0, numpy, pytest, eclipse-zenoh and mcap. \
     Either let them make target/asv-python/ (needs python3 with venv and pip, and the PyPI \
     registry), or make an environment yourself and name its interpreter in ASV_PYTHON: \
     python3 -m venv .venv && .venv/bin/pip install ./python numpy pytest eclipse-zenoh mcap && \
     ASV_PYTHON=$PWD/.venv/bin/python cargo test --workspace"
}

/// The interpreter (made on first use; see the module's documentation).
pub fn python() -> &'static Path {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON.get_or_init(|| {
        if let Some(p) = std::env::var_os("ASV_PYTHON") {
            let p = PathBuf::from(p);
            assert!(
                works(&p),
                "ASV_PYTHON={}: cannot `{PROBE}`{}",
                p.display(),
                help()
            );
            return p;
        }
        let target = target_dir();
        std::fs::create_dir_all(&target).expect("the target folder");
        let venv = target.join("asv-python");
        let python = venv.join("bin").join("python3");
        let lock = std::fs::File::create(target.join("asv-python.lock")).expect("the lock file");
        // SAFETY: flock on a descriptor this function owns; released when `lock` is dropped.
        let rc = unsafe { libc::flock(lock.as_raw_fd(), libc::LOCK_EX) };
        assert_eq!(
            rc,
            0,
            "locking {}",
            target.join("asv-python.lock").display()
        );
        let done = venv.join(".asv-complete");
        if !(done.exists() && works(&python)) {
            let _ = std::fs::remove_dir_all(&venv);
            run(
                Command::new("python3").arg("-m").arg("venv").arg(&venv),
                "python3 -m venv",
            );
            run(
                Command::new(&python)
                    .args([
                        "-m",
                        "pip",
                        "install",
                        "--quiet",
                        "--disable-pip-version-check",
                    ])
                    .args(REQUIREMENTS),
                "pip install",
            );
            assert!(
                works(&python),
                "{}: cannot `{PROBE}`{}",
                python.display(),
                help()
            );
            std::fs::write(&done, REQUIREMENTS.join("\n")).expect("marking the environment");
        }
        drop(lock);
        python
    })
}

/// `PATH` with the interpreter's folder first, so that an example's `#!/usr/bin/env python3`
/// finds it, and `PYTHONPATH` with the repository's package: the environment a Python
/// controller started by `asv` needs. No bytecode is written into the checkout.
pub fn env() -> [(&'static str, OsString); 3] {
    let bin = python()
        .parent()
        .expect("an interpreter sits in a folder")
        .to_path_buf();
    let mut path = OsString::from(bin.as_os_str());
    if let Some(old) = std::env::var_os("PATH") {
        path.push(":");
        path.push(old);
    }
    let mut pythonpath = OsString::from(crate::process::repo().join("python").as_os_str());
    if let Some(old) = std::env::var_os("PYTHONPATH") {
        pythonpath.push(":");
        pythonpath.push(old);
    }
    [
        ("PATH", path),
        ("PYTHONPATH", pythonpath),
        ("PYTHONDONTWRITEBYTECODE", "1".into()),
    ]
}
