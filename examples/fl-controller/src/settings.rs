//! The law's table in the scenario file, `[external.feedback-linearization]`, and its
//! validation: every refusal names the key (`external.feedback-linearization.kp[1]`) and the
//! reason, so a user can fix the file without reading code.

use asv_controller::{Gains, AXES};
use serde::Deserialize;

/// The scenario file's table for this law.
pub const TABLE: &str = "external.feedback-linearization";

/// `[external.feedback-linearization]` as written. The gains shape the earth-frame error
/// dynamics `ë + K_d ė + K_p e + K_i ∫e = 0` per axis x, y, ψ; they are accelerations per
/// error (1/s², 1/s, 1/s³), not forces, because the law scales them by the vessel's inertia.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table {
    /// `K_p` per axis, 1/s² (> 0).
    pub kp: [f64; 3],
    /// `K_d` per axis, 1/s (> 0).
    pub kd: [f64; 3],
    /// `K_i` per axis, 1/s³ (≥ 0, below `K_p·K_d`); zero by default: with the model cancelled
    /// exactly, only a disturbance leaves a steady error for it to remove.
    #[serde(default)]
    pub ki: [f64; 3],
    /// Time constant in s with which a take-over offset decays (> 0); by default the
    /// scenario's `controller.bumpless_time_constant`, the one the PID uses.
    #[serde(default)]
    pub bumpless_time_constant: Option<f64>,
}

/// Validated settings of the law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The error-dynamics gains (logged in the `kp`, `ki`, `kd` columns).
    pub gains: Gains,
    /// Decay time constant of the bumpless offset, s.
    pub bumpless_time_constant: f64,
}

/// A refused value: which key of the scenario file and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct InvalidSetting {
    /// Dotted key path, e.g. `external.feedback-linearization.kp[1]`.
    pub key: String,
    /// What is wrong, in words.
    pub reason: String,
}

fn refuse(key: String, reason: String) -> InvalidSetting {
    InvalidSetting { key, reason }
}

/// Refuses NaN, infinities and negative values; with `positive`, zero too.
fn check_axes(name: &str, v: &[f64; 3], positive: bool) -> Result<(), InvalidSetting> {
    for (i, x) in v.iter().enumerate() {
        let key = || format!("{TABLE}.{name}[{i}]");
        if !x.is_finite() {
            return Err(refuse(key(), format!("must be a finite number, got {x}")));
        }
        if *x < 0.0 {
            return Err(refuse(key(), format!("must not be negative, got {x}")));
        }
        if positive && *x == 0.0 {
            return Err(refuse(
                key(),
                format!("must be positive for the error to converge, got {x}"),
            ));
        }
    }
    Ok(())
}

impl Table {
    /// Checks every value; `default_bumpless` (the scenario's
    /// `controller.bumpless_time_constant`) stands in for a missing `bumpless_time_constant`.
    pub fn validate(&self, default_bumpless: f64) -> Result<Settings, InvalidSetting> {
        check_axes("kp", &self.kp, true)?;
        check_axes("kd", &self.kd, true)?;
        check_axes("ki", &self.ki, false)?;
        // s³ + K_d s² + K_p s + K_i is Hurwitz iff K_p·K_d > K_i (Routh), the others positive.
        for i in AXES {
            let bound = self.kp[i] * self.kd[i];
            if self.ki[i] >= bound {
                return Err(refuse(
                    format!("{TABLE}.ki[{i}]"),
                    format!(
                        "must be below kp[{i}]·kd[{i}] = {bound} for stable error dynamics, got {}",
                        self.ki[i]
                    ),
                ));
            }
        }
        let t = self.bumpless_time_constant.unwrap_or(default_bumpless);
        if !(t.is_finite() && t > 0.0) {
            return Err(refuse(
                format!("{TABLE}.bumpless_time_constant"),
                format!("must be a positive number of seconds, got {t}"),
            ));
        }
        Ok(Settings {
            gains: Gains {
                kp: self.kp,
                ki: self.ki,
                kd: self.kd,
            },
            bumpless_time_constant: t,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> Result<Table, String> {
        toml::from_str(text).map_err(|e| e.message().to_string())
    }

    fn refusal(text: &str) -> String {
        table(text)
            .expect("the table parses")
            .validate(1.0)
            .expect_err("the table is refused")
            .to_string()
    }

    #[test]
    fn a_complete_table_is_accepted_with_the_defaults_filled_in() {
        let s = table("kp = [1.0, 2.0, 3.0]\nkd = [4.0, 5.0, 6.0]")
            .expect("parses")
            .validate(0.7)
            .expect("valid");
        assert_eq!(s.gains.kp, [1.0, 2.0, 3.0]);
        assert_eq!(s.gains.kd, [4.0, 5.0, 6.0]);
        assert_eq!(s.gains.ki, [0.0; 3]);
        assert_eq!(s.bumpless_time_constant, 0.7);
        let s = table("kp = [1.0, 2.0, 3.0]\nkd = [4.0, 5.0, 6.0]\nki = [0.5, 0.0, 1.0]\nbumpless_time_constant = 2.5")
            .expect("parses")
            .validate(0.7)
            .expect("valid");
        assert_eq!(s.gains.ki, [0.5, 0.0, 1.0]);
        assert_eq!(s.bumpless_time_constant, 2.5);
    }

    #[test]
    fn bad_values_are_refused_with_key_and_reason() {
        let cases = [
            (
                "kp = [1.0, -1.0, 1.0]\nkd = [1.0, 1.0, 1.0]",
                "external.feedback-linearization.kp[1]: must not be negative, got -1",
            ),
            (
                "kp = [1.0, 1.0, 1.0]\nkd = [1.0, 1.0, 0.0]",
                "external.feedback-linearization.kd[2]: must be positive for the error to converge, got 0",
            ),
            (
                "kp = [nan, 1.0, 1.0]\nkd = [1.0, 1.0, 1.0]",
                "external.feedback-linearization.kp[0]: must be a finite number, got NaN",
            ),
            (
                "kp = [1.0, 1.0, 1.0]\nkd = [1.0, inf, 1.0]",
                "external.feedback-linearization.kd[1]: must be a finite number, got inf",
            ),
            (
                "kp = [1.0, 1.0, 1.0]\nkd = [1.0, 1.0, 1.0]\nki = [-0.5, 0.0, 0.0]",
                "external.feedback-linearization.ki[0]: must not be negative, got -0.5",
            ),
            (
                "kp = [4.0, 4.0, 4.0]\nkd = [4.0, 4.0, 4.0]\nki = [0.0, 0.0, 16.0]",
                "external.feedback-linearization.ki[2]: must be below kp[2]·kd[2] = 16 for stable error dynamics, got 16",
            ),
            (
                "kp = [1.0, 1.0, 1.0]\nkd = [1.0, 1.0, 1.0]\nbumpless_time_constant = 0.0",
                "external.feedback-linearization.bumpless_time_constant: must be a positive number of seconds, got 0",
            ),
        ];
        for (text, want) in cases {
            assert_eq!(refusal(text), want, "{text}");
        }
    }

    #[test]
    fn unknown_and_missing_keys_are_refused_by_the_parser() {
        let e = table("kp = [1.0, 1.0, 1.0]\nkd = [1.0, 1.0, 1.0]\nkq = 3").expect_err("unknown");
        assert!(e.starts_with("unknown field `kq`"), "{e}");
        let e = table("kp = [1.0, 1.0, 1.0]").expect_err("missing");
        assert_eq!(e, "missing field `kd`");
        let e = table("kp = [1.0, 1.0]\nkd = [1.0, 1.0, 1.0]").expect_err("short");
        assert_eq!(e, "invalid length 2, expected an array of length 3");
    }
}
