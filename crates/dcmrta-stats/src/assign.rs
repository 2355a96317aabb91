//! The assignment of A/B experiment units to arms: a hash of the experiment name and the
//! unit id, so every replica routes a unit to the same arm without sharing memory.

/// The assignment hash: 64-bit FNV-1a over the UTF-8 bytes of `experiment`, one 0 byte and
/// `unit`, followed by the SplitMix64 finalizer (FNV-1a alone mixes its low bits poorly for
/// ids that differ in their last digit, and the arm is taken from the low end of the range).
/// Written down so that any client can predict its arm; never change it while experiments run.
pub fn unit_hash(experiment: &str, unit: &str) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let mut h = OFFSET;
    for b in experiment.bytes().chain([0]).chain(unit.bytes()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(PRIME);
    }
    h ^= h >> 30;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94d0_49bb_1331_11eb);
    h ^ (h >> 31)
}

/// The arm of `hash` among arms of `weights` (in arm order): the first whose cumulative weight
/// exceeds `hash mod total weight` (0 when every weight is 0). Takes the weights as an iterator
/// so a caller need not collect them for every decision.
pub fn arm_index<W>(weights: W, hash: u64) -> usize
where
    W: IntoIterator<Item = u32>,
    W::IntoIter: Clone,
{
    let weights = weights.into_iter();
    let total: u64 = weights.clone().map(u64::from).sum();
    if total == 0 {
        return 0;
    }
    let mut r = hash % total;
    let mut last = 0;
    for (i, w) in weights.enumerate() {
        let w = u64::from(w);
        if r < w {
            return i;
        }
        r -= w;
        last = i;
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hash is part of the API (clients may predict their arm): pinned values.
    #[test]
    fn unit_hash_is_pinned() {
        assert_eq!(unit_hash("exp", "1"), unit_hash("exp", "1"));
        assert_ne!(unit_hash("exp", "1"), unit_hash("exp", "2"));
        // The separator keeps ("ab", "c") and ("a", "bc") apart.
        assert_ne!(unit_hash("ab", "c"), unit_hash("a", "bc"));
        let pinned: Vec<usize> =
            (0..16).map(|r| arm_index([1, 1], unit_hash("rbts-vs-mpdm", &r.to_string()))).collect();
        assert_eq!(pinned, PINNED_ARMS);
        assert_eq!(unit_hash("rbts-vs-mpdm", "1"), 5_284_456_229_880_735_556);
    }

    /// Computed independently (a Python transcription of the documented hash).
    const PINNED_ARMS: [usize; 16] = [0, 0, 0, 0, 0, 1, 1, 1, 1, 0, 1, 0, 0, 1, 1, 0];

    #[test]
    fn arms_are_drawn_in_proportion_to_their_weights() {
        let mut counts = [0usize; 2];
        for r in 0..40_000 {
            counts[arm_index([1, 3], unit_hash("w", &r.to_string()))] += 1;
        }
        // 10 000 expected in arm 0; the binomial sd is about 87.
        assert!((9_600..=10_400).contains(&counts[0]), "{counts:?}");
        assert_eq!(arm_index([5], u64::MAX), 0);
    }

    #[test]
    fn weights_share_the_hash_range() {
        assert_eq!(arm_index([0, 0], 7), 0);
        assert_eq!(arm_index([1, 3], 0), 0);
        assert_eq!((1..4).map(|h| arm_index([1, 3], h)).collect::<Vec<_>>(), [1, 1, 1]);
        assert_eq!(arm_index([2, 0, 1], 2), 2);
    }
}
