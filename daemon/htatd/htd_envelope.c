/*
 * htd_envelope.c -- htatd's envelope scheduler (issue 22): when a run of
 * an envelope ends, its (person, CoM) cell's next probes are queued as
 * ordinary runs of the envelope's batch.
 *
 * Off the loop's hot path: end_run only notes the ended run's id
 * (htd_envelope_ended, an append); once per turn of the loop
 * htd_envelope_step looks the noted runs up (one indexed lookup each, so a
 * run of no envelope costs that and nothing more), decides each touched
 * cell from its runs (core/envelope.c, the decision POST /envelopes made
 * for the first round) and queues the next round of every touched cell in
 * one transaction.  An envelope none of whose runs is queued or running is
 * marked done.  At start-up htd_envelope_recover decides every cell of
 * every running envelope again, so a run whose end was recorded just before
 * a crash does not leave its cell waiting.  The setups are checked as the
 * API checks them (htd_models_check) before they are queued.
 */
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api.h"
#include "envelope.h"
#include "htd.h"
#include "q.h"
#include "sim.h"

void htd_envelope_ended(struct htd_state *st, int64_t run_id)
{
	if (st->nenv_ended == st->cap_env_ended) {
		st->cap_env_ended = st->cap_env_ended ? 2 * st->cap_env_ended : 16;
		st->env_ended = base_xrealloc(st->env_ended, (size_t)st->cap_env_ended * sizeof *st->env_ended);
	}
	st->env_ended[st->nenv_ended++] = run_id;
}

/* One envelope met in a step: its spec and search, what is queued for it. */
struct env_work {
	int64_t id, batch;
	json_t *spec; /* q_envelope_get's object (its "spec" inside) */
	struct sim_env_search s;
	const char *metric;
	int queued;
};

/* The runs a step queues, with their cells. */
struct env_batch {
	struct q_new *nw;
	struct q_env_run *er;
	int64_t *env; /* each run's envelope index into the works */
	int n, cap;
};

static void batch_add(struct env_batch *b, const struct q_new *nw, const struct q_env_run *er, int64_t env)
{
	if (b->n == b->cap) {
		b->cap = b->cap ? 2 * b->cap : 16;
		b->nw = base_xrealloc(b->nw, (size_t)b->cap * sizeof *b->nw);
		b->er = base_xrealloc(b->er, (size_t)b->cap * sizeof *b->er);
		b->env = base_xrealloc(b->env, (size_t)b->cap * sizeof *b->env);
	}
	b->nw[b->n] = *nw;
	b->er[b->n] = *er;
	b->env[b->n] = env;
	b->n++;
}

static void batch_free(struct env_batch *b)
{
	for (int i = 0; i < b->n; i++) {
		free((char *)b->nw[i].setup);
		free((char *)b->nw[i].setup_hash);
		free((char *)b->nw[i].label);
	}
	free(b->nw);
	free(b->er);
	free(b->env);
}

static struct env_work *work_of(struct htd_state *st, struct env_work **w, int *nw, int64_t id)
{
	for (int i = 0; i < *nw; i++)
		if ((*w)[i].id == id)
			return &(*w)[i];
	json_t *env = NULL;
	char err[BASE_ERR_LEN] = "";
	if (q_envelope_get(st->q, id, &env, err) != 0) {
		base_log_error("envelope %" PRId64 ": %s", id, err);
		return NULL;
	}
	*w = base_xrealloc(*w, (size_t)(*nw + 1) * sizeof **w);
	struct env_work *e = &(*w)[(*nw)++];
	memset(e, 0, sizeof *e);
	e->id = id;
	e->spec = env;
	json_t *b = json_object_get(env, "batch_id");
	e->batch = json_is_integer(b) ? json_integer_value(b) : 0;
	if (e->batch == 0 || sim_envelope_search_of(json_object_get(env, "spec"), &e->s, &e->metric) != 0) {
		base_log_error("envelope %" PRId64 ": no batch or a spec without its search: no more runs", id);
		e->batch = 0;
	}
	return e;
}

static enum sim_env_probe_state probe_state(enum q_state s)
{
	return s == Q_DONE ? SIM_ENV_P_DONE : s == Q_FAILED ? SIM_ENV_P_FAILED : s == Q_CANCELED ? SIM_ENV_P_CANCELED
											  : SIM_ENV_P_PENDING;
}

/* Decide the cell of pr[0..n-1] (one cell's probes) and add its next runs. */
static void advance_cell(struct htd_state *st, struct env_work *e, const struct q_env_probe *pr, int n, int person,
			 int com, struct env_batch *b)
{
	struct sim_env_probe *p = base_xcalloc((size_t)n + 1, sizeof *p);
	for (int i = 0; i < n; i++)
		p[i] = (struct sim_env_probe){pr[i].mass_kg, probe_state(pr[i].state), pr[i].value};
	struct sim_env_cell c;
	sim_envelope_cell(&e->s, p, n, &c);
	free(p);
	if (c.state != SIM_ENV_SEARCHING || c.pending > 0)
		return;
	json_t *spec = json_object_get(e->spec, "spec");
	json_t *who = json_object_get(spec, "submitted_by"), *prio = json_object_get(spec, "priority");
	for (int k = 0; k < c.nnext; k++) {
		json_t *setup = sim_envelope_setup(spec, person, com, c.next[k]);
		char *canon = NULL, hash[17], field[128] = "", err[BASE_ERR_LEN] = "";
		json_t *resolved = NULL;
		int rc = setup ? htd_activity_resolve(st, setup, &resolved, field, sizeof field, err) : -1;
		if (rc == 0)
			rc = htd_models_check(st->models, resolved, &canon, hash, field, sizeof field, err);
		if (rc != 0) {
			base_log_error("envelope %" PRId64 ": person %d at CoM %d, %g kg: %s: %s", e->id, person + 1, com,
				       c.next[k], field, err);
		} else {
			struct q_new nw = {canon, base_xstrdup(hash),
					   base_xstrdup(json_string_value(json_object_get(setup, "label")) ?: ""),
					   json_is_integer(prio) ? (int)json_integer_value(prio) : 5,
					   st->cfg.max_attempts > 0 ? st->cfg.max_attempts : 5,
					   json_string_value(who) ? json_string_value(who) : ""};
			struct q_env_run er = {0, person, com, c.next[k]};
			batch_add(b, &nw, &er, e->id);
		}
		json_decref(resolved);
		json_decref(setup);
	}
}

/* Queue what the step decided, one transaction; mark envelopes done. */
static void commit(struct htd_state *st, struct env_work *w, int nw, struct env_batch *b)
{
	char err[BASE_ERR_LEN] = "";
	int rc = b->n ? q_begin(st->q, err) : 0;
	for (int i = 0; i < nw && rc == 0 && b->n; i++) {
		/* one envelope's runs at a time: they go into its batch */
		int cnt = 0;
		for (int j = 0; j < b->n; j++)
			cnt += b->env[j] == w[i].id;
		if (cnt == 0 || w[i].batch == 0)
			continue;
		struct q_new *nn = base_xcalloc((size_t)cnt, sizeof *nn);
		struct q_env_run *er = base_xcalloc((size_t)cnt, sizeof *er);
		int64_t *ids = base_xcalloc((size_t)cnt, sizeof *ids);
		int k = 0;
		for (int j = 0; j < b->n; j++)
			if (b->env[j] == w[i].id) {
				nn[k] = b->nw[j];
				er[k++] = b->er[j];
			}
		rc = q_submit(st->q, nn, cnt, w[i].batch, ids, err);
		for (int j = 0; j < cnt; j++)
			er[j].run_id = ids[j];
		if (rc == 0)
			rc = q_envelope_runs_add(st->q, w[i].id, er, cnt, err);
		if (rc == 0)
			rc = q_envelope_set_state(st->q, w[i].id, 0, base_now_ms(), err);
		w[i].queued = cnt;
		free(nn);
		free(er);
		free(ids);
	}
	if (b->n && rc == 0)
		rc = q_commit(st->q, err);
	if (rc != 0) {
		q_rollback(st->q);
		base_log_error("envelopes: cannot queue %d runs: %s", b->n, err);
		return;
	}
	for (int i = 0; i < nw; i++) {
		int64_t pending = 0;
		if (w[i].queued)
			base_log_info("envelope %" PRId64 ": %d runs queued", w[i].id, w[i].queued);
		if (q_envelope_pending(st->q, w[i].id, &pending, err) == 0 && pending == 0 &&
		    q_envelope_set_state(st->q, w[i].id, 1, base_now_ms(), err) == 0)
			base_log_info("envelope %" PRId64 ": no run queued or running: done", w[i].id);
	}
	if (b->n) {
		st->wake_scheduler = 1;
		if (st->api) /* NULL at start-up (htd_envelope_recover) */
			api_changed(st->api);
	}
}

static void works_free(struct env_work *w, int nw)
{
	for (int i = 0; i < nw; i++)
		json_decref(w[i].spec);
	free(w);
}

void htd_envelope_step(struct htd_state *st)
{
	if (st->nenv_ended == 0 || st->draining)
		return;
	struct env_work *w = NULL;
	int nw = 0;
	struct env_batch b = {0};
	/* cells already advanced in this step: two runs of one round end together */
	struct {
		int64_t env;
		int person, com;
	} *seen = base_xcalloc((size_t)st->nenv_ended, sizeof *seen);
	int nseen = 0;
	for (int i = 0; i < st->nenv_ended; i++) {
		int64_t env = 0;
		int person = 0, com = 0, dup = 0;
		char err[BASE_ERR_LEN] = "";
		int rc = q_envelope_of_run(st->q, st->env_ended[i], &env, &person, &com, err);
		if (rc < 0)
			base_log_error("run %" PRId64 ": its envelope: %s", st->env_ended[i], err);
		if (rc != 1)
			continue;
		for (int j = 0; j < nseen && !dup; j++)
			dup = seen[j].env == env && seen[j].person == person && seen[j].com == com;
		if (dup)
			continue;
		seen[nseen].env = env;
		seen[nseen].person = person;
		seen[nseen++].com = com;
		struct env_work *e = work_of(st, &w, &nw, env);
		if (e == NULL || e->batch == 0)
			continue;
		struct q_env_probe *pr = NULL;
		int n = 0;
		if (q_envelope_probes(st->q, env, person, com, e->metric, &pr, &n, err) != 0)
			base_log_error("envelope %" PRId64 ": %s", env, err);
		else
			advance_cell(st, e, pr, n, person, com, &b);
		free(pr);
	}
	free(seen);
	st->nenv_ended = 0;
	commit(st, w, nw, &b);
	batch_free(&b);
	works_free(w, nw);
}

void htd_envelope_recover(struct htd_state *st)
{
	int64_t *ids = NULL;
	int n = 0;
	char err[BASE_ERR_LEN] = "";
	if (q_envelope_running(st->q, &ids, &n, err) != 0) {
		base_log_error("cannot list the running envelopes: %s", err);
		free(ids);
		return;
	}
	struct env_work *w = NULL;
	int nw = 0;
	struct env_batch b = {0};
	for (int i = 0; i < n; i++) {
		struct env_work *e = work_of(st, &w, &nw, ids[i]);
		if (e == NULL || e->batch == 0)
			continue;
		json_t *spec = json_object_get(e->spec, "spec");
		int npeople = (int)json_array_size(json_object_get(spec, "people"));
		int ncom = (int)json_array_size(json_object_get(json_object_get(spec, "com"), "values_m"));
		struct q_env_probe *pr = NULL;
		int np = 0, at = 0;
		if (q_envelope_probes(st->q, e->id, -1, 0, e->metric, &pr, &np, err) != 0) {
			base_log_error("envelope %" PRId64 ": %s", e->id, err);
			continue;
		}
		for (int pi = 0; pi < npeople; pi++)
			for (int ci = 0; ci < ncom; ci++) {
				while (at < np && (pr[at].person < pi || (pr[at].person == pi && pr[at].com < ci)))
					at++;
				int from = at;
				while (at < np && pr[at].person == pi && pr[at].com == ci)
					at++;
				advance_cell(st, e, pr + from, at - from, pi, ci, &b);
			}
		free(pr);
	}
	free(ids);
	commit(st, w, nw, &b);
	batch_free(&b);
	works_free(w, nw);
}
