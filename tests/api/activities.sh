#!/bin/sh
# activities.sh -- users' own activities through a real htatd (docs/user-guide.md "Your
# own activities"): POST /api/v1/activities?name=NAME with an OpenSim .sto
# as text/plain is 201 with id "custom:NAME", its version (the body's
# content hash) and columns; the same body again is 200, another body under
# the name 409; a read token gets 403; GET lists built-in and uploaded
# activities; every kind of bad file is 400 naming the body's line and
# column and stores nothing; a body over 1 MiB is 413.  A run of an upload
# of models/activities/walk.sto under another name gives the built-in walk's
# summary (every metric within 1e-9 relative) with the activity's version in
# its stored setup; a sweep may vary the activity over built-in and uploaded
# ones.  A mission of the upload and the built-in stand equals the same
# mission of the built-in walk (summary and timeline within 1e-9 relative),
# with the version per segment in its stored setup; bad segment activities
# are 400 naming mission.segments[i].activity(_version) and queue nothing; a
# sweep may vary a segment's activity; htat-sim run checks a mission's
# NAME.sto beside the setup like a single run's.  The upload's frames (computed by an `htat-sim frames` child, 503
# with Retry-After until then) are the built-in walk's.  Prints TAP lines.
. "$(dirname "$0")/lib.sh"

MODELS=$(cd "$API_DIR/../../models" && pwd)
mktoken() { head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n' | cut -c1-40; }
sha() { printf '%s' "$1" | sha256sum | cut -d' ' -f1; }
T_READ=$(mktoken)
T_ALICE=$(mktoken)
{
	echo "viewer read $(sha "$T_READ")"
	echo "alice submit $(sha "$T_ALICE")"
} >"$T_DIR/tokens"

htatd_start --models-dir "$MODELS" --tokens-file "$T_DIR/tokens" || bail "htatd starts with a tokens file"
ok "htatd starts with a tokens file"
HTAT_TOKEN=$T_ALICE

# post_sto NAME FILE [CURL ARGS...]: the file as the body of an upload
post_sto() {
	_n=$1
	_f=$2
	shift 2
	req POST "/api/v1/activities?name=$_n" -H 'Content-Type: text/plain' --data-binary "@$_f" "$@"
}

# -- a good upload: the built-in walk under another name ----------------------
sed -e '1s/.*/mywalk/' -e 's/^activity=walk$/activity=mywalk/' "$MODELS/activities/walk.sto" >"$T_DIR/mywalk.sto"
VERSION=$(python3 -c '
import sys
h = 0xcbf29ce484222325
for b in open(sys.argv[1], "rb").read():
    h = ((h ^ b) * 0x100000001b3) & 0xffffffffffffffff
print("%016x" % h)' "$T_DIR/mywalk.sto")
post_sto mywalk "$T_DIR/mywalk.sto"
eq "POST /api/v1/activities?name=mywalk (a .sto as text/plain) answers 201" "$STATUS" 201
eq "Location names the activity" "$(hdr Location)" "/api/v1/activities/mywalk"
jq_ok "the reply: id custom:mywalk, the body's FNV-1a hash as version, duration, 13 columns" \
	'.id == "custom:mywalk" and .name == "mywalk" and .kind == "custom" and .version == $v
	 and ((.duration_s - 1.232203907) | fabs) < 1e-12 and (.columns | length) == 13 and .columns[0] == "time"
	 and .columns[7] == "pitch2" and .rows == 125 and .in_degrees == false and .submitted_by == "alice"' \
	--arg v "$VERSION"
post_sto mywalk "$T_DIR/mywalk.sto"
eq "the same body again is a replay: 200" "$STATUS" 200
{ cat "$T_DIR/mywalk.sto"; echo; } >"$T_DIR/mywalk2.sto"
post_sto mywalk "$T_DIR/mywalk2.sto"
expect_problem "another body under a stored name: 409 naming name" 409 name

HTAT_TOKEN=$T_READ
post_sto other "$T_DIR/mywalk.sto"
expect_problem "a read token may not upload: 403" 403
req GET /api/v1/activities
eq "… but may list: 200" "$STATUS" 200
jq_ok "the list: the four built-in activities, then the upload" \
	'[.items[].id] == ["walk", "run", "prone", "stand", "custom:mywalk"] and .items[0].kind == "builtin"
	 and .items[4].version == $v' --arg v "$VERSION"
req GET /api/v1/activities/mywalk
jq_ok "GET /api/v1/activities/mywalk: the upload" '.id == "custom:mywalk" and .version == $v' --arg v "$VERSION"
req GET /api/v1/activities/custom:mywalk
jq_ok "… and by its id, /api/v1/activities/custom:mywalk" '.id == "custom:mywalk" and .version == $v' --arg v "$VERSION"
req GET /api/v1/activities/walk
jq_ok "GET /api/v1/activities/walk: a built-in one" '.id == "walk" and .kind == "builtin"'
req GET /api/v1/activities/nosuch
expect_problem "GET /api/v1/activities/nosuch: 404" 404 name
HTAT_TOKEN=$T_ALICE

# -- bad files: 400 naming the line and the column, nothing stored -----------
# bad NAME DESC WANT: $T_DIR/NAME.sto refused with WANT in the detail
bad() {
	post_sto "$1" "$T_DIR/$1.sto"
	expect_problem "$2: 400 naming body" 400 body
	if jb .detail | grep -qF "$3"; then ok "… the detail names it: $3"; else not_ok "… the detail names it: $3"; diag "detail: $(jb .detail)"; fi
}
W=$MODELS/activities/walk.sto
# LL: walk.sto's labels line; row k of it is line LL + k
LL=$(grep -n '^time' "$W" | cut -d: -f1)
sed "${LL}s/torso_ty/torso_tilt/" "$W" >"$T_DIR/nocol.sto"
bad nocol "a missing column" "line $LL, column \"torso_ty\": missing"
awk -v r=$((LL + 12)) 'NR == r { $1 = "0.05" } { print }' OFS='\t' "$W" >"$T_DIR/notime.sto"
bad notime "time not increasing" "line $((LL + 12)), column \"time\": time 0.05 is not after 0.1"
awk -v r=$((LL + 5)) 'NR == r { $8 = "nan" } { print }' OFS='\t' "$W" >"$T_DIR/nan.sto"
bad nan "a NaN" "line $((LL + 5)), column \"pitch2\": NaN or Inf is not allowed"
awk -v r=$((LL + 7)) 'NR == r { $8 = "1.3" } { print }' OFS='\t' "$W" >"$T_DIR/rom.sto"
bad rom "an angle beyond the range of motion" "line $((LL + 7)), column \"pitch2\": 1.3 rad is outside the model's range of motion"
awk -v r=$((LL + 3)) 'NR == r { $9 = "14.5" } { print }' OFS='\t' "$W" >"$T_DIR/units.sto"
bad units "degrees in a radians file" "line $((LL + 3)), column \"roll2\": 14.5 rad is more than 2 pi: the values look like degrees; write inDegrees=yes"
awk -v r=$((LL + 2)) 'NR > r { $1 = $1 + 60 } { print }' OFS='\t' "$W" >"$T_DIR/long.sto"
bad long "longer than 60 s" "line $((LL + 3)), column \"time\": time 60.02 is more than 60 s after the first"
printf 'x\nversion=1\ntime\tpitch2\n' >"$T_DIR/nohdr.sto"
bad nohdr "no endheader" "no 'endheader' line"
req POST "/api/v1/activities?name=bad" -H 'Content-Type: application/json' --data-binary "@$W"
expect_problem "a body that is not text/plain: 415" 415 body
post_sto 'Bad!' "$T_DIR/mywalk.sto"
expect_problem "a name outside [a-z0-9_-]: 400 naming name" 400 name
post_sto walk "$T_DIR/mywalk.sto"
expect_problem "a built-in activity's name: 400 naming name" 400 name
head -c 1100000 /dev/zero | tr '\0' '1' >"$T_DIR/big.sto"
post_sto big "$T_DIR/big.sto"
expect_problem "a body over 1 MiB: 413" 413
req GET /api/v1/activities
jq_ok "nothing of the refused files was stored" '[.items[].id] == ["walk", "run", "prone", "stand", "custom:mywalk"]'

# -- runs of it --------------------------------------------------------------
post_json /api/v1/simulations '{"sex":"female","activity":"custom:nosuch"}'
expect_problem "a setup naming an activity never uploaded: 400 naming activity" 400 activity
post_json /api/v1/simulations '{"sex":"female","activity":"custom:mywalk","activity_version":"0123456789abcdef"}'
expect_problem "a setup naming another version: 400 naming activity_version" 400 activity_version
post_json /api/v1/simulations '{"sex":"female","activity":"walk","label":"builtin"}'
ID_W=$(jb .id)
post_json /api/v1/simulations '{"sex":"female","activity":"custom:mywalk","label":"custom"}'
eq "a setup naming custom:mywalk is accepted: 201" "$STATUS" 201
ID_C=$(jb .id)
jq_ok "its stored setup keeps the activity's version" \
	'.setup.activity == "custom:mywalk" and .setup.activity_version == $v' --arg v "$VERSION"
if wait_state "$ID_W" done 120 && wait_state "$ID_C" done 120; then
	ok "both runs are done"
else
	not_ok "both runs are done (last state '$LAST_STATE')"
	req GET "/api/v1/simulations/$ID_C"
	diag "$(jq -c .error "$BODY" | head -c 1500)"
fi
req GET "/api/v1/simulations/$ID_W"
cp "$BODY" "$T_DIR/w.json"
req GET "/api/v1/simulations/$ID_C"
cp "$BODY" "$T_DIR/c.json"
if jq -n -e --slurpfile w "$T_DIR/w.json" --slurpfile c "$T_DIR/c.json" '
	$w[0].summary as $a | $c[0].summary as $b
	| [$a | to_entries[] | select(.value | type == "number") | .key] as $k
	| ($k | length) > 10 and all($k[]; . as $n | ($b[$n] | type) == "number"
	    and (($a[$n] - $b[$n]) | fabs) <= 1e-9 * ([($a[$n] | fabs), 1e-300] | max))' >/dev/null; then
	ok "the upload's run equals the built-in walk's summary: every metric within 1e-9 relative"
else
	not_ok "the upload's run equals the built-in walk's summary within 1e-9 relative"
	diag "walk: $(jq -c '.summary | with_entries(select(.value | type == "number"))' "$T_DIR/w.json" | head -c 300)" \
		"custom: $(jq -c '.summary | with_entries(select(.value | type == "number"))' "$T_DIR/c.json" | head -c 300)"
fi
jq_ok "the done run keeps custom:mywalk at its version; its model version hashes the file (not the walk's)" \
	'.setup.activity == "custom:mywalk" and .setup.activity_version == $v
	 and (.summary.model_version | length) == 16 and .summary.model_version != $w[0].summary.model_version' \
	--arg v "$VERSION" --slurpfile w "$T_DIR/w.json"

post_json /api/v1/sweeps '{"base":{"sex":"male"},"vary":{"activity":["stand","custom:mywalk"]}}'
case $STATUS in
201 | 202) ok "a sweep may vary the activity over built-in and uploaded ones ($STATUS)" ;;
*) not_ok "a sweep may vary the activity over built-in and uploaded ones (got $STATUS: $(head -c 300 "$BODY"))" ;;
esac

# -- missions of it ---------------------------------------------------------------
# mseg A1 A2: a mission of 20 s of A1 then 10 s of A2 without the helmet
mseg() {
	printf '{"sex":"female","hbe":{"preset":"ach-pvs14"},"mission":{"segments":[%s,%s]}}' \
		"{\"activity\":\"$1\",\"duration_s\":20}" "{\"activity\":\"$2\",\"duration_s\":10,\"hbe\":{\"mass_kg\":0}}"
}
req GET "/api/v1/simulations?limit=1000"
N0=$(jq '.simulations | length' "$BODY")
post_json /api/v1/simulations "$(mseg custom:nosuch stand)"
expect_problem "a mission naming an activity never uploaded: 400 naming mission.segments[0].activity" 400 \
	"mission.segments[0].activity"
post_json /api/v1/simulations "$(mseg walk custom:nosuch)"
expect_problem "… in its second segment: 400 naming mission.segments[1].activity" 400 "mission.segments[1].activity"
post_json /api/v1/simulations "$(mseg walk 'custom:Bad!')"
expect_problem "… a custom name that cannot be one: 400 naming mission.segments[1].activity" 400 \
	"mission.segments[1].activity"
post_json /api/v1/simulations '{"sex":"female","mission":{"segments":[{"activity":"walk","duration_s":5},
	{"activity":"custom:mywalk","activity_version":"0123456789abcdef","duration_s":5}]}}'
expect_problem "… a segment naming another version: 400 naming mission.segments[1].activity_version" 400 \
	"mission.segments[1].activity_version"
post_json /api/v1/simulations '{"sex":"female","mission":{"segments":[{"activity":"walk","activity_version":"0123456789abcdef","duration_s":5}]}}'
expect_problem "… a version for a built-in activity: 400 naming mission.segments[0].activity_version" 400 \
	"mission.segments[0].activity_version"
req GET "/api/v1/simulations?limit=1000"
eq "none of the bad missions was queued" "$(jq '.simulations | length' "$BODY")" "$N0"

post_json /api/v1/simulations "$(mseg walk stand)"
ID_MW=$(jb .id)
post_json /api/v1/simulations "$(mseg custom:mywalk stand)"
eq "a mission of custom:mywalk then the built-in stand is accepted: 201" "$STATUS" 201
ID_MC=$(jb .id)
jq_ok "its stored setup keeps the custom segment's version (and none for the built-in one)" \
	'.setup.mission.segments[0].activity == "custom:mywalk" and .setup.mission.segments[0].activity_version == $v
	 and (.setup.mission.segments[1] | has("activity_version") | not) and (.setup | has("activity_version") | not)' \
	--arg v "$VERSION"
if wait_state "$ID_MW" done 300 && wait_state "$ID_MC" done 300; then
	ok "both missions are done"
else
	not_ok "both missions are done (last state '$LAST_STATE')"
	req GET "/api/v1/simulations/$ID_MC"
	diag "$(jq -c .error "$BODY" | head -c 1500)"
fi
req GET "/api/v1/simulations/$ID_MW"
cp "$BODY" "$T_DIR/mw.json"
req GET "/api/v1/simulations/$ID_MC"
cp "$BODY" "$T_DIR/mc.json"
if jq -n -e --slurpfile w "$T_DIR/mw.json" --slurpfile c "$T_DIR/mc.json" '
	$w[0].summary as $a | $c[0].summary as $b
	| [$a | to_entries[] | select(.value | type == "number") | .key] as $k
	| ($k | length) > 10 and ($k | index("mission_t1c7_impulse_Ns")) != null
	  and all($k[]; . as $n | ($b[$n] | type) == "number"
	    and (($a[$n] - $b[$n]) | fabs) <= 1e-9 * ([($a[$n] | fabs), 1e-300] | max))' >/dev/null; then
	ok "the mission of the upload equals the built-in walk's mission: every summary metric within 1e-9 relative"
else
	not_ok "the mission of the upload equals the built-in walk's mission within 1e-9 relative"
	diag "walk: $(jq -c '.summary | with_entries(select(.value | type == "number"))' "$T_DIR/mw.json" | head -c 300)" \
		"custom: $(jq -c '.summary | with_entries(select(.value | type == "number"))' "$T_DIR/mc.json" | head -c 300)"
fi
req GET "/api/v1/simulations/$ID_MW/timeline"
cp "$BODY" "$T_DIR/tw.json"
req GET "/api/v1/simulations/$ID_MC/timeline"
cp "$BODY" "$T_DIR/tc.json"
if jq -n -e --slurpfile w "$T_DIR/tw.json" --slurpfile c "$T_DIR/tc.json" '
	$w[0] as $a | $c[0] as $b
	| $a.rows >= 2 and $a.rows == $b.rows and ([$a.columns[].name] == [$b.columns[].name])
	  and all(range(0; $a.columns | length) as $i | $a.columns[$i] as $x | $b.columns[$i] as $y
	      | range(0; $a.rows) as $r | [$x.values[$r], $y.values[$r]];
	    if (.[0] | type) == "number" then
	      (.[1] | type) == "number" and ((.[0] - .[1]) | fabs) <= 1e-9 * ([(.[0] | fabs), 1e-300] | max)
	    else true end)
	  and ([$b.columns[] | select(.name == "activity") | .values[]] | unique) == ["custom:mywalk", "stand"]' \
	>/dev/null; then
	ok "… and its timeline equals the walk mission's (every number within 1e-9 relative), naming custom:mywalk"
else
	not_ok "… and its timeline equals the walk mission's within 1e-9 relative"
	diag "walk: $(head -c 400 "$T_DIR/tw.json")" "custom: $(head -c 400 "$T_DIR/tc.json")"
fi

S=$(jq -nc --argjson b "$(mseg walk stand)" '{base: ($b | .mission.segments[0].duration_s = 3 | .mission.segments[1].duration_s = 2),
	vary: {"mission.segments[0].activity": ["walk", "custom:mywalk"], "mission.segments[1].activity": ["custom:mywalk", "prone"]}}')
post_json /api/v1/sweeps "$S"
eq "a sweep may vary a segment's activity over built-in and uploaded ones (201)" "$STATUS" 201
req GET "/api/v1/simulations?batch=$(jb .batch_id)"
jq_ok "… its four missions carry the upload's version in exactly the segments naming it" \
	'(.simulations | length) == 4 and all(.simulations[].setup.mission.segments[];
	   if .activity == "custom:mywalk" then .activity_version == $v else has("activity_version") | not end)' \
	--arg v "$VERSION"
post_json /api/v1/sweeps "$(jq -nc --argjson b "$(mseg walk stand)" '{base: $b, vary: {"mission.segments[1].activity": ["stand", "custom:nosuch"]}}')"
expect_problem "a sweep varying a segment to an activity never uploaded: 400 naming it" 400 \
	"mission.segments[1].activity"

# -- frames --------------------------------------------------------------------
req GET "/api/v1/activities/mywalk/frames?sex=female"
_s=$(now_s)
while [ "$STATUS" = 503 ] && ! past "$_s" 60; do
	[ -n "$(hdr Retry-After)" ] || break
	sleep 0.3
	req GET "/api/v1/activities/mywalk/frames?sex=female"
done
eq "the upload's frames are served (503 with Retry-After while computed, then 200)" "$STATUS" 200
cp "$BODY" "$T_DIR/fc.json"
req GET "/api/v1/activities/walk/frames?sex=female"
cp "$BODY" "$T_DIR/fw.json"
if jq -n -e --slurpfile a "$T_DIR/fw.json" --slurpfile b "$T_DIR/fc.json" '
	$a[0] as $w | $b[0] as $c
	| $c.activity == "mywalk" and $c.points == $w.points and ($c.frames | length) == ($w.frames | length)
	  and ($c.frames | length) > 30
	  and ([range(0; $w.frames | length) as $i | range(0; $w.points | length) as $j | range(0; 2) as $k
	        | (($w.frames[$i].xy[$j][$k] - $c.frames[$i].xy[$j][$k]) | fabs)] | max) <= 1e-9' >/dev/null; then
	ok "… and equal the built-in walk's frames within 1e-9 m"
else
	not_ok "… and equal the built-in walk's frames within 1e-9 m"
	diag "$(head -c 300 "$T_DIR/fc.json")"
fi
req GET "/api/v1/activities/mywalk/frames?sex=male&hbe_com_m=0.02,0.05,0"
_s=$(now_s)
while [ "$STATUS" = 503 ] && ! past "$_s" 60; do
	sleep 0.3
	req GET "/api/v1/activities/mywalk/frames?sex=male&hbe_com_m=0.02,0.05,0"
done
jq_ok "the male frames with an HBE point" '.sex == "male" and (.points | index("hbe")) != null'
req GET "/api/v1/activities/custom:mywalk/frames?sex=female"
jq_ok "the frames by the activity's id (custom:mywalk) too" '(.frames | length) > 30'
req GET "/api/v1/activities/nosuch/frames?sex=male"
expect_problem "frames of an activity that does not exist: 404" 404 name
check "the frames were computed once per sex (log)" test "$(grep -c 'frames stored' "$T_DIR/htatd.log")" -eq 2

# -- htat-sim run with a custom activity (as htatd's worker runs it) -----------
SIM=$HTAT_BUILD/htat-sim
mkdir -p "$T_DIR/cli"
cp "$T_DIR/mywalk2.sto" "$T_DIR/cli/mywalk.sto" # another body than the stored version
printf '{"sex":"female","activity":"custom:mywalk","activity_version":"%s"}\n' "$VERSION" >"$T_DIR/cli/setup.json"
HTAT_MODELS=$MODELS "$SIM" run --setup "$T_DIR/cli/setup.json" --out "$T_DIR/cli/out" 2>"$T_DIR/cli/err" >/dev/null
eq "htat-sim run: a NAME.sto beside the setup of another version than activity_version exits 2" "$?" 2
check "… naming activity_version and both versions" grep -q "\"field\":\"activity_version\".*is version [0-9a-f]\{16\}, the setup names $VERSION" "$T_DIR/cli/err"
rm "$T_DIR/cli/mywalk.sto"
HTAT_MODELS=$MODELS "$SIM" run --setup "$T_DIR/cli/setup.json" --out "$T_DIR/cli/out" 2>"$T_DIR/cli/err" >/dev/null
eq "htat-sim run: no NAME.sto beside the setup exits 2" "$?" 2
check "… naming activity_version and the file" grep -q "activity_version.*mywalk.sto is unreadable" "$T_DIR/cli/err"

cp "$T_DIR/mywalk2.sto" "$T_DIR/cli/mywalk.sto"
printf '{"sex":"female","mission":{"segments":[{"activity":"stand","duration_s":2},{"activity":"custom:mywalk","activity_version":"%s","duration_s":2}]}}\n' \
	"$VERSION" >"$T_DIR/cli/mission.json"
HTAT_MODELS=$MODELS "$SIM" run --setup "$T_DIR/cli/mission.json" --out "$T_DIR/cli/mout" 2>"$T_DIR/cli/err" >/dev/null
eq "htat-sim run: a mission whose segment's NAME.sto is of another version exits 2" "$?" 2
check "… naming mission.segments[1].activity_version and both versions" \
	grep -q "\"field\":\"mission.segments\[1\].activity_version\".*is version [0-9a-f]\{16\}, the setup names $VERSION" \
	"$T_DIR/cli/err"
check "… and writes nothing" test ! -e "$T_DIR/cli/mout"
cp "$T_DIR/mywalk.sto" "$T_DIR/cli/mywalk.sto"
HTAT_MODELS=$MODELS "$SIM" run --setup "$T_DIR/cli/mission.json" --out "$T_DIR/cli/mout" 2>"$T_DIR/cli/err" >/dev/null
eq "htat-sim run: the mission with the right file beside the setup runs (exit 0)" "$?" 0
check "… its timeline names the segment's activity custom:mywalk" grep -q ',custom:mywalk,' "$T_DIR/cli/mout/timeline.csv"
rm "$T_DIR/cli/mywalk.sto"
HTAT_MODELS=$MODELS "$SIM" run --setup "$T_DIR/cli/mission.json" --out "$T_DIR/cli/mout2" 2>"$T_DIR/cli/err" >/dev/null
eq "htat-sim run: a mission without its segment's NAME.sto exits 2" "$?" 2
check "… naming mission.segments[1].activity" grep -q '"field":"mission.segments\[1\].activity"' "$T_DIR/cli/err"

# -- frames left "running" by an htatd that stopped are computed again ---------
htatd_stop
sqlite3 "$T_DIR/state/htatd.db" "UPDATE activity_frames SET state = 'running', frames = NULL WHERE sex = 'female'"
htatd_start --models-dir "$MODELS" --tokens-file "$T_DIR/tokens" || bail "htatd starts again on the same state"
req GET "/api/v1/activities/mywalk/frames?sex=female"
eq "after a restart, frames left running: 503 while computed again" "$STATUS $(hdr Retry-After)" "503 1"
_s=$(now_s)
while [ "$STATUS" = 503 ] && ! past "$_s" 60; do
	sleep 0.3
	req GET "/api/v1/activities/mywalk/frames?sex=female"
done
jq_ok "… then served, the same frames as before" '.frames == $c[0].frames' --slurpfile c "$T_DIR/fc.json"
req GET /api/v1/activities
jq_ok "the upload is still listed after the restart" '[.items[].id] | index("custom:mywalk") != null'
