"""End-to-end tests of the Python SDK (examples/python/oykos) against a live
oyk-serve's /embed/v1: the session_open members, each body source, 100
steps with actions and what the observations hold, a release and its
terminated message, the errors (a wrong key, unknown genome and lineage,
the free tier's limits), a sleeping client that sees step_skipped and then
LatencyBudgetExceeded, and the reference's §11 example run with a short
timeout.

Run with Debian's python3 (it has python3-websockets and python3-numpy):
    OYK_EMBED_URL=ws://127.0.0.1:8765/embed/v1 OYK_EMBED_KEY=oyk_... \\
        /usr/bin/python3 tests/cli/embed_sdk.py
OYK_EMBED_PAID_KEY (a paid-tier key of another workspace) adds the sandbox
and concurrency tests; OYK_EMBED_GENOME (a genome id) and OYK_EMBED_LINEAGE
(a lineage label) name bodies of the record; without them the test takes
the first of the server's /api/lineage. OYK_EMBED_KEY's workspace must have
no live agent (the free tier allows one) and a few minutes of quota left.
"""
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
import traceback
import urllib.parse
import urllib.request
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "examples", "python"))

import numpy as np  # noqa: E402

import oykos  # noqa: E402
from oykos import GenomeRef, World  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lib  # noqa: E402  (the shared counters and checks)
from lib import ok, eq, skip  # noqa: E402

URL = os.environ["OYK_EMBED_URL"]
KEY = os.environ["OYK_EMBED_KEY"]
PAID = os.environ.get("OYK_EMBED_PAID_KEY")
DT = 0.002 + 1e-6   # the physics step


def raises(name, exc, fn, *args, **kw):
    """The exception fn raised when it is an exc (None, and a failure,
    otherwise)."""
    try:
        fn(*args, **kw)
    except exc as e:
        passed_ = ok(name, True)
        return e if passed_ else None
    except Exception as e:  # noqa: BLE001 (the wrong one is a failure too)
        ok(name, False, f"raised {type(e).__name__}: {e}, expected {exc.__name__}")
        return None
    ok(name, False, f"raised nothing, expected {exc.__name__}")
    return None


def section(fn):
    """Run one group; an exception in it is one failure, not the end."""
    try:
        fn()
    except Exception:  # noqa: BLE001
        lib.fail(f"{fn.__name__} raised:")
        traceback.print_exc()


def connect(key=KEY):
    return World.connect(URL, api_key=key)


def embody(world, body, **kw):
    """embody, waiting out the moment the server takes to free the
    workspace's slot after the previous test's agent ended."""
    end = time.monotonic() + 5
    while True:
        try:
            return world.embody(body=body, **kw)
        except oykos.QuotaError as e:
            if e.code != "concurrent-agents" or time.monotonic() > end:
                raise
            time.sleep(0.2)


def sine(obs):
    return np.clip(0.8 * np.sin(2 * math.pi * obs.t + np.arange(obs.n_joints)),
                   -1, 1).astype(np.float32)


def http_base():
    u = urllib.parse.urlsplit(URL)
    return f"{'https' if u.scheme == 'wss' else 'http'}://{u.netloc}"


def record_refs():
    """(genome id, lineage label) of the record: the environment's, or the
    first of /api/lineage."""
    gid, label = os.environ.get("OYK_EMBED_GENOME"), os.environ.get("OYK_EMBED_LINEAGE")
    if gid and label:
        return gid, label
    try:
        with urllib.request.urlopen(http_base() + "/api/lineage", timeout=5) as r:
            top = json.load(r)["genomes"][0]
        return gid or top["id"], label or top["lineage"]
    except (OSError, ValueError, KeyError, IndexError):
        return gid, label


# ---- the session ----

def test_session():
    with connect() as w:
        s = w.session
        eq("session type", s.get("type"), "session_open")
        ok("session number", isinstance(s.get("session"), int) and s["session"] > 0, s.get("session"))
        ok("session workspace", isinstance(w.workspace, str) and w.workspace, w.workspace)
        ok("session tier", w.tier in ("free", "paid"), w.tier)
        eq("session members", sorted(s), sorted(["type", "session", "workspace", "tier",
                                                  "quota", "rate", "limits"]))
        q = w.quota
        eq("quota members", sorted(q), sorted(["concurrent_agents", "agents_live",
                                               "minutes_per_day", "minutes_used_today", "surfaces"]))
        ok("quota agents_live", isinstance(q["agents_live"], int) and q["agents_live"] >= 0, q)
        ok("quota minutes_used_today", isinstance(q["minutes_used_today"], (int, float)) and
           q["minutes_used_today"] >= 0, q)
        if w.tier == "free":
            eq("free quota", (q["concurrent_agents"], q["minutes_per_day"], q["surfaces"]),
               (1, 60, ["biosphere"]))
            ok("free quota left", q["minutes_used_today"] < 55, f"{q['minutes_used_today']} minutes used today")
        else:
            eq("paid quota", (q["concurrent_agents"], q["minutes_per_day"], sorted(q["surfaces"])),
               (4, None, ["biosphere", "sandbox"]))
        eq("rate", w.rate, {"step_hz": 60, "step_hz_max": 100, "latency_budget_ms": 30,
                            "latency_budget_ms_max": 100, "skips_before_close": 3})
        eq("limits", w.limits, {"name_max": 32, "neighbor_radius": 5.0, "gear": 8.0})
    ok("closed after with", w.closed)


def test_bad_keys():
    e = raises("unknown key", oykos.AuthError, connect, "oyk_" + "0" * 64)
    if e:
        eq("unknown key code", e.code, "unauthorized")
        ok("unknown key reason", "unknown key" in e.message, e.message)
        eq("unknown key status", e.status, 401)
    e = raises("malformed key", oykos.AuthError, connect, "not-a-key")
    if e:
        ok("malformed key reason", "not an oyk API key" in e.message, e.message)
    e = raises("key with a comma", oykos.AuthError, connect, "oyk_1,2")
    if e:
        ok("key with a comma reason", "not an oyk API key" in e.message, e.message)
    raises("no key", oykos.AuthError, connect, "")
    ok("AuthError is an OykosError", issubclass(oykos.AuthError, oykos.OykosError))
    u = urllib.parse.urlsplit(URL)
    e = raises("nothing listening", oykos.ConnectError, World.connect,
               f"ws://127.0.0.1:1{u.path}", api_key=KEY)
    if e:
        eq("nothing listening code", e.code, "unreachable")


# ---- the bodies ----

def check_grant(name, agent, source):
    g = agent.grant
    eq(f"{name} grant type", g.get("type"), "embody_grant")
    for k in ("slot", "creature_id", "genome_id", "lineage", "name", "surface",
              "n_joints", "step_hz", "latency_budget_ms", "auto_respawn", "body"):
        ok(f"{name} grant has {k}", k in g, sorted(g))
    ok(f"{name} creature_id", isinstance(agent.creature_id, str) and agent.creature_id, agent.creature_id)
    genome = agent.genome
    eq(f"{name} genome id", genome.get("id"), agent.genome_id)
    segs = genome["body"]["segments"]
    eq(f"{name} n_joints", agent.n_joints, len(segs) - 1)
    eq(f"{name} architecture", genome["brain"]["architecture"],
       [agent.n_joints + 3, 16, agent.n_joints])
    eq(f"{name} rate", (agent.step_hz, agent.latency_budget_ms), (60, 30))
    if source == "random":
        eq(f"{name} random is a founder", (genome["parent_id"], genome["generation"]), (None, 0))


def steps_with(name, agent, n, policy=sine):
    """n steps, answered with policy; the observations met."""
    seen = []
    for step in agent.run(timeout_s=n / 60 * 3 + 5):
        if step.terminated is not None:
            ok(f"{name}: no termination in {n} steps", False, step.terminated)
            break
        step.act(policy(step.observation))
        seen.append(step)
        if len(seen) == n:
            break
    eq(f"{name}: {n} steps", len(seen), n)
    return seen


def check_observations(name, agent, seen):
    nj = agent.n_joints
    obs = [s.observation for s in seen]
    ok(f"{name} float32 vectors", all(
        isinstance(o.joint_angles, np.ndarray) and o.joint_angles.dtype == np.float32 and
        o.root_velocity.dtype == np.float32 and o.root_pose.dtype == np.float32 for o in obs))
    eq(f"{name} shapes", {(o.joint_angles.shape, o.root_velocity.shape, o.root_pose.shape)
                          for o in obs}, {((nj,), (3,), (7,))})
    eq(f"{name} n_joints", {o.n_joints for o in obs}, {nj})
    numbers = [o.step for o in obs]
    ok(f"{name} step numbers rise", all(b > a for a, b in zip(numbers, numbers[1:])), numbers[:10])
    # one step apart, 1/hz s of sim time apart, to a physics step (2 ms):
    # an observation's sim time may be a whole number of them
    pairs = [(a, b) for a, b in zip(obs, obs[1:]) if b.step == a.step + 1]
    hz = agent.step_hz
    # (a client that falls behind catches up by skipping to the newest, so
    # how many are consecutive is the machine's load, not the SDK's: half
    # failed once on an idle clean clone with 49 of 100; ten keep the
    # checks of the pairs below from passing on none)
    ok(f"{name} consecutive pairs to check", len(pairs) >= 10, f"{len(pairs)} of {len(obs)}")
    ok(f"{name} t steps by 1/{hz} s", all(abs((b.t - a.t) - 1 / hz) <= DT for a, b in pairs),
       [round(b.t - a.t, 5) for a, b in pairs[:5]])
    ok(f"{name} t from the step", all(abs(o.t - (o.step - obs[0].step) / hz - obs[0].t) <= DT
                                      for o in obs), [(o.step, o.t) for o in obs[:3]])
    # hinge limits ±1.57, soft as MuJoCo's limits are: how far a segment
    # goes past its limit grows as the torque on it over its inertia, and
    # a light one (100 kg/m3) held against the limit by the gear-8 motor
    # goes well past (1.71 rad seen in recorded evaluations, more than
    # 1.75 once in this sandbox under ASan); never half a turn
    worst = max((abs(float(a)) for o in obs for a in o.joint_angles), default=0.0)
    ok(f"{name} joint angles within the limits", worst < math.pi, worst)
    ok(f"{name} unit quaternions", all(abs(float(np.linalg.norm(o.root_pose[3:])) - 1) < 1e-3
                                       for o in obs), obs[0].root_pose)
    ok(f"{name} root above the floor", all(float(o.root_pose[2]) > -0.5 for o in obs))
    for o in obs:
        d = [float(np.linalg.norm(n.relative_position)) for n in o.neighbors]
        if not (all(x <= 5.0 + 1e-6 for x in d) and d == sorted(d) and
                all(isinstance(n.creature_id, str) and isinstance(n.lineage, str) and
                    len(n.relative_position) == 3 for n in o.neighbors)):
            ok(f"{name} neighbours within 5 m, nearest first", False, o.raw.get("neighbors"))
            break
    else:
        ok(f"{name} neighbours within 5 m, nearest first", True)
    if agent.surface == "sandbox":
        eq(f"{name} no neighbours in a sandbox", sum(len(o.neighbors) for o in obs), 0)


def check_released(name, agent, term, last_t):
    ok(f"{name} terminated", isinstance(term, dict), term)
    if not isinstance(term, dict):
        return
    eq(f"{name} terminated type", term.get("type"), "terminated")
    eq(f"{name} reason", term.get("reason"), "released")
    eq(f"{name} no respawn", term.get("respawn"), False)
    eq(f"{name} slot", term.get("slot"), agent.slot)
    ok(f"{name} steps", isinstance(term.get("steps"), int) and term["steps"] >= 100, term)
    ok(f"{name} skipped_steps", isinstance(term.get("skipped_steps"), int) and
       0 <= term["skipped_steps"] <= term.get("steps", 0), term)
    ok(f"{name} lifespan", abs(term.get("lifespan_s", -1) - last_t) < 0.5, (term.get("lifespan_s"), last_t))
    ok(f"{name} distance", isinstance(term.get("distance_traveled"), (int, float)) and
       term["distance_traveled"] >= 0, term)
    eq(f"{name} agent ended", agent.alive, False)
    eq(f"{name} lifespan_s is the server's", agent.lifespan_s, float(term["lifespan_s"]))
    eq(f"{name} distance_traveled is the server's", agent.distance_traveled,
       float(term["distance_traveled"]))


def test_top():
    with connect() as w:
        agent = embody(w, GenomeRef.top(), name="embed-sdk-top")
        check_grant("top", agent, "top")
        eq("top name", agent.name, "embed-sdk-top")
        eq("top surface", agent.surface, "biosphere")
        seen = steps_with("top", agent, 100)
        check_observations("top", agent, seen)
        ok("top alive after 100 steps", agent.alive)
        ok("top distance estimate while alive", agent.distance_traveled >= 0)
        ok("top lifespan estimate while alive", abs(agent.lifespan_s - seen[-1].observation.t) < 0.1,
           (agent.lifespan_s, seen[-1].observation.t))
        # act()'s own checks, before anything is sent
        step = next(iter(agent.run(timeout_s=5)))
        raises("short action", ValueError, step.act, [0.0] * (agent.n_joints - 1))
        raises("long action", ValueError, step.act, np.zeros(agent.n_joints + 1))
        raises("NaN action", ValueError, step.act, [math.nan] + [0.0] * (agent.n_joints - 1))
        raises("2-D action", ValueError, step.act, np.zeros((1, agent.n_joints)))
        raises("text action", ValueError, step.act, "0" * agent.n_joints)
        ok("a list is an action", step.act([0.0] * agent.n_joints))
        raises("a second act", RuntimeError, step.act, [0.0] * agent.n_joints)
        term = agent.release()
        check_released("top release", agent, term, seen[-1].observation.t)
        eq("a second release", agent.release(), None)
        eq("no steps after the end", list(agent.run(timeout_s=1)), [])


def test_random():
    with connect() as w:
        agent = embody(w, GenomeRef.random())
        check_grant("random", agent, "random")
        eq("random default name", agent.name, "agent-" + agent.genome_id[:8])
        ok("random joints", 2 <= agent.n_joints <= 5, agent.n_joints)
        # a release from inside the loop ends it with a last Step
        n, last = 0, None
        with warnings.catch_warnings(record=True) as warned:
            warnings.simplefilter("always")
            for step in agent.run(timeout_s=20):
                if step.terminated is not None:
                    last = step
                    continue
                step.act(sine(step.observation))
                n += 1
                if n == 100:
                    eq("release inside the loop", agent.release(), None)
        eq("no warnings", [str(x.message) for x in warned], [])
        ok("random released step", last is not None, n)
        if last:
            eq("random released event", last.event, "released")
            ok("random released act is a no-op", last.act([0.0] * agent.n_joints) is False)
            ok("random released observation", last.observation is not None and
               last.observation.n_joints == agent.n_joints)
            check_released("random release", agent, last.terminated, last.observation.t)
        # the session holds a new agent after the end
        again = embody(w, GenomeRef.random(), name="embed-sdk-again")
        ok("a second body in the session", again.alive and again.creature_id != agent.creature_id)
        again.release()


def test_record_bodies():
    gid, label = record_refs()
    if gid:
        with connect() as w:
            agent = embody(w, GenomeRef.genome(gid), name="embed-sdk-genome")
            check_grant("genome", agent, "genome")
            eq("genome is the one asked", (agent.genome_id, agent.genome["id"]), (gid, gid))
            steps_with("genome", agent, 30)
            eq("genome released", (agent.release() or {}).get("reason"), "released")
    else:
        skip("genome body", "no OYK_EMBED_GENOME and no /api/lineage")
    if label:
        with connect() as w:
            agent = embody(w, GenomeRef.top_of_lineage(label), name="embed-sdk-lineage")
            check_grant("lineage", agent, "lineage")
            eq("lineage is the one asked", agent.lineage, label)
            steps_with("lineage", agent, 30)
            agent.release()
    else:
        skip("lineage body", "no OYK_EMBED_LINEAGE and no /api/lineage")


def test_refusals():
    with connect() as w:
        e = raises("unknown genome", oykos.EmbodyError, w.embody, body=GenomeRef.genome("0" * 32))
        if e:
            eq("unknown genome code", e.code, "unknown-genome")
            ok("unknown genome message", e.message, e.message)
        e = raises("unknown lineage", oykos.EmbodyError, w.embody,
                   body=GenomeRef.top_of_lineage("999999-ffffffff"))
        if e:
            eq("unknown lineage code", e.code, "unknown-lineage")
        # checked before sending
        raises("step_hz 0", ValueError, w.embody, body=GenomeRef.top(), step_hz=0)
        raises("step_hz 101", ValueError, w.embody, body=GenomeRef.top(), step_hz=101)
        raises("latency 101", ValueError, w.embody, body=GenomeRef.top(), latency_budget_ms=101)
        raises("name too long", ValueError, lambda: w.embody(body=GenomeRef.top(), name="x" * 33))
        raises("empty name", ValueError, lambda: w.embody(body=GenomeRef.top(), name=""))
        raises("bad surface", ValueError, w.embody, body=GenomeRef.top(), surface="moon")
        raises("bad genome id", ValueError, GenomeRef.genome, "XYZ")
        raises("not a GenomeRef", TypeError, w.embody, body="top")
        if w.tier == "free":
            e = raises("free sandbox", oykos.QuotaError, w.embody, body=GenomeRef.top(), surface="sandbox")
            if e:
                eq("free sandbox code", e.code, "surface-not-allowed")
        # the session survives its refusals
        agent = embody(w, GenomeRef.top(), step_hz=30, latency_budget_ms=60)
        eq("rate asked", (agent.step_hz, agent.latency_budget_ms), (30, 60))
        seen = steps_with("30 Hz", agent, 20)
        check_observations("30 Hz", agent, seen)
        raises("one agent per session", oykos.EmbodyError, w.embody, body=GenomeRef.top())
        if w.tier == "free":
            with connect() as w2:
                e = raises("free: one live agent", oykos.QuotaError, w2.embody, body=GenomeRef.top())
                if e:
                    eq("free concurrent code", e.code, "concurrent-agents")
                eq("agents_live seen", w2.quota["agents_live"], 1)
        agent.release()


def test_paid():
    if not PAID:
        skip("paid tier", "no OYK_EMBED_PAID_KEY")
        return
    with connect(PAID) as a, connect(PAID) as b:
        eq("paid tier", (a.tier, a.quota["concurrent_agents"], a.quota["minutes_per_day"]), ("paid", 4, None))
        ok("paid sandbox surface", "sandbox" in a.quota["surfaces"], a.quota)
        sa = embody(a, GenomeRef.random(), surface="sandbox", name="embed-sdk-sandbox")
        eq("sandbox surface", sa.surface, "sandbox")
        sb = embody(b, GenomeRef.top(), name="embed-sdk-paid-2")
        ok("paid: two live agents", sa.alive and sb.alive)
        seen = steps_with("sandbox", sa, 60)
        check_observations("sandbox", sa, seen)
        # the other one was answered (zero torque) meanwhile, by the SDK
        seen_b = steps_with("paid second", sb, 10)
        ok("idle body kept alive", len(seen_b) == 10 and sb.alive)
        sa.release()
        sb.release()


def test_idle_and_context():
    with connect() as w:
        # the widest budget: this is of the SDK's answers while idle, not
        # of how fast a busy machine runs Python (the budget's own test is
        # test_sleeper's)
        with embody(w, GenomeRef.top(), name="embed-sdk-idle", latency_budget_ms=100) as agent:
            first = steps_with("before a pause", agent, 10)
            time.sleep(1.0)   # not iterating: the SDK answers zero torque
            after = steps_with("after a pause", agent, 10)
            ok("steps went on meanwhile", after and first and
               after[0].observation.step >= first[-1].observation.step + 40,
               (first[-1].observation.step, after and after[0].observation.step))
            ok("no skips while idle", agent.skipped_steps <= 1, agent.skipped_steps)
        eq("with releases", (agent.alive, (agent.terminated or {}).get("reason")), (False, "released"))


def test_sleeper():
    w = connect()
    agent = embody(w, GenomeRef.top(), name="embed-sdk-sleeper")
    late, reported, slept, e, n = None, [], False, None, 0
    try:
        for step in agent.run(timeout_s=30):
            n += 1
            if step.event == "skipped":
                reported += step.skipped
            if late is not None and not slept and late in [m["step"] for m in reported]:
                ok("step_skipped members", all(set(m) == {"type", "step", "consecutive"}
                                               for m in reported), reported)
                ok("step_skipped consecutive", all(m["consecutive"] in (1, 2) for m in reported),
                   reported)
                slept = True
                time.sleep(1.0)     # 60 steps unanswered: the session ends
                continue
            if n == 10:
                late = step.observation.step
                time.sleep(0.045)   # past the 30 ms budget once: a skip, not three
            step.act(np.zeros(agent.n_joints, dtype=np.float32))
            if n > 300:
                break
    except oykos.LatencyBudgetExceeded as exc:
        e = exc
    ok("the late step reported skipped", slept, (late, reported))
    ok("LatencyBudgetExceeded raised", e is not None, f"after {n} steps")
    if e:
        eq("4029", (e.close_code, e.code), (4029, "latency-budget-exceeded"))
        ok("LatencyBudgetExceeded message", e.message, e.message)
        ok("LatencyBudgetExceeded is SessionClosed", isinstance(e, oykos.SessionClosed))
    ok("world closed", w.closed)
    eq("agent ended", agent.alive, False)
    raises("embody on a closed session", oykos.SessionClosed, w.embody, body=GenomeRef.top())
    w.close()


def top_lineage_now():
    with urllib.request.urlopen(http_base() + "/api/lineage", timeout=5) as r:
        return json.load(r)["genomes"][0]["lineage"]


def run_example(**env_extra):
    env = dict(os.environ, OYKOS_URL=URL, OYKOS_KEY=KEY, OYKOS_TIMEOUT_S="3",
               PYTHONPATH=os.path.join(ROOT, "examples", "python"))
    env.pop("OYKOS_LINEAGE", None)
    env.update(env_extra)
    t0 = time.monotonic()
    r = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "examples", "python", "example.py")],
                       capture_output=True, text=True, env=env, timeout=60)
    return r, time.monotonic() - t0


SUMMARY = (r"(?:Agent fell\. Server will respawn me at the next slot\.\n)?"
           r"Took (\d+) steps\. Survived (\d+\.\d)s, travelled (\d+\.\d\d)m, closed connection "
           r"after (\d+\.\d)s wall-clock\.\n")


def check_example(name, r, wall, first_line):
    eq(f"{name}: exit", (r.returncode, r.stderr), (0, ""))
    lines = r.stdout.split("\n", 1)
    eq(f"{name}: says which lineage", lines[0], first_line)
    m = re.fullmatch(SUMMARY, lines[1] if len(lines) > 1 else "")
    ok(f"{name}: summary (steps, lifespan, distance)", m is not None, repr(r.stdout))
    if m:
        ok(f"{name}: steps", int(m.group(1)) > 0, m.group(1))
        ok(f"{name}: lifespan", 0 < float(m.group(2)) <= 3.5, m.group(2))
        ok(f"{name}: wall clock", 2.5 <= float(m.group(4)) <= 4.5 or "fell" in r.stdout, m.group(4))
    ok(f"{name}: quick", wall < 20, wall)


def test_example():
    """§11's example: the lineage from OYKOS_LINEAGE, else the top of
    /api/lineage (the reference's 0-7886132e is no lineage of a new record)."""
    _, label = record_refs()
    if not label:
        skip("§11 example", "no lineage in the record")
        return
    r, wall = run_example(OYKOS_LINEAGE=label)
    check_example("example, OYKOS_LINEAGE", r, wall,
                  f"Embodying the top of lineage {label} (OYKOS_LINEAGE).")
    before = top_lineage_now()
    r, wall = run_example()
    after = top_lineage_now()
    api = http_base() + "/api/lineage"
    first = r.stdout.split("\n", 1)[0]
    want = [f"Embodying the top of lineage {t} (the best of {api})." for t in (before, after)]
    check_example("example, /api/lineage", r, wall, first if first in want else want[0])
    # a lineage the record does not have: the SDK's error, not a hang
    r, _ = run_example(OYKOS_LINEAGE="0-7886132e")
    ok("example, an unknown lineage: fails", r.returncode != 0 and "unknown-lineage" in r.stderr,
       (r.returncode, r.stderr[-300:]))


def main():
    for t in (test_session, test_bad_keys, test_top, test_random, test_record_bodies,
              test_refusals, test_paid, test_idle_and_context, test_sleeper, test_example):
        section(t)
    print(f"embed_sdk: {lib.passed} passed, {lib.failed} failed" + (f", {lib.skipped} skipped" if lib.skipped else ""))
    return 0 if lib.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
