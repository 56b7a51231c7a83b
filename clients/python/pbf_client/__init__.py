"""pbf_client: a typed Python client for pbf-server.

>>> from pbf_client import Client
>>> client = Client("http://127.0.0.1:8080")            # doctest: +SKIP
>>> session = client.create_session("report2018")        # doctest: +SKIP
>>> for frame in session.frames():                       # doctest: +SKIP
...     print(frame.step, frame.positions.shape)         # (512, 3) float32

- :class:`Client`: sessions, recordings and replays over HTTP (httpx).
- :class:`Session`: one session's calls, and its ``pbf.v1`` stream as numpy arrays
  (``frames()``, and ``aframes()`` for asyncio; websockets).
- :class:`ApiError`: a refusal, with the server's ``code``, ``field`` and ``message``.
"""

from .client import Client, Item, Session
from .errors import ApiError, PbfError, StreamClosed
from .events import Event, Hello, ParamsChange, StateChange, Stats, StreamError, Unknown
from .frames import Frame, FrameError, decode_frame

__all__ = [
    "ApiError",
    "Client",
    "Event",
    "Frame",
    "FrameError",
    "Hello",
    "Item",
    "ParamsChange",
    "PbfError",
    "Session",
    "StateChange",
    "Stats",
    "StreamClosed",
    "StreamError",
    "Unknown",
    "decode_frame",
]
