//! Train and test seeds, kept apart: every seed below [`TEST_SEED_START`] is
//! for demonstrations and training, every seed from it on for evaluation.
//! Seeds stay below 2^53 so that JavaScript reads them exactly.

/// The first test seed.
pub const TEST_SEED_START: u64 = 1_000_000_000;
/// Seeds must be below this (JavaScript's exact integers).
pub const MAX_SEED: u64 = (1 << 53) - 1;

/// Exploration episodes of a training run use training seeds from here on
/// (oracle demonstrations start at 0), so the two never share a scene.
pub const EXPLORE_SEED_START: u64 = 500_000;

/// The abstract-state classifier's episodes (`trainer classify`) use
/// training seeds from here on, apart from demonstrations and exploration.
pub const CLASSIFY_SEED_START: u64 = 200_000;

/// The `i`-th training seed.
pub fn train_seed(i: u64) -> u64 {
    assert!(i < TEST_SEED_START, "training seed index {i} would overlap the test seeds");
    i
}

/// The `i`-th test seed.
pub fn test_seed(i: u64) -> u64 {
    TEST_SEED_START + i
}

pub fn is_test_seed(seed: u64) -> bool {
    seed >= TEST_SEED_START
}

/// The `i`-th exploration episode's seed.
pub fn explore_seed(i: u64) -> u64 {
    train_seed(EXPLORE_SEED_START + i)
}

/// The `i`-th classifier episode's seed.
pub fn classify_seed(i: u64) -> u64 {
    train_seed(CLASSIFY_SEED_START + i)
}

/// A training seed for a fresh scene in the lab, from a uniform draw
/// `unit` in `[0, 1)` (the browser's `Math.random()`): one of the first
/// million, which the oracle's demonstrations and exploration also use.
pub fn live_seed(unit: f64) -> u64 {
    const LIVE_SEEDS: f64 = 1_000_000.0;
    train_seed((unit.clamp(0.0, 1.0) * LIVE_SEEDS) as u64 % LIVE_SEEDS as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges_never_overlap_the_test_seeds() {
        assert_eq!(explore_seed(0), EXPLORE_SEED_START);
        assert!(!is_test_seed(live_seed(0.999_999_9)) && !is_test_seed(live_seed(1.0)));
        assert_eq!(live_seed(0.0), 0);
        assert!(is_test_seed(test_seed(0)) && !is_test_seed(TEST_SEED_START - 1));
    }
}
