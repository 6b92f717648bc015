#!/bin/sh
# timeout.sh -- the wall-time limit of a run (issue 4): with run_timeout_s
# = 1 and cancel_grace_s = 1, a run that would take 5 s fails with reason
# "timeout" within ~3 s, also when its worker ignores SIGTERM (then
# SIGKILL after the grace); htatd stays healthy and a short run still
# completes under the limit.
# Usage: HTAT_SIM=BUILD/htat-sim sh tests/api/timeout.sh
set -u
. "$(dirname "$0")/lib-life.sh"
life_init
life_wrapper || { nok "fifo and wrapper in $T"; life_done; }
printf 'run_timeout_s = 1\ncancel_grace_s = 1\n' >"$T/htatd.conf"

HTAT_TEST_DELAY=5
export HTAT_TEST_DELAY
if ! life_start --workers 2 --sim "$T/sim-wrap" --config "$T/htatd.conf"; then
	nok "htatd starts with run_timeout_s = 1, cancel_grace_s = 1"
	life_done
fi
ok "htatd starts with run_timeout_s = 1, cancel_grace_s = 1"

# timeout_case WHAT MAX_MS: submit a run; it must fail with reason timeout
# at most MAX_MS after it started (htatd's own started_at and finished_at,
# so that a slow test machine does not count).
timeout_case() {
	submit || { nok "$1: POST -> 201 (got $CODE)"; return; }
	id=$SID
	max=$2
	LAST_SIGNAL=
	wait_worker "$id" 3 || WPID=
	if ! wait_state "$id" failed 8; then
		nok "$1: run $id failed within 8 s (still $RSTATE)"
		return
	fi
	el=$(db "SELECT finished_at - started_at FROM runs WHERE id = $id")
	checks "$1: run $id failed $el ms after it started (at most $max)" '[ -n "$el" ] && [ "$el" -le "$max" ]'
	diag "error: $(printf '%s' "$BODY" | jq -c .error)"
	LAST_SIGNAL=$(jf .error.signal)
	check "$1: error.reason is \"timeout\" (got $(jf .error.reason))" [ "$(jf .error.reason)" = timeout ]
	msg=$(jf .error.message)
	case $msg in
	*wall-time*1*) ok "$1: error.message tells the limit: $msg" ;;
	*) nok "$1: error.message tells the wall-time limit of 1 s (got '$msg')" ;;
	esac
	if [ -n "$WPID" ]; then
		check "$1: the worker's process group $WPID is gone" wait_pgrp_gone "$WPID" 1
	else
		nok "$1: the worker was found in /proc"
	fi
	health
	checks "$1: /healthz is 200 ok afterwards (got $CODE $(jf .status))" \
		'[ "$CODE" = 200 ] && [ "$(jf .status)" = ok ]'
}

timeout_case "worker ends on SIGTERM" 3000
error_signal=$LAST_SIGNAL
check "the SIGTERM'd worker's error.signal is 15 (got $error_signal)" [ "$error_signal" = 15 ]

: >"$T/ignoreterm"
timeout_case "worker ignores SIGTERM" 3500
error_signal=$LAST_SIGNAL
check "the worker that ignored SIGTERM was killed with SIGKILL: error.signal 9 (got $error_signal)" \
	[ "$error_signal" = 9 ]
grep -q "run $id: still there after SIGTERM, SIGKILL" "$T/htatd.log"
check "htatd's log shows the SIGKILL after the grace" [ $? -eq 0 ]
rm -f "$T/ignoreterm"

# a real run (~0.3 s) is under the limit -- not in a sanitizer build
# ($HTAT_SANITIZE, set by make test), where the same run takes ~2 s, over
# the 1 s limit that the cases above need
: >"$T/nodelay"
if [ -n "${HTAT_SANITIZE:-}" ]; then
	TAP_N=$((TAP_N + 1))
	echo "ok $TAP_N - a short run under the 1 s limit ends done # SKIP sanitizer build (HTAT_SANITIZE=$HTAT_SANITIZE): a real run takes over 1 s"
	NDONE=0
else
	submit
	if [ -n "$SID" ] && wait_state "$SID" done 10; then
		ok "a short run under the 1 s limit ends done"
	else
		nok "a short run under the 1 s limit ends done (got $RSTATE: $(jf .error))"
	fi
	NDONE=1
fi
health
checks "/healthz: $NDONE done, 2 failed, nothing running (got $(printf '%s' "$BODY" | jq -c .queue 2>/dev/null))" \
	'[ "$CODE" = 200 ] && [ "$(jf ".queue | [.done, .failed, .running, .queued] | map(tostring) | join(\" \")")" = "$NDONE 2 0 0" ]'
check "htatd exits 0 on SIGTERM" life_stop
check "no process left under \$T" wait_no_procs 2

# A run over its limit whose worker is still going (it ignores SIGTERM and
# waits for the SIGKILL cancel_grace_s = 3 later) when a SIGTERM to htatd
# reaches its deadline (shutdown_grace_s = 1): it has exceeded its limit,
# so it must end failed with reason timeout, not be requeued as if the
# shutdown had interrupted it.
rm -f "$T/nodelay"
: >"$T/ignoreterm"
printf 'run_timeout_s = 1\ncancel_grace_s = 3\nshutdown_grace_s = 1\n' >"$T/drain.conf"
if ! life_start --workers 2 --sim "$T/sim-wrap" --config "$T/drain.conf"; then
	nok "htatd restarts with run_timeout_s = 1, cancel_grace_s = 3, shutdown_grace_s = 1"
	life_done
fi
ok "htatd restarts with run_timeout_s = 1, cancel_grace_s = 3, shutdown_grace_s = 1"
submit && X=$SID || X=
if [ -n "$X" ] && wait_state "$X" running 3; then
	ok "run $X is running"
else
	nok "run $X is running within 3 s (got $RSTATE)"
fi
n=0
until grep -q "run $X: over its wall-time limit" "$T/htatd.log" || [ "$n" -ge 30 ]; do
	sleep 0.1
	n=$((n + 1))
done
check "htatd's log shows run $X over its limit (SIGTERM sent)" grep -q "run $X: over its wall-time limit" "$T/htatd.log"
kill -TERM "$PID"
if wait_exit "$PID" 8; then
	check "htatd exits 0 (got $EXIT_RC)" [ "$EXIT_RC" = 0 ]
else
	nok "htatd exits within 8 s of SIGTERM"
	kill -9 "$PID"
	wait "$PID"
	PID=
fi
check "no worker left after the exit" wait_no_procs 2
n=$(db "SELECT state || ':' || ifnull(json_extract(error, '\$.reason'), 'null') FROM runs WHERE id = $X")
check "run $X, over its limit before the shutdown, ends failed with reason timeout (got state:reason '$n')" \
	[ "$n" = failed:timeout ]
life_done
