//! Numbers in our CSV files, written fast and exactly as Rust's `Debug` writes them.
//!
//! SPEC §7: `log.csv`'s floats are the shortest form that round-trips, as Rust's `{:?}` of
//! `f64` writes it: `0.5`, `1.0`, `-0.0`, and an exponent below 1e-4 and from 1e16 on
//! (`1.5e-7`, `1e16`). Formatting 25 floats a tick through `core::fmt` was half of the
//! supervisor's CPU in a lockstep run (grisu plus the formatter machinery); [`write_f64`]
//! takes the digits from `ryu`, which finds the same shortest digits closest to the value, and
//! lays them out as `Debug` does.
//!
//! The two differ only where two shortest candidates are equally close (ryu rounds the tie to
//! even, `Debug` up, e.g. `1658206780088562.25`). That needs a value whose exact decimal
//! expansion has at most 18 significant digits and a fractional part; such values go to
//! `Debug` itself. The tests hold the writer to `Debug` byte for byte, so the bytes of a log
//! (the determinism contract) do not depend on which writer made them.

use std::io::{self, Write};

/// Below this magnitude (and above 0) `Debug` writes an exponent.
const SMALL_CUTOFF: f64 = 1e-4;
/// From this magnitude on `Debug` writes an exponent.
const LARGE_CUTOFF: f64 = 1e16;
/// ryu writes decimals (`0.00001`) from this magnitude on, where `Debug` writes an exponent
/// up to [`SMALL_CUTOFF`]: only that band needs its digits laid out again.
const RYU_DECIMAL_FROM: f64 = 1e-5;

/// Writes `v` exactly as `write!(out, "{v:?}")` would.
pub fn write_f64(out: &mut impl Write, v: f64) -> io::Result<()> {
    if !v.is_finite() || v == 0.0 || may_tie(v) {
        return write!(out, "{v:?}");
    }
    let mut buf = ryu::Buffer::new();
    let text = buf.format_finite(v);
    let abs = v.abs();
    if !(RYU_DECIMAL_FROM..SMALL_CUTOFF).contains(&abs) {
        // ryu lays the digits out as `Debug` does everywhere but there: decimals below 1e16
        // (`0.5`, `123.0`), an exponent from 1e16 on and, outside that band, below 1e-4.
        return out.write_all(text.as_bytes());
    }
    let (digits, exponent) = Digits::of(text.as_bytes());
    let digits = digits.as_slice();
    if v.is_sign_negative() {
        out.write_all(b"-")?;
    }
    if !(SMALL_CUTOFF..LARGE_CUTOFF).contains(&abs) {
        // d₁[.d₂…dₙ]e±x
        out.write_all(&digits[..1])?;
        if digits.len() > 1 {
            out.write_all(b".")?;
            out.write_all(&digits[1..])?;
        }
        out.write_all(b"e")?;
        return out.write_all(itoa::Buffer::new().format(exponent).as_bytes());
    }
    if exponent < 0 {
        out.write_all(b"0.")?;
        write_zeros(out, (-exponent - 1) as usize)?;
        return out.write_all(digits);
    }
    let int_len = exponent as usize + 1;
    if digits.len() <= int_len {
        out.write_all(digits)?;
        write_zeros(out, int_len - digits.len())?;
        out.write_all(b".0")
    } else {
        out.write_all(&digits[..int_len])?;
        out.write_all(b".")?;
        out.write_all(&digits[int_len..])
    }
}

/// The significant digits of a number ryu wrote (no leading or trailing zeros, at most 17)
/// and its decimal exponent: the value is d₁.d₂…dₙ × 10^exponent.
struct Digits {
    digits: [u8; 17],
    len: usize,
}

impl Digits {
    fn of(s: &[u8]) -> (Digits, i32) {
        let (mantissa, exp) = match s.iter().position(|&b| b == b'e') {
            Some(e) => {
                let x = std::str::from_utf8(&s[e + 1..])
                    .ok()
                    .and_then(|x| x.parse::<i32>().ok())
                    .expect("ryu writes a decimal exponent after `e`");
                (&s[..e], x)
            }
            None => (s, 0),
        };
        let mut d = Digits {
            digits: [0; 17],
            len: 0,
        };
        // Position of the point among all the mantissa's digits, and leading zeros skipped.
        let mut int_digits = None;
        let mut seen = 0i32;
        let mut leading = 0i32;
        for &b in mantissa {
            match b {
                b'.' => int_digits = Some(seen),
                b'0'..=b'9' => {
                    seen += 1;
                    if d.len == 0 && b == b'0' {
                        leading += 1;
                    } else if d.len < d.digits.len() {
                        d.digits[d.len] = b;
                        d.len += 1;
                    }
                }
                _ => {} // the sign
            }
        }
        while d.len > 1 && d.digits[d.len - 1] == b'0' {
            d.len -= 1;
        }
        let int_digits = int_digits.unwrap_or(seen);
        (d, exp + int_digits - leading - 1)
    }

    fn as_slice(&self) -> &[u8] {
        &self.digits[..self.len]
    }
}

/// Whether two shortest decimal candidates can be equally close to `v`: only when `v` is
/// `M·2^e` (M odd) with `e < 0` and its exact expansion, `M·5^-e` as digits, is shorter than
/// 19 digits (a tie sits half-way between two candidates of at most 17 digits).
fn may_tie(v: f64) -> bool {
    let bits = v.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1 << 52) - 1);
    let (mut m, mut e) = if biased == 0 {
        (fraction, -1074)
    } else {
        (fraction | (1 << 52), biased - 1075)
    };
    if m == 0 {
        return false;
    }
    let zeros = m.trailing_zeros();
    m >>= zeros;
    e += zeros as i32;
    // 5^27 > 10^18: a longer expansion cannot tie.
    if !(-26..0).contains(&e) {
        return false;
    }
    u128::from(m) * 5u128.pow((-e) as u32) < 1_000_000_000_000_000_000
}

/// Writes `v` in decimal, as `write!(out, "{v}")` would.
pub fn write_u64(out: &mut impl Write, v: u64) -> io::Result<()> {
    out.write_all(itoa::Buffer::new().format(v).as_bytes())
}

fn write_zeros(out: &mut impl Write, mut n: usize) -> io::Result<()> {
    const ZEROS: [u8; 64] = [b'0'; 64];
    while n > 0 {
        let chunk = n.min(ZEROS.len());
        out.write_all(&ZEROS[..chunk])?;
        n -= chunk;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ours(v: f64) -> String {
        let mut buf = Vec::new();
        write_f64(&mut buf, v).expect("writing to a Vec cannot fail");
        String::from_utf8(buf).expect("ASCII")
    }

    fn same_as_debug(v: f64) {
        assert_eq!(ours(v), format!("{v:?}"), "bits {:#018x}", v.to_bits());
    }

    #[test]
    fn edge_values_are_written_as_debug_writes_them() {
        for v in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            0.3,
            0.1 + 0.2,
            1e-4,
            0.99999e-4,
            1.00001e-4,
            1e-5,
            1.5e-5,
            1e-6,
            9999999999999998.0,
            1.5e-7,
            -1.234e-7,
            1e15,
            1e16,
            1e17,
            -1e17,
            1.2345e21,
            123456789012345680.0,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            5e-324,
            -5e-324,
            f64::from_bits(0x000f_ffff_ffff_ffff), // the largest subnormal
            9007199254740993.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            same_as_debug(v);
        }
    }

    #[test]
    fn every_magnitude_is_written_as_debug_writes_it() {
        // Random bit patterns cover every exponent; a fixed-seed xorshift keeps it repeatable.
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            same_as_debug(f64::from_bits(x));
            // And values of the sizes a log holds: short decimals and their neighbours.
            let v = (x >> 40) as f64 / 1000.0 - 8000.0;
            same_as_debug(v);
            same_as_debug(f64::from_bits(v.to_bits().wrapping_add(1)));
        }
        // Dyadic values with few fractional bits: where ties live.
        for _ in 0..100_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = (x >> (11 + x % 40)) as f64 / f64::from(1u32 << (x % 8));
            same_as_debug(v);
            same_as_debug(-v);
        }
        // 1658206780088562.25 (between …562.2 and …562.3) and 2^49 + 0.25.
        let ties = [f64::from_bits(0x4317_9085_685d_83c9), 2f64.powi(49) + 0.25];
        for v in ties.into_iter().chain([0.375, 12.25]) {
            assert!(may_tie(v), "{v}");
            same_as_debug(v);
        }
        for v in [0.1, 1.0, 1e300, 46.3455, 5e-324] {
            assert!(!may_tie(v), "{v}");
        }
        for e in -330..=310 {
            same_as_debug(10f64.powi(e));
            same_as_debug(-3.7 * 10f64.powi(e));
        }
    }

    #[test]
    fn integers_are_written_as_display_writes_them() {
        for v in [0, 1, 9, 10, 99, 1_000_000, u64::MAX / 3, u64::MAX] {
            let mut buf = Vec::new();
            write_u64(&mut buf, v).expect("writing to a Vec cannot fail");
            assert_eq!(buf, v.to_string().into_bytes());
        }
    }
}
