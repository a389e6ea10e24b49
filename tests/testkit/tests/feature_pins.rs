//! `test-build`'s feature pins are the workspace's dev-dependencies: every crate another
//! package's tests add (beside this one's own dependencies) is pinned, and nothing else, so the
//! tests' nested build of the process binaries resolves the features of the test build that
//! started it. The list is kept by this test, not by hand.

use std::collections::BTreeSet;
use std::path::Path;

fn manifest(dir: &Path) -> toml::Table {
    let path = dir.join("Cargo.toml");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    text.parse()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn keys(t: &toml::Table, table: &str) -> BTreeSet<String> {
    t.get(table)
        .and_then(toml::Value::as_table)
        .map(|d| d.keys().cloned().collect())
        .unwrap_or_default()
}

#[test]
fn the_feature_pins_are_the_workspace_dev_dependencies() {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let root = here.join("../..");
    let workspace = manifest(&root);
    let members: Vec<String> = workspace["workspace"]["members"]
        .as_array()
        .expect("workspace.members")
        .iter()
        .filter_map(|m| m.as_str().map(str::to_string))
        .collect();
    let testkit = manifest(here);
    // What this crate always depends on needs no pin.
    let own: BTreeSet<String> = testkit["dependencies"]
        .as_table()
        .expect("dependencies")
        .iter()
        .filter(|(_, v)| v.get("optional").and_then(toml::Value::as_bool) != Some(true))
        .map(|(k, _)| k.clone())
        .collect();
    let mut wanted = BTreeSet::new();
    for m in members.iter().filter(|m| m.as_str() != "tests/testkit") {
        for dep in keys(&manifest(&root.join(m)), "dev-dependencies") {
            if !dep.starts_with("asv") && !own.contains(&dep) {
                wanted.insert(dep);
            }
        }
    }
    let pinned: BTreeSet<String> = testkit["features"]["test-build"]
        .as_array()
        .expect("features.test-build")
        .iter()
        .filter_map(|f| f.as_str()?.strip_prefix("dep:").map(str::to_string))
        .collect();
    assert_eq!(
        pinned, wanted,
        "tests/testkit/Cargo.toml's test-build pins (left) must be the workspace members' \
         dev-dependencies (right)"
    );
}
