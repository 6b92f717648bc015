/*
 * test_hbe.c -- HBE checks, composition, weight moment, presets, subjects
 * and subject scaling.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "sim_int.h"

static void test_compose_is_exact(void **state)
{
	(void)state;
	struct sim_body head = {.name = "skull", .mass = 4.0, .com = {0.01, 0.06, 0.0},
				.inertia = {0.02, 0.01, 0.025, 0.001, 0, 0}};
	struct sim_hbe h = {.mass_kg = 2.0, .com_m = {0.06, 0.03, 0.0}, .inertia_kgm2 = {0.01, 0.012, 0.011, 0, 0, 0}};
	struct sim_body o;
	sim_hbe_compose(&head, &h, &o);
	assert_true(fabs(o.mass - 6.0) < 1e-15);
	/* COM: (4*0.01 + 2*0.07)/6, (4*0.06 + 2*0.09)/6 */
	assert_true(fabs(o.com[0] - 0.03) < 1e-15);
	assert_true(fabs(o.com[1] - 0.07) < 1e-15);
	/* head displaced (-0.02, -0.01), HBE (+0.04, +0.02) from the combined COM:
	 * Izz += 4*(4e-4 + 1e-4) + 2*(16e-4 + 4e-4) = 0.002 + 0.004
	 * Ixx += 4*1e-4 + 2*4e-4 = 0.0012;  Iyy += 4*4e-4 + 2*16e-4 = 0.0048
	 * Ixy += -(4*(-0.02)(-0.01) + 2*(0.04)(0.02)) = -(0.0008 + 0.0016) */
	assert_true(fabs(o.inertia[2] - (0.025 + 0.011 + 0.006)) < 1e-15);
	assert_true(fabs(o.inertia[0] - (0.02 + 0.01 + 0.0012)) < 1e-15);
	assert_true(fabs(o.inertia[1] - (0.01 + 0.012 + 0.0048)) < 1e-15);
	assert_true(fabs(o.inertia[3] - (0.001 - 0.0024)) < 1e-15);
	assert_true(fabs(o.inertia[4]) < 1e-15 && fabs(o.inertia[5]) < 1e-15);
}

static void test_default_inertia_and_validation(void **state)
{
	(void)state;
	double I[6];
	sim_hbe_default_inertia(2.0, I);
	assert_true(fabs(I[0] - 2.0 * 0.075 * 0.075) < 1e-15 && I[0] == I[1] && I[1] == I[2] && I[3] == 0);
	char err[SIM_ERR_LEN];
	struct sim_hbe h = {.mass_kg = 2.0, .com_m = {0.0, 0.0, 0.0}};
	memcpy(h.inertia_kgm2, I, sizeof I);
	assert_int_equal(sim_hbe_validate(&h, err), 0);
	h.mass_kg = -0.1;
	assert_int_equal(sim_hbe_validate(&h, err), SIM_EINVAL);
	assert_non_null(strstr(err, "hbe.mass_kg"));
	h.mass_kg = 2000; /* grams by mistake */
	assert_int_equal(sim_hbe_validate(&h, err), SIM_EINVAL);
	h.mass_kg = 2.0;
	h.com_m[1] = 5.0; /* centimetres by mistake */
	assert_int_equal(sim_hbe_validate(&h, err), SIM_EINVAL);
	assert_non_null(strstr(err, "hbe.com_m[1]"));
	h.com_m[1] = NAN;
	assert_int_equal(sim_hbe_validate(&h, err), SIM_EINVAL);
	h.com_m[1] = 0;
	h.inertia_kgm2[2] = 0.1; /* > Ixx + Iyy */
	assert_int_equal(sim_hbe_validate(&h, err), SIM_EINVAL);
	assert_non_null(strstr(err, "triangle"));
	h.inertia_kgm2[2] = -0.001;
	assert_int_equal(sim_hbe_validate(&h, err), SIM_EINVAL);
	assert_non_null(strstr(err, "hbe.inertia_kgm2[2]"));

	/* products of inertia: the principal moments are checked (issue 24) */
	const double bad[6] = {0.1, 0.1, 0.1, 0.06, 0, 0}; /* principal 0.16, 0.1, 0.04 */
	memcpy(h.inertia_kgm2, bad, sizeof bad);
	assert_int_equal(sim_hbe_validate(&h, err), SIM_EINVAL);
	if (strstr(err, "hbe.inertia_kgm2: the principal moments 0.16, 0.1, 0.04 violate the triangle") == NULL)
		fail_msg("[0.1,0.1,0.1,0.06,0,0]: %s", err);
	const double neg[6] = {0.01, 0.01, 0.01, 0.02, 0, 0}; /* principal 0.03, 0.01, -0.01 */
	memcpy(h.inertia_kgm2, neg, sizeof neg);
	assert_int_equal(sim_hbe_validate(&h, err), SIM_EINVAL);
	assert_non_null(
	    strstr(err, "hbe.inertia_kgm2: the products of inertia are too large: a principal moment is -0.01"));
	/* a good tensor with products: a rotated box (principal 0.02, 0.015, 0.01) */
	const double rot[6] = {0.0175, 0.0175, 0.01, 0.0025, 0, 0};
	memcpy(h.inertia_kgm2, rot, sizeof rot);
	assert_int_equal(sim_hbe_validate(&h, err), 0);
	const double all3[6] = {0.02, 0.018, 0.015, 0.001, -0.002, 0.0015};
	memcpy(h.inertia_kgm2, all3, sizeof all3);
	assert_int_equal(sim_hbe_validate(&h, err), 0);
	/* the closed form against the trace and the characteristic polynomial on random tensors */
	unsigned long s = 7;
	for (int it = 0; it < 10000; it++) {
		double J[6];
		for (int k = 0; k < 6; k++) {
			s = s * 6364136223846793005UL + 1442695040888963407UL;
			J[k] = ((double)(s >> 11) / 9007199254740992.0) * (k < 3 ? 0.05 : 0.02) - (k < 3 ? 0 : 0.01);
		}
		memcpy(h.inertia_kgm2, J, sizeof J);
		int rc = sim_hbe_validate(&h, err);
		/* good <=> every root of p(x) = x^3 - tr x^2 + m2 x - det (the principal moments) is in
		 * [0, tr/2]; for a real-rooted cubic: det, m2 >= 0 (roots >= 0) and p(tr/2) >= 0,
		 * m2 - tr^2/4 >= 0 (the coefficients of p(tr/2 - y) alternate: roots <= tr/2) */
		double tr = J[0] + J[1] + J[2];
		double m2 = J[0] * J[1] + J[1] * J[2] + J[0] * J[2] - J[3] * J[3] - J[4] * J[4] - J[5] * J[5];
		double det = J[0] * (J[1] * J[2] - J[5] * J[5]) - J[3] * (J[3] * J[2] - J[5] * J[4]) +
		             J[4] * (J[3] * J[5] - J[1] * J[4]);
		double x = tr / 2, px = x * x * x - tr * x * x + m2 * x - det, m2c = m2 - tr * tr / 4;
		if (fabs(det) < 1e-9 || fabs(px) < 1e-9 || fabs(m2) < 1e-7 || fabs(m2c) < 1e-7)
			continue; /* too near the boundary for either verdict */
		int good = det > 0 && m2 > 0 && px > 0 && m2c > 0;
		if ((rc == 0) != good)
			fail_msg("case %d: [%g %g %g %g %g %g]: validate %d, reference %d (%s)", it, J[0], J[1], J[2],
			         J[3], J[4], J[5], rc, good, rc ? err : "");
	}
}

static void test_weight_moment_about_c0c1(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct sim_model *m = sim_model_load(HTAT_MODELS_DIR "/hyoid.json", err);
	assert_non_null(m);
	const double *hc = m->bodies[m->head_body].com;
	/* An HBE of 1 kg placed so its COM is 10 cm anterior of C0-C1: 9.80665 N
	 * at 0.1 m = 98.0665 N cm, whatever its height. */
	struct sim_hbe h = {.mass_kg = 1.0, .com_m = {0.1 - hc[0], 0.02, -hc[2]}};
	sim_hbe_default_inertia(1.0, h.inertia_kgm2);
	assert_true(fabs(sim_hbe_weight_moment_Ncm(m, &h) - 98.0665) < 1e-9);
	/* straight above C0-C1: no moment */
	h.com_m[0] = -hc[0];
	assert_true(fabs(sim_hbe_weight_moment_Ncm(m, &h)) < 1e-9);
	/* lateral offset counts too: 3 cm right, 4 cm anterior -> 5 cm */
	h.mass_kg = 2.0;
	h.com_m[0] = 0.04 - hc[0];
	h.com_m[2] = 0.03 - hc[2];
	assert_true(fabs(sim_hbe_weight_moment_Ncm(m, &h) - 2 * 9.80665 * 5.0) < 1e-9);
	sim_model_free(m);
}

/* Every preset's totals are the composition of its listed components. */
static void test_presets_are_their_components(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct sim_hbe_preset *p = NULL;
	int n = 0;
	const char *path = HTAT_MODELS_DIR "/hbe.json";
	assert_int_equal(sim_hbe_presets_load(path, &p, &n, err), 0);
	assert_true(n >= 3);
	assert_non_null(sim_hbe_preset_find(p, n, "ach"));
	assert_non_null(sim_hbe_preset_find(p, n, "ach-pvs14"));
	assert_null(sim_hbe_preset_find(p, n, "no-such"));
	json_t *root = json_load_file(path, 0, NULL);
	json_t *arr = json_object_get(root, "presets");
	for (int i = 0; i < n; i++) {
		json_t *comps = json_object_get(json_array_get(arr, (size_t)i), "components");
		assert_true(json_array_size(comps) >= 1);
		/* Fold the components with sim_hbe_compose: a zero-mass "head" at the
		 * origin composed with each part in turn. */
		struct sim_body acc = {.mass = 0};
		for (size_t c = 0; c < json_array_size(comps); c++) {
			json_t *o = json_array_get(comps, c);
			struct sim_hbe part = {.mass_kg = json_number_value(json_object_get(o, "mass_kg"))};
			for (int k = 0; k < 3; k++)
				part.com_m[k] = json_number_value(json_array_get(json_object_get(o, "com_m"), (size_t)k)) -
						acc.com[k];
			for (int k = 0; k < 6; k++)
				part.inertia_kgm2[k] =
					json_number_value(json_array_get(json_object_get(o, "inertia_kgm2"), (size_t)k));
			struct sim_body next;
			sim_hbe_compose(&acc, &part, &next);
			acc = next;
		}
		assert_true(fabs(acc.mass - p[i].hbe.mass_kg) < 1e-11);
		for (int k = 0; k < 3; k++)
			assert_true(fabs(acc.com[k] - p[i].hbe.com_m[k]) < 1e-11);
		for (int k = 0; k < 6; k++)
			assert_true(fabs(acc.inertia[k] - p[i].hbe.inertia_kgm2[k]) < 1e-11);
		assert_true(strlen(p[i].source) > 10);
	}
	json_decref(root);
	free(p);
}

static void write_file(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	assert_non_null(f);
	fputs(text, f);
	fclose(f);
}

static void test_bad_files_name_the_field(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN], path[] = "/tmp/htat_hbe_XXXXXX";
	int fd = mkstemp(path);
	assert_true(fd >= 0);
	close(fd);
	struct sim_hbe_preset *p;
	struct sim_subject *s;
	int n;
	write_file(path, "{\"format\": \"htat-hbe/1\", \"presets\": [{\"id\": \"x\", \"label\": \"x\", \"source\": "
			 "\"s\", \"mass_kg\": 1.0, \"com_m\": [0, 0]}]}");
	assert_int_equal(sim_hbe_presets_load(path, &p, &n, err), SIM_EINVAL);
	assert_non_null(strstr(err, "presets[0].com_m"));
	write_file(path, "{\"format\": \"htat-hbe/1\", \"presets\": [{\"id\": \"x\", \"label\": \"x\", \"source\": "
			 "\"s\", \"mass_kg\": -1.0, \"com_m\": [0, 0, 0]}]}");
	assert_int_equal(sim_hbe_presets_load(path, &p, &n, err), SIM_EINVAL);
	assert_non_null(strstr(err, "hbe.mass_kg"));
	write_file(path, "{\"format\": \"htat-hbe/2\", \"presets\": []}");
	assert_int_equal(sim_hbe_presets_load(path, &p, &n, err), SIM_EPARSE);
	write_file(path, "{\"format\": \"htat-hbe/1\", \"presets\": [");
	assert_int_equal(sim_hbe_presets_load(path, &p, &n, err), SIM_EPARSE);
	write_file(path, "{\"format\": \"htat-subjects/1\", \"subjects\": [{\"id\": \"a\", \"sex\": \"other\", "
			 "\"stature_m\": 1.7, \"mass_kg\": 70, \"extensor_scale\": 1, \"flexor_scale\": 1}]}");
	assert_int_equal(sim_subjects_load(path, &s, &n, err), SIM_EINVAL);
	assert_non_null(strstr(err, "subjects[0].sex"));
	write_file(path, "{\"format\": \"htat-subjects/1\", \"subjects\": [{\"id\": \"a\", \"sex\": \"male\", "
			 "\"stature_m\": 1.7, \"mass_kg\": 70, \"extensor_scale\": 1}]}");
	assert_int_equal(sim_subjects_load(path, &s, &n, err), SIM_EINVAL);
	assert_non_null(strstr(err, "flexor_scale"));
	unlink(path);
	assert_int_equal(sim_subjects_load("/nonexistent/subjects.json", &s, &n, err), SIM_EPARSE);
	assert_non_null(strstr(err, "/nonexistent/subjects.json"));
}

static void test_subject_scaling(void **state)
{
	(void)state;
	char err[SIM_ERR_LEN];
	struct sim_model *b = sim_model_load(HTAT_MODELS_DIR "/hyoid.json", err);
	assert_non_null(b);
	struct sim_subject *s;
	int n;
	assert_int_equal(sim_subjects_load(HTAT_MODELS_DIR "/subjects.json", &s, &n, err), 0);
	const struct sim_subject *fe = sim_subject_find(s, n, SIM_FEMALE);
	const struct sim_subject *ma = sim_subject_find(s, n, SIM_MALE);
	assert_non_null(fe);
	assert_non_null(ma);
	assert_true(fabs(fe->stature_m - 1.6285) < 1e-12 && fabs(fe->mass_kg - 67.8) < 1e-12);
	assert_true(fabs(ma->stature_m - 1.755) < 1e-12 && fabs(ma->mass_kg - 85.5) < 1e-12);
	struct sim_model *m = sim_subject_scale(b, fe->stature_m, fe->mass_kg, err);
	assert_non_null(m);
	double L = fe->stature_m / b->stature_m, M = fe->mass_kg / b->body_mass_kg;
	/* the whole model's mass is the subject's body mass, distribution kept */
	assert_true(fabs(sim_model_total_mass(m) / sim_model_total_mass(b) - M) < 1e-12);
	for (int i = 0; i < m->nbodies; i++) {
		assert_true(fabs(m->bodies[i].mass - M * b->bodies[i].mass) < 1e-12);
		assert_true(fabs(m->bodies[i].inertia[2] - M * L * L * b->bodies[i].inertia[2]) < 1e-15);
		assert_true(fabs(m->joints[i].child_loc[1] - L * b->joints[i].child_loc[1]) < 1e-15);
	}
	/* uniform scaling: every neutral path length, l_opt and l_ts scale by L */
	double(*R)[9] = calloc((size_t)m->nbodies, sizeof *R), (*Rb)[9] = calloc((size_t)m->nbodies, sizeof *Rb);
	double(*P)[3] = calloc((size_t)m->nbodies, sizeof *P), (*Pb)[3] = calloc((size_t)m->nbodies, sizeof *Pb);
	sim_model_pose(m, NULL, R, P);
	sim_model_pose(b, NULL, Rb, Pb);
	for (int k = 0; k < m->nmuscles; k++) {
		double lm = sim_model_path_length(m, k, (const double(*)[9])R, (const double(*)[3])P);
		double lb = sim_model_path_length(b, k, (const double(*)[9])Rb, (const double(*)[3])Pb);
		assert_true(fabs(lm - L * lb) < 1e-14);
		assert_true(fabs(m->muscles[k].mp.lopt - L * b->muscles[k].mp.lopt) < 1e-15);
		assert_true(fabs(m->muscles[k].mp.lts - L * b->muscles[k].mp.lts) < 1e-15);
		assert_true(m->muscles[k].mp.fmax == b->muscles[k].mp.fmax);
	}
	free(R), free(Rb), free(P), free(Pb);
	sim_model_free(m);
	/* out-of-range people are refused with the argument named */
	assert_null(sim_subject_scale(b, 17.0, 70, err));
	assert_non_null(strstr(err, "stature_m"));
	assert_null(sim_subject_scale(b, 1.7, 7000, err));
	assert_non_null(strstr(err, "mass_kg"));
	free(s);
	sim_model_free(b);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_compose_is_exact),
		cmocka_unit_test(test_default_inertia_and_validation),
		cmocka_unit_test(test_weight_moment_about_c0c1),
		cmocka_unit_test(test_presets_are_their_components),
		cmocka_unit_test(test_bad_files_name_the_field),
		cmocka_unit_test(test_subject_scaling),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
