#!/bin/sh
# The --eval-cmd of oyk-evolve on a Slurm cluster: each generation is one
# srun of TASKS tasks, task k evaluating the genomes k, k+TASKS, k+2 TASKS,
# ... with oyk-eval -j 1; --kill-on-bad-exit ends the step as soon as one
# task fails, and oyk-evolve sends what is missing to a fresh srun (its
# --eval-retries), within its --eval-timeout.
#
#   oyk-evolve --db runs.db --seed 1 --duration 15 --eval-timeout 600 \
#     --eval-cmd 'sh examples/slurm/eval.sh'
#
# Inside an allocation (sbatch, salloc: see evolve.sbatch) the step uses
# its tasks; outside, each generation is a job of its own. Knobs, from the
# environment:
#   OYK_SLURM_TASKS  tasks per generation (default: $SLURM_NTASKS inside
#                    an allocation, else 2)
#   OYK_SLURM_WORK   a folder every node sees, for the generation's
#                    genomes and answers (default: the current folder;
#                    removed after each generation)
#   OYK_SLURM_ARGS   more srun options (a partition, an account, ...)
#   OYK_EVAL         the evaluator on the nodes (default oyk-eval, on
#                    PATH; srun passes the environment on, PATH,
#                    OYK_EVAL_DURATION and OYK_EVAL_DENSITY included)
set -eu
tasks=${OYK_SLURM_TASKS:-${SLURM_NTASKS:-2}}
work=$(mktemp -d "${OYK_SLURM_WORK:-$PWD}/.oyk-srun.XXXXXX")
trap 'rm -rf "$work"' EXIT
trap 'exit 143' TERM INT
cat >"$work/in"
[ -s "$work/in" ] || exit 0
# each task writes its answers to a file of its own (srun would mix
# lines of different tasks), read whatever the step's fate
rc=0
# shellcheck disable=SC2086
srun --ntasks="$tasks" --kill-on-bad-exit=1 --job-name=oyk-eval \
	--export=ALL ${OYK_SLURM_ARGS:-} \
	sh -c 'awk -v k="$SLURM_PROCID" -v n="$SLURM_NTASKS" "(NR - 1) % n == k" "$1/in" |
	       ${OYK_EVAL:-oyk-eval} -j 1 >"$1/out.$SLURM_PROCID"' sh "$work" || rc=$?
cat "$work"/out.* 2>/dev/null || true
exit "$rc"
