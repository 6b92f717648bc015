#!/bin/sh
# restart.sh -- kill -9 of htatd (issue 4): with 2 runs running and 10
# queued, htatd is killed; its workers die with it (PR_SET_PDEATHSIG)
# within 2 s; a new htatd on the same state directory requeues the two
# and all 12 end done exactly once, the database intact, nothing left over.
# Usage: HTAT_SIM=BUILD/htat-sim sh tests/api/restart.sh
set -u
. "$(dirname "$0")/lib-life.sh"
life_init
life_wrapper || { nok "fifo and wrapper in $T"; life_done; }

HTAT_TEST_DELAY=30 # the first htatd never sees a run finish
export HTAT_TEST_DELAY
if ! life_start --workers 2 --sim "$T/sim-wrap"; then
	nok "htatd starts and writes its port file"
	life_done
fi
ok "htatd starts and writes its port file"

submit_n 12
check "POST a batch of 12 -> 201 with 12 ids (got $CODE, $(echo $IDS | wc -w))" [ "$(echo $IDS | wc -w)" -eq 12 ]
[ -n "$IDS" ] || life_done

if wait_counts 2 10 5; then
	ok "2 runs running and 10 queued"
else
	nok "2 runs running and 10 queued within 5 s (healthz: $BODY)"
fi
api GET "/api/v1/simulations?state=running"
RUNNING=$(jf '[.simulations[].id] | sort | map(tostring) | join(" ")')
check "GET ?state=running lists 2 runs (got '$RUNNING')" [ "$(echo $RUNNING | wc -w)" -eq 2 ]
W=
for id in $RUNNING; do
	wait_worker "$id" 3 && W="$W $WPID"
done
checks "both workers found in /proc (pids:$W)" '[ "$(echo $W | wc -w)" -eq 2 ]'

# --- kill -9 htatd: the workers die with it
t0=$(now_ms)
kill -9 "$PID"
wait "$PID" 2>/dev/null
PID=
if wait_no_procs 2; then
	ok "no worker left $(since_ms "$t0") ms after kill -9 of htatd"
else
	nok "no worker left within 2 s of kill -9 of htatd (PR_SET_PDEATHSIG)"
	printf '%s\n' "$LEFT" | sed 's/^/#   /'
fi
gone=1
for p in $W; do
	PGID_WANTED=$p
	pgrp_alive && gone=0
done
check "the process groups of both workers are gone" [ "$gone" = 1 ]

n=$(db "SELECT group_concat(id, ' ') FROM (SELECT id FROM runs WHERE state = 'running' ORDER BY id)")
check "the database left behind shows the same 2 runs running (got '$n')" [ "$n" = "$RUNNING" ]

# --- restart on the same state directory, without the delay
: >"$T/nodelay"
if life_start --workers 2 --sim "$T/sim-wrap"; then
	ok "htatd restarts on the same state directory"
else
	nok "htatd restarts on the same state directory"
	life_done
fi
if wait_all "$IDS" done 40; then
	ok "all 12 runs end done"
else
	nok "all 12 runs end done within 40 s"
	api GET "/api/v1/simulations?limit=20"
	jf '.simulations[] | "\(.id) \(.state) \(.attempts) \(.error)"' | sed 's/^/#   /'
fi
health
checks "/healthz: 12 done, nothing queued, running, failed or canceled" \
	'[ "$(jf ".queue | [.done, .queued, .running, .failed, .canceled] | map(tostring) | join(\" \")")" = "12 0 0 0 0" ]'

# --- exactly once, read from the database
n=$(db "SELECT count(*) FROM results")
check "12 result rows (got $n)" [ "$n" = 12 ]
n=$(db "SELECT count(DISTINCT run_id) FROM results")
check "12 distinct runs have results (got $n)" [ "$n" = 12 ]
n=$(db "SELECT count(*) FROM (SELECT run_id FROM results GROUP BY run_id HAVING count(*) > 1)")
check "no run has two results (got $n)" [ "$n" = 0 ]
n=$(db "SELECT count(*) FROM (SELECT run_id FROM changes WHERE kind = 'state' AND state = 'done' GROUP BY run_id HAVING count(*) <> 1)")
m=$(db "SELECT count(DISTINCT run_id) FROM changes WHERE kind = 'state' AND state = 'done'")
checks "the change log shows each of the 12 runs becoming done exactly once (got $m runs, $n not once)" \
	'[ "$n" = 0 ] && [ "$m" = 12 ]'
n=$(db "SELECT group_concat(id, ' ') FROM (SELECT id FROM runs WHERE attempts = 2 ORDER BY id)")
check "the 2 interrupted runs have attempts 2 (got '$n', want '$RUNNING')" [ "$n" = "$RUNNING" ]
n=$(db "SELECT count(*) FROM runs WHERE attempts = 1")
check "the 10 others have attempts 1 (got $n)" [ "$n" = 10 ]
n=$(db "SELECT count(*) FROM runs WHERE error IS NOT NULL OR cancel_requested <> 0 OR pid IS NOT NULL")
check "no run keeps an error, a cancel mark or a pid (got $n)" [ "$n" = 0 ]
n=$(db "PRAGMA integrity_check")
check "PRAGMA integrity_check is ok (got $n)" [ "$n" = ok ]
n=$(db "PRAGMA foreign_key_check" | wc -l)
check "PRAGMA foreign_key_check finds nothing (got $n rows)" [ "$n" -eq 0 ]
n=$(db "SELECT count(*) FROM results WHERE run_id NOT IN (SELECT id FROM runs)")
check "no result row references a missing run (got $n)" [ "$n" = 0 ]
n=$(db "SELECT count(*) FROM series WHERE run_id NOT IN (SELECT id FROM runs WHERE state = 'done')")
check "no series row references a missing or unfinished run (got $n)" [ "$n" = 0 ]
n=$(db "SELECT count(*) FROM runs r WHERE state = 'done' AND NOT EXISTS (SELECT 1 FROM series s WHERE s.run_id = r.id)")
check "every done run has its series (got $n without)" [ "$n" = 0 ]

check "htatd exits 0 on SIGTERM" life_stop
check "no stray process left under \$T" wait_no_procs 2
n=$(ls "$T/state/runs" 2>/dev/null | wc -l)
check "no run directory left in \$T/state/runs (got $n)" [ "$n" -eq 0 ]
life_done
