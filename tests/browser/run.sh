#!/bin/sh
# run.sh -- run the browser tests: Node's test runner (TAP) with
# playwright-core, locked in package-lock.json and installed here with
# `npm ci`, driving Debian's Chromium against a real htatd (lib.mjs).
# Without node, npm or chromium: one TAP skip that says why.
# Usage (from the repository root): sh tests/browser/run.sh BUILD_DIR
set -u
BUILD=${1:-build}
CHROMIUM=${CHROMIUM:-/usr/bin/chromium}
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
	echo "ok 1 - browser tests # SKIP node and npm are not installed"
	exit 0
fi
if [ ! -x "$CHROMIUM" ]; then
	echo "ok 1 - browser tests # SKIP $CHROMIUM is not installed (apt-get install chromium)"
	exit 0
fi
if [ ! -f tests/browser/node_modules/.package-lock.json ] ||
	[ tests/browser/package-lock.json -nt tests/browser/node_modules/.package-lock.json ]; then
	(cd tests/browser && npm ci --no-audit --no-fund --loglevel=error) >&2 || exit 1
fi
HTAT_BUILD="$BUILD" CHROMIUM="$CHROMIUM" exec node --test --test-concurrency=1 --test-reporter=tap tests/browser/*.test.mjs
