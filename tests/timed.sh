#!/bin/sh
# timed.sh CMD [ARG...]: run CMD and say on stderr how long it took, so
# that make test's log shows where its time goes; CMD's exit status.
s=$(date +%s)
"$@"
rc=$?
echo "  time    $(($(date +%s) - s)) s  $*" | cut -c1-110 >&2
exit $rc
