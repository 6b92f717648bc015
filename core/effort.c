/*
 * effort.c -- how close to its limit a run drives the neck: the effort
 * metrics of the summary (docs/method.md), from a CMC result and
 * the strength computation, without touching cmc.c.
 *
 *   - Net T1-C7 moment demanded: at each frame, the moment about the T1-C7
 *     joint centre (the base joint's flexion-extension axis, ground z) that
 *     the neck must apply to everything above it -- C7 to the skull and the
 *     HBE -- to hold them in the frame's motion: sum_i (r_i - r_J) x m_i
 *     (a_i - g) + I_zz,i alpha_i, with the bodies' poses from the model's
 *     kinematics at CMC's achieved q under the activity's torso pose, and
 *     the accelerations by central differences over the frames (zero for a
 *     static posture; the rotational term about z only: the motions are
 *     sagittal).  Positive is extension.  This is what the strength LP's
 *     external force asks of the neck (P times its lever about T1-C7), so
 *     the two are comparable.  The muscles' own moment about the T1-C7
 *     level is not used: the model's levels are coupled (pitch2 drives
 *     every level at fixed ratios), so a muscle such as trap_cl that
 *     flexes T1-C7 while extending the upper levels makes that moment
 *     flexion in prone while the neck as a whole holds the head up.
 *   - Strength in each direction: htat-sim strength's linear program
 *     (strength.c) on the run's model (Fmax already scaled to the subject
 *     and percentile) with the groups' available fractions M_A at the run's
 *     start.  It is computed once: over a run of about a second M_A changes
 *     by less than 1e-3 (docs/design.md §3.3's fatigue rates), so the strength by less
 *     than 0.1 %.
 *   - Extension effort = max(moment, 0) / extension strength, flexion
 *     effort = max(-moment, 0) / flexion strength, each as the peak and the
 *     time mean (trapezoid) over the run.
 *   - Muscle effort = a / M_A of each muscle (the activation over the
 *     capacity still available: the target activation), its peak over the
 *     run and muscles and that muscle's name.
 *   - Passive fraction = the passive force (zero fibre velocity) over Fmax,
 *     its peak and that muscle's name.
 * Missions (mission.c) use the same definition at every macro step through
 * sim_effort_demand_peaks (the demand's peaks, N m) and sim_effort_fraction
 * (over the strength with each muscle's current M_A, which mission.c
 * computes with its own strength context, reused across cycles).
 *
 * No files, no globals; Simbody only through sim_strength_new.
 */
#include "sim_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* R = Rz(a) Rx(b) Ry(c), row-major (activity.c's torso angles). */
static void zxy_matrix(double a, double b, double c, double R[9])
{
	const double ca = cos(a), sa = sin(a), cb = cos(b), sb = sin(b), cc = cos(c), sc = sin(c);
	const double Rz[9] = {ca, -sa, 0, sa, ca, 0, 0, 0, 1}, Rx[9] = {1, 0, 0, 0, cb, -sb, 0, sb, cb},
		     Ry[9] = {cc, 0, sc, 0, 1, 0, -sc, 0, cc};
	double T[9];
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++) {
			T[3 * i + j] = 0;
			for (int k = 0; k < 3; k++)
				T[3 * i + j] += Rz[3 * i + k] * Rx[3 * k + j];
		}
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++) {
			R[3 * i + j] = 0;
			for (int k = 0; k < 3; k++)
				R[3 * i + j] += T[3 * i + k] * Ry[3 * k + j];
		}
}

/* y = p + R x */
static void place(const double R[9], const double p[3], const double x[3], double y[3])
{
	for (int i = 0; i < 3; i++)
		y[i] = p[i] + R[3 * i] * x[0] + R[3 * i + 1] * x[1] + R[3 * i + 2] * x[2];
}

/* 1 for every body above the base joint (its child and what hangs on it). */
static void upper_bodies(const struct sim_model *m, int *up)
{
	const int top = m->joints[m->base_joint].child;
	for (int b = 0; b < m->nbodies; b++) {
		up[b] = 0;
		for (int c = b, guard = 0; c >= 0 && guard <= m->nbodies; c = m->joints[c].parent, guard++)
			if (c == top) {
				up[b] = 1;
				break;
			}
	}
}

/* Second derivative at r of samples x over times t (nonuniform three-point
 * formula; the end frames take their neighbour's). */
static double d2(const double *t, const double *x, int n, int r, int stride)
{
	if (n < 3)
		return 0;
	if (r == 0)
		r = 1;
	if (r == n - 1)
		r = n - 2;
	const double h1 = t[r] - t[r - 1], h2 = t[r + 1] - t[r];
	if (!(h1 > 0 && h2 > 0))
		return 0;
	const double a = x[(size_t)(r - 1) * stride], b = x[(size_t)r * stride], c = x[(size_t)(r + 1) * stride];
	return 2 * (h1 * c - (h1 + h2) * b + h2 * a) / (h1 * h2 * (h1 + h2));
}

/* The extension and flexion strength at the run's start M_A (group means
 * of frame 0) into s. */
static int effort_strength(const struct sim_model *m, const struct sim_cmc_out *o, struct sim_summary *s,
			   struct sim_strength *st, char *err)
{
	double ma[2] = {0, 0};
	int n[2] = {0, 0};
	for (int k = 0; k < o->nmuscles; k++) {
		int g = m->muscles[k].group == SIM_GROUP_EXTENSOR;
		ma[g] += o->ma[k];
		n[g]++;
	}
	for (int g = 0; g < 2; g++)
		ma[g] = n[g] ? fmin(fmax(ma[g] / n[g], 0), 1) : 1;
	struct sim_strength_ctx *sc = sim_strength_new(m, err);
	if (sc == NULL)
		return SIM_EINVAL;
	int rc = sim_strength_eval(sc, 1, 1, ma[1], ma[0], st, err);
	sim_strength_free(sc);
	if (rc != 0)
		return rc;
	if (!(st->extension_Nm > 0) || !(st->flexion_Nm > 0))
		return sim_error(err, SIM_ENUMERIC, "effort: the model has no strength");
	s->extension_strength_Nm = st->extension_Nm;
	s->flexion_strength_Nm = st->flexion_Nm;
	return 0;
}

/* What the frames loops share. */
struct effort {
	const struct sim_model *m;
	const struct sim_hbe *hbe;
	const struct sim_cmc_out *o;
	int nb, nbx;         /* bodies; with the HBE (last) */
	double (*R)[9], (*p)[3];
	int *up;             /* 1: the body is above T1-C7 */
	double *com;         /* nframes x nbx x {x, y, in-plane angle} in ground */
	double *jc;          /* nframes x {x, y}: the T1-C7 joint centre in ground */
};

/* Frame r's poses: every body's (and the HBE's) COM and in-plane angle,
 * kept continuous from frame r - 1, and the T1-C7 joint centre. */
static void effort_pose(struct effort *e, const struct sim_activity *a, int r)
{
	const struct sim_model *m = e->m;
	const int nb = e->nb, nbx = e->nbx, sk = m->head_body;
	const struct sim_joint *bj = &m->joints[m->base_joint];
	const double *q = &e->o->q[(size_t)r * e->o->ncoords];
	double tq[6] = {0}, Rt[9];
	if (a != NULL)
		sim_activity_torso(e->o->t[r], tq, NULL, NULL, (void *)a);
	zxy_matrix(tq[0], tq[1], tq[2], Rt);
	sim_model_pose(m, q, e->R, e->p);
	for (int b = 0; b < nbx; b++) {
		const int body = b < nb ? b : sk;
		double x[3], y[3], Rg[9];
		if (b < nb)
			memcpy(x, m->bodies[b].com, sizeof x);
		else
			for (int i = 0; i < 3; i++)
				x[i] = m->bodies[sk].com[i] + e->hbe->com_m[i];
		place(e->R[body], e->p[body], x, y);
		double g[3];
		place(Rt, &tq[3], y, g);
		for (int i = 0; i < 3; i++)
			for (int j = 0; j < 3; j++) {
				Rg[3 * i + j] = 0;
				for (int k = 0; k < 3; k++)
					Rg[3 * i + j] += Rt[3 * i + k] * e->R[body][3 * k + j];
			}
		double *c = &e->com[((size_t)r * nbx + b) * 3];
		c[0] = g[0], c[1] = g[1], c[2] = atan2(Rg[3], Rg[0]); /* the body x axis in the x-y plane */
		if (r > 0) { /* keep the angle continuous */
			double prev = e->com[((size_t)(r - 1) * nbx + b) * 3 + 2];
			while (c[2] - prev > M_PI)
				c[2] -= 2 * M_PI;
			while (c[2] - prev < -M_PI)
				c[2] += 2 * M_PI;
		}
	}
	double y[3], g[3];
	place(e->R[bj->child], e->p[bj->child], bj->child_loc, y);
	place(Rt, &tq[3], y, g);
	e->jc[2 * r] = g[0], e->jc[2 * r + 1] = g[1];
}

/* The net moment about T1-C7 (extension > 0) that gravity and the inertia
 * of everything above it demand at frame r. */
static double effort_moment(const struct effort *e, int r)
{
	const struct sim_model *m = e->m;
	const int nb = e->nb, nbx = e->nbx, nf = e->o->nframes;
	const double gx = m->gravity[0], gy = m->gravity[1];
	double mom = 0;
	for (int b = 0; b < nbx; b++) {
		if (b < nb && !e->up[b])
			continue;
		const double mass = b < nb ? m->bodies[b].mass : e->hbe->mass_kg;
		const double izz = b < nb ? m->bodies[b].inertia[2] : e->hbe->inertia_kgm2[2];
		const double *c = &e->com[((size_t)r * nbx + b) * 3];
		const double ax = d2(e->o->t, &e->com[(size_t)b * 3], nf, r, nbx * 3);
		const double ay = d2(e->o->t, &e->com[(size_t)b * 3 + 1], nf, r, nbx * 3);
		const double al = d2(e->o->t, &e->com[(size_t)b * 3 + 2], nf, r, nbx * 3);
		const double rx = c[0] - e->jc[2 * r], ry = c[1] - e->jc[2 * r + 1];
		mom += rx * mass * (ay - gy) - ry * mass * (ax - gx) + izz * al;
	}
	return mom;
}

/* Frame r's muscles: the largest a / M_A and passive force / Fmax so far. */
static void effort_muscles(struct effort *e, const struct sim_curves *cv, int r, double *mus_pk, int *mus_k,
			   double *pas_pk, int *pas_k)
{
	const struct sim_model *m = e->m;
	const int nm = e->o->nmuscles;
	sim_model_pose(m, &e->o->q[(size_t)r * e->o->ncoords], e->R, e->p);
	for (int k = 0; k < nm; k++) {
		size_t i = (size_t)r * nm + k;
		double a_rel = e->o->ma[i] > 0 ? e->o->act[i] / e->o->ma[i] : 0;
		if (a_rel > *mus_pk)
			*mus_pk = a_rel, *mus_k = k;
		struct sim_muscle_eval ev;
		double len = sim_model_path_length(m, k, (const double(*)[9])e->R, (const double(*)[3])e->p);
		sim_muscle_eval(cv, &m->muscles[k].mp, len, 0.0, &ev);
		double pf = ev.passive / m->muscles[k].mp.fmax;
		if (pf > *pas_pk)
			*pas_pk = pf, *pas_k = k;
	}
}

/* The frames' poses of o under the activity's torso pose into e (free
 * with effort_close).  0, or SIM_ENOMEM. */
static int effort_open(struct effort *e, const struct sim_model *m, const struct sim_hbe *hbe,
		       const struct sim_activity *a, const struct sim_cmc_out *o, char *err)
{
	const int nf = o->nframes, hb = hbe != NULL && hbe->mass_kg > 0;
	*e = (struct effort){.m = m, .hbe = hbe, .o = o, .nb = m->nbodies, .nbx = m->nbodies + hb};
	e->R = malloc((size_t)e->nb * sizeof *e->R);
	e->p = malloc((size_t)e->nb * sizeof *e->p);
	e->up = malloc((size_t)e->nb * sizeof *e->up);
	e->com = malloc((size_t)nf * e->nbx * 3 * sizeof *e->com);
	e->jc = malloc((size_t)nf * 2 * sizeof *e->jc);
	if (e->R == NULL || e->p == NULL || e->up == NULL || e->com == NULL || e->jc == NULL)
		return sim_error(err, SIM_ENOMEM, "effort: out of memory");
	upper_bodies(m, e->up);
	for (int r = 0; r < nf; r++)
		effort_pose(e, a, r);
	return 0;
}

static void effort_close(struct effort *e)
{
	free(e->R);
	free(e->p);
	free(e->up);
	free(e->com);
	free(e->jc);
}

static int effort_check(const struct sim_model *m, const struct sim_cmc_out *o, char *err)
{
	if (o->nmuscles != m->nmuscles || o->ncoords != m->ncoords || o->nframes < 1)
		return sim_error(err, SIM_EINVAL, "effort: the result does not belong to the model");
	return 0;
}

int sim_effort_demand_peaks(const struct sim_model *m, const struct sim_hbe *hbe, const struct sim_activity *a,
			    const struct sim_cmc_out *o, double *extension_Nm, double *flexion_Nm, char *err)
{
	int rc = effort_check(m, o, err);
	if (rc != 0)
		return rc;
	struct effort e;
	if ((rc = effort_open(&e, m, hbe, a, o, err)) == 0) {
		double ext = 0, flx = 0;
		for (int r = 0; r < o->nframes; r++) {
			const double mom = effort_moment(&e, r);
			ext = fmax(ext, fmax(mom, 0));
			flx = fmax(flx, fmax(-mom, 0));
		}
		*extension_Nm = ext;
		*flexion_Nm = flx;
	}
	effort_close(&e);
	return rc;
}

double sim_effort_fraction(double demand_Nm, double strength_Nm)
{
	return strength_Nm > 0 ? demand_Nm / strength_Nm : HUGE_VAL;
}

int sim_effort_summary(const struct sim_model *m, const struct sim_hbe *hbe, const struct sim_activity *a,
		       const struct sim_cmc_out *o, struct sim_summary *s, char *err)
{
	const int nf = o->nframes;
	int rc = effort_check(m, o, err);
	if (rc != 0)
		return rc;
	struct sim_strength st;
	if ((rc = effort_strength(m, o, s, &st, err)) != 0)
		return rc;

	struct effort e;
	struct sim_curves *cv = NULL;
	if ((rc = effort_open(&e, m, hbe, a, o, err)) != 0 || (cv = sim_curves_new(&m->curves, err)) == NULL) {
		rc = rc != 0 ? rc : SIM_EINVAL;
		goto out;
	}

	double ext_pk = 0, flx_pk = 0, ext_int = 0, flx_int = 0, prev_e = 0, prev_f = 0;
	double mus_pk = -1, pas_pk = -1;
	int mus_k = 0, pas_k = 0;
	for (int r = 0; r < nf; r++) {
		const double mom = effort_moment(&e, r);
		effort_muscles(&e, cv, r, &mus_pk, &mus_k, &pas_pk, &pas_k);
		double ex = fmax(mom, 0) / st.extension_Nm, fl = fmax(-mom, 0) / st.flexion_Nm;
		ext_pk = fmax(ext_pk, ex);
		flx_pk = fmax(flx_pk, fl);
		if (r > 0) {
			double dt = o->t[r] - o->t[r - 1];
			ext_int += 0.5 * dt * (ex + prev_e);
			flx_int += 0.5 * dt * (fl + prev_f);
		}
		prev_e = ex, prev_f = fl;
	}
	const double T = o->t[nf - 1] - o->t[0];
	s->extension_effort_peak = ext_pk;
	s->flexion_effort_peak = flx_pk;
	s->extension_effort_mean = T > 0 ? ext_int / T : prev_e;
	s->flexion_effort_mean = T > 0 ? flx_int / T : prev_f;
	s->muscle_effort_peak = mus_pk;
	snprintf(s->muscle_effort_peak_muscle, sizeof s->muscle_effort_peak_muscle, "%s", m->muscles[mus_k].name);
	s->passive_fraction_peak = pas_pk;
	snprintf(s->passive_fraction_peak_muscle, sizeof s->passive_fraction_peak_muscle, "%s",
		 m->muscles[pas_k].name);
out:
	effort_close(&e);
	sim_curves_free(cv);
	return rc;
}
