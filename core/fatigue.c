/*
 * fatigue.c -- the three-compartment muscle fatigue model of docs/design.md §3.3,
 * its calibration protocol, and the fit of its parameters to measured force.
 *
 * Per muscle, M_A (available), M_F (fatigued) and M_R = 1 - M_A - M_F
 * (resting) obey, for the target activation a_t and a = M_A a_t,
 *     dM_F/dt = F a - R_e M_F,  dM_R/dt = R_e M_F - L_D M_R,
 *     dM_A/dt = L_D M_R - F a.
 * R_e = r R while the muscle rests and R while it works, blended by a C^2
 * quintic step in a_t: w = 1 (rest, R_e = r R) for a_t <= rest_at, w = 0
 * (R_e = R) for a_t >= 2 rest_at, and R_e = R (1 + (r - 1) w) between.  The
 * blend lies above rest_at so that a muscle held at CMC's control floor
 * (0.02 = the default rest_at), or decaying onto it from above, counts as
 * resting.  Only M_A and M_F are states; M_R is always 1 - M_A - M_F.
 * That is 3cc-table1.  3cc-day (fatigue_day.c) replaces the flux F a by
 * F M_A u phi(u) (sim_fatigue_drive: u the activation above CMC's floor)
 * and the blend by a load-dependent R_e; its slow pool M_S is carried by
 * the protocol bench (fatigue_day.c) and missions (mission.c), and enters
 * here only as capacity the caller has already taken out.
 *
 * For a constant a_t the system is linear with constant coefficients, so
 * sim_fatigue_step uses its exact solution x(t) = x* + e^{At} (x0 - x*),
 * the 2x2 matrix exponential written in Putzer's form with the eigenvalues
 * computed without cancellation (the slow one as det/fast).  The exact flow
 * keeps the simplex {M_A, M_F, M_R >= 0} invariant (every flow between the
 * compartments is a non-negative rate times its source); the rounding
 * residue (~1e-16) is clipped back onto the simplex after each step, so
 * that M_A, M_F and 1 - M_A - M_F (as written, left to right) are all in
 * [0, 1].
 *
 * The calibration protocol (HTAT): work_s at a_t = 1, rest_s at a_t = 0,
 * repeated, starting fresh (M_A = 1).  The calibration fits F, R, r to a
 * %MVC series measured under that protocol at maximal effort: the model's
 * force is 100 a = 100 M_A during work phases; samples in rest phases are
 * left out (a = 0 there whatever the parameters, so they carry no
 * information, and the measured force decays over the relaxation time the
 * model does not have).  Time zero is the onset of the first contraction; a
 * phase is half-open, [start, end).  The fit is simulated annealing (GSL
 * gsl_siman_solve, mt19937 seeded by the caller) on log F, log R, log r
 * within fixed bounds, followed by a BOBYQA polish (NLopt) from the best
 * point; it is deterministic for a seed.
 *
 * Nothing here is global or prints; only sim_fatigue_csv_load reads a file.
 * This file must not know about muscles, models or CMC: it works on one
 * pair (M_A, M_F) at a time.
 */
#include "sim_int.h"

#include <errno.h>
#include <gsl/gsl_rng.h>
#include <gsl/gsl_siman.h>
#include <math.h>
#include <nlopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Not in sim.h yet (see the report): the protocol, the CSV reader and the
 * calibration. */

/* ---- parameters ---------------------------------------------------------- */

#define FATIGUE_LD 10.0      /* s^-1, docs/design.md §3.3 */
#define FATIGUE_REST_AT 0.02 /* CMC's control floor */
#define FATIGUE_MAX_CYCLES 10000000L
#define FATIGUE_MIN_ROWS 10

/* Fill p with the group's HTAT Table 1 rates, L_D = 10 s^-1 and rest_at =
 * 0.02 (CMC's control floor counts as rest).  Cannot fail. */
void sim_fatigue_params_default(enum sim_group g, struct sim_fatigue_params *p)
{
	if (g == SIM_GROUP_EXTENSOR) {
		p->F = 0.003604;
		p->R = 0.000347;
		p->r = 25.02088;
	} else {
		p->F = 0.006766;
		p->R = 0.000867;
		p->r = 14.971507;
	}
	p->LD = FATIGUE_LD;
	p->rest_at = FATIGUE_REST_AT;
	p->model = SIM_FATIGUE_MODEL_TABLE1;
	p->floor = 0;
	p->u_half = 0;
	p->p = 0;
	p->u_f = 0;
	p->q = 0;
	p->Fs = 0;
	p->Rs = 0;
	p->s = 0;
}

int sim_fatigue_params_check(const struct sim_fatigue_params *p, char *err)
{
	if (!(isfinite(p->F) && p->F >= 0))
		return sim_error(err, SIM_EINVAL, "F: expected a rate >= 0 (1/s), got %g", p->F);
	if (!(isfinite(p->R) && p->R > 0))
		return sim_error(err, SIM_EINVAL, "R: expected a rate > 0 (1/s), got %g", p->R);
	if (!(isfinite(p->r) && p->r >= 1))
		return sim_error(err, SIM_EINVAL, "r: expected a multiplier >= 1, got %g", p->r);
	if (!(isfinite(p->LD) && p->LD > 0))
		return sim_error(err, SIM_EINVAL, "LD: expected a rate > 0 (1/s), got %g", p->LD);
	if (!(isfinite(p->rest_at) && p->rest_at >= 0 && p->rest_at < 0.5))
		return sim_error(err, SIM_EINVAL, "rest_at: expected an activation in [0, 0.5), got %g", p->rest_at);
	if (p->model == SIM_FATIGUE_MODEL_TABLE1)
		return 0;
	if (p->model != SIM_FATIGUE_MODEL_DAY)
		return sim_error(err, SIM_EINVAL, "model: unknown fatigue model %d", p->model);
	if (!(isfinite(p->floor) && p->floor >= 0 && p->floor < 0.5))
		return sim_error(err, SIM_EINVAL, "floor: expected an activation in [0, 0.5), got %g", p->floor);
	if (!(isfinite(p->u_half) && p->u_half > 0 && p->u_half < 1))
		return sim_error(err, SIM_EINVAL, "u_half: expected an activation in (0, 1), got %g", p->u_half);
	if (!(isfinite(p->p) && p->p >= 1 && p->p <= 20))
		return sim_error(err, SIM_EINVAL, "p: expected an exponent in [1, 20], got %g", p->p);
	if (!(isfinite(p->u_f) && p->u_f > 0 && p->u_f < 1))
		return sim_error(err, SIM_EINVAL, "u_f: expected an activation in (0, 1), got %g", p->u_f);
	if (!(isfinite(p->q) && p->q >= 0.5 && p->q <= 20))
		return sim_error(err, SIM_EINVAL, "q: expected an exponent in [0.5, 20], got %g", p->q);
	if (!(isfinite(p->Fs) && p->Fs >= 0))
		return sim_error(err, SIM_EINVAL, "Fs: expected a rate >= 0 (1/s), got %g", p->Fs);
	if (!(isfinite(p->Rs) && p->Rs > 0))
		return sim_error(err, SIM_EINVAL, "Rs: expected a rate > 0 (1/s), got %g", p->Rs);
	if (!(isfinite(p->s) && p->s >= 1 && p->s <= 6))
		return sim_error(err, SIM_EINVAL, "s: expected an exponent in [1, 6], got %g", p->s);
	return 0;
}

static double clamp01(double x)
{
	return x < 0 ? 0 : x > 1 ? 1 : x;
}

/* Weight of rest in R_e: 1 at or below rest_at, 0 from 2 rest_at up, C^2
 * quintic smooth step between (a hard step at 0 when rest_at is 0). */
static double rest_weight(const struct sim_fatigue_params *p, double at)
{
	if (at <= p->rest_at)
		return 1;
	if (!(p->rest_at > 0) || at >= 2 * p->rest_at)
		return 0;
	double u = (at - p->rest_at) / p->rest_at;
	return 1 - u * u * u * (10 - u * (15 - 6 * u));
}

/* 3cc-day: u, the part of a_t above the control floor rescaled so that
 * a_t = 1 is u = 1. */
static double day_u(const struct sim_fatigue_params *p, double at)
{
	return at <= p->floor ? 0 : (at - p->floor) / (1 - p->floor);
}

/* 3cc-day's drive u phi(u): phi rises from 0 to 1 (at u = 1) through 1/2
 * near u_f -- low forces recruit the low-threshold, fatigue-resistant
 * units first (the size principle), hard ones every unit. */
static double day_drive(const struct sim_fatigue_params *p, double at)
{
	double u = day_u(p, at);
	if (!(u > 0))
		return 0;
	double uq = pow(u, p->q), fq = pow(p->u_f, p->q);
	return u * (1 + fq) * uq / (uq + fq);
}

/* The drive: a_t (clamped to [0, 1]) for 3cc-table1; day_drive for 3cc-day. */
double sim_fatigue_drive(const struct sim_fatigue_params *p, double a_t)
{
	double at = clamp01(a_t);
	if (p->model != SIM_FATIGUE_MODEL_DAY)
		return at;
	return day_drive(p, at);
}

/* R_e at a_t.  3cc-table1: r R at rest, R in work (rest_weight's blend).
 * 3cc-day: R (1 + (r - 1) w(u)), w = 1 / (1 + (u / u_half)^p), which is 1
 * at u = 0 (full rest recovery), 1/2 at u_half and falls to 0 as the
 * contraction occludes the muscle's blood flow. */
static double recovery_eff(const struct sim_fatigue_params *p, double at)
{
	if (p->model != SIM_FATIGUE_MODEL_DAY)
		return p->R * (1 + (p->r - 1) * rest_weight(p, at));
	double u = day_u(p, at);
	double w = u > 0 ? 1 / (1 + pow(u / p->u_half, p->p)) : 1;
	return p->R * (1 + (p->r - 1) * w);
}

double sim_fatigue_recovery(const struct sim_fatigue_params *p, double a_t)
{
	return recovery_eff(p, clamp01(a_t));
}

double sim_fatigue_slow_drive(const struct sim_fatigue_params *p, double a_t)
{
	if (p->model != SIM_FATIGUE_MODEL_DAY)
		return 0;
	double u = day_u(p, clamp01(a_t));
	return u > 0 ? pow(u, p->s) : 0;
}

/* dM_A/dt and dM_F/dt of docs/design.md §3.3 at (ma, mf) for target activation
 * a_t (clamped to [0, 1]); M_R = 1 - ma - mf.  The fatigue flux is F M_A u
 * with u = sim_fatigue_drive (a_t itself for 3cc-table1).  No checks,
 * cannot fail. */
void sim_fatigue_deriv(const struct sim_fatigue_params *p, double ma, double mf, double a_t, double *dma,
		       double *dmf)
{
	double at = clamp01(a_t);
	double a = ma * sim_fatigue_drive(p, at);
	double re = recovery_eff(p, at);
	double mr = 1 - ma - mf;
	*dmf = p->F * a - re * mf;
	*dma = p->LD * mr - p->F * a;
}

/* ---- the exact step -------------------------------------------------------- */

/* x = (M_A, M_F); dx/dt = A x + b with b = (L_D, 0), for one constant a_t. */
struct fat_sys {
	double a11, a12, a21, a22; /* A */
	double xa, xf;             /* the steady state x* = -A^-1 b */
	int kind;                  /* 0 real eigenvalues, 1 complex, 2 degenerate (det 0) */
	double l1, s;              /* real: slow eigenvalue l1, s = l1 - l2 >= 0 */
	double tau, om;            /* complex: tau +- i om */
};

/* e^{A dt} */
struct fat_prop {
	double e11, e12, e21, e22;
};

static void sys_init(const struct sim_fatigue_params *p, double a_t, struct fat_sys *y)
{
	double at = clamp01(a_t);
	double fa = p->F * sim_fatigue_drive(p, at), re = recovery_eff(p, at), ld = p->LD;
	y->a11 = -(ld + fa);
	y->a12 = -ld;
	y->a21 = fa;
	y->a22 = -re;
	/* det A = (L_D + F a_t) R_e + L_D F a_t: a sum of non-negative terms */
	double det = (ld + fa) * re + ld * fa;
	if (!(det > 0)) {
		/* R_e = 0 and F a_t = 0: M_F is constant and M_A relaxes to 1 - M_F
		 * at rate L_D (only reachable with R = 0, which sim_fatigue_params_check refuses) */
		y->kind = 2;
		y->xa = y->xf = 0;
		y->l1 = -ld;
		y->s = y->tau = y->om = 0;
		return;
	}
	y->xa = re * ld / det;
	y->xf = fa * ld / det;
	double tau = 0.5 * (y->a11 + y->a22);
	double q = 0.5 * (y->a11 - y->a22);
	double disc = q * q + y->a12 * y->a21;
	if (disc >= 0) {
		double l2 = tau - sqrt(disc); /* the fast one: no cancellation, tau < 0 */
		double l1 = det / l2;          /* the slow one, from l1 l2 = det */
		y->kind = 0;
		y->l1 = l1;
		y->s = l1 - l2 > 0 ? l1 - l2 : 0;
		y->tau = y->om = 0;
	} else {
		y->kind = 1;
		y->tau = tau;
		y->om = sqrt(-disc);
		y->l1 = y->s = 0;
	}
}

static void sys_prop(const struct fat_sys *y, double dt, struct fat_prop *e)
{
	if (y->kind == 0) {
		/* Putzer: e^{At} = e^{l1 t} I + g (A - l1 I), g = (e^{l1 t} - e^{l2 t})/(l1 - l2) */
		double e1 = exp(y->l1 * dt);
		double g = y->s > 0 ? e1 * (-expm1(-y->s * dt)) / y->s : e1 * dt;
		e->e11 = e1 + g * (y->a11 - y->l1);
		e->e12 = g * y->a12;
		e->e21 = g * y->a21;
		e->e22 = e1 + g * (y->a22 - y->l1);
	} else if (y->kind == 1) {
		double et = exp(y->tau * dt), c = cos(y->om * dt), sn = sin(y->om * dt) / y->om;
		e->e11 = et * (c + sn * (y->a11 - y->tau));
		e->e12 = et * sn * y->a12;
		e->e21 = et * sn * y->a21;
		e->e22 = et * (c + sn * (y->a22 - y->tau));
	} else {
		/* M_F constant, M_A relaxes to 1 - M_F (prop_apply uses e11 only) */
		e->e11 = exp(y->l1 * dt);
		e->e12 = e->e21 = 0;
		e->e22 = 1;
	}
}

/* x <- x* + E (x - x*), then clipped onto the simplex. */
static void prop_apply(const struct fat_sys *y, const struct fat_prop *e, double *ma, double *mf)
{
	double na, nf;
	if (y->kind == 2) {
		na = e->e11 * *ma + (1 - e->e11) * (1 - *mf);
		nf = *mf;
	} else {
		double da = *ma - y->xa, df = *mf - y->xf;
		na = y->xa + e->e11 * da + e->e12 * df;
		nf = y->xf + e->e21 * da + e->e22 * df;
	}
	nf = clamp01(nf);
	if (na < 0)
		na = 0;
	if (na > 1 - nf)
		na = 1 - nf;
	/* so that M_R = 1 - M_A - M_F, evaluated left to right, is >= 0 too */
	if (1 - na - nf < 0)
		nf = 1 - na;
	*ma = na;
	*mf = nf;
}

/* Advance (*ma, *mf) by dt with a_t (clamped to [0, 1]) held constant, by
 * the exact solution of the linear system; the result is on the simplex
 * (M_A, M_F, 1 - M_A - M_F all in [0, 1]).  dt <= 0 leaves the state alone.
 * p must satisfy F >= 0, R > 0, L_D > 0 (sim_fatigue_params_default does);
 * cannot fail. */
void sim_fatigue_step(const struct sim_fatigue_params *p, double *ma, double *mf, double a_t, double dt)
{
	if (!(dt > 0))
		return;
	struct fat_sys y;
	struct fat_prop e;
	sys_init(p, a_t, &y);
	sys_prop(&y, dt, &e);
	prop_apply(&y, &e, ma, mf);
}

/* ---- the calibration protocol ---------------------------------------------- */

/* Largest M_A over a work phase of length w from (ma, mf), a_t = 1.  With
 * real eigenvalues M_A(t) is c0 + c1 e^{l1 t} + c2 e^{l2 t}, whose derivative
 * changes sign at most once, so the maximum is at an end or, when M_A rises
 * at the start, where dM_A/dt crosses zero (found by bisection on its sign,
 * 80 halvings: below 1e-20 s for phases of seconds). */
static double work_peak(const struct sim_fatigue_params *p, const struct fat_sys *y, double ma, double mf,
			double w)
{
	struct fat_prop e;
	double best = ma, dma, dmf;
	sim_fatigue_deriv(p, ma, mf, 1.0, &dma, &dmf);
	double ea = ma, ef = mf;
	sys_prop(y, w, &e);
	prop_apply(y, &e, &ea, &ef);
	if (ea > best)
		best = ea;
	if (dma > 0) {
		double lo = 0, hi = w;
		for (int i = 0; i < 80 && hi - lo > 0; i++) {
			double mid = 0.5 * (lo + hi), a = ma, f = mf;
			sys_prop(y, mid, &e);
			prop_apply(y, &e, &a, &f);
			sim_fatigue_deriv(p, a, f, 1.0, &dma, &dmf);
			if (a > best)
				best = a;
			if (dma > 0)
				lo = mid;
			else
				hi = mid;
		}
	}
	return best;
}

/* Run the calibration protocol from a fresh muscle (M_A = 1, M_F = 0):
 * work_s at a_t = 1 then rest_s at a_t = 0, repeated until duration_s (the
 * last phase is cut short if the duration ends inside it).  On success
 * *npeaks is the number of contractions begun and, if peaks is not NULL,
 * *peaks is a malloc'd array (free with free()) of the peak activation
 * a = M_A a_t of each; *ma_end and *mf_end (either may be NULL) are the
 * state at duration_s -- M_A there is the strength fraction a maximal
 * contraction could reach.  Returns 0; SIM_EINVAL naming the parameter
 * ("F", "R", "r", "LD", "rest_at", "work_s", "rest_s", "duration_s");
 * SIM_ENOMEM. */
int sim_fatigue_protocol(const struct sim_fatigue_params *p, double work_s, double rest_s, double duration_s,
			 double **peaks, int *npeaks, double *ma_end, double *mf_end, char *err)
{
	int rc = sim_fatigue_params_check(p, err);
	if (rc != 0)
		return rc;
	if (!(isfinite(work_s) && work_s > 0))
		return sim_error(err, SIM_EINVAL, "work_s: expected a duration > 0, got %g", work_s);
	if (!(isfinite(rest_s) && rest_s >= 0))
		return sim_error(err, SIM_EINVAL, "rest_s: expected a duration >= 0, got %g", rest_s);
	if (!(isfinite(duration_s) && duration_s > 0))
		return sim_error(err, SIM_EINVAL, "duration_s: expected a duration > 0, got %g", duration_s);
	double period = work_s + rest_s;
	/* contractions begun before the end; a remainder under 1e-9 s is rounding */
	double nc = ceil(duration_s / period - 1e-9 / period);
	if (nc < 1)
		nc = 1;
	if (nc > FATIGUE_MAX_CYCLES)
		return sim_error(err, SIM_EINVAL, "duration_s: %g s is %.0f cycles, more than %ld", duration_s, nc,
				 FATIGUE_MAX_CYCLES);
	int n = (int)nc;
	double *pk = NULL;
	if (peaks != NULL) {
		pk = malloc((size_t)n * sizeof *pk);
		if (pk == NULL)
			return sim_error(err, SIM_ENOMEM, "peaks: out of memory for %d cycles", n);
	}
	struct fat_sys work, rest;
	struct fat_prop ew, er;
	sys_init(p, 1.0, &work);
	sys_init(p, 0.0, &rest);
	sys_prop(&work, work_s, &ew);
	sys_prop(&rest, rest_s, &er);
	double ma = 1, mf = 0;
	for (int k = 0; k < n; k++) {
		double t0 = k * period;
		double w = fmin(work_s, duration_s - t0);
		if (pk != NULL)
			pk[k] = work_peak(p, &work, ma, mf, w);
		if (w == work_s) {
			prop_apply(&work, &ew, &ma, &mf);
		} else {
			struct fat_prop e;
			sys_prop(&work, w, &e);
			prop_apply(&work, &e, &ma, &mf);
		}
		double r = fmin(rest_s, duration_s - t0 - work_s);
		if (r == rest_s) {
			prop_apply(&rest, &er, &ma, &mf);
		} else if (r > 0) {
			struct fat_prop e;
			sys_prop(&rest, r, &e);
			prop_apply(&rest, &e, &ma, &mf);
		}
	}
	*npeaks = n;
	if (peaks != NULL)
		*peaks = pk;
	if (ma_end)
		*ma_end = ma;
	if (mf_end)
		*mf_end = mf;
	return 0;
}

/* ---- measured data ---------------------------------------------------------- */

/* Parse a whole field (surrounding blanks allowed) as a finite double. */
static int parse_field(const char *s, const char *e, double *out)
{
	while (s < e && (*s == ' ' || *s == '\t'))
		s++;
	while (e > s && (e[-1] == ' ' || e[-1] == '\t'))
		e--;
	if (s == e || e - s > 63)
		return -1;
	char buf[64];
	memcpy(buf, s, (size_t)(e - s));
	buf[e - s] = '\0';
	char *end;
	errno = 0;
	double v = strtod(buf, &end);
	if (*end != '\0' || errno == ERANGE || !isfinite(v))
		return -1;
	*out = v;
	return 0;
}

static int is_blank(const char *s)
{
	for (; *s; s++)
		if (*s != ' ' && *s != '\t' && *s != '\r' && *s != '\n')
			return 0;
	return 1;
}

/* Read a force record: a header line "time_s,percent_mvc", then one row
 * per sample, "TIME,PERCENT" (blanks around fields and blank lines are
 * allowed).  Times are seconds from the onset of the first contraction,
 * >= 0 and strictly increasing; percents are in [0, 150]; at least 10
 * rows.  On success *time_s and *percent_mvc are malloc'd arrays of *n
 * values (free both with free()).  Returns 0; a negated errno when the file
 * cannot be read (err names it); SIM_EPARSE naming "FILE:LINE" and the
 * fault (bad header, not two numbers, time < 0 or not increasing, percent
 * out of range) or the file with too few rows; SIM_ENOMEM.  Nothing is
 * allocated on failure. */
int sim_fatigue_csv_load(const char *path, double **time_s, double **percent_mvc, int *n, char *err)
{
	FILE *f = fopen(path, "r");
	if (f == NULL) {
		int e = errno;
		return sim_error(err, -e, "%s: %s", path, strerror(e));
	}
	char *line = NULL;
	size_t cap = 0;
	double *t = NULL, *y = NULL;
	int cnt = 0, alloc = 0, lineno = 0, rc = 0, have_header = 0;
	while (getline(&line, &cap, f) != -1) {
		lineno++;
		if (is_blank(line))
			continue;
		size_t len = strcspn(line, "\r\n");
		line[len] = '\0';
		if (!have_header) {
			char *c = strchr(line, ',');
			double v1, v2;
			if (c != NULL && parse_field(line, c, &v1) == 0 && parse_field(c + 1, line + len, &v2) == 0) {
				rc = sim_error(err, SIM_EPARSE, "%s:%d: expected the header 'time_s,percent_mvc', got numbers",
					       path, lineno);
				break;
			}
			char hdr[64];
			int k = 0;
			for (const char *s = line; *s && k < 63; s++)
				if (*s != ' ' && *s != '\t')
					hdr[k++] = *s;
			hdr[k] = '\0';
			if (strcmp(hdr, "time_s,percent_mvc") != 0) {
				rc = sim_error(err, SIM_EPARSE, "%s:%d: expected the header 'time_s,percent_mvc'", path,
					       lineno);
				break;
			}
			have_header = 1;
			continue;
		}
		char *c = strchr(line, ',');
		double tv, yv;
		if (c == NULL || strchr(c + 1, ',') != NULL || parse_field(line, c, &tv) != 0 ||
		    parse_field(c + 1, line + len, &yv) != 0) {
			rc = sim_error(err, SIM_EPARSE, "%s:%d: expected two numbers 'time_s,percent_mvc', got '%.40s'",
				       path, lineno, line);
			break;
		}
		if (tv < 0) {
			rc = sim_error(err, SIM_EPARSE, "%s:%d: time_s %.10g is negative (time 0 is the first contraction)",
				       path, lineno, tv);
			break;
		}
		if (cnt > 0 && !(tv > t[cnt - 1])) {
			rc = sim_error(err, SIM_EPARSE, "%s:%d: time_s %.10g does not increase (previous row %.10g)", path,
				       lineno, tv, t[cnt - 1]);
			break;
		}
		if (!(yv >= 0 && yv <= 150)) {
			rc = sim_error(err, SIM_EPARSE, "%s:%d: percent_mvc %.10g out of [0, 150]", path, lineno, yv);
			break;
		}
		if (cnt == alloc) {
			int na = alloc ? 2 * alloc : 1024;
			double *nt = realloc(t, (size_t)na * sizeof *nt);
			if (nt == NULL) {
				rc = sim_error(err, SIM_ENOMEM, "%s:%d: out of memory", path, lineno);
				break;
			}
			t = nt;
			double *ny = realloc(y, (size_t)na * sizeof *ny);
			if (ny == NULL) {
				rc = sim_error(err, SIM_ENOMEM, "%s:%d: out of memory", path, lineno);
				break;
			}
			y = ny;
			alloc = na;
		}
		t[cnt] = tv;
		y[cnt] = yv;
		cnt++;
	}
	if (rc == 0 && ferror(f)) {
		int e = errno;
		rc = sim_error(err, -e, "%s: %s", path, strerror(e));
	}
	if (rc == 0 && !have_header)
		rc = sim_error(err, SIM_EPARSE, "%s:1: empty file, expected the header 'time_s,percent_mvc'", path);
	if (rc == 0 && cnt < FATIGUE_MIN_ROWS)
		rc = sim_error(err, SIM_EPARSE, "%s:%d: %d data rows, at least %d needed", path, lineno, cnt,
			       FATIGUE_MIN_ROWS);
	free(line);
	fclose(f);
	if (rc != 0) {
		free(t);
		free(y);
		return rc;
	}
	*time_s = t;
	*percent_mvc = y;
	*n = cnt;
	return 0;
}

/* ---- calibration -------------------------------------------------------------- */

/* Bounds of the fit (log space): F, R in [1e-5, 0.1] s^-1, r in [1, 100]. */
static const double cal_lo[3] = {-11.512925464970229, -11.512925464970229, 0.0};
static const double cal_hi[3] = {-2.302585092994046, -2.302585092994046, 4.605170185988092};

/* The annealing schedule.  Energy is the mean squared error over the work
 * samples, in (%MVC)^2; T runs from 100 (accepts uphill moves of tens of
 * %MVC^2 early) down to 1e-3 by factors of 1.15: 83 temperatures x 60
 * moves ~ 5000 evaluations.  Moves perturb all three log parameters by
 * uniform steps of +-step x (bound width) x sqrt(T/T0), floored at 1/50 of
 * that, reflected at the bounds; BOBYQA then polishes the best point. */
#define CAL_T0 100.0
#define CAL_TMIN 1e-3
#define CAL_MU 1.15
#define CAL_ITERS 60
#define CAL_STEP 0.15

#define CAL_NCACHE 4

/* Propagators for recently used step lengths, per phase kind.  Within a
 * phase consecutive samples are mostly the same interval apart; intervals
 * within 1e-12 s share a propagator (the decimal times are uncertain by
 * about 1e-13 s, and the state error this allows is ~1e-14). */
struct cal_cache {
	double dt[CAL_NCACHE];
	struct fat_prop e[CAL_NCACHE];
	int used, next;
};

struct cal_ctx {
	const double *t, *y;
	int n;
	double work, rest, period;
	struct sim_fatigue_params base; /* LD, rest_at */
	int nused;                      /* samples in work phases */
	long steps;                     /* annealing moves so far (for the step schedule) */
	long evals;
};

/* One annealing configuration; the context pointer rides along with it. */
struct cal_conf {
	double x[3]; /* log F, log R, log r */
	struct cal_ctx *c;
};

static const struct fat_prop *cache_get(struct cal_cache *k, const struct fat_sys *y, double dt)
{
	for (int i = 0; i < k->used; i++)
		if (fabs(k->dt[i] - dt) <= 1e-12)
			return &k->e[i];
	int i = k->used < CAL_NCACHE ? k->used++ : k->next;
	if (k->used == CAL_NCACHE)
		k->next = (i + 1) % CAL_NCACHE;
	k->dt[i] = dt;
	sys_prop(y, dt, &k->e[i]);
	return &k->e[i];
}

/* End of phase j: even j is the work phase of cycle j/2, odd j its rest. */
static double phase_end(const struct cal_ctx *c, long j)
{
	double k = (double)(j / 2);
	return (j & 1) ? (k + 1) * c->period : k * c->period + c->work;
}

/* Sum of squared errors between 100 M_A and the data over work-phase
 * samples, for log parameters x; with x NULL, only count those samples
 * into c->nused (the same walk through the phases, so the two agree at
 * the boundaries). */
static double cal_sse(struct cal_ctx *c, const double *x)
{
	struct sim_fatigue_params p = c->base;
	struct fat_sys sys[2];
	struct cal_cache cache[2];
	if (x != NULL) {
		p.F = exp(x[0]);
		p.R = exp(x[1]);
		p.r = exp(x[2]);
		sys_init(&p, 0.0, &sys[0]);
		sys_init(&p, 1.0, &sys[1]);
		memset(cache, 0, sizeof cache);
		c->evals++;
	} else {
		c->nused = 0;
	}
	double ma = 1, mf = 0, now = 0, sse = 0;
	long phase = 0;
	double pend = phase_end(c, 0);
	for (int i = 0; i < c->n; i++) {
		double ti = c->t[i];
		while (ti >= pend) {
			int w = (phase & 1) == 0;
			if (x != NULL && pend > now)
				prop_apply(&sys[w], cache_get(&cache[w], &sys[w], pend - now), &ma, &mf);
			now = pend;
			pend = phase_end(c, ++phase);
		}
		int w = (phase & 1) == 0;
		if (x == NULL) {
			c->nused += w;
			continue;
		}
		if (ti > now) {
			prop_apply(&sys[w], cache_get(&cache[w], &sys[w], ti - now), &ma, &mf);
			now = ti;
		}
		if (w) {
			double d = 100 * ma - c->y[i];
			sse += d * d;
		}
	}
	return sse;
}

static double cal_energy(void *xp)
{
	struct cal_conf *q = xp;
	return cal_sse(q->c, q->x) / q->c->nused;
}

static void cal_step(const gsl_rng *rng, void *xp, double step_size)
{
	struct cal_conf *q = xp;
	struct cal_ctx *c = q->c;
	/* the temperature of this move, from the schedule gsl_siman_solve follows */
	double level = (double)(c->steps / CAL_ITERS);
	double scale = sqrt(pow(CAL_MU, -level));
	if (scale < 0.02)
		scale = 0.02;
	c->steps++;
	for (int j = 0; j < 3; j++) {
		double w = cal_hi[j] - cal_lo[j];
		double v = q->x[j] + (2 * gsl_rng_uniform(rng) - 1) * step_size * scale * w;
		/* reflect into the bounds */
		for (int k = 0; k < 4 && (v < cal_lo[j] || v > cal_hi[j]); k++)
			v = v < cal_lo[j] ? 2 * cal_lo[j] - v : 2 * cal_hi[j] - v;
		q->x[j] = v < cal_lo[j] ? cal_lo[j] : v > cal_hi[j] ? cal_hi[j] : v;
	}
}

static double cal_dist(void *a, void *b)
{
	const struct cal_conf *p = a, *q = b;
	double s = 0;
	for (int j = 0; j < 3; j++)
		s += (p->x[j] - q->x[j]) * (p->x[j] - q->x[j]);
	return sqrt(s);
}

static double cal_nlopt(unsigned nx, const double *x, double *grad, void *data)
{
	(void)nx;
	(void)grad;
	return cal_sse(data, x) / ((struct cal_ctx *)data)->nused;
}

/* Fit F, R and r to a %MVC record of the calibration protocol (work_s at
 * a_t = 1, rest_s at a_t = 0, from a fresh muscle at time 0): minimise the
 * sum of squared errors between 100 M_A and percent_mvc over the samples
 * that fall in work phases, by simulated annealing in log space within
 * F, R in [1e-5, 0.1] s^-1 and r in [1, 100], then a BOBYQA polish.  p: in,
 * the starting point (clamped into the bounds) and LD, rest_at; out, the
 * fitted F, R, r.  *sse is the sum of squared errors in (%MVC)^2 and *nused
 * (may be NULL) the number of samples compared.  Deterministic for a seed.
 * Returns 0; SIM_EINVAL naming the field ("time_s[i]", "percent_mvc[i]",
 * "n", "work_s", "rest_s", or a parameter); SIM_ENOMEM. */
int sim_fatigue_calibrate(const double *time_s, const double *percent_mvc, int n, double work_s, double rest_s,
			  unsigned long seed, struct sim_fatigue_params *p, double *sse, int *nused, char *err)
{
	struct sim_fatigue_params start = *p;
	/* the starting rates only need to be positive: they are clamped below */
	if (!(start.F > 0))
		start.F = 1e-3;
	int rc = sim_fatigue_params_check(&start, err);
	if (rc != 0)
		return rc;
	if (n < FATIGUE_MIN_ROWS)
		return sim_error(err, SIM_EINVAL, "n: %d samples, at least %d needed", n, FATIGUE_MIN_ROWS);
	if (!(isfinite(work_s) && work_s > 0))
		return sim_error(err, SIM_EINVAL, "work_s: expected a duration > 0, got %g", work_s);
	if (!(isfinite(rest_s) && rest_s >= 0))
		return sim_error(err, SIM_EINVAL, "rest_s: expected a duration >= 0, got %g", rest_s);
	struct cal_ctx c;
	memset(&c, 0, sizeof c);
	c.t = time_s;
	c.y = percent_mvc;
	c.n = n;
	c.work = work_s;
	c.rest = rest_s;
	c.period = work_s + rest_s;
	c.base = start;
	for (int i = 0; i < n; i++) {
		if (!(isfinite(time_s[i]) && time_s[i] >= 0 && (i == 0 || time_s[i] > time_s[i - 1])))
			return sim_error(err, SIM_EINVAL, "time_s[%d]: %g is not >= 0 and increasing", i, time_s[i]);
		if (!isfinite(percent_mvc[i]))
			return sim_error(err, SIM_EINVAL, "percent_mvc[%d]: not a finite number", i);
	}
	cal_sse(&c, NULL);
	if (c.nused < 3)
		return sim_error(err, SIM_EINVAL, "time_s: %d samples fall in work phases, at least 3 needed", c.nused);

	struct cal_conf x0 = {{log(start.F), log(start.R), log(start.r)}, &c};
	for (int j = 0; j < 3; j++)
		x0.x[j] = x0.x[j] < cal_lo[j] ? cal_lo[j] : x0.x[j] > cal_hi[j] ? cal_hi[j] : x0.x[j];

	gsl_rng *rng = gsl_rng_alloc(gsl_rng_mt19937);
	if (rng == NULL)
		return sim_error(err, SIM_ENOMEM, "calibration: out of memory for the random generator");
	gsl_rng_set(rng, seed);
	gsl_siman_params_t sp = {0, CAL_ITERS, CAL_STEP, 1.0, CAL_T0, CAL_MU, CAL_TMIN};
	gsl_siman_solve(rng, &x0, cal_energy, cal_step, cal_dist, NULL, NULL, NULL, NULL, sizeof x0, sp);
	gsl_rng_free(rng);

	double best[3] = {x0.x[0], x0.x[1], x0.x[2]};
	double best_e = cal_sse(&c, best) / c.nused;
	nlopt_opt o = nlopt_create(NLOPT_LN_BOBYQA, 3);
	if (o != NULL) {
		double x[3] = {best[0], best[1], best[2]}, fx = HUGE_VAL;
		double dx[3] = {0.05, 0.05, 0.05};
		nlopt_set_lower_bounds(o, cal_lo);
		nlopt_set_upper_bounds(o, cal_hi);
		nlopt_set_min_objective(o, cal_nlopt, &c);
		nlopt_set_initial_step(o, dx);
		nlopt_set_xtol_abs1(o, 1e-10);
		nlopt_set_ftol_rel(o, 1e-15);
		nlopt_set_maxeval(o, 3000);
		if (nlopt_optimize(o, x, &fx) > 0 && fx < best_e) {
			memcpy(best, x, sizeof best);
			best_e = fx;
		}
		nlopt_destroy(o);
	}
	p->F = exp(best[0]);
	p->R = exp(best[1]);
	p->r = exp(best[2]);
	*sse = best_e * c.nused;
	if (nused)
		*nused = c.nused;
	return 0;
}
