#!/bin/sh
# tests/bench/rest.sh — heavy REST traffic must not slow the streams.
# Report only.
#
# oyk-serve on a record of OYK_BENCH_GENOMES (default 1000000) genomes,
# evolution paused, the share per client off (--rest-rate 0), twice:
# with the answers made on the service thread (--readers 0, as before)
# and by reader threads (--readers 2). For each endpoint — a first
# dataset page, a deep one (a cursor near the end), /api/lineage and
# /api/genome/ID — tests/bench/restload.mjs runs OYK_BENCH_CONNS (64)
# keep-alive connections for OYK_BENCH_SECS (10) s while wsload holds
# 100 World and 50 Lab viewers and 4 sampled World viewers time their
# frames. Goal (the issue's): every viewer >= 55 frames/s, the longest
# gap <= 100 ms. Also: dataset page p99 on the record as it is (flat
# with the record's size is what keyset pages give; run with
# OYK_BENCH_GENOMES=10000, 100000, 1000000 to compare).
set -eu
bin=${OYK_BIN:-build/bin}
bench=${OYK_BENCH:-$bin/../bench}
here=$(cd "$(dirname "$0")" && pwd)
n=${OYK_BENCH_GENOMES:-1000000}
conns=${OYK_BENCH_CONNS:-64}
secs=${OYK_BENCH_SECS:-10}
web=$bin/../web
die() { echo "rest: $*" >&2; exit 1; }
for t in "$bin/oyk-serve" "$bin/oyk-evolve" "$bench/wsload"; do
	[ -x "$t" ] || die "$t is not built"
done
[ -d "$here/../node_modules/ws" ] || die "tests/node_modules is missing (make tests/node_modules/.package-lock.json)"
tmp=$(mktemp -d "${TMPDIR:-/tmp}/oyk-rest.XXXXXX")
pid=
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; wait 2>/dev/null; rm -rf "$tmp"' EXIT
db=$tmp/oykos.db
"$bin/oyk-evolve" --db "$db" --seed 1 --generations 3 --duration 0.5 \
	--quiet -j 1 >/dev/null || die "oyk-evolve failed making the record"
genomes=$(/usr/bin/python3 "$here/make_record.py" "$db" "$n") || die "making the record failed"
echo paused >"$db.paused"
last=$(sqlite3 "$db" "SELECT max(rowid) - 200 FROM genomes" 2>/dev/null ||
	/usr/bin/python3 -c "import sqlite3,sys; print(sqlite3.connect(sys.argv[1]).execute('SELECT max(rowid) - 200 FROM genomes').fetchone()[0])" "$db")
id=$(/usr/bin/python3 -c "import sqlite3,sys; print(sqlite3.connect(sys.argv[1]).execute('SELECT id FROM genomes ORDER BY rowid DESC LIMIT 1').fetchone()[0])" "$db")
echo "== REST beside the streams: $genomes genomes, $conns connections x $secs s per endpoint =="
port=$((20000 + $$ % 20000))
for readers in 0 2; do
	"$bin/oyk-serve" --db "$db" --port "$port" --jobs 1 --web "$web" \
		--rest-rate 0 --readers "$readers" --idle-timeout 10 \
		2>"$tmp/serve.log" &
	pid=$!
	i=0
	until curl -sf "http://127.0.0.1:$port/api/biosphere" 2>/dev/null |
		grep -q '"residents_count":10'; do
		i=$((i + 1))
		[ "$i" -lt 600 ] || die "oyk-serve did not come up: $(cat "$tmp/serve.log")"
		sleep 0.2
	done
	curl -sf "http://127.0.0.1:$port/api/stats" >/dev/null # the first count
	for path in "/api/dataset/genomes?limit=100" \
		"/api/dataset/genomes?limit=100&cursor=$last" \
		/api/lineage "/api/genome/$id"; do
		"$bench/wsload" --port "$port" --world 100 --lab 50 \
			--seconds "$((secs + 1))" --warmup 1 --format compact >"$tmp/ws" &
		wl=$!
		node "$here/restload.mjs" "$port" "$path" "$conns" "$secs" 4 >"$tmp/rest"
		wait "$wl" || true
		/usr/bin/python3 - "$readers" "$tmp/rest" "$tmp/ws" <<'PY'
import json, sys
r = json.load(open(sys.argv[2]))
try:
    w = json.loads(open(sys.argv[3]).read().strip().splitlines()[-1])
    mins = [w[s]["fps_min"] for s in ("world", "lab") if s in w]
except Exception as e:
    mins = [f"wsload: {e}"]
p = r["path"] if len(r["path"]) < 40 else r["path"][:37] + "..."
print(f"  readers {sys.argv[1]}: {p:40s} {r['rps']:6d} req/s  p50 {r['p50_ms']:.1f} "
      f"p99 {r['p99_ms']:.1f} ms  not-200 {r['not_200']}  sampled viewers: "
      f"min {r['viewer_fps_min']:.1f} frames/s, longest gap {r['viewer_gap_max_ms']:.0f} ms; "
      f"wsload min frames/s {mins}")
PY
	done
	kill "$pid"
	wait "$pid" 2>/dev/null || true
	pid=
done
