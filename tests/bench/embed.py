"""tests/bench/embed.py — the embedding API under load: four agents of a
paid workspace at 60 Hz in the shared World for SECONDS (default 30),
each answering every observation at once. Prints the round trip the
server measures (an observation out, its action in: median, p99, max),
the skips, the observations' spacing as the clients see it, and the CPU
of oyk-serve and of its oyk-biosphere meanwhile, with a run of the same
length without agents beside it for comparison. Reported, never failed
on: timing depends on the machine.

    OYK_BIN=build/bin /usr/bin/python3 tests/bench/embed.py [SECONDS]
"""
import asyncio
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

import websockets

BIN = os.environ.get("OYK_BIN", "build/bin")
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PORT = int(os.environ.get("OYK_BENCH_PORT", "8779"))
SECONDS = float(sys.argv[1]) if len(sys.argv) > 1 else 30.0
AGENTS = 4
TICK = os.sysconf("SC_CLK_TCK")


def cpu_of(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def child_of(pid, name):
    out = subprocess.run(["pgrep", "-P", str(pid), "-f", name], capture_output=True, text=True)
    return int(out.stdout.split()[0]) if out.stdout.split() else None


async def agent(key, k, stats):
    url = f"ws://127.0.0.1:{PORT}/embed/v1"
    async with websockets.connect(url, subprotocols=["oykos.embed.v1", "oykos.embed.v1+key." + key]) as ws:
        await ws.recv()
        await ws.send(json.dumps({"type": "embody_request", "body": {"source": "top"},
                                  "name": f"bench-{k}"}))
        gaps, last, skips, end = [], None, 0, time.monotonic() + SECONDS
        while time.monotonic() < end:
            m = json.loads(await ws.recv())
            if m["type"] == "step_observation":
                now = time.monotonic()
                if last is not None:
                    gaps.append((now - last) * 1e3)
                last = now
                await ws.send(json.dumps({"type": "step_action", "step": m["step"],
                                          "action": [0.0] * len(m["joint_angles"])}))
            elif m["type"] == "step_skipped":
                skips += 1
        await ws.send(json.dumps({"type": "release"}))
        while True:
            m = json.loads(await ws.recv())
            if m["type"] == "terminated":
                stats.append({"rtt": m["round_trip_ms"], "skips": skips, "gaps": gaps,
                              "steps": m["steps"]})
                return
            if m["type"] == "step_observation":
                await ws.send(json.dumps({"type": "step_action", "step": m["step"],
                                          "action": [0.0] * len(m["joint_angles"])}))


async def run_agents(key):
    stats = []
    await asyncio.gather(*(agent(key, k, stats) for k in range(AGENTS)))
    return stats


def pct(v, p):
    v = sorted(v)
    return v[min(len(v) - 1, int(len(v) * p))]


def main():
    tmp = tempfile.mkdtemp(prefix="oyk-bench-embed-")
    db = os.path.join(tmp, "b.db")
    subprocess.run([os.path.join(BIN, "oyk-evolve"), "--db", db, "--seed", "2",
                    "--generations", "2", "--duration", "2", "--quiet"], check=True,
                   stdout=subprocess.DEVNULL)
    open(db + ".paused", "w").write("paused\n")
    key = subprocess.run([os.path.join(BIN, "oyk-serve"), "key", "add", "--workspace",
                          "bench", "--tier", "paid", "--db", db], capture_output=True,
                         text=True, check=True).stdout.strip()
    web = os.path.join(ROOT, "build", "web")
    p = subprocess.Popen([os.path.join(BIN, "oyk-serve"), "--db", db, "--port", str(PORT),
                          "--web", web], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        for _ in range(150):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{PORT}/api/biosphere", timeout=2) as r:
                    if json.loads(r.read())["active"]:
                        break
            except Exception:
                pass
            time.sleep(0.2)
        world = child_of(p.pid, "oyk-biosphere")
        # the same length without agents, then with them
        t0, s0, w0 = time.monotonic(), cpu_of(p.pid), cpu_of(world)
        time.sleep(SECONDS)
        t1, s1, w1 = time.monotonic(), cpu_of(p.pid), cpu_of(world)
        stats = asyncio.run(run_agents(key))
        t2, s2, w2 = time.monotonic(), cpu_of(p.pid), cpu_of(world)
    finally:
        p.send_signal(signal.SIGTERM)
        p.wait(30)
    print(f"\n== embedding API: {AGENTS} agents at 60 Hz for {SECONDS:.0f} s, answering at once ==")
    for k, s in enumerate(stats):
        r = s["rtt"] or {}
        print(f"  agent {k}: {s['steps']} steps, {s['skips']} skipped; round trip median "
              f"{r.get('median', float('nan')):.2f} ms, p99 {r.get('p99', float('nan')):.2f} ms, "
              f"max {r.get('max', float('nan')):.2f} ms; observations every "
              f"{pct(s['gaps'], 0.5):.1f} ms (p99 {pct(s['gaps'], 0.99):.1f} ms)")
    med = sorted(s["rtt"]["median"] for s in stats)[len(stats) // 2]
    p99 = max(s["rtt"]["p99"] for s in stats)
    print(f"  oyk-serve CPU: {100 * (s1 - s0) / (t1 - t0):.1f}% of a core without agents, "
          f"{100 * (s2 - s1) / (t2 - t1):.1f}% with {AGENTS}")
    print(f"  oyk-biosphere CPU: {100 * (w1 - w0) / (t1 - t0):.1f}% without, "
          f"{100 * (w2 - w1) / (t2 - t1):.1f}% with {AGENTS}")
    print(f"embed round trip with {AGENTS} agents at 60 Hz: median {med:.2f} ms, p99 {p99:.2f} ms "
          f"(budget 30 ms); {sum(s['skips'] for s in stats)} steps skipped")
    import shutil
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
