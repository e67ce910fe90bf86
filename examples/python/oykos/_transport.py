"""The WebSocket under a World: an asyncio loop in a background thread
(Debian's python3-websockets 10.4 has the asyncio API only), a thread-safe
inbox the synchronous side reads, and an outbox the loop writes in order.

The loop thread also answers observations with zero torque while no
``agent.run()`` is iterating (``idle_joints`` > 0, ``driving`` false): the
World does not wait, and three unanswered steps in a row end the session,
so the time between ``embody()`` and ``run()`` (or between two runs) must
not count against the user."""
import asyncio
import json
import queue
import threading
import time

import websockets
import websockets.exceptions
from websockets.legacy.client import WebSocketClientProtocol

from .errors import AuthError, ConnectError, ProtocolError, Timeout

SUBPROTOCOL = "oykos.embed.v1"


class Refused(Exception):
    """The handshake got an HTTP answer other than 101, with its body."""

    def __init__(self, status, body):
        super().__init__(f"HTTP {status}")
        self.status = status
        self.body = body


class Closed:
    """What the inbox holds last: the socket is gone."""

    def __init__(self, code, reason):
        self.code = code
        self.reason = reason


class Garbled:
    """A message that is not a JSON object (the server must never send
    one)."""

    def __init__(self, what):
        self.what = what


class _Protocol(WebSocketClientProtocol):
    """websockets reads only the status line and headers of a refusal; the
    server's reason (``unknown key``, ``revoked key``, ...) is in the body,
    so read it before the connection is dropped."""

    async def read_http_response(self):
        status, headers = await super().read_http_response()
        if status == 101:
            return status, headers
        body = b""
        try:
            n = int(headers.get("Content-Length", "-1"))
            if n >= 0:
                body = await asyncio.wait_for(
                    self.reader.readexactly(min(n, 4096)), 2)
            else:
                body = await asyncio.wait_for(self.reader.read(4096), 2)
        except (ValueError, asyncio.TimeoutError, asyncio.IncompleteReadError,
                OSError):
            pass
        raise Refused(status, body.decode("utf-8", "replace").strip())


class Connection:
    def __init__(self, url, api_key, open_timeout):
        self.url = url
        self.inbox = queue.Queue()
        self._back = []
        self.idle_joints = 0      # answer observations with zeros: n_joints
        self.driving = False      # a run() is iterating: never answer for it
        self.idle_enabled = True
        self._ws = None
        self._outbox = None
        self._closing = False
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name="oykos-ws",
                                        daemon=True)
        self._thread.start()
        fut = asyncio.run_coroutine_threadsafe(
            self._open(url, [SUBPROTOCOL, f"{SUBPROTOCOL}+key.{api_key}"],
                       open_timeout), self._loop)
        try:
            fut.result()
        except BaseException:
            self._stop()
            raise

    # ---- the loop thread ----

    def _run(self):
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_forever()
        finally:
            self._loop.close()

    async def _open(self, url, subprotocols, open_timeout):
        try:
            ws = await websockets.connect(
                url, subprotocols=subprotocols, create_protocol=_Protocol,
                open_timeout=open_timeout, close_timeout=2, compression=None,
                max_size=4 * 2**20)
        except Refused as e:
            reason = e.body.splitlines()[0] if e.body else ""
            if e.status == 401:
                raise AuthError("unauthorized", reason or "HTTP 401: the key "
                                "was refused") from None
            raise ConnectError(f"http-{e.status}", f"{url}: the server "
                               f"answered HTTP {e.status}" +
                               (f": {reason}" if reason else ""),
                               e.status) from None
        except asyncio.TimeoutError:
            raise Timeout("timeout", f"{url}: no handshake within "
                          f"{open_timeout:g} s") from None
        except websockets.exceptions.InvalidURI as e:
            raise ValueError(f"{url}: not a ws:// or wss:// URL ({e})") from None
        except websockets.exceptions.InvalidMessage:
            raise ProtocolError("bad-handshake", f"{url}: the server dropped "
                                "the connection during the handshake (is "
                                "this an /embed/v1 endpoint?)") from None
        except websockets.exceptions.InvalidHandshake as e:
            raise ProtocolError("bad-handshake", f"{url}: {e}") from None
        except OSError as e:
            raise ConnectError("unreachable", f"{url}: {e.strerror or e}") from None
        if ws.subprotocol != SUBPROTOCOL:
            await ws.close()
            raise ProtocolError("bad-handshake", f"{url}: the server did not "
                                f"accept the {SUBPROTOCOL} subprotocol (is "
                                "this an /embed/v1 endpoint?)")
        self._ws = ws
        self._outbox = asyncio.Queue()
        self._loop.create_task(self._reader())
        self._loop.create_task(self._writer())

    async def _reader(self):
        ws = self._ws
        try:
            async for text in ws:
                if isinstance(text, bytes):
                    self.inbox.put(Garbled("a binary message"))
                    continue
                try:
                    msg = json.loads(text)
                except ValueError:
                    self.inbox.put(Garbled(f"not JSON: {text[:80]!r}"))
                    continue
                if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
                    self.inbox.put(Garbled(f"no type: {text[:80]!r}"))
                    continue
                self._idle(msg)
                self.inbox.put(msg)
        except websockets.exceptions.ConnectionClosed:
            pass
        finally:
            self.idle_joints = 0
            self._outbox.put_nowait(None)
            self.inbox.put(Closed(ws.close_code, ws.close_reason))

    def _idle(self, msg):
        t = msg["type"]
        if t == "embody_grant":
            n = msg.get("n_joints")
            self.idle_joints = n if self.idle_enabled and isinstance(n, int) else 0
        elif t == "terminated" and not msg.get("respawn"):
            self.idle_joints = 0
        if t == "step_observation":
            msg["_rx"] = time.monotonic()
        if (t == "step_observation" and self.idle_joints and not self.driving
              and isinstance(msg.get("step"), int)):
            zeros = ",".join(["0"] * self.idle_joints)
            self._outbox.put_nowait('{"type":"step_action","step":%d,'
                                    '"action":[%s]}' % (msg["step"], zeros))
            msg["_answered"] = True   # the SDK's mark, not the server's

    async def _writer(self):
        while True:
            text = await self._outbox.get()
            if text is None:
                return
            try:
                await self._ws.send(text)
            except websockets.exceptions.ConnectionClosed:
                return

    # ---- the caller's thread ----

    def send(self, text):
        """Queue one text message (in order); False when the socket is
        gone."""
        if self._ws is None or self._closing or self._loop.is_closed():
            return False
        try:
            self._loop.call_soon_threadsafe(self._outbox.put_nowait, text)
        except RuntimeError:   # the loop stopped meanwhile
            return False
        return True

    def get(self, timeout=None):
        """The next message (a dict, Closed or Garbled); queue.Empty at
        timeout."""
        if self._back:
            return self._back.pop()
        return self.inbox.get(timeout=timeout)

    def unget(self, msg):
        """Put back the message get() returned last (the caller's thread
        is the only reader)."""
        self._back.append(msg)

    def pending(self):
        return bool(self._back) or not self.inbox.empty()

    def close(self, code=1000, reason=""):
        if self._closing:
            return
        self._closing = True
        if self._ws is not None and not self._loop.is_closed():
            fut = asyncio.run_coroutine_threadsafe(self._ws.close(code, reason),
                                                   self._loop)
            try:
                fut.result(5)
            except Exception:   # closed already, or the peer is gone
                pass
        self._stop()

    def _stop(self):
        if not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(self._loop.stop)
            except RuntimeError:
                pass
        if threading.current_thread() is not self._thread:
            self._thread.join(5)
