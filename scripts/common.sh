# Shared by scripts/lab.sh and scripts/test.sh: installs what is missing.
# Idempotent; every step checks first.
set -euo pipefail

log() { printf '\033[1m[dqrm]\033[0m %s\n' "$*" >&2; }

apt_install() {
  # apt_install PACKAGE... : installs Debian packages that are missing.
  local missing=()
  for p in "$@"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
  [ ${#missing[@]} -eq 0 ] && return 0
  log "installing Debian packages: ${missing[*]}"
  local sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null
}

ensure_toolchain() {
  command -v cargo >/dev/null || { log "cargo not found: install Rust with rustup first (https://rustup.rs)"; exit 1; }
  if ! rustup target list --installed 2>/dev/null | grep -q '^wasm32-unknown-unknown$'; then
    log "adding the wasm32-unknown-unknown target"
    rustup target add wasm32-unknown-unknown
  fi
  rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy
  rustup component list --installed 2>/dev/null | grep -q '^rustfmt' || rustup component add rustfmt
}

ensure_node() {
  command -v node >/dev/null || apt_install nodejs
}

# The web app's build tools, pinned: trunk 0.22 needs a newer rustc, and
# wasm-bindgen-cli must equal the wasm-bindgen crate in Cargo.lock.
TRUNK_VERSION=0.21.14
WASM_BINDGEN_VERSION=0.2.130

cargo_install() {
  # cargo_install CRATE VERSION BINARY [ARGS…]: installs unless BINARY
  # already reports VERSION. Built at opt-level 1 without trunk's fat LTO,
  # and without TLS (both tools only ever work offline here): measured here
  # 4.5 + 1.6 minutes on two idle cores (trunk with its own profile took 5.6
  # on a busy machine), for tools whose own speed does not matter.
  local crate=$1 version=$2 bin=$3; shift 3
  if command -v "$bin" >/dev/null && "$bin" --version 2>/dev/null | grep -q "$version"; then return 0; fi
  log "installing $crate $version (cargo install, a few minutes the first time)"
  CARGO_PROFILE_RELEASE_LTO=false CARGO_PROFILE_RELEASE_CODEGEN_UNITS=16 CARGO_PROFILE_RELEASE_OPT_LEVEL=1 \
    cargo install -q "$crate" --version "$version" --no-default-features "$@"
}

ensure_web_tools() {
  cargo_install trunk "$TRUNK_VERSION" trunk --locked
  cargo_install wasm-bindgen-cli "$WASM_BINDGEN_VERSION" wasm-bindgen
}

ensure_browser() {
  apt_install chromium chromium-driver
}

build_web() {
  # The browser app into web/dist, in release (the heatmaps' speed depends
  # on it), in its own target folder.
  log "building the web app (trunk build --release)"
  (cd web && CARGO_TARGET_DIR=../target/wasm trunk build --release)
}
