//! The one encoding of every sample on the network: a 16-byte header, then the sample's
//! `#[repr(C)]` bytes exactly as they lie in iceoryx2's shared memory (the layouts of
//! `docs/protocol.md`, little-endian: both hosts are).
//!
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 4 | magic `b"ASVZ"` |
//! | 4 | 4 | `u32` LE [`asv_ipc::PAYLOAD_VERSION`] |
//! | 8 | 8 | `u64` LE run tag: the 16 hex digits of the run id `asv_<16hex>_` |
//! | 16 | `size_of::<T>()` | the sample |

use asv_ipc::samples::{
    AppliedSample, CommandSample, ControlSample, ReadySample, ReferenceSample, StateSample,
    SwapReply, SwapRequest,
};
use asv_ipc::PAYLOAD_VERSION;

/// First four bytes of every message.
pub const MAGIC: [u8; 4] = *b"ASVZ";
/// Bytes before the sample.
pub const HEADER_LEN: usize = 16;

/// Why an inbound message was not forwarded. Each kind has its own counter in
/// [`crate::counts::Refused`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// Not exactly header plus one sample of the key's type.
    #[error("{got} bytes, expected {expected}")]
    Size { expected: usize, got: usize },
    /// The first four bytes are not `ASVZ`.
    #[error("bad magic")]
    Magic,
    /// Built against other sample layouts.
    #[error("payload version {got}, expected {PAYLOAD_VERSION}")]
    Version { got: u32 },
    /// Meant for another run.
    #[error("run tag {got:016x} is not this run's")]
    Run { got: u64 },
    /// A command with a non-finite tau or gain, or a hand-over block beyond its length.
    #[error("non-finite value or malformed hand-over block in a command")]
    NonFinite,
    /// A command for a tick older than the newest state forwarded minus 2.
    #[error("command for tick {k}, newest state {newest}")]
    Stale { k: u64, newest: u64 },
    /// More than the token bucket allows on one key (8 per 10 ms).
    #[error("flood on one key")]
    Flood,
    /// A ready sample that is not a controller's, or a command/ready of epoch 0.
    #[error("forged ready or epoch 0")]
    Forged,
    /// A command or ready sample of an epoch the supervisor did not grant to a remote
    /// controller over this bridge (a join).
    #[error("epoch {epoch} was not granted to a remote controller")]
    Epoch { epoch: u32 },
    /// A swap request the network may not make: starting a program or reading a file on
    /// the vessel (`--bin`, `--scenario`).
    #[error("a swap to a program or a scenario file of the vessel's host")]
    Unsafe,
}

/// A sample type that may cross the network byte for byte.
///
/// # Safety
/// Implement only for `#[repr(C)]` `Copy` types without padding whose fields are integers,
/// floats or arrays of them: every byte pattern is then a valid value, and every byte of a
/// value is initialised (so reading it as bytes is defined).
pub unsafe trait WireSample: Copy + 'static {}

// SAFETY: the layouts are pinned padding-free (explicit `_pad` fields) by asv-ipc's tests,
// and hold only u64/u32/f64/u8 (arrays of them).
unsafe impl WireSample for StateSample {}
// SAFETY: as above.
unsafe impl WireSample for ReferenceSample {}
// SAFETY: as above.
unsafe impl WireSample for CommandSample {}
// SAFETY: as above.
unsafe impl WireSample for ControlSample {}
// SAFETY: as above.
unsafe impl WireSample for ReadySample {}
// SAFETY: as above.
unsafe impl WireSample for AppliedSample {}
// SAFETY: as above.
unsafe impl WireSample for SwapRequest {}
// SAFETY: as above.
unsafe impl WireSample for SwapReply {}

/// The run tag of run id `id` (`asv_<16hex>_`, trailing `_` optional); `None` if it is not one.
pub fn run_tag(id: &str) -> Option<u64> {
    let id = asv_ipc::parse_unique_prefix("asv", id)?;
    u64::from_str_radix(&id[4..20], 16).ok()
}

/// Message length for `T`.
pub const fn wire_len<T: WireSample>() -> usize {
    HEADER_LEN + std::mem::size_of::<T>()
}

/// `sample` on the wire, in one allocation of exactly its length (the zenoh payload).
pub fn encode<T: WireSample>(run_tag: u64, sample: &T) -> Vec<u8> {
    let mut out = Vec::with_capacity(wire_len::<T>());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&PAYLOAD_VERSION.to_le_bytes());
    out.extend_from_slice(&run_tag.to_le_bytes());
    // SAFETY: `WireSample` guarantees every byte of `sample` is initialised; the slice
    // covers exactly the value and lives no longer than the borrow.
    let bytes = unsafe {
        std::slice::from_raw_parts((sample as *const T).cast::<u8>(), std::mem::size_of::<T>())
    };
    out.extend_from_slice(bytes);
    out
}

/// The sample in `bytes`, if they are one of `T` for this run and version.
pub fn decode<T: WireSample>(run_tag: u64, bytes: &[u8]) -> Result<T, Refusal> {
    let expected = wire_len::<T>();
    if bytes.len() != expected {
        return Err(Refusal::Size {
            expected,
            got: bytes.len(),
        });
    }
    if bytes[..4] != MAGIC {
        return Err(Refusal::Magic);
    }
    let version = u32::from_le_bytes(bytes[4..8].try_into().unwrap_or_default());
    if version != PAYLOAD_VERSION {
        return Err(Refusal::Version { got: version });
    }
    let got = u64::from_le_bytes(bytes[8..16].try_into().unwrap_or_default());
    if got != run_tag {
        return Err(Refusal::Run { got });
    }
    // SAFETY: the length is checked above; `WireSample` makes any bytes a valid `T`; the
    // read is unaligned because the payload need not be.
    Ok(unsafe { std::ptr::read_unaligned(bytes[HEADER_LEN..].as_ptr().cast::<T>()) })
}

/// Whether a command is well-formed: every float (tau, gains) finite, and its hand-over
/// block within its capacity with zeros after its length (the block's content is the law's
/// to check when it restores it).
pub fn command_is_finite(c: &CommandSample) -> bool {
    let h = &c.handover;
    let used = usize::try_from(h.len).unwrap_or(usize::MAX);
    c.tau.iter().chain(&c.gains).all(|x| x.is_finite())
        && h._pad == 0
        && h.bytes
            .get(used..)
            .is_some_and(|rest| rest.iter().all(|b| *b == 0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use asv_ipc::samples::{ControllerName, HandoverState};

    const TAG: u64 = 0x0123_4567_89ab_cdef;

    fn round_trip<T: WireSample + PartialEq + std::fmt::Debug>(s: T) {
        let bytes = encode(TAG, &s);
        assert_eq!(bytes.len(), wire_len::<T>());
        assert_eq!(bytes.capacity(), wire_len::<T>(), "one exact allocation");
        assert_eq!(decode::<T>(TAG, &bytes), Ok(s));
    }

    pub(crate) fn command(k: u64, epoch: u32) -> CommandSample {
        CommandSample {
            k,
            epoch,
            name: ControllerName::new("pid").unwrap_or_default(),
            tau: [1.0, -2.0, 0.5],
            gains: [0.25; 9],
            t_publish_ns: 42,
            ..Default::default()
        }
    }

    #[test]
    fn every_sample_type_round_trips() {
        round_trip(StateSample {
            k: 7,
            eta: [1.0, 2.0, -3.0],
            nu: [0.1, 0.2, 0.3],
            flags: StateSample::FLAG_FINAL,
            active_epoch: 3,
            ..Default::default()
        });
        round_trip(ReferenceSample {
            k: 9,
            eta_ref: [4.0, 5.0, 6.0],
            eta_ref_ddot: [f64::MIN_POSITIVE, 0.0, -0.0],
            ..Default::default()
        });
        round_trip(command(11, 2));
        round_trip(ControlSample::start(123_456));
        round_trip(ReadySample {
            process: ReadySample::CONTROLLER,
            epoch: 2,
            pid: 99,
            name: ControllerName::new("fuzzy-pid").unwrap_or_default(),
            t_ports_ns: 5,
            ..Default::default()
        });
    }

    #[test]
    fn header_layout_is_pinned() {
        let b = encode(TAG, &ControlSample::stop(5));
        assert_eq!(&b[..4], b"ASVZ");
        assert_eq!(b[4..8], PAYLOAD_VERSION.to_le_bytes());
        assert_eq!(b[8..16], TAG.to_le_bytes());
        assert_eq!(b[16..20], ControlSample::STOP.to_le_bytes());
    }

    #[test]
    fn crafted_bytes_are_refused_by_kind() {
        let good = encode(TAG, &command(1, 1));
        let short = &good[..good.len() - 1];
        assert!(matches!(
            decode::<CommandSample>(TAG, short),
            Err(Refusal::Size { .. })
        ));
        assert!(matches!(
            decode::<CommandSample>(TAG, &[]),
            Err(Refusal::Size { .. })
        ));
        let mut long = good.clone();
        long.push(0);
        assert!(matches!(
            decode::<CommandSample>(TAG, &long),
            Err(Refusal::Size { .. })
        ));
        let mut magic = good.clone();
        magic[0] = b'X';
        assert_eq!(decode::<CommandSample>(TAG, &magic), Err(Refusal::Magic));
        let mut version = good.clone();
        version[4] ^= 1;
        assert!(matches!(
            decode::<CommandSample>(TAG, &version),
            Err(Refusal::Version { .. })
        ));
        assert!(matches!(
            decode::<CommandSample>(TAG ^ 1, &good),
            Err(Refusal::Run { .. })
        ));
        // A state is not a command: the length tells them apart.
        let state = encode(TAG, &StateSample::default());
        assert!(matches!(
            decode::<CommandSample>(TAG, &state),
            Err(Refusal::Size { .. })
        ));
    }

    #[test]
    fn non_finite_commands_are_spotted() {
        assert!(command_is_finite(&command(1, 1)));
        for poison in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut c = command(1, 1);
            c.tau[1] = poison;
            assert!(!command_is_finite(&c));
            let mut c = command(1, 1);
            c.gains[8] = poison;
            assert!(!command_is_finite(&c));
        }
        let mut c = command(1, 1);
        c.handover.len = 3;
        c.handover.bytes[..3].copy_from_slice(&[1, 2, 3]);
        assert!(command_is_finite(&c));
        c.handover.bytes[3] = 9;
        assert!(!command_is_finite(&c), "a byte after the block's length");
        c.handover.bytes[3] = 0;
        c.handover.len = HandoverState::CAPACITY as u32 + 1;
        assert!(!command_is_finite(&c), "a length beyond the block");
    }

    #[test]
    fn run_tags_come_from_run_ids_only() {
        assert_eq!(run_tag("asv_0123456789abcdef_"), Some(TAG));
        assert_eq!(run_tag("asv_0123456789abcdef"), Some(TAG));
        assert_eq!(run_tag("asv_0123456789ABCDEF_"), None);
        assert_eq!(run_tag("asv_0123_"), None);
        assert_eq!(run_tag("../etc"), None);
    }
}
