//! The zenoh configuration, built in code: no file or environment variable of zenoh's is
//! read, so what the bridge does on the network is what this module says.
//!
//! - mode `peer`, explicit endpoints only: the vessel listens on one, the shore connects to
//!   one and listens on none;
//! - multicast scouting and gossip off: nothing is announced or discovered;
//! - timestamping and the admin space off (no traffic nor state we do not use);
//! - user/password authentication from a [`crate::credentials`] file; a vessel listening
//!   beyond loopback must have one.
//!
//! Latency: every publisher is `express` (each message leaves at once instead of waiting
//! for a batch to fill; see [`crate::link`]); QoS stays on and `transport/unicast/lowlatency`
//! off: 1.10 takes lowlatency only with QoS off, and it measured no faster than express
//! (docs/remote.md, Latency).

use std::net::SocketAddr;
use std::time::Duration;

use crate::credentials::Credentials;

/// How long the shore keeps trying to reach the vessel.
pub const CONNECT_PATIENCE: Duration = Duration::from_secs(10);

/// Largest message zenoh reassembles: the scenario reply (at most 1 MiB) and some slack.
pub const MAX_MESSAGE_SIZE: usize = 2 << 20;

/// A refused flag or a configuration zenoh did not take.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// An endpoint that is not `tcp/IP:PORT`.
    #[error("{flag} {value}: {reason}")]
    Endpoint {
        flag: &'static str,
        value: String,
        reason: String,
    },
    /// A vessel listening beyond loopback without authentication.
    #[error("--listen {0}: not a loopback address, so anyone who can reach it could command the vessel; give --credentials FILE (or listen on 127.0.0.1/[::1])")]
    ListenNeedsCredentials(String),
    /// A key zenoh refused (a bug of ours, or another zenoh version).
    #[error("zenoh config {key}: {reason}")]
    Zenoh { key: String, reason: String },
}

/// Which side of the link this process is, with its one endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Listens (on the vessel).
    Vessel { listen: SocketAddr },
    /// Connects (on the shore).
    Shore { connect: SocketAddr },
}

/// `tcp/IP:PORT` (IPv4 `tcp/10.0.0.2:7447` or IPv6 `tcp/[fe80::1]:7447`, port 1-65535);
/// host names and other protocols are refused, so the address used is the one given.
pub fn parse_endpoint(flag: &'static str, value: &str) -> Result<SocketAddr, ConfigError> {
    let bad = |reason: &str| ConfigError::Endpoint {
        flag,
        value: value.to_owned(),
        reason: reason.to_owned(),
    };
    let addr = value
        .strip_prefix("tcp/")
        .ok_or_else(|| bad("only tcp/IP:PORT endpoints are accepted"))?;
    let addr: SocketAddr = addr.parse().map_err(|_| {
        bad("expected tcp/IP:PORT, e.g. tcp/192.0.2.1:7447 or tcp/[::1]:7447 (no host names)")
    })?;
    if addr.port() == 0 {
        return Err(bad("port 0: give the port the other side will use"));
    }
    Ok(addr)
}

/// The endpoint in zenoh's syntax.
fn endpoint(addr: &SocketAddr) -> String {
    format!("tcp/{addr}")
}

/// The zenoh config of `role`, presenting (and, on the vessel, checking against) `creds`.
pub fn zenoh_config(role: Role, creds: Option<&Credentials>) -> Result<zenoh::Config, ConfigError> {
    if let Role::Vessel { listen } = role {
        if creds.is_none() && !listen.ip().is_loopback() {
            return Err(ConfigError::ListenNeedsCredentials(endpoint(&listen)));
        }
    }
    let mut c = zenoh::Config::default();
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value).map_err(|e| ConfigError::Zenoh {
            key: key.to_owned(),
            reason: e.to_string(),
        })
    };
    let json = |s: &str| serde_json::Value::from(s).to_string();
    set("mode", json("peer"))?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    set("timestamping/enabled", "false".into())?;
    set("adminspace/enabled", "false".into())?;
    // Zenoh would reassemble a message of up to 1 GiB from a peer; ours are a few hundred
    // bytes, and the largest (the scenario) at most 1 MiB.
    set(
        "transport/link/rx/max_message_size",
        MAX_MESSAGE_SIZE.to_string(),
    )?;
    match role {
        Role::Vessel { listen } => {
            set(
                "listen/endpoints",
                format!("[{}]", json(&endpoint(&listen))),
            )?;
            set("connect/endpoints", "[]".into())?;
        }
        Role::Shore { connect } => {
            set("listen/endpoints", "[]".into())?;
            set(
                "connect/endpoints",
                format!("[{}]", json(&endpoint(&connect))),
            )?;
            // Open fails (instead of retrying for ever) once the patience is spent.
            set(
                "connect/timeout_ms",
                CONNECT_PATIENCE.as_millis().to_string(),
            )?;
            set("connect/exit_on_failure", "true".into())?;
            set(
                "connect/retry",
                "{period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2}".into(),
            )?;
        }
    }
    if let Some(creds) = creds {
        set("transport/auth/usrpwd/user", json(&creds.user))?;
        set("transport/auth/usrpwd/password", json(&creds.password))?;
        if let Role::Vessel { .. } = role {
            let path = creds.path.to_string_lossy();
            set("transport/auth/usrpwd/dictionary_file", json(&path))?;
        }
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_tcp_ip_port_only() {
        assert!(parse_endpoint("--listen", "tcp/127.0.0.1:7447").is_ok());
        assert!(parse_endpoint("--listen", "tcp/[::1]:7447").is_ok());
        for bad in [
            "127.0.0.1:7447",
            "udp/127.0.0.1:7447",
            "tcp/localhost:7447",
            "tcp/127.0.0.1",
            "tcp/127.0.0.1:0",
            "tcp/127.0.0.1:7447#iface=eth0",
        ] {
            assert!(parse_endpoint("--listen", bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn non_loopback_listen_needs_credentials() {
        let any = parse_endpoint("--listen", "tcp/0.0.0.0:7447").expect("endpoint");
        let err = zenoh_config(Role::Vessel { listen: any }, None).expect_err("refused");
        assert!(matches!(err, ConfigError::ListenNeedsCredentials(_)));
        let lo = parse_endpoint("--listen", "tcp/127.0.0.1:7447").expect("endpoint");
        assert!(zenoh_config(Role::Vessel { listen: lo }, None).is_ok());
    }

    #[test]
    fn scouting_and_gossip_are_off_and_endpoints_explicit() {
        let lo = parse_endpoint("--connect", "tcp/127.0.0.1:7447").expect("endpoint");
        for role in [Role::Vessel { listen: lo }, Role::Shore { connect: lo }] {
            let c = zenoh_config(role, None).expect("config");
            assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
            assert_eq!(c.get_json("scouting/gossip/enabled").unwrap(), "false");
            assert_eq!(c.get_json("mode").unwrap(), "\"peer\"");
        }
        let shore = zenoh_config(Role::Shore { connect: lo }, None).expect("config");
        assert_eq!(shore.get_json("listen/endpoints").unwrap(), "[]");
        assert_eq!(
            shore.get_json("connect/endpoints").unwrap(),
            "[\"tcp/127.0.0.1:7447\"]"
        );
    }
}
