#!/bin/sh
# envelope.sh -- HBE guidance envelopes (issue 22) on a real htatd: bad
# requests refused naming the field with nothing queued; a small envelope
# (prone, both sexes, 2 CoM positions) runs to done as ordinary runs of its
# batch; every person's limit agrees with a brute-force grid of runs over
# mass (the grid's limit within the grid's step of the envelope's); each
# coverage's mass is the order statistic of the people's limits that the
# definition gives (recomputed here); each position's 134 N·cm line agrees
# with the grid's weight moments; envelope.csv says what GET says, and so
# does the sheet "Envelope" of the batch's export.xlsx (openpyxl); an
# envelope with same_people_as and another limit (chosen from the grid,
# so that some cells are bracketed whatever the model's figures) has the
# same people, agrees with the grid too, and no person's limit moves
# against the limit's change; a short mission as the base with a mission
# metric as the limit (chosen under every person's value at max) is searched; canceling an
# envelope's runs ends its cells canceled and queues nothing more.
#
# The brute-force size: ENV_PEOPLE (4), ENV_STEP_KG (0.5) and ENV_COMS
# ("[0, 0.06]"); issue 22's check (20 people x 3 positions, a fine grid) is
#   ENV_PEOPLE=20 ENV_STEP_KG=0.25 ENV_COMS='[-0.02, 0.04, 0.10]' sh tests/api/envelope.sh
# Prints TAP lines.
. "$(dirname "$0")/lib.sh"

NP=${ENV_PEOPLE:-4}
STEP=${ENV_STEP_KG:-0.5}
COMS=${ENV_COMS:-[0, 0.06]}
TOL=0.1
MAXKG=5

htatd_start --sim "$(slow_sim)" || bail "htatd starts on 127.0.0.1:0"
ok "htatd starts on 127.0.0.1:0"

# env JQ-UPDATE: the small envelope's request with an update applied
GOOD=$(jq -nc --argjson coms "$COMS" --argjson np "$NP" --argjson tol "$TOL" --argjson max "$MAXKG" '
	{base: {activity: "prone", strength_percentile: 50, fatigue: "none"},
	 population: {sexes: ["female", "male"], n: $np, seed: 3},
	 com: {axis: "x", values_m: $coms, y_m: 0.05},
	 mass_kg: {min: 0, max: $max}, tolerance_kg: $tol,
	 limit: {metric: "extension_effort_peak", max: 0.30},
	 coverage: [0.5, 0.9]}')
env() {
	jq -nc --argjson g "$GOOD" "\$g | $1"
}

# -- refused, naming the field, nothing queued ----------------------------------------
for c in 'base|del(.base)' 'base.sex|.base.sex = "male"' 'base.hbe|.base.hbe = {mass_kg: 1}' \
	'base.activity|.base.activity = "juggle"' 'base.label|.base.label = "x"' \
	'population|del(.population)' 'population.n|.population.n = 0' 'population.n|.population.n = 100000' \
	'population.sexes[0]|.population.sexes = ["other"]' 'population.sexes[1]|.population.sexes = ["male", "male"]' \
	'population.same_people_as|.population = {same_people_as: 999}' 'population.colour|.population.colour = 1' \
	'com.axis|.com.axis = "w"' 'com.values_m|.com.values_m = []' 'com.values_m[1]|.com.values_m = [0, 0]' \
	'com.x_m|.com.x_m = 0.01' 'com.y_m|.com.y_m = "high"' \
	'mass_kg.min|.mass_kg.min = -1' 'mass_kg.max|.mass_kg.max = 0' 'mass_kg.max|.mass_kg.max = 1000' \
	'tolerance_kg|.tolerance_kg = 0' 'tolerance_kg|.tolerance_kg = 0.001 | .population.n = 2000 | .com.values_m = [0, 0.01]' \
	'population.n|.population.n = 2000 | .com.values_m = [0, 0.01, 0.02]' \
	'search|.search = "guess"' 'limit|.limit = {metric: "extension_effort_peak", max: 1, min: 0}' \
	'limit.metric|.limit.metric = "mood"' 'limit.metric|.limit.metric = "final_extension_strength_fraction"' \
	'limit.max|.limit.max = "low"' 'coverage[0]|.coverage = [1]' 'coverage[1]|.coverage = [0.5, 0.5]' \
	'label|.label = 7' 'colour|.colour = 1' 'priority|.priority = 12'; do
	f=${c%%|*}
	post_json /api/v1/envelopes "$(env "${c#*|}")"
	expect_problem "a bad envelope (${c#*|}) is refused naming $f" 400 "$f"
done
req GET "/api/v1/simulations"
jq_ok "nothing was queued" '(.items // .simulations // .runs // []) | length == 0'

# -- a small envelope, and a brute-force grid over its people ---------------------------
T0=$(now_s)
post_json /api/v1/envelopes "$GOOD"
eq "the envelope answers 201" "$STATUS" 201
cp "$BODY" "$T_DIR/e1-post.json"
E1=$(jb .id)
B1=$(jb .batch_id)
case "$E1$B1" in '' | *[!0-9]*) bail "the reply has an id and a batch_id (got '$E1', '$B1')" ;; esac
NC=$(echo "$COMS" | jq length)
jq_ok "the reply: cells = people x positions, the first round one run a cell, max_runs at least that" \
	'.cells == $np * $nc and .count == .cells and .max_runs >= .count' --argjson np "$NP" --argjson nc "$NC"
eq "its Location is /api/v1/envelopes/$E1" "$(hdr Location)" "/api/v1/envelopes/$E1"
req GET "/api/v1/envelopes/$E1"
cp "$BODY" "$T_DIR/e1.json"
jq_ok "GET at once: running, its people (both sexes, drawn), the request as resolved" \
	'.state == "running" and (.people | length) == $np and ([.people[].sex] | unique) == ["female", "male"]
	 and (.people | all(.stature_m > 1.3 and .body_mass_kg > 30)) and .request.search == "interpolate"
	 and .request.limit == {metric: "extension_effort_peak", max: 0.3} and (.request | has("people") | not)' \
	--argjson np "$NP"

# the grid: every person at every position at min, min + step, ..., max
GRID=$(jq -c --argjson step "$STEP" --argjson max "$MAXKG" '
	.request.base as $b | .request.com as $c
	| [range(0; ($max / $step | floor) + 1) | . * $step] as $ms
	| {simulations: [.people[] as $p | range(0; $c.values_m | length) as $j | $ms[] as $m
		| $b + ($p | del(.index, .limits)) + {hbe: {mass_kg: $m, com_m: [$c.values_m[$j], $c.y_m, $c.z_m]},
			label: "grid \($p.index) \($j) \($m)"}]}' "$T_DIR/e1.json")
# from a file: a large grid is more than one argument may hold (128 KiB)
echo "$GRID" >"$T_DIR/grid-req.json"
req POST /api/v1/simulations -H 'Content-Type: application/json' --data-binary @"$T_DIR/grid-req.json"
eq "the grid ($(echo "$GRID" | jq '.simulations | length') runs) answers 201" "$STATUS" 201
G=$(jb .batch_id)
NG=$(echo "$GRID" | jq '.simulations | length')

# wait_env ID TIMEOUT_S: 0 once the envelope is done
wait_env() {
	_s=$(now_s)
	while :; do
		LAST_ENV=$(acurl "$BASE/api/v1/envelopes/$1" 2>/dev/null | jq -c '{state, progress, cells, runs}' 2>/dev/null)
		if echo "$LAST_ENV" | jq -e '.state == "done"' >/dev/null 2>&1; then return 0; fi
		if past "$_s" "$2"; then return 1; fi
		sleep 0.3
	done
}
# the time allowed grows with the grid (a second a run beyond 300 s: a loaded machine)
TMO=$((300 + NG))
if wait_env "$E1" "$TMO"; then ok "envelope $E1 is done ($(elapsed "$T0") s)"; else not_ok "envelope $E1 is done ($LAST_ENV)"; fi
if wait_batch "$G" "$NG" "$TMO"; then ok "the grid's $NG runs are done ($(elapsed "$T0") s)"; else not_ok "the grid is done ($LAST_COUNTS)"; fi

req GET "/api/v1/envelopes/$E1"
cp "$BODY" "$T_DIR/e1.json"
jq_ok "GET: progress 1, every cell done, the runs' counts add up, no more runs than max" \
	'.progress == 1 and .cells.done == .cells.total and .cells.total == $np * $nc
	 and .runs.total == .runs.done and .runs.total <= .runs.max and .runs.total < .runs.grid_equivalent
	 and (.finished_at | type) == "string"' --argjson np "$NP" --argjson nc "$NC"
jq_ok "every person's limit: bracketed within the tolerance, or below min (no mass), or at least max (max)" \
	'[.people[].limits[]] | length == $np * $nc and all(.state == "done" and (
	   (.outcome == "bracketed" and .lo_kg == .mass_kg and .hi_kg - .lo_kg <= $tol + 1e-6 and .lo_kg >= 0 and .hi_kg <= $max)
	   or (.outcome == "below_min" and .mass_kg == null and .hi_kg == 0)
	   or (.outcome == "at_least_max" and .mass_kg == $max)))' \
	--argjson np "$NP" --argjson nc "$NC" --argjson tol "$TOL" --argjson max "$MAXKG"
diag "envelope $E1: $(jq -c '{runs: .runs.total, grid_equivalent: .runs.grid_equivalent,
	outcomes: ([.people[].limits[].outcome] | group_by(.) | map({(.[0]): length}) | add)}' "$T_DIR/e1.json")"

req GET "/api/v1/batches/$B1"
cp "$BODY" "$T_DIR/b1.json"
jq_ok "its runs are ordinary runs of batch $B1: as many as the envelope counts, all done, labelled by person and position" \
	'(.runs | length) == $n and .counts.done == $n and (.runs | all(.label | test("^person [0-9]+, x=")))' \
	--argjson n "$(jq .runs.total "$T_DIR/e1.json")"
req GET "/api/v1/batches/$G"
cp "$BODY" "$T_DIR/grid.json"

# grid_check ENVELOPE.json: per cell, the grid's limit (the largest grid mass
# below the first grid mass over the limit; min when over at min) against
# the envelope's; prints the cells that disagree by the grid's step or more
grid_check() {
	jq -r --slurpfile g "$T_DIR/grid.json" --argjson step "$STEP" --argjson max "$MAXKG" '
	.request.limit.max as $lim
	| ($g[0].runs | map(. as $r | .label | capture("^grid (?<p>[0-9]+) (?<c>[0-9]+) (?<m>.*)$") as $k
		| {p: ($k.p | tonumber), c: ($k.c | tonumber), m: ($k.m | tonumber), v: $r.summary.extension_effort_peak})
		| map(select(.v != null))) as $runs
	| .people[] as $p | $p.limits | to_entries[] | .key as $c | .value as $l
	| ($runs | map(select(.p == $p.index and .c == $c)) | sort_by(.m)) as $cell
	| ([$cell[] | select(.v > $lim) | .m] | first) as $over
	| (if $over == null then $max elif $over == 0 then null else ([$cell[] | select(.m < $over) | .m] | last) end) as $gl
	| select(($cell | length) == 0
		or ($l.outcome == "below_min" and $gl != null)
		or ($l.outcome != "below_min" and ($gl == null or (($gl - $l.mass_kg) | fabs) >= $step)))
	| "person \($p.index) position \($c): envelope \($l.outcome) \($l.mass_kg), grid \($gl)"' "$1" ||
		echo "jq failed over $1"
}
eq "every person's limit is the grid's within the grid's step ($STEP kg)" "$(grid_check "$T_DIR/e1.json")" ""

# cov_check ENVELOPE.json: each coverage's mass against the order statistic
# of the people's limits recomputed here (below min = -1, at least max =
# max), and its interval's ends the order statistics of its ci_ranks;
# prints what disagrees
cov_check() {
	jq -r --argjson max "$MAXKG" '
	.people as $pp | .com[] | .index as $c
	| ([$pp[].limits[$c] | select(.state == "done") | if .outcome == "below_min" then -1 else .mass_kg end] | sort) as $L
	| ($L | length) as $n | .n as $nn | .limits[]
	| ($n - ((.coverage * $n - 1e-9) | ceil) + 1) as $k
	| $L[$k - 1] as $want
	| ([$L[] | select(. >= $want)] | length) as $covered
	| (if .ci_ranks[0] >= 1 then $L[.ci_ranks[0] - 1] | if . == -1 then null else . end else null end) as $lo
	| (if .ci_ranks[1] <= $n then $L[.ci_ranks[1] - 1] | if . == -1 then null else . end else null end) as $hi
	| select($nn != $n or .rank != $k or (if $want == -1 then .mass_kg != null or .bound != "below_min" else .mass_kg != $want end)
		or .ci_low_kg != $lo or .ci_high_kg != $hi or .ci_ranks[0] > $k or .ci_ranks[1] < $k
		or $covered < .coverage * $n - 1e-9
		or (.ci_low_kg != null and .mass_kg != null and .ci_low_kg > .mass_kg)
		or (.ci_high_kg != null and .mass_kg != null and .ci_high_kg < .mass_kg) or .ci_level < 0.95)
	| "position \($c) coverage \(.coverage): mass \(.mass_kg) rank \(.rank), want \($want) rank \($k) (n \($n), covered \($covered))"' "$1" ||
		echo "jq failed over $1"
}
eq "each coverage's mass is the order statistic of the people's limits, inside its interval" "$(cov_check "$T_DIR/e1.json")" ""

req GET "/api/v1/envelopes/$E1/envelope.csv"
tr -d '\r' <"$BODY" >"$T_DIR/e1.csv"
case $CTYPE in text/csv*) ok "envelope.csv is text/csv" ;; *) not_ok "envelope.csv is text/csv (got '$CTYPE')" ;; esac
eq "envelope.csv: a header and one row per position and coverage" "$(wc -l <"$T_DIR/e1.csv" | tr -d ' ')" $((1 + NC * 2))
want=$(jq -r '.com[] | .index as $i | .limits[] | "\($i),\(.coverage),\(.mass_kg // "")"' "$T_DIR/e1.json")
got=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) c[$i] = i; next }
	{ m = $c["mass_limit_kg"]; printf "%s,%s,%s\n", $c["com_index"], $c["coverage"] + 0, m == "" ? "" : m + 0 }' "$T_DIR/e1.csv")
want=$(echo "$want" | awk -F, '{ printf "%s,%s,%s\n", $1, $2 + 0, $3 == "" ? "" : $3 + 0 }')
eq "envelope.csv's mass limits are GET's" "$got" "$want"

# the 134 N·cm line against the grid's own runs at each position: 134 kg
# over the moment per kg lies within what the grid's runs say
cp "$T_DIR/e1.json" "$BODY"
jq_ok "each position's 134 N·cm line is within the grid's runs' 134 x mass / weight moment" \
	'[.com[] | .index as $c | .weight_moment_line_kg as $w
	  | [$g[0].runs[] | select((.label | split(" ") | .[2] | tonumber) == $c and .summary.hbe_weight_moment_Ncm > 0)
	     | 134 * (.label | split(" ") | .[3] | tonumber) / .summary.hbe_weight_moment_Ncm] as $r
	  | ($r | length) > 0 and $w != null and $w >= ($r | min) - 1e-6 and $w <= ($r | max) + 1e-6] | all' \
	--slurpfile g "$T_DIR/grid.json"

# export.xlsx of the envelope's batch: its runs and the sheet "Envelope"
# with envelope.csv's rows (openpyxl in read-only mode: only that sheet is
# parsed, not the runs' series sheets)
req GET "/api/v1/export.xlsx?batch=$B1"
cp "$BODY" "$T_DIR/e1.xlsx"
if "$HTAT_PYTHON" -c 'import openpyxl' 2>/dev/null; then
	if "$HTAT_PYTHON" -c '
import csv, json, sys, openpyxl
wb = openpyxl.load_workbook(sys.argv[1], read_only=True)
rows = [["" if v is None else v for v in r] for r in wb["Envelope"].iter_rows(values_only=True)] if "Envelope" in wb.sheetnames else []
json.dump({"sheets": wb.sheetnames, "rows": rows}, sys.stdout)' "$T_DIR/e1.xlsx" >"$T_DIR/xlsx.json" 2>"$T_DIR/xlsx.err"; then
		ok "openpyxl reads the envelope batch's export.xlsx"
	else
		not_ok "openpyxl reads the envelope batch's export.xlsx ($(cat "$T_DIR/xlsx.err"))"
	fi
	cp "$T_DIR/xlsx.json" "$BODY"
	jq_ok "the sheets: Summary first, Envelope last" '.sheets[0] == "Summary" and .sheets[-1] == "Envelope"'
	# both as text, numbers to 6 significant digits
	norm() { awk -F'\t' '{ for (i = 1; i <= NF; i++) { v = $i; if (v ~ /^-?[0-9.]+(e-?[0-9]+)?$/) v = sprintf("%.6g", v); printf "%s%s", v, i < NF ? "\t" : "\n" } }'; }
	tr ',' '\t' <"$T_DIR/e1.csv" | norm >"$T_DIR/a.tsv"
	jq -r '.rows[] | map(tostring) | join("\t")' "$T_DIR/xlsx.json" | norm >"$T_DIR/b.tsv"
	check "the Envelope sheet holds envelope.csv's cells" cmp -s "$T_DIR/a.tsv" "$T_DIR/b.tsv"
else
	skip "the envelope's XLSX sheet" "openpyxl is not installed"
fi

# -- the same people, another limit chosen from the grid ---------------------------------
# the median over the cells of the metric at the grid's middle mass: some
# cells are over it below max and within it above min
LIM2=$(jq --argjson mid "$(awk -v s="$STEP" -v m="$MAXKG" 'BEGIN { print int(m / s / 2) * s }')" '
	[.runs[] | select(.label | endswith(" \($mid)")) | .summary.extension_effort_peak] | sort | .[length / 2 | floor]' \
	"$T_DIR/grid.json")
case $LIM2 in '' | null) bail "the grid has the metric at its middle mass (got '$LIM2')" ;; esac
# the sign of the change: a higher limit never lowers a person's mass
SIGN=$(jq -n --argjson a "$LIM2" 'if $a > 0.3 then 1 else -1 end')
post_json /api/v1/envelopes "$(env ".population = {same_people_as: $E1} | .limit.max = $LIM2 | .priority = 7")"
eq "an envelope with same_people_as $E1, limit $LIM2 and priority 7 answers 201" "$STATUS" 201
E2=$(jb .id)
B2=$(jb .batch_id)
if wait_env "$E2" 300; then ok "envelope $E2 is done"; else not_ok "envelope $E2 is done ($LAST_ENV)"; fi
req GET "/api/v1/simulations?batch=$B2&limit=1000"
jq_ok "every run of envelope $E2 (the scheduler's too) has priority 7" \
	'(.simulations | length) > (.simulations | map(select(.label | endswith(", 5 kg"))) | length)
	 and (.simulations | all(.priority == 7))'
req GET "/api/v1/envelopes/$E2"
cp "$BODY" "$T_DIR/e2.json"
jq_ok "envelope $E2 has envelope $E1's people" '[.people[] | del(.limits)] == [$e1[0].people[] | del(.limits)]
	and .request.population.same_people_as == $id' --slurpfile e1 "$T_DIR/e1.json" --argjson id "$E1"
jq_ok "some of its cells are bracketed" '[.people[].limits[] | select(.outcome == "bracketed")] | length >= 1'
eq "its limits are the grid's within the grid's step too" "$(grid_check "$T_DIR/e2.json")" ""
eq "its coverages are its people's order statistics" "$(cov_check "$T_DIR/e2.json")" ""
# a person's mass as a number: below min is -1
jq_ok "limit $LIM2 against 0.3: every person's mass moves the same way as the limit (beyond the tolerance, none the other way)" \
	'def m: if .outcome == "below_min" then -1 else .mass_kg end;
	 [.people as $p | range(0; $p | length) as $i | range(0; $p[$i].limits | length) as $c
	  | (($p[$i].limits[$c] | m) - ($e1[0].people[$i].limits[$c] | m)) * $sign | select(. < -$tol)]
	 | length == 0' --slurpfile e1 "$T_DIR/e1.json" --argjson tol "$TOL" --argjson sign "$SIGN"


# -- a mission as the base, a mission metric as the limit --------------------------------
MISSION='{"fatigue": "none", "mission": {"segments": [{"activity": "walk", "duration_s": 3},
	{"activity": "stand", "duration_s": 2, "hbe": {"mass_kg": 0}}]}}'
post_json /api/v1/envelopes "$(env ".base = $MISSION | .population.n = 2 | .com.values_m = [0.04] | .tolerance_kg = 0.5
	| .limit = {metric: \"mission_t1c7_impulse_Ns\", max: 1e9}")"
eq "an envelope over a mission (limit mission_t1c7_impulse_Ns <= 1e9) answers 201" "$STATUS" 201
EM=$(jb .id)
BM=$(jb .batch_id)
if wait_env "$EM" 120; then ok "the mission envelope $EM is done"; else not_ok "the mission envelope $EM is done ($LAST_ENV)"; fi
req GET "/api/v1/simulations?batch=$BM"
cp "$BODY" "$T_DIR/em-runs.json"
jq_ok "its runs are missions at the searched mass, a segment's own HBE (helmet off) kept" \
	'(.simulations | length) == 2 and (.simulations | all(.state == "done" and .setup.hbe.mass_kg == 5
	  and .setup.mission.segments[1].hbe.mass_kg == 0 and (.setup.mission.segments | length) == 2
	  and .summary.mission_t1c7_impulse_Ns > 0))'
# the limit under every person's impulse at 5 kg: each cell is over at max, so
# the search runs on the mission metric (bracketed or, over at 0 kg too, below min)
LIMM=$(jq '[.simulations[].summary.mission_t1c7_impulse_Ns] | min * 0.9' "$T_DIR/em-runs.json")
post_json /api/v1/envelopes "$(env ".base = $MISSION | .population = {same_people_as: $EM} | .com.values_m = [0.04]
	| .tolerance_kg = 0.5 | .limit = {metric: \"mission_t1c7_impulse_Ns\", max: $LIMM}")"
eq "the same people with limit $LIMM N·s answers 201" "$STATUS" 201
EM2=$(jb .id)
if wait_env "$EM2" 300; then ok "envelope $EM2 is done"; else not_ok "envelope $EM2 is done ($LAST_ENV)"; fi
req GET "/api/v1/envelopes/$EM2"
jq_ok "every cell was searched below max: bracketed within the tolerance or below min, with at least 2 runs" \
	'[.people[].limits[]] | length == 2 and all(.state == "done" and .runs >= 2 and
	  ((.outcome == "bracketed" and .hi_kg - .lo_kg <= 0.5 + 1e-6 and .hi_kg <= 5) or .outcome == "below_min"))'
post_json /api/v1/envelopes "$(env '.limit = {metric: "final_extension_strength_fraction", min: 0.8}')"
expect_problem "a mission metric on a single activity's envelope is refused naming limit.metric" 400 limit.metric

# -- canceled: the cells end canceled, nothing more is queued -------------------------------
post_json /api/v1/envelopes "$(env '.population.n = 2 | .com.values_m = [0.02] | .label = "slow:30"')"
eq "a slow envelope (2 cells) answers 201" "$STATUS" 201
E3=$(jb .id)
B3=$(jb .batch_id)
req GET "/api/v1/batches/$B3"
for id in $(jb '.runs[].id'); do req POST "/api/v1/simulations/$id/cancel"; done
if wait_env "$E3" 30; then ok "envelope $E3 is done once its runs are canceled"; else not_ok "envelope $E3 is done ($LAST_ENV)"; fi
sleep 1
req GET "/api/v1/envelopes/$E3"
jq_ok "its cells are canceled, its 2 runs canceled and no others queued" \
	'.cells.canceled == 2 and .runs.total == 2 and .runs.canceled == 2 and (.people | all(.limits | all(.state == "canceled")))
	 and (.com | all(.n == 0 and (.limits | all(.bound == "no_people" and .mass_kg == null))))'
req GET "/api/v1/envelopes/999"
expect_problem "an unknown envelope is 404" 404
