/*
 * ex.h -- executors: how htatd's loop runs one simulation somewhere and
 * learns how it ended (docs/design.md §2), behind one interface with two
 * implementations: "local" (fork+exec of `htat-sim run` on this machine,
 * ex_local.c) and "slurm" (a batch job on a Slurm cluster, ex_slurm.c).
 *
 * The loop keeps one struct ex_run per live run.  It starts runs
 * (ex_start), re-attaches to runs an earlier htatd left running
 * (ex_reattach), stops them (ex_stop: a cancel, a wall-time limit, a
 * shutdown), puts ex_run_fd of every run into its poll set and calls
 * ex_poll after every wake-up until it returns 0: ex_poll does the
 * executor's own work (reading progress, waitpid, SIGKILL after a TERM,
 * asking the cluster every poll_s) and hands back one event at a time.
 * Nothing here touches the database or HTTP: the loop records what the
 * events say.  Everything runs on htatd's one thread.
 *
 * Errors are negative errno values with a one-line message in err
 * (BASE_ERR_LEN bytes, may be NULL).
 */
#ifndef HTAT_EX_H
#define HTAT_EX_H

#include "base.h"

#include <limits.h>
#include <stddef.h>
#include <stdint.h>
#include <jansson.h>

#define EX_JOBID_LEN 32

/* The local executor: one `htat-sim run` process per run, limited. */
struct ex_local_config {
	char sim_path[PATH_MAX];   /* the htat-sim executable */
	char models_dir[PATH_MAX]; /* passed as HTAT_MODELS ("" = htat-sim's default) */
	uint64_t mem_mb;           /* RLIMIT_AS in MB, 0 = none */
	uint64_t cpu_limit_s;      /* RLIMIT_CPU in s, 0 = none */
	uint64_t file_limit;       /* RLIMIT_FSIZE in bytes, 0 = none */
	int nice;                  /* workers run this much nicer than htatd (0-19) */
};

/* The Slurm executor: one batch job per run. */
struct ex_slurm_config {
	char partition[64];        /* "" = the cluster's default */
	char account[64];          /* "" = none */
	int time_limit_min;        /* --time, minutes (0 = the partition's) */
	int mem_mb;                /* --mem per run, MB (0 = the partition's) */
	char bin_dir[PATH_MAX];    /* where sbatch, squeue, scontrol, scancel are ("" = $PATH) */
	char sim_path[PATH_MAX];   /* htat-sim as the compute nodes see it */
	char models_dir[PATH_MAX]; /* models/ as the compute nodes see it ("" = htat-sim's default) */
	int poll_s;                /* seconds between two polls of the cluster (>= 1; 0 = 5) */
};

struct ex_config {
	char kind[16];                /* "local" or "slurm" */
	struct ex_local_config local; /* used when kind is "local" */
	struct ex_slurm_config slurm; /* used when kind is "slurm" */
};

struct ex_executor; /* opaque: ex.c and the implementation's file */
struct ex_run;      /* opaque: one live run of an executor */
struct q_series;    /* a run's time series (q.h) */
struct q_file;      /* a file a done run keeps (q.h) */

/* ------------------------------------------------------------------------ */
/* ex.c -- the interface                                                     */
/* ------------------------------------------------------------------------ */

/* An executor of kind c->kind.  NULL with err for an unknown kind or a
 * config the implementation refuses (slurm: a command missing, ...).  Free
 * with ex_free after every run of it has been freed. */
struct ex_executor *ex_new(const struct ex_config *c, char *err);
/* Free the executor (not its runs; runs left in a cluster go on).  NULL is
 * a no-op. */
void ex_free(struct ex_executor *x);
/* One line for the log saying what the executor is and where runs go. */
void ex_describe(const struct ex_executor *x, const char *runs_dir, char *buf, size_t len);
/* 1 when runs go on without htatd (a restarted htatd re-attaches to them;
 * a shutdown leaves them alone and run directories are kept), 0 when a run
 * ends with htatd (its leftovers are stale at start-up). */
int ex_detached(const struct ex_executor *x);

/* Start run_id: create run_dir (mode 0700), write setup.json there, and
 * hand the run over.  0 and *out (ex_run_free), or -errno with err (the
 * run never started; no event will come for it). */
int ex_start(struct ex_executor *x, int64_t run_id, const char *run_dir, const char *setup_json,
	     struct ex_run **out, char *err);
/* Follow a run an earlier htatd started, known by key (ex_run_key).  0
 * and *out; -EOPNOTSUPP with err when this executor cannot follow such a
 * run (the caller queues it again). */
int ex_reattach(struct ex_executor *x, int64_t run_id, const char *run_dir, const char *key, struct ex_run **out,
		char *err);

/* Stop a run: ask it to end now (SIGTERM to its process group, scancel)
 * and force it after grace_s (SIGKILL) where the executor can.  Its end
 * still comes as an EX_EV_END event.  0, or -errno with err. */
int ex_stop(struct ex_run *r, double grace_s, char *err);

enum ex_event_kind {
	EX_EV_PROGRESS = 1, /* a newer progress value (ex_run_progress) */
	EX_EV_END,          /* the run has ended: ev.out says how */
};

/* How a run ended. */
struct ex_outcome {
	int ok;                  /* 1: done, summary and series filled; 0: error filled */
	int requeue;             /* 1: the executor could not finish it (a node failed): queue it again */
	json_t *summary;         /* the whole summary.json (ok only) */
	struct q_series *series; /* series.bin or series.csv (ok only; see q.h) */
	struct q_file *files;    /* the files the run keeps (ok only; ex_outcome_files), nfiles of them */
	int nfiles;
	json_t *error;           /* {"reason", "message", "exit_code"?, "signal"?, "stderr_tail"?, ...} */
};

struct ex_event {
	enum ex_event_kind kind;
	struct ex_run *run;    /* the run; after EX_EV_END the caller frees it with ex_run_free */
	struct ex_outcome out; /* EX_EV_END: owned by the caller (ex_outcome_clear) */
};

/* The executor's work at monotonic time now (seconds) and its next event:
 * 1 and *ev, 0 when there is none now.  Call it after every wake-up of
 * the loop until it returns 0. */
int ex_poll(struct ex_executor *x, double now, struct ex_event *ev);

/* Free a run handle (after EX_EV_END, or at htatd's exit: a run still
 * going is then neither waited for nor stopped).  NULL is a no-op. */
void ex_run_free(struct ex_run *r);
int64_t ex_run_id(const struct ex_run *r);
/* The newest progress (0..1) the run reported. */
double ex_run_progress(const struct ex_run *r);
/* A descriptor for the loop's poll set (readable when there is progress
 * to read), or -1. */
int ex_run_fd(const struct ex_run *r);
/* The run's process id on this machine, 0 when it has none. */
int ex_run_pid(const struct ex_run *r);
/* The key a restarted htatd re-attaches by (a Slurm job id), "" when the
 * run ends with htatd.  Valid until ex_run_free. */
const char *ex_run_key(const struct ex_run *r);
/* What the run is, for the log: "pid 1234", "Slurm job 42". */
const char *ex_run_what(const struct ex_run *r);

/* ------------------------------------------------------------------------ */
/* ex_outcome.c -- what a finished run left in its directory                 */
/* ------------------------------------------------------------------------ */

/* The outcome of the run in dir that ended with status (as from waitpid;
 * a run that was not a child of this process has one built with
 * W_EXITCODE).  On exit 0 with readable results, 0 with *summary
 * (out/summary.json) and *series (out/series.bin when the run wrote one,
 * else out/series.csv; a series.bin that is there but malformed is a
 * "bad_results" error, never a fallback; the caller frees both).
 * Otherwise 1 and *error = {"reason": "nonzero_exit"|"signal"|
 * "bad_results", "message", "exit_code"?, "signal"?, "field"?,
 * "stderr_tail"} (the last 2 KiB of stderr.log).  -EINVAL, -ENOMEM. */
int ex_outcome_read(const char *dir, int status, json_t **summary, struct q_series **series, json_t **error);
/* The same into *o, with the run's files when it is done
 * (ex_outcome_files; a file it refuses makes the outcome a "bad_results"
 * error naming it).  Never fails: a negative result becomes a
 * "bad_results" error. */
void ex_outcome_from_dir(const char *dir, int status, struct ex_outcome *o);

/* The longest out/timeline.csv taken (4 MiB: a 24-hour mission has a few
 * hundred rows of ~200 bytes) and the longest out/model.osim (16 MiB, 60
 * times what HTAT writes). */
#define EX_TIMELINE_MAX ((size_t)4 << 20)
#define EX_MODEL_MAX ((size_t)16 << 20)

/* The files a done run keeps (schema/005_run_files.sql), each when the
 * run wrote it: out/timeline.csv as it is ("identity"; a mission's) and
 * out/model.osim gzip-compressed.  0 and *files (malloc'd array of *n;
 * q_files_clear then free; NULL when 0), or -EINVAL (a file larger than
 * its bound, not a regular file, with a NUL byte), -EIO, -ENOMEM with msg
 * (BASE_ERR_LEN) naming the file. */
int ex_outcome_files(const char *dir, struct q_file **files, int *n, char *msg);
/* Release what an outcome holds and zero it. */
void ex_outcome_clear(struct ex_outcome *o);
/* Parse a series.csv written by htat-sim run (header of names with the
 * unit as suffix: _s, _rad, _deg, _N, _Nm, none = "1").  0 and *out
 * (q_series_free), or -EINVAL/-EIO/-ENOMEM with err. */
int ex_series_load(const char *path, struct q_series **out, char *err);
/* Read a series.bin written by htat-sim run --series-bin (little-endian
 * header, channel names and units, float64 values channel by channel; see
 * the README): every count, length, name and value checked (at most 65,536
 * channels, names of 1..1024 bytes of UTF-8 without control characters or
 * commas, units of at most 32, channel 0 time_s, every value finite).
 * 0 and *out (q_series_free); -ENOENT when there is no such file; -EINVAL
 * saying what is wrong; -EIO, -ENOMEM.  ex_series_bin_parse does the same
 * for the len bytes at data (messages without a path). */
int ex_series_bin_load(const char *path, struct q_series **out, char *err);
int ex_series_bin_parse(const void *data, size_t len, struct q_series **out, char *err);

/* ------------------------------------------------------------------------ */
/* ex_tool.c -- short tool children (not runs): `htat-sim frames` and such   */
/* ------------------------------------------------------------------------ */

struct ex_tool_spec {
	const char *path;       /* the executable, absolute */
	char *const *argv;      /* NULL-terminated, argv[0] included */
	const char *dir;        /* an existing directory: its cwd, stdout.log and stderr.log go there */
	const char *models_dir; /* passed as HTAT_MODELS (NULL = the environment's) */
	uint64_t mem_limit;     /* RLIMIT_AS in bytes, 0 = none */
	uint64_t cpu_limit_s;   /* RLIMIT_CPU in s, 0 = none */
	int nice;               /* added to htatd's nice value */
};
struct ex_tool; /* opaque */
/* Start a tool child (ex_child_start: its own session, default signals,
 * death with htatd): 0 and *out, or -errno with err. */
int ex_tool_start(const struct ex_tool_spec *spec, struct ex_tool **out, char *err);
/* 1 and *status (as from waitpid) once it has ended, 0 while it runs
 * (never blocks; call it when the loop wakes). */
int ex_tool_poll(struct ex_tool *t, int *status);
/* Free; a tool still running is killed (SIGKILL to its group) and reaped. */
void ex_tool_free(struct ex_tool *t);

#endif
