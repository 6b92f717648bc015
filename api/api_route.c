/*
 * api_route.c -- the route table of API v1 and the parsers of paths and
 * query values: pure functions of strings, so that they can be fuzzed
 * alone (tests/fuzz/).  Nothing here touches a connection or the database.
 */
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api_int.h"
#include "base.h"

struct api_route {
	const char *method;  /* GET, POST, DELETE */
	const char *pattern; /* "/api/v1/simulations/{id}/cancel" */
	api_handler fn;
	enum api_role role;  /* the least role that may call it */
};

#define R API_ROLE_READ
#define S API_ROLE_SUBMIT
#define A API_ROLE_ADMIN

/* Every route of version 1 (docs/design.md §5); anything else under /api/ is
 * 404, anything else at all is a static file. */
static const struct api_route routes[] = {
	{"GET", "/healthz", api_healthz_get, R},
	{"GET", "/metrics", api_metrics_get, R},
	{"GET", "/api/v1/options", api_options_get, R},
	{"GET", "/api/v1/openapi.json", api_openapi_get, R},
	{"GET", "/api/v1/events", api_events_get, R},
	{"GET", "/api/v1/simulations", api_sims_list, R},
	{"POST", "/api/v1/simulations", api_sims_post, S},
	{"GET", "/api/v1/simulations/{id}", api_sim_get, R},
	{"DELETE", "/api/v1/simulations/{id}", api_sim_delete, A},
	{"POST", "/api/v1/simulations/{id}/cancel", api_sim_cancel, S},
	{"POST", "/api/v1/simulations/{id}/retry", api_sim_retry, S},
	{"GET", "/api/v1/simulations/{id}/series", api_sim_series, R},
	{"GET", "/api/v1/simulations/{id}/series.csv", api_sim_series_csv, R},
	{"GET", "/api/v1/simulations/{id}/series.sto", api_sim_series_sto, R},
	{"GET", "/api/v1/simulations/{id}/timeline", api_sim_timeline, R},
	{"GET", "/api/v1/simulations/{id}/timeline.csv", api_sim_timeline_csv, R},
	{"GET", "/api/v1/simulations/{id}/model.osim", api_sim_model_osim, R},
	{"POST", "/api/v1/sweeps", api_sweeps_post, S},
	{"GET", "/api/v1/sweeps/{id}", api_sweep_get, R},
	{"GET", "/api/v1/batches/{id}", api_sweep_get, R},
	{"POST", "/api/v1/populations", api_populations_post, S},
	{"GET", "/api/v1/populations/{id}", api_population_get, R},
	{"POST", "/api/v1/envelopes", api_envelopes_post, S},
	{"GET", "/api/v1/envelopes/{id}", api_envelope_get, R},
	{"GET", "/api/v1/envelopes/{id}/envelope.csv", api_envelope_csv, R},
	{"GET", "/api/v1/export.csv", api_export_csv_get, R},
	{"GET", "/api/v1/export.xlsx", api_export_xlsx_get, R},
	{"GET", "/api/v1/activities", api_activities_list, R},
	{"POST", "/api/v1/activities", api_activities_post, S},
	{"GET", "/api/v1/activities/{name}", api_activity_get, R},
	{"GET", "/api/v1/activities/{name}/frames", api_frames_get, R},
	{"GET", "/static/vendor/chart.js", api_vendor_get, R},
	{"POST", "/api/v1/admin/backup", api_backup_post, A},
	{"GET", "/api/v1/admin/backup", api_backup_get, A},
};
#undef R
#undef S
#undef A

int api_route_count(void)
{
	return (int)(sizeof routes / sizeof routes[0]);
}

void api_route_info(int k, const char **method, const char **pattern)
{
	*method = routes[k].method;
	*pattern = routes[k].pattern;
}

/* The handler of route k (from api_route_lookup). */
api_handler api_route_handler(int k)
{
	return routes[k].fn;
}

enum api_role api_route_role(int k)
{
	return routes[k].role;
}

/* Match path against pattern: 1 on a match (with {id} and {name} parsed),
 * else 0.  A name is 1-47 of [a-z0-9_-], or an uploaded activity's id
 * "custom:" + 1-40 of them (the handlers take either form). */
static int match(const char *pattern, const char *path, int64_t *id, char name[48])
{
	while (*pattern) {
		if (strncmp(pattern, "{name}", 6) == 0) {
			int n = 0;
			if (strncmp(path, "custom:", 7) == 0) {
				memcpy(name, path, 7);
				path += 7;
				n = 7;
			}
			while ((*path >= 'a' && *path <= 'z') || (*path >= '0' && *path <= '9') || *path == '_' ||
			       *path == '-') {
				if (n >= 47)
					return 0;
				name[n++] = *path++;
			}
			name[n] = '\0';
			if (n == 0 || (n == 7 && strncmp(name, "custom:", 7) == 0))
				return 0;
			pattern += 6;
			continue;
		}
		if (strncmp(pattern, "{id}", 4) == 0) {
			int64_t v = 0;
			int n = 0;
			while (*path >= '0' && *path <= '9') {
				v = v * 10 + (*path++ - '0');
				/* Ids are 1..2^53.  Checking v before the step let
				 * 2^53 + 1 .. 2^53 + 7 through (tests/fuzz/regress/
				 * fuzz_route); v <= 2^53 before it keeps it in range. */
				if (v > (INT64_C(1) << 53))
					return 0;
				n++;
			}
			if (n == 0 || v <= 0)
				return 0;
			*id = v;
			pattern += 4;
			continue;
		}
		if (*pattern++ != *path++)
			return 0;
	}
	return *path == '\0';
}

/* Find the route of method and path: its index (with {id} and {name}
 * filled), API_ROUTE_NONE when no route has the path, API_ROUTE_METHOD when
 * routes have it but not with this method (allow gets their methods,
 * comma-separated). */
int api_route_lookup(const char *method, const char *path, int64_t *id, char name[48], char *allow, size_t allowlen)
{
	int path_known = 0;
	if (allowlen)
		allow[0] = '\0';
	for (size_t i = 0; i < sizeof routes / sizeof routes[0]; i++) {
		int64_t v = 0;
		char nm[48] = "";
		if (!match(routes[i].pattern, path, &v, nm))
			continue;
		path_known = 1;
		if (strcmp(routes[i].method, method) == 0) {
			*id = v;
			memcpy(name, nm, 48);
			return (int)i;
		}
		if (allowlen && !strstr(allow, routes[i].method)) {
			size_t l = strlen(allow);
			snprintf(allow + l, allowlen - l, "%s%s", l ? ", " : "", routes[i].method);
		}
	}
	return path_known ? API_ROUTE_METHOD : API_ROUTE_NONE;
}

int api_parse_i64(const char *s, int64_t lo, int64_t hi, int64_t *out)
{
	char *end;
	errno = 0;
	long long v = strtoll(s, &end, 10);
	if (errno || end == s || *end || v < lo || v > hi)
		return -1;
	*out = v;
	return 0;
}

/* "1,2,3" into a heap array of ids (at most max, each 1..2^53); free()
 * it.  0, or -1 for anything else (empty items, signs, spaces, overflow). */
int api_parse_ids(const char *s, int64_t **out, int *n, int max)
{
	int cap = 16, k = 0;
	int64_t *ids = base_xmalloc((size_t)cap * sizeof *ids);
	const char *p = s;
	while (*p) {
		const char *comma = strchr(p, ',');
		size_t len = comma ? (size_t)(comma - p) : strlen(p);
		char tok[24];
		if (len == 0 || len >= sizeof tok || k >= max)
			goto bad;
		memcpy(tok, p, len);
		tok[len] = '\0';
		if (k == cap) {
			cap *= 2;
			ids = base_xrealloc(ids, (size_t)cap * sizeof *ids);
		}
		if (api_parse_i64(tok, 1, INT64_C(1) << 53, &ids[k]) != 0)
			goto bad;
		k++;
		p += len;
		if (*p == ',')
			p++;
		if (comma && !*p)
			goto bad;
	}
	if (k == 0)
		goto bad;
	*out = ids;
	*n = k;
	return 0;
bad:
	free(ids);
	return -1;
}

/* A comma-separated list of state names into a bit mask (1u << Q_*).
 * 0, or -1 with the first bad item in bad (badlen bytes, cut). */
int api_parse_states(const char *s, unsigned *mask, char *bad, size_t badlen)
{
	unsigned m = 0;
	const char *p = s;
	for (;;) {
		const char *comma = strchr(p, ',');
		size_t len = comma ? (size_t)(comma - p) : strlen(p);
		char tok[16];
		enum q_state st;
		if (len == 0 || len >= sizeof tok) {
			snprintf(bad, badlen, "%.*s", (int)(len < 32 ? len : 32), p);
			return -1;
		}
		memcpy(tok, p, len);
		tok[len] = '\0';
		if (q_state_parse(tok, &st) != 0) {
			snprintf(bad, badlen, "%s", tok);
			return -1;
		}
		m |= 1u << st;
		if (!comma)
			break;
		p = comma + 1;
	}
	*mask = m;
	return 0;
}
