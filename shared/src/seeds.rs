//! Train and test seeds, kept apart: every seed below [`TEST_SEED_START`] is
//! for demonstrations and training, every seed from it on for evaluation.
//! Seeds stay below 2^53 so that JavaScript reads them exactly.

/// The first test seed.
pub const TEST_SEED_START: u64 = 1_000_000_000;
/// Seeds must be below this (JavaScript's exact integers).
pub const MAX_SEED: u64 = (1 << 53) - 1;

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
