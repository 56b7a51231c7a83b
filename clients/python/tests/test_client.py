"""Every call of the client against the real server, each error path, frames decoded equal
to the reference (Rust) decoder's bit for bit, and the sweep example at a small size.

Run from outside clients/python with ``--import-mode=importlib`` (scripts/test.sh does), so
that ``pbf_client`` is the installed package, not the source beside the tests."""

from __future__ import annotations

import asyncio
import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pbf_client import ApiError, Client, Frame, Hello, ParamsChange, StateChange, Stats, decode_frame
from pbf_client.frames import FrameError

ROOT = Path(__file__).resolve().parents[3]


def wait_for(predicate, what: str, seconds: float = 20.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def test_sessions_every_call(client: Client) -> None:
    session = client.create_session("report2018", {"iterations": 3}, pace="realtime")
    assert session.snapshot["scene"] == "report2018"
    assert session.params["iterations"] == 3
    assert [s.id for s in client.sessions()] == [session.id]
    assert client.session(session.id).snapshot["particles"] == 512

    assert session.set_params(viscosity=0.5)["params"]["viscosity"] == 0.5
    assert session.set_params({"material": "honey_20c"})["params"]["rest_density"] > 1400
    assert session.set_options(pace="max")["options"]["pace"] == "max"
    assert session.pause()["state"] == "paused"
    before = session.snapshot["step"]
    assert session.step(3)["step"] == before + 3
    assert session.resume()["state"] == "running"
    assert session.reset()["step"] == 0
    assert session.refresh()["id"] == session.id
    session.delete()
    assert client.sessions() == []


def test_refusals_carry_the_server_code_field_and_message(client: Client, server: str) -> None:
    with pytest.raises(ApiError) as missing:
        client.session("s999")
    assert (missing.value.status, missing.value.code) == (404, "not_found")

    session = client.create_session("report2018")
    with pytest.raises(ApiError) as bad:
        session.set_params(iterations=0)
    assert (bad.value.status, bad.value.code, bad.value.field) == (422, "invalid_parameter", "iterations")
    assert "[1, 100]" in bad.value.message

    with pytest.raises(ApiError) as transition:
        session.resume()
    assert (transition.value.status, transition.value.code) == (409, "invalid_transition")

    with pytest.raises(ApiError) as unknown:
        client.create_session("no_such_scene")
    assert unknown.value.status == 422 and unknown.value.field == "scene"

    with pytest.raises(ApiError) as stream:
        next(iter(client.session(session.id).frames(channel="density")))
    assert (stream.value.status, stream.value.field) == (422, "channel")

    with pytest.raises(ApiError) as replay:
        client.create_replay("nothing.mcap")
    assert replay.value.status == 404

    with Client(server) as anonymous:
        with pytest.raises(ApiError) as unauthorized:
            anonymous.sessions()
        assert (unauthorized.value.status, unauthorized.value.code) == (401, "unauthorized")


def test_frames_as_numpy_with_speeds_and_typed_events(client: Client) -> None:
    session = client.create_session("report2018", pace="realtime")
    frames = []
    kinds = set()
    for item in session.frames(speeds=True, events=True):
        kinds.add(type(item))
        if isinstance(item, Hello):
            assert item.particles == 512 and item.session == session.id
        if isinstance(item, Frame):
            assert item.positions.shape == (512, 3) and item.positions.dtype == np.float32
            assert item.speeds is not None and item.speeds.shape == (512,)
            frames.append(item)
        if len(frames) >= 5 and Stats in kinds:
            break
    assert {Hello, Frame, Stats} <= kinds
    assert frames[-1].step > frames[0].step
    # State and params changes arrive as events.
    seen: list[object] = []
    deadline = time.monotonic() + 20
    stream = session.frames(events=True)
    for item in stream:
        assert time.monotonic() < deadline, f"no params and state events: {seen}"
        if isinstance(item, Frame) and not seen:
            session.set_params(iterations=5)
            session.pause()
            seen.append("asked")
        if isinstance(item, ParamsChange):
            seen.append(("params", item.params["iterations"]))
        if isinstance(item, StateChange):
            seen.append(("state", item.state))
        if ("params", 5) in seen and ("state", "paused") in seen:
            break
    stream.close()


def test_frames_equal_the_reference_decoder_bit_for_bit(client: Client, tmp_path: Path, frame_dump: Path) -> None:
    session = client.create_session("report2018", pace="realtime")
    files = []
    decoded = []
    for encoding, channel in [("f32", None), ("q16", None), ("f32", "speed"), ("q16", "speed")]:
        for frame in session.frames(encoding=encoding, channel=channel):
            path = tmp_path / f"{encoding}-{channel}.bin"
            path.write_bytes(frame.raw)
            files.append(path)
            decoded.append(frame)
            break
    lines = subprocess.run([str(frame_dump), *map(str, files)], check=True, capture_output=True, text=True).stdout.splitlines()
    assert len(lines) == len(decoded)
    for line, frame in zip(lines, decoded):
        reference = json.loads(line)
        assert reference["step"] == frame.step and reference["encoding"] == frame.encoding
        assert reference["channel"] == frame.channel
        bits = np.array(reference["position_bits"], dtype=np.uint32).view(np.float32).reshape(-1, 3)
        assert np.array_equal(bits.view(np.uint32), frame.positions.view(np.uint32)), frame.encoding
        if frame.values is not None:
            values = np.array(reference["value_bits"], dtype=np.uint32)
            assert np.array_equal(values, frame.values.view(np.uint32))
    # The protocol's worked examples decode as the document says, and bad bytes are refused.
    protocol = (ROOT / "proto/PROTOCOL.md").read_text()
    block = protocol.split("<!-- example: q16 -->")[1].split("```")[1]
    hex_bytes = [b for line in block.splitlines() if line[:5].endswith(":") for b in line[5:].split()]
    example = decode_frame(bytes(int(b, 16) for b in hex_bytes))
    assert example.step == 7 and example.channel == "speed" and example.values is not None
    assert example.values[1] == np.float32(3.0)
    with pytest.raises(FrameError) as refused:
        decode_frame(b"PBFX" + bytes(60))
    assert refused.value.code == "BadMagic"


def test_the_async_stream(client: Client) -> None:
    session = client.create_session("report2018", pace="realtime")

    async def first_frames() -> list[int]:
        steps = []
        async for item in session.aframes(encoding="q16"):
            assert isinstance(item, Frame) and item.positions.shape == (512, 3)
            steps.append(item.step)
            if len(steps) == 3:
                break
        return steps

    steps = asyncio.run(first_frames())
    assert steps == sorted(steps)


def test_a_slow_paced_reader_gets_the_latest_frame_not_a_backlog(client: Client) -> None:
    # A session at max pace publishes hundreds of frames a second; a loop that spends 0.2 s on
    # each frame is sent the latest one each time it asks (PROTOCOL.md, section 2). Unpaced,
    # its first frames were the burst the socket held: consecutive steps, seconds old.
    session = client.create_session("report2018", pace="max")
    steps = []
    for item in session.frames(encoding="q16"):
        assert isinstance(item, Frame)
        steps.append(item.step)
        if len(steps) == 5:
            break
        time.sleep(0.2)
    gaps = [b - a for a, b in zip(steps, steps[1:])]
    # The first two were sent together; from the third on, each is a loop's steps newer.
    assert min(gaps[1:]) >= 20, f"steps of the frames read: {steps}"
    session.delete()


def test_recordings_and_replays(client: Client, tmp_path: Path) -> None:
    session = client.create_session("report2018", pace="max", max_steps=40, record={"name": "py-run", "every": 2})
    assert session.snapshot["recording"]["name"] == "py-run.mcap"
    wait_for(lambda: session.refresh()["state"] == "finished", "the session to finish")
    stopped = wait_for(lambda: session.refresh()["recording"]["state"] in ("finished", "failed") and session.snapshot["recording"], "the recording")
    assert stopped["state"] == "finished"
    listed = {r["name"]: r for r in client.recordings()}
    assert listed["py-run.mcap"]["frames"] >= 10
    size = client.download_recording("py-run.mcap", tmp_path / "run.mcap")
    assert size == (tmp_path / "run.mcap").stat().st_size > 1000
    assert (tmp_path / "run.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"

    replay = client.create_replay("py-run.mcap", paused=True, speed=2.0)
    assert replay.snapshot["kind"] == "replay"
    at_time = replay.seek(time=0.2)
    assert at_time["time"] >= 0.2 - 1e-9 and at_time["step"] > 0
    assert replay.seek(step=20)["step"] == 20
    assert replay.set_speed(5.0)["replay"]["speed"] == 5.0
    assert replay.set_loop(True)["replay"]["loop"] is True
    frame = next(f for f in replay.frames() if isinstance(f, Frame))
    assert frame.step == 20 and frame.positions.shape == (512, 3)
    with pytest.raises(ApiError) as speed:
        replay.set_speed(100.0)
    assert speed.value.field == "speed"
    replay.delete()

    # A running recording cannot be deleted; a stopped one can.
    live = client.create_session("report2018", pace="realtime")
    assert live.start_recording("py-live", every=1, speed=False)["recording"]["state"] == "recording"
    with pytest.raises(ApiError) as busy:
        client.delete_recording("py-live.mcap")
    assert busy.value.status == 409
    assert live.stop_recording()["recording"]["state"] == "finished"
    client.delete_recording("py-live.mcap")
    assert "py-live.mcap" not in {r["name"] for r in client.recordings()}


def test_the_sweep_example(server: str, token: str, tmp_path: Path) -> None:
    out = tmp_path / "sweep.csv"
    example = ROOT / "clients/python/examples/sweep.py"
    subprocess.run(
        [sys.executable, str(example), server, "--token", token, "--viscosity", "0", "5", "--iterations", "2", "4",
         "--particles", "300", "--steps", "30", "--out", str(out)],
        check=True,
        timeout=300,
    )
    rows = list(csv.DictReader(out.open()))
    assert [(float(r["viscosity"]), int(r["iterations"])) for r in rows] == [(0, 2), (0, 4), (5, 2), (5, 4)]
    for row in rows:
        assert 0 <= float(row["max_compression"]) < 1
        assert float(row["spread_radius_m"]) > 0
        assert row["recording"].endswith(".mcap")
