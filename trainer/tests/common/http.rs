//! The HTTP side of the trainer's integration tests: the real `trainer
//! serve` / `trainer train --serve` on an ephemeral port, a client that
//! keeps every status, raw TCP for requests a client would tidy up, and
//! oracle demonstrations to upload.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use dqrm_shared::api::*;
use dqrm_shared::camera::Resolution;
use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::{rollout, Source};
use dqrm_shared::task::{OracleOrder, TaskKind};
use serde::de::DeserializeOwned;

pub fn s(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

/// Generous bound on anything the tests wait for; the waits poll, so a
/// fast machine never sleeps it out.
pub const PATIENCE: Duration = Duration::from_secs(600);

pub fn tmp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dqrm-server-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

pub fn trainer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_trainer"))
}

/// A running `trainer serve` or `trainer train --serve`, killed on drop.
pub struct Served {
    pub child: Child,
    pub base: String,
    pub stdout: Receiver<String>,
    pub stderr_log: PathBuf,
}

impl Served {
    /// Starts `trainer <args> --bind 127.0.0.1:0` and reads the address it
    /// prints.
    pub fn start(dir: &Path, args: &[&str]) -> Self {
        Self::start_at(dir, args, "127.0.0.1:0")
    }

    /// The same at `bind` (a server bound beyond loopback is reached on
    /// 127.0.0.1).
    pub fn start_at(dir: &Path, args: &[&str], bind: &str) -> Self {
        static STARTED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = STARTED.fetch_add(1, Ordering::Relaxed);
        let stderr_log = dir.join(format!("stderr-{}-{n}.log", args[0]));
        let mut child = trainer()
            .args(args)
            .args(["--bind", bind])
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr_log).expect("stderr log"))
            .spawn()
            .expect("the trainer starts");
        let (tx, stdout) = channel();
        let pipe = child.stdout.take().expect("piped stdout");
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let mut served = Self { child, base: String::new(), stdout, stderr_log };
        let line = served.wait_for_line("listening on http://");
        served.base = line.trim_start_matches("listening on ").replace("://0.0.0.0:", "://127.0.0.1:");
        served
    }

    pub fn wait_for_line(&mut self, prefix: &str) -> String {
        let deadline = Instant::now() + PATIENCE;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.stdout.recv_timeout(left) {
                Ok(line) if line.starts_with(prefix) => return line,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        panic!("no line {prefix:?} on stdout; stderr:\n{}", self.stderr());
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr_log).unwrap_or_default()
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    pub fn addr(&self) -> &str {
        self.base.trim_start_matches("http://")
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(120)))
        .build()
        .into()
}

pub struct Reply {
    pub status: u16,
    pub headers: ureq::http::HeaderMap,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn of(response: Result<ureq::http::Response<ureq::Body>, ureq::Error>) -> Self {
        let response = response.expect("the server answers");
        let status = response.status().as_u16();
        let headers = response.headers().clone();
        let body = response.into_body().with_config().limit(64 << 20).read_to_vec().expect("a whole body");
        Self { status, headers, body }
    }

    pub fn json<T: DeserializeOwned>(&self) -> T {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("status {}: {e}: {}", self.status, String::from_utf8_lossy(&self.body)))
    }

    pub fn ok<T: DeserializeOwned>(&self) -> T {
        assert_eq!(self.status, 200, "{}", String::from_utf8_lossy(&self.body));
        self.json()
    }

    pub fn header(&self, name: &str) -> &str {
        self.headers.get(name).and_then(|v| v.to_str().ok()).unwrap_or("")
    }

    /// Asserts a JSON error with this status, code and detail.
    pub fn assert_error(&self, status: u16, code: ErrorCode, detail: &str) {
        let text = String::from_utf8_lossy(&self.body);
        assert_eq!(self.status, status, "{text}");
        assert_eq!(self.header("content-type"), "application/json", "{text}");
        let error: ApiError = self.json();
        assert_eq!(error.error, code, "{text}");
        assert!(error.detail.contains(detail), "{detail:?} not in {:?}", error.detail);
    }
}

pub fn get(url: &str) -> Reply {
    Reply::of(agent().get(url).call())
}

pub fn post_json(url: &str, body: &[u8], token: Option<&str>) -> Reply {
    let mut request = agent().post(url).header("content-type", "application/json");
    if let Some(token) = token {
        request = request.header("authorization", format!("Bearer {token}"));
    }
    Reply::of(request.send(body))
}

/// Sends bytes as they are and reads to the end (the request says
/// `Connection: close`): status and body.
pub fn raw(addr: &str, request: &[u8]) -> (u16, String) {
    let mut stream = TcpStream::connect(addr).expect("connects");
    stream.set_read_timeout(Some(Duration::from_secs(60))).expect("timeout");
    stream.write_all(request).expect("sends");
    let mut reply = vec![];
    stream.read_to_end(&mut reply).expect("reads the reply");
    let text = String::from_utf8_lossy(&reply).into_owned();
    let status = text.split(' ').nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let body = text.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default();
    (status, body)
}

pub fn raw_get(addr: &str, path: &str) -> (u16, String) {
    raw(addr, format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n").as_bytes())
}

/// An oracle stacking demonstration at the CPU preset's 64×32, as the
/// browser would upload it.
pub fn oracle_upload(seed: u64) -> Option<DemoUpload> {
    let config = EnvConfig::paper(TaskKind::Stack).with_resolution(Resolution::SMALL);
    let mut env = Env::new(config, seed);
    let mut oracle = dqrm_shared::oracle::oracle(TaskKind::Stack, OracleOrder::Fixed, seed);
    let episode = rollout(&mut env, oracle.as_mut(), seed, Source::Oracle { order: OracleOrder::Fixed });
    episode.success.then(|| DemoUpload {
        task: episode.task,
        seed,
        resolution: episode.resolution,
        horizon: episode.horizon,
        place: episode.place,
        actions: episode.actions().collect(),
    })
}

pub fn oracle_uploads(n: usize) -> Vec<DemoUpload> {
    let uploads: Vec<_> = (0..2 * n as u64 + 10).filter_map(oracle_upload).take(n).collect();
    assert_eq!(uploads.len(), n, "the oracle solves enough seeds");
    uploads
}

pub fn to_json(upload: &DemoUpload) -> Vec<u8> {
    serde_json::to_vec(upload).expect("serialises")
}

pub fn serve(dir: &Path, token: Option<&str>) -> Served {
    let (runs, demos, web) = (dir.join("runs"), dir.join("demos"), dir.join("web"));
    let mut args = vec!["serve", "--runs-dir", s(&runs), "--demos-dir", s(&demos), "--web-dir", s(&web)];
    if let Some(token) = token {
        args.extend(["--token", token]);
    }
    Served::start(dir, &args)
}

/// Posts until stored, waiting `Retry-After` on a busy answer; returns the
/// reply and how many times it was told to wait.
pub fn upload_until_stored(url: &str, body: &[u8]) -> (Reply, usize) {
    let mut busy = 0;
    loop {
        let reply = post_json(url, body, None);
        if reply.status != 503 {
            return (reply, busy);
        }
        busy += 1;
        let wait = reply.header("retry-after").parse().unwrap_or(1);
        std::thread::sleep(Duration::from_secs(wait));
    }
}

/// A copy of the shipped default stacking run under `dir/runs`; its name.
pub fn shipped_run(dir: &Path) -> String {
    let name = "stack__dqrm__0__default";
    let from = Path::new(env!("CARGO_MANIFEST_DIR")).join("../static/runs").join(name);
    std::fs::create_dir_all(dir.join("runs")).expect("runs");
    let copied = Command::new("cp").arg("-r").arg(&from).arg(dir.join("runs").join(name)).status();
    assert!(copied.expect("cp").success());
    name.to_string()
}
