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
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The server's base URL."""
    data = tmp_path_factory.mktemp("recordings")
    exe = binary("PBF_SERVER_BIN", "target/release/pbf-server")
    child = subprocess.Popen(
        [str(exe), "--bind", "127.0.0.1:0", "--no-demo", "--token", TOKEN, "--data-dir", str(data), "--max-sessions", "6"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "RUST_LOG": "warn"},
    )
    url = None
    deadline = time.monotonic() + 30
    assert child.stdout is not None
    while time.monotonic() < deadline:
        line = child.stdout.readline()
        match = re.search(r"open (http://127\.0\.0\.1:\d+)/", line)
        if match:
            url = match.group(1)
            break
        if child.poll() is not None:
            break
    assert url, "the server did not print its URL"
    yield url
    child.terminate()
    child.wait(timeout=20)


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
