//! The `[external.<name>]` tables a user's controller reads.

use std::path::Path;

use serde::Deserialize;

use super::Scenario;

const CIRCULAR: &str = include_str!("../../../config/circular.toml");

#[derive(Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct MyLaw {
    kp: [f64; 3],
    #[serde(default)]
    label: String,
}

fn with(table: &str) -> Scenario {
    let text = format!("{CIRCULAR}\n[external.my-law]\n{table}\n");
    Scenario::parse(Path::new("my.toml"), &text).expect("the scenario parses")
}

#[test]
fn a_user_table_is_read_with_its_types() {
    let s = with("kp = [1.0, 2.0, 3.0]\nlabel = \"x\"");
    assert_eq!(
        s.external::<MyLaw>("my-law").expect("valid"),
        MyLaw {
            kp: [1.0, 2.0, 3.0],
            label: "x".into()
        }
    );
}

#[test]
fn a_bad_user_table_is_refused_with_file_key_and_reason() {
    let refused = |table: &str, name: &str| {
        with(table)
            .external::<MyLaw>(name)
            .expect_err("refused")
            .to_string()
    };
    assert_eq!(
        refused("kp = [1.0, 2.0, 3.0]", "other-law"),
        "my.toml: external.other-law: missing table; the other-law controller reads its settings from it"
    );
    assert_eq!(
        refused("kp = [1.0, \"fast\", 3.0]", "my-law"),
        "my.toml: external.my-law.kp[1]: expected a number, got the string \"fast\""
    );
    assert_eq!(
        refused("kp = [1.0, 2.0]", "my-law"),
        "my.toml: external.my-law.kp: expected an array of 3 values, got an array of 2"
    );
    assert_eq!(
        refused("kp = [1.0, 2.0, 3.0]\ngain = 4", "my-law"),
        "my.toml: external.my-law.gain: unknown key; expected one of \"kp\", \"label\""
    );
    assert_eq!(
        refused("", "my-law"),
        "my.toml: external.my-law.kp: missing"
    );
}

#[test]
fn external_tables_are_checked_for_finite_numbers_like_every_other() {
    let text = format!("{CIRCULAR}\n[external.my-law]\nkp = [1.0, nan, 3.0]\n");
    let e = Scenario::parse(Path::new("my.toml"), &text).expect_err("refused");
    assert_eq!(e.key, "external.my-law.kp[1]");
}

/// `[remote]`: defaults without the table; a relative credentials file is taken from the
/// scenario file's folder, an absolute one as written.
#[test]
fn the_remote_table_has_defaults_and_resolves_credentials_beside_the_file() {
    let none = Scenario::parse(Path::new("/srv/vessel/run.toml"), CIRCULAR).expect("valid");
    assert_eq!(none.remote.link_timeout, 0.5);
    assert_eq!(none.remote.fallback, asv_controller::ControllerKind::Pid);
    assert_eq!(none.remote.credentials, None);
    let text = format!(
        "{CIRCULAR}\n[remote]\nlink_timeout = 0.2\nfallback = \"fuzzy-pid\"\ncredentials = \"keys/zenoh.txt\"\n"
    );
    let s = Scenario::parse(Path::new("/srv/vessel/run.toml"), &text).expect("valid");
    assert_eq!(s.remote.link_timeout, 0.2);
    assert_eq!(s.remote.fallback, asv_controller::ControllerKind::FuzzyPid);
    assert_eq!(
        s.remote.credentials.as_deref(),
        Some(Path::new("/srv/vessel/keys/zenoh.txt"))
    );
    let text = format!("{CIRCULAR}\n[remote]\ncredentials = \"/etc/asv/zenoh.txt\"\n");
    let s = Scenario::parse(Path::new("run.toml"), &text).expect("valid");
    assert_eq!(
        s.remote.credentials.as_deref(),
        Some(Path::new("/etc/asv/zenoh.txt"))
    );
}
