/*
 * bench_qp.c -- time per solve of the static-optimisation QP (core/qp.c)
 * on random problems of CMC's structure, next to NLopt's SLSQP on the same
 * problems.  72 muscle activations in [0.02, 1] and 6 reserve torques in
 * [-1000, 1000], all with weight 1; A = [G | I] with G uniform in +-20 N m,
 * b = A x for a random x within the bounds.
 *
 *   cold: a fresh solver per problem, no starting point;
 *   warm: one solver along a sequence of slowly changing problems, as in
 *         consecutive 10 ms CMC windows (SLSQP starts from the previous
 *         solution).
 *
 * Prints one line per figure (median and 99th percentile in microseconds,
 * and mean Newton iterations); nothing here asserts speed.  It must not
 * write files.
 */
#include <math.h>
#include <nlopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "sim.h"

#define NMUS 72
#define NRES 6
#define NV (NMUS + NRES)
#define NROW 6

struct prob {
	double w[NV], A[NROW * NV], b[NROW], lb[NV], ub[NV];
};

static double now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* xorshift64: reproducible without touching the C library's rand() */
static double urand(unsigned long long *s)
{
	*s ^= *s << 13;
	*s ^= *s >> 7;
	*s ^= *s << 17;
	return (double)(*s >> 11) * (1.0 / 9007199254740992.0);
}

static void prob_bounds(struct prob *p)
{
	for (int i = 0; i < NV; i++) {
		p->w[i] = 1;
		p->lb[i] = i < NMUS ? 0.02 : -1000;
		p->ub[i] = i < NMUS ? 1 : 1000;
	}
}

static void prob_rhs(struct prob *p, const double *xb)
{
	for (int j = 0; j < NROW; j++) {
		double s = 0;
		for (int i = 0; i < NV; i++)
			s += p->A[j * NV + i] * xb[i];
		p->b[j] = s;
	}
}

/* One random problem; kind 0..3 varies how many bounds end up active. */
static void prob_random(struct prob *p, int kind, unsigned long long *s)
{
	double xb[NV], pw = kind == 1 ? 0.3 : kind == 2 ? 3 : 1;
	prob_bounds(p);
	for (int j = 0; j < NROW; j++)
		for (int i = 0; i < NV; i++)
			p->A[j * NV + i] = i < NMUS ? 40 * urand(s) - 20 : (double)(i - NMUS == j);
	for (int i = 0; i < NMUS; i++)
		xb[i] = 0.02 + 0.98 * pow(urand(s), pw);
	for (int i = NMUS; i < NV; i++)
		xb[i] = kind == 3 ? 100 * urand(s) - 50 : 0;
	prob_rhs(p, xb);
}

/* Window k of a slowly changing sequence: moment arms and forces drift by
 * up to 10 % and the target load by a fraction of its range per second. */
static void prob_window(struct prob *p, const double *G0, const double *ph, int k)
{
	double t = 0.01 * k, xb[NV];
	prob_bounds(p);
	for (int j = 0; j < NROW; j++)
		for (int i = 0; i < NV; i++)
			p->A[j * NV + i] = i < NMUS ? G0[j * NMUS + i] * (1 + 0.1 * sin(2 * t + ph[i] + j))
						    : (double)(i - NMUS == j);
	for (int i = 0; i < NMUS; i++)
		xb[i] = 0.02 + 0.98 * (0.5 + 0.5 * sin(3 * t + 2 * ph[i]));
	for (int i = NMUS; i < NV; i++)
		xb[i] = 0;
	prob_rhs(p, xb);
}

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

/* SLSQP from x (in/out); returns its time in seconds, or -1 on failure. */
static double slsqp(struct prob *p, double *x)
{
	double tol[NROW], f;
	for (int j = 0; j < NROW; j++)
		tol[j] = 1e-10;
	double t0 = now();
	nlopt_opt o = nlopt_create(NLOPT_LD_SLSQP, NV);
	nlopt_set_lower_bounds(o, p->lb);
	nlopt_set_upper_bounds(o, p->ub);
	nlopt_set_min_objective(o, f_obj, p);
	nlopt_add_equality_mconstraint(o, NROW, f_eq, p, tol);
	nlopt_set_xtol_rel(o, 1e-10);
	nlopt_set_ftol_rel(o, 1e-14);
	nlopt_set_maxeval(o, 10000);
	nlopt_result rc = nlopt_optimize(o, x, &f);
	nlopt_destroy(o);
	double t = now() - t0;
	return rc > 0 || rc == NLOPT_ROUNDOFF_LIMITED ? t : -1;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

static void report(const char *name, double *t, int n)
{
	qsort(t, (size_t)n, sizeof *t, cmp_double);
	int i99 = (int)ceil(0.99 * n) - 1;
	printf("%-34s median %10.2f us/solve  (%d solves)\n", name, 1e6 * t[n / 2], n);
	printf("%-34s p99    %10.2f us/solve  (%d solves)\n", name, 1e6 * t[i99 < 0 ? 0 : i99], n);
}

int main(void)
{
	enum { NQP = 20000, NSL = 300 };
	static double t[NQP];
	static struct prob p;
	static double G0[NROW * NMUS], ph[NV];
	double x[NV];
	char err[SIM_ERR_LEN];
	unsigned long long seed = 0x9e3779b97f4a7c15ULL;
	long its = 0;

	/* cold: a fresh solver and no starting point for every problem */
	for (int k = 0; k < NQP; k++) {
		prob_random(&p, k % 4, &seed);
		struct sim_qp *q = sim_qp_new(NV, NROW);
		if (q == NULL)
			return 1;
		for (int i = 0; i < NV; i++)
			x[i] = 0; /* outside the muscle bounds: no starting point */
		double t0 = now();
		int rc = sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err);
		t[k] = now() - t0;
		its += sim_qp_iterations(q);
		sim_qp_free(q);
		if (rc != 0) {
			fprintf(stderr, "bench_qp: %s\n", err);
			return 1;
		}
	}
	report("qp cold (n=78, m=6)", t, NQP);
	printf("%-34s mean   %10.2f iterations\n", "qp cold (n=78, m=6)", (double)its / NQP);

	/* warm: consecutive windows with one solver */
	for (int i = 0; i < NROW * NMUS; i++)
		G0[i] = 40 * urand(&seed) - 20;
	for (int i = 0; i < NV; i++)
		ph[i] = 6.283185307179586 * urand(&seed);
	struct sim_qp *q = sim_qp_new(NV, NROW);
	if (q == NULL)
		return 1;
	its = 0;
	for (int k = 0; k < NQP + 1; k++) {
		prob_window(&p, G0, ph, k);
		double t0 = now();
		int rc = sim_qp_solve(q, p.w, p.A, p.b, p.lb, p.ub, x, err);
		double dt = now() - t0;
		if (rc != 0) {
			fprintf(stderr, "bench_qp: %s\n", err);
			return 1;
		}
		if (k > 0) { /* the first window is a cold start */
			t[k - 1] = dt;
			its += sim_qp_iterations(q);
		}
	}
	sim_qp_free(q);
	report("qp warm (consecutive windows)", t, NQP);
	printf("%-34s mean   %10.2f iterations\n", "qp warm (consecutive windows)", (double)its / NQP);

	/* SLSQP on the same kinds of problem */
	seed = 0x9e3779b97f4a7c15ULL;
	for (int k = 0; k < NSL; k++) {
		prob_random(&p, k % 4, &seed);
		for (int i = 0; i < NV; i++)
			x[i] = i < NMUS ? 0.5 : 0;
		if ((t[k] = slsqp(&p, x)) < 0) {
			fprintf(stderr, "bench_qp: SLSQP failed on cold problem %d\n", k);
			return 1;
		}
	}
	report("nlopt slsqp cold", t, NSL);
	for (int i = 0; i < NV; i++)
		x[i] = i < NMUS ? 0.5 : 0;
	for (int k = 0; k < NSL + 1; k++) {
		prob_window(&p, G0, ph, k);
		double dt = slsqp(&p, x);
		if (dt < 0) {
			fprintf(stderr, "bench_qp: SLSQP failed on window %d\n", k);
			return 1;
		}
		if (k > 0)
			t[k - 1] = dt;
	}
	report("nlopt slsqp warm (previous x)", t, NSL);
	return 0;
}
