# The SDK's example, unchanged but for where it connects
# (OYKOS_URL, default ws://127.0.0.1:8765/embed/v1), its key (OYKOS_KEY),
# how long it runs (OYKOS_TIMEOUT_S, default 600), its latency
# budget (OYKOS_LATENCY_MS, default 30) and which
# lineage it embodies: OYKOS_LINEAGE, else the top of the site's
# /api/lineage (the reference's "0-7886132e" names a lineage of the
# reference's own record, which no new record has). It says which, and at
# the end how many steps it took, how long it lived and how far it went.
#   OYKOS_KEY=oyk_... /usr/bin/python3 examples/python/example.py
import json
import os
import time
import urllib.request

import numpy as np

from oykos import World, GenomeRef

url = os.environ.get("OYKOS_URL", "ws://127.0.0.1:8765/embed/v1")


def top_lineage(ws_url, wait_s=120.0):
    """The lineage of the best genome /api/lineage lists (the latest run's
    top 10), waiting for a fresh site's first generation if need be."""
    scheme, rest = ws_url.split("://", 1)
    api = ("https" if scheme == "wss" else "http") + "://" + rest.split("/", 1)[0] + "/api/lineage"
    deadline = time.monotonic() + wait_s
    while True:
        with urllib.request.urlopen(api, timeout=10) as r:
            genomes = json.load(r).get("genomes") or []
        if genomes:
            return genomes[0]["lineage"], api
        if time.monotonic() > deadline:
            raise SystemExit(f"example.py: {api}: no genome yet after {wait_s:g} s "
                             "(is the evolution running?)")
        time.sleep(1.0)


lineage = os.environ.get("OYKOS_LINEAGE")
if lineage:
    print(f"Embodying the top of lineage {lineage} (OYKOS_LINEAGE).")
else:
    lineage, api = top_lineage(url)
    print(f"Embodying the top of lineage {lineage} (the best of {api}).")

# 1) Connect. The API key is workspace-scoped — one key, one quota.
world = World.connect(url, api_key=os.environ["OYKOS_KEY"])

# 2) Embody. Choose a body source: a top-of-lineage genome, a
#    specific genome ID, or a fresh random one. Choose a surface —
#    the open biosphere or a private sandbox. Optionally name the
#    agent so it appears with a label in /world.
agent = world.embody(
    body=GenomeRef.top_of_lineage(lineage),
    surface="biosphere",
    name="my-agent-01",
    latency_budget_ms=int(os.environ.get("OYKOS_LATENCY_MS", "30")),
)

def my_policy(observation):
    """Take in (joint_angles, root_velocity, ...), return a torque
    vector clipped to [-1, 1] per joint. Replace this with your
    actual controller (anything from a hand-coded PD loop to a
    transformer)."""
    obs_vec = np.concatenate([
        observation.joint_angles,
        observation.root_velocity,
    ])
    # Trivial baseline: zero torque on every joint.
    action = np.zeros(observation.n_joints, dtype=np.float32)
    return np.clip(action, -1.0, 1.0)

# 3) Step. The server pushes one observation per physics step at a
#    rate you can configure (default 60Hz). Your policy must reply
#    within the latency budget (default 30ms) or the server fills
#    in zero torque and warns.
start = time.monotonic()
for step in agent.run(timeout_s=float(os.environ.get("OYKOS_TIMEOUT_S", "600"))):
    obs = step.observation
    action = my_policy(obs)
    step.act(action)

    # Optional: react to events as you go.
    if step.event == "fell":
        print("Agent fell. Server will respawn me at the next slot.")
        break

elapsed = time.monotonic() - start
print(
    f"Took {agent.steps} steps. "
    f"Survived {agent.lifespan_s:.1f}s, "
    f"travelled {agent.distance_traveled:.2f}m, "
    f"closed connection after {elapsed:.1f}s wall-clock."
)
