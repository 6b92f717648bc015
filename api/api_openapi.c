/*
 * api_openapi.c -- GET /api/v1/openapi.json: the OpenAPI 3.1 document of
 * API v1, built from the tables the server itself uses so that it cannot
 * drift from them:
 *   - the paths: one operation per entry of the route table (api_route.c),
 *     described by the table below; api_openapi_check() (tests/api/
 *     test_openapi.c) fails when a route has no description or a
 *     description no route;
 *   - the setup's schema: the field table of GET /api/v1/options (types,
 *     enums, units, ranges; htatd's htd_models_options);
 *   - the summary's schema: core's metric table (metric.h);
 *   - the run states: the queue's state names (q.h).
 * The query parameters of each operation are listed here; tests/api/
 * openapi.sh checks them against the server (each documented one is
 * accepted, an undocumented one refused) and validates the document with
 * an OpenAPI validator and the replies against their schemas.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api_int.h"
#include "base.h"
#include "metric.h"
#include "sim.h"

/* What a request body is. */
enum body_kind { B_NONE, B_SETUP_OR_BATCH, B_SWEEP, B_STO, B_ENVELOPE };

/* A response: status, content type ("" = none), schema ($ref name or NULL). */
struct resp {
	int status;
	const char *type;
	const char *schema;
	const char *description;
};

struct op_doc {
	const char *method, *pattern;
	const char *id, *summary;
	const char *query;   /* comma-separated names of the query parameters */
	enum body_kind body;
	struct resp ok[3];   /* the successful replies */
	const char *errors;  /* comma-separated problem statuses besides 401, 500 */
};

#define J "application/json"
#define T "text/plain; charset=utf-8"

static const struct op_doc ops[] = {
	{"GET", "/healthz", "getHealth", "Liveness, version, queue counts, workers (no token needed)", "", B_NONE,
	 {{200, J, "Health", "up"}, {503, J, "Health", "draining"}}, ""},
	{"GET", "/metrics", "getMetrics", "Prometheus text: runs by state, run durations, HTTP replies, workers", "",
	 B_NONE, {{200, "text/plain; version=0.0.4; charset=utf-8", NULL, "the metrics"}}, ""},
	{"GET", "/api/v1/options", "getOptions",
	 "Sexes, activities, fatigue levels, HBE presets, every setup field, the metrics and thresholds", "", B_NONE,
	 {{200, J, "Options", "the options"}}, "400"},
	{"GET", "/api/v1/openapi.json", "getOpenAPI", "This document", "", B_NONE,
	 {{200, J, NULL, "the OpenAPI 3.1 document"}}, "400"},
	{"GET", "/api/v1/events", "getEvents", "Server-sent events of every change", "since", B_NONE,
	 {{200, "text/event-stream", NULL, "the event stream"}}, "400,503"},
	{"GET", "/api/v1/simulations", "listSimulations", "Runs, newest first by default", "state,batch,limit,cursor,ids,order",
	 B_NONE, {{200, J, "RunList", "a page of runs"}, {304, "", NULL, "not modified"}}, "400"},
	{"POST", "/api/v1/simulations", "postSimulations", "One setup, or a batch of setups", "", B_SETUP_OR_BATCH,
	 {{201, J, "RunOrBatch", "created"}, {200, J, "RunOrBatch", "an idempotent replay"}},
	 "400,413,415,422,503"},
	{"GET", "/api/v1/simulations/{id}", "getSimulation", "One run", "", B_NONE,
	 {{200, J, "Run", "the run"}, {304, "", NULL, "not modified"}}, "400,404"},
	{"DELETE", "/api/v1/simulations/{id}", "deleteSimulation", "Delete a run that is not running", "", B_NONE,
	 {{204, "", NULL, "deleted"}}, "400,404,409"},
	{"POST", "/api/v1/simulations/{id}/cancel", "cancelSimulation", "Cancel a queued or running run", "", B_NONE,
	 {{200, J, "Run", "canceled, or already final"}, {202, J, "Run", "the worker was signalled"}}, "400,404"},
	{"POST", "/api/v1/simulations/{id}/retry", "retrySimulation", "A failed or canceled run back to the queue", "",
	 B_NONE, {{200, J, "Run", "queued again"}}, "400,404,409"},
	{"GET", "/api/v1/simulations/{id}/series", "getSeries", "The time series of a done run as JSON channels", "",
	 B_NONE, {{200, J, "Series", "the series"}, {304, "", NULL, "not modified"}}, "400,404,409"},
	{"GET", "/api/v1/simulations/{id}/series.csv", "getSeriesCsv", "The time series as CSV", "", B_NONE,
	 {{200, "text/csv; charset=utf-8", NULL, "the series"}}, "400,404,409"},
	{"GET", "/api/v1/simulations/{id}/series.sto", "getSeriesSto",
	 "The time series as an OpenSim storage file", "", B_NONE,
	 {{200, T, NULL, "the series"}}, "400,404,409"},
	{"GET", "/api/v1/simulations/{id}/timeline", "getTimeline",
	 "A done mission's timeline, one row per macro step: its columns in timeline.csv's order with the name, "
	 "unit and label of core's timeline table (404 for a run that is not a mission)",
	 "", B_NONE, {{200, J, "Timeline", "the timeline"}}, "400,404,409"},
	{"GET", "/api/v1/simulations/{id}/timeline.csv", "getTimelineCsv", "A done mission's timeline.csv as stored",
	 "", B_NONE, {{200, "text/csv; charset=utf-8", NULL, "the timeline"}}, "400,404,409"},
	{"GET", "/api/v1/simulations/{id}/model.osim", "getModelOsim",
	 "The run's model as an OpenSim 4 model file (Content-Encoding: gzip when Accept-Encoding allows it; 404 for "
	 "a run done by an htatd that kept no models)",
	 "", B_NONE, {{200, "application/xml", NULL, "the model"}}, "400,404,409"},
	{"POST", "/api/v1/sweeps", "postSweep", "The Cartesian product of a base setup's varied fields as one batch", "",
	 B_SWEEP, {{201, J, "BatchCreated", "created"}, {200, J, "BatchCreated", "an idempotent replay"}},
	 "400,413,415,422,503"},
	{"GET", "/api/v1/sweeps/{id}", "getSweep", "A sweep: its request, counts by state, and each run", "", B_NONE,
	 {{200, J, "Batch", "the sweep"}, {304, "", NULL, "not modified"}}, "400,404"},
	{"GET", "/api/v1/batches/{id}", "getBatch", "A batch (the same as a sweep)", "", B_NONE,
	 {{200, J, "Batch", "the batch"}, {304, "", NULL, "not modified"}}, "400,404"},
	{"POST", "/api/v1/populations", "postPopulation",
	 "n people sampled from the ANSUR II fit of the base setup's sex (stature and body mass jointly, strength "
	 "percentile uniformly) as one batch; the same seed, the same people",
	 "", B_NONE, {{201, J, "BatchCreated", "created"}, {200, J, "BatchCreated", "an idempotent replay"}},
	 "400,413,415,422,503"},
	{"GET", "/api/v1/populations/{id}", "getPopulation",
	 "A population: its people, counts by state, and per metric the mean, SD and P5/25/50/75/95 over its done "
	 "runs; over=METRIC:VALUE the fraction above a threshold",
	 "over", B_NONE, {{200, J, NULL, "the population"}, {304, "", NULL, "not modified"}}, "400,404"},
	{"POST", "/api/v1/envelopes", "postEnvelope",
	 "An HBE guidance envelope: per person of a population and HBE centre-of-mass position, the largest HBE mass "
	 "within a limit on a key metric (a search over mass whose runs are ordinary runs of one batch), and per "
	 "position the mass a share of the people stays within, with a 95 % distribution-free interval",
	 "", B_ENVELOPE, {{201, J, "EnvelopeCreated", "created"}, {200, J, "EnvelopeCreated", "an idempotent replay"}},
	 "400,413,415,422,429,503"},
	{"GET", "/api/v1/envelopes/{id}", "getEnvelope",
	 "An envelope: its request, progress, per CoM position the mass limit per coverage with its interval, per "
	 "person the limits, the runs' counts",
	 "", B_NONE, {{200, J, "Envelope", "the envelope"}, {304, "", NULL, "not modified"}}, "400,404"},
	{"GET", "/api/v1/envelopes/{id}/envelope.csv", "getEnvelopeCsv",
	 "The envelope's table: one row per CoM position and coverage", "", B_NONE,
	 {{200, "text/csv; charset=utf-8", NULL, "the table"}}, "400,404"},
	{"GET", "/api/v1/export.csv", "exportCsv", "One row per run: setup, times, metrics", "ids,batch", B_NONE,
	 {{200, "text/csv; charset=utf-8", NULL, "the export"}}, "400,404"},
	{"GET", "/api/v1/export.xlsx", "exportXlsx",
	 "A Summary sheet, a sheet per done run's series, a Timeline sheet of missions and, for an envelope's batch, "
	 "an Envelope sheet",
	 "ids,batch",
	 B_NONE, {{200, "application/vnd.openxmlformats-officedocument.spreadsheetml.sheet", NULL, "the export"}},
	 "400,404"},
	{"GET", "/api/v1/activities", "listActivities", "The built-in activities, then the uploaded ones by name", "",
	 B_NONE, {{200, J, "ActivityList", "the activities"}}, "400"},
	{"POST", "/api/v1/activities", "postActivity",
	 "Upload an OpenSim .sto/.mot (text/plain, at most 1 MiB and 60 s) as the activity custom:NAME; a bad file "
	 "is 400 naming its line and column (field body); the same body again 200, another body under the name 409",
	 "name", B_STO, {{201, J, "Activity", "stored"}, {200, J, "Activity", "the same body was stored already"}},
	 "400,403,409,413,415,503"},
	{"GET", "/api/v1/activities/{name}", "getActivity", "One activity, built-in or uploaded (by its bare name)", "",
	 B_NONE, {{200, J, "Activity", "the activity"}}, "400,404"},
	{"GET", "/api/v1/activities/{name}/frames", "getFrames",
	 "Sagittal-plane positions for the page's animation of an activity; an uploaded one's are computed once "
	 "(503 with Retry-After until they are)", "sex,hbe_com_m", B_NONE,
	 {{200, J, "Frames", "the frames"}}, "400,404,503"},
	{"POST", "/api/v1/admin/backup", "postBackup",
	 "Start an online backup of the database (admin role; SQLite's backup API, a few pages per loop turn)", "",
	 B_NONE, {{202, J, NULL, "started; GET the Location for its state"}}, "403,404,409,429"},
	{"GET", "/api/v1/admin/backup", "getBackup", "The state of the last backup and its file (admin role)", "",
	 B_NONE, {{200, J, NULL, "the backup's state"}}, "403,404,429"},
	{"GET", "/static/vendor/chart.js", "getChartJs", "Chart.js as Debian packages it", "", B_NONE,
	 {{200, "application/javascript", NULL, "the script"}}, "404"},
};

static const struct op_doc *find_op(const char *method, const char *pattern)
{
	for (size_t i = 0; i < sizeof ops / sizeof ops[0]; i++)
		if (strcmp(ops[i].method, method) == 0 && strcmp(ops[i].pattern, pattern) == 0)
			return &ops[i];
	return NULL;
}

int api_openapi_check(char *err, size_t len)
{
	int n = api_route_count();
	for (int k = 0; k < n; k++) {
		const char *m, *p;
		api_route_info(k, &m, &p);
		if (find_op(m, p) == NULL) {
			snprintf(err, len, "route %s %s has no description in api_openapi.c", m, p);
			return -1;
		}
	}
	for (size_t i = 0; i < sizeof ops / sizeof ops[0]; i++) {
		int found = 0;
		for (int k = 0; k < n && !found; k++) {
			const char *m, *p;
			api_route_info(k, &m, &p);
			found = strcmp(m, ops[i].method) == 0 && strcmp(p, ops[i].pattern) == 0;
		}
		if (!found) {
			snprintf(err, len, "description %s %s has no route", ops[i].method, ops[i].pattern);
			return -1;
		}
	}
	return 0;
}

static json_t *ref(const char *name)
{
	char b[128];
	snprintf(b, sizeof b, "#/components/schemas/%s", name);
	return json_pack("{s:s}", "$ref", b);
}

/* ---- schemas ------------------------------------------------------------ */

/* One field of the options' table as a JSON Schema. */
static json_t *field_schema(json_t *f)
{
	const char *type = json_string_value(json_object_get(f, "type"));
	json_t *s = json_object();
	json_t *d = json_object_get(f, "description"), *u = json_object_get(f, "unit");
	if (json_is_string(d)) {
		char b[600];
		snprintf(b, sizeof b, "%s%s%s%s", json_string_value(d), json_is_string(u) ? " (" : "",
		         json_is_string(u) ? json_string_value(u) : "", json_is_string(u) ? ")" : "");
		json_object_set_new(s, "description", json_string(b));
	}
	json_t *mn = json_object_get(f, "min"), *mx = json_object_get(f, "max");
	if (type && strcmp(type, "enum") == 0) {
		json_object_set_new(s, "type", json_string("string"));
		json_object_set(s, "enum", json_object_get(f, "values"));
	} else if (type && strcmp(type, "number") == 0) {
		json_object_set_new(s, "type", json_string("number"));
		if (mn)
			json_object_set(s, "minimum", mn);
		if (mx)
			json_object_set(s, "maximum", mx);
	} else if (type && strcmp(type, "vector") == 0) {
		json_t *len = json_object_get(f, "length");
		json_t *items = json_pack("{s:s}", "type", "number");
		if (mn)
			json_object_set(items, "minimum", mn);
		if (mx)
			json_object_set(items, "maximum", mx);
		json_object_set_new(s, "type", json_string("array"));
		json_object_set_new(s, "items", items);
		if (json_is_integer(len)) {
			json_object_set(s, "minItems", len);
			json_object_set(s, "maxItems", len);
		} else if (json_is_array(len) && json_array_size(len) == 2) {
			json_object_set(s, "minItems", json_array_get(len, 0));
			json_object_set(s, "maxItems", json_array_get(len, 1));
		}
	} else if (type && strcmp(type, "string") == 0) {
		json_object_set_new(s, "type", json_string("string"));
		json_t *ml = json_object_get(f, "max_length");
		if (ml)
			json_object_set(s, "maxLength", ml);
	}
	json_t *def = json_object_get(f, "default");
	if (def)
		json_object_set(s, "default", def);
	return s;
}

/* An activity's id: a built-in one of the options' enum e, or an uploaded
 * one's "custom:NAME" (POST /api/v1/activities). */
static json_t *activity_schema(json_t *e, json_t *description)
{
	char pat[64];
	snprintf(pat, sizeof pat, "^%s[a-z0-9_-]{1,%d}$", SIM_CUSTOM_PREFIX, SIM_CUSTOM_NAME_MAX);
	json_t *s = json_pack("{s:[{s:s, s:O},{s:s, s:s}]}", "anyOf", "type", "string", "enum", e, "type", "string",
	                      "pattern", pat);
	if (s && json_is_string(description))
		json_object_set(s, "description", description);
	return s;
}

/* A custom activity's version: its file's content hash. */
static json_t *version_schema(const char *what)
{
	return json_pack("{s:s, s:s, s:s}", "type", "string", "pattern", "^[0-9a-f]{16}$", "description", what);
}

/* "mission": {"segments": [{activity, activity_version?, duration_s, hbe?}]}
 * (docs/user-guide.md "Missions"); hbe is the setup's HBE schema. */
static json_t *mission_schema(json_t *act_enum, const json_t *hbe)
{
	json_t *seg = json_pack(
	    "{s:s, s:{s:o, s:o, s:{s:s, s:i, s:f, s:s}, s:O}, s:[ss], s:b}", "type", "object", "properties", "activity",
	    activity_schema(act_enum, NULL), "activity_version",
	    version_schema("an uploaded activity's version (htatd puts the stored one in; a given one must be it)"),
	    "duration_s", "type", "number", "exclusiveMinimum", 0, "maximum", SIM_SETUP_MAX_MISSION_S, "description",
	    "the segment's duration (s); at most 24 h in all", "hbe", hbe, "required", "activity", "duration_s",
	    "additionalProperties", 0);
	return json_pack("{s:s, s:{s:{s:s, s:o, s:i, s:i}}, s:[s], s:b, s:s}", "type", "object", "properties",
	                 "segments", "type", "array", "items", seg, "minItems", 1, "maxItems", SIM_SETUP_MAX_SEGMENTS,
	                 "required", "segments", "additionalProperties", 0, "description",
	                 "a mission: its segments in order, the fatigue carried through (docs/user-guide.md \"Missions\")");
}

/* The setup (docs/design.md §5) from the options' field table: top-level fields
 * by name, the hbe.* and cmc.* fields inside "hbe" and "cmc", then what
 * the table does not list: a custom activity's version and a mission.  The
 * activity is required unless there is a mission (its first segment's). */
static json_t *setup_schema(const json_t *options)
{
	json_t *fields = json_object_get(options, "fields");
	json_t *props = json_object(), *hprops = json_object(), *cprops = json_object(), *req = json_array();
	json_t *act_enum = json_object_get(json_object_get(fields, "activity"), "values");
	const char *k;
	json_t *f;
	json_object_foreach(fields, k, f)
	{
		if (strncmp(k, "hbe.", 4) == 0 || strncmp(k, "cmc.", 4) == 0) {
			json_object_set_new(k[0] == 'h' ? hprops : cprops, k + 4, field_schema(f));
			continue;
		}
		json_t *fs = field_schema(f);
		if (strcmp(k, "activity") == 0) {
			json_t *any = activity_schema(json_object_get(fs, "enum"), json_object_get(fs, "description"));
			json_decref(fs);
			fs = any;
		}
		if (strcmp(k, "label") == 0) {
			json_t *t = json_pack("[ss]", "string", "null");
			json_object_set_new(fs, "type", t);
		}
		json_object_set_new(props, k, fs);
		if (json_is_true(json_object_get(f, "required")) && strcmp(k, "activity") != 0)
			json_array_append_new(req, json_string(k));
	}
	json_t *hbe = json_pack("{s:[ss], s:o, s:b, s:s}", "type", "object", "null", "properties", hprops,
	                        "additionalProperties", 0, "description",
	                        "a preset ({\"preset\": ID}) or mass properties; mass_kg 0 or null = no HBE");
	json_object_set_new(props, "mission", mission_schema(act_enum, hbe));
	json_object_set_new(props, "hbe", hbe);
	json_object_set_new(props, "cmc",
	                    json_pack("{s:[ss], s:o, s:b, s:s}", "type", "object", "null", "properties", cprops,
	                              "additionalProperties", 0, "description", "advanced: computed muscle control"));
	json_object_set_new(props, "activity_version",
	                    version_schema("an uploaded activity's version (htatd puts the stored one in; a given one "
	                                   "must be it); a mission's are its segments'"));
	return json_pack("{s:s, s:o, s:o, s:[{s:[s]},{s:[s]}], s:b}", "type", "object", "properties", props, "required",
	                 req, "anyOf", "required", "activity", "required", "mission", "additionalProperties", 0);
}

/* The summary of a done run: core's metric table, then what the run was of. */
static json_t *summary_schema(void)
{
	json_t *props = json_object(), *req = json_array();
	for (int i = 0; i < sim_metric_count(); i++) {
		const struct sim_metric *mt = sim_metric_at(i);
		char d[512];
		snprintf(d, sizeof d, "%s (%s)", mt->description, mt->unit);
		if (mt->mission) {
			/* a mission's metric: only in a mission's summary, null when never reached */
			json_object_set_new(props, mt->name,
			                    json_pack("{s:[ss], s:s, s:s}", "type", "number", "null", "title", mt->label,
			                              "description", d));
			continue;
		}
		const char *type = mt->type == SIM_METRIC_INT      ? "integer"
		                   : mt->type == SIM_METRIC_STRING ? "string"
		                                                   : "number";
		json_object_set_new(props, mt->name,
		                    json_pack("{s:s, s:s, s:s}", "type", type, "title", mt->label, "description", d));
		json_array_append_new(req, json_string(mt->name));
	}
	json_object_set_new(props, "model_version", json_pack("{s:s}", "type", "string"));
	json_object_set_new(props, "warnings", json_pack("{s:s, s:{s:s}}", "type", "array", "items", "type", "string"));
	return json_pack("{s:s, s:o, s:o}", "type", "object", "properties", props, "required", req);
}

/* GET /api/v1/options: its keys, and its metrics[] as core's metric table
 * gives them (daemon/htatd/htd_models.c builds them), each with its group, one of
 * core's sim_metric_groups, what the metric measures (the page picks the
 * effort metrics by it). */
static json_t *options_schema(void)
{
	json_t *groups = json_array();
	for (int i = 0; sim_metric_groups[i]; i++)
		json_array_append_new(groups, json_string(sim_metric_groups[i]));
	json_t *metric = json_pack(
	    "{s:s, s:{s:{s:s}, s:{s:s}, s:{s:s}, s:{s:s}, s:{s:s}, s:{s:s}, s:{s:s, s:[sss]}, s:{s:s}, s:{s:s, s:o, s:s}},"
	    " s:[sssssssss]}",
	    "type", "object", "properties", "name", "type", "string", "unit", "type", "string", "label", "type", "string",
	    "description", "type", "string", "key", "type", "boolean", "digits", "type", "integer", "type", "type",
	    "string", "enum", "number", "integer", "string", "mission", "type", "boolean", "group", "type", "string",
	    "enum", groups, "description",
	    "what the metric measures: load (the neck's load), effort (a share of the available strength used), "
	    "strength (the strength available), hbe (the HBE's own), trust (how far to trust the result), time (when "
	    "in a mission), run (what was simulated)",
	    "required", "name", "unit", "label", "description", "key", "digits", "type", "mission", "group");
	json_t *fmodel = json_pack("{s:s, s:{s:{s:s}, s:{s:s}, s:{s:s}}, s:[sss]}", "type", "object", "properties", "id",
	                           "type", "string", "label", "type", "string", "default", "type", "boolean", "required",
	                           "id", "label", "default");
	return json_pack("{s:s, s:{s:{s:s, s:o}, s:{s:s, s:o, s:s}}, s:[ssssssssss]}", "type", "object", "properties",
	                 "metrics", "type", "array", "items", metric, "fatigue_models", "type", "array", "items", fmodel,
	                 "description",
	                 "the setup's fatigue_model choices, the default first (docs/validation.md, \"Fatigue over "
	                 "a working day\")",
	                 "required", "sexes", "activities", "fatigue_levels", "fatigue_models", "hbe_presets", "fields",
	                 "metrics", "thresholds", "limits", "timeline");
}

static json_t *states_enum(void)
{
	json_t *e = json_array();
	for (int i = 0; i < Q_NSTATES; i++)
		json_array_append_new(e, json_string(q_state_name((enum q_state)i)));
	return e;
}

static json_t *nullable(const char *type)
{
	return json_pack("{s:[ss]}", "type", type, "null");
}

/* The envelope's request, its 201 and GET's reply (api_envelope.c). */
static void envelope_schemas(json_t *s)
{
	json_t *metrics = json_array();
	for (int i = 0; i < sim_metric_count(); i++) {
		const struct sim_metric *m = sim_metric_at(i);
		if ((m->key || m->mission) && m->type != SIM_METRIC_STRING) /* mission metrics: a mission's base */
			json_array_append_new(metrics, json_string(m->name));
	}
	json_t *req = json_loads(
	    "{\"type\": \"object\", \"additionalProperties\": false, "
	    "\"required\": [\"base\", \"population\", \"com\", \"mass_kg\", \"limit\"], \"properties\": {"
	    "\"base\": {\"type\": \"object\", \"description\": \"a setup (an activity or a mission) without sex, hbe or "
	    "label\"},"
	    "\"population\": {\"type\": \"object\", \"additionalProperties\": false, \"properties\": {"
	    "  \"sexes\": {\"type\": \"array\", \"items\": {\"enum\": [\"female\", \"male\"]}, \"minItems\": 1, \"maxItems\": 2},"
	    "  \"n\": {\"type\": \"integer\", \"minimum\": 1, \"maximum\": 2000, \"description\": \"people in all, split evenly over the sexes\"},"
	    "  \"seed\": {\"type\": \"integer\", \"minimum\": 0},"
	    "  \"sample\": {\"type\": \"array\", \"items\": {\"enum\": [\"stature_m\", \"body_mass_kg\", \"strength_percentile\"]}},"
	    "  \"same_people_as\": {\"type\": \"integer\", \"minimum\": 1, \"description\": \"another envelope's id\"}}},"
	    "\"com\": {\"type\": \"object\", \"additionalProperties\": false, \"required\": [\"axis\", \"values_m\"], \"properties\": {"
	    "  \"axis\": {\"enum\": [\"x\", \"y\", \"z\"]},"
	    "  \"values_m\": {\"type\": \"array\", \"items\": {\"type\": \"number\"}, \"minItems\": 1, \"maxItems\": 32},"
	    "  \"x_m\": {\"type\": \"number\"}, \"y_m\": {\"type\": \"number\"}, \"z_m\": {\"type\": \"number\"}}},"
	    "\"mass_kg\": {\"type\": \"object\", \"additionalProperties\": false, \"required\": [\"min\", \"max\"], \"properties\": {"
	    "  \"min\": {\"type\": \"number\", \"minimum\": 0}, \"max\": {\"type\": \"number\"}}},"
	    "\"tolerance_kg\": {\"type\": \"number\", \"minimum\": 0.001, \"default\": 0.05},"
	    "\"search\": {\"enum\": [\"interpolate\", \"bisect\"], \"default\": \"interpolate\"},"
	    "\"limit\": {\"type\": \"object\", \"additionalProperties\": false, \"required\": [\"metric\"], \"properties\": {"
	    "  \"metric\": {\"type\": \"string\"}, \"max\": {\"type\": \"number\"}, \"min\": {\"type\": \"number\"}}},"
	    "\"coverage\": {\"type\": \"array\", \"items\": {\"type\": \"number\", \"exclusiveMinimum\": 0, \"exclusiveMaximum\": 1},"
	    "  \"minItems\": 1, \"maxItems\": 9},"
	    "\"label\": {\"type\": \"string\", \"maxLength\": 100},"
	    "\"priority\": {\"type\": \"integer\", \"minimum\": 0, \"maximum\": 9}}}",
	    0, NULL);
	json_object_set_new(json_object_get(json_object_get(json_object_get(json_object_get(req, "properties"), "limit"),
							  "properties"), "metric"),
			    "enum", metrics);
	json_object_set_new(s, "EnvelopeRequest", req);
	json_object_set_new(
	    s, "EnvelopeCreated",
	    json_loads("{\"type\": \"object\", \"required\": [\"id\", \"batch_id\", \"cells\", \"count\", \"max_runs\"], "
		       "\"properties\": {\"id\": {\"type\": \"integer\"}, \"batch_id\": {\"type\": \"integer\"}, "
		       "\"cells\": {\"type\": \"integer\"}, \"count\": {\"type\": \"integer\"}, "
		       "\"max_runs\": {\"type\": \"integer\"}}}",
		       0, NULL));
	json_object_set_new(
	    s, "Envelope",
	    json_loads(
		"{\"type\": \"object\", \"required\": [\"id\", \"state\", \"progress\", \"request\", \"cells\", \"runs\", "
		"\"com\", \"people\"], \"properties\": {"
		"\"id\": {\"type\": \"integer\"}, \"batch_id\": {\"type\": [\"integer\", \"null\"]},"
		"\"state\": {\"enum\": [\"running\", \"done\"]}, \"progress\": {\"type\": \"number\", \"minimum\": 0, \"maximum\": 1},"
		"\"created_at\": {\"type\": \"string\"}, \"finished_at\": {\"type\": [\"string\", \"null\"]},"
		"\"request\": {\"type\": \"object\"}, \"method\": {\"type\": \"object\"},"
		"\"cells\": {\"type\": \"object\", \"additionalProperties\": {\"type\": \"integer\"}},"
		"\"runs\": {\"type\": \"object\", \"additionalProperties\": {\"type\": \"number\"}},"
		"\"com\": {\"type\": \"array\", \"items\": {\"type\": \"object\", "
		"  \"required\": [\"index\", \"value_m\", \"com_m\", \"n\", \"complete\", \"limits\"], \"properties\": {"
		"  \"index\": {\"type\": \"integer\"}, \"value_m\": {\"type\": \"number\"},"
		"  \"com_m\": {\"type\": \"array\", \"items\": {\"type\": \"number\"}}, \"n\": {\"type\": \"integer\"},"
		"  \"below_min\": {\"type\": \"integer\"}, \"at_least_max\": {\"type\": \"integer\"}, \"complete\": {\"type\": \"boolean\"},"
		"  \"weight_moment_line_kg\": {\"type\": [\"number\", \"null\"], \"description\": \"the HBE mass whose weight "
		"moment about C0-C1 is 134 N*cm at this position\"},"
		"  \"limits\": {\"type\": \"array\", \"items\": {\"type\": \"object\", \"required\": [\"coverage\", \"mass_kg\", "
		"    \"ci_low_kg\", \"ci_high_kg\", \"ci_level\"], \"properties\": {"
		"    \"coverage\": {\"type\": \"number\"}, \"mass_kg\": {\"type\": [\"number\", \"null\"]},"
		"    \"bound\": {\"enum\": [\"\", \"below_min\", \"at_least_max\", \"no_people\"]}, \"rank\": {\"type\": \"integer\"},"
		"    \"ci_low_kg\": {\"type\": [\"number\", \"null\"]}, \"ci_high_kg\": {\"type\": [\"number\", \"null\"]},"
		"    \"ci_ranks\": {\"type\": \"array\", \"items\": {\"type\": \"integer\"}}, \"ci_level\": {\"type\": \"number\"}}}}}}},"
		"\"people\": {\"type\": \"array\", \"items\": {\"type\": \"object\", \"required\": [\"index\", \"sex\", \"limits\"], "
		"  \"properties\": {\"index\": {\"type\": \"integer\"}, \"sex\": {\"enum\": [\"female\", \"male\"]},"
		"  \"limits\": {\"type\": \"array\", \"items\": {\"type\": \"object\", \"required\": [\"state\", \"outcome\", \"mass_kg\"], "
		"    \"properties\": {\"state\": {\"enum\": [\"searching\", \"done\", \"failed\", \"canceled\"]},"
		"    \"outcome\": {\"enum\": [\"\", \"bracketed\", \"below_min\", \"at_least_max\"]},"
		"    \"mass_kg\": {\"type\": [\"number\", \"null\"]}, \"lo_kg\": {\"type\": [\"number\", \"null\"]},"
		"    \"hi_kg\": {\"type\": [\"number\", \"null\"]}, \"runs\": {\"type\": \"integer\"},"
		"    \"pending\": {\"type\": \"integer\"}, \"non_monotone\": {\"type\": \"boolean\"}}}}}}}}}",
		0, NULL));
}

static json_t *schemas(const json_t *options)
{
	json_t *s = json_object();
	json_object_set_new(s, "Setup", setup_schema(options));
	json_object_set_new(s, "Summary", summary_schema());
	json_object_set_new(
	    s, "Problem",
	    json_pack("{s:s, s:s, s:{s:{s:s}, s:{s:s}, s:{s:s}, s:{s:s}, s:{s:s}, s:{s:s, s:{s:s, s:{s:{s:s}, s:{s:s}}}}},"
	              " s:[sss]}",
	              "type", "object", "description", "RFC 9457 problem details (application/problem+json)",
	              "properties", "type", "type", "string", "title", "type", "string", "status", "type", "integer",
	              "detail", "type", "string", "instance", "type", "string", "errors", "type", "array", "items",
	              "type", "object", "properties", "field", "type", "string", "message", "type", "string",
	              "required", "title", "status", "detail"));
	json_t *run_props = json_pack(
	    "{s:{s:s, s:i}, s:{s:s, s:o}, s:{s:s}, s:o, s:o, s:{s:s, s:i, s:i}, s:o, s:o, s:o, s:{s:s}, s:{s:s},"
	    " s:{s:s, s:i, s:i}, s:{s:s}, s:o, s:{s:s}}",
	    "id", "type", "integer", "minimum", 1, "state", "type", "string", "enum", states_enum(), "setup", "type",
	    "object", "label", nullable("string"), "batch", nullable("integer"), "priority", "type", "integer", "minimum",
	    0, "maximum", 9, "created_at", nullable("string"), "started_at", nullable("string"), "finished_at",
	    nullable("string"), "attempts", "type", "integer", "max_attempts", "type", "integer", "progress", "type",
	    "number", "minimum", 0, "maximum", 1, "version", "type", "integer", "summary", ref("Summary"), "error",
	    "type", "object");
	json_object_set_new(s, "Run",
	                    json_pack("{s:s, s:o, s:[sssss]}", "type", "object", "properties", run_props, "required",
	                              "id", "state", "setup", "created_at", "version"));
	json_object_set_new(s, "RunList",
	                    json_pack("{s:s, s:{s:{s:s, s:o}, s:o}, s:[ss]}", "type", "object", "properties",
	                              "simulations", "type", "array", "items", ref("Run"), "next_cursor",
	                              nullable("string"), "required", "simulations", "next_cursor"));
	json_object_set_new(s, "BatchCreated",
	                    json_pack("{s:s, s:{s:{s:s}, s:{s:s, s:{s:s}}, s:{s:s}}, s:[sss]}", "type", "object",
	                              "properties", "batch_id", "type", "integer", "ids", "type", "array", "items", "type",
	                              "integer", "count", "type", "integer", "required", "batch_id", "ids", "count"));
	json_object_set_new(s, "RunOrBatch", json_pack("{s:[oo]}", "oneOf", ref("Run"), ref("BatchCreated")));
	json_object_set_new(
	    s, "BatchRequest",
	    json_pack("{s:s, s:{s:{s:s, s:o, s:i, s:i}, s:{s:s, s:i, s:i}}, s:[s], s:b}", "type", "object",
	              "properties", "simulations", "type", "array", "items", ref("Setup"), "minItems", 1, "maxItems",
	              API_MAX_BATCH, "priority", "type", "integer", "minimum", 0, "maximum", 9, "required",
	              "simulations", "additionalProperties", 0));
	json_object_set_new(
	    s, "SweepRequest",
	    json_pack("{s:s, s:{s:o, s:{s:s, s:s, s:{s:s}}, s:{s:s}, s:{s:s, s:i, s:i}}, s:[ss]}", "type", "object",
	              "properties", "base", ref("Setup"), "vary", "type", "object", "description",
	              "setup field path (\"hbe.mass_kg\", \"sex\") -> the values it takes", "additionalProperties",
	              "type", "array", "label", "type", "string", "priority", "type", "integer", "minimum", 0,
	              "maximum", 9, "required", "base", "vary"));
	json_object_set_new(
	    s, "Batch",
	    json_pack("{s:s, s:{s:{s:s}, s:{s:s}, s:{s:s}, s:{s:s, s:{s:s}}, s:{s:s, s:{s:s, s:{s:{s:s}, s:{s:s}, "
	              "s:o}}}}, s:[ssss]}",
	              "type", "object", "properties", "id", "type", "integer", "kind", "type", "string", "spec", "type",
	              "object", "counts", "type", "object", "additionalProperties", "type", "integer", "runs", "type",
	              "array", "items", "type", "object", "properties", "id", "type", "integer", "state", "type",
	              "string", "summary", ref("Summary"), "required", "id", "kind", "counts", "runs"));
	json_object_set_new(
	    s, "Series",
	    json_pack("{s:s, s:{s:{s:s}, s:{s:s, s:{s:s}}, s:{s:s, s:{s:s, s:{s:{s:s}, s:{s:s}, s:{s:s}}}}},"
	              " s:[ss]}",
	              "type", "object", "properties", "id", "type", "integer", "time_s",
	              "type", "array", "items", "type", "number", "channels", "type", "array", "items", "type", "object",
	              "properties", "name", "type", "string", "unit", "type", "string", "values", "type", "array",
	              "required", "id", "time_s"));
	json_object_set_new(
	    s, "Timeline",
	    json_pack("{s:s, s:{s:{s:s, s:i}, s:{s:s, s:i}, s:{s:s, s:{s:s, s:{s:{s:s}, s:{s:s}, s:{s:s}, s:{s:s, "
	              "s:{s:[sss]}}}, s:[ssss]}}}, s:[sss]}",
	              "type", "object", "properties", "id", "type", "integer", "minimum", 1, "rows", "type", "integer",
	              "minimum", 0, "columns", "type", "array", "items", "type", "object", "properties", "name", "type",
	              "string", "unit", "type", "string", "label", "type", "string", "values", "type", "array", "items",
	              "type", "number", "integer", "string", "required", "name", "unit", "label", "values", "required",
	              "id", "rows", "columns"));
	json_object_set_new(s, "Options", options_schema());
	envelope_schemas(s);
	json_object_set_new(s, "Health",
	                    json_pack("{s:s, s:{s:{s:s, s:[ss]}, s:{s:s}, s:{s:s}}, s:[sss]}", "type", "object",
	                              "properties", "status", "type", "string", "enum", "ok", "draining", "version",
	                              "type", "string", "queue", "type", "object", "required", "status", "version",
	                              "queue"));
	json_object_set_new(s, "Frames",
	                    json_pack("{s:s, s:{s:{s:s}, s:{s:s}}, s:[ss]}", "type", "object", "properties",
	                              "activity", "type", "string", "sex", "type", "string", "required", "activity",
	                              "sex"));
	json_object_set_new(
	    s, "Activity",
	    json_pack("{s:s, s:{s:{s:s}, s:{s:s}, s:{s:s, s:[ss]}, s:{s:s, s:s}, s:{s:s}, s:{s:s, s:{s:s}},"
		      " s:{s:s}, s:{s:s}, s:{s:s}, s:{s:[ss]}, s:{s:s}}, s:[ssss]}",
		      "type", "object", "properties", "id", "type", "string", "name", "type", "string", "kind", "type",
		      "string", "enum", "builtin", "custom", "version", "type", "string", "pattern", "^[0-9a-f]{16}$",
		      "duration_s", "type", "number", "columns", "type", "array", "items", "type", "string", "rows",
		      "type", "integer", "in_degrees", "type", "boolean", "created_at", "type", "string",
		      "submitted_by", "type", "string", "null", "frames", "type", "string", "required", "id", "name",
		      "kind", "frames"));
	json_object_set_new(s, "ActivityList",
			    json_pack("{s:s, s:{s:{s:s, s:o}}, s:[s]}", "type", "object", "properties", "items", "type",
				      "array", "items", ref("Activity"), "required", "items"));
	return s;
}

/* ---- paths -------------------------------------------------------------- */

static const char *status_text(int st)
{
	switch (st) {
	case 400: return "the request is malformed or names a bad value (errors[].field says which)";
	case 401: return "a token is required (Authorization: Bearer TOKEN)";
	case 403: return "the token's role does not allow this, or the run is another token's";
	case 404: return "no such run, batch, envelope, activity or file";
	case 405: return "the path exists with other methods (see Allow)";
	case 409: return "the run is not in a state that allows this";
	case 413: return "the body is larger than 1 MiB";
	case 415: return "the body's Content-Type is not the one required";
	case 422: return "the Idempotency-Key was used with another body";
	case 429: return "past the token's quota or request rate (see Retry-After)";
	case 503: return "htatd is draining or the database is busy or read-only";
	default: return "an internal error";
	}
}

static json_t *problem_response(int st)
{
	return json_pack("{s:s, s:{s:{s:o}}}", "description", status_text(st), "content", "application/problem+json",
	                 "schema", ref("Problem"));
}

static json_t *param(const char *name, const char *in)
{
	static const struct {
		const char *name, *desc;
	} q[] = {
	    {"state", "comma-separated run states"},
	    {"batch", "a batch id"},
	    {"limit", "runs per page, 1-1000 (default 100)"},
	    {"cursor", "next_cursor of the previous page"},
	    {"ids", "comma-separated run ids"},
	    {"order", "asc or desc (default)"},
	    {"since", "a change sequence to resume from"},
	    {"sex", "female or male"},
	    {"hbe_com_m", "x,y,z of the HBE's centre of mass, m"},
	    {"name", "the activity's name: 1-47 of [a-z0-9_-]; an upload's (1-40, not a built-in's) also as its id custom:NAME"},
	    {"inDegrees", "yes or no: overrides the file's inDegrees header"},
	    {"id", "a run or batch id"},
	};
	const char *desc = "";
	for (size_t i = 0; i < sizeof q / sizeof q[0]; i++)
		if (strcmp(q[i].name, name) == 0)
			desc = q[i].desc;
	int path = strcmp(in, "path") == 0;
	json_t *schema = strcmp(name, "id") == 0 ? json_pack("{s:s, s:i}", "type", "integer", "minimum", 1)
	                 : strcmp(name, "limit") == 0 ? json_pack("{s:s, s:i, s:i}", "type", "integer", "minimum", 1,
	                                                          "maximum", 1000)
	                 : strcmp(name, "order") == 0 ? json_pack("{s:s, s:[ss]}", "type", "string", "enum", "asc", "desc")
	                 : strcmp(name, "sex") == 0 ? json_pack("{s:s, s:[ss]}", "type", "string", "enum", "female",
	                                                        "male")
	                 : strcmp(name, "name") == 0 && path ? json_pack("{s:s, s:s}", "type", "string", "pattern",
	                                                                 "^(custom:)?[a-z0-9_-]{1,47}$")
	                                                     : json_pack("{s:s}", "type", "string");
	return json_pack("{s:s, s:s, s:s, s:b, s:o}", "name", name, "in", in, "description", desc, "required",
	                 path || strcmp(name, "sex") == 0 || (strcmp(name, "name") == 0), "schema", schema);
}

static json_t *operation(const struct op_doc *d)
{
	json_t *op = json_pack("{s:s, s:s}", "operationId", d->id, "summary", d->summary);
	json_t *params = json_array();
	if (strstr(d->pattern, "{id}"))
		json_array_append_new(params, param("id", "path"));
	if (strstr(d->pattern, "{name}"))
		json_array_append_new(params, param("name", "path"));
	char q[128];
	snprintf(q, sizeof q, "%s", d->query);
	for (char *save = NULL, *t = strtok_r(q, ",", &save); t; t = strtok_r(NULL, ",", &save))
		json_array_append_new(params, param(t, "query"));
	if (json_array_size(params))
		json_object_set_new(op, "parameters", params);
	else
		json_decref(params);
	if (d->body == B_SETUP_OR_BATCH)
		json_object_set_new(op, "requestBody",
		                    json_pack("{s:b, s:{s:{s:{s:[oo]}}}}", "required", 1, "content", J, "schema", "oneOf",
		                              ref("Setup"), ref("BatchRequest")));
	else if (d->body == B_STO)
		json_object_set_new(op, "requestBody",
				    json_pack("{s:b, s:s, s:{s:{s:{s:s, s:i}}}}", "required", 1, "description",
					      "an OpenSim storage file: header lines, endheader, a tab- or blank-separated "
					      "label line (time, torso_rz/rx/ry/tx/ty/tz and the master coordinates), rows",
					      "content", "text/plain", "schema", "type", "string", "maxLength", 1 << 20));
	else if (d->body == B_SWEEP)
		json_object_set_new(op, "requestBody",
		                    json_pack("{s:b, s:{s:{s:o}}}", "required", 1, "content", J, "schema",
		                              ref("SweepRequest")));
	else if (d->body == B_ENVELOPE)
		json_object_set_new(op, "requestBody",
		                    json_pack("{s:b, s:{s:{s:o}}}", "required", 1, "content", J, "schema",
		                              ref("EnvelopeRequest")));
	if (d->body == B_SETUP_OR_BATCH || d->body == B_SWEEP || d->body == B_ENVELOPE)
		json_array_append_new(json_object_get(op, "parameters") ? json_object_get(op, "parameters")
		                                                         : (json_object_set_new(op, "parameters", json_array()),
		                                                            json_object_get(op, "parameters")),
		                      json_pack("{s:s, s:s, s:s, s:b, s:{s:s}}", "name", "Idempotency-Key", "in", "header",
		                                "description", "replays the first answer for the same key", "required", 0,
		                                "schema", "type", "string"));
	json_t *resp = json_object();
	for (int i = 0; i < 3 && d->ok[i].status; i++) {
		char st[8];
		snprintf(st, sizeof st, "%d", d->ok[i].status);
		json_t *r = json_pack("{s:s}", "description", d->ok[i].description);
		if (d->ok[i].type[0]) {
			json_t *schema = d->ok[i].schema ? ref(d->ok[i].schema)
			                 : strncmp(d->ok[i].type, J, strlen(J)) == 0 ? json_pack("{s:s}", "type", "object")
			                                                             : json_pack("{s:s}", "type", "string");
			json_object_set_new(r, "content", json_pack("{s:{s:o}}", d->ok[i].type, "schema", schema));
		}
		json_object_set_new(resp, st, r);
	}
	char e[64];
	snprintf(e, sizeof e, "%s%s401,500", d->errors, d->errors[0] ? "," : "");
	if (strcmp(d->pattern, "/healthz") == 0)
		snprintf(e, sizeof e, "500");
	for (char *save = NULL, *t = strtok_r(e, ",", &save); t; t = strtok_r(NULL, ",", &save))
		if (!json_object_get(resp, t))
			json_object_set_new(resp, t, problem_response(atoi(t)));
	json_object_set_new(op, "responses", resp);
	return op;
}

static void lower(char *m)
{
	for (; *m; m++)
		if (*m >= 'A' && *m <= 'Z')
			*m = (char)(*m - 'A' + 'a');
}

json_t *api_openapi_doc(const json_t *options)
{
	json_t *paths = json_object();
	for (int k = 0; k < api_route_count(); k++) {
		const char *m, *p;
		api_route_info(k, &m, &p);
		const struct op_doc *d = find_op(m, p);
		json_t *item = json_object_get(paths, p);
		if (item == NULL) {
			item = json_object();
			json_object_set_new(paths, p, item);
		}
		char lm[16];
		snprintf(lm, sizeof lm, "%s", m);
		lower(lm);
		json_object_set_new(item, lm,
		                    d ? operation(d)
		                      : json_pack("{s:s, s:{s:{s:s}}}", "summary", "undocumented (api_openapi.c)",
		                                  "responses", "default", "description", "undocumented"));
	}
	return json_pack(
	    "{s:s, s:{s:s, s:s, s:s}, s:s, s:o, s:{s:o, s:{s:{s:s, s:s}}}, s:[{s:[]}, {}]}", "openapi", "3.1.0", "info", "title",
	    "HTAT API", "version", "1", "description",
	    "The HTTP API of htatd (docs/api.md). Every error is application/problem+json. Bodies are at "
	    "most 1 MiB; unknown keys and query parameters are refused.",
	    "jsonSchemaDialect", "https://spec.openapis.org/oas/3.1/dialect/base", "paths", paths, "components",
	    "schemas", schemas(options), "securitySchemes", "bearer", "type", "http", "scheme", "bearer", "security", "bearer");
}

/* GET /api/v1/openapi.json */
int api_openapi_get(struct api_req *r)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	json_t *options = r->s->h.options ? r->s->h.options(r->s->h.ud) : json_object();
	json_t *doc = api_openapi_doc(options);
	json_decref(options);
	if (doc == NULL)
		return api_problem(r, 500, NULL, "out of memory building the document");
	return api_reply_json(r, 200, doc, NULL);
}
