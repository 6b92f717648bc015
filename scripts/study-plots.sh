#!/bin/sh
# study-plots.sh -- the plots of docs/validation.md from the HTAT study's
# output (examples/htat-study.sh, `make study`): reads OUT_DIR/results.json
# and writes IMG_DIR/*.png with gnuplot (Debian: gnuplot-nox) and jq.
# Usage: scripts/study-plots.sh [OUT_DIR [IMG_DIR]]   (defaults: ./htat-study-out docs/img)
#   impulse-vs-mass.png      T1-C7 impulse vs HBE mass, per sex
#   impulse-vs-com.png       T1-C7 impulse vs HBE centre of mass (x), per sex
#   impulse-by-fatigue.png   T1-C7 impulse by fatigue level, per sex
#   population-spread.png    T1-C7 impulse vs strength percentile, per sex, with the spread
set -eu
OUT=${1:-./htat-study-out}
IMG=${2:-docs/img}
die() { echo "study-plots.sh: $*" >&2; exit 1; }
command -v gnuplot >/dev/null 2>&1 || die "gnuplot is not installed (Debian: apt-get install gnuplot-nox)"
command -v jq >/dev/null 2>&1 || die "jq is not installed"
R="$OUT/results.json"
[ -s "$R" ] || die "$R is missing: run the study first (make study, or examples/htat-study.sh URL $OUT)"
mkdir -p "$IMG"
D=$(mktemp -d "${TMPDIR:-/tmp}/htat-plots.XXXXXX")
trap 'rm -rf "$D"' EXIT

# one file per study: x, female impulse, male impulse (rows in x order)
for s in mass com fatigue population; do
	jq -r --arg s "$s" '.studies[] | select(.id == $s) | .rows
		| (group_by(.x) | map({x: .[0].x, value: .[0].value,
			f: (map(select(.sex == "female"))[0].impulse_Ns),
			m: (map(select(.sex == "male"))[0].impulse_Ns)}))[]
		| [.x, .f, .m, (.value | tostring)] | @tsv' "$R" >"$D/$s.tsv"
	[ -s "$D/$s.tsv" ] || die "$R has no study '$s'"
done
title=$(jq -r '.base | "ach-pvs14 base: \(.preset.mass_kg) kg, centre of mass [\(.preset.com_m | map(. * 1000 | round | tostring) | join(", "))] mm; walking, P50, no fatigue"' "$R")
spread=$(jq -r '.spread | map("\(.sex) \(.range_Ns * 10 | round / 10) N s (\(.range_pct_of_p50 * 10 | round / 10) % of P50)") | join(", ")' "$R")
comy=$(jq -r '.base.preset.com_m[1] * 10000 | round / 10' "$R")
version=$(jq -r '[.studies[].rows[].model_version] | unique | join(",")' "$R")

gnuplot <<EOF
set terminal pngcairo size 800,520 font "DejaVu Sans,11"
set datafile separator "\t"
set grid
set key top left
set ylabel "T1–C7 impulse, one gait cycle (N·s)"
set style line 1 lc rgb "#c0392b" lw 2 pt 7 ps 1.2
set style line 2 lc rgb "#2471a3" lw 2 pt 5 ps 1.2
set label 99 "HTAT model $version" at screen 0.99, 0.975 right font ",8" tc rgb "#777777"

set output "$IMG/impulse-vs-mass.png"
set title "T1–C7 impulse vs HBE mass (at the ach-pvs14 centre of mass)\n{/*0.8 $title}"
set xlabel "HBE mass (kg)"
plot "$D/mass.tsv" using 1:2 with linespoints ls 1 title "female 50th", \
     "" using 1:3 with linespoints ls 2 title "male 50th"

set output "$IMG/impulse-vs-com.png"
set title "T1–C7 impulse vs HBE centre of mass, 2 kg\n{/*0.8 x anterior of the head's centre of mass; y $comy mm superior, z 0 (ach-pvs14)}"
set xlabel "HBE centre of mass anterior of the head's (cm)"
plot "$D/com.tsv" using 1:2 with linespoints ls 1 title "female 50th", \
     "" using 1:3 with linespoints ls 2 title "male 50th"

set output "$IMG/impulse-by-fatigue.png"
set title "T1–C7 impulse by fatigue level\n{/*0.8 $title}"
set xlabel "fatigue level (strength 100, 83, 67, 50 % of baseline)"
set style data histogram
set style histogram clustered gap 1
set style fill solid 0.85 border -1
set boxwidth 0.9
set yrange [0:*]
set key top right
plot "$D/fatigue.tsv" using 2:xtic(4) lc rgb "#c0392b" title "female 50th", \
     "" using 3 lc rgb "#2471a3" title "male 50th"
unset style data
set style data lines
set yrange [*:*]
set key top left

set output "$IMG/population-spread.png"
set title "Population view: T1–C7 impulse vs neck strength percentile\n{/*0.8 spread P5–P95: $spread}"
set xlabel "neck strength percentile (flexion and extension)"
set xtics (5, 25, 50, 75, 95)
set xrange [0:100]
plot "$D/population.tsv" using 1:2 with linespoints ls 1 title "female", \
     "" using 1:3 with linespoints ls 2 title "male"
EOF
for f in impulse-vs-mass impulse-vs-com impulse-by-fatigue population-spread; do
	[ -s "$IMG/$f.png" ] || die "gnuplot did not write $IMG/$f.png"
done
echo "study-plots.sh: wrote $IMG/impulse-vs-mass.png, impulse-vs-com.png, impulse-by-fatigue.png, population-spread.png"
