//! The learned labelling function of `--labels learned`: a classifier
//! folder made by `trainer classify`, checked against the run.

use std::sync::Arc;

use anyhow::{bail, Context, Result};
use burn::prelude::*;

use super::agent::LearnedLabels;
use crate::config::{Labels, TrainConfig};

/// The labelling function of `--labels learned`: the classifier folder's,
/// checked to be for the run's task and camera.
pub fn load_labels(config: &TrainConfig, device: &Device) -> Result<Option<Arc<LearnedLabels>>> {
    use dqrm_shared::net::classifier::{ClassifierMeta, CLASSIFIER_META_FILE, CLASSIFIER_WEIGHTS_FILE};
    let Some(dir) = config.setup.classifier.as_ref().filter(|_| config.setup.labels == Labels::Learned) else {
        return Ok(None);
    };
    let read =
        |name: &str| std::fs::read(dir.join(name)).with_context(|| format!("reading {}", dir.join(name).display()));
    let text = String::from_utf8(read(CLASSIFIER_META_FILE)?).context("the classifier's description is not UTF-8")?;
    let meta = ClassifierMeta::from_json(&text).with_context(|| format!("{}", dir.display()))?;
    let (task, res) = (meta.config.task, meta.config.resolution);
    if task != config.setup.task || res != config.resolution() {
        bail!(
            "{} classifies {task} at {res}; this run trains {} at {}",
            dir.display(),
            config.setup.task,
            config.resolution()
        );
    }
    let net =
        meta.load(&read(CLASSIFIER_WEIGHTS_FILE)?, device).with_context(|| format!("loading {}", dir.display()))?;
    eprintln!(
        "labels: the classifier in {} ({:.1}% on its held-out images)",
        dir.display(),
        100.0 * meta.test_accuracy
    );
    Ok(Some(Arc::new(LearnedLabels { config: meta.config, net })))
}
