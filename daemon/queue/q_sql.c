/*
 * q_sql.c -- all SQL of the simulation queue (docs/design.md §2, §4): opening
 * and migrating the database, transactions, submitting, the scheduler's
 * claim / progress / finish / recover, and the API's cancel / retry /
 * delete / list / get / events.  Every statement binds its parameters and
 * is prepared once per connection (struct q_db caches them).  Every change
 * of a run that q_get can show (created, state, progress, deleted) goes
 * through log_change(), which bumps the run's version, inserts a changes
 * row and prunes the change log, so version and change sequence never
 * disagree.  Nothing here forks, signals, touches HTTP or the file system
 * beyond the database file, or keeps state outside struct q_db.
 */
#include <assert.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <sqlite3.h>

#include "metric.h"
#include "q_int.h"

#define BUSY_TIMEOUT_MS 5000
#define CHANGES_KEPT 10000
#define IDEM_TTL_MS (24 * 3600 * 1000LL)

#define RUN_COLS                                                                                                       \
	"r.id, r.state, r.setup, r.label, r.batch_id, r.priority, r.created_at, r.started_at, r.finished_at, "         \
	"r.attempts, r.max_attempts, r.progress, r.version, s.summary, r.error, r.submitted_by"
#define RUN_FROM " FROM runs r LEFT JOIN results s ON s.run_id = r.id"

/* The run the claim takes: among the submitters with a queued run at the
 * highest queued priority, the one claimed from least recently (ties by
 * name), and that submitter's oldest run at that priority.  One seek of
 * runs_claim for the priority, then one seek of runs_fair per submitter
 * (a row of submitters per token name: a handful), so it stays fast with
 * 100,000 queued runs. */
#define CLAIM_NEXT                                                                                                     \
	"SELECT rid FROM (SELECT (SELECT r.id FROM runs r WHERE r.state = 'queued' AND r.priority = t.p AND "          \
	"r.submitted_by = u.name ORDER BY r.id LIMIT 1) AS rid, u.last_claim AS lc, u.name AS nm FROM "                \
	"(SELECT priority AS p FROM runs WHERE state = 'queued' ORDER BY priority DESC LIMIT 1) t, submitters u) "    \
	"WHERE rid IS NOT NULL ORDER BY lc, nm LIMIT 1"

/* X(id, what, sql): every cached statement; "what" names it in messages. */
#define Q__STMTS(X)                                                                                                    \
	X(ST_BEGIN, "begin", "BEGIN IMMEDIATE")                                                                        \
	X(ST_COMMIT, "commit", "COMMIT")                                                                               \
	X(ST_ROLLBACK, "rollback", "ROLLBACK")                                                                         \
	X(ST_SAVEPOINT, "savepoint", "SAVEPOINT q_op")                                                                 \
	X(ST_RELEASE, "release", "RELEASE q_op")                                                                       \
	X(ST_ROLLBACK_TO, "rollback to", "ROLLBACK TO q_op")                                                           \
	X(ST_USER_VERSION, "user_version", "PRAGMA user_version")                                                      \
	X(ST_CHANGE_INS, "log change",                                                                                 \
	  "INSERT INTO changes (run_id, kind, state, progress, at) SELECT id, ?2, state, progress, ?3 FROM runs "      \
	  "WHERE id = ?1")                                                                                             \
	X(ST_RUN_MARK, "log change", "UPDATE runs SET version = version + 1, seq = ?2, updated_at = ?3 WHERE id = ?1") \
	X(ST_CHANGE_PRUNE, "prune changes", "DELETE FROM changes WHERE seq <= ?1")                                     \
	X(ST_BATCH_INS, "new batch", "INSERT INTO batches (kind, spec, created_at) VALUES (?1, ?2, ?3)")               \
	X(ST_BATCH_EXISTS, "find batch", "SELECT 1 FROM batches WHERE id = ?1")                                        \
	X(ST_BATCH_GET, "get batch", "SELECT kind, spec, created_at FROM batches WHERE id = ?1")                       \
	X(ST_RUN_INS, "submit",                                                                                        \
	  "INSERT INTO runs (state, setup, setup_hash, label, batch_id, priority, max_attempts, created_at, "          \
	  "updated_at, submitted_by) VALUES ('queued', ?1, ?2, ?3, ?4, ?5, ?6, ?7, ?7, ?8)")                           \
	X(ST_SUBMITTER_INS, "submitter",                                                                               \
	  "INSERT INTO submitters (name) VALUES (?1) ON CONFLICT (name) DO NOTHING")                                   \
	X(ST_ACTIVE, "active runs",                                                                                    \
	  "SELECT count(*) FROM runs WHERE submitted_by = ?1 AND state IN ('queued', 'running')")                      \
	X(ST_IDEM_GET, "idempotency",                                                                                  \
	  "SELECT body_hash, status, response FROM idempotency WHERE key = ?1 AND created_at >= ?2")                   \
	X(ST_IDEM_HASH, "idempotency", "SELECT body_hash FROM idempotency WHERE key = ?1")                             \
	X(ST_IDEM_PRUNE, "idempotency", "DELETE FROM idempotency WHERE created_at < ?1")                               \
	X(ST_IDEM_PUT, "idempotency",                                                                                  \
	  "INSERT INTO idempotency (key, body_hash, status, response, created_at) VALUES (?1, ?2, ?3, ?4, ?5) "        \
	  "ON CONFLICT (key) DO NOTHING")                                                                              \
	X(ST_CLAIM, "claim",                                                                                           \
	  "UPDATE runs SET state = 'running', started_at = ?1, finished_at = NULL, attempts = attempts + 1, "          \
	  "progress = 0, pid = NULL, job_id = NULL, cancel_requested = 0 WHERE id = (" CLAIM_NEXT ") "                 \
	  "RETURNING id, attempts, setup, submitted_by")                                                               \
	X(ST_CLAIM_TURN, "claim",                                                                                      \
	  "UPDATE submitters SET last_claim = (SELECT max(last_claim) FROM submitters) + 1 WHERE name = ?1")           \
	X(ST_STATE, "find run", "SELECT state FROM runs WHERE id = ?1")                                                \
	X(ST_SET_PID, "set pid", "UPDATE runs SET pid = ?2 WHERE id = ?1")                                             \
	X(ST_SET_JOB, "set job", "UPDATE runs SET job_id = ?2 WHERE id = ?1")                                          \
	X(ST_JOBS, "running jobs",                                                                                     \
	  "SELECT id, job_id, attempts, cancel_requested FROM runs WHERE state = 'running' AND job_id IS NOT NULL "   \
	  "ORDER BY id")                                                                                               \
	X(ST_PROGRESS, "progress",                                                                                     \
	  "UPDATE runs SET progress = ?2 WHERE id = ?1 AND state = 'running' AND progress <> ?2")                      \
	X(ST_FINISH, "finish",                                                                                         \
	  "UPDATE runs SET state = ?2, finished_at = ?3, pid = NULL, error = ?4, "                                     \
	  "progress = CASE WHEN ?2 = 'done' THEN 1.0 ELSE progress END WHERE id = ?1 AND state = 'running'")           \
	X(ST_RESULT_DEL, "delete result", "DELETE FROM results WHERE run_id = ?1")                                     \
	X(ST_SERIES_DEL, "delete series", "DELETE FROM series WHERE run_id = ?1")                                      \
	X(ST_FILES_DEL, "delete files", "DELETE FROM run_files WHERE run_id = ?1")                                     \
	X(ST_FILE_INS, "store file",                                                                                   \
	  "INSERT INTO run_files (run_id, name, encoding, size, body) VALUES (?1, ?2, ?3, ?4, ?5)")                    \
	X(ST_FILE_SEL, "file", "SELECT encoding, size, body FROM run_files WHERE run_id = ?1 AND name = ?2")           \
	X(ST_RESULT_INS, "store result",                                                                               \
	  "INSERT INTO results (run_id, summary, model_version) VALUES (?1, ?2, ?3)")                                  \
	X(ST_RESULT_COLS, "result columns", "SELECT name FROM pragma_table_info('results')")                          \
	X(ST_SERIES_INS, "store series",                                                                               \
	  "INSERT INTO series (run_id, ord, name, unit, data) VALUES (?1, ?2, ?3, ?4, ?5)")                            \
	X(ST_REQUEUE, "requeue",                                                                                       \
	  "UPDATE runs SET state = 'queued', attempts = max(attempts - ?2, 0), started_at = NULL, "                    \
	  "finished_at = NULL, progress = 0, pid = NULL, job_id = NULL, cancel_requested = 0 "                        \
	  "WHERE id = ?1 AND state = 'running'")                                                                       \
	X(ST_RUNNING, "recover",                                                                                       \
	  "SELECT id, attempts, max_attempts, cancel_requested FROM runs WHERE state = 'running' AND job_id IS NULL "  \
	  "ORDER BY id")                                                                                               \
	X(ST_CANCEL_QUEUED, "cancel",                                                                                  \
	  "UPDATE runs SET state = 'canceled', finished_at = ?2 WHERE id = ?1 AND state = 'queued'")                   \
	X(ST_CANCEL_MARK, "cancel", "UPDATE runs SET cancel_requested = 1 WHERE id = ?1 AND state = 'running'")        \
	X(ST_CANCEL_REQ, "cancel", "SELECT cancel_requested FROM runs WHERE id = ?1 AND state = 'running'")            \
	X(ST_RETRY, "retry",                                                                                           \
	  "UPDATE runs SET state = 'queued', attempts = 0, error = NULL, progress = 0, started_at = NULL, "            \
	  "finished_at = NULL, pid = NULL, job_id = NULL, cancel_requested = 0 "                                      \
	  "WHERE id = ?1 AND state IN ('failed', 'canceled')")                                                         \
	X(ST_DELETE, "delete", "DELETE FROM runs WHERE id = ?1 AND state <> 'running'")                                \
	X(ST_GET, "get run", "SELECT " RUN_COLS RUN_FROM " WHERE r.id = ?1")                                           \
	X(ST_SUMMARY, "summary",                                                                                       \
	  "SELECT s.summary FROM runs r JOIN results s ON s.run_id = r.id WHERE r.id = ?1 AND r.state = 'done'")       \
	X(ST_SERIES_SEL, "series", "SELECT name, unit, data FROM series WHERE run_id = ?1 ORDER BY ord")               \
	X(ST_COUNTS_ALL, "counts", "SELECT state, count(*) FROM runs GROUP BY state")                                  \
	X(ST_COUNTS_BATCH, "counts", "SELECT state, count(*) FROM runs WHERE batch_id = ?1 GROUP BY state")            \
	X(ST_DOC_GET, "get run",                                                                                       \
	  "SELECT r.version, d.doc FROM runs r LEFT JOIN run_docs d ON d.run_id = r.id AND d.format = ?2 "           \
	  "WHERE r.id = ?1")                                                                                           \
	X(ST_DOC_PUT, "store document", "INSERT OR REPLACE INTO run_docs (run_id, format, doc) VALUES (?1, ?2, ?3)")  \
	X(ST_SEQ, "change seq", "SELECT coalesce(max(seq), 0) FROM changes")                                           \
	X(ST_OLDEST, "events", "SELECT coalesce(min(seq), 0) FROM changes")                                            \
	X(ST_EVENTS, "events",                                                                                         \
	  "SELECT seq, run_id, state, progress, kind FROM changes WHERE seq > ?1 ORDER BY seq LIMIT ?2")

enum stmt_id {
#define ST__ENUM(id, what, sql) id,
	Q__STMTS(ST__ENUM)
#undef ST__ENUM
	    ST_COUNT
};

static const char *const stmt_sql[ST_COUNT] = {
#define ST__SQL(id, what, sql) [id] = sql,
    Q__STMTS(ST__SQL)
#undef ST__SQL
};

static const char *const stmt_what[ST_COUNT] = {
#define ST__WHAT(id, what, sql) [id] = what,
    Q__STMTS(ST__WHAT)
#undef ST__WHAT
};

/* The shapes of a list filter (list_shape): a bit per state, batch, ids,
 * cursor, order. */
#define LIST_SHAPES (1 << (Q_NSTATES + 4))

/* At most this many metrics are columns of results. */
#define METRIC_COLS_MAX 64

struct q_db {
	sqlite3 *db;                /* the one writing connection */
	sqlite3_stmt *st[ST_COUNT]; /* prepared on first use, finalized by q_close */
	/* The metrics (core/metric.h) that results has a column for, and the
	 * UPDATE that sets them; both built on the first import. */
	sqlite3_stmt *metric_upd;
	int metric_col[METRIC_COLS_MAX]; /* sim_metric_at() indexes, in the UPDATE's order */
	int n_metric_cols;
	int metric_cols_known; /* 1 once prep_metric_cols succeeded */
	/* Stored run documents (run_docs): the format this build renders,
	 * and the list statements by the shape of their filter (list_shape). */
	int64_t doc_format;
	sqlite3_stmt *list_st[LIST_SHAPES];
};

/* ------------------------------------------------------------------------ */
/* helpers                                                                   */
/* ------------------------------------------------------------------------ */

static int dir_refuses_writes(const char *path);

/* Map an SQLite result to a Q_E* code and say what failed. */
static int sql_error(sqlite3 *db, int rc, const char *what, char *err)
{
	int code = Q_ESQL;
	int sys = db ? sqlite3_system_errno(db) : 0;
	/* SQLite takes the errno of an I/O error after the fact, and a failed
	 * WAL write (SQLITE_IOERR_WRITE) often shows 0: a write refused by a
	 * read-only file system then came out as Q_ESQL (HTTP 500).  Look at
	 * the database's directory instead (storage.sh). */
	if (sys == 0 && db && (rc & 0xff) == SQLITE_IOERR) {
		const char *file = sqlite3_db_filename(db, "main");
		if (file && *file && dir_refuses_writes(file))
			sys = EROFS;
	}
	switch (rc & 0xff) {
	case SQLITE_FULL:
		code = Q_EFULL;
		break;
	case SQLITE_READONLY:
	case SQLITE_PERM:
		code = Q_EREADONLY;
		break;
	case SQLITE_CANTOPEN:
	case SQLITE_IOERR:
		if (sys == EACCES || sys == EPERM || sys == EROFS)
			code = Q_EREADONLY;
		else if (sys == ENOSPC || sys == EDQUOT)
			code = Q_EFULL;
		break;
	case SQLITE_CONSTRAINT:
		code = Q_EINVAL;
		break;
	default:
		break;
	}
	const char *msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
	if (sys != 0 && ((rc & 0xff) == SQLITE_CANTOPEN || (rc & 0xff) == SQLITE_IOERR))
		return q__error(err, code, "%s: %s (%s)", what, msg, strerror(sys));
	return q__error(err, code, "%s: %s", what, msg);
}

static int prep(struct q_db *q, enum stmt_id id, sqlite3_stmt **out, char *err)
{
	if (q->st[id] == NULL) {
		int rc = sqlite3_prepare_v3(q->db, stmt_sql[id], -1, SQLITE_PREPARE_PERSISTENT, &q->st[id], NULL);
		if (rc != SQLITE_OK)
			return sql_error(q->db, rc, stmt_what[id], err);
	}
	*out = q->st[id];
	return 0;
}

static void finish(sqlite3_stmt *s)
{
	sqlite3_reset(s);
	sqlite3_clear_bindings(s);
}

/* Bind parameters 1, 2, ... by fmt: i int64_t, I int64_t with 0 as NULL,
 * d int, f double, F double with NaN as NULL, s string (NULL as NULL),
 * b blob (const void *, int length).  Strings and blobs must outlive the
 * statement's steps. */
static int bind_v(sqlite3_stmt *s, const char *fmt, va_list ap)
{
	int rc = SQLITE_OK;
	for (int i = 1; *fmt != '\0' && rc == SQLITE_OK; fmt++, i++) {
		switch (*fmt) {
		case 'i':
			rc = sqlite3_bind_int64(s, i, va_arg(ap, int64_t));
			break;
		case 'I': {
			int64_t v = va_arg(ap, int64_t);
			rc = v ? sqlite3_bind_int64(s, i, v) : sqlite3_bind_null(s, i);
			break;
		}
		case 'd':
			rc = sqlite3_bind_int(s, i, va_arg(ap, int));
			break;
		case 'f':
			rc = sqlite3_bind_double(s, i, va_arg(ap, double));
			break;
		case 'F': {
			double v = va_arg(ap, double);
			rc = isnan(v) ? sqlite3_bind_null(s, i) : sqlite3_bind_double(s, i, v);
			break;
		}
		case 's': {
			const char *v = va_arg(ap, const char *);
			rc = v ? sqlite3_bind_text(s, i, v, -1, SQLITE_STATIC) : sqlite3_bind_null(s, i);
			break;
		}
		case 'b': {
			const void *p = va_arg(ap, const void *);
			int n = va_arg(ap, int);
			rc = n > 0 ? sqlite3_bind_blob(s, i, p, n, SQLITE_STATIC) : sqlite3_bind_zeroblob(s, i, 0);
			break;
		}
		default:
			assert(!"bad bind format");
			rc = SQLITE_MISUSE;
		}
	}
	return rc;
}

/* Prepare (cached) and bind a statement whose rows the caller steps; the
 * caller ends with finish(). */
static int query(struct q_db *q, enum stmt_id id, sqlite3_stmt **out, char *err, const char *fmt, ...)
{
	int rc = prep(q, id, out, err);
	if (rc < 0)
		return rc;
	va_list ap;
	va_start(ap, fmt);
	int brc = bind_v(*out, fmt, ap);
	va_end(ap);
	if (brc != SQLITE_OK) {
		rc = sql_error(q->db, brc, stmt_what[id], err);
		finish(*out);
		return rc;
	}
	return 0;
}

/* Run a statement to its end: the number of rows it changed, or Q_E*. */
static int run(struct q_db *q, enum stmt_id id, char *err, const char *fmt, ...)
{
	sqlite3_stmt *s = NULL;
	int rc = prep(q, id, &s, err);
	if (rc < 0)
		return rc;
	va_list ap;
	va_start(ap, fmt);
	int src = bind_v(s, fmt, ap);
	va_end(ap);
	if (src == SQLITE_OK) {
		while ((src = sqlite3_step(s)) == SQLITE_ROW)
			;
	}
	rc =
	    src == SQLITE_DONE || src == SQLITE_OK ? sqlite3_changes(q->db) : sql_error(q->db, src, stmt_what[id], err);
	finish(s);
	return rc;
}

/* The error of a step that returned neither a row nor the end. */
static int step_error(struct q_db *q, enum stmt_id id, int src, char *err)
{
	return sql_error(q->db, src, stmt_what[id], err);
}

/* Make one call atomic: BEGIN IMMEDIATE when no transaction is open (*own
 * = 1), else a savepoint inside the caller's transaction. */
static int tx_open(struct q_db *q, int *own, char *err)
{
	*own = sqlite3_get_autocommit(q->db);
	int rc = run(q, *own ? ST_BEGIN : ST_SAVEPOINT, err, "");
	return rc < 0 ? rc : 0;
}

/* End what tx_open began: commit (or release) when rc >= 0, else roll it
 * back; returns rc, or the commit's error. */
static int tx_close(struct q_db *q, int own, int rc, char *err)
{
	if (rc >= 0) {
		int c = run(q, own ? ST_COMMIT : ST_RELEASE, err, "");
		if (c >= 0)
			return rc;
		rc = c;
	}
	/* errors here are ignored: SQLite may have rolled back already */
	if (own) {
		if (!sqlite3_get_autocommit(q->db))
			run(q, ST_ROLLBACK, NULL, "");
	} else if (!sqlite3_get_autocommit(q->db)) {
		run(q, ST_ROLLBACK_TO, NULL, "");
		run(q, ST_RELEASE, NULL, "");
	}
	return rc;
}

/* Record a change of run id (its state and progress after the change):
 * a changes row, the run's version and seq, the pruning of old changes. */
static int log_change(struct q_db *q, int64_t id, const char *kind, int64_t now, char *err)
{
	int rc = run(q, ST_CHANGE_INS, err, "isi", id, kind, now);
	if (rc <= 0)
		return rc < 0 ? rc : q__error(err, Q_ENOTFOUND, "run %lld: no such run", (long long)id);
	int64_t seq = sqlite3_last_insert_rowid(q->db);
	rc = run(q, ST_RUN_MARK, err, "iii", id, seq, now);
	if (rc >= 0 && seq > CHANGES_KEPT)
		rc = run(q, ST_CHANGE_PRUNE, err, "i", (int64_t)(seq - CHANGES_KEPT));
	return rc < 0 ? rc : 0;
}

/* The state of run id: 0, Q_ENOTFOUND or Q_E*. */
static int run_state(struct q_db *q, int64_t id, enum q_state *st, char *err)
{
	sqlite3_stmt *s = NULL;
	int rc = query(q, ST_STATE, &s, err, "i", id);
	if (rc < 0)
		return rc;
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW) {
		if (q_state_parse((const char *)sqlite3_column_text(s, 0), st) != 0)
			rc = q__error(err, Q_ESQL, "run %lld: unknown state in the database", (long long)id);
	} else if (src == SQLITE_DONE) {
		rc = q__error(err, Q_ENOTFOUND, "run %lld: no such run", (long long)id);
	} else {
		rc = step_error(q, ST_STATE, src, err);
	}
	finish(s);
	return rc;
}

/* Why a conditional update of run id changed nothing: Q_ENOTFOUND or
 * Q_ESTATE (naming the state it is in). */
static int not_updated(struct q_db *q, int64_t id, const char *action, char *err)
{
	enum q_state st;
	int rc = run_state(q, id, &st, err);
	if (rc < 0)
		return rc;
	return q__error(err, Q_ESTATE, "run %lld: cannot %s a %s run", (long long)id, action, q_state_name(st));
}

static int pragma_int(struct q_db *q, enum stmt_id id, int *v, char *err)
{
	sqlite3_stmt *s = NULL;
	int rc = query(q, id, &s, err, "");
	if (rc < 0)
		return rc;
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW)
		*v = sqlite3_column_int(s, 0);
	else
		rc = step_error(q, id, src, err);
	finish(s);
	return rc;
}

/* ------------------------------------------------------------------------ */
/* opening, migrations, transactions                                         */
/* ------------------------------------------------------------------------ */

static int exec(struct q_db *q, const char *sql, const char *what, char *err)
{
	int rc = sqlite3_exec(q->db, sql, NULL, NULL, NULL);
	return rc == SQLITE_OK ? 0 : sql_error(q->db, rc, what, err);
}

static int set_pragmas(struct q_db *q, const char *path, char *err)
{
	sqlite3_stmt *s = NULL;
	int rc = sqlite3_prepare_v2(q->db, "PRAGMA journal_mode = WAL", -1, &s, NULL);
	if (rc != SQLITE_OK)
		return sql_error(q->db, rc, path, err);
	rc = sqlite3_step(s);
	if (rc != SQLITE_ROW) {
		rc = sql_error(q->db, rc, path, err);
		sqlite3_finalize(s);
		return rc;
	}
	const char *mode = (const char *)sqlite3_column_text(s, 0);
	int wal = mode != NULL && strcmp(mode, "wal") == 0;
	if (!wal)
		q__error(err, Q_ESQL, "%s: cannot switch to WAL (journal mode %s)", path, mode ? mode : "?");
	sqlite3_finalize(s);
	if (!wal)
		return Q_ESQL;
	if ((rc = exec(q, "PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON", path, err)) < 0)
		return rc;
	sqlite3_stmt *fk = NULL;
	if (sqlite3_prepare_v2(q->db, "PRAGMA foreign_keys", -1, &fk, NULL) != SQLITE_OK)
		return sql_error(q->db, SQLITE_ERROR, path, err);
	int on = sqlite3_step(fk) == SQLITE_ROW && sqlite3_column_int(fk, 0) == 1;
	sqlite3_finalize(fk);
	return on ? 0 : q__error(err, Q_ESQL, "%s: this SQLite does not enforce foreign keys", path);
}

/* Apply the migrations after the file's version, each in its own
 * transaction; the version is read again under the write lock. */
static int migrate(struct q_db *q, const char *path, int v, char *err)
{
	while (v < q__n_migrations) {
		int rc = run(q, ST_BEGIN, err, "");
		if (rc < 0)
			return rc;
		if ((rc = pragma_int(q, ST_USER_VERSION, &v, err)) < 0)
			goto fail;
		if (v > q__n_migrations) {
			rc = q__error(err, Q_ENEWER, "%s: schema version %d is newer than this htatd's %d", path, v,
			              q__n_migrations);
			goto fail;
		}
		if (v == q__n_migrations) {
			run(q, ST_ROLLBACK, NULL, "");
			break;
		}
		char what[300], set[64];
		snprintf(what, sizeof what, "%s: migration %d", path, v + 1);
		snprintf(set, sizeof set, "PRAGMA user_version = %d", v + 1);
		if ((rc = exec(q, q__migrations[v], what, err)) < 0 || (rc = exec(q, set, what, err)) < 0)
			goto fail;
		if ((rc = run(q, ST_COMMIT, err, "")) < 0)
			goto fail;
		v++;
		continue;
	fail:
		if (!sqlite3_get_autocommit(q->db))
			run(q, ST_ROLLBACK, NULL, "");
		return rc;
	}
	return 0;
}

/* A failure to open that comes from a directory we may not write: SQLite's
 * own errno is then often that of its read-only fallback (ENOENT). */
static int dir_refuses_writes(const char *path)
{
	char dir[4096];
	const char *slash = strrchr(path, '/');
	size_t n = slash == NULL ? 0 : slash == path ? 1 : (size_t)(slash - path);
	if (n >= sizeof dir)
		return 0;
	if (n == 0)
		strcpy(dir, ".");
	else
		memcpy(dir, path, n), dir[n] = '\0';
	return access(dir, W_OK) != 0 && (errno == EACCES || errno == EROFS || errno == EPERM);
}

/* Open the database at path (q.h): NULL on failure with err and *code. */
int q__private_file(const char *path)
{
	int fd = open(path, O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0600);
	if (fd < 0)
		return -errno;
	struct stat st;
	int rc = fstat(fd, &st) != 0 ? -errno : 0;
	if (rc == 0 && (st.st_mode & 07777 & ~(mode_t)0640) != 0 && fchmod(fd, st.st_mode & 0640) != 0)
		rc = -errno;
	close(fd);
	return rc;
}

struct q_db *q_open(const char *path, int *code, char *err)
{
	struct q_db *q = q__xcalloc(1, sizeof *q);
	/* not readable by other users (issue 24: htatd.db was 0644); where it
	 * cannot be made (a read-only directory) SQLite's open says why */
	(void)q__private_file(path);
	int v = 0, rc = sqlite3_open_v2(path, &q->db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, NULL);
	if (rc != SQLITE_OK) {
		rc = sql_error(q->db, rc, path, err);
		goto fail;
	}
	sqlite3_extended_result_codes(q->db, 1);
	sqlite3_busy_timeout(q->db, BUSY_TIMEOUT_MS);
	/* the version first: a newer file must be left exactly as it is */
	if ((rc = pragma_int(q, ST_USER_VERSION, &v, err)) < 0)
		goto fail;
	if (v > q__n_migrations) {
		rc = q__error(err, Q_ENEWER, "%s: schema version %d is newer than this htatd's %d", path, v,
		              q__n_migrations);
		goto fail;
	}
	if ((rc = set_pragmas(q, path, err)) < 0 || (rc = migrate(q, path, v, err)) < 0)
		goto fail;
	q->doc_format = q__doc_format();
	if (code != NULL)
		*code = 0;
	return q;
fail:
	if (rc == Q_ESQL && dir_refuses_writes(path))
		rc = q__error(err, Q_EREADONLY, "%s: cannot open the database: its directory is not writable", path);
	if (code != NULL)
		*code = rc;
	q_close(q);
	return NULL;
}

/* Close the connection (rolling back an open transaction); NULL is a
 * no-op. */
void q_close(struct q_db *q)
{
	if (q == NULL)
		return;
	for (int i = 0; i < ST_COUNT; i++)
		sqlite3_finalize(q->st[i]);
	sqlite3_finalize(q->metric_upd);
	for (int i = 0; i < LIST_SHAPES; i++)
		sqlite3_finalize(q->list_st[i]);
	sqlite3_close(q->db);
	free(q);
}

struct sqlite3 *q__handle(struct q_db *q)
{
	return q->db;
}

/* The newest schema version this build knows: the number of migrations. */
int q_schema_version(void)
{
	return q__n_migrations;
}

/* BEGIN IMMEDIATE: 0, Q_EINVAL when a transaction is already open, Q_E*. */
int q_begin(struct q_db *q, char *err)
{
	if (!sqlite3_get_autocommit(q->db))
		return q__error(err, Q_EINVAL, "a transaction is already open");
	int rc = run(q, ST_BEGIN, err, "");
	return rc < 0 ? rc : 0;
}

/* COMMIT: 0, Q_EINVAL when none is open, Q_E* (the transaction is then
 * rolled back). */
int q_commit(struct q_db *q, char *err)
{
	if (sqlite3_get_autocommit(q->db))
		return q__error(err, Q_EINVAL, "no transaction is open");
	int rc = run(q, ST_COMMIT, err, "");
	if (rc < 0 && !sqlite3_get_autocommit(q->db))
		run(q, ST_ROLLBACK, NULL, "");
	return rc < 0 ? rc : 0;
}

/* ROLLBACK of the open transaction, if any. */
void q_rollback(struct q_db *q)
{
	if (!sqlite3_get_autocommit(q->db))
		run(q, ST_ROLLBACK, NULL, "");
}

/* ------------------------------------------------------------------------ */
/* submitting                                                                */
/* ------------------------------------------------------------------------ */

static char *dump_compact(const json_t *j)
{
	return json_dumps(j, JSON_COMPACT | JSON_ENCODE_ANY | JSON_REAL_PRECISION(17));
}

/* A new batch (q.h): 0 and *id; Q_EINVAL for another kind, Q_E*. */
int q_batch_new(struct q_db *q, const char *kind, json_t *spec, int64_t *id, char *err)
{
	if (kind == NULL || (strcmp(kind, "batch") != 0 && strcmp(kind, "sweep") != 0))
		return q__error(err, Q_EINVAL, "batch kind must be \"batch\" or \"sweep\"");
	char *text = spec && !json_is_null(spec) ? dump_compact(spec) : NULL;
	if (spec && !json_is_null(spec) && text == NULL)
		return q__error(err, Q_EINVAL, "batch spec cannot be encoded as JSON");
	int rc = run(q, ST_BATCH_INS, err, "ssi", kind, text, base_now_ms());
	free(text);
	if (rc < 0)
		return rc;
	if (id != NULL)
		*id = sqlite3_last_insert_rowid(q->db);
	return 0;
}

static int check_new(const struct q_new *r, int i, char *err)
{
	if (r->setup == NULL || r->setup_hash == NULL)
		return q__error(err, Q_EINVAL, "run %d: setup and setup_hash are required", i);
	if (r->priority < 0 || r->priority > 9)
		return q__error(err, Q_EINVAL, "run %d: priority %d is outside 0..9", i, r->priority);
	if (r->max_attempts < 1)
		return q__error(err, Q_EINVAL, "run %d: max_attempts must be at least 1", i);
	json_t *setup = json_loads(r->setup, 0, NULL);
	int ok = json_is_object(setup);
	json_decref(setup);
	if (!ok)
		return q__error(err, Q_EINVAL, "run %d: setup is not a JSON object", i);
	json_t *label = json_string(r->label ? r->label : "");
	if (label == NULL)
		return q__error(err, Q_EINVAL, "run %d: label is not UTF-8", i);
	json_decref(label);
	return 0;
}

/* Insert n queued runs into batch (0 = none) atomically (q.h): 0 and
 * ids[i] (ids may be NULL); Q_EINVAL for a bad run or an unknown batch. */
int q_submit(struct q_db *q, const struct q_new *runs, int n, int64_t batch, int64_t *ids, char *err)
{
	if (n < 0 || (n > 0 && runs == NULL))
		return q__error(err, Q_EINVAL, "no runs to submit");
	for (int i = 0; i < n; i++) {
		int rc = check_new(&runs[i], i, err);
		if (rc < 0)
			return rc;
	}
	if (n == 0)
		return 0;
	int own, rc = tx_open(q, &own, err);
	if (rc < 0)
		return rc;
	if (batch != 0) {
		sqlite3_stmt *s = NULL;
		if ((rc = query(q, ST_BATCH_EXISTS, &s, err, "i", batch)) < 0)
			return tx_close(q, own, rc, err);
		int src = sqlite3_step(s);
		if (src == SQLITE_DONE)
			rc = q__error(err, Q_EINVAL, "no such batch %lld", (long long)batch);
		else if (src != SQLITE_ROW)
			rc = step_error(q, ST_BATCH_EXISTS, src, err);
		finish(s);
	}
	int64_t now = base_now_ms();
	for (int i = 0; i < n && rc >= 0; i++) {
		const struct q_new *r = &runs[i];
		const char *who = r->submitted_by ? r->submitted_by : "";
		/* the submitter's row first: last_insert_rowid must be the run's */
		if (i == 0 || strcmp(who, runs[i - 1].submitted_by ? runs[i - 1].submitted_by : "") != 0)
			rc = run(q, ST_SUBMITTER_INS, err, "s", who);
		if (rc >= 0)
			rc = run(q, ST_RUN_INS, err, "sssIddis", r->setup, r->setup_hash, r->label ? r->label : "", batch,
			         r->priority, r->max_attempts, now, who);
		if (rc < 0)
			break;
		int64_t id = sqlite3_last_insert_rowid(q->db);
		rc = log_change(q, id, "created", now, err);
		if (ids != NULL)
			ids[i] = id;
	}
	rc = tx_close(q, own, rc, err);
	return rc < 0 ? rc : 0;
}

/* Queued and running runs of one submitter (q.h): 0 and *n, Q_E*. */
int q_active_count(struct q_db *q, const char *submitter, int64_t *n, char *err)
{
	sqlite3_stmt *s = NULL;
	int rc = query(q, ST_ACTIVE, &s, err, "s", submitter ? submitter : "");
	if (rc < 0)
		return rc;
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW)
		*n = sqlite3_column_int64(s, 0);
	else
		rc = step_error(q, ST_ACTIVE, src, err);
	finish(s);
	return rc < 0 ? rc : 0;
}

/* Idempotency-Key lookup (q.h): 1 with *status and *response (free()),
 * 0 when unseen (or older than 24 h), Q_ECONFLICT, Q_E*. */
int q_idem_get(struct q_db *q, const char *key, const char *body_hash, int *status, char **response, char *err)
{
	if (key == NULL || body_hash == NULL)
		return q__error(err, Q_EINVAL, "idempotency key and body hash are required");
	sqlite3_stmt *s = NULL;
	int rc = query(q, ST_IDEM_GET, &s, err, "si", key, (int64_t)(base_now_ms() - IDEM_TTL_MS));
	if (rc < 0)
		return rc;
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW) {
		const char *h = (const char *)sqlite3_column_text(s, 0);
		const char *resp = (const char *)sqlite3_column_text(s, 2);
		if (h == NULL || strcmp(h, body_hash) != 0) {
			rc = q__error(err, Q_ECONFLICT, "idempotency key reused with another request body");
		} else {
			if (status != NULL)
				*status = sqlite3_column_int(s, 1);
			if (response != NULL)
				*response = q__xstrdup(resp ? resp : "");
			rc = 1;
		}
	} else if (src != SQLITE_DONE) {
		rc = step_error(q, ST_IDEM_GET, src, err);
	}
	finish(s);
	return rc;
}

/* Store the first response to key (q.h); keys older than 24 h are dropped
 * first.  0 (also when key is already stored with this body_hash: the
 * first response stays), Q_ECONFLICT with another body_hash, Q_E*. */
int q_idem_put(struct q_db *q, const char *key, const char *body_hash, int status, const char *response, char *err)
{
	if (key == NULL || body_hash == NULL || response == NULL)
		return q__error(err, Q_EINVAL, "idempotency key, body hash and response are required");
	int64_t now = base_now_ms();
	int own, rc = tx_open(q, &own, err);
	if (rc < 0)
		return rc;
	rc = run(q, ST_IDEM_PRUNE, err, "i", (int64_t)(now - IDEM_TTL_MS));
	if (rc >= 0)
		rc = run(q, ST_IDEM_PUT, err, "ssdsi", key, body_hash, status, response, now);
	if (rc == 0) {
		sqlite3_stmt *s = NULL;
		if ((rc = query(q, ST_IDEM_HASH, &s, err, "s", key)) >= 0) {
			int src = sqlite3_step(s);
			if (src == SQLITE_ROW) {
				const char *h = (const char *)sqlite3_column_text(s, 0);
				if (h == NULL || strcmp(h, body_hash) != 0)
					rc = q__error(err, Q_ECONFLICT,
					              "idempotency key reused with another request body");
			} else {
				rc = step_error(q, ST_IDEM_HASH, src == SQLITE_DONE ? SQLITE_ERROR : src, err);
			}
			finish(s);
		}
	}
	rc = tx_close(q, own, rc, err);
	return rc < 0 ? rc : 0;
}

/* ------------------------------------------------------------------------ */
/* the scheduler's side                                                      */
/* ------------------------------------------------------------------------ */

/* Claim the next queued run (q.h): 1 and *out (out->setup: free()), 0 when
 * none is queued, Q_E*. */
int q_claim(struct q_db *q, int64_t now_ms, struct q_claimed *out, char *err)
{
	int own, rc = tx_open(q, &own, err);
	if (rc < 0)
		return rc;
	sqlite3_stmt *s = NULL;
	int64_t id = 0;
	int attempt = 0;
	char *setup = NULL, who[Q_NAME_LEN] = "";
	if ((rc = query(q, ST_CLAIM, &s, err, "i", now_ms)) >= 0) {
		int src = sqlite3_step(s);
		if (src == SQLITE_ROW) {
			id = sqlite3_column_int64(s, 0);
			attempt = sqlite3_column_int(s, 1);
			const char *t = (const char *)sqlite3_column_text(s, 2);
			setup = q__xstrdup(t ? t : "{}");
			const char *w = (const char *)sqlite3_column_text(s, 3);
			snprintf(who, sizeof who, "%s", w ? w : "");
			src = sqlite3_step(s);
		}
		if (src != SQLITE_DONE)
			rc = step_error(q, ST_CLAIM, src, err);
		finish(s);
	}
	if (rc >= 0 && id != 0)
		rc = run(q, ST_CLAIM_TURN, err, "s", who);
	if (rc >= 0 && id != 0)
		rc = log_change(q, id, "state", now_ms, err);
	rc = tx_close(q, own, rc, err);
	if (rc < 0 || id == 0) {
		free(setup);
		return rc < 0 ? rc : 0;
	}
	out->id = id;
	out->attempt = attempt;
	out->setup = setup;
	return 1;
}

/* Record the worker's pid, 0 clearing it; not a change of the run's
 * representation (no version bump).  0, Q_ENOTFOUND, Q_E*. */
int q_set_pid(struct q_db *q, int64_t id, int pid, char *err)
{
	int rc = run(q, ST_SET_PID, err, "iI", id, (int64_t)pid);
	if (rc == 0)
		return q__error(err, Q_ENOTFOUND, "run %lld: no such run", (long long)id);
	return rc < 0 ? rc : 0;
}

/* Record the Slurm job of a running run (NULL clears it). */
int q_set_job(struct q_db *q, int64_t id, const char *job_id, char *err)
{
	int rc = run(q, ST_SET_JOB, err, "is", id, job_id);
	if (rc == 0)
		return q__error(err, Q_ENOTFOUND, "run %lld: no such run", (long long)id);
	return rc < 0 ? rc : 0;
}

/* Running runs that are Slurm jobs (q.h). */
int q_running_jobs(struct q_db *q, struct q_job **out, int *n, char *err)
{
	*out = NULL;
	*n = 0;
	sqlite3_stmt *s = NULL;
	int rc = query(q, ST_JOBS, &s, err, "");
	if (rc < 0)
		return rc;
	int cap = 0, k = 0, src;
	struct q_job *jobs = NULL;
	while ((src = sqlite3_step(s)) == SQLITE_ROW) {
		if (k == cap) {
			cap = cap ? 2 * cap : 16;
			struct q_job *nj = q__xmalloc((size_t)cap * sizeof *nj);
			if (k)
				memcpy(nj, jobs, (size_t)k * sizeof *nj);
			free(jobs);
			jobs = nj;
		}
		jobs[k].id = sqlite3_column_int64(s, 0);
		const unsigned char *j = sqlite3_column_text(s, 1);
		snprintf(jobs[k].job_id, sizeof jobs[k].job_id, "%s", j ? (const char *)j : "");
		jobs[k].attempts = sqlite3_column_int(s, 2);
		jobs[k].cancel = sqlite3_column_int(s, 3);
		k++;
	}
	if (src != SQLITE_DONE)
		rc = step_error(q, ST_JOBS, src, err);
	finish(s);
	if (rc < 0) {
		free(jobs);
		return rc;
	}
	*out = jobs;
	*n = k;
	return 0;
}

/* Progress of a running run, clamped to 0..1 (q.h).  An unchanged value or
 * another state is a no-op returning 0; Q_EINVAL for NaN, Q_ENOTFOUND. */
int q_progress(struct q_db *q, int64_t id, double progress, char *err)
{
	if (isnan(progress))
		return q__error(err, Q_EINVAL, "progress is not a number");
	progress = progress < 0 ? 0 : progress > 1 ? 1 : progress;
	int own, rc = tx_open(q, &own, err);
	if (rc < 0)
		return rc;
	rc = run(q, ST_PROGRESS, err, "if", id, progress);
	if (rc > 0) {
		rc = log_change(q, id, "progress", base_now_ms(), err);
	} else if (rc == 0) {
		enum q_state st;
		rc = run_state(q, id, &st, err);
	}
	rc = tx_close(q, own, rc, err);
	return rc < 0 ? rc : 0;
}

static void encode_le(const double *v, int n, unsigned char *out)
{
	for (int i = 0; i < n; i++) {
		uint64_t u;
		memcpy(&u, &v[i], sizeof u);
		for (int b = 0; b < 8; b++)
			out[8 * i + b] = (unsigned char)(u >> (8 * b));
	}
}

static void decode_le(const unsigned char *in, int n, double *v)
{
	for (int i = 0; i < n; i++) {
		uint64_t u = 0;
		for (int b = 0; b < 8; b++)
			u |= (uint64_t)in[8 * i + b] << (8 * b);
		memcpy(&v[i], &u, sizeof u);
	}
}

static int check_series(const struct q_series *s, char *err)
{
	if (s == NULL)
		return 0;
	if (s->nchannels < 0 || s->nrows < 0 || s->nrows > INT_MAX / 8 || (s->nchannels > 0 && s->ch == NULL))
		return q__error(err, Q_EINVAL, "malformed series (%d channels, %d rows)", s->nchannels, s->nrows);
	for (int i = 0; i < s->nchannels; i++) {
		if (s->ch[i].name == NULL || (s->nrows > 0 && s->ch[i].values == NULL))
			return q__error(err, Q_EINVAL, "series channel %d has no name or no values", i);
		json_t *t = json_string(s->ch[i].name);
		json_t *u = json_string(s->ch[i].unit ? s->ch[i].unit : "");
		int ok = t && u;
		json_decref(t);
		json_decref(u);
		if (!ok)
			return q__error(err, Q_EINVAL, "series channel %d: name or unit is not UTF-8", i);
	}
	return 0;
}

static double summary_num(const json_t *summary, const char *key)
{
	const json_t *v = json_object_get(summary, key);
	return json_is_number(v) ? json_number_value(v) : NAN;
}

/* The files of q_finish_done: named, a known encoding, a body, at most
 * 1 GiB each (SQLite's blob limit), no name twice. */
static int check_files(const struct q_file *f, int n, char *err)
{
	if (n < 0 || (n > 0 && f == NULL))
		return q__error(err, Q_EINVAL, "malformed file list (%d files)", n);
	for (int i = 0; i < n; i++) {
		size_t nl = strnlen(f[i].name, sizeof f[i].name);
		if (nl == 0 || nl == sizeof f[i].name)
			return q__error(err, Q_EINVAL, "file %d: no name, or one too long", i);
		if (strcmp(f[i].encoding, "identity") != 0 && strcmp(f[i].encoding, "gzip") != 0)
			return q__error(err, Q_EINVAL, "file %s: unknown encoding '%.15s'", f[i].name, f[i].encoding);
		if ((f[i].len > 0 && f[i].body == NULL) || f[i].len > ((size_t)1 << 30) ||
		    f[i].size > (size_t)INT64_MAX)
			return q__error(err, Q_EINVAL, "file %s: no body, or larger than 1 GiB", f[i].name);
		for (int k = 0; k < i; k++)
			if (strcmp(f[k].name, f[i].name) == 0)
				return q__error(err, Q_EINVAL, "file %s: given twice", f[i].name);
	}
	return 0;
}

/* Build q->metric_upd: "UPDATE results SET m1 = ?2, ... WHERE run_id = ?1"
 * for every metric of core/metric.h whose name is a column of results (the
 * migrations decide which; the names come from the table).  0, or Q_E*. */
static int prep_metric_cols(struct q_db *q, char *err)
{
	sqlite3_stmt *s = NULL;
	int rc = prep(q, ST_RESULT_COLS, &s, err);
	if (rc < 0)
		return rc;
	char sql[4096];
	size_t len = (size_t)snprintf(sql, sizeof sql, "UPDATE results SET");
	int src, n = 0;
	while ((src = sqlite3_step(s)) == SQLITE_ROW) {
		const struct sim_metric *m = sim_metric_find((const char *)sqlite3_column_text(s, 0));
		if (m == NULL)
			continue;
		if (n == METRIC_COLS_MAX || len + strlen(m->name) + 32 >= sizeof sql) {
			finish(s);
			return q__error(err, Q_ESQL, "%s", "result columns: too many metric columns");
		}
		q->metric_col[n] = (int)(m - sim_metric_at(0));
		len += (size_t)snprintf(sql + len, sizeof sql - len, "%s \"%s\" = ?%d", n ? "," : "", m->name, n + 2);
		n++;
	}
	finish(s);
	if (src != SQLITE_DONE)
		return step_error(q, ST_RESULT_COLS, src, err);
	snprintf(sql + len, sizeof sql - len, " WHERE run_id = ?1");
	if (n > 0) {
		src = sqlite3_prepare_v3(q->db, sql, -1, SQLITE_PREPARE_PERSISTENT, &q->metric_upd, NULL);
		if (src != SQLITE_OK)
			return sql_error(q->db, src, "result columns", err);
	}
	q->n_metric_cols = n;
	q->metric_cols_known = 1;
	return 0;
}

/* Store the result row of run id: the whole summary (text), its
 * model_version and the metrics that are columns.  >= 0, or Q_E*. */
static int insert_result(struct q_db *q, int64_t id, const char *text, const json_t *summary, char *err)
{
	const json_t *mv = json_object_get(summary, "model_version");
	int rc = run(q, ST_RESULT_INS, err, "iss", id, text, json_is_string(mv) ? json_string_value(mv) : NULL);
	if (rc >= 0 && !q->metric_cols_known)
		rc = prep_metric_cols(q, err);
	if (rc < 0 || q->metric_upd == NULL)
		return rc;
	sqlite3_stmt *s = q->metric_upd;
	int src = sqlite3_bind_int64(s, 1, id);
	for (int i = 0; i < q->n_metric_cols && src == SQLITE_OK; i++) {
		double v = summary_num(summary, sim_metric_at(q->metric_col[i])->name);
		src = isnan(v) ? sqlite3_bind_null(s, i + 2) : sqlite3_bind_double(s, i + 2, v);
	}
	if (src == SQLITE_OK)
		src = sqlite3_step(s);
	rc = src == SQLITE_DONE ? 0 : sql_error(q->db, src, "store result", err);
	finish(s);
	return rc;
}

/* A running run is done (q.h): state, summary and series in one
 * transaction.  0, Q_ESTATE when it is not running, Q_ENOTFOUND, Q_EINVAL
 * for a summary that is not an object or a malformed series, Q_E*. */
int q_finish_done(struct q_db *q, int64_t id, int64_t now_ms, json_t *summary, const struct q_series *series,
                  const struct q_file *files, int nfiles, char *err)
{
	if (!json_is_object(summary))
		return q__error(err, Q_EINVAL, "run %lld: the summary is not a JSON object", (long long)id);
	int rc = check_series(series, err);
	if (rc >= 0)
		rc = check_files(files, nfiles, err);
	if (rc < 0)
		return rc;
	char *text = dump_compact(summary);
	if (text == NULL)
		return q__error(err, Q_EINVAL, "run %lld: the summary cannot be encoded", (long long)id);
	int own;
	if ((rc = tx_open(q, &own, err)) < 0) {
		free(text);
		return rc;
	}
	rc = run(q, ST_FINISH, err, "isis", id, "done", now_ms, (const char *)NULL);
	if (rc == 0)
		rc = not_updated(q, id, "finish", err);
	if (rc >= 0)
		rc = run(q, ST_RESULT_DEL, err, "i", id);
	if (rc >= 0)
		rc = run(q, ST_SERIES_DEL, err, "i", id);
	if (rc >= 0)
		rc = run(q, ST_FILES_DEL, err, "i", id);
	if (rc >= 0)
		rc = insert_result(q, id, text, summary, err);
	for (int i = 0; i < nfiles && rc >= 0; i++)
		rc = run(q, ST_FILE_INS, err, "issib", id, files[i].name, files[i].encoding, (int64_t)files[i].size,
		         (const void *)files[i].body, (int)files[i].len);
	if (rc >= 0 && series != NULL && series->nchannels > 0) {
		int bytes = series->nrows * 8;
		unsigned char *buf = q__xmalloc((size_t)bytes);
		for (int i = 0; i < series->nchannels && rc >= 0; i++) {
			const struct q_channel *c = &series->ch[i];
			encode_le(c->values, series->nrows, buf);
			rc = run(q, ST_SERIES_INS, err, "idssb", id, i, c->name, c->unit ? c->unit : "",
			         (const void *)buf, bytes);
		}
		free(buf);
	}
	if (rc >= 0)
		rc = log_change(q, id, "state", now_ms, err);
	free(text);
	rc = tx_close(q, own, rc, err);
	return rc < 0 ? rc : 0;
}

/* Move a running run to failed or canceled with error (may be NULL). */
static int finish_other(struct q_db *q, int64_t id, int64_t now_ms, enum q_state st, const char *error, char *err)
{
	int own, rc = tx_open(q, &own, err);
	if (rc < 0)
		return rc;
	rc = run(q, ST_FINISH, err, "isis", id, q_state_name(st), now_ms, error);
	if (rc == 0)
		rc = not_updated(q, id, "finish", err);
	if (rc >= 0)
		rc = log_change(q, id, "state", now_ms, err);
	rc = tx_close(q, own, rc, err);
	return rc < 0 ? rc : 0;
}

/* A running run failed with error (an object, stored as it is) (q.h).  0,
 * Q_ESTATE when not running, Q_ENOTFOUND, Q_EINVAL, Q_E*. */
int q_finish_failed(struct q_db *q, int64_t id, int64_t now_ms, json_t *error, char *err)
{
	if (!json_is_object(error))
		return q__error(err, Q_EINVAL, "run %lld: the error is not a JSON object", (long long)id);
	char *text = dump_compact(error);
	if (text == NULL)
		return q__error(err, Q_EINVAL, "run %lld: the error cannot be encoded", (long long)id);
	int rc = finish_other(q, id, now_ms, Q_FAILED, text, err);
	free(text);
	return rc;
}

/* A running run was canceled (q.h).  0, Q_ESTATE when not running,
 * Q_ENOTFOUND, Q_E*. */
int q_finish_canceled(struct q_db *q, int64_t id, int64_t now_ms, char *err)
{
	return finish_other(q, id, now_ms, Q_CANCELED, NULL, err);
}

/* A running run back to queued (q.h), its cancel mark cleared: the caller
 * checks q_cancel_requested first.  0, Q_ESTATE, Q_ENOTFOUND, Q_E*. */
int q_requeue(struct q_db *q, int64_t id, int refund, char *err)
{
	int own, rc = tx_open(q, &own, err);
	if (rc < 0)
		return rc;
	rc = run(q, ST_REQUEUE, err, "id", id, refund ? 1 : 0);
	if (rc == 0)
		rc = not_updated(q, id, "requeue", err);
	if (rc >= 0)
		rc = log_change(q, id, "state", base_now_ms(), err);
	rc = tx_close(q, own, rc, err);
	return rc < 0 ? rc : 0;
}

struct left_running {
	int64_t id;
	int attempts, max_attempts, cancel;
};

/* At start-up (q.h): every run left running is queued again (its attempt
 * stays counted), failed with reason "daemon_restart" when its attempts
 * reached max_attempts, or canceled when a cancel had been asked for it
 * (counted in neither *requeued nor *failed).  One transaction. */
int q_recover(struct q_db *q, int64_t now_ms, int *requeued, int *failed, char *err)
{
	int nq = 0, nf = 0, n = 0, cap = 0;
	struct left_running *left = NULL;
	int own, rc = tx_open(q, &own, err);
	if (rc < 0)
		return rc;
	sqlite3_stmt *s = NULL;
	if ((rc = query(q, ST_RUNNING, &s, err, "")) >= 0) {
		int src;
		while ((src = sqlite3_step(s)) == SQLITE_ROW) {
			if (n == cap) {
				cap = cap ? 2 * cap : 16;
				struct left_running *nl = q__xmalloc((size_t)cap * sizeof *nl);
				if (n > 0)
					memcpy(nl, left, (size_t)n * sizeof *nl);
				free(left);
				left = nl;
			}
			left[n].id = sqlite3_column_int64(s, 0);
			left[n].attempts = sqlite3_column_int(s, 1);
			left[n].max_attempts = sqlite3_column_int(s, 2);
			left[n].cancel = sqlite3_column_int(s, 3);
			n++;
		}
		if (src != SQLITE_DONE)
			rc = step_error(q, ST_RUNNING, src, err);
		finish(s);
	}
	for (int i = 0; i < n && rc >= 0; i++) {
		const struct left_running *r = &left[i];
		if (r->cancel) {
			rc = run(q, ST_FINISH, err, "isis", r->id, "canceled", now_ms, (const char *)NULL);
		} else if (r->attempts >= r->max_attempts) {
			char msg[160];
			snprintf(msg, sizeof msg, "htatd restarted while the run was running (attempt %d of %d)",
			         r->attempts, r->max_attempts);
			json_t *e = json_pack("{s:s, s:s}", "reason", "daemon_restart", "message", msg);
			char *text = dump_compact(e);
			json_decref(e);
			rc = run(q, ST_FINISH, err, "isis", r->id, "failed", now_ms, text);
			free(text);
			nf++;
		} else {
			rc = run(q, ST_REQUEUE, err, "id", r->id, 0);
			nq++;
		}
		if (rc >= 0)
			rc = log_change(q, r->id, "state", now_ms, err);
	}
	free(left);
	rc = tx_close(q, own, rc, err);
	if (rc < 0)
		return rc;
	if (requeued != NULL)
		*requeued = nq;
	if (failed != NULL)
		*failed = nf;
	return 0;
}

/* ------------------------------------------------------------------------ */
/* the API's side                                                            */
/* ------------------------------------------------------------------------ */

/* Cancel (q.h): Q_QUEUED (now canceled), Q_RUNNING (marked: the caller
 * signals the worker), or the terminal state left as it is; Q_ENOTFOUND,
 * Q_E*. */
int q_cancel(struct q_db *q, int64_t id, int64_t now_ms, char *err)
{
	int own, rc = tx_open(q, &own, err);
	if (rc < 0)
		return rc;
	enum q_state st = Q_QUEUED;
	rc = run_state(q, id, &st, err);
	if (rc >= 0 && st == Q_QUEUED) {
		rc = run(q, ST_CANCEL_QUEUED, err, "ii", id, now_ms);
		if (rc >= 0)
			rc = log_change(q, id, "state", now_ms, err);
	} else if (rc >= 0 && st == Q_RUNNING) {
		rc = run(q, ST_CANCEL_MARK, err, "i", id);
	}
	rc = tx_close(q, own, rc, err);
	return rc < 0 ? rc : (int)st;
}

/* 1 when a cancel was asked for this running run; 0 otherwise (errors
 * included). */
int q_cancel_requested(struct q_db *q, int64_t id)
{
	sqlite3_stmt *s = NULL;
	if (query(q, ST_CANCEL_REQ, &s, NULL, "i", id) < 0)
		return 0;
	int yes = sqlite3_step(s) == SQLITE_ROW && sqlite3_column_int(s, 0) != 0;
	finish(s);
	return yes;
}

/* Retry a failed or canceled run (q.h): queued, attempts 0, error,
 * progress, times and results cleared.  0, Q_ESTATE, Q_ENOTFOUND, Q_E*. */
int q_retry(struct q_db *q, int64_t id, char *err)
{
	int own, rc = tx_open(q, &own, err);
	if (rc < 0)
		return rc;
	rc = run(q, ST_RETRY, err, "i", id);
	if (rc == 0)
		rc = not_updated(q, id, "retry", err);
	if (rc >= 0)
		rc = run(q, ST_RESULT_DEL, err, "i", id);
	if (rc >= 0)
		rc = run(q, ST_SERIES_DEL, err, "i", id);
	if (rc >= 0)
		rc = run(q, ST_FILES_DEL, err, "i", id);
	if (rc >= 0)
		rc = log_change(q, id, "state", base_now_ms(), err);
	rc = tx_close(q, own, rc, err);
	return rc < 0 ? rc : 0;
}

/* Delete a run with its result and series (q.h); the "deleted" event
 * carries the state it had.  0, Q_ESTATE while running, Q_ENOTFOUND. */
int q_delete(struct q_db *q, int64_t id, char *err)
{
	int own, rc = tx_open(q, &own, err);
	if (rc < 0)
		return rc;
	enum q_state st;
	rc = run_state(q, id, &st, err);
	if (rc >= 0 && st == Q_RUNNING)
		rc = q__error(err, Q_ESTATE, "run %lld: cannot delete a running run", (long long)id);
	if (rc >= 0)
		rc = log_change(q, id, "deleted", base_now_ms(), err);
	if (rc >= 0)
		rc = run(q, ST_DELETE, err, "i", id);
	rc = tx_close(q, own, rc, err);
	return rc < 0 ? rc : 0;
}

/* A row of RUN_COLS as JSON. */
static int row_json(sqlite3_stmt *s, json_t **out, char *err)
{
	struct q__run_row r;
	r.id = sqlite3_column_int64(s, 0);
	if (q_state_parse((const char *)sqlite3_column_text(s, 1), &r.state) != 0)
		return q__error(err, Q_ESQL, "run %lld: unknown state in the database", (long long)r.id);
	r.setup = (const char *)sqlite3_column_text(s, 2);
	r.label = (const char *)sqlite3_column_text(s, 3);
	r.batch = sqlite3_column_int64(s, 4);
	r.priority = sqlite3_column_int(s, 5);
	r.created_at = sqlite3_column_int64(s, 6);
	r.started_at = sqlite3_column_type(s, 7) == SQLITE_NULL ? Q__NO_TIME : sqlite3_column_int64(s, 7);
	r.finished_at = sqlite3_column_type(s, 8) == SQLITE_NULL ? Q__NO_TIME : sqlite3_column_int64(s, 8);
	r.attempts = sqlite3_column_int(s, 9);
	r.max_attempts = sqlite3_column_int(s, 10);
	r.progress = sqlite3_column_double(s, 11);
	r.version = sqlite3_column_int64(s, 12);
	r.summary = (const char *)sqlite3_column_text(s, 13);
	r.error = (const char *)sqlite3_column_text(s, 14);
	r.submitted_by = (const char *)sqlite3_column_text(s, 15);
	if (r.setup == NULL)
		return q__error(err, Q_ESQL, "run %lld: no setup in the database", (long long)r.id);
	if (r.label == NULL)
		r.label = "";
	return q__run_json(&r, out, err);
}

static int bind_list(sqlite3_stmt *s, const struct q_filter *f, const char *ids, int *k)
{
	int rc = SQLITE_OK;
	for (int i = 0; i < Q_NSTATES && rc == SQLITE_OK; i++) {
		if (f->states & (1u << i))
			rc = sqlite3_bind_text(s, ++*k, q_state_name((enum q_state)i), -1, SQLITE_STATIC);
	}
	if (rc == SQLITE_OK && f->batch != 0)
		rc = sqlite3_bind_int64(s, ++*k, f->batch);
	if (rc == SQLITE_OK && ids != NULL)
		rc = sqlite3_bind_text(s, ++*k, ids, -1, SQLITE_STATIC);
	if (rc == SQLITE_OK && f->before > 0)
		rc = sqlite3_bind_int64(s, ++*k, f->before);
	if (rc == SQLITE_OK)
		rc = sqlite3_bind_int(s, ++*k, f->limit + 1);
	return rc;
}

/* A filter q_list can serve: 0 or Q_EINVAL. */
static int check_filter(const struct q_filter *f, char *err)
{
	if (f->limit < 1 || f->limit > 1000)
		return q__error(err, Q_EINVAL, "limit %d is outside 1..1000", f->limit);
	if ((f->states >> Q_NSTATES) != 0)
		return q__error(err, Q_EINVAL, "unknown state in the filter");
	if (f->n_ids < 0 || (f->n_ids > 0 && f->ids == NULL) || f->before < 0)
		return q__error(err, Q_EINVAL, "malformed filter");
	return 0;
}

/* The ids of f as a JSON array text (free()), or NULL when it has none. */
static char *ids_json(const struct q_filter *f)
{
	if (f->n_ids <= 0)
		return NULL;
	size_t cap = (size_t)f->n_ids * 22 + 3, len = 0;
	char *ids = q__xmalloc(cap);
	ids[len++] = '[';
	for (int i = 0; i < f->n_ids; i++)
		len += (size_t)snprintf(ids + len, cap - len, "%s%lld", i ? "," : "", (long long)f->ids[i]);
	ids[len++] = ']';
	ids[len] = '\0';
	return ids;
}

/* The runs matching f (q.h): 0, *items (a new array of run objects) and
 * *next (the last id of this page when more follow, else 0); Q_EINVAL for
 * a bad filter, Q_E*.  With ids, the ids are returned in the list's order
 * (newest first unless ascending). */
int q_list(struct q_db *q, const struct q_filter *f, json_t **items, int64_t *next, char *err)
{
	*items = NULL;
	if (next != NULL)
		*next = 0;
	int rc = check_filter(f, err);
	if (rc < 0)
		return rc;
	char *ids = ids_json(f);
	/* the text comes from fixed pieces only; every value is bound */
	char sql[1024];
	size_t n = (size_t)snprintf(sql, sizeof sql, "SELECT %s%s WHERE 1", RUN_COLS, RUN_FROM);
	if (f->states != 0) {
		n += (size_t)snprintf(sql + n, sizeof sql - n, " AND r.state IN (");
		for (int i = 0, first = 1; i < Q_NSTATES; i++) {
			if (f->states & (1u << i)) {
				n += (size_t)snprintf(sql + n, sizeof sql - n, first ? "?" : ", ?");
				first = 0;
			}
		}
		n += (size_t)snprintf(sql + n, sizeof sql - n, ")");
	}
	if (f->batch != 0)
		n += (size_t)snprintf(sql + n, sizeof sql - n, " AND r.batch_id = ?");
	if (ids != NULL)
		n += (size_t)snprintf(sql + n, sizeof sql - n, " AND r.id IN (SELECT value FROM json_each(?))");
	if (f->before > 0)
		n += (size_t)snprintf(sql + n, sizeof sql - n, f->ascending ? " AND r.id > ?" : " AND r.id < ?");
	snprintf(sql + n, sizeof sql - n, " ORDER BY r.id %s LIMIT ?", f->ascending ? "ASC" : "DESC");

	sqlite3_stmt *s = NULL;
	rc = sqlite3_prepare_v2(q->db, sql, -1, &s, NULL);
	if (rc != SQLITE_OK) {
		free(ids);
		return sql_error(q->db, rc, "list", err);
	}
	int k = 0;
	rc = bind_list(s, f, ids, &k);
	if (rc != SQLITE_OK) {
		rc = sql_error(q->db, rc, "list", err);
		sqlite3_finalize(s);
		free(ids);
		return rc;
	}
	json_t *arr = json_array();
	int count = 0, src;
	int64_t last = 0;
	rc = 0;
	while ((src = sqlite3_step(s)) == SQLITE_ROW) {
		if (count == f->limit) {
			if (next != NULL)
				*next = last;
			break;
		}
		json_t *run_obj;
		if ((rc = row_json(s, &run_obj, err)) < 0)
			break;
		json_array_append_new(arr, run_obj);
		last = sqlite3_column_int64(s, 0);
		count++;
	}
	if (rc >= 0 && src != SQLITE_ROW && src != SQLITE_DONE)
		rc = sql_error(q->db, src, "list", err);
	sqlite3_finalize(s);
	free(ids);
	if (rc < 0) {
		json_decref(arr);
		if (next != NULL)
			*next = 0;
		return rc;
	}
	*items = arr;
	return 0;
}

/* One run as JSON (q.h): 0 and *run (new reference), Q_ENOTFOUND, Q_E*. */
int q_get(struct q_db *q, int64_t id, json_t **run_out, char *err)
{
	*run_out = NULL;
	sqlite3_stmt *s = NULL;
	int rc = query(q, ST_GET, &s, err, "i", id);
	if (rc < 0)
		return rc;
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW)
		rc = row_json(s, run_out, err);
	else if (src == SQLITE_DONE)
		rc = q__error(err, Q_ENOTFOUND, "run %lld: no such run", (long long)id);
	else
		rc = step_error(q, ST_GET, src, err);
	finish(s);
	return rc;
}

/* ------------------------------------------------------------------------ */
/* run documents (schema/004_run_docs.sql)                                   */
/* ------------------------------------------------------------------------ */

/* A growing text. */
struct textbuf {
	char *p;
	size_t n, cap;
};

static void tb_add(struct textbuf *b, const char *s, size_t n)
{
	if (b->n + n + 1 > b->cap) {
		size_t cap = b->cap ? b->cap : 4096;
		while (b->n + n + 1 > cap)
			cap *= 2;
		char *p = q__xmalloc(cap);
		if (b->n > 0)
			memcpy(p, b->p, b->n);
		free(b->p);
		b->p = p;
		b->cap = cap;
	}
	memcpy(b->p + b->n, s, n);
	b->n += n;
	b->p[b->n] = '\0';
}

/* Render run id afresh (ST_GET, q__run_json, Q__DOC_FLAGS): 0 and *doc
 * (free()), Q_ENOTFOUND, Q_E*. */
static int render_doc(struct q_db *q, int64_t id, char **doc, int64_t *version, char *err)
{
	*doc = NULL;
	sqlite3_stmt *s = NULL;
	int rc = query(q, ST_GET, &s, err, "i", id);
	if (rc < 0)
		return rc;
	json_t *j = NULL;
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW) {
		rc = row_json(s, &j, err);
		if (version != NULL)
			*version = sqlite3_column_int64(s, 12);
	} else if (src == SQLITE_DONE) {
		rc = q__error(err, Q_ENOTFOUND, "run %lld: no such run", (long long)id);
	} else {
		rc = step_error(q, ST_GET, src, err);
	}
	finish(s);
	if (rc < 0)
		return rc;
	*doc = json_dumps(j, Q__DOC_FLAGS);
	json_decref(j);
	return *doc ? 0 : q__error(err, Q_ESQL, "run %lld: cannot encode it as JSON", (long long)id);
}

/* Store the documents just rendered (n of them, run ids[i] with text
 * docs[i] of lens[i] bytes), outside a transaction only: a read never
 * joins a caller's transaction, and a refused write (a full or read-only
 * disk) costs nothing but the next render. */
static void store_docs(struct q_db *q, int n, const int64_t *ids, const char *const *docs, const size_t *lens)
{
	if (n == 0 || !sqlite3_get_autocommit(q->db))
		return;
	if (run(q, ST_BEGIN, NULL, "") < 0)
		return;
	int rc = 0;
	sqlite3_stmt *s = NULL;
	for (int i = 0; i < n && rc >= 0; i++) {
		if ((rc = prep(q, ST_DOC_PUT, &s, NULL)) < 0)
			break;
		if (sqlite3_bind_int64(s, 1, ids[i]) != SQLITE_OK || sqlite3_bind_int64(s, 2, q->doc_format) != SQLITE_OK ||
		    sqlite3_bind_text(s, 3, docs[i], (int)lens[i], SQLITE_STATIC) != SQLITE_OK ||
		    sqlite3_step(s) != SQLITE_DONE)
			rc = -1;
		finish(s);
	}
	if (rc < 0 || run(q, ST_COMMIT, NULL, "") < 0) {
		if (!sqlite3_get_autocommit(q->db))
			run(q, ST_ROLLBACK, NULL, "");
	}
}

/* One run as its document (q.h): 0, *doc, *len and *version; Q_ENOTFOUND,
 * Q_E*. */
int q_get_doc(struct q_db *q, int64_t id, char **doc, size_t *len, int64_t *version, char *err)
{
	*doc = NULL;
	*len = 0;
	sqlite3_stmt *s = NULL;
	int rc = query(q, ST_DOC_GET, &s, err, "ii", id, q->doc_format);
	if (rc < 0)
		return rc;
	int src = sqlite3_step(s), found = 0;
	if (src == SQLITE_ROW) {
		if (version != NULL)
			*version = sqlite3_column_int64(s, 0);
		const char *t = (const char *)sqlite3_column_text(s, 1);
		if (t != NULL) {
			size_t n = (size_t)sqlite3_column_bytes(s, 1);
			*doc = q__xmalloc(n + 1);
			memcpy(*doc, t, n + 1);
			*len = n;
			found = 1;
		}
	} else if (src == SQLITE_DONE) {
		rc = q__error(err, Q_ENOTFOUND, "run %lld: no such run", (long long)id);
	} else {
		rc = step_error(q, ST_DOC_GET, src, err);
	}
	finish(s);
	if (rc < 0 || found)
		return rc;
	if ((rc = render_doc(q, id, doc, version, err)) < 0)
		return rc;
	*len = strlen(*doc);
	const char *d = *doc;
	store_docs(q, 1, &id, &d, len);
	return 0;
}

/* The shape of filter f: which statement of list_st serves it. */
static unsigned list_shape(const struct q_filter *f)
{
	return f->states | (unsigned)(f->batch != 0) << Q_NSTATES | (unsigned)(f->n_ids > 0) << (Q_NSTATES + 1) |
	       (unsigned)(f->before > 0) << (Q_NSTATES + 2) | (unsigned)(f->ascending != 0) << (Q_NSTATES + 3);
}

/* The ids of one state (st >= 0) or of any (st < 0) matching f, in order,
 * at most ?9: a walk of runs_state, runs_batch, runs_batch_state or the
 * table itself, read off the index.  Parameters: ?1..?5 the names of the
 * states (Q_* + 1), ?6 the batch, ?7 the ids (JSON), ?8 the cursor, ?9 the
 * limit + 1. */
static size_t list_branch(char *sql, size_t cap, const struct q_filter *f, int st)
{
	size_t n = (size_t)snprintf(sql, cap, "SELECT r.id AS id FROM runs r WHERE 1");
	if (st >= 0)
		n += (size_t)snprintf(sql + n, cap - n, " AND r.state = ?%d", st + 1);
	if (f->batch != 0)
		n += (size_t)snprintf(sql + n, cap - n, " AND r.batch_id = ?6");
	if (f->n_ids > 0)
		n += (size_t)snprintf(sql + n, cap - n, " AND r.id IN (SELECT value FROM json_each(?7))");
	if (f->before > 0)
		n += (size_t)snprintf(sql + n, cap - n, f->ascending ? " AND r.id > ?8" : " AND r.id < ?8");
	n += (size_t)snprintf(sql + n, cap - n, " ORDER BY r.id %s LIMIT ?9", f->ascending ? "ASC" : "DESC");
	return n;
}

/* The statement of f's shape, prepared on first use: the ids of the page
 * (for several states one limited walk per state, merged: an IN over the
 * states would sort every matching run), each with its stored document
 * of the current format (?10) or NULL. */
static int list_stmt(struct q_db *q, const struct q_filter *f, sqlite3_stmt **out, char *err)
{
	unsigned shape = list_shape(f);
	if (q->list_st[shape] == NULL) {
		char sql[4096], branch[512];
		const char *dir = f->ascending ? "ASC" : "DESC";
		int nst = 0;
		for (int i = 0; i < Q_NSTATES; i++)
			nst += (f->states >> i) & 1;
		size_t n = (size_t)snprintf(sql, sizeof sql, "SELECT k.id, d.doc FROM (");
		if (nst <= 1) {
			int st = -1;
			for (int i = 0; i < Q_NSTATES; i++)
				if (f->states & (1u << i))
					st = i;
			list_branch(branch, sizeof branch, f, st);
			n += (size_t)snprintf(sql + n, sizeof sql - n, "%s", branch);
		} else {
			n += (size_t)snprintf(sql + n, sizeof sql - n, "SELECT id FROM (");
			for (int i = 0, first = 1; i < Q_NSTATES; i++) {
				if (!(f->states & (1u << i)))
					continue;
				list_branch(branch, sizeof branch, f, i);
				n += (size_t)snprintf(sql + n, sizeof sql - n, "%sSELECT id FROM (%s)", first ? "" : " UNION ALL ",
				                      branch);
				first = 0;
			}
			n += (size_t)snprintf(sql + n, sizeof sql - n, ") ORDER BY id %s LIMIT ?9", dir);
		}
		snprintf(sql + n, sizeof sql - n,
		         ") k LEFT JOIN run_docs d ON d.run_id = k.id AND d.format = ?10 ORDER BY k.id %s", dir);
		int rc = sqlite3_prepare_v3(q->db, sql, -1, SQLITE_PREPARE_PERSISTENT, &q->list_st[shape], NULL);
		if (rc != SQLITE_OK)
			return sql_error(q->db, rc, "list", err);
	}
	*out = q->list_st[shape];
	return 0;
}

/* The runs matching f as text (q.h): 0, *array, *len and *next; Q_EINVAL
 * for a bad filter, Q_E*. */
int q_list_docs(struct q_db *q, const struct q_filter *f, char **array, size_t *len, int64_t *next, char *err)
{
	*array = NULL;
	*len = 0;
	if (next != NULL)
		*next = 0;
	int rc = check_filter(f, err);
	if (rc < 0)
		return rc;
	sqlite3_stmt *s = NULL;
	if ((rc = list_stmt(q, f, &s, err)) < 0)
		return rc;
	char *ids = ids_json(f);
	int brc = SQLITE_OK;
	for (int i = 0; i < Q_NSTATES && brc == SQLITE_OK; i++)
		if (f->states & (1u << i))
			brc = sqlite3_bind_text(s, i + 1, q_state_name((enum q_state)i), -1, SQLITE_STATIC);
	if (brc == SQLITE_OK && f->batch != 0)
		brc = sqlite3_bind_int64(s, 6, f->batch);
	if (brc == SQLITE_OK && ids != NULL)
		brc = sqlite3_bind_text(s, 7, ids, -1, SQLITE_STATIC);
	if (brc == SQLITE_OK && f->before > 0)
		brc = sqlite3_bind_int64(s, 8, f->before);
	if (brc == SQLITE_OK)
		brc = sqlite3_bind_int(s, 9, f->limit + 1);
	if (brc == SQLITE_OK)
		brc = sqlite3_bind_int64(s, 10, q->doc_format);
	if (brc != SQLITE_OK) {
		rc = sql_error(q->db, brc, "list", err);
		finish(s);
		free(ids);
		return rc;
	}
	struct textbuf b = {0};
	tb_add(&b, "[", 1);
	/* the runs rendered here, stored once the list's statement is done */
	int64_t *miss_id = NULL;
	size_t *miss_at = NULL, *miss_len = NULL;
	int nmiss = 0, count = 0, src;
	int64_t last = 0;
	while ((src = sqlite3_step(s)) == SQLITE_ROW) {
		int64_t id = sqlite3_column_int64(s, 0);
		if (count == f->limit) {
			if (next != NULL)
				*next = last;
			break;
		}
		if (count > 0)
			tb_add(&b, ",", 1);
		const char *doc = (const char *)sqlite3_column_text(s, 1);
		if (doc != NULL) {
			tb_add(&b, doc, (size_t)sqlite3_column_bytes(s, 1));
		} else {
			char *fresh;
			if ((rc = render_doc(q, id, &fresh, NULL, err)) < 0)
				break;
			if (nmiss % 64 == 0) {
				size_t cap = (size_t)nmiss + 64;
				miss_id = realloc(miss_id, cap * sizeof *miss_id);
				miss_at = realloc(miss_at, cap * sizeof *miss_at);
				miss_len = realloc(miss_len, cap * sizeof *miss_len);
				if (!miss_id || !miss_at || !miss_len)
					abort();
			}
			miss_id[nmiss] = id;
			miss_at[nmiss] = b.n;
			miss_len[nmiss] = strlen(fresh);
			tb_add(&b, fresh, miss_len[nmiss]);
			nmiss++;
			free(fresh);
		}
		last = id;
		count++;
	}
	if (rc >= 0 && src != SQLITE_ROW && src != SQLITE_DONE)
		rc = sql_error(q->db, src, "list", err);
	finish(s);
	free(ids);
	if (rc >= 0) {
		tb_add(&b, "]", 1);
		const char **docs = q__xcalloc((size_t)nmiss + 1, sizeof *docs);
		for (int i = 0; i < nmiss; i++)
			docs[i] = b.p + miss_at[i];
		store_docs(q, nmiss, miss_id, docs, miss_len);
		free(docs);
	}
	free(miss_id);
	free(miss_at);
	free(miss_len);
	if (rc < 0) {
		free(b.p);
		if (next != NULL)
			*next = 0;
		return rc;
	}
	*array = b.p;
	*len = b.n;
	return 0;
}

/* The whole summary.json of a done run: 0 and *summary (new reference),
 * Q_ENOTFOUND (no such run or not done), Q_ESQL. */
int q_summary(struct q_db *q, int64_t id, json_t **summary, char *err)
{
	*summary = NULL;
	sqlite3_stmt *s = NULL;
	int rc = query(q, ST_SUMMARY, &s, err, "i", id);
	if (rc < 0)
		return rc;
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW) {
		json_error_t je;
		json_t *j = json_loads((const char *)sqlite3_column_text(s, 0), 0, &je);
		if (!json_is_object(j)) {
			json_decref(j);
			rc = q__error(err, Q_ESQL, "run %lld: stored summary is not a JSON object", (long long)id);
		} else {
			*summary = j;
		}
	} else if (src == SQLITE_DONE) {
		rc = q__error(err, Q_ENOTFOUND, "run %lld: no such done run", (long long)id);
	} else {
		rc = step_error(q, ST_SUMMARY, src, err);
	}
	finish(s);
	return rc;
}

/* The time series of a done run: 0 and *out (q_series_free), Q_ENOTFOUND
 * (no such run or not done), Q_ESQL for stored data of the wrong shape. */
int q_series_get(struct q_db *q, int64_t id, struct q_series **out, char *err)
{
	*out = NULL;
	enum q_state st;
	int rc = run_state(q, id, &st, err);
	if (rc < 0)
		return rc;
	if (st != Q_DONE)
		return q__error(err, Q_ENOTFOUND, "run %lld is %s: no series", (long long)id, q_state_name(st));
	sqlite3_stmt *s = NULL;
	if ((rc = query(q, ST_SERIES_SEL, &s, err, "i", id)) < 0)
		return rc;
	struct q_series *ser = q__xcalloc(1, sizeof *ser);
	int cap = 0, src;
	while ((src = sqlite3_step(s)) == SQLITE_ROW) {
		const char *name = (const char *)sqlite3_column_text(s, 0);
		const char *unit = (const char *)sqlite3_column_text(s, 1);
		const unsigned char *data = sqlite3_column_blob(s, 2);
		int bytes = sqlite3_column_bytes(s, 2);
		int rows = bytes / 8;
		if (bytes % 8 != 0 || (ser->nchannels > 0 && rows != ser->nrows)) {
			rc = q__error(err, Q_ESQL, "run %lld: stored series channel %d has %d bytes, not %d rows",
			              (long long)id, ser->nchannels, bytes, ser->nrows);
			break;
		}
		if (ser->nchannels == cap) {
			cap = cap ? 2 * cap : 32;
			struct q_channel *nc = q__xcalloc((size_t)cap, sizeof *nc);
			if (ser->nchannels > 0)
				memcpy(nc, ser->ch, (size_t)ser->nchannels * sizeof *nc);
			free(ser->ch);
			ser->ch = nc;
		}
		struct q_channel *c = &ser->ch[ser->nchannels++];
		ser->nrows = rows;
		c->name = q__xstrdup(name ? name : "");
		c->unit = q__xstrdup(unit ? unit : "");
		c->values = rows > 0 ? q__xmalloc((size_t)rows * sizeof *c->values) : NULL;
		if (rows > 0)
			decode_le(data, rows, c->values);
	}
	if (rc >= 0 && src != SQLITE_DONE)
		rc = step_error(q, ST_SERIES_SEL, src, err);
	finish(s);
	if (rc < 0) {
		q_series_free(ser);
		return rc;
	}
	*out = ser;
	return 0;
}

/* A stored file of a done run (q.h): 0 and *out, 1 when the done run has
 * none of that name, Q_ENOTFOUND, Q_ESTATE, Q_ESQL. */
int q_file_get(struct q_db *q, int64_t id, const char *name, struct q_file *out, char *err)
{
	memset(out, 0, sizeof *out);
	if (name == NULL || strlen(name) >= sizeof out->name)
		return q__error(err, Q_EINVAL, "run %lld: no such file name", (long long)id);
	enum q_state st;
	int rc = run_state(q, id, &st, err);
	if (rc < 0)
		return rc;
	if (st != Q_DONE)
		return q__error(err, Q_ESTATE, "run %lld is %s: files exist for done runs only", (long long)id,
		                q_state_name(st));
	sqlite3_stmt *s = NULL;
	if ((rc = query(q, ST_FILE_SEL, &s, err, "is", id, name)) < 0)
		return rc;
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW) {
		const char *enc = (const char *)sqlite3_column_text(s, 0);
		int64_t size = sqlite3_column_int64(s, 1);
		const void *body = sqlite3_column_blob(s, 2);
		int bytes = sqlite3_column_bytes(s, 2);
		if (enc == NULL || strlen(enc) >= sizeof out->encoding || size < 0 || bytes < 0) {
			rc = q__error(err, Q_ESQL, "run %lld: stored file %s is malformed", (long long)id, name);
		} else {
			snprintf(out->name, sizeof out->name, "%s", name);
			snprintf(out->encoding, sizeof out->encoding, "%s", enc);
			out->len = (size_t)bytes;
			out->size = (size_t)size;
			out->body = q__xmalloc(out->len + 1);
			if (bytes > 0)
				memcpy(out->body, body, out->len);
			out->body[out->len] = '\0';
		}
	} else if (src == SQLITE_DONE) {
		rc = 1;
	} else {
		rc = step_error(q, ST_FILE_SEL, src, err);
	}
	finish(s);
	return rc;
}

/* Runs per state over all runs (batch 0) or one batch: 0 and counts[Q_*],
 * Q_E* (an unknown batch simply counts zero). */
int q_counts(struct q_db *q, int64_t batch, int64_t counts[Q_NSTATES], char *err)
{
	for (int i = 0; i < Q_NSTATES; i++)
		counts[i] = 0;
	sqlite3_stmt *s = NULL;
	enum stmt_id id = batch ? ST_COUNTS_BATCH : ST_COUNTS_ALL;
	int rc = batch ? query(q, id, &s, err, "i", batch) : query(q, id, &s, err, "");
	if (rc < 0)
		return rc;
	int src;
	while ((src = sqlite3_step(s)) == SQLITE_ROW) {
		enum q_state st;
		if (q_state_parse((const char *)sqlite3_column_text(s, 0), &st) != 0) {
			rc = q__error(err, Q_ESQL, "unknown state in the database");
			break;
		}
		counts[st] = sqlite3_column_int64(s, 1);
	}
	if (rc >= 0 && src != SQLITE_DONE)
		rc = step_error(q, id, src, err);
	finish(s);
	return rc;
}

/* One batch as JSON with its counts (q.h): 0 and *batch, Q_ENOTFOUND,
 * Q_E*. */
int q_batch_get(struct q_db *q, int64_t id, json_t **batch, char *err)
{
	*batch = NULL;
	int64_t counts[Q_NSTATES];
	int rc = q_counts(q, id ? id : -1, counts, err);
	if (rc < 0)
		return rc;
	sqlite3_stmt *s = NULL;
	if ((rc = query(q, ST_BATCH_GET, &s, err, "i", id)) < 0)
		return rc;
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW) {
		const char *kind = (const char *)sqlite3_column_text(s, 0);
		const char *spec = (const char *)sqlite3_column_text(s, 1);
		rc = q__batch_json(id, kind ? kind : "batch", spec, sqlite3_column_int64(s, 2), counts, batch, err);
	} else if (src == SQLITE_DONE) {
		rc = q__error(err, Q_ENOTFOUND, "no such batch %lld", (long long)id);
	} else {
		rc = step_error(q, ST_BATCH_GET, src, err);
	}
	finish(s);
	return rc;
}

/* The newest change sequence number (0 before any change), or -1 when the
 * database cannot be read. */
int64_t q_change_seq(struct q_db *q)
{
	sqlite3_stmt *s = NULL;
	if (query(q, ST_SEQ, &s, NULL, "") < 0)
		return -1;
	int64_t seq = sqlite3_step(s) == SQLITE_ROW ? sqlite3_column_int64(s, 0) : -1;
	finish(s);
	return seq;
}

/* Changes after seq, oldest first, at most limit (q.h): 0, *events (a new
 * array) and *oldest (may be NULL); Q_EINVAL for limit < 1, Q_E*.  A
 * "deleted" event carries the state and progress the run had. */
int q_events_since(struct q_db *q, int64_t seq, int limit, json_t **events, int64_t *oldest, char *err)
{
	*events = NULL;
	if (limit < 1)
		return q__error(err, Q_EINVAL, "limit %d is below 1", limit);
	sqlite3_stmt *s = NULL;
	int rc = query(q, ST_EVENTS, &s, err, "id", seq, limit);
	if (rc < 0)
		return rc;
	json_t *arr = json_array();
	int src;
	while ((src = sqlite3_step(s)) == SQLITE_ROW) {
		const char *state = (const char *)sqlite3_column_text(s, 2);
		const char *kind = (const char *)sqlite3_column_text(s, 4);
		json_array_append_new(arr,
		                      q__event_json(sqlite3_column_int64(s, 0), sqlite3_column_int64(s, 1),
		                                    state ? state : "", sqlite3_column_double(s, 3), kind ? kind : ""));
	}
	if (src != SQLITE_DONE)
		rc = step_error(q, ST_EVENTS, src, err);
	finish(s);
	if (rc >= 0 && oldest != NULL) {
		if ((rc = query(q, ST_OLDEST, &s, err, "")) >= 0) {
			src = sqlite3_step(s);
			if (src == SQLITE_ROW)
				*oldest = sqlite3_column_int64(s, 0);
			else
				rc = step_error(q, ST_OLDEST, src, err);
			finish(s);
		}
	}
	if (rc < 0) {
		json_decref(arr);
		return rc;
	}
	*events = arr;
	return 0;
}
