/*
 * bench_mission.c -- missions: the full multi-rate check (10 minutes of
 * walking with the base HBE, male 50th: the multi-rate result against CMC
 * of every one of its ~490 cycles, within 0.005 in every muscle's M_F and
 * 0.5 % in the T1-C7 impulse per cycle at the end; `make test` runs the same
 * check over 2 minutes) and the wall time of a four-hour walking mission,
 * male and female (goal: 60 s on one core; HTAT_BENCH_REPEAT=3 takes the
 * best of 3, for a shared machine).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "sim.h"
#include "mission.h"

static double now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int prepare(enum sim_sex sex, enum sim_fatigue_model fm, double duration_s, struct sim_setup *s,
		   struct sim_prepared *pp, struct sim_mission_plan *plan, const char *md)
{
	char err[SIM_ERR_LEN], path[4096];
	sim_setup_defaults(s);
	s->sex = sex;
	s->fatigue_model = fm;
	snprintf(s->activity, sizeof s->activity, "walk");
	s->strength_percentile = 50;
	struct sim_hbe_preset *p = NULL;
	int n = 0;
	snprintf(path, sizeof path, "%s/hbe.json", md);
	if (sim_hbe_presets_load(path, &p, &n, err) != 0 || sim_hbe_preset_find(p, n, "ach-pvs14") == NULL) {
		fprintf(stderr, "bench_mission: presets: %s\n", err);
		return -1;
	}
	s->hbe = sim_hbe_preset_find(p, n, "ach-pvs14")->hbe;
	snprintf(s->hbe_preset, sizeof s->hbe_preset, "ach-pvs14");
	free(p);
	s->nsegments = 1;
	snprintf(s->segments[0].activity, sizeof s->segments[0].activity, "walk");
	s->segments[0].duration_s = duration_s;
	if (sim_prepare(md, s, NULL, NULL, pp, err) != 0 || sim_mission_plan_open(md, NULL, s, pp, plan, NULL, err) != 0) {
		fprintf(stderr, "bench_mission: %s\n", err);
		return -1;
	}
	return 0;
}

int main(void)
{
	const char *md = getenv("HTAT_MODELS") ? getenv("HTAT_MODELS") : HTAT_MODELS_DIR;
	char err[SIM_ERR_LEN];
	struct sim_setup s;
	struct sim_prepared pp;
	struct sim_mission_plan plan;
	struct sim_mission_opts o;
	int bad = 0;
	setvbuf(stdout, NULL, _IOLBF, 0); /* each figure as it is measured */

	/* the check: whole cycles of about 10 minutes */
	if (prepare(SIM_MALE, SIM_FATIGUE_MODEL_DAY, 600, &s, &pp, &plan, md) != 0)
		return 1;
	struct sim_cmc_out *one = NULL;
	struct sim_cmc_opts co;
	sim_cmc_opts_default(&co);
	if (sim_cmc_run(pp.model, &s.hbe, pp.activity, NULL, &co, &one, err) != 0) {
		fprintf(stderr, "bench_mission: %s\n", err);
		return 1;
	}
	double T = one->t[one->nframes - 1] - one->t[0];
	sim_cmc_out_free(one);
	plan.segs[0].duration_s = round(600 / T) * T;
	sim_mission_opts_default(&o);
	o.cmc.fatigue[0] = pp.fatigue[0], o.cmc.fatigue[1] = pp.fatigue[1]; /* the default model, 3cc-day */
	struct sim_mission_result *mr = NULL, *ec = NULL;
	double t0 = now();
	if (sim_mission_run(pp.model, plan.segs, 1, pp.mf0, &o, &mr, err) != 0) {
		fprintf(stderr, "bench_mission: %s\n", err);
		return 1;
	}
	double t1 = now();
	o.every_cycle = 1;
	if (sim_mission_run(pp.model, plan.segs, 1, pp.mf0, &o, &ec, err) != 0) {
		fprintf(stderr, "bench_mission: %s\n", err);
		return 1;
	}
	double t2 = now();
	double dmf = 0;
	for (int k = 0; k < pp.model->nmuscles; k++)
		dmf = fmax(dmf, fabs(mr->mf[k] - ec->mf[k]));
	double a = mr->rows[mr->nrows - 1].t1c7_impulse_per_cycle_Ns, b = ec->rows[ec->nrows - 1].t1c7_impulse_per_cycle_Ns;
	double di = fabs(a / b - 1);
	printf("multi-rate check, %.1f s walk (male, ach-pvs14, 3cc-day): %ld vs %ld CMC cycles, %.1f vs %.1f s; max |dM_F| "
	       "%.5f (limit 0.005); impulse per cycle at the end %.3f vs %.3f N s, %.4f %% (limit 0.5 %%): %s\n",
	       plan.segs[0].duration_s, mr->cmc_cycles, ec->cmc_cycles, t1 - t0, t2 - t1, dmf, a, b, 100 * di,
	       dmf <= 0.005 && di <= 0.005 ? "ok" : "FAILED");
	bad |= !(dmf <= 0.005 && di <= 0.005);
	sim_mission_result_free(mr);
	sim_mission_result_free(ec);

	sim_mission_plan_close(&plan);
	sim_prepared_close(&pp);

	/* four hours of walking, male and female: the best of HTAT_BENCH_REPEAT
	 * (default 1) runs each, and the machine's load beside it */
	const char *rep = getenv("HTAT_BENCH_REPEAT");
	int nrep = rep && atoi(rep) > 0 ? atoi(rep) : 1;
	for (int run = 0; run < 4; run++) {
		int sex = run % 2;
		enum sim_fatigue_model fm = run < 2 ? SIM_FATIGUE_MODEL_DAY : SIM_FATIGUE_MODEL_TABLE1;
		enum sim_sex sx = sex ? SIM_FEMALE : SIM_MALE;
		if (prepare(sx, fm, 14400, &s, &pp, &plan, md) != 0)
			return 1;
		o.every_cycle = 0;
		o.cmc.fatigue[0] = pp.fatigue[0], o.cmc.fatigue[1] = pp.fatigue[1];
		double best = HUGE_VAL;
		for (int i = 0; i < nrep; i++) {
			t0 = now();
			if (sim_mission_run(pp.model, plan.segs, 1, pp.mf0, &o, &mr, err) != 0) {
				fprintf(stderr, "bench_mission: %s\n", err);
				return 1;
			}
			t1 = now();
			best = fmin(best, t1 - t0);
			if (i + 1 < nrep)
				sim_mission_result_free(mr);
		}
		double load[3] = {0, 0, 0};
		FILE *la = fopen("/proc/loadavg", "r");
		if (la != NULL) {
			if (fscanf(la, "%lf %lf %lf", &load[0], &load[1], &load[2]) != 3)
				load[0] = load[1] = load[2] = 0;
			fclose(la);
		}
		printf("four-hour walking mission (%s, ach-pvs14, %s): %.1f s wall (best of %d; goal 60 s; load average %.2f), "
		       "%ld CMC cycles, %d timeline rows; strength left ext %.3f flex %.3f\n",
		       sex ? "female" : "male", sim_fatigue_model_name(fm), best, nrep, load[0], mr->cmc_cycles, mr->nrows,
		       mr->final_extension_strength_fraction, mr->final_flexion_strength_fraction);
		sim_mission_result_free(mr);
		sim_mission_plan_close(&plan);
		sim_prepared_close(&pp);
	}
	return bad;
}
