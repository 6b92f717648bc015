#!/bin/sh
# load.sh -- requests/s and p50/p99 latency of htatd's list and item
# endpoints with 10,000 stored runs, while two workers simulate walking
# runs; wrk on loopback, bounded (about a minute).
#
# Starts its own htatd (temporary state directory, 2 workers).  The 10,000
# runs are real stored runs, submitted through the API: 100 walking runs at
# priority 9, which keep both workers busy from the start through the
# measurement, then 9,900 prone runs at priority 0 in batches of 1,000 (the
# last 900), of which all but the 5 oldest are canceled again while still
# queued (POST .../cancel, newest first, over one keep-alive connection),
# so that they stay in the table without being simulated.
# Then wrk (2 threads, 16 connections, 10 s each) on
# GET /api/v1/simulations?limit=50 and GET /api/v1/simulations/{id}.
# Fails (exit 1) when wrk saw a non-2xx reply or a socket error, or when
# the two workers were not both busy.
#
# Usage: sh bench/load.sh BUILD_DIR   (wrk, curl, jq)
set -eu
BUILD=${1:-build}
for c in wrk curl jq; do
	command -v "$c" >/dev/null || { echo "load.sh: $c is not installed; skipped"; exit 0; }
done
T=$(mktemp -d)
pid=
cleanup() {
	if [ -n "$pid" ]; then
		kill -TERM "$pid" 2>/dev/null || true
		# a second TERM stops the running workers at once
		sleep 0.5
		kill -TERM "$pid" 2>/dev/null || true
		wait "$pid" 2>/dev/null || true
	fi
	rm -rf "$T"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
start=$(date +%s)
elapsed() { echo $(($(date +%s) - start)); }
fail() {
	echo "load.sh: FAIL: $*"
	tail -n 5 "$T/log" | sed 's/^/  htatd: /'
	exit 1
}

"$BUILD/htatd" --state-dir "$T/state" --listen 127.0.0.1:0 --port-file "$T/port" --workers 2 \
	--log-level warn 2>"$T/log" &
pid=$!
i=0
while [ ! -s "$T/port" ]; do
	i=$((i + 1))
	[ $i -lt 100 ] || fail "htatd did not start"
	sleep 0.1
done
U="http://127.0.0.1:$(cat "$T/port")"
post() {
	curl -sS -o "$T/resp" -w '%{http_code}' -H 'Content-Type: application/json' --data-binary @"$1" "$U/api/v1/simulations"
}

walk='{"sex":"female","activity":"walk","hbe":{"mass_kg":2,"com_m":[0.04,0.05,0]}}'
prone='{"sex":"male","activity":"prone","hbe":{"mass_kg":1,"com_m":[0.02,0.05,0]}}'
NWALK=100
jq -cn --argjson s "$walk" --argjson n $NWALK '{simulations: [range($n) | $s], priority: 9}' >"$T/walk.json"
[ "$(post "$T/walk.json")" = 201 ] || fail "the walking runs were refused: $(cat "$T/resp")"
walk1=$(jq -r '.ids[0]' "$T/resp")
n=0
b=0
while [ $n -lt $((10000 - NWALK)) ]; do
	k=$((10000 - NWALK - n))
	[ $k -gt 1000 ] && k=1000
	jq -cn --argjson s "$prone" --argjson k "$k" '{simulations: [range($k) | $s], priority: 0}' >"$T/batch.json"
	[ "$(post "$T/batch.json")" = 201 ] || fail "batch $b was refused: $(cat "$T/resp")"
	jq -r '.ids[]' "$T/resp" >>"$T/prone.ids"
	n=$((n + k))
	b=$((b + 1))
done
echo "-- $NWALK walking runs (priority 9) and $n prone runs (priority 0, $b batches) submitted in $(elapsed) s"

# cancel all prone runs but the 5 oldest, newest first, over one connection
sort -rn "$T/prone.ids" | head -n $(($(wc -l <"$T/prone.ids") - 5)) |
	sed "s|.*|url = \"$U/api/v1/simulations/&/cancel\"\\noutput = /dev/null|" >"$T/cancel.cfg"
c0=$(date +%s)
curl -sS -X POST -K "$T/cancel.cfg" -w '%{http_code}\n' >"$T/cancel.codes" || fail "the cancels failed"
bad=$(grep -vc '^200$' "$T/cancel.codes" || true)
[ "$bad" = 0 ] || fail "$bad cancels were not answered 200 (a queued run canceled)"
echo "-- $(wc -l <"$T/cancel.codes") prone runs canceled in $(($(date +%s) - c0)) s"

total=$(curl -sS "$U/healthz" | jq '.queue | add')
[ "$total" = 10000 ] || fail "$total runs are stored, want 10000"
id=$(sed -n '5000p' "$T/prone.ids")

# both workers on walking runs
i=0
until [ "$(curl -sS "$U/api/v1/simulations?state=running" | jq --argjson w "$walk1" '[.simulations[] | select(.id >= $w)] | length')" = 2 ]; do
	i=$((i + 1))
	[ $i -lt 200 ] || fail "the two workers are not both on walking runs"
	sleep 0.1
done

errors=0
for path in "/api/v1/simulations?limit=50" "/api/v1/simulations/$id"; do
	busy=$(curl -sS "$U/healthz" | jq -c '{workers: .workers.running, queue}')
	wrk -t2 -c16 -d10s --latency "$U$path" >"$T/wrk.out" 2>&1 || fail "wrk failed: $(tail -n 3 "$T/wrk.out")"
	rps=$(awk '/^Requests\/sec:/ { print $2 }' "$T/wrk.out")
	p50=$(awk '$1 == "50%" { print $2 }' "$T/wrk.out")
	p99=$(awk '$1 == "99%" { print $2 }' "$T/wrk.out")
	non2xx=$(awk '/Non-2xx or 3xx responses:/ { print $NF }' "$T/wrk.out")
	sockerr=$(awk '/Socket errors:/ { gsub(",", ""); print $4 + $6 + $8 + $10 }' "$T/wrk.out")
	reqs=$(awk '/requests in/ { print $1 }' "$T/wrk.out")
	echo "-- GET $path with $total stored runs ($busy at the start)"
	echo "   $reqs requests in 10 s: $rps req/s, latency p50 $p50, p99 $p99, non-2xx ${non2xx:-0}, socket errors ${sockerr:-0}"
	[ "${non2xx:-0}" = 0 ] && [ "${sockerr:-0}" = 0 ] || errors=$((errors + 1))
	[ "$(curl -sS "$U/healthz" | jq .workers.running)" = 2 ] || echo "   (note: the workers were not both busy at the end)"
done
echo "-- runs done by the end: $(curl -sS "$U/healthz" | jq .queue.done) ($NWALK walking were queued); total $(elapsed) s"
[ $errors = 0 ] || fail "wrk saw errors"
