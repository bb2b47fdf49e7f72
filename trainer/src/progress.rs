//! Progress bars in one style.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar over `len` items, labelled `what`; hidden when stderr is not a
/// terminal.
pub fn bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    let style = ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {per_sec} eta {eta} {msg}")
        .expect("the progress template should be valid")
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(what.to_string());
    bar
}
