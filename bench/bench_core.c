/*
 * bench_core.c -- timings of the core operations later issues put on the
 * hot path: curve evaluation, the bridge's state/forward/moment arms/
 * reactions, and one strength linear program. Prints one line per figure;
 * nothing here asserts speed.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "sim.h"

static double now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

#define REPORT(name, n, t0) printf("%-40s %10.3f us/op  (%d ops)\n", name, 1e6 * (now() - (t0)) / (n), (n))

int main(void)
{
	char err[SIM_ERR_LEN];
	struct sim_model *m = sim_model_load(HTAT_MODELS_DIR "/hyoid.json", err);
	if (m == NULL) {
		fprintf(stderr, "bench: %s\n", err);
		return 1;
	}
	struct sim_curves *c = sim_curves_new(&m->curves, err);
	volatile double sink = 0;
	double t0 = now();
	int n = 1000000;
	for (int i = 0; i < n; i++)
		sink += sim_curve_fl(c, 0.5 + (i % 1000) * 1e-3, NULL) + sim_curve_fv(c, -1 + (i % 1000) * 2e-3, NULL);
	REPORT("curves: fL + fV", n, t0);

	struct sim_mbs *b = sim_mbs_new(m, NULL, err);
	if (b == NULL) {
		fprintf(stderr, "bench: %s\n", err);
		return 1;
	}
	int nc = sim_mbs_ncoords(b), nm = sim_mbs_nmuscles(b), nj = sim_mbs_njoints(b);
	double q[SIM_MAX_COORDS] = {0}, u[SIM_MAX_COORDS] = {0}, qdd[SIM_MAX_COORDS], h[SIM_MAX_COORDS];
	double *f = calloc((size_t)nm, sizeof *f), *R = calloc((size_t)(nc * nm), sizeof *R);
	double *L = calloc((size_t)nm, sizeof *L), *V = calloc((size_t)nm, sizeof *V);
	double *rx = calloc((size_t)(6 * nj), sizeof *rx), M[SIM_MAX_COORDS * SIM_MAX_COORDS];
	for (int k = 0; k < nm; k++)
		f[k] = 10;
	n = 2000;
	t0 = now();
	for (int i = 0; i < n; i++) {
		q[0] = 0.1 * sin(i * 0.01);
		u[0] = 0.1 * cos(i * 0.01);
		sim_mbs_set_state(b, i * 1e-3, q, u, NULL);
	}
	REPORT("mbs: set_state", n, t0);
	t0 = now();
	for (int i = 0; i < n; i++)
		sim_mbs_muscle_lengths(b, L, V);
	REPORT("mbs: 72 muscle lengths + velocities", n, t0);
	t0 = now();
	for (int i = 0; i < n; i++)
		sim_mbs_moment_arms(b, R);
	REPORT("mbs: 6 x 72 moment arms", n, t0);
	t0 = now();
	for (int i = 0; i < n; i++) {
		sim_mbs_mass_matrix(b, M);
		sim_mbs_bias(b, h);
	}
	REPORT("mbs: mass matrix + bias", n, t0);
	t0 = now();
	for (int i = 0; i < n; i++)
		sim_mbs_forward(b, f, NULL, qdd, NULL);
	REPORT("mbs: forward dynamics", n, t0);
	t0 = now();
	for (int i = 0; i < n; i++)
		sim_mbs_reactions(b, f, NULL, rx, NULL, NULL);
	REPORT("mbs: forward + 8 joint reactions", n, t0);

	struct sim_strength_ctx *s = sim_strength_new(m, err);
	struct sim_strength st;
	n = 200;
	t0 = now();
	for (int i = 0; i < n; i++)
		sim_strength_eval(s, 1.0 + 1e-3 * i, 1.0, 1, 1, &st, NULL);
	REPORT("strength: two LPs (extension+flexion)", n, t0);
	n = 5;
	t0 = now();
	for (int i = 0; i < n; i++)
		sim_strength_fit(s, 52, 20, 1, 1, 1e-9, &st, NULL);
	REPORT("strength: fit to targets (1e-9)", n, t0);
	(void)sink;
	sim_strength_free(s);
	free(f), free(R), free(L), free(V), free(rx);
	sim_mbs_free(b);
	sim_curves_free(c);
	sim_model_free(m);
	return 0;
}
