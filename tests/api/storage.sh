#!/bin/sh
# storage.sh -- htatd when its storage fails: the state directory full, or
# read-only.  htatd must answer writes with 503 and problem+json and log a
# clear line, keep answering reads, corrupt nothing, and recover once the
# storage takes writes again.
#
# The state directory is a small tmpfs (8 MiB) mounted by this test, so it
# needs root and mount(2).  As root, chmod does not stop writes; so:
#   - full: a filler file (dd until ENOSPC) takes the rest of the tmpfs;
#     SQLite then gets SQLITE_FULL (or IOERR with ENOSPC) on its next
#     commit;
#   - read-only while running: `mount -o remount,ro` is refused (EBUSY)
#     while htatd holds htatd.db open for writing -- the kernel never
#     turns a mount read-only under an open writable file -- so the live
#     case uses a tiny LD_PRELOAD shim (compiled here) that fails writes
#     to htatd.db* with EROFS while the file $T/ro exists, which is what a
#     read-only remount would give SQLite;
#   - read-only at start-up: htatd stopped, the tmpfs remounted ro, htatd
#     started: it must refuse with a clear message and leave the file
#     untouched; remounted rw it starts again.
# Also: a run that ends while the disk is full (its end cannot be
# recorded) is queued again once there is space, instead of staying
# "running" forever.
#
# Without root or mount(2), or without a C compiler for the shim, the
# affected cases are skipped (TAP SKIP, with the reason).
#
# Usage: HTAT_SIM=BUILD/htat-sim sh tests/api/storage.sh   (TAP)
. "$(dirname "$0")/lib-life.sh"
life_init

MNT=
st_cleanup() {
	_rc=${1:-$?}
	if [ -n "$PID" ]; then
		kill -9 "$PID" 2>/dev/null
		wait "$PID" 2>/dev/null
		PID=
	fi
	life_procs | while read -r _p _g _rest; do kill -9 "$_p" 2>/dev/null; done
	if [ -n "$MNT" ]; then
		umount "$MNT" 2>/dev/null || umount -l "$MNT" 2>/dev/null
		MNT=
	fi
	life_cleanup "$_rc"
}
trap st_cleanup EXIT
trap 'st_cleanup 130' INT
trap 'st_cleanup 143' TERM
# the tmpfs must be unmounted even when the reader of the output goes away
trap 'st_cleanup 129' HUP
trap 'st_cleanup 141' PIPE

# eq DESC GOT WANT
eq() {
	if [ "$2" = "$3" ]; then
		ok "$1"
	else
		nok "$1"
		diag "got '$2', want '$3'"
	fi
}

# problem DESC STATUS WORD: the last reply is STATUS, application/problem+json
# with that status, and its detail holds WORD
problem() {
	if [ "$CODE" = "$2" ] && [ "$CTYPE" = application/problem+json ] &&
		printf '%s' "$BODY" | jq -e --argjson s "$2" --arg w "$3" \
			'.status == $s and (.title | type) == "string" and (.detail | test($w))' >/dev/null 2>&1; then
		ok "$1"
	else
		nok "$1"
		diag "status $CODE, type '$CTYPE', body: $(printf '%s' "$BODY" | head -c 300)"
	fi
}

# ----------------------------------------------------------- the tmpfs ---
mkdir -p "$T/state"
if [ "$(id -u)" != 0 ]; then
	WHY="not root: mounting a small filesystem for the state directory needs root"
elif ! mount -t tmpfs -o size=8m,mode=0750 htat-storage-test "$T/state" 2>"$T/mount.err"; then
	WHY="mount -t tmpfs failed here ($(head -n 1 "$T/mount.err")); SQLite's own limits (max_page_count) cannot be set from outside htatd"
else
	MNT=$T/state
	WHY=
fi
if [ -n "$WHY" ]; then
	for c in "full disk: POST answers 503" "full disk: recovers" "read-only: POST answers 503" \
		"read-only: recovers" "read-only at start-up"; do
		TAP_N=$((TAP_N + 1))
		echo "ok $TAP_N - $c # SKIP $WHY"
	done
	life_done
fi
ok "a tmpfs of 8 MiB holds the state directory"

# ------------------------------------------------ the read-only shim ---
cat >"$T/rofault.c" <<'EOF'
/* rofault.c -- LD_PRELOAD shim of storage.sh: while the file named by
 * $HTAT_RO_TRIGGER exists, the state directory looks like a read-only
 * mount: writes to htatd.db* fail with EROFS, and so does
 * access($HTAT_RO_DIR, W_OK). */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <unistd.h>

#define REAL(name)                                                                                                     \
	static __typeof__(name) *real_;                                                                                \
	if (!real_)                                                                                                    \
	real_ = (__typeof__(name) *)dlsym(RTLD_NEXT, #name)

static int on(void)
{
	static __typeof__(access) *acc;
	if (!acc)
		acc = (__typeof__(access) *)dlsym(RTLD_NEXT, "access");
	const char *t = getenv("HTAT_RO_TRIGGER");
	int e = errno, r = t && acc(t, F_OK) == 0;
	errno = e;
	return r;
}

static int refused(int fd)
{
	if (!on())
		return 0;
	char l[64], p[4096];
	snprintf(l, sizeof l, "/proc/self/fd/%d", fd);
	ssize_t n = readlink(l, p, sizeof p - 1);
	if (n <= 0 || (p[n] = '\0', !strstr(p, "/htatd.db")))
		return 0;
	errno = EROFS;
	return 1;
}

int access(const char *path, int mode)
{
	REAL(access);
	const char *d = getenv("HTAT_RO_DIR");
	if ((mode & W_OK) && d && strcmp(path, d) == 0 && on()) {
		errno = EROFS;
		return -1;
	}
	return real_(path, mode);
}
ssize_t write(int fd, const void *b, size_t n)
{
	REAL(write);
	return refused(fd) ? -1 : real_(fd, b, n);
}
ssize_t pwrite(int fd, const void *b, size_t n, off_t o)
{
	REAL(pwrite);
	return refused(fd) ? -1 : real_(fd, b, n, o);
}
ssize_t pwrite64(int fd, const void *b, size_t n, off64_t o)
{
	REAL(pwrite64);
	return refused(fd) ? -1 : real_(fd, b, n, o);
}
int ftruncate(int fd, off_t o)
{
	REAL(ftruncate);
	return refused(fd) ? -1 : real_(fd, o);
}
int ftruncate64(int fd, off64_t o)
{
	REAL(ftruncate64);
	return refused(fd) ? -1 : real_(fd, o);
}
EOF
SHIM=
SHIM_WHY=
case ${HTAT_SANITIZE:-} in
*address* | 1)
	# an ASan htatd refuses to start with a library preloaded ahead of
	# ASan's runtime ("ASan runtime does not come first")
	SHIM_WHY="AddressSanitizer build (HTAT_SANITIZE=$HTAT_SANITIZE): the LD_PRELOAD shim cannot be loaded ahead of ASan's runtime"
	;;
esac
if [ -z "$SHIM_WHY" ] && command -v "${CC:-cc}" >/dev/null 2>&1 &&
	"${CC:-cc}" -shared -fPIC -O1 -o "$T/rofault.so" "$T/rofault.c" -ldl 2>"$T/cc.err"; then
	SHIM=$T/rofault.so
fi
[ -n "$SHIM" ] || [ -n "$SHIM_WHY" ] || SHIM_WHY="no C compiler for the LD_PRELOAD shim ($(head -n 1 "$T/cc.err" 2>/dev/null))"

# a wrapper that waits (for a run that ends while the disk is full), unless $T/nodelay
life_wrapper || { nok "the simulator wrapper"; life_done; }
touch "$T/nodelay"
HTAT_TEST_DELAY=30
HTAT_RO_TRIGGER=$T/ro
HTAT_RO_DIR=$T/state
export HTAT_TEST_DELAY HTAT_RO_TRIGGER HTAT_RO_DIR

start() {
	if [ -n "$SHIM" ]; then
		LD_PRELOAD=$SHIM life_start --workers 1 --sim "$T/sim-wrap"
	else
		life_start --workers 1 --sim "$T/sim-wrap"
	fi
}
start || { nok "htatd starts on the tmpfs"; life_done; }
ok "htatd starts on the tmpfs"
submit && wait_state "$SID" done 20
eq "a first run is done" "$RSTATE" done
FIRST=$SID

fill() {
	dd if=/dev/zero of="$T/state/filler" bs=64k 2>/dev/null
	sync
}

# post_until_503: POST runs until one is refused (a write may still fit in
# pages SQLite already has); sets CODE, BODY, CTYPE; 0 when one got 503
post_until_503() {
	_i=0
	while [ $_i -lt 40 ]; do
		api POST /api/v1/simulations "$SETUP"
		[ "$CODE" = 503 ] && return 0
		[ "$CODE" = 201 ] || return 1
		_i=$((_i + 1))
	done
	return 1
}

# --------------------------------------------------------- disk full ---
fill
eq "the filler took the rest of the tmpfs" "$(df -P "$T/state" | awk 'NR == 2 { print $4 }')" 0
post_until_503
problem "full disk: POST /api/v1/simulations answers 503 problem+json" 503 "full"
api POST /api/v1/sweeps "{\"base\": $SETUP, \"vary\": {\"hbe.mass_kg\": [1, 2]}}"
problem "full disk: POST /api/v1/sweeps answers 503 problem+json" 503 "full"
checks "full disk: htatd logs a clear line (the request, 503, Q_EFULL)" \
	'grep -q "POST /api/v1/simulations: 503, storage unavailable (Q_EFULL)" "$T/htatd.log"'
get_run "$FIRST"
eq "full disk: GET of a run still works" "$CODE $RSTATE" "200 done"
api GET "/api/v1/simulations?limit=10"
eq "full disk: GET of the list still works" "$CODE" 200
api GET "/api/v1/simulations/$FIRST/series.csv"
eq "full disk: GET of a series still works" "$CODE" 200
health
eq "full disk: /healthz still answers 200" "$CODE" 200
eq "full disk: integrity_check is ok" "$(db 'PRAGMA integrity_check')" ok
rm -f "$T/state/filler"
if submit && wait_state "$SID" done 20; then ok "full disk: space back, a new run is accepted and done"; else nok "full disk: space back, a new run is accepted and done ($CODE $RSTATE)"; fi

# a run that ends while the disk is full
rm -f "$T/nodelay"
submit
HELD=$SID
wait_state "$HELD" running 10
fill
release 1
n=0
while ! grep -q "run $HELD: cannot record its end" "$T/htatd.log" && [ $n -lt 100 ]; do
	sleep 0.1
	n=$((n + 1))
done
checks "full disk: the end of a run cannot be recorded (logged)" 'grep -q "run $HELD: cannot record its end" "$T/htatd.log"'
touch "$T/nodelay"
rm -f "$T/state/filler"
wait_state "$HELD" done 20
eq "full disk: once there is space, that run is queued again and done (not left running)" "$RSTATE" done
eq "full disk: integrity_check is ok after" "$(db 'PRAGMA integrity_check')" ok

# --------------------------------------------------- read-only (live) ---
if [ -z "$SHIM" ]; then
	for c in "read-only: POST answers 503" "read-only: recovers"; do
		TAP_N=$((TAP_N + 1))
		echo "ok $TAP_N - $c # SKIP $SHIM_WHY"
	done
else
	if mount -o remount,ro "$MNT" 2>/dev/null; then
		diag "remount,ro worked under a running htatd (not expected); back to rw"
		mount -o remount,rw "$MNT"
	else
		diag "remount,ro refused while htatd has htatd.db open for writing (EBUSY): the shim stands in for it"
	fi
	touch "$T/ro"
	post_until_503
	problem "read-only: POST /api/v1/simulations answers 503 problem+json" 503 "read-only"
	checks "read-only: htatd logs a clear line (the request, 503, Q_EREADONLY)" \
		'grep -q "POST /api/v1/simulations: 503, storage unavailable (Q_EREADONLY)" "$T/htatd.log"'
	get_run "$FIRST"
	eq "read-only: GET of a run still works" "$CODE $RSTATE" "200 done"
	api GET /api/v1/simulations
	eq "read-only: GET of the list still works" "$CODE" 200
	api POST "/api/v1/simulations/$FIRST/retry"
	eq "read-only: a retry of a done run is still a 409 (no write needed)" "$CODE" 409
	rm -f "$T/ro"
	if submit && wait_state "$SID" done 20; then ok "read-only: writable again, a new run is accepted and done"; else nok "read-only: writable again, a new run is accepted and done ($CODE $RSTATE)"; fi
fi
DONE_BEFORE=$(db "SELECT count(*) FROM runs WHERE state = 'done'")

# ---------------------------------------------- read-only at start-up ---
checks "htatd stops cleanly" life_stop
SUM=$(cat "$T/state/htatd.db" | cksum)
if mount -o remount,ro "$MNT" 2>"$T/mount.err"; then
	life_start --workers 1 --sim "$T/sim-wrap"
	if wait_exit "$PID" 10 2>/dev/null || ! pid_alive "$PID"; then
		[ -n "$PID" ] && wait "$PID" 2>/dev/null
		PID=
		ok "read-only at start-up: htatd refuses to start (exit ${EXIT_RC:-?})"
	else
		nok "read-only at start-up: htatd refuses to start (it is running)"
		kill -9 "$PID"
		wait "$PID" 2>/dev/null
		PID=
	fi
	diag "its message: $(grep -i 'database' "$T/htatd.log" | tail -n 1)"
	checks "read-only at start-up: the message says so (not writable)" \
		'tail -n 3 "$T/htatd.log" | grep -qi "read-only\|readonly\|not writable"'
	eq "read-only at start-up: the database file is untouched" "$(cat "$T/state/htatd.db" | cksum)" "$SUM"
	mount -o remount,rw "$MNT"
	if start && submit && wait_state "$SID" done 20; then ok "read-only at start-up: remounted rw, htatd starts and runs"; else nok "read-only at start-up: remounted rw, htatd starts and runs"; fi
else
	TAP_N=$((TAP_N + 1))
	echo "ok $TAP_N - read-only at start-up # SKIP remount,ro failed: $(head -n 1 "$T/mount.err")"
	start
fi

# ------------------------------------------------------ nothing lost ---
eq "every run accepted is done, none failed or left running" \
	"$(db "SELECT count(*) FROM runs WHERE state != 'done'")" 0
checks "no run was lost (done count grew by the last run)" \
	'[ "$(db "SELECT count(*) FROM runs WHERE state = '"'done'"'")" -gt "$DONE_BEFORE" ]'
eq "integrity_check is ok at the end" "$(db 'PRAGMA integrity_check')" ok
eq "foreign_key_check is empty at the end" "$(db 'PRAGMA foreign_key_check')" ""
checks "htatd stops cleanly at the end" life_stop
life_done
