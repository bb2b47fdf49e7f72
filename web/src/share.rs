//! A state shared by URL: the task, seed, resolution, place primitive (when
//! not the paper's cup) and the actions taken, in the page's fragment
//! (`#task=stack&seed=3&res=64x32&a=p12.20,l30.6`; `&place=block` before
//! `a` when the scene places by the block).
//! Opening the link replays the actions in the browser's own world.

use dqrm_shared::action::{Action, Primitive};
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::PlaceAnchor;
use dqrm_shared::task::TaskKind;

/// What a link holds.
#[derive(Clone, Debug, PartialEq)]
pub struct SharedState {
    pub task: TaskKind,
    pub seed: u64,
    pub resolution: Resolution,
    pub place: PlaceAnchor,
    pub actions: Vec<Action>,
}

/// Why a link does not parse.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ShareError {
    #[error("the link has no {0}")]
    Missing(&'static str),
    #[error("the link's {field} {value:?} is not valid: {why}")]
    Invalid { field: &'static str, value: String, why: String },
}

impl SharedState {
    /// The fragment, without `#`.
    pub fn to_fragment(&self) -> String {
        let actions: Vec<String> = self
            .actions
            .iter()
            .map(|a| format!("{}{}.{}", if a.primitive == Primitive::Pick { 'p' } else { 'l' }, a.u, a.v))
            .collect();
        let place = if self.place.is_cup() { String::new() } else { format!("&place={}", self.place) };
        format!("task={}&seed={}&res={}{place}&a={}", self.task.name(), self.seed, self.resolution, actions.join(","))
    }

    /// Parses a fragment (with or without `#`).
    pub fn from_fragment(fragment: &str) -> Result<Self, ShareError> {
        let fragment = fragment.trim_start_matches('#');
        let get = |key: &'static str| {
            fragment.split('&').find_map(|kv| kv.strip_prefix(key)?.strip_prefix('=')).ok_or(ShareError::Missing(key))
        };
        let invalid = |field: &'static str, value: &str, why: String| ShareError::Invalid {
            field,
            value: value.to_string(),
            why,
        };
        let task_s = get("task")?;
        let task = TaskKind::ALL
            .into_iter()
            .find(|t| t.name() == task_s)
            .ok_or_else(|| invalid("task", task_s, "use stack or kitting".into()))?;
        let seed_s = get("seed")?;
        let seed = seed_s.parse().map_err(|e: std::num::ParseIntError| invalid("seed", seed_s, e.to_string()))?;
        let res_s = get("res")?;
        let resolution =
            res_s.parse().map_err(|e: dqrm_shared::camera::ResolutionError| invalid("res", res_s, e.to_string()))?;
        let place = match get("place") {
            Ok(s) => s.parse().map_err(|why| invalid("place", s, why))?,
            Err(_) => PlaceAnchor::Cup,
        };
        let actions_s = get("a").unwrap_or("");
        let actions = actions_s
            .split(',')
            .filter(|s| !s.is_empty())
            .map(|s| parse_action(s).ok_or_else(|| invalid("action", s, "expected p<u>.<v> or l<u>.<v>".into())))
            .collect::<Result<_, _>>()?;
        Ok(Self { task, seed, resolution, place, actions })
    }
}

fn parse_action(s: &str) -> Option<Action> {
    let primitive = match s.as_bytes().first()? {
        b'p' => Primitive::Pick,
        b'l' => Primitive::Place,
        _ => return None,
    };
    let (u, v) = s[1..].split_once('.')?;
    Some(Action { primitive, u: u.parse().ok()?, v: v.parse().ok()? })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_link_round_trips() {
        let state = SharedState {
            task: TaskKind::Kitting,
            seed: 42,
            resolution: Resolution::SMALL,
            place: PlaceAnchor::Cup,
            actions: vec![Action::pick(12, 20), Action::place(30, 6)],
        };
        let f = state.to_fragment();
        assert_eq!(f, "task=kitting&seed=42&res=64x32&a=p12.20,l30.6");
        assert_eq!(SharedState::from_fragment(&format!("#{f}")), Ok(state.clone()));
        let block = SharedState { place: PlaceAnchor::Block, ..state };
        let f = block.to_fragment();
        assert_eq!(f, "task=kitting&seed=42&res=64x32&place=block&a=p12.20,l30.6");
        assert_eq!(SharedState::from_fragment(&f), Ok(block));
    }

    #[test]
    fn bad_links_say_what_is_wrong() {
        assert_eq!(SharedState::from_fragment("seed=1&res=64x32"), Err(ShareError::Missing("task")));
        let e = SharedState::from_fragment("task=stack&seed=x&res=64x32").expect_err("bad seed");
        assert!(matches!(e, ShareError::Invalid { field: "seed", .. }));
        let e = SharedState::from_fragment("task=stack&seed=1&res=64x32&a=q1.2").expect_err("bad action");
        assert!(e.to_string().contains("p<u>.<v>"), "{e}");
        let e = SharedState::from_fragment("task=stack&seed=1&res=63x32").expect_err("bad resolution");
        assert!(matches!(e, ShareError::Invalid { field: "res", .. }));
        let e = SharedState::from_fragment("task=stack&seed=1&res=64x32&place=gripper").expect_err("bad place");
        assert!(e.to_string().contains("known: cup"), "{e}");
        let empty = SharedState::from_fragment("task=stack&seed=1&res=64x32&a=").expect("no actions");
        assert!(empty.actions.is_empty());
    }
}
