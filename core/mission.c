/*
 * mission.c -- missions: hours of activity with the fatigue of every muscle
 * carried through, by a multi-rate scheme (docs/design.md §3.2).
 *
 * The fatigue states change on a scale of minutes (1/F = 150-280 s, 1/R =
 * 1150-2900 s), a cycle of activity lasts about a second, so simulating
 * every cycle with CMC is wasteful.  A macro step:
 *   1. one CMC cycle of the segment's activity from the current fatigue
 *      state (cmc takes M_F; it starts each cycle with M_A = 1 - M_F,
 *      M_R = 0: the resting pool of a working muscle is F a M_A / L_D <=
 *      0.0007 and refills within 1/L_D = 0.1 s, so dropping it moves no
 *      M_F and changes M_A by less than 0.001 -- the approximation is the
 *      same in the every-cycle reference, which carries M_F the same way);
 *   2. each muscle's cycle-averaged fatigue drive: the mean activation
 *      abar = <M_A a_t> (the fatigue flux F a) and the mean recovery rate
 *      rebar = <R_e(a_t)> over the cycle's frames (trapezoids), R_e taken
 *      from fatigue.c's own blend (sim_fatigue_deriv), so that what counts
 *      as rest is decided in one place;
 *   3. every muscle's (M_A, M_F) advanced over the macro step with that
 *      drive held, in closed form (sim_mission_advance);
 *   4. the step: whole cycles, as many as keep every muscle's change of
 *      M_F within dmf_max (0.02; the closed form gives the step at which a
 *      muscle reaches it), at most step_max_s (120 s), ending at the
 *      segment's end.
 * The drive is held as a mean activation, not a mean target activation:
 * CMC raises a fatiguing muscle's a_t so that M_A a_t (its force share)
 * stays nearly constant, so the activation is the slowly varying quantity.
 *
 * Rest is rest: a muscle at CMC's control floor (a_t = 0.02) counts as
 * resting -- fatigue.c's blend gives it R_e = r R (the full rest recovery)
 * at and below the floor and blends to R by twice the floor.  Its 2 %
 * activation is real force in CMC (it pulls M_A 0.02 Fmax on the joints)
 * and stays a fatigue flux, so a muscle held at the floor settles at
 * M_F = F 0.02 / (r R) = 0.0083 (extensors) and 0.0104 (flexors) and
 * recovers toward it from any higher M_F: it never fatigues beyond ~1 %.
 *
 * Strength over time: extension and flexion strength about T1-C7 at every
 * macro step, with each muscle's capacity M_A + M_R = 1 - M_F as its
 * available fraction (a maximal test recruits the resting units within
 * 1/L_D = 0.1 s; the fatigue levels' M_A = 1 - f is the same quantity), as
 * a fraction of the fresh strength (M_F = 0).  Effort: effort.c's, the
 * fidelity issue's definition -- the cycle's peak of the T1-C7 moment the
 * load demands (gravity and inertia of everything above T1-C7, with the
 * segment's HBE; sim_effort_demand_peaks) over that strength
 * (sim_effort_fraction), per direction.
 *
 * sim_mission_run: the plan checked (plan_check), the state set up
 * (setup_state), each segment run (run_segment: its first cycle, its macro
 * steps -- macro_step: predictor, the cycle at the step's end, corrector,
 * the row -- and its closing row), the summary (summarise).
 */
#include "sim_int.h"
#include "mission.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const double sim_mission_level_fraction[SIM_MISSION_NLEVELS] = {0.83, 0.67, 0.50};

void sim_mission_opts_default(struct sim_mission_opts *o)
{
	memset(o, 0, sizeof *o);
	sim_cmc_opts_default(&o->cmc);
	o->dmf_max = 0.02;
	o->err_max = 0.001;
	o->step_max_s = 120;
}

void sim_mission_result_free(struct sim_mission_result *r)
{
	if (r == NULL)
		return;
	free(r->rows);
	sim_cmc_out_free(r->last_cycle);
	free(r->ma);
	free(r->mf);
	free(r);
}

/* dM_F/dt = F abar - rebar M_F, dM_A/dt = L_D (1 - M_A - M_F) - F abar:
 * M_F relaxes to M_F* = F abar / rebar with rate rebar; M_A follows with
 * the fast rate L_D. */
void sim_mission_advance(double F, double LD, double abar, double rebar, double dt, double *ma, double *mf)
{
	double fa = F * abar;
	double mf0 = *mf, ma0 = *ma;
	double mfs = fa / rebar;
	double er = exp(-rebar * dt), el = exp(-LD * dt);
	double mf1 = mfs + (mf0 - mfs) * er;
	/* particular solution c + d e^{-rebar t}, homogeneous e^{-LD t} */
	double c = 1 - mfs - fa / LD;
	double d = fabs(LD - rebar) > 1e-12 ? -LD * (mf0 - mfs) / (LD - rebar) : 0;
	double ma1 = c + d * er + (ma0 - c - d) * el;
	mf1 = fmin(fmax(mf1, 0), 1);
	ma1 = fmin(fmax(ma1, 0), 1 - mf1);
	*ma = ma1;
	*mf = mf1;
}

struct mstate {
	const struct sim_model *m;
	const struct sim_mission_opts *o;
	struct sim_fatigue_params fat[2];
	struct sim_strength_ctx *sc; /* made once, reused at every row */
	double *ma, *mf, *cap, *abar, *rebar, *abar1, *rebar1, *ma0s, *mf0s;
	double *ms, *ms0s, *mft; /* 3cc-day's slow pool M_S, at the step's start; M_F + M_S for CMC */
	double *sbar, *sbar1;    /* 3cc-day: the cycle means of the slow drive M_A u^s, at the step's ends */
	double fresh_e, fresh_f;
	double total, t, cum, h; /* mission time in all, now, impulse so far, next step's bound */
	struct sim_mission_result *res;
	int cap_rows;
};

static int add_row(struct mstate *s, const struct sim_mission_row *r, char *err)
{
	struct sim_mission_result *res = s->res;
	if (res->nrows == s->cap_rows) {
		int nc = s->cap_rows ? 2 * s->cap_rows : 64;
		struct sim_mission_row *nr = realloc(res->rows, (size_t)nc * sizeof *nr);
		if (nr == NULL)
			return sim_error(err, SIM_ENOMEM, "mission: out of memory");
		res->rows = nr;
		s->cap_rows = nc;
	}
	res->rows[res->nrows++] = *r;
	return 0;
}

/* The drive of the cycle o: each muscle's trapezoid means over the frames
 * (the frame value for a single-frame cycle) of a, of R_e(a_t) and of
 * the slow drive M_A u^s (3cc-day). */
static void cycle_drive(const struct mstate *s, const struct sim_cmc_out *o, double *abar, double *rebar,
			double *sbar)
{
	const struct sim_model *m = s->m;
	const int nm = m->nmuscles, nf = o->nframes;
	const double T = o->t[nf - 1] - o->t[0];
	for (int k = 0; k < nm; k++) {
		const struct sim_fatigue_params *fp = &s->fat[m->muscles[k].group];
		double sa = 0, sr = 0, ss = 0, pa = 0, pr = 0, ps = 0;
		for (int i = 0; i < nf; i++) {
			double a = o->act[(size_t)i * nm + k], ma = o->ma[(size_t)i * nm + k];
			double at = ma > 1e-12 ? a / ma : 0;
			/* 3cc-day: the flux is F M_A times the drive of a_t (the part
			 * above the floor); 3cc-table1's drive is a = M_A a_t itself */
			if (fp->model == SIM_FATIGUE_MODEL_DAY)
				a = ma * sim_fatigue_drive(fp, at);
			double dma, dmf;
			sim_fatigue_deriv(fp, 0, 1, at, &dma, &dmf); /* dM_F = -R_e at M_F = 1, a = 0 */
			double re = -dmf, sd = ma * sim_fatigue_slow_drive(fp, at);
			if (i > 0) {
				double dt = o->t[i] - o->t[i - 1];
				sa += 0.5 * dt * (a + pa);
				sr += 0.5 * dt * (re + pr);
				ss += 0.5 * dt * (sd + ps);
			}
			pa = a, pr = re, ps = sd;
		}
		abar[k] = T > 0 ? sa / T : pa;
		rebar[k] = T > 0 ? sr / T : pr;
		sbar[k] = T > 0 ? ss / T : ps;
	}
}

/* One CMC cycle at the current state (s->mf): the row's cycle figures and
 * the T1-C7 moment the load demands (effort.c), the drive (abar, rebar),
 * and the cycle's output (caller frees).  The row's strength and effort
 * are strength_row's, once the state of the row is final. */
static int cycle(struct mstate *s, const struct sim_mission_segment *seg, double t, struct sim_mission_row *row,
		 int at_end, struct sim_cmc_out **outp, char *err)
{
	char e2[SIM_ERR_LEN];
	struct sim_cmc_out *o = NULL;
	/* 3cc-day: CMC starts from M_F + M_S unavailable; over one cycle the
	 * slow pool (1/Rs of an hour) is held */
	const double *mf = s->mf;
	if (s->fat[0].model == SIM_FATIGUE_MODEL_DAY || s->fat[1].model == SIM_FATIGUE_MODEL_DAY) {
		for (int k = 0; k < s->m->nmuscles; k++)
			s->mft[k] = fmin(s->mf[k] + s->ms[k], 1 - 1e-9);
		mf = s->mft;
	}
	int rc = sim_cmc_run(s->m, seg->hbe, seg->activity, mf, &s->o->cmc, &o, e2);
	if (rc != 0)
		return sim_error(err, rc, "mission at t = %.0f s (%s): %s", t, sim_activity_name(seg->activity), e2);
	s->res->cmc_cycles++;
	struct sim_summary sum;
	sim_cmc_summary(o, &sum);
	row->cycle_s = o->t[o->nframes - 1] - o->t[0];
	row->t1c7_impulse_per_cycle_Ns = sum.t1c7_impulse_Ns;
	row->t1c7_peak_N = sum.t1c7_peak_N;
	row->t1c7_mean_N = sum.t1c7_mean_N;
	row->t1c7_impulse_per_min_Ns = 60 * sum.t1c7_mean_N;
	if (at_end)
		cycle_drive(s, o, s->abar1, s->rebar1, s->sbar1);
	else
		cycle_drive(s, o, s->abar, s->rebar, s->sbar);
	rc = sim_effort_demand_peaks(s->m, seg->hbe, seg->activity, o, &row->extension_demand_peak_Nm,
				     &row->flexion_demand_peak_Nm, e2);
	if (rc != 0) {
		sim_cmc_out_free(o);
		return sim_error(err, rc, "mission at t = %.0f s: %s", t, e2);
	}
	*outp = o;
	return 0;
}

/* The row's strength and effort at the current state (s->mf). */
static int strength_row(struct mstate *s, double t, struct sim_mission_row *row, char *err)
{
	const struct sim_model *m = s->m;
	int nm = m->nmuscles, rc;
	char e2[SIM_ERR_LEN];
	for (int k = 0; k < nm; k++)
		s->cap[k] = fmin(fmax(1 - s->mf[k] - s->ms[k], 0), 1);
	struct sim_strength st;
	if ((rc = sim_strength_eval_muscles(s->sc, 1, 1, s->cap, &st, e2)) != 0)
		return sim_error(err, rc, "mission at t = %.0f s: %s", t, e2);
	row->extension_strength_Nm = st.extension_Nm;
	row->flexion_strength_Nm = st.flexion_Nm;
	row->extension_strength_fraction = st.extension_Nm / s->fresh_e;
	row->flexion_strength_fraction = st.flexion_Nm / s->fresh_f;
	row->extension_effort_peak = sim_effort_fraction(row->extension_demand_peak_Nm, st.extension_Nm);
	row->flexion_effort_peak = sim_effort_fraction(row->flexion_demand_peak_Nm, st.flexion_Nm);
	row->mf_extensor_max = row->mf_flexor_max = 0;
	for (int k = 0; k < nm; k++) {
		if (m->muscles[k].group == SIM_GROUP_EXTENSOR)
			row->mf_extensor_max = fmax(row->mf_extensor_max, s->mf[k] + s->ms[k]);
		else
			row->mf_flexor_max = fmax(row->mf_flexor_max, s->mf[k] + s->ms[k]);
	}
	return 0;
}

/* The longest step (s) over which no muscle's M_F changes by more than
 * dmf_max under the drive just computed. */
static double step_limit(const struct mstate *s)
{
	double lim = HUGE_VAL;
	for (int k = 0; k < s->m->nmuscles; k++) {
		const struct sim_fatigue_params *fp = &s->fat[s->m->muscles[k].group];
		double gap = fabs(fp->F * s->abar[k] / s->rebar[k] - s->mf0s[k]);
		if (gap > s->o->dmf_max)
			lim = fmin(lim, -log1p(-s->o->dmf_max / gap) / s->rebar[k]);
		if (fp->model == SIM_FATIGUE_MODEL_DAY) {
			gap = fabs(fp->Fs * s->sbar[k] / fp->Rs - s->ms0s[k]);
			if (gap > s->o->dmf_max)
				lim = fmin(lim, -log1p(-s->o->dmf_max / gap) / fp->Rs);
		}
	}
	return lim;
}

/* The state's per-muscle vectors, for allocating and freeing them. */
#define STATE_NVEC 14
static void state_vectors(struct mstate *s, double **v[STATE_NVEC])
{
	double **w[STATE_NVEC] = {&s->ma,    &s->mf,   &s->cap,  &s->abar, &s->rebar, &s->abar1,
				  &s->rebar1, &s->ma0s, &s->mf0s, &s->ms,   &s->ms0s,  &s->mft, &s->sbar, &s->sbar1};
	memcpy(v, w, sizeof w);
}

static int setup_state(struct mstate *s, const struct sim_model *m, const double *mf0, char *err)
{
	int nm = m->nmuscles;
	/* the run's fatigue model (CMC's); a fatigue level's M_F starts in the
	 * fast pool (a level is a strength, not a history), M_S = 0 */
	s->fat[SIM_GROUP_FLEXOR] = s->o->cmc.fatigue[SIM_GROUP_FLEXOR];
	s->fat[SIM_GROUP_EXTENSOR] = s->o->cmc.fatigue[SIM_GROUP_EXTENSOR];
	for (int g = 0; g < 2; g++) {
		int rc = sim_fatigue_params_check(&s->fat[g], err);
		if (rc != 0)
			return rc;
	}
	double **v[STATE_NVEC];
	state_vectors(s, v);
	for (int i = 0; i < STATE_NVEC; i++)
		if ((*v[i] = calloc((size_t)nm, sizeof(double))) == NULL)
			return sim_error(err, SIM_ENOMEM, "mission: out of memory");
	if ((s->res = calloc(1, sizeof *s->res)) == NULL)
		return sim_error(err, SIM_ENOMEM, "mission: out of memory");
	for (int k = 0; k < nm; k++) {
		double f = mf0 ? mf0[k] : 0;
		if (!(f >= 0 && f < 1))
			return sim_error(err, SIM_EINVAL, "mission: initial M_F of %s must be in [0, 1)", m->muscles[k].name);
		s->mf[k] = f;
		s->ma[k] = 1 - f;
	}
	if ((s->sc = sim_strength_new(m, err)) == NULL)
		return SIM_EINVAL;
	for (int k = 0; k < nm; k++)
		s->cap[k] = 1;
	struct sim_strength st;
	int rc = sim_strength_eval_muscles(s->sc, 1, 1, s->cap, &st, err);
	if (rc != 0)
		return rc;
	if (!(st.extension_Nm > 0 && st.flexion_Nm > 0))
		return sim_error(err, SIM_ENUMERIC, "mission: the model has no fresh strength");
	s->fresh_e = st.extension_Nm;
	s->fresh_f = st.flexion_Nm;
	return 0;
}

static void state_free(struct mstate *s)
{
	double **v[STATE_NVEC];
	state_vectors(s, v);
	for (int i = 0; i < STATE_NVEC; i++)
		free(*v[i]);
	sim_strength_free(s->sc);
	sim_mission_result_free(s->res);
}

/* Level crossings of the weaker direction, interpolated between rows. */
static void summarise(struct mstate *s)
{
	struct sim_mission_result *r = s->res;
	for (int l = 0; l < SIM_MISSION_NLEVELS; l++)
		r->time_to_level_s[l] = NAN;
	r->effort_peak = 0;
	r->effort_peak_time_s = 0;
	double prev = 0, prevt = 0;
	for (int i = 0; i < r->nrows; i++) {
		const struct sim_mission_row *w = &r->rows[i];
		double f = fmin(w->extension_strength_fraction, w->flexion_strength_fraction);
		for (int l = 0; l < SIM_MISSION_NLEVELS; l++) {
			double lv = sim_mission_level_fraction[l];
			if (!isnan(r->time_to_level_s[l]) || f > lv)
				continue;
			r->time_to_level_s[l] =
			    i == 0 || prev == f ? w->time_s : prevt + (w->time_s - prevt) * (prev - lv) / (prev - f);
		}
		double e = fmax(w->extension_effort_peak, w->flexion_effort_peak);
		if (e > r->effort_peak) {
			r->effort_peak = e;
			r->effort_peak_time_s = w->time_s;
		}
		prev = f, prevt = w->time_s;
	}
	const struct sim_mission_row *last = &r->rows[r->nrows - 1];
	r->duration_s = last->time_s;
	r->t1c7_impulse_Ns = last->cumulative_t1c7_impulse_Ns;
	r->final_extension_strength_fraction = last->extension_strength_fraction;
	r->final_flexion_strength_fraction = last->flexion_strength_fraction;
	r->fresh_extension_Nm = s->fresh_e;
	r->fresh_flexion_Nm = s->fresh_f;
	r->nmuscles = s->m->nmuscles;
}

/* The plan: the segments and options checked, the mission's time in all. */
static int plan_check(const struct sim_mission_segment *segs, int nsegs, const struct sim_mission_opts *opts,
		      double *total, char *err)
{
	if (nsegs < 1 || nsegs > SIM_MISSION_MAX_SEGMENTS)
		return sim_error(err, SIM_EINVAL, "mission.segments: expected 1 to %d segments, got %d",
				 SIM_MISSION_MAX_SEGMENTS, nsegs);
	*total = 0;
	for (int i = 0; i < nsegs; i++) {
		if (segs[i].activity == NULL)
			return sim_error(err, SIM_EINVAL, "mission.segments[%d].activity: missing", i);
		if (!(isfinite(segs[i].duration_s) && segs[i].duration_s > 0))
			return sim_error(err, SIM_EINVAL, "mission.segments[%d].duration_s: expected a duration > 0 s", i);
		*total += segs[i].duration_s;
	}
	if (!(*total <= SIM_MISSION_MAX_S))
		return sim_error(err, SIM_EINVAL, "mission.segments: %g s in all, more than 24 h", *total);
	if (!(opts->dmf_max > 0 && opts->step_max_s > 0))
		return sim_error(err, SIM_EINVAL, "mission: dmf_max and step_max_s must be > 0");
	return 0;
}

/* The slow pool over dt under the mean slow drive sbar (<M_A u^s>):
 * M_S -> Fs sbar / Rs at rate Rs (exact). */
static void slow_advance(const struct sim_fatigue_params *fp, double sbar, double dt, double *ms)
{
	double mss = fp->Fs * sbar / fp->Rs;
	*ms = fmin(fmax(mss + (*ms - mss) * exp(-fp->Rs * dt), 0), 1);
}

/* The reference's step: CMC's own state after the cycle o, or after the
 * part of it the segment has left. */
static double step_every_cycle(struct mstate *s, const struct sim_cmc_out *o, double left, double T)
{
	const int nm = s->m->nmuscles, nf = o->nframes;
	int i = nf - 1;
	if (left < T) {
		i = (int)lround(left / (o->t[1] - o->t[0]));
		i = i < 0 ? 0 : i > nf - 1 ? nf - 1 : i;
	}
	memcpy(s->ma, &o->ma[(size_t)i * nm], sizeof(double) * (size_t)nm);
	memcpy(s->mf, &o->mf[(size_t)i * nm], sizeof(double) * (size_t)nm);
	double dt = left < T || T <= 0 ? left : T;
	/* 3cc-day: CMC carried M_F + M_S; the slow pool moves by the cycle's drive */
	for (int k = 0; k < nm; k++) {
		const struct sim_fatigue_params *fp = &s->fat[s->m->muscles[k].group];
		if (fp->model != SIM_FATIGUE_MODEL_DAY)
			continue;
		double f = s->mf[k] - s->ms0s[k];
		s->mf[k] = f > 0 ? f : 0;
		slow_advance(fp, s->sbar[k], dt, &s->ms[k]);
		s->ma[k] = fmin(s->ma[k], fmax(0, 1 - s->mf[k] - s->ms[k]));
	}
	return dt;
}

/* The multi-rate step's length (whole cycles within the bounds, no sliver
 * at the segment's end) and its predictor: the drive at its start held. */
static double step_predict(struct mstate *s, double left, double T)
{
	double lim = fmin(step_limit(s), s->o->step_max_s), dt;
	if (s->h > 0)
		lim = fmin(lim, s->h);
	if (T > 0) {
		double n = floor(lim / T);
		dt = (n < 1 ? 1 : n) * T;
	} else {
		dt = lim;
	}
	if (dt > left || left - dt < 0.5 * (T > 0 ? T : 0))
		dt = left;
	for (int k = 0; k < s->m->nmuscles; k++) {
		const struct sim_fatigue_params *fp = &s->fat[s->m->muscles[k].group];
		sim_mission_advance(fp->F, fp->LD, s->abar[k], s->rebar[k], dt, &s->ma[k], &s->mf[k]);
		if (fp->model == SIM_FATIGUE_MODEL_DAY) {
			s->ms[k] = s->ms0s[k];
			slow_advance(fp, s->sbar[k], dt, &s->ms[k]);
			s->ma[k] = fmin(s->ma[k], fmax(0, 1 - s->mf[k] - s->ms[k]));
		}
	}
	return dt;
}

/* The corrector: the step redone with the mean of the two drives
 * (trapezoid); the next step's bound from the difference (the predictor's
 * error, second order in the step). */
static void step_correct(struct mstate *s, double dt)
{
	double e = 0;
	for (int k = 0; k < s->m->nmuscles; k++) {
		const struct sim_fatigue_params *fp = &s->fat[s->m->muscles[k].group];
		double ma = s->ma0s[k], mf = s->mf0s[k];
		sim_mission_advance(fp->F, fp->LD, 0.5 * (s->abar[k] + s->abar1[k]), 0.5 * (s->rebar[k] + s->rebar1[k]),
				    dt, &ma, &mf);
		e = fmax(e, fabs(mf - s->mf[k]));
		s->ma[k] = ma, s->mf[k] = mf;
		if (fp->model == SIM_FATIGUE_MODEL_DAY) {
			double ms = s->ms0s[k];
			slow_advance(fp, 0.5 * (s->sbar[k] + s->sbar1[k]), dt, &ms);
			e = fmax(e, fabs(ms - s->ms[k]));
			s->ms[k] = ms;
			s->ma[k] = fmin(s->ma[k], fmax(0, 1 - s->mf[k] - s->ms[k]));
		}
	}
	double grow = e > 0 ? 0.9 * sqrt(s->o->err_max / e) : 2;
	s->h = dt * fmin(fmax(grow, 0.5), 2);
}

/* One macro step of segment g from s->t: *row (the state at s->t and its
 * cycle *o) is stored with its step, and becomes the state at the step's
 * end with the cycle there (*o replaced). */
static int macro_step(struct mstate *s, const struct sim_mission_segment *seg, int g, double end,
		      struct sim_mission_row *row, struct sim_cmc_out **o, char *err)
{
	const int nm = s->m->nmuscles, every = s->o->every_cycle;
	const double left = end - s->t, T = row->cycle_s;
	memcpy(s->ma0s, s->ma, sizeof(double) * (size_t)nm);
	memcpy(s->mf0s, s->mf, sizeof(double) * (size_t)nm);
	memcpy(s->ms0s, s->ms, sizeof(double) * (size_t)nm);
	double dt = every ? step_every_cycle(s, *o, left, T) : step_predict(s, left, T);
	sim_cmc_out_free(*o);
	*o = NULL;
	row->step_s = dt;
	int rc = add_row(s, row, err);
	if (rc != 0)
		return rc;
	double mean0 = row->t1c7_mean_N;
	memset(row, 0, sizeof *row);
	if ((rc = cycle(s, seg, s->t + dt, row, 1, o, err)) != 0)
		return rc;
	if (!every)
		step_correct(s, dt);
	if ((rc = strength_row(s, s->t + dt, row, err)) != 0)
		return rc;
	memcpy(s->abar, s->abar1, sizeof(double) * (size_t)nm);
	memcpy(s->rebar, s->rebar1, sizeof(double) * (size_t)nm);
	memcpy(s->sbar, s->sbar1, sizeof(double) * (size_t)nm);
	s->cum += every ? mean0 * dt : 0.5 * (mean0 + row->t1c7_mean_N) * dt;
	s->t += dt;
	row->time_s = s->t;
	row->segment = g;
	row->cumulative_t1c7_impulse_Ns = s->cum;
	if (s->o->progress && s->o->progress(fmin(s->t / s->total, 1), s->o->progress_ud))
		return sim_error(err, SIM_EINVAL, "stopped");
	return 0;
}

/* Segment g: its first cycle, its macro steps, and its closing row (its
 * last cycle, a step of 0); the mission's last cycle is kept (the state at
 * the end). */
static int run_segment(struct mstate *s, const struct sim_mission_segment *seg, int g, int last, char *err)
{
	const double end = s->t + seg->duration_s;
	struct sim_cmc_out *o = NULL;
	struct sim_mission_row row;
	memset(&row, 0, sizeof row);
	int rc = cycle(s, seg, s->t, &row, 0, &o, err);
	if (rc == 0)
		rc = strength_row(s, s->t, &row, err);
	row.time_s = s->t;
	row.segment = g;
	row.cumulative_t1c7_impulse_Ns = s->cum;
	s->h = 0; /* the first step of a segment from dmf_max alone */
	while (rc == 0 && end - s->t > 1e-9)
		rc = macro_step(s, seg, g, end, &row, &o, err);
	if (rc == 0) {
		row.step_s = 0;
		rc = add_row(s, &row, err);
	}
	if (rc == 0 && last) {
		s->res->last_cycle = o;
		sim_cmc_summary(o, &s->res->last_summary);
	} else {
		sim_cmc_out_free(o);
	}
	s->t = end;
	return rc;
}

int sim_mission_run(const struct sim_model *m, const struct sim_mission_segment *segs, int nsegs, const double *mf0,
		    const struct sim_mission_opts *opts, struct sim_mission_result **out, char *err)
{
	struct sim_mission_opts od;
	if (opts == NULL) {
		sim_mission_opts_default(&od);
		opts = &od;
	}
	*out = NULL;
	struct mstate s;
	memset(&s, 0, sizeof s);
	s.m = m;
	s.o = opts;
	int rc = plan_check(segs, nsegs, opts, &s.total, err);
	if (rc == 0)
		rc = setup_state(&s, m, mf0, err);
	for (int g = 0; rc == 0 && g < nsegs; g++)
		rc = run_segment(&s, &segs[g], g, g == nsegs - 1, err);
	if (rc == 0) {
		summarise(&s);
		s.res->ma = s.ma;
		s.res->mf = s.mf;
		s.ma = s.mf = NULL;
		*out = s.res;
		s.res = NULL;
	}
	state_free(&s);
	return rc;
}

/* Segment i's activity file into path: a built-in one's in md/activities,
 * a custom one's NAME.sto in custom_dir.  0, or SIM_EINVAL naming the field. */
static int segment_file(const char *md, const char *custom_dir, const struct sim_setup_segment *g, int i,
			char *path, size_t n, char *field, char *err)
{
	const char *name = sim_custom_activity_name(g->activity);
	if (name == NULL) {
		snprintf(path, n, "%s/activities/%s.sto", md, g->activity);
		return 0;
	}
	if (custom_dir == NULL) {
		snprintf(field, SIM_NAME_LEN, "mission.segments[%d].activity", i);
		return sim_error(err, SIM_EINVAL, "%s: a custom activity needs its file %s.sto (beside the setup file)",
				 field, name);
	}
	snprintf(path, n, "%s/%s.sto", custom_dir, name);
	return 0;
}

/* The version check of segment i's file: its content hash must be the
 * segment's activity_version when it has one. */
static int segment_version(const struct sim_setup_segment *g, int i, const char *path, char *field, char *err)
{
	if (g->activity_version[0] == '\0')
		return 0;
	char ver[17];
	snprintf(ver, sizeof ver, "%016llx", sim_hash_file(path, SIM_HASH64_INIT));
	if (strcmp(ver, g->activity_version) == 0)
		return 0;
	snprintf(field, SIM_NAME_LEN, "mission.segments[%d].activity_version", i);
	return sim_error(err, SIM_EINVAL, "%s: %s is version %s, the setup names %s", field, path, ver,
			 g->activity_version);
}

int sim_mission_plan_open(const char *md, const char *custom_dir, const struct sim_setup *s,
			  const struct sim_prepared *pp, struct sim_mission_plan *out, char *field, char *err)
{
	char path[4096], e2[SIM_ERR_LEN], f2[SIM_NAME_LEN];
	memset(out, 0, sizeof *out);
	if (field == NULL)
		field = f2;
	field[0] = '\0';
	out->version = pp->version;
	if (s->nsegments < 1 || s->nsegments > SIM_SETUP_MAX_SEGMENTS) {
		snprintf(field, SIM_NAME_LEN, "mission.segments");
		return sim_error(err, SIM_EINVAL, "mission.segments: expected 1 to %d segments", SIM_SETUP_MAX_SEGMENTS);
	}
	for (int i = 0; i < s->nsegments; i++) {
		const struct sim_setup_segment *g = &s->segments[i];
		int rc = segment_file(md, custom_dir, g, i, path, sizeof path, field, err);
		if (rc == 0) {
			out->acts[i] = sim_activity_load(path, pp->model, pp->model->stature_m, e2);
			if (out->acts[i] == NULL) {
				snprintf(field, SIM_NAME_LEN, "mission.segments[%d].activity", i);
				rc = sim_error(err, SIM_EINVAL, "%s: %s", field, e2);
			}
		}
		if (rc == 0)
			rc = segment_version(g, i, path, field, err);
		if (rc != 0) {
			sim_activity_free(out->acts[i]);
			out->acts[i] = NULL;
			sim_mission_plan_close(out);
			return rc;
		}
		out->version = sim_hash_file(path, out->version);
		out->segs[i].activity = out->acts[i];
		out->segs[i].hbe = g->has_hbe ? &g->hbe : &s->hbe;
		out->segs[i].duration_s = g->duration_s;
		out->nsegs = i + 1;
	}
	return 0;
}

void sim_mission_plan_close(struct sim_mission_plan *p)
{
	for (int i = 0; i < p->nsegs; i++)
		sim_activity_free(p->acts[i]);
	p->nsegs = 0;
}

void sim_mission_summary(const struct sim_mission_result *r, struct sim_summary *sum)
{
	sum->mission_duration_s = r->duration_s;
	sum->mission_t1c7_impulse_Ns = r->t1c7_impulse_Ns;
	sum->final_extension_strength_fraction = r->final_extension_strength_fraction;
	sum->final_flexion_strength_fraction = r->final_flexion_strength_fraction;
	sum->time_to_mild_s = r->time_to_level_s[0];
	sum->time_to_moderate_s = r->time_to_level_s[1];
	sum->time_to_severe_s = r->time_to_level_s[2];
	sum->mission_effort_peak = r->effort_peak;
	sum->mission_effort_peak_time_s = r->effort_peak_time_s;
}
