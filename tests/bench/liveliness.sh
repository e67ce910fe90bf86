#!/bin/sh
# tests/bench/liveliness.sh — does the World stay alive? Report only.
#
# oyk-biosphere --fast for OYK_BENCH_WORLD_SECS (600) seconds of sim time
# on each of several records — by default the --duration 60 records that
# persistence.sh leaves in OYK_BENCH_EVO_DIR (p60-sS.db, 200 generations
# at 100 kg/m3, one per seed of OYK_BENCH_EVO_SEEDS);
# OYK_BENCH_WORLD_DB names one record instead — twice with the
# same World seed: as shipped (the sustain filter and the stalled rule)
# and as oykos draws (--no-sustain-filter --stall-window 0). For each:
# the share of 10 s resident windows in which the root travelled >= 1 m,
# the same by the rule that drew each resident (lineage, top quartile,
# fresh), and over the records the median and the minimum (goal: >= 60%
# as shipped); then the same for all those runs in one record
# (merge.py), reported beside them, not counted in the median.
#
# Environment: OYK_BIN; OYK_BENCH_EVO_DIR; OYK_BENCH_EVO_SEEDS
# ("1 2 3 4 5"); OYK_BENCH_WORLD_DB; OYK_BENCH_WORLD_SECS (600);
# OYK_BENCH_WORLD_SEED (1); OYK_BENCH_EVO_PARALLEL (2: Worlds at a time).
set -eu
bin=${OYK_BIN:-build/bin}
here=$(cd "$(dirname "$0")" && pwd)
secs=${OYK_BENCH_WORLD_SECS:-600}
wseed=${OYK_BENCH_WORLD_SEED:-1}
seeds=${OYK_BENCH_EVO_SEEDS:-1 2 3 4 5}
parallel=${OYK_BENCH_EVO_PARALLEL:-2}
tmp=$(mktemp -d "${TMPDIR:-/tmp}/oyk-live.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
dir=${OYK_BENCH_EVO_DIR:-$tmp}
q() { /usr/bin/python3 "$here/../cli/sq.py" "$1" "$2"; }

dbs=""
if [ -n "${OYK_BENCH_WORLD_DB:-}" ]; then
	[ -s "$OYK_BENCH_WORLD_DB" ] || {
		echo "liveliness: no record at '$OYK_BENCH_WORLD_DB'" >&2
		exit 1
	}
	dbs=$OYK_BENCH_WORLD_DB
else
	for s in $seeds; do
		db=$dir/p60-s$s.db
		[ -s "$db" ] || {
			echo "liveliness: no record at '$db' (run persistence.sh with OYK_BENCH_EVO_DIR, or set OYK_BENCH_WORLD_DB)" >&2
			exit 1
		}
		dbs="$dbs $db"
	done
fi

# and every run in one record (merge.py), as a lab's record holds several
set -- $dbs
if [ $# -gt 1 ]; then
	/usr/bin/python3 "$here/merge.py" "$tmp/all-runs.db" "$@" ||
		{ echo "liveliness: merging the records failed" >&2; exit 1; }
	dbs="$dbs $tmp/all-runs.db"
fi
echo "== World liveliness: $secs s (--fast, World seed $wseed) on$(for d in $dbs; do printf ' %s' "$(basename "$d")"; done) =="
i=0
for db in $dbs; do
	i=$((i + 1))
	for mode in shipped reference; do
		# a copy: the World keeps its measures in the record it draws from
		cp "$db" "$tmp/$i.$mode.db"
		echo "$i $mode"
	done
done | xargs -P "$parallel" -L 1 sh -c '
	bin=$1 here=$2 tmp=$3 secs=$4 wseed=$5 i=$6 mode=$7
	if [ "$mode" = shipped ]; then set --; else set -- --no-sustain-filter --stall-window 0; fi
	"$bin/oyk-evolve" --db "$tmp/$i.$mode.db" --resume --quiet >/dev/null 2>&1 || true
	"$bin/oyk-biosphere" --db "$tmp/$i.$mode.db" --seed "$wseed" --fast --duration "$secs" "$@" 2>/dev/null |
		/usr/bin/python3 "$here/liveliness.py" >"$tmp/$i.$mode.out"' sh "$bin" "$here" "$tmp" "$secs" "$wseed" ||
	{ echo "liveliness: a World failed" >&2; exit 1; }

share() { awk '{ for (i = 1; i < NF; i++) if ($i == "share") { s = $(i + 1); sub("%", "", s); print s; exit } }' "$1"; }
i=0
for db in $dbs; do
	i=$((i + 1))
	# evolution's part: a record whose best genome goes less than 1 m in
	# 10 s on average cannot have lively residents, whatever the World does
	best=$(q "$db" "SELECT printf('%.2f m in %g s', max(g.fitness), coalesce(max(s.eval_duration), 15)) FROM genomes g, run_settings s WHERE s.run_id = g.run_id")
	echo "  $(basename "$db") (its best genome: $best)"
	for mode in shipped reference; do
		echo "    $mode: $(head -1 "$tmp/$i.$mode.out")"
		tail -n +2 "$tmp/$i.$mode.out" | sed 's/^/  /' # by the rule that drew each resident
		# (the merged record is reported, not counted: it is the others)
		[ "$db" = "$tmp/all-runs.db" ] || share "$tmp/$i.$mode.out" >>"$tmp/$mode.shares"
	done
done
for mode in shipped reference; do
	sort -n "$tmp/$mode.shares" | awk -v m="$mode" '{ v[NR] = $1 }
	END {
		med = (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2
		printf "windows with >= 1 m in 10 s, %s, over %d records: median %.1f%%, minimum %.1f%%", m, NR, med, v[1]
		if (m == "shipped") {
			for (i = 1; i <= NR; i++) n += v[i] >= 60
			printf " (goal >= 60%%: met on %d of %d records) %s", n, NR, (med >= 60 && v[1] >= 60) ? "met" : "MISSED"
		}
		printf "\n"
	}'
done
