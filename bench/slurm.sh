#!/bin/sh
# slurm.sh -- the overhead per run of htatd's slurm executor against the
# local one: the same 10 prone runs (2 at a time) through htatd with
# executor = local and with executor = slurm on a real single-node cluster
# (tests/slurm/cluster.sh; slurm_poll_s = 1), wall time from submission to
# the last run done.  Skips, saying why, where Slurm cannot start.
# Usage: bench/slurm.sh BUILD_DIR
set -u
BUILD=$(cd "${1:-build}" && pwd)
ROOT=$(cd "$(dirname "$0")/.." && pwd)
T=$(mktemp -d)
pid=
cleanup() {
	[ -n "$pid" ] && kill -9 "$pid" 2>/dev/null
	sh "$ROOT/tests/slurm/cluster.sh" stop "$T/c" >/dev/null 2>&1
	rm -rf "$T"
}
trap cleanup EXIT INT TERM
mkdir -p "$T/c"
if ! sh "$ROOT/tests/slurm/cluster.sh" start "$T/c" >/dev/null 2>"$T/why"; then
	echo "slurm.sh: skipped: $(tail -n 1 "$T/why")"
	exit 0
fi
export SLURM_CONF="$T/c/slurm.conf"
BATCH='{"simulations": ['
for k in 1 2 3 4 5 6 7 8 9; do
	BATCH="$BATCH{\"sex\":\"female\",\"activity\":\"prone\",\"hbe\":{\"mass_kg\":$k,\"com_m\":[0.02,0.05,0]}},"
done
BATCH="$BATCH{\"sex\":\"female\",\"activity\":\"prone\",\"hbe\":{\"mass_kg\":0.5,\"com_m\":[0.02,0.05,0]}}]}"
one() { # one EXECUTOR: seconds for the 10 runs
	printf 'executor = %s\nslurm_poll_s = 1\n' "$1" >"$T/$1.conf"
	rm -f "$T/port"
	"$BUILD/htatd" --state-dir "$T/$1" --listen 127.0.0.1:0 --port-file "$T/port" --workers 2 \
		--config "$T/$1.conf" --log-level warn 2>>"$T/log" &
	pid=$!
	while [ ! -s "$T/port" ]; do sleep 0.05; done
	U=http://127.0.0.1:$(cat "$T/port")
	s=$(date +%s.%N)
	b=$(curl -sS -H 'Content-Type: application/json' -d "$BATCH" "$U/api/v1/simulations" | jq .batch_id)
	until [ "$(curl -sS "$U/api/v1/sweeps/$b" | jq '.counts.done + .counts.failed')" = 10 ]; do sleep 0.1; done
	e=$(date +%s.%N)
	kill -TERM "$pid"
	wait "$pid" 2>/dev/null
	pid=
	echo "$s $e" | awk '{printf "%.2f", $2 - $1}'
}
L=$(one local)
S=$(one slurm)
echo "10 prone runs, 2 at a time: local $L s, slurm $S s; overhead per run $(echo "$L $S" | awk '{printf "%.2f", ($2 - $1) / 10 * 2}') s (each of 2 parallel slots)"
