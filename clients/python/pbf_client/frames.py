"""The binary particle frames of the ``pbf.v1`` stream, decoded into numpy arrays.

The layout is the server's ``proto/PROTOCOL.md`` (section 4): a 64-byte little-endian header,
then the positions as ``f32`` x 3 or as ``u16`` x 3 quantised inside the frame's bounding box,
then optionally one ``u8`` per particle of a channel (speed in m/s, or stretch). Decoding
follows the reference decoder: q16 and the channel are dequantised in float64 and rounded once
to float32, so the arrays equal the Rust decoder's bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

HEADER_BYTES = 64
"""Bytes before the payload."""
FRAME_VERSION = 1
"""The frame layout version this decoder reads."""
_MAGIC = b"PBFF"
_FLAG_SPEED = 0b01
_FLAG_STRETCH = 0b10


class FrameError(ValueError):
    """Bytes that are not a valid frame; ``code`` is the name of the Rust ``FrameError``."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class Frame:
    """One decoded frame."""

    step: int
    """Steps the simulation had taken."""
    time: float
    """Simulated time, s."""
    encoding: str
    """``"f32"`` (exact) or ``"q16"`` (within (max - min) / 65535 per axis)."""
    positions: np.ndarray
    """N x 3 float32, metres."""
    channel: Optional[str]
    """``"speed"``, ``"stretch"`` or None: what ``values`` holds."""
    values: Optional[np.ndarray]
    """N float32: speeds (m/s) or stretches (tr(c) - 3), within channel_scale / 510; None
    without a channel."""
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]]
    """The frame's bounding box (min, max), metres."""
    raw: bytes
    """The frame's bytes as received."""

    @property
    def count(self) -> int:
        """Particles in the frame."""
        return int(self.positions.shape[0])

    @property
    def speeds(self) -> Optional[np.ndarray]:
        """The speeds, m/s, when the frame carries the speed channel."""
        return self.values if self.channel == "speed" else None


def decode_frame(data: bytes) -> Frame:
    """Decodes and checks one whole frame, refusing what the reference decoder refuses
    (``FrameError`` with its code: ``Truncated``, ``BadMagic``, ``UnsupportedVersion``,
    ``UnknownKind``, ``ReservedBitsSet``, ``TwoChannels``, ``UnknownEncoding``,
    ``TrailingBytes``)."""
    data = bytes(data)
    if len(data) < HEADER_BYTES:
        raise FrameError("Truncated", f"{len(data)} bytes, a header needs {HEADER_BYTES}")
    if data[:4] != _MAGIC:
        raise FrameError("BadMagic", "the first four bytes are not PBFF")
    header = np.frombuffer(data, dtype=np.uint8, count=HEADER_BYTES)
    version = int.from_bytes(data[4:6], "little")
    if version != FRAME_VERSION:
        raise FrameError("UnsupportedVersion", f"frame version {version}, this decoder reads 1")
    if data[6] != 1:
        raise FrameError("UnknownKind", f"frame kind {data[6]}")
    flags = data[7]
    if flags & ~(_FLAG_SPEED | _FLAG_STRETCH):
        raise FrameError("ReservedBitsSet", "reserved flag bits are set")
    if flags == _FLAG_SPEED | _FLAG_STRETCH:
        raise FrameError("TwoChannels", "flag bits 0 and 1 are both set")
    encoding_byte = data[28]
    if encoding_byte not in (0, 1):
        raise FrameError("UnknownEncoding", f"encoding {encoding_byte}")
    if header[29:32].any() or header[60:64].any():
        raise FrameError("ReservedBitsSet", "reserved header bytes are set")
    step = int.from_bytes(data[8:16], "little")
    time = float(np.frombuffer(data, dtype="<f8", count=1, offset=16)[0])
    count = int.from_bytes(data[24:28], "little")
    lo = np.frombuffer(data, dtype="<f4", count=3, offset=32)
    hi = np.frombuffer(data, dtype="<f4", count=3, offset=44)
    scale = float(np.frombuffer(data, dtype="<f4", count=1, offset=56)[0])
    channel = {0: None, _FLAG_SPEED: "speed", _FLAG_STRETCH: "stretch"}[flags]
    per_particle = 12 if encoding_byte == 0 else 6
    expected = HEADER_BYTES + count * per_particle + (count if channel else 0)
    if len(data) < expected:
        raise FrameError("Truncated", f"{len(data)} bytes, the frame needs {expected}")
    if len(data) > expected:
        raise FrameError("TrailingBytes", f"{len(data)} bytes, the frame has {expected}")
    split = HEADER_BYTES + count * per_particle
    if encoding_byte == 0:
        positions = np.frombuffer(data, dtype="<f4", count=3 * count, offset=HEADER_BYTES)
        positions = positions.reshape(count, 3).astype(np.float32)
    else:
        q = np.frombuffer(data, dtype="<u2", count=3 * count, offset=HEADER_BYTES).reshape(count, 3)
        lo64 = lo.astype(np.float64)
        step64 = (hi.astype(np.float64) - lo64) / 65535.0
        positions = (lo64 + q.astype(np.float64) * step64).astype(np.float32)
    values = None
    if channel:
        q = np.frombuffer(data, dtype=np.uint8, count=count, offset=split)
        values = (q.astype(np.float64) * (scale / 255.0)).astype(np.float32)
    return Frame(
        step=step,
        time=time,
        encoding="f32" if encoding_byte == 0 else "q16",
        positions=positions,
        channel=channel,
        values=values,
        bounds=(tuple(float(v) for v in lo), tuple(float(v) for v in hi)),  # type: ignore[arg-type]
        raw=data,
    )
