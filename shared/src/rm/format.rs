//! The reward machine's files and views, owned here: versioned JSON (read
//! and written), Graphviz DOT, and the text format of the reference
//! `reward_machines` code (Toro Icarte et al.).

use std::collections::BTreeSet;
use std::fmt::Write;

use serde::{Deserialize, Serialize};

use super::{PlanningGraph, RewardMachine, RmState};
use crate::features::FeatureSet;
use crate::task::TaskKind;

/// The `format` field of every RM file.
pub const RM_FORMAT: &str = "dqrm-reward-machine";
/// The current version; readers accept every version up to it.
pub const RM_VERSION: u32 = 1;

/// One state as written to the file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateRecord {
    pub id: u32,
    pub features: FeatureSet,
    /// The propositions that hold, for people reading the file.
    pub names: Vec<String>,
    /// `null` when no goal is reachable.
    pub dist: Option<u32>,
    pub potential: f32,
    pub goal: bool,
    pub initial: bool,
}

/// The RM file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RmFile {
    pub format: String,
    pub version: u32,
    pub task: TaskKind,
    pub gamma: f32,
    pub propositions: Vec<String>,
    pub demonstrations: usize,
    /// `c`, with `1 + γc = γ`.
    pub goal_constant: f32,
    /// `Pot` of abstract states that no demonstration visited.
    pub unseen_potential: f32,
    pub states: Vec<StateRecord>,
    /// `[from, to]` state ids.
    pub edges: Vec<[u32; 2]>,
}

/// Errors reading an RM file.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RmFileError {
    #[error("not a valid reward machine file: {0}")]
    Parse(String),
    #[error("format {0:?} is not {RM_FORMAT:?}")]
    Format(String),
    #[error("version {0} is newer than this build reads ({RM_VERSION}); update DQRM Lab")]
    Version(u32),
    #[error("propositions differ from today's {0} task: the file was written by an incompatible build")]
    Propositions(TaskKind),
    #[error("inconsistent reward machine: {0}")]
    Inconsistent(String),
}

impl RewardMachine {
    /// The file form.
    pub fn to_file(&self) -> RmFile {
        let props = self.task.spec().propositions;
        let states = self
            .states
            .iter()
            .enumerate()
            .map(|(i, s)| StateRecord {
                id: i as u32,
                features: s.features,
                names: s.features.names(props).into_iter().map(String::from).collect(),
                dist: s.dist,
                potential: s.potential,
                goal: s.goal,
                initial: s.initial,
            })
            .collect();
        RmFile {
            format: RM_FORMAT.into(),
            version: RM_VERSION,
            task: self.task,
            gamma: self.gamma,
            propositions: props.iter().map(|s| s.to_string()).collect(),
            demonstrations: self.demonstrations,
            goal_constant: self.goal_constant(),
            unseen_potential: 0.0,
            states,
            edges: self.graph.edges.iter().map(|&(a, b)| [a as u32, b as u32]).collect(),
        }
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.to_file()).expect("a reward machine should always serialise")
    }

    /// Reads and checks an RM file: header, propositions, ids, edges, and
    /// that the recorded distances and potentials are what the graph gives.
    pub fn from_json(json: &str) -> Result<Self, RmFileError> {
        let file: RmFile = serde_json::from_str(json).map_err(|e| RmFileError::Parse(e.to_string()))?;
        Self::from_file(file)
    }

    pub fn from_file(file: RmFile) -> Result<Self, RmFileError> {
        if file.format != RM_FORMAT {
            return Err(RmFileError::Format(file.format));
        }
        if file.version == 0 || file.version > RM_VERSION {
            return Err(RmFileError::Version(file.version));
        }
        let spec = file.task.spec();
        if file.propositions.iter().map(String::as_str).ne(spec.propositions.iter().copied()) {
            return Err(RmFileError::Propositions(file.task));
        }
        let bad = |m: String| RmFileError::Inconsistent(m);
        if !(file.gamma > 0.0 && file.gamma <= 1.0) {
            return Err(bad(format!("gamma {} is not in (0, 1]", file.gamma)));
        }
        let n = file.states.len();
        let mut seen = BTreeSet::new();
        for (i, s) in file.states.iter().enumerate() {
            if s.id as usize != i {
                return Err(bad(format!("state {i} has id {}; ids must be 0..{n} in order", s.id)));
            }
            if s.features.0 >> spec.propositions.len() != 0 {
                return Err(bad(format!("state {i} sets bits beyond the task's propositions")));
            }
            if !seen.insert(s.features) {
                return Err(bad(format!("state {i} repeats the features of an earlier state")));
            }
        }
        let mut edges = BTreeSet::new();
        for &[a, b] in &file.edges {
            if a as usize >= n || b as usize >= n {
                return Err(bad(format!("edge [{a}, {b}] names a state beyond {}", n.saturating_sub(1))));
            }
            if !edges.insert((a as usize, b as usize)) {
                return Err(bad(format!("edge [{a}, {b}] is listed twice")));
            }
        }
        let graph = PlanningGraph {
            nodes: file.states.iter().map(|s| s.features).collect(),
            edges,
            goals: (0..n).filter(|&i| file.states[i].goal).collect(),
            initial: (0..n).filter(|&i| file.states[i].initial).collect(),
        };
        let rm = Self::from_graph(file.task, file.gamma, graph, file.demonstrations);
        for (i, (rec, derived)) in file.states.iter().zip(&rm.states).enumerate() {
            if rec.dist != derived.dist || (rec.potential - derived.potential).abs() > 1e-6 {
                return Err(bad(format!(
                    "state {i}: recorded dist {:?} / Pot {} but the graph gives {:?} / {}",
                    rec.dist, rec.potential, derived.dist, derived.potential
                )));
            }
        }
        Ok(rm)
    }

    /// Graphviz DOT: goals double-circled, initial states bold, `current`
    /// filled.
    pub fn to_dot(&self, current: Option<RmState>) -> String {
        let props = self.task.spec().propositions;
        let mut out = format!("digraph rm_{} {{\n  rankdir=LR;\n  node [shape=box, fontsize=10];\n", self.task);
        for (i, s) in self.states.iter().enumerate() {
            let dist = s.dist.map_or("∞".to_string(), |d| d.to_string());
            let label = format!("u{i}\\n{}\\ndist {dist}, Pot {:.4}", s.features.names(props).join("\\n"), s.potential);
            let mut attrs = vec![format!("label=\"{label}\"")];
            if s.goal {
                attrs.push("peripheries=2".into());
            }
            if s.initial {
                attrs.push("style=bold".into());
            }
            if current == Some(RmState::Known(i as u32)) {
                attrs.push("style=\"filled,bold\", fillcolor=\"#ffe08a\"".into());
            }
            let _ = writeln!(out, "  u{i} [{}];", attrs.join(", "));
        }
        for &(a, b) in &self.graph.edges {
            let r = self.shaped_reward(RmState::Known(a as u32), RmState::Known(b as u32));
            let _ = writeln!(out, "  u{a} -> u{b} [label=\"{r:+.3}\"];");
        }
        out.push_str("}\n");
        out
    }

    /// The text format of the reference `reward_machines` code: the initial
    /// state, the terminal (goal) states, then one line per transition
    /// `(u1, u2, 'dnf', ConstantRewardFunction(r))` with the shaped reward.
    /// Propositions become the letters `a, b, …` (the reference reads one
    /// character per proposition); the first line's comment gives the
    /// mapping. Each
    /// `(u1, u2)` pair is written exactly once, so no transition overwrites
    /// another there. Self-loops (a step that changes no feature) are
    /// included for every non-goal state.
    pub fn to_reference_text(&self) -> String {
        let props = self.task.spec().propositions;
        let letter = |i: usize| char::from(b'a' + i as u8);
        let mapping: Vec<String> = props.iter().enumerate().map(|(i, p)| format!("{}={p}", letter(i))).collect();
        let initial = self.states.iter().position(|s| s.initial).unwrap_or(0);
        let goals: Vec<String> = (0..self.len()).filter(|&i| self.states[i].goal).map(|i| i.to_string()).collect();
        // The reference evaluates lines 0 and 1 as Python: comments go after
        // the values, never on lines of their own.
        let mut out = format!(
            "{initial} # initial state; DQRM Lab RM for {}, gamma {}; propositions {}\n[{}] # terminal state\n",
            self.task,
            self.gamma,
            mapping.join(" "),
            goals.join(",")
        );
        let dnf = |f: FeatureSet| {
            (0..props.len())
                .map(|i| format!("{}{}", if f.get(i) { "" } else { "!" }, letter(i)))
                .collect::<Vec<_>>()
                .join("&")
        };
        let mut pairs: BTreeSet<(usize, usize)> = self.graph.edges.clone();
        pairs.extend((0..self.len()).filter(|&i| !self.states[i].goal).map(|i| (i, i)));
        for (a, b) in pairs {
            let r = self.shaped_reward(RmState::Known(a as u32), RmState::Known(b as u32));
            let _ = writeln!(out, "({a},{b},'{}',ConstantRewardFunction({r}))", dnf(self.states[b].features));
        }
        out
    }
}
