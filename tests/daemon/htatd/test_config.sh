#!/bin/sh
# test_config.sh -- htatd's config file (htd_config.c's key table): every
# key of systemd/htatd.conf.example is known, values out of a key's range
# or form are refused before anything starts (exit 2, the file, line and key
# named), and a file of good values starts an htatd that serves /healthz.
# Prints TAP lines.
set -u
BUILD=$(dirname "${HTAT_SIM:-build/htat-sim}")
HTATD=$BUILD/htatd
n=0
fail=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
notok() { n=$((n + 1)); fail=1; echo "not ok $n - $1"; }
tmp=$(mktemp -d)
pid=
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; rm -rf "$tmp"; echo "1..$n"; exit $fail' EXIT

# refused: "key = value" and the part of the message that must be there
while IFS='|' read -r line want; do
	printf '# a comment\n%s\n' "$line" >"$tmp/bad.conf"
	out=$("$HTATD" --config "$tmp/bad.conf" --state-dir "$tmp/st" 2>&1)
	rc=$?
	case "$out" in
	*"bad.conf:2: $want"*) [ "$rc" -eq 2 ] && ok "'$line' refused: $out" || notok "'$line': exit $rc (want 2)" ;;
	*) notok "'$line' refused naming '$want' (got exit $rc: $out)" ;;
	esac
done <<'LIST'
workers = 0|workers: invalid value '0'
workers = 1025|workers: invalid value '1025'
workers = 4x|workers: invalid value '4x'
max_attempts = 101|max_attempts: invalid value
run_timeout_s = 0.5|run_timeout_s: invalid value
worker_mem_mb = -1|worker_mem_mb: invalid value
worker_nice = 20|worker_nice: invalid value '20'
worker_nice = -1|worker_nice: invalid value
keep_run_dirs = maybe|keep_run_dirs: invalid value 'maybe'
allow_plain_http = 2|allow_plain_http: invalid value
shutdown_grace_s = 3601|shutdown_grace_s: invalid value
cancel_grace_s = nan|cancel_grace_s: invalid value
max_queued = 0|max_queued: invalid value '0'
rate_limit = -1|rate_limit: invalid value
rate_burst = 0.5|rate_burst: invalid value '0.5'
max_priority = 10|max_priority: invalid value '10'
slurm_poll_s = 0|slurm_poll_s: invalid value
slurm_partition = a;b|slurm_partition: invalid value
executor = k8s|executor: invalid value 'k8s'
log_level = loud|log_level: invalid value 'loud'
listen = localhost|listen
frobnicate = 1|frobnicate: unknown key
LIST

# every key the example file documents is one htatd knows
keys=$(sed -n 's/^#\([a-z_]*\) *=.*/\1/p' systemd/htatd.conf.example | sort -u)
unknown=
for k in $keys; do
	# (the unknown key after it stops htatd whatever the first line sets)
	printf '%s = 1\nzz_not_a_key = 1\n' "$k" >"$tmp/k.conf"
	"$HTATD" --config "$tmp/k.conf" --state-dir "$tmp/st" >"$tmp/k.out" 2>&1
	grep -q "k.conf:2: zz_not_a_key: unknown key" "$tmp/k.out" || { grep -q "k.conf:1: $k: " "$tmp/k.out" && ! grep -q "unknown key" "$tmp/k.out"; } ||
		unknown="$unknown $k"
done
if [ -n "$keys" ] && [ -z "$unknown" ]; then
	ok "the $(echo $keys | wc -w) keys of systemd/htatd.conf.example are known"
else
	notok "keys of the example file htatd does not know:$unknown"
fi

# good values of each kind: htatd starts with them and answers
cat >"$tmp/good.conf" <<CONF
listen = 127.0.0.1:0
workers = 2
max_attempts = 3
run_timeout_s = 120.5
worker_mem_mb = 0
worker_nice = 5
keep_run_dirs = yes
allow_plain_http = no
shutdown_grace_s = 1
cancel_grace_s = 0.5
max_queued = 50
rate_limit = 0
rate_burst = 10
log_level = warn
executor = local
models_dir = $PWD/models
static_dir = $PWD/static
CONF
"$HTATD" --config "$tmp/good.conf" --state-dir "$tmp/st" --port-file "$tmp/port" 2>"$tmp/log" &
pid=$!
i=0
while [ ! -s "$tmp/port" ] && [ $i -lt 100 ] && kill -0 "$pid" 2>/dev/null; do
	sleep 0.1
	i=$((i + 1))
done
if [ -s "$tmp/port" ] && curl -sf "http://127.0.0.1:$(cat "$tmp/port")/healthz" >/dev/null; then
	ok "a file of good values starts htatd, which answers /healthz"
else
	notok "htatd with good.conf: $(cat "$tmp/log")"
fi

# the command line: a refused value names the option as written
while IFS='|' read -r args want; do
	# shellcheck disable=SC2086
	out=$("$HTATD" --state-dir "$tmp/st" $args 2>&1)
	rc=$?
	case "$out" in
	*"$want"*) [ "$rc" -eq 2 ] && ok "htatd $args: $out" || notok "htatd $args: exit $rc (want 2)" ;;
	*) notok "htatd $args names '$want' (got exit $rc: $out)" ;;
	esac
done <<'LIST'
--workers 0|htatd: --workers: invalid value '0'
--log-level loud|htatd: --log-level: invalid value 'loud'
--listen 8080|htatd: --listen: '8080' is not ADDR:PORT
--frobnicate|unknown or incomplete option '--frobnicate'
--workers|unknown or incomplete option '--workers'
--backup a --restore b|--backup and --restore: one at a time
extra|unexpected argument 'extra'
LIST
