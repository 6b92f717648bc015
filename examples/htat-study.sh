#!/bin/sh
# htat-study.sh -- the HTAT tradespace study through htatd's HTTP API.
#
# Usage: examples/htat-study.sh URL [OUT_DIR]
#   URL      a running htatd, e.g. http://127.0.0.1:8080 (a token, if htatd
#            wants one, is read from $HTAT_TOKEN)
#   OUT_DIR  where the results go (default ./htat-study-out)
# Needs curl and jq (plus the shell and sleep); HTAT_STUDY_TIMEOUT (seconds,
# default 900) bounds the wait for the runs.
#
# Base configuration: the fielded US Army Advanced Combat Helmet with an
# AN/PVS-14 monocular on its mount, preset "ach-pvs14" of models/hbe.json
# (reference/model-data.md §5: ACH 1.5 kg, AN/PVS-14 0.31 kg, plus an assumed
# 0.15 kg mount): 1.96 kg, centre of mass [0.0281, 0.0232, 0] m relative to
# the head's centre of mass (x anterior, y superior, z right; 28.1 mm
# anterior, 23.2 mm superior), inertia as in the preset; walking (one gait
# cycle), strength percentile 50, no fatigue, HTAT Table 1's fatigue model
# ("fatigue_model": "3cc-table1": the study reproduces the paper's).  The
# preset's mass properties are read from GET /api/v1/options, so the script
# follows models/hbe.json.
#
# Four sweeps, each for female and male (sex is the sweep's first key):
#   mass        hbe.mass_kg 1, 1.5, 2, 2.5, 3, 3.5, 4 at the base
#               configuration's centre of mass (a custom HBE {mass_kg, com_m};
#               its inertia is htatd's default m (75 mm)^2 per axis, not
#               the preset's);                                 reference 1 kg
#   com         hbe.com_m[0] -0.02 ... 0.10 m (-2 ... 10 cm anterior of the
#               head's centre of mass) at 2 kg, y and z of the base
#               configuration (23.2 mm superior, 0 lateral);   reference 0 cm
#   fatigue     none, mild, moderate, severe, base configuration;
#                                                              reference none
#   population  strength_percentile 5, 25, 50, 75, 95, base configuration;
#                                              reference the 50th percentile
#
# It waits for the runs (polling GET /api/v1/sweeps/{id}), prints a table
# per study and sex (T1-C7 impulse, its change from the study's reference in
# N s and %, peak T1-C7 force) and the population's spread, and writes to
# OUT_DIR:
#   tables.txt          the tables as printed
#   results.json        base configuration, studies, rows, spread, timing
#   results.csv         one row per run (study, sex, value, impulse, change, peak, ...)
#   spread.csv          the population spread per sex
#   htat-study.xlsx     GET /api/v1/export.xlsx of every run (summary + series)
#   htat-study.csv      GET /api/v1/export.csv of every run
#   sweeps/*.json       the sweeps as htatd returned them
# Exit status: 0 done; 1 htatd unreachable, a request refused, a run failed
# or the wait timed out; 2 bad usage.
set -eu

usage() { echo "usage: $0 URL [OUT_DIR]" >&2; exit 2; }
die() { echo "htat-study: $*" >&2; exit 1; }

if [ $# -lt 1 ] || [ $# -gt 2 ]; then usage; fi
URL=${1%/}
OUT=${2:-./htat-study-out}
TIMEOUT=${HTAT_STUDY_TIMEOUT:-900}
POLL=2
case $URL in http://* | https://*) ;; *) usage ;; esac
case $TIMEOUT in '' | *[!0-9]*) die "HTAT_STUDY_TIMEOUT must be a whole number of seconds" ;; esac
command -v curl >/dev/null 2>&1 || die "curl is not installed"
command -v jq >/dev/null 2>&1 || die "jq is not installed"

mkdir -p "$OUT/sweeps" || die "cannot create $OUT"
TMP="$OUT/.tmp"
mkdir -p "$TMP"
trap 'rm -rf "$TMP"' EXIT

AUTH=""
[ -n "${HTAT_TOKEN:-}" ] && AUTH="Authorization: Bearer $HTAT_TOKEN"

# api METHOD PATH OUTFILE [BODY_FILE] -> the HTTP status on stdout; dies
# when htatd cannot be reached.
api() {
	if [ -n "${4:-}" ]; then
		code=$(curl -sS --max-time 60 -o "$3" -w '%{http_code}' -X "$1" ${AUTH:+-H "$AUTH"} \
			-H 'Content-Type: application/json' --data-binary "@$4" "$URL$2" 2>"$TMP/curl.err") ||
			die "htatd is not reachable at $URL ($(cat "$TMP/curl.err"))"
	else
		code=$(curl -sS --max-time 300 -o "$3" -w '%{http_code}' -X "$1" ${AUTH:+-H "$AUTH"} \
			"$URL$2" 2>"$TMP/curl.err") ||
			die "htatd is not reachable at $URL ($(cat "$TMP/curl.err"))"
	fi
	echo "$code"
}

# problem FILE -> one line from an application/problem+json body
problem() {
	jq -r '[.title, .detail, (.errors // [] | map("\(.field): \(.message)") | join("; "))]
		| map(select(. != null and . != "")) | join(": ")' "$1" 2>/dev/null || cat "$1"
}

# --- htatd there? ---------------------------------------------------------
code=$(api GET /healthz "$TMP/health.json")
[ "$code" = 200 ] || die "htatd at $URL is not ready (GET /healthz answered $code: $(cat "$TMP/health.json"))"
VERSION=$(jq -r .version "$TMP/health.json")

# --- the base configuration from the preset ---------------------------------
code=$(api GET /api/v1/options "$TMP/options.json")
[ "$code" = 200 ] || die "GET /api/v1/options answered $code: $(problem "$TMP/options.json")"
jq -e '.hbe_presets[] | select(.id == "ach-pvs14")' "$TMP/options.json" >"$TMP/preset.json" ||
	die "htatd has no HBE preset ach-pvs14"
BASECOM=$(jq -c .com_m "$TMP/preset.json")
jq -n --slurpfile p "$TMP/preset.json" --arg v "$VERSION" --arg url "$URL" '{
	htatd_url: $url, htatd_version: $v,
	preset: $p[0],
	setup: {activity: "walk", hbe: {preset: "ach-pvs14"}, strength_percentile: 50, fatigue: "none", fatigue_model: "3cc-table1"}
}' >"$OUT/base.json"

echo "htat-study: htatd $VERSION at $URL; base: ach-pvs14 ($(jq -r .mass_kg "$TMP/preset.json") kg," \
	"centre of mass $BASECOM m), walking, strength 50, fatigue none"

# --- submit the four sweeps -------------------------------------------------
# sweep NAME BODY_JSON -> OUT/sweeps/NAME.id holds the batch id
sweep() {
	printf '%s\n' "$2" >"$TMP/$1.req"
	code=$(api POST /api/v1/sweeps "$TMP/$1.resp" "$TMP/$1.req")
	[ "$code" = 201 ] || die "POST /api/v1/sweeps ($1) answered $code: $(problem "$TMP/$1.resp")"
	jq -r .batch_id "$TMP/$1.resp" >"$TMP/$1.id"
	echo "htat-study: sweep $1: batch $(cat "$TMP/$1.id"), $(jq -r .count "$TMP/$1.resp") runs"
}

SEXES='["female", "male"]'
sweep mass "$(jq -n --argjson c "$BASECOM" --argjson s "$SEXES" '{
	base: {sex: "female", activity: "walk", hbe: {mass_kg: 1, com_m: $c}, strength_percentile: 50, fatigue: "none", fatigue_model: "3cc-table1"},
	vary: {sex: $s, "hbe.mass_kg": [1, 1.5, 2, 2.5, 3, 3.5, 4]},
	label: "htat-study mass (at the ach-pvs14 centre of mass)"}')"
sweep com "$(jq -n --argjson c "$BASECOM" --argjson s "$SEXES" '{
	base: {sex: "female", activity: "walk", hbe: {mass_kg: 2, com_m: $c}, strength_percentile: 50, fatigue: "none", fatigue_model: "3cc-table1"},
	vary: {sex: $s, "hbe.com_m[0]": [-0.02, 0, 0.02, 0.04, 0.06, 0.08, 0.10]},
	label: "htat-study com (2 kg, y and z of ach-pvs14)"}')"
sweep fatigue "$(jq -n --argjson s "$SEXES" '{
	base: {sex: "female", activity: "walk", hbe: {preset: "ach-pvs14"}, strength_percentile: 50, fatigue: "none", fatigue_model: "3cc-table1"},
	vary: {sex: $s, fatigue: ["none", "mild", "moderate", "severe"]},
	label: "htat-study fatigue (ach-pvs14)"}')"
sweep population "$(jq -n --argjson s "$SEXES" '{
	base: {sex: "female", activity: "walk", hbe: {preset: "ach-pvs14"}, strength_percentile: 50, fatigue: "none", fatigue_model: "3cc-table1"},
	vary: {sex: $s, strength_percentile: [5, 25, 50, 75, 95]},
	label: "htat-study population (ach-pvs14)"}')"

STUDIES="mass com fatigue population"

# --- wait -------------------------------------------------------------------
polls=$(((TIMEOUT + POLL - 1) / POLL))
last=""
while :; do
	pending=0 done_n=0 total=0 bad=""
	for s in $STUDIES; do
		code=$(api GET "/api/v1/sweeps/$(cat "$TMP/$s.id")" "$OUT/sweeps/$s.json")
		[ "$code" = 200 ] || die "GET /api/v1/sweeps/$(cat "$TMP/$s.id") answered $code: $(problem "$OUT/sweeps/$s.json")"
		counts=$(jq -er '.counts | "\(.queued + .running) \(.done) \(.queued + .running + .done + .failed + .canceled) \(.failed + .canceled)"' \
			"$OUT/sweeps/$s.json") || die "GET /api/v1/sweeps/$(cat "$TMP/$s.id") gave no counts"
		# shellcheck disable=SC2086 # four numbers, split on purpose
		set -- $counts
		pending=$((pending + $1)) done_n=$((done_n + $2)) total=$((total + $3))
		[ "$4" = 0 ] || bad="$bad $s"
	done
	if [ -n "$bad" ]; then
		for s in $bad; do
			for id in $(jq -r '.runs[] | select(.state == "failed" or .state == "canceled") | .id' "$OUT/sweeps/$s.json"); do
				api GET "/api/v1/simulations/$id" "$TMP/run.json" >/dev/null
				jq -r '"htat-study: run \(.id) (\(.label)) \(.state): \(.error.reason // "-"): \(.error.message // "")"' \
					"$TMP/run.json" >&2
			done
		done
		die "runs failed in sweep(s):$bad"
	fi
	if [ "$done_n/$total" != "$last" ]; then
		echo "htat-study: $done_n of $total runs done"
		last="$done_n/$total"
	fi
	[ "$pending" -gt 0 ] || break
	polls=$((polls - 1))
	[ "$polls" -gt 0 ] || die "timed out after ${TIMEOUT} s with $pending runs queued or running (HTAT_STUDY_TIMEOUT)"
	sleep "$POLL"
done

# --- downloads ----------------------------------------------------------------
IDS=$(jq -rs '[.[].runs[].id] | sort | map(tostring) | join(",")' \
	"$OUT/sweeps/mass.json" "$OUT/sweeps/com.json" "$OUT/sweeps/fatigue.json" "$OUT/sweeps/population.json")
code=$(api GET "/api/v1/simulations?ids=$IDS&limit=1000&order=asc" "$TMP/runs.json")
[ "$code" = 200 ] || die "GET /api/v1/simulations answered $code: $(problem "$TMP/runs.json")"
code=$(api GET "/api/v1/export.xlsx?ids=$IDS" "$OUT/htat-study.xlsx")
[ "$code" = 200 ] || die "GET /api/v1/export.xlsx answered $code: $(problem "$OUT/htat-study.xlsx")"
code=$(api GET "/api/v1/export.csv?ids=$IDS" "$OUT/htat-study.csv")
[ "$code" = 200 ] || die "GET /api/v1/export.csv answered $code: $(problem "$OUT/htat-study.csv")"

# --- results ------------------------------------------------------------------
jq -n \
	--slurpfile mass "$OUT/sweeps/mass.json" --slurpfile com "$OUT/sweeps/com.json" \
	--slurpfile fatigue "$OUT/sweeps/fatigue.json" --slurpfile population "$OUT/sweeps/population.json" \
	--slurpfile runs "$TMP/runs.json" --slurpfile base "$OUT/base.json" '
def ts: (.[0:19] + "Z" | fromdateiso8601) + (.[20:23] | tonumber) / 1000;
def levels: ["none", "mild", "moderate", "severe"];
[
 {id: "mass", title: "HBE mass at the base configuration'"'"'s centre of mass", key: "hbe.mass_kg",
  column: "mass kg", unit: "kg", ref: 1, sweep: $mass[0]},
 {id: "com", title: "HBE centre of mass anterior of the head'"'"'s, 2 kg", key: "hbe.com_m[0]",
  column: "x cm", unit: "cm", ref: 0, sweep: $com[0]},
 {id: "fatigue", title: "Fatigue level, base configuration", key: "fatigue",
  column: "fatigue", unit: "", ref: 0, sweep: $fatigue[0]},
 {id: "population", title: "Strength percentile (the population view), base configuration", key: "strength_percentile",
  column: "percentile", unit: "percentile", ref: 50, sweep: $population[0]}
] as $studies
| {
  base: $base[0],
  studies: [ $studies[] | . as $st
    | ([ .sweep.runs[] | .varied[$st.key] as $v
        | {study: $st.id, sex: .varied.sex, run_id: .id, value: $v,
           x: (if $st.id == "fatigue" then (levels | index($v))
               elif $st.id == "com" then ($v * 100 * 1e6 | round) / 1e6
               else $v end),
           impulse_Ns: .summary.t1c7_impulse_Ns, peak_N: .summary.t1c7_peak_N,
           mean_N: .summary.t1c7_mean_N, compression_peak_N: .summary.t1c7_compression_peak_N,
           shear_peak_N: .summary.t1c7_shear_peak_N, weight_moment_Ncm: .summary.hbe_weight_moment_Ncm,
           tracking_rms_deg: .summary.tracking_rms_deg, reserve_peak_Nm: .summary.reserve_peak_Nm,
           net_moment_peak_Nm: .summary.net_moment_peak_Nm, model_version: .summary.model_version,
           warnings: .summary.warnings} ]) as $rows
    | {id, title, key, column, unit, reference: (if .id == "fatigue" then "none" else .ref end),
       batch: .sweep.id,
       rows: [ $rows[] | . as $r
         | ([$rows[] | select(.sex == $r.sex and .x == $st.ref)][0]
            // error("no reference run (\($st.key) = \($st.ref)) for \($r.sex) in study \($st.id)")) as $ref
         | . + {ref_impulse_Ns: $ref.impulse_Ns,
                delta_Ns: (.impulse_Ns - $ref.impulse_Ns),
                delta_pct: (100 * (.impulse_Ns - $ref.impulse_Ns) / $ref.impulse_Ns),
                delta_peak_N: (.peak_N - $ref.peak_N)} ] } ],
  timing: ($runs[0].simulations
    | {runs: length,
       first_created: (map(.created_at) | min), last_finished: (map(.finished_at) | max),
       span_s: ((map(.finished_at | ts) | max) - (map(.created_at | ts) | min)),
       run_time_sum_s: (map((.finished_at | ts) - (.started_at | ts)) | add),
       run_time_mean_s: (map((.finished_at | ts) - (.started_at | ts)) | add / length)})
}
| .spread = [ .studies[] | select(.id == "population") | .rows | group_by(.sex)[]
    | (map(.impulse_Ns) | min) as $lo | (map(.impulse_Ns) | max) as $hi
    | {sex: .[0].sex, min_Ns: $lo, max_Ns: $hi, range_Ns: ($hi - $lo),
       p50_Ns: (map(select(.x == 50))[0].impulse_Ns),
       range_pct_of_p50: (100 * ($hi - $lo) / (map(select(.x == 50))[0].impulse_Ns)),
       min_at_percentile: (min_by(.impulse_Ns).x), max_at_percentile: (max_by(.impulse_Ns).x),
       peak_min_N: (map(.peak_N) | min), peak_max_N: (map(.peak_N) | max)} ]
' >"$OUT/results.json" || die "could not assemble the results (see the jq message above)"

jq -r '
["study", "sex", "value", "x", "unit", "run_id", "t1c7_impulse_Ns", "delta_Ns", "delta_pct", "t1c7_peak_N",
 "delta_peak_N", "t1c7_mean_N", "hbe_weight_moment_Ncm", "tracking_rms_deg", "reserve_peak_Nm", "warnings"],
(.studies[] | .unit as $u | .rows[]
 | [.study, .sex, .value, .x, $u, .run_id, .impulse_Ns, .delta_Ns, .delta_pct, .peak_N, .delta_peak_N,
    .mean_N, .weight_moment_Ncm, .tracking_rms_deg, .reserve_peak_Nm, (.warnings | length)])
| @csv' "$OUT/results.json" >"$OUT/results.csv"
jq -r '["sex", "min_Ns", "max_Ns", "range_Ns", "p50_Ns", "range_pct_of_p50", "min_at_percentile", "max_at_percentile",
 "peak_min_N", "peak_max_N"],
(.spread[] | [.sex, .min_Ns, .max_Ns, .range_Ns, .p50_Ns, .range_pct_of_p50, .min_at_percentile, .max_at_percentile,
 .peak_min_N, .peak_max_N]) | @csv' "$OUT/results.json" >"$OUT/spread.csv"

# --- tables -------------------------------------------------------------------
jq -r '
def fmt(d): . as $x | ($x | fabs * pow(10; d) | round) as $i | ($i | tostring) as $t
  | (if d == 0 then $t else ("0" * (d + 1 - ($t | length))) + $t | .[0:length - d] + "." + .[length - d:] end) as $m
  | (if $x < 0 and $i != 0 then "-" else "" end) + $m;
def sfmt(d): (if . > 0 and (fabs * pow(10; d) | round) != 0 then "+" else "" end) + fmt(d);
def lpad(n): tostring | (" " * ([n - length, 0] | max)) + .;
def vfmt: if type == "string" then . elif . == (. | floor) then fmt(0) else fmt(1) end;
.base as $b
| "HTAT study: htatd \($b.htatd_version); base ach-pvs14 = \($b.preset.label), \($b.preset.mass_kg) kg, centre of mass [\($b.preset.com_m | map(fmt(4)) | join(", "))] m; walking, strength percentile 50, no fatigue",
  "T1-C7 impulse over one walking gait cycle (N s), its change from the study'"'"'s reference, peak T1-C7 force (N)",
  "",
  (.studies[] as $s | ($s.rows | group_by(.sex)[]) as $g
   | "\($s.title) -- \($g[0].sex) (reference: \($s.reference)\(if $s.unit == "" or $s.unit == "percentile" then "" else " " + $s.unit end))",
     ($s.column | lpad(11)) + ("impulse N s" | lpad(13)) + ("change N s" | lpad(12)) + ("change %" | lpad(10)) + ("peak N" | lpad(9)),
     ($g | sort_by(.x)[] | (.value | if $s.id == "com" then . * 100 | vfmt else vfmt end | lpad(11))
        + (.impulse_Ns | fmt(1) | lpad(13)) + (.delta_Ns | sfmt(1) | lpad(12)) + (.delta_pct | sfmt(2) | lpad(10))
        + (.peak_N | fmt(1) | lpad(9)) + (if (.warnings | length) > 0 then "  warning: " + (.warnings | join("; ")) else "" end)),
     ""),
  "Population spread of the T1-C7 impulse, strength percentiles 5-95, base configuration",
  ("sex" | lpad(7)) + ("min N s" | lpad(10)) + ("max N s" | lpad(10)) + ("max-min N s" | lpad(13)) + ("% of P50" | lpad(10)) + ("P50 N s" | lpad(10)),
  (.spread[] | (.sex | lpad(7)) + (.min_Ns | fmt(1) | lpad(10)) + (.max_Ns | fmt(1) | lpad(10)) + (.range_Ns | fmt(1) | lpad(13))
     + (.range_pct_of_p50 | fmt(2) | lpad(10)) + (.p50_Ns | fmt(1) | lpad(10))),
  "",
  (.timing | "\(.runs) runs, all done; first submitted \(.first_created), last finished \(.last_finished) (\(.span_s | fmt(1)) s); run time \(.run_time_sum_s | fmt(1)) s in all, \(.run_time_mean_s | fmt(2)) s per run"),
  "model version \([.studies[].rows[].model_version] | unique | join(", "))"
' "$OUT/results.json" >"$OUT/tables.txt"

cat "$OUT/tables.txt"
echo
echo "htat-study: results in $OUT (tables.txt, results.json, results.csv, spread.csv, htat-study.xlsx, htat-study.csv, sweeps/)"
