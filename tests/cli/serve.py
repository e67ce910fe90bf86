"""CLI tests of oyk-serve: the REST contract field by field and header by
header, the two WebSocket streams (the reference's §9 subscriber, run
unchanged, and a Node client), the Lab's choice, pause and resume with the
admin token, a killed child restarted, static files and their MIME types,
traversal attempts, a few hundred malformed requests, a clean stop, and
the recorded trajectories (JSON and Parquet) of a record made with
oyk-evolve --record-trajectories.

Run with Debian's python3 (it has python3-websockets):
    OYK_BIN=build/bin /usr/bin/python3 tests/cli/serve.py
OYK_TEST_PORT sets the port (default 8765, the one the reference's
subscriber example connects to).
"""
import asyncio
import json
from http.client import HTTPConnection
import os
import shutil
import signal
import socket
import sqlite3
import struct
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request

import websockets

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lib  # noqa: E402  (the shared counters and checks)
from lib import ok, eq  # noqa: E402

BIN = os.environ["OYK_BIN"]
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
PORT = int(os.environ.get("OYK_TEST_PORT", "8765"))
TMP = tempfile.mkdtemp(prefix="oyk-serve-test-")
T0 = time.time()


def mark(section):
    """A section begins: its start time on stderr (what a slow run spent
    where)."""
    print(f"serve: {time.time() - T0:6.1f} s  {section}", file=sys.stderr, flush=True)


def http(method, path, headers=None, body=None, port=PORT):
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}",
                                 method=method, headers=headers or {},
                                 data=body)
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, {k.lower(): v for k, v in r.headers.items()}, r.read()
    except urllib.error.HTTPError as e:
        return e.code, {k.lower(): v for k, v in e.headers.items()}, e.read()


def get_json(path, port=PORT):
    status, _, body = http("GET", path, port=port)
    return status, json.loads(body)


def walk_genomes(query="", limit=50, pause=0.0, slow=10**9, port=PORT):
    """Every page of /api/dataset/genomes (query: its filters): the rows
    met, in order, and the number of pages. The first `slow` pages are of
    `limit` rows, `pause` seconds apart; then pages of 500 follow at once,
    to catch up with evolution."""
    rows, cursor, pages = [], None, 0
    while True:
        n = limit if pages < slow else 500
        q = f"limit={n}" + (f"&cursor={cursor}" if cursor else "") + (f"&{query}" if query else "")
        status, page = get_json(f"/api/dataset/genomes?{q}", port=port)
        if status != 200:
            raise ValueError(f"{q}: {status} {page}")
        rows += page["genomes"]
        pages += 1
        cursor = page["next_cursor"]
        if cursor is None:
            return rows, pages
        if pages < slow:
            time.sleep(pause)


def raw(request, port=PORT, read=True):
    """Send bytes as they are; the status line (or '' when the server
    closed without one)."""
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    try:
        s.sendall(request)
        if not read:
            return ""
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
        try:
            s.settimeout(0.5)
            while True:
                chunk = s.recv(65536)
                if not chunk:
                    break
                data += chunk
        except OSError:
            pass
        return data.decode("latin-1")
    except OSError:
        return ""
    finally:
        s.close()


def wait_for(what, cond, timeout=60.0):
    end = time.time() + timeout
    while time.time() < end:
        try:
            if cond():
                return True
        # (TypeError: null not yet a number; sqlite3.Error: a record that
        # oyk-evolve has made but not yet given its tables)
        except (OSError, ValueError, KeyError, TypeError, urllib.error.URLError, sqlite3.Error):
            pass
        time.sleep(0.2)
    ok(f"waiting for {what}", False, f"(not within {timeout} s)")
    return False


def tool(*args, **kw):
    return subprocess.run([os.path.join(BIN, args[0])] + list(args[1:]),
                          capture_output=True, text=True, **kw)


class Server:
    def __init__(self, db, *extra, port=PORT):
        self.port = port
        self.log = open(os.path.join(TMP, f"serve-{port}.log"), "a")
        self.p = subprocess.Popen(
            [os.path.join(BIN, "oyk-serve"), "--db", db, "--port", str(port),
             "--jobs", "1", "--duration", "1", "--web",
             os.path.join(TMP, "web")] + list(extra),
            stdout=subprocess.DEVNULL, stderr=self.log)
        wait_for("the server to listen",
                 lambda: http("GET", "/api/stats", port=port)[0] == 200, 20)

    def children(self):
        out = subprocess.run(["pgrep", "-a", "-P", str(self.p.pid)],
                             capture_output=True, text=True).stdout
        kids = {}
        for line in out.splitlines():
            pid, cmd = line.split(" ", 1)
            kids[os.path.basename(cmd.split()[0])] = int(pid)
        return kids

    def stop(self):
        self.p.send_signal(signal.SIGTERM)
        try:
            rc = self.p.wait(60)
        except subprocess.TimeoutExpired:
            self.p.kill()
            rc = "timeout"
        self.log.close()
        return rc


def q(db, sql, *args):
    c = sqlite3.connect(db)
    try:
        return c.execute(sql, args).fetchall()
    finally:
        c.close()


async def collect(path, seconds, port=PORT):
    msgs = []
    async with websockets.connect(f"ws://127.0.0.1:{port}{path}",
                                  max_size=None) as ws:
        end = time.time() + seconds
        while time.time() < end:
            try:
                m = await asyncio.wait_for(ws.recv(), end - time.time())
            except asyncio.TimeoutError:
                break
            msgs.append(json.loads(m))
    return msgs


def main():
    # ---- usage ----
    mark('usage')
    r = tool("oyk-serve", "--help")
    eq("--help", r.returncode, 0)
    ok("--help usage", r.stdout.startswith("usage: oyk-serve"))
    ok("--version", tool("oyk-serve", "--version").stdout.startswith("oyk-serve "))
    for args in (["--port", "0"], ["--port", "70000"], ["--jobs", "0"],
                 ["--residents", "33"], ["--duration", "0"], ["--bogus"],
                 ["extra"], ["--eval-timeout", "5"],
                 ["--eval-cmd", "cat", "--eval-timeout", "-1"],
                 ["--eval-cmd", "cat", "--record-trajectories"]):
        eq(f"usage {args}", tool("oyk-serve", *args).returncode, 2)
    r = tool("oyk-serve", "--admin-token-file", os.path.join(TMP, "none"))
    eq("missing token file", r.returncode, 1)
    ok("missing token file message", "cannot open" in r.stderr, r.stderr)
    short = os.path.join(TMP, "short")
    with open(short, "w") as f:
        f.write("abc\n")
    r = tool("oyk-serve", "--admin-token-file", short)
    eq("short token", r.returncode, 2)
    long_tok = os.path.join(TMP, "long")
    with open(long_tok, "w") as f:
        f.write("x" * 401 + "\n")  # over what an Authorization header can carry here
    r = tool("oyk-serve", "--admin-token-file", long_tok)
    eq("long token", (r.returncode, "8 to 400 characters" in r.stderr), (2, True))
    r = tool("oyk-serve", "--web", os.path.join(TMP, "nowhere"), "--port",
             str(PORT), "--db", os.path.join(TMP, "x.db"))
    eq("missing web dir", r.returncode, 1)

    # the pages: fixtures of every type the site serves
    web = os.path.join(TMP, "web")
    os.makedirs(os.path.join(web, "sub"))
    files = {"index.html": "<!doctype html><title>i</title>",
             "lab.html": "lab", "world.html": "world", "docs.html": "docs",
             "dataset.html": "dataset", "m.mjs": "export const a = 1;",
             "j.json": "{}", "s.svg": "<svg/>", "f.woff2": "wOF2",
             "c.css": "body{}", "sub/x.js": "1", ".hidden": "secret"}
    for name, text in files.items():
        with open(os.path.join(web, name), "w") as f:
            f.write(text)
    with open(os.path.join(TMP, "outside.txt"), "w") as f:
        f.write("outside")
    os.symlink(os.path.join(TMP, "outside.txt"), os.path.join(web, "out.txt"))

    token = "s3cret-token-for-tests"
    tokfile = os.path.join(TMP, "token")
    with open(tokfile, "w") as f:
        f.write(f"  {token}\n")
    db = os.path.join(TMP, "site.db")
    srv = Server(db, "--admin-token-file", tokfile)

    # the port is taken: a second server says so
    r = tool("oyk-serve", "--db", os.path.join(TMP, "other.db"), "--port",
             str(PORT), "--web", web)
    eq("port in use", r.returncode, 1)
    ok("port in use message", f"cannot listen on 127.0.0.1:{PORT}" in r.stderr, r.stderr)

    # evolution runs: generations land in the record
    wait_for("three generations",
             lambda: get_json("/api/run")[1]["last_generation"] >= 2)
    kids = srv.children()
    eq("children", sorted(kids), ["oyk-biosphere", "oyk-eval", "oyk-evolve"])

    # ---- REST: /api/stats ----
    mark('REST: /api/stats')
    status, h, body = http("GET", "/api/stats")
    eq("stats status", status, 200)
    eq("stats content-type", h.get("content-type"), "application/json")
    eq("stats cache-control", h.get("cache-control"), "no-store")
    eq("stats cors", h.get("access-control-allow-origin"), "*")
    st = json.loads(body)
    eq("stats members", list(st), ["morphologies_catalogued",
       "generations_observed", "trajectories_recorded", "lineages_diverged",
       "residents_count", "biosphere_uptime", "biosphere_active"])
    # the record moves on between two reads: compare with a paused run below
    ok("stats types", all(isinstance(st[k], int) for k in list(st)[:5]) and
       isinstance(st["biosphere_uptime"], float) and st["biosphere_active"] is True, st)
    eq("trajectories", st["trajectories_recorded"], st["generations_observed"] * 20 * 750)
    eq("residents", st["residents_count"], 10)

    # ---- the World over a Node client ----
    mark('the World over a Node client')
    node = subprocess.run(["node", os.path.join(ROOT, "tests/serve/world-client.mjs"),
                           "--port", str(PORT), "--seconds", "3", "--residents", "10"],
                          capture_output=True, text=True, timeout=60)
    eq("node World client", node.returncode, 0)
    try:
        summary = json.loads(node.stdout.splitlines()[-1])
    except (IndexError, ValueError):
        summary = {}
    ok("node World client summary", summary.get("frames", 0) > 100, node.stdout + node.stderr)

    # ---- the reference's §9 subscriber, unchanged ----
    mark("the reference's §9 subscriber, unchanged")
    example = os.path.join(ROOT, "examples/subscriber.py")
    if PORT != 8765:
        with open(example) as f:
            code = f.read().replace("localhost:8765", f"localhost:{PORT}")
        example = os.path.join(TMP, "subscriber.py")
        with open(example, "w") as f:
            f.write(code)
    try:
        out = subprocess.run(["/usr/bin/python3", example], capture_output=True,
                             text=True, timeout=12).stdout
    except subprocess.TimeoutExpired as e:
        out = (e.stdout or b"").decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
    lines = out.splitlines()
    ok("subscriber sees frames", any(l.startswith("t=") and "bodies=" in l for l in lines), out[:300])
    ok("subscriber sees generation_complete", any(l.startswith("gen ") and "best" in l for l in lines), out[:300])

    # ---- /stream: Lab frames and events, §9 shapes ----
    mark('/stream: Lab frames and events, §9 shapes')
    msgs = asyncio.run(collect("/stream", 8))
    frames = [m for m in msgs if "type" not in m]
    events = [m for m in msgs if "type" in m]
    ok("lab frames", len(frames) > 100, len(frames))
    eq("lab frame members", sorted({tuple(m) for m in frames}),
       [("t", "generation", "creature_id", "fitness_so_far", "bodies")])
    gc = [e for e in events if e["type"] == "generation_complete"]
    ok("generation_complete events", len(gc) >= 1, events[:3])
    ok("generation_complete shape", all({"generation", "best_fitness", "mean_fitness",
       "population_size"} <= set(e) for e in gc), gc[:1])
    # what the Lab shows is a genome of the record, and its last frame's
    # fitness_so_far is its recorded fitness (evaluation is deterministic)
    shown = {}
    for m in frames:
        shown.setdefault(m["creature_id"], []).append(m)
    ok("lab shows recorded genomes", all(q(db, "SELECT count(*) FROM genomes WHERE id = ?", i)[0][0] == 1 for i in shown), list(shown))
    finished = 0
    for cid, fs in shown.items():
        if fs[0]["t"] == 0 and (fs[-1]["t"] >= 1.0 - 1e-9 or len(fs) < 61):
            rec = q(db, "SELECT fitness FROM genomes WHERE id = ?", cid)[0][0]
            if fs[-1]["t"] >= 1.0 - 1e-9:
                finished += 1
                eq(f"lab final fitness of {cid[:8]}", fs[-1]["fitness_so_far"], rec)
    ok("a whole evaluation seen", finished >= 1, {c: (f[0]["t"], f[-1]["t"]) for c, f in shown.items()})
    latest = [e.get("best_new_id") for e in gc]
    ok("lab shows new genomes of the latest generations", any(c in latest for c in shown) or
       any(e["type"] == "new_best" and e["creature_id"] in shown for e in events), (list(shown), latest))

    # ---- REST: the rest of the contract ----
    mark('REST: the rest of the contract')
    run = q(db, "SELECT max(id) FROM runs")[0][0]
    best = "SELECT fitness FROM genomes WHERE run_id = ? ORDER BY fitness DESC LIMIT 1"
    # evolution goes on writing: the run's best as the answer was made
    # lies between the best before the request and the best after it
    top_before = q(db, best, run)[0][0]
    status, lin = get_json("/api/lineage")
    top_after = q(db, best, run)[0][0]
    eq("lineage status", status, 200)
    eq("lineage run", lin["run_id"], run)
    ok("lineage count", 1 <= len(lin["genomes"]) <= 10, len(lin["genomes"]))
    fits = [g["fitness"] for g in lin["genomes"]]
    eq("lineage sorted", fits, sorted(fits, reverse=True))
    for g in lin["genomes"]:
        eq("lineage members", list(g), ["id", "id_short", "generation", "fitness",
           "n_segments", "n_joints", "lineage", "parent_id"])
        row = q(db, "SELECT g.generation, g.fitness, g.n_segments, g.n_joints, l.label, g.parent_id "
                "FROM genomes g JOIN lineage l ON l.genome_id = g.id WHERE g.id = ?", g["id"])[0]
        eq("lineage row", (g["generation"], g["fitness"], g["n_segments"], g["n_joints"],
                           g["lineage"], g["parent_id"]), row)
        eq("id_short", g["id_short"], g["id"][:8])
    ok("lineage top is the run's best", top_before <= fits[0] <= top_after,
       (top_before, fits[0], top_after))
    gid = lin["genomes"][0]["id"]
    status, h, body = http("GET", f"/api/genome/{gid}")
    eq("genome status", status, 200)
    eq("genome body is genome_json", body.decode(), q(db, "SELECT genome_json FROM genomes WHERE id = ?", gid)[0][0])
    eq("genome headers", (h.get("content-type"), h.get("cache-control"), h.get("access-control-allow-origin")),
       ("application/json", "no-store", "*"))
    eq("genome empty id", http("GET", "/api/genome/")[0], 400)
    eq("genome no id", http("GET", "/api/genome")[0], 400)
    eq("genome unknown", http("GET", "/api/genome/" + "0" * 32)[0], 404)
    status, h, body = http("GET", "/api/genome/nope")
    eq("genome unknown is JSON", (status, h.get("content-type"), "error" in json.loads(body)),
       (404, "application/json", True))
    status, gens = get_json(f"/api/generations?run={run}")
    eq("generations status", status, 200)
    rows = q(db, "SELECT generation, best_fitness, mean_fitness FROM generations WHERE run_id = ? ORDER BY generation", run)
    eq("generations rows", [(g["generation"], g["best_fitness"], g["mean_fitness"]) for g in gens["generations"]][:len(rows)],
       rows[:len(gens["generations"])])
    status, gens = get_json(f"/api/generations?run={run}&from=1&limit=1")
    eq("generations window", [g["generation"] for g in gens["generations"]], [1])
    eq("generations bad limit", http("GET", "/api/generations?limit=0")[0], 400)
    eq("generations bad run", http("GET", "/api/generations?run=x")[0], 400)
    eq("generations unknown run", http("GET", "/api/generations?run=999")[0], 404)
    # ---- the dataset: pages over the record while evolution writes it ----
    mark('the dataset: pages over the record while evolution writes it')
    start = q(db, "SELECT max(rowid), count(*) FROM genomes")[0]
    rows, pages = walk_genomes(limit=5, pause=0.4, slow=12)
    end = q(db, "SELECT max(rowid), count(*) FROM genomes")[0]
    ids = [g["id"] for g in rows]
    eq("dataset: each genome once", len(ids), len(set(ids)))
    rowid = dict(q(db, "SELECT id, rowid FROM genomes"))
    order = [rowid.get(i) for i in ids]
    ok("dataset: in rowid order", None not in order and order == sorted(order), order[:5])
    before = {i for (i,) in q(db, "SELECT id FROM genomes WHERE rowid <= ?", start[0])}
    ok("dataset: every genome there at the start met", before <= set(ids), len(before - set(ids)))
    ok("dataset: evolution wrote meanwhile", end[1] > start[1], (start, end))
    met_new = [i for i in ids if rowid[i] > start[0]]
    ok("dataset: genomes written meanwhile met too", len(met_new) > 0, (len(met_new), start, end))
    ok("dataset: pages of 5, then 500", pages >= 12 and len(rows) <= 12 * 5 + (pages - 12) * 500, (pages, len(ids)))
    eq("dataset row members", list(rows[0]), ["id", "run_id", "parent_id", "generation", "fitness",
       "n_segments", "n_joints", "lineage", "created_at"])
    sample = rows[len(rows) // 2]
    eq("dataset row is the record's", (sample["run_id"], sample["parent_id"], sample["generation"], sample["fitness"],
       sample["n_segments"], sample["n_joints"], sample["lineage"], sample["created_at"]),
       q(db, "SELECT g.run_id, g.parent_id, g.generation, g.fitness, g.n_segments, g.n_joints, l.label, g.created_at "
          "FROM genomes g JOIN lineage l ON l.genome_id = g.id WHERE g.id = ?", sample["id"])[0])
    status, h, body = http("GET", "/api/dataset/genomes?limit=3")
    eq("dataset headers", (status, h.get("content-type"), h.get("cache-control"), h.get("access-control-allow-origin")),
       (200, "application/json", "no-store", "*"))
    page = json.loads(body)
    eq("dataset page", (len(page["genomes"]), page["limit"], isinstance(page["next_cursor"], str)), (3, 3, True))
    # filters, escaped as a browser escapes them
    lab = sample["lineage"]
    fit = sorted(g["fitness"] for g in rows)[len(rows) // 2]
    got, _ = walk_genomes(f"run={run}&generation=1%3A3&fitness={fit}%3A", limit=7)
    want = [i for (i,) in q(db, "SELECT id FROM genomes WHERE run_id = ? AND generation BETWEEN 1 AND 3 AND "
                           "fitness >= ? AND rowid <= ? ORDER BY rowid", run, fit, end[0])]
    eq("dataset filters", [g["id"] for g in got][:len(want)], want)
    got, _ = walk_genomes(f"lineage={urllib.parse.quote(lab)}&generation=0:", limit=500)
    want = [i for (i,) in q(db, "SELECT g.id FROM genomes g JOIN lineage l ON l.genome_id = g.id WHERE l.label = ? "
                           "AND g.rowid <= ? ORDER BY g.rowid", lab, end[0])]
    eq("dataset lineage filter", [g["id"] for g in got][:len(want)], want)
    ok("dataset lineage labels", all(g["lineage"] == lab for g in got), lab)
    for bad, says in (("limit=0", "limit"), ("limit=501", "limit"), ("cursor=x", "cursor"),
                      ("cursor=0", "cursor"), ("generation=5:3", "MIN is above MAX"),
                      ("fitness=a:b", "fitness"), ("run=0", "run"), ("lineage=", "lineage"),
                      ("sort=fitness", "'sort' is not a parameter"), ("limit=5&limit=6", "twice"),
                      ("lineage=%FF", "cannot be read")):
        status, h, body = http("GET", f"/api/dataset/genomes?{bad}")
        err = json.loads(body).get("error", "") if h.get("content-type") == "application/json" else ""
        ok(f"dataset 400 {bad}", status == 400 and says in err, (status, body[:200]))

    status, bio = get_json("/api/biosphere")
    eq("biosphere", (status, bio["active"], bio["residents_count"], len(bio["residents"])), (200, True, 10, 10))
    eq("biosphere resident members", sorted({tuple(r) for r in bio["residents"]}),
       [("creature_id", "lineage", "fitness_origin", "age_seconds", "slot")])
    ok("biosphere stats", bio["stats"] is not None and bio["stats"]["type"] == "biosphere_stats", bio["stats"])
    eq("unknown endpoint", http("GET", "/api/nope")[0], 404)
    eq("wrong method", http("POST", "/api/stats", body=b"")[0], 405)
    eq("wrong method allow", http("DELETE", "/api/lineage")[1].get("allow"), "GET, HEAD, OPTIONS")
    eq("head", http("HEAD", "/api/stats")[0], 200)
    status, h, _ = http("OPTIONS", "/api/run/pause")
    eq("preflight", (status, h.get("access-control-allow-methods")), (204, "POST, OPTIONS"))
    # a preflight, then requests on the same connection while the streams'
    # wakes go by: each answer whole, nothing stray between them
    conn = HTTPConnection("127.0.0.1", PORT, timeout=10)
    conn.request("OPTIONS", "/api/run/pause")
    r = conn.getresponse()
    r.read()
    eq("keep-alive preflight", r.status, 204)
    answers = []
    for _ in range(3):
        time.sleep(0.3)  # the World's frames wake every connection meanwhile
        conn.request("GET", "/api/stats")
        r = conn.getresponse()
        body = r.read()
        try:
            answers.append((r.status, "generations_observed" in json.loads(body)))
        except ValueError:
            answers.append((r.status, body[:80]))
    conn.close()
    eq("after a preflight, the same connection answers", answers, [(200, True)] * 3)

    # ---- static ----
    mark('static')
    for path, mime in (("/", "text/html; charset=utf-8"), ("/lab", "text/html; charset=utf-8"),
                       ("/world", "text/html; charset=utf-8"), ("/docs", "text/html; charset=utf-8"),
                       ("/dataset", "text/html; charset=utf-8"), ("/m.mjs", "text/javascript; charset=utf-8"),
                       ("/j.json", "application/json"), ("/s.svg", "image/svg+xml"),
                       ("/f.woff2", "font/woff2"), ("/c.css", "text/css; charset=utf-8"),
                       ("/sub/x.js", "text/javascript; charset=utf-8")):
        status, h, body = http("GET", path)
        eq(f"static {path}", (status, h.get("content-type")), (200, mime))
    eq("static body", http("GET", "/lab")[2], b"lab")
    for path in ("/sub", "/sub/", "/.hidden", "/out.txt", "/missing.html", "/index"):
        eq(f"static refused {path}", http("GET", path)[0], 404)
    # libwebsockets merges repeated slashes: "//m.mjs" is "/m.mjs"
    r = raw(b"GET //m.mjs HTTP/1.1\r\nHost: x\r\n\r\n")
    ok("static //m.mjs is /m.mjs", r.startswith("HTTP/1.1 200") and r.endswith("export const a = 1;"), r[:60])
    eq("static wrong method", http("POST", "/", body=b"")[0], 405)
    for req in (b"GET /../../../../etc/passwd HTTP/1.1\r\nHost: x\r\n\r\n",
                b"GET /%2e%2e/%2e%2e/%2e%2e/etc/passwd HTTP/1.1\r\nHost: x\r\n\r\n",
                b"GET /..%2f..%2f..%2fetc/passwd HTTP/1.1\r\nHost: x\r\n\r\n",
                b"GET /sub/../../outside.txt HTTP/1.1\r\nHost: x\r\n\r\n",
                b"GET /%2e%2e%2foutside.txt HTTP/1.1\r\nHost: x\r\n\r\n",
                b"GET //etc/passwd HTTP/1.1\r\nHost: x\r\n\r\n",
                b"GET /sub/%2e%2e/%2e%2e/outside.txt HTTP/1.1\r\nHost: x\r\n\r\n"):
        r = raw(req)
        ok(f"traversal {req.split()[1].decode()}", "root:" not in r and "outside" not in r.split("\r\n\r\n", 1)[-1]
           and not r.startswith("HTTP/1.1 200"), r[:120])

    # ---- malformed requests: the server lives on ----
    mark('malformed requests: the server lives on')
    bad = [b"garbage\r\n\r\n", b"GET\r\n\r\n", b"GET / HTTP/9.9\r\n\r\n",
           b"BREW /api/stats HTTP/1.1\r\nHost: x\r\n\r\n",
           b"GET /api/stats HTTP/1.1\r\nHost: x\r\n" + b"X-Big: " + b"a" * 20000 + b"\r\n\r\n",
           b"GET /" + b"a" * 10000 + b" HTTP/1.1\r\nHost: x\r\n\r\n",
           b"POST /api/run/pause HTTP/1.1\r\nHost: x\r\nContent-Length: 100000000\r\n\r\nxx",
           b"POST /api/run/pause HTTP/1.1\r\nHost: x\r\nContent-Length: -5\r\n\r\n",
           b"GET /api/stats HTTP/1.1\r\nHost: x\r\nContent-Length: zz\r\n\r\n",
           b"\x00\x01\x02\xff" * 50, b"GET /stream HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\r\n",
           b"GET /nowhere HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n",
           b"GET /api/stats HTTP/1.1\r\n"]
    # each kind read once (one that gets no answer costs the read's
    # timeout), then the rest sent without waiting
    for i in range(300):
        raw(bad[i % len(bad)], read=i < len(bad))
    status, st2 = get_json("/api/stats")
    eq("alive after malformed requests", (status, list(st2)[:1]), (200, ["morphologies_catalogued"]))
    # an unknown stream is refused; an oversized WebSocket message closes only its sender
    async def ws_checks():
        res = {}
        try:
            async with websockets.connect(f"ws://127.0.0.1:{PORT}/nowhere"):
                res["unknown"] = "accepted"
        except Exception as e:  # noqa: BLE001 - any refusal will do
            res["unknown"] = type(e).__name__
        # plain, and deflated (100 kB of one letter: a few hundred bytes
        # on the wire); the frames go on coming while it stays open
        for name, kw in (("big", {"compression": None}), ("big deflated", {})):
            async with websockets.connect(f"ws://127.0.0.1:{PORT}/biosphere/stream", max_size=None,
                                          **kw) as ws:
                await ws.send("x" * 100000)
                end = time.time() + 10
                res[name] = "open"
                try:
                    while time.time() < end:
                        await asyncio.wait_for(ws.recv(), 5)
                except websockets.ConnectionClosed as e:
                    res[name] = e.code
                except asyncio.TimeoutError:
                    pass
        async with websockets.connect(f"ws://127.0.0.1:{PORT}/biosphere/stream", max_size=None) as ws:
            res["after"] = "residents" in json.loads(await asyncio.wait_for(ws.recv(), 5)) or True
        return res
    res = asyncio.run(ws_checks())
    ok("unknown stream refused", res["unknown"] != "accepted", res)
    eq("oversized message closes its sender", res["big"], 1009)
    eq("oversized deflated message closes its sender", res["big deflated"], 1009)
    eq("others still served", res["after"], True)

    # ---- pause and resume ----
    mark('pause and resume')
    eq("pause without token", http("POST", "/api/run/pause", body=b"")[0], 401)
    status, h, _ = http("POST", "/api/run/pause", {"Authorization": "Bearer wrong-token-xx"}, b"")
    eq("pause wrong token", (status, h.get("www-authenticate")), (401, "Bearer"))
    eq("pause not bearer", http("POST", "/api/run/pause", {"Authorization": "Basic " + token}, b"")[0], 401)
    status, _, body = http("POST", "/api/run/pause", {"Authorization": "Bearer " + token}, b"")
    eq("pause", (status, json.loads(body)), (200, {"paused": True}))
    ok("paused file", os.path.exists(db + ".paused"))
    wait_for("evolution to stop", lambda: get_json("/api/run")[1]["evolve_running"] is False, 30)
    ok("no oyk-evolve while paused", "oyk-evolve" not in srv.children(), srv.children())
    n1 = q(db, "SELECT count(*) FROM generations")[0][0]
    time.sleep(3)
    eq("no generations while paused", q(db, "SELECT count(*) FROM generations")[0][0], n1)
    eq("run shows paused", get_json("/api/run")[1]["paused"], True)
    # stats against the record, now that it holds still
    st = get_json("/api/stats")[1]
    eq("morphologies", st["morphologies_catalogued"], q(db, "SELECT count(*) FROM genomes")[0][0])
    eq("generations", st["generations_observed"], q(db, "SELECT count(*) FROM generations")[0][0])
    eq("lineages", st["lineages_diverged"], q(db, "SELECT count(*) FROM genomes WHERE parent_id IS NULL")[0][0])
    # exports of the record, now that it holds still
    n_genomes = q(db, "SELECT count(*) FROM genomes")[0][0]
    status, h, body = http("GET", "/api/dataset/exports?table=genomes&format=jsonl")
    eq("export status", status, 200)
    eq("export headers", (h.get("content-type"), h.get("content-disposition"), h.get("cache-control"),
                          h.get("access-control-allow-origin"), h.get("transfer-encoding"), h.get("content-length")),
       ("application/jsonl", 'attachment; filename="oyk-genomes.jsonl"', "no-store", "*", "chunked", None))
    lines = body.decode().splitlines()
    eq("export: one line per genome", len(lines), n_genomes)
    eq("export: the genomes in rowid order", [json.loads(l)["id"] for l in lines],
       [i for (i,) in q(db, "SELECT id FROM genomes ORDER BY rowid")])
    eq("export: genome_json", json.loads(lines[0])["genome"],
       json.loads(q(db, "SELECT genome_json FROM genomes ORDER BY rowid LIMIT 1")[0][0]))
    rows_all, _ = walk_genomes(limit=500)
    eq("export and pages agree", [json.loads(l)["id"] for l in lines], [g["id"] for g in rows_all])
    status, h, body = http("GET", f"/api/dataset/exports?table=genomes&format=csv&run={run}&generation=1%3A")
    eq("export csv", (status, h.get("content-type"), h.get("content-disposition")),
       (200, "text/csv; charset=utf-8", 'attachment; filename="oyk-genomes.csv"'))
    eq("export csv rows", len(body.decode().splitlines()) - 1,
       q(db, "SELECT count(*) FROM genomes WHERE run_id = ? AND generation >= 1", run)[0][0])
    status, h, body = http("GET", "/api/dataset/exports?table=generations&format=parquet")
    eq("export parquet", (status, h.get("content-type"), h.get("content-disposition"), body[:4], body[-4:]),
       (200, "application/vnd.apache.parquet", 'attachment; filename="oyk-generations.parquet"', b"PAR1", b"PAR1"))
    status, h, body = http("GET", "/api/dataset/exports?table=sustain&format=csv")
    eq("export sustain", (status, h.get("content-disposition"), body.decode().split("\r\n")[0]),
       (200, 'attachment; filename="oyk-sustain.csv"', "genome_id,run_id,generation,lineage,fitness,"
        "duration,seconds,density,sustained_distance,computed_at"))
    for table, fmt in (("populations", "csv"), ("lineage", "jsonl"), ("runs", "jsonl")):
        status, h, body = http("GET", f"/api/dataset/exports?table={table}&format={fmt}")
        eq(f"export {table}", (status, h.get("content-disposition")),
           (200, f'attachment; filename="oyk-{table}.{fmt}"'))
    eq("export runs rows", len(body.decode().splitlines()), q(db, "SELECT count(*) FROM runs")[0][0])
    eq("export head", http("HEAD", "/api/dataset/exports?table=runs&format=csv")[:2][0], 200)
    for bad in ("table=nope&format=csv", "table=genomes&format=xml", "table=genomes", "format=csv",
                "table=runs&format=csv&fitness=1:2", "table=generations&format=csv&lineage=x",
                "table=genomes&format=csv&generation=3:1", "table=genomes&format=csv&limit=5"):
        status, h, body = http("GET", f"/api/dataset/exports?{bad}")
        ok(f"export 400 {bad}", status == 400 and h.get("content-type") == "application/json"
           and "content-disposition" not in h and "error" in json.loads(body), (status, h, body[:200]))
    eq("export wrong method", http("POST", "/api/dataset/exports?table=runs&format=csv", body=b"")[0], 405)
    # the family tree, over HTTP, against the record (lib/record/tree.c's own
    # tests are tests/unit/test_tree.c)
    # (a page holds 10000 nodes: a run evolved for longer on a fast
    # machine has more, so the pages are followed to the last)
    status, tree = get_json(f"/api/lineage/tree?run={run}")
    eq("tree status", status, 200)
    page, pages = tree, 1
    while page.get("next") and pages < 20:
        s2, page = get_json(f"/api/lineage/tree?run={run}&after={urllib.parse.quote(page['next'])}")
        eq(f"tree page {pages + 1} status", s2, 200)
        tree["nodes"] += page["nodes"]
        pages += 1
    eq("tree nodes = the run's genomes", sorted(n["id"] for n in tree["nodes"]),
       sorted(i for (i,) in q(db, "SELECT id FROM genomes WHERE run_id = ?", run)))
    ids = {n["id"] for n in tree["nodes"]}
    ok("tree parents are nodes", all(n["parent"] is None or n["parent"] in ids for n in tree["nodes"]))
    deepest = max(tree["nodes"], key=lambda n: n["generation"])
    status, anc = get_json(f"/api/genome/{deepest['id']}/ancestry")
    eq("ancestry status", status, 200)
    eq("ancestry ends at a founder", (anc["ancestry"][-1]["parent"], len(anc["ancestry"]), anc["complete"]),
       (None, deepest["generation"] + 1, True))
    eq("ancestry unknown", get_json("/api/genome/0123456789abcdef0123456789abcdef/ancestry")[0], 404)
    eq("tree bad", get_json("/api/lineage/tree?limit=0")[0], 400)
    status, h, body = http("GET", f"/api/dataset/exports?table=lineage&format=newick&run={run}")
    eq("export newick", (status, h.get("content-type"), h.get("content-disposition")),
       (200, "text/plain; charset=utf-8", 'attachment; filename="oyk-lineage.newick"'))
    eq("export newick = oyk-export's", body.decode(),
       tool("oyk-export", "--db", db, "--table", "lineage", "--format", "newick", "--run", str(run)).stdout)
    eq("export newick filter", http("GET", "/api/dataset/exports?table=lineage&format=newick&fitness=1:")[0], 400)
    # a client that goes away mid-way does not hold the server up
    s1 = socket.create_connection(("127.0.0.1", PORT), timeout=5)
    s1.sendall(b"GET /api/dataset/exports?table=genomes&format=jsonl HTTP/1.1\r\nHost: x\r\n\r\n")
    ok("export starts", s1.recv(4096).startswith(b"HTTP/1.1 200"))
    s1.close()
    eq("alive after a dropped download", get_json("/api/stats")[0], 200)

    # the paused state survives a restart
    eq("stop while paused", srv.stop(), 0)
    srv = Server(db, "--admin-token-file", tokfile, "--idle-timeout", "3")
    time.sleep(2)
    eq("still paused after a restart", (get_json("/api/run")[1]["paused"], "oyk-evolve" in srv.children()), (True, False))
    eq("still no generations", q(db, "SELECT count(*) FROM generations")[0][0], n1)
    # with nothing new coming, the Lab shows the record's best
    best = q(db, "SELECT id FROM genomes WHERE run_id = (SELECT max(id) FROM runs) ORDER BY fitness DESC LIMIT 1")[0][0]
    frames = [m for m in asyncio.run(collect("/stream", 4)) if "type" not in m]
    ok("paused: the Lab shows the record's best", len(frames) > 60 and
       {m["creature_id"] for m in frames} == {best}, (len(frames), {m["creature_id"] for m in frames}, best))

    # ---- a client that stops reading is closed (--idle-timeout 3) ----
    mark('a client that stops reading is closed (--idle-timeout 3)')
    # once the sockets' buffers are full, it takes nothing for 3 s: the
    # server lets go of it (the connection leaves its hands)
    def stalled():
        c = socket.create_connection(("127.0.0.1", PORT), timeout=5)
        me = c.getsockname()[1]
        c.sendall(b"GET /biosphere/stream HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\n"
                  b"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                  b"Sec-WebSocket-Version: 13\r\n\r\n")

        def held():
            out = subprocess.run(["ss", "-Htnp", "src", f"127.0.0.1:{PORT}", "dst", f"127.0.0.1:{me}"],
                                 capture_output=True, text=True).stdout
            return "oyk-serve" in out
        try:
            seen = [held()]
            start = time.time()
            while held() and time.time() - start < 40:
                time.sleep(0.5)
            return seen[0], held(), time.time() - start
        finally:
            c.close()

    async def reader():  # takes what comes, all along
        n = 0
        async with websockets.connect(f"ws://127.0.0.1:{PORT}/biosphere/stream", max_size=None) as ws:
            end = time.time() + 12
            while time.time() < end:
                await asyncio.wait_for(ws.recv(), 5)
                n += 1
        return n

    async def both():
        loop = asyncio.get_running_loop()
        st = loop.run_in_executor(None, stalled)
        n = await reader()
        return await st, n
    (first, last, secs), n = asyncio.run(both())
    ok("a stalled client is closed", first and not last, (first, last, secs))
    ok("a reading client stays, fed", n > 600, n)
    status, _, body = http("POST", "/api/run/resume", {"Authorization": "Bearer " + token},
                           b'{"ignored": true}')
    eq("resume", (status, json.loads(body)), (200, {"paused": False}))
    ok("paused file gone", not os.path.exists(db + ".paused"))
    wait_for("evolution to go on", lambda: q(db, "SELECT count(*) FROM generations")[0][0] > n1 + 1, 60)
    eq("one run, resumed", q(db, "SELECT count(*) FROM runs")[0][0], 1)

    # ---- a killed child is restarted ----
    mark('a killed child is restarted')
    kids = srv.children()
    with open(f"/proc/{kids['oyk-biosphere']}/cmdline", "rb") as f:
        ok("the World keeps its own stalled rule", b"--stall-window" not in f.read())
    os.kill(kids["oyk-biosphere"], signal.SIGKILL)
    wait_for("the World to come back", lambda: srv.children().get("oyk-biosphere", kids["oyk-biosphere"]) != kids["oyk-biosphere"]
             and get_json("/api/stats")[1]["biosphere_active"], 20)
    ok("the World's uptime began again", get_json("/api/stats")[1]["biosphere_uptime"] < 15)
    os.kill(srv.children()["oyk-evolve"], signal.SIGKILL)
    wait_for("evolution to come back", lambda: "oyk-evolve" in srv.children(), 20)
    n2 = q(db, "SELECT count(*) FROM generations")[0][0]
    wait_for("generations after the kill", lambda: q(db, "SELECT count(*) FROM generations")[0][0] > n2, 60)

    # ---- no admin token configured: 403 ----
    mark('no admin token configured: 403')
    eq("stop", srv.stop(), 0)
    ok("children gone", subprocess.run(["pgrep", "-f", db], capture_output=True).returncode == 1)
    eq("db consistent", q(db, "PRAGMA integrity_check")[0][0], "ok")
    srv = Server(db, "--stall-window", "0")
    wait_for("the World", lambda: "oyk-biosphere" in srv.children(), 20)
    with open(f"/proc/{srv.children()['oyk-biosphere']}/cmdline", "rb") as f:
        argv = f.read().split(b"\0")
    i = argv.index(b"--stall-window") if b"--stall-window" in argv else -1
    eq("--stall-window 0 reaches the World", argv[i:i + 2], [b"--stall-window", b"0"])
    eq("usage --stall-window -1", tool("oyk-serve", "--stall-window", "-1").returncode, 2)
    eq("pause with no token configured", http("POST", "/api/run/pause", {"Authorization": "Bearer " + token}, b"")[0], 403)
    eq("resume with no token configured", http("POST", "/api/run/resume", body=b"")[0], 403)
    eq("stop again", srv.stop(), 0)

    trajectories()

    # ---- evolution through --eval-cmd, with its timeout ----
    mark('evolution through --eval-cmd, with its timeout')
    cdb = os.path.join(TMP, "cmd.db")
    seen = os.path.join(TMP, "eval-cmd-input")
    ecmd = f"tee -a {seen} | {os.path.join(BIN, 'oyk-eval')} -j 1"
    srv = Server(cdb, "--eval-cmd", ecmd,
                 "--eval-timeout", "45")
    wait_for("generations through the eval-cmd",
             lambda: q(cdb, "SELECT count(*) FROM generations")[0][0] >= 2, 60)
    with open(f"/proc/{srv.children()['oyk-evolve']}/cmdline", "rb") as f:
        argv = f.read().split(b"\0")
    i = argv.index(b"--eval-cmd")
    eq("oyk-evolve gets the eval-cmd", argv[i:i + 4],
       [b"--eval-cmd", ecmd.encode(), b"--eval-timeout", b"45"])
    # (tee is still writing the next generation's genomes: a last line
    # without its newline is not whole yet)
    with open(seen) as f:
        sent = [json.loads(line)["id"] for line in f.read().split("\n")[:-1]]
    ok("the eval-cmd evaluated the record's genomes",
       len(sent) >= 20 and set(sent[:20]) == {r[0] for r in q(cdb, "SELECT genome_id FROM populations WHERE generation = 0")}, len(sent))
    eq("stop the eval-cmd site", srv.stop(), 0)

    # ---- a fresh db: made by evolution, the World all fresh meanwhile ----
    mark('a fresh db: made by evolution, the World all fresh meanwhile')
    fresh = os.path.join(TMP, "fresh", "new.db")
    os.makedirs(os.path.dirname(fresh))
    srv = Server(fresh)
    ok("empty record answers", get_json("/api/lineage")[0] == 200)
    wait_for("the new record", lambda: get_json("/api/stats")[1]["generations_observed"] >= 1, 60)
    eq("stop fresh", srv.stop(), 0)

    # ---- the REST share and the reader threads, as flags ----
    mark('the REST share and the reader threads, as flags')
    for args, says in ((["--readers", "65"], "--readers"), (["--readers", "-1"], "--readers"),
                       (["--readers", "two"], "--readers"),
                       (["--rest-rate", "0.05"], "--rest-rate: 0.05 is under 0.1"),
                       (["--rest-rate", "-1"], "--rest-rate"), (["--rest-rate", "x"], "--rest-rate"),
                       (["--rest-burst", "0"], "--rest-burst"),
                       (["--rest-burst", "1000001"], "--rest-burst")):
        r = tool("oyk-serve", *args)
        eq(f"usage {args}", r.returncode, 2)
        ok(f"usage {args} names it", says in r.stderr, r.stderr)
    srv = Server(fresh, "--readers", "0", "--rest-rate", "0", "--rest-burst", "3")
    for _ in range(20):  # no share with --rest-rate 0: none refused
        http("GET", "/api/stats")
    js = get_json("/api/server")[1]
    eq("--readers 0: on the service thread", js["readers"]["threads"], 0)
    eq("--readers 0: nothing answered by a reader", js["readers"]["answered"], 0)
    eq("--rest-rate 0: no share", (js["rest"]["rate"], js["rest"]["refused"]), (0, 0))
    eq("stop --readers 0", srv.stop(), 0)
    srv = Server(fresh, "--readers", "3", "--rest-rate", "1", "--rest-burst", "3")
    time.sleep(3.5)  # the start-up's polls are paid back: a full burst
    codes = [http("GET", "/api/lineage")[0] for _ in range(6)]
    js = get_json("/api/server")[1]
    eq("--readers 3", js["readers"]["threads"], 3)
    eq("--rest-burst 3 at --rest-rate 1: three at once, then 429", codes, [200] * 3 + [429] * 3)
    eq("the share as set", (js["rest"]["rate"], js["rest"]["burst"]), (1, 3))
    eq("stop --readers 3", srv.stop(), 0)

    print(f"serve CLI: {lib.passed} passed, {lib.failed} failed")
    return 0 if lib.failed == 0 else 1


def f32(x):
    """x rounded to the nearest float32 (a subnormal one, below 2**-126,
    within 2**-150 of x rather than a relative 2**-24)."""
    return struct.unpack("f", struct.pack("f", x))[0]


def digits(x):
    """The significant digits of x's shortest form (a float32 needs 9 at
    most; a double printed in full, 17)."""
    m = repr(x).lstrip("-").split("e")[0].replace(".", "").lstrip("0")
    return len(m.rstrip("0")) or 1


def trajectories():
    """/api/dataset/trajectories on a record of a recorded run (and one
    that was not), held still (paused): every recorded genome's JSON
    against oyk-export's JSON Lines of it, its Parquet against
    oyk-export's byte for byte, and every error."""
    rec = os.path.join(TMP, "rec", "rec.db")
    os.makedirs(os.path.dirname(rec))
    r = tool("oyk-evolve", "--db", rec, "--seed", "3", "--generations", "2", "--duration", "2",
             "--record-trajectories", "--quiet")
    eq("recorded run", (r.returncode, r.stderr), (0, ""))
    r = tool("oyk-evolve", "--db", rec, "--seed", "4", "--generations", "1", "--duration", "1", "--quiet")
    eq("a run not recorded", (r.returncode, r.stderr), (0, ""))
    recorded = [i for (i,) in q(rec, "SELECT genome_id FROM trajectories ORDER BY rowid")]
    unrecorded = [i for (i,) in q(rec, "SELECT id FROM genomes WHERE id NOT IN (SELECT genome_id FROM trajectories)")]
    eq("recorded genomes", len(recorded), 20 + 15)
    eq("unrecorded genomes", len(unrecorded), 20)
    # two damaged: a blob cut short, a hash that is not its content's
    cut, wrong = recorded[-1], recorded[-2]
    c = sqlite3.connect(rec)
    c.execute("UPDATE trajectories SET data = substr(data, 1, 40) WHERE genome_id = ?", (cut,))
    c.execute("UPDATE trajectories SET sha256 = ? WHERE genome_id = ?", ("0" * 64, wrong))
    c.commit()
    c.close()
    open(rec + ".paused", "w").close()
    srv = Server(rec)

    members = ["genome_id", "run_id", "generation", "hz", "n_joints", "n_samples", "fitness", "sha256", "columns"]
    columns = ["t", "fitness_so_far", "joint_angles", "root_velocity", "actions", "root_pose"]
    pose = ["root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz"]
    for gid in recorded[:-2]:
        status, h, body = http("GET", f"/api/dataset/trajectories?genome={gid}")
        eq(f"trajectory {gid[:8]} headers", (status, h.get("content-type"), h.get("cache-control"),
                                             h.get("access-control-allow-origin")),
           (200, "application/json", "no-store", "*"))
        tj = json.loads(body)
        eq(f"trajectory {gid[:8]} members", list(tj), members)
        eq(f"trajectory {gid[:8]} columns", list(tj["columns"]), columns)
        row = q(rec, "SELECT t.run_id, t.generation, t.hz, t.n_joints, t.n_samples, g.fitness, t.sha256 "
                "FROM trajectories t JOIN genomes g ON g.id = t.genome_id WHERE t.genome_id = ?", gid)[0]
        eq(f"trajectory {gid[:8]} is the row's", (tj["genome_id"], tj["run_id"], tj["generation"], tj["hz"],
           tj["n_joints"], tj["n_samples"], tj["fitness"], tj["sha256"]), (gid,) + row)
        out = tool("oyk-export", "--db", rec, "--table", "trajectories", "--genome", gid, "--format", "jsonl")
        rows = [json.loads(l) for l in out.stdout.splitlines()]
        nj, n, col = tj["n_joints"], tj["n_samples"], tj["columns"]
        eq(f"trajectory {gid[:8]} samples", (out.returncode, len(rows)), (0, n))
        want = {"t": [x["t"] for x in rows], "fitness_so_far": [x["fitness_so_far"] for x in rows],
                "joint_angles": [[x[f"obs_{j}"] for x in rows] for j in range(nj)],
                "root_velocity": [[x[f"obs_{5 + k}"] for x in rows] for k in range(3)],
                "actions": [[x[f"act_{j}"] for x in rows] for j in range(nj)],
                "root_pose": [[x[p] for x in rows] for p in pose]}
        eq(f"trajectory {gid[:8]} equals the export", col, want)
        ok(f"trajectory {gid[:8]} no absent joints", all(x[f"obs_{j}"] is None and x[f"act_{j}"] is None
                                                         for x in rows for j in range(nj, 5)))
        eq(f"trajectory {gid[:8]} ends at its fitness", col["fitness_so_far"][-1], tj["fitness"])
        floats = [v for k in columns[2:] for a in col[k] for v in a]
        ok(f"trajectory {gid[:8]} float32 values", len(floats) == (2 * nj + 10) * n and
           all(isinstance(v, float) and abs(f32(v) - v) <= max(abs(v) * 2**-24, 2**-150) and digits(v) <= 9
               for v in floats), [v for v in floats if digits(v) > 9][:3])
        # the Parquet file: oyk-export's, byte for byte
        status, h, body = http("GET", f"/api/dataset/trajectories?genome={gid}&format=parquet")
        eq(f"trajectory {gid[:8]} parquet headers", (status, h.get("content-type"), h.get("content-disposition"),
                                                     h.get("cache-control"), h.get("transfer-encoding")),
           (200, "application/vnd.apache.parquet", f'attachment; filename="trajectory-{gid}.parquet"',
            "no-store", "chunked"))
        cli = subprocess.run([os.path.join(BIN, "oyk-export"), "--db", rec, "--table", "trajectories",
                              "--genome", gid, "--format", "parquet"], capture_output=True)
        ok(f"trajectory {gid[:8]} parquet", body[:4] == b"PAR1" and body[-4:] == b"PAR1" and
           cli.returncode == 0 and body == cli.stdout, (len(body), len(cli.stdout), body[:4]))
    status, h, body = http("GET", f"/api/dataset/trajectories?genome={recorded[0]}&format=json")
    eq("trajectory format=json", (status, json.loads(body)["genome_id"]), (200, recorded[0]))
    status, h, body = http("HEAD", f"/api/dataset/trajectories?genome={recorded[0]}&format=parquet")
    eq("trajectory parquet HEAD", (status, h.get("content-type"), body), (200, "application/vnd.apache.parquet", b""))

    # errors: JSON {"error": ...}, before any byte of a file
    def error(query, status, says):
        code, h, body = http("GET", f"/api/dataset/trajectories{query}")
        try:
            err = json.loads(body)
        except ValueError:
            err = {}
        ok(f"trajectory {status} {query}", code == status and h.get("content-type") == "application/json" and
           "content-disposition" not in h and list(err) == ["error"] and says in err["error"],
           (code, h.get("content-type"), body[:200]))
        return err.get("error", "")
    gid = recorded[0]
    error("", 400, "genome is needed")
    error("?format=parquet", 400, "genome is needed")
    error("?genome=", 400, "genome")
    error("?genome=xyz", 400, "'xyz' is not a genome id")
    error(f"?genome={gid.upper()}", 400, "is not a genome id")
    error(f"?genome={gid}0", 400, "is not a genome id")
    error("?genome=xyz&format=parquet", 400, "is not a genome id")
    error(f"?genome={gid}&format=xml", 400, "format: 'xml'")
    error(f"?genome={gid}&format=csv", 400, "json, parquet")
    error(f"?genome={gid}&genome={gid}", 400, "twice")
    error(f"?genome={gid}&format=json&format=json", 400, "twice")
    error(f"?genome={gid}&limit=5", 400, "'limit' is not a parameter")
    error("?genome=%FF", 400, "cannot be read")
    unknown = error("?genome=" + "0" * 32, 404, "no such genome")
    error("?genome=" + "0" * 32 + "&format=parquet", 404, "no such genome")
    missing = error(f"?genome={unrecorded[0]}", 404, "not recorded")
    error(f"?genome={unrecorded[0]}&format=parquet", 404, "not recorded")
    ok("not recorded is not unknown", unrecorded[0] in missing and missing != unknown, (missing, unknown))
    for bad in (cut, wrong):
        error(f"?genome={bad}", 500, bad)
        error(f"?genome={bad}&format=parquet", 500, bad)
    error(f"?genome={cut}", 500, "trajectory of")
    error(f"?genome={wrong}", 500, "does not match")
    eq("trajectory wrong method", (http("POST", f"/api/dataset/trajectories?genome={gid}", body=b"")[0],
                                   http("DELETE", "/api/dataset/trajectories")[1].get("allow")),
       (405, "GET, HEAD, OPTIONS"))
    status, h, _ = http("OPTIONS", "/api/dataset/trajectories")
    eq("trajectory preflight", (status, h.get("access-control-allow-methods")), (204, "GET, HEAD, OPTIONS"))
    eq("trajectory unknown path", http("GET", f"/api/dataset/trajectories/{gid}")[0], 404)
    eq("alive after the trajectories", get_json("/api/stats")[0], 200)
    eq("stop the recorded record's server", srv.stop(), 0)


def dump_logs():
    """What the servers said, for a run that failed."""
    for name in sorted(os.listdir(TMP)):
        if name.startswith("serve-") and name.endswith(".log"):
            with open(os.path.join(TMP, name), errors="replace") as f:
                lines = f.read().splitlines()
            print(f"--- {name} (last 40 of {len(lines)} lines)")
            for line in lines[-40:]:
                print("   ", line)


if __name__ == "__main__":
    rc = 1
    try:
        rc = main()
    finally:
        if rc:
            dump_logs()
        subprocess.run(["pkill", "-f", TMP], capture_output=True)
        shutil.rmtree(TMP, ignore_errors=True)
    sys.exit(rc)
