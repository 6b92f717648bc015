#!/bin/sh
# test_htatd_slurm.sh -- htatd with the slurm executor against a real
# single-node Slurm cluster (tests/slurm/cluster.sh): a sweep goes through
# sbatch and completes with real results; one run is canceled (scancel);
# htatd is killed with SIGKILL mid-sweep and restarted, and re-attaches to
# the jobs still in Slurm instead of submitting them again; every other run
# ends done exactly once and no job is left in the cluster.  Where Slurm
# cannot start on this machine the test is one TAP skip saying why.
# Run from the repository root: sh tests/slurm/test_htatd_slurm.sh
. "$(dirname "$0")/../api/lib-life.sh"
life_init
C=$T/cluster
mkdir -p "$C"
if ! sh "$(dirname "$0")/cluster.sh" start "$C" >"$T/cluster.out" 2>"$T/cluster.err"; then
	why=$(tail -n 1 "$T/cluster.err")
	echo "ok 1 - htatd with Slurm # SKIP ${why:-Slurm cannot start here}"
	echo "1..1"
	trap - EXIT INT TERM
	rm -rf "$T"
	exit 0
fi
export SLURM_CONF="$C/slurm.conf"
stop_cluster() {
	sh "$(dirname "$0")/cluster.sh" stop "$C" >/dev/null 2>&1
}
trap 'stop_cluster; life_cleanup' EXIT
trap 'stop_cluster; life_cleanup 130' INT
trap 'stop_cluster; life_cleanup 143' TERM

life_wrapper
HTAT_TEST_DELAY=4
export HTAT_TEST_DELAY
cat >"$T/htatd.conf" <<EOC
executor = slurm
slurm_poll_s = 1
slurm_time_min = 10
workers = 2
EOC
life_start --config "$T/htatd.conf" --sim "$T/sim-wrap" || { nok "htatd starts with the slurm executor"; life_done; }
ok "htatd starts with the slurm executor"

SWEEP='{"base": {"sex": "female", "activity": "prone", "hbe": {"mass_kg": 1, "com_m": [0.02, 0.05, 0]}},
        "vary": {"hbe.mass_kg": [1, 1.5, 2, 2.5, 3, 3.5]}}'
api POST /api/v1/sweeps "$SWEEP"
checks "the sweep of 6 is accepted" '[ "$CODE" = 201 ]'
IDS=$(jf '.ids | map(tostring) | join(" ")')
set -- $IDS
FIRST=$1
LAST=$6

# two are running as Slurm jobs (workers = 2 runs at once)
wait_counts 2 4 20
checks "two runs are handed to Slurm at a time" '[ "$(jf .queue.running)" = 2 ]'
JOBS_BEFORE=$(db "SELECT id || ':' || job_id FROM runs WHERE job_id IS NOT NULL ORDER BY id" | tr '\n' ' ')
diag "jobs: $JOBS_BEFORE"
checks "the running runs have Slurm job ids" '[ $(echo "$JOBS_BEFORE" | wc -w) -eq 2 ]'
checks "squeue lists them" 'squeue -h -o %i | grep -q .'

# cancel a queued one (never submitted) and the first running one (scancel)
api POST "/api/v1/simulations/$LAST/cancel"
checks "cancel of a queued run: 200" '[ "$CODE" = 200 ] && [ "$(jf .state)" = canceled ]'
api POST "/api/v1/simulations/$FIRST/cancel"
checks "cancel of a running Slurm job: 202" '[ "$CODE" = 202 ]'
wait_state "$FIRST" canceled 15
checks "the canceled job's run ends canceled" '[ "$RSTATE" = canceled ]'
J1=$(echo "$JOBS_BEFORE" | tr ' ' '\n' | sed -n "s/^$FIRST://p")
checks "scancel took the job out of the queue" '! squeue -h -o %i | grep -qx "$J1"'

# kill htatd while jobs run, restart it: it follows the same jobs
wait_counts 2 2 20
RUNNING=$(db "SELECT id || ':' || job_id FROM runs WHERE state = 'running' ORDER BY id" | tr '\n' ' ')
kill -9 "$PID"
wait "$PID" 2>/dev/null
checks "the jobs go on without htatd" 'squeue -h -o %i | grep -q .'
touch "$T/nodelay"
life_start --config "$T/htatd.conf" --sim "$T/sim-wrap" || nok "htatd restarts"
checks "the restarted htatd follows the same jobs" 'grep -q "following Slurm job" "$T/htatd.log"'
SAME=1
for rj in $RUNNING; do
	r=${rj%%:*}
	j=${rj#*:}
	now=$(db "SELECT coalesce(job_id, '') || ':' || state FROM runs WHERE id = $r")
	case $now in "$j":* | :done) ;; *) SAME=0 ;; esac
done
checks "no run was submitted again after the restart" '[ "$SAME" = 1 ]'

release 10
ALL_BUT=$(echo "$IDS" | tr ' ' '\n' | grep -vx "$FIRST" | grep -vx "$LAST" | tr '\n' ' ')
wait_all "$ALL_BUT" done 90
checks "every other run ends done" '[ "$RSTATE" = done ]'
N=$(db "SELECT count(*) FROM results")
checks "one result per done run (4)" '[ "$N" = 4 ]'
IMP=$(db "SELECT group_concat(round(t1c7_impulse_Ns, 1), ' ') FROM (SELECT r.t1c7_impulse_Ns FROM results r JOIN runs u ON u.id = r.run_id ORDER BY u.id)")
diag "impulses: $IMP"
checks "the results are real: impulse rises with HBE mass" \
	'echo "$IMP" | awk "{for (i = 2; i <= NF; i++) if (\$i <= \$(i-1)) exit 1}"'
checks "no job is left in the cluster" '[ -z "$(squeue -h -o %i)" ]'
checks "integrity_check is ok" '[ "$(db "PRAGMA integrity_check")" = ok ]'
life_stop
life_done
