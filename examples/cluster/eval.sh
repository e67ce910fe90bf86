#!/bin/sh
# The --eval-cmd of oyk-evolve over the hosts of a GNU parallel login file:
# the generation's genomes cut into one chunk per job slot, each chunk a
# job on one host's own copy of oyk-eval (see install.sh), the run's
# duration and density passed on, a job that fails or hangs retried on another host,
# and a job log of every try.
#
#   oyk-evolve --db runs.db --seed 1 --duration 5 --eval-timeout 300 \
#     --eval-cmd 'sh examples/cluster/eval.sh hosts'
#
# hosts is a login file (parallel --sshloginfile): one "SLOTS/LOGIN" per
# line, e.g. "2/alice@node1" (SLOTS jobs at once on that host; without
# "SLOTS/", one). Knobs, from the environment (oyk-evolve passes its own on
# to its eval-cmd):
#   OYK_SSH          the ssh command (default ssh), e.g. "ssh -F cluster.conf"
#   OYK_REMOTE_BIN   where oyk-eval is on the hosts, relative to the login
#                    folder or absolute (default oyk/bin, where install.sh
#                    puts it)
#   OYK_CHUNK        genomes per job (default: as many as make one job per
#                    slot; 1 balances best, but a job costs ~0.1-0.3 s of
#                    ssh and parallel)
#   OYK_JOB_TIMEOUT  seconds a job may take before parallel kills it and
#                    tries it elsewhere (default 10 + the duration x the
#                    chunk: 1 s of wall time per second simulated, ~50
#                    times what a genome takes on one core)
#   OYK_JOB_RETRIES  tries of a job, on different hosts (default 3)
#   OYK_JOBLOG       parallel's job log, appended to (default
#                    oyk-cluster.joblog in the current folder)
#   OYK_EVAL_DURATION, OYK_EVAL_DENSITY  set by oyk-evolve: the run's
#                    seconds per evaluation and creature density, passed on
#                    to the hosts (--env), where oyk-eval takes its defaults
#                    from them
#
# A job's output is checked on the host (jq, which each host needs too):
# a host that answers garbage (a broken install, a login banner) fails its
# job, which parallel then retries on another host. When a job has failed
# all its tries parallel stops at once (--halt now,fail=1), and oyk-evolve
# sends what is missing to a fresh parallel (its --eval-retries), once
# its --eval-timeout (which should exceed the job timeout) has not passed.
set -eu
hosts=${1:?usage: eval.sh SSHLOGINFILE}
d=${OYK_EVAL_DURATION:-15}
slots=$(awk -F/ '!/^[ \t]*(#|$)/ { n += ($0 ~ /^[0-9]+\//) ? $1 : 1 }
	END { print n ? n : 1 }' "$hosts")
# the generation's genomes (tens of kB), counted to cut the chunks
input=$(cat)
n=$(printf '%s\n' "$input" | grep -c . || true)
[ "$n" -gt 0 ] || exit 0
chunk=${OYK_CHUNK:-$(( (n + slots - 1) / slots ))}
timeout=${OYK_JOB_TIMEOUT:-$(awk -v d="$d" -v c="$chunk" 'BEGIN { print int(10 + d * c + 0.5) }')}
printf '%s\n' "$input" |
	parallel --will-cite --pipe -N "$chunk" --sshloginfile "$hosts" \
		--ssh "${OYK_SSH:-ssh}" --env OYK_EVAL_DURATION --env OYK_EVAL_DENSITY \
		--timeout "$timeout" --retries "${OYK_JOB_RETRIES:-3}" \
		--halt now,fail=1 --joblog "+${OYK_JOBLOG:-oyk-cluster.joblog}" \
		"${OYK_REMOTE_BIN:-oyk/bin}/oyk-eval -j 1 | jq -ec 'select((.fitness | type) == \"number\")'"
