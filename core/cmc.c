/*
 * cmc.c -- computed muscle control of the neck with three-compartment
 * fatigue, the joint reactions of every frame, and the run's summary.
 *
 * The loop (docs/design.md §3.4, algorithms.md §1): in every window [t_i, t_f]
 * of 10 ms
 *   1. desired accelerations of the master coordinates
 *        qdd* = qdd_exp(t_m) + kv (qd_exp(t_i) - qd) + kp (q_exp(t_i) - q),
 *      errors at t_i, feed-forward at the window's middle t_m (the muscles
 *      deliver the window's mean force, step 3); the equations of motion of
 *      step 2 are taken at the state predicted for t_m under qdd*;
 *   2. static optimisation: minimise sum a^2 + sum (tau / tau_opt)^2 over
 *      the muscles' window-mean target activations a and the reserve
 *      torques tau, subject to
 *        R diag(M_A F_active) a + tau = M qdd* + h - R F_passive
 *      (muscle force = M_A a_t Fmax fL fV cos(alpha) + F_passive, so fatigue
 *      raises the activation a muscle needs and shifts load onto others),
 *      with each a bounded by what the activation dynamics can reach from
 *      the current activation within the window with the excitation at 0.02
 *      or 1 (as OpenSim's CMC bounds its forces with its predictor);
 *   3. each muscle's excitation, held over the window, whose activation
 *      averages the optimum over the window (a safeguarded Newton solve);
 *   4. forward integration of skeleton (q, qd), target activations and
 *      fatigue states (M_A, M_F).  Default (SIM_CMC_SPLIT): the muscle
 *      states, which do not depend on the skeleton, by RK4 over the
 *      window on their own, and the skeleton with SUNDIALS CVODE (BDF,
 *      dense Newton) running through the windows; SIM_CMC_COUPLED, the
 *      reference: all in one CVODE system (BDF, diagonal approximate
 *      Jacobian) restarted at every window;
 *   5. at t_f: the joint reactions at every cervical joint (the bridge's
 *      Newton-Euler on each joint's subtree, equal to Simbody's mobilizer
 *      reactions: muscle forces applied along their paths, reserves and
 *      bushings as the joints' own torques), in ground and in the child
 *      frame.
 * The equations of motion in the master coordinates (M qdd = R f + tau - h)
 * come from the bridge.  Nothing here reads or writes files; no globals.
 */
#include "sim_int.h"

#include <cvode/cvode.h>
#include <cvode/cvode_diag.h>
#include <gsl/gsl_linalg.h>
#include <math.h>
#include <nvector/nvector_serial.h>
#include <stdlib.h>
#include <string.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <time.h>

/* RK4 sub-steps per window of the muscle states: the activation's time
 * constant is >= 5 ms, so at 1.25 ms RK4's error is < 1e-6 (the same steps
 * as activation_mean, so the split scheme's activation is the one the
 * excitation was chosen for). */
#define CMC_NSUB 8

void sim_cmc_opts_default(struct sim_cmc_opts *o)
{
	memset(o, 0, sizeof *o);
	o->window = 0.010;
	o->kp = 100;
	o->kv = 20;
	/* 0.1 N m: a reserve torque of 0.1 N m costs as much as one muscle at
	 * full activation, so reserves stay near zero (they would otherwise
	 * take load from muscles that fatigue makes costlier, and they enter
	 * the joint reactions as mobility forces) */
	o->reserve_opt = 0.1;
	o->min_control = 0.02;
	/* CVODE: with these (and 100 x atol on the rates) the T1-C7 impulse,
	 * peak and mean of walk, run and prone agree with the coupled scheme
	 * at rtol 1e-7 / atol 1e-9 within 0.02 % (tests/core/test_cmc_accuracy.c
	 * asserts 0.2 %); at 3e-5 running's tracking error starts to drift
	 * (0.076 deg against the reference's 0.087) */
	o->rtol = 1e-4;
	o->atol = 2e-5;
	o->scheme = SIM_CMC_SPLIT;
	sim_fatigue_params_default(SIM_GROUP_FLEXOR, &o->fatigue[SIM_GROUP_FLEXOR]);
	sim_fatigue_params_default(SIM_GROUP_EXTENSOR, &o->fatigue[SIM_GROUP_EXTENSOR]);
}

struct cmc {
	const struct sim_model *m;
	const struct sim_activity *act_src;
	const struct sim_cmc_opts *o;
	struct sim_mbs *b;
	struct sim_curves *cv;
	struct sim_qp *qp;
	int nc, nm, nj, n;   /* coordinates, muscles, joints, QP variables */
	double *R, *L, *V, *fa, *fp, *f;   /* per muscle; R is nc x nm */
	double M[SIM_MAX_COORDS * SIM_MAX_COORDS], h[SIM_MAX_COORDS];
	double *exc;         /* excitations held over the window */
	double tau[SIM_MAX_COORDS]; /* reserves held over the window */
	struct sim_fatigue_params fat[2];
	double *w, *A, *bq, *lb, *ub, *x; /* QP */
	double *mlo, *mhi;   /* window-mean activation at excitation min_control / 1 */
	double net[SIM_MAX_COORDS];
	double *y;           /* the CVODE state: q, qd (and, coupled, a_t, M_A, M_F) */
	double *at, *ma, *mf; /* each muscle's states at the window's start: into
				 ms (split) or into y (coupled) */
	double *ms;          /* split: a_t, M_A, M_F of every muscle (3 nm) */
	double *tr;          /* split: a_t, da_t/dt, M_A, dM_A/dt at the window's
				 CMC_NSUB + 1 sub-step nodes, 4 x (CMC_NSUB + 1) x nm */
	double *tmf;         /* split: M_F at the window's end */
	double *bat, *bma;   /* split: a_t and M_A interpolated at one time */
	double ti, hs;       /* split: the window's start and sub-step */
	long nrhs;
	char err[SIM_ERR_LEN];
};

/* The CVODE objects of one run. */
struct integ {
	SUNContext sun;
	void *mem;           /* CVODE */
	N_Vector y, atol;
	SUNMatrix J;         /* split: dense Jacobian of the skeleton */
	SUNLinearSolver ls;
};

static double now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- equations of motion ------------------------------------------------ */

/* Set the bridge to (t, q, u) and evaluate moment arms, M, h and every
 * muscle's active and passive force; 0 or a SIM_E* code. */
static int kinetics(struct cmc *c, double t, const double *q, const double *u)
{
	int rc = sim_mbs_set_state(c->b, t, q, u, c->err);
	if (rc != 0)
		return rc;
	sim_mbs_muscle_lengths(c->b, c->L, c->V);
	sim_mbs_moment_arms(c->b, c->R);
	sim_mbs_mass_matrix(c->b, c->M);
	sim_mbs_bias(c->b, c->h);
	for (int k = 0; k < c->nm; k++) {
		struct sim_muscle_eval e;
		sim_muscle_eval(c->cv, &c->m->muscles[k].mp, c->L[k], c->V[k], &e);
		c->fa[k] = e.active;
		c->fp[k] = e.passive;
	}
	return 0;
}

/* Muscle tensions from target activations and available fractions. */
static void tensions(struct cmc *c, const double *at, const double *ma)
{
	double amin = c->m->curves.min_activation;
	for (int k = 0; k < c->nm; k++) {
		double a = fmin(fmax(at[k], amin), 1.0) * ma[k];
		c->f[k] = fmax(0.0, a * c->fa[k] + c->fp[k]);
	}
}

/* Solve M x = y in place (M is nc x nc, symmetric positive definite). */
static int solve_mass(struct cmc *c, double *y)
{
	double Mc[SIM_MAX_COORDS * SIM_MAX_COORDS];
	memcpy(Mc, c->M, sizeof(double) * (size_t)(c->nc * c->nc));
	gsl_matrix_view mv = gsl_matrix_view_array(Mc, (size_t)c->nc, (size_t)c->nc);
	gsl_vector_view yv = gsl_vector_view_array(y, (size_t)c->nc);
	gsl_error_handler_t *old = gsl_set_error_handler_off();
	int rc = gsl_linalg_cholesky_decomp1(&mv.matrix);
	if (rc == 0)
		rc = gsl_linalg_cholesky_svx(&mv.matrix, &yv.vector);
	gsl_set_error_handler(old);
	return rc == 0 ? 0 : SIM_ENUMERIC;
}

/* The skeleton's rates at (t, q, u) with the muscles at target activation
 * at and available fraction ma: yd[0..nc) = u, yd[nc..2nc) = M^-1 (R f +
 * tau - h).  0 or a SIM_E* code. */
static int skeleton_rates(struct cmc *c, double t, const double *q, const double *u, const double *at,
			  const double *ma, double *yd)
{
	int nc = c->nc, nm = c->nm;
	c->nrhs++;
	int rc = kinetics(c, t, q, u);
	if (rc != 0)
		return rc;
	tensions(c, at, ma);
	double g[SIM_MAX_COORDS];
	for (int i = 0; i < nc; i++) {
		g[i] = c->tau[i] - c->h[i];
		for (int k = 0; k < nm; k++)
			g[i] += c->R[i * nm + k] * c->f[k];
	}
	if ((rc = solve_mass(c, g)) != 0)
		return rc;
	for (int i = 0; i < nc; i++) {
		yd[i] = u[i];
		yd[nc + i] = g[i];
	}
	return 0;
}

/* ---- the muscle states -------------------------------------------------- */

/* Rates of one muscle's (a_t, M_A, M_F) under excitation e. */
static void muscle_rates(const struct sim_curve_params *cp, const struct sim_fatigue_params *fp, double e,
			 const double *s, double *d)
{
	d[0] = sim_activation_deriv(cp, s[0], e);
	sim_fatigue_deriv(fp, s[1], s[2], s[0], &d[1], &d[2]);
}

/* Split scheme: integrate every muscle's (a_t, M_A, M_F) over the window
 * [ti, ti + T] from c->at, c->ma, c->mf under the excitations c->exc (RK4,
 * CMC_NSUB steps; they do not depend on the skeleton), keeping a_t, M_A and
 * their rates at every node for muscle_interp. */
static void muscle_window(struct cmc *c, double ti, double T)
{
	int nm = c->nm, nn = CMC_NSUB + 1;
	double hs = T / CMC_NSUB;
	c->ti = ti, c->hs = hs;
	double *tat = c->tr, *tdat = tat + nn * nm, *tma = tdat + nn * nm, *tdma = tma + nn * nm;
	for (int k = 0; k < nm; k++) {
		const struct sim_curve_params *cp = &c->m->curves;
		const struct sim_fatigue_params *fp = &c->fat[c->m->muscles[k].group];
		double e = c->exc[k], s[3] = {c->at[k], c->ma[k], c->mf[k]};
		double k1[3], k2[3], k3[3], k4[3], tmp[3];
		for (int j = 0;; j++) {
			muscle_rates(cp, fp, e, s, k1);
			tat[j * nm + k] = s[0], tdat[j * nm + k] = k1[0];
			tma[j * nm + k] = s[1], tdma[j * nm + k] = k1[1];
			if (j == CMC_NSUB)
				break;
			for (int i = 0; i < 3; i++)
				tmp[i] = s[i] + 0.5 * hs * k1[i];
			muscle_rates(cp, fp, e, tmp, k2);
			for (int i = 0; i < 3; i++)
				tmp[i] = s[i] + 0.5 * hs * k2[i];
			muscle_rates(cp, fp, e, tmp, k3);
			for (int i = 0; i < 3; i++)
				tmp[i] = s[i] + hs * k3[i];
			muscle_rates(cp, fp, e, tmp, k4);
			for (int i = 0; i < 3; i++)
				s[i] += hs / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
		}
		c->tmf[k] = s[2];
	}
}

/* Split scheme: a_t and M_A of every muscle at t (cubic Hermite between
 * the nodes of muscle_window) into c->bat, c->bma. */
static void muscle_interp(struct cmc *c, double t)
{
	int nm = c->nm, nn = CMC_NSUB + 1;
	double s = (t - c->ti) / c->hs;
	int j = (int)floor(s);
	if (j < 0)
		j = 0;
	if (j > CMC_NSUB - 1)
		j = CMC_NSUB - 1;
	double th = s - j, h = c->hs;
	double h00 = (1 + 2 * th) * (1 - th) * (1 - th), h10 = th * (1 - th) * (1 - th);
	double h01 = th * th * (3 - 2 * th), h11 = th * th * (th - 1);
	const double *tat = c->tr, *tdat = tat + nn * nm, *tma = tdat + nn * nm, *tdma = tma + nn * nm;
	const double *a0 = tat + j * nm, *a1 = a0 + nm, *da0 = tdat + j * nm, *da1 = da0 + nm;
	const double *m0 = tma + j * nm, *m1 = m0 + nm, *dm0 = tdma + j * nm, *dm1 = dm0 + nm;
	for (int k = 0; k < nm; k++) {
		c->bat[k] = h00 * a0[k] + h10 * h * da0[k] + h01 * a1[k] + h11 * h * da1[k];
		c->bma[k] = h00 * m0[k] + h10 * h * dm0[k] + h01 * m1[k] + h11 * h * dm1[k];
	}
}

/* Split scheme: make the window's end the muscles' new state. */
static void muscle_commit(struct cmc *c)
{
	int nm = c->nm, nn = CMC_NSUB + 1;
	const double *tat = c->tr, *tma = tat + 2 * nn * nm;
	memcpy(c->at, tat + CMC_NSUB * nm, sizeof(double) * (size_t)nm);
	memcpy(c->ma, tma + CMC_NSUB * nm, sizeof(double) * (size_t)nm);
	memcpy(c->mf, c->tmf, sizeof(double) * (size_t)nm);
}

/* CVODE right-hand side, split scheme: y = [q, qd]. */
static int rhs_split(sunrealtype t, N_Vector yv, N_Vector ydv, void *ud)
{
	struct cmc *c = ud;
	const double *y = N_VGetArrayPointer(yv);
	muscle_interp(c, t);
	return skeleton_rates(c, t, y, y + c->nc, c->bat, c->bma, N_VGetArrayPointer(ydv)) == 0 ? 0 : -1;
}

/* CVODE right-hand side, coupled scheme: y = [q, qd, a_t, M_A, M_F]. */
static int rhs_coupled(sunrealtype t, N_Vector yv, N_Vector ydv, void *ud)
{
	struct cmc *c = ud;
	const double *y = N_VGetArrayPointer(yv);
	double *yd = N_VGetArrayPointer(ydv);
	int nc = c->nc, nm = c->nm;
	const double *at = y + 2 * nc, *ma = at + nm, *mf = ma + nm;
	if (skeleton_rates(c, t, y, y + nc, at, ma, yd) != 0)
		return -1;
	for (int k = 0; k < nm; k++) {
		const struct sim_fatigue_params *fp = &c->fat[c->m->muscles[k].group];
		yd[2 * nc + k] = sim_activation_deriv(&c->m->curves, at[k], c->exc[k]);
		sim_fatigue_deriv(fp, ma[k], mf[k], at[k], &yd[2 * nc + nm + k], &yd[2 * nc + 2 * nm + k]);
	}
	return 0;
}

/* ---- controls ------------------------------------------------------------ */

/* Mean activation over the window dt from a0 under constant excitation e
 * (RK4, CMC_NSUB steps: the split scheme's own activation), and its
 * derivative in e if de is not NULL. */
static double activation_mean(const struct sim_curve_params *p, double a0, double e, double dt, double *de)
{
	return sim_activation_mean(p, a0, e, dt, CMC_NSUB, de);
}

/* The excitation in [emin, 1] whose activation averages the optimum over
 * the window (the static optimisation asks for that force during the
 * window); the bound when the target cannot be reached.  flo and fhi are
 * the means at emin and 1.  The mean is continuous and increasing in the
 * excitation, so the root is bracketed: Newton steps with the mean's
 * derivative, from the secant through the bracket, bisecting whenever a
 * step would leave the bracket, to 1e-13 in activation or 1e-12 in
 * excitation (three or four evaluations; bisection needed 33). */
static double excitation_for(const struct sim_curve_params *p, double a0, double target, double dt, double emin,
			     double flo, double fhi)
{
	if (flo >= target)
		return emin;
	if (fhi <= target)
		return 1.0;
	double lo = emin, hi = 1.0;
	double e = lo + (hi - lo) * (target - flo) / (fhi - flo);
	for (int i = 0; i < 100 && hi - lo > 1e-12; i++) {
		double dg, g = activation_mean(p, a0, e, dt, &dg) - target;
		if (fabs(g) <= 1e-13)
			return e;
		if (g < 0)
			lo = e;
		else
			hi = e;
		double en = dg > 0 ? e - g / dg : -1.0;
		if (!(en > lo && en < hi))
			en = 0.5 * (lo + hi);
		if (fabs(en - e) <= 1e-12)
			return en;
		e = en;
	}
	return e;
}

/* Desired accelerations: errors at ti, feed-forward at the window's middle
 * (the muscles deliver the window's mean force). */
static void desired(const struct cmc *c, const double *q, const double *u, double ti, double tf, double *des)
{
	double qe[SIM_MAX_COORDS], qde[SIM_MAX_COORDS], qdde[SIM_MAX_COORDS];
	sim_activity_eval(c->act_src, ti, qe, qde, NULL);
	sim_activity_eval(c->act_src, 0.5 * (ti + tf), NULL, NULL, qdde);
	for (int i = 0; i < c->nc; i++)
		des[i] = qdde[i] + c->o->kv * (qde[i] - u[i]) + c->o->kp * (qe[i] - q[i]);
}

/* Static optimisation at the state already set by kinetics(): fills
 * c->x (target activations then reserves) and c->net. */
static int optimise(struct cmc *c, const double *des, const double *ma)
{
	int nc = c->nc, nm = c->nm, n = c->n;
	for (int i = 0; i < nc; i++) {
		double r = c->h[i];
		for (int j = 0; j < nc; j++)
			r += c->M[i * nc + j] * des[j];
		c->net[i] = r;
		for (int k = 0; k < nm; k++)
			r -= c->R[i * nm + k] * c->fp[k];
		c->bq[i] = r;
		for (int k = 0; k < nm; k++)
			c->A[i * n + k] = c->R[i * nm + k] * ma[k] * c->fa[k];
		for (int j = 0; j < nc; j++)
			c->A[i * n + nm + j] = i == j ? 1.0 : 0.0;
	}
	return sim_qp_solve(c->qp, c->w, c->A, c->bq, c->lb, c->ub, c->x, c->err);
}

/* Steps 1-3 for the window [ti, ti + T] from the current state: the
 * reachable bounds, the static optimisation at the predicted mid-window
 * state, the excitations and reserves to hold.  0 or a SIM_E* code (the
 * message in c->err). */
static int controls(struct cmc *c, double ti)
{
	const struct sim_curve_params *cp = &c->m->curves;
	int nc = c->nc, nm = c->nm;
	double T = c->o->window, emin = c->o->min_control;
	const double *q = c->y, *u = c->y + nc;
	/* Reachable activations: what the window's mean activation can be
	 * from the current one with the excitation at its bounds (OpenSim's
	 * CMC bounds its optimisation the same way with its predictor). */
	for (int k = 0; k < nm; k++) {
		c->mlo[k] = activation_mean(cp, c->at[k], emin, T, NULL);
		c->mhi[k] = activation_mean(cp, c->at[k], 1.0, T, NULL);
		c->lb[k] = c->mlo[k];
		c->ub[k] = fmin(1.0, c->mhi[k]);
	}
	/* The optimisation holds for the whole window: its equations of
	 * motion (moment arms, M, h, muscle forces) are taken at the state
	 * predicted for the window's middle under the desired acceleration --
	 * the muscles' strong force-velocity and force-length dependence and
	 * the torso's motion change them within 10 ms (this takes running's
	 * tracking from 0.9 to 0.12 deg). */
	double des[SIM_MAX_COORDS], qm[SIM_MAX_COORDS], um[SIM_MAX_COORDS], hm = 0.5 * T;
	desired(c, q, u, ti, ti + T, des);
	for (int i = 0; i < nc; i++) {
		qm[i] = q[i] + hm * u[i] + 0.5 * hm * hm * des[i];
		um[i] = u[i] + hm * des[i];
	}
	int rc = kinetics(c, ti + hm, qm, um);
	if (rc == 0)
		rc = optimise(c, des, c->ma);
	if (rc != 0)
		return rc;
	for (int k = 0; k < nm; k++)
		c->exc[k] = excitation_for(cp, c->at[k], c->x[k], T, emin, c->mlo[k], c->mhi[k]);
	memcpy(c->tau, c->x + nm, sizeof(double) * (size_t)nc);
	return 0;
}

/* ---- output ---------------------------------------------------------------- */

static struct sim_cmc_out *out_new(int nf, int nc, int nm, int nj)
{
	struct sim_cmc_out *o = calloc(1, sizeof *o);
	if (o == NULL)
		return NULL;
	o->nframes = nf, o->ncoords = nc, o->nmuscles = nm, o->njoints = nj;
	size_t F = (size_t)nf;
	o->joints = calloc((size_t)nj, sizeof(int));
	o->t = calloc(F, sizeof(double));
	o->q_des = calloc(F * (size_t)nc, sizeof(double));
	o->q = calloc(F * (size_t)nc, sizeof(double));
	o->act = calloc(F * (size_t)nm, sizeof(double));
	o->force = calloc(F * (size_t)nm, sizeof(double));
	o->ma = calloc(F * (size_t)nm, sizeof(double));
	o->mf = calloc(F * (size_t)nm, sizeof(double));
	o->reserve = calloc(F * (size_t)nc, sizeof(double));
	o->net = calloc(F * (size_t)nc, sizeof(double));
	o->react_g = calloc(F * (size_t)nj * 6, sizeof(double));
	o->react_c = calloc(F * (size_t)nj * 6, sizeof(double));
	if (!o->joints || !o->t || !o->q_des || !o->q || !o->act || !o->force || !o->ma || !o->mf || !o->reserve || !o->net ||
	    !o->react_g || !o->react_c) {
		sim_cmc_out_free(o);
		return NULL;
	}
	return o;
}

void sim_cmc_out_free(struct sim_cmc_out *o)
{
	if (o == NULL)
		return;
	free(o->joints), free(o->t), free(o->q_des), free(o->q), free(o->act), free(o->force), free(o->ma), free(o->mf);
	free(o->reserve), free(o->net), free(o->react_g), free(o->react_c);
	free(o);
}

/* Record frame i at time t from the current state (tensions and
 * reactions). */
static int record(struct cmc *c, struct sim_cmc_out *o, int i, double t)
{
	int nc = c->nc, nm = c->nm, nj = c->nj;
	const double *q = c->y, *u = c->y + nc;
	int rc = kinetics(c, t, q, u);
	if (rc != 0)
		return rc;
	tensions(c, c->at, c->ma);
	o->t[i] = t;
	sim_activity_eval(c->act_src, t, &o->q_des[(size_t)i * nc], NULL, NULL);
	memcpy(&o->q[(size_t)i * nc], q, sizeof(double) * (size_t)nc);
	double amin = c->m->curves.min_activation;
	for (int k = 0; k < nm; k++) {
		o->act[(size_t)i * nm + k] = fmin(fmax(c->at[k], amin), 1.0) * c->ma[k];
		o->force[(size_t)i * nm + k] = c->f[k];
		o->ma[(size_t)i * nm + k] = c->ma[k];
		o->mf[(size_t)i * nm + k] = c->mf[k];
	}
	memcpy(&o->reserve[(size_t)i * nc], c->tau, sizeof(double) * (size_t)nc);
	memcpy(&o->net[(size_t)i * nc], c->net, sizeof(double) * (size_t)nc);
	return sim_mbs_reactions(c->b, c->f, c->tau, &o->react_g[(size_t)i * nj * 6], &o->react_c[(size_t)i * nj * 6],
				 c->err);
}

/* ---- integration -------------------------------------------------------------- */

/* Create the CVODE objects for the scheme; c->y and the muscle-state
 * pointers then point into storage that lives as long as *it.  0 or
 * SIM_ENOMEM. */
static int integ_new(struct cmc *c, struct integ *it, char *err)
{
	int nc = c->nc, nm = c->nm, split = c->o->scheme == SIM_CMC_SPLIT;
	int n = split ? 2 * nc : 2 * nc + 3 * nm;
	memset(it, 0, sizeof *it);
	if (SUNContext_Create(NULL, &it->sun) != 0) {
		it->sun = NULL;
		return sim_error(err, SIM_ENOMEM, "cmc: SUNDIALS context");
	}
	it->y = N_VNew_Serial(n, it->sun);
	it->atol = N_VNew_Serial(n, it->sun);
	if (it->y == NULL || it->atol == NULL)
		return sim_error(err, SIM_ENOMEM, "cmc: out of memory");
	N_VConst(0.0, it->y);
	c->y = N_VGetArrayPointer(it->y);
	double *base = split ? c->ms : c->y + 2 * nc;
	c->at = base, c->ma = base + nm, c->mf = base + 2 * nm;
	if (split) {
		it->J = SUNDenseMatrix(n, n, it->sun);
		it->ls = it->J ? SUNLinSol_Dense(it->y, it->J, it->sun) : NULL;
		if (it->ls == NULL)
			return sim_error(err, SIM_ENOMEM, "cmc: out of memory");
	}
	return 0;
}

/* Start CVODE at t0 from c->y: tolerances by kind of state (the rates
 * matter through what they integrate to within a window, so theirs is 100
 * times looser -- the fast skeletal modes of the upper neck otherwise set
 * the step size); split: a dense Newton solver on the 12 skeletal states,
 * its difference-quotient Jacobian re-evaluated every 200 steps (or when
 * Newton fails to converge: it costs 12 right-hand sides, and CVODE's
 * default of 51 steps made it a third of them), coupled: CVODE's diagonal
 * approximate Jacobian.  0 or SIM_ENUMERIC. */
static int integ_start(struct cmc *c, struct integ *it, double t0, char *err)
{
	const struct sim_cmc_opts *o = c->o;
	int nc = c->nc, split = o->scheme == SIM_CMC_SPLIT;
	double *at = N_VGetArrayPointer(it->atol);
	for (int i = 0; i < (int)N_VGetLength(it->atol); i++)
		at[i] = i >= nc && i < 2 * nc ? 100 * o->atol : o->atol;
	it->mem = CVodeCreate(CV_BDF, it->sun);
	if (it->mem == NULL || CVodeInit(it->mem, split ? rhs_split : rhs_coupled, t0, it->y) != CV_SUCCESS ||
	    CVodeSVtolerances(it->mem, o->rtol, it->atol) != 0 || CVodeSetUserData(it->mem, c) != 0 ||
	    (split ? CVodeSetLinearSolver(it->mem, it->ls, it->J) : CVDiag(it->mem)) != 0 ||
	    CVodeSetMaxNumSteps(it->mem, 20000) != 0 || (split && CVodeSetJacEvalFrequency(it->mem, 200) != 0) || CVodeSetInitStep(it->mem, o->window / 8) != 0)
		return sim_error(err, SIM_ENUMERIC, "cmc: CVODE set-up failed");
	return 0;
}

/* Step 4: integrate from ti to tf under the window's controls.  Coupled:
 * CVODE restarts at ti, because the excitations step there and with them
 * the activation states' rates.  Split: the skeleton's right-hand side is
 * continuous across ti (the muscles' activations, which the steps drive,
 * are continuous; what steps is their slope, and the reserve torques by
 * what the optimisation changes them), so CVODE runs on through it without
 * a restart, stopping at tf, and its error test sees the change like any
 * other (a restart would begin again at first order with small steps:
 * three times the right-hand sides).  tests/core/test_cmc_accuracy.c holds
 * the result to the coupled scheme at tight tolerances.  0 or
 * SIM_ENUMERIC. */
static int integ_window(struct cmc *c, struct integ *it, double ti, double tf, char *err)
{
	int split = c->o->scheme == SIM_CMC_SPLIT;
	if (split)
		muscle_window(c, ti, tf - ti);
	sunrealtype tret = ti;
	c->err[0] = '\0';
	if ((!split && CVodeReInit(it->mem, ti, it->y) != CV_SUCCESS) || CVodeSetStopTime(it->mem, tf) != CV_SUCCESS)
		return sim_error(err, SIM_ENUMERIC, "cmc: CVODE restart failed at t = %.3f s", ti);
	int flag = CVode(it->mem, tf, it->y, &tret, CV_NORMAL);
	if (flag < 0)
		return sim_error(err, SIM_ENUMERIC, "cmc: integration failed at t = %.3f s (CVODE %d)%s%s", tret, flag,
				 c->err[0] ? ": " : "", c->err);
	if (split)
		muscle_commit(c);
	return 0;
}

static void integ_free(struct integ *it)
{
	if (it->mem != NULL)
		CVodeFree(&it->mem);
	if (it->ls != NULL)
		SUNLinSolFree(it->ls);
	if (it->J != NULL)
		SUNMatDestroy(it->J);
	if (it->y != NULL)
		N_VDestroy(it->y);
	if (it->atol != NULL)
		N_VDestroy(it->atol);
	if (it->sun != NULL)
		SUNContext_Free(&it->sun);
}

/* ---- the run ------------------------------------------------------------------ */

/* Build the bridge, the curves, the QP and the work arrays of c for model
 * m; 0 or a SIM_E* code. */
static int cmc_init(struct cmc *c, const struct sim_model *m, const struct sim_hbe *hbe,
		    const struct sim_activity *a, const struct sim_cmc_opts *opts, char *err)
{
	memset(c, 0, sizeof *c);
	c->m = m;
	c->act_src = a;
	c->o = opts;
	c->b = sim_mbs_new(m, hbe && hbe->mass_kg > 0 ? hbe : NULL, err);
	if (c->b == NULL)
		return SIM_EINVAL;
	sim_mbs_set_torso(c->b, sim_activity_torso, (void *)a);
	c->cv = sim_curves_new(&m->curves, err);
	c->nc = m->ncoords, c->nm = m->nmuscles, c->nj = sim_mbs_njoints(c->b), c->n = c->nm + c->nc;
	size_t nc = (size_t)c->nc, nm = (size_t)c->nm, n = (size_t)c->n;
	c->qp = sim_qp_new(c->n, c->nc);
	c->R = calloc(nc * nm + 1, sizeof(double));
	c->L = calloc(nm + 1, sizeof(double)), c->V = calloc(nm + 1, sizeof(double));
	c->fa = calloc(nm + 1, sizeof(double)), c->fp = calloc(nm + 1, sizeof(double));
	c->f = calloc(nm + 1, sizeof(double)), c->exc = calloc(nm + 1, sizeof(double));
	c->w = calloc(n, sizeof(double)), c->A = calloc(n * nc, sizeof(double));
	c->bq = calloc(nc, sizeof(double)), c->lb = calloc(n, sizeof(double));
	c->ub = calloc(n, sizeof(double)), c->x = calloc(n, sizeof(double));
	c->mlo = calloc(nm + 1, sizeof(double)), c->mhi = calloc(nm + 1, sizeof(double));
	c->ms = calloc(3 * nm + 1, sizeof(double)), c->tr = calloc(4 * (CMC_NSUB + 1) * nm + 1, sizeof(double));
	c->tmf = calloc(nm + 1, sizeof(double));
	c->bat = calloc(nm + 1, sizeof(double)), c->bma = calloc(nm + 1, sizeof(double));
	if (!c->cv || !c->qp || !c->R || !c->L || !c->V || !c->fa || !c->fp || !c->f || !c->exc || !c->w || !c->A ||
	    !c->bq || !c->lb || !c->ub || !c->x || !c->mlo || !c->mhi || !c->ms || !c->tr || !c->tmf || !c->bat ||
	    !c->bma)
		return sim_error(err, SIM_ENOMEM, "cmc: out of memory");
	c->fat[SIM_GROUP_FLEXOR] = opts->fatigue[SIM_GROUP_FLEXOR];
	c->fat[SIM_GROUP_EXTENSOR] = opts->fatigue[SIM_GROUP_EXTENSOR];
	for (int g = 0; g < 2; g++)
		if (sim_fatigue_params_check(&c->fat[g], c->err) != 0)
			return sim_error(err, SIM_EINVAL, "cmc: fatigue: %s", c->err);
	for (int k = 0; k < c->nm; k++) {
		c->w[k] = 1.0;
		c->lb[k] = opts->min_control;
		c->ub[k] = 1.0;
	}
	for (int j = 0; j < c->nc; j++) {
		c->w[c->nm + j] = 1.0 / (opts->reserve_opt * opts->reserve_opt);
		c->lb[c->nm + j] = -1e4; /* OpenSim clamps unbounded actuators to +-10000 */
		c->ub[c->nm + j] = 1e4;
	}
	return 0;
}

static void cmc_close(struct cmc *c)
{
	sim_qp_free(c->qp);
	sim_curves_free(c->cv);
	sim_mbs_free(c->b);
	free(c->R), free(c->L), free(c->V), free(c->fa), free(c->fp), free(c->f), free(c->exc);
	free(c->w), free(c->A), free(c->bq), free(c->lb), free(c->ub), free(c->x);
	free(c->mlo), free(c->mhi), free(c->ms), free(c->tr), free(c->tmf), free(c->bat), free(c->bma);
}

/* The initial state at t0 and frame 0: the activity's coordinates and
 * rates, fatigue from mf0, target activations from a static optimisation
 * at t0 (muscles in steady state: activation = target).  0 or a SIM_E*
 * code. */
static int cmc_initial(struct cmc *c, const double *mf0, double t0, struct sim_cmc_out *o, char *err)
{
	int nc = c->nc, nm = c->nm;
	sim_activity_eval(c->act_src, t0, c->y, c->y + nc, NULL);
	for (int k = 0; k < nm; k++) {
		double f0 = mf0 ? mf0[k] : 0.0;
		if (!(f0 >= 0 && f0 < 1))
			return sim_error(err, SIM_EINVAL, "cmc: initial M_F of %s must be in [0, 1)", c->m->muscles[k].name);
		c->ma[k] = 1.0 - f0;
		c->mf[k] = f0;
	}
	double ts = now(), des[SIM_MAX_COORDS];
	desired(c, c->y, c->y + nc, t0, t0, des);
	int rc = kinetics(c, t0, c->y, c->y + nc);
	if (rc == 0)
		rc = optimise(c, des, c->ma);
	if (rc != 0)
		return sim_error(err, rc, "cmc at t = %.3f s: %s", t0, c->err);
	memcpy(c->at, c->x, sizeof(double) * (size_t)nm);
	memcpy(c->tau, c->x + nm, sizeof(double) * (size_t)nc);
	o->time_opt += now() - ts;
	ts = now();
	if ((rc = record(c, o, 0, t0)) != 0)
		return sim_error(err, rc, "cmc at t = %.3f s: %s", t0, c->err);
	o->time_react += now() - ts;
	return 0;
}

/* Windows 0..nwin-1 from t0: controls, integration, frame.  0 or a SIM_E*
 * code. */
static int cmc_windows(struct cmc *c, struct integ *it, double t0, int nwin, struct sim_cmc_out *o, char *err)
{
	const struct sim_cmc_opts *opts = c->o;
	double T = opts->window;
	int rc;
	for (int w = 0; w < nwin; w++) {
		double ti = t0 + w * T, tf = t0 + (w + 1) * T;
		double ts = now();
		if ((rc = controls(c, ti)) != 0)
			return sim_error(err, rc, "cmc at t = %.3f s: %s", ti, c->err);
		o->time_opt += now() - ts;
		o->qp_iterations += sim_qp_iterations(c->qp);
		ts = now();
		if ((rc = integ_window(c, it, ti, tf, err)) != 0)
			return rc;
		o->time_integ += now() - ts;
		ts = now();
		if ((rc = record(c, o, w + 1, tf)) != 0)
			return sim_error(err, rc, "cmc at t = %.3f s: %s", tf, c->err);
		o->time_react += now() - ts;
		if (opts->progress && opts->progress((double)(w + 1) / nwin, opts->progress_ud) != 0)
			return sim_error(err, SIM_EINVAL, "cmc: stopped");
	}
	return 0;
}

int sim_cmc_run(const struct sim_model *m, const struct sim_hbe *hbe, const struct sim_activity *a,
		const double *mf0, const struct sim_cmc_opts *opts, struct sim_cmc_out **outp, char *err)
{
	struct sim_cmc_opts defo;
	if (opts == NULL) {
		sim_cmc_opts_default(&defo);
		opts = &defo;
	}
	*outp = NULL;
	if (!(opts->window > 0) || !(opts->reserve_opt > 0))
		return sim_error(err, SIM_EINVAL, "cmc: window and reserve_opt must be > 0");
	if (opts->scheme != SIM_CMC_SPLIT && opts->scheme != SIM_CMC_COUPLED)
		return sim_error(err, SIM_EINVAL, "cmc: unknown integration scheme %d", (int)opts->scheme);
	double t0 = sim_activity_t0(a), t1 = sim_activity_t1(a), T = opts->window;
	int nwin = (int)floor((t1 - t0) / T + 1e-9);
	if (nwin < 1)
		return sim_error(err, SIM_EINVAL, "activity: shorter than one %.3g s window", T);
	struct cmc c;
	struct integ it;
	struct sim_cmc_out *o = NULL;
	memset(&it, 0, sizeof it);
	int rc = cmc_init(&c, m, hbe, a, opts, err);
	if (rc == 0 && (rc = integ_new(&c, &it, err)) == 0) {
		o = out_new(nwin + 1, c.nc, c.nm, c.nj);
		if (o == NULL)
			rc = sim_error(err, SIM_ENOMEM, "cmc: out of memory");
	}
	for (int j = 0; rc == 0 && j < c.nj; j++)
		o->joints[j] = sim_mbs_joint_index(c.b, j);
	if (rc == 0)
		rc = cmc_initial(&c, mf0, t0, o, err);
	if (rc == 0)
		rc = integ_start(&c, &it, t0, err);
	if (rc == 0)
		rc = cmc_windows(&c, &it, t0, nwin, o, err);
	if (rc == 0) {
		o->rhs_evals = c.nrhs;
		*outp = o;
		o = NULL;
	}
	integ_free(&it);
	sim_cmc_out_free(o);
	cmc_close(&c);
	return rc;
}

void sim_cmc_summary(const struct sim_cmc_out *o, struct sim_summary *s)
{
	memset(s, 0, sizeof *s);
	int nf = o->nframes, nj = o->njoints, nc = o->ncoords;
	s->frames = nf;
	s->duration_s = o->t[nf - 1] - o->t[0];
	double prev = 0, prevc = 0, prevs = 0, sq = 0;
	double ic = 0, is = 0;
	for (int i = 0; i < nf; i++) {
		const double *g = &o->react_g[(size_t)i * nj * 6]; /* joint 0: T1-C7 */
		const double *ch = &o->react_c[(size_t)i * nj * 6];
		double F = sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
		double comp = ch[1], shear = sqrt(ch[0] * ch[0] + ch[2] * ch[2]);
		if (i > 0) {
			double dt = o->t[i] - o->t[i - 1];
			s->t1c7_impulse_Ns += 0.5 * dt * (F + prev);
			ic += 0.5 * dt * (comp + prevc);
			is += 0.5 * dt * (shear + prevs);
		}
		prev = F, prevc = comp, prevs = shear;
		s->t1c7_peak_N = fmax(s->t1c7_peak_N, F);
		s->t1c7_compression_peak_N = fmax(s->t1c7_compression_peak_N, comp);
		s->t1c7_shear_peak_N = fmax(s->t1c7_shear_peak_N, shear);
		for (int c = 0; c < nc; c++) {
			double e = (o->q[(size_t)i * nc + c] - o->q_des[(size_t)i * nc + c]) * 180.0 / M_PI;
			sq += e * e;
			s->tracking_max_deg = fmax(s->tracking_max_deg, fabs(e));
			s->reserve_peak_Nm = fmax(s->reserve_peak_Nm, fabs(o->reserve[(size_t)i * nc + c]));
			s->net_moment_peak_Nm = fmax(s->net_moment_peak_Nm, fabs(o->net[(size_t)i * nc + c]));
		}
	}
	s->tracking_rms_deg = sqrt(sq / ((double)nf * nc));
	if (s->duration_s > 0) {
		s->t1c7_mean_N = s->t1c7_impulse_Ns / s->duration_s;
		s->t1c7_compression_mean_N = ic / s->duration_s;
		s->t1c7_shear_mean_N = is / s->duration_s;
	} else {
		s->t1c7_mean_N = prev;
		s->t1c7_compression_mean_N = prevc;
		s->t1c7_shear_mean_N = prevs;
	}
}
