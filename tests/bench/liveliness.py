#!/usr/bin/python3
"""Liveliness of a World: read oyk-biosphere's output (stdin) and print
the share of 10 s resident windows in which the resident's root travelled
at least 1 m (horizontal distance between the window's ends).

Windows are aligned on the World's sim time t (0-10, 10-20, ...); a
resident counts in a window when it was there at both ends. Also prints
how residents left, by reason, and the same by the rule that drew each
resident (the source of its resident_spawned event). Reads frames at
their own pace: only the frames at a window boundary are parsed in full.
"""
import json
import sys

WINDOW = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
MIN = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
last = {}          # creature id -> (window index, x, y)
windows = moving = 0
reasons = {}
source = {}        # creature id -> the rule that drew it
by = {}            # rule -> [windows, moving, {reason: count}]
for line in sys.stdin:
    if line.startswith('{"type"'):
        if '"resident_spawned"' in line:
            ev = json.loads(line)
            source[ev["creature_id"]] = ev.get("source", "?")
        elif '"resident_despawned"' in line:
            ev = json.loads(line)
            reasons[ev["reason"]] = reasons.get(ev["reason"], 0) + 1
            b = by.setdefault(source.get(ev["creature_id"], "?"), [0, 0, {}])
            b[2][ev["reason"]] = b[2].get(ev["reason"], 0) + 1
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
            b = by.setdefault(source.get(cid, "?"), [0, 0, {}])
            b[0] += 1
            b[1] += d >= MIN
        last[cid] = (k, x, y)
share = 100.0 * moving / windows if windows else 0.0
print(f"windows {windows} moving {moving} share {share:.1f}% "
      f"despawns {json.dumps(reasons, sort_keys=True)}")
for rule in sorted(by):
    w, m, why = by[rule]
    print(f"    {rule}: {w} windows, {100.0 * m / w if w else 0.0:.0f}% lively, "
          f"despawns {json.dumps(why, sort_keys=True)}")
