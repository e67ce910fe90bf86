#!/bin/sh
# Distributed evaluation with GNU parallel: oyk-evolve hands each
# generation's genomes to parallel, which runs one oyk-eval per genome on
# its job slots, and the answers come back matched by id. The run is the
# same as an in-process one with the same seed.
#
#   sh examples/distributed.sh [DB]        # local job slots, 10 generations
#
# Over several machines, with oyk installed on each:
#   oyk-evolve --db runs.db --seed 1 \
#     --eval-cmd 'parallel --will-cite --pipe -N1 -S host1,host2,: oyk-eval -j 1'
# or shipping the binary (same build, same results) to hosts without oyk:
#   oyk-evolve --db runs.db --seed 1 \
#     --eval-cmd 'parallel --will-cite --pipe -N1 -S host1,host2 \
#                 --basefile build/bin/oyk-eval ./build/bin/oyk-eval -j 1'
# (examples/cluster/ is the tested recipe for many hosts: an install step,
# chunks, timeouts, retries and a job log.)
# (-S needs password-less ssh to each host; ":" is this machine. With
# --duration, add --env OYK_EVAL_DURATION so remote evaluators get it too:
# oyk-evolve sets it for its eval-cmd, and oyk-eval takes its default from it.)
set -eu
bin=$(cd "$(dirname "$0")/.." && pwd)/build/bin
[ -x "$bin/oyk-eval" ] && PATH="$bin:$PATH"
db=${1:-$(mktemp -d "${TMPDIR:-/tmp}/oyk-dist.XXXXXX")/runs.db}
slots=${OYK_JOBS:-$(nproc 2>/dev/null || echo 2)}
gens=${OYK_GENERATIONS:-10}
duration=${OYK_DURATION:-15}
oyk-evolve --db "$db" --seed "${OYK_SEED:-1}" --generations "$gens" \
	--duration "$duration" --quiet \
	--eval-cmd "parallel --will-cite --pipe -N1 -j $slots oyk-eval -j 1" |
	jq -r 'select(.type == "generation_complete") |
	       "generation \(.generation): best \(.best_fitness * 1000 | round / 1000) m, mean \(.mean_fitness * 1000 | round / 1000) m"'
echo "record in $db"
