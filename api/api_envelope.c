/*
 * api_envelope.c -- HBE guidance envelopes (issue 22): up to which HBE
 * mass, at each centre-of-mass position, a share of a population stays
 * within a limit on a metric.
 *
 * POST /api/v1/envelopes {"base": setup or mission (no sex or hbe),
 * "population": {"sexes": [...], "n": N, "seed": S, "sample": [...]} or
 * {"same_people_as": ENVELOPE_ID}, "com": {"axis": "x", "values_m": [...],
 * "y_m": ..., "z_m": ...}, "mass_kg": {"min", "max"}, "tolerance_kg",
 * "search", "limit": {"metric", "max" | "min"}, "coverage": [...],
 * "label", "priority"}: the request is checked (every refusal names its
 * field), the people drawn (core's sampler, as POST /populations draws
 * them: n split evenly over the sexes, the i-th sex's people those of a
 * population of that sex with seed + i), the envelope stored with its
 * batch, and the first round of runs (every (person, CoM) cell at
 * mass_kg.max) queued as ordinary runs of that batch, in one transaction.  Later
 * rounds are queued by htatd's envelope scheduler (daemon/htatd/
 * htd_envelope.c) as runs end; both decide with core/envelope.c.
 *
 * GET /api/v1/envelopes/{id}: the request, progress, per CoM position the
 * mass limit per coverage with its interval, per person the limits, the
 * runs' counts.  GET .../envelope.csv: the per-CoM table, which is also
 * the sheet "Envelope" of export.xlsx?batch= the envelope's batch.  What an
 * envelope says is derived from its runs as they stand when asked, in
 * api_envelope_result.c.
 */
#include <inttypes.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api_int.h"
#include "base.h"
#include "envelope.h"
#include "metric.h"
#include "sim.h"

#define ENV_MAX_PEOPLE 2000   /* population.n */
#define ENV_MAX_COM 32        /* com.values_m */
#define ENV_MAX_CELLS 4000    /* people x CoM positions */
#define ENV_MAX_RUNS 40000    /* cells x the most runs one search can take */
#define ENV_MAX_COVERAGE 9    /* coverage values */
#define ENV_LABEL_MAX 100     /* bytes of label */

static const char *const person_keys[] = {"stature_m", "body_mass_kg", "strength_percentile"};

/* Why a request is refused: the field and the message of the 400. */
struct env_bad {
	char field[48];
	char msg[300];
};

static int refuse(struct env_bad *b, const char *field, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int refuse(struct env_bad *b, const char *field, const char *fmt, ...)
{
	snprintf(b->field, sizeof b->field, "%s", field);
	va_list ap;
	va_start(ap, fmt);
	char m[240];
	vsnprintf(m, sizeof m, fmt, ap);
	va_end(ap);
	snprintf(b->msg, sizeof b->msg, "%s: %s", field, m);
	return -1;
}

/* Only keys of allowed (NULL-terminated) in object o, which sits at
 * prefix ("" or "com."). */
static int only_keys(json_t *o, const char *prefix, const char *const *allowed, const char *list, struct env_bad *b)
{
	const char *k;
	json_t *v;
	json_object_foreach(o, k, v)
	{
		int ok = 0;
		for (int i = 0; allowed[i] && !ok; i++)
			ok = strcmp(k, allowed[i]) == 0;
		if (!ok) {
			char f[48];
			snprintf(f, sizeof f, "%s%.32s", prefix, k);
			return refuse(b, f, "unknown key (%s)", list);
		}
	}
	return 0;
}

static int finite_number(json_t *v)
{
	return json_is_number(v) && isfinite(json_number_value(v));
}

/* The request as checked; json pointers borrowed from the body. */
struct env_req {
	json_t *spec; /* owned: the resolved request that is stored */
	json_t *people; /* owned */
	int ncom;
	struct sim_env_search search;
	const char *metric;
	int mission; /* base is a mission: its metrics may be the limit's */
};

static int parse_base(json_t *body, struct env_req *e, struct env_bad *b)
{
	json_t *base = json_object_get(body, "base");
	if (!json_is_object(base))
		return refuse(b, "base", "a setup object is required (activity, strength_percentile, fatigue, ...)");
	if (json_object_get(base, "sex"))
		return refuse(b, "base.sex", "is set by population.sexes; leave it out");
	if (json_object_get(base, "hbe"))
		return refuse(b, "base.hbe", "the envelope sets the HBE's mass and centre of mass (mass_kg, com); leave it out");
	e->mission = json_object_get(base, "mission") != NULL; /* checked with the runs' setups */
	if (json_object_get(base, "label"))
		return refuse(b, "base.label", "the runs' labels are made from the envelope's label; give label instead");
	json_object_set(e->spec, "base", base);
	return 0;
}

/* com: the axis, its values and the other coordinates. */
static int parse_com(json_t *body, struct env_req *e, struct env_bad *b)
{
	json_t *c = json_object_get(body, "com");
	if (!json_is_object(c))
		return refuse(b, "com", "required: {\"axis\": \"x\", \"values_m\": [...], \"y_m\": ..., \"z_m\": ...}");
	if (only_keys(c, "com.", (const char *const[]){"axis", "values_m", "x_m", "y_m", "z_m", NULL},
		      "axis, values_m, x_m, y_m, z_m", b))
		return -1;
	const char *axis = json_string_value(json_object_get(c, "axis"));
	if (axis == NULL || strlen(axis) != 1 || strchr("xyz", axis[0]) == NULL)
		return refuse(b, "com.axis", "must be \"x\" (anterior), \"y\" (superior) or \"z\" (right)");
	char own[8];
	snprintf(own, sizeof own, "%s_m", axis);
	if (json_object_get(c, own)) {
		char f[16];
		snprintf(f, sizeof f, "com.%s", own);
		return refuse(b, f, "is given by values_m along axis %s; leave it out", axis);
	}
	json_t *out = json_pack("{s:s}", "axis", axis);
	static const char *const fixed[] = {"x_m", "y_m", "z_m"};
	for (int i = 0; i < 3; i++) {
		if (strcmp(fixed[i], own) == 0)
			continue;
		json_t *v = json_object_get(c, fixed[i]);
		if (v && !finite_number(v)) {
			json_decref(out);
			char f[16];
			snprintf(f, sizeof f, "com.%s", fixed[i]);
			return refuse(b, f, "must be a number (m, relative to the head's centre of mass)");
		}
		json_object_set_new(out, fixed[i], json_real(v ? json_number_value(v) : 0));
	}
	json_t *vals = json_object_get(c, "values_m");
	size_t n = json_array_size(vals);
	if (!json_is_array(vals) || n == 0 || n > ENV_MAX_COM) {
		json_decref(out);
		return refuse(b, "com.values_m", "must be an array of 1 to %d positions (m)", ENV_MAX_COM);
	}
	json_t *nv = json_array();
	for (size_t i = 0; i < n; i++) {
		json_t *v = json_array_get(vals, i);
		char f[32];
		snprintf(f, sizeof f, "com.values_m[%zu]", i);
		int dup = 0;
		for (size_t j = 0; j < i && finite_number(v); j++)
			dup |= json_number_value(json_array_get(vals, j)) == json_number_value(v);
		if (!finite_number(v) || dup) {
			json_decref(out);
			json_decref(nv);
			return refuse(b, f, dup ? "repeats an earlier position" : "must be a number (m)");
		}
		json_array_append_new(nv, json_real(json_number_value(v)));
	}
	json_object_set_new(out, "values_m", nv);
	json_object_set_new(e->spec, "com", out);
	e->ncom = (int)n;
	return 0;
}

/* mass_kg, tolerance_kg, search, limit, coverage, label. */
static int parse_search(json_t *body, struct env_req *e, struct env_bad *b)
{
	json_t *m = json_object_get(body, "mass_kg");
	if (!json_is_object(m))
		return refuse(b, "mass_kg", "required: {\"min\": kg, \"max\": kg}");
	if (only_keys(m, "mass_kg.", (const char *const[]){"min", "max", NULL}, "min, max", b))
		return -1;
	json_t *mn = json_object_get(m, "min"), *mx = json_object_get(m, "max");
	if (!finite_number(mn) || json_number_value(mn) < 0)
		return refuse(b, "mass_kg.min", "must be a number of kg, at least 0");
	if (!finite_number(mx) || json_number_value(mx) <= json_number_value(mn))
		return refuse(b, "mass_kg.max", "must be a number of kg above mass_kg.min");
	double lo = json_number_value(mn), hi = json_number_value(mx);
	json_t *t = json_object_get(body, "tolerance_kg");
	double tol = t ? json_number_value(t) : 0.05;
	if ((t && !finite_number(t)) || tol < 0.001 || tol > hi - lo)
		return refuse(b, "tolerance_kg", "must be from 0.001 kg to mass_kg.max - mass_kg.min (default 0.05)");
	json_t *se = json_object_get(body, "search");
	const char *search = se ? json_string_value(se) : "interpolate";
	if (search == NULL || (strcmp(search, "interpolate") != 0 && strcmp(search, "bisect") != 0))
		return refuse(b, "search", "must be \"interpolate\" (the default) or \"bisect\"");
	json_t *l = json_object_get(body, "limit");
	if (!json_is_object(l))
		return refuse(b, "limit", "required: {\"metric\": NAME, \"max\": value} or {\"metric\": NAME, \"min\": value}");
	if (only_keys(l, "limit.", (const char *const[]){"metric", "max", "min", NULL}, "metric, max, min", b))
		return -1;
	const char *name = json_string_value(json_object_get(l, "metric"));
	const struct sim_metric *sm = name ? sim_metric_find(name) : NULL;
	int fits = sm != NULL && sm->type != SIM_METRIC_STRING && (sm->mission ? e->mission : sm->key);
	if (!fits)
		return refuse(b, "limit.metric",
			      "must name a key metric of the summary (GET /api/v1/options: metrics[] with key true, e.g. "
			      "extension_effort_peak, t1c7_impulse_Ns) or, when base is a mission, a mission metric (mission "
			      "true, e.g. final_extension_strength_fraction, mission_t1c7_impulse_Ns)");
	json_t *lmax = json_object_get(l, "max"), *lmin = json_object_get(l, "min");
	if ((lmax != NULL) == (lmin != NULL))
		return refuse(b, "limit", "give exactly one of max (within: value <= max) and min (within: value >= min)");
	if (!finite_number(lmax ? lmax : lmin))
		return refuse(b, lmax ? "limit.max" : "limit.min", "must be a number");
	json_t *cov = json_object_get(body, "coverage");
	json_t *cv = json_array();
	if (cov == NULL)
		json_array_extend(cv, json_pack("[fff]", 0.5, 0.9, 0.95));
	else if (!json_is_array(cov) || json_array_size(cov) == 0 || json_array_size(cov) > ENV_MAX_COVERAGE) {
		json_decref(cv);
		return refuse(b, "coverage", "must be an array of 1 to %d shares, each above 0 and below 1", ENV_MAX_COVERAGE);
	} else {
		for (size_t i = 0; i < json_array_size(cov); i++) {
			json_t *v = json_array_get(cov, i);
			double x = json_number_value(v);
			int dup = 0;
			for (size_t j = 0; j < i; j++)
				dup |= json_number_value(json_array_get(cov, j)) == x;
			if (!finite_number(v) || x <= 0 || x >= 1 || dup) {
				json_decref(cv);
				char f[24];
				snprintf(f, sizeof f, "coverage[%zu]", i);
				return refuse(b, f, dup ? "repeats an earlier share" : "must be a share above 0 and below 1");
			}
			json_array_append_new(cv, json_real(x));
		}
	}
	json_t *lab = json_object_get(body, "label");
	if (lab && (!json_is_string(lab) || strlen(json_string_value(lab)) > ENV_LABEL_MAX)) {
		json_decref(cv);
		return refuse(b, "label", "must be a string of at most %d bytes", ENV_LABEL_MAX);
	}
	json_object_set_new(e->spec, "mass_kg", json_pack("{s:f, s:f}", "min", lo, "max", hi));
	json_object_set_new(e->spec, "tolerance_kg", json_real(tol));
	json_object_set_new(e->spec, "search", json_string(search));
	json_object_set_new(e->spec, "limit",
			    json_pack("{s:s, s:f}", "metric", sm->name, lmax ? "max" : "min",
				      json_number_value(lmax ? lmax : lmin)));
	json_object_set_new(e->spec, "coverage", cv);
	json_object_set_new(e->spec, "label", json_string(lab ? json_string_value(lab) : ""));
	return 0;
}

/* population: the people, drawn or another envelope's. */
static int parse_population(struct api_req *r, json_t *body, struct env_req *e, struct env_bad *b)
{
	json_t *p = json_object_get(body, "population");
	if (!json_is_object(p))
		return refuse(b, "population", "required: {\"sexes\": [...], \"n\": N, \"seed\": S} or {\"same_people_as\": ID}");
	json_t *same = json_object_get(p, "same_people_as");
	if (same) {
		if (only_keys(p, "population.", (const char *const[]){"same_people_as", NULL},
			      "same_people_as alone: the people are that envelope's", b))
			return -1;
		json_t *src = NULL;
		char err[BASE_ERR_LEN];
		if (!json_is_integer(same) || json_integer_value(same) < 1 ||
		    q_envelope_get(r->s->q, json_integer_value(same), &src, err) != 0)
			return refuse(b, "population.same_people_as", "must be the id of an envelope");
		json_t *spec = json_object_get(src, "spec");
		json_t *pop = json_deep_copy(json_object_get(spec, "population"));
		json_object_set_new(pop, "same_people_as", json_integer(json_integer_value(same)));
		json_object_set_new(e->spec, "population", pop);
		json_array_extend(e->people, json_object_get(spec, "people"));
		json_decref(src);
		return 0;
	}
	if (only_keys(p, "population.", (const char *const[]){"sexes", "n", "seed", "sample", NULL},
		      "sexes, n, seed, sample; or same_people_as", b))
		return -1;
	json_t *sx = json_object_get(p, "sexes");
	enum sim_sex sexes[2];
	int nsex = 0;
	if (sx == NULL) {
		sexes[0] = SIM_FEMALE;
		sexes[1] = SIM_MALE;
		nsex = 2;
	} else {
		if (!json_is_array(sx) || json_array_size(sx) == 0 || json_array_size(sx) > 2)
			return refuse(b, "population.sexes", "must be [\"female\"], [\"male\"] or [\"female\", \"male\"]");
		for (size_t i = 0; i < json_array_size(sx); i++) {
			const char *t = json_string_value(json_array_get(sx, i));
			char f[32];
			snprintf(f, sizeof f, "population.sexes[%zu]", i);
			if (t == NULL || sim_sex_parse(t, &sexes[nsex]) != 0)
				return refuse(b, f, "must be \"female\" or \"male\"");
			if (nsex == 1 && sexes[0] == sexes[1])
				return refuse(b, f, "repeats an earlier sex");
			nsex++;
		}
	}
	json_t *jn = json_object_get(p, "n");
	if (!json_is_integer(jn) || json_integer_value(jn) < nsex || json_integer_value(jn) > ENV_MAX_PEOPLE)
		return refuse(b, "population.n", "required: an integer from the number of sexes to %d (people in all, "
			      "split evenly over the sexes)", ENV_MAX_PEOPLE);
	json_t *js = json_object_get(p, "seed");
	if (js && (!json_is_integer(js) || json_integer_value(js) < 0 ||
		   json_integer_value(js) > (json_int_t)(INT64_C(1) << 53)))
		return refuse(b, "population.seed", "must be an integer from 0 to 2^53");
	unsigned what = SIM_SAMPLE_STATURE | SIM_SAMPLE_MASS | SIM_SAMPLE_STRENGTH;
	json_t *jsa = json_object_get(p, "sample");
	if (jsa) {
		if (!json_is_array(jsa) || json_array_size(jsa) == 0)
			return refuse(b, "population.sample",
				      "must be a non-empty array of stature_m, body_mass_kg, strength_percentile");
		what = 0;
		for (size_t i = 0; i < json_array_size(jsa); i++) {
			unsigned bit;
			const char *t = json_string_value(json_array_get(jsa, i));
			if (t == NULL || sim_sample_key(t, &bit) != 0) {
				char f[32];
				snprintf(f, sizeof f, "population.sample[%zu]", i);
				return refuse(b, f, "unknown sample key (stature_m, body_mass_kg, strength_percentile)");
			}
			what |= bit;
		}
	}
	const struct sim_pop_fit *fits = r->s->h.population_fits ? r->s->h.population_fits(r->s->h.ud) : NULL;
	if (fits == NULL)
		return refuse(b, "population", "this htatd has no population fit (models/population.json)");
	int64_t n = json_integer_value(jn), seed = js ? json_integer_value(js) : 1;
	json_t *sexes_j = json_array(), *sample_j = json_array();
	for (int j = 0; j < 3; j++)
		if ((what >> j) & 1)
			json_array_append_new(sample_j, json_string(person_keys[j]));
	for (int si = 0; si < nsex; si++) {
		int cnt = (int)(n / nsex + (si < n % nsex));
		json_array_append_new(sexes_j, json_string(sim_sex_name(sexes[si])));
		struct sim_person base = {0, 0, 0}, *pp = base_xcalloc((size_t)cnt, sizeof *pp);
		/* sex i draws with seed + i: the sexes' people are independent */
		sim_population_sample(&fits[sexes[si]], (uint64_t)(seed + si), cnt, what, &base, pp);
		for (int i = 0; i < cnt; i++) {
			json_t *o = json_pack("{s:s}", "sex", sim_sex_name(sexes[si]));
			double val[3] = {pp[i].stature_m, pp[i].body_mass_kg, pp[i].strength_percentile};
			for (int j = 0; j < 3; j++)
				if ((what >> j) & 1)
					json_object_set_new(o, person_keys[j], json_real(val[j]));
			json_array_append_new(e->people, o);
		}
		free(pp);
	}
	json_object_set_new(e->spec, "population",
			    json_pack("{s:o, s:I, s:I, s:o, s:n}", "sexes", sexes_j, "n", (json_int_t)n, "seed",
				      (json_int_t)seed, "sample", sample_j, "same_people_as"));
	return 0;
}

static int parse_request(struct api_req *r, json_t *body, struct env_req *e, struct env_bad *b)
{
	if (!json_is_object(body))
		return refuse(b, "body", "an envelope must be a JSON object");
	if (only_keys(body, "",
		      (const char *const[]){"base", "population", "com", "mass_kg", "tolerance_kg", "search", "limit",
					    "coverage", "label", "priority", NULL},
		      "base, population, com, mass_kg, tolerance_kg, search, limit, coverage, label, priority", b))
		return -1;
	if (parse_base(body, e, b) || parse_com(body, e, b) || parse_search(body, e, b) ||
	    parse_population(r, body, e, b))
		return -1;
	sim_envelope_search_of(e->spec, &e->search, &e->metric);
	size_t people = json_array_size(e->people);
	size_t cells = people * (size_t)e->ncom;
	size_t per = (size_t)sim_envelope_max_runs(&e->search);
	if (cells > ENV_MAX_CELLS)
		return refuse(b, "population.n", "%zu people x %d CoM positions = %zu cells; at most %d are allowed",
			      people, e->ncom, cells, ENV_MAX_CELLS);
	if (cells * per > ENV_MAX_RUNS)
		return refuse(b, "tolerance_kg",
			      "%zu cells x up to %zu runs a search = %zu runs at most; at most %d are allowed (fewer people "
			      "or positions, or a coarser tolerance)",
			      cells, per, cells * per, ENV_MAX_RUNS);
	json_object_set(e->spec, "people", e->people);
	return 0;
}

/* The setup checker's field of a first-round setup, as the request names
 * it. */
static void map_field(const char *field, int mass_is_min, int com, char *out, size_t len)
{
	if (strcmp(field, "hbe.mass_kg") == 0)
		snprintf(out, len, "mass_kg.%s", mass_is_min ? "min" : "max");
	else if (strncmp(field, "hbe.com_m", 9) == 0 || strncmp(field, "hbe", 3) == 0)
		snprintf(out, len, "com.values_m[%d]", com);
	else if (strcmp(field, "sex") == 0 || strcmp(field, "stature_m") == 0 || strcmp(field, "body_mass_kg") == 0)
		snprintf(out, len, "population");
	else
		snprintf(out, len, "base%s%s", field[0] ? "." : "", field);
}

int api_envelopes_post(struct api_req *r)
{
	int rv = 0;
	json_t *body;
	const char *key;
	char bh[17];
	if (api_post_prelude(r, &body, &key, bh, &rv))
		return rv;
	int prio;
	if (api_parse_priority(r, body, &prio, &rv) != 0) {
		json_decref(body);
		return rv;
	}
	struct env_req e = {.spec = json_object(), .people = json_array()};
	struct env_bad b;
	if (parse_request(r, body, &e, &b) != 0) {
		rv = api_problem(r, 400, b.field, "%s", b.msg);
		goto out;
	}
	json_object_set_new(e.spec, "priority", json_integer(prio));
	json_object_set_new(e.spec, "submitted_by", json_string(r->who));
	/* the first round (core/envelope.c): every cell at max, checked as any setup */
	size_t people = json_array_size(e.people), cells = people * (size_t)e.ncom, n = 0;
	struct sim_env_cell first;
	sim_envelope_cell(&e.search, NULL, 0, &first);
	struct q_new *nw = base_xcalloc(cells * 2, sizeof *nw);
	struct q_env_run *er = base_xcalloc(cells * 2, sizeof *er);
	char **canon = base_xcalloc(cells * 2, sizeof *canon), **labels = base_xcalloc(cells * 2, sizeof *labels);
	char (*hash)[17] = base_xcalloc(cells * 2, sizeof *hash);
	int bad = 0;
	int maxatt = r->s->cfg.max_attempts > 0 ? r->s->cfg.max_attempts : 5;
	for (size_t pi = 0; pi < people && !bad; pi++)
		for (int ci = 0; ci < e.ncom && !bad; ci++)
			for (int k = 0; k < first.nnext && !bad; k++) {
				json_t *setup = sim_envelope_setup(e.spec, (int)pi, ci, first.next[k]);
				char field[128] = "", err[BASE_ERR_LEN] = "";
				if (r->s->h.check(r->s->h.ud, setup, &canon[n], hash[n], field, sizeof field, err) != 0) {
					char f[160];
					map_field(field, first.next[k] == e.search.min_kg, ci, f, sizeof f);
					bad = 1; /* api_problem answers 0 once the reply is queued */
					rv = api_problem(r, 400, f, "%s: %s (person %zu, the run at %g kg)", f, err, pi + 1,
							 first.next[k]);
				} else {
					labels[n] = base_xstrdup(json_string_value(json_object_get(setup, "label")));
					nw[n] = (struct q_new){canon[n], hash[n], labels[n], prio, maxatt, r->who};
					er[n] = (struct q_env_run){0, (int)pi, ci, first.next[k]};
					n++;
				}
				json_decref(setup);
			}
	if (bad)
		goto free_runs;
	char err[BASE_ERR_LEN] = "";
	int64_t id = 0, batch = 0, active = 0;
	int64_t *ids = base_xcalloc(n, sizeof *ids);
	int rc = q_begin(r->s->q, err);
	if (rc == 0 && r->who[0] && r->quota.max_queued > 0 &&
	    (rc = q_active_count(r->s->q, r->who, &active, err)) == 0 && active + (int64_t)n > r->quota.max_queued) {
		q_rollback(r->s->q);
		free(ids);
		r->retry_after = 60;
		rv = api_problem(r, 429, NULL,
				 "token %s: the envelope's first %zu runs would pass its max_queued of %" PRId64
				 " (%" PRId64 " queued or running now): nothing was submitted",
				 r->who, n, r->quota.max_queued, active);
		goto free_runs;
	}
	if (rc == 0)
		rc = q_envelope_new(r->s->q, e.spec, base_now_ms(), &id, &batch, err);
	if (rc == 0)
		rc = q_submit(r->s->q, nw, (int)n, batch, ids, err);
	for (size_t i = 0; i < n; i++)
		er[i].run_id = ids[i];
	if (rc == 0)
		rc = q_envelope_runs_add(r->s->q, id, er, (int)n, err);
	char location[64];
	snprintf(location, sizeof location, "/api/v1/envelopes/%" PRId64, id);
	json_t *reply = json_pack("{s:I, s:I, s:I, s:I, s:I}", "id", (json_int_t)id, "batch_id", (json_int_t)batch,
				  "cells", (json_int_t)cells, "count", (json_int_t)n, "max_runs",
				  (json_int_t)(cells * (size_t)sim_envelope_max_runs(&e.search)));
	char *text = json_dumps(reply, JSON_COMPACT);
	json_decref(reply);
	if (rc == 0 && key) {
		size_t need = strlen(location) + strlen(text) + 2;
		char *both = base_xmalloc(need);
		snprintf(both, need, "%s\n%s", location, text);
		rc = q_idem_put(r->s->q, key, bh, 201, both, err);
		free(both);
	}
	if (rc == 0)
		rc = q_commit(r->s->q, err);
	free(ids);
	if (rc != 0) {
		q_rollback(r->s->q);
		free(text);
		rv = api_q_error(r, rc, err);
		goto free_runs;
	}
	if (r->s->h.queued)
		r->s->h.queued(r->s->h.ud);
	api_changed(r->s);
	size_t len = strlen(text);
	text = base_xrealloc(text, len + 2);
	text[len++] = '\n';
	text[len] = '\0';
	rv = api__reply_created(r, location, text, len, 0);
free_runs:
	for (size_t i = 0; i < cells * 2; i++) {
		free(canon[i]);
		free(labels[i]);
	}
	free(canon);
	free(labels);
	free(hash);
	free(nw);
	free(er);
out:
	json_decref(e.spec);
	json_decref(e.people);
	json_decref(body);
	return rv;
}

/* The envelope r->id with what it says now: 0, or replied. */
static int envelope_now(struct api_req *r, json_t **env, json_t **res, int *rv)
{
	char err[BASE_ERR_LEN] = "";
	int rc = api_envelope_load(r->s->q, r->id, env, res, err);
	if (rc != 0) {
		*rv = rc == Q_ENOTFOUND ? api_problem(r, 404, NULL, "no such envelope %" PRId64, r->id)
					: api_q_error(r, rc, err);
		return -1;
	}
	return 0;
}

int api_envelope_get(struct api_req *r)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	char etag[64];
	snprintf(etag, sizeof etag, "\"e%" PRId64 "-%" PRId64 "\"", r->id, q_change_seq(r->s->q));
	if (api_not_modified(r, etag, &rv))
		return rv;
	json_t *env, *res;
	if (envelope_now(r, &env, &res, &rv) != 0)
		return rv;
	json_t *spec = json_deep_copy(json_object_get(env, "spec"));
	json_object_del(spec, "people");
	json_t *out = json_pack("{s:O, s:O, s:O, s:O, s:o}", "id", json_object_get(env, "id"), "batch_id",
				json_object_get(env, "batch_id"), "created_at", json_object_get(env, "created_at"),
				"finished_at", json_object_get(env, "finished_at"), "request", spec);
	json_object_update(out, res);
	json_decref(res);
	json_decref(env);
	return api_reply_json(r, 200, out, etag);
}

/* t appended to the CSV text. */
static void csv_str(char **buf, size_t *len, size_t *cap, const char *t)
{
	size_t n = strlen(t);
	if (*len + n + 1 > *cap) {
		*cap = (*len + n + 1) * 2;
		*buf = base_xrealloc(*buf, *cap);
	}
	memcpy(*buf + *len, t, n + 1);
	*len += n;
}

/* One cell: a number with %.10g, a string (the table's are plain words),
 * true/false, or empty for null. */
static void csv_cell(char **buf, size_t *len, size_t *cap, json_t *v)
{
	char t[64] = "";
	if (json_is_number(v))
		snprintf(t, sizeof t, "%.10g", json_number_value(v));
	else if (json_is_string(v))
		snprintf(t, sizeof t, "%s", json_string_value(v));
	else if (json_is_boolean(v))
		snprintf(t, sizeof t, "%s", json_is_true(v) ? "true" : "false");
	csv_str(buf, len, cap, t);
}

int api_envelope_csv(struct api_req *r)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	json_t *env, *res;
	if (envelope_now(r, &env, &res, &rv) != 0)
		return rv;
	size_t len = 0, cap = 4096;
	char *buf = base_xmalloc(cap);
	buf[0] = '\0';
	json_t *t = api_envelope_rows(res), *row;
	size_t i;
	json_array_foreach(t, i, row)
	{
		for (size_t k = 0; k < json_array_size(row); k++) {
			csv_cell(&buf, &len, &cap, json_array_get(row, k));
			csv_str(&buf, &len, &cap, k + 1 < json_array_size(row) ? "," : "\r\n");
		}
	}
	json_decref(t);
	json_decref(res);
	json_decref(env);
	char name[64];
	snprintf(name, sizeof name, "htat-envelope-%" PRId64 ".csv", r->id);
	return api_reply_bytes(r, 200, "text/csv; charset=utf-8", buf, len, name);
}
