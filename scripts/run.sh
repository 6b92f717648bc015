#!/bin/sh
# run.sh -- `make run`: start htatd on the local state directory ./var,
# print the URL of the page once it listens, and stay in the foreground
# until Ctrl-C (which stops htatd cleanly: running runs finish or are
# queued again).  Usage: scripts/run.sh BUILD_DIR
set -eu
BUILD=${1:-build}
LISTEN=${HTAT_LISTEN:-127.0.0.1:8080}
mkdir -p var
rm -f var/port
"$BUILD/htatd" --state-dir var --listen "$LISTEN" --port-file var/port &
pid=$!
trap 'kill -TERM $pid 2>/dev/null || true; wait $pid 2>/dev/null || true; exit 0' INT TERM
i=0
while [ ! -s var/port ]; do
	if ! kill -0 $pid 2>/dev/null; then
		wait $pid || true
		echo "htatd did not start (see the lines above)" >&2
		exit 1
	fi
	i=$((i + 1))
	[ $i -lt 100 ] || { echo "htatd did not start listening within 10 s" >&2; exit 1; }
	sleep 0.1
done
host=${LISTEN%:*}
case $host in *:*) host="[$host]" ;; esac
echo
echo "  HTAT is running: http://$host:$(cat var/port)/"
echo "  (state in ./var; Ctrl-C stops it)"
echo
wait $pid
