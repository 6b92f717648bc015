#!/bin/sh
# cluster.sh -- start or stop a real single-node Slurm cluster for tests
# (../shared/reference/slurm-single-node.md): munged, slurmctld and slurmd
# on localhost with a minimal slurm.conf written into DIR.
#
#   sh tests/slurm/cluster.sh start DIR   prints SLURM_CONF=DIR/slurm.conf once the node is idle
#   sh tests/slurm/cluster.sh stop DIR    cancels DIR's jobs, stops what start started
#
# Exit status of start: 0 = running; 3 = Slurm cannot start on this machine
# (not installed, not root, no munge key, a daemon that dies or a node that
# is not idle within HTAT_SLURM_START_S seconds, 30 by default), with the
# reason on stderr and everything it had started stopped again; 2 = usage.
# DIR must be an absolute path without white space (slurm.conf cannot quote).
# A munged that already answers is used and left alone; one started here is
# stopped by stop.  Ports: the first free pair from 6817/6818 upwards, so
# that two clusters (two DIRs) can run side by side.  Nothing outside DIR
# is written except /run/munge (created for munged when missing).
set -u

usage() {
	echo "usage: $0 start|stop DIR (DIR absolute, no white space)" >&2
	exit 2
}

# cannot MESSAGE: say why Slurm cannot start here, undo, exit 3.
cannot() {
	echo "cluster.sh: Slurm cannot start here: $*" >&2
	stop_daemons
	exit 3
}

# listening PORT: 0 when something listens on TCP port PORT.
listening() {
	ss -Htln 2>/dev/null | awk -v p=":$1" '{ n = length($4) - length(p) + 1; if (substr($4, n) == p) f = 1 } END { exit !f }'
}

# alive PIDFILE: 0 when the process whose pid is in PIDFILE runs.
alive() {
	[ -s "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null
}

# stop_pid PIDFILE: TERM, up to 10 s, then KILL; removes PIDFILE.
stop_pid() {
	[ -s "$1" ] || return 0
	pid=$(cat "$1")
	if kill -TERM "$pid" 2>/dev/null; then
		i=0
		while kill -0 "$pid" 2>/dev/null && [ $i -lt 40 ]; do
			sleep 0.25
			i=$((i + 1))
		done
		kill -KILL "$pid" 2>/dev/null
	fi
	rm -f "$1"
}

stop_daemons() {
	if [ -s "$D/slurm.conf" ] && alive "$D/ctld.bgpid"; then
		# jobs still running would otherwise outlive slurmd (slurmstepd is its own process)
		ids=$(SLURM_CONF="$D/slurm.conf" timeout 10 squeue -h -o %i 2>/dev/null)
		if [ -n "$ids" ]; then
			# shellcheck disable=SC2086 # one argument per job id
			SLURM_CONF="$D/slurm.conf" timeout 10 scancel $ids 2>/dev/null
			i=0
			while [ -n "$(SLURM_CONF="$D/slurm.conf" timeout 10 squeue -h -o %i 2>/dev/null)" ] && [ $i -lt 40 ]; do
				sleep 0.25
				i=$((i + 1))
			done
		fi
	fi
	stop_pid "$D/slurmd.bgpid"
	stop_pid "$D/ctld.bgpid"
	if [ -f "$D/munged.ours" ]; then
		stop_pid /run/munge/munged.pid
		rm -f "$D/munged.ours"
	fi
}

start() {
	for c in munged munge unmunge slurmctld slurmd sinfo squeue sbatch scancel scontrol; do
		command -v "$c" >/dev/null 2>&1 ||
			cannot "$c is not installed (apt-get install -y slurm-wlm munge)"
	done
	[ "$(id -u)" -eq 0 ] || cannot "slurmd must run as root (this is uid $(id -u))"
	[ -r /etc/munge/munge.key ] || cannot "/etc/munge/munge.key is missing (reinstall munge)"
	if alive "$D/ctld.bgpid" || alive "$D/slurmd.bgpid"; then
		echo "cluster.sh: a cluster of $D is already running; stop it first" >&2
		exit 2
	fi
	mkdir -p "$D/state" "$D/spool" "$D/log" || cannot "cannot create $D"

	# munged: the one running, or ours
	if ! (munge -n | unmunge) >/dev/null 2>&1; then
		mkdir -p /run/munge && chown munge:munge /run/munge || cannot "cannot create /run/munge"
		su -s /bin/sh munge -c munged >"$D/log/munged.out" 2>&1 ||
			cannot "munged did not start: $(cat "$D/log/munged.out")"
		: >"$D/munged.ours"
		i=0
		until (munge -n | unmunge) >/dev/null 2>&1; do
			[ $i -lt 40 ] || cannot "munged does not answer: $(cat "$D/log/munged.out")"
			sleep 0.25
			i=$((i + 1))
		done
	fi

	node=$(hostname -s)
	hw=$(slurmd -C 2>/dev/null | head -n 1)
	[ -n "$hw" ] || cannot "slurmd -C printed nothing"
	# slurmd -C: NodeName=x CPUs=2 Boards=1 SocketsPerBoard=1 CoresPerSocket=2 ThreadsPerCore=1 RealMemory=N
	val() { printf '%s\n' "$hw" | tr ' ' '\n' | sed -n "s/^$1=//p"; }
	cpus=$(val CPUs)
	sockets=$(val SocketsPerBoard)
	cores=$(val CoresPerSocket)
	threads=$(val ThreadsPerCore)
	mem=$(val RealMemory)
	[ -n "$cpus" ] && [ -n "$cores" ] && [ -n "$mem" ] || cannot "cannot read slurmd -C: $hw"

	port=6817
	while listening $port || listening $((port + 1)); do
		port=$((port + 2))
		[ $port -lt 6900 ] || cannot "no free TCP port pair between 6817 and 6900"
	done

	cat >"$D/slurm.conf" <<EOF
# written by tests/slurm/cluster.sh
ClusterName=htattest
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$D/log/jobcomp.txt
MailProg=/bin/true
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
# schedule a batch job when it is submitted, not up to 3 s later (the
# default batch_sched_delay): about 2 s less per run in the tests
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool/slurmd-%n
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus Sockets=${sockets:-1} CoresPerSocket=$cores ThreadsPerCore=${threads:-1} RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
	SLURM_CONF="$D/slurm.conf"
	export SLURM_CONF
	setsid nohup slurmctld -D -f "$SLURM_CONF" >"$D/log/slurmctld.out" 2>&1 </dev/null &
	echo $! >"$D/ctld.bgpid"
	setsid nohup slurmd -D -f "$SLURM_CONF" >"$D/log/slurmd.out" 2>&1 </dev/null &
	echo $! >"$D/slurmd.bgpid"

	limit=${HTAT_SLURM_START_S:-30}
	i=0
	state=
	while [ $i -lt $((limit * 4)) ]; do
		state=$(timeout 5 sinfo -h -o %T 2>/dev/null)
		[ "$state" = idle ] && break
		alive "$D/ctld.bgpid" || cannot "slurmctld died: $(tail -n 5 "$D/log/slurmctld.log" "$D/log/slurmctld.out" 2>/dev/null)"
		alive "$D/slurmd.bgpid" || cannot "slurmd died: $(tail -n 5 "$D/log/slurmd.log" "$D/log/slurmd.out" 2>/dev/null)"
		sleep 0.25
		i=$((i + 1))
	done
	[ "$state" = idle ] ||
		cannot "the node is not idle after ${limit} s (sinfo: '${state}'): $(tail -n 5 "$D/log/slurmctld.log" 2>/dev/null)"
	echo "SLURM_CONF=$SLURM_CONF"
}

[ $# -eq 2 ] || usage
D=$2
case $D in
/*) ;;
*) usage ;;
esac
case $D in
*[[:space:]]*) usage ;;
esac
case $1 in
start) start ;;
stop) stop_daemons ;;
*) usage ;;
esac
