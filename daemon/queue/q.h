/*
 * q.h -- the simulation queue on SQLite (docs/design.md §2, §4).
 *
 * One struct q_db is the one connection that writes the database; it lives
 * on htatd's event loop and is never used from a forked child.  Everything
 * the API lists or shows comes out of here as jansson objects, so the field
 * names of a run (docs/design.md §5) are decided in one place (q_sql.c).
 *
 * Conventions: functions return 0 (or a documented positive value) on
 * success and a negative Q_E* code on failure, with a one-line message in
 * err (BASE_ERR_LEN bytes, may be NULL).  Times are integer milliseconds since
 * the Unix epoch in SQL and RFC 3339 UTC strings in JSON.  Returned json_t
 * references are new (json_decref them); returned strings are malloc'd
 * (free them).
 */
#ifndef HTAT_Q_H
#define HTAT_Q_H

#include "base.h"

#include <stdint.h>
#include <jansson.h>


/* X(name, value, message): htatd's codes live at -2000 and below. */
#define Q_ERRNO_MAP(X)                                                        \
	X(Q_ENOTFOUND, -2001, "no such run")                                  \
	X(Q_ESTATE, -2002, "not allowed in the run's state")                  \
	X(Q_ENEWER, -2003, "database is newer than this htatd")               \
	X(Q_ESQL, -2004, "database error")                                    \
	X(Q_EFULL, -2005, "database or disk is full")                         \
	X(Q_EREADONLY, -2006, "database is read-only")                        \
	X(Q_EINVAL, -2007, "invalid argument")                                \
	X(Q_ECONFLICT, -2008, "idempotency key reused with another request")

enum q_errcode {
	Q_OK = 0,
#define Q__ERR_ENUM(name, value, msg) name = value,
	Q_ERRNO_MAP(Q__ERR_ENUM)
#undef Q__ERR_ENUM
};

/* Message and symbolic name of a Q_E* code; never NULL, static. */
const char *q_strerror(int code);
const char *q_errname(int code);

enum q_state { Q_QUEUED = 0, Q_RUNNING, Q_DONE, Q_FAILED, Q_CANCELED, Q_NSTATES };

/* "queued", "running", "done", "failed", "canceled"; static. */
const char *q_state_name(enum q_state s);
/* 0 and *out, or -1 for an unknown name. */
int q_state_parse(const char *name, enum q_state *out);

struct q_db; /* opaque: q_sql.c */

/* The longest name of a submitter (an API token's name) with its NUL. */
#define Q_NAME_LEN 48

/* ------------------------------------------------------------------------ */
/* q_sql.c -- opening, migrations, transactions                              */
/* ------------------------------------------------------------------------ */

/* Open (creating) the database at path: WAL, synchronous=NORMAL, foreign
 * keys on, busy timeout, then the migrations of schema/ in order inside
 * BEGIN IMMEDIATE, the version in PRAGMA user_version.  NULL on failure with
 * err filled; *code (may be NULL) gets Q_ENEWER when the file's
 * user_version is above the newest migration (the file is left untouched),
 * else Q_ESQL/Q_EREADONLY/Q_EFULL. */
struct q_db *q_open(const char *path, int *code, char *err);
/* Close; q_close(NULL) is a no-op. */
void q_close(struct q_db *q);
/* The newest schema version this build knows. */
int q_schema_version(void);

/* Group several calls into one transaction (BEGIN IMMEDIATE ... COMMIT).
 * The calls below also work outside one (each is then its own). */
int q_begin(struct q_db *q, char *err);
int q_commit(struct q_db *q, char *err);
void q_rollback(struct q_db *q);

/* ------------------------------------------------------------------------ */
/* q_sql.c -- submitting                                                     */
/* ------------------------------------------------------------------------ */

/* A batch (kind "batch" or "sweep"); spec is the sweep request (may be
 * NULL).  *id gets the new batch id. */
int q_batch_new(struct q_db *q, const char *kind, json_t *spec, int64_t *id, char *err);

struct q_new {
	const char *setup;      /* canonical setup JSON (sim_setup_to_json) */
	const char *setup_hash; /* 16 hex digits of sim_hash64 over setup */
	const char *label;      /* "" for none */
	int priority;           /* 0..9, higher first */
	int max_attempts;       /* >= 1 */
	const char *submitted_by; /* the submitting token's name; NULL or "" = none */
};

/* Insert n runs (state queued) into batch (0 = none) in one transaction;
 * ids[i] gets each new id. */
int q_submit(struct q_db *q, const struct q_new *runs, int n, int64_t batch, int64_t *ids, char *err);

/* How many runs of submitter ("" = none) are queued or running, into *n. */
int q_active_count(struct q_db *q, const char *submitter, int64_t *n, char *err);

/* Idempotency-Key: 1 and the stored status and response (free()) when key
 * was seen with the same body_hash; 0 when unseen; Q_ECONFLICT when it was
 * seen with another body. */
int q_idem_get(struct q_db *q, const char *key, const char *body_hash, int *status, char **response, char *err);
/* Store the response to key (call inside the submit's transaction). */
int q_idem_put(struct q_db *q, const char *key, const char *body_hash, int status, const char *response,
	       char *err);

/* ------------------------------------------------------------------------ */
/* q_sql.c -- the scheduler's side                                           */
/* ------------------------------------------------------------------------ */

struct q_claimed {
	int64_t id;
	int attempt; /* this attempt's number, from 1 */
	char *setup; /* canonical setup JSON; free() */
};

/* Claim the next queued run: the highest priority first; at that priority
 * round-robin over the submitters (the one claimed from least recently
 * first), each submitter's runs in id order.  running, started_at,
 * attempts + 1, progress 0.  1 and *out filled, 0 when none is queued. */
int q_claim(struct q_db *q, int64_t now_ms, struct q_claimed *out, char *err);
/* Record the worker's pid (0 clears it). */
int q_set_pid(struct q_db *q, int64_t id, int pid, char *err);
/* Record the Slurm job id of a running run (NULL clears it). */
int q_set_job(struct q_db *q, int64_t id, const char *job_id, char *err);

struct q_job {
	int64_t id;       /* the run */
	char job_id[32];  /* its Slurm job */
	int attempts;     /* claims so far */
	int cancel;       /* a cancel was asked */
};

/* The running runs that have a Slurm job (heap array of *n, free()).  They
 * are left running by q_recover: the slurm executor re-attaches to them. */
int q_running_jobs(struct q_db *q, struct q_job **out, int *n, char *err);
/* Progress 0..1 of a running run (no-op, returning 0, for other states). */
int q_progress(struct q_db *q, int64_t id, double progress, char *err);

/* One channel of a run's time series. */
struct q_channel {
	char *name;     /* column name of series.csv, e.g. "aux1jnt_Fx_ground_N" */
	char *unit;     /* "s", "rad", "N", "N m", "1" ... */
	double *values; /* nrows */
};

struct q_series {
	int nchannels, nrows;
	struct q_channel *ch; /* ch[0] is time_s */
};

void q_series_free(struct q_series *s);

/* A file a done run keeps (schema/005_run_files.sql): "timeline.csv",
 * "model.osim".  body holds len bytes as stored: encoding "identity" (the
 * file itself) or "gzip" (RFC 1952; size is then the length once
 * decompressed, else size == len). */
#define Q_FILE_NAME_LEN 64
struct q_file {
	char name[Q_FILE_NAME_LEN];
	char encoding[16];
	unsigned char *body; /* malloc'd */
	size_t len, size;
};

/* Release what files[0..n-1] hold (not the array). */
void q_files_clear(struct q_file *files, int n);

/* A running run has finished: done with its summary (the whole
 * summary.json), series and files (n of them, may be 0; a file of the
 * same name an earlier attempt left is replaced), in one transaction. */
int q_finish_done(struct q_db *q, int64_t id, int64_t now_ms, json_t *summary, const struct q_series *series,
		  const struct q_file *files, int nfiles, char *err);
/* Failed with error {"reason", "message", "exit_code"?, "signal"?,
 * "stderr_tail"?}. */
int q_finish_failed(struct q_db *q, int64_t id, int64_t now_ms, json_t *error, char *err);
/* Canceled (someone asked). */
int q_finish_canceled(struct q_db *q, int64_t id, int64_t now_ms, char *err);
/* Back to queued without a result: refund = 1 gives the attempt back (a
 * graceful shutdown interrupted it), 0 keeps it counted. */
int q_requeue(struct q_db *q, int64_t id, int refund, char *err);

/* At start-up: every run left running without a Slurm job goes back to
 * queued, or to failed with reason "daemon_restart" once its attempts
 * reached max_attempts (runs with a job: see q_running_jobs).
 * The counts go to *requeued and *failed (may be NULL). */
int q_recover(struct q_db *q, int64_t now_ms, int *requeued, int *failed, char *err);

/* ------------------------------------------------------------------------ */
/* q_sql.c -- the API's side                                                 */
/* ------------------------------------------------------------------------ */

/* Cancel: a queued run becomes canceled at once (returns Q_QUEUED); a
 * running run is marked (returns Q_RUNNING: the caller signals the
 * worker and calls q_finish_canceled when it exits); a terminal run is
 * left as it is (returns its state).  Q_ENOTFOUND. */
int q_cancel(struct q_db *q, int64_t id, int64_t now_ms, char *err);
/* 1 when a cancel was asked for this running run. */
int q_cancel_requested(struct q_db *q, int64_t id);
/* Retry a failed or canceled run: queued again, error cleared, attempts
 * reset.  Q_ESTATE from other states, Q_ENOTFOUND. */
int q_retry(struct q_db *q, int64_t id, char *err);
/* Delete a run and its results.  Q_ESTATE while running, Q_ENOTFOUND. */
int q_delete(struct q_db *q, int64_t id, char *err);

struct q_filter {
	unsigned states;  /* bit (1u << Q_*) per wanted state; 0 = all */
	int64_t batch;    /* 0 = any */
	int64_t before;   /* cursor: only ids below it; 0 = from the newest */
	int limit;        /* 1..1000 */
	const int64_t *ids; /* only these (n_ids > 0), in id order */
	int n_ids;
	int ascending;    /* 1: oldest first and the cursor means "after" */
};

/* The runs matching f, newest first (or oldest first), as a JSON array of
 * run objects (see q_get); *next gets the cursor of the next page or 0 when
 * this is the last. */
int q_list(struct q_db *q, const struct q_filter *f, json_t **items, int64_t *next, char *err);

/* The same list as text: *array (malloc'd, *len bytes and a NUL) is the
 * JSON array of run documents exactly as json_dumps(items, JSON_COMPACT |
 * JSON_REAL_PRECISION(12)) writes the array of q_list, and *next as
 * there.  Read from the stored documents (schema/004_run_docs.sql); a run
 * without a current one is rendered and its document stored (outside a
 * transaction only; a failure to store is not an error).  The cursor is a
 * keyset: *next is the last id of this page, and the page after it is the
 * runs of the same filter with ids below it (above it when ascending), so
 * pages neither repeat nor skip a run however many runs are added or
 * deleted between them. */
int q_list_docs(struct q_db *q, const struct q_filter *f, char **array, size_t *len, int64_t *next, char *err);

/* One run: {"id", "state", "setup" (object), "label", "batch" (or null),
 * "priority", "created_at", "started_at", "finished_at" (or null),
 * "attempts", "max_attempts", "progress", "version", "submitted_by" (a
 * token's name, or null), "summary" (the
 * metrics of summary.json, done runs only) or "error" (failed only)}.
 * Q_ENOTFOUND. */
int q_get(struct q_db *q, int64_t id, json_t **run, char *err);
/* The same run as text (as q_list_docs): *doc (malloc'd, *len bytes) and
 * *version (may be NULL).  Q_ENOTFOUND. */
int q_get_doc(struct q_db *q, int64_t id, char **doc, size_t *len, int64_t *version, char *err);
/* The whole summary.json of a done run.  Q_ENOTFOUND (no such run, or
 * not done). */
int q_summary(struct q_db *q, int64_t id, json_t **summary, char *err);
/* The time series of a done run (free with q_series_free).  Q_ENOTFOUND. */
int q_series_get(struct q_db *q, int64_t id, struct q_series **out, char *err);
/* The file called name of a done run, as stored, into *out (q_files_clear
 * it): 0; 1 when the run is done but keeps no such file (a run done by an
 * htatd older than schema 5, or a run that is not a mission has no
 * timeline.csv); Q_ENOTFOUND (no such run), Q_ESTATE (not done), Q_ESQL. */
int q_file_get(struct q_db *q, int64_t id, const char *name, struct q_file *out, char *err);

/* ------------------------------------------------------------------------ */
/* q_files.c -- gzip (zlib) for the stored files; no SQLite                  */
/* ------------------------------------------------------------------------ */

/* data (len bytes) as a gzip stream (RFC 1952, best compression): 0 and
 * *out (malloc'd, *outlen bytes), or Q_EINVAL / -ENOMEM-like Q_EINVAL with
 * err. */
int q_gzip(const void *data, size_t len, unsigned char **out, size_t *outlen, char *err);
/* A whole gzip stream back: 0 and *out (malloc'd, *outlen bytes, a NUL
 * after them), Q_EINVAL with err for a stream that is corrupt, truncated,
 * followed by garbage, or that inflates past max bytes. */
int q_gunzip(const void *data, size_t len, size_t max, unsigned char **out, size_t *outlen, char *err);

/* A batch: {"id", "kind", "created_at", "spec" (or null), "counts":
 * {"queued": n, ...}}.  Q_ENOTFOUND. */
int q_batch_get(struct q_db *q, int64_t id, json_t **batch, char *err);
/* Runs per state (index Q_*), over all runs or one batch (0 = all). */
int q_counts(struct q_db *q, int64_t batch, int64_t counts[Q_NSTATES], char *err);

/* The change sequence: it grows with every change of any run (submit,
 * state, progress, delete).  Used for list ETags and for SSE ids. */
int64_t q_change_seq(struct q_db *q);
/* Changes after seq, oldest first, at most limit: a JSON array of
 * {"seq", "id", "state", "progress", "kind"} where kind is "created",
 * "state", "progress" or "deleted".  Only the newest 10,000 changes are
 * kept; *oldest gets the oldest seq still held (0 if none). */
int q_events_since(struct q_db *q, int64_t seq, int limit, json_t **events, int64_t *oldest, char *err);

/* ------------------------------------------------------------------------ */
/* q_backup.c -- backups, checks and restores of the database file           */
/* ------------------------------------------------------------------------ */

struct q_backup; /* opaque: an online backup under way */

/* Start an online backup of q's database into path (written as
 * path.tmp, renamed to path when whole).  NULL with err. */
struct q_backup *q_backup_start(struct q_db *q, const char *path, char *err);
/* Copy up to pages pages (-1 = all): 1 while more is left (or the source
 * was busy), 0 once the copy is whole at its path, Q_E* when it failed
 * (the partial copy removed).  *left and *total (may be NULL): pages. */
int q_backup_step(struct q_backup *b, int pages, int *left, int *total, char *err);
/* Abandon an unfinished backup (its partial copy removed) and free; NULL
 * is a no-op. */
void q_backup_free(struct q_backup *b);
/* Copy the database file at db_path, opened read-only (an htatd may be
 * serving it), into path in one go: 0, Q_ENOTFOUND, Q_E*. */
int q_backup_file(const char *db_path, const char *path, char *err);
/* Check that path is a database this htatd can open: PRAGMA
 * integrity_check is "ok", its schema version 1..q_schema_version()
 * (*version, may be NULL) and htatd's tables exist.  0, Q_ENOTFOUND,
 * Q_ENEWER, Q_EINVAL with err. */
int q_check_file(const char *path, int *version, char *err);
/* Replace the database at db_path with a copy of src, checked before and
 * after copying (q_check_file), by rename(2); the old file stays as
 * db_path.pre-restore (its name in kept, "" when there was none) and its
 * -wal and -shm are removed.  The caller makes sure no htatd has db_path
 * open (the state directory's lock).  0 or Q_E*; on an error db_path is
 * untouched. */
int q_restore_file(const char *src, const char *db_path, char *kept, size_t keptlen, char *err);

/* ------------------------------------------------------------------------ */
/* q_activity.c -- users' own activities (schema/006_activities.sql)         */
/* ------------------------------------------------------------------------ */

/* One uploaded activity: its name, version (16 hex digits of the body's
 * content hash), the file itself and what its check found. */
struct q_activity {
	int64_t id;
	char name[Q_NAME_LEN];
	char version[17];
	char *body;        /* the file (NUL-terminated, len bytes); NULL in lists */
	size_t len;
	double duration_s;
	char *columns;     /* JSON array text */
	int64_t created_at; /* ms */
	char created[32];   /* the same as RFC 3339 UTC (read back only) */
	char submitted_by[Q_NAME_LEN];
};
void q_activity_free(struct q_activity *a);
/* Store a new activity (a->id ignored): 0 and *id; 1 and *id when the
 * name is stored with the same version already (nothing written);
 * Q_ECONFLICT when the name is stored with another version; Q_E*. */
int q_activity_put(struct q_db *q, const struct q_activity *a, int64_t *id, char *err);
/* The activity called name, body included (q_activity_free): 0,
 * Q_ENOTFOUND, Q_E*. */
int q_activity_get(struct q_db *q, const char *name, struct q_activity **out, char *err);
/* Every activity by name, without bodies: a heap array of *n (free each
 * with q_activity_free, then the array). */
int q_activity_list(struct q_db *q, struct q_activity ***out, int *n, char *err);
#define Q_FRAMES_STATE_LEN 12
/* The frames of activity id at version for sex: 0 with state ("running",
 * "done", "failed"), *frames (done) and *error (failed), malloc'd or
 * NULL; Q_ENOTFOUND when none were asked for yet; Q_E*. */
int q_activity_frames_get(struct q_db *q, int64_t id, const char *version, const char *sex,
			  char state[Q_FRAMES_STATE_LEN], char **frames, char **error, char *err);
/* Record (insert or replace) the frames' state; frames, error may be NULL. */
int q_activity_frames_set(struct q_db *q, int64_t id, const char *version, const char *sex, const char *state,
			  const char *frames, const char *error, char *err);

/* ------------------------------------------------------------------------ */
/* q_envelope.c -- HBE guidance envelopes (schema/007_envelopes.sql)         */
/* ------------------------------------------------------------------------ */

/* One run of an envelope: the (person, CoM) cell it probes and the mass. */
struct q_env_run {
	int64_t run_id;
	int person, com; /* indexes into the spec's people and com.values_m */
	double mass_kg;
};

/* One run of an envelope as it stands: its cell, mass, state and, done,
 * the limit's metric and the HBE's weight moment from its summary (NaN
 * when not done or absent). */
struct q_env_probe {
	int64_t run_id;
	int person, com;
	double mass_kg;
	enum q_state state;
	double value;
	double moment_Ncm; /* summary.hbe_weight_moment_Ncm */
};

/* A new envelope (state running) with spec (the resolved request) and its
 * batch (kind "batch", spec {"envelope": id}): 0, *id and *batch.  Call
 * inside a transaction with the runs' q_submit and q_envelope_runs_add. */
int q_envelope_new(struct q_db *q, json_t *spec, int64_t now_ms, int64_t *id, int64_t *batch, char *err);
/* Record which cell and mass n submitted runs probe. */
int q_envelope_runs_add(struct q_db *q, int64_t envelope, const struct q_env_run *rows, int n, char *err);
/* {"id", "batch_id", "state" ("running", "done"), "created_at",
 * "finished_at" (or null), "spec"}.  Q_ENOTFOUND. */
int q_envelope_get(struct q_db *q, int64_t id, json_t **env, char *err);
/* The envelope and cell of a run: 1 with them, 0 when the run is not an
 * envelope's, Q_E*. */
int q_envelope_of_run(struct q_db *q, int64_t run_id, int64_t *envelope, int *person, int *com, char *err);
/* The runs of one cell (person >= 0) or of every cell (person < 0), in
 * cell order and, within a cell, in the order they were queued, with the
 * value of metric (a key of summary.json): a heap array of *n (free()). */
int q_envelope_probes(struct q_db *q, int64_t envelope, int person, int com, const char *metric,
		      struct q_env_probe **out, int *n, char *err);
/* How many of the envelope's runs are queued or running. */
int q_envelope_pending(struct q_db *q, int64_t envelope, int64_t *n, char *err);
/* Mark the envelope done (finished now) or running again. */
int q_envelope_set_state(struct q_db *q, int64_t id, int done, int64_t now_ms, char *err);
/* The ids of the envelopes still running (heap array of *n, free()). */
int q_envelope_running(struct q_db *q, int64_t **ids, int *n, char *err);

#endif
