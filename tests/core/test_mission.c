/*
 * test_mission.c -- missions (core/mission.c): the macro step's closed
 * form, rest at CMC's floor (in closed form and in CMC's `stand` after a
 * walk), a mission's effort against a run's (effort.c), the multi-rate
 * scheme against simulating every cycle, and a 2-hour walk with the base
 * HBE followed by 30 minutes of `stand` without it.
 *
 * The multi-rate check runs MISSION_CHECK_S seconds of walking (default
 * 120 s, whole cycles) here; bench/bench_mission.c runs the full 10 minutes
 * with the same tolerances.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "sim_int.h"
#include "mission.h"

static struct sim_hbe base_hbe(void)
{
	char err[SIM_ERR_LEN], path[4096];
	struct sim_hbe_preset *p = NULL;
	int n = 0;
	snprintf(path, sizeof path, "%s/hbe.json", HTAT_MODELS_DIR);
	if (sim_hbe_presets_load(path, &p, &n, err) != 0)
		fail_msg("presets: %s", err);
	const struct sim_hbe_preset *f = sim_hbe_preset_find(p, n, "ach-pvs14");
	assert_non_null(f);
	struct sim_hbe h = f->hbe;
	free(p);
	return h;
}

static void prepare(enum sim_sex sex, const char *activity, struct sim_prepared *p)
{
	char err[SIM_ERR_LEN];
	struct sim_setup s;
	memset(&s, 0, sizeof s);
	s.sex = sex;
	snprintf(s.activity, sizeof s.activity, "%s", activity);
	s.strength_percentile = 50;
	s.fatigue = SIM_FATIGUE_NONE;
	if (sim_prepare(HTAT_MODELS_DIR, &s, NULL, NULL, p, err) != 0)
		fail_msg("prepare: %s", err);
}

static struct sim_activity *load_activity(const struct sim_model *m, const char *name)
{
	char err[SIM_ERR_LEN], path[4096];
	snprintf(path, sizeof path, "%s/activities/%s.sto", HTAT_MODELS_DIR, name);
	struct sim_activity *a = sim_activity_load(path, m, m->stature_m, err);
	if (a == NULL)
		fail_msg("%s: %s", name, err);
	return a;
}

/* The closed form against RK4 of the same held-drive system. */
static void test_advance_closed_form(void **state)
{
	(void)state;
	const double F = 0.003604, LD = 10, abar = 0.05, re = 0.000347;
	double ma = 0.8, mf = 0.15, dt = 97.3;
	double y[2] = {0.8, 0.15};
	int n = 200000;
	double h = dt / n;
	for (int i = 0; i < n; i++) {
		double k[4][2], z[2];
		for (int s = 0; s < 4; s++) {
			double c = s == 0 ? 0 : s == 3 ? 1 : 0.5;
			z[0] = y[0] + (s ? c * h * k[s - 1][0] : 0);
			z[1] = y[1] + (s ? c * h * k[s - 1][1] : 0);
			k[s][0] = LD * (1 - z[0] - z[1]) - F * abar;
			k[s][1] = F * abar - re * z[1];
		}
		y[0] += h / 6 * (k[0][0] + 2 * k[1][0] + 2 * k[2][0] + k[3][0]);
		y[1] += h / 6 * (k[0][1] + 2 * k[1][1] + 2 * k[2][1] + k[3][1]);
	}
	sim_mission_advance(F, LD, abar, re, dt, &ma, &mf);
	assert_true(fabs(ma - y[0]) < 1e-9);
	assert_true(fabs(mf - y[1]) < 1e-9);
	/* a long step reaches the steady state */
	sim_mission_advance(F, LD, abar, re, 1e6, &ma, &mf);
	assert_true(fabs(mf - F * abar / re) < 1e-9);
	assert_true(ma + mf <= 1 && ma >= 0);
}

/* Rest is rest: at CMC's floor (a_t = 0.02) the full rest recovery r R
 * applies, a fatigued muscle recovers, and a fresh one never passes
 * F 0.02 / (r R) (~1 %). */
static void test_floor_rests(void **state)
{
	(void)state;
	for (int g = 0; g < 2; g++) {
		struct sim_fatigue_params p;
		sim_fatigue_params_default((enum sim_group)g, &p);
		double dma, dmf;
		sim_fatigue_deriv(&p, 0, 1, 0.02, &dma, &dmf);
		assert_true(fabs(-dmf - p.r * p.R) < 1e-15);
		sim_fatigue_deriv(&p, 0, 1, 0.01, &dma, &dmf);
		assert_true(fabs(-dmf - p.r * p.R) < 1e-15);
		/* a fatigued muscle held at the floor recovers, monotonically */
		double ma = 0.7, mf = 0.3, last = mf;
		for (int i = 0; i < 60; i++) {
			sim_mission_advance(p.F, p.LD, 0.02 * ma, p.r * p.R, 30, &ma, &mf);
			assert_true(mf < last);
			last = mf;
		}
		assert_true(mf < 0.02);
		/* a fresh one stays below the floor's equilibrium */
		double bound = p.F * 0.02 / (p.r * p.R);
		assert_true(bound < 0.0105);
		ma = 1, mf = 0;
		for (int i = 0; i < 100; i++) {
			sim_mission_advance(p.F, p.LD, 0.02 * ma, p.r * p.R, 60, &ma, &mf);
			assert_true(mf <= bound + 1e-12);
		}
	}
}

static double wall_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double env_seconds(const char *name, double dflt)
{
	const char *v = getenv(name);
	return v && *v ? atof(v) : dflt;
}

/* A male 50th on the walk with the base HBE, and the real `stand`
 * activity without HBE (mass 0). */
struct walk_stand {
	struct sim_prepared p;
	struct sim_hbe hbe, none;
	struct sim_activity *stand;
	struct sim_mission_opts o;
};

static void walk_stand_open(struct walk_stand *w)
{
	prepare(SIM_MALE, "walk", &w->p);
	w->hbe = base_hbe();
	memset(&w->none, 0, sizeof w->none);
	w->stand = load_activity(w->p.model, "stand");
	sim_mission_opts_default(&w->o);
}

static void walk_stand_close(struct walk_stand *w)
{
	sim_activity_free(w->stand);
	sim_prepared_close(&w->p);
}

/* The largest target activation a_t = a / M_A of muscle k over the cycle. */
static double cycle_at_max(const struct sim_cmc_out *o, int k)
{
	double m = 0;
	for (int i = 0; i < o->nframes; i++) {
		size_t j = (size_t)i * o->nmuscles + k;
		m = fmax(m, o->ma[j] > 0 ? o->act[j] / o->ma[j] : 0);
	}
	return m;
}

/* Rest is rest, in CMC: after a fatiguing walk with the base HBE, 30
 * minutes of the real `stand` without HBE.  Every muscle CMC holds at its
 * control floor there recovers -- its M_F falls from what the walk left to
 * the floor's equilibrium F 0.02 M_A / (r R) <= 0.0105, never above it.
 * The muscles that hold the head up in this neutral stand work above the
 * floor (a_t 0.03-0.2: levator scapulae, semispinalis and splenius
 * cervicis, the suprahyoids, longus capitis); with HTAT Table 1's F / R
 * they fatigue toward F a / R (0.3-0.4) and the strength falls: printed,
 * not asserted (docs/method.md "Rest is rest"). */
static void test_stand_rests_after_walk(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	double t0 = wall_s();
	struct walk_stand ws;
	walk_stand_open(&ws);
	const struct sim_model *m = ws.p.model;
	struct sim_mission_segment walk = {ws.p.activity, &ws.hbe, env_seconds("MISSION_WALK_S", 600)};
	struct sim_mission_segment rest = {ws.stand, &ws.none, 1800};
	struct sim_mission_result *w = NULL, *r = NULL;
	if (sim_mission_run(m, &walk, 1, ws.p.mf0, &ws.o, &w, err) != 0)
		fail_msg("walk: %s", err);
	if (sim_mission_run(m, &rest, 1, w->mf, &ws.o, &r, err) != 0)
		fail_msg("stand: %s", err);
	int nfloor = 0, nrecovered = 0;
	printf("# %.0f s walk then 30 min stand without HBE; muscles above the floor in the stand (a_t, M_F):\n",
	       walk.duration_s);
	for (int k = 0; k < m->nmuscles; k++) {
		struct sim_fatigue_params fp;
		sim_fatigue_params_default(m->muscles[k].group, &fp);
		double at = cycle_at_max(r->last_cycle, k), eq = fp.F * fp.rest_at / (fp.r * fp.R);
		if (at > fp.rest_at * (1 + 1e-6)) {
			printf("#   %-20s a_t %.3f  M_F %.4f -> %.4f\n", m->muscles[k].name, at, w->mf[k], r->mf[k]);
			continue;
		}
		nfloor++;
		assert_true(r->mf[k] <= eq + 1e-9);
		if (w->mf[k] > eq + 1e-3) { /* the walk fatigued it: it recovered */
			assert_true(r->mf[k] < w->mf[k]);
			nrecovered++;
		}
	}
	const struct sim_mission_row *a = &r->rows[0], *b = &r->rows[r->nrows - 1];
	printf("# %d of %d muscles at the floor, %d of them fatigued by the walk and recovered; strength ext/flex "
	       "%.4f/%.4f -> %.4f/%.4f over the stand; %.1f s wall\n",
	       nfloor, m->nmuscles, nrecovered, a->extension_strength_fraction, a->flexion_strength_fraction,
	       b->extension_strength_fraction, b->flexion_strength_fraction, wall_s() - t0);
	assert_true(nfloor > m->nmuscles / 2);
	assert_true(nrecovered >= 10);
	sim_mission_result_free(w);
	sim_mission_result_free(r);
	walk_stand_close(&ws);
}

/* One effort computation: a mission's first row (a fresh walk with the
 * base HBE) has the effort a run's summary gives for the same cycle
 * (effort.c), and the demand's peak is that effort times the strength. */
static void test_effort_is_the_runs(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct walk_stand ws;
	walk_stand_open(&ws);
	const struct sim_model *m = ws.p.model;
	struct sim_cmc_out *o = NULL;
	if (sim_cmc_run(m, &ws.hbe, ws.p.activity, ws.p.mf0, &ws.o.cmc, &o, err) != 0)
		fail_msg("cmc: %s", err);
	struct sim_summary sum;
	memset(&sum, 0, sizeof sum);
	if (sim_effort_summary(m, &ws.hbe, ws.p.activity, o, &sum, err) != 0)
		fail_msg("effort: %s", err);
	double ext, flx;
	if (sim_effort_demand_peaks(m, &ws.hbe, ws.p.activity, o, &ext, &flx, err) != 0)
		fail_msg("demand: %s", err);
	assert_true(fabs(ext / sum.extension_strength_Nm - sum.extension_effort_peak) <= 1e-12);
	assert_true(fabs(flx / sum.flexion_strength_Nm - sum.flexion_effort_peak) <= 1e-12);
	struct sim_mission_segment seg = {ws.p.activity, &ws.hbe, o->t[o->nframes - 1] - o->t[0]};
	struct sim_mission_result *r = NULL;
	if (sim_mission_run(m, &seg, 1, ws.p.mf0, &ws.o, &r, err) != 0)
		fail_msg("mission: %s", err);
	printf("# walk with ach-pvs14, fresh: extension effort peak %.6f (run) vs %.6f (mission row 0); flexion %.6f vs "
	       "%.6f\n",
	       sum.extension_effort_peak, r->rows[0].extension_effort_peak, sum.flexion_effort_peak,
	       r->rows[0].flexion_effort_peak);
	assert_true(sum.extension_effort_peak > 0.05); /* the HBE's weight in front: extension */
	assert_true(fabs(r->rows[0].extension_effort_peak / sum.extension_effort_peak - 1) <= 1e-9);
	assert_true(fabs(r->rows[0].flexion_effort_peak - sum.flexion_effort_peak) <= 1e-9);
	assert_true(fabs(r->rows[0].extension_demand_peak_Nm - ext) <= 1e-12 * ext);
	sim_mission_result_free(r);
	sim_cmc_out_free(o);
	walk_stand_close(&ws);
}

/* Multi-rate against CMC of every cycle, carrying the state. */
static void test_multirate_matches_every_cycle(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	double t0 = wall_s();
	struct sim_prepared p;
	prepare(SIM_MALE, "walk", &p);
	struct sim_hbe hbe = base_hbe();
	double T = sim_activity_t1(p.activity) - sim_activity_t0(p.activity);
	double D = round(env_seconds("MISSION_CHECK_S", 120) / T) * T;
	struct sim_mission_segment seg = {p.activity, &hbe, D};
	struct sim_mission_opts o;
	sim_mission_opts_default(&o);
	struct sim_mission_result *mr = NULL, *ec = NULL;
	if (sim_mission_run(p.model, &seg, 1, p.mf0, &o, &mr, err) != 0)
		fail_msg("multi-rate: %s", err);
	o.every_cycle = 1;
	if (sim_mission_run(p.model, &seg, 1, p.mf0, &o, &ec, err) != 0)
		fail_msg("every cycle: %s", err);
	double dmf = 0, mfmax = 0;
	for (int k = 0; k < p.model->nmuscles; k++) {
		dmf = fmax(dmf, fabs(mr->mf[k] - ec->mf[k]));
		mfmax = fmax(mfmax, ec->mf[k]);
	}
	const struct sim_mission_row *a = &mr->rows[mr->nrows - 1], *b = &ec->rows[ec->nrows - 1];
	double di = fabs(a->t1c7_impulse_per_cycle_Ns / b->t1c7_impulse_per_cycle_Ns - 1);
	double dc = fabs(mr->t1c7_impulse_Ns / ec->t1c7_impulse_Ns - 1);
	printf("# multi-rate vs every cycle, %.1f s walk: %d vs %d rows (%ld vs %ld CMC cycles); max |dM_F| %.5f "
	       "(largest M_F %.4f); impulse per cycle at the end %.3f vs %.3f N s (%.4f %%); cumulative %.4f %%; "
	       "extension strength %.5f vs %.5f; %.1f s wall\n",
	       D, mr->nrows, ec->nrows, mr->cmc_cycles, ec->cmc_cycles, dmf, mfmax, a->t1c7_impulse_per_cycle_Ns,
	       b->t1c7_impulse_per_cycle_Ns, 100 * di, 100 * dc, mr->final_extension_strength_fraction,
	       ec->final_extension_strength_fraction, wall_s() - t0);
	assert_true(dmf <= 0.005);
	assert_true(di <= 0.005);
	assert_true(mfmax > 0.002); /* the walk fatigued something */
	assert_true(mr->cmc_cycles < ec->cmc_cycles / 3);
	sim_mission_result_free(mr);
	sim_mission_result_free(ec);
	sim_prepared_close(&p);
}

/* 2 h of walking with the base HBE: strength falls monotonically in both
 * directions; then 30 min of the real `stand` without HBE: the weaker
 * direction (extension) recovers, monotonically.  The cumulative impulse
 * is the integral of the timeline. */
static void test_two_hour_walk_then_rest(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	double t0 = wall_s();
	struct walk_stand ws;
	walk_stand_open(&ws);
	struct sim_prepared p = ws.p;
	struct sim_mission_segment segs[2] = {{p.activity, &ws.hbe, 7200}, {ws.stand, &ws.none, 1800}};
	struct sim_mission_result *r = NULL;
	if (sim_mission_run(p.model, segs, 2, p.mf0, &ws.o, &r, err) != 0)
		fail_msg("mission: %s", err);
	double integral = 0, prev_e = 2, prev_f = 2;
	int nwalk = 0, last_walk = -1;
	for (int i = 0; i < r->nrows; i++) {
		const struct sim_mission_row *w = &r->rows[i];
		if (i + 1 < r->nrows)
			integral += 0.5 * (w->t1c7_mean_N + r->rows[i + 1].t1c7_mean_N) * w->step_s;
		if (i + 1 < r->nrows)
			assert_true(fabs(r->rows[i + 1].time_s - w->time_s - w->step_s) < 1e-6);
		if (w->segment == 0) {
			assert_true(w->extension_strength_fraction <= prev_e + 1e-9);
			assert_true(w->flexion_strength_fraction <= prev_f + 1e-9);
			prev_e = w->extension_strength_fraction, prev_f = w->flexion_strength_fraction;
			nwalk++;
			last_walk = i;
		}
	}
	assert_true(fabs(integral - r->t1c7_impulse_Ns) <= 1e-9 * r->t1c7_impulse_Ns);
	assert_true(fabs(r->duration_s - 9000) < 1e-6);
	const struct sim_mission_row *w0 = &r->rows[0], *we = &r->rows[last_walk + 1], *end = &r->rows[r->nrows - 1];
	double fe = fmin(we->extension_strength_fraction, we->flexion_strength_fraction);
	double ff = fmin(end->extension_strength_fraction, end->flexion_strength_fraction);
	printf("# 2 h walk (ach-pvs14, male) then 30 min stand without HBE: %d rows (%d walking); strength ext/flex "
	       "%.3f/%.3f at 0, %.3f/%.3f at 2 h, %.3f/%.3f after the rest; extension effort %.3f -> %.3f; impulse "
	       "per min %.1f -> %.1f N s; total %.0f N s; %.1f s wall\n",
	       r->nrows, nwalk, w0->extension_strength_fraction, w0->flexion_strength_fraction,
	       we->extension_strength_fraction, we->flexion_strength_fraction, end->extension_strength_fraction,
	       end->flexion_strength_fraction, w0->extension_effort_peak, r->rows[last_walk].extension_effort_peak,
	       w0->t1c7_impulse_per_min_Ns, r->rows[last_walk].t1c7_impulse_per_min_Ns, r->t1c7_impulse_Ns, wall_s() - t0);
	assert_true(fe < 0.99);   /* the walk fatigued the neck */
	/* the stand recovers the weaker direction (extension), monotonically
	 * (below): its muscles that the walk fatigued most hold the head at
	 * low a_t and are above the stand's equilibrium F a / R_e.  The
	 * flexion strength falls in the stand (printed): the suprahyoids and
	 * longus capitis hold the neutral head there above CMC's floor and
	 * fatigue at R (test_stand_rests_after_walk, docs/method.md "Rest is rest") */
	assert_true(ff > fe);
	for (int i = last_walk + 2; i < r->nrows; i++) {
		double f = fmin(r->rows[i].extension_strength_fraction, r->rows[i].flexion_strength_fraction);
		double g = fmin(r->rows[i - 1].extension_strength_fraction, r->rows[i - 1].flexion_strength_fraction);
		assert_true(f >= g - 1e-9);
	}
	sim_mission_result_free(r);
	walk_stand_close(&ws);
}

static void test_bad_segments(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct sim_prepared p;
	prepare(SIM_FEMALE, "walk", &p);
	struct sim_mission_result *r = NULL;
	struct sim_mission_segment segs[3] = {{p.activity, NULL, 10}, {p.activity, NULL, 10}, {p.activity, NULL, -1}};
	assert_int_equal(sim_mission_run(p.model, segs, 3, NULL, NULL, &r, err), SIM_EINVAL);
	assert_non_null(strstr(err, "mission.segments[2].duration_s"));
	segs[2].duration_s = 90000;
	assert_int_equal(sim_mission_run(p.model, segs, 3, NULL, NULL, &r, err), SIM_EINVAL);
	assert_non_null(strstr(err, "24 h"));
	assert_int_equal(sim_mission_run(p.model, segs, 0, NULL, NULL, &r, err), SIM_EINVAL);
	assert_null(r);
	sim_prepared_close(&p);
}

/* A plan of a mission naming an uploaded activity: its file is
 * custom_dir/NAME.sto, loaded like a built-in one, of the segment's
 * version; a wrong version, a missing file or no custom_dir name the
 * segment's field. */
static void test_plan_custom(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN], field[SIM_NAME_LEN], dir[] = "/tmp/test_mission_XXXXXX", src[4096], dst[4200];
	assert_non_null(mkdtemp(dir));
	snprintf(src, sizeof src, "%s/activities/walk.sto", HTAT_MODELS_DIR);
	snprintf(dst, sizeof dst, "%s/w.sto", dir);
	FILE *in = fopen(src, "rb"), *out = fopen(dst, "wb");
	assert_true(in && out);
	char buf[65536];
	size_t k;
	while ((k = fread(buf, 1, sizeof buf, in)) > 0)
		assert_int_equal(fwrite(buf, 1, k, out), k);
	fclose(in);
	fclose(out);
	struct sim_prepared p;
	prepare(SIM_FEMALE, "walk", &p);
	struct sim_setup s;
	sim_setup_defaults(&s);
	s.nsegments = 2;
	snprintf(s.segments[0].activity, SIM_NAME_LEN, "custom:w");
	snprintf(s.segments[0].activity_version, 17, "%016llx", sim_hash_file(dst, SIM_HASH64_INIT));
	s.segments[0].duration_s = 10;
	snprintf(s.segments[1].activity, SIM_NAME_LEN, "stand");
	s.segments[1].duration_s = 10;
	struct sim_mission_plan plan;
	if (sim_mission_plan_open(HTAT_MODELS_DIR, dir, &s, &p, &plan, field, err) != 0)
		fail_msg("plan: %s", err);
	assert_int_equal(plan.nsegs, 2);
	/* the copy is the built-in walk: the same times and angles */
	assert_true(sim_activity_t0(plan.acts[0]) == sim_activity_t0(p.activity));
	assert_true(sim_activity_t1(plan.acts[0]) == sim_activity_t1(p.activity));
	sim_mission_plan_close(&plan);
	snprintf(s.segments[0].activity_version, 17, "0123456789abcdef");
	assert_int_equal(sim_mission_plan_open(HTAT_MODELS_DIR, dir, &s, &p, &plan, field, err), SIM_EINVAL);
	assert_string_equal(field, "mission.segments[0].activity_version");
	assert_non_null(strstr(err, "the setup names 0123456789abcdef"));
	assert_int_equal(sim_mission_plan_open(HTAT_MODELS_DIR, NULL, &s, &p, &plan, field, err), SIM_EINVAL);
	assert_string_equal(field, "mission.segments[0].activity");
	unlink(dst);
	s.segments[0].activity_version[0] = '\0';
	assert_int_equal(sim_mission_plan_open(HTAT_MODELS_DIR, dir, &s, &p, &plan, field, err), SIM_EINVAL);
	assert_string_equal(field, "mission.segments[0].activity");
	rmdir(dir);
	sim_prepared_close(&p);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_advance_closed_form),
		cmocka_unit_test(test_floor_rests),
		cmocka_unit_test(test_bad_segments),
		cmocka_unit_test(test_plan_custom),
		cmocka_unit_test(test_effort_is_the_runs),
		cmocka_unit_test(test_stand_rests_after_walk),
		cmocka_unit_test(test_multirate_matches_every_cycle),
		cmocka_unit_test(test_two_hour_walk_then_rest),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
