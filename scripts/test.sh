#!/usr/bin/env bash
# The project's one test command: `bash scripts/test.sh`, from any directory.
#
# Works on a fresh Debian machine that has the Rust toolchain (cargo, rustc, rustup), Python 3
# with pip and Node with npm; it installs what else it needs. Each phase is a function below,
# called in order from `main`; add a phase by writing a function and calling it there.
#
# Sourcing this file (`source scripts/test.sh`) only defines the functions, so other scripts
# (.ci/run) can reuse the `ensure_*` steps without running the tests.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

header() {
    printf '\n==== %s ====\n' "$*"
}

# --- Tool set-up ----------------------------------------------------------------------------

# rustfmt and clippy: added through rustup only when missing.
ensure_rust_tools() {
    header "ensure_rust_tools: rustfmt and clippy"
    local missing=()
    cargo fmt --version >/dev/null 2>&1 || missing+=(rustfmt)
    cargo clippy --version >/dev/null 2>&1 || missing+=(clippy)
    if ((${#missing[@]} == 0)); then
        echo "rustfmt and clippy are installed"
        return 0
    fi
    if ! command -v rustup >/dev/null 2>&1; then
        echo "error: ${missing[*]} missing and rustup is not available to add them" >&2
        return 1
    fi
    echo "adding ${missing[*]} with rustup"
    rustup component add "${missing[@]}"
}

# The independent MCAP reader of tests/record.rs (tests/mcap_read.py): Python `mcap` 1.6.0
# and `mcap-protobuf-support` 0.6.0 in a virtual environment under target/pytools, installed
# from PyPI only when missing. Exports PBF_TEST_PYTHON, the interpreter the test runs; in CI
# (CI set) the test fails, never skips, without it. Where `python3 -m venv` is unavailable
# (Debian without python3-venv) the packages go to target/pytools/lib with pip --target, and
# PYTHONPATH points there.
ensure_python_tools() {
    header "ensure_python_tools: mcap 1.6.0, mcap-protobuf-support 0.6.0 (target/pytools)"
    local tools="$ROOT/target/pytools"
    local check='import sys
from importlib.metadata import version
import mcap.reader, mcap_protobuf.decoder
sys.exit(0 if (version("mcap"), version("mcap-protobuf-support")) == ("1.6.0", "0.6.0") else 1)'
    local packages=(mcap==1.6.0 mcap-protobuf-support==0.6.0)
    if [[ -x "$tools/bin/python" ]] && "$tools/bin/python" -c "$check" 2>/dev/null; then
        echo "installed in $tools"
        export PBF_TEST_PYTHON="$tools/bin/python"
        return 0
    fi
    if [[ -d "$tools/lib/mcap" ]] && PYTHONPATH="$tools/lib" python3 -c "$check" 2>/dev/null; then
        echo "installed in $tools/lib"
        export PYTHONPATH="$tools/lib${PYTHONPATH:+:$PYTHONPATH}"
        export PBF_TEST_PYTHON="$(command -v python3)"
        return 0
    fi
    if python3 -m venv "$tools" 2>/dev/null; then
        "$tools/bin/python" -m pip install --quiet --disable-pip-version-check "${packages[@]}"
        "$tools/bin/python" -c "$check"
        export PBF_TEST_PYTHON="$tools/bin/python"
    else
        echo "python3 -m venv is unavailable: pip install --target $tools/lib"
        rm -rf "$tools"
        python3 -m pip install --quiet --disable-pip-version-check --target "$tools/lib" "${packages[@]}"
        export PYTHONPATH="$tools/lib${PYTHONPATH:+:$PYTHONPATH}"
        export PBF_TEST_PYTHON="$(command -v python3)"
        python3 -c "$check"
    fi
    echo "installed: $PBF_TEST_PYTHON"
}

# Later phases go here, each an idempotent function called from `main` before the tests:
#   ensure_browser       - apt-get install chromium, for the browser tests of the web client

# --- Tests ----------------------------------------------------------------------------------

# Unit and integration tests (library, binaries, tests/); `--no-fail-fast` reports every failing
# test binary, not just the first. The benches and examples are only compiled: with
# `--all-targets`, `cargo test` would also execute benches/solver.rs (divan, `harness = false`).
rust_tests() {
    header "rust_tests: cargo test --release --no-fail-fast --lib --bins --tests"
    cargo test --release --no-fail-fast --lib --bins --tests
    header "rust_tests: cargo build --release --benches --examples (compile only)"
    cargo build --release --benches --examples
}

# The examples in doc comments.
rust_doc_tests() {
    header "rust_doc_tests: cargo test --release --no-fail-fast --doc"
    cargo test --release --no-fail-fast --doc
}

main() {
    cd "$ROOT"
    ensure_rust_tools
    ensure_python_tools
    rust_tests
    rust_doc_tests
    header "all tests passed"
}

if [[ "${BASH_SOURCE[0]}" == "$0" ]]; then
    main "$@"
fi
