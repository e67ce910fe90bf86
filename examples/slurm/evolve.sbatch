#!/bin/sh
# A whole evolution as one Slurm job, that goes on where it stopped when
# it is requeued (preempted, a node lost, its time limit, or scancel then
# scontrol requeue): the first run starts the evolution, every later one
# resumes it from its last committed generation (oyk-evolve --resume), so
# the record is the same as one uninterrupted run's.
#
#   OYK_DB=runs.db OYK_SEED=1 OYK_GENERATIONS=500 sbatch examples/slurm/evolve.sbatch
#
# Each generation is one srun over the job's tasks (eval.sh beside this
# file). Set from the environment (sbatch passes it on): OYK_DB (default
# runs.db, in the folder sbatch ran in), OYK_SEED (default 1),
# OYK_GENERATIONS (default 100), OYK_DURATION (default 15), OYK_DENSITY
# (default: oyk-evolve's),
# OYK_EVAL_TIMEOUT (default 600), OYK_SLURM_DIR (where eval.sh is;
# default examples/slurm of the folder sbatch ran in).
#SBATCH --job-name=oyk-evolve
#SBATCH --ntasks=2
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=oyk-evolve-%j.out
set -eu
db=${OYK_DB:-runs.db}
dir=${OYK_SLURM_DIR:-${SLURM_SUBMIT_DIR:-.}/examples/slurm}
eval_cmd="sh $dir/eval.sh"
echo "oyk-evolve.sbatch: job ${SLURM_JOB_ID:-?} start ${SLURM_RESTART_COUNT:-0}" >&2
# a record that exists has its run (oyk-evolve commits it before the
# generation 0 is evaluated): resume it; the seed and duration are the
# run's own
if [ -s "$db" ]; then
	set -- --resume
else
	set -- --seed "${OYK_SEED:-1}" --duration "${OYK_DURATION:-15}" \
		${OYK_DENSITY:+--density "$OYK_DENSITY"}
fi
exec oyk-evolve --db "$db" "$@" --generations "${OYK_GENERATIONS:-100}" \
	--eval-timeout "${OYK_EVAL_TIMEOUT:-600}" --eval-cmd "$eval_cmd" --quiet
