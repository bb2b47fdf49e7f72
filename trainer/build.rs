//! Embeds every recipe (`recipes/*.toml`) and the committed summaries they
//! name (`docs/results/NAME/summary.json`), so `trainer` reads them from
//! anywhere.

use std::fmt::Write;
use std::path::{Path, PathBuf};

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it")).join("..");
    let dir = root.join("recipes");
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("recipes/ is beside trainer/")
        .map(|e| e.expect("a readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    let mut summaries = vec![];
    let mut out = String::from("/// `(file name, text)` of every recipe.\npub const RECIPES: &[(&str, &str)] = &[\n");
    for path in &files {
        println!("cargo:rerun-if-changed={}", path.display());
        let text = std::fs::read_to_string(path).expect("a readable recipe");
        summaries.extend(text.lines().filter_map(summary_name));
        let name = path.file_name().and_then(|n| n.to_str()).expect("a UTF-8 name");
        writeln!(out, "    ({name:?}, include_str!({:?})),", absolute(path)).expect("a string");
    }
    out.push_str(
        "];\n/// `(name, text)` of every summary a recipe names.\npub const SUMMARIES: &[(&str, &str)] = &[\n",
    );
    summaries.sort();
    summaries.dedup();
    for name in summaries {
        let path = root.join("docs/results").join(&name).join("summary.json");
        println!("cargo:rerun-if-changed={}", path.display());
        if path.is_file() {
            writeln!(out, "    ({name:?}, include_str!({:?})),", absolute(&path)).expect("a string");
        }
    }
    out.push_str("];\n");
    let dest = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets it")).join("recipes.rs");
    std::fs::write(dest, out).expect("OUT_DIR is writable");
}

/// `X` of a line `summary = "X"`.
fn summary_name(line: &str) -> Option<String> {
    let rest = line.trim().strip_prefix("summary")?.trim_start().strip_prefix('=')?.trim();
    Some(rest.strip_prefix('"')?.strip_suffix('"')?.to_string())
}

fn absolute(path: &Path) -> PathBuf {
    path.canonicalize().expect("an existing file")
}
