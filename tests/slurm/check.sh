#!/bin/sh
# check.sh -- run tests/daemon/test_wk_slurm against a real single-node
# Slurm cluster: start one in a temporary directory (cluster.sh), run the
# test binary with HTAT_SLURM_CONF and HTAT_SIM set, stop the cluster.
# Usage: sh tests/slurm/check.sh [BUILD_DIR]   (from the repository root)
# Exit status: the test's; 3 when Slurm cannot start here (the reason on
# stderr), so a caller can report a skip.
set -u
BUILD=${1:-build}
T=$(mktemp -d /tmp/htat-slurm.XXXXXX) || exit 1
sh tests/slurm/cluster.sh start "$T" >/dev/null
rc=$?
if [ $rc -ne 0 ]; then
	rm -rf "$T"
	exit $rc
fi
trap 'sh tests/slurm/cluster.sh stop "$T"; rm -rf "$T"' EXIT INT TERM
HTAT_SLURM_CONF=$T/slurm.conf HTAT_SIM=$BUILD/htat-sim CMOCKA_MESSAGE_OUTPUT=TAP "$BUILD/tests/daemon/test_wk_slurm"
