//! A small W3C WebDriver client for the browser tests (over 400 lines on
//! purpose: the one place that speaks the protocol, each command a short
//! method): it starts Debian's
//! `chromedriver`, which starts a headless Chromium, and speaks the W3C
//! protocol to it over HTTP with `ureq`. Only what the tests need: navigate,
//! find elements, run scripts, wait on conditions, click (also at a point of
//! an element), type, choose `<select>` options, read attributes and text,
//! take screenshots and read the console.
//!
//! Everything is blocking and generous with time: the CI machine has two
//! slow cores and WebGL runs in software (SwiftShader).

use std::io::{Cursor, Read as _};
use std::net::TcpListener;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Context as _, Result};
use serde_json::{json, Value};

/// Where Debian's `chromium-driver` package puts the driver; `CHROMEDRIVER`
/// overrides it.
pub const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
/// Where Debian's `chromium` package puts the browser; `CHROMIUM` overrides
/// it.
pub const CHROMIUM: &str = "/usr/bin/chromium";
/// The W3C key under which an element reference travels in JSON.
pub const ELEMENT_KEY: &str = "element-6066-11e4-a52e-4f735466cecf";
/// How long one WebDriver command may take (a page load, a script).
pub const COMMAND_TIMEOUT: Duration = Duration::from_secs(180);
/// How long the driver and the browser may take to start.
pub const START_TIMEOUT: Duration = Duration::from_secs(120);
/// How often the `wait_*` methods poll.
const POLL: Duration = Duration::from_millis(100);

/// The browser's command-line switches: headless, quiet (no network calls
/// of its own), software WebGL, a fixed window and a fresh profile.
const CHROMIUM_ARGS: &[&str] = &[
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--window-size=1400,1000",
];

/// A reference to an element of the current page, as the driver names it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ElementId(pub String);

impl ElementId {
    /// The element as a script argument: `execute(js, &[el.to_json()])`
    /// makes `arguments[0]` the DOM element.
    pub fn to_json(&self) -> Value {
        json!({ ELEMENT_KEY: self.0 })
    }
}

/// An element's box in CSS pixels, relative to the document (`x`, `y`) as
/// `GET /element/{id}/rect` reports it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub x: f64,
    pub y: f64,
    pub width: f64,
    pub height: f64,
}

/// A headless Chromium under `chromedriver`, with one session. Dropping it
/// ends the session, kills the driver and everything it started, and
/// deletes the browser profile.
pub struct Browser {
    agent: ureq::Agent,
    /// `http://127.0.0.1:<port>`.
    driver_url: String,
    /// `<driver_url>/session/<id>`.
    session_url: Option<String>,
    driver: Child,
    /// The profile and the driver's log.
    dir: PathBuf,
    /// The console's entries read so far (the driver hands each out once).
    console: Mutex<Vec<String>>,
}

impl Browser {
    /// Starts `chromedriver` on a free loopback port and opens a session
    /// with a headless Chromium.
    pub fn start() -> Result<Self> {
        let chromedriver = program("CHROMEDRIVER", CHROMEDRIVER, "chromium-driver")?;
        let chromium = program("CHROMIUM", CHROMIUM, "chromium")?;
        let dir = fresh_dir()?;
        let port = free_port()?;
        let log = std::fs::File::create(dir.join("chromedriver.log")).context("creating the chromedriver log")?;
        let driver = Command::new(&chromedriver)
            .arg(format!("--port={port}"))
            .stdin(Stdio::null())
            .stdout(log.try_clone().context("cloning the log handle")?)
            .stderr(log)
            // Its own process group, so that dropping the browser can end
            // chromedriver and every Chromium process in one go.
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting {}", chromedriver.display()))?;
        let agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(COMMAND_TIMEOUT))
            .build()
            .into();
        let mut browser = Self {
            agent,
            driver_url: format!("http://127.0.0.1:{port}"),
            session_url: None,
            driver,
            dir,
            console: Mutex::default(),
        };
        browser.wait_for_driver()?;
        browser.open_session(&chromium)?;
        Ok(browser)
    }

    /// Polls `GET /status` until the driver says it is ready.
    fn wait_for_driver(&mut self) -> Result<()> {
        let deadline = Instant::now() + START_TIMEOUT;
        loop {
            if let Some(status) = self.driver.try_wait().context("checking on chromedriver")? {
                bail!("chromedriver exited ({status}) before it was ready; its log:\n{}", self.driver_log());
            }
            let ready = self.raw("GET", "/status", None).ok().and_then(|v| v["ready"].as_bool());
            if ready == Some(true) {
                return Ok(());
            }
            if Instant::now() > deadline {
                bail!("chromedriver was not ready after {START_TIMEOUT:?}; its log:\n{}", self.driver_log());
            }
            std::thread::sleep(POLL);
        }
    }

    /// `POST /session` with the headless Chromium's options.
    fn open_session(&mut self, chromium: &Path) -> Result<()> {
        let mut args: Vec<String> = CHROMIUM_ARGS.iter().map(|s| s.to_string()).collect();
        args.push(format!("--user-data-dir={}", self.dir.join("profile").display()));
        let ms = |d: Duration| d.as_millis() as u64;
        let capabilities = json!({ "capabilities": { "alwaysMatch": {
            "browserName": "chrome",
            "pageLoadStrategy": "normal",
            "unhandledPromptBehavior": "dismiss and notify",
            "timeouts": { "implicit": 0, "pageLoad": ms(COMMAND_TIMEOUT / 2), "script": ms(COMMAND_TIMEOUT / 2) },
            "goog:loggingPrefs": { "browser": "ALL" },
            "goog:chromeOptions": { "binary": chromium, "args": args },
        }}});
        let value = self.raw("POST", "/session", Some(&capabilities)).map_err(|e| {
            anyhow!(
                "could not start Chromium ({}): {e:#}\nIs the `chromium` package installed (scripts/test.sh \
                 installs it)? The driver's log:\n{}",
                chromium.display(),
                self.driver_log()
            )
        })?;
        let id = value["sessionId"].as_str().ok_or_else(|| anyhow!("POST /session gave no sessionId: {value}"))?;
        self.session_url = Some(format!("{}/session/{id}", self.driver_url));
        Ok(())
    }

    /// The driver's log so far (for error messages).
    pub fn driver_log(&self) -> String {
        std::fs::read_to_string(self.dir.join("chromedriver.log")).unwrap_or_default()
    }

    /// Sends one command to the driver (`path` from its root) and returns
    /// the reply's `value`, or the driver's error.
    fn raw(&self, method: &str, path: &str, body: Option<&Value>) -> Result<Value> {
        let url = format!("{}{path}", self.driver_url);
        let reply = match (method, body) {
            ("GET", _) => self.agent.get(&url).call(),
            ("DELETE", _) => self.agent.delete(&url).call(),
            (_, body) => self
                .agent
                .post(&url)
                .content_type("application/json")
                .send(serde_json::to_vec(body.unwrap_or(&json!({})))?.as_slice()),
        };
        let reply = reply.with_context(|| format!("{method} {path}: chromedriver did not answer"))?;
        let status = reply.status().as_u16();
        let mut bytes = Vec::new();
        reply
            .into_body()
            .with_config()
            .limit(256 << 20)
            .reader()
            .read_to_end(&mut bytes)
            .with_context(|| format!("{method} {path}: reading the reply"))?;
        let mut reply: Value = serde_json::from_slice(&bytes).with_context(|| {
            format!("{method} {path}: status {status}, not JSON: {}", String::from_utf8_lossy(&bytes))
        })?;
        let value = reply["value"].take();
        if status != 200 || value.get("error").is_some_and(Value::is_string) {
            let error = value["error"].as_str().unwrap_or("unknown error");
            let message = value["message"].as_str().unwrap_or_default();
            bail!("{method} {path}: {error} (status {status}): {message}");
        }
        Ok(value)
    }

    /// Sends one command of this session (`path` from the session's URL).
    fn command(&self, method: &str, path: &str, body: Option<&Value>) -> Result<Value> {
        let session = self.session_url.as_deref().ok_or_else(|| anyhow!("no session"))?;
        let session = session.trim_start_matches(&self.driver_url);
        self.raw(method, &format!("{session}{path}"), body)
    }

    /// Opens `url` and waits for its `load` event.
    pub fn goto(&self, url: &str) -> Result<()> {
        self.command("POST", "/url", Some(&json!({ "url": url }))).with_context(|| format!("opening {url}"))?;
        Ok(())
    }

    /// The page's URL now.
    pub fn current_url(&self) -> Result<String> {
        let value = self.command("GET", "/url", None)?;
        Ok(value.as_str().unwrap_or_default().to_string())
    }

    /// The first element matching the CSS selector `css`, now.
    pub fn find(&self, css: &str) -> Result<ElementId> {
        let value = self
            .command("POST", "/element", Some(&json!({ "using": "css selector", "value": css })))
            .with_context(|| format!("no element matches {css:?}"))?;
        element_id(&value).ok_or_else(|| anyhow!("finding {css:?}: no element reference in {value}"))
    }

    /// Every element matching `css`, now (maybe none).
    pub fn find_all(&self, css: &str) -> Result<Vec<ElementId>> {
        let value = self.command("POST", "/elements", Some(&json!({ "using": "css selector", "value": css })))?;
        let list = value.as_array().ok_or_else(|| anyhow!("finding {css:?}: not a list: {value}"))?;
        list.iter().map(|v| element_id(v).ok_or_else(|| anyhow!("finding {css:?}: not an element: {v}"))).collect()
    }

    /// The first element matching `css`, once there is one.
    pub fn wait_for(&self, css: &str, timeout: Duration) -> Result<ElementId> {
        let deadline = Instant::now() + timeout;
        loop {
            match self.find(css) {
                Ok(element) => return Ok(element),
                Err(e) if Instant::now() > deadline => {
                    return Err(e.context(format!("waited {timeout:?} for {css:?}{}", self.log_tail())))
                }
                Err(_) => std::thread::sleep(POLL),
            }
        }
    }

    /// Runs `js` (a function body: it can read `arguments` and `return` a
    /// value) in the page and returns what it returned, as JSON. Elements
    /// go in as [`ElementId::to_json`] and come back as such objects.
    pub fn execute(&self, js: &str, args: &[Value]) -> Result<Value> {
        self.command("POST", "/execute/sync", Some(&json!({ "script": js, "args": args })))
            .with_context(|| format!("running script `{}`", abbreviate(js)))
    }

    /// Polls `js` (a function body that `return`s a boolean, as in
    /// [`Browser::execute`]) until it returns `true`. Script errors while
    /// waiting count as `false` (the page may be between states); the
    /// timeout's error names the condition, its last answer and the end of
    /// the console.
    pub fn wait_until(&self, js: &str, timeout: Duration) -> Result<()> {
        self.wait_until_with(js, &[], timeout)
    }

    /// [`Browser::wait_until`] with script arguments.
    pub fn wait_until_with(&self, js: &str, args: &[Value], timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        loop {
            let last = match self.execute(js, args) {
                Ok(Value::Bool(true)) => return Ok(()),
                Ok(other) => format!("it returned {other}"),
                Err(e) => format!("it failed: {e:#}"),
            };
            if Instant::now() > deadline {
                bail!("waited {timeout:?} for `{js}`, but {last}{}", self.log_tail());
            }
            std::thread::sleep(POLL);
        }
    }

    /// Clicks the centre of `element` (scrolling it into view), as a
    /// person would.
    pub fn click(&self, element: &ElementId) -> Result<()> {
        self.command("POST", &format!("/element/{}/click", element.0), Some(&json!({})))?;
        Ok(())
    }

    /// Clicks `element` at `(x, y)` CSS pixels from its top-left corner,
    /// with a real mouse (W3C actions): move, press, release. The point
    /// must lie inside the element.
    pub fn click_at(&self, element: &ElementId, x: f64, y: f64) -> Result<()> {
        let (dx, dy) = self.offset_from_centre(element, x, y)?;
        let origin = element.to_json();
        let actions = json!({ "actions": [{
            "type": "pointer",
            "id": "mouse",
            "parameters": { "pointerType": "mouse" },
            "actions": [
                { "type": "pointerMove", "duration": 0, "origin": origin, "x": dx, "y": dy },
                { "type": "pointerDown", "button": 0 },
                { "type": "pointerUp", "button": 0 },
            ],
        }]});
        self.command("POST", "/actions", Some(&actions)).with_context(|| format!("clicking at ({x}, {y})"))?;
        Ok(())
    }

    /// Scrolls `element` into view and turns a point given from its
    /// top-left corner into the offset from its in-view centre point, the
    /// origin of a W3C pointer move relative to an element: the centre of
    /// its first client rectangle clipped to the viewport, floored.
    fn offset_from_centre(&self, element: &ElementId, x: f64, y: f64) -> Result<(i64, i64)> {
        const JS: &str = "const el = arguments[0];
            el.scrollIntoView({ block: 'nearest', inline: 'nearest' });
            const r = el.getClientRects()[0];
            if (!r) return null;
            const vw = document.documentElement.clientWidth, vh = document.documentElement.clientHeight;
            return { left: r.left, top: r.top, width: r.width, height: r.height,
                     cx: Math.floor((Math.max(r.left, 0) + Math.min(r.right, vw)) / 2),
                     cy: Math.floor((Math.max(r.top, 0) + Math.min(r.bottom, vh)) / 2) };";
        let r = self.execute(JS, &[element.to_json()])?;
        let num = |k: &str| r[k].as_f64().ok_or_else(|| anyhow!("the element has no box (is it displayed?): {r}"));
        let (left, top, width, height) = (num("left")?, num("top")?, num("width")?, num("height")?);
        if !(0.0..width).contains(&x) || !(0.0..height).contains(&y) {
            bail!("({x}, {y}) is outside the element's {width}×{height} CSS pixels");
        }
        // Mouse positions land on whole pixels: aim at the pixel holding
        // the point.
        let dx = (left + x).floor() - num("cx")?;
        let dy = (top + y).floor() - num("cy")?;
        Ok((dx as i64, dy as i64))
    }

    /// The element's box from `GET /element/{id}/rect`.
    pub fn rect(&self, element: &ElementId) -> Result<Rect> {
        let r = self.command("GET", &format!("/element/{}/rect", element.0), None)?;
        let num = |k: &str| r[k].as_f64().ok_or_else(|| anyhow!("rect without {k}: {r}"));
        Ok(Rect { x: num("x")?, y: num("y")?, width: num("width")?, height: num("height")? })
    }

    /// Types `text` into `element` (an input) as key presses.
    pub fn send_keys(&self, element: &ElementId, text: &str) -> Result<()> {
        self.command("POST", &format!("/element/{}/value", element.0), Some(&json!({ "text": text })))?;
        Ok(())
    }

    /// Empties an input.
    pub fn clear(&self, element: &ElementId) -> Result<()> {
        self.command("POST", &format!("/element/{}/clear", element.0), Some(&json!({})))?;
        Ok(())
    }

    /// The attribute `name` of `element` (`None` when it has none).
    pub fn attr(&self, element: &ElementId, name: &str) -> Result<Option<String>> {
        let value = self.command("GET", &format!("/element/{}/attribute/{name}", element.0), None)?;
        Ok(value.as_str().map(str::to_string))
    }

    /// The element's rendered text (empty when it is hidden).
    pub fn text(&self, element: &ElementId) -> Result<String> {
        let value = self.command("GET", &format!("/element/{}/text", element.0), None)?;
        Ok(value.as_str().unwrap_or_default().to_string())
    }

    /// Chooses the option of the `<select>` matching `css` whose value is
    /// `value`, and fires `input` and `change` as a person's choice would.
    /// Fails, listing the options there are, when none has that value.
    pub fn select_value(&self, css: &str, value: &str) -> Result<()> {
        const JS: &str = "const [css, value] = arguments;
            const select = document.querySelector(css);
            if (!select) return { error: 'no element matches ' + css };
            const values = Array.from(select.options || [], o => o.value);
            if (!values.includes(value)) return { error: 'no option ' + JSON.stringify(value) + ', only ' + JSON.stringify(values) };
            select.value = value;
            select.dispatchEvent(new Event('input', { bubbles: true }));
            select.dispatchEvent(new Event('change', { bubbles: true }));
            return { ok: true };";
        let reply = self.execute(JS, &[json!(css), json!(value)])?;
        match reply["error"].as_str() {
            Some(error) => bail!("choosing {value:?} in {css:?}: {error}"),
            None => Ok(()),
        }
    }

    /// A PNG of `element` as it is drawn now (scrolled into view).
    pub fn screenshot_element(&self, element: &ElementId) -> Result<Vec<u8>> {
        let value = self.command("GET", &format!("/element/{}/screenshot", element.0), None)?;
        decode_screenshot(&value)
    }

    /// A PNG of the viewport.
    pub fn screenshot(&self) -> Result<Vec<u8>> {
        let value = self.command("GET", "/screenshot", None)?;
        decode_screenshot(&value)
    }

    /// The browser console's entries since the session started (Chromium's
    /// `goog:loggingPrefs`), as `LEVEL message` lines; script errors and
    /// failed requests show up as `SEVERE`.
    pub fn console(&self) -> Result<Vec<String>> {
        let value = self.command("POST", "/se/log", Some(&json!({ "type": "browser" })))?;
        let entries = value.as_array().cloned().unwrap_or_default();
        let mut console = self.console.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        console.extend(
            entries.iter().map(|e| {
                format!("{} {}", e["level"].as_str().unwrap_or("?"), e["message"].as_str().unwrap_or_default())
            }),
        );
        Ok(console.clone())
    }

    /// The console's `SEVERE` entries (errors) since the session started.
    pub fn console_errors(&self) -> Result<Vec<String>> {
        Ok(self.console()?.into_iter().filter(|l| l.starts_with("SEVERE")).collect())
    }

    /// The end of the console, for the end of an error message (best
    /// effort; empty when there is nothing).
    fn log_tail(&self) -> String {
        match self.console() {
            Ok(lines) if !lines.is_empty() => {
                let tail = &lines[lines.len().saturating_sub(20)..];
                format!("\nbrowser console (last {}):\n  {}", tail.len(), tail.join("\n  "))
            }
            _ => String::new(),
        }
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        if let Some(session) = &self.session_url {
            // Closes Chromium; quick, but bounded in case it hangs.
            let _ = self.agent.delete(session).config().timeout_global(Some(Duration::from_secs(20))).build().call();
        }
        // chromedriver and what it started share its process group.
        let _ = Command::new("kill").args(["-KILL", "--", &format!("-{}", self.driver.id())]).status();
        let _ = self.driver.kill();
        let _ = self.driver.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The program at `default`, or at the path in the environment variable
/// `var`; an error that says how to install it (Debian's `package`) when it
/// is not there.
fn program(var: &str, default: &str, package: &str) -> Result<PathBuf> {
    let path = std::env::var_os(var).map(PathBuf::from).unwrap_or_else(|| PathBuf::from(default));
    if path.exists() {
        return Ok(path);
    }
    bail!(
        "{} not found: scripts/test.sh installs Debian's {package} (apt-get install {package}); or set {var} \
         to where it is",
        path.display()
    )
}

/// A fresh, empty directory for one browser's profile and log.
fn fresh_dir() -> Result<PathBuf> {
    static N: AtomicUsize = AtomicUsize::new(0);
    let nanos = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.subsec_nanos()).unwrap_or_default();
    let name = format!("dqrm-webdriver-{}-{}-{nanos}", std::process::id(), N.fetch_add(1, Ordering::Relaxed));
    let dir = std::env::temp_dir().join(name);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

/// A loopback port nobody listens on right now.
fn free_port() -> Result<u16> {
    let listener = TcpListener::bind("127.0.0.1:0").context("finding a free port")?;
    Ok(listener.local_addr()?.port())
}

/// The element reference in a reply's value.
fn element_id(value: &Value) -> Option<ElementId> {
    value.get(ELEMENT_KEY)?.as_str().map(|s| ElementId(s.to_string()))
}

/// The PNG bytes of a screenshot reply (base64 text).
fn decode_screenshot(value: &Value) -> Result<Vec<u8>> {
    let text =
        value.as_str().ok_or_else(|| anyhow!("a screenshot that is not text: {}", abbreviate(&value.to_string())))?;
    base64_decode(text)
}

/// The first line of `s`, at most 80 characters, for messages.
fn abbreviate(s: &str) -> String {
    let line = s.trim().lines().next().unwrap_or_default();
    match line.char_indices().nth(80) {
        Some((i, _)) => format!("{}…", &line[..i]),
        None if s.trim().lines().count() > 1 => format!("{line}…"),
        None => line.to_string(),
    }
}

/// Decodes standard base64 (with or without padding; whitespace ignored).
pub fn base64_decode(text: &str) -> Result<Vec<u8>> {
    fn sextet(c: u8) -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    }
    let digits: Vec<u8> = text.bytes().filter(|c| !c.is_ascii_whitespace()).collect();
    let digits = digits.strip_suffix(b"==").or_else(|| digits.strip_suffix(b"=")).unwrap_or(&digits);
    let mut out = Vec::with_capacity(digits.len() * 3 / 4);
    for chunk in digits.chunks(4) {
        let mut n = 0u32;
        for &c in chunk {
            n = n << 6 | sextet(c).ok_or_else(|| anyhow!("not base64: byte {c:#04x}"))?;
        }
        match chunk.len() {
            4 => out.extend_from_slice(&n.to_be_bytes()[1..]),
            3 => out.extend_from_slice(&(n << 6).to_be_bytes()[1..3]),
            2 => out.push((n >> 4) as u8),
            _ => bail!("truncated base64 ({} digits)", digits.len()),
        }
    }
    Ok(out)
}

/// What a picture holds, to tell a drawn canvas from an empty one.
#[derive(Clone, Debug, PartialEq)]
pub struct PngStats {
    pub width: u32,
    pub height: u32,
    /// How many different RGBA colours appear.
    pub distinct_colours: usize,
    /// The standard deviation of each of R, G, B and A over all pixels
    /// (0–255 scale).
    pub channel_std: [f64; 4],
}

impl PngStats {
    /// At least `min_colours` colours and some spread in one channel: not a
    /// cleared or single-colour surface.
    pub fn is_varied(&self, min_colours: usize) -> bool {
        self.distinct_colours >= min_colours && self.channel_std.iter().any(|&s| s > 1.0)
    }
}

/// Decodes a PNG (any colour type and depth) and measures its colours.
pub fn png_stats(bytes: &[u8]) -> Result<PngStats> {
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().context("not a PNG")?;
    let size = reader.output_buffer_size().ok_or_else(|| anyhow!("PNG too large"))?;
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).context("decoding the PNG")?;
    let pixels = rgba_pixels(&buf[..info.buffer_size()], info.color_type, info.line_size, info.width as usize)?;
    let mut colours: Vec<u32> = pixels.iter().map(|p| u32::from_be_bytes(*p)).collect();
    colours.sort_unstable();
    colours.dedup();
    Ok(PngStats {
        width: info.width,
        height: info.height,
        distinct_colours: colours.len(),
        channel_std: std::array::from_fn(|c| std_dev(pixels.iter().map(|p| p[c] as f64))),
    })
}

/// Whether a PNG shows something: at least 16 colours and some spread.
/// Errors (not a PNG) count as blank.
pub fn png_is_not_blank(bytes: &[u8]) -> bool {
    png_stats(bytes).is_ok_and(|s| s.is_varied(16))
}

/// The pixels of 8-bit image rows as RGBA.
fn rgba_pixels(buf: &[u8], colour: png::ColorType, line_size: usize, width: usize) -> Result<Vec<[u8; 4]>> {
    let channels = match colour {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => bail!("an indexed PNG after expansion"),
    };
    let pixel = |p: &[u8]| match p {
        [g] => [*g, *g, *g, 255],
        [g, a] => [*g, *g, *g, *a],
        [r, g, b] => [*r, *g, *b, 255],
        [r, g, b, a] => [*r, *g, *b, *a],
        _ => [0; 4],
    };
    Ok(buf.chunks(line_size).flat_map(|row| row[..width * channels].chunks(channels).map(pixel)).collect())
}

/// The population standard deviation.
fn std_dev(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let (n, sum) = values.clone().fold((0.0, 0.0), |(n, s), v| (n + 1.0, s + v));
    if n == 0.0 {
        return 0.0;
    }
    let mean = sum / n;
    (values.map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips_known_strings() {
        for (plain, encoded) in [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foobar", "Zm9vYmFy")] {
            assert_eq!(base64_decode(encoded).expect("valid"), plain.as_bytes(), "{encoded}");
        }
        assert_eq!(base64_decode("/+8=").expect("valid"), [0xff, 0xef]);
        assert!(base64_decode("Zm9v!").is_err());
    }

    #[test]
    fn a_missing_program_says_how_to_install_it() {
        let err =
            program("DQRM_E2E_UNSET_VARIABLE", "/nonexistent/chromedriver", "chromium-driver").expect_err("not there");
        assert_eq!(
            err.to_string(),
            "/nonexistent/chromedriver not found: scripts/test.sh installs Debian's chromium-driver (apt-get \
             install chromium-driver); or set DQRM_E2E_UNSET_VARIABLE to where it is"
        );
        assert_eq!(program("DQRM_E2E_UNSET_VARIABLE", "/bin/sh", "dash").expect("there"), PathBuf::from("/bin/sh"));
    }

    #[test]
    fn abbreviate_keeps_one_short_line() {
        assert_eq!(abbreviate("return 1"), "return 1");
        assert_eq!(abbreviate("a\nb"), "a…");
        assert_eq!(abbreviate(&"x".repeat(100)).chars().count(), 81);
    }
}
