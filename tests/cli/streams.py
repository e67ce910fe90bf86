"""CLI tests of oyk-serve's streams on the wire: §9 frames at the
documented precision (oyk(7) FRAMES); permessage-deflate negotiated with
a client that asks (Debian's python3-websockets) and not with one that
does not, nor by a server started with --no-deflate; the compact
encoding (?format=compact) refused in other spellings, never compressed
by default, and decoded by the pages' own decoder to the §9 frames'
poses (tests/serve/compact-check.mjs, node); GET /api/server's fields
and that they count; and the load generator's own smoke run
(build/bench/wsload: a few dozen viewers for a few seconds, both
encodings, a stalled client; and a 64-bit integer, from a websockets
server of the test's own, read as JSON).

Run with Debian's python3:
    OYK_BIN=build/bin OYK_BENCH=build/bench /usr/bin/python3 tests/cli/streams.py
"""
import asyncio
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

import websockets

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lib  # noqa: E402  (the shared counters and checks)
from lib import ok, eq  # noqa: E402

BIN = os.environ["OYK_BIN"]
BENCH = os.environ.get("OYK_BENCH", os.path.join(os.path.dirname(BIN), "bench"))
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
TMP = tempfile.mkdtemp(prefix="oyk-streams-test-")
WEB = os.path.join(TMP, "web")  # the streams need no pages
os.makedirs(WEB)
with open(os.path.join(WEB, "index.html"), "w") as f:
    f.write("<!doctype html><title>oyk</title>")


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def get_json(port, path):
    with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=10) as r:
        return r.status, json.loads(r.read())


class Server:
    def __init__(self, db, *extra):
        self.port = free_port()
        self.log = open(os.path.join(TMP, f"serve-{self.port}.log"), "w")
        self.p = subprocess.Popen(
            [os.path.join(BIN, "oyk-serve"), "--db", db, "--port", str(self.port),
             "--jobs", "1", "--duration", "1", "--idle-timeout", "5", "--web",
             WEB] + list(extra),
            stdout=subprocess.DEVNULL, stderr=self.log)
        end = time.time() + 60
        while time.time() < end:
            try:
                if get_json(self.port, "/api/biosphere")[1]["residents_count"] == 10:
                    break
            except (OSError, ValueError, KeyError):
                pass
            if self.p.poll() is not None:
                break
            time.sleep(0.2)
        ok("server up with 10 residents", self.p.poll() is None and time.time() < end)

    def stop(self):
        self.p.send_signal(signal.SIGTERM)
        try:
            rc = self.p.wait(30)
        except subprocess.TimeoutExpired:
            self.p.kill()
            rc = "timeout"
        self.log.close()
        return rc


async def take(port, path, n, compression="deflate"):
    """The first n frames (raw messages) and what was negotiated."""
    async with websockets.connect(f"ws://127.0.0.1:{port}{path}", max_size=None,
                                  compression=compression, open_timeout=10) as ws:
        ext = ws.response_headers.get("Sec-WebSocket-Extensions")
        msgs = []
        end = time.time() + 10
        while len(msgs) < n and time.time() < end:
            msgs.append(await asyncio.wait_for(ws.recv(), 5))
        return ext, msgs


async def refused(port, path):
    try:
        async with websockets.connect(f"ws://127.0.0.1:{port}{path}", open_timeout=5):
            return False
    except (websockets.exceptions.InvalidStatusCode,
            websockets.exceptions.InvalidHandshake, ConnectionError):
        return True


NUM = re.compile(r'"(t|uptime|age_seconds)":(-?[0-9.eE+-]+)|"(pos|quat)":\[([^\]]*)\]')


def precision_ok(text):
    """Every time, position and quaternion of a raw frame printed with at
    most its decimals (4, 4, 5) and without an exponent."""
    bad = []
    for m in NUM.finditer(text):
        if m.group(1):
            vals, d = [m.group(2)], 4
        else:
            vals, d = m.group(4).split(","), 5 if m.group(3) == "quat" else 4
        for v in vals:
            if "e" in v.lower() or ("." in v and len(v.split(".")[1]) > d):
                bad.append(v)
    return bad


def main():
    db = os.path.join(TMP, "oykos.db")
    r = subprocess.run([os.path.join(BIN, "oyk-evolve"), "--db", db, "--seed", "1",
                        "--generations", "1", "--duration", "0.5", "--quiet", "-j", "1"],
                       capture_output=True)
    eq("a record", r.returncode, 0)
    with open(db + ".paused", "w") as f:
        f.write("paused\n")
    srv = Server(db)
    port = srv.port
    try:
        # ---- §9 frames at the documented precision, deflate asked for and not ----
        ext, msgs = asyncio.run(take(port, "/biosphere/stream", 30))
        ok("deflate negotiated when asked", ext is not None and "permessage-deflate" in ext, ext)
        frames = [m for m in msgs if not m.startswith('{"type"')]
        ok("world frames", len(frames) >= 10, len(frames))
        for f in frames[:10]:
            j = json.loads(f)
            eq("world frame keys", list(j), ["t", "uptime", "residents"])
            eq("resident keys", list(j["residents"][0])[:4],
               ["creature_id", "lineage", "fitness_origin", "age_seconds"])
            eq("world frame precision", precision_ok(f), [])
        ext, msgs = asyncio.run(take(port, "/biosphere/stream", 5, compression=None))
        eq("no deflate when not asked", ext, None)
        ok("plain frames", any('"residents"' in m for m in msgs))
        ext, msgs = asyncio.run(take(port, "/stream", 20))
        lab = [json.loads(m) for m in msgs if not m.startswith('{"type"')]
        ok("lab frames", len(lab) >= 5, len(lab))
        for m in msgs:
            if not m.startswith('{"type"'):
                eq("lab frame keys", list(json.loads(m)),
                   ["t", "generation", "creature_id", "fitness_so_far", "bodies"])
                eq("lab frame precision", precision_ok(m), [])
                break

        # ---- the compact encoding ----
        ext, msgs = asyncio.run(take(port, "/biosphere/stream?format=compact", 10))
        eq("compact: no deflate by default", ext, None)
        ok("compact: a roster first", isinstance(msgs[0], str) and
           json.loads(msgs[0]).get("type") == "roster", str(msgs[0])[:80])
        ok("compact: binary frames", any(isinstance(m, bytes) for m in msgs))
        r0 = json.loads(msgs[0])
        nb = sum(len(x["bodies"]) for x in r0["residents"])
        for m in msgs:
            if isinstance(m, bytes):
                eq("compact frame length", len(m), 24 + 18 * nb)
                eq("compact frame roster", int.from_bytes(m[:4], "little"), r0["roster"])
                break
        ok("compact: json is §9", any('"residents"' in m for m in
           asyncio.run(take(port, "/biosphere/stream?format=json", 3))[1]))
        for bad in ("/biosphere/stream?format=xml", "/stream?format=", "/nothing?format=compact"):
            ok(f"refused {bad}", asyncio.run(refused(port, bad)))
        r = subprocess.run(["node", os.path.join(ROOT, "tests", "serve", "compact-check.mjs"),
                            "--port", str(port), "--seconds", "3"],
                           capture_output=True, text=True, timeout=60)
        ok("compact decodes to the §9 poses", r.returncode == 0, r.stdout + r.stderr[-500:])
        try:
            s = json.loads(r.stdout)
            ok("compact: World frames matched", s["world_matched"] >= 60, s)
            ok("compact: Lab frames matched", s["lab_matched"] >= 20, s)
            ok("compact: a fifth of the bytes", s["world_compact_kBps"] * 5 < s["world_json_kBps"], s)
        except (ValueError, KeyError) as e:
            ok("compact-check output", False, repr(e))

        # ---- /api/server ----
        async def hold():
            async with websockets.connect(f"ws://127.0.0.1:{port}/biosphere/stream?format=compact") as a, \
                       websockets.connect(f"ws://127.0.0.1:{port}/stream") as b:
                for _ in range(20):
                    await a.recv()
                    await b.recv()
                await asyncio.sleep(1.2)  # a stall check counts the wire bytes
                return get_json(port, "/api/server")
        status, js = asyncio.run(hold())
        eq("/api/server status", status, 200)
        eq("/api/server keys", list(js), ["viewers", "viewers_total", "streams", "bytes_sent",
           "payload_bytes", "bytes_sent_per_second", "payload_bytes_per_second",
           "frames_dropped", "cpu_seconds", "rss_kb", "uptime_seconds", "deflate", "embed", "world_control",
            "exports", "connections", "readers", "rest"])
        eq("/api/server readers keys", list(js["readers"]), ["threads", "queued", "running", "answered",
                                                          "cancelled", "refused", "p50_ms", "p99_ms"])
        eq("/api/server readers at work", js["readers"]["threads"], 2)
        eq("/api/server rest keys", list(js["rest"]), ["rate", "burst", "taken", "refused", "not_modified"])
        eq("/api/server rest share", (js["rest"]["rate"], js["rest"]["burst"], js["rest"]["refused"]),
           (50.0, 200, 0))
        c = js["connections"]
        eq("/api/server connections keys", list(c), ["open", "addresses", "max", "max_per_address",
                                                     "refused", "refused_per_address"])
        ok("/api/server counts the two streams and itself", c["open"] >= 3 and c["addresses"] == 1, c)
        eq("/api/server connection caps", (c["max"], c["max_per_address"], c["refused"]), (4096, 64, 0))
        eq("/api/server viewers", js["viewers"], {"lab": 1, "world": 0, "lab_compact": 0,
                                                  "world_compact": 1})
        eq("/api/server stream keys", list(js["streams"]["world"]),
           ["frames_published", "events_published", "messages_sent", "payload_bytes",
            "wire_bytes", "frames_dropped"])
        ok("/api/server counts frames", js["streams"]["world"]["frames_published"] > 100, js)
        ok("/api/server counts bytes", js["bytes_sent"] > 10000 and js["payload_bytes"] > 10000, js)
        ok("/api/server cpu", js["cpu_seconds"] > 0 and js["rss_kb"] > 1000, js)
        eq("/api/server deflate", js["deflate"], True)
        status, st = get_json(port, "/api/stats")
        eq("/api/stats unchanged", status, 200)
        ok("/api/stats keeps its fields", "residents_count" in st and "viewers" not in st, st)
        time.sleep(0.5)
        eq("/api/server viewers after", get_json(port, "/api/server")[1]["viewers_total"], 0)

        # ---- the load generator's smoke run ----
        wsload = os.path.join(BENCH, "wsload")
        for fmt in ("json", "compact"):
            r = subprocess.run([wsload, "--port", str(port), "--world", "24", "--lab", "12",
                                "--seconds", "3", "--check", "4", "--format", fmt,
                                "--stalled", "--pid", str(srv.p.pid)],
                               capture_output=True, text=True, timeout=120)
            ok(f"wsload {fmt} runs", r.returncode == 0, r.stdout + r.stderr)
            try:
                s = json.loads(r.stdout)
                for k, n in (("world", 24), ("lab", 12)):
                    eq(f"wsload {fmt} {k} opened", s[k]["opened"], n)
                    eq(f"wsload {fmt} {k} wrong", s[k]["bad"], 0)
                    ok(f"wsload {fmt} {k} checked", s[k]["checked"] > 20, s[k])
                    ok(f"wsload {fmt} {k} frames", s[k]["fps_max"] > 5, s[k])
                ok(f"wsload {fmt} server figures", s["server"]["rss_kb"] > 1000, s)
                eq(f"wsload {fmt} stalled client", s["stalled"], "connected")
            except (ValueError, KeyError) as e:
                ok(f"wsload {fmt} output", False, f"{e!r}: {r.stdout}")
        r = subprocess.run([wsload, "--port", "0"], capture_output=True, text=True)
        eq("wsload usage", r.returncode, 2)
    finally:
        eq("clean stop", srv.stop(), 0)

    # ---- a server that offers no compression ----
    srv = Server(db, "--no-deflate")
    try:
        ext, msgs = asyncio.run(take(srv.port, "/biosphere/stream", 3))
        eq("--no-deflate: none negotiated", ext, None)
        eq("--no-deflate: /api/server says so", get_json(srv.port, "/api/server")[1]["deflate"], False)
    finally:
        eq("clean stop (--no-deflate)", srv.stop(), 0)


def wsload_reads_any_integer():
    """JSON has no integer bound, jansson's is int64's: wsload reads a
    64-bit seed (a run's, given by the user) as a real, not as a bad
    message. A websockets server of its own sends run_started events."""
    event = ('{"type":"run_started","run_id":1,"seed":18446744073709551615,'
             '"resumed":true,"generation":3}')

    async def handler(ws, path=None):
        try:
            while True:
                await ws.send(event)
                await asyncio.sleep(0.05)
        except websockets.exceptions.ConnectionClosed:
            pass

    async def run():
        port = free_port()
        async with websockets.serve(handler, "127.0.0.1", port):
            p = await asyncio.create_subprocess_exec(
                os.path.join(BENCH, "wsload"), "--port", str(port), "--world", "1",
                "--lab", "1", "--seconds", "1", "--warmup", "0", "--check", "1",
                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            out, err = await asyncio.wait_for(p.communicate(), 60)
            return p.returncode, out.decode(), err.decode()
    rc, out, err = asyncio.run(run())
    ok("wsload: a 64-bit integer is JSON", rc == 0, out + err)
    try:
        s = json.loads(out)
        ok("wsload: the events were checked", s["lab"]["checked"] >= 5 and
           s["world"]["checked"] >= 5, s)
        eq("wsload: none bad", (s["lab"]["bad"], s["world"]["bad"]), (0, 0))
    except (ValueError, KeyError) as e:
        ok("wsload: its output", False, f"{e!r}: {out}")


try:
    wsload_reads_any_integer()
    main()
finally:
    shutil.rmtree(TMP, ignore_errors=True)
print(f"streams: {lib.passed} passed, {lib.failed} failed")
sys.exit(1 if lib.failed else 0)
