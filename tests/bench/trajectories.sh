#!/bin/bash
# tests/bench/trajectories.sh — what recording trajectories costs, and
# exporting them:
#   1. evaluation with recording at 60 Hz and 500 Hz against plain
#      evaluation, the same genomes interleaved (bench/trajectory; target
#      at 60 Hz: <= 3% slower), and the bytes stored per evaluation;
#   2. oyk-evolve with and without --record-trajectories, interleaved, and
#      the bytes per generation of the record;
#   3. oyk-export --table trajectories of 10,000 evaluations (by default)
#      in each format: rows/s and peak RSS.
# Timing is reported, never fatal; the run fails only when something is
# broken (a tool failing, a row count wrong).
#
# Environment: OYK_BIN, OYK_BENCH (as `make bench` sets them);
# OYK_BENCH_TRAJ_EVALS (10000), OYK_BENCH_ROUNDS (3).
set -eu

bin=${OYK_BIN:-build/bin}
bench=${OYK_BENCH:-build/bench}
n=${OYK_BENCH_TRAJ_EVALS:-10000}
rounds=${OYK_BENCH_ROUNDS:-3}
here=$(cd "$(dirname "$0")" && pwd)
gnutime=/usr/bin/time
python=python3
[ -x /usr/bin/python3 ] && python=/usr/bin/python3

die() {
	echo "bench: $*" >&2
	exit 1
}
for t in "$bin/oyk-evolve" "$bin/oyk-export" "$bench/trajectory"; do
	[ -x "$t" ] || die "$t is missing or not executable (run 'make bench')"
done
tmp=$(mktemp -d "${TMPDIR:-/tmp}/oyk-bench-traj.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
status=0

echo
echo "== trajectories: 1. the cost of recording an evaluation =="
"$bench/trajectory" 30 "$rounds" >"$tmp/t.out" || die "bench/trajectory failed"
sed 's/^/  /' "$tmp/t.out"
slow=$(sed -n 's/.*recorded at  60 Hz *[0-9.]* ms *(\([-+0-9.]*\) %.*/\1/p' "$tmp/t.out")
ok=$(awk -v s="$slow" 'BEGIN { print (s + 0 <= 3) ? "met" : "MISSED" }')
echo "recording at 60 Hz slows evaluation by ${slow}% (target <= 3%) $ok"

echo
echo "== trajectories: 2. oyk-evolve with and without recording =="
t_plain='' t_rec=''
i=0
while [ "$i" -lt "$rounds" ]; do
	rm -f "$tmp/p.db"* "$tmp/r.db"*
	"$gnutime" -f %e -o "$tmp/time" "$bin/oyk-evolve" --db "$tmp/p.db" \
		--seed 3 --generations 4 -j 2 --quiet >/dev/null || die "oyk-evolve failed"
	t_plain=$(awk -v a="$t_plain" -v b="$(tail -n 1 "$tmp/time")" 'BEGIN { print (a == "" || b < a) ? b : a }')
	"$gnutime" -f %e -o "$tmp/time" "$bin/oyk-evolve" --db "$tmp/r.db" \
		--seed 3 --generations 4 -j 2 --quiet --record-trajectories \
		>/dev/null || die "oyk-evolve --record-trajectories failed"
	t_rec=$(awk -v a="$t_rec" -v b="$(tail -n 1 "$tmp/time")" 'BEGIN { print (a == "" || b < a) ? b : a }')
	i=$((i + 1))
done
q() { sqlite3 -readonly "$tmp/r.db" "$1"; }
evals=$(q 'SELECT count(*) FROM trajectories')
echo "  4 generations, 15 s evaluations, -j 2: plain $t_plain s, recording $t_rec s (best of $rounds, interleaved)"
awk -v a="$t_plain" -v b="$t_rec" 'BEGIN { printf "  oyk-evolve slowdown with recording at 60 Hz: %+.1f%%\n", 100 * (b / a - 1) }'
echo "  stored: $evals trajectories, $(q 'SELECT sum(length(data)) / count(*) FROM trajectories') bytes per evaluation," \
	"$(q 'SELECT sum(length(data)) / count(DISTINCT generation) FROM trajectories WHERE generation > 0') bytes per generation of 15 evaluations," \
	"$(q 'SELECT sum(n_samples) FROM trajectories') samples"

echo
echo "== trajectories: 3. oyk-export --table trajectories of $n evaluations =="
start=$(date +%s)
got=$("$python" "$here/grow_trajectories.py" "$tmp/r.db" "$n") || die "growing the record failed"
samples=$(q 'SELECT sum(n_samples) FROM trajectories')
echo "  record: $got trajectories, $samples samples, $(du -m "$tmp/r.db" | cut -f1) MB, made in $(($(date +%s) - start)) s"
cat "$tmp/r.db" >/dev/null
for f in jsonl csv parquet; do
	# to a pipe: counted (bytes, and lines of the JSON Lines), never kept
	"$gnutime" -f '%e %M' -o "$tmp/time" "$bin/oyk-export" --db "$tmp/r.db" \
		--table trajectories --format "$f" |
		tee >(wc -l >"$tmp/lines.$f") | wc -c >"$tmp/bytes" ||
		die "oyk-export $f failed"
	set -- $(tail -n 1 "$tmp/time")
	awk -v r="$samples" -v s="$1" -v k="$2" -v f="$f" -v b="$(cat "$tmp/bytes")" 'BEGIN {
		printf "  %-8s %9.0f rows/s (%d rows in %.1f s, %.0f MB), peak RSS %.1f MB\n",
			f, r / s, r, s, b / 1048576, k / 1024 }'
done
sleep 1 # the line counts' subshells
[ "$(cat "$tmp/lines.jsonl")" -eq "$samples" ] || { echo "ERROR: jsonl: $(cat "$tmp/lines.jsonl") rows, not $samples" >&2; status=1; }
exit "$status"
