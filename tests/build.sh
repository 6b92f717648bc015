#!/bin/sh
# build.sh -- the build says what it needs and keeps builds apart.  TAP.
#   1. with no library visible to pkg-config, `make pkgs` (which every
#      object waits for) fails naming the Debian packages and scripts/deps.sh;
#   2. on this machine `make pkgs` passes;
#   3. SANITIZE=... builds into build-san/ unless BUILD= says otherwise,
#      and BUILD= still wins (.ci/run passes BUILD=build-san);
#   4. tests/run.sh runs suites in parallel and keeps the summary line;
#   5. a skip "TOOL is not installed" fails where TOOL is on the PATH.
# Usage: tests/build.sh (from anywhere)
set -u
cd "$(dirname "$0")/.." || exit 1
n=0
failed=0
t() { # t NAME STATUS [DETAIL]
	n=$((n + 1))
	if [ "$2" -eq 0 ]; then echo "ok $n - $1"; else
		echo "not ok $n - $1"
		[ -n "${3:-}" ] && printf '%s\n' "$3" | sed 's/^/# /'
		failed=1
	fi
}
M="env -u BUILD -u SANITIZE -u MAKEFLAGS -u MFLAGS -u MAKELEVEL make --no-print-directory -s" # the defaults, not tests/run.sh's BUILD

out=$(PKG_CONFIG_LIBDIR=/nonexistent PKG_CONFIG_PATH= $M pkgs 2>&1)
rc=$?
ok=1
[ "$rc" -ne 0 ] && printf '%s' "$out" | grep -q 'libsimbody-dev' &&
	printf '%s' "$out" | grep -q 'libjansson-dev' && printf '%s' "$out" | grep -q 'scripts/deps.sh' && ok=0
t "a missing library names its Debian package and scripts/deps.sh" $ok "$out"

out=$($M pkgs 2>&1)
t "make pkgs passes where the packages are installed" $? "$out"

b=$($M print-build)
s=$($M SANITIZE=address,undefined print-build)
e=$($M SANITIZE=address,undefined BUILD=build-x print-build)
ok=1
[ "$b" = build ] && [ "$s" = build-san ] && [ "$e" = build-x ] && ok=0
t "SANITIZE builds into build-san/ by default, BUILD= overrides (got $b, $s, $e)" $ok

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/tests/api" "$tmp/tests/fuzz" "$tmp/b/tests/core"
cp tests/run.sh "$tmp/tests/"
printf 'sleep 2; echo "ok 1 - a"; echo "ok 2 - b # SKIP why"\n' >"$tmp/tests/a.sh"
printf 'sleep 2; echo "ok 1 - c"; echo "not ok 2 - d"\n' >"$tmp/tests/api/b.sh"
printf 'echo "ok 1 - f"\n' >"$tmp/tests/fuzz/run.sh"
printf '#!/bin/sh\nsleep 2; echo "ok 1 - x"\n' >"$tmp/b/tests/core/test_x"
chmod +x "$tmp/b/tests/core/test_x"
start=$(date +%s)
out=$(cd "$tmp" && HTAT_TEST_JOBS=3 sh tests/run.sh b)
rc=$?
el=$(($(date +%s) - start))
last=$(printf '%s\n' "$out" | tail -n 1)
ok=1
[ "$rc" -ne 0 ] && [ "$last" = "4 passed, 1 failed, 1 skipped" ] && [ "$el" -lt 5 ] &&
	printf '%s\n' "$out" | grep -A2 '^FAIL tests/api/b.sh' | grep -q '^    not ok 2 - d' && ok=0
t "tests/run.sh: 3 suites at once (${el}s), each one's lines together, the summary line" $ok "$out"

# a skip for want of a tool that is installed (sh is) fails its suite; one
# for a tool that is not stays a skip
rm -f "$tmp/tests/a.sh" "$tmp/tests/api/b.sh" "$tmp/b/tests/.times"
printf 'echo "ok 1 - e # SKIP sh is not installed"\n' >"$tmp/tests/c.sh"
printf 'echo "ok 1 - g # SKIP no-such-tool-htat is not installed"\n' >"$tmp/tests/d.sh"
out=$(cd "$tmp" && HTAT_TEST_JOBS=2 sh tests/run.sh b)
rc=$?
last=$(printf '%s\n' "$out" | tail -n 1)
ok=1
[ "$rc" -ne 0 ] && [ "$last" = "2 passed, 1 failed, 2 skipped" ] &&
	printf '%s\n' "$out" | grep -A3 '^FAIL tests/c.sh' | grep -q 'skipped for want of sh, which is installed' && ok=0
t "tests/run.sh: a skip for a missing tool fails where the tool is installed" $ok "$out"

echo "1..$n"
exit $failed
