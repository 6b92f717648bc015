/*
 * ex_child.c -- the one way daemon/exec starts a process: a worker
 * (`htat-sim run`, ex_local.c) or a Slurm command (sbatch, squeue,
 * scontrol, scancel, ex_slurm.c).  The parent blocks its signals around
 * fork; the child resets signal dispositions and mask, starts a session of
 * its own, optionally arms PR_SET_PDEATHSIG, changes directory, sets up
 * fds 0-2 (and 3), closes every other descriptor, takes its limits and
 * its nice value and execs (docs/design.md §2, style rule 11).  A failure on the way comes back
 * through a close-on-exec pipe, so that ex_child_start fails
 * synchronously.  Between fork and exec the child calls only
 * async-signal-safe functions.  Nothing here waits for a process that
 * started, reads its output, or keeps state.
 */
#include "ex_int.h"

#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

extern char **environ;

/* Where the child's own descriptors are parked before they are put in
 * place: above every target (0-3) and the status pipe's final place. */
#define EX_CHILD_PARK 10

/* The steps of the child, for the parent's message. */
enum { STEP_SIGNALS, STEP_SESSION, STEP_PDEATHSIG, STEP_CHDIR, STEP_FDS, STEP_LIMITS, STEP_NICE, STEP_EXEC, STEP_N };
static const char *const step_names[STEP_N] = {"signals", "setsid", "prctl", "chdir", "descriptors", "setrlimit",
					       "setpriority", "exec"};

/* In the child: report errno and the step on the status pipe and end. */
static void child_fail(int sfd, int step) __attribute__((noreturn));
static void child_fail(int sfd, int step)
{
	int msg[2] = {errno ? errno : EIO, step};
	while (write(sfd, msg, sizeof msg) < 0 && errno == EINTR)
		;
	_exit(127);
}

/* In the child: fd parked above EX_CHILD_PARK (close-on-exec), or -1. */
static int park(int fd)
{
	return fd < 0 ? -1 : fcntl(fd, F_DUPFD_CLOEXEC, EX_CHILD_PARK);
}

/* In the child: open path (relative to the working directory) parked. */
static int park_open(const char *path, int flags)
{
	int fd = open(path, flags | O_CLOEXEC, 0600);
	if (fd < 0)
		return -1;
	int p = park(fd);
	close(fd);
	return p;
}

/* In the child: close every fd from lo up. */
static void close_from(unsigned lo)
{
	if (syscall(SYS_close_range, lo, ~0U, 0) == 0)
		return;
	struct rlimit rl;
	long max = getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_max != RLIM_INFINITY ? (long)rl.rlim_max : 65536;
	for (long fd = lo; fd < max; fd++)
		close((int)fd);
}

/* In the child: set one limit to v (the hard one to v + slack) unless v
 * is 0. */
static int set_limit(int resource, uint64_t v, uint64_t slack)
{
	if (v == 0)
		return 0;
	struct rlimit rl = {(rlim_t)v, (rlim_t)(v + slack)};
	return setrlimit(resource, &rl);
}

/* In the child: fds 0-2 (and 3) from c, the status pipe right above them
 * (still close-on-exec), everything else closed.  The new status fd, or
 * -1 (errno set). */
static int child_fds(const struct ex_child *c, int sfd)
{
	int src[4];
	src[0] = park_open("/dev/null", O_RDONLY);
	src[1] = c->stdout_path ? park_open(c->stdout_path, O_WRONLY | O_CREAT | O_TRUNC) : park(c->fd_out);
	src[2] = c->stderr_path ? park_open(c->stderr_path, O_WRONLY | O_CREAT | O_TRUNC) : park(c->fd_err);
	src[3] = park(c->fd3);
	int n = c->fd3 >= 0 ? 4 : 3;
	for (int i = 0; i < n; i++)
		if (src[i] < 0 || dup2(src[i], i) < 0) /* dup2 leaves the target without close-on-exec */
			return -1;
	if (dup3(sfd, n, O_CLOEXEC) < 0)
		return -1;
	close_from((unsigned)n + 1);
	return n;
}

/* The child between fork and exec; only async-signal-safe calls.  sfd is
 * the status pipe's write end (close-on-exec, parked). */
static void child(const struct ex_child *c, pid_t parent, int sfd) __attribute__((noreturn));
static void child(const struct ex_child *c, pid_t parent, int sfd)
{
	struct sigaction sa;
	memset(&sa, 0, sizeof sa);
	sa.sa_handler = SIG_DFL;
	sigemptyset(&sa.sa_mask);
	for (int sig = 1; sig < NSIG; sig++)
		sigaction(sig, &sa, NULL); /* fails harmlessly for SIGKILL, SIGSTOP and the libc's own */
	sigset_t none;
	sigemptyset(&none);
	if (sigprocmask(SIG_SETMASK, &none, NULL) != 0)
		child_fail(sfd, STEP_SIGNALS);
	if (setsid() < 0)
		child_fail(sfd, STEP_SESSION);
	if (c->pdeathsig) {
		if (prctl(PR_SET_PDEATHSIG, SIGKILL) != 0)
			child_fail(sfd, STEP_PDEATHSIG);
		if (getppid() != parent) {
			errno = ESRCH; /* htatd died before the death signal was armed */
			child_fail(sfd, STEP_PDEATHSIG);
		}
	}
	if (c->dir && chdir(c->dir) != 0)
		child_fail(sfd, STEP_CHDIR);
	int s = child_fds(c, sfd);
	if (s < 0)
		child_fail(sfd, STEP_FDS);
	sfd = s;
	/* The CPU limit's hard limit is a second later, so that the worker
	 * ends with SIGXCPU (telling why) rather than a bare SIGKILL. */
	if (set_limit(RLIMIT_AS, c->limit_as, 0) != 0 || set_limit(RLIMIT_CPU, c->limit_cpu_s, 1) != 0 ||
	    set_limit(RLIMIT_FSIZE, c->limit_fsize, 0) != 0)
		child_fail(sfd, STEP_LIMITS);
	struct rlimit core = {0, 0};
	if (c->no_core && setrlimit(RLIMIT_CORE, &core) != 0)
		child_fail(sfd, STEP_LIMITS);
	/* Nicer than htatd, so that simulations never keep the event loop
	 * from the CPU (getpriority's -1 is a value: errno tells). */
	if (c->nice > 0) {
		errno = 0;
		int cur = getpriority(PRIO_PROCESS, 0);
		if ((cur == -1 && errno != 0) ||
		    setpriority(PRIO_PROCESS, 0, cur + c->nice > 19 ? 19 : cur + c->nice) != 0)
			child_fail(sfd, STEP_NICE);
	}
	execve(c->path, c->argv, c->envp ? c->envp : environ);
	child_fail(sfd, STEP_EXEC);
}

/* The parent's environment with HTAT_MODELS=models_dir in it (replacing
 * any HTAT_MODELS); the strings are the parent's except the one at *own
 * (base_xmalloc). */
char **ex__child_env(const char *models_dir, char **own)
{
	size_t n = 0;
	while (environ && environ[n])
		n++;
	char **env = base_xcalloc(n + 2, sizeof *env);
	size_t k = 0;
	for (size_t i = 0; i < n; i++)
		if (models_dir == NULL || strncmp(environ[i], "HTAT_MODELS=", 12) != 0)
			env[k++] = environ[i];
	*own = NULL;
	if (models_dir) {
		size_t m = strlen(models_dir);
		*own = base_xmalloc(m + 13);
		memcpy(*own, "HTAT_MODELS=", 12);
		memcpy(*own + 12, models_dir, m + 1);
		env[k++] = *own;
	}
	env[k] = NULL;
	return env;
}

/* The child's report from the status pipe: 0 at end of file (the exec
 * succeeded), else the positive errno it sent and *step. */
static int read_status(int fd, int *step)
{
	int msg[2] = {0, STEP_EXEC};
	size_t got = 0;
	while (got < sizeof msg) {
		ssize_t r = read(fd, (char *)msg + got, sizeof msg - got);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0)
			return errno;
		if (r == 0)
			return got == 0 ? 0 : EIO;
		got += (size_t)r;
	}
	*step = msg[1] >= 0 && msg[1] < STEP_N ? msg[1] : STEP_EXEC;
	return msg[0] > 0 ? msg[0] : EIO;
}

/* Fork and exec (see ex_int.h). */
int ex_child_start(const struct ex_child *c, pid_t *pid, char *err)
{
	if (c == NULL || c->path == NULL || c->argv == NULL || pid == NULL)
		return ex__fail(err, -EINVAL, "ex_child_start: path and argv are required");
	int sp[2];
	if (pipe2(sp, O_CLOEXEC) != 0)
		return ex__fail(err, -errno, "pipe: %s", strerror(errno));
	/* No signal handler of ours may run in the child before it resets them. */
	sigset_t all, old;
	sigfillset(&all);
	sigprocmask(SIG_SETMASK, &all, &old);
	pid_t parent = getpid();
	pid_t p = fork();
	if (p == 0) {
		int s = park(sp[1]);
		child(c, parent, s >= 0 ? s : sp[1]);
	}
	int fork_errno = errno;
	sigprocmask(SIG_SETMASK, &old, NULL);
	close(sp[1]);
	if (p < 0) {
		close(sp[0]);
		return ex__fail(err, -fork_errno, "fork: %s", strerror(fork_errno));
	}
	int step = STEP_EXEC;
	int e = read_status(sp[0], &step);
	close(sp[0]);
	if (e != 0) {
		while (waitpid(p, NULL, 0) < 0 && errno == EINTR)
			;
		return ex__fail(err, -e, "%s: %s", step_names[step], strerror(e));
	}
	*pid = p;
	return 0;
}
