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
  that trickles in is cut after 10 s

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


def raw_export(source="127.0.0.1", rcvbuf=None):
    s = socket.socket()
    if rcvbuf:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.bind((source, 0))
    s.connect(("127.0.0.1", E.PORT))
    s.sendall(EXPORT)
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


def admin_guesses(token):
    codes = [http("POST", "/api/run/pause", {"Authorization": f"Bearer guess-{i:04d}"}, b"")[0]
             for i in range(6)]
    eq("five wrong tokens, then refused", codes, [401] * 5 + [429])
    status, h, body = http("POST", "/api/run/resume", {"Authorization": "Bearer " + token}, b"")
    eq("the right one too, meanwhile", (status, "retry-after" in h), (429, True))
    ok("it says when", 0 < int(h.get("retry-after", "0")) <= 60, h.get("retry-after"))
    eq("reads are not limited", http("GET", "/api/stats")[0], 200)


def slow_post_body():
    s = socket.create_connection(("127.0.0.1", E.PORT))
    s.sendall(b"POST /api/run/pause HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n")
    t0, closed = time.monotonic(), None
    s.settimeout(0.5)
    while time.monotonic() - t0 < 25:
        try:
            s.sendall(b"x")
            if s.recv(4096) == b"":
                closed = time.monotonic() - t0
                break
        except socket.timeout:
            pass
        except (BrokenPipeError, ConnectionResetError):
            closed = time.monotonic() - t0
            break
        time.sleep(0.5)
    s.close()
    print(f"  a POST body a byte a second: cut after {closed} s")
    ok("a trickling body is cut after 10 s", closed is not None and 8 < closed < 16, closed)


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
        slow_post_body()
        eq("the site still answers", "morphologies_catalogued" in get_json("/api/stats"), True)
    finally:
        rc = E.stop_server(server)
    eq("clean stop", rc, 0)
    eq("no embodiment left open", q(db, "SELECT count(*) FROM embed_sessions WHERE ended_at IS NULL"), [(0,)])
    eq("integrity", q(db, "PRAGMA integrity_check"), [("ok",)])
    print(f"hostile: {E.passed} passed, {E.failed} failed")
    if E.failed:
        print(open(os.path.join(E.TMP, "serve.log")).read()[-4000:], file=sys.stderr)
    shutil.rmtree(E.TMP, ignore_errors=True)
    sys.exit(1 if E.failed else 0)


if __name__ == "__main__":
    main()
