/*
 * api_misc.c -- the small resources of API v1: options, /healthz,
 * /metrics (Prometheus text), the server-sent event stream of queue
 * changes, the static files of the page and Chart.js from Debian.
 *
 * Event streams are parked (suspended) while there is nothing to send and
 * woken by api_changed(); a token holds at most API_SSE_PER_TOKEN of them,
 * and a stream ends at once when its client hangs up (api__sse_reap) or
 * its token is revoked (api__sse_revoke).  Nothing here blocks or touches
 * a worker.
 */
#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <inttypes.h>
#include <math.h>
#include <microhttpd.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api_int.h"
#include "base.h"

/* GET /api/v1/options */
int api_options_get(struct api_req *r)
{
	int rv = 0;
	if (api_query_only(r, (const char *const[]){NULL}, &rv) != 0)
		return rv;
	return api_reply_json(r, 200, r->s->h.options(r->s->h.ud), NULL);
}

static json_t *counts_json(const int64_t c[Q_NSTATES])
{
	json_t *o = json_object();
	for (int i = 0; i < Q_NSTATES; i++)
		json_object_set_new(o, q_state_name((enum q_state)i), json_integer(c[i]));
	return o;
}

/* GET /api/v1/activities/{name}/frames?sex=female|male[&hbe_com_m=x,y,z] */
int api_frames_get(struct api_req *r)
{
	int rv = 0;
	static const char *const allowed[] = {"sex", "hbe_com_m", NULL};
	if (api_query_only(r, allowed, &rv) != 0)
		return rv;
	const char *sex = api_query(r, "sex"), *com = api_query(r, "hbe_com_m");
	if (!sex)
		return api_problem(r, 400, "sex", "sex: give sex=female or sex=male");
	double c[3];
	if (com) {
		char *end;
		const char *p = com;
		for (int i = 0; i < 3; i++) {
			errno = 0;
			c[i] = strtod(p, &end);
			if (errno || end == p || !isfinite(c[i]) || fabs(c[i]) > 0.5 || (i < 2 ? *end != ',' : *end != '\0'))
				return api_problem(r, 400, "hbe_com_m",
						   "hbe_com_m: three numbers x,y,z in metres within +-0.5 m of the head's "
						   "centre of mass");
			p = end + 1;
		}
	}
	char field[64] = "", err[BASE_ERR_LEN] = "";
	int notfound = 0;
	json_t *j = r->s->h.frames ? r->s->h.frames(r->s->h.ud, r->name, sex, com ? c : NULL, field, sizeof field,
						    &notfound, err)
				   : NULL;
	if (!j && notfound == 3)
		r->retry_after = 1; /* an uploaded activity's frames are being computed */
	if (!j)
		return api_problem(r, notfound == 1 ? 404 : notfound == 2 ? 500 : notfound == 3 ? 503 : 400, field,
				   "%s", *err ? err : "no frames");
	return api_reply_json(r, 200, j, NULL);
}

/* GET /healthz: liveness, queue counts and version (no token needed). */
int api_healthz_get(struct api_req *r)
{
	int64_t c[Q_NSTATES];
	char err[BASE_ERR_LEN] = "";
	int rc = q_counts(r->s->q, 0, c, err);
	if (rc != 0) {
		base_log_error("%s: %s", __func__, err);
		return api_problem(r, 503, NULL, "the database cannot be read: %s", q_strerror(rc));
	}
	json_t *h = json_pack("{s:s, s:s, s:o}", "status", r->s->draining ? "draining" : "ok", "version",
			      r->s->cfg.version ? r->s->cfg.version : "", "queue", counts_json(c));
	if (r->s->h.health)
		json_object_set_new(h, "workers", r->s->h.health(r->s->h.ud));
	return api_reply_json(r, r->s->draining ? 503 : 200, h, NULL);
}

struct text {
	char *p;
	size_t len, cap;
};

static void addf(struct text *t, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void addf(struct text *t, const char *fmt, ...)
{
	for (;;) {
		va_list ap;
		va_start(ap, fmt);
		int n = vsnprintf(t->p + t->len, t->cap - t->len, fmt, ap);
		va_end(ap);
		if (n >= 0 && (size_t)n < t->cap - t->len) {
			t->len += (size_t)n;
			return;
		}
		t->cap = t->cap * 2 + (size_t)(n > 0 ? n : 0) + 256;
		t->p = base_xrealloc(t->p, t->cap);
	}
}

/* GET /metrics: runs by state, run durations, HTTP replies by status. */
int api_metrics_get(struct api_req *r)
{
	int64_t c[Q_NSTATES];
	char err[BASE_ERR_LEN] = "";
	int rc = q_counts(r->s->q, 0, c, err);
	if (rc != 0)
		return api_q_error(r, rc, err);
	struct text t = {base_xmalloc(4096), 0, 4096};
	t.p[0] = '\0';
	addf(&t, "# HELP htat_runs Runs in the queue by state.\n# TYPE htat_runs gauge\n");
	for (int i = 0; i < Q_NSTATES; i++)
		addf(&t, "htat_runs{state=\"%s\"} %" PRId64 "\n", q_state_name((enum q_state)i), c[i]);
	addf(&t, "# HELP htat_run_duration_seconds Wall time of finished runs since htatd started.\n"
		 "# TYPE htat_run_duration_seconds histogram\n");
	static const char *const names[3] = {"done", "failed", "canceled"};
	for (int k = 0; k < 3; k++) {
		for (int i = 0; i < API_NBUCKETS; i++)
			addf(&t, "htat_run_duration_seconds_bucket{state=\"%s\",le=\"%g\"} %" PRIu64 "\n", names[k],
			     api__buckets[i], r->s->dur[k].bucket[i]);
		addf(&t, "htat_run_duration_seconds_bucket{state=\"%s\",le=\"+Inf\"} %" PRIu64 "\n", names[k],
		     r->s->dur[k].bucket[API_NBUCKETS]);
		addf(&t, "htat_run_duration_seconds_sum{state=\"%s\"} %.6f\n", names[k], r->s->dur[k].sum);
		addf(&t, "htat_run_duration_seconds_count{state=\"%s\"} %" PRIu64 "\n", names[k], r->s->dur[k].n);
	}
	addf(&t, "# HELP htat_http_requests_total HTTP replies by status code since htatd started.\n"
		 "# TYPE htat_http_requests_total counter\n");
	/* this reply is counted before it is built, so it shows itself */
	r->s->http_count[200]++;
	for (int code = 100; code < 600; code++)
		if (r->s->http_count[code])
			addf(&t, "htat_http_requests_total{code=\"%d\"} %" PRIu64 "\n", code, r->s->http_count[code]);
	r->s->http_count[200]--;
	addf(&t, "# HELP htat_event_streams Open event streams.\n# TYPE htat_event_streams gauge\n"
		 "htat_event_streams %d\n",
	     r->s->nsse);
	if (r->s->h.metrics) {
		char *extra = r->s->h.metrics(r->s->h.ud);
		if (extra) {
			addf(&t, "%s", extra);
			free(extra);
		}
	}
	return api_reply_bytes(r, 200, "text/plain; version=0.0.4; charset=utf-8", t.p, t.len, NULL);
}

/* ------------------------------------------------------------------------ */
/* Server-sent events                                                        */
/* ------------------------------------------------------------------------ */

struct api_sse {
	struct api_sse *next;
	struct api_server *s;
	struct MHD_Connection *c;
	int64_t last_seq; /* the newest change sent */
	char *buf;        /* formatted, not yet sent */
	size_t len, off, cap;
	int suspended;    /* parked: nothing to send */
	int keepalive;    /* send a comment line if nothing else */
	int closing;      /* end the stream: htatd stops, its client went, its token was revoked */
	int fd;           /* the connection's socket, to see the client hang up */
	char who[Q_NAME_LEN]; /* its token's name, "" without tokens */
};

static void sse_add(struct api_sse *e, const char *text)
{
	size_t n = strlen(text);
	if (e->len + n + 1 > e->cap) {
		e->cap = (e->len + n + 1) * 2;
		e->buf = base_xrealloc(e->buf, e->cap);
	}
	memcpy(e->buf + e->len, text, n + 1);
	e->len += n;
}

/* Format the changes after last_seq into e's buffer: 1 if anything. */
static int sse_fill(struct api_sse *e)
{
	json_t *events = NULL;
	int64_t oldest = 0;
	char err[BASE_ERR_LEN];
	if (q_events_since(e->s->q, e->last_seq, 200, &events, &oldest, err) != 0) {
		base_log_warn("%s: %s", __func__, err);
		return 0;
	}
	e->len = e->off = 0;
	if (e->last_seq > 0 && oldest > e->last_seq + 1) {
		/* some changes were pruned: the client must reload its lists */
		char line[128];
		snprintf(line, sizeof line, "id: %" PRId64 "\nevent: reset\ndata: {\"oldest\": %" PRId64 "}\n\n",
			 oldest - 1, oldest);
		sse_add(e, line);
	}
	size_t i;
	json_t *ev;
	json_array_foreach(events, i, ev)
	{
		char *data = json_dumps(ev, JSON_COMPACT | JSON_REAL_PRECISION(6));
		int64_t seq = json_integer_value(json_object_get(ev, "seq"));
		char head[64];
		snprintf(head, sizeof head, "id: %" PRId64 "\nevent: run\ndata: ", seq);
		sse_add(e, head);
		sse_add(e, data);
		sse_add(e, "\n\n");
		free(data);
		e->last_seq = seq;
	}
	json_decref(events);
	if (e->len == 0 && e->keepalive)
		sse_add(e, ": keepalive\n\n");
	e->keepalive = 0;
	return e->len > 0;
}

static ssize_t sse_read(void *cls, uint64_t pos, char *buf, size_t max)
{
	(void)pos;
	struct api_sse *e = cls;
	if (e->closing)
		return MHD_CONTENT_READER_END_OF_STREAM;
	if (e->off >= e->len && !sse_fill(e)) {
		/* nothing to say: park until api_changed or the keep-alive */
		e->suspended = 1;
		MHD_suspend_connection(e->c);
		return 0;
	}
	size_t n = e->len - e->off < max ? e->len - e->off : max;
	memcpy(buf, e->buf + e->off, n);
	e->off += n;
	return (ssize_t)n;
}

static void sse_free(void *cls)
{
	struct api_sse *e = cls;
	struct api_server *s = e->s;
	for (struct api_sse **p = &s->sse; *p; p = &(*p)->next)
		if (*p == e) {
			*p = e->next;
			s->nsse--;
			break;
		}
	free(e->buf);
	free(e);
}

/* Wake every parked stream (new changes, or time for a keep-alive). */
void api__sse_wake(struct api_server *s)
{
	int keep = base_now_ms() - s->last_keepalive_ms < 50; /* called from the keep-alive timer */
	for (struct api_sse *e = s->sse; e; e = e->next) {
		if (keep)
			e->keepalive = 1;
		if (e->suspended) {
			e->suspended = 0;
			MHD_resume_connection(e->c);
		}
	}
}

/* Mark e to end and let libmicrohttpd run it to its end. */
static void sse_end(struct api_sse *e)
{
	e->closing = 1;
	if (e->suspended) {
		e->suspended = 0;
		MHD_resume_connection(e->c);
	}
}

void api__sse_revoke(struct api_server *s, const struct api_auth *from, const struct api_auth *to)
{
	for (struct api_sse *e = s->sse; e; e = e->next)
		if (e->who[0] && !e->closing && !api__auth_kept(from, to, e->who)) {
			base_log_info("events: token %s was revoked: its event stream ends", e->who);
			sse_end(e);
		}
}

void api__sse_reap(struct api_server *s)
{
	struct pollfd p[API_MAX_SSE];
	struct api_sse *of[API_MAX_SSE];
	nfds_t n = 0;
	for (struct api_sse *e = s->sse; e && n < API_MAX_SSE; e = e->next)
		if (e->suspended && !e->closing && e->fd >= 0) {
			p[n] = (struct pollfd){.fd = e->fd, .events = POLLIN | POLLRDHUP};
			of[n++] = e;
		}
	if (n == 0 || poll(p, n, 0) <= 0)
		return;
	for (nfds_t i = 0; i < n; i++) {
		char c;
		/* a hang-up, or an end of stream behind what it sent (nothing is read) */
		if ((p[i].revents & (POLLRDHUP | POLLHUP | POLLERR)) ||
		    ((p[i].revents & POLLIN) && recv(p[i].fd, &c, 1, MSG_PEEK | MSG_DONTWAIT) == 0))
			sse_end(of[i]);
	}
}

/* End every stream: libmicrohttpd must not stop with parked connections. */
void api__sse_free_all(struct api_server *s)
{
	for (struct api_sse *e = s->sse; e; e = e->next) {
		e->closing = 1;
		if (e->suspended) {
			e->suspended = 0;
			MHD_resume_connection(e->c);
		}
	}
	for (int i = 0; i < 3 && s->sse; i++)
		MHD_run(s->d);
}

/* GET /api/v1/events: text/event-stream of run changes, each "id: SEQ",
 * "event: run", "data: {seq, id, state, progress, kind}"; Last-Event-ID
 * (or ?since=SEQ) resumes after that change, otherwise the stream starts
 * with what changes from now on. */
int api_events_get(struct api_req *r)
{
	int rv = 0;
	static const char *const allowed[] = {"since", NULL};
	if (api_query_only(r, allowed, &rv) != 0)
		return rv;
	if (r->s->nsse >= API_MAX_SSE)
		return api_problem(r, 503, NULL, "too many event streams are open (%d); poll the list instead",
				   API_MAX_SSE);
	/* one token's share of the slots, so that it cannot hold them all */
	int mine = 0;
	for (struct api_sse *o = r->s->sse; o; o = o->next)
		mine += r->who[0] && !o->closing && strcmp(o->who, r->who) == 0;
	if (r->who[0] && mine >= API_SSE_PER_TOKEN) {
		r->retry_after = 15;
		return api_problem(
		    r, 429, NULL,
		    "token %s has %d event streams open, its share of the %d: close one, or poll the list", r->who,
		    mine, API_MAX_SSE);
	}
	const char *last = api_header(r, "Last-Event-ID");
	if (!last)
		last = api_query(r, "since");
	int64_t seq = q_change_seq(r->s->q);
	if (last) {
		char *end;
		errno = 0;
		long long v = strtoll(last, &end, 10);
		if (errno || end == last || *end || v < 0)
			return api_problem(r, 400, "Last-Event-ID", "Last-Event-ID: must be the id of an event");
		seq = v;
	}
	struct api_sse *e = base_xcalloc(1, sizeof *e);
	e->s = r->s;
	e->c = r->c;
	e->last_seq = seq;
	snprintf(e->who, sizeof e->who, "%s", r->who);
	const union MHD_ConnectionInfo *ci = MHD_get_connection_info(r->c, MHD_CONNECTION_INFO_CONNECTION_FD);
	e->fd = ci ? ci->connect_fd : -1;
	char hello[96];
	snprintf(hello, sizeof hello, "retry: 3000\nevent: hello\ndata: {\"seq\": %" PRId64 "}\n\n",
		 q_change_seq(r->s->q));
	sse_add(e, hello);
	struct MHD_Response *resp = MHD_create_response_from_callback(MHD_SIZE_UNKNOWN, 4096, sse_read, e, sse_free);
	if (!resp) {
		free(e->buf);
		free(e);
		return -1;
	}
	e->next = r->s->sse;
	r->s->sse = e;
	r->s->nsse++;
	MHD_add_response_header(resp, "Content-Type", "text/event-stream");
	MHD_add_response_header(resp, "Cache-Control", "no-store");
	MHD_add_response_header(resp, "X-Accel-Buffering", "no");
	r->s->http_count[200]++;
	r->replied = 1;
	enum MHD_Result ok = MHD_queue_response(r->c, 200, resp);
	MHD_destroy_response(resp);
	return ok == MHD_YES ? 0 : -1;
}

/* ------------------------------------------------------------------------ */
/* Files                                                                     */
/* ------------------------------------------------------------------------ */

static int send_file(struct api_req *r, const char *path, const char *type)
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	struct stat st;
	if (fd < 0 || fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
		if (fd >= 0)
			close(fd);
		return api_problem(r, 404, NULL, "no such file: %.200s", r->url);
	}
	char etag[64];
	snprintf(etag, sizeof etag, "\"f%llx-%llx\"", (unsigned long long)st.st_mtime,
		 (unsigned long long)st.st_size);
	int rv = 0;
	if (api_not_modified(r, etag, &rv)) {
		close(fd);
		return rv;
	}
	struct MHD_Response *resp = MHD_create_response_from_fd((uint64_t)st.st_size, fd);
	if (!resp) {
		close(fd);
		return -1;
	}
	MHD_add_response_header(resp, "Content-Type", type);
	MHD_add_response_header(resp, "ETag", etag);
	MHD_add_response_header(resp, "Cache-Control", "no-cache");
	MHD_add_response_header(resp, "X-Content-Type-Options", "nosniff");
	r->s->http_count[200]++;
	r->replied = 1;
	enum MHD_Result ok = MHD_queue_response(r->c, 200, resp);
	MHD_destroy_response(resp);
	return ok == MHD_YES ? 0 : -1;
}

/* GET /<path>: a file of static/ ("/" is its index.html). */
int api_static_get(struct api_req *r)
{
	if (!r->s->cfg.static_dir)
		return api_problem(r, 404, NULL, "no static files are served");
	char *path = NULL;
	const char *type = NULL;
	int rc = api_static_resolve(r->s->cfg.static_dir, r->url, &path, &type);
	if (rc == -EACCES)
		return api_problem(r, 404, NULL, "no such file: %.200s", r->url);
	if (rc != 0)
		return api_problem(r, 404, NULL, "no such file: %.200s", r->url);
	rc = send_file(r, path, type);
	free(path);
	return rc;
}

/* GET /static/vendor/chart.js: Chart.js of Debian's libjs-chart.js. */
int api_vendor_get(struct api_req *r)
{
	char path[PATH_MAX];
	snprintf(path, sizeof path, "%s/chart.js", r->s->cfg.vendor_dir ? r->s->cfg.vendor_dir : "");
	return send_file(r, path, "text/javascript; charset=utf-8");
}
