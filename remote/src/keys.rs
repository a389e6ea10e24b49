//! The zenoh key expressions of one run, `<run>` being the run id as `asv` prints it
//! (`asv_0123456789abcdef_`; a trailing `_` is legal in a key expression).
//!
//! | key | direction | payload |
//! | --- | --- | --- |
//! | `asv/<run>/state` | vessel → shore | `StateSample` |
//! | `asv/<run>/reference` | vessel → shore | `ReferenceSample` |
//! | `asv/<run>/control` | vessel → shore | `ControlSample` |
//! | `asv/<run>/command` | shore → vessel | `CommandSample` (remote controllers' epochs only) |
//! | `asv/<run>/ready` | shore → vessel | `ReadySample` (remote controllers only) |
//! | `asv/<run>/onboard-command` | vessel → shore | `CommandSample` of the vessel's own controllers (a remote standby takes over from them) |
//! | `asv/<run>/applied` | vessel → shore | `AppliedSample` |
//! | `asv/<run>/swap` | queryable on the vessel | query: `SwapRequest`; reply: `SwapReply` (join, swap) |
//! | `asv/<run>/scenario` | queryable on the vessel | the scenario file's text (UTF-8) |
//! | `asv/<run>/history` | queryable on the vessel | one reply per held reference and control sample, on the `reference`/`control` keys |
//!
//! Every sample payload is [`crate::wire`]-encoded.

/// The run's key expressions, built once (no formatting in the per-sample path).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    /// The run id, normalised (`asv_<16hex>_`).
    pub run: String,
    /// [`crate::wire`] run tag of `run`.
    pub tag: u64,
    pub state: String,
    pub reference: String,
    pub control: String,
    pub command: String,
    pub ready: String,
    pub onboard_command: String,
    pub applied: String,
    pub swap: String,
    pub scenario: String,
    pub history: String,
}

impl Keys {
    /// The keys of run `id`; `None` unless it is a run id (`asv_<16 lowercase hex>_`).
    pub fn new(id: &str) -> Option<Self> {
        let run = asv_ipc::parse_unique_prefix("asv", id)?;
        let tag = crate::wire::run_tag(&run)?;
        let key = |leaf: &str| format!("asv/{run}/{leaf}");
        Some(Self {
            state: key("state"),
            reference: key("reference"),
            control: key("control"),
            command: key("command"),
            ready: key("ready"),
            onboard_command: key("onboard-command"),
            applied: key("applied"),
            swap: key("swap"),
            scenario: key("scenario"),
            history: key("history"),
            tag,
            run,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_valid_key_expressions() {
        let k = Keys::new("asv_0123456789abcdef").expect("a run id");
        assert_eq!(k.state, "asv/asv_0123456789abcdef_/state");
        for key in [
            &k.state,
            &k.reference,
            &k.control,
            &k.command,
            &k.ready,
            &k.onboard_command,
            &k.applied,
            &k.swap,
        ] {
            assert!(
                zenoh::key_expr::KeyExpr::try_from(key.as_str()).is_ok(),
                "{key}"
            );
        }
        assert!(Keys::new("asv_*").is_none());
        assert!(Keys::new("asv/x").is_none());
    }
}
