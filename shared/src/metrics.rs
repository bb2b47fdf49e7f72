//! The metric record, owned here: one JSON object per line of a run's
//! `metrics.jsonl`, written by the trainer and read by its plots, `compare`,
//! the lab server and the browser. Keys are namespaced as in CleanRL
//! (`losses/td`, `charts/success_rate`).
//!
//! Version 2 records carry `"version"` and `"kind"`; version 1 records
//! (written before, without either) are told apart by their keys, so every
//! run folder written so far still reads.

use serde::{Deserialize, Serialize};

/// The version written today; readers accept every version up to it.
pub const METRICS_VERSION: u32 = 2;

/// Where the run stood when the record was written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct At {
    pub batch_step: u64,
    pub episode: u64,
    pub env_steps: u64,
    /// Seconds since the run (or its latest resume) started.
    pub wall_s: f64,
}

/// One batch update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainMetrics {
    /// Huber TD loss of the batch.
    pub td_loss: f32,
    /// Mean Q of the chosen pixels, and mean TD target.
    pub mean_q: f32,
    pub mean_target: f32,
    pub env_steps_per_s: f64,
}

/// One finished exploration episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeMetrics {
    pub episode_return: f32,
    pub episode_length: u32,
    pub episode_success: bool,
}

/// One greedy evaluation on held-out test seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalMetrics {
    pub success_rate: f64,
    pub mean_return: f64,
    /// Mean steps of the successful episodes (`None` when none succeeded).
    pub steps_to_goal: Option<f64>,
}

/// What a record reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    Train(TrainMetrics),
    Episode(EpisodeMetrics),
    Eval(EvalMetrics),
}

/// One line of `metrics.jsonl`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Wire", into = "Wire")]
pub struct MetricRecord {
    pub at: At,
    pub event: Event,
}

impl MetricRecord {
    pub fn eval(&self) -> Option<&EvalMetrics> {
        match &self.event {
            Event::Eval(e) => Some(e),
            _ => None,
        }
    }

    pub fn train(&self) -> Option<&TrainMetrics> {
        match &self.event {
            Event::Train(t) => Some(t),
            _ => None,
        }
    }

    /// One JSON line (no newline).
    pub fn to_json_line(&self) -> String {
        serde_json::to_string(self).expect("a metric record should always serialise")
    }

    /// Parses one line.
    pub fn from_json_line(line: &str) -> Result<Self, MetricsError> {
        serde_json::from_str(line).map_err(|e| MetricsError(e.to_string()))
    }
}

/// A line that is not a metric record.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("not a metric record: {0}")]
pub struct MetricsError(pub String);

/// The complete lines of `text` that parse, in order; a last line without
/// its newline (a writer halfway through it) and lines that do not parse
/// are skipped.
pub fn parse_complete_lines(text: &str) -> Vec<MetricRecord> {
    let complete = text.rsplit_once('\n').map_or("", |(lines, _)| lines);
    complete.lines().filter_map(|l| MetricRecord::from_json_line(l).ok()).collect()
}

/// `(batch step, success rate)` of every evaluation, in order.
pub fn success_curve(records: &[MetricRecord]) -> Vec<(u64, f64)> {
    records.iter().filter_map(|r| Some((r.at.batch_step, r.eval()?.success_rate))).collect()
}

/// `(episode, success rate)` of every evaluation, in order: runs evaluate
/// every so many episodes, so runs of one configuration line up here
/// exactly, where their batch steps differ by their episodes' lengths.
pub fn success_by_episode(records: &[MetricRecord]) -> Vec<(u64, f64)> {
    records.iter().filter_map(|r| Some((r.at.episode, r.eval()?.success_rate))).collect()
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Kind {
    Train,
    Episode,
    Eval,
}

/// The record as written: flat, namespaced keys.
#[derive(Serialize, Deserialize)]
struct Wire {
    #[serde(default = "first_version")]
    version: u32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    kind: Option<Kind>,
    batch_step: u64,
    episode: u64,
    #[serde(default)]
    env_steps: u64,
    #[serde(default)]
    wall_s: f64,
    /// `Some(None)`: written as `null` (serde_json's NaN, a diverged loss).
    #[serde(rename = "losses/td", default, deserialize_with = "present", skip_serializing_if = "Option::is_none")]
    td_loss: Option<Option<f32>>,
    #[serde(rename = "losses/mean_q", default, skip_serializing_if = "Option::is_none")]
    mean_q: Option<f32>,
    #[serde(rename = "losses/mean_target", default, skip_serializing_if = "Option::is_none")]
    mean_target: Option<f32>,
    #[serde(rename = "perf/env_steps_per_s", default, skip_serializing_if = "Option::is_none")]
    env_steps_per_s: Option<f64>,
    #[serde(rename = "charts/episode_return", default, skip_serializing_if = "Option::is_none")]
    episode_return: Option<f32>,
    #[serde(rename = "charts/episode_length", default, skip_serializing_if = "Option::is_none")]
    episode_length: Option<u32>,
    #[serde(rename = "charts/episode_success", default, skip_serializing_if = "Option::is_none")]
    episode_success: Option<bool>,
    #[serde(rename = "charts/success_rate", default, skip_serializing_if = "Option::is_none")]
    success_rate: Option<f64>,
    #[serde(rename = "charts/mean_return", default, skip_serializing_if = "Option::is_none")]
    mean_return: Option<f64>,
    /// Written as `null` when no episode succeeded.
    #[serde(rename = "charts/steps_to_goal", default)]
    steps_to_goal: Option<f64>,
}

fn first_version() -> u32 {
    1
}

/// A key that is there, even as `null`.
fn present<'de, D: serde::Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Option<Option<T>>, D::Error> {
    Ok(Some(Option::deserialize(d)?))
}

impl TryFrom<Wire> for MetricRecord {
    type Error = String;

    fn try_from(w: Wire) -> Result<Self, String> {
        if w.version == 0 || w.version > METRICS_VERSION {
            return Err(format!("metrics version {} is newer than this build reads ({METRICS_VERSION})", w.version));
        }
        let kind = match w.kind {
            Some(kind) => kind,
            // Version 1: the keys say what the record is.
            None if w.td_loss.is_some() => Kind::Train,
            None if w.success_rate.is_some() => Kind::Eval,
            None if w.episode_return.is_some() => Kind::Episode,
            None => return Err("a record without losses/td, charts/success_rate or charts/episode_return".into()),
        };
        let missing = |key: &str| format!("a {kind:?} record without {key}");
        let event = match kind {
            Kind::Train => Event::Train(TrainMetrics {
                td_loss: w.td_loss.ok_or_else(|| missing("losses/td"))?.unwrap_or(f32::NAN),
                mean_q: w.mean_q.unwrap_or(0.0),
                mean_target: w.mean_target.unwrap_or(0.0),
                env_steps_per_s: w.env_steps_per_s.unwrap_or(0.0),
            }),
            Kind::Episode => Event::Episode(EpisodeMetrics {
                episode_return: w.episode_return.ok_or_else(|| missing("charts/episode_return"))?,
                episode_length: w.episode_length.unwrap_or(0),
                episode_success: w.episode_success.unwrap_or(false),
            }),
            Kind::Eval => Event::Eval(EvalMetrics {
                success_rate: w.success_rate.ok_or_else(|| missing("charts/success_rate"))?,
                mean_return: w.mean_return.unwrap_or(0.0),
                steps_to_goal: w.steps_to_goal,
            }),
        };
        let at = At { batch_step: w.batch_step, episode: w.episode, env_steps: w.env_steps, wall_s: w.wall_s };
        Ok(Self { at, event })
    }
}

impl From<MetricRecord> for Wire {
    fn from(r: MetricRecord) -> Self {
        let At { batch_step, episode, env_steps, wall_s } = r.at;
        let mut w = Wire {
            version: METRICS_VERSION,
            kind: None,
            batch_step,
            episode,
            env_steps,
            wall_s,
            td_loss: None,
            mean_q: None,
            mean_target: None,
            env_steps_per_s: None,
            episode_return: None,
            episode_length: None,
            episode_success: None,
            success_rate: None,
            mean_return: None,
            steps_to_goal: None,
        };
        match r.event {
            Event::Train(t) => {
                w.kind = Some(Kind::Train);
                (w.td_loss, w.mean_q, w.mean_target) = (Some(Some(t.td_loss)), Some(t.mean_q), Some(t.mean_target));
                w.env_steps_per_s = Some(t.env_steps_per_s);
            }
            Event::Episode(e) => {
                w.kind = Some(Kind::Episode);
                w.episode_return = Some(e.episode_return);
                w.episode_length = Some(e.episode_length);
                w.episode_success = Some(e.episode_success);
            }
            Event::Eval(e) => {
                w.kind = Some(Kind::Eval);
                (w.success_rate, w.mean_return, w.steps_to_goal) =
                    (Some(e.success_rate), Some(e.mean_return), e.steps_to_goal);
            }
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_and_version_1_lines_still_read() {
        let at = At { batch_step: 3, episode: 2, env_steps: 24, wall_s: 1.5 };
        let events = [
            Event::Train(TrainMetrics { td_loss: 0.25, mean_q: 0.1, mean_target: 0.2, env_steps_per_s: 9.0 }),
            Event::Episode(EpisodeMetrics { episode_return: -0.5, episode_length: 8, episode_success: false }),
            Event::Eval(EvalMetrics { success_rate: 0.95, mean_return: 0.4, steps_to_goal: None }),
        ];
        for event in events {
            let r = MetricRecord { at, event };
            assert_eq!(MetricRecord::from_json_line(&r.to_json_line()), Ok(r));
        }
        // As the trainer wrote them before records had a version.
        let v1 = r#"{"batch_step":100,"charts/mean_return":0.5,"charts/steps_to_goal":2.0,"charts/success_rate":1.0,"env_steps":800,"episode":99,"wall_s":12.0}"#;
        let r = MetricRecord::from_json_line(v1).expect("a version 1 evaluation");
        assert_eq!(r.eval().map(|e| (e.success_rate, e.steps_to_goal)), Some((1.0, Some(2.0))));
        assert_eq!(r.at.batch_step, 100);
        let newer = r#"{"version":9,"kind":"eval","batch_step":1,"episode":1,"charts/success_rate":1.0}"#;
        assert!(MetricRecord::from_json_line(newer).is_err_and(|e| e.0.contains("newer")));
        assert!(MetricRecord::from_json_line(r#"{"batch_step":1,"episode":1}"#).is_err());
        // A diverged loss (NaN) is written as null and still reads.
        let nan = TrainMetrics { td_loss: f32::NAN, mean_q: 0.0, mean_target: 0.0, env_steps_per_s: 1.0 };
        let line = MetricRecord { at, event: Event::Train(nan) }.to_json_line();
        let read = MetricRecord::from_json_line(&line).expect("a NaN loss reads");
        assert!(read.train().is_some_and(|t| t.td_loss.is_nan()), "{line}");
        let v1 = r#"{"batch_step":2,"episode":0,"losses/td":null}"#;
        assert!(MetricRecord::from_json_line(v1).is_ok_and(|r| r.train().is_some()));
    }

    #[test]
    fn a_cut_last_line_and_junk_are_skipped() {
        let text = "{\"batch_step\":1,\"episode\":0,\"losses/td\":0.5}\nnot json\n{\"batch_step\":2,\"epi";
        let records = parse_complete_lines(text);
        assert_eq!(records.len(), 1);
        assert_eq!(records[0].train().map(|t| t.td_loss), Some(0.5));
    }
}
