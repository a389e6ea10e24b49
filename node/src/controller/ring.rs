//! References received so far, by tick: the reference runs ahead in batches, so the
//! controller looks at its port only when the ring lacks `ref_k`.

use asv_ipc::samples::ReferenceSample;

/// Ticks the ring holds (the reference runs at most [`crate::REFERENCE_LOOKAHEAD`] ahead).
pub const RING: usize = 4096;

/// A ring of references indexed by `k mod RING`.
pub struct RefRing {
    slots: Vec<ReferenceSample>,
}

impl Default for RefRing {
    fn default() -> Self {
        Self {
            slots: vec![
                ReferenceSample {
                    k: u64::MAX,
                    ..Default::default()
                };
                RING
            ],
        }
    }
}

impl RefRing {
    /// Keeps `r`, replacing whatever held its slot.
    pub fn insert(&mut self, r: ReferenceSample) {
        let i = (r.k % RING as u64) as usize;
        self.slots[i] = r;
    }

    /// `ref_k`, if held.
    pub fn get(&self, k: u64) -> Option<&ReferenceSample> {
        let r = &self.slots[(k % RING as u64) as usize];
        (r.k == k).then_some(r)
    }

    /// How many references it holds, and the lowest and highest tick (for messages).
    pub fn span(&self) -> (usize, Option<u64>, Option<u64>) {
        let ks = || self.slots.iter().map(|r| r.k).filter(|k| *k != u64::MAX);
        (ks().count(), ks().min(), ks().max())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_newest_reference_per_slot() {
        let mut ring = RefRing::default();
        assert!(ring.get(0).is_none());
        for k in [3, 3 + RING as u64] {
            ring.insert(ReferenceSample {
                k,
                ..Default::default()
            });
        }
        assert!(
            ring.get(3).is_none(),
            "overwritten by the tick a ring later"
        );
        assert_eq!(
            ring.get(3 + RING as u64).map(|r| r.k),
            Some(3 + RING as u64)
        );
        assert_eq!(
            ring.span(),
            (1, Some(3 + RING as u64), Some(3 + RING as u64))
        );
    }
}
