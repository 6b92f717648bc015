/*
 * test_sto.c -- unit tests of core/sto.c: the OpenSim .sto/.mot reader and
 * writer and the .trc marker reader.
 *
 * Covers the exact round trip at %.10g (a second write is byte-identical),
 * the atomic write (no temporary file left behind), the hand-written
 * fixtures tests/core/data/sto_* (CRLF line ends, a .trc with missing
 * marker cells), every kind of malformed input with its error code and a
 * message naming file:line:column, the 256 MiB cap, and a deterministic
 * mutation run that must never crash.  The real OpenSim files in
 * ../shared/data/kinematics (relative to the repository root, the runner's
 * working directory) are read when present; otherwise those tests are
 * reported as TAP skips ("ok N - name # SKIP reason"), as test_osim.c does.
 * Writes only under a fresh directory in /tmp.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "sim_int.h"
#include "skip.h"

#define KIN "../shared/data/kinematics/"
#define WALK_TRC KIN "subject01_walk1.trc"
#define RUN_TRC KIN "subject02_running.trc"
#define WALK_MOT KIN "subject01_walk1_ik.mot"
#define RUN_MOT KIN "subject02_running_ik.mot"
#define FIX_TRC "tests/core/data/sto_markers.trc"
#define FIX_CRLF "tests/core/data/sto_crlf.mot"

static char *slurp(const char *path, size_t *len)
{
	FILE *f = fopen(path, "rb");
	if (f == NULL)
		fail_msg("cannot open %s: %s (run from the repository root)", path, strerror(errno));
	fseek(f, 0, SEEK_END);
	long n = ftell(f);
	fseek(f, 0, SEEK_SET);
	char *s = malloc((size_t)n + 1);
	assert_non_null(s);
	assert_int_equal(fread(s, 1, (size_t)n, f), (size_t)n);
	s[n] = '\0';
	fclose(f);
	if (len != NULL)
		*len = (size_t)n;
	return s;
}

static void write_file(const char *path, const char *text, size_t len)
{
	FILE *f = fopen(path, "wb");
	assert_non_null(f);
	assert_int_equal(fwrite(text, 1, len, f), len);
	assert_int_equal(fclose(f), 0);
}

static int count_files(const char *dir)
{
	DIR *d = opendir(dir);
	assert_non_null(d);
	struct dirent *e;
	int n = 0;
	while ((e = readdir(d)) != NULL)
		if (strcmp(e->d_name, ".") != 0 && strcmp(e->d_name, "..") != 0)
			n++;
	closedir(d);
	return n;
}

static void rm_dir(const char *dir)
{
	DIR *d = opendir(dir);
	if (d == NULL)
		return;
	struct dirent *e;
	char p[512];
	while ((e = readdir(d)) != NULL)
		if (strcmp(e->d_name, ".") != 0 && strcmp(e->d_name, "..") != 0) {
			snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
			unlink(p);
		}
	closedir(d);
	rmdir(dir);
}

/* ------------------------------------------------------------------------ */
/* tables and the round trip                                                */
/* ------------------------------------------------------------------------ */

static void test_table_basics(void **state)
{
	(void)state;
	const char *labels[] = {"time", "a", "b"};
	struct sim_table *t = sim_table_new(3, 2, labels);
	assert_non_null(t);
	assert_int_equal(t->ncols, 3);
	assert_int_equal(t->nrows, 2);
	assert_int_equal(sim_table_col(t, "b"), 2);
	assert_int_equal(sim_table_col(t, "c"), -1);
	assert_int_equal(sim_table_col(NULL, "a"), -1);
	for (int r = 0; r < 2; r++)
		for (int c = 0; c < 3; c++)
			assert_true(sim_table_get(t, r, c) == 0.0);
	sim_table_free(t);
	assert_null(sim_table_new(-1, 2, labels));
	assert_null(sim_table_new(2, -1, labels));
	assert_null(sim_table_new(1 << 16, 1 << 16, NULL)); /* more than INT_MAX cells */
	sim_table_free(NULL);
}

/* Every value comes back as strtod of its %.10g text, and writing what was
 * read gives the same bytes. */
static void test_round_trip(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN] = "";
	char dir[] = "/tmp/htat-test-sto-XXXXXX";
	assert_non_null(mkdtemp(dir));
	char p1[64], p2[64];
	snprintf(p1, sizeof p1, "%s/a.sto", dir);
	snprintf(p2, sizeof p2, "%s/b.sto", dir);
	const char *labels[] = {"time", "q_one", "x.Y"};
	const double vals[] = {1.0 / 3.0, -0.0, 1e-300, 1e300, 3.141592653589793, 5e-324, 123456789012345.0,
			       -2.5e-7, 0.1, 1e-5, 0.7000000000000001, -1.0 / 7.0};
	const int nv = (int)(sizeof vals / sizeof vals[0]);
	struct sim_table *t = sim_table_new(3, nv, labels);
	assert_non_null(t);
	for (int r = 0; r < nv; r++) {
		t->data[r * 3 + 0] = r * 0.01;
		t->data[r * 3 + 1] = vals[r];
		t->data[r * 3 + 2] = vals[nv - 1 - r] * 2;
	}
	t->in_degrees = 1;
	snprintf(t->name, sizeof t->name, "trip");
	t->header = strdup("activity=trip\nsource_stature_m=1.755\nfree text, with = signs = fine");
	assert_int_equal(sim_sto_write(t, p1, err), 0);
	assert_int_equal(count_files(dir), 1); /* no temporary left */
	struct sim_table *u = sim_sto_read(p1, err);
	if (u == NULL)
		fail_msg("%s", err);
	assert_int_equal(u->ncols, 3);
	assert_int_equal(u->nrows, nv);
	assert_int_equal(u->in_degrees, 1);
	assert_string_equal(u->name, "trip");
	assert_string_equal(u->header, t->header);
	for (int c = 0; c < 3; c++)
		assert_string_equal(u->labels[c], labels[c]);
	for (int r = 0; r < nv; r++)
		for (int c = 0; c < 3; c++) {
			char buf[64];
			snprintf(buf, sizeof buf, "%.10g", sim_table_get(t, r, c));
			double want = strtod(buf, NULL);
			/* exact: the reader must return strtod's correctly rounded value */
			if (memcmp(&want, &u->data[r * 3 + c], sizeof want) != 0)
				fail_msg("row %d col %d: wrote %s, read %.17g", r, c, buf, sim_table_get(u, r, c));
		}
	assert_int_equal(sim_sto_write(u, p2, err), 0);
	size_t l1, l2;
	char *s1 = slurp(p1, &l1), *s2 = slurp(p2, &l2);
	assert_int_equal(l1, l2);
	assert_memory_equal(s1, s2, l1);
	/* the layout: name, version, counts, header, endheader, tab-separated */
	assert_true(strncmp(s1, "trip\nversion=1\nnRows=12\nnColumns=3\ninDegrees=yes\nactivity=trip\n", 62) == 0);
	assert_non_null(strstr(s1, "endheader\ntime\tq_one\tx.Y\n0\t0.3333333333\t"));
	/* over an existing file */
	assert_int_equal(sim_sto_write(u, p1, err), 0);
	assert_int_equal(count_files(dir), 2);
	free(s1);
	free(s2);
	sim_table_free(t);
	sim_table_free(u);
	rm_dir(dir);
}

static void expect_write_error(struct sim_table *t, const char *path, int code, const char *needle)
{
	char err[SIM_ERR_LEN] = "";
	int rc = sim_sto_write(t, path, err);
	if (rc != code || strstr(err, needle) == NULL)
		fail_msg("expected %s with '%s', got %s: %s", sim_errname(code), needle, sim_errname(rc), err);
}

static void test_write_errors(void **state)
{
	(void)state;
	char dir[] = "/tmp/htat-test-sto-XXXXXX";
	assert_non_null(mkdtemp(dir));
	char p[64], bad[96];
	snprintf(p, sizeof p, "%s/w.sto", dir);
	snprintf(bad, sizeof bad, "%s/no/such/dir/w.sto", dir);
	const char *labels[] = {"time", "a"};
	struct sim_table *t = sim_table_new(2, 2, labels);
	t->data[2] = 0.01;
	expect_write_error(t, bad, SIM_EIO, "no/such/dir");
	t->data[3] = NAN;
	expect_write_error(t, p, SIM_EINVAL, "row 1, column 'a'");
	t->data[3] = INFINITY;
	expect_write_error(t, p, SIM_EINVAL, "not a finite number");
	t->data[3] = 1;
	free(t->labels[1]);
	t->labels[1] = strdup("a b");
	expect_write_error(t, p, SIM_EINVAL, "labels[1] 'a b'");
	free(t->labels[1]);
	t->labels[1] = strdup("time");
	expect_write_error(t, p, SIM_EINVAL, "duplicate");
	free(t->labels[1]);
	t->labels[1] = strdup("a");
	free(t->labels[0]);
	t->labels[0] = strdup("t");
	expect_write_error(t, p, SIM_EINVAL, "labels[0] must be 'time'");
	free(t->labels[0]);
	t->labels[0] = strdup("time");
	t->header = strdup("ok=1\nnRows=5");
	expect_write_error(t, p, SIM_EINVAL, "header line 2 'nRows=5'");
	free(t->header);
	t->header = strdup("endheader");
	expect_write_error(t, p, SIM_EINVAL, "header line 1");
	free(t->header);
	t->header = NULL;
	snprintf(t->name, sizeof t->name, "a=b");
	expect_write_error(t, p, SIM_EINVAL, "table name");
	snprintf(t->name, sizeof t->name, "ok");
	char err[SIM_ERR_LEN];
	assert_int_equal(sim_sto_write(t, p, err), 0);
	assert_int_equal(sim_sto_write(t, NULL, err), SIM_EINVAL);
	assert_int_equal(sim_sto_write(NULL, p, err), SIM_EINVAL);
	assert_int_equal(count_files(dir), 1); /* failures left nothing behind */
	sim_table_free(t);
	rm_dir(dir);
}

/* ------------------------------------------------------------------------ */
/* fixtures                                                                 */
/* ------------------------------------------------------------------------ */

static void test_crlf_fixture(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN] = "";
	struct sim_table *t = sim_sto_read(FIX_CRLF, err);
	if (t == NULL)
		fail_msg("%s", err);
	assert_string_equal(t->name, "Coordinates");
	assert_int_equal(t->nrows, 2);
	assert_int_equal(t->ncols, 3);
	assert_int_equal(t->in_degrees, 1);
	/* blank header lines are dropped, CRs removed */
	assert_string_equal(t->header, "Units are S.I. units (second, meters, Newtons, ...)\nAngles are in degrees.");
	assert_string_equal(t->labels[2], "pelvis_tx");
	assert_true(sim_table_get(t, 0, 1) == 4.76281529);
	assert_true(sim_table_get(t, 1, 1) == -1.5e-3);
	assert_true(sim_table_get(t, 1, 2) == 2.0);
	sim_table_free(t);
}

static void test_trc_fixture(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN] = "";
	struct sim_table *t = sim_trc_read(FIX_TRC, err);
	if (t == NULL)
		fail_msg("%s", err);
	assert_int_equal(t->ncols, 7);
	assert_int_equal(t->nrows, 3);
	assert_string_equal(t->labels[0], "time");
	assert_string_equal(t->labels[1], "A.Head.X");
	assert_string_equal(t->labels[6], "B Marker.Z");
	assert_string_equal(t->name, "sto_markers.trc");
	assert_int_equal(t->in_degrees, 0);
	assert_non_null(strstr(t->header, "PathFileType"));
	/* mm -> m; times as written */
	assert_true(fabs(sim_table_get(t, 0, 1) - 1.0) < 1e-15);
	assert_true(fabs(sim_table_get(t, 0, 2) - 2.0005) < 1e-15);
	assert_true(fabs(sim_table_get(t, 2, 3) + 0.00375) < 1e-15);
	assert_true(sim_table_get(t, 1, 0) == 0.01);
	/* missing cells are NaN, present ones are not */
	assert_true(isnan(sim_table_get(t, 1, 4)) && isnan(sim_table_get(t, 1, 5)) && isnan(sim_table_get(t, 1, 6)));
	assert_true(isnan(sim_table_get(t, 2, 5)));
	assert_true(fabs(sim_table_get(t, 2, 4) - 0.011) < 1e-15 && fabs(sim_table_get(t, 2, 6) - 0.031) < 1e-15);
	/* a table with NaN cannot be written as .sto */
	free(t->labels[4]), t->labels[4] = strdup("B.X");
	free(t->labels[5]), t->labels[5] = strdup("B.Y");
	free(t->labels[6]), t->labels[6] = strdup("B.Z");
	assert_int_equal(sim_sto_write(t, "/tmp/htat-test-never-written.sto", err), SIM_EINVAL);
	assert_int_equal(access("/tmp/htat-test-never-written.sto", F_OK), -1);
	sim_table_free(t);
}

/* ------------------------------------------------------------------------ */
/* the real OpenSim files                                                   */
/* ------------------------------------------------------------------------ */

static void test_real_mot(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN] = "";
	struct sim_table *w = sim_sto_read(WALK_MOT, err);
	if (w == NULL)
		fail_msg("%s", err);
	/* data/README.md: 211 rows x 24 columns, 0.5-4.0 s, degrees */
	assert_int_equal(w->nrows, 211);
	assert_int_equal(w->ncols, 24);
	assert_int_equal(w->in_degrees, 1);
	assert_string_equal(w->name, "Coordinates");
	assert_true(sim_table_get(w, 0, 0) == 0.5);
	assert_true(sim_table_get(w, w->nrows - 1, 0) == 4.0);
	assert_int_equal(sim_table_col(w, "pelvis_tilt"), 1);
	assert_true(sim_table_get(w, 0, 1) == 4.76281529);
	assert_true(sim_table_col(w, "lumbar_extension") > 0);
	sim_table_free(w);
	struct sim_table *r = sim_sto_read(RUN_MOT, err);
	if (r == NULL)
		fail_msg("%s", err);
	assert_int_equal(r->nrows, 599);
	assert_int_equal(r->ncols, 38);
	assert_true(sim_table_get(r, 0, 0) == 0.0);
	assert_true(fabs(sim_table_get(r, r->nrows - 1, 0) - 9.96666667) < 1e-8);
	assert_true(sim_table_get(r, 0, 1) == -3.88006486);
	sim_table_free(r);
}

static void test_real_trc(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN] = "";
	const char *names[] = {"Top.Head", "R.Temple", "L.Temple", "Sternum", "R.Acromium", "L.Acromium", "V.Sacral",
			       "R.Heel"};
	struct {
		const char *path;
		int rows;
		double t1;
	} files[] = {{WALK_TRC, 151, 2.5}, {RUN_TRC, 600, 9.983}};
	for (int f = 0; f < 2; f++) {
		struct sim_table *t = sim_trc_read(files[f].path, err);
		if (t == NULL)
			fail_msg("%s", err);
		/* 41 markers x 3 + time */
		assert_int_equal(t->ncols, 1 + 41 * 3);
		assert_int_equal(t->nrows, files[f].rows);
		assert_true(sim_table_get(t, t->nrows - 1, 0) == files[f].t1);
		for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
			char l[64];
			snprintf(l, sizeof l, "%s.Y", names[k]);
			int c = sim_table_col(t, l);
			if (c < 0)
				fail_msg("%s: no column %s", files[f].path, l);
			/* Y up, metres: every height between the floor and 2 m */
			for (int i = 0; i < t->nrows; i++)
				assert_true(sim_table_get(t, i, c) > 0.0 && sim_table_get(t, i, c) < 2.0);
		}
		sim_table_free(t);
	}
	/* one value checked against the text: walk frame 1, R.ASIS X = 617.247620 mm */
	struct sim_table *t = sim_trc_read(WALK_TRC, err);
	assert_true(fabs(sim_table_get(t, 0, sim_table_col(t, "R.ASIS.X")) - 0.61724762) < 1e-15);
	sim_table_free(t);
}

/* ------------------------------------------------------------------------ */
/* malformed input                                                          */
/* ------------------------------------------------------------------------ */

#define HDR "t\nversion=1\nnRows=2\nnColumns=2\ninDegrees=no\nendheader\ntime\tq\n"

struct bad_case {
	const char *what;
	const char *text;
	int code;
	const char *needle; /* must appear in the message */
};

static const struct bad_case bad_sto[] = {
	{"empty", "", SIM_EPARSE, "no 'endheader'"},
	{"no endheader", "t\nversion=1\ntime\tq\n0\t1\n", SIM_EPARSE, "no 'endheader'"},
	{"no labels", "t\nendheader\n\n  \n", SIM_EPARSE, "no column labels"},
	{"first label", "t\nendheader\nt\tq\n0\t1\n", SIM_EPARSE, "x.sto:3:1: the first column must be 'time'"},
	{"duplicate label", "t\nendheader\ntime\tq\tq\n", SIM_EPARSE, "x.sto:3:8: duplicate column label 'q'"},
	{"empty label", "t\nendheader\ntime\t\tq\n", SIM_EPARSE, "x.sto:3:6: empty column label"},
	{"nan", HDR "0\t1\n0.01\tnan\n", SIM_EPARSE, "x.sto:9:6: column 2: NaN or Inf is not allowed 'nan'"},
	{"NaN(123)", HDR "0\tNaN(123)\n0.01\t1\n", SIM_EPARSE, "x.sto:8:3: column 2: NaN or Inf"},
	{"inf", HDR "0\t1\n-Infinity\t2\n", SIM_EPARSE, "x.sto:9:1: column 1: NaN or Inf"},
	{"INF", HDR "0\t+INF\n0.01\t2\n", SIM_EPARSE, "x.sto:8:3: column 2: NaN or Inf"},
	{"overflow", HDR "0\t1e999\n0.01\t2\n", SIM_EPARSE, "x.sto:8:3: column 2: number out of range '1e999'"},
	{"hex", HDR "0\t0x1p3\n0.01\t2\n", SIM_EPARSE, "x.sto:8:3: column 2: not a number '0x1p3'"},
	{"comma", HDR "0\t1,5\n0.01\t2\n", SIM_EPARSE, "x.sto:8:3: column 2: not a number '1,5'"},
	{"bare sign", HDR "0\t-\n0.01\t2\n", SIM_EPARSE, "x.sto:8:3"},
	{"bare exponent", HDR "0\t1e\n0.01\t2\n", SIM_EPARSE, "x.sto:8:3"},
	{"two points", HDR "0\t1.2.3\n0.01\t2\n", SIM_EPARSE, "x.sto:8:3"},
	{"word", HDR "0\tabc\n0.01\t2\n", SIM_EPARSE, "x.sto:8:3"},
	{"too few values", HDR "0\t1\n0.01\n", SIM_EPARSE, "x.sto:9:5: 1 values, the label line has 2"},
	{"too many values", HDR "0\t1\t2\n0.01\t2\n", SIM_EPARSE, "x.sto:8:5: more than the 2 values"},
	{"more rows than nRows", HDR "0\t1\n0.01\t2\n0.02\t3\n", SIM_EPARSE, "x.sto:10:1: more data rows than nRows=2"},
	{"fewer rows than nRows", HDR "0\t1\n", SIM_EPARSE, "nRows=2 but 1 data rows"},
	{"nColumns", "t\nnColumns=3\nendheader\ntime\tq\n0\t1\n", SIM_EPARSE, "x.sto:4: nColumns=3 but the label line has 2"},
	{"nRows text", "t\nnRows=two\nendheader\ntime\tq\n", SIM_EPARSE, "x.sto:2:1: nRows"},
	{"nRows negative", "t\nnRows=-1\nendheader\ntime\tq\n", SIM_EPARSE, "x.sto:2:1: nRows"},
	{"nRows huge", "t\nnRows=99999999999\nendheader\ntime\tq\n", SIM_EPARSE, "x.sto:2:1: nRows"},
	{"nRows twice", "t\nnRows=1\nnRows=1\nendheader\ntime\tq\n0\t1\n", SIM_EPARSE, "x.sto:3:1: nRows"},
	{"nColumns zero", "t\nnColumns=0\nendheader\ntime\n", SIM_EPARSE, "x.sto:2:1: nColumns"},
	{"inDegrees", "t\ninDegrees=maybe\nendheader\ntime\tq\n", SIM_EPARSE, "x.sto:2:1: inDegrees"},
	{"version", "t\nversion=7\nendheader\ntime\tq\n", SIM_EPARSE, "x.sto:2:1: version"},
	{"NUL byte", "t\nendheader\ntime\tq\n0\t1\0\n", SIM_EPARSE, "x.sto:4:4: NUL byte"},
};

static void test_malformed_sto(void **state)
{
	(void)state;
	for (size_t i = 0; i < sizeof bad_sto / sizeof bad_sto[0]; i++) {
		const struct bad_case *c = &bad_sto[i];
		char err[SIM_ERR_LEN] = "";
		size_t len = strlen(c->text);
		if (strcmp(c->what, "NUL byte") == 0)
			len = strlen(c->text) + 2; /* the text goes on past the NUL */
		errno = 0;
		struct sim_table *t = sim_sto_parse(c->text, len, "x.sto", err);
		if (t != NULL) {
			sim_table_free(t);
			fail_msg("%s: accepted", c->what);
		}
		if (errno != -c->code || strstr(err, c->needle) == NULL)
			fail_msg("%s: expected %s with '%s', got errno %d: %s", c->what, sim_errname(c->code), c->needle,
				 errno, err);
	}
	/* a name for messages when none is given; NULL text */
	char err[SIM_ERR_LEN] = "";
	assert_null(sim_sto_parse("x", 1, NULL, err));
	assert_non_null(strstr(err, "<input>"));
	assert_null(sim_sto_parse(NULL, 0, "x", err));
	assert_int_equal(errno, -SIM_EINVAL);
}

/* What is accepted: spaces instead of tabs, blank lines, leading points,
 * no counts at all, a header without a name line, OpenSim 4's version=3. */
static void test_accepted_variants(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN] = "";
	const char *text = "version=3\nDataType=double\nendheader\n\n  Time   q  r\n .5  -1.  2e-3\n\n 1E+1 +3 .25 \n\n";
	struct sim_table *t = sim_sto_parse(text, strlen(text), "v.sto", err);
	if (t == NULL)
		fail_msg("%s", err);
	assert_string_equal(t->name, "");
	assert_string_equal(t->header, "DataType=double");
	assert_string_equal(t->labels[0], "time"); /* normalised */
	assert_int_equal(t->nrows, 2);
	assert_true(sim_table_get(t, 0, 0) == 0.5 && sim_table_get(t, 0, 1) == -1.0 && sim_table_get(t, 0, 2) == 2e-3);
	assert_true(sim_table_get(t, 1, 0) == 10.0 && sim_table_get(t, 1, 1) == 3.0 && sim_table_get(t, 1, 2) == 0.25);
	sim_table_free(t);
	/* a long name is cut at 47 bytes, not inside a UTF-8 sequence */
	char name[200];
	memset(name, 'a', 46);
	strcpy(name + 46, "\xc3\xa9xyz\nendheader\ntime\n0\n");
	t = sim_sto_parse(name, strlen(name), "n.sto", err);
	assert_non_null(t);
	assert_int_equal(strlen(t->name), 46);
	sim_table_free(t);
	/* text need not be NUL-terminated: only len bytes are read */
	const char *two = "t\nendheader\ntime\tq\n0\t1\n0.5\t2XXXX";
	t = sim_sto_parse(two, strlen(two) - 4, "l.sto", err);
	if (t == NULL)
		fail_msg("%s", err);
	assert_true(sim_table_get(t, 1, 1) == 2.0);
	sim_table_free(t);
}

static void expect_trc_error(const char *dir, const char *text, int code, const char *needle)
{
	char path[128], err[SIM_ERR_LEN] = "";
	snprintf(path, sizeof path, "%s/bad.trc", dir);
	write_file(path, text, strlen(text));
	errno = 0;
	struct sim_table *t = sim_trc_read(path, err);
	if (t != NULL) {
		sim_table_free(t);
		fail_msg("accepted: %s", text);
	}
	if (errno != -code || strstr(err, needle) == NULL)
		fail_msg("expected %s with '%s', got errno %d: %s", sim_errname(code), needle, errno, err);
}

#define TRC_HEAD                                                                                                   \
	"PathFileType\t4\t(X/Y/Z)\tb.trc\nDataRate\tNumFrames\tNumMarkers\tUnits\n100\t2\t1\tmm\nFrame#\tTime\tM\t\t\n" \
	"\t\tX1\tY1\tZ1\n"

static void test_malformed_trc(void **state)
{
	(void)state;
	char dir[] = "/tmp/htat-test-trc-XXXXXX";
	assert_non_null(mkdtemp(dir));
	/* the good one first, so that the others fail for their own reason */
	char path[128], err[SIM_ERR_LEN];
	snprintf(path, sizeof path, "%s/good.trc", dir);
	const char *good = TRC_HEAD "1\t0\t1\t2\t3\n2\t0.01\t4\t\t6\n";
	write_file(path, good, strlen(good));
	struct sim_table *t = sim_trc_read(path, err);
	if (t == NULL)
		fail_msg("%s", err);
	assert_true(isnan(sim_table_get(t, 1, 2)));
	sim_table_free(t);

	expect_trc_error(dir, "Frame#\tTime\n", SIM_EPARSE, ":1:1: not a .trc file");
	expect_trc_error(dir, "PathFileType\t4\nDataRate\tUnits\n100\tfurlong\n", SIM_EUNSUPPORTED,
			 ":3:5: Units: expected mm, cm or m, got 'furlong'");
	expect_trc_error(dir, "PathFileType\t4\nDataRate\n100\n", SIM_EPARSE, "no Units key");
	expect_trc_error(dir, TRC_HEAD "1\t0\t1\tnan\t3\n2\t0.01\t4\t5\t6\n", SIM_EPARSE,
			 "bad.trc:6:7: M.Y: NaN or Inf is not allowed 'nan'");
	expect_trc_error(dir, TRC_HEAD "1\t0\t1\t2\t3\n2\t\t4\t5\t6\n", SIM_EPARSE, "bad.trc:7:3: Time: not a number");
	expect_trc_error(dir, TRC_HEAD "1\t0\t1\t2\n2\t0.01\t4\t5\t6\n", SIM_EPARSE, "bad.trc:6:8: 4 fields, expected 5");
	expect_trc_error(dir, TRC_HEAD "1\t0\t1\t2\t3\t9\n2\t0.01\t4\t5\t6\n", SIM_EPARSE,
			 "bad.trc:6:11: more than the 5 fields");
	expect_trc_error(dir, TRC_HEAD "1\t0\t1\t2\t3\n", SIM_EPARSE, "NumFrames=2 but 1 data rows");
	expect_trc_error(dir,
			 "PathFileType\t4\nNumMarkers\tUnits\n2\tmm\nFrame#\tTime\tM\t\t\n\t\tX1\tY1\tZ1\n1\t0\t1\t2\t3\n",
			 SIM_EPARSE, "1 marker names, NumMarkers says 2");
	expect_trc_error(dir, "PathFileType\t4\nUnits\nmm\nFrame#\tTime\tM\t\t\tM\t\t\n", SIM_EPARSE,
			 ":4:17: duplicate marker 'M'");
	expect_trc_error(dir, "PathFileType\t4\nUnits\nmm\nFrame#\tTime\tM\t\t\n\t\tX1\tY1\n", SIM_EPARSE,
			 ":5: 2 coordinate labels for 1 markers");
	expect_trc_error(dir, "PathFileType\t4\nUnits\nmm\nTime\tM\n", SIM_EPARSE, ":4:1: expected 'Frame#'");
	snprintf(path, sizeof path, "%s/absent.trc", dir);
	assert_null(sim_trc_read(path, err));
	assert_int_equal(errno, -SIM_EIO);
	assert_non_null(strstr(err, "absent.trc"));
	assert_null(sim_trc_read(dir, err)); /* a directory */
	assert_int_equal(errno, -SIM_EIO);
	rm_dir(dir);
}

/* Files above 256 MiB are refused before they are read (a sparse file). */
static void test_size_cap(void **state)
{
	(void)state;
	char dir[] = "/tmp/htat-test-cap-XXXXXX";
	assert_non_null(mkdtemp(dir));
	char path[128], err[SIM_ERR_LEN] = "";
	snprintf(path, sizeof path, "%s/big.sto", dir);
	int fd = open(path, O_CREAT | O_WRONLY | O_TRUNC, 0600);
	assert_true(fd >= 0);
	assert_int_equal(ftruncate(fd, ((off_t)256 << 20) + 1), 0);
	close(fd);
	assert_null(sim_sto_read(path, err));
	assert_int_equal(errno, -SIM_EINVAL);
	assert_non_null(strstr(err, "256 MiB"));
	assert_null(sim_trc_read(path, err));
	assert_int_equal(errno, -SIM_EINVAL);
	/* the parser checks the length before it looks at the bytes */
	assert_null(sim_sto_parse("x", ((size_t)256 << 20) + 1, "mem", err));
	assert_int_equal(errno, -SIM_EINVAL);
	rm_dir(dir);
}

/* The duplicate checks sort the names (core/sto.c first_dup) where they
 * compared each name with every earlier one (issue 24: 95,000 labels kept
 * htatd's loop 21 s).  The references below are the old pairwise checks,
 * kept here to prove the new ones give the same verdict and message on
 * random label lines (empty labels, "time" in any case, many duplicates),
 * random tables to write, and random .trc marker lines. */
static unsigned long dup_rng = 12345;

static unsigned dup_rand(unsigned n)
{
	dup_rng = dup_rng * 6364136223846793005UL + 1442695040888963407UL;
	return (unsigned)((dup_rng >> 33) % n);
}

static const char *const dup_words[] = {"", "a", "b", "ab", "q", "q1", "time", "Time", "TIME", "x.y"};
#define NWORDS (sizeof dup_words / sizeof dup_words[0])

static bool ci_time(const char *w)
{
	return strlen(w) == 4 && (w[0] | 32) == 't' && (w[1] | 32) == 'i' && (w[2] | 32) == 'm' && (w[3] | 32) == 'e';
}

/* The old sto_labels on fields f[0..n) joined by sep at 1-based columns
 * col[]: the message it gave ("" when the labels are good). */
static void ref_sto_labels(const char *const *f, const int *col, int n, bool tabs, char *msg, size_t len)
{
	const char *stored[64];
	msg[0] = '\0';
	for (int j = 0; j < n; j++) {
		if (f[j][0] == '\0') {
			snprintf(msg, len, "x.sto:3:%d: empty column label (column %d)", col[j], j + 1);
			return;
		}
		for (int i = 0; i < j; i++)
			if (strcmp(stored[i], f[j]) == 0) {
				snprintf(msg, len, "x.sto:3:%d: duplicate column label '%s'", col[j], f[j]);
				return;
			}
		if (j == 0 && !ci_time(f[j])) {
			snprintf(msg, len, "x.sto:3:%d: the first column must be 'time', got '%s'", col[j], f[j]);
			return;
		}
		stored[j] = j == 0 ? "time" : f[j];
	}
	(void)tabs;
}

static void test_dup_labels_as_before(void **state)
{
	(void)state;
	for (int it = 0; it < 20000; it++) {
		bool tabs = dup_rand(4) != 0;
		int n = 1 + (int)dup_rand(12);
		const char *f[64];
		int col[64];
		char text[1024], msg[256], err[SIM_ERR_LEN] = "";
		int pos = snprintf(text, sizeof text, "t\nendheader\n");
		int lstart = pos;
		for (int j = 0; j < n; j++) {
			const char *w = dup_words[dup_rand(NWORDS)];
			if (w[0] == '\0' && (!tabs || j == 0 || j == n - 1))
				w = "a"; /* no empty token; the line is trimmed of its outer tabs */
			if (j == 0 && dup_rand(3) != 0)
				w = dup_words[6 + dup_rand(3)];
			f[j] = w;
			if (j > 0)
				text[pos++] = tabs ? '\t' : ' ';
			col[j] = pos - lstart + 1;
			pos += snprintf(text + pos, sizeof text - (size_t)pos, "%s", w);
		}
		text[pos++] = '\n';
		text[pos] = '\0';
		ref_sto_labels(f, col, n, tabs, msg, sizeof msg);
		struct sim_table *t = sim_sto_parse(text, (size_t)pos, "x.sto", err);
		if (msg[0] == '\0') {
			if (t == NULL)
				fail_msg("case %d: refused '%s': %s", it, text, err);
			sim_table_free(t);
		} else {
			if (t != NULL)
				fail_msg("case %d: accepted '%s', expected %s", it, text, msg);
			if (strstr(err, msg) == NULL)
				fail_msg("case %d '%s': expected '%s', got '%s'", it, text, msg, err);
		}
	}
	/* the writer: the first blank label, unless a duplicate comes before it */
	for (int it = 0; it < 5000; it++) {
		int n = 1 + (int)dup_rand(10);
		const char *l[16];
		char msg[256] = "", err[SIM_ERR_LEN] = "";
		for (int j = 0; j < n; j++)
			l[j] = j == 0 && dup_rand(4) != 0 ? "time" : dup_words[dup_rand(NWORDS)];
		for (int j = 0; j < n && msg[0] == '\0'; j++) {
			if (l[j][0] == '\0') {
				snprintf(msg, sizeof msg, "labels[%d] '': empty or contains a blank", j);
				break;
			}
			for (int i = 0; i < j; i++)
				if (strcmp(l[i], l[j]) == 0) {
					snprintf(msg, sizeof msg, "labels[%d] '%s': duplicate", j, l[j]);
					break;
				}
		}
		if (msg[0] == '\0' && strcmp(l[0], "time") != 0)
			snprintf(msg, sizeof msg, "labels[0] must be 'time'");
		if (msg[0] == '\0')
			continue; /* a good table: written elsewhere */
		struct sim_table *t = sim_table_new(n, 1, l);
		assert_non_null(t);
		int rc = sim_sto_write(t, "/nonexistent-htat-dir/x.sto", err);
		sim_table_free(t);
		if (rc != SIM_EINVAL || strstr(err, msg) == NULL)
			fail_msg("write case %d: expected '%s', got %d '%s'", it, msg, rc, err);
	}
	/* .trc marker lines: the first marker named as an earlier one */
	char dir[] = "/tmp/test_sto_dupXXXXXX", path[256];
	assert_non_null(mkdtemp(dir));
	snprintf(path, sizeof path, "%s/m.trc", dir);
	for (int it = 0; it < 300; it++) {
		int n = 1 + (int)dup_rand(6);
		const char *m[16];
		char text[1024], msg[256] = "", err[SIM_ERR_LEN] = "";
		int pos = snprintf(text, sizeof text, "PathFileType\t4\nUnits\nmm\n");
		int lstart = pos;
		pos += snprintf(text + pos, sizeof text - (size_t)pos, "Frame#\tTime");
		for (int j = 0; j < n; j++) {
			m[j] = dup_words[1 + dup_rand(NWORDS - 1)];
			int c = pos - lstart + 2;
			pos += snprintf(text + pos, sizeof text - (size_t)pos, "\t%s\t\t", m[j]);
			for (int i = 0; i < j && msg[0] == '\0'; i++)
				if (strcmp(m[i], m[j]) == 0)
					snprintf(msg, sizeof msg, ":4:%d: duplicate marker '%s'", c, m[j]);
		}
		pos += snprintf(text + pos, sizeof text - (size_t)pos, "\n\t");
		for (int j = 0; j < n; j++)
			pos += snprintf(text + pos, sizeof text - (size_t)pos, "\tX%d\tY%d\tZ%d", j + 1, j + 1, j + 1);
		pos += snprintf(text + pos, sizeof text - (size_t)pos, "\n1\t0");
		for (int j = 0; j < 3 * n; j++)
			pos += snprintf(text + pos, sizeof text - (size_t)pos, "\t%d", j);
		pos += snprintf(text + pos, sizeof text - (size_t)pos, "\n");
		FILE *fp = fopen(path, "w");
		assert_non_null(fp);
		fputs(text, fp);
		fclose(fp);
		struct sim_table *t = sim_trc_read(path, err);
		if (msg[0] == '\0') {
			if (t == NULL)
				fail_msg("trc case %d: refused: %s\n%s", it, err, text);
			sim_table_free(t);
		} else {
			if (t != NULL)
				fail_msg("trc case %d: accepted, expected %s\n%s", it, msg, text);
			if (strstr(err, msg) == NULL)
				fail_msg("trc case %d: expected '%s', got '%s'\n%s", it, msg, err, text);
		}
	}
	unlink(path);
	rmdir(dir);
}

/* 95,000 distinct labels and 60,000 with the last two equal: each checked
 * in well under a second (the pairwise check took 21 s and 13.5 s). */
static void test_many_labels_fast(void **state)
{
	(void)state;
	for (int pass = 0; pass < 2; pass++) {
		int n = pass == 0 ? 95000 : 60000;
		size_t cap = (size_t)n * 12 + 64;
		char *text = malloc(cap);
		assert_non_null(text);
		size_t pos = (size_t)snprintf(text, cap, "t\nendheader\ntime");
		for (int j = 1; j < n; j++)
			pos += (size_t)snprintf(text + pos, cap - pos, "\tc%d", pass == 1 && j == n - 1 ? j - 1 : j);
		text[pos++] = '\n';
		text[pos] = '\0';
		struct timespec a, b;
		char err[SIM_ERR_LEN] = "";
		clock_gettime(CLOCK_MONOTONIC, &a);
		struct sim_table *t = sim_sto_parse(text, pos, "x.sto", err);
		clock_gettime(CLOCK_MONOTONIC, &b);
		double s = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
		if (pass == 0) {
			assert_non_null(t);
			assert_int_equal(t->ncols, n);
			sim_table_free(t);
		} else {
			assert_null(t);
			char want[64];
			snprintf(want, sizeof want, "duplicate column label 'c%d'", n - 2);
			assert_non_null(strstr(err, want));
		}
		if (s > 1.0)
			fail_msg("%d labels took %.2f s", n, s);
		free(text);
	}
}

/* A deterministic mutation run over a valid file: every result is a table
 * or NULL with a SIM_E* errno, never a crash (run under the sanitizers by
 * make SANITIZE=address,undefined test). */
static void test_mutations(void **state)
{
	(void)state;
	const char *base = "walk\nversion=1\nnRows=3\nnColumns=3\ninDegrees=no\nactivity=walk\nendheader\n"
			   "time\ttorso_rz\tpitch2\n0\t-0.1\t0.2\n0.01\t-1.5e-2\t.25\n0.02\t3\t4e1\n";
	const char alphabet[] = "\t\n\r =.-+e0123456789nNaIiXx\0";
	size_t n = strlen(base);
	char *buf = malloc(n + 64);
	uint32_t s = 12345;
	int ok = 0, rejected = 0;
	for (int iter = 0; iter < 20000; iter++) {
		memcpy(buf, base, n);
		size_t len = n;
		int edits = 1 + (int)((s = s * 1103515245u + 12345u) >> 16) % 4;
		for (int e = 0; e < edits; e++) {
			s = s * 1103515245u + 12345u;
			size_t pos = (s >> 8) % len;
			s = s * 1103515245u + 12345u;
			char ch = alphabet[(s >> 16) % (sizeof alphabet)];
			switch ((s >> 4) % 3) {
			case 0: /* replace */
				buf[pos] = ch;
				break;
			case 1: /* insert */
				memmove(buf + pos + 1, buf + pos, len - pos);
				buf[pos] = ch;
				len++;
				break;
			default: /* delete */
				memmove(buf + pos, buf + pos + 1, len - pos - 1);
				len--;
			}
			if (len < 2 || len > n + 32)
				break;
		}
		char err[SIM_ERR_LEN];
		struct sim_table *t = sim_sto_parse(buf, len, "m.sto", err);
		if (t != NULL) {
			ok++;
			for (int r = 0; r < t->nrows; r++)
				for (int c = 0; c < t->ncols; c++)
					assert_true(isfinite(sim_table_get(t, r, c)));
			sim_table_free(t);
		} else {
			rejected++;
			assert_true(errno == -SIM_EPARSE || errno == -SIM_EINVAL);
			assert_true(strncmp(err, "m.sto:", 6) == 0);
		}
	}
	free(buf);
	/* both outcomes occur, so the run exercised the parser */
	assert_true(ok > 100 && rejected > 100);
}

int main(void)
{
	struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_table_basics),
	    cmocka_unit_test(test_round_trip),
	    cmocka_unit_test(test_write_errors),
	    cmocka_unit_test(test_crlf_fixture),
	    cmocka_unit_test(test_trc_fixture),
	    cmocka_unit_test(test_malformed_sto),
	    cmocka_unit_test(test_accepted_variants),
	    cmocka_unit_test(test_malformed_trc),
	    cmocka_unit_test(test_size_cap),
	    cmocka_unit_test(test_mutations),
	    cmocka_unit_test(test_dup_labels_as_before),
	    cmocka_unit_test(test_many_labels_fast),
	    cmocka_unit_test(test_real_mot),
	    cmocka_unit_test(test_real_trc),
	};
	const size_t nt = sizeof tests / sizeof tests[0];
	if (access(WALK_MOT, R_OK) != 0 || access(RUN_MOT, R_OK) != 0) {
		tap_skip(tests, nt, test_real_mot, "%s not found", KIN);
	}
	if (access(WALK_TRC, R_OK) != 0 || access(RUN_TRC, R_OK) != 0) {
		tap_skip(tests, nt, test_real_trc, "%s not found", KIN);
	}
	return cmocka_run_group_tests(tests, NULL, NULL);
}
