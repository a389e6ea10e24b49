//! The credentials file's checks and the refusals made before anything starts.

mod common;

use std::os::unix::fs::PermissionsExt;
use std::time::Duration;

use asv_remote::config::{parse_endpoint, zenoh_config, ConfigError, Role};
use asv_remote::credentials;
use common::{write_file, Proc};

#[test]
fn a_private_well_formed_file_is_accepted() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write_file(dir.path(), "creds", "\nvessel:s3cret\nshore:other\n", 0o600);
    let c = credentials::load(&p).expect("accepted");
    assert_eq!((c.user.as_str(), c.password.as_str()), ("vessel", "s3cret"));
    assert!(
        !format!("{c:?}").contains("s3cret"),
        "Debug hides the password"
    );
}

#[test]
fn a_file_others_can_read_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write_file(dir.path(), "creds", "a:b\n", 0o644);
    let e = credentials::load(&p).expect_err("refused").to_string();
    assert!(e.starts_with(&format!("{}: ", p.display())), "{e}");
    assert!(e.contains("0644"), "{e}");
}

#[test]
fn someone_elses_file_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write_file(dir.path(), "creds", "a:b\n", 0o600);
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("not root: cannot give a file away; checked by uid only");
        return;
    }
    std::os::unix::fs::chown(&p, Some(65534), Some(65534)).expect("chown");
    let e = credentials::load(&p).expect_err("refused").to_string();
    assert!(e.contains("owned by uid 65534"), "{e}");
}

#[test]
fn a_symlink_a_fifo_and_a_directory_are_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let real = write_file(dir.path(), "creds", "a:b\n", 0o600);
    let link = dir.path().join("link");
    std::os::unix::fs::symlink(&real, &link).expect("symlink");
    let e = credentials::load(&link).expect_err("refused").to_string();
    assert!(e.contains("symbolic link"), "{e}");
    let fifo = dir.path().join("fifo");
    let c = std::ffi::CString::new(fifo.to_str().expect("utf-8")).expect("path");
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    // Opened without blocking (no writer) and refused.
    let e = credentials::load(&fifo).expect_err("refused").to_string();
    assert!(e.contains("not a regular file"), "{e}");
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o700)).expect("chmod");
    assert!(credentials::load(dir.path()).is_err());
}

#[test]
fn garbage_empty_and_huge_files_are_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, text, want) in [
        (
            "garbage",
            "no colon here\n",
            "line 1: expected user:password",
        ),
        ("empty", "\n \n", "holds no user:password line"),
        ("nopw", "user:\n", "line 1"),
        ("huge", &"a:b\n".repeat(20_000), "larger than 65536 bytes"),
    ] {
        let p = write_file(dir.path(), name, text, 0o600);
        let e = credentials::load(&p).expect_err(name).to_string();
        assert!(e.contains(want), "{name}: {e}");
    }
    let p = dir.path().join("binary");
    std::fs::write(&p, [0xff, 0xfe, b':', 0x80]).expect("write");
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    assert!(credentials::load(&p).is_err());
}

#[test]
fn the_zenoh_config_has_scouting_and_gossip_off() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write_file(dir.path(), "creds", "v:pw\n", 0o600);
    let creds = credentials::load(&p).expect("accepted");
    let ep = parse_endpoint("--listen", "tcp/192.0.2.1:7447").expect("endpoint");
    let vessel = zenoh_config(Role::Vessel { listen: ep }, Some(&creds)).expect("config");
    let shore = zenoh_config(Role::Shore { connect: ep }, Some(&creds)).expect("config");
    for c in [&vessel, &shore] {
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(c.get_json("scouting/gossip/enabled").unwrap(), "false");
        assert_eq!(c.get_json("transport/auth/usrpwd/user").unwrap(), "\"v\"");
    }
    assert_eq!(
        vessel
            .get_json("transport/auth/usrpwd/dictionary_file")
            .unwrap(),
        serde_json::Value::from(p.to_str().unwrap()).to_string()
    );
    assert_eq!(shore.get_json("listen/endpoints").unwrap(), "[]");
}

#[test]
fn a_listen_beyond_loopback_without_credentials_is_refused() {
    let any = parse_endpoint("--listen", "tcp/0.0.0.0:7447").expect("endpoint");
    assert!(matches!(
        zenoh_config(Role::Vessel { listen: any }, None),
        Err(ConfigError::ListenNeedsCredentials(_))
    ));
    // The binary says why and exits 2 before it listens.
    let dir = tempfile::tempdir().expect("tempdir");
    let prefix = asv_ipc::unique_prefix("asv");
    let mut args = common::vessel_args(&prefix, common::free_port(), dir.path(), None);
    let i = args.iter().position(|a| a == "--listen").expect("flag") + 1;
    args[i] = "tcp/0.0.0.0:7447".into();
    let mut p = Proc::spawn("vessel", &args);
    let status = p.wait_exit(Duration::from_secs(10)).expect("exits");
    let err = p.stderr();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("--credentials"), "{err}");
}

#[test]
fn a_bad_credentials_file_is_bad_input() {
    let dir = tempfile::tempdir().expect("tempdir");
    let creds = write_file(dir.path(), "creds", "a:b\n", 0o640);
    let prefix = asv_ipc::unique_prefix("asv");
    let args = common::vessel_args(&prefix, common::free_port(), dir.path(), Some(&creds));
    let mut p = Proc::spawn("vessel", &args);
    let status = p.wait_exit(Duration::from_secs(10)).expect("exits");
    let err = p.stderr();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("{}: mode 0640", creds.display())),
        "{err}"
    );
}
