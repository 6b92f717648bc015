#!/bin/sh
# chaos.sh -- htatd killed with SIGKILL at random moments while it works
# through a sweep, restarted each time on the same state directory.
#
# A 100-run sweep (hbe.mass_kg 25 values x sex 2 x fatigue none/mild, prone,
# ~0.3-1 s a run, --workers 2) is submitted once; then htatd is killed 20
# times with SIGKILL after a random 0.2-1.5 s (seeded: HTAT_CHAOS_SEED,
# printed) and started again each time.  After every kill its workers must
# be gone (PR_SET_PDEATHSIG) before the restart.  At the end:
#   - every run of the sweep is done, exactly once: state done, one results
#     row each, one "done" change each in the change log;
#   - no process is left with its working directory or command line under
#     the temporary directory;
#   - PRAGMA integrity_check is ok, PRAGMA foreign_key_check is empty, no
#     results or series row belongs to a missing run.
# The database is only read (sqlite3 -readonly).  max_attempts = 25: a run
# can be cut by at most 20 kills, so none may fail with daemon_restart.
# Bounded: fails when the whole test takes over HTAT_CHAOS_LIMIT_S (150 s;
# 3 x 150 s in a sanitizer build, $HTAT_SANITIZE set by make test, where
# ASan slows every run several times -- 3, not more, to stay under the
# 600 s that tests/run.sh allows one test).
#
# Usage: HTAT_SIM=BUILD/htat-sim sh tests/api/chaos.sh   (TAP)
. "$(dirname "$0")/lib-life.sh"
life_init

KILLS=${HTAT_CHAOS_KILLS:-20}
LIMIT_S=${HTAT_CHAOS_LIMIT_S:-$([ -n "${HTAT_SANITIZE:-}" ] && echo 450 || echo 150)}
SEED=${HTAT_CHAOS_SEED:-$(($$ + $(date +%s) % 100000))}
diag "seed $SEED (HTAT_CHAOS_SEED=$SEED repeats the kill times), $KILLS kills, limit $LIMIT_S s"

printf 'max_attempts = 25\nlog_level = info\n' >"$T/htatd.conf"
START="--workers 2 --config $T/htatd.conf"

# the sleeps between kills, 0.2 to 1.5 s, from the seed
SLEEPS=$(awk -v s="$SEED" -v n="$KILLS" 'BEGIN { srand(s); for (i = 0; i < n; i++) printf "%.2f ", 0.2 + 1.3 * rand() }')

# eq DESC GOT WANT
eq() {
	if [ "$2" = "$3" ]; then
		ok "$1"
	else
		nok "$1"
		diag "got '$2', want '$3'"
	fi
}

over_limit() {
	[ "$(since_ms "$LIFE_START")" -gt $((LIMIT_S * 1000)) ]
}

# shellcheck disable=SC2086
life_start $START || { nok "htatd starts"; life_done; }
ok "htatd starts (pid $PID)"

MASSES=$(seq 0.5 0.1 2.9 | tr '\n' ',' | sed 's/,$//')
SWEEP=$(jq -cn --argjson s "$SETUP" --argjson m "[$MASSES]" \
	'{base: $s, vary: {"hbe.mass_kg": $m, sex: ["female", "male"], fatigue: ["none", "mild"]}, label: "chaos"}')
api POST /api/v1/sweeps "$SWEEP"
BATCH=$(jf .batch_id)
N=$(jf .count)
checks "the sweep of 100 runs is accepted (201, batch $BATCH)" '[ "$CODE" = 201 ] && [ "$N" = 100 ]'
[ "$CODE" = 201 ] || life_done

# ---------------------------------------------------------------- kills ---
k=0
orphans=0
restart_fail=0
done_seen=
for s in $SLEEPS; do
	k=$((k + 1))
	sleep "$s"
	health
	d=$(jf .queue.done)
	kill -9 "$PID" 2>/dev/null
	wait "$PID" 2>/dev/null
	PID=
	done_seen="$done_seen ${d:-?}"
	# the workers die with htatd (PR_SET_PDEATHSIG): none may be left
	if ! wait_no_procs 3; then
		orphans=$((orphans + 1))
		diag "after kill $k, left: $LEFT"
		life_procs | while read -r _p _g _rest; do kill -9 "$_p" 2>/dev/null; done
	fi
	# shellcheck disable=SC2086
	if ! life_start $START; then
		restart_fail=$((restart_fail + 1))
		diag "restart $k failed"
		# shellcheck disable=SC2086
		life_start $START || break
	fi
	over_limit && break
done
diag "runs done at the kills:$done_seen"
eq "htatd was killed $KILLS times with SIGKILL" "$k" "$KILLS"
eq "no worker outlived a killed htatd (checked after each kill)" "$orphans" 0
eq "htatd restarted every time on the same state directory" "$restart_fail" 0

# ------------------------------------------------------- let it finish ---
all_done() {
	health
	[ "$(jf .queue.done)" = 100 ] && [ "$(jf '.queue.queued + .queue.running')" = 0 ]
}
while ! all_done; do
	over_limit && break
	pid_alive "$PID" || break
	sleep 0.5
done
checks "all 100 runs are done within ${LIMIT_S} s of the start ($(since_ms "$LIFE_START") ms)" all_done
diag "queue: $(printf '%s' "$BODY" | jq -c .queue 2>/dev/null)"
checks "htatd stops cleanly on SIGTERM after the chaos" life_stop
checks "no process is left under the temporary directory" 'wait_no_procs 3 || { diag "left: $LEFT"; false; }'

# ---------------------------------------------------------- the database ---
eq "every run of the sweep is done (state done)" \
	"$(db "SELECT count(*) FROM runs WHERE batch_id = $BATCH AND state = 'done'")" 100
eq "no other run exists" "$(db "SELECT count(*) FROM runs")" 100
eq "one results row per run" \
	"$(db "SELECT count(*) FROM runs r WHERE (SELECT count(*) FROM results WHERE run_id = r.id) != 1")" 0
eq "100 results rows in all" "$(db "SELECT count(*) FROM results")" 100
eq "every done run has its series" \
	"$(db "SELECT count(*) FROM runs r WHERE NOT EXISTS (SELECT 1 FROM series WHERE run_id = r.id)")" 0
eq "each run was recorded done exactly once (change log)" \
	"$(db "SELECT count(*) FROM runs r WHERE (SELECT count(*) FROM changes c WHERE c.run_id = r.id AND c.kind = 'state' AND c.state = 'done') != 1")" 0
eq "no results row belongs to a missing run" \
	"$(db "SELECT count(*) FROM results WHERE run_id NOT IN (SELECT id FROM runs)")" 0
eq "no series row belongs to a missing run" \
	"$(db "SELECT count(*) FROM series WHERE run_id NOT IN (SELECT id FROM runs)")" 0
eq "PRAGMA integrity_check is ok" "$(db "PRAGMA integrity_check")" ok
eq "PRAGMA foreign_key_check is empty" "$(db "PRAGMA foreign_key_check")" ""
eq "the varied values are all there (25 masses x 2 sexes x 2 fatigue levels)" \
	"$(db "SELECT count(DISTINCT json_extract(setup, '$.hbe.mass_kg') || json_extract(setup, '$.sex') || json_extract(setup, '$.fatigue')) FROM runs")" 100
diag "attempts per run (attempts: runs): $(db "SELECT group_concat(a || ': ' || n, ', ') FROM (SELECT attempts a, count(*) n FROM runs GROUP BY attempts)")"
diag "restarts that requeued runs: $(grep -c 'queued again' "$T/htatd.log")"
diag "wall time $(since_ms "$LIFE_START") ms"
life_done
