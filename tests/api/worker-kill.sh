#!/bin/sh
# worker-kill.sh -- kill -9 of one worker (issue 4): its run fails with
# reason "signal", signal 9 and a message naming SIGKILL; the other runs
# go on to done; htatd keeps answering /healthz with 200 throughout.
# Usage: HTAT_SIM=BUILD/htat-sim sh tests/api/worker-kill.sh
set -u
. "$(dirname "$0")/lib-life.sh"
life_init
life_wrapper || { nok "fifo and wrapper in $T"; life_done; }

HTAT_TEST_DELAY=20 # the other two are released (lib-life.sh) after the kill
export HTAT_TEST_DELAY
if ! life_start --workers 3 --sim "$T/sim-wrap"; then
	nok "htatd starts and writes its port file"
	life_done
fi
ok "htatd starts and writes its port file"

submit_n 3
check "POST a batch of 3 -> 201 (got $CODE)" [ "$(echo $IDS | wc -w)" -eq 3 ]
[ -n "$IDS" ] || life_done
set -- $IDS
K=$1
OTHERS="$2 $3"
check "all 3 runs running" wait_counts 3 0 3

# /healthz polled in the background while the worker dies and the rest run
: >"$T/health.codes"
(
	while [ ! -e "$T/health.stop" ]; do
		curl -s -m 2 -o /dev/null -w '%{http_code}\n' "$URL/healthz" >>"$T/health.codes"
		sleep 0.1
	done
) &
POLLER=$!
LIFE_PIDS="$LIFE_PIDS $POLLER"

if wait_worker "$K" 2; then
	ok "worker of run $K found: pid $WPID"
	t0=$(now_ms)
	kill -9 "$WPID"
	if wait_state "$K" failed 3; then
		ok "run $K is failed $(since_ms "$t0") ms after kill -9 of its worker"
	else
		nok "run $K is failed within 3 s of kill -9 of its worker (still $RSTATE)"
	fi
	diag "error: $(printf '%s' "$BODY" | jq -c .error)"
	check "error.reason is \"signal\" (got $(jf .error.reason))" [ "$(jf .error.reason)" = signal ]
	check "error.signal is 9 (got $(jf .error.signal))" [ "$(jf .error.signal)" = 9 ]
	msg=$(jf .error.message)
	case $msg in
	*SIGKILL*) ok "error.message names the signal: $msg" ;;
	*) nok "error.message names the signal SIGKILL (got '$msg')" ;;
	esac
	tail=$(jf .error.stderr_tail)
	case $tail in
	*"sim-wrap: run $K waits"*) ok "error.stderr_tail holds the worker's stderr" ;;
	*) nok "error.stderr_tail holds the worker's stderr ('sim-wrap: run $K waits ...'; got '$tail')" ;;
	esac
	checks "the failed run has finished_at and attempts 1 (got $(jf .finished_at), $(jf .attempts))" \
		'[ "$(jf .finished_at)" != null ] && [ "$(jf .attempts)" = 1 ]'
	check "the killed worker's process group $WPID is gone" wait_pgrp_gone "$WPID" 1
else
	nok "worker of run $K found"
fi

release 2
if wait_all "$OTHERS" done 20; then
	ok "the other runs ($OTHERS) go on to done"
else
	nok "the other runs ($OTHERS) go on to done within 20 s (last: $RSTATE)"
fi
get_run "$K"
check "run $K stays failed (got $RSTATE)" [ "$RSTATE" = failed ]

: >"$T/health.stop"
wait "$POLLER"
LIFE_PIDS=
total=$(wc -l <"$T/health.codes")
bad=$(grep -cv '^200$' "$T/health.codes")
checks "/healthz answered 200 to all $total polls during the scenario ($bad not)" '[ "$total" -gt 5 ] && [ "$bad" -eq 0 ]'
health
checks "/healthz: 2 done, 1 failed, nothing running" \
	'[ "$CODE" = 200 ] && [ "$(jf ".queue | [.done, .failed, .running, .queued] | map(tostring) | join(\" \")")" = "2 1 0 0" ]'

# htatd still takes and runs work
: >"$T/nodelay"
submit
if [ -n "$SID" ] && wait_state "$SID" done 15; then
	ok "a new run after the kill ends done"
else
	nok "a new run after the kill ends done within 15 s (got $RSTATE)"
fi

check "htatd exits 0 on SIGTERM" life_stop
check "no process left under \$T" wait_no_procs 2
life_done
