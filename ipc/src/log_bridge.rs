//! Forwards iceoryx2's internal log into `tracing`, so that it obeys the process's
//! `RUST_LOG`-style filter instead of printing to the console on its own.

use std::sync::Once;

use iceoryx2_log::{Log, LogLevel};

struct TracingBridge;

impl Log for TracingBridge {
    fn log(
        &self,
        log_level: LogLevel,
        origin: core::fmt::Arguments,
        formatted_message: core::fmt::Arguments,
    ) {
        match log_level {
            LogLevel::Trace => tracing::trace!(target: "iceoryx2", %origin, "{formatted_message}"),
            LogLevel::Debug => tracing::debug!(target: "iceoryx2", %origin, "{formatted_message}"),
            LogLevel::Info => tracing::info!(target: "iceoryx2", %origin, "{formatted_message}"),
            LogLevel::Warn => tracing::warn!(target: "iceoryx2", %origin, "{formatted_message}"),
            LogLevel::Error | LogLevel::Fatal => {
                tracing::error!(target: "iceoryx2", %origin, "{formatted_message}")
            }
        }
    }
}

static BRIDGE: TracingBridge = TracingBridge;
static INIT: Once = Once::new();

/// Installs the bridge once per process. iceoryx2's own level gate is set from
/// `IOX2_LOG_LEVEL`, defaulting to `warn`: below that, iceoryx2 is chatty about expected
/// events (a service opened instead of created, a stale node cleaned).
pub(crate) fn install() {
    INIT.call_once(|| {
        let _ = iceoryx2_log::set_logger(&BRIDGE);
        iceoryx2_log::set_log_level_from_env_or(LogLevel::Warn);
    });
}
