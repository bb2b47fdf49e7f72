//! Which parts of the page are out of date. Handlers and server answers
//! change the [`crate::app::App`] and mark what they changed; the next
//! animation frame redraws exactly those parts and clears the marks.

use std::ops::{BitOr, BitOrAssign};

/// A set of page parts to redraw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Dirty(u8);

impl Dirty {
    pub const NONE: Self = Self(0);
    /// The timeline, the mode or the policy: every readout of the state,
    /// the camera image, the heatmaps and the RM view (and the current
    /// state's heatmaps are asked for).
    pub const STATE: Self = Self(1);
    /// The heatmaps came in, or could not be computed: the heatmaps and
    /// the greedy action on the camera image.
    pub const HEAT: Self = Self(1 << 1);
    /// The person's demonstrations: their list and the RM view.
    pub const DEMOS: Self = Self(1 << 2);
    /// What the server lists: runs, checkpoints, episode files, episodes,
    /// the connection line and the upload's status.
    pub const LISTS: Self = Self(1 << 3);
    /// The training curves.
    pub const CHARTS: Self = Self(1 << 4);
    /// The Q value under the mouse.
    pub const READOUT: Self = Self(1 << 5);
    pub const ALL: Self = Self((1 << 6) - 1);

    /// Whether any part of `other` is in the set.
    pub fn has(self, other: Self) -> bool {
        self.0 & other.0 != 0
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

impl BitOr for Dirty {
    type Output = Self;

    fn bitor(self, other: Self) -> Self {
        Self(self.0 | other.0)
    }
}

impl BitOrAssign for Dirty {
    fn bitor_assign(&mut self, other: Self) {
        self.0 |= other.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marks_accumulate_and_all_holds_every_part() {
        let mut d = Dirty::NONE;
        assert!(d.is_empty() && !d.has(Dirty::STATE));
        d |= Dirty::HEAT;
        d |= Dirty::CHARTS;
        assert!(d.has(Dirty::HEAT) && d.has(Dirty::CHARTS) && !d.has(Dirty::STATE));
        assert!(d.has(Dirty::STATE | Dirty::HEAT), "any part of the other set");
        for part in [Dirty::STATE, Dirty::HEAT, Dirty::DEMOS, Dirty::LISTS, Dirty::CHARTS, Dirty::READOUT] {
            assert!(Dirty::ALL.has(part));
        }
    }
}
