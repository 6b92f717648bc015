/*
 * setup.c -- the setup of one run: parsing with field-named errors, and its
 * canonical JSON.
 *
 * A setup is what a user asks for (docs/design.md §5): sex, activity, HBE (a
 * preset or mass properties), strength percentile, fatigue level, label.
 * Parsing is strict: unknown keys, wrong types and values out of range are
 * errors that name the field, so nothing ambiguous is ever queued.  The
 * names of the activities and fatigue levels are defined here.  This file
 * reads no files (presets are passed in) and needs no Simbody: it is part
 * of CORE_CONTRACT, which htatd links.
 */
#include "sim_int.h"

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

const char *const sim_activity_names[] = {"walk", "run", "prone", "stand", NULL};
static const char *const fatigue_names[SIM_NFATIGUE] = {"none", "mild", "moderate", "severe"};

static const char *const model_names[SIM_NFATIGUE_MODELS] = {"3cc-day", "3cc-table1"};

int sim_fatigue_model_parse(const char *s, enum sim_fatigue_model *out)
{
	for (int i = 0; i < SIM_NFATIGUE_MODELS; i++)
		if (strcmp(s, model_names[i]) == 0) {
			*out = (enum sim_fatigue_model)i;
			return 0;
		}
	return SIM_EINVAL;
}

const char *sim_fatigue_model_name(enum sim_fatigue_model m)
{
	return (int)m >= 0 && m < SIM_NFATIGUE_MODELS ? model_names[m] : "unknown";
}

int sim_fatigue_parse(const char *s, enum sim_fatigue_level *out)
{
	for (int i = 0; i < SIM_NFATIGUE; i++) {
		if (strcmp(s, fatigue_names[i]) == 0) {
			*out = (enum sim_fatigue_level)i;
			return 0;
		}
	}
	return SIM_EINVAL;
}

const char *sim_fatigue_name(enum sim_fatigue_level l)
{
	return (int)l >= 0 && l < SIM_NFATIGUE ? fatigue_names[l] : "unknown";
}

unsigned long long sim_hash64(const void *data, size_t len, unsigned long long h)
{
	const unsigned char *p = data;
	for (size_t i = 0; i < len; i++) {
		h ^= p[i];
		h *= 0x100000001b3ULL; /* the 64-bit FNV prime */
	}
	return h;
}

static int bad(char *field, const char *name, char *err, const char *msg)
{
	if (field != NULL)
		snprintf(field, SIM_NAME_LEN, "%s", name);
	return sim_error(err, SIM_EINVAL, "%s: %s", name, msg);
}

/* A number, or an error naming the field. */
static int number(json_t *v, const char *name, double *out, char *field, char *err)
{
	if (!json_is_number(v))
		return bad(field, name, err, "must be a number");
	*out = json_number_value(v);
	if (!isfinite(*out))
		return bad(field, name, err, "must be finite");
	return 0;
}

static int vec(json_t *v, const char *name, int n1, int n2, double *out, int *got, char *field, char *err)
{
	char f[SIM_NAME_LEN];
	if (!json_is_array(v) || ((int)json_array_size(v) != n1 && (int)json_array_size(v) != n2)) {
		char msg[64];
		if (n1 == n2)
			snprintf(msg, sizeof msg, "must be an array of %d numbers", n1);
		else
			snprintf(msg, sizeof msg, "must be an array of %d or %d numbers", n1, n2);
		return bad(field, name, err, msg);
	}
	*got = (int)json_array_size(v);
	for (int i = 0; i < *got; i++) {
		snprintf(f, sizeof f, "%s[%d]", name, i);
		int rc = number(json_array_get(v, (size_t)i), f, &out[i], field, err);
		if (rc != 0)
			return rc;
	}
	return 0;
}

static int parse_hbe(json_t *h, const struct sim_hbe_preset *presets, int np, struct sim_setup *s, char *field,
		     char *err)
{
	memset(&s->hbe, 0, sizeof s->hbe);
	s->hbe_preset[0] = '\0';
	if (h == NULL || json_is_null(h)) {
		snprintf(s->hbe_preset, sizeof s->hbe_preset, "none");
		return 0;
	}
	if (!json_is_object(h))
		return bad(field, "hbe", err, "must be an object: {\"preset\": ID} or {\"mass_kg\": ..., \"com_m\": [...]}");
	json_t *p = json_object_get(h, "preset");
	if (p != NULL) {
		if (!json_is_string(p))
			return bad(field, "hbe.preset", err, "must be a string");
		const char *id = json_string_value(p);
		if (strcmp(id, "none") == 0) {
			snprintf(s->hbe_preset, sizeof s->hbe_preset, "none");
			return 0;
		}
		const struct sim_hbe_preset *f = sim_hbe_preset_find(presets, np, id);
		if (f == NULL)
			return bad(field, "hbe.preset", err, "unknown preset (see GET /api/v1/options)");
		/* The canonical form writes a preset's mass properties beside its
		 * id (so that lists and exports show them); they may be given, but
		 * only as the preset has them. */
		const char *key;
		json_t *v;
		json_object_foreach(h, key, v)
		{
			const double *want = NULL;
			int nwant = 0;
			if (strcmp(key, "preset") == 0)
				continue;
			if (strcmp(key, "mass_kg") == 0)
				want = &f->hbe.mass_kg, nwant = 1;
			else if (strcmp(key, "com_m") == 0)
				want = f->hbe.com_m, nwant = 3;
			else if (strcmp(key, "inertia_kgm2") == 0)
				want = f->hbe.inertia_kgm2, nwant = 6;
			if (want == NULL) {
				char fk[SIM_NAME_LEN];
				snprintf(fk, sizeof fk, "hbe.%.30s", key);
				return bad(field, fk, err, "unknown key (mass_kg, com_m, inertia_kgm2 or preset)");
			}
			int same = nwant == 1 ? json_is_number(v) && fabs(json_number_value(v) - want[0]) <= 1e-9
					      : json_is_array(v) && (int)json_array_size(v) == nwant;
			for (int i = 0; same && nwant > 1 && i < nwant; i++) {
				json_t *e = json_array_get(v, (size_t)i);
				same = json_is_number(e) && fabs(json_number_value(e) - want[i]) <= 1e-9;
			}
			if (!same)
				return bad(field, "hbe", err,
					   "a preset's mass properties are its own: leave out mass_kg, com_m and "
					   "inertia_kgm2, or give them without a preset");
		}
		s->hbe = f->hbe;
		snprintf(s->hbe_preset, sizeof s->hbe_preset, "%s", f->id);
		return 0;
	}
	const char *key;
	json_t *v;
	json_object_foreach(h, key, v)
	{
		if (strcmp(key, "mass_kg") != 0 && strcmp(key, "com_m") != 0 && strcmp(key, "inertia_kgm2") != 0) {
			char f[SIM_NAME_LEN];
			snprintf(f, sizeof f, "hbe.%.30s", key);
			return bad(field, f, err, "unknown key (mass_kg, com_m, inertia_kgm2 or preset)");
		}
	}
	int rc, n;
	if ((rc = number(json_object_get(h, "mass_kg"), "hbe.mass_kg", &s->hbe.mass_kg, field, err)) != 0)
		return rc;
	json_t *com = json_object_get(h, "com_m");
	/* No HBE (mass 0) has no centre of mass: com_m may be left out. */
	if (com == NULL && s->hbe.mass_kg != 0)
		return bad(field, "hbe.com_m", err, "is required with mass_kg > 0 (m, relative to the head's centre of mass)");
	if (com != NULL && (rc = vec(com, "hbe.com_m", 3, 3, s->hbe.com_m, &n, field, err)) != 0)
		return rc;
	json_t *in = json_object_get(h, "inertia_kgm2");
	if (in == NULL || json_is_null(in)) {
		sim_hbe_default_inertia(s->hbe.mass_kg, s->hbe.inertia_kgm2);
	} else if ((rc = vec(in, "hbe.inertia_kgm2", 3, 6, s->hbe.inertia_kgm2, &n, field, err)) != 0) {
		return rc;
	}
	char e2[SIM_ERR_LEN];
	if (sim_hbe_validate(&s->hbe, e2) != 0) {
		/* sim_hbe_validate names the field first: "hbe.x: message" */
		const char *colon = strchr(e2, ':');
		char f[SIM_NAME_LEN];
		size_t fl = colon ? (size_t)(colon - e2) : 3;
		snprintf(f, sizeof f, "%.*s", (int)(fl < sizeof f ? fl : sizeof f - 1), e2);
		if (field != NULL)
			snprintf(field, SIM_NAME_LEN, "%s", f);
		return sim_error(err, SIM_EINVAL, "%s", e2);
	}
	return 0;
}

void sim_setup_defaults(struct sim_setup *s)
{
	memset(s, 0, sizeof *s);
	s->sex = SIM_FEMALE;
	snprintf(s->activity, sizeof s->activity, "walk");
	s->strength_percentile = 50;
	s->fatigue = SIM_FATIGUE_NONE;
	s->fatigue_model = SIM_FATIGUE_MODEL_DAY;
	s->min_control = SIM_MIN_CONTROL_DEFAULT;
}

static int known_activity(json_t *v)
{
	int ok = 0;
	if (json_is_string(v))
		for (int i = 0; sim_activity_names[i]; i++)
			ok |= strcmp(json_string_value(v), sim_activity_names[i]) == 0;
	return ok;
}

const char *sim_custom_activity_name(const char *id)
{
	size_t n = strlen(SIM_CUSTOM_PREFIX);
	if (id == NULL || strncmp(id, SIM_CUSTOM_PREFIX, n) != 0)
		return NULL;
	const char *p = id + n;
	size_t k = 0;
	for (; p[k]; k++)
		if (!((p[k] >= 'a' && p[k] <= 'z') || (p[k] >= '0' && p[k] <= '9') || p[k] == '_' || p[k] == '-'))
			return NULL;
	return k >= 1 && k <= SIM_CUSTOM_NAME_MAX ? p : NULL;
}

static int activity_msg(char *field, const char *name, char *err)
{
	char msg[200];
	size_t n = snprintf(msg, sizeof msg, "must be one of");
	for (int i = 0; sim_activity_names[i] && n < sizeof msg; i++)
		n += snprintf(msg + n, sizeof msg - n, "%s \"%s\"", i ? "," : "", sim_activity_names[i]);
	if (n < sizeof msg)
		snprintf(msg + n, sizeof msg - n, "%s", " or \"custom:NAME\" (an uploaded activity, NAME of [a-z0-9_-])");
	return bad(field, name, err, msg);
}

/* A custom activity's version v (JSON) of the activity id into out[17]:
 * "" when v is absent or null; else 16 lower-case hex digits, and only a
 * custom activity has one.  fname is the version's field. */
static int parse_version(json_t *v, const char *id, const char *fname, char out[17], char *field, char *err)
{
	out[0] = '\0';
	if (v == NULL || json_is_null(v))
		return 0;
	if (sim_custom_activity_name(id) == NULL)
		return bad(field, fname, err, "only a custom activity (\"custom:NAME\") has a version");
	const char *t = json_is_string(v) ? json_string_value(v) : "";
	int ok = strlen(t) == 16;
	for (int i = 0; ok && i < 16; i++)
		ok = (t[i] >= '0' && t[i] <= '9') || (t[i] >= 'a' && t[i] <= 'f');
	if (!ok)
		return bad(field, fname, err, "must be 16 lower-case hex digits (the activity's version)");
	memcpy(out, t, 17);
	return 0;
}

/* "activity" of the whole setup and "activity_version", which only a
 * custom activity has.  A mission's are its first segment's: "activity"
 * may be left out, and a version given must be that segment's. */
static int parse_activity(json_t *root, struct sim_setup *s, char *field, char *err)
{
	json_t *v = json_object_get(root, "activity");
	if (s->nsegments > 0 && v == NULL) {
		snprintf(s->activity, sizeof s->activity, "%s", s->segments[0].activity);
	} else if (!known_activity(v) && !(json_is_string(v) && sim_custom_activity_name(json_string_value(v)))) {
		return activity_msg(field, "activity", err);
	} else if (s->nsegments > 0 && strcmp(json_string_value(v), s->segments[0].activity) != 0) {
		return bad(field, "activity", err, "a mission's activity is its first segment's: leave it out");
	} else {
		snprintf(s->activity, sizeof s->activity, "%s", json_string_value(v));
	}
	int rc = parse_version(json_object_get(root, "activity_version"), s->activity, "activity_version",
			       s->activity_version, field, err);
	if (rc != 0 || s->nsegments == 0)
		return rc;
	const char *v0 = s->segments[0].activity_version;
	if (s->activity_version[0] && strcmp(s->activity_version, v0) != 0)
		return bad(field, "activity_version", err,
			   "a mission's versions are its segments' (mission.segments[i].activity_version): leave it out");
	memcpy(s->activity_version, v0, 17);
	return 0;
}

/* "mission": {"segments": [{"activity", "duration_s", "hbe"?}, ...]}: 1 to
 * SIM_SETUP_MAX_SEGMENTS segments, at most 24 h in all. */
static int parse_mission(json_t *mi, const struct sim_hbe_preset *presets, int np, struct sim_setup *s, char *field,
			 char *err)
{
	char f[SIM_NAME_LEN];
	const char *key;
	json_t *v;
	if (!json_is_object(mi))
		return bad(field, "mission", err, "must be an object: {\"segments\": [...]}");
	json_object_foreach(mi, key, v)
	{
		if (strcmp(key, "segments") != 0) {
			snprintf(f, sizeof f, "mission.%.30s", key);
			return bad(field, f, err, "unknown key (segments)");
		}
	}
	json_t *sg = json_object_get(mi, "segments");
	if (!json_is_array(sg) || json_array_size(sg) < 1 || json_array_size(sg) > SIM_SETUP_MAX_SEGMENTS)
		return bad(field, "mission.segments", err, "must be an array of 1 to 100 segments");
	double total = 0;
	s->nsegments = (int)json_array_size(sg);
	for (int i = 0; i < s->nsegments; i++) {
		struct sim_setup_segment *g = &s->segments[i];
		json_t *o = json_array_get(sg, (size_t)i);
		memset(g, 0, sizeof *g);
		if (!json_is_object(o)) {
			snprintf(f, sizeof f, "mission.segments[%d]", i);
			return bad(field, f, err, "must be an object: {\"activity\", \"duration_s\", \"hbe\"}");
		}
		json_object_foreach(o, key, v)
		{
			if (strcmp(key, "activity") != 0 && strcmp(key, "activity_version") != 0 &&
			    strcmp(key, "duration_s") != 0 && strcmp(key, "hbe") != 0) {
				snprintf(f, sizeof f, "mission.segments[%d].%.20s", i, key);
				return bad(field, f, err, "unknown key (activity, activity_version, duration_s, hbe)");
			}
		}
		snprintf(f, sizeof f, "mission.segments[%d].activity", i);
		v = json_object_get(o, "activity");
		if (!known_activity(v) && !(json_is_string(v) && sim_custom_activity_name(json_string_value(v))))
			return activity_msg(field, f, err);
		snprintf(g->activity, sizeof g->activity, "%s", json_string_value(v));
		snprintf(f, sizeof f, "mission.segments[%d].activity_version", i);
		int rc = parse_version(json_object_get(o, "activity_version"), g->activity, f, g->activity_version,
				       field, err);
		if (rc != 0)
			return rc;
		snprintf(f, sizeof f, "mission.segments[%d].duration_s", i);
		rc = number(json_object_get(o, "duration_s"), f, &g->duration_s, field, err);
		if (rc != 0)
			return rc;
		if (!(g->duration_s > 0))
			return bad(field, f, err, "must be a duration > 0 s");
		total += g->duration_s;
		if (total > SIM_SETUP_MAX_MISSION_S)
			return bad(field, f, err, "makes the mission longer than 24 h (86400 s) in all");
		json_t *h = json_object_get(o, "hbe");
		if (h != NULL) {
			struct sim_setup t;
			char e2[SIM_ERR_LEN], f2[SIM_NAME_LEN] = "";
			if ((rc = parse_hbe(h, presets, np, &t, f2, e2)) != 0) {
				snprintf(f, sizeof f, "mission.segments[%d].%s", i, f2);
				if (field != NULL)
					snprintf(field, SIM_NAME_LEN, "%s", f);
				return sim_error(err, rc, "mission.segments[%d].%s", i, e2);
			}
			g->has_hbe = 1;
			g->hbe = t.hbe;
			snprintf(g->hbe_preset, sizeof g->hbe_preset, "%s", t.hbe_preset);
		}
	}
	return 0;
}

/* The person's size: 0 (left out) is the sex's subject.  The range of the
 * sex (ANSUR II +-4 SD) needs models/population.json and is
 * sim_setup_check_subject's; here only what no person can be. */
static int parse_size(json_t *root, struct sim_setup *s, char *field, char *err)
{
	int rc = 0;
	json_t *v;
	v = json_object_get(root, "stature_m");
	if (v != NULL && ((rc = number(v, "stature_m", &s->stature_m, field, err)) != 0))
		return rc;
	if (v != NULL && !(s->stature_m > 1.0 && s->stature_m < 2.3)) {
		rc = bad(field, "stature_m", err, "must be from 1.0 to 2.3 m (and within the sex's ANSUR II range)");
		return rc;
	}
	v = json_object_get(root, "body_mass_kg");
	if (v != NULL && ((rc = number(v, "body_mass_kg", &s->body_mass_kg, field, err)) != 0))
		return rc;
	if (v != NULL && !(s->body_mass_kg > 30 && s->body_mass_kg < 200)) {
		rc = bad(field, "body_mass_kg", err, "must be from 30 to 200 kg (and within the sex's ANSUR II range)");
		return rc;
	}
	return 0;
}

/* advanced: "cmc": {"min_control": X}, the CMC control floor */
static int parse_cmc(json_t *root, struct sim_setup *s, char *field, char *err)
{
	int rc = 0;
	const char *key;
	json_t *v, *val_unused;
	s->min_control = SIM_MIN_CONTROL_DEFAULT;
	v = json_object_get(root, "cmc");
	if (v != NULL && !json_is_null(v)) {
		if (!json_is_object(v)) {
			rc = bad(field, "cmc", err, "must be an object: {\"min_control\": 0.02}");
			return rc;
		}
		json_object_foreach(v, key, val_unused)
		{
			if (strcmp(key, "min_control") != 0) {
				char f[SIM_NAME_LEN];
				snprintf(f, sizeof f, "cmc.%.30s", key);
				rc = bad(field, f, err, "unknown key (min_control)");
				return rc;
			}
		}
		json_t *mc = json_object_get(v, "min_control");
		if (mc != NULL && (rc = number(mc, "cmc.min_control", &s->min_control, field, err)) != 0)
			return rc;
		if (!(s->min_control >= 0 && s->min_control <= SIM_MIN_CONTROL_MAX)) {
			rc = bad(field, "cmc.min_control", err, "must be from 0 to 0.1");
			return rc;
		}
	}
	return 0;
}

int sim_setup_parse(const char *json, size_t len, const struct sim_hbe_preset *presets, int npresets,
		    struct sim_setup *out, char *field, char *err)
{
	json_error_t je;
	if (field != NULL)
		field[0] = '\0';
	json_t *root = json_loadb(json, len, JSON_REJECT_DUPLICATES, &je);
	if (root == NULL)
		return sim_error(err, SIM_EPARSE, "setup: malformed JSON at line %d column %d: %s", je.line, je.column,
				 je.text);
	struct sim_setup s;
	memset(&s, 0, sizeof s);
	int rc = 0;
	const char *key;
	json_t *v;
	if (!json_is_object(root)) {
		rc = bad(field, "", err, "a setup must be a JSON object");
		goto out;
	}
	static const char *const keys[] = {"sex",   "stature_m", "body_mass_kg", "activity", "activity_version",
					   "hbe",   "strength_percentile", "fatigue", "fatigue_model", "label", "cmc", "mission", NULL};
	json_object_foreach(root, key, v)
	{
		int known = 0;
		for (int i = 0; keys[i]; i++)
			known |= strcmp(key, keys[i]) == 0;
		if (!known) {
			char f[SIM_NAME_LEN];
			snprintf(f, sizeof f, "%.40s", key);
			rc = bad(field, f, err,
				 "unknown key (sex, stature_m, body_mass_kg, activity, activity_version, hbe, "
				 "strength_percentile, fatigue, fatigue_model, label, cmc, mission)");
			goto out;
		}
	}
	v = json_object_get(root, "sex");
	if (!json_is_string(v) || sim_sex_parse(json_string_value(v), &s.sex) != 0) {
		rc = bad(field, "sex", err, "must be \"female\" or \"male\"");
		goto out;
	}
	if ((rc = parse_size(root, &s, field, err)) != 0)
		goto out;
	v = json_object_get(root, "mission");
	if (v != NULL && (rc = parse_mission(v, presets, npresets, &s, field, err)) != 0)
		goto out;
	if ((rc = parse_activity(root, &s, field, err)) != 0)
		goto out;
	if ((rc = parse_hbe(json_object_get(root, "hbe"), presets, npresets, &s, field, err)) != 0)
		goto out;
	v = json_object_get(root, "strength_percentile");
	s.strength_percentile = 50;
	if (v != NULL && ((rc = number(v, "strength_percentile", &s.strength_percentile, field, err)) != 0))
		goto out;
	if (s.strength_percentile < 5 || s.strength_percentile > 95) {
		rc = bad(field, "strength_percentile", err, "must be from 5 to 95");
		goto out;
	}
	v = json_object_get(root, "fatigue_model");
	s.fatigue_model = SIM_FATIGUE_MODEL_DAY;
	if (v != NULL &&
	    (!json_is_string(v) || sim_fatigue_model_parse(json_string_value(v), &s.fatigue_model) != 0)) {
		rc = bad(field, "fatigue_model", err, "must be \"3cc-day\" or \"3cc-table1\"");
		goto out;
	}
	v = json_object_get(root, "fatigue");
	s.fatigue = SIM_FATIGUE_NONE;
	if (v != NULL && (!json_is_string(v) || sim_fatigue_parse(json_string_value(v), &s.fatigue) != 0)) {
		rc = bad(field, "fatigue", err, "must be \"none\", \"mild\", \"moderate\" or \"severe\"");
		goto out;
	}
	v = json_object_get(root, "label");
	if (v != NULL && !json_is_null(v)) {
		if (!json_is_string(v) || json_string_length(v) >= SIM_LABEL_LEN) {
			rc = bad(field, "label", err, "must be a string of at most 127 bytes");
			goto out;
		}
		memcpy(s.label, json_string_value(v), json_string_length(v) + 1);
	}
	if ((rc = parse_cmc(root, &s, field, err)) != 0)
		goto out;
	*out = s;
out:
	json_decref(root);
	return rc;
}

char *sim_setup_to_json(const struct sim_setup *s)
{
	const double *I = s->hbe.inertia_kgm2;
	/* Mass properties are always written in full; a preset is named beside
	 * them (they are the preset's, of this model version).  Either form
	 * parses back to the same setup. */
	json_t *hbe = json_pack("{s:f, s:[fff], s:[ffffff]}", "mass_kg", s->hbe.mass_kg, "com_m", s->hbe.com_m[0],
				s->hbe.com_m[1], s->hbe.com_m[2], "inertia_kgm2", I[0], I[1], I[2], I[3], I[4], I[5]);
	if (hbe && s->hbe_preset[0] && strcmp(s->hbe_preset, "none") != 0)
		json_object_set_new(hbe, "preset", json_string(s->hbe_preset));
	json_t *j = json_pack("{s:s, s:s, s:o, s:f, s:s, s:s}", "sex", sim_sex_name(s->sex), "activity", s->activity,
			      "hbe", hbe, "strength_percentile", s->strength_percentile, "fatigue",
			      sim_fatigue_name(s->fatigue), "label", s->label);
	if (j == NULL)
		return NULL;
	/* a person's size only when given: the 50th-percentile subjects'
	 * setups keep the text (and summaries) they had */
	if (s->stature_m > 0)
		json_object_set_new(j, "stature_m", json_real(s->stature_m));
	if (s->body_mass_kg > 0)
		json_object_set_new(j, "body_mass_kg", json_real(s->body_mass_kg));
	/* a custom activity's version: which file the run is of (a mission's
	 * are its segments') */
	if (s->activity_version[0] && s->nsegments == 0)
		json_object_set_new(j, "activity_version", json_string(s->activity_version));
	/* always written: the default changed (3cc-table1 until 3cc-day), so a
	 * stored setup says which model its run used */
	json_object_set_new(j, "fatigue_model", json_string(sim_fatigue_model_name(s->fatigue_model)));
	/* omitted at the default, so that every setup before it keeps its text */
	if (s->min_control != SIM_MIN_CONTROL_DEFAULT)
		json_object_set_new(j, "cmc", json_pack("{s:f}", "min_control", s->min_control));
	/* a mission only when there is one: every other setup's text is as it was */
	if (s->nsegments > 0) {
		json_t *a = json_array();
		for (int i = 0; a && i < s->nsegments; i++) {
			const struct sim_setup_segment *g = &s->segments[i];
			json_t *o = json_pack("{s:s, s:f}", "activity", g->activity, "duration_s", g->duration_s);
			if (o && g->activity_version[0])
				json_object_set_new(o, "activity_version", json_string(g->activity_version));
			if (o && g->has_hbe) {
				const double *gi = g->hbe.inertia_kgm2;
				json_t *h = json_pack("{s:f, s:[fff], s:[ffffff]}", "mass_kg", g->hbe.mass_kg, "com_m",
						      g->hbe.com_m[0], g->hbe.com_m[1], g->hbe.com_m[2], "inertia_kgm2", gi[0],
						      gi[1], gi[2], gi[3], gi[4], gi[5]);
				if (h && g->hbe_preset[0] && strcmp(g->hbe_preset, "none") != 0)
					json_object_set_new(h, "preset", json_string(g->hbe_preset));
				json_object_set_new(o, "hbe", h);
			}
			json_array_append_new(a, o);
		}
		json_object_set_new(j, "mission", json_pack("{s:o}", "segments", a));
	}
	char *t = json_dumps(j, JSON_COMPACT | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(17));
	json_decref(j);
	return t;
}
