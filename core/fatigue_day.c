/*
 * fatigue_day.c -- the fatigue models' constants file, the protocol bench
 * (one muscle through a named protocol, with the slow pool of 3cc-day),
 * and the fit of 3cc-day's constants to the measured targets of
 * docs/validation.md.
 *
 * 3cc-day (docs/validation.md, "Fatigue over a working day"): Table 1's
 * three compartments, F, R and r kept, and these changes:
 *   - The drive u is the activation above the control floor (u = a_t for
 *     3cc-table1): the floor is a lower bound of CMC's optimisation, not a
 *     demand of the task.
 *   - The fatigue flux is F M_A u phi(u), phi = (1 + u_f^q) u^q / (u^q +
 *     u_f^q), 1 at u = 1: low forces recruit the low-threshold,
 *     fatigue-resistant motor units (the size principle), hard ones all.
 *   - The recovery rate falls with the drive, R_e = R (1 + (r - 1) w(u)),
 *     w = 1 / (1 + (u / u_half)^p): r R at rest as in Table 1 (Looft et al.
 *     2018), R in work (Xia's variable recovery rate).
 *   - A slow pool M_S, dM_S/dt = Fs M_A u^s - Rs M_S, out of the available
 *     units as M_F is and back to the resting ones: the long-lasting
 *     fatigue of a long or hard task, recovered over tens of minutes to
 *     hours (the second recovery time scale); the exponent s spares
 *     low-level work (a soft threshold).
 * The capacity is 1 - M_F - M_S.  Within one CMC run (seconds) the slow
 * pool does not move (1/Rs is tens of minutes); missions carry it
 * (mission.c).
 *
 * The fit (sim_fatigue_day_fit) keeps F, R and r of Table 1 -- they carry
 * the validated endurance at 20-90 % and the 7 s / 3 s protocol -- and
 * fits u_half, p, u_f, q, Fs and s of each group (Rs is set: DAY_RS) by
 * NLopt's Sbplx from fixed starts, deterministic, to the targets' figures
 * (sim_fatigue_day_score).
 *
 * Only sim_fatigue_models_load reads a file; nothing here writes one or
 * prints.  It must not know about muscles, models or CMC.
 */
#include "sim_int.h"

#include <jansson.h>
#include <math.h>
#include <nlopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- the constants file ------------------------------------------------------ */

static int num(json_t *o, const char *key, double *v, const char *path, const char *where, char *err)
{
	json_t *x = json_object_get(o, key);
	if (!json_is_number(x))
		return sim_error(err, SIM_EPARSE, "%s: %s.%s: expected a number", path, where, key);
	*v = json_number_value(x);
	return 0;
}

int sim_fatigue_models_load(const char *path, enum sim_fatigue_model m, struct sim_fatigue_params p[2], char *err)
{
	json_error_t je;
	json_t *root = json_load_file(path, JSON_REJECT_DUPLICATES, &je);
	if (root == NULL)
		return sim_error(err, SIM_EPARSE, "%s:%d: %s", path, je.line, je.text);
	int rc = 0;
	json_t *fmt = json_object_get(root, "format");
	json_t *mo = json_object_get(json_object_get(root, "models"), sim_fatigue_model_name(m));
	if (!json_is_string(fmt) || strcmp(json_string_value(fmt), "htat-fatigue-models/1") != 0) {
		rc = sim_error(err, SIM_EPARSE, "%s: format: expected \"htat-fatigue-models/1\"", path);
		goto out;
	}
	if (!json_is_object(mo)) {
		rc = sim_error(err, SIM_EPARSE, "%s: models.%s: missing", path, sim_fatigue_model_name(m));
		goto out;
	}
	for (int g = 0; g < 2; g++) {
		const char *gn = g == SIM_GROUP_EXTENSOR ? "extensor" : "flexor";
		char where[64];
		snprintf(where, sizeof where, "models.%s.%s", sim_fatigue_model_name(m), gn);
		json_t *go = json_object_get(mo, gn);
		if (!json_is_object(go)) {
			rc = sim_error(err, SIM_EPARSE, "%s: %s: missing", path, where);
			goto out;
		}
		struct sim_fatigue_params *q = &p[g];
		sim_fatigue_params_default((enum sim_group)g, q);
		if ((rc = num(go, "F", &q->F, path, where, err)) || (rc = num(go, "R", &q->R, path, where, err)) ||
		    (rc = num(go, "r", &q->r, path, where, err)) || (rc = num(go, "LD", &q->LD, path, where, err)))
			goto out;
		if (m == SIM_FATIGUE_MODEL_TABLE1) {
			struct sim_fatigue_params d;
			sim_fatigue_params_default((enum sim_group)g, &d);
			if ((rc = num(go, "rest_at", &q->rest_at, path, where, err)))
				goto out;
			if (q->F != d.F || q->R != d.R || q->r != d.r || q->LD != d.LD || q->rest_at != d.rest_at) {
				rc = sim_error(err, SIM_EPARSE, "%s: %s: not HTAT Table 1's constants", path, where);
				goto out;
			}
		} else {
			q->model = SIM_FATIGUE_MODEL_DAY;
			if ((rc = num(go, "u_half", &q->u_half, path, where, err)) ||
			    (rc = num(go, "p", &q->p, path, where, err)) || (rc = num(go, "u_f", &q->u_f, path, where, err)) ||
			    (rc = num(go, "q", &q->q, path, where, err)) || (rc = num(go, "Fs", &q->Fs, path, where, err)) ||
			    (rc = num(go, "Rs", &q->Rs, path, where, err)) || (rc = num(go, "s", &q->s, path, where, err)))
				goto out;
		}
		char e2[SIM_ERR_LEN];
		if (sim_fatigue_params_check(q, e2) != 0) {
			rc = sim_error(err, SIM_EPARSE, "%s: %s.%s", path, where, e2);
			goto out;
		}
	}
out:
	json_decref(root);
	return rc;
}

/* ---- the protocol bench -------------------------------------------------------- */

#define BENCH_STEP_S 0.5
#define BENCH_MAX_S (7 * 86400.0)

int sim_fatigue_bench_run(const struct sim_fatigue_params *p, const struct sim_fatigue_phase *ph, int nphases,
			  double duration_s, const double *start, double sample_s, int stop_at_failure,
			  struct sim_fatigue_bench *out, char *err)
{
	memset(out, 0, sizeof *out);
	out->failure_s = NAN;
	int rc = sim_fatigue_params_check(p, err);
	if (rc != 0)
		return rc;
	if (nphases < 1 || ph == NULL)
		return sim_error(err, SIM_EINVAL, "phases: expected at least one");
	for (int i = 0; i < nphases; i++) {
		if (!(isfinite(ph[i].duration_s) && ph[i].duration_s > 0))
			return sim_error(err, SIM_EINVAL, "phases[%d].duration_s: expected a duration > 0", i);
		if (!(isfinite(ph[i].load) && ph[i].load >= 0 && ph[i].load <= 1))
			return sim_error(err, SIM_EINVAL, "phases[%d].load: expected a fraction in [0, 1]", i);
	}
	if (!(isfinite(duration_s) && duration_s > 0 && duration_s <= BENCH_MAX_S))
		return sim_error(err, SIM_EINVAL, "duration_s: expected (0, %g] s", BENCH_MAX_S);
	double ma = 1, mf = 0, ms = 0;
	if (start != NULL) {
		ma = start[0], mf = start[1], ms = start[2];
		if (!(ma >= 0 && mf >= 0 && ms >= 0 && ma + mf + ms <= 1 + 1e-12))
			return sim_error(err, SIM_EINVAL, "start: expected M_A, M_F, M_S >= 0 summing to <= 1");
	}
	int cap = 0;
	if (sample_s > 0) {
		double ns = floor(duration_s / sample_s) + 2;
		if (ns > 1e7)
			return sim_error(err, SIM_EINVAL, "sample_s: %g s gives more than 1e7 samples", sample_s);
		cap = (int)ns;
		if ((out->samples = malloc((size_t)cap * sizeof *out->samples)) == NULL)
			return sim_error(err, SIM_ENOMEM, "bench: out of memory for %d samples", cap);
	}
	const int day = p->model == SIM_FATIGUE_MODEL_DAY;
	double t = 0, next_sample = 0, mfmax = mf + ms;
	int k = 0;
	while (t < duration_s - 1e-9) {
		const struct sim_fatigue_phase *q = &ph[k % nphases];
		double pend = fmin(t + q->duration_s, duration_s);
		int n = (int)ceil((pend - t) / BENCH_STEP_S - 1e-9);
		if (n < 1)
			n = 1;
		double h = (pend - t) / n;
		for (int i = 0; i < n; i++) {
			if (cap > 0 && t >= next_sample - 1e-9 && out->nsamples < cap) {
				out->samples[out->nsamples++] = (struct sim_fatigue_sample){t, 1 - mf - ms, mf, ms};
				next_sample += sample_s;
			}
			double at;
			if (q->load >= 1) {
				at = 1;
			} else if (q->load > 0) {
				at = ma > 0 ? q->load / ma : HUGE_VAL;
				if (at > 1) {
					if (isnan(out->failure_s))
						out->failure_s = t;
					if (stop_at_failure)
						goto done;
					at = 1;
				}
			} else {
				at = 0;
			}
			double us = sim_fatigue_slow_drive(p, at), a0 = ma * us;
			/* the fast pair with M_S held: (M_A, M_F) / (1 - M_S) obeys
			 * the two-compartment system exactly */
			double c = 1 - ms;
			if (c > 0) {
				double xa = ma / c, xf = mf / c;
				sim_fatigue_step(p, &xa, &xf, at, h);
				ma = c * xa, mf = c * xf;
			}
			if (day && (p->Fs > 0 || ms > 0)) {
				double d = 0.5 * (a0 + ma * us); /* M_A u^s over the step, trapezoid */
				double mss = p->Fs * d / p->Rs;
				double ms1 = mss + (ms - mss) * exp(-p->Rs * h);
				if (ms1 > ms)
					ma = fmax(0, ma - (ms1 - ms));
				ms = fmin(fmax(ms1, 0), 1 - mf);
				if (ma > 1 - mf - ms)
					ma = 1 - mf - ms;
			}
			t = i == n - 1 ? pend : t + h;
			mfmax = fmax(mfmax, mf + ms);
		}
		k++;
	}
done:
	if (cap > 0 && out->nsamples < cap)
		out->samples[out->nsamples++] = (struct sim_fatigue_sample){t, 1 - mf - ms, mf, ms};
	out->capacity_end = 1 - mf - ms;
	out->mf_end = mf;
	out->ms_end = ms;
	out->ma_end = ma;
	out->mf_max = mfmax;
	return 0;
}

/* ---- the targets and the fit ------------------------------------------------------ */

static double bench_end(const struct sim_fatigue_params *p, const struct sim_fatigue_phase *ph, int n, double dur,
			int stop, struct sim_fatigue_bench *b)
{
	char e[SIM_ERR_LEN];
	if (sim_fatigue_bench_run(p, ph, n, dur, NULL, 0, stop, b, e) != 0)
		return NAN;
	return b->capacity_end;
}

/* Time to failure under a sustained load (NaN if held for limit_s). */
static double endurance(const struct sim_fatigue_params *p, double load, double limit_s)
{
	struct sim_fatigue_phase ph = {limit_s, load};
	struct sim_fatigue_bench b;
	bench_end(p, &ph, 1, limit_s, 1, &b);
	return b.failure_s;
}

static double intermittent(const struct sim_fatigue_params *p, double mean, double on, double off, double dur)
{
	struct sim_fatigue_phase ph[2] = {{on, mean * (on + off) / on}, {off, 0}};
	struct sim_fatigue_bench b;
	return bench_end(p, ph, 2, dur, 0, &b);
}

int sim_fatigue_day_figures(const struct sim_fatigue_params *p, double stand_load, struct sim_fatigue_day_figs *f,
			    char *err)
{
	int rc = sim_fatigue_params_check(p, err);
	if (rc != 0)
		return rc;
	/* Table 1's model with the same rates */
	struct sim_fatigue_params t1 = *p;
	t1.model = SIM_FATIGUE_MODEL_TABLE1;
	t1.rest_at = 0.02;
	struct sim_fatigue_bench b;
	struct sim_fatigue_phase ph = {3600, 0.05};
	f->loss_5pct_60min = 1 - bench_end(p, &ph, 1, 3600, 0, &b);
	static const double hi[3] = {0.20, 0.30, 0.50};
	for (int i = 0; i < 3; i++) {
		f->endurance_s[i] = endurance(p, hi[i], 4 * 3600.0);
		f->endurance_table1_s[i] = endurance(&t1, hi[i], 4 * 3600.0);
	}
	struct sim_fatigue_phase mvc[2] = {{7, 1}, {3, 0}};
	f->mvc_7_3_15min = bench_end(p, mvc, 2, 900, 0, &b);
	f->failure_8pct_s = endurance(p, 0.08, 8 * 3600.0);
	f->held_forever_10pct = p->R / p->F >= 0.10;
	f->endurance_10pct_s = endurance(p, 0.10, 8 * 3600.0);
	f->int10_cap_7h = intermittent(p, 0.10, 10, 5, 7 * 3600.0);
	f->int14_cap_1h = intermittent(p, 0.14, 10, 5, 3600.0);
	f->int14_cap_3h = intermittent(p, 0.14, 10, 5, 3 * 3600.0);
	struct sim_fatigue_phase st = {4 * 3600.0, stand_load};
	f->stand_cap_30min = stand_load > 0 ? (st.duration_s = 1800, bench_end(p, &st, 1, 1800, 0, &b)) : 1;
	st.duration_s = 4 * 3600.0;
	f->stand_cap_4h = stand_load > 0 ? bench_end(p, &st, 1, 4 * 3600.0, 0, &b) : 1;
	f->stand_mf_max_4h = stand_load > 0 ? b.mf_max : 0;
	/* a long task then rest: the intermittent 14 % for 2 h, then rest */
	struct sim_fatigue_phase task[2] = {{10, 0.14 * 1.5}, {5, 0}};
	if ((rc = sim_fatigue_bench_run(p, task, 2, 7200, NULL, 0, 0, &b, err)) != 0)
		return rc;
	double s0[3] = {b.ma_end, b.mf_end, b.ms_end}, c0 = b.capacity_end;
	struct sim_fatigue_phase rest = {7200, 0};
	if ((rc = sim_fatigue_bench_run(p, &rest, 1, 7200, s0, 60, 0, &b, err)) != 0)
		return rc;
	f->task_capacity_end = c0;
	f->rest_recovered_5min = NAN;
	f->rest_to_95_s = NAN;
	for (int i = 0; i < b.nsamples; i++) {
		if (isnan(f->rest_recovered_5min) && b.samples[i].t_s >= 300 - 1e-9)
			f->rest_recovered_5min = c0 < 1 ? (b.samples[i].capacity - c0) / (1 - c0) : 1;
		if (isnan(f->rest_to_95_s) && b.samples[i].capacity >= 0.95)
			f->rest_to_95_s = b.samples[i].t_s;
	}
	free(b.samples);
	return 0;
}

static double hinge(double x)
{
	return x > 0 ? x * x : 0;
}

double sim_fatigue_day_score(const struct sim_fatigue_day_figs *f)
{
	/* hinges at the targets' bounds drawn in by a margin (the fit aims
	 * inside them), each scaled by a tolerance; 0 inside all of them */
	double s = 0;
	s += hinge((0.07 - f->loss_5pct_60min) / 0.01) + hinge((f->loss_5pct_60min - 0.17) / 0.01);
	for (int i = 0; i < 3; i++) {
		double e = isnan(f->endurance_s[i]) ? 10 : f->endurance_s[i] / f->endurance_table1_s[i] - 1;
		s += hinge((fabs(e) - 0.07) / 0.01);
	}
	s += hinge((0.48 - f->mvc_7_3_15min) / 0.005) + hinge((f->mvc_7_3_15min - 0.54) / 0.005);
	if (!isnan(f->failure_8pct_s))
		s += hinge((4500 - f->failure_8pct_s) / 300);
	/* 10 %: 0.6-1.8 h (a load held 8 h counts as 8 h).  Where Table 1's
	 * rates hold 10 % for ever (R / F >= 0.10: a load below R / F never
	 * fails; the flexors' is 12.8 %) the target cannot be met with them
	 * (docs/validation.md) and its upper side is soft */
	double e10 = isnan(f->endurance_10pct_s) ? 8 * 3600.0 : f->endurance_10pct_s;
	double w10 = f->held_forever_10pct ? 0.001 : 1;
	s += w10 * hinge(log(e10 / (1.8 * 3600)) / 0.05) + hinge(log(0.6 * 3600 / e10) / 0.05);
	s += hinge((0.905 - f->int10_cap_7h) / 0.005);
	/* soft: >= 0.90 at 1 h of the mean 14 % conflicts with target 3
	 * (docs/validation.md); hard: still falling from 1 h to 3 h */
	s += 0.1 * hinge((0.90 - f->int14_cap_1h) / 0.01);
	s += hinge((0.004 - (f->int14_cap_1h - f->int14_cap_3h)) / 0.002);
	/* standing (the head-holding muscles' drive): < 3.5 % in 30 min, M_F + M_S < 0.09 in 4 h */
	s += hinge(((1 - f->stand_cap_30min) - 0.035) / 0.005);
	s += hinge((f->stand_mf_max_4h - 0.09) / 0.005);
	return s;
}

/* The slow pool's recovery rate is set, not fitted: one hour, the middle
 * of the second time scale the literature measures (peripheral recovery
 * incomplete for >= 20-30 min, Carroll et al. 2017; about 2 h after 1-2 h
 * of exercise, Davies & White 1982).  Fitted, it runs to whichever bound
 * the endurance targets prefer, none of which measures it. */
#define DAY_RS (1.0 / 3600)
#define NX 6 /* ln u_half, p, ln u_f, q, ln Fs, s */

struct fit_ctx {
	struct sim_fatigue_params p;
	double stand_load;
	long evals;
};

static void fit_apply(struct sim_fatigue_params *p, const double *x)
{
	p->u_half = exp(x[0]);
	p->p = x[1];
	p->u_f = exp(x[2]);
	p->q = x[3];
	p->Fs = exp(x[4]);
	p->Rs = DAY_RS;
	p->s = x[5];
}

static double fit_obj(unsigned n, const double *x, double *grad, void *data)
{
	(void)n;
	(void)grad;
	struct fit_ctx *c = data;
	struct sim_fatigue_params p = c->p;
	fit_apply(&p, x);
	struct sim_fatigue_day_figs f;
	char e[SIM_ERR_LEN];
	c->evals++;
	if (sim_fatigue_day_figures(&p, c->stand_load, &f, e) != 0)
		return 1e30;
	double s = sim_fatigue_day_score(&f);
	return isfinite(s) ? s : 1e30;
}

int sim_fatigue_day_fit(struct sim_fatigue_params *p, double stand_load, int max_evals, double *score, char *err)
{
	if (p->model != SIM_FATIGUE_MODEL_DAY)
		return sim_error(err, SIM_EINVAL, "model: the fit is of 3cc-day's constants");
	int rc = sim_fatigue_params_check(p, err);
	if (rc != 0)
		return rc;
	struct fit_ctx c = {*p, stand_load, 0};
	c.p.floor = 0; /* the bench has no control floor */
	/* starts: the caller's, then three fixed ones across the bounds; the
	 * best local optimum wins (the targets' hinges make several basins) */
	static const double starts[3][NX] = {{-3.4, 8, -2.8, 1.6, -7.0, 3.5},
					     {-5.1, 17, -2.25, 2.3, -8.0, 2.8},
					     {-4.2, 4.5, -2.3, 2.5, -6.0, 4.5}};
	const double lb[NX] = {log(0.005), 1, log(1e-3), 0.5, log(1e-8), 1};
	const double ub[NX] = {log(0.3), 20, log(0.3), 10, log(1e-1), 6};
	const double dx[NX] = {0.3, 1.0, 0.5, 1.0, 0.7, 0.5};
	double bestx[NX] = {0}, best = HUGE_VAL;
	for (int s = 0; s < 4; s++) {
		double x[NX] = {log(p->u_half), p->p, log(p->u_f), p->q, log(p->Fs > 0 ? p->Fs : 1e-6), p->s};
		if (s > 0)
			memcpy(x, starts[s - 1], sizeof x);
		for (int i = 0; i < NX; i++)
			x[i] = fmin(fmax(x[i], lb[i]), ub[i]);
		nlopt_opt o = nlopt_create(NLOPT_LN_SBPLX, NX);
		if (o == NULL)
			return sim_error(err, SIM_ENOMEM, "fit: out of memory");
		nlopt_set_lower_bounds(o, lb);
		nlopt_set_upper_bounds(o, ub);
		nlopt_set_min_objective(o, fit_obj, &c);
		nlopt_set_maxeval(o, max_evals > 0 ? max_evals : 600);
		nlopt_set_xtol_rel(o, 1e-4);
		nlopt_set_initial_step(o, dx);
		double v = HUGE_VAL;
		nlopt_result r = nlopt_optimize(o, x, &v);
		nlopt_destroy(o);
		if (r < 0 && r != NLOPT_ROUNDOFF_LIMITED)
			return sim_error(err, SIM_ENUMERIC, "fit: NLopt failed (%d)", (int)r);
		if (v < best) {
			best = v;
			memcpy(bestx, x, sizeof x);
		}
	}
	double *x = bestx;
	fit_apply(p, x);
	if (score)
		*score = best;
	return 0;
}
