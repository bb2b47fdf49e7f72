//! End-to-end tests of DQRM Lab live in `tests/`; this library holds their
//! shared helpers: the workspace's paths and a WebDriver client for the
//! browser tests.

use std::path::PathBuf;

pub mod lab;
pub mod webdriver;

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ lives in the workspace").to_path_buf()
}
