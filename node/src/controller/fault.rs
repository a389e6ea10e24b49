//! Deliberate failures for the fault tests (`--fault`), compiled only with the
//! `fault-injection` feature: a shipped controller has no such argument.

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
