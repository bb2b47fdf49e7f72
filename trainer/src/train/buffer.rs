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

/// A ring buffer of transitions.
pub struct ReplayBuffer {
    capacity: usize,
    items: Vec<Transition>,
    next: usize,
}

impl ReplayBuffer {
    pub fn new(capacity: usize) -> Self {
        Self { capacity, items: Vec::with_capacity(capacity.min(4096)), next: 0 }
    }

    /// Adds `t`, replacing the oldest when full.
    pub fn push(&mut self, t: Transition) {
        if self.items.len() < self.capacity {
            self.items.push(t);
        } else {
            self.items[self.next] = t;
        }
        self.next = (self.next + 1) % self.capacity;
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

/// A batch drawn evenly from the demonstration and exploration buffers (as
/// many from exploration as it can give while it fills, the rest from the
/// demonstrations).
pub fn sample_even<'a>(
    demos: &'a ReplayBuffer,
    explore: &'a ReplayBuffer,
    batch: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<&'a Transition> {
    let from_explore = if explore.is_empty() {
        0
    } else if demos.is_empty() {
        batch
    } else {
        batch / 2
    };
    let mut out = demos.sample(batch - from_explore, rng);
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
