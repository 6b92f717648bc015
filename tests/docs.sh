#!/bin/sh
# docs.sh -- the documents say what the code does (docs/development.md
# "Tests"): the user documents (README.md, docs/, models/README.md,
# models/activities/README.md) are checked against the tree and the
# programs, so that a renamed route, metric, flag or section makes this
# test fail instead of leaving a stale sentence.  Checks:
#   - README.md is at most 250 lines;
#   - every relative link resolves, and every #anchor into a Markdown file
#     names one of its headings;
#   - no user document cites an issue number (the history is CHANGELOG.md's);
#   - every API path named in the documents is a route of api/api_route.c,
#     and docs/api.md names every route;
#   - every metric-like name (sharing its first two words with a metric or
#     timeline column of core/metric.c) is one of core/metric.c's names;
#   - every key of htatd's config file (daemon/htatd/htd_config.c) is in
#     docs/operations.md, and every "key = value" line of the documents is
#     such a key;
#   - every --flag written after "htat-sim COMMAND" or "htatd" is accepted
#     by the built program ($BUILD, default build; skipped when not built),
#     and every option of htatd --help and every htat-sim command is named;
#   - every 'docs/X.md "Section"' cited in the tree is text of docs/X.md;
#   - every hbe.X, cmc.X and mission.segments[i].X named is a field that
#     a private htatd serves in GET /api/v1/options (or its OpenAPI
#     document's mission segment);
#   - the README's htat-sim examples run (in a scratch directory);
#   - every "docs/design.md §N" cited in the tree is a section of
#     docs/design.md, and no file but CHANGELOG.md cites the DESIGN.md that
#     is not in the repository (files other branches are changing are
#     reported as TODO, not failed, until they are merged).
# Prints TAP.
set -u
cd "$(dirname "$0")/.." || exit 1
LC_ALL=C
export LC_ALL
BUILD=${BUILD:-build}
n=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
notok() { n=$((n + 1)); echo "not ok $n - $1"; }
check() { # check DESCRIPTION PROBLEMS: ok when PROBLEMS is empty
	if [ -z "$2" ]; then ok "$1"; else notok "$1: $(printf '%s\n' "$2" | head -20 | tr '\n' ';')"; fi
}
# the tracked files (or every file, outside a git checkout)
files() { git ls-files 2>/dev/null || find . -type f ! -path './.git/*' ! -path './build*' | sed 's|^\./||'; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

USER_DOCS="README.md $(ls docs/*.md) models/README.md models/activities/README.md"
ALL_DOCS="$USER_DOCS CHANGELOG.md"

for f in $ALL_DOCS; do
	[ -f "$f" ] || notok "$f exists"
done

lines=$(wc -l <README.md)
if [ "$lines" -le 250 ]; then ok "README.md has $lines lines (at most 250)"; else notok "README.md has $lines lines (at most 250)"; fi

# GitHub's anchor of a heading: lower case, punctuation but - and _ dropped,
# spaces to -.
slugs() {
	sed -n 's/^#\{1,6\} \{1,\}//p' "$1" | tr 'A-Z' 'a-z' | sed -e 's/[^a-z0-9 _-]//g' -e 's/ /-/g'
}

# --- links ---------------------------------------------------------------
bad=$(for f in $ALL_DOCS; do
	dir=$(dirname "$f")
	# [text](target) with a relative target
	grep -o '\](\([^)]*\))' "$f" | sed 's/^](\(.*\))$/\1/' | grep -vE '^(https?:|mailto:)' | while read -r t; do
		path=${t%%#*}
		anchor=
		case $t in *'#'*) anchor=${t#*#} ;; esac
		if [ -n "$path" ]; then target=$dir/$path; else target=$f; fi
		if [ ! -e "$target" ]; then
			echo "$f: $t (no file $target)"
		elif [ -n "$anchor" ] && [ "${target%.md}" != "$target" ] && ! slugs "$target" | grep -qxF "$anchor"; then
			echo "$f: $t (no heading #$anchor in $target)"
		fi
	done
done)
check "every relative link of the documents resolves, anchors included" "$bad"

# --- no history in user documents -----------------------------------------
bad=$(grep -nE '\b[Ii]ssues? #?[0-9]+\b' $USER_DOCS)
check "no user document cites an issue number" "$bad"

# --- routes --------------------------------------------------------------
sed -n 's/^[[:space:]]*{"\([A-Z]*\)", "\([^"]*\)",.*/\1 \2/p' api/api_route.c >"$tmp/routes"
if [ "$(wc -l <"$tmp/routes")" -lt 20 ]; then
	notok "api/api_route.c's route table is read ($(wc -l <"$tmp/routes") routes)"
fi
# a route's pattern as an extended regex: {id} and {name} are one segment
awk '{ p = $2; gsub(/\./, "\\.", p); gsub(/\{[a-z]+\}/, "[^/]+", p); print "^" p "$" }' "$tmp/routes" >"$tmp/route.re"
bad=$(grep -onE '(^|[^A-Za-z0-9_./-])/(api/v1|healthz|metrics)[A-Za-z0-9_./{}$-]*' $USER_DOCS | while IFS=: read -r f l p; do
	p=/${p#*/}
	p=${p%%\?*}
	p=$(printf '%s' "$p" | sed 's/[.,]*$//')
	case $p in /metrics/* | /api/v1 | /api/v1/) continue ;; esac
	printf '%s\n' "$p" | grep -qEf "$tmp/route.re" || echo "$f:$l: $p"
done)
check "every API path named in the documents is a route of api/api_route.c" "$bad"
bad=$(while read -r m p; do
	tail=${p#/api/v1/simulations}
	last=${p##*/}
	if grep -qF "$p" docs/api.md; then continue; fi
	if [ "$tail" != "$p" ] && grep -qF -e "…$tail" -e "…/$last\`" docs/api.md; then continue; fi
	if grep -qF "\`${p#/api/v1}\`" docs/api.md; then continue; fi
	echo "$m $p"
done <"$tmp/routes" | grep -v ' /static/vendor/')
check "docs/api.md names every route of api/api_route.c (the page's vendored Chart.js aside)" "$bad"

# --- metrics -------------------------------------------------------------
{
	sed -n 's/^[[:space:]]*{"\([A-Za-z0-9_]*\)", "[^"]*", ".*/\1/p' core/metric.c
	# the thresholds' names in GET /api/v1/options
	grep -o '"[a-z_]*_max[a-z_]*"' daemon/htatd/htd_models.c | tr -d '"'
} | sort -u >"$tmp/metrics"
if grep -qx t1c7_impulse_Ns "$tmp/metrics" && grep -qx cumulative_t1c7_impulse_Ns "$tmp/metrics"; then
	ok "core/metric.c's metrics and timeline columns are read ($(wc -l <"$tmp/metrics") names)"
else
	notok "core/metric.c's metrics and timeline columns are read"
fi
# the first two words of every name
sed -n 's/^\([a-z0-9]*_[a-z0-9]*\).*/\1/p' "$tmp/metrics" | sort -u >"$tmp/prefixes"
bad=$(grep -onwE '[a-z][a-z0-9]*_[a-z0-9]+(_[A-Za-z0-9]+)*' $USER_DOCS | while IFS=: read -r f l w; do
	pre=$(printf '%s' "$w" | sed -n 's/^\([a-z0-9]*_[a-z0-9]*\).*/\1/p')
	grep -qxF "$pre" "$tmp/prefixes" || continue
	grep -qxF "$w" "$tmp/metrics" || echo "$f:$l: $w"
done | sort -u)
# a metric name's own first words, as words of prose, are not names
bad=$(printf '%s\n' "$bad" | grep -vE ': (time_to|t1c7_impulse|extension_effort|flexion_effort)$' | grep .)
check "every metric-like name in the documents is a metric or timeline column of core/metric.c" "$bad"

# --- htatd's config keys ---------------------------------------------------
{
	sed -n 's/^[[:space:]]*KEY("\([a-z0-9_]*\)",.*/\1/p' daemon/htatd/htd_config.c
	grep -o 'strcmp(key, "[a-z0-9_]*")' daemon/htatd/htd_config.c | sed 's/.*"\(.*\)")/\1/'
} | sort -u >"$tmp/keys"
if [ "$(wc -l <"$tmp/keys")" -lt 20 ]; then
	notok "daemon/htatd/htd_config.c's keys are read ($(wc -l <"$tmp/keys"))"
fi
bad=$(while read -r k; do grep -qw -- "$k" docs/operations.md || echo "$k"; done <"$tmp/keys")
check "docs/operations.md names every key of htatd's config file" "$bad"
bad=$(grep -onE '^`?[a-z][a-z0-9_]* = ' docs/operations.md | sed 's/^/docs\/operations.md:/' | while IFS=: read -r f l k; do
	k=$(printf '%s' "$k" | tr -d '`= ')
	grep -qxF "$k" "$tmp/keys" || echo "$f:$l: $k"
done)
check "every 'key = value' line of docs/operations.md is a key of htatd's config file" "$bad"

# --- command-line flags ----------------------------------------------------
# Every "htat-sim COMMAND --flag..." and "htatd --flag..." in the documents,
# up to the end of the code span or line, a pipe or a comment.
awk '
	/^```/ { code = !code; next }
	{
		if (code) { segs[1] = $0; ns = 1; sub(/[[:space:]]#.*/, "", segs[1]) }
		else { ns = 0; s = $0; while (match(s, /`[^`]*`/)) { segs[++ns] = substr(s, RSTART + 1, RLENGTH - 2); s = substr(s, RSTART + RLENGTH) } }
		for (i = 1; i <= ns; i++) {
			t = segs[i]
			while (match(t, /(htat-sim [a-z-]+|htatd)( [^|;&]*)?/)) {
				part = substr(t, RSTART, RLENGTH); t = substr(t, RSTART + RLENGTH)
				np = split(part, w, /[ \[\]=]+/)
				prog = w[1]; cmd = "-"; k = 2
				if (prog == "htat-sim") { cmd = w[2]; k = 3 }
				for (; k <= np; k++) {
					if (w[k] ~ /^(htat-sim|htatd|build\/.*)$/) break
					if (w[k] ~ /^--[a-z][a-z0-9-]*$/) print FILENAME ":" FNR " " prog " " cmd " " w[k]
				}
			}
		}
	}' $USER_DOCS | sort -u -k2 >"$tmp/flags"
if [ ! -x "$BUILD/htat-sim" ] || [ ! -x "$BUILD/htatd" ]; then
	ok "every flag in the documents is accepted # SKIP $BUILD/htat-sim or $BUILD/htatd not built"
else
	"$BUILD/htat-sim" --help 2>&1 | sed -n 's/^  \([a-z-]*\) .*/\1/p' >"$tmp/commands"
	nflags=$(wc -l <"$tmp/flags")
	# what both programs say of a flag they do not know (a known flag given
	# the value 1 may be refused for its value, which is not this check's)
	UNKNOWN='unknown option\|unknown or incomplete option\|unrecognized option'
	if ! "$BUILD/htat-sim" run --no-such-flag 1 2>&1 | grep -q "$UNKNOWN" ||
		! "$BUILD/htatd" --no-such-flag 1 2>&1 | grep -q "$UNKNOWN"; then
		bad="htat-sim and htatd no longer say 'unknown option' for --no-such-flag"
	fi
	bad=${bad:-}$(while read -r where prog cmd flag; do
		if [ "$prog" = htat-sim ]; then
			grep -qxF "$cmd" "$tmp/commands" || { echo "$where: htat-sim $cmd (no such command)"; continue; }
			"$BUILD/htat-sim" "$cmd" "$flag" 1 --help 2>&1 </dev/null | grep -q "$UNKNOWN" && echo "$where: htat-sim $cmd $flag"
		else
			"$BUILD/htatd" "$flag" 1 --help 2>&1 </dev/null | grep -q "$UNKNOWN" && echo "$where: htatd $flag"
		fi
	done <"$tmp/flags")
	if [ "$nflags" -lt 20 ]; then bad="only $nflags flags found${bad:+; $bad}"; fi
	check "every flag of htat-sim and htatd in the documents ($nflags) is accepted" "$bad"
	# and the other way: every option htatd --help lists is in docs/operations.md, every
	# htat-sim command in the documents
	bad=$("$BUILD/htatd" --help 2>&1 | grep -oE -- '--[a-z][a-z0-9-]*' | sort -u | while read -r f; do
		grep -qF -- "$f" docs/operations.md || echo "htatd $f"
	done
	while read -r c; do
		grep -qE "htat-sim $c( |\`|$)" $USER_DOCS || echo "htat-sim $c"
	done <"$tmp/commands")
	check "docs/operations.md names every option of htatd --help, the documents every htat-sim command" "$bad"
fi

# --- setup fields -------------------------------------------------------------
# Every hbe.X, cmc.X and mission.segments[i].X the documents name is a
# field of GET /api/v1/options (or a segment's key in the OpenAPI
# document's mission schema), asked of a private htatd.
if [ ! -x "$BUILD/htatd" ]; then
	ok "every setup field in the documents is the server's # SKIP $BUILD/htatd not built"
else
	mkdir -p "$tmp/htatd"
	"$BUILD/htatd" --state-dir "$tmp/htatd/state" --listen 127.0.0.1:0 --port-file "$tmp/htatd/port" \
		--models-dir models --static-dir static --workers 1 >"$tmp/htatd/log" 2>&1 &
	hpid=$!
	i=0
	while [ ! -s "$tmp/htatd/port" ] && [ "$i" -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
	U=http://127.0.0.1:$(cat "$tmp/htatd/port" 2>/dev/null)
	curl -sS "$U/api/v1/options" 2>/dev/null | jq -r '.fields | keys[]' >"$tmp/fields" 2>/dev/null
	curl -sS "$U/api/v1/openapi.json" 2>/dev/null |
		jq -r '[.. | objects | select(has("properties") and (.properties | has("segments")))][0].properties.segments.items.properties | keys[]' \
			>"$tmp/segkeys" 2>/dev/null
	kill "$hpid" 2>/dev/null
	wait "$hpid" 2>/dev/null
	if [ "$(wc -l <"$tmp/fields")" -lt 8 ] || [ "$(wc -l <"$tmp/segkeys")" -lt 2 ]; then
		notok "htatd served its options and OpenAPI document ($(wc -l <"$tmp/fields") fields, $(wc -l <"$tmp/segkeys") segment keys)"
	else
		bad=$(grep -onE '\b(hbe|cmc|mission)\.[a-z_][a-z0-9_]*(\[[a-z0-9]*\])?(\.[a-z_][a-z0-9_]*)*' $USER_DOCS | while IFS=: read -r f l w; do
			case $w in *.c | *.h | *.json | *.js | *.sh | *.mjs | *.cpp | *.md) continue ;; esac
			case $w in
			mission.segments*.*)
				k=${w##*.}
				grep -qxF "$k" "$tmp/segkeys" || echo "$f:$l: $w"
				;;
			mission.segments* | mission) ;;
			*) grep -qxF "$(printf '%s' "$w" | sed 's/\[[0-9]*\]$//')" "$tmp/fields" || echo "$f:$l: $w" ;;
			esac
		done)
		check "every hbe., cmc. and mission segment field in the documents is the server's" "$bad"
	fi
fi

# --- README's htat-sim examples run ---------------------------------------
# The block under "The same by htat-sim", in a scratch directory where
# build/ is $BUILD, setup.json is the design's example setup and
# my_motion.mot a copy of the walk.
if [ ! -x "$BUILD/htat-sim" ]; then
	ok "README's htat-sim examples run # SKIP $BUILD/htat-sim not built"
else
	ex=$tmp/ex
	mkdir -p "$ex"
	awk '/^## The same by htat-sim/ { on = 1; next } on && /^```/ { if (inb) exit; inb = 1; next } inb' README.md >"$ex/examples.sh"
	ln -s "$(cd "$BUILD" && pwd)" "$ex/build"
	cp models/activities/walk.sto "$ex/my_motion.mot"
	printf '%s\n' '{"sex": "female", "activity": "walk", "hbe": {"mass_kg": 2.0, "com_m": [0.04, 0.05, 0.0]},' \
		'"strength_percentile": 50, "fatigue": "moderate", "label": "ACH + PVS-14"}' >"$ex/setup.json"
	nex=$(grep -c '^build/htat-sim' "$ex/examples.sh")
	if [ "$nex" -ge 5 ] && (cd "$ex" && HTAT_MODELS="$OLDPWD/models" sh -e examples.sh >examples.out 2>&1) &&
		[ -s "$ex/run1/summary.json" ] && [ -s "$ex/run3/summary.json" ] && [ -s "$ex/model.osim" ]; then
		ok "README's $nex htat-sim examples run"
	else
		notok "README's $nex htat-sim examples run: $(tail -3 "$ex/examples.out" 2>/dev/null | tr '\n' ' ')"
	fi
fi

# --- the design's sections, and no DESIGN.md ---------------------------------
grep -o '^#\{2,3\} [0-9][0-9.]*' docs/design.md | sed 's/^#* //; s/\.$//' >"$tmp/sections"
bad=$(files | grep -v '^docs/design.md$' | xargs grep -onE 'docs/design\.md,? §[0-9][0-9.]*[0-9]' 2>/dev/null |
	sed 's/^\([^:]*:[0-9]*\):.*§/\1 /' | while read -r where s; do
	grep -qxF "$s" "$tmp/sections" || echo "$where: §$s"
done)
check "every docs/design.md section cited in the tree exists" "$bad"
# docs/X.md "Section" in a comment: the section's words are in docs/X.md
bad=$(files | xargs grep -onE 'docs/[a-z-]+\.md "[^"]+"' 2>/dev/null | while IFS=: read -r f l c; do
	d=${c%% *}
	q=$(printf '%s' "$c" | sed 's/^[^"]*"\(.*\)"$/\1/')
	grep -qF -- "$q" "$d" || echo "$f:$l: $d \"$q\""
done)
check "every 'docs/X.md \"section\"' cited in the tree names words of that document" "$bad"
# Files other branches are changing now: their citations are renamed when
# those branches are merged.
PENDING='core/fatigue.c
daemon/exec/ex.h
daemon/exec/ex_child.c
daemon/exec/ex_local.c
daemon/htat-sim/cmd_fatigue.c
daemon/htat-sim/cmd_run.c
daemon/queue/q.h
daemon/queue/q_json.c
daemon/queue/q_sql.c
tests/core/test_fatigue.c'
cites=$(files | grep -vx 'CHANGELOG.md' | grep -v '^tests/fuzz/corpus/' | xargs grep -lw 'DESIGN\.md' 2>/dev/null | grep -vx 'tests/docs.sh')
bad=$(printf '%s\n' "$cites" | grep . | grep -vxF "$PENDING")
pending=$(printf '%s\n' "$cites" | grep . | grep -xF "$PENDING")
check "no file cites DESIGN.md (not in the repository; docs/design.md is)" "$bad"
if [ -n "$pending" ]; then
	notok "DESIGN.md still cited in files other branches are changing: $(echo $pending) # TODO rename after their merge"
else
	ok "DESIGN.md is cited in none of the files other branches were changing"
fi
echo "1..$n"
