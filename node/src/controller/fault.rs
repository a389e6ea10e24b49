//! Deliberate failures for the fault tests, compiled only with the `fault-injection`
//! feature, which only the tests' build of the process binaries turns on: a shipped
//! controller has no such argument and reads no such variable, and `asv` has no flag for it.
//! A test sets [`ENV`] in the environment of `asv run`; the first controller (epoch 1) of
//! the run reads it, and its replacements, which inherit it, do not fail again.

/// The environment variable a test build's first controller takes its fault from.
pub const ENV: &str = "ASV_TEST_FAULT";

/// A failure at tick N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// Abort the process at tick N.
    Crash(u64),
    /// Stop answering (but stay alive) at tick N.
    Hang(u64),
    /// Publish non-finite commands from tick N on.
    Nan(u64),
}

/// Parses `crash-at=N`, `hang-at=N` or `nan-at=N`.
pub fn parse_fault(s: &str) -> Result<Fault, String> {
    let (what, n) = s
        .split_once('=')
        .ok_or("expected crash-at=N, hang-at=N or nan-at=N")?;
    let n: u64 = n.parse().map_err(|e| format!("tick: {e}"))?;
    match what {
        "crash-at" => Ok(Fault::Crash(n)),
        "hang-at" => Ok(Fault::Hang(n)),
        "nan-at" => Ok(Fault::Nan(n)),
        _ => Err(format!("unknown fault {what}")),
    }
}

/// The fault [`ENV`] names for the controller of `epoch`: only the run's first (epoch 1).
pub fn from_env(epoch: u32) -> Result<Option<Fault>, String> {
    match std::env::var(ENV) {
        Ok(spec) if epoch == 1 => parse_fault(&spec)
            .map(Some)
            .map_err(|e| format!("{ENV}: {e}")),
        Ok(_) | Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(_)) => Err(format!("{ENV}: not UTF-8")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_and_bad_ones_are_refused() {
        assert_eq!(parse_fault("crash-at=7"), Ok(Fault::Crash(7)));
        assert_eq!(parse_fault("hang-at=0"), Ok(Fault::Hang(0)));
        assert_eq!(parse_fault("nan-at=12"), Ok(Fault::Nan(12)));
        assert_eq!(
            parse_fault("melt-at=1"),
            Err("unknown fault melt-at".into())
        );
        assert!(parse_fault("crash-at=x").is_err());
        assert!(parse_fault("crash").is_err());
    }
}
