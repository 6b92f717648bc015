/*
 * qp.c -- the static-optimisation quadratic program of computed muscle
 * control: minimise sum_i w_i x_i^2 subject to A x = b and lb <= x <= ub,
 * with w > 0, A dense m x n (m a handful of rows, n ~ 100) and bounds that
 * may be infinite (algorithms.md §1.5.1, §7 item 3).
 *
 * Method, phase 1: the Lagrangian dual.  For multipliers lambda the
 * box-constrained minimiser is separable, x_i(lambda) = clamp((A^T
 * lambda)_i / (2 w_i), lb_i, ub_i), and the dual function g(lambda) =
 * min_x L(x, lambda) is concave, C^1 and piecewise quadratic with gradient
 * b - A x(lambda).  We maximise it by a semismooth Newton method: the
 * generalised Hessian is -A_F diag(1/(2w)) A_F^T over the free variables F
 * (those strictly inside their bounds), shifted by a tiny multiple of I
 * when singular, and each step is globalised by an Armijo line search on g
 * that also lengthens steps along which g keeps rising.  The line search
 * evaluates g - g(lambda) and its slope as sums of non-negative
 * per-variable terms, so it stays exact to round-off even when the
 * increase is 1e-20 of g.  Once the free set is right the dual is one
 * quadratic and the next full step lands on the optimum.  On CMC's
 * problems this takes 3-5 iterations cold and 1-2 warm.
 *
 * Phase 2, only when phase 1 has not converged in QP_NEWTON_MAXIT
 * iterations: the dual active-set method of Goldfarb and Idnani (Math.
 * Prog. 27, 1983), specialised to bounds.  The semismooth Newton method
 * zigzags when the problem is degenerate -- b on or near the edge of what
 * the bounds allow, where the multipliers are huge or not unique and few
 * variables are free -- and the active-set method does not care: it adds
 * one violated bound at a time, dropping bounds whose multipliers would
 * turn negative, in finitely many steps, each an exact linear solve (with
 * an expensive slack on each row when the rows are dependent).  Its final
 * active set is solved once more by a pivoted QR, which keeps A x - b
 * small when huge multipliers would make x(lambda) lose digits; failing
 * that, its multipliers go back to phase 1 for a final few iterations.  In
 * CMC's problems free reserves make the dual strongly concave, and phase 2
 * has been seen to run only with reserves at their limits.
 *
 * Every iterate x(lambda) satisfies stationarity, complementarity and the
 * bounds exactly (the QR solution to round-off); a solve succeeds when the
 * remaining KKT condition, A x = b, holds to |A x - b|_inf <= 1e-10 (1 +
 * |b|_inf) (or to the round-off floor of the product, when that is
 * larger).  Infeasibility is
 * reported with a Farkas certificate: a direction d with d^T b larger than
 * the largest d^T A x over the box proves that no x within the bounds meets
 * the equalities, and bounds |A x - b|_inf from below by the gap / |d|_1.
 * The Newton iterates diverge along such a d and the active-set method
 * produces one when a violated bound cannot be met.
 *
 * The multipliers of a successful solve are kept as the warm start of the
 * next; after a failure they are dropped.  Without stored multipliers a
 * starting point x gives them by least squares on its free variables.
 *
 * This file must not allocate outside sim_qp_new, hold global state, do
 * I/O, or know anything about muscles or models: it is a plain QP.
 */
#include "sim.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define QP_NEWTON_MAXIT 30  /* semismooth Newton iterations before phase 2 */
#define QP_POLISH_MAXIT 10  /* Newton iterations after phase 2 */
#define QP_TOL 1e-10        /* |A x - b|_inf <= QP_TOL (1 + |b|_inf) */
#define QP_ARMIJO 1e-4      /* sufficient increase of the dual */
#define QP_EXPAND 0.1       /* lengthen the step while the slope keeps this fraction */
#define QP_TMAX 1048576.0   /* longest step, in Newton steps */
#define QP_PIVOT 1e-11      /* Cholesky pivot below this x row scale: singular */
#define QP_SHIFT 1e-10      /* shift of a singular Newton matrix, x row scale */
#define QP_CERT 1e-9        /* relative margin of an infeasibility certificate */
#define QP_VIOL 1e-13       /* bound violation the active-set method ignores, relative */
#define QP_GI_SLACK 1e-12   /* active-set shift for dependent rows, x row scale */

/* phase results */
#define QP_DONE 0       /* converged */
#define QP_MORE 1       /* not converged: try the next phase */
#define QP_INFEASIBLE 2 /* no x within the bounds meets A x = b */

/* variable states in the active-set method */
#define QP_FREE 0
#define QP_AT_LOWER (-1)
#define QP_AT_UPPER 1
#define QP_PINNED 2 /* lb == ub: always at its bound, multiplier of either sign */

struct sim_qp {
	int n, m;        /* variables, equality rows */
	int iters;       /* Newton iterations plus active-set steps of the last solve */
	int have_dual;   /* lambda holds the multipliers of the last successful solve */
	double *lambda;  /* m: multipliers of A x = b */
	double *dl;      /* m: Newton step, or active-set direction */
	double *r;       /* m: residual b - A x, or a right-hand side */
	double *H;       /* m x m: lower triangle of A_F diag(1/2w) A_F^T */
	double *L;       /* m x m: its Cholesky factor */
	double *inv2w;   /* n: 1 / (2 w_i) */
	double *atl;     /* n: A^T lambda */
	double *c;       /* n: unclamped minimiser (A^T lambda)_i / (2 w_i) */
	double *ad;      /* n: A^T dl */
	double *fr;      /* n: 1 / (2 w_i) for the variables free at lambda, else 0 */
	double *dm;      /* n: the same for the free set H was formed with */
	signed char *st; /* n: QP_FREE, QP_AT_LOWER, ... in the active-set method */
	double *qr;      /* n x m, column-major: Householder QR of W_F^-1/2 A_F^T */
	double *rd;      /* m: the diagonal of its R */
	int *perm;       /* m: its column permutation (rows of A) */
};

/* One problem, as passed to sim_qp_solve, with the scales of its check. */
struct sim_qp_prob {
	const double *w, *A, *b, *lb, *ub;
	double hmax; /* max_j sum_i A_ji^2 / (2 w_i), the scale of H */
	double bmax; /* |b|_inf */
	double tol;  /* QP_TOL (1 + bmax) */
	double pmin; /* QP_PIVOT hmax */
};

/* Allocate a solver for n variables and m equality rows (1 <= n <= 2^20,
 * 0 <= m <= 64; the method is meant for m of a dozen at most); NULL on
 * invalid sizes or out of memory.  Free with sim_qp_free(). */
struct sim_qp *sim_qp_new(int n, int m)
{
	if (n < 1 || m < 0 || n > (1 << 20) || m > 64)
		return NULL;
	size_t nd = 4 * (size_t)m + 2 * (size_t)m * (size_t)m + 6 * (size_t)n + (size_t)n * (size_t)m;
	struct sim_qp *q = calloc(1, sizeof *q);
	double *p = calloc(nd, sizeof *p);
	signed char *st = calloc((size_t)n, 1);
	int *perm = calloc((size_t)m + 1, sizeof *perm);
	if (q == NULL || p == NULL || st == NULL || perm == NULL) {
		free(q);
		free(p);
		free(st);
		free(perm);
		return NULL;
	}
	q->n = n;
	q->m = m;
	q->lambda = p;
	q->dl = q->lambda + m;
	q->r = q->dl + m;
	q->H = q->r + m;
	q->L = q->H + (size_t)m * m;
	q->inv2w = q->L + (size_t)m * m;
	q->atl = q->inv2w + n;
	q->c = q->atl + n;
	q->ad = q->c + n;
	q->fr = q->ad + n;
	q->dm = q->fr + n;
	q->qr = q->dm + n;
	q->rd = q->qr + (size_t)n * m;
	q->st = st;
	q->perm = perm;
	return q;
}

/* Free q and everything it owns; NULL is a no-op. */
void sim_qp_free(struct sim_qp *q)
{
	if (q == NULL)
		return;
	free(q->lambda);
	free(q->st);
	free(q->perm);
	free(q);
}

/* Newton iterations plus active-set steps of the last sim_qp_solve (0 when
 * it started optimal). */
int sim_qp_iterations(const struct sim_qp *q)
{
	return q ? q->iters : 0;
}

static double sim_qp_clamp(double v, double lo, double hi)
{
	return v < lo ? lo : v > hi ? hi : v;
}

/* max and min without fmax's NaN rules, so they compile to one instruction */
static double sim_qp_max(double a, double b)
{
	return a > b ? a : b;
}

static double sim_qp_min(double a, double b)
{
	return a < b ? a : b;
}

/* sum_i a_i b_i, with four partial sums so the loop is not one long
 * chain of dependent additions. */
static double sim_qp_dot(const double *a, const double *b, int n)
{
	double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
	int i = 0;
	for (; i + 4 <= n; i += 4) {
		s0 += a[i] * b[i];
		s1 += a[i + 1] * b[i + 1];
		s2 += a[i + 2] * b[i + 2];
		s3 += a[i + 3] * b[i + 3];
	}
	for (; i < n; i++)
		s0 += a[i] * b[i];
	return (s0 + s1) + (s2 + s3);
}

/* sum_i a_i b_i c_i, likewise. */
static double sim_qp_dot3(const double *a, const double *b, const double *c, int n)
{
	double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
	int i = 0;
	for (; i + 4 <= n; i += 4) {
		s0 += a[i] * b[i] * c[i];
		s1 += a[i + 1] * b[i + 1] * c[i + 1];
		s2 += a[i + 2] * b[i + 2] * c[i + 2];
		s3 += a[i + 3] * b[i + 3] * c[i + 3];
	}
	for (; i < n; i++)
		s0 += a[i] * b[i] * c[i];
	return (s0 + s1) + (s2 + s3);
}

/* H (lower triangle) = sum_i fr_i a_i a_i^T, a_i the columns of A.  With
 * full == 0 and few changes since the last call, H is updated by the
 * rank-one terms of the variables whose status changed; then dm = fr. */
static void sim_qp_jacobian(struct sim_qp *q, const double *A, int full)
{
	int n = q->n, m = q->m, nch = 0;
	if (!full) {
		for (int i = 0; i < n; i++)
			nch += q->fr[i] != q->dm[i];
		full = nch > n / 8;
	}
	if (full) {
		for (int j = 0; j < m; j++)
			for (int k = 0; k <= j; k++)
				q->H[j * m + k] = sim_qp_dot3(A + (size_t)j * n, A + (size_t)k * n, q->fr, n);
		memcpy(q->dm, q->fr, (size_t)n * sizeof *q->dm);
		return;
	}
	for (int i = 0; i < n && nch > 0; i++) {
		double d = q->fr[i] - q->dm[i];
		if (d == 0)
			continue;
		for (int j = 0; j < m; j++) {
			double aj = A[(size_t)j * n + i] * d;
			for (int k = 0; k <= j; k++)
				q->H[j * m + k] += aj * A[(size_t)k * n + i];
		}
		q->dm[i] = q->fr[i];
		nch--;
	}
}

/* Cholesky factor L of H + mu I; -1 when a pivot is <= pmin. */
static int sim_qp_chol(struct sim_qp *q, double mu, double pmin)
{
	int m = q->m;
	double *L = q->L;
	for (int j = 0; j < m; j++) {
		for (int k = 0; k <= j; k++) {
			double s = q->H[j * m + k] + (j == k ? mu : 0);
			for (int p = 0; p < k; p++)
				s -= L[j * m + p] * L[k * m + p];
			if (j == k) {
				if (!(s > pmin))
					return -1;
				L[j * m + j] = sqrt(s);
			} else {
				L[j * m + k] = s / L[k * m + k];
			}
		}
	}
	return 0;
}

/* dl = (L L^T)^-1 r. */
static void sim_qp_chol_solve(struct sim_qp *q)
{
	int m = q->m;
	const double *L = q->L;
	for (int j = 0; j < m; j++) {
		double s = q->r[j];
		for (int p = 0; p < j; p++)
			s -= L[j * m + p] * q->dl[p];
		q->dl[j] = s / L[j * m + j];
	}
	for (int j = m - 1; j >= 0; j--) {
		double s = q->dl[j];
		for (int p = j + 1; p < m; p++)
			s -= L[p * m + j] * q->dl[p];
		q->dl[j] = s / L[j * m + j];
	}
}

/* out = A^T v (n). */
static void sim_qp_atv(const struct sim_qp *q, const double *A, const double *v, double *out)
{
	int n = q->n;
	memset(out, 0, (size_t)n * sizeof *out);
	for (int j = 0; j < q->m; j++) {
		const double *aj = A + (size_t)j * n;
		double vj = v[j];
		if (vj == 0)
			continue;
		for (int i = 0; i < n; i++)
			out[i] += aj[i] * vj;
	}
}

/* x = x(lambda) from q->atl, the new free set q->fr, and the residual
 * q->r = b - A x; returns |r|_inf. */
static double sim_qp_primal(struct sim_qp *q, const double *A, const double *b, const double *lb,
			    const double *ub, double *x)
{
	int n = q->n;
	for (int i = 0; i < n; i++) {
		double ci = q->atl[i] * q->inv2w[i];
		q->c[i] = ci;
		x[i] = sim_qp_clamp(ci, lb[i], ub[i]);
		q->fr[i] = ci > lb[i] && ci < ub[i] ? q->inv2w[i] : 0;
	}
	double res = 0;
	for (int j = 0; j < q->m; j++) {
		q->r[j] = b[j] - sim_qp_dot(A + (size_t)j * n, x, n);
		res = fmax(res, fabs(q->r[j]));
	}
	return res;
}

/* The round-off floor of b - A x: 64 eps max_j (|b_j| + sum_i |A_ji x_i|).
 * (Not counted: the cancellation in forming x from huge multipliers, in
 * degenerate problems; a floor that grows with lambda would accept the
 * iterates of a diverging dual.) */
static double sim_qp_floor(const struct sim_qp *q, const double *A, const double *b, const double *x)
{
	double mag = 0;
	for (int j = 0; j < q->m; j++) {
		const double *aj = A + (size_t)j * q->n;
		double s = fabs(b[j]);
		for (int i = 0; i < q->n; i++)
			s += fabs(aj[i] * x[i]);
		mag = fmax(mag, s);
	}
	return 64 * 2.220446049250313e-16 * mag;
}

/* Farkas test on direction d (m) with ad = A^T d (n): when d^T b exceeds
 * sup over the box of ad^T x by a clear margin, no x within the bounds
 * meets A x = b, since d^T (b - A x) >= that gap for all of them; return
 * the implied lower bound gap / |d|_1 on |A x - b|_inf (> 0), else 0. */
static double sim_qp_certificate(const struct sim_qp *q, const double *d, const double *ad, const double *b,
				 const double *lb, const double *ub)
{
	double db = 0, mag = 0, sup = 0, d1 = 0;
	for (int j = 0; j < q->m; j++) {
		db += d[j] * b[j];
		mag += fabs(d[j] * b[j]);
		d1 += fabs(d[j]);
	}
	for (int i = 0; i < q->n; i++) {
		double t = ad[i] > 0 ? ad[i] * ub[i] : ad[i] < 0 ? ad[i] * lb[i] : 0;
		sup += t;
		mag += fabs(t);
	}
	double gap = db - sup; /* -inf or NaN when the box is unbounded along ad */
	if (!(gap > QP_CERT * mag) || !isfinite(gap) || !(d1 > 0))
		return 0;
	return gap / d1;
}

/* Along lambda + t dl: *dg = g(t) - g(0) and *slope = dg/dt, given
 * p0 = dl^T r, the slope at 0.  With s_i = t (A^T dl)_i / (2 w_i) the
 * move of c_i, x_i moves by dx_i and
 *   slope = p0 - sum_i |(A^T dl)_i| |dx_i|,
 *   dg    = t p0 - sum_i 2 w_i k_i,  k_i = |integral of clamp(u) - x_i
 *                                    over u from c_i to c_i + s_i| >= 0;
 * both are sums of non-negative terms, so they keep their relative
 * accuracy however small the increase is.  Each term is formed for s_i >= 0
 * (mirroring u -> -u, [lb, ub] -> [-ub, -lb] otherwise): the clamp enters
 * the box after max(0, l - c) and can then travel room = max(0, h - max(c,
 * l)). */
static void sim_qp_along(const struct sim_qp *q, const double *w, const double *lb, const double *ub, double p0,
			 double t, double *dg, double *slope)
{
	double sk = 0, sd = 0;
	for (int i = 0; i < q->n; i++) {
		double s = t * q->ad[i] * q->inv2w[i];
		int neg = s < 0;
		double u = neg ? -q->c[i] : q->c[i];
		double l = neg ? -ub[i] : lb[i];
		double h = neg ? -lb[i] : ub[i];
		/* room is 0 when u >= h, so dx and k are then 0 too */
		double travel = sim_qp_max(0, fabs(s) - sim_qp_max(0, l - u));
		double room = sim_qp_max(0, h - sim_qp_max(u, l));
		double dx = sim_qp_min(travel, room);
		sk += 2 * w[i] * (dx * (travel - 0.5 * dx));
		sd += fabs(q->ad[i]) * dx;
	}
	*dg = t * p0 - sk;
	*slope = p0 - sd;
}

/* Step length along q->dl: Armijo backtracking with quadratic
 * interpolation, lengthened while the dual keeps rising almost linearly
 * (which happens when the step frees variables, and along the rays of an
 * infeasible problem).  Returns 0 when no step increases g. */
static double sim_qp_linesearch(const struct sim_qp *q, const double *w, const double *lb, const double *ub,
				double p0)
{
	double t = 1, dg, slope;
	sim_qp_along(q, w, lb, ub, p0, t, &dg, &slope);
	if (dg >= QP_ARMIJO * t * p0) {
		while (slope > QP_EXPAND * p0 && t < QP_TMAX) {
			double t2 = 4 * t, dg2, slope2;
			sim_qp_along(q, w, lb, ub, p0, t2, &dg2, &slope2);
			if (!(dg2 >= QP_ARMIJO * t2 * p0))
				break;
			t = t2;
			slope = slope2;
		}
		return t;
	}
	for (int k = 0; k < 60; k++) {
		/* the model p0 s - a s^2 through dg(t), and its maximiser */
		double a = (p0 * t - dg) / (t * t);
		double tn = 0.5 * p0 / a;
		t = tn < 0.1 * t ? 0.1 * t : tn > 0.5 * t ? 0.5 * t : tn;
		sim_qp_along(q, w, lb, ub, p0, t, &dg, &slope);
		if (dg >= QP_ARMIJO * t * p0)
			return t;
	}
	return 0;
}

/* lambda from a starting point x by least squares on its free variables,
 * A_F D A_F^T lambda = A_F x_F.  Only a real starting point counts: 1 when
 * x is finite and within the bounds and gives a nonzero lambda, else 0
 * with lambda untouched. */
static int sim_qp_seed(struct sim_qp *q, const double *A, const double *lb, const double *ub, const double *x,
		       double pmin)
{
	int n = q->n, m = q->m;
	for (int i = 0; i < n; i++) {
		if (!(x[i] >= lb[i] && x[i] <= ub[i]) || !isfinite(x[i]))
			return 0;
		q->fr[i] = x[i] > lb[i] && x[i] < ub[i] ? q->inv2w[i] : 0;
	}
	sim_qp_jacobian(q, A, 1);
	if (sim_qp_chol(q, 0, pmin) != 0)
		return 0;
	for (int i = 0; i < n; i++)
		q->c[i] = q->fr[i] != 0 ? x[i] : 0; /* x_F, zero elsewhere */
	for (int j = 0; j < m; j++)
		q->r[j] = sim_qp_dot(A + (size_t)j * n, q->c, n);
	sim_qp_chol_solve(q);
	int nz = 0;
	for (int j = 0; j < m; j++) {
		if (!isfinite(q->dl[j]))
			return 0;
		nz |= q->dl[j] != 0;
	}
	if (nz)
		memcpy(q->lambda, q->dl, (size_t)m * sizeof *q->lambda);
	return nz;
}

/* Check w, bounds, A and b; fill q->inv2w, *hmax = the largest row scale
 * max_j sum_i A_ji^2 / (2 w_i) and *bmax = |b|_inf. */
static int sim_qp_check(struct sim_qp *q, const double *w, const double *A, const double *b, const double *lb,
			const double *ub, double *hmax, double *bmax, char *err)
{
	for (int i = 0; i < q->n; i++) {
		if (!(w[i] > 0) || !isfinite(w[i]))
			return sim_error(err, SIM_EINVAL, "sim_qp_solve: w[%d] = %g must be finite and > 0", i, w[i]);
		if (isnan(lb[i]) || isnan(ub[i]) || lb[i] > ub[i] || lb[i] == HUGE_VAL || ub[i] == -HUGE_VAL)
			return sim_error(err, SIM_EINVAL, "sim_qp_solve: bounds [%g, %g] of x[%d] are empty", lb[i],
					 ub[i], i);
		q->inv2w[i] = 0.5 / w[i];
	}
	*hmax = 0;
	*bmax = 0;
	for (int j = 0; j < q->m; j++) {
		const double *aj = A + (size_t)j * q->n;
		double s = sim_qp_dot3(aj, aj, q->inv2w, q->n);
		if (!isfinite(s))
			return sim_error(err, SIM_EINVAL, "sim_qp_solve: row %d of A is not finite (or too large)", j);
		if (!isfinite(b[j]))
			return sim_error(err, SIM_EINVAL, "sim_qp_solve: b[%d] = %g is not finite", j, b[j]);
		*hmax = fmax(*hmax, s);
		*bmax = fmax(*bmax, fabs(b[j]));
	}
	return 0;
}

/* Does x, with |A x - b|_inf = res, meet the tolerance (or the round-off
 * floor, which is computed only when it could matter)? */
static int sim_qp_meets(const struct sim_qp *q, const struct sim_qp_prob *pr, const double *x, double res)
{
	return res <= pr->tol || (res <= 1e8 * pr->tol && res <= sim_qp_floor(q, pr->A, pr->b, x));
}

/* Phase 1: semismooth Newton on the dual from q->lambda, at most maxit
 * iterations (counted in q->iters).  cold: lambda is 0, take the first
 * step as if no bound were active.  QP_DONE with x = x(lambda);
 * QP_INFEASIBLE with *lower the certified bound on |A x - b|_inf; QP_MORE
 * otherwise.  *res gets the last |A x - b|_inf. */
static int sim_qp_newton(struct sim_qp *q, const struct sim_qp_prob *pr, double *x, int maxit, int cold,
			 double *res, double *lower)
{
	int n = q->n, m = q->m;
	const double *A = pr->A, *b = pr->b, *lb = pr->lb, *ub = pr->ub;
	sim_qp_atv(q, A, q->lambda, q->atl);
	for (int it = 0;; it++) {
		*res = sim_qp_primal(q, A, b, lb, ub, x);
		if (sim_qp_meets(q, pr, x, *res))
			return QP_DONE;
		/* the certificate needs |lambda| to have grown: skip the first iterations */
		int check = it >= 3;
		if (check && (*lower = sim_qp_certificate(q, q->lambda, q->atl, b, lb, ub)) > 0)
			return QP_INFEASIBLE;
		if (it == maxit)
			return QP_MORE;
		if (cold && it == 0) {
			/* from lambda = 0 the free set says little (every variable
			 * sits at the projection of 0): take the first step as if
			 * none were bounded, the unconstrained least-norm one */
			for (int i = 0; i < n; i++)
				q->fr[i] = lb[i] < ub[i] ? q->inv2w[i] : 0;
		}
		sim_qp_jacobian(q, A, it == 0);
		if (sim_qp_chol(q, 0, pr->pmin) != 0) {
			if (sim_qp_chol(q, QP_SHIFT * pr->hmax, 0) != 0)
				return QP_MORE;
			check = 1;
		}
		sim_qp_chol_solve(q);
		double p0 = 0;
		for (int j = 0; j < m; j++)
			p0 += q->dl[j] * q->r[j];
		if (!(p0 > 0) || !isfinite(p0))
			return QP_MORE;
		sim_qp_atv(q, A, q->dl, q->ad);
		if (check && (*lower = sim_qp_certificate(q, q->dl, q->ad, b, lb, ub)) > 0)
			return QP_INFEASIBLE;
		double t = sim_qp_linesearch(q, pr->w, lb, ub, p0);
		if (t == 0)
			return QP_MORE;
		for (int j = 0; j < m; j++)
			q->lambda[j] += t * q->dl[j];
		for (int j = 0; j < m; j++)
			if (!isfinite(q->lambda[j]))
				return QP_MORE;
		/* A^T lambda afresh rather than updated, so that x depends on
		 * lambda alone and a warm re-solve reproduces it bit for bit */
		sim_qp_atv(q, A, q->lambda, q->atl);
		q->iters++;
	}
}

/* Set x = x(lambda) (and q->atl, q->c, q->fr, q->r as sim_qp_primal
 * does): does it meet A x = b to the tolerance? */
static int sim_qp_settled(struct sim_qp *q, const struct sim_qp_prob *pr, double *x)
{
	sim_qp_atv(q, pr->A, q->lambda, q->atl);
	return sim_qp_meets(q, pr, x, sim_qp_primal(q, pr->A, pr->b, pr->lb, pr->ub, x));
}

/* For the active-set method: lambda and c from scratch for the bounds in
 * q->st, with the free variable p (if >= 0) held back by the multiplier zp
 * on its side s: (H_F + mu I) lambda = b - A_S x_S + s zp D_p a_p, F
 * including p, solved with one step of iterative refinement (in degenerate problems H_F
 * is ill-conditioned, and the residual of A x = b is what counts).  Also
 * sets q->fr and H.  -1 when H_F + mu I is singular. */
static int sim_qp_as_lambda(struct sim_qp *q, const struct sim_qp_prob *pr, double mu, int p, int s, double zp)
{
	int n = q->n, m = q->m;
	const double *A = pr->A;
	for (int i = 0; i < n; i++)
		q->fr[i] = q->st[i] == QP_FREE ? q->inv2w[i] : 0;
	sim_qp_jacobian(q, A, 1);
	if (sim_qp_chol(q, mu, mu > 0 ? 0.5 * mu : pr->pmin) != 0)
		return -1;
	memset(q->lambda, 0, (size_t)m * sizeof *q->lambda);
	memset(q->atl, 0, (size_t)n * sizeof *q->atl);
	for (int pass = 0; pass < 2; pass++) {
		/* x for this lambda (q->ad as scratch), and b - A x */
		for (int i = 0; i < n; i++) {
			int si = q->st[i];
			double ci = q->atl[i] * q->inv2w[i];
			q->ad[i] = si == QP_FREE ? ci - (i == p ? s * zp * q->inv2w[p] : 0)
				 : si == QP_AT_UPPER ? pr->ub[i]
						     : pr->lb[i];
		}
		for (int j = 0; j < m; j++)
			q->r[j] = pr->b[j] - sim_qp_dot(A + (size_t)j * n, q->ad, n);
		sim_qp_chol_solve(q);
		for (int j = 0; j < m; j++)
			q->lambda[j] += q->dl[j];
		sim_qp_atv(q, A, q->lambda, q->atl);
	}
	for (int i = 0; i < n; i++)
		q->c[i] = q->atl[i] * q->inv2w[i];
	return 0;
}

/* Phase 2: the Goldfarb-Idnani dual active-set method, the equalities
 * always active, starting from every variable free but the pinned ones.
 * Invariants: A_F has full row rank (H nonsingular), lambda solves the
 * equalities with the variables in st at their bounds and the free ones at
 * c, and every bound in st has a non-negative multiplier z_i (2 w_i (lb_i -
 * c_i) at a lower bound, 2 w_i (c_i - ub_i) at an upper one).  Each step
 * moves towards meeting the most violated bound p of a free variable:
 * lambda moves along dl = s D_p H^-1 a_p (s = +-1 the side of p), which
 * moves x_p at rate -s D_p (1 - beta), beta = D_p a_p^T H^-1 a_p, and the
 * multipliers at rate +-(A^T dl)_i; the step stops where x_p reaches its
 * bound (p joins the bounds) or a multiplier reaches 0 (that bound is
 * dropped).  QP_DONE with lambda when no free variable violates its bounds
 * (or x(lambda) already meets the tolerance: in degenerate problems the
 * last violations are round-off); QP_INFEASIBLE when a violated bound can
 * be met neither way (*lower from the certificate along dl, 0 if it is not
 * clear-cut); QP_MORE when the start is singular or the step limit is hit.
 * x is scratch. */
static int sim_qp_active_set(struct sim_qp *q, const struct sim_qp_prob *pr, double *x, double *lower)
{
	int n = q->n, m = q->m;
	const double *w = pr->w, *A = pr->A, *b = pr->b, *lb = pr->lb, *ub = pr->ub;
	for (int i = 0; i < n; i++)
		q->st[i] = lb[i] == ub[i] ? QP_PINNED : QP_FREE;
	/* Dependent rows (on the variables that are not pinned) would make
	 * every H_F singular: then solve instead with a slack s_j of weight
	 * 1 / (2 mu) on each row, A x + s = b, which adds mu I to every H_F
	 * and keeps the method exact for that problem; the slacks come out
	 * as mu lambda, far below the tolerance when b is consistent. */
	double mu = 0;
	if (sim_qp_as_lambda(q, pr, 0, -1, 0, 0) != 0) {
		mu = QP_GI_SLACK * pr->hmax;
		if (sim_qp_as_lambda(q, pr, mu, -1, 0, 0) != 0)
			return QP_MORE;
	}
	int cap = 10 * (n + m) + 100, fresh = 1, since = 0;
	for (;;) {
		int p = -1;
		double vmax = 0, vrel = 0;
		for (int i = 0; i < n; i++) {
			if (q->st[i] != QP_FREE)
				continue;
			double v = q->c[i] > ub[i] ? q->c[i] - ub[i] : q->c[i] < lb[i] ? lb[i] - q->c[i] : 0;
			double bd = q->c[i] > ub[i] ? ub[i] : lb[i];
			if (!(v > QP_VIOL * (1 + fabs(bd))))
				continue;
			vrel = fmax(vrel, v / (1 + fabs(bd)));
			if (v * sqrt(w[i]) > vmax) {
				vmax = v * sqrt(w[i]);
				p = i;
			}
		}
		if (p < 0 && fresh)
			return QP_DONE;
		if (p >= 0 && vrel <= 1e-6) {
			/* only small violations left: in a degenerate problem they
			 * can be round-off that the method would chase in circles */
			if (sim_qp_settled(q, pr, x))
				return QP_DONE;
			for (int i = 0; i < n; i++)
				q->fr[i] = q->st[i] == QP_FREE ? q->inv2w[i] : 0;
		}
		if (p < 0 || ++since >= 16) {
			/* lambda from scratch, against the drift of the updates */
			if (sim_qp_as_lambda(q, pr, mu, -1, 0, 0) != 0)
				return QP_MORE;
			fresh = 1;
			since = 0;
			continue;
		}
		fresh = 0;
		int s = q->c[p] > ub[p] ? QP_AT_UPPER : QP_AT_LOWER;
		double bnd = s > 0 ? ub[p] : lb[p], zp = 0, xp = q->c[p];
		double dp = q->inv2w[p];
		for (;;) {
			if (q->iters++ >= cap)
				return sim_qp_settled(q, pr, x) ? QP_DONE : QP_MORE;
			if (sim_qp_chol(q, mu, mu > 0 ? 0.5 * mu : 1e-3 * pr->pmin) != 0)
				return QP_MORE;
			for (int j = 0; j < m; j++)
				q->r[j] = A[(size_t)j * n + p] * s * dp;
			sim_qp_chol_solve(q);
			sim_qp_atv(q, A, q->dl, q->ad);
			double omb = 1 - s * q->ad[p]; /* 1 - beta */
			double tf = omb > 1e-12 ? fabs(xp - bnd) / (dp * omb) : HUGE_VAL;
			double tk = HUGE_VAL;
			int k = -1;
			for (int i = 0; i < n; i++) {
				if (q->st[i] != QP_AT_LOWER && q->st[i] != QP_AT_UPPER)
					continue;
				double z = q->st[i] < 0 ? lb[i] - q->c[i] : q->c[i] - ub[i]; /* z_i / (2 w_i) */
				double dz = (q->st[i] < 0 ? -q->ad[i] : q->ad[i]) * q->inv2w[i];
				if (dz < 0) {
					double ti = (z > 0 ? z : 0) / -dz;
					if (ti < tk) {
						tk = ti;
						k = i;
					}
				}
			}
			double t = tf <= tk ? tf : tk;
			if (isinf(t)) {
				*lower = sim_qp_certificate(q, q->dl, q->ad, b, lb, ub);
				if (sim_qp_as_lambda(q, pr, mu, p, s, zp) != 0)
					return QP_MORE;
				if (sim_qp_settled(q, pr, x))
					return QP_DONE; /* what is left is round-off */
				return QP_INFEASIBLE;
			}
			for (int j = 0; j < m; j++)
				q->lambda[j] += t * q->dl[j];
			for (int i = 0; i < n; i++)
				q->c[i] += t * q->ad[i] * q->inv2w[i];
			zp += t;
			xp = q->c[p] - s * zp * dp;
			if (tf <= tk) {
				q->st[p] = (signed char)s;
				q->fr[p] = 0;
				sim_qp_jacobian(q, A, 0);
				break;
			}
			q->st[k] = QP_FREE;
			q->fr[k] = q->inv2w[k];
			sim_qp_jacobian(q, A, 0);
		}
	}
}

/* x from the active set in q->st by a stable least-norm solve: x_S at
 * their bounds and x_F = argmin sum_F w_i x_i^2 s.t. A_F x_F = b - A_S x_S,
 * through a Householder QR with column pivoting of W_F^-1/2 A_F^T = Q R P^T:
 * with y = W_F^1/2 x_F, y = Q R^-T P^T (b - A_S x_S) over the first rank
 * columns (dependent rows are left to the residual check).  Forming x from
 * lambda instead (the normal equations) loses the digits of lambda / x,
 * which in degenerate problems can leave A x - b above the tolerance.  x_F
 * is then clamped to the bounds (its violations are round-off), and lambda
 * = 2 P R^-1 R^-T P^T (b - A_S x_S) (0 on dependent rows) becomes the
 * multipliers.  Returns |A x - b|_inf, or -1 when no variable is free. */
static double sim_qp_primal_qr(struct sim_qp *q, const struct sim_qp_prob *pr, double *x)
{
	int n = q->n, m = q->m, nf = 0, rank = 0;
	const double *A = pr->A;
	double *M = q->qr, *y = q->c, rmax = 0;
	for (int i = 0; i < n; i++) {
		if (q->st[i] != QP_FREE)
			continue;
		double sw = sqrt(pr->w[i]);
		for (int k = 0; k < m; k++)
			M[(size_t)k * n + nf] = A[(size_t)k * n + i] / sw;
		nf++;
	}
	if (nf == 0)
		return -1;
	for (int k = 0; k < m; k++)
		q->perm[k] = k;
	for (int k = 0; k < m && k < nf; k++) {
		/* pivot: the remaining column of largest norm */
		int best = k;
		double bn = -1;
		for (int c = k; c < m; c++) {
			const double *mc = M + (size_t)c * n;
			double t = 0;
			for (int i = k; i < nf; i++)
				t += mc[i] * mc[i];
			if (t > bn) {
				bn = t;
				best = c;
			}
		}
		double nrm = sqrt(bn);
		rmax = fmax(rmax, nrm);
		if (!(nrm > 1e-12 * rmax) || !isfinite(nrm))
			break;
		if (best != k) {
			double *mk = M + (size_t)k * n, *mb = M + (size_t)best * n;
			for (int i = 0; i < nf; i++) {
				double t = mk[i];
				mk[i] = mb[i];
				mb[i] = t;
			}
			int t = q->perm[k];
			q->perm[k] = q->perm[best];
			q->perm[best] = t;
		}
		double *mk = M + (size_t)k * n;
		double alpha = mk[k] > 0 ? -nrm : nrm;
		mk[k] -= alpha; /* v = the column minus alpha e_k, kept in place */
		double vv = 0;
		for (int i = k; i < nf; i++)
			vv += mk[i] * mk[i];
		for (int c = k + 1; c < m; c++) {
			double *mc = M + (size_t)c * n, t = 0;
			for (int i = k; i < nf; i++)
				t += mk[i] * mc[i];
			t *= 2 / vv;
			for (int i = k; i < nf; i++)
				mc[i] -= t * mk[i];
		}
		q->rd[k] = alpha;
		q->dl[k] = vv; /* |v|^2, for applying Q below */
		rank++;
	}
	/* r = P^T (b - A_S x_S); z = R^-T r over the rank (R_lk = M[k][l], l < k) */
	for (int k = 0; k < m; k++) {
		int j = q->perm[k];
		double t = pr->b[j];
		for (int i = 0; i < n; i++)
			if (q->st[i] != QP_FREE)
				t -= A[(size_t)j * n + i] * (q->st[i] == QP_AT_UPPER ? pr->ub[i] : pr->lb[i]);
		q->r[k] = t;
	}
	for (int k = 0; k < rank; k++) {
		double t = q->r[k];
		for (int l = 0; l < k; l++)
			t -= M[(size_t)k * n + l] * q->r[l];
		q->r[k] = t / q->rd[k];
	}
	/* y = Q [z; 0] = H_0 ... H_{rank-1} [z; 0] */
	for (int i = 0; i < nf; i++)
		y[i] = i < rank ? q->r[i] : 0;
	for (int k = rank - 1; k >= 0; k--) {
		const double *mk = M + (size_t)k * n;
		double t = 0;
		for (int i = k; i < nf; i++)
			t += mk[i] * y[i];
		t *= 2 / q->dl[k];
		for (int i = k; i < nf; i++)
			y[i] -= t * mk[i];
	}
	/* lambda = 2 P R^-1 z, 0 on the dependent rows (kept in q->H first,
	 * which the Newton phase forms afresh) */
	for (int k = m - 1; k >= 0; k--) {
		double t = 0;
		if (k < rank) {
			t = 2 * q->r[k];
			for (int c = k + 1; c < rank; c++)
				t -= M[(size_t)c * n + k] * q->H[c];
			t /= q->rd[k];
		}
		q->H[k] = t;
	}
	for (int k = 0; k < m; k++)
		q->lambda[q->perm[k]] = q->H[k];
	for (int i = 0, f = 0; i < n; i++) {
		int si = q->st[i];
		x[i] = si == QP_FREE ? sim_qp_clamp(y[f++] / sqrt(pr->w[i]), pr->lb[i], pr->ub[i])
		     : si == QP_AT_UPPER ? pr->ub[i]
					 : pr->lb[i];
	}
	double res = 0;
	for (int j = 0; j < m; j++)
		res = fmax(res, fabs(pr->b[j] - sim_qp_dot(A + (size_t)j * n, x, n)));
	return res;
}

/* Solve min sum w_i x_i^2 s.t. A x = b, lb <= x <= ub (see sim.h).
 * x must not be NULL: it receives the solution.  Its content on entry is
 * read as a starting point only when q holds no multipliers (the first
 * solve, or the one after a failure), and only if it is finite and within
 * the bounds; otherwise the previous multipliers are the warm start, or
 * the solve starts cold.
 * Returns 0 with x within the bounds exactly, stationary and complementary
 * to round-off, and |A x - b|_inf <= 1e-10 (1 + |b|_inf) (or the round-off
 * floor 64 eps max_j (|b_j| + sum_i |A_ji x_i|) if larger); SIM_EINVAL for
 * invalid arguments (w <= 0, empty bounds, non-finite A or b; x untouched);
 * SIM_ENUMERIC when no x within the bounds meets A x = b (err gives a
 * proven lower bound on |A x - b|_inf when there is a clear certificate,
 * and the residual at x) or when neither phase converges, and x then holds
 * the last iterate, which is within the bounds.  Never allocates. */
int sim_qp_solve(struct sim_qp *q, const double *w, const double *A, const double *b, const double *lb,
		 const double *ub, double *x, char *err)
{
	if (q == NULL || w == NULL || lb == NULL || ub == NULL || x == NULL || (q->m > 0 && (A == NULL || b == NULL)))
		return sim_error(err, SIM_EINVAL, "sim_qp_solve: NULL argument");
	int n = q->n, m = q->m;
	struct sim_qp_prob pr = {w, A, b, lb, ub, 0, 0, 0, 0};
	int rc = sim_qp_check(q, w, A, b, lb, ub, &pr.hmax, &pr.bmax, err);
	if (rc != 0)
		return rc;
	q->iters = 0;
	if (m == 0) {
		for (int i = 0; i < n; i++)
			x[i] = sim_qp_clamp(0, lb[i], ub[i]);
		return 0;
	}
	if (pr.hmax == 0)
		pr.hmax = 1; /* A = 0: any scale will do; the certificate settles it */
	pr.pmin = QP_PIVOT * pr.hmax;
	pr.tol = QP_TOL * (1 + pr.bmax);
	int cold = 0;
	if (!q->have_dual) {
		memset(q->lambda, 0, (size_t)m * sizeof *q->lambda);
		cold = !sim_qp_seed(q, A, lb, ub, x, pr.pmin);
	}
	q->have_dual = 0;
	double res = 0, lower = 0;
	int ph = sim_qp_newton(q, &pr, x, QP_NEWTON_MAXIT, cold, &res, &lower);
	if (ph == QP_MORE) {
		int as = sim_qp_active_set(q, &pr, x, &lower);
		double rq;
		if (as == QP_INFEASIBLE && lower > 0) {
			ph = QP_INFEASIBLE;
		} else if ((rq = sim_qp_primal_qr(q, &pr, x)) >= 0 && sim_qp_meets(q, &pr, x, rq)) {
			ph = QP_DONE;
		} else {
			/* the final check from the active-set multipliers; it also
			 * cleans up after the round-off of a degenerate problem */
			ph = sim_qp_newton(q, &pr, x, QP_POLISH_MAXIT, 0, &res, &lower);
			if (ph == QP_MORE && as == QP_INFEASIBLE)
				ph = QP_INFEASIBLE;
		}
		if (ph != QP_DONE) {
			sim_qp_settled(q, &pr, x); /* x = x(lambda), q->r its residual, for the report */
			res = 0;
			for (int j = 0; j < m; j++)
				res = fmax(res, fabs(q->r[j]));
		}
	}
	if (ph == QP_DONE) {
		q->have_dual = 1;
		return 0;
	}
	for (int j = 0; j < m; j++)
		q->lambda[j] = 0; /* drop the failed multipliers */
	if (ph == QP_INFEASIBLE && lower > 0)
		return sim_error(err, SIM_ENUMERIC,
				 "sim_qp_solve: A x = b cannot be met within the bounds: |A x - b|_inf >= %.6g for "
				 "every x in them (%.6g at the returned x)",
				 lower, res);
	if (ph == QP_INFEASIBLE)
		return sim_error(err, SIM_ENUMERIC,
				 "sim_qp_solve: A x = b cannot be met within the bounds (|A x - b|_inf = %.6g at the "
				 "returned x)",
				 res);
	return sim_error(err, SIM_ENUMERIC,
			 "sim_qp_solve: no convergence in %d iterations, |A x - b|_inf = %.6g > %.3g", q->iters, res,
			 pr.tol);
}
