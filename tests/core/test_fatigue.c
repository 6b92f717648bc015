/*
 * test_fatigue.c -- unit tests of core/fatigue.c: the three-compartment
 * fatigue model (docs/design.md §3.3), HTAT's calibration protocol, the %MVC
 * reader and the fit of F, R, r.
 *
 * The oracles are independent of the code under test: a classical RK4 of
 * the derivatives at a fine step, the closed forms of the linear system
 * (steady states, the slow eigenvalue, rest recovery at rate r R), the
 * issue's protocol target, and synthetic data made with known parameters.
 * Fixtures: tests/core/data/fatigue_*.csv (read relative to the repository
 * root, where tests/run.sh runs).  Nothing here writes outside $TMPDIR.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <errno.h>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "sim_int.h"

/* core/fatigue.c, until these prototypes are in sim.h */

#define DATA "tests/core/data/"

/* ------------------------------------------------------------------------ */
/* Helpers                                                                   */
/* ------------------------------------------------------------------------ */

static void near_at(double got, double want, double tol, const char *what, const char *file, int line)
{
	if (!(fabs(got - want) <= tol)) {
		print_error("%s = %.15g, want %.15g +- %.3g (off by %.3g)\n", what, got, want, tol, got - want);
		_fail(file, line);
	}
}
#define NEAR(got, want, tol) near_at((got), (want), (tol), #got, __FILE__, __LINE__)

/* |got/want - 1| <= rel */
static void rel_at(double got, double want, double rel, const char *what, const char *file, int line)
{
	if (!(fabs(got / want - 1) <= rel)) {
		print_error("%s = %.10g, want %.10g within %.3g%% (off by %+.3f%%)\n", what, got, want, 100 * rel,
			    100 * (got / want - 1));
		_fail(file, line);
	}
}
#define REL(got, want, rel) rel_at((got), (want), (rel), #got, __FILE__, __LINE__)

static void contains_at(const char *s, const char *sub, const char *file, int line)
{
	if (strstr(s, sub) == NULL) {
		print_error("'%s' does not contain '%s'\n", s, sub);
		_fail(file, line);
	}
}
#define CONTAINS(s, sub) contains_at((s), (sub), __FILE__, __LINE__)

/* splitmix64: a small deterministic generator for the random sequences */
static uint64_t rnd_state = 0x9E3779B97F4A7C15ull;
static double rnd(void)
{
	uint64_t z = (rnd_state += 0x9E3779B97F4A7C15ull);
	z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
	z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
	z ^= z >> 31;
	return (double)(z >> 11) * 0x1.0p-53;
}
static double rnd_log(double lo, double hi)
{
	return exp(log(lo) + rnd() * (log(hi) - log(lo)));
}

/* Random parameters over the calibration bounds and beyond: F, R in
 * [1e-5, 0.1], r in [1, 100], rest_at 0, 0.02 or 0.1. */
static void rnd_params(struct sim_fatigue_params *p)
{
	sim_fatigue_params_default(SIM_GROUP_EXTENSOR, p);
	p->F = rnd_log(1e-5, 0.1);
	p->R = rnd_log(1e-5, 0.1);
	p->r = rnd_log(1, 100);
	double u = rnd();
	p->rest_at = u < 0.2 ? 0 : u < 0.8 ? 0.02 : 0.1;
}

/* a_t: the protocol's 0 and 1, the rest threshold and the blend, or any */
static double rnd_at(const struct sim_fatigue_params *p)
{
	double u = rnd();
	if (u < 0.15)
		return 0;
	if (u < 0.3)
		return 1;
	if (u < 0.4)
		return p->rest_at;
	if (u < 0.5)
		return p->rest_at * (1 + rnd());
	return rnd();
}

/* Classical RK4 of sim_fatigue_deriv over dt with steps of at most h. */
static void rk4(const struct sim_fatigue_params *p, double *ma, double *mf, double at, double dt, double h)
{
	int n = (int)ceil(dt / h);
	if (n < 1)
		n = 1;
	h = dt / n;
	double a = *ma, f = *mf;
	for (int i = 0; i < n; i++) {
		double ka[4], kf[4];
		sim_fatigue_deriv(p, a, f, at, &ka[0], &kf[0]);
		sim_fatigue_deriv(p, a + 0.5 * h * ka[0], f + 0.5 * h * kf[0], at, &ka[1], &kf[1]);
		sim_fatigue_deriv(p, a + 0.5 * h * ka[1], f + 0.5 * h * kf[1], at, &ka[2], &kf[2]);
		sim_fatigue_deriv(p, a + h * ka[2], f + h * kf[2], at, &ka[3], &kf[3]);
		a += h / 6 * (ka[0] + 2 * ka[1] + 2 * ka[2] + ka[3]);
		f += h / 6 * (kf[0] + 2 * kf[1] + 2 * kf[2] + kf[3]);
	}
	*ma = a;
	*mf = f;
}

/* R_e as the derivatives show it: with M_A = 0 nothing fatigues, so
 * dM_F/dt = -R_e M_F. */
static double re_of(const struct sim_fatigue_params *p, double at)
{
	double dma, dmf;
	sim_fatigue_deriv(p, 0.0, 0.5, at, &dma, &dmf);
	return -dmf / 0.5;
}

static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* ------------------------------------------------------------------------ */
/* The model                                                                 */
/* ------------------------------------------------------------------------ */

static void test_defaults(void **state)
{
	(void)state;
	struct sim_fatigue_params e, f;
	sim_fatigue_params_default(SIM_GROUP_EXTENSOR, &e);
	sim_fatigue_params_default(SIM_GROUP_FLEXOR, &f);
	/* HTAT Table 1, exactly as printed */
	assert_true(e.F == 0.003604 && e.R == 0.000347 && e.r == 25.02088);
	assert_true(f.F == 0.006766 && f.R == 0.000867 && f.r == 14.971507);
	assert_true(e.LD == 10 && f.LD == 10);
	assert_true(e.rest_at == 0.02 && f.rest_at == 0.02);
}

/* The derivatives are docs/design.md §3.3's equations, written out here again;
 * the three compartments' rates sum to zero.  Exact up to rounding (1e-15
 * for rates below 10 s^-1). */
static void test_deriv_equations(void **state)
{
	(void)state;
	for (int k = 0; k < 2000; k++) {
		struct sim_fatigue_params p;
		rnd_params(&p);
		double ma = rnd(), mf = rnd() * (1 - ma), at = rnd_at(&p);
		double dma, dmf;
		sim_fatigue_deriv(&p, ma, mf, at, &dma, &dmf);
		double re = re_of(&p, at);
		double a = ma * at, mr = 1 - ma - mf;
		double dmr = re * mf - p.LD * mr;
		NEAR(dmf, p.F * a - re * mf, 1e-15);
		NEAR(dma, p.LD * mr - p.F * a, 1e-14);
		NEAR(dma + dmf + dmr, 0, 1e-14);
	}
}

/* R_e = r R at rest (a_t <= rest_at, CMC's floor included), R from
 * 2 rest_at up, a monotone C^2 blend between with its midpoint at 1.5
 * rest_at (the quintic step is symmetric). */
static void test_rest_blend(void **state)
{
	(void)state;
	for (int g = 0; g < 2; g++) {
		struct sim_fatigue_params p;
		sim_fatigue_params_default((enum sim_group)g, &p);
		double rr = p.r * p.R;
		REL(re_of(&p, 0), rr, 1e-14);
		REL(re_of(&p, 0.01), rr, 1e-14);
		REL(re_of(&p, 0.02), rr, 1e-14); /* the floor counts as rest */
		REL(re_of(&p, 0.04), p.R, 1e-14);
		REL(re_of(&p, 0.5), p.R, 1e-14);
		REL(re_of(&p, 1), p.R, 1e-14);
		REL(re_of(&p, 0.03), 0.5 * (p.R + rr), 1e-14);
		double prev = re_of(&p, 0.02), h = 1e-4;
		for (double at = 0.02; at <= 0.04 + 1e-12; at += h) {
			double re = re_of(&p, at);
			assert_true(re <= prev + 1e-18);
			prev = re;
		}
		/* C^2 at the ends: the one-sided difference quotients over h =
		 * rest_at/200 are O((h/rest_at)^2) of the slope at the middle
		 * (quintic: 1.3e-4 of it; a C^1 cubic step would give 8e-3 and a
		 * linear blend 0.53, so 1e-3 tells them apart) */
		double mid = (re_of(&p, 0.03 + h) - re_of(&p, 0.03 - h)) / (2 * h);
		double lo = (re_of(&p, 0.02 + h) - re_of(&p, 0.02)) / h;
		double hi = (re_of(&p, 0.04) - re_of(&p, 0.04 - h)) / h;
		assert_true(mid < 0);
		NEAR(lo / mid, 0, 1e-3);
		NEAR(hi / mid, 0, 1e-3);
	}
}

/* sim_fatigue_step against a fine RK4 of sim_fatigue_deriv, over random
 * parameters, a_t and steps up to 20 s, the state carried from step to
 * step.  RK4 at h <= 1e-3 s with eigenvalues up to ~20 s^-1 (|lambda h| <=
 * 0.02) has local error ~ (lambda h)^5/120 ~ 3e-11 relative on the fast
 * mode, which decays; accumulated error stays below 1e-10, so 1e-9 is the
 * claim being tested, with a margin of 10. */
static void test_step_vs_rk4(void **state)
{
	(void)state;
	double worst = 0;
	for (int s = 0; s < 40; s++) {
		struct sim_fatigue_params p;
		rnd_params(&p);
		double ma = 1, mf = 0;
		if (s % 2) {
			ma = rnd();
			mf = rnd() * (1 - ma);
		}
		for (int k = 0; k < 8; k++) {
			double at = rnd_at(&p), dt = rnd_log(1e-3, 20);
			double ra = ma, rf = mf;
			rk4(&p, &ra, &rf, at, dt, 1e-3);
			sim_fatigue_step(&p, &ma, &mf, at, dt);
			NEAR(ma, ra, 1e-9);
			NEAR(mf, rf, 1e-9);
			worst = fmax(worst, fmax(fabs(ma - ra), fabs(mf - rf)));
			ma = ra; /* go on from the reference */
			mf = rf;
		}
	}
	printf("# step vs RK4: largest difference %.2g\n", worst);
	/* dt <= 0 leaves the state alone; a_t outside [0, 1] is clamped */
	struct sim_fatigue_params p;
	sim_fatigue_params_default(SIM_GROUP_FLEXOR, &p);
	double a = 0.7, f = 0.2, b = 0.7, g = 0.2;
	sim_fatigue_step(&p, &a, &f, 1, 0);
	sim_fatigue_step(&p, &a, &f, 1, -1);
	assert_true(a == 0.7 && f == 0.2);
	sim_fatigue_step(&p, &a, &f, 1.5, 30);
	sim_fatigue_step(&p, &b, &g, 1.0, 30);
	assert_true(a == b && f == g);
	sim_fatigue_step(&p, &a, &f, -0.5, 30);
	sim_fatigue_step(&p, &b, &g, 0.0, 30);
	assert_true(a == b && f == g);
}

/* M_A, M_F, M_R = 1 - M_A - M_F stay in [0, 1] (so their sum is 1 with all
 * three in range) under 200000 random steps from 1 us to 1e7 s, random
 * parameters and a_t, including a_t outside [0, 1]. */
static void test_invariant_random(void **state)
{
	(void)state;
	struct sim_fatigue_params p;
	double ma = 1, mf = 0;
	for (int k = 0; k < 200000; k++) {
		if (k % 1000 == 0)
			rnd_params(&p);
		double at = rnd_at(&p);
		if (k % 97 == 0)
			at = rnd() * 3 - 1;
		double dt = k % 500 == 0 ? 1e7 : rnd_log(1e-6, 1e4);
		sim_fatigue_step(&p, &ma, &mf, at, dt);
		double mr = 1 - ma - mf;
		if (!(isfinite(ma) && isfinite(mf) && ma >= 0 && ma <= 1 && mf >= 0 && mf <= 1 && mr >= 0 &&
		      mr <= 1)) {
			print_error("step %d (F %g R %g r %g, a_t %g, dt %g): M_A %.17g M_F %.17g M_R %.17g\n", k, p.F,
				    p.R, p.r, at, dt, ma, mf, mr);
			fail();
		}
	}
}

/* Constant a_t: the steady state of the linear system in closed form,
 * det = (L_D + F a_t) R_e + L_D F a_t, M_A* = R_e L_D/det, M_F* = F a_t
 * L_D/det, M_R* = R_e F a_t/det; reached by one long step and by many
 * short ones (to 1e-12: the exact flow is accurate to rounding, and after
 * 1e6 s the transient e^{lambda_1 t} is below 1e-300).  The approach is at
 * the slow eigenvalue lambda_1 of the system (1e-9 relative: the log of a
 * ratio of deviations ~1e-2 known to ~1e-16). */
static void test_steady_state(void **state)
{
	(void)state;
	const double ats[] = {1.0, 0.5, 0.1};
	for (int g = 0; g < 2; g++) {
		struct sim_fatigue_params p;
		sim_fatigue_params_default((enum sim_group)g, &p);
		for (int i = 0; i < 3; i++) {
			double at = ats[i], fa = p.F * at, re = re_of(&p, at), ld = p.LD;
			double det = (ld + fa) * re + ld * fa;
			double xa = re * ld / det, xf = fa * ld / det, xr = re * fa / det;
			double ma = 1, mf = 0;
			sim_fatigue_step(&p, &ma, &mf, at, 1e6);
			NEAR(ma, xa, 1e-12);
			NEAR(mf, xf, 1e-12);
			NEAR(1 - ma - mf, xr, 1e-12);
			ma = 1, mf = 0;
			for (int k = 0; k < 100000; k++)
				sim_fatigue_step(&p, &ma, &mf, at, 10);
			NEAR(ma, xa, 1e-12);
			NEAR(mf, xf, 1e-12);
			if (at == 1.0)
				printf("# %s, a_t = 1: M_A* = %.6f M_F* = %.6f M_R* = %.3g\n",
				       g == SIM_GROUP_EXTENSOR ? "extensor" : "flexor", xa, xf, xr);
			/* the slow eigenvalue: lambda^2 - tr lambda + det = 0 */
			double tr = -(ld + fa + re);
			double l2 = 0.5 * (tr - sqrt(tr * tr - 4 * det)), l1 = det / l2;
			double a1 = 1, f1 = 0, a2, f2;
			sim_fatigue_step(&p, &a1, &f1, at, 200);
			a2 = a1, f2 = f1;
			sim_fatigue_step(&p, &a2, &f2, at, 100);
			REL(log((f2 - xf) / (f1 - xf)) / 100, l1, 1e-9);
		}
		/* at rest the steady state is the fresh muscle */
		double ma = 0.3, mf = 0.6;
		sim_fatigue_step(&p, &ma, &mf, 0, 1e6);
		NEAR(ma, 1, 1e-12);
		NEAR(mf, 0, 1e-12);
	}
}

/* At rest (a_t = 0) nothing fatigues, so M_F decays at exactly r R:
 * M_F(t) = M_F0 e^{-rR t}, and M_R(t) = M_F0 rR/(L_D - rR) (e^{-rR t} -
 * e^{-L_D t}) from M_R0 = 0.  The step is exact, so 1e-14 (rounding of
 * values <= 0.5). */
static void test_rest_recovery(void **state)
{
	(void)state;
	const double ts[] = {0.05, 1, 10, 100, 600};
	for (int g = 0; g < 2; g++) {
		struct sim_fatigue_params p;
		sim_fatigue_params_default((enum sim_group)g, &p);
		double rr = p.r * p.R;
		for (int i = 0; i < 5; i++) {
			double ma = 0.5, mf = 0.5, t = ts[i];
			sim_fatigue_step(&p, &ma, &mf, 0, t);
			NEAR(mf, 0.5 * exp(-rr * t), 1e-14);
			NEAR(1 - ma - mf, 0.5 * rr / (p.LD - rr) * (exp(-rr * t) - exp(-p.LD * t)), 1e-14);
		}
		/* half-recovery time ln 2/(r R) */
		double ma = 0.5, mf = 0.5;
		sim_fatigue_step(&p, &ma, &mf, 0, log(2) / rr);
		NEAR(mf, 0.25, 1e-14);
		/* at CMC's floor the rate is still r R; while working it is R */
		REL(re_of(&p, 0.02), rr, 1e-14);
		REL(re_of(&p, 1), p.R, 1e-14);
	}
}

/* ------------------------------------------------------------------------ */
/* The calibration protocol                                                  */
/* ------------------------------------------------------------------------ */

static const char *gname(int g)
{
	return g == SIM_GROUP_EXTENSOR ? "extensor" : "flexor";
}

/* The protocol (7 s at a_t = 1, 3 s at 0, 15 min) against RK4 at 1 ms:
 * the end state to 1e-9 (as test_step_vs_rk4) and each peak to 1e-8 (the
 * RK4 maximum is taken on its 1 ms grid: the peak's curvature, at most
 * L_D^2 M_R ~ 0.05 s^-2, puts the grid within 1e-8 of it). */
static void test_protocol_vs_rk4(void **state)
{
	(void)state;
	for (int g = 0; g < 2; g++) {
		struct sim_fatigue_params p;
		sim_fatigue_params_default((enum sim_group)g, &p);
		double *pk, ma, mf;
		int n;
		assert_int_equal(sim_fatigue_protocol(&p, 7, 3, 900, &pk, &n, &ma, &mf, NULL), 0);
		assert_int_equal(n, 90);
		double a = 1, f = 0;
		for (int k = 0; k < 90; k++) {
			double best = a;
			for (int i = 0; i < 7000; i++) {
				rk4(&p, &a, &f, 1, 1e-3, 1e-3);
				best = fmax(best, a);
			}
			NEAR(pk[k], best, 1e-8);
			rk4(&p, &a, &f, 0, 3, 1e-3);
		}
		NEAR(ma, a, 1e-9);
		NEAR(mf, f, 1e-9);
		free(pk);
	}
}

/* The check: the protocol ends at 0.50 +- 0.03 of the fresh
 * strength (final_strength_fraction = M_A at 15 min: what a maximal
 * contraction could reach), and the peaks fall strictly, from exactly 1. */
static void protocol_figures(int g, double *final, double *first, double *last)
{
	struct sim_fatigue_params p;
	sim_fatigue_params_default((enum sim_group)g, &p);
	double *pk, ma, mf;
	int n;
	assert_int_equal(sim_fatigue_protocol(&p, 7, 3, 900, &pk, &n, &ma, &mf, NULL), 0);
	assert_int_equal(n, 90);
	assert_true(pk[0] == 1.0);
	for (int k = 1; k < n; k++)
		if (!(pk[k] < pk[k - 1])) {
			print_error("%s: peak %d = %.12g does not fall below peak %d = %.12g\n", gname(g), k, pk[k],
				    k - 1, pk[k - 1]);
			fail();
		}
	printf("# %s: final_strength_fraction %.4f (M_F %.4f), peaks: first %.4f, second %.4f, last %.4f\n",
	       gname(g), ma, mf, pk[0], pk[1], pk[n - 1]);
	*final = ma;
	*first = pk[0];
	*last = pk[n - 1];
	free(pk);
}

static void test_protocol_flexor(void **state)
{
	(void)state;
	double fin, first, last;
	protocol_figures(SIM_GROUP_FLEXOR, &fin, &first, &last);
	NEAR(fin, 0.50, 0.03);
	NEAR(last, 0.50, 0.03);
}

/* Extensors: with Table 1's parameters the model of docs/design.md §3.3 ends at
 * 0.5397 (test_protocol_vs_rk4 confirms it independently; so do the
 * original 3CC controller and residual capacity 1 - M_F).  The periodic
 * steady state bounds it: with M_R ~ 0, M_F/M_A -> 7F / (R (7 + 3r)) = 0.886,
 * i.e. M_A -> 0.530, so no implementation of this model with these
 * parameters reaches the 0.50 +- 0.03; it is "near 50 %" as
 * docs/design.md words it.  Decision (docs/method.md): the model and Table 1 stay as
 * published; this test pins the figure to the independent RK4 reference and
 * bounds it within 0.05 of 50 %. */
#define EXTENSOR_FINAL 0.539657184109 /* RK4 at 1 ms, independently of fatigue.c */
static void test_protocol_extensor(void **state)
{
	(void)state;
	double fin, first, last;
	protocol_figures(SIM_GROUP_EXTENSOR, &fin, &first, &last);
	NEAR(fin, EXTENSOR_FINAL, 1e-9);
	NEAR(fin, 0.50, 0.05);
}


/* Cut-short phases, the count of contractions, and the argument checks. */
static void test_protocol_edges(void **state)
{
	(void)state;
	struct sim_fatigue_params p;
	sim_fatigue_params_default(SIM_GROUP_FLEXOR, &p);
	double *pk, ma, mf;
	int n;
	/* 12 s = work 7, rest 3, work 2 */
	assert_int_equal(sim_fatigue_protocol(&p, 7, 3, 12, &pk, &n, &ma, &mf, NULL), 0);
	assert_int_equal(n, 2);
	double a = 1, f = 0;
	sim_fatigue_step(&p, &a, &f, 1, 7);
	sim_fatigue_step(&p, &a, &f, 0, 3);
	double a2 = a;
	sim_fatigue_step(&p, &a, &f, 1, 2);
	NEAR(ma, a, 1e-15);
	NEAR(mf, f, 1e-15);
	assert_true(pk[1] >= a2 - 1e-15);
	free(pk);
	/* 8.5 s: the rest is cut short; peaks may be NULL */
	assert_int_equal(sim_fatigue_protocol(&p, 7, 3, 8.5, NULL, &n, &ma, NULL, NULL), 0);
	assert_int_equal(n, 1);
	a = 1, f = 0;
	sim_fatigue_step(&p, &a, &f, 1, 7);
	sim_fatigue_step(&p, &a, &f, 0, 1.5);
	NEAR(ma, a, 1e-15);
	/* no rest: a sustained contraction */
	assert_int_equal(sim_fatigue_protocol(&p, 10, 0, 100, NULL, &n, &ma, NULL, NULL), 0);
	assert_int_equal(n, 10);
	a = 1, f = 0;
	sim_fatigue_step(&p, &a, &f, 1, 100);
	NEAR(ma, a, 1e-13);

	char err[SIM_ERR_LEN];
	assert_int_equal(sim_fatigue_protocol(&p, 0, 3, 900, NULL, &n, NULL, NULL, err), SIM_EINVAL);
	CONTAINS(err, "work_s");
	assert_int_equal(sim_fatigue_protocol(&p, 7, -1, 900, NULL, &n, NULL, NULL, err), SIM_EINVAL);
	CONTAINS(err, "rest_s");
	assert_int_equal(sim_fatigue_protocol(&p, 7, 3, NAN, NULL, &n, NULL, NULL, err), SIM_EINVAL);
	CONTAINS(err, "duration_s");
	assert_int_equal(sim_fatigue_protocol(&p, 1e-6, 0, 1e6, NULL, &n, NULL, NULL, err), SIM_EINVAL);
	CONTAINS(err, "cycles");
	struct sim_fatigue_params q = p;
	q.R = 0;
	assert_int_equal(sim_fatigue_protocol(&q, 7, 3, 900, NULL, &n, NULL, NULL, err), SIM_EINVAL);
	CONTAINS(err, "R:");
	q = p;
	q.r = 0.5;
	assert_int_equal(sim_fatigue_protocol(&q, 7, 3, 900, NULL, &n, NULL, NULL, err), SIM_EINVAL);
	CONTAINS(err, "r:");
	q = p;
	q.F = -1;
	assert_int_equal(sim_fatigue_protocol(&q, 7, 3, 900, NULL, &n, NULL, NULL, err), SIM_EINVAL);
	CONTAINS(err, "F:");
	q = p;
	q.LD = 0;
	assert_int_equal(sim_fatigue_protocol(&q, 7, 3, 900, NULL, &n, NULL, NULL, err), SIM_EINVAL);
	CONTAINS(err, "LD:");
}

/* ------------------------------------------------------------------------ */
/* Calibration                                                               */
/* ------------------------------------------------------------------------ */

/* Synthetic protocol data: the force 100 M_A of a muscle with parameters p
 * sampled at hz for 15 min, plus Gaussian noise sd (mt19937, seed); at
 * rest the sensor reads |noise|.  Integer hz puts the phase boundaries on
 * samples (work: index mod 10 hz < 7 hz), and the model is advanced with
 * sim_fatigue_step, split at the end of each work phase. */
static int synth(const struct sim_fatigue_params *p, int hz, double sd, unsigned long seed, double **tp, double **yp)
{
	int n = 900 * hz;
	double *t = malloc((size_t)n * sizeof *t), *y = malloc((size_t)n * sizeof *y);
	assert_non_null(t);
	assert_non_null(y);
	gsl_rng *r = gsl_rng_alloc(gsl_rng_mt19937);
	gsl_rng_set(r, seed);
	double ma = 1, mf = 0;
	for (int i = 0; i < n; i++) {
		int work = i % (10 * hz) < 7 * hz;
		t[i] = (double)i / hz;
		y[i] = work ? 100 * ma + gsl_ran_gaussian(r, sd) : fabs(gsl_ran_gaussian(r, sd));
		double now = t[i], next = (double)(i + 1) / hz, wend = (i / (10 * hz)) * 10.0 + 7;
		if (work && next > wend) {
			sim_fatigue_step(p, &ma, &mf, 1, wend - now);
			now = wend;
		}
		sim_fatigue_step(p, &ma, &mf, now < wend ? 1 : 0, next - now);
	}
	gsl_rng_free(r);
	*tp = t;
	*yp = y;
	return n;
}

/* SSE of the model with parameters p against synth()'s data, computed the
 * same way synth() made it (independently of the calibration's code). */
static double synth_sse(const struct sim_fatigue_params *p, int hz, const double *y, int n)
{
	double ma = 1, mf = 0, s = 0;
	for (int i = 0; i < n; i++) {
		int work = i % (10 * hz) < 7 * hz;
		if (work)
			s += (100 * ma - y[i]) * (100 * ma - y[i]);
		double now = (double)i / hz, next = (double)(i + 1) / hz, wend = (i / (10 * hz)) * 10.0 + 7;
		if (work && next > wend) {
			sim_fatigue_step(p, &ma, &mf, 1, wend - now);
			now = wend;
		}
		sim_fatigue_step(p, &ma, &mf, now < wend ? 1 : 0, next - now);
	}
	return s;
}

/* Write the data as a CSV in $TMPDIR (%.17g round-trips exactly). */
static void write_csv(const char *path, const double *t, const double *y, int n)
{
	FILE *f = fopen(path, "w");
	assert_non_null(f);
	fprintf(f, "time_s,percent_mvc\n");
	for (int i = 0; i < n; i++)
		fprintf(f, "%.17g,%.17g\n", t[i], y[i]);
	assert_int_equal(fclose(f), 0);
}

static void start_middle(struct sim_fatigue_params *p)
{
	p->F = p->R = 1e-3; /* the geometric middle of the bounds */
	p->r = 10;
}

/* Recovery within 5 % of F, R and r from synthetic data, both groups, the
 * annealing started from the middle of the bounds, the data going through
 * a CSV file and the reader.
 *
 * The noise: 20 Hz for 15 min (12600 samples in work phases), Gaussian sd
 * 0.03 %MVC.  Small because of identifiability, not convenience: R and r
 * are split only by the recovery during contractions (R M_F ~ 1.6e-4 /s
 * against F M_A ~ 2e-3 /s), and the Cramer-Rao bound of this design
 * (Fisher information from the model's sensitivities, computed while
 * writing this test) is sd(log R), sd(log r) = 0.33, 0.36 (extensor) and
 * 0.11, 0.13 (flexor) per %MVC of noise: at sd = 1 %MVC that is 11-36 %
 * (16-51 % at 10 Hz) and no estimator can promise 5 %.  At 0.03 %MVC the extensor's
 * r has sd 1.1 %, so 5 % is 4.6 sd: any correct least-squares fit passes
 * for any seed with probability > 0.99999, and a wrong one (a local
 * minimum, a bad model evaluation) misses by far more. */
static void test_calibrate_recovers(void **state)
{
	(void)state;
	double t0 = now_s();
	for (int g = 0; g < 2; g++) {
		struct sim_fatigue_params truth, p;
		sim_fatigue_params_default((enum sim_group)g, &truth);
		double *t, *y;
		int n = synth(&truth, 20, 0.03, 1000 + (unsigned long)g, &t, &y);
		const char *tmp = getenv("TMPDIR");
		char tpl[512];
		snprintf(tpl, sizeof tpl, "%s/htat-fatigue-XXXXXX", tmp && *tmp ? tmp : "/tmp");
		int fd = mkstemp(tpl);
		assert_true(fd >= 0);
		close(fd);
		write_csv(tpl, t, y, n);
		double *t2, *y2;
		int n2;
		char err[SIM_ERR_LEN];
		assert_int_equal(sim_fatigue_csv_load(tpl, &t2, &y2, &n2, err), 0);
		unlink(tpl);
		assert_int_equal(n2, n);
		assert_memory_equal(t2, t, (size_t)n * sizeof *t);
		assert_memory_equal(y2, y, (size_t)n * sizeof *y);

		p = truth;
		start_middle(&p);
		double sse;
		int nused;
		double t1 = now_s();
		assert_int_equal(sim_fatigue_calibrate(t2, y2, n2, 7, 3, 1, &p, &sse, &nused, err), 0);
		double el = now_s() - t1;
		printf("# %s, sd 0.03 %%MVC: F %+.3f%% R %+.3f%% r %+.3f%% (rms %.4f %%MVC, %d samples, %.2f s)\n",
		       gname(g), 100 * (p.F / truth.F - 1), 100 * (p.R / truth.R - 1), 100 * (p.r / truth.r - 1),
		       sqrt(sse / nused), nused, el);
		assert_int_equal(nused, 12600);
		REL(p.F, truth.F, 0.05);
		REL(p.R, truth.R, 0.05);
		REL(p.r, truth.r, 0.05);
		/* the fit is a least-squares minimum: no worse than the truth */
		double st = synth_sse(&truth, 20, y, n);
		assert_true(sse <= st * (1 + 1e-9));
		NEAR(sse, synth_sse(&p, 20, y, n), 1e-9 * sse);
		free(t);
		free(y);
		free(t2);
		free(y2);
	}
	printf("# calibration test: %.2f s\n", now_s() - t0);
}

/* Realistic noise, sd = 1 %MVC at 10 Hz: what the data determine is
 * recovered -- F (Cramer-Rao sd 0.16 %, tested at 1 %) and r R (sd 2.4 %
 * flexor, 4.3 % extensor, tested at 15 %) -- and the fit reaches the
 * least-squares minimum (SSE no larger than at the true parameters, which
 * is what a stuck annealing or polish would violate).  R and r alone are
 * printed, not tested (see test_calibrate_recovers). */
static void test_calibrate_noisy(void **state)
{
	(void)state;
	for (int g = 0; g < 2; g++) {
		struct sim_fatigue_params truth, p;
		sim_fatigue_params_default((enum sim_group)g, &truth);
		double *t, *y;
		int n = synth(&truth, 10, 1.0, 77 + (unsigned long)g, &t, &y);
		p = truth;
		start_middle(&p);
		double sse;
		int nused;
		assert_int_equal(sim_fatigue_calibrate(t, y, n, 7, 3, 5, &p, &sse, &nused, NULL), 0);
		double st = synth_sse(&truth, 10, y, n);
		printf("# %s, sd 1 %%MVC: F %+.2f%% rR %+.2f%% (R %+.1f%%, r %+.1f%%), SSE %.2f vs %.2f at the truth\n",
		       gname(g), 100 * (p.F / truth.F - 1), 100 * (p.r * p.R / (truth.r * truth.R) - 1),
		       100 * (p.R / truth.R - 1), 100 * (p.r / truth.r - 1), sse, st);
		assert_true(sse <= st * (1 + 1e-9));
		REL(p.F, truth.F, 0.01);
		REL(p.r * p.R, truth.r * truth.R, 0.15);
		/* deterministic for a seed: the same bits again */
		struct sim_fatigue_params q = truth;
		start_middle(&q);
		double sse2;
		assert_int_equal(sim_fatigue_calibrate(t, y, n, 7, 3, 5, &q, &sse2, &nused, NULL), 0);
		assert_true(q.F == p.F && q.R == p.R && q.r == p.r && sse2 == sse);
		free(t);
		free(y);
	}
}

/* The committed fixture: flexor Table 1 parameters, 5 Hz, sd 1 %MVC
 * (mt19937 seed 2024, the generator of synth() at 5 Hz, printed with 3
 * decimals).  F is recovered within 2 % (Cramer-Rao sd 0.23 %). */
static void test_calibrate_fixture(void **state)
{
	(void)state;
	double *t, *y, sse;
	int n, nused;
	char err[SIM_ERR_LEN];
	assert_int_equal(sim_fatigue_csv_load(DATA "fatigue_synthetic_flexor.csv", &t, &y, &n, err), 0);
	assert_int_equal(n, 4500);
	struct sim_fatigue_params p;
	sim_fatigue_params_default(SIM_GROUP_FLEXOR, &p);
	assert_int_equal(sim_fatigue_calibrate(t, y, n, 7, 3, 1, &p, &sse, &nused, err), 0);
	assert_int_equal(nused, 3150);
	REL(p.F, 0.006766, 0.02);
	NEAR(sqrt(sse / nused), 1.0, 0.05); /* the residual is the noise */
	free(t);
	free(y);
}

static void test_calibrate_bad_input(void **state)
{
	(void)state;
	double t[12], y[12], sse;
	for (int i = 0; i < 12; i++)
		t[i] = 0.5 * i, y[i] = 100 - i;
	struct sim_fatigue_params p;
	sim_fatigue_params_default(SIM_GROUP_FLEXOR, &p);
	char err[SIM_ERR_LEN];
	assert_int_equal(sim_fatigue_calibrate(t, y, 9, 7, 3, 1, &p, &sse, NULL, err), SIM_EINVAL);
	CONTAINS(err, "n:");
	t[5] = t[4];
	assert_int_equal(sim_fatigue_calibrate(t, y, 12, 7, 3, 1, &p, &sse, NULL, err), SIM_EINVAL);
	CONTAINS(err, "time_s[5]");
	t[5] = 2.5;
	y[3] = NAN;
	assert_int_equal(sim_fatigue_calibrate(t, y, 12, 7, 3, 1, &p, &sse, NULL, err), SIM_EINVAL);
	CONTAINS(err, "percent_mvc[3]");
	y[3] = 97;
	assert_int_equal(sim_fatigue_calibrate(t, y, 12, 0, 3, 1, &p, &sse, NULL, err), SIM_EINVAL);
	CONTAINS(err, "work_s");
	/* every sample in a rest phase: nothing to compare */
	for (int i = 0; i < 12; i++)
		t[i] = 7.1 + 0.2 * i;
	assert_int_equal(sim_fatigue_calibrate(t, y, 12, 7, 3, 1, &p, &sse, NULL, err), SIM_EINVAL);
	CONTAINS(err, "work phases");
}

/* ------------------------------------------------------------------------ */
/* The %MVC reader                                                           */
/* ------------------------------------------------------------------------ */

/* Blanks around fields, CRLF and blank lines are fine; values exact. */
static void test_csv_good(void **state)
{
	(void)state;
	double *t, *y;
	int n;
	char err[SIM_ERR_LEN];
	assert_int_equal(sim_fatigue_csv_load(DATA "fatigue_good_small.csv", &t, &y, &n, err), 0);
	assert_int_equal(n, 12);
	for (int i = 0; i < n; i++) {
		assert_true(t[i] == 0.25 * i);
		assert_true(y[i] == 100 - 1.5 * i);
	}
	free(t);
	free(y);
}

static void bad_csv(const char *file, const char *where, const char *what)
{
	char path[256], err[SIM_ERR_LEN], want[300];
	snprintf(path, sizeof path, DATA "%s", file);
	snprintf(want, sizeof want, "%s:%s", path, where);
	double *t = (double *)&t, *y = NULL;
	int n = -1;
	int rc = sim_fatigue_csv_load(path, &t, &y, &n, err);
	if (rc != SIM_EPARSE) {
		print_error("%s: returned %d (%s), want SIM_EPARSE\n", file, rc, rc ? err : "ok");
		fail();
	}
	CONTAINS(err, want);
	CONTAINS(err, what);
	assert_true(t == (double *)&t && y == NULL && n == -1); /* untouched on failure */
}

static void test_csv_bad(void **state)
{
	(void)state;
	bad_csv("fatigue_bad_header.csv", "1:", "header");
	bad_csv("fatigue_bad_malformed.csv", "6:", "two numbers");
	bad_csv("fatigue_bad_columns.csv", "4:", "two numbers");
	bad_csv("fatigue_bad_nan.csv", "3:", "two numbers");
	bad_csv("fatigue_bad_time.csv", "8:", "does not increase");
	bad_csv("fatigue_bad_negtime.csv", "7:", "negative");
	bad_csv("fatigue_bad_percent.csv", "5:", "out of [0, 150]");
	bad_csv("fatigue_bad_short.csv", "6:", "at least 10");
}

static void test_csv_missing(void **state)
{
	(void)state;
	double *t, *y;
	int n;
	char err[SIM_ERR_LEN];
	assert_int_equal(sim_fatigue_csv_load(DATA "fatigue_no_such_file.csv", &t, &y, &n, err), -ENOENT);
	CONTAINS(err, DATA "fatigue_no_such_file.csv");
}

int main(void)
{
	struct CMUnitTest tests[] = {
		cmocka_unit_test(test_defaults),
		cmocka_unit_test(test_deriv_equations),
		cmocka_unit_test(test_rest_blend),
		cmocka_unit_test(test_step_vs_rk4),
		cmocka_unit_test(test_invariant_random),
		cmocka_unit_test(test_steady_state),
		cmocka_unit_test(test_rest_recovery),
		cmocka_unit_test(test_protocol_vs_rk4),
		cmocka_unit_test(test_protocol_flexor),
		cmocka_unit_test(test_protocol_extensor),
		cmocka_unit_test(test_protocol_edges),
		cmocka_unit_test(test_calibrate_recovers),
		cmocka_unit_test(test_calibrate_noisy),
		cmocka_unit_test(test_calibrate_fixture),
		cmocka_unit_test(test_calibrate_bad_input),
		cmocka_unit_test(test_csv_good),
		cmocka_unit_test(test_csv_bad),
		cmocka_unit_test(test_csv_missing),
	};
	return cmocka_run_group_tests_name("fatigue", tests, NULL, NULL);
}
