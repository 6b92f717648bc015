/*
 * q_json.c -- the JSON shapes the queue hands to the API: a run, a batch,
 * an event, and the timestamps in them (RFC 3339 UTC with milliseconds).
 * The field names of docs/design.md §5 are decided here and nowhere else.  It
 * works on rows already read (struct q__run_row) and must not touch SQLite
 * or any state; stored JSON is input and a bad one is an error, never an
 * assert.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "metric.h"
#include "q_int.h"

/* Days since 1970-01-01 to a civil date (proleptic Gregorian). */
static void civil(int64_t days, int64_t *y, int *m, int *d)
{
	days += 719468;
	int64_t era = (days >= 0 ? days : days - 146096) / 146097;
	int64_t doe = days - era * 146097;
	int64_t yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
	int64_t doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
	int64_t mp = (5 * doy + 2) / 153;
	*d = (int)(doy - (153 * mp + 2) / 5 + 1);
	*m = (int)(mp < 10 ? mp + 3 : mp - 9);
	*y = yoe + era * 400 + (*m <= 2);
}

/* Format ms since the epoch as "YYYY-MM-DDTHH:MM:SS.mmmZ" (UTC); buf of len
 * bytes (32 is always enough); returns buf. */
char *q__rfc3339(int64_t ms, char *buf, size_t len)
{
	int64_t s = ms / 1000, frac = ms % 1000;
	if (frac < 0)
		frac += 1000, s--;
	int64_t days = s / 86400, sod = s % 86400;
	if (sod < 0)
		sod += 86400, days--;
	int64_t y;
	int m, d;
	civil(days, &y, &m, &d);
	snprintf(buf, len, "%04lld-%02d-%02dT%02d:%02d:%02d.%03dZ", (long long)y, m, d, (int)(sod / 3600),
	         (int)(sod / 60 % 60), (int)(sod % 60), (int)frac);
	return buf;
}

static json_t *time_json(int64_t ms)
{
	char buf[40];
	return ms == Q__NO_TIME ? json_null() : json_string(q__rfc3339(ms, buf, sizeof buf));
}

/* Parse stored JSON text that must be an object. */
static json_t *stored_object(const char *text, const char *what, int64_t id, char *err)
{
	json_error_t je;
	json_t *j = json_loads(text, 0, &je);
	if (!json_is_object(j)) {
		q__error(err, Q_ESQL, "run %lld: stored %s is not a JSON object (%s)", (long long)id, what,
		         j ? "another type" : je.text);
		json_decref(j);
		return NULL;
	}
	return j;
}

/* The metrics of a summary.json: every top-level number, a string that is
 * a metric of core/metric.h (a muscle's name), plus "model_version" and
 * "warnings" when present (new reference). */
json_t *q__summary_metrics(const json_t *summary)
{
	json_t *out = json_object();
	const char *k;
	json_t *v;
	json_object_foreach((json_t *)summary, k, v)
	{
		if (json_is_number(v) || strcmp(k, "model_version") == 0 || strcmp(k, "warnings") == 0 ||
		    (json_is_string(v) && sim_metric_find(k) != NULL))
			json_object_set(out, k, v);
	}
	return out;
}

/* The run object of q_get: 0 and *out, or Q_ESQL (message in err) when
 * its stored setup, summary or error is not a JSON object. */
int q__run_json(const struct q__run_row *r, json_t **out, char *err)
{
	*out = NULL;
	json_t *setup = stored_object(r->setup, "setup", r->id, err);
	if (setup == NULL)
		return Q_ESQL;
	json_t *label = json_string(r->label);
	if (label == NULL) {
		json_decref(setup);
		return q__error(err, Q_ESQL, "run %lld: stored label is not UTF-8", (long long)r->id);
	}
	json_t *j = json_object();
	json_object_set_new(j, "id", json_integer(r->id));
	json_object_set_new(j, "state", json_string(q_state_name(r->state)));
	json_object_set_new(j, "setup", setup);
	json_object_set_new(j, "label", label);
	json_object_set_new(j, "batch", r->batch ? json_integer(r->batch) : json_null());
	json_object_set_new(j, "priority", json_integer(r->priority));
	json_object_set_new(j, "created_at", time_json(r->created_at));
	json_object_set_new(j, "started_at", time_json(r->started_at));
	json_object_set_new(j, "finished_at", time_json(r->finished_at));
	json_object_set_new(j, "attempts", json_integer(r->attempts));
	json_object_set_new(j, "max_attempts", json_integer(r->max_attempts));
	json_object_set_new(j, "progress", json_real(r->progress));
	json_object_set_new(j, "version", json_integer(r->version));
	json_object_set_new(j, "submitted_by",
	                    r->submitted_by && *r->submitted_by ? json_string(r->submitted_by) : json_null());
	if (r->state == Q_DONE && r->summary != NULL) {
		json_t *s = stored_object(r->summary, "summary", r->id, err);
		if (s == NULL) {
			json_decref(j);
			return Q_ESQL;
		}
		json_object_set_new(j, "summary", q__summary_metrics(s));
		json_decref(s);
	}
	if (r->state == Q_FAILED && r->error != NULL) {
		json_t *e = stored_object(r->error, "error", r->id, err);
		if (e == NULL) {
			json_decref(j);
			return Q_ESQL;
		}
		json_object_set_new(j, "error", e);
	}
	*out = j;
	return 0;
}

/* FNV-1a, 64 bits. */
static uint64_t fnv1a(const char *s, uint64_t h)
{
	for (; *s; s++)
		h = (h ^ (unsigned char)*s) * 0x100000001b3ULL;
	return h;
}

/* The document format (q_int.h): the hash of the documents of a done and a
 * failed probe run, every field of struct q__run_row set that can be. */
int64_t q__doc_format(void)
{
	static const char *const summaries[] = {"{\"t1c7_peak_N\":329.8325668,\"frames\":124,\"model_version\":\"m\","
	                                        "\"warnings\":[\"w\"],\"note\":\"n\"}",
	                                        NULL};
	uint64_t h = 0xcbf29ce484222325ULL;
	for (int k = 0; k < 2; k++) {
		struct q__run_row r = {0};
		r.id = 12345;
		r.state = k == 0 ? Q_DONE : Q_FAILED;
		r.setup = "{\"sex\":\"female\",\"hbe\":{\"mass_kg\":2.0,\"com_m\":[0.04,0.05,0.0]}}";
		r.label = "probe";
		r.batch = k;
		r.priority = 7;
		r.created_at = 1797000000123;
		r.started_at = k == 0 ? 1797000001456 : Q__NO_TIME;
		r.finished_at = 1797000002789;
		r.attempts = 1;
		r.max_attempts = 5;
		r.progress = k == 0 ? 1.0 : 0.37;
		r.version = 9;
		r.summary = summaries[k];
		r.error = k == 0 ? NULL : "{\"reason\":\"nonzero_exit\",\"exit_code\":3}";
		json_t *j = NULL;
		char err[BASE_ERR_LEN];
		if (q__run_json(&r, &j, err) != 0)
			return 0;
		char *t = json_dumps(j, Q__DOC_FLAGS);
		json_decref(j);
		if (t == NULL)
			return 0;
		h = fnv1a(t, h);
		free(t);
	}
	return (int64_t)(h >> 1);
}

/* The batch object of q_batch_get: 0 and *out, or Q_ESQL when spec is not
 * JSON. */
int q__batch_json(int64_t id, const char *kind, const char *spec, int64_t created_at, const int64_t counts[Q_NSTATES],
                  json_t **out, char *err)
{
	*out = NULL;
	json_t *sj = json_null();
	if (spec != NULL) {
		json_error_t je;
		json_decref(sj);
		sj = json_loads(spec, JSON_DECODE_ANY, &je);
		if (sj == NULL)
			return q__error(err, Q_ESQL, "batch %lld: stored spec is not JSON (%s)", (long long)id,
			                je.text);
	}
	json_t *c = json_object();
	for (int i = 0; i < Q_NSTATES; i++)
		json_object_set_new(c, q_state_name((enum q_state)i), json_integer(counts[i]));
	json_t *j = json_object();
	json_object_set_new(j, "id", json_integer(id));
	json_object_set_new(j, "kind", json_string(kind));
	json_object_set_new(j, "created_at", time_json(created_at));
	json_object_set_new(j, "spec", sj);
	json_object_set_new(j, "counts", c);
	*out = j;
	return 0;
}

/* One event of q_events_since (new reference). */
json_t *q__event_json(int64_t seq, int64_t id, const char *state, double progress, const char *kind)
{
	json_t *j = json_object();
	json_object_set_new(j, "seq", json_integer(seq));
	json_object_set_new(j, "id", json_integer(id));
	json_object_set_new(j, "state", json_string(state));
	json_object_set_new(j, "progress", json_real(progress));
	json_object_set_new(j, "kind", json_string(kind));
	return j;
}
