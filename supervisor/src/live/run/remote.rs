//! `asv run --remote`: the run's services over Zenoh, through the bridge process
//! (`asv-bridge vessel`, package `remote/`), so that a controller on another host can shadow
//! and command the loop. The supervisor links no Zenoh: it starts the bridge as a child,
//! restarts it when it fails and reads its counters at the end (docs/remote.md).

use std::path::{Path, PathBuf};

use anyhow::Result;

use crate::live::children::Program;

/// The bridge's binary.
pub const BRIDGE_BINARY: &str = "asv-bridge";
/// Largest counters file read back from the bridge.
const MAX_STATS_BYTES: u64 = 64 * 1024;

/// How the run is reachable over Zenoh.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteOptions {
    /// The Zenoh endpoint the bridge listens on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: String,
    /// The credentials file (`user:password` lines), if any: required off loopback.
    pub credentials: Option<PathBuf>,
    /// The bridge binary.
    pub bridge: Program,
    /// Epoch 1 is the first controller that joins (`asv join`), and tick 0 waits for it
    /// (`asv run --wait-for-join`), at most [`super::JOIN_WAIT`].
    pub first: bool,
}

impl RemoteOptions {
    /// `--remote listen=ENDPOINT` checked (`tcp/HOST:PORT`), with the bridge found in
    /// `bin_dir` (beside `asv`) or on `PATH`; `Err` is the reason, for `--remote: `.
    pub fn new(spec: &str, credentials: Option<PathBuf>, bin_dir: &Path) -> Result<Self, String> {
        let listen = spec
            .strip_prefix("listen=")
            .ok_or_else(|| format!("`{spec}`: expected listen=tcp/ADDR:PORT"))?;
        check_endpoint(listen)?;
        if !is_loopback(listen) && credentials.is_none() {
            return Err(format!(
                "listening on {listen}, off loopback, needs credentials: give --credentials \
                 FILE or [remote] credentials in the scenario (docs/remote.md)"
            ));
        }
        Ok(Self {
            listen: listen.to_string(),
            credentials,
            bridge: find_bridge(bin_dir)?,
            first: false,
        })
    }
}

/// `tcp/HOST:PORT` with a port; the host is checked by Zenoh.
fn check_endpoint(ep: &str) -> Result<(), String> {
    let addr = ep
        .strip_prefix("tcp/")
        .ok_or_else(|| format!("`{ep}`: only tcp/ADDR:PORT endpoints are accepted"))?;
    let port = addr.rsplit_once(':').map(|(_, p)| p);
    match port.and_then(|p| p.parse::<u16>().ok()) {
        Some(_) => Ok(()),
        None => Err(format!("`{ep}`: expected tcp/ADDR:PORT with a port number")),
    }
}

/// Whether a `tcp/HOST:PORT` endpoint is on loopback (127.0.0.0/8, `[::1]`, `localhost`).
pub fn is_loopback(ep: &str) -> bool {
    let addr = ep.strip_prefix("tcp/").unwrap_or(ep);
    let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// `asv-bridge` beside `asv`, else on `PATH`.
pub fn find_bridge(bin_dir: &Path) -> Result<Program, String> {
    let beside = bin_dir.join(BRIDGE_BINARY);
    if beside.is_file() {
        return Ok(Program::at(&beside));
    }
    let on_path = std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(BRIDGE_BINARY))
            .find(|p| p.is_file())
    });
    on_path.map(|p| Program::at(&p)).ok_or_else(|| {
        format!(
            "{BRIDGE_BINARY} is neither beside asv ({}) nor on PATH: build it with \
             `cargo build --release -p asv-remote` (or install it with `cargo install --path remote`)",
            bin_dir.display()
        )
    })
}

/// Where the bridge of run `prefix` leaves its counters: the user's private registry folder.
pub(super) fn stats_path(prefix: &str) -> Option<PathBuf> {
    crate::live::registry::dir()
        .ok()
        .map(|d| d.join(format!("{prefix}{}", crate::live::registry::BRIDGE_STATS)))
}

/// The bridge's counters, once it has exited (`None` without a bridge or a readable file);
/// the file is removed.
pub(super) fn read_stats(prefix: &str) -> Option<serde_json::Value> {
    let path = stats_path(prefix)?;
    let text =
        asv_files::read::read_text(&path, MAX_STATS_BYTES, asv_files::read::Links::Follow).ok();
    let _ = std::fs::remove_file(&path);
    serde_json::from_str(&text?).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_checked_and_loopback_is_told_apart() {
        for ep in [
            "tcp/127.0.0.1:7447",
            "tcp/127.3.0.9:1",
            "tcp/[::1]:7447",
            "tcp/localhost:9",
        ] {
            assert!(check_endpoint(ep).is_ok(), "{ep}");
            assert!(is_loopback(ep), "{ep}");
        }
        for ep in [
            "tcp/10.0.0.2:7447",
            "tcp/[fe80::1]:7447",
            "tcp/vessel.local:7447",
        ] {
            assert!(check_endpoint(ep).is_ok(), "{ep}");
            assert!(!is_loopback(ep), "{ep}");
        }
        for ep in [
            "udp/127.0.0.1:7447",
            "tcp/127.0.0.1",
            "tcp/127.0.0.1:http",
            "127.0.0.1:7447",
        ] {
            assert!(check_endpoint(ep).is_err(), "{ep}");
        }
    }

    #[test]
    fn off_loopback_a_listener_needs_credentials() {
        let dir = Path::new("/nonexistent");
        let e = RemoteOptions::new("listen=tcp/10.0.0.2:7447", None, dir).expect_err("refused");
        assert!(e.contains("needs credentials"), "{e}");
        let e = RemoteOptions::new("tcp/127.0.0.1:7447", None, dir).expect_err("refused");
        assert!(e.contains("expected listen="), "{e}");
    }
}
