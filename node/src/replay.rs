//! Open-loop replay of a controller binary (`asv replay DIR --controller-bin PATH`): `asv`
//! starts the binary with `--replay` and writes one frame per recorded tick to its stdin; the
//! binary's law answers each with its command on stdout. No iceoryx2, no clock: the law sees
//! exactly the inputs it would have seen in the run. The frame layout is defined here once,
//! for both ends.
//!
//! - The binary first writes a hello: [`HELLO_MAGIC`], then one byte `n` and the law's name in
//!   `n` bytes (1–32, the name of `log.csv`'s `controller` column).
//! - Each input frame ([`INPUT_BYTES`]): `k` as u64, then `dt`, `η`, `ν`, `η_ref`, `η̇_ref`,
//!   `η̈_ref` as f64 (16 values), all little-endian.
//! - Each reply ([`REPLY_BYTES`]): `τ` then the nine gains in log order, f64 little-endian.
//! - The end of the input ends the replay: the binary exits 0.

use std::io::{self, Read, Write};

use asv_controller::{Command, ControlInput, Controller, Gains};

/// The first bytes a binary in replay mode writes.
pub const HELLO_MAGIC: [u8; 8] = *b"ASVRPL01";
/// An input frame's size.
pub const INPUT_BYTES: usize = 8 + 16 * 8;
/// A reply's size.
pub const REPLY_BYTES: usize = 12 * 8;

/// An input frame.
pub fn encode_input(input: &ControlInput) -> [u8; INPUT_BYTES] {
    let mut out = [0u8; INPUT_BYTES];
    out[..8].copy_from_slice(&input.k.to_le_bytes());
    let values = std::iter::once(input.dt)
        .chain(input.eta)
        .chain(input.nu)
        .chain(input.eta_ref)
        .chain(input.eta_ref_dot)
        .chain(input.eta_ref_ddot);
    for (slot, v) in out[8..].chunks_exact_mut(8).zip(values) {
        slot.copy_from_slice(&v.to_le_bytes());
    }
    out
}

/// The `i`-th f64 of `bytes`.
fn f64_at(bytes: &[u8], i: usize) -> f64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&bytes[8 * i..8 * i + 8]);
    f64::from_le_bytes(b)
}

/// Reads an input frame back.
pub fn decode_input(frame: &[u8; INPUT_BYTES]) -> ControlInput {
    let mut k = [0u8; 8];
    k.copy_from_slice(&frame[..8]);
    let v = &frame[8..];
    let three = |i: usize| [f64_at(v, i), f64_at(v, i + 1), f64_at(v, i + 2)];
    ControlInput {
        k: u64::from_le_bytes(k),
        dt: f64_at(v, 0),
        eta: three(1),
        nu: three(4),
        eta_ref: three(7),
        eta_ref_dot: three(10),
        eta_ref_ddot: three(13),
    }
}

/// A reply frame.
pub fn encode_reply(tau: &[f64; 3], gains: &[f64; 9]) -> [u8; REPLY_BYTES] {
    let mut out = [0u8; REPLY_BYTES];
    for (slot, v) in out.chunks_exact_mut(8).zip(tau.iter().chain(gains)) {
        slot.copy_from_slice(&v.to_le_bytes());
    }
    out
}

/// Reads a reply back: `τ` and the gains in log order.
pub fn decode_reply(frame: &[u8; REPLY_BYTES]) -> ([f64; 3], [f64; 9]) {
    let tau = [f64_at(frame, 0), f64_at(frame, 1), f64_at(frame, 2)];
    let gains = std::array::from_fn(|i| f64_at(frame, 3 + i));
    (tau, gains)
}

/// A command as a reply carries it (no error fields: the replay compares commands).
pub fn command_of(tau: [f64; 3], gains: [f64; 9]) -> Command {
    Command {
        tau,
        gains: Gains::from_log_order(gains),
        error: [0.0; 3],
        error_rate: [0.0; 3],
    }
}

/// The law's side: the hello, then one reply per input frame until the input ends; returns
/// the ticks answered.
pub fn serve<C: Controller>(law: &mut C, input: impl Read, output: impl Write) -> io::Result<u64> {
    let mut input = io::BufReader::new(input);
    let mut output = io::BufWriter::new(output);
    let name = law.name().as_bytes();
    let len = u8::try_from(name.len())
        .ok()
        .filter(|n| (1..=32).contains(n))
        .ok_or_else(|| io::Error::other("the law's name must be 1 to 32 bytes"))?;
    output.write_all(&HELLO_MAGIC)?;
    output.write_all(&[len])?;
    output.write_all(name)?;
    output.flush()?;
    let mut frame = [0u8; INPUT_BYTES];
    let mut ticks = 0;
    loop {
        match input.read_exact(&mut frame) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => break,
            Err(e) => return Err(e),
        }
        let cmd = law.step(&decode_input(&frame));
        output.write_all(&encode_reply(&cmd.tau, &cmd.gains.as_log_order()))?;
        // `asv` waits for each reply before it sends the next input.
        output.flush()?;
        ticks += 1;
    }
    Ok(ticks)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_read_back_bit_for_bit() {
        let input = ControlInput {
            k: 123_456_789_012,
            dt: 0.01,
            eta: [1.0, -2.5, 3.0e-300],
            nu: [f64::MIN_POSITIVE, -0.0, 7.0],
            eta_ref: [8.0, 9.0, 10.0],
            eta_ref_dot: [11.0, 12.0, 13.0],
            eta_ref_ddot: [14.0, 15.0, 1.0 / 3.0],
        };
        let back = decode_input(&encode_input(&input));
        assert_eq!(back, input);
        assert!(back.nu[1].is_sign_negative(), "-0 stays -0");
        let tau = [1.5, -2.0, 1e-9];
        let gains = std::array::from_fn(|i| i as f64 * 0.1);
        assert_eq!(decode_reply(&encode_reply(&tau, &gains)), (tau, gains));
    }

    /// A law that answers `τ = [k, η_x, ν_z]`, to see which input it got.
    struct Echo;
    impl Controller for Echo {
        fn name(&self) -> &str {
            "echo"
        }
        fn step(&mut self, i: &ControlInput) -> Command {
            command_of([i.k as f64, i.eta[0], i.nu[2]], [0.5; 9])
        }
        fn handover(&self) -> asv_controller::Handover {
            Default::default()
        }
        fn restore(&mut self, _: &asv_controller::Handover) -> bool {
            false
        }
        fn resume(&mut self, _: &ControlInput, _: &[f64; 3]) {}
    }

    #[test]
    fn serve_says_hello_and_answers_every_frame_in_order() {
        let mut input = Vec::new();
        for k in 0..3u64 {
            input.extend(encode_input(&ControlInput {
                k,
                eta: [k as f64 * 2.0, 0.0, 0.0],
                nu: [0.0, 0.0, -(k as f64)],
                ..Default::default()
            }));
        }
        input.extend([1, 2, 3]); // a torn frame at the end is not answered
        let mut out = Vec::new();
        assert_eq!(serve(&mut Echo, &input[..], &mut out).expect("serves"), 3);
        assert_eq!(&out[..8], &HELLO_MAGIC);
        assert_eq!(&out[8..13], b"\x04echo");
        let replies: Vec<_> = out[13..]
            .chunks_exact(REPLY_BYTES)
            .map(|c| decode_reply(c.try_into().expect("a whole reply")))
            .collect();
        assert_eq!(out[13..].len(), 3 * REPLY_BYTES);
        for (k, (tau, gains)) in replies.iter().enumerate() {
            assert_eq!(*tau, [k as f64, k as f64 * 2.0, -(k as f64)]);
            assert_eq!(*gains, [0.5; 9]);
        }
    }
}
