/*
 * api_envelope_result.c -- what an HBE guidance envelope (issue 22) says
 * now: from its stored request and its runs as they stand
 * (q_envelope_probes), each (person, CoM) cell decided by core/envelope.c,
 * per CoM position the mass limit per coverage with its distribution-free
 * interval and the 134 N·cm weight-moment line, per person the limits, the
 * runs' counts; and the per-CoM table of envelope.csv and of the XLSX
 * sheet "Envelope".
 *
 * Reads only (q_envelope_get, q_envelope_probes): nothing here writes the
 * database, queues runs or replies to a request, so both api_envelope.c
 * (GET, the CSV) and the XLSX export of api_sims.c can use it.
 */
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api_int.h"
#include "base.h"
#include "envelope.h"

#define ENV_CONF 0.95        /* the intervals' confidence */
#define ENV_MOMENT_NCM 134.0 /* the USAARL weight-moment threshold (N·cm, Madison et al. 2023) */

/* ------------------------------------------------------------------------ */
/* The result                                                                */
/* ------------------------------------------------------------------------ */

static enum sim_env_probe_state probe_state(enum q_state s)
{
	switch (s) {
	case Q_DONE: return SIM_ENV_P_DONE;
	case Q_FAILED: return SIM_ENV_P_FAILED;
	case Q_CANCELED: return SIM_ENV_P_CANCELED;
	default: return SIM_ENV_P_PENDING;
	}
}

static int cmp_dbl(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/* A limit for JSON: -inf (below min) and +inf (at least max) are null. */
static json_t *kg(double x)
{
	return isfinite(x) ? json_real(round(x * 1e6) / 1e6) : json_null();
}

/* What the envelope says now (a new object): everything of GET but the
 * request. */
static json_t *envelope_result(const json_t *spec, const struct q_env_probe *pr, int np, const char *state)
{
	struct sim_env_search s;
	const char *metric;
	sim_envelope_search_of(spec, &s, &metric);
	json_t *people = json_object_get(spec, "people"), *com = json_object_get(spec, "com");
	json_t *vals = json_object_get(com, "values_m"), *cov = json_object_get(spec, "coverage");
	const char *axis = json_string_value(json_object_get(com, "axis"));
	int npeople = (int)json_array_size(people), ncom = (int)json_array_size(vals);
	size_t ncells = (size_t)npeople * (size_t)ncom;
	struct sim_env_cell *cells = base_xcalloc(ncells ? ncells : 1, sizeof *cells);
	struct sim_env_probe *buf = base_xcalloc((size_t)np + 1, sizeof *buf);
	int64_t bystate[Q_NSTATES] = {0};
	/* the probes come in cell order; a cell without any is a new one */
	int at = 0;
	for (int pi = 0; pi < npeople; pi++)
		for (int ci = 0; ci < ncom; ci++) {
			int k = 0;
			while (at < np && (pr[at].person < pi || (pr[at].person == pi && pr[at].com < ci)))
				at++;
			while (at < np && pr[at].person == pi && pr[at].com == ci) {
				buf[k++] = (struct sim_env_probe){pr[at].mass_kg, probe_state(pr[at].state), pr[at].value};
				bystate[pr[at].state]++;
				at++;
			}
			sim_envelope_cell(&s, buf, k, &cells[(size_t)pi * (size_t)ncom + (size_t)ci]);
		}
	int nstate[4] = {0}, nonmono = 0;
	for (size_t i = 0; i < ncells; i++) {
		nstate[cells[i].state]++;
		nonmono += cells[i].non_monotone;
	}
	/* per CoM position: the limit per coverage with its interval */
	json_t *coms = json_array();
	double *L = base_xcalloc((size_t)npeople + 1, sizeof *L), *M = base_xcalloc((size_t)np + 1, sizeof *M);
	for (int ci = 0; ci < ncom; ci++) {
		int n = 0, below = 0, above = 0, final = 0;
		for (int pi = 0; pi < npeople; pi++) {
			const struct sim_env_cell *c = &cells[(size_t)pi * (size_t)ncom + (size_t)ci];
			final += c->state != SIM_ENV_SEARCHING;
			if (c->state != SIM_ENV_DONE)
				continue;
			L[n++] = c->outcome == SIM_ENV_BELOW_MIN ? -INFINITY : c->outcome == SIM_ENV_AT_LEAST_MAX ? INFINITY : c->lo_kg;
			below += c->outcome == SIM_ENV_BELOW_MIN;
			above += c->outcome == SIM_ENV_AT_LEAST_MAX;
		}
		qsort(L, (size_t)n, sizeof *L, cmp_dbl);
		/* the 134 N·cm line: the HBE's weight moment about C0-C1 is its
		 * mass times a lever set by the CoM (and the person's head): the
		 * median over this position's done runs of moment per kg */
		int nm = 0;
		for (int i = 0; i < np; i++)
			if (pr[i].com == ci && pr[i].state == Q_DONE && pr[i].mass_kg > 0 && isfinite(pr[i].moment_Ncm))
				M[nm++] = pr[i].moment_Ncm / pr[i].mass_kg;
		qsort(M, (size_t)nm, sizeof *M, cmp_dbl);
		double per_kg = nm == 0 ? NAN : nm % 2 ? M[nm / 2] : 0.5 * (M[nm / 2 - 1] + M[nm / 2]);
		double line = per_kg > 0 ? ENV_MOMENT_NCM / per_kg : NAN;
		double cm[3] = {json_number_value(json_object_get(com, "x_m")), json_number_value(json_object_get(com, "y_m")),
				json_number_value(json_object_get(com, "z_m"))};
		cm[axis[0] - 'x'] = json_number_value(json_array_get(vals, (size_t)ci));
		json_t *lims = json_array();
		for (size_t k = 0; k < json_array_size(cov); k++) {
			double c = json_number_value(json_array_get(cov, k));
			int rank = sim_envelope_rank(n, c), lo, hi;
			double level;
			sim_envelope_ci(n, c, ENV_CONF, &lo, &hi, &level);
			double x = rank >= 1 ? L[rank - 1] : NAN;
			json_t *o = json_pack("{s:f, s:o, s:s, s:i}", "coverage", c, "mass_kg",
					      rank >= 1 && x == INFINITY ? kg(s.max_kg) : kg(x), "bound",
					      rank < 1 ? "no_people" : x == -INFINITY ? "below_min" : x == INFINITY ? "at_least_max" : "",
					      "rank", rank);
			/* an order statistic at least max is max (as mass_kg); one
			 * below min has no mass: null, as no bound at all */
			json_object_set_new(o, "ci_low_kg", lo >= 1 ? (L[lo - 1] == INFINITY ? kg(s.max_kg) : kg(L[lo - 1]))
								   : json_null());
			json_object_set_new(o, "ci_high_kg", hi <= n ? (L[hi - 1] == INFINITY ? kg(s.max_kg) : kg(L[hi - 1]))
								     : json_null());
			json_object_set_new(o, "ci_ranks", json_pack("[ii]", lo, hi));
			json_object_set_new(o, "ci_level", json_real(level));
			json_array_append_new(lims, o);
		}
		json_t *row = json_pack("{s:i, s:f, s:[fff], s:i, s:i, s:i, s:b, s:o}", "index", ci, "value_m",
					cm[axis[0] - 'x'], "com_m", cm[0], cm[1], cm[2], "n", n, "below_min", below,
					"at_least_max", above, "complete", final == npeople, "limits", lims);
		json_object_set_new(row, "weight_moment_line_kg", kg(line));
		json_array_append_new(coms, row);
	}
	free(L);
	free(M);
	/* per person: the limit at each CoM position */
	json_t *prow = json_array();
	for (int pi = 0; pi < npeople; pi++) {
		json_t *o = json_deep_copy(json_array_get(people, (size_t)pi)), *ls = json_array();
		json_object_set_new(o, "index", json_integer(pi));
		for (int ci = 0; ci < ncom; ci++) {
			const struct sim_env_cell *c = &cells[(size_t)pi * (size_t)ncom + (size_t)ci];
			json_t *l = json_pack("{s:s, s:s, s:o, s:o, s:o, s:i, s:i, s:b}", "state",
					      sim_envelope_state_name(c->state), "outcome",
					      sim_envelope_outcome_name(c->outcome), "mass_kg",
					      c->state == SIM_ENV_DONE ? kg(c->lo_kg) : json_null(), "lo_kg", kg(c->lo_kg),
					      "hi_kg", kg(c->hi_kg), "runs", c->runs, "pending", c->pending,
					      "non_monotone", c->non_monotone);
			json_array_append_new(ls, l);
		}
		json_object_set_new(o, "limits", ls);
		json_array_append_new(prow, o);
	}
	int per = sim_envelope_max_runs(&s);
	double grid = floor((s.max_kg - s.min_kg) / s.tol_kg + 1e-9) + 1;
	json_t *runs = json_pack("{s:i, s:I, s:I, s:I, s:I, s:I, s:I, s:f}", "total", np, "queued",
				 (json_int_t)bystate[Q_QUEUED], "running", (json_int_t)bystate[Q_RUNNING], "done",
				 (json_int_t)bystate[Q_DONE], "failed", (json_int_t)bystate[Q_FAILED], "canceled",
				 (json_int_t)bystate[Q_CANCELED], "max", (json_int_t)((size_t)per * ncells), "grid_equivalent",
				 grid * (double)ncells);
	json_t *out = json_pack(
	    "{s:s, s:f, s:{s:I, s:i, s:i, s:i, s:i, s:i}, s:o, s:o, s:o, s:{s:s, s:s, s:s, s:s}}", "state",
	    nstate[SIM_ENV_SEARCHING] ? "running" : state, "progress",
	    ncells ? (double)(ncells - (size_t)nstate[SIM_ENV_SEARCHING]) / (double)ncells : 1.0, "cells", "total",
	    (json_int_t)ncells, "searching", nstate[SIM_ENV_SEARCHING], "done", nstate[SIM_ENV_DONE], "failed",
	    nstate[SIM_ENV_FAILED], "canceled", nstate[SIM_ENV_CANCELED], "non_monotone", nonmono, "runs", runs, "com",
	    coms, "people", prow, "method", "assumption",
	    "at a fixed CoM the limit's metric is monotone in HBE mass (heavier is never easier); a probe that "
	    "contradicts it marks the cell non_monotone",
	    "person_limit",
	    "the largest mass a run showed within the limit, below the smallest shown over it (hi_kg - lo_kg <= "
	    "tolerance_kg); outcome below_min: over at mass_kg.min; at_least_max: within at mass_kg.max",
	    "interval",
	    "distribution-free: order statistics [r, s] of the people's limits with P(r <= B < s) >= 0.95 for B ~ "
	    "Binomial(n, 1 - coverage), each tail at most 2.5 %; null where n is too small (or the bound is below "
	    "mass_kg.min)",
	    "weight_moment_line_kg",
	    "the HBE mass whose weight moment about C0-C1 in the neutral posture is 134 N*cm (the USAARL threshold) "
	    "at the position: 134 over the median of the position's done runs' hbe_weight_moment_Ncm per kg; null "
	    "before any run at a mass above 0 is done");
	free(cells);
	free(buf);
	return out;
}

int api_envelope_load(struct q_db *q, int64_t id, json_t **env, json_t **res, char *err)
{
	int rc = q_envelope_get(q, id, env, err);
	if (rc != 0)
		return rc;
	json_t *spec = json_object_get(*env, "spec");
	const char *metric = json_string_value(json_object_get(json_object_get(spec, "limit"), "metric"));
	struct q_env_probe *pr = NULL;
	int np = 0;
	if ((rc = q_envelope_probes(q, id, -1, 0, metric ? metric : "", &pr, &np, err)) != 0) {
		json_decref(*env);
		*env = NULL;
		return rc;
	}
	*res = envelope_result(spec, pr, np, json_string_value(json_object_get(*env, "state")));
	free(pr);
	return 0;
}

/* The columns of the per-CoM table (envelope.csv, the XLSX sheet). */
static const char *const table_cols[] = {
    "com_index", "com_x_m",    "com_y_m",    "com_z_m",  "coverage",  "n",
    "mass_limit_kg", "bound",  "ci_low_kg",  "ci_high_kg", "ci_level", "below_min",
    "at_least_max", "complete", "weight_moment_line_kg",
};
#define NTABLE_COLS (sizeof table_cols / sizeof table_cols[0])

json_t *api_envelope_rows(const json_t *res)
{
	json_t *t = json_array(), *h = json_array();
	for (size_t i = 0; i < NTABLE_COLS; i++)
		json_array_append_new(h, json_string(table_cols[i]));
	json_array_append_new(t, h);
	size_t i, k;
	json_t *c, *l;
	json_array_foreach(json_object_get(res, "com"), i, c)
	{
		json_t *cm = json_object_get(c, "com_m");
		json_array_foreach(json_object_get(c, "limits"), k, l)
		{
			json_t *row = json_pack("[O, O, O, O, O, O, O, O, O, O, O, O, O, O, O]", json_object_get(c, "index"),
						json_array_get(cm, 0), json_array_get(cm, 1), json_array_get(cm, 2),
						json_object_get(l, "coverage"), json_object_get(c, "n"),
						json_object_get(l, "mass_kg"), json_object_get(l, "bound"),
						json_object_get(l, "ci_low_kg"), json_object_get(l, "ci_high_kg"),
						json_object_get(l, "ci_level"), json_object_get(c, "below_min"),
						json_object_get(c, "at_least_max"), json_object_get(c, "complete"),
						json_object_get(c, "weight_moment_line_kg"));
			json_array_append_new(t, row ? row : json_array());
		}
	}
	return t;
}

int api_envelope_table(struct q_db *q, int64_t id, json_t **table, char *err)
{
	json_t *env = NULL, *res = NULL;
	int rc = api_envelope_load(q, id, &env, &res, err);
	if (rc != 0)
		return rc;
	*table = api_envelope_rows(res);
	json_decref(res);
	json_decref(env);
	return 0;
}

