/*
 * test_oom.c -- core under allocation failure, in the manner of SQLite's
 * malloc fault injection: each operation is run once to count its
 * allocations, then once for every N with the N-th allocation failing.
 * Every such run must end cleanly: either success (the allocation was
 * optional) or a negative SIM_E* code with a message in err, and no byte
 * that core allocated left held (the wrappers keep the set of core's
 * blocks; LeakSanitizer also reports any leak in the sanitizer build).
 *
 * The failing allocator: this binary is linked with -Wl,--wrap for malloc,
 * calloc, realloc, strdup and free (the Makefile), so every such call of core's
 * objects comes here.  The libraries' own allocations (jansson's, whose
 * parser leaks when its own allocations fail, Simbody's, libxml2's) are
 * not failed.
 *
 * The operations: a model file, the HBE presets, a setup, an activity file parsed and checked, a frames file, the
 * OpenSim export, and a whole run (sim_prepare of a standing subject, CMC with fatigue, the summary).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <execinfo.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sim_int.h"

/* --- the failing allocator ------------------------------------------------ */

void *__real_malloc(size_t n);
void *__real_calloc(size_t k, size_t n);
void *__real_realloc(void *p, size_t n);
char *__real_strdup(const char *s);
void __real_free(void *p);
void *__wrap_malloc(size_t n);
void *__wrap_calloc(size_t k, size_t n);
void *__wrap_realloc(void *p, size_t n);
char *__wrap_strdup(const char *s);
void __wrap_free(void *p);

static long alloc_count; /* allocations since arm() */
static long fail_at;     /* the allocation to fail (1-based); 0: none */
static int failed;       /* whether it was failed */

/* The blocks core holds, by address: an open-addressing set (linear
 * probing, tombstones), so that a block core frees that a library
 * allocated (jansson's json_dumps) is told apart. */
#define LIVE_SLOTS (1u << 18)
#define TOMB ((void *)1)
static void *live[LIVE_SLOTS];
static long nlive;

static size_t slot_of(const void *p)
{
	return (size_t)(((uintptr_t)p >> 4) * 0x9e3779b97f4a7c15ULL >> 46) & (LIVE_SLOTS - 1);
}

static void live_add(void *p)
{
	if (p == NULL)
		return;
	for (size_t i = slot_of(p);; i = (i + 1) & (LIVE_SLOTS - 1))
		if (live[i] == NULL || live[i] == TOMB) {
			live[i] = p;
			nlive++;
			return;
		}
}

static void live_remove(void *p)
{
	if (p == NULL)
		return;
	for (size_t i = slot_of(p); live[i] != NULL; i = (i + 1) & (LIVE_SLOTS - 1))
		if (live[i] == p) {
			live[i] = TOMB;
			nlive--;
			return;
		}
}

static int fail_now(void)
{
	alloc_count++;
	if (fail_at > 0 && alloc_count == fail_at) {
		failed = 1;
		if (getenv("HTAT_OOM_TRACE")) { /* where the failed allocation is */
			void *bt[16];
			backtrace_symbols_fd(bt, backtrace(bt, 16), 2);
		}
		return 1;
	}
	return 0;
}

void *__wrap_malloc(size_t n)
{
	void *p = fail_now() ? NULL : __real_malloc(n);
	live_add(p);
	return p;
}

void *__wrap_calloc(size_t k, size_t n)
{
	void *p = fail_now() ? NULL : __real_calloc(k, n);
	live_add(p);
	return p;
}

void *__wrap_realloc(void *p, size_t n)
{
	if (fail_now())
		return NULL;
	void *q = __real_realloc(p, n);
	if (q != NULL || n == 0) {
		live_remove(p);
		live_add(q);
	}
	return q;
}

char *__wrap_strdup(const char *s)
{
	char *p = fail_now() ? NULL : __real_strdup(s);
	live_add(p);
	return p;
}

void __wrap_free(void *p)
{
	live_remove(p);
	__real_free(p);
}

static void arm(long n)
{
	alloc_count = 0;
	fail_at = n;
	failed = 0;
}

/* --- the operations ------------------------------------------------------ */

/* One operation: 0 or a negative SIM_E* code with err set; frees all it made. */
typedef int (*op_fn)(char *err);

static char *slurp(const char *path, size_t *len)
{
	FILE *f = fopen(path, "rb");
	if (f == NULL)
		return NULL;
	static char buf[1 << 20];
	*len = fread(buf, 1, sizeof buf - 1, f);
	fclose(f);
	buf[*len] = '\0';
	return buf;
}

static int op_model(char *err)
{
	struct sim_model *m = sim_model_load(HTAT_MODELS_DIR "/hyoid.json", err);
	if (m == NULL)
		return SIM_EINVAL;
	char *json = sim_model_to_json(m);
	struct sim_model *d = sim_model_dup(m);
	int rc = json && d ? 0 : sim_error(err, SIM_ENOMEM, "out of memory");
	free(json);
	sim_model_free(d);
	sim_model_free(m);
	return rc;
}

static int op_setup(char *err)
{
	struct sim_hbe_preset *p = NULL;
	int n = 0;
	int rc = sim_hbe_presets_load(HTAT_MODELS_DIR "/hbe.json", &p, &n, err);
	if (rc != 0)
		return rc;
	static const char json[] = "{\"sex\": \"female\", \"activity\": \"walk\", \"hbe\": {\"preset\": \"ach-pvs14\"},"
	                           " \"strength_percentile\": 30, \"fatigue\": \"mild\", \"label\": \"x\","
	                           " \"mission\": {\"segments\": [{\"activity\": \"walk\", \"duration_s\": 600},"
	                           " {\"activity\": \"stand\", \"duration_s\": 60, \"hbe\": {\"mass_kg\": 0}}]}}";
	struct sim_setup s;
	char field[SIM_NAME_LEN];
	rc = sim_setup_parse(json, sizeof json - 1, p, n, &s, field, err);
	if (rc == 0) {
		char *c = sim_setup_to_json(&s);
		if (c == NULL)
			rc = sim_error(err, SIM_ENOMEM, "out of memory");
		free(c);
	}
	free(p);
	return rc;
}

static int op_activity(char *err)
{
	size_t len;
	const char *text = slurp(HTAT_MODELS_DIR "/activities/walk.sto", &len);
	if (text == NULL)
		return sim_error(err, SIM_EIO, "cannot read walk.sto");
	struct sim_table *t = sim_sto_parse(text, len, "walk.sto", err);
	if (t == NULL)
		return SIM_EINVAL;
	sim_table_free(t);
	struct sim_coord_range *r = NULL;
	int nr = 0;
	int rc = sim_model_ranges_load(HTAT_MODELS_DIR "/hyoid.json", &r, &nr, err);
	if (rc != 0)
		return rc;
	struct sim_table *out = NULL;
	struct sim_activity_info info;
	rc = sim_activity_check(text, len, r, nr, &out, &info, err);
	sim_table_free(out);
	free(r);
	return rc;
}

static int op_frames(char *err)
{
	char path[512];
	int rc = sim_frames_path(HTAT_MODELS_DIR "/frames", "walk", SIM_FEMALE, path, sizeof path);
	if (rc != 0)
		return sim_error(err, rc, "frames path");
	struct sim_frames *f = NULL;
	struct sim_frames_info info;
	rc = sim_frames_load(path, &f, &info, err);
	if (rc == 0) {
		char *json = sim_frames_to_json(f, &info);
		if (json == NULL)
			rc = sim_error(err, SIM_ENOMEM, "out of memory");
		free(json);
	}
	sim_frames_free(f);
	return rc;
}

static int op_osim(char *err)
{
	struct sim_model *m = sim_model_load(HTAT_MODELS_DIR "/hyoid.json", err);
	if (m == NULL)
		return SIM_EINVAL;
	struct sim_hbe h = {.mass_kg = 2.0, .com_m = {0.04, 0.05, 0}};
	sim_hbe_default_inertia(h.mass_kg, h.inertia_kgm2);
	char *xml = NULL;
	size_t len = 0;
	int rc = sim_osim_write(m, &h, 0.1, &xml, &len, err);
	free(xml);
	sim_model_free(m);
	return rc;
}

static int op_run(char *err)
{
	struct sim_setup s;
	sim_setup_defaults(&s);
	s.sex = SIM_MALE;
	snprintf(s.activity, sizeof s.activity, "stand");
	snprintf(s.hbe_preset, sizeof s.hbe_preset, "none");
	s.strength_percentile = 50;
	s.fatigue = SIM_FATIGUE_MODERATE;
	struct sim_prepared p;
	int rc = sim_prepare(HTAT_MODELS_DIR, &s, NULL, NULL, &p, err);
	if (rc != 0)
		return rc;
	struct sim_cmc_out *o = NULL;
	rc = sim_cmc_run(p.model, &s.hbe, p.activity, p.mf0, NULL, &o, err);
	if (rc == 0) {
		struct sim_summary sum;
		sim_cmc_summary(o, &sum);
	}
	sim_cmc_out_free(o);
	sim_prepared_close(&p);
	return rc;
}

/* --- the driver ---------------------------------------------------------- */

/* Run op once to count its allocations, then with each of them failing. */
static void every_failure(const char *name, op_fn op)
{
	char err[SIM_ERR_LEN] = "";
	arm(0);
	int rc = op(err);
	if (rc != 0)
		fail_msg("%s without a failure: %d %s", name, rc, err);
	long total = alloc_count;
	assert_true(total > 0);
	/* warm: a second clean run, so that one-time allocations (stdio's
	 * buffers, jansson's hash seed) are behind us */
	arm(0);
	assert_int_equal(op(err), 0);
	long errors = 0;
	for (long n = 1; n <= total; n++) {
		long before = nlive;
		err[0] = '\0';
		arm(n);
		rc = op(err);
		int hit = failed;
		arm(0);
		if (!hit)
			fail_msg("%s: allocation %ld of %ld was not reached", name, n, total);
		if (rc > 0 || (rc < 0 && err[0] == '\0'))
			fail_msg("%s: allocation %ld of %ld failed: returned %d with err \"%s\"", name, n, total, rc,
			         err);
		if (rc < 0)
			errors++;
		if (nlive != before)
			fail_msg("%s: allocation %ld of %ld failed: %ld blocks held before, %ld after (a leak)", name,
			         n, total, before, nlive);
	}
	printf("# %s: %ld allocations, each failed once: %ld clean errors, %ld recovered\n", name, total, errors,
	       total - errors);
}

static void test_model(void **state)
{
	(void)state;
	every_failure("model load, JSON, copy", op_model);
}

static void test_setup(void **state)
{
	(void)state;
	every_failure("HBE presets and a mission setup", op_setup);
}

static void test_activity(void **state)
{
	(void)state;
	every_failure("activity parsed and checked", op_activity);
}

static void test_frames(void **state)
{
	(void)state;
	every_failure("frames file", op_frames);
}

static void test_osim(void **state)
{
	(void)state;
	every_failure("OpenSim export", op_osim);
}

static void test_run(void **state)
{
	(void)state;
	every_failure("a run: prepare, CMC, summary", op_run);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_model),  cmocka_unit_test(test_setup), cmocka_unit_test(test_activity),
	    cmocka_unit_test(test_frames), cmocka_unit_test(test_osim),  cmocka_unit_test(test_run),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
