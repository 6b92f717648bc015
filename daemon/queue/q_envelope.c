/*
 * q_envelope.c -- HBE guidance envelopes in the database (schema/
 * 007_envelopes.sql): the envelope (its request, its batch, whether runs
 * of it are still under way) and which (person, CoM, mass) each of its
 * runs probes.  What a run found is read from its result when asked
 * (q_envelope_probes), never copied, so a retried or deleted run is seen
 * as it is.
 *
 * Plain statements on htatd's one connection (q__handle), prepared per
 * call: an envelope's traffic is one lookup per ended run and one cell's
 * rows per step (htatd's scheduler, daemon/htatd/htd_envelope.c).  The
 * search itself is core's (core/envelope.c); nothing here decides.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <sqlite3.h>

#include "q_int.h"

static int sql_error(sqlite3 *db, int src, const char *what, char *err)
{
	int code = src == SQLITE_FULL ? Q_EFULL : src == SQLITE_READONLY ? Q_EREADONLY : Q_ESQL;
	return q__error(err, code, "%s: %s", what, sqlite3_errmsg(db));
}

static int prepare(sqlite3 *db, const char *sql, sqlite3_stmt **s, char *err)
{
	int src = sqlite3_prepare_v2(db, sql, -1, s, NULL);
	return src == SQLITE_OK ? 0 : sql_error(db, src, "prepare", err);
}

/* Step a statement that returns no rows, then finalize it. */
static int exec_done(sqlite3 *db, sqlite3_stmt *s, const char *what, char *err)
{
	int src = sqlite3_step(s), rc = src == SQLITE_DONE ? 0 : sql_error(db, src, what, err);
	sqlite3_finalize(s);
	return rc;
}

int q_envelope_new(struct q_db *q, json_t *spec, int64_t now_ms, int64_t *id, int64_t *batch, char *err)
{
	sqlite3 *db = q__handle(q);
	sqlite3_stmt *s = NULL;
	char *text = json_dumps(spec, JSON_COMPACT | JSON_REAL_PRECISION(17));
	if (text == NULL)
		return q__error(err, Q_EINVAL, "envelope spec cannot be encoded as JSON");
	int rc = prepare(db, "INSERT INTO envelopes (spec, state, created_at) VALUES (?1, 'running', ?2)", &s, err);
	if (rc == 0) {
		sqlite3_bind_text(s, 1, text, -1, SQLITE_TRANSIENT);
		sqlite3_bind_int64(s, 2, now_ms);
		rc = exec_done(db, s, "envelope insert", err);
	}
	free(text);
	if (rc < 0)
		return rc;
	*id = sqlite3_last_insert_rowid(db);
	json_t *bspec = json_pack("{s:I}", "envelope", (json_int_t)*id);
	rc = q_batch_new(q, "batch", bspec, batch, err);
	json_decref(bspec);
	if (rc < 0)
		return rc;
	if ((rc = prepare(db, "UPDATE envelopes SET batch_id = ?2 WHERE id = ?1", &s, err)) < 0)
		return rc;
	sqlite3_bind_int64(s, 1, *id);
	sqlite3_bind_int64(s, 2, *batch);
	return exec_done(db, s, "envelope batch", err);
}

int q_envelope_runs_add(struct q_db *q, int64_t envelope, const struct q_env_run *rows, int n, char *err)
{
	sqlite3 *db = q__handle(q);
	sqlite3_stmt *s = NULL;
	int rc = prepare(db, "INSERT INTO envelope_runs (run_id, envelope_id, person, com, mass_kg) VALUES (?1, ?2, ?3, ?4, ?5)",
			 &s, err);
	for (int i = 0; rc == 0 && i < n; i++) {
		sqlite3_reset(s);
		sqlite3_bind_int64(s, 1, rows[i].run_id);
		sqlite3_bind_int64(s, 2, envelope);
		sqlite3_bind_int(s, 3, rows[i].person);
		sqlite3_bind_int(s, 4, rows[i].com);
		sqlite3_bind_double(s, 5, rows[i].mass_kg);
		int src = sqlite3_step(s);
		if (src != SQLITE_DONE)
			rc = sql_error(db, src, "envelope run insert", err);
	}
	sqlite3_finalize(s);
	return rc;
}

int q_envelope_get(struct q_db *q, int64_t id, json_t **env, char *err)
{
	sqlite3 *db = q__handle(q);
	sqlite3_stmt *s = NULL;
	*env = NULL;
	int rc = prepare(db, "SELECT batch_id, spec, state, created_at, finished_at FROM envelopes WHERE id = ?1", &s, err);
	if (rc < 0)
		return rc;
	sqlite3_bind_int64(s, 1, id);
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW) {
		json_error_t je;
		json_t *spec = json_loads((const char *)sqlite3_column_text(s, 1), 0, &je);
		char t1[32], t2[32];
		if (spec == NULL)
			rc = q__error(err, Q_ESQL, "envelope %lld: stored spec does not parse", (long long)id);
		else
			*env = json_pack("{s:I, s:o, s:s, s:s, s:o, s:o}", "id", (json_int_t)id, "batch_id",
					 sqlite3_column_type(s, 0) == SQLITE_NULL ? json_null()
										  : json_integer(sqlite3_column_int64(s, 0)),
					 "state", (const char *)sqlite3_column_text(s, 2), "created_at",
					 q__rfc3339(sqlite3_column_int64(s, 3), t1, sizeof t1), "finished_at",
					 sqlite3_column_type(s, 4) == SQLITE_NULL
						 ? json_null()
						 : json_string(q__rfc3339(sqlite3_column_int64(s, 4), t2, sizeof t2)),
					 "spec", spec);
	} else if (src == SQLITE_DONE) {
		rc = q__error(err, Q_ENOTFOUND, "no such envelope %lld", (long long)id);
	} else {
		rc = sql_error(db, src, "envelope", err);
	}
	sqlite3_finalize(s);
	return rc;
}

int q_envelope_of_run(struct q_db *q, int64_t run_id, int64_t *envelope, int *person, int *com, char *err)
{
	sqlite3 *db = q__handle(q);
	sqlite3_stmt *s = NULL;
	int rc = prepare(db, "SELECT envelope_id, person, com FROM envelope_runs WHERE run_id = ?1", &s, err);
	if (rc < 0)
		return rc;
	sqlite3_bind_int64(s, 1, run_id);
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW) {
		*envelope = sqlite3_column_int64(s, 0);
		*person = sqlite3_column_int(s, 1);
		*com = sqlite3_column_int(s, 2);
		rc = 1;
	} else if (src != SQLITE_DONE) {
		rc = sql_error(db, src, "envelope of run", err);
	}
	sqlite3_finalize(s);
	return rc;
}

int q_envelope_probes(struct q_db *q, int64_t envelope, int person, int com, const char *metric,
		      struct q_env_probe **out, int *n, char *err)
{
	sqlite3 *db = q__handle(q);
	sqlite3_stmt *s = NULL;
	*out = NULL;
	*n = 0;
	char path[96];
	snprintf(path, sizeof path, "$.\"%s\"", metric);
	int rc = prepare(db,
			 "SELECT er.run_id, er.person, er.com, er.mass_kg, r.state, "
			 "CASE WHEN r.state = 'done' THEN json_extract(res.summary, ?2) END, "
			 "CASE WHEN r.state = 'done' THEN json_extract(res.summary, '$.hbe_weight_moment_Ncm') END "
			 "FROM envelope_runs er JOIN runs r ON r.id = er.run_id "
			 "LEFT JOIN results res ON res.run_id = er.run_id "
			 "WHERE er.envelope_id = ?1 AND (?3 < 0 OR (er.person = ?3 AND er.com = ?4)) "
			 "ORDER BY er.person, er.com, er.run_id",
			 &s, err);
	if (rc < 0)
		return rc;
	sqlite3_bind_int64(s, 1, envelope);
	sqlite3_bind_text(s, 2, path, -1, SQLITE_TRANSIENT);
	sqlite3_bind_int(s, 3, person);
	sqlite3_bind_int(s, 4, com);
	int cap = 16, k = 0, src;
	struct q_env_probe *p = q__xmalloc((size_t)cap * sizeof *p);
	while ((src = sqlite3_step(s)) == SQLITE_ROW) {
		if (k == cap) {
			cap *= 2;
			struct q_env_probe *np = realloc(p, (size_t)cap * sizeof *p);
			if (np == NULL)
				abort();
			p = np;
		}
		p[k].run_id = sqlite3_column_int64(s, 0);
		p[k].person = sqlite3_column_int(s, 1);
		p[k].com = sqlite3_column_int(s, 2);
		p[k].mass_kg = sqlite3_column_double(s, 3);
		if (q_state_parse((const char *)sqlite3_column_text(s, 4), &p[k].state) != 0)
			p[k].state = Q_FAILED;
		int t = sqlite3_column_type(s, 5);
		p[k].value = t == SQLITE_INTEGER || t == SQLITE_FLOAT ? sqlite3_column_double(s, 5) : NAN;
		t = sqlite3_column_type(s, 6);
		p[k].moment_Ncm = t == SQLITE_INTEGER || t == SQLITE_FLOAT ? sqlite3_column_double(s, 6) : NAN;
		k++;
	}
	if (src != SQLITE_DONE) {
		rc = sql_error(db, src, "envelope probes", err);
		free(p);
		p = NULL;
		k = 0;
	}
	sqlite3_finalize(s);
	*out = p;
	*n = k;
	return rc;
}

int q_envelope_pending(struct q_db *q, int64_t envelope, int64_t *n, char *err)
{
	sqlite3 *db = q__handle(q);
	sqlite3_stmt *s = NULL;
	int rc = prepare(db,
			 "SELECT count(*) FROM envelope_runs er JOIN runs r ON r.id = er.run_id "
			 "WHERE er.envelope_id = ?1 AND r.state IN ('queued', 'running')",
			 &s, err);
	if (rc < 0)
		return rc;
	sqlite3_bind_int64(s, 1, envelope);
	int src = sqlite3_step(s);
	if (src == SQLITE_ROW)
		*n = sqlite3_column_int64(s, 0);
	else
		rc = sql_error(db, src, "envelope pending", err);
	sqlite3_finalize(s);
	return rc;
}

int q_envelope_set_state(struct q_db *q, int64_t id, int done, int64_t now_ms, char *err)
{
	sqlite3 *db = q__handle(q);
	sqlite3_stmt *s = NULL;
	int rc = prepare(db,
			 done ? "UPDATE envelopes SET state = 'done', finished_at = ?2 WHERE id = ?1 AND state <> 'done'"
			      : "UPDATE envelopes SET state = 'running', finished_at = NULL WHERE id = ?1 AND ?2 = ?2 "
				"AND state <> 'running'",
			 &s, err);
	if (rc < 0)
		return rc;
	sqlite3_bind_int64(s, 1, id);
	sqlite3_bind_int64(s, 2, now_ms);
	return exec_done(db, s, "envelope state", err);
}

int q_envelope_running(struct q_db *q, int64_t **ids, int *n, char *err)
{
	sqlite3 *db = q__handle(q);
	sqlite3_stmt *s = NULL;
	*ids = NULL;
	*n = 0;
	int rc = prepare(db, "SELECT id FROM envelopes WHERE state = 'running' ORDER BY id", &s, err);
	if (rc < 0)
		return rc;
	int cap = 8, k = 0, src;
	int64_t *a = q__xmalloc((size_t)cap * sizeof *a);
	while ((src = sqlite3_step(s)) == SQLITE_ROW) {
		if (k == cap) {
			cap *= 2;
			int64_t *na = realloc(a, (size_t)cap * sizeof *a);
			if (na == NULL)
				abort();
			a = na;
		}
		a[k++] = sqlite3_column_int64(s, 0);
	}
	if (src != SQLITE_DONE)
		rc = sql_error(db, src, "envelopes running", err);
	sqlite3_finalize(s);
	*ids = a;
	*n = k;
	return rc;
}
