/*
 * metric.h -- the result contract of HTAT: the one table of summary
 * metrics (name, unit, label, description, whether it is a key result, how
 * to read it from struct sim_summary) and the trust thresholds with their
 * warnings.  The result files (htat-sim run's summary.json), the queue's
 * import, the exports, GET /api/v1/options and, through it, the page take
 * every metric from here (docs/design.md §1); a new metric is one row of
 * core/metric.c and, when it is new in struct sim_summary, its filling.
 *
 * No Simbody, SUNDIALS or I/O: htatd links this (CORE_CONTRACT).
 */
#ifndef HTAT_METRIC_H
#define HTAT_METRIC_H

#include <stddef.h>

#include "sim.h"

#ifdef __cplusplus
extern "C" {
#endif

/* How a metric's value is stored in struct sim_summary. */
enum sim_metric_type {
	SIM_METRIC_REAL, /* double; a JSON real */
	SIM_METRIC_INT,  /* int; a JSON integer */
	SIM_METRIC_STRING, /* char[SIM_NAME_LEN]; a JSON string (a muscle's name) */
};

struct sim_metric {
	const char *name;        /* the summary.json key, its unit in its name (t1c7_impulse_Ns) */
	const char *unit;        /* the unit for people, UTF-8: "N·s", "°"; "" for a count */
	const char *label;       /* short, for table headers and plot axes: "T1–C7 impulse" */
	const char *description; /* one sentence a helmet designer understands */
	int key;                 /* 1: a key result, shown by default wherever results are listed */
	int digits;              /* decimals to show (the page) */
	enum sim_metric_type type;
	size_t offset;           /* offsetof(struct sim_summary, the field) */
	int mission;             /* 1: a mission's metric -- only a mission's summary has it; NaN = null */
	const char *group;       /* what it measures, one of sim_metric_groups (below) */
};

/* The groups of metrics, so that a view picks, say, the effort metrics by
 * their group rather than by their labels (GET /api/v1/options' metrics[]
 * .group; NULL-terminated):
 *   load      the load on the neck: the T1-C7 reaction, the net joint moment
 *   effort    a share of the strength still available that was used (1 = all),
 *             and the muscle it was of
 *   strength  the strength available (N·m, or a fraction of the fresh one)
 *   hbe       a property of the HBE itself (its weight moment)
 *   trust     how far the result can be trusted: tracking, reserves, passive
 *             stretch (the thresholds below)
 *   time      when in a mission something happened (a fatigue level reached,
 *             the peak effort)
 *   run       what was simulated: durations, frames */
extern const char *const sim_metric_groups[];
/* 1 when group is one of sim_metric_groups. */
int sim_metric_group_known(const char *group);

/* The metrics in the order of summary.json, the exports' columns and
 * /api/v1/options: every run's, then the missions' (mission = 1). */
int sim_metric_count(void);
/* Metric i (0 <= i < sim_metric_count()), or NULL; static. */
const struct sim_metric *sim_metric_at(int i);
/* The metric called name, or NULL. */
const struct sim_metric *sim_metric_find(const char *name);
/* The metric's value in s (an int metric converted to double; NAN for a
 * string metric). */
double sim_metric_value(const struct sim_metric *m, const struct sim_summary *s);
/* A string metric's text in s (borrowed), or NULL for a number metric. */
const char *sim_metric_text(const struct sim_metric *m, const struct sim_summary *s);

/* ------------------------------------------------------------------------ */
/* A mission's timeline (timeline.csv, GET .../timeline): one row per macro  */
/* step (struct sim_mission_row of core/mission.h), these columns in order   */
/* ------------------------------------------------------------------------ */

enum sim_timeline_type {
	SIM_TIMELINE_REAL,     /* double in the row */
	SIM_TIMELINE_SEGMENT,  /* int in the row: the segment's index */
	SIM_TIMELINE_ACTIVITY, /* text: the segment's activity (not in the row) */
};

struct sim_timeline_column {
	const char *name;  /* the CSV header and JSON key, its unit in its name */
	const char *unit;  /* for people; "" for a fraction or a count */
	const char *label; /* for plot axes */
	int digits;
	enum sim_timeline_type type;
	size_t offset;     /* offsetof(struct sim_mission_row, the field) */
};

int sim_timeline_count(void);
const struct sim_timeline_column *sim_timeline_at(int i);
const struct sim_timeline_column *sim_timeline_find(const char *name);

/* ------------------------------------------------------------------------ */
/* Trust: when a summary should not be taken as a muscle-driven result       */
/* ------------------------------------------------------------------------ */

/* A result is suspect when the peak reserve torque is above this fraction
 * of the peak net joint moment (the muscles could not carry the load) ... */
#define SIM_METRIC_RESERVE_FRACTION_MAX 0.05
/* ... or when the neck tracked the activity worse than this, RMS. */
#define SIM_METRIC_TRACKING_RMS_MAX_DEG 0.5

/* ... or when a muscle is stretched so far that its passive force passes
 * this fraction of its Fmax (a posture at the end of the range) ... */
#define SIM_METRIC_PASSIVE_FRACTION_MAX 0.20
/* ... or when the neck uses more than this share of its strength on
 * average, in extension or flexion (more than anyone holds for minutes). */
#define SIM_METRIC_EFFORT_MEAN_MAX 0.30

#define SIM_METRIC_WARN_LEN 256
#define SIM_METRIC_WARN_MAX 5

/* The warnings of summary s, at most SIM_METRIC_WARN_MAX, written into
 * w[0..n-1]; returns n (0: nothing to say). */
int sim_metric_warnings(const struct sim_summary *s, char w[][SIM_METRIC_WARN_LEN]);

#ifdef __cplusplus
}
#endif

#endif
