#!/bin/sh
# layout.sh -- the include rules of the tree's rooms (docs/development.md "Layout"),
# checked on the sources: which room may include which project header.
# TAP output, one test per rule; a failing rule prints "FILE: includes X"
# for every file that breaks it.  Only "..." includes of the project's own
# headers count; system headers (<...>) are free.  The last test (no call
# circle between the .c files of one folder) needs python3 and skips
# without it.  Usage: tests/layout.sh (from anywhere)
set -u
cd "$(dirname "$0")/.." || exit 1

n=0
failed=0
bad=$(mktemp)
trap 'rm -f "$bad"' EXIT

# The project's source files in the given folders (recursively), sorted.
files() {
	find "$@" -type f \( -name '*.c' -o -name '*.h' -o -name '*.cpp' \) 2>/dev/null | sort
}

# "FILE HEADER" for every "..." include of the files on stdin.
includes() {
	while read -r f; do
		sed -n 's/^[[:space:]]*#[[:space:]]*include[[:space:]]*"\([^"]*\)".*/\1/p' "$f" |
			while read -r h; do echo "$f $h"; done
	done
}

# The basenames of the headers in the given folders, one per line.
headers() {
	find "$@" -maxdepth 1 -type f -name '*.h' -exec basename {} \; 2>/dev/null | sort
}

# report NAME: reads "FILE HEADER" pairs that break the rule from $bad.
report() {
	n=$((n + 1))
	if [ -s "$bad" ]; then
		echo "not ok $n - $1"
		sed 's/^\([^ ]*\) \(.*\)$/#   \1: includes "\2"/' "$bad"
		failed=$((failed + 1))
	else
		echo "ok $n - $1"
	fi
}

# only_allowed "RULE" "ALLOWED HEADERS" FOLDER...: the files of the folders
# include no header but the allowed ones.
only_allowed() {
	rule=$1
	allowed=$2
	shift 2
	files "$@" | includes | while read -r f h; do
		case " $allowed " in *" $h "*) ;; *) echo "$f $h" ;; esac
	done >"$bad"
	report "$rule"
}

# Every source folder of the tree: all but the build trees and node's.
SRC_ROOMS=$(find . -mindepth 1 -maxdepth 1 -type d ! -name '.*' ! -name 'build*' ! -name node_modules | sed 's|^\./||' | sort)
HTD_HEADERS=$(headers daemon/htatd)
HS_HEADERS=$(headers daemon/htat-sim)
DAEMON_API_HEADERS=$(headers daemon/base daemon/queue daemon/exec daemon/htatd daemon/htat-sim api)

# 1. sim_int.h is core's own.
files $SRC_ROOMS | grep -v -e '^core/' -e '^tests/core/' | includes | awk '$2 == "sim_int.h"' >"$bad"
report "no file outside core/ and tests/core/ includes sim_int.h"

# 2. htatd's layers and the API know nothing of the two programs.
files daemon/base daemon/queue daemon/exec api | includes | while read -r f h; do
	for x in $HTD_HEADERS $HS_HEADERS; do [ "$h" = "$x" ] && echo "$f $h"; done
done >"$bad"
report "daemon/base, daemon/queue, daemon/exec and api/ include no header of daemon/htatd/ or daemon/htat-sim/"

# 3-6. each layer includes only what lies below it.
only_allowed "daemon/base includes no project header but base.h" "base.h" daemon/base
only_allowed "daemon/queue includes only base.h, core's metric.h (the result contract) and its own headers" \
	"base.h metric.h $(headers daemon/queue | tr '\n' ' ')" daemon/queue
only_allowed "daemon/exec includes only base.h, q.h, core's metric.h (a done run's key metrics) and its own headers" \
	"base.h q.h metric.h $(headers daemon/exec | tr '\n' ' ')" daemon/exec
only_allowed "api/ includes only base.h, q.h, its own api*.h and core's sim.h, metric.h and envelope.h" \
	"base.h q.h sim.h metric.h envelope.h $(headers api | grep '^api' | tr '\n' ' ')" api

# 7. api/ uses of core only its contract part (the Makefile's CORE_CONTRACT,
# which htatd links): every sim_* function api/ calls is defined there.
contract=$(awk '/^CORE_CONTRACT[[:space:]]*:=/ { on = 1; sub(/^[^=]*=/, "") }
	on { c = sub(/\\$/, ""); printf "%s ", $0; if (!c) exit }' Makefile)
contract=$(echo $contract)
for f in api/*.c; do
	grep -o '\bsim_[a-z0-9_]*[[:space:]]*(' "$f" | sed 's/[[:space:]]*($//' | sort -u | while read -r fn; do
		# a definition: the name at the start of a line, or after the type
		grep -q -E "^([a-z].*[ *])?$fn\(" $contract || echo "$f $fn(), defined outside the contract ($contract)"
	done
done >"$bad"
n=$((n + 1))
if [ -s "$bad" ]; then
	echo "not ok $n - api/ calls only core's contract functions"
	sed 's/^\([^ ]*\) \(.*\)$/#   \1: calls \2/; s/ *)$/)/' "$bad"
	failed=$((failed + 1))
else
	echo "ok $n - api/ calls only core's contract functions"
fi

# 8. core/ is below everything: no header of daemon/ or api/.
files core | includes | while read -r f h; do
	for x in $DAEMON_API_HEADERS; do [ "$h" = "$x" ] && echo "$f $h"; done
done >"$bad"
report "core/ includes no header of daemon/ or api/"

# 9. htat-sim sits on core's public header alone.
only_allowed "daemon/htat-sim includes only core's sim.h, metric.h and mission.h and its own hs.h" "sim.h metric.h mission.h hs.h" daemon/htat-sim

# 10. calls between the .c files of one folder form no circle.
n=$((n + 1))
if ! command -v python3 >/dev/null 2>&1; then
	echo "ok $n - no call circle between the .c files of a folder # SKIP python3 not installed"
else
	python3 - core daemon/base daemon/queue daemon/exec daemon/htatd daemon/htat-sim api >"$bad" <<'EOF'
import glob, os, re, sys

def strip(text):
    text = re.sub(r'/\*.*?\*/', ' ', text, flags=re.S)
    text = re.sub(r'//[^\n]*', ' ', text)
    text = re.sub(r'"(\\.|[^"\\\n])*"', '""', text)
    text = re.sub(r"'(\\.|[^'\\\n])*'", "''", text)
    return re.sub(r'^[ \t]*#.*(\\\n.*)*', ' ', text, flags=re.M)

def scan(path):
    """Non-static functions defined at file scope, and every name called."""
    text = strip(open(path, errors='replace').read())
    defs, calls, depth, start = set(), set(), 0, 0
    for m in re.finditer(r'[{};]', text):
        c = m.group()
        if c == '{':
            if depth == 0:
                head = text[start:m.start()]
                d = re.search(r'\b([A-Za-z_]\w*)\s*\([^;{}]*\)\s*$', head)
                if d and not re.search(r'\bstatic\b', head) and not re.search(r'=\s*$|\b(struct|enum|union)\s+\w*\s*$', head):
                    defs.add(d.group(1))
            depth += 1
        elif c == '}':
            depth -= 1
        if depth == 0:
            start = m.end()
    calls = set(re.findall(r'\b([A-Za-z_]\w*)\s*\(', text))
    return defs, calls

bad = False
for folder in sys.argv[1:]:
    srcs = sorted(glob.glob(os.path.join(folder, '*.c')))
    info = {f: scan(f) for f in srcs}
    owner = {}
    for f, (defs, _) in info.items():
        for d in defs:
            owner[d] = f
    edges = {f: {} for f in srcs}
    for f, (defs, calls) in info.items():
        for c in calls - defs:
            g = owner.get(c)
            if g and g != f:
                edges[f].setdefault(g, []).append(c)
    # Tarjan's strongly connected components
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]
    def visit(v):
        index[v] = low[v] = counter[0]; counter[0] += 1
        stack.append(v); on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w); low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop(); on.discard(w); comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))
    for v in srcs:
        if v not in index:
            visit(v)
    for comp in comps:
        bad = True
        for f in comp:
            for g in sorted(edges[f]):
                if g in comp:
                    print('%s calls %s of %s' % (f, ', '.join(sorted(set(edges[f][g]))), g))
EOF
	if [ -s "$bad" ]; then
		echo "not ok $n - no call circle between the .c files of a folder"
		sed 's/^/#   /' "$bad"
		failed=$((failed + 1))
	else
		echo "ok $n - no call circle between the .c files of a folder"
	fi
fi

echo "1..$n"
[ "$failed" -eq 0 ]
