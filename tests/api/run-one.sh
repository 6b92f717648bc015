#!/bin/sh
# run-one.sh -- one run through a real htatd: submitted, polled to done with
# metrics and times; its series as JSON (channels with units), CSV and
# OpenSim .sto all parse and agree with the summary.  Prints TAP lines.
. "$(dirname "$0")/lib.sh"

htatd_start || bail "htatd starts on 127.0.0.1:0"
ok "htatd starts on 127.0.0.1:0"

# -- submit ---------------------------------------------------------------
post_json /api/v1/simulations "$(echo "$PRONE" | jq -c '. + {label: "run-one"}')"
eq "POST /api/v1/simulations answers 201" "$STATUS" 201
ID=$(jb .id)
case $ID in
'' | *[!0-9]*) bail "the reply holds the new run's id (got '$ID')" ;;
esac
eq "Location names the new run" "$(hdr Location)" "/api/v1/simulations/$ID"
jq_ok "the new run is queued with its label, no times but created_at" \
	'.state == "queued" and .label == "run-one" and (.created_at|type) == "string" and .started_at == null
	 and .finished_at == null and .setup.activity == "prone" and .setup.hbe.mass_kg == 1'

# -- poll -----------------------------------------------------------------
T0=$(now_s)
if wait_state "$ID" done 30; then
	ok "run $ID is done within 30 s ($(elapsed "$T0") s)"
else
	bail "run $ID is done within 30 s (last state '$LAST_STATE')"
fi
req GET "/api/v1/simulations/$ID"
cp "$BODY" "$T_DIR/run.json"
jq_ok "summary.t1c7_impulse_Ns is a number > 0" '(.summary.t1c7_impulse_Ns|type) == "number" and .summary.t1c7_impulse_Ns > 0'
jq_ok "summary.frames is an integer > 0" '(.summary.frames|type) == "number" and .summary.frames > 0 and (.summary.frames|floor) == .summary.frames'
jq_ok "started_at and finished_at are set" '(.started_at|type) == "string" and (.finished_at|type) == "string"'
jq_ok "created_at <= started_at <= finished_at (RFC 3339 UTC)" \
	'[.created_at, .started_at, .finished_at] | all(test("^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}(\\.[0-9]+)?Z$"))
	 and (.[0] <= .[1]) and (.[1] <= .[2])'
jq_ok "a done run has progress 1, one attempt and no error" '.progress == 1 and .attempts == 1 and (has("error")|not)'
FRAMES=$(jq -r .summary.frames "$T_DIR/run.json")

# -- the result contract (core/metric.h) in GET /api/v1/options ----------
req GET /api/v1/options
cp "$BODY" "$T_DIR/options.json"
# (a mission's metrics, "mission": true, are only in a mission's summary: tests/api/mission.sh)
jq_ok "options.metrics: name, unit, label, description, key for each, in the summary's order" \
	'(.metrics|length) > 0 and (.metrics|all((.name|type) == "string" and (.unit|type) == "string"
	  and (.label|length) > 0 and (.description|length) > 0 and (.key|type) == "boolean"))
	 and ([.metrics[] | select(.mission | not) | .name] == ($run.summary|keys_unsorted|.[0:($m|length)]))' \
	--slurpfile r "$T_DIR/run.json" --argjson m "$(jq -c '[.metrics[] | select(.mission | not)]' "$BODY")" \
	--argjson run "$(cat "$T_DIR/run.json")"
jq_ok "options.metrics: every run's metric is in the done run's summary, a number or (type string) a text" \
	'[.metrics[] | select(.mission | not)] | all(. as $m | $run.summary[$m.name] | type == (if $m.type == "string" then "string" else "number" end))' --argjson run "$(cat "$T_DIR/run.json")"
jq_ok "options.thresholds: the reserve fraction and the tracking RMS (deg) a trusted result stays within" \
	'.thresholds.reserve_fraction_max > 0 and .thresholds.reserve_fraction_max < 1
	 and .thresholds.tracking_rms_max_deg > 0'

# -- series as JSON -------------------------------------------------------
req GET "/api/v1/simulations/$ID/series"
eq "GET …/series answers 200 application/json" "$STATUS $CTYPE" "200 application/json"
cp "$BODY" "$T_DIR/series.json"
jq_ok "series JSON: id and frames match the run's summary" \
	'.id == $id and .frames == $f and (.time_s|length) == $f' --argjson id "$ID" --argjson f "$FRAMES"
jq_ok "series JSON: time_s starts at 0 and strictly increases" \
	'.time_s[0] == 0 and ([range(1; .time_s|length) as $i | .time_s[$i] > .time_s[$i-1]] | all)'
jq_ok "series JSON: every channel has a name, a non-empty unit and frames values" \
	'(.channels|length) > 0 and (.channels | all((.name|type) == "string" and (.name|length) > 0
	  and (.unit|type) == "string" and (.unit|length) > 0 and (.values|length) == $f
	  and (.values|all(type == "number"))))' --argjson f "$FRAMES"
jq_ok "series JSON: the units are the SI names (N, N m, rad, 1, ...)" \
	'[.channels[].unit] | unique | all(. as $u | ["s","rad","rad/s","N","N m","1","m","m/s","W","J","deg"] | index($u))'
NCH=$(jq '.channels|length' "$T_DIR/series.json")

# -- series as CSV --------------------------------------------------------
req GET "/api/v1/simulations/$ID/series.csv"
case $CTYPE in text/csv*) c=ok ;; *) c=bad ;; esac
eq "GET …/series.csv answers 200 text/csv" "$STATUS $c" "200 ok"
tr -d '\r' <"$BODY" >"$T_DIR/series.csv"
eq "CSV: the header starts with time_s" "$(head -n 1 "$T_DIR/series.csv" | cut -d, -f1)" "time_s"
eq "CSV: rows = frames + 1 (header)" "$(wc -l <"$T_DIR/series.csv" | tr -d ' ')" "$((FRAMES + 1))"
eq "CSV: columns = JSON channels + time_s" "$(head -n 1 "$T_DIR/series.csv" | awk -F, '{print NF}')" "$((NCH + 1))"
eq "CSV: the header names are the JSON channel names" \
	"$(head -n 1 "$T_DIR/series.csv" | cut -d, -f2-)" "$(jq -r '[.channels[].name]|join(",")' "$T_DIR/series.json")"
bad=$(awk -F, 'NR == 1 { n = NF; next }
	NF != n { print "row " NR ": " NF " fields"; exit }
	{ for (i = 1; i <= NF; i++) if ($i !~ /^[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?$/) { print "row " NR " field " i ": " $i; exit } }' \
	"$T_DIR/series.csv")
eq "CSV: every data row has every field, each a finite number" "$bad" ""
eq "CSV: the time column equals the JSON time_s" \
	"$(awk -F, 'NR > 1 { printf "%.9g\n", $1 }' "$T_DIR/series.csv" | tr '\n' ' ')" \
	"$(jq -r '.time_s[]' "$T_DIR/series.json" | awk '{ printf "%.9g\n", $1 }' | tr '\n' ' ')"

# -- series as OpenSim .sto -----------------------------------------------
req GET "/api/v1/simulations/$ID/series.sto"
eq "GET …/series.sto answers 200" "$STATUS" 200
tr -d '\r' <"$BODY" >"$T_DIR/series.sto"
S=$T_DIR/series.sto
EH=$(grep -n '^endheader$' "$S" | head -n 1 | cut -d: -f1)
if [ -n "$EH" ]; then ok "STO: has an endheader line (line $EH)"; else bail "STO: has an endheader line"; fi
head -n $((EH - 1)) "$S" >"$T_DIR/sto.head"
eq "STO: the first line is the name" "$(head -n 1 "$S")" "htat-run-$ID"
check "STO: header holds version=1" grep -qx 'version=1' "$T_DIR/sto.head"
check "STO: header holds inDegrees=no" grep -qx 'inDegrees=no' "$T_DIR/sto.head"
NROWS=$(sed -n 's/^nRows=//p' "$T_DIR/sto.head")
NCOLS=$(sed -n 's/^nColumns=//p' "$T_DIR/sto.head")
eq "STO: nRows = frames" "$NROWS" "$FRAMES"
# the columns: the run's states as OpenSim names them (docs/user-guide.md "Loading an HTAT run in OpenSim")
STOCOLS=$(sed -n "$((EH + 1))p" "$S" | tr '\t' '\n')
NACT=$(head -n 1 "$T_DIR/series.csv" | tr ',' '\n' | grep -c '_activation$')
eq "STO: one /forceset/<muscle>/activation column per muscle of the series" \
	"$(printf '%s\n' "$STOCOLS" | grep -c '^/forceset/[^/]*/activation$')" "$NACT"
NV=$(printf '%s\n' "$STOCOLS" | grep -c '^/jointset/[^/]*/[^/]*/value$')
NS=$(printf '%s\n' "$STOCOLS" | grep -c '^/jointset/[^/]*/[^/]*/speed$')
eq "STO: every other column is /jointset/<joint>/<coordinate>/value or /speed, a speed per value" \
	"$((NV + NS + NACT + 1)) $NS" "$(printf '%s\n' "$STOCOLS" | wc -l | tr -d ' ') $NV"
eq "STO: nColumns = the columns named" "$NCOLS" "$(printf '%s\n' "$STOCOLS" | wc -l)"
tail -n +$((EH + 1)) "$S" >"$T_DIR/sto.body"
eq "STO: the column line is tab-separated, time first, nColumns names" \
	"$(head -n 1 "$T_DIR/sto.body" | awk -F'\t' '{print $1 " " NF}')" "time $NCOLS"
eq "STO: data rows = nRows" "$(($(wc -l <"$T_DIR/sto.body") - 1))" "$NROWS"
bad=$(awk -F'\t' -v n="$NCOLS" 'NR == 1 { next }
	NF != n { print "row " NR ": " NF " fields"; exit }
	{ for (i = 1; i <= NF; i++) if ($i !~ /^[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?$/) { print "row " NR " field " i ": " $i; exit } }' \
	"$T_DIR/sto.body")
eq "STO: every row has nColumns fields, each a finite number" "$bad" ""
# a master coordinate's value (the joint whose coordinate carries the name itself) is the CSV's angle
M1=$(head -n 1 "$T_DIR/series.csv" | tr ',' '\n' | grep '_rad$' | grep -v '_desired_rad$' | head -n 1 | sed 's/_rad$//')
CK=$(head -n 1 "$T_DIR/series.csv" | tr ',' '\n' | grep -nx "${M1}_rad" | cut -d: -f1)
SK=$(printf '%s\n' "$STOCOLS" | grep -n "^/jointset/[^/]*/$M1/value\$" | head -n 1 | cut -d: -f1)
eq "STO: the time and $M1 columns equal the CSV's" \
	"$(tail -n +2 "$T_DIR/sto.body" | awk -F'\t' -v k="$SK" '{ print $1 "," $k }' | cksum)" \
	"$(tail -n +2 "$T_DIR/series.csv" | awk -F, -v k="$CK" '{ print $1 "," $k }' | cksum)"

# -- it is still one run --------------------------------------------------
req GET "/api/v1/simulations?limit=10"
jq_ok "the list holds exactly this one run" \
	'(.simulations|length) == 1 and .simulations[0].id == $id and .next_cursor == null' --argjson id "$ID"
