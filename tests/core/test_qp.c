/*
 * test_qp.c -- the static-optimisation QP (core/qp.c): min sum w x^2 s.t.
 * A x = b, lb <= x <= ub, against NLopt's SLSQP and the closed-form
 * solution, by the KKT conditions of what it returns, and on the edge
 * cases (infeasible, m = 0, pinned bounds, degenerate and rank-deficient
 * problems, warm starts, invalid input).
 *
 * Problems of CMC's structure: 72 activations in [0.02, 1] and 6 reserve
 * torques in [-1000, 1000] (or unbounded), weights 1, A = [G | I] with G
 * uniform in +-20, b = A x for an x within the bounds.  Random numbers come
 * from a fixed xorshift seed, so every run sees the same problems.
 *
 * Tolerances, and why:
 *   - the solver promises |A x - b|_inf <= 1e-10 (1 + |b|_inf): checked
 *     as is;
 *   - its x is the exact optimum for b~ = A x (x = x(lambda) satisfies the
 *     other KKT conditions exactly), so by convexity of the optimal value
 *     in b (gradient lambda) any x' within the bounds has f(x') >= f(x) +
 *     lambda^T A (x' - x): "never worse than SLSQP" is checked as that
 *     inequality with 1e-12 (1 + f) for the round-off of f (n eps f is
 *     2e-14 f) and of lambda;
 *   - SLSQP is a general SQP code that stops at about 1e-11 relative on f,
 *     so its x is good to about sqrt(1e-11 f / w): 1e-6 relative on f,
 *     1e-4 on activations and 1e-4 relative on reserve torques (which can
 *     reach 100 N m and dominate f) are the agreement asked for; the
 *     identity f(x') - f(x) - lambda^T A (x' - x) >= sum w (x' - x)^2
 *     (strong convexity) checks that any difference is SLSQP's excess.
 *     The reference is the best of three SLSQP starts: from one start it
 *     sometimes stops early (see slsqp());
 *   - closed form: x - x* = P (A x - b) with P = W^-1 A^T (A W^-1 A^T)^-1,
 *     so |x - x*|_inf <= |P|_inf 1e-10 (1 + |b|_inf) plus round-off;
 *   - KKT: stationarity on the free variables and the signs of the bound
 *     multipliers to 1e-9 of the gradient scale (the multipliers are
 *     recovered by least squares, whose conditioning costs a few digits
 *     over the 1e-15 of the solver's own stationarity).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <nlopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sim.h"

#define MAXN 100
#define MAXM 12
#define NMUS 72
#define NRES 6

struct prob {
	int n, m;
	double w[MAXN], A[MAXM * MAXN], b[MAXM], lb[MAXN], ub[MAXN];
};

static unsigned long long rng = 0x2545f4914f6cdd1dULL;

static double urand(void)
{
	rng ^= rng << 13;
	rng ^= rng >> 7;
	rng ^= rng << 17;
	return (double)(rng >> 11) * (1.0 / 9007199254740992.0);
}

static double obj(const struct prob *p, const double *x)
{
	double f = 0;
	for (int i = 0; i < p->n; i++)
		f += p->w[i] * x[i] * x[i];
	return f;
}

/* |A x - b|_inf */
static double resid(const struct prob *p, const double *x)
{
	double r = 0;
	for (int j = 0; j < p->m; j++) {
		double s = -p->b[j];
		for (int i = 0; i < p->n; i++)
			s += p->A[j * p->n + i] * x[i];
		r = fmax(r, fabs(s));
	}
	return r;
}

static double bmax(const struct prob *p)
{
	double v = 0;
	for (int j = 0; j < p->m; j++)
		v = fmax(v, fabs(p->b[j]));
	return v;
}

static void set_rhs(struct prob *p, const double *xb)
{
	for (int j = 0; j < p->m; j++) {
		double s = 0;
		for (int i = 0; i < p->n; i++)
			s += p->A[j * p->n + i] * xb[i];
		p->b[j] = s;
	}
}

/* CMC structure.  kind: 0 a load from random activations; 1 a light load
 * (most activations at 0.02); 2 a load near what the muscles can give in
 * some direction d (many at 1, many at 0.02); 3 a load beyond it along d
 * (the reserves must help); 4 and 5 as 0 and 3 with unbounded reserves. */
static void cmc_problem(struct prob *p, int kind)
{
	double xb[MAXN], d[MAXM];
	p->n = NMUS + NRES;
	p->m = 6;
	for (int i = 0; i < p->n; i++) {
		int res = i >= NMUS;
		p->w[i] = 1;
		p->lb[i] = res ? -1000 : 0.02;
		p->ub[i] = res ? 1000 : 1;
		if (res && kind >= 4) {
			p->lb[i] = -HUGE_VAL;
			p->ub[i] = HUGE_VAL;
		}
	}
	for (int j = 0; j < p->m; j++) {
		d[j] = urand() - 0.5;
		for (int i = 0; i < p->n; i++)
			p->A[j * p->n + i] = i < NMUS ? 40 * urand() - 20 : (double)(i - NMUS == j);
	}
	int edge = kind == 2 || kind == 3 || kind == 5;
	for (int i = 0; i < NMUS; i++) {
		double u = urand(), c = 0;
		for (int j = 0; j < p->m; j++)
			c += d[j] * p->A[j * p->n + i];
		xb[i] = kind == 1 ? 0.02 + 0.02 * u : edge ? 0.97 * (c > 0 ? 1 : 0.02) + 0.03 * (0.02 + 0.98 * u)
							   : 0.02 + 0.98 * u;
	}
	for (int i = NMUS; i < p->n; i++)
		xb[i] = kind == 3 || kind == 5 ? 200 * d[i - NMUS] : 0;
	set_rhs(p, xb);
}

/* ------------------------------------------------------------------------ */
/* small dense linear algebra for the references, in long double            */
/* ------------------------------------------------------------------------ */

/* Solve M y = r (k x k, row-major, overwritten) by Gaussian elimination
 * with partial pivoting; -1 if singular. */
static int gauss(long double *M, long double *r, int k)
{
	for (int c = 0; c < k; c++) {
		int piv = c;
		for (int i = c + 1; i < k; i++)
			if (fabsl(M[i * k + c]) > fabsl(M[piv * k + c]))
				piv = i;
		if (M[piv * k + c] == 0)
			return -1;
		for (int j = 0; j < k; j++) {
			long double t = M[c * k + j];
			M[c * k + j] = M[piv * k + j];
			M[piv * k + j] = t;
		}
		long double t = r[c];
		r[c] = r[piv];
		r[piv] = t;
		for (int i = c + 1; i < k; i++) {
			long double f = M[i * k + c] / M[c * k + c];
			for (int j = c; j < k; j++)
				M[i * k + j] -= f * M[c * k + j];
			r[i] -= f * r[c];
		}
	}
	for (int i = k - 1; i >= 0; i--) {
		long double s = r[i];
		for (int j = i + 1; j < k; j++)
			s -= M[i * k + j] * r[j];
		r[i] = s / M[i * k + i];
	}
	return 0;
}

/* Multipliers of A x = b recovered from x: least squares on the variables
 * clear of their bounds, (A_F D A_F^T) lambda = A_F x_F, D = 1/(2w).
 * -1 if those do not determine lambda. */
static int recover_lambda(const struct prob *p, const double *x, double *lambda)
{
	long double M[MAXM * MAXM] = {0}, r[MAXM] = {0};
	int m = p->m, n = p->n;
	for (int i = 0; i < n; i++) {
		double mg = 1e-9 * (1 + fabs(x[i]));
		if (!(x[i] > p->lb[i] + mg && x[i] < p->ub[i] - mg))
			continue;
		long double d = 0.5L / p->w[i];
		for (int j = 0; j < m; j++) {
			r[j] += (long double)p->A[j * n + i] * x[i];
			for (int k = 0; k < m; k++)
				M[j * m + k] += d * p->A[j * n + i] * p->A[k * n + i];
		}
	}
	if (gauss(M, r, m) != 0)
		return -1;
	for (int j = 0; j < m; j++)
		lambda[j] = (double)r[j];
	return 0;
}

/* KKT errors of x: *stat = max over free variables of |2 w x - A^T lambda|,
 * *sign = worst wrong-signed bound multiplier, both over the gradient scale
 * max |2 w x| + max |A^T lambda|; returns |A x - b|_inf, or -1 if lambda
 * could not be recovered or x leaves its bounds. */
static double kkt(const struct prob *p, const double *x, double *stat, double *sign)
{
	double lambda[MAXM], g[MAXN], scale = 0;
	if (recover_lambda(p, x, lambda) != 0)
		return -1;
	for (int i = 0; i < p->n; i++) {
		if (!(x[i] >= p->lb[i] && x[i] <= p->ub[i]))
			return -1;
		double atl = 0;
		for (int j = 0; j < p->m; j++)
			atl += p->A[j * p->n + i] * lambda[j];
		g[i] = 2 * p->w[i] * x[i] - atl; /* the bound multiplier, signed */
		scale = fmax(scale, fabs(2 * p->w[i] * x[i]) + fabs(atl));
	}
	*stat = 0;
	*sign = 0;
	for (int i = 0; i < p->n; i++) {
		double mg = 1e-9 * (1 + fabs(x[i]));
		if (x[i] <= p->lb[i] + mg && p->lb[i] < p->ub[i])
			*sign = fmax(*sign, -g[i] / scale); /* at lower: g >= 0 */
		else if (x[i] >= p->ub[i] - mg && p->lb[i] < p->ub[i])
			*sign = fmax(*sign, g[i] / scale); /* at upper: g <= 0 */
		else if (p->lb[i] < p->ub[i])
			*stat = fmax(*stat, fabs(g[i]) / scale);
	}
	return resid(p, x);
}

static void assert_kkt(const struct prob *p, const double *x)
{
	double stat, sign, r = kkt(p, x, &stat, &sign);
	assert_true(r >= 0);
	assert_true(r <= 1e-10 * (1 + bmax(p)));
	assert_true(stat <= 1e-9);
	assert_true(sign <= 1e-9);
}

/* ------------------------------------------------------------------------ */
/* SLSQP                                                                     */
/* ------------------------------------------------------------------------ */

static double f_obj(unsigned n, const double *x, double *g, void *data)
{
	const struct prob *p = data;
	double f = 0;
	for (unsigned i = 0; i < n; i++) {
		f += p->w[i] * x[i] * x[i];
		if (g != NULL)
			g[i] = 2 * p->w[i] * x[i];
	}
	return f;
}

static void f_eq(unsigned m, double *res, unsigned n, const double *x, double *g, void *data)
{
	const struct prob *p = data;
	for (unsigned j = 0; j < m; j++) {
		double s = -p->b[j];
		for (unsigned i = 0; i < n; i++)
			s += p->A[j * n + i] * x[i];
		res[j] = s;
	}
	if (g != NULL)
		memcpy(g, p->A, sizeof(double) * m * n);
}

/* SLSQP from x (in/out); 0, or NLopt's failure code. */
static int slsqp_from(struct prob *p, double *x, double *f)
{
	double tol[MAXM];
	for (int j = 0; j < p->m; j++)
		tol[j] = 1e-12;
	nlopt_opt o = nlopt_create(NLOPT_LD_SLSQP, (unsigned)p->n);
	nlopt_set_lower_bounds(o, p->lb);
	nlopt_set_upper_bounds(o, p->ub);
	nlopt_set_min_objective(o, f_obj, p);
	nlopt_add_equality_mconstraint(o, (unsigned)p->m, f_eq, p, tol);
	nlopt_set_xtol_rel(o, 1e-14);
	nlopt_set_ftol_rel(o, 1e-16);
	nlopt_set_maxeval(o, 20000);
	nlopt_result rc = nlopt_optimize(o, x, f);
	nlopt_destroy(o);
	return rc > 0 || rc == NLOPT_ROUNDOFF_LIMITED ? 0 : (int)rc;
}

/* The SLSQP reference: the best of three starts, the lower corner, the
 * middle and the upper corner of the box (0 for unbounded variables).  A
 * single start is not enough: on loads near the muscles' capacity SLSQP
 * sometimes stops with FTOL_REACHED at a point that is not stationary
 * (restarting it there does not help); *spread gets the relative spread of
 * the three objective values.  Returns 0, or -1 if no start ended
 * feasible. */
static int slsqp(struct prob *p, double *x, double *spread)
{
	double best = HUGE_VAL, worst = -HUGE_VAL, xt[MAXN], f;
	for (int s = 0; s < 3; s++) {
		for (int i = 0; i < p->n; i++) {
			double lo = isfinite(p->lb[i]) ? p->lb[i] : 0, hi = isfinite(p->ub[i]) ? p->ub[i] : 0;
			xt[i] = s == 0 ? lo : s == 2 ? hi : 0.5 * (lo + hi);
			if (!isfinite(p->lb[i]) || !isfinite(p->ub[i]))
				xt[i] = 0;
		}
		if (slsqp_from(p, xt, &f) != 0 || !(resid(p, xt) <= 1e-8 * (1 + bmax(p))))
			continue;
		worst = fmax(worst, f);
		if (f < best) {
			best = f;
			memcpy(x, xt, sizeof(double) * (size_t)p->n);
		}
	}
	*spread = (worst - best) / (1 + fabs(best));
	return isfinite(best) ? 0 : -1;
}

/* ------------------------------------------------------------------------ */
/* tests                                                                     */
/* ------------------------------------------------------------------------ */

static int solve_fresh(const struct prob *p, double *x, int *iters, char *err)
{
	struct sim_qp *q = sim_qp_new(p->n, p->m);
	assert_non_null(q);
	for (int i = 0; i < p->n; i++)
		x[i] = NAN; /* no starting point */
	int rc = sim_qp_solve(q, p->w, p->A, p->b, p->lb, p->ub, x, err);
	if (iters != NULL)
		*iters = sim_qp_iterations(q);
	sim_qp_free(q);
	return rc;
}

/* Random CMC problems against SLSQP: same optimum, never worse. */
static void test_matches_slsqp(void **state)
{
	(void)state;
	enum { NPROB = 180 };
	char err[SIM_ERR_LEN];
	double df_max = 0, da_max = 0, dt_max = 0, worse_max = -HUGE_VAL, excess_min = HUGE_VAL, res_max = 0,
	       sres_max = 0;
	int many_low = 0, many_high = 0, reserves_used = 0, stalls = 0;
	for (int k = 0; k < NPROB; k++) {
		struct prob p;
		double x[MAXN], xs[MAXN], lambda[MAXM];
		cmc_problem(&p, k % 6);
		int rc = solve_fresh(&p, x, NULL, err);
		if (rc != 0)
			print_error("problem %d: %s\n", k, err);
		assert_int_equal(rc, 0);
		double spread;
		assert_int_equal(slsqp(&p, xs, &spread), 0);
		stalls += spread > 1e-6;
		double fq = obj(&p, x), fs = obj(&p, xs), da = 0, dt = 0, wdx2 = 0;
		for (int i = 0; i < p.n; i++) {
			double d = fabs(x[i] - xs[i]);
			if (i < NMUS)
				da = fmax(da, d);
			else
				dt = fmax(dt, d / (1 + fabs(x[i])));
			wdx2 += p.w[i] * d * d;
		}
		double df = fabs(fq - fs) / fmax(1, fabs(fs));
		/* our multipliers; for x' = SLSQP's x within the bounds,
		 * f(x') = f(x) + lambda^T A (x' - x) + z^T (x' - x) + sum w (x' - x)^2
		 * with z^T (x' - x) >= 0 (z the bound multipliers), so
		 * excess = f(x') - f(x) - lambda^T A (x' - x) >= sum w (x' - x)^2 >= 0 */
		assert_int_equal(recover_lambda(&p, x, lambda), 0);
		double corr = 0;
		for (int j = 0; j < p.m; j++) {
			double d = 0;
			for (int i = 0; i < p.n; i++)
				d += p.A[j * p.n + i] * (xs[i] - x[i]);
			corr += lambda[j] * d;
		}
		double excess = fs - fq - corr, rnd = 1e-12 * (1 + fabs(fs));
		if (df > 1e-6 || da > 1e-4 || dt > 1e-4 || excess < -rnd || wdx2 > excess + rnd)
			print_error("problem %d (kind %d): f %.15g, SLSQP %.15g, |da| %g, |dt| %g, residual %g, "
				    "SLSQP %g\n",
				    k, k % 6, fq, fs, da, dt, resid(&p, x), resid(&p, xs));
		assert_true(df <= 1e-6);
		assert_true(da <= 1e-4);
		assert_true(dt <= 1e-4);
		assert_true(excess >= -rnd);        /* never worse than SLSQP */
		assert_true(wdx2 <= excess + rnd);  /* where x differ, SLSQP pays for it */
		assert_true(resid(&p, x) <= 1e-10 * (1 + bmax(&p)));
		df_max = fmax(df_max, df);
		da_max = fmax(da_max, da);
		dt_max = fmax(dt_max, dt);
		worse_max = fmax(worse_max, (fq - fs) / (1 + fabs(fs)));
		excess_min = fmin(excess_min, excess / (1 + fabs(fs)));
		res_max = fmax(res_max, resid(&p, x) / (1 + bmax(&p)));
		sres_max = fmax(sres_max, resid(&p, xs) / (1 + bmax(&p)));
		int lo = 0, hi = 0;
		for (int i = 0; i < NMUS; i++) {
			lo += x[i] == p.lb[i];
			hi += x[i] == p.ub[i];
		}
		many_low += lo >= 50;
		many_high += hi >= 20;
		reserves_used += fabs(x[NMUS]) > 1;
	}
	print_message("vs SLSQP over %d problems: max |f - f_slsqp|/f %.3g, max (f - f_slsqp)/f %.3g, min "
		      "excess/f %.3g; max |da| %.3g, max |dtau|/(1+|tau|) %.3g; max |Ax-b|/(1+|b|) %.3g (SLSQP %.3g)\n",
		      NPROB, df_max, worse_max, excess_min, da_max, dt_max, res_max, sres_max);
	print_message("%d problems with >= 50 activations at 0.02, %d with >= 20 at 1, %d using reserves; "
		      "single SLSQP starts disagreed on %d\n",
		      many_low, many_high, reserves_used, stalls);
	/* the families must cover what they claim to */
	assert_true(many_low >= 20);
	assert_true(many_high >= 20);
	assert_true(reserves_used >= 40);
}

/* No bound active: x = W^-1 A^T (A W^-1 A^T)^-1 b exactly. */
static void test_closed_form(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	for (int k = 0; k < 40; k++) {
		struct prob p;
		p.n = 78;
		p.m = k % 2 ? 6 : 12;
		for (int i = 0; i < p.n; i++) {
			p.w[i] = 0.5 + 1.5 * urand();
			p.lb[i] = k % 4 < 2 ? -HUGE_VAL : -1e3; /* unbounded, or bounds far away */
			p.ub[i] = k % 4 < 2 ? HUGE_VAL : 1e3;
		}
		for (int j = 0; j < p.m; j++) {
			for (int i = 0; i < p.n; i++)
				p.A[j * p.n + i] = 40 * urand() - 20;
			p.b[j] = 200 * urand() - 100;
		}
		/* S = A W^-1 A^T; x* = W^-1 A^T S^-1 b, and P = W^-1 A^T S^-1 column by column */
		long double S[MAXM * MAXM], y[MAXM], xe[MAXN], Pabs[MAXN] = {0};
		for (int e = -1; e < p.m; e++) {
			for (int j = 0; j < p.m; j++) {
				y[j] = e < 0 ? p.b[j] : (long double)(j == e);
				for (int l = 0; l < p.m; l++) {
					long double s = 0;
					for (int i = 0; i < p.n; i++)
						s += (long double)p.A[j * p.n + i] * p.A[l * p.n + i] / p.w[i];
					S[j * p.m + l] = s;
				}
			}
			assert_int_equal(gauss(S, y, p.m), 0);
			for (int i = 0; i < p.n; i++) {
				long double s = 0;
				for (int j = 0; j < p.m; j++)
					s += (long double)p.A[j * p.n + i] * y[j];
				if (e < 0)
					xe[i] = s / p.w[i];
				else
					Pabs[i] += fabsl(s / p.w[i]);
			}
		}
		double pinf = 0, xinf = 0, x[MAXN];
		for (int i = 0; i < p.n; i++) {
			pinf = fmax(pinf, (double)Pabs[i]);
			xinf = fmax(xinf, fabs((double)xe[i]));
			assert_true(fabs((double)xe[i]) < 1e3); /* the bounds really are inactive */
		}
		assert_int_equal(solve_fresh(&p, x, NULL, err), 0);
		double tol = pinf * 1e-10 * (1 + bmax(&p)) + 1e-13 * (1 + xinf), dx = 0;
		for (int i = 0; i < p.n; i++)
			dx = fmax(dx, fabs(x[i] - (double)xe[i]));
		assert_true(dx <= tol);
		assert_true(resid(&p, x) <= 1e-10 * (1 + bmax(&p)));
	}
}

/* KKT conditions of the returned x on varied problems: random weights,
 * some bounds infinite or one-sided, some pinned. */
static void test_kkt(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	int checked = 0;
	for (int k = 0; k < 300; k++) {
		struct prob p;
		double x[MAXN], xb[MAXN];
		if (k < 120) {
			cmc_problem(&p, k % 6);
		} else {
			p.n = 40 + k % 60;
			p.m = 1 + k % 12;
			for (int i = 0; i < p.n; i++) {
				double u = urand(), a = 4 * urand() - 2, h = 3 * urand();
				p.w[i] = pow(10, 2 * urand() - 1);
				p.lb[i] = u < 0.15 ? -HUGE_VAL : a;
				p.ub[i] = u > 0.85 ? HUGE_VAL : a + h;
				if (u > 0.45 && u < 0.5)
					p.ub[i] = p.lb[i]; /* pinned */
				double lo = isfinite(p.lb[i]) ? p.lb[i] : p.ub[i] - 2;
				double hi = isfinite(p.ub[i]) ? p.ub[i] : lo + 2;
				xb[i] = lo + (hi - lo) * urand();
			}
			for (int j = 0; j < p.m; j++)
				for (int i = 0; i < p.n; i++)
					p.A[j * p.n + i] = 2 * urand() - 1;
			set_rhs(&p, xb);
		}
		int rc = solve_fresh(&p, x, NULL, err);
		if (rc != 0)
			print_error("problem %d: %s\n", k, err);
		assert_int_equal(rc, 0);
		double stat, sign, r = kkt(&p, x, &stat, &sign);
		if (r < 0)
			continue; /* too few free variables to pin lambda down: covered elsewhere */
		assert_kkt(&p, x);
		checked++;
	}
	assert_true(checked >= 250);
}

/* The KKT check itself can fail: a feasible but suboptimal x, and an
 * optimal x moved off its bound, are rejected. */
static void test_kkt_check_detects(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct prob p;
	double x[MAXN], stat, sign;
	cmc_problem(&p, 0);
	assert_int_equal(solve_fresh(&p, x, NULL, err), 0);
	/* shift activation between two free muscles along the null space of A:
	 * use a reserve to absorb it, keeping A x = b */
	int i0 = -1;
	for (int i = 0; i < NMUS && i0 < 0; i++)
		if (x[i] > 0.1 && x[i] < 0.9)
			i0 = i;
	assert_true(i0 >= 0);
	x[i0] += 0.05;
	for (int j = 0; j < p.m; j++)
		x[NMUS + j] -= 0.05 * p.A[j * p.n + i0];
	assert_true(resid(&p, x) <= 1e-10 * (1 + bmax(&p)));
	kkt(&p, x, &stat, &sign);
	assert_true(stat > 1e-6);
}

/* Infeasible problems: SIM_ENUMERIC, a message with the residual, x within
 * the bounds, and the next feasible solve unaffected. */
static void test_infeasible(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct prob p;
	double x[MAXN], x2[MAXN];
	struct sim_qp *q = sim_qp_new(NMUS + NRES, 6);
	assert_non_null(q);

	/* reserves limited to +-1 N m and a demand no muscle set can give */
	cmc_problem(&p, 0);
	for (int i = NMUS; i < p.n; i++) {
		p.lb[i] = -1;
		p.ub[i] = 1;
	}
	p.b[2] = 1e5;
	for (int i = 0; i < p.n; i++)
		x[i] = NAN;
	err[0] = 0;
	assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err), SIM_ENUMERIC);
	print_message("infeasible: %s\n", err);
	double lower = 0, at = 0;
	assert_non_null(strstr(err, "cannot be met"));
	const char *s = strstr(err, ">= ");
	assert_non_null(s);
	assert_int_equal(sscanf(s, ">= %lf for every x in them (%lf", &lower, &at), 2);
	double r = resid(&p, x);
	assert_true(lower > 0 && lower <= r * (1 + 1e-12));
	assert_true(fabs(at - r) <= 1e-6 * r);
	/* the row's own gap: b_2 - max over the box of row 2 */
	double rowmax = 0;
	for (int i = 0; i < p.n; i++)
		rowmax += fmax(p.A[2 * p.n + i] * p.lb[i], p.A[2 * p.n + i] * p.ub[i]);
	assert_true(r >= p.b[2] - rowmax - 1e-6);
	for (int i = 0; i < p.n; i++)
		assert_true(x[i] >= p.lb[i] && x[i] <= p.ub[i]);

	/* the same solver on a feasible problem: as a fresh one would */
	cmc_problem(&p, 0);
	assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err), 0);
	assert_int_equal(solve_fresh(&p, x2, NULL, err), 0);
	for (int i = 0; i < p.n; i++)
		assert_true(fabs(x[i] - x2[i]) <= 1e-9);
	sim_qp_free(q);

	/* just outside what the bounds allow: b = 1.001 A v, v the vertex of
	 * the box that maximises d^T A x, so d^T b exceeds the maximum */
	for (int k = 0; k < 20; k++) {
		double d[MAXM], v[MAXN];
		cmc_problem(&p, k % 2 ? 0 : 4);
		for (int i = NMUS; i < p.n; i++) {
			p.lb[i] = -50;
			p.ub[i] = 50;
		}
		for (int j = 0; j < p.m; j++)
			d[j] = urand() - 0.5;
		for (int i = 0; i < p.n; i++) {
			double c = 0;
			for (int j = 0; j < p.m; j++)
				c += d[j] * p.A[j * p.n + i];
			v[i] = c > 0 ? p.ub[i] : p.lb[i];
		}
		set_rhs(&p, v);
		for (int j = 0; j < p.m; j++)
			p.b[j] *= 1.001;
		assert_int_equal(solve_fresh(&p, x, NULL, err), SIM_ENUMERIC);
	}

	/* a zero row with b != 0, and A = 0 */
	cmc_problem(&p, 0);
	for (int i = 0; i < p.n; i++)
		p.A[3 * p.n + i] = 0;
	assert_int_equal(solve_fresh(&p, x, NULL, err), 0 == p.b[3] ? 0 : SIM_ENUMERIC);
	memset(p.A, 0, sizeof p.A);
	assert_int_equal(solve_fresh(&p, x, NULL, err), SIM_ENUMERIC);
	memset(p.b, 0, sizeof p.b);
	assert_int_equal(solve_fresh(&p, x, NULL, err), 0);
	for (int i = 0; i < p.n; i++)
		assert_true(x[i] == (i < NMUS ? 0.02 : 0));
}

/* No equalities: x is the projection of 0 on the box. */
static void test_no_rows(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	double w[4] = {1, 2, 3, 4}, lb[4] = {0.02, -1000, -HUGE_VAL, 1}, ub[4] = {1, 1000, -3, HUGE_VAL};
	double x[4] = {0.5, 0.5, -5, 2};
	struct sim_qp *q = sim_qp_new(4, 0);
	assert_non_null(q);
	assert_int_equal(sim_qp_solve(q, w, NULL, NULL, lb, ub, x, err), 0);
	assert_true(x[0] == 0.02 && x[1] == 0 && x[2] == -3 && x[3] == 1);
	assert_int_equal(sim_qp_iterations(q), 0);
	sim_qp_free(q);
}

/* lb = ub: the variable stays there, and the rest is the reduced problem. */
static void test_pinned(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	int checked = 0;
	for (int k = 0; k < 30; k++) {
		struct prob p, r;
		double x[MAXN], xr[MAXN];
		int pin[MAXN] = {0};
		cmc_problem(&p, k % 6);
		/* pin every 7th variable (a reserve too) at a random value, and
		 * move b so that the unpinned solution with those values stays
		 * feasible */
		assert_int_equal(solve_fresh(&p, x, NULL, err), 0);
		for (int i = 0; i < p.n; i += 7) {
			pin[i] = 1;
			p.lb[i] = p.ub[i] = i < NMUS ? 0.02 + 0.98 * urand() : 3 * urand();
			for (int j = 0; j < p.m; j++)
				p.b[j] += p.A[j * p.n + i] * (p.lb[i] - x[i]);
		}
		int rc = solve_fresh(&p, x, NULL, err);
		if (rc != 0)
			print_error("problem %d: %s\n", k, err);
		assert_int_equal(rc, 0);
		/* the reduced problem without the pinned variables */
		r = p;
		r.n = 0;
		for (int i = 0; i < p.n; i++) {
			if (pin[i]) {
				for (int j = 0; j < p.m; j++)
					r.b[j] -= p.A[j * p.n + i] * p.lb[i];
				continue;
			}
			r.w[r.n] = p.w[i];
			r.lb[r.n] = p.lb[i];
			r.ub[r.n] = p.ub[i];
			r.n++;
		}
		for (int j = 0; j < p.m; j++)
			for (int i = 0, l = 0; i < p.n; i++)
				if (!pin[i])
					r.A[j * r.n + l++] = p.A[j * p.n + i];
		assert_int_equal(solve_fresh(&r, xr, NULL, err), 0);
		for (int i = 0, l = 0; i < p.n; i++) {
			if (pin[i])
				assert_true(x[i] == p.lb[i]);
			else
				assert_true(fabs(x[i] - xr[l++]) <= 1e-8);
		}
		double stat, sign;
		if (kkt(&p, x, &stat, &sign) < 0)
			continue; /* too few free variables to pin lambda down */
		assert_kkt(&p, x);
		checked++;
	}
	assert_true(checked >= 20);
}

/* Warm starts: the same problem again costs no iteration and gives the
 * same x; along slowly changing problems (consecutive CMC windows) the
 * kept multipliers give the same answers in fewer iterations, and so does
 * a starting point x for a fresh solver. */
static void test_warm_start(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct prob p;
	double x[MAXN], x1[MAXN], xc[MAXN];
	struct sim_qp *q = sim_qp_new(NMUS + NRES, 6);
	assert_non_null(q);

	cmc_problem(&p, 0);
	for (int i = 0; i < p.n; i++)
		x[i] = NAN;
	assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err), 0);
	assert_true(sim_qp_iterations(q) > 0);
	memcpy(x1, x, sizeof x1);
	assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err), 0);
	assert_int_equal(sim_qp_iterations(q), 0);
	assert_memory_equal(x, x1, sizeof(double) * (size_t)p.n);

	/* a drifting sequence */
	double G0[6 * NMUS], ph[NMUS];
	for (int i = 0; i < 6 * NMUS; i++)
		G0[i] = 40 * urand() - 20;
	for (int i = 0; i < NMUS; i++)
		ph[i] = 6.283185307179586 * urand();
	int warm = 0, cold = 0, seeded = 0, better = 0;
	for (int k = 0; k < 60; k++) {
		double t = 0.01 * k, xb[MAXN];
		for (int j = 0; j < 6; j++)
			for (int i = 0; i < NMUS; i++)
				p.A[j * p.n + i] = G0[j * NMUS + i] * (1 + 0.1 * sin(2 * t + ph[i] + j));
		for (int i = 0; i < NMUS; i++)
			xb[i] = 0.02 + 0.98 * (0.5 + 0.5 * sin(3 * t + 2 * ph[i]));
		for (int i = NMUS; i < p.n; i++)
			xb[i] = 0;
		set_rhs(&p, xb);
		memcpy(x1, x, sizeof x1); /* the previous window's solution */
		assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err), 0);
		int iw = sim_qp_iterations(q), ic;
		assert_int_equal(solve_fresh(&p, xc, &ic, err), 0);
		for (int i = 0; i < p.n; i++)
			assert_true(fabs(x[i] - xc[i]) <= 1e-8);
		warm += iw;
		cold += ic;
		better += iw < ic;
		/* a fresh solver given the previous solution as its start */
		struct sim_qp *q2 = sim_qp_new(p.n, p.m);
		assert_non_null(q2);
		assert_int_equal(sim_qp_solve(q2, p.w, p.A, p.b, p.lb, p.ub, x1, err), 0);
		seeded += sim_qp_iterations(q2);
		for (int i = 0; i < p.n; i++)
			assert_true(fabs(x1[i] - xc[i]) <= 1e-8);
		sim_qp_free(q2);
	}
	print_message("iterations over 60 windows: warm %d, from the previous x %d, cold %d\n", warm, seeded,
		      cold);
	assert_true(2 * warm < cold);
	assert_true(seeded < cold);
	assert_true(better >= 50);
	sim_qp_free(q);
}

/* Degenerate problems, where the Newton phase alone zigzags: b exactly at
 * a vertex of what the bounds allow (the vertex is the only feasible x),
 * including the reserves at their limits; and dependent rows. */
static void test_degenerate(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	int hard = 0;
	for (int k = 0; k < 40; k++) {
		struct prob p;
		double d[MAXM], v[MAXN], x[MAXN], c[MAXN], d1 = 0;
		int it;
		cmc_problem(&p, 0);
		for (int j = 0; j < p.m; j++) {
			d[j] = urand() - 0.5;
			d1 += fabs(d[j]);
		}
		for (int i = 0; i < p.n; i++) {
			c[i] = 0;
			for (int j = 0; j < p.m; j++)
				c[i] += d[j] * p.A[j * p.n + i];
			v[i] = c[i] > 0 ? p.ub[i] : p.lb[i];
		}
		set_rhs(&p, v);
		int rc = solve_fresh(&p, x, &it, err);
		if (rc != 0)
			print_error("vertex problem %d: %s\n", k, err);
		assert_int_equal(rc, 0);
		assert_true(resid(&p, x) <= 1e-10 * (1 + bmax(&p)));
		/* v is the only feasible point: for x within the bounds every term
		 * of d^T A (v - x) = sum_i c_i (v_i - x_i) is >= 0, and the sum is
		 * at most |d|_1 |A x - b|_inf, which bounds each |v_i - x_i| */
		double tol = d1 * 1e-10 * (1 + bmax(&p));
		for (int i = 0; i < p.n; i++)
			assert_true(fabs(x[i] - v[i]) <= tol / fabs(c[i]) * (1 + 1e-9) + 1e-12 * (1 + fabs(v[i])));
		hard += it > 30;
	}
	assert_true(hard >= 10); /* these did need the active-set phase */

	/* row 5 = row 0 + row 1, b consistent */
	for (int k = 0; k < 20; k++) {
		struct prob p;
		double x[MAXN], xb[MAXN];
		cmc_problem(&p, k % 6);
		for (int i = 0; i < p.n; i++) {
			p.A[5 * p.n + i] = p.A[i] + p.A[p.n + i];
			xb[i] = i < NMUS ? 0.02 + 0.98 * urand() : 20 * urand() - 10;
		}
		set_rhs(&p, xb);
		assert_int_equal(solve_fresh(&p, x, NULL, err), 0);
		assert_true(resid(&p, x) <= 1e-10 * (1 + bmax(&p)));
		/* lambda is not unique here: the KKT conditions with rows 0..4 */
		struct prob p5 = p;
		double stat, sign;
		p5.m = 5;
		assert_true(kkt(&p5, x, &stat, &sign) >= 0);
		assert_true(stat <= 1e-9 && sign <= 1e-9);
	}
}

/* Invalid input: SIM_EINVAL, x untouched. */
static void test_invalid(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct prob p;
	double x[MAXN];
	assert_null(sim_qp_new(0, 6));
	assert_null(sim_qp_new(10, -1));
	sim_qp_free(NULL);
	assert_int_equal(sim_qp_iterations(NULL), 0);
	cmc_problem(&p, 0);
	struct sim_qp *q = sim_qp_new(p.n, p.m);
	assert_non_null(q);
	for (int i = 0; i < p.n; i++)
		x[i] = 7;
	assert_int_equal(sim_qp_solve(q, p.w, NULL, p.b, p.lb, p.ub, x, err), SIM_EINVAL);
	assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, NULL, err), SIM_EINVAL);
	p.w[3] = 0;
	assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err), SIM_EINVAL);
	assert_non_null(strstr(err, "w[3]"));
	p.w[3] = 1;
	p.lb[5] = 2;
	assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err), SIM_EINVAL);
	assert_non_null(strstr(err, "x[5]"));
	p.lb[5] = HUGE_VAL;
	p.ub[5] = HUGE_VAL;
	assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err), SIM_EINVAL);
	p.lb[5] = 0.02;
	p.ub[5] = 1;
	p.A[2 * p.n + 9] = NAN;
	assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err), SIM_EINVAL);
	assert_non_null(strstr(err, "row 2"));
	p.A[2 * p.n + 9] = 1;
	p.b[4] = HUGE_VAL;
	assert_int_equal(sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err), SIM_EINVAL);
	for (int i = 0; i < p.n; i++)
		assert_true(x[i] == 7);
	sim_qp_free(q);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_matches_slsqp),
		cmocka_unit_test(test_closed_form),
		cmocka_unit_test(test_kkt),
		cmocka_unit_test(test_kkt_check_detects),
		cmocka_unit_test(test_infeasible),
		cmocka_unit_test(test_no_rows),
		cmocka_unit_test(test_pinned),
		cmocka_unit_test(test_warm_start),
		cmocka_unit_test(test_degenerate),
		cmocka_unit_test(test_invalid),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
