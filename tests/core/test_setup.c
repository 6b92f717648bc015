/*
 * test_setup.c -- setup parsing (every bad field named), canonical JSON,
 * and the content hash.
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

#include "sim.h"

static struct sim_hbe_preset *presets;
static int npresets;

static int setup(void **state)
{
	(void)state;
	return sim_hbe_presets_load(HTAT_MODELS_DIR "/hbe.json", &presets, &npresets, NULL);
}

static int teardown(void **state)
{
	(void)state;
	free(presets);
	return 0;
}

static int parse(const char *j, struct sim_setup *s, char *field, char *err)
{
	return sim_setup_parse(j, strlen(j), presets, npresets, s, field, err);
}

static void test_full_setup(void **state)
{
	(void)state;
	struct sim_setup s;
	char field[SIM_NAME_LEN], err[SIM_ERR_LEN];
	assert_int_equal(parse("{\"sex\": \"female\", \"activity\": \"walk\", \"hbe\": {\"mass_kg\": 2.0, \"com_m\": "
			       "[0.04, 0.05, 0.0], \"inertia_kgm2\": [0.01, 0.012, 0.01]}, \"strength_percentile\": 50, "
			       "\"fatigue\": \"moderate\", \"label\": \"ACH + PVS-14\"}",
			       &s, field, err),
			 0);
	assert_int_equal(s.sex, SIM_FEMALE);
	assert_string_equal(s.activity, "walk");
	assert_true(s.hbe.mass_kg == 2.0 && s.hbe.com_m[1] == 0.05 && s.hbe.inertia_kgm2[1] == 0.012);
	assert_true(s.hbe.inertia_kgm2[3] == 0);
	assert_int_equal(s.fatigue, SIM_FATIGUE_MODERATE);
	assert_string_equal(s.label, "ACH + PVS-14");
	assert_string_equal(s.hbe_preset, "");
}

/* No HBE (mass 0) needs no centre of mass. */
static void test_mass_zero_without_com(void **state)
{
	(void)state;
	struct sim_setup s;
	char field[SIM_NAME_LEN], err[SIM_ERR_LEN];
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": {\"mass_kg\": 0}}", &s, field, err),
			 0);
	assert_true(s.hbe.mass_kg == 0 && s.hbe.com_m[0] == 0 && s.hbe.com_m[1] == 0 && s.hbe.inertia_kgm2[0] == 0);
}

static void test_defaults_and_presets(void **state)
{
	(void)state;
	struct sim_setup s;
	char err[SIM_ERR_LEN];
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"prone\"}", &s, NULL, err), 0);
	assert_true(s.strength_percentile == 50 && s.fatigue == SIM_FATIGUE_NONE && s.hbe.mass_kg == 0);
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"run\", \"hbe\": {\"preset\": \"ach-pvs14\"}}", &s,
			       NULL, err),
			 0);
	const struct sim_hbe_preset *p = sim_hbe_preset_find(presets, npresets, "ach-pvs14");
	assert_true(s.hbe.mass_kg == p->hbe.mass_kg && s.hbe.com_m[0] == p->hbe.com_m[0]);
	assert_string_equal(s.hbe_preset, "ach-pvs14");
	/* no inertia: the documented estimate */
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"run\", \"hbe\": {\"mass_kg\": 3, \"com_m\": [0, 0, "
			       "0]}}",
			       &s, NULL, err),
			 0);
	assert_true(fabs(s.hbe.inertia_kgm2[0] - 3 * SIM_HBE_GYRATION_M * SIM_HBE_GYRATION_M) < 1e-15);
}

static void test_bad_setups_name_the_field(void **state)
{
	(void)state;
	static const struct {
		const char *json, *field;
	} cases[] = {
		{"{\"sex\": \"robot\", \"activity\": \"walk\"}", "sex"},
		{"{\"activity\": \"walk\"}", "sex"},
		{"{\"sex\": 1, \"activity\": \"walk\"}", "sex"},
		{"{\"sex\": \"male\", \"activity\": \"swim\"}", "activity"},
		{"{\"sex\": \"male\"}", "activity"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": {\"mass_kg\": -1, \"com_m\": [0,0,0]}}",
		 "hbe.mass_kg"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": {\"mass_kg\": \"2\", \"com_m\": [0,0,0]}}",
		 "hbe.mass_kg"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": {\"mass_kg\": 2, \"com_m\": [0,3,0]}}",
		 "hbe.com_m[1]"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": {\"mass_kg\": 2, \"com_m\": [0,0]}}", "hbe.com_m"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": {\"mass_kg\": 2}}", "hbe.com_m"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": {\"mass_kg\": 2, \"com_m\": [0,0,0], "
		 "\"inertia_kgm2\": [1e-3, 1e-3, 1]}}",
		 "hbe.inertia_kgm2"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": {\"preset\": \"tophat\"}}", "hbe.preset"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": {\"preset\": \"ach\", \"mass_kg\": 2}}", "hbe"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": {\"mass\": 2}}", "hbe.mass"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"hbe\": 2}", "hbe"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"strength_percentile\": 120}", "strength_percentile"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"strength_percentile\": 4.9}", "strength_percentile"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"strength_percentile\": \"50\"}", "strength_percentile"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"fatigue\": \"exhausted\"}", "fatigue"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"label\": 7}", "label"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"colour\": \"red\"}", "colour"},
		{"[1, 2]", ""},
	};
	for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
		struct sim_setup s;
		char field[SIM_NAME_LEN] = "?", err[SIM_ERR_LEN] = "";
		int rc = parse(cases[i].json, &s, field, err);
		if (rc != SIM_EINVAL || strcmp(field, cases[i].field) != 0)
			fail_msg("case %zu: rc %d field '%s' (want '%s'): %s", i, rc, field, cases[i].field, err);
		if (cases[i].field[0])
			assert_non_null(strstr(err, cases[i].field));
	}
	/* malformed JSON, NaN and Infinity are not JSON: a parse error */
	struct sim_setup s;
	char err[SIM_ERR_LEN];
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": ", &s, NULL, err), SIM_EPARSE);
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"walk\", \"strength_percentile\": NaN}", &s, NULL, err),
			 SIM_EPARSE);
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"walk\", \"strength_percentile\": 1e999}", &s, NULL,
			       err),
			 SIM_EPARSE);
	char label[300];
	memset(label, 'x', sizeof label);
	char big[512];
	snprintf(big, sizeof big, "{\"sex\": \"male\", \"activity\": \"walk\", \"label\": \"%.200s\"}", label);
	char field[SIM_NAME_LEN];
	assert_int_equal(parse(big, &s, field, err), SIM_EINVAL);
	assert_string_equal(field, "label");
}

static void test_canonical_round_trip(void **state)
{
	(void)state;
	const char *in[] = {
		"{\"label\": \"x\", \"fatigue\": \"mild\", \"activity\": \"walk\", \"sex\": \"female\", \"hbe\": "
		"{\"com_m\": [0.04, 0.05, 0], \"mass_kg\": 2}}",
		"{\"sex\": \"male\", \"activity\": \"prone\", \"hbe\": {\"preset\": \"ach\"}, \"strength_percentile\": 5}",
		"{\"sex\": \"male\", \"activity\": \"run\"}",
	};
	for (size_t i = 0; i < sizeof in / sizeof in[0]; i++) {
		struct sim_setup a, b;
		assert_int_equal(parse(in[i], &a, NULL, NULL), 0);
		char *t = sim_setup_to_json(&a);
		assert_non_null(t);
		assert_int_equal(parse(t, &b, NULL, NULL), 0);
		char *t2 = sim_setup_to_json(&b);
		assert_string_equal(t, t2);
		assert_true(memcmp(&a.hbe, &b.hbe, sizeof a.hbe) == 0);
		free(t);
		free(t2);
	}
	/* key order and spacing do not matter */
	struct sim_setup a, b;
	parse("{\"sex\": \"male\", \"activity\": \"walk\", \"fatigue\": \"severe\"}", &a, NULL, NULL);
	parse("{\"fatigue\":\"severe\",\"activity\":\"walk\",\"sex\":\"male\"}", &b, NULL, NULL);
	char *ta = sim_setup_to_json(&a), *tb = sim_setup_to_json(&b);
	assert_string_equal(ta, tb);
	free(ta);
	free(tb);
}

/* cmc.min_control: default 0.02 and then absent from the canonical text
 * (so every setup before it keeps its bytes); 0..0.1 kept and written;
 * anything else refused naming the field. */
static void test_min_control(void **state)
{
	(void)state;
	struct sim_setup s;
	char field[SIM_NAME_LEN], err[SIM_ERR_LEN];
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"stand\"}", &s, NULL, NULL), 0);
	assert_true(s.min_control == 0.02);
	char *t = sim_setup_to_json(&s);
	assert_null(strstr(t, "cmc"));
	free(t);
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"stand\", \"cmc\": {\"min_control\": 0.02}}", &s,
			       NULL, NULL),
			 0);
	t = sim_setup_to_json(&s);
	assert_null(strstr(t, "cmc"));
	free(t);
	const double ok[] = {0, 0.01, 0.1};
	for (int i = 0; i < 3; i++) {
		char j[128];
		snprintf(j, sizeof j, "{\"sex\": \"male\", \"activity\": \"walk\", \"cmc\": {\"min_control\": %g}}", ok[i]);
		assert_int_equal(parse(j, &s, NULL, NULL), 0);
		assert_true(s.min_control == ok[i]);
		t = sim_setup_to_json(&s);
		assert_non_null(strstr(t, "\"cmc\":{\"min_control\":"));
		struct sim_setup b;
		assert_int_equal(parse(t, &b, NULL, NULL), 0);
		assert_true(b.min_control == ok[i]);
		free(t);
	}
	const char *bad[][2] = {
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"cmc\": {\"min_control\": 0.11}}", "cmc.min_control"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"cmc\": {\"min_control\": -0.01}}", "cmc.min_control"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"cmc\": {\"min_control\": \"x\"}}", "cmc.min_control"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"cmc\": {\"floor\": 0}}", "cmc.floor"},
		{"{\"sex\": \"male\", \"activity\": \"walk\", \"cmc\": 0.02}", "cmc"},
	};
	for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
		assert_int_equal(parse(bad[i][0], &s, field, err), SIM_EINVAL);
		assert_string_equal(field, bad[i][1]);
	}
}

/* "fatigue_model": 3cc-day by default, 3cc-table1 on request, always in
 * the canonical text (so a stored setup says which model its run used),
 * anything else refused naming the field. */
static void test_fatigue_model(void **state)
{
	(void)state;
	struct sim_setup s, b;
	char field[SIM_NAME_LEN], err[SIM_ERR_LEN];
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"stand\"}", &s, NULL, NULL), 0);
	assert_int_equal(s.fatigue_model, SIM_FATIGUE_MODEL_DAY);
	char *t = sim_setup_to_json(&s);
	assert_non_null(strstr(t, "\"fatigue_model\":\"3cc-day\""));
	free(t);
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"stand\", \"fatigue_model\": \"3cc-table1\"}", &s,
			       NULL, NULL),
			 0);
	assert_int_equal(s.fatigue_model, SIM_FATIGUE_MODEL_TABLE1);
	t = sim_setup_to_json(&s);
	assert_non_null(strstr(t, "\"fatigue_model\":\"3cc-table1\""));
	assert_int_equal(parse(t, &b, NULL, NULL), 0);
	assert_int_equal(b.fatigue_model, SIM_FATIGUE_MODEL_TABLE1);
	free(t);
	const char *bad[] = {"\"3cc\"", "\"3CC-DAY\"", "1", "null", "[\"3cc-day\"]"};
	for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
		char j[160];
		snprintf(j, sizeof j, "{\"sex\": \"male\", \"activity\": \"walk\", \"fatigue_model\": %s}", bad[i]);
		assert_int_equal(parse(j, &s, field, err), SIM_EINVAL);
		assert_string_equal(field, "fatigue_model");
		assert_non_null(strstr(err, "3cc-table1"));
	}
	enum sim_fatigue_model m;
	for (int i = 0; i < SIM_NFATIGUE_MODELS; i++) {
		assert_int_equal(sim_fatigue_model_parse(sim_fatigue_model_name((enum sim_fatigue_model)i), &m), 0);
		assert_int_equal((int)m, i);
	}
}

static void test_hash64_reference_values(void **state)
{
	(void)state;
	/* published FNV-1a 64-bit test vectors */
	assert_true(sim_hash64("", 0, SIM_HASH64_INIT) == 0xcbf29ce484222325ULL);
	assert_true(sim_hash64("a", 1, SIM_HASH64_INIT) == 0xaf63dc4c8601ec8cULL);
	assert_true(sim_hash64("foobar", 6, SIM_HASH64_INIT) == 0x85944171f73967e8ULL);
	/* continuing a hash equals hashing the concatenation */
	assert_true(sim_hash64("bar", 3, sim_hash64("foo", 3, SIM_HASH64_INIT)) == 0x85944171f73967e8ULL);
}

/* A mission: segments with their own HBE, the first segment's activity,
 * canonical text round trip, and bad missions naming the field. */
static void test_mission(void **state)
{
	(void)state;
	struct sim_setup s, s2;
	char field[SIM_NAME_LEN], err[SIM_ERR_LEN];
	const char *j = "{\"sex\": \"male\", \"hbe\": {\"preset\": \"ach-pvs14\"}, \"mission\": {\"segments\": ["
			"{\"activity\": \"walk\", \"duration_s\": 7200}, {\"activity\": \"prone\", \"duration_s\": 1800},"
			"{\"activity\": \"walk\", \"duration_s\": 900, \"hbe\": {\"mass_kg\": 0}}]}}";
	assert_int_equal(parse(j, &s, field, err), 0);
	assert_int_equal(s.nsegments, 3);
	assert_string_equal(s.activity, "walk");
	assert_true(s.segments[1].duration_s == 1800);
	assert_int_equal(s.segments[0].has_hbe, 0);
	assert_int_equal(s.segments[2].has_hbe, 1);
	assert_true(s.segments[2].hbe.mass_kg == 0);
	char *t = sim_setup_to_json(&s);
	assert_non_null(strstr(t, "\"mission\":{\"segments\":[{\"activity\":\"walk\",\"duration_s\":7200.0}"));
	assert_int_equal(parse(t, &s2, field, err), 0);
	char *t2 = sim_setup_to_json(&s2);
	assert_string_equal(t, t2);
	free(t);
	free(t2);
	/* no mission, no key: the text is as before */
	assert_int_equal(parse("{\"sex\": \"male\", \"activity\": \"walk\"}", &s, field, err), 0);
	t = sim_setup_to_json(&s);
	assert_null(strstr(t, "mission"));
	free(t);
	static const struct {
		const char *json, *field;
	} bad[] = {
		{"{\"sex\": \"male\", \"mission\": {\"segments\": []}}", "mission.segments"},
		{"{\"sex\": \"male\", \"mission\": {}}", "mission.segments"},
		{"{\"sex\": \"male\", \"mission\": []}", "mission"},
		{"{\"sex\": \"male\", \"mission\": {\"segments\": [{\"activity\": \"walk\", \"duration_s\": 60},"
		 "{\"activity\": \"walk\", \"duration_s\": 60}, {\"activity\": \"walk\", \"duration_s\": -5}]}}",
		 "mission.segments[2].duration_s"},
		{"{\"sex\": \"male\", \"mission\": {\"segments\": [{\"activity\": \"walk\", \"duration_s\": \"1h\"}]}}",
		 "mission.segments[0].duration_s"},
		{"{\"sex\": \"male\", \"mission\": {\"segments\": [{\"activity\": \"walk\", \"duration_s\": 80000},"
		 "{\"activity\": \"run\", \"duration_s\": 7000}]}}",
		 "mission.segments[1].duration_s"},
		{"{\"sex\": \"male\", \"mission\": {\"segments\": [{\"activity\": \"swim\", \"duration_s\": 60}]}}",
		 "mission.segments[0].activity"},
		{"{\"sex\": \"male\", \"mission\": {\"segments\": [{\"activity\": \"walk\", \"duration_s\": 60, "
		 "\"hbe\": {\"mass_kg\": 2}}]}}",
		 "mission.segments[0].hbe.com_m"},
		{"{\"sex\": \"male\", \"mission\": {\"segments\": [{\"activity\": \"walk\", \"duration_s\": 60, \"x\": 1}]}}",
		 "mission.segments[0].x"},
		{"{\"sex\": \"male\", \"activity\": \"run\", \"mission\": {\"segments\": [{\"activity\": \"walk\", "
		 "\"duration_s\": 60}]}}",
		 "activity"},
	};
	for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
		int rc = parse(bad[i].json, &s, field, err);
		if (rc != SIM_EINVAL || strcmp(field, bad[i].field) != 0)
			fail_msg("case %zu: rc %d field '%s' (want '%s'): %s", i, rc, field, bad[i].field, err);
	}
	/* 101 segments */
	char big[8192];
	size_t n = (size_t)snprintf(big, sizeof big, "{\"sex\": \"male\", \"mission\": {\"segments\": [");
	for (int i = 0; i < 101; i++)
		n += (size_t)snprintf(big + n, sizeof big - n, "%s{\"activity\": \"walk\", \"duration_s\": 1}", i ? "," : "");
	snprintf(big + n, sizeof big - n, "]}}");
	assert_int_equal(parse(big, &s, field, err), SIM_EINVAL);
	assert_string_equal(field, "mission.segments");
}

/* A mission's segments may name uploaded activities ("custom:NAME") with
 * their versions: kept per segment in the canonical text (none beside the
 * setup's activity), the setup's activity and version the first
 * segment's; bad names and versions name the segment's field. */
static void test_mission_custom(void **state)
{
	(void)state;
	struct sim_setup s, s2;
	char field[SIM_NAME_LEN], err[SIM_ERR_LEN];
	const char *j = "{\"sex\": \"female\", \"mission\": {\"segments\": ["
			"{\"activity\": \"custom:my-walk\", \"activity_version\": \"0123456789abcdef\", \"duration_s\": 60},"
			"{\"activity\": \"stand\", \"duration_s\": 30}, {\"activity\": \"custom:jog_2\", \"duration_s\": 5}]}}";
	assert_int_equal(parse(j, &s, field, err), 0);
	assert_string_equal(s.activity, "custom:my-walk");
	assert_string_equal(s.activity_version, "0123456789abcdef");
	assert_string_equal(s.segments[0].activity_version, "0123456789abcdef");
	assert_string_equal(s.segments[1].activity_version, "");
	assert_string_equal(s.segments[2].activity, "custom:jog_2");
	assert_string_equal(s.segments[2].activity_version, "");
	char *t = sim_setup_to_json(&s);
	assert_non_null(strstr(t, "{\"activity\":\"custom:my-walk\",\"duration_s\":60.0,\"activity_version\":"
				  "\"0123456789abcdef\"}"));
	assert_null(strstr(t, "\"activity\":\"custom:my-walk\",\"activity_version\"")); /* none at the top */
	assert_int_equal(parse(t, &s2, field, err), 0);
	char *t2 = sim_setup_to_json(&s2);
	assert_string_equal(t, t2);
	free(t);
	free(t2);
	/* the setup's version, when given, is the first segment's */
	assert_int_equal(parse("{\"sex\": \"female\", \"activity_version\": \"0123456789abcdef\", \"mission\": "
			       "{\"segments\": [{\"activity\": \"custom:a\", \"activity_version\": \"0123456789abcdef\", "
			       "\"duration_s\": 1}]}}",
			       &s, field, err),
			 0);
	static const struct {
		const char *json, *field;
	} bad[] = {
		{"{\"sex\": \"male\", \"mission\": {\"segments\": [{\"activity\": \"walk\", \"duration_s\": 1},"
		 "{\"activity\": \"custom:Bad\", \"duration_s\": 1}]}}",
		 "mission.segments[1].activity"},
		{"{\"sex\": \"male\", \"mission\": {\"segments\": [{\"activity\": \"custom:\", \"duration_s\": 1}]}}",
		 "mission.segments[0].activity"},
		{"{\"sex\": \"male\", \"mission\": {\"segments\": [{\"activity\": \"walk\", \"activity_version\": "
		 "\"0123456789abcdef\", \"duration_s\": 1}]}}",
		 "mission.segments[0].activity_version"},
		{"{\"sex\": \"male\", \"mission\": {\"segments\": [{\"activity\": \"custom:a\", \"activity_version\": "
		 "\"0123\", \"duration_s\": 1}]}}",
		 "mission.segments[0].activity_version"},
		{"{\"sex\": \"male\", \"activity_version\": \"0123456789abcdef\", \"mission\": {\"segments\": "
		 "[{\"activity\": \"custom:a\", \"duration_s\": 1}]}}",
		 "activity_version"},
	};
	for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
		int rc = parse(bad[i].json, &s, field, err);
		if (rc != SIM_EINVAL || strcmp(field, bad[i].field) != 0)
			fail_msg("case %zu: rc %d field '%s' (want '%s'): %s", i, rc, field, bad[i].field, err);
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_full_setup),
		cmocka_unit_test(test_defaults_and_presets),
		cmocka_unit_test(test_mass_zero_without_com),
		cmocka_unit_test(test_bad_setups_name_the_field),
		cmocka_unit_test(test_canonical_round_trip),
		cmocka_unit_test(test_min_control),
		cmocka_unit_test(test_fatigue_model),
		cmocka_unit_test(test_hash64_reference_values),
		cmocka_unit_test(test_mission),
		cmocka_unit_test(test_mission_custom),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
