#!/bin/sh
# study.sh -- `make study`: start a private htatd on a free loopback port
# with a temporary state directory, run examples/htat-study.sh against it,
# print its tables and the study's wall time, and stop htatd (also on
# failure or Ctrl-C).  The outputs stay in ./htat-study-out (tables.txt,
# results.json, results.csv, spread.csv, htat-study.xlsx, htat-study.csv,
# sweeps/, and htatd's log htatd.log); the state directory is removed.
# Usage: scripts/study.sh BUILD_DIR
# Environment: HTAT_STUDY_OUT (output directory, default ./htat-study-out),
# HTAT_STUDY_WORKERS (htatd --workers; default htatd's, the number of CPUs),
# HTAT_STUDY_TIMEOUT (seconds the study may wait for its runs, default 900).
set -eu
BUILD=${1:-build}
OUT=${HTAT_STUDY_OUT:-./htat-study-out}
WORKERS=${HTAT_STUDY_WORKERS:-}
HERE=$(cd "$(dirname "$0")" && pwd)

die() { echo "study.sh: $*" >&2; exit 1; }
now() {
	d=$(date +%s.%N 2>/dev/null || true)
	case $d in '' | *N*) date +%s ;; *) echo "$d" ;; esac
}

[ -x "$BUILD/htatd" ] || die "$BUILD/htatd is missing (build it first: make BUILD=$BUILD)"
[ -x "$BUILD/htat-sim" ] || die "$BUILD/htat-sim is missing (build it first: make BUILD=$BUILD)"
mkdir -p "$OUT"

t0=$(now)
STATE=$(mktemp -d "${TMPDIR:-/tmp}/htat-study.XXXXXX")
pid=""
cleanup() {
	if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
		kill -TERM "$pid" 2>/dev/null || true
		wait "$pid" 2>/dev/null || true
	fi
	rm -rf "$STATE"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

"$BUILD/htatd" --state-dir "$STATE" --listen 127.0.0.1:0 --port-file "$STATE/port" \
	${WORKERS:+--workers "$WORKERS"} 2>"$OUT/htatd.log" &
pid=$!
i=0
while [ ! -s "$STATE/port" ]; do
	if ! kill -0 "$pid" 2>/dev/null; then
		wait "$pid" || true
		pid=""
		cat "$OUT/htatd.log" >&2
		die "htatd did not start (its log is above and in $OUT/htatd.log)"
	fi
	i=$((i + 1))
	[ $i -lt 100 ] || die "htatd did not start listening within 10 s (see $OUT/htatd.log)"
	sleep 0.1
done
URL="http://127.0.0.1:$(cat "$STATE/port")"
echo "study.sh: htatd (pid $pid) on $URL, state in $STATE${WORKERS:+, $WORKERS workers}"

if ! sh "$HERE/../examples/htat-study.sh" "$URL" "$OUT"; then
	echo "study.sh: the study failed; the last lines of htatd's log ($OUT/htatd.log):" >&2
	tail -n 20 "$OUT/htatd.log" >&2 || true
	exit 1
fi
t1=$(now)
echo
awk -v a="$t0" -v b="$t1" -v o="$OUT" 'BEGIN {
	printf "study.sh: the whole study took %.1f s of wall time (htatd start to the last download); outputs in %s\n", b - a, o }'
