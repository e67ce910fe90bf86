#!/bin/sh
# Evaluate one genome from the terminal and show what it did.
#   sh examples/one-genome.sh [GENOME.json]
# Without an argument a random founder is made. Prints the genome's shape,
# its fitness, and where its root was every second of the evaluation.
set -eu
# use this checkout's tools when they are built and not installed
bin=$(cd "$(dirname "$0")/.." && pwd)/build/bin
[ -x "$bin/oyk-eval" ] && PATH="$bin:$PATH"
if [ $# -gt 0 ]; then
	genome=$(cat "$1")
else
	genome=$(oyk-random --seed 3)
fi
echo "$genome" | jq -r '"genome \(.id[:8]): \(.body.segments | length) segments, brain \(.brain.architecture | map(tostring) | join("-"))"'
# One pass gives both: the frames (root position each second) and the
# eval_complete line with the fitness.
echo "$genome" | oyk-eval --frames |
	jq -r 'if .type == "eval_complete"
	       then "fitness \(.fitness) m after \(.steps) steps\(if .fell then " (fell: half credit)" else "" end)"
	       elif ((.t * 60 | round) % 60 == 0)
	       then "t=\(.t)s root x=\(.bodies[0].pos[0] * 1000 | round / 1000) z=\(.bodies[0].pos[2] * 1000 | round / 1000)"
	       else empty end'
