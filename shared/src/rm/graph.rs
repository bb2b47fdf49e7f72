//! The abstract planning graph of section 4 (stage 1): nodes are the
//! abstract states (feature sets) that appear in the demonstrations, edges
//! join consecutive abstract states of a demonstration, goal nodes are
//! abstractions of goal states.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use crate::features::FeatureSet;

/// An abstract demonstration: the abstract states `σ0 … σn` of one
/// demonstration.
pub type AbstractDemo = Vec<FeatureSet>;

/// The planning graph. Node ids are indices into `nodes`, in order of first
/// appearance; edges are a set, so a transition demonstrated twice is one
/// edge and never replaces another.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlanningGraph {
    pub nodes: Vec<FeatureSet>,
    pub edges: BTreeSet<(usize, usize)>,
    pub goals: BTreeSet<usize>,
    /// Nodes that start some demonstration.
    pub initial: BTreeSet<usize>,
}

impl PlanningGraph {
    /// Builds the graph from abstract demonstrations. `is_goal` tells goal
    /// abstract states (the task's goal); the last state of every
    /// demonstration is taken as a goal too, since demonstrations end at the
    /// goal. A step that keeps the abstract state (a missed pick in a human
    /// demonstration, say) adds no edge.
    pub fn from_demonstrations<'a>(
        demos: impl IntoIterator<Item = &'a AbstractDemo>,
        is_goal: impl Fn(FeatureSet) -> bool,
    ) -> Self {
        let mut graph =
            Self { nodes: vec![], edges: BTreeSet::new(), goals: BTreeSet::new(), initial: BTreeSet::new() };
        let mut ids: BTreeMap<FeatureSet, usize> = BTreeMap::new();
        let mut id_of = |graph: &mut Self, f: FeatureSet| {
            *ids.entry(f).or_insert_with(|| {
                graph.nodes.push(f);
                graph.nodes.len() - 1
            })
        };
        for demo in demos {
            let path: Vec<usize> = demo.iter().map(|&f| id_of(&mut graph, f)).collect();
            if let (Some(&first), Some(&last)) = (path.first(), path.last()) {
                graph.initial.insert(first);
                graph.goals.insert(last);
            }
            graph.edges.extend(path.windows(2).filter(|w| w[0] != w[1]).map(|w| (w[0], w[1])));
        }
        graph.goals.extend((0..graph.nodes.len()).filter(|&i| is_goal(graph.nodes[i])));
        graph
    }

    /// The node of an abstract state, if it was demonstrated.
    pub fn node_of(&self, f: FeatureSet) -> Option<usize> {
        self.nodes.iter().position(|&n| n == f)
    }

    /// `dist(u)`: the fewest edges from each node to a goal node (breadth
    /// first search on the reversed edges); `None` where no goal is
    /// reachable.
    pub fn distances(&self) -> Vec<Option<u32>> {
        let mut dist = vec![None; self.nodes.len()];
        let mut preds: Vec<Vec<usize>> = vec![vec![]; self.nodes.len()];
        for &(a, b) in &self.edges {
            preds[b].push(a);
        }
        let mut queue: VecDeque<usize> = self.goals.iter().copied().collect();
        for &g in &self.goals {
            dist[g] = Some(0);
        }
        while let Some(u) = queue.pop_front() {
            let d = dist[u].expect("queued nodes have a distance");
            for &p in &preds[u] {
                if dist[p].is_none() {
                    dist[p] = Some(d + 1);
                    queue.push_back(p);
                }
            }
        }
        dist
    }

    /// Successors of each node.
    pub fn successors(&self) -> Vec<Vec<usize>> {
        let mut succ = vec![vec![]; self.nodes.len()];
        for &(a, b) in &self.edges {
            succ[a].push(b);
        }
        succ
    }
}
