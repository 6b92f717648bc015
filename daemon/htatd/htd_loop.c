/*
 * htd_loop.c -- htatd's event loop and scheduler (docs/design.md §2): queued
 * runs are claimed and handed to the executor (ex.h), each live run is
 * followed through the executor's events (progress, its end with an
 * outcome) and its end recorded in one transaction; cancels, the wall-time
 * limit and a shutdown stop runs through the same interface.  Signals only
 * wake the loop (signalfd).  Nothing here knows how or where a run is
 * executed (no fork, no waitpid, no cluster command), and nothing here
 * keeps state outside the struct htd_state it is given.
 */
#include <errno.h>
#include <inttypes.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/signalfd.h>
#include <time.h>
#include <unistd.h>

#include "api.h"
#include "ex.h"
#include "htd.h"
#include "q.h"
#include "sim.h"

#define PROGRESS_WRITE_S 0.25 /* at most one progress write per run this often */
#define STORAGE_WAIT_S 5      /* after a run could not start on a full disk: no run starts for this long */

static struct htd_live *find_live(struct htd_state *st, int64_t id)
{
	for (int i = 0; i < st->nlive; i++)
		if (st->live[i].id == id)
			return &st->live[i];
	return NULL;
}

/* ------------------------------------------------------------------------ */
/* API hooks                                                                 */
/* ------------------------------------------------------------------------ */

static int hook_check(void *ud, json_t *setup, char **canonical, char hash[17], char *field, size_t fieldlen,
		      char *err)
{
	struct htd_state *st = ud;
	json_t *resolved = NULL; /* a custom activity's version put in */
	if (htd_activity_resolve(st, setup, &resolved, field, fieldlen, err) != 0)
		return -1;
	int rc = htd_models_check(st->models, resolved, canonical, hash, field, fieldlen, err);
	json_decref(resolved);
	return rc;
}

static int hook_activity_check(void *ud, const char *text, size_t len, struct sim_activity_info *info, char *err)
{
	return htd_activity_check(ud, text, len, info, err);
}

static void hook_activity_added(void *ud, const char *name)
{
	htd_activity_frames_start(ud, name);
}

static json_t *hook_options(void *ud)
{
	struct htd_state *st = ud;
	return htd_models_options(st->models);
}

static void hook_queued(void *ud)
{
	struct htd_state *st = ud;
	st->wake_scheduler = 1;
}

static void hook_cancel(void *ud, int64_t id)
{
	struct htd_state *st = ud;
	struct htd_live *l = find_live(st, id);
	if (!l) {
		/* marked running but no run here (it just ended): close it */
		char err[BASE_ERR_LEN];
		if (q_finish_canceled(st->q, id, base_now_ms(), err) != 0)
			base_log_warn("%s: run %" PRId64 ": %s", __func__, id, err);
		return;
	}
	if (l->canceled)
		return;
	l->canceled = 1;
	char e[BASE_ERR_LEN] = "";
	int rc = ex_stop(l->run, st->cfg.cancel_grace_s, e);
	base_log_info("run %" PRId64 ": canceled, stopping %s%s%s", id, ex_run_what(l->run), rc == 0 ? "" : ": ", e);
}

static json_t *hook_frames(void *ud, const char *activity, const char *sex, const double *hbe_com_m, char *field,
			   size_t fieldlen, int *notfound, char *err)
{
	struct htd_state *st = ud;
	for (int i = 0; sim_activity_names[i]; i++)
		if (strcmp(activity, sim_activity_names[i]) == 0)
			return htd_models_frames(st->models, activity, sex, hbe_com_m, field, fieldlen, notfound, err);
	return htd_activity_frames(st, activity, sex, hbe_com_m, field, fieldlen, notfound, err);
}

static char *hook_metrics(void *ud)
{
	struct htd_state *st = ud;
	char *s = base_xmalloc(1024);
	snprintf(s, 1024,
		 "# HELP htat_workers Worker processes running now, and the most allowed.\n"
		 "# TYPE htat_workers gauge\nhtat_workers{kind=\"running\"} %d\nhtat_workers{kind=\"max\"} %d\n"
		 "# HELP htat_workers_spawned_total Workers started since htatd started.\n"
		 "# TYPE htat_workers_spawned_total counter\nhtat_workers_spawned_total %" PRIu64 "\n"
		 "# HELP htat_workers_spawn_failures_total Worker spawns that failed since htatd started.\n"
		 "# TYPE htat_workers_spawn_failures_total counter\nhtat_workers_spawn_failures_total %" PRIu64 "\n",
		 st->nlive, st->cfg.workers, st->spawned, st->spawn_failures);
	return s;
}

static json_t *hook_health(void *ud)
{
	struct htd_state *st = ud;
	return json_pack("{s:i, s:i, s:b}", "running", st->nlive, "max", st->cfg.workers, "draining", st->draining);
}

static int hook_backup(void *ud, char *err)
{
	return htd_backup_begin(ud, err);
}

static json_t *hook_backup_status(void *ud)
{
	return htd_backup_status(ud);
}

static const struct sim_pop_fit *hook_population_fits(void *ud)
{
	struct htd_state *st = ud;
	return htd_models_fits(st->models);
}

void htd_hooks(struct htd_state *st, struct api_hooks *h)
{
	*h = (struct api_hooks){st,	     hook_check,  hook_options, hook_queued,	    hook_cancel,
				hook_metrics, hook_health, hook_frames,	 hook_backup, hook_backup_status,
				hook_population_fits, hook_activity_check, hook_activity_added};
}

/* SIGHUP: read the tokens files again; a bad file keeps the tokens in use. */
static void reload_tokens(struct htd_state *st)
{
	st->reload = 0;
	if (!st->cfg.tokens_file[0] && !st->cfg.token_file[0]) {
		base_log_info("SIGHUP: no tokens_file or token_file to read again");
		return;
	}
	char err[BASE_ERR_LEN] = "";
	char *single = NULL;
	if (st->cfg.token_file[0] && !(single = htd_read_token(st->cfg.token_file, err))) {
		base_log_error("SIGHUP: %s: the tokens in use are kept", err);
		return;
	}
	struct api_quota qd = {st->cfg.max_queued, st->cfg.rate_limit, st->cfg.rate_burst, st->cfg.max_priority};
	struct api_auth *a = api_auth_load(st->cfg.tokens_file, single, &qd, err);
	if (single)
		explicit_bzero(single, strlen(single));
	free(single);
	if (!a) {
		base_log_error("SIGHUP: %s: the tokens in use are kept", err);
		return;
	}
	base_log_info("SIGHUP: %d tokens read again from %s", api_auth_count(a),
		     st->cfg.tokens_file[0] ? st->cfg.tokens_file : st->cfg.token_file);
	api_set_auth(st->api, a);
}

/* ------------------------------------------------------------------------ */
/* Scheduler                                                                 */
/* ------------------------------------------------------------------------ */

/* A run's end could not be written (the disk full or read-only): it is
 * still "running" in the database with no run behind it.  Remember it and
 * queue it again once the database takes writes (retry_unrecorded), as a
 * restart of htatd would (its attempt stays counted); without this it
 * stayed "running" until the next restart. */
static void unrecorded(struct htd_state *st, int64_t id)
{
	st->unrecorded = base_xrealloc(st->unrecorded, (size_t)(st->nunrecorded + 1) * sizeof *st->unrecorded);
	st->unrecorded[st->nunrecorded++] = id;
}

static void retry_unrecorded(struct htd_state *st)
{
	double t = base_mono_s();
	if (st->nunrecorded == 0 || t - st->unrecorded_at < 1.0)
		return;
	st->unrecorded_at = t;
	for (int i = 0; i < st->nunrecorded;) {
		char err[BASE_ERR_LEN] = "";
		int64_t id = st->unrecorded[i];
		int rc = q_requeue(st->q, id, 0, err);
		if (rc == Q_EFULL || rc == Q_EREADONLY) {
			i++; /* still refused: next time */
			continue;
		}
		if (rc == 0)
			base_log_info("run %" PRId64 ": the database takes writes again: queued again", id);
		else
			base_log_warn("run %" PRId64 ": cannot queue it again: %s", id, err);
		st->unrecorded[i] = st->unrecorded[--st->nunrecorded];
		st->wake_scheduler = 1;
		api_changed(st->api);
	}
}

static void fail_run(struct htd_state *st, int64_t id, const char *reason, const char *msg)
{
	char err[BASE_ERR_LEN];
	json_t *e = json_pack("{s:s, s:s}", "reason", reason, "message", msg);
	if (q_finish_failed(st->q, id, base_now_ms(), e, err) != 0) {
		base_log_error("run %" PRId64 ": cannot record its failure: %s", id, err);
		unrecorded(st, id);
	}
	json_decref(e);
}

/* A new entry of the live table for run r. */
static struct htd_live *add_live(struct htd_state *st, int64_t id, const char *dir, struct ex_run *r)
{
	st->live = base_xrealloc(st->live, (size_t)(st->nlive + 1) * sizeof *st->live);
	struct htd_live *l = &st->live[st->nlive++];
	memset(l, 0, sizeof *l);
	l->run = r;
	l->id = id;
	snprintf(l->dir, sizeof l->dir, "%s", dir);
	l->started = base_mono_s();
	l->progress_at = l->started;
	return l;
}

/* Hand one claimed run to the executor; record what it became. */
static void start_run(struct htd_state *st, struct q_claimed *c)
{
	char dir[PATH_MAX], err[BASE_ERR_LEN] = "", e[BASE_ERR_LEN] = "";
	snprintf(dir, sizeof dir, "%s/%" PRId64, st->runs_dir, c->id);
	base_remove_dir(dir); /* a leftover of an earlier attempt */
	struct ex_run *r = NULL;
	/* a custom activity's file goes into the run directory first */
	int rc = htd_activity_stage(st, c->setup, dir, e);
	if (rc != 0) {
		free(c->setup);
		base_log_error("run %" PRId64 ": cannot start: %s", c->id, e);
		fail_run(st, c->id, "activity_missing", e);
		api_changed(st->api);
		return;
	}
	rc = ex_start(st->ex, c->id, dir, c->setup, &r, e);
	free(c->setup);
	if ((rc == -ENOSPC || rc == -EDQUOT) && q_requeue(st->q, c->id, 1, err) == 0) {
		/* the disk is full: no fault of the run's; it waits queued (its
		 * attempt given back) and no run starts for a while (issue 24:
		 * every queued run failed spawn_failed) */
		if (base_mono_s() >= st->storage_wait_until)
			base_log_warn("run %" PRId64 ": cannot start: %s: it waits queued; runs start again in %d s",
			              c->id, e, STORAGE_WAIT_S);
		st->storage_wait_until = base_mono_s() + STORAGE_WAIT_S;
		base_remove_dir(dir);
		api_changed(st->api);
		return;
	}
	if (rc != 0) {
		st->spawn_failures++;
		base_log_error("run %" PRId64 ": cannot start: %s", c->id, e);
		fail_run(st, c->id, "spawn_failed", e);
		api_changed(st->api);
		return;
	}
	st->spawned++;
	add_live(st, c->id, dir, r);
	if (ex_run_pid(r) > 0)
		q_set_pid(st->q, c->id, ex_run_pid(r), err);
	if (ex_run_key(r)[0] && q_set_job(st->q, c->id, ex_run_key(r), err) != 0)
		base_log_error("run %" PRId64 ": cannot record %s: %s", c->id, ex_run_what(r), err);
	base_log_info("run %" PRId64 ": started (attempt %d, %s)", c->id, c->attempt, ex_run_what(r));
	if (q_cancel_requested(st->q, c->id) == 1)
		hook_cancel(st, c->id);
	api_changed(st->api);
}

/* Start queued runs while there is room. */
static void schedule(struct htd_state *st)
{
	st->wake_scheduler = 0;
	while (!st->draining && st->nlive < st->cfg.workers && base_mono_s() >= st->storage_wait_until) {
		struct q_claimed c;
		char err[BASE_ERR_LEN] = "";
		int rc = q_claim(st->q, base_now_ms(), &c, err);
		if (rc < 0) {
			base_log_error("cannot claim a run: %s", err);
			return;
		}
		if (rc == 0)
			return;
		start_run(st, &c);
	}
}

static void write_progress(struct htd_state *st, struct htd_live *l, int force)
{
	double t = base_mono_s();
	if (l->progress == l->progress_sent || (!force && t - l->progress_at < PROGRESS_WRITE_S))
		return;
	char err[BASE_ERR_LEN];
	if (q_progress(st->q, l->id, l->progress, err) != 0) {
		base_log_warn("run %" PRId64 ": progress: %s", l->id, err);
		return;
	}
	l->progress_sent = l->progress;
	l->progress_at = t;
	api_changed(st->api);
}

/* Write the end of live run l as o says, with what the loop knows
 * (canceled, timed out, stopped by the shutdown); the state written and
 * the status of the write. */
static int record_end(struct htd_state *st, struct htd_live *l, struct ex_outcome *o, const char **state, char *err)
{
	double secs = base_mono_s() - l->started;
	if (l->canceled && !o->ok) {
		*state = "canceled";
		base_log_info("run %" PRId64 ": canceled after %.1f s", l->id, secs);
		return q_finish_canceled(st->q, l->id, base_now_ms(), err);
	}
	if ((l->shutdown || o->requeue) && !l->timed_out && !o->ok) {
		*state = "queued";
		if (o->requeue)
			base_log_info("run %" PRId64 ": %s could not finish, queued again", l->id, ex_run_what(l->run));
		else
			base_log_info("run %" PRId64 ": stopped by the shutdown, queued again", l->id);
		return q_requeue(st->q, l->id, 1, err);
	}
	if (o->ok) {
		*state = "done";
		base_log_info("run %" PRId64 ": done in %.1f s", l->id, secs);
		return q_finish_done(st->q, l->id, base_now_ms(), o->summary, o->series, o->files, o->nfiles, err);
	}
	if (l->timed_out) {
		char msg[128];
		snprintf(msg, sizeof msg, "exceeded the wall-time limit of %g s", st->cfg.run_timeout_s);
		json_object_set_new(o->error, "reason", json_string("timeout"));
		json_object_set_new(o->error, "message", json_string(msg));
	}
	*state = "failed";
	const char *m = json_string_value(json_object_get(o->error, "message"));
	base_log_warn("run %" PRId64 ": failed after %.1f s: %s", l->id, secs, m ? m : "?");
	return q_finish_failed(st->q, l->id, base_now_ms(), o->error, err);
}

/* Live entry idx has ended as o says: record it, then drop the entry. */
static void end_run(struct htd_state *st, int idx, struct ex_outcome *o)
{
	struct htd_live *l = &st->live[idx];
	char err[BASE_ERR_LEN] = "";
	const char *state = "?";
	int rc = record_end(st, l, o, &state, err);
	if (rc != 0) {
		base_log_error("run %" PRId64 ": cannot record its end (%s): %s", l->id, state, err);
		unrecorded(st, l->id);
	} else if (strcmp(state, "queued") != 0) {
		api_observe_run(st->api, state, base_mono_s() - l->started);
		htd_envelope_ended(st, l->id);
	}
	ex_outcome_clear(o);
	if (!st->cfg.keep_run_dirs && rc == 0)
		base_remove_dir_bg(l->dir); /* off the loop: a worker may have left 200 MB */
	ex_run_free(l->run);
	st->live[idx] = st->live[--st->nlive];
	api_changed(st->api);
	st->wake_scheduler = 1;
}

/* Everything the executor has to say now. */
static void executor_events(struct htd_state *st)
{
	struct ex_event ev;
	while (ex_poll(st->ex, base_mono_s(), &ev) == 1) {
		int idx = -1;
		for (int i = 0; i < st->nlive && idx < 0; i++)
			if (st->live[i].run == ev.run)
				idx = i;
		if (idx < 0) { /* cannot happen: every handle is in the table */
			base_log_error("run %" PRId64 ": an event for a run htatd does not follow", ex_run_id(ev.run));
			ex_outcome_clear(&ev.out);
			continue;
		}
		st->live[idx].progress = ex_run_progress(ev.run);
		write_progress(st, &st->live[idx], 0);
		if (ev.kind == EX_EV_END)
			end_run(st, idx, &ev.out);
	}
}

/* At start-up: follow the runs an earlier htatd left with an executor's
 * job; queue them again where this executor cannot. */
void htd_reattach(struct htd_state *st)
{
	struct q_job *jobs;
	int n;
	char err[BASE_ERR_LEN] = "";
	if (q_running_jobs(st->q, &jobs, &n, err) != 0) {
		base_log_error("cannot list the runs left with an executor: %s", err);
		return;
	}
	for (int i = 0; i < n; i++) {
		char dir[PATH_MAX], e[BASE_ERR_LEN] = "";
		snprintf(dir, sizeof dir, "%s/%" PRId64, st->runs_dir, jobs[i].id);
		struct ex_run *r = NULL;
		if (ex_reattach(st->ex, jobs[i].id, dir, jobs[i].job_id, &r, e) != 0) {
			base_log_warn("run %" PRId64 ": %s: queued again", jobs[i].id, e);
			q_requeue(st->q, jobs[i].id, 0, err);
			continue;
		}
		add_live(st, jobs[i].id, dir, r);
		base_log_info("run %" PRId64 ": following %s again", jobs[i].id, ex_run_what(r));
		if (jobs[i].cancel)
			hook_cancel(st, jobs[i].id);
	}
	free(jobs);
}

/* Time limits and the end of a drain. */
static void timers(struct htd_state *st)
{
	double t = base_mono_s();
	for (int i = 0; i < st->nlive; i++) {
		struct htd_live *l = &st->live[i];
		write_progress(st, l, 0);
		if (!l->timed_out && !l->canceled && !l->shutdown && t - l->started > st->cfg.run_timeout_s) {
			l->timed_out = 1;
			base_log_warn("run %" PRId64 ": over its wall-time limit of %g s, stopping %s", l->id,
				     st->cfg.run_timeout_s, ex_run_what(l->run));
			ex_stop(l->run, st->cfg.cancel_grace_s, NULL);
		}
		/* a canceled or timed-out run is already being stopped: it keeps
		 * that ending, the drain does not turn it into a requeue; runs
		 * that go on without htatd are left alone */
		if (st->draining && !ex_detached(st->ex) && !l->shutdown && !l->canceled && !l->timed_out &&
		    t >= st->drain_deadline) {
			l->shutdown = 1;
			ex_stop(l->run, st->cfg.cancel_grace_s < 5 ? st->cfg.cancel_grace_s : 5, NULL);
		}
	}
}

static void begin_drain(struct htd_state *st, int sig)
{
	if (st->draining) {
		base_log_info("second signal %d: stopping running runs now", sig);
		st->drain_deadline = base_mono_s();
		return;
	}
	st->draining = 1;
	st->drain_deadline = base_mono_s() + st->cfg.shutdown_grace_s;
	api_set_draining(st->api, 1);
	base_log_info("signal %d: no new runs; %d running may finish within %g s", sig, st->nlive,
		     st->cfg.shutdown_grace_s);
}

/* What came on the signalfd. */
static void read_signals(struct htd_state *st)
{
	struct signalfd_siginfo si;
	while (read(st->sigfd, &si, sizeof si) == (ssize_t)sizeof si) {
		if (si.ssi_signo == SIGCHLD)
			continue; /* the executor reaps (ex_poll) */
		if (si.ssi_signo == SIGHUP) {
			st->reload = 1; /* the loop reads the tokens again */
			continue;
		}
		begin_drain(st, (int)si.ssi_signo);
	}
}

void htd_loop(struct htd_state *st)
{
	st->wake_scheduler = 1;
	struct pollfd *fds = NULL;
	for (;;) {
		if (st->wake_scheduler)
			schedule(st);
		/* runs that go on without htatd: a restarted htatd follows them */
		if (st->draining && (st->nlive == 0 || ex_detached(st->ex)))
			break;
		int n = 2 + st->nlive;
		fds = base_xrealloc(fds, (size_t)n * sizeof *fds);
		fds[0] = (struct pollfd){.fd = st->sigfd, .events = POLLIN};
		fds[1] = (struct pollfd){.fd = api_fd(st->api), .events = POLLIN};
		for (int i = 0; i < st->nlive; i++)
			fds[2 + i] = (struct pollfd){.fd = ex_run_fd(st->live[i].run), .events = POLLIN};
		int timeout = api_timeout_ms(st->api);
		if (st->nlive && (timeout < 0 || timeout > 250))
			timeout = 250; /* progress writes, time limits, the executor's own timers */
		if (timeout < 0 || timeout > 1000)
			timeout = 1000; /* a queued run is never left waiting long */
		if (st->backup.b)
			timeout = 0; /* a backup under way: its next pages after what is ready */
		if (poll(fds, (nfds_t)n, timeout) < 0 && errno != EINTR)
			base_fatal("poll");
		if (fds[0].revents & POLLIN)
			read_signals(st);
		if (st->reload)
			reload_tokens(st);
		executor_events(st);
		api_run(st->api);
		timers(st);
		htd_backup_step(st);
		htd_activity_poll(st);
		retry_unrecorded(st);
		htd_envelope_step(st);
		st->wake_scheduler = 1; /* cheap: one indexed query when there is room */
	}
	free(fds);
}

void htd_state_close(struct htd_state *st)
{
	api_stop(st->api);
	htd_activity_close(st);
	q_close(st->q);
	htd_models_free(st->models);
	for (int i = 0; i < st->nlive; i++)
		ex_run_free(st->live[i].run);
	ex_free(st->ex);
	free(st->live);
	free(st->unrecorded);
	free(st->env_ended);
	q_backup_free(st->backup.b);
	if (st->token)
		explicit_bzero(st->token, strlen(st->token));
	free(st->token);
	if (st->tls_key)
		explicit_bzero(st->tls_key, strlen(st->tls_key));
	free(st->tls_key);
	free(st->tls_cert);
	if (st->lock_fd >= 0)
		close(st->lock_fd);
}
