#!/bin/sh
# tests/bench/persistence.sh — does evolution itself make gaits that last?
# Report only.
#
# The same seeds evolved at density 100 with the pinned 15 s evaluation
# (the records evolution.sh leaves, d100-sS.db) and with --duration 60
# (made here, p60-sS.db, resumed when partial); each run's champion (its
# best genome) and its top 4 then measured alike: oyk-eval --duration 15
# --sustain=60, the root's travel from 15 s to 60 s (sustained_distance).
# Per seed and as median and minimum, beside each run's best fitness.
#
# Environment: OYK_BIN; OYK_BENCH_EVO_DIR (the records; default a
# temporary folder, the 15 s ones then made here too);
# OYK_BENCH_EVO_SEEDS ("1 2 3 4 5"), OYK_BENCH_PERSIST_GENERATIONS (200),
# OYK_BENCH_EVO_PARALLEL (2).
set -eu
bin=${OYK_BIN:-build/bin}
here=$(cd "$(dirname "$0")" && pwd)
seeds=${OYK_BENCH_EVO_SEEDS:-1 2 3 4 5}
gens=${OYK_BENCH_PERSIST_GENERATIONS:-200}
parallel=${OYK_BENCH_EVO_PARALLEL:-2}
tmp=$(mktemp -d "${TMPDIR:-/tmp}/oyk-persist.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
dir=${OYK_BENCH_EVO_DIR:-$tmp}
q() { /usr/bin/python3 "$here/../cli/sq.py" "$1" "$2"; }

echo "== persistence: seeds $seeds, $gens generations, --duration 15 against 60 =="
jobs=""
for dur in 15 60; do
	for s in $seeds; do
		if [ $dur = 15 ]; then db=$dir/d100-s$s.db; else db=$dir/p60-s$s.db; fi
		if [ -f "$db" ] && [ "$(q "$db" 'SELECT count(*) FROM generations')" -ge "$gens" ] 2>/dev/null; then
			continue
		fi
		jobs="$jobs $dur:$s:$db"
	done
done
t0=$(date +%s)
# shellcheck disable=SC2086
printf '%s\n' $jobs | grep . | xargs -P "$parallel" -I{} sh -c '
	dur=${1%%:*} rest=${1#*:} s=${rest%%:*} db=${rest#*:} bin=$2 g=$3
	if [ -s "$db" ]; then
		set -- --db "$db" --resume --generations "$g"
	else
		set -- --db "$db" --seed "$s" --density 100 --duration "$dur" --generations "$g"
	fi
	"$bin/oyk-evolve" "$@" -j 1 --quiet >/dev/null ||
		{ echo "bench: evolution --duration $dur seed $s failed" >&2; exit 255; }
	echo "  done: --duration $dur, seed $s"' sh {} "$bin" "$gens" ||
	{ echo "bench: an evolution failed" >&2; exit 1; }
echo "  ($(($(date +%s) - t0)) s of wall time for the runs made now)"

for dur in 15 60; do
	for s in $seeds; do
		if [ $dur = 15 ]; then db=$dir/d100-s$s.db; else db=$dir/p60-s$s.db; fi
		/usr/bin/python3 "$here/../cli/sq.py" "$db" \
			"SELECT genome_json FROM genomes WHERE generation <= $gens ORDER BY fitness DESC LIMIT 4" |
			"$bin/oyk-eval" -j 2 --density 100 --duration 15 --sustain=60 |
			jq -c --arg d "$dur" --arg s "$s" '{d: $d, s: $s, f15: .fitness, sus: .sustained_distance}' \
			>>"$tmp/measured"
		q "$db" "SELECT $dur, $s, max(fitness) FROM genomes" >>"$tmp/best"
	done
done

/usr/bin/python3 - "$tmp/measured" "$tmp/best" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
best = {}
for l in open(sys.argv[2]):
    d, s, f = l.strip().split("|")
    best[(d, s)] = float(f)
for d in ("15", "60"):
    print(f"\n-- evolved with --duration {d} --")
    print("  seed  run best  champion f15  champion 15-60 s  top-4 median 15-60 s")
    champ, top = [], []
    for s in sorted({r["s"] for r in rows}, key=int):
        mine = [r for r in rows if r["d"] == d and r["s"] == s]
        c = max(mine, key=lambda r: r["f15"]) if d == "15" else mine[0]
        med = statistics.median(r["sus"] for r in mine)
        champ.append(c["sus"])
        top.append(med)
        print(f"  {s:>4} {best[(d, s)]:9.3f} {c['f15']:13.3f} {c['sus']:17.3f} {med:21.3f}")
    print(f"  champions' travel from 15 s to 60 s: median {statistics.median(champ):.3f} m, "
          f"min {min(champ):.3f} m; top 4s' medians: median {statistics.median(top):.3f} m")
PY
