//! The files `asv` ships with, found wherever `asv` runs from: in the checkout it was built
//! in (`target/<profile>/asv` → `config/`), in an installed share folder
//! (`<prefix>/bin/asv` → `<prefix>/share/asv/`), or, for an `asv` installed alone
//! (`cargo install --path supervisor`), the copy compiled into it.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// The default scenario of `asv bench`: the paper's circular case.
pub const DEFAULT_SCENARIO: &str = "circular.toml";

/// `config/circular.toml` as it was when `asv` was built.
const CIRCULAR: &str = include_str!("../../config/circular.toml");

/// A shipped scenario file; a copy written from the compiled-in text is removed on drop.
#[derive(Debug)]
pub struct ShippedScenario {
    /// The file.
    pub path: PathBuf,
    temporary: bool,
}

impl Drop for ShippedScenario {
    fn drop(&mut self) {
        if self.temporary {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Where a shipped file may be, for the `asv` at `exe`, in order.
pub fn candidates(exe: &Path, name: &str) -> Vec<PathBuf> {
    let Some(bin) = exe.parent() else {
        return Vec::new();
    };
    let mut c = Vec::new();
    if let Some(root) = bin.parent().and_then(Path::parent) {
        // target/<profile>/asv in a checkout.
        c.push(root.join("config").join(name));
    }
    if let Some(prefix) = bin.parent() {
        c.push(prefix.join("share").join("asv").join(name));
    }
    c
}

/// A scenario as the user names it on the command line (clap's value parser): a path that
/// exists is taken as it is; a bare name (`circular`, `lemniscate-tuned.toml`) that is no file
/// here is a shipped scenario, looked for in `./config/` and then where [`candidates`] look.
/// A bare name that is neither is refused with the shipped names (a usage error, exit 2).
pub fn scenario_path(given: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(given);
    if given.contains('/') || std::fs::symlink_metadata(&path).is_ok() {
        return Ok(path);
    }
    let name = match given.ends_with(".toml") {
        true => given.to_string(),
        false => format!("{given}.toml"),
    };
    let dirs = shipped_dirs();
    if let Some(found) = dirs.iter().map(|d| d.join(&name)).find(|p| p.is_file()) {
        return Ok(found);
    }
    let mut names: Vec<String> = dirs
        .iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .flatten()
        .flatten()
        .filter_map(|e| {
            e.file_name()
                .to_str()?
                .strip_suffix(".toml")
                .map(String::from)
        })
        .collect();
    names.sort();
    names.dedup();
    Err(match names.is_empty() {
        true => "no such file".to_string(),
        false => format!(
            "no such file, nor a shipped scenario (shipped: {}; or give a path such as config/{name})",
            names.join(", ")
        ),
    })
}

/// The folders shipped scenarios are looked for in: `./config/`, then beside `asv`.
fn shipped_dirs() -> Vec<PathBuf> {
    let mut dirs = vec![PathBuf::from("config")];
    if let Ok(exe) = std::env::current_exe() {
        dirs.extend(
            candidates(&exe, "")
                .into_iter()
                .map(|p| p.components().collect::<PathBuf>()),
        );
    }
    dirs
}

/// The default scenario: the first of [`candidates`] that is a file, else the compiled-in
/// copy written to a private file (`$TMPDIR/asv-<uid>/`, 0700; the file 0600).
pub fn default_scenario() -> Result<ShippedScenario> {
    let exe = std::env::current_exe().context("locating the asv binary")?;
    if let Some(path) = candidates(&exe, DEFAULT_SCENARIO)
        .into_iter()
        .find(|p| p.is_file())
    {
        return Ok(ShippedScenario {
            path,
            temporary: false,
        });
    }
    // SAFETY: geteuid has no preconditions.
    let uid = unsafe { libc::geteuid() };
    let dir = std::env::temp_dir().join(format!("asv-{uid}"));
    asv_ipc::ensure_private_dir(&dir).with_context(|| format!("{}", dir.display()))?;
    let name = format!("{}-{DEFAULT_SCENARIO}", std::process::id());
    asv_files::write_file(&dir, &name, CIRCULAR.as_bytes())?;
    Ok(ShippedScenario {
        path: dir.join(name),
        temporary: true,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checkout_then_a_prefix_are_looked_in() {
        assert_eq!(
            candidates(Path::new("/src/asv/target/release/asv"), DEFAULT_SCENARIO),
            [
                PathBuf::from("/src/asv/config/circular.toml"),
                PathBuf::from("/src/asv/target/share/asv/circular.toml"),
            ]
        );
        assert_eq!(
            candidates(Path::new("/usr/local/bin/asv"), DEFAULT_SCENARIO)[1],
            PathBuf::from("/usr/local/share/asv/circular.toml")
        );
    }

    #[test]
    fn without_a_shipped_file_the_compiled_in_copy_is_written_privately_and_removed() {
        use std::os::unix::fs::PermissionsExt;
        // The test binary sits in target/<profile>/deps: neither candidate exists.
        let exe = std::env::current_exe().expect("the test binary");
        assert!(candidates(&exe, DEFAULT_SCENARIO)
            .iter()
            .all(|p| !p.exists()));
        let s = default_scenario().expect("the compiled-in copy");
        assert!(s.temporary);
        assert_eq!(std::fs::read_to_string(&s.path).expect("written"), CIRCULAR);
        let mode = |p: &Path| std::fs::metadata(p).expect("exists").permissions().mode() & 0o777;
        assert_eq!(mode(&s.path), 0o600);
        assert_eq!(mode(s.path.parent().expect("a folder")), 0o700);
        let path = s.path.clone();
        drop(s);
        assert!(!path.exists(), "removed with the guard");
    }

    #[test]
    fn the_compiled_in_scenario_is_the_shipped_file_and_loads() {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/circular.toml");
        assert_eq!(
            CIRCULAR,
            std::fs::read_to_string(&shipped).expect("config/circular.toml")
        );
        asv_node::scenario::Scenario::parse(&shipped, CIRCULAR).expect("it is valid");
    }
}
