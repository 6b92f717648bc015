/*
 * test_wk.c -- the local executor (daemon/exec/ex_local.c, ex_child.c,
 * ex_outcome.c): a worker spawned into a clean process (cwd, fds, stdio,
 * signals, limits, process group, death with the parent), progress lines,
 * outcomes of every kind of end (ex_outcome_read), series.csv parsing and
 * removing a run directory; then the same through the executor interface
 * (ex.h): start, progress and end events, a stop that needs SIGKILL, the
 * CPU-time limit named as a timeout, and no re-attaching.  The workers are small /bin/sh scripts written here; one
 * test runs the real htat-sim when HTAT_SIM names it.  The test process is
 * a child subreaper so that it can reap the workers' orphans and see how
 * they died.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "slurp.h"
#include "summary_ok.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "ex_int.h"
#include "q.h"
#include "skip.h"

struct fx {
	char root[256]; /* the temporary directory of this run of the tests */
};

/* root/name into buf. */
static const char *at(const struct fx *fx, const char *name, char *buf)
{
	snprintf(buf, PATH_MAX, "%s/%s", fx->root, name);
	return buf;
}

/* Write text to path. */
static void put(const char *path, const char *text, size_t len)
{
	FILE *f = fopen(path, "wb");
	assert_non_null(f);
	assert_int_equal(fwrite(text, 1, len, f), len);
	assert_int_equal(fclose(f), 0);
}

/* A fake worker: root/name.sh with body after "#!/bin/sh". */
static const char *script(const struct fx *fx, const char *name, const char *body, char *path)
{
	char file[64];
	snprintf(file, sizeof file, "%s.sh", name);
	for (char *c = file; *c; c++)
		if (*c == '/')
			*c = '_';
	at(fx, file, path);
	char text[8192];
	int n = snprintf(text, sizeof text, "#!/bin/sh\n%s\n", body);
	assert_true(n > 0 && (size_t)n < sizeof text);
	put(path, text, (size_t)n);
	assert_int_equal(chmod(path, 0755), 0);
	return path;
}

/* Spawn the script body as worker name in root/runs/name; spec may preset
 * limits and models_dir. */
static struct ex_worker *start(const struct fx *fx, const char *name, const char *body, struct ex_worker_spec *spec,
                               char *run_dir)
{
	char sim[PATH_MAX], rel[128];
	struct ex_worker_spec def = {0};
	if (spec == NULL)
		spec = &def;
	snprintf(rel, sizeof rel, "runs/%s", name);
	spec->sim_path = script(fx, name, body, sim);
	spec->run_dir = at(fx, rel, run_dir);
	if (spec->setup_json == NULL)
		spec->setup_json = "{}\n";
	char err[BASE_ERR_LEN] = "";
	struct ex_worker *w = NULL;
	int rc = ex_worker_spawn(spec, &w, err);
	if (rc != 0)
		print_error("ex_worker_spawn: %d %s\n", rc, err);
	assert_int_equal(rc, 0);
	assert_non_null(w);
	return w;
}

/* waitpid(pid, &st, 0), the status. */
static int reap(pid_t pid)
{
	int st;
	pid_t r;
	while ((r = waitpid(pid, &st, 0)) < 0 && errno == EINTR)
		;
	assert_int_equal(r, pid);
	return st;
}

/* Wait up to 10 s for pid (a child or an orphan we inherited) to end;
 * its status, or -1 if it is still alive (it is then killed). */
static int reap_within(pid_t pid)
{
	for (int i = 0; i < 1000; i++) {
		int st;
		pid_t r = waitpid(pid, &st, WNOHANG);
		if (r == pid)
			return st;
		assert_int_equal(r, 0);
		struct timespec ts = {0, 10 * 1000 * 1000};
		nanosleep(&ts, NULL);
	}
	kill(pid, SIGKILL);
	reap(pid);
	return -1;
}

/* One ex_worker_read_progress after waiting up to 10 s for the pipe to be
 * readable. */
static int next_progress(struct ex_worker *w, double *v)
{
	struct pollfd p = {ex_worker_progress_fd(w), POLLIN, 0};
	assert_true(p.fd >= 0);
	int n = poll(&p, 1, 10000);
	assert_int_equal(n, 1);
	return ex_worker_read_progress(w, v);
}

/* Read progress until end of file; the newest value (-1 when none came). */
static double drain(struct ex_worker *w)
{
	double last = -1, v;
	int rc;
	while ((rc = next_progress(w, &v)) != -1) {
		assert_true(rc == 0 || rc == 1);
		if (rc == 1)
			last = v;
	}
	assert_int_equal(ex_worker_progress_fd(w), -1);
	return last;
}

/* The error object's string member key ("" when absent). */
static const char *str(json_t *e, const char *key)
{
	const char *s = json_string_value(json_object_get(e, key));
	return s ? s : "";
}

static int group_setup(void **state)
{
	struct fx *fx = calloc(1, sizeof *fx);
	if (fx == NULL)
		return -1;
	const char *tmp = getenv("TMPDIR");
	snprintf(fx->root, sizeof fx->root, "%s/test_wk.XXXXXX", tmp && *tmp ? tmp : "/tmp");
	if (mkdtemp(fx->root) == NULL)
		return -1;
	/* Orphaned grandchildren of the workers come to us, so we can see how they ended. */
	if (prctl(PR_SET_CHILD_SUBREAPER, 1) != 0)
		return -1;
	/* the fake workers copy a summary with every metric (summary_ok.h) */
	char path[PATH_MAX];
	summary_put(at(fx, "summary-ok.json", path), summary_ok(12.5));
	setenv("HTAT_TEST_SUMMARY", path, 1);
	*state = fx;
	return 0;
}

static int group_teardown(void **state)
{
	struct fx *fx = *state;
	int rc = base_remove_dir(fx->root);
	free(fx);
	return rc;
}

/* A good run: arguments, cwd, setup.json, stdin, HTAT_MODELS, progress
 * with partial and malformed lines, results, outcome 0. */
static void test_spawn_progress_and_results(void **state)
{
	struct fx *fx = *state;
	const char *body =
	    "[ $# -eq 8 ] && [ \"$*\" = 'run --setup setup.json --out out --progress-fd 3 --series-bin' ] ||"
	    " { echo \"bad args: $*\" >&2; exit 9; }\n"
	    "grep -q '\"answer\": 42' setup.json || { echo 'bad setup' >&2; exit 8; }\n"
	    "[ ! -e out ] || { echo 'stale out/' >&2; exit 5; }\n"
	    "echo \"models=$HTAT_MODELS\"\n"
	    "echo \"cwd=$(pwd -P)\"\n"
	    "if read x; then echo 'stdin is not /dev/null' >&2; exit 7; fi\n"
	    "printf 'progress 0.25\\nprogr' >&3\n"
	    "i=0; while [ ! -e go ]; do sleep 0.02; i=$((i+1)); [ $i -lt 500 ] || exit 6; done\n"
	    "printf 'ess 0.5\\nnot progress\\nprogress 1.5\\nprogress -0.1\\nprogress 0.7x\\nprogress \\n' >&3\n"
	    "printf 'progress 0.75\\n' >&3\n"
	    "mkdir out\n"
	    "cp \"$HTAT_TEST_SUMMARY\" out/summary.json\n"
	    "printf 'time_s,a_rad,b_N\\n0,0.1,5\\n0.5,0.2,6\\n' > out/series.csv\n"
	    "echo 'a line on stderr' >&2\n"
	    "exit 0";
	char dir[PATH_MAX], path[PATH_MAX + 32];
	struct ex_worker_spec spec = {.run_id = 7, .setup_json = "{\"answer\": 42}\n", .models_dir = "/models/here"};
	/* an earlier attempt's results and logs */
	mkdir(at(fx, "runs", path), 0700);
	mkdir(at(fx, "runs/nested", path), 0700);
	mkdir(at(fx, "runs/nested/ok", path), 0700);
	assert_int_equal(mkdir(at(fx, "runs/nested/ok/out", path), 0700), 0);
	put(at(fx, "runs/nested/ok/out/summary.json", path), "{}", 2);
	put(at(fx, "runs/nested/ok/stderr.log", path), "old\n", 4);
	struct ex_worker *w = start(fx, "nested/ok", body, &spec, dir);
	assert_true(ex_worker_pid(w) > 0);
	assert_int_equal(ex_worker_run_id(w), 7);
	assert_string_equal(ex_worker_dir(w), dir);
	assert_true(ex_worker_progress_fd(w) >= 0);
	assert_true(fcntl(ex_worker_progress_fd(w), F_GETFL) & O_NONBLOCK);
	assert_true(fcntl(ex_worker_progress_fd(w), F_GETFD) & FD_CLOEXEC);

	struct stat st;
	assert_int_equal(stat(dir, &st), 0);
	assert_int_equal(st.st_mode & 0777, 0700);
	snprintf(path, sizeof path, "%s/setup.json", dir);
	char *setup = slurp(path);
	assert_non_null(setup);
	assert_string_equal(setup, "{\"answer\": 42}\n");
	free(setup);

	double v = -1;
	int rc;
	while ((rc = next_progress(w, &v)) == 0)
		;
	assert_int_equal(rc, 1);
	assert_true(v == 0.25);
	/* "progr" is pending; nothing new until the rest comes */
	assert_int_equal(ex_worker_read_progress(w, &v), 0);
	snprintf(path, sizeof path, "%s/go", dir);
	put(path, "", 0);
	double last = -1;
	while ((rc = next_progress(w, &v)) != -1) {
		if (rc == 1) {
			assert_true(v == 0.5 || v == 0.75);
			last = v;
		}
	}
	assert_true(last == 0.75);
	assert_int_equal(ex_worker_progress_fd(w), -1);
	assert_int_equal(ex_worker_read_progress(w, &v), -1);

	int status = reap(ex_worker_pid(w));
	assert_true(WIFEXITED(status));
	assert_int_equal(WEXITSTATUS(status), 0);
	json_t *summary = NULL, *error = NULL;
	struct q_series *series = NULL;
	assert_int_equal(ex_outcome_read(ex_worker_dir(w), status, &summary, &series, &error), 0);
	assert_null(error);
	assert_true(json_real_value(json_object_get(summary, "t1c7_impulse_Ns")) == 12.5);
	assert_int_equal(series->nchannels, 3);
	assert_int_equal(series->nrows, 2);
	assert_string_equal(series->ch[0].name, "time_s");
	assert_string_equal(series->ch[1].unit, "rad");
	assert_string_equal(series->ch[2].unit, "N");
	assert_true(series->ch[0].values[1] == 0.5 && series->ch[2].values[1] == 6);
	json_decref(summary);
	q_series_free(series);

	snprintf(path, sizeof path, "%s/stdout.log", dir);
	char *out = slurp(path);
	char real[PATH_MAX], want[PATH_MAX + 16];
	assert_non_null(realpath(dir, real));
	snprintf(want, sizeof want, "cwd=%s\n", real);
	assert_non_null(out);
	assert_non_null(strstr(out, "models=/models/here\n"));
	assert_non_null(strstr(out, want));
	free(out);
	snprintf(path, sizeof path, "%s/stderr.log", dir);
	out = slurp(path);
	assert_non_null(out);
	assert_string_equal(out, "a line on stderr\n");
	free(out);
	ex_worker_free(w);
	ex_worker_free(NULL);
}

/* Exit 1: nonzero_exit with the exit code, the last stderr line in the
 * message and the stderr tail. */
static void test_nonzero_exit(void **state)
{
	char dir[PATH_MAX];
	struct ex_worker *w =
	    start(*state, "exit1", "echo first >&2\necho 'htat-sim run: something broke' >&2\nexit 1", NULL, dir);
	assert_true(drain(w) < 0);
	int status = reap(ex_worker_pid(w));
	json_t *summary = NULL, *error = NULL;
	struct q_series *series = NULL;
	assert_int_equal(ex_outcome_read(ex_worker_dir(w), status, &summary, &series, &error), 1);
	assert_null(summary);
	assert_null(series);
	assert_string_equal(str(error, "reason"), "nonzero_exit");
	assert_int_equal(json_integer_value(json_object_get(error, "exit_code")), 1);
	assert_non_null(strstr(str(error, "message"), "status 1"));
	assert_non_null(strstr(str(error, "message"), "something broke"));
	assert_string_equal(str(error, "stderr_tail"), "first\nhtat-sim run: something broke\n");
	assert_null(json_object_get(error, "signal"));
	assert_null(json_object_get(error, "field"));
	json_decref(error);
	ex_worker_free(w);
}

/* Exit 2 with htat-sim's JSON line: the message is the detail, and the
 * field comes along. */
static void test_invalid_setup(void **state)
{
	char dir[PATH_MAX];
	struct ex_worker *w = start(*state, "exit2",
	                            "echo '{\"error\": \"invalid setup\", \"field\": \"hbe.mass_kg\", "
	                            "\"detail\": \"hbe.mass_kg: must be positive\"}' >&2\nexit 2",
	                            NULL, dir);
	drain(w);
	int status = reap(ex_worker_pid(w));
	json_t *summary = NULL, *error = NULL;
	struct q_series *series = NULL;
	assert_int_equal(ex_outcome_read(ex_worker_dir(w), status, &summary, &series, &error), 1);
	assert_string_equal(str(error, "reason"), "nonzero_exit");
	assert_int_equal(json_integer_value(json_object_get(error, "exit_code")), 2);
	assert_string_equal(str(error, "message"), "hbe.mass_kg: must be positive");
	assert_string_equal(str(error, "field"), "hbe.mass_kg");
	assert_non_null(strstr(str(error, "stderr_tail"), "invalid setup"));
	json_decref(error);
	ex_worker_free(w);
}

/* Killed by SIGSEGV: reason signal, its number and name. */
static void test_killed_by_signal(void **state)
{
	char dir[PATH_MAX];
	/* a run directory whose parents do not exist yet */
	struct ex_worker *w =
	    start(*state, "deep/er/segv", "echo dying >&2\nkill -SEGV $$\nsleep 5\nexit 0", NULL, dir);
	char deep[PATH_MAX];
	struct stat st;
	assert_int_equal(stat(at(*state, "runs/deep/er", deep), &st), 0);
	assert_true(S_ISDIR(st.st_mode) && (st.st_mode & 0777) == 0700);
	assert_int_equal(stat(dir, &st), 0);
	assert_true(S_ISDIR(st.st_mode) && (st.st_mode & 0777) == 0700);
	drain(w);
	int status = reap(ex_worker_pid(w));
	assert_true(WIFSIGNALED(status));
	assert_int_equal(WTERMSIG(status), SIGSEGV);
	json_t *summary = NULL, *error = NULL;
	struct q_series *series = NULL;
	assert_int_equal(ex_outcome_read(ex_worker_dir(w), status, &summary, &series, &error), 1);
	assert_string_equal(str(error, "reason"), "signal");
	assert_int_equal(json_integer_value(json_object_get(error, "signal")), SIGSEGV);
	assert_string_equal(str(error, "message"), "killed by signal 11 (SIGSEGV)");
	assert_null(json_object_get(error, "exit_code"));
	assert_string_equal(str(error, "stderr_tail"), "dying\n");
	json_decref(error);
	ex_worker_free(w);
}

/* SIGTERM to the group ends the worker and its grandchild, even though
 * htatd ignores and blocks SIGTERM itself (the child resets both). */
static void test_signal_group(void **state)
{
	struct sigaction ign = {.sa_handler = SIG_IGN}, old;
	sigemptyset(&ign.sa_mask);
	sigaction(SIGTERM, &ign, &old);
	sigset_t term, oldmask;
	sigemptyset(&term);
	sigaddset(&term, SIGTERM);
	sigprocmask(SIG_BLOCK, &term, &oldmask);

	char dir[PATH_MAX], path[PATH_MAX + 32];
	struct ex_worker *w = start(
	    *state, "group", "sleep 30 &\necho $! > grandchild.pid\necho progress 0.1 >&3\nwait\nexit 0", NULL, dir);
	double v;
	int rc;
	while ((rc = next_progress(w, &v)) == 0)
		;
	assert_int_equal(rc, 1);
	snprintf(path, sizeof path, "%s/grandchild.pid", dir);
	char *text = slurp(path);
	assert_non_null(text);
	pid_t g = (pid_t)atoi(text);
	free(text);
	assert_true(g > 0);
	assert_int_equal(getpgid(g), ex_worker_pid(w));
	assert_int_equal(getsid(ex_worker_pid(w)), ex_worker_pid(w));

	assert_int_equal(ex_worker_signal(w, SIGTERM), 0);
	int status = reap_within(ex_worker_pid(w));
	assert_true(status != -1 && WIFSIGNALED(status));
	assert_int_equal(WTERMSIG(status), SIGTERM);
	status = reap_within(g);
	assert_true(status != -1 && WIFSIGNALED(status));
	assert_int_equal(WTERMSIG(status), SIGTERM);
	assert_int_equal(ex_worker_signal(w, SIGTERM), -ESRCH);

	sigprocmask(SIG_SETMASK, &oldmask, NULL);
	sigaction(SIGTERM, &old, NULL);
	ex_worker_free(w);
}

/* One limit from /proc/PID/limits as "soft hard". */
static void limit_of(const char *limits, const char *name, char *out, size_t size)
{
	const char *p = strstr(limits, name);
	assert_non_null(p);
	char soft[32], hard[32];
	assert_int_equal(sscanf(p + strlen(name), "%31s %31s", soft, hard), 2);
	snprintf(out, size, "%s %s", soft, hard);
}

/* The rlimits of the spec, and no core files. */
static void test_limits(void **state)
{
	char dir[PATH_MAX], path[PATH_MAX + 32], got[80];
	struct ex_worker_spec spec = {.mem_limit = 1u << 30, .cpu_limit_s = 7, .file_limit = 65536};
	struct ex_worker *w = start(*state, "limits",
	                            "cat /proc/$$/limits > limits.txt\n"
	                            "head -c 100000 /dev/zero > big.bin\n"
	                            "echo \"head: $?\" >&2\nexit 0",
	                            &spec, dir);
	drain(w);
	int status = reap(ex_worker_pid(w));
	assert_true(WIFEXITED(status));
	snprintf(path, sizeof path, "%s/limits.txt", dir);
	char *limits = slurp(path);
	assert_non_null(limits);
	limit_of(limits, "Max cpu time", got, sizeof got);
	assert_string_equal(got, "7 8");
	limit_of(limits, "Max file size", got, sizeof got);
	assert_string_equal(got, "65536 65536");
	limit_of(limits, "Max address space", got, sizeof got);
	assert_string_equal(got, EX_LIMIT_AS ? "1073741824 1073741824" : "unlimited unlimited"); /* see ex_int.h */
	limit_of(limits, "Max core file size", got, sizeof got);
	assert_string_equal(got, "0 0");
	free(limits);
	/* head was stopped at the file size limit (SIGXFSZ) */
	struct stat st;
	snprintf(path, sizeof path, "%s/big.bin", dir);
	assert_int_equal(stat(path, &st), 0);
	assert_int_equal(st.st_size, 65536);
	snprintf(path, sizeof path, "%s/stderr.log", dir);
	char *log = slurp(path);
	assert_non_null(log);
	assert_null(strstr(log, "head: 0"));
	free(log);
	ex_worker_free(w);
}

/* A worker runs spec.nice nicer than its parent (capped at 19), so
 * simulations never keep htatd's loop from the CPU. */
static void test_nice(void **state)
{
	char dir[PATH_MAX], path[PATH_MAX + 32];
	struct ex_worker_spec spec = {.nice = 7};
	struct ex_worker *w = start(*state, "nice", "nice > nice.txt\nexit 0", &spec, dir);
	drain(w);
	int status = reap(ex_worker_pid(w));
	assert_true(WIFEXITED(status));
	assert_int_equal(WEXITSTATUS(status), 0);
	snprintf(path, sizeof path, "%s/nice.txt", dir);
	char *got = slurp(path);
	assert_non_null(got);
	errno = 0;
	int mine = getpriority(PRIO_PROCESS, 0);
	assert_int_equal(errno, 0);
	assert_int_equal(atoi(got), mine + 7 > 19 ? 19 : mine + 7);
	free(got);
	ex_worker_free(w);
}

/* The child has 0-2 on /dev/null and the logs, the progress pipe on 3
 * and nothing else; an fd the parent left without close-on-exec stays
 * behind. */
static void test_fds(void **state)
{
	int leak = open("/dev/null", O_RDONLY); /* no O_CLOEXEC on purpose */
	assert_true(leak >= 0);
	int high = fcntl(leak, F_DUPFD, 100);
	assert_true(high >= 100);
	char dir[PATH_MAX];
	struct ex_worker *w = start(*state, "fds", "ls -l /proc/self/fd\nexit 0", NULL, dir);
	struct stat pst;
	assert_int_equal(fstat(ex_worker_progress_fd(w), &pst), 0);
	drain(w);
	int status = reap(ex_worker_pid(w));
	assert_true(WIFEXITED(status) && WEXITSTATUS(status) == 0);
	close(leak);
	close(high);

	char path[PATH_MAX + 32], want[64];
	snprintf(path, sizeof path, "%s/stdout.log", dir);
	char *text = slurp(path);
	assert_non_null(text);
	int seen = 0;
	for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
		char *arrow = strstr(line, " -> ");
		if (arrow == NULL)
			continue;
		*arrow = '\0';
		const char *target = arrow + 4;
		const char *sp = strrchr(line, ' ');
		assert_non_null(sp);
		int fd = atoi(sp + 1);
		switch (fd) {
		case 0:
			assert_string_equal(target, "/dev/null");
			break;
		case 1:
			assert_non_null(strstr(target, "/stdout.log"));
			break;
		case 2:
			assert_non_null(strstr(target, "/stderr.log"));
			break;
		case 3:
			snprintf(want, sizeof want, "pipe:[%lu]", (unsigned long)pst.st_ino);
			assert_string_equal(target, want);
			break;
		default:
			/* only ls's own handle on /proc/self/fd */
			if (strncmp(target, "/proc/", 6) != 0)
				fail_msg("fd %d leaked into the worker: %s", fd, target);
			break;
		}
		seen |= fd < 4 ? 1 << fd : 0;
	}
	assert_int_equal(seen, 0xf);
	free(text);
	ex_worker_free(w);
}

/* A missing or non-executable worker fails synchronously, naming the path,
 * and leaves no zombie; so does a run directory that cannot be made. */
static void test_spawn_failures(void **state)
{
	struct fx *fx = *state;
	char sim[PATH_MAX], dir[PATH_MAX], err[BASE_ERR_LEN];
	struct ex_worker *w = (struct ex_worker *)&err; /* must be set to NULL */
	struct ex_worker_spec spec = {
	    .sim_path = at(fx, "no-such-sim", sim), .run_dir = at(fx, "runs/missing", dir), .setup_json = "{}"};
	assert_int_equal(ex_worker_spawn(&spec, &w, err), -ENOENT);
	assert_null(w);
	assert_non_null(strstr(err, sim));
	int st;
	assert_true(waitpid(-1, &st, WNOHANG) <= 0);

	put(sim, "#!/bin/sh\nexit 0\n", 17);
	assert_int_equal(chmod(sim, 0644), 0);
	assert_int_equal(ex_worker_spawn(&spec, &w, err), -EACCES); /* even root needs an x bit */
	assert_true(waitpid(-1, &st, WNOHANG) <= 0);

	/* the run directory under a regular file */
	char bad[PATH_MAX + 8];
	snprintf(bad, sizeof bad, "%s/sub", sim);
	spec.run_dir = bad;
	assert_int_equal(ex_worker_spawn(&spec, &w, err), -ENOTDIR);
	assert_non_null(strstr(err, bad));
	spec.run_dir = NULL;
	assert_int_equal(ex_worker_spawn(&spec, &w, err), -EINVAL);
}

/* A relative sim_path and run_dir are taken from the caller's cwd, and a
 * run that exits 0 without results is bad_results. */
static void test_relative_and_bad_results(void **state)
{
	struct fx *fx = *state;
	int here = open(".", O_RDONLY | O_DIRECTORY | O_CLOEXEC);
	assert_true(here >= 0);
	assert_int_equal(chdir(fx->root), 0);
	put("rel.sh", "#!/bin/sh\necho progress 1 >&3\nexit 0\n", 38);
	assert_int_equal(chmod("rel.sh", 0755), 0);
	struct ex_worker_spec spec = {.sim_path = "rel.sh", .run_dir = "runs/rel", .setup_json = "{}"};
	char err[BASE_ERR_LEN] = "";
	struct ex_worker *w = NULL;
	int rc = ex_worker_spawn(&spec, &w, err);
	if (rc != 0)
		print_error("%s\n", err);
	int status = rc == 0 ? (drain(w) == 1.0 ? reap(ex_worker_pid(w)) : -1) : -1;
	/* ex_worker_dir is relative to the root, so the outcome is read from there too */
	json_t *summary = NULL, *error = NULL;
	struct q_series *series = NULL;
	int orc = rc == 0 ? ex_outcome_read(ex_worker_dir(w), status, &summary, &series, &error) : -1;
	assert_int_equal(fchdir(here), 0);
	close(here);
	assert_int_equal(rc, 0);
	assert_true(WIFEXITED(status) && WEXITSTATUS(status) == 0);
	assert_int_equal(orc, 1);
	assert_string_equal(str(error, "reason"), "bad_results");
	assert_non_null(strstr(str(error, "message"), "summary.json"));
	assert_null(json_object_get(error, "stderr_tail")); /* stderr.log is empty */
	json_decref(error);
	ex_worker_free(w);
}

/* Malformed results are bad_results too, saying which file and where. */
static void test_bad_results(void **state)
{
	char dir[PATH_MAX];
	struct ex_worker *w = start(*state, "badjson",
	                            "mkdir out\necho '{oops' > out/summary.json\n"
	                            "printf 'time_s\\n0\\n' > out/series.csv\nexit 0",
	                            NULL, dir);
	drain(w);
	int status = reap(ex_worker_pid(w));
	json_t *summary = NULL, *error = NULL;
	struct q_series *series = NULL;
	assert_int_equal(ex_outcome_read(ex_worker_dir(w), status, &summary, &series, &error), 1);
	assert_string_equal(str(error, "reason"), "bad_results");
	assert_non_null(strstr(str(error, "message"), "summary.json"));
	json_decref(error);
	ex_worker_free(w);

	w = start(*state, "ragged",
	          "mkdir out\ncp \"$HTAT_TEST_SUMMARY\" out/summary.json\n"
	          "printf 'time_s,a_N\\n0,1\\n1\\n' > out/series.csv\nexit 0",
	          NULL, dir);
	drain(w);
	status = reap(ex_worker_pid(w));
	assert_int_equal(ex_outcome_read(ex_worker_dir(w), status, &summary, &series, &error), 1);
	assert_null(summary);
	assert_null(series);
	assert_string_equal(str(error, "reason"), "bad_results");
	assert_non_null(strstr(str(error, "message"), "series.csv"));
	assert_non_null(strstr(str(error, "message"), "line 3"));
	json_decref(error);
	ex_worker_free(w);
}

/* stderr_tail: the last 2048 bytes, cut at a character boundary, with an
 * invalid byte replaced by U+FFFD. */
static void test_stderr_tail_utf8(void **state)
{
	struct fx *fx = *state;
	/* "x", 3000 times "é" (2 bytes), 0xff, "END\n": 6006 bytes; the last
	 * 2048 start in the middle of an "é" */
	size_t n = 1 + 6000 + 1 + 4;
	char *text = malloc(n), path[PATH_MAX];
	assert_non_null(text);
	text[0] = 'x';
	for (int i = 0; i < 3000; i++)
		memcpy(text + 1 + 2 * i, "\xc3\xa9", 2);
	memcpy(text + 6001,
	       "\xff"
	       "END\n",
	       5);
	put(at(fx, "err.bin", path), text, n);
	free(text);
	char body[PATH_MAX + 32], dir[PATH_MAX];
	snprintf(body, sizeof body, "cat '%s' >&2\nexit 3", path);
	struct ex_worker *w = start(fx, "tail", body, NULL, dir);
	drain(w);
	int status = reap(ex_worker_pid(w));
	json_t *summary = NULL, *error = NULL;
	struct q_series *series = NULL;
	assert_int_equal(ex_outcome_read(ex_worker_dir(w), status, &summary, &series, &error), 1);
	const char *tail = str(error, "stderr_tail");
	/* 1021 "é", U+FFFD, "END\n" */
	char want[2042 + 3 + 4 + 1];
	for (int i = 0; i < 1021; i++)
		memcpy(want + 2 * i, "\xc3\xa9", 2);
	memcpy(want + 2042,
	       "\xef\xbf\xbd"
	       "END\n",
	       8);
	assert_string_equal(tail, want);
	/* the message quotes the last line, also valid */
	assert_non_null(strstr(str(error, "message"), "status 3"));
	json_decref(error);
	ex_worker_free(w);
}

/* A worker whose htatd is SIGKILLed dies too (PR_SET_PDEATHSIG). */
static void test_dies_with_parent(void **state)
{
	struct fx *fx = *state;
	char sim[PATH_MAX], dir[PATH_MAX];
	script(fx, "orphan", "exec sleep 30", sim);
	int p[2];
	assert_int_equal(pipe(p), 0);
	pid_t mid = fork();
	assert_true(mid >= 0);
	if (mid == 0) {
		/* a stand-in htatd */
		close(p[0]);
		struct ex_worker_spec spec = {.sim_path = sim, .run_dir = at(fx, "runs/orphan", dir), .setup_json = "{}"};
		struct ex_worker *w = NULL;
		pid_t pid = ex_worker_spawn(&spec, &w, NULL) == 0 ? ex_worker_pid(w) : -1;
		if (write(p[1], &pid, sizeof pid) != sizeof pid)
			_exit(1);
		sleep(30);
		_exit(0);
	}
	close(p[1]);
	pid_t worker = -1;
	assert_int_equal(read(p[0], &worker, sizeof worker), sizeof worker);
	close(p[0]);
	assert_true(worker > 0);
	assert_int_equal(kill(mid, SIGKILL), 0);
	reap(mid);
	int status = reap_within(worker); /* it is ours now: we are the subreaper */
	assert_true(status != -1 && WIFSIGNALED(status));
	assert_int_equal(WTERMSIG(status), SIGKILL);
}

/* Write text to root/series/name and load it. */
static int load(const struct fx *fx, const char *name, const char *text, struct q_series **s, char *err)
{
	char path[PATH_MAX], file[128];
	at(fx, "series", path);
	mkdir(path, 0700);
	snprintf(file, sizeof file, "series/%s", name);
	put(at(fx, file, path), text, strlen(text));
	*s = NULL;
	return ex_series_load(path, s, err);
}

/* A good series.csv and the units of its columns. */
static void test_series_good(void **state)
{
	char err[BASE_ERR_LEN] = "";
	struct q_series *s;
	int rc = load(*state, "good.csv",
	              "time_s,neck_rad,neck_deg,c7_Fx_ground_N,c7_Mx_child_Nm,hbe_moment_Ncm,m_activation,m_MA,m_MF,"
	              "plain,a_b_s,x_Nmm\n"
	              "0,1,2,3,4,5,6,7,8,9,10,11\n"
	              "0.01,-1e-3,2.5E2,-0,4,5,6,7,8,9,10,11\r\n"
	              "0.02,1,2,3,4,5,6,7,8,9,10,11",
	              &s, err);
	if (rc != 0)
		print_error("%s\n", err);
	assert_int_equal(rc, 0);
	assert_int_equal(s->nchannels, 12);
	assert_int_equal(s->nrows, 3);
	static const char *const units[] = {"s", "rad", "deg", "N", "N m", "N cm", "1", "1", "1", "1", "s", "1"};
	for (int c = 0; c < 12; c++)
		assert_string_equal(s->ch[c].unit, units[c]);
	assert_string_equal(s->ch[3].name, "c7_Fx_ground_N");
	assert_string_equal(s->ch[11].name, "x_Nmm");
	assert_true(s->ch[0].values[1] == 0.01);
	assert_true(s->ch[1].values[1] == -1e-3);
	assert_true(s->ch[2].values[1] == 250);
	assert_true(s->ch[0].values[2] == 0.02 && s->ch[11].values[2] == 11);
	q_series_free(s);

	/* a header alone is an empty series */
	assert_int_equal(load(*state, "empty.csv", "time_s,a_N\n", &s, err), 0);
	assert_int_equal(s->nchannels, 2);
	assert_int_equal(s->nrows, 0);
	q_series_free(s);
}

/* Rows with too few or too many columns. */
static void test_series_ragged(void **state)
{
	char err[BASE_ERR_LEN] = "";
	struct q_series *s;
	assert_int_equal(load(*state, "short.csv", "time_s,a_N\n0,1\n0.1\n", &s, err), -EINVAL);
	assert_null(s);
	assert_non_null(strstr(err, "line 3"));
	assert_int_equal(load(*state, "long.csv", "time_s,a_N\n0,1,2\n", &s, err), -EINVAL);
	assert_non_null(strstr(err, "line 2"));
	assert_int_equal(load(*state, "blank.csv", "time_s,a_N\n0,1\n\n0.2,3\n", &s, err), -EINVAL);
	assert_non_null(strstr(err, "line 3"));
}

/* Fields that are not finite numbers. */
static void test_series_bad_number(void **state)
{
	char err[BASE_ERR_LEN] = "";
	struct q_series *s;
	static const char *const bad[] = {"abc", "1.5x", "", " 1", "nan", "inf", "1e999"};
	for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
		char text[128];
		snprintf(text, sizeof text, "time_s,a_N,b_N\n0,1,2\n0.1,%s,2\n", bad[i]);
		assert_int_equal(load(*state, "bad.csv", text, &s, err), -EINVAL);
		assert_null(s);
		assert_non_null(strstr(err, "line 3, column 2"));
	}
}

/* Headers that are empty, have an empty name or do not start with
 * time_s; and a file that is not there. */
static void test_series_bad_header(void **state)
{
	char err[BASE_ERR_LEN] = "";
	struct q_series *s;
	assert_int_equal(load(*state, "h0.csv", "", &s, err), -EINVAL);
	assert_non_null(strstr(err, "line 1"));
	assert_int_equal(load(*state, "h1.csv", "\n0\n", &s, err), -EINVAL);
	assert_non_null(strstr(err, "empty header"));
	assert_int_equal(load(*state, "h2.csv", "time_s,,b_N\n0,1,2\n", &s, err), -EINVAL);
	assert_non_null(strstr(err, "line 1, column 2"));
	assert_int_equal(load(*state, "h3.csv", "t,a_N\n0,1\n", &s, err), -EINVAL);
	assert_non_null(strstr(err, "line 1, column 1"));
	assert_non_null(strstr(err, "time_s"));
	assert_int_equal(ex_series_load("/nonexistent/series.csv", &s, err), -EIO);
	assert_null(s);
	assert_non_null(strstr(err, "/nonexistent/series.csv"));
}

/* Removal takes everything below, links but never what they point to,
 * and unreadable directories. */
static void test_remove_dir(void **state)
{
	struct fx *fx = *state;
	char d[PATH_MAX], p[PATH_MAX], keep[PATH_MAX];
	assert_int_equal(mkdir(at(fx, "keep", keep), 0700), 0);
	put(at(fx, "keep/precious", p), "x", 1);
	assert_int_equal(mkdir(at(fx, "rm", d), 0700), 0);
	assert_int_equal(mkdir(at(fx, "rm/a", p), 0700), 0);
	assert_int_equal(mkdir(at(fx, "rm/a/b", p), 0700), 0);
	put(at(fx, "rm/a/b/file", p), "y", 1);
	assert_int_equal(symlink(keep, at(fx, "rm/dirlink", p)), 0);
	assert_int_equal(symlink(at(fx, "keep/precious", keep), at(fx, "rm/a/filelink", p)), 0);
	assert_int_equal(mkdir(at(fx, "rm/locked", p), 0700), 0);
	put(at(fx, "rm/locked/inside", p), "z", 1);
	assert_int_equal(chmod(at(fx, "rm/locked", p), 0), 0);

	assert_int_equal(base_remove_dir(d), 0);
	struct stat st;
	assert_int_equal(lstat(d, &st), -1);
	assert_int_equal(errno, ENOENT);
	assert_int_equal(stat(at(fx, "keep/precious", p), &st), 0);
	assert_int_equal(base_remove_dir(d), -ENOENT);
	assert_int_equal(base_remove_dir(""), -EINVAL);
}

/* The real htat-sim: a good run gives a summary and a series; an invalid
 * setup gives the field. */
static void test_real_sim(void **state)
{
	struct fx *fx = *state;
	const char *sim = getenv("HTAT_SIM");
	char dir[PATH_MAX], err[BASE_ERR_LEN] = "";
	struct ex_worker_spec spec = {.run_id = 1,
	                       .sim_path = sim,
	                       .run_dir = at(fx, "runs/real", dir),
	                       .setup_json =
	                           "{\"sex\":\"female\",\"activity\":\"prone\",\"hbe\":{\"mass_kg\":1,"
	                           "\"com_m\":[0.02,0.05,0]},\"strength_percentile\":50,\"fatigue\":\"none\"}",
	                       .cpu_limit_s = 300};
	struct ex_worker *w = NULL;
	int rc = ex_worker_spawn(&spec, &w, err);
	if (rc != 0)
		print_error("%s\n", err);
	assert_int_equal(rc, 0);
	assert_true(drain(w) == 1.0);
	int status = reap(ex_worker_pid(w));
	json_t *summary = NULL, *error = NULL;
	struct q_series *series = NULL;
	rc = ex_outcome_read(ex_worker_dir(w), status, &summary, &series, &error);
	if (rc != 0)
		print_error("%s\n", error ? json_dumps(error, 0) : "?");
	assert_int_equal(rc, 0);
	assert_true(json_number_value(json_object_get(summary, "t1c7_impulse_Ns")) > 0);
	assert_true(series->nchannels > 1 && series->nrows > 1);
	assert_string_equal(series->ch[0].name, "time_s");
	assert_string_equal(series->ch[0].unit, "s");
	json_decref(summary);
	q_series_free(series);
	ex_worker_free(w);

	spec.run_dir = at(fx, "runs/real-invalid", dir);
	spec.setup_json = "{\"sex\":\"female\",\"activity\":\"prone\",\"hbe\":{\"mass_kg\":-1,"
	                  "\"com_m\":[0.02,0.05,0]},\"strength_percentile\":50,\"fatigue\":\"none\"}";
	assert_int_equal(ex_worker_spawn(&spec, &w, err), 0);
	drain(w);
	status = reap(ex_worker_pid(w));
	assert_int_equal(ex_outcome_read(ex_worker_dir(w), status, &summary, &series, &error), 1);
	assert_int_equal(json_integer_value(json_object_get(error, "exit_code")), 2);
	assert_string_equal(str(error, "field"), "hbe.mass_kg");
	assert_true(strlen(str(error, "message")) > 0);
	json_decref(error);
	ex_worker_free(w);
}

/* Seconds of the monotonic clock. */
static double mono(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* A local executor running the script body. */
static struct ex_executor *local_executor(const struct fx *fx, const char *name, const char *body,
                                          uint64_t cpu_limit_s)
{
	struct ex_config c = {.kind = "local"};
	script(fx, name, body, c.local.sim_path);
	snprintf(c.local.models_dir, sizeof c.local.models_dir, "/models/x");
	c.local.cpu_limit_s = cpu_limit_s;
	char err[BASE_ERR_LEN] = "";
	struct ex_executor *x = ex_new(&c, err);
	if (x == NULL)
		print_error("ex_new: %s\n", err);
	assert_non_null(x);
	return x;
}

/* The next event of x, polling r's descriptor between ex_poll calls, at
 * most 10 s. */
static void next_event(struct ex_executor *x, struct ex_run *r, struct ex_event *ev)
{
	double t0 = mono();
	while (ex_poll(x, mono(), ev) == 0) {
		struct pollfd p = {ex_run_fd(r), POLLIN, 0};
		poll(&p, 1, 20);
		if (mono() - t0 > 10)
			fail_msg("no event within 10 s");
	}
	assert_ptr_equal(ev->run, r);
}

/* Through ex.h: a good run's progress events and its end with results;
 * the handle's accessors; no re-attaching; an unknown kind. */
static void test_executor_local(void **state)
{
	struct fx *fx = *state;
	struct ex_executor *x = local_executor(fx, "ex-good",
	                                       "[ \"$HTAT_MODELS\" = /models/x ] || exit 4\n"
	                                       "echo 'progress 0.5' >&3\nsleep 0.2\necho 'progress 1' >&3\n"
	                                       "mkdir out\ncp \"$HTAT_TEST_SUMMARY\" out/summary.json\n"
	                                       "printf 'time_s,b_N\\n0,1\\n' > out/series.csv\nexit 0",
	                                       0);
	assert_int_equal(ex_detached(x), 0);
	char dir[PATH_MAX], err[BASE_ERR_LEN] = "", line[PATH_MAX + 128];
	ex_describe(x, "RUNS", line, sizeof line);
	assert_non_null(strstr(line, "local"));
	struct ex_run *r = NULL;
	int rc = ex_start(x, 11, at(fx, "runs/ex-good", dir), "{}", &r, err);
	if (rc != 0)
		print_error("%s\n", err);
	assert_int_equal(rc, 0);
	assert_int_equal(ex_run_id(r), 11);
	assert_true(ex_run_pid(r) > 0);
	assert_true(ex_run_fd(r) >= 0);
	assert_string_equal(ex_run_key(r), "");
	char what[32];
	snprintf(what, sizeof what, "pid %d", ex_run_pid(r));
	assert_string_equal(ex_run_what(r), what);
	struct ex_event ev;
	double seen = -1;
	for (;;) {
		next_event(x, r, &ev);
		if (ev.kind == EX_EV_END)
			break;
		assert_int_equal(ev.kind, EX_EV_PROGRESS);
		assert_true(ex_run_progress(r) > seen);
		seen = ex_run_progress(r);
	}
	assert_true(ex_run_progress(r) == 1.0);
	assert_int_equal(ev.out.ok, 1);
	assert_int_equal(ev.out.requeue, 0);
	assert_null(ev.out.error);
	assert_true(json_real_value(json_object_get(ev.out.summary, "t1c7_impulse_Ns")) == 12.5);
	assert_int_equal(ev.out.series->nrows, 1);
	ex_outcome_clear(&ev.out);
	assert_null(ev.out.summary);
	ex_run_free(r);
	assert_int_equal(ex_poll(x, mono(), &ev), 0);

	assert_int_equal(ex_reattach(x, 12, dir, "4242", &r, err), -EOPNOTSUPP);
	assert_null(r);
	assert_non_null(strstr(err, "4242"));
	/* a failed start: no handle, no event */
	struct ex_executor *bad = local_executor(fx, "ex-bad", "exit 0", 0);
	assert_int_equal(ex_start(bad, 13, "", "{}", &r, err), -EINVAL);
	ex_free(bad);
	ex_free(x);
	ex_free(NULL);

	struct ex_config c = {.kind = "elsewhere"};
	assert_null(ex_new(&c, err));
	assert_non_null(strstr(err, "elsewhere"));
	snprintf(c.kind, sizeof c.kind, "local");
	assert_null(ex_new(&c, err)); /* no sim_path */
}

/* ex_stop: SIGTERM to the group; a worker that ignores it gets SIGKILL
 * after the grace; its end comes as an event saying so. */
static void test_executor_stop(void **state)
{
	struct fx *fx = *state;
	struct ex_executor *x =
	    local_executor(fx, "ex-stubborn", "trap '' TERM\necho 'progress 0.1' >&3\nwhile :; do sleep 0.05; done", 0);
	char dir[PATH_MAX], err[BASE_ERR_LEN] = "";
	struct ex_run *r = NULL;
	assert_int_equal(ex_start(x, 21, at(fx, "runs/ex-stubborn", dir), "{}", &r, err), 0);
	struct ex_event ev;
	next_event(x, r, &ev);
	assert_int_equal(ev.kind, EX_EV_PROGRESS);
	double t0 = mono();
	assert_int_equal(ex_stop(r, 0.3, err), 0);
	next_event(x, r, &ev);
	assert_int_equal(ev.kind, EX_EV_END);
	assert_true(mono() - t0 >= 0.25);
	assert_int_equal(ev.out.ok, 0);
	assert_string_equal(str(ev.out.error, "reason"), "signal");
	assert_int_equal(json_integer_value(json_object_get(ev.out.error, "signal")), SIGKILL);
	ex_outcome_clear(&ev.out);
	ex_run_free(r);
	ex_free(x);
}

/* A worker over its CPU-time limit ends with SIGXCPU: reason "timeout". */
static void test_executor_cpu_limit(void **state)
{
	struct fx *fx = *state;
	struct ex_executor *x = local_executor(fx, "ex-spin", "while :; do :; done", 1);
	char dir[PATH_MAX], err[BASE_ERR_LEN] = "";
	struct ex_run *r = NULL;
	assert_int_equal(ex_start(x, 31, at(fx, "runs/ex-spin", dir), "{}", &r, err), 0);
	struct ex_event ev;
	do
		next_event(x, r, &ev);
	while (ev.kind != EX_EV_END);
	assert_int_equal(ev.out.ok, 0);
	assert_string_equal(str(ev.out.error, "reason"), "timeout");
	assert_non_null(strstr(str(ev.out.error, "message"), "CPU-time limit"));
	ex_outcome_clear(&ev.out);
	ex_run_free(r);
	ex_free(x);
}

/* The files a done run keeps (ex_outcome_files through
 * ex_outcome_from_dir): timeline.csv as it is, model.osim gzip'd to the
 * very bytes; none when the run wrote none; a timeline over 4 MiB makes
 * the outcome a bad_results error naming the file. */
static void test_outcome_files(void **state)
{
	const struct fx *fx = *state;
	char dir[PATH_MAX], path[PATH_MAX + 32];
	at(fx, "files", dir);
	assert_int_equal(mkdir(dir, 0700), 0);
	snprintf(path, sizeof path, "%s/out", dir);
	assert_int_equal(mkdir(path, 0700), 0);
	snprintf(path, sizeof path, "%s/out/summary.json", dir);
	summary_put(path, summary_ok(1));
	snprintf(path, sizeof path, "%s/out/series.csv", dir);
	put(path, "time_s,a_rad\n0,1\n", 17);

	struct ex_outcome o;
	ex_outcome_from_dir(dir, W_EXITCODE(0, 0), &o);
	assert_true(o.ok);
	assert_int_equal(o.nfiles, 0); /* an older worker's run: nothing to keep */
	ex_outcome_clear(&o);

	size_t xlen = 0, cap = 300000;
	char *xml = malloc(cap);
	while (xlen + 64 < cap)
		xlen += (size_t)snprintf(xml + xlen, cap - xlen, "<Coordinate name=\"c%zu\"/>\n", xlen);
	snprintf(path, sizeof path, "%s/out/model.osim", dir);
	put(path, xml, xlen);
	const char tl[] = "time_s,segment,activity\n0,0,walk\n";
	snprintf(path, sizeof path, "%s/out/timeline.csv", dir);
	put(path, tl, sizeof tl - 1);
	ex_outcome_from_dir(dir, W_EXITCODE(0, 0), &o);
	assert_true(o.ok);
	assert_int_equal(o.nfiles, 2);
	assert_string_equal(o.files[0].name, "timeline.csv");
	assert_string_equal(o.files[0].encoding, "identity");
	assert_int_equal(o.files[0].len, sizeof tl - 1);
	assert_memory_equal(o.files[0].body, tl, sizeof tl - 1);
	assert_string_equal(o.files[1].name, "model.osim");
	assert_string_equal(o.files[1].encoding, "gzip");
	assert_int_equal(o.files[1].size, xlen);
	assert_true(o.files[1].len * 5 < xlen);
	unsigned char *back;
	size_t blen;
	char err[BASE_ERR_LEN];
	assert_int_equal(q_gunzip(o.files[1].body, o.files[1].len, xlen, &back, &blen, err), 0);
	assert_int_equal(blen, xlen);
	assert_memory_equal(back, xml, xlen);
	free(back);
	ex_outcome_clear(&o);

	size_t big = EX_TIMELINE_MAX + 1;
	char *huge = malloc(big);
	memset(huge, '1', big);
	snprintf(path, sizeof path, "%s/out/timeline.csv", dir);
	put(path, huge, big);
	ex_outcome_from_dir(dir, W_EXITCODE(0, 0), &o);
	assert_false(o.ok);
	assert_null(o.summary);
	assert_null(o.series);
	assert_int_equal(o.nfiles, 0);
	assert_string_equal(json_string_value(json_object_get(o.error, "reason")), "bad_results");
	const char *msg = json_string_value(json_object_get(o.error, "message"));
	assert_non_null(msg);
	assert_non_null(strstr(msg, "out/timeline.csv: larger than 4 MiB"));
	ex_outcome_clear(&o);
	free(huge);
	free(xml);
}

/* 1 while pid exists and is not a zombie (/proc/PID/stat's state). */
static int alive_not_zombie(pid_t pid)
{
	char path[64], buf[512];
	snprintf(path, sizeof path, "/proc/%ld/stat", (long)pid);
	FILE *f = fopen(path, "r");
	if (f == NULL)
		return 0;
	size_t n = fread(buf, 1, sizeof buf - 1, f);
	fclose(f);
	buf[n] = '\0';
	const char *rp = strrchr(buf, ')'); /* the state follows the command's ")" */
	return rp != NULL && rp[1] == ' ' && rp[2] != 'Z' && rp[2] != 'X';
}

/* A worker's child that moved to a session of its own (setsid) is not in
 * the worker's process group: it outlived its run (issue 24).  It carries
 * the worker's HTAT_WORKER mark, so it is SIGKILLed when the run ends; a
 * process of another run's mark (a sibling worker's) is left alone. */
static void test_setsid_strays(void **state)
{
	struct fx *fx = *state;
	char other[PATH_MAX];
	at(fx, "stray-other.pid", other);
	/* a process that looks like another worker's child: another mark */
	pid_t sib = fork();
	assert_true(sib >= 0);
	if (sib == 0) {
		static char mark[] = "HTAT_WORKER=1-999999";
		execle("/bin/sleep", "sleep", "30", (char *)NULL, (char *const[]){mark, NULL});
		_exit(127);
	}
	struct ex_executor *x = local_executor(fx, "ex-stray",
	                                       "setsid sleep 300 </dev/null >/dev/null 2>&1 &\n"
	                                       "echo $! > stray.pid\n"
	                                       "setsid sh -c 'setsid sleep 301 & echo $! > stray2.pid; wait' "
	                                       "</dev/null >/dev/null 2>&1 &\n"
	                                       /* both strays exist before the worker ends (a
	                                        * fixed sleep lost the race under load) */
	                                       "while [ ! -s stray.pid ] || [ ! -s stray2.pid ]; do sleep 0.05; done\n"
	                                       "exit 3",
	                                       0);
	char dir[PATH_MAX], err[BASE_ERR_LEN] = "", path[PATH_MAX + 16];
	struct ex_run *r = NULL;
	assert_int_equal(ex_start(x, 21, at(fx, "runs/ex-stray", dir), "{}", &r, err), 0);
	struct ex_event ev;
	do
		next_event(x, r, &ev);
	while (ev.kind != EX_EV_END);
	assert_false(ev.out.ok);
	ex_outcome_clear(&ev.out);
	ex_run_free(r);
	static const char *const files[] = {"stray.pid", "stray2.pid"};
	for (int i = 0; i < 2; i++) {
		snprintf(path, sizeof path, "%s/%s", dir, files[i]);
		FILE *f = fopen(path, "r");
		assert_non_null(f);
		long pid = 0;
		assert_int_equal(fscanf(f, "%ld", &pid), 1);
		fclose(f);
		/* it was SIGKILLed: a zombie of ours (we are the subreaper), or
		 * one that init has not reaped yet, or gone -- within 5 s */
		int status = 0, dead = 0;
		double t0 = mono();
		while (!dead && mono() - t0 < 5) {
			pid_t got = waitpid((pid_t)pid, &status, WNOHANG);
			if (got == (pid_t)pid) {
				if (!WIFSIGNALED(status) || WTERMSIG(status) != SIGKILL)
					fail_msg("%s %ld ended with status %d, not SIGKILL", files[i], pid, status);
				dead = 1;
			} else if (got < 0) {
				dead = !alive_not_zombie((pid_t)pid);
			}
			if (!dead)
				usleep(10000);
		}
		if (!dead)
			fail_msg("%s %ld outlived its run", files[i], pid);
	}
	assert_int_equal(kill(sib, 0), 0); /* another run's: alive */
	kill(sib, SIGKILL);
	waitpid(sib, NULL, 0);
	ex_free(x);
}

/* What a worker leaves as its outputs is input read on htatd's loop
 * (issue 24): a FIFO is refused at once instead of blocking the open, a
 * symbolic link is not followed, a 2 MiB summary.json is refused unread,
 * and a summary without the key metrics of core's table ("{}", one metric
 * of the wrong type) is no done run, its message naming what is missing. */
static void test_hostile_outputs(void **state)
{
	const struct fx *fx = *state;
	static const char *const outs[] = {"summary.json", "series.bin", "series.csv", "timeline.csv", "model.osim"};
	char dir[PATH_MAX], path[PATH_MAX + 32], other[PATH_MAX + 32];
	for (int kind = 0; kind < 2; kind++) { /* 0: a FIFO, 1: a link to a good file */
		for (size_t i = 0; i < sizeof outs / sizeof outs[0]; i++) {
			char name[64];
			snprintf(name, sizeof name, "hostile-%d-%zu", kind, i);
			at(fx, name, dir);
			assert_int_equal(mkdir(dir, 0700), 0);
			snprintf(path, sizeof path, "%s/out", dir);
			assert_int_equal(mkdir(path, 0700), 0);
			snprintf(path, sizeof path, "%s/out/summary.json", dir);
			summary_put(path, summary_ok(1));
			snprintf(path, sizeof path, "%s/out/series.csv", dir);
			put(path, "time_s,a_rad\n0,1\n", 17);
			snprintf(path, sizeof path, "%s/out/%s", dir, outs[i]);
			unlink(path);
			if (kind == 0) {
				assert_int_equal(mkfifo(path, 0600), 0);
			} else {
				snprintf(other, sizeof other, "%s/good-%s", dir, outs[i]);
				if (i == 0)
					summary_put(other, summary_ok(1));
				else
					put(other, "time_s,a_rad\n0,1\n", 17);
				assert_int_equal(symlink(other, path), 0);
			}
			struct ex_outcome o;
			alarm(10); /* a blocking open would hang here */
			ex_outcome_from_dir(dir, W_EXITCODE(0, 0), &o);
			alarm(0);
			if (o.ok)
				fail_msg("out/%s as a %s: taken as a done run", outs[i],
				         kind ? "symbolic link" : "FIFO");
			assert_string_equal(str(o.error, "reason"), "bad_results");
			const char *msg = str(o.error, "message");
			if (strstr(msg, outs[i]) == NULL || strstr(msg, "not a regular file") == NULL)
				fail_msg("out/%s as a %s: message '%s'", outs[i], kind ? "symbolic link" : "FIFO", msg);
			ex_outcome_clear(&o);
		}
	}

	at(fx, "hostile-summary", dir);
	assert_int_equal(mkdir(dir, 0700), 0);
	snprintf(path, sizeof path, "%s/out", dir);
	assert_int_equal(mkdir(path, 0700), 0);
	snprintf(path, sizeof path, "%s/out/series.csv", dir);
	put(path, "time_s,a_rad\n0,1\n", 17);
	snprintf(path, sizeof path, "%s/out/summary.json", dir);
	size_t big = (size_t)2 << 20;
	char *huge = malloc(big);
	assert_non_null(huge);
	memset(huge, ' ', big);
	huge[0] = '{';
	huge[big - 1] = '}';
	put(path, huge, big);
	free(huge);
	struct ex_outcome o;
	ex_outcome_from_dir(dir, W_EXITCODE(0, 0), &o);
	assert_false(o.ok);
	assert_non_null(strstr(str(o.error, "message"), "out/summary.json: larger than 1 MiB"));
	ex_outcome_clear(&o);

	put(path, "{}", 2);
	ex_outcome_from_dir(dir, W_EXITCODE(0, 0), &o);
	assert_false(o.ok);
	assert_string_equal(str(o.error, "reason"), "bad_results");
	const char *msg = str(o.error, "message");
	if (strstr(msg, "key metrics of core's table missing") == NULL || strstr(msg, "t1c7_impulse_Ns") == NULL)
		fail_msg("{}: message '%s'", msg);
	ex_outcome_clear(&o);

	json_t *s = summary_ok(1);
	json_object_set_new(s, "t1c7_peak_N", json_string("high"));
	summary_put(path, s);
	ex_outcome_from_dir(dir, W_EXITCODE(0, 0), &o);
	assert_false(o.ok);
	msg = str(o.error, "message");
	if (strstr(msg, "1 key metric of core's table missing or not a value: t1c7_peak_N") == NULL)
		fail_msg("a string t1c7_peak_N: message '%s'", msg);
	ex_outcome_clear(&o);

	summary_put(path, summary_ok(1));
	ex_outcome_from_dir(dir, W_EXITCODE(0, 0), &o);
	assert_true(o.ok);
	ex_outcome_clear(&o);
}

int main(void)
{
	struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_spawn_progress_and_results),
	    cmocka_unit_test(test_nonzero_exit),
	    cmocka_unit_test(test_invalid_setup),
	    cmocka_unit_test(test_killed_by_signal),
	    cmocka_unit_test(test_signal_group),
	    cmocka_unit_test(test_limits),
	    cmocka_unit_test(test_nice),
	    cmocka_unit_test(test_fds),
	    cmocka_unit_test(test_spawn_failures),
	    cmocka_unit_test(test_relative_and_bad_results),
	    cmocka_unit_test(test_bad_results),
	    cmocka_unit_test(test_stderr_tail_utf8),
	    cmocka_unit_test(test_dies_with_parent),
	    cmocka_unit_test(test_series_good),
	    cmocka_unit_test(test_series_ragged),
	    cmocka_unit_test(test_series_bad_number),
	    cmocka_unit_test(test_series_bad_header),
	    cmocka_unit_test(test_remove_dir),
	    cmocka_unit_test(test_executor_local),
	    cmocka_unit_test(test_executor_stop),
	    cmocka_unit_test(test_executor_cpu_limit),
	    cmocka_unit_test(test_outcome_files),
	    cmocka_unit_test(test_hostile_outputs),
	    cmocka_unit_test(test_setsid_strays),
	    cmocka_unit_test(test_real_sim),
	};
	const char *sim = getenv("HTAT_SIM");
	if (sim == NULL || *sim == '\0' || access(sim, X_OK) != 0)
		tap_skip(tests, sizeof tests / sizeof tests[0], test_real_sim, "HTAT_SIM is not set to an executable");
	return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
