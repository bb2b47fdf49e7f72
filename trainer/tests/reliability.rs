//! The reliability figures of docs/RELIABILITY.md, measured on the real
//! binaries over loopback, in bounded loops: hostile input, load, and
//! `kill -9` of training and of the server. Each test prints its figures
//! as one `figure: {json}` line. CI runs the short versions;
//! `DQRM_RELIABILITY=full` (scripts/reliability.sh) runs the sizes the
//! page reports.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use common::deterministic_metrics;
use common::http::*;
use dqrm_shared::api::*;
use dqrm_shared::demo::record;
use dqrm_shared::episode::{parse_jsonl, to_jsonl};
use dqrm_shared::metrics::MetricRecord;
use dqrm_shared::net::checkpoint::{weights_hash, CheckpointMeta};
use dqrm_shared::world::PhysicsConfig;
use rand::{Rng, SeedableRng};
use serde_json::json;

fn full() -> bool {
    std::env::var("DQRM_RELIABILITY").is_ok_and(|v| v == "full")
}

/// `short` in CI, `full` for the page.
fn size(short: usize, full_size: usize) -> usize {
    if full() {
        full_size
    } else {
        short
    }
}

fn figure(name: &str, value: serde_json::Value) {
    eprintln!("figure: {}", json!({ "figure": name, "full": full(), "value": value }));
}

/// Resident memory of a process, in KiB.
fn rss_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("the server is alive");
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).expect("VmRSS");
    line.split_whitespace().nth(1).and_then(|n| n.parse().ok()).expect("a number")
}

/// Every file under `dir` but `skip`, with its length.
fn tree(dir: &Path, skip: &[&str]) -> Vec<(PathBuf, u64)> {
    let mut out = vec![];
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).expect("read").flatten() {
            let path = entry.path();
            let name = entry.file_name().to_string_lossy().into_owned();
            if skip.iter().any(|s| name.starts_with(s)) {
                continue;
            }
            match entry.file_type().expect("type").is_dir() {
                true => stack.push(path),
                false => out.push((path, entry.metadata().map_or(0, |m| m.len()))),
            }
        }
    }
    out.sort();
    out
}

// ---------------------------------------------------------------------------
// Hostile input.

/// One hostile request, as raw bytes on the wire (no client tidies it).
struct Hostile {
    what: String,
    bytes: Vec<u8>,
}

fn request(method: &str, path: &str, headers: &[(&str, String)], body: &[u8]) -> Vec<u8> {
    let mut head = format!("{method} {path} HTTP/1.1\r\nConnection: close\r\n");
    if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
        head.push_str("Host: 127.0.0.1\r\n");
    }
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    if !body.is_empty() || method == "POST" {
        head.push_str(&format!("Content-Length: {}\r\n", body.len()));
    }
    head.push_str("\r\n");
    [head.into_bytes(), body.to_vec()].concat()
}

fn post(body: &[u8]) -> Vec<u8> {
    request("POST", "/api/demos", &[("Content-Type", "application/json".into())], body)
}

/// Names as an attacker writes them: traversal raw, percent-encoded,
/// double-encoded, overlong UTF-8 and full-width Unicode, NUL, links to
/// absolute paths, and sheer length.
fn evil_names() -> Vec<String> {
    let mut names: Vec<String> = [
        "..",
        "../..",
        "..%2f..%2fsecret.txt",
        "%2e%2e",
        "%2e%2e%2f%2e%2e%2fsecret.txt",
        "%252e%252e%252fsecret.txt",
        "..%5c..%5csecret.txt",
        "%EF%BC%8E%EF%BC%8E%EF%BC%8Fsecret.txt",
        "%C0%AE%C0%AE%2Fsecret.txt",
        "%00",
        "a%00b",
        ".hidden",
        "%2fetc%2fpasswd",
        "..;",
        "~",
        "%20",
        "a%2fb",
        "%E2%80%AE",
        "CON",
        "step-1%2f..%2f..",
    ]
    .map(String::from)
    .to_vec();
    names.push("a".repeat(300));
    names.push("%F0%9F%92%A3".repeat(40));
    names
}

fn hostile_requests(run: &str) -> Vec<Hostile> {
    let mut out = vec![];
    let mut add = |what: String, bytes: Vec<u8>| out.push(Hostile { what, bytes });
    let templates = [
        "/api/runs/{}".to_string(),
        "/api/runs/{}/rm".into(),
        "/api/runs/{}/metrics".into(),
        "/api/runs/{}/metrics/stream".into(),
        "/api/runs/{}/checkpoints".into(),
        "/api/runs/{}/plots".into(),
        format!("/api/runs/{run}/checkpoints/{{}}/model.bpk"),
        format!("/api/runs/{run}/checkpoints/step-1/{{}}"),
        format!("/api/runs/{run}/episodes/{{}}"),
        format!("/api/runs/{run}/plots/{{}}"),
        "/api/demos/{}".into(),
        "/api/{}".into(),
    ];
    for template in &templates {
        for name in evil_names() {
            let path = template.replace("{}", &name);
            add(format!("GET {path}"), request("GET", &path, &[], b""));
        }
    }
    // Generated names: dangerous pieces strung together at random, on
    // random routes (seeded, so every run sends the same requests).
    let pieces =
        ["..", ".", "%2e", "%2f", "%5c", "%00", "~", "%c0%ae", "%ef%bc%8f", "a", "step-", "%e2%82%ac", "%25", "+", ";"];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
    for _ in 0..size(220, 1500) {
        let name: String = (0..rng.random_range(1..7)).map(|_| pieces[rng.random_range(0..pieces.len())]).collect();
        let path = templates[rng.random_range(0..templates.len())].replace("{}", &name);
        add(format!("GET {path}"), request("GET", &path, &[], b""));
    }
    // Traversal past the router: more segments than any route has.
    for path in ["/api/runs/../../secret.txt", "/api/runs/a/../../../secret.txt", "/api/demos/../../secret.txt"] {
        add(format!("GET {path}"), request("GET", path, &[], b""));
    }
    for body in bad_bodies() {
        add(format!("POST {}", String::from_utf8_lossy(&body[..body.len().min(60)])), post(&body));
    }
    for upload in bad_demos() {
        add(format!("POST demo {}", upload["why"]), post(upload["body"].to_string().as_bytes()));
    }
    let routes = [
        "/api/health".to_string(),
        "/api/runs".into(),
        format!("/api/runs/{run}"),
        format!("/api/runs/{run}/metrics"),
        "/api/demos".into(),
    ];
    for path in &routes {
        for method in ["PUT", "DELETE", "PATCH", "OPTIONS", "POST"] {
            if method == "POST" && path == "/api/demos" {
                continue;
            }
            add(
                format!("{method} {path}"),
                request(method, path, &[("Content-Type", "application/json".into())], b"{}"),
            );
        }
    }
    for query in
        ["since=-1", "since=abc", "since=1e99", "since=99999999999999999999999", "foo=bar", "since=1&since=2", "since"]
    {
        let path = format!("/api/runs/{run}/metrics?{query}");
        add(format!("GET {path}"), request("GET", &path, &[], b""));
    }
    let valid = to_json(&oracle_uploads(1)[0]);
    for (what, headers) in [
        ("text/plain", vec![("Content-Type", "text/plain".to_string())]),
        ("no content type", vec![]),
        ("form", vec![("Content-Type", "application/x-www-form-urlencoded".into())]),
        ("a foreign Host", vec![("Content-Type", "application/json".to_string()), ("Host", "evil.example".into())]),
    ] {
        add(format!("POST {what}"), request("POST", "/api/demos", &headers, &valid));
    }
    let mut lying = request("POST", "/api/demos", &[("Content-Type", "application/json".into())], b"");
    let at = lying.windows(18).position(|w| w == b"Content-Length: 0\r").expect("a length");
    lying.splice(at..at + 17, b"Content-Length: 999999999999".iter().copied());
    add("a declared length of 1 TB".into(), lying);
    out
}

/// Bodies that are not a demonstration: malformed, truncated, wrong
/// types, huge numbers, deep nesting, oversize.
fn bad_bodies() -> Vec<Vec<u8>> {
    let ok = r#"{"task":"stack","seed":1,"resolution":{"width":64,"height":32},"actions":[]}"#;
    let mut bodies: Vec<Vec<u8>> = [
        "",
        "{",
        "}",
        "nul",
        "[]",
        "\"text\"",
        "42",
        "{\"task\":",
        r#"{"task":"stack"}"#,
        r#"{"task":1}"#,
        r#"{"task":"fly","seed":1,"resolution":{"width":64,"height":32},"actions":[]}"#,
        &ok.replace("\"seed\":1", "\"seed\":\"one\""),
        &ok.replace("\"seed\":1", "\"seed\":-1"),
        &ok.replace("\"seed\":1", "\"seed\":1e400"),
        &ok.replace("\"seed\":1", "\"seed\":18446744073709551616"),
        &ok.replace("\"seed\":1", "\"seed\":NaN"),
        &ok.replace("\"width\":64", "\"width\":-64"),
        &ok.replace("\"width\":64", "\"width\":4294967296"),
        &ok.replace("\"actions\":[]", "\"actions\":\"all of them\""),
        &ok.replace("\"actions\":[]", "\"actions\":[{\"primitive\":\"grab\",\"u\":1,\"v\":1}]"),
        &ok.replace("\"actions\":[]", "\"actions\":[{\"primitive\":\"pick\",\"u\":4294967295,\"v\":1}]"),
        &ok.replace("\"actions\":[]", "\"actions\":[],\"admin\":true"),
        &ok.replace("\"actions\":[]", "\"actions\":[],\"horizon\":4294967296"),
        &ok.replace("{\"task\"", "{\"task\":\"kitting\",\"task\""),
    ]
    .map(|s| s.as_bytes().to_vec())
    .to_vec();
    bodies.push(format!("{}1{}", "[".repeat(100_000), "]".repeat(100_000)).into_bytes());
    bodies.push(format!("{}1{}", "{\"a\":".repeat(50_000), "}".repeat(50_000)).into_bytes());
    bodies.push(vec![0xff, 0xfe, 0x7b, 0x7d]);
    bodies.push([b"\xef\xbb\xbf".as_slice(), ok.as_bytes()].concat());
    bodies.push(format!("{{\"task\":\"stack\",\"pad\":\"{}\"}}", "x".repeat(MAX_BODY_BYTES + 10)).into_bytes());
    bodies
}

/// Well-formed demonstrations that must be refused: endless, too large,
/// on test seeds, past the goal, short of it, outside the image.
fn bad_demos() -> Vec<serde_json::Value> {
    let good = oracle_uploads(1).remove(0);
    let base = serde_json::to_value(&good).expect("json");
    let with = |why: &str, f: &dyn Fn(&mut serde_json::Value)| {
        let mut body = base.clone();
        f(&mut body);
        json!({ "why": why, "body": body })
    };
    let pick = json!({ "primitive": "pick", "u": 1, "v": 1 });
    vec![
        with("endless", &|b| b["actions"] = json!(vec![pick.clone(); 10_000])),
        with("a huge horizon", &|b| b["horizon"] = json!(1_000_000)),
        with("2048x1024", &|b| b["resolution"] = json!({ "width": 2048, "height": 1024 })),
        with("not 2:1", &|b| b["resolution"] = json!({ "width": 64, "height": 64 })),
        with("a test seed", &|b| b["seed"] = json!(1_000_000_000u64)),
        with("past the goal", &|b| b["actions"].as_array_mut().expect("list").push(pick.clone())),
        with("short of the goal", &|b| {
            b["actions"].as_array_mut().expect("list").pop();
        }),
        with("outside the image", &|b| b["actions"][0] = json!({ "primitive": "pick", "u": 640, "v": 1 })),
        with("no actions", &|b| b["actions"] = json!([])),
        with("the other task", &|b| b["task"] = json!("kitting")),
    ]
}

/// Sends `bytes` and reads the answer: status, content type, body.
fn send_raw(addr: &str, bytes: &[u8]) -> Result<(u16, String, String), String> {
    let mut stream = TcpStream::connect(addr).map_err(|e| e.to_string())?;
    stream.set_read_timeout(Some(Duration::from_secs(60))).map_err(|e| e.to_string())?;
    stream.set_nodelay(true).map_err(|e| e.to_string())?;
    let head_len = bytes.windows(4).position(|w| w == b"\r\n\r\n").map_or(bytes.len(), |i| i + 4);
    let _ = stream.write_all(&bytes[..head_len]);
    // A large body the server refuses from its declared length (413) is not
    // sent: writing on would reset the connection before the answer is read.
    if bytes.len() - head_len > 64 * 1024 {
        std::thread::sleep(Duration::from_millis(100));
        stream.set_nonblocking(true).map_err(|e| e.to_string())?;
        let answered = matches!(stream.peek(&mut [0u8; 1]), Ok(n) if n > 0);
        stream.set_nonblocking(false).map_err(|e| e.to_string())?;
        if !answered {
            let _ = stream.write_all(&bytes[head_len..]);
        }
    } else {
        let _ = stream.write_all(&bytes[head_len..]);
    }
    let mut reply = vec![];
    let _ = stream.read_to_end(&mut reply);
    let text = String::from_utf8_lossy(&reply).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").ok_or_else(|| format!("no answer: {text:?}"))?;
    let status = head.split(' ').nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let content_type = head
        .lines()
        .find_map(|l| l.to_ascii_lowercase().strip_prefix("content-type: ").map(str::to_string))
        .unwrap_or_default();
    Ok((status, content_type, body.to_string()))
}

/// A body sent a byte every second: cut off by the server's body timeout.
fn slow_body(addr: &str) -> Result<u16, String> {
    let mut stream = TcpStream::connect(addr).map_err(|e| e.to_string())?;
    stream.set_read_timeout(Some(Duration::from_secs(60))).map_err(|e| e.to_string())?;
    let head = "POST /api/demos HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{";
    stream.write_all(head.as_bytes()).map_err(|e| e.to_string())?;
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_secs(1));
        if stream.write_all(b" ").is_err() {
            break;
        }
        let mut peek = [0u8; 1];
        stream.set_nonblocking(true).map_err(|e| e.to_string())?;
        let answered = matches!(stream.peek(&mut peek), Ok(n) if n > 0);
        stream.set_nonblocking(false).map_err(|e| e.to_string())?;
        if answered {
            break;
        }
    }
    let mut reply = vec![];
    let _ = stream.read_to_end(&mut reply);
    let text = String::from_utf8_lossy(&reply);
    Ok(text.split(' ').nth(1).and_then(|s| s.parse().ok()).unwrap_or(0))
}

#[test]
fn hostile_requests_are_all_refused_with_json_and_cost_nothing() {
    let dir = tmp_dir("rel-hostile");
    let run = shipped_run(&dir);
    std::fs::write(dir.join("secret.txt"), "SENTINEL-3f9a: not for the network").expect("sentinel");
    std::fs::create_dir_all(dir.join("web")).expect("web");
    std::fs::write(dir.join("web/index.html"), "<!doctype html><title>lab</title>").expect("index");
    let server = serve(&dir, None);
    let before_files = tree(&dir, &["stderr-"]);
    // "Before" is a server that has listed runs and replayed an upload.
    let _ = get(&server.url("/api/runs"));
    let warm = bad_demos().into_iter().find(|d| d["why"] == "short of the goal").expect("a warm-up");
    assert_eq!(send_raw(server.addr(), &post(warm["body"].to_string().as_bytes())).expect("answers").0, 422);
    let rss_before = rss_kib(server.child.id());
    let requests = hostile_requests(&run);
    let started = Instant::now();
    let slow: Vec<_> = (0..size(4, 16))
        .map(|_| {
            let addr = server.addr().to_string();
            std::thread::spawn(move || slow_body(&addr))
        })
        .collect();
    let mut failures = vec![];
    let mut by_status = std::collections::BTreeMap::<u16, usize>::new();
    for r in &requests {
        match send_raw(server.addr(), &r.bytes) {
            Ok((status, content_type, body)) => {
                *by_status.entry(status).or_default() += 1;
                let json_error = serde_json::from_str::<ApiError>(&body).is_ok();
                if !(400..500).contains(&status) && status != 503
                    || !content_type.starts_with("application/json")
                    || !json_error
                {
                    failures.push(format!("{}: {status} {content_type} {}", r.what, &body[..body.len().min(200)]));
                }
                if body.contains("SENTINEL") {
                    failures.push(format!("{}: served the file outside the data folders", r.what));
                }
            }
            Err(e) => failures.push(format!("{}: {e}", r.what)),
        }
    }
    let slow: Vec<u16> = slow.into_iter().map(|h| h.join().expect("thread").unwrap_or(0)).collect();
    let elapsed = started.elapsed();
    assert_eq!(get(&server.url("/api/health")).status, 200, "the server is up after it all");
    let rss_after = rss_kib(server.child.id());
    let after_files = tree(&dir, &["stderr-"]);
    figure(
        "hostile",
        json!({
            "requests": requests.len(), "slow_bodies": slow.len(), "by_status": by_status,
            "slow_body_statuses": slow, "failures": failures.len(), "seconds": elapsed.as_secs_f64(),
            "rss_kib_before": rss_before, "rss_kib_after": rss_after,
            "files_changed": before_files != after_files,
        }),
    );
    assert!(requests.len() >= 500, "at least 500 generated requests: {}", requests.len());
    assert!(
        failures.is_empty(),
        "{} of {} not refused with a JSON error:\n{}",
        failures.len(),
        requests.len(),
        failures.join("\n")
    );
    assert!(slow.iter().all(|s| *s == 408), "slow bodies are cut off: {slow:?}");
    assert_eq!(before_files, after_files, "no file written or changed anywhere in the lab's folder");
    assert!(rss_after <= 2 * rss_before, "RSS {rss_before} KiB before, {rss_after} KiB after");
}

/// A process's thread count and its CPU time so far (user + system ticks).
fn threads_and_ticks(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("alive");
    let threads = status.lines().find_map(|l| l.strip_prefix("Threads:")).and_then(|n| n.trim().parse().ok());
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("alive");
    let fields: Vec<&str> = stat.rsplit_once(')').map_or("", |(_, rest)| rest).split_whitespace().collect();
    let ticks =
        fields.get(11).zip(fields.get(12)).and_then(|(u, s)| Some(u.parse::<u64>().ok()? + s.parse::<u64>().ok()?));
    (threads.unwrap_or(0), ticks.unwrap_or(0))
}

/// The issue's measurement, repeated: 200 uploads of the most costly
/// replay a client can ask for (before: 2048×1024 and 64 steps; now the
/// largest allowed, kitting at 320×160 with 16 steps), each client giving
/// up after 50 ms. Before the fix the server grew to 2.2 GB and 63
/// threads and kept both cores busy for about 50 s.
#[test]
fn abandoned_costly_uploads_stay_bounded() {
    let dir = tmp_dir("rel-abandoned");
    let server = serve(&dir, None);
    let pid = server.child.id();
    let body = serde_json::to_vec(&json!({
        "task": "kitting", "seed": 1, "resolution": { "width": 320, "height": 160 }, "horizon": 16,
        "actions": vec![json!({ "primitive": "pick", "u": 0, "v": 0 }); 16],
    }))
    .expect("json");
    let rss_before = rss_kib(pid);
    let request = request("POST", "/api/demos", &[("Content-Type", "application/json".into())], &body);
    let sampling = AtomicBool::new(true);
    let started = Instant::now();
    let (peak_rss, peak_threads) = std::thread::scope(|scope| {
        let sampler = scope.spawn(|| {
            let (mut rss, mut threads) = (0, 0);
            while sampling.load(Ordering::SeqCst) {
                rss = rss.max(rss_kib(pid));
                threads = threads.max(threads_and_ticks(pid).0);
                std::thread::sleep(Duration::from_millis(20));
            }
            (rss, threads)
        });
        for _ in 0..size(50, 200) {
            let mut stream = TcpStream::connect(server.addr()).expect("connects");
            stream.write_all(&request).expect("sends");
            stream.set_read_timeout(Some(Duration::from_millis(50))).expect("timeout");
            let _ = stream.read(&mut [0u8; 64]); // gives up after 50 ms
        }
        // Busy until the CPU time stops growing (sampled every 0.5 s).
        let mut last = threads_and_ticks(pid).1;
        loop {
            std::thread::sleep(Duration::from_millis(500));
            let now = threads_and_ticks(pid).1;
            if now == last {
                break;
            }
            last = now;
        }
        sampling.store(false, Ordering::SeqCst);
        sampler.join().expect("sampler")
    });
    let busy_s = started.elapsed().as_secs_f64();
    figure(
        "abandoned_uploads",
        json!({ "uploads": size(50, 200), "rss_kib_before": rss_before, "rss_kib_peak": peak_rss,
                "threads_peak": peak_threads, "busy_seconds": busy_s }),
    );
    assert_eq!(get(&server.url("/api/health")).status, 200);
    assert!(peak_rss < 4 * rss_before.max(16 * 1024), "peak RSS {peak_rss} KiB (before {rss_before} KiB)");
}

// ---------------------------------------------------------------------------
// Load.

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

#[test]
fn uploads_and_downloads_under_load_lose_nothing() {
    let dir = tmp_dir("rel-load");
    let run = shipped_run(&dir);
    let server = serve(&dir, None);
    let uploads = oracle_uploads(size(20, 100));
    let bodies: Vec<Vec<u8>> = uploads.iter().map(to_json).collect();
    let list: CheckpointList = get(&server.url(&format!("/api/runs/{run}/checkpoints"))).ok();
    let checkpoint = list.checkpoints.last().expect("a checkpoint").clone();
    let weights_url = server.url(&format!("/api/runs/{run}/checkpoints/{}/model.bpk", checkpoint.name));
    let downloads = size(10, 50);
    let loading = AtomicBool::new(true);
    let latencies = Mutex::new(vec![]);
    let started = Instant::now();
    let (health_url, demos_url) = (server.url("/api/health"), server.url("/api/demos"));
    let (stored, fetched) = std::thread::scope(|scope| {
        let health = scope.spawn(|| {
            while loading.load(Ordering::SeqCst) {
                let t = Instant::now();
                assert_eq!(get(&health_url).status, 200);
                latencies.lock().expect("lock").push(t.elapsed().as_secs_f64() * 1000.0);
                std::thread::sleep(Duration::from_millis(20));
            }
        });
        let ups: Vec<_> = bodies.iter().map(|b| scope.spawn(|| upload_until_stored(&demos_url, b))).collect();
        let downs: Vec<_> = (0..downloads).map(|_| scope.spawn(|| get(&weights_url))).collect();
        let stored: Vec<_> = ups.into_iter().map(|h| h.join().expect("upload thread")).collect();
        let fetched: Vec<_> = downs.into_iter().map(|h| h.join().expect("download thread")).collect();
        loading.store(false, Ordering::SeqCst);
        health.join().expect("health thread");
        (stored, fetched)
    });
    let elapsed = started.elapsed();
    let lost = stored.iter().filter(|(r, _)| !matches!(r.status, 200 | 201)).count();
    let busy: usize = stored.iter().map(|(_, b)| b).sum();
    let corrupt_downloads =
        fetched.iter().filter(|r| r.status != 200 || weights_hash(&r.body) != checkpoint.weights_hash).count();
    // Every stored file is complete: the bytes a replay of its upload gives.
    let mut corrupt_files = 0;
    for upload in &uploads {
        let episode = record(upload, PhysicsConfig::default()).expect("the oracle's demo replays");
        let text = to_jsonl([&episode]);
        let id = dqrm_shared::demo::demo_id(&episode, text.as_bytes());
        let on_disk = std::fs::read(dir.join("demos").join(format!("{id}.jsonl"))).unwrap_or_default();
        corrupt_files += usize::from(on_disk != text.as_bytes());
    }
    let mut ms = latencies.into_inner().expect("lock");
    ms.sort_by(f64::total_cmp);
    figure(
        "load",
        json!({
            "uploads": uploads.len(), "downloads": downloads, "lost": lost, "busy_answers": busy,
            "corrupt_files": corrupt_files, "corrupt_downloads": corrupt_downloads, "seconds": elapsed.as_secs_f64(),
            "health_samples": ms.len(), "health_ms_p50": percentile(&ms, 0.5), "health_ms_p99": percentile(&ms, 0.99),
            "health_ms_max": ms.last(),
        }),
    );
    assert_eq!((lost, corrupt_files, corrupt_downloads), (0, 0, 0));
}

// ---------------------------------------------------------------------------
// Faults.

/// Batch steps of the fault figures' run.
const FAULT_STEPS: u64 = 24;

/// The tiny kitting run the fault figures train (the exact-resume test's,
/// twice as long).
fn fault_args(runs: &Path) -> Vec<String> {
    let steps = FAULT_STEPS.to_string();
    #[rustfmt::skip]
    let args = [
        "train", "--recipe", "cpu-base", "--task", "kitting", "--variant", "dqrm", "--demos", "2", "--base", "4", "--batch-size", "8",
        "--batch-steps", &steps, "--eval-every", "4", "--eval-episodes", "1", "--checkpoint-every", "1",
        "--explore-buffer", "20", "--target-update-every", "5",
    ];
    let mut args: Vec<String> = args.map(String::from).to_vec();
    args.extend(["--runs-dir".into(), s(runs).into()]);
    args
}

/// Both Q maps of a checkpoint's networks on a fixed input, bit for bit:
/// what "the same weights" means (a record's bytes also carry burn's
/// parameter ids, which are drawn anew in every process).
fn q_maps(checkpoint: &Path) -> Vec<u32> {
    use burn::prelude::*;
    let meta = std::fs::read_to_string(checkpoint.join("checkpoint.json")).expect("a description");
    let meta = CheckpointMeta::from_json(&meta).expect("it loads");
    let device = Device::flex();
    let net = meta.load(&std::fs::read(checkpoint.join("model.bpk")).expect("weights"), &device).expect("loads");
    let (c, res) = (meta.input.channels(), meta.input.resolution);
    let x: Vec<f32> = (0..c * res.pixels()).map(|i| ((i * 7919) % 113) as f32 / 113.0).collect();
    let x = Tensor::<4>::from_data(TensorData::new(x, [1, c, res.height as usize, res.width as usize]), &device);
    let (pick, place) = net.forward(x);
    let floats = |t: Tensor<3>| t.into_data().try_into_vec::<f32>().expect("f32");
    floats(pick).into_iter().chain(floats(place)).map(f32::to_bits).collect()
}

fn only_run(runs: &Path) -> Option<PathBuf> {
    std::fs::read_dir(runs).ok()?.flatten().map(|e| e.path()).find(|p| p.join("config.json").is_file())
}

/// What a kill left on disk, checked: every file loads or is absent.
/// Returns the problems found.
fn check_run_files(run: &Path) -> Vec<String> {
    let mut problems = vec![];
    let text = std::fs::read_to_string(run.join("config.json")).unwrap_or_default();
    if serde_json::from_str::<serde_json::Value>(&text).is_err() {
        problems.push("config.json does not load".into());
    }
    if let Ok(text) = std::fs::read_to_string(run.join("metrics.jsonl")) {
        // A line being appended when the kill came may be cut; every
        // complete line loads.
        let complete = text.rsplit_once('\n').map_or("", |(lines, _)| lines);
        for line in complete.lines().filter(|l| MetricRecord::from_json_line(l).is_err()) {
            problems.push(format!("a metrics line does not load: {line}"));
        }
    }
    let checkpoints = run.join("checkpoints");
    for entry in std::fs::read_dir(&checkpoints).into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue; // a save in progress, never published
        }
        let dir = entry.path();
        let meta =
            std::fs::read_to_string(dir.join("checkpoint.json")).ok().and_then(|t| CheckpointMeta::from_json(&t).ok());
        let weights = std::fs::read(dir.join("model.bpk")).unwrap_or_default();
        match meta {
            Some(meta) if weights_hash(&weights) == meta.weights_hash && dir.join("optimizer.bpk").is_file() => {}
            _ => problems.push(format!("checkpoint {name} is published but incomplete")),
        }
    }
    if let Ok(latest) = std::fs::read_to_string(run.join("latest")) {
        if !checkpoints.join(latest.trim()).join("checkpoint.json").is_file() {
            problems.push(format!("latest names {latest:?}, which is not there"));
        }
    }
    problems
}

#[test]
fn training_killed_at_random_moments_resumes_to_the_uninterrupted_result() {
    let dir = tmp_dir("rel-kill-train");
    let (whole_runs, cut_runs) = (dir.join("whole"), dir.join("cut"));
    let t = Instant::now();
    let out = trainer().args(fault_args(&whole_runs)).output().expect("train");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let whole_s = t.elapsed().as_secs_f64();
    let whole = only_run(&whole_runs).expect("the whole run");
    let kills = size(3, 20);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20261217);
    let (mut problems, mut fresh_starts, mut resumes) = (vec![], 0, 0);
    for k in 0..kills {
        let args = match only_run(&cut_runs) {
            Some(run) if run.join("latest").is_file() => {
                resumes += 1;
                vec!["train".to_string(), "--resume".into(), s(&run).into()]
            }
            other => {
                // Killed before its first checkpoint: nothing to resume, so
                // it starts again, as a user would start it.
                if let Some(run) = other {
                    std::fs::remove_dir_all(run).expect("remove");
                }
                fresh_starts += 1;
                fault_args(&cut_runs)
            }
        };
        let mut child = trainer()
            .args(&args)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("train");
        let delay = Duration::from_secs_f64(rng.random_range(0.05..1.0) * whole_s);
        std::thread::sleep(delay);
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        if let Some(run) = only_run(&cut_runs) {
            problems.extend(check_run_files(&run).into_iter().map(|p| format!("kill {k} at {delay:.2?}: {p}")));
        }
    }
    // The last resume runs to the end.
    let run = only_run(&cut_runs).filter(|r| r.join("latest").is_file());
    let out = match &run {
        Some(run) => trainer().args(["train", "--resume", s(run)]).output().expect("resume"),
        None => trainer().args(fault_args(&cut_runs)).output().expect("train"),
    };
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let cut = only_run(&cut_runs).expect("the cut run");
    let same_metrics = deterministic_metrics(&cut) == deterministic_metrics(&whole);
    let final_q = |run: &Path| q_maps(&run.join(format!("checkpoints/step-{FAULT_STEPS}")));
    let same_weights = final_q(&cut) == final_q(&whole);
    figure(
        "kill_training",
        json!({ "kills": kills, "resumes": resumes, "fresh_starts": fresh_starts, "problems": problems.len(),
                "same_final_metrics": same_metrics, "same_final_weights": same_weights, "run_seconds": whole_s }),
    );
    assert!(problems.is_empty(), "{problems:#?}");
    assert!(same_metrics && same_weights, "the killed and resumed run ends as the uninterrupted one");
}

#[test]
fn the_server_killed_during_uploads_leaves_only_complete_demonstrations() {
    let dir = tmp_dir("rel-kill-server");
    let uploads = oracle_uploads(8);
    let bodies: Vec<Vec<u8>> = uploads.iter().map(to_json).collect();
    let expected: Vec<Vec<u8>> = uploads
        .iter()
        .map(|u| to_jsonl([&record(u, PhysicsConfig::default()).expect("replays")]).into_bytes())
        .collect();
    let kills = size(3, 20);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let (mut incomplete, mut answered) = (vec![], 0usize);
    for k in 0..kills {
        let mut server = serve(&dir, None);
        let url = server.url("/api/demos");
        let stop = AtomicBool::new(false);
        let count = std::sync::atomic::AtomicUsize::new(0);
        std::thread::scope(|scope| {
            for (i, _) in bodies.iter().enumerate() {
                let (url, stop, count, bodies) = (&url, &stop, &count, &bodies);
                scope.spawn(move || {
                    let agent = agent();
                    let mut j = i;
                    while !stop.load(Ordering::SeqCst) {
                        let body = &bodies[j % bodies.len()][..];
                        let sent = agent.post(url).header("content-type", "application/json").send(body);
                        if sent.is_err() {
                            break; // the server is gone
                        }
                        count.fetch_add(1, Ordering::SeqCst);
                        j += 1;
                    }
                });
            }
            std::thread::sleep(Duration::from_millis(rng.random_range(100..1500)));
            let _ = server.child.kill();
            let _ = server.child.wait();
            stop.store(true, Ordering::SeqCst);
        });
        answered += count.load(Ordering::SeqCst);
        for entry in std::fs::read_dir(dir.join("demos")).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.extension().is_some_and(|e| e == "jsonl") {
                let bytes = std::fs::read(&path).unwrap_or_default();
                let parses = std::str::from_utf8(&bytes).is_ok_and(|t| parse_jsonl(t).is_ok());
                if !parses || !expected.contains(&bytes) {
                    incomplete.push(format!("kill {k}: {}", path.display()));
                }
            }
        }
    }
    let stored = std::fs::read_dir(dir.join("demos"))
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "jsonl"))
        .count();
    figure(
        "kill_server",
        json!({ "kills": kills, "answered_uploads": answered, "stored_files": stored, "incomplete": incomplete.len() }),
    );
    assert!(incomplete.is_empty(), "{incomplete:#?}");
}
