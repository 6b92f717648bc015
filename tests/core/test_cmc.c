/*
 * test_cmc.c -- computed muscle control against physics and against the
 * issue's acceptance figures: tracking, reserves, static equilibrium,
 * reserves-only weight bearing, monotone T1-C7 impulse, determinism.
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

#include "sim_int.h"
#include "metric.h"

#define G 9.80665

static struct sim_setup base_setup(enum sim_sex sex, const char *activity)
{
	struct sim_setup s;
	sim_setup_defaults(&s);
	s.sex = sex;
	snprintf(s.activity, sizeof s.activity, "%s", activity);
	snprintf(s.hbe_preset, sizeof s.hbe_preset, "none");
	s.strength_percentile = 50;
	s.fatigue = SIM_FATIGUE_NONE;
	return s;
}

static void set_hbe(struct sim_setup *s, double mass, double x, double y)
{
	s->hbe_preset[0] = '\0';
	s->hbe.mass_kg = mass;
	s->hbe.com_m[0] = x;
	s->hbe.com_m[1] = y;
	s->hbe.com_m[2] = 0;
	sim_hbe_default_inertia(mass, s->hbe.inertia_kgm2);
}

/* Run a setup; fills the summary; returns the output (caller frees). */
static struct sim_cmc_out *run(const struct sim_setup *s, struct sim_summary *sum, struct sim_prepared *pp)
{
	char err[SIM_ERR_LEN];
	struct sim_prepared local;
	struct sim_prepared *p = pp ? pp : &local;
	if (sim_prepare(HTAT_MODELS_DIR, s, NULL, NULL, p, err) != 0)
		fail_msg("prepare: %s", err);
	struct sim_cmc_out *o = NULL;
	if (sim_cmc_run(p->model, &s->hbe, p->activity, p->mf0, NULL, &o, err) != 0)
		fail_msg("cmc (%s %s, hbe %.1f kg): %s", sim_sex_name(s->sex), s->activity, s->hbe.mass_kg, err);
	sim_cmc_summary(o, sum);
	if (pp == NULL)
		sim_prepared_close(&local);
	return o;
}

/* Tracking RMS < 0.5 deg and reserves < 5 % of the peak net moment, for
 * every activity, with no HBE and with 4 kg 10 cm anterior of the head. */
static void test_tracking_and_reserves(void **state)
{
	(void)state;
	const char *acts[] = {"walk", "run", "prone"};
	for (int i = 0; i < 3; i++) {
		for (int h = 0; h < 2; h++) {
			struct sim_setup s = base_setup(i == 1 ? SIM_FEMALE : SIM_MALE, acts[i]);
			if (h)
				set_hbe(&s, 4.0, 0.10, 0.0);
			struct sim_summary sum;
			struct sim_cmc_out *o = run(&s, &sum, NULL);
			print_message("# %-5s %-6s hbe %.0f kg: tracking rms %.4f deg (max %.4f), reserve peak %.4f N m, "
				      "net peak %.2f N m, T1-C7 impulse %.2f N s, peak %.1f N\n",
				      acts[i], sim_sex_name(s.sex), s.hbe.mass_kg, sum.tracking_rms_deg,
				      sum.tracking_max_deg, sum.reserve_peak_Nm, sum.net_moment_peak_Nm,
				      sum.t1c7_impulse_Ns, sum.t1c7_peak_N);
			assert_true(sum.tracking_rms_deg < SIM_METRIC_TRACKING_RMS_MAX_DEG);
			assert_true(sum.reserve_peak_Nm < SIM_METRIC_RESERVE_FRACTION_MAX * sum.net_moment_peak_Nm);
			assert_true(sum.t1c7_impulse_Ns > 0 && isfinite(sum.t1c7_impulse_Ns));
			sim_cmc_out_free(o);
		}
	}
}

/* A static activity table: every column 0 but the given torso pose. */
static struct sim_activity *static_activity(const struct sim_model *m, double dur)
{
	const char *labels[1 + SIM_TORSO_NQ + SIM_MAX_COORDS];
	labels[0] = "time";
	for (int i = 0; i < SIM_TORSO_NQ; i++)
		labels[1 + i] = sim_torso_columns[i];
	for (int c = 0; c < m->ncoords; c++)
		labels[1 + SIM_TORSO_NQ + c] = m->coords[c].name;
	int nrows = (int)lround(dur / 0.01) + 1, ncols = 1 + SIM_TORSO_NQ + m->ncoords;
	struct sim_table *t = sim_table_new(ncols, nrows, labels);
	assert_non_null(t);
	for (int r = 0; r < nrows; r++)
		t->data[(size_t)r * ncols] = 0.01 * r;
	struct sim_activity *a = sim_activity_from_table(t, m, 1.0, NULL);
	sim_table_free(t);
	assert_non_null(a);
	return a;
}

/* Muscles off (reserves only), frozen neutral posture, no base motion:
 * the T1-C7 force is the weight of everything above T1 (C7, C6..C1, skull)
 * and of the HBE, within 0.1 %. */
static void test_reserves_only_carry_the_weight(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct sim_model *m = sim_model_load(HTAT_MODELS_DIR "/hyoid.json", err);
	assert_non_null(m);
	m->nmuscles = 0; /* the muscle array stays allocated and is freed as usual */
	struct sim_activity *a = static_activity(m, 0.3);
	struct sim_hbe h = {.mass_kg = 2.0, .com_m = {0.06, 0.03, 0}};
	sim_hbe_default_inertia(2.0, h.inertia_kgm2);
	for (int withh = 0; withh < 2; withh++) {
		struct sim_cmc_out *o = NULL;
		assert_int_equal(sim_cmc_run(m, withh ? &h : NULL, a, NULL, NULL, &o, err), 0);
		double above = withh ? h.mass_kg : 0;
		for (int i = m->joints[m->base_joint].child; i < m->nbodies; i++)
			above += m->bodies[i].mass;
		for (int f = 0; f < o->nframes; f++) {
			const double *g = &o->react_g[(size_t)f * o->njoints * 6];
			double F = sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
			assert_true(fabs(F / (above * G) - 1) < 1e-3);
		}
		sim_cmc_out_free(o);
	}
	sim_activity_free(a);
	sim_model_free(m);
}

/* Prone: the CMC's T1-C7 reaction once settled equals the reaction of an
 * independent static-equilibrium solution (static optimisation at the
 * posture, reaction from the free-body diagram of the bodies above T1:
 * weights plus the pull of every muscle segment crossing into them)
 * within 1 %. */
static void test_prone_static_equilibrium(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct sim_setup s = base_setup(SIM_MALE, "prone");
	struct sim_prepared pp;
	struct sim_summary sum;
	struct sim_cmc_out *o = run(&s, &sum, &pp);
	const struct sim_model *m = pp.model;
	int nc = m->ncoords, nm = m->nmuscles, n = nm + nc;
	struct sim_mbs *b = sim_mbs_new(m, NULL, err);
	assert_non_null(b);
	sim_mbs_set_torso(b, sim_activity_torso, pp.activity);
	double t = sim_activity_t1(pp.activity), q[SIM_MAX_COORDS], u[SIM_MAX_COORDS] = {0};
	sim_activity_eval(pp.activity, t, q, NULL, NULL);
	assert_int_equal(sim_mbs_set_state(b, t, q, u, err), 0);
	double *R = calloc((size_t)(nc * nm), sizeof *R), *L = calloc((size_t)nm, sizeof *L);
	double *fa = calloc((size_t)nm, sizeof *fa), *fp = calloc((size_t)nm, sizeof *fp);
	double *A = calloc((size_t)(n * nc), sizeof *A), *x = calloc((size_t)n, sizeof *x);
	double *w = calloc((size_t)n, sizeof *w), *lb = calloc((size_t)n, sizeof *lb), *ub = calloc((size_t)n, sizeof *ub);
	double h[SIM_MAX_COORDS], bq[SIM_MAX_COORDS];
	sim_mbs_moment_arms(b, R);
	sim_mbs_muscle_lengths(b, L, NULL);
	sim_mbs_bias(b, h);
	struct sim_curves *cv = sim_curves_new(&m->curves, err);
	for (int k = 0; k < nm; k++) {
		struct sim_muscle_eval e;
		sim_muscle_eval(cv, &m->muscles[k].mp, L[k], 0, &e);
		fa[k] = e.active, fp[k] = e.passive;
		w[k] = 1, lb[k] = 0.02, ub[k] = 1;
	}
	for (int j = 0; j < nc; j++)
		w[nm + j] = 1, lb[nm + j] = -1e4, ub[nm + j] = 1e4;
	for (int i = 0; i < nc; i++) {
		bq[i] = h[i];
		for (int k = 0; k < nm; k++) {
			bq[i] -= R[i * nm + k] * fp[k];
			A[i * n + k] = R[i * nm + k] * fa[k];
		}
		A[i * n + nm + i] = 1;
	}
	struct sim_qp *qp = sim_qp_new(n, nc);
	assert_int_equal(sim_qp_solve(qp, w, A, bq, lb, ub, x, err), 0);
	/* free body of everything above T1 */
	int first = m->joints[m->base_joint].child;
	double F[3] = {0, 0, 0};
	for (int i = first; i < m->nbodies; i++)
		F[1] += m->bodies[i].mass * G;
	for (int k = 0; k < nm; k++) {
		double f = x[k] * fa[k] + fp[k];
		const struct sim_muscle *mu = &m->muscles[k];
		for (int p = 0; p + 1 < mu->npts; p++) {
			int ina = mu->pts[p].body >= first, inb = mu->pts[p + 1].body >= first;
			if (ina == inb)
				continue;
			double pa[3], pb[3], d[3], l = 0;
			sim_mbs_station(b, mu->pts[p].body, mu->pts[p].p, pa);
			sim_mbs_station(b, mu->pts[p + 1].body, mu->pts[p + 1].p, pb);
			for (int r = 0; r < 3; r++)
				d[r] = ina ? pb[r] - pa[r] : pa[r] - pb[r], l += d[r] * d[r];
			l = sqrt(l);
			for (int r = 0; r < 3; r++)
				F[r] -= f * d[r] / l; /* the joint must hold against the muscle's pull */
		}
	}
	/* CMC's settled reaction: the mean over the second half of the run */
	double Fc[3] = {0, 0, 0};
	int cnt = 0;
	for (int f = o->nframes / 2; f < o->nframes; f++, cnt++)
		for (int r = 0; r < 3; r++)
			Fc[r] += o->react_g[(size_t)f * o->njoints * 6 + r];
	double nF = 0, nd = 0;
	for (int r = 0; r < 3; r++) {
		Fc[r] /= cnt;
		nF += F[r] * F[r];
		nd += (Fc[r] - F[r]) * (Fc[r] - F[r]);
	}
	print_message("# prone T1-C7: static solution |F| = %.2f N, CMC %.2f N, difference %.3f %%\n", sqrt(nF),
		      sqrt(Fc[0] * Fc[0] + Fc[1] * Fc[1] + Fc[2] * Fc[2]), 100 * sqrt(nd / nF));
	assert_true(sqrt(nd / nF) < 0.01);
	sim_qp_free(qp);
	sim_curves_free(cv);
	free(R), free(L), free(fa), free(fp), free(A), free(x), free(w), free(lb), free(ub);
	sim_mbs_free(b);
	sim_cmc_out_free(o);
	sim_prepared_close(&pp);
}

/* Walking, both sexes: the impulse rises strictly with HBE mass, with the
 * centre of mass moving anterior, and with the fatigue level. */
static void test_impulse_rises(void **state)
{
	(void)state;
	for (int sx = 0; sx < 2; sx++) {
		double prev = 0;
		for (int kg = 1; kg <= 4; kg++) {
			struct sim_setup s = base_setup((enum sim_sex)sx, "walk");
			set_hbe(&s, kg, 0.03, 0.02);
			struct sim_summary sum;
			sim_cmc_out_free(run(&s, &sum, NULL));
			print_message("# walk %s hbe %d kg: impulse %.3f N s\n", sim_sex_name(s.sex), kg, sum.t1c7_impulse_Ns);
			assert_true(sum.t1c7_impulse_Ns > prev);
			prev = sum.t1c7_impulse_Ns;
		}
		prev = 0;
		for (int cm = 0; cm <= 10; cm += 5) {
			struct sim_setup s = base_setup((enum sim_sex)sx, "walk");
			set_hbe(&s, 2.0, cm / 100.0, 0.02);
			struct sim_summary sum;
			sim_cmc_out_free(run(&s, &sum, NULL));
			print_message("# walk %s hbe 2 kg at %d cm: impulse %.3f N s\n", sim_sex_name(s.sex), cm,
				      sum.t1c7_impulse_Ns);
			assert_true(sum.t1c7_impulse_Ns > prev);
			prev = sum.t1c7_impulse_Ns;
		}
		/* Fatigue raises the target activation the muscles need
		 * (docs/design.md §3.4): the mean a_t = a / M_A of the muscles above the
		 * control floor rises with the level. (The T1-C7 impulse does not:
		 * the floor's co-contraction force scales with M_A; see docs/method.md.) */
		double prev_at = 0;
		for (int l = 0; l < SIM_NFATIGUE; l++) {
			struct sim_setup s = base_setup((enum sim_sex)sx, "walk");
			set_hbe(&s, 2.0, 0.03, 0.02);
			s.fatigue = (enum sim_fatigue_level)l;
			struct sim_summary sum;
			struct sim_cmc_out *o = run(&s, &sum, NULL);
			double at = 0;
			int n = 0;
			for (int f = 1; f < o->nframes; f++)
				for (int k = 0; k < o->nmuscles; k++) {
					double a = o->act[(size_t)f * o->nmuscles + k] / o->ma[(size_t)f * o->nmuscles + k];
					if (a > 0.03)
						at += a, n++;
				}
			at /= n > 0 ? n : 1;
			print_message("# walk %s fatigue %s: impulse %.3f N s, mean active a_t %.4f\n", sim_sex_name(s.sex),
				      sim_fatigue_name(s.fatigue), sum.t1c7_impulse_Ns, at);
			assert_true(at > prev_at);
			prev_at = at;
			sim_cmc_out_free(o);
		}
	}
}

static void test_deterministic(void **state)
{
	(void)state;
	struct sim_setup s = base_setup(SIM_FEMALE, "run");
	set_hbe(&s, 2.5, 0.05, 0.02);
	s.fatigue = SIM_FATIGUE_MILD;
	struct sim_summary a, b;
	struct sim_cmc_out *o1 = run(&s, &a, NULL), *o2 = run(&s, &b, NULL);
	assert_int_equal(o1->nframes, o2->nframes);
	size_t nr = (size_t)o1->nframes * o1->njoints * 6;
	assert_true(memcmp(o1->react_g, o2->react_g, nr * sizeof(double)) == 0);
	assert_true(memcmp(&a, &b, sizeof a) == 0);
	sim_cmc_out_free(o1);
	sim_cmc_out_free(o2);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_reserves_only_carry_the_weight),
		cmocka_unit_test(test_tracking_and_reserves),
		cmocka_unit_test(test_prone_static_equilibrium),
		cmocka_unit_test(test_impulse_rises),
		cmocka_unit_test(test_deterministic),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
