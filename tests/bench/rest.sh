#!/bin/sh
# tests/bench/rest.sh — heavy REST traffic must not slow the streams.
# Report only.
#
# 1. oyk-serve on a record of OYK_BENCH_GENOMES (default 1000000) genomes,
#    evolution paused, the share per client off (--rest-rate 0), twice:
#    with the answers made on the service thread (--readers 0, as before)
#    and by reader threads (--readers 2). For each endpoint — a first
#    dataset page, a deep one (a cursor near the end), /api/lineage and
#    /api/genome/ID — wrk (Debian's package; tests/bench/restload.mjs
#    when it is not installed) runs OYK_BENCH_CONNS (64) keep-alive
#    connections for OYK_BENCH_SECS (30) s while wsload holds 100 World
#    and 50 Lab viewers and 4 sampled World viewers (restload.mjs) time
#    the gaps between their frames. Goal: every viewer >= 55 frames/s,
#    the longest gap <= 100 ms.
# 2. Dataset page latency by the record's size: for each of
#    OYK_BENCH_SIZES (10000 100000 1000000) genomes, one keep-alive
#    client asks 1200 pages one after another, warmed (first pages, and
#    deep ones at cursors spread over the record), tests/bench/pages.py;
#    p50/p99 per size and the ratio of the largest p99 to the smallest.
#    Goal: flat within 2x.
# OYK_BENCH_SECS=0 skips part 1.
set -eu
bin=${OYK_BIN:-build/bin}
bench=${OYK_BENCH:-$bin/../bench}
here=$(cd "$(dirname "$0")" && pwd)
n=${OYK_BENCH_GENOMES:-1000000}
conns=${OYK_BENCH_CONNS:-64}
secs=${OYK_BENCH_SECS:-30}
sizes=${OYK_BENCH_SIZES:-10000 100000 1000000}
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
cp "$db" "$tmp/base.db"
genomes=$(/usr/bin/python3 "$here/make_record.py" "$db" "$n") || die "making the record failed"
echo paused >"$db.paused"
last=$(sqlite3 "$db" "SELECT max(rowid) - 200 FROM genomes" 2>/dev/null ||
	/usr/bin/python3 -c "import sqlite3,sys; print(sqlite3.connect(sys.argv[1]).execute('SELECT max(rowid) - 200 FROM genomes').fetchone()[0])" "$db")
id=$(/usr/bin/python3 -c "import sqlite3,sys; print(sqlite3.connect(sys.argv[1]).execute('SELECT id FROM genomes ORDER BY rowid DESC LIMIT 1').fetchone()[0])" "$db")
if command -v wrk >/dev/null 2>&1; then load=wrk; else load=restload.mjs; fi
echo "== REST beside the streams: $genomes genomes, $conns connections x $secs s per endpoint ($load) =="
port=$((20000 + $$ % 20000))
[ "$secs" -gt 0 ] || echo "  (skipped: OYK_BENCH_SECS=0)"
for readers in 0 2; do
	[ "$secs" -gt 0 ] || break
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
		if [ "$load" = wrk ]; then
			# the sampled viewers alone, beside wrk's load
			node "$here/restload.mjs" "$port" "$path" 0 "$secs" 4 >"$tmp/rest" &
			rl=$!
			sleep 1.5 # (as the viewers settle)
			wrk -t 2 -c "$conns" -d "${secs}s" --latency \
				"http://127.0.0.1:$port$path" >"$tmp/wrk" 2>&1 || true
			wait "$rl" || true
		else
			node "$here/restload.mjs" "$port" "$path" "$conns" "$secs" 4 >"$tmp/rest"
			: >"$tmp/wrk"
		fi
		wait "$wl" || true
		/usr/bin/python3 - "$readers" "$tmp/rest" "$tmp/ws" "$tmp/wrk" <<'PY'
import json, re, sys
r = json.load(open(sys.argv[2]))
w = open(sys.argv[4]).read()
if w:  # wrk's report
    def ms(v, u):
        return float(v) * {"us": 1e-3, "ms": 1.0, "s": 1e3}[u]
    lat = dict((p, ms(v, u)) for p, v, u in re.findall(r"^\s+(50|99)%\s+([\d.]+)(us|ms|s)\s*$", w, re.M))
    rps = re.search(r"Requests/sec:\s+([\d.]+)", w)
    non = re.search(r"Non-2xx or 3xx responses:\s+(\d+)", w)
    if not rps or "50" not in lat:
        sys.exit("wrk said: " + w[-300:])
    r.update(rps=int(float(rps.group(1))), p50_ms=lat["50"], p99_ms=lat.get("99", float("nan")),
             not_200=int(non.group(1)) if non else 0)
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

echo "== dataset page latency by the record's size (one client, 1200 pages, --readers 2) =="
: >"$tmp/sizes"
for size in $sizes; do
	cp "$tmp/base.db" "$tmp/s.db"
	got=$(/usr/bin/python3 "$here/make_record.py" "$tmp/s.db" "$size") || die "making the record failed"
	echo paused >"$tmp/s.db.paused"
	"$bin/oyk-serve" --db "$tmp/s.db" --port "$port" --jobs 1 --web "$web" \
		--rest-rate 0 --idle-timeout 10 2>"$tmp/serve.log" &
	pid=$!
	i=0
	until curl -sf "http://127.0.0.1:$port/api/stats" >/dev/null 2>&1; do
		i=$((i + 1))
		[ "$i" -lt 600 ] || die "oyk-serve did not come up: $(cat "$tmp/serve.log")"
		sleep 0.2
	done
	/usr/bin/python3 "$here/pages.py" "$port" "$tmp/s.db" "$got" | tee -a "$tmp/sizes"
	kill "$pid"
	wait "$pid" 2>/dev/null || true
	pid=
	rm -f "$tmp/s.db" "$tmp/s.db-wal" "$tmp/s.db-shm"
done
/usr/bin/python3 - "$tmp/sizes" <<'PY'
import re, sys
p99 = [float(x) for x in re.findall(r"all p99 ([\d.]+)", open(sys.argv[1]).read())]
if p99:
    ratio = max(p99) / min(p99)
    print(f"  largest p99 / smallest: {ratio:.2f} (goal: within 2x) -> {'met' if ratio <= 2 else 'MISSED'}")
PY
