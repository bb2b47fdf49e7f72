//! Small helpers over web-sys: finding elements by id, text and attributes,
//! event listeners that live as long as the page, and the error banner.

use wasm_bindgen::closure::Closure;
use wasm_bindgen::{JsCast, JsValue};
use web_sys::{Document, Element, HtmlCanvasElement, HtmlElement, HtmlInputElement, HtmlSelectElement, Window};

pub fn window() -> Window {
    web_sys::window().expect("the lab runs in a browser window")
}

pub fn document() -> Document {
    window().document().expect("the window has a document")
}

/// The element with `id`; a missing one is a bug of the page.
pub fn el(id: &str) -> Element {
    document().get_element_by_id(id).unwrap_or_else(|| panic!("the page has no #{id}"))
}

pub fn typed<T: JsCast>(id: &str) -> T {
    el(id).dyn_into::<T>().unwrap_or_else(|_| panic!("#{id} has the wrong element type"))
}

pub fn canvas(id: &str) -> HtmlCanvasElement {
    typed(id)
}

pub fn input(id: &str) -> HtmlInputElement {
    typed(id)
}

pub fn select(id: &str) -> HtmlSelectElement {
    typed(id)
}

pub fn set_text(id: &str, text: &str) {
    el(id).set_text_content(Some(text));
}

pub fn set_attr(id: &str, name: &str, value: &str) {
    let _ = el(id).set_attribute(name, value);
}

pub fn set_html(id: &str, html: &str) {
    el(id).set_inner_html(html);
}

pub fn set_disabled(id: &str, disabled: bool) {
    if let Ok(b) = el(id).dyn_into::<web_sys::HtmlButtonElement>() {
        b.set_disabled(disabled);
    }
}

/// Calls `f` on every `event` at `target` for the page's lifetime.
pub fn on<E: JsCast + 'static>(target: &web_sys::EventTarget, event: &str, f: impl FnMut(E) + 'static) {
    let mut f = f;
    let closure = Closure::<dyn FnMut(JsValue)>::new(move |e: JsValue| {
        if let Ok(e) = e.dyn_into::<E>() {
            f(e);
        }
    });
    let _ = target.add_event_listener_with_callback(event, closure.as_ref().unchecked_ref());
    closure.forget();
}

/// [`on`] for the element with `id`.
pub fn on_id<E: JsCast + 'static>(id: &str, event: &str, f: impl FnMut(E) + 'static) {
    on(&el(id), event, f);
}

/// Runs `f` on every click of `#id`; its error goes to the banner.
pub fn on_click(id: &str, f: impl Fn() -> Result<(), String> + 'static) {
    on_id::<web_sys::Event>(id, "click", move |_| {
        if let Err(e) = f() {
            show_error(&e);
        }
    });
}

/// [`on_click`] for work that awaits (the server, the worker).
pub fn on_click_async<F>(id: &str, f: impl Fn() -> F + 'static)
where
    F: std::future::Future<Output = Result<(), String>> + 'static,
{
    on_id::<web_sys::Event>(id, "click", move |_| {
        let job = f();
        wasm_bindgen_futures::spawn_local(async move {
            if let Err(e) = job.await {
                show_error(&e);
            }
        });
    });
}

/// Gives a select the `(value, label)` options (rebuilt only when they
/// differ from the ones it has) and selects `value`.
pub fn set_select(id: &str, options: &[(String, String)], value: &str) {
    let s = select(id);
    let same = s.length() as usize == options.len()
        && options.iter().enumerate().all(|(i, (v, label))| {
            s.item(i as u32)
                .and_then(|o| o.dyn_into::<web_sys::HtmlOptionElement>().ok())
                .is_some_and(|o| o.value() == *v && o.text() == *label)
        });
    if !same {
        s.set_inner_html("");
        for (v, label) in options {
            if let Ok(o) = web_sys::HtmlOptionElement::new_with_text_and_value(label, v) {
                let _ = s.append_child(&o);
            }
        }
    }
    if s.value() != value {
        s.set_value(value);
    }
}

/// Shows `message` in the error banner (empty hides it).
pub fn show_error(message: &str) {
    if let Some(e) = document().get_element_by_id("error") {
        e.set_text_content(Some(message));
        if let Ok(h) = e.dyn_into::<HtmlElement>() {
            h.set_hidden(message.is_empty());
        }
    }
    if !message.is_empty() {
        web_sys::console::error_1(&JsValue::from_str(message));
    }
}

pub fn now_ms() -> f64 {
    window().performance().map_or(0.0, |p| p.now())
}

/// A JS exception or value as text.
pub fn js_error(e: &JsValue) -> String {
    if let Some(err) = e.dyn_ref::<js_sys::Error>() {
        return String::from(err.message());
    }
    e.as_string().unwrap_or_else(|| format!("{e:?}"))
}

/// Draws RGBA bytes `w × h` into a canvas 2D context, scaled to the
/// canvas's size with sharp pixels.
pub fn put_rgba(canvas: &HtmlCanvasElement, rgba: &[u8], w: u32, h: u32) -> Result<(), JsValue> {
    let ctx = context_2d(canvas)?;
    let data = web_sys::ImageData::new_with_u8_clamped_array_and_sh(wasm_bindgen::Clamped(rgba), w, h)?;
    let tmp = document().create_element("canvas")?.dyn_into::<HtmlCanvasElement>()?;
    tmp.set_width(w);
    tmp.set_height(h);
    context_2d(&tmp)?.put_image_data(&data, 0.0, 0.0)?;
    ctx.set_image_smoothing_enabled(false);
    ctx.draw_image_with_html_canvas_element_and_dw_and_dh(&tmp, 0.0, 0.0, canvas.width().into(), canvas.height().into())
}

pub fn context_2d(canvas: &HtmlCanvasElement) -> Result<web_sys::CanvasRenderingContext2d, JsValue> {
    canvas
        .get_context("2d")?
        .ok_or_else(|| JsValue::from_str("no 2D context"))?
        .dyn_into::<web_sys::CanvasRenderingContext2d>()
        .map_err(|_| JsValue::from_str("not a 2D context"))
}

/// Offers `url` as a download named `name`.
pub fn download(url: &str, name: &str) -> Result<(), JsValue> {
    let a = document().create_element("a")?.dyn_into::<web_sys::HtmlAnchorElement>()?;
    a.set_href(url);
    a.set_download(name);
    a.click();
    Ok(())
}
