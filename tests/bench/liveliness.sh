#!/bin/sh
# tests/bench/liveliness.sh — does the World stay alive? Report only.
#
# oyk-biosphere --fast for OYK_BENCH_WORLD_SECS (600) seconds of sim time
# on a record (OYK_BENCH_WORLD_DB: by default the seed-1 record that
# evolution.sh left in OYK_BENCH_EVO_DIR, a 200-generation run at
# 100 kg/m3), twice with the same seed: as shipped (the sustain filter and
# the stalled rule) and as the reference draws (--no-sustain-filter
# --stall-window 0). For each: the share of 10 s resident windows in which
# the root travelled >= 1 m (goal: >= 60% as shipped), and the same by the
# rule that drew each resident (lineage, top quartile, fresh).
set -eu
bin=${OYK_BIN:-build/bin}
here=$(cd "$(dirname "$0")" && pwd)
secs=${OYK_BENCH_WORLD_SECS:-600}
db=${OYK_BENCH_WORLD_DB:-${OYK_BENCH_EVO_DIR:-}/d100-s1.db}
if [ ! -s "$db" ]; then
	echo "liveliness: no record at '$db' (set OYK_BENCH_WORLD_DB, or run evolution.sh with OYK_BENCH_EVO_DIR)" >&2
	exit 1
fi
tmp=$(mktemp -d "${TMPDIR:-/tmp}/oyk-live.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
# a copy: the World keeps its measures in the record it draws from
cp "$db" "$tmp/w.db"
"$bin/oyk-evolve" --db "$tmp/w.db" --resume --quiet >/dev/null 2>&1 || true
echo "== World liveliness: $secs s (--fast) on $(basename "$db") =="
for mode in shipped reference; do
	if [ $mode = shipped ]; then set --; else set -- --no-sustain-filter --stall-window 0; fi
	t0=$(date +%s)
	"$bin/oyk-biosphere" --db "$tmp/w.db" --seed 1 --fast --duration "$secs" "$@" 2>/dev/null |
		/usr/bin/python3 "$here/liveliness.py" >"$tmp/$mode"
	echo "  $mode: $(head -1 "$tmp/$mode") ($(($(date +%s) - t0)) s)"
	tail -n +2 "$tmp/$mode" # by the rule that drew each resident
done
awk '{ for (i = 1; i < NF; i++) if ($i == "share") { s = $(i + 1); sub("%", "", s); print s } }' "$tmp/shipped" |
	awk '{ printf "windows with >= 1 m in 10 s, as shipped: %.1f%% (goal >= 60%%) %s\n", $1, ($1 >= 60) ? "met" : "MISSED" }'
