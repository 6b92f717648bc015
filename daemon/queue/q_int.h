/*
 * q_int.h -- what the files of the queue module (daemon/q_*.c) share and
 * nobody else may include: the embedded migrations, the error and
 * allocation helpers, and the JSON shapes of rows (q_json.c), which know
 * nothing of SQLite.
 */
#ifndef HTAT_Q_INT_H
#define HTAT_Q_INT_H

#include <stddef.h>
#include <stdint.h>
#include <jansson.h>

#include "q.h"

/* build/gen/schema.c (scripts/embed-schema.sh from schema/NNN_*.sql):
 * migration i + 1 at index i, NULL-terminated. */
extern const char *const q__migrations[];
extern const int q__n_migrations;

/* A time column that is NULL. */
#define Q__NO_TIME INT64_MIN

/* q_sql.c: the connection of q, for q_backup.c's online backup. */
struct sqlite3;
struct sqlite3 *q__handle(struct q_db *q);

/* A database file kept from other users: path created 0600 when missing
 * (SQLite would make it 0644, and its -wal and -shm follow the file), an
 * existing one's mode cut to at most 0640.  0, or -errno. */
int q__private_file(const char *path);

/* ------------------------------------------------------------------------ */
/* q_state.c -- codes, names, errors, memory                                 */
/* ------------------------------------------------------------------------ */

/* Format a message into err (BASE_ERR_LEN bytes, may be NULL); returns code. */
int q__error(char *err, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* malloc/calloc/strdup that abort on exhaustion (the daemon's OOM policy);
 * sizes of 0 are allowed and give a unique pointer. */
void *q__xmalloc(size_t n);
void *q__xcalloc(size_t n, size_t size);
char *q__xstrdup(const char *s);

/* ------------------------------------------------------------------------ */
/* q_json.c -- the JSON shapes of runs, batches and events                   */
/* ------------------------------------------------------------------------ */

/* One row of runs (with its result), as q_sql.c read it; the strings
 * belong to the caller and are only read. */
struct q__run_row {
	int64_t id;
	enum q_state state;
	const char *setup; /* canonical JSON */
	const char *label;
	int64_t batch; /* 0 = none */
	int priority;
	int64_t created_at;  /* ms */
	int64_t started_at;  /* ms or Q__NO_TIME */
	int64_t finished_at; /* ms or Q__NO_TIME */
	int attempts, max_attempts;
	double progress;
	int64_t version;
	const char *summary; /* summary.json text of a done run, or NULL */
	const char *error;   /* error JSON text, or NULL */
	const char *submitted_by; /* token name, "" or NULL = none */
};

/* RFC 3339 UTC with milliseconds, "2026-12-13T12:00:00.123Z", into buf
 * (at least 32 bytes); returns buf. */
char *q__rfc3339(int64_t ms, char *buf, size_t len);
/* The run object of the API (q.h, q_get).  0 and *out (new reference), or
 * Q_ESQL when stored JSON does not parse. */
int q__run_json(const struct q__run_row *r, json_t **out, char *err);
/* The metrics of a summary.json: every top-level number, plus
 * "model_version" and "warnings" when present.  New reference. */
json_t *q__summary_metrics(const json_t *summary);
/* How a run document (run_docs, q_get_doc, q_list_docs) is written: as
 * api_reply_json writes a JSON body. */
#define Q__DOC_FLAGS (JSON_COMPACT | JSON_REAL_PRECISION(12))
/* The format of the run documents this build writes: a hash of what
 * q__run_json renders (with Q__DOC_FLAGS) for fixed probe rows, so that a
 * change of the run object (a field added, renamed, formatted otherwise)
 * retires every stored document without anyone bumping a number. */
int64_t q__doc_format(void);
/* The batch object (q_batch_get) from its row and counts.  0 and *out, or
 * Q_ESQL when spec does not parse. */
int q__batch_json(int64_t id, const char *kind, const char *spec, int64_t created_at, const int64_t counts[Q_NSTATES],
                  json_t **out, char *err);
/* {"seq", "id", "state", "progress", "kind"}: one change (new reference). */
json_t *q__event_json(int64_t seq, int64_t id, const char *state, double progress, const char *kind);

#endif
