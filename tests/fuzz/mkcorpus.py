#!/usr/bin/env python3
"""mkcorpus.py — write the harnesses' seed corpora (tests/fuzz/corpus/NAME/)
from the input formats each harness documents at its top. Run from the
repository root; it rewrites only the seeds it makes (seed-*), never the
regression inputs added beside them (crash-*, regress-*).

    python3 tests/fuzz/mkcorpus.py [NAME...]
"""
import json
import math
import os
import struct
import sys
import zlib

ROOT = "tests/fuzz/corpus"
GENOME = open("tests/fixtures/g4.json", "rb").read().strip()
G = json.loads(GENOME)
GID = G["id"]


def write(name, seeds):
    d = os.path.join(ROOT, name)
    os.makedirs(d, exist_ok=True)
    for f in os.listdir(d):
        if f.startswith("seed-"):
            os.remove(os.path.join(d, f))
    for k, data in seeds.items():
        if isinstance(data, str):
            data = data.encode()
        with open(os.path.join(d, "seed-" + k), "wb") as f:
            f.write(data)


def embed():
    msgs = {
        "release": (3, '{"type":"release"}'),
        "random": (0, '{"type":"embody_request","body":{"source":"random"}}'),
        "top": (0, '{"type":"embody_request","body":{"source":"top"},'
                '"surface":"biosphere","name":"ant \u00e9\u4e2d",'
                '"step_hz":30,"latency_budget_ms":80,"auto_respawn":true,'
                '"lock_body":false}'),
        "lineage": (0, '{"type":"embody_request","body":{"source":"lineage",'
                    '"founder":"0-7886132e"},"surface":"sandbox"}'),
        "genome": (0, '{"type":"embody_request","body":{"source":"genome",'
                   '"id":"%s"},"name":null}' % GID),
        "action": (3, '{"type":"step_action","step":12,"action":[0.5,-2,1e-3]}'),
        "action-nan": (2, '{"type":"step_action","step":7,"action":[NaN,0]}'),
        "action-short": (4, '{"type":"step_action","step":1,"action":[0]}'),
        "unknown": (0, '{"type":"hello \u00e9","x":1}'),
        "dup": (0, '{"type":"release","type":"release"}'),
        "broken": (0, '{"type":"embody_request","body":{"source":"rand'),
    }
    write("embed", {k: bytes([nj]) + m.encode() for k, (nj, m) in msgs.items()})


def genome():
    g3 = json.loads(GENOME)
    g3["body"]["segments"] = g3["body"]["segments"][:3]
    g3["body"]["connections"] = g3["body"]["connections"][:2]
    g3["brain"]["architecture"] = [5, 16, 2]
    g3["brain"]["weights"][0] = [r[:5] for r in g3["brain"]["weights"][0]]
    g3["brain"]["weights"][1] = g3["brain"]["weights"][1][:2]
    g3["brain"]["biases"][1] = g3["brain"]["biases"][1][:2]
    extra = json.loads(GENOME)
    extra["fitness"] = 1.25
    extra["note"] = {"by": "fuzz \u00e9", "tags": [1, 2.5, None, True, "x\n"]}
    child = json.loads(GENOME)
    child["parent_id"] = "0123456789abcdef0123456789abcdef"
    child["generation"] = 2147483646
    bad = json.loads(GENOME)
    bad["body"]["segments"][1]["size"][0] = 0.61
    write("genome", {
        "g4": GENOME,
        "g3": json.dumps(g3, separators=(",", ":")),
        "extra": json.dumps(extra, ensure_ascii=False),
        "child": json.dumps(child),
        "bad-size": json.dumps(bad),
        "truncated": GENOME[:200],
    })


def traj_blob(nj, n, hz=60, ts=0.002, version=1):
    """A blob as lib/core/trajectory.c encodes one."""
    cols = [("<i", 4, 1, lambda i, c: 8 * i),
            ("<d", 8, 1, lambda i, c: 0.125 * i),
            ("<f", 4, nj + 3, lambda i, c: i - 0.5 * c),
            ("<f", 4, nj, lambda i, c: (-1) ** c * 0.25),
            ("<f", 4, 7, lambda i, c: 0.01 * i + c)]
    raw = struct.pack("<IIId", nj, hz, n, ts)
    for fmt, w, k, f in cols:
        vals = [struct.pack(fmt, f(i, c)) for c in range(k) for i in range(n)]
        raw += bytes(v[b] for b in range(w) for v in vals)  # byte planes
    return b"OYKT" + bytes([version, 1, 0, 0]) + struct.pack("<I", len(raw)) \
        + zlib.compress(raw, 6)


def traj():
    good = traj_blob(3, 4)
    write("traj", {
        "j3-n4": good,
        "j0-n0": traj_blob(0, 0),
        "j5-n6": traj_blob(5, 6, hz=500),
        "j2-n1": traj_blob(2, 1, hz=30, ts=0.004),
        "version2": traj_blob(2, 1, version=2),
        "truncated": good[:-5],
        "bad-length": good[:8] + struct.pack("<I", 19) + good[12:],
    })


def filter():
    def pair(k, v):
        return bytes([k]) + v.encode() + b"\0"
    write("filter", {
        "run": pair(0, "3"),
        "generation": pair(1, "2:10") + pair(1, ":5") + pair(1, "-3:"),
        "fitness": pair(2, "0.5:1e3") + pair(2, ":-2.5") + pair(2, "1:0"),
        "lineage": pair(3, "0-7886132e") + pair(3, ""),
        "genome": pair(4, GID) + pair(4, GID.upper()),
        "joints": pair(5, "2") + pair(5, "6"),
        "unknown": bytes([9]) + b"colour\0red\0",
        "mixed": pair(0, "007") + pair(1, "5:5") + pair(2, "inf:") +
                 pair(5, "3"),
    })


def static():
    uris = ["/", "/lab", "/watch/" + GID, "/watch/xyz", "/app.js",
            "/sub/style.css", "/sub/deep/data.json", "/inside", "/rel",
            "/out", "/outdir/secret.txt", "/sib/secret.txt", "/sub/up",
            "/passwd", "/loop", "/shown", "/.hidden", "/sub/../app.js",
            "//app.js", "/sub/", "app.js", "/a%2e%2e/x", "/sub\\style.css"]
    seeds = {}
    for i, u in enumerate(uris):
        seeds["uri%02d" % i] = bytes([159]) + u.encode()
    seeds["short-buffer"] = bytes([20]) + b"/sub/deep/data.json"
    write("static", seeds)


def hub():
    # op bytes: see tests/fuzz/fuzz_hub.c (op % 12, then its argument)
    def op(o, a, *more):
        return bytes([o, a] + list(more))
    s0, s1 = 0, 1
    c = lambda k, st: k * 3 + st  # cursor k on stream st
    seeds = {
        "basic": bytes([16]) + op(3, s0, 7, 20) + op(4, c(0, s0)) +
                 op(0, s0, 1, 10) + op(1, s0, 2, 5) + op(6, c(0, s0)) +
                 op(7, c(0, s0)) + op(7, c(0, s0)) + op(10, c(0, s0)) +
                 op(8, 0, 0) + op(11, s0) + op(5, c(0, s0)),
        "behind": bytes([0]) + op(4, c(1, s1)) + op(2, s1, 40) +
                  op(2, s1, 0x80 | 60) + op(9, c(1, s1)) + op(11, s1),
        "lost": bytes([8]) + op(4, c(2, s0)) + op(2, s0, 0x80 | 127) +
                op(10, c(2, s0)) + op(6, c(2, s0)) + op(4, c(2, s0)),
        "held": bytes([64]) + op(4, c(3, s0)) + op(0, s0, 3, 30) +
                op(7, c(3, s0)) + op(2, s0, 2) + op(8, 0, 0),
    }
    write("hub", seeds)


def api():
    # which (see fuzz_api.c: 0..10 oyk_api_get paths, 11 export, 12
    # trajectory stream, 13 a raw path), id choice, query
    def req(which, q="", idsel=3, rawpath=None):
        b = bytes([which, idsel])
        if idsel >= 200:
            b += b"@0\0"
        if rawpath is not None:
            b += rawpath.encode() + b"\0"
        return b + q.encode()
    write("api", {
        "stats": req(0), "lineage": req(1), "genome": req(2, idsel=4),
        "ancestry": req(3, idsel=9),
        "tree": req(4, "run=1&depth=1&limit=2"),
        "tree-root": req(4, "root=@1&after=0:@2"),
        "generations": req(5, "run=1&from=0&limit=1"),
        "runs": req(6), "biosphere": req(7), "run": req(8),
        "dataset": req(9, "limit=2&run=1&generation=0:1&fitness=1:%2B9"
                       "&lineage=0-x"),
        "dataset-cursor": req(9, "cursor=3&limit=1"),
        "traj-json": req(10, "genome=@3"),
        "traj-damaged": req(10, "genome=@4&format=json"),
        "export-jsonl": req(11, "table=genomes&format=jsonl&run=1"),
        "export-csv": req(11, "table=populations&format=csv&generation=1:"),
        "export-pq": req(11, "table=trajectories&format=parquet"),
        "export-newick": req(11, "table=lineage&format=newick&run=2"),
        "export-bad": req(11, "table=runs&format=csv&fitness=1:2"),
        "traj-parquet": req(12, "genome=@3&format=parquet"),
        "raw": req(13, "x=1", rawpath="/api/genome/"),
        "stored": stored(3, [[0.5] * 21, [1.0] * 21]),
        "stored-nan": stored(0, [[0.0] * 21, [float("nan")] + [0.25] * 20,
                                 [0.5] * 8 + [float("inf")] * 13]),
        "stored-ts": stored(2, [[2.0] * 21], ts=float("inf"), hz=0),
    })


def stored(nj, samples, ts=0.002, hz=60):
    """An input of fuzz_api's stored_trajectory: joints 2 + nj, then the
    samples' values (fso, obs[8], act[5], pose[7]): a small value is one
    byte, anything else 0xff and its float32 bits."""
    b = bytes([14, nj, len(samples)]) + struct.pack("<dH", ts, hz)
    b += bytes([1 if ts != 0.002 else 0])
    for k, vals in enumerate(samples):
        b += struct.pack("<H", 8 * k)
        for v in vals:
            q = v * 16 + 128
            if math.isfinite(q) and q == int(q) and 0 <= q < 255:
                b += bytes([int(q)])
            else:
                b += b"\xff" + struct.pack("<f", v)
    return b


def agents():
    # operations: see the switch of tests/fuzz/fuzz_agents.c
    def open_(k, who): return bytes([0, k, who])
    def embody(k, src=0, f=0): return bytes([1, k, 0, src, f])
    def act(k, off=2, vals=(140, 100, 200, 128, 0)):
        return bytes([1, k, 1, off]) + bytes(vals)
    def release(k): return bytes([1, k, 2, 0])
    def nan(k): return bytes([1, k, 3, 0])
    def raw(k, text): t = text.encode(); return bytes([2, k, len(t)]) + t
    def world(t, o=0, sel=0): return bytes([3, 0, sel, t, o])
    def wraw(text): t = text.encode(); return bytes([4, 0, len(t)]) + t
    def pump(k, dt=2): return bytes([5, k, dt])
    def take(k): return bytes([6, k])
    def close(k, dropped=0): return bytes([7, k, dropped])
    granted, refused, terminated, obs = 0, 1, 2, 3
    life = (open_(0, 0) + embody(0) + take(0) + world(granted) + pump(0) +
            take(0) + world(obs) + world(obs) + pump(0) + take(0) + act(0) +
            pump(0, 3) + world(obs) + pump(0) + take(0) + act(0, vals=(9, 250)) +
            release(0) + world(terminated, 4) + pump(0) + take(0))
    write("agents", {
        "life": life,
        "quota": open_(0, 0) + open_(1, 1) + embody(0) + embody(1) + take(0) +
                 take(1) + world(granted) + pump(0) + take(0),
        "paid": open_(2, 2) + open_(3, 2) + embody(2, 1) + embody(3, 2 | 4) +
                embody(2) + world(granted) + world(granted, sel=0x11) +
                pump(2) + pump(3) + take(2) + take(3) + embody(2, 3 | 4 | 8),
        "respawn": open_(0, 0) + embody(0, 0, 1 | 2) + world(granted) +
                   pump(0) + world(obs) + pump(0) + world(terminated, 1 | 8) +
                   pump(0) + take(0) + world(granted) + pump(0) + take(0),
        "latency": open_(0, 0) + embody(0, 0, 8 | 20) + world(granted) +
                   pump(0) + world(obs) + world(obs) + world(obs) + pump(0, 60) +
                   world(obs) + pump(0, 60) + world(obs) + pump(0, 60) + take(0),
        "bad-actions": open_(0, 0) + embody(0) + world(granted) + pump(0) +
                       world(obs) + pump(0) + nan(0) + act(0, 0x80 | 8) +
                       raw(0, '{"type":"step_action","step":0,"action":"x"}') +
                       act(0, 7) + take(0),
        "world-gone": open_(0, 0) + embody(0) + world(granted) + pump(0) +
                      bytes([8, 0]) + pump(0) + take(0) + embody(0) +
                      bytes([8, 0]) + embody(0) + take(0),
        "shutdown": open_(0, 2) + embody(0) + world(granted) + pump(0) +
                    bytes([9, 0, 0x5a]) + take(0) + embody(0) + pump(0),
        "refused": open_(0, 0) + embody(0, 2 | 4) + world(refused) + pump(0) +
                   take(0) + embody(0, 3) + take(0) +
                   wraw('{"type":"embed_granted","slot":"e9"}'),
        "quota-minutes": open_(0, 1) + embody(0) + world(granted) + pump(0) +
                         pump(0, 254) + take(0) + world(terminated, 4) +
                         pump(0) + embody(0) + take(0) + close(0, 1),
    })


def peer():
    ops = bytes([0, 0, 0, 8, 0, 1, 1, 0, 0, 16, 1, 8, 0, 2, 0, 3, 0, 4, 0, 5,
                 0, 6, 0, 7, 1, 1, 1, 2])
    write("peer", {
        "xff-one": b"\x00203.0.113.7",
        "xff-chain": b"\x00198.51.100.1, 10.0.0.2,  203.0.113.7 ",
        "xff-v6": b"\x00unknown, 2001:DB8::0:1",
        "xff-mapped": b"\x00::ffff:192.0.2.1",
        "xff-junk": b"\x00203.0.113.7, <script>",
        "list": b"\x01127.0.0.1,::1 10.0.0.1",
        "list-bad": b"\x01127.0.0.1,localhost",
        "table": b"\x02" + ops,
    })


if __name__ == "__main__":
    todo = sys.argv[1:] or ["embed", "genome", "traj", "filter",
                             "static", "hub", "api", "agents", "peer"]
    for n in todo:
        globals()[n]()
