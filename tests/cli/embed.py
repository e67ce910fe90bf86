"""CLI tests of the embedding API (/embed/v1) against a live oyk-serve:
keys and their refusals, session_open, every body source, observations
and actions that really drive the body, the World stream showing the
agent by name, quotas (concurrent agents, the sandbox on the free tier),
bad messages and actions, skips and the 4029 close, release, a dropped
socket, termination by the World's rules with auto-respawn, a sandbox
that visitors never see, a client that stops reading, the session
record, and the Python SDK (tests/cli/embed_sdk.py, §11's example).

Run with Debian's python3 (python3-websockets):
    OYK_BIN=build/bin /usr/bin/python3 tests/cli/embed.py
OYK_TEST_PORT sets the port (default 8767).
"""
import asyncio
import json
import math
import os
import shutil
import signal
import sqlite3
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
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
PORT = int(os.environ.get("OYK_TEST_PORT", "8767"))
URL = f"ws://127.0.0.1:{PORT}/embed/v1"
TMP = tempfile.mkdtemp(prefix="oyk-embed-test-")


def tool(*args, **kw):
    return subprocess.run([os.path.join(BIN, args[0]), *args[1:]],
                          capture_output=True, text=True, **kw)


def q(db, sql, *args):
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10)
    try:
        return con.execute(sql, args).fetchall()
    finally:
        con.close()


def get_json(path):
    with urllib.request.urlopen(f"http://127.0.0.1:{PORT}{path}", timeout=10) as r:
        return json.loads(r.read())


def subprotocols(key):
    return ["oykos.embed.v1", "oykos.embed.v1+key." + key]


class Client:
    """One /embed/v1 session. A reader task takes every message; while a
    body is held, each observation is answered at once by the policy
    (zero torque unless drive() sets one; none when auto is off), so a
    test that looks elsewhere for a while does not lose its body."""

    def __init__(self, ws, auto):
        self.ws = ws
        self.auto = auto
        self.policy = None
        self.n_joints = 0
        self.seen = []
        self.queue = asyncio.Queue()
        self.reader = asyncio.get_running_loop().create_task(self._read())

    async def _read(self):
        try:
            async for text in self.ws:
                m = json.loads(text)
                self.seen.append(m)
                if m["type"] == "embody_grant":
                    self.n_joints = m["n_joints"]
                if m["type"] == "step_observation" and self.auto:
                    # a policy gives an action, or a whole message as text
                    a = self.policy(m) if self.policy else [0.0] * self.n_joints
                    await self.ws.send(a if isinstance(a, str) else json.dumps(
                        {"type": "step_action", "step": m["step"], "action": a}))
                await self.queue.put(m)
        except websockets.exceptions.ConnectionClosed as e:
            await self.queue.put(e)

    @classmethod
    async def open(cls, key, auto=True):
        ws = await websockets.connect(URL, subprotocols=subprotocols(key),
                                      max_size=2 ** 22)
        c = cls(ws, auto)
        c.session = await c.expect("session_open")
        return c

    async def send(self, **m):
        await self.ws.send(json.dumps(m))

    async def next(self, timeout=10.0):
        m = await asyncio.wait_for(self.queue.get(), timeout)
        if isinstance(m, Exception):
            raise m
        return m

    async def expect(self, *types, timeout=10.0, skip=("step_observation", "step_skipped")):
        """The next message of one of types; observations and skips in
        between are let go."""
        end = time.monotonic() + timeout
        while True:
            m = await self.next(max(0.01, end - time.monotonic()))
            if m["type"] in types:
                return m
            if m["type"] not in skip:
                raise AssertionError(f"expected {types}, got {m}")

    async def embody(self, **req):
        req.setdefault("body", {"source": "top"})
        await self.send(type="embody_request", **req)
        return await self.expect("embody_grant", "error")

    async def drive(self, seconds, policy, stop_on=()):
        """policy answers the observations for seconds: those seen, and
        the first message of a type in stop_on."""
        self.policy = policy
        obs, end = [], time.monotonic() + seconds
        try:
            while time.monotonic() < end:
                m = await self.next(5)
                if m["type"] == "step_observation":
                    obs.append(m)
                elif m["type"] in stop_on:
                    return obs, m
            return obs, None
        finally:
            self.policy = None

    async def close(self):
        await self.ws.close()
        self.reader.cancel()


def start_server(db, *extra):
    log = open(os.path.join(TMP, "serve.log"), "ab")
    p = subprocess.Popen([os.path.join(BIN, "oyk-serve"), "--db", db, "--port",
                          str(PORT), "--residents", "3", "--jobs", "1",
                          "--web", os.path.join(ROOT, "build", "web")
                          if os.path.isdir(os.path.join(ROOT, "build", "web"))
                          else os.path.join(BIN, "..", "web"), *extra],
                         stdout=log, stderr=log, start_new_session=True)
    end = time.monotonic() + 30
    while time.monotonic() < end:
        try:
            if get_json("/api/biosphere").get("active"):
                return p
        except Exception:
            pass
        time.sleep(0.2)
    raise RuntimeError("oyk-serve did not come up: " + open(os.path.join(TMP, "serve.log")).read()[-2000:])


def stop_server(p):
    p.send_signal(signal.SIGTERM)
    try:
        return p.wait(20)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        return -9


async def handshake_refusals(keys):
    for name, sub, why in [
        ("no key", ["oykos.embed.v1"], "missing key"),
        ("not a key", subprotocols("hunter2"), "not an oyk API key"),
        ("unknown key", subprotocols("oyk_" + "0" * 64), "unknown key"),
        ("revoked key", subprotocols(keys["revoked"]), "revoked key"),
    ]:
        try:
            ws = await websockets.connect(URL, subprotocols=sub)
            await ws.close()
            ok(f"{name} refused", False, "connected")
        except websockets.exceptions.InvalidStatusCode as e:
            eq(f"{name}: 401", e.status_code, 401)
    # the reason is in the body, for any client to show
    import http.client
    c = http.client.HTTPConnection("127.0.0.1", PORT, timeout=5)
    c.request("GET", "/embed/v1", headers={
        "Connection": "Upgrade", "Upgrade": "websocket",
        "Sec-WebSocket-Version": "13", "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
        "Sec-WebSocket-Protocol": "oykos.embed.v1, oykos.embed.v1+key.oyk_" + "f" * 64})
    r = c.getresponse()
    eq("401 body names the reason", (r.status, r.read().decode()), (401, "unknown key\n"))
    # the key never shows in the server's log
    log = open(os.path.join(TMP, "serve.log")).read()
    ok("keys never logged", all(k not in log for k in keys.values()))
    eq("the site still answers", "morphologies_catalogued" in get_json("/api/stats"), True)


def unit(v):
    return math.sqrt(sum(x * x for x in v))


async def grants_and_steps(db, keys, light_id):
    c = await Client.open(keys["free"])
    s = c.session
    eq("session_open workspace, tier", (s["workspace"], s["tier"]), ("free-lab", "free"))
    eq("free quota", (s["quota"]["concurrent_agents"], s["quota"]["minutes_per_day"],
                      s["quota"]["surfaces"]), (1, 60, ["biosphere"]))
    eq("rate", (s["rate"]["step_hz"], s["rate"]["latency_budget_ms"],
                s["rate"]["latency_budget_ms_max"], s["rate"]["skips_before_close"]),
       (60, 30, 100, 3))
    g = await c.embody(body={"source": "top"}, surface="biosphere", name="my-agent-01")
    eq("grant", g["type"], "embody_grant")
    top = q(db, "SELECT g.id, g.n_joints, l.label FROM genomes g JOIN lineage l ON "
                "l.genome_id = g.id ORDER BY g.fitness DESC LIMIT 1")[0]
    eq("top body is the record's best", (g["genome_id"], g["n_joints"], g["lineage"]), top)
    eq("grant body is the genome", g["body"]["id"], top[0])
    eq("grant name", g["name"], "my-agent-01")
    nj = g["n_joints"]
    obs, _ = await c.drive(1.5, lambda m: [0.5] * nj)
    obs2, _ = await c.drive(1.5, lambda m: [-0.5] * nj)
    allobs = obs + obs2
    steps = [m["step"] for m in allobs]
    eq("steps count on", steps, list(range(steps[0], steps[0] + len(steps))))
    ok("about 60 observations a second", 150 <= len(allobs) <= 200, len(allobs))
    await c.send(type="release")
    await c.expect("terminated")
    # a small body, to see the actions drive it: every joint one way,
    # then the other
    gl = await c.embody(body={"source": "genome", "id": light_id}, name="my-agent-01")
    nl = gl["n_joints"]
    # while it falls to the floor (spawned 0.4 m up) nothing holds its
    # joints: +1 on every joint, then -1 on a second body of the same
    # genome, and the angles go their ways (on the floor, 8 N·m lifts no
    # segment against gravity)
    o1, _ = await c.drive(0.25, lambda m: [1.0] * nl)
    await c.send(type="release")
    await c.expect("terminated")
    gl = await c.embody(body={"source": "genome", "id": light_id}, name="my-agent-01")
    o2, _ = await c.drive(0.25, lambda m: [-1.0] * nl)
    up, down = o1[-1]["joint_angles"], o2[-1]["joint_angles"]
    # (a joint may swing either way, the chain being one body; mirrored
    # torques give mirrored angles)
    # (without torque both would fall alike: the same genome, the same
    # height; only their place and heading differ)
    ok("actions drive the body", max(abs(u - d) for u, d in zip(up, down)) > 0.5, f"{up} vs {down}")
    o3, _ = await c.drive(1.5, lambda m: [0.0] * nl)
    o1 = []
    o2 += o3
    g, allobs = gl, o1 + o2  # what follows is of this body
    m = allobs[-1]
    eq("observation shapes", (len(m["joint_angles"]), len(m["root_velocity"]),
                              len(m["root_pose"])), (g["n_joints"], 3, 7))
    eq("t is steps of 2 ms", abs(m["t"] - math.ceil(m["step"] * 500 / 60) * 0.002) < 1e-9, True)
    ok("root pose quaternion is a unit", abs(unit(m["root_pose"][3:]) - 1) < 1e-4)
    for n in m["neighbors"]:
        ok("neighbors within 5 m", unit(n["relative_position"]) <= 5.0 + 1e-9, n)
    ok("no skips while answering", not any(x["type"] == "step_skipped" for x in c.seen))
    # the World shows it, by name, to every visitor
    async with websockets.connect(f"ws://127.0.0.1:{PORT}/biosphere/stream") as viewer:
        named = None
        for _ in range(60):
            f = json.loads(await asyncio.wait_for(viewer.recv(), 5))
            if "residents" in f:
                named = [r for r in f["residents"] if r.get("name") == "my-agent-01"]
                if named:
                    break
        ok("the World stream shows the agent by name", bool(named))
        if named:
            eq("its creature", named[0]["creature_id"], g["creature_id"])
    # a second agent of a free workspace
    c2 = await Client.open(keys["free"])
    eq("second session sees one live agent", c2.session["quota"]["agents_live"], 1)
    e = await c2.embody(body={"source": "random"})
    eq("free tier: one concurrent agent", (e["type"], e.get("code")), ("error", "concurrent-agents"))
    e = await c2.embody(body={"source": "random"}, surface="sandbox")
    eq("free tier: no sandbox", e.get("code"), "surface-not-allowed")
    await c2.close()
    # release
    await c.send(type="release")
    t = await c.expect("terminated")
    eq("released", (t["reason"], t["respawn"]), ("released", False))
    ok("terminated counts steps", t["steps"] >= len(allobs), t)
    ok("lifespan", 1.5 < t["lifespan_s"] < 30, t)
    await asyncio.sleep(0.5)
    row = q(db, "SELECT agent_name, surface, body_source, creature_id, genome_id, "
                "end_reason, steps, skipped_steps, distance >= 0, lifespan_s > 1.5, "
                "ended_at > started_at FROM embed_sessions ORDER BY id DESC LIMIT 1")[0]
    eq("the record", row[:6], ("my-agent-01", "biosphere", "genome", g["creature_id"],
                               g["genome_id"], "released"))
    eq("the record's figures", row[6:], (t["steps"], t["skipped_steps"], 1, 1, 1))
    # the same session embodies again: a genome by id, a lineage by label
    gid, label = q(db, "SELECT g.id, l.label FROM genomes g JOIN lineage l ON l.genome_id "
                       "= g.id ORDER BY g.rowid LIMIT 1 OFFSET 5")[0]
    g2 = await c.embody(body={"source": "genome", "id": gid})
    eq("body by genome id", g2.get("genome_id"), gid)
    await c.send(type="release")
    await c.expect("terminated")
    best = q(db, "SELECT genome_id FROM lineage_best WHERE label = ? ORDER BY fitness DESC", label)[0][0]
    g3 = await c.embody(body={"source": "lineage", "founder": label})
    eq("body by lineage: its best", g3.get("genome_id"), best)
    await c.send(type="release")
    await c.expect("terminated")
    g4 = await c.embody(body={"source": "random"})
    eq("random body", (g4.get("type"), g4.get("lineage", "")[:2]), ("embody_grant", "0-"))
    ok("random body is no stored genome",
       not q(db, "SELECT 1 FROM genomes WHERE id = ?", g4.get("genome_id", "")))
    await c.send(type="release")
    await c.expect("terminated")
    # the record's lock held by another writer (as evolution holds it
    # while it commits): the embodiment is granted and stepped all the
    # same, its row written once the lock is let go (no write waits on
    # the thread that steps and streams)
    holder = sqlite3.connect(db, timeout=10, isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")
    try:
        t0 = time.monotonic()
        g5 = await c.embody(body={"source": "random"}, name="behind-a-lock")
        granted = time.monotonic() - t0
        obs, _ = await c.drive(1.0, lambda m: [0.0] * g5["n_joints"])
        await c.send(type="release")
        t5 = await c.expect("terminated")
        eq("granted behind a held lock", g5.get("type"), "embody_grant")
        ok("granted at once (not after the lock)", granted < 1.0, granted)
        ok("stepped behind a held lock", len(obs) > 30, len(obs))
        eq("no row while the lock is held",
           q(db, "SELECT count(*) FROM embed_sessions WHERE agent_name = 'behind-a-lock'"), [(0,)])
    finally:
        holder.execute("COMMIT")
        holder.close()
    for _ in range(100):
        row = q(db, "SELECT end_reason, steps FROM embed_sessions WHERE agent_name = 'behind-a-lock'")
        if row and row[0][0]:
            break
        await asyncio.sleep(0.1)
    eq("then its row, started and ended", row, [("released", t5["steps"])])
    await c.close()


async def bad_input(db, keys):
    c = await Client.open(keys["free"])
    for name, msg, code in [
        ("unknown genome", {"type": "embody_request", "body": {"source": "genome", "id": "0" * 32}}, "unknown-genome"),
        ("unknown lineage", {"type": "embody_request", "body": {"source": "lineage", "founder": "9-deadbeef"}}, "unknown-lineage"),
        ("bad source", {"type": "embody_request", "body": {"source": "moon"}}, "bad-request"),
        ("budget over the cap", {"type": "embody_request", "body": {"source": "top"}, "latency_budget_ms": 150}, "bad-request"),
        ("long name", {"type": "embody_request", "body": {"source": "top"}, "name": "x" * 33}, "bad-request"),
        ("unknown type", {"type": "dance"}, "bad-message"),
        ("release without body", {"type": "release"}, "not-embodied"),
    ]:
        await c.ws.send(json.dumps(msg))
        e = await c.expect("error")
        eq(name, e["code"], code)
        ok(f"{name}: a message", len(e["message"]) > 10, e)
    await c.ws.send("not json at all")
    eq("not JSON", (await c.expect("error"))["code"], "bad-message")
    await c.ws.send(b"\x00\x01")
    eq("binary", (await c.expect("error"))["code"], "bad-message")
    g = await c.embody()
    nj = g["n_joints"]
    k = {"n": 0}

    def policy(m):
        k["n"] += 1
        if k["n"] == 5:  # one value too many
            return json.dumps({"type": "step_action", "step": m["step"],
                               "action": [0.0] * (nj + 1)})
        if k["n"] == 10:  # as Python's json.dumps writes a NaN
            return '{"type":"step_action","step":%d,"action":[%s]}' % (
                m["step"], ",".join(["NaN"] * nj))
        return [0.0] * nj
    await c.drive(0.5, policy)
    errors = [m for m in c.seen if m["type"] == "error" and m["code"] == "bad-action"]
    eq("bad actions answered", len(errors), 2)
    if len(errors) == 2:
        ok("wrong length message", f"the body has {nj} joints" in errors[0]["message"], errors[0])
        ok("NaN message", "NaN" in errors[1]["message"], errors[1])
    # the session goes on: it answers again and is not closed
    obs, stop = await c.drive(1.0, lambda m: [0.0] * nj, stop_on=("error",))
    ok("the session goes on after bad input", len(obs) > 30 and stop is None)
    await c.send(type="release")
    t = await c.expect("terminated")
    eq("bad actions counted as skips", t["skipped_steps"] >= 2, True)
    await c.close()


async def skips_and_4029(db, keys):
    c = await Client.open(keys["free"], auto=False)
    g = await c.embody(latency_budget_ms=20)
    skipped, err, term = [], None, None
    try:
        while True:
            m = await c.next(5)
            if m["type"] == "step_skipped":
                skipped.append(m)
            elif m["type"] == "error":
                err = m
            elif m["type"] == "terminated":
                term = m
    except websockets.exceptions.ConnectionClosed as e:
        closed = e
    eq("three skips, counted", [s["consecutive"] for s in skipped], [1, 2, 3])
    eq("then the error", (err or {}).get("code"), "latency-budget-exceeded")
    eq("then terminated", (term or {}).get("reason"), "latency")
    eq("close code 4029", (closed.code, closed.reason), (4029, "latency-budget-exceeded"))
    await asyncio.sleep(0.3)
    eq("recorded", q(db, "SELECT end_reason, skipped_steps FROM embed_sessions "
                         "ORDER BY id DESC LIMIT 1"), [("latency", 3)])


async def late_client_is_told(keys, tries=8):
    """A client that answers every observation 60 ms late (budget 30 ms)
    and reads nothing meanwhile (a blocking policy) still gets its three
    skips, the error, the terminated and the close 4029, every time: the
    server keeps the socket open until the client's close answers its
    own, so the late actions it still sends after the close are read and
    dropped, not answered by a reset that would destroy what the client
    had not read yet (1006; 2 tries in 13 before)"""
    got = []
    for _ in range(tries):
        ws = await websockets.connect(URL, subprotocols=subprotocols(keys["free"]))
        seen, nj = [], 0
        await ws.send(json.dumps({"type": "embody_request", "body": {"source": "top"}}))
        try:
            async for text in ws:
                m = json.loads(text)
                seen.append(m["type"])
                if m["type"] == "embody_grant":
                    nj = m["n_joints"]
                if m["type"] == "step_observation":
                    time.sleep(0.06)  # blocking: nothing is read meanwhile
                    try:
                        await ws.send(json.dumps({"type": "step_action", "step": m["step"],
                                                  "action": [0.0] * nj}))
                    except websockets.exceptions.ConnectionClosed:
                        pass  # the close has come: read on
        except websockets.exceptions.ConnectionClosed:
            pass
        tail = [t for t in seen if t not in ("step_observation", "session_open", "embody_grant")]
        got.append((ws.close_code, tail))
    want = (4029, ["step_skipped"] * 3 + ["error", "terminated"])
    eq("a late client is told why, every time", [g for g in got if g != want], [])


async def dropped_and_stalled(db, keys):
    c = await Client.open(keys["free"])
    g = await c.embody(name="dropper")
    await c.drive(0.5, lambda m: [0.0] * g["n_joints"])
    c.ws.transport.abort()  # no close frame: a dropped connection
    await asyncio.sleep(1.0)
    eq("a dropped socket is a forced release",
       q(db, "SELECT agent_name, end_reason FROM embed_sessions ORDER BY id DESC LIMIT 1"),
       [("dropper", "dropped")])
    st = get_json("/api/biosphere")
    ok("its body left the World", all(r.get("creature_id") != g["creature_id"]
                                       for r in st.get("residents", [])), st)
    # a client that stops reading (and answering): the server ends it, the
    # World and another session go on
    stalled = await Client.open(keys["paid"], auto=False)
    gs = await stalled.embody(name="stalled")
    other = await Client.open(keys["paid"])
    go = await other.embody(name="other")
    stalled.ws.transport.pause_reading()
    obs, stop = await other.drive(3.0, lambda m: [0.0] * go["n_joints"])
    ok("another session is not slowed", len(obs) > 150 and stop is None, len(obs))
    eq("the stalled one was ended", q(db, "SELECT end_reason FROM embed_sessions WHERE "
                                          "agent_name = 'stalled'"), [("latency",)])
    await other.send(type="release")
    await other.expect("terminated")
    await other.close()
    stalled.ws.transport.abort()


async def sandbox(db, keys):
    c = await Client.open(keys["paid"])
    eq("paid quota", (c.session["quota"]["concurrent_agents"], c.session["quota"]["minutes_per_day"],
                      c.session["quota"]["surfaces"]), (4, None, ["biosphere", "sandbox"]))
    g = await c.embody(surface="sandbox", name="hidden")
    eq("sandbox grant", (g.get("type"), g.get("surface")), ("embody_grant", "sandbox"))
    seen = set()
    async with websockets.connect(f"ws://127.0.0.1:{PORT}/biosphere/stream") as viewer:
        obs, _ = [], None
        end = time.monotonic() + 2
        while time.monotonic() < end:
            m = await c.next(5)
            if m["type"] == "step_observation":
                obs.append(m)
                await c.send(type="step_action", step=m["step"], action=[0.5] * g["n_joints"])
            try:
                while True:
                    f = json.loads(await asyncio.wait_for(viewer.recv(), 0.001))
                    for r in f.get("residents", []):
                        seen.add(r["creature_id"])
                        seen.add(r.get("name"))
            except asyncio.TimeoutError:
                pass
    ok("sandbox observations", len(obs) > 90, len(obs))
    ok("no neighbors in a sandbox", all(m["neighbors"] == [] for m in obs))
    ok("visitors never see it", g["creature_id"] not in seen and "hidden" not in seen and len(seen) > 0, seen)
    ok("nor the REST", all(r.get("creature_id") != g["creature_id"]
                           for r in get_json("/api/biosphere").get("residents", [])))
    await c.send(type="release")
    eq("sandbox release", (await c.expect("terminated"))["reason"], "released")
    await c.close()
    await asyncio.sleep(0.5)
    eq("its own biosphere ended", subprocess.run(["pgrep", "-f", "oyk-biosphere --sandbox"],
                                                 capture_output=True).returncode, 1)


async def quotas(db, keys):
    # the paid tier's four agents, and a fifth refused
    # (they answer no step: one a second, so that the latency rule, three
    # skips, does not end them before the release, even under ASan)
    cs = [await Client.open(keys["paid"]) for _ in range(5)]
    grants = [await c.embody(body={"source": "random"}, step_hz=1) for c in cs[:4]]
    eq("four paid agents", [g["type"] for g in grants], ["embody_grant"] * 4)
    e = await cs[4].embody(body={"source": "random"}, step_hz=1)
    eq("a fifth refused", (e["type"], e.get("code")), ("error", "concurrent-agents"))
    ok("the refusal says why", "4 live agents" in e.get("message", ""), e)
    for c in cs[:4]:
        await c.send(type="release")
        await c.expect("terminated")
    for c in cs:
        await c.close()
    # the free tier's 60 minutes: a day's use recorded, then refused
    wid = q(db, "SELECT id FROM workspaces WHERE name = 'free-lab'")[0][0]
    kid = q(db, "SELECT id FROM api_keys WHERE workspace_id = ?", wid)[0][0]
    now = time.time()
    con = sqlite3.connect(db, timeout=10)
    con.execute("INSERT INTO embed_sessions (workspace_id, key_id, agent_name, surface, "
                "body_source, started_at, ended_at, end_reason) VALUES (?, ?, 'long', "
                "'biosphere', 'top', ?, ?, 'released')", (wid, kid, now - 3700, now - 10))
    con.commit()
    c = await Client.open(keys["free"])
    ok("the day's minutes in session_open", c.session["quota"]["minutes_used_today"] >= 60
       or time.gmtime(now - 3700).tm_mday != time.gmtime(now).tm_mday, c.session["quota"])
    e = await c.embody()
    if time.gmtime(now - 3700).tm_mday == time.gmtime(now).tm_mday:
        eq("daily quota refused", (e["type"], e.get("code")), ("error", "daily-quota"))
    await c.close()
    con.execute("DELETE FROM embed_sessions WHERE agent_name = 'long'")
    con.commit()
    con.close()


async def world_rules(db, keys, fall_id):
    # the server runs with --age-out 7: aged_out, and the respawn it brings
    c = await Client.open(keys["paid"])
    g = await c.embody(auto_respawn=True, lock_body=True, name="phoenix")
    nj = g["n_joints"]
    obs, t = await c.drive(12, lambda m: [0.0] * nj, stop_on=("terminated",))
    eq("aged out", (t or {}).get("reason"), "aged_out")
    eq("respawn announced", (t or {}).get("respawn"), True)
    g2 = await c.expect("embody_grant")
    eq("respawned with the locked body", (g2["genome_id"], g2["name"]), (g["genome_id"], "phoenix"))
    ok("a new creature", g2["creature_id"] != g["creature_id"] or g2["slot"] != g["slot"])
    m = await c.expect("step_observation", skip=())
    eq("steps restart", m["step"], 0)
    await c.send(type="release")
    await c.expect("terminated")
    # a root of half-height 0.10 rests below 0.10 m (by 0.06 mm): fell
    # after 5 s, unless one of the World's residents walks into it first
    # and lifts it (about one life in 40 here): then it ages out, and is
    # tried again; an end that no bump explains is a failure at once
    bumps = []
    for _ in range(4):
        g = await c.embody(body={"source": "genome", "id": fall_id})
        obs, t = await c.drive(12, lambda m: [0.0] * g["n_joints"], stop_on=("terminated",))
        end = ((t or {}).get("reason"), (t or {}).get("respawn"))
        if end == ("fell", False) or end[0] != "aged_out" or not bumped(obs):
            break
        bumps.append(end)
    ok("fell", end == ("fell", False), f"got {end!r} after {len(bumps)} bumped lives")
    await c.close()


def bumped(obs):
    """Whether a body that had landed (root below 0.10 m) had a neighbour
    come within 2.5 m (two bodies' half-lengths) after: what can lift it
    (for a step or two, which the observations at 60 Hz may not show)."""
    low = next((i for i, m in enumerate(obs) if m["root_pose"][2] < 0.10), None)
    return low is not None and any(unit(n["relative_position"][:2]) < 2.5
                                   for m in obs[low:] for n in m["neighbors"])


async def crash_and_restart(db, keys):
    """kill -9 mid-embodiment: the row stays open (nothing could close
    it); the next server closes it as server-restart before it records
    anything, so the free workspace's minutes stop running"""
    server = start_server(db)
    try:
        c = await Client.open(keys["free"])
        g = await c.embody(name="crashed")
        eq("crash: granted", g["type"], "embody_grant")
        await c.drive(1.0, lambda m: [0.0] * g["n_joints"])
    finally:
        os.killpg(server.pid, signal.SIGKILL)
        server.wait()
    c.ws.transport.abort()
    eq("crash: its row is left open", q(db, "SELECT agent_name FROM embed_sessions WHERE ended_at IS NULL"),
       [("crashed",)])
    last = q(db, "SELECT max(max(started_at, coalesce(ended_at, started_at))) FROM embed_sessions")[0][0]
    server = start_server(db)
    try:
        c = await Client.open(keys["free"])  # the first handshake opens the record
        # (closed by the server's record thread when it starts)
        for _ in range(100):
            row = q(db, "SELECT end_reason, ended_at, started_at FROM embed_sessions WHERE agent_name = 'crashed'")
            if row and row[0][0]:
                break
            await asyncio.sleep(0.1)
        eq("restart: closed as server-restart", row[0][0] if row else None, "server-restart")
        ok("restart: ended when the record last saw the server", row and row[0][1] == max(last, row[0][2]), row)
        eq("restart: nothing open", q(db, "SELECT count(*) FROM embed_sessions WHERE ended_at IS NULL"), [(0,)])
        g = await c.embody(name="after")
        eq("restart: the free workspace embodies again", g["type"], "embody_grant")
        await c.send(type="release")
        await c.expect("terminated")
        await c.close()
    finally:
        eq("restart: clean stop", stop_server(server), 0)
    ok("restart: said in the log", "server-restart" in open(os.path.join(TMP, "serve.log")).read())


def add_founder(db, gid, reshape, where=""):
    """A stored genome (the first one, of `where`), reshaped, added to the
    record as a founder of its own, id gid (the writer's lock is free:
    evolution is paused)."""
    g = json.loads(q(db, f"SELECT genome_json FROM genomes {where} ORDER BY rowid LIMIT 1")[0][0])
    g["id"], g["parent_id"], g["generation"] = gid, None, 0
    reshape(g)
    n = len(g["body"]["segments"])
    con = sqlite3.connect(db, timeout=10)
    con.execute("INSERT INTO genomes (id, run_id, parent_id, generation, fitness, n_segments, "
                "n_joints, genome_json, created_at) VALUES (?, 1, NULL, 0, 0, ?, ?, ?, 0)",
                (gid, n, n - 1, json.dumps(g, separators=(",", ":"))))
    con.execute("INSERT INTO lineage VALUES (?, 1, ?, ?, 0)", (gid, gid, "0-" + gid[:8]))
    con.commit()
    con.close()
    return gid


def make_light(db):
    """A small creature (every half-extent 0.12 m): the gear's 8 N·m move
    its joints while it falls, whatever its brain would have done."""
    def small(g):
        for seg in g["body"]["segments"]:
            seg["size"] = [0.12, 0.12, 0.12]
        for c in g["body"]["connections"]:
            c["anchor"] = [0.12, 0, 0]
    return add_founder(db, "11947" + "0" * 27, small, "WHERE n_joints >= 2")


def make_faller(db):
    """A flat and narrow genome (every half-height and half-width 0.10 m):
    it cannot stand, nor lie on its side."""
    def flat(g):
        for seg in g["body"]["segments"]:
            seg["size"][1] = seg["size"][2] = 0.10
    return add_founder(db, "fa11" + "0" * 28, flat)


def main():
    db = os.path.join(TMP, "e.db")
    r = tool("oyk-evolve", "--db", db, "--seed", "5", "--generations", "2",
             "--duration", "2", "--quiet")
    eq("fixture", r.returncode, 0)
    open(db + ".paused", "w").write("paused\n")  # the record holds still
    fall_id = make_faller(db)
    light_id = make_light(db)
    keys = {}
    for name, ws, tier in [("free", "free-lab", "free"), ("paid", "paid-lab", "paid"),
                           ("revoked", "gone", "free")]:
        r = tool("oyk-serve", "key", "add", "--workspace", ws, "--tier", tier, "--db", db)
        eq(f"key add {name}", r.returncode, 0)
        keys[name] = r.stdout.strip()
        ok(f"key {name} printed once, hashed in the db", keys[name].startswith("oyk_") and
           not q(db, "SELECT 1 FROM api_keys WHERE sha256 = ? OR prefix = ?", keys[name], keys[name]))
    r = tool("oyk-serve", "key", "revoke", keys["revoked"][:12], "--db", db)
    eq("key revoke", r.returncode, 0)
    lst = [json.loads(l) for l in tool("oyk-serve", "key", "list", "--db", db).stdout.splitlines()]
    eq("key list", [(k["workspace"], k["tier"], k["revoked_at"] is not None) for k in lst],
       [("free-lab", "free", False), ("paid-lab", "paid", False), ("gone", "free", True)])
    eq("key add without workspace", tool("oyk-serve", "key", "add", "--db", db).returncode, 2)
    eq("key revoke unknown", tool("oyk-serve", "key", "revoke", "oyk_ffffffff", "--db", db).returncode, 1)

    server = start_server(db, "--age-out", "7")
    try:
        asyncio.run(handshake_refusals(keys))
        asyncio.run(grants_and_steps(db, keys, light_id))
        asyncio.run(bad_input(db, keys))
        asyncio.run(skips_and_4029(db, keys))
        asyncio.run(late_client_is_told(keys))
        asyncio.run(dropped_and_stalled(db, keys))
        asyncio.run(sandbox(db, keys))
        asyncio.run(world_rules(db, keys, fall_id))
        asyncio.run(quotas(db, keys))
        # the SDK, and §11's example program
        label = q(db, "SELECT label FROM lineage_best ORDER BY fitness DESC LIMIT 1")[0][0]
        gid = q(db, "SELECT id FROM genomes ORDER BY rowid LIMIT 1")[0][0]
        env = dict(os.environ, OYK_EMBED_URL=URL, OYK_EMBED_KEY=keys["free"],
                   OYK_EMBED_PAID_KEY=keys["paid"], OYK_EMBED_GENOME=gid,
                   OYK_EMBED_LINEAGE=label, PYTHONPATH=os.path.join(ROOT, "examples", "python"))
        r = subprocess.run(["/usr/bin/python3", os.path.join(HERE, "embed_sdk.py")], env=env,
                           capture_output=True, text=True, timeout=600)
        eq("the SDK's tests", r.returncode, 0)
        if r.returncode:
            print(r.stdout[-3000:], r.stderr[-3000:], file=sys.stderr)
        # the C agent
        agent = os.path.join(BIN, "..", "examples", "embed-agent")
        if os.path.exists(agent):
            r = subprocess.run([agent, "--url", URL, "--key", keys["free"], "--steps", "120",
                                "--name", "c-agent"], capture_output=True, text=True, timeout=60)
            eq("the C agent", r.returncode, 0)
            try:
                s = json.loads(r.stdout)
                eq("the C agent's steps", (s["steps"] >= 120, s["terminated"]), (True, "released"))
            except ValueError:
                ok("the C agent's summary", False, r.stdout + r.stderr)
        else:
            ok("the C agent is built", False, agent)
        eq("World still there", get_json("/api/biosphere").get("active"), True)
    finally:
        rc = stop_server(server)
    eq("clean stop", rc, 0)
    eq("no embodiment left open", q(db, "SELECT count(*) FROM embed_sessions WHERE ended_at IS NULL"), [(0,)])
    asyncio.run(crash_and_restart(db, keys))
    eq("integrity", q(db, "PRAGMA integrity_check"), [("ok",)])
    print(f"embed: {lib.passed} passed, {lib.failed} failed")
    if lib.failed:
        print(open(os.path.join(TMP, "serve.log")).read()[-4000:], file=sys.stderr)
    shutil.rmtree(TMP, ignore_errors=True)
    sys.exit(1 if lib.failed else 0)


if __name__ == "__main__":
    main()
