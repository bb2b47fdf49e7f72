//! Feature sets: the truth values of a task's atomic propositions in one
//! state, as a bitmask (bit `i` is the task's proposition `i`). An abstract
//! state of the paper is a feature set.

use serde::{Deserialize, Serialize};

/// The set of propositions that hold; at most 64 per task.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct FeatureSet(pub u64);

impl FeatureSet {
    pub const EMPTY: Self = Self(0);

    /// Whether proposition `i` holds.
    pub fn get(self, i: usize) -> bool {
        self.0 >> i & 1 == 1
    }

    /// With proposition `i` set to `value`.
    #[must_use]
    pub fn with(self, i: usize, value: bool) -> Self {
        if value {
            Self(self.0 | 1 << i)
        } else {
            Self(self.0 & !(1 << i))
        }
    }

    /// From booleans in proposition order.
    pub fn from_bools(bools: impl IntoIterator<Item = bool>) -> Self {
        bools.into_iter().enumerate().fold(Self::EMPTY, |f, (i, b)| f.with(i, b))
    }

    /// The names of the propositions that hold.
    pub fn names<'a>(self, propositions: &[&'a str]) -> Vec<&'a str> {
        propositions.iter().enumerate().filter(|(i, _)| self.get(*i)).map(|(_, n)| *n).collect()
    }

    /// Compact display, e.g. `{red_in_plate1, green_on_table}`.
    pub fn describe(self, propositions: &[&str]) -> String {
        format!("{{{}}}", self.names(propositions).join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_get_and_names() {
        let f = FeatureSet::from_bools([true, false, true]);
        assert_eq!(f, FeatureSet(0b101));
        assert!(f.get(0) && !f.get(1) && f.get(2));
        assert_eq!(f.with(2, false), FeatureSet(1));
        assert_eq!(f.names(&["a", "b", "c"]), vec!["a", "c"]);
        assert_eq!(f.describe(&["a", "b", "c"]), "{a, c}");
    }
}
