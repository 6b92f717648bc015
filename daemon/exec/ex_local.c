/*
 * ex_local.c -- the local executor: each run is one `htat-sim run` worker
 * process on this machine, in the run's own directory (docs/design.md §2).  A
 * worker is started through ex_child_start (a clean process: session,
 * fds, limits, death with htatd) with its progress pipe on fd 3; the
 * executor reads the pipes, reaps its workers with waitpid(pid, WNOHANG)
 * (htatd's loop wakes on SIGCHLD), sends SIGKILL when a stopped worker
 * outlives its grace, and turns an end into an outcome with
 * ex_outcome_from_dir plus what only it knows (the rlimits behind
 * SIGXCPU, SIGXFSZ, a refused allocation); what a worker left running in a
 * session of its own is found by its HTAT_WORKER mark and killed when the
 * worker is reaped.  Runs end with htatd: none can
 * be re-attached.  Nothing here touches the database or HTTP, or keeps
 * state outside struct ex_worker and struct local.
 */
#include "ex_int.h"

#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <dirent.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>


/* Longest progress line kept; a longer one is dropped as malformed. */
#define EX_LINE_MAX 64

struct ex_worker {
	int64_t run_id;             /* the run this worker executes */
	pid_t pid;                  /* the worker, also its process group and session */
	char *dir;                  /* run directory as given in the spec (malloc'd) */
	int pfd;                    /* read end of the progress pipe, -1 once closed */
	char line[EX_LINE_MAX + 1]; /* a progress line not yet ended by '\n' */
	size_t len;                 /* bytes in line */
	int overlong;               /* the current line outgrew line: drop it at its '\n' */
	char marker[48];            /* "HTAT_WORKER=PID-N" in its environment, its descendants' too */
};

/* The executable as an absolute path: the child changes directory before
 * it execs, so a relative sim_path must be resolved against ours. */
static char *absolute(const char *path)
{
	if (path[0] == '/')
		return base_xstrdup(path);
	char cwd[PATH_MAX];
	if (getcwd(cwd, sizeof cwd) == NULL)
		return NULL;
	return base_join(cwd, path);
}

/* The run directory (0700, parents too), without an old out/, with
 * setup.json: 0 or -errno with err. */
static int prepare_dir(const struct ex_worker_spec *spec, char *err)
{
	int rc = base_mkdir_p(spec->run_dir, 0700);
	if (rc != 0)
		return ex__fail(err, rc, "%s: cannot create the run directory: %s", spec->run_dir, strerror(-rc));
	/* Results of an earlier attempt in this directory must not pass for this one's. */
	char *stale = base_join(spec->run_dir, "out");
	rc = base_remove_dir(stale);
	if (rc != 0 && rc != -ENOENT) {
		ex__fail(err, rc, "%s: cannot remove the old results: %s", stale, strerror(-rc));
		free(stale);
		return rc;
	}
	free(stale);
	char *setup = base_join(spec->run_dir, "setup.json");
	rc = base_write_text(setup, spec->setup_json);
	if (rc != 0)
		ex__fail(err, rc, "%s: %s", setup, strerror(-rc));
	free(setup);
	return rc;
}

/* Start a worker (see ex_int.h).  The run directory is created mode 0700
 * (parents too, an existing one is fine), an out/ left in it by an earlier
 * attempt is removed, and setup.json is written into it (mode 0600); an
 * exec failure comes back as -errno with err naming the executable, and
 * the failed child has then been reaped.  *out is freed with
 * ex_worker_free. */
int ex_worker_spawn(const struct ex_worker_spec *spec, struct ex_worker **out, char *err)
{
	if (spec == NULL || out == NULL || spec->sim_path == NULL || spec->run_dir == NULL ||
	    spec->setup_json == NULL || spec->sim_path[0] == '\0' || spec->run_dir[0] == '\0')
		return ex__fail(err, -EINVAL, "ex_worker_spawn: sim_path, run_dir and setup_json are required");
	*out = NULL;
	int rc = prepare_dir(spec, err);
	if (rc != 0)
		return rc;
	char *path = absolute(spec->sim_path);
	if (path == NULL)
		return ex__fail(err, -errno, "%s: getcwd: %s", spec->sim_path, strerror(errno));
	char *own_env = NULL;
	char **envp = ex__child_env(spec->models_dir, &own_env);
	/* a mark every process the worker starts inherits, to find them all
	 * when it ends, whatever session or group they moved to */
	static unsigned long spawned;
	char marker[48];
	snprintf(marker, sizeof marker, "HTAT_WORKER=%ld-%lu", (long)getpid(), ++spawned);
	size_t ne = 0;
	while (envp[ne])
		ne++;
	envp = base_xrealloc(envp, (ne + 2) * sizeof *envp);
	envp[ne] = marker;
	envp[ne + 1] = NULL;
	int pp[2] = {-1, -1};
	if (pipe2(pp, O_CLOEXEC) != 0) {
		rc = ex__fail(err, -errno, "%s: pipe: %s", spec->sim_path, strerror(errno));
		goto out;
	}
	/* --series-bin: the series as float64 (out/series.bin), which htatd
	 * imports without parsing text (ex_outcome.c) */
	char *argv[] = {path, (char *)"run", (char *)"--setup", (char *)"setup.json", (char *)"--out", (char *)"out",
			(char *)"--progress-fd", (char *)"3", (char *)"--series-bin", NULL};
	struct ex_child c = {
		.path = path,
		.argv = argv,
		.envp = envp,
		.dir = spec->run_dir,
		.pdeathsig = 1,
		.stdout_path = "stdout.log",
		.stderr_path = "stderr.log",
		.fd_out = -1,
		.fd_err = -1,
		.fd3 = pp[1],
		.limit_as = EX_LIMIT_AS ? spec->mem_limit : 0,
		.limit_cpu_s = spec->cpu_limit_s,
		.limit_fsize = spec->file_limit,
		.no_core = 1,
		.nice = spec->nice,
	};
	pid_t pid;
	char cerr[BASE_ERR_LEN];
	rc = ex_child_start(&c, &pid, cerr);
	close(pp[1]);
	pp[1] = -1;
	if (rc != 0) {
		ex__fail(err, rc, "%s: cannot start the worker: %s", spec->sim_path, cerr);
		goto out;
	}
	if (fcntl(pp[0], F_SETFL, fcntl(pp[0], F_GETFL) | O_NONBLOCK) != 0) {
		rc = ex__fail(err, -errno, "%s: progress pipe: %s", spec->sim_path, strerror(errno));
		kill(-pid, SIGKILL);
		while (waitpid(pid, NULL, 0) < 0 && errno == EINTR)
			;
		goto out;
	}
	struct ex_worker *w = base_xcalloc(1, sizeof *w);
	w->dir = base_xstrdup(spec->run_dir);
	w->run_id = spec->run_id;
	w->pid = pid;
	w->pfd = pp[0];
	snprintf(w->marker, sizeof w->marker, "%s", marker);
	pp[0] = -1;
	*out = w;
out:
	if (pp[0] >= 0)
		close(pp[0]);
	free(path);
	free(envp);
	free(own_env);
	return rc;
}

/* Free a worker's memory and close its progress pipe; neither signals nor
 * waits for the process, nor removes its directory.  NULL is a no-op. */
void ex_worker_free(struct ex_worker *w)
{
	if (w == NULL)
		return;
	if (w->pfd >= 0)
		close(w->pfd);
	free(w->dir);
	free(w);
}

/* The worker's pid (also its process group id). */
pid_t ex_worker_pid(const struct ex_worker *w)
{
	return w->pid;
}

/* The run id from the spec. */
int64_t ex_worker_run_id(const struct ex_worker *w)
{
	return w->run_id;
}

/* The run directory as given in the spec; valid until ex_worker_free. */
const char *ex_worker_dir(const struct ex_worker *w)
{
	return w->dir;
}

/* The read end of the progress pipe, for poll; -1 once closed. */
int ex_worker_progress_fd(const struct ex_worker *w)
{
	return w->pfd;
}

/* One complete line: 1 and *v when it is "progress F" with 0 <= F <= 1. */
static int parse_line(const char *s, double *v)
{
	static const char prefix[] = "progress ";
	if (strncmp(s, prefix, sizeof prefix - 1) != 0)
		return 0;
	s += sizeof prefix - 1;
	if (*s == '\0' || *s == ' ' || *s == '\t')
		return 0;
	char *end;
	errno = 0;
	double f = strtod(s, &end);
	if (errno != 0 || end == s || (*end != '\0' && strcmp(end, "\r") != 0) || !(f >= 0 && f <= 1))
		return 0;
	*v = f;
	return 1;
}

/* Add bytes to the line being assembled; a '\n' ends it.  1 when a line
 * with a new value ended among them. */
static int take(struct ex_worker *w, const char *buf, size_t n, double *v)
{
	int got = 0;
	for (size_t i = 0; i < n; i++) {
		if (buf[i] == '\n') {
			w->line[w->len] = '\0';
			if (!w->overlong && memchr(w->line, '\0', w->len) == NULL && parse_line(w->line, v))
				got = 1;
			w->len = 0;
			w->overlong = 0;
		} else if (w->len < EX_LINE_MAX) {
			w->line[w->len++] = buf[i];
		} else {
			w->overlong = 1;
		}
	}
	return got;
}

/* Drain the progress pipe (see ex_int.h).  Partial lines are kept for the
 * next call and malformed lines ignored.  When the last value and end of
 * file come in one call, the value is returned (1) and the pipe stays
 * open, so the next call returns -1 and closes it. */
int ex_worker_read_progress(struct ex_worker *w, double *progress)
{
	if (w->pfd < 0)
		return -1;
	double v = 0;
	int got = 0;
	char buf[4096];
	for (;;) {
		ssize_t r = read(w->pfd, buf, sizeof buf);
		if (r > 0) {
			got |= take(w, buf, (size_t)r, &v);
			continue;
		}
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0 && (errno == EAGAIN || errno == EWOULDBLOCK))
			break;
		/* end of file, or an error that ends the pipe the same way */
		if (w->len > 0 && !w->overlong)
			got |= take(w, "\n", 1, &v);
		w->len = 0;
		w->overlong = 0;
		if (got)
			break;
		close(w->pfd);
		w->pfd = -1;
		return -1;
	}
	if (!got)
		return 0;
	if (progress)
		*progress = v;
	return 1;
}

/* Send sig to the worker's process group (the worker and everything it
 * started that stayed in its group).  0, or -errno (-ESRCH when the group
 * is gone). */
int ex_worker_signal(struct ex_worker *w, int sig)
{
	if (w == NULL || w->pid <= 0)
		return -ESRCH;
	if (kill(-w->pid, sig) != 0)
		return -errno;
	return 0;
}

/* 1 when /proc/PID/environ holds the entry mark. */
static int environ_has(const char *pid, const char *mark)
{
	char path[64], buf[65536];
	snprintf(path, sizeof path, "/proc/%s/environ", pid);
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0)
		return 0; /* gone, or not ours */
	ssize_t n = read(fd, buf, sizeof buf - 1);
	close(fd);
	if (n <= 0)
		return 0;
	buf[n] = '\0';
	size_t ml = strlen(mark);
	for (const char *p = buf; p < buf + n; p += strlen(p) + 1)
		if (strncmp(p, mark, ml) == 0 && p[ml] == '\0')
			return 1;
	return 0;
}

int ex_worker_kill_strays(const struct ex_worker *w)
{
	if (w == NULL || !w->marker[0])
		return 0;
	DIR *d = opendir("/proc");
	if (d == NULL)
		return 0;
	int killed = 0;
	uid_t me = geteuid();
	struct dirent *e;
	while ((e = readdir(d)) != NULL) {
		if (e->d_name[0] < '1' || e->d_name[0] > '9')
			continue;
		char path[64];
		struct stat st;
		snprintf(path, sizeof path, "/proc/%s", e->d_name);
		if (stat(path, &st) != 0 || st.st_uid != me || !environ_has(e->d_name, w->marker))
			continue;
		long pid = strtol(e->d_name, NULL, 10);
		if (pid > 0 && pid != (long)getpid() && kill((pid_t)pid, SIGKILL) == 0)
			killed++;
	}
	closedir(d);
	return killed;
}

/* ------------------------------------------------------------------------ */
/* The executor                                                              */
/* ------------------------------------------------------------------------ */

struct local {
	struct ex_executor head;  /* ops = &local_ops */
	struct ex_local_config c; /* as given */
	struct ex__list runs;     /* the live workers (struct local_run) */
};

struct local_run {
	struct ex_run head;   /* pid, fd, progress kept current */
	struct ex_worker *w;  /* the process */
	double kill_at;       /* monotonic s of the SIGKILL after a stop, 0 = none */
};

static void local_describe(const struct ex_executor *x, const char *runs_dir, char *buf, size_t len)
{
	const struct local *l = (const struct local *)x;
	snprintf(buf, len, "executor local: %s in %s, memory limit %" PRIu64 " MB", l->c.sim_path, runs_dir,
		 l->c.mem_mb);
}

static int local_start(struct ex_executor *x, int64_t run_id, const char *run_dir, const char *setup_json,
		       struct ex_run **out, char *err)
{
	struct local *l = (struct local *)x;
	struct ex_worker_spec spec = {
		.run_id = run_id,
		.sim_path = l->c.sim_path,
		.run_dir = run_dir,
		.setup_json = setup_json,
		.models_dir = l->c.models_dir[0] ? l->c.models_dir : NULL,
		.mem_limit = l->c.mem_mb * 1024 * 1024,
		.cpu_limit_s = l->c.cpu_limit_s,
		.file_limit = l->c.file_limit,
		.nice = l->c.nice,
	};
	struct ex_worker *w;
	int rc = ex_worker_spawn(&spec, &w, err);
	if (rc != 0)
		return rc;
	struct local_run *r = base_xcalloc(1, sizeof *r);
	r->head.x = x;
	r->head.id = run_id;
	r->head.dir = base_xstrdup(run_dir);
	r->head.pid = (int)ex_worker_pid(w);
	r->head.fd = ex_worker_progress_fd(w);
	snprintf(r->head.what, sizeof r->head.what, "pid %d", r->head.pid);
	r->w = w;
	ex__list_add(&l->runs, &r->head);
	*out = &r->head;
	return 0;
}

/* A worker cannot outlive htatd (PR_SET_PDEATHSIG): nothing to follow. */
static int local_reattach(struct ex_executor *x, int64_t run_id, const char *run_dir, const char *key,
			  struct ex_run **out, char *err)
{
	(void)x, (void)run_id, (void)run_dir, (void)out;
	return ex__fail(err, -EOPNOTSUPP, "job %.32s was started by another executor, which the local one cannot follow",
			key);
}

/* SIGTERM to the group now, SIGKILL after grace_s (ex_poll sends it). */
static int local_stop(struct ex_run *run, double grace_s, char *err)
{
	struct local_run *r = (struct local_run *)run;
	r->kill_at = base_mono_s() + grace_s;
	int rc = ex_worker_signal(r->w, SIGTERM);
	if (rc != 0)
		return ex__fail(err, rc, "already gone");
	return 0;
}

/* Whether a failed worker's message or stderr says an allocation was refused. */
static int said_no_memory(json_t *error)
{
	static const char *const signs[] = {"out of memory", "failed to map segment", "Cannot allocate memory",
					    "std::bad_alloc"};
	const char *texts[2] = {json_string_value(json_object_get(error, "message")),
				json_string_value(json_object_get(error, "stderr_tail"))};
	for (int t = 0; t < 2; t++)
		for (size_t i = 0; texts[t] && i < sizeof signs / sizeof signs[0]; i++)
			if (strstr(texts[t], signs[i]))
				return 1;
	return 0;
}

/* Name the limit behind a failed worker's end: SIGXCPU is the CPU-time
 * limit ("timeout"), SIGXFSZ the file limit ("file_limit"), and a SIGABRT,
 * SIGSEGV or a reported refusal under a memory limit probably that. */
static void name_the_limit(const struct local *l, int status, json_t *error)
{
	const char *m = json_string_value(json_object_get(error, "message"));
	char msg[512];
	if (WIFSIGNALED(status) && WTERMSIG(status) == SIGXCPU) {
		json_object_set_new(error, "reason", json_string("timeout"));
		json_object_set_new(error, "message", json_string("exceeded the worker's CPU-time limit"));
	} else if (WIFSIGNALED(status) && WTERMSIG(status) == SIGXFSZ) {
		json_object_set_new(error, "reason", json_string("file_limit"));
		json_object_set_new(error, "message", json_string("wrote more than the worker's 1 GiB file limit"));
	} else if (WIFSIGNALED(status) && l->c.mem_mb && (WTERMSIG(status) == SIGABRT || WTERMSIG(status) == SIGSEGV)) {
		/* what a failed allocation under RLIMIT_AS usually looks like */
		snprintf(msg, sizeof msg, "%s (the worker's memory limit is %" PRIu64 " MB; it may have hit it)",
			 m ? m : "killed", l->c.mem_mb);
		json_object_set_new(error, "message", json_string(msg));
	} else if (WIFEXITED(status) && l->c.mem_mb && said_no_memory(error)) {
		/* an allocation refused under RLIMIT_AS that the worker reported:
		 * "out of memory", or the dynamic loader's "failed to map
		 * segment" (exit 127) when the limit is too small for its
		 * libraries -- name the limit (limits.sh) */
		snprintf(msg, sizeof msg,
			 "%s (out of memory: the worker's memory limit is %" PRIu64 " MB, worker_mem_mb)",
			 m ? m : "failed", l->c.mem_mb);
		json_object_set_new(error, "message", json_string(msg));
	}
}

/* Read r's pipe: 1 when a newer value came (head.progress). */
static int local_read(struct local_run *r)
{
	double v;
	int got = 0;
	while (ex_worker_read_progress(r->w, &v) == 1) {
		r->head.progress = v;
		got = 1;
	}
	r->head.fd = ex_worker_progress_fd(r->w);
	return got;
}

/* SIGKILLs due, progress, then reaped workers (see ex.h). */
static int local_poll(struct ex_executor *x, double now, struct ex_event *ev)
{
	struct local *l = (struct local *)x;
	for (int i = 0; i < l->runs.n; i++) {
		struct local_run *r = (struct local_run *)l->runs.v[i];
		if (r->kill_at && now >= r->kill_at) {
			base_log_warn("run %" PRId64 ": still there after SIGTERM, SIGKILL", r->head.id);
			ex_worker_signal(r->w, SIGKILL);
			r->kill_at = now + 3600; /* once */
		}
	}
	for (int i = 0; i < l->runs.n; i++) {
		struct local_run *r = (struct local_run *)l->runs.v[i];
		if (r->head.fd >= 0 && local_read(r)) {
			ev->kind = EX_EV_PROGRESS;
			ev->run = &r->head;
			return 1;
		}
	}
	/* Only this executor's workers are reaped (waitpid of each pid, not
	 * -1): htatd's other children (ex_tool.c) are their owners' to wait for. */
	{
		int status;
		for (int i = 0; i < l->runs.n; i++) {
			struct local_run *r = (struct local_run *)l->runs.v[i];
			if (r->head.pid <= 0 || waitpid(r->head.pid, &status, WNOHANG) != r->head.pid)
				continue;
			local_read(r);
			int strays = ex_worker_kill_strays(r->w);
			if (strays > 0)
				base_log_warn("run %" PRId64 ": %d process%s the worker left behind killed", r->head.id,
				              strays, strays == 1 ? "" : "es");
			ex__list_drop(&l->runs, &r->head);
			r->head.pid = 0;
			ev->kind = EX_EV_END;
			ev->run = &r->head;
			ex_outcome_from_dir(r->head.dir, status, &ev->out);
			if (!ev->out.ok)
				name_the_limit(l, status, ev->out.error);
			return 1;
		}
	}
	return 0;
}

static void local_run_free(struct ex_run *run)
{
	struct local_run *r = (struct local_run *)run;
	ex__list_drop(&((struct local *)run->x)->runs, run);
	ex_worker_free(r->w);
	free(r->head.dir);
	free(r);
}

static void local_free(struct ex_executor *x)
{
	struct local *l = (struct local *)x;
	free(l->runs.v);
	free(l);
}

static const struct ex_ops local_ops = {
	.kind = "local",
	.detached = 0,
	.describe = local_describe,
	.start = local_start,
	.reattach = local_reattach,
	.stop = local_stop,
	.poll = local_poll,
	.run_free = local_run_free,
	.free = local_free,
};

/* The local executor on c (see ex.h): NULL with err without a sim_path. */
struct ex_executor *ex__local_new(const struct ex_local_config *c, char *err)
{
	if (c == NULL || c->sim_path[0] == '\0') {
		ex__fail(err, -EINVAL, "local: sim_path is required");
		return NULL;
	}
	struct local *l = base_xcalloc(1, sizeof *l);
	l->head.ops = &local_ops;
	l->c = *c;
	return &l->head;
}
