import asyncio
import json
import websockets

async def watch_lab():
    async with websockets.connect("ws://localhost:8765/stream") as ws:
        async for message in ws:
            payload = json.loads(message)
            # Server events use a "type" field; frames don't.
            if "type" in payload:
                if payload["type"] == "generation_complete":
                    print(
                        f"gen {payload['generation']}: "
                        f"best {payload['best_fitness']:.2f}m, "
                        f"mean {payload['mean_fitness']:.2f}m"
                    )
                elif payload["type"] == "new_best":
                    print(
                        f"new best in lineage {payload['lineage']}: "
                        f"{payload['fitness']:.2f}m"
                    )
                continue
            # Frame: render or process as needed.
            t = payload["t"]
            fitness = payload["fitness_so_far"]
            bodies = payload["bodies"]
            print(f"t={t:.2f}s f={fitness:.2f}m bodies={len(bodies)}")

asyncio.run(watch_lab())
