#!/bin/sh
# isolation.sh -- a server a team can share (issue 24), replayed against a
# real htatd: nothing a user sends or a worker leaves makes the event loop
# stall (an upload of 80,000 column labels, a FIFO, a symbolic link or a
# huge file left as a worker's output; /healthz keeps answering within
# 100 ms meanwhile), and a summary.json without the key metrics is no done
# run.  Prints TAP lines.
. "$(dirname "$0")/lib.sh"

if [ ! -x "$HTATD" ]; then bail "$HTATD is built"; fi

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
	if [ "$worst" != fail ] && [ "$worst" -le 100 ]; then
		ok "… while /healthz answers within 100 ms (slowest ${worst} ms)"
	else
		not_ok "… while /healthz answers within 100 ms (slowest ${worst} ms)"
	fi
done
check "… the duplicate named at its line and column" \
	grep -q "line 3: duplicate column label 'wjQ'" "$T_DIR/labels-dup.out"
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
	if [ "$worst" != fail ] && [ "$worst" -le 100 ]; then
		ok "… while /healthz answers within 100 ms (slowest ${worst} ms)"
	else
		not_ok "… while /healthz answers within 100 ms (slowest ${worst} ms)"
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
