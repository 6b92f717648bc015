/*
 * htd.h -- htatd's glue: configuration, the models, the daemon's one
 * state object and its event loop and scheduler (docs/design.md §2).
 *
 * The global mutable state of htatd is one struct htd_state, owned by
 * htatd.c's main and passed to everything here explicitly; nothing below
 * keeps state of its own.  Runs are executed through the executor
 * interface (ex.h); nothing here knows which executor it is.
 */
#ifndef HTAT_HTD_H
#define HTAT_HTD_H

#include <limits.h>
#include <stddef.h>
#include <stdint.h>
#include <jansson.h>

#include "base.h"
#include "q.h"

#define HTD_VERSION "0.5.0"

/* ------------------------------------------------------------------------ */
/* htd_config.c -- command line and config file                              */
/* ------------------------------------------------------------------------ */

struct htd_config {
	char state_dir[PATH_MAX];   /* --state-dir: htatd.db and runs/ */
	char listen_addr[64];       /* numeric IPv4 or IPv6 address */
	int port;                   /* 0 = pick a free one */
	int workers;                /* at most this many runs at once */
	int max_attempts;           /* claims of a run before a restart fails it */
	double run_timeout_s;       /* wall-time limit of one run */
	uint64_t worker_mem_mb;     /* RLIMIT_AS of a worker, 0 = none */
	int worker_nice;            /* workers run this much nicer than htatd (0-19, default 10) */
	int keep_run_dirs;          /* 1: keep runs/<id> after import */
	char token_file[PATH_MAX];  /* "" = no token; else one admin token named "default" */
	char tokens_file[PATH_MAX]; /* "" = none: lines "name role sha256 [max_queued=N rate=R burst=B max_priority=P]"
	                             */
	int64_t max_queued;         /* per token: most runs queued or running (default 10,000) */
	double rate_limit;          /* per token: requests/s refilled (0 = no limit) */
	double rate_burst;          /* per token: requests at once */
	int max_priority;           /* per read or submit token: the highest priority it may give (default 5) */
	char tls_cert_file[PATH_MAX]; /* PEM certificate (chain): HTTPS only; relative = in $CREDENTIALS_DIRECTORY */
	char tls_key_file[PATH_MAX];  /* PEM private key */
	int allow_plain_http;       /* 1: a non-loopback listener without TLS is allowed (with a warning) */
	char backup_dir[PATH_MAX];  /* POST /api/v1/admin/backup writes here ("" = <state>/backups) */
	double shutdown_grace_s;    /* SIGTERM: how long running runs may finish */
	double cancel_grace_s;      /* TERM -> KILL delay for a canceled or timed-out run */
	char models_dir[PATH_MAX];  /* models/ */
	char static_dir[PATH_MAX];  /* static/ */
	char vendor_dir[PATH_MAX];  /* Chart.js from libjs-chart.js */
	char sim_path[PATH_MAX];    /* the htat-sim executable */
	char port_file[PATH_MAX];   /* --port-file: the bound port is written here */
	enum base_level log_level;
	char executor[16];          /* "local" (fork+exec, the default) or "slurm" */
	char slurm_partition[64];   /* slurm: --partition ("" = default) */
	char slurm_account[64];     /* slurm: --account ("" = none) */
	int slurm_time_min;         /* slurm: --time in minutes (0 = the partition's) */
	int slurm_mem_mb;           /* slurm: --mem per run in MB (0 = the partition's) */
	char slurm_bin_dir[PATH_MAX]; /* slurm: where sbatch & co. are ("" = $PATH) */
	char slurm_sim_path[PATH_MAX]; /* slurm: htat-sim on the nodes ("" = sim_path) */
	char slurm_models_dir[PATH_MAX]; /* slurm: models/ on the nodes ("" = models_dir) */
	int slurm_poll_s;           /* slurm: seconds between polls of the cluster */
};

/* Defaults: listen 127.0.0.1:8080, workers = online CPUs, max_attempts 5,
 * run_timeout_s 3600, worker_mem_mb 2048, shutdown grace 30 s, cancel
 * grace 5 s, models/static dirs compiled in, htat-sim beside htatd. */
void htd_config_defaults(struct htd_config *c, const char *argv0);
/* Read "key = value" lines (# comments) from path into c. 0, or -EINVAL
 * (-errno when the file cannot be read) with err naming the line and the
 * key. */
int htd_config_load(struct htd_config *c, const char *path, char *err);
/* Set one key from its text value: 0, or -EINVAL with err naming the key. */
int htd_config_set(struct htd_config *c, const char *key, const char *value, char *err);
struct ex_config;
/* The executor's settings from c: its kind, the local worker's limits
 * and the slurm_* keys. */
void htd_config_executor(const struct htd_config *c, struct ex_config *out);
/* "ADDR:PORT" or "[v6]:PORT": 0, or -EINVAL with err. */
int htd_parse_listen(const char *s, char *addr, size_t addrlen, int *port, char *err);
/* The token of a token file (one line of at least 16 characters; free()),
 * or NULL with err naming the file (htatd.c). */
char *htd_read_token(const char *path, char *err);
/* 1 when addr is a loopback address (127.0.0.0/8, ::1). */
int htd_addr_is_loopback(const char *addr);

/* ------------------------------------------------------------------------ */
/* htd_loop.c -- the event loop, the scheduler and the live runs             */
/* ------------------------------------------------------------------------ */

struct ex_executor;
struct ex_run;
struct api_server;
struct api_auth;
struct api_hooks;
struct htd_models;
struct htd_frames_job;
struct sim_activity_info;

/* One live run: its executor's handle and what the loop decides about it. */
struct htd_live {
	struct ex_run *run;   /* the executor's handle (ex_run_free) */
	char dir[PATH_MAX];   /* the run's directory */
	int64_t id;           /* its run */
	double started;       /* monotonic s */
	int canceled;         /* someone asked */
	int timed_out;        /* the wall-time limit passed */
	int shutdown;         /* htatd is stopping: requeue, don't fail */
	double progress;      /* newest progress read */
	double progress_sent; /* last written to the database */
	double progress_at;   /* monotonic s of that write */
};

/* The newest online backup (POST /api/v1/admin/backup), htd_backup.c. */
struct htd_backup {
	struct q_backup *b;        /* under way, else NULL */
	char state[12];            /* "none", "running", "done", "failed" */
	char file[64];             /* its name */
	char path[PATH_MAX];       /* where it is written */
	int left, total;           /* pages */
	int64_t started_ms, finished_ms;
	char error[BASE_ERR_LEN];  /* why it failed */
};

/* htatd's state: everything mutable the daemon has, in one place. */
struct htd_state {
	struct htd_config cfg;      /* command line over config file over defaults */
	char *token;                /* the token of token_file, NULL = none */
	struct api_auth *auth;      /* the tokens until the API takes them */
	char *tls_cert, *tls_key;   /* PEM text of the TLS files, NULL = plain HTTP */
	char db_path[PATH_MAX];     /* <state>/htatd.db */
	char runs_dir[PATH_MAX];    /* <state>/runs */
	struct q_db *q;             /* the database */
	struct htd_models *models;  /* presets and subjects for setup checks */
	struct api_server *api;     /* the HTTP server */
	struct ex_executor *ex;     /* runs the runs (local or a cluster) */
	int sigfd;                  /* signalfd: SIGCHLD, SIGTERM, SIGINT, SIGHUP */
	struct htd_live *live;      /* the live runs, nlive of them */
	int nlive;
	int draining;               /* SIGTERM seen: no new claims */
	double drain_deadline;      /* monotonic s when running runs are stopped */
	int wake_scheduler;         /* runs were queued since the last look */
	int64_t *unrecorded;        /* runs whose end the database refused (full, read-only) */
	int nunrecorded;
	double unrecorded_at;       /* monotonic s of the last retry */
	uint64_t spawned, spawn_failures; /* counters for /metrics */
	double storage_wait_until;        /* monotonic s: no run starts before (a run could not, the disk full) */
	int lock_fd;                /* the state directory's lock (htatd.lock), -1 = none */
	int reload;                 /* SIGHUP seen: read the tokens again */
	struct htd_backup backup;   /* the newest online backup */
	struct htd_frames_job *fjobs; /* frames of custom activities being computed (htd_activity.c) */
	int nfjobs;
	int64_t *env_ended;         /* runs ended since the last envelope step (htd_envelope.c) */
	int nenv_ended, cap_env_ended;
};

/* The API's hooks into st (models, cancel, metrics, health). */
void htd_hooks(struct htd_state *st, struct api_hooks *hooks);
/* At start-up: follow the runs an earlier htatd left with the executor
 * (ex_reattach), or queue them again where it cannot. */
void htd_reattach(struct htd_state *st);
/* The event loop: schedule, poll, executor events, HTTP, time limits,
 * until a drain has ended (SIGTERM).  Needs st->q, st->api, st->ex and
 * st->sigfd. */
void htd_loop(struct htd_state *st);
/* Free what st holds (the API, the database, the models, the live runs'
 * handles, the executor); st itself is the caller's. */
void htd_state_close(struct htd_state *st);

/* ------------------------------------------------------------------------ */
/* htd_backup.c -- backups and restores of the database                       */
/* ------------------------------------------------------------------------ */

/* htatd --backup FILE: copy <state>/htatd.db into FILE (a directory gets a
 * file named htatd-<UTC time>.db in it) while another htatd may serve it.
 * An exit status (0, 1). */
int htd_backup_cli(const struct htd_config *c, const char *file);
/* htatd --restore FILE: check FILE, refuse while an htatd holds the state
 * directory's lock, then replace <state>/htatd.db by it.  An exit status
 * (0, 1). */
int htd_restore_cli(const struct htd_config *c, const char *file);
/* The lock of the state directory dir (htatd.lock): 0 and *fd, or an exit
 * status (1) after logging who holds it. */
int htd_lock_state(const char *dir, int *fd);
/* Start an online backup into backup_dir (API hook): 0, -EBUSY, -errno. */
int htd_backup_begin(struct htd_state *st, char *err);
/* Copy the next pages of a backup under way (from the loop). */
void htd_backup_step(struct htd_state *st);
/* The newest backup as JSON (new reference). */
json_t *htd_backup_status(struct htd_state *st);

/* ------------------------------------------------------------------------ */
/* htd_models.c -- what htatd reads from models/                             */
/* ------------------------------------------------------------------------ */

struct htd_models; /* opaque */

/* Load the HBE presets and subjects of models_dir.  NULL with err. */
struct htd_models *htd_models_load(const char *models_dir, char *err);
/* models/population.json's fits, [SIM_FEMALE] and [SIM_MALE]. */
const struct sim_pop_fit *htd_models_fits(struct htd_models *m);
void htd_models_free(struct htd_models *m);
/* Validate one setup object: 0 with *canonical (free()) and hash (16 hex
 * digits + NUL) of the canonical JSON, or -1 with the setup's field (""
 * for the whole object) and a message. */
int htd_models_check(struct htd_models *m, json_t *setup, char **canonical, char hash[17], char *field,
		     size_t fieldlen, char *err);
/* The body of GET /api/v1/options (new reference). */
json_t *htd_models_options(struct htd_models *m);
/* GET /api/v1/activities/{name}/frames: the built-in activity drawn in the
 * sagittal plane for a sex's subject, at 30 frames/s, with the HBE's centre
 * of mass when hbe_com_m is not NULL (new reference), from models/frames/
 * as read at start-up.  NULL with the offending field ("name", "sex") and a
 * message; *notfound = 1 when the activity does not exist, 2 when its
 * frames file is missing or stale (a fault of the installation). */
json_t *htd_models_frames(struct htd_models *m, const char *activity, const char *sex, const double *hbe_com_m,
			  char *field, size_t fieldlen, int *notfound, char *err);
struct sim_frames;
struct sim_frames_info;
struct sim_coord_range;
/* That body from frames f of activity (its name as the route has it). */
json_t *htd_frames_json(const struct sim_frames *f, const struct sim_frames_info *info, const char *activity,
			const double *hbe_com_m);
/* The master coordinates' ranges of motion (models/hyoid.json), *n of them. */
const struct sim_coord_range *htd_models_ranges(struct htd_models *m, int *n);

/* ------------------------------------------------------------------------ */
/* htd_activity.c -- users' own activities: setups, run dirs, frames         */
/* ------------------------------------------------------------------------ */

/* A setup naming "custom:NAME", or a mission whose segments do: NAME must
 * be stored; its version is put into the setup (or segment) as
 * "activity_version" (a given one must be the stored one).  0 with *out
 * (a new reference, a copy), or -1 with the field (activity, or
 * mission.segments[i].activity...) and a message. */
int htd_activity_resolve(struct htd_state *st, json_t *setup, json_t **out, char *field, size_t fieldlen,
			 char *err);
/* Before a run of setup_json (canonical) starts in dir: the file of its
 * custom activity, or of every distinct one of its mission's segments, is
 * written there as NAME.sto (where `htat-sim run --setup setup.json`
 * looks).  0, or -1 with err. */
int htd_activity_stage(struct htd_state *st, const char *setup_json, const char *dir, char *err);
/* Check an uploaded file against the model's ranges (sim_activity_check):
 * 0 with *info, or a SIM_E* code with the line/column message. */
int htd_activity_check(struct htd_state *st, const char *text, size_t len, struct sim_activity_info *info,
		       char *err);
/* Start computing the frames of a stored activity for both sexes (a short
 * `htat-sim frames` child each, through ex_tool), unless done or under way. */
void htd_activity_frames_start(struct htd_state *st, const char *name);
/* GET /api/v1/activities/{name}/frames of a custom activity: the frames
 * when computed; else NULL with *notfound = 1 (no such activity), 3 (being
 * computed: 503 with Retry-After), 2 (their computation failed: 500). */
json_t *htd_activity_frames(struct htd_state *st, const char *name, const char *sex, const double *hbe_com_m,
			    char *field, size_t fieldlen, int *notfound, char *err);
/* From the loop: reap the frames children that have ended and store what
 * they computed. */
void htd_activity_poll(struct htd_state *st);
/* Kill and forget the frames children (htatd exits). */
void htd_activity_close(struct htd_state *st);

/* ------------------------------------------------------------------------ */
/* htd_envelope.c -- the envelope scheduler (issue 22)                       */
/* ------------------------------------------------------------------------ */

/* A run has ended (done, failed or canceled): note it for the next step. */
void htd_envelope_ended(struct htd_state *st, int64_t run_id);
/* Once per turn of the loop: for the noted runs that are an envelope's,
 * queue their cells' next probes (one transaction) and mark envelopes
 * without runs under way done. */
void htd_envelope_step(struct htd_state *st);
/* At start-up: decide every cell of every running envelope again and queue
 * what is missing. */
void htd_envelope_recover(struct htd_state *st);

#endif
