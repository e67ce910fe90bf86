#!/bin/sh
# The cluster recipe (examples/cluster/) on real hosts: three network
# namespaces, each with Debian's sshd (its own host key, user, home and
# config) and its own copy of oyk-evolve's evaluator, installed by the
# recipe; oyk-evolve --eval-cmd 'examples/cluster/eval.sh hosts' for 12
# generations gives the very same record (every slot's origin, exact
# fitness and genome, ids aside) as a local -j 2 run, and so does a run in
# which, in the middle of a generation, one host is killed (sshd and
# every process), one loses its link, one answers garbage, one is stopped
# (SIGSTOP); with every host gone the run stops cleanly and resumes to the
# same record. Root only (skipped with a message otherwise); every run
# bounded by timeout(1); the namespaces, users and files go on exit.
#
#   OYK_BIN=build/bin sh tests/cli/cluster.sh
set -u
: "${OYK_BIN:?set OYK_BIN to the folder of the oyk-* binaries}"
PATH="$OYK_BIN:$PATH"
export PATH
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
tmp=$(mktemp -d)
. "$root/tests/cluster/hosts.sh"
cleanup() {
	hosts_cleanup
	rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 1' INT TERM HUP

. "$(dirname "$0")/lib.sh"
q() { /usr/bin/python3 "$here/sq.py" "$1" "$2"; }

if ! why=$(hosts_usable); then
	echo "SKIP: cluster: $why (the test needs root, network namespaces, openssh-server, parallel, jq and rsync)" >&2
	echo "cluster: 0 passed, 0 failed, 1 skipped"
	exit 0
fi

# Short evaluations keep it quick; the rule is the same.
D=2
GENS=12
SEED=11
# not the default: it reaches the hosts only through parallel's --env
DENSITY=150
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

hosts_up 3 || { bad "the hosts did not come up"; exit 1; }
# the recipe's install step: each host's own copy, in its own home
on_client sh "$root/examples/cluster/install.sh" "$tmp/hosts" "$OYK_BIN" >"$tmp/out" 2>"$tmp/err"
eq "install exit" $? 0
eq "install: every host runs its copy" "$(sort "$tmp/out")" "$(printf 'h1\toyk-eval %s\nh2\toyk-eval %s\nh3\toyk-eval %s' \
	"$(oyk-eval --version | cut -d' ' -f2)" "$(oyk-eval --version | cut -d' ' -f2)" "$(oyk-eval --version | cut -d' ' -f2)")"
for k in 1 2 3; do
	eq "host $k: its own copy" "$(stat -c %U "$tmp/h$k/home/oyk/bin/oyk-eval" 2>&1)" "${tag}u$k"
done

oyk-evolve --db "$tmp/local.db" --seed $SEED --generations $GENS --duration $D --density $DENSITY -j 2 --quiet >/dev/null
fingerprint "$tmp/local.db" >"$tmp/f_local"
eq "local run" "$(q "$tmp/local.db" 'SELECT count(*) FROM generations')" $GENS

# parallel's own limits sit below oyk-evolve's: a lost host costs a job
# try, not an evaluator
export OYK_JOB_TIMEOUT=20 OYK_JOBLOG
EVAL="sh $root/examples/cluster/eval.sh $tmp/hosts"
evolve() { # NAME DB [oyk-evolve options]: in the client namespace, bounded
	name=$1 db=$2
	shift 2
	OYK_JOBLOG=$tmp/$name.joblog
	timeout -k 5 300 ip netns exec "$cl_ns" oyk-evolve --db "$db" --duration $D --quiet \
		--eval-timeout 60 --eval-cmd "$EVAL" "$@" >"$tmp/$name.ev" 2>"$tmp/$name.err"
}
same() { # NAME DB
	fingerprint "$2" >"$tmp/f_$1"
	if cmp -s "$tmp/f_local" "$tmp/f_$1"; then ok; else
		bad "$1: the record differs from the local run's ($(diff "$tmp/f_local" "$tmp/f_$1" | head -c 300))"
	fi
	eq "$1: integrity" "$(q "$2" 'PRAGMA integrity_check')" ok
}
# The job log has a line per job, for its last try: after the fault, no
# job was done on host K, and some were done before and after by others.
after_fault() { # NAME K FAULT_TIME
	eq "$1: jobs on host $2 after the fault" "$(awk -v h="h$2" -v t="$3" '$2 == h && $3 > t' "$tmp/$1.joblog" | wc -l | tr -d ' ')" 0
	[ "$(awk -v h="h$2" -v t="$3" '$2 == h && $3 < t' "$tmp/$1.joblog" | wc -l)" -gt 0 ] && ok || bad "$1: no job on host $2 before the fault"
	[ "$(awk -v h="h$2" -v t="$3" '$2 ~ /^h[0-9]$/ && $2 != h && $3 > t && $7 == 0' "$tmp/$1.joblog" | wc -l)" -gt 0 ] && ok || bad "$1: no job on the others after the fault"
}
hosts_used() { # NAME
	awk '$2 ~ /^h[0-9]$/ && $7 == 0 && $8 == 0 { print $2 }' "$tmp/$1.joblog" | sort -u | tr '\n' ' '
}
# Start a run, wait until generation 3 is done and host K is evaluating
# (a generation in flight there), then do FAULT.
faulty_run() { # NAME K FAULT...
	name=$1 k=$2
	shift 2
	evolve "$name" "$tmp/$name.db" --seed $SEED --generations $GENS --density $DENSITY &
	pid=$!
	i=0
	while [ $i -lt 1200 ] && ! grep -q '"generation":3,' "$tmp/$name.ev" 2>/dev/null; do
		sleep 0.05
		i=$((i + 1))
	done
	if host_busy "$k" 30; then ok; else bad "$name: host $k never busy"; fi
	t=$(date +%s.%N)
	"$@"
	wait "$pid"
	eq "$name: exit" $? 0
	same "$name" "$tmp/$name.db"
	after_fault "$name" "$k" "$t"
	echo "cluster: $name: $(($(date +%s) - ${t%.*})) s after the fault" >&2
}

# ---- every host well ----
t=$(date +%s)
evolve clean "$tmp/clean.db" --seed $SEED --generations $GENS --density $DENSITY
eq "clean: exit" $? 0
echo "cluster: clean: $GENS generations in $(($(date +%s) - t)) s" >&2
eq "clean: no message" "$(cat "$tmp/clean.err")" ""
same clean "$tmp/clean.db"
eq "clean: every host evaluated" "$(hosts_used clean)" "h1 h2 h3 "
eq "clean: no failed try" "$(awk '$7 != 0 || $8 != 0' "$tmp/clean.joblog" | grep -vc Exitval)" 0

# ---- one host killed: sshd and every process ----
faulty_run killed 2 host_kill 2
rm -f "$tmp/h2/sshd.pid"
host_sshd 2 || bad "host 2: sshd did not start again"

# ---- one host's link down ----
faulty_run link 1 ip -n "${tag}h1" link set "${tag}e1" down
ip -n "${tag}h1" link set "${tag}e1" up

# ---- one host answers garbage (a broken copy of its own) ----
mv "$tmp/h3/home/oyk/bin/oyk-eval" "$tmp/oyk-eval.h3"
printf '#!/bin/sh\ncat >/dev/null\necho "garbage from host 3"\necho "{\\"fitness\\": \\"fast\\"}"\n' >"$tmp/h3/home/oyk/bin/oyk-eval"
chmod 755 "$tmp/h3/home/oyk/bin/oyk-eval"
evolve garbage "$tmp/garbage.db" --seed $SEED --generations $GENS --density $DENSITY
eq "garbage: exit" $? 0
same garbage "$tmp/garbage.db"
eq "garbage: no job done on host 3" "$(hosts_used garbage)" "h1 h2 "
mv "$tmp/oyk-eval.h3" "$tmp/h3/home/oyk/bin/oyk-eval"

# ---- one host stopped (SIGSTOP): it hangs ----
faulty_run stopped 3 host_kill 3 STOP
host_kill 3 CONT

# ---- every host gone: a clean stop, then resumed to the same record ----
evolve gone "$tmp/gone.db" --seed $SEED --generations $GENS --density $DENSITY --eval-retries 1 &
pid=$!
i=0
while [ $i -lt 1200 ] && ! grep -q '"generation":3,' "$tmp/gone.ev" 2>/dev/null; do
	sleep 0.05
	i=$((i + 1))
done
host_busy 1 30 || host_busy 2 30 || true
for k in 1 2 3; do host_kill $k; done
wait "$pid"
eq "gone: exit" $? 1
grep -qE "^oyk-evolve: eval-cmd: [0-9]+ of 15 genomes of generation [0-9]+ got no valid answer in 2 tries \(([0-9a-f]{32} ?)+\); generation not committed$" "$tmp/gone.err" && ok || bad "gone: message: $(tail -1 "$tmp/gone.err")"
n=$(q "$tmp/gone.db" 'SELECT count(*) FROM generations')
[ "$n" -ge 4 ] && [ "$n" -lt $GENS ] && ok || bad "gone: $n generations committed"
eq "gone: whole generations" "$(q "$tmp/gone.db" 'SELECT count(*) FROM genomes')" $((20 + 15 * (n - 1)))
eq "gone: integrity" "$(q "$tmp/gone.db" 'PRAGMA integrity_check')" ok
for k in 1 2 3; do
	rm -f "$tmp/h$k/sshd.pid"
	host_sshd $k || bad "host $k: sshd did not start again"
done
evolve resumed "$tmp/gone.db" --resume
eq "gone: resume exit" $? 0
same resumed "$tmp/gone.db"

echo "cluster: $pass passed, $fail failed, $skip skipped"
[ "$fail" -eq 0 ]
