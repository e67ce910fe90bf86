"""oykos — a Python SDK for oyk's embedding API (/embed/v1).

Take over a creature in the World: receive the observations evolved
residents use, send torques back. The wire protocol is
examples/embed-protocol.md; this package is a synchronous wrapper over it
(the WebSocket runs on an asyncio loop in a background thread).

    from oykos import World, GenomeRef
    world = World.connect("ws://127.0.0.1:8765/embed/v1", api_key=KEY)
    agent = world.embody(body=GenomeRef.top(), name="my-agent-01")
    for step in agent.run(timeout_s=60):
        step.act([0.0] * step.observation.n_joints)

Needs Debian's python3-websockets (10.x); numpy is used when importable.
"""
from .errors import (AuthError, ConnectError, EmbodyError,
                     LatencyBudgetExceeded, OykosError, ProtocolError,
                     QuotaError, SessionClosed, Timeout)
from .genome import GenomeRef
from .world import (REASONS, Agent, Neighbor, Observation, OykosWarning, Step,
                    World)

__version__ = "0.2.0"
PROTOCOL = "oykos.embed.v1"

__all__ = ["World", "Agent", "Step", "Observation", "Neighbor", "GenomeRef",
           "OykosError", "ConnectError", "AuthError", "ProtocolError",
           "EmbodyError", "QuotaError", "Timeout", "SessionClosed",
           "LatencyBudgetExceeded", "OykosWarning", "REASONS", "PROTOCOL",
           "__version__"]
