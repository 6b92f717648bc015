/*
 * test_export.c -- unit tests of api/api_export.c: the summary table as
 * CSV and XLSX, and one series as CSV, OpenSim storage and JSON.
 *
 * The runs (q_get's JSON) and series are made by hand here.  CSV output is
 * compared byte for byte and parsed back with a small RFC 4180 reader;
 * .sto is split on tabs and its numbers read back with strtod; the XLSX
 * workbook goes to a fresh directory in /tmp and is read back by a reader
 * that is not libxlsxwriter: tests/api/xlsx_read.py (openpyxl, relative to
 * the repository root, the runner's working directory).  The interpreter
 * is $HTAT_PYTHON, else the first of python3 and /usr/bin/python3 that can
 * import openpyxl; when none can, the read-back tests are reported as TAP
 * skips ("ok N - name # SKIP reason", tests/skip.h: cmocka 1.1's
 * skip() prints "not ok", which tests/run.sh counts as failed).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api_int.h"
#include "metric.h"
#include "skip.h"

#define XLSX_READ "tests/api/xlsx_read.py"
#define NCOLS 60 /* 24 setup columns, 24 metrics, 9 of a mission's, model_version, warnings, submitted_by */

static const char HEADER[] =
	"id,state,batch,label,sex,stature_m,body_mass_kg,activity,hbe_preset,hbe_mass_kg,hbe_com_x_m,hbe_com_y_m,hbe_com_z_m,"
	"hbe_Ixx_kgm2,hbe_Iyy_kgm2,hbe_Izz_kgm2,hbe_Ixy_kgm2,hbe_Ixz_kgm2,hbe_Iyz_kgm2,strength_percentile,fatigue,"
	"created_at,started_at,finished_at,t1c7_impulse_Ns,t1c7_peak_N,t1c7_mean_N,t1c7_compression_peak_N,"
	"t1c7_compression_mean_N,t1c7_shear_peak_N,t1c7_shear_mean_N,duration_s,frames,tracking_rms_deg,"
	"tracking_max_deg,reserve_peak_Nm,net_moment_peak_Nm,hbe_weight_moment_Ncm,extension_effort_peak,"
	"extension_effort_mean,flexion_effort_peak,flexion_effort_mean,extension_strength_Nm,flexion_strength_Nm,"
	"muscle_effort_peak,muscle_effort_peak_muscle,passive_fraction_peak,passive_fraction_peak_muscle,"
	"mission_duration_s,mission_t1c7_impulse_Ns,final_extension_strength_fraction,final_flexion_strength_fraction,"
	"time_to_mild_s,time_to_moderate_s,time_to_severe_s,mission_effort_peak,mission_effort_peak_time_s,model_version,"
	"warnings,submitted_by\r\n";

static const char DONE_RUN[] =
	"{\"id\": 1, \"state\": \"done\", \"setup\": {\"sex\": \"female\", \"activity\": \"walk\", \"hbe\": "
	"{\"preset\": \"ach-pvs14\", \"mass_kg\": 2.0, \"com_m\": [0.04, 0.05, -0.01], \"inertia_kgm2\": "
	"[0.01125, 0.01125, 0.01125, 0.0, 0.0, 0.0]}, \"strength_percentile\": 50.0, \"fatigue\": \"none\", "
	"\"label\": \"\"}, \"label\": \"plain\", \"batch\": 7, \"priority\": 0, \"created_at\": "
	"\"2025-01-02T03:04:05.678Z\", \"started_at\": \"2025-01-02T03:04:06.000Z\", \"finished_at\": "
	"\"2025-01-02T03:04:07.000Z\", \"attempts\": 1, \"max_attempts\": 3, \"progress\": 1.0, \"version\": 5, "
	"\"summary\": {\"t1c7_impulse_Ns\": 353.3133249, \"t1c7_peak_N\": 329.8325668, \"t1c7_mean_N\": 287.2466056, "
	"\"t1c7_compression_peak_N\": 329.7462517, \"t1c7_compression_mean_N\": 286.9389519, \"t1c7_shear_peak_N\": "
	"20.92162893, \"t1c7_shear_mean_N\": 12.62855464, \"duration_s\": 1.23, \"frames\": 124, \"tracking_rms_deg\": "
	"0.01557692174, \"tracking_max_deg\": 0.07288997517, \"reserve_peak_Nm\": 0.000823117407, "
	"\"net_moment_peak_Nm\": 3.156357113, \"hbe_weight_moment_Ncm\": 109.940085, \"extension_effort_peak\": 0.092, "
	"\"extension_effort_mean\": 0.052, \"flexion_effort_peak\": 0.0, \"flexion_effort_mean\": 0.0, "
	"\"extension_strength_Nm\": 21.0, \"flexion_strength_Nm\": 15.0, \"muscle_effort_peak\": 0.192, "
	"\"muscle_effort_peak_muscle\": \"levator_scap_L\", \"passive_fraction_peak\": 0.047, "
	"\"passive_fraction_peak_muscle\": \"scalenus_ant_L\", \"model_version\": "
	"\"5300b18f7ae547b8\", \"warnings\": [\"w1\", \"w2\"]}}";

static const char DONE_ROW[] =
	"1,done,7,plain,female,,,walk,ach-pvs14,2,0.04,0.05,-0.01,0.01125,0.01125,0.01125,0,0,0,50,none,"
	"2025-01-02T03:04:05.678Z,2025-01-02T03:04:06.000Z,2025-01-02T03:04:07.000Z,353.3133249,329.8325668,"
	"287.2466056,329.7462517,286.9389519,20.92162893,12.62855464,1.23,124,0.01557692174,0.07288997517,"
	"0.000823117407,3.156357113,109.940085,0.092,0.052,0,0,21,15,0.192,levator_scap_L,0.047,scalenus_ant_L,"
	",,,,,,,,," /* not a mission */
	"5300b18f7ae547b8,w1; w2,\r\n";

/* A queued run: no preset, no batch, not started. */
static const char QUEUED_RUN[] =
	"{\"id\": 2, \"state\": \"queued\", \"setup\": {\"sex\": \"male\", \"activity\": \"run\", \"hbe\": "
	"{\"mass_kg\": 1.5, \"com_m\": [0.0, 0.1, 0.0], \"inertia_kgm2\": [0.01, 0.02, 0.03, 0.0, 0.0, 0.0]}, "
	"\"strength_percentile\": 5.0, \"fatigue\": \"moderate\", \"label\": \"\"}, \"label\": \"\", \"batch\": null, "
	"\"priority\": 3, \"created_at\": \"2025-01-02T03:05:00.000Z\", \"started_at\": null, \"finished_at\": null, "
	"\"attempts\": 0, \"max_attempts\": 3, \"progress\": 0.0, \"version\": 1}";

static const char QUEUED_ROW[] =
	"2,queued,,,male,,,run,,1.5,0,0.1,0,0.01,0.02,0.03,0,0,0,5,moderate,2025-01-02T03:05:00.000Z"
	",," /* started_at, finished_at */
	",,,,,,,,,,,,,,,,,,,,,,,," /* 24 metrics */
	",,,,,,,,," /* 9 of a mission's */
	",,,\r\n"; /* model_version, warnings, submitted_by */

/* A failed run that (wrongly) carries a summary: its metrics must stay empty. */
static const char FAILED_RUN[] =
	"{\"id\": 3, \"state\": \"failed\", \"setup\": {\"sex\": \"female\", \"activity\": \"walk\", \"hbe\": "
	"{\"mass_kg\": 0.0, \"com_m\": [0.0, 0.0, 0.0], \"inertia_kgm2\": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}, "
	"\"strength_percentile\": 50.0, \"fatigue\": \"none\", \"label\": \"\"}, \"label\": \"x\", \"batch\": 7, "
	"\"created_at\": \"2025-01-02T03:06:00.000Z\", \"started_at\": \"2025-01-02T03:06:01.000Z\", "
	"\"finished_at\": \"2025-01-02T03:06:02.000Z\", \"summary\": {\"t1c7_peak_N\": 1.0, \"model_version\": \"v\"}, "
	"\"error\": {\"reason\": \"exit\", \"message\": \"boom\", \"exit_code\": 1}}";

static json_t *load(const char *text)
{
	json_error_t je;
	json_t *j = json_loads(text, 0, &je);
	if (j == NULL)
		fail_msg("bad JSON in the test: %s at %d:%d", je.text, je.line, je.column);
	return j;
}

/* A run (DONE_RUN) with another id and label. */
static json_t *run_with(json_int_t id, const char *label)
{
	json_t *r = load(DONE_RUN);
	assert_int_equal(json_object_set_new(r, "id", json_integer(id)), 0);
	assert_int_equal(json_object_set_new(r, "label", json_string(label)), 0);
	return r;
}

/* ------------------------------------------------------------------------ */
/* A small RFC 4180 reader: rows of fields (malloc'd strings)                */
/* ------------------------------------------------------------------------ */

struct csv {
	int nrows;
	int nfields[16];
	char *field[16][64];
};

static void csv_free(struct csv *c)
{
	for (int r = 0; r < c->nrows; r++)
		for (int f = 0; f < c->nfields[r]; f++)
			free(c->field[r][f]);
}

/* Parse CRLF-terminated records; fails the test on anything RFC 4180 does not allow. */
static void csv_parse(const char *s, size_t len, struct csv *c)
{
	memset(c, 0, sizeof *c);
	const char *p = s, *end = s + len;
	while (p < end) {
		assert_true(c->nrows < 16);
		int r = c->nrows++;
		for (;;) {
			assert_true(c->nfields[r] < 64);
			char *f = malloc(len + 1);
			size_t n = 0;
			assert_non_null(f);
			if (*p == '"') {
				for (p++;; p++) {
					assert_true(p < end);
					if (*p == '"' && p + 1 < end && p[1] == '"') {
						f[n++] = '"';
						p++;
					} else if (*p == '"') {
						p++;
						break;
					} else {
						f[n++] = *p;
					}
				}
			} else {
				while (p < end && *p != ',' && *p != '\r') {
					assert_true(*p != '"' && *p != '\n');
					f[n++] = *p++;
				}
			}
			f[n] = '\0';
			c->field[r][c->nfields[r]++] = f;
			assert_true(p < end);
			if (*p == ',') {
				p++;
				continue;
			}
			assert_true(p + 1 < end && p[0] == '\r' && p[1] == '\n');
			p += 2;
			break;
		}
	}
}

/* ------------------------------------------------------------------------ */
/* Series                                                                    */
/* ------------------------------------------------------------------------ */

static char *xstrdup(const char *s)
{
	char *d = strdup(s);
	assert_non_null(d);
	return d;
}

/* nch channels (time_s, then "c1_N", "c2_N" ...) of nrows frames, values from f(row, channel). */
static struct q_series *series_new(int nch, int nrows, double (*f)(int, int))
{
	struct q_series *s = calloc(1, sizeof *s);
	assert_non_null(s);
	s->nchannels = nch;
	s->nrows = nrows;
	s->ch = calloc((size_t)nch, sizeof *s->ch);
	assert_non_null(s->ch);
	for (int c = 0; c < nch; c++) {
		char name[32];
		snprintf(name, sizeof name, "c%d_N", c);
		s->ch[c].name = xstrdup(c == 0 ? "time_s" : name);
		s->ch[c].unit = xstrdup(c == 0 ? "s" : "N");
		s->ch[c].values = calloc((size_t)nrows + 1, sizeof(double));
		assert_non_null(s->ch[c].values);
		for (int r = 0; r < nrows; r++)
			s->ch[c].values[r] = f(r, c);
	}
	return s;
}

/* Short decimals: %.10g prints them exactly, so strtod gives the same double. */
static double short_value(int r, int c)
{
	return c == 0 ? r * 0.01 : (r + 1) * 1.25 - c * 0.5;
}

/* Full-precision doubles, for the XLSX read-back. */
static double long_value(int r, int c)
{
	return c == 0 ? r / 3.0 : sin(r * 0.37 + c) * 1000.0 / 7.0 + (c % 3 == 0 ? 1e-9 : 0.0);
}

/* ------------------------------------------------------------------------ */
/* CSV summary                                                               */
/* ------------------------------------------------------------------------ */

static void test_metric_names(void **state)
{
	(void)state;
	static const char *const want[] = {"t1c7_impulse_Ns", "t1c7_peak_N", "t1c7_mean_N",
		"t1c7_compression_peak_N", "t1c7_compression_mean_N", "t1c7_shear_peak_N", "t1c7_shear_mean_N",
		"duration_s", "frames", "tracking_rms_deg", "tracking_max_deg", "reserve_peak_Nm", "net_moment_peak_Nm",
		"hbe_weight_moment_Ncm", "extension_effort_peak", "extension_effort_mean", "flexion_effort_peak",
		"flexion_effort_mean", "extension_strength_Nm", "flexion_strength_Nm", "muscle_effort_peak",
		"muscle_effort_peak_muscle", "passive_fraction_peak", "passive_fraction_peak_muscle", "mission_duration_s",
		"mission_t1c7_impulse_Ns", "final_extension_strength_fraction", "final_flexion_strength_fraction",
		"time_to_mild_s", "time_to_moderate_s", "time_to_severe_s", "mission_effort_peak",
		"mission_effort_peak_time_s"};
	/* the export's metric columns are core/metric.h's table, in its order */
	int n = sim_metric_count();
	assert_int_equal(n, sizeof want / sizeof want[0]);
	for (int i = 0; i < n; i++)
		assert_string_equal(sim_metric_at(i)->name, want[i]);
}

static void test_csv_rows(void **state)
{
	(void)state;
	json_t *runs = json_array();
	json_array_append_new(runs, load(DONE_RUN));
	json_array_append_new(runs, load(QUEUED_RUN));
	json_array_append_new(runs, load(FAILED_RUN));
	size_t len = 0;
	char *csv = api_export_csv(runs, &len);
	assert_non_null(csv);
	assert_int_equal(len, strlen(csv));
	size_t h = strlen(HEADER), d = strlen(DONE_ROW), q = strlen(QUEUED_ROW);
	assert_true(len > h + d + q);
	assert_memory_equal(csv, HEADER, h);
	assert_memory_equal(csv + h, DONE_ROW, d);
	assert_memory_equal(csv + h + d, QUEUED_ROW, q);

	struct csv c;
	csv_parse(csv, len, &c);
	assert_int_equal(c.nrows, 4);
	for (int r = 0; r < 4; r++)
		assert_int_equal(c.nfields[r], NCOLS);
	/* the failed run: setup and times filled, every metric and text column empty */
	assert_string_equal(c.field[3][0], "3");
	assert_string_equal(c.field[3][1], "failed");
	assert_string_equal(c.field[3][3], "x");
	assert_string_equal(c.field[3][23], "2025-01-02T03:06:02.000Z");
	for (int f = 24; f < NCOLS; f++)
		assert_string_equal(c.field[3][f], "");
	/* the queued run: no metrics either */
	for (int f = 24; f < NCOLS; f++)
		assert_string_equal(c.field[2][f], "");
	csv_free(&c);
	free(csv);

	/* no runs, or not an array: the header alone */
	json_t *empty = json_array();
	csv = api_export_csv(empty, &len);
	assert_non_null(csv);
	assert_string_equal(csv, HEADER);
	free(csv);
	csv = api_export_csv(NULL, &len);
	assert_non_null(csv);
	assert_string_equal(csv, HEADER);
	free(csv);
	json_decref(empty);
	json_decref(runs);
}

static void test_csv_quoting(void **state)
{
	(void)state;
	static const char label[] = "a,b \"c\"\nd\r\ne";
	json_t *runs = json_array();
	json_array_append_new(runs, run_with(1, label));
	json_array_append_new(runs, run_with(2, "caf\xc3\xa9 ok"));
	size_t len = 0;
	char *csv = api_export_csv(runs, &len);
	assert_non_null(csv);
	assert_non_null(strstr(csv, ",done,7,\"a,b \"\"c\"\"\nd\r\ne\",female,"));
	assert_non_null(strstr(csv, ",done,7,caf\xc3\xa9 ok,female,"));
	struct csv c;
	csv_parse(csv, len, &c);
	assert_int_equal(c.nrows, 3);
	assert_int_equal(c.nfields[1], NCOLS);
	assert_string_equal(c.field[1][3], label);
	assert_string_equal(c.field[2][3], "caf\xc3\xa9 ok");
	assert_string_equal(c.field[1][NCOLS - 2], "w1; w2");
	csv_free(&c);
	free(csv);
	json_decref(runs);
}

static void test_csv_formula_guard(void **state)
{
	(void)state;
	static const struct {
		const char *label, *field;
	} cases[] = {
		{"=1+2", "'=1+2"},
		{"=HYPERLINK(\"http://x\",\"y\")", "\"'=HYPERLINK(\"\"http://x\"\",\"\"y\"\")\""},
		{"+41", "'+41"},
		{"-2", "'-2"},
		{"@SUM(A1)", "'@SUM(A1)"},
		{"\tx", "'\tx"},
		{"\rx", "\"'\rx\""},
		{"a=b", "a=b"},
		{"'quoted", "'quoted"},
		{"", ""},
	};
	for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
		json_t *runs = json_array();
		json_array_append_new(runs, run_with(1, cases[i].label));
		char *csv = api_export_csv(runs, NULL);
		assert_non_null(csv);
		char want[256];
		snprintf(want, sizeof want, "\r\n1,done,7,%s,female,,,walk,", cases[i].field);
		if (strstr(csv, want) == NULL)
			fail_msg("label %zu: expected the row to start %s; got %s", i, want + 2,
				 strstr(csv, "\r\n") + 2);
		/* numbers are left alone: the negative com_m z stays a number */
		assert_non_null(strstr(csv, ",0.05,-0.01,"));
		free(csv);
		json_decref(runs);
	}
	/* text in the other text columns is guarded too */
	json_t *r = run_with(1, "ok");
	json_object_set_new(json_object_get(r, "setup"), "fatigue", json_string("-high"));
	json_t *runs = json_array();
	json_array_append_new(runs, r);
	char *csv = api_export_csv(runs, NULL);
	assert_non_null(strstr(csv, ",50,'-high,2025-"));
	free(csv);
	json_decref(runs);
}

/* ------------------------------------------------------------------------ */
/* One series                                                                */
/* ------------------------------------------------------------------------ */

static void test_series_csv(void **state)
{
	(void)state;
	struct q_series *s = series_new(3, 3, short_value);
	s->ch[2].values[1] = NAN;
	size_t len = 0;
	char *csv = api_series_csv(s, &len);
	assert_non_null(csv);
	assert_int_equal(len, strlen(csv));
	assert_string_equal(csv, "time_s,c1_N,c2_N\n"
				 "0,0.75,0.25\n"
				 "0.01,2,\n"
				 "0.02,3.25,2.75\n");
	free(csv);
	q_series_free(s);

	struct q_series none = {0, 0, NULL};
	csv = api_series_csv(&none, &len);
	assert_non_null(csv);
	assert_string_equal(csv, "\n");
	free(csv);
	assert_null(api_series_csv(NULL, &len));
}

static void test_series_sto(void **state)
{
	(void)state;
	enum { NCH = 4, NROWS = 5 };
	struct q_series *s = series_new(NCH, NROWS, short_value);
	size_t len = 0;
	char *sto = api_series_sto(s, "walk\tresults", NULL, 0, &len);
	assert_non_null(sto);
	assert_int_equal(len, strlen(sto));
	static const char head[] = "walk results\nversion=1\nnRows=5\nnColumns=4\ninDegrees=no\nendheader\n"
				   "time\tc1_N\tc2_N\tc3_N\n";
	assert_memory_equal(sto, head, strlen(head));
	/* every data line splits on tabs into NCH numbers that read back exactly */
	char *p = sto + strlen(head);
	int rows = 0;
	for (char *line = strtok(p, "\n"); line != NULL; line = strtok(NULL, "\n")) {
		assert_true(rows < NROWS);
		int c = 0;
		char *save = NULL;
		for (char *cell = strtok_r(line, "\t", &save); cell != NULL; cell = strtok_r(NULL, "\t", &save)) {
			assert_true(c < NCH);
			char *end = NULL;
			double v = strtod(cell, &end);
			assert_true(end != cell && *end == '\0');
			if (v != s->ch[c].values[rows])
				fail_msg("row %d column %d: %s, expected %.17g", rows, c, cell, s->ch[c].values[rows]);
			c++;
		}
		assert_int_equal(c, NCH);
		rows++;
	}
	assert_int_equal(rows, NROWS);
	free(sto);

	/* no name: a default first line; non-finite values as strtod reads them */
	s->ch[1].values[0] = NAN;
	s->ch[2].values[0] = -INFINITY;
	sto = api_series_sto(s, NULL, NULL, 0, &len);
	assert_non_null(sto);
	assert_memory_equal(sto, "htat\nversion=1\n", 15);
	assert_non_null(strstr(sto, "\n0\tnan\t-inf\t"));
	free(sto);
	q_series_free(s);
}

/* The series.sto of a run named as its model.osim names the states: each
 * coordinate of each joint the series has, directly or through a linear
 * coupler (value and central-difference speed), each muscle's activation;
 * the rest (a torso coordinate, a muscle without a channel, other
 * channels) left out; XML the reader does not take is refused. */
static void test_osim_states(void **state)
{
	(void)state;
	static const char xml[] =
	    "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<!-- written by a test -->\n"
	    "<OpenSimDocument Version=\"40000\">\n\t<Model name=\"m\">\n"
	    "\t\t<JointSet name=\"jointset\"><objects>\n"
	    "\t\t\t<CustomJoint name=\"j1\"><coordinates><Coordinate name=\"pitch\"><default_value>0</default_value>"
	    "</Coordinate></coordinates></CustomJoint>\n"
	    "\t\t\t<CustomJoint name=\"j&amp;2\"><coordinates><Coordinate name=\"j2_pitch\"/></coordinates>"
	    "</CustomJoint>\n"
	    "\t\t\t<CustomJoint name=\"root\"><coordinates><Coordinate name=\"torso_rz\"/></coordinates></CustomJoint>\n"
	    "\t\t</objects></JointSet>\n"
	    "\t\t<ConstraintSet><objects><CoordinateCouplerConstraint name=\"c\"><coupled_coordinates_function>"
	    "<LinearFunction><coefficients> 0.5 0 </coefficients></LinearFunction></coupled_coordinates_function>"
	    "<independent_coordinate_names>pitch</independent_coordinate_names>"
	    "<dependent_coordinate_name>j2_pitch</dependent_coordinate_name></CoordinateCouplerConstraint>"
	    "</objects></ConstraintSet>\n"
	    "\t\t<ForceSet><objects><Millard2012EquilibriumMuscle name=\"m1\"><ignore_activation_dynamics>false"
	    "</ignore_activation_dynamics></Millard2012EquilibriumMuscle><Thelen2003Muscle name=\"m2\"/>"
	    "<CoordinateActuator name=\"reserve_pitch\"/></objects></ForceSet>\n"
	    "\t</Model>\n</OpenSimDocument>\n";
	struct q_series *s = series_new(4, 4, short_value);
	free(s->ch[1].name);
	free(s->ch[2].name);
	s->ch[1].name = xstrdup("pitch_rad");
	s->ch[2].name = xstrdup("m1_activation");
	for (int r = 0; r < 4; r++) {
		s->ch[0].values[r] = 0.1 * r;
		s->ch[1].values[r] = 0.25 * r;
		s->ch[2].values[r] = 0.5;
	}
	struct api_state_col *cols = NULL;
	int n = 0;
	char err[256] = "";
	if (api_osim_states(xml, sizeof xml - 1, s, &cols, &n, err, sizeof err) != 0)
		fail_msg("api_osim_states: %s", err);
	assert_int_equal(n, 5);
	static const char *const want[] = {"/jointset/j1/pitch/value", "/jointset/j1/pitch/speed",
	                                   "/jointset/j&2/j2_pitch/value", "/jointset/j&2/j2_pitch/speed",
	                                   "/forceset/m1/activation"};
	for (int i = 0; i < 5; i++)
		assert_string_equal(cols[i].path, want[i]);
	assert_true(cols[2].a == 0.5 && cols[2].ch == 1 && cols[4].ch == 2);
	size_t len;
	char *sto = api_series_sto(s, "run", cols, n, &len);
	assert_non_null(sto);
	assert_non_null(strstr(sto, "nColumns=6\ninDegrees=no\nendheader\ntime\t/jointset/j1/pitch/value\t"
	                            "/jointset/j1/pitch/speed\t/jointset/j&2/j2_pitch/value\t"
	                            "/jointset/j&2/j2_pitch/speed\t/forceset/m1/activation\n"));
	/* speeds by central differences, one-sided at the ends: 2.5 rad/s, 1.25 coupled */
	assert_non_null(strstr(sto, "\n0\t0\t2.5\t0\t1.25\t0.5\n0.1\t0.25\t2.5\t0.125\t1.25\t0.5\n"));
	free(sto);
	free(cols);

	static const char *const bad[] = {
	    "<!DOCTYPE x [<!ENTITY e \"x\">]><OpenSimDocument><Model/></OpenSimDocument>",
	    "<OpenSimDocument><Model><JointSet></Model></JointSet></OpenSimDocument>",
	    "<OpenSimDocument><Model name=\"&e;\"/></OpenSimDocument>",
	    "<OpenSimDocument><Model>",
	    "<OpenSimDocument><Other/></OpenSimDocument>",
	    "not xml at all",
	};
	for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
		cols = NULL;
		if (api_osim_states(bad[i], strlen(bad[i]), s, &cols, &n, err, sizeof err) != -1)
			fail_msg("accepted: %s", bad[i]);
		assert_null(cols);
		assert_true(err[0] != '\0');
	}
	q_series_free(s);
}

/* The model reader on hostile models (fuzz_stored's findings): a
 * character reference at the very end of the len bytes it is given (no
 * NUL after them; the bytes sit just before a page that cannot be read, so
 * reading past them is a crash -- strtoul did), references that are not
 * plain digits (strtoul took a sign, spaces, "0x"), and a coupler with a
 * NaN, infinite or huge coefficient (a * x + b would be no number in the
 * states file: such a coupler is no source of the coordinate). */
static void test_osim_states_hostile(void **state)
{
	(void)state;
	struct q_series *s = series_new(3, 4, short_value);
	free(s->ch[1].name);
	s->ch[1].name = xstrdup("pitch_rad");
	char err[256];
	struct api_state_col *cols = NULL;
	int n = 0;

	long pg = sysconf(_SC_PAGESIZE);
	char *map = mmap(NULL, (size_t)(2 * pg), PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
	assert_true(map != MAP_FAILED);
	assert_int_equal(mprotect(map + pg, (size_t)pg, PROT_NONE), 0);
	static const char *const at_end[] = {"<OpenSimDocument><Model>&#65", "<OpenSimDocument><Model>&#x4",
	                                     "<OpenSimDocument><Model>&#", "<OpenSimDocument><Model name=\"&#65"};
	for (size_t i = 0; i < sizeof at_end / sizeof at_end[0]; i++) {
		size_t len = strlen(at_end[i]);
		char *p = map + pg - len; /* its last byte just before the unreadable page */
		memcpy(p, at_end[i], len);
		err[0] = '\0';
		assert_int_equal(api_osim_states(p, len, s, &cols, &n, err, sizeof err), -1);
		assert_null(cols);
		assert_true(err[0] != '\0');
	}
	munmap(map, (size_t)(2 * pg));

	static const char *const refs[] = {"&#65;", "&#x41;", "&#X41;", "&# 65;", "&#+65;", "&#x0x41;", "&#-65;",
	                                   "&#0;", "&#128;", "&#;", "&#x;", "&#00000065;"};
	static const int good[] = {1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
	for (size_t i = 0; i < sizeof refs / sizeof refs[0]; i++) {
		char xml[256];
		snprintf(xml, sizeof xml, "<OpenSimDocument><Model name=\"m%s\"/></OpenSimDocument>", refs[i]);
		int rc = api_osim_states(xml, strlen(xml), s, &cols, &n, err, sizeof err);
		if (rc != (good[i] ? 0 : -1))
			fail_msg("%s: %d", refs[i], rc);
		free(cols);
	}

	static const char *const coefs[] = {"0.5 0", "nan 0", "0.5 nan", "inf 0", "-inf 0", "1e308 1e308", "1001 0",
	                                    "0 -1001", "-1000 1000"};
	static const int kept[] = {1, 0, 0, 0, 0, 0, 0, 0, 1};
	for (size_t i = 0; i < sizeof coefs / sizeof coefs[0]; i++) {
		char xml[1024];
		snprintf(xml, sizeof xml,
		         "<OpenSimDocument><Model><JointSet><objects><CustomJoint name=\"j\"><coordinates>"
		         "<Coordinate name=\"d\"/></coordinates></CustomJoint></objects></JointSet><ConstraintSet>"
		         "<objects><CoordinateCouplerConstraint name=\"c\"><coupled_coordinates_function>"
		         "<LinearFunction><coefficients>%s</coefficients></LinearFunction>"
		         "</coupled_coordinates_function><independent_coordinate_names>pitch"
		         "</independent_coordinate_names><dependent_coordinate_name>d</dependent_coordinate_name>"
		         "</CoordinateCouplerConstraint></objects></ConstraintSet></Model></OpenSimDocument>",
		         coefs[i]);
		cols = NULL;
		if (api_osim_states(xml, strlen(xml), s, &cols, &n, err, sizeof err) != 0)
			fail_msg("%s: %s", coefs[i], err);
		if (n != (kept[i] ? 2 : 0))
			fail_msg("coefficients '%s': %d columns, want %d", coefs[i], n, kept[i] ? 2 : 0);
		for (int k = 0; k < n; k++)
			assert_true(isfinite(cols[k].a) && isfinite(cols[k].b) && cols[k].ch == 1);
		free(cols);
	}
	q_series_free(s);
}

/* A stored timeline.csv parsed: core's columns, numbers and activities;
 * a malformed one refused naming the line and column. */
static void test_timeline_parse(void **state)
{
	(void)state;
	static const char ok_csv[] = "time_s,segment,activity,cumulative_t1c7_impulse_Ns\n"
	                             "0,0,walk,0\n600,1,stand,12.5\n900,2,custom:my-walk_2,20\n";
	struct api_timeline *t = NULL;
	char err[256] = "";
	if (api_timeline_parse(ok_csv, sizeof ok_csv - 1, &t, err, sizeof err) != 0)
		fail_msg("api_timeline_parse: %s", err);
	assert_int_equal(t->rows, 3);
	assert_int_equal(t->ncols, 4);
	assert_int_equal(api_timeline_col(t, "activity"), 2);
	assert_int_equal(api_timeline_col(t, "t1c7_peak_N"), -1);
	json_t *j = api_timeline_json(t, 7);
	char *text = json_dumps(j, JSON_COMPACT);
	assert_string_equal(text, "{\"id\":7,\"rows\":3,\"columns\":["
	                          "{\"name\":\"time_s\",\"unit\":\"s\",\"label\":\"Mission time\",\"values\":[0,600,900]},"
	                          "{\"name\":\"segment\",\"unit\":\"\",\"label\":\"Segment\",\"values\":[0,1,2]},"
	                          "{\"name\":\"activity\",\"unit\":\"\",\"label\":\"Activity\",\"values\":[\"walk\","
	                          "\"stand\",\"custom:my-walk_2\"]},{\"name\":\"cumulative_t1c7_impulse_Ns\",\"unit\":\"N·s\","
	                          "\"label\":\"Cumulative T1–C7 impulse\",\"values\":[0,12.5,20]}]}");
	free(text);
	json_decref(j);
	api_timeline_free(t);

	static const struct {
		const char *csv, *why;
	} bad[] = {
	    {"", "empty"},
	    {"time_s,speed_kmh\n0,1\n", "line 1, column 2: 'speed_kmh' is no column"},
	    {"time_s,time_s\n0,0\n", "line 1, column 2: 'time_s' appears twice"},
	    {"time_s,segment\n0,0\nx,1\n", "line 3, column 1: 'x' is not a finite number"},
	    {"time_s,segment\n0,0.5\n", "line 2, column 2: '0.5' is not a segment index"},
	    {"time_s,segment\n0\n", "line 2: 1 columns, the header has 2"},
	    {"time_s,segment\n0,1,2\n", "line 2: more than the header's 2 columns"},
	    {"time_s,activity\n0,wa lk\n", "line 2, column 2: 'wa lk' is not an activity name"},
	    {"time_s,activity\n0,custom:Bad\n", "line 2, column 2: 'custom:Bad' is not an activity name"},
	    {"time_s\n\n", "line 2, column 1: an empty or overlong cell"},
	};
	for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
		t = NULL;
		err[0] = '\0';
		assert_int_equal(api_timeline_parse(bad[i].csv, strlen(bad[i].csv), &t, err, sizeof err), -1);
		assert_null(t);
		if (strstr(err, bad[i].why) == NULL)
			fail_msg("%s: '%s', want '%s'", bad[i].csv, err, bad[i].why);
	}
}

static void test_series_json(void **state)
{
	(void)state;
	struct q_series *s = series_new(3, 4, long_value);
	s->ch[1].values[0] = NAN;
	s->ch[2].values[2] = INFINITY;
	s->ch[2].values[3] = -INFINITY;
	json_t *j = api_series_json(s);
	assert_non_null(j);
	assert_int_equal(json_object_size(j), 3);
	assert_int_equal(json_integer_value(json_object_get(j, "frames")), 4);
	json_t *t = json_object_get(j, "time_s");
	assert_int_equal(json_array_size(t), 4);
	for (int r = 0; r < 4; r++) {
		assert_true(json_is_real(json_array_get(t, (size_t)r)));
		assert_true(json_real_value(json_array_get(t, (size_t)r)) == s->ch[0].values[r]);
	}
	json_t *chans = json_object_get(j, "channels");
	assert_int_equal(json_array_size(chans), 2);
	for (int c = 1; c < 3; c++) {
		json_t *ch = json_array_get(chans, (size_t)c - 1);
		assert_int_equal(json_object_size(ch), 3);
		assert_string_equal(json_string_value(json_object_get(ch, "name")), s->ch[c].name);
		assert_string_equal(json_string_value(json_object_get(ch, "unit")), "N");
		json_t *v = json_object_get(ch, "values");
		assert_int_equal(json_array_size(v), 4);
		for (int r = 0; r < 4; r++) {
			json_t *x = json_array_get(v, (size_t)r);
			if (isfinite(s->ch[c].values[r])) {
				assert_true(json_is_real(x));
				assert_true(json_real_value(x) == s->ch[c].values[r]);
			} else {
				assert_true(json_is_null(x));
			}
		}
	}
	/* the whole object serialises, and never as NaN or Infinity */
	char *text = json_dumps(j, JSON_COMPACT);
	assert_non_null(text);
	assert_null(strstr(text, "nan"));
	assert_null(strstr(text, "NaN"));
	assert_null(strstr(text, "inf"));
	assert_null(strstr(text, "Inf"));
	assert_non_null(strstr(text, "\"values\":[null,"));
	free(text);
	json_decref(j);
	q_series_free(s);

	struct q_series none = {0, 0, NULL};
	j = api_series_json(&none);
	assert_non_null(j);
	text = json_dumps(j, JSON_COMPACT);
	assert_string_equal(text, "{\"frames\":0,\"time_s\":[],\"channels\":[]}");
	free(text);
	json_decref(j);
	assert_null(api_series_json(NULL));
}

/* ------------------------------------------------------------------------ */
/* XLSX                                                                      */
/* ------------------------------------------------------------------------ */

/* A fresh directory under /tmp; path gets DIR/name. */
static void tmp_path(char *dir, size_t dirlen, char *path, size_t pathlen, const char *name)
{
	snprintf(dir, dirlen, "/tmp/htat-test-export-XXXXXX");
	assert_non_null(mkdtemp(dir));
	snprintf(path, pathlen, "%s/%s", dir, name);
}

/* The entries of dir other than . and .. */
static int count_entries(const char *dir)
{
	DIR *d = opendir(dir);
	assert_non_null(d);
	int n = 0;
	for (struct dirent *e; (e = readdir(d)) != NULL;)
		n += strcmp(e->d_name, ".") != 0 && strcmp(e->d_name, "..") != 0;
	closedir(d);
	return n;
}

static void remove_dir(const char *dir)
{
	DIR *d = opendir(dir);
	if (d == NULL)
		return;
	char p[512];
	for (struct dirent *e; (e = readdir(d)) != NULL;) {
		if (strcmp(e->d_name, ".") == 0 || strcmp(e->d_name, "..") == 0)
			continue;
		snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
		unlink(p);
	}
	closedir(d);
	rmdir(dir);
}

/* The JSON that xlsx_read.py prints for path (python: the interpreter). */
static json_t *xlsx_read(const char *python, const char *path, int maxrows)
{
	char cmd[1024];
	snprintf(cmd, sizeof cmd, "'%s' " XLSX_READ " '%s' %d", python, path, maxrows);
	FILE *f = popen(cmd, "r");
	assert_non_null(f);
	size_t cap = 1 << 16, n = 0;
	char *out = malloc(cap);
	assert_non_null(out);
	for (size_t r; (r = fread(out + n, 1, cap - n - 1, f)) > 0;) {
		n += r;
		if (n + 1 == cap) {
			cap *= 2;
			out = realloc(out, cap);
			assert_non_null(out);
		}
	}
	out[n] = '\0';
	int st = pclose(f);
	if (st != 0)
		fail_msg("%s exited with status %d; output: %s", cmd, st, out);
	json_error_t je;
	json_t *j = json_loads(out, 0, &je);
	if (j == NULL)
		fail_msg("%s printed no JSON (%s): %s", cmd, je.text, out);
	free(out);
	return j;
}

/* Cell [row][col] (0-based) of sheet: [type, value]. */
static json_t *cell(json_t *book, const char *sheet, int row, int col)
{
	json_t *cells = json_object_get(json_object_get(json_object_get(book, "sheet"), sheet), "cells");
	json_t *c = json_array_get(json_array_get(cells, (size_t)row), (size_t)col);
	if (c == NULL)
		fail_msg("sheet %s has no cell [%d][%d]", sheet, row, col);
	return c;
}

static void assert_num_cell(json_t *book, const char *sheet, int row, int col, double want)
{
	json_t *c = cell(book, sheet, row, col);
	const char *type = json_string_value(json_array_get(c, 0));
	json_t *v = json_array_get(c, 1);
	if (type == NULL || strcmp(type, "n") != 0 || !json_is_number(v))
		fail_msg("%s [%d][%d]: expected the number %.17g, got type %s", sheet, row, col, want,
			 type ? type : "empty");
	double got = json_number_value(v);
	if (!(fabs(got - want) <= 1e-12 * fabs(want)))
		fail_msg("%s [%d][%d]: %.17g, expected %.17g", sheet, row, col, got, want);
}

static void assert_str_cell(json_t *book, const char *sheet, int row, int col, const char *want)
{
	json_t *c = cell(book, sheet, row, col);
	const char *type = json_string_value(json_array_get(c, 0));
	const char *v = json_string_value(json_array_get(c, 1));
	if (type == NULL || strcmp(type, "s") != 0 || v == NULL || strcmp(v, want) != 0)
		fail_msg("%s [%d][%d]: expected the string \"%s\", got type %s value %s", sheet, row, col, want,
			 type ? type : "empty", v ? v : "(not a string)");
}

static void assert_empty_cell(json_t *book, const char *sheet, int row, int col)
{
	json_t *c = cell(book, sheet, row, col);
	if (!json_is_null(json_array_get(c, 0)))
		fail_msg("%s [%d][%d]: expected an empty cell", sheet, row, col);
}

static void assert_sheets(json_t *book, const char *const *names, size_t n)
{
	json_t *sheets = json_object_get(book, "sheets");
	assert_int_equal(json_array_size(sheets), n);
	for (size_t i = 0; i < n; i++)
		assert_string_equal(json_string_value(json_array_get(sheets, i)), names[i]);
}

static json_int_t sheet_int(json_t *book, const char *sheet, const char *key)
{
	json_t *v = json_object_get(json_object_get(json_object_get(book, "sheet"), sheet), key);
	assert_true(json_is_integer(v));
	return json_integer_value(v);
}

static void test_xlsx_read_back(void **state)
{
	const char *python = *state;
	enum { NCH = 7, NROWS = 40 };
	json_t *runs = json_array();
	json_array_append_new(runs, load(DONE_RUN));
	json_array_append_new(runs, load(QUEUED_RUN));
	json_array_append_new(runs, run_with(3, "=1+2, \"quoted\"\nline"));
	struct q_series *s1 = series_new(NCH, NROWS, long_value);
	struct q_series *s3 = series_new(3, 2, short_value);
	s1->ch[2].values[5] = NAN;
	struct q_series *series[] = {s1, NULL, s3};
	char dir[64], path[128], err[BASE_ERR_LEN] = "";
	tmp_path(dir, sizeof dir, path, sizeof path, "runs.xlsx");
	if (api_export_xlsx(runs, series, NULL, 10, path, err) != 0)
		fail_msg("api_export_xlsx: %s", err);
	assert_int_equal(count_entries(dir), 1); /* no temporary file left */
	struct stat st;
	assert_int_equal(stat(path, &st), 0);
	assert_int_equal(st.st_mode & 0777, 0644);

	json_t *book = xlsx_read(python, path, NROWS + 5);
	static const char *const names[] = {"Summary", "run 1", "run 3"};
	assert_sheets(book, names, 3);

	/* Summary: header + a row per run, bold, frozen under the header */
	assert_int_equal(sheet_int(book, "Summary", "rows"), 4);
	assert_int_equal(sheet_int(book, "Summary", "cols"), NCOLS);
	json_t *sum = json_object_get(json_object_get(book, "sheet"), "Summary");
	assert_string_equal(json_string_value(json_object_get(sum, "freeze")), "A2");
	assert_true(json_is_true(json_object_get(sum, "bold_header")));
	assert_str_cell(book, "Summary", 0, 0, "id");
	assert_str_cell(book, "Summary", 0, 24, "t1c7_impulse_Ns");
	assert_str_cell(book, "Summary", 0, NCOLS - 2, "warnings");
	assert_str_cell(book, "Summary", 0, NCOLS - 1, "submitted_by");
	/* the done run: numbers are numeric cells, text and times are strings */
	assert_num_cell(book, "Summary", 1, 0, 1);
	assert_str_cell(book, "Summary", 1, 1, "done");
	assert_num_cell(book, "Summary", 1, 2, 7);
	assert_str_cell(book, "Summary", 1, 3, "plain");
	assert_str_cell(book, "Summary", 1, 8, "ach-pvs14");
	assert_num_cell(book, "Summary", 1, 9, 2.0);
	assert_num_cell(book, "Summary", 1, 12, -0.01);
	assert_num_cell(book, "Summary", 1, 19, 50.0);
	assert_str_cell(book, "Summary", 1, 21, "2025-01-02T03:04:05.678Z");
	assert_num_cell(book, "Summary", 1, 24, 353.3133249);
	assert_num_cell(book, "Summary", 1, 32, 124);
	assert_num_cell(book, "Summary", 1, 35, 0.000823117407);
	assert_num_cell(book, "Summary", 1, 37, 109.940085);
	assert_str_cell(book, "Summary", 1, 45, "levator_scap_L");
	assert_str_cell(book, "Summary", 1, NCOLS - 3, "5300b18f7ae547b8");
	assert_str_cell(book, "Summary", 1, NCOLS - 2, "w1; w2");
	/* the queued run: no batch, preset, start or metrics */
	assert_num_cell(book, "Summary", 2, 0, 2);
	assert_empty_cell(book, "Summary", 2, 2);
	assert_empty_cell(book, "Summary", 2, 8);
	assert_empty_cell(book, "Summary", 2, 22);
	for (int c = 24; c < NCOLS; c++)
		assert_empty_cell(book, "Summary", 2, c);
	/* a label that looks like a formula is a string cell, exactly as given */
	assert_str_cell(book, "Summary", 3, 3, "=1+2, \"quoted\"\nline");

	/* the series sheets: "name (unit)" header, a row per frame, exact values */
	assert_int_equal(sheet_int(book, "run 1", "rows"), NROWS + 1);
	assert_int_equal(sheet_int(book, "run 1", "cols"), NCH);
	json_t *r1 = json_object_get(json_object_get(book, "sheet"), "run 1");
	assert_string_equal(json_string_value(json_object_get(r1, "freeze")), "A2");
	assert_str_cell(book, "run 1", 0, 0, "time_s (s)");
	assert_str_cell(book, "run 1", 0, 3, "c3_N (N)");
	for (int r = 0; r < NROWS; r++) {
		for (int c = 0; c < NCH; c++) {
			if (c == 2 && r == 5)
				assert_empty_cell(book, "run 1", r + 1, c);
			else
				assert_num_cell(book, "run 1", r + 1, c, s1->ch[c].values[r]);
		}
	}
	assert_int_equal(sheet_int(book, "run 3", "rows"), 3);
	assert_num_cell(book, "run 3", 2, 1, s3->ch[1].values[1]);
	json_decref(book);

	/* at most max_series_sheets series sheets: the first runs that have one */
	assert_int_equal(api_export_xlsx(runs, series, NULL, 1, path, err), 0);
	book = xlsx_read(python, path, 2);
	assert_sheets(book, names, 2);
	json_decref(book);
	assert_int_equal(api_export_xlsx(runs, NULL, NULL, 10, path, err), 0);
	book = xlsx_read(python, path, 2);
	assert_sheets(book, names, 1);
	assert_int_equal(sheet_int(book, "Summary", "rows"), 4);
	json_decref(book);

	/* no runs: a Summary with the header alone */
	json_t *none = json_array();
	assert_int_equal(api_export_xlsx(none, NULL, NULL, 10, path, err), 0);
	book = xlsx_read(python, path, 2);
	assert_sheets(book, names, 1);
	assert_int_equal(sheet_int(book, "Summary", "rows"), 1);
	json_decref(book);
	json_decref(none);

	remove_dir(dir);
	q_series_free(s1);
	q_series_free(s3);
	json_decref(runs);
}

static void test_xlsx_errors(void **state)
{
	(void)state;
	json_t *runs = json_array();
	json_array_append_new(runs, run_with(1, "a"));
	json_array_append_new(runs, run_with(1, "b"));
	struct q_series *s = series_new(2, 3, short_value);
	struct q_series *series[] = {s, s};
	char dir[64], path[128], err[BASE_ERR_LEN] = "";
	tmp_path(dir, sizeof dir, path, sizeof path, "runs.xlsx");

	/* an existing file stays as it was when the export fails */
	FILE *f = fopen(path, "w");
	assert_non_null(f);
	fputs("old", f);
	fclose(f);
	/* two runs with one id would give two sheets "run 1" */
	assert_int_equal(api_export_xlsx(runs, series, NULL, 10, path, err), -1);
	assert_non_null(strstr(err, "run 1"));
	assert_int_equal(count_entries(dir), 1);
	f = fopen(path, "r");
	assert_non_null(f);
	char text[8] = "";
	assert_non_null(fgets(text, sizeof text, f));
	fclose(f);
	assert_string_equal(text, "old");

	/* a malformed series */
	struct q_series bad = {2, 3, NULL};
	struct q_series *badv[] = {&bad, NULL};
	err[0] = '\0';
	assert_int_equal(api_export_xlsx(runs, badv, NULL, 10, path, err), -1);
	assert_non_null(strstr(err, "malformed"));
	assert_int_equal(count_entries(dir), 1);

	/* a directory that does not exist */
	char missing[192];
	snprintf(missing, sizeof missing, "%s/no/such/dir.xlsx", dir);
	err[0] = '\0';
	assert_int_equal(api_export_xlsx(runs, NULL, NULL, 10, missing, err), -1);
	assert_true(err[0] != '\0');
	/* err may be NULL */
	assert_int_equal(api_export_xlsx(runs, NULL, NULL, 10, missing, NULL), -1);

	remove_dir(dir);
	q_series_free(s);
	json_decref(runs);
}

/* The interpreter that can import openpyxl, or NULL. */
static const char *find_python(void)
{
	static const char *const candidates[] = {"python3", "/usr/bin/python3"};
	const char *env = getenv("HTAT_PYTHON");
	char cmd[512];
	if (access(XLSX_READ, R_OK) != 0)
		return NULL;
	if (env != NULL && env[0] != '\0') {
		snprintf(cmd, sizeof cmd, "'%s' -c 'import openpyxl' >/dev/null 2>&1", env);
		return system(cmd) == 0 ? env : NULL;
	}
	for (size_t i = 0; i < sizeof candidates / sizeof candidates[0]; i++) {
		snprintf(cmd, sizeof cmd, "'%s' -c 'import openpyxl' >/dev/null 2>&1", candidates[i]);
		if (system(cmd) == 0)
			return candidates[i];
	}
	return NULL;
}

int main(void)
{
	struct CMUnitTest tests[] = {
		cmocka_unit_test(test_metric_names),
		cmocka_unit_test(test_csv_rows),
		cmocka_unit_test(test_csv_quoting),
		cmocka_unit_test(test_csv_formula_guard),
		cmocka_unit_test(test_series_csv),
		cmocka_unit_test(test_series_sto),
		cmocka_unit_test(test_osim_states),
		cmocka_unit_test(test_osim_states_hostile),
		cmocka_unit_test(test_timeline_parse),
		cmocka_unit_test(test_series_json),
		cmocka_unit_test(test_xlsx_errors),
		cmocka_unit_test_prestate(test_xlsx_read_back, NULL),
	};
	const size_t nt = sizeof tests / sizeof tests[0];
	const char *python = find_python();
	if (python == NULL) {
		tap_skip(tests, nt, test_xlsx_read_back,
			 "no python3 with openpyxl (or no %s); install python3-openpyxl or set HTAT_PYTHON", XLSX_READ);
	} else {
		for (size_t i = 0; i < nt; i++)
			if (tests[i].test_func == test_xlsx_read_back)
				tests[i].initial_state = (void *)python;
	}
	return cmocka_run_group_tests(tests, NULL, NULL);
}
