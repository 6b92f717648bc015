/*
 * envelope.h -- the arithmetic of an HBE guidance envelope (issue 22): for
 * one person at one HBE centre-of-mass position, the search over HBE mass
 * for the largest mass within a limit on a summary metric; and over the
 * people of one CoM position, the mass that a share (the coverage) of them
 * stays within, with a distribution-free confidence interval.
 *
 * Pure functions (of numbers, and one of a JSON request): no I/O, no
 * SQLite, no HTTP, no globals.  The
 * API (a new envelope's first runs, GET /api/v1/envelopes/{id}) and htatd's
 * envelope scheduler (every later run) both decide from here, so they
 * cannot disagree.  htatd links it (CORE_CONTRACT).
 *
 * The assumption: at a fixed CoM position a person's metric is monotone in
 * HBE mass, the wrong way for the limit (a heavier HBE is never easier), so
 * the masses within the limit are an interval [min, L) and L is found by
 * bracketing.  A probe that contradicts it (a mass within the limit above
 * one over it, or the metric falling where it should rise) marks the cell
 * non_monotone; the limit reported is then the first crossing from below.
 */
#ifndef HTAT_ENVELOPE_H
#define HTAT_ENVELOPE_H

#include <jansson.h>

#ifdef __cplusplus
extern "C" {
#endif

/* How the mass is searched. */
enum sim_env_search_kind {
	SIM_ENV_INTERPOLATE = 0, /* false position with a straddling pair, bisection as the safeguard (default) */
	SIM_ENV_BISECT,          /* plain bisection, one run per round */
};

/* One search's parameters. */
struct sim_env_search {
	double min_kg, max_kg; /* the masses searched, 0 <= min < max */
	double tol_kg;         /* the bracket is closed when hi - lo <= tol_kg */
	double limit;          /* the limit on the metric */
	int limit_is_max;      /* 1: within means value <= limit; 0: value >= limit */
	enum sim_env_search_kind kind;
};

/* The states of a probe (a run): as the queue's run states. */
enum sim_env_probe_state { SIM_ENV_P_PENDING = 0, SIM_ENV_P_DONE, SIM_ENV_P_FAILED, SIM_ENV_P_CANCELED };

/* One run of a cell: its mass, state and (done) the metric's value (NaN
 * when the summary has none: counted as failed). */
struct sim_env_probe {
	double mass_kg;
	enum sim_env_probe_state state;
	double value;
};

enum sim_env_cell_state {
	SIM_ENV_SEARCHING = 0, /* runs in flight, or more to queue (next[]) */
	SIM_ENV_DONE,          /* the limit is known (outcome) */
	SIM_ENV_FAILED,        /* a run failed (or has no value): no limit */
	SIM_ENV_CANCELED,      /* a run was canceled */
};

enum sim_env_outcome {
	SIM_ENV_NONE = 0,
	SIM_ENV_BRACKETED,    /* lo within, hi over, hi - lo <= tol */
	SIM_ENV_BELOW_MIN,    /* over the limit at min already */
	SIM_ENV_AT_LEAST_MAX, /* within the limit at max */
};

/* What the probes of one cell say. */
struct sim_env_cell {
	enum sim_env_cell_state state;
	enum sim_env_outcome outcome;
	double lo_kg;     /* the largest mass shown within (below the first over); NaN if none */
	double hi_kg;     /* the smallest mass shown over; NaN if none */
	int runs;         /* probes */
	int pending;      /* probes queued or running */
	int non_monotone; /* a probe contradicts the assumption (top of envelope.h) */
	int nnext;        /* masses to queue now (0..2), when state is SEARCHING and pending is 0 */
	double next[2];
};

/* Decide a cell from its probes (n of them, in the order they were
 * queued; n = 0: a new cell, whose next[] is max alone; min is probed
 * only once max is over the limit). */
void sim_envelope_cell(const struct sim_env_search *s, const struct sim_env_probe *p, int n, struct sim_env_cell *out);

/* The most runs one search can take (the size limits of a request). */
int sim_envelope_max_runs(const struct sim_env_search *s);

/* "bracketed", "below_min", "at_least_max", "" ; "searching", "done",
 * "failed", "canceled"; static. */
const char *sim_envelope_outcome_name(enum sim_env_outcome o);
const char *sim_envelope_state_name(enum sim_env_cell_state s);

/* The coverage c (0 < c < 1) of n people's limits: the rank k (1-based, in
 * increasing order) of the order statistic that is the largest mass at
 * which at least a share c of them are within: k = n - ceil(c n) + 1
 * (0 when n = 0). */
int sim_envelope_rank(int n, double c);

/* A distribution-free confidence interval for the (1 - c) quantile of the
 * limits from n of them: the order statistics [r, s] (1-based) with
 * P(r <= B < s) >= conf for B ~ Binomial(n, 1 - c), each tail at most
 * (1 - conf) / 2; r = 0 means no lower bound, s = n + 1 no upper bound
 * (too few people).  *level gets the interval's exact coverage. */
void sim_envelope_ci(int n, double c, double conf, int *r, int *s, double *level);

/* The search of an envelope's resolved request (its "mass_kg", "tolerance_kg",
 * "limit" and "search") and the limit's metric (borrowed from spec): 0, or
 * -1 for a spec without them. */
int sim_envelope_search_of(const json_t *spec, struct sim_env_search *s, const char **metric);

/* The setup of the run probing person (an index of spec's "people") at CoM
 * position com (of spec's "com"."values_m") with an HBE of mass_kg: spec's
 * "base" with the person's fields ("sex", "stature_m", "body_mass_kg",
 * "strength_percentile"), "hbe" {"mass_kg", "com_m"} (the axis from
 * values_m, the other coordinates from "com"'s x_m, y_m, z_m, default 0;
 * the inertia the setup's default for the mass) and a label "[spec's
 * label ]person i, x=V m, M kg".  spec is an envelope's resolved request
 * (api/api_envelope.c).  New reference, or NULL for a spec without them. */
json_t *sim_envelope_setup(const json_t *spec, int person, int com, double mass_kg);

#ifdef __cplusplus
}
#endif

#endif
