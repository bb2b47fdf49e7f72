//! `reeval/test-<first>-<last>.jsonl`: a run's checkpoints evaluated again,
//! greedily, on a range of held-out test seeds (`trainer reeval`). One
//! evaluation [`MetricRecord`] per checkpoint, at the checkpoint's batch
//! step and episode, appended a line at a time like `metrics.jsonl`, so an
//! interrupted re-evaluation goes on where it stopped.
//!
//! In-run evaluations use the first few test seeds, the same ones every
//! time; a re-evaluation on many other seeds says how good each policy is
//! with a much narrower error than 20 episodes give.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use anyhow::Result;
use dqrm_shared::metrics::MetricRecord;

use super::metrics::{append_record, read_records};
use super::RunDir;

pub use dqrm_shared::run_files::REEVAL_DIR;

/// An inclusive range of test seed indices, written `1000-1199`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TestSeeds {
    pub first: u64,
    pub last: u64,
}

impl TestSeeds {
    pub fn count(self) -> u64 {
        self.last - self.first + 1
    }

    pub fn range(self) -> std::ops::Range<u64> {
        self.first..self.last + 1
    }
}

impl fmt::Display for TestSeeds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}-{}", self.first, self.last)
    }
}

impl FromStr for TestSeeds {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("{s:?} is not a range of test seeds: write FIRST-LAST, e.g. 1000-1199");
        let (a, b) = s.split_once('-').ok_or_else(bad)?;
        let (first, last): (u64, u64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
        if last < first {
            return Err(format!("{s:?}: the last test seed comes before the first"));
        }
        if last - first >= 100_000 {
            return Err(format!("{s:?}: at most 100,000 test seeds"));
        }
        Ok(Self { first, last })
    }
}

impl RunDir {
    /// Where the re-evaluation on `seeds` is kept.
    pub fn reeval_path(&self, seeds: TestSeeds) -> PathBuf {
        self.root.join(REEVAL_DIR).join(format!("test-{seeds}.jsonl"))
    }

    /// The re-evaluation on `seeds` so far, by checkpoint (none if it never
    /// ran).
    pub fn read_reeval(&self, seeds: TestSeeds) -> Result<Vec<MetricRecord>> {
        let mut records = read_records(&self.reeval_path(seeds))?;
        records.sort_by_key(|r| r.at.batch_step);
        Ok(records)
    }

    /// Appends one checkpoint's re-evaluation on `seeds`.
    pub fn append_reeval(&self, seeds: TestSeeds, record: &MetricRecord) -> Result<()> {
        std::fs::create_dir_all(self.root.join(REEVAL_DIR))?;
        append_record(&self.reeval_path(seeds), record)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_seed_ranges_parse_print_and_refuse_nonsense() {
        let seeds: TestSeeds = "1000-1199".parse().expect("a range");
        assert_eq!((seeds.first, seeds.last, seeds.count()), (1000, 1199, 200));
        assert_eq!(seeds.to_string(), "1000-1199");
        assert_eq!(seeds.range(), 1000..1200);
        assert_eq!("7-7".parse::<TestSeeds>().map(TestSeeds::count), Ok(1));
        for bad in ["", "1000", "a-b", "5-3", "-3", "0-100000"] {
            assert!(bad.parse::<TestSeeds>().is_err(), "{bad:?} parsed");
        }
    }
}
