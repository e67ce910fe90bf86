"""Hostile clients against a live oyk-serve (loopback only, bounded): each
does one attack of issue 16's findings and then checks the server: its RSS
bounded, /api/stats answering, other clients' steps and frames going on,
quotas holding, the record intact.

- a junk flood from a free key that does not read its replies: taken at
  the session's fair share, no faster; RSS grows by at most 16 MB
- sandbox churn: embody in a sandbox, release, keep the socket; never
  more sandbox processes than the paid quota (4); a key's sockets capped
  (429 past them); idle sessions closed with 4008
- a flood of bad actions from one workspace while another's agent keeps
  its steps and a World viewer its frames; the World's control channel
  is not flooded (one zero action per observed step at most)
- 60 unread exports from one address, and 30 from ten: only the caps
  stream (2 a client, 8 in all), the rest refused with 429 or 503 and
  Retry-After; file descriptors bounded; a slow reader's export is cut
  at --export-max-life and its snapshot let go
- admin token guesses: five wrong ones from an address, then 429 with
  Retry-After (the right one too, until the minute is over); a POST body
  or request headers that trickle in are cut after 10 s
- connection caps: 64 idle sockets from one address, then the next is
  answered 429 with its reason while another address is served; behind a
  trusted proxy (loopback) X-Forwarded-For names the client for the
  per-client limits, from anyone else it is ignored; a server of
  --max-connections 16 answers the 17th with 503

Run with Debian's python3 (python3-websockets):
    OYK_BIN=build/bin /usr/bin/python3 tests/cli/hostile.py
OYK_TEST_PORT sets the port (default 8767). Helpers are embed.py's.
"""
import asyncio
import json
import os
import shutil
import socket
import subprocess
import sys
import time

import websockets

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import embed as E  # noqa: E402  (the embedding tests' client and server)

ok, eq, q, get_json = E.ok, E.eq, E.q, E.get_json


def sandboxes():
    r = subprocess.run(["pgrep", "-f", "oyk-biosphere --sandbox"],
                       capture_output=True, text=True)
    return len(r.stdout.split())


async def close_of(ws, timeout=15):
    """Read until the server closes: (messages, close code, reason)."""
    seen = []
    end = time.monotonic() + timeout
    try:
        while time.monotonic() < end:
            seen.append(json.loads(await asyncio.wait_for(ws.recv(), max(0.01, end - time.monotonic()))))
    except websockets.exceptions.ConnectionClosed as e:
        return seen, e.code, e.reason
    except asyncio.TimeoutError:
        pass
    return seen, None, None


async def junk_flood(keys, seconds=4):
    """Junk as fast as the socket takes it, no reply read meanwhile: the
    server takes it at the session's fair share (3 x 60 + 30 a second,
    bursts of 2 s), the rest waits in TCP at the flooder's cost. (A
    client past the bound of what waits for it is closed with 1008:
    tests/unit/test_agents.c.)"""
    before = get_json("/api/server")
    ws = await websockets.connect(E.URL, subprotocols=E.subprotocols(keys["free"]),
                                  max_size=2 ** 22)
    await ws.recv()  # session_open
    ws.transport.pause_reading()
    sent, stats_worst, t0 = 0, 0.0, time.monotonic()
    try:
        while time.monotonic() - t0 < seconds:
            await asyncio.wait_for(ws.send("x"), 1.0)
            sent += 1
            if sent % 2000 == 0:
                t1 = time.monotonic()
                get_json("/api/stats")
                stats_worst = max(stats_worst, time.monotonic() - t1)
    except (websockets.exceptions.ConnectionClosed, asyncio.TimeoutError):
        pass
    took = time.monotonic() - t0
    mid = get_json("/api/server")
    ws.transport.resume_reading()
    replies, end = 0, time.monotonic() + 1.5  # (the backlog goes on at its share)
    try:
        while time.monotonic() < end:
            m = json.loads(await asyncio.wait_for(ws.recv(), max(0.01, end - time.monotonic())))
            replies += m.get("code") == "bad-message"
    except (asyncio.TimeoutError, websockets.exceptions.ConnectionClosed):
        pass
    await ws.close()
    grew = (mid["rss_kb"] - before["rss_kb"]) / 1024
    paced = mid["embed"]["reading_paused"] - before["embed"]["reading_paused"]
    share = 3 * 60 + 30
    print(f"  junk flood: {sent} messages in {took:.1f} s, {replies} answered (its share: "
          f"{share}/s, bursts of {2 * share}); its reading paused {paced} times; RSS "
          f"{before['rss_kb'] / 1024:.1f} -> {mid['rss_kb'] / 1024:.1f} MB; "
          f"/api/stats at worst {stats_worst * 1e3:.0f} ms")
    ok("the flood was a flood", sent > 5 * share * seconds, sent)
    ok("it was taken at its share, no faster", replies <= share * (took + 1.5) + 2 * share,
       (replies, took))
    ok("and taken", replies >= share, replies)
    ok("its reading paused", paced > 0, paced)
    ok("RSS grew by at most 16 MB", grew <= 16, f"{grew:.1f} MB")
    ok("/api/stats answered during the flood", stats_worst < 5, stats_worst)


async def sandbox_churn(db, keys):
    """Embody in a sandbox, release, keep the socket open: ten times."""
    most, held = 0, []
    for i in range(10):
        c = await E.Client.open(keys["paid"])
        held.append(c)
        # (10 Hz and the longest budget: this is about processes, not
        # latency, and must hold on a loaded machine and under ASan)
        req = dict(surface="sandbox", body={"source": "random"}, name=f"churn{i}",
                   step_hz=10, latency_budget_ms=100)
        g = await c.embody(**req)
        if g.get("code") == "concurrent-agents":
            # the last sandboxes still being stopped count: wait, once
            await asyncio.sleep(1.5)
            g = await c.embody(**req)
        eq(f"churn {i}: granted", g.get("type"), "embody_grant")
        if g.get("type") != "embody_grant":
            break
        await c.drive(0.3, lambda m: [0.0] * g["n_joints"])
        now = sandboxes()  # its own, and any still being stopped
        ok(f"churn {i}: its sandbox runs", now >= 1, now)
        most = max(most, now)
        await c.send(type="release")
        eq(f"churn {i}: released", (await c.expect("terminated"))["reason"], "released")
        most = max(most, sandboxes())
    await asyncio.sleep(1.5)
    left = sandboxes()
    print(f"  sandbox churn: at most {most} sandbox processes, {left} left after 1.5 s")
    ok("never more sandboxes than the quota", most <= 4, most)
    eq("a released session's sandbox stops", left, 0)
    st = get_json("/api/server")["embed"]
    eq("none stopping", st["sandboxes_stopping"], 0)
    for c in held:
        await c.close()
    await asyncio.sleep(0.5)
    # the key's sockets are capped (paid: 2 x 4 + 2 = 10), with a reason
    ten = [await E.Client.open(keys["paid"]) for _ in range(10)]
    try:
        ws = await websockets.connect(E.URL, subprotocols=E.subprotocols(keys["paid"]))
        await ws.close()
        ok("an eleventh socket refused", False, "connected")
    except websockets.exceptions.InvalidStatusCode as e:
        eq("an eleventh socket refused: 429", e.status_code, 429)
    for c in ten:
        await c.close()
    await asyncio.sleep(0.5)
    # four at once, a fifth refused, all in sandboxes
    cs = [await E.Client.open(keys["paid"]) for _ in range(5)]
    gs = [await c.embody(surface="sandbox", body={"source": "random"}, step_hz=1) for c in cs]
    eq("four sandboxes, a fifth refused", [g.get("code", g["type"]) for g in gs],
       ["embody_grant"] * 4 + ["concurrent-agents"])
    await asyncio.sleep(1.0)
    ok("four sandbox processes", sandboxes() <= 4, sandboxes())
    # closing them all at once does not hold the service thread
    t0 = time.monotonic()
    for c in cs:
        c.ws.transport.abort()
    get_json("/api/stats")
    took = time.monotonic() - t0
    ok("closing four sandboxes does not wait on them", took < 1.0, f"{took:.2f} s")
    await asyncio.sleep(2.0)
    eq("their sandboxes stopped", sandboxes(), 0)
    eq("sandbox sessions recorded",
       q(db, "SELECT count(*) FROM embed_sessions WHERE surface = 'sandbox' AND ended_at IS NULL"),
       [(0,)])


async def idle_sessions(keys):
    ws = await websockets.connect(E.URL, subprotocols=E.subprotocols(keys["free"]))
    t0 = time.monotonic()
    seen, code, reason = await close_of(ws, timeout=20)
    took = time.monotonic() - t0
    eq("an idle session is closed with 4008", (code, reason), (4008, "idle"))
    ok("told why", [m.get("code") for m in seen[-1:]] == ["idle"], seen[-2:])
    ok("after --embed-idle (5 s)", 4 < took < 15, f"{took:.1f} s")


async def action_flood(keys):
    flooder = await E.Client.open(keys["free"])
    # (it answers its own steps between the bursts, so the flood lasts:
    # 20 Hz, and the longest budget)
    gf = await flooder.embody(name="flooder", body={"source": "random"},
                              step_hz=20, latency_budget_ms=100)
    eq("flooder embodied", gf.get("type"), "embody_grant")
    steady = await E.Client.open(keys["paid"])
    # (its budget the longest, 100 ms: three floods of the service thread
    # that long in a row would close it; still a test under ASan)
    gs = await steady.embody(name="steady", latency_budget_ms=100)
    eq("steady embodied", gs.get("type"), "embody_grant")
    before = get_json("/api/server")
    frames = reconnects = 0
    async with websockets.connect(f"ws://127.0.0.1:{E.PORT}/biosphere/stream",
                                  max_size=2 ** 24) as viewer:
        async def count():
            nonlocal frames
            async for text in viewer:
                if text.startswith('{"t"'):
                    frames += 1
        counter = asyncio.get_running_loop().create_task(count())
        # the flood: wrong lengths for steps it has answered already (its
        # reader task answers each observation in time, so it keeps its
        # body, and reads every reply, so it is not closed for overflow),
        # as fast as the socket takes them; each once cost the World a
        # zero action on its control channel
        bad = json.dumps({"type": "step_action", "step": 0, "action": [0.0] * 40})

        # (its own errors come before its observations, so it answers
        # them late and is soon closed for skips: it comes back, embodied
        # again, until the time is up; a flood costs the flooder)
        async def flood(seconds):
            nonlocal flooder, gf, reconnects
            end, n, answered = time.monotonic() + seconds, 0, -1
            while time.monotonic() < end:
                last = max([m["step"] for m in flooder.seen[-50:]
                            if m.get("type") == "step_observation"] or [0])
                try:
                    if last > answered:
                        await flooder.ws.send(json.dumps({"type": "step_action", "step": last,
                                                          "action": [0.0] * gf["n_joints"]}))
                        answered = last
                    for k in range(50):
                        await flooder.ws.send(bad.replace('"step": 0',
                                                          f'"step": {max(0, last - 10 - k % 3)}'))
                        n += 1
                except websockets.exceptions.ConnectionClosed:
                    flooder.reader.cancel()
                    flooder = await E.Client.open(keys["free"])
                    gf = await flooder.embody(name="flooder", body={"source": "random"},
                                              step_hz=20, latency_budget_ms=100)
                    answered = -1
                    reconnects += 1
                await asyncio.sleep(0)
            return n
        flood_task = asyncio.get_running_loop().create_task(flood(4.0))
        obs, stop = await steady.drive(4.0, lambda m: [0.1] * gs["n_joints"],
                                       stop_on=("terminated",))
        n = await flood_task
        counter.cancel()
    after = get_json("/api/server")
    skipped = [m for m in steady.seen if m.get("type") == "step_skipped"]
    wc = after["world_control"]
    print(f"  action flood: {n} bad actions in 4 s ({reconnects} reconnects); the steady agent {len(obs)} steps, "
          f"{len(skipped)} skipped; World viewer {frames / 4:.1f} frames/s; World control "
          f"queue {wc['queued_bytes']} B, refused {wc['refused_writes'] - before['world_control']['refused_writes']}")
    ok("the flood was a flood", n > 2000, n)
    eq("the steady agent kept its body", stop, None)
    ok("its steps came", len(obs) > 120, len(obs))
    ok("it was not closed for skips", all(m["consecutive"] < 3 for m in skipped), skipped[-3:])
    ok("the World's frames kept coming", frames > 100, frames)
    eq("the World's control channel never refused", wc["refused_writes"],
       before["world_control"]["refused_writes"])
    await steady.send(type="release")
    await steady.expect("terminated", timeout=20)
    await steady.close()
    try:  # (the flooder may be closed for its own lateness meanwhile)
        await flooder.send(type="release")
        await flooder.expect("terminated", timeout=20,
                             skip=("step_observation", "step_skipped", "error"))
    except websockets.exceptions.ConnectionClosed:
        pass
    await flooder.close()


EXPORT = b"GET /api/dataset/exports?table=genomes&format=jsonl HTTP/1.1\r\nHost: x\r\n\r\n"


def raw_export(source="127.0.0.1", rcvbuf=None, forwarded=None):
    s = socket.socket()
    if rcvbuf:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.bind((source, 0))
    s.connect(("127.0.0.1", E.PORT))
    req = EXPORT
    if forwarded:
        req = req.replace(b"\r\n\r\n", f"\r\nX-Forwarded-For: {forwarded}\r\n\r\n".encode())
    s.sendall(req)
    return s


def status_of(s):
    s.settimeout(10)
    head = b""
    while b"\r\n" not in head:
        got = s.recv(1)
        if not got:
            break
        head += got
    return int(head.split()[1]) if head.startswith(b"HTTP/1.1") else None


def fds(pid):
    return len(os.listdir(f"/proc/{pid}/fd"))


def unread_exports(server, first=True):
    base = fds(server.pid)
    socks = [raw_export() for _ in range(60)]
    time.sleep(1.0)
    t0 = time.monotonic()
    st = get_json("/api/server")
    took = time.monotonic() - t0
    during = fds(server.pid)
    codes = [status_of(s) for s in socks]
    print(f"  60 unread exports from one address: {codes.count(200)} streaming, "
          f"{codes.count(429)} refused 429; fds {base} -> {during}; /api/server in {took * 1e3:.0f} ms")
    eq("two stream, the rest 429", (codes.count(200), codes.count(429)), (2, 58))
    eq("the server counts them", (st["exports"]["streaming"], st["exports"]["refused"] >= 58), (2, True))
    ok("fds bounded: the sockets and little else", during - base <= 60 + 8, (base, during))
    ok("/api/stats answers meanwhile", "morphologies_catalogued" in get_json("/api/stats"))
    for s in socks:
        s.close()
    # thirty from ten addresses: the server's cap of 8
    socks = [raw_export(f"127.0.0.{2 + i % 10}") for i in range(30)]
    time.sleep(1.0)
    codes = [status_of(s) for s in socks]
    print(f"  30 unread exports from ten addresses: {codes.count(200)} streaming, "
          f"{codes.count(503)} refused 503, {codes.count(429)} 429")
    eq("eight stream", codes.count(200), 8)
    eq("the rest refused", codes.count(503) + codes.count(429), 22)
    refused = [s for s, c in zip(socks, codes) if c == 503]
    if refused:
        s = refused[0]
        s.settimeout(5)
        rest = b""
        try:
            while b"\r\n\r\n" not in rest:
                rest += s.recv(4096)
        except socket.timeout:
            pass
        ok("503 says when to retry", b"retry-after: 10" in rest.lower(), rest[:300])
    for s in socks:
        s.close()
    time.sleep(1.0)
    eq("all let go", get_json("/api/server")["exports"]["streaming"], 0)
    # (SQLite keeps a closed connection's files open while another
    # connection of the process holds their locks, for the next to reuse)
    return fds(server.pid)


def slow_reader():
    """A reader that takes 4 kB a second: cut at --export-max-life (3 s)."""
    s = raw_export(rcvbuf=4096)
    t0 = time.monotonic()
    eq("the slow export starts", status_of(s), 200)
    got, closed = 0, None
    s.settimeout(1.0)
    while time.monotonic() - t0 < 30:
        try:
            b = s.recv(4096)
        except socket.timeout:
            continue
        except ConnectionResetError:  # cut: reset, not drained first
            b = b""
        if not b:
            closed = time.monotonic() - t0
            break
        got += len(b)
        tail = b[-5:]
        time.sleep(1.0)
    s.close()
    st = get_json("/api/server")["exports"]
    print(f"  slow reader: {got} bytes, closed after {closed} s")
    ok("cut at its max life, promptly", closed is not None and 2.5 < closed < 8, closed)
    ok("without the last chunk (it knows)", tail != b"0\r\n\r\n", tail)
    eq("counted", st["cut_at_max_life"] >= 1, True)


def http(method, path, headers=None, body=None):
    import http.client
    c = http.client.HTTPConnection("127.0.0.1", E.PORT, timeout=10)
    c.request(method, path, body=body, headers=headers or {})
    r = c.getresponse()
    out = r.status, {k.lower(): v for k, v in r.getheaders()}, r.read()
    c.close()
    return out


def post_without_length():
    """curl -X POST sends no Content-Length, and nginx passes it so: the
    answer closes the connection (lws would read the next request on it
    as the body, and the client would wait)."""
    s = connect_from("127.0.0.60")
    s.sendall(b"POST /api/run/pause HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer no\r\n\r\n")
    got = read_to_close(s)
    s.close()
    eq("a POST of no length is answered", got.split(b"\r\n")[0], b"HTTP/1.1 401 Unauthorized")
    ok("and its connection closed", b"connection: close" in got.lower() and not got.endswith(b"<timed out>"), got[-200:])


def admin_guesses(token):
    codes = [http("POST", "/api/run/pause", {"Authorization": f"Bearer guess-{i:04d}"}, b"")[0]
             for i in range(6)]
    eq("five wrong tokens, then refused", codes, [401] * 5 + [429])
    status, h, body = http("POST", "/api/run/resume", {"Authorization": "Bearer " + token}, b"")
    eq("the right one too, meanwhile", (status, "retry-after" in h), (429, True))
    ok("it says when", 0 < int(h.get("retry-after", "0")) <= 60, h.get("retry-after"))
    eq("reads are not limited", http("GET", "/api/stats")[0], 200)


def trickle(head, box):
    """Send head, then a byte every half second: seconds until closed."""
    s = socket.create_connection(("127.0.0.1", E.PORT))
    s.sendall(head)
    t0 = time.monotonic()
    s.settimeout(0.5)
    while time.monotonic() - t0 < 25:
        try:
            s.sendall(b"x")
            if s.recv(4096) == b"":
                box.append(time.monotonic() - t0)
                break
        except socket.timeout:
            pass
        except (BrokenPipeError, ConnectionResetError):
            box.append(time.monotonic() - t0)
            break
        time.sleep(0.5)
    s.close()


def slow_post_body():
    """A POST body, and request headers, that trickle in (together)."""
    import threading
    body, headers = [], []
    t = threading.Thread(target=trickle, args=(b"GET /api/stats HTTP/1.1\r\nX-Slow: ", headers))
    t.start()
    trickle(b"POST /api/run/pause HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n", body)
    t.join()
    print(f"  a POST body a byte a second: cut after {body} s; request headers so: cut after {headers} s")
    ok("a trickling body is cut after 10 s", body and 8 < body[0] < 16, body)
    ok("trickling headers are cut after 10 s", headers and 8 < headers[0] < 16, headers)


def connect_from(source):
    s = socket.socket()
    s.bind((source, 0))
    s.connect(("127.0.0.1", E.PORT))
    return s


def read_to_close(s, secs=5):
    """Everything s gives until it closes; "<timed out>" ends it if it
    does not within secs."""
    s.settimeout(secs)
    got = b""
    try:
        while True:
            b = s.recv(4096)
            if not b:
                return got
            got += b
    except ConnectionResetError:
        return got
    except socket.timeout:
        return got + b"<timed out>"


def refusal(s):
    """What a refused connection is told (it sent nothing): status, body."""
    got = read_to_close(s)
    head, _, body = got.partition(b"\r\n\r\n")
    status = int(head.split()[1]) if head.startswith(b"HTTP/1.1") else None
    return status, head.lower(), body.decode(errors="replace")


def served(source):
    s = connect_from(source)
    s.sendall(b"GET /api/stats HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
    return status_of(s)


def connection_caps():
    before = get_json("/api/server")["connections"]
    socks = [connect_from("127.0.0.40") for _ in range(64)]
    time.sleep(0.5)
    mid = get_json("/api/server")["connections"]
    extra = connect_from("127.0.0.40")
    status, head, body = refusal(extra)
    extra.close()
    print(f"  64 idle sockets from one address: open {before['open']} -> {mid['open']}; "
          f"the 65th: {status} {body.strip()!r}")
    eq("the 64 are held", mid["open"] - before["open"], 64)
    eq("the 65th is refused 429", status, 429)
    ok("with its reason and the flag", "--max-connections-per-address" in body and "127.0.0.40" in body, body)
    ok("and when to retry", b"retry-after: 10" in head, head)
    eq("another address is served meanwhile", served("127.0.0.41"), 200)
    eq("the server counts it", get_json("/api/server")["connections"]["refused_per_address"]
       - before["refused_per_address"], 1)
    for s in socks:
        s.close()
    time.sleep(0.5)
    after = get_json("/api/server")["connections"]
    ok("closed sockets are given back", after["open"] <= before["open"] + 1, (before, after))
    eq("the address may connect again", served("127.0.0.40"), 200)


def forwarded_clients():
    """Loopback is the default trusted proxy: its X-Forwarded-For names
    the client; anyone else's is ignored."""
    a = [raw_export(forwarded="198.51.100.1, 203.0.113.7") for _ in range(3)]
    b = raw_export(forwarded="203.0.113.8")
    codes_a = [status_of(s) for s in a]
    code_b = status_of(b)
    print(f"  through the proxy: client A's three exports {codes_a}, client B's {code_b}")
    eq("client A: two, then 429 (in any order)", sorted(codes_a), [200, 200, 429])
    eq("client B is another client", code_b, 200)
    for s in a + [b]:
        s.close()
    spoof = [raw_export("127.0.0.42", forwarded=f"203.0.113.{20 + i}") for i in range(3)]
    codes = [status_of(s) for s in spoof]
    eq("a header from a client that is no proxy is ignored", sorted(codes), [200, 200, 429])
    for s in spoof:
        s.close()
    time.sleep(1.0)


def rest_share():
    """A crawler's REST requests drain its own bucket (--rest-burst 200,
    --rest-rate 50): 429 with Retry-After past it, while another client,
    and the crawler a moment later, are answered."""
    from http.client import HTTPConnection
    before = get_json("/api/server")["rest"]["refused"]
    c = HTTPConnection("127.0.0.1", E.PORT, timeout=10)
    codes, retry = [], None
    t0 = time.monotonic()
    for _ in range(400):
        c.request("GET", "/api/stats", headers={"X-Forwarded-For": "198.51.100.50"})
        r = c.getresponse()
        body = r.read()
        codes.append(r.status)
        if r.status == 429 and retry is None:
            retry, why = r.getheader("Retry-After"), body.decode()
    took = time.monotonic() - t0
    c.close()
    taken, refused = codes.count(200), codes.count(429)
    print(f"  a crawler: {len(codes)} requests in {took:.2f} s, {taken} answered, {refused} refused "
          f"(Retry-After {retry})")
    ok("its burst and what came back meanwhile are answered",
       200 <= taken <= 200 + 50 * took + 1, (taken, took))
    eq("the rest are refused, nothing else", taken + refused, len(codes))
    ok("told when to come back, and why", retry == "1" and "--rest-rate" in why, (retry, why))
    status, _, _ = http("GET", "/api/stats", {"X-Forwarded-For": "198.51.100.51"})
    eq("another client is answered", status, 200)
    time.sleep(1.1)
    status, _, _ = http("GET", "/api/stats", {"X-Forwarded-For": "198.51.100.50"})
    eq("the crawler, a second later, too", status, 200)
    eq("the server counts the refusals", get_json("/api/server")["rest"]["refused"] - before, refused)


def global_cap(db):
    server = E.start_server(db, "--max-connections", "16")
    try:
        time.sleep(0.5)  # start_server's own requests are let go
        socks, refused = [], None
        for _ in range(20):
            c = connect_from("127.0.0.1")
            c.settimeout(0.3)
            try:
                c.recv(1, socket.MSG_PEEK)
                refused = c
                break
            except socket.timeout:
                socks.append(c)
        status, head, body = refusal(refused) if refused else (None, b"", "")
        print(f"  --max-connections 16: {len(socks)} held, the next gets {status} {body.strip()!r}")
        eq("sixteen are held", len(socks), 16)
        eq("the next is refused 503", status, 503)
        ok("with its reason", "--max-connections" in body, body)
        for c in socks:
            c.close()
        time.sleep(0.5)
        st = get_json("/api/server")["connections"]
        eq("counted, then let go", (st["refused"], st["open"]), (1, 1))
    finally:
        eq("clean stop (16)", E.stop_server(server), 0)


def main():
    db = os.path.join(E.TMP, "h.db")
    # (150 short generations: an export of 11 MB, more than the sockets'
    # buffers hold)
    r = E.tool("oyk-evolve", "--db", db, "--seed", "5", "--generations", "150",
               "--duration", "0.1", "--quiet")
    eq("fixture", r.returncode, 0)
    open(db + ".paused", "w").write("paused\n")
    keys = {}
    for name, ws, tier in [("free", "free-lab", "free"), ("paid", "paid-lab", "paid")]:
        r = E.tool("oyk-serve", "key", "add", "--workspace", ws, "--tier", tier, "--db", db)
        eq(f"key add {name}", r.returncode, 0)
        keys[name] = r.stdout.strip()
    token = "hostile-admin-token-0123456789"
    with open(os.path.join(E.TMP, "token"), "w") as f:
        f.write(token + "\n")
    os.chmod(os.path.join(E.TMP, "token"), 0o600)
    server = E.start_server(db, "--embed-idle", "5", "--export-max-life", "3",
                            "--admin-token-file", os.path.join(E.TMP, "token"))
    try:
        asyncio.run(junk_flood(keys))
        asyncio.run(sandbox_churn(db, keys))
        asyncio.run(idle_sessions(keys))
        asyncio.run(action_flood(keys))
        after = unread_exports(server)
        again = unread_exports(server)
        ok("fds do not grow from one round to the next", again <= after + 2, (after, again))
        slow_reader()
        admin_guesses(token)
        post_without_length()
        slow_post_body()
        connection_caps()
        forwarded_clients()
        rest_share()
        eq("the site still answers", "morphologies_catalogued" in get_json("/api/stats"), True)
    finally:
        rc = E.stop_server(server)
    eq("clean stop", rc, 0)
    global_cap(db)
    eq("no embodiment left open", q(db, "SELECT count(*) FROM embed_sessions WHERE ended_at IS NULL"), [(0,)])
    eq("integrity", q(db, "PRAGMA integrity_check"), [("ok",)])
    print(f"hostile: {E.lib.passed} passed, {E.lib.failed} failed")
    if E.lib.failed:
        print(open(os.path.join(E.TMP, "serve.log")).read()[-4000:], file=sys.stderr)
    shutil.rmtree(E.TMP, ignore_errors=True)
    sys.exit(1 if E.lib.failed else 0)


if __name__ == "__main__":
    main()
