#!/usr/bin/python3
"""tests/bench/replay.py — the server's cost of /replay, recorded against
re-simulated, side by side in one run (report only).

One record (a generation of 15 s evaluations, trajectories kept at
60 Hz); its best genome replayed by N clients at once (OYK_BENCH_REPLAYS,
default 4), first from its recorded trajectory (forward kinematics in the
server), then with the trajectory row removed (an oyk-eval child each).
The cost is the server's CPU time with its replay children's (utime +
stime + cutime + cstime of /proc/PID/stat) over the replays, less the
same for an idle window as long, per replay, as a share of one core.

usage: OYK_BIN=build/bin /usr/bin/python3 tests/bench/replay.py
"""
import asyncio, json, os, sqlite3, subprocess, sys, tempfile, time, urllib.request
import websockets

BIN = os.environ.get("OYK_BIN", "build/bin")
WEB = os.path.join(os.path.dirname(os.path.abspath(BIN)), "web")
PORT = int(os.environ.get("OYK_BENCH_REPLAY_PORT", "8779"))
N = int(os.environ.get("OYK_BENCH_REPLAYS", "4"))
HZ = os.sysconf("SC_CLK_TCK")


def cpu(pid):
    f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return sum(int(x) for x in f[11:15]) / HZ  # utime stime cutime cstime


async def one(gid):
    n = 0
    async with websockets.connect(f"ws://127.0.0.1:{PORT}/replay?genome={gid}", max_size=None) as ws:
        try:
            async for m in ws:
                n += 1
                if json.loads(m).get("type") == "eval_complete":
                    break
        except websockets.ConnectionClosed:
            pass
    return n


async def measure(pid, gid):
    c0, t0 = cpu(pid), time.monotonic()
    counts = await asyncio.gather(*[one(gid) for _ in range(N)])
    return cpu(pid) - c0, time.monotonic() - t0, counts


def main():
    tmp = tempfile.mkdtemp(prefix="oyk-bench-replay-")
    db = os.path.join(tmp, "r.db")
    subprocess.run([f"{BIN}/oyk-evolve", "--db", db, "--seed", "3", "--generations", "1",
                    "--record-trajectories", "--quiet"], check=True, stdout=subprocess.DEVNULL)
    open(db + ".paused", "w").close()
    con = sqlite3.connect(db)
    # a genome that does not fall: its replay lasts the whole 15 s
    gid = con.execute("SELECT genome_id FROM trajectories WHERE n_samples = 901 "
                      "ORDER BY fitness DESC LIMIT 1").fetchone()
    if not gid:
        sys.exit("bench: no founder of seed 3 runs 15 s")
    gid = gid[0]
    srv = subprocess.Popen([f"{BIN}/oyk-serve", "--db", db, "--port", str(PORT), "--jobs", "1",
                            "--residents", "1", "--replays", str(max(N, 4)), "--web", WEB],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(300):
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{PORT}/api/stats", timeout=1)
                break
            except Exception:
                time.sleep(0.1)
        time.sleep(2)  # the World and the Lab renderer settle
        c0 = cpu(srv.pid)
        time.sleep(15)
        idle = cpu(srv.pid) - c0
        rec, wall_r, n_r = asyncio.run(measure(srv.pid, gid))
        con.execute("DELETE FROM trajectories WHERE genome_id = ?", (gid,))
        con.commit()
        sim, wall_s, n_s = asyncio.run(measure(srv.pid, gid))
    finally:
        srv.terminate()
        srv.wait(15)
    per = lambda c, w: 100 * max(0.0, c - idle * w / 15) / N / w
    print(f"  idle server: {100 * idle / 15:.1f}% of a core (its own thread; the World and the Lab "
          f"renderer are other processes)")
    print(f"  {N} recorded replays at once: {wall_r:.1f} s, {per(rec, wall_r):.2f}% of a core each "
          f"(messages {sorted(set(n_r))})")
    print(f"  {N} re-simulated replays at once: {wall_s:.1f} s, {per(sim, wall_s):.2f}% of a core each "
          f"(messages {sorted(set(n_s))})")
    r, s = per(rec, wall_r), per(sim, wall_s)
    print(f"replay: recorded {r:.2f}% against re-simulated {s:.2f}% of a core per replay "
          f"({s / r:.1f}x)" if r > 0 else f"replay: recorded ~0% against re-simulated {s:.2f}%")
    subprocess.run(["rm", "-rf", tmp])


main()
