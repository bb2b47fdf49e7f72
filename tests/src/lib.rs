//! End-to-end tests of DQRM Lab live in `tests/`; this library holds their
//! shared helpers: the workspace's paths, a real lab (server and folders),
//! a WebDriver client and the browser tests' page.

use std::path::PathBuf;

pub mod lab;
pub mod page;
pub mod webdriver;

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ lives in the workspace").to_path_buf()
}
