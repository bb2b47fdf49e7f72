//! A run's metrics: pages of `metrics.jsonl` by a line cursor, and a
//! Server-Sent Events stream of the records appended since.

use std::collections::VecDeque;
use std::convert::Infallible;
use std::fs;
use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::State;
use axum::http::HeaderMap;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::routing::get;
use axum::{Json, Router};
use dqrm_shared::api::{MetricsPage, MetricsQuery, MAX_METRICS_PAGE};
use dqrm_shared::metrics::MetricRecord;
use futures_util::stream::{self, Stream};

use super::error::{ApiResult, Failure};
use super::extract::{ApiPath, ApiQuery};
use super::runs::open_run;
use super::{blocking, Lab};

/// How often a stream looks for new lines.
const STREAM_POLL: Duration = Duration::from_millis(250);

pub fn routes() -> Router<Arc<Lab>> {
    Router::new()
        .route("/api/runs/{run}/metrics", get(metrics))
        .route("/api/runs/{run}/metrics/stream", get(metrics_stream))
}

async fn metrics(
    State(lab): State<Arc<Lab>>,
    ApiPath(name): ApiPath<String>,
    ApiQuery(query): ApiQuery<MetricsQuery>,
) -> ApiResult<Json<MetricsPage>> {
    blocking(move || {
        let run = open_run(&lab, &name)?;
        let mut tail = MetricsTail::new(run.metrics_path(), query.since);
        let (records, more) = tail.read(MAX_METRICS_PAGE).map_err(|e| Failure::internal(format!("metrics: {e}")))?;
        let records = records.into_iter().map(|(_, r)| r).collect();
        Ok(Json(MetricsPage { records, next: tail.lines.max(query.since), more }))
    })
    .await
}

/// New metric records as they are appended, one event each, with the
/// cursor after it as the event id (a reconnecting `EventSource` sends it
/// back as `Last-Event-ID`, so nothing is missed or repeated).
async fn metrics_stream(
    State(lab): State<Arc<Lab>>,
    ApiPath(name): ApiPath<String>,
    ApiQuery(query): ApiQuery<MetricsQuery>,
    headers: HeaderMap,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let run = open_run(&lab, &name)?;
    let resume = headers.get("last-event-id").and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    let tail = MetricsTail::new(run.metrics_path(), resume.unwrap_or(query.since));
    let events = stream::unfold((tail, VecDeque::<(u64, MetricRecord)>::new()), |(mut tail, mut pending)| async move {
        loop {
            if let Some((cursor, record)) = pending.pop_front() {
                let event = Event::default().id(cursor.to_string()).data(record.to_json_line());
                return Some((Ok(event), (tail, pending)));
            }
            tokio::time::sleep(STREAM_POLL).await;
            let (back, read) = tokio::task::spawn_blocking(move || {
                let read = tail.read(MAX_METRICS_PAGE);
                (tail, read)
            })
            .await
            .ok()?;
            tail = back;
            // A file that cannot be read ends the stream; the client reconnects.
            pending.extend(read.ok()?.0);
        }
    });
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}

/// Reads `metrics.jsonl` incrementally: complete lines only (the trainer
/// may be halfway through appending the last one), each counted once.
struct MetricsTail {
    path: PathBuf,
    /// Bytes and lines consumed so far.
    offset: u64,
    lines: u64,
    /// Lines up to this cursor are skipped.
    since: u64,
}

impl MetricsTail {
    fn new(path: PathBuf, since: u64) -> Self {
        Self { path, offset: 0, lines: 0, since }
    }

    /// Up to `limit` new records, each with the cursor after it, and
    /// whether complete lines were left unread.
    fn read(&mut self, limit: usize) -> std::io::Result<(Vec<(u64, MetricRecord)>, bool)> {
        let mut file = match fs::File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((vec![], false)),
            Err(e) => return Err(e),
        };
        file.seek(SeekFrom::Start(self.offset))?;
        let mut bytes = vec![];
        file.read_to_end(&mut bytes)?;
        let mut records = vec![];
        for line in bytes.split_inclusive(|b| *b == b'\n').filter(|l| l.ends_with(b"\n")) {
            if records.len() == limit {
                return Ok((records, true));
            }
            self.offset += line.len() as u64;
            self.lines += 1;
            // A complete line that does not parse is skipped, not fatal.
            let record = std::str::from_utf8(line).ok().and_then(|l| MetricRecord::from_json_line(l).ok());
            if let (true, Some(record)) = (self.lines > self.since, record) {
                records.push((self.lines, record));
            }
        }
        Ok((records, false))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tail_reads_complete_lines_after_the_cursor_a_page_at_a_time() {
        let path = std::env::temp_dir().join(format!("dqrm-metrics-tail-{}.jsonl", std::process::id()));
        let line = |n: u64| format!("{{\"batch_step\":{n},\"episode\":0,\"losses/td\":0.5}}\n");
        let step = |r: &(u64, MetricRecord)| (r.0, r.1.at.batch_step);
        let text = format!("{}not json\n{}{}{{\"a\"", line(1), line(3), line(4));
        fs::write(&path, &text).expect("write");
        let mut tail = MetricsTail::new(path.clone(), 0);
        let (records, more) = tail.read(1).expect("reads");
        assert_eq!((records.iter().map(step).collect::<Vec<_>>(), more), (vec![(1, 1)], true));
        // The unparseable line is counted but not returned; the last line
        // has no newline yet.
        let (records, more) = tail.read(10).expect("reads");
        assert_eq!(records.iter().map(step).collect::<Vec<_>>(), vec![(3, 3), (4, 4)]);
        assert!(!more);
        let text = format!("{}not json\n{}{}{}", line(1), line(3), line(4), line(5));
        fs::write(&path, &text).expect("complete it");
        assert_eq!(tail.read(10).expect("reads").0.iter().map(step).collect::<Vec<_>>(), vec![(5, 5)]);
        let mut skipping = MetricsTail::new(path, 4);
        assert_eq!(skipping.read(10).expect("reads").0.iter().map(step).collect::<Vec<_>>(), vec![(5, 5)]);
        assert_eq!(skipping.lines, 5);
    }
}
