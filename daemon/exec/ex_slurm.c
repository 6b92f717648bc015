/*
 * ex_slurm.c -- the Slurm executor (ex.h): a run becomes a batch job whose
 * script runs `htat-sim run` in the run's directory on the shared
 * filesystem, with progress appended to run_dir/progress; the executor
 * asks squeue and `scontrol show job` about all its jobs every poll_s
 * (from ex_poll), cancels with scancel, and turns a final state into an
 * outcome (ex_outcome_from_dir for the run's files, Slurm's verdict for
 * the reason).  Jobs go on without htatd: a restarted htatd re-attaches
 * to them by job id.  The Slurm commands are started by ex_child_start
 * (never through a shell) with stdout and stderr captured through pipes
 * and a time limit after which their process group is killed.
 * Everything the commands print is input: parsed and checked, never
 * asserted.  Nothing here touches the database or HTTP, keeps state
 * outside struct ex_slurm, or waits for any process but the command it
 * started.
 */
#include "ex_int.h"
#include "q.h"

#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

extern char **environ;

/* The commands' default time limit. */
#define EX_CMD_TIMEOUT_MS 10000
/* The most of a command's stdout kept (squeue of many jobs), and of its stderr. */
#define EX_OUT_MAX ((size_t)16 << 20)
#define EX_ERRTEXT_MAX 2048
/* poll_s when the config leaves it 0. */
#define EX_POLL_DEFAULT_S 5
/* How much of the end of the progress file is read. */
#define EX_PROGRESS_TAIL 4096

enum { CMD_SBATCH, CMD_SQUEUE, CMD_SCONTROL, CMD_SCANCEL, CMD_N };
static const char *const cmd_names[CMD_N] = {"sbatch", "squeue", "scontrol", "scancel"};

struct ex_slurm {
	struct ex_executor head;   /* ops = &slurm_ops */
	struct ex_slurm_config c;  /* the config as given (poll_s defaulted) */
	struct ex__list runs;      /* the jobs followed (struct slurm_run) */
	double next_poll;          /* monotonic s of the next query of the cluster */
	char cmd[CMD_N][PATH_MAX]; /* absolute paths of sbatch, squeue, scontrol, scancel */
	int timeout_ms;            /* a command's time limit */
};

/* What a command did: exit status and what it printed. */
struct cmd_result {
	int status;               /* as from waitpid */
	char *out;                /* stdout, NUL-terminated (malloc'd) */
	size_t outlen;            /* bytes in out */
	char err[EX_ERRTEXT_MAX]; /* the start of stderr, NUL-terminated */
};


/* Milliseconds of the monotonic clock. */
static long long now_ms(void)
{
	return (long long)(base_mono_s() * 1000);
}

/* 1 when s is a safe Slurm name (partition, account): letters, digits,
 * '_', '-', '.', ',' only; "" is fine. */
static int safe_name(const char *s)
{
	for (; *s; s++)
		if (!isalnum((unsigned char)*s) && *s != '_' && *s != '-' && *s != '.' && *s != ',')
			return 0;
	return 1;
}

/* 1 when s looks like a Slurm job id: digits, optionally _digits (an array task). */
static int valid_jobid(const char *s)
{
	size_t n = strlen(s);
	if (n == 0 || n >= EX_JOBID_LEN || !isdigit((unsigned char)s[0]))
		return 0;
	int underscore = 0;
	for (size_t i = 0; i < n; i++) {
		if (s[i] == '_' && !underscore && i + 1 < n) {
			underscore = 1;
			continue;
		}
		if (!isdigit((unsigned char)s[i]))
			return 0;
	}
	return 1;
}

/* Find name in bin_dir (or in $PATH when bin_dir is ""): 0 and out filled
 * with an executable's path, or -ENOENT/-ENAMETOOLONG. */
static int find_cmd(const char *bin_dir, const char *name, char out[PATH_MAX])
{
	if (bin_dir[0]) {
		int n = snprintf(out, PATH_MAX, "%s/%s", bin_dir, name);
		if (n < 0 || n >= PATH_MAX)
			return -ENAMETOOLONG;
		return access(out, X_OK) == 0 ? 0 : -errno;
	}
	const char *path = getenv("PATH");
	if (path == NULL || path[0] == '\0')
		path = "/usr/local/bin:/usr/bin:/bin";
	for (const char *p = path;;) {
		const char *colon = strchr(p, ':');
		size_t len = colon ? (size_t)(colon - p) : strlen(p);
		/* an empty element is the working directory, which a daemon must not trust */
		if (len > 0) {
			int n = snprintf(out, PATH_MAX, "%.*s/%s", (int)len, p, name);
			if (n > 0 && n < PATH_MAX && out[0] == '/' && access(out, X_OK) == 0)
				return 0;
		}
		if (colon == NULL)
			break;
		p = colon + 1;
	}
	return -ENOENT;
}

static const struct ex_ops slurm_ops;

/* Check the config and find the commands (see ex.h).  A negative poll_s,
 * time limit or memory, a partition or account with characters other than
 * letters, digits and "_-.,", or an empty sim_path are refused; poll_s 0
 * becomes 5 s.  NULL with err naming the missing command when one of
 * sbatch, squeue, scontrol, scancel is not there.  Free with
 * ex_slurm_free. */
struct ex_slurm *ex_slurm_new(const struct ex_slurm_config *c, char *err)
{
	if (c == NULL) {
		ex__fail(err, -EINVAL, "slurm: no configuration");
		return NULL;
	}
	if (c->poll_s < 0 || c->time_limit_min < 0 || c->mem_mb < 0) {
		ex__fail(err, -EINVAL, "slurm: poll_s, time_limit_min and mem_mb must not be negative");
		return NULL;
	}
	if (!safe_name(c->partition) || !safe_name(c->account)) {
		ex__fail(err, -EINVAL, "slurm: the partition and the account may hold only letters, digits and _-.,");
		return NULL;
	}
	if (c->sim_path[0] == '\0' || strpbrk(c->sim_path, "\n\r") || strpbrk(c->models_dir, "\n\r")) {
		ex__fail(err, -EINVAL, "slurm: sim_path is required, and no path may contain a line break");
		return NULL;
	}
	struct ex_slurm *s = calloc(1, sizeof *s);
	if (s == NULL) {
		ex__fail(err, -ENOMEM, "slurm: out of memory");
		return NULL;
	}
	s->head.ops = &slurm_ops;
	s->c = *c;
	if (s->c.poll_s == 0)
		s->c.poll_s = EX_POLL_DEFAULT_S;
	s->timeout_ms = EX_CMD_TIMEOUT_MS;
	for (int i = 0; i < CMD_N; i++) {
		int rc = find_cmd(c->bin_dir, cmd_names[i], s->cmd[i]);
		if (rc != 0) {
			if (c->bin_dir[0])
				ex__fail(err, rc, "slurm: %s/%s: %s", c->bin_dir, cmd_names[i], strerror(-rc));
			else
				ex__fail(err, rc, "slurm: %s is not in $PATH (is slurm-client installed?)", cmd_names[i]);
			free(s);
			return NULL;
		}
	}
	return s;
}

/* Free the executor; NULL is a no-op.  Jobs in Slurm are left alone. */
void ex_slurm_free(struct ex_slurm *s)
{
	if (s == NULL)
		return;
	free(s->runs.v);
	free(s);
}

/* Seconds between two polls of the cluster (>= 1). */
int ex_slurm_poll_s(const struct ex_slurm *s)
{
	return s->c.poll_s;
}

/* Set the time limit of one Slurm command (default 10 s; ms <= 0 restores
 * it); a command still running then is killed and its call fails with
 * -ETIMEDOUT. */
void ex_slurm_set_timeout_ms(struct ex_slurm *s, int ms)
{
	s->timeout_ms = ms > 0 ? ms : EX_CMD_TIMEOUT_MS;
}

/* Read what fd has into buf (growing it up to max, dropping the rest):
 * 1 while open, 0 at end of file. */
static int drain(int fd, char **buf, size_t *len, size_t *cap, size_t max)
{
	char tmp[8192];
	for (;;) {
		ssize_t r = read(fd, tmp, sizeof tmp);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0)
			return errno == EAGAIN || errno == EWOULDBLOCK ? 1 : 0;
		if (r == 0)
			return 0;
		size_t take = *len + (size_t)r > max ? max - *len : (size_t)r;
		if (take > 0 && *len + take + 1 > *cap) {
			size_t ncap = *cap ? *cap : 8192;
			while (ncap < *len + take + 1)
				ncap *= 2;
			char *n = realloc(*buf, ncap);
			if (n == NULL)
				take = 0; /* keep what we have; the rest is dropped */
			else
				*buf = n, *cap = ncap;
		}
		if (take > 0) {
			memcpy(*buf + *len, tmp, take);
			*len += take;
		}
	}
}

/* Wait for pid, retrying on EINTR: its status, or -1 when it is not ours
 * to wait for any more. */
static int wait_for(pid_t pid)
{
	int status;
	while (waitpid(pid, &status, 0) < 0)
		if (errno != EINTR)
			return -1;
	return status;
}

/* Run command `which` with the arguments args (NULL-terminated, without
 * argv[0]), at most s->timeout_ms: 0 and *r filled (the caller frees
 * r->out) when it ran to its end, whatever its exit status; -ETIMEDOUT
 * when it was killed at the limit, -errno when it could not start; err
 * says which. */
static int run_cmd(const struct ex_slurm *s, int which, const char *const *args, struct cmd_result *r, char *err)
{
	const char *name = cmd_names[which];
	memset(r, 0, sizeof *r);
	size_t nargs = 0;
	while (args[nargs])
		nargs++;
	char **argv = calloc(nargs + 2, sizeof *argv);
	if (argv == NULL)
		return ex__fail(err, -ENOMEM, "%s: out of memory", name);
	argv[0] = (char *)s->cmd[which];
	for (size_t i = 0; i < nargs; i++)
		argv[i + 1] = (char *)args[i];
	int op[2] = {-1, -1}, ep[2] = {-1, -1};
	int rc = 0;
	char *out = NULL, *etext = NULL;
	size_t outlen = 0, outcap = 0, elen = 0, ecap = 0;
	if (pipe2(op, O_CLOEXEC) != 0 || pipe2(ep, O_CLOEXEC) != 0) {
		rc = ex__fail(err, -errno, "%s: pipe: %s", name, strerror(errno));
		goto out;
	}
	struct ex_child c = {.path = s->cmd[which], .argv = argv, .fd_out = op[1], .fd_err = ep[1], .fd3 = -1};
	pid_t pid;
	char cerr[BASE_ERR_LEN];
	rc = ex_child_start(&c, &pid, cerr);
	close(op[1]);
	close(ep[1]);
	op[1] = ep[1] = -1;
	if (rc != 0) {
		rc = ex__fail(err, rc, "%s: cannot run %s: %s", name, s->cmd[which], cerr);
		goto out;
	}
	fcntl(op[0], F_SETFL, fcntl(op[0], F_GETFL) | O_NONBLOCK);
	fcntl(ep[0], F_SETFL, fcntl(ep[0], F_GETFL) | O_NONBLOCK);
	long long deadline = now_ms() + s->timeout_ms;
	int open_out = 1, open_err = 1, timed_out = 0;
	while (open_out || open_err) {
		long long left = deadline - now_ms();
		if (left <= 0) {
			timed_out = 1;
			break;
		}
		struct pollfd pf[2] = {{open_out ? op[0] : -1, POLLIN, 0}, {open_err ? ep[0] : -1, POLLIN, 0}};
		int n = poll(pf, 2, (int)left);
		if (n < 0 && errno != EINTR) {
			timed_out = 1; /* cannot watch it: treat like a hang */
			break;
		}
		if (n <= 0)
			continue;
		if (open_out && pf[0].revents)
			open_out = drain(op[0], &out, &outlen, &outcap, EX_OUT_MAX);
		if (open_err && pf[1].revents)
			open_err = drain(ep[0], &etext, &elen, &ecap, EX_ERRTEXT_MAX - 1);
	}
	if (timed_out) {
		kill(-pid, SIGKILL);
		kill(pid, SIGKILL);
		wait_for(pid);
		rc = ex__fail(err, -ETIMEDOUT, "%s: no answer within %d ms; killed", name, s->timeout_ms);
		goto out;
	}
	/* both pipes are closed: the command has ended (or is about to) */
	int status = wait_for(pid);
	if (status == -1) {
		rc = ex__fail(err, -ECHILD, "%s: its exit status was taken by someone else", name);
		goto out;
	}
	r->status = status;
	if (out == NULL)
		out = calloc(1, 1);
	if (out == NULL) {
		rc = ex__fail(err, -ENOMEM, "%s: out of memory", name);
		goto out;
	}
	out[outlen] = '\0';
	r->out = out;
	r->outlen = outlen;
	out = NULL;
	if (etext)
		memcpy(r->err, etext, elen);
	r->err[elen] = '\0';
out:
	for (int i = 0; i < 2; i++) {
		if (op[i] >= 0)
			close(op[i]);
		if (ep[i] >= 0)
			close(ep[i]);
	}
	free(out);
	free(etext);
	free(argv);
	return rc;
}

/* A command's stderr as one line for a message: line breaks become "; ",
 * trailing white space goes. */
static void one_line(const char *text, char *buf, size_t size)
{
	size_t n = 0;
	for (const char *p = text; *p && n + 3 < size; p++) {
		if (*p == '\n' || *p == '\r') {
			while (p[1] == '\n' || p[1] == '\r')
				p++;
			if (n > 0 && p[1] != '\0') {
				buf[n++] = ';';
				buf[n++] = ' ';
			}
		} else {
			buf[n++] = isprint((unsigned char)*p) || *p == '\t' ? *p : '?';
		}
	}
	while (n > 0 && isspace((unsigned char)buf[n - 1]))
		n--;
	buf[n] = '\0';
}

/* A failed command as an error: -EAGAIN when Slurm's controller could not
 * be reached (worth trying again later), else -EIO; err names the command,
 * its exit status and what it said. */
static int cmd_failed(const char *name, const struct cmd_result *r, char *err)
{
	char said[BASE_ERR_LEN];
	one_line(r->err[0] ? r->err : r->out ? r->out : "", said, sizeof said);
	int rc = strstr(r->err, "Unable to contact slurm controller") || strstr(r->err, "Socket timed out") ||
	                 strstr(r->err, "Connection refused") || strstr(r->err, "temporarily unavailable")
	             ? -EAGAIN
	             : -EIO;
	if (WIFEXITED(r->status))
		return ex__fail(err, rc, "%s: exit %d: %s", name, WEXITSTATUS(r->status), said[0] ? said : "(no message)");
	return ex__fail(err, rc, "%s: killed by signal %d: %s", name, WIFSIGNALED(r->status) ? WTERMSIG(r->status) : 0,
	            said[0] ? said : "(no message)");
}

/* 1 when a command exited 0. */
static int cmd_ok(const struct cmd_result *r)
{
	return WIFEXITED(r->status) && WEXITSTATUS(r->status) == 0;
}

/* A growing string for the job script. */
struct text {
	char *s;    /* NUL-terminated (malloc'd), NULL after a failed allocation */
	size_t len; /* bytes in s */
	size_t cap; /* allocated */
	int bad;    /* an allocation failed */
};

/* Append n bytes of p. */
static void text_add(struct text *t, const char *p, size_t n)
{
	if (t->bad)
		return;
	if (t->len + n + 1 > t->cap) {
		size_t cap = t->cap ? t->cap : 1024;
		while (cap < t->len + n + 1)
			cap *= 2;
		char *s = realloc(t->s, cap);
		if (s == NULL) {
			t->bad = 1;
			return;
		}
		t->s = s;
		t->cap = cap;
	}
	memcpy(t->s + t->len, p, n);
	t->len += n;
	t->s[t->len] = '\0';
}

/* Append a formatted string. */
static void text_printf(struct text *t, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void text_printf(struct text *t, const char *fmt, ...)
{
	char buf[512];
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(buf, sizeof buf, fmt, ap);
	va_end(ap);
	if (n < 0 || (size_t)n >= sizeof buf)
		t->bad = 1;
	else
		text_add(t, buf, (size_t)n);
}

/* Append s in single quotes for /bin/sh: a ' inside becomes '\''. */
static void text_sh_quote(struct text *t, const char *s)
{
	text_add(t, "'", 1);
	for (const char *p = s; *p; p++)
		if (*p == '\'')
			text_add(t, "'\\''", 4);
		else
			text_add(t, p, 1);
	text_add(t, "'", 1);
}

/* Append s in single quotes for an #SBATCH line, which sbatch parses
 * itself: quotes group, and a backslash escapes the next character even
 * inside them; so ' becomes '\'' as for the shell and \ becomes \\. */
static void text_sbatch_quote(struct text *t, const char *s)
{
	text_add(t, "'", 1);
	for (const char *p = s; *p; p++)
		if (*p == '\'')
			text_add(t, "'\\''", 4);
		else if (*p == '\\')
			text_add(t, "\\\\", 2);
		else
			text_add(t, p, 1);
	text_add(t, "'", 1);
}

/* path made absolute against the working directory when it is relative
 * (the job runs elsewhere): 0 and out, or -errno. */
static int absolute(const char *path, char out[PATH_MAX])
{
	int n;
	if (path[0] == '/') {
		n = snprintf(out, PATH_MAX, "%s", path);
	} else {
		char cwd[PATH_MAX];
		if (getcwd(cwd, sizeof cwd) == NULL)
			return -errno;
		n = snprintf(out, PATH_MAX, "%s/%s", cwd, path);
	}
	return n < 0 || n >= PATH_MAX ? -ENAMETOOLONG : 0;
}

/* The job script of run_id (malloc'd), or NULL when out of memory. */
static char *job_script(const struct ex_slurm *s, int64_t run_id, const char *dir, const char *sim)
{
	struct text t = {0};
	text_printf(&t, "#!/bin/sh\n");
	text_printf(&t, "#SBATCH --job-name=htat-%lld\n", (long long)run_id);
	char out[PATH_MAX + 16];
	snprintf(out, sizeof out, "%s/slurm.out", dir);
	text_printf(&t, "#SBATCH --output=");
	text_sbatch_quote(&t, out);
	text_printf(&t, "\n#SBATCH --chdir=");
	text_sbatch_quote(&t, dir);
	text_printf(&t, "\n");
	if (s->c.partition[0])
		text_printf(&t, "#SBATCH --partition=%s\n", s->c.partition);
	if (s->c.account[0])
		text_printf(&t, "#SBATCH --account=%s\n", s->c.account);
	if (s->c.time_limit_min > 0)
		text_printf(&t, "#SBATCH --time=%d\n", s->c.time_limit_min);
	if (s->c.mem_mb > 0)
		text_printf(&t, "#SBATCH --mem=%dM\n", s->c.mem_mb);
	text_printf(&t, "#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n");
	text_printf(&t, "# htatd run %lld: htat-sim in this directory, progress lines appended to ./progress\n",
	            (long long)run_id);
	/* Slurm falls back to /tmp when --chdir fails; the run must not */
	text_printf(&t, "cd ");
	text_sh_quote(&t, dir);
	text_printf(&t, " || exit 1\n");
	text_printf(&t, "exec 3>>progress\n");
	if (s->c.models_dir[0]) {
		text_printf(&t, "HTAT_MODELS=");
		text_sh_quote(&t, s->c.models_dir);
		text_printf(&t, "\nexport HTAT_MODELS\n");
	}
	text_printf(&t, "exec ");
	text_sh_quote(&t, sim);
	text_printf(&t, " run --setup setup.json --out out --progress-fd 3 >stdout.log 2>stderr.log\n");
	if (t.bad) {
		free(t.s);
		return NULL;
	}
	return t.s;
}

/* Write text to dir/name (created with mode, truncated).  0 or -errno. */
static int write_file(const char *dir, const char *name, const char *text, mode_t mode)
{
	char path[PATH_MAX];
	int n = snprintf(path, sizeof path, "%s/%s", dir, name);
	if (n < 0 || n >= (int)sizeof path)
		return -ENAMETOOLONG;
	int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOFOLLOW, mode);
	if (fd < 0)
		return -errno;
	size_t len = strlen(text), off = 0;
	int rc = fchmod(fd, mode) != 0 ? -errno : 0;
	while (rc == 0 && off < len) {
		ssize_t w = write(fd, text + off, len - off);
		if (w < 0 && errno == EINTR)
			continue;
		if (w <= 0)
			rc = w < 0 ? -errno : -EIO;
		else
			off += (size_t)w;
	}
	if (close(fd) != 0 && rc == 0)
		rc = -errno;
	return rc;
}

/* Remove dir/out and everything in it, if there (results of an earlier
 * attempt must not pass for this one's).  0 or -errno. */
static int remove_out(const char *dir)
{
	char path[PATH_MAX];
	int n = snprintf(path, sizeof path, "%s/out", dir);
	if (n < 0 || n >= (int)sizeof path)
		return -ENAMETOOLONG;
	int rc = base_remove_dir(path);
	return rc == -ENOENT ? 0 : rc;
}

/* Parse sbatch --parsable's answer ("jobid" or "jobid;cluster", on its
 * last non-empty line): 0 and jobid, or -EPROTO. */
static int parse_parsable(const char *out, char jobid[EX_JOBID_LEN])
{
	const char *line = NULL, *p = out;
	while (*p) {
		const char *e = strchr(p, '\n');
		size_t n = e ? (size_t)(e - p) : strlen(p);
		int blank = 1;
		for (size_t i = 0; i < n; i++)
			if (!isspace((unsigned char)p[i]))
				blank = 0;
		if (!blank)
			line = p;
		if (e == NULL)
			break;
		p = e + 1;
	}
	if (line == NULL)
		return -EPROTO;
	while (isspace((unsigned char)*line))
		line++;
	size_t n = strcspn(line, ";\r\n \t");
	if (n == 0 || n >= EX_JOBID_LEN)
		return -EPROTO;
	char id[EX_JOBID_LEN];
	memcpy(id, line, n);
	id[n] = '\0';
	if (!valid_jobid(id))
		return -EPROTO;
	memcpy(jobid, id, n + 1);
	return 0;
}

/* Submit one run (see ex.h): run_dir is created (mode 0700, parents too),
 * an out/ of an earlier attempt removed, progress emptied, setup.json
 * (0600) and job.sh (0700) written, then `sbatch --parsable job.sh`.  The
 * script also sends htat-sim's stdout and stderr to stdout.log and
 * stderr.log (for ex_outcome_read); Slurm's own messages go to slurm.out.
 * Relative run_dir and sim_path are made absolute against the working
 * directory.  0 and jobid; -EINVAL for a path with a line break;
 * -EAGAIN when the controller cannot be reached, -EIO when sbatch refused
 * (its message in err), -ETIMEDOUT, -EPROTO for an answer without a job
 * id, other -errno for the files. */
int ex_slurm_submit(struct ex_slurm *s, int64_t run_id, const char *run_dir, const char *setup_json,
                    char jobid[EX_JOBID_LEN], char *err)
{
	if (s == NULL || run_dir == NULL || run_dir[0] == '\0' || setup_json == NULL || jobid == NULL)
		return ex__fail(err, -EINVAL, "ex_slurm_submit: run_dir and setup_json are required");
	if (strpbrk(run_dir, "\n\r"))
		return ex__fail(err, -EINVAL, "%s: a run directory with a line break cannot go into a job script", run_dir);
	char dir[PATH_MAX], sim[PATH_MAX], script[PATH_MAX + 16];
	int rc = absolute(run_dir, dir);
	if (rc == 0)
		rc = absolute(s->c.sim_path, sim);
	if (rc != 0)
		return ex__fail(err, rc, "%s: %s", run_dir, strerror(-rc));
	if (strlen(dir) + 16 >= PATH_MAX)
		return ex__fail(err, -ENAMETOOLONG, "%s: %s", dir, strerror(ENAMETOOLONG));
	rc = base_mkdir_p(dir, 0700);
	if (rc != 0)
		return ex__fail(err, rc, "%s: cannot create the run directory: %s", dir, strerror(-rc));
	rc = remove_out(dir);
	if (rc != 0)
		return ex__fail(err, rc, "%s/out: cannot remove the old results: %s", dir, strerror(-rc));
	rc = write_file(dir, "progress", "", 0600);
	if (rc == 0)
		rc = write_file(dir, "setup.json", setup_json, 0600);
	if (rc != 0)
		return ex__fail(err, rc, "%s: %s", dir, strerror(-rc));
	char *text = job_script(s, run_id, dir, sim);
	if (text == NULL)
		return ex__fail(err, -ENOMEM, "%s: out of memory", dir);
	rc = write_file(dir, "job.sh", text, 0700);
	free(text);
	if (rc != 0)
		return ex__fail(err, rc, "%s/job.sh: %s", dir, strerror(-rc));
	snprintf(script, sizeof script, "%s/job.sh", dir);
	const char *args[] = {"--parsable", script, NULL};
	struct cmd_result r;
	rc = run_cmd(s, CMD_SBATCH, args, &r, err);
	if (rc != 0)
		return rc;
	if (!cmd_ok(&r))
		rc = cmd_failed("sbatch", &r, err);
	else if (parse_parsable(r.out, jobid) != 0) {
		char said[BASE_ERR_LEN];
		one_line(r.out, said, sizeof said);
		rc = ex__fail(err, -EPROTO, "sbatch: no job id in its answer: '%.160s'", said);
	}
	free(r.out);
	return rc;
}

/* Copy at most size-1 bytes of n bytes at p into dst. */
static void copy_n(char *dst, size_t size, const char *p, size_t n)
{
	if (n >= size)
		n = size - 1;
	memcpy(dst, p, n);
	dst[n] = '\0';
}

/* Slurm's "None" (and "(null)") reason as "". */
static void set_reason(char reason[64], const char *p, size_t n)
{
	if ((n == 4 && memcmp(p, "None", 4) == 0) || (n == 6 && memcmp(p, "(null)", 6) == 0))
		n = 0;
	copy_n(reason, 64, p, n);
}

/* The job with this id among jobs, or NULL. */
static struct ex_slurm_job *job_by_id(struct ex_slurm_job *jobs, int n, const char *id, size_t idlen)
{
	for (int i = 0; i < n; i++)
		if (strlen(jobs[i].jobid) == idlen && memcmp(jobs[i].jobid, id, idlen) == 0)
			return &jobs[i];
	return NULL;
}

/* Apply squeue's "%i|%T|%r" lines to jobs; seen[i] = 1 for those listed. */
static void parse_squeue(const char *out, struct ex_slurm_job *jobs, int n, char *seen)
{
	for (const char *p = out; *p;) {
		const char *e = strchr(p, '\n');
		size_t len = e ? (size_t)(e - p) : strlen(p);
		while (len > 0 && (p[len - 1] == '\r' || p[len - 1] == ' '))
			len--;
		const char *b1 = memchr(p, '|', len);
		const char *b2 = b1 ? memchr(b1 + 1, '|', len - (size_t)(b1 + 1 - p)) : NULL;
		if (b2) {
			const char *id = p;
			size_t idlen = (size_t)(b1 - p);
			while (idlen > 0 && *id == ' ')
				id++, idlen--;
			struct ex_slurm_job *j = job_by_id(jobs, n, id, idlen);
			size_t slen = (size_t)(b2 - b1 - 1);
			if (j && slen > 0 && slen < sizeof j->state) {
				copy_n(j->state, sizeof j->state, b1 + 1, slen);
				set_reason(j->reason, b2 + 1, len - (size_t)(b2 + 1 - p));
				seen[j - jobs] = 1;
			}
		}
		if (e == NULL)
			break;
		p = e + 1;
	}
}

/* The value of key (e.g. "JobState=") in one `scontrol -o` line: its first
 * occurrence at the start or after a space, up to the next space.  1 and
 * *v, *vlen, or 0. */
static int field(const char *line, size_t len, const char *key, const char **v, size_t *vlen)
{
	size_t klen = strlen(key);
	for (size_t i = 0; i + klen <= len; i++) {
		if ((i == 0 || line[i - 1] == ' ') && memcmp(line + i, key, klen) == 0) {
			const char *s = line + i + klen;
			size_t n = 0;
			while (i + klen + n < len && s[n] != ' ')
				n++;
			*v = s;
			*vlen = n;
			return 1;
		}
	}
	return 0;
}

/* Apply `scontrol -o show job ID`'s answer to j: the line whose JobId= is
 * j's.  1 when found, 0 when not there. */
static int parse_scontrol(const char *out, struct ex_slurm_job *j)
{
	for (const char *p = out; *p;) {
		const char *e = strchr(p, '\n');
		size_t len = e ? (size_t)(e - p) : strlen(p);
		const char *v;
		size_t vlen;
		if (field(p, len, "JobId=", &v, &vlen) && vlen == strlen(j->jobid) && memcmp(v, j->jobid, vlen) == 0 &&
		    field(p, len, "JobState=", &v, &vlen) && vlen > 0 && vlen < sizeof j->state) {
			copy_n(j->state, sizeof j->state, v, vlen);
			j->reason[0] = '\0';
			if (field(p, len, "Reason=", &v, &vlen))
				set_reason(j->reason, v, vlen);
			if (field(p, len, "ExitCode=", &v, &vlen)) {
				char buf[32];
				copy_n(buf, sizeof buf, v, vlen);
				int code = 0, sig = 0;
				if (sscanf(buf, "%d:%d", &code, &sig) >= 1) {
					j->exit_code = code;
					j->signal = sig;
				}
			}
			return 1;
		}
		if (e == NULL)
			break;
		p = e + 1;
	}
	return 0;
}

/* 1 when a command's stderr says Slurm does not know the job. */
static int says_unknown(const struct cmd_result *r)
{
	return strstr(r->err, "Invalid job id") != NULL;
}

/* Ask Slurm for the state of n jobs (see ex.h): one squeue for all of
 * them, then one `scontrol -o show job` per job that squeue no longer
 * lists or lists in a final state (for its ExitCode).  A job neither
 * knows gets "UNKNOWN".  0; -EINVAL for a malformed job id; -EAGAIN,
 * -EIO, -ETIMEDOUT when a command fails for another reason than an
 * unknown job (then no job is changed to UNKNOWN: a controller that does
 * not answer must not end runs).  The out fields of jobs are written only
 * on success. */
int ex_slurm_query(struct ex_slurm *s, struct ex_slurm_job *jobs, int n, char *err)
{
	if (n <= 0)
		return 0;
	if (s == NULL || jobs == NULL)
		return ex__fail(err, -EINVAL, "ex_slurm_query: no jobs");
	size_t listlen = 0;
	for (int i = 0; i < n; i++) {
		if (!valid_jobid(jobs[i].jobid))
			return ex__fail(err, -EINVAL, "ex_slurm_query: '%.32s' is not a Slurm job id", jobs[i].jobid);
		listlen += strlen(jobs[i].jobid) + 1;
	}
	struct ex_slurm_job *tmp = calloc((size_t)n, sizeof *tmp);
	char *seen = calloc((size_t)n, 1);
	char *list = malloc(listlen);
	if (tmp == NULL || seen == NULL || list == NULL) {
		free(tmp);
		free(seen);
		free(list);
		return ex__fail(err, -ENOMEM, "ex_slurm_query: out of memory");
	}
	size_t off = 0;
	for (int i = 0; i < n; i++) {
		memcpy(tmp[i].jobid, jobs[i].jobid, EX_JOBID_LEN);
		size_t k = strlen(jobs[i].jobid);
		if (i > 0)
			list[off++] = ',';
		memcpy(list + off, jobs[i].jobid, k);
		off += k;
	}
	list[off] = '\0';
	const char *qargs[] = {"-h", "-j", list, "-o", "%i|%T|%r", NULL};
	struct cmd_result r;
	int rc = run_cmd(s, CMD_SQUEUE, qargs, &r, err);
	if (rc == 0) {
		/* squeue fails with "Invalid job id" when none of the ids is known */
		if (cmd_ok(&r))
			parse_squeue(r.out, tmp, n, seen);
		else if (!says_unknown(&r))
			rc = cmd_failed("squeue", &r, err);
		free(r.out);
	}
	for (int i = 0; rc == 0 && i < n; i++) {
		if (seen[i] && !ex_slurm_final(tmp[i].state))
			continue;
		const char *cargs[] = {"-o", "show", "job", tmp[i].jobid, NULL};
		rc = run_cmd(s, CMD_SCONTROL, cargs, &r, err);
		if (rc != 0)
			break;
		if (cmd_ok(&r) && parse_scontrol(r.out, &tmp[i]))
			; /* state, reason, exit code from scontrol */
		else if ((cmd_ok(&r) || says_unknown(&r)) && !seen[i])
			snprintf(tmp[i].state, sizeof tmp[i].state, "UNKNOWN");
		else if (!cmd_ok(&r) && !says_unknown(&r))
			rc = cmd_failed("scontrol", &r, err);
		/* else: squeue's final state stands, without an exit code (it left scontrol meanwhile) */
		free(r.out);
	}
	if (rc == 0)
		for (int i = 0; i < n; i++) {
			memcpy(jobs[i].state, tmp[i].state, sizeof jobs[i].state);
			memcpy(jobs[i].reason, tmp[i].reason, sizeof jobs[i].reason);
			jobs[i].exit_code = tmp[i].exit_code;
			jobs[i].signal = tmp[i].signal;
		}
	free(tmp);
	free(seen);
	free(list);
	return rc;
}

/* The states after which a job does not run any more. */
static const char *const final_states[] = {"COMPLETED", "FAILED",    "TIMEOUT",   "OUT_OF_MEMORY",
                                           "NODE_FAIL", "PREEMPTED", "CANCELLED", "BOOT_FAIL",
                                           "DEADLINE",  "REVOKED",   "UNKNOWN"};

/* 1 when state is final (see ex.h): COMPLETED, FAILED, TIMEOUT,
 * OUT_OF_MEMORY, NODE_FAIL, PREEMPTED, CANCELLED, BOOT_FAIL, DEADLINE,
 * REVOKED or UNKNOWN; every other state (PENDING, RUNNING, COMPLETING,
 * REQUEUED, SUSPENDED, ... and states this file does not know) is not. */
int ex_slurm_final(const char *state)
{
	if (state == NULL)
		return 0;
	for (size_t i = 0; i < sizeof final_states / sizeof final_states[0]; i++)
		if (strcmp(state, final_states[i]) == 0)
			return 1;
	return 0;
}

/* Copy a constant reason. */
static void put_reason(char *reason, size_t len, const char *what)
{
	if (reason && len > 0)
		snprintf(reason, len, "%s", what);
}

/* What a final job means for its run (see ex.h).  COMPLETED with 0:0 is
 * EX_DONE (reason ""); COMPLETED or FAILED with a non-zero exit code is
 * EX_FAILED "nonzero_exit", with a signal and exit 0 "signal"; TIMEOUT
 * "timeout"; OUT_OF_MEMORY "oom"; CANCELLED is EX_CANCELED "canceled";
 * NODE_FAIL and BOOT_FAIL are EX_REQUEUE "node_fail", PREEMPTED
 * EX_REQUEUE "preempted"; UNKNOWN, FAILED 0:0, DEADLINE, REVOKED and a
 * job that has not ended are EX_FAILED "slurm".  The message names the
 * job, Slurm's state, the exit code and Slurm's reason. */
enum ex_verdict ex_slurm_verdict(const struct ex_slurm_job *j, char *reason, size_t reasonlen, char *message,
                                 size_t messagelen)
{
	const char *st = j->state;
	char why[80] = "";
	if (j->reason[0])
		snprintf(why, sizeof why, " (%s)", j->reason);
	char msg[BASE_ERR_LEN];
	enum ex_verdict v;
	if (strcmp(st, "UNKNOWN") == 0) {
		v = EX_FAILED;
		put_reason(reason, reasonlen, "slurm");
		snprintf(msg, sizeof msg, "Slurm no longer knows job %s", j->jobid);
	} else if ((strcmp(st, "COMPLETED") == 0 || strcmp(st, "FAILED") == 0) &&
	           (j->exit_code != 0 || j->signal != 0)) {
		v = EX_FAILED;
		if (j->exit_code != 0) {
			put_reason(reason, reasonlen, "nonzero_exit");
			snprintf(msg, sizeof msg, "Slurm job %s ended %s with exit code %d%s", j->jobid, st,
			         j->exit_code, why);
		} else {
			put_reason(reason, reasonlen, "signal");
			snprintf(msg, sizeof msg, "Slurm job %s ended %s, killed by signal %d%s", j->jobid, st,
			         j->signal, why);
		}
	} else if (strcmp(st, "COMPLETED") == 0) {
		v = EX_DONE;
		put_reason(reason, reasonlen, "");
		snprintf(msg, sizeof msg, "Slurm job %s COMPLETED", j->jobid);
	} else if (strcmp(st, "TIMEOUT") == 0) {
		v = EX_FAILED;
		put_reason(reason, reasonlen, "timeout");
		snprintf(msg, sizeof msg, "Slurm job %s ended TIMEOUT: over its time limit%s", j->jobid, why);
	} else if (strcmp(st, "OUT_OF_MEMORY") == 0) {
		v = EX_FAILED;
		put_reason(reason, reasonlen, "oom");
		snprintf(msg, sizeof msg, "Slurm job %s ended OUT_OF_MEMORY: over its memory limit%s", j->jobid, why);
	} else if (strcmp(st, "CANCELLED") == 0) {
		v = EX_CANCELED;
		put_reason(reason, reasonlen, "canceled");
		snprintf(msg, sizeof msg, "Slurm job %s was CANCELLED%s", j->jobid, why);
	} else if (strcmp(st, "NODE_FAIL") == 0 || strcmp(st, "BOOT_FAIL") == 0 || strcmp(st, "PREEMPTED") == 0) {
		v = EX_REQUEUE;
		put_reason(reason, reasonlen, st[0] == 'P' ? "preempted" : "node_fail");
		snprintf(msg, sizeof msg, "Slurm job %s ended %s%s; the run is submitted again", j->jobid, st, why);
	} else if (ex_slurm_final(st)) {
		v = EX_FAILED;
		put_reason(reason, reasonlen, "slurm");
		snprintf(msg, sizeof msg, "Slurm job %s ended %s%s", j->jobid, st, why);
	} else {
		v = EX_FAILED;
		put_reason(reason, reasonlen, "slurm");
		snprintf(msg, sizeof msg, "Slurm job %s has not ended (%s)", j->jobid, st[0] ? st : "no state");
	}
	if (message && messagelen > 0)
		snprintf(message, messagelen, "%s", msg);
	return v;
}

/* Cancel a job with scancel (see ex.h).  scancel of a job that has ended
 * or that Slurm no longer knows succeeds quietly; its verdict comes with
 * the next query.  0; -EINVAL for a malformed id; -EAGAIN, -EIO,
 * -ETIMEDOUT with err when scancel fails. */
int ex_slurm_cancel(struct ex_slurm *s, const char *jobid, char *err)
{
	if (s == NULL || jobid == NULL || !valid_jobid(jobid))
		return ex__fail(err, -EINVAL, "ex_slurm_cancel: '%.32s' is not a Slurm job id", jobid ? jobid : "");
	const char *args[] = {jobid, NULL};
	struct cmd_result r;
	int rc = run_cmd(s, CMD_SCANCEL, args, &r, err);
	if (rc != 0)
		return rc;
	if (!cmd_ok(&r) && !says_unknown(&r))
		rc = cmd_failed("scancel", &r, err);
	free(r.out);
	return rc;
}

/* One complete line: 1 and *v when it is "progress F" with 0 <= F <= 1. */
static int parse_progress(const char *s, size_t n, double *v)
{
	static const char prefix[] = "progress ";
	char buf[64];
	if (n >= sizeof buf || n <= sizeof prefix - 1 || memcmp(s, prefix, sizeof prefix - 1) != 0)
		return 0;
	memcpy(buf, s + sizeof prefix - 1, n - (sizeof prefix - 1));
	buf[n - (sizeof prefix - 1)] = '\0';
	if (buf[0] == ' ' || buf[0] == '\t')
		return 0;
	char *end;
	errno = 0;
	double f = strtod(buf, &end);
	if (errno != 0 || end == buf || (*end != '\0' && strcmp(end, "\r") != 0) || !(f >= 0 && f <= 1))
		return 0;
	*v = f;
	return 1;
}

/* The newest progress in run_dir/progress (see ex.h): the last complete
 * line (ended by '\n') of the form "progress F" among the file's last
 * 4 KiB; a line still being written and malformed lines are passed over.
 * 1 and *p, 0 when there is none yet (or no file), -errno when the file
 * cannot be read. */
int ex_slurm_progress(const char *run_dir, double *p)
{
	char path[PATH_MAX];
	int n = snprintf(path, sizeof path, "%s/progress", run_dir);
	if (n < 0 || n >= (int)sizeof path)
		return -ENAMETOOLONG;
	int fd = open(path, O_RDONLY | O_CLOEXEC | O_NOFOLLOW | O_NONBLOCK); /* a FIFO must not block the loop */
	if (fd < 0)
		return errno == ENOENT ? 0 : -errno;
	struct stat st;
	int rc = fstat(fd, &st) != 0 ? -errno : !S_ISREG(st.st_mode) ? -EINVAL : 0;
	if (rc != 0) {
		close(fd);
		return rc;
	}
	char buf[EX_PROGRESS_TAIL + 1];
	off_t off = st.st_size > EX_PROGRESS_TAIL ? st.st_size - EX_PROGRESS_TAIL : 0;
	size_t got = 0;
	for (;;) {
		ssize_t r = pread(fd, buf + got, EX_PROGRESS_TAIL - got, off + (off_t)got);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0) {
			int e = errno;
			close(fd);
			return -e;
		}
		if (r == 0 || (got += (size_t)r) == EX_PROGRESS_TAIL)
			break;
	}
	close(fd);
	/* from the last '\n' backwards; what follows it is a line not yet ended */
	size_t end = got;
	while (end > 0 && buf[end - 1] != '\n')
		end--;
	while (end > 0) {
		size_t lineend = end - 1; /* at its '\n' */
		size_t start = lineend;
		while (start > 0 && buf[start - 1] != '\n')
			start--;
		/* the first line of a cut read may be partial: only trust it when the read began the file */
		if ((start > 0 || off == 0) && parse_progress(buf + start, lineend - start, p))
			return 1;
		end = start;
	}
	return 0;
}

/* ------------------------------------------------------------------------ */
/* The executor                                                              */
/* ------------------------------------------------------------------------ */

struct slurm_run {
	struct ex_run head;    /* key: the job id; what: "Slurm job ID" */
	int stopped;           /* htatd asked for its end (scancel) */
	int progress_new;      /* head.progress changed: an EX_EV_PROGRESS is due */
	int ended;             /* the job is final: an EX_EV_END with out is due */
	struct ex_outcome out; /* when ended */
};

static void slurm_describe(const struct ex_executor *x, const char *runs_dir, char *buf, size_t len)
{
	const struct ex_slurm *s = (const struct ex_slurm *)x;
	snprintf(buf, len, "executor slurm: partition %s, runs in %s (a filesystem the compute nodes must share)",
		 s->c.partition[0] ? s->c.partition : "(default)", runs_dir);
}

/* A new run handle following job. */
static struct ex_run *follow(struct ex_slurm *s, int64_t run_id, const char *run_dir, const char *job)
{
	struct slurm_run *r = base_xcalloc(1, sizeof *r);
	r->head.x = &s->head;
	r->head.id = run_id;
	r->head.dir = base_xstrdup(run_dir);
	r->head.fd = -1;
	snprintf(r->head.key, sizeof r->head.key, "%s", job);
	snprintf(r->head.what, sizeof r->head.what, "Slurm job %s", job);
	ex__list_add(&s->runs, &r->head);
	return &r->head;
}

static int slurm_start(struct ex_executor *x, int64_t run_id, const char *run_dir, const char *setup_json,
		       struct ex_run **out, char *err)
{
	struct ex_slurm *s = (struct ex_slurm *)x;
	char job[EX_JOBID_LEN] = "";
	int rc = ex_slurm_submit(s, run_id, run_dir, setup_json, job, err);
	if (rc != 0)
		return rc;
	*out = follow(s, run_id, run_dir, job);
	return 0;
}

static int slurm_reattach(struct ex_executor *x, int64_t run_id, const char *run_dir, const char *key,
			  struct ex_run **out, char *err)
{
	if (!valid_jobid(key))
		return ex__fail(err, -EINVAL, "'%.32s' is not a Slurm job id", key);
	*out = follow((struct ex_slurm *)x, run_id, run_dir, key);
	return 0;
}

/* scancel now (Slurm ends the job; grace_s is Slurm's KillWait), and ask
 * again soon. */
static int slurm_stop(struct ex_run *run, double grace_s, char *err)
{
	(void)grace_s;
	struct slurm_run *r = (struct slurm_run *)run;
	struct ex_slurm *s = (struct ex_slurm *)run->x;
	r->stopped = 1;
	double soon = base_mono_s() + 0.5;
	if (s->next_poll > soon)
		s->next_poll = soon;
	return ex_slurm_cancel(s, run->key, err);
}

/* The outcome of r's final job j: the run's files for a COMPLETED one,
 * else Slurm's verdict (reason, message, state, job) over what the files
 * say (stderr tail, an invalid setup). */
static void job_outcome(struct slurm_run *r, const struct ex_slurm_job *j)
{
	char reason[32] = "", msg[256] = "";
	enum ex_verdict v = ex_slurm_verdict(j, reason, sizeof reason, msg, sizeof msg);
	struct ex_outcome *o = &r->out;
	int status = W_EXITCODE(j->exit_code & 0xff, j->signal & 0x7f);
	base_log_debug("run %" PRId64 ": Slurm job %s ended %s", r->head.id, r->head.key, j->state);
	if (v == EX_DONE) {
		ex_outcome_from_dir(r->head.dir, 0, o);
		return;
	}
	/* keep nothing of the files but the error */
	ex_outcome_read(r->head.dir, status ? status : W_EXITCODE(1, 0), &o->summary, &o->series, &o->error);
	json_decref(o->summary);
	q_series_free(o->series);
	o->summary = NULL;
	o->series = NULL;
	o->ok = 0;
	if (!o->error)
		o->error = json_object();
	json_object_set_new(o->error, "reason", json_string(reason));
	json_object_set_new(o->error, "message", json_string(msg));
	json_object_set_new(o->error, "slurm_state", json_string(j->state));
	json_object_set_new(o->error, "slurm_job", json_string(r->head.key));
	o->requeue = v == EX_REQUEUE;
	if (v == EX_CANCELED && !r->stopped)
		base_log_warn("run %" PRId64 ": Slurm job %s was canceled outside htatd", r->head.id, r->head.key);
}

/* One query of the cluster for every job followed: progress from the
 * files, outcomes of the final jobs (handed out by slurm_poll). */
static void query_all(struct ex_slurm *s)
{
	int n = s->runs.n;
	struct ex_slurm_job *jobs = base_xcalloc((size_t)n, sizeof *jobs);
	for (int i = 0; i < n; i++)
		snprintf(jobs[i].jobid, sizeof jobs[i].jobid, "%s", s->runs.v[i]->key);
	char e[BASE_ERR_LEN] = "";
	if (ex_slurm_query(s, jobs, n, e) != 0) {
		base_log_warn("slurm: cannot query %d jobs: %s", n, e);
		free(jobs);
		return;
	}
	for (int i = 0; i < n; i++) {
		struct slurm_run *r = (struct slurm_run *)s->runs.v[i];
		double p;
		if (ex_slurm_progress(r->head.dir, &p) == 1 && p != r->head.progress) {
			r->head.progress = p;
			r->progress_new = 1;
		}
		if (!r->ended && ex_slurm_final(jobs[i].state)) {
			job_outcome(r, &jobs[i]);
			r->ended = 1;
		}
	}
	free(jobs);
}

/* Every poll_s a query; then the events it produced, one at a time. */
static int slurm_poll(struct ex_executor *x, double now, struct ex_event *ev)
{
	struct ex_slurm *s = (struct ex_slurm *)x;
	if (now >= s->next_poll) {
		s->next_poll = now + s->c.poll_s;
		if (s->runs.n > 0)
			query_all(s);
	}
	for (int i = 0; i < s->runs.n; i++) {
		struct slurm_run *r = (struct slurm_run *)s->runs.v[i];
		if (r->progress_new) {
			r->progress_new = 0;
			ev->kind = EX_EV_PROGRESS;
			ev->run = &r->head;
			return 1;
		}
		if (r->ended) {
			ex__list_drop(&s->runs, &r->head);
			ev->kind = EX_EV_END;
			ev->run = &r->head;
			ev->out = r->out;
			memset(&r->out, 0, sizeof r->out);
			return 1;
		}
	}
	return 0;
}

static void slurm_run_free(struct ex_run *run)
{
	struct slurm_run *r = (struct slurm_run *)run;
	ex__list_drop(&((struct ex_slurm *)run->x)->runs, run);
	ex_outcome_clear(&r->out);
	free(r->head.dir);
	free(r);
}

static void slurm_free(struct ex_executor *x)
{
	ex_slurm_free((struct ex_slurm *)x);
}

static const struct ex_ops slurm_ops = {
	.kind = "slurm",
	.detached = 1,
	.describe = slurm_describe,
	.start = slurm_start,
	.reattach = slurm_reattach,
	.stop = slurm_stop,
	.poll = slurm_poll,
	.run_free = slurm_run_free,
	.free = slurm_free,
};

/* The slurm executor on c (see ex.h and ex_slurm_new). */
struct ex_executor *ex__slurm_new(const struct ex_slurm_config *c, char *err)
{
	struct ex_slurm *s = ex_slurm_new(c, err);
	return s ? &s->head : NULL;
}
