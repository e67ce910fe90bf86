#!/bin/sh
# oyk-evolve benchmarks, figures side by side in one run (never pass/fail
# on timing):
#  1. overhead per generation (selection, mutation, JSON, SQLite) as a
#     share of evaluation time: the run's wall time against oyk-eval -j 1
#     over exactly the genomes the run evaluated (target <= 3%);
#  2. generations/s with -j 2 over -j 1 (target >= 1.8x);
#  3. with OYK_BENCH_QUALITY=1, the best fitness after 200 generations for
#     seeds 1, 2, 3 (the reference's baselines: random 0-0.5 m, early gaits
#     1-2 m, tuned lineages 4-5 m); minutes of work, so off by default.
set -eu
bin=${OYK_BIN:-build/bin}
gens=${OYK_BENCH_GENERATIONS:-20}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT INT TERM
for t in oyk-evolve oyk-eval; do
	[ -x "$bin/$t" ] || { echo "bench: $bin/$t is missing (make first)" >&2; exit 1; }
done
now() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", b - a }'; }
q() { /usr/bin/python3 "$(dirname "$0")/../cli/sq.py" "$1" "$2"; }

echo "== oyk-evolve: overhead and scaling, $gens generations, seed 1 =="
best1="" best2="" beste=""
for r in 1 2 3; do
	rm -f "$tmp"/j*.db*
	t0=$(now); "$bin/oyk-evolve" --db "$tmp/j1.db" --seed 1 --generations "$gens" -j 1 --quiet >/dev/null; t1=$(now)
	"$bin/oyk-evolve" --db "$tmp/j2.db" --seed 1 --generations "$gens" -j 2 --quiet >/dev/null; t2=$(now)
	q "$tmp/j1.db" 'SELECT genome_json FROM genomes ORDER BY rowid' >"$tmp/all"
	t3=$(now); "$bin/oyk-eval" -j 1 <"$tmp/all" >/dev/null; t4=$(now)
	a=$(secs "$t0" "$t1") b=$(secs "$t1" "$t2") e=$(secs "$t3" "$t4")
	echo "  round $r: evolve -j 1 $a s, evolve -j 2 $b s, oyk-eval -j 1 over its $(wc -l <"$tmp/all" | tr -d ' ') genomes $e s"
	best1=$(awk -v x="$a" -v y="$best1" 'BEGIN { print (y == "" || x < y) ? x : y }')
	best2=$(awk -v x="$b" -v y="$best2" 'BEGIN { print (y == "" || x < y) ? x : y }')
	beste=$(awk -v x="$e" -v y="$beste" 'BEGIN { print (y == "" || x < y) ? x : y }')
done
awk -v a="$best1" -v e="$beste" 'BEGIN {
	o = (a - e) / e * 100
	printf "evolve overhead per generation vs evaluation: %.1f%% (target <= 3%%) %s\n", o, (o <= 3) ? "met" : "MISSED" }'
awk -v a="$best1" -v b="$best2" -v g="$gens" 'BEGIN {
	printf "  generations/s: -j 1 %.2f, -j 2 %.2f\n", g / a, g / b
	printf "evolve -j2 over -j1: %.2fx (target >= 1.8x) %s\n", a / b, (a / b >= 1.8) ? "met" : "MISSED" }'

if [ "${OYK_BENCH_QUALITY:-0}" = 1 ]; then
	echo
	echo "== oyk-evolve: best fitness after 200 generations (report only) =="
	for s in 1 2 3; do
		t0=$(now)
		"$bin/oyk-evolve" --db "$tmp/q$s.db" --seed "$s" --generations 200 -j 2 --quiet >/dev/null
		t1=$(now)
		echo "  seed $s: best $(q "$tmp/q$s.db" 'SELECT max(best_fitness) FROM generations') m" \
			"(at gen 50: $(q "$tmp/q$s.db" 'SELECT best_fitness FROM generations WHERE generation = 49') m," \
			"gen 100: $(q "$tmp/q$s.db" 'SELECT best_fitness FROM generations WHERE generation = 99') m)," \
			"$(secs "$t0" "$t1") s"
	done
fi
