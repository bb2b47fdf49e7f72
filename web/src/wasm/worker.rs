//! The inference worker: holds the loaded network and answers heatmap
//! requests, off the page's thread. Messages (plain JS objects):
//!
//! - in: `{type: "load", id, key, meta: <checkpoint.json text>, weights: Uint8Array}`
//! - in: `{type: "infer", id, key, input: Float32Array}` (the encoded state)
//! - out: `{type: "loaded", id}`, `{type: "heatmaps", id, pick, place, ms}`
//!   (Float32Arrays; `ms` is the forward pass), `{type: "error", id, message}`.

use std::cell::RefCell;

use burn::prelude::Device;
use dqrm_shared::net::checkpoint::CheckpointMeta;
use dqrm_shared::net::PickPlaceNet;
use js_sys::{Float32Array, Object, Reflect, Uint8Array};
use wasm_bindgen::closure::Closure;
use wasm_bindgen::{JsCast, JsValue};
use web_sys::{DedicatedWorkerGlobalScope, MessageEvent};

struct Loaded {
    key: String,
    meta: CheckpointMeta,
    net: PickPlaceNet,
}

thread_local! {
    static NET: RefCell<Option<Loaded>> = const { RefCell::new(None) };
}

pub fn start() {
    console_error_panic_hook::set_once();
    let scope: DedicatedWorkerGlobalScope = js_sys::global().unchecked_into();
    let reply = scope.clone();
    let onmessage = Closure::<dyn FnMut(MessageEvent)>::new(move |e: MessageEvent| {
        let answer = handle(&e.data()).unwrap_or_else(|message| {
            let id = Reflect::get(&e.data(), &"id".into()).unwrap_or(JsValue::NULL);
            message_of(&[("type", "error".into()), ("id", id), ("message", message.into())])
        });
        let _ = reply.post_message(&answer);
    });
    scope.set_onmessage(Some(onmessage.as_ref().unchecked_ref()));
    onmessage.forget();
}

fn field(data: &JsValue, name: &str) -> Result<JsValue, String> {
    Reflect::get(data, &name.into()).map_err(|_| format!("message without {name}"))
}

fn text(data: &JsValue, name: &str) -> Result<String, String> {
    field(data, name)?.as_string().ok_or_else(|| format!("{name} is not text"))
}

fn handle(data: &JsValue) -> Result<JsValue, String> {
    match text(data, "type")?.as_str() {
        "load" => {
            let key = text(data, "key")?;
            let meta = CheckpointMeta::from_json(&text(data, "meta")?).map_err(|e| e.to_string())?;
            let weights = field(data, "weights")?.dyn_into::<Uint8Array>().map_err(|_| "weights are not bytes")?;
            let net = meta.load(&weights.to_vec(), &Device::flex()).map_err(|e| e.to_string())?;
            NET.with(|n| *n.borrow_mut() = Some(Loaded { key, meta, net }));
            Ok(message_of(&[("type", "loaded".into()), ("id", field(data, "id")?)]))
        }
        "infer" => infer(data),
        other => Err(format!("unknown message type {other:?}")),
    }
}

fn infer(data: &JsValue) -> Result<JsValue, String> {
    let id = field(data, "id")?;
    let key = text(data, "key")?;
    let input = field(data, "input")?.dyn_into::<Float32Array>().map_err(|_| "input is not a Float32Array")?.to_vec();
    NET.with(|n| {
        let loaded = n.borrow();
        let loaded = loaded.as_ref().filter(|l| l.key == key).ok_or("that checkpoint is not loaded in the worker")?;
        let spec = loaded.meta.input;
        if input.len() != spec.len() {
            return Err(format!("the input has {} values, the network reads {}", input.len(), spec.len()));
        }
        let t0 = now_ms();
        let heatmaps = loaded.net.heatmaps(&spec, input, &Device::flex());
        let ms = now_ms() - t0;
        Ok(message_of(&[
            ("type", "heatmaps".into()),
            ("id", id),
            ("pick", Float32Array::from(heatmaps.pick.as_slice()).into()),
            ("place", Float32Array::from(heatmaps.place.as_slice()).into()),
            ("ms", ms.into()),
        ]))
    })
}

fn now_ms() -> f64 {
    js_sys::global().unchecked_into::<web_sys::WorkerGlobalScope>().performance().map_or(0.0, |p| p.now())
}

/// A plain object with `fields`.
pub fn message_of(fields: &[(&str, JsValue)]) -> JsValue {
    let o = Object::new();
    for (k, v) in fields {
        let _ = Reflect::set(&o, &(*k).into(), v);
    }
    o.into()
}
