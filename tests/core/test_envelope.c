/*
 * test_envelope.c -- the arithmetic of an HBE guidance envelope
 * (core/envelope.c): the search over mass of one cell, driven to its end on
 * synthetic metrics (linear, curved, flat, over at min, within at max,
 * non-monotone), both search kinds closing a bracket no wider than the
 * tolerance around the true limit within their run budgets; failed and
 * canceled runs; the coverage rank; the distribution-free interval's ranks
 * and level against sums of binomial probabilities computed here; the
 * runs' setups.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "envelope.h"

typedef double (*metric_fn)(double m);

static double linear(double m) { return 0.1 + 0.05 * m; }           /* crosses 0.3 at 4 */
static double curved(double m) { return 0.1 + 0.002 * m * m * m; }  /* crosses 0.3 at 4.6416 */
static double steep(double m) { return m < 1.234 ? 0.1 : 0.5; }     /* a step at 1.234 */
static double over(double m) { return 0.4 + m; }
static double under(double m) { return 0.1 + 0.001 * m; }
static double bump(double m) { return m < 2 ? 0.1 + 0.01 * m : m < 3 ? 0.6 : 0.4; } /* over from 2, falling at 3 */
static double falling(double m) { return 1 - 0.05 * m; }          /* >= 0.8 up to 4 */

/* Run a cell's search to its end: every queued probe done at once.  The
 * cell as it ends; *runs the probes taken. */
static struct sim_env_cell search(const struct sim_env_search *s, metric_fn f, int *runs)
{
	struct sim_env_probe p[64];
	int n = 0;
	struct sim_env_cell c;
	for (;;) {
		sim_envelope_cell(s, p, n, &c);
		if (c.state != SIM_ENV_SEARCHING)
			break;
		assert_int_equal(c.pending, 0);
		assert_true(c.nnext >= 1 && c.nnext <= 2);
		for (int k = 0; k < c.nnext; k++) {
			assert_true(n < 64);
			p[n++] = (struct sim_env_probe){c.next[k], SIM_ENV_P_DONE, f(c.next[k])};
		}
	}
	*runs = n;
	return c;
}

static void check_bracket(enum sim_env_search_kind kind, metric_fn f, double truth)
{
	struct sim_env_search s = {0, 5, 0.05, 0.3, 1, kind};
	int runs;
	struct sim_env_cell c = search(&s, f, &runs);
	assert_int_equal(c.state, SIM_ENV_DONE);
	assert_int_equal(c.outcome, SIM_ENV_BRACKETED);
	assert_true(c.lo_kg <= truth && truth <= c.hi_kg);
	assert_true(c.hi_kg - c.lo_kg <= 0.05 + 1e-9);
	assert_true(runs <= sim_envelope_max_runs(&s));
	assert_int_equal(c.non_monotone, 0);
}

static void test_search_brackets(void **state)
{
	(void)state;
	for (int k = 0; k < 2; k++) {
		check_bracket(k, linear, 4.0);
		check_bracket(k, curved, cbrt(100.0));
		check_bracket(k, steep, 1.234);
	}
	/* a metric linear in mass: max, min, then the straddling pair closes
	 * it: 4 runs */
	struct sim_env_search s = {0, 5, 0.05, 0.3, 1, SIM_ENV_INTERPOLATE};
	int runs;
	search(&s, linear, &runs);
	assert_int_equal(runs, 4);
	s.kind = SIM_ENV_BISECT;
	search(&s, linear, &runs);
	assert_int_equal(runs, 2 + 7); /* 5 kg / 0.05 kg = 100 < 2^7 */
	assert_int_equal(sim_envelope_max_runs(&s), 9);
}

static void test_search_ends(void **state)
{
	(void)state;
	struct sim_env_search s = {0.5, 5, 0.05, 0.3, 1, SIM_ENV_INTERPOLATE};
	int runs;
	struct sim_env_cell c = search(&s, over, &runs);
	assert_int_equal(c.outcome, SIM_ENV_BELOW_MIN);
	assert_true(isnan(c.lo_kg));
	assert_int_equal(runs, 2);
	c = search(&s, under, &runs);
	assert_int_equal(c.outcome, SIM_ENV_AT_LEAST_MAX);
	assert_true(c.lo_kg == 5);
	assert_int_equal(runs, 1); /* within at max: min is never run */
	/* a min limit: within means value >= limit (strength left falls with mass) */
	struct sim_env_search m = {0, 5, 0.05, 0.8, 0, SIM_ENV_BISECT};
	c = search(&m, falling, &runs);
	assert_int_equal(c.outcome, SIM_ENV_BRACKETED);
	assert_true(c.lo_kg <= 4 && 4 <= c.hi_kg && c.hi_kg - c.lo_kg <= 0.05 + 1e-9);
}

static void test_non_monotone(void **state)
{
	(void)state;
	/* bisection from [0, 5]: 2.5 is over (0.6), higher than 5 (0.4): the
	 * metric falls where it should rise; the bracket closes at 2 */
	struct sim_env_search s = {0, 5, 0.05, 0.3, 1, SIM_ENV_BISECT};
	int runs;
	struct sim_env_cell c = search(&s, bump, &runs);
	assert_int_equal(c.state, SIM_ENV_DONE);
	assert_true(c.non_monotone);
	assert_true(c.lo_kg <= 2 && c.hi_kg > 2);
}

static void test_failed_pending(void **state)
{
	(void)state;
	struct sim_env_search s = {0, 5, 0.05, 0.3, 1, SIM_ENV_INTERPOLATE};
	struct sim_env_probe p[2] = {{0, SIM_ENV_P_DONE, 0.1}, {5, SIM_ENV_P_PENDING, NAN}};
	struct sim_env_cell c;
	sim_envelope_cell(&s, p, 2, &c);
	assert_int_equal(c.state, SIM_ENV_SEARCHING);
	assert_int_equal(c.pending, 1);
	assert_int_equal(c.nnext, 0);
	p[1].state = SIM_ENV_P_FAILED;
	sim_envelope_cell(&s, p, 2, &c);
	assert_int_equal(c.state, SIM_ENV_FAILED);
	p[1] = (struct sim_env_probe){5, SIM_ENV_P_DONE, NAN}; /* done without the metric */
	sim_envelope_cell(&s, p, 2, &c);
	assert_int_equal(c.state, SIM_ENV_FAILED);
	p[1].state = SIM_ENV_P_CANCELED;
	sim_envelope_cell(&s, p, 2, &c);
	assert_int_equal(c.state, SIM_ENV_CANCELED);
	/* a new cell probes max alone; over at max, min next */
	sim_envelope_cell(&s, NULL, 0, &c);
	assert_int_equal(c.nnext, 1);
	assert_true(c.next[0] == 5);
	struct sim_env_probe q[1] = {{5, SIM_ENV_P_DONE, 0.4}};
	sim_envelope_cell(&s, q, 1, &c);
	assert_int_equal(c.state, SIM_ENV_SEARCHING);
	assert_int_equal(c.nnext, 1);
	assert_true(c.next[0] == 0);
	assert_true(c.hi_kg == 5 && isnan(c.lo_kg));
	q[0].value = 0.2; /* within at max: done, at least max */
	sim_envelope_cell(&s, q, 1, &c);
	assert_int_equal(c.state, SIM_ENV_DONE);
	assert_int_equal(c.outcome, SIM_ENV_AT_LEAST_MAX);
}

/* P(B <= k), B ~ Binomial(n, p), by direct summation. */
static double cdf(int n, double p, int k)
{
	double sum = 0;
	for (int j = 0; j <= k && j <= n; j++) {
		double c = 1;
		for (int i = 0; i < j; i++)
			c = c * (n - i) / (i + 1);
		sum += c * pow(p, j) * pow(1 - p, n - j);
	}
	return sum;
}

static void test_rank_and_interval(void **state)
{
	(void)state;
	assert_int_equal(sim_envelope_rank(200, 0.95), 11); /* 190 of 200 at L(11) and above */
	assert_int_equal(sim_envelope_rank(200, 0.5), 101);
	assert_int_equal(sim_envelope_rank(4, 0.9), 1);
	assert_int_equal(sim_envelope_rank(0, 0.9), 0);
	int ns[] = {4, 20, 60, 200, 1000};
	double cs[] = {0.5, 0.9, 0.95};
	for (size_t a = 0; a < sizeof ns / sizeof ns[0]; a++)
		for (size_t b = 0; b < 3; b++) {
			int n = ns[a], r, s;
			double level, p = 1 - cs[b];
			sim_envelope_ci(n, cs[b], 0.95, &r, &s, &level);
			double lower = r >= 1 ? cdf(n, p, r - 1) : 0, upper = s <= n ? cdf(n, p, s - 1) : 1;
			assert_true(fabs(level - (upper - lower)) < 1e-9);
			assert_true(level >= 0.95 - 1e-12);
			assert_true(lower <= 0.025 + 1e-12 && 1 - upper <= 0.025 + 1e-12);
			/* each end as far in as it can go */
			if (r >= 1 && r < n)
				assert_true(cdf(n, p, r) > 0.025);
			if (s <= n && s > 1)
				assert_true(1 - cdf(n, p, s - 2) > 0.025);
			assert_true(r <= sim_envelope_rank(n, cs[b]) && sim_envelope_rank(n, cs[b]) <= s);
		}
	int r, s;
	double level;
	sim_envelope_ci(4, 0.5, 0.95, &r, &s, &level); /* 4 people cannot bound a median at 95 % */
	assert_int_equal(r, 0);
	assert_int_equal(s, 5);
	sim_envelope_ci(200, 0.95, 0.95, &r, &s, &level);
	assert_int_equal(r, 4); /* P(B <= 3) = 0.009, P(B <= 4) = 0.026 */
	assert_int_equal(s, 17); /* P(B <= 16) = 0.976: level 0.967 */
}

static void test_setup(void **state)
{
	(void)state;
	json_t *spec = json_loads("{\"base\": {\"activity\": \"walk\", \"fatigue\": \"none\"}, \"label\": \"E\", "
				  "\"people\": [{\"sex\": \"male\", \"stature_m\": 1.8, \"strength_percentile\": 30}], "
				  "\"com\": {\"axis\": \"y\", \"values_m\": [0.01, 0.07], \"x_m\": 0.04, \"z_m\": 0}}",
				  0, NULL);
	assert_non_null(spec);
	json_t *s = sim_envelope_setup(spec, 0, 1, 2.5);
	assert_non_null(s);
	json_t *hbe = json_object_get(s, "hbe");
	assert_true(json_number_value(json_object_get(hbe, "mass_kg")) == 2.5);
	json_t *c = json_object_get(hbe, "com_m");
	assert_true(json_number_value(json_array_get(c, 0)) == 0.04 && json_number_value(json_array_get(c, 1)) == 0.07);
	assert_string_equal(json_string_value(json_object_get(s, "sex")), "male");
	assert_true(json_number_value(json_object_get(s, "strength_percentile")) == 30);
	assert_string_equal(json_string_value(json_object_get(s, "activity")), "walk");
	assert_string_equal(json_string_value(json_object_get(s, "label")), "E person 1, y=0.07 m, 2.5 kg");
	assert_null(sim_envelope_setup(spec, 1, 0, 1));
	assert_null(sim_envelope_setup(spec, 0, 2, 1));
	json_decref(s);
	json_decref(spec);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_search_brackets), cmocka_unit_test(test_search_ends),
	    cmocka_unit_test(test_non_monotone),     cmocka_unit_test(test_failed_pending),
	    cmocka_unit_test(test_rank_and_interval), cmocka_unit_test(test_setup),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
