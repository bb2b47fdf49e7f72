//! The reward machine as an SVG graph: one node per RM state, in columns by
//! distance to the goal (farthest on the left, goals on the right), edges
//! of the planning graph as arrows, each node labelled with its
//! propositions, `dist` and potential; the current state highlighted.

use std::fmt::Write;

use dqrm_shared::rm::{RewardMachine, RmState};

use crate::chart::escape;

const COL_W: f32 = 170.0;
const ROW_H: f32 = 64.0;
const NODE_W: f32 = 150.0;
const NODE_H: f32 = 52.0;
const PAD: f32 = 12.0;

/// Column and row of every node.
fn layout(rm: &RewardMachine) -> Vec<(usize, usize)> {
    let far = rm.states.iter().filter_map(|s| s.dist).max().unwrap_or(0) as usize;
    // Nodes no goal is reachable from go in a column of their own, leftmost.
    let col_of = |d: Option<u32>| d.map_or(0, |d| far - d as usize + 1);
    let mut rows = vec![0usize; far + 2];
    rm.states
        .iter()
        .map(|s| {
            let c = col_of(s.dist);
            rows[c] += 1;
            (c, rows[c] - 1)
        })
        .collect()
}

/// The SVG of `rm` with `current` highlighted.
pub fn rm_svg(rm: &RewardMachine, current: Option<RmState>) -> String {
    let pos = layout(rm);
    let cols = pos.iter().map(|p| p.0).max().map_or(1, |c| c + 1);
    let rows = pos.iter().map(|p| p.1).max().map_or(1, |r| r + 1);
    let (w, h) = (2.0 * PAD + cols as f32 * COL_W, 2.0 * PAD + rows as f32 * ROW_H + 18.0);
    let xy = |i: usize| (PAD + pos[i].0 as f32 * COL_W, PAD + pos[i].1 as f32 * ROW_H);
    let mut s = String::new();
    // Drawn at its own size (11 px labels), never shrunk to the panel: the
    // panel scrolls sideways instead (kitting's 7 columns are 1.2k px).
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {w} {h}" width="{w}" height="{h}" class="rm" role="img">"#
    );
    s.push_str(r#"<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="6" markerHeight="6" orient="auto"><path d="M0,0L10,5L0,10z"/></marker></defs>"#);
    for &(a, b) in &rm.graph.edges {
        let ((ax, ay), (bx, by)) = (xy(a), xy(b));
        let (x1, y1, x2, y2) = (ax + NODE_W, ay + NODE_H / 2.0, bx, by + NODE_H / 2.0);
        let (x1, x2) = if bx < ax + NODE_W { (ax + NODE_W / 2.0, bx + NODE_W / 2.0) } else { (x1, x2) };
        let _ =
            write!(s, r#"<line x1="{x1}" y1="{y1}" x2="{x2}" y2="{y2}" class="rm-edge" marker-end="url(#arrow)"/>"#);
    }
    let propositions = rm.task.spec().propositions;
    for (i, state) in rm.states.iter().enumerate() {
        let (x, y) = xy(i);
        let mut class = String::from("rm-node");
        if state.goal {
            class.push_str(" goal");
        }
        if state.initial {
            class.push_str(" initial");
        }
        if current == Some(RmState::Known(i as u32)) {
            class.push_str(" current");
        }
        let names = state.features.names(propositions).join(", ");
        let dist = state.dist.map_or("∞".to_string(), |d| d.to_string());
        let _ = write!(
            s,
            r#"<g class="{class}" data-state="{i}"><title>u{i}: {}</title><rect x="{x}" y="{y}" width="{NODE_W}" height="{NODE_H}" rx="6"/><text x="{tx}" y="{t1}">u{i}{goal}</text><text x="{tx}" y="{t2}" class="rm-props">{}</text><text x="{tx}" y="{t3}">dist {dist} · Φ {:.3}</text></g>"#,
            escape(&names),
            escape(&truncate(&names, 24)),
            state.potential,
            tx = x + 6.0,
            t1 = y + 15.0,
            t2 = y + 30.0,
            t3 = y + 45.0,
            goal = if state.goal { " (goal)" } else { "" },
        );
    }
    let note = match current {
        Some(RmState::Unseen) => "current state: unseen by the demonstrations (potential 0)".to_string(),
        Some(RmState::Known(i)) => format!("current state: u{i}"),
        None => String::new(),
    };
    let _ = write!(s, r#"<text x="{PAD}" y="{}" class="rm-note">{}</text></svg>"#, h - 6.0, escape(&note));
    s
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        format!("{}…", s.chars().take(n - 1).collect::<String>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dqrm_shared::camera::Resolution;
    use dqrm_shared::env::{Env, EnvConfig};
    use dqrm_shared::episode::{rollout, Source};
    use dqrm_shared::rm::PAPER_GAMMA;
    use dqrm_shared::task::{OracleOrder, TaskKind};

    fn stack_rm() -> RewardMachine {
        let demos: Vec<_> = (0..3)
            .map(|seed| {
                let config = EnvConfig::paper(TaskKind::Stack).with_resolution(Resolution::SMALL);
                let mut env = Env::new(config, seed);
                let mut oracle = dqrm_shared::oracle::oracle(TaskKind::Stack, OracleOrder::Arbitrary, seed);
                rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order: OracleOrder::Arbitrary })
                    .abstract_demo()
            })
            .collect();
        RewardMachine::from_demonstrations(TaskKind::Stack, PAPER_GAMMA, &demos)
    }

    #[test]
    fn every_state_and_edge_is_drawn_and_the_current_one_marked() {
        let rm = stack_rm();
        let svg = rm_svg(&rm, Some(RmState::Known(0)));
        assert_eq!(svg.matches("<g class=\"rm-node").count(), rm.len());
        assert_eq!(svg.matches("class=\"rm-edge\"").count(), rm.graph.edges.len());
        assert_eq!(svg.matches(" current\"").count(), 1);
        assert!(svg.contains("(goal)"));
        assert!(rm_svg(&rm, Some(RmState::Unseen)).contains("unseen"));
    }

    #[test]
    fn goals_sit_right_of_the_states_that_lead_to_them() {
        let rm = stack_rm();
        let pos = layout(&rm);
        for &(a, b) in &rm.graph.edges {
            if let (Some(da), Some(db)) = (rm.states[a].dist, rm.states[b].dist) {
                assert_eq!(da > db, pos[a].0 < pos[b].0, "edge {a}->{b}");
            }
        }
    }
}
