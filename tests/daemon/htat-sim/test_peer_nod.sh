#!/bin/sh
# test_peer_nod.sh -- issue 13's peer check of the fatigue trend: the raw
# HYOID model (../shared/data/osim, imported with htat-sim import-osim, no
# un-scaling; the invalid vertebral inertias replaced as models/derive.sh
# does, --vertebra-gyration 0.015) driven through the walking-like nod pitch2 = 5 deg sin(2 pi
# 1.6 t), pitch1 = -3 deg sin(2 pi 1.6 t), 1.2 s at 100 Hz, upright still
# torso, male, fatigue none vs severe: the relative fall of the T1-C7 mean
# force stays within 1 percentage point of the 15.4 % stock OpenSim 4.3 CMC
# + JointReaction gives on the same model and motion (docs/validation.md).
# Skips cleanly when ../shared is absent.  Prints TAP lines.
set -u
SIM=${HTAT_SIM:-build/htat-sim}
ROOT=$(cd "$(dirname "$0")/../../.." && pwd)
OSIM=$ROOT/../shared/data/osim/Mortensen2018_HYOID_scaledSubject_rigidTorso.osim
if [ ! -f "$OSIM" ]; then
	echo "ok 1 - peer nod # SKIP $OSIM is absent"
	echo "1..1"
	exit 0
fi
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
n=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
notok() { n=$((n + 1)); echo "not ok $n - $1"; }

if "$SIM" import-osim "$OSIM" -o "$T/raw.json" --name hyoid-raw --vertebra-gyration 0.015 --stature 1.755 >/dev/null 2>"$T/imp.err"; then
	ok "the raw HYOID model imports"
else
	notok "import-osim: $(head -c 300 "$T/imp.err")"
fi
# the nod, generated here (radians, 10 digits)
awk 'BEGIN {
	pi = 3.14159265358979323846; d = pi / 180; n = 121
	print "nod"; print "version=1"; print "nRows=" n; print "nColumns=13"; print "inDegrees=no"
	print "activity=nod"
	print "description=walking-like nod: pitch2 = 5 deg sin(2 pi 1.6 t), pitch1 = -3 deg sin(2 pi 1.6 t), upright still torso"
	print "endheader"
	print "time\ttorso_rz\ttorso_rx\ttorso_ry\ttorso_tx\ttorso_ty\ttorso_tz\tpitch2\troll2\tyaw2\tpitch1\troll1\tyaw1"
	for (i = 0; i < n; i++) {
		t = i * 0.01; s = sin(2 * pi * 1.6 * t)
		printf "%.10g\t0\t0\t0\t0\t0\t0\t%.10g\t0\t0\t%.10g\t0\t0\n", t, 5 * d * s, -3 * d * s
	}
}' >"$T/nod.sto"
for f in none severe; do
	printf '{"sex": "male", "activity": "walk", "fatigue": "%s", "fatigue_model": "3cc-table1"}' $f >"$T/$f.json"
	if ! "$SIM" run --setup "$T/$f.json" --model "$T/raw.json" --activity-file "$T/nod.sto" --out "$T/$f" \
		>"$T/$f.log" 2>&1; then
		notok "the $f run: $(head -c 300 "$T/$f.log")"
	fi
done
if [ -f "$T/none/summary.json" ] && [ -f "$T/severe/summary.json" ]; then
	a=$(jq .t1c7_mean_N "$T/none/summary.json")
	b=$(jq .t1c7_mean_N "$T/severe/summary.json")
	mf=$(jq -c .initial_MF "$T/severe/summary.json")
	fall=$(awk -v a="$a" -v b="$b" 'BEGIN { printf "%.2f", 100 * (a - b) / a }')
	if awk -v f="$fall" 'BEGIN { exit !(f >= 14.4 && f <= 16.4) }'; then
		ok "none -> severe: T1-C7 mean force $a -> $b N, a fall of $fall % (OpenSim 15.4 % +- 1 point; severe M_F $mf)"
	else
		notok "none -> severe: T1-C7 mean force $a -> $b N, a fall of $fall %, not within 1 point of 15.4 % (M_F $mf)"
	fi
fi
echo "1..$n"
