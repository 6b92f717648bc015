#!/bin/sh
# envelope.sh -- issue 22's envelope figure: the single-activity HBE
# guidance envelope of the issue (walking, strength P50, no fatigue, 200
# people of both sexes, 8 CoM positions x = -0.04 ... 0.10 m at y = 0.05
# m, 0 to 5 kg, extension effort <= 0.30, coverages 0.5, 0.9, 0.95)
# through a private htatd with two workers, from the POST to the
# envelope done (goal: at most 5 minutes on 2 cores).
#
# The envelope is polled (GET /api/v1/envelopes/{id}, every second) until
# it is done or LIMIT seconds have passed; when LIMIT passes first the span
# is projected from the cells done (and marked so).  Then the envelope's
# runs against the full grid at its tolerance (runs.grid_equivalent), the
# outcomes of its cells, and its table (per CoM position the mass limit per
# coverage with the 95 % interval) are printed.  The last lines are
# "envelope: KEY VALUE" for bench/run.sh.
#
# Usage: sh bench/envelope.sh BUILD_DIR [N [LIMIT_S]]   (curl, jq)
set -eu
BUILD=${1:-build}
N=${2:-200}
LIMIT=${3:-600}
for c in curl jq; do
	command -v "$c" >/dev/null || { echo "envelope.sh: $c is not installed; skipped"; exit 0; }
done
T=$(mktemp -d)
pid=
cleanup() {
	if [ -n "$pid" ]; then
		kill -TERM "$pid" 2>/dev/null || true
		wait "$pid" 2>/dev/null || true
	fi
	rm -rf "$T"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
fail() {
	echo "envelope.sh: FAIL: $*"
	tail -n 5 "$T/log" 2>/dev/null | sed 's/^/  htatd: /'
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

jq -cn --argjson n "$N" '{base: {activity: "walk", strength_percentile: 50, fatigue: "none"},
	population: {sexes: ["female", "male"], n: $n, seed: 1},
	com: {axis: "x", values_m: [-0.04, -0.02, 0, 0.02, 0.04, 0.06, 0.08, 0.10], y_m: 0.05},
	mass_kg: {min: 0, max: 5}, limit: {metric: "extension_effort_peak", max: 0.30},
	coverage: [0.5, 0.9, 0.95], label: "bench"}' >"$T/body.json"
t0=$(date +%s.%N)
code=$(curl -sS -o "$T/resp" -w '%{http_code}' -H 'Content-Type: application/json' --data-binary @"$T/body.json" \
	"$U/api/v1/envelopes")
[ "$code" = 201 ] || fail "the envelope was refused: $(head -c 300 "$T/resp")"
id=$(jq .id "$T/resp")
projected=0
while :; do
	curl -sS -o "$T/env.json" "$U/api/v1/envelopes/$id" || fail "GET /api/v1/envelopes/$id"
	[ "$(jq -r .state "$T/env.json")" = done ] && break
	el=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { print b - a }')
	if awk -v e="$el" -v l="$LIMIT" 'BEGIN { exit !(e > l) }'; then
		projected=1
		break
	fi
	sleep 1
done
t1=$(date +%s.%N)
span=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }')
if [ "$projected" = 1 ]; then
	span=$(jq -r --argjson s "$span" 'if .progress > 0 then $s / .progress | . * 10 | round / 10 else "?" end' "$T/env.json")
fi
jq -r '"cells \(.cells.total): \(.cells.done) done, \(.cells.failed) failed, \(.cells.non_monotone) non-monotone; outcomes \([.people[].limits[].outcome] | group_by(.) | map("\(.[0]) \(length)") | join(", "))",
	"runs \(.runs.total) (\(.runs.done) done, \(.runs.failed) failed) against a grid of \(.runs.grid_equivalent) at tolerance \(.request.tolerance_kg) kg",
	"",
	"x (m)    coverage  mass limit (kg)  95 % interval (kg)",
	(.com[] | .value_m as $x | .limits[] |
	 "\($x | tostring | .[0:6])    \(.coverage)      \(.mass_kg // "<min" | tostring | .[0:6]) \(if .bound == "at_least_max" then "(>= max)" else "" end)   [\(.ci_low_kg // "-" | tostring | .[0:6]), \(.ci_high_kg // "-" | tostring | .[0:6])]")' \
	"$T/env.json"
echo "envelope: span_s $span"
echo "envelope: projected $projected"
echo "envelope: runs $(jq .runs.total "$T/env.json")"
echo "envelope: grid $(jq .runs.grid_equivalent "$T/env.json")"
