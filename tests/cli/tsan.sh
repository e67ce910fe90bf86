#!/bin/sh
# tsan.sh — the hostile clients (hostile.py) against an oyk-serve built
# with ThreadSanitizer, the other tools plain: the service thread, the
# children's readers and writers, the sandbox stoppers and the export
# producers race on nothing. Any report fails it.
#
#   OYK_BIN=build/bin OYK_TSAN_SERVE=build/tsan/bin/oyk-serve sh tests/cli/tsan.sh
set -eu
: "${OYK_BIN:?the plain tools}" "${OYK_TSAN_SERVE:?oyk-serve built with -fsanitize=thread}"
dir=$(mktemp -d /tmp/oyk-tsan.XXXXXX)
trap 'rm -rf "$dir"' EXIT INT TERM
bin=$(cd "$OYK_BIN" && pwd)
for f in "$bin"/oyk-*; do ln -s "$f" "$dir/"; done
rm "$dir/oyk-serve"
cp "$OYK_TSAN_SERVE" "$dir/oyk-serve" # its children are found beside it
rc=0
TSAN_OPTIONS="halt_on_error=0 second_deadlock_stack=1 log_path=$dir/report" \
	OYK_BIN=$dir /usr/bin/python3 tests/cli/hostile.py || rc=$?
if ls "$dir"/report.* >/dev/null 2>&1; then
	cat "$dir"/report.* >&2
	echo "tsan: ThreadSanitizer reported $(cat "$dir"/report.* | grep -c '^WARNING: ThreadSanitizer') races" >&2
	exit 1
fi
[ "$rc" -eq 0 ] || { echo "tsan: hostile.py failed under the TSan server" >&2; exit 1; }
echo "tsan: no reports"
