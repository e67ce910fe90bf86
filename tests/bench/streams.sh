#!/bin/sh
# tests/bench/streams.sh — the streams at scale: 1,000 viewers (700 on
# /biosphere/stream, 300 on /stream) for 60 s against one oyk-serve, in
# today's encoding (§9 JSON, no compression: what every client got before
# issue 17) and in the pages' (?format=compact, offering permessage-deflate
# as a browser does), side by side in the same run on the same server;
# then one viewer of each form for the bytes a World viewer costs, and
# 100 §9 viewers with compression for what per-client compression costs.
#
# Targets (reported, never fatal): oyk-serve <= 1 core with 1,000
# viewers; every fast client >= 55 frames/s; a World viewer <= 60 kB/s
# with compression and <= 200 kB/s without; a stalled client harms
# nobody. Fails only when something is broken (a tool missing or failing,
# a viewer refused or closed, a checked message wrong).
#
# Environment: OYK_BIN (oyk-*), OYK_BENCH (wsload), as `make bench` sets
# them; OYK_BENCH_VIEWERS_SECS (60), OYK_BENCH_WORLD (700), OYK_BENCH_LAB
# (300).
set -eu

bin=${OYK_BIN:-build/bin}
bench=${OYK_BENCH:-build/bench}
secs=${OYK_BENCH_VIEWERS_SECS:-60}
nworld=${OYK_BENCH_WORLD:-700}
nlab=${OYK_BENCH_LAB:-300}
here=$(cd "$(dirname "$0")" && pwd)
web=$(dirname "$(dirname "$here")")/web

die() {
	echo "bench: $*" >&2
	exit 1
}
for t in "$bin/oyk-serve" "$bin/oyk-evolve" "$bench/wsload"; do
	[ -x "$t" ] || die "$t is missing (run 'make bench')"
done
# a descriptor per viewer, for the server and the load generator
need=$((nworld + nlab + 200))
[ "$(ulimit -n)" = unlimited ] || [ "$(ulimit -n)" -ge "$need" ] ||
	ulimit -n "$need" 2>/dev/null ||
	die "$need file descriptors needed (ulimit -n is $(ulimit -n), hard $(ulimit -Hn))"

tmp=$(mktemp -d "${TMPDIR:-/tmp}/oyk-bench-streams.XXXXXX")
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

echo
echo "== streams: $((nworld + nlab)) viewers ($nworld World, $nlab Lab)" \
	"for $secs s, today's encoding and the compact one =="

db=$tmp/oykos.db
"$bin/oyk-evolve" --db "$db" --seed 1 --generations 2 --duration 0.5 \
	--quiet -j 1 >/dev/null || die "oyk-evolve failed making the record"
echo paused >"$db.paused" # nothing but the streams uses the CPU
port=$((20000 + $$ % 20000))
"$bin/oyk-serve" --db "$db" --port "$port" --jobs 1 --web "$web" \
	--idle-timeout 10 --rest-rate 0 2>"$tmp/serve.log" &
pid=$!
i=0
until curl -sf "http://127.0.0.1:$port/api/biosphere" 2>/dev/null |
	grep -q '"residents_count":10'; do
	i=$((i + 1))
	[ "$i" -lt 300 ] || { cat "$tmp/serve.log" >&2; die "oyk-serve did not come up"; }
	kill -0 "$pid" 2>/dev/null || die "oyk-serve died: $(cat "$tmp/serve.log")"
	sleep 0.2
done
# /api/server's frames dropped, and the frames the World and the Lab
# published (the children's rate bounds any viewer's)
counts() {
	curl -sf "http://127.0.0.1:$port/api/server" | /usr/bin/python3 -c '
import json, sys, time
s = json.load(sys.stdin)
print(s["frames_dropped"], s["streams"]["world"]["frames_published"],
      s["streams"]["lab"]["frames_published"], time.time())'
}

# $1 label, then wsload's options; prints the figures, keeps the JSON in
# $tmp/last
load() {
	label=$1
	shift
	c0=$(counts)
	rc=0
	"$bench/wsload" --port "$port" --pid "$pid" --check 8 "$@" \
		>"$tmp/last" || rc=$?
	c1=$(counts)
	[ -s "$tmp/last" ] || die "wsload failed ($label, exit $rc)"
	[ "$rc" -eq 0 ] || { status=1; echo "ERROR: $label: a viewer failed or" \
		"a checked message was wrong: $(cat "$tmp/last")" >&2; }
	/usr/bin/python3 - "$tmp/last" "$label" "$c0" "$c1" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
label = sys.argv[2]
a, b = [list(map(float, x.split())) for x in sys.argv[3:5]]
dropped, dt = int(b[0] - a[0]), b[3] - a[3]
s["produced"] = {"world": (b[1] - a[1]) / dt, "lab": (b[2] - a[2]) / dt}
json.dump(s, open(sys.argv[1], "w"))
for k in ("world", "lab"):
    w = s[k]
    if not w["clients"]:
        continue
    print(f"  {label}: {k} {w['clients']} viewers ({w['opened']} opened, "
          f"{w['closed']} closed), frames/s min {w['fps_min']} median "
          f"{w['fps_median']}; {w['wire_bytes_per_viewer_per_s'] / 1000:.1f} kB/s "
          f"a viewer on the wire ({w['message_bytes_per_viewer_per_s'] / 1000:.1f} "
          f"kB/s of messages); {w['checked']} messages checked, {w['bad']} wrong")
sv = s.get("server") or {}
print(f"  {label}: meanwhile the World published {s['produced']['world']:.1f} "
      f"frames/s, the Lab {s['produced']['lab']:.1f} (a viewer gets no more)")
print(f"  {label}: oyk-serve {100 * sv.get('cpu_share', 0):.0f}% of a core, "
      f"RSS {sv.get('rss_kb_max', 0) / 1024:.1f} MB; frames dropped for slow "
      f"clients {dropped}; stalled client: {s['stalled']}; the load "
      f"generator {100 * s['load_cpu_share']:.0f}% of a core; "
      f"{s['connect_seconds']} s to connect")
EOF
}
figure() { # $1 file, $2 stream, $3 field
	/usr/bin/python3 -c 'import json, sys
s = json.load(open(sys.argv[1])); x = s[sys.argv[2]] if sys.argv[2] in s else s
print(x.get(sys.argv[3], 0) if isinstance(x, dict) else 0)' "$1" "$2" "$3"
}
judge() { # $1 what, $2 value, $3 ge|le, $4 target, $5 unit
	ok=$(awk -v x="$2" -v op="$3" -v t="$4" 'BEGIN {
		print ((op == "ge") ? (x + 0 >= t + 0) : (x + 0 <= t + 0)) ? "met" : "MISSED" }')
	echo "$1: $2$5 (target $([ "$3" = ge ] && echo '>=' || echo '<=') $4$5) $ok"
}

load "today (§9 JSON, plain)" --world "$nworld" --lab "$nlab" \
	--seconds "$secs" --format json --no-deflate --stalled
cp "$tmp/last" "$tmp/today"
load "compact (the pages')" --world "$nworld" --lab "$nlab" \
	--seconds "$secs" --format compact --stalled
cp "$tmp/last" "$tmp/compact"
load "one viewer, §9 JSON, compressed" --world 1 --lab 0 --seconds 10 \
	--format json --check 1
cp "$tmp/last" "$tmp/json-deflate"
load "one viewer, compact" --world 1 --lab 0 --seconds 10 \
	--format compact --check 1
cp "$tmp/last" "$tmp/compact-one"
load "100 viewers, §9 JSON, compressed" --world 100 --lab 0 --seconds 20 \
	--format json
cp "$tmp/last" "$tmp/json-deflate-100"

kB() { awk -v b="$1" 'BEGIN { printf "%.1f", b / 1000 }'; }
cpu() { awk -v c="$1" 'BEGIN { printf "%.2f", c }'; }
echo
judge "streams $((nworld + nlab)) viewers (compact): oyk-serve CPU" \
	"$(cpu "$(figure "$tmp/compact" server cpu_share)")" le 1 " cores"
echo "  (today's encoding, same viewers: $(cpu "$(figure "$tmp/today" server cpu_share)") cores)"
judge "streams $((nworld + nlab)) viewers (compact): slowest fast World client" \
	"$(figure "$tmp/compact" world fps_min)" ge 55 " frames/s"
judge "streams $((nworld + nlab)) viewers (compact): slowest fast Lab client" \
	"$(figure "$tmp/compact" lab fps_min)" ge 55 " frames/s"
echo "  (meanwhile the World published $(figure "$tmp/compact" produced world | cut -c1-5)" \
	"frames/s and the Lab $(figure "$tmp/compact" produced lab | cut -c1-5): no viewer can get more;" \
	"fewer than 60 means the children were short of CPU)"
echo "  (today's encoding: World $(figure "$tmp/today" world fps_min)," \
	"Lab $(figure "$tmp/today" lab fps_min) frames/s; RSS" \
	"$(awk -v k="$(figure "$tmp/today" server rss_kb_max)" 'BEGIN { printf "%.1f", k / 1024 }') MB" \
	"today, $(awk -v k="$(figure "$tmp/compact" server rss_kb_max)" 'BEGIN { printf "%.1f", k / 1024 }') MB compact)"
judge "streams World viewer, compressed (§9 JSON + permessage-deflate)" \
	"$(kB "$(figure "$tmp/json-deflate" world wire_bytes_per_viewer_per_s)")" le 60 " kB/s"
judge "streams World viewer, uncompressed (compact)" \
	"$(kB "$(figure "$tmp/compact-one" world wire_bytes_per_viewer_per_s)")" le 200 " kB/s"
echo "  (today's encoding: $(kB "$(figure "$tmp/today" world wire_bytes_per_viewer_per_s)") kB/s a World viewer)"
echo "  per-client compression: 100 §9 viewers cost oyk-serve" \
	"$(cpu "$(figure "$tmp/json-deflate-100" server cpu_share)") cores" \
	"(so 700 would need about $(awk -v c="$(figure "$tmp/json-deflate-100" server cpu_share)" 'BEGIN { printf "%.1f", 7 * c }'))"

kill -0 "$pid" 2>/dev/null || die "oyk-serve died under load"
kill -TERM "$pid"
src=0
wait "$pid" || src=$?
pid=''
[ "$src" -eq 0 ] || { echo "ERROR: oyk-serve exited with $src on SIGTERM" >&2; status=1; }
exit "$status"
