//! The lab server against a hostile client: each finding of the hardening
//! issue reproduced on the real `trainer serve` (over real HTTP and raw
//! TCP) and shown fixed. Replays are bounded (resolutions, horizons, a
//! queue that answers 503 with `Retry-After`); reads need the token beyond
//! loopback; event streams are capped and end with their run; links in
//! the data folders are not followed; error details name no absolute
//! path; a request without `Host` is refused.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use common::http::*;
use dqrm_shared::api::*;
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::Action;
use dqrm_shared::task::TaskKind;

/// The server's limits (`trainer/src/serve/limits.rs`), as a client sees them.
const MAX_STREAMS: usize = 32;

fn upload_of(task: TaskKind, resolution: Resolution, horizon: u32, actions: usize) -> Vec<u8> {
    let upload = DemoUpload {
        task,
        seed: 1,
        resolution,
        horizon,
        place: Default::default(),
        actions: (0..actions).map(|_| Action::pick(0, 0)).collect(),
    };
    to_json(&upload)
}

/// Finding 1: an upload could name 2048×1024 and a 64-step horizon, and
/// every replayed step rendered a full frame; now only resolutions up to
/// the paper's 320×160 and horizons up to 16 replay, and render nothing.
#[test]
fn uploads_replay_only_at_the_resolutions_and_horizons_a_run_uses() {
    let dir = tmp_dir("hard-bounds");
    let server = serve(&dir, None);
    let url = server.url("/api/demos");
    let huge = Resolution { width: 2048, height: 1024 };
    post_json(&url, &upload_of(TaskKind::Stack, huge, 8, 8), None).assert_error(
        422,
        ErrorCode::InvalidDemo,
        "larger than the paper's 320x160",
    );
    post_json(&url, &upload_of(TaskKind::Stack, Resolution::SMALL, 64, 64), None).assert_error(
        422,
        ErrorCode::InvalidDemo,
        "horizon 64 is out of range: use 1..=16",
    );
    // The largest allowed replay still answers (not a goal: 422, quickly).
    let reply = post_json(&url, &upload_of(TaskKind::Kitting, Resolution::PAPER, 16, 16), None);
    reply.assert_error(422, ErrorCode::InvalidDemo, "the goal is not reached");
}

/// Finding 1: replays beyond the cores and the queue are refused at once
/// (503, `Retry-After`), never queued without bound; a client that hangs
/// up frees nothing early, and every upload retried after the wait is
/// stored.
#[test]
fn a_burst_of_uploads_is_queued_up_to_a_limit_and_the_rest_told_to_retry() {
    let dir = tmp_dir("hard-burst");
    let server = serve(&dir, None);
    let url = server.url("/api/demos");
    let bodies: Vec<Vec<u8>> = oracle_uploads(6).iter().map(to_json).collect();
    let barrier = std::sync::Barrier::new(60);
    let replies: Vec<(usize, Reply)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..60)
            .map(|i| {
                let (barrier, url, body) = (&barrier, &url, &bodies[i % bodies.len()]);
                scope.spawn(move || {
                    barrier.wait();
                    (i, post_json(url, body, None))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("a client thread")).collect()
    });
    let busy: Vec<&(usize, Reply)> = replies.iter().filter(|(_, r)| r.status == 503).collect();
    assert!(!busy.is_empty(), "60 uploads at once: some must be told to retry");
    for (_, reply) in &busy {
        reply.assert_error(503, ErrorCode::Busy, "try again");
        assert_eq!(reply.header("retry-after"), "2");
    }
    assert!(replies.iter().all(|(_, r)| matches!(r.status, 200 | 201 | 503)), "only stored or busy");
    // Retried after the wait, every one is stored; six distinct files.
    for (i, _) in busy {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let reply = post_json(&url, &bodies[i % bodies.len()], None);
            if reply.status != 503 {
                assert!(matches!(reply.status, 200 | 201), "{}", String::from_utf8_lossy(&reply.body));
                break;
            }
            assert!(Instant::now() < deadline, "still busy after two minutes");
            std::thread::sleep(Duration::from_secs(2));
        }
    }
    let stored = std::fs::read_dir(dir.join("demos"))
        .expect("demos")
        .filter(|e| e.as_ref().is_ok_and(|e| e.path().extension().is_some_and(|x| x == "jsonl")));
    assert_eq!(stored.count(), bodies.len());
}

/// Finding 2: with `--bind 0.0.0.0 --token T`, reads were open to anyone.
/// Now every `/api` read but the health check needs the token (header or
/// `?access_token=`), the web app's files stay open, and `--public-read`
/// opens reads again (writes still need the token).
#[test]
fn beyond_loopback_reads_need_the_token_unless_public_read() {
    let dir = tmp_dir("hard-token");
    let run = shipped_run(&dir);
    std::fs::create_dir_all(dir.join("web")).expect("web");
    std::fs::write(dir.join("web/index.html"), "<!doctype html><title>lab</title>").expect("index");
    let (runs, demos, web) = (dir.join("runs"), dir.join("demos"), dir.join("web"));
    let args = ["serve", "--runs-dir", s(&runs), "--demos-dir", s(&demos), "--web-dir", s(&web), "--token", "T"];
    let server = Served::start_at(&dir, &args, "0.0.0.0:0");
    let health: Health = get(&server.url("/api/health")).ok();
    assert!(health.reads_need_token && health.writes_need_token);
    let reads =
        ["/api/runs".to_string(), format!("/api/runs/{run}"), format!("/api/runs/{run}/metrics"), "/api/demos".into()];
    for path in &reads {
        get(&server.url(path)).assert_error(401, ErrorCode::Unauthorized, "reads need its token");
        let with_header = agent().get(&server.url(path)).header("authorization", "Bearer T").call();
        assert_eq!(Reply::of(with_header).status, 200, "{path} with the header");
        let sep = if path.contains('?') { '&' } else { '?' };
        assert_eq!(get(&server.url(&format!("{path}{sep}access_token=T"))).status, 200, "{path} with the query");
        get(&server.url(&format!("{path}{sep}access_token=wrong"))).assert_error(401, ErrorCode::Unauthorized, "");
    }
    // The scheme's name is case-insensitive.
    let lower = agent().get(&server.url("/api/runs")).header("authorization", "bearer T").call();
    assert_eq!(Reply::of(lower).status, 200);
    // The query token is taken off before the handler's strict query parser.
    let page: MetricsPage = get(&server.url(&format!("/api/runs/{run}/metrics?since=0&access_token=T"))).ok();
    assert!(!page.records.is_empty());
    assert_eq!(get(&server.url("/")).status, 200, "the app itself is no secret");
    // A write never takes the query form.
    let body = to_json(&oracle_uploads(1)[0]);
    post_json(&server.url("/api/demos?access_token=T"), &body, None).assert_error(401, ErrorCode::Unauthorized, "");
    drop(server);

    let server = Served::start_at(&dir, &[&args[..], &["--public-read"]].concat(), "0.0.0.0:0");
    assert!(!get(&server.url("/api/health")).ok::<Health>().reads_need_token);
    assert_eq!(get(&server.url("/api/runs")).status, 200, "--public-read opens reads");
    post_json(&server.url("/api/demos"), &body, None).assert_error(401, ErrorCode::Unauthorized, "writes need");
    assert_eq!(post_json(&server.url("/api/demos"), &body, Some("T")).status, 201);
}

/// A token that cannot travel in a header is refused at start, not by
/// every request after it.
#[test]
fn a_token_must_be_visible_ascii() {
    let dir = tmp_dir("hard-token-chars");
    for token in ["clé", "two words", " padded"] {
        let out = trainer().args(["serve", "--bind", "127.0.0.1:0", "--token", token]).current_dir(&dir).output();
        let out = out.expect("runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains("visible ASCII"), "{token:?}: {stderr}");
    }
}

/// Opens a metrics stream over raw TCP and returns the connection once the
/// server's status line is read (200, or another status).
fn open_stream(addr: &str, run: &str) -> (u16, BufReader<TcpStream>) {
    let mut stream = TcpStream::connect(addr).expect("connects");
    stream.set_read_timeout(Some(Duration::from_secs(60))).expect("timeout");
    let request = format!(
        "GET /api/runs/{run}/metrics/stream?since=100000 HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
    );
    stream.write_all(request.as_bytes()).expect("sends");
    let mut reader = BufReader::new(stream);
    let mut status_line = String::new();
    reader.read_line(&mut status_line).expect("a status line");
    let status = status_line.split(' ').nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    (status, reader)
}

/// Finding 3: streams had no cap and never ended. Now the 33rd open stream
/// is refused (503, `Retry-After`), a stream ends when its run folder is
/// deleted, and a closed stream's slot comes back.
#[test]
fn event_streams_are_capped_and_end_with_their_run() {
    let dir = tmp_dir("hard-streams");
    let run = shipped_run(&dir);
    let server = serve(&dir, None);
    let open: Vec<_> = (0..MAX_STREAMS).map(|_| open_stream(server.addr(), &run)).collect();
    assert!(open.iter().all(|(status, _)| *status == 200), "{:?}", open.iter().map(|o| o.0).collect::<Vec<_>>());
    let (status, mut refused) = open_stream(server.addr(), &run);
    assert_eq!(status, 503, "one stream past the cap");
    let mut rest = String::new();
    let _ = refused.read_to_string(&mut rest);
    assert!(rest.to_ascii_lowercase().contains("retry-after: 2") && rest.contains("\"busy\""), "{rest}");
    // Deleting the run ends every stream on it: each reads to its end.
    std::fs::remove_dir_all(dir.join("runs").join(&run)).expect("delete the run");
    let started = Instant::now();
    for (_, mut stream) in open {
        let mut tail = vec![];
        stream.read_to_end(&mut tail).expect("the stream ends, not times out");
    }
    eprintln!("all {MAX_STREAMS} streams ended {:.1?} after their run was deleted", started.elapsed());
    // Their slots are free again: as many streams open on the run put back.
    assert_eq!(open_stream(server.addr(), &run).0, 404, "the run is gone");
    shipped_run(&dir);
    let again: Vec<_> = (0..MAX_STREAMS).map(|_| open_stream(server.addr(), &run).0).collect();
    assert!(again.iter().all(|s| *s == 200), "{again:?}");
}

/// Finding 5: links in the runs and demonstrations folders were followed
/// and served. Now a linked run is neither listed nor served, and a linked
/// file inside a real run or among the demonstrations is not served.
#[test]
fn links_in_the_data_folders_are_not_followed() {
    let dir = tmp_dir("hard-links");
    let run = shipped_run(&dir);
    let outside = dir.join("outside");
    std::fs::create_dir_all(outside.join("episodes")).expect("outside");
    std::fs::write(outside.join("secret.svg"), "<svg>secret</svg>").expect("secret");
    let runs = dir.join("runs");
    std::process::Command::new("cp").arg("-r").arg(runs.join(&run)).arg(outside.join("run")).status().expect("cp");
    std::os::unix::fs::symlink(outside.join("run"), runs.join("linked")).expect("link a run");
    std::os::unix::fs::symlink(outside.join("secret.svg"), runs.join(&run).join("secret.svg")).expect("link a plot");
    let episodes = runs.join(&run).join("episodes");
    let first = std::fs::read_dir(&episodes).expect("episodes").next().expect("one").expect("entry").path();
    std::os::unix::fs::symlink(&first, episodes.join("linked.jsonl")).expect("link an episode file");
    std::fs::create_dir_all(dir.join("demos")).expect("demos");
    std::os::unix::fs::symlink(&first, dir.join("demos/linked.jsonl")).expect("link a demo");
    let server = serve(&dir, None);
    let list: RunList = get(&server.url("/api/runs")).ok();
    assert!(list.runs.iter().all(|r| r.name != "linked"), "a linked run is not listed: {:?}", list.runs);
    assert!(list.unreadable.iter().all(|u| u.name != "linked"), "{:?}", list.unreadable);
    get(&server.url("/api/runs/linked")).assert_error(404, ErrorCode::NotFound, "symbolic link");
    get(&server.url(&format!("/api/runs/{run}/plots/secret.svg"))).assert_error(
        404,
        ErrorCode::NotFound,
        "symbolic link",
    );
    get(&server.url(&format!("/api/runs/{run}/episodes/linked"))).assert_error(
        404,
        ErrorCode::NotFound,
        "symbolic link",
    );
    get(&server.url("/api/demos/linked")).assert_error(404, ErrorCode::NotFound, "symbolic link");
    let files: EpisodeFileList = get(&server.url(&format!("/api/runs/{run}/episodes"))).ok();
    assert!(files.files.iter().all(|f| f.name != "linked"), "a linked file is not listed");
    let demos: EpisodeFileList = get(&server.url("/api/demos")).ok();
    assert!(demos.files.is_empty(), "{:?}", demos.files);
}

/// Finding 5: error details named absolute paths, and a request without a
/// `Host` header passed the rebinding check.
#[test]
fn errors_name_no_absolute_path_and_a_request_needs_a_host() {
    let dir = tmp_dir("hard-paths");
    let run = shipped_run(&dir);
    std::fs::write(dir.join("runs").join(&run).join("config.json"), "{\"format\": \"dqrm-run-config\", ").expect("cut");
    let server = serve(&dir, None);
    let reply = get(&server.url(&format!("/api/runs/{run}")));
    let text = String::from_utf8_lossy(&reply.body).into_owned();
    assert_eq!(reply.status, 500, "{text}");
    assert!(!text.contains(s(&dir)), "no absolute path in {text}");
    let (status, body) = raw(server.addr(), b"GET /api/health HTTP/1.0\r\nConnection: close\r\n\r\n");
    assert_eq!(status, 400, "{body}");
    let error: ApiError = serde_json::from_str(&body).expect("a JSON error");
    assert_eq!(error.error, ErrorCode::ForbiddenHost);
}
