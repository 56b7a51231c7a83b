"""The ``pbf.v1`` stream's JSON messages as typed events (PROTOCOL.md, section 3)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Optional, Union


@dataclass(frozen=True)
class Hello:
    """The first message: the session, its particle count, parameters and container."""

    session: str
    particles: int
    params: dict[str, Any]
    container: dict[str, Any]
    encoding: str


@dataclass(frozen=True)
class Stats:
    """A step's statistics (at most 10 a second): ``step``, ``time`` (s), compression and
    density error (fractions), ``max_speed`` (m/s), ``steps_per_s``; every field sent is in
    ``fields``."""

    step: int
    time: float
    mean_compression: Optional[float]
    max_compression: Optional[float]
    max_speed: Optional[float]
    steps_per_s: Optional[float]
    fields: dict[str, Any] = field(repr=False)


@dataclass(frozen=True)
class StateChange:
    """The session's state changed: ``running``, ``paused``, ``finished`` or ``failed``."""

    state: str
    reason: Optional[str]


@dataclass(frozen=True)
class ParamsChange:
    """The session's parameters changed (by anyone)."""

    params: dict[str, Any]


@dataclass(frozen=True)
class StreamError:
    """The server's error message on the stream (``code``, ``message``)."""

    code: str
    message: str


@dataclass(frozen=True)
class Unknown:
    """A message type this client does not know (the protocol may add types)."""

    type: str
    fields: dict[str, Any]


Event = Union[Hello, Stats, StateChange, ParamsChange, StreamError, Unknown]
"""Any JSON message of the stream."""


def decode_event(text: str) -> Event:
    """The event a text message stands for."""
    m = json.loads(text)
    kind = m.get("type", "")
    if kind == "hello":
        return Hello(m["session"], int(m["particles"]), m["params"], m["container"], m["encoding"])
    if kind == "stats":
        return Stats(
            step=int(m["step"]),
            time=float(m["time"]),
            mean_compression=m.get("mean_compression"),
            max_compression=m.get("max_compression"),
            max_speed=m.get("max_speed"),
            steps_per_s=m.get("steps_per_s"),
            fields=m,
        )
    if kind == "state":
        return StateChange(m["state"], m.get("reason"))
    if kind == "params":
        return ParamsChange(m["params"])
    if kind == "error":
        return StreamError(str(m.get("code", "")), str(m.get("message", "")))
    return Unknown(kind, m)
