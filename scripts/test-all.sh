#!/usr/bin/env bash
# Run every test, Rust and Python, on a fresh machine that has only a Rust toolchain
# (rustup/cargo) and python3. Creates ./.venv and installs what it needs from the
# package index. Usage: bash scripts/test-all.sh   (from any directory)
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT="$(pwd)"
VENV="$ROOT/.venv"

step() {
    printf '\n==> %s\n' "$*"
}

# rustup installs cargo into ~/.cargo/bin; a non-login shell may not have it on PATH yet.
if [ -d "${CARGO_HOME:-$HOME/.cargo}/bin" ]; then
    export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
fi

step "toolchain components (rustfmt, clippy)"
if command -v rustup >/dev/null 2>&1; then
    rustup component add rustfmt clippy || echo "warning: could not add rustfmt/clippy with rustup; continuing"
else
    echo "rustup not found; assuming rustfmt and clippy are installed"
fi

step "python virtual environment ($VENV)"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --disable-pip-version-check --quiet "maturin>=1.9.4,<2" numpy pytest mypy mcap mcap-protobuf-support foxglove-schemas-protobuf rosbags pandas "dask[distributed]" ray

# Use the venv's interpreter and tools from here on (no activation script needed).
export VIRTUAL_ENV="$VENV"
export PATH="$VENV/bin:$PATH"
unset PYTHONHOME || true

step "cargo fmt --all --check"
cargo fmt --all --check

step "cargo clippy --workspace --all-targets -- -D warnings"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo test --workspace"
cargo test --workspace

step "accuracy pinned near today's figures (release: cargo test --release -p ddafs-sim --test accuracy)"
cargo test --release -p ddafs-sim --test accuracy

step "ddafs report --check (re-run the cheap results tables, compare with docs/results/*.json)"
cargo build --release -p ddafs-sim --bin ddafs
./target/release/ddafs report --check

step "fuzzing: 60 s per target, zero panics (cargo run --release -p ddafs-fuzz)"
cargo run --release -p ddafs-fuzz -- --seconds 60 --target all --crashes target/fuzz-crashes

step "maturin develop --release (build and install ddafs into the venv)"
"$VENV/bin/maturin" develop --release

step "pytest python/tests"
"$VENV/bin/python" -m pytest python/tests -q

step "mypy.stubtest ddafs._ddafs"
"$VENV/bin/python" -m mypy.stubtest ddafs._ddafs --allowlist python/stubtest-allowlist.txt

step "all tests passed"
