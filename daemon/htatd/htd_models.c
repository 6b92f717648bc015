/*
 * htd_models.c -- what htatd itself reads from models/: the HBE presets and
 * the subjects, used to check setups before they are queued and to answer
 * GET /api/v1/options, and the activity frames of models/frames/ (derived
 * by `htat-sim frames`) that answer GET /api/v1/activities/{name}/frames.
 *
 * The checks are core's (sim_setup_parse), so a setup that htatd accepts is
 * one htat-sim accepts.  Everything is read once, at start-up; a request
 * only formats what is in memory (the HBE's point is a few multiplications
 * per frame).  Nothing here builds a model, runs a simulation, links
 * Simbody (only core's contract: CORE_CONTRACT) or touches the database.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "htd.h"
#include "sim.h"
#include "metric.h"

#define HTD_MAX_ACTIVITIES 8

/* One built-in activity drawn for one sex, read at start-up. */
struct htd_frames {
	struct sim_frames *f;        /* NULL when the file could not be used */
	struct sim_frames_info info; /* its subject and model version */
	char err[BASE_ERR_LEN];      /* why not, when f is NULL */
};

/* Read models_dir/frames/ACTIVITY-SEX.json into *fr and check that it is
 * the activity's and the sex's and derived from the models as they are
 * now (the model version sim_prepare would give).  A file that is missing
 * or stale leaves fr->f NULL and the reason in fr->err: htatd still serves
 * everything else, and says why when the frames are asked for. */
static void frames_load(const char *dir, const char *activity, enum sim_sex sex, unsigned long long version,
			struct htd_frames *fr)
{
	char fdir[PATH_MAX], path[PATH_MAX], e[SIM_ERR_LEN];
	snprintf(fdir, sizeof fdir, "%s/frames", dir);
	if (sim_frames_path(fdir, activity, sex, path, sizeof path) != 0) {
		snprintf(fr->err, sizeof fr->err, "%s: path too long", fdir);
		return;
	}
	if (sim_frames_load(path, &fr->f, &fr->info, e) != 0) {
		snprintf(fr->err, sizeof fr->err, "%s", e);
	} else if (strcmp(fr->info.activity, activity) != 0 || fr->info.sex != sex) {
		/* Formatted through e: GCC's -Wrestrict cannot tell at -O1 that
		 * fr->info.activity and fr->err do not overlap. */
		snprintf(e, sizeof e, "%s: holds %s/%s", path, fr->info.activity, sim_sex_name(fr->info.sex));
		snprintf(fr->err, sizeof fr->err, "%s", e);
	} else if (fr->info.model_version != version) {
		snprintf(fr->err, sizeof fr->err,
			 "%s: derived from model version %016llx, the models are %016llx now (run make models)", path,
			 fr->info.model_version, version);
	} else {
		return;
	}
	sim_frames_free(fr->f);
	fr->f = NULL;
	base_log_warn("frames: %s", fr->err);
}

struct htd_models {
	struct sim_hbe_preset *presets; /* models/hbe.json */
	int npresets;
	struct sim_subject *subjects; /* models/subjects.json */
	int nsubjects;
	struct sim_pop_fit fits[2]; /* models/population.json: the subject range, the sampler */
	json_t *strength_fraction; /* fatigue level -> fraction of baseline strength */
	char dir[PATH_MAX];        /* models_dir */
	struct htd_frames frames[2][HTD_MAX_ACTIVITIES]; /* [sex][activity]: models/frames/ */
	struct sim_coord_range *ranges; /* models/hyoid.json's master coordinates */
	int nranges;
};

const struct sim_coord_range *htd_models_ranges(struct htd_models *m, int *n)
{
	*n = m->nranges;
	return m->ranges;
}

/* Load the presets, subjects and fatigue levels of models_dir. */
struct htd_models *htd_models_load(const char *dir, char *err)
{
	char path[PATH_MAX], e[SIM_ERR_LEN];
	struct htd_models *m = base_xcalloc(1, sizeof *m);
	snprintf(m->dir, sizeof m->dir, "%s", dir);
	snprintf(path, sizeof path, "%s/hbe.json", dir);
	if (sim_hbe_presets_load(path, &m->presets, &m->npresets, e) != 0) {
		snprintf(err, BASE_ERR_LEN, "%s", e);
		goto fail;
	}
	snprintf(path, sizeof path, "%s/subjects.json", dir);
	if (sim_subjects_load(path, &m->subjects, &m->nsubjects, e) != 0) {
		snprintf(err, BASE_ERR_LEN, "%s", e);
		goto fail;
	}
	snprintf(path, sizeof path, "%s/population.json", dir);
	if (sim_population_load(path, m->fits, e) != 0) {
		snprintf(err, BASE_ERR_LEN, "%s", e);
		goto fail;
	}
	snprintf(path, sizeof path, "%s/fatigue_levels.json", dir);
	json_error_t je;
	json_t *fl = json_load_file(path, 0, &je);
	if (!fl || !json_is_object(json_object_get(fl, "strength_fraction"))) {
		snprintf(err, BASE_ERR_LEN, "%s: %s", path, fl ? "no strength_fraction object" : je.text);
		json_decref(fl);
		goto fail;
	}
	m->strength_fraction = json_incref(json_object_get(fl, "strength_fraction"));
	json_decref(fl);
	/* the ranges of motion an uploaded activity is checked against */
	snprintf(path, sizeof path, "%s/hyoid.json", dir);
	if (sim_model_ranges_load(path, &m->ranges, &m->nranges, e) != 0) {
		snprintf(err, BASE_ERR_LEN, "%s", e);
		goto fail;
	}
	for (int a = 0; sim_activity_names[a] && a < HTD_MAX_ACTIVITIES; a++) {
		unsigned long long version = sim_frames_model_version(dir, sim_activity_names[a]);
		for (int sx = SIM_FEMALE; sx <= SIM_MALE; sx++)
			frames_load(dir, sim_activity_names[a], (enum sim_sex)sx, version, &m->frames[sx][a]);
	}
	return m;
fail:
	htd_models_free(m);
	return NULL;
}

/* Free; NULL is a no-op. */
void htd_models_free(struct htd_models *m)
{
	if (!m)
		return;
	for (int i = 0; i < 2; i++)
		for (int k = 0; k < HTD_MAX_ACTIVITIES; k++)
			sim_frames_free(m->frames[i][k].f);
	free(m->presets);
	free(m->subjects);
	free(m->ranges);
	json_decref(m->strength_fraction);
	free(m);
}

const struct sim_pop_fit *htd_models_fits(struct htd_models *m)
{
	return m->fits;
}

/* Check one setup with core's parser and make its canonical form. */
int htd_models_check(struct htd_models *m, json_t *setup, char **canonical, char hash[17], char *field,
		     size_t fieldlen, char *err)
{
	char f[SIM_NAME_LEN] = "", e[SIM_ERR_LEN] = "";
	char *text = json_dumps(setup, JSON_COMPACT);
	if (!text)
		base_fatalx("htd_models_check: cannot encode a setup");
	struct sim_setup s;
	int rc = sim_setup_parse(text, strlen(text), m->presets, m->npresets, &s, f, e);
	if (rc == 0)
		rc = sim_setup_check_subject(&s, m->fits, f, e);
	free(text);
	if (rc != 0) {
		snprintf(field, fieldlen, "%s", f);
		snprintf(err, BASE_ERR_LEN, "%s", e);
		return -1;
	}
	char *c = sim_setup_to_json(&s);
	if (!c)
		base_fatalx("htd_models_check: out of memory");
	snprintf(hash, 17, "%016llx", sim_hash64(c, strlen(c), SIM_HASH64_INIT));
	*canonical = c;
	return 0;
}

static json_t *vec(const double *v, int n)
{
	json_t *a = json_array();
	for (int i = 0; i < n; i++)
		json_array_append_new(a, json_real(v[i]));
	return a;
}

/* sexes[] of the options: each sex's 50th-percentile subject and the
 * ranges of stature and mass accepted (ANSUR II +-4 SD, shown inside). */
static json_t *options_sexes(struct htd_models *m)
{
	json_t *sexes = json_array();
	for (int i = 0; i < m->nsubjects; i++) {
		const struct sim_subject *s = &m->subjects[i];
		double smin, smax, mmin, mmax;
		sim_pop_range(&m->fits[s->sex], SIM_POP_RANGE_SD, &smin, &smax, &mmin, &mmax);
		/* shown inside the accepted range: mm and 0.1 kg */
		smin = ceil(smin * 1000) / 1000, smax = floor(smax * 1000) / 1000;
		mmin = ceil(mmin * 10) / 10, mmax = floor(mmax * 10) / 10;
		json_array_append_new(sexes, json_pack("{s:s, s:s, s:f, s:f, s:[ff], s:[ff]}", "id", sim_sex_name(s->sex),
						       "subject", s->id, "stature_m", s->stature_m, "body_mass_kg",
						       s->mass_kg, "stature_range_m", smin, smax, "body_mass_range_kg",
						       mmin, mmax));
	}
	return sexes;
}

/* activities[], fatigue_levels[] and hbe_presets[] of the options. */
static json_t *options_activities(void)
{
	static const char *const activity_label[][2] = {
		{"walk", "Walking: one gait cycle (right heel strike to right heel strike)"},
		{"run", "Running: one representative stride"},
		{"prone", "Prone shooting: 1 s static posture propped on the elbows, head raised to the sight"},
		{"stand", "Standing still: 1 s, upright torso, neutral neck (a baseline and rest)"},
	};
	json_t *acts = json_array();
	for (int i = 0; sim_activity_names[i]; i++) {
		const char *label = sim_activity_names[i];
		for (size_t k = 0; k < sizeof activity_label / sizeof activity_label[0]; k++)
			if (strcmp(activity_label[k][0], sim_activity_names[i]) == 0)
				label = activity_label[k][1];
		json_array_append_new(acts, json_pack("{s:s, s:s}", "id", sim_activity_names[i], "label", label));
	}
	return acts;
}

static json_t *options_levels(struct htd_models *m)
{
	json_t *levels = json_array();
	for (int l = SIM_FATIGUE_NONE; l <= SIM_FATIGUE_SEVERE; l++) {
		const char *name = sim_fatigue_name((enum sim_fatigue_level)l);
		json_t *fr = json_object_get(m->strength_fraction, name);
		json_array_append_new(levels, json_pack("{s:s, s:O}", "id", name, "strength_fraction",
							fr ? fr : json_null()));
	}
	return levels;
}

/* fatigue_models[]: the setup's "fatigue_model" choices, the default first. */
static json_t *options_fatigue_models(void)
{
	static const char *const label[SIM_NFATIGUE_MODELS] = {
	    "3CC day model: calibrated for hours at low load (default)",
	    "3CC, HTAT Table 1 as published (fitted to 10-90 % MVC)"};
	json_t *a = json_array();
	for (int i = 0; i < SIM_NFATIGUE_MODELS; i++)
		json_array_append_new(a, json_pack("{s:s, s:s, s:b}", "id",
						   sim_fatigue_model_name((enum sim_fatigue_model)i), "label", label[i],
						   "default", i == SIM_FATIGUE_MODEL_DAY));
	return a;
}

static json_t *options_presets(struct htd_models *m)
{
	json_t *presets = json_array();
	for (int i = 0; i < m->npresets; i++) {
		const struct sim_hbe_preset *p = &m->presets[i];
		json_array_append_new(presets,
				      json_pack("{s:s, s:s, s:f, s:o, s:o, s:s}", "id", p->id, "label", p->label,
						"mass_kg", p->hbe.mass_kg, "com_m", vec(p->hbe.com_m, 3), "inertia_kgm2",
						vec(p->hbe.inertia_kgm2, 6), "source", p->source));
	}
	return presets;
}

/* The "id" of every object of a (a new array). */
static json_t *ids_of(const json_t *a)
{
	json_t *ids = json_array();
	for (size_t i = 0; i < json_array_size(a); i++)
		json_array_append(ids, json_object_get(json_array_get(a, i), "id"));
	return ids;
}

/* fields{} of the options: every setup field with its type, unit, range
 * and meaning (the page and the OpenAPI document build on it). */
static json_t *options_fields(struct htd_models *m, json_t *sexes, json_t *acts, json_t *levels, json_t *presets)
{
	double lo[2][4];
	for (int sx = 0; sx < 2; sx++) {
		sim_pop_range(&m->fits[sx], SIM_POP_RANGE_SD, &lo[sx][0], &lo[sx][1], &lo[sx][2], &lo[sx][3]);
		lo[sx][0] = ceil(lo[sx][0] * 1000) / 1000, lo[sx][1] = floor(lo[sx][1] * 1000) / 1000;
		lo[sx][2] = ceil(lo[sx][2] * 10) / 10, lo[sx][3] = floor(lo[sx][3] * 10) / 10;
	}
	json_t *sex_ids = ids_of(sexes), *act_ids = ids_of(acts), *lvl_ids = ids_of(levels), *pre_ids = ids_of(presets);
	json_t *fields = json_pack(
		"{s:{s:s, s:o, s:b, s:s}, s:{s:s, s:o, s:b, s:s},"
		" s:{s:s, s:o, s:b, s:s},"
		" s:{s:s, s:s, s:f, s:f, s:s},"
		" s:{s:s, s:i, s:s, s:f, s:f, s:s},"
		" s:{s:s, s:[ii], s:s, s:f, s:f, s:s},"
		" s:{s:s, s:s, s:f, s:f, s:f, s:s},"
		" s:{s:s, s:o, s:s, s:s}, s:{s:s, s:i, s:s, s:s}}",
		"sex", "type", "enum", "values", sex_ids, "required", 1, "description",
		"female or male: the 50th-percentile subject's stature and mass unless stature_m, body_mass_kg are given",
		"activity", "type", "enum", "values", act_ids, "required", 1, "description",
		"the movement; it does not change with HBE or fatigue",
		"hbe.preset", "type", "enum", "values", pre_ids, "required", 0, "description",
		"a fielded configuration from models/hbe.json instead of mass properties",
		"hbe.mass_kg", "type", "number", "unit", "kg", "min", 0.0, "max", 10.0, "description",
		"HBE mass; 0 = no HBE",
		"hbe.com_m", "type", "vector", "length", 3, "unit", "m", "min", -0.5, "max", 0.5, "description",
		"HBE centre of mass relative to the head's centre of mass (x anterior, y superior, z right); required "
		"with mass_kg > 0",
		"hbe.inertia_kgm2", "type", "vector", "length", 3, 6, "unit", "kg m^2", "min", 0.0, "max", 1.0,
		"description",
		"[Ixx, Iyy, Izz] or [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] about the HBE's own centre of mass; default m (0.075 "
		"m)^2 per axis",
		"strength_percentile", "type", "number", "unit", "percentile", "min", 5.0, "max", 95.0, "default", 50.0,
		"description", "neck strength percentile of the subject's sex (flexion and extension)",
		"fatigue", "type", "enum", "values", lvl_ids, "default", "none", "description",
		"initial fatigue: none, mild, moderate, severe = 100, 83, 67, 50 % of baseline strength",
		"label", "type", "string", "max_length", SIM_LABEL_LEN - 1, "default", "", "description",
		"free text shown in lists and exports");
	json_t *fm_ids = json_array();
	for (int i = 0; i < SIM_NFATIGUE_MODELS; i++)
		json_array_append_new(fm_ids, json_string(sim_fatigue_model_name((enum sim_fatigue_model)i)));
	json_object_set_new(fields, "fatigue_model",
			    json_pack("{s:s, s:o, s:s, s:s}", "type", "enum", "values", fm_ids, "default",
				      sim_fatigue_model_name(SIM_FATIGUE_MODEL_DAY), "description",
				      "the muscle fatigue model: 3cc-day (calibrated for hours at low load) or "
				      "3cc-table1 (HTAT Table 1 as published); docs/validation.md"));
	json_object_set_new(fields, "stature_m",
			    json_pack("{s:s, s:s, s:f, s:f, s:s}", "type", "number", "unit", "m", "min",
				      fmin(lo[0][0], lo[1][0]), "max", fmax(lo[0][1], lo[1][1]), "description",
				      "the person's stature; left out: the sex's 50th-percentile subject; within the "
				      "sex's ANSUR II +-4 SD (sexes[].stature_range_m); geometry scales with it"));
	json_object_set_new(fields, "body_mass_kg",
			    json_pack("{s:s, s:s, s:f, s:f, s:s}", "type", "number", "unit", "kg", "min",
				      fmin(lo[0][2], lo[1][2]), "max", fmax(lo[0][3], lo[1][3]), "description",
				      "the person's body mass; left out: the sex's 50th-percentile subject; within the "
				      "sex's ANSUR II +-4 SD (sexes[].body_mass_range_kg); segment masses scale with it"));
	/* advanced: CMC's control floor (issue 13); omitted from a setup at the default */
	json_object_set_new(fields, "cmc.min_control",
			    json_pack("{s:s, s:s, s:f, s:f, s:f, s:b, s:s}", "type", "number", "unit", "", "min", 0.0, "max",
				      SIM_MIN_CONTROL_MAX, "default", SIM_MIN_CONTROL_DEFAULT, "advanced", 1, "description",
				      "advanced: the lower bound of every muscle's control in computed muscle control; "
				      "a researcher can see how much of a result the floor makes"));
	return fields;
}

/* The result contract (core/metric.h): the summary's metrics in the order
 * of summary.json and the exports, and a mission timeline's columns in the
 * order of timeline.csv and GET .../timeline. */
static json_t *options_metrics(void)
{
	json_t *metrics = json_array();
	for (int i = 0; i < sim_metric_count(); i++) {
		const struct sim_metric *mt = sim_metric_at(i);
		json_array_append_new(metrics, json_pack("{s:s, s:s, s:s, s:s, s:b, s:i, s:s, s:b, s:s}", "name", mt->name,
							 "unit", mt->unit, "label", mt->label, "description",
							 mt->description, "key", mt->key, "digits", mt->digits, "type",
							 mt->type == SIM_METRIC_STRING ? "string"
							 : mt->type == SIM_METRIC_INT  ? "integer"
										       : "number",
							 "mission", mt->mission, "group", mt->group));
	}
	return metrics;
}

static json_t *options_timeline(void)
{
	json_t *cols = json_array();
	for (int i = 0; i < sim_timeline_count(); i++) {
		const struct sim_timeline_column *c = sim_timeline_at(i);
		json_array_append_new(cols, json_pack("{s:s, s:s, s:s, s:i}", "name", c->name, "unit", c->unit, "label",
						      c->label, "digits", c->digits));
	}
	return cols;
}

/* GET /api/v1/options: every choice, range and unit of a setup, the
 * result contract and a mission timeline's columns. */
json_t *htd_models_options(struct htd_models *m)
{
	json_t *sexes = options_sexes(m), *acts = options_activities(), *levels = options_levels(m);
	json_t *presets = options_presets(m);
	json_t *fields = options_fields(m, sexes, acts, levels, presets);
	json_t *thresholds = json_pack("{s:f, s:f, s:f, s:f}", "reserve_fraction_max", SIM_METRIC_RESERVE_FRACTION_MAX,
				       "tracking_rms_max_deg", SIM_METRIC_TRACKING_RMS_MAX_DEG, "passive_fraction_max",
				       SIM_METRIC_PASSIVE_FRACTION_MAX, "effort_mean_max", SIM_METRIC_EFFORT_MEAN_MAX);
	return json_pack("{s:o, s:o, s:o, s:o, s:o, s:o, s:o, s:o, s:o, s:{s:i, s:i}}", "sexes", sexes, "activities",
			 acts, "fatigue_levels", levels, "fatigue_models", options_fatigue_models(), "hbe_presets", presets, "fields", fields, "metrics",
			 options_metrics(), "timeline", options_timeline(), "thresholds", thresholds, "limits",
			 "batch_max", 10000, "body_max_bytes", 1 << 20);
}

/* The activity drawn for a subject (see htd.h), from the frames read at
 * start-up; the HBE's centre of mass is placed from each frame's poses. */
json_t *htd_models_frames(struct htd_models *m, const char *activity, const char *sex, const double *hbe_com_m,
			  char *field, size_t fieldlen, int *notfound, char *err)
{
	*notfound = 0;
	int ai = -1;
	for (int i = 0; sim_activity_names[i] && i < HTD_MAX_ACTIVITIES; i++)
		if (strcmp(sim_activity_names[i], activity) == 0)
			ai = i;
	if (ai < 0) {
		*notfound = 1;
		snprintf(field, fieldlen, "name");
		snprintf(err, BASE_ERR_LEN, "no built-in activity '%.48s'", activity);
		return NULL;
	}
	enum sim_sex sx;
	if (!sex || sim_sex_parse(sex, &sx) != 0) {
		snprintf(field, fieldlen, "sex");
		snprintf(err, BASE_ERR_LEN, "sex: must be female or male");
		return NULL;
	}
	const struct htd_frames *fr = &m->frames[sx][ai];
	if (!fr->f) {
		*notfound = 2;
		snprintf(field, fieldlen, "name");
		snprintf(err, BASE_ERR_LEN, "%s", fr->err);
		return NULL;
	}
	return htd_frames_json(fr->f, &fr->info, activity, hbe_com_m);
}

/* The body of GET /api/v1/activities/{name}/frames from frames f (see
 * htd.h): the points of every frame, the HBE's placed from its poses. */
json_t *htd_frames_json(const struct sim_frames *f, const struct sim_frames_info *info, const char *activity,
			const double *hbe_com_m)
{
	json_t *names = json_array(), *frames = json_array();
	for (int j = 0; j < f->npoints; j++)
		json_array_append_new(names, json_string(f->names[j]));
	if (hbe_com_m)
		json_array_append_new(names, json_string("hbe"));
	for (int i = 0; i < f->nframes; i++) {
		json_t *pts = json_array();
		for (int j = 0; j < f->npoints; j++) {
			const double *xy = &f->xy[((size_t)i * (size_t)f->npoints + (size_t)j) * 2];
			json_array_append_new(pts, json_pack("[ff]", xy[0], xy[1]));
		}
		if (hbe_com_m) {
			double xy[2];
			sim_frames_skull_point(f, i, hbe_com_m, xy);
			json_array_append_new(pts, json_pack("[ff]", xy[0], xy[1]));
		}
		json_array_append_new(frames, json_pack("{s:f, s:o}", "t", i * f->dt, "xy", pts));
	}
	return json_pack("{s:s, s:s, s:s, s:f, s:f, s:s, s:o, s:o}", "activity", activity, "sex",
			 sim_sex_name(info->sex), "subject", info->subject, "stature_m", info->stature_m, "dt_s", f->dt,
			 "frame",
			 "ground: x anterior (direction of travel), y superior; metres", "points", names, "frames",
			 frames);
}
