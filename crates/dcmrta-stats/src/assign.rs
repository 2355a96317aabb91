//! The assignment of A/B experiment units to arms: a hash of the experiment name and the
//! unit id, or the switchback window of the fleet's clock, so every replica routes a unit to
//! the same arm without sharing memory. [`route`] is the rule the service applies to every
//! request and `dcmrta_sim::experiment` to every simulated decision.

use dcmrta_api::{Experiment, Unit};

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

/// Longest switchback window, in seconds (a week).
pub const MAX_WINDOW_S: f64 = 604_800.0;

/// Where one decision of an experiment goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Route {
    /// Index of the arm, in the experiment's order.
    pub arm: usize,
    /// The switchback window of the decision.
    pub window: Option<i64>,
    /// Whether the analysis counts it (not in a switchback window's burn-in).
    pub analysed: bool,
}

/// The arm of experiment `e` for one decision: by the switchback window of `time_s` (the
/// fleet's clock) for `fleet`, or by [`unit_hash`] of the fleet id, the free robot's id (in
/// decimal) or the decision's id.
pub fn route(e: &Experiment, fleet: &str, robot: u32, decision: &str, time_s: f64) -> Route {
    let hashed = |unit: &str| Route {
        arm: arm_index(e.arms.iter().map(|a| a.weight), unit_hash(&e.name, unit)),
        window: None,
        analysed: true,
    };
    match e.unit {
        Unit::Switchback => {
            // A stored switchback always has its window (checked at creation).
            let length = e.window_s.unwrap_or(MAX_WINDOW_S);
            let (window, analysed) = window_of(time_s, length, e.burn_in_s.unwrap_or(0.0));
            let weights: Vec<u32> = e.arms.iter().map(|a| a.weight).collect();
            Route {
                arm: switchback_arm(&e.name, fleet, window, &weights),
                window: Some(window),
                analysed,
            }
        }
        Unit::Fleet => hashed(fleet),
        Unit::Robot => hashed(&robot.to_string()),
        Unit::Request => hashed(decision),
    }
}

/// Largest total weight of a switchback experiment's arms: one block of windows holds every
/// arm `weight` times.
pub const MAX_SWITCHBACK_BLOCK: u32 = 64;

/// The window of `time_s` on a clock cut into windows of `window_s` seconds, and whether the
/// time lies past the window's first `burn_in_s` seconds (is analysed). `time_s` and `window_s`
/// are finite, `time_s ≥ 0`, `window_s > 0` (the service checks them).
pub fn window_of(time_s: f64, window_s: f64, burn_in_s: f64) -> (i64, bool) {
    let w = (time_s / window_s).floor();
    // Checked finite and non-negative by the caller; saturates for absurdly large clocks.
    let index = w as i64;
    (index, time_s - w * window_s >= burn_in_s)
}

/// The arm a switchback experiment gives window `window` of `fleet`: windows come in blocks of
/// `W` (the sum of the weights, at most [`MAX_SWITCHBACK_BLOCK`]), and each block runs every
/// arm `weight` times in an order shuffled by Fisher–Yates with a SplitMix64 stream seeded by
/// [`unit_hash`]`(experiment, "{fleet}/{block}")`. So the arms are balanced within every block
/// (no long run of one arm by chance), the order is random, and any replica computes the same
/// arm from the request alone.
pub fn switchback_arm(experiment: &str, fleet: &str, window: i64, weights: &[u32]) -> usize {
    let total: u32 = weights.iter().sum();
    if total == 0 || total > MAX_SWITCHBACK_BLOCK {
        return 0;
    }
    let block = window.div_euclid(i64::from(total));
    let position = window.rem_euclid(i64::from(total)) as usize;
    let mut order: Vec<usize> = weights
        .iter()
        .enumerate()
        .flat_map(|(arm, &w)| std::iter::repeat_n(arm, w as usize))
        .collect();
    let mut state = unit_hash(experiment, &format!("{fleet}/{block}"));
    for i in (1..order.len()).rev() {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        order.swap(i, (z % (i as u64 + 1)) as usize);
    }
    order[position]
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
    fn switchback_blocks_are_balanced_shuffled_and_pinned() {
        let weights = [1, 1];
        let arms: Vec<usize> =
            (0..16).map(|w| switchback_arm("sb", "fleet-1", w, &weights)).collect();
        for block in arms.chunks(2) {
            assert_ne!(block[0], block[1], "each block runs both arms once: {arms:?}");
        }
        // Not always the same order: some blocks start with arm 1, some with arm 0.
        assert!(arms.chunks(2).any(|b| b[0] == 0) && arms.chunks(2).any(|b| b[0] == 1));
        assert_eq!(arms, PINNED_SWITCHBACK);
        // Weights: a block of 4 windows runs arm 1 three times.
        for block in 0..50 {
            let n1 = (0..4).filter(|p| switchback_arm("w", "f", block * 4 + p, &[1, 3]) == 1);
            assert_eq!(n1.count(), 3);
        }
        // Another fleet gets its own order; out-of-range weights fall back to the control.
        let other: Vec<usize> =
            (0..16).map(|w| switchback_arm("sb", "fleet-2", w, &weights)).collect();
        assert_ne!(arms, other);
        assert_eq!(switchback_arm("sb", "f", 3, &[40, 40]), 0);
        assert_eq!(window_of(1799.9, 600.0, 120.0), (2, true));
        assert_eq!(window_of(1200.0, 600.0, 120.0), (2, false));
        assert_eq!(window_of(1319.99, 600.0, 120.0), (2, false));
        assert_eq!(window_of(1320.0, 600.0, 120.0), (2, true));
    }

    /// The first 16 windows of fleet `fleet-1` in experiment `sb` (arms of weight 1 and 1),
    /// computed independently (a Python transcription of the documented rule).
    const PINNED_SWITCHBACK: [usize; 16] = [1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1];

    #[test]
    fn weights_share_the_hash_range() {
        assert_eq!(arm_index([0, 0], 7), 0);
        assert_eq!(arm_index([1, 3], 0), 0);
        assert_eq!((1..4).map(|h| arm_index([1, 3], h)).collect::<Vec<_>>(), [1, 1, 1]);
        assert_eq!(arm_index([2, 0, 1], 2), 2);
    }
}
