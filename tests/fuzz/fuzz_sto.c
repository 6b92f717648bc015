/*
 * fuzz_sto.c -- libFuzzer target of the OpenSim storage reader
 * (sim_sto_parse in core/sto.c).
 *
 * Input: any bytes as the text of a .sto/.mot file.  Properties: no crash,
 * leak or undefined behaviour; NULL comes with a message and errno set to
 * a SIM_E* magnitude; a table has the shape it claims (nrows x ncols
 * finite numbers, ncols labels).
 */
#include <errno.h>
#include <math.h>
#include <string.h>

#include "fuzz.h"
#include "sim.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	char err[SIM_ERR_LEN];
	err[0] = '\0';
	errno = 0;
	struct sim_table *t = sim_sto_parse((const char *)data, size, "fuzz.sto", err);
	if (t == NULL) {
		FUZZ_CHECK(errno == -SIM_EPARSE || errno == -SIM_EINVAL || errno == -SIM_ENOMEM);
		FUZZ_CHECK(err[0] != '\0' && memchr(err, '\0', sizeof err) != NULL);
		return 0;
	}
	FUZZ_CHECK(t->ncols >= 0 && t->nrows >= 0);
	FUZZ_CHECK(memchr(t->name, '\0', sizeof t->name) != NULL);
	for (int c = 0; c < t->ncols; c++)
		FUZZ_CHECK(t->labels[c] != NULL);
	for (long i = 0; i < (long)t->ncols * t->nrows; i++)
		FUZZ_CHECK(isfinite(t->data[i]));
	sim_table_free(t);
	return 0;
}
