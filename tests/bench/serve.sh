#!/bin/sh
# tests/bench/serve.sh — the live site under load: oyk-serve on a record
# of a million genomes, with evolution paused (so nothing writes during
# the measurement).
#
# Targets: REST answers in p99 <= 10 ms whatever the size of the record
# (GET /api/stats and /api/lineage, sequential, over one keep-alive
# connection); every World viewer gets >= 55 frames/s with 200 viewers
# and one stalled client connected. Also reported: the first /api/stats
# (it counts the whole record once), the server's CPU and RSS idle and
# under load, and what its children use.
#
# Timing is reported, never fatal. The run fails only when something is
# broken: a tool missing or failing, a wrong answer, a viewer closed or
# refused, a World frame not of §9's shape, the server dying or not
# stopping cleanly.
#
# Needs node (>= 18) with tests/node_modules (cd tests && npm ci), python3
# with its sqlite3 module, and about 5.5 kB of disk per genome in TMPDIR
# (5.5 GB for the default million; the record is removed afterwards).
#
# Environment: OYK_BIN (oyk-* tools, as `make bench` sets it);
# OYK_BENCH_GENOMES (genomes in the record, default 1000000),
# OYK_BENCH_REQUESTS (requests per endpoint, 2000), OYK_BENCH_CLIENTS
# (WebSocket viewers, 200), OYK_BENCH_LOAD_SECS (seconds of load, 30),
# OYK_BENCH_PORT (default: a free port).
set -eu

bin=${OYK_BIN:-build/bin}
n=${OYK_BENCH_GENOMES:-1000000}
requests=${OYK_BENCH_REQUESTS:-2000}
clients=${OYK_BENCH_CLIENTS:-200}
load_secs=${OYK_BENCH_LOAD_SECS:-30}
here=$(cd "$(dirname "$0")" && pwd)
tests=$(dirname "$here")
web=$(dirname "$tests")/web

die() {
	echo "bench: $*" >&2
	exit 1
}

for t in "$bin/oyk-evolve" "$bin/oyk-serve" "$bin/oyk-biosphere" \
	"$bin/oyk-eval"; do
	[ -x "$t" ] || die "$t is missing or not executable (run 'make')"
done
command -v node >/dev/null 2>&1 || die "node is missing (Node.js 18 or later)"
[ -f "$tests/node_modules/ws/package.json" ] ||
	die "the 'ws' package is missing: run 'npm ci' in $tests"
python=python3
[ -x /usr/bin/python3 ] && python=/usr/bin/python3
"$python" -c 'import sqlite3' 2>/dev/null ||
	die "$python with its sqlite3 module is needed to make the record"
[ -f "$web/index.html" ] || die "no pages in $web"

tmp=$(mktemp -d "${TMPDIR:-/tmp}/oyk-bench-serve.XXXXXX")
pid=''
# shellcheck disable=SC2317 # called by the trap
cleanup() {
	if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
		kill -TERM "$pid" 2>/dev/null || :
		wait "$pid" 2>/dev/null || :
	fi
	rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

status=0
fail() {
	echo "ERROR: $*" >&2
	status=1
}

need_kb=$((n * 6 + 100000))
free_kb=$(df -Pk "$tmp" | awk 'NR == 2 { print $4 }')
[ "$free_kb" -ge "$need_kb" ] ||
	die "$((need_kb / 1024)) MB of disk needed in $tmp, $((free_kb / 1024)) MB free"

echo
echo "== oyk-serve: REST latency and $clients viewers on a record of $n genomes =="

# ---- the record: a small real one, its genomes replicated ----

db=$tmp/oykos.db
start=$(date +%s)
"$bin/oyk-evolve" --db "$db" --seed 1 --generations 2 --duration 0.5 \
	--quiet -j 1 >/dev/null || die "oyk-evolve failed making the record"
# copies of its genomes, in their lineages (tests/bench/make_record.py)
genomes=$("$python" "$here/make_record.py" "$db" "$n") || die "making the record failed"
echo "  record: $genomes genomes, $(du -m "$db" | cut -f1) MB, made in" \
	"$(($(date +%s) - start)) s"

# ---- the server, paused ----

echo paused >"$db.paused"
port=${OYK_BENCH_PORT:-$(node -e '
const s = require("net").createServer().listen(0, "127.0.0.1", () => {
	console.log(s.address().port); s.close(); });')}
# --idle-timeout 10: the stalled client is let go of within the load;
# --rest-rate 0: the server is measured, not its share per client
"$bin/oyk-serve" --db "$db" --port "$port" --jobs 1 --web "$web" \
	--idle-timeout 10 --rest-rate 0 2>"$tmp/serve.log" &
pid=$!

# until the World has its residents (the first draws read the record)
start=$(date +%s)
node --input-type=module - "$port" <<'EOF' || { cat "$tmp/serve.log" >&2; die "oyk-serve did not come up"; }
import http from 'node:http';
const port = Number(process.argv[2]), until = Date.now() + 60000;
const get = (p) => new Promise((ok, no) => http.get(
	{ host: '127.0.0.1', port, path: p }, (r) => {
		let b = '';
		r.on('data', (d) => b += d);
		r.on('end', () => ok({ status: r.statusCode, body: b }));
	}).on('error', no));
for (;;) {
	try {
		const r = await get('/api/biosphere');
		if (r.status === 200 && JSON.parse(r.body).residents_count === 10)
			process.exit(0);
	} catch {
		// not listening yet
	}
	if (Date.now() > until)
		process.exit(1);
	await new Promise((r) => setTimeout(r, 200));
}
EOF
echo "  oyk-serve up on port $port, the World's 10 residents in" \
	"$(($(date +%s) - start)) s"

# CPU seconds (user + system) the server has used, from /proc
ticks() {
	awk '{ sub(/.*\) /, ""); print $12 + $13 }' "/proc/$pid/stat"
}
rss() {
	awk '/^VmRSS:/ { print $2 }' "/proc/$pid/status"
}
hz=$(getconf CLK_TCK 2>/dev/null || echo 100)

# ---- REST latency ----

node --input-type=module - "$port" "$requests" "$n" >"$tmp/latency" <<'EOF' || { cat "$tmp/latency"; fail "REST answers were wrong"; }
import http from 'node:http';
const [port, n, want] = process.argv.slice(2).map(Number);
const agent = new http.Agent({ keepAlive: true, maxSockets: 1 });
const sockets = new Set();
function get(path) {
	return new Promise((ok, no) => {
		const t = process.hrtime.bigint();
		const req = http.get({ host: '127.0.0.1', port, path, agent },
			(r) => {
				const parts = [];
				r.on('data', (d) => parts.push(d));
				r.on('end', () => ok({ status: r.statusCode,
					body: Buffer.concat(parts).toString(),
					ms: Number(process.hrtime.bigint() - t) / 1e6 }));
			});
		req.on('socket', (s) => sockets.add(s));
		req.on('error', no);
	});
}
const check = {
	'/api/stats': (j) => j.morphologies_catalogued >= want &&
		j.residents_count === 10 && j.biosphere_active === true,
	'/api/lineage': (j) => j.run_id === 1 && j.genomes.length === 10,
};
const paths = Object.keys(check), ms = {}, first = {};
let bad = 0;
for (const p of paths)
	ms[p] = [];
for (let i = -1; i < n; i++) {
	for (const p of paths) {
		const r = await get(p);
		let ok = r.status === 200;
		try {
			ok = ok && check[p](JSON.parse(r.body));
		} catch {
			ok = false;
		}
		if (!ok && bad++ < 3)
			console.log(`  wrong answer to GET ${p}: ${r.status} ` +
				r.body.slice(0, 200));
		if (i < 0)
			first[p] = r.ms; // the first: counts the record once
		else
			ms[p].push(r.ms);
	}
}
const q = (a, f) => a[Math.min(a.length - 1, Math.ceil(f * a.length) - 1)];
for (const p of paths) {
	const a = ms[p].sort((x, y) => x - y);
	const [p50, p95, p99] = [0.5, 0.95, 0.99].map((f) => q(a, f));
	console.log(`  GET ${p}: first ${first[p].toFixed(1)} ms; ${n} ` +
		`after it: p50 ${p50.toFixed(2)} ms, p95 ${p95.toFixed(2)} ms, ` +
		`p99 ${p99.toFixed(2)} ms, max ${a[a.length - 1].toFixed(2)} ms`);
	console.log(`RESULT ${p} p99=${p99.toFixed(3)}`);
}
console.log(`  ${2 * (n + 1)} requests over ${sockets.size} connection(s)`);
agent.destroy();
process.exit(bad ? 1 : 0);
EOF
grep -v '^RESULT' "$tmp/latency"
for p in /api/stats /api/lineage; do
	p99=$(sed -n "s|^RESULT $p p99=||p" "$tmp/latency")
	[ -n "$p99" ] || continue
	echo "serve GET $p p99: $p99 ms (target <= 10 ms)" \
		"$(awk -v x="$p99" 'BEGIN { print (x + 0 <= 10) ? "met" : "MISSED" }')"
done

# ---- one World viewer: §9's shape ----

node "$tests/serve/world-client.mjs" --port "$port" --seconds 3 \
	--residents 10 >"$tmp/world" || fail "the World stream is wrong: $(cat "$tmp/world")"
# shellcheck disable=SC2016 # JavaScript, not shell
node -e 'const s = JSON.parse(require("fs").readFileSync(process.argv[1]));
console.log(`  one World viewer: ${s.fps} frames/s, ${s.residents_last}` +
	` residents, frames of §9 shape: ${s.shape_ok}, ` +
	`${Math.round(s.bytes / Math.max(1, s.frames) / 1024 * 10) / 10} kB a frame`)' \
	"$tmp/world" 2>/dev/null || :

# ---- the server idle, then under load ----

a=$(ticks)
sleep 5
b=$(ticks)
idle=$(awk -v a="$a" -v b="$b" -v hz="$hz" 'BEGIN { printf "%.1f", 100 * (b - a) / hz / 5 }')
echo "  oyk-serve idle (no viewers): $idle% of a CPU, RSS $(($(rss) / 1024)) MB"

echo "  $clients viewers (half on /stream, half on /biosphere/stream) and" \
	"one stalled client for $load_secs s ..."
lrc=0
node "$tests/serve/load.mjs" --port "$port" --clients "$clients" \
	--seconds "$load_secs" --pid "$pid" >"$tmp/load" || lrc=$?
[ -s "$tmp/load" ] || die "load.mjs failed (exit $lrc)"
node - "$tmp/load" <<'EOF' || fail "under load: $(cat "$tmp/load")"
const s = JSON.parse(require('fs').readFileSync(process.argv[2]));
const f = (x) => x === null ? '-' : x;
for (const [name, w] of [['World', s.world], ['Lab', s.lab]])
	console.log(`  ${name}: ${w.clients} viewers, frames/s min ` +
		`${f(w.fps_min)} median ${f(w.fps_median)} max ${f(w.fps_max)}, ` +
		`longest gap ${f(w.longest_gap_ms)} ms, ${w.events} events ` +
		`(${w.event_types.join(', ') || 'none'}), ${w.closed} closed, ` +
		`${w.never_opened} refused`);
const st = s.stalled;
console.log(`  stalled client: handshake ${st.handshake ? 'ok' : 'FAILED'}; ` +
	`${Math.round((st.bytes || 0) / 1024)} kB (${st.messages} messages) ` +
	`had piled up for it; ` + (st.close ? `closed by the server (` +
	`${st.close.code} ${st.close.reason})` : st.server_hung_up
	? 'the server hung up' : 'still open'));
const sv = s.server;
console.log(`  oyk-serve: ${sv.cpu_pct}% of a CPU (busiest second ` +
	`${sv.cpu_pct_max_1s}%), RSS ${Math.round(sv.rss_kb / 1024)} MB ` +
	`(max ${Math.round(sv.rss_kb_max / 1024)} MB)`);
for (const c of s.children)
	console.log(`    child ${c.name}: ${c.cpu_pct}% of a CPU, RSS ` +
		`${Math.round(c.rss_kb / 1024)} MB`);
console.log(`    (the load client itself: ${s.load_client.cpu_pct}% of a CPU)`);
const minFps = s.world.fps_min ?? 0;
console.log(`serve World frames/s, slowest of ${s.world.clients} viewers: ` +
	`${minFps} (target >= ${s.min_world_fps}) ` +
	(minFps >= s.min_world_fps ? 'met' : 'MISSED'));
// broken, not slow: a viewer closed or refused, the stalled client
// refused, the server gone
const broken = s.world.closed + s.lab.closed + s.world.never_opened +
	s.lab.never_opened > 0 || !st.handshake || !sv;
process.exit(broken ? 1 : 0);
EOF

# ---- still answering, then a clean stop ----

kill -0 "$pid" 2>/dev/null || { cat "$tmp/serve.log" >&2; die "oyk-serve died under load"; }
node "$tests/serve/world-client.mjs" --port "$port" --seconds 1 \
	--residents 10 >/dev/null || fail "the World stream is wrong after the load"
kids=$(cat /proc/"$pid"/task/*/children 2>/dev/null || :)
kill -TERM "$pid"
src=0
wait "$pid" || src=$?
pid=''
[ "$src" -eq 0 ] || fail "oyk-serve exited with $src on SIGTERM"
for k in $kids; do
	if kill -0 "$k" 2>/dev/null; then
		fail "child $k ($(cat /proc/"$k"/comm 2>/dev/null)) outlived oyk-serve"
		kill -KILL "$k" 2>/dev/null || :
	fi
done
if grep -q . "$tmp/serve.log"; then
	grep -v '^oyk-serve: \(serving\|stopping\)' "$tmp/serve.log" |
		sed 's/^/  log: /' | head -n 20
fi
exit "$status"
