"""World, Agent, Step, Observation: the synchronous face of /embed/v1."""
import atexit
import json
import math
import queue
import time
import warnings
import weakref

from . import errors
from ._transport import Closed, Connection, Garbled
from .errors import (AuthError, EmbodyError, LatencyBudgetExceeded,
                     ProtocolError, SessionClosed, Timeout)
from .genome import GenomeRef

try:
    import numpy as _np
except ImportError:  # lists then
    _np = None

REASONS = ("wandered", "fell", "aged_out", "released", "quota", "stopped")
SURFACES = ("biosphere", "sandbox")
# a subprotocol value is an HTTP token: these characters and alphanumerics
_TOKEN = set("!#$%&'*+-.^_`|~")


class OykosWarning(UserWarning):
    """Something the server said that does not stop the agent (e.g. a
    ``bad-action`` error: that step counted as skipped)."""


def _vector(values):
    if _np is not None:
        return _np.asarray(values, dtype=_np.float32)
    return [float(v) for v in values]


class Neighbor:
    """Another resident within the neighbour radius (5 m)."""

    __slots__ = ("creature_id", "lineage", "relative_position")

    def __init__(self, d):
        self.creature_id = d.get("creature_id")
        self.lineage = d.get("lineage")
        self.relative_position = _vector(d.get("relative_position") or (0, 0, 0))

    def __repr__(self):
        p = ", ".join(f"{float(v):.2f}" for v in self.relative_position)
        return f"Neighbor({self.creature_id!r}, {self.lineage!r}, ({p}))"


class Observation:
    """One ``step_observation``: ``joint_angles`` (n_joints, radians),
    ``root_velocity`` (3, m/s), ``root_pose`` (x, y, z, qw, qx, qy, qz),
    ``neighbors`` (nearest first), ``t`` (sim seconds since the embodiment
    began) and ``step``. Vectors are float32 numpy arrays when numpy is
    there, lists otherwise; ``raw`` is the message as it came."""

    __slots__ = ("step", "t", "joint_angles", "root_velocity", "root_pose",
                 "neighbors", "raw", "received")

    def __init__(self, msg):
        self.received = msg.pop("_rx", None)   # time.monotonic() it came
        msg.pop("_answered", None)              # (the SDK's marks, not the server's)
        self.raw = msg
        self.step = msg.get("step")
        self.t = float(msg.get("t", 0.0))
        self.joint_angles = _vector(msg.get("joint_angles") or ())
        self.root_velocity = _vector(msg.get("root_velocity") or (0, 0, 0))
        self.root_pose = _vector(msg.get("root_pose") or (0, 0, 0, 1, 0, 0, 0))
        self.neighbors = [Neighbor(n) for n in msg.get("neighbors") or ()]

    @classmethod
    def blank(cls, n_joints):
        """A stand-in for a body that ended before its first observation
        (so that a policy called on a termination step still gets one)."""
        return cls({"step": None, "t": 0.0, "joint_angles": [0.0] * n_joints})

    @property
    def n_joints(self):
        return len(self.joint_angles)

    def __repr__(self):
        return (f"Observation(step={self.step}, t={self.t:.3f}, "
                f"n_joints={self.n_joints}, neighbors={len(self.neighbors)})")


class Step:
    """What ``agent.run()`` yields.

    ``observation``: the Observation to answer. ``event``: None, or
    ``"skipped"`` (the server reported a step skipped since the previous
    Step: ``skipped`` holds its step_skipped messages), ``"respawned"`` (the
    first Step of a new body; ``grant`` is its embody_grant), or the reason
    of a termination (``"fell"``, ``"wandered"``, ``"aged_out"``,
    ``"released"``, ``"quota"``, ``"stopped"``; ``terminated`` is the
    message, ``observation`` the body's last one, and ``act()`` does
    nothing). ``covers``: the numbers of older observations still
    unanswered when this one came (see ``Agent.run``); act() answers them
    too.
    """

    __slots__ = ("agent", "observation", "event", "terminated", "skipped",
                 "grant", "covers", "_answered", "_born")

    def __init__(self, agent, observation, event=None, terminated=None,
                 skipped=(), grant=None, covers=()):
        self.agent = agent
        self.observation = observation
        self.event = event
        self.terminated = terminated
        self.skipped = list(skipped)
        self.grant = grant
        self.covers = list(covers)
        self._answered = terminated is not None
        self._born = time.monotonic()

    @property
    def dropped(self):
        """How many older observations this Step covers."""
        return len(self.covers)

    @property
    def number(self):
        """The step number this Step answers (None on a termination)."""
        return None if self.terminated is not None else self.observation.step

    @property
    def respawn(self):
        """True on a termination that a new body follows."""
        return bool(self.terminated and self.terminated.get("respawn"))

    def act(self, action):
        """Send ``action`` (n_joints torque coefficients in [-1, 1]; the
        server clips, times gear 8) for this step. A numpy array or any
        sequence of numbers. Does nothing on a termination Step; a second
        act() for the same step is an error."""
        if self.terminated is not None:
            return False
        if self._answered:
            raise RuntimeError(f"step {self.number} was answered already")
        values = _action_values(action, self.observation.n_joints)
        self._answered = True
        self.agent._policy_time(time.monotonic() - self._born)
        send = self.agent._world._send
        # oldest first, so that this step's is the one that holds
        for n in self.covers:
            send({"type": "step_action", "step": n, "action": values})
        send({"type": "step_action", "step": self.number, "action": values})
        return True

    def __repr__(self):
        return (f"Step({self.number}, event={self.event!r}, "
                f"observation={self.observation!r})")


def _action_values(action, n):
    """action as n finite floats, or a ValueError saying what is wrong."""
    if isinstance(action, (str, bytes, dict)):
        raise ValueError(f"action must be {n} numbers, not a "
                         f"{type(action).__name__}")
    if _np is not None:
        try:
            a = _np.asarray(action, dtype=_np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be {n} numbers: {action!r:.80}") from None
        if a.ndim != 1 or a.shape[0] != n:
            raise ValueError(f"action has shape {a.shape}, the body has {n} "
                             f"joints: {n} values are needed")
        bad = _np.flatnonzero(~_np.isfinite(a))
        if bad.size:
            raise ValueError(f"action[{bad[0]}] is {a[bad[0]]}: values must "
                             "be finite")
        return a.tolist()
    try:
        values = [float(v) for v in action]
    except (TypeError, ValueError):
        raise ValueError(f"action must be {n} numbers: {action!r:.80}") from None
    if len(values) != n:
        raise ValueError(f"action has {len(values)} values, the body has {n} "
                         f"joints: {n} values are needed")
    for i, v in enumerate(values):
        if not math.isfinite(v):
            raise ValueError(f"action[{i}] is {v}: values must be finite")
    return values


class Agent:
    """A body granted to this session. Attributes: ``grant`` (the
    embody_grant message), ``genome`` (the body, the genome of oyk(7) GENOME),
    ``creature_id``, ``genome_id``, ``lineage``, ``name``, ``slot``,
    ``surface``, ``n_joints``, ``step_hz``, ``latency_budget_ms``,
    ``alive``, ``terminated`` (the last terminated message), ``steps``
    (observations met), ``skipped_steps`` (as the server reported them),
    ``respawns``, ``errors`` (error messages met while embodied)."""

    def __init__(self, world, grant, body, catch_up):
        self._world = world
        self.body_ref = body
        self.catch_up = catch_up
        self.terminated = None
        self.terminations = []
        self.respawns = 0
        self.errors = []
        self._policy_s = None   # how long the caller takes to act, smoothed
        self._grant(grant)

    def _grant(self, grant):
        self.grant = grant
        self.alive = True
        self._releasing = False
        self.steps = 0
        self.skipped_steps = 0
        self._last = None
        self._xy0 = None

    # the grant's members, as attributes
    genome = property(lambda self: self.grant.get("body"))
    creature_id = property(lambda self: self.grant.get("creature_id"))
    genome_id = property(lambda self: self.grant.get("genome_id"))
    lineage = property(lambda self: self.grant.get("lineage"))
    name = property(lambda self: self.grant.get("name"))
    slot = property(lambda self: self.grant.get("slot"))
    surface = property(lambda self: self.grant.get("surface"))
    n_joints = property(lambda self: self.grant.get("n_joints"))
    step_hz = property(lambda self: self.grant.get("step_hz"))
    latency_budget_ms = property(lambda self: self.grant.get("latency_budget_ms"))

    @property
    def observation(self):
        """The latest observation met (None before the first)."""
        return self._last

    @property
    def lifespan_s(self):
        """Sim seconds the body lived: the server's figure once it is
        terminated, the latest observation's t while it lives."""
        if not self.alive and self.terminated is not None:
            return float(self.terminated.get("lifespan_s", 0.0))
        return self._last.t if self._last is not None else 0.0

    @property
    def distance_traveled(self):
        """Metres the root travelled over the ground (xy): the server's
        figure once the body is terminated; while it lives, the straight
        line from the first observed root position to the latest (as
        oyk-serve reckons it)."""
        if not self.alive and self.terminated is not None:
            return float(self.terminated.get("distance_traveled", 0.0))
        if self._xy0 is None:
            return 0.0
        x, y = float(self._last.root_pose[0]), float(self._last.root_pose[1])
        return math.hypot(x - self._xy0[0], y - self._xy0[1])

    def _observe(self, msg):
        obs = Observation(msg)
        self.steps += 1
        if self._xy0 is None:
            self._xy0 = (float(obs.root_pose[0]), float(obs.root_pose[1]))
        self._last = obs
        return obs

    def _terminate(self, msg):
        self.terminated = msg
        self.terminations.append(msg)
        if not msg.get("respawn"):
            self.alive = False
        return self._last or Observation.blank(self.n_joints or 0)

    def _on_error(self, msg):
        code, text = msg.get("code", "?"), msg.get("message", "")
        self.errors.append(msg)
        # the close that follows says it; a late action after the end (or a
        # release crossing a termination) is a race, not a fault
        if code not in ("latency-budget-exceeded", "not-embodied"):
            warnings.warn(f"oykos: {code}: {text}", OykosWarning, stacklevel=4)

    def _policy_time(self, dt):
        p = self._policy_s
        self._policy_s = dt if p is None else 0.8 * p + 0.2 * dt

    def _too_late(self, obs):
        """True when the caller, at its usual pace, would answer obs after
        its budget while a fresh observation is due within a step: better
        to wait for that one (and answer obs with it, late)."""
        p = self._policy_s
        if p is None or obs.received is None or not self.step_hz:
            return False
        budget = 0.9 * (self.latency_budget_ms or 30) / 1000
        age = time.monotonic() - obs.received
        return p < budget and age + p > budget and age < 1.0 / self.step_hz

    def _next(self, deadline):
        """The next Step, or None when the deadline passes first."""
        world = self._world
        pending, skipped, covers, grant = None, [], [], None
        waited = False
        while True:
            if pending is not None and not world._conn.pending():
                if self.catch_up and not waited and self._too_late(pending):
                    waited = True
                    try:
                        msg = world._conn.get(1.5 / self.step_hz)
                    except queue.Empty:
                        msg = None
                    if msg is not None:
                        world._conn.unget(msg)
                        continue
                return Step(self, pending, "respawned" if grant else
                            "skipped" if skipped else None, None, skipped,
                            grant, covers)
            if pending is not None:
                timeout = 0
            elif deadline is None:
                timeout = None
            else:
                timeout = max(0.0, deadline - time.monotonic())
            try:
                msg = world._conn.get(timeout)
            except queue.Empty:
                return None
            msg = world._check(msg)
            t = msg["type"]
            if t == "step_observation":
                idle = msg.pop("_answered", False)
                obs = self._observe(msg)
                if idle:   # zero torque went for it while nobody iterated
                    if pending is not None and obs.step > pending.step:
                        # the server went past the one held: it is stale
                        pending, covers = None, []
                    continue
                if pending is not None:
                    covers.append(pending.step)
                    waited = False
                pending = obs
                if not self.catch_up:
                    return Step(self, pending, "respawned" if grant else
                                "skipped" if skipped else None, None,
                                skipped, grant)
            elif t == "step_skipped":
                self.skipped_steps += 1
                skipped.append(msg)
            elif t == "terminated":
                last = self._terminate(msg)
                if self._latency_end(msg):
                    self._await_close()   # raises LatencyBudgetExceeded
                return Step(self, last, msg.get("reason"), msg, skipped)
            elif t == "embody_grant":   # auto_respawn: the new body
                self.respawns += 1
                self._grant(msg)
                pending, skipped, covers, grant = None, [], [], msg
            elif t == "error":
                self._on_error(msg)
            # session_open twice, or a type of a later version: not ours

    def _latency_end(self, msg):
        """True for the terminated message that precedes the 4029 close."""
        last = self.errors[-1] if self.errors else {}
        return (msg.get("reason") == "latency" or
                last.get("code") == "latency-budget-exceeded")

    def _await_close(self, timeout_s=2.0):
        """The session is ending for latency: raise with the close (or
        without it, when it does not come)."""
        world = self._world
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                world._check(world._conn.get(max(0.0, deadline - time.monotonic())))
            except queue.Empty:
                break
        last = self.errors[-1] if self.errors else {}
        world._failure = LatencyBudgetExceeded(
            "latency-budget-exceeded", last.get("message") or "three steps in "
            "a row went unanswered within the latency budget", None, "")
        world.close()
        raise world._failure

    def run(self, timeout_s=None):
        """Yield a Step per observation until the body ends (a termination
        without respawn: its Step is the last), ``timeout_s`` wall seconds
        pass (then the agent releases), or the session closes (4029 raises
        LatencyBudgetExceeded, any other close SessionClosed).

        Answer each Step with ``step.act(action)`` within the latency
        budget. When observations have queued up (the policy fell behind,
        or the network delivered a burst), the newest is yielded and its
        act() answers the older ones too, with the same action
        (``step.covers`` lists them): one decision instead of a stale one
        per step, and no skips counted for steps the decision covers.
        A policy slower than a step still keeps the body: when the newest
        observation is too old to be answered in time at the policy's
        usual pace, the SDK waits for the next one (at most a step and a
        half) and yields that instead; a policy slower than the latency
        budget cannot keep up (lower ``step_hz``, raise
        ``latency_budget_ms``). ``catch_up=False`` on embody() yields every
        observation, in order, instead.
        Leaving the loop early keeps the body: the SDK answers zero torque
        for it until the next run(), release() or close()."""
        if not self.alive:
            return
        world = self._world
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        world._conn.driving = True
        try:
            while self.alive:
                step = self._next(deadline)
                if step is None:
                    break
                yield step
                if step.terminated is not None and not step.respawn:
                    return
                if deadline is not None and time.monotonic() >= deadline:
                    break
        finally:
            world._conn.driving = False
        if self.alive:   # timeout_s ran out
            self.release()

    def release(self, timeout_s=5.0):
        """End the embodiment (reason ``released``) and return the
        terminated message (None when the body had ended already). Called
        inside a run() loop, it only sends the release and returns None: the
        loop's next Step is the termination (``event == "released"``)."""
        if not self.alive:
            return None
        world = self._world
        if world._conn.driving:
            if not self._releasing:
                world._send({"type": "release"})
                self._releasing = True
            return None
        if not self._releasing:
            world._send({"type": "release"})
            self._releasing = True
        deadline = time.monotonic() + timeout_s
        while self.alive:
            try:
                msg = world._conn.get(max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise Timeout("timeout", f"no terminated message within "
                              f"{timeout_s:g} s of the release") from None
            msg = world._check(msg)
            t = msg["type"]
            if t == "terminated":
                self._terminate(msg)
            elif t == "step_observation":
                self._observe(msg)
            elif t == "step_skipped":
                self.skipped_steps += 1
            elif t == "embody_grant":   # a respawn crossed the release
                self.respawns += 1
                self._grant(msg)
                world._send({"type": "release"})
                self._releasing = True
            elif t == "error":
                self._on_error(msg)
        return self.terminated

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.alive and not self._world.closed:
            try:
                self.release()
            except errors.OykosError:
                pass

    def __repr__(self):
        state = "alive" if self.alive else f"ended ({self.terminated and self.terminated.get('reason')})"
        return (f"Agent({self.name!r}, creature {self.creature_id}, "
                f"{self.n_joints} joints, {state})")


_open_worlds = weakref.WeakSet()


@atexit.register
def _close_all():
    for w in list(_open_worlds):
        try:
            w.close()
        except Exception:
            pass


class World:
    """A session of /embed/v1. ``World.connect(url, api_key=...)`` opens it;
    ``session`` is the server's session_open message (``workspace``,
    ``tier``, ``quota``, ``rate``, ``limits`` are its members as
    attributes); ``embody()`` asks for a body; ``close()`` (or leaving a
    ``with`` block) releases the agent and closes."""

    def __init__(self, conn, session):
        self._conn = conn
        self.session = session
        self.closed = False
        self.close_code = None
        self.close_reason = None
        self._failure = None
        self.agent = None
        _open_worlds.add(self)

    @classmethod
    def connect(cls, url, api_key=None, *, timeout_s=10.0, idle_zero=True):
        """Open a session. ``api_key``: the workspace's key (``oyk-serve key
        add``). ``idle_zero``: answer zero torque while no run() iterates.
        Raises AuthError (key refused), ConnectError (unreachable, other
        HTTP status), ProtocolError (not an /embed/v1 endpoint), Timeout."""
        if not api_key:
            raise AuthError("unauthorized", "missing key: pass api_key= (a "
                            "key from oyk-serve key add)")
        if not isinstance(api_key, str) or not all(
                c.isascii() and (c.isalnum() or c in _TOKEN) for c in api_key):
            raise AuthError("unauthorized", "not an oyk API key: it holds "
                            "characters a WebSocket subprotocol cannot carry")
        conn = Connection(url, api_key, timeout_s)
        conn.idle_enabled = idle_zero
        try:
            msg = conn.get(timeout_s)
        except queue.Empty:
            conn.close()
            raise Timeout("timeout", f"{url}: no session_open within "
                          f"{timeout_s:g} s") from None
        if isinstance(msg, dict) and msg.get("type") == "session_open":
            return cls(conn, msg)
        conn.close()
        if isinstance(msg, Closed):
            raise SessionClosed("closed", f"{url}: the server closed the "
                                f"session before session_open (code "
                                f"{msg.code}{': ' + msg.reason if msg.reason else ''})",
                                msg.code, msg.reason)
        if isinstance(msg, dict) and msg.get("type") == "error":
            raise errors.for_code(msg.get("code", "?"), msg.get("message", ""))
        what = msg.what if isinstance(msg, Garbled) else f"a {msg.get('type')} message"
        raise ProtocolError("bad-message", f"{url}: the server sent {what} "
                            "where session_open was due")

    workspace = property(lambda self: self.session.get("workspace"))
    tier = property(lambda self: self.session.get("tier"))
    quota = property(lambda self: self.session.get("quota"))
    rate = property(lambda self: self.session.get("rate"))
    limits = property(lambda self: self.session.get("limits"))

    # ---- messages ----

    def _send(self, obj):
        if self.closed or not self._conn.send(json.dumps(obj, separators=(",", ":"))):
            raise self._failure or SessionClosed(
                "closed", "the session is closed", self.close_code,
                self.close_reason or "")

    def _check(self, msg):
        """msg when it is a message; the close raised as an exception."""
        if isinstance(msg, dict):
            return msg
        if isinstance(msg, Garbled):
            raise ProtocolError("bad-message", f"the server sent {msg.what}")
        # the socket is gone
        self.closed = True
        self.close_code, self.close_reason = msg.code, msg.reason
        if self.agent is not None:
            self.agent.alive = False
        self._conn.close()
        last = self.agent.errors[-1] if self.agent and self.agent.errors else None
        if msg.code == 4029 or (last and last.get("code") == "latency-budget-exceeded"):
            text = (last or {}).get("message") or ("three steps in a row went "
                                                   "unanswered within the latency budget")
            self._failure = LatencyBudgetExceeded("latency-budget-exceeded",
                                                  text, msg.code, msg.reason or "")
        else:
            self._failure = SessionClosed(
                "closed", f"the server closed the session (code {msg.code}"
                f"{': ' + msg.reason if msg.reason else ''})", msg.code,
                msg.reason or "")
        raise self._failure

    # ---- embodiment ----

    def embody(self, body, surface="biosphere", name=None, step_hz=60,
               latency_budget_ms=30, auto_respawn=False, lock_body=False, *,
               catch_up=True, timeout_s=30.0):
        """Ask for a body; the Agent once it is granted. ``body``: a
        GenomeRef. Raises ValueError for an argument out of range (checked
        against the session's limits before it is sent), QuotaError
        (concurrent-agents, daily-quota, surface-not-allowed), EmbodyError
        (any other refusal, with the server's code and message)."""
        if self.closed:
            raise self._failure or SessionClosed("closed", "the session is closed")
        if self.agent is not None and self.agent.alive:
            raise EmbodyError("already-embodied", "this session's agent is "
                              "alive: release it first (a session holds one "
                              "agent; open another World for another)")
        if not isinstance(body, GenomeRef):
            raise TypeError("body must be a GenomeRef (GenomeRef.top(), "
                            ".random(), .genome(id), .top_of_lineage(label))")
        if surface not in SURFACES:
            raise ValueError(f"surface {surface!r}: biosphere or sandbox")
        rate, limits = self.rate or {}, self.limits or {}
        name_max = limits.get("name_max", 32)
        if name is not None and (not isinstance(name, str) or
                                 not 1 <= len(name) <= name_max or
                                 not name.isprintable()):
            raise ValueError(f"name {name!r}: 1 to {name_max} printable "
                             "characters")
        for what, v, hi in (("step_hz", step_hz, rate.get("step_hz_max", 100)),
                            ("latency_budget_ms", latency_budget_ms,
                             rate.get("latency_budget_ms_max", 100))):
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= hi:
                raise ValueError(f"{what} {v!r}: a whole number from 1 to {hi}")
        req = {"type": "embody_request", "body": body.to_json(),
               "surface": surface, "step_hz": step_hz,
               "latency_budget_ms": latency_budget_ms,
               "auto_respawn": bool(auto_respawn), "lock_body": bool(lock_body)}
        if name is not None:
            req["name"] = name
        self._send(req)
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                msg = self._conn.get(max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise Timeout("timeout", f"no embody_grant within "
                              f"{timeout_s:g} s") from None
            msg = self._check(msg)
            if msg["type"] == "embody_grant":
                self.agent = Agent(self, msg, body, catch_up)
                return self.agent
            if msg["type"] == "error":
                if msg.get("code") in errors.STEP_CODES:
                    continue   # a late action of the previous body: not ours
                raise errors.for_code(msg.get("code", "?"), msg.get("message", ""))
            # anything else belongs to no agent of ours

    # ---- the end ----

    def close(self):
        """Release the agent (when alive) and close the session."""
        if self.closed:
            return
        if self.agent is not None and self.agent.alive:
            try:
                self.agent.release(timeout_s=2.0)
            except errors.OykosError:
                pass
        self.closed = True
        self._conn.close()
        _open_worlds.discard(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return (f"World({self._conn.url!r}, workspace={self.workspace!r}, "
                f"tier={self.tier!r}{', closed' if self.closed else ''})")
