/*
 * api_reply.c -- the one shape of every reply of htatd's API (JSON, bytes,
 * 201 Created, application/problem+json, 304) and what a handler reads of
 * its request: headers, query parameters and the JSON body.
 *
 * Every handler (api_sims.c, api_misc.c, api_export.c) and the server
 * (api_http.c) reply through here; this file calls no other file of api/.
 * Also the work a handler hands to a thread of its own, its connection
 * suspended (api__job_start: uploads' checks, workbooks of many runs).
 */
#include <microhttpd.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <time.h>

#include "api_int.h"
#include "base.h"

static const char *status_title(int status)
{
	switch (status) {
	case 400:
		return "Bad Request";
	case 401:
		return "Unauthorized";
	case 403:
		return "Forbidden";
	case 404:
		return "Not Found";
	case 405:
		return "Method Not Allowed";
	case 408:
		return "Request Timeout";
	case 409:
		return "Conflict";
	case 413:
		return "Content Too Large";
	case 414:
		return "URI Too Long";
	case 415:
		return "Unsupported Media Type";
	case 422:
		return "Unprocessable Content";
	case 429:
		return "Too Many Requests";
	case 431:
		return "Request Header Fields Too Large";
	case 500:
		return "Internal Server Error";
	case 503:
		return "Service Unavailable";
	default:
		return "Error";
	}
}

static int queue(struct api_req *r, int status, struct MHD_Response *resp)
{
	if (status >= 100 && status < 600)
		r->s->http_count[status]++;
	r->replied = 1;
	MHD_add_response_header(resp, "X-Content-Type-Options", "nosniff");
	if (r->close)
		MHD_add_response_header(resp, MHD_HTTP_HEADER_CONNECTION, "close");
	enum MHD_Result rv = MHD_queue_response(r->c, (unsigned)status, resp);
	MHD_destroy_response(resp);
	return rv == MHD_YES ? 0 : -1;
}

/* Reply with bytes that the server frees once they are sent. */
int api_reply_bytes(struct api_req *r, int status, const char *type, char *data, size_t len, const char *filename)
{
	return api_reply_bytes_enc(r, status, type, data, len, filename, NULL);
}

/* Bytes with a Content-Encoding: the body is sent as it is, and caches
 * are told that it depends on Accept-Encoding. */
int api_reply_bytes_enc(struct api_req *r, int status, const char *type, char *data, size_t len,
			const char *filename, const char *encoding)
{
	struct MHD_Response *resp = MHD_create_response_from_buffer(len, data, MHD_RESPMEM_MUST_FREE);
	if (!resp) {
		free(data);
		return -1;
	}
	MHD_add_response_header(resp, "Content-Type", type);
	if (filename) {
		char cd[256];
		snprintf(cd, sizeof cd, "attachment; filename=\"%s\"", filename);
		MHD_add_response_header(resp, "Content-Disposition", cd);
	}
	MHD_add_response_header(resp, "Cache-Control", "no-cache");
	if (encoding) { /* "identity": no Content-Encoding, but the body still depends on Accept-Encoding */
		if (strcmp(encoding, "identity") != 0)
			MHD_add_response_header(resp, "Content-Encoding", encoding);
		MHD_add_response_header(resp, "Vary", "Accept-Encoding");
	}
	return queue(r, status, resp);
}

/* The q of one coding of an Accept-Encoding list item [p, e): 1 without a
 * q parameter, 0 for q=0 (q=0.0, q=0.000), else its value. */
static double coding_q(const char *p, const char *e)
{
	const char *semi = memchr(p, ';', (size_t)(e - p));
	if (semi == NULL)
		return 1;
	for (const char *s = semi + 1; s < e; s++) {
		if (*s == ' ' || *s == '\t')
			continue;
		if ((*s == 'q' || *s == 'Q') && s + 1 < e && s[1] == '=')
			return strtod(s + 2, NULL);
		break;
	}
	return 1;
}

int api_accepts_gzip(struct api_req *r)
{
	const char *h = api_header(r, "Accept-Encoding");
	if (h == NULL)
		return 0;
	int gzip = -1, star = -1; /* -1: not named, 0: refused, 1: allowed */
	for (const char *p = h; *p;) {
		while (*p == ' ' || *p == '\t' || *p == ',')
			p++;
		const char *e = strchr(p, ',');
		if (e == NULL)
			e = p + strlen(p);
		size_t n = 0;
		while (p + n < e && p[n] != ';' && p[n] != ' ' && p[n] != '\t')
			n++;
		int allowed = coding_q(p, e) > 0;
		if ((n == 4 && strncasecmp(p, "gzip", 4) == 0) || (n == 6 && strncasecmp(p, "x-gzip", 6) == 0))
			gzip = allowed;
		else if (n == 1 && *p == '*')
			star = allowed;
		p = e;
	}
	return gzip == 1 || (gzip == -1 && star == 1);
}

/* status with a Location and a JSON text body (taken over); replayed adds
 * Idempotent-Replayed. */
static int reply_located(struct api_req *r, int status, const char *location, char *text, size_t len, int replayed)
{
	struct MHD_Response *resp = MHD_create_response_from_buffer(len, text, MHD_RESPMEM_MUST_FREE);
	if (!resp) {
		free(text);
		return -1;
	}
	MHD_add_response_header(resp, "Content-Type", "application/json");
	MHD_add_response_header(resp, "Location", location);
	MHD_add_response_header(resp, "Cache-Control", "no-store");
	if (replayed)
		MHD_add_response_header(resp, "Idempotent-Replayed", "true");
	return queue(r, status, resp);
}

/* 201 with a Location (or 200 when an Idempotency-Key replays it). */
int api__reply_created(struct api_req *r, const char *location, char *text, size_t len, int replayed)
{
	return reply_located(r, replayed ? 200 : 201, location, text, len, replayed);
}

/* 202 Accepted with a Location and a JSON text body (taken over). */
int api__reply_accepted(struct api_req *r, const char *location, char *text, size_t len)
{
	return reply_located(r, 202, location, text, len, 0);
}

/* Reply with JSON (body stolen, may be NULL for none) and an ETag. */
int api_reply_json(struct api_req *r, int status, json_t *body, const char *etag)
{
	char *text = body ? json_dumps(body, JSON_COMPACT | JSON_REAL_PRECISION(12)) : NULL;
	json_decref(body);
	size_t len = text ? strlen(text) : 0;
	if (text) {
		text = base_xrealloc(text, len + 2);
		text[len++] = '\n';
		text[len] = '\0';
	}
	return api_reply_json_text(r, status, text, len, etag);
}

int api_reply_json_text(struct api_req *r, int status, char *text, size_t len, const char *etag)
{
	struct MHD_Response *resp;
	if (text)
		resp = MHD_create_response_from_buffer(len, text, MHD_RESPMEM_MUST_FREE);
	else
		resp = MHD_create_response_from_buffer(0, (void *)"", MHD_RESPMEM_PERSISTENT);
	if (!resp) {
		free(text);
		return -1;
	}
	if (text)
		MHD_add_response_header(resp, "Content-Type", "application/json");
	if (etag)
		MHD_add_response_header(resp, "ETag", etag);
	MHD_add_response_header(resp, "Cache-Control", "no-cache");
	return queue(r, status, resp);
}

int api_errf(char *err, size_t errlen, const char *fmt, ...)
{
	if (err != NULL && errlen > 0) {
		va_list ap;
		va_start(ap, fmt);
		vsnprintf(err, errlen, fmt, ap);
		va_end(ap);
	}
	return -1;
}

int api_problem(struct api_req *r, int status, const char *field, const char *fmt, ...)
{
	char detail[1024];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(detail, sizeof detail, fmt, ap);
	va_end(ap);
	return api__problem(r, status, field, NULL, detail);
}

/* Reply with an RFC 9457 problem: {type, title, status, detail, instance,
 * errors: [{field, message}]}, and an Allow header when allow is not NULL. */
int api__problem(struct api_req *r, int status, const char *field, const char *allow, const char *detail)
{
	json_t *p = json_pack("{s:s, s:s, s:i, s:s, s:s}", "type", "about:blank", "title", status_title(status),
			      "status", status, "detail", detail, "instance", r->url ? r->url : "");
	if (!p) /* the detail held invalid UTF-8: say it without echoing it */
		p = json_pack("{s:s, s:s, s:i, s:s}", "type", "about:blank", "title", status_title(status), "status",
			      status, "detail", "the request holds text that is not valid UTF-8");
	if (field) {
		json_t *e = json_pack("[{s:s, s:s}]", "field", field, "message", detail);
		json_object_set_new(p, "errors", e ? e : json_array());
	}
	char *text = json_dumps(p, JSON_COMPACT);
	json_decref(p);
	size_t len = strlen(text);
	struct MHD_Response *resp = MHD_create_response_from_buffer(len, text, MHD_RESPMEM_MUST_FREE);
	if (!resp) {
		free(text);
		return -1;
	}
	MHD_add_response_header(resp, "Content-Type", "application/problem+json");
	MHD_add_response_header(resp, "Cache-Control", "no-store");
	if (status == 401)
		MHD_add_response_header(resp, "WWW-Authenticate", "Bearer realm=\"htatd\"");
	if (allow)
		MHD_add_response_header(resp, "Allow", allow);
	if (r->retry_after > 0) {
		char ra[24];
		snprintf(ra, sizeof ra, "%d", r->retry_after);
		MHD_add_response_header(resp, "Retry-After", ra);
	}
	return queue(r, status, resp);
}

/* 304 when If-None-Match names etag (or is "*"). */
int api_not_modified(struct api_req *r, const char *etag, int *rv)
{
	const char *inm = api_header(r, "If-None-Match");
	if (!inm || !etag)
		return 0;
	if (strcmp(inm, "*") != 0) {
		/* a list of tags: look for ours as a whole entry (W/ ignored) */
		const char *p = inm;
		size_t el = strlen(etag);
		int found = 0;
		while ((p = strstr(p, etag)) != NULL) {
			char after = p[el];
			if (after == '\0' || after == ',' || after == ' ') {
				found = 1;
				break;
			}
			p += el;
		}
		if (!found)
			return 0;
	}
	struct MHD_Response *resp = MHD_create_response_from_buffer(0, (void *)"", MHD_RESPMEM_PERSISTENT);
	MHD_add_response_header(resp, "ETag", etag);
	*rv = queue(r, 304, resp);
	return 1;
}

/* A request header, or NULL. */
const char *api_header(struct api_req *r, const char *name)
{
	return MHD_lookup_connection_value(r->c, MHD_HEADER_KIND, name);
}

/* A query parameter, or NULL. */
const char *api_query(struct api_req *r, const char *name)
{
	return MHD_lookup_connection_value(r->c, MHD_GET_ARGUMENT_KIND, name);
}

struct query_check {
	const char *const *allowed;
	const char *bad;   /* the first parameter not allowed */
	const char *twice; /* the first allowed one given twice */
	uint64_t seen;     /* bit i: allowed[i] given */
};

static enum MHD_Result check_arg(void *cls, enum MHD_ValueKind kind, const char *key, const char *value)
{
	(void)kind;
	(void)value;
	struct query_check *qc = cls;
	for (int i = 0; qc->allowed[i]; i++)
		if (strcmp(qc->allowed[i], key) == 0) {
			uint64_t bit = i < 64 ? (uint64_t)1 << i : 0;
			if (qc->seen & bit) {
				qc->twice = key;
				return MHD_NO;
			}
			qc->seen |= bit;
			return MHD_YES;
		}
	qc->bad = key;
	return MHD_NO;
}

/* Refuse query parameters the route does not know, and one given twice
 * (?name=aa&name=bb took the first, silently). */
int api_query_only(struct api_req *r, const char *const *allowed, int *rv)
{
	struct query_check qc = {allowed, NULL, NULL, 0};
	MHD_get_connection_values(r->c, MHD_GET_ARGUMENT_KIND, check_arg, &qc);
	if (qc.twice) {
		*rv = api_problem(r, 400, qc.twice, "query parameter '%.64s' given more than once (give it once)",
		                  qc.twice);
		return -1;
	}
	if (!qc.bad)
		return 0;
	char list[256] = "";
	for (const char *const *a = allowed; *a; a++) {
		if (*list)
			strncat(list, ", ", sizeof list - strlen(list) - 1);
		strncat(list, *a, sizeof list - strlen(list) - 1);
	}
	*rv = api_problem(r, 400, qc.bad, "unknown query parameter '%.64s' (this route takes: %s)", qc.bad,
			  *list ? list : "none");
	return -1;
}

/* The JSON body of a POST, or a 4xx reply. */
int api_body_json(struct api_req *r, json_t **out, int *rv)
{
	if (r->too_big) {
		*rv = api_problem(r, 413, NULL, "the request body is larger than %u bytes", API_MAX_BODY);
		return -1;
	}
	const char *ct = api_header(r, "Content-Type");
	if (!ct || strncasecmp(ct, "application/json", 16) != 0 || (ct[16] != '\0' && ct[16] != ';' && ct[16] != ' ')) {
		*rv = api_problem(r, 415, NULL, "the body must be application/json (got %.64s)", ct ? ct : "none");
		return -1;
	}
	if (!r->body || r->len == 0) {
		*rv = api_problem(r, 400, "", "the request has no body: a JSON object is expected");
		return -1;
	}
	json_error_t je;
	json_t *j = json_loadb(r->body, r->len, JSON_REJECT_DUPLICATES, &je);
	if (!j) {
		*rv = api_problem(r, 400, "", "malformed JSON at line %d, column %d: %s", je.line, je.column, je.text);
		return -1;
	}
	if (!json_is_object(j)) {
		json_decref(j);
		*rv = api_problem(r, 400, "", "the body must be a JSON object");
		return -1;
	}
	*out = j;
	return 0;
}

/* Map a queue error onto a reply. */
int api_q_error(struct api_req *r, int code, const char *err)
{
	switch (code) {
	case Q_ENOTFOUND:
		return api_problem(r, 404, NULL, "%s", err && *err ? err : "no such run");
	case Q_ESTATE:
		return api_problem(r, 409, "state", "%s", err && *err ? err : q_strerror(code));
	case Q_EFULL:
	case Q_EREADONLY:
		/* the request too, so that the log says what was refused */
		base_log_error("%s %.200s: 503, storage unavailable (%s): %s", r->method, r->url, q_errname(code),
			      err ? err : "");
		return api_problem(r, 503, NULL, "storage unavailable: %s", q_strerror(code));
	default:
		base_log_error("%s: %s: %s", __func__, q_errname(code), err ? err : "");
		return api_problem(r, 500, NULL, "internal error: %s", q_strerror(code));
	}
}

/* ------------------------------------------------------------------------ */
/* Work off the loop (api_int.h: api__job_start)                             */
/* ------------------------------------------------------------------------ */

struct api_job {
	struct api_job *next; /* the server's list of running jobs */
	struct api_req *r;
	pthread_t thread;
	atomic_int ended;    /* set by the thread once work(arg) returned */
	int started;         /* the thread was made */
	int (*step)(void *); /* NULL, or a loop turn's bounded part before the thread: 1 more, 0 done, -1 failed */
	void (*work)(void *);
	void *arg;
	void (*free_arg)(void *);
	int (*resume)(struct api_req *);
};

static void *job_thread(void *p)
{
	struct api_job *j = p;
	j->work(j->arg);
	atomic_store(&j->ended, 1);
	return NULL;
}

/* Make j's thread: 0, or -1. */
static int job_thread_start(struct api_job *j)
{
	sigset_t all, old;
	sigfillset(&all);
	pthread_sigmask(SIG_SETMASK, &all, &old); /* signals stay the loop's */
	int rc = pthread_create(&j->thread, NULL, job_thread, j);
	pthread_sigmask(SIG_SETMASK, &old, NULL);
	j->started = rc == 0;
	return rc == 0 ? 0 : -1;
}

int api__job_start(struct api_req *r, void (*work)(void *), void *arg, void (*free_arg)(void *),
                   int (*resume)(struct api_req *))
{
	return api__job_start_stepped(r, NULL, work, arg, free_arg, resume);
}

int api__job_start_stepped(struct api_req *r, int (*step)(void *), void (*work)(void *), void *arg,
                           void (*free_arg)(void *), int (*resume)(struct api_req *))
{
	struct api_job *j = base_xcalloc(1, sizeof *j);
	j->r = r;
	j->step = step;
	j->work = work;
	j->arg = arg;
	j->free_arg = free_arg;
	j->resume = resume;
	atomic_init(&j->ended, 0);
	if (!step && job_thread_start(j) != 0) {
		free(j);
		return -1;
	}
	r->job = j;
	j->next = r->s->jobs;
	r->s->jobs = j;
	MHD_suspend_connection(r->c);
	return 0;
}

void *api__job_arg(const struct api_job *j)
{
	return j->arg;
}

int api__job_resume(struct api_req *r)
{
	return r->job->resume(r);
}

/* Join j (when it had a thread) and take it off s's list. */
static void job_join(struct api_server *s, struct api_job *j)
{
	if (j->started)
		pthread_join(j->thread, NULL);
	for (struct api_job **p = &s->jobs; *p; p = &(*p)->next)
		if (*p == j) {
			*p = j->next;
			break;
		}
}

void api__jobs_poll(struct api_server *s)
{
	for (struct api_job *j = s->jobs, *next; j; j = next) {
		next = j->next;
		if (j->step && !j->started && !atomic_load(&j->ended)) {
			/* its bounded part of this turn; then the thread (or, without
			 * one, the work here) */
			int rc = j->step(j->arg);
			if (rc == 0 && job_thread_start(j) != 0) {
				j->work(j->arg);
				atomic_store(&j->ended, 1);
			} else if (rc < 0) {
				atomic_store(&j->ended, 1);
			}
		}
		if (atomic_load(&j->ended)) {
			job_join(s, j);
			MHD_resume_connection(j->r->c);
		}
	}
}

void api__jobs_stop(struct api_server *s)
{
	while (s->jobs) {
		struct api_job *j = s->jobs;
		if (!j->started)
			atomic_store(&j->ended, 1); /* its steps not done: resume() sees it (the reply is an error) */
		job_join(s, j);
		MHD_resume_connection(j->r->c);
	}
}

void api__job_free(struct api_job *j)
{
	if (!j)
		return; /* a job is only freed joined: a request is not completed while suspended */
	if (j->free_arg)
		j->free_arg(j->arg);
	free(j);
}
