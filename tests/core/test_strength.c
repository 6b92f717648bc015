/*
 * test_strength.c -- strength targets, percentiles and the fatigue-level
 * table, on the committed models (hyoid.json, subjects.json,
 * fatigue_levels.json); a state where GLPK's presolver was wrong.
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

struct fx {
	struct sim_strength_ctx *c[2];
	struct sim_subject subj[2];
};

static int setup(void **state)
{
	char err[SIM_ERR_LEN];
	struct fx *f = calloc(1, sizeof *f);
	struct sim_model *base = sim_model_load(HTAT_MODELS_DIR "/hyoid.json", err);
	struct sim_subject *s;
	int n;
	if (base == NULL || sim_subjects_load(HTAT_MODELS_DIR "/subjects.json", &s, &n, err) != 0) {
		fprintf(stderr, "%s\n", err);
		return -1;
	}
	for (int sx = 0; sx < 2; sx++) {
		const struct sim_subject *p = sim_subject_find(s, n, (enum sim_sex)sx);
		if (p == NULL)
			return -1;
		f->subj[sx] = *p;
		struct sim_model *m = sim_subject_scale(base, p->stature_m, p->mass_kg, err);
		f->c[sx] = m ? sim_strength_new(m, err) : NULL;
		sim_model_free(m);
		if (f->c[sx] == NULL) {
			fprintf(stderr, "%s\n", err);
			return -1;
		}
	}
	free(s);
	sim_model_free(base);
	*state = f;
	return 0;
}

static int teardown(void **state)
{
	struct fx *f = *state;
	sim_strength_free(f->c[0]);
	sim_strength_free(f->c[1]);
	free(f);
	return 0;
}

static double rel(double a, double b) { return fabs(a / b - 1); }

/* The committed subjects' scale factors give the four published targets. */
static void test_fifty_percentile_targets(void **state)
{
	struct fx *f = *state;
	static const double want[2][2] = {[SIM_FEMALE] = {21, 15}, [SIM_MALE] = {52, 20}};
	for (int sx = 0; sx < 2; sx++) {
		struct sim_strength s;
		assert_int_equal(sim_strength_eval(f->c[sx], f->subj[sx].extensor_scale, f->subj[sx].flexor_scale, 1,
						   1, &s, NULL),
				 0);
		assert_true(rel(s.extension_Nm, want[sx][0]) < 1e-5); /* 0.001 % */
		assert_true(rel(s.flexion_Nm, want[sx][1]) < 1e-5);
		assert_true(fabs(sim_strength_target((enum sim_sex)sx, SIM_EXTENSION, 50) - want[sx][0]) < 1e-12);
		assert_true(fabs(sim_strength_target((enum sim_sex)sx, SIM_FLEXION, 50) - want[sx][1]) < 1e-12);
	}
}

static void test_percentile_targets_and_order(void **state)
{
	struct fx *f = *state;
	/* z(0.95) = 1.6448536; male extension P95 = 52 (1 + z 11/51) */
	assert_true(fabs(sim_strength_target(SIM_MALE, SIM_EXTENSION, 95) - 52 * (1 + 1.6448536269514722 * 11.0 / 51.0)) <
		    1e-9);
	assert_true(fabs(sim_strength_target(SIM_FEMALE, SIM_FLEXION, 5) - 15 * (1 - 1.6448536269514722 * 20.0 / 73.8)) <
		    1e-9);
	static const double pct[] = {5, 25, 50, 75, 95};
	for (int sx = 0; sx < 2; sx++) {
		double prev_e = 0, prev_f = 0, prev_se = 0, prev_sf = 0;
		for (size_t i = 0; i < sizeof pct / sizeof pct[0]; i++) {
			enum sim_sex sex = (enum sim_sex)sx;
			double te = sim_strength_target(sex, SIM_EXTENSION, pct[i]);
			double tf = sim_strength_target(sex, SIM_FLEXION, pct[i]);
			struct sim_strength s;
			assert_int_equal(sim_strength_fit(f->c[sx], te, tf, 1, 1, 1e-9, &s, NULL), 0);
			assert_true(rel(s.extension_Nm, te) < 1e-4); /* 0.01 % */
			assert_true(rel(s.flexion_Nm, tf) < 1e-4);
			assert_true(s.extension_Nm > prev_e && s.flexion_Nm > prev_f);
			assert_true(s.extensor_scale > prev_se && s.flexor_scale > prev_sf);
			prev_e = s.extension_Nm, prev_f = s.flexion_Nm;
			prev_se = s.extensor_scale, prev_sf = s.flexor_scale;
		}
	}
}

/* Evaluating strength at the committed table's initial M_F gives 83, 67 and
 * 50 % of baseline within 0.5 % (points of percentage of baseline). */
static void test_fatigue_table_reproduces_levels(void **state)
{
	struct fx *f = *state;
	char err[SIM_ERR_LEN];
	for (int sx = 0; sx < 2; sx++) {
		struct sim_fatigue_table t;
		assert_int_equal(sim_fatigue_table_load(HTAT_MODELS_DIR "/fatigue_levels.json", (enum sim_sex)sx, &t, err),
				 0);
		struct sim_strength b, s;
		double se = f->subj[sx].extensor_scale, sf = f->subj[sx].flexor_scale;
		sim_strength_eval(f->c[sx], se, sf, 1, 1, &b, NULL);
		assert_true(t.extensor.f[SIM_FATIGUE_NONE] == 0 && t.flexor.f[SIM_FATIGUE_NONE] == 0);
		for (int l = 1; l < SIM_NFATIGUE; l++) {
			double want = sim_fatigue_strength_fraction[l];
			assert_int_equal(sim_strength_eval(f->c[sx], se, sf, 1 - t.extensor.f[l], 1 - t.flexor.f[l], &s,
							   NULL),
					 0);
			assert_true(fabs(s.extension_Nm / b.extension_Nm - want) < 0.005);
			assert_true(fabs(s.flexion_Nm / b.flexion_Nm - want) < 0.005);
			assert_true(t.extensor.f[l] > t.extensor.f[l - 1] && t.flexor.f[l] > t.flexor.f[l - 1]);
		}
		/* the committed table is what the derivation gives now */
		struct sim_fatigue_table d;
		assert_int_equal(sim_fatigue_table_derive(f->c[sx], se, sf, &d, NULL), 0);
		for (int l = 0; l < SIM_NFATIGUE; l++) {
			assert_true(fabs(d.extensor.f[l] - t.extensor.f[l]) < 1e-6);
			assert_true(fabs(d.flexor.f[l] - t.flexor.f[l]) < 1e-6);
		}
		assert_true(d.extensor.r2 > 0.99 && d.flexor.r2 > 0.99);
	}
}

static void test_strength_scales_and_fatigue_monotone(void **state)
{
	struct fx *f = *state;
	struct sim_strength a, b;
	/* more extensor force, more extension strength; none is lost by fatigue
	 * of the other group beyond what co-contraction needs */
	sim_strength_eval(f->c[SIM_MALE], 1.0, 1.0, 1, 1, &a, NULL);
	sim_strength_eval(f->c[SIM_MALE], 1.2, 1.0, 1, 1, &b, NULL);
	assert_true(b.extension_Nm > a.extension_Nm);
	sim_strength_eval(f->c[SIM_MALE], 1.0, 1.0, 0.5, 1, &b, NULL);
	assert_true(b.extension_Nm < a.extension_Nm && b.extension_Nm > 0.3 * a.extension_Nm);
	sim_strength_eval(f->c[SIM_MALE], 1.0, 1.0, 1, 0.5, &b, NULL);
	assert_true(b.flexion_Nm < a.flexion_Nm);
	char err[SIM_ERR_LEN];
	assert_int_equal(sim_strength_eval(f->c[SIM_MALE], -1, 1, 1, 1, &b, err), SIM_EINVAL);
	assert_int_equal(sim_strength_eval(f->c[SIM_MALE], 1, 1, 1.5, 1, &b, err), SIM_EINVAL);
	assert_non_null(strstr(err, "M_A"));
}

static void test_fatigue_names(void **state)
{
	(void)state;
	enum sim_fatigue_level l;
	assert_int_equal(sim_fatigue_parse("moderate", &l), 0);
	assert_int_equal(l, SIM_FATIGUE_MODERATE);
	assert_string_equal(sim_fatigue_name(SIM_FATIGUE_SEVERE), "severe");
	assert_int_equal(sim_fatigue_parse("extreme", &l), SIM_EINVAL);
}

/* Each muscle's capacity 1 - M_F in a female 50th's 4 h walking mission
 * with ach-pvs14 at t = 6909 s, where GLPK's presolver called the LP
 * infeasible (strength 0.086 of fresh at the rows either side). */
static const double mission_cap_6909[] = {
	0.98968265524749155, 0.45135370922764639, 0.26898395765971572, 0.41604117368073024, 0.26326000440614161,
	0.90933225491202507, 0.90301998251931703, 0.98968265544352363, 0.98968265544352363, 0.98968265544352363,
	0.98968265544352363, 0.58925118680589417, 0.26845302881578037, 0.44246137355762927, 0.28435972476652505,
	0.96337002163740115, 0.96232165533658254, 0.98968265544352363, 0.98968265544352363, 0.98968265544352363,
	0.98968265544352363, 0.98968265544352363, 0.98968265544352363, 0.98968265544352363, 0.98968265544352363,
	0.98968265544352363, 0.98968265544352363, 0.98968265544352363, 0.78499995568186076, 0.18024422095640846,
	0.8085687473698574, 0.25161695751959157, 0.90768104431324304, 0.2760539525507949, 0.98968265544352363,
	0.98968265544352363, 0.98968265544262934, 0.69786212319227281, 0.98968265544352363, 0.7395200206292829,
	0.16164403890731704, 0.13120035968056432, 0.36875879033771075, 0.75567275825219993, 0.10589764287601378,
	0.1019374004016198, 0.098914590617934728, 0.094521244144404326, 0.12520163842536225, 0.11580487827419916,
	0.19443867175161444, 0.18090269381044033, 0.092082192267373686, 0.090516073157299259, 0.095465578678759488,
	0.095359349045784247, 0.092967265375184405, 0.08967789569690332, 0.21650826371462606, 0.17950242189466126,
	0.20905144304330159, 0.18826744656096273, 0.24536035364823905, 0.22052527294194313, 0.98842983003394203,
	0.99176640989572362, 0.99176640989572362, 0.99176640989572362, 0.98948822199240571, 0.99176640989572362,
	0.93735172105848019, 0.97662458727821555
};

/* A feasible LP that the presolver calls infeasible is solved: the
 * strength there (the mission's model: sim_prepare's, Fmax scaled) lies
 * between the mission's neighbouring rows'. */
static void test_presolver_false_infeasible(void **state)
{
	(void)state;
	assert_int_equal(sizeof mission_cap_6909 / sizeof mission_cap_6909[0], 72);
	char err[SIM_ERR_LEN];
	struct sim_setup su;
	memset(&su, 0, sizeof su);
	su.sex = SIM_FEMALE;
	snprintf(su.activity, sizeof su.activity, "walk");
	su.strength_percentile = 50;
	su.fatigue = SIM_FATIGUE_NONE;
	struct sim_prepared pp;
	if (sim_prepare(HTAT_MODELS_DIR, &su, NULL, NULL, &pp, err) != 0)
		fail_msg("prepare: %s", err);
	assert_int_equal(pp.model->nmuscles, 72);
	struct sim_strength_ctx *c = sim_strength_new(pp.model, err);
	assert_non_null(c);
	double one[72];
	for (int k = 0; k < 72; k++)
		one[k] = 1;
	struct sim_strength fresh, s;
	assert_int_equal(sim_strength_eval_muscles(c, 1, 1, one, &fresh, err), 0);
	if (sim_strength_eval_muscles(c, 1, 1, mission_cap_6909, &s, err) != 0)
		fail_msg("%s", err);
	double fe = s.extension_Nm / fresh.extension_Nm, ff = s.flexion_Nm / fresh.flexion_Nm;
	printf("# the mission's state at 6909 s: extension %.4f, flexion %.4f of fresh\n", fe, ff);
	assert_true(fe > 0.080 && fe < 0.092); /* rows at 6875 and 6948 s: 0.0876, 0.0843 */
	assert_true(ff > 0.36 && ff < 0.38);   /* 0.3750, 0.3676 */
	/* muscles with nothing left cannot hold the neutral posture: strength
	 * 0 in both directions, not an error (a mission runs on) */
	double none[72] = {0};
	struct sim_strength z = {1, 1, 0, 0};
	assert_int_equal(sim_strength_eval_muscles(c, 1, 1, none, &z, err), 0);
	assert_true(z.extension_Nm == 0 && z.flexion_Nm == 0);
	sim_strength_free(c);
	sim_prepared_close(&pp);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_fifty_percentile_targets),
		cmocka_unit_test(test_percentile_targets_and_order),
		cmocka_unit_test(test_fatigue_table_reproduces_levels),
		cmocka_unit_test(test_strength_scales_and_fatigue_monotone),
		cmocka_unit_test(test_fatigue_names),
		cmocka_unit_test(test_presolver_false_infeasible),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
