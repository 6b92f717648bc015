/*
 * cmd_run.c -- `htat-sim run`: one simulation from a setup to result files.
 *
 * Reads a setup (docs/design.md §5) from a file, stdin or flags, validates it
 * (an invalid setup exits 2 with one line of JSON on stderr naming the
 * field, and nothing is written), builds the subject's model (geometry,
 * mass, strength for the percentile, initial fatigue for the level), loads
 * the activity, runs CMC and writes DIR/summary.json (deterministic: the
 * same setup gives the same bytes), DIR/series.csv (DIR/series.bin with
 * --series-bin) and DIR/timing.json.
 * Progress lines "progress F" go to --progress-fd.  This is the worker
 * htatd forks; it never touches the database.
 */
#include "sim.h"
#include "metric.h"
#include "mission.h"
#include "hs.h"

#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <jansson.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define SETUP_MAX (1 << 20)

/* One line of JSON on stderr naming the field; exit status 2.  When the
 * setup came from flags (flags != 0) the flag the user wrote is named too,
 * as "flag" and at the start of the detail. */
static int invalid(const char *field, const char *detail, int flags)
{
	const char *flag = flags ? hs_field_flag(field) : NULL;
	char d[SIM_ERR_LEN + 64];
	size_t fl = strlen(field);
	if (flag != NULL && fl > 0 && strncmp(detail, field, fl) == 0)
		snprintf(d, sizeof d, "%s%s", flag, detail + fl + (detail[fl] == '[' ? strcspn(detail + fl, "]") + 1 : 0));
	else
		snprintf(d, sizeof d, "%s", detail);
	json_t *j = json_pack("{s:s, s:s, s:s}", "error", "invalid setup", "field", field, "detail", d);
	if (j != NULL && flag != NULL)
		json_object_set_new(j, "flag", json_string(flag));
	char *t = j ? json_dumps(j, JSON_COMPACT) : NULL;
	fprintf(stderr, "%s\n", t ? t : "{\"error\": \"invalid setup\"}");
	free(t);
	json_decref(j);
	return 2;
}

/* Read a whole file (or stdin for "-") of at most max bytes; free(). */
static char *slurp(const char *path, size_t max, size_t *len)
{
	FILE *f = strcmp(path, "-") == 0 ? stdin : fopen(path, "rb");
	if (f == NULL)
		return NULL;
	size_t cap = 4096, n = 0;
	char *b = malloc(cap + 1);
	while (b != NULL) {
		size_t r = fread(b + n, 1, cap - n, f);
		n += r;
		if (n < cap)
			break;
		if (cap >= max) {
			free(b);
			b = NULL;
			errno = EFBIG;
			break;
		}
		cap *= 2;
		char *nb = realloc(b, cap + 1);
		if (nb == NULL)
			free(b);
		b = nb;
	}
	if (f != stdin)
		fclose(f);
	if (b != NULL) {
		b[n] = '\0';
		*len = n;
	}
	return b;
}

/* "a,b,c" of n1 or n2 numbers (hs_parse_list) as a JSON array. */
static int parse_vec(const char *s, json_t **out, int n1, int n2)
{
	double v[8];
	int n = hs_parse_list(s, v, n1) == 0 ? n1 : hs_parse_list(s, v, n2) == 0 ? n2 : 0;
	if (n == 0)
		return -1;
	json_t *a = json_array();
	for (int i = 0; i < n; i++)
		json_array_append_new(a, json_real(v[i]));
	*out = a;
	return 0;
}

struct progress {
	int fd;
	double last;
};

static int on_progress(double f, void *ud)
{
	struct progress *p = ud;
	if (p->fd < 0 || (f < 1 && f - p->last < 0.01))
		return 0;
	p->last = f;
	char line[32];
	int n = snprintf(line, sizeof line, "progress %.3f\n", f);
	if (write(p->fd, line, (size_t)n) < 0 && errno == EPIPE)
		return 1; /* the supervisor is gone */
	return 0;
}

/* Write text to dir/name atomically. */
static int write_file(const char *dir, const char *name, const char *text, size_t len)
{
	char dst[4096];
	snprintf(dst, sizeof dst, "%s/%s", dir, name);
	return sim_write_atomic(dst, text, len, NULL);
}

/* A run's series column by column, as series.csv and series.bin carry it:
 * ncols names with their units, column c's nrows values at v + c * nrows. */
struct series_tab {
	int ncols, nrows, n, bad;
	char **name;
	const char **unit; /* static strings */
	double *v;
};

static void series_tab_free(struct series_tab *t)
{
	for (int c = 0; t->name && c < t->n; c++)
		free(t->name[c]);
	free(t->name);
	free(t->unit);
	free(t->v);
}

/* The next column, named by fmt, in unit: its values (nrows), or NULL when
 * out of memory (t->bad is then set). */
__attribute__((format(printf, 3, 4))) static double *series_col(struct series_tab *t, const char *unit,
								const char *fmt, ...)
{
	if (t->bad || t->n >= t->ncols) {
		t->bad = 1;
		return NULL;
	}
	va_list ap;
	va_start(ap, fmt);
	int rc = vasprintf(&t->name[t->n], fmt, ap);
	va_end(ap);
	if (rc < 0) {
		t->name[t->n] = NULL;
		t->bad = 1;
		return NULL;
	}
	t->unit[t->n] = unit;
	return t->v + (size_t)t->n++ * (size_t)t->nrows;
}

/* The muscles' and joints' columns of series_build. */
static void series_build_forces(struct series_tab *t, const struct sim_model *m, const struct sim_cmc_out *o,
				const char *const *jn)
{
	int nm = o->nmuscles, nj = o->njoints, nr = o->nframes;
	for (int k = 0; k < nm; k++) {
		const char *n = m->muscles[k].name;
		double *a = series_col(t, "1", "%s_activation", n), *f = series_col(t, "N", "%s_force_N", n);
		double *ma = series_col(t, "1", "%s_MA", n), *mf = series_col(t, "1", "%s_MF", n);
		double *e = series_col(t, "1", "%s_effort", n);
		for (int r = 0; e && r < nr; r++) {
			size_t i = (size_t)r * nm + k;
			a[r] = o->act[i], f[r] = o->force[i], ma[r] = o->ma[i], mf[r] = o->mf[i];
			e[r] = o->ma[i] > 0 ? o->act[i] / o->ma[i] : 0.0; /* a / M_A (effort.c) */
		}
	}
	static const char *const comp[6] = {"Fx", "Fy", "Fz", "Mx", "My", "Mz"};
	for (int j = 0; j < nj; j++)
		for (int frame = 0; frame < 2; frame++)
			for (int i = 0; i < 6; i++) {
				double *x = series_col(t, i < 3 ? "N" : "N m", "%s_%s_%s_%s", jn[j], comp[i],
						       frame ? "child" : "ground", i < 3 ? "N" : "Nm");
				const double *src = frame ? o->react_c : o->react_g;
				for (int r = 0; x && r < nr; r++)
					x[r] = src[((size_t)r * nj + j) * 6 + i];
			}
}

/* The series of o into t (series_tab_free): time, each coordinate's desired
 * and achieved angle, the reserves, each muscle's activation, force, M_A,
 * M_F and effort, each joint's reactions on ground and child.  0, or -1
 * when out of memory. */
static int series_build(struct series_tab *t, const struct sim_model *m, const struct sim_cmc_out *o,
			const char *const *jn)
{
	int nc = o->ncoords, nr = o->nframes;
	*t = (struct series_tab){.ncols = 1 + 3 * nc + 5 * o->nmuscles + 12 * o->njoints, .nrows = nr};
	t->name = calloc((size_t)t->ncols, sizeof *t->name);
	t->unit = calloc((size_t)t->ncols, sizeof *t->unit);
	t->v = malloc(((size_t)t->ncols * (size_t)nr + 1) * sizeof *t->v);
	if (t->name == NULL || t->unit == NULL || t->v == NULL)
		return -1;
	double *x = series_col(t, "s", "time_s");
	for (int r = 0; x && r < nr; r++)
		x[r] = o->t[r];
	for (int c = 0; c < nc; c++) {
		double *d = series_col(t, "rad", "%s_desired_rad", m->coords[c].name);
		double *q = series_col(t, "rad", "%s_rad", m->coords[c].name);
		for (int r = 0; q && r < nr; r++)
			d[r] = o->q_des[(size_t)r * nc + c], q[r] = o->q[(size_t)r * nc + c];
	}
	for (int c = 0; c < nc; c++) {
		double *x2 = series_col(t, "N m", "%s_reserve_Nm", m->coords[c].name);
		for (int r = 0; x2 && r < nr; r++)
			x2[r] = o->reserve[(size_t)r * nc + c];
	}
	series_build_forces(t, m, o, jn);
	return t->bad || t->n != t->ncols ? -1 : 0;
}

/* series.csv: a row per frame, units in the column names; time with %.6f,
 * every other value with %.9g. */
static int series_csv(const char *dir, const struct series_tab *t)
{
	char *buf = NULL;
	size_t len = 0;
	FILE *f = open_memstream(&buf, &len);
	if (f == NULL)
		return -1;
	for (int c = 0; c < t->ncols; c++)
		fprintf(f, "%s%s", c ? "," : "", t->name[c]);
	fputc('\n', f);
	for (int r = 0; r < t->nrows; r++) {
		fprintf(f, "%.6f", t->v[r]);
		for (int c = 1; c < t->ncols; c++)
			fprintf(f, ",%.9g", t->v[(size_t)c * (size_t)t->nrows + (size_t)r]);
		fputc('\n', f);
	}
	if (fclose(f) != 0) {
		free(buf);
		return -1;
	}
	int rc = write_file(dir, "series.csv", buf, len);
	free(buf);
	return rc;
}

/* n bytes of the little-endian u into p; p + n. */
static unsigned char *put_le(unsigned char *p, uint64_t u, int n)
{
	for (int b = 0; b < n; b++)
		*p++ = (unsigned char)(u >> (8 * b));
	return p;
}

/*
 * series.bin (written with --series-bin, read by htatd's ex_outcome.c):
 * all integers little-endian.
 *   0   8  magic "HTATSBIN"
 *   8   4  version, 1
 *   12  4  nchannels (>= 1; channel 0 is time_s)
 *   16  4  nrows
 *   20  4  data offset: where the values start, a multiple of 8
 *   24     per channel: u16 name length (1..1024), the name (UTF-8, no NUL),
 *          u8 unit length (0..32), the unit; then zero bytes up to the
 *          data offset (fewer than 8)
 *   data   nchannels x nrows IEEE 754 float64, channel by channel: each
 *          channel's nrows values are the bytes of its row of the database's
 *          series table (schema/001_init.sql) as they are
 * The file ends with the last value.  The values are the doubles the run
 * computed, not rounded as series.csv prints them.
 */
static int series_bin(const char *dir, const struct series_tab *t)
{
	size_t head = 24;
	for (int c = 0; c < t->ncols; c++) {
		size_t nl = strlen(t->name[c]), ul = strlen(t->unit[c]);
		if (nl == 0 || nl > 1024 || ul > 32)
			return -1;
		head += 3 + nl + ul;
	}
	size_t off = (head + 7) / 8 * 8, nv = (size_t)t->ncols * (size_t)t->nrows;
	unsigned char *buf = calloc(1, off + nv * 8);
	if (buf == NULL)
		return -1;
	unsigned char *p = buf;
	memcpy(p, "HTATSBIN", 8);
	p = put_le(p + 8, 1, 4);
	p = put_le(p, (uint64_t)t->ncols, 4);
	p = put_le(p, (uint64_t)t->nrows, 4);
	p = put_le(p, off, 4);
	for (int c = 0; c < t->ncols; c++) {
		size_t nl = strlen(t->name[c]), ul = strlen(t->unit[c]);
		p = put_le(p, nl, 2);
		memcpy(p, t->name[c], nl);
		p = put_le(p + nl, ul, 1);
		memcpy(p, t->unit[c], ul);
		p += ul;
	}
	p = buf + off;
	for (size_t i = 0; i < nv; i++) {
		uint64_t u;
		memcpy(&u, &t->v[i], sizeof u);
		p = put_le(p, u, 8);
	}
	int rc = write_file(dir, "series.bin", (const char *)buf, off + nv * 8);
	free(buf);
	return rc;
}

/* The run's series into dir: series.bin when bin, else series.csv. */
static int write_series(const char *dir, const struct sim_model *m, const struct sim_cmc_out *o,
			const char *const *jn, int bin)
{
	struct series_tab t;
	int rc = series_build(&t, m, o, jn);
	if (rc == 0)
		rc = bin ? series_bin(dir, &t) : series_csv(dir, &t);
	series_tab_free(&t);
	return rc;
}

static const char help[] =
    "usage: htat-sim run (--setup FILE.json | --setup - | --sex S --activity A [options]) --out DIR\n"
    "       [--progress-fd N] [--series-bin] [--model FILE.json] [--activity-file FILE.sto]\n"
    "Run one simulation: computed muscle control of the neck model with fatigue.\n"
    "The setup is docs/design.md §5's object, e.g.\n"
    "  {\"sex\": \"female\", \"activity\": \"walk\",\n"
    "   \"hbe\": {\"mass_kg\": 2, \"com_m\": [0.04, 0.05, 0], \"inertia_kgm2\": [0.01, 0.012, 0.01]},\n"
    "   \"strength_percentile\": 50, \"fatigue\": \"moderate\", \"label\": \"ACH + PVS-14\"}\n"
    "or given by flags: --sex female|male --activity walk|run|prone|stand\n"
    "  [--hbe PRESET | --hbe-mass KG --hbe-com X,Y,Z [--hbe-inertia IXX,IYY,IZZ[,IXY,IXZ,IYZ]]]\n"
    "  [--strength P (5..95)] [--fatigue none|mild|moderate|severe] [--label TEXT]\n"
    "  [--stature M] [--body-mass KG] (setup stature_m, body_mass_kg: a person of that size,\n"
    "  within the sex's ANSUR II +-4 SD, models/population.json; default the sex's subject)\n"
    "--model runs a model file as it is (no subject scaling, Fmax as in the file):\n"
    "  HTAT's JSON or an OpenSim .osim (imported with import-osim's defaults; replaced\n"
    "  inertias are listed in the summary's warnings). --sex may then be left out:\n"
    "  nothing depends on it (recorded as female); --strength is not fitted either.\n"
    "--activity-file runs the user's kinematics (OpenSim .sto/.mot, models/activities/README.md).\n"
    "A setup naming \"custom:NAME\" (an activity uploaded to htatd) reads NAME.sto beside the\n"
    "setup file unless --activity-file is given; so does a mission's segment naming one\n"
    "(its \"activity_version\", when given, must be the file's content hash).\n"
    "Writes DIR/summary.json, DIR/series.csv, DIR/timing.json and DIR/model.osim (the run's\n"
    "model for OpenSim). --series-bin writes DIR/series.bin (the series as float64, for htatd)\n"
    "instead of series.csv. An invalid setup exits 2\n"
    "with one line of JSON on stderr naming the field; nothing is written.\n";

/* The command line of `htat-sim run`; setup holds the setup given by flags. */
struct run_args {
	const char *setup_path, *out, *model_file, *act_file;
	char custom_file[4096]; /* a custom activity's NAME.sto beside the setup file (act_file then points here) */
	char custom_dir[4096];  /* the setup file's directory when a custom activity's file is looked for there */
	int pfd;       /* --progress-fd, -1 for none */
	int series_bin; /* --series-bin: series.bin instead of series.csv */
	int flags;     /* 1 when any setup flag was given */
	json_t *setup; /* the flags' setup object */
	json_t *hbe;   /* the flags' hbe object, NULL until one is given */
};

static json_t *flag_hbe(struct run_args *a)
{
	a->flags = 1;
	if (a->hbe == NULL)
		a->hbe = json_object();
	return a->hbe;
}

static void flag_set(struct run_args *a, const char *key, json_t *v)
{
	a->flags = 1;
	json_object_set_new(a->setup, key, v);
}

/* Option c of `htat-sim run` with its optarg: 0, or the exit status
 * (usage 2, or 0 after --help). */
static int parse_option(int c, const char *arg, struct run_args *a)
{
	double v;
	json_t *vec = NULL;
	switch (c) {
	case 's': a->setup_path = arg; return 0;
	case 'b': a->series_bin = 1; return 0;
	case 'o': a->out = arg; return 0;
	case 'M': a->model_file = arg; return 0;
	case 'A': a->act_file = arg; return 0;
	case 'x': flag_set(a, "sex", json_string(arg)); return 0;
	case 'a': flag_set(a, "activity", json_string(arg)); return 0;
	case 'F': flag_set(a, "fatigue", json_string(arg)); return 0;
	case 'l': flag_set(a, "label", json_string(arg)); return 0;
	case 'H': json_object_set_new(flag_hbe(a), "preset", json_string(arg)); return 0;
	case 'p':
		if (hs_parse_double(arg, &v) != 0 || v < 0 || v != floor(v) || v > 1 << 20)
			return hs_usage("run", "--progress-fd: expected a file descriptor number, got '%s'", arg);
		a->pfd = (int)v;
		return 0;
	case 'W':
		if (hs_parse_double(arg, &v) != 0)
			return hs_usage("run", "--hbe-mass: expected kg, got '%s'", arg);
		json_object_set_new(flag_hbe(a), "mass_kg", json_real(v));
		return 0;
	case 'C':
		if (parse_vec(arg, &vec, 3, 3) != 0)
			return hs_usage("run", "--hbe-com: expected X,Y,Z in metres, got '%s'", arg);
		json_object_set_new(flag_hbe(a), "com_m", vec);
		return 0;
	case 'I':
		if (parse_vec(arg, &vec, 3, 6) != 0)
			return hs_usage("run", "--hbe-inertia: expected IXX,IYY,IZZ[,IXY,IXZ,IYZ], got '%s'", arg);
		json_object_set_new(flag_hbe(a), "inertia_kgm2", vec);
		return 0;
	case 'T':
		if (hs_parse_double(arg, &v) != 0)
			return hs_usage("run", "--stature: expected metres, got '%s'", arg);
		flag_set(a, "stature_m", json_real(v));
		return 0;
	case 'B':
		if (hs_parse_double(arg, &v) != 0)
			return hs_usage("run", "--body-mass: expected kg, got '%s'", arg);
		flag_set(a, "body_mass_kg", json_real(v));
		return 0;
	case 'P':
		if (hs_parse_double(arg, &v) != 0)
			return hs_usage("run", "--strength: expected a percentile from 5 to 95, got '%s'", arg);
		flag_set(a, "strength_percentile", json_real(v));
		return 0;
	default:
		return hs_usage("run", "unknown option '%c'", c);
	}
}

/* Parse argv into a: -1 to go on, else the exit status (a->setup and
 * a->hbe are then released). */
static int parse_args(int argc, char **argv, struct run_args *a)
{
	static const struct option opts[] = {{"setup", required_argument, 0, 's'},
	                                     {"out", required_argument, 0, 'o'},
	                                     {"progress-fd", required_argument, 0, 'p'},
	                                     {"series-bin", no_argument, 0, 'b'},
	                                     {"model", required_argument, 0, 'M'},
	                                     {"activity-file", required_argument, 0, 'A'},
	                                     {"sex", required_argument, 0, 'x'},
	                                     {"activity", required_argument, 0, 'a'},
	                                     {"hbe", required_argument, 0, 'H'},
	                                     {"hbe-mass", required_argument, 0, 'W'},
	                                     {"hbe-com", required_argument, 0, 'C'},
	                                     {"hbe-inertia", required_argument, 0, 'I'},
	                                     {"strength", required_argument, 0, 'P'},
	                                     {"stature", required_argument, 0, 'T'},
	                                     {"body-mass", required_argument, 0, 'B'},
	                                     {"fatigue", required_argument, 0, 'F'},
	                                     {"label", required_argument, 0, 'l'},
	                                     {"help", no_argument, 0, 'h'},
	                                     {0, 0, 0, 0}};
	*a = (struct run_args){.pfd = -1, .setup = json_object()};
	int c, rc = -1;
	optind = 1;
	opterr = 0;
	while (rc < 0 && (c = getopt_long(argc, argv, "s:o:h", opts, NULL)) != -1) {
		if (c == 'h') {
			fputs(help, stdout);
			rc = 0;
		} else if (c == '?' || c == ':') {
			rc = hs_usage("run", "unknown option or missing value '%s'", argv[optind - 1]);
		} else if ((rc = parse_option(c, optarg, a)) == 0) {
			rc = -1;
		}
	}
	if (a->hbe) {
		json_object_set_new(a->setup, "hbe", a->hbe);
		a->hbe = NULL;
	}
	if (rc < 0 && optind != argc)
		rc = hs_usage("run", "unexpected argument '%s'", argv[optind]);
	else if (rc < 0 && a->out == NULL)
		rc = hs_usage("run", "%s", "--out DIR is required");
	else if (rc < 0 && (a->setup_path != NULL) == (a->flags != 0))
		rc = hs_usage("run", "%s", "give the setup either as --setup FILE or as flags (--sex, --activity, ...)");
	if (rc >= 0) {
		json_decref(a->hbe);
		json_decref(a->setup);
		a->hbe = a->setup = NULL;
	}
	return rc;
}

/* The setup's text: the file's (or stdin's), or the flags' as JSON; with
 * --activity-file a missing activity becomes "walk" (it is replaced).
 * NULL with err set when the file cannot be read; free(). */
static char *setup_text(const struct run_args *a, size_t *len, char *err)
{
	char *text = NULL;
	if (a->setup_path) {
		text = slurp(a->setup_path, SETUP_MAX, len);
		if (text == NULL) {
			snprintf(err, SIM_ERR_LEN, "%s: %s", a->setup_path,
			         errno == EFBIG ? "larger than 1 MiB" : strerror(errno));
			return NULL;
		}
	} else {
		text = json_dumps(a->setup, JSON_COMPACT);
		*len = text ? strlen(text) : 0;
	}
	/* With --model nothing depends on the sex (no subject scaling, the
	 * file's Fmax): a missing sex is recorded as "female". */
	if ((a->act_file || a->model_file) && text) {
		json_t *j = json_loadb(text, *len, 0, NULL);
		int changed = 0;
		if (json_is_object(j) && a->act_file && json_object_get(j, "activity") == NULL)
			changed = !json_object_set_new(j, "activity", json_string("walk"));
		if (json_is_object(j) && a->model_file && json_object_get(j, "sex") == NULL)
			changed |= !json_object_set_new(j, "sex", json_string("female"));
		if (changed) {
			free(text);
			text = json_dumps(j, JSON_COMPACT);
			*len = text ? strlen(text) : 0;
		}
		json_decref(j);
	}
	if (text == NULL)
		snprintf(err, SIM_ERR_LEN, "%s", "out of memory");
	return text;
}

/* The content hash of file must be version (16 hex digits), the setup's
 * field: 0, or 2 with the line on stderr. */
static int check_version(const char *file, const char *version, const char *field, int flags)
{
	char err[SIM_ERR_LEN];
	size_t len = 0;
	char *text = slurp(file, SIM_ACTIVITY_MAX_BYTES, &len);
	char ver[17] = "";
	int e = errno;
	if (text)
		snprintf(ver, sizeof ver, "%016llx", sim_hash64(text, len, SIM_HASH64_INIT));
	free(text);
	if (strcmp(ver, version) == 0)
		return 0;
	snprintf(err, sizeof err, "%s: %s is %s%s, the setup names %s", field, file, ver[0] ? "version " : "unreadable: ",
		 ver[0] ? ver : strerror(e), version);
	return invalid(field, err, flags);
}

/* The directory of the setup file into a->custom_dir (for the NAME.sto of
 * a custom activity beside it): 0, or 2 naming field when the setup came
 * from stdin or flags. */
static int setup_dir(struct run_args *a, const char *field, const char *what)
{
	char err[SIM_ERR_LEN];
	if (a->setup_path == NULL || strcmp(a->setup_path, "-") == 0) {
		snprintf(err, sizeof err, "%s: a custom activity needs %s", field, what);
		return invalid(field, err, a->flags);
	}
	const char *slash = strrchr(a->setup_path, '/');
	int dl = slash ? (int)(slash - a->setup_path) : 1;
	snprintf(a->custom_dir, sizeof a->custom_dir, "%.*s", dl, slash ? a->setup_path : ".");
	return 0;
}

/* A setup naming "custom:NAME" (an activity uploaded to htatd): its file
 * is --activity-file, else NAME.sto beside the setup file (where htatd
 * puts it in the run directory).  With "activity_version" the file's
 * content hash must be that version.  0, or 2 with the line on stderr. */
static int custom_activity(struct run_args *a, struct sim_setup *s)
{
	const char *name = sim_custom_activity_name(s->activity);
	if (a->act_file == NULL) {
		int rc = setup_dir(a, "activity", "--activity-file (or NAME.sto beside the setup file)");
		if (rc != 0)
			return rc;
		snprintf(a->custom_file, sizeof a->custom_file, "%s/%s.sto", a->custom_dir, name);
		a->act_file = a->custom_file;
	}
	return s->activity_version[0] ? check_version(a->act_file, s->activity_version, "activity_version", a->flags)
				       : 0;
}

/* A mission's custom segments: each NAME.sto beside the setup file, of the
 * segment's version when it has one; the first segment's file is
 * a->custom_file (sim_prepare loads the setup's activity).  0, or 2. */
static int custom_segments(struct run_args *a, struct sim_setup *s)
{
	char field[SIM_NAME_LEN], path[4096 + SIM_NAME_LEN];
	for (int i = 0; i < s->nsegments; i++) {
		const struct sim_setup_segment *g = &s->segments[i];
		const char *name = sim_custom_activity_name(g->activity);
		if (name == NULL)
			continue;
		snprintf(field, sizeof field, "mission.segments[%d].activity", i);
		int rc = a->custom_dir[0] ? 0 : setup_dir(a, field, "its NAME.sto beside the setup file");
		if (rc != 0)
			return rc;
		snprintf(path, sizeof path, "%s/%s.sto", a->custom_dir, name);
		if (access(path, R_OK) != 0) {
			char err[SIM_ERR_LEN];
			snprintf(err, sizeof err, "%s: %s: %s", field, path, strerror(errno));
			return invalid(field, err, a->flags);
		}
		snprintf(field, sizeof field, "mission.segments[%d].activity_version", i);
		if (g->activity_version[0] && (rc = check_version(path, g->activity_version, field, a->flags)) != 0)
			return rc;
		if (i == 0)
			snprintf(a->custom_file, sizeof a->custom_file, "%s", path);
	}
	return 0;
}

/* Read and validate the setup into *s: 0, or the exit status (an invalid
 * setup: 2 with the line on stderr). */
static int read_setup(struct run_args *a, const char *md, struct sim_setup *s)
{
	char err[SIM_ERR_LEN], field[SIM_NAME_LEN] = "", path[4096];
	struct sim_hbe_preset *presets = NULL;
	int npresets = 0;
	snprintf(path, sizeof path, "%s/hbe.json", md);
	if (sim_hbe_presets_load(path, &presets, &npresets, err) != 0)
		return hs_fail("run", err);
	size_t len = 0;
	char *text = setup_text(a, &len, err);
	if (text == NULL) {
		free(presets);
		return invalid("", err, 0);
	}
	int rc = sim_setup_parse(text, len, presets, npresets, s, field, err);
	free(text);
	free(presets);
	if (rc == 0 && (s->stature_m > 0 || s->body_mass_kg > 0)) {
		struct sim_pop_fit fits[2];
		snprintf(path, sizeof path, "%s/population.json", md);
		if (sim_population_load(path, fits, err) != 0)
			return hs_fail("run", err);
		rc = sim_setup_check_subject(s, fits, field, err);
	}
	if (rc != 0)
		return invalid(field, err, a->flags);
	if (s->nsegments > 0)
		return custom_segments(a, s);
	if (sim_custom_activity_name(s->activity))
		return custom_activity(a, s);
	if (a->act_file)
		snprintf(s->activity, sizeof s->activity, "custom");
	return 0;
}

/* The metrics of sum into object o, in the table's order (metric.h). */
static void add_metrics(json_t *o, const struct sim_summary *sum, int mission)
{
	for (int i = 0; i < sim_metric_count(); i++) {
		const struct sim_metric *mt = sim_metric_at(i);
		if (mt->mission && !mission)
			continue; /* a mission's metric: not in other runs' summaries */
		double v = sim_metric_value(mt, sum);
		/* null: never reached (NaN), or unbounded (an effort against a
		 * strength of 0: a mission's neck that has nothing left) */
		json_object_set_new(o, mt->name,
		                    mt->type == SIM_METRIC_STRING ? json_string(sim_metric_text(mt, sum))
		                    : !isfinite(v)                ? json_null()
		                    : mt->type == SIM_METRIC_INT  ? json_integer((json_int_t)v)
		                                                  : json_real(v));
	}
}

/* The trust warnings of sum as a JSON array (metric.h), then what the
 * import of an .osim model changed (model_warning, may be ""). */
static json_t *warnings_json(const struct sim_summary *sum, const char *model_warning)
{
	char w[SIM_METRIC_WARN_MAX][SIM_METRIC_WARN_LEN];
	int n = sim_metric_warnings(sum, w);
	json_t *a = json_array();
	for (int i = 0; i < n; i++)
		json_array_append_new(a, json_string(w[i]));
	if (model_warning[0])
		json_array_append_new(a, json_string(model_warning));
	return a;
}

/* summary.json's object: the metrics, then what the run was of (model
 * version, canonical setup, HBE, subject, activity), then the warnings;
 * NULL when out of memory. */
static json_t *summary_json(const struct sim_setup *s, const struct sim_prepared *pp, int own_model,
                            const struct sim_summary *sum)
{
	const struct sim_model *m = pp->model;
	const struct sim_strength *st = &pp->strength;
	const double *I = s->hbe.inertia_kgm2;
	char verhex[17];
	snprintf(verhex, sizeof verhex, "%016llx", pp->version);
	char *canon = sim_setup_to_json(s);
	json_t *setup_obj = canon ? json_loads(canon, 0, NULL) : NULL;
	free(canon);
	json_t *sj = json_object();
	if (sj == NULL) {
		json_decref(setup_obj);
		return NULL;
	}
	add_metrics(sj, sum, s->nsegments > 0);
	int bad = json_object_set_new(sj, "model_version", json_string(verhex));
	bad |= json_object_set_new(sj, "setup", setup_obj ? setup_obj : json_null());
	bad |= json_object_set_new(sj, "hbe", json_pack("{s:f, s:[fff], s:[ffffff]}", "mass_kg", s->hbe.mass_kg,
	                                                 "com_m", s->hbe.com_m[0], s->hbe.com_m[1], s->hbe.com_m[2],
	                                                 "inertia_kgm2", I[0], I[1], I[2], I[3], I[4], I[5]));
	bad |= json_object_set_new(
	    sj, "subject",
	    json_pack("{s:s, s:f, s:f, s:f, s:f, s:f, s:f}", "id", own_model ? m->name : pp->subject.id, "stature_m",
	              m->stature_m, "body_mass_kg", m->body_mass_kg, "extension_Nm", st->extension_Nm, "flexion_Nm",
	              st->flexion_Nm, "extensor_scale", st->extensor_scale, "flexor_scale", st->flexor_scale));
	bad |= json_object_set_new(sj, "initial_MF",
	                           json_pack("{s:f, s:f}", "extensor", pp->mf_extensor, "flexor", pp->mf_flexor));
	bad |= json_object_set_new(sj, "activity", json_string(sim_activity_name(pp->activity)));
	bad |= json_object_set_new(sj, "warnings", warnings_json(sum, pp->model_warning));
	if (bad) {
		json_decref(sj);
		sj = NULL;
	}
	return sj;
}

/* Write summary.json (with a final newline), series.csv (series.bin when
 * bin) and timing.json into out: 0, or -1 when the summary or the series
 * could not be written. */
static int write_results(const char *out, const struct sim_model *m, const struct sim_cmc_out *res,
                         const json_t *sj, double simulated_s, int bin)
{
	char *stext = sj ? json_dumps(sj, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(10)) : NULL;
	const char *jn[64];
	for (int j = 0; j < res->njoints && j < 64; j++)
		jn[j] = m->joints[res->joints[j]].name;
	int wrc = stext == NULL || write_series(out, m, res, jn, bin) != 0;
	if (!wrc) {
		size_t sl = strlen(stext);
		char *with_nl = malloc(sl + 2);
		wrc = with_nl == NULL;
		if (with_nl != NULL) {
			memcpy(with_nl, stext, sl);
			with_nl[sl] = '\n';
			wrc = write_file(out, "summary.json", with_nl, sl + 1) != 0;
			free(with_nl);
		}
	}
	free(stext);
	json_t *tj =
	    json_pack("{s:f, s:f, s:f, s:f, s:I, s:I}", "simulated_s", simulated_s, "optimisation_s", res->time_opt,
	              "integration_s", res->time_integ, "reaction_s", res->time_react, "rhs_evaluations",
	              (json_int_t)res->rhs_evals, "qp_iterations", (json_int_t)res->qp_iterations);
	char *ttext = tj ? json_dumps(tj, JSON_INDENT(2)) : NULL;
	json_decref(tj);
	if (ttext)
		write_file(out, "timing.json", ttext, strlen(ttext));
	free(ttext);
	return wrc ? -1 : 0;
}

/* Run CMC of the prepared run and write its results into a->out: 0, or -1
 * with err set. */
static int simulate(const struct run_args *a, const struct sim_setup *s, const struct sim_prepared *pp, char *err)
{
	if (mkdir(a->out, 0755) != 0 && errno != EEXIST)
	{
		snprintf(err, SIM_ERR_LEN, "%s: %s", a->out, strerror(errno));
		return -1;
	}
	struct sim_cmc_opts co;
	sim_cmc_opts_default(&co);
	co.min_control = s->min_control;
	co.fatigue[0] = pp->fatigue[0];
	co.fatigue[1] = pp->fatigue[1];
	struct progress pr = {a->pfd, -1};
	if (a->pfd >= 0)
		signal(SIGPIPE, SIG_IGN); /* a closed progress pipe ends the run with EPIPE, not a signal */
	co.progress = on_progress;
	co.progress_ud = &pr;
	struct sim_cmc_out *res = NULL;
	if (sim_cmc_run(pp->model, &s->hbe, pp->activity, pp->mf0, &co, &res, err) != 0)
		return -1;
	struct sim_summary sum;
	sim_cmc_summary(res, &sum);
	sum.hbe_weight_moment_Ncm = sim_hbe_weight_moment_Ncm(pp->model, &s->hbe);
	if (sim_effort_summary(pp->model, &s->hbe, pp->activity, res, &sum, err) != 0) {
		sim_cmc_out_free(res);
		return -1;
	}
	json_t *sj = summary_json(s, pp, a->model_file != NULL, &sum);
	int rc = write_results(a->out, pp->model, res, sj, sum.duration_s, a->series_bin);
	/* the run's model for OpenSim: subject, strength, HBE, reserves */
	char osim[4096];
	snprintf(osim, sizeof osim, "%s/model.osim", a->out);
	if (rc == 0 && sim_osim_save(pp->model, &s->hbe, co.reserve_opt, osim, err) != 0)
		rc = -1;
	json_decref(sj);
	sim_cmc_out_free(res);
	if (rc != 0)
		snprintf(err, SIM_ERR_LEN, "%s: cannot write the results", a->out);
	return rc;
}

/* timeline.csv of a mission: the columns of core/metric.h's timeline table. */
static int write_timeline(const char *out, const struct sim_setup *s, const struct sim_mission_result *r)
{
	size_t cap = 4096 + (size_t)r->nrows * 512, n = 0;
	char *b = malloc(cap);
	if (b == NULL)
		return -1;
	for (int c = 0; c < sim_timeline_count(); c++)
		n += (size_t)snprintf(b + n, cap - n, "%s%s", c ? "," : "", sim_timeline_at(c)->name);
	n += (size_t)snprintf(b + n, cap - n, "\n");
	for (int i = 0; i < r->nrows; i++) {
		const struct sim_mission_row *w = &r->rows[i];
		for (int c = 0; c < sim_timeline_count() && n < cap; c++) {
			const struct sim_timeline_column *tc = sim_timeline_at(c);
			const char *sep = c ? "," : "";
			if (tc->type == SIM_TIMELINE_ACTIVITY)
				n += (size_t)snprintf(b + n, cap - n, "%s%s", sep, s->segments[w->segment].activity);
			else if (tc->type == SIM_TIMELINE_SEGMENT)
				n += (size_t)snprintf(b + n, cap - n, "%s%d", sep, w->segment);
			else
				n += (size_t)snprintf(b + n, cap - n, "%s%.10g", sep,
						      *(const double *)(const void *)((const char *)w + tc->offset));
		}
		if (n < cap)
			n += (size_t)snprintf(b + n, cap - n, "\n");
	}
	int rc = n < cap ? write_file(out, "timeline.csv", b, n) : -1;
	free(b);
	return rc;
}

/* Run a mission (the setup has one): summary.json with the mission's
 * metrics (the others of its last cycle), series.csv of that cycle,
 * timeline.csv; progress is the fraction of mission time. */
static int simulate_mission(const struct run_args *a, const struct sim_setup *s, struct sim_prepared *pp, char *err)
{
	const char *md = hs_models_dir();
	if (a->act_file != NULL || a->model_file != NULL) {
		snprintf(err, SIM_ERR_LEN, "mission: runs the built-in model and activities only");
		return -1;
	}
	if (mkdir(a->out, 0755) != 0 && errno != EEXIST) {
		snprintf(err, SIM_ERR_LEN, "%s: %s", a->out, strerror(errno));
		return -1;
	}
	struct sim_mission_plan plan;
	if (sim_mission_plan_open(md, a->custom_dir[0] ? a->custom_dir : NULL, s, pp, &plan, NULL, err) != 0)
		return -1;
	pp->version = plan.version;
	struct sim_mission_opts mo;
	sim_mission_opts_default(&mo);
	mo.cmc.fatigue[0] = pp->fatigue[0];
	mo.cmc.fatigue[1] = pp->fatigue[1];
	struct progress pr = {a->pfd, -1};
	if (a->pfd >= 0)
		signal(SIGPIPE, SIG_IGN);
	mo.progress = on_progress;
	mo.progress_ud = &pr;
	struct sim_mission_result *r = NULL;
	int rc = sim_mission_run(pp->model, plan.segs, plan.nsegs, pp->mf0, &mo, &r, err);
	sim_mission_plan_close(&plan);
	if (rc != 0)
		return -1;
	struct sim_summary sum = r->last_summary;
	sum.hbe_weight_moment_Ncm = sim_hbe_weight_moment_Ncm(pp->model, s->segments[s->nsegments - 1].has_hbe
									     ? &s->segments[s->nsegments - 1].hbe
									     : &s->hbe);
	sim_mission_summary(r, &sum);
	json_t *sj = summary_json(s, pp, 0, &sum);
	rc = write_results(a->out, pp->model, r->last_cycle, sj, sum.mission_duration_s, a->series_bin);
	if (rc == 0)
		rc = write_timeline(a->out, s, r);
	char osim[4096];
	snprintf(osim, sizeof osim, "%s/model.osim", a->out);
	if (rc == 0 && sim_osim_save(pp->model, &s->hbe, mo.cmc.reserve_opt, osim, err) != 0)
		rc = -1;
	json_decref(sj);
	sim_mission_result_free(r);
	if (rc != 0)
		snprintf(err, SIM_ERR_LEN, "%s: cannot write the results", a->out);
	return rc;
}

int hs_cmd_run(int argc, char **argv)
{
	struct run_args a;
	int rc = parse_args(argc, argv, &a);
	if (rc >= 0)
		return rc;
	const char *md = hs_models_dir();
	struct sim_setup s;
	rc = read_setup(&a, md, &s);
	json_decref(a.setup);
	if (rc != 0)
		return rc;
	/* The model: the subject's, or the user's file as it is; the
	 * percentile's strength, the level's fatigue, the activity. */
	char err[SIM_ERR_LEN];
	struct sim_prepared pp;
	/* a mission's setup activity is its first segment's: a custom one's file
	 * is beside the setup (custom_segments) */
	const char *act = s.nsegments > 0 && a.custom_file[0] ? a.custom_file : a.act_file;
	rc = sim_prepare(md, &s, a.model_file, act, &pp, err);
	if (rc != 0) {
		fprintf(stderr, "htat-sim run: %s\n", hs_osim_flags(err));
		/* a bad --model or --activity-file is the caller's argument */
		return rc == SIM_EINVAL && (a.model_file || a.act_file) ? 2 : 1;
	}
	/* Everything is valid: now the output directory may be created. */
	rc = s.nsegments > 0 ? simulate_mission(&a, &s, &pp, err) : simulate(&a, &s, &pp, err);
	if (rc != 0)
		fprintf(stderr, "htat-sim run: %s\n", err);
	sim_prepared_close(&pp);
	return rc != 0;
}
