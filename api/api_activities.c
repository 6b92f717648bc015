/*
 * api_activities.c -- users' own activities (docs/user-guide.md "Your own
 * activities"): POST /api/v1/activities?name=NAME with an OpenSim
 * .sto/.mot as a text/plain body, GET /api/v1/activities (the built-in and
 * the uploaded ones) and GET /api/v1/activities/{name}.
 *
 * The file is checked by the daemon's hook (core's sim_activity_check
 * against the model's ranges of motion) before anything is stored; its
 * version is the body's content hash (sim_hash64, 16 hex digits).  A name
 * keeps its first body: the same body again is a replay (200), another
 * one 409.  Setups name an uploaded activity "custom:NAME".  Nothing here
 * computes frames (the daemon does, told by activity_added).
 *
 * The check's work grows with the body (up to 1 MiB: about 0.1 s), so a
 * body over API_CHECK_INLINE is checked in a thread of its own while its
 * connection is suspended, and htatd's loop serves everyone else meanwhile
 * (issue 24; api__job_start); the handler goes on from there once the
 * check has ended.  The hook must be safe to call from another thread
 * (htd_activity_check reads the models only).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "api_int.h"
#include "base.h"
#include "sim.h"

/* Bodies up to this are checked on the loop (a few ms at most). */
#define API_CHECK_INLINE (64u * 1024)

/* The result of one upload's check in its thread (api__job_start). */
struct check {
	struct api_req *r;
	int rc;
	struct sim_activity_info info;
	char err[BASE_ERR_LEN];
};

static void check_work(void *arg)
{
	struct check *c = arg;
	struct api_server *s = c->r->s;
	c->rc = s->h.activity_check(s->h.ud, c->r->body, c->r->len, &c->info, c->err);
}

/* 1 when name is a built-in activity's. */
static int builtin(const char *name)
{
	for (int i = 0; sim_activity_names[i]; i++)
		if (strcmp(name, sim_activity_names[i]) == 0)
			return 1;
	return 0;
}

/* The JSON of a stored activity. */
static json_t *custom_json(const struct q_activity *a)
{
	char id[SIM_NAME_LEN + 8], frames[96];
	snprintf(id, sizeof id, "%s%s", SIM_CUSTOM_PREFIX, a->name);
	snprintf(frames, sizeof frames, "/api/v1/activities/%s/frames", a->name);
	json_t *cols = json_loads(a->columns ? a->columns : "[]", 0, NULL);
	return json_pack("{s:s, s:s, s:s, s:s, s:f, s:o, s:s, s:s*, s:s}", "id", id, "name", a->name, "kind",
			 "custom", "version", a->version, "duration_s", a->duration_s, "columns",
			 cols ? cols : json_array(), "created_at", a->created, "submitted_by",
			 a->submitted_by[0] ? a->submitted_by : NULL, "frames", frames);
}

static json_t *builtin_json(const char *name)
{
	char frames[96];
	snprintf(frames, sizeof frames, "/api/v1/activities/%s/frames", name);
	return json_pack("{s:s, s:s, s:s, s:s}", "id", name, "name", name, "kind", "builtin", "frames", frames);
}

/* NAME of ?name=: 1 to SIM_CUSTOM_NAME_MAX of [a-z0-9_-], not a built-in's.
 * 0, or -1 after a 400. */
static int check_name(struct api_req *r, const char *name, int *rv)
{
	if (!name) {
		*rv = api_problem(r, 400, "name", "name: give ?name=NAME (1 to %d of a-z, 0-9, _ and -)",
				  SIM_CUSTOM_NAME_MAX);
		return -1;
	}
	char id[SIM_NAME_LEN + 8];
	snprintf(id, sizeof id, "%s%.60s", SIM_CUSTOM_PREFIX, name);
	if (strlen(name) > SIM_CUSTOM_NAME_MAX || !sim_custom_activity_name(id)) {
		*rv = api_problem(r, 400, "name", "name: '%.60s' is not 1 to %d of a-z, 0-9, _ and -", name,
				  SIM_CUSTOM_NAME_MAX);
		return -1;
	}
	if (builtin(name)) {
		*rv = api_problem(r, 400, "name", "name: '%s' is a built-in activity's", name);
		return -1;
	}
	return 0;
}

/* The body: text/plain, at most 1 MiB, not empty.  0, or -1 after a 4xx. */
static int check_body(struct api_req *r, int *rv)
{
	if (r->too_big) {
		*rv = api_problem(r, 413, "body", "body: larger than %u bytes (an activity file has at most 1 MiB)",
				  API_MAX_BODY);
		return -1;
	}
	const char *ct = api_header(r, "Content-Type");
	if (!ct || strncasecmp(ct, "text/plain", 10) != 0 || (ct[10] != '\0' && ct[10] != ';' && ct[10] != ' ')) {
		*rv = api_problem(r, 415, "body", "body: must be text/plain (an OpenSim .sto or .mot), got %.64s",
				  ct ? ct : "none");
		return -1;
	}
	if (!r->body || r->len == 0) {
		*rv = api_problem(r, 400, "body", "body: empty (an OpenSim .sto or .mot file is expected)");
		return -1;
	}
	if (strlen(r->body) != r->len) {
		*rv = api_problem(r, 400, "body", "body: holds a NUL byte (not a text file)");
		return -1;
	}
	return 0;
}

/* POST /api/v1/activities?name=NAME */
int api_activities_post(struct api_req *r)
{
	int rv = 0;
	static const char *const allowed[] = {"name", NULL};
	const char *name = api_query(r, "name");
	struct sim_activity_info info;
	char err[BASE_ERR_LEN] = "";
	if (r->job) {
		/* resumed: the check has ended in its thread */
		const struct check *c = api__job_arg(r->job);
		if (c->rc != 0)
			return api_problem(r, 400, "body", "%s", c->err);
		info = c->info;
	} else {
		if (api_query_only(r, allowed, &rv) != 0)
			return rv;
		if (check_name(r, name, &rv) != 0 || check_body(r, &rv) != 0)
			return rv;
		if (r->s->draining)
			return api_problem(r, 503, NULL, "htatd is shutting down");
		if (!r->s->h.activity_check)
			return api_problem(r, 404, NULL, "this server keeps no activities");
		if (r->len > API_CHECK_INLINE) {
			struct check *c = base_xcalloc(1, sizeof *c);
			c->r = r;
			if (api__job_start(r, check_work, c, free, api_activities_post) == 0)
				return 0; /* answered when resumed */
			free(c);
		}
		if (r->s->h.activity_check(r->s->h.ud, r->body, r->len, &info, err) != 0)
			return api_problem(r, 400, "body", "%s", err);
	}
	struct q_activity a = {.len = r->len, .duration_s = info.duration_s, .created_at = base_now_ms()};
	snprintf(a.name, sizeof a.name, "%s", name);
	snprintf(a.version, sizeof a.version, "%016llx", sim_hash64(r->body, r->len, SIM_HASH64_INIT));
	snprintf(a.submitted_by, sizeof a.submitted_by, "%s", r->who);
	a.body = r->body;
	json_t *cols = json_array();
	for (int i = 0; i < info.ncolumns; i++)
		json_array_append_new(cols, json_string(info.columns[i]));
	a.columns = json_dumps(cols, JSON_COMPACT);
	json_decref(cols);
	int64_t id = 0;
	int rc = q_activity_put(r->s->q, &a, &id, err);
	free(a.columns);
	if (rc == Q_ECONFLICT)
		return api_problem(r, 409, "name", "%s: upload it under another name", err);
	if (rc < 0)
		return api_q_error(r, rc, err);
	int replayed = rc == 1;
	struct q_activity *stored = NULL;
	if ((rc = q_activity_get(r->s->q, name, &stored, err)) != 0)
		return api_q_error(r, rc, err);
	if (r->s->h.activity_added)
		r->s->h.activity_added(r->s->h.ud, name);
	json_t *j = custom_json(stored);
	q_activity_free(stored);
	json_object_set_new(j, "rows", json_integer(info.nrows));
	json_object_set_new(j, "in_degrees", json_boolean(info.in_degrees));
	char *text = json_dumps(j, JSON_COMPACT | JSON_REAL_PRECISION(17));
	json_decref(j);
	char loc[96];
	snprintf(loc, sizeof loc, "/api/v1/activities/%s", name);
	size_t len = strlen(text);
	text = base_xrealloc(text, len + 2);
	text[len++] = '\n';
	text[len] = '\0';
	return api__reply_created(r, loc, text, len, replayed);
}

/* GET /api/v1/activities */
int api_activities_list(struct api_req *r)
{
	int rv = 0;
	static const char *const allowed[] = {NULL};
	if (api_query_only(r, allowed, &rv) != 0)
		return rv;
	struct q_activity **v = NULL;
	int n = 0;
	char err[BASE_ERR_LEN] = "";
	int rc = q_activity_list(r->s->q, &v, &n, err);
	if (rc != 0)
		return api_q_error(r, rc, err);
	json_t *items = json_array();
	for (int i = 0; sim_activity_names[i]; i++)
		json_array_append_new(items, builtin_json(sim_activity_names[i]));
	for (int i = 0; i < n; i++) {
		json_array_append_new(items, custom_json(v[i]));
		q_activity_free(v[i]);
	}
	free(v);
	return api_reply_json(r, 200, json_pack("{s:o}", "items", items), NULL);
}

/* GET /api/v1/activities/{name} */
int api_activity_get(struct api_req *r)
{
	int rv = 0;
	static const char *const allowed[] = {NULL};
	if (api_query_only(r, allowed, &rv) != 0)
		return rv;
	if (builtin(r->name))
		return api_reply_json(r, 200, builtin_json(r->name), NULL);
	/* an upload by its bare name or by its id, custom:NAME */
	const char *name = sim_custom_activity_name(r->name) ? sim_custom_activity_name(r->name) : r->name;
	struct q_activity *a = NULL;
	char err[BASE_ERR_LEN] = "";
	int rc = q_activity_get(r->s->q, name, &a, err);
	if (rc == Q_ENOTFOUND)
		return api_problem(r, 404, "name", "no built-in or uploaded activity '%s'", r->name);
	if (rc != 0)
		return api_q_error(r, rc, err);
	json_t *j = custom_json(a);
	q_activity_free(a);
	return api_reply_json(r, 200, j, NULL);
}
