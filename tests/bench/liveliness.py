#!/usr/bin/python3
"""Liveliness of a World: read oyk-biosphere's output (stdin) and print
the share of 10 s resident windows in which the resident's root travelled
at least 1 m (horizontal distance between the window's ends).

Windows are aligned on the World's sim time t (0-10, 10-20, ...); a
resident counts in a window when it was there at both ends. Also prints
how residents left, by reason. Reads frames at their own pace: only the
frames at a window boundary are parsed in full.
"""
import json
import sys

WINDOW = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
MIN = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
last = {}          # creature id -> (window index, x, y)
windows = moving = 0
reasons = {}
for line in sys.stdin:
    if line.startswith('{"type"'):
        if '"resident_despawned"' in line:
            ev = json.loads(line)
            reasons[ev["reason"]] = reasons.get(ev["reason"], 0) + 1
            last.pop(ev["creature_id"], None)
        continue
    if not line.startswith('{"t":'):
        continue
    t = float(line[5:line.index(",")])
    k = round(t / WINDOW)
    if abs(t - k * WINDOW) > 1e-6:
        continue
    frame = json.loads(line)
    for r in frame["residents"]:
        cid = r["creature_id"]
        x, y = r["bodies"][0]["pos"][:2]
        if cid in last and last[cid][0] == k - 1:
            windows += 1
            d = ((x - last[cid][1]) ** 2 + (y - last[cid][2]) ** 2) ** 0.5
            moving += d >= MIN
        last[cid] = (k, x, y)
share = 100.0 * moving / windows if windows else 0.0
print(f"windows {windows} moving {moving} share {share:.1f}% "
      f"despawns {json.dumps(reasons, sort_keys=True)}")
