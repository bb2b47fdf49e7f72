//! The page's side of the inference worker (see [`super::worker`] for the
//! messages): every request gets an id and a promise, which the worker's
//! answer settles, so callers simply `await` heatmaps while the page keeps
//! drawing.

use std::cell::{Cell, RefCell};
use std::collections::HashMap;
use std::rc::Rc;

use dqrm_shared::camera::Resolution;
use dqrm_shared::net::Heatmaps;
use js_sys::{Float32Array, Function, Promise, Reflect, Uint8Array};
use wasm_bindgen::closure::Closure;
use wasm_bindgen::{JsCast, JsValue};
use wasm_bindgen_futures::JsFuture;
use web_sys::{MessageEvent, Worker};

use super::dom::js_error;
use super::worker::message_of;

pub struct Inference {
    worker: Worker,
    next_id: Cell<u32>,
    /// The `resolve` of each request in flight.
    pending: Rc<RefCell<HashMap<u32, Function>>>,
}

impl Inference {
    pub fn start() -> Result<Self, String> {
        let worker = Worker::new("./worker_loader.js")
            .map_err(|e| format!("the inference worker did not start: {}", js_error(&e)))?;
        let pending: Rc<RefCell<HashMap<u32, Function>>> = Rc::default();
        let settle = pending.clone();
        let onmessage = Closure::<dyn FnMut(MessageEvent)>::new(move |e: MessageEvent| {
            let data = e.data();
            let id = Reflect::get(&data, &"id".into()).ok().and_then(|v| v.as_f64()).map(|v| v as u32);
            if let Some(resolve) = id.and_then(|id| settle.borrow_mut().remove(&id)) {
                let _ = resolve.call1(&JsValue::NULL, &data);
            }
        });
        worker.set_onmessage(Some(onmessage.as_ref().unchecked_ref()));
        onmessage.forget();
        let failed = pending.clone();
        let onerror = Closure::<dyn FnMut(web_sys::ErrorEvent)>::new(move |e: web_sys::ErrorEvent| {
            let message = format!("the inference worker failed: {}", e.message());
            let answer = message_of(&[("type", "error".into()), ("message", message.into())]);
            for (_, resolve) in failed.borrow_mut().drain() {
                let _ = resolve.call1(&JsValue::NULL, &answer);
            }
        });
        worker.set_onerror(Some(onerror.as_ref().unchecked_ref()));
        onerror.forget();
        Ok(Self { worker, next_id: Cell::new(1), pending })
    }

    /// Sends `fields` plus an id, transferring `transfer`; resolves with the
    /// worker's answer, or its error message.
    async fn request(&self, fields: &[(&str, JsValue)], transfer: &JsValue) -> Result<JsValue, String> {
        let id = self.next_id.get();
        self.next_id.set(id + 1);
        let mut all = fields.to_vec();
        all.push(("id", id.into()));
        let msg = message_of(&all);
        let pending = self.pending.clone();
        let promise = Promise::new(&mut |resolve, _reject| {
            pending.borrow_mut().insert(id, resolve);
        });
        self.worker
            .post_message_with_transfer(&msg, &js_sys::Array::of1(transfer))
            .map_err(|e| format!("could not reach the inference worker: {}", js_error(&e)))?;
        let answer = JsFuture::from(promise).await.map_err(|e| js_error(&e))?;
        let get = |k: &str| Reflect::get(&answer, &k.into()).unwrap_or(JsValue::UNDEFINED);
        if get("type").as_string().as_deref() == Some("error") {
            return Err(get("message").as_string().unwrap_or_else(|| "the worker failed".into()));
        }
        Ok(answer)
    }

    /// Loads a checkpoint (its `checkpoint.json` text and weights) under `key`.
    pub async fn load(&self, key: &str, meta_json: &str, weights: &[u8]) -> Result<(), String> {
        let weights = Uint8Array::from(weights);
        let fields = [
            ("type", "load".into()),
            ("key", key.into()),
            ("meta", meta_json.into()),
            ("weights", weights.clone().into()),
        ];
        self.request(&fields, &weights.buffer()).await.map(|_| ())
    }

    /// The heatmaps of the encoded state `input` under the checkpoint
    /// `key`, and the worker's forward-pass time in milliseconds.
    pub async fn heatmaps(&self, key: &str, input: &[f32], resolution: Resolution) -> Result<(Heatmaps, f64), String> {
        let input = Float32Array::from(input);
        let fields = [("type", "infer".into()), ("key", key.into()), ("input", input.clone().into())];
        let answer = self.request(&fields, &input.buffer()).await?;
        let get = |k: &str| Reflect::get(&answer, &k.into()).unwrap_or(JsValue::UNDEFINED);
        let floats =
            |k: &str| get(k).dyn_into::<Float32Array>().map(|a| a.to_vec()).map_err(|_| format!("no {k} heatmap"));
        let heatmaps = Heatmaps { resolution, pick: floats("pick")?, place: floats("place")? };
        Ok((heatmaps, get("ms").as_f64().unwrap_or(0.0)))
    }
}
