/*
 * mbs_stub.c -- stand-ins for core/mbs.cpp (the Simbody bridge) in the fuzz
 * binaries.  The fuzz targets exercise parsers only; strength.c, which they
 * link for sim_fatigue_parse(), also calls the bridge, so these symbols
 * must exist, but reaching one of them from a fuzz target is a bug of the
 * target: they abort.  Nothing else links this file.
 */
#include <stdlib.h>

#include "sim.h"

struct sim_mbs *sim_mbs_new(const struct sim_model *m, const struct sim_hbe *hbe, char *err)
{
	(void)m, (void)hbe, (void)err;
	abort();
}

void sim_mbs_free(struct sim_mbs *b)
{
	if (b != NULL)
		abort();
}

int sim_mbs_njoints(const struct sim_mbs *b)
{
	(void)b;
	abort();
}

int sim_mbs_joint_index(const struct sim_mbs *b, int k)
{
	(void)b, (void)k;
	abort();
}

void sim_mbs_muscle_lengths(struct sim_mbs *b, double *len, double *vel)
{
	(void)b, (void)len, (void)vel;
	abort();
}

void sim_mbs_joint_moment_arms(struct sim_mbs *b, double *R)
{
	(void)b, (void)R;
	abort();
}

void sim_mbs_joint_point_force(struct sim_mbs *b, int body, const double p[3], const double F[3], double *g)
{
	(void)b, (void)body, (void)p, (void)F, (void)g;
	abort();
}
