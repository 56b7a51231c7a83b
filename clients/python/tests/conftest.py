"""The real server for the client's tests: the release binary on 127.0.0.1 port 0, with a
token and a data directory of its own, started once for the session of tests.

``PBF_SERVER_BIN`` overrides the binary (default ``target/release/pbf-server`` of the
repository); ``PBF_FRAME_DUMP`` the reference frame decoder
(``target/release/examples/frame_dump``). Both are built by ``scripts/test.sh``; a missing one
fails the tests, it never skips them.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

import pytest

from pbf_client import Client

ROOT = Path(__file__).resolve().parents[3]
TOKEN = "py-secret"


def binary(variable: str, default: str) -> Path:
    path = Path(os.environ.get(variable, ROOT / default))
    assert path.exists(), f"{path} is missing: cargo build --release (scripts/test.sh builds it)"
    return path


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest) -> Iterator[str]:
    """The server's base URL. Its output goes to a file (a pipe nobody reads would fill and
    block it); when a test failed, its last lines and whether it was still alive are printed,
    so that a failure of the server's is told from one of the client's."""
    data = tmp_path_factory.mktemp("recordings")
    log_path = tmp_path_factory.mktemp("server") / "server.log"
    exe = binary("PBF_SERVER_BIN", "target/release/pbf-server")
    with open(log_path, "w") as log:
        child = subprocess.Popen(
            [str(exe), "--bind", "127.0.0.1:0", "--no-demo", "--token", TOKEN, "--data-dir", str(data), "--max-sessions", "6"],
            stdout=log,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, "RUST_LOG": "warn"},
        )
    url = None
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        match = re.search(r"open (http://127\.0\.0\.1:\d+)/", log_path.read_text(errors="replace"))
        if match:
            url = match.group(1)
            break
        if child.poll() is not None:
            break
        time.sleep(0.05)
    assert url, f"the server did not print its URL:\n{log_path.read_text(errors='replace')}"
    yield url
    exited = child.poll()
    child.terminate()
    child.wait(timeout=20)
    if request.session.testsfailed:
        state = "still running" if exited is None else f"had exited with {exited}"
        tail = "".join(log_path.read_text(errors="replace").splitlines(keepends=True)[-40:])
        sys.__stderr__.write(f"\n---- the server {state} at the end; its last output ----\n{tail}\n")


@pytest.fixture()
def client(server: str) -> Iterator[Client]:
    with Client(server, token=TOKEN) as c:
        yield c
        for session in c.sessions():
            session.delete()


@pytest.fixture(scope="session")
def token() -> str:
    """The server's token."""
    return TOKEN


@pytest.fixture(scope="session")
def frame_dump() -> Path:
    return binary("PBF_FRAME_DUMP", "target/release/examples/frame_dump")
