#!/bin/sh
# http.sh -- requests/s and latency of htatd's item and list endpoints,
# measured with wrk on loopback while two workers simulate.
#
# Starts its own htatd (temporary state directory, 2 workers), queues
# enough walking runs to keep both workers busy for the whole measurement,
# waits for the first result, then runs wrk (2 threads, 16 connections,
# 10 s each) against GET /api/v1/simulations/{id} and GET
# /api/v1/simulations?limit=50.  Usage: bench/http.sh BUILD_DIR
set -eu
BUILD=${1:-build}
command -v wrk >/dev/null || { echo "http.sh: wrk is not installed (apt-get install wrk)"; exit 0; }
T=$(mktemp -d)
trap 'kill -TERM $pid 2>/dev/null; wait $pid 2>/dev/null; rm -rf "$T"' EXIT INT TERM
"$BUILD/htatd" --state-dir "$T/state" --listen 127.0.0.1:0 --port-file "$T/port" --workers 2 \
	--log-level warn 2>"$T/log" &
pid=$!
i=0
while [ ! -s "$T/port" ]; do
	i=$((i + 1))
	[ $i -lt 100 ] || { echo "htatd did not start"; cat "$T/log"; exit 1; }
	sleep 0.1
done
U="http://127.0.0.1:$(cat "$T/port")"
one='{"sex":"female","activity":"walk","hbe":{"mass_kg":2,"com_m":[0.04,0.05,0]}}'
body='{"simulations":['
for k in $(seq 1 99); do body="$body$one,"; done
body="$body$one]}"
curl -sS -o /dev/null -H 'Content-Type: application/json' -d "$body" "$U/api/v1/simulations"
i=0
until [ "$(curl -sS "$U/api/v1/simulations/1" | jq -r .state)" = done ]; do
	i=$((i + 1))
	[ $i -lt 300 ] || { echo "no run finished"; exit 1; }
	sleep 0.1
done
for path in /api/v1/simulations/1 "/api/v1/simulations?limit=50"; do
	echo "-- GET $path (2 workers simulating: $(curl -sS "$U/healthz" | jq -c .workers))"
	wrk -t2 -c16 -d10s --latency "$U$path" | grep -E "Requests/sec|Latency|50%|99%|Non-2xx|Socket errors" || true
done
echo "-- runs done during the measurement: $(curl -sS "$U/healthz" | jq .queue.done)"
