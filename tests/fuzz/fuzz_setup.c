/*
 * fuzz_setup.c -- libFuzzer target of the setup parser (core/setup.c).
 *
 * Input: any bytes, given to sim_setup_parse() as a JSON document, with
 * the HBE presets of models/hbe.json (loaded once).  Properties: no crash,
 * leak or undefined behaviour; an error names a field and a message; and a
 * setup that parses is canonical: sim_setup_to_json() of it parses again,
 * to a setup whose canonical text is byte for byte the same.
 */
#include <string.h>

#include "fuzz.h"
#include "sim.h"

static struct sim_hbe_preset *presets; /* models/hbe.json, loaded once */
static int npresets;

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	(void)argc, (void)argv;
	char err[SIM_ERR_LEN];
	const char *dir = getenv("HTAT_MODELS");
	char path[4096];
	snprintf(path, sizeof path, "%s/hbe.json", dir != NULL ? dir : HTAT_MODELS_DIR);
	if (sim_hbe_presets_load(path, &presets, &npresets, err) != 0) {
		fprintf(stderr, "fuzz_setup: %s\n", err);
		exit(1);
	}
	return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct sim_setup s, s2;
	char field[SIM_NAME_LEN], err[SIM_ERR_LEN];
	memset(field, 'x', sizeof field);
	err[0] = '\0';
	int rc = sim_setup_parse((const char *)data, size, presets, npresets, &s, field, err);
	FUZZ_CHECK(memchr(field, '\0', sizeof field) != NULL);
	if (rc != 0) {
		FUZZ_CHECK(rc == SIM_EINVAL || rc == SIM_EPARSE);
		FUZZ_CHECK(memchr(err, '\0', sizeof err) != NULL && err[0] != '\0');
		return 0;
	}
	char *t1 = sim_setup_to_json(&s);
	FUZZ_CHECK(t1 != NULL);
	rc = sim_setup_parse(t1, strlen(t1), presets, npresets, &s2, field, err);
	if (rc != 0)
		fprintf(stderr, "canonical text %s does not parse: %s\n", t1, err);
	FUZZ_CHECK(rc == 0);
	char *t2 = sim_setup_to_json(&s2);
	FUZZ_CHECK(t2 != NULL);
	if (strcmp(t1, t2) != 0)
		fprintf(stderr, "canonical text changed:\n  %s\n  %s\n", t1, t2);
	FUZZ_CHECK(strcmp(t1, t2) == 0);
	free(t1);
	free(t2);
	return 0;
}
