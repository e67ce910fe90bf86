#!/bin/sh
# The Slurm recipe (examples/slurm/) on a real single-node Slurm cluster
# (munged, slurmctld, slurmd with two CPUs, on the loopback of a network
# namespace of the test's own): 6 generations through srun give the very
# same record as a local -j 2 run; an sbatch job of the same evolution,
# cancelled (scancel) in the middle and requeued, resumes and finishes
# with that record too. Root only; skipped with a message (not counted as
# passed) where Slurm cannot start. Everything bounded; the daemons, the
# namespace and the files go on exit.
#
#   OYK_BIN=build/bin sh tests/cli/slurm.sh
set -u
: "${OYK_BIN:?set OYK_BIN to the folder of the oyk-* binaries}"
PATH="$OYK_BIN:$PATH"
export PATH
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
tmp=$(mktemp -d)
. "$root/tests/cluster/slurm.sh"
cleanup() {
	slurm_cleanup
	rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 1' INT TERM HUP

. "$(dirname "$0")/lib.sh"
q() { /usr/bin/python3 "$here/sq.py" "$1" "$2"; }

skipping() {
	echo "SKIP: slurm: $1" >&2
	echo "slurm: 0 passed, 0 failed, 1 skipped"
	exit 0
}
why=$(slurm_usable) || skipping "$why"
slurm_up >"$tmp/why" 2>&1 || skipping "Slurm does not start here: $(cat "$tmp/why")"

D=2
GENS=6
SEED=11
DENSITY=150 # not the default: it must reach the tasks
fingerprint() { # DB: every slot of every generation, ids aside
	q "$1" "SELECT p.generation, p.slot, p.origin, p.fitness,
	        l.born_generation, g.generation, g.genome_json
	        FROM populations p JOIN genomes g ON g.id = p.genome_id
	        JOIN lineage l ON l.genome_id = p.genome_id
	        WHERE p.run_id = 1 ORDER BY p.generation, p.slot" |
		sed -E 's/"(id|parent_id)":("[0-9a-f]{32}"|null)/"\1":X/g'
	q "$1" "SELECT generation, best_fitness, mean_fitness FROM generations
	        WHERE run_id = 1 ORDER BY generation"
}
same() { # NAME DB
	fingerprint "$2" >"$tmp/f_$1"
	if cmp -s "$tmp/f_local" "$tmp/f_$1"; then ok; else
		bad "$1: the record differs from the local run's ($(diff "$tmp/f_local" "$tmp/f_$1" | head -c 300))"
	fi
	eq "$1: integrity" "$(q "$2" 'PRAGMA integrity_check')" ok
}
job_state() { # ID
	in_slurm timeout 5 scontrol show job "$1" 2>/dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p'
}
wait_state() { # ID S STATE...: at most S seconds
	id=$1 n=$(($2 * 4))
	shift 2
	i=0
	while [ $i -lt $n ]; do
		st=$(job_state "$id")
		for want in "$@"; do [ "$st" = "$want" ] && return 0; done
		sleep 0.25
		i=$((i + 1))
	done
	return 1
}

oyk-evolve --db "$tmp/local.db" --seed $SEED --generations $GENS --duration $D --density $DENSITY -j 2 --quiet >/dev/null
fingerprint "$tmp/local.db" >"$tmp/f_local"

# ---- each generation one srun of two tasks ----
cd "$tmp" || exit 1
timeout -k 5 300 ip netns exec "$sl_ns" env SLURM_CONF="$tmp/slurm/slurm.conf" \
	oyk-evolve --db "$tmp/srun.db" --seed $SEED --generations $GENS --duration $D --density $DENSITY --quiet \
	--eval-timeout 60 --eval-cmd "sh $root/examples/slurm/eval.sh" >/dev/null 2>"$tmp/srun.err"
eq "srun: exit" $? 0
eq "srun: no message" "$(cat "$tmp/srun.err")" ""
same srun "$tmp/srun.db"
eq "srun: one job a generation" "$(in_slurm scontrol show jobs -o | grep -c 'JobName=oyk-eval ')" $GENS
eq "srun: two tasks each" "$(in_slurm scontrol show jobs -o | grep 'JobName=oyk-eval ' | grep -c 'NumTasks=2 ')" $GENS
eq "srun: the work folders are gone" "$(find "$tmp" -maxdepth 1 -name '.oyk-srun.*' | wc -l | tr -d ' ')" 0

# ---- a whole evolution as an sbatch job: cancelled, requeued, resumed ----
id=$(OYK_DB=$tmp/batch.db OYK_SEED=$SEED OYK_GENERATIONS=$GENS OYK_DURATION=$D OYK_DENSITY=$DENSITY \
	OYK_EVAL_TIMEOUT=60 OYK_SLURM_DIR=$root/examples/slurm \
	in_slurm sbatch --parsable --chdir="$tmp" "$root/examples/slurm/evolve.sbatch")
[ -n "$id" ] && ok || bad "sbatch: no job id"
wait_state "$id" 60 RUNNING && ok || bad "sbatch: job $id not running: $(job_state "$id")"
i=0
while [ $i -lt 600 ] && [ "$(q "$tmp/batch.db" 'SELECT count(*) FROM generations' 2>/dev/null || echo 0)" -lt 2 ]; do
	sleep 0.1
	i=$((i + 1))
done
in_slurm scancel "$id"
wait_state "$id" 60 CANCELLED && ok || bad "sbatch: job $id not cancelled: $(job_state "$id")"
n=$(q "$tmp/batch.db" 'SELECT count(*) FROM generations')
[ "$n" -ge 2 ] && [ "$n" -lt $GENS ] && ok || bad "sbatch: $n generations before the requeue"
eq "sbatch: whole generations when cancelled" "$(q "$tmp/batch.db" 'SELECT count(*) FROM genomes')" $((20 + 15 * (n - 1)))
in_slurm scontrol requeue "$id" && ok || bad "sbatch: requeue refused"
# (a requeued job waits two minutes before it is eligible: now)
in_slurm scontrol update JobId="$id" StartTime=now >/dev/null 2>&1
wait_state "$id" 240 COMPLETED FAILED CANCELLED
eq "sbatch: requeued job" "$(job_state "$id")" COMPLETED
eq "sbatch: restarts" "$(in_slurm scontrol show job "$id" | sed -n 's/.*Restarts=\([0-9]*\).*/\1/p')" 1
out=$tmp/oyk-evolve-$id.out
eq "sbatch: started, then resumed" "$(grep -o '"resumed":[a-z]*' "$out" | tr '\n' ' ')" '"resumed":false "resumed":true '
same batch "$tmp/batch.db"

echo "slurm: $pass passed, $fail failed, $skip skipped"
[ "$fail" -eq 0 ]
