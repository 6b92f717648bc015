#!/bin/sh
# run.sh -- `make bench`: every benchmark, then one table of the figures of
# issues 14 and 22 with the goal beside each (about 15 minutes on 2 cores).
#
#   bench_* binaries      the simulation's wall time per simulated second
#                         (bench_cmc), a worker's preparation (bench_prepare),
#                         the QP solver and core's pieces
#   htat-sim --help       a worker process's start (exec, dynamic linking)
#   bench/http.sh         item and list with a few runs, two workers busy
#   bench/scale.sh        list, filtered lists and item with 100,000 stored
#                         runs, two workers busy; htatd's resident memory
#   scripts/study.sh      the 46-run HTAT study (make study), first POST to
#                         the last run done
#   bench/throughput.sh   1,000 walking runs, two workers (projected when it
#                         would take over 240 s)
#   bench/slurm.sh        the slurm executor's overhead (skipped without one)
#   bench/envelope.sh     issue 22's envelope: walking, 200 people of both
#                         sexes x 8 CoM positions, POST to done
# bench/load.sh (10,000 runs submitted and canceled through the API) is not
# part of it any more: scale.sh measures the same endpoints at ten times the
# size; run it by hand.  Every figure depends on the machine's load, which
# the table prints beside the HTTP figures; nothing here is asserted.
#
# Usage: sh bench/run.sh BUILD_DIR
set -eu
BUILD=${1:-build}
L=$(mktemp)
trap 'rm -f "$L"; rm -rf "${SOUT:-}"' EXIT
step() {
	echo "== $1"
	shift
	"$@" 2>&1 | tee -a "$L" || echo "   (failed: $*)" | tee -a "$L"
}
for b in "$BUILD"/bench/bench_*; do
	case $b in *.d | *.o) continue ;; esac
	[ -x "$b" ] || continue
	step "${b#"$BUILD"/}" "$b"
done
step "htat-sim --help, a worker's exec (median of 5)" sh -c '
	for i in 1 2 3 4 5; do
		s=$(date +%s%N); "$1/htat-sim" --help >/dev/null; e=$(date +%s%N)
		echo $(((e - s) / 1000))
	done | sort -n | sed -n 3p | awk "{ printf \"exec: s %.4f\\n\", \$1 / 1e6 }"' sh "$BUILD"
step "htatd over HTTP (bench/http.sh)" sh bench/http.sh "$BUILD"
step "htatd with 100,000 stored runs (bench/scale.sh)" sh bench/scale.sh "$BUILD"
SOUT=$(mktemp -d)
step "the HTAT study (scripts/study.sh)" sh -c 'HTAT_STUDY_OUT="$2" HTAT_STUDY_WORKERS=2 sh scripts/study.sh "$1" >"$2/log" 2>&1 &&
	tail -n 1 "$2/log" && jq -r "\"study: span_s \" + (.timing.span_s | . * 10 | round / 10 | tostring)" "$2/results.json"' \
	sh "$BUILD" "$SOUT"
step "1,000 walking runs (bench/throughput.sh)" sh bench/throughput.sh "$BUILD" 1000 240
step "the slurm executor against the local one (bench/slurm.sh)" sh bench/slurm.sh "$BUILD"
step "an envelope of 200 people x 8 CoM positions (bench/envelope.sh)" sh bench/envelope.sh "$BUILD" 200 600

# the table
get() { awk -v k="$1:" -v n="$2" '$1 == k && $2 == n { v = $3 } END { print v == "" ? "?" : v }' "$L"; }
cmc() { awk -v a="$1" '$1 == "cmc" && $2 == a { for (i = 3; i + 3 <= NF; i++) if ($(i + 2) == "wall" && $(i + 3) == "per") { v = $i; break } }
	END { print v == "" ? "?" : v }' "$L"; }
ms() { case $1 in *ms) echo "${1%ms} ms" ;; *us) awk -v v="${1%us}" 'BEGIN { printf "%.2f ms\n", v / 1000 }' ;;
	*s) awk -v v="${1%s}" 'BEGIN { printf "%.0f ms\n", v * 1000 }' ;; *) echo "$1" ;; esac; }
row() { printf '%-46s %-18s %s\n' "$1" "$2" "$3"; }
proj=$(get throughput projected)
echo
echo "== make bench: issue 14's and 22's figures (load average at the end: $(cut -d' ' -f1-3 /proc/loadavg) on $(nproc) CPUs)"
row "figure" "measured" "goal"
row "CMC walk, s wall per simulated s" "$(cmc walk)" "<= 0.05"
row "CMC run, s wall per simulated s" "$(cmc run)" "<= 0.05"
row "CMC prone, s wall per simulated s" "$(cmc prone)" "<= 0.05"
row "list ?limit=100, 100,000 runs: req/s" "$(get scale list_rps)" ">= 3000"
row "list ?limit=100: p99" "$(ms "$(get scale list_p99)")" "<= 10 ms"
row "list ?limit=100&state=done: req/s" "$(get scale list_done_rps)" ">= 3000"
row "list ?limit=100&state=done: p99" "$(ms "$(get scale list_done_p99)")" "<= 10 ms"
row "list ?limit=100&batch=B: req/s" "$(get scale list_batch_rps)" ">= 3000"
row "list ?limit=100&batch=B: p99" "$(ms "$(get scale list_batch_p99)")" "<= 10 ms"
row "item /simulations/{id}: req/s" "$(get scale item_rps)" ">= 10000"
row "item: p99" "$(ms "$(get scale item_p99)")" "<= 5 ms"
row "htatd RSS with 100,000 runs (peak)" "$(get scale rss_mb) MB" "<= 50 MB"
row "  (load average during the HTTP figures)" "$(get scale load)" ""
row "46-run study, first POST to last run done" "$(get study span_s) s" "<= 5 s"
row "1,000 walking runs$([ "$proj" = 1 ] && echo ' (projected)')" "$(get throughput runs_s) s" "<= 60 s"
row "  a run on a worker, exec to stored" "$(get throughput per_run_ms) ms" ""
row "  workers idle between runs" "$(get throughput idle_pct) %" ""
row "  htatd's CPU per run" "$(get throughput htatd_ms) ms" ""
eproj=$(get envelope projected)
row "envelope 200 people x 8 CoM$([ "$eproj" = 1 ] && echo ' (projected)')" "$(get envelope span_s) s" "<= 300 s"
row "  its runs (a full grid at its tolerance)" "$(get envelope runs) ($(get envelope grid))" ""
row "worker start-up: exec" "$(ms "$(get exec s)s")" "well under a run"
row "worker start-up: prepare, 50th percentile" "$(ms "$(get prepare p50)s")" "well under a run"
row "worker start-up: prepare, 5th pct., fatigue" "$(ms "$(get prepare p5_severe)s")" "well under a run"
