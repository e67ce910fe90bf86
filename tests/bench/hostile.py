"""tests/bench/hostile.py — hostile clients against one oyk-serve (issue
16), measured: what each attack costs the server and what it leaves for
everyone else. Three parts on one server, on a fixture record held still
(X.paused), keys of a free and a paid workspace:

1. junk flood: 100,000 "x" messages (not JSON) from one free key as fast
   as the socket takes them, the client reading none of its replies.
   oyk-serve's RSS growth (GET /api/server rss_kb, and VmHWM, its peak,
   reset first) <= 16 MB; /api/stats p99 <= 20 ms, sampled every 20 ms by
   a process of its own; how the flooder was closed (1008 "send queue
   overflow" expected); how long the sending took.
2. action flood: a free key's agent in the World sends bad step_actions
   (the wrong length, for steps already answered) as fast as it can for
   30 s, coming back embodied whenever it is closed (its own error
   replies delay its observations, so it is, now and then), while a paid
   key's agent at 60 Hz answers every observation at once and 5 viewers
   count the World's frames; the same agent and viewers for 10 s without
   the flood first, for comparison. The agent's skipped steps and lost
   bodies (0), its round-trip p99 (its terminated messages' round_trip_ms,
   <= 30 ms, the default budget), each viewer's frames/s (>= 55), the bad
   actions sent per second, and /api/server's world_control (queued bytes
   at most, writes refused: 0).
3. unread exports: 200 GET /api/dataset/exports?table=genomes&format=jsonl
   at once, from 50 loopback addresses (4 in a row from each, so that a
   per-client cap and a server-wide one both show), on raw sockets with a
   4 kB receive buffer that send the request and never read (what has
   come is only peeked at), held 8 s, closed, then the same again for
   5 s. How many were refused (503 or 429, with Retry-After or not) and
   how many started a body; /api/stats p99 (<= 20 ms); the server's open
   descriptors before, while they are held and after they are closed
   (back to before, but for what SQLite keeps to reuse: one per export
   streaming at once); RSS growth (<= 16 MB, as for the junk flood).

About a minute in all; the figures' helpers (the /api/stats sampler, the
action flooder, the viewers) are this file run in processes of their own,
so that no figure waits on another client's Python.

Every figure is printed with its target and "ok" or "MISSED"; a missed
target is reported, never fatal. Exit status 0 when the bench ran, 1 when
it could not (a tool missing or failing, the port taken, the server not
coming up, a part that could not be carried out).

    OYK_BIN=build/bin /usr/bin/python3 tests/bench/hostile.py

Environment: OYK_BIN (oyk-*, as `make bench` sets it), OYK_BENCH_HOSTILE_PORT
(default 8768), OYK_BENCH_HOSTILE_SECS (the action flood's length, 30),
OYK_BENCH_HOSTILE_PARTS (which parts to run, default 123).
Needs Debian's python3-websockets.
"""
import asyncio
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

import websockets

BIN = os.environ.get("OYK_BIN", "build/bin")
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PORT = int(os.environ.get("OYK_BENCH_HOSTILE_PORT", "8768"))
SECS = float(os.environ.get("OYK_BENCH_HOSTILE_SECS", "30"))
PARTS = os.environ.get("OYK_BENCH_HOSTILE_PARTS", "123")
URL = f"ws://127.0.0.1:{PORT}/embed/v1"
ME = os.path.abspath(__file__)
PY = sys.executable or "/usr/bin/python3"

JUNK = 100_000
VIEWERS = 5
EXPORTS, EXPORT_ADDRS = 200, 50
EXPORT_PATH = "/api/dataset/exports?table=genomes&format=jsonl"


class CannotRun(Exception):
    """The bench could not be carried out (not a missed target)."""


def subprotocols(key):
    return ["oykos.embed.v1", "oykos.embed.v1+key." + key]


def get_json(path, timeout=10):
    with urllib.request.urlopen(f"http://127.0.0.1:{PORT}{path}", timeout=timeout) as r:
        return json.loads(r.read())


def pct(v, p):
    if not v:
        return float("nan")
    v = sorted(v)
    return v[min(len(v) - 1, int(len(v) * p))]


def verdict(ok):
    return "ok" if ok else "MISSED"


def mb(kb):
    return kb / 1024


# ---- helper processes (this file run with a mode), so that no figure
# ---- waits on another client's Python in the same interpreter

def sampler_main(port, pid, out):
    """Until stdin closes: GET /api/stats every 20 ms (S monotonic ms, or
    E monotonic ms for a failure), and every 250 ms GET /api/server (W
    monotonic json) and the server's descriptors (F monotonic all sockets)."""
    import http.client
    stop = threading.Event()

    def wait_eof():
        sys.stdin.read()
        stop.set()
    threading.Thread(target=wait_eof, daemon=True).start()
    f = open(out, "w", buffering=1)
    last_w = 0.0
    while not stop.is_set():
        t0 = time.monotonic()
        try:
            c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            c.request("GET", "/api/stats")
            r = c.getresponse()
            r.read()
            c.close()
            f.write(f"S {t0:.4f} {1e3 * (time.monotonic() - t0):.3f} {r.status}\n")
        except Exception:
            f.write(f"E {t0:.4f} {1e3 * (time.monotonic() - t0):.3f}\n")
        if t0 - last_w >= 0.25:
            last_w = t0
            try:
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
                c.request("GET", "/api/server")
                body = json.loads(c.getresponse().read())
                c.close()
                w = {"rss_kb": body.get("rss_kb"), "world_control": body.get("world_control"),
                     "exports": body.get("exports"), "embed": body.get("embed")}
                f.write(f"W {t0:.4f} {json.dumps(w, separators=(',', ':'))}\n")
            except Exception:
                pass
            try:
                fds = os.listdir(f"/proc/{pid}/fd")
                socks = 0
                for d in fds:
                    try:
                        socks += os.readlink(f"/proc/{pid}/fd/{d}").startswith("socket:")
                    except OSError:
                        pass
                f.write(f"F {t0:.4f} {len(fds)} {socks}\n")
            except OSError:
                pass
        time.sleep(max(0.0, 0.02 - (time.monotonic() - t0)))
    f.close()


class Sampler:
    def __init__(self, tmp, pid, name):
        self.out = os.path.join(tmp, f"sampler-{name}.txt")
        self.p = subprocess.Popen([PY, ME, "--sampler", str(PORT), str(pid), self.out],
                                  stdin=subprocess.PIPE)
        time.sleep(0.3)

    def stop(self):
        if self.p.poll() is None:
            self.p.stdin.close()
            try:
                self.p.wait(15)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        self.S, self.E, self.W, self.F = [], [], [], []
        for line in open(self.out):
            k, t, rest = line.split(" ", 2)
            if k == "S":
                ms, status = rest.split()
                self.S.append((float(t), float(ms), int(status)))
            elif k == "E":
                self.E.append((float(t), float(rest)))
            elif k == "W":
                self.W.append((float(t), json.loads(rest)))
            elif k == "F":
                n, s = rest.split()
                self.F.append((float(t), int(n), int(s)))
        return self

    def stats_ms(self, t0, t1):
        return ([ms for t, ms, _ in self.S if t0 <= t <= t1] +
                [ms for t, ms in self.E if t0 <= t <= t1])

    def failures(self, t0, t1):
        return (sum(1 for t, _ in self.E if t0 <= t <= t1) +
                sum(1 for t, _, st in self.S if t0 <= t <= t1 and st != 200))

    def kill(self):
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()


def stats_line(label, lat, failed, target=20.0, also=""):
    p99 = pct(lat, 0.99)
    fail = f", {failed} failed" if failed else ""
    fail += f"; {also}" if also else ""
    print(f"{label}: /api/stats p50 {pct(lat, 0.5):.1f} ms, p99 {p99:.1f} ms, max "
          f"{max(lat, default=float('nan')):.1f} ms over {len(lat)} requests{fail} "
          f"(target p99 <= {target:.0f} ms) {verdict(p99 <= target and not failed)}")


async def flooder_async(key, seconds):
    """Part 2's hostile agent: prints "ready" once embodied, floods for
    seconds, then one JSON line of what it did."""
    state = {"ws": None, "last": 0, "nj": 0}
    closes, reconnects, refused = [], 0, 0

    async def reader(ws):
        try:
            async for text in ws:
                if text.startswith('{"type":"step_observation"'):
                    m = json.loads(text)
                    state["last"] = max(state["last"], m["step"])
        except websockets.exceptions.ConnectionClosed:
            pass

    async def embody():
        nonlocal refused
        end = time.monotonic() + 20
        while time.monotonic() < end:
            try:
                ws = await websockets.connect(URL, subprotocols=subprotocols(key),
                                              max_size=2 ** 22)
            except websockets.exceptions.InvalidStatusCode:
                refused += 1  # the key's sockets: the last one still closing
                await asyncio.sleep(0.2)
                continue
            await ws.recv()  # session_open
            await ws.send(json.dumps({"type": "embody_request", "name": "flooder",
                                      "body": {"source": "random"}, "step_hz": 20,
                                      "latency_budget_ms": 100}))
            while True:
                m = json.loads(await ws.recv())
                if m["type"] in ("embody_grant", "error"):
                    break
            if m["type"] == "embody_grant":
                state.update(ws=ws, last=0, nj=m["n_joints"])
                return asyncio.get_running_loop().create_task(reader(ws))
            await ws.close()  # concurrent-agents: the last body still ending
            await asyncio.sleep(0.2)
        raise RuntimeError("the flooder could not embody again in 20 s")

    task = await embody()
    print("ready", flush=True)
    bad = '{"type":"step_action","step":%d,"action":[' + ",".join(["0.0"] * 40) + "]}"
    n, answered = 0, -1
    t0 = time.monotonic()
    end = t0 + seconds
    while time.monotonic() < end:
        ws, last = state["ws"], state["last"]
        try:
            if last > answered:
                await ws.send(json.dumps({"type": "step_action", "step": last,
                                          "action": [0.0] * state["nj"]}))
                answered = last
            for k in range(50):
                await ws.send(bad % max(0, last - 10 - k % 3))
                n += 1
        except websockets.exceptions.ConnectionClosed as e:
            closes.append(e.code)
            task.cancel()
            task = await embody()
            answered = -1
            reconnects += 1
        await asyncio.sleep(0)
    took = time.monotonic() - t0
    try:
        await state["ws"].send(json.dumps({"type": "release"}))
        await state["ws"].close()
    except websockets.exceptions.ConnectionClosed:
        pass
    task.cancel()
    print(json.dumps({"sent": n, "seconds": took, "reconnects": reconnects,
                      "closes": closes, "handshakes_refused": refused}), flush=True)


async def viewers_async(n, seconds):
    """Part 2's World viewers: "ready" once all are connected, then one
    JSON line: each one's frames in seconds."""
    conns = [await websockets.connect(f"ws://127.0.0.1:{PORT}/biosphere/stream",
                                      max_size=2 ** 24) for _ in range(n)]
    counts = [0] * n
    print("ready", flush=True)
    end = time.monotonic() + seconds

    async def count(k, ws):
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            try:
                text = await asyncio.wait_for(ws.recv(), left)
            except asyncio.TimeoutError:
                return
            if isinstance(text, str) and text.startswith('{"t"'):
                counts[k] += 1
    await asyncio.gather(*(count(k, ws) for k, ws in enumerate(conns)))
    for ws in conns:
        await ws.close()
    print(json.dumps({"frames": counts, "seconds": seconds}), flush=True)


# ---- the server

def port_free(port):
    for host in ("0.0.0.0", "127.0.0.1"):
        s = socket.socket()
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host, port))
        except OSError:
            return False
        finally:
            s.close()
    return True


def tool(*args):
    r = subprocess.run([os.path.join(BIN, args[0]), *args[1:]], capture_output=True, text=True)
    if r.returncode:
        raise CannotRun(f"{args[0]} {' '.join(args[1:3])}: exit {r.returncode}: "
                        f"{r.stderr.strip()[-500:]}")
    return r.stdout


def start_server(tmp, db):
    log = open(os.path.join(tmp, "serve.log"), "ab")
    web = os.path.join(ROOT, "build", "web")
    if not os.path.isdir(web):
        web = os.path.join(BIN, "..", "web")
    p = subprocess.Popen([os.path.join(BIN, "oyk-serve"), "--db", db, "--port", str(PORT),
                          "--jobs", "1", "--web", web], stdout=log, stderr=log,
                         start_new_session=True)
    end = time.monotonic() + 60
    while time.monotonic() < end:
        if p.poll() is not None:
            break
        try:
            if get_json("/api/biosphere", timeout=2).get("active"):
                return p
        except Exception:
            pass
        time.sleep(0.2)
    stop_server(p)
    raise CannotRun("oyk-serve did not come up: "
                    + open(os.path.join(tmp, "serve.log")).read()[-2000:])


def stop_server(p):
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(20)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(p.pid, signal.SIGKILL)  # anything of its group still there
    except ProcessLookupError:
        pass
    if p.poll() is None:
        p.wait()


def leftovers(tmp):
    """pids of processes still running on this bench's files (the World
    and evolution children run in process groups of their own)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit() and int(d) != os.getpid():
            try:
                if tmp.encode() in open(f"/proc/{d}/cmdline", "rb").read():
                    out.append(int(d))
            except OSError:
                pass
    return out


def status_kb(pid, field):
    for line in open(f"/proc/{pid}/status"):
        if line.startswith(field + ":"):
            return int(line.split()[1])
    return 0


TICK = os.sysconf("SC_CLK_TCK")


def proc_cpu(pid):
    """user + system seconds of pid (0 when it is gone)"""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / TICK
    except OSError:
        return 0.0


def children_of(pid):
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(d))
            except (OSError, ValueError, IndexError):
                pass
    return out


class Cpu:
    """The CPU used from its making to line(): oyk-serve's, its
    children's, this bench's own (its helper processes included), and the
    rest of the machine's (the niced part of which is a background job)."""

    def __init__(self, pid):
        self.pid = pid
        self.snap0 = self.snap()

    def snap(self):
        import resource
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:9]]
        busy = v[0] + v[1] + v[2] + v[5] + v[6] + v[7]
        kids = sum(proc_cpu(c) for c in children_of(self.pid))
        me = os.times()
        done = resource.getrusage(resource.RUSAGE_CHILDREN)
        bench = (me.user + me.system + done.ru_utime + done.ru_stime
                 + sum(proc_cpu(c) for c in children_of(os.getpid())))
        return time.monotonic(), busy / TICK, v[1] / TICK, proc_cpu(self.pid), kids, bench

    def line(self):
        t0, b0, n0, s0, k0, m0 = self.snap0
        t1, b1, n1, s1, k1, m1 = self.snap()
        dt = max(t1 - t0, 1e-9)
        serve, kids, bench = s1 - s0, max(0.0, k1 - k0), m1 - m0
        others = max(0.0, b1 - b0 - serve - kids - bench)
        return (f"cpu meanwhile: oyk-serve {100 * serve / dt:.0f}% of a core, its children "
                f"{100 * kids / dt:.0f}%, this bench's clients {100 * bench / dt:.0f}%, other "
                f"processes {100 * others / dt:.0f}% ({100 * (n1 - n0) / dt:.0f}% niced); the "
                f"machine {100 * (b1 - b0) / dt:.0f}% of {100 * (os.cpu_count() or 1)}%")


def reset_peak(pid):
    """VmHWM starts over from the current RSS (Linux's clear_refs 5)."""
    try:
        with open(f"/proc/{pid}/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


# ---- 1. junk flood

async def junk_flood(pid, key, tmp):
    print(f"\n== 1. junk flood: {JUNK:,} non-JSON messages from one free key that reads "
          f"no reply ==")
    before = get_json("/api/server")["rss_kb"]
    peak_ok = reset_peak(pid)
    closed0 = get_json("/api/server").get("embed", {}).get("closed_overflow", 0)
    before_paused = get_json("/api/server").get("embed", {}).get("reading_paused", 0)
    sampler = Sampler(tmp, pid, "junk")
    cpu = Cpu(pid)
    try:
        ws = await websockets.connect(URL, subprotocols=subprotocols(key), max_size=2 ** 22)
        await ws.recv()  # session_open
        ws.transport.pause_reading()  # never reads a reply
        sent = 0
        t0 = time.monotonic()
        try:
            for _ in range(JUNK):
                await ws.send("x")
                sent += 1
        except websockets.exceptions.ConnectionClosed:
            pass
        t_sent = time.monotonic()
        ws.transport.resume_reading()
        seen, code, reason = [], None, None
        end = time.monotonic() + 20
        try:
            while time.monotonic() < end:
                seen.append(await asyncio.wait_for(ws.recv(), max(0.01, end - time.monotonic())))
        except websockets.exceptions.ConnectionClosed as e:
            code, reason = e.code, e.reason
        except asyncio.TimeoutError:
            pass
        t_end = time.monotonic()
        cpu_line = cpu.line()
        if code is None:
            await ws.close()
        time.sleep(0.3)
    finally:
        sampler.stop()
    after = get_json("/api/server")
    hwm = status_kb(pid, "VmHWM")
    last = {}
    try:
        last = json.loads(seen[-1]) if seen else {}
    except ValueError:
        pass
    rss_max = max([w["rss_kb"] for _, w in sampler.W if w.get("rss_kb")] + [after["rss_kb"]])
    peak = max(hwm, rss_max) if peak_ok else rss_max
    grew_end, grew_peak = mb(after["rss_kb"] - before), mb(peak - before)
    rate = sent / max(t_sent - t0, 1e-9)
    print(f"  sent {sent:,} of {JUNK:,} in {t_sent - t0:.2f} s ({rate:,.0f}/s); "
          f"then read {len(seen)} replies, the last {last.get('type')} {last.get('code')!r}; "
          f"embed.closed_overflow +{after.get('embed', {}).get('closed_overflow', 0) - closed0}")
    how = ("VmHWM reset at the start" if peak_ok
           else "rss_kb samples: VmHWM could not be reset")
    print(f"  RSS {mb(before):.1f} MB before, {mb(after['rss_kb']):.1f} MB after, peak "
          f"{mb(peak):.1f} MB ({how})")
    print("  " + cpu_line)
    print(f"junk flood: time to send {t_sent - t0:.2f} s for {sent:,} messages "
          f"(no target: reported)")
    # the server takes a client's messages at its fair share (oyk-serve(1)
    # EMBEDDING API, Limits): a flooder is paced, its reading paused, and
    # closed with 1008 only when what waits for it passes the bound
    paused = after.get("embed", {}).get("reading_paused")
    paced = paused is not None and paused > before_paused
    print(f"junk flood: flooder paced to its share (reading paused "
          f"{(paused or 0) - before_paused} times), closed {code} {reason!r} "
          f"(expected: paced, or closed 1008 'send queue overflow') "
          f"{verdict(paced or (code, reason) == (1008, 'send queue overflow'))}")
    print(f"junk flood: RSS growth {grew_peak:+.1f} MB at peak, {grew_end:+.1f} MB at the end "
          f"(target <= 16 MB) {verdict(grew_peak <= 16)}")
    stats_line("junk flood", sampler.stats_ms(t0, t_end), sampler.failures(t0, t_end))


# ---- 2. action flood

def record(tmp, sql, *args):
    import sqlite3
    con = sqlite3.connect(f"file:{os.path.join(tmp, 'h.db')}?mode=ro", uri=True, timeout=10)
    try:
        return con.execute(sql, args).fetchall()
    finally:
        con.close()


def first_loss(notes):
    """The notes up to the first lost body, the last 6 of them."""
    for i, (_, x) in enumerate(notes):
        if x.startswith("closed") or ('"terminated"' in x and '"released"' not in x):
            return notes[max(0, i - 5):i + 1]
    return notes[-6:]


def read_ready(p, what, timeout):
    """Wait for a helper's "ready" line."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = p.stdout.readline()
        if not line:
            break
        if line.strip() == "ready":
            return
    raise CannotRun(f"the {what} did not start: exit {p.poll()}")


async def steady_agent(key, seconds):
    """The paid agent: 60 Hz, every observation answered at once, for
    seconds; then released. A body lost (its socket closed, or
    terminated without a respawn) is asked for again at once. Returns
    what it saw."""
    st = {"obs": 0, "skipped": 0, "ended": [], "gaps": [], "notes": []}
    t_start = time.monotonic()
    end = t_start + seconds
    embody = json.dumps({"type": "embody_request", "name": "steady",
                         "body": {"source": "top"}, "auto_respawn": True})

    def note(text):
        st["notes"].append((round(time.monotonic() - t_start, 3), text))

    while True:
        ws = await websockets.connect(URL, subprotocols=subprotocols(key), max_size=2 ** 22)
        await ws.recv()  # session_open
        await ws.send(embody)
        zeros, lastt, released, closing = None, None, False, False

        async def send(text):
            # once the server's close has come, a send raises: what came
            # before the close (the skips, the error, the terminated) is
            # still read, as the protocol has it
            nonlocal closing
            if not closing:
                try:
                    await ws.send(text)
                except websockets.exceptions.ConnectionClosed:
                    closing = True
        try:
            while True:
                if not released and time.monotonic() >= end:
                    await send('{"type":"release"}')
                    released = True
                text = await asyncio.wait_for(ws.recv(), 10)
                if text.startswith('{"type":"step_observation"'):
                    step = json.loads(text)["step"]
                    await send('{"type":"step_action","step":%d,"action":[%s]}' % (step, zeros))
                    now = time.monotonic()
                    if lastt is not None and not released:
                        st["gaps"].append(1e3 * (now - lastt))
                    lastt = now
                    st["obs"] += 1
                    continue
                m = json.loads(text)
                note(text[:120])
                if m["type"] == "embody_grant":
                    zeros = ",".join(["0.0"] * m["n_joints"])
                elif m["type"] == "step_skipped":
                    st["skipped"] += 1
                elif m["type"] == "terminated":
                    st["ended"].append(m)
                    if m["reason"] == "released":
                        break
                    if not m.get("respawn"):  # lost its body (latency, ...): again
                        await send(embody)
                elif m["type"] == "error" and zeros is None:
                    raise CannotRun(f"the paid agent was refused a body: {text}")
        except websockets.exceptions.ConnectionClosed as e:
            note(f"closed {e.code} {e.reason}")
            if time.monotonic() < end:
                continue  # its body is gone with the socket: again
        await ws.close()
        return st


async def agent_and_viewers(pid, key, tmp, helpers, seconds, name):
    """The paid agent and the World's viewers for seconds: what they saw,
    and the server meanwhile."""
    viewers = subprocess.Popen([PY, ME, "--viewers", str(PORT), str(VIEWERS), str(seconds)],
                               stdout=subprocess.PIPE, text=True)
    helpers.append(viewers)
    read_ready(viewers, "viewers", 30)
    sampler = Sampler(tmp, pid, name)
    row0 = record(tmp, "SELECT coalesce(max(id), 0) FROM embed_sessions")[0][0]
    r = {"t0": time.monotonic()}
    cpu = Cpu(pid)
    try:
        agent = await steady_agent(key, seconds)
    finally:
        r["t1"] = time.monotonic()
        r["cpu"] = cpu.line()
        sampler.stop()
    try:
        vout, _ = viewers.communicate(timeout=30)
        v = json.loads(vout.strip().splitlines()[-1])
    except (subprocess.TimeoutExpired, ValueError, IndexError):
        raise CannotRun(f"the viewers failed (exit {viewers.poll()})")
    time.sleep(0.5)  # the last end recorded
    rows = record(tmp, "SELECT end_reason, steps, skipped_steps FROM embed_sessions WHERE "
                       "agent_name = 'steady' AND id > ? ORDER BY id", row0)
    rt = [e["round_trip_ms"] for e in agent["ended"] if e.get("round_trip_ms")]
    r.update(agent=agent, sampler=sampler, rows=rows,
             fps=sorted(n / v["seconds"] for n in v["frames"]),
             # the record's count: a body ended with its socket tells nothing
             skipped=max(agent["skipped"], sum(x[2] or 0 for x in rows)),
             lost=[x[0] for x in rows if x[0] != "released"],
             rtt_p99=max((x["p99"] for x in rt), default=float("nan")),
             rtt_med=pct([x["median"] for x in rt], 0.5),
             rtt_max=max((x["max"] for x in rt), default=float("nan")))
    return r


async def action_flood(pid, keys, tmp, helpers):
    calm_s = round(SECS / 3)
    print(f"\n== 2. action flood: a free key's bad actions for {SECS:.0f} s, a paid agent at "
          f"60 Hz and {VIEWERS} World viewers beside it (and the same for {calm_s} s without "
          f"the flood, first) ==")
    calm = await agent_and_viewers(pid, keys["paid"], tmp, helpers, calm_s, "calm")
    before = get_json("/api/server")
    # (the key in the environment, not on a command line anyone can read)
    flooder = subprocess.Popen([PY, ME, "--flooder", str(PORT), str(SECS + 1.5)],
                               stdout=subprocess.PIPE, text=True,
                               env=dict(os.environ, OYK_BENCH_HOSTILE_KEY=keys["free"]))
    helpers.append(flooder)
    read_ready(flooder, "flooder", 30)
    r = await agent_and_viewers(pid, keys["paid"], tmp, helpers, SECS, "action")
    try:
        fout, _ = flooder.communicate(timeout=60)
        f = json.loads(fout.strip().splitlines()[-1])
    except (subprocess.TimeoutExpired, ValueError, IndexError):
        raise CannotRun(f"the flooder failed (exit {flooder.poll()})")
    after = get_json("/api/server")
    wc = ([w["world_control"] for _, w in r["sampler"].W if w.get("world_control")]
          + [after["world_control"]])
    qmax = max(w["queued_bytes"] for w in wc)
    refused = after["world_control"]["refused_writes"] - before["world_control"]["refused_writes"]
    closes = {}
    for c in f["closes"]:
        closes[c] = closes.get(c, 0) + 1
    how = ", ".join(f"{c} x{k}" for c, k in sorted(closes.items(), key=str)) or "nothing"
    if f["handshakes_refused"]:
        how += f"; handshakes refused {f['handshakes_refused']}"
    print(f"  flooder: {f['sent']:,} bad actions in {f['seconds']:.1f} s, {f['reconnects']} "
          f"reconnects (closed with {how})")
    for label, x in (("without the flood", calm), ("with the flood", r)):
        a = x["agent"]
        print(f"  paid agent {label}: {a['obs']} observations answered in "
              f"{x['t1'] - x['t0']:.1f} s, every {pct(a['gaps'], 0.5):.1f} ms (p99 "
              f"{pct(a['gaps'], 0.99):.1f} ms) as it saw them; round trip median "
              f"{x['rtt_med']:.2f} ms, p99 {x['rtt_p99']:.2f} ms, max {x['rtt_max']:.2f} ms")
        print("    in the record: " + ", ".join(
            f"{e[0]} after {e[1]} steps, {e[2]} skipped" for e in x["rows"]))
        if x["lost"]:
            print("    before its first loss (s from its start): "
                  + "; ".join(f"{t} {m}" for t, m in first_loss(a["notes"])))
        print(f"    World viewers' frames/s: {', '.join(f'{v:.1f}' for v in x['fps'])}")
        print("    " + x["cpu"])
    print(f"action flood: bad actions sent {f['sent'] / f['seconds']:,.0f}/s, "
          f"{f['reconnects']} reconnects (no target: reported)")
    print(f"action flood: paid agent skipped {r['skipped']} steps, lost {len(r['lost'])} bodies "
          f"(without the flood: {calm['skipped']}, {len(calm['lost'])} in {calm_s} s) (target 0) "
          f"{verdict(r['skipped'] == 0 and not r['lost'])}")
    print(f"action flood: paid agent round trip p99 {r['rtt_p99']:.2f} ms (without the flood "
          f"{calm['rtt_p99']:.2f} ms) (target <= 30 ms, its budget) {verdict(r['rtt_p99'] <= 30)}")
    fps = r["fps"]
    print(f"action flood: World viewers min {fps[0]:.1f}, median {pct(fps, 0.5):.1f} frames/s "
          f"(without the flood min {calm['fps'][0]:.1f}) (target >= 55 each) "
          f"{verdict(fps[0] >= 55)}")
    print(f"action flood: world_control queued_bytes at most {qmax} B, refused_writes +{refused} "
          f"(target 0 refused) {verdict(refused == 0)}")
    lat = r["sampler"].stats_ms(r["t0"], r["t1"])
    calm_lat = calm["sampler"].stats_ms(calm["t0"], calm["t1"])
    stats_line("action flood", lat, r["sampler"].failures(r["t0"], r["t1"]),
               also=f"without the flood p99 {pct(calm_lat, 0.99):.1f} ms")


# ---- 3. unread exports

def peek(s):
    """What the server has sent so far, unread: bytes, b"" when it closed,
    None when nothing yet."""
    try:
        return s.recv(4096, socket.MSG_PEEK | socket.MSG_DONTWAIT)
    except BlockingIOError:
        return None
    except OSError:
        return b""


def classify(data):
    if data is None:
        return "no answer yet"
    if not data:
        return "closed, no answer"
    head = data.split(b"\r\n\r\n", 1)[0].decode("latin-1")
    lines = head.split("\r\n")
    parts = lines[0].split()
    status = parts[1] if len(parts) > 1 else "?"
    retry = any(h.lower().startswith("retry-after:") for h in lines[1:])
    if status == "200":
        return "200, body started"
    if status in ("503", "429"):
        return f"{status}{' with Retry-After' if retry else ' without Retry-After'}"
    return f"{status} (other)"


def fd_targets(pid):
    out = []
    for d in os.listdir(f"/proc/{pid}/fd"):
        try:
            out.append(os.readlink(f"/proc/{pid}/fd/{d}"))
        except OSError:
            pass
    return out


def fds_of(pid):
    t = fd_targets(pid)
    return len(t), sum(1 for x in t if x.startswith("socket:"))


def export_round(pid, hold):
    """EXPORTS requests opened at once, never read, held for hold seconds
    from the first, then closed: their answers and the server's
    descriptors meanwhile."""
    req = (f"GET {EXPORT_PATH} HTTP/1.1\r\nHost: 127.0.0.1:{PORT}\r\n"
           f"User-Agent: oyk-bench-hostile\r\n\r\n").encode()
    socks, r = [], {"failed_connect": 0, "t0": time.monotonic()}
    try:
        for i in range(EXPORTS):
            s = socket.socket()
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            try:
                # (4 in a row from each address: its own cap first)
                s.bind((f"127.0.2.{1 + i * EXPORT_ADDRS // EXPORTS}", 0))
                s.settimeout(5)
                s.connect(("127.0.0.1", PORT))
                s.sendall(req)
                socks.append(s)
            except OSError:
                r["failed_connect"] += 1
                s.close()
        r["t_open"] = time.monotonic()
        # each one's answer, as far as the server sent it (peeked, not read)
        kinds = [None] * len(socks)
        end = time.monotonic() + 5
        while time.monotonic() < end and any(k is None for k in kinds):
            for i, s in enumerate(socks):
                if kinds[i] is None:
                    d = peek(s)
                    if d is not None and (not d or b"\r\n\r\n" in d or len(d) >= 4096):
                        kinds[i] = classify(d)
            time.sleep(0.05)
        r["counts"] = {}
        for k in kinds:
            k = k or classify(None)
            r["counts"][k] = r["counts"].get(k, 0) + 1
        held = []
        while time.monotonic() < r["t0"] + hold:
            held.append(fds_of(pid))
            time.sleep(0.25)
        r["fds_held"] = max(n for n, _ in held)
        r["socks_held"] = max(k for _, k in held)
        r["others_held"] = max(n - k for n, k in held)
        r["gone"] = sum(1 for s in socks if peek(s) == b"")  # the server let go
        r["exports"] = get_json("/api/server").get("exports")
    finally:
        for s in socks:
            s.close()
    time.sleep(2.0)
    r["files_after"] = fd_targets(pid)
    r["t_after"] = time.monotonic()
    return r


def unread_exports(pid, tmp):
    hold = (8, 5)
    print(f"\n== 3. unread exports: {EXPORTS} GET {EXPORT_PATH} from {EXPORT_ADDRS} addresses, "
          f"never read, held {hold[0]} s, closed; then again, held {hold[1]} s ==")
    size = len(tool("oyk-export", "--db", os.path.join(tmp, "h.db"), "--table", "genomes",
                    "--format", "jsonl"))
    before_rss = get_json("/api/server")["rss_kb"]
    peak_ok = reset_peak(pid)
    files0 = fd_targets(pid)
    fd0, sock0 = len(files0), sum(1 for x in files0 if x.startswith("socket:"))
    sampler = Sampler(tmp, pid, "exports")
    cpu = Cpu(pid)
    try:
        rounds = [export_round(pid, h) for h in hold]
        cpu_line = cpu.line()
        after = get_json("/api/server")
    finally:
        sampler.stop()
    hwm = status_kb(pid, "VmHWM")
    rss_max = max([w["rss_kb"] for _, w in sampler.W if w.get("rss_kb")] + [after["rss_kb"]])
    peak = max(hwm, rss_max) if peak_ok else rss_max
    print(f"  the export is {size:,} bytes (oyk-export's)")
    for k, r in enumerate(rounds):
        fa = r["files_after"]
        r["fds_after"] = len(fa)
        r["socks_after"] = sum(1 for x in fa if x.startswith("socket:"))
        ex = r["exports"]
        print(f"  round {k + 1}: {EXPORTS - r['failed_connect']} requests sent in "
              f"{r['t_open'] - r['t0']:.2f} s ({r['failed_connect']} could not connect); answers: "
              + ", ".join(f"{v} {c}" for c, v in sorted(r["counts"].items(), key=lambda x: -x[1]))
              + f"; the server let go of {r['gone']} before they were closed at {hold[k]} s")
        print(f"    descriptors while held {r['fds_held']} ({r['socks_held']} sockets, "
              f"{r['others_held'] - (fd0 - sock0):+d} others), 2 s after closing "
              f"{r['fds_after']} ({r['socks_after']} sockets); /api/server exports: "
              + (json.dumps(ex, separators=(",", ":")) if ex is not None
                 else "(not reported by this server)"))
    extra = {}
    for x in rounds[-1]["files_after"]:
        extra[x] = extra.get(x, 0) + 1
    for x in files0:
        if extra.get(x):
            extra[x] -= 1
    extra = {os.path.basename(x) if x.startswith(tmp) else x: n for x, n in extra.items() if n > 0}
    if extra:
        print("  open at the end, not before: " + ", ".join(
            f"{x}{' x%d' % n if n > 1 else ''}" for x, n in sorted(extra.items())))
    print("  " + cpu_line)
    r1 = rounds[0]
    started = r1["counts"].get("200, body started", 0)
    refusals = sum(v for c, v in r1["counts"].items() if c[:3] in ("503", "429"))
    print(f"unread exports: {refusals} refused (503/429), {started} started a body, "
          f"{EXPORTS - refusals - started} neither (no target: reported)")
    t0, t1 = rounds[0]["t0"], rounds[-1]["t_after"]
    stats_line("unread exports", sampler.stats_ms(t0, t1), sampler.failures(t0, t1))
    fd_held = max(r["fds_held"] for r in rounds)
    fd_end = rounds[-1]["fds_after"]
    # (SQLite keeps a closed connection's descriptor while another
    # connection of the process holds a lock on the file, as the server's
    # own WAL reader always does, and reuses it for the next: at most one
    # per export streaming at once is left)
    cap = next((r["exports"]["max"] for r in rounds if r["exports"]), 8)
    print(f"unread exports: descriptors {fd0} before ({sock0} sockets), {fd_held} at most while "
          f"held, {' then '.join(str(r['fds_after']) for r in rounds)} after each round "
          f"(target: bounded, back to before but for at most one per export at once, {cap}) "
          f"{verdict(fd_end <= fd0 + cap)}")
    print(f"unread exports: RSS {mb(before_rss):.1f} MB before, peak {mb(peak):.1f} MB, "
          f"{mb(after['rss_kb']):.1f} MB after: growth {mb(peak - before_rss):+.1f} MB at peak "
          f"(target <= 16 MB, the junk flood's) {verdict(mb(peak - before_rss) <= 16)}")


# ---- main

def main():
    for t in ("oyk-serve", "oyk-evolve", "oyk-biosphere", "oyk-export"):
        if not os.access(os.path.join(BIN, t), os.X_OK):
            print(f"bench: {os.path.join(BIN, t)} is missing (run 'make bench')", file=sys.stderr)
            return 1
    if not port_free(PORT):
        print(f"bench: hostile: port {PORT} is in use (OYK_BENCH_HOSTILE_PORT sets another)",
              file=sys.stderr)
        return 1
    tmp = tempfile.mkdtemp(prefix="oyk-bench-hostile-")
    server, helpers, status = None, [], 0
    t_start = time.monotonic()
    print(f"\n== hostile clients (issue 16): one oyk-serve on port {PORT}, {os.cpu_count()} cpus, "
          f"load average {os.getloadavg()[0]:.2f} at the start ==")
    try:
        db = os.path.join(tmp, "h.db")
        tool("oyk-evolve", "--db", db, "--seed", "5", "--generations", "2", "--duration", "2",
             "--quiet")
        open(db + ".paused", "w").write("paused\n")  # evolution holds still
        keys = {}
        for name, ws, tier in [("free", "free-lab", "free"), ("paid", "paid-lab", "paid")]:
            keys[name] = tool("oyk-serve", "key", "add", "--workspace", ws, "--tier", tier,
                              "--db", db).strip()
        server = start_server(tmp, db)
        for k, part in (("1", lambda: asyncio.run(junk_flood(server.pid, keys["free"], tmp))),
                        ("2", lambda: asyncio.run(action_flood(server.pid, keys, tmp, helpers))),
                        ("3", lambda: unread_exports(server.pid, tmp))):
            if k not in PARTS:
                continue
            try:
                part()
            except (CannotRun, OSError, RuntimeError, ValueError, KeyError,
                    asyncio.TimeoutError, websockets.exceptions.WebSocketException) as e:
                print(f"ERROR: this part could not run: {type(e).__name__}: {e}", file=sys.stderr)
                status = 1
            if server.poll() is not None:
                raise CannotRun(f"oyk-serve exited ({server.returncode}): "
                                + open(os.path.join(tmp, "serve.log")).read()[-2000:])
        try:
            get_json("/api/stats")
        except Exception as e:
            print(f"ERROR: the site no longer answers: {e}", file=sys.stderr)
            status = 1
    except CannotRun as e:
        print(f"bench: hostile: {e}", file=sys.stderr)
        status = 1
    finally:
        for h in helpers:
            if h.poll() is None:
                h.kill()
                h.wait()
        if server is not None:
            stop_server(server)
        for pid in leftovers(tmp):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"  (hostile bench: {time.monotonic() - t_start:.0f} s, load average "
          f"{os.getloadavg()[0]:.2f} at the end)")
    return status


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--sampler":
        PORT = int(sys.argv[2])
        sampler_main(PORT, int(sys.argv[3]), sys.argv[4])
    elif len(sys.argv) > 1 and sys.argv[1] == "--flooder":
        PORT = int(sys.argv[2])
        URL = f"ws://127.0.0.1:{PORT}/embed/v1"
        asyncio.run(flooder_async(os.environ["OYK_BENCH_HOSTILE_KEY"], float(sys.argv[3])))
    elif len(sys.argv) > 1 and sys.argv[1] == "--viewers":
        PORT = int(sys.argv[2])
        asyncio.run(viewers_async(int(sys.argv[3]), float(sys.argv[4])))
    else:
        sys.exit(main())
