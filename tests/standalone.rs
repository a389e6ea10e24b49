//! The repository stands alone: no file of it points at the reference folder that was beside
//! it while it was written, so a clone anywhere builds, tests and reads completely.
//!
//! The files checked are git's (tracked, plus untracked ones that are not ignored, so a new file
//! is caught before it is committed); without git, or outside a checkout, the tree is walked
//! instead, skipping `.git/`, `target/` and `runs/`. Binary files (any NUL byte) are skipped.

use std::ffi::OsStr;
use std::fs;
use std::io;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::process::Command;

/// What no file may contain. Spelled in pieces so that this file does not contain them itself.
fn forbidden() -> [String; 5] {
    let shared = "shared";
    [
        format!("../{shared}"),
        format!("{shared}/SPEC"),
        format!("{shared}/paper"),
        format!("{shared}/fixtures"),
        format!("/work/{shared}"),
    ]
}

/// The repository root (this package lives in `supervisor/`).
fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("supervisor/ sits in the repository root")
        .to_path_buf()
}

/// The repository's files as git sees them, relative to `root`; `None` without git or outside
/// a checkout.
fn git_files(root: &Path) -> Option<Vec<PathBuf>> {
    let out = Command::new("git")
        .args([
            "ls-files",
            "-z",
            "--cached",
            "--others",
            "--exclude-standard",
        ])
        .current_dir(root)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let files = out
        .stdout
        .split(|b| *b == 0)
        .filter(|p| !p.is_empty())
        .map(|p| PathBuf::from(OsStr::from_bytes(p)))
        .collect();
    Some(files)
}

/// Folders a walk skips: git's own, build output, run output.
const SKIPPED_DIRS: [&str; 3] = [".git", "target", "runs"];

/// Every regular file below `root`, relative to it, skipping [`SKIPPED_DIRS`] and never
/// following a symbolic link.
fn walk_files(root: &Path) -> io::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let mut pending = vec![PathBuf::new()];
    while let Some(rel) = pending.pop() {
        for entry in fs::read_dir(root.join(&rel))? {
            let entry = entry?;
            let name = entry.file_name();
            let kind = entry.file_type()?;
            let path = rel.join(&name);
            if kind.is_dir() {
                if !SKIPPED_DIRS.iter().any(|d| name == OsStr::new(d)) {
                    pending.push(path);
                }
            } else if kind.is_file() {
                files.push(path);
            }
        }
    }
    files.sort();
    Ok(files)
}

/// `path:line: contains "pattern"` for every forbidden string in every text file listed.
/// Listed files that are gone (deleted, not yet committed) or are not regular files are
/// skipped.
fn offences(root: &Path, files: &[PathBuf]) -> Vec<String> {
    let forbidden = forbidden();
    let mut found = Vec::new();
    for rel in files {
        let path = root.join(rel);
        match fs::symlink_metadata(&path) {
            Ok(meta) if meta.is_file() => {}
            _ => continue,
        }
        let bytes = match fs::read(&path) {
            Ok(bytes) => bytes,
            // Removed since it was listed (another test's output, say): nothing to check.
            Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
            Err(e) => panic!("{}: {e}", rel.display()),
        };
        if bytes.contains(&0) {
            continue;
        }
        for (n, line) in bytes.split(|b| *b == b'\n').enumerate() {
            for pattern in &forbidden {
                if line.windows(pattern.len()).any(|w| w == pattern.as_bytes()) {
                    found.push(format!("{}:{}: contains {pattern:?}", rel.display(), n + 1));
                }
            }
        }
    }
    found
}

#[test]
fn no_file_points_outside_the_repository() {
    let root = repo();
    let files = git_files(&root)
        .map(Ok)
        .unwrap_or_else(|| walk_files(&root))
        .expect("the repository can be listed");
    for must in ["README.md", "controller/tests/data/fuzzy_rules_skfuzzy.csv"] {
        assert!(
            files.iter().any(|f| f == Path::new(must)),
            "the file list lacks {must}: {} files",
            files.len()
        );
    }
    let found = offences(&root, &files);
    assert!(
        found.is_empty(),
        "the repository must not depend on the folder beside it:\n{}",
        found.join("\n")
    );
}

#[test]
fn the_walk_without_git_finds_no_reference_either() {
    let root = repo();
    let files = walk_files(&root).expect("the repository can be walked");
    assert!(files.iter().any(|f| f == Path::new("docs/README.md")));
    assert!(!files.iter().any(|f| f.starts_with("target")));
    assert_eq!(offences(&root, &files), Vec::<String>::new());
}

#[test]
fn a_reference_in_a_plain_tree_is_found() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let root = dir.path();
    let [parent, spec, ..] = forbidden();
    let write = |rel: &str, bytes: &[u8]| {
        let path = root.join(rel);
        fs::create_dir_all(path.parent().expect("a file in a folder")).expect("folder");
        fs::write(path, bytes).expect("file written");
    };
    write(
        "docs/a.md",
        format!("one\nsee {parent}/x and {spec}.md\n").as_bytes(),
    );
    write("clean.txt", b"nothing here\n");
    write("target/debug/b.md", parent.as_bytes());
    write("runs/x/log.csv", parent.as_bytes());
    write("font.ttf", format!("\0{parent}").as_bytes());
    std::os::unix::fs::symlink(root.join("docs/a.md"), root.join("link.md")).expect("symlink");

    let files = walk_files(root).expect("the tree can be walked");
    assert_eq!(
        files,
        ["clean.txt", "docs/a.md", "font.ttf"].map(PathBuf::from),
        "skips target/, runs/ and the symbolic link"
    );
    assert_eq!(
        offences(root, &files),
        [
            format!("docs/a.md:2: contains {parent:?}"),
            format!("docs/a.md:2: contains {spec:?}"),
        ]
    );
}

/// The process binaries are built from their domain crates over `asv-node` alone: none links
/// the supervisor's plotting, progress bar or report code (`cargo tree`, normal edges).
#[test]
fn no_process_binary_links_plotting_progress_or_report_code() {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    for package in [
        "asv-plant-node",
        "asv-controller-node",
        "asv-reference-node",
    ] {
        let o = Command::new(&cargo)
            .current_dir(repo())
            .args([
                "tree",
                "--offline",
                "-e",
                "normal",
                "--prefix",
                "none",
                "-p",
                package,
            ])
            .output()
            .expect("cargo starts");
        assert!(
            o.status.success(),
            "{package}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let tree = String::from_utf8_lossy(&o.stdout);
        let crates: Vec<&str> = tree.lines().filter_map(|l| l.split(' ').next()).collect();
        assert!(
            crates.contains(&"asv-node"),
            "{package} is built over asv-node: {tree}"
        );
        for banned in ["asv", "plotters", "indicatif", "ab_glyph", "png"] {
            assert!(
                !crates.contains(&banned),
                "{package} links {banned}:\n{tree}"
            );
        }
    }
}
