# The reference's §11 SDK example, unchanged but for where it connects
# (OYKOS_URL, default ws://127.0.0.1:8765/embed/v1), its key (OYKOS_KEY) and
# how long it runs (OYKOS_TIMEOUT_S, default 600 as in §11).
#   OYKOS_KEY=oyk_... /usr/bin/python3 examples/python/example.py
import os
import time

import numpy as np

from oykos import World, GenomeRef

# 1) Connect. The API key is workspace-scoped — one key, one quota.
world = World.connect(
    os.environ.get("OYKOS_URL", "ws://127.0.0.1:8765/embed/v1"),
    api_key=os.environ["OYKOS_KEY"],
)

# 2) Embody. Choose a body source: a top-of-lineage genome, a
#    specific genome ID, or a fresh random one. Choose a surface —
#    the open biosphere or a private sandbox. Optionally name the
#    agent so it appears with a label in /world.
agent = world.embody(
    body=GenomeRef.top_of_lineage("0-7886132e"),
    surface="biosphere",
    name="my-agent-01",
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
    f"Survived {agent.lifespan_s:.1f}s, "
    f"travelled {agent.distance_traveled:.2f}m, "
    f"closed connection after {elapsed:.1f}s wall-clock."
)
