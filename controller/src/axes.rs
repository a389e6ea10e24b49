//! The three controlled axes and the tracking error, with the heading wrapped.

use std::f64::consts::{PI, TAU};

/// The three controlled axes, in the order of every `[f64; 3]` here: x, y (earth frame), ψ.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// North position.
    X = 0,
    /// East position.
    Y = 1,
    /// Heading.
    Psi = 2,
}

/// Axis indices, for loops over `[f64; 3]`.
pub const AXES: [usize; 3] = [0, 1, 2];

/// Smallest signed angle: wraps `a` (rad) into `[−π, π)`.
#[inline]
pub fn ssa(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// Tracking error `e = η_ref − η` with the heading error wrapped by [`ssa`].
#[inline]
pub fn tracking_error(eta_ref: &[f64; 3], eta: &[f64; 3]) -> [f64; 3] {
    [
        eta_ref[0] - eta[0],
        eta_ref[1] - eta[1],
        ssa(eta_ref[2] - eta[2]),
    ]
}
