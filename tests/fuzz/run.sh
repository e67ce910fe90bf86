#!/bin/sh
# run.sh MODE NAME SECS — one libFuzzer harness (build/fuzz/bin/fuzz_NAME)
# over its committed corpus (tests/fuzz/corpus/NAME), from the repository
# root; the log goes to build/fuzz/logs/NAME.MODE.log, a summary line to
# stdout, the log's end to stderr when it fails.
#
#   check  every corpus input once, then SECS seconds of fuzzing from the
#          harness's fixed seed, in a scratch corpus made afresh (what it
#          finds is thrown away): make test-fuzz
#   fuzz   SECS seconds of fuzzing (seed FUZZ_SEED, default random) into
#          build/fuzz/corpus/NAME, which is kept between runs: make fuzz
#
# Crashes, leaks and timeouts are written to build/fuzz/artifacts/NAME/;
# the status is libFuzzer's (0: nothing found).
set -u
mode=$1 name=$2 secs=$3
B=build/fuzz
bin=$B/bin/fuzz_$name
corpus=tests/fuzz/corpus/$name
art=$B/artifacts/$name
log=$B/logs/$name.$mode.log
mkdir -p "$art" "$B/logs"

# A fixed seed per harness, so that make test-fuzz does the same mutations
# every time (only how far it gets in SECS varies).
seed=$(printf '%s' "$name" | cksum | cut -d' ' -f1)

# Per-input limits: 10 s is a hang for inputs that take milliseconds; the
# decoder may allocate 64 MiB for one blob, far below 2 GiB.
opts="-timeout=10 -rss_limit_mb=2048 -max_len=16384 -print_final_stats=1 \
      -artifact_prefix=$art/"
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
# leak checking after each input is libFuzzer's own (-detect_leaks=1)
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1}

[ -x "$bin" ] || { echo "fuzz $name: no $bin (make fuzz-build)" >&2; exit 1; }
[ -d "$corpus" ] || { echo "fuzz $name: no $corpus" >&2; exit 1; }

summary() {
	runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
	speed=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
	cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2)
	corp=$(grep -o 'corp: [0-9]*/[0-9]*[a-zA-Z]*' "$log" | tail -1 | cut -d' ' -f2)
	echo "fuzz $name ($mode): ${runs:-?} runs, ${speed:-?} exec/s, cov ${cov:-?}, corpus ${corp:-?}"
}

failed() {
	echo "fuzz $name ($mode): FAILED, see $log" >&2
	grep -E '==oracle==|ERROR: |SUMMARY: |runtime error|Test unit written' "$log" |
		head -20 >&2
	tail -30 "$log" >&2
	exit 1
}

case $mode in
check)
	# the committed inputs, each once, whole
	# shellcheck disable=SC2086
	"$bin" $opts -runs=1 "$corpus"/* >"$log" 2>&1 || failed
	n=$(ls "$corpus" | wc -l | tr -d ' ')
	scratch=$B/check/$name
	rm -rf "$scratch" && mkdir -p "$scratch"
	# shellcheck disable=SC2086
	"$bin" $opts -seed="$seed" -max_total_time="$secs" "$scratch" "$corpus" \
		>>"$log" 2>&1 || failed
	rm -rf "$scratch"
	echo "fuzz $name: $n corpus inputs pass"
	summary
	;;
fuzz)
	kept=$B/corpus/$name
	mkdir -p "$kept"
	# shellcheck disable=SC2086
	"$bin" $opts ${FUZZ_SEED:+-seed=$FUZZ_SEED} -max_total_time="$secs" \
		"$kept" "$corpus" >"$log" 2>&1 || failed
	summary
	;;
*)
	echo "usage: run.sh check|fuzz NAME SECS" >&2
	exit 2
	;;
esac
