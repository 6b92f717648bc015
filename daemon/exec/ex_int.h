/*
 * ex_int.h -- what the files of daemon/exec share and nothing outside them
 * uses (but their tests): the table of operations each executor fills in,
 * the common head of an executor and of a run, the one child set-up
 * (ex_child.c), and the parts of the two executors (ex_local.c: a worker
 * process; ex_slurm.c: the Slurm commands).
 *
 * The files form a DAG: ex.c dispatches through struct ex_ops to
 * ex_local.c and ex_slurm.c, which use ex_child.c and ex_outcome.c; none
 * of them calls back up.  The helpers here are static inline so that no
 * file depends on another for them.
 */
#ifndef HTAT_EX_INT_H
#define HTAT_EX_INT_H

#include "ex.h"

#include <stdarg.h>
#include <stdio.h>
#include <sys/types.h>

/* An AddressSanitizer build (make SANITIZE=address) reserves terabytes of
 * address space for its shadow memory when a worker starts, so an
 * address-space limit (RLIMIT_AS) kills every worker with SIGABRT before
 * its main(): such builds run workers without that one limit (mem_limit
 * is then ignored; EX_LIMIT_AS is 0). */
#if defined(__SANITIZE_ADDRESS__)
#define EX_LIMIT_AS 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define EX_LIMIT_AS 0
#endif
#endif
#ifndef EX_LIMIT_AS
#define EX_LIMIT_AS 1
#endif

/* Fill err (BASE_ERR_LEN bytes, may be NULL) with a formatted message and
 * return rc (a negative errno). */
static inline int ex__fail(char *err, int rc, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static inline int ex__fail(char *err, int rc, const char *fmt, ...)
{
	if (err) {
		va_list ap;
		va_start(ap, fmt);
		vsnprintf(err, BASE_ERR_LEN, fmt, ap);
		va_end(ap);
	}
	return rc;
}

/* ------------------------------------------------------------------------ */
/* The interface's table and common heads (ex.c dispatches through them)     */
/* ------------------------------------------------------------------------ */

struct ex_ops {
	const char *kind; /* "local", "slurm" */
	int detached;     /* see ex_detached */
	void (*describe)(const struct ex_executor *x, const char *runs_dir, char *buf, size_t len);
	int (*start)(struct ex_executor *x, int64_t run_id, const char *run_dir, const char *setup_json,
		     struct ex_run **out, char *err);
	int (*reattach)(struct ex_executor *x, int64_t run_id, const char *run_dir, const char *key,
			struct ex_run **out, char *err);
	int (*stop)(struct ex_run *r, double grace_s, char *err);
	int (*poll)(struct ex_executor *x, double now, struct ex_event *ev);
	void (*run_free)(struct ex_run *r); /* also takes it out of the executor's list */
	void (*free)(struct ex_executor *x);
};

/* The head of every executor (the implementation's struct begins with it). */
struct ex_executor {
	const struct ex_ops *ops;
};

/* The head of every run (the implementation's struct begins with it). */
struct ex_run {
	struct ex_executor *x;     /* its executor */
	int64_t id;                /* the run */
	char *dir;                 /* its directory (malloc'd) */
	double progress;           /* newest value reported */
	int pid;                   /* a process on this machine, 0 = none */
	int fd;                    /* for the loop's poll set, -1 = none */
	char key[EX_JOBID_LEN];    /* re-attach key, "" = none */
	char what[EX_JOBID_LEN + 16]; /* "pid 1234", "Slurm job 42" */
};

/* A list of runs an executor follows. */
struct ex__list {
	struct ex_run **v; /* n of them (base_xrealloc) */
	int n;
};

static inline void ex__list_add(struct ex__list *l, struct ex_run *r)
{
	l->v = base_xrealloc(l->v, (size_t)(l->n + 1) * sizeof *l->v);
	l->v[l->n++] = r;
}

static inline void ex__list_drop(struct ex__list *l, struct ex_run *r)
{
	for (int i = 0; i < l->n; i++)
		if (l->v[i] == r) {
			l->v[i] = l->v[--l->n];
			return;
		}
}

/* The two implementations' constructors (ex.c calls them). */
struct ex_executor *ex__local_new(const struct ex_local_config *c, char *err);
struct ex_executor *ex__slurm_new(const struct ex_slurm_config *c, char *err);

/* ------------------------------------------------------------------------ */
/* ex_child.c -- the one way a process of htatd's is started                 */
/* ------------------------------------------------------------------------ */

/* What the child is given: fds 0-2 (and 3 when fd3 >= 0), every other
 * descriptor closed, default signals and an empty mask, a session of its
 * own, optionally death with htatd, a working directory and limits. */
struct ex_child {
	const char *path;        /* the executable (absolute: the child changes directory first) */
	char *const *argv;       /* NULL-terminated */
	char *const *envp;       /* NULL = the parent's environment */
	const char *dir;         /* chdir here first (NULL = stay) */
	int pdeathsig;           /* 1: SIGKILL when htatd dies (PR_SET_PDEATHSIG) */
	const char *stdout_path; /* opened in dir (created, truncated, 0600); NULL: fd_out */
	const char *stderr_path; /* likewise; NULL: fd_err */
	int fd_out, fd_err;      /* when the path is NULL: this fd becomes 1 (2) */
	int fd3;                 /* -1, or the fd that becomes 3 */
	uint64_t limit_as;       /* RLIMIT_AS in bytes, 0 = none */
	uint64_t limit_cpu_s;    /* RLIMIT_CPU in s (hard limit one second later), 0 = none */
	uint64_t limit_fsize;    /* RLIMIT_FSIZE in bytes, 0 = none */
	int no_core;             /* 1: RLIMIT_CORE 0 */
	int nice;                /* added to htatd's nice value (capped at 19), 0 = the same */
};

/* Fork and exec c.  A failure in the child before or in exec comes back
 * through a close-on-exec pipe: -errno (the child has then been reaped),
 * with err saying "STEP: message" (exec, chdir, fork, ...).  0 and *pid (also the process
 * group and session id); the caller waits for it. */
int ex_child_start(const struct ex_child *c, pid_t *pid, char *err);
/* The parent's environment with HTAT_MODELS=models_dir in it (replacing
 * any HTAT_MODELS; NULL = as it is), for ex_child's envp: free the array,
 * and *own, the one string of it that is not the parent's. */
char **ex__child_env(const char *models_dir, char **own);

/* ------------------------------------------------------------------------ */
/* ex_local.c -- one worker process (the local executor's part)              */
/* ------------------------------------------------------------------------ */

struct ex_worker_spec {
	int64_t run_id;
	const char *sim_path;   /* the htat-sim executable */
	const char *run_dir;    /* created (mode 0700); setup.json is written there */
	const char *setup_json; /* the canonical setup */
	const char *models_dir; /* passed as HTAT_MODELS; NULL = htat-sim's default */
	uint64_t mem_limit;     /* RLIMIT_AS in bytes, 0 = none */
	uint64_t cpu_limit_s;   /* RLIMIT_CPU in s, 0 = none */
	uint64_t file_limit;    /* RLIMIT_FSIZE in bytes, 0 = none */
	int nice;               /* added to htatd's nice value (ex_child's nice) */
};

struct ex_worker; /* opaque: ex_local.c */

/* Start a worker: mkdir run_dir, remove an old out/, write setup.json,
 * then ex_child_start of
 *   htat-sim run --setup setup.json --out out --progress-fd 3
 * in run_dir with stdin /dev/null, stdout.log, stderr.log, the progress
 * pipe on fd 3, death with htatd and the limits.  0 and *out
 * (ex_worker_free after it has been reaped), or -errno with err. */
int ex_worker_spawn(const struct ex_worker_spec *spec, struct ex_worker **out, char *err);
/* Free a worker's memory and close its pipe (neither signals nor waits);
 * NULL is a no-op. */
void ex_worker_free(struct ex_worker *w);
pid_t ex_worker_pid(const struct ex_worker *w);
int64_t ex_worker_run_id(const struct ex_worker *w);
const char *ex_worker_dir(const struct ex_worker *w);
/* The read end of the progress pipe (non-blocking), -1 once it is closed. */
int ex_worker_progress_fd(const struct ex_worker *w);
/* Read what the pipe holds: 1 and *progress (0..1, the newest line) when a
 * new value came, 0 when nothing new, -1 at end of file (the pipe is then
 * closed). */
int ex_worker_read_progress(struct ex_worker *w, double *progress);
/* Signal the worker's process group. 0 or -errno (-ESRCH once gone). */
int ex_worker_signal(struct ex_worker *w, int sig);
/* SIGKILL what the worker started and left behind in a session or group of
 * its own (setsid): every process of ours whose environment holds the
 * worker's HTAT_WORKER=PID-N (given to it at spawn; /proc).  How many. */
int ex_worker_kill_strays(const struct ex_worker *w);

/* ------------------------------------------------------------------------ */
/* ex_slurm.c -- the Slurm commands (the slurm executor's parts)             */
/* ------------------------------------------------------------------------ */

struct ex_slurm; /* opaque: ex_slurm.c; also the slurm executor (ex__slurm_new) */

/* Check the config and find the commands (sbatch, squeue, scontrol,
 * scancel).  NULL with err when one is missing.  ex_slurm_free, or
 * ex_free on what ex__slurm_new made of it. */
struct ex_slurm *ex_slurm_new(const struct ex_slurm_config *c, char *err);
void ex_slurm_free(struct ex_slurm *s);
int ex_slurm_poll_s(const struct ex_slurm *s);
/* The time limit of one Slurm command in ms (default 10000; <= 0 restores
 * it): a command still running then is killed and the call fails with
 * -ETIMEDOUT. */
void ex_slurm_set_timeout_ms(struct ex_slurm *s, int ms);

/* Submit one run: write run_dir/setup.json and run_dir/job.sh (mode 0700
 * dir, created), then `sbatch --parsable` with the job name htat-<id>,
 * output to run_dir/slurm.out, the partition, account, time and memory of
 * the config.  0 and jobid, or -errno with sbatch's message in err. */
int ex_slurm_submit(struct ex_slurm *s, int64_t run_id, const char *run_dir, const char *setup_json,
		    char jobid[EX_JOBID_LEN], char *err);

/* The state of one job as Slurm reports it. */
struct ex_slurm_job {
	char jobid[EX_JOBID_LEN]; /* in: the job */
	char state[32];           /* out: PENDING, RUNNING, COMPLETED, FAILED, TIMEOUT, OUT_OF_MEMORY,
				     NODE_FAIL, PREEMPTED, CANCELLED, ...; "UNKNOWN" when Slurm no longer
				     knows the job */
	int exit_code;            /* out: the job's exit code (from ExitCode=N:S) */
	int signal;               /* out: the signal of ExitCode=N:S */
	char reason[64];          /* out: Slurm's Reason, "" if none */
};

/* Ask Slurm for the state of n jobs (one squeue call for all of them, then
 * scontrol for those squeue no longer lists).  0, or -errno with err. */
int ex_slurm_query(struct ex_slurm *s, struct ex_slurm_job *jobs, int n, char *err);
/* 1 when state is final (the job will not run any more). */
int ex_slurm_final(const char *state);

/* What a final job means for its run: EX_DONE (COMPLETED with exit 0:
 * import the results), EX_REQUEUE (NODE_FAIL, PREEMPTED, BOOT_FAIL:
 * submit again), EX_CANCELED or EX_FAILED, with reason ("timeout", "oom",
 * "nonzero_exit", "signal", "node_fail", "canceled", "slurm") and a
 * message naming Slurm's state. */
enum ex_verdict { EX_DONE = 0, EX_FAILED, EX_REQUEUE, EX_CANCELED };
enum ex_verdict ex_slurm_verdict(const struct ex_slurm_job *j, char *reason, size_t reasonlen, char *message,
				 size_t messagelen);
/* Cancel a job (scancel).  0 or -errno. */
int ex_slurm_cancel(struct ex_slurm *s, const char *jobid, char *err);
/* The newest progress value written to run_dir/progress: 1 and *p when
 * there is one, 0 when none yet, -errno. */
int ex_slurm_progress(const char *run_dir, double *p);

#endif
