#!/bin/sh
# tests/bench/biosphere.sh — the World's costs, run by `make bench`.
#
# Targets (issue 4): 10 residents in real time take <= 10% of one core;
# a rebuild on despawn takes <= 20 ms. Also reported: sim seconds per
# wall second in --fast mode, with and without frames, and the cost of a
# physics step and of encoding a frame (tests/bench/world.c); the same
# with --record (the World's record, 60 Hz), and its size.
#
# Environment: OYK_BIN, OYK_BENCH (set by `make bench`); OYK_BENCH_SECS,
# seconds of real time to measure (default 20).
set -eu
bin=${OYK_BIN:-build/bin}
bench=${OYK_BENCH:-build/bench}
secs=${OYK_BENCH_SECS:-20}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT INT TERM

echo
echo "== oyk-biosphere =="
# a small record to draw from, as the live site has
"$bin/oyk-evolve" --db "$tmp/b.db" --seed 1 --generations 10 --duration 2 --quiet >/dev/null

# real time: CPU time over wall time of the whole process, output read by
# a pipe as oyk-serve reads it; then the same World recorded (its
# residents live longer than the run: the record is written at the end)
for rec in "" "--record $tmp/rt.rec"; do
	/usr/bin/time -f "%e %U %S %M" -o "$tmp/t" \
		"$bin/oyk-biosphere" --db "$tmp/b.db" --seed 2 --duration "$secs" $rec </dev/null 2>/dev/null |
		wc -c >"$tmp/bytes"
	read -r wall user sys rss <"$tmp/t"
	awk -v w="$wall" -v u="$user" -v s="$sys" -v m="$rss" -v b="$(cat "$tmp/bytes")" -v r="${rec:+, --record}" 'BEGIN {
		share = 100 * (u + s) / w
		printf "  real time, 10 residents%-10s %.1f%% of one core over %.0f s (target <= 10%%) %s\n", r ":", share, w, share <= 10 ? "ok" : "MISSED"
		printf "  peak RSS %.1f MB, %.0f kB/s of frames on stdout\n", m / 1024, b / w / 1024
	}'
done

for frames in "" "--no-frames" "--record"; do
	extra=$frames
	[ "$frames" = --record ] && extra="--no-frames --age-out 30 --record $tmp/fast.rec"
	/usr/bin/time -f "%e" -o "$tmp/t" "$bin/oyk-biosphere" --db "$tmp/b.db" --seed 2 --fast \
		--duration 120 $extra </dev/null >/dev/null 2>&1
	awk -v w="$(cat "$tmp/t")" -v f="${frames:-with frames}" 'BEGIN {
		printf "  --fast, %-12s          %.1f sim s per wall s\n", f ":", 120 / w }'
done
# the record of those 120 s: 40 lives of 30 s (and 10 stopped at once)
sqlite3 "$tmp/fast.rec" "SELECT count(*), sum(n_samples), sum(length(data)) FROM episodes" | tr '|' ' ' | {
	read -r lives samples bytes
	kb=$(( $(wc -c <"$tmp/fast.rec") / 1024 ))
	awk -v l="$lives" -v n="$samples" -v b="$bytes" -v k="$kb" 'BEGIN {
		printf "  record: %d episodes, %d samples, %.1f bytes a sample in the blobs; %d kB of file (%.1f MB per hour of a 10-resident World)\n", l, n, b / n, k, k * 30 / 1024 }'
}

"$bench/world"
"$bench/world" --no-mallopt | sed -n '1p;3p'
"$bench/world" | awk '/despawn/ { ms = $5 + 0; printf "  rebuild median %.2f ms (target <= 20 ms) %s\n", ms, ms <= 20 ? "ok" : "MISSED" }'
