#!/bin/sh
# sigterm.sh -- SIGTERM to htatd (issue 4).  1: with shutdown_grace_s = 10
# the running run may finish (done), the queued ones are not started, new
# runs get 503 problem+json while draining, and htatd exits 0 within the
# grace period.  2: with shutdown_grace_s = 1 and a run that would take
# 10 s, htatd stops the worker, exits 0 promptly, and after a restart that
# run (requeued, the attempt given back) and the queued one complete.
# Usage: HTAT_SIM=BUILD/htat-sim sh tests/api/sigterm.sh
set -u
. "$(dirname "$0")/lib-life.sh"
life_init
life_wrapper || { nok "fifo and wrapper in $T"; life_done; }
printf 'shutdown_grace_s = 10\n' >"$T/grace10.conf"
printf 'shutdown_grace_s = 1\n' >"$T/grace1.conf"

# --- scenario 1: a long enough grace.  The run waits until released
# (release, lib-life.sh) or 20 s, so it is surely in the middle of its wait
# when the SIGTERM comes, and ends when the test says so.
HTAT_TEST_DELAY=20
export HTAT_TEST_DELAY
if ! life_start --workers 1 --sim "$T/sim-wrap" --config "$T/grace10.conf"; then
	nok "htatd starts with shutdown_grace_s = 10"
	life_done
fi
ok "htatd starts with shutdown_grace_s = 10"
submit && A=$SID
submit && Bq=$SID
submit && C=$SID
checks "3 runs submitted (ids ${A:-?} ${Bq:-?} ${C:-?})" '[ -n "${A:-}" ] && [ -n "${Bq:-}" ] && [ -n "${C:-}" ]'
[ -n "${C:-}" ] || life_done
check "run $A is running, the others queued" wait_counts 1 2 5
wait_worker "$A" 2 || WPID=
sleep 0.5

t0=$(now_ms)
kill -TERM "$PID"
sleep 0.3
api POST /api/v1/simulations "$SETUP"
checks "POST /api/v1/simulations while draining -> 503 problem+json (got $CODE $CTYPE)" \
	'[ "$CODE" = 503 ] && [ "$CTYPE" = application/problem+json ]'
checks "the 503 is a problem with status 503 and a detail (got $(printf '%s' "$BODY" | jq -c . 2>/dev/null))" \
	'[ "$(jf .status)" = 503 ] && [ -n "$(jf ".detail // empty")" ]'
api POST /api/v1/simulations "$(jq -cn --argjson s "$SETUP" '{simulations: [$s, $s]}')"
check "a batch POST while draining -> 503 (got $CODE)" [ "$CODE" = 503 ]
health
checks "/healthz while draining: status draining, workers.draining true (got $(jf .status), $(jf .workers.draining))" \
	'[ "$(jf .status)" = draining ] && [ "$(jf .workers.draining)" = true ]'
get_run "$A"
checks "GET of run $A still answers while draining: 200 running (got $CODE $RSTATE)" \
	'[ "$CODE" = 200 ] && [ "$RSTATE" = running ]'
sleep 0.5
check "htatd is still there, draining, while its run goes on ($(since_ms "$t0") ms after SIGTERM)" pid_alive "$PID"
release 1
t1=$(now_ms)
if wait_exit "$PID" 9; then
	el=$(since_ms "$t0")
	ok "htatd exits within the 10 s grace ($el ms after SIGTERM, $(since_ms "$t1") ms after its run was released)"
	check "its exit status is 0 (got $EXIT_RC)" [ "$EXIT_RC" = 0 ]
else
	nok "htatd exits within the 10 s grace"
	kill -9 "$PID"
	wait "$PID"
	PID=
fi
check "no worker left after the exit" wait_no_procs 2
n=$(db "SELECT state || ' ' || attempts FROM runs WHERE id = $A")
check "run $A finished during the grace: done, attempts 1 (got '$n')" [ "$n" = "done 1" ]
n=$(db "SELECT count(*) FROM results WHERE run_id = $A")
check "run $A has its result (got $n)" [ "$n" = 1 ]
n=$(db "SELECT group_concat(state || ':' || attempts || ':' || ifnull(started_at, 'null'), ' ') FROM (SELECT * FROM runs WHERE id IN ($Bq, $C) ORDER BY id)")
check "the queued runs were not started: queued, attempts 0, started_at null (got '$n')" \
	[ "$n" = "queued:0:null queued:0:null" ]
n=$(db "SELECT count(*) FROM runs")
check "the POSTs refused while draining added no run (got $n runs)" [ "$n" = 3 ]

# --- scenario 2: a short grace and a run that would take 10 s
HTAT_TEST_DELAY=10
export HTAT_TEST_DELAY
if ! life_start --workers 1 --sim "$T/sim-wrap" --config "$T/grace1.conf"; then
	nok "htatd restarts with shutdown_grace_s = 1"
	life_done
fi
ok "htatd restarts with shutdown_grace_s = 1"
if wait_state "$Bq" running 5; then
	ok "run $Bq is running"
else
	nok "run $Bq is running within 5 s (got $RSTATE)"
fi
wait_worker "$Bq" 2 || WPID=
check "worker of run $Bq found (pid ${WPID:-none})" [ -n "$WPID" ]
get_run "$C"
check "run $C is queued (got $RSTATE)" [ "$RSTATE" = queued ]
sleep 0.5
t0=$(now_ms)
kill -TERM "$PID"
if wait_exit "$PID" 6; then
	el=$(since_ms "$t0")
	checks "htatd exits promptly: $el ms after SIGTERM (grace 1 s; the run had ~9 s left)" '[ "$el" -le 4000 ]'
	check "its exit status is 0 (got $EXIT_RC)" [ "$EXIT_RC" = 0 ]
else
	nok "htatd exits within 6 s of SIGTERM with shutdown_grace_s = 1"
	kill -9 "$PID"
	wait "$PID"
	PID=
fi
if [ -n "$WPID" ]; then
	check "the worker of run $Bq (process group $WPID) is gone" wait_pgrp_gone "$WPID" 1
fi
check "no worker left after the exit" wait_no_procs 2
n=$(db "SELECT state || ':' || attempts || ':' || ifnull(error, 'null') || ':' || ifnull(started_at, 'null') FROM runs WHERE id = $Bq")
check "the stopped run $Bq is queued again, its attempt given back, no error (got '$n')" [ "$n" = "queued:0:null:null" ]
n=$(db "SELECT state || ':' || attempts FROM runs WHERE id = $C")
check "run $C is still queued and never started (got '$n')" [ "$n" = "queued:0" ]
grep -q "run $Bq: stopped by the shutdown, queued again" "$T/htatd.log"
check "htatd's log says run $Bq was stopped by the shutdown and queued again" [ $? -eq 0 ]

# --- restart without the delay: everything completes
: >"$T/nodelay"
if ! life_start --workers 1 --sim "$T/sim-wrap"; then
	nok "htatd restarts a third time"
	life_done
fi
ok "htatd restarts a third time"
if wait_all "$Bq $C" done 20; then
	ok "runs $Bq and $C end done"
else
	nok "runs $Bq and $C end done within 20 s (last $RSTATE: $BODY)"
fi
get_run "$Bq"
checks "run $Bq: done with attempts 1, the shutdown not counted as a failure (got $RSTATE, $(jf .attempts))" \
	'[ "$RSTATE" = done ] && [ "$(jf .attempts)" = 1 ]'
health
checks "/healthz: 3 done, nothing else (got $(printf '%s' "$BODY" | jq -c .queue 2>/dev/null))" \
	'[ "$(jf ".queue | [.done, .queued, .running, .failed, .canceled] | map(tostring) | join(\" \")")" = "3 0 0 0 0" ]'
n=$(db "SELECT count(*) FROM results")
check "3 result rows (got $n)" [ "$n" = 3 ]
n=$(db "PRAGMA integrity_check")
check "PRAGMA integrity_check is ok (got $n)" [ "$n" = ok ]
check "htatd exits 0 on SIGTERM" life_stop
check "no process left under \$T" wait_no_procs 2

# --- scenario 3: a run canceled just before the SIGTERM stays canceled.
# Its worker takes its time to go (it ignores SIGTERM, so it ends with the
# SIGKILL cancel_grace_s = 2 later); the shutdown's deadline (grace 0)
# passes meanwhile.  The user's cancel must win over "requeue the rest".
rm -f "$T/nodelay"
: >"$T/ignoreterm"
printf 'shutdown_grace_s = 0\ncancel_grace_s = 2\n' >"$T/grace0.conf"
HTAT_TEST_DELAY=20
export HTAT_TEST_DELAY
if ! life_start --workers 1 --sim "$T/sim-wrap" --config "$T/grace0.conf"; then
	nok "htatd restarts with shutdown_grace_s = 0, cancel_grace_s = 2"
	life_done
fi
ok "htatd restarts with shutdown_grace_s = 0, cancel_grace_s = 2"
submit && E=$SID || E=
if [ -n "$E" ] && wait_state "$E" running 5; then
	ok "run $E is running"
else
	nok "run $E is running within 5 s (got $RSTATE)"
fi
api POST "/api/v1/simulations/$E/cancel"
check "cancel of running run $E -> 202 (got $CODE)" [ "$CODE" = 202 ]
sleep 0.3
t0=$(now_ms)
kill -TERM "$PID"
if wait_exit "$PID" 8; then
	el=$(since_ms "$t0")
	checks "htatd exits 0 $el ms after SIGTERM (got $EXIT_RC)" '[ "$EXIT_RC" = 0 ]'
else
	nok "htatd exits within 8 s of SIGTERM"
	kill -9 "$PID"
	wait "$PID"
	PID=
fi
check "no worker left after the exit" wait_no_procs 2
n=$(db "SELECT state || ':' || attempts || ':' || cancel_requested FROM runs WHERE id = $E")
check "run $E, canceled before the shutdown, is canceled in the database (got state:attempts:cancel_requested '$n')" \
	[ "${n%%:*}" = canceled ]
rm -f "$T/ignoreterm"
: >"$T/nodelay"
if life_start --workers 1 --sim "$T/sim-wrap"; then
	sleep 2 # time to (wrongly) run it again
	get_run "$E"
	check "after a restart, canceled run $E is not run again (got $RSTATE, attempts $(jf .attempts))" \
		[ "$RSTATE" = canceled ]
	check "htatd exits 0 on SIGTERM" life_stop
else
	nok "htatd restarts a fifth time"
fi
check "no process left under \$T" wait_no_procs 2
life_done
