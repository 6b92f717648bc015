#!/bin/sh
# doc-examples.sh -- the documents' curl examples run as written against a
# real htatd (a fresh state directory, so the run ids the README uses are
# the ones htatd gives): first the README's block under "The same by curl",
# with U set to this htatd and a wait for the mission inserted before its
# timeline is read, then docs/api.md's blocks under "Examples with curl".
# Checks that each exits 0 and what it made: run 1, the sweep's 8 runs
# done and its XLSX, the 2-hour mission done with its timeline's columns,
# the 200-person population done with its statistics; api.md's batch, its
# downloads (CSV, XLSX, .sto, .osim), its mission's timeline and its
# population.  The block
# runs under bash -e -o pipefail with curl --fail-with-body, so a request
# that fails stops it.
# Prints TAP lines.
. "$(dirname "$0")/lib.sh"
README=$(dirname "$0")/../../README.md
API_MD=$(dirname "$0")/../../docs/api.md

htatd_start --workers 2 || bail "htatd starts on 127.0.0.1:0"
ok "htatd starts on 127.0.0.1:0"

ex=$T_DIR/readme
mkdir -p "$ex"
# the first sh block after the heading
awk '/^## The same by curl/ { on = 1; next } on && /^```/ { if (inb) exit; inb = 1; next } inb' "$README" >"$ex/block.sh"
n=$(grep -c 'curl ' "$ex/block.sh")
if [ "$n" -ge 8 ] && grep -q '^U=http://127.0.0.1:8080$' "$ex/block.sh"; then
	ok "README's curl block read ($n curl commands)"
else
	not_ok "README's curl block read ($n curl commands, U=http://127.0.0.1:8080 first)"
fi
{
	echo 'set -eo pipefail'
	# a request that fails fails the block; no wait loops forever
	echo 'curl() { command curl --fail-with-body "$@"; }'
	echo 'waits=0; sleep() { waits=$((waits + 1)); [ "$waits" -lt 300 ] || { echo "waited too long" >&2; exit 1; }; command sleep "$@"; }'
	# the mission's timeline is read "when it is done"
	echo 'wait_done() { i=0; while [ "$(curl -sS "$U/api/v1/simulations/$1" | jq -r .state)" != done ]; do'
	echo '	i=$((i + 1)); [ "$i" -lt 600 ] || { echo "run $1 not done" >&2; exit 1; }; sleep 1; done; }'
	sed -e "s|^U=http://127.0.0.1:8080\$|U=$BASE|" \
		-e 's|^\(curl -sS \$U/api/v1/simulations/\([0-9]*\)/timeline\)|wait_done \2; \1|' "$ex/block.sh"
} >"$ex/run.sh"
# docs/api.md: every sh block after its heading, U set to this htatd
awk '/^## Examples with curl/ { on = 1; next } on && /^## / { exit } on && /^```/ { inb = !inb; next } on && inb' \
	"$API_MD" | sed "s|^U=http://127.0.0.1:8080\$|U=$BASE|" >"$ex/api-block.sh"
{
	sed -n '1,3p' "$ex/run.sh" # the preamble: set -eo pipefail, curl, sleep
	cat "$ex/api-block.sh"
} >"$ex/api-run.sh"
if (cd "$ex" && bash run.sh >out.txt 2>err.txt); then
	ok "the block runs to its end"
else
	not_ok "the block runs to its end: $(tail -3 "$ex/err.txt" | tr '\n' ' ')"
fi
diag "$(head -c 600 "$ex/out.txt")"

req GET /api/v1/simulations/1
jq_ok "run 1 is the first example's (a woman walking, 2 kg, labelled)" \
	'.setup.sex == "female" and .setup.activity == "walk" and .label == "my first run"'
req GET /api/v1/sweeps/1
jq_ok "the sweep: batch 1, 8 runs done" '.counts.done == 8'
check "the sweep's XLSX was downloaded" test -s "$ex/sweep.xlsx"
req GET /api/v1/simulations/10
jq_ok "run 10 is the mission, done" '.state == "done" and (.setup.mission.segments | length) == 2'
if grep -q '"time_s"' "$ex/out.txt"; then ok "the mission's timeline columns were printed"; else
	not_ok "the mission's timeline columns were printed"
fi
req GET /api/v1/populations/2
jq_ok "the population: batch 2, 200 people done, its impulse statistics over 200 runs" \
	'.counts.done == 200 and .metrics.t1c7_impulse_Ns.n == 200'

# -- docs/api.md's examples, on the same htatd -------------------------------
n=$(grep -c 'curl ' "$ex/api-block.sh")
if [ "$n" -ge 10 ] && grep -q "^U=$BASE\$" "$ex/api-block.sh"; then
	ok "docs/api.md's curl blocks read ($n curl commands)"
else
	not_ok "docs/api.md's curl blocks read ($n curl commands, U= first)"
fi
if (cd "$ex" && bash api-run.sh >api-out.txt 2>api-err.txt); then
	ok "docs/api.md's examples run to their end"
else
	not_ok "docs/api.md's examples run to their end: $(tail -3 "$ex/api-err.txt" | tr '\n' ' ')"
fi
for f in study.csv study.xlsx run1.sto run-1.osim; do
	check "docs/api.md's example downloaded $f" test -s "$ex/$f"
done
check "run1.sto is an OpenSim storage file" grep -q '^endheader' "$ex/run1.sto"
check "run-1.osim is an OpenSim model" grep -q '<OpenSimDocument' "$ex/run-1.osim"
if grep -q '"name":"t1c7_impulse_per_min_Ns"' "$ex/api-out.txt"; then ok "the mission's impulse per minute was printed"; else
	not_ok "the mission's impulse per minute was printed"
fi
req GET "/api/v1/simulations?limit=1000"
jq_ok "the README's 210 runs and api.md's 212, every one done" \
	'(.simulations | length) == 422 and (.simulations | all(.state == "done"))'
