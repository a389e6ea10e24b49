//! The hand-over state as it travels: a bounded byte block whose layout the law defines
//! (copper-rs's `Freezable` is the model). Every command carries one, so a successor of the
//! same law (a swap) or the law's own restarted instance continues where it left off, with
//! whatever state the law has: integrators, filters, a model's estimate.
//!
//! The block is tagged with the law's layout id and version; a law restores only a block of
//! its own layout and version, and ignores any other (a foreign law's, an older build's).

use crate::pid::PidState;

/// Bytes a hand-over block holds at most (it travels in every command sample).
pub const HANDOVER_CAPACITY: usize = 240;

/// A layout id from four ASCII bytes, e.g. `layout_id(b"pid ")`.
pub const fn layout_id(tag: &[u8; 4]) -> u32 {
    u32::from_le_bytes(*tag)
}

/// Why a block could not be written or read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum HandoverError {
    /// The state does not fit in [`HANDOVER_CAPACITY`] bytes.
    #[error("the hand-over state needs more than {HANDOVER_CAPACITY} bytes")]
    TooLong,
    /// The block is another layout's, or another version's.
    #[error("the hand-over block is layout {layout:#010x} v{version}, not this law's")]
    Foreign {
        /// Its layout id.
        layout: u32,
        /// Its version.
        version: u32,
    },
    /// The block ends before the state does, or has bytes after it.
    #[error("the hand-over block is {len} bytes, not this layout's")]
    Length {
        /// Its length.
        len: usize,
    },
    /// A value is not one the law accepts (a non-finite float, a flag that is not 0 or 1).
    #[error("the hand-over block holds an invalid value")]
    Invalid,
}

/// A law's hand-over state, frozen: up to [`HANDOVER_CAPACITY`] bytes, its layout id and
/// version. The empty block (`Handover::default()`) is what a law without state publishes.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Handover {
    layout: u32,
    version: u32,
    len: usize,
    bytes: [u8; HANDOVER_CAPACITY],
}

impl Default for Handover {
    fn default() -> Self {
        Self {
            layout: 0,
            version: 0,
            len: 0,
            bytes: [0; HANDOVER_CAPACITY],
        }
    }
}

impl std::fmt::Debug for Handover {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Handover")
            .field("layout", &format_args!("{:#010x}", self.layout))
            .field("version", &self.version)
            .field("bytes", &self.bytes())
            .finish()
    }
}

impl Handover {
    /// A block of `layout` and `version` holding `bytes`; `None` when they are longer than
    /// [`HANDOVER_CAPACITY`].
    pub fn from_parts(layout: u32, version: u32, bytes: &[u8]) -> Option<Self> {
        let mut h = Self {
            layout,
            version,
            ..Self::default()
        };
        h.bytes.get_mut(..bytes.len())?.copy_from_slice(bytes);
        h.len = bytes.len();
        Some(h)
    }

    /// `state`, frozen.
    pub fn freeze<T: Freezable>(state: &T) -> Result<Self, HandoverError> {
        let mut w = HandoverWriter {
            block: Self {
                layout: T::LAYOUT,
                version: T::VERSION,
                ..Self::default()
            },
        };
        state.freeze(&mut w)?;
        Ok(w.block)
    }

    /// The state this block holds, when it is `T`'s layout and version and every value is
    /// valid.
    pub fn thaw<T: Freezable>(&self) -> Result<T, HandoverError> {
        if (self.layout, self.version) != (T::LAYOUT, T::VERSION) {
            return Err(HandoverError::Foreign {
                layout: self.layout,
                version: self.version,
            });
        }
        let mut r = HandoverReader { rest: self.bytes() };
        let len = self.len;
        let state = T::thaw(&mut r).map_err(|e| match e {
            HandoverError::Length { .. } => HandoverError::Length { len },
            e => e,
        })?;
        if !r.rest.is_empty() {
            return Err(HandoverError::Length { len: self.len });
        }
        Ok(state)
    }

    /// Its layout id (0 for the empty block).
    pub fn layout(&self) -> u32 {
        self.layout
    }

    /// Its layout's version.
    pub fn version(&self) -> u32 {
        self.version
    }

    /// Its bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

/// A law's state that can cross a hand-over. `freeze` and `thaw` must agree field for field;
/// change the layout and bump `VERSION`, so that an older build's block is ignored, not
/// misread.
pub trait Freezable: Sized {
    /// The layout's id ([`layout_id`]), unique to the law.
    const LAYOUT: u32;
    /// The layout's version.
    const VERSION: u32;

    /// Writes the state.
    fn freeze(&self, w: &mut HandoverWriter) -> Result<(), HandoverError>;

    /// Reads a state that [`Freezable::freeze`] wrote; checks every value.
    fn thaw(r: &mut HandoverReader<'_>) -> Result<Self, HandoverError>;
}

/// Writes a block, little-endian.
pub struct HandoverWriter {
    block: Handover,
}

impl HandoverWriter {
    /// Appends `bytes`.
    pub fn put(&mut self, bytes: &[u8]) -> Result<(), HandoverError> {
        let b = &mut self.block;
        let end = b.len + bytes.len();
        b.bytes
            .get_mut(b.len..end)
            .ok_or(HandoverError::TooLong)?
            .copy_from_slice(bytes);
        b.len = end;
        Ok(())
    }

    /// Appends `x` (8 bytes, every bit kept).
    pub fn put_f64(&mut self, x: f64) -> Result<(), HandoverError> {
        self.put(&x.to_le_bytes())
    }

    /// Appends each of `xs`.
    pub fn put_f64s(&mut self, xs: &[f64]) -> Result<(), HandoverError> {
        xs.iter().try_for_each(|x| self.put_f64(*x))
    }

    /// Appends `x` (4 bytes).
    pub fn put_u32(&mut self, x: u32) -> Result<(), HandoverError> {
        self.put(&x.to_le_bytes())
    }
}

/// Reads a block, little-endian.
pub struct HandoverReader<'a> {
    rest: &'a [u8],
}

impl HandoverReader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], HandoverError> {
        let len = self.rest.len();
        let (head, tail) = self
            .rest
            .split_first_chunk::<N>()
            .ok_or(HandoverError::Length { len })?;
        self.rest = tail;
        Ok(*head)
    }

    /// The next `f64`; a non-finite one is [`HandoverError::Invalid`].
    pub fn f64(&mut self) -> Result<f64, HandoverError> {
        let x = f64::from_le_bytes(self.take()?);
        x.is_finite().then_some(x).ok_or(HandoverError::Invalid)
    }

    /// The next three `f64`s (one per axis x, y, ψ).
    pub fn f64x3(&mut self) -> Result<[f64; 3], HandoverError> {
        Ok([self.f64()?, self.f64()?, self.f64()?])
    }

    /// The next `u32`.
    pub fn u32(&mut self) -> Result<u32, HandoverError> {
        Ok(u32::from_le_bytes(self.take()?))
    }

    /// The next `u32` as a flag: 0 or 1.
    pub fn flag(&mut self) -> Result<bool, HandoverError> {
        match self.u32()? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(HandoverError::Invalid),
        }
    }
}

/// The paper's PID and Fuzzy-PID hand over their [`PidState`]: integral, filtered error rate,
/// previous error (3 × 3 `f64`), `has_previous` (`u32`), bias (3 `f64`): 100 bytes.
impl Freezable for PidState {
    const LAYOUT: u32 = layout_id(b"pid ");
    const VERSION: u32 = 1;

    fn freeze(&self, w: &mut HandoverWriter) -> Result<(), HandoverError> {
        w.put_f64s(&self.integral)?;
        w.put_f64s(&self.derivative)?;
        w.put_f64s(&self.previous_error)?;
        w.put_u32(u32::from(self.has_previous))?;
        w.put_f64s(&self.bias)
    }

    fn thaw(r: &mut HandoverReader<'_>) -> Result<Self, HandoverError> {
        Ok(Self {
            integral: r.f64x3()?,
            derivative: r.f64x3()?,
            previous_error: r.f64x3()?,
            has_previous: r.flag()?,
            bias: r.f64x3()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> PidState {
        PidState {
            integral: [1.5, -0.0, f64::MIN_POSITIVE],
            derivative: [0.1, 0.2, 0.3],
            previous_error: [-1e300, 2.0, 3.0],
            has_previous: true,
            bias: [4.0, 5.0, -6.0],
        }
    }

    #[test]
    fn the_pid_state_round_trips_to_the_bit() {
        let h = Handover::freeze(&state()).unwrap();
        assert_eq!(h.bytes().len(), 100);
        let back: PidState = h.thaw().unwrap();
        assert_eq!(back, state());
        assert_eq!(back.integral[1].to_bits(), (-0.0f64).to_bits());
    }

    #[test]
    fn a_foreign_or_damaged_block_is_refused() {
        let h = Handover::freeze(&state()).unwrap();
        let other = Handover::from_parts(layout_id(b"lqr "), 1, h.bytes()).unwrap();
        assert!(matches!(
            other.thaw::<PidState>(),
            Err(HandoverError::Foreign { .. })
        ));
        let newer = Handover::from_parts(h.layout(), 2, h.bytes()).unwrap();
        assert!(newer.thaw::<PidState>().is_err());
        let short = Handover::from_parts(h.layout(), 1, &h.bytes()[..99]).unwrap();
        assert_eq!(
            short.thaw::<PidState>(),
            Err(HandoverError::Length { len: 99 })
        );
        let mut long = h.bytes().to_vec();
        long.push(0);
        let long = Handover::from_parts(h.layout(), 1, &long).unwrap();
        assert_eq!(
            long.thaw::<PidState>(),
            Err(HandoverError::Length { len: 101 })
        );
        let mut nan = h.bytes().to_vec();
        nan[..8].copy_from_slice(&f64::NAN.to_le_bytes());
        let nan = Handover::from_parts(h.layout(), 1, &nan).unwrap();
        assert_eq!(nan.thaw::<PidState>(), Err(HandoverError::Invalid));
        let mut flag = h.bytes().to_vec();
        flag[72] = 2;
        let flag = Handover::from_parts(h.layout(), 1, &flag).unwrap();
        assert_eq!(flag.thaw::<PidState>(), Err(HandoverError::Invalid));
        assert!(Handover::default().thaw::<PidState>().is_err());
    }

    #[test]
    fn a_block_is_bounded() {
        assert!(Handover::from_parts(1, 1, &[0; HANDOVER_CAPACITY]).is_some());
        assert!(Handover::from_parts(1, 1, &[0; HANDOVER_CAPACITY + 1]).is_none());
        struct Big;
        impl Freezable for Big {
            const LAYOUT: u32 = layout_id(b"big ");
            const VERSION: u32 = 1;
            fn freeze(&self, w: &mut HandoverWriter) -> Result<(), HandoverError> {
                w.put_f64s(&[0.0; HANDOVER_CAPACITY / 8 + 1])
            }
            fn thaw(_: &mut HandoverReader<'_>) -> Result<Self, HandoverError> {
                Ok(Big)
            }
        }
        assert_eq!(Handover::freeze(&Big), Err(HandoverError::TooLong));
    }
}
