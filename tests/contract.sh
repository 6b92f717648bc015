#!/bin/sh
# contract.sh -- the result contract has one definition (docs/design.md §1): the
# summary metrics are spelled in core/metric.c's table and nowhere else in
# the product (core/ daemon/ api/ schema/ static/), except that a schema
# migration may name the ones it keeps as columns.  Checks, per metric
# name of the table:
#   - it is a string ("name") in no C/C++ source but core/metric.c;
#   - at most two product files name it (the table and one migration);
#   - no file under static/ names it (the page takes the metrics from
#     GET /api/v1/options).
# The names are read from the table's rows and checked against the keys of
# a committed summary (tests/golden/walk.summary.json), so a change of the
# table's layout cannot make this test pass on an empty list.  Prints TAP.
set -u
cd "$(dirname "$0")/.." || exit 1
n=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
notok() { n=$((n + 1)); echo "not ok $n - $1"; }

# The table's rows start with {"name", (core/metric.c).
# (the metric tables only: the timeline's columns of core/metric.c are not summary metrics)
names=$(sed -n '/^static const struct sim_metric [a-z_]*\[\]/,/^};/s/^[[:space:]]*{"\([A-Za-z0-9_]*\)",.*/\1/p' core/metric.c)
# every run's metrics (the first table; a mission's follow in the second)
base=$(sed -n '/^static const struct sim_metric metrics\[\]/,/^};/s/^[[:space:]]*{"\([A-Za-z0-9_]*\)",.*/\1/p' core/metric.c)
count=$(printf '%s\n' "$base" | grep -c .)
golden=$(jq -r 'keys_unsorted[]' tests/golden/walk.summary.json | head -n "$count")
if [ "$count" -gt 0 ] && [ "$base" = "$golden" ]; then
	ok "core/metric.c lists $count metrics, the first keys of tests/golden/walk.summary.json in order"
else
	notok "core/metric.c's names ($(echo $base)) are the first keys of tests/golden/walk.summary.json ($(echo $golden))"
fi

PRODUCT="core daemon api schema static"
# Homonyms: the same word for another thing, in a file that is not about
# the summary ("file name  what it is there").
HOMONYMS='core/fatigue.c duration_s           a field of a fatigue protocol file
daemon/htat-sim/cmd_activity.c duration_s the length of an activity (htat-sim activity)
core/setup.c duration_s                   the length of a mission segment (mission.segments[i].duration_s)
static/js/api.js duration_s               the key of a mission segment length (the page builds missions)
core/osim.c frames                        an OpenSim XML element
api/api_export.c frames                   the number of rows of the series JSON
api/api_int.h frames                      the number of rows of the series JSON
daemon/htatd/htd_models.c frames          the list of the activity frames endpoint
core/frames.c frames                      the list of a frames file (models/frames/)
daemon/htat-sim/cmd_frames.c frames       the htat-sim frames subcommand
daemon/htat-sim/htat-sim.c frames         the htat-sim frames subcommand
api/api_activities.c duration_s           the length of an uploaded activity
api/api_activities.c frames               the link to the frames of an activity
api/api_openapi.c duration_s              the length of an activity (the Activity schema)
api/api_openapi.c frames                  the link to the frames of an activity (the Activity schema)
daemon/htatd/htd_activity.c frames        the frames of an uploaded activity (computed by htat-sim frames)
schema/006_activities.sql duration_s      the length of an uploaded activity
schema/006_activities.sql frames          the frames file of an uploaded activity
static/js/activities.js duration_s        the length of an uploaded activity'
homonym() { printf '%s\n' "$HOMONYMS" | awk -v f="$1" -v m="$2" '$1 == f && $2 == m { y = 1 } END { exit !y }'; }
for m in $names; do
	# C and C++ sources that hold the name as a string literal
	strs=$(grep -rlF --include='*.c' --include='*.h' --include='*.cpp' "\"$m\"" $PRODUCT | grep -vx core/metric.c)
	# every product file that names it: a string anywhere, a word in SQL or under static/
	all=$( {
		grep -rlF -e "\"$m\"" -e "'$m'" -e "\`$m\`" $PRODUCT
		grep -rlw --include='*.sql' "$m" schema
		case $m in
		*_*) grep -rlw "$m" static ;;                    # a unit-suffixed name is never a plain word
		*) grep -rlE "summary(\.|\[)['\"]?$m\b" static ;; # "frames" is also a word of the page
		esac
	} 2>/dev/null | sort -u | while read -r f; do homonym "$f" "$m" || echo "$f"; done)
	strs=$(for f in $strs; do homonym "$f" "$m" || echo "$f"; done)
	web=$(printf '%s\n' "$all" | grep '^static/')
	nall=$(printf '%s\n' "$all" | grep -c .)
	nsql=$(printf '%s\n' "$all" | grep -c '^schema/')
	if [ -z "$strs" ] && [ -z "$web" ] && [ "$nall" -le 2 ] && [ "$nsql" -le 1 ]; then
		ok "$m is spelled only in $(echo $all)"
	else
		notok "$m is spelled in $(echo $all) (at most core/metric.c and one migration, none under static/)"
	fi
done

# The thresholds: one definition (core/metric.h), no literal copy in the
# writer of the warnings or in the tests of the numerics.
if grep -q 'SIM_METRIC_RESERVE_FRACTION_MAX' core/metric.h && grep -q 'SIM_METRIC_TRACKING_RMS_MAX_DEG' core/metric.h &&
	! grep -nE '0\.05 \*|[<>] 0\.5\)' daemon/htat-sim/cmd_run.c tests/core/test_cmc.c >/dev/null; then
	ok "the trust thresholds are defined once, in core/metric.h"
else
	notok "the trust thresholds are defined once, in core/metric.h"
fi
echo "1..$n"
