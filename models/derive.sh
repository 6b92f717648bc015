#!/bin/sh
# derive.sh -- regenerate the committed model files from ../shared/data with
# the project's own tool, then models/frames/ from models/ alone (that last
# step runs without ../shared/data).  Usage: models/derive.sh build/htat-sim
# The un-scale factors are those of model-data.md §1.1 (this file is a
# subject-scaled derivative of HYOID: cervical x1.0923, skull x0.9467,
# torso parts x0.8912); see models/README.md for every assumption.
set -eu
SIM=${1:-build/htat-sim}
SRC=../shared/data/osim/Mortensen2018_HYOID_scaledSubject_rigidTorso.osim
# models/frames/: what htatd serves for the page's animation, from the
# committed (or just regenerated) models; byte-identical for the same models.
frames() {
	HTAT_MODELS=models "$SIM" frames -o models/frames >/dev/null
	echo "derive.sh: models/frames/ regenerated" >&2
}
if [ ! -f "$SRC" ]; then
	echo "derive.sh: $SRC is absent; the committed models/ are kept as they are" >&2
	frames
	exit 0
fi
"$SIM" import-osim "$SRC" -o models/hyoid.json --name hyoid \
	--unscale 'cerv*=1.0923' --unscale skull=0.9467 \
	--unscale spine,ribcage,rclavicle,lclavicle,rscapula,lscapula=0.8912 \
	--vertebra-gyration 0.015 --stature 1.755
HTAT_MODELS=models "$SIM" derive-subjects -o models/subjects.json
K=../shared/data/kinematics
HTAT_MODELS=models "$SIM" derive-activity --trc $K/subject01_walk1.trc --kind walk -o models/activities/walk.sto >/dev/null
HTAT_MODELS=models "$SIM" derive-activity --trc $K/subject02_running.trc --kind run -o models/activities/run.sto >/dev/null
for k in prone prone-flat stand; do
	HTAT_MODELS=models "$SIM" derive-activity --kind $k -o models/activities/$k.sto >/dev/null
done
HTAT_MODELS=models "$SIM" fatigue-table -o models/fatigue_levels.json
# the fatigue models' constants: Table 1's, and 3cc-day's fit (about 5 min)
"$SIM" calibrate-day >models/fatigue_models.json.tmp
mv models/fatigue_models.json.tmp models/fatigue_models.json
"$SIM" derive-population --data ../shared/data/anthropometry -o models/population.json
echo "derive.sh: models/hyoid.json, subjects.json, fatigue_levels.json, fatigue_models.json and activities/ regenerated" >&2
frames
