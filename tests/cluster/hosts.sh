# Test hosts in network namespaces, for the cluster test and benchmark
# (sourced; POSIX sh). Each host is a namespace of its own with a veth
# link to a client namespace (where oyk-evolve, parallel and ssh run), a
# private address of the test's own (10.219.K.2, the client's end
# 10.219.K.1), Debian's sshd started with a config, host key, user and
# home folder of its own, and its own copy of oyk-eval in that home.
# Nothing leaves the machine: every address is in a namespace made here.
#
# The caller sets tmp (a folder of its own, removed by the caller) and
# calls hosts_cleanup from its EXIT trap. Needs root, ip (iproute2),
# /usr/sbin/sshd (openssh-server), ssh-keygen, useradd.
#
#   hosts_up N          make hosts 1..N and the client namespace
#   on_client CMD...    run CMD in the client namespace
#   host_pids K         the pids of host K's processes
#   hosts_cleanup       end every process in the namespaces, remove them
#                       and the users

tag=oyk19$$
cl_ns=${tag}c
cl_hosts=0

hosts_usable() {
	[ "$(id -u)" = 0 ] || { echo "not root"; return 1; }
	for t in ip /usr/sbin/sshd ssh ssh-keygen useradd userdel parallel jq rsync; do
		command -v "$t" >/dev/null 2>&1 || { echo "no $t"; return 1; }
	done
	ip netns add "${tag}probe" 2>/dev/null || { echo "cannot make a network namespace"; return 1; }
	ip netns del "${tag}probe"
	return 0
}

hosts_up() { # N
	chmod 755 "$tmp"
	mkdir -p /run/sshd # sshd's privilege separation folder
	ssh-keygen -q -t ed25519 -N '' -C oyk-test-client -f "$tmp/client_key" || return 1
	: >"$tmp/known_hosts"
	: >"$tmp/hosts"
	ip netns add "$cl_ns" || return 1
	ip -n "$cl_ns" link set lo up
	{
		echo "Host *"
		echo "  IdentityFile $tmp/client_key"
		echo "  IdentitiesOnly yes"
		echo "  UserKnownHostsFile $tmp/known_hosts"
		echo "  StrictHostKeyChecking yes"
		echo "  BatchMode yes"
		echo "  LogLevel ERROR"
		# a host that is gone or stopped fails fast, not after TCP's
		# minutes: the connection (and the banner) within 2 s, a
		# silent server dropped after 3 s
		echo "  ConnectTimeout 2"
		echo "  ServerAliveInterval 1"
		echo "  ServerAliveCountMax 3"
		# one connection per host, shared by the jobs
		echo "  ControlMaster auto"
		echo "  ControlPath $tmp/cm-%C"
		echo "  ControlPersist 60"
	} >"$tmp/ssh_config.all"
	: >"$tmp/ssh_config"
	k=1
	while [ "$k" -le "$1" ]; do
		host_up "$k" || return 1
		k=$((k + 1))
	done
	cat "$tmp/ssh_config.all" >>"$tmp/ssh_config"
	OYK_SSH="ssh -F $tmp/ssh_config"
	export OYK_SSH
}

host_up() { # K
	k=$1 h=$tmp/h$1 ns=${tag}h$1 user=${tag}u$1
	mkdir -p "$h"
	ip netns add "$ns" || return 1
	cl_hosts=$k
	ip -n "$ns" link set lo up
	ip link add "${tag}c$k" netns "$cl_ns" type veth peer name "${tag}e$k" netns "$ns" || return 1
	ip -n "$cl_ns" addr add "10.219.$k.1/24" dev "${tag}c$k"
	ip -n "$ns" addr add "10.219.$k.2/24" dev "${tag}e$k"
	ip -n "$cl_ns" link set "${tag}c$k" up
	ip -n "$ns" link set "${tag}e$k" up
	# its user and home ("*": no password, and not a locked account,
	# which sshd would refuse without PAM)
	useradd -M -d "$h/home" -s /bin/sh -p '*' "$user" || return 1
	mkdir -p "$h/home/.ssh"
	cp "$tmp/client_key.pub" "$h/home/.ssh/authorized_keys"
	chmod 700 "$h/home/.ssh"
	chmod 600 "$h/home/.ssh/authorized_keys"
	chown -R "$user:" "$h/home"
	chmod 755 "$h" "$h/home"
	ssh-keygen -q -t ed25519 -N '' -C "oyk-test-host$k" -f "$h/host_key" || return 1
	echo "10.219.$k.2 $(cut -d' ' -f1,2 "$h/host_key.pub")" >>"$tmp/known_hosts"
	cat >"$h/sshd_config" <<-EOF
		ListenAddress 10.219.$k.2
		Port 22
		HostKey $h/host_key
		PidFile $h/sshd.pid
		AllowUsers $user
		PermitRootLogin no
		PasswordAuthentication no
		KbdInteractiveAuthentication no
		UsePAM no
		MaxStartups 100:30:200
		MaxSessions 100
		LogLevel ERROR
	EOF
	host_sshd "$k" || return 1
	{
		echo "Host h$k"
		echo "  HostName 10.219.$k.2"
		echo "  User $user"
	} >>"$tmp/ssh_config"
	echo "1/h$k" >>"$tmp/hosts"
}

host_sshd() { # K: start (or start again) host K's sshd, and wait for it
	ip netns exec "${tag}h$1" /usr/sbin/sshd -f "$tmp/h$1/sshd_config" -E "$tmp/h$1/sshd.log" || return 1
	i=0
	while [ "$i" -lt 100 ]; do
		[ -s "$tmp/h$1/sshd.pid" ] && return 0
		sleep 0.05
		i=$((i + 1))
	done
	echo "host $1: sshd did not start: $(cat "$tmp/h$1/sshd.log")" >&2
	return 1
}

on_client() {
	ip netns exec "$cl_ns" "$@"
}

host_pids() { # K
	ip netns pids "${tag}h$1" 2>/dev/null
}

# Wait (at most S seconds) until host K runs an oyk-eval: a generation is
# in flight there.
host_busy() { # K S
	i=0
	while [ "$i" -lt $(($2 * 50)) ]; do
		for p in $(host_pids "$1"); do
			case $(cat "/proc/$p/comm" 2>/dev/null) in
			oyk-eval) return 0 ;;
			esac
		done
		sleep 0.02
		i=$((i + 1))
	done
	return 1
}

host_kill() { # K [SIGNAL]: every process of host K
	for p in $(host_pids "$1"); do
		kill "-${2:-KILL}" "$p" 2>/dev/null
	done
}

hosts_cleanup() {
	for ns in "$cl_ns" $(k=1; while [ "$k" -le "$cl_hosts" ]; do echo "${tag}h$k"; k=$((k + 1)); done); do
		ip netns pids "$ns" >/dev/null 2>&1 || continue
		for p in $(ip netns pids "$ns"); do
			kill -KILL "$p" 2>/dev/null
		done
	done
	k=1
	while [ "$k" -le "$cl_hosts" ]; do
		ip netns del "${tag}h$k" 2>/dev/null
		userdel "${tag}u$k" 2>/dev/null
		k=$((k + 1))
	done
	ip netns del "$cl_ns" 2>/dev/null
	cl_hosts=0
}
