#!/bin/sh
# cancel.sh -- cancel and retry (issue 4): a running run is canceled, its
# worker's whole process group is gone within 2 s and the run is canceled;
# a retry queues it again and it ends done; a queued run is canceled at
# once without ever starting; canceling a done run changes nothing.
# One worker, so that the second run stays queued behind the first.
# Usage: HTAT_SIM=BUILD/htat-sim sh tests/api/cancel.sh
set -u
. "$(dirname "$0")/lib-life.sh"
life_init
life_wrapper || { nok "fifo and wrapper in $T"; life_done; }

HTAT_TEST_DELAY=30 # longer than the test: only a cancel ends the wait
export HTAT_TEST_DELAY
if ! life_start --workers 1 --sim "$T/sim-wrap"; then
	nok "htatd starts and writes its port file"
	life_done
fi
ok "htatd starts and writes its port file"

# A: the run that gets canceled while running; Q: queued behind it.
submit && A=$SID || A=
check "POST a run -> 201 with an id" [ -n "$A" ]
submit && Q=$SID || Q=
check "POST a second run -> 201 with an id" [ -n "$Q" ]
[ -n "$A" ] && [ -n "$Q" ] || life_done

check "run $A is running within 5 s" wait_state "$A" running 5
if wait_worker "$A" 3; then
	ok "worker of run $A found: pid $WPID, cwd \$T/state/runs/$A, its own process group"
else
	nok "worker of run $A found (a process group leader with cwd \$T/state/runs/$A)"
	life_procs | sed 's/^/# /'
fi
get_run "$Q"
check "run $Q is queued while the only worker is busy" [ "$RSTATE" = queued ]

# --- cancel of a queued run: 200, canceled at once, never started
api POST "/api/v1/simulations/$Q/cancel"
check "cancel of queued run $Q -> 200 (got $CODE)" [ "$CODE" = 200 ]
check "the cancel's answer shows run $Q canceled (got $(jf .state))" [ "$(jf .state)" = canceled ]
get_run "$Q"
checks "run $Q is canceled at once, started_at null, attempts 0 (got $RSTATE, $(jf .started_at), $(jf .attempts))" \
	'[ "$RSTATE" = canceled ] && [ "$(jf .started_at)" = null ] && [ "$(jf .attempts)" = 0 ]'

# --- cancel of the running run: 202, process group gone within 2 s
t0=$(now_ms)
api POST "/api/v1/simulations/$A/cancel"
check "cancel of running run $A -> 202 (got $CODE)" [ "$CODE" = 202 ]
if [ -n "$WPID" ]; then
	if wait_pgrp_gone "$WPID" 2; then
		ok "process group $WPID of run $A gone after $(since_ms "$t0") ms"
	else
		nok "process group $WPID of run $A gone within 2 s"
		life_procs | sed 's/^/# /'
	fi
else
	nok "process group of run $A gone within 2 s (no worker pid known)"
fi
if wait_state "$A" canceled 2; then
	ok "run $A is canceled $(since_ms "$t0") ms after the cancel"
else
	nok "run $A is canceled within 2 s of the cancel (still $RSTATE)"
fi
checks "canceled run $A has finished_at and no error (got $(jf .finished_at), $(jf .error))" \
	'[ "$(jf .finished_at)" != null ] && [ "$(jf .error)" = null ]'
check "no worker left under \$T after the cancel" wait_no_procs 2
api POST "/api/v1/simulations/$A/cancel"
checks "a second cancel of canceled run $A -> 200, still canceled (got $CODE, $(jf .state))" \
	'[ "$CODE" = 200 ] && [ "$(jf .state)" = canceled ]'

# --- retry: 200 queued, then done (no delay any more)
: >"$T/nodelay"
api POST "/api/v1/simulations/$A/retry"
check "retry of canceled run $A -> 200 (got $CODE)" [ "$CODE" = 200 ]
check "the retry's answer shows run $A queued (got $(jf .state))" [ "$(jf .state)" = queued ]
if wait_state "$A" done 20; then
	ok "retried run $A ends done"
else
	nok "retried run $A ends done within 20 s (last $RSTATE: $BODY)"
fi
checks "done run $A has a summary and attempts 1 (got $(jf '.summary | type'), $(jf .attempts))" \
	'[ "$(jf ".summary | type")" = object ] && [ "$(jf .attempts)" = 1 ]'

# --- cancel of a done run: 200, stays done
api POST "/api/v1/simulations/$A/cancel"
check "cancel of done run $A -> 200 (got $CODE)" [ "$CODE" = 200 ]
check "the cancel's answer shows run $A still done (got $(jf .state))" [ "$(jf .state)" = done ]
get_run "$A"
checks "run $A stays done, its summary kept" '[ "$RSTATE" = done ] && [ "$(jf ".summary | type")" = object ]'
api POST "/api/v1/simulations/$A/retry"
checks "retry of done run $A -> 409 problem+json (got $CODE $CTYPE)" \
	'[ "$CODE" = 409 ] && [ "$CTYPE" = application/problem+json ]'

# --- the queued run that was canceled never started
sleep 1.2 # more than the scheduler's longest idle poll
get_run "$Q"
checks "canceled run $Q never started: canceled, started_at null, attempts 0" \
	'[ "$RSTATE" = canceled ] && [ "$(jf .started_at)" = null ] && [ "$(jf .attempts)" = 0 ]'
check "run $Q has no run directory" [ ! -e "$T/state/runs/$Q" ]
n=$(db "SELECT count(*) FROM changes WHERE run_id = $Q AND kind = 'state' AND state = 'running'")
check "the change log never shows run $Q running (got $n)" [ "$n" = 0 ]

api POST /api/v1/simulations/999999/cancel
checks "cancel of an unknown run -> 404 problem+json (got $CODE $CTYPE)" \
	'[ "$CODE" = 404 ] && [ "$CTYPE" = application/problem+json ]'

health
checks "/healthz is 200 and ok" '[ "$CODE" = 200 ] && [ "$(jf .status)" = ok ]'
check "htatd exits 0 on SIGTERM" life_stop
check "no process left under \$T" wait_no_procs 2
life_done
