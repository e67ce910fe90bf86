# A single-node Slurm cluster for the Slurm test (sourced; POSIX sh):
# munged, slurmctld and slurmd (two CPUs) of Debian's slurm-wlm and
# munge, with a config, key, state and logs of their own under $tmp, on
# the loopback of a network namespace made here (so its ports clash with
# no one's). Needs root.
#
#   slurm_usable      why not, on stdout, and 1; or 0
#   slurm_up          start it; 0 once the node is idle
#   in_slurm CMD...   run CMD in its namespace with SLURM_CONF set
#   slurm_cleanup     end its processes, remove the namespace

sl_tag=oyk19s$$
sl_ns=$sl_tag

slurm_usable() {
	[ "$(id -u)" = 0 ] || { echo "not root"; return 1; }
	for t in ip munged slurmctld slurmd srun sbatch scancel scontrol sinfo squeue; do
		command -v "$t" >/dev/null 2>&1 || { echo "no $t (Debian's slurm-wlm and munge)"; return 1; }
	done
	return 0
}

in_slurm() {
	ip netns exec "$sl_ns" env SLURM_CONF="$tmp/slurm/slurm.conf" "$@"
}

slurm_up() {
	s=$tmp/slurm
	mkdir -p "$s/state" "$s/spool" "$s/munge"
	chmod 700 "$s/munge"
	ip netns add "$sl_ns" || return 1
	ip -n "$sl_ns" link set lo up
	# Slurm resolves even 127.0.0.1 with AI_ADDRCONFIG, which fails where
	# only loopback is up: one address of the namespace's own, on a veth
	# pair with both ends inside it
	ip -n "$sl_ns" link add "${sl_tag}a" type veth peer name "${sl_tag}b" || return 1
	ip -n "$sl_ns" addr add 10.219.200.1/24 dev "${sl_tag}a"
	ip -n "$sl_ns" link set "${sl_tag}a" up
	ip -n "$sl_ns" link set "${sl_tag}b" up
	# munge: a key of its own (1 kB of random bytes), its own socket
	dd if=/dev/urandom of="$s/munge/key" bs=1024 count=1 2>/dev/null
	chmod 400 "$s/munge/key"
	ip netns exec "$sl_ns" munged --force --key-file="$s/munge/key" \
		--socket="$s/munge/sock" --pid-file="$s/munge/pid" \
		--log-file="$s/munge/log" --seed-file="$s/munge/seed" || {
		echo "slurm: munged did not start: $(cat "$s/munge/log" 2>/dev/null)"
		return 1
	}
	node=$(hostname -s)
	cat >"$s/slurm.conf" <<-EOF
		ClusterName=oyktest
		SlurmctldHost=$node(127.0.0.1)
		SlurmctldPort=6817
		SlurmdPort=6818
		SlurmUser=root
		SlurmdUser=root
		AuthType=auth/munge
		CredType=cred/munge
		AuthInfo=socket=$s/munge/sock
		StateSaveLocation=$s/state
		SlurmdSpoolDir=$s/spool
		SlurmctldPidFile=$s/slurmctld.pid
		SlurmdPidFile=$s/slurmd.pid
		SlurmctldLogFile=$s/slurmctld.log
		SlurmdLogFile=$s/slurmd.log
		SlurmctldDebug=info
		SlurmdDebug=info
		ProctrackType=proctrack/linuxproc
		TaskPlugin=task/none
		SelectType=select/cons_tres
		SelectTypeParameters=CR_CPU
		SchedulerType=sched/backfill
		JobAcctGatherType=jobacct_gather/none
		AccountingStorageType=accounting_storage/none
		JobCompType=jobcomp/none
		MpiDefault=none
		SwitchType=switch/none
		ReturnToService=2
		SlurmctldTimeout=30
		SlurmdTimeout=30
		InactiveLimit=0
		MinJobAge=300
		KillWait=2
		Waittime=0
		JobRequeue=1
		NodeName=$node NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
		PartitionName=oyk Nodes=$node Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
	EOF
	printf 'CgroupPlugin=%s\nIgnoreSystemd=yes\n' "${OYK_SLURM_CGROUP:-cgroup/v1}" >"$s/cgroup.conf"
	in_slurm slurmctld -i || { echo "slurm: slurmctld did not start: $(tail -5 "$s/slurmctld.log" 2>/dev/null)"; return 1; }
	in_slurm slurmd -N "$node" || { echo "slurm: slurmd did not start: $(tail -5 "$s/slurmd.log" 2>/dev/null)"; return 1; }
	i=0
	while [ "$i" -lt 60 ]; do
		st=$(in_slurm timeout 5 sinfo -h -o %T 2>/dev/null)
		[ "$st" = idle ] && return 0
		sleep 0.5
		i=$((i + 1))
	done
	echo "slurm: the node is '$st', not idle, after 30 s or more: $(tail -3 "$s/slurmctld.log" 2>/dev/null) / $(tail -3 "$s/slurmd.log" 2>/dev/null)"
	return 1
}

slurm_cleanup() { # (also after a slurm_up run in a subshell)
	[ -e "/run/netns/$sl_ns" ] || return 0
	for p in $(ip netns pids "$sl_ns" 2>/dev/null); do
		kill -KILL "$p" 2>/dev/null
	done
	ip netns del "$sl_ns" 2>/dev/null
}
