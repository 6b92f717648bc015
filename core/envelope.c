/*
 * envelope.c -- the search over HBE mass of one (person, CoM) cell and the
 * coverage statistics of an envelope (see envelope.h).
 *
 * The search.  The first round probes max alone: within the limit at max,
 * the cell's limit is at least max, one run (at the light end of an
 * envelope most cells are).  Over at max, the second round probes min:
 * over at min too, the limit is below min.  Otherwise [lo, hi] brackets
 * the limit (lo within, hi over) and each later round shrinks it until
 * hi - lo <= tol:
 *   - SIM_ENV_INTERPOLATE: the limit's estimate r by false position on the
 *     metric at lo and hi (the metrics are close to linear in mass at a
 *     fixed CoM), then one round probes the pair r -+ 0.49 tol; when the
 *     estimate is right the pair straddles the limit and closes the
 *     bracket at once (4 runs a cell); when r sits within 0.49 tol of an
 *     end, a single probe 0.98 tol from that end closes it.  After two such rounds, or
 *     with the bracket under 2 tol, bisection takes over, so a search never
 *     needs more than 6 + ceil(log2((max - min) / tol)) runs.
 *   - SIM_ENV_BISECT: the midpoint, one run a round: 2 + ceil(log2((max -
 *     min) / tol)) runs.
 * Either way the answer is a bracket shown by runs, so it is right
 * whatever the metric's shape as long as it is monotone in mass.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "envelope.h"

#include <stdio.h>

#define REL_EPS 1e-9   /* slack of "hi - lo <= tol" and of "at max" */
#define MONO_EPS 1e-6  /* relative fall of the metric that counts as non-monotone */
#define PAIR_HALF 0.49 /* the straddling pair is r -+ PAIR_HALF tol */
#define MAX_SORT 256   /* probes of one cell checked for monotonicity */

const char *sim_envelope_outcome_name(enum sim_env_outcome o)
{
	switch (o) {
	case SIM_ENV_BRACKETED: return "bracketed";
	case SIM_ENV_BELOW_MIN: return "below_min";
	case SIM_ENV_AT_LEAST_MAX: return "at_least_max";
	default: return "";
	}
}

const char *sim_envelope_state_name(enum sim_env_cell_state s)
{
	switch (s) {
	case SIM_ENV_DONE: return "done";
	case SIM_ENV_FAILED: return "failed";
	case SIM_ENV_CANCELED: return "canceled";
	default: return "searching";
	}
}

/* How far over the limit a value is: <= 0 within, > 0 over. */
static double excess(const struct sim_env_search *s, double v)
{
	return s->limit_is_max ? v - s->limit : s->limit - v;
}

int sim_envelope_max_runs(const struct sim_env_search *s)
{
	double w = s->max_kg - s->min_kg;
	int steps = w > s->tol_kg && s->tol_kg > 0 ? (int)ceil(log2(w / s->tol_kg) - REL_EPS) : 0;
	return 2 + steps + (s->kind == SIM_ENV_INTERPOLATE ? 4 : 0);
}

struct done_probe {
	double m, g;
};

static int cmp_mass(const void *a, const void *b)
{
	const struct done_probe *x = a, *y = b;
	return (x->m > y->m) - (x->m < y->m);
}

/* 1 when the excess falls with mass anywhere along the done probes. */
static int values_non_monotone(const struct sim_env_search *s, const struct sim_env_probe *p, int n)
{
	struct done_probe d[MAX_SORT];
	int k = 0;
	double scale = fabs(s->limit);
	for (int i = 0; i < n && k < MAX_SORT; i++)
		if (p[i].state == SIM_ENV_P_DONE && isfinite(p[i].value)) {
			d[k].m = p[i].mass_kg;
			d[k].g = excess(s, p[i].value);
			if (fabs(p[i].value) > scale)
				scale = fabs(p[i].value);
			k++;
		}
	qsort(d, (size_t)k, sizeof d[0], cmp_mass);
	for (int i = 1; i < k; i++)
		if (d[i].m > d[i - 1].m && d[i].g < d[i - 1].g - MONO_EPS * (scale > 0 ? scale : 1))
			return 1;
	return 0;
}

/* The value of the done probe at mass m (NaN if none). */
static double value_at(const struct sim_env_probe *p, int n, double m)
{
	for (int i = 0; i < n; i++)
		if (p[i].state == SIM_ENV_P_DONE && p[i].mass_kg == m)
			return p[i].value;
	return NAN;
}

/* The masses of the next round of a bracket [lo, hi] wider than tol. */
static void next_masses(const struct sim_env_search *s, const struct sim_env_probe *p, int n, double lo, double hi,
			struct sim_env_cell *c)
{
	double tol = s->tol_kg, mid = 0.5 * (lo + hi);
	int inner = 0;
	for (int i = 0; i < n; i++)
		inner += p[i].mass_kg > s->min_kg && p[i].mass_kg < s->max_kg;
	double glo = excess(s, value_at(p, n, lo)), ghi = excess(s, value_at(p, n, hi));
	if (s->kind == SIM_ENV_BISECT || inner >= 4 || hi - lo <= 2 * tol || !isfinite(glo) || !isfinite(ghi) ||
	    !(ghi > glo)) {
		c->next[c->nnext++] = mid;
		return;
	}
	double r = lo + (hi - lo) * (-glo) / (ghi - glo);
	double a = r - PAIR_HALF * tol, b = r + PAIR_HALF * tol;
	if (a <= lo)
		c->next[c->nnext++] = lo + 2 * PAIR_HALF * tol;
	else if (b >= hi)
		c->next[c->nnext++] = hi - 2 * PAIR_HALF * tol;
	else {
		c->next[c->nnext++] = a;
		c->next[c->nnext++] = b;
	}
}

void sim_envelope_cell(const struct sim_env_search *s, const struct sim_env_probe *p, int n, struct sim_env_cell *c)
{
	memset(c, 0, sizeof *c);
	c->lo_kg = c->hi_kg = NAN;
	c->runs = n;
	if (n == 0) {
		c->next[c->nnext++] = s->max_kg;
		return;
	}
	int failed = 0, canceled = 0, at_min = 0, at_max = 0, within_max = 0;
	double hi = INFINITY, lo = -INFINITY, atol = REL_EPS * (s->max_kg > 1 ? s->max_kg : 1);
	for (int i = 0; i < n; i++) {
		if (p[i].state == SIM_ENV_P_PENDING)
			c->pending++;
		else if (p[i].state == SIM_ENV_P_CANCELED)
			canceled++;
		else if (p[i].state == SIM_ENV_P_FAILED || !isfinite(p[i].value))
			failed++;
		else {
			int within = excess(s, p[i].value) <= 0;
			at_min |= fabs(p[i].mass_kg - s->min_kg) <= atol;
			at_max |= fabs(p[i].mass_kg - s->max_kg) <= atol;
			within_max |= within && p[i].mass_kg >= s->max_kg - atol;
			if (!within && p[i].mass_kg < hi)
				hi = p[i].mass_kg;
		}
	}
	for (int i = 0; i < n; i++)
		if (p[i].state == SIM_ENV_P_DONE && isfinite(p[i].value) && excess(s, p[i].value) <= 0) {
			if (p[i].mass_kg < hi && p[i].mass_kg > lo)
				lo = p[i].mass_kg;
			if (p[i].mass_kg > hi)
				c->non_monotone = 1;
		}
	c->non_monotone |= values_non_monotone(s, p, n);
	if (isfinite(lo))
		c->lo_kg = lo;
	if (isfinite(hi))
		c->hi_kg = hi;
	if (c->pending > 0)
		return;
	if (failed || canceled) {
		c->state = failed ? SIM_ENV_FAILED : SIM_ENV_CANCELED;
		return;
	}
	if (within_max) {
		c->state = SIM_ENV_DONE;
		c->outcome = SIM_ENV_AT_LEAST_MAX;
		c->lo_kg = s->max_kg;
		return;
	}
	if (hi <= s->min_kg + atol) {
		c->state = SIM_ENV_DONE;
		c->outcome = SIM_ENV_BELOW_MIN;
		c->lo_kg = NAN;
		return;
	}
	if (!at_min || !at_max) {
		if (!at_min)
			c->next[c->nnext++] = s->min_kg;
		if (!at_max)
			c->next[c->nnext++] = s->max_kg;
		return;
	}
	if (hi - lo <= s->tol_kg * (1 + REL_EPS)) {
		c->state = SIM_ENV_DONE;
		c->outcome = SIM_ENV_BRACKETED;
		return;
	}
	next_masses(s, p, n, lo, hi, c);
	for (int i = 0; i < c->nnext; i++) /* masses in micrograms: setups print them exactly */
		c->next[i] = round(c->next[i] * 1e6) / 1e6;
}

int sim_envelope_rank(int n, double c)
{
	if (n <= 0)
		return 0;
	int need = (int)ceil(c * n - REL_EPS); /* people within at the mass */
	if (need < 1)
		need = 1;
	return n - need + 1;
}

/* P(B <= k) for B ~ Binomial(n, p), k from -1 to n, into cdf[k + 1]. */
static void binom_cdf(int n, double p, double *cdf)
{
	double acc = 0;
	cdf[0] = 0;
	for (int k = 0; k <= n; k++) {
		double lp = lgamma(n + 1.0) - lgamma(k + 1.0) - lgamma(n - k + 1.0);
		lp += (k > 0 ? k * log(p) : 0) + (n - k > 0 ? (n - k) * log1p(-p) : 0);
		acc += exp(lp);
		cdf[k + 1] = acc < 1 ? acc : 1;
	}
	cdf[n + 1] = 1;
}

void sim_envelope_ci(int n, double c, double conf, int *r, int *s, double *level)
{
	*r = 0;
	*s = n + 1;
	*level = 1;
	if (n <= 0)
		return;
	double p = 1 - c, half = (1 - conf) / 2;
	double *cdf = malloc(((size_t)n + 2) * sizeof *cdf); /* cdf[k + 1] = P(B <= k) */
	if (cdf == NULL)
		return;
	binom_cdf(n, p, cdf);
	/* r: the largest with P(B <= r - 1) <= half */
	for (int k = n; k >= 1; k--)
		if (cdf[k] <= half) {
			*r = k;
			break;
		}
	/* s: the smallest with P(B >= s) = 1 - P(B <= s - 1) <= half */
	for (int k = 1; k <= n; k++)
		if (1 - cdf[k] <= half) {
			*s = k;
			break;
		}
	double upper = *s <= n ? cdf[*s] : 1;  /* P(B <= s - 1) */
	double lower = *r >= 1 ? cdf[*r] : 0;  /* P(B <= r - 1) */
	*level = upper - lower;
	free(cdf);
}

/* ------------------------------------------------------------------------ */
/* The runs' setups                                                          */
/* ------------------------------------------------------------------------ */

json_t *sim_envelope_setup(const json_t *spec, int person, int com, double mass_kg)
{
	json_t *base = json_object_get(spec, "base"), *pp = json_array_get(json_object_get(spec, "people"), (size_t)person);
	json_t *cs = json_object_get(spec, "com");
	const char *axis = json_string_value(json_object_get(cs, "axis"));
	json_t *vals = json_object_get(cs, "values_m");
	if (!json_is_object(base) || !json_is_object(pp) || axis == NULL || !json_is_array(vals) ||
	    (size_t)com >= json_array_size(vals))
		return NULL;
	json_t *s = json_deep_copy(base);
	const char *k;
	json_t *v;
	json_object_foreach(pp, k, v)
		if (json_is_number(v) || json_is_string(v))
			json_object_set(s, k, v);
	static const char *const names[3] = {"x_m", "y_m", "z_m"};
	double c[3];
	for (int i = 0; i < 3; i++) {
		json_t *x = axis[0] == "xyz"[i] ? json_array_get(vals, (size_t)com) : json_object_get(cs, names[i]);
		c[i] = json_is_number(x) ? json_number_value(x) : 0;
	}
	json_object_set_new(s, "hbe", json_pack("{s:f, s:[fff]}", "mass_kg", mass_kg, "com_m", c[0], c[1], c[2]));
	json_t *label = json_object_get(spec, "label");
	const char *l = json_is_string(label) ? json_string_value(label) : "";
	char text[200];
	snprintf(text, sizeof text, "%.100s%sperson %d, %s=%g m, %g kg", l, l[0] ? " " : "", person + 1, axis,
		 c[axis[0] - 'x'], mass_kg);
	json_object_set_new(s, "label", json_string(text));
	return s;
}

int sim_envelope_search_of(const json_t *spec, struct sim_env_search *s, const char **metric)
{
	json_t *m = json_object_get(spec, "mass_kg"), *l = json_object_get(spec, "limit");
	json_t *mx = json_object_get(l, "max"), *mn = json_object_get(l, "min");
	const char *search = json_string_value(json_object_get(spec, "search"));
	memset(s, 0, sizeof *s);
	s->min_kg = json_number_value(json_object_get(m, "min"));
	s->max_kg = json_number_value(json_object_get(m, "max"));
	s->tol_kg = json_number_value(json_object_get(spec, "tolerance_kg"));
	s->limit_is_max = json_is_number(mx);
	s->limit = json_number_value(s->limit_is_max ? mx : mn);
	s->kind = search && strcmp(search, "bisect") == 0 ? SIM_ENV_BISECT : SIM_ENV_INTERPOLATE;
	*metric = json_string_value(json_object_get(l, "metric"));
	if (*metric == NULL || !(s->max_kg > s->min_kg) || !(s->tol_kg > 0) || (!json_is_number(mx) && !json_is_number(mn)))
		return -1;
	return 0;
}
