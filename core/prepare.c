/*
 * prepare.c -- everything one run needs, built from a setup and the models
 * directory: the subject's model with the percentile's strength, the
 * fatigue level's initial state, the activity, and a content version of
 * every file used.
 *
 * Shared by `htat-sim run` and the tests so both build a run the same way.
 * Reads model files only; writes nothing; no globals.
 */
#include "sim_int.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void sim_prepared_close(struct sim_prepared *p)
{
	if (p == NULL)
		return;
	sim_model_free(p->model);
	sim_activity_free(p->activity);
	free(p->mf0);
	memset(p, 0, sizeof *p);
}

int sim_prepare(const char *md, const struct sim_setup *s, const char *model_file, const char *activity_file,
		struct sim_prepared *out, char *err)
{
	char path[4096];
	int rc = 0;
	struct sim_strength_ctx *sc = NULL;
	struct sim_fatigue_table ft;
	memset(out, 0, sizeof *out);
	memset(&ft, 0, sizeof ft);
	out->version = SIM_HASH64_INIT;
	if (model_file && (s->stature_m > 0 || s->body_mass_kg > 0))
		return sim_error(err, SIM_EINVAL, "%s: a model file runs as it is (no subject scaling)",
				 s->stature_m > 0 ? "stature_m" : "body_mass_kg");
	if (model_file) {
		out->model = sim_model_open(model_file, out->model_warning, err);
		if (out->model == NULL)
			return SIM_EINVAL;
		out->version = sim_hash_file(model_file, out->version);
	} else {
		snprintf(path, sizeof path, "%s/hyoid.json", md);
		struct sim_model *base = sim_model_load(path, err);
		if (base == NULL)
			return SIM_EIO;
		out->version = sim_hash_file(path, out->version);
		struct sim_subject *all = NULL;
		int n = 0;
		snprintf(path, sizeof path, "%s/subjects.json", md);
		out->version = sim_hash_file(path, out->version);
		rc = sim_subjects_load(path, &all, &n, err);
		const struct sim_subject *f = rc == 0 ? sim_subject_find(all, n, s->sex) : NULL;
		if (f == NULL) {
			if (rc == 0)
				rc = sim_error(err, SIM_ENOTFOUND, "%s: no %s subject", path, sim_sex_name(s->sex));
			free(all);
			sim_model_free(base);
			return rc;
		}
		out->subject = *f;
		free(all);
		/* a person of the setup's size, else the sex's subject */
		if (s->stature_m > 0)
			out->subject.stature_m = s->stature_m;
		if (s->body_mass_kg > 0)
			out->subject.mass_kg = s->body_mass_kg;
		out->model = sim_subject_scale(base, out->subject.stature_m, out->subject.mass_kg, err);
		sim_model_free(base);
		if (out->model == NULL)
			return SIM_EINVAL;
	}
	snprintf(path, sizeof path, "%s/hbe.json", md);
	out->version = sim_hash_file(path, out->version);
	/* the fatigue model's constants; their file is part of what a run is of */
	snprintf(path, sizeof path, "%s/fatigue_models.json", md);
	out->version = sim_hash_file(path, out->version);
	if ((rc = sim_fatigue_models_load(path, s->fatigue_model, out->fatigue, err)) != 0)
		goto fail;
	if (s->fatigue_model == SIM_FATIGUE_MODEL_DAY)
		out->fatigue[0].floor = out->fatigue[1].floor = s->min_control;
	snprintf(path, sizeof path, "%s/fatigue_levels.json", md);
	out->version = sim_hash_file(path, out->version);

	sc = sim_strength_new(out->model, err);
	if (sc == NULL) {
		rc = SIM_EINVAL;
		goto fail;
	}
	if (model_file)
		rc = sim_strength_eval(sc, 1, 1, 1, 1, &out->strength, err);
	else
		rc = sim_strength_fit(sc, sim_strength_target(s->sex, SIM_EXTENSION, s->strength_percentile),
				      sim_strength_target(s->sex, SIM_FLEXION, s->strength_percentile), 1, 1, 1e-9,
				      &out->strength, err);
	if (rc != 0)
		goto fail;
	if (s->fatigue != SIM_FATIGUE_NONE) {
		/* the committed table is the 50th percentile subjects'; any other
		 * percentile or size, or a model of the user's, derives its own */
		if (!model_file && s->strength_percentile == 50 && s->stature_m == 0 && s->body_mass_kg == 0)
			rc = sim_fatigue_table_load(path, s->sex, &ft, err);
		else
			rc = sim_fatigue_table_derive(sc, out->strength.extensor_scale, out->strength.flexor_scale, &ft,
						      err);
		if (rc != 0)
			goto fail;
	}
	sim_model_scale_strength(out->model, out->strength.extensor_scale, out->strength.flexor_scale);
	out->mf_extensor = ft.extensor.f[s->fatigue];
	out->mf_flexor = ft.flexor.f[s->fatigue];
	out->mf0 = calloc((size_t)out->model->nmuscles + 1, sizeof *out->mf0);
	if (out->mf0 == NULL) {
		rc = sim_error(err, SIM_ENOMEM, "prepare: out of memory");
		goto fail;
	}
	for (int k = 0; k < out->model->nmuscles; k++)
		out->mf0[k] = out->model->muscles[k].group == SIM_GROUP_EXTENSOR ? out->mf_extensor : out->mf_flexor;

	if (activity_file)
		snprintf(path, sizeof path, "%s", activity_file);
	else
		snprintf(path, sizeof path, "%s/activities/%s.sto", md, s->activity);
	out->version = sim_hash_file(path, out->version);
	out->activity = sim_activity_load(path, out->model, model_file ? 0 : out->model->stature_m, err);
	if (out->activity == NULL) {
		rc = SIM_EINVAL;
		goto fail;
	}
	/* a non-default control floor is part of what the run is of */
	if (s->min_control != SIM_MIN_CONTROL_DEFAULT) {
		char mc[64];
		int n = snprintf(mc, sizeof mc, "cmc.min_control=%.17g", s->min_control);
		out->version = sim_hash64(mc, (size_t)n, out->version);
	}
	sim_strength_free(sc);
	return 0;
fail:
	sim_strength_free(sc);
	sim_prepared_close(out);
	return rc;
}
