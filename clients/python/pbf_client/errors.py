"""The errors a call can raise: the server's refusals carry its ``code``, ``field`` and
``message`` (the REST API's ``{"error": {...}}`` body)."""

from __future__ import annotations

from typing import Any, Optional


class PbfError(Exception):
    """Anything this client raises on purpose."""


class ApiError(PbfError):
    """The server refused a request: HTTP ``status``, its ``code`` (``not_found``,
    ``invalid_parameter``, ``invalid_transition``, ``limit_reached``, ...), the ``field`` it
    names (None when the refusal is not about one field) and its ``message``, which says what
    is allowed."""

    def __init__(self, status: int, code: str, message: str, field: Optional[str] = None) -> None:
        super().__init__(f"{status} {code}: {message}" + (f" (field {field})" if field else ""))
        self.status = status
        self.code = code
        self.message = message
        self.field = field

    @classmethod
    def from_response(cls, status: int, body: Any) -> "ApiError":
        """The error a response's body describes (or a plain one when it is not the API's)."""
        error = body.get("error") if isinstance(body, dict) else None
        if isinstance(error, dict):
            return cls(status, str(error.get("code", "unknown")), str(error.get("message", "")), error.get("field"))
        return cls(status, "http_error", str(body)[:200])


class StreamClosed(PbfError):
    """The stream ended: the session was deleted, the server stopped, or the connection broke.
    ``code`` and ``reason`` are the WebSocket close frame's (1001 when the server goes away or
    the session is deleted)."""

    def __init__(self, code: Optional[int], reason: str) -> None:
        super().__init__(f"the stream closed ({code}): {reason}")
        self.code = code
        self.reason = reason
