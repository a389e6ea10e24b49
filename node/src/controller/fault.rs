//! Deliberate failures for the fault tests, compiled only with the `fault-injection`
//! feature, which only the tests' build of the process binaries turns on: a shipped
//! controller has no such argument and reads no such variable, and `asv` has no flag for it.
//! A test sets [`ENV`] in the environment of `asv run`; the first controller (epoch 1) of
//! the run reads it, and its replacements, which inherit it, do not fail again. `E:FAULT`
//! names another epoch (`2:stall-at=8000`: the first scheduled swap's standby).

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
    /// Before the first command at or after tick N, sit still for [`STALL`] (once).
    Stall(u64),
}

/// How long a [`Fault::Stall`] lasts.
pub const STALL: std::time::Duration = std::time::Duration::from_millis(1500);

/// Parses `crash-at=N`, `hang-at=N` or `nan-at=N`.
pub fn parse_fault(s: &str) -> Result<Fault, String> {
    let (what, n) = s
        .split_once('=')
        .ok_or("expected crash-at=N, hang-at=N, nan-at=N or stall-at=N")?;
    let n: u64 = n.parse().map_err(|e| format!("tick: {e}"))?;
    match what {
        "crash-at" => Ok(Fault::Crash(n)),
        "hang-at" => Ok(Fault::Hang(n)),
        "nan-at" => Ok(Fault::Nan(n)),
        "stall-at" => Ok(Fault::Stall(n)),
        _ => Err(format!("unknown fault {what}")),
    }
}

/// The fault [`ENV`] names for the controller of `epoch`: `FAULT` for epoch 1, `E:FAULT`
/// for epoch E.
pub fn from_env(epoch: u32) -> Result<Option<Fault>, String> {
    let spec = match std::env::var(ENV) {
        Ok(spec) => spec,
        Err(std::env::VarError::NotPresent) => return Ok(None),
        Err(std::env::VarError::NotUnicode(_)) => return Err(format!("{ENV}: not UTF-8")),
    };
    let (target, fault) = match spec.split_once(':') {
        Some((e, f)) => (
            e.parse::<u32>().map_err(|e| format!("{ENV}: epoch: {e}"))?,
            f,
        ),
        None => (1, spec.as_str()),
    };
    let fault = parse_fault(fault).map_err(|e| format!("{ENV}: {e}"))?;
    Ok((target == epoch).then_some(fault))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_and_bad_ones_are_refused() {
        assert_eq!(parse_fault("crash-at=7"), Ok(Fault::Crash(7)));
        assert_eq!(parse_fault("hang-at=0"), Ok(Fault::Hang(0)));
        assert_eq!(parse_fault("nan-at=12"), Ok(Fault::Nan(12)));
        assert_eq!(parse_fault("stall-at=3"), Ok(Fault::Stall(3)));
        assert_eq!(
            parse_fault("melt-at=1"),
            Err("unknown fault melt-at".into())
        );
        assert!(parse_fault("crash-at=x").is_err());
        assert!(parse_fault("crash").is_err());
    }
}
