#!/bin/sh
# tests/bench/export.sh — oyk-export on a record of 200,000 genomes (by
# default): rows/s and peak RSS for each format (target: peak RSS <= 64
# MB whatever the size), and the JSON Lines export against `sqlite3
# -json` on the same query, in the same run, interleaved, best of
# ROUNDS (target: not slower).
#
# Timing is reported, never fatal; the run fails only when something is
# broken (a tool failing, a row count wrong).
#
# Environment: OYK_BIN (oyk-* tools, as `make bench` sets it);
# OYK_BENCH_EXPORT_GENOMES (200000), OYK_BENCH_ROUNDS (3). About 5.5 kB
# of disk per genome in TMPDIR, twice (the record and one export).
set -eu

bin=${OYK_BIN:-build/bin}
n=${OYK_BENCH_EXPORT_GENOMES:-200000}
rounds=${OYK_BENCH_ROUNDS:-3}
here=$(cd "$(dirname "$0")" && pwd)
gnutime=/usr/bin/time

die() {
	echo "bench: $*" >&2
	exit 1
}
for t in "$bin/oyk-evolve" "$bin/oyk-export"; do
	[ -x "$t" ] || die "$t is missing or not executable (run 'make')"
done
command -v sqlite3 >/dev/null 2>&1 || die "sqlite3 is missing (make deps)"
python=python3
[ -x /usr/bin/python3 ] && python=/usr/bin/python3

tmp=$(mktemp -d "${TMPDIR:-/tmp}/oyk-bench-export.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
status=0

echo
echo "== oyk-export: a record of $n genomes =="
db=$tmp/oykos.db
start=$(date +%s)
"$bin/oyk-evolve" --db "$db" --seed 1 --generations 2 --duration 0.5 \
	--quiet -j 1 >/dev/null || die "oyk-evolve failed making the record"
genomes=$("$python" "$here/make_record.py" "$db" "$n") ||
	die "making the record failed"
echo "  record: $genomes genomes, $(du -m "$db" | cut -f1) MB, made in" \
	"$(($(date +%s) - start)) s"

# $1 label, then the command; output to $tmp/out; prints "SECONDS KB"
measure() {
	label=$1
	shift
	"$gnutime" -f '%e %M' -o "$tmp/time" "$@" >"$tmp/out" ||
		die "$label failed"
	tail -n 1 "$tmp/time"
}

# warm the page cache, so every side reads it from memory
cat "$db" >/dev/null

for f in jsonl csv parquet; do
	best=''
	peak=0
	i=0
	while [ "$i" -lt "$rounds" ]; do
		set -- $(measure "oyk-export $f" "$bin/oyk-export" --db "$db" \
			--table genomes --format "$f")
		best=$(awk -v a="$best" -v b="$1" 'BEGIN { print (a == "" || b < a) ? b : a }')
		[ "$2" -gt "$peak" ] && peak=$2
		i=$((i + 1))
	done
	case $f in
	jsonl) rows=$(wc -l <"$tmp/out") ;;
	csv) rows=$(($("$python" -c 'import csv, sys
print(sum(1 for _ in csv.reader(open(sys.argv[1], newline=""))))' "$tmp/out") - 1)) ;;
	parquet) rows=$genomes ;;
	esac
	[ "$rows" -eq "$genomes" ] || { echo "ERROR: $f: $rows rows, not $genomes" >&2; status=1; }
	mb=$(awk -v k="$peak" 'BEGIN { printf "%.1f", k / 1024 }')
	size=$(du -m "$tmp/out" | cut -f1)
	awk -v r="$rows" -v s="$best" -v m="$mb" -v f="$f" -v z="$size" 'BEGIN {
		printf "  %-8s %8.0f rows/s (%d rows in %.2f s, %d MB), peak RSS %s MB\n",
			f, r / s, r, s, z, m }'
	ok=$(awk -v m="$mb" 'BEGIN { print (m <= 64) ? "met" : "MISSED" }')
	echo "export $f peak RSS: $mb MB (target <= 64 MB) $ok"
done

# the same rows and columns from sqlite3 -json (genome_json as a string,
# where oyk-export inlines it as an object: the same bytes plus quoting)
query="SELECT g.id, g.run_id, g.parent_id, g.generation, g.fitness,
 g.n_segments, g.n_joints, g.created_at, l.label AS lineage, g.genome_json
 FROM genomes g JOIN lineage l ON l.genome_id = g.id ORDER BY g.rowid"
t_oyk='' t_sql=''
i=0
while [ "$i" -lt "$rounds" ]; do
	set -- $(measure "sqlite3 -json" sqlite3 -readonly -json "$db" "$query")
	t_sql=$(awk -v a="$t_sql" -v b="$1" 'BEGIN { print (a == "" || b < a) ? b : a }')
	set -- $(measure "oyk-export jsonl" "$bin/oyk-export" --db "$db" --table genomes)
	t_oyk=$(awk -v a="$t_oyk" -v b="$1" 'BEGIN { print (a == "" || b < a) ? b : a }')
	i=$((i + 1))
done
ratio=$(awk -v a="$t_sql" -v b="$t_oyk" 'BEGIN { printf "%.2f", a / b }')
echo "  sqlite3 -json: $t_sql s; oyk-export jsonl: $t_oyk s (best of $rounds, interleaved)"
ok=$(awk -v r="$ratio" 'BEGIN { print (r >= 1.0) ? "met" : "MISSED" }')
echo "export jsonl speed over sqlite3 -json: ${ratio}x (target >= 1.0x, not slower) $ok"
exit "$status"
