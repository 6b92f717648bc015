/*
 * api_http.c -- the HTTP server of htatd's API: libmicrohttpd in htatd's
 * own thread (epoll, no internal threads; HTTPS only when a certificate is
 * given), connections and their request deadline (and, with many open,
 * the idle ones that never authenticated cut), the bearer token and its
 * role (401, 403, 429 from api_auth.c's answers; failed authentications
 * logged and slowed per client address), request bodies (ambiguous framing
 * refused) and the dispatch through the route table.  A token is never
 * logged.
 *
 * Handlers live in api_sims.c and api_misc.c, the shape of every reply in
 * api_reply.c; nothing here knows what a simulation is.  This file must not block: a request is answered from
 * what the database holds now.
 */
#include <arpa/inet.h>
#include <errno.h>
#include <inttypes.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <microhttpd.h>
#include <netinet/in.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>

#include <gnutls/gnutls.h>

#include "api_int.h"
#include "base.h"

/* The client's numeric address into buf ("?" when unknown). */
static void client_addr(struct MHD_Connection *c, char *buf, size_t len)
{
	const union MHD_ConnectionInfo *i = MHD_get_connection_info(c, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
	const struct sockaddr *sa = i ? i->client_addr : NULL;
	snprintf(buf, len, "?");
	if (sa && sa->sa_family == AF_INET)
		inet_ntop(AF_INET, &((const struct sockaddr_in *)(const void *)sa)->sin_addr, buf, (socklen_t)len);
	else if (sa && sa->sa_family == AF_INET6)
		inet_ntop(AF_INET6, &((const struct sockaddr_in6 *)(const void *)sa)->sin6_addr, buf, (socklen_t)len);
}

/* Who r is: 0 with r->role, r->who and r->quota; or a reply (401 without
 * a known token, 429 past its rate or past its address's failed
 * authentications) with *rv.  Without tokens every request is an
 * anonymous admin.  Every failed authentication is logged with the
 * client's address; an address that keeps failing is answered 429 without
 * its token being looked at (API_AUTHFAIL_*), and logged once in 10 s. */
static int authenticate(struct api_req *r, int *rv)
{
	struct api_server *s = r->s;
	if (api_auth_count(s->cfg.auth) == 0) {
		r->role = API_ROLE_ADMIN;
		return 0;
	}
	char addr[48];
	client_addr(r->c, addr, sizeof addr);
	double now = base_mono_s();
	struct api_authfail *f = api__authfail_of(s->fails, addr, now, 0);
	int fwait = f ? api__authfail_wait(f) : 0;
	if (fwait > 0) {
		f->refused++;
		if (now - f->logged_at >= 10) {
			base_log_warn("http: %s: %" PRIu64 " failed authentications: %" PRIu64
			              " requests refused with 429 since the last such line",
			              addr, f->n, f->refused);
			f->logged_at = now;
			f->refused = 0;
		}
		r->retry_after = fwait;
		*rv = api_problem(r, 429, NULL, "too many failed authentications from %s: retry in %d s", addr, fwait);
		return -1;
	}
	const char *h = api_header(r, "Authorization");
	struct api_token *t = NULL;
	if (h && strncasecmp(h, "Bearer ", 7) == 0 && h[7])
		t = api__auth_find(s->cfg.auth, h + 7, strlen(h + 7));
	if (!t) {
		f = api__authfail_of(s->fails, addr, now, 1);
		f->level -= 1;
		f->n++;
		base_log_warn("http: %s: %s %.200s: %s (401; %" PRIu64 " failed from this address)", addr, r->method,
		              r->url, h ? "a wrong bearer token" : "no bearer token", f->n);
		*rv = api_problem(r, 401, NULL, "a valid bearer token is required (Authorization: Bearer ...)");
		return -1;
	}
	r->role = api__token_role(t);
	snprintf(r->who, sizeof r->who, "%s", api__token_name(t));
	r->quota = *api__token_quota(t);
	int wait = api__auth_take(t);
	if (wait > 0) {
		r->retry_after = wait;
		*rv = api_problem(r, 429, NULL, "token %s: more than %g requests per second (burst %g): retry in %d s",
				  r->who, r->quota.rate, r->quota.burst, wait);
		return -1;
	}
	return 0;
}

/* 403 unless r's role is at least need. */
static int authorize(struct api_req *r, enum api_role need, int *rv)
{
	if (r->role >= need)
		return 0;
	*rv = api_problem(r, 403, NULL, "token %s has the role %s: %s %.200s needs %s", r->who, api_role_name(r->role),
			  r->method, r->url, api_role_name(need));
	return -1;
}

int api_may_touch(const struct api_req *r, json_t *run)
{
	if (r->role >= API_ROLE_ADMIN)
		return 1;
	const char *by = json_string_value(json_object_get(run, "submitted_by"));
	return r->role >= API_ROLE_SUBMIT && by && strcmp(by, r->who) == 0;
}

static void conn_authed(struct MHD_Connection *c);

static int dispatch(struct api_req *r)
{
	const char *method = strcmp(r->method, "HEAD") == 0 ? "GET" : r->method;
	int rv = 0;
	/* The page's files hold no data (they call the API, which needs the
	 * token), so a browser can load the page that asks for one; /healthz
	 * is for probes. */
	int open_path = strcmp(r->url, "/healthz") == 0 ||
			(strncmp(r->url, "/api/", 5) != 0 && strcmp(r->url, "/api") != 0 && strcmp(r->url, "/metrics") != 0);
	if (!open_path && authenticate(r, &rv) != 0)
		return rv;
	if (!open_path || api_auth_count(r->s->cfg.auth) == 0)
		conn_authed(r->c); /* kept when many connections are open */
	char allow[64] = "";
	int64_t id = 0;
	char name[48] = "";
	int k = api_route_lookup(method, r->url, &id, name, allow, sizeof allow);
	if (k >= 0) {
		r->id = id;
		memcpy(r->name, name, sizeof r->name);
		if (!open_path && authorize(r, api_route_role(k), &rv) != 0)
			return rv;
		return api_route_handler(k)(r);
	}
	if (k == API_ROUTE_METHOD) {
		char detail[160];
		snprintf(detail, sizeof detail, "%.16s is not allowed here (allowed: %s)", r->method, allow);
		return api__problem(r, 405, NULL, allow, detail);
	}
	if (strncmp(r->url, "/api/", 5) == 0 || strcmp(r->url, "/api") == 0)
		return api_problem(r, 404, NULL, "no such resource: %.200s", r->url);
	if (strcmp(method, "GET") != 0)
		return api_problem(r, 405, NULL, "%s is not allowed on static files (allowed: GET)", r->method);
	return api_static_get(r);
}

/* A request must be in (headers and body) within this long of the
 * connection's start or of its previous request's end.  libmicrohttpd's
 * connection timeout only counts idle time, so a client that sends one
 * byte a second was never cut (hostile.sh); htatd cuts it here. */
#define API_REQUEST_DEADLINE_MS 30000

/* Connections at once, and from one address (libmicrohttpd refuses more):
 * two addresses of 256 idle connections each locked everyone out for 30 s
 * (issue 24).  Past API_CONNS_PRESSURE open connections, one that has
 * never carried an authenticated request is cut once idle for
 * API_UNAUTH_IDLE_MS, so that many addresses cannot do it either. */
#define API_MAX_CONNS 512u
#define API_MAX_CONNS_PER_ADDR 64u
#define API_CONNS_PRESSURE 384
#define API_UNAUTH_IDLE_MS 2000

/* How much of a chunked body over API_MAX_BODY is read (and dropped)
 * before the connection is closed instead of answered 413. */
#define API_MAX_DROPPED (4u * 1024 * 1024)

/* One open connection (libmicrohttpd's socket context). */
struct api_conn {
	struct api_conn *next, *prev;
	int fd;           /* the socket, for shutdown() */
	int64_t since_ms; /* start, or end of the previous request */
	int busy;         /* its request is in: being answered */
	int cut;          /* shut down for the deadline */
	int authed;       /* a request of it was authenticated (any request without tokens) */
};

static struct api_conn *conn_of(struct MHD_Connection *c)
{
	const union MHD_ConnectionInfo *i = MHD_get_connection_info(c, MHD_CONNECTION_INFO_SOCKET_CONTEXT);
	return i ? i->socket_context : NULL;
}

/* c carried an authenticated request (struct api_conn's authed). */
static void conn_authed(struct MHD_Connection *c)
{
	struct api_conn *k = conn_of(c);
	if (k)
		k->authed = 1;
}

static void on_connection(void *cls, struct MHD_Connection *c, void **socket_context,
			  enum MHD_ConnectionNotificationCode toe)
{
	struct api_server *s = cls;
	struct api_conn *k = *socket_context;
	if (toe == MHD_CONNECTION_NOTIFY_STARTED) {
		const union MHD_ConnectionInfo *i = MHD_get_connection_info(c, MHD_CONNECTION_INFO_CONNECTION_FD);
		k = base_xcalloc(1, sizeof *k);
		k->fd = i ? i->connect_fd : -1;
		k->since_ms = base_now_ms();
		k->next = s->conns;
		if (s->conns)
			s->conns->prev = k;
		s->conns = k;
		s->nconns++;
		*socket_context = k;
	} else if (toe == MHD_CONNECTION_NOTIFY_CLOSED && k) {
		if (k->prev)
			k->prev->next = k->next;
		else
			s->conns = k->next;
		if (k->next)
			k->next->prev = k->prev;
		s->nconns--;
		free(k);
		*socket_context = NULL;
	}
}

/* Cut the connections whose request is not in by the deadline (no reply
 * can be queued before libmicrohttpd has the request's headers), and with
 * many open the idle ones that never authenticated (one log line). */
static void cut_slow(struct api_server *s)
{
	int64_t now = base_now_ms();
	int pressure = s->nconns > API_CONNS_PRESSURE, idle_cut = 0;
	for (struct api_conn *k = s->conns; k; k = k->next) {
		if (k->busy || k->cut || k->fd < 0)
			continue;
		if (now - k->since_ms > API_REQUEST_DEADLINE_MS) {
			k->cut = 1;
			base_log_warn("http: a request not complete after %d s: connection closed",
			              API_REQUEST_DEADLINE_MS / 1000);
			shutdown(k->fd, SHUT_RDWR);
		} else if (pressure && !k->authed && now - k->since_ms > API_UNAUTH_IDLE_MS) {
			k->cut = 1;
			idle_cut++;
			shutdown(k->fd, SHUT_RDWR);
		}
	}
	if (idle_cut)
		base_log_warn("http: %d connections open: %d idle for %d s without an authenticated request closed",
		              s->nconns, idle_cut, API_UNAUTH_IDLE_MS / 1000);
}

struct framing {
	int content_length;    /* Content-Length headers */
	int transfer_encoding; /* Transfer-Encoding headers */
};

static enum MHD_Result count_framing(void *cls, enum MHD_ValueKind kind, const char *key, const char *value)
{
	(void)kind;
	(void)value;
	struct framing *f = cls;
	if (strcasecmp(key, MHD_HTTP_HEADER_CONTENT_LENGTH) == 0)
		f->content_length++;
	else if (strcasecmp(key, MHD_HTTP_HEADER_TRANSFER_ENCODING) == 0)
		f->transfer_encoding++;
	return MHD_YES;
}

/* Where the body ends must be said once (RFC 9112 6.3): two
 * Content-Length headers, or one with Transfer-Encoding, are what request
 * smuggling behind a proxy is made of.  A detail for 400, or NULL. */
static const char *ambiguous_framing(struct MHD_Connection *c)
{
	struct framing f = {0, 0};
	MHD_get_connection_values(c, MHD_HEADER_KIND, count_framing, &f);
	if (f.content_length > 1)
		return "Content-Length given more than once";
	if (f.content_length && f.transfer_encoding)
		return "Content-Length with Transfer-Encoding";
	if (f.transfer_encoding > 1)
		return "Transfer-Encoding given more than once";
	return NULL;
}

/* The header an ambiguous_framing detail names. */
static const char *framing_field(const char *detail)
{
	return strncmp(detail, "Transfer-Encoding", 17) == 0 ? "Transfer-Encoding" : "Content-Length";
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url, const char *method,
				  const char *version, const char *upload, size_t *upload_size, void **con_cls)
{
	(void)version;
	struct api_server *s = cls;
	struct api_req *r = *con_cls;
	if (!r) {
		r = base_xcalloc(1, sizeof *r);
		r->s = s;
		r->c = c;
		r->method = method;
		r->url = url;
		*con_cls = r;
		const char *amb = ambiguous_framing(c);
		if (amb) {
			/* the body is not read: the connection closes after the 400 */
			struct api_conn *k = conn_of(c);
			if (k)
				k->busy = 1;
			r->close = 1;
			base_log_warn("http: %s %.200s: %s: refused (400), connection closed", method, url, amb);
			return api_problem(r, 400, framing_field(amb), "%s: where the body ends must be said once",
			                   amb) == 0
			           ? MHD_YES
			           : MHD_NO;
		}
		const char *cl = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Content-Length");
		if (cl && strtoull(cl, NULL, 10) > API_MAX_BODY) {
			/* refuse before reading a byte of it */
			struct api_conn *k = conn_of(c);
			if (k)
				k->busy = 1;
			r->too_big = 1;
			return api_problem(r, 413, NULL, "the request body is larger than %u bytes", API_MAX_BODY) == 0
				       ? MHD_YES
				       : MHD_NO;
		}
		return MHD_YES;
	}
	if (*upload_size) {
		if (r->too_big) {
			/* a body without a Content-Length (chunked) over the limit
			 * is read on and dropped, so that its 413 can be sent once
			 * it ends -- but only up to API_MAX_DROPPED: past that the
			 * connection is closed without a reply (libmicrohttpd 0.9.75
			 * cannot queue one before the whole body is in), so that a
			 * 100 MB body is never read to its end (hostile.sh) */
			r->dropped += *upload_size;
			if (r->dropped > API_MAX_DROPPED) {
				base_log_warn("http: %s %.200s: a chunked request body passed %u bytes, connection closed",
					     r->method, r->url, API_MAX_BODY + API_MAX_DROPPED);
				return MHD_NO;
			}
		} else {
			if (r->len + *upload_size > API_MAX_BODY) {
				r->too_big = 1;
				r->dropped = r->len + *upload_size - API_MAX_BODY;
				free(r->body);
				r->body = NULL;
				r->len = r->cap = 0;
			} else {
				if (r->len + *upload_size + 1 > r->cap) {
					r->cap = (r->len + *upload_size + 1) * 2;
					r->body = base_xrealloc(r->body, r->cap);
				}
				memcpy(r->body + r->len, upload, *upload_size);
				r->len += *upload_size;
				r->body[r->len] = '\0';
			}
		}
		*upload_size = 0;
		return MHD_YES;
	}
	struct api_conn *k = conn_of(c);
	if (k)
		k->busy = 1; /* the whole request is in */
	if (r->replied)
		return MHD_YES;
	if (r->job) /* back from its work in a thread: its handler goes on */
		return api__job_resume(r) == 0 ? MHD_YES : MHD_NO;
	return dispatch(r) == 0 ? MHD_YES : MHD_NO;
}

static void on_completed(void *cls, struct MHD_Connection *c, void **con_cls, enum MHD_RequestTerminationCode toe)
{
	(void)cls;
	(void)toe;
	struct api_conn *k = conn_of(c);
	if (k) { /* a next request on this connection has its own deadline */
		k->busy = 0;
		k->since_ms = base_now_ms();
	}
	struct api_req *r = *con_cls;
	if (!r)
		return;
	/* a big body (and the JSON parsed from it) leaves glibc's heap grown:
	 * give the pages back, so that htatd's RSS returns to where it was
	 * (hostile.sh: +20 MB after the huge-array cases without this) */
	int big = r->cap > 65536 || r->too_big;
	api__job_free(r->job);
	free(r->body);
	free(r);
	*con_cls = NULL;
#ifdef __GLIBC__
	if (big)
		malloc_trim(0);
#else
	(void)big;
#endif
}

static void mhd_log(void *cls, const char *fmt, va_list ap)
{
	(void)cls;
	char msg[512];
	vsnprintf(msg, sizeof msg, fmt, ap);
	size_t n = strlen(msg);
	while (n && (msg[n - 1] == '\n' || msg[n - 1] == '\r'))
		msg[--n] = '\0';
	base_log_warn("http: %s", msg);
}

static int hexval(char c)
{
	if (c >= '0' && c <= '9')
		return c - '0';
	if (c >= 'a' && c <= 'f')
		return c - 'a' + 10;
	if (c >= 'A' && c <= 'F')
		return c - 'A' + 10;
	return -1;
}

/* Unescape %HH in the URL path and query (libmicrohttpd's default, but
 * "%00" is left as it is): a decoded NUL would cut the C string that the
 * handlers see, so that "/index.html%00.png" served index.html and
 * "/api/v1/simulations/1%00x" run 1.  Left encoded, such a path is simply
 * not found (404) and such a value malformed (400). */
static size_t unescape(void *cls, struct MHD_Connection *c, char *s)
{
	(void)cls;
	(void)c;
	char *w = s;
	for (const char *p = s; *p; p++) {
		int hi, lo;
		if (p[0] == '%' && (hi = hexval(p[1])) >= 0 && (lo = hexval(p[2])) >= 0 && (hi | lo) != 0) {
			*w++ = (char)(hi * 16 + lo);
			p += 2;
		} else {
			*w++ = *p;
		}
	}
	*w = '\0';
	return (size_t)(w - s);
}

static char *dup_or_null(const char *s)
{
	return s ? base_xstrdup(s) : NULL;
}

int api_tls_check(const char *cert, const char *key, char *err)
{
	gnutls_certificate_credentials_t cred;
	if (gnutls_certificate_allocate_credentials(&cred) != GNUTLS_E_SUCCESS) {
		snprintf(err, BASE_ERR_LEN, "TLS: out of memory");
		return -1;
	}
	gnutls_datum_t c = {(unsigned char *)cert, (unsigned)strlen(cert)};
	gnutls_datum_t k = {(unsigned char *)key, (unsigned)strlen(key)};
	int rc = gnutls_certificate_set_x509_key_mem2(cred, &c, &k, GNUTLS_X509_FMT_PEM, NULL, 0);
	gnutls_certificate_free_credentials(cred);
	if (rc >= 0)
		return 0;
	if (rc == GNUTLS_E_CERTIFICATE_KEY_MISMATCH)
		snprintf(err, BASE_ERR_LEN, "tls_key_file: the private key does not match tls_cert_file's certificate");
	else
		snprintf(err, BASE_ERR_LEN, "tls_cert_file and tls_key_file: not a certificate and its key (%s)",
		         gnutls_strerror(rc));
	return -1;
}

/* Bind and start the server in htatd's thread. */
struct api_server *api_start(const struct api_config *cfg, struct q_db *q, const struct api_hooks *hooks, char *err)
{
	struct api_server *s = base_xcalloc(1, sizeof *s);
	s->q = q;
	s->h = *hooks;
	s->cfg = *cfg;
	s->cfg.addr = dup_or_null(cfg->addr);
	s->cfg.auth = cfg->auth; /* taken over */
	s->cfg.tls_cert = dup_or_null(cfg->tls_cert);
	s->cfg.tls_key = dup_or_null(cfg->tls_key);
	s->cfg.static_dir = dup_or_null(cfg->static_dir);
	s->cfg.vendor_dir = dup_or_null(cfg->vendor_dir);
	s->cfg.version = dup_or_null(cfg->version);
	s->last_keepalive_ms = base_now_ms();

	struct sockaddr_storage ss;
	memset(&ss, 0, sizeof ss);
	unsigned flags = MHD_USE_EPOLL | MHD_ALLOW_SUSPEND_RESUME | MHD_USE_ERROR_LOG;
	struct sockaddr_in *v4 = (struct sockaddr_in *)&ss;
	struct sockaddr_in6 *v6 = (struct sockaddr_in6 *)&ss;
	if (inet_pton(AF_INET, cfg->addr, &v4->sin_addr) == 1) {
		v4->sin_family = AF_INET;
		v4->sin_port = htons((uint16_t)cfg->port);
	} else if (inet_pton(AF_INET6, cfg->addr, &v6->sin6_addr) == 1) {
		v6->sin6_family = AF_INET6;
		v6->sin6_port = htons((uint16_t)cfg->port);
		flags |= MHD_USE_IPv6;
	} else {
		snprintf(err, BASE_ERR_LEN, "listen: '%s' is not a numeric address", cfg->addr);
		api_stop(s);
		return NULL;
	}
	if (cfg->tls_cert && cfg->tls_key)
		flags |= MHD_USE_TLS;
	struct MHD_OptionItem tls[] = {
	    {MHD_OPTION_HTTPS_MEM_CERT, 0, (void *)s->cfg.tls_cert},
	    {MHD_OPTION_HTTPS_MEM_KEY, 0, (void *)s->cfg.tls_key},
	    {MHD_OPTION_HTTPS_PRIORITIES, 0, (void *)API_TLS_PRIORITIES},
	    {MHD_OPTION_END, 0, NULL},
	};
	if (!(flags & MHD_USE_TLS))
		tls[0].option = MHD_OPTION_END;
	s->d = MHD_start_daemon(flags, (uint16_t)cfg->port, NULL, NULL, on_request, s, MHD_OPTION_EXTERNAL_LOGGER,
	                        mhd_log, s, MHD_OPTION_SOCK_ADDR, &ss, MHD_OPTION_NOTIFY_COMPLETED, on_completed, s,
	                        MHD_OPTION_UNESCAPE_CALLBACK, unescape, s, MHD_OPTION_NOTIFY_CONNECTION, on_connection,
	                        s, MHD_OPTION_CONNECTION_LIMIT, API_MAX_CONNS, MHD_OPTION_PER_IP_CONNECTION_LIMIT,
	                        API_MAX_CONNS_PER_ADDR, MHD_OPTION_CONNECTION_TIMEOUT, 30u,
	                        MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)64 * 1024, MHD_OPTION_LISTEN_BACKLOG_SIZE,
	                        256u, MHD_OPTION_ARRAY, tls, MHD_OPTION_END);
	if (!s->d) {
		snprintf(err, BASE_ERR_LEN, "cannot listen on %s:%d: %s", cfg->addr, cfg->port,
			 errno ? strerror(errno) : "libmicrohttpd failed to start");
		api_stop(s);
		return NULL;
	}
	const union MHD_DaemonInfo *bi = MHD_get_daemon_info(s->d, MHD_DAEMON_INFO_BIND_PORT);
	s->port = bi ? bi->port : cfg->port;
	return s;
}

/* Stop the server and free it. */
void api_stop(struct api_server *s)
{
	if (!s)
		return;
	if (s->d) {
		api__jobs_stop(s);
		api__sse_free_all(s);
		MHD_stop_daemon(s->d);
	}
	while (s->conns) { /* MHD_stop_daemon has said "closed" for each; in case not */
		struct api_conn *k = s->conns;
		s->conns = k->next;
		free(k);
	}
	free((char *)s->cfg.addr);
	api_auth_free(s->cfg.auth);
	if (s->cfg.tls_key) /* the private key: not left in freed memory */
		explicit_bzero((char *)s->cfg.tls_key, strlen(s->cfg.tls_key));
	free((char *)s->cfg.tls_cert);
	free((char *)s->cfg.tls_key);
	free((char *)s->cfg.static_dir);
	free((char *)s->cfg.vendor_dir);
	free((char *)s->cfg.version);
	free(s);
}

void api_set_auth(struct api_server *s, struct api_auth *a)
{
	api__auth_carry(a, s->cfg.auth);
	api__sse_revoke(s, s->cfg.auth, a); /* a revoked token hears no more */
	api_auth_free(s->cfg.auth);
	s->cfg.auth = a;
}

int api_port(const struct api_server *s)
{
	return s->port;
}

/* The epoll descriptor of the server, for htatd's poll(). */
int api_fd(const struct api_server *s)
{
	const union MHD_DaemonInfo *i = MHD_get_daemon_info(s->d, MHD_DAEMON_INFO_EPOLL_FD);
	return i ? i->epoll_fd : -1;
}

/* How long htatd may sleep before api_run (ms, -1 = no limit). */
int api_timeout_ms(const struct api_server *s)
{
	MHD_UNSIGNED_LONG_LONG t;
	/* with event streams or many connections: a wake each half second, to
	 * see clients that went and cut idle ones; with an upload's check in a
	 * thread: every 5 ms, to answer it */
	int keep = s->jobs ? 5 : s->nsse || s->nconns > API_CONNS_PRESSURE ? 500 : -1;
	if (MHD_get_timeout(s->d, &t) == MHD_YES) {
		int ms = t > 60000 ? 60000 : (int)t;
		return keep >= 0 && keep < ms ? keep : ms;
	}
	return keep;
}

/* Run libmicrohttpd; wakes of event streams asked for during it (from a
 * handler) are done after it returns, never from inside a callback. */
static void run_mhd(struct api_server *s)
{
	for (int i = 0; i < 4; i++) {
		s->in_run = 1;
		MHD_run(s->d);
		s->in_run = 0;
		if (!s->wake_pending)
			return;
		s->wake_pending = 0;
		api__sse_wake(s);
	}
}

/* Serve whatever is ready, and keep event streams alive. */
void api_run(struct api_server *s)
{
	cut_slow(s);
	if (s->jobs)
		api__jobs_poll(s);
	if (s->nsse)
		api__sse_reap(s);
	if (s->nsse && base_now_ms() - s->last_keepalive_ms >= 15000) {
		s->last_keepalive_ms = base_now_ms();
		api__sse_wake(s);
	}
	run_mhd(s);
}

/* The queue changed: push it to event-stream watchers (at once when
 * called from the daemon's loop, after the current request when called
 * from a handler). */
void api_changed(struct api_server *s)
{
	if (!s->nsse)
		return;
	if (s->in_run) {
		s->wake_pending = 1;
		return;
	}
	api__sse_wake(s);
	run_mhd(s);
}

void api_set_draining(struct api_server *s, int draining)
{
	s->draining = draining;
}

const double api__buckets[API_NBUCKETS] = {0.5, 1, 2, 5, 10, 20, 30, 60, 120, 300, 600, 1800};

/* Count a finished run in the duration histogram of its state. */
void api_observe_run(struct api_server *s, const char *state, double seconds)
{
	int k = strcmp(state, "done") == 0 ? 0 : strcmp(state, "failed") == 0 ? 1 : 2;
	for (int i = 0; i < API_NBUCKETS; i++)
		if (seconds <= api__buckets[i])
			s->dur[k].bucket[i]++;
	s->dur[k].bucket[API_NBUCKETS]++;
	s->dur[k].sum += seconds;
	s->dur[k].n++;
}
