#!/bin/sh
# The cluster path's cost, figures side by side in one run (never pass/fail
# on timing), on 2 network-namespace hosts with 1 job slot each (their own
# sshd and copy of oyk-eval, as tests/cli/cluster.sh makes them) on this
# machine's cores:
#  1. generations/s through examples/cluster/eval.sh over oyk-evolve -j 2
#     in-process (target >= 0.90);
#  2. the per-generation overhead of GNU parallel (the same chunks through
#     a local parallel, no ssh, against in-process) and of ssh (the
#     cluster against that local parallel);
#  3. the time lost to a host killed in the middle of a generation: that
#     generation's time less the median of the others' (target <= the job
#     timeout plus one evaluation, the chunk a killed job had).
# Root only (namespaces); skipped with a message otherwise.
# OYK_BENCH_CLUSTER_DURATION (default 5) and _GENERATIONS (default 6).
set -u
bin=${OYK_BIN:-build/bin}
root=$(cd "$(dirname "$0")/../.." && pwd)
D=${OYK_BENCH_CLUSTER_DURATION:-5}
G=${OYK_BENCH_CLUSTER_GENERATIONS:-6}
tmp=$(mktemp -d)
. "$root/tests/cluster/hosts.sh"
trap 'hosts_cleanup; rm -rf "$tmp"' EXIT
trap 'exit 1' INT TERM HUP
PATH="$bin:$PATH"
export PATH
q() { /usr/bin/python3 "$root/tests/cli/sq.py" "$1" "$2"; }
now() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", b - a }'; }
min() { awk -v x="$1" -v y="$2" 'BEGIN { print (y == "" || x < y) ? x : y }'; }

echo "== cluster: 2 namespace hosts x 1 slot vs -j 2 in-process, $G generations of ${D} s evaluations =="
if ! why=$(hosts_usable); then
	echo "SKIP: cluster bench: $why"
	exit 0
fi
hosts_up 2 || { echo "bench: the hosts did not come up" >&2; exit 1; }
on_client sh "$root/examples/cluster/install.sh" "$tmp/hosts" "$bin" >/dev/null ||
	{ echo "bench: install failed" >&2; exit 1; }
export OYK_JOBLOG="$tmp/joblog" OYK_JOB_TIMEOUT=30
cluster="sh $root/examples/cluster/eval.sh $tmp/hosts"
# the chunks eval.sh makes for 2 slots: 8 genomes a job (10 at generation 0)
localpar="parallel --will-cite --pipe -N 8 -j 2 oyk-eval -j 1"
run() { # DB [options]
	db=$1
	shift
	rm -f "$db" "$db-wal" "$db-shm"
	on_client oyk-evolve --db "$db" --seed 3 --generations "$G" --duration "$D" --quiet "$@" >/dev/null
}
# warm the ssh connections (ControlMaster) once, as a long run has them
run "$tmp/warm.db" --generations 1 --eval-cmd "$cluster" --eval-timeout 120
bl="" bp="" bc=""
for r in 1 2 3; do
	t0=$(now); run "$tmp/l.db" -j 2; t1=$(now)
	run "$tmp/p.db" --eval-cmd "$localpar" --eval-timeout 120; t2=$(now)
	run "$tmp/c.db" --eval-cmd "$cluster" --eval-timeout 120; t3=$(now)
	l=$(secs "$t0" "$t1") p=$(secs "$t1" "$t2") c=$(secs "$t2" "$t3")
	echo "  round $r: in-process -j 2 $l s, local parallel $p s, cluster $c s (load $(cut -d' ' -f1 /proc/loadavg))"
	bl=$(min "$l" "$bl") bp=$(min "$p" "$bp") bc=$(min "$c" "$bc")
done
same=$(q "$tmp/l.db" 'SELECT group_concat(fitness) FROM (SELECT fitness FROM populations ORDER BY generation, slot)')
[ "$same" = "$(q "$tmp/c.db" 'SELECT group_concat(fitness) FROM (SELECT fitness FROM populations ORDER BY generation, slot)')" ] ||
	{ echo "bench: the cluster's record differs from the local one" >&2; exit 1; }
awk -v l="$bl" -v p="$bp" -v c="$bc" -v g="$G" 'BEGIN {
	printf "  generations/s: in-process -j 2 %.2f, local parallel %.2f, cluster %.2f\n", g / l, g / p, g / c
	printf "  per generation: parallel %+.0f ms, ssh %+.0f ms\n", (p - l) / g * 1000, (c - p) / g * 1000
	e = l / c
	printf "cluster efficiency (generations/s over -j 2): %.2f (target >= 0.90) %s\n", e, (e >= 0.90) ? "met" : "MISSED" }'

# a host killed while it evaluates generation 2: what that generation lost
rm -f "$tmp/k.db"*
on_client oyk-evolve --db "$tmp/k.db" --seed 3 --generations "$G" --duration "$D" --quiet \
	--eval-cmd "$cluster" --eval-timeout 120 >"$tmp/k.ev" &
pid=$!
i=0
while [ $i -lt 1200 ] && ! grep -q '"generation":1,' "$tmp/k.ev" 2>/dev/null; do sleep 0.05; i=$((i + 1)); done
host_busy 2 30 || echo "  (host 2 never busy)"
host_kill 2
wait "$pid" || { echo "bench: the run with a killed host failed" >&2; exit 1; }
# one evaluation: a chunk of 8 genomes on one core, as the killed job had
q "$tmp/k.db" 'SELECT genome_json FROM genomes WHERE generation > 0 LIMIT 8' >"$tmp/chunk"
t0=$(now); OYK_EVAL_DURATION=$D oyk-eval -j 1 <"$tmp/chunk" >/dev/null; t1=$(now)
one=$(secs "$t0" "$t1")
q "$tmp/k.db" 'SELECT generation, finished_at FROM generations ORDER BY generation' |
	awk -F'|' -v one="$one" -v to="$OYK_JOB_TIMEOUT" '
	NR > 1 { d[$1] = $2 - prev } { prev = $2 }
	END {
		n = 0
		for (g in d) if (g != 2) v[++n] = d[g]
		for (i = 1; i <= n; i++) for (j = i + 1; j <= n; j++) if (v[j] < v[i]) { t = v[i]; v[i] = v[j]; v[j] = t }
		m = (n % 2) ? v[(n + 1) / 2] : (v[n / 2] + v[n / 2 + 1]) / 2
		lost = d[2] - m
		printf "  generation 2 (host killed) %.2f s, the others %.2f s (median); one evaluation (a chunk of 8) %.2f s\n", d[2], m, one
		printf "time lost to a host killed mid-generation: %.2f s (target <= job timeout %d s + one evaluation %.2f s) %s\n", lost, to, one, (lost <= to + one) ? "met" : "MISSED" }'
