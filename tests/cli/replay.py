#!/usr/bin/python3
"""The /replay?genome=ID WebSocket of oyk-serve: a stored genome's
evaluation streamed in real time, from its recorded trajectory posed by
forward kinematics when it has one (its poses those of the simulation),
else by oyk-eval --frames --realtime as a bounded child, with its run's
duration and density; the first message says which; its last
fitness_so_far and eval_complete are the record's; replays are capped
(a refused one is told why and when to retry, close 1013); unknown and
malformed ids are refused (close 1008). The server is held paused, so
the record holds still."""
import asyncio, json, os, sqlite3, subprocess, sys, tempfile, time
import websockets

BIN = os.environ["OYK_BIN"]
# the pages the plain build made (an ASan build has none of its own)
WEB = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                   "build", "web")
PORT = int(os.environ.get("OYK_TEST_REPLAY_PORT", "8768"))
fails = 0


def check(name, ok, detail=""):
    global fails
    if not ok:
        fails += 1
        print(f"FAIL: {name} {detail}", file=sys.stderr)


async def replay(query, timeout=30):
    msgs, code, reason = [], None, None
    async with websockets.connect(f"ws://127.0.0.1:{PORT}/replay?{query}",
                                  open_timeout=10) as ws:
        try:
            async with asyncio.timeout(timeout):
                async for m in ws:
                    msgs.append(json.loads(m))
        except websockets.ConnectionClosed:
            pass
        code, reason = ws.close_code, ws.close_reason
    return msgs, code, reason


def evals():
    """the server's replay children (oyk-eval --frames --realtime in its
    own process group: the Lab renderer's has a group of its own)"""
    out = subprocess.run(["ps", "-o", "pid=,pgid=,cmd=", "--ppid", str(SERVER.pid)],
                         capture_output=True, text=True).stdout
    return {l.split()[0] for l in out.splitlines()
            if "--frames --realtime" in l and l.split()[1] == str(os.getpgid(SERVER.pid))}


def seg_gap(a, b):
    """the largest difference of two frames' segment positions"""
    return max(abs(x - y) for sa, sb in zip(a["bodies"], b["bodies"])
               for x, y in zip(sa["pos"], sb["pos"]))


async def main(db):
    con = sqlite3.connect(db)
    # the best genome keeps its recorded trajectory; the others do not
    best, fit, gj = con.execute("SELECT id, fitness, genome_json FROM genomes "
                                "ORDER BY fitness DESC LIMIT 1").fetchone()
    con.execute("DELETE FROM trajectories WHERE genome_id != ?", (best,))
    con.commit()
    check("one trajectory kept", con.execute("SELECT count(*) FROM trajectories").fetchone()[0] == 1)
    sim = [json.loads(l) for l in subprocess.run(
        [f"{BIN}/oyk-eval", "--frames", "--duration", "1"], input=gj + "\n",
        capture_output=True, text=True, check=True).stdout.splitlines()]
    for label, gid, want in (("recorded", best, "trajectory"), ("unrecorded", None, "simulation")):
        if gid is None:
            gid, fit = con.execute("SELECT id, fitness FROM genomes WHERE id != ? "
                                   "ORDER BY fitness DESC LIMIT 1", (best,)).fetchone()
        # frames in real time, the last the record's fitness
        t0 = time.monotonic()
        before = evals()
        task = asyncio.create_task(replay(f"genome={gid}"))
        await asyncio.sleep(0.5)
        children = evals() - before
        msgs, code, reason = await task
        wall = time.monotonic() - t0
        check(f"{label}: a child only when simulated", bool(children) == (want == "simulation"),
              children)
        start = msgs[0] if msgs else {}
        check(f"{label}: replay_start", start.get("type") == "replay_start"
              and start.get("genome_id") == gid and start.get("source") == want
              and start.get("duration") == 1, start)
        frames = [m for m in msgs if "t" in m]
        check(f"{label}: frames", len(frames) == 61, len(frames))  # 1 s at 60 Hz, and t = 0
        check(f"{label}: frames are the genome's", all(f["creature_id"] == gid for f in frames))
        check(f"{label}: last fitness_so_far = the record's",
              frames and frames[-1]["fitness_so_far"] == fit,
              (frames[-1]["fitness_so_far"] if frames else None, fit))
        check(f"{label}: eval_complete", msgs[-1].get("type") == "eval_complete"
              and msgs[-1]["fitness"] == fit and msgs[-1]["creature_id"] == gid, msgs[-1])
        check(f"{label}: closed normally", (code, reason) == (1000, "replay complete"), (code, reason))
        check(f"{label}: real time", wall >= 0.9, wall)
        if want == "trajectory":
            check("recorded at 20 Hz", start.get("hz") == 20, start)
            # posed from 20 Hz samples, interpolated between them: the
            # simulation's own frames within a few cm at any time
            gaps = [seg_gap(f, s) for f, s in zip(frames, sim)]
            check("recorded: the simulation's poses", len(sim) == 62 and max(gaps) < 0.05
                  and sum(gaps) / len(gaps) < 0.02, (len(sim), max(gaps), sum(gaps) / len(gaps)))
            check("recorded: the same times", [f["t"] for f in frames] == [s["t"] for s in sim[:61]])
    # the cap: two at once, a third is refused with a retry time
    ids = [r[0] for r in con.execute("SELECT id FROM genomes WHERE id != ? LIMIT 3", (best,))]
    first = [asyncio.create_task(replay(f"genome={i}")) for i in ids[:2]]
    await asyncio.sleep(0.4)
    msgs, code, _ = await replay(f"genome={ids[2]}")
    check("third refused", len(msgs) == 1 and msgs[0].get("type") == "replay_refused"
          and "busy" in msgs[0]["reason"] and msgs[0].get("retry_after", 0) >= 1, msgs)
    check("third closed 1013", code == 1013, code)
    done = await asyncio.gather(*first)
    check("the two ran", all(d[0] and d[0][-1].get("type") == "eval_complete" for d in done))
    # unknown and malformed ids, no id
    for q, says in ((f"genome={'0' * 32}", "no genome"), ("genome=xyz", "not a genome id"),
                    ("", "not a genome id")):
        msgs, code, _ = await replay(q)
        check(f"refused {q!r}", len(msgs) == 1 and msgs[0]["type"] == "replay_refused"
              and says in msgs[0]["reason"] and "retry_after" not in msgs[0], msgs)
        check(f"refused {q!r} closes 1008", code == 1008, code)
    # after the cap's replays ended, a new one is accepted again
    msgs, code, _ = await replay(f"genome={ids[2]}")
    check("accepted again", msgs and msgs[-1].get("type") == "eval_complete", msgs[-1:])
    # a client that leaves early: its child is ended at once (the Lab
    # renderer runs the same command, in a process group of its own; a
    # replay's child stays in the server's)
    before = evals()
    ws = await websockets.connect(f"ws://127.0.0.1:{PORT}/replay?genome={ids[0]}")
    await ws.recv()
    mine = evals() - before
    await ws.close()
    ok = False
    for _ in range(8):  # 0.4 s, well before its 1 s would end it
        if not (evals() & mine):
            ok = True
            break
        await asyncio.sleep(0.05)
    check("a replay child was seen", len(mine) >= 1, mine)
    check("a left client's child is gone", ok)


with tempfile.TemporaryDirectory() as tmp:
    db = os.path.join(tmp, "r.db")
    subprocess.run([f"{BIN}/oyk-evolve", "--db", db, "--seed", "1", "--generations", "2",
                    "--duration", "1", "--record-trajectories", "--trajectory-hz", "20", "--quiet"], check=True, stdout=subprocess.DEVNULL)
    open(db + ".paused", "w").close()
    log = open(os.path.join(tmp, "serve.log"), "w")
    SERVER = subprocess.Popen([f"{BIN}/oyk-serve", "--db", db, "--port", str(PORT), "--jobs", "1",
                               "--residents", "1", "--replays", "2", "--web", WEB],
                              stdout=subprocess.DEVNULL, stderr=log)
    try:
        import urllib.request
        up = False
        for _ in range(600):  # a minute: ASan starts slowly on two loaded cores
            if SERVER.poll() is not None:
                break
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{PORT}/api/stats", timeout=1)
                up = True
                break
            except Exception:
                time.sleep(0.1)
        if not up:
            log.flush()
            sys.exit(f"FAIL: oyk-serve did not start (exit {SERVER.poll()}): "
                     + open(os.path.join(tmp, "serve.log")).read()[-2000:])
        asyncio.run(main(db))
    finally:
        SERVER.terminate()
        try:
            SERVER.wait(15)
        except subprocess.TimeoutExpired:
            SERVER.kill()
            SERVER.wait()
    check("server stopped cleanly", SERVER.returncode == 0, SERVER.returncode)

print(f"replay: {'all passed' if not fails else f'{fails} failed'}")
sys.exit(1 if fails else 0)
