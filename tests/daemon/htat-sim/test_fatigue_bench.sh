#!/bin/sh
# test_fatigue_bench.sh -- the protocol bench and the fit on the command
# line: bad options exit 2 naming the option, a missing models file exits
# 1 naming it; the committed models/fatigue_models.json is coherent (its
# fit figures are what `fatigue-bench --protocol targets` gives for its
# constants, both groups); the protocols agree with each other (a sustained
# 5 % for 60 min is the targets' figure; a task then rest ends where the
# phases protocol says); 3cc-table1 refuses edited constants.  The fit
# itself (about 5 minutes) is not run here: tests/core/test_fatigue_day.c
# checks the targets on the committed constants.  Prints TAP lines.
set -u
SIM=${HTAT_SIM:-build/htat-sim}
ROOT=$(cd "$(dirname "$0")/../../.." && pwd)
M=$ROOT/models/fatigue_models.json
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
n=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
notok() { n=$((n + 1)); echo "not ok $n - $1"; }

# usage "description" want-exit option-in-stderr ARGS...
usage() {
	d=$1 want=$2 name=$3
	shift 3
	err=$("$SIM" "$@" 2>&1 >/dev/null)
	rc=$?
	case "$err" in
	*"$name"*) named=1 ;;
	*) named=0 ;;
	esac
	if [ "$rc" -eq "$want" ] && [ "$named" -eq 1 ]; then ok "$d: exit $want naming $name"
	else notok "$d: exit $rc, stderr: $err"; fi
}
usage "fatigue-bench --load 0" 2 --load fatigue-bench --load 0
usage "fatigue-bench --load 101" 2 --load fatigue-bench --load 101
usage "fatigue-bench --off -1" 2 --off fatigue-bench --off -1
usage "fatigue-bench --protocol bogus" 2 --protocol fatigue-bench --protocol bogus
usage "fatigue-bench --model bogus" 2 --model fatigue-bench --model bogus
usage "fatigue-bench --group neck" 2 --group fatigue-bench --group neck
usage "fatigue-bench a missing models file" 1 /nonexistent/fatigue_models.json \
	fatigue-bench --models-file /nonexistent/fatigue_models.json
usage "calibrate-day --max-evals 0" 2 --max-evals calibrate-day --max-evals 0
usage "calibrate-day --stand-load 100" 2 --stand-load calibrate-day --stand-load 100

# 3cc-table1's constants cannot be edited under its name
jq '.models["3cc-table1"].flexor.F = 0.01' "$M" >"$T/edited.json"
usage "an edited 3cc-table1" 1 "not HTAT Table 1's constants" \
	fatigue-bench --models-file "$T/edited.json" --model 3cc-table1 --group flexor

# the committed file's figures are its constants' (both groups)
for g in extensor flexor; do
	if "$SIM" fatigue-bench --models-file "$M" --group $g --protocol targets >"$T/$g.json" 2>"$T/$g.err" &&
		jq -e --slurpfile f "$M" --arg g $g '
			.targets as $t | $f[0].fit.figures[$g] as $c
			| [$c | keys[] | select(. != "score")] as $k
			| ($k | length) > 10 and all($k[]; ($t[.] == null and $c[.] == null)
				or (($t[.] - $c[.]) | fabs) <= 1e-9 * (1 + ($c[.] | fabs)))' "$T/$g.json" >/dev/null; then
		ok "$g: models/fatigue_models.json's fit figures are fatigue-bench's for its constants"
	else
		notok "$g: the committed fit figures differ from fatigue-bench --protocol targets ($(head -c 300 "$T/$g.err"))"
	fi
done

# the protocols agree: sustained 5 % for 60 min is target 1's figure
if "$SIM" fatigue-bench --group extensor --models-file "$M" --protocol sustained --load 5 --minutes 60 \
	--sample 600 >"$T/s.json" 2>/dev/null &&
	jq -e --slurpfile t "$T/extensor.json" \
		'((1 - .capacity_end) - $t[0].targets.loss_5pct_60min | fabs) < 1e-12 and (.samples | length) == 7' \
		"$T/s.json" >/dev/null; then
	ok "sustained 5 % for 60 min: 1 - capacity is the targets' loss_5pct_60min, a sample every 10 min"
else
	notok "sustained 5 %: $(head -c 300 "$T/s.json")"
fi

# a task then rest: two hours of 14 % then rest recovers, monotonically
if "$SIM" fatigue-bench --group extensor --models-file "$M" --protocol phases --phases 7200:14,7200:0 \
	--minutes 240 --sample 600 >"$T/p.json" 2>/dev/null &&
	jq -e '[.samples[] | select(.[0] >= 7200) | .[1]] as $c
		| ($c | length) > 10 and all(range(1; $c | length); $c[.] >= $c[. - 1] - 1e-12)
		and $c[-1] > $c[0] and $c[-1] <= 1' "$T/p.json" >/dev/null; then
	ok "2 h at 14 % then 2 h of rest: capacity rises in every sample of the rest"
else
	notok "phases: $(head -c 300 "$T/p.json")"
fi
echo "1..$n"
