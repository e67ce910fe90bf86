#!/bin/sh
# tests/bench/run.sh — oyk's benchmarks, run by `make bench`.
#
# Every figure is a ratio of two things measured side by side in this run
# (interleaved rounds, best of each side), printed next to its target. A
# missed target is reported, never fatal: timing depends on the machine.
# The run fails only when something is broken (a binary missing, a tool
# failing, or the bare loop and oyk-eval disagreeing on steps or fitness).
#
# The machine may be shared: each timing also notes how much CPU other
# processes used meanwhile (/proc/stat), rounds with more than 5% of a CPU
# of such load are flagged and not used for the best unless no round was
# clean, and a comparison runs at least ROUNDS rounds and goes on, up to
# MAX_ROUNDS, until the best clean time of each side was seen twice
# (within 2%).
#
# Environment: OYK_BIN (oyk-* tools) and OYK_BENCH (bare_loop, timeit),
# both set by `make bench`; OYK_BENCH_N (genomes per throughput workload,
# default 40), OYK_BENCH_ROUNDS (3), OYK_BENCH_MAX_ROUNDS (5).
set -eu

bin=${OYK_BIN:-build/bin}
bench=${OYK_BENCH:-build/bench}
n=${OYK_BENCH_N:-40}
rounds=${OYK_BENCH_ROUNDS:-3}
max_rounds=${OYK_BENCH_MAX_ROUNDS:-5}
gnutime=/usr/bin/time

die() {
	echo "bench: $*" >&2
	exit 1
}

for t in "$bin/oyk-random" "$bin/oyk-mutate" "$bin/oyk-eval" \
	"$bench/bare_loop" "$bench/timeit"; do
	[ -x "$t" ] || die "$t is missing or not executable (run 'make bench')"
done
if ! { [ -x "$gnutime" ] && "$gnutime" -f %M true >/dev/null 2>&1; }; then
	die "GNU time ($gnutime) is missing: install the 'time' package (make deps)"
fi

tmp=$(mktemp -d "${TMPDIR:-/tmp}/oyk-bench.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

status=0
fail() {
	echo "ERROR: $*" >&2
	status=1
}

# value of key=... on the RESULT line of file $1
val() {
	sed -n "s/^RESULT.* $2=\([^ ]*\).*/\1/p" "$1"
}

# "met" or "MISSED" for figure $1 against target $3 by comparison $2 (ge/le)
verdict() {
	awk -v x="$1" -v op="$2" -v t="$3" 'BEGIN {
		ok = (op == "ge") ? (x + 0 >= t + 0) : (x + 0 <= t + 0)
		print ok ? "met" : "MISSED"
	}'
}

# Timings are kept as space-separated lists of WALL:OTHER (timeit's
# output); a round is clean when other processes used under 5% of a CPU
# meanwhile. best: the smallest clean wall time, or the smallest of all
# (with a "?" appended) when no round was clean.
best() {
	echo "$1" | awk '{
		for (i = 1; i <= NF; i++) {
			split($i, p, ":")
			if (a == "" || p[1] + 0 < a + 0) a = p[1]
			if (p[2] + 0 < 0.05 && (c == "" || p[1] + 0 < c + 0)) c = p[1]
		}
		print (c != "") ? c : a "?"
	}'
}
# "2.703 s" for the last entry, flagged when it was not clean
last() {
	echo "$1" | awk '{ split($NF, p, ":"); printf "%.3f s", p[1]
		if (p[2] + 0 >= 0.05) printf " (other load %.0f%%)", 100 * p[2] }'
}
# true once the best clean time was seen twice (within 2%)
settled() {
	echo "$1" | awk '{
		for (i = 1; i <= NF; i++) {
			split($i, p, ":"); t[i] = p[1]; ok[i] = p[2] + 0 < 0.05
			if (ok[i] && (b == "" || t[i] + 0 < b + 0)) b = t[i]
		}
		for (i = 1; i <= NF; i++) c += ok[i] && t[i] <= b * 1.02
		exit !(b != "" && c >= 2) }'
}

echo "oyk bench: $(nproc 2>/dev/null || echo '?') cpus, $n genomes per" \
	"workload, best of $rounds to $max_rounds interleaved rounds"

# ---- 1. oyk-eval -j 1 as a whole process vs the bare MuJoCo loop ----

# $1 label, $2 genomes file, $3 extra bare_loop flags
throughput() {
	label=$1 genomes=$2 flags=$3
	echo
	echo "== 1. throughput: oyk-eval -j 1 vs bare loop, $label =="
	# oyk-eval's own step counts: --frames ends each evaluation with an
	# eval_complete line carrying "steps" (untimed run)
	"$bin/oyk-eval" -j 1 --frames <"$genomes" |
		sed -n 's/^{"type":"eval_complete".*"fitness":\([^,]*\),"steps":\([0-9]*\),.*/\2 \1/p' \
			>"$tmp/eval-steps"
	# shellcheck disable=SC2086 # flags is a list of options
	"$bench/bare_loop" -r "$rounds" -R "$max_rounds" $flags \
		-s "$tmp/bare-steps" "$genomes" -- "$bin/oyk-eval" -j 1 \
		>"$tmp/bare.out" ||
		{ cat "$tmp/bare.out"; die "bare_loop failed ($label)"; }
	sed 's/^/  /' "$tmp/bare.out" | grep -v '^  RESULT'
	r=$tmp/bare.out
	steps=$(val "$r" steps)
	esteps=$(awk '{ s += $1 } END { print s + 0 }' "$tmp/eval-steps")
	echo "  steps: bare loop $steps, oyk-eval $esteps (from --frames)"
	if [ "$steps" != "$esteps" ]; then
		fail "$label: oyk-eval took $esteps steps, the bare loop $steps"
	elif ! cmp -s "$tmp/bare-steps" "$tmp/eval-steps"; then
		fail "$label: per-genome steps or fitness differ between" \
			"oyk-eval and the bare loop"
	fi
	[ "$(val "$r" ok)" = 1 ] || fail "$label: the bare loop's replay did not" \
		"reproduce oyk_eval_run"
	busy=''
	if [ "$(val "$r" clean)" != 1 ]; then
		echo "  warning: some sides had no round without other load"
		busy=' (machine busy: not a reliable figure)'
	fi
	awk -v b="$(val "$r" bare_s)" -v c="$(val "$r" cmd_s)" -v s="$steps" 'BEGIN {
		printf "  bare loop:    %.3f s, %.0f steps/s\n", b, s / b
		printf "  oyk-eval -j1: %.3f s, %.0f steps/s\n", c, s / c
	}'
	ratio=$(awk -v b="$(val "$r" bare_s)" -v c="$(val "$r" cmd_s)" \
		'BEGIN { printf "%.3f", b / c }')
	echo "eval -j1 vs bare loop ($label): $ratio (target >= 0.95)" \
		"$(verdict "$ratio" ge 0.95)$busy"
	if [ -n "$(val "$r" lib_s)" ]; then
		# where the gap goes, as shares of oyk-eval's wall time (each
		# term is a difference of two best-of-N times: +-1% noise)
		awk -v b="$(val "$r" bare_s)" -v nb="$(val "$r" brain_s)" \
			-v l="$(val "$r" lib_s)" -v c="$(val "$r" cmd_s)" \
			-v g="$(val "$r" genomes)" 'BEGIN {
			printf "  gap split: controller %+.1f%%, per genome " \
				"(mjcf, compile, mjData, checks) %+.1f%% " \
				"(%.2f ms each), process (start, parse, " \
				"print, threads) %+.1f%%\n", 100 * (nb - b) / c,
				100 * (l - nb) / c, 1e3 * (l - nb) / g,
				100 * (c - l) / c
		}'
	fi
}

"$bin/oyk-random" -n "$n" --seed 7 >"$tmp/founders"
"$bin/oyk-mutate" --seed 7 <"$tmp/founders" >"$tmp/children"
throughput "$n founders (oyk-random --seed 7)" "$tmp/founders" -l
throughput "$n children (oyk-mutate --seed 7 of those)" "$tmp/children" ""

# ---- 2. oyk-eval -j 2 over -j 1 ----

echo
echo "== 2. parallel speedup: oyk-eval -j 2 over -j 1, $n founders =="
# the machine's own ceiling, for comparison: the same genomes as two
# independent oyk-eval -j 1 processes (odd and even lines) at once
awk 'NR % 2 == 1' "$tmp/founders" >"$tmp/odd"
awk 'NR % 2 == 0' "$tmp/founders" >"$tmp/even"
# shellcheck disable=SC2016 # expanded by the inner sh
pair='"$1" -j 1 <"$2" >/dev/null & p=$!
"$1" -j 1 <"$3" >/dev/null || exit 1
wait "$p"'
t_j1='' t_j2='' t_pair=''
i=0
while :; do
	# rotate the order within a round
	for k in 0 1 2; do
		case $(((i + k) % 3)) in
		0) t=$("$bench/timeit" -o "$tmp/out-j1" "$tmp/founders" \
			"$bin/oyk-eval" -j 1)
		   t_j1="$t_j1 $t" ;;
		1) t=$("$bench/timeit" -o "$tmp/out-j2" "$tmp/founders" \
			"$bin/oyk-eval" -j 2)
		   t_j2="$t_j2 $t" ;;
		2) t=$("$bench/timeit" /dev/null /bin/sh -c "$pair" sh \
			"$bin/oyk-eval" "$tmp/odd" "$tmp/even")
		   t_pair="$t_pair $t" ;;
		esac
	done
	i=$((i + 1))
	echo "  round $i: -j 1 $(last "$t_j1"), -j 2 $(last "$t_j2")," \
		"two -j 1 processes at once $(last "$t_pair")"
	[ "$i" -lt "$rounds" ] && continue
	[ "$i" -ge "$max_rounds" ] && break
	settled "$t_j1" && settled "$t_j2" && break
done
cmp -s "$tmp/out-j1" "$tmp/out-j2" ||
	fail "oyk-eval -j 2 wrote other bytes than -j 1"
best1=$(best "$t_j1") best2=$(best "$t_j2") bestp=$(best "$t_pair")
busy=''
case "$best1$best2$bestp" in
*'?'*)
	echo "  warning: some sides had no round without other load;" \
		"'?' marks their figures"
	busy=' (machine busy: not a reliable figure)'
	;;
esac
speedup=$(awk -v a="${best1%'?'}" -v b="${best2%'?'}" \
	'BEGIN { printf "%.2f", a / b }')
ceiling=$(awk -v a="${best1%'?'}" -v b="${bestp%'?'}" \
	'BEGIN { printf "%.2f", a / b }')
echo "  best: -j 1 $best1 s, -j 2 $best2 s, two processes $bestp s" \
	"(machine ceiling ${ceiling}x)"
echo "eval -j2 over -j1: ${speedup}x (target >= 1.8x)" \
	"$(verdict "$speedup" ge 1.8)$busy"

# ---- 3. peak RSS of oyk-eval -j 2 ----

echo
echo "== 3. memory: peak RSS of oyk-eval -j 2 over 100 genomes =="
"$bin/oyk-random" -n 100 --seed 7 >"$tmp/g100"
rss() { # $1 input, then the command; prints max RSS in KB
	in=$1
	shift
	"$gnutime" -f %M -o "$tmp/rss" "$@" <"$in" >/dev/null ||
		die "'$*' failed"
	tail -n 1 "$tmp/rss"
}
rss0=$(rss /dev/null "$bin/oyk-eval" -j 2)
rss1=$(rss "$tmp/g100" "$bin/oyk-eval" -j 1 --duration 1)
# glibc's per-thread arenas make the peak vary from run to run: take the
# larger of two
rss2a=$(rss "$tmp/g100" "$bin/oyk-eval" -j 2)
rss2b=$(rss "$tmp/g100" "$bin/oyk-eval" -j 2)
rss2=$(awk -v a="$rss2a" -v b="$rss2b" 'BEGIN { print (a > b) ? a : b }')
mb2=$(awk -v k="$rss2" 'BEGIN { printf "%.1f", k / 1024 }')
awk -v a="$rss0" -v b="$rss1" -v c="$rss2" -v x="$rss2a" -v y="$rss2b" 'BEGIN {
	printf "  two runs: %.1f MB, %.1f MB\n", x / 1024, y / 1024
	printf "  context: no input %.1f MB; -j 1 (--duration 1) %.1f MB; " \
		"so the second worker adds %.1f MB\n", a / 1024, b / 1024,
		(c - b) / 1024
}'
echo "eval -j2 peak RSS: $mb2 MB (target <= 32 MB)" \
	"$(verdict "$mb2" le 32)"

echo
OYK_BIN="$bin" sh "$(dirname "$0")/evolve.sh" || status=1
OYK_BIN="$bin" OYK_BENCH="$bench" sh "$(dirname "$0")/biosphere.sh" || status=1
echo
OYK_BIN="$bin" sh "$(dirname "$0")/serve.sh" || status=1
OYK_BIN="$bin" OYK_BENCH="$bench" sh "$(dirname "$0")/streams.sh" || status=1
OYK_BIN="$bin" OYK_BENCH="$bench" sh "$(dirname "$0")/rest.sh" || status=1
OYK_BIN="$bin" sh "$(dirname "$0")/export.sh" || status=1
OYK_BIN="$bin" OYK_BENCH="$bench" bash "$(dirname "$0")/trajectories.sh" || status=1
OYK_BIN="$bin" /usr/bin/python3 "$(dirname "$0")/embed.py" || status=1
OYK_BIN="$bin" /usr/bin/python3 "$(dirname "$0")/hostile.py" || status=1
OYK_BIN="$bin" sh "$(dirname "$0")/render.sh" || status=1
echo
OYK_BIN="$bin" sh "$(dirname "$0")/cluster.sh" || status=1

# evolution quality (5 seeds x 200 generations at two densities: about
# 20 minutes of two cores)
echo
evo="$tmp/evolution"
OYK_BIN="$bin" OYK_BENCH_EVO_DIR="$evo" sh "$(dirname "$0")/evolution.sh" || status=1
# whether evolving over 60 s makes gaits that last (the 60 s runs cost
# four times the 15 s ones: about 70 minutes of two cores)
echo
OYK_BIN="$bin" OYK_BENCH_EVO_DIR="$evo" sh "$(dirname "$0")/persistence.sh" || status=1
# and whether the World on those 60 s records stays alive
echo
OYK_BIN="$bin" OYK_BENCH_EVO_DIR="$evo" sh "$(dirname "$0")/liveliness.sh" || status=1

echo
if [ "$status" -ne 0 ]; then
	echo "bench: errors above (results were wrong, not merely slow)" >&2
fi
exit "$status"
