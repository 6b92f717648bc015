/*
 * api_int.h -- what the files of api/ share and nothing outside api/ uses.
 *
 * The export formats below are pure: they turn runs (the JSON objects of
 * q_get, see daemon/q.h) and series (struct q_series) into bytes, and never
 * touch the database or a connection.
 */
#ifndef HTAT_API_INT_H
#define HTAT_API_INT_H

#include <stddef.h>
#include <stdint.h>
#include <jansson.h>

#include "api.h"
#include "q.h"

#define API_MAX_BODY (1u << 20)  /* bytes: larger bodies get 413 */
#define API_MAX_BATCH 10000      /* runs per batch or sweep */
#define API_MAX_SSE 64           /* event-stream watchers at once */
#define API_SSE_PER_TOKEN 8      /* of them, one token's (with tokens) */
#define API_MAX_SERIES_SHEETS 100 /* XLSX: sheets of series per export */
#define API_MAX_TIMELINE_RUNS 1000 /* XLSX: mission runs in the Timeline sheet */

/* ------------------------------------------------------------------------ */
/* api_http.c -- the server and its dispatch through the route table         */
/* ------------------------------------------------------------------------ */

struct MHD_Connection;
struct MHD_Daemon;
struct api_sse;
struct api_job;

#define API_NBUCKETS 12

/* Failed authentications per client address: a bucket of
 * API_AUTHFAIL_BURST refilled API_AUTHFAIL_RATE a second; an address with
 * an empty one gets 429 without its token being looked at. */
#define API_AUTHFAIL_SLOTS 256
#define API_AUTHFAIL_BURST 20.0
#define API_AUTHFAIL_RATE 0.5

/* One address's failed authentications (api_auth.c keeps the bucket). */
struct api_authfail {
	char addr[48];    /* numeric, "" = a free slot */
	double level;     /* failures left in the bucket */
	double at;        /* monotonic s of the last refill */
	double logged_at; /* monotonic s of the last "refused" log line */
	uint64_t n;       /* failures since the slot was taken */
	uint64_t refused; /* 429s since the last "refused" log line */
};

struct api_server {
	struct MHD_Daemon *d;      /* libmicrohttpd, epoll, no threads of its own */
	struct q_db *q;            /* htatd's connection (not owned) */
	struct api_hooks h;        /* the daemon's side */
	struct api_config cfg;     /* strings owned (duplicated) */
	int port;                  /* bound port */
	int draining;              /* 1: submissions get 503 */
	struct api_sse *sse;       /* event-stream watchers (a list) */
	int nsse;                  /* how many */
	int64_t last_keepalive_ms; /* last ": keepalive" sent to watchers */
	int in_run;                /* inside MHD_run: handlers are running */
	int wake_pending;          /* a change came in during MHD_run */
	uint64_t http_count[600];  /* replies by status code */
	struct api_conn *conns;    /* open connections, for the request deadline (api_http.c) */
	int nconns;                /* how many */
	struct api_authfail fails[API_AUTHFAIL_SLOTS]; /* failed authentications by address */
	struct api_job *jobs;                          /* work running in threads of its own (api__job_start) */
	struct {
		uint64_t bucket[API_NBUCKETS + 1]; /* cumulative counts per le bound, then +Inf */
		double sum;                       /* seconds */
		uint64_t n;
	} dur[3]; /* by final state: done, failed, canceled */
};

/* One request, from its first byte to its reply. */
struct api_req {
	struct api_server *s;
	struct MHD_Connection *c;
	const char *method; /* "GET", ...; HEAD is routed as GET */
	const char *url;    /* the path, decoded */
	char *body;         /* the request body (NUL-terminated), NULL if none */
	size_t len, cap;
	int too_big;        /* the body passed API_MAX_BODY */
	size_t dropped;     /* bytes of it read and dropped since */
	int64_t id;         /* the {id} of the route, 0 if none */
	char name[48];      /* the {name} of the route, "" if none */
	struct api_sse *sse; /* set when this request became an event stream */
	int replied;        /* a reply has been queued */
	enum api_role role; /* what the request's token may do (ADMIN without tokens) */
	char who[Q_NAME_LEN]; /* the token's name, "" without tokens */
	struct api_quota quota; /* the token's quotas (max_queued 0 = none) */
	int retry_after;    /* > 0: a problem reply gets Retry-After: this many s */
	int close;          /* the reply closes the connection (Connection: close) */
	struct api_job *job;         /* its work off the loop (api__job_start); freed with r */
	char idem[Q_NAME_LEN + 208]; /* the Idempotency-Key as stored: "who:key", scoped to the token */
};

/* Upper bounds (s) of the run-duration histogram's buckets. */
extern const double api__buckets[API_NBUCKETS];

/* ------------------------------------------------------------------------ */
/* api_reply.c -- the shape of every reply; a request's headers, query, body */
/* ------------------------------------------------------------------------ */

/* Reply with a JSON body (stolen; NULL = no body) and an ETag (may be NULL). */
int api_reply_json(struct api_req *r, int status, json_t *body, const char *etag);
/* Reply with a JSON body already written (text of len bytes, ending in a
 * newline, taken over and freed by the server) and an ETag (may be NULL):
 * the headers of api_reply_json. */
int api_reply_json_text(struct api_req *r, int status, char *text, size_t len, const char *etag);
/* Reply with bytes (taken over and freed by the server) of a content type;
 * disposition (may be NULL) becomes a Content-Disposition attachment name. */
int api_reply_bytes(struct api_req *r, int status, const char *type, char *data, size_t len,
		    const char *filename);
/* The same with a Content-Encoding ("gzip"; "identity" = none) and Vary:
 * Accept-Encoding; NULL = neither. */
int api_reply_bytes_enc(struct api_req *r, int status, const char *type, char *data, size_t len,
			const char *filename, const char *encoding);
/* 1 when the request's Accept-Encoding allows gzip (RFC 9110 §12.5.3: a
 * "gzip", "x-gzip" or "*" coding whose q is not 0, and gzip not refused by
 * name), else 0. */
int api_accepts_gzip(struct api_req *r);
/* The readers' error convention (api_timeline.c, api_osim_sto.c): fmt
 * formatted into err (errlen bytes; nothing when err is NULL), -1. */
int api_errf(char *err, size_t errlen, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* Reply application/problem+json: status, title from the status, detail
 * from fmt, and errors [{field, message}] when field is not NULL. */
int api_problem(struct api_req *r, int status, const char *field, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));
/* The same with the detail as it is and, when allow is not NULL, an Allow
 * header (405). */
int api__problem(struct api_req *r, int status, const char *field, const char *allow, const char *detail);
/* 304 when the request's If-None-Match holds etag: returns 1 after
 * replying; 0 when the caller must reply itself. */
int api_not_modified(struct api_req *r, const char *etag, int *rv);
/* A query parameter (decoded), or NULL. */
const char *api_query(struct api_req *r, const char *name);
/* 0 when every query parameter is in allowed (NULL-terminated); else a 400
 * naming the first other one has been sent and -1 is returned with *rv set. */
int api_query_only(struct api_req *r, const char *const *allowed, int *rv);
/* Parse the JSON body of a POST: 0 and *out; or -1 after replying 415 (not
 * application/json), 400 (empty or malformed, with line and column) or
 * 413, with *rv set. */
int api_body_json(struct api_req *r, json_t **out, int *rv);
/* A request header, or NULL. */
const char *api_header(struct api_req *r, const char *name);
/* 201 Created (200 with Idempotent-Replayed: true when replayed) with a
 * Location and a JSON text body (taken over). */
int api__reply_created(struct api_req *r, const char *location, char *json_text, size_t len, int replayed);
/* 202 Accepted with a Location and a JSON text body (taken over). */
int api__reply_accepted(struct api_req *r, const char *location, char *json_text, size_t len);
/* Map a q_* error to a reply (404 for Q_ENOTFOUND, 409 Q_ESTATE, 503 for
 * Q_EFULL/Q_EREADONLY, 500 otherwise). */
int api_q_error(struct api_req *r, int code, const char *err);

/* 1 when r may cancel or retry run (a JSON run object): an admin, or a
 * submitter whose token submitted it. */
int api_may_touch(const struct api_req *r, json_t *run);

/* api_reply.c: work whose time grows with what a user sent (an upload's
 * check, a workbook of many runs) in a thread of its own, r's connection
 * suspended meanwhile: work(arg) runs there (it must not touch the
 * database, the connection or the log), then the loop resumes r and calls
 * resume(r), which finds arg with api__job_arg(r->job) and replies.
 * free_arg(arg) when r is freed.  0, or -1 when no thread could be made
 * (nothing started: the caller does the work itself). */
int api__job_start(struct api_req *r, void (*work)(void *), void *arg, void (*free_arg)(void *),
                   int (*resume)(struct api_req *));
/* The same with step(arg) first, on the loop, one call a turn (bounded
 * work, such as reading a few rows): 1 while more is left, 0 to start the
 * thread, -1 to resume at once (arg says why). */
int api__job_start_stepped(struct api_req *r, int (*step)(void *), void (*work)(void *), void *arg,
                           void (*free_arg)(void *), int (*resume)(struct api_req *));
void *api__job_arg(const struct api_job *j);
/* The resume handler of j (api_http.c calls it when r comes back). */
int api__job_resume(struct api_req *r);
/* The jobs that ended: each joined and its connection resumed. */
void api__jobs_poll(struct api_server *s);
/* Wait for every job still running (htatd stops). */
void api__jobs_stop(struct api_server *s);
/* Free r's job (ended) with r; NULL is a no-op. */
void api__job_free(struct api_job *j);

/* api_misc.c: end the event streams of tokens that from has and to has
 * not (revoked or replaced), at once. */
void api__sse_revoke(struct api_server *s, const struct api_auth *from, const struct api_auth *to);
/* api_misc.c: end the parked event streams whose client has gone (its
 * socket hung up), so that its slot is free at once. */
void api__sse_reap(struct api_server *s);

/* ------------------------------------------------------------------------ */
/* api_auth.c -- the lookup and the buckets (api.h has the table)            */
/* ------------------------------------------------------------------------ */

struct api_token;
/* The token whose SHA-256 matches (constant time), or NULL. */
struct api_token *api__auth_find(struct api_auth *a, const char *token, size_t len);
/* One request from its bucket: 0, or seconds to wait (>= 1). */
int api__auth_take(struct api_token *t);
/* Copy the bucket levels of names in both tables from -> to. */
void api__auth_carry(struct api_auth *to, const struct api_auth *from);
/* 1 when from's token name is in to, the same token with a role; else 0. */
int api__auth_kept(const struct api_auth *from, const struct api_auth *to, const char *name);
/* The failures of addr in tab (API_AUTHFAIL_SLOTS), its bucket refilled
 * to now; NULL when addr has none and !create, else a new address takes a
 * free slot or the one refilled least recently. */
struct api_authfail *api__authfail_of(struct api_authfail *tab, const char *addr, double now, int create);
/* 0 when f may fail once more, else the seconds until it may (>= 1). */
int api__authfail_wait(const struct api_authfail *f);
const char *api__token_name(const struct api_token *t);
enum api_role api__token_role(const struct api_token *t);
const struct api_quota *api__token_quota(const struct api_token *t);

/* ------------------------------------------------------------------------ */
/* api_route.c -- the route table, path matching and query-value parsers     */
/* ------------------------------------------------------------------------ */

typedef int (*api_handler)(struct api_req *r);
#define API_ROUTE_NONE (-1)   /* no route has the path */
#define API_ROUTE_METHOD (-2) /* routes have the path, not the method */

int api_route_lookup(const char *method, const char *path, int64_t *id, char name[48], char *allow, size_t allowlen);
api_handler api_route_handler(int k);
/* The least role route k needs. */
enum api_role api_route_role(int k);
/* The route table for the OpenAPI document (api_openapi.c): its size, and
 * route k's method and pattern. */
int api_route_count(void);
void api_route_info(int k, const char **method, const char **pattern);
/* A whole decimal integer in lo..hi: 0, or -1. */
int api_parse_i64(const char *s, int64_t lo, int64_t hi, int64_t *out);
int api_parse_ids(const char *s, int64_t **out, int *n, int max);
int api_parse_states(const char *s, unsigned *mask, char *bad, size_t badlen);

/* ------------------------------------------------------------------------ */
/* api_sims.c, api_misc.c -- the handlers of the route table                 */
/* ------------------------------------------------------------------------ */

int api_sims_post(struct api_req *r);
int api_sims_list(struct api_req *r);
int api_sim_get(struct api_req *r);
int api_sim_delete(struct api_req *r);
int api_sim_cancel(struct api_req *r);
int api_sim_retry(struct api_req *r);
int api_sim_series(struct api_req *r);
int api_sim_series_csv(struct api_req *r);
int api_sim_series_sto(struct api_req *r);
int api_sim_timeline(struct api_req *r);
int api_sim_timeline_csv(struct api_req *r);
int api_sim_model_osim(struct api_req *r);
/* api_files.c, for the export: the stored timeline of done run id: 0 and
 * *t (api_timeline_free), 1 when it has none (not a mission, not done),
 * -1 with err (BASE_ERR_LEN) naming the run (a database error, a stored
 * file that is corrupt or malformed). */
struct api_timeline;
int api_run_timeline(struct q_db *q, int64_t id, struct api_timeline **t, char *err);
/* The stored model.osim of done run id, decompressed: 0 and *xml
 * (malloc'd, *len bytes, NUL-terminated), 1 when it has none, -1 with
 * err. */
int api_run_model(struct q_db *q, int64_t id, char **xml, size_t *len, char *err);
int api_sweeps_post(struct api_req *r);
int api_sweep_get(struct api_req *r);
int api_populations_post(struct api_req *r);
int api_population_get(struct api_req *r);
/* api_envelope.c */
int api_envelopes_post(struct api_req *r);
int api_envelope_get(struct api_req *r);
int api_envelope_csv(struct api_req *r);
/* api_envelope_result.c: the envelope id (q_envelope_get's object) and
 * what it says now (GET's reply but the request; new references); 0 or
 * Q_E* with err. */
int api_envelope_load(struct q_db *q, int64_t id, json_t **env, json_t **res, char *err);
/* The per-CoM table of a result of api_envelope_load: [[column names],
 * [row], ...], one row per CoM position and coverage (new reference). */
json_t *api_envelope_rows(const json_t *res);
/* The per-CoM table of envelope id as envelope.csv has it (new reference in
 * *table); 0 or Q_E* with err. */
int api_envelope_table(struct q_db *q, int64_t id, json_t **table, char *err);
/* api_sims.c, for api_population.c */
int api_post_prelude(struct api_req *r, json_t **body, const char **key, char bh[17], int *rv);
int api_parse_priority(struct api_req *r, json_t *body, int *prio, int *rv);
int api_collect_runs(struct api_req *r, int64_t batch, json_t **out, char *err);
int api_submit_setups(struct api_req *r, json_t *setups, const char *prefix, int prio, json_t *spec,
		      const char *key, const char *bh);
int api_export_csv_get(struct api_req *r);
int api_export_xlsx_get(struct api_req *r);
int api_options_get(struct api_req *r);
int api_healthz_get(struct api_req *r);
int api_metrics_get(struct api_req *r);
int api_events_get(struct api_req *r);
int api_static_get(struct api_req *r);
int api_vendor_get(struct api_req *r);
int api_frames_get(struct api_req *r);
int api_backup_post(struct api_req *r);
int api_backup_get(struct api_req *r);
/* api_activities.c */
int api_activities_post(struct api_req *r);
int api_activities_list(struct api_req *r);
int api_activity_get(struct api_req *r);

/* ------------------------------------------------------------------------ */
/* api_openapi.c -- GET /api/v1/openapi.json, from the route table           */
/* ------------------------------------------------------------------------ */

int api_openapi_get(struct api_req *r);
/* The OpenAPI 3.1 document of API v1: a path item per route of the route
 * table, the setup's schema from the options' field table (options: the
 * object of GET /api/v1/options), the summary's from core's metric table. */
json_t *api_openapi_doc(const json_t *options);
/* 0 when every route has its description and every description a route;
 * else -1 with the first mismatch in err. */
int api_openapi_check(char *err, size_t len);

/* api_misc.c: event streams */
/* Push pending changes to every watcher (called by api_changed and on the
 * keep-alive timer). */
void api__sse_wake(struct api_server *s);
/* Free every watcher's state (the connections close with the daemon). */
void api__sse_free_all(struct api_server *s);

/* ------------------------------------------------------------------------ */
/* api_export.c -- CSV, XLSX and OpenSim storage files                       */
/* ------------------------------------------------------------------------ */

/* The setup columns of a summary table, in order, with units in the names:
 * "id", "state", "batch", "label", "sex", "stature_m", "body_mass_kg" (the
 * setup's, else the done run's summary.subject's), "activity", "hbe_preset",
 * "hbe_mass_kg", "hbe_com_x_m", "hbe_com_y_m", "hbe_com_z_m",
 * "hbe_Ixx_kgm2" ... "hbe_Iyz_kgm2", "strength_percentile", "fatigue",
 * "created_at", "started_at", "finished_at"; then the metric columns: every
 * metric of core/metric.h (a numeric key of a done run's "summary" object),
 * in the table's order, named as there; then "model_version", "warnings"
 * and "submitted_by" (the submitting token's name). */

/* One row per run (runs: a JSON array of run objects): the setup columns,
 * then the metrics (empty cells for runs that are not done).  RFC 4180
 * (CRLF, fields with , " CR LF quoted; text cells that start with = + - @,
 * tab or CR get a leading apostrophe so that a spreadsheet does not run
 * them as formulas; numbers are left as they are).  malloc'd, *len bytes,
 * NUL-terminated; NULL on allocation failure. */
char *api_export_csv(json_t *runs, size_t *len);

/* An XLSX workbook at path: a "Summary" sheet like api_export_csv (numbers
 * as numbers, a bold header row, frozen), then one sheet per run named
 * "run <id>" with its series (series[i] for runs[i]; NULL entries and runs
 * past max_series_sheets get no sheet), then, when a timelines[i] is not
 * NULL (timelines may be NULL), one sheet "Timeline": a column "id" and
 * the columns of core's timeline table ("name (unit)"), one block of rows
 * per mission run in the order of runs.  0, or -1 with err filled. */
int api_export_xlsx(json_t *runs, struct q_series *const *series, struct api_timeline *const *timelines,
		    int max_series_sheets, const char *path, char *err);
/* The same, and when table is not NULL a last sheet "Envelope" of its rows
 * ([[column names], [row], ...]: api_envelope_table's), numbers as
 * numbers, strings and booleans as text, null as an empty cell. */
int api_export_xlsx_envelope(json_t *runs, struct q_series *const *series, struct api_timeline *const *timelines,
			     int max_series_sheets, const json_t *table, const char *path, char *err);

/* The series as CSV: header of channel names, a row per frame, numbers
 * with %.10g.  malloc'd, *len bytes; NULL on allocation failure. */
char *api_series_csv(const struct q_series *s, size_t *len);
/* One column of a states file: the state variable's OpenSim path, the
 * series channel it comes from as a * x + b, or (speed) that value's time
 * derivative. */
struct api_state_col {
	char path[300];
	int ch;
	double a, b;
	int speed;
};
/* api_osim_sto.c: the state columns of series s named as the model in xml
 * (model.osim, len bytes) names its state variables: 0 and *cols (free())
 * of *n, or -1 with err (errlen bytes). */
int api_osim_states(const char *xml, size_t len, const struct q_series *s, struct api_state_col **cols, int *n,
		    char *err, size_t errlen);
/* The series as an OpenSim storage file (.sto, version=1, tab-separated,
 * inDegrees=no, "time" as the first column); name goes on its first line.
 * With cols (ncols of them, from api_osim_states) it is the run's states
 * file: exactly those columns; with NULL every channel under HTAT's name.
 * malloc'd, *len bytes; NULL on allocation failure. */
char *api_series_sto(const struct q_series *s, const char *name, const struct api_state_col *cols, int ncols,
		     size_t *len);
/* {"frames": n, "time_s": [...], "channels": [{"name", "unit", "values":
 * [...]}, ...]} (time not repeated among the channels). New reference. */
json_t *api_series_json(const struct q_series *s);

/* ------------------------------------------------------------------------ */
/* api_timeline.c -- a mission's stored timeline.csv, parsed                 */
/* ------------------------------------------------------------------------ */

struct sim_timeline_column;

/* A timeline: rows x ncols cells, row-major; col[c] is core's column
 * (core/metric.h); num holds the numbers (NaN in an activity column), text
 * the activity names (NULL elsewhere). */
struct api_timeline {
	int rows, ncols;
	const struct sim_timeline_column **col;
	double *num;
	char **text;
	size_t ncells; /* cells allocated in num and text (rows * ncols or more) */
};

/* Parse a timeline.csv (len bytes): 0 and *out (api_timeline_free), or -1
 * with err (errlen bytes) naming the line and column of the first problem
 * (a column that is not core's, a cell that is not a number, a row of
 * another width). */
int api_timeline_parse(const char *csv, size_t len, struct api_timeline **out, char *err, size_t errlen);
void api_timeline_free(struct api_timeline *t);
/* The index of column name in t, or -1. */
int api_timeline_col(const struct api_timeline *t, const char *name);
/* {"id", "rows", "columns": [{"name", "unit", "label", "values": [...]}]}
 * in the file's column order (whole numbers as JSON integers).  New
 * reference. */
json_t *api_timeline_json(const struct api_timeline *t, int64_t id);

/* ------------------------------------------------------------------------ */
/* api_sweep.c -- expanding a sweep into its runs                            */
/* ------------------------------------------------------------------------ */

/* Expand a sweep request {"base": setup, "vary": {PATH: [v1, v2, ...], ...}}
 * into a new JSON array of setup objects: the Cartesian product of the
 * lists, the first key of "vary" varying slowest, each run being a deep
 * copy of base with every PATH set to its value.  PATH is dotted, with an
 * optional index: "sex", "hbe.mass_kg", "hbe.com_m[0]", "fatigue".
 * Unknown keys in the request, a missing or non-object base, an empty
 * vary, a PATH that is malformed or repeated, a list that is empty, not an
 * array or has duplicate values, or more than max_runs runs: NULL, the
 * offending field ("vary.hbe.mass_kg", "vary.hbe.mass_kg[3]", "base",
 * "vary") in field (fieldlen bytes) and a message in err.  The values
 * themselves are not validated here: each expanded setup goes through the
 * setup parser, which names its own fields. */
json_t *api_sweep_expand(json_t *req, size_t max_runs, char *field, size_t fieldlen, char *err);
/* The values of the varied paths in one expanded setup, as an object
 * {PATH: value} (new reference), for the sweep's table. */
json_t *api_sweep_varied(json_t *req, json_t *setup);

/* ------------------------------------------------------------------------ */
/* api_static.c -- the files of static/                                      */
/* ------------------------------------------------------------------------ */

/* Map a decoded URL path ("/", "/index.html", "/js/app.js") onto a regular
 * file under root: "/" and directories give their index.html.  Rejects
 * "..", ".", empty or hidden segments, NUL, backslashes and anything that
 * resolves (realpath) outside root.  0 with *fs_path (free()) and
 * *content_type (static, e.g. "text/html; charset=utf-8"), -ENOENT when
 * there is no such file, -EACCES for a path that is refused. */
int api_static_resolve(const char *root, const char *url_path, char **fs_path, const char **content_type);

#endif
