/*
 * test_q.c -- unit tests of the queue (daemon/q_sql.c, q_json.c,
 * q_state.c) on a real SQLite file in a fresh mkdtemp directory under /tmp.
 *
 * Covers the migrations and user_version, the refusal of a newer database
 * (file left byte-identical), the claim order (priority DESC, id ASC), the
 * whole life of a run and the JSON shapes of runs and batches, the state
 * rules of cancel / retry / delete / requeue / finish, the recovery after
 * a restart with attempts and max_attempts, a bit-exact round trip of the
 * series (stored as little-endian doubles) and of the summary, list
 * filters and cursor pagination, idempotency keys, the change sequence
 * and its pruning to 10,000 events, labels with SQL metacharacters,
 * PRAGMA integrity_check and foreign-key cascades, the files a done run
 * keeps (run_files, gzip), and a read-only
 * directory.  That last one needs a user that chmod can stop: as root it
 * is reported as a TAP skip ("ok N - name # SKIP reason", tests/skip.h),
 * because cmocka 1.1's skip() prints "not ok".
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <jansson.h>
#include <sqlite3.h>

#include "q.h"
#include "q_int.h" /* q__rfc3339 */
#include "skip.h"

#define SETUP "{\"activity\":\"walk\",\"hbe\":{\"mass_kg\":2.0},\"sex\":\"female\"}"
#define HASH "0123456789abcdef"
/* 2026-12-13T12:00:00.123Z */
#define T0 1797163200123LL

struct fx {
	char dir[64];
	char path[128];
	struct q_db *q;
};

static int fx_setup(void **state)
{
	struct fx *x = calloc(1, sizeof *x);
	assert_non_null(x);
	strcpy(x->dir, "/tmp/test_q.XXXXXX");
	assert_non_null(mkdtemp(x->dir));
	snprintf(x->path, sizeof x->path, "%s/htatd.db", x->dir);
	char err[BASE_ERR_LEN] = "";
	int code = 1;
	x->q = q_open(x->path, &code, err);
	if (x->q == NULL)
		fail_msg("q_open: %s (%s)", err, q_errname(code));
	assert_int_equal(code, 0);
	*state = x;
	return 0;
}

static int fx_teardown(void **state)
{
	struct fx *x = *state;
	q_close(x->q);
	chmod(x->dir, 0700);
	base_remove_dir(x->dir);
	free(x);
	return 0;
}

/* Submit one run; returns its id. */
static int64_t submit(struct q_db *q, const char *label, int priority, int max_attempts, int64_t batch)
{
	struct q_new n = {SETUP, HASH, label, priority, max_attempts, NULL};
	int64_t id = 0;
	char err[BASE_ERR_LEN] = "";
	int rc = q_submit(q, &n, 1, batch, &id, err);
	if (rc != 0)
		fail_msg("q_submit: %s (%s)", err, q_errname(rc));
	assert_true(id > 0);
	return id;
}

static json_t *get(struct q_db *q, int64_t id)
{
	json_t *j = NULL;
	char err[BASE_ERR_LEN] = "";
	int rc = q_get(q, id, &j, err);
	if (rc != 0)
		fail_msg("q_get %lld: %s (%s)", (long long)id, err, q_errname(rc));
	return j;
}

static const char *str(json_t *run, const char *key)
{
	json_t *v = json_object_get(run, key);
	assert_true(json_is_string(v));
	return json_string_value(v);
}

static long long num(json_t *run, const char *key)
{
	json_t *v = json_object_get(run, key);
	assert_true(json_is_integer(v));
	return json_integer_value(v);
}

static int64_t claim(struct q_db *q, int64_t now, int *attempt)
{
	struct q_claimed c = {0};
	char err[BASE_ERR_LEN] = "";
	int rc = q_claim(q, now, &c, err);
	if (rc < 0)
		fail_msg("q_claim: %s", err);
	if (rc == 0)
		return 0;
	assert_string_equal(c.setup, SETUP);
	if (attempt != NULL)
		*attempt = c.attempt;
	free(c.setup);
	return c.id;
}

/* A second connection to the same file, for looking behind q_*. */
static sqlite3 *peek(const char *path)
{
	sqlite3 *db;
	assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READWRITE, NULL), SQLITE_OK);
	sqlite3_busy_timeout(db, 5000);
	return db;
}

static long long peek_int(sqlite3 *db, const char *sql)
{
	sqlite3_stmt *s;
	if (sqlite3_prepare_v2(db, sql, -1, &s, NULL) != SQLITE_OK)
		fail_msg("%s: %s", sql, sqlite3_errmsg(db));
	assert_int_equal(sqlite3_step(s), SQLITE_ROW);
	long long v = sqlite3_column_int64(s, 0);
	sqlite3_finalize(s);
	return v;
}

static char *peek_text(sqlite3 *db, const char *sql)
{
	sqlite3_stmt *s;
	if (sqlite3_prepare_v2(db, sql, -1, &s, NULL) != SQLITE_OK)
		fail_msg("%s: %s", sql, sqlite3_errmsg(db));
	assert_int_equal(sqlite3_step(s), SQLITE_ROW);
	char *v = strdup((const char *)sqlite3_column_text(s, 0));
	sqlite3_finalize(s);
	return v;
}

/* The details of EXPLAIN QUERY PLAN sql, joined. */
static char *plan_of(sqlite3 *db, const char *sql)
{
	char q[512], *out = calloc(1, 1024);
	snprintf(q, sizeof q, "EXPLAIN QUERY PLAN %s", sql);
	sqlite3_stmt *s;
	if (sqlite3_prepare_v2(db, q, -1, &s, NULL) != SQLITE_OK)
		fail_msg("%s: %s", q, sqlite3_errmsg(db));
	while (sqlite3_step(s) == SQLITE_ROW) {
		strncat(out, (const char *)sqlite3_column_text(s, 3), 1000 - strlen(out));
		strncat(out, "; ", 1000 - strlen(out));
	}
	sqlite3_finalize(s);
	return out;
}

static unsigned char *slurp(const char *path, size_t *len)
{
	FILE *f = fopen(path, "rb");
	assert_non_null(f);
	fseek(f, 0, SEEK_END);
	long n = ftell(f);
	fseek(f, 0, SEEK_SET);
	unsigned char *b = malloc((size_t)n + 1);
	assert_non_null(b);
	assert_int_equal(fread(b, 1, (size_t)n, f), (size_t)n);
	fclose(f);
	*len = (size_t)n;
	return b;
}

/* "YYYY-MM-DDTHH:MM:SS.mmmZ" */
static void assert_rfc3339(const char *s)
{
	assert_int_equal(strlen(s), 24);
	const char *shape = "dddd-dd-ddTdd:dd:dd.dddZ";
	for (int i = 0; i < 24; i++) {
		if (shape[i] == 'd')
			assert_true(s[i] >= '0' && s[i] <= '9');
		else
			assert_int_equal(s[i], shape[i]);
	}
}

/* ------------------------------------------------------------------------ */

static void test_codes_and_names(void **state)
{
	(void)state;
	assert_string_equal(q_errname(Q_ENOTFOUND), "Q_ENOTFOUND");
	assert_string_equal(q_errname(Q_ECONFLICT), "Q_ECONFLICT");
	assert_string_equal(q_strerror(Q_ENEWER), "database is newer than this htatd");
	assert_string_equal(q_strerror(0), "success");
	assert_string_equal(q_errname(-5555), "Q_EUNKNOWN");
	assert_string_equal(q_strerror(-ENOENT), strerror(ENOENT));
	for (int i = 0; i < Q_NSTATES; i++) {
		enum q_state s;
		assert_int_equal(q_state_parse(q_state_name((enum q_state)i), &s), 0);
		assert_int_equal(s, i);
	}
	enum q_state s;
	assert_int_equal(q_state_parse("paused", &s), -1);
	assert_int_equal(q_state_parse(NULL, &s), -1);
	assert_string_equal(q_state_name(Q_CANCELED), "canceled");

	char buf[32];
	assert_string_equal(q__rfc3339(T0, buf, sizeof buf), "2026-12-13T12:00:00.123Z");
	assert_string_equal(q__rfc3339(0, buf, sizeof buf), "1970-01-01T00:00:00.000Z");
	assert_string_equal(q__rfc3339(-1, buf, sizeof buf), "1969-12-31T23:59:59.999Z");
	assert_string_equal(q__rfc3339(951868799999LL, buf, sizeof buf), "2000-02-29T23:59:59.999Z");
	assert_string_equal(q__rfc3339(4107542400000LL, buf, sizeof buf), "2100-03-01T00:00:00.000Z");
}

static void test_open_errors(void **state)
{
	(void)state;
	char dir[] = "/tmp/test_q.XXXXXX", path[64], err[BASE_ERR_LEN] = "";
	assert_non_null(mkdtemp(dir));
	int code = 0;
	snprintf(path, sizeof path, "%s/missing/htatd.db", dir);
	assert_null(q_open(path, &code, err));
	assert_int_equal(code, Q_ESQL);
	assert_non_null(strstr(err, path));

	/* not a database: refused and left as it was */
	snprintf(path, sizeof path, "%s/junk.db", dir);
	FILE *f = fopen(path, "wb");
	assert_non_null(f);
	for (int i = 0; i < 4096; i++)
		fputc("not a database "[i % 15], f);
	fclose(f);
	code = 0;
	assert_null(q_open(path, &code, err));
	assert_int_equal(code, Q_ESQL);
	size_t n;
	unsigned char *b = slurp(path, &n);
	assert_int_equal(n, 4096);
	assert_memory_equal(b, "not a database ", 15);
	free(b);
	assert_null(q_open(path, NULL, NULL)); /* code and err may be NULL */
	unlink(path);
	rmdir(dir);
}

/* A failing call inside the caller's transaction undoes only itself. */
static void test_transactions(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	struct q_new n = {SETUP, HASH, "t", 5, 1, NULL};
	int64_t a = 0, b = 0;
	assert_int_equal(q_begin(x->q, err), 0);
	assert_int_equal(q_submit(x->q, &n, 1, 0, &a, err), 0);
	assert_int_equal(q_submit(x->q, &n, 1, 999, NULL, err), Q_EINVAL);
	assert_int_equal(q_retry(x->q, a, err), Q_ESTATE);
	assert_int_equal(q_submit(x->q, &n, 1, 0, &b, err), 0);
	assert_int_equal(q_commit(x->q, err), 0);
	int64_t c[Q_NSTATES];
	assert_int_equal(q_counts(x->q, 0, c, err), 0);
	assert_int_equal(c[Q_QUEUED], 2);
	assert_int_equal(q_change_seq(x->q), 2);

	/* a rollback takes the runs and their events */
	assert_int_equal(q_begin(x->q, err), 0);
	assert_int_equal(q_submit(x->q, &n, 1, 0, NULL, err), 0);
	assert_int_equal(claim(x->q, T0, NULL), a);
	q_rollback(x->q);
	assert_int_equal(q_counts(x->q, 0, c, err), 0);
	assert_int_equal(c[Q_QUEUED], 2);
	assert_int_equal(q_change_seq(x->q), 2);
	json_t *r = get(x->q, a);
	assert_string_equal(str(r, "state"), "queued");
	json_decref(r);
}

static void test_migrations(void **state)
{
	struct fx *x = *state;
	assert_true(q_schema_version() >= 1);
	sqlite3 *db = peek(x->path);
	assert_int_equal(peek_int(db, "PRAGMA user_version"), q_schema_version());
	char *mode = peek_text(db, "PRAGMA journal_mode");
	assert_string_equal(mode, "wal");
	free(mode);
	const char *tables[] = {"batches", "runs", "results", "series", "idempotency", "changes"};
	for (size_t i = 0; i < sizeof tables / sizeof *tables; i++) {
		char sql[160];
		snprintf(sql, sizeof sql, "SELECT strict FROM pragma_table_list WHERE name = '%s'", tables[i]);
		assert_int_equal(peek_int(db, sql), 1);
	}
	const char *indexes[] = {"runs_claim", "runs_state", "runs_batch"};
	for (size_t i = 0; i < sizeof indexes / sizeof *indexes; i++) {
		char sql[160];
		snprintf(sql, sizeof sql, "SELECT count(*) FROM sqlite_schema WHERE type = 'index' AND name = '%s'",
		         indexes[i]);
		assert_int_equal(peek_int(db, sql), 1);
	}
	/* the claim and the listings use their indexes */
	const char *plans[][2] = {
	    {"SELECT id FROM runs WHERE state = 'queued' ORDER BY priority DESC, id LIMIT 1", "runs_claim"},
	    {"SELECT * FROM runs WHERE batch_id = 3 AND id < 9 ORDER BY id DESC LIMIT 11", "runs_batch"},
	    {"SELECT * FROM runs WHERE state IN ('failed') AND id < 9 ORDER BY id DESC LIMIT 11", "runs_state"},
	    {"SELECT state, count(*) FROM runs GROUP BY state", "runs_state"},
	};
	for (size_t i = 0; i < sizeof plans / sizeof *plans; i++) {
		char *plan = plan_of(db, plans[i][0]);
		if (strstr(plan, plans[i][1]) == NULL)
			fail_msg("%s: plan \"%s\" does not use %s", plans[i][0], plan, plans[i][1]);
		free(plan);
	}
	sqlite3_close(db);

	/* a reopen applies nothing and keeps the data */
	int64_t id = submit(x->q, "kept", 5, 1, 0);
	q_close(x->q);
	int code = 1;
	char err[BASE_ERR_LEN];
	x->q = q_open(x->path, &code, err);
	assert_non_null(x->q);
	assert_int_equal(code, 0);
	json_t *r = get(x->q, id);
	assert_string_equal(str(r, "label"), "kept");
	json_decref(r);
}

static void test_newer_refused(void **state)
{
	struct fx *x = *state;
	submit(x->q, "old", 5, 1, 0);
	q_close(x->q);
	x->q = NULL;
	sqlite3 *db = peek(x->path);
	assert_int_equal(sqlite3_exec(db, "PRAGMA user_version = 99", NULL, NULL, NULL), SQLITE_OK);
	sqlite3_close(db);
	size_t n0, n1;
	unsigned char *before = slurp(x->path, &n0);

	char err[BASE_ERR_LEN] = "";
	int code = 0;
	struct q_db *q = q_open(x->path, &code, err);
	assert_null(q);
	assert_int_equal(code, Q_ENEWER);
	assert_non_null(strstr(err, "99"));

	unsigned char *after = slurp(x->path, &n1);
	assert_int_equal(n0, n1);
	assert_memory_equal(before, after, n0);
	free(before);
	free(after);
	db = peek(x->path);
	assert_int_equal(peek_int(db, "PRAGMA user_version"), 99);
	sqlite3_close(db);
	q_close(NULL);
}

static void test_claim_order(void **state)
{
	struct fx *x = *state;
	int prio[] = {5, 9, 5, 0, 9, 7};
	int64_t id[6];
	for (int i = 0; i < 6; i++)
		id[i] = submit(x->q, "", prio[i], 1, 0);
	int64_t want[] = {id[1], id[4], id[5], id[0], id[2], id[3]};
	for (int i = 0; i < 6; i++) {
		int attempt = 0;
		assert_int_equal(claim(x->q, T0 + i, &attempt), want[i]);
		assert_int_equal(attempt, 1);
	}
	assert_int_equal(claim(x->q, T0, NULL), 0);
	int64_t c[Q_NSTATES];
	assert_int_equal(q_counts(x->q, 0, c, NULL), 0);
	assert_int_equal(c[Q_RUNNING], 6);
	assert_int_equal(c[Q_QUEUED], 0);
}

static const char *const run_keys[] = {"id",           "state",      "setup",      "label",       "batch",
                                       "priority",     "created_at", "started_at", "finished_at", "attempts",
                                       "max_attempts", "progress",   "version",    "submitted_by"};

static void assert_run_keys(json_t *r, const char *extra)
{
	size_t n = sizeof run_keys / sizeof *run_keys;
	for (size_t i = 0; i < n; i++)
		assert_non_null(json_object_get(r, run_keys[i]));
	if (extra != NULL)
		assert_non_null(json_object_get(r, extra));
	assert_int_equal(json_object_size(r), n + (extra != NULL));
}

static struct q_series *make_series(int nrows)
{
	struct q_series *s = calloc(1, sizeof *s);
	s->nchannels = 3;
	s->nrows = nrows;
	s->ch = calloc(3, sizeof *s->ch);
	const char *names[] = {"time_s", "t1c7_F_N", "flex_rad"};
	const char *units[] = {"s", "N", "rad"};
	for (int c = 0; c < 3; c++) {
		s->ch[c].name = strdup(names[c]);
		s->ch[c].unit = strdup(units[c]);
		s->ch[c].values = calloc((size_t)nrows + 1, sizeof(double));
		for (int i = 0; i < nrows; i++)
			s->ch[c].values[i] = c == 0 ? i * 0.01 : sin(i * 0.1 + c) * 1e3 / 3.0;
	}
	return s;
}

static void test_lifecycle_json(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	json_t *spec = json_pack("{s:{s:[f,f]}}", "vary", "hbe.mass_kg", 1.0, 2.5);
	int64_t b = 0;
	assert_int_equal(q_batch_new(x->q, "sweep", spec, &b, err), 0);
	assert_true(b > 0);
	assert_int_equal(q_batch_new(x->q, "other", NULL, NULL, err), Q_EINVAL);
	int64_t id = submit(x->q, "ACH + PVS-14", 7, 2, b);
	int64_t id2 = submit(x->q, "second", 3, 1, b);

	/* queued */
	json_t *r = get(x->q, id);
	assert_run_keys(r, NULL);
	assert_int_equal(num(r, "id"), id);
	assert_string_equal(str(r, "state"), "queued");
	json_t *want_setup = json_loads(SETUP, 0, NULL);
	assert_true(json_equal(json_object_get(r, "setup"), want_setup));
	json_decref(want_setup);
	assert_string_equal(str(r, "label"), "ACH + PVS-14");
	assert_int_equal(num(r, "batch"), b);
	assert_int_equal(num(r, "priority"), 7);
	assert_rfc3339(str(r, "created_at"));
	assert_true(json_is_null(json_object_get(r, "started_at")));
	assert_true(json_is_null(json_object_get(r, "finished_at")));
	assert_int_equal(num(r, "attempts"), 0);
	assert_int_equal(num(r, "max_attempts"), 2);
	assert_true(json_is_real(json_object_get(r, "progress")));
	assert_true(json_real_value(json_object_get(r, "progress")) == 0.0);
	assert_int_equal(num(r, "version"), 1);
	json_decref(r);

	/* running */
	int attempt = 0;
	assert_int_equal(claim(x->q, T0, &attempt), id);
	assert_int_equal(attempt, 1);
	assert_int_equal(q_set_pid(x->q, id, 4242, err), 0);
	assert_int_equal(q_set_pid(x->q, 9999, 1, err), Q_ENOTFOUND);
	r = get(x->q, id);
	assert_run_keys(r, NULL);
	assert_string_equal(str(r, "state"), "running");
	assert_string_equal(str(r, "started_at"), "2026-12-13T12:00:00.123Z");
	assert_int_equal(num(r, "attempts"), 1);
	assert_int_equal(num(r, "version"), 2);
	json_decref(r);
	assert_int_equal(q_progress(x->q, id, 0.5, err), 0);
	assert_int_equal(q_progress(x->q, id, 0.5, err), 0); /* unchanged: no new version */
	assert_int_equal(q_progress(x->q, id, NAN, err), Q_EINVAL);
	assert_int_equal(q_progress(x->q, 9999, 0.5, err), Q_ENOTFOUND);
	r = get(x->q, id);
	assert_true(json_real_value(json_object_get(r, "progress")) == 0.5);
	assert_int_equal(num(r, "version"), 3);
	json_decref(r);

	/* done */
	json_t *summary =
	    json_pack("{s:f, s:f, s:i, s:s, s:[s], s:{s:s}, s:s, s:{s:f}}", "t1c7_impulse_Ns", 123.456789012345678,
	              "t1c7_peak_N", 0.1, "frames", 101, "model_version", "00000000deadbeef", "warnings",
	              "tracking was poor", "setup", "sex", "female", "activity", "walk", "subject", "stature_m", 1.6);
	struct q_series *ser = make_series(4);
	assert_int_equal(q_finish_done(x->q, id2, T0, summary, ser, NULL, 0, err), Q_ESTATE); /* still queued */
	assert_int_equal(q_finish_done(x->q, 9999, T0, summary, ser, NULL, 0, err), Q_ENOTFOUND);
	json_t *three = json_integer(3);
	assert_int_equal(q_finish_done(x->q, id, T0, three, ser, NULL, 0, err), Q_EINVAL);
	json_decref(three);
	assert_int_equal(q_finish_done(x->q, id, T0 + 61000, summary, ser, NULL, 0, err), 0);
	assert_int_equal(q_finish_done(x->q, id, T0 + 61000, summary, ser, NULL, 0, err), Q_ESTATE);
	assert_int_equal(q_progress(x->q, id, 0.2, err), 0); /* a no-op now */
	r = get(x->q, id);
	assert_run_keys(r, "summary");
	assert_string_equal(str(r, "state"), "done");
	assert_string_equal(str(r, "finished_at"), "2026-12-13T12:01:01.123Z");
	assert_true(json_real_value(json_object_get(r, "progress")) == 1.0);
	assert_int_equal(num(r, "version"), 4);
	json_t *m = json_object_get(r, "summary");
	assert_int_equal(json_object_size(m), 5);
	assert_true(json_real_value(json_object_get(m, "t1c7_impulse_Ns")) == 123.456789012345678);
	assert_int_equal(json_integer_value(json_object_get(m, "frames")), 101);
	assert_string_equal(json_string_value(json_object_get(m, "model_version")), "00000000deadbeef");
	assert_int_equal(json_array_size(json_object_get(m, "warnings")), 1);
	assert_null(json_object_get(m, "setup"));
	assert_null(json_object_get(m, "activity"));
	json_decref(r);
	json_t *whole = NULL;
	assert_int_equal(q_summary(x->q, id, &whole, err), 0);
	assert_true(json_equal(whole, summary));
	json_decref(whole);
	assert_int_equal(q_summary(x->q, id2, &whole, err), Q_ENOTFOUND);
	assert_null(whole);

	/* failed */
	assert_int_equal(claim(x->q, T0 + 100, NULL), id2);
	json_t *e = json_pack("{s:s, s:s, s:i, s:s}", "reason", "nonzero_exit", "message", "htat-sim exited with 3",
	                      "exit_code", 3, "stderr_tail", "bad\n\"quoted\"");
	json_t *notobj = json_string("x");
	assert_int_equal(q_finish_failed(x->q, id2, T0 + 200, notobj, err), Q_EINVAL);
	json_decref(notobj);
	assert_int_equal(q_finish_failed(x->q, id2, T0 + 200, e, err), 0);
	assert_int_equal(q_finish_failed(x->q, id2, T0 + 200, e, err), Q_ESTATE);
	r = get(x->q, id2);
	assert_run_keys(r, "error");
	assert_string_equal(str(r, "state"), "failed");
	assert_true(json_equal(json_object_get(r, "error"), e));
	assert_int_equal(num(r, "batch"), b);
	json_decref(r);

	/* the batch */
	json_t *bj = NULL;
	assert_int_equal(q_batch_get(x->q, b, &bj, err), 0);
	assert_int_equal(json_object_size(bj), 5);
	assert_int_equal(num(bj, "id"), b);
	assert_string_equal(str(bj, "kind"), "sweep");
	assert_rfc3339(str(bj, "created_at"));
	assert_true(json_equal(json_object_get(bj, "spec"), spec));
	json_t *c = json_object_get(bj, "counts");
	assert_int_equal(json_object_size(c), 5);
	assert_int_equal(json_integer_value(json_object_get(c, "done")), 1);
	assert_int_equal(json_integer_value(json_object_get(c, "failed")), 1);
	assert_int_equal(json_integer_value(json_object_get(c, "queued")), 0);
	json_decref(bj);
	int64_t b2 = 0;
	assert_int_equal(q_batch_new(x->q, "batch", NULL, &b2, err), 0);
	assert_int_equal(q_batch_get(x->q, b2, &bj, err), 0);
	assert_true(json_is_null(json_object_get(bj, "spec")));
	assert_string_equal(str(bj, "kind"), "batch");
	json_decref(bj);
	assert_int_equal(q_batch_get(x->q, 12345, &bj, err), Q_ENOTFOUND);
	assert_int_equal(q_get(x->q, 12345, &r, err), Q_ENOTFOUND);
	assert_null(r);

	json_decref(e);
	json_decref(summary);
	json_decref(spec);
	q_series_free(ser);
}

static void test_cancel_retry_delete(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	int64_t a = submit(x->q, "a", 5, 1, 0);
	int64_t b = submit(x->q, "b", 5, 1, 0);

	/* queued: canceled at once */
	assert_int_equal(q_cancel(x->q, a, T0, err), Q_QUEUED);
	json_t *r = get(x->q, a);
	assert_string_equal(str(r, "state"), "canceled");
	assert_string_equal(str(r, "finished_at"), "2026-12-13T12:00:00.123Z");
	assert_true(json_is_null(json_object_get(r, "started_at")));
	json_decref(r);
	assert_int_equal(q_cancel(x->q, a, T0, err), Q_CANCELED);
	assert_int_equal(q_cancel(x->q, 777, T0, err), Q_ENOTFOUND);

	/* running: marked, then canceled by the supervisor */
	assert_int_equal(claim(x->q, T0, NULL), b);
	assert_int_equal(q_cancel_requested(x->q, b), 0);
	assert_int_equal(q_cancel(x->q, b, T0, err), Q_RUNNING);
	assert_int_equal(q_cancel_requested(x->q, b), 1);
	assert_int_equal(q_cancel_requested(x->q, 777), 0);
	r = get(x->q, b);
	assert_string_equal(str(r, "state"), "running");
	json_decref(r);
	assert_int_equal(q_delete(x->q, b, err), Q_ESTATE);
	assert_int_equal(q_retry(x->q, b, err), Q_ESTATE);
	assert_int_equal(q_finish_canceled(x->q, b, T0 + 5, err), 0);
	assert_int_equal(q_finish_canceled(x->q, b, T0 + 5, err), Q_ESTATE);
	assert_int_equal(q_cancel_requested(x->q, b), 0);

	/* retry: from canceled and failed only */
	assert_int_equal(q_retry(x->q, b, err), 0);
	r = get(x->q, b);
	assert_string_equal(str(r, "state"), "queued");
	assert_int_equal(num(r, "attempts"), 0);
	assert_true(json_is_null(json_object_get(r, "started_at")));
	assert_true(json_is_null(json_object_get(r, "finished_at")));
	json_decref(r);
	assert_int_equal(q_retry(x->q, b, err), Q_ESTATE); /* queued */
	assert_int_equal(claim(x->q, T0, NULL), b);
	assert_int_equal(q_progress(x->q, b, 0.7, err), 0);
	json_t *e = json_pack("{s:s, s:s}", "reason", "timeout", "message", "wall time limit");
	assert_int_equal(q_finish_failed(x->q, b, T0 + 9, e, err), 0);
	json_decref(e);
	assert_int_equal(q_retry(x->q, b, err), 0);
	r = get(x->q, b);
	assert_run_keys(r, NULL); /* no "error" any more */
	assert_int_equal(num(r, "attempts"), 0);
	assert_true(json_real_value(json_object_get(r, "progress")) == 0.0);
	json_decref(r);
	assert_int_equal(claim(x->q, T0, NULL), b);
	json_t *sum = json_pack("{s:f}", "t1c7_impulse_Ns", 5.0);
	assert_int_equal(q_finish_done(x->q, b, T0, sum, NULL, NULL, 0, err), 0);
	json_decref(sum);
	assert_int_equal(q_retry(x->q, b, err), Q_ESTATE); /* done */
	assert_int_equal(q_retry(x->q, 777, err), Q_ENOTFOUND);
	assert_int_equal(q_cancel(x->q, b, T0, err), Q_DONE);
	r = get(x->q, b);
	assert_string_equal(str(r, "state"), "done");
	json_decref(r);

	/* delete */
	assert_int_equal(q_delete(x->q, a, err), 0);
	assert_int_equal(q_get(x->q, a, &r, err), Q_ENOTFOUND);
	assert_int_equal(q_delete(x->q, a, err), Q_ENOTFOUND);
	assert_int_equal(q_delete(x->q, b, err), 0);
	int64_t c = submit(x->q, "c", 5, 1, 0);
	assert_true(c > b); /* ids are never reused */
	assert_int_equal(q_delete(x->q, c, err), 0);
}

static void test_recover_and_requeue(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	int64_t one = submit(x->q, "", 5, 1, 0);
	int64_t two = submit(x->q, "", 5, 2, 0);
	int64_t cx = submit(x->q, "", 5, 3, 0);
	int64_t idle = submit(x->q, "", 0, 1, 0);
	assert_int_equal(claim(x->q, T0, NULL), one);
	assert_int_equal(claim(x->q, T0, NULL), two);
	assert_int_equal(claim(x->q, T0, NULL), cx);
	assert_int_equal(q_cancel(x->q, cx, T0, err), Q_RUNNING);

	int rq = -1, fl = -1;
	assert_int_equal(q_recover(x->q, T0 + 1000, &rq, &fl, err), 0);
	assert_int_equal(rq, 1);
	assert_int_equal(fl, 1);
	json_t *r = get(x->q, one);
	assert_string_equal(str(r, "state"), "failed");
	json_t *e = json_object_get(r, "error");
	assert_string_equal(json_string_value(json_object_get(e, "reason")), "daemon_restart");
	assert_true(json_is_string(json_object_get(e, "message")));
	assert_string_equal(str(r, "finished_at"), "2026-12-13T12:00:01.123Z");
	json_decref(r);
	r = get(x->q, two);
	assert_string_equal(str(r, "state"), "queued");
	assert_int_equal(num(r, "attempts"), 1);
	assert_true(json_is_null(json_object_get(r, "started_at")));
	json_decref(r);
	r = get(x->q, cx);
	assert_string_equal(str(r, "state"), "canceled");
	json_decref(r);
	r = get(x->q, idle);
	assert_string_equal(str(r, "state"), "queued");
	assert_int_equal(num(r, "attempts"), 0);
	json_decref(r);

	/* the second attempt of two is its last */
	int attempt = 0;
	assert_int_equal(claim(x->q, T0, &attempt), two);
	assert_int_equal(attempt, 2);
	assert_int_equal(q_recover(x->q, T0, NULL, NULL, err), 0);
	r = get(x->q, two);
	assert_string_equal(str(r, "state"), "failed");
	json_decref(r);
	assert_int_equal(q_recover(x->q, T0, &rq, &fl, err), 0);
	assert_int_equal(rq, 0);
	assert_int_equal(fl, 0);

	/* requeue: refund gives the attempt back */
	assert_int_equal(claim(x->q, T0, &attempt), idle);
	assert_int_equal(attempt, 1);
	assert_int_equal(q_requeue(x->q, idle, 1, err), 0);
	r = get(x->q, idle);
	assert_string_equal(str(r, "state"), "queued");
	assert_int_equal(num(r, "attempts"), 0);
	json_decref(r);
	assert_int_equal(claim(x->q, T0, &attempt), idle);
	assert_int_equal(attempt, 1);
	assert_int_equal(q_requeue(x->q, idle, 0, err), 0);
	assert_int_equal(claim(x->q, T0, &attempt), idle);
	assert_int_equal(attempt, 2);
	assert_int_equal(q_requeue(x->q, one, 0, err), Q_ESTATE);
	assert_int_equal(q_requeue(x->q, 777, 0, err), Q_ENOTFOUND);
}

/* Slurm jobs: a running run with a job id survives q_recover (the slurm
 * executor re-attaches to it) and is listed by q_running_jobs; a requeue
 * or a retry forgets the job. */
static void test_slurm_jobs(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	int64_t a = submit(x->q, "", 5, 3, 0), b = submit(x->q, "", 5, 3, 0);
	assert_int_equal(claim(x->q, T0, NULL), a);
	assert_int_equal(claim(x->q, T0, NULL), b);
	assert_int_equal(q_set_job(x->q, a, "4711", err), 0);
	assert_int_equal(q_set_job(x->q, 999, "1", err), Q_ENOTFOUND);
	int rq = -1, fl = -1;
	assert_int_equal(q_recover(x->q, T0, &rq, &fl, err), 0);
	assert_int_equal(rq, 1); /* b, which had no job */
	json_t *r = get(x->q, a);
	assert_string_equal(str(r, "state"), "running");
	json_decref(r);
	struct q_job *jobs;
	int n;
	assert_int_equal(q_running_jobs(x->q, &jobs, &n, err), 0);
	assert_int_equal(n, 1);
	assert_int_equal(jobs[0].id, a);
	assert_string_equal(jobs[0].job_id, "4711");
	assert_int_equal(jobs[0].attempts, 1);
	free(jobs);
	assert_int_equal(q_requeue(x->q, a, 0, err), 0);
	assert_int_equal(q_running_jobs(x->q, &jobs, &n, err), 0);
	assert_int_equal(n, 0);
	free(jobs);
}

static void test_series_roundtrip(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	int64_t id = submit(x->q, "", 5, 1, 0);
	int64_t other = submit(x->q, "", 5, 1, 0);
	struct q_series *s = make_series(1000);
	/* values whose bits a text format would lose */
	double *v = s->ch[2].values;
	v[0] = 0.1;
	v[1] = -0.0;
	v[2] = 4.9406564584124654e-324;
	v[3] = DBL_MAX;
	v[4] = DBL_MIN;
	v[5] = INFINITY;
	v[6] = -INFINITY;
	v[7] = 1.0 / 3.0;
	v[8] = 1.0;
	assert_int_equal(claim(x->q, T0, NULL), id);
	json_t *sum = json_pack("{s:f, s:f}", "t1c7_impulse_Ns", 1.0 / 3.0, "t1c7_mean_N", 1e-300);
	assert_int_equal(q_series_get(x->q, id, &(struct q_series *){NULL}, err), Q_ENOTFOUND); /* running */
	assert_int_equal(q_finish_done(x->q, id, T0, sum, s, NULL, 0, err), 0);

	struct q_series *g = NULL;
	assert_int_equal(q_series_get(x->q, id, &g, err), 0);
	assert_non_null(g);
	assert_int_equal(g->nchannels, 3);
	assert_int_equal(g->nrows, 1000);
	for (int c = 0; c < 3; c++) {
		assert_string_equal(g->ch[c].name, s->ch[c].name);
		assert_string_equal(g->ch[c].unit, s->ch[c].unit);
		assert_memory_equal(g->ch[c].values, s->ch[c].values, 1000 * sizeof(double));
	}
	q_series_free(g);

	json_t *whole = NULL;
	assert_int_equal(q_summary(x->q, id, &whole, err), 0);
	assert_true(json_real_value(json_object_get(whole, "t1c7_impulse_Ns")) == 1.0 / 3.0);
	assert_true(json_real_value(json_object_get(whole, "t1c7_mean_N")) == 1e-300);
	json_decref(whole);

	/* on disk: little-endian doubles, real columns of the summary */
	sqlite3 *db = peek(x->path);
	char sql[200];
	snprintf(sql, sizeof sql, "SELECT hex(substr(data, 65, 8)) FROM series WHERE run_id = %lld AND ord = 2",
	         (long long)id);
	char *hex = peek_text(db, sql);
	assert_string_equal(hex, "000000000000F03F"); /* v[8] = 1.0 */
	free(hex);
	snprintf(sql, sizeof sql, "SELECT t1c7_impulse_Ns = 1.0 / 3.0 FROM results WHERE run_id = %lld", (long long)id);
	assert_int_equal(peek_int(db, sql), 1);
	sqlite3_close(db);

	/* an empty series and none at all */
	assert_int_equal(claim(x->q, T0, NULL), other);
	struct q_series empty = {0, 0, NULL};
	assert_int_equal(q_finish_done(x->q, other, T0, sum, &empty, NULL, 0, err), 0);
	assert_int_equal(q_series_get(x->q, other, &g, err), 0);
	assert_int_equal(g->nchannels, 0);
	q_series_free(g);
	struct q_series bad = {1, 3, NULL};
	assert_int_equal(q_finish_done(x->q, other, T0, sum, &bad, NULL, 0, err), Q_EINVAL);
	assert_int_equal(q_series_get(x->q, 777, &g, err), Q_ENOTFOUND);

	json_decref(sum);
	q_series_free(s);
}

/* One file for q_finish_done: name, encoding, the bytes as stored. */
static struct q_file file_of(const char *name, const char *enc, const void *body, size_t len, size_t size)
{
	struct q_file f;
	memset(&f, 0, sizeof f);
	snprintf(f.name, sizeof f.name, "%s", name);
	snprintf(f.encoding, sizeof f.encoding, "%s", enc);
	f.body = malloc(len + 1);
	memcpy(f.body, body, len);
	f.len = len;
	f.size = size;
	return f;
}

static long long files_of(const char *path, int64_t id)
{
	sqlite3 *db = peek(path);
	char sql[128];
	snprintf(sql, sizeof sql, "SELECT count(*) FROM run_files WHERE run_id = %lld", (long long)id);
	long long n = peek_int(db, sql);
	sqlite3_close(db);
	return n;
}

static void peek_exec(const char *path, const char *sql)
{
	sqlite3 *db = peek(path);
	char *e = NULL;
	if (sqlite3_exec(db, sql, NULL, NULL, &e) != SQLITE_OK)
		fail_msg("%s: %s", sql, e);
	sqlite3_close(db);
}

/* run_files (schema/005): stored with the result, read back as stored
 * (gzip inflating to the very bytes), only while the run is done: replaced
 * by a later finish, dropped when the run leaves done (a retry, a
 * requeue), removed with the run. */
static void test_run_files(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "", sql[200];
	/* an XML-like text of ~200 KB that compresses well, as model.osim does */
	size_t xlen = 0, xcap = 256 * 1024;
	char *xml = malloc(xcap);
	for (int i = 0; xlen + 100 < xcap - 1024; i++)
		xlen += (size_t)snprintf(xml + xlen, xcap - xlen, "<Body name=\"b%d\"><mass>%.17g</mass></Body>\n", i,
		                         1.0 / (i + 1));
	unsigned char *gz;
	size_t gzlen;
	assert_int_equal(q_gzip(xml, xlen, &gz, &gzlen, err), 0);
	assert_true(gzlen * 4 < xlen);
	const char tl[] = "time_s,segment\n0,0\n600,1\n";
	struct q_file f[2] = {file_of("timeline.csv", "identity", tl, sizeof tl - 1, sizeof tl - 1),
	                      file_of("model.osim", "gzip", gz, gzlen, xlen)};
	json_t *sum = json_pack("{s:f}", "t1c7_impulse_Ns", 1.5);

	int64_t id = submit(x->q, "", 5, 1, 0), id2 = submit(x->q, "", 5, 1, 0);
	struct q_file g;
	assert_int_equal(q_file_get(x->q, id, "model.osim", &g, err), Q_ESTATE); /* queued */
	assert_int_equal(q_file_get(x->q, 9999, "model.osim", &g, err), Q_ENOTFOUND);
	assert_int_equal(claim(x->q, T0, NULL), id);
	/* refused lists store nothing and leave the run running */
	struct q_file dup[2] = {f[0], f[0]};
	assert_int_equal(q_finish_done(x->q, id, T0, sum, NULL, dup, 2, err), Q_EINVAL);
	struct q_file badenc = f[0];
	snprintf(badenc.encoding, sizeof badenc.encoding, "br");
	assert_int_equal(q_finish_done(x->q, id, T0, sum, NULL, &badenc, 1, err), Q_EINVAL);
	json_t *run = get(x->q, id);
	assert_string_equal(str(run, "state"), "running");
	json_decref(run);

	assert_int_equal(q_finish_done(x->q, id, T0, sum, NULL, f, 2, err), 0);
	assert_int_equal(q_file_get(x->q, id, "model.osim", &g, err), 0);
	assert_string_equal(g.encoding, "gzip");
	assert_int_equal(g.size, xlen);
	unsigned char *back;
	size_t blen;
	assert_int_equal(q_gunzip(g.body, g.len, xlen, &back, &blen, err), 0);
	assert_int_equal(blen, xlen);
	assert_memory_equal(back, xml, xlen);
	free(back);
	/* a bound below the size, a cut stream, a corrupt one, garbage after it */
	assert_int_equal(q_gunzip(g.body, g.len, xlen - 1, &back, &blen, err), Q_EINVAL);
	assert_int_equal(q_gunzip(g.body, g.len / 2, xlen, &back, &blen, err), Q_EINVAL);
	g.body[g.len / 2] ^= 0x55;
	assert_int_equal(q_gunzip(g.body, g.len, xlen, &back, &blen, err), Q_EINVAL);
	q_files_clear(&g, 1);
	unsigned char *tail = malloc(gzlen + 4);
	memcpy(tail, gz, gzlen);
	memcpy(tail + gzlen, "junk", 4);
	assert_int_equal(q_gunzip(tail, gzlen + 4, xlen, &back, &blen, err), Q_EINVAL);
	free(tail);
	assert_int_equal(q_file_get(x->q, id, "timeline.csv", &g, err), 0);
	assert_string_equal(g.encoding, "identity");
	assert_int_equal(g.len, sizeof tl - 1);
	assert_memory_equal(g.body, tl, sizeof tl - 1);
	q_files_clear(&g, 1);
	assert_int_equal(q_file_get(x->q, id, "series.sto", &g, err), 1); /* done, no such file */

	/* a file an earlier attempt left does not survive the finish */
	assert_int_equal(claim(x->q, T0, NULL), id2);
	snprintf(sql, sizeof sql,
	         "INSERT INTO run_files (run_id, name, encoding, size, body) VALUES (%lld, 'timeline.csv', "
	         "'identity', 5, X'7374616c65')", (long long)id2);
	peek_exec(x->path, sql);
	assert_int_equal(q_finish_done(x->q, id2, T0, sum, NULL, &f[1], 1, err), 0);
	assert_int_equal(q_file_get(x->q, id2, "timeline.csv", &g, err), 1);
	assert_int_equal(files_of(x->path, id2), 1);

	/* a failed run retried and done again: its files; leaving done drops them */
	int64_t id3 = submit(x->q, "", 5, 1, 0);
	assert_int_equal(claim(x->q, T0, NULL), id3);
	json_t *e = json_pack("{s:s, s:s}", "reason", "signal", "message", "killed");
	assert_int_equal(q_finish_failed(x->q, id3, T0, e, err), 0);
	json_decref(e);
	assert_int_equal(q_file_get(x->q, id3, "model.osim", &g, err), Q_ESTATE);
	assert_int_equal(q_retry(x->q, id3, err), 0);
	assert_int_equal(claim(x->q, T0, NULL), id3);
	assert_int_equal(q_finish_done(x->q, id3, T0, sum, NULL, f, 2, err), 0);
	assert_int_equal(files_of(x->path, id3), 2);
	snprintf(sql, sizeof sql, "UPDATE runs SET state = 'queued' WHERE id = %lld", (long long)id3);
	peek_exec(x->path, sql);
	assert_int_equal(files_of(x->path, id3), 0);

	/* deleting a run removes its files */
	assert_int_equal(files_of(x->path, id), 2);
	assert_int_equal(q_delete(x->q, id, err), 0);
	assert_int_equal(files_of(x->path, id), 0);

	q_files_clear(f, 2);
	free(gz);
	free(xml);
	json_decref(sum);
}

/* q_list_docs gives, byte for byte, what the API wrote before run
 * documents: json_dumps of q_list's array with api_reply_json's flags, and
 * the same cursor. */
static void assert_list_docs_same(struct q_db *q, const struct q_filter *f, json_t *items, int64_t next)
{
	char *want = json_dumps(items, JSON_COMPACT | JSON_REAL_PRECISION(12)), *got = NULL, err[BASE_ERR_LEN] = "";
	size_t len = 0;
	int64_t dnext = -1;
	int rc = q_list_docs(q, f, &got, &len, &dnext, err);
	if (rc != 0)
		fail_msg("q_list_docs: %s", err);
	assert_int_equal(len, strlen(got));
	if (strcmp(want, got) != 0)
		fail_msg("q_list_docs differs from q_list:\n  %s\n  %s", got, want);
	assert_int_equal(dnext, next);
	free(want);
	free(got);
}

static int64_t list_page(struct q_db *q, struct q_filter *f, int64_t *ids, int *n)
{
	json_t *items = NULL;
	int64_t next = -1;
	char err[BASE_ERR_LEN] = "";
	int rc = q_list(q, f, &items, &next, err);
	if (rc != 0)
		fail_msg("q_list: %s", err);
	assert_true(json_is_array(items));
	assert_list_docs_same(q, f, items, next);
	*n = (int)json_array_size(items);
	for (int i = 0; i < *n; i++) {
		json_t *r = json_array_get(items, (size_t)i);
		const char *st = str(r, "state");
		assert_run_keys(r, strcmp(st, "done") == 0 ? "summary" : strcmp(st, "failed") == 0 ? "error" : NULL);
		ids[i] = num(r, "id");
	}
	json_decref(items);
	return next;
}

static void test_list_pagination(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	int64_t id[25];
	for (int i = 0; i < 25; i++)
		id[i] = submit(x->q, "", 5, 1, 0);

	for (int asc = 0; asc <= 1; asc++) {
		struct q_filter f = {.limit = 10, .ascending = asc};
		int seen[25] = {0}, pages = 0, total = 0, sizes[3] = {0};
		int64_t prev = asc ? 0 : INT64_MAX;
		do {
			int64_t got[10];
			int n;
			int64_t next = list_page(x->q, &f, got, &n);
			assert_true(pages < 3);
			sizes[pages++] = n;
			for (int i = 0; i < n; i++) {
				assert_true(asc ? got[i] > prev : got[i] < prev);
				prev = got[i];
				assert_true(got[i] >= id[0] && got[i] <= id[24]);
				seen[got[i] - id[0]]++;
				total++;
			}
			assert_int_equal(next, n == 10 && total < 25 ? got[n - 1] : 0);
			f.before = next;
		} while (f.before != 0);
		assert_int_equal(pages, 3);
		assert_int_equal(sizes[0], 10);
		assert_int_equal(sizes[1], 10);
		assert_int_equal(sizes[2], 5);
		assert_int_equal(total, 25);
		for (int i = 0; i < 25; i++)
			assert_int_equal(seen[i], 1);
	}

	/* exactly one full page: no next cursor */
	int64_t got[30];
	int n;
	struct q_filter f = {.limit = 25};
	assert_int_equal(list_page(x->q, &f, got, &n), 0);
	assert_int_equal(n, 25);

	/* states */
	for (int i = 0; i < 3; i++)
		claim(x->q, T0, NULL);
	assert_int_equal(q_cancel(x->q, id[24], T0, err), Q_QUEUED);
	f = (struct q_filter){.limit = 100, .states = 1u << Q_RUNNING};
	list_page(x->q, &f, got, &n);
	assert_int_equal(n, 3);
	assert_int_equal(got[0], id[2]);
	assert_int_equal(got[2], id[0]);
	f.states = 1u << Q_RUNNING | 1u << Q_CANCELED;
	list_page(x->q, &f, got, &n);
	assert_int_equal(n, 4);
	assert_int_equal(got[0], id[24]);
	f.states = 1u << Q_QUEUED;
	list_page(x->q, &f, got, &n);
	assert_int_equal(n, 21);
	f.states = 1u << Q_DONE;
	list_page(x->q, &f, got, &n);
	assert_int_equal(n, 0);

	/* batch, ids, and both with a cursor */
	int64_t b = 0;
	assert_int_equal(q_batch_new(x->q, "batch", NULL, &b, err), 0);
	int64_t in_b[4];
	for (int i = 0; i < 4; i++)
		in_b[i] = submit(x->q, "", 5, 1, b);
	f = (struct q_filter){.limit = 100, .batch = b};
	list_page(x->q, &f, got, &n);
	assert_int_equal(n, 4);
	assert_int_equal(got[0], in_b[3]);
	f = (struct q_filter){.limit = 2, .batch = b, .ascending = 1};
	int64_t next = list_page(x->q, &f, got, &n);
	assert_int_equal(n, 2);
	assert_int_equal(next, in_b[1]);
	f.before = next;
	assert_int_equal(list_page(x->q, &f, got, &n), 0);
	assert_int_equal(got[0], in_b[2]);
	int64_t want[] = {id[7], id[3], 99999, in_b[0]};
	f = (struct q_filter){.limit = 10, .ids = want, .n_ids = 4, .ascending = 1};
	list_page(x->q, &f, got, &n);
	assert_int_equal(n, 3);
	assert_int_equal(got[0], id[3]);
	assert_int_equal(got[1], id[7]);
	assert_int_equal(got[2], in_b[0]);
	f.states = 1u << Q_RUNNING;
	list_page(x->q, &f, got, &n);
	assert_int_equal(n, 0);

	/* bad filters */
	json_t *items = (json_t *)1;
	f = (struct q_filter){.limit = 0};
	assert_int_equal(q_list(x->q, &f, &items, NULL, err), Q_EINVAL);
	assert_null(items);
	f.limit = 1001;
	assert_int_equal(q_list(x->q, &f, &items, NULL, err), Q_EINVAL);
	f = (struct q_filter){.limit = 5, .states = 1u << Q_NSTATES};
	assert_int_equal(q_list(x->q, &f, &items, NULL, err), Q_EINVAL);
	f = (struct q_filter){.limit = 5, .n_ids = 2};
	assert_int_equal(q_list(x->q, &f, &items, NULL, err), Q_EINVAL);
}


/* A run document equals the fresh rendering of q_get, whatever changed. */
static void assert_doc_fresh(struct q_db *q, int64_t id)
{
	json_t *r = get(q, id);
	char *want = json_dumps(r, JSON_COMPACT | JSON_REAL_PRECISION(12)), *got = NULL, err[BASE_ERR_LEN] = "";
	size_t len = 0;
	int64_t version = -1;
	int rc = q_get_doc(q, id, &got, &len, &version, err);
	if (rc != 0)
		fail_msg("q_get_doc %lld: %s", (long long)id, err);
	if (strcmp(want, got) != 0)
		fail_msg("run %lld: document\n  %s\nis not\n  %s", (long long)id, got, want);
	assert_int_equal(version, num(r, "version"));
	json_decref(r);
	free(want);
	free(got);
}

/* Runs in every state, in three batches and none: 0 queued, 1 running,
 * 2 done (with a summary), 3 failed, 4 canceled by id % 5; returns n. */
static int mixed_runs(struct q_db *q, int64_t *id, int64_t *batch, int n)
{
	char err[BASE_ERR_LEN] = "";
	int64_t b[3];
	for (int k = 0; k < 3; k++)
		assert_int_equal(q_batch_new(q, "batch", NULL, &b[k], err), 0);
	for (int i = 0; i < n; i++) {
		char label[32];
		snprintf(label, sizeof label, "run %d", i);
		batch[i] = i % 4 == 3 ? 0 : b[i % 4];
		/* the ones that stay queued come last in the claim order */
		id[i] = submit(q, label, i % 5 == 0 ? 0 : 5, 1, batch[i]);
	}
	for (int i = 0; i < n; i++)
		if (i % 5 == 4)
			assert_int_equal(q_cancel(q, id[i], T0, err), Q_QUEUED);
	/* claim every other one, then end each as its slot says */
	for (;;) {
		int64_t c = claim(q, T0, NULL);
		if (c == 0)
			break;
		int i = -1;
		for (int k = 0; k < n; k++)
			if (id[k] == c)
				i = k;
		assert_true(i >= 0);
		if (i % 5 == 0) { /* the first that stays queued: give it back */
			assert_int_equal(q_requeue(q, c, 1, err), 0);
			break;
		}
		if (i % 5 == 2) {
			json_t *sum = json_pack("{s:f, s:f, s:i, s:s, s:[]}", "t1c7_peak_N", 329.8325668 + i,
			                        "t1c7_impulse_Ns", 353.3133249 / (i + 1), "frames", 124, "model_version",
			                        "5300b18f7ae547b8", "warnings");
			struct q_series *ser = make_series(4);
			assert_int_equal(q_finish_done(q, c, T0 + i, sum, ser, NULL, 0, err), 0);
			q_series_free(ser);
			json_decref(sum);
		} else if (i % 5 == 3) {
			json_t *e = json_pack("{s:s, s:s, s:i}", "reason", "nonzero_exit", "message", "exit 3", "exit_code", 3);
			assert_int_equal(q_finish_failed(q, c, T0 + i, e, err), 0);
			json_decref(e);
		} else {
			assert_int_equal(q_progress(q, c, 0.25, err), 0);
		}
	}
	return n;
}

/* Keyset pagination with q_list_docs: for filters of states, batch and
 * ids, both orders and several page sizes, the pages together are exactly
 * the matching runs, each once, in order; every page is byte for byte what
 * q_list gives; a run deleted or added between pages does not shift the
 * pages (nothing is repeated or skipped). */
static void test_list_docs_keyset(void **state)
{
	struct fx *x = *state;
	enum { N = 61 };
	int64_t id[N], batch[N];
	mixed_runs(x->q, id, batch, N);
	int64_t some[] = {id[2], id[3], id[7], id[12], id[13], id[40], id[60], 999999};
	const struct {
		unsigned states;
		int batch; /* index into the batches of mixed_runs, -1 none */
		int ids;
	} filters[] = {
	    {0, -1, 0},
	    {1u << Q_QUEUED, -1, 0},
	    {1u << Q_RUNNING, -1, 0},
	    {1u << Q_DONE, -1, 0},
	    {1u << Q_FAILED, -1, 0},
	    {1u << Q_CANCELED, -1, 0},
	    {1u << Q_DONE | 1u << Q_FAILED, -1, 0},
	    {1u << Q_QUEUED | 1u << Q_RUNNING | 1u << Q_CANCELED, -1, 0},
	    {0x1f, -1, 0},
	    {0, 0, 0},
	    {1u << Q_DONE, 1, 0},
	    {1u << Q_DONE | 1u << Q_CANCELED, 2, 0},
	    {0, -1, 1},
	    {1u << Q_DONE | 1u << Q_FAILED, -1, 1},
	};
	const int limits[] = {1, 4, 7, 100};
	for (size_t fi = 0; fi < sizeof filters / sizeof *filters; fi++) {
		int64_t want_batch = filters[fi].batch < 0 ? 0 : batch[filters[fi].batch];
		for (int asc = 0; asc <= 1; asc++) {
			for (size_t li = 0; li < sizeof limits / sizeof *limits; li++) {
				/* what it must give: every run that matches, by brute force */
				int expect[N] = {0}, nexpect = 0;
				for (int i = 0; i < N; i++) {
					json_t *r = get(x->q, id[i]);
					enum q_state st;
					assert_int_equal(q_state_parse(str(r, "state"), &st), 0);
					json_decref(r);
					int in_ids = !filters[fi].ids;
					for (size_t k = 0; k < sizeof some / sizeof *some; k++)
						in_ids |= some[k] == id[i];
					expect[i] = (!filters[fi].states || (filters[fi].states & (1u << st))) &&
					            (!want_batch || batch[i] == want_batch) && in_ids;
					nexpect += expect[i];
				}
				struct q_filter f = {.limit = limits[li], .states = filters[fi].states,
				                     .batch = want_batch, .ascending = asc};
				if (filters[fi].ids) {
					f.ids = some;
					f.n_ids = (int)(sizeof some / sizeof *some);
				}
				int seen[N] = {0}, total = 0, pages = 0;
				int64_t prev = asc ? 0 : INT64_MAX;
				do {
					int64_t got[100];
					int n;
					int64_t next = list_page(x->q, &f, got, &n);
					pages++;
					assert_true(pages <= N + 1);
					assert_true(n <= f.limit);
					for (int i = 0; i < n; i++) {
						assert_true(asc ? got[i] > prev : got[i] < prev);
						prev = got[i];
						assert_true(got[i] >= id[0] && got[i] <= id[N - 1]);
						int k = (int)(got[i] - id[0]);
						assert_true(expect[k]);
						seen[k]++;
						total++;
					}
					/* a next cursor only when more follow, and then the last id */
					assert_int_equal(next, total < nexpect ? got[n - 1] : 0);
					f.before = next;
				} while (f.before != 0);
				assert_int_equal(total, nexpect);
				for (int i = 0; i < N; i++)
					assert_int_equal(seen[i], expect[i]);
			}
		}
	}

	/* a run deleted and one added between two pages, newest first */
	char err[BASE_ERR_LEN] = "";
	struct q_filter f = {.limit = 10, .states = 1u << Q_DONE | 1u << Q_QUEUED};
	int64_t got[100], all[N];
	int n, total = 0;
	int64_t next = list_page(x->q, &f, got, &n);
	assert_true(next > 0);
	memcpy(all, got, (size_t)n * sizeof *got);
	total = n;
	int64_t gone = 0; /* the newest queued or done run below the cursor */
	for (int i = N - 1; i >= 0 && !gone; i--)
		if (id[i] < next && (i % 5 == 0 || i % 5 == 2))
			gone = id[i];
	assert_int_equal(q_delete(x->q, gone, err), 0);
	int64_t added = submit(x->q, "late", 5, 1, 0);
	f.before = next;
	do {
		next = list_page(x->q, &f, got, &n);
		for (int i = 0; i < n; i++) {
			assert_true(got[i] != gone && got[i] != added);
			all[total++] = got[i];
		}
		f.before = next;
	} while (next != 0);
	int want = 0;
	for (int i = 0; i < N; i++)
		want += (i % 5 == 0 || i % 5 == 2) && id[i] != gone;
	assert_int_equal(total, want);
	for (int i = 1; i < total; i++)
		assert_true(all[i] < all[i - 1]);
}

/* A stored document follows its run through every change (a trigger drops
 * it), a document of another format is never served, and a document is
 * stored on the first read outside a transaction only. */
static void test_run_docs(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	int64_t id[10], batch[10];
	mixed_runs(x->q, id, batch, 10);
	for (int i = 0; i < 10; i++)
		assert_doc_fresh(x->q, id[i]);
	sqlite3 *db = peek(x->path);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM run_docs"), 10);
	/* every kind of change: progress, finish, retry, cancel, requeue, pid */
	assert_int_equal(q_progress(x->q, id[1], 0.75, err), 0);
	assert_doc_fresh(x->q, id[1]);
	assert_int_equal(q_set_pid(x->q, id[1], 4242, err), 0);
	assert_doc_fresh(x->q, id[1]);
	json_t *sum = json_pack("{s:f, s:s}", "t1c7_peak_N", 1.25, "model_version", "m");
	struct q_series *ser = make_series(2);
	assert_int_equal(q_finish_done(x->q, id[1], T0 + 99, sum, ser, NULL, 0, err), 0);
	q_series_free(ser);
	json_decref(sum);
	assert_doc_fresh(x->q, id[1]);
	assert_int_equal(q_retry(x->q, id[3], err), 0);
	assert_doc_fresh(x->q, id[3]);
	assert_int_equal(q_cancel(x->q, id[3], T0, err), Q_QUEUED);
	assert_doc_fresh(x->q, id[3]);
	assert_int_equal(q_retry(x->q, id[3], err), 0);
	assert_doc_fresh(x->q, id[3]);
	/* a document written by another format (another build) is not served */
	assert_int_equal(sqlite3_exec(db, "UPDATE run_docs SET format = 1, doc = '{\"stale\":1}'", NULL, NULL, NULL),
	                 SQLITE_OK);
	for (int i = 0; i < 10; i++)
		assert_doc_fresh(x->q, id[i]);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM run_docs WHERE format = 1"), 0);
	/* a result changed behind q_* (an operator's UPDATE) drops it too */
	assert_int_equal(sqlite3_exec(db, "UPDATE results SET summary = '{\"t1c7_peak_N\":2.5}'", NULL, NULL, NULL),
	                 SQLITE_OK);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM run_docs r JOIN results s USING (run_id)"), 0);
	for (int i = 0; i < 10; i++)
		assert_doc_fresh(x->q, id[i]);
	/* inside a caller's transaction a read stores nothing */
	assert_int_equal(sqlite3_exec(db, "DELETE FROM run_docs", NULL, NULL, NULL), SQLITE_OK);
	assert_int_equal(q_begin(x->q, err), 0);
	assert_doc_fresh(x->q, id[0]);
	assert_int_equal(q_commit(x->q, err), 0);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM run_docs"), 0);
	/* a delete takes the document with it */
	assert_doc_fresh(x->q, id[0]);
	assert_int_equal(q_delete(x->q, id[0], err), 0);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM run_docs"), 0);
	char *doc = (char *)1;
	size_t len;
	assert_int_equal(q_get_doc(x->q, id[0], &doc, &len, NULL, err), Q_ENOTFOUND);
	assert_null(doc);
	/* the list statements walk an index, several states without a sort */
	const char *plans[][2] = {
	    {"SELECT r.id FROM runs r WHERE r.state = 'done' AND r.id < 9 ORDER BY r.id DESC LIMIT 11", "runs_state"},
	    {"SELECT r.id FROM runs r WHERE r.state = 'done' AND r.batch_id = 2 ORDER BY r.id DESC LIMIT 11",
	     "runs_batch_state"},
	};
	for (size_t i = 0; i < sizeof plans / sizeof *plans; i++) {
		char *plan = plan_of(db, plans[i][0]);
		if (strstr(plan, plans[i][1]) == NULL || strstr(plan, "TEMP B-TREE") != NULL)
			fail_msg("%s: plan \"%s\" does not walk %s alone", plans[i][0], plan, plans[i][1]);
		free(plan);
	}
	sqlite3_close(db);
}

/* Migration 004 on a database of the schema before it (migrations 1-3,
 * runs written as an older htatd wrote them): it opens, has no documents,
 * lists what it listed, and stores documents as it is read. */
static void test_migration_004_old_db(void **state)
{
	struct fx *x = *state;
	char path[160], err[BASE_ERR_LEN] = "";
	snprintf(path, sizeof path, "%s/old.db", x->dir);
	sqlite3 *db;
	assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, NULL), SQLITE_OK);
	assert_true(q__n_migrations >= 4);
	for (int v = 0; v < 3; v++) {
		if (sqlite3_exec(db, q__migrations[v], NULL, NULL, NULL) != SQLITE_OK)
			fail_msg("migration %d: %s", v + 1, sqlite3_errmsg(db));
	}
	const char *rows =
	    "PRAGMA user_version = 3;"
	    "INSERT INTO batches (id, kind, created_at) VALUES (1, 'batch', 1797163200123);"
	    "INSERT INTO runs (id, state, setup, setup_hash, label, batch_id, created_at, started_at, finished_at,"
	    " updated_at, attempts, progress, version, seq) VALUES"
	    " (1, 'done', '{\"sex\":\"female\",\"activity\":\"walk\"}', 'h', 'a', 1, 1797163200123, 1797163201123,"
	    "  1797163202123, 1797163202123, 1, 1.0, 7, 3),"
	    " (2, 'failed', '{\"sex\":\"male\"}', 'h', '', 1, 1797163200123, 1797163201123, 1797163203123,"
	    "  1797163203123, 1, 0.5, 5, 4),"
	    " (3, 'queued', '{\"sex\":\"male\"}', 'h', 'q', NULL, 1797163200124, NULL, NULL, 1797163200124, 0, 0, 1, 5);"
	    "UPDATE runs SET error = '{\"reason\":\"nonzero_exit\",\"exit_code\":3}' WHERE id = 2;"
	    "INSERT INTO results (run_id, summary, model_version) VALUES"
	    " (1, '{\"t1c7_peak_N\":329.8325668,\"frames\":124,\"model_version\":\"x\",\"warnings\":[],\"s\":\"t\"}',"
	    "  'x');";
	if (sqlite3_exec(db, rows, NULL, NULL, NULL) != SQLITE_OK)
		fail_msg("old rows: %s", sqlite3_errmsg(db));
	sqlite3_close(db);

	int code = 1;
	struct q_db *q = q_open(path, &code, err);
	if (q == NULL)
		fail_msg("q_open: %s", err);
	db = peek(path);
	assert_int_equal(peek_int(db, "PRAGMA user_version"), q_schema_version());
	assert_int_equal(peek_int(db, "SELECT count(*) FROM run_docs"), 0);
	assert_int_equal(
	    peek_int(db, "SELECT count(*) FROM sqlite_schema WHERE type = 'trigger' AND name LIKE 'run_docs%'"), 4);
	/* and a done run of an older htatd keeps no files (schema/005) */
	assert_int_equal(peek_int(db, "SELECT count(*) FROM run_files"), 0);
	struct q_filter f = {.limit = 10};
	json_t *items = NULL;
	int64_t next = -1;
	assert_int_equal(q_list(q, &f, &items, &next, err), 0);
	assert_int_equal(json_array_size(items), 3);
	assert_list_docs_same(q, &f, items, next);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM run_docs"), 3);
	assert_list_docs_same(q, &f, items, next); /* now from the documents */
	json_decref(items);
	for (int64_t i = 1; i <= 3; i++)
		assert_doc_fresh(q, i);
	sqlite3_close(db);
	q_close(q);
}

static void test_idempotency(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	int status = 0;
	char *resp = NULL;
	assert_int_equal(q_idem_get(x->q, "key-1", "h1", &status, &resp, err), 0);
	assert_null(resp);

	/* stored inside the submit's transaction */
	assert_int_equal(q_begin(x->q, err), 0);
	int64_t id = submit(x->q, "", 5, 1, 0);
	char body[64];
	snprintf(body, sizeof body, "{\"id\":%lld}", (long long)id);
	assert_int_equal(q_idem_put(x->q, "key-1", "h1", 201, body, err), 0);
	assert_int_equal(q_commit(x->q, err), 0);

	assert_int_equal(q_idem_get(x->q, "key-1", "h1", &status, &resp, err), 1);
	assert_int_equal(status, 201);
	assert_string_equal(resp, body);
	free(resp);
	resp = NULL;
	assert_int_equal(q_idem_get(x->q, "key-1", "h2", &status, &resp, err), Q_ECONFLICT);
	assert_null(resp);
	assert_int_equal(q_idem_put(x->q, "key-1", "h2", 201, "{}", err), Q_ECONFLICT);
	assert_int_equal(q_idem_put(x->q, "key-1", "h1", 500, "{}", err), 0); /* the first response stays */
	assert_int_equal(q_idem_get(x->q, "key-1", "h1", &status, &resp, err), 1);
	assert_int_equal(status, 201);
	assert_string_equal(resp, body);
	free(resp);

	/* rolled back with the submit */
	assert_int_equal(q_begin(x->q, err), 0);
	int64_t id2 = submit(x->q, "", 5, 1, 0);
	assert_int_equal(q_idem_put(x->q, "key-2", "h", 201, "{}", err), 0);
	q_rollback(x->q);
	assert_int_equal(q_idem_get(x->q, "key-2", "h", &status, &resp, err), 0);
	json_t *r;
	assert_int_equal(q_get(x->q, id2, &r, err), Q_ENOTFOUND);
	assert_int_equal(q_idem_put(x->q, NULL, "h", 201, "{}", err), Q_EINVAL);

	/* transaction misuse */
	assert_int_equal(q_commit(x->q, err), Q_EINVAL);
	assert_int_equal(q_begin(x->q, err), 0);
	assert_int_equal(q_begin(x->q, err), Q_EINVAL);
	q_rollback(x->q);
	q_rollback(x->q);
}

static void test_events(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	json_t *ev = NULL;
	int64_t oldest = -1;
	assert_int_equal(q_change_seq(x->q), 0);
	assert_int_equal(q_events_since(x->q, 0, 10, &ev, &oldest, err), 0);
	assert_int_equal(json_array_size(ev), 0);
	assert_int_equal(oldest, 0);
	json_decref(ev);

	int64_t a = submit(x->q, "", 5, 1, 0);
	int64_t b = submit(x->q, "", 5, 1, 0);
	assert_int_equal(claim(x->q, T0, NULL), a);
	assert_int_equal(q_progress(x->q, a, 0.25, err), 0);
	assert_int_equal(q_set_pid(x->q, a, 77, err), 0); /* not an event */
	json_t *sum = json_pack("{s:f}", "t1c7_impulse_Ns", 2.0);
	assert_int_equal(q_finish_done(x->q, a, T0, sum, NULL, NULL, 0, err), 0);
	json_decref(sum);
	assert_int_equal(q_delete(x->q, b, err), 0);
	assert_int_equal(q_change_seq(x->q), 6);

	assert_int_equal(q_events_since(x->q, 0, 100, &ev, &oldest, err), 0);
	assert_int_equal(oldest, 1);
	const char *kinds[] = {"created", "created", "state", "progress", "state", "deleted"};
	const char *states[] = {"queued", "queued", "running", "running", "done", "queued"};
	int64_t ids[] = {a, b, a, a, a, b};
	assert_int_equal(json_array_size(ev), 6);
	for (int i = 0; i < 6; i++) {
		json_t *e = json_array_get(ev, (size_t)i);
		assert_int_equal(json_object_size(e), 5);
		assert_int_equal(num(e, "seq"), i + 1);
		assert_int_equal(num(e, "id"), ids[i]);
		assert_string_equal(str(e, "kind"), kinds[i]);
		assert_string_equal(str(e, "state"), states[i]);
		assert_true(json_is_number(json_object_get(e, "progress")));
	}
	assert_true(json_real_value(json_object_get(json_array_get(ev, 3), "progress")) == 0.25);
	json_decref(ev);
	assert_int_equal(q_events_since(x->q, 4, 1, &ev, NULL, err), 0);
	assert_int_equal(json_array_size(ev), 1);
	assert_int_equal(num(json_array_get(ev, 0), "seq"), 5);
	json_decref(ev);
	assert_int_equal(q_events_since(x->q, 6, 10, &ev, NULL, err), 0);
	assert_int_equal(json_array_size(ev), 0);
	json_decref(ev);
	assert_int_equal(q_events_since(x->q, 0, 0, &ev, NULL, err), Q_EINVAL);

	/* the version counts the run's events */
	json_t *r = get(x->q, a);
	assert_int_equal(num(r, "version"), 4);
	json_decref(r);

	/* pruning to the newest 10,000 */
	int64_t c = submit(x->q, "", 5, 1, 0);
	assert_int_equal(claim(x->q, T0, NULL), c);
	assert_int_equal(q_begin(x->q, err), 0);
	for (int i = 1; i <= 10500; i++)
		assert_int_equal(q_progress(x->q, c, i / 20000.0, err), 0);
	assert_int_equal(q_commit(x->q, err), 0);
	int64_t seq = q_change_seq(x->q);
	assert_int_equal(seq, 6 + 2 + 10500);
	assert_int_equal(q_events_since(x->q, 0, 3, &ev, &oldest, err), 0);
	assert_int_equal(oldest, seq - 9999);
	assert_int_equal(json_array_size(ev), 3);
	assert_int_equal(num(json_array_get(ev, 0), "seq"), oldest);
	json_decref(ev);
	sqlite3 *db = peek(x->path);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM changes"), 10000);
	sqlite3_close(db);
	r = get(x->q, c);
	assert_int_equal(num(r, "version"), 2 + 10500);
	json_decref(r);
}

static void test_labels_verbatim(void **state)
{
	struct fx *x = *state;
	const char *labels[] = {
	    "Robert'); DROP TABLE runs;--",
	    "a \"quoted\"; label; DELETE FROM runs WHERE 1=1",
	    "' OR '1'='1",
	    "%s %n %% \\ back\\slash",
	    "ümlaut ☃ 頭",
	    "",
	    "tab\tnew\nline",
	};
	int n = (int)(sizeof labels / sizeof *labels);
	int64_t id[8];
	for (int i = 0; i < n; i++)
		id[i] = submit(x->q, labels[i], 5, 1, 0);
	for (int i = 0; i < n; i++) {
		json_t *r = get(x->q, id[i]);
		assert_string_equal(str(r, "label"), labels[i]);
		json_decref(r);
	}
	int64_t c[Q_NSTATES];
	assert_int_equal(q_counts(x->q, 0, c, NULL), 0);
	assert_int_equal(c[Q_QUEUED], n);

	/* refused before anything is stored */
	char err[BASE_ERR_LEN] = "";
	struct q_new bad[] = {
	    {SETUP, HASH, "fine", 5, 1, NULL},
	    {SETUP, HASH, "\xff\xfe not utf-8", 5, 1, NULL},
	};
	assert_int_equal(q_submit(x->q, bad, 2, 0, NULL, err), Q_EINVAL);
	bad[1] = (struct q_new){SETUP, HASH, "", 10, 1, NULL};
	assert_int_equal(q_submit(x->q, bad, 2, 0, NULL, err), Q_EINVAL);
	bad[1] = (struct q_new){SETUP, HASH, "", 5, 0, NULL};
	assert_int_equal(q_submit(x->q, bad, 2, 0, NULL, err), Q_EINVAL);
	bad[1] = (struct q_new){"{not json", HASH, "", 5, 1, NULL};
	assert_int_equal(q_submit(x->q, bad, 2, 0, NULL, err), Q_EINVAL);
	bad[1] = (struct q_new){"[1,2]", HASH, "", 5, 1, NULL};
	assert_int_equal(q_submit(x->q, bad, 2, 0, NULL, err), Q_EINVAL);
	assert_int_equal(q_submit(x->q, bad, 1, 4242, NULL, err), Q_EINVAL); /* no such batch */
	assert_non_null(strstr(err, "batch"));
	assert_int_equal(q_submit(x->q, bad, -1, 0, NULL, err), Q_EINVAL);
	assert_int_equal(q_submit(x->q, bad, 0, 0, NULL, err), 0);
	assert_int_equal(q_counts(x->q, 0, c, NULL), 0);
	assert_int_equal(c[Q_QUEUED], n);
}

static void test_integrity_and_cascade(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	int64_t b = 0;
	assert_int_equal(q_batch_new(x->q, "batch", NULL, &b, err), 0);
	int64_t id = submit(x->q, "", 5, 1, b);
	int64_t keep = submit(x->q, "", 5, 1, b);
	assert_int_equal(claim(x->q, T0, NULL), id);
	struct q_series *s = make_series(50);
	json_t *sum = json_pack("{s:f}", "t1c7_impulse_Ns", 2.0);
	assert_int_equal(q_finish_done(x->q, id, T0, sum, s, NULL, 0, err), 0);
	json_decref(sum);
	q_series_free(s);

	sqlite3 *db = peek(x->path);
	char *ok = peek_text(db, "PRAGMA integrity_check");
	assert_string_equal(ok, "ok");
	free(ok);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM pragma_foreign_key_check"), 0);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM series"), 3);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM results"), 1);

	assert_int_equal(q_delete(x->q, id, err), 0);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM series"), 0);
	assert_int_equal(peek_int(db, "SELECT count(*) FROM results"), 0);

	/* deleting a batch keeps its runs */
	assert_int_equal(sqlite3_exec(db, "PRAGMA foreign_keys = ON; DELETE FROM batches", NULL, NULL, NULL),
	                 SQLITE_OK);
	json_t *r = get(x->q, keep);
	assert_true(json_is_null(json_object_get(r, "batch")));
	json_decref(r);
	ok = peek_text(db, "PRAGMA integrity_check");
	assert_string_equal(ok, "ok");
	free(ok);
	sqlite3_close(db);
}

static void test_readonly_dir(void **state)
{
	struct fx *x = *state;
	char err[BASE_ERR_LEN] = "";
	int64_t id = submit(x->q, "survives", 5, 1, 0);
	q_close(x->q);
	x->q = NULL;
	assert_int_equal(chmod(x->dir, 0500), 0);

	/* a new database in the directory */
	char fresh[160];
	snprintf(fresh, sizeof fresh, "%s/new.db", x->dir);
	int code = 0;
	struct q_db *q = q_open(fresh, &code, err);
	assert_null(q);
	assert_int_equal(code, Q_EREADONLY);
	assert_int_equal(access(fresh, F_OK), -1);

	/* the existing one cannot get its WAL files: refused, not damaged */
	code = 0;
	q = q_open(x->path, &code, err);
	if (q != NULL) {
		/* SQLite may still open it; then writing must fail cleanly */
		int rc = q_submit(q, &(struct q_new){SETUP, HASH, "", 5, 1, NULL}, 1, 0, NULL, err);
		assert_true(rc < 0);
		q_close(q);
	} else {
		assert_true(code < 0);
		print_message("# read-only directory: %s (%s)\n", err, q_errname(code));
	}

	assert_int_equal(chmod(x->dir, 0700), 0);
	x->q = q_open(x->path, &code, err);
	if (x->q == NULL)
		fail_msg("reopen: %s", err);
	json_t *r = get(x->q, id);
	assert_string_equal(str(r, "label"), "survives");
	json_decref(r);
	sqlite3 *db = peek(x->path);
	char *ok = peek_text(db, "PRAGMA integrity_check");
	assert_string_equal(ok, "ok");
	free(ok);
	sqlite3_close(db);
}

static unsigned mode_of(const char *path)
{
	struct stat st;
	if (stat(path, &st) != 0)
		fail_msg("%s: %s", path, strerror(errno));
	return (unsigned)(st.st_mode & 07777);
}

/* htatd.db, its -wal and a backup are the owner's alone (0600; issue 24:
 * they were 0644), whatever the umask; a database of an older htatd made
 * 0644 is cut to 0640. */
static void test_private_files(void **state)
{
	struct fx *x = *state;
	mode_t old = umask(022);
	char err[BASE_ERR_LEN] = "", p[256];
	assert_int_equal(q_begin(x->q, err), 0);
	assert_int_equal(q_commit(x->q, err), 0);
	assert_int_equal(mode_of(x->path), 0600);
	snprintf(p, sizeof p, "%s-wal", x->path);
	if (access(p, F_OK) == 0)
		assert_int_equal(mode_of(p), 0600);
	snprintf(p, sizeof p, "%s/copy.db", x->dir);
	assert_int_equal(q_backup_file(x->path, p, err), 0);
	assert_int_equal(mode_of(p), 0600);
	struct q_backup *b;
	snprintf(p, sizeof p, "%s/online.db", x->dir);
	assert_non_null(b = q_backup_start(x->q, p, err));
	int rc;
	while ((rc = q_backup_step(b, 256, NULL, NULL, err)) == 1)
		;
	assert_int_equal(rc, 0);
	q_backup_free(b);
	assert_int_equal(mode_of(p), 0600);

	snprintf(p, sizeof p, "%s/older.db", x->dir);
	FILE *f = fopen(p, "w");
	assert_non_null(f);
	fclose(f);
	assert_int_equal(chmod(p, 0644), 0);
	int code = 0;
	struct q_db *q = q_open(p, &code, err);
	assert_non_null(q);
	q_close(q);
	assert_int_equal(mode_of(p), 0640);
	umask(old);
}

int main(void)
{
	struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_codes_and_names),
	    cmocka_unit_test(test_open_errors),
	    cmocka_unit_test_setup_teardown(test_transactions, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_migrations, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_newer_refused, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_claim_order, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_lifecycle_json, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_cancel_retry_delete, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_recover_and_requeue, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_slurm_jobs, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_series_roundtrip, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_list_pagination, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_list_docs_keyset, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_run_docs, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_migration_004_old_db, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_idempotency, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_events, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_labels_verbatim, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_integrity_and_cascade, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_run_files, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_private_files, fx_setup, fx_teardown),
	    cmocka_unit_test_setup_teardown(test_readonly_dir, fx_setup, fx_teardown), /* last: skipped as root */
	};
	if (geteuid() == 0)
		tap_skip(tests, sizeof tests / sizeof *tests, test_readonly_dir,
			 "running as root, where chmod does not stop writes");
	return cmocka_run_group_tests(tests, NULL, NULL);
}
