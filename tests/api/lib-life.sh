# lib-life.sh -- helpers for the lifecycle tests of htatd (tests/api/cancel.sh,
# restart.sh, worker-kill.sh, sigterm.sh, timeout.sh); POSIX sh, sourced:
#
#   . "$(dirname "$0")/lib-life.sh"
#   life_init                      # tools, B (build dir), T (temp dir), traps
#   life_wrapper                   # $T/sim-wrap: waits, then execs htat-sim
#   HTAT_TEST_DELAY=20; export HTAT_TEST_DELAY  # the wrappers' wait, from htatd's env
#   life_start --workers 1 --sim "$T/sim-wrap"   # sets PID and URL
#   release 1                      # end one wrapper's wait now
#   api POST /api/v1/simulations "$SETUP"; echo "$CODE $BODY"
#   wait_state ID running 5 && ...
#   ok "what" / nok "what" / check "what" COMMAND...
#   life_done                      # prints 1..N, exits non-zero on failure
#
# A real htatd on 127.0.0.1:0 with a state directory in $T; everything it
# and its workers leave behind is killed (by pid / process group of what
# was found under $T) and $T removed on exit.
#
# Run on its own (tests/run.sh runs every tests/api/*.sh) it is no test.
case ${0##*/} in
lib-life.sh)
	echo "1..0 # SKIP lib-life.sh is a library of the lifecycle tests, not a test"
	exit 0
	;;
esac

# A quick real run (~0.3 s).
SETUP='{"sex":"female","activity":"prone","hbe":{"mass_kg":1,"com_m":[0.02,0.05,0]}}'

TAP_N=0
TAP_FAILED=0
PID=
T=
LIFE_PIDS= # more background processes of the test, killed on exit

# ------------------------------------------------------------------ TAP ---

ok() {
	TAP_N=$((TAP_N + 1))
	echo "ok $TAP_N - $*"
}

nok() {
	TAP_N=$((TAP_N + 1))
	TAP_FAILED=$((TAP_FAILED + 1))
	echo "not ok $TAP_N - $*"
}

# check "what" COMMAND [ARG...]: ok when the command succeeds.
check() {
	_what=$1
	shift
	if "$@"; then ok "$_what"; else nok "$_what"; fi
}

# checks "what" 'SHELL CONDITION': ok when the condition (eval'd, so it
# may hold && and ||) is true.
checks() {
	if eval "$2"; then ok "$1"; else nok "$1"; fi
}

# diag TEXT...: a TAP comment.
diag() {
	printf '%s\n' "$*" | sed 's/^/# /'
}

# Print the plan; exit 1 when something failed (the EXIT trap cleans up).
life_done() {
	echo "1..$TAP_N"
	[ "$TAP_FAILED" -eq 0 ] && exit 0
	exit 1
}

# -------------------------------------------------------------- set-up ---

life_init() {
	for _c in jq curl sqlite3 bash mkfifo; do
		if ! command -v "$_c" >/dev/null 2>&1; then
			echo "not ok 1 - required tool '$_c' is not installed (need jq curl sqlite3 bash)"
			echo "1..1"
			exit 1
		fi
	done
	_sim=${HTAT_SIM:-build/htat-sim}
	B=$(cd "$(dirname "$_sim")" 2>/dev/null && pwd) || B=
	if [ -z "$B" ] || [ ! -x "$B/htatd" ] || [ ! -x "$B/htat-sim" ]; then
		echo "not ok 1 - htatd and htat-sim not found in $(dirname "$_sim") (set HTAT_SIM=BUILD/htat-sim)"
		echo "1..1"
		exit 1
	fi
	SIM=$B/htat-sim
	T=$(mktemp -d "${TMPDIR:-/tmp}/htat-life.XXXXXX")
	trap life_cleanup EXIT
	trap 'life_cleanup 130' INT
	trap 'life_cleanup 143' TERM
	LIFE_START=$(now_ms)
}

# Kill htatd and whatever is left under $T (by pid and process group of
# what was found), show the log when something failed, remove $T.
life_cleanup() {
	_rc=${1:-$?}
	trap - EXIT INT TERM
	for _p in $LIFE_PIDS; do
		kill -9 "$_p" 2>/dev/null
		wait "$_p" 2>/dev/null
	done
	if [ -n "$PID" ]; then
		kill -9 "$PID" 2>/dev/null
		wait "$PID" 2>/dev/null
	fi
	if [ -n "$T" ] && [ -d "$T" ]; then
		# a worker is its own process group (setsid): kill the group;
		# anything else only by its pid
		life_procs | while read -r _p _g _rest; do
			[ "$_p" = "$_g" ] && kill -9 "-$_g" 2>/dev/null
			kill -9 "$_p" 2>/dev/null
		done
		if [ "$TAP_FAILED" -gt 0 ] && [ -s "$T/htatd.log" ]; then
			echo "# htatd.log (last 40 lines):"
			tail -n 40 "$T/htatd.log" | sed 's/^/#   /'
		fi
		rm -rf "$T"
	fi
	exit "$_rc"
}

# Milliseconds since the epoch.
now_ms() {
	_t=$(date +%s%N)
	echo $((_t / 1000000))
}

# Milliseconds since t0 (an earlier now_ms).
since_ms() {
	echo $(($(now_ms) - $1))
}

# Deciseconds in a number of seconds ("2", "0.5").
ds() {
	awk -v s="$1" 'BEGIN { printf "%d\n", s * 10 + 0.5 }'
}

# $T/sim-wrap: the simulator wrapper.  It waits HTAT_TEST_DELAY seconds
# (default 3) with bash's builtin read on a fifo nothing writes to -- no
# child process -- unless $T/nodelay exists (saying so on stderr first), ignores SIGTERM when
# $T/ignoreterm exists, and then execs the real htat-sim with the same
# arguments.  A line written to $T/fifo ends one wait early.
life_wrapper() {
	mkfifo "$T/fifo" || return 1
	cat >"$T/sim-wrap" <<EOF
#!/bin/bash
if [ -e '$T/ignoreterm' ]; then trap '' TERM; fi
if [ ! -e '$T/nodelay' ]; then
	echo "sim-wrap: run \${PWD##*/} waits \${HTAT_TEST_DELAY:-3} s" >&2
	read -r -t "\${HTAT_TEST_DELAY:-3}" _line <>'$T/fifo'
fi
exec '$SIM' "\$@"
EOF
	chmod +x "$T/sim-wrap"
}

# release [N]: end the wait of N (default 1) waiting wrappers now: N lines
# into $T/fifo, opened read-write so that this never blocks.
release() {
	_k=${1:-1}
	while [ "$_k" -gt 0 ]; do
		printf 'go\n'
		_k=$((_k - 1))
	done 1<>"$T/fifo"
}

# --------------------------------------------------------------- htatd ---

# life_start [ARG...]: start htatd on $T/state (port 0) with the given
# extra arguments (--workers, --sim, --config ...) and wait for its port.
# Sets PID and URL; 1 when it does not come up within 10 s.
life_start() {
	rm -f "$T/port"
	"$B/htatd" --state-dir "$T/state" --listen 127.0.0.1:0 --port-file "$T/port" "$@" 2>>"$T/htatd.log" &
	PID=$!
	wait_port 10
}

# wait_port SECONDS: the port file appears (and htatd is still alive).
wait_port() {
	_n=$(ds "$1")
	while [ "$_n" -gt 0 ]; do
		if [ -s "$T/port" ]; then
			URL="http://127.0.0.1:$(cat "$T/port")"
			return 0
		fi
		pid_alive "$PID" || return 1
		sleep 0.1
		_n=$((_n - 1))
	done
	return 1
}

# pid_alive PID: the process exists and is not a zombie.
pid_alive() {
	[ -n "$1" ] || return 1
	_st=
	{ read -r _st </proc/"$1"/stat; } 2>/dev/null || return 1
	set -- ${_st##*) }
	[ "$1" != Z ] && [ "$1" != X ]
}

# wait_exit PID SECONDS: the process has ended within the time; then
# reaps it (it must be a child of this shell) and sets EXIT_RC.
wait_exit() {
	_p=$1
	_n=$(ds "$2")
	while pid_alive "$_p"; do
		[ "$_n" -le 0 ] && return 1
		sleep 0.1
		_n=$((_n - 1))
	done
	wait "$_p"
	EXIT_RC=$?
	[ "$_p" = "$PID" ] && PID=
	return 0
}

# life_stop: SIGTERM to htatd, up to 15 s, then SIGKILL.  0 when it exited 0.
life_stop() {
	[ -n "$PID" ] || return 0
	kill -TERM "$PID" 2>/dev/null
	if wait_exit "$PID" 15; then
		[ "$EXIT_RC" -eq 0 ]
		return
	fi
	kill -9 "$PID" 2>/dev/null
	wait "$PID" 2>/dev/null
	PID=
	return 1
}

# ----------------------------------------------------------------- API ---

# api METHOD PATH [JSON]: sets CODE (HTTP status, 000 when no answer),
# BODY and CTYPE (the Content-Type).
api() {
	_m=$1
	_path=$2
	rm -f "$T/resp" "$T/hdr"
	if [ $# -ge 3 ]; then
		CODE=$(curl -s -m 10 -o "$T/resp" -D "$T/hdr" -w '%{http_code}' -X "$_m" \
			-H 'Content-Type: application/json' --data-binary "$3" "$URL$_path")
	else
		CODE=$(curl -s -m 10 -o "$T/resp" -D "$T/hdr" -w '%{http_code}' -X "$_m" "$URL$_path")
	fi
	BODY=$(cat "$T/resp" 2>/dev/null)
	CTYPE=$(sed -n 's/^[Cc]ontent-[Tt]ype: *\([^;[:space:]]*\).*/\1/p' "$T/hdr" 2>/dev/null | tail -n 1)
}

# jf FILTER: jq -r FILTER over BODY.
jf() {
	printf '%s' "$BODY" | jq -r "$1" 2>/dev/null
}

# submit [SETUP]: POST one run; sets SID (empty on failure), CODE, BODY.
submit() {
	api POST /api/v1/simulations "${1:-$SETUP}"
	SID=
	[ "$CODE" = 201 ] && SID=$(jf .id)
	[ -n "$SID" ]
}

# submit_n N: POST a batch of N quick runs; sets IDS (space separated).
submit_n() {
	_b=$(jq -cn --argjson s "$SETUP" --argjson n "$1" '{simulations: [range($n) | $s]}')
	api POST /api/v1/simulations "$_b"
	IDS=
	[ "$CODE" = 201 ] && IDS=$(jf '.ids | map(tostring) | join(" ")')
	[ -n "$IDS" ]
}

# get_run ID: GET the run; sets CODE, BODY and RSTATE.
get_run() {
	api GET "/api/v1/simulations/$1"
	RSTATE=$(jf .state)
}

# wait_state ID STATE SECONDS: polls every 0.1 s; BODY and RSTATE are
# the last seen.
wait_state() {
	_n=$(ds "$3")
	while :; do
		get_run "$1"
		[ "$RSTATE" = "$2" ] && return 0
		[ "$_n" -le 0 ] && return 1
		sleep 0.1
		_n=$((_n - 1))
	done
}

# wait_all IDS STATE SECONDS: every run of the (space or newline separated) ids.
wait_all() {
	_ids=$1
	_want=$2
	_n=$(ds "$3")
	while :; do
		_all=1
		for _i in $_ids; do
			get_run "$_i"
			[ "$RSTATE" = "$_want" ] || { _all=0; break; }
		done
		[ "$_all" = 1 ] && return 0
		[ "$_n" -le 0 ] && return 1
		sleep 0.2
		_n=$((_n - 2))
	done
}

# health: GET /healthz into BODY/CODE.
health() {
	api GET /healthz
}

# wait_counts RUNNING QUEUED SECONDS: /healthz shows these queue counts.
wait_counts() {
	_n=$(ds "$3")
	while :; do
		health
		[ "$(jf .queue.running)" = "$1" ] && [ "$(jf .queue.queued)" = "$2" ] && return 0
		[ "$_n" -le 0 ] && return 1
		sleep 0.1
		_n=$((_n - 1))
	done
}

# db SQL: read the database (never writes it).
db() {
	sqlite3 -readonly -batch -noheader "$T/state/htatd.db" "$1"
}

# ----------------------------------------------------------- processes ---

# life_procs: live (not zombie) processes whose working directory or
# command line is under $T, htatd itself ($PID) left out, one a line:
#   PID PGRP STATE CWD CMDLINE
# The scans run in processes whose own arguments do not hold $T.
life_procs() {
	{
		ls -l /proc/[0-9]*/cwd 2>/dev/null |
			sed -n 's|.* /proc/\([0-9][0-9]*\)/cwd -> \(.*\)$|\1 \2|p' |
			while read -r _p _c; do
				case $_c in "$T" | "$T"/*) echo "$_p" ;; esac
			done
		printf '%s\n' "$T" | grep -l -a -F -f - /proc/[0-9]*/cmdline 2>/dev/null |
			sed -n 's|^/proc/\([0-9][0-9]*\)/cmdline$|\1|p'
	} | sort -un | while read -r _p; do
		[ "$_p" = "$PID" ] && continue
		[ "$_p" = "$$" ] && continue
		_st=
		{ read -r _st </proc/"$_p"/stat; } 2>/dev/null || continue
		set -- ${_st##*) }
		[ "$1" = Z ] && continue
		_c=$(readlink "/proc/$_p/cwd" 2>/dev/null)
		_cmd=$(tr '\0' ' ' <"/proc/$_p/cmdline" 2>/dev/null)
		echo "$_p $3 $1 ${_c:--} $_cmd"
	done
}

# worker_pid ID: the pid of the worker of run ID (the process group
# leader whose working directory is $T/state/runs/ID); empty when none.
# Only the working directories are scanned, so that it is quick.
worker_pid() {
	ls -l /proc/[0-9]*/cwd 2>/dev/null |
		sed -n "s|.* /proc/\([0-9][0-9]*\)/cwd -> $T/state/runs/$1\$|\1|p" |
		while read -r _p; do
			_st=
			{ read -r _st </proc/"$_p"/stat; } 2>/dev/null || continue
			set -- ${_st##*) }
			if [ "$3" = "$_p" ] && [ "$1" != Z ]; then
				echo "$_p"
				break
			fi
		done
}

# wait_worker ID SECONDS: sets WPID to the worker of run ID.
wait_worker() {
	_n=$(ds "$2")
	while :; do
		WPID=$(worker_pid "$1")
		[ -n "$WPID" ] && return 0
		[ "$_n" -le 0 ] && return 1
		sleep 0.1
		_n=$((_n - 1))
	done
}

# pgrp_alive PGID: some live (not zombie) process is in that process group.
pgrp_alive() {
	for _f in /proc/[0-9]*/stat; do
		_st=
		{ read -r _st <"$_f"; } 2>/dev/null || continue
		set -- ${_st##*) }
		if [ "$3" = "$PGID_WANTED" ] && [ "$1" != Z ]; then
			return 0
		fi
	done
	return 1
}

# wait_pgrp_gone PGID SECONDS
wait_pgrp_gone() {
	PGID_WANTED=$1
	_n=$(ds "$2")
	while pgrp_alive; do
		[ "$_n" -le 0 ] && return 1
		sleep 0.1
		_n=$((_n - 1))
	done
	return 0
}

# wait_no_procs SECONDS: nothing but htatd is left under $T.
wait_no_procs() {
	_n=$(ds "$1")
	while :; do
		LEFT=$(life_procs)
		[ -z "$LEFT" ] && return 0
		[ "$_n" -le 0 ] && return 1
		sleep 0.1
		_n=$((_n - 1))
	done
}
