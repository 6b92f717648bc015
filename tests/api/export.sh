#!/bin/sh
# export.sh -- GET /api/v1/export.csv and export.xlsx of a batch on a real
# htatd: the CSV has a header and one row per run whose values equal the
# API's; the XLSX, read back by openpyxl (tests/api/xlsx_read.py), has a
# Summary sheet like the CSV and a "run <id>" sheet of series per run.
# Prints TAP lines.
. "$(dirname "$0")/lib.sh"

HAVE_PY=0
if [ -x "$HTAT_PYTHON" ]; then HAVE_PY=1; fi
# csv_json FILE: the rows of a CSV file as a JSON array of arrays (RFC 4180
# by Python's csv module, so quoting is read by a real reader)
csv_json() {
	"$HTAT_PYTHON" -c 'import csv, json, sys
print(json.dumps(list(csv.reader(open(sys.argv[1], newline="", encoding="utf-8")))))' "$1"
}

htatd_start || bail "htatd starts on 127.0.0.1:0"
ok "htatd starts on 127.0.0.1:0"

SIMS=$(jq -nc --argjson p "$PRONE" '{simulations: [
	($p + {label: "light"}),
	($p + {label: "ACH, \"heavy\"", hbe: {mass_kg: 2.5, com_m: [0.03, 0.04, 0]}}),
	($p + {label: "preset", sex: "male", hbe: {preset: "ach"}})]}')
post_json /api/v1/simulations "$SIMS"
eq "a batch of 3 answers 201" "$STATUS" 201
B=$(jb .batch_id)
IDS=$(jb '.ids|join(",")')
case $B in '' | *[!0-9]*) bail "the batch reply has a batch_id (got '$B')" ;; esac
if wait_batch "$B" 3 30; then ok "the 3 runs of batch $B are done"; else bail "the 3 runs of batch $B are done ($LAST_COUNTS)"; fi
req GET "/api/v1/simulations?batch=$B&order=asc"
cp "$BODY" "$T_DIR/runs.json"

# -- CSV ----------------------------------------------------------------------
req GET "/api/v1/export.csv?batch=$B"
case $CTYPE in text/csv*) c=ok ;; *) c="$CTYPE" ;; esac
eq "export.csv?batch=$B answers 200 text/csv" "$STATUS $c" "200 ok"
case $(hdr Content-Disposition) in
attachment*filename=*.csv*) ok "export.csv is an attachment named *.csv" ;;
*) not_ok "export.csv is an attachment named *.csv (got '$(hdr Content-Disposition)')" ;;
esac
cp "$BODY" "$T_DIR/export.csv"
if [ "$HAVE_PY" -eq 0 ]; then
	skip "export.csv parsed by Python's csv module" "$HTAT_PYTHON missing"
elif csv_json "$T_DIR/export.csv" >"$T_DIR/csv.json" 2>"$T_DIR/csv.err"; then
	ok "export.csv parses as RFC 4180 CSV"
	cp "$T_DIR/csv.json" "$BODY"
	jq_ok "export.csv: a header and one row per run (4 rows), every row as wide as the header" \
		'length == 4 and (.[0]|length) as $n | all(length == $n)'
	jq_ok "export.csv: the header has id, label, sex, activity, hbe_mass_kg, t1c7_impulse_Ns, frames" \
		'.[0] as $h | ["id","label","sex","activity","hbe_mass_kg","t1c7_impulse_Ns","frames"] | all(. as $k | $h | index($k))'
	jq_ok "export.csv: setup columns come before the metrics" \
		'.[0] | index("hbe_mass_kg") < index("t1c7_impulse_Ns")'
	# every row against the API's run, by column name
	mism=$(jq -r --slurpfile runs "$T_DIR/runs.json" '
		.[0] as $h | [.[1:][] | [$h, .] | transpose | map({key: .[0], value: .[1]}) | from_entries] as $rows
		| ($runs[0].simulations | map({key: (.id|tostring), value: .}) | from_entries) as $by
		| if ($rows|map(.id)|sort) != ($by|keys|sort) then "ids \($rows|map(.id)) != \($by|keys)" else
		  $rows[] | . as $r | $by[$r.id] as $run
		  | select(($r.t1c7_impulse_Ns|tonumber) != $run.summary.t1c7_impulse_Ns
			or ($r.hbe_mass_kg | if . == "" then null else tonumber end) != $run.setup.hbe.mass_kg
			or ($r.hbe_preset | if . == "" then null else . end) != $run.setup.hbe.preset
			or ($r.frames|tonumber) != $run.summary.frames
			or $r.label != $run.label or $r.sex != $run.setup.sex or $r.activity != $run.setup.activity
			or $r.state != $run.state)
		  | "run \($r.id): csv row \($r|tojson)" end' "$T_DIR/csv.json" 2>&1)
	eq "export.csv: each row equals the API's run (label, sex, mass, impulse, frames, state)" "$mism" ""
	jq_ok "export.csv: the label with a comma and quotes reads back whole" '[.[1:][] | .[1:]] | flatten | index("ACH, \"heavy\"")'
	jq_ok "export.csv: the preset run names its preset (hbe_preset ach) and male" \
		'.[0] as $h | .[1:] | map([$h, .] | transpose | map({key: .[0], value: .[1]}) | from_entries)
		 | map(select(.label == "preset")) | length == 1 and .[0].hbe_preset == "ach" and .[0].sex == "male"'
else
	not_ok "export.csv parses as RFC 4180 CSV ($(cat "$T_DIR/csv.err" 2>/dev/null))"
fi
req GET "/api/v1/export.csv?ids=$(echo "$IDS" | cut -d, -f1,3)"
eq "export.csv?ids=first,third answers 200 with a header and 2 rows" "$STATUS $(tr -d '\r' <"$BODY" | grep -c .)" "200 3"

# -- XLSX -----------------------------------------------------------------------
req GET "/api/v1/export.xlsx?batch=$B"
eq "export.xlsx?batch=$B answers 200 with the XLSX content type" "$STATUS $CTYPE" \
	"200 application/vnd.openxmlformats-officedocument.spreadsheetml.sheet"
cp "$BODY" "$T_DIR/export.xlsx"
eq "export.xlsx is a zip file (PK)" "$(head -c 2 "$T_DIR/export.xlsx")" "PK"
XR=$(dirname "$0")/xlsx_read.py
if [ "$HAVE_PY" -eq 1 ] && "$HTAT_PYTHON" -c 'import openpyxl' 2>/dev/null; then
	if "$HTAT_PYTHON" "$XR" "$T_DIR/export.xlsx" 200 >"$T_DIR/xlsx.json" 2>"$T_DIR/xlsx.err"; then
		ok "openpyxl reads export.xlsx"
	else
		not_ok "openpyxl reads export.xlsx ($(cat "$T_DIR/xlsx.err"))"
	fi
	cp "$T_DIR/xlsx.json" "$BODY"
	jq_ok "xlsx: the sheets are Summary and \"run <id>\" per run, in order" \
		'.sheets == (["Summary"] + ($ids | split(",") | map("run " + .)))' --arg ids "$IDS"
	jq_ok "xlsx: Summary has runs + 1 rows (4)" '.sheet.Summary.rows == 4'
	jq_ok "xlsx: Summary's header row equals the CSV header, bold" \
		'(.sheet.Summary.cells[0] | map(.[1])) == $csv[0][0] and .sheet.Summary.bold_header' \
		--slurpfile csv "$T_DIR/csv.json"
	mism=$(jq -r --slurpfile runs "$T_DIR/runs.json" '
		.sheet.Summary.cells as $c | ($c[0] | map(.[1])) as $h
		| [$c[1:][] | [$h, map(.[1])] | transpose | map({key: .[0], value: .[1]}) | from_entries] as $rows
		| ($runs[0].simulations | map({key: (.id|tostring), value: .}) | from_entries) as $by
		| if ($rows|map(.id|tostring)|sort) != ($by|keys|sort) then "ids \($rows|map(.id))" else
		  $rows[] | . as $r | $by[$r.id|tostring] as $run
		  | select($r.t1c7_impulse_Ns != $run.summary.t1c7_impulse_Ns or $r.hbe_mass_kg != $run.setup.hbe.mass_kg
			or $r.frames != $run.summary.frames or ($r.label // "") != $run.label)
		  | "run \($r.id): xlsx row \($r|tojson)" end' "$T_DIR/xlsx.json" 2>&1)
	eq "xlsx: each Summary row equals the API's run (numbers as numbers, exactly)" "$mism" ""
	jq_ok "xlsx: id, frames and t1c7_impulse_Ns cells are numbers (type n)" \
		'.sheet.Summary.cells as $c | ($c[0]|map(.[1])) as $h
		 | [$c[1:][] | .[$h|index("id")][0], .[$h|index("frames")][0], .[$h|index("t1c7_impulse_Ns")][0]] | all(. == "n")'
	for id in $(echo "$IDS" | tr ',' ' '); do
		frames=$(jq --argjson id "$id" '.simulations[] | select(.id == $id) | .summary.frames' "$T_DIR/runs.json")
		req GET "/api/v1/simulations/$id/series"
		nch=$(jb '.channels|length')
		names=$(jb '["time_s (s)"] + [.channels[] | "\(.name) (\(.unit))"] | tojson')
		cp "$T_DIR/xlsx.json" "$BODY"
		jq_ok "xlsx: sheet \"run $id\" has frames + 1 rows ($((frames + 1))), channels + 1 columns ($((nch + 1))), headers \"name (unit)\"" \
			'.sheet["run " + $id] as $s | $s.rows == ($f + 1) and $s.cols == ($n + 1)
			 and ($s.cells[0] | map(.[1])) == $names and ($s.cells[1:] | all(all(.[0] == "n")))' \
			--arg id "$id" --argjson f "$frames" --argjson n "$nch" --argjson names "$names"
	done
else
	skip "export.xlsx read back by openpyxl" "openpyxl missing"
fi

req GET "/api/v1/export.xlsx?ids=$(echo "$IDS" | cut -d, -f2)"
cp "$BODY" "$T_DIR/one.xlsx"
if [ "$HAVE_PY" -eq 1 ] && "$HTAT_PYTHON" -c 'import openpyxl' 2>/dev/null; then
	"$HTAT_PYTHON" "$XR" "$T_DIR/one.xlsx" 5 >"$BODY" 2>/dev/null
	jq_ok "export.xlsx?ids=<one>: Summary with 2 rows and that run's sheet" \
		'.sheets == ["Summary", "run " + $id] and .sheet.Summary.rows == 2' --arg id "$(echo "$IDS" | cut -d, -f2)"
else
	skip "export.xlsx?ids=<one> read back by openpyxl" "openpyxl missing"
fi

# -- a label that looks like a formula stays text -------------------------------------
post_json /api/v1/simulations "$(echo "$PRONE" | jq -c '. + {label: "=HYPERLINK(\"http://example.invalid\")"}')"
F=$(jb .id)
wait_state "$F" done 30 || not_ok "run $F is done (last '$LAST_STATE')"
req GET "/api/v1/export.csv?ids=$F"
cp "$BODY" "$T_DIR/f.csv"
if [ "$HAVE_PY" -eq 1 ]; then
	csv_json "$T_DIR/f.csv" >"$BODY"
	jq_ok "export.csv: a label starting with = is not exported as a formula (guarded)" \
		'.[0] as $h | .[1][$h|index("label")] | startswith("=") | not'
else
	skip "export.csv formula guard" "python3 missing"
fi
req GET "/api/v1/export.xlsx?ids=$F"
cp "$BODY" "$T_DIR/f.xlsx"
if [ "$HAVE_PY" -eq 1 ] && "$HTAT_PYTHON" -c 'import openpyxl' 2>/dev/null; then
	"$HTAT_PYTHON" "$XR" "$T_DIR/f.xlsx" 3 >"$BODY" 2>/dev/null
	jq_ok "xlsx: that label is a string cell holding the label exactly, not a formula" \
		'.sheet.Summary.cells as $c | ($c[0]|map(.[1])|index("label")) as $i
		 | $c[1][$i] == ["s", "=HYPERLINK(\"http://example.invalid\")"]'
else
	skip "xlsx formula guard read back by openpyxl" "openpyxl missing"
fi

req GET "/api/v1/export.csv?batch=999999"
expect_problem "export.csv of an unknown batch answers 404 problem+json" 404
