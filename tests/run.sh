#!/bin/sh
# run.sh -- run every test of HTAT and print one summary line.
#
# Each C test binary (cmocka, TAP output) and each shell test (tests/*.sh,
# tests/daemon/*/*.sh, tests/api/*.sh, tests/slurm/test_*.sh, which print
# TAP "ok"/"not ok" lines themselves), the fuzz pass and the browser tests
# run in their own process with a time limit, $HTAT_TEST_JOBS of them at a
# time (default: the number of CPUs; 1 runs them one after the other).
# Each suite already has its own port and state directory, so they do not
# meet.  A suite's lines are printed together when it ends: its output is
# shown only when something in it failed, and its skips and known failures
# (TODO) always; a skip saying "TOOL is not installed" where TOOL is on the
# PATH is a failure.  Suites that took longest last time ($BUILD/tests/.times)
# start first.  The last line is "N passed, N failed[, N skipped]"; the
# exit status is 0 only when nothing failed.
# Usage: tests/run.sh BUILD_DIR
set -u
# a suite (--one, below) keeps the BUILD its parent exported
if [ "${1:-}" != --one ]; then
	BUILD=${1:-build}
fi
BUILD=${BUILD:-build}
export BUILD
export TIMEOUT=${HTAT_TEST_TIMEOUT:-600}
export HTAT_SIM="$BUILD/htat-sim"
export CMOCKA_MESSAGE_OUTPUT=TAP

# One suite: sh tests/run.sh --one RESULTS_DIR NAME COMMAND...  Writes
# RESULTS_DIR/<n>.count ("pass fail skip seconds name") and prints the
# suite's lines under a lock so that two suites' lines never interleave.
if [ "${1:-}" = --one ]; then
	dir=$2
	name=$3
	shift 3
	id=$(printf '%s' "$name" | tr '/ ' '__')
	log="$dir/$id.log"
	out="$dir/$id.out"
	start=$(date +%s)
	timeout "$TIMEOUT" "$@" >"$log" 2>&1
	rc=$?
	# TAP: "ok N - name # SKIP reason" is a skip, not a pass
	s=$(grep -c '^ok .*# SKIP' "$log")
	p=$(($(grep -c '^ok ' "$log") - s))
	# TAP: "not ok N - name # TODO reason" is a known, reported failure, not a failure
	f=$(grep '^not ok ' "$log" | grep -vc '# TODO')
	if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then
		f=1 # crashed, timed out or failed outside a test case
	fi
	# A skip for a missing tool ("# SKIP TOOL is not installed", "TOOL not
	# installed", "TOOL and ... are not installed") where the tool is on the
	# PATH is a failure: the test should have run.
	present=$(sed -n 's/^ok .*# SKIP \([A-Za-z0-9_.+-]*\)\( and [^ ]*\)* \(is \|are \)\{0,1\}not installed.*/\1/p' "$log" |
		sort -u | while read -r tool; do command -v "$tool" >/dev/null 2>&1 && echo "$tool"; done)
	if [ -n "$present" ]; then
		f=$((f + 1))
		echo "not ok - skipped for want of $(echo $present), which is installed here" >>"$log"
	fi
	el=$(($(date +%s) - start))
	{
		if [ "$f" -gt 0 ]; then
			echo "FAIL $name ($p passed, $f failed, exit $rc, ${el}s)"
			sed 's/^/    /' "$log"
		else
			if [ "$s" -gt 0 ]; then echo "ok   $name ($p passed, $s skipped, ${el}s)"; else echo "ok   $name ($p passed, ${el}s)"; fi
			grep '^ok .*# SKIP\|^not ok .*# TODO' "$log" | sed 's/^/    /' || true
		fi
	} >"$out"
	echo "$p $f $s $el $name" >"$dir/$id.count"
	flock "$dir/lock" cat "$out"
	exit 0
fi

JOBS=${HTAT_TEST_JOBS:-$(nproc 2>/dev/null || getconf _NPROCESSORS_ONLN 2>/dev/null || echo 1)}
case $JOBS in '' | *[!0-9]* | 0) JOBS=1 ;; esac
results=$(mktemp -d)
trap 'rm -rf "$results"' EXIT
: >"$results/lock"

# The suites, one a line: NAME COMMAND...
{
	for t in $(find "$BUILD/tests" -type f -perm -u+x -name 'test_*' 2>/dev/null | sort); do
		echo "${t#"$BUILD"/} $t"
	done
	# The fuzz targets (tests/fuzz/run.sh): a short pass of each ($FUZZ_SECONDS,
	# 30 s) and their regression inputs; SKIP where clang is not installed.
	echo "tests/fuzz sh tests/fuzz/run.sh $BUILD"
	for t in tests/*.sh tests/daemon/*/*.sh tests/api/*.sh tests/slurm/test_*.sh; do
		[ -f "$t" ] || continue
		case ${t##*/} in lib*.sh | run.sh) continue ;; esac # helpers sourced by the tests, and this runner
		echo "$t sh $t"
	done
	# Browser tests (tests/browser/run.sh): Node's test runner with
	# playwright-core driving Debian's Chromium against a real htatd.
	if ls tests/browser/*.test.mjs >/dev/null 2>&1; then
		echo "tests/browser sh tests/browser/run.sh $BUILD"
	fi
} >"$results/suites"

# Longest first, by last run's times (unknown suites count as long).
times="$BUILD/tests/.times"
awk -v times="$times" '
	BEGIN { while ((getline l < times) > 0) { split(l, a, " "); t[a[2]] = a[1] } }
	{ print ($1 in t ? t[$1] : 999999) "\t" NR "\t" $0 }
' "$results/suites" | sort -t "$(printf '\t')" -k1,1nr -k2,2n | cut -f3- >"$results/order"

xargs -L 1 -P "$JOBS" sh "$0" --one "$results" <"$results/order"

pass=0
fail=0
skip=0
mkdir -p "$BUILD/tests"
: >"$times.new"
for c in "$results"/*.count; do
	[ -f "$c" ] || continue
	read -r p f s el name <"$c"
	pass=$((pass + p))
	fail=$((fail + f))
	skip=$((skip + s))
	echo "$el $name" >>"$times.new"
done
mv "$times.new" "$times"
# A suite that did not report (killed before writing its count) is a failure.
ran=$(ls "$results" | grep -c '\.count$')
want=$(wc -l <"$results/suites")
if [ "$ran" -ne "$want" ]; then
	echo "FAIL $((want - ran)) suite(s) did not report"
	fail=$((fail + want - ran))
fi

if [ "$skip" -gt 0 ]; then
	echo "$pass passed, $fail failed, $skip skipped"
else
	echo "$pass passed, $fail failed"
fi
[ "$fail" -eq 0 ]
