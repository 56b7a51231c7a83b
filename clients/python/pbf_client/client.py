"""The client: sessions, recordings and replays over the REST API, and a session's stream.

Every call returns the server's JSON (a session's snapshot is a ``dict``, as ``GET
/api/v1/sessions/{id}`` answers it) or raises :class:`~pbf_client.errors.ApiError` with the
server's ``code``, ``field`` and ``message``.
"""

from __future__ import annotations

import os
from collections.abc import AsyncIterator, Iterator
from typing import Any, Optional, Union
from urllib.parse import quote, urlencode, urlsplit, urlunsplit

import json

import httpx
import websockets
from websockets.asyncio.client import connect as aconnect
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from .errors import ApiError, StreamClosed
from .events import Event, decode_event
from .frames import Frame, decode_frame

SUBPROTOCOL = "pbf.v1"
"""The stream's WebSocket subprotocol."""

Item = Union[Frame, Event]
"""What a stream yields: a frame, or (with ``events=True``) one of its JSON messages."""


def _drop_none(values: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in values.items() if v is not None}


def _item(message: Union[str, bytes], events: bool) -> Optional[Item]:
    """A stream message as what the iterators yield: a frame, an event when ``events``."""
    if isinstance(message, bytes):
        return decode_frame(message)
    return decode_event(message) if events else None


def _ack(frames: int) -> str:
    """The stream's acknowledgement of the first ``frames`` frames (PROTOCOL.md, section 2)."""
    return json.dumps({"type": "ack", "frames": frames})


def _closed(closed: websockets.ConnectionClosedError) -> StreamClosed:
    """A stream that broke, with its close frame's code and reason when it had one."""
    frame = closed.rcvd
    return StreamClosed(frame.code if frame else None, frame.reason if frame else "")


def _refused(error: InvalidStatus) -> ApiError:
    """The API error of a stream the server refused before the upgrade (404, 422, 429, ...)."""
    response = error.response
    try:
        body: Any = json.loads(bytes(response.body or b"").decode())
    except ValueError:
        body = bytes(response.body or b"").decode(errors="replace")
    return ApiError.from_response(response.status_code, body)


class Client:
    """A pbf-server at ``url`` (``http://127.0.0.1:8080``), with its ``--token`` if it has one.

    ``timeout`` (s) bounds every HTTP call; a step batch or a reset of a large scene may take
    longer than the 30 s default: raise it for those.
    """

    def __init__(self, url: str, token: Optional[str] = None, timeout: float = 30.0) -> None:
        self.url = url.rstrip("/")
        self.token = token
        headers = {"authorization": f"Bearer {token}"} if token else {}
        self._http = httpx.Client(base_url=f"{self.url}/api/v1", headers=headers, timeout=timeout)

    def close(self) -> None:
        """Closes the HTTP connection pool."""
        self._http.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # --- HTTP -------------------------------------------------------------------------------

    def request(self, method: str, path: str, body: Optional[dict[str, Any]] = None, **params: Any) -> Any:
        """One API call: ``path`` under ``/api/v1``; the decoded JSON, None for 204."""
        response = self._http.request(method, path, json=body, params=_drop_none(params) or None)
        if response.status_code >= 400:
            try:
                payload: Any = response.json()
            except ValueError:
                payload = response.text
            raise ApiError.from_response(response.status_code, payload)
        if response.status_code == 204 or not response.content:
            return None
        return response.json()

    # --- Sessions ---------------------------------------------------------------------------

    def create_session(
        self,
        scene: Union[str, dict[str, Any]] = "honey_drop",
        params: Optional[dict[str, Any]] = None,
        *,
        particles: Optional[int] = None,
        pace: Optional[str] = None,
        max_steps: Optional[int] = None,
        publish_every: Optional[int] = None,
        loop_when_settled: Optional[bool] = None,
        record: Optional[dict[str, Any]] = None,
        **extra: Any,
    ) -> "Session":
        """Creates a session from a preset name or a scene document, with ``params`` over its
        own (any subset; a ``material`` key works too), ``particles`` for a preset, ``pace``
        (``realtime`` or ``max``), ``max_steps`` (it finishes there). ``record={"name": ...}``
        records from step 0. Other fields of ``POST /sessions`` go in ``extra``."""
        body = _drop_none(
            {
                "scene": scene,
                "params": params,
                "particles": particles,
                "pace": pace,
                "max_steps": max_steps,
                "publish_every": publish_every,
                "loop_when_settled": loop_when_settled,
                "record": record,
                **extra,
            }
        )
        snapshot = self.request("POST", "/sessions", body)
        return Session(self, snapshot["id"], snapshot)

    def sessions(self) -> list["Session"]:
        """Every session, live and replays."""
        return [Session(self, s["id"], s) for s in self.request("GET", "/sessions")]

    def session(self, id: str) -> "Session":
        """The session ``id`` (404 ``not_found`` when there is none)."""
        return Session(self, id, self.request("GET", f"/sessions/{quote(id)}"))

    # --- Recordings -------------------------------------------------------------------------

    def recordings(self) -> list[dict[str, Any]]:
        """Every file of the server's data directory: name, size, frames, duration, ..."""
        return self.request("GET", "/recordings")

    def download_recording(self, name: str, path: Union[str, os.PathLike[str]]) -> int:
        """Saves recording ``name`` to ``path`` (streamed; replaced when it exists); its bytes."""
        written = 0
        with self._http.stream("GET", f"/recordings/{quote(name)}") as response:
            if response.status_code >= 400:
                response.read()
                raise ApiError.from_response(response.status_code, response.json())
            with open(path, "wb") as out:
                for chunk in response.iter_bytes():
                    out.write(chunk)
                    written += len(chunk)
        return written

    def delete_recording(self, name: str) -> None:
        """Deletes recording ``name`` (409 while a session records into it)."""
        self.request("DELETE", f"/recordings/{quote(name)}")

    # --- Replays ----------------------------------------------------------------------------

    def create_replay(
        self,
        recording: str,
        *,
        speed: Optional[float] = None,
        loop: Optional[bool] = None,
        paused: Optional[bool] = None,
    ) -> "Session":
        """Plays recording ``recording`` back as a session (``kind: "replay"``), streamed like
        a live one."""
        body = _drop_none({"recording": recording, "speed": speed, "loop": loop, "paused": paused})
        snapshot = self.request("POST", "/replays", body)
        return Session(self, snapshot["id"], snapshot)

    # --- The stream's URL -------------------------------------------------------------------

    def stream_url(self, id: str, encoding: str = "f32", channel: Optional[str] = None) -> str:
        """The WebSocket URL of session ``id``'s stream."""
        scheme, netloc, path, _, _ = urlsplit(self.url)
        query = _drop_none({"encoding": encoding, "channel": channel, "token": self.token})
        ws_scheme = "wss" if scheme == "https" else "ws"
        return urlunsplit((ws_scheme, netloc, f"{path}/api/v1/sessions/{quote(id)}/stream", urlencode(query), ""))


class Session:
    """A session on the server: ``id`` and its last ``snapshot`` (``refresh`` reads it again).
    Each call answers the session's new snapshot and keeps it."""

    def __init__(self, client: Client, id: str, snapshot: Optional[dict[str, Any]] = None) -> None:
        self.client = client
        self.id = id
        self.snapshot: dict[str, Any] = snapshot or {}

    def __repr__(self) -> str:
        return f"Session({self.id!r}, state={self.snapshot.get('state')!r}, step={self.snapshot.get('step')!r})"

    def _keep(self, snapshot: dict[str, Any]) -> dict[str, Any]:
        self.snapshot = snapshot
        return snapshot

    def _path(self, tail: str = "") -> str:
        return f"/sessions/{quote(self.id)}{tail}"

    @property
    def state(self) -> str:
        """``running``, ``paused``, ``finished`` or ``failed``, as last read."""
        return str(self.snapshot.get("state"))

    @property
    def params(self) -> dict[str, Any]:
        """The parameters in force, as last read."""
        return dict(self.snapshot.get("params", {}))

    def refresh(self) -> dict[str, Any]:
        """Reads the snapshot again."""
        return self._keep(self.client.request("GET", self._path()))

    def set_params(self, params: Optional[dict[str, Any]] = None, **fields: Any) -> dict[str, Any]:
        """Changes parameters live (any subset, from ``params`` and keyword arguments; a
        ``material`` key works too)."""
        return self._keep(self.client.request("PATCH", self._path("/params"), {**(params or {}), **fields}))

    def set_options(self, **options: Any) -> dict[str, Any]:
        """Changes how it runs: ``pace`` (``realtime``, ``max``), ``publish_every``,
        ``max_steps``, ``loop_when_settled``."""
        return self._keep(self.client.request("PATCH", self._path("/options"), options))

    def pause(self) -> dict[str, Any]:
        """Pauses it (409 ``invalid_transition`` unless running)."""
        return self._keep(self.client.request("POST", self._path("/pause"), {}))

    def resume(self) -> dict[str, Any]:
        """Resumes it (a finished replay starts again)."""
        return self._keep(self.client.request("POST", self._path("/resume"), {}))

    def step(self, count: int = 1) -> dict[str, Any]:
        """Steps a paused session ``count`` times (a replay: frames)."""
        return self._keep(self.client.request("POST", self._path("/step"), {"count": count}))

    def reset(self, scene: Union[None, str, dict[str, Any]] = None, params: Optional[dict[str, Any]] = None) -> dict[str, Any]:
        """Starts it again from its scene, or from a new ``scene`` and ``params``."""
        body = _drop_none({"scene": scene, "params": params})
        return self._keep(self.client.request("POST", self._path("/reset"), body))

    def delete(self) -> None:
        """Deletes it (its recording, if any, is finished first)."""
        self.client.request("DELETE", self._path())

    # --- Recording --------------------------------------------------------------------------

    def start_recording(self, name: Optional[str] = None, every: Optional[int] = None, speed: Optional[bool] = None) -> dict[str, Any]:
        """Starts recording it to ``name`` (``.mcap`` added; a generated name when None),
        every ``every`` steps, with speeds unless ``speed`` is False; the snapshot's
        ``recording`` shows its progress."""
        body = _drop_none({"name": name, "every": every, "speed": speed})
        return self._keep(self.client.request("POST", self._path("/recording"), body))

    def stop_recording(self) -> dict[str, Any]:
        """Stops the recording: the file is finished when this returns (the snapshot's
        ``recording`` shows it)."""
        return self._keep(self.client.request("DELETE", self._path("/recording")))

    # --- Replays ----------------------------------------------------------------------------

    def seek(self, step: Optional[int] = None, time: Optional[float] = None) -> dict[str, Any]:
        """A replay: shows the first frame at or after ``step`` (or simulated ``time``, s)."""
        body = _drop_none({"step": step, "time": time})
        return self._keep(self.client.request("POST", f"/replays/{quote(self.id)}/seek", body))

    def set_speed(self, speed: float) -> dict[str, Any]:
        """A replay: plays at ``speed`` x simulated time ([0.1, 10])."""
        return self._keep(self.client.request("PATCH", f"/replays/{quote(self.id)}", {"speed": speed}))

    def set_loop(self, loop: bool) -> dict[str, Any]:
        """A replay: starts again at the end when ``loop``."""
        return self._keep(self.client.request("PATCH", f"/replays/{quote(self.id)}", {"loop": loop}))

    # --- The stream -------------------------------------------------------------------------

    def _stream_url(self, encoding: str, speeds: bool, channel: Optional[str]) -> str:
        return self.client.stream_url(self.id, encoding, channel or ("speed" if speeds else None))

    def frames(
        self,
        *,
        encoding: str = "f32",
        speeds: bool = False,
        channel: Optional[str] = None,
        events: bool = False,
        timeout: Optional[float] = 30.0,
        paced: bool = True,
    ) -> Iterator[Item]:
        """The session's stream: decoded :class:`~pbf_client.frames.Frame` objects (positions
        N x 3 float32; speeds when ``speeds``, or the ``channel`` ``"speed"`` or ``"stretch"``),
        with the JSON messages as typed events when ``events``. Ends when the server closes the
        stream (the session deleted, the server stopping); ``timeout`` (s) bounds the wait for
        each message (TimeoutError). Break out of the loop to close it.

        ``paced`` (default): each frame is acknowledged when the loop asks for the next, and the
        server sends at most 2 unacknowledged, the latest first, so a loop that works on each
        frame gets frames about one loop old, never a backlog. ``paced=False`` takes whatever
        the socket holds (the server still skips frames a slow socket cannot take)."""
        url = self._stream_url(encoding, speeds, channel)
        try:
            opened = connect(url, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=timeout)  # type: ignore[list-item]
        except InvalidStatus as refused:
            raise _refused(refused) from None
        taken = 0
        with opened as socket:
            if paced:
                socket.send(_ack(0))
            while True:
                try:
                    message = socket.recv(timeout=timeout)
                except websockets.ConnectionClosedOK:
                    return
                except websockets.ConnectionClosedError as closed:
                    raise _closed(closed) from None
                item = _item(message, events)
                if item is not None:
                    yield item
                if paced and isinstance(message, bytes):
                    taken += 1
                    socket.send(_ack(taken))

    async def aframes(
        self,
        *,
        encoding: str = "f32",
        speeds: bool = False,
        channel: Optional[str] = None,
        events: bool = False,
        paced: bool = True,
    ) -> AsyncIterator[Item]:
        """:meth:`frames` for asyncio: ``async for frame in session.aframes(): ...``."""
        url = self._stream_url(encoding, speeds, channel)
        try:
            opened = await aconnect(url, subprotocols=[SUBPROTOCOL], max_size=None)  # type: ignore[list-item]
        except InvalidStatus as refused:
            raise _refused(refused) from None
        taken = 0
        async with opened as socket:
            if paced:
                await socket.send(_ack(0))
            while True:
                try:
                    message = await socket.recv()
                except websockets.ConnectionClosedOK:
                    return
                except websockets.ConnectionClosedError as closed:
                    raise _closed(closed) from None
                item = _item(message, events)
                if item is not None:
                    yield item
                if paced and isinstance(message, bytes):
                    taken += 1
                    await socket.send(_ack(taken))
