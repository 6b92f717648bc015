/*
 * test_osim.c -- unit tests of core/osim.c, the OpenSim importer.
 *
 * The real HYOID file (../shared/data/osim/..., relative to the repository
 * root, which is the runner's working directory; HTAT_HYOID_OSIM overrides
 * the path) is checked against reference/model-data.md section 1.1: masters
 * and ranges, coupling ratios, joint locations un-scaled to orig2018, mass,
 * bushings, muscle groups.  When the file is absent that test is reported
 * as a TAP skip ("ok N - name # SKIP reason"), never a failure: cmocka
 * 1.1's skip() prints "not ok N # SKIP", which tests/run.sh would count as
 * failed.  The hand-written tests/core/data/mini.osim covers the rules
 * exactly, and its variants (written to a fresh directory in /tmp) the
 * features that must be refused.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "sim_int.h"
#include "skip.h"

#define HYOID_DEFAULT "../shared/data/osim/Mortensen2018_HYOID_scaledSubject_rigidTorso.osim"
#define MINI "tests/core/data/mini.osim"

static const char *hyoid_path(void)
{
	const char *p = getenv("HTAT_HYOID_OSIM");
	return p != NULL && p[0] != '\0' ? p : HYOID_DEFAULT;
}

static char *slurp(const char *path)
{
	FILE *f = fopen(path, "rb");
	if (f == NULL)
		fail_msg("cannot open %s: %s (run from the repository root)", path, strerror(errno));
	fseek(f, 0, SEEK_END);
	long n = ftell(f);
	fseek(f, 0, SEEK_SET);
	char *s = malloc((size_t)n + 1);
	assert_non_null(s);
	assert_int_equal(fread(s, 1, (size_t)n, f), (size_t)n);
	s[n] = '\0';
	fclose(f);
	return s;
}

static void add_unscale(struct sim_osim_options *o, const char *body, double f)
{
	snprintf(o->unscale[o->nunscale].body, SIM_NAME_LEN, "%s", body);
	o->unscale[o->nunscale].factor = f;
	o->nunscale++;
}

/* The options of the brief: un-scale to orig2018 (model-data.md 1.1). */
static void hyoid_options(struct sim_osim_options *o)
{
	static const char *const torso[] = {"spine", "ribcage", "rclavicle", "lclavicle", "rscapula", "lscapula"};
	memset(o, 0, sizeof(*o));
	add_unscale(o, "cerv*", 1.0923);
	add_unscale(o, "skull", 0.9467);
	for (int i = 0; i < 6; i++)
		add_unscale(o, torso[i], 0.8912);
	o->vertebra_gyration_m = 0.015;
	o->stature_m = 1.755;
}

static const struct sim_joint *joint_named(const struct sim_model *m, const char *name)
{
	for (int i = 0; i < m->nbodies; i++)
		if (strcmp(m->joints[i].name, name) == 0)
			return &m->joints[i];
	fail_msg("no joint %s", name);
	return NULL;
}

/* The level's share of master `coord` on the rotation whose axis is ±e[axis]. */
static double ratio_of(const struct sim_model *m, const struct sim_joint *j, const char *coord, int *rot)
{
	int c = sim_model_find_coord(m, coord);
	assert_true(c >= 0);
	for (int k = 0; k < 3; k++)
		if (j->coord[k] == c) {
			if (rot != NULL)
				*rot = k;
			return j->ratio[k];
		}
	fail_msg("joint %s has no rotation driven by %s", j->name, coord);
	return NAN;
}

static void near(double got, double want, double tol, const char *what)
{
	if (!(fabs(got - want) <= tol))
		fail_msg("%s: %.9g, want %.9g (tolerance %g)", what, got, want, tol);
}

static void assert_json_round_trip(const struct sim_model *m)
{
	char err[SIM_ERR_LEN] = "";
	char *a = sim_model_to_json(m);
	assert_non_null(a);
	struct sim_model *b = sim_model_parse(a, strlen(a), err);
	if (b == NULL)
		fail_msg("%s", err);
	char *c = sim_model_to_json(b);
	assert_string_equal(a, c); /* %.17g text equal <=> every double equal */
	free(a);
	free(c);
	sim_model_free(b);
}

/* ------------------------------------------------------------------------ */
/* the real HYOID file                                                      */
/* ------------------------------------------------------------------------ */

static void test_hyoid_import(void **state)
{
	(void)state;
	struct sim_osim_options o;
	char err[SIM_ERR_LEN] = "";
	hyoid_options(&o);
	struct sim_model *m = sim_osim_import(hyoid_path(), &o, err);
	if (m == NULL)
		fail_msg("%s", err);
	assert_int_equal(sim_model_validate(m, err), 0);

	/* 14 bodies (jaw dropped), 72 muscles, skull and T1-C7 */
	assert_int_equal(m->nbodies, 14);
	assert_int_equal(sim_model_find_body(m, "jaw"), -1);
	assert_int_equal(m->nmuscles, 72);
	assert_string_equal(m->bodies[m->head_body].name, "skull");
	assert_string_equal(m->joints[m->base_joint].name, "auxt1jnt");
	assert_int_equal(m->joints[0].kind, SIM_JOINT_ROOT);
	assert_string_equal(m->bodies[0].name, "spine");

	/* the six masters with the file's ranges */
	static const struct {
		const char *name;
		double lo, hi;
	} masters[6] = {
		{"pitch2", -0.785398, 0.83775804095700002},
		{"roll2", -0.57595865315799999, 0.57595865315799999},
		{"yaw2", -0.47123889803800001, 0.47123889803800001},
		{"pitch1", -0.27925268031900002, 0.418879020479},
		{"roll1", -0.10471975511999999, 0.10471975511999999},
		{"yaw1", -0.66322511575800003, 0.66322511575800003},
	};
	assert_int_equal(m->ncoords, 6);
	for (int i = 0; i < 6; i++) {
		assert_string_equal(m->coords[i].name, masters[i].name);
		assert_true(m->coords[i].range[0] == masters[i].lo);
		assert_true(m->coords[i].range[1] == masters[i].hi);
	}

	/* coupling ratios of model-data.md 1.1 */
	static const struct {
		const char *joint;
		double r[3];
	} cpl2[] = {
		{"auxt1jnt", {0.0990, 0.078, 0.063}}, {"aux7jnt", {0.187, 0.137, 0.188}},
		{"aux6jnt", {0.220, 0.157, 0.219}},   {"aux5jnt", {0.220, 0.216, 0.219}},
		{"aux4jnt", {0.165, 0.216, 0.219}},   {"aux3jnt", {0.110, 0.196, 0.094}},
	}, cpl1[] = {
		{"aux2jnt", {0.444, 0.500, 0.889}},
		{"aux1jnt", {0.556, 0.500, 0.111}},
	};
	static const char *const m2[3] = {"pitch2", "roll2", "yaw2"}, *const m1[3] = {"pitch1", "roll1", "yaw1"};
	double sum2[3] = {0, 0, 0}, sum1[3] = {0, 0, 0};
	for (size_t i = 0; i < sizeof(cpl2) / sizeof(cpl2[0]); i++)
		for (int k = 0; k < 3; k++) {
			char what[64];
			snprintf(what, sizeof(what), "%s %s", cpl2[i].joint, m2[k]);
			double r = ratio_of(m, joint_named(m, cpl2[i].joint), m2[k], NULL);
			near(r, cpl2[i].r[k], 0.001, what);
			sum2[k] += r;
		}
	for (size_t i = 0; i < sizeof(cpl1) / sizeof(cpl1[0]); i++)
		for (int k = 0; k < 3; k++) {
			char what[64];
			snprintf(what, sizeof(what), "%s %s", cpl1[i].joint, m1[k]);
			double r = ratio_of(m, joint_named(m, cpl1[i].joint), m1[k], NULL);
			near(r, cpl1[i].r[k], 0.001, what);
			sum1[k] += r;
		}
	for (int k = 0; k < 3; k++) {
		near(sum2[k], 1.0, 0.003, "C2-T1 sum");
		near(sum1[k], 1.0, 0.001, "skull-C2 sum");
	}
	/* the level's sequence is z, x, y (pitch, roll, yaw) */
	const struct sim_joint *t1 = joint_named(m, "auxt1jnt");
	assert_true(t1->axes[0][2] == 1 && t1->axes[1][0] == 1 && t1->axes[2][1] == 1);

	/* joint frames un-scaled to orig2018 */
	static const struct {
		const char *joint;
		double p[2], c[2];
	} locs[] = {
		{"auxt1jnt", {-0.0475, 0.3613}, {0.00684, -0.005655}},
		{"aux7jnt", {0.013256, 0.01238}, {0.009419, -0.004065}},
		{"aux6jnt", {0.00985, 0.00975}, {0.00567, -0.00815}},
		{"aux2jnt", {0.00689, 0.02128}, {0.04245, 0.00352}},
		{"aux1jnt", {0.04335, 0.01492}, {0, 0}},
	};
	for (size_t i = 0; i < sizeof(locs) / sizeof(locs[0]); i++) {
		const struct sim_joint *j = joint_named(m, locs[i].joint);
		char what[64];
		snprintf(what, sizeof(what), "%s parent frame", locs[i].joint);
		near(j->parent_loc[0], locs[i].p[0], 2e-5, what);
		near(j->parent_loc[1], locs[i].p[1], 2e-5, what);
		near(j->parent_loc[2], 0, 0, what);
		snprintf(what, sizeof(what), "%s child frame", locs[i].joint);
		near(j->child_loc[0], locs[i].c[0], 2e-5, what);
		near(j->child_loc[1], locs[i].c[1], 2e-5, what);
	}
	/* the root holds T1 (auxt1jnt's parent frame) at the ground origin */
	assert_memory_equal(m->joints[0].child_loc, t1->parent_loc, sizeof(t1->parent_loc));
	double R[14][9], p[14][3];
	sim_model_pose(m, NULL, R, p);
	const int c7 = sim_model_find_body(m, "cerv7");
	double t1g[3];
	for (int c = 0; c < 3; c++)
		t1g[c] = p[c7][c] + t1->child_loc[c]; /* unrotated at neutral */
	near(t1g[0], 0, 1e-15, "T1 in ground x");
	near(t1g[1], 0, 1e-15, "T1 in ground y");

	/* masses as in the file; only the jaw (0 kg) is gone */
	static const double file_masses[] = {
		62.621707670249243,  0.89459582386070347, 0.89459582386070347, 0.89459582386070347,
		0.89459582386070347, 0.89459582386070347, 0.52251971014206211, 0.45423000545022818,
		0.38387106801862786, 0.37869745307982239, 0.37559337554423228, 0.52562378767703044,
		0.41801576793423317, 3.8467620426010245,  0,
	};
	double total = 0;
	for (size_t i = 0; i < sizeof(file_masses) / sizeof(file_masses[0]); i++)
		total += file_masses[i];
	near(sim_model_total_mass(m), total, 1e-12, "total mass");
	near(m->body_mass_kg, total, 1e-12, "reference body mass");
	assert_true(m->stature_m == 1.755);
	const struct sim_body *skull = &m->bodies[m->head_body];
	assert_true(skull->mass == 3.8467620426010245);
	assert_true(skull->inertia[0] == 0.016622467216640176);
	near(skull->com[1], 0.059645159970792581 / 0.9467, 1e-15, "skull COM un-scaled");
	/* C1-C7: replaced inertias, m k^2 */
	for (int i = 0; i < m->nbodies; i++)
		if (strncmp(m->bodies[i].name, "cerv", 4) == 0) {
			double I = m->bodies[i].mass * 0.015 * 0.015;
			assert_true(m->bodies[i].inertia[0] == I && m->bodies[i].inertia[1] == I &&
				    m->bodies[i].inertia[2] == I);
		}

	/* bushings, per rotation axis: z and x get the x/z stiffness, y the y */
	static const struct {
		const char *joint;
		double kxz, ky;
	} bush[] = {
		{"auxt1jnt", 27.5, 13.75}, {"aux7jnt", 27.5, 13.75}, {"aux6jnt", 27.5, 13.75}, {"aux5jnt", 23.2, 11.6},
		{"aux4jnt", 23.2, 11.6},   {"aux3jnt", 7.8, 3.9},    {"aux2jnt", 7.8, 3.9},    {"aux1jnt", 7.8, 3.9},
	};
	for (size_t i = 0; i < sizeof(bush) / sizeof(bush[0]); i++) {
		const struct sim_joint *j = joint_named(m, bush[i].joint);
		assert_true(j->stiffness[0] == bush[i].kxz); /* about z */
		assert_true(j->stiffness[1] == bush[i].kxz); /* about x */
		assert_true(j->stiffness[2] == bush[i].ky);  /* about y */
		near(j->damping[0], bush[i].kxz / 10, 1e-15, "damping z");
		near(j->damping[2], bush[i].ky / 10, 1e-15, "damping y");
	}

	/* groups: positive pitch is extension */
	static const char *const ext[] = {"semi_cap_sklc5", "semi_cap_sklthx", "semi_cerv_c3thx", "splen_cap_sklc6",
					   "splen_cap_sklthx", "splen_cerv_c3thx", "levator_scap", "rectcap_post_maj"};
	static const char *const flx[] = {"stern_mast", "cleid_mast", "Sterno_hyoid", "SternoThyroid", "Geniohyoid",
					   "scalenus_ant", "long_cap_sklc4", "long_col_c1c5"};
	int nflex = 0;
	for (size_t i = 0; i < sizeof(ext) / sizeof(ext[0]); i++)
		for (int side = 0; side < 2; side++) {
			char nm[SIM_NAME_LEN];
			snprintf(nm, sizeof(nm), "%s%s", ext[i], side ? "_L" : "");
			int k = sim_model_find_muscle(m, nm);
			assert_true(k >= 0);
			if (m->muscles[k].group != SIM_GROUP_EXTENSOR)
				fail_msg("%s should be an extensor", nm);
		}
	for (size_t i = 0; i < sizeof(flx) / sizeof(flx[0]); i++)
		for (int side = 0; side < 2; side++) {
			char nm[SIM_NAME_LEN];
			snprintf(nm, sizeof(nm), "%s%s", flx[i], side ? "_L" : "");
			int k = sim_model_find_muscle(m, nm);
			assert_true(k >= 0);
			if (m->muscles[k].group != SIM_GROUP_FLEXOR)
				fail_msg("%s should be a flexor", nm);
		}
	for (int k = 0; k < m->nmuscles; k++) {
		nflex += m->muscles[k].group == SIM_GROUP_FLEXOR;
		/* both sides agree */
		char nm[SIM_NAME_LEN + 2];
		snprintf(nm, sizeof(nm), "%s_L", m->muscles[k].name);
		int l = sim_model_find_muscle(m, nm);
		if (l >= 0)
			assert_int_equal(m->muscles[k].group, m->muscles[l].group);
	}
	if (getenv("HTAT_TEST_VERBOSE") != NULL)
		for (int k = 0; k < m->nmuscles; k++)
			print_message("# %-22s %s\n", m->muscles[k].name,
				      m->muscles[k].group == SIM_GROUP_FLEXOR ? "flexor" : "extensor");
	assert_int_equal(nflex, 42);

	/* l_opt and l_ts follow the path length back to orig2018's values */
	int sm = sim_model_find_muscle(m, "stern_mast"), dp = sim_model_find_muscle(m, "digastric_post");
	near(m->muscles[sm].mp.lopt, 0.108, 0.108 * 0.002, "stern_mast l_opt");
	near(m->muscles[dp].mp.lopt, 0.0205, 0.0205 * 0.002, "digastric_post l_opt");
	assert_true(m->muscles[sm].mp.fmax == 186.165); /* strengths as in the file */

	/* the curves of the file, rigid tendon */
	assert_true(m->curves.fl_min_len == 0.4441);
	assert_true(m->curves.fv_ecc_multiplier == 1.4);
	assert_true(m->curves.fl_min_value == 0);
	assert_true(m->curves.min_activation == 0.01);

	/* attribution */
	static const char *const attr[] = {
		"Mortensen2018_HYOID_scaledSubject_rigidTorso.osim", "Jonathan Mortensen", "PLOS ONE, 2018",
		"cerv* 1.0923", "skull 0.9467", "lscapula 0.8912", "cerv7 (0.021346", "jaw",
		"Torso upright (gndpitch not carried)", "Skull_Impact", "Skull_Moment",
	};
	for (size_t i = 0; i < sizeof(attr) / sizeof(attr[0]); i++)
		if (strstr(m->attribution, attr[i]) == NULL)
			fail_msg("attribution lacks \"%s\":\n%s", attr[i], m->attribution);
	assert_string_equal(m->name, "Generic_RT_new_joint_22");
	assert_json_round_trip(m);
	sim_model_free(m);
}

/* Without un-scaling the file's own numbers come through untouched. */
static void test_hyoid_as_is(void **state)
{
	(void)state;
	struct sim_osim_options o;
	char err[SIM_ERR_LEN] = "";
	memset(&o, 0, sizeof(o));
	o.stature_m = 1.755;
	o.body_mass_kg = 80;
	o.name = "hyoid_scaled";
	/* the file's C1-C7 inertias need a replacement */
	errno = 0;
	assert_null(sim_osim_import(hyoid_path(), &o, err));
	assert_int_equal(-errno, SIM_EINVAL);
	assert_non_null(strstr(err, "Body \"cerv7\""));
	assert_non_null(strstr(err, "triangle inequality"));
	o.vertebra_gyration_m = 0.01;
	struct sim_model *m = sim_osim_import(hyoid_path(), &o, err);
	if (m == NULL)
		fail_msg("%s", err);
	const struct sim_joint *t1 = joint_named(m, "auxt1jnt");
	assert_true(t1->parent_loc[0] == -0.042332712186989002);
	assert_true(t1->parent_loc[1] == 0.32199597711913946);
	assert_true(t1->child_loc[0] == 0.0074711311106786743);
	assert_true(m->muscles[sim_model_find_muscle(m, "digastric_post")].mp.lopt == 0.021325113896624708);
	assert_true(m->body_mass_kg == 80);
	assert_string_equal(m->name, "hyoid_scaled");
	assert_null(strstr(m->attribution, "Un-scaled"));
	sim_model_free(m);
}

/* ------------------------------------------------------------------------ */
/* the hand-written fixture                                                 */
/* ------------------------------------------------------------------------ */

static struct sim_model *import_mini(const struct sim_osim_options *o)
{
	char err[SIM_ERR_LEN] = "";
	struct sim_model *m = sim_osim_import(MINI, o, err);
	if (m == NULL)
		fail_msg("%s", err);
	return m;
}

static void mini_options(struct sim_osim_options *o)
{
	memset(o, 0, sizeof(*o));
	o->vertebra_gyration_m = 0.015;
	o->stature_m = 1.7;
}

static void test_mini_import(void **state)
{
	(void)state;
	struct sim_osim_options o;
	mini_options(&o);
	struct sim_model *m = import_mini(&o);
	assert_string_equal(m->name, "mini_neck");
	/* bodies parents first; jaw dropped */
	assert_int_equal(m->nbodies, 4);
	static const char *const names[] = {"torso", "shoulder", "neck", "head"};
	for (int i = 0; i < 4; i++)
		assert_string_equal(m->bodies[i].name, names[i]);
	assert_int_equal(m->head_body, 3);
	assert_int_equal(m->base_joint, 2);
	/* root: T1 (base's parent frame) at the ground origin, torso upright */
	const struct sim_joint *r = &m->joints[0];
	assert_int_equal(r->kind, SIM_JOINT_ROOT);
	assert_string_equal(r->name, "gnd");
	assert_true(r->child_loc[0] == 0.01 && r->child_loc[1] == 0.4 && r->child_loc[2] == 0);
	assert_true(r->child_ori[0] == 0 && r->parent_loc[1] == 0);
	/* weld with its frames */
	const struct sim_joint *w = &m->joints[1];
	assert_int_equal(w->kind, SIM_JOINT_WELD);
	assert_true(w->parent_loc[2] == 0.15 && w->parent_ori[0] == 0.1 && w->parent_ori[1] == -0.2);
	/* masters in order, ranges from the Coordinates */
	assert_int_equal(m->ncoords, 3);
	assert_string_equal(m->coords[0].name, "pitch");
	assert_string_equal(m->coords[2].name, "yaw");
	assert_true(m->coords[0].range[0] == -0.8 && m->coords[0].range[1] == 0.9);
	/* ratio = slope(F) * slope(G) */
	const struct sim_joint *b = &m->joints[2], *t = &m->joints[3];
	assert_int_equal(b->kind, SIM_JOINT_GIMBAL);
	near(b->ratio[0], 0.4, 1e-15, "base pitch");
	near(b->ratio[1], 0.5, 0, "base roll");
	near(b->ratio[2], 0.3, 0, "base yaw");
	near(t->ratio[0], 1.047198 / 1.74533, 1e-15, "top pitch (spline coupler)");
	near(t->ratio[1], 0.5, 0, "top roll (linear coupler)");
	near(t->ratio[2], 0.7, 1e-15, "top yaw");
	for (int k = 0; k < 3; k++) {
		assert_int_equal(b->coord[k], k);
		assert_int_equal(t->coord[k], k);
	}
	/* bushing (x 10, y 5, z 20) on rotations about z, x, y */
	assert_true(b->stiffness[0] == 20 && b->stiffness[1] == 10 && b->stiffness[2] == 5);
	assert_true(b->damping[0] == 2 && b->damping[1] == 1 && b->damping[2] == 0.5);
	assert_true(t->stiffness[0] == 4 && t->stiffness[1] == 3 && t->stiffness[2] == 2);
	/* inertia replaced, others kept */
	assert_true(m->bodies[2].inertia[0] == 1.0 * 0.015 * 0.015 && m->bodies[2].inertia[3] == 0);
	assert_true(m->bodies[3].inertia[2] == 0.022);
	assert_true(m->body_mass_kg == 15.5);
	assert_true(m->stature_m == 1.7);
	/* muscles: parameters, paths, curves (defaults where absent) */
	assert_int_equal(m->nmuscles, 3);
	assert_true(m->muscles[0].mp.fmax == 150 && m->muscles[0].mp.pennation == 0.2);
	assert_true(m->muscles[1].mp.pennation == 0);
	assert_int_equal(m->muscles[1].npts, 3);
	assert_int_equal(m->muscles[1].pts[1].body, 2);
	assert_true(m->muscles[1].pts[1].p[0] == -0.04);
	struct sim_curve_params def;
	sim_curve_params_default(&def);
	assert_true(m->curves.fl_min_len == 0.5);
	assert_true(m->curves.fl_min_value == 0); /* 0.1 in the file; rigid tendon */
	assert_true(m->curves.fse_strain_one == 0.04);
	assert_true(m->curves.vmax == 8);
	assert_true(m->curves.fv_iso_slope == def.fv_iso_slope);
	assert_true(m->curves.fpe_strain_one == def.fpe_strain_one);
	/* groups: anterior flexor, posterior extensor, the upper one by its only level */
	assert_int_equal(m->muscles[0].group, SIM_GROUP_FLEXOR);
	assert_int_equal(m->muscles[1].group, SIM_GROUP_EXTENSOR);
	assert_int_equal(m->muscles[2].group, SIM_GROUP_FLEXOR);
	static const char *const attr[] = {"mini.osim", "HTAT test authors", "neck (0.01 0.04 0.01)",
					   "Dropped bodies (welded, massless, no path points): jaw",
					   "PointActuator \"Head_Push\"", "Torso upright (gndpitch not carried)",
					   "active force-length minimum (0.1)"};
	for (size_t i = 0; i < sizeof(attr) / sizeof(attr[0]); i++)
		if (strstr(m->attribution, attr[i]) == NULL)
			fail_msg("attribution lacks \"%s\":\n%s", attr[i], m->attribution);
	assert_null(strstr(m->attribution, "Un-scaled"));
	assert_json_round_trip(m);
	sim_model_free(m);
}

static void test_mini_unscale(void **state)
{
	(void)state;
	struct sim_osim_options o;
	mini_options(&o);
	struct sim_model *a = import_mini(&o);
	add_unscale(&o, "neck", 2.0);
	add_unscale(&o, "tor*", 0.5);
	add_unscale(&o, "neck", 4.0); /* first match wins */
	struct sim_model *b = import_mini(&o);
	/* COMs, frame locations and path points divided by their body's factor */
	assert_true(b->bodies[2].com[1] == a->bodies[2].com[1] / 2);
	assert_true(b->bodies[0].com[1] == a->bodies[0].com[1] / 0.5);
	assert_true(b->bodies[3].com[0] == a->bodies[3].com[0]);
	assert_true(b->joints[0].child_loc[1] == 0.4 / 0.5);     /* T1 on the torso */
	assert_true(b->joints[2].parent_loc[1] == 0.4 / 0.5);    /* on the torso */
	assert_true(b->joints[2].child_loc[1] == -0.02 / 2);     /* on the neck */
	assert_true(b->joints[3].parent_loc[1] == 0.08 / 2);     /* on the neck */
	assert_true(b->joints[1].parent_loc[2] == 0.15 / 0.5);   /* weld on the torso */
	assert_true(b->joints[1].parent_ori[2] == 0.3);          /* angles untouched */
	assert_true(b->muscles[1].pts[1].p[0] == -0.04 / 2);
	assert_true(b->muscles[1].pts[2].p[0] == -0.05);
	/* masses and inertias untouched */
	assert_true(b->bodies[0].mass == 10 && b->bodies[3].inertia[0] == 0.02);
	/* l_opt and l_ts scale with the neutral path length */
	double R[4][9], p[4][3];
	for (int k = 0; k < 3; k++) {
		sim_model_pose(a, NULL, R, p);
		double La = sim_model_path_length(a, k, (const double(*)[9])R, (const double(*)[3])p);
		sim_model_pose(b, NULL, R, p);
		double Lb = sim_model_path_length(b, k, (const double(*)[9])R, (const double(*)[3])p);
		assert_true(fabs(La - Lb) > 1e-3); /* the geometry did change */
		near(b->muscles[k].mp.lopt, a->muscles[k].mp.lopt * Lb / La, 1e-15, "l_opt");
		near(b->muscles[k].mp.lts, a->muscles[k].mp.lts * Lb / La, 1e-15, "l_ts");
	}
	if (strstr(b->attribution, "Un-scaled") == NULL || strstr(b->attribution, "tor* 0.5") == NULL)
		fail_msg("attribution:\n%s", b->attribution);
	sim_model_free(a);
	sim_model_free(b);
}

/* A disabled coupler frees its dependent coordinate: it becomes a master. */
static void test_mini_disabled_coupler(void **state)
{
	(void)state;
	char dir[] = "/tmp/htat-test-osim-XXXXXX", path[64], err[SIM_ERR_LEN] = "";
	struct sim_osim_options o;
	assert_non_null(mkdtemp(dir));
	snprintf(path, sizeof(path), "%s/mini.osim", dir);
	char *text = slurp(MINI);
	const char *key = "<CoordinateCouplerConstraint name=\"top_r1_con\">";
	char *at = strstr(text, key);
	assert_non_null(at);
	FILE *f = fopen(path, "w");
	fwrite(text, 1, (size_t)(at - text) + strlen(key), f);
	fputs("<isEnforced>false</isEnforced>", f);
	fputs(at + strlen(key), f);
	fclose(f);
	mini_options(&o);
	struct sim_model *m = sim_osim_import(path, &o, err);
	if (m == NULL)
		fail_msg("%s", err);
	assert_int_equal(m->ncoords, 4);
	assert_string_equal(m->coords[3].name, "top_r1");
	assert_int_equal(m->joints[3].coord[1], 3);
	assert_true(m->joints[3].ratio[1] == 1);
	assert_non_null(strstr(m->attribution, "CoordinateCouplerConstraint \"top_r1_con\""));
	sim_model_free(m);
	free(text);
	unlink(path);
	rmdir(dir);
}

/* ------------------------------------------------------------------------ */
/* refused files and options                                                */
/* ------------------------------------------------------------------------ */

struct variant {
	const char *what;
	const char *find, *replace; /* in mini.osim; find must occur */
	int code;
	const char *msg1, *msg2;    /* must occur in err (msg2 may be NULL) */
};

static const struct variant variants[] = {
	{"wrap object on a body", "<objects /><!--MARK:neckwrap-->",
	 "<objects><WrapCylinder name=\"neckcyl\"><radius>0.02</radius><length>0.1</length></WrapCylinder></objects>",
	 SIM_EUNSUPPORTED, "WrapCylinder \"neckcyl\" in Body \"neck\"", "wrapping"},
	{"wrap object on ground", "<objects />\n\t\t\t\t<groups />\n\t\t\t</WrapObjectSet>\n\t\t</Ground>",
	 "<objects><WrapSphere name=\"ball\"><radius>0.1</radius></WrapSphere></objects>\n\t\t\t</WrapObjectSet>\n\t\t</Ground>",
	 SIM_EUNSUPPORTED, "WrapSphere \"ball\" in Ground \"ground\"", NULL},
	{"path wrap", "<objects /><!--MARK:pathwrap-->",
	 "<objects><PathWrap name=\"pw\"><wrap_object>neckcyl</wrap_object></PathWrap></objects>", SIM_EUNSUPPORTED,
	 "PathWrap \"pw\" in Millard2012EquilibriumMuscle \"front\"", NULL},
	{"nonlinear coupling", "<y> -1.047198 0 1.047198</y>", "<y> -1.047198 0.1 1.047198</y>", SIM_EUNSUPPORTED,
	 "SimmSpline in CoordinateCouplerConstraint \"top_r3_con\"", "nonlinear"},
	{"nonlinear joint function", "<y> -0.4 0.4</y>", "<y> -0.4 0.5</y>", SIM_EUNSUPPORTED,
	 "SimmSpline \"function\" of TransformAxis \"rotation1\" in CustomJoint \"base\"", "nonlinear"},
	{"coupling offset", "<coefficients> 0.5 0</coefficients>\n\t\t\t\t\t\t</LinearFunction>\n\t\t\t\t\t</coupled",
	 "<coefficients> 0.5 0.1</coefficients>\n\t\t\t\t\t\t</LinearFunction>\n\t\t\t\t\t</coupled", SIM_EUNSUPPORTED,
	 "LinearFunction in CoordinateCouplerConstraint \"top_r1_con\"", "intercept"},
	{"unknown muscle type", "<!--MARK:forces-->",
	 "<Thelen2003Muscle name=\"thelen\"><max_isometric_force>10</max_isometric_force></Thelen2003Muscle>",
	 SIM_EUNSUPPORTED, "Thelen2003Muscle \"thelen\"", "only Millard2012EquilibriumMuscle"},
	{"enabled actuator", "<appliesForce>false</appliesForce>", "<appliesForce>true</appliesForce>", SIM_EUNSUPPORTED,
	 "PointActuator \"Head_Push\"", NULL},
	{"conditional path point", "<!--MARK:frontpath-->",
	 "<ConditionalPathPoint name=\"cp\"><socket_parent_frame>/bodyset/neck</socket_parent_frame><location>0 0 0</location></ConditionalPathPoint>",
	 SIM_EUNSUPPORTED, "ConditionalPathPoint \"cp\" in Millard2012EquilibriumMuscle \"front\"", NULL},
	{"moving path point", "<!--MARK:frontpath-->",
	 "<MovingPathPoint name=\"mp\"><socket_parent_frame>/bodyset/neck</socket_parent_frame></MovingPathPoint>",
	 SIM_EUNSUPPORTED, "MovingPathPoint \"mp\"", NULL},
	{"joint translation", "<value>0</value><!--MARK:translation-->", "<value>0.01</value>", SIM_EUNSUPPORTED,
	 "TransformAxis \"translation2\" in CustomJoint \"base\"", "translations"},
	{"left-handed axes", "<axis>0 1 0</axis><!--MARK:topaxis3-->", "<axis>0 -1 0</axis>", SIM_EUNSUPPORTED,
	 "CustomJoint \"top\"", "right-handed"},
	{"per-muscle curves", "<strain_at_one_norm_force>0.04</strain_at_one_norm_force><!--MARK:frontcurve-->",
	 "<strain_at_one_norm_force>0.05</strain_at_one_norm_force>", SIM_EUNSUPPORTED,
	 "Millard2012EquilibriumMuscle \"back\"", "TendonForceLengthCurve/strain_at_one_norm_force = 0.04"},
	{"curve property HTAT lacks", "<!--MARK:frontcurve-->", "<curviness>0.5</curviness>", SIM_EUNSUPPORTED,
	 "curviness of TendonForceLengthCurve \"front_TendonForceLengthCurve\" in Millard2012EquilibriumMuscle \"front\"", NULL},
	{"compliant tendon", "<tendon_slack_length>0.05</tendon_slack_length>\n\t\t\t\t\t<pennation",
	 "<tendon_slack_length>0.05</tendon_slack_length><ignore_tendon_compliance>false</ignore_tendon_compliance><pennation",
	 SIM_EUNSUPPORTED, "Millard2012EquilibriumMuscle \"front\"", "compliant tendons"},
	{"unknown joint type",
	 "<WeldJoint name=\"jawjnt\">\n\t\t\t\t\t<socket_parent_frame>/bodyset/head</socket_parent_frame>\n"
	 "\t\t\t\t\t<socket_child_frame>/bodyset/jaw</socket_child_frame>\n\t\t\t\t</WeldJoint>",
	 "<PinJoint name=\"jawjnt\"><socket_parent_frame>/bodyset/head</socket_parent_frame>"
	 "<socket_child_frame>/bodyset/jaw</socket_child_frame></PinJoint>",
	 SIM_EUNSUPPORTED, "PinJoint \"jawjnt\"", "only CustomJoint and WeldJoint"},
	{"OpenSim 3 file", "Version=\"40000\"", "Version=\"30000\"", SIM_EUNSUPPORTED, "Version 30000", NULL},
	{"malformed XML", "</BodySet>", "</BodySett>", SIM_EPARSE, "mini.osim:", NULL},
	{"missing mass", "<mass>4</mass>", "", SIM_EPARSE, "Body \"head\"", "missing <mass>"},
	{"bad number", "<mass>4</mass>", "<mass>four</mass>", SIM_EPARSE, "mass in Body \"head\"", "number"},
	{"translational bushing", "<translational_stiffness>0 0 0</translational_stiffness>",
	 "<translational_stiffness>0 100 0</translational_stiffness>", SIM_EUNSUPPORTED,
	 "BushingForce \"torso_neck_bushing\"", "translational"},
	{"bushing off a joint", "<socket_frame2>/bodyset/neck</socket_frame2>", "<socket_frame2>/bodyset/head</socket_frame2>",
	 SIM_EUNSUPPORTED, "BushingForce \"torso_neck_bushing\"", "rotational joint"},
	{"path point on ground", "<socket_parent_frame>/bodyset/torso</socket_parent_frame>\n\t\t\t\t\t\t\t\t\t<location>0.05",
	 "<socket_parent_frame>/ground</socket_parent_frame>\n\t\t\t\t\t\t\t\t\t<location>0.05", SIM_EUNSUPPORTED,
	 "socket_parent_frame of PathPoint \"front-P1\" in Millard2012EquilibriumMuscle \"front\"", "ground"},
	{"zero-mass body with a path", "<mass>1</mass>", "<mass>0</mass>", SIM_EINVAL, "Body \"neck\"", "mass"},
	{"component set", "</ForceSet>",
	 "</ForceSet><ComponentSet name=\"componentset\"><objects><PathSpring name=\"spring\"></PathSpring></objects></ComponentSet>",
	 SIM_EUNSUPPORTED, "PathSpring \"spring\"", "ComponentSet"},
	{"other constraint", "<CoordinateCouplerConstraint name=\"top_r1_con\">",
	 "<WeldConstraint name=\"wc\"></WeldConstraint><CoordinateCouplerConstraint name=\"top_r1_con\">", SIM_EUNSUPPORTED,
	 "WeldConstraint \"wc\"", NULL},
};

static void test_unsupported_variants(void **state)
{
	(void)state;
	char dir[] = "/tmp/htat-test-osim-XXXXXX", path[64];
	char *text = slurp(MINI);
	int failures = 0;
	struct sim_osim_options o;
	mini_options(&o);
	assert_non_null(mkdtemp(dir));
	snprintf(path, sizeof(path), "%s/mini.osim", dir);
	for (size_t i = 0; i < sizeof(variants) / sizeof(variants[0]); i++) {
		const struct variant *v = &variants[i];
		char err[SIM_ERR_LEN] = "";
		char *at = strstr(text, v->find);
		if (at == NULL)
			fail_msg("variant \"%s\": \"%s\" not in %s", v->what, v->find, MINI);
		FILE *f = fopen(path, "w");
		assert_non_null(f);
		fwrite(text, 1, (size_t)(at - text), f);
		fputs(v->replace, f);
		fputs(at + strlen(v->find), f);
		fclose(f);
		errno = 0;
		struct sim_model *m = sim_osim_import(path, &o, err);
		int code = m == NULL ? -errno : 0;
		if (getenv("HTAT_TEST_VERBOSE") != NULL)
			print_message("# %-28s %-16s %s\n", v->what, sim_errname(code), err);
		if (m != NULL || code != v->code || strstr(err, v->msg1) == NULL ||
		    (v->msg2 != NULL && strstr(err, v->msg2) == NULL)) {
			print_error("variant \"%s\": got %s \"%s\"; want %s \"%s\" \"%s\"\n", v->what,
				    m != NULL ? "a model" : sim_errname(code), err, sim_errname(v->code), v->msg1,
				    v->msg2 != NULL ? v->msg2 : "");
			failures++;
		}
		sim_model_free(m);
	}
	unlink(path);
	rmdir(dir);
	free(text);
	assert_int_equal(failures, 0);
}

static void test_bad_options_and_files(void **state)
{
	(void)state;
	struct sim_osim_options o;
	char err[SIM_ERR_LEN] = "";
	const char *missing = "tests/core/data/no-such-model.osim";

	mini_options(&o);
	errno = 0;
	assert_null(sim_osim_import(missing, &o, err));
	assert_int_equal(-errno, SIM_EIO);
	assert_non_null(strstr(err, missing));

	o.vertebra_gyration_m = 0; /* the neck's inertia needs it */
	assert_null(sim_osim_import(MINI, &o, err));
	assert_int_equal(-errno, SIM_EINVAL);
	assert_non_null(strstr(err, "Body \"neck\""));
	assert_non_null(strstr(err, "vertebra_gyration_m"));

	mini_options(&o);
	add_unscale(&o, "skul*", 2);
	assert_null(sim_osim_import(MINI, &o, err));
	assert_int_equal(-errno, SIM_EINVAL);
	assert_non_null(strstr(err, "opts.unscale[0].body: \"skul*\" matches no body"));

	mini_options(&o);
	add_unscale(&o, "neck", 0);
	assert_null(sim_osim_import(MINI, &o, err));
	assert_non_null(strstr(err, "opts.unscale[0].factor"));

	mini_options(&o);
	o.stature_m = 0;
	assert_null(sim_osim_import(MINI, &o, err));
	assert_int_equal(-errno, SIM_EINVAL);
	assert_non_null(strstr(err, "opts.stature_m"));
	assert_null(sim_osim_import(MINI, NULL, err));
	assert_non_null(strstr(err, "opts.stature_m"));
	assert_null(sim_osim_import(NULL, &o, err));
	assert_int_equal(-errno, SIM_EINVAL);
}

/* External entities are neither fetched nor substituted. */
static void test_no_external_entities(void **state)
{
	(void)state;
	char dir[] = "/tmp/htat-test-osim-XXXXXX", path[64], secret[64], err[SIM_ERR_LEN] = "";
	struct sim_osim_options o;
	assert_non_null(mkdtemp(dir));
	snprintf(path, sizeof(path), "%s/mini.osim", dir);
	snprintf(secret, sizeof(secret), "%s/secret.txt", dir);
	FILE *f = fopen(secret, "w");
	fputs("TOP-SECRET-CONTENT", f);
	fclose(f);
	char *text = slurp(MINI);
	char *root = strstr(text, "<OpenSimDocument");
	char *cred = strstr(text, "HTAT test authors");
	assert_true(root != NULL && cred != NULL && cred > root);
	f = fopen(path, "w");
	fwrite(text, 1, (size_t)(root - text), f);
	fprintf(f, "<!DOCTYPE OpenSimDocument [<!ENTITY sec SYSTEM \"file://%s\">]>\n", secret);
	fwrite(root, 1, (size_t)(cred - root), f);
	fputs("&sec;", f);
	fputs(cred, f);
	fclose(f);
	mini_options(&o);
	struct sim_model *m = sim_osim_import(path, &o, err);
	if (m == NULL)
		fail_msg("%s", err);
	assert_null(strstr(m->attribution, "TOP-SECRET"));
	assert_non_null(strstr(m->attribution, "HTAT test authors"));
	sim_model_free(m);
	free(text);
	unlink(path);
	unlink(secret);
	rmdir(dir);
}

int main(void)
{
	struct CMUnitTest tests[] = {
		cmocka_unit_test(test_hyoid_import),
		cmocka_unit_test(test_hyoid_as_is),
		cmocka_unit_test(test_mini_import),
		cmocka_unit_test(test_mini_unscale),
		cmocka_unit_test(test_mini_disabled_coupler),
		cmocka_unit_test(test_unsupported_variants),
		cmocka_unit_test(test_bad_options_and_files),
		cmocka_unit_test(test_no_external_entities),
	};
	if (access(hyoid_path(), R_OK) != 0) {
		tap_skip(tests, sizeof tests / sizeof tests[0], test_hyoid_import, "%s not found", hyoid_path());
		tap_skip(tests, sizeof tests / sizeof tests[0], test_hyoid_as_is, "%s not found", hyoid_path());
	}
	return cmocka_run_group_tests(tests, NULL, NULL);
}
