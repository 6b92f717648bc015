/*
 * api.h -- HTAT's HTTP/JSON API, version 1 (docs/design.md §5), on libmicrohttpd.
 *
 * The server runs in htatd's thread: api_fd() is an epoll descriptor for
 * the daemon's poll loop and api_run() does the work that is ready, so every
 * handler shares htatd's one database connection.  The API reads and writes
 * the queue through q.h; what only the daemon knows (setup checks, the
 * options, the workers) it reaches through struct api_hooks.
 */
#ifndef HTAT_API_H
#define HTAT_API_H

#include <stddef.h>
#include <stdint.h>
#include <jansson.h>

#include "q.h"

struct sim_pop_fit;
struct sim_activity_info;

struct api_hooks {
	void *ud; /* passed to every hook */
	/* Check one setup: 0 with *canonical (free()) and the hash of it, or
	 * -1 with the setup's offending field and a message. */
	int (*check)(void *ud, json_t *setup, char **canonical, char hash[17], char *field, size_t fieldlen,
		     char *err);
	/* The body of GET /api/v1/options (new reference). */
	json_t *(*options)(void *ud);
	/* Runs were queued: the scheduler may start some. */
	void (*queued)(void *ud);
	/* A cancel was asked for a running run: signal its worker. */
	void (*cancel)(void *ud, int64_t id);
	/* Extra lines for GET /metrics (Prometheus text, malloc'd) and the
	 * "workers" object of /healthz; may be NULL. */
	char *(*metrics)(void *ud);
	json_t *(*health)(void *ud);
	/* The activity drawn in the sagittal plane (GET
	 * /api/v1/activities/{name}/frames): new reference, or NULL with the
	 * field and a message (*notfound = 1: no such activity, 404; 2: the
	 * server's models lack its frames, 500; 3: an uploaded activity's
	 * frames are being computed, 503 with Retry-After; else 400). */
	json_t *(*frames)(void *ud, const char *activity, const char *sex, const double *hbe_com_m, char *field,
			  size_t fieldlen, int *notfound, char *err);
	/* POST /api/v1/admin/backup: start an online backup of the database
	 * (stepped by the daemon's loop): 0, -EBUSY while one runs, or
	 * -errno with err.  May be NULL (404). */
	int (*backup)(void *ud, char *err);
	/* The state of the newest backup (new reference): {"state": "none" |
	 * "running" | "done" | "failed", "file", "path", "pages_total",
	 * "pages_left", "started_at_ms", "finished_at_ms", "error"}. */
	json_t *(*backup_status)(void *ud);
	/* The ANSUR II fit of each sex (models/population.json) that
	 * populations are sampled from: fits[SIM_FEMALE], fits[SIM_MALE]. */
	const struct sim_pop_fit *(*population_fits)(void *ud);
	/* Check an uploaded activity file (POST /api/v1/activities): 0 with
	 * *info, or a SIM_E* code with a message naming the line and column. */
	int (*activity_check)(void *ud, const char *text, size_t len, struct sim_activity_info *info, char *err);
	/* An activity was stored: its frames may be computed. */
	void (*activity_added)(void *ud, const char *name);
};

/* ------------------------------------------------------------------------ */
/* api_auth.c -- tokens, roles and quotas                                    */
/* ------------------------------------------------------------------------ */

/* What a token may do: read GETs everything; submit also creates runs and
 * cancels and retries its own; admin does everything (delete, others'
 * runs, backups).  Ordered: a higher role may do what a lower one may. */
enum api_role { API_ROLE_NONE = 0, API_ROLE_READ, API_ROLE_SUBMIT, API_ROLE_ADMIN };

/* The highest priority of a run ("priority" 0 to 9, higher runs first). */
#define API_MAX_PRIORITY 9

/* A token's quotas (the defaults come from the config). */
struct api_quota {
	int64_t max_queued; /* most runs queued or running at once */
	double rate;        /* requests per second (token bucket refill); 0 = no limit */
	double burst;       /* requests in the bucket when full */
	int max_priority;   /* the highest "priority" its submissions may give (0 to 9) */
};

struct api_auth; /* opaque: the tokens (api_auth.c) */

/* "read", "submit", "admin" ("none" otherwise); static. */
const char *api_role_name(enum api_role r);
/* The tokens of the tokens file (lines "name role sha256-hex [max_queued=N]
 * [rate=R] [burst=B] [max_priority=P]", # comments; NULL or "" = no file)
 * plus single (a token itself, NULL = none) as an admin named "default",
 * the quotas not given on a line from defaults (an admin's max_priority
 * from none: 9).  A new table (api_auth_free), or NULL
 * with err naming the file and the line. */
struct api_auth *api_auth_load(const char *tokens_file, const char *single, const struct api_quota *defaults,
			       char *err);
void api_auth_free(struct api_auth *a);
/* How many tokens a holds (0 for NULL). */
int api_auth_count(const struct api_auth *a);

struct api_config {
	const char *addr;       /* numeric address to listen on */
	int port;               /* 0 = any free port */
	struct api_auth *auth;  /* the tokens (taken over); NULL = none: every request is an anonymous admin */
	const char *tls_cert;   /* PEM certificate chain: serve HTTPS only; NULL = plain HTTP */
	const char *tls_key;    /* PEM private key of tls_cert */
	const char *static_dir; /* static/ */
	const char *vendor_dir; /* directory of chart.js (libjs-chart.js) */
	const char *version;    /* htatd's version for /healthz */
	int max_attempts;       /* given to new runs */
};

struct api_server; /* opaque: api_http.c */

/* The TLS versions and suites htatd serves (a GnuTLS priority string):
 * TLS 1.2 and 1.3 only, key exchanges with forward secrecy only (no static
 * RSA), no CBC with SHA-1. */
#define API_TLS_PRIORITIES "SECURE:-VERS-ALL:+VERS-TLS1.3:+VERS-TLS1.2:-RSA:-SHA1:-AES-128-CBC:-AES-256-CBC"

/* 0 when the PEM certificate chain cert and private key key make a
 * credential GnuTLS can serve (the key is the certificate's), else -1 with
 * err saying why ("the private key does not match the certificate"). */
int api_tls_check(const char *cert, const char *key, char *err);

/* Bind and start serving.  NULL with err on failure (address in use, ...). */
struct api_server *api_start(const struct api_config *cfg, struct q_db *q, const struct api_hooks *hooks,
			     char *err);
/* Replace the tokens (taken over; the old table is freed, the request
 * buckets of names that stay are kept): a SIGHUP's reload. */
void api_set_auth(struct api_server *s, struct api_auth *a);

/* Stop serving and free; NULL is a no-op. */
void api_stop(struct api_server *s);
/* The port bound (the one chosen when cfg->port was 0). */
int api_port(const struct api_server *s);
/* The descriptor to poll for input, and how long the loop may sleep
 * before api_run must be called anyway (-1 = no limit). */
int api_fd(const struct api_server *s);
int api_timeout_ms(const struct api_server *s);
/* Serve what is ready (never blocks). */
void api_run(struct api_server *s);
/* Something in the queue changed: wake event-stream watchers. */
void api_changed(struct api_server *s);
/* Draining (htatd is stopping): submissions get 503. */
void api_set_draining(struct api_server *s, int draining);
/* A run finished after seconds (for the /metrics histogram). */
void api_observe_run(struct api_server *s, const char *state, double seconds);

#endif
