/*
 * test_q_oom.c -- the queue under SQLite's allocation failure, in the
 * manner of SQLite's own malloc fault injection: SQLite's allocator is
 * replaced (SQLITE_CONFIG_MALLOC) by one that fails its N-th allocation,
 * and each operation is run once to count them, then once for every N:
 *   - opening a new database (the migrations);
 *   - a submit of three runs in one transaction;
 *   - a finish: a claimed run done with its summary, series and a file.
 * Every such run must end cleanly: success, or a negative Q_E* code with a
 * message in err and the transaction rolled back (the runs' counts as
 * before, the claimed run still running), the database usable again (the
 * same operation then succeeds), and, once the database is closed, no
 * block of SQLite's left allocated.  The queue's own allocations are
 * base_xmalloc's, which never return NULL (docs/design.md §1).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <jansson.h>
#include <sqlite3.h>

#include "q.h"

#define SETUP "{\"activity\":\"walk\",\"hbe\":{\"mass_kg\":2.0},\"sex\":\"female\"}"
#define HASH "0123456789abcdef"
#define T0 1797163200123LL

/* --- SQLite's failing allocator ------------------------------------------- */

static long alloc_count; /* allocations since arm() */
static long fail_at;     /* the allocation to fail (1-based); 0: none */
static int failed;
static long nlive; /* SQLite's blocks held */

/* Each block carries its size in a 16-byte header (xSize needs it). */
#define HDR 16

static int fail_now(void)
{
	alloc_count++;
	if (fail_at > 0 && alloc_count == fail_at) {
		failed = 1;
		return 1;
	}
	return 0;
}

static void *m_malloc(int n)
{
	if (fail_now())
		return NULL;
	char *p = malloc((size_t)n + HDR);
	if (p == NULL)
		return NULL;
	memcpy(p, &n, sizeof n);
	nlive++;
	return p + HDR;
}

static void m_free(void *p)
{
	if (p == NULL)
		return;
	nlive--;
	free((char *)p - HDR);
}

static int m_size(void *p)
{
	int n;
	memcpy(&n, (char *)p - HDR, sizeof n);
	return n;
}

static void *m_realloc(void *p, int n)
{
	if (fail_now())
		return NULL;
	char *q = realloc((char *)p - HDR, (size_t)n + HDR);
	if (q == NULL)
		return NULL;
	memcpy(q, &n, sizeof n);
	return q + HDR;
}

static int m_roundup(int n)
{
	return (n + 7) & ~7;
}

static int m_init(void *ud)
{
	(void)ud;
	return SQLITE_OK;
}

static void m_shutdown(void *ud)
{
	(void)ud;
}

static const sqlite3_mem_methods failing = {m_malloc, m_free, m_realloc, m_size, m_roundup, m_init, m_shutdown, NULL};

static void arm(long n)
{
	alloc_count = 0;
	fail_at = n;
	failed = 0;
}

/* --- fixtures ------------------------------------------------------------ */

static char dir[64];
static char path[128];

static struct q_db *open_db(void)
{
	char err[BASE_ERR_LEN] = "";
	int code = 0;
	struct q_db *q = q_open(path, &code, err);
	if (q == NULL)
		fail_msg("q_open: %s (%s)", err, q_errname(code));
	return q;
}

static int64_t count_all(struct q_db *q)
{
	int64_t c[Q_NSTATES];
	char err[BASE_ERR_LEN] = "";
	if (q_counts(q, 0, c, err) != 0)
		fail_msg("q_counts: %s", err);
	int64_t t = 0;
	for (int i = 0; i < Q_NSTATES; i++)
		t += c[i];
	return t;
}

static int submit3(struct q_db *q, char *err)
{
	struct q_new n[3] = {{SETUP, HASH, "a", 5, 3, NULL},
	                     {SETUP, HASH, "b", 5, 3, "alice"},
	                     {SETUP, HASH, "c'); DROP TABLE runs; --", 9, 3, NULL}};
	int64_t ids[3];
	return q_submit(q, n, 3, 0, ids, err);
}

/* A run claimed: its id. */
static int64_t claimed_run(struct q_db *q)
{
	char err[BASE_ERR_LEN] = "";
	struct q_new n = {SETUP, HASH, "f", 9, 3, NULL};
	int64_t id;
	if (q_submit(q, &n, 1, 0, &id, err) != 0)
		fail_msg("q_submit: %s", err);
	struct q_claimed c = {0};
	int rc;
	while ((rc = q_claim(q, T0, &c, err)) == 1 && c.id != id) {
		free(c.setup);
		c.setup = NULL;
		if (q_finish_canceled(q, c.id, T0, err) != 0)
			fail_msg("q_finish_canceled: %s", err);
	}
	if (rc != 1)
		fail_msg("q_claim: %d %s", rc, err);
	free(c.setup);
	return id;
}

static int finish(struct q_db *q, int64_t id, char *err)
{
	double t[3] = {0, 0.01, 0.02}, f[3] = {300.5, 310.25, 305.125};
	char n0[] = "time_s", u0[] = "s", n1[] = "t1c7_F_N", u1[] = "N";
	struct q_channel ch[2] = {{n0, u0, t}, {n1, u1, f}};
	struct q_series s = {2, 3, ch};
	struct q_file file = {.name = "timeline.csv", .encoding = "identity", .body = (unsigned char *)"a,b\n1,2\n"};
	file.len = file.size = strlen((char *)file.body);
	json_t *sum = json_pack("{s:f, s:i, s:[s]}", "t1c7_impulse_Ns", 123.25, "frames", 3, "warnings", "w");
	int rc = q_finish_done(q, id, T0 + 1000, sum, &s, &file, 1, err);
	json_decref(sum);
	return rc;
}

static const char *state_of(struct q_db *q, int64_t id, char *buf, size_t len)
{
	json_t *r = NULL;
	char err[BASE_ERR_LEN] = "";
	if (q_get(q, id, &r, err) != 0)
		fail_msg("q_get: %s", err);
	snprintf(buf, len, "%s", json_string_value(json_object_get(r, "state")));
	json_decref(r);
	return buf;
}

static void check_error(const char *what, long n, long total, int rc, const char *err)
{
	if (rc > 0 || (rc < 0 && err[0] == '\0'))
		fail_msg("%s: allocation %ld of %ld failed: returned %d with err \"%s\"", what, n, total, rc, err);
}

/* --- the tests ----------------------------------------------------------- */

static void test_open(void **state)
{
	(void)state;
	char err[BASE_ERR_LEN];
	int code;
	long base = nlive;
	arm(0);
	char p[160];
	snprintf(p, sizeof p, "%s/count.db", dir);
	struct q_db *q = q_open(p, &code, err);
	assert_non_null(q);
	q_close(q);
	long total = alloc_count;
	assert_true(total > 100);
	long errors = 0;
	for (long n = 1; n <= total; n++) {
		snprintf(p, sizeof p, "%s/open-%ld.db", dir, n);
		err[0] = '\0';
		code = 0;
		arm(n);
		q = q_open(p, &code, err);
		int hit = failed;
		arm(0);
		if (!hit) { /* an open allocates a little less on some runs: every allocation was failed */
			q_close(q);
			remove(p);
			break;
		}
		if (q == NULL) {
			check_error("open", n, total, code < 0 ? code : -1, err);
			errors++;
			/* a database left half-migrated opens and migrates now */
			q = q_open(p, &code, err);
			if (q == NULL)
				fail_msg("open after allocation %ld failed: %s", n, err);
		}
		q_close(q);
		if (nlive != base)
			fail_msg("open: allocation %ld of %ld failed: %ld of SQLite's blocks held, %ld before", n,
			         total, nlive, base);
		snprintf(p, sizeof p, "%s/open-%ld.db", dir, n);
		remove(p);
	}
	printf("# open: %ld allocations, each failed once: %ld clean errors\n", total, errors);
}

static void test_submit(void **state)
{
	(void)state;
	char err[BASE_ERR_LEN] = "";
	long base = nlive;
	struct q_db *q = open_db();
	arm(0);
	assert_int_equal(submit3(q, err), 0);
	long total = alloc_count;
	q_close(q);
	assert_true(total > 0);
	long errors = 0;
	for (long n = 1; n <= total; n++) {
		q = open_db();
		int64_t before = count_all(q);
		err[0] = '\0';
		arm(n);
		int rc = submit3(q, err);
		int hit = failed;
		arm(0);
		check_error("submit", n, total, rc, err);
		int64_t after = count_all(q);
		if (rc < 0) {
			errors++;
			if (after != before)
				fail_msg(
				    "submit: allocation %ld failed: %lld runs before, %lld after (not rolled back)", n,
				    (long long)before, (long long)after);
			assert_int_equal(submit3(q, err), 0);
		} else if (after != before + 3) {
			fail_msg("submit: allocation %ld: %lld runs before, %lld after", n, (long long)before,
			         (long long)after);
		}
		q_close(q);
		if (hit && nlive != base)
			fail_msg("submit: allocation %ld of %ld failed: %ld of SQLite's blocks held, %ld before", n,
			         total, nlive, base);
	}
	printf("# submit: %ld allocations, each failed once: %ld clean errors\n", total, errors);
}

static void test_finish(void **state)
{
	(void)state;
	char err[BASE_ERR_LEN] = "";
	char st[32];
	long base = nlive;
	struct q_db *q = open_db();
	int64_t id = claimed_run(q);
	arm(0);
	assert_int_equal(finish(q, id, err), 0);
	long total = alloc_count;
	q_close(q);
	assert_true(total > 0);
	long errors = 0;
	for (long n = 1; n <= total; n++) {
		q = open_db();
		id = claimed_run(q);
		err[0] = '\0';
		arm(n);
		int rc = finish(q, id, err);
		arm(0);
		check_error("finish", n, total, rc, err);
		if (rc < 0) {
			errors++;
			if (strcmp(state_of(q, id, st, sizeof st), "running") != 0)
				fail_msg("finish: allocation %ld failed: the run is %s (not rolled back)", n, st);
			assert_int_equal(finish(q, id, err), 0);
		}
		if (strcmp(state_of(q, id, st, sizeof st), "done") != 0)
			fail_msg("finish: allocation %ld: the run is %s", n, st);
		q_close(q);
		if (nlive != base)
			fail_msg("finish: allocation %ld of %ld failed: %ld of SQLite's blocks held, %ld before", n,
			         total, nlive, base);
	}
	printf("# finish: %ld allocations, each failed once: %ld clean errors\n", total, errors);
}

int main(void)
{
	if (sqlite3_config(SQLITE_CONFIG_MALLOC, &failing) != SQLITE_OK) {
		fprintf(stderr, "sqlite3_config(SQLITE_CONFIG_MALLOC) refused\n");
		return 1;
	}
	/* thousands of databases are opened: on tmpfs where there is one, so
	 * that their fsyncs cost nothing */
	struct stat st;
	strcpy(dir, stat("/dev/shm", &st) == 0 && access("/dev/shm", W_OK) == 0 ? "/dev/shm/test_q_oom.XXXXXX"
	                                                                        : "/tmp/test_q_oom.XXXXXX");
	if (mkdtemp(dir) == NULL)
		return 1;
	snprintf(path, sizeof path, "%s/htatd.db", dir);
	const struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_open),
	    cmocka_unit_test(test_submit),
	    cmocka_unit_test(test_finish),
	};
	int rc = cmocka_run_group_tests(tests, NULL, NULL);
	base_remove_dir(dir);
	return rc;
}
