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

# Everything here builds with Cargo.toml's `suite` profile: the release optimisation without
# the cross-crate LTO, which linked each of the suite's ~30 binaries for most of a minute on 2
# cores. The binaries land in target/suite; the tests outside Cargo find them through
# PBF_SERVER_BIN and PBF_FRAME_DUMP (their defaults are target/release's, for a person who ran
# `cargo build --release`).
PROFILE=suite
BIN_DIR="$ROOT/target/$PROFILE"
export PBF_SERVER_BIN="${PBF_SERVER_BIN:-$BIN_DIR/pbf-server}"
export PBF_FRAME_DUMP="${PBF_FRAME_DUMP:-$BIN_DIR/examples/frame_dump}"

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

# Runs a command as root: directly when we are root (CI, containers), else through sudo.
as_root() {
    if [[ "$(id -u)" == 0 ]]; then
        "$@"
    elif command -v sudo >/dev/null 2>&1; then
        sudo "$@"
    else
        echo "error: '$*' needs root and sudo is not available" >&2
        return 1
    fi
}

# Chromium for the browser tests: Debian's package (it ships SwiftShader, so WebGL2 works
# headless without a GPU). Installed only when missing; the package lists are refreshed only
# when the first try fails (a fresh machine may have none).
ensure_browser() {
    header "ensure_browser: chromium"
    if [[ -x "${CHROMIUM:-/usr/bin/chromium}" ]]; then
        echo "chromium is installed: ${CHROMIUM:-/usr/bin/chromium}"
        return 0
    fi
    local install=(env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium)
    if ! as_root "${install[@]}"; then
        as_root apt-get update
        as_root "${install[@]}"
    fi
    [[ -x /usr/bin/chromium ]] || { echo "error: chromium did not install" >&2; return 1; }
}

# A Vulkan driver for the GPU backend's tests (crates/pbf-gpu): the GPU's own where it has
# one, else Mesa's lavapipe (Debian's mesa-vulkan-drivers), which runs the compute shaders on
# the CPU, so CI without a GPU runs them too. Installed only when no Vulkan driver is listed.
ensure_vulkan() {
    header "ensure_vulkan: a Vulkan driver (Mesa's lavapipe where there is no GPU)"
    local drivers
    drivers="$( (ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json 2>/dev/null || true) | xargs -r -n1 basename | tr '\n' ' ')"
    if [[ -n "${drivers// /}" ]] && ldconfig -p | grep -q 'libvulkan\.so\.1'; then
        echo "Vulkan drivers are installed: $drivers"
        return 0
    fi
    local install=(env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends mesa-vulkan-drivers libvulkan1)
    if ! as_root "${install[@]}"; then
        as_root apt-get update
        as_root "${install[@]}"
    fi
    ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1 \
        || { echo "error: no Vulkan driver installed" >&2; return 1; }
}

# The Node test dependencies of tests/browser (playwright-core, which drives the system
# Chromium and downloads no browser), exactly as the committed lock file says. `npm ci` takes a
# second or two from npm's cache, so it simply runs every time.
ensure_node_tools() {
    header "ensure_node_tools: npm ci in tests/browser"
    command -v npm >/dev/null 2>&1 || { echo "error: node and npm are not installed" >&2; return 1; }
    (cd "$ROOT/tests/browser" && npm ci --no-audit --no-fund)
}
# The independent readers and clients of the tests, in a virtual environment under
# target/pytools, installed from PyPI only when missing: Python `mcap` 1.6.0 and
# `mcap-protobuf-support` 0.6.0 for the recordings (tests/mcap_read.py, tests/record.rs);
# `plyfile`, Kitware's `vtk` and `meshio` for the meshes and particle files
# (tests/mesh_read.py, tests/surface.rs, tests/cli.rs); Schemathesis for api_fuzz_tests. Exports PBF_TEST_PYTHON, the interpreter the tests run; in CI (CI set) the
# tests fail, never skip, without it. Where `python3 -m venv` is unavailable (Debian without
# python3-venv) the packages go to target/pytools/lib with pip --target, and PYTHONPATH points
# there.
ensure_python_tools() {
    header "ensure_python_tools: mcap, mcap-protobuf-support, plyfile, vtk, meshio, schemathesis (target/pytools)"
    local tools="$ROOT/target/pytools"
    local check='import sys
from importlib.metadata import version
import mcap.reader, mcap_protobuf.decoder, plyfile, meshio, vtkmodules.vtkIOLegacy, schemathesis
wanted = {"mcap": "1.6.0", "mcap-protobuf-support": "0.6.0", "plyfile": "1.1.5",
          "meshio": "5.3.5", "vtk": "9.7.2", "numpy": "2.4.6", "schemathesis": "4.32.5"}
sys.exit(0 if all(version(name) == v for name, v in wanted.items()) else 1)'
    local packages=(mcap==1.6.0 mcap-protobuf-support==0.6.0 plyfile==1.1.5 meshio==5.3.5 vtk==9.7.2 numpy==2.4.6 schemathesis==4.32.5)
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

# The Python client (clients/python), installed as a user installs it, `pip install
# ./clients/python`, into a virtual environment of its own under target/pyclient, with its
# dependencies and pytest pinned to the versions it was tested with. It is installed again
# on every run (a few seconds): the package under test is the working tree's. Where `python3
# -m venv` is unavailable the packages go to target/pyclient/lib with pip --target.
ensure_python_client() {
    header "ensure_python_client: pip install ./clients/python (target/pyclient)"
    local env="$ROOT/target/pyclient"
    local pins=(httpx==0.29.0 websockets==17.4 numpy==2.4.6 pytest==9.2.0)
    if [[ -x "$env/bin/python" ]] || python3 -m venv "$env" 2>/dev/null; then
        "$env/bin/python" -m pip install --quiet --disable-pip-version-check "${pins[@]}" "$ROOT/clients/python"
        export PBF_CLIENT_PYTHON="$env/bin/python"
        export PBF_CLIENT_PYTHONPATH=""
    else
        echo "python3 -m venv is unavailable: pip install --target $env/lib"
        rm -rf "$env"
        python3 -m pip install --quiet --disable-pip-version-check --target "$env/lib" "${pins[@]}" "$ROOT/clients/python"
        export PBF_CLIENT_PYTHON="$(command -v python3)"
        export PBF_CLIENT_PYTHONPATH="$env/lib"
    fi
    echo "installed: $PBF_CLIENT_PYTHON"
}

# --- Tests ----------------------------------------------------------------------------------

# Unit and integration tests (library, binaries, tests/); `--no-fail-fast` reports every failing
# test binary, not just the first. The benches and examples are only compiled: with
# `--all-targets`, `cargo test` would also execute benches/solver.rs (divan, `harness = false`).
rust_tests() {
    header "rust_tests: cargo test --profile $PROFILE --no-fail-fast --lib --bins --tests"
    cargo test --profile "$PROFILE" --no-fail-fast --lib --bins --tests
    header "rust_tests: cargo build --profile $PROFILE --benches --examples (compile only)"
    cargo build --profile "$PROFILE" --benches --examples
}

# The API fuzzed from its own OpenAPI document: Schemathesis generates requests for every
# operation (examples, boundary values, random data and chains of calls through the
# document's links) for API_FUZZ_SECONDS (90) against the server binary. A server error
# (5xx), a status the document does not list, a response that breaks its schema or an
# undocumented content type fails the run. The WebSocket routes are tested elsewhere
# (the stream in tests/server.rs and tests/reliability.rs, Foxglove's in
# tests/browser/foxglove.test.mjs): Schemathesis speaks plain HTTP.
api_fuzz_tests() {
    local seconds="${API_FUZZ_SECONDS:-90}"
    header "api_fuzz_tests: schemathesis over /api/v1/openapi.json for ${seconds} s"
    cargo build --profile "$PROFILE" --bin pbf-server
    local work
    work="$(mktemp -d)"
    "$PBF_SERVER_BIN" --bind 127.0.0.1:0 --no-demo \
        --data-dir "$work/recordings" > "$work/server.log" 2>&1 &
    local pid=$! url=""
    for _ in $(seq 100); do
        url="$(grep -o 'http://127\.0\.0\.1:[0-9]*' "$work/server.log" | head -n 1 || true)"
        [[ -n "$url" ]] && break
        sleep 0.1
    done
    if [[ -z "$url" ]]; then
        kill "$pid" 2>/dev/null || true
        echo "error: the server did not start: $(cat "$work/server.log")" >&2
        return 1
    fi
    local rc=0
    # From the scratch folder: Schemathesis keeps a .schemathesis/ cache in its working folder.
    (cd "$work" && "$PBF_TEST_PYTHON" -c 'import sys; from schemathesis.cli import schemathesis; sys.exit(schemathesis())' \
        run "$url/api/v1/openapi.json" --url "$url" \
        --checks not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance \
        --exclude-path-regex '/(stream|foxglove)$' --max-time "$seconds" --workers 2 --no-color \
        --report junit --report-junit-path "$ROOT/target/schemathesis.xml") || rc=$?
    kill -TERM "$pid" 2>/dev/null || true
    wait "$pid" || true
    if ((rc != 0)); then
        echo "error: schemathesis found failures (above); the server's log: $work/server.log" >&2
        return "$rc"
    fi
    rm -rf "$work"
}

# The examples in doc comments.
rust_doc_tests() {
    header "rust_doc_tests: cargo test --profile $PROFILE --no-fail-fast --doc"
    cargo test --profile "$PROFILE" --no-fail-fast --doc
}

# The Python client against the server binary (a real server on port 0, with a token) and
# the reference frame decoder (examples/frame_dump.rs), both built by rust_tests: every call,
# each error path, frames equal to the Rust decoder's bit for bit, the sweep example.
python_client_tests() {
    header "python_client_tests: pytest clients/python/tests"
    cargo build --profile "$PROFILE" --bin pbf-server --example frame_dump
    # From target/, with --import-mode=importlib: the tests import the installed package, not
    # the source beside them.
    (cd "$ROOT/target" && PYTHONPATH="$PBF_CLIENT_PYTHONPATH" "$PBF_CLIENT_PYTHON" -m pytest -q \
        -p no:cacheprovider --import-mode=importlib "$ROOT/clients/python/tests")
}

# The viewer: its frame decoder in Node, the Foxglove endpoint against the npm client
# @foxglove/ws-protocol, then the page in a real headless Chromium, all against the server
# binary that rust_tests built. `node --test` takes the files, not the directory (a
# bare directory breaks on Node 22+).
browser_tests() {
    header "browser_tests: node --test tests/browser/*.test.mjs"
    cargo build --profile "$PROFILE" --bin pbf-server
    (cd "$ROOT/tests/browser" && node --test frame.test.mjs foxglove.test.mjs viewer.test.mjs surface.test.mjs)
    echo "screenshots: $ROOT/target/browser/ (demo.png; viscoelastic_stretch.png; surface.png, spheres.png, speed.png of the settled block; dam_break_surface.png)"
}

main() {
    cd "$ROOT"
    ensure_rust_tools
    ensure_browser
    ensure_vulkan
    ensure_node_tools
    ensure_python_tools
    ensure_python_client
    rust_tests
    rust_doc_tests
    api_fuzz_tests
    python_client_tests
    browser_tests
    header "all tests passed"
}

if [[ "${BASH_SOURCE[0]}" == "$0" ]]; then
    main "$@"
fi
