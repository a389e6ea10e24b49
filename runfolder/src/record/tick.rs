//! One tick of a run as `log.csv` holds it ([`TickRecord`]) and the controller instance
//! that commanded it ([`ControllerLabel`]).

use std::fmt;

use asv_controller::{is_valid_name, tracking_error, ControllerKind, MAX_NAME_LEN};

use super::column::Column;
use super::timing_csv::TickTiming;

/// A law's name as a label holds it: one [`is_valid_name`] accepts, in a fixed array so that
/// recording a tick allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LawName {
    len: u8,
    bytes: [u8; MAX_NAME_LEN],
}

impl LawName {
    /// `name`, if it is a valid law name.
    pub fn new(name: &str) -> Option<Self> {
        if !is_valid_name(name) {
            return None;
        }
        let mut bytes = [0; MAX_NAME_LEN];
        bytes[..name.len()].copy_from_slice(name.as_bytes());
        Some(Self {
            len: name.len() as u8,
            bytes,
        })
    }

    /// `name` if it is a valid law name, else `?` (what a label of a name that is not a law's
    /// reads as; the plant applies only named commands, so a run's log never holds one).
    pub fn or_unknown(name: Option<&str>) -> Self {
        name.and_then(Self::new).unwrap_or_else(|| {
            let mut bytes = [0; MAX_NAME_LEN];
            bytes[0] = b'?';
            Self { len: 1, bytes }
        })
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        // ASCII by construction.
        std::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("?")
    }
}

/// The controller instance that produced a command: its law's name and its epoch
/// (`pid#1`, `feedback-linearization#3`). Fixed-size, so recording it allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControllerLabel {
    /// The law's name, as it names itself (a built-in kind's name, or a user's law's).
    pub name: LawName,
    /// Its epoch: 1 for the first instance, incremented by every swap or restart.
    pub epoch: u32,
}

impl ControllerLabel {
    /// Epoch `epoch` of a built-in law.
    pub fn builtin(kind: ControllerKind, epoch: u32) -> Self {
        Self {
            name: LawName::new(kind.name()).expect("built-in names are valid"),
            epoch,
        }
    }

    /// Epoch `epoch` of the law called `name`; `None` unless `name` is a valid law name.
    pub fn named(name: &str, epoch: u32) -> Option<Self> {
        Some(Self {
            name: LawName::new(name)?,
            epoch,
        })
    }

    /// The law's name.
    pub fn name(&self) -> &str {
        self.name.as_str()
    }
}

impl fmt::Display for ControllerLabel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}#{}", self.name(), self.epoch)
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
    /// The tick's row of `timing.csv` (multi-process runs only; not a column of the log).
    pub timing: Option<TickTiming>,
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
            timing: None,
        }
    }

    /// The row with its timing (`timing.csv`), as the recorder measured it.
    pub fn with_timing(self, timing: TickTiming) -> Self {
        Self {
            timing: Some(timing),
            ..self
        }
    }

    /// Column `c` as a number (`tick` as f64); `controller` is not a number and gives NaN.
    pub fn get(&self, c: Column) -> f64 {
        use Column::*;
        match c {
            Tick => self.k as f64,
            T => self.t,
            X => self.eta[0],
            Y => self.eta[1],
            Psi => self.eta[2],
            U => self.nu[0],
            V => self.nu[1],
            R => self.nu[2],
            XRef => self.eta_ref[0],
            YRef => self.eta_ref[1],
            PsiRef => self.eta_ref[2],
            EX => self.error[0],
            EY => self.error[1],
            EPsi => self.error[2],
            TauX => self.tau[0],
            TauY => self.tau[1],
            TauPsi => self.tau[2],
            KpX => self.gains[0],
            KiX => self.gains[1],
            KdX => self.gains[2],
            KpY => self.gains[3],
            KiY => self.gains[4],
            KdY => self.gains[5],
            KpPsi => self.gains[6],
            KiPsi => self.gains[7],
            KdPsi => self.gains[8],
            Controller => f64::NAN,
        }
    }
}
