#!/bin/sh
# idempotency.sh -- Idempotency-Key on a real htatd: the same POST with the
# same key twice is 201 then 200 with Idempotent-Replayed: true and the same
# run, and only one run exists; also for batches and sweeps, across a
# restart of htatd, for two concurrent requests, and 422 for the key with
# another body.  Prints TAP lines.
. "$(dirname "$0")/lib.sh"

htatd_start || bail "htatd starts on 127.0.0.1:0"
ok "htatd starts on 127.0.0.1:0"

K=key-$$-one
BODY1=$(echo "$PRONE" | jq -c '. + {label: "idem"}')

# -- one run, twice -------------------------------------------------------------
post_json /api/v1/simulations "$BODY1" -H "Idempotency-Key: $K"
eq "first POST with Idempotency-Key answers 201" "$STATUS" 201
ID=$(jb .id)
LOC=$(hdr Location)
cp "$BODY" "$T_DIR/first.json"
eq "the first reply is not marked replayed" "$(hdr Idempotent-Replayed)" ""
eq "the first reply's Location names the run" "$LOC" "/api/v1/simulations/$ID"

post_json /api/v1/simulations "$BODY1" -H "Idempotency-Key: $K"
eq "the same POST with the same key answers 200" "$STATUS" 200
eq "… with Idempotent-Replayed: true" "$(hdr Idempotent-Replayed)" true
eq "… and the same id" "$(jb .id)" "$ID"
eq "… and the same Location" "$(hdr Location)" "$LOC"
case $CTYPE in application/json*) ok "… as application/json" ;; *) not_ok "… as application/json (got '$CTYPE')" ;; esac
check "… whose body is the first reply (same JSON)" \
	sh -c '[ "$(jq -S . "$1")" = "$(jq -S . "$2")" ]' sh "$T_DIR/first.json" "$BODY"

req GET /api/v1/simulations
jq_ok "only one run exists" '(.simulations|length) == 1 and .simulations[0].id == $id' --argjson id "$ID"

wait_state "$ID" done 30 || not_ok "run $ID is done (last '$LAST_STATE')"
post_json /api/v1/simulations "$BODY1" -H "Idempotency-Key: $K"
eq "a third POST after the run is done: 200, replayed, same id" \
	"$STATUS $(hdr Idempotent-Replayed) $(jb .id)" "200 true $ID"
req GET /api/v1/simulations
jq_ok "still only one run, done" '(.simulations|length) == 1 and .simulations[0].state == "done"'

# -- other key, other body, other route -------------------------------------------
post_json /api/v1/simulations "$BODY1" -H "Idempotency-Key: $K-other"
eq "the same body with another key is a new run (201)" "$STATUS" 201
ID2=$(jb .id)
check "… with another id ($ID2)" test "$ID2" != "$ID"
post_json /api/v1/simulations "$(echo "$BODY1" | jq -c '.sex = "male"')" -H "Idempotency-Key: $K"
expect_problem "the key with another body → 422 problem+json, field Idempotency-Key" 422 Idempotency-Key
post_json /api/v1/sweeps "$(jq -nc --argjson p "$PRONE" '{base: $p, vary: {sex: ["male"]}}')" -H "Idempotency-Key: $K"
expect_problem "the key on another route (sweeps) → 422" 422 Idempotency-Key
post_json /api/v1/simulations "$BODY1"
eq "the same body without a key is a new run (201)" "$STATUS" 201
ID3=$(jb .id)
req GET /api/v1/simulations
jq_ok "three runs now, the 422s created none" '[.simulations[].id] | sort == ([$a, $b, $c] | sort)' \
	--argjson a "$ID" --argjson b "$ID2" --argjson c "$ID3"

# -- a rejected request stores nothing under its key --------------------------------
post_json /api/v1/simulations '{"sex":"robot","activity":"prone"}' -H "Idempotency-Key: $K-bad"
expect_problem "an invalid setup with a new key → 400" 400 sex
post_json /api/v1/simulations '{"sex":"robot","activity":"prone"}' -H "Idempotency-Key: $K-bad"
expect_problem "… again → 400 again (not replayed)" 400 sex
post_json /api/v1/simulations "$BODY1" -H "Idempotency-Key: $K-bad"
eq "… then a good body with that key → 201" "$STATUS" 201

# -- batches and sweeps -------------------------------------------------------------------
BATCH=$(jq -nc --argjson p "$PRONE" '{simulations: [$p, ($p + {sex: "male"}), ($p + {label: "x"})]}')
post_json /api/v1/simulations "$BATCH" -H "Idempotency-Key: $K-batch"
eq "a batch with a key answers 201" "$STATUS" 201
cp "$BODY" "$T_DIR/batch1.json"
post_json /api/v1/simulations "$BATCH" -H "Idempotency-Key: $K-batch"
eq "the batch again: 200, replayed" "$STATUS $(hdr Idempotent-Replayed)" "200 true"
check "… the same batch_id and ids" \
	sh -c '[ "$(jq -c "[.batch_id, .ids, .count]" "$1")" = "$(jq -c "[.batch_id, .ids, .count]" "$2")" ]' \
	sh "$T_DIR/batch1.json" "$BODY"
BB=$(jq .batch_id "$T_DIR/batch1.json")
req GET "/api/v1/batches/$BB"
jq_ok "the batch holds 3 runs, not 6" '(.runs|length) == 3'

SW=$(jq -nc --argjson p "$PRONE" '{base: $p, vary: {"hbe.mass_kg": [1, 2]}}')
post_json /api/v1/sweeps "$SW" -H "Idempotency-Key: $K-sweep"
eq "a sweep with a key answers 201" "$STATUS" 201
SB=$(jb .batch_id)
post_json /api/v1/sweeps "$SW" -H "Idempotency-Key: $K-sweep"
eq "the sweep again: 200, replayed, the same batch_id" "$STATUS $(hdr Idempotent-Replayed) $(jb .batch_id)" "200 true $SB"
eq "… its Location is the sweep" "$(hdr Location)" "/api/v1/sweeps/$SB"

# -- two at once -------------------------------------------------------------------------------
BODYC=$(echo "$PRONE" | jq -c '. + {label: "concurrent"}')
pids=
for i in 1 2; do
	acurl -o "$T_DIR/c$i.json" -w '%{http_code}' -X POST -H 'Content-Type: application/json' \
		-H "Idempotency-Key: $K-conc" --data-binary "$BODYC" "$BASE/api/v1/simulations" >"$T_DIR/c$i.status" &
	pids="$pids $!"
done
for p in $pids; do wait "$p"; done # not a bare wait: htatd is a child too
eq "two concurrent POSTs with one key: one 201 and one 200" \
	"$(cat "$T_DIR/c1.status" "$T_DIR/c2.status" | tr -d '\n' | fold -w3 | sort | tr '\n' ' ')" "200 201 "
eq "… with the same id" "$(jq .id "$T_DIR/c1.json")" "$(jq .id "$T_DIR/c2.json")"
req GET /api/v1/simulations
jq_ok "… and one run labelled concurrent" '[.simulations[] | select(.label == "concurrent")] | length == 1'

# -- across a restart -----------------------------------------------------------------------------
req GET "/api/v1/simulations?limit=1000"
NRUNS=$(jb '.simulations|length')
htatd_stop
if htatd_start; then ok "htatd restarts on the same state directory"; else bail "htatd restarts on the same state directory"; fi
post_json /api/v1/simulations "$BODY1" -H "Idempotency-Key: $K"
eq "after a restart the key still replays: 200, replayed, same id" \
	"$STATUS $(hdr Idempotent-Replayed) $(jb .id)" "200 true $ID"
req GET "/api/v1/simulations?limit=1000"
jq_ok "… and no run was added ($NRUNS before and after)" '(.simulations|length) == $n' --argjson n "$NRUNS"
