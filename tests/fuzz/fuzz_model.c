/*
 * fuzz_model.c -- libFuzzer target of the model loader (sim_model_parse
 * in core/model.c).
 *
 * Input: any bytes as the JSON text of a model file.  Properties: no
 * crash, leak or undefined behaviour; NULL comes with a message; a model
 * that parses survives sim_model_validate() (whatever it answers, with a
 * message when it refuses), a deep copy and its JSON text; and one that
 * validates can be posed and its muscles' path lengths computed.
 */
#include <string.h>

#include "fuzz.h"
#include "sim.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	char err[SIM_ERR_LEN];
	err[0] = '\0';
	struct sim_model *m = sim_model_parse((const char *)data, size, err);
	if (m == NULL) {
		FUZZ_CHECK(err[0] != '\0' && memchr(err, '\0', sizeof err) != NULL);
		return 0;
	}
	err[0] = '\0';
	int rc = sim_model_validate(m, err);
	FUZZ_CHECK(memchr(err, '\0', sizeof err) != NULL);
	FUZZ_CHECK(rc == 0 || err[0] != '\0');
	if (rc == 0 && m->nbodies > 0) {
		/* a valid model can be posed (plain C forward kinematics) */
		double (*R)[9] = calloc((size_t)m->nbodies, sizeof *R);
		double (*p)[3] = calloc((size_t)m->nbodies, sizeof *p);
		FUZZ_CHECK(R != NULL && p != NULL);
		sim_model_pose(m, NULL, R, p);
		for (int k = 0; k < m->nmuscles; k++)
			(void)sim_model_path_length(m, k, (const double (*)[9])R, (const double (*)[3])p);
		free(R);
		free(p);
	}
	struct sim_model *d = sim_model_dup(m);
	sim_model_free(d);
	char *j = sim_model_to_json(m);
	free(j);
	sim_model_free(m);
	return 0;
}
