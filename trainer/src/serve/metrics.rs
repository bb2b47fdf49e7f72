//! A run's metrics: pages of `metrics.jsonl` by a line cursor, and a
//! Server-Sent Events stream of the records appended since.

use std::collections::VecDeque;
use std::convert::Infallible;
use std::fs;
use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::State;
use axum::http::HeaderMap;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::routing::get;
use axum::{Json, Router};
use dqrm_shared::api::{MetricsPage, MetricsQuery, MAX_METRICS_PAGE};
use dqrm_shared::metrics::MetricRecord;
use futures_util::stream::{self, Stream};
use tokio::sync::OwnedSemaphorePermit;

use super::cache::inode;
use super::episodes::linkless;
use super::error::{ApiResult, Failure};
use super::extract::{ApiPath, ApiQuery};
use super::runs::open_run;
use super::{blocking, limits, Lab};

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
        linkless(&run.root, &run.metrics_path())?;
        let mut tail = MetricsTail::new(run.metrics_path(), query.since);
        let (records, more) = tail.read(MAX_METRICS_PAGE).map_err(|e| Failure::internal(format!("metrics: {e}")))?;
        let records = records.into_iter().map(|(_, r)| r).collect();
        Ok(Json(MetricsPage { records, next: tail.lines.max(query.since), more }))
    })
    .await
}

/// New metric records as they are appended, one event each, with the
/// cursor after it as the event id (a reconnecting `EventSource` sends it
/// back as `Last-Event-ID`, so nothing is missed or repeated). At most
/// [`limits::MAX_STREAMS`] are open; each ends when its run folder goes,
/// after [`limits::STREAM_IDLE`] without a record and after
/// [`limits::STREAM_LIFETIME`] (the browser reconnects and resumes).
async fn metrics_stream(
    State(lab): State<Arc<Lab>>,
    ApiPath(name): ApiPath<String>,
    ApiQuery(query): ApiQuery<MetricsQuery>,
    headers: HeaderMap,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let run = open_run(&lab, &name)?;
    linkless(&run.root, &run.metrics_path())?;
    let slot = Arc::clone(&lab.streams).try_acquire_owned().map_err(|_| {
        Failure::busy(format!(
            "{} metric streams are open, the most this server keeps; try again later",
            limits::MAX_STREAMS
        ))
    })?;
    let resume = headers.get("last-event-id").and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    let tail = MetricsTail::new(run.metrics_path(), resume.unwrap_or(query.since));
    let state = Tailing {
        tail,
        root: run.root,
        pending: VecDeque::new(),
        opened: Instant::now(),
        last_record: Instant::now(),
        _slot: slot,
    };
    let events = stream::unfold(state, |mut state| async move {
        loop {
            if let Some((cursor, record)) = state.pending.pop_front() {
                let event = Event::default().id(cursor.to_string()).data(record.to_json_line());
                return Some((Ok(event), state));
            }
            let now = Instant::now();
            if now - state.opened > limits::STREAM_LIFETIME || now - state.last_record > limits::STREAM_IDLE {
                return None;
            }
            tokio::time::sleep(STREAM_POLL).await;
            let (back, read) = tokio::task::spawn_blocking(move || {
                // A run folder that is gone ends the stream (a reconnect
                // then gets a 404, and the page stops asking).
                let read = if state.root.is_dir() { state.tail.read(MAX_METRICS_PAGE).ok() } else { None };
                (state, read)
            })
            .await
            .ok()?;
            state = back;
            // A file that cannot be read ends the stream; the client reconnects.
            let records = read?.0;
            if !records.is_empty() {
                state.last_record = Instant::now();
            }
            state.pending.extend(records);
        }
    });
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}

/// One open stream: where it reads, what it has yet to send, and its slot
/// among the open streams (freed when the stream is dropped).
struct Tailing {
    tail: MetricsTail,
    root: PathBuf,
    pending: VecDeque<(u64, MetricRecord)>,
    opened: Instant,
    last_record: Instant,
    _slot: OwnedSemaphorePermit,
}

/// Reads `metrics.jsonl` incrementally: complete lines only (the trainer
/// may be halfway through appending the last one), each counted once. A
/// file rewritten under it (`train --resume` rewinds the metrics to its
/// checkpoint, by an atomic replace) is noticed by its inode or by being
/// shorter than what was read, and read again from its start; lines up to
/// the cursor already sent are not sent again, so event ids stay the line
/// numbers of the file.
struct MetricsTail {
    path: PathBuf,
    /// Bytes and lines consumed so far, and of which file.
    offset: u64,
    lines: u64,
    inode: Option<u64>,
    /// Lines up to this cursor are skipped.
    since: u64,
}

impl MetricsTail {
    fn new(path: PathBuf, since: u64) -> Self {
        Self { path, offset: 0, lines: 0, inode: None, since }
    }

    /// Up to `limit` new records, each with the cursor after it, and
    /// whether complete lines were left unread.
    fn read(&mut self, limit: usize) -> std::io::Result<(Vec<(u64, MetricRecord)>, bool)> {
        let mut file = match fs::File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((vec![], false)),
            Err(e) => return Err(e),
        };
        let meta = file.metadata()?;
        let inode = inode(&meta);
        if self.inode.is_some_and(|known| known != inode) || meta.len() < self.offset {
            self.since = self.since.max(self.lines);
            (self.offset, self.lines) = (0, 0);
        }
        self.inode = Some(inode);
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

    /// Regression: a resume rewrote the file shorter; the byte offset then
    /// pointed past its end (nothing was ever read again) or into the middle
    /// of a line once it grew back, with shifted event ids.
    #[test]
    fn a_rewritten_file_is_read_again_from_the_line_after_the_cursor() {
        let dir = std::env::temp_dir().join(format!("dqrm-metrics-rewrite-{}", std::process::id()));
        fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("metrics.jsonl");
        let line = |n: u64| format!("{{\"batch_step\":{n},\"episode\":0,\"losses/td\":0.5}}\n");
        let lines = |range: std::ops::RangeInclusive<u64>| range.map(line).collect::<String>();
        let step = |r: &(u64, MetricRecord)| (r.0, r.1.at.batch_step);
        fs::write(&path, lines(1..=6)).expect("write");
        let mut tail = MetricsTail::new(path.clone(), 0);
        assert_eq!(tail.read(100).expect("reads").0.len(), 6);
        // The resume: rewound to 3 lines by an atomic replace, then steps
        // 4..=8 appended again as the run goes on.
        fs::write(dir.join("new"), lines(1..=3)).expect("write");
        fs::rename(dir.join("new"), &path).expect("replace");
        assert!(tail.read(100).expect("reads").0.is_empty(), "lines 1..=3 were sent already");
        fs::write(&path, lines(1..=8)).expect("grow");
        let got: Vec<_> = tail.read(100).expect("reads").0.iter().map(step).collect();
        assert_eq!(got, vec![(7, 7), (8, 8)]);
        // Cut shorter in place (same inode) works the same way.
        fs::write(&path, lines(1..=2)).expect("truncate");
        assert!(tail.read(100).expect("reads").0.is_empty());
        fs::write(&path, lines(1..=9)).expect("grow");
        assert_eq!(tail.read(100).expect("reads").0.iter().map(step).collect::<Vec<_>>(), vec![(9, 9)]);
        let _ = fs::remove_dir_all(&dir);
    }
}
