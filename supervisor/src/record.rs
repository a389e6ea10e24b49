//! One tick of a run as `log.csv` holds it, and the writer that gives every mode the same bytes.

use std::fmt;
use std::io::{self, Write};

use asv_controller::{tracking_error, ControllerKind};

/// `log.csv`'s header, exactly as SPEC §7 fixes it.
pub const LOG_HEADER: &str = "tick,t,x,y,psi,u,v,r,x_ref,y_ref,psi_ref,e_x,e_y,e_psi,\
tau_x,tau_y,tau_psi,kp_x,ki_x,kd_x,kp_y,ki_y,kd_y,kp_psi,ki_psi,kd_psi,controller";

/// The controller instance that produced a command: kind and epoch (`pid#1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ControllerLabel {
    /// Its kind.
    pub kind: ControllerKind,
    /// Its epoch: 1 for the first instance, incremented by every swap or restart.
    pub epoch: u32,
}

impl fmt::Display for ControllerLabel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}#{}", self.kind, self.epoch)
    }
}

/// Row `k` of the log: the state at `t_k` before `cmd_k` acts, the reference and error at
/// `t_k`, the command applied over `[t_k, t_{k+1})`, and the gains it used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// Tick `k`.
    pub k: u64,
    /// `t_k = k·dt` in s.
    pub t: f64,
    /// `[x, y, ψ]` at `t_k` (m, m, rad; ψ unwrapped).
    pub eta: [f64; 3],
    /// `[u, v, r]` at `t_k` (m/s, m/s, rad/s).
    pub nu: [f64; 3],
    /// `η_ref(t_k)`.
    pub eta_ref: [f64; 3],
    /// `e = η_ref − η`, heading wrapped.
    pub error: [f64; 3],
    /// The command applied over the step (N, N, N·m).
    pub tau: [f64; 3],
    /// Gains in log order (`kp_x, ki_x, kd_x, …`).
    pub gains: [f64; 9],
    /// Who produced the command.
    pub controller: ControllerLabel,
}

impl TickRecord {
    /// Builds a row; the error is derived from state and reference by the one shared function,
    /// so every mode computes it identically.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        k: u64,
        t: f64,
        eta: [f64; 3],
        nu: [f64; 3],
        eta_ref: [f64; 3],
        tau: [f64; 3],
        gains: [f64; 9],
        controller: ControllerLabel,
    ) -> Self {
        Self {
            k,
            t,
            eta,
            nu,
            eta_ref,
            error: tracking_error(&eta_ref, &eta),
            tau,
            gains,
            controller,
        }
    }
}

/// Writes the header line.
pub fn write_header(out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "{LOG_HEADER}")
}

/// Writes one row; floats in Rust's shortest round-trip form, so equal values give equal bytes.
pub fn write_row(out: &mut impl Write, r: &TickRecord) -> io::Result<()> {
    write!(out, "{},{}", r.k, r.t)?;
    for v in r
        .eta
        .iter()
        .chain(&r.nu)
        .chain(&r.eta_ref)
        .chain(&r.error)
        .chain(&r.tau)
        .chain(&r.gains)
    {
        write!(out, ",{v}")?;
    }
    writeln!(out, ",{}", r.controller)
}

/// Writes a whole log.
pub fn write_log(out: &mut impl Write, records: &[TickRecord]) -> io::Result<()> {
    write_header(out)?;
    for r in records {
        write_row(out, r)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_has_27_columns_and_rows_match() {
        assert_eq!(LOG_HEADER.split(',').count(), 27);
        let r = TickRecord::new(
            3,
            0.03,
            [1.0, 2.0, 0.5],
            [0.1, 0.0, -0.25],
            [1.5, 2.0, 0.5],
            [1.0, 0.0, 0.0],
            [1.0; 9],
            ControllerLabel {
                kind: ControllerKind::FuzzyPid,
                epoch: 2,
            },
        );
        let mut buf = Vec::new();
        write_row(&mut buf, &r).expect("writing to a Vec cannot fail");
        let line = String::from_utf8(buf).expect("ASCII");
        assert_eq!(line.trim_end().split(',').count(), 27);
        assert!(line.starts_with("3,0.03,1,2,0.5,0.1,0,-0.25,1.5,2,0.5,0.5,0,0,"));
        assert!(line.ends_with(",fuzzy-pid#2\n"));
    }
}
