/*
 * test_series_bin.c -- out/series.bin, the binary series that htat-sim run
 * --series-bin writes and htatd imports (daemon/exec/ex_outcome.c,
 * ex_series_bin_parse/_load): a good file read back exactly; malformed
 * files (every truncation, wrong magic or version, counts beyond the
 * limits, lengths that overflow or run past the table, bad names, padding,
 * trailing bytes, NaN and Inf, and every single-byte change of the header)
 * refused with a message, never a crash; through ex_outcome_read a bad
 * series.bin is a "bad_results" outcome naming it, and a run without one
 * falls back to series.csv.  Then the hand-written fast path proven against
 * the slow one: for real runs of walk, run, prone and a mission (HTAT_SIM),
 * the series read from series.bin and from series.csv have the same
 * channels, units and rows, and every series.bin value printed as
 * series.csv prints it (%.6f for time, %.9g for the rest) is the CSV's
 * value bit for bit; series.bin keeps the doubles unrounded.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "slurp.h"
#include "summary_ok.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "ex.h"
#include "q.h"
#include "skip.h"

struct fx {
	char root[256];
};

static int group_setup(void **state)
{
	struct fx *fx = calloc(1, sizeof *fx);
	if (fx == NULL)
		return -1;
	const char *tmp = getenv("TMPDIR");
	snprintf(fx->root, sizeof fx->root, "%s/test_series_bin.XXXXXX", tmp && *tmp ? tmp : "/tmp");
	if (mkdtemp(fx->root) == NULL)
		return -1;
	*state = fx;
	return 0;
}

static int group_teardown(void **state)
{
	struct fx *fx = *state;
	int rc = base_remove_dir(fx->root);
	free(fx);
	return rc;
}

/* A series.bin built here, independently of htat-sim's writer. */
struct bin {
	unsigned char b[4096];
	size_t len;
};

static void le(struct bin *o, uint64_t u, int n)
{
	for (int i = 0; i < n; i++)
		o->b[o->len++] = (unsigned char)(u >> (8 * i));
}

/* A file of the channels names/units (n of them) and rows x n values
 * v[c * rows + r]. */
static void build(struct bin *o, int n, const char *const *names, const char *const *units, int rows,
		  const double *v)
{
	o->len = 0;
	memcpy(o->b, "HTATSBIN", 8);
	o->len = 8;
	le(o, 1, 4);
	le(o, (uint64_t)n, 4);
	le(o, (uint64_t)rows, 4);
	size_t off = 24;
	for (int c = 0; c < n; c++)
		off += 3 + strlen(names[c]) + strlen(units[c]);
	off = (off + 7) / 8 * 8;
	le(o, off, 4);
	for (int c = 0; c < n; c++) {
		le(o, strlen(names[c]), 2);
		memcpy(o->b + o->len, names[c], strlen(names[c]));
		o->len += strlen(names[c]);
		le(o, strlen(units[c]), 1);
		memcpy(o->b + o->len, units[c], strlen(units[c]));
		o->len += strlen(units[c]);
	}
	while (o->len < off)
		o->b[o->len++] = 0;
	for (int i = 0; i < n * rows; i++) {
		uint64_t u;
		memcpy(&u, &v[i], 8);
		le(o, u, 8);
	}
	assert_true(o->len < sizeof o->b);
}

static const char *const NAMES[] = {"time_s", "neck_rad", "c7_Fx_ground_N", "m_activation"};
static const char *const UNITS[] = {"s", "rad", "N", "1"};
static const double VALUES[] = {0, 0.01, 0.02, 0.1, -0.2, 0.3, 1e300, -0.0, 5e-324, 0.125, 0.5, 1};

/* The good file: 4 channels of 3 rows. */
static void good(struct bin *o)
{
	build(o, 4, NAMES, UNITS, 3, VALUES);
}

/* o refused with -EINVAL, no series and a message containing what. */
static void refused(const struct bin *o, const char *what)
{
	char err[BASE_ERR_LEN] = "";
	struct q_series *s = (struct q_series *)1;
	int rc = ex_series_bin_parse(o->b, o->len, &s, err);
	if (rc != -EINVAL || (what && strstr(err, what) == NULL))
		fail_msg("expected -EINVAL with '%s', got %d: '%s'", what ? what : "", rc, err);
	assert_null(s);
	assert_true(strlen(err) > 0);
}

static void test_good(void **state)
{
	(void)state;
	struct bin o;
	good(&o);
	char err[BASE_ERR_LEN] = "";
	struct q_series *s = NULL;
	int rc = ex_series_bin_parse(o.b, o.len, &s, err);
	if (rc != 0)
		fail_msg("%s", err);
	assert_int_equal(s->nchannels, 4);
	assert_int_equal(s->nrows, 3);
	for (int c = 0; c < 4; c++) {
		assert_string_equal(s->ch[c].name, NAMES[c]);
		assert_string_equal(s->ch[c].unit, UNITS[c]);
		assert_memory_equal(s->ch[c].values, VALUES + 3 * c, 3 * sizeof(double)); /* bit for bit */
	}
	q_series_free(s);
	/* no rows, and an empty unit */
	static const char *const u2[] = {"s", ""};
	build(&o, 2, NAMES, u2, 0, VALUES);
	assert_int_equal(ex_series_bin_parse(o.b, o.len, &s, err), 0);
	assert_int_equal(s->nrows, 0);
	assert_string_equal(s->ch[1].unit, "");
	q_series_free(s);
}

/* Every prefix of a good file, and one byte more. */
static void test_truncated(void **state)
{
	(void)state;
	struct bin o, t;
	good(&o);
	for (size_t n = 0; n < o.len; n++) {
		memcpy(t.b, o.b, n);
		t.len = n;
		refused(&t, NULL);
	}
	refused(&(struct bin){.len = 0}, "shorter than its header");
	t = o;
	t.b[t.len++] = 0;
	refused(&t, "bytes of values");
}

/* Put the n-byte little-endian u at offset at of a copy of the good file. */
static struct bin patched(size_t at, uint64_t u, int n)
{
	struct bin o;
	good(&o);
	for (int i = 0; i < n; i++)
		o.b[at + (size_t)i] = (unsigned char)(u >> (8 * i));
	return o;
}

static void test_header(void **state)
{
	(void)state;
	struct bin o = patched(0, 'X', 1);
	refused(&o, "magic");
	o = patched(8, 2, 4);
	refused(&o, "version 2");
	o = patched(12, 0, 4);
	refused(&o, "0 channels");
	o = patched(12, 65537, 4);
	refused(&o, "65537 channels");
	o = patched(12, UINT32_MAX, 4);
	refused(&o, "channels");
	o = patched(16, UINT32_MAX, 4); /* rows x channels x 8 would overflow 32 bits */
	refused(&o, "rows");
	o = patched(16, (uint64_t)1 << 27, 4); /* 4 x 2^27 x 8 = 2^32: wraps to 0 in 32 bits */
	refused(&o, "bytes of values");
	o = patched(16, 4, 4); /* a row more than there is */
	refused(&o, "bytes of values");
	o = patched(20, 20, 4);
	refused(&o, "data offset");
	o = patched(20, 81, 4);
	refused(&o, "data offset");
	o = patched(20, UINT32_MAX - 7, 4);
	refused(&o, "data offset");
}

static void test_channels(void **state)
{
	(void)state;
	struct bin o = patched(24, 0, 2); /* time_s's name length 0 */
	refused(&o, "channel 0: name length 0");
	o = patched(24, 60000, 2);
	refused(&o, "name length 60000");
	o = patched(24, 200, 2); /* within the limit, past the table */
	refused(&o, "name length 200");
	o = patched(24 + 2 + 6, 33, 1);
	refused(&o, "unit length 33");
	o = patched(24 + 10 + 14 + 18 + 2 + 12, 8, 1); /* the last channel's: past the table */
	refused(&o, "channel 3: unit length 8");
	o = patched(24 + 2, 'T', 1);
	refused(&o, "not time_s");
	size_t neck = 24 + 3 + 6 + 1 + 2; /* the first byte of "neck_rad" */
	static const unsigned char bad[] = {',', '\n', '\r', 0, 0x7f, 0xff, 0xc0, 0x80};
	for (size_t i = 0; i < sizeof bad; i++) {
		o = patched(neck, bad[i], 1);
		refused(&o, "channel 1: the name or unit is not text");
	}
	/* padding: not zero; 8 bytes or more */
	struct bin g;
	good(&g);
	size_t off = g.b[20] | (size_t)g.b[21] << 8;
	o = patched(off - 1, 1, 1);
	refused(&o, "padding");
	struct bin w;
	good(&w);
	memmove(w.b + off + 8, w.b + off, w.len - off);
	memset(w.b + off, 0, 8);
	w.len += 8;
	w.b[20] = (unsigned char)(off + 8);
	refused(&w, "at most 7");
}

static void test_values(void **state)
{
	(void)state;
	double v[12];
	static const double nonfinite[] = {NAN, INFINITY, -INFINITY};
	for (int k = 0; k < 3; k++) {
		memcpy(v, VALUES, sizeof v);
		v[7] = nonfinite[k]; /* channel 2 (c7_Fx_ground_N), row 2 */
		struct bin o;
		build(&o, 4, NAMES, UNITS, 3, v);
		refused(&o, "row 2, channel 2 (c7_Fx_ground_N): not a finite number");
	}
}

/* Every byte of the header and the channel table changed to every value:
 * read or refused, never a crash or a series of another shape. */
static void test_every_byte(void **state)
{
	(void)state;
	struct bin o;
	good(&o);
	size_t off = o.b[20];
	for (size_t at = 0; at < off; at++)
		for (int x = 0; x < 256; x++) {
			struct bin t = o;
			t.b[at] = (unsigned char)x;
			char err[BASE_ERR_LEN] = "";
			struct q_series *s = NULL;
			int rc = ex_series_bin_parse(t.b, t.len, &s, err);
			if (rc == 0) {
				assert_int_equal(s->nchannels, 4);
				assert_int_equal(s->nrows, 3);
				q_series_free(s);
			} else {
				assert_int_equal(rc, -EINVAL);
				assert_null(s);
			}
		}
}

/* path gets text (len bytes). */
static void put(const char *path, const void *text, size_t len)
{
	FILE *f = fopen(path, "wb");
	assert_non_null(f);
	assert_int_equal(fwrite(text, 1, len, f), len);
	assert_int_equal(fclose(f), 0);
}

/* Through the outcome: a malformed series.bin is bad_results naming it
 * (series.csv beside it is not taken instead); without series.bin the
 * series comes from series.csv; a missing file is -ENOENT. */
static void test_outcome(void **state)
{
	struct fx *fx = *state;
	char dir[512], p[600], err[BASE_ERR_LEN] = "";
	snprintf(dir, sizeof dir, "%s/run", fx->root);
	snprintf(p, sizeof p, "%s/out", dir);
	assert_int_equal(mkdir(dir, 0700), 0);
	assert_int_equal(mkdir(p, 0700), 0);
	snprintf(p, sizeof p, "%s/out/summary.json", dir);
	summary_put(p, summary_ok(1));
	snprintf(p, sizeof p, "%s/out/series.csv", dir);
	put(p, "time_s,b_N\n0,1\n", 15);
	struct bin o;
	good(&o);
	snprintf(p, sizeof p, "%s/out/series.bin", dir);
	put(p, o.b, o.len - 1);
	json_t *summary = NULL, *error = NULL;
	struct q_series *s = NULL;
	assert_int_equal(ex_outcome_read(dir, 0, &summary, &s, &error), 1);
	assert_null(summary);
	assert_null(s);
	assert_string_equal(json_string_value(json_object_get(error, "reason")), "bad_results");
	const char *m = json_string_value(json_object_get(error, "message"));
	assert_non_null(strstr(m, "out/series.bin"));
	assert_non_null(strstr(m, "bytes of values"));
	json_decref(error);

	put(p, o.b, o.len);
	assert_int_equal(ex_outcome_read(dir, 0, &summary, &s, &error), 0);
	assert_int_equal(s->nchannels, 4); /* series.bin's, not series.csv's 2 */
	json_decref(summary);
	q_series_free(s);

	assert_int_equal(unlink(p), 0);
	assert_int_equal(ex_outcome_read(dir, 0, &summary, &s, &error), 0);
	assert_int_equal(s->nchannels, 2);
	assert_string_equal(s->ch[1].unit, "N");
	json_decref(summary);
	q_series_free(s);

	assert_int_equal(ex_series_bin_load(p, &s, err), -ENOENT);
	assert_null(s);
	assert_non_null(strstr(err, "series.bin"));
}

/* htat-sim run of setup into root/name (with --series-bin when bin). */
static void run_sim(const struct fx *fx, const char *sim, const char *setup, const char *name, int bin, char *out)
{
	char path[600], cmd[2048];
	snprintf(path, sizeof path, "%s/%s.json", fx->root, name);
	put(path, setup, strlen(setup));
	snprintf(out, 600, "%s/%s%s", fx->root, name, bin ? "-bin" : "-csv");
	snprintf(cmd, sizeof cmd, "'%s' run --setup '%s' --out '%s'%s", sim, path, out, bin ? " --series-bin" : "");
	assert_int_equal(system(cmd), 0);
	char f[700];
	struct stat st;
	snprintf(f, sizeof f, "%s/series.%s", out, bin ? "bin" : "csv");
	assert_int_equal(stat(f, &st), 0);
	snprintf(f, sizeof f, "%s/series.%s", out, bin ? "csv" : "bin");
	assert_int_equal(stat(f, &st), -1); /* one or the other */
}

/* The series of one setup through both paths. */
static void same_series(const struct fx *fx, const char *sim, const char *name, const char *setup)
{
	char a[600], b[600], p[700], err[BASE_ERR_LEN] = "";
	run_sim(fx, sim, setup, name, 0, a);
	run_sim(fx, sim, setup, name, 1, b);
	struct q_series *csv = NULL, *bin = NULL;
	snprintf(p, sizeof p, "%s/series.csv", a);
	if (ex_series_load(p, &csv, err) != 0)
		fail_msg("%s", err);
	snprintf(p, sizeof p, "%s/series.bin", b);
	if (ex_series_bin_load(p, &bin, err) != 0)
		fail_msg("%s", err);
	assert_int_equal(bin->nchannels, csv->nchannels);
	assert_int_equal(bin->nrows, csv->nrows);
	assert_true(csv->nchannels > 400 && csv->nrows > 10);
	long unrounded = 0;
	for (int c = 0; c < csv->nchannels; c++) {
		assert_string_equal(bin->ch[c].name, csv->ch[c].name);
		assert_string_equal(bin->ch[c].unit, csv->ch[c].unit);
		for (int r = 0; r < csv->nrows; r++) {
			char t[64];
			double x = bin->ch[c].values[r];
			snprintf(t, sizeof t, c == 0 ? "%.6f" : "%.9g", x);
			double printed = strtod(t, NULL);
			if (memcmp(&printed, &csv->ch[c].values[r], sizeof printed) != 0)
				fail_msg("%s: %s row %d: series.bin %.17g prints as %s, series.csv has %.17g", name,
					 csv->ch[c].name, r + 1, x, t, csv->ch[c].values[r]);
			unrounded += x != csv->ch[c].values[r];
		}
	}
	print_message("# %s: %d channels x %d rows equal; %ld values more precise in series.bin\n", name,
		      csv->nchannels, csv->nrows, unrounded);
	assert_true(unrounded > 0);
	/* the rest of the run is the same */
	char *s1, *s2;
	snprintf(p, sizeof p, "%s/summary.json", a);
	s1 = slurp(p);
	snprintf(p, sizeof p, "%s/summary.json", b);
	s2 = slurp(p);
	assert_non_null(s1);
	assert_non_null(s2);
	assert_string_equal(s1, s2);
	free(s1);
	free(s2);
	q_series_free(csv);
	q_series_free(bin);
}

static void test_real_runs(void **state)
{
	struct fx *fx = *state;
	const char *sim = getenv("HTAT_SIM");
	static const char *const acts[] = {"walk", "run", "prone"};
	for (int i = 0; i < 3; i++) {
		char setup[256];
		snprintf(setup, sizeof setup,
			 "{\"sex\":\"female\",\"activity\":\"%s\",\"hbe\":{\"mass_kg\":2,\"com_m\":[0.04,0.05,0]}}",
			 acts[i]);
		same_series(fx, sim, acts[i], setup);
	}
	same_series(fx, sim, "mission",
		    "{\"sex\":\"male\",\"hbe\":{\"preset\":\"ach-pvs14\"},\"mission\":{\"segments\":["
		    "{\"activity\":\"walk\",\"duration_s\":120},{\"activity\":\"stand\",\"duration_s\":60,"
		    "\"hbe\":{\"mass_kg\":0}}]}}");
}

int main(void)
{
	struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_good),     cmocka_unit_test(test_truncated),  cmocka_unit_test(test_header),
	    cmocka_unit_test(test_channels), cmocka_unit_test(test_values),     cmocka_unit_test(test_every_byte),
	    cmocka_unit_test(test_outcome),  cmocka_unit_test(test_real_runs),
	};
	const char *sim = getenv("HTAT_SIM");
	if (sim == NULL || *sim == '\0' || access(sim, X_OK) != 0)
		tap_skip(tests, sizeof tests / sizeof tests[0], test_real_runs, "HTAT_SIM is not set to an executable");
	return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
