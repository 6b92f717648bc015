#!/bin/sh
# run.sh -- run every benchmark binary under BUILD/bench and a timed CLI call.
set -eu
BUILD=${1:-build}
for b in "$BUILD"/bench/bench_*; do
	[ -x "$b" ] || continue
	echo "== ${b#"$BUILD"/}"
	"$b"
done
echo "== htat-sim strength --sex male --percentile 5 --fatigue severe (wall time)"
s=$(date +%s.%N)
"$BUILD/htat-sim" strength --sex male --percentile 5 --fatigue severe >/dev/null
echo "$(echo "$(date +%s.%N) - $s" | bc -l 2>/dev/null || echo '?') s"
echo "== htatd over HTTP (bench/http.sh)"
sh bench/http.sh "$BUILD"
echo "== htatd under load: 10,000 stored runs (bench/load.sh)"
sh bench/load.sh "$BUILD"
echo "== the slurm executor against the local one (bench/slurm.sh)"
sh bench/slurm.sh "$BUILD"
