"""The SDK's exceptions: one family, each with the server's ``code`` and
``message`` (examples/embed-protocol.md lists the codes)."""


class OykosError(Exception):
    """Base of every error the SDK raises on the server's word (or on the
    lack of it). ``code`` is the protocol's code (e.g. ``"unknown-genome"``),
    ``message`` the sentence that says what was wrong."""

    def __init__(self, code, message):
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


class ConnectError(OykosError):
    """The WebSocket could not be opened: nothing listens there, the
    handshake timed out, or the server answered with an HTTP status other
    than 101 and 401 (``status`` holds it then)."""

    def __init__(self, code, message, status=None):
        super().__init__(code, message)
        self.status = status


class AuthError(OykosError):
    """The key was refused (HTTP 401): missing, not an oyk API key,
    unknown, or revoked. ``message`` is the server's reason."""

    def __init__(self, code, message, status=401):
        super().__init__(code, message)
        self.status = status


class ProtocolError(OykosError):
    """The server said something the protocol does not allow (or this SDK
    sent something the server could not read: ``bad-message``)."""


class EmbodyError(OykosError):
    """An ``embody_request`` was refused: ``unknown-genome``,
    ``unknown-lineage``, ``no-genomes``, ``bad-request``,
    ``already-embodied``, ``world-full``, ``unavailable``. The session stays
    open: ask again."""


class QuotaError(EmbodyError):
    """The workspace's tier does not allow it now: ``concurrent-agents``,
    ``daily-quota`` or ``surface-not-allowed``."""


class Timeout(OykosError, TimeoutError):
    """The server did not answer in time (code ``timeout``)."""


class SessionClosed(OykosError):
    """The WebSocket closed. ``close_code`` and ``close_reason`` are the
    close frame's (None when the connection just dropped)."""

    def __init__(self, code, message, close_code=None, close_reason=""):
        super().__init__(code, message)
        self.close_code = close_code
        self.close_reason = close_reason


class LatencyBudgetExceeded(SessionClosed):
    """Three steps in a row went unanswered within the latency budget: the
    server closed the session with code 4029."""


# how an error message's code maps to an exception, when it answers a request
QUOTA_CODES = frozenset({"concurrent-agents", "daily-quota",
                         "surface-not-allowed"})
PROTOCOL_CODES = frozenset({"bad-message"})
# errors that answer a step_action or a release, never an embody_request
STEP_CODES = frozenset({"bad-action", "not-embodied"})


def for_code(code, message):
    """The exception for an ``error`` message that refused a request."""
    if code in QUOTA_CODES:
        return QuotaError(code, message)
    if code in PROTOCOL_CODES:
        return ProtocolError(code, message)
    if code == "latency-budget-exceeded":
        return LatencyBudgetExceeded(code, message, 4029,
                                     "latency-budget-exceeded")
    return EmbodyError(code, message)
