//! A browser page on a real lab, for the browser tests: the server
//! (`trainer serve`, or `trainer train --serve`), a headless Chromium on
//! its page, and the screenshot folder `target/e2e/`, with the waits and
//! reads the scenarios use. When a scenario panics, dropping it saves
//! `failure.png` and prints what the page and the server said.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde_json::json;

use crate::lab::{lab_dir, target_dir, web_dist, Served};
use crate::webdriver::{png_stats, Browser, PngStats};

/// The longest any one thing the page does may take (loading, a step, an
/// inference); the waits poll, so a fast machine never sleeps it out. The
/// CI machine has two slow cores and renders WebGL in software.
pub const PATIENCE: Duration = Duration::from_secs(60);
/// Fewer colours than this in a canvas's screenshot means it is blank.
pub const MIN_COLOURS: usize = 16;

/// Where the screenshots go.
pub fn artefacts_dir() -> PathBuf {
    let dir = target_dir().join("e2e");
    std::fs::create_dir_all(&dir).expect("create target/e2e");
    dir
}

/// The server, the browser on its page and the screenshot folder. When a
/// scenario panics, dropping it saves `failure.png` and prints what the
/// page and the server said.
pub struct Lab {
    pub browser: Browser,
    pub server: Served,
    pub artefacts: PathBuf,
    pub dir: PathBuf,
}

impl Lab {
    pub fn start() -> Self {
        let web = web_dist();
        let dir = lab_dir("dqrm-browser");
        let server = Served::start(&dir, &web);
        let browser = Browser::start().expect("a headless Chromium under chromedriver");
        Self { browser, server, artefacts: artefacts_dir(), dir }
    }

    /// Saves a screenshot of the viewport as `target/e2e/<name>.png`.
    pub fn save_page(&self, name: &str) {
        let png = self.browser.screenshot().expect("a page screenshot");
        self.save(name, &png);
    }

    pub fn save(&self, name: &str, png: &[u8]) {
        let path = self.artefacts.join(format!("{name}.png"));
        std::fs::write(&path, png).unwrap_or_else(|e| panic!("write {}: {e}", path.display()));
    }

    /// Screenshots the canvas `css`, saves it as `<name>.png`, and asserts
    /// it shows something.
    pub fn assert_canvas_drawn(&self, css: &str, name: &str) -> PngStats {
        let canvas = self.browser.find(css).expect("the canvas");
        let png = self.browser.screenshot_element(&canvas).expect("an element screenshot");
        self.save(name, &png);
        let stats = png_stats(&png).expect("the screenshot is a PNG");
        assert!(stats.is_varied(MIN_COLOURS), "{css} looks blank (see target/e2e/{name}.png): {stats:?}");
        stats
    }

    /// The trimmed `textContent` of `css` (`None` when there is no such
    /// element).
    pub fn text_of(&self, css: &str) -> Option<String> {
        let js = "const el = document.querySelector(arguments[0]); return el ? el.textContent.trim() : null;";
        self.browser.execute(js, &[json!(css)]).expect("read text").as_str().map(str::to_string)
    }

    /// The attribute `name` of `css` (`None` when either is missing).
    pub fn attr_of(&self, css: &str, name: &str) -> Option<String> {
        let js = "const el = document.querySelector(arguments[0]); return el ? el.getAttribute(arguments[1]) : null;";
        self.browser.execute(js, &[json!(css), json!(name)]).expect("read attribute").as_str().map(str::to_string)
    }

    /// Waits until the trimmed text of `css` is `want`.
    pub fn wait_text(&self, css: &str, want: &str, why: &str) {
        let js =
            "const el = document.querySelector(arguments[0]); return !!el && el.textContent.trim() === arguments[1];";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css), json!(want)], PATIENCE) {
            panic!("{why}: {css} should read {want:?} but reads {:?}: {e:#}", self.text_of(css));
        }
    }

    /// Waits until the attribute `name` of `css` is `want`.
    pub fn wait_attr(&self, css: &str, name: &str, want: &str, why: &str) {
        let js = "const el = document.querySelector(arguments[0]); return !!el && el.getAttribute(arguments[1]) === arguments[2];";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css), json!(name), json!(want)], PATIENCE) {
            panic!("{why}: {css}'s {name} should be {want:?} but is {:?}: {e:#}", self.attr_of(css, name));
        }
    }

    /// Waits until the attribute `name` of `css` is there and not empty,
    /// and returns it.
    pub fn wait_attr_set(&self, css: &str, name: &str, why: &str) -> String {
        let js = "const el = document.querySelector(arguments[0]); return !!el && !!el.getAttribute(arguments[1]);";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css), json!(name)], PATIENCE) {
            panic!("{why}: {css} has no {name}: {e:#}");
        }
        self.attr_of(css, name).expect("the attribute is set")
    }

    /// Waits until the input `css` holds a value, and returns it.
    pub fn wait_attr_value(&self, css: &str, why: &str) -> String {
        let js = "const el = document.querySelector(arguments[0]); return !!el && !!el.value;";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css)], PATIENCE) {
            panic!("{why}: {css} holds no value: {e:#}");
        }
        let js = "return document.querySelector(arguments[0]).value;";
        let value = self.browser.execute(js, &[json!(css)]).expect("read the value");
        value.as_str().expect("a string").to_string()
    }

    /// The values of the options of the `<select>` `css`.
    pub fn options(&self, css: &str) -> Vec<String> {
        let js =
            "const el = document.querySelector(arguments[0]); return el ? Array.from(el.options, o => o.value) : [];";
        let value = self.browser.execute(js, &[json!(css)]).expect("read options");
        serde_json::from_value(value).expect("a list of strings")
    }

    /// Waits until the `<select>` `css` offers a non-empty value, and
    /// returns its options.
    pub fn wait_options(&self, css: &str, why: &str) -> Vec<String> {
        let js = "const el = document.querySelector(arguments[0]); return !!el && Array.from(el.options).some(o => o.value !== '');";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css)], PATIENCE) {
            panic!("{why}: {css} offers nothing: {e:#}");
        }
        self.options(css)
    }

    /// Chooses `value` in the `<select>` `css` once it offers it.
    pub fn choose(&self, css: &str, value: &str) {
        let js = "const el = document.querySelector(arguments[0]); return !!el && Array.from(el.options).some(o => o.value === arguments[1]);";
        if let Err(e) = self.browser.wait_until_with(js, &[json!(css), json!(value)], PATIENCE) {
            panic!("{css} never offers {value:?}, only {:?}: {e:#}", self.options(css));
        }
        self.browser.select_value(css, value).expect("choose the option");
    }

    /// Clicks the element `css`.
    pub fn click(&self, css: &str) {
        let element = self.browser.wait_for(css, PATIENCE).expect("the element is there");
        self.browser.click(&element).unwrap_or_else(|e| panic!("click {css}: {e:#}"));
    }

    /// The number in the attribute `name` of `css`.
    pub fn number_attr(&self, css: &str, name: &str) -> f64 {
        let text = self.attr_of(css, name).unwrap_or_else(|| panic!("{css} has no {name}"));
        text.trim().parse().unwrap_or_else(|e| panic!("{css}'s {name} is {text:?}, not a number: {e}"))
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        if std::thread::panicking() {
            if let Ok(png) = self.browser.screenshot() {
                let _ = std::fs::write(self.artefacts.join("failure.png"), png);
            }
            let error = self.browser.execute("return document.getElementById('error')?.textContent ?? null", &[]);
            eprintln!("#error on the page: {error:?}");
            eprintln!("browser console: {:#?}", self.browser.console().unwrap_or_default());
            eprintln!("trainer stderr:\n{}", self.server.stderr());
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Runs a scenario and says how long it took.
pub fn timed<T>(name: &str, scenario: impl FnOnce() -> T) -> T {
    let started = Instant::now();
    eprintln!("{name}…");
    let out = scenario();
    eprintln!("{name}: {:.1?}", started.elapsed());
    out
}
