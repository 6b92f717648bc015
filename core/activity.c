/*
 * activity.c -- activities: the torso's prescribed motion and the master
 * coordinates over time, as cubic splines, and the derivation of HTAT's
 * walk, run and prone activity files (models/activities/README.md).
 *
 * An activity is built from a table (sto.c) whose columns are "time", the
 * six torso columns (sim_torso_columns) and one column per master
 * coordinate of the model.  Every column becomes a GSL natural cubic spline
 * (gsl_interp_cspline); values, rates and accelerations are the spline and
 * its first two derivatives, at t clamped to [t0, t1].  Natural, not
 * not-a-knot: GSL's only non-periodic C2 cubic spline is the natural one
 * (it has no not-a-knot end condition), and an activity file is a filtered
 * signal sampled at 100 Hz, so the end condition's error (the second
 * derivative forced to 0 at t0 and t1) decays by a factor 2 - sqrt(3) =
 * 0.27 per knot and is below 1 % of it after four knots (40 ms); a static
 * posture is reproduced exactly, with zero rates.  The splines are
 * evaluated without a gsl_interp_accel (binary search), so evaluation
 * writes nothing and an activity may be shared between threads.
 *
 * The derivation (sim_activity_derive) turns a .trc marker table into an
 * activity: zero-phase Butterworth filtering (designed here from the
 * bilinear transform), right heel strikes, one stride, a heading rotation,
 * torso and head frames from markers, head-relative-to-torso angles split
 * between C2-T1 and skull-C2, resampling at 100 Hz; or writes the static
 * prone posture.  It is deterministic: the same input gives the same
 * table, and the header carries no time stamp or absolute path.
 *
 * Nothing here reads or writes files except sim_activity_load (through
 * sim_sto_read); nothing prints, nothing is global except constant tables.
 * Never calls GSL in a way that can reach GSL's error handler (which would
 * abort): sizes and monotonic times are checked first.
 */
#include "sim_int.h"

#include <errno.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_spline.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* sim_torso_columns (the torso columns, sim_int.h) is defined in
 * activity_check.c, which htatd links too. */

#define MIN_ROWS 3            /* a cubic spline needs three knots */
#define RANGE_TOL 1e-6        /* rad: slack on the model's ranges (%.10g rounding) */
#define PI 3.14159265358979323846
#define DEG (PI / 180.0)

/* ------------------------------------------------------------------------ */
/* the activity object                                                       */
/* ------------------------------------------------------------------------ */

struct sim_activity {
	char name[SIM_NAME_LEN];  /* activity=NAME, else the table's name */
	double t0, t1;            /* first and last knot, s */
	gsl_spline *torso[SIM_TORSO_NQ]; /* NULL: the column was absent, 0 */
	int ncoords;              /* the model's master coordinates */
	gsl_spline **coord;       /* ncoords splines, the model's order */
};

/* The boundary of the public constructors (sim.h): a, or NULL with the
 * code's magnitude in errno when rc is not 0.  Inside this file codes
 * travel as return values. */
static struct sim_activity *fail_null(int rc, struct sim_activity *a)
{
	if (rc == 0)
		return a;
	errno = -rc;
	return NULL;
}

/* Free an activity; NULL is a no-op. */
void sim_activity_free(struct sim_activity *a)
{
	if (a == NULL)
		return;
	for (int i = 0; i < SIM_TORSO_NQ; i++)
		gsl_spline_free(a->torso[i]);
	if (a->coord != NULL)
		for (int i = 0; i < a->ncoords; i++)
			gsl_spline_free(a->coord[i]);
	free(a->coord);
	free(a);
}

/* Value of "key=" in newline-separated header text: a pointer to the value
 * and its length, or NULL. */
static const char *header_value(const char *header, const char *key, size_t *len)
{
	size_t kn = strlen(key);
	for (const char *s = header; s != NULL && *s != '\0';) {
		const char *nl = strchr(s, '\n');
		const char *e = nl != NULL ? nl : s + strlen(s);
		while (s < e && (*s == ' ' || *s == '\t'))
			s++;
		if ((size_t)(e - s) > kn && memcmp(s, key, kn) == 0 && s[kn] == '=') {
			const char *v = s + kn + 1, *ve = e;
			while (ve > v && (ve[-1] == ' ' || ve[-1] == '\t' || ve[-1] == '\r'))
				ve--;
			*len = (size_t)(ve - v);
			return v;
		}
		if (nl == NULL)
			break;
		s = nl + 1;
	}
	return NULL;
}

/* One spline through (x, y) of n points: NULL when out of memory. */
static gsl_spline *make_spline(const double *x, const double *y, int n)
{
	gsl_spline *s = gsl_spline_alloc(gsl_interp_cspline, (size_t)n);
	if (s == NULL)
		return NULL;
	if (gsl_spline_init(s, x, y, (size_t)n) != GSL_SUCCESS) {
		gsl_spline_free(s);
		return NULL;
	}
	return s;
}

/* Build an activity from a table for model m (see sim.h).  Extra columns
 * are ignored; a missing torso column is 0; a missing master coordinate,
 * fewer than 3 rows, times that are not finite and strictly increasing,
 * values that are not finite, or a master coordinate outside the model's
 * range (by more than 1e-6 rad) give SIM_EINVAL naming the column and the
 * row.  0 and a new activity in *out (sim_activity_free), or the code with
 * err filled and *out NULL; sim_activity_from_table() is this with the
 * code in errno. */
static int activity_build(const struct sim_table *t, const struct sim_model *m, double stature_scale,
                          struct sim_activity **out, char *err)
{
	*out = NULL;
	if (t == NULL || m == NULL)
		return sim_error(err, SIM_EINVAL, "activity: no table or no model");
	if (!(isfinite(stature_scale) && stature_scale > 0))
		return sim_error(err, SIM_EINVAL, "stature_scale: expected a finite number > 0, got %g", stature_scale);
	if (t->ncols < 1 || t->labels == NULL || t->labels[0] == NULL || strcmp(t->labels[0], "time") != 0)
		return sim_error(err, SIM_EINVAL, "activity: the first column must be 'time'");
	if (t->nrows < MIN_ROWS)
		return sim_error(err, SIM_EINVAL, "activity: %d rows, at least %d are needed", t->nrows, MIN_ROWS);
	const int n = t->nrows;
	for (int r = 0; r < n; r++) {
		double tr = sim_table_get(t, r, 0);
		if (!isfinite(tr))
			return sim_error(err, SIM_EINVAL, "time: row %d is not finite", r + 1);
		if (r > 0 && !(tr > sim_table_get(t, r - 1, 0)))
			return sim_error(err, SIM_EINVAL, "time: not strictly increasing at row %d (%.10g after %.10g)",
			                 r + 1, tr, sim_table_get(t, r - 1, 0));
	}
	int ccol[SIM_MAX_COORDS], tcol[SIM_TORSO_NQ];
	if (m->ncoords < 0 || m->ncoords > SIM_MAX_COORDS)
		return sim_error(err, SIM_EINVAL, "model: %d master coordinates", m->ncoords);
	for (int i = 0; i < m->ncoords; i++) {
		ccol[i] = sim_table_col(t, m->coords[i].name);
		if (ccol[i] < 0)
			return sim_error(err, SIM_EINVAL,
			                 "column '%s' missing: every master coordinate of model '%s' is needed",
			                 m->coords[i].name, m->name);
	}
	for (int i = 0; i < SIM_TORSO_NQ; i++)
		tcol[i] = sim_table_col(t, sim_torso_columns[i]);

	double *x = malloc((size_t)n * sizeof(double)), *y = malloc((size_t)n * sizeof(double));
	struct sim_activity *a = calloc(1, sizeof(*a));
	if (x == NULL || y == NULL || a == NULL) {
		free(x), free(y), free(a);
		return sim_error(err, SIM_ENOMEM, "activity: out of memory");
	}
	a->ncoords = m->ncoords;
	a->coord = calloc(m->ncoords > 0 ? (size_t)m->ncoords : 1, sizeof(gsl_spline *));
	int rc = a->coord != NULL ? 0 : sim_error(err, SIM_ENOMEM, "activity: out of memory");
	for (int r = 0; r < n; r++)
		x[r] = sim_table_get(t, r, 0);
	const double deg = t->in_degrees ? DEG : 1.0;

	for (int i = 0; rc == 0 && i < SIM_TORSO_NQ; i++) {
		if (tcol[i] < 0)
			continue;
		double f = i < 3 ? deg : stature_scale;
		for (int r = 0; r < n && rc == 0; r++) {
			double v = sim_table_get(t, r, tcol[i]);
			if (!isfinite(v))
				rc = sim_error(err, SIM_EINVAL, "%s: row %d is not finite", sim_torso_columns[i], r + 1);
			y[r] = v * f;
		}
		if (rc == 0 && (a->torso[i] = make_spline(x, y, n)) == NULL)
			rc = sim_error(err, SIM_ENOMEM, "activity: out of memory");
	}
	for (int i = 0; rc == 0 && i < m->ncoords; i++) {
		const struct sim_coord *c = &m->coords[i];
		for (int r = 0; r < n && rc == 0; r++) {
			double v = sim_table_get(t, r, ccol[i]);
			if (!isfinite(v)) {
				rc = sim_error(err, SIM_EINVAL, "%s: row %d is not finite", c->name, r + 1);
				break;
			}
			y[r] = v * deg;
			if (y[r] < c->range[0] - RANGE_TOL || y[r] > c->range[1] + RANGE_TOL)
				rc = sim_error(err, SIM_EINVAL,
					       "%s: %.6g rad at t = %.10g s (row %d) is outside the model's range "
					       "[%.6g, %.6g]%s",
					       c->name, y[r], x[r], r + 1, c->range[0], c->range[1],
					       t->in_degrees ? "" : " (inDegrees=no: values are read as radians)");
		}
		if (rc == 0 && (a->coord[i] = make_spline(x, y, n)) == NULL)
			rc = sim_error(err, SIM_ENOMEM, "activity: out of memory");
	}
	free(x);
	free(y);
	if (rc != 0) {
		sim_activity_free(a);
		return rc;
	}
	a->t0 = sim_table_get(t, 0, 0);
	a->t1 = sim_table_get(t, n - 1, 0);
	size_t vl = 0;
	const char *v = header_value(t->header, "activity", &vl);
	if (v != NULL && vl > 0) {
		if (vl >= SIM_NAME_LEN)
			vl = SIM_NAME_LEN - 1;
		memcpy(a->name, v, vl);
		a->name[vl] = '\0';
	} else if (t->name[0] != '\0') {
		memcpy(a->name, t->name, sizeof a->name);
	} else {
		strcpy(a->name, "activity");
	}
	*out = a;
	return 0;
}

struct sim_activity *sim_activity_from_table(const struct sim_table *t, const struct sim_model *m, double stature_scale,
                                             char *err)
{
	struct sim_activity *a;
	int rc = activity_build(t, m, stature_scale, &a, err);
	return fail_null(rc, a);
}

/* Read an activity file and build it (see sim.h).  With stature_m > 0 the
 * header must give source_stature_m (SIM_EINVAL otherwise); stature_m <= 0
 * keeps the translations as written.  Messages start with the path. */
struct sim_activity *sim_activity_load(const char *path, const struct sim_model *m, double stature_m, char *err)
{
	char msg[SIM_ERR_LEN];
	if (path == NULL)
		return fail_null(sim_error(err, SIM_EINVAL, "path: NULL"), NULL);
	if (isnan(stature_m))
		return fail_null(sim_error(err, SIM_EINVAL, "%s: stature_m: NaN", path), NULL);
	struct sim_table *t = sim_sto_read(path, err);
	if (t == NULL)
		return NULL; /* errno and err set, err names the file */
	double scale = 1.0;
	if (stature_m > 0) {
		size_t vl = 0;
		const char *v = header_value(t->header, "source_stature_m", &vl);
		char buf[64], *end;
		double src = NAN;
		if (v != NULL && vl > 0 && vl < sizeof buf) {
			memcpy(buf, v, vl);
			buf[vl] = '\0';
			src = strtod(buf, &end);
			if (*end != '\0')
				src = NAN;
		}
		if (v == NULL) {
			sim_table_free(t);
			return fail_null(sim_error(err, SIM_EINVAL,
			                           "%s: header key source_stature_m missing (needed to scale the torso "
			                           "translations to %.4g m)",
			                           path, stature_m),
			                 NULL);
		}
		if (!(isfinite(src) && src > 0.5 && src < 2.5)) {
			sim_table_free(t);
			return fail_null(sim_error(err, SIM_EINVAL,
			                           "%s: source_stature_m: expected metres in (0.5, 2.5), got '%.*s'",
			                           path, (int)(vl > 40 ? 40 : vl), v),
			                 NULL);
		}
		scale = stature_m / src;
	}
	struct sim_activity *a;
	int rc = activity_build(t, m, scale, &a, msg);
	sim_table_free(t);
	if (rc != 0)
		rc = sim_error(err, rc, "%s: %s", path, msg);
	return fail_null(rc, a);
}

/* The activity's name (activity= of the header); owned by a. */
const char *sim_activity_name(const struct sim_activity *a)
{
	return a != NULL ? a->name : "";
}

/* First time of the activity, s. */
double sim_activity_t0(const struct sim_activity *a)
{
	return a != NULL ? a->t0 : NAN;
}

/* Last time of the activity, s. */
double sim_activity_t1(const struct sim_activity *a)
{
	return a != NULL ? a->t1 : NAN;
}

static double clamp_t(const struct sim_activity *a, double t)
{
	if (!(t >= a->t0))
		return a->t0;
	if (t > a->t1)
		return a->t1;
	return t;
}

static void eval_one(const gsl_spline *s, double t, double *q, double *qd, double *qdd)
{
	if (s == NULL) {
		*q = *qd = *qdd = 0;
		return;
	}
	*q = gsl_spline_eval(s, t, NULL);
	*qd = gsl_spline_eval_deriv(s, t, NULL);
	*qdd = gsl_spline_eval_deriv2(s, t, NULL);
}

/* Master coordinates (rad), rates and accelerations at t clamped to
 * [t0, t1] (the derivatives are those at the clamped time); NULL outputs
 * are skipped. */
void sim_activity_eval(const struct sim_activity *a, double t, double *q, double *qd, double *qdd)
{
	if (a == NULL)
		return;
	t = clamp_t(a, t);
	for (int i = 0; i < a->ncoords; i++) {
		double v, d, dd;
		eval_one(a->coord[i], t, &v, &d, &dd);
		if (q != NULL)
			q[i] = v;
		if (qd != NULL)
			qd[i] = d;
		if (qdd != NULL)
			qdd[i] = dd;
	}
}

/* Torso pose {rz, rx, ry, tx, ty, tz} of the T1 frame in ground, rates and
 * accelerations at t (clamped); a sim_torso_fn with ud = the activity. */
void sim_activity_torso(double t, double q[6], double qd[6], double qdd[6], void *ud)
{
	const struct sim_activity *a = ud;
	if (a == NULL)
		return;
	t = clamp_t(a, t);
	for (int i = 0; i < SIM_TORSO_NQ; i++) {
		double v, d, dd;
		eval_one(a->torso[i], t, &v, &d, &dd);
		if (q != NULL)
			q[i] = v;
		if (qd != NULL)
			qd[i] = d;
		if (qdd != NULL)
			qdd[i] = dd;
	}
}

/* ------------------------------------------------------------------------ */
/* zero-phase Butterworth filter                                             */
/* ------------------------------------------------------------------------ */

/* 4th-order Butterworth low-pass at fc_hz for sampling at fs_hz, as two
 * biquads {b0, b1, b2, a1, a2} (a0 = 1) in sos[0..4] and sos[5..9], from
 * the analogue prototype by the bilinear transform with the cut-off
 * pre-warped (K = tan(pi fc / fs)): each section is
 * K^2 (1 + z^-1)^2 / ((1 + 2 zeta K + K^2) + 2 (K^2 - 1) z^-1 + (1 - 2 zeta K + K^2) z^-2)
 * with 2 zeta = 2 sin(pi/8) and 2 sin(3 pi/8), the prototype's pole pairs.
 * |H(e^jw)|^2 = 1 / (1 + (tan(w/2) / K)^8): -3 dB at fc.  0, or SIM_EINVAL
 * unless 0 < fc < fs/2. */
int sim_butter4_design(double fc_hz, double fs_hz, double sos[10], char *err)
{
	if (!(isfinite(fs_hz) && fs_hz > 0))
		return sim_error(err, SIM_EINVAL, "fs: expected a sampling rate > 0 Hz, got %g", fs_hz);
	if (!(isfinite(fc_hz) && fc_hz > 0 && fc_hz < 0.5 * fs_hz))
		return sim_error(err, SIM_EINVAL, "fc: expected 0 < fc < fs/2 = %g Hz, got %g", 0.5 * fs_hz, fc_hz);
	const double K = tan(PI * fc_hz / fs_hz), K2 = K * K;
	for (int s = 0; s < 2; s++) {
		double twozeta = 2.0 * sin(PI * (2 * s + 1) / 8.0);
		double a0 = 1.0 + twozeta * K + K2;
		double *c = sos + 5 * s;
		c[0] = K2 / a0;
		c[1] = 2.0 * K2 / a0;
		c[2] = K2 / a0;
		c[3] = 2.0 * (K2 - 1.0) / a0;
		c[4] = (1.0 - twozeta * K + K2) / a0;
	}
	return 0;
}

/* One biquad over x[0..n) in place, transposed direct form II, started in
 * the steady state of a constant input x[0] (so a constant passes
 * unchanged: the sections have unit DC gain). */
static void biquad_run(const double c[5], double *x, int n)
{
	const double b0 = c[0], b1 = c[1], b2 = c[2], a1 = c[3], a2 = c[4];
	double s2 = (b2 - a2) * x[0];
	double s1 = (b1 - a1) * x[0] + s2;
	for (int i = 0; i < n; i++) {
		double in = x[i];
		double out = b0 * in + s1;
		s1 = b1 * in - a1 * out + s2;
		s2 = b2 * in - a2 * out;
		x[i] = out;
	}
}

/* Zero-phase filtering of x[0..n) into y (may be x): the two sections of
 * sos forward, then backward, over the signal extended at each end by
 * `pad` samples of odd reflection (2 x[0] - x[k], 2 x[n-1] - x[n-1-k]),
 * which continues value and slope; pad is reduced to n - 1 if larger.
 * The magnitude response is |H|^2 of one pass (-6 dB at fc), the phase 0.
 * 0; SIM_EINVAL for n < 1 or pad < 0; SIM_ENOMEM. */
int sim_filtfilt(const double sos[10], int pad, const double *x, int n, double *y, char *err)
{
	if (sos == NULL || x == NULL || y == NULL || n < 1 || pad < 0)
		return sim_error(err, SIM_EINVAL, "filtfilt: need n >= 1 samples and pad >= 0 (n %d, pad %d)", n, pad);
	if (pad > n - 1)
		pad = n - 1;
	size_t len = (size_t)n + 2 * (size_t)pad;
	double *w = malloc(len * sizeof(double));
	if (w == NULL)
		return sim_error(err, SIM_ENOMEM, "filtfilt: out of memory");
	for (int k = 1; k <= pad; k++) {
		w[pad - k] = 2.0 * x[0] - x[k];
		w[(size_t)pad + (size_t)n - 1 + (size_t)k] = 2.0 * x[n - 1] - x[n - 1 - k];
	}
	memcpy(w + pad, x, (size_t)n * sizeof(double));
	for (int pass = 0; pass < 2; pass++) {
		biquad_run(sos, w, (int)len);
		biquad_run(sos + 5, w, (int)len);
		for (size_t i = 0, j = len - 1; i < j; i++, j--) {
			double tmp = w[i];
			w[i] = w[j];
			w[j] = tmp;
		}
	}
	memmove(y, w + pad, (size_t)n * sizeof(double));
	free(w);
	return 0;
}

/* ------------------------------------------------------------------------ */
/* small vector algebra                                                      */
/* ------------------------------------------------------------------------ */

static double dot3(const double a[3], const double b[3])
{
	return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross3(const double a[3], const double b[3], double c[3])
{
	c[0] = a[1] * b[2] - a[2] * b[1];
	c[1] = a[2] * b[0] - a[0] * b[2];
	c[2] = a[0] * b[1] - a[1] * b[0];
}

static bool unit3(double v[3])
{
	double n = sqrt(dot3(v, v));
	if (!(n > 1e-9))
		return false;
	v[0] /= n, v[1] /= n, v[2] /= n;
	return true;
}

/* A frame from a primary axis and a second one made orthogonal to it.
 * primary_is_y: y = p, z = s - (s.y) y; else z = p, y = s - (s.z) z; then
 * x = y x z.  R (row-major) has the axes as columns: frame -> lab. */
static bool frame_from(const double p[3], const double s[3], bool primary_is_y, double R[9])
{
	double a[3] = {p[0], p[1], p[2]}, b[3] = {s[0], s[1], s[2]}, x[3];
	if (!unit3(a))
		return false;
	double d = dot3(a, b);
	for (int k = 0; k < 3; k++)
		b[k] -= d * a[k];
	if (!unit3(b))
		return false;
	const double *yv = primary_is_y ? a : b, *zv = primary_is_y ? b : a;
	cross3(yv, zv, x);
	for (int k = 0; k < 3; k++) {
		R[3 * k + 0] = x[k];
		R[3 * k + 1] = yv[k];
		R[3 * k + 2] = zv[k];
	}
	return true;
}

/* Body-fixed z-x-y angles of R = Rz(a) Rx(b) Ry(c): out = {a, b, c}. */
static void zxy_angles(const double R[9], double out[3])
{
	double s = R[7];
	if (s > 1)
		s = 1;
	if (s < -1)
		s = -1;
	out[0] = atan2(-R[1], R[4]);
	out[1] = asin(s);
	out[2] = atan2(-R[6], R[8]);
}

/* R = Rz(a) Rx(b) Ry(c), row-major. */
static void zxy_matrix(double a, double b, double c, double R[9])
{
	double ca = cos(a), sa = sin(a), cb = cos(b), sb = sin(b), cc = cos(c), sc = sin(c);
	/* Rz Rx */
	double A[9] = {ca, -sa * cb, sa * sb, sa, ca * cb, -ca * sb, 0, sb, cb};
	double Ry[9] = {cc, 0, sc, 0, 1, 0, -sc, 0, cc};
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			R[3 * i + j] = A[3 * i] * Ry[j] + A[3 * i + 1] * Ry[3 + j] + A[3 * i + 2] * Ry[6 + j];
}

/* C = A^T B */
static void mat_tmul(const double A[9], const double B[9], double C[9])
{
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			C[3 * i + j] = A[i] * B[j] + A[3 + i] * B[3 + j] + A[6 + i] * B[6 + j];
}

/* ------------------------------------------------------------------------ */
/* derivation: shared pieces                                                 */
/* ------------------------------------------------------------------------ */

/* Vasavada, Li & Delp 1998, Table 2: total range of motion, degrees. */
#define ROM_FE_C2T1 82.0
#define ROM_FE_SKULLC2 40.0
#define ROM_LB_C2T1 67.0
#define ROM_LB_SKULLC2 13.0
#define ROM_AR_C2T1 55.0
#define ROM_AR_SKULLC2 77.0

#define OUT_DT 0.01              /* s: output sampling, CMC's window */
#define MARKER_OFFSET_M 0.010    /* Top.Head marker centre above the vertex */
#define PRONE_NECK_FRACTION 0.90 /* prone-flat: of each extension maximum */
#define PRONE_DURATION 1.0       /* s: every static posture */

/* The prone shooting posture's inputs (models/activities/README.md, "Prone";
 * DERIVED from these: no measured prone-shooting angles were found). */
#define PRONE_UPPER_ARM_M 0.335       /* ANSUR II male mean acromion-radiale length */
#define PRONE_SHOULDER_HIP_M 0.540    /* ANSUR II male means: acromial 1441 - trochanterion 901 mm */
#define PRONE_HIP_HEIGHT_M 0.123      /* hip joint above the ground: half the male mean buttock depth 246 mm */
#define PRONE_ELBOW_HEIGHT_M 0.040    /* elbow centre above the ground */
#define PRONE_ARM_ELEVATION_DEG 52.5  /* upper arm above the ground: the middle of 45-60 deg */
#define PRONE_EYE_ELEVATION_DEG 15.0  /* eyes up in the orbits: about half the maximum 27.9 deg (Kim 2019) */

enum { MK_TOP, MK_RTEMP, MK_LTEMP, MK_STERN, MK_RACR, MK_LACR, MK_SACR, MK_RHEEL, NMK };
static const char *const marker_names[NMK] = {"Top.Head",   "R.Temple",   "L.Temple", "Sternum",
					       "R.Acromium", "L.Acromium", "V.Sacral", "R.Heel"};

/* The six master coordinates the split writes, in the order of ROM pairs. */
static const char *const split_names[6] = {"pitch2", "roll2", "yaw2", "pitch1", "roll1", "yaw1"};

struct kind_info {
	const char *kind;         /* walk, run */
	double fc_hz;             /* low-pass cut-off of each filter pass */
	const char *file;         /* the known source file's base name */
	const char *repo_path;    /* its path in opensim-org/opensim-models */
	const char *attribution;  /* who to credit */
};

static const struct kind_info kinds[] = {
	{"walk", 6.0, "subject01_walk1.trc", "Pipelines/Gait2392_Simbody/subject01_walk1.trc",
	 "OpenSim example data (Delp lab, Stanford), distributed with the OpenSim project"},
	{"run", 10.0, "subject02_running.trc", "Pipelines/Hamner/subject02_running.trc",
	 "OpenSim example data distributed with the OpenSim project; the running trial is from Hamner, Seth & "
	 "Delp 2010, Muscle contributions to propulsion and support during running, J Biomech 43(14):2709-2716"},
};

/* A header being built: key=value lines. */
struct hdr {
	char *p;
	size_t len, cap;
	bool oom;
};

static void hdr_add(struct hdr *h, const char *fmt, ...)
#if defined(__GNUC__)
	__attribute__((format(printf, 2, 3)))
#endif
	;
static void hdr_add(struct hdr *h, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(NULL, 0, fmt, ap);
	va_end(ap);
	if (h->oom || n < 0) {
		h->oom = true;
		return;
	}
	size_t need = h->len + (size_t)n + 2;
	if (need > h->cap) {
		size_t cap = h->cap > 0 ? h->cap : 1024;
		while (cap < need)
			cap *= 2;
		char *p = realloc(h->p, cap);
		if (p == NULL) {
			h->oom = true;
			return;
		}
		h->p = p;
		h->cap = cap;
	}
	if (h->len > 0)
		h->p[h->len++] = '\n';
	va_start(ap, fmt);
	vsnprintf(h->p + h->len, (size_t)n + 1, fmt, ap);
	va_end(ap);
	h->len += (size_t)n;
}

/* The output table: time, the torso columns, the model's coordinates. */
static struct sim_table *new_activity_table(const struct sim_model *m, int nrows)
{
	const char *labels[1 + SIM_TORSO_NQ + SIM_MAX_COORDS];
	labels[0] = "time";
	for (int i = 0; i < SIM_TORSO_NQ; i++)
		labels[1 + i] = sim_torso_columns[i];
	for (int i = 0; i < m->ncoords; i++)
		labels[1 + SIM_TORSO_NQ + i] = m->coords[i].name;
	return sim_table_new(1 + SIM_TORSO_NQ + m->ncoords, nrows, labels);
}

static void table_set(struct sim_table *t, int row, int col, double v)
{
	t->data[(size_t)row * (size_t)t->ncols + (size_t)col] = v;
}

/* Indices of the six split coordinates in the model, or SIM_EINVAL. */
static int find_split_coords(const struct sim_model *m, int idx[6], char *err)
{
	for (int i = 0; i < 6; i++) {
		idx[i] = sim_model_find_coord(m, split_names[i]);
		if (idx[i] < 0)
			return sim_error(err, SIM_EINVAL, "model '%s' has no master coordinate '%s'", m->name,
					 split_names[i]);
	}
	return 0;
}

/* Every coordinate column of t inside the model's ranges, or SIM_EINVAL. */
static int check_ranges(const struct sim_table *t, const struct sim_model *m, char *err)
{
	for (int i = 0; i < m->ncoords; i++) {
		const struct sim_coord *c = &m->coords[i];
		for (int r = 0; r < t->nrows; r++) {
			double v = sim_table_get(t, r, 1 + SIM_TORSO_NQ + i);
			if (!(v >= c->range[0] && v <= c->range[1]))
				return sim_error(err, SIM_EINVAL,
						 "%s: %.4f deg at t = %.3f s is outside the model's range [%.4f, %.4f] deg",
						 c->name, v / DEG, sim_table_get(t, r, 0), c->range[0] / DEG,
						 c->range[1] / DEG);
		}
	}
	return 0;
}

/* ------------------------------------------------------------------------ */
/* derivation: prone                                                         */
/* ------------------------------------------------------------------------ */

/* The skull's +x axis (the model's gaze) in ground, as an elevation above
 * horizontal in degrees, for neck coordinates q under a torso Rz(torso_rz);
 * NAN when out of memory. */
static double gaze_elevation_deg(const struct sim_model *m, const double *q, double torso_rz)
{
	double(*R)[9] = malloc((size_t)m->nbodies * sizeof(*R));
	double(*p)[3] = malloc((size_t)m->nbodies * sizeof(*p));
	if (R == NULL || p == NULL) {
		free(R), free(p);
		return NAN;
	}
	sim_model_pose(m, q, R, p);
	const double *Rs = R[m->head_body];
	double gx_t[3] = {Rs[0], Rs[3], Rs[6]}; /* skull x in the torso (T1) frame */
	double cz = cos(torso_rz), sz = sin(torso_rz);
	double gy = sz * gx_t[0] + cz * gx_t[1];
	free(R);
	free(p);
	return asin(gy > 1 ? 1 : gy < -1 ? -1 : gy) / DEG;
}

/* A static posture: PRONE_DURATION s at 100 Hz of the torso at Rz(torso_rz)
 * and the neck at q, with the header lines of hd (taken); *out is NULL on
 * failure. */
static int static_table(const struct sim_model *m, const char *name, double torso_rz, const double *q,
			struct hdr *hd, struct sim_table **out, char *err)
{
	int rc;
	*out = NULL;
	const int nrows = (int)lround(PRONE_DURATION / OUT_DT) + 1;
	struct sim_table *t = hd->oom ? NULL : new_activity_table(m, nrows);
	if (t == NULL) {
		free(hd->p);
		return sim_error(err, SIM_ENOMEM, "%s: out of memory", name);
	}
	for (int r = 0; r < nrows; r++) {
		table_set(t, r, 0, r * OUT_DT);
		table_set(t, r, 1, torso_rz);
		for (int i = 0; i < m->ncoords; i++)
			table_set(t, r, 1 + SIM_TORSO_NQ + i, q[i]);
	}
	if ((rc = check_ranges(t, m, err)) != 0) {
		free(hd->p);
		sim_table_free(t);
		return rc;
	}
	snprintf(t->name, sizeof t->name, "%s", name);
	t->header = hd->p;
	*out = t;
	return 0;
}

/* The split coordinates of the model, and every range containing 0. */
static int static_coords(const struct sim_model *m, int idx[6], char *err)
{
	int rc = find_split_coords(m, idx, err);
	if (rc != 0)
		return rc;
	for (int i = 0; i < m->ncoords; i++)
		if (!(m->coords[i].range[0] <= 0 && m->coords[i].range[1] >= 0))
			return sim_error(err, SIM_EINVAL, "%s: the range does not contain 0", m->coords[i].name);
	return 0;
}

static double stature_or_default(const struct sim_model *m)
{
	return m->stature_m > 0 ? m->stature_m : 1.755;
}

/* The prone shooting posture (models/activities/README.md, "Prone"): the
 * trunk angle from the propped-on-elbows geometry of the ANSUR II male
 * means, the line of sight brought to the horizon by the eyes and the
 * neck, the neck's share split between C2-T1 and skull-C2 in proportion to
 * the model's extension maxima.  *out is NULL on failure. */
static int derive_prone(const struct sim_model *m, struct sim_table **out, char *err)
{
	int idx[6], rc;
	*out = NULL;
	if ((rc = static_coords(m, idx, err)) != 0)
		return rc;
	/* the trunk: hip on the ground at half the buttock depth, the shoulder
	 * an upper arm above the elbow at the arm's elevation */
	const double h_shoulder = PRONE_ELBOW_HEIGHT_M + PRONE_UPPER_ARM_M * sin(PRONE_ARM_ELEVATION_DEG * DEG);
	const double trunk = asin((h_shoulder - PRONE_HIP_HEIGHT_M) / PRONE_SHOULDER_HIP_M); /* rad above horizontal */
	/* a head neutral on that trunk looks (90 deg - trunk) below the
	 * horizon; the eyes take PRONE_EYE_ELEVATION_DEG, the neck the rest */
	const double sight = PI / 2 - trunk;
	const double neck = sight - PRONE_EYE_ELEVATION_DEG * DEG;
	const double max2 = m->coords[idx[0]].range[1], max1 = m->coords[idx[3]].range[1];
	if (!(max1 > 0 && max2 > 0) || neck > max1 + max2)
		return sim_error(err, SIM_EINVAL, "prone: pitch2 and pitch1 cannot extend by %.1f deg", neck / DEG);
	double q[SIM_MAX_COORDS] = {0};
	q[idx[3]] = neck * max1 / (max1 + max2);
	q[idx[0]] = neck - q[idx[3]];
	const double torso_rz = -(PI / 2 - trunk);
	const double elev = gaze_elevation_deg(m, q, torso_rz);
	if (isnan(elev))
		return sim_error(err, SIM_ENOMEM, "prone: out of memory");

	struct hdr h = {0};
	hdr_add(&h, "activity=prone");
	hdr_add(&h, "source_stature_m=%.4f", stature_or_default(m));
	hdr_add(&h, "description=static prone shooting posture, %.2f s at %.0f Hz: propped on the elbows, trunk "
		    "%.1f deg above horizontal, head extended %.1f deg on the trunk, the eyes looking up %.0f deg "
		    "in their orbits, line of sight at the horizon (model '%s'). DERIVED, not measured: no study "
		    "measuring trunk and neck angles in prone shooting was found",
		PRONE_DURATION, 1.0 / OUT_DT, trunk / DEG, neck / DEG, PRONE_EYE_ELEVATION_DEG, m->name);
	hdr_add(&h, "generator=htat-sim derive-activity --kind prone");
	hdr_add(&h, "torso=torso_rz = %.4f deg (face down, head end raised): the torso's superior (+y) axis "
		    "%.4f deg above ground +x; torso_rx = torso_ry = 0; translations 0 (a static posture: only "
		    "the orientation matters)",
		torso_rz / DEG, trunk / DEG);
	hdr_add(&h, "torso_from_horizontal_deg=%.4f", trunk / DEG);
	hdr_add(&h, "trunk_rule=asin((h_elbow + l_upper_arm sin(arm elevation) - h_hip) / l_shoulder_hip): the "
		    "hip joint on the ground at half the buttock depth, the shoulder an upper arm above the elbow");
	hdr_add(&h, "trunk_inputs=l_upper_arm %.3f m (ANSUR II male mean acromion-radiale length), "
		    "l_shoulder_hip %.3f m (ANSUR II male means: acromial height 1441 mm - trochanterion height "
		    "901 mm), h_hip %.3f m (half the ANSUR II male mean buttock depth 246 mm), h_elbow %.3f m "
		    "(elbow centre above the ground), arm elevation %.1f deg (the middle of 45-60 deg, the upper "
		    "arm of a marksman propped with the elbow under or in front of the shoulder)",
		PRONE_UPPER_ARM_M, PRONE_SHOULDER_HIP_M, PRONE_HIP_HEIGHT_M, PRONE_ELBOW_HEIGHT_M,
		PRONE_ARM_ELEVATION_DEG);
	hdr_add(&h, "sight_rule=a target at the horizon (300 m away, eye 0.3 m up: within 0.1 deg): a head "
		    "neutral on the trunk looks 90 - %.1f = %.1f deg below it; the eyes take %.0f deg (about half "
		    "the measured maximum elevation 27.9 +- 7.6 deg, Kim et al. 2019, held for "
		    "minutes of aiming), the neck the remaining %.1f deg",
		trunk / DEG, sight / DEG, PRONE_EYE_ELEVATION_DEG, neck / DEG);
	hdr_add(&h, "neck=pitch2 = %.4f deg and pitch1 = %.4f deg: %.1f deg of extension shared in proportion to "
		    "the model's extension maxima %.1f and %.1f deg (a %.0f %% skull-C2 share; in vitro O-C2 takes "
		    "about 32 of 75 deg, Panjabi et al. 1989); roll and yaw 0; %.0f %% of the mean active "
		    "extension range 75.5 deg (AAOS, ages 20-29)",
		q[idx[0]] / DEG, q[idx[3]] / DEG, neck / DEG, max2 / DEG, max1 / DEG, 100 * max1 / (max1 + max2),
		100 * neck / (75.5 * DEG));
	hdr_add(&h, "neck_extension_total_deg=%.4f", (q[idx[0]] + q[idx[3]]) / DEG);
	hdr_add(&h, "gaze_elevation_deg=%.4f", elev);
	hdr_add(&h, "eye_elevation_deg=%.4f", PRONE_EYE_ELEVATION_DEG);
	hdr_add(&h, "line_of_sight_elevation_deg=%.4f", elev + PRONE_EYE_ELEVATION_DEG);
	hdr_add(&h, "gaze_note=the skull's +x axis (the model's gaze, from its kinematics) is %.1f deg below "
		    "horizontal; with the eyes %.0f deg up the line of sight is %.1f deg from the horizon",
		-elev, PRONE_EYE_ELEVATION_DEG, elev + PRONE_EYE_ELEVATION_DEG);
	hdr_add(&h, "sources=ANSUR II (Gordon et al. 2014, ../shared/data/anthropometry); Kim JH, Hwang S, Lim "
		    "HW, Lee WJ, Shin YU 2019, Differences in eye movement range based on age and gaze direction, "
		    "Eye, doi 10.1038/s41433-019-0376-4; Panjabi MM et al. 1989, Proc SPIE 1030, doi "
		    "10.1117/12.950491; AAOS/AMA cervical extension norms");
	return static_table(m, "prone", torso_rz, q, &h, out, err);
}

/* The flat prone posture (docs/design.md §3.2, prone-flat): torso
 * horizontal, face down, the neck at 90 % of each extension maximum; kept
 * as the named variant prone-flat for comparison. */
static int derive_prone_flat(const struct sim_model *m, struct sim_table **out, char *err)
{
	int idx[6], rc;
	*out = NULL;
	if ((rc = static_coords(m, idx, err)) != 0)
		return rc;
	double q[SIM_MAX_COORDS] = {0};
	q[idx[0]] = PRONE_NECK_FRACTION * m->coords[idx[0]].range[1];
	q[idx[3]] = PRONE_NECK_FRACTION * m->coords[idx[3]].range[1];
	const double torso_rz = -PI / 2;
	const double elev = gaze_elevation_deg(m, q, torso_rz);
	if (isnan(elev))
		return sim_error(err, SIM_ENOMEM, "prone-flat: out of memory");
	struct hdr h = {0};
	hdr_add(&h, "activity=prone-flat");
	hdr_add(&h, "source_stature_m=%.4f", stature_or_default(m));
	hdr_add(&h, "description=static flat prone posture, %.2f s at %.0f Hz: torso horizontal and face down, "
		    "neck extended at %.0f %% of each extension maximum of model '%s' (HTAT's former prone, kept "
		    "for comparison; not a posture anyone holds)",
		PRONE_DURATION, 1.0 / OUT_DT, 100 * PRONE_NECK_FRACTION, m->name);
	hdr_add(&h, "generator=htat-sim derive-activity --kind prone-flat");
	hdr_add(&h, "torso=torso_rz = -90 deg: the torso's superior (+y) axis along ground +x, its anterior (+x) "
		    "axis along ground -y (face down); torso_rx = torso_ry = 0; translations 0 (a static "
		    "posture: only the orientation matters)");
	hdr_add(&h, "torso_from_horizontal_deg=0");
	hdr_add(&h, "neck=pitch2 = %.4f deg and pitch1 = %.4f deg (%.0f %% of the range maxima %.4f and %.4f deg); "
		    "roll and yaw 0",
		q[idx[0]] / DEG, q[idx[3]] / DEG, 100 * PRONE_NECK_FRACTION, m->coords[idx[0]].range[1] / DEG,
		m->coords[idx[3]].range[1] / DEG);
	hdr_add(&h, "neck_extension_total_deg=%.4f", (q[idx[0]] + q[idx[3]]) / DEG);
	hdr_add(&h, "gaze_elevation_deg=%.4f", elev);
	hdr_add(&h, "gaze_note=the skull's +x axis is %.1f deg below horizontal: a horizontal gaze with a "
		    "horizontal torso needs 90 deg of extension, more than the model's %.1f deg (pitch2 max + "
		    "pitch1 max)",
		-elev, (m->coords[idx[0]].range[1] + m->coords[idx[3]].range[1]) / DEG);
	return static_table(m, "prone-flat", torso_rz, q, &h, out, err);
}

/* Standing: upright, still torso, the neck at the model's neutral. */
static int derive_stand(const struct sim_model *m, struct sim_table **out, char *err)
{
	int idx[6], rc;
	*out = NULL;
	if ((rc = static_coords(m, idx, err)) != 0)
		return rc;
	double q[SIM_MAX_COORDS] = {0};
	const double elev = gaze_elevation_deg(m, q, 0);
	if (isnan(elev))
		return sim_error(err, SIM_ENOMEM, "stand: out of memory");
	struct hdr h = {0};
	hdr_add(&h, "activity=stand");
	hdr_add(&h, "source_stature_m=%.4f", stature_or_default(m));
	hdr_add(&h, "description=standing still, %.2f s at %.0f Hz: torso upright and still, the neck at the "
		    "neutral posture of model '%s' (every master coordinate 0)",
		PRONE_DURATION, 1.0 / OUT_DT, m->name);
	hdr_add(&h, "generator=htat-sim derive-activity --kind stand");
	hdr_add(&h, "torso=all torso columns 0: the torso's axes are ground's (upright), no motion");
	hdr_add(&h, "torso_from_horizontal_deg=90");
	hdr_add(&h, "neck=every master coordinate 0 (the model's neutral; a measured neutral varies by 6-13 deg "
		    "between people and tasks, Newell et al. 2018, J Biomech, doi 10.1016/j.jbiomech.2018.08.012)");
	hdr_add(&h, "neck_extension_total_deg=0");
	hdr_add(&h, "gaze_elevation_deg=%.4f", elev);
	return static_table(m, "stand", 0, q, &h, out, err);
}

/* ------------------------------------------------------------------------ */
/* derivation: walk and run from markers                                     */
/* ------------------------------------------------------------------------ */

/* Right heel strikes: each swing is a maximal run of frames whose filtered
 * heel height is above the midpoint of the trial's range; its heel strike
 * is the first local minimum after the swing that lies in the lowest
 * quarter of the range, refined to sub-frame time by the vertex of the
 * parabola through the three samples.  Times into hs; returns how many
 * (the first cap are kept: 512 strikes are six minutes of running). */
static int heel_strikes(const double *h, const double *t, int n, double dt, double *hs, int cap)
{
	double lo = h[0], hi = h[0];
	for (int i = 1; i < n; i++) {
		if (h[i] < lo)
			lo = h[i];
		if (h[i] > hi)
			hi = h[i];
	}
	const double mid = lo + 0.5 * (hi - lo), low = lo + 0.25 * (hi - lo);
	int k = 0, i = 0;
	while (i < n && k < cap) {
		while (i < n && h[i] <= mid) /* to the next swing */
			i++;
		while (i < n && h[i] > mid) /* through it */
			i++;
		int j = i;
		for (; j < n - 1; j++)
			if (h[j] <= h[j - 1] && h[j] < h[j + 1] && h[j] <= low)
				break;
		if (j >= n - 1)
			break;
		double y0 = h[j - 1], y1 = h[j], y2 = h[j + 1];
		double den = y0 - 2 * y1 + y2;
		double off = den > 0 ? 0.5 * (y0 - y2) / den : 0;
		if (off > 0.5)
			off = 0.5;
		if (off < -0.5)
			off = -0.5;
		hs[k++] = t[j] + off * dt;
		i = j + 1;
	}
	return k;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y ? 1 : 0;
}

/* Trapezoid weights of samples t[0..n) over [t0, t_{n-1}], divided by the span. */
static void trap_weights(const double *t, int n, double *w)
{
	double span = t[n - 1] - t[0];
	for (int i = 0; i < n; i++) {
		double a = i > 0 ? t[i] - t[i - 1] : 0, b = i < n - 1 ? t[i + 1] - t[i] : 0;
		w[i] = 0.5 * (a + b) / span;
	}
}

static double wmean(const double *v, const double *w, int n)
{
	double s = 0;
	for (int i = 0; i < n; i++)
		s += w[i] * v[i];
	return s;
}

static double p2p(const double *v, int n)
{
	double lo = v[0], hi = v[0];
	for (int i = 1; i < n; i++) {
		if (v[i] < lo)
			lo = v[i];
		if (v[i] > hi)
			hi = v[i];
	}
	return hi - lo;
}

/* Working storage of one derivation, freed in one place, and what each
 * step finds for the next ones and for the header. */
struct gait_work {
	const struct kind_info *ki;
	const char *source;     /* the input's name, for messages and the header */
	int n;                  /* trial frames */
	double dt, fs;          /* the trial's uniform sampling, s and Hz */
	double *T;              /* the trial's times on that grid, n */
	int pad;                /* filter padding at each end, samples */
	double *filt[NMK][3];   /* filtered trial signals, n samples */
	gsl_spline *sp[NMK][3]; /* their interpolants over the whole trial */
	double hs[512];         /* right heel strikes, s */
	int nhs;
	int nstr, best;         /* strides, and the one taken */
	double median;          /* median stride duration, s */
	double ts, te, Tc;      /* the stride's start, end and duration, s */
	int N;                  /* output frames */
	double *tout;           /* output times from the cycle start, N */
	double *w;              /* trapezoid weights, N */
	double (*mk)[NMK][3];   /* markers at the output times, lab then heading frame */
	double heading_deg;     /* mean heading of the torso, about +y of the lab */
	double *col[SIM_TORSO_NQ + 6]; /* torso q, then head-relative pitch, roll, yaw */
	double mean_rm[5];             /* the means removed: torso pitch, roll, head-relative angles */
	double ry_mean;                /* mean torso yaw (kept) */
	double *headv, *topv;   /* head centroid and Top.Head heights, N */
};

static void gait_work_free(struct gait_work *g)
{
	for (int k = 0; k < NMK; k++)
		for (int a = 0; a < 3; a++) {
			free(g->filt[k][a]);
			gsl_spline_free(g->sp[k][a]);
		}
	free(g->tout);
	free(g->w);
	free(g->mk);
	for (int i = 0; i < SIM_TORSO_NQ + 6; i++)
		free(g->col[i]);
	free(g->headv);
	free(g->topv);
	free(g->T);
}

/* Uniform sampling: the time column within a quarter sample of a grid
 * (the walking file's times are rounded to 1 ms); g->T is that grid. */
static int gait_grid(struct gait_work *g, const struct sim_table *trc, char *err)
{
	const char *source = g->source;
	const int n = trc->nrows;
	double *tt = malloc((size_t)n * sizeof(double));
	if (tt == NULL)
		return sim_error(err, SIM_ENOMEM, "out of memory");
	g->T = tt;
	for (int i = 0; i < n; i++)
		tt[i] = sim_table_get(trc, i, 0);
	const double dt = (tt[n - 1] - tt[0]) / (n - 1);
	if (!(isfinite(dt) && dt > 0))
		return sim_error(err, SIM_EINVAL, "%s: time: not increasing", source);
	for (int i = 0; i < n; i++) {
		if (!(fabs(tt[i] - (tt[0] + i * dt)) <= 0.25 * dt))
			return sim_error(err, SIM_EINVAL, "%s: time: frame %d at %.6g s is off the uniform %.6g s grid",
			                 source, i + 1, tt[i], dt);
		tt[i] = tt[0] + i * dt;
	}
	g->n = n;
	g->dt = dt;
	g->fs = 1.0 / dt;
	return 0;
}

/* Every marker coordinate, zero-phase filtered, and its spline over the trial. */
static int gait_filter(struct gait_work *g, const struct sim_table *trc, char *err)
{
	const char *source = g->source;
	const int n = g->n;
	const double *T = g->T;
	double sos[10];
	int rc;
	if ((rc = sim_butter4_design(g->ki->fc_hz, g->fs, sos, err)) != 0)
		return rc;
	const int pad = (int)ceil(3.0 * g->fs / g->ki->fc_hz);
	g->pad = pad;
	for (int k = 0; k < NMK; k++) {
		for (int a = 0; a < 3; a++) {
			char lab[64];
			snprintf(lab, sizeof lab, "%s.%c", marker_names[k], "XYZ"[a]);
			int c = sim_table_col(trc, lab);
			if (c < 0)
				return sim_error(err, SIM_EINVAL, "%s: marker '%s' missing (column %s)", source,
				                 marker_names[k], lab);
			double *v = malloc((size_t)n * sizeof(double));
			if (v == NULL)
				return sim_error(err, SIM_ENOMEM, "out of memory");
			g->filt[k][a] = v;
			for (int i = 0; i < n; i++) {
				v[i] = sim_table_get(trc, i, c);
				if (!isfinite(v[i]))
					return sim_error(
					    err, SIM_EINVAL,
					    "%s: marker '%s' missing at frame %d (t = %.4g s): gaps are not "
					    "filled",
					    source, marker_names[k], i + 1, T[i]);
			}
			if ((rc = sim_filtfilt(sos, pad, v, n, v, err)) != 0)
				return rc;
			if ((g->sp[k][a] = make_spline(T, v, n)) == NULL)
				return sim_error(err, SIM_ENOMEM, "out of memory");
		}
	}
	return 0;
}

/* Heel strikes, and the stride closest to the median duration. */
static int gait_stride(struct gait_work *g, char *err)
{
	g->nhs = heel_strikes(g->filt[MK_RHEEL][1], g->T, g->n, g->dt, g->hs, 512);
	const int nhs = g->nhs;
	const double *hs = g->hs;
	if (nhs < 2)
		return sim_error(
		    err, SIM_EINVAL,
		    "%s: %d right heel strike%s (R.Heel height minima after a swing): a full stride needs two",
		    g->source, nhs, nhs == 1 ? "" : "s");
	const int nstr = nhs - 1;
	double dur[511], sorted[511];
	for (int i = 0; i < nstr; i++)
		dur[i] = sorted[i] = hs[i + 1] - hs[i];
	qsort(sorted, (size_t)nstr, sizeof(double), cmp_double);
	const double median = nstr % 2 ? sorted[nstr / 2] : 0.5 * (sorted[nstr / 2 - 1] + sorted[nstr / 2]);
	int best = 0;
	for (int i = 1; i < nstr; i++)
		if (fabs(dur[i] - median) < fabs(dur[best] - median))
			best = i;
	g->nstr = nstr;
	g->best = best;
	g->median = median;
	g->ts = hs[best];
	g->te = hs[best + 1];
	g->Tc = g->te - g->ts;
	return 0;
}

/* Output times 0, 0.01, ... and the cycle end itself; the markers there. */
static int gait_resample(struct gait_work *g, char *err)
{
	const double Tc = g->Tc, ts = g->ts, *T = g->T;
	const int n = g->n;
	int N = (int)floor(Tc / OUT_DT + 1e-9) + 1;
	bool extra = Tc - (N - 1) * OUT_DT > 1e-9;
	N += extra;
	g->N = N;
	g->tout = malloc((size_t)N * sizeof(double));
	g->w = malloc((size_t)N * sizeof(double));
	g->mk = malloc((size_t)N * sizeof(*g->mk));
	g->headv = malloc((size_t)N * sizeof(double));
	g->topv = malloc((size_t)N * sizeof(double));
	for (int i = 0; i < SIM_TORSO_NQ + 6; i++)
		g->col[i] = malloc((size_t)N * sizeof(double));
	for (int i = 0; i < SIM_TORSO_NQ + 6; i++)
		if (g->col[i] == NULL)
			return sim_error(err, SIM_ENOMEM, "out of memory");
	if (g->tout == NULL || g->w == NULL || g->mk == NULL || g->headv == NULL || g->topv == NULL)
		return sim_error(err, SIM_ENOMEM, "out of memory");
	for (int i = 0; i < N; i++)
		g->tout[i] = extra && i == N - 1 ? Tc : i * OUT_DT;
	trap_weights(g->tout, N, g->w);
	for (int i = 0; i < N; i++) {
		double tl = ts + g->tout[i];
		if (tl > T[n - 1])
			tl = T[n - 1];
		for (int k = 0; k < NMK; k++)
			for (int a = 0; a < 3; a++)
				g->mk[i][k][a] = gsl_spline_eval(g->sp[k][a], tl, NULL);
	}
	return 0;
}

/* Heading: the mean horizontal direction of the torso's x axis; the
 * markers are turned so that it is +x. */
static int gait_heading(struct gait_work *g, char *err)
{
	const int N = g->N;
	double hsum[3] = {0, 0, 0};
	for (int i = 0; i < N; i++) {
		double amid[3], up[3], lr[3], R[9];
		for (int a = 0; a < 3; a++) {
			amid[a] = 0.5 * (g->mk[i][MK_RACR][a] + g->mk[i][MK_LACR][a]);
			up[a] = amid[a] - g->mk[i][MK_SACR][a];
			lr[a] = g->mk[i][MK_RACR][a] - g->mk[i][MK_LACR][a];
		}
		if (!frame_from(up, lr, true, R))
			return sim_error(err, SIM_EINVAL, "%s: torso markers degenerate at t = %.3f s", g->source,
			                 g->ts + g->tout[i]);
		double hx = R[0], hz = R[6], hn = sqrt(hx * hx + hz * hz);
		if (hn > 1e-9) {
			hsum[0] += g->w[i] * hx / hn;
			hsum[2] += g->w[i] * hz / hn;
		}
	}
	double hn = sqrt(hsum[0] * hsum[0] + hsum[2] * hsum[2]);
	if (!(hn > 1e-6))
		return sim_error(err, SIM_EINVAL, "%s: no mean torso heading", g->source);
	const double H[9] = {hsum[0] / hn, 0, hsum[2] / hn, 0, 1, 0, -hsum[2] / hn, 0, hsum[0] / hn};
	g->heading_deg = atan2(-hsum[2], hsum[0]) / DEG; /* about +y, lab */
	for (int i = 0; i < N; i++)
		for (int k = 0; k < NMK; k++) {
			double v[3];
			for (int a = 0; a < 3; a++)
				v[a] = H[3 * a] * g->mk[i][k][0] + H[3 * a + 1] * g->mk[i][k][1] +
				       H[3 * a + 2] * g->mk[i][k][2];
			memcpy(g->mk[i][k], v, sizeof v);
		}
	return 0;
}

/* Torso and head frames at every output time: the torso's angles and
 * acromion midpoint, the head's angles relative to the torso, the head
 * heights; then the cycle means of torso pitch and roll and of the
 * head-relative angles removed. */
static int gait_angles(struct gait_work *g, char *err)
{
	const int N = g->N;
	double stern_ant = 0;
	for (int i = 0; i < N; i++) {
		double amid[3], up[3], lr[3], tmid[3], hup[3], hlr[3], Rt[9], Rh[9], Rr[9], ang[3];
		for (int a = 0; a < 3; a++) {
			amid[a] = 0.5 * (g->mk[i][MK_RACR][a] + g->mk[i][MK_LACR][a]);
			up[a] = amid[a] - g->mk[i][MK_SACR][a];
			lr[a] = g->mk[i][MK_RACR][a] - g->mk[i][MK_LACR][a];
			tmid[a] = 0.5 * (g->mk[i][MK_RTEMP][a] + g->mk[i][MK_LTEMP][a]);
			hup[a] = g->mk[i][MK_TOP][a] - tmid[a];
			hlr[a] = g->mk[i][MK_RTEMP][a] - g->mk[i][MK_LTEMP][a];
		}
		if (!frame_from(up, lr, true, Rt) || !frame_from(hlr, hup, false, Rh))
			return sim_error(err, SIM_EINVAL, "%s: torso or head markers degenerate at t = %.3f s",
			                 g->source, g->ts + g->tout[i]);
		double sv[3] = {g->mk[i][MK_STERN][0] - amid[0], g->mk[i][MK_STERN][1] - amid[1],
		                g->mk[i][MK_STERN][2] - amid[2]};
		stern_ant += g->w[i] * (sv[0] * Rt[0] + sv[1] * Rt[3] + sv[2] * Rt[6]);
		if (fabs(Rt[7]) > 0.99)
			return sim_error(err, SIM_EINVAL, "%s: torso roll near 90 deg at t = %.3f s", g->source,
			                 g->ts + g->tout[i]);
		zxy_angles(Rt, ang);
		g->col[0][i] = ang[0];
		g->col[1][i] = ang[1];
		g->col[2][i] = ang[2];
		g->col[3][i] = amid[0];
		g->col[4][i] = amid[1];
		g->col[5][i] = amid[2];
		mat_tmul(Rt, Rh, Rr);
		zxy_angles(Rr, ang);
		g->col[6][i] = ang[0];
		g->col[7][i] = ang[1];
		g->col[8][i] = ang[2];
		g->headv[i] = (g->mk[i][MK_TOP][1] + g->mk[i][MK_RTEMP][1] + g->mk[i][MK_LTEMP][1]) / 3.0;
		g->topv[i] = g->mk[i][MK_TOP][1];
	}
	if (!(stern_ant > 0))
		return sim_error(err, SIM_EINVAL,
		                 "%s: the sternum is not anterior of the acromia (%.3f m): is the lab frame Y up with "
		                 "the markers named as expected?",
		                 g->source, stern_ant);

	/* mean removal: torso pitch and roll, the three head-relative angles */
	const int rm_cols[5] = {0, 1, 6, 7, 8};
	for (int j = 0; j < 5; j++) {
		double *v = g->col[rm_cols[j]];
		g->mean_rm[j] = wmean(v, g->w, N);
		for (int i = 0; i < N; i++)
			v[i] -= g->mean_rm[j];
	}
	g->ry_mean = wmean(g->col[2], g->w, N);
	return 0;
}

/* T1 from the head: place T1 so that the model's skull centre of mass,
 * posed with the frame's neck angles and turned by the torso's final
 * orientation, sits at the measured head point (the mean of Top.Head and
 * the temples).  The head's motion is what loads the neck; an acromion
 * midpoint rides on the shoulder girdle instead (arm swing) and made the
 * model's skull move 44 / 100 mm where the head moved 53 / 88 mm.  The
 * first frame's horizontal position is then subtracted. */
static int gait_place_t1(struct gait_work *g, const struct sim_model *m, const int idx[6], char *err)
{
	const int N = g->N;
	const double fe0 = ROM_FE_C2T1 + ROM_FE_SKULLC2, lb0 = ROM_LB_C2T1 + ROM_LB_SKULLC2,
	             ar0 = ROM_AR_C2T1 + ROM_AR_SKULLC2;
	const double sh[3] = {ROM_FE_C2T1 / fe0, ROM_LB_C2T1 / lb0, ROM_AR_C2T1 / ar0};
	double(*PR)[9] = malloc((size_t)m->nbodies * sizeof *PR);
	double(*PP)[3] = malloc((size_t)m->nbodies * sizeof *PP);
	if (PR == NULL || PP == NULL) {
		free(PR);
		free(PP);
		return sim_error(err, SIM_ENOMEM, "out of memory");
	}
	const int sk = m->head_body;
	for (int i = 0; i < N; i++) {
		double q[SIM_MAX_COORDS] = {0}, Rt[9], c[3], hp[3];
		for (int j = 0; j < 3; j++) {
			q[idx[j]] = sh[j] * g->col[6 + j][i];
			q[idx[3 + j]] = (1 - sh[j]) * g->col[6 + j][i];
		}
		sim_model_pose(m, q, PR, PP);
		for (int a = 0; a < 3; a++) {
			c[a] = PP[sk][a] + PR[sk][3 * a] * m->bodies[sk].com[0] +
			       PR[sk][3 * a + 1] * m->bodies[sk].com[1] + PR[sk][3 * a + 2] * m->bodies[sk].com[2];
			hp[a] = (g->mk[i][MK_TOP][a] + g->mk[i][MK_RTEMP][a] + g->mk[i][MK_LTEMP][a]) / 3.0;
		}
		zxy_matrix(g->col[0][i], g->col[1][i], g->col[2][i], Rt);
		for (int a = 0; a < 3; a++)
			g->col[3 + a][i] = hp[a] - (Rt[3 * a] * c[0] + Rt[3 * a + 1] * c[1] + Rt[3 * a + 2] * c[2]);
	}
	free(PR);
	free(PP);
	const double x0 = g->col[3][0], z0 = g->col[5][0];
	for (int i = 0; i < N; i++) {
		g->col[3][i] -= x0;
		g->col[5][i] -= z0;
	}
	return 0;
}

/* The activity table: torso columns, the head-relative angles split
 * between C2-T1 and skull-C2 by their ranges of motion; checked against
 * the model's ranges.  *out is NULL on failure. */
static int gait_table(const struct gait_work *g, const struct sim_model *m, const int idx[6], struct sim_table **out,
                      char *err)
{
	const int N = g->N;
	int rc;
	*out = NULL;
	struct sim_table *t = new_activity_table(m, N);
	if (t == NULL)
		return sim_error(err, SIM_ENOMEM, "out of memory");
	const double fe = ROM_FE_C2T1 + ROM_FE_SKULLC2, lb = ROM_LB_C2T1 + ROM_LB_SKULLC2,
		     ar = ROM_AR_C2T1 + ROM_AR_SKULLC2;
	const double share2[3] = {ROM_FE_C2T1 / fe, ROM_LB_C2T1 / lb, ROM_AR_C2T1 / ar};
	for (int i = 0; i < N; i++) {
		table_set(t, i, 0, g->tout[i]);
		for (int k = 0; k < SIM_TORSO_NQ; k++)
			table_set(t, i, 1 + k, g->col[k][i]);
		for (int j = 0; j < 3; j++) {
			double v = g->col[6 + j][i];
			table_set(t, i, 1 + SIM_TORSO_NQ + idx[j], share2[j] * v);
			table_set(t, i, 1 + SIM_TORSO_NQ + idx[3 + j], (1 - share2[j]) * v);
		}
	}
	if ((rc = check_ranges(t, m, err)) != 0) {
		sim_table_free(t);
		return rc;
	}
	*out = t;
	return 0;
}

/* The table's name and header: provenance, every rule of the derivation
 * and the figures it found (models/activities/README.md). */
static int gait_header(const struct gait_work *g, struct sim_table *t, char *err)
{
	const struct kind_info *ki = g->ki;
	const char *source = g->source;
	const int n = g->n, N = g->N, nhs = g->nhs, nstr = g->nstr, best = g->best, pad = g->pad;
	const double *T = g->T, *hs = g->hs, *mean_rm = g->mean_rm;
	const double fs = g->fs, median = g->median, ts = g->ts, te = g->te, Tc = g->Tc;
	const double heading_deg = g->heading_deg, ry_mean = g->ry_mean;

	/* figures */
	const double head_exc = p2p(g->headv, N), top_exc = p2p(g->topv, N);
	double top_max = g->topv[0];
	for (int i = 1; i < N; i++)
		if (g->topv[i] > top_max)
			top_max = g->topv[i];
	const double stature = top_max - MARKER_OFFSET_M;
	double t1pitch_p2p = p2p(g->col[0], N), relpitch_p2p = p2p(g->col[6], N);

	bool known = strcmp(source, ki->file) == 0;
	snprintf(t->name, sizeof t->name, "%s", ki->kind);
	struct hdr h = {0};
	hdr_add(&h, "activity=%s", ki->kind);
	hdr_add(&h, "source_stature_m=%.4f", stature);
	hdr_add(&h, "description=one %s gait cycle, right heel strike to right heel strike, %.0f Hz: torso pose "
		    "of T1 in ground and the six master coordinates (head relative to torso)",
		ki->kind, 1.0 / OUT_DT);
	hdr_add(&h, "generator=htat-sim derive-activity --trc %s --kind %s", source, ki->kind);
	hdr_add(&h, "source_file=%s", source);
	if (known) {
		hdr_add(&h, "source_repository=https://github.com/opensim-org/opensim-models commit 20a888b, %s",
			ki->repo_path);
		hdr_add(&h, "attribution=%s", ki->attribution);
	} else {
		hdr_add(&h, "source_repository=unknown (not the OpenSim example file %s)", ki->file);
	}
	hdr_add(&h, "source_frames=%d at %.6g Hz (%.6g to %.6g s)", n, fs, T[0], T[n - 1]);
	hdr_add(&h, "markers=Top.Head R.Temple L.Temple (head), V.Sacral R.Acromium L.Acromium Sternum (torso), "
		    "R.Heel (events)");
	hdr_add(&h, "filter=4th-order Butterworth low-pass (two biquads from the bilinear transform, cut-off "
		    "pre-warped), run forward and backward (zero phase, -6 dB at the cut-off), %d samples of odd "
		    "reflection padding at each end, on every marker coordinate before any other step",
		pad);
	hdr_add(&h, "cutoff_hz=%.6g", ki->fc_hz);
	hdr_add(&h, "event_rule=right heel strike = first local minimum of the filtered R.Heel height after a "
		    "swing (a run of frames above the midpoint of the trial's heel height range) that lies in the "
		    "lowest quarter of that range, refined by a parabola through three samples");
	{
		char list[2048];
		size_t off = 0;
		for (int i = 0; i < nhs && off < sizeof list - 16; i++)
			off += (size_t)snprintf(list + off, sizeof list - off, "%s%.4f", i ? " " : "", hs[i]);
		hdr_add(&h, "heel_strikes_s=%s", list);
	}
	hdr_add(&h, "stride=%d of %d (the stride closest to the median duration %.4f s): %.4f to %.4f s of the "
		    "source",
		best + 1, nstr, median, ts, te);
	hdr_add(&h, "stride_time_s=%.4f", Tc);
	hdr_add(&h, "cadence_steps_per_min=%.2f", 120.0 / Tc);
	hdr_add(&h, "resampling=natural cubic spline through the filtered 60 Hz markers, at t = 0, 0.01, ... s "
		    "from the heel strike and at the cycle end itself");
	hdr_add(&h, "lab_frame=Y up; rotated by %.3f deg about +y so that the cycle's mean horizontal heading "
		    "of the torso's anterior axis is +x, z to the right",
		-heading_deg);
	hdr_add(&h, "torso_frame=y from V.Sacral to the acromion midpoint, z from L.Acromium to R.Acromium made "
		    "orthogonal, x = y cross z (the sternum is on +x); angles body-fixed z-x-y, R = Rz(rz) Rx(rx) "
		    "Ry(ry)");
	hdr_add(&h, "t1_point=T1 placed so that the model's skull centre of mass (posed with the frame's neck "
		    "angles, turned by the torso's orientation) sits at the measured head point, the mean of "
		    "Top.Head and the temples (the markers have no C7/T1 marker); torso_tx "
		    "and torso_tz have the first frame's horizontal position subtracted, torso_ty is the height "
		    "above the lab floor");
	hdr_add(&h, "head_frame=z from L.Temple to R.Temple, y from the temple midpoint to Top.Head made "
		    "orthogonal, x = y cross z; R_rel = R_torso^T R_head, body-fixed z-x-y angles (pitch, roll, yaw)");
	hdr_add(&h, "mean_removed_deg=torso pitch %.3f, torso roll %.3f, head-relative pitch %.3f, roll %.3f, "
		    "yaw %.3f (cycle means, trapezoid-weighted, subtracted: marker placement makes the absolute "
		    "angles meaningless); torso yaw kept (mean %.3f)",
		mean_rm[0] / DEG, mean_rm[1] / DEG, mean_rm[2] / DEG, mean_rm[3] / DEG, mean_rm[4] / DEG,
		ry_mean / DEG);
	hdr_add(&h, "split_rule=head-relative angles shared between C2-T1 and skull-C2 in proportion to their "
		    "total range of motion (Vasavada, Li & Delp 1998, Table 2): pitch2/pitch1 = 82/40, "
		    "roll2/roll1 = 67/13, yaw2/yaw1 = 55/77 deg");
	hdr_add(&h, "stature_rule=source_stature_m = the highest filtered Top.Head height of the cycle (walking "
		    "mid-stance, running mid-flight: the phase nearest upright standing) minus %.3f m (the marker "
		    "centre above the vertex)",
		MARKER_OFFSET_M);
	hdr_add(&h, "head_vertical_excursion_m=%.4f", head_exc);
	hdr_add(&h, "head_point=mean of Top.Head, R.Temple and L.Temple (filtered, peak to peak over the cycle)");
	hdr_add(&h, "top_head_vertical_excursion_m=%.4f", top_exc);
	hdr_add(&h, "torso_pitch_p2p_deg=%.3f", t1pitch_p2p / DEG);
	hdr_add(&h, "head_relative_pitch_p2p_deg=%.3f", relpitch_p2p / DEG);
	hdr_add(&h, "units=s, rad, m (inDegrees=no)");
	if (h.oom) {
		free(h.p);
		return sim_error(err, SIM_ENOMEM, "out of memory");
	}
	t->header = h.p;
	return 0;
}

/* Walk or run from a marker table: grid, filter, stride, resampling,
 * heading, frames and angles, T1 placement, the table and its header. */
static int derive_gait(const struct kind_info *ki, const struct sim_table *trc, const char *source,
                       const struct sim_model *m, struct sim_table **out, char *err)
{
	struct gait_work g;
	memset(&g, 0, sizeof g);
	g.ki = ki;
	g.source = source;
	struct sim_table *t = NULL;
	int idx[6], rc;
	*out = NULL;
	if ((rc = find_split_coords(m, idx, err)) != 0)
		return rc;
	if (trc == NULL || trc->ncols < 2 || trc->labels == NULL || strcmp(trc->labels[0], "time") != 0)
		return sim_error(err, SIM_EINVAL, "%s: not a marker table with a time column", source);
	if (trc->nrows < 16)
		return sim_error(err, SIM_EINVAL, "%s: %d frames, too few for a gait cycle", source, trc->nrows);
	rc = gait_grid(&g, trc, err);
	if (rc == 0)
		rc = gait_filter(&g, trc, err);
	if (rc == 0)
		rc = gait_stride(&g, err);
	if (rc == 0)
		rc = gait_resample(&g, err);
	if (rc == 0)
		rc = gait_heading(&g, err);
	if (rc == 0)
		rc = gait_angles(&g, err);
	if (rc == 0)
		rc = gait_place_t1(&g, m, idx, err);
	if (rc == 0)
		rc = gait_table(&g, m, idx, &t, err);
	if (rc == 0)
		rc = gait_header(&g, t, err);
	gait_work_free(&g);
	if (rc != 0) {
		sim_table_free(t);
		return rc;
	}
	*out = t;
	return 0;
}

/* sim_activity_derive(), returning the code; *out is NULL on failure. */
static int activity_derive(const char *kind, const struct sim_table *trc, const char *source, const struct sim_model *m,
                           struct sim_table **out, char *err)
{
	*out = NULL;
	if (kind == NULL || m == NULL)
		return sim_error(err, SIM_EINVAL, "derive: no kind or no model");
	if (strcmp(kind, "prone") == 0)
		return derive_prone(m, out, err);
	if (strcmp(kind, "prone-flat") == 0)
		return derive_prone_flat(m, out, err);
	if (strcmp(kind, "stand") == 0)
		return derive_stand(m, out, err);
	for (size_t i = 0; i < sizeof kinds / sizeof kinds[0]; i++)
		if (strcmp(kind, kinds[i].kind) == 0) {
			if (trc == NULL)
				return sim_error(err, SIM_EINVAL, "derive: kind %s needs a marker table", kind);
			if (source == NULL)
				source = trc->name;
			return derive_gait(&kinds[i], trc, source, m, out, err);
		}
	return sim_error(err, SIM_EINVAL, "kind: expected walk, run, prone, prone-flat or stand, got '%s'", kind);
}

/* Derive an activity table: kind "walk" or "run" from a .trc marker table
 * (sim_trc_read) whose file's base name is `source` (recorded in the
 * header; NULL = trc->name), or "prone" (trc ignored, may be NULL).  The
 * model gives the master coordinates and their ranges; a coordinate
 * outside its range is an error.  New table (sim_table_free; write it with
 * sim_sto_write) or NULL with err and errno set: SIM_EINVAL for an unknown
 * kind, missing markers, marker gaps, no full stride, a model without
 * pitch2 ... yaw1; SIM_ENOMEM. */
struct sim_table *sim_activity_derive(const char *kind, const struct sim_table *trc, const char *source,
				      const struct sim_model *m, char *err)
{
	struct sim_table *t;
	int rc = activity_derive(kind, trc, source, m, &t, err);
	if (rc != 0)
		errno = -rc; /* sim.h: a constructor's code, for the caller */
	return t;
}

/* ------------------------------------------------------------------------ */
/* frames: the activity drawn in the sagittal plane                          */
/* ------------------------------------------------------------------------ */

static int joint_of(const struct sim_model *m, int body)
{
	for (int j = 0; j < m->nbodies; j++)
		if (m->joints[j].child == body)
			return j;
	return -1;
}

/* Frames of the activity in the sagittal plane (see sim.h). */
int sim_activity_frames(const struct sim_model *m, const struct sim_activity *a, const double *hbe_com_m, double dt,
			struct sim_frames **out, char *err)
{
	*out = NULL;
	if (!(dt > 0) || !isfinite(dt))
		return sim_error(err, SIM_EINVAL, "frames: dt must be positive");
	if (hbe_com_m && !(isfinite(hbe_com_m[0]) && isfinite(hbe_com_m[1]) && isfinite(hbe_com_m[2])))
		return sim_error(err, SIM_EINVAL, "frames: hbe_com_m must be finite");
	/* the chain skull -> ... -> the base joint's child */
	int chain[64], nchain = 0;
	const int base_child = m->joints[m->base_joint].child;
	for (int b = m->head_body; b >= 0 && nchain < 64;) {
		chain[nchain++] = b;
		if (b == base_child)
			break;
		int j = joint_of(m, b);
		b = j >= 0 ? m->joints[j].parent : -1;
	}
	if (nchain == 0 || chain[nchain - 1] != base_child)
		return sim_error(err, SIM_EINVAL, "frames: no chain of bodies from the skull to the base joint");
	const double t0 = sim_activity_t0(a), t1 = sim_activity_t1(a);
	const int nframes = (int)floor((t1 - t0) / dt + 1e-9) + 1;
	const int npoints = 1 + (nchain - 1) + 1 + 1 + (hbe_com_m ? 1 : 0);
	if (nframes < 1 || nframes > 100000)
		return sim_error(err, SIM_EINVAL, "frames: %d frames is out of range", nframes);
	struct sim_frames *f = calloc(1, sizeof *f);
	double(*R)[9] = malloc((size_t)m->nbodies * sizeof *R);
	double(*p)[3] = malloc((size_t)m->nbodies * sizeof *p);
	if (f) {
		f->names = calloc((size_t)npoints, sizeof *f->names);
		f->xy = malloc((size_t)nframes * (size_t)npoints * 2 * sizeof *f->xy);
		f->torso = malloc((size_t)nframes * 12 * sizeof *f->torso);
		f->skull = malloc((size_t)nframes * 12 * sizeof *f->skull);
	}
	if (!f || !f->names || !f->xy || !f->torso || !f->skull || !R || !p) {
		sim_frames_free(f);
		free(R);
		free(p);
		return sim_error(err, SIM_ENOMEM, "frames: out of memory");
	}
	f->nframes = nframes;
	f->npoints = npoints;
	f->dt = dt;
	int k = 0;
	snprintf(f->names[k++], SIM_NAME_LEN, "T1");
	for (int c = nchain - 1; c >= 1; c--) {
		const char *bn = m->bodies[chain[c]].name;
		if (strncmp(bn, "cerv", 4) == 0 && bn[4])
			snprintf(f->names[k++], SIM_NAME_LEN, "C%s", bn + 4);
		else
			snprintf(f->names[k++], SIM_NAME_LEN, "%s", bn);
	}
	snprintf(f->names[k++], SIM_NAME_LEN, "C0");
	snprintf(f->names[k++], SIM_NAME_LEN, "head");
	if (hbe_com_m)
		snprintf(f->names[k++], SIM_NAME_LEN, "hbe");

	const struct sim_joint *bj = &m->joints[m->base_joint];
	const int sk = m->head_body;
	memcpy(f->head_com, m->bodies[sk].com, sizeof f->head_com);
	for (int i = 0; i < nframes; i++) {
		double t = t0 + i * dt, q[SIM_MAX_COORDS] = {0}, tq[6], Rt[9];
		if (t > t1)
			t = t1;
		sim_activity_eval(a, t, q, NULL, NULL);
		sim_activity_torso(t, tq, NULL, NULL, (void *)a);
		zxy_matrix(tq[0], tq[1], tq[2], Rt);
		sim_model_pose(m, q, R, p);
		double pts[80][3];
		int n = 0;
		/* a point x in body b's frame, in the model's root frame */
		const double *loc;
#define BODY_POINT(b, x)                                                                                      \
	do {                                                                                                  \
		for (int a_ = 0; a_ < 3; a_++)                                                                \
			pts[n][a_] = p[b][a_] + R[b][3 * a_] * (x)[0] + R[b][3 * a_ + 1] * (x)[1] +           \
				     R[b][3 * a_ + 2] * (x)[2];                                               \
		n++;                                                                                          \
	} while (0)
		loc = bj->child_loc;
		BODY_POINT(bj->child, loc);
		for (int c = nchain - 1; c >= 1; c--) {
			const double zero[3] = {0, 0, 0};
			BODY_POINT(chain[c], zero);
		}
		int sj = joint_of(m, sk);
		loc = sj >= 0 ? m->joints[sj].child_loc : (const double[3]){0, 0, 0};
		BODY_POINT(sk, loc);
		BODY_POINT(sk, m->bodies[sk].com);
#undef BODY_POINT
		/* the poses the frames file carries, from which the HBE is placed */
		double *T = &f->torso[(size_t)i * 12], *S = &f->skull[(size_t)i * 12];
		memcpy(T, &tq[3], 3 * sizeof *T);
		memcpy(T + 3, Rt, 9 * sizeof *T);
		memcpy(S, p[sk], 3 * sizeof *S);
		memcpy(S + 3, R[sk], 9 * sizeof *S);
		for (int j = 0; j < n; j++) {
			double g[3];
			for (int a_ = 0; a_ < 3; a_++)
				g[a_] = tq[3 + a_] + Rt[3 * a_] * pts[j][0] + Rt[3 * a_ + 1] * pts[j][1] +
					Rt[3 * a_ + 2] * pts[j][2];
			f->xy[((size_t)i * (size_t)npoints + (size_t)j) * 2] = g[0];
			f->xy[((size_t)i * (size_t)npoints + (size_t)j) * 2 + 1] = g[1];
		}
		if (hbe_com_m)
			sim_frames_skull_point(f, i, hbe_com_m, &f->xy[((size_t)i * (size_t)npoints + (size_t)n) * 2]);
	}
	free(R);
	free(p);
	*out = f;
	return 0;
}
