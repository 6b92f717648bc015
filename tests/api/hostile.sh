#!/bin/sh
# hostile.sh -- htatd under hostile HTTP: over 200 generated cases
# (tests/api/hostile.py, raw sockets): slow clients (3 sending headers at
# one byte a second, one a body, one garbage then silence -- all cut
# within the 30 s request deadline while a normal request is still served
# at once), 100 MB bodies (Content-Length and chunked), deeply nested JSON,
# huge arrays, NaN and Infinity, invalid UTF-8 in strings and URLs, path
# traversal against the static files, SQL metacharacters in labels (stored
# and returned verbatim), header floods, long URLs, odd methods and
# malformed request lines.  Each must get its 4xx (problem+json when htatd
# answers; libmicrohttpd's own answers are counted apart, see hostile.py).
# Then: htatd's RSS (VmRSS) within 10 % of what it was before the cases,
# htatd alive, /healthz 200, a run done, the database intact.
#
# Usage: HTAT_SIM=BUILD/htat-sim sh tests/api/hostile.sh   (TAP; ~40 s)
. "$(dirname "$0")/lib-life.sh"
life_init
PY=${HTAT_PYTHON:-python3}
command -v "$PY" >/dev/null 2>&1 || { nok "python3 is required"; life_done; }
API_DIR=$(cd "$(dirname "$0")" && pwd)
REPO=$(cd "$API_DIR/../.." && pwd)

life_start --workers 2 --static-dir "$REPO/static" || { nok "htatd starts"; life_done; }
ok "htatd starts (pid $PID)"

rss() {
	sed -n 's/^VmRSS:[[:space:]]*\([0-9]*\) kB/\1/p' "/proc/$PID/status"
}

# warm up: the code paths once, and SQLite's page cache (2 MiB) filled by
# as many stored runs as the cases add; then the baseline
submit_n 16 && wait_all "$IDS" done 60
SID=${IDS##* }
for i in 1 2 3 4 5; do
	api GET "/api/v1/simulations?limit=1000"
	api GET "/api/v1/simulations/$SID/series"
	api GET "/api/v1/export.csv?ids=$(echo "$IDS" | tr ' ' ',')"
	api POST /api/v1/simulations "$(jq -cn --argjson s "$SETUP" '{simulations: [range(1000) | $s]}' | sed 's/"prone"/"pron"/g')"

	api GET /api/v1/simulations
	api GET "/api/v1/simulations/$SID"
	api GET /index.html
	api POST /api/v1/simulations '{"bad json'
done
RSS0=$(rss)
diag "VmRSS before the cases: $RSS0 kB"

t0=$(now_ms)
"$PY" "$API_DIR/hostile.py" "$(cat "$T/port")" $((TAP_N + 1)) "$T/summary"
. "$T/summary"
TAP_N=$((HOSTILE_NEXT - 1))
TAP_FAILED=$((TAP_FAILED + HOSTILE_FAILED))
CASES=$((HOSTILE_NEXT - 2))
diag "hostile.py: $CASES TAP lines in $(since_ms "$t0") ms; statuses $HOSTILE_STATUSES; answered by $HOSTILE_WHO"
checks "at least 200 hostile cases ran ($CASES)" '[ "$CASES" -ge 200 ]'

checks "htatd is still alive" 'pid_alive "$PID"'
RSS1=$(rss)
diag "VmRSS after the cases: $RSS1 kB (before $RSS0 kB)"
case ${HTAT_SANITIZE:-} in
*address* | 1)
	# AddressSanitizer keeps freed memory in its quarantine (and adds
	# shadow memory), so RSS grows with every request however little leaks
	TAP_N=$((TAP_N + 1))
	echo "ok $TAP_N - htatd's RSS after is within 10 % of before ($RSS0 -> $RSS1 kB) # SKIP AddressSanitizer build (HTAT_SANITIZE=$HTAT_SANITIZE): its quarantine of freed memory grows RSS; leaks are LeakSanitizer's to report"
	;;
*)
	checks "htatd's RSS after is within 10 % of before ($RSS0 -> $RSS1 kB)" \
		'[ -n "$RSS1" ] && [ $((RSS1 * 100)) -le $((RSS0 * 110)) ] && [ $((RSS1 * 100)) -ge $((RSS0 * 90)) ]'
	;;
esac
health
checks "/healthz answers 200 ok" '[ "$CODE" = 200 ] && [ "$(jf .status)" = ok ]'
if submit && wait_state "$SID" done 60; then ok "a run submitted after the cases is done"; else nok "a run submitted after the cases is done ($RSTATE)"; fi
checks "the runs table is intact (the SQL labels were only data)" '[ "$(db "SELECT count(*) FROM runs")" -ge 2 ]'
checks "integrity_check is ok" '[ "$(db "PRAGMA integrity_check")" = ok ]'
checks "htatd stops cleanly" life_stop
life_done
