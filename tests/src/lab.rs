//! A real lab for browser tests and benchmarks: the shipped runs copied
//! into a temp folder, the debug `trainer serve` over them with the built
//! web app, on an ephemeral loopback port.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::workspace_root;

/// How long the server may take to say where it listens.
const START_PATIENCE: Duration = Duration::from_secs(60);

/// Cargo's target folder (`CARGO_TARGET_DIR` when set).
pub fn target_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(dir) => workspace_root().join(dir),
        None => workspace_root().join("target"),
    }
}

/// The debug `trainer` binary, which this package cannot depend on.
pub fn trainer_binary() -> PathBuf {
    let path = target_dir().join("debug/trainer");
    assert!(
        path.exists(),
        "{} is missing: build it with `cargo build -p dqrm-trainer` (scripts/test.sh builds it)",
        path.display()
    );
    path
}

/// The built web app's folder.
pub fn web_dist() -> PathBuf {
    let dist = workspace_root().join("web/dist");
    assert!(
        dist.join("index.html").exists(),
        "{} is missing: build the web app: (cd web && trunk build --release) — scripts/test.sh does this",
        dist.join("index.html").display()
    );
    dist
}

/// A fresh temp folder `name-<pid>` holding `runs/` (a copy of the shipped
/// runs) and an empty `demos/`.
pub fn lab_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    copy_dir(&workspace_root().join("static/runs"), &dir.join("runs"));
    std::fs::create_dir_all(dir.join("demos")).expect("create demos/");
    dir
}

/// Copies the folder `from` into a new folder `to`, recursively.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap_or_else(|e| panic!("create {}: {e}", to.display()));
    for entry in std::fs::read_dir(from).unwrap_or_else(|e| panic!("read {}: {e}", from.display())) {
        let entry = entry.expect("a folder entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("a file type").is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap_or_else(|e| panic!("copy to {}: {e}", target.display()));
        }
    }
}

/// A running `trainer serve`, killed on drop.
pub struct Served {
    child: Child,
    /// `http://127.0.0.1:<port>`.
    pub base: String,
    stderr_log: PathBuf,
}

impl Served {
    /// Starts `trainer serve` over `dir`'s runs and demonstrations and the
    /// built app on an ephemeral loopback port, and reads the address it
    /// prints.
    pub fn start(dir: &Path, web: &Path) -> Self {
        Self::run(dir, web, &["serve", "--bind", "127.0.0.1:0"])
    }

    /// Starts `trainer <args>` (`serve`, or `train --serve …`) over `dir`'s
    /// runs and demonstrations and the built app, and reads the address it
    /// prints; a server bound beyond loopback is reached on 127.0.0.1.
    pub fn run(dir: &Path, web: &Path, args: &[&str]) -> Self {
        let stderr_log = dir.join(format!("trainer-{}-stderr.log", args[0]));
        let mut child = Command::new(trainer_binary())
            .args(args)
            .arg("--runs-dir")
            .arg(dir.join("runs"))
            .arg("--demos-dir")
            .arg(dir.join("demos"))
            .arg("--web-dir")
            .arg(web)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr_log).expect("stderr log"))
            .spawn()
            .expect("the trainer starts");
        let stdout = lines_of(child.stdout.take().expect("piped stdout"));
        let mut served = Self { child, base: String::new(), stderr_log };
        let line = served.wait_for_line(&stdout, "listening on http://");
        served.base = line.trim_start_matches("listening on ").trim().replace("://0.0.0.0:", "://127.0.0.1:");
        served
    }

    fn wait_for_line(&self, stdout: &Receiver<String>, prefix: &str) -> String {
        let deadline = Instant::now() + START_PATIENCE;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match stdout.recv_timeout(left) {
                Ok(line) if line.starts_with(prefix) => return line,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        panic!("no line {prefix:?} on the trainer's stdout; stderr:\n{}", self.stderr());
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr_log).unwrap_or_default()
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// `GET path` as JSON, insisting on 200.
    pub fn get_json(&self, path: &str) -> Value {
        let url = self.url(path);
        let mut reply = ureq::get(&url).call().unwrap_or_else(|e| panic!("GET {url}: {e}"));
        let body = reply.body_mut().with_config().limit(64 << 20).read_to_vec().expect("a whole body");
        serde_json::from_slice(&body).unwrap_or_else(|e| panic!("GET {url}: {e}: {}", String::from_utf8_lossy(&body)))
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The lines a pipe carries, from a thread.
fn lines_of(pipe: impl std::io::Read + Send + 'static) -> Receiver<String> {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    rx
}

/// The built web app served as plain files, with no lab server behind it
/// (what `trunk serve` alone gives): every `/api/` request is answered
/// `502 Bad Gateway`, as by a proxy whose server is down. Stops on drop.
pub struct StaticSite {
    /// `http://127.0.0.1:<port>`.
    pub base: String,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl StaticSite {
    pub fn start(dist: &Path) -> Self {
        use std::sync::atomic::{AtomicBool, Ordering};
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind a loopback port");
        let base = format!("http://{}", listener.local_addr().expect("an address"));
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let (dist, flag) = (dist.to_path_buf(), stop.clone());
        std::thread::spawn(move || {
            for stream in listener.incoming().flatten() {
                if flag.load(Ordering::Relaxed) {
                    break;
                }
                let dist = dist.clone();
                std::thread::spawn(move || serve_file(stream, &dist));
            }
        });
        Self { base, stop }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }
}

impl Drop for StaticSite {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let _ = std::net::TcpStream::connect(self.base.trim_start_matches("http://"));
    }
}

/// Answers one request on `stream` from the files of `dist`.
fn serve_file(mut stream: std::net::TcpStream, dist: &Path) {
    use std::io::{Read, Write};
    let mut head = vec![];
    let mut byte = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") && head.len() < 16 << 10 {
        match stream.read(&mut byte) {
            Ok(1) => head.push(byte[0]),
            _ => return,
        }
    }
    let head = String::from_utf8_lossy(&head);
    let path = head.split_whitespace().nth(1).unwrap_or("/");
    let path = path.split(['?', '#']).next().unwrap_or("/");
    let (status, kind, body) = if path.starts_with("/api/") {
        ("502 Bad Gateway", "text/plain", b"no lab server behind this page".to_vec())
    } else {
        let rel = if path == "/" { "index.html" } else { path.trim_start_matches('/') };
        let file = dist.join(rel);
        match std::fs::read(&file) {
            Ok(bytes) if !rel.split('/').any(|p| p == ".." || p.is_empty()) => ("200 OK", content_type(rel), bytes),
            _ => ("404 Not Found", "text/plain", b"not found".to_vec()),
        }
    };
    let header = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let _ = stream.write_all(header.as_bytes()).and_then(|()| stream.write_all(&body));
}

fn content_type(path: &str) -> &'static str {
    match path.rsplit('.').next().unwrap_or("") {
        "html" => "text/html; charset=utf-8",
        "js" => "text/javascript",
        "wasm" => "application/wasm",
        "css" => "text/css",
        "json" | "jsonl" => "application/json",
        "svg" => "image/svg+xml",
        "png" => "image/png",
        _ => "application/octet-stream",
    }
}
