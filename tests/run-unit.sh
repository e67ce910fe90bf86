#!/bin/sh
# Run each unit test binary from the repository root; fail if any fails.
failed=0
for t in "$@"; do
	"$t" || { echo "unit: $t failed" >&2; failed=1; }
done
exit $failed
