//! Records the git commit `asv` is built from (`run.json`'s `git_commit`), when it is built
//! from a checkout; elsewhere (a source tarball, `cargo install` from a registry) it stays
//! empty. Never fails the build.

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .ok()?;
    let text = String::from_utf8(out.stdout).ok()?;
    (out.status.success() && !text.trim().is_empty()).then(|| text.trim().to_string())
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let here = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let commit = git(&here, &["rev-parse", "--verify", "HEAD"]).unwrap_or_default();
    if !commit.is_empty() {
        // Rebuild when HEAD moves: HEAD itself (a checkout) and the branch it names (a commit).
        if let Some(git_dir) = git(&here, &["rev-parse", "--absolute-git-dir"]) {
            let git_dir = PathBuf::from(git_dir);
            println!("cargo:rerun-if-changed={}", git_dir.join("HEAD").display());
            if let Some(branch) = git(&here, &["symbolic-ref", "-q", "HEAD"]) {
                let r = git_dir.join(&branch);
                if r.exists() {
                    println!("cargo:rerun-if-changed={}", r.display());
                }
                let packed = git_dir.join("packed-refs");
                if packed.exists() {
                    println!("cargo:rerun-if-changed={}", packed.display());
                }
            }
        }
    }
    println!("cargo:rustc-env=ASV_GIT_COMMIT={commit}");
}
