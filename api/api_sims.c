/*
 * api_sims.c -- the simulation resources of API v1: submitting one run, a
 * batch or a sweep; listing, showing, canceling, retrying and deleting
 * runs; a run's series (JSON, CSV, OpenSim .sto); and the CSV and XLSX
 * exports of many runs.  api_population.c submits through
 * api_submit_setups and reads through api_collect_runs.
 *
 * Setups are checked by the daemon's hook (core's parser) before anything
 * is stored; what was accepted is in the database when 201 goes out.
 * Nothing here signals a process: a cancel of a running run goes to the
 * daemon through its hook.
 */
#include <errno.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "api_int.h"
#include "base.h"
#include "sim.h"

#define DEFAULT_PRIORITY 5

/* One checked setup, ready for q_submit. */
struct checked {
	char *canonical;
	char hash[17];
	char *label;
};

static void checked_free(struct checked *c, size_t n)
{
	for (size_t i = 0; c && i < n; i++) {
		free(c[i].canonical);
		free(c[i].label);
	}
	free(c);
}

/* Check setup (prefix names where it sits, e.g. "simulations[3]."). */
static int check_one(struct api_req *r, json_t *setup, const char *prefix, struct checked *out, int *rv)
{
	char field[128] = "", err[BASE_ERR_LEN] = "";
	if (!json_is_object(setup)) {
		char f[160];
		snprintf(f, sizeof f, "%.*s", (int)(strlen(prefix) ? strlen(prefix) - 1 : 0), prefix);
		*rv = api_problem(r, 400, f, "%s: must be a setup object", *f ? f : "body");
		return -1;
	}
	if (r->s->h.check(r->s->h.ud, setup, &out->canonical, out->hash, field, sizeof field, err) != 0) {
		char f[200];
		snprintf(f, sizeof f, "%s%s", prefix, field);
		if (!*field && *prefix)
			f[strlen(f) - 1] = '\0';
		*rv = api_problem(r, 400, f, "%s%s", prefix, err);
		return -1;
	}
	json_t *l = json_object_get(setup, "label");
	out->label = base_xstrdup(json_is_string(l) ? json_string_value(l) : "");
	return 0;
}

static int parse_priority(struct api_req *r, json_t *body, int *prio, int *rv)
{
	json_t *p = json_object_get(body, "priority");
	*prio = DEFAULT_PRIORITY;
	if (!p)
		return 0;
	if (!json_is_integer(p) || json_integer_value(p) < 0 || json_integer_value(p) > API_MAX_PRIORITY) {
		*rv = api_problem(r, 400, "priority", "priority: must be an integer from 0 to %d (higher runs first)",
		                  API_MAX_PRIORITY);
		return -1;
	}
	*prio = (int)json_integer_value(p);
	/* the token's ceiling (config max_priority, a tokens line's
	 * max_priority=): one user's runs must not jump every other's */
	if (r->who[0] && *prio > r->quota.max_priority) {
		*rv =
		    api_problem(r, 403, "priority", "priority: token %s may give at most %d (its max_priority), not %d",
		                r->who, r->quota.max_priority, *prio);
		return -1;
	}
	json_object_del(body, "priority");
	return 0;
}

/* Store the checked runs (batch kind NULL = a single run) with the
 * idempotency record, in one transaction; reply 201. */
static int submit(struct api_req *r, struct checked *c, size_t n, int prio, const char *kind, json_t *spec,
		  const char *idem_key, const char *body_hash)
{
	char err[BASE_ERR_LEN] = "";
	struct q_new *nw = base_xcalloc(n, sizeof *nw);
	int64_t *ids = base_xcalloc(n, sizeof *ids);
	for (size_t i = 0; i < n; i++) {
		nw[i].setup = c[i].canonical;
		nw[i].setup_hash = c[i].hash;
		nw[i].label = c[i].label;
		nw[i].priority = prio;
		nw[i].max_attempts = r->s->cfg.max_attempts > 0 ? r->s->cfg.max_attempts : 5;
		nw[i].submitted_by = r->who;
	}
	int64_t batch = 0, active = 0;
	int rc = q_begin(r->s->q, err);
	if (rc == 0 && r->who[0] && r->quota.max_queued > 0 &&
	    (rc = q_active_count(r->s->q, r->who, &active, err)) == 0 &&
	    active + (int64_t)n > r->quota.max_queued) {
		q_rollback(r->s->q);
		free(nw);
		free(ids);
		r->retry_after = 60;
		return api_problem(r, 429, NULL,
				   "token %s: %zu more runs would pass its max_queued of %" PRId64 " (%" PRId64
				   " queued or running now): nothing was submitted",
				   r->who, n, r->quota.max_queued, active);
	}
	if (rc == 0 && kind)
		rc = q_batch_new(r->s->q, kind, spec, &batch, err);
	if (rc == 0)
		rc = q_submit(r->s->q, nw, (int)n, batch, ids, err);
	json_t *reply = NULL;
	char location[96];
	if (rc == 0) {
		if (kind) {
			json_t *a = json_array();
			for (size_t i = 0; i < n; i++)
				json_array_append_new(a, json_integer(ids[i]));
			reply = json_pack("{s:I, s:o, s:I}", "batch_id", (json_int_t)batch, "ids", a, "count",
					  (json_int_t)n);
			snprintf(location, sizeof location, "/api/v1/%s/%" PRId64,
				 strcmp(kind, "sweep") == 0 ? "sweeps" : "batches", batch);
		} else {
			rc = q_get(r->s->q, ids[0], &reply, err);
			snprintf(location, sizeof location, "/api/v1/simulations/%" PRId64, ids[0]);
		}
	}
	if (rc == 0 && idem_key) {
		char *text = json_dumps(reply, JSON_COMPACT);
		char stored[1200];
		snprintf(stored, sizeof stored, "%s", location);
		/* the stored response: the Location, a newline, the body */
		size_t need = strlen(stored) + strlen(text) + 2;
		char *both = base_xmalloc(need);
		snprintf(both, need, "%s\n%s", stored, text);
		rc = q_idem_put(r->s->q, idem_key, body_hash, 201, both, err);
		free(both);
		free(text);
	}
	if (rc == 0)
		rc = q_commit(r->s->q, err);
	free(nw);
	free(ids);
	if (rc != 0) {
		q_rollback(r->s->q);
		json_decref(reply);
		return api_q_error(r, rc, err);
	}
	if (r->s->h.queued)
		r->s->h.queued(r->s->h.ud);
	api_changed(r->s);
	char *text = json_dumps(reply, JSON_COMPACT | JSON_REAL_PRECISION(12));
	json_decref(reply);
	size_t len = strlen(text);
	text = base_xrealloc(text, len + 2);
	text[len++] = '\n';
	text[len] = '\0';
	/* api_reply_bytes can't add a Location; build the reply here */
	return api__reply_created(r, location, text, len, 0);
}

/* Idempotency-Key: replay, conflict or go on (returns 1 when replied).
 * A key belongs to the token that sent it: *key is the stored form
 * "who:key" (r->idem; a token's name has no ':'), so that another token's
 * request with the same key neither replays nor learns of it (issue 24). */
static int idempotency(struct api_req *r, const char **key, char body_hash[17], int *rv)
{
	const char *given = api_header(r, "Idempotency-Key");
	*key = NULL;
	snprintf(body_hash, 17, "%016llx",
		 sim_hash64(r->body ? r->body : "", r->len, SIM_HASH64_INIT) ^ sim_hash64(r->url, strlen(r->url), 0));
	if (!given)
		return 0;
	size_t kl = strlen(given);
	if (kl == 0 || kl > 200) {
		*rv = api_problem(r, 400, "Idempotency-Key", "Idempotency-Key: must be 1 to 200 characters");
		return 1;
	}
	snprintf(r->idem, sizeof r->idem, "%s:%s", r->who, given);
	*key = r->idem;
	int status = 0;
	char *resp = NULL, err[BASE_ERR_LEN] = "";
	int rc = q_idem_get(r->s->q, *key, body_hash, &status, &resp, err);
	if (rc == Q_ECONFLICT) {
		*rv = api_problem(r, 422, "Idempotency-Key",
		                  "Idempotency-Key '%.64s' was used before with a different request", given);
		return 1;
	}
	if (rc < 0) {
		*rv = api_q_error(r, rc, err);
		return 1;
	}
	if (rc == 1) {
		char *nl = strchr(resp, '\n');
		const char *body = nl ? nl + 1 : resp;
		if (nl)
			*nl = '\0';
		size_t len = strlen(body);
		char *copy = base_xmalloc(len + 2);
		memcpy(copy, body, len);
		copy[len++] = '\n';
		copy[len] = '\0';
		*rv = api__reply_created(r, resp, copy, len, 1);
		free(resp);
		return 1;
	}
	return 0;
}

/* What both submissions do first: no query, not draining, a JSON object
 * body, and the Idempotency-Key (a replay or a conflict is answered here).
 * 0 with *body (json_decref it), *key and bh; 1 when it has replied (*rv). */
static int post_prelude(struct api_req *r, json_t **body, const char **key, char bh[17], int *rv)
{
	if (api_query_only(r, (const char *const[]){NULL}, rv) != 0)
		return 1;
	if (r->s->draining) {
		*rv = api_problem(r, 503, NULL, "htatd is shutting down and accepts no new runs");
		return 1;
	}
	if (api_body_json(r, body, rv) != 0)
		return 1;
	if (idempotency(r, key, bh, rv)) {
		json_decref(*body);
		return 1;
	}
	return 0;
}

/* POST /api/v1/simulations: one setup, or {"simulations": [...]}. */
int api_sims_post(struct api_req *r)
{
	int rv = 0;
	json_t *body;
	const char *key;
	char bh[17];
	if (post_prelude(r, &body, &key, bh, &rv))
		return rv;
	int prio;
	if (parse_priority(r, body, &prio, &rv) != 0) {
		json_decref(body);
		return rv;
	}
	json_t *list = json_object_get(body, "simulations");
	if (!list) {
		struct checked *c = base_xcalloc(1, sizeof *c);
		if (check_one(r, body, "", c, &rv) != 0) {
			checked_free(c, 1);
			json_decref(body);
			return rv;
		}
		rv = submit(r, c, 1, prio, NULL, NULL, key, bh);
		checked_free(c, 1);
		json_decref(body);
		return rv;
	}
	const char *k;
	json_t *v;
	json_object_foreach(body, k, v)
	{
		if (strcmp(k, "simulations") != 0) {
			rv = api_problem(r, 400, k, "%.64s: unknown key of a batch (simulations, priority)", k);
			json_decref(body);
			return rv;
		}
	}
	size_t n = json_array_size(list);
	if (!json_is_array(list) || n == 0 || n > API_MAX_BATCH) {
		json_decref(body);
		return api_problem(r, 400, "simulations", "simulations: must be an array of 1 to %d setups",
				   API_MAX_BATCH);
	}
	struct checked *c = base_xcalloc(n, sizeof *c);
	for (size_t i = 0; i < n; i++) {
		char prefix[48];
		snprintf(prefix, sizeof prefix, "simulations[%zu].", i);
		if (check_one(r, json_array_get(list, i), prefix, &c[i], &rv) != 0) {
			checked_free(c, n);
			json_decref(body);
			return rv;
		}
	}
	rv = submit(r, c, n, prio, "batch", NULL, key, bh);
	checked_free(c, n);
	json_decref(body);
	return rv;
}

/* POST /api/v1/sweeps: {"base": setup, "vary": {path: [values]}}. */
int api_sweeps_post(struct api_req *r)
{
	int rv = 0;
	json_t *body;
	const char *key;
	char bh[17];
	if (post_prelude(r, &body, &key, bh, &rv))
		return rv;
	json_t *spec = json_deep_copy(body);
	int prio;
	if (parse_priority(r, body, &prio, &rv) != 0) {
		json_decref(body);
		json_decref(spec);
		return rv;
	}
	char field[128] = "", err[BASE_ERR_LEN] = "";
	json_t *runs = api_sweep_expand(spec, API_MAX_BATCH, field, sizeof field, err);
	if (!runs) {
		json_decref(body);
		json_decref(spec);
		return api_problem(r, 400, field, "%s", err);
	}
	size_t n = json_array_size(runs);
	struct checked *c = base_xcalloc(n, sizeof *c);
	for (size_t i = 0; i < n; i++) {
		json_t *setup = json_array_get(runs, i);
		if (check_one(r, setup, "", &c[i], &rv) != 0) {
			/* check_one has replied naming the setup's field; that is
			 * the clearest pointer for a sweep too (base or a value) */
			checked_free(c, n);
			json_decref(runs);
			json_decref(body);
			json_decref(spec);
			return rv;
		}
	}
	rv = submit(r, c, n, prio, "sweep", spec, key, bh);
	checked_free(c, n);
	json_decref(runs);
	json_decref(body);
	json_decref(spec);
	return rv;
}

/* GET /api/v1/simulations?state=&batch=&limit=&cursor=&ids=&order= */
int api_sims_list(struct api_req *r)
{
	int rv = 0;
	static const char *const allowed[] = {"state", "batch", "limit", "cursor", "ids", "order", NULL};
	if (api_query_only(r, allowed, &rv) != 0)
		return rv;
	struct q_filter f = {.limit = 100};
	const char *v;
	if ((v = api_query(r, "state")) != NULL) {
		char bad[40] = "";
		if (api_parse_states(v, &f.states, bad, sizeof bad) != 0)
			return api_problem(r, 400, "state",
					   "state: '%s' is not a comma-separated list of queued, running, done, failed, "
					   "canceled",
					   bad);
	}
	int64_t x;
	if ((v = api_query(r, "batch")) != NULL) {
		if (api_parse_i64(v, 1, INT64_C(1) << 53, &x) != 0)
			return api_problem(r, 400, "batch", "batch: must be a batch id");
		f.batch = x;
	}
	if ((v = api_query(r, "limit")) != NULL) {
		if (api_parse_i64(v, 1, 1000, &x) != 0)
			return api_problem(r, 400, "limit", "limit: must be an integer from 1 to 1000");
		f.limit = (int)x;
	}
	if ((v = api_query(r, "cursor")) != NULL) {
		if (api_parse_i64(v, 1, INT64_C(1) << 53, &x) != 0)
			return api_problem(r, 400, "cursor", "cursor: must be a next_cursor of an earlier page");
		f.before = x;
	}
	if ((v = api_query(r, "order")) != NULL) {
		if (strcmp(v, "asc") == 0)
			f.ascending = 1;
		else if (strcmp(v, "desc") != 0)
			return api_problem(r, 400, "order", "order: must be asc or desc (the default, newest first)");
	}
	int64_t *ids = NULL;
	if ((v = api_query(r, "ids")) != NULL) {
		if (api_parse_ids(v, &ids, &f.n_ids, 1000) != 0)
			return api_problem(r, 400, "ids", "ids: must be 1 to 1000 run ids, comma-separated");
		f.ids = ids;
	}
	/* the list's ETag: the change sequence and the query */
	char etag[80];
	const char *q = strchr(r->url, '?');
	(void)q;
	unsigned long long h = SIM_HASH64_INIT;
	static const char *const keys[] = {"state", "batch", "limit", "cursor", "ids", "order"};
	for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++) {
		const char *qv = api_query(r, keys[i]);
		h = sim_hash64(keys[i], strlen(keys[i]), h);
		h = sim_hash64(qv ? qv : "\x01", qv ? strlen(qv) : 1, h);
	}
	snprintf(etag, sizeof etag, "\"l%" PRId64 "-%016llx\"", q_change_seq(r->s->q), h);
	if (api_not_modified(r, etag, &rv)) {
		free(ids);
		return rv;
	}
	/* the body is the stored documents put together: the shape of
	 * {"simulations": [run, ...], "next_cursor": "id" | null} as
	 * api_reply_json writes it (tests/daemon/queue: test_list_docs) */
	char *items;
	size_t n;
	int64_t next = 0;
	char err[BASE_ERR_LEN] = "";
	int rc = q_list_docs(r->s->q, &f, &items, &n, &next, err);
	free(ids);
	if (rc != 0)
		return api_q_error(r, rc, err);
	static const char head[] = "{\"simulations\":";
	char tail[64];
	if (next)
		snprintf(tail, sizeof tail, ",\"next_cursor\":\"%" PRId64 "\"}\n", next);
	else
		snprintf(tail, sizeof tail, ",\"next_cursor\":null}\n");
	size_t hl = sizeof head - 1, tl = strlen(tail);
	char *body = base_xmalloc(hl + n + tl + 1);
	memcpy(body, head, hl);
	memcpy(body + hl, items, n);
	memcpy(body + hl + n, tail, tl + 1);
	free(items);
	return api_reply_json_text(r, 200, body, hl + n + tl, etag);
}

static void run_etag(json_t *run, char *etag, size_t n)
{
	snprintf(etag, n, "\"r%" JSON_INTEGER_FORMAT "-v%" JSON_INTEGER_FORMAT "\"",
		 json_integer_value(json_object_get(run, "id")), json_integer_value(json_object_get(run, "version")));
}

/* GET /api/v1/simulations/{id} */
int api_sim_get(struct api_req *r)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	char *doc, err[BASE_ERR_LEN] = "", etag[64];
	size_t n;
	int64_t version = 0;
	int rc = q_get_doc(r->s->q, r->id, &doc, &n, &version, err);
	if (rc != 0)
		return api_q_error(r, rc, err);
	snprintf(etag, sizeof etag, "\"r%" PRId64 "-v%" PRId64 "\"", r->id, version);
	if (api_not_modified(r, etag, &rv)) {
		free(doc);
		return rv;
	}
	doc = base_xrealloc(doc, n + 2);
	doc[n++] = '\n';
	doc[n] = '\0';
	return api_reply_json_text(r, 200, doc, n, etag);
}

/* DELETE /api/v1/simulations/{id}: 204; 409 while running. */
int api_sim_delete(struct api_req *r)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	char err[BASE_ERR_LEN] = "";
	int rc = q_delete(r->s->q, r->id, err);
	if (rc == Q_ESTATE)
		return api_problem(r, 409, "state", "run %" PRId64 " is running: cancel it first", r->id);
	if (rc != 0)
		return api_q_error(r, rc, err);
	api_changed(r->s);
	return api_reply_json(r, 204, NULL, NULL);
}

/* POST /api/v1/simulations/{id}/cancel: 202 when a worker was signalled,
 * 200 otherwise (already final, or canceled while queued). */
int api_sim_cancel(struct api_req *r)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	char err[BASE_ERR_LEN] = "";
	json_t *run;
	int rc = q_get(r->s->q, r->id, &run, err);
	if (rc != 0)
		return api_q_error(r, rc, err);
	int mine = api_may_touch(r, run);
	json_decref(run);
	if (!mine)
		return api_problem(r, 403, NULL, "run %" PRId64 " was submitted by another token: only an admin may "
						 "cancel it", r->id);
	rc = q_cancel(r->s->q, r->id, base_now_ms(), err);
	if (rc < 0)
		return api_q_error(r, rc, err);
	int status = 200;
	if (rc == Q_RUNNING) {
		if (r->s->h.cancel)
			r->s->h.cancel(r->s->h.ud, r->id);
		status = 202;
	}
	api_changed(r->s);
	if ((rc = q_get(r->s->q, r->id, &run, err)) != 0)
		return api_q_error(r, rc, err);
	return api_reply_json(r, status, run, NULL);
}

/* POST /api/v1/simulations/{id}/retry: 409 unless failed or canceled. */
int api_sim_retry(struct api_req *r)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	if (r->s->draining)
		return api_problem(r, 503, NULL, "htatd is shutting down and accepts no new runs");
	char err[BASE_ERR_LEN] = "";
	json_t *run;
	int rc = q_get(r->s->q, r->id, &run, err);
	if (rc != 0)
		return api_q_error(r, rc, err);
	const char *st = json_string_value(json_object_get(run, "state"));
	char state[16];
	snprintf(state, sizeof state, "%s", st ? st : "?");
	int mine = api_may_touch(r, run);
	json_decref(run);
	if (!mine)
		return api_problem(r, 403, NULL, "run %" PRId64 " was submitted by another token: only an admin may "
						 "retry it", r->id);
	/* a retry queues the run again: the token's max_queued holds here as on
	 * a submission (issue 24: cancel then retry took 50 queued to 150) */
	int64_t active = 0;
	if (r->who[0] && r->quota.max_queued > 0 && (strcmp(state, "failed") == 0 || strcmp(state, "canceled") == 0)) {
		if ((rc = q_active_count(r->s->q, r->who, &active, err)) != 0)
			return api_q_error(r, rc, err);
		if (active + 1 > r->quota.max_queued) {
			r->retry_after = 60;
			return api_problem(r, 429, NULL,
			                   "token %s: retrying run %" PRId64 " would pass its max_queued of %" PRId64
			                   " (%" PRId64 " queued or running now): it stays %s",
			                   r->who, r->id, r->quota.max_queued, active, state);
		}
	}
	rc = q_retry(r->s->q, r->id, err);
	if (rc == Q_ESTATE)
		return api_problem(r, 409, "state", "run %" PRId64 " is %s: only failed or canceled runs can be retried",
				   r->id, state);
	if (rc != 0)
		return api_q_error(r, rc, err);
	if (r->s->h.queued)
		r->s->h.queued(r->s->h.ud);
	api_changed(r->s);
	if ((rc = q_get(r->s->q, r->id, &run, err)) != 0)
		return api_q_error(r, rc, err);
	return api_reply_json(r, 200, run, NULL);
}

/* The series of a done run, or a reply (404, or 409 when not done). */
static int load_series(struct api_req *r, struct q_series **s, json_t **run, int *rv)
{
	char err[BASE_ERR_LEN] = "";
	int rc = q_get(r->s->q, r->id, run, err);
	if (rc != 0) {
		*rv = api_q_error(r, rc, err);
		return -1;
	}
	const char *st = json_string_value(json_object_get(*run, "state"));
	if (!st || strcmp(st, "done") != 0) {
		*rv = api_problem(r, 409, "state", "run %" PRId64 " is %s: series exist for done runs only", r->id,
				  st ? st : "?");
		json_decref(*run);
		return -1;
	}
	if ((rc = q_series_get(r->s->q, r->id, s, err)) != 0) {
		json_decref(*run);
		*rv = api_q_error(r, rc, err);
		return -1;
	}
	return 0;
}

/* GET /api/v1/simulations/{id}/series */
int api_sim_series(struct api_req *r)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	struct q_series *s;
	json_t *run;
	if (load_series(r, &s, &run, &rv) != 0)
		return rv;
	char etag[64];
	run_etag(run, etag, sizeof etag);
	json_decref(run);
	if (api_not_modified(r, etag, &rv)) {
		q_series_free(s);
		return rv;
	}
	json_t *j = api_series_json(s);
	q_series_free(s);
	json_object_set_new(j, "id", json_integer(r->id));
	return api_reply_json(r, 200, j, etag);
}

static int series_file(struct api_req *r, int sto)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	struct q_series *s;
	json_t *run;
	if (load_series(r, &s, &run, &rv) != 0)
		return rv;
	json_decref(run);
	size_t len;
	char name[64], file[80], err[BASE_ERR_LEN] = "";
	snprintf(name, sizeof name, "htat-run-%" PRId64, r->id);
	snprintf(file, sizeof file, "%s.%s", name, sto ? "sto" : "csv");
	/* the states named as the run's own model.osim names them; without a
	 * stored model (an older htatd's run) every channel under HTAT's name */
	struct api_state_col *cols = NULL;
	int ncols = 0, rc = 0;
	if (sto) {
		char *xml = NULL;
		size_t xlen = 0;
		rc = api_run_model(r->s->q, r->id, &xml, &xlen, err);
		char why[BASE_ERR_LEN];
		if (rc == 0 && api_osim_states(xml, xlen, s, &cols, &ncols, why, sizeof why) != 0) {
			snprintf(err, sizeof err, "run %" PRId64 ": the stored model.osim: %s", r->id, why);
			rc = -1;
		}
		free(xml);
	}
	if (rc < 0) {
		q_series_free(s);
		return api_problem(r, 500, NULL, "%s", err);
	}
	char *data = sto ? api_series_sto(s, name, cols, cols ? ncols : 0, &len) : api_series_csv(s, &len);
	free(cols);
	q_series_free(s);
	if (!data)
		return api_problem(r, 500, NULL, "out of memory formatting the series");
	return api_reply_bytes(r, 200, sto ? "text/plain; charset=utf-8" : "text/csv; charset=utf-8", data, len,
			       file);
}

/* GET /api/v1/simulations/{id}/series.csv */
int api_sim_series_csv(struct api_req *r)
{
	return series_file(r, 0);
}

/* GET /api/v1/simulations/{id}/series.sto */
int api_sim_series_sto(struct api_req *r)
{
	return series_file(r, 1);
}

/* Every run of a batch (or of ids), oldest first, as one JSON array. */
static int collect(struct api_req *r, int64_t batch, const int64_t *ids, int nids, json_t **out, char *err)
{
	json_t *all = json_array();
	struct q_filter f = {.batch = batch, .ids = ids, .n_ids = nids, .limit = 1000, .ascending = 1};
	for (;;) {
		json_t *items;
		int64_t next = 0;
		int rc = q_list(r->s->q, &f, &items, &next, err);
		if (rc != 0) {
			json_decref(all);
			return rc;
		}
		json_array_extend(all, items);
		json_decref(items);
		if (!next || json_array_size(all) >= API_MAX_BATCH)
			break;
		f.before = next;
	}
	*out = all;
	return 0;
}

/* GET /api/v1/sweeps/{id} (and /batches/{id}): counts by state and, per
 * run, the varied values beside the summary metrics. */
int api_sweep_get(struct api_req *r)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	json_t *batch, *runs;
	char err[BASE_ERR_LEN] = "";
	int rc = q_batch_get(r->s->q, r->id, &batch, err);
	if (rc != 0)
		return api_q_error(r, rc, err);
	char etag[64];
	snprintf(etag, sizeof etag, "\"b%" PRId64 "-%" PRId64 "\"", r->id, q_change_seq(r->s->q));
	if (api_not_modified(r, etag, &rv)) {
		json_decref(batch);
		return rv;
	}
	if ((rc = collect(r, r->id, NULL, 0, &runs, err)) != 0) {
		json_decref(batch);
		return api_q_error(r, rc, err);
	}
	json_t *spec = json_object_get(batch, "spec");
	json_t *rows = json_array();
	size_t i;
	json_t *run;
	json_array_foreach(runs, i, run)
	{
		json_t *row = json_pack("{s:O, s:O, s:O}", "id", json_object_get(run, "id"), "state",
					json_object_get(run, "state"), "label", json_object_get(run, "label"));
		if (json_is_object(spec) && json_object_get(spec, "vary"))
			json_object_set_new(row, "varied", api_sweep_varied(spec, json_object_get(run, "setup")));
		json_t *sum = json_object_get(run, "summary");
		if (sum)
			json_object_set(row, "summary", sum);
		json_t *e = json_object_get(run, "error");
		if (e)
			json_object_set(row, "error", e);
		json_array_append_new(rows, row);
	}
	json_decref(runs);
	json_object_set_new(batch, "runs", rows);
	return api_reply_json(r, 200, batch, etag);
}

/* ids=… or batch=… of an export: the runs, or a reply. */
static int export_runs(struct api_req *r, json_t **runs, int *rv)
{
	static const char *const allowed[] = {"ids", "batch", NULL};
	if (api_query_only(r, allowed, rv) != 0)
		return -1;
	const char *ids_s = api_query(r, "ids"), *batch_s = api_query(r, "batch");
	if ((ids_s == NULL) == (batch_s == NULL)) {
		*rv = api_problem(r, 400, ids_s ? "batch" : "ids", "give either ids=1,2,3 or batch=ID");
		return -1;
	}
	int64_t *ids = NULL, batch = 0;
	int n = 0;
	if (ids_s && api_parse_ids(ids_s, &ids, &n, API_MAX_BATCH) != 0) {
		*rv = api_problem(r, 400, "ids", "ids: must be 1 to %d run ids, comma-separated", API_MAX_BATCH);
		return -1;
	}
	if (batch_s && api_parse_i64(batch_s, 1, INT64_C(1) << 53, &batch) != 0) {
		*rv = api_problem(r, 400, "batch", "batch: must be a batch id");
		return -1;
	}
	char err[BASE_ERR_LEN] = "";
	if (batch) {
		json_t *b;
		int rc = q_batch_get(r->s->q, batch, &b, err);
		if (rc != 0) {
			*rv = api_q_error(r, rc, err);
			return -1;
		}
		json_decref(b);
	}
	int rc = collect(r, batch, ids, n, runs, err);
	free(ids);
	if (rc != 0) {
		*rv = api_q_error(r, rc, err);
		return -1;
	}
	if (json_array_size(*runs) == 0) {
		json_decref(*runs);
		*rv = api_problem(r, 404, ids_s ? "ids" : "batch", "no such runs");
		return -1;
	}
	return 0;
}

/* GET /api/v1/export.csv?ids=…|batch=… */
int api_export_csv_get(struct api_req *r)
{
	int rv = 0;
	json_t *runs;
	if (export_runs(r, &runs, &rv) != 0)
		return rv;
	size_t len;
	char *csv = api_export_csv(runs, &len);
	json_decref(runs);
	if (!csv)
		return api_problem(r, 500, NULL, "out of memory formatting the export");
	return api_reply_bytes(r, 200, "text/csv; charset=utf-8", csv, len, "htat-export.csv");
}

/* GET /api/v1/export.xlsx?ids=…|batch=…: a Summary sheet and the series of
 * the first API_MAX_SERIES_SHEETS done runs, one sheet each. */
/* A workbook written in a thread of its own (api__job_start): its runs,
 * series and timelines read from the database on the loop, then given to
 * the thread; data (len bytes) the finished file, or rc < 0 and err. */
struct xlsx_job {
	struct q_db *q; /* read on the loop only (xlsx_step) */
	size_t next;    /* the next run to read */
	int sheets, timelines;
	json_t *runs;
	struct q_series **series;
	struct api_timeline **tl;
	size_t n;
	int rc;
	char err[BASE_ERR_LEN];
	char *data;
	size_t len;
	json_t *table; /* an envelope's batch: its table, read on the loop, or NULL */
};

static void xlsx_job_free(void *arg)
{
	struct xlsx_job *x = arg;
	for (size_t i = 0; i < x->n; i++) {
		q_series_free(x->series[i]);
		api_timeline_free(x->tl[i]);
	}
	free(x->series);
	free(x->tl);
	json_decref(x->runs);
	json_decref(x->table);
	free(x->data);
	free(x);
}

/* The workbook into x->data: a temporary file, read back, removed. */
static void xlsx_work(void *arg)
{
	struct xlsx_job *x = arg;
	const char *tmp = getenv("TMPDIR");
	char path[PATH_MAX];
	snprintf(path, sizeof path, "%s/htatd-export-XXXXXX", tmp && *tmp ? tmp : "/tmp");
	int fd = mkstemp(path);
	if (fd < 0) {
		x->rc = -1;
		snprintf(x->err, sizeof x->err, "cannot create a temporary file: %s", strerror(errno));
		return;
	}
	close(fd);
	x->rc = api_export_xlsx_envelope(x->runs, x->series, x->tl, API_MAX_SERIES_SHEETS, x->table, path, x->err);
	if (x->rc == 0) {
		FILE *f = fopen(path, "rb");
		if (f && fseek(f, 0, SEEK_END) == 0) {
			long sz = ftell(f);
			if (sz > 0 && fseek(f, 0, SEEK_SET) == 0) {
				x->data = base_xmalloc((size_t)sz);
				x->len = fread(x->data, 1, (size_t)sz, f);
				if (x->len != (size_t)sz) {
					free(x->data);
					x->data = NULL;
				}
			}
		}
		if (f)
			fclose(f);
	}
	unlink(path);
}

/* Runs read from the database per loop turn (a walking run's series: about
 * 3 ms), so that no turn holds the loop long. */
#define XLSX_RUNS_PER_TURN 8

/* A turn's part of x's reads (api__job_start_stepped): 1 while more runs
 * are left, 0 once all are read, -1 when a timeline could not be (err). */
static int xlsx_step(void *arg)
{
	struct xlsx_job *x = arg;
	char err[BASE_ERR_LEN] = "";
	for (int k = 0; k < XLSX_RUNS_PER_TURN && x->next < x->n; k++, x->next++) {
		size_t i = x->next;
		json_t *run = json_array_get(x->runs, i);
		const char *st = json_string_value(json_object_get(run, "state"));
		if (!st || strcmp(st, "done") != 0)
			continue;
		int64_t id = json_integer_value(json_object_get(run, "id"));
		if (x->sheets < API_MAX_SERIES_SHEETS && q_series_get(x->q, id, &x->series[i], err) == 0)
			x->sheets++;
		if (x->timelines < API_MAX_TIMELINE_RUNS && json_object_get(json_object_get(run, "setup"), "mission")) {
			if (api_run_timeline(x->q, id, &x->tl[i], err) < 0) {
				snprintf(x->err, sizeof x->err, "%s", err);
				return -1;
			}
			x->timelines += x->tl[i] != NULL;
		}
	}
	return x->next < x->n ? 1 : 0;
}

/* The reply once x is done (on the loop, in the thread's place or after it). */
static int xlsx_reply(struct api_req *r, struct xlsx_job *x)
{
	if (!x->data) {
		base_log_error("%s: %s", __func__, *x->err ? x->err : "cannot read the workbook back");
		return api_problem(r, 500, NULL, "cannot write the workbook: %s", *x->err ? x->err : "read failed");
	}
	char *data = x->data;
	x->data = NULL;
	return api_reply_bytes(r, 200, "application/vnd.openxmlformats-officedocument.spreadsheetml.sheet", data,
	                       x->len, "htat-export.xlsx");
}

static int xlsx_resume(struct api_req *r)
{
	return xlsx_reply(r, api__job_arg(r->job));
}

/* GET /api/v1/export.xlsx: the database read a few runs a loop turn, the
 * workbook written in a thread (its zip compression took the loop 9 s for
 * 100 walking runs: issue 24) while everyone else is served. */
int api_export_xlsx_get(struct api_req *r)
{
	int rv = 0;
	json_t *runs;
	if (export_runs(r, &runs, &rv) != 0)
		return rv;
	struct xlsx_job *x = base_xcalloc(1, sizeof *x);
	x->q = r->s->q;
	x->runs = runs;
	x->n = json_array_size(runs);
	x->series = base_xcalloc(x->n, sizeof *x->series);
	x->tl = base_xcalloc(x->n, sizeof *x->tl);
	/* an envelope's batch: its table as a sheet "Envelope" too (read here,
	 * on the loop; the thread only writes it) */
	json_t *b = NULL;
	int64_t batch = 0;
	const char *batch_s = api_query(r, "batch");
	if (batch_s && api_parse_i64(batch_s, 1, INT64_C(1) << 53, &batch) == 0 &&
	    q_batch_get(r->s->q, batch, &b, x->err) == 0) {
		json_t *env = json_object_get(json_object_get(b, "spec"), "envelope");
		int erc = json_is_integer(env) ? api_envelope_table(r->s->q, json_integer_value(env), &x->table, x->err) : 0;
		json_decref(b);
		if (erc != 0) {
			base_log_error("%s: %s", __func__, x->err);
			xlsx_job_free(x);
			return api_problem(r, 500, NULL, "cannot read the envelope's table");
		}
	}
	x->err[0] = 0;
	if (api__job_start_stepped(r, xlsx_step, xlsx_work, x, xlsx_job_free, xlsx_resume) == 0)
		return 0; /* read a few runs a turn, written in a thread, answered when resumed */
	xlsx_job_free(x);
	return api_problem(r, 500, NULL, "cannot start the workbook");
}

/* For api_population.c (api_int.h): the prelude of a POST, its priority,
 * the runs of a batch, and setups checked (prefix names where they sit in
 * the request) and stored as one batch with spec. */
int api_post_prelude(struct api_req *r, json_t **body, const char **key, char bh[17], int *rv)
{
	return post_prelude(r, body, key, bh, rv);
}

int api_parse_priority(struct api_req *r, json_t *body, int *prio, int *rv)
{
	return parse_priority(r, body, prio, rv);
}

int api_collect_runs(struct api_req *r, int64_t batch, json_t **out, char *err)
{
	return collect(r, batch, NULL, 0, out, err);
}

int api_submit_setups(struct api_req *r, json_t *setups, const char *prefix, int prio, json_t *spec,
		      const char *key, const char *bh)
{
	int rv = 0;
	size_t n = json_array_size(setups);
	struct checked *c = base_xcalloc(n, sizeof *c);
	for (size_t i = 0; i < n; i++)
		if (check_one(r, json_array_get(setups, i), prefix, &c[i], &rv) != 0) {
			checked_free(c, n);
			return rv;
		}
	rv = submit(r, c, n, prio, "batch", spec, key, bh);
	checked_free(c, n);
	return rv;
}
