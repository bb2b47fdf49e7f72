//! The WebDriver client against a page of its own: a button, a canvas
//! below the fold with an odd size, a `<select>`, an input and console
//! errors, opened from a `file://` URL. One browser for all the checks
//! (starting one is the slow part).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use dqrm_e2e::webdriver::{png_is_not_blank, png_stats, Browser};
use serde_json::json;

const PATIENCE: Duration = Duration::from_secs(60);

/// The page: a gradient canvas of 401×201 CSS pixels (odd, so that its
/// centre is not a whole pixel) 1500 pixels down, which records where it
/// was clicked from its top-left corner.
const PAGE: &str = r#"<!doctype html>
<html><head><meta charset="utf-8"><title>webdriver self-test</title></head>
<body style="margin: 0; font: 16px sans-serif">
  <button id="press">Press</button> <span id="out">before</span>
  <select id="choice"><option value="">—</option><option value="a">A</option><option value="b">B</option></select>
  <span id="chosen"></span>
  <input id="seed" value="12"> <span id="typed"></span>
  <canvas id="flat" width="50" height="50"></canvas>
  <p id="hidden" style="display: none">secret</p>
  <div style="height: 1500px"></div>
  <canvas id="pad" width="200" height="100" data-scale="2.005"
          style="display: block; width: 401px; height: 201px; margin-left: 53px"></canvas>
  <script>
    const $ = (id) => document.getElementById(id);
    $("press").addEventListener("click", () => { $("out").textContent = "after"; });
    $("choice").addEventListener("change", (e) => { $("chosen").textContent = e.target.value; });
    $("seed").addEventListener("input", (e) => { $("typed").textContent = e.target.value; });
    const pad = $("pad");
    const g = pad.getContext("2d");
    for (let x = 0; x < 200; x++) for (let y = 0; y < 100; y++) {
      g.fillStyle = `rgb(${x}, ${2 * y}, ${(x * y) % 256})`;
      g.fillRect(x, y, 1, 1);
    }
    const flat = $("flat").getContext("2d");
    flat.fillStyle = "rgb(10, 20, 30)";
    flat.fillRect(0, 0, 50, 50);
    pad.addEventListener("click", (e) => {
      const r = pad.getBoundingClientRect();
      pad.dataset.clicks = (pad.dataset.clicks || "") + `${e.clientX - r.left},${e.clientY - r.top};`;
    });
    console.error("self-test console error");
    setTimeout(() => { document.body.dataset.ready = "1"; }, 300);
  </script>
</body></html>
"#;

/// Writes the page into a fresh folder and returns its `file://` URL.
fn page_url() -> (PathBuf, String) {
    let dir = std::env::temp_dir().join(format!("dqrm-webdriver-page-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("page.html");
    std::fs::write(&path, PAGE).expect("write the page");
    (dir, format!("file://{}", path.display()))
}

#[test]
fn the_client_clicks_types_chooses_waits_and_takes_screenshots() {
    let started = Instant::now();
    let (dir, url) = page_url();
    let browser = Browser::start().expect("a headless Chromium under chromedriver");
    eprintln!("browser started in {:.1?}", started.elapsed());
    browser.goto(&url).expect("open the page");
    browser.wait_until("return document.body.dataset.ready === '1'", PATIENCE).expect("the page gets ready");
    assert!(browser.current_url().expect("url").ends_with("page.html"));

    // Click, text, attributes.
    let out = browser.find("#out").expect("#out");
    assert_eq!(browser.text(&out).expect("text"), "before");
    browser.click(&browser.find("#press").expect("#press")).expect("click");
    assert_eq!(browser.text(&out).expect("text"), "after");
    assert_eq!(browser.text(&browser.find("#hidden").expect("#hidden")).expect("text"), "", "hidden text is empty");
    let pad = browser.wait_for("#pad", PATIENCE).expect("#pad");
    assert_eq!(browser.attr(&pad, "data-scale").expect("attr").as_deref(), Some("2.005"));
    assert_eq!(browser.attr(&pad, "data-nothing").expect("attr"), None);
    let rect = browser.rect(&pad).expect("rect");
    assert_eq!((rect.x, rect.width, rect.height), (53.0, 401.0, 201.0), "{rect:?}");
    assert!(rect.y > 1500.0, "{rect:?}");

    // Clicks at points of a canvas that starts below the fold.
    let points = [(0.0, 0.0), (15.0, 25.0), (200.0, 100.0), (200.9, 100.2), (400.0, 200.0), (7.5, 190.0)];
    for (x, y) in points {
        browser.click_at(&pad, x, y).expect("click_at");
    }
    let clicks = browser.attr(&pad, "data-clicks").expect("attr").expect("the canvas saw clicks");
    let expected: String = points.iter().map(|(x, y): &(f64, f64)| format!("{},{};", x.floor(), y.floor())).collect();
    assert_eq!(clicks, expected, "clicks land on the pixel holding the point, from the top-left corner");
    let outside = browser.click_at(&pad, 401.0, 10.0).expect_err("a point outside the element");
    assert!(format!("{outside:#}").contains("outside"), "{outside:#}");

    // Typing and choosing.
    let seed = browser.find("#seed").expect("#seed");
    browser.clear(&seed).expect("clear");
    browser.send_keys(&seed, "4242").expect("type");
    assert_eq!(browser.execute("return arguments[0].value", &[seed.to_json()]).expect("js"), json!("4242"));
    assert_eq!(browser.text(&browser.find("#typed").expect("#typed")).expect("text"), "4242");
    browser.select_value("#choice", "b").expect("choose b");
    browser.wait_until("return document.getElementById('chosen').textContent === 'b'", PATIENCE).expect("change fired");
    let missing = browser.select_value("#choice", "z").expect_err("no option z");
    assert!(format!("{missing:#}").contains(r#"only ["","a","b"]"#), "{missing:#}");

    // Scripts with arguments, and errors that say what failed.
    assert_eq!(browser.execute("return arguments[0] + arguments[1]", &[json!(2), json!(3)]).expect("js"), json!(5));
    let err = browser.find("#nope").expect_err("no such element");
    assert!(format!("{err:#}").contains("#nope"), "{err:#}");
    let err = browser.wait_until("return false", Duration::from_millis(300)).expect_err("never true");
    assert!(format!("{err:#}").contains("return false"), "{err:#}");
    assert_eq!(browser.find_all("canvas").expect("canvases").len(), 2);

    // Screenshots: the gradient is varied, the flat canvas is not.
    let shot = browser.screenshot_element(&pad).expect("element screenshot");
    let stats = png_stats(&shot).expect("a PNG");
    assert_eq!((stats.width, stats.height), (401, 201), "{stats:?}");
    assert!(png_is_not_blank(&shot) && stats.distinct_colours > 1000, "{stats:?}");
    let flat = browser.screenshot_element(&browser.find("#flat").expect("#flat")).expect("element screenshot");
    let flat = png_stats(&flat).expect("a PNG");
    assert_eq!(flat.distinct_colours, 1, "{flat:?}");
    assert!(!flat.is_varied(2), "{flat:?}");
    let page = browser.screenshot().expect("page screenshot");
    let page = png_stats(&page).expect("a PNG");
    assert!(page.width >= 1000 && page.height >= 500, "{page:?}");

    // The console.
    let errors = browser.console_errors().expect("console");
    assert!(errors.iter().any(|l| l.contains("self-test console error")), "{errors:?}");
    assert!(err.to_string().contains("self-test console error"), "a failed wait shows the console: {err:#}");

    drop(browser);
    let _ = std::fs::remove_dir_all(dir);
    eprintln!("self-test took {:.1?}", started.elapsed());
}

/// A PNG of `width`×`height` pixels of colour type `colour`, coloured by
/// `pixel(x, y)` (one byte per channel).
fn encode(width: u32, height: u32, colour: png::ColorType, pixel: impl Fn(u32, u32) -> Vec<u8>) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, width, height);
    encoder.set_color(colour);
    encoder.set_depth(png::BitDepth::Eight);
    let pixel = &pixel;
    let data: Vec<u8> = (0..height).flat_map(|y| (0..width).flat_map(move |x| pixel(x, y))).collect();
    let mut writer = encoder.write_header().expect("header");
    writer.write_image_data(&data).expect("pixels");
    writer.finish().expect("finish");
    bytes
}

#[test]
fn png_checks_tell_a_flat_picture_from_a_varied_one() {
    let flat = encode(8, 4, png::ColorType::Grayscale, |_, _| vec![77]);
    let stats = png_stats(&flat).expect("a PNG");
    assert_eq!((stats.width, stats.height, stats.distinct_colours), (8, 4, 1));
    assert_eq!(stats.channel_std, [0.0; 4]);
    assert!(!png_is_not_blank(&flat));

    let gradient = encode(16, 16, png::ColorType::Rgb, |x, y| vec![(16 * x) as u8, (16 * y) as u8, 0]);
    let stats = png_stats(&gradient).expect("a PNG");
    assert_eq!(stats.distinct_colours, 256);
    assert!(stats.channel_std[0] > 50.0 && stats.channel_std[2] == 0.0, "{stats:?}");
    assert!(png_is_not_blank(&gradient));

    let halves = encode(4, 2, png::ColorType::Rgba, |x, _| if x < 2 { vec![0, 0, 0, 0] } else { vec![255; 4] });
    let stats = png_stats(&halves).expect("a PNG");
    assert_eq!(stats.distinct_colours, 2);
    assert_eq!(stats.channel_std, [127.5; 4]);
    assert!(stats.is_varied(2) && !stats.is_varied(3));

    assert!(!png_is_not_blank(b"not a png"));
    assert!(png_stats(b"not a png").is_err());
}
