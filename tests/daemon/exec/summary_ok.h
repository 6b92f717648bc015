/*
 * summary_ok.h -- a summary.json that the outcome reader
 * (daemon/exec/ex_outcome.c) takes as a done run's, for the daemon's
 * cmocka tests (test_wk.c, test_wk_slurm.c, test_series_bin.c): every
 * metric of core's table (core/metric.h), numbers v, strings "m".
 * Include after <cmocka.h>.
 */
#ifndef HTAT_TESTS_SUMMARY_OK_H
#define HTAT_TESTS_SUMMARY_OK_H

#include <jansson.h>
#include <stdio.h>
#include <string.h>

#include "metric.h"

/* The summary (new reference): every metric, reals and ints v. */
static inline json_t *summary_ok(double v)
{
	json_t *s = json_object();
	assert_non_null(s);
	for (int i = 0; i < sim_metric_count(); i++) {
		const struct sim_metric *m = sim_metric_at(i);
		json_object_set_new(s, m->name,
				    m->type == SIM_METRIC_STRING ? json_string("m")
				    : m->type == SIM_METRIC_INT	 ? json_integer((json_int_t)v)
								 : json_real(v));
	}
	return s;
}

/* Write summary s (stolen) to path. */
static inline void summary_put(const char *path, json_t *s)
{
	assert_int_equal(json_dump_file(s, path, JSON_COMPACT), 0);
	json_decref(s);
}

#endif
