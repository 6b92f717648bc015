#!/bin/sh
# isolation.sh -- a server a team can share (issue 24), replayed against a
# real htatd: nothing a user sends or a worker leaves makes the event loop
# stall (an upload of 80,000 column labels, a FIFO, a symbolic link or a
# huge file left as a worker's output; /healthz keeps answering within
# 100 ms meanwhile), a summary.json without the key metrics is no done run,
# and one token cannot take what is another's (quotas on retry,
# idempotency keys per token, the priority ceiling); then the smaller
# points: tokens lines too long, two Content-Length headers or one with
# chunked encoding (400, the connection closed), a query parameter given
# twice, an inertia that is not physical refused at submission, the
# database and its backups 0600; failed authentications logged with the
# address and slowed per address; event streams: a share per token, freed
# when the client goes or its token is revoked; a tokens file rewritten in
# place loaded only whole; idle connections without a token from many
# addresses do not lock real clients out; what a killed backup leaves is
# refused as a backup and swept at the next one; a backup's SHA-256 checked
# at restore; a run that cannot start on a full disk waits queued; a
# workbook of 100 runs written while /healthz answers.  Prints TAP lines.
. "$(dirname "$0")/lib.sh"

if [ ! -x "$HTATD" ]; then bail "$HTATD is built"; fi

# /healthz must answer within 100 ms while each case runs; a sanitizer
# build is several times slower at everything, so there 400 ms
case ${HTAT_SANITIZE:-} in
'' | 0) LIMIT_MS=100 ;;
*) LIMIT_MS=400 ;;
esac

# healthz_max FILE: poll /healthz until FILE is not empty (what a
# request in the background writes when it ends; at least 5 times); prints
# the slowest answer in ms, or "fail" when one was not 200.
healthz_max() {
	_max=0
	_n=0
	while [ ! -s "$1" ] || [ "$_n" -lt 5 ]; do
		_o=$(curl -s -o /dev/null --max-time 5 -w '%{http_code} %{time_total}' "$BASE/healthz")
		_n=$((_n + 1))
		case $_o in
		200\ *) ;;
		*)
			echo fail
			return
			;;
		esac
		_max=$(awk -v a="$_max" -v t="${_o#* }" 'BEGIN { t *= 1000; print (t > a ? t : a) }')
		sleep 0.02
	done
	printf '%.0f\n' "$_max"
}

# fake_sim NAME BODY: a worker for --sim that runs BODY (sh) in its run directory
fake_sim() {
	printf '#!/bin/sh\n%s\n' "$2" >"$T_DIR/$1"
	chmod +x "$T_DIR/$1"
	echo "$T_DIR/$1"
}

# -- 1. an upload with many column labels: the duplicate check is n log n ----------------------
"$HTAT_PYTHON" - "$T_DIR" <<'PY'
import string, sys
al = string.ascii_letters
def nm(i):
    s = ''
    while True:
        s = al[i % 52] + s
        i //= 52
        if i == 0:
            return s
for name, n, dup in (("labels.sto", 80000, False), ("labels-dup.sto", 60000, True)):
    labels = ['time'] + [nm(i) for i in range(1, n)]
    if dup:
        labels[-1] = labels[-2]
    s = 'w\nendheader\n' + '\t'.join(labels) + '\n'
    for r in range(3):
        s += '\t'.join(['%d' % r] + ['0'] * (n - 1)) + '\n'
    open(sys.argv[1] + '/' + name, 'w').write(s)
PY
if htatd_start; then ok "htatd starts"; else bail "htatd starts"; fi
for f in labels labels-dup; do
	curl -s -o "$T_DIR/$f.out" -w '%{http_code}' --max-time 60 -H 'Content-Type: text/plain' \
		--data-binary "@$T_DIR/$f.sto" "$BASE/api/v1/activities?name=w" >"$T_DIR/$f.code" &
	up=$!
	worst=$(healthz_max "$T_DIR/$f.code")
	wait "$up"
	eq "an upload of $f.sto is refused with 400" "$(cat "$T_DIR/$f.code")" 400
	if [ "$worst" != fail ] && [ "$worst" -le "$LIMIT_MS" ]; then
		ok "… while /healthz answers within ${LIMIT_MS} ms (slowest ${worst} ms)"
	else
		not_ok "… while /healthz answers within ${LIMIT_MS} ms (slowest ${worst} ms)"
	fi
done
check "… the duplicate named at its line and column" \
	grep -q "line 3: duplicate column label 'wjQ'" "$T_DIR/labels-dup.out"
# a good upload over 64 KiB is checked in a thread too: walk.sto at 400 Hz (about 190 kB)
"$HTAT_PYTHON" - "$API_DIR/../../models/activities/walk.sto" "$T_DIR/walk400.sto" <<'PY'
import sys
lines = open(sys.argv[1]).read().split('\n')
end = lines.index('endheader')
head, labels = lines[:end + 1], lines[end + 1]
rows = [[float(x) for x in l.split()] for l in lines[end + 2:] if l.strip()]
out = []
for a, b in zip(rows, rows[1:]):
    for k in range(4):
        out.append([x + (y - x) * k / 4 for x, y in zip(a, b)])
out.append(rows[-1])
head = [('nRows=%d' % len(out)) if h.startswith('nRows=') else h for h in head]
text = '\n'.join(head + [labels] + ['\t'.join('%.15e' % x for x in r) for r in out]) + '\n'
open(sys.argv[2], 'w').write(text)
PY
: >"$T_DIR/walk400.code"
curl -s -o "$T_DIR/walk400.out" -w '%{http_code}' --max-time 60 -H 'Content-Type: text/plain' \
	--data-binary "@$T_DIR/walk400.sto" "$BASE/api/v1/activities?name=walk400" >"$T_DIR/walk400.code" &
up=$!
worst=$(healthz_max "$T_DIR/walk400.code")
wait "$up"
eq "walk.sto at 400 Hz ($(wc -c <"$T_DIR/walk400.sto") bytes) is stored (201)" "$(cat "$T_DIR/walk400.code")" 201
check "… with its rows ($(jq .rows "$T_DIR/walk400.out"))" test "$(jq .rows "$T_DIR/walk400.out")" -gt 400
if [ "$worst" != fail ] && [ "$worst" -le "$LIMIT_MS" ]; then
	ok "… while /healthz answers within ${LIMIT_MS} ms (slowest ${worst} ms)"
else
	not_ok "… while /healthz answers within ${LIMIT_MS} ms (slowest ${worst} ms)"
fi
htatd_stop

# -- 2. what a worker leaves: FIFOs, links, huge files, summaries without the key metrics ------
REAL_SIM=$(cd "$(dirname "$HTAT_BUILD/htat-sim")" && pwd)/htat-sim
# the worker runs the real htat-sim, then spoils one output as its label says
HOSTILE=$(fake_sim hostile-sim "\"$REAL_SIM\" \"\$@\" || exit \$?
case \$(jq -r '.label // \"\"' setup.json) in
fifo-summary) rm -f out/summary.json; mkfifo out/summary.json ;;
fifo-series) rm -f out/series.bin; mkfifo out/series.bin ;;
link-summary) cp out/summary.json good.json; rm out/summary.json; ln -s /etc/passwd out/summary.json ;;
big-summary) head -c 209715200 /dev/zero | tr '\\\\0' ' ' >out/summary.json ;;
empty-summary) echo '{}' >out/summary.json ;;
esac
exit 0")
if htatd_start --sim "$HOSTILE"; then ok "htatd starts with a worker that spoils its outputs"; else bail "htatd starts"; fi
for c in fifo-summary fifo-series link-summary big-summary empty-summary; do
	post_json /api/v1/simulations "$(echo "$PRONE" | jq -c --arg l "$c" '. + {label: $l}')"
	id=$(jb .id)
	if [ "$STATUS" != 201 ]; then not_ok "$c: submitted ($STATUS)"; continue; fi
	: >"$T_DIR/$c.state"
	(
		wait_state "$id" failed 60
		echo "$LAST_STATE" >"$T_DIR/$c.state"
	) &
	w=$!
	worst=$(healthz_max "$T_DIR/$c.state")
	wait "$w"
	eq "$c: the run fails" "$(cat "$T_DIR/$c.state")" failed
	if [ "$worst" != fail ] && [ "$worst" -le "$LIMIT_MS" ]; then
		ok "… while /healthz answers within ${LIMIT_MS} ms (slowest ${worst} ms)"
	else
		not_ok "… while /healthz answers within ${LIMIT_MS} ms (slowest ${worst} ms)"
	fi
	req GET "/api/v1/simulations/$id"
	case $c in
	fifo-summary | link-summary) want='out/summary.json: not a regular file' ;;
	fifo-series) want='out/series.bin: .*not a regular file' ;;
	big-summary) want='out/summary.json: larger than 1 MiB' ;;
	empty-summary) want="key metrics of core's table missing or not values: t1c7_impulse_Ns" ;;
	esac
	jq_ok "… bad_results, the message saying why ($want)" \
		'.error.reason == "bad_results" and (.error.message | test($w))' --arg w "$want"
	req GET /healthz
	eq "… and htatd keeps serving" "$STATUS" 200
done
post_json /api/v1/simulations "$PRONE"
id=$(jb .id)
wait_state "$id" done 60
eq "a run the worker leaves alone is done" "$LAST_STATE" done
htatd_stop

# -- 3. one token cannot take what is another's ------------------------------------------------
mktoken() { head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n' | cut -c1-40; }
sha() { printf '%s' "$1" | sha256sum | cut -d' ' -f1; }
T_ALICE=$(mktoken)
T_BOB=$(mktoken)
T_CAROL=$(mktoken)
T_OPS=$(mktoken)
{
	echo "alice submit $(sha "$T_ALICE") max_queued=2"
	echo "bob   submit $(sha "$T_BOB")"
	echo "carol submit $(sha "$T_CAROL") max_priority=7"
	echo "ops   admin  $(sha "$T_OPS")"
} >"$T_DIR/tokens"
printf 'shutdown_grace_s = 0\ncancel_grace_s = 1\n' >"$T_DIR/quick.conf"
printf '#!/bin/sh\nexec sleep 120\n' >"$T_DIR/sleep-sim"
chmod +x "$T_DIR/sleep-sim"
rm -rf "$T_DIR/state"
HTAT_WORKERS=1
if htatd_start --tokens-file "$T_DIR/tokens" --config "$T_DIR/quick.conf" --sim "$T_DIR/sleep-sim"; then
	ok "htatd starts with four tokens"
else
	bail "htatd starts with tokens"
fi

# max_queued holds on retry: cancel, submit again, then retry the canceled run
HTAT_TOKEN=$T_ALICE
post_json /api/v1/simulations "$PRONE"
A1=$(jb .id)
post_json /api/v1/simulations "$PRONE"
eq "alice (max_queued=2) has 2 runs queued or running" "$STATUS" 201
req POST "/api/v1/simulations/$A1/cancel"
wait_state "$A1" canceled 20
eq "… cancels the first" "$LAST_STATE" canceled
post_json /api/v1/simulations "$PRONE"
A3=$(jb .id)
eq "… submits a third in its place" "$STATUS" 201
req POST "/api/v1/simulations/$A1/retry"
expect_problem "… and a retry of the canceled one, which would make 3, is 429" 429
jq_ok "… saying why and that the run stays canceled" \
	'.detail | test("retrying run [0-9]+ would pass its max_queued of 2") and test("stays canceled")'
check "… with Retry-After" test -n "$(hdr Retry-After)"
eq "… and the run is still canceled" "$(run_state "$A1")" canceled
req POST "/api/v1/simulations/$A3/cancel"
wait_state "$A3" canceled 20
req POST "/api/v1/simulations/$A1/retry"
eq "once another is canceled, the retry is 200" "$STATUS" 200

# the idempotency key belongs to the token that sent it
HTAT_TOKEN=$T_BOB
post_json /api/v1/simulations "$PRONE" -H 'Idempotency-Key: study-1'
B1=$(jb .id)
eq "bob submits with Idempotency-Key study-1 (201)" "$STATUS" 201
post_json /api/v1/simulations "$PRONE" -H 'Idempotency-Key: study-1'
eq "… his replay is 200" "$STATUS" 200
eq "… with his run" "$(jb .id)" "$B1"
HTAT_TOKEN=$T_CAROL
post_json /api/v1/simulations "$PRONE" -H 'Idempotency-Key: study-1'
eq "carol's POST with bob's key and body is a new run (201), not bob's replayed" "$STATUS" 201
check "… of her own (id $(jb .id), submitted_by $(jb .submitted_by))" \
	test "$(jb .id)" != "$B1" -a "$(jb .submitted_by)" = carol
post_json /api/v1/simulations "$WALK" -H 'Idempotency-Key: study-1'
expect_problem "… her own key again with another body is 422" 422 Idempotency-Key
HTAT_TOKEN=$T_OPS
post_json /api/v1/simulations "$WALK" -H 'Idempotency-Key: study-1'
eq "ops's POST with the key and another body is 201, not told the key is in use" "$STATUS" 201

# the priority ceiling: max_priority 5 for submit tokens, a line's own, 9 for admins
HTAT_TOKEN=$T_BOB
post_json /api/v1/simulations "$(echo "$PRONE" | jq -c '. + {priority: 9}')"
expect_problem "bob's run at priority 9 is refused (403)" 403 priority
jq_ok "… naming the ceiling" '.detail == "priority: token bob may give at most 5 (its max_priority), not 9"'
post_json /api/v1/simulations "{\"simulations\": [$PRONE], \"priority\": 6}"
expect_problem "… a batch at 6 too" 403 priority
post_json /api/v1/populations '{"base":{"sex":"female","activity":"prone"},"n":2,"seed":1,"priority":8}'
expect_problem "… and a population at 8" 403 priority
post_json /api/v1/simulations "$(echo "$PRONE" | jq -c '. + {priority: 5}')"
eq "… at 5 it is 201" "$STATUS" 201
HTAT_TOKEN=$T_CAROL
post_json /api/v1/simulations "$(echo "$PRONE" | jq -c '. + {priority: 7}')"
eq "carol (max_priority=7) may give 7" "$STATUS" 201
post_json /api/v1/simulations "$(echo "$PRONE" | jq -c '. + {priority: 8}')"
expect_problem "… not 8" 403 priority
HTAT_TOKEN=$T_OPS
post_json /api/v1/simulations "$(echo "$PRONE" | jq -c '. + {priority: 9}')"
eq "ops (admin) may give 9" "$STATUS" 201
HTAT_TOKEN=
htatd_stop

# tokens files: an unknown option, a max_priority out of range, a line over 1,022 characters
refuse() {
	rm -f "$T_DIR/refuse.log"
	timeout 10 "$HTATD" --state-dir "$T_DIR/state-refuse" --listen 127.0.0.1:0 --workers 1 "$@" \
		2>"$T_DIR/refuse.log" </dev/null >/dev/null
}
printf 'x submit %s max_priority=10\n' "$(sha x)" >"$T_DIR/bad.tokens"
refuse --tokens-file "$T_DIR/bad.tokens"
eq "a tokens line with max_priority=10 → exit 2" "$?" 2
check "… naming the option" grep -q "bad.tokens:1: token x: 'max_priority=10' is not" "$T_DIR/refuse.log"
{
	echo "# a comment"
	printf 'x submit %s max_queued=5%01100d\n' "$(sha x)" 0
	echo "y submit $(sha y)"
} >"$T_DIR/bad.tokens"
refuse --tokens-file "$T_DIR/bad.tokens"
eq "a tokens line of 1,170 characters → exit 2" "$?" 2
check "… naming that line and its length" grep -q "bad.tokens:2: longer than 1022 characters" "$T_DIR/refuse.log"

# -- 4. smaller points: request framing, a query parameter twice, inertias, file modes ---------
rm -rf "$T_DIR/state"
if htatd_start; then ok "htatd starts"; else bail "htatd starts"; fi
PORT=${BASE##*:}
"$HTAT_PYTHON" - "$PORT" "$PRONE" >"$T_DIR/framing" <<'PY'
import socket, sys
port, body = int(sys.argv[1]), sys.argv[2]
head = 'POST /api/v1/simulations HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n'
cases = [
    ('two-cl', head + 'Content-Length: %d\r\nContent-Length: 5\r\n\r\n%s' % (len(body), body)),
    ('two-cl-same', head + 'Content-Length: %d\r\nContent-Length: %d\r\n\r\n%s' % (len(body), len(body), body)),
    ('cl-chunked', head + 'Content-Length: 5\r\nTransfer-Encoding: chunked\r\n\r\n%x\r\n%s\r\n0\r\n\r\n'
     % (len(body), body)),
]
for name, req in cases:
    s = socket.create_connection(('127.0.0.1', port))
    s.settimeout(5)
    # a second request behind the first: smuggled unless the connection closes
    s.sendall((req + 'GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n').encode())
    out = b''
    try:
        while True:
            d = s.recv(65536)
            if not d:
                break
            out += d
        closed = 'closed'
    except socket.timeout:
        closed = 'open'
    status = out.split(b'\r\n', 1)[0].decode(errors='replace')
    print(name, status.replace(' ', '_'), out.count(b'HTTP/1.1 '), closed,
          'field=Content-Length' if b'"field":"Content-Length"' in out else 'field=?')
PY
for c in two-cl two-cl-same cl-chunked; do
	eq "$c: 400, one answer, the connection closed, naming Content-Length" \
		"$(grep "^$c " "$T_DIR/framing" | cut -d' ' -f2-)" "HTTP/1.1_400_Bad_Request 1 closed field=Content-Length"
done
req GET /api/v1/simulations
eq "… and nothing was stored" "$(jb '.simulations | length')" 0
req POST '/api/v1/activities?name=aa&name=bb' -H 'Content-Type: text/plain' --data-binary 'x'
expect_problem "?name=aa&name=bb is refused (400) naming name" 400 name
jq_ok "… saying it was given more than once" '.detail | test("given more than once")'
req GET '/api/v1/simulations?limit=1&limit=2'
expect_problem "… and so is ?limit=1&limit=2" 400 limit
post_json /api/v1/simulations \
	'{"sex":"female","activity":"prone","hbe":{"mass_kg":1,"com_m":[0,0,0],"inertia_kgm2":[0.1,0.1,0.1,0.06,0,0]}}'
expect_problem "inertia_kgm2 [0.1,0.1,0.1,0.06,0,0] is refused at submission (400)" 400 hbe.inertia_kgm2
jq_ok "… saying its principal moments violate the triangle inequality" \
	'.detail | test("principal moments 0.16, 0.1, 0.04 violate the triangle inequality")'
post_json /api/v1/simulations \
	'{"sex":"female","activity":"prone","hbe":{"mass_kg":1,"com_m":[0,0,0],"inertia_kgm2":[0.0175,0.0175,0.01,0.0025,0,0]}}'
eq "… one with products of inertia that is physical is 201" "$STATUS" 201
eq "htatd.db is 0600" "$(stat -c %a "$T_DIR/state/htatd.db")" 600
htatd_stop
"$HTATD" --backup "$T_DIR/copy.db" --state-dir "$T_DIR/state" 2>>"$T_DIR/htatd.log"
eq "… and a backup of it too" "$(stat -c %a "$T_DIR/copy.db")" 600

# -- 5. failed authentications: logged with the address, slowed per address ---------------------
rm -rf "$T_DIR/state"
if htatd_start --tokens-file "$T_DIR/tokens"; then ok "htatd starts with tokens"; else bail "htatd starts"; fi
# wrong tokens until the first 429 (40 at most); then at once, in the same curl, a good one
n401=0
got=
for _i in $(seq 1 40); do
	c=$(curl -s -o "$BODY" -D "$HDRS" -w '%{http_code} %{content_type}' -H 'Authorization: Bearer wrong-token' \
		"$BASE/api/v1/options" --next -s -o /dev/null -w ' %{http_code}' -H "Authorization: Bearer $T_BOB" \
		"$BASE/api/v1/options")
	case $c in
	401\ *) n401=$((n401 + 1)) ;;
	429\ *)
		got=$c
		break
		;;
	*) break ;;
	esac
done
check "wrong tokens from 127.0.0.1: 401 at least 20 times ($n401), then 429" test "$n401" -ge 20 -a -n "$got"
eq "… and right after, even a good token from 127.0.0.1 waits (429: its token is not looked at)" "${got##* }" 429
STATUS=${got%% *}
CTYPE=$(echo "$got" | cut -d' ' -f2)
expect_problem "… as problem+json" 429
check "… with Retry-After ($(hdr Retry-After) s)" test "$(hdr Retry-After)" -ge 1 -a "$(hdr Retry-After)" -le 2
jq_ok "… saying why" '.detail | test("too many failed authentications from 127.0.0.1")'
HTAT_TOKEN=$T_BOB
out=$(curl -s -o /dev/null -w '%{http_code}' --interface 127.0.0.2 -H "Authorization: Bearer $T_BOB" "$BASE/api/v1/options")
eq "… while another address (127.0.0.2) is served (200)" "$out" 200
sleep 2
req GET /api/v1/options
eq "… and 127.0.0.1 is served again after Retry-After (200)" "$STATUS" 200
HTAT_TOKEN=
check "each failure is logged with the address and the request" \
	grep -q 'http: 127.0.0.1: GET /api/v1/options: a wrong bearer token (401; 20 failed from this address)' \
	"$T_DIR/htatd.log"
check "… the refusals once, counted" grep -q 'http: 127.0.0.1: [0-9]* failed authentications: 1 requests refused' \
	"$T_DIR/htatd.log"
check "… and no token is in the log" sh -c "! grep -q -e wrong-token -e '$T_BOB' '$T_DIR/htatd.log'"
htatd_stop

# -- 6. event streams: a share per token, freed when the client goes or its token is revoked ---
rm -rf "$T_DIR/state"
if htatd_start --tokens-file "$T_DIR/tokens"; then ok "htatd starts with tokens"; else bail "htatd starts"; fi
# stream NAME TOKEN: an event stream in the background, its output in $T_DIR/NAME.sse, its pid in $T_DIR/NAME.pid
stream() {
	curl -sN --max-time 60 -H "Authorization: Bearer $2" "$BASE/api/v1/events" >"$T_DIR/$1.sse" 2>/dev/null &
	echo $! >"$T_DIR/$1.pid"
}
# streams_open: how many event streams htatd holds (its /metrics)
streams_open() {
	curl -s -H "Authorization: Bearer $T_OPS" "$BASE/metrics" | sed -n 's/^htat_event_streams \([0-9]*\)$/\1/p'
}
# wait_streams N: until htatd holds N streams (10 s at most)
wait_streams() {
	_i=0
	while [ "$(streams_open)" != "$1" ] && [ "$_i" -lt 100 ]; do
		sleep 0.1
		_i=$((_i + 1))
	done
	streams_open
}
for _i in 1 2 3 4 5 6 7 8; do stream "bob$_i" "$T_BOB"; done
eq "bob opens 8 event streams" "$(wait_streams 8)" 8
HTAT_TOKEN=$T_BOB
req GET /api/v1/events --max-time 5
expect_problem "… a 9th is refused (429)" 429
jq_ok "… saying it is his share" '.detail | test("token bob has 8 event streams open, its share")'
stream carol1 "$T_CAROL"
eq "… while carol may still open one" "$(wait_streams 9)" 9
kill "$(cat "$T_DIR/bob1.pid")"
start=$(now_s)
eq "a client that goes frees its slot" "$(wait_streams 8)" 8
check "… within 2 s ($(elapsed "$start") s)" sh -c "! awk -v e=$(elapsed "$start") 'BEGIN { exit !(e > 2) }'"
grep -v '^bob ' "$T_DIR/tokens" >"$T_DIR/tokens.new"
mv "$T_DIR/tokens.new" "$T_DIR/tokens"
kill -HUP "$HTATD_PID"
start=$(now_s)
eq "bob's token revoked (SIGHUP): his 7 streams end, carol's stays" "$(wait_streams 1)" 1
check "… within 2 s ($(elapsed "$start") s)" sh -c "! awk -v e=$(elapsed "$start") 'BEGIN { exit !(e > 2) }'"
check "… and his curl processes saw the end" sh -c "! kill -0 $(cat "$T_DIR/bob2.pid") 2>/dev/null"
check "… logged" grep -q 'events: token bob was revoked: its event stream ends' "$T_DIR/htatd.log"
kill "$(cat "$T_DIR/carol1.pid")" 2>/dev/null
HTAT_TOKEN=
htatd_stop

# -- 7. a tokens file rewritten in place: SIGHUP loads it only whole --------------------------
{
	echo "alice submit $(sha "$T_ALICE")"
	echo "ops   admin  $(sha "$T_OPS")"
} >"$T_DIR/tokens"
rm -rf "$T_DIR/state"
if htatd_start --tokens-file "$T_DIR/tokens"; then ok "htatd starts with tokens"; else bail "htatd starts"; fi
# the first 1.5 lines of a new file, as a writer caught half-way leaves it
# (cut in "max_queued=100": what is there is a valid file)
{
	echo "carol submit $(sha "$T_CAROL")"
	printf 'ops admin %s max_queued=1' "$(sha "$T_OPS")"
} >"$T_DIR/tokens"
kill -HUP "$HTATD_PID"
sleep 0.5
check "a half-written tokens file at SIGHUP is refused, saying why" \
	grep -q "SIGHUP: tokens_file .*: its last line has no newline: it is being written?.*the tokens in use are kept" \
	"$T_DIR/htatd.log"
HTAT_TOKEN=$T_ALICE
req GET /api/v1/options
eq "… and the tokens in use are kept (alice: 200)" "$STATUS" 200
HTAT_TOKEN=$T_CAROL
req GET /api/v1/options
eq "… carol's, of the half file, not yet (401)" "$STATUS" 401
{
	echo "carol submit $(sha "$T_CAROL")"
	echo "ops   admin  $(sha "$T_OPS")"
} >"$T_DIR/tokens"
kill -HUP "$HTATD_PID"
sleep 0.5
req GET /api/v1/options
eq "once whole, SIGHUP loads it (carol: 200)" "$STATUS" 200
HTAT_TOKEN=$T_ALICE
req GET /api/v1/options
eq "… and alice's token is gone (401)" "$STATUS" 401
HTAT_TOKEN=
htatd_stop
printf 'x submit %s' "$(sha x)" >"$T_DIR/bad.tokens"
refuse --tokens-file "$T_DIR/bad.tokens"
eq "at start-up a tokens file whose last line has no newline → exit 2" "$?" 2
check "… saying so" grep -q "bad.tokens: its last line has no newline" "$T_DIR/refuse.log"

# -- 8. idle connections without a token do not lock real clients out --------------------------
rm -rf "$T_DIR/state"
if htatd_start --tokens-file "$T_DIR/tokens"; then ok "htatd starts with tokens"; else bail "htatd starts"; fi
# idle N S ADDR...: hold N idle connections from each address for S s; prints how many connected
idle() {
	"$HTAT_PYTHON" - "${BASE##*:}" "$@" <<'PY'
import socket, sys, time
port, n, hold = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
socks, ok = [], 0
for addr in sys.argv[4:]:
    for i in range(n):
        s = socket.socket()
        try:
            s.bind((addr, 0))
            s.connect(('127.0.0.1', port))
            socks.append(s)
            ok += 1
        except OSError:
            s.close()
print('connected', ok, flush=True)
time.sleep(hold)
PY
}
# client ADDR TOKEN: 20 requests of a real client from ADDR (each /api/v1/options with TOKEN,
# then /healthz); prints how many were not answered 200 and the slowest /healthz in ms
client() {
	_f=0
	_w=0
	for _i in $(seq 1 20); do
		_o=$(curl -s -o /dev/null --max-time 5 --interface "$1" -w '%{http_code} %{time_total}' \
			-H "Authorization: Bearer $2" "$BASE/api/v1/options")
		case $_o in 200\ *) ;; *) _f=$((_f + 1)) ;; esac
		_o=$(curl -s -o /dev/null --max-time 5 --interface "$1" -w '%{http_code} %{time_total}' "$BASE/healthz")
		case $_o in
		200\ *) _w=$(awk -v a="$_w" -v t="${_o#* }" 'BEGIN { t *= 1000; print (t > a ? t : a) }') ;;
		*) _f=$((_f + 1)) ;;
		esac
		sleep 0.1
	done
	printf '%d %.0f\n' "$_f" "$_w"
}
# two addresses of 256 each (the issue's case): 64 each are held, the rest refused
idle 256 15 127.0.0.1 127.0.0.2 >"$T_DIR/idle.out" 2>&1 &
held=$!
sleep 2
set -- $(client 127.0.0.9 "$T_CAROL")
eq "512 idle connections from 2 addresses: a client from a third answered every time" "$1" 0
check "… /healthz within ${LIMIT_MS} ms meanwhile (slowest $2 ms)" test "$2" -le "$LIMIT_MS"
kill "$held" 2>/dev/null
wait "$held" 2>/dev/null
# eight addresses of 64 each: all 512 of htatd's; the idle ones without a token are closed after 2 s
idle 64 15 127.0.0.1 127.0.0.2 127.0.0.3 127.0.0.4 127.0.0.5 127.0.0.6 127.0.0.7 127.0.0.8 >"$T_DIR/idle.out" 2>&1 &
held=$!
sleep 4
set -- $(client 127.0.0.9 "$T_CAROL")
eq "512 idle connections from 8 addresses: a client from a ninth answered every time (after 4 s)" "$1" 0
check "… /healthz within ${LIMIT_MS} ms meanwhile (slowest $2 ms)" test "$2" -le "$LIMIT_MS"
check "… the idle ones were closed, logged" grep -q 'idle for 2 s without an authenticated request closed' \
	"$T_DIR/htatd.log"
kill "$held" 2>/dev/null
wait "$held" 2>/dev/null
htatd_stop

# -- 9. what a killed backup leaves: refused as a backup, swept at the next one ------------------
rm -rf "$T_DIR/state"
mkdir -p "$T_DIR/state/backups"
# a copy with its hot journal, as "kill -9" during a backup leaves it
"$HTAT_PYTHON" - "$T_DIR/state/backups/htatd-killed.db.tmp" <<'PY'
import os, sqlite3, sys
c = sqlite3.connect(sys.argv[1], isolation_level=None)
c.execute('PRAGMA cache_size = 1')
c.execute('CREATE TABLE t (x)')
c.execute('BEGIN')
for i in range(2000):
    c.execute('INSERT INTO t VALUES (?)', ('x' * 500,))
os._exit(0)
PY
check "a killed copy has its -journal beside it" test -s "$T_DIR/state/backups/htatd-killed.db.tmp-journal"
"$HTATD" --restore "$T_DIR/state/backups/htatd-killed.db.tmp" --state-dir "$T_DIR/state-r" 2>"$T_DIR/restore.log"
eq "htatd --restore of it → exit 1" "$?" 1
check "… saying it is an unfinished copy (not 'attempt to write a readonly database')" \
	grep -q 'htatd-killed.db.tmp: an unfinished copy (.*-journal beside it' "$T_DIR/restore.log"
touch -d '1 hour ago' "$T_DIR/state/backups/htatd-killed.db.tmp" "$T_DIR/state/backups/htatd-killed.db.tmp-journal"
cp "$T_DIR/state/backups/htatd-killed.db.tmp" "$T_DIR/state/backups/htatd-recent.db.tmp"
if htatd_start; then ok "htatd starts"; else bail "htatd starts"; fi
req POST /api/v1/admin/backup
eq "a backup is started (202)" "$STATUS" 202
_i=0
while [ "$(acurl "$BASE/api/v1/admin/backup" | jq -r .state)" = running ] && [ "$_i" -lt 100 ]; do
	sleep 0.1
	_i=$((_i + 1))
done
eq "… and done" "$(acurl "$BASE/api/v1/admin/backup" | jq -r .state)" done
check "… the killed backup's copy and journal, an hour old, removed" \
	sh -c "! ls '$T_DIR/state/backups/htatd-killed.db.tmp'* 2>/dev/null | grep -q ."
check "… a recent .tmp (a backup running beside) left alone" test -f "$T_DIR/state/backups/htatd-recent.db.tmp"
check "… logged" grep -q 'backup: removed .*htatd-killed.db.tmp, left by a backup that did not finish' \
	"$T_DIR/htatd.log"
htatd_stop

# -- 10. a backup carries its SHA-256: bytes changed inside it are refused at restore ----------
rm -rf "$T_DIR/state" "$T_DIR/state-r"
if htatd_start; then ok "htatd starts"; else bail "htatd starts"; fi
post_json /api/v1/simulations "$PRONE"
id=$(jb .id)
wait_state "$id" done 60
eq "a run is done" "$LAST_STATE" done
htatd_stop
"$HTATD" --backup "$T_DIR/b.db" --state-dir "$T_DIR/state" 2>>"$T_DIR/htatd.log"
check "htatd --backup writes b.db.sha256 beside b.db, as sha256sum -c reads it" \
	sh -c "cd '$T_DIR' && sha256sum -c b.db.sha256 >/dev/null"
eq "… 0600" "$(stat -c %a "$T_DIR/b.db.sha256")" 600
cp "$T_DIR/b.db" "$T_DIR/bad.db"
cp "$T_DIR/b.db.sha256" "$T_DIR/bad.db.sha256"
size=$(stat -c %s "$T_DIR/bad.db")
printf 'XXXXXXXX' | dd of="$T_DIR/bad.db" bs=1 seek=$((size / 2)) conv=notrunc 2>/dev/null
"$HTATD" --restore "$T_DIR/bad.db" --state-dir "$T_DIR/state-r" 2>"$T_DIR/restore.log"
eq "8 bytes changed in the middle: htatd --restore → exit 1" "$?" 1
check "… saying the SHA-256 is not the backup's, nothing changed" \
	grep -q "bad.db: its SHA-256 is not the one written with the backup (.*bad.db.sha256).*nothing was changed" \
	"$T_DIR/restore.log"
check "… no database made" test ! -e "$T_DIR/state-r/htatd.db"
"$HTATD" --restore "$T_DIR/b.db" --state-dir "$T_DIR/state-r" 2>"$T_DIR/restore.log"
eq "the backup as written restores (exit 0)" "$?" 0

# -- 11. a full disk: a run that cannot start waits queued, and starts once there is room -------
# (an LD_PRELOAD shim: while $HTAT_FULL_TRIGGER exists, creating a run's setup.json is ENOSPC)
cat >"$T_DIR/full.c" <<'C'
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static int full(const char *path, int flags)
{
	static int (*acc)(const char *, int);
	if (!acc)
		acc = (int (*)(const char *, int))dlsym(RTLD_NEXT, "access");
	const char *t = getenv("HTAT_FULL_TRIGGER");
	size_t n = strlen(path);
	int e = errno, r = (flags & O_CREAT) && n >= 11 && strcmp(path + n - 11, "/setup.json") == 0 && t &&
	                   acc(t, F_OK) == 0;
	errno = e;
	return r;
}

#define OPEN(name)                                                                                       \
	int name(const char *path, int flags, ...)                                                       \
	{                                                                                                \
		static int (*real)(const char *, int, ...);                                              \
		if (!real)                                                                               \
			real = (int (*)(const char *, int, ...))dlsym(RTLD_NEXT, #name);                 \
		va_list ap;                                                                              \
		va_start(ap, flags);                                                                     \
		mode_t m = (flags & O_CREAT) ? (mode_t)va_arg(ap, int) : 0;                              \
		va_end(ap);                                                                              \
		if (full(path, flags)) {                                                                 \
			errno = ENOSPC;                                                                  \
			return -1;                                                                       \
		}                                                                                        \
		return real(path, flags, m);                                                             \
	}
OPEN(open)
OPEN(open64)
C
SHIM_WHY=
case ${HTAT_SANITIZE:-} in
*address* | 1)
	# an ASan htatd refuses to start with a library preloaded ahead of ASan's runtime
	SHIM_WHY="AddressSanitizer build (HTAT_SANITIZE=$HTAT_SANITIZE): the LD_PRELOAD shim cannot be loaded ahead of ASan's runtime"
	;;
esac
if [ -n "$SHIM_WHY" ]; then
	for c in "htatd starts (with the full-disk shim)" "a run that cannot start on a full disk waits queued" \
		"… its attempt given back" "… logged" "once there is room, it starts and is done"; do
		skip "$c" "$SHIM_WHY"
	done
elif cc -shared -fPIC -o "$T_DIR/full.so" "$T_DIR/full.c" -ldl 2>"$T_DIR/cc.err"; then
	rm -rf "$T_DIR/state"
	: >"$T_DIR/full"
	if HTAT_FULL_TRIGGER=$T_DIR/full LD_PRELOAD=$T_DIR/full.so htatd_start; then
		ok "htatd starts (with the full-disk shim)"
	else
		bail "htatd starts with the shim"
	fi
	post_json /api/v1/simulations "$PRONE"
	id=$(jb .id)
	sleep 2
	req GET "/api/v1/simulations/$id"
	eq "a run that cannot start on a full disk waits queued (not failed spawn_failed)" "$(jb .state)" queued
	eq "… its attempt given back" "$(jb .attempts)" 0
	check "… logged" grep -q "run $id: cannot start: .*setup.json: No space left on device: it waits queued" \
		"$T_DIR/htatd.log"
	rm -f "$T_DIR/full"
	wait_state "$id" done 30
	eq "once there is room, it starts and is done" "$LAST_STATE" done
	htatd_stop
else
	not_ok "cc builds the full-disk shim ($(head -n 1 "$T_DIR/cc.err"))"
fi

# -- 12. a workbook of 100 walking runs is written off the loop --------------------------------
rm -rf "$T_DIR/state"
HTAT_WORKERS=2
if htatd_start --tokens-file "$T_DIR/tokens"; then ok "htatd starts with tokens"; else bail "htatd starts"; fi
HTAT_TOKEN=$T_CAROL
post_json /api/v1/simulations "$(awk -v s="$WALK" 'BEGIN { printf "{\"simulations\": ["; for (i = 0; i < 100; i++) printf "%s%s", i ? "," : "", s; printf "]}" }')"
B=$(jb .batch_id)
if wait_batch "$B" 100 300; then ok "100 walking runs are done"; else not_ok "100 walking runs are done ($LAST_COUNTS)"; fi
# a read token is enough to ask for it
: >"$T_DIR/xlsx.code"
curl -s -o "$T_DIR/x.xlsx" -w '%{http_code}' --max-time 120 -H "Authorization: Bearer $T_CAROL" \
	"$BASE/api/v1/export.xlsx?batch=$B" >"$T_DIR/xlsx.code" &
up=$!
worst=$(healthz_max "$T_DIR/xlsx.code")
wait "$up"
eq "GET /api/v1/export.xlsx?batch=B of the 100 runs → 200" "$(cat "$T_DIR/xlsx.code")" 200
check "… a workbook ($(wc -c <"$T_DIR/x.xlsx") bytes, a zip)" sh -c "head -c 2 '$T_DIR/x.xlsx' | grep -q PK"
if [ "$worst" != fail ] && [ "$worst" -le "$LIMIT_MS" ]; then
	ok "… while /healthz answers within ${LIMIT_MS} ms (slowest ${worst} ms)"
else
	not_ok "… while /healthz answers within ${LIMIT_MS} ms (slowest ${worst} ms)"
fi
HTAT_TOKEN=
htatd_stop
