#!/bin/sh
# An evolution written with nothing but the oyk filters and jq: each
# generation keeps the 5 best, and fills the rest of the population with
# mutated children of them (the DESIGN.md idiom; oyk-evolve is the full
# genetic algorithm with tournaments, fresh injection and a SQLite record).
#
#   sh examples/evolve.sh            # 20 generations of 20, seed 1
#   OYK_GENERATIONS=80 OYK_SEED=7 sh examples/evolve.sh
#
# The population of each generation is left in $OYK_OUT (default
# ./evolve-out/gen-N.jsonl), so a run can be inspected or continued.
set -eu
# use this checkout's tools when they are built and not installed
bin=$(cd "$(dirname "$0")/.." && pwd)/build/bin
[ -x "$bin/oyk-eval" ] && PATH="$bin:$PATH"
gens=${OYK_GENERATIONS:-20}
pop=${OYK_POP:-20}
seed=${OYK_SEED:-1}
jobs=${OYK_JOBS:-$(nproc 2>/dev/null || echo 1)}
duration=${OYK_DURATION:-15}
out=${OYK_OUT:-$(mktemp -d "${TMPDIR:-/tmp}/oyk-evolve.XXXXXX")}
elites=5
children=$(( (pop - elites + elites - 1) / elites ))
mkdir -p "$out"

oyk-random -n "$pop" --seed "$seed" | oyk-eval -j "$jobs" --duration "$duration" |
	jq -sc 'sort_by(-.fitness)[]' >"$out/gen-0.jsonl"
g=0
while :; do
	jq -rs --arg g "$g" '"generation \($g): best \(.[0].fitness * 1000 | round / 1000) m, mean \(map(.fitness) | add / length * 1000 | round / 1000) m, best id \(.[0].id[:8])"' "$out/gen-$g.jsonl"
	[ "$g" -lt "$gens" ] || break
	next=$((g + 1))
	# elites pass unchanged; their children are evaluated and compete
	head -n "$elites" "$out/gen-$g.jsonl" >"$out/elites.jsonl"
	oyk-mutate -n "$children" --seed "$((seed * 100003 + next))" <"$out/elites.jsonl" |
		head -n "$((pop - elites))" |
		oyk-eval -j "$jobs" --duration "$duration" >"$out/children.jsonl"
	cat "$out/elites.jsonl" "$out/children.jsonl" | jq -sc 'sort_by(-.fitness)[]' >"$out/gen-$next.jsonl"
	g=$next
done
echo "populations in $out"
