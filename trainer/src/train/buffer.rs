//! Replay buffers: fixed capacity, oldest out first, uniform sampling.

use dqrm_shared::env::{Action, Observation, Step};
use dqrm_shared::rm::RmState;
use dqrm_shared::world::BlockColour;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// One experience tuple `((s, u), a, r, (s', u'))`, with frames as RGB
/// bytes at the network's resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    pub rgb: Vec<u8>,
    pub held: Option<BlockColour>,
    pub rm_state: RmState,
    pub action: Action,
    pub reward: f32,
    pub next_rgb: Vec<u8>,
    pub next_held: Option<BlockColour>,
    pub next_rm_state: RmState,
    /// The next state ends the episode for good (goal, or a block lost):
    /// its value is 0.
    pub terminal: bool,
}

impl Transition {
    /// The transition of `step`, taken with `action` from `obs` in RM state
    /// `u` into RM state `next`.
    pub fn of_step(obs: Observation, u: RmState, action: Action, reward: f32, step: Step, next: RmState) -> Self {
        Self {
            rgb: obs.frame.rgb,
            held: obs.held,
            rm_state: u,
            action,
            reward,
            next_rgb: step.observation.frame.rgb,
            next_held: step.observation.held,
            next_rm_state: next,
            terminal: step.info.goal || step.info.block_lost,
        }
    }
}

/// A ring buffer of transitions: push `k` (counting from 0) lands in slot
/// `k mod capacity`.
pub struct ReplayBuffer {
    capacity: usize,
    items: Vec<Transition>,
    /// Transitions pushed so far.
    pushed: u64,
}

impl ReplayBuffer {
    pub fn new(capacity: usize) -> Self {
        Self { capacity, items: Vec::with_capacity(capacity.min(4096)), pushed: 0 }
    }

    /// The buffer after `pushed` pushes whose last ones were `recent` (at
    /// least the last `min(pushed, capacity)` of them, oldest first): the
    /// same slots as the buffer that saw every push.
    pub fn from_recent(capacity: usize, pushed: u64, recent: Vec<Transition>) -> Self {
        let kept = (pushed as usize).min(capacity);
        assert!(recent.len() >= kept, "{} recent transitions cannot refill {kept} slots", recent.len());
        let mut buffer = Self::new(capacity);
        let skip = recent.len() - kept;
        let first = pushed - kept as u64;
        let mut slots: Vec<(usize, Transition)> =
            recent.into_iter().skip(skip).enumerate().map(|(i, t)| ((first as usize + i) % capacity, t)).collect();
        slots.sort_by_key(|(slot, _)| *slot);
        buffer.items = slots.into_iter().map(|(_, t)| t).collect();
        buffer.pushed = pushed;
        buffer
    }

    /// Adds `t`, replacing the oldest when full.
    pub fn push(&mut self, t: Transition) {
        if self.items.len() < self.capacity {
            self.items.push(t);
        } else {
            self.items[(self.pushed % self.capacity as u64) as usize] = t;
        }
        self.pushed += 1;
    }

    /// Transitions pushed so far (not only those still held).
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// `n` transitions drawn uniformly with replacement.
    pub fn sample<'a>(&'a self, n: usize, rng: &mut ChaCha8Rng) -> Vec<&'a Transition> {
        if self.items.is_empty() {
            return vec![];
        }
        (0..n).map(|_| &self.items[rng.random_range(0..self.items.len())]).collect()
    }
}

/// How many of a batch of `batch` [`sample_even`] draws from the
/// demonstrations (they come first): half, or all of it from the one
/// buffer that is not empty.
pub fn demo_share(demos: &ReplayBuffer, explore: &ReplayBuffer, batch: usize) -> usize {
    if explore.is_empty() {
        batch
    } else if demos.is_empty() {
        0
    } else {
        batch - batch / 2
    }
}

/// A batch drawn evenly from the demonstration and exploration buffers,
/// the [`demo_share`] from the demonstrations first.
pub fn sample_even<'a>(
    demos: &'a ReplayBuffer,
    explore: &'a ReplayBuffer,
    batch: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<&'a Transition> {
    let mut out = demos.sample(demo_share(demos, explore, batch), rng);
    let from_explore = batch - out.len();
    out.extend(explore.sample(from_explore, rng));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn t(tag: u8) -> Transition {
        Transition {
            rgb: vec![tag],
            held: None,
            rm_state: RmState::Unseen,
            action: Action::pick(0, 0),
            reward: 0.0,
            next_rgb: vec![tag],
            next_held: None,
            next_rm_state: RmState::Unseen,
            terminal: false,
        }
    }

    #[test]
    fn ring_keeps_the_newest() {
        let mut b = ReplayBuffer::new(3);
        for i in 0..5 {
            b.push(t(i));
        }
        let mut tags: Vec<u8> = b.items.iter().map(|x| x.rgb[0]).collect();
        tags.sort();
        assert_eq!(tags, [2, 3, 4]);
    }

    #[test]
    fn a_buffer_rebuilt_from_its_recent_pushes_equals_the_one_that_saw_them_all() {
        for (capacity, pushes) in [(3, 2), (3, 3), (3, 7), (4, 9)] {
            let mut full = ReplayBuffer::new(capacity);
            (0..pushes).for_each(|i| full.push(t(i)));
            // One more recent push than needed, as a replay of whole
            // episodes gives.
            let recent: Vec<Transition> = (pushes.saturating_sub(capacity as u8 + 1)..pushes).map(t).collect();
            let rebuilt = ReplayBuffer::from_recent(capacity, u64::from(pushes), recent);
            assert_eq!(rebuilt.items, full.items, "capacity {capacity}, {pushes} pushes");
            assert_eq!(rebuilt.pushed(), full.pushed());
        }
    }

    #[test]
    fn batches_sample_evenly_from_both_buffers() {
        let mut demos = ReplayBuffer::new(10);
        let mut explore = ReplayBuffer::new(10);
        for i in 0..10 {
            demos.push(t(i));
            explore.push(t(100 + i));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut from_demos = 0;
        for _ in 0..100 {
            let batch = sample_even(&demos, &explore, 64, &mut rng);
            assert_eq!(batch.len(), 64);
            let d = batch.iter().filter(|x| x.rgb[0] < 100).count();
            assert_eq!(d, 32, "exactly half from each buffer");
            from_demos += d;
        }
        assert_eq!(from_demos, 3200);
        // Uniform within a buffer: every demonstration is drawn, none far too often.
        let mut counts = [0usize; 10];
        for _ in 0..1000 {
            for x in demos.sample(10, &mut rng) {
                counts[x.rgb[0] as usize] += 1;
            }
        }
        assert!(counts.iter().all(|&c| (800..1200).contains(&c)), "{counts:?}");
        // An empty exploration buffer gives a batch of demonstrations only.
        let empty = ReplayBuffer::new(10);
        assert_eq!(sample_even(&demos, &empty, 64, &mut rng).len(), 64);
    }
}
