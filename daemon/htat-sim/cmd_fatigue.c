/*
 * cmd_fatigue.c -- the htat-sim subcommands of the fatigue model:
 * fatigue-protocol (simulate HTAT's calibration protocol for a muscle group)
 * and calibrate-fatigue (fit F, R, r to a measured %MVC record of it).
 *
 * Both parse their own options, call core/fatigue.c and print one JSON
 * object on stdout.  Bad arguments and bad data print one line naming the
 * argument (or the file and line) and return 2; a file that cannot be read
 * or a failed computation returns 1.  Nothing here keeps state beyond one
 * call or writes any file.
 */
#include "sim.h"
#include "hs.h"

#include <errno.h>
#include <getopt.h>
#include <jansson.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* core/fatigue.c; these move to sim.h (identical prototypes, so both may
 * stay meanwhile). */

static int parse_group(const char *s, enum sim_group *g)
{
	if (strcmp(s, "extensor") == 0)
		*g = SIM_GROUP_EXTENSOR;
	else if (strcmp(s, "flexor") == 0)
		*g = SIM_GROUP_FLEXOR;
	else
		return -1;
	return 0;
}

static const char *group_name(enum sim_group g)
{
	return g == SIM_GROUP_EXTENSOR ? "extensor" : "flexor";
}


/* ---- fatigue-protocol ------------------------------------------------------ */

/* htat-sim fatigue-protocol: see --help.  Returns the exit status (0, 1 on
 * a failed computation, 2 on bad arguments). */
int hs_cmd_fatigue_protocol(int argc, char **argv)
{
	static const char cmd[] = "fatigue-protocol";
	static const struct option opts[] = {{"group", required_argument, 0, 'g'},
					     {"minutes", required_argument, 0, 'm'},
					     {"work", required_argument, 0, 'w'},
					     {"rest", required_argument, 0, 'r'},
					     {"help", no_argument, 0, 'h'},
					     {0, 0, 0, 0}};
	int have_group = 0, c;
	enum sim_group g = SIM_GROUP_EXTENSOR;
	double minutes = 15, work = 7, rest = 3;
	optind = 1;
	opterr = 0;
	while ((c = getopt_long(argc, argv, ":g:m:w:r:h", opts, NULL)) != -1) {
		switch (c) {
		case 'g':
			if (parse_group(optarg, &g) != 0)
				return hs_usage(cmd, "--group: expected extensor or flexor, got '%s'", optarg);
			have_group = 1;
			break;
		case 'm':
			if (hs_parse_double(optarg, &minutes) != 0 || !(minutes > 0 && minutes <= 1440))
				return hs_usage(cmd, "--minutes: expected a duration in (0, 1440], got '%s'", optarg);
			break;
		case 'w':
			if (hs_parse_double(optarg, &work) != 0 || !(work >= 0.01 && work <= 3600))
				return hs_usage(cmd, "--work: expected seconds in [0.01, 3600], got '%s'", optarg);
			break;
		case 'r':
			if (hs_parse_double(optarg, &rest) != 0 || !(rest >= 0 && rest <= 3600))
				return hs_usage(cmd, "--rest: expected seconds in [0, 3600], got '%s'", optarg);
			break;
		case 'h':
			printf("usage: htat-sim fatigue-protocol --group extensor|flexor [--minutes 15]\n"
			       "         [--work 7] [--rest 3]\n"
			       "Simulate HTAT's fatigue calibration protocol with the group's Table 1\n"
			       "parameters (docs/design.md §3.3): --work seconds at full target activation\n"
			       "(a_t = 1), --rest seconds at rest (a_t = 0), repeated for --minutes,\n"
			       "from a fresh muscle (M_A = 1). Prints the parameters, the state at the\n"
			       "end, final_strength_fraction = M_A at the end (the activation a maximal\n"
			       "contraction could reach, as a fraction of the fresh muscle's), and\n"
			       "cycles = the peak activation a = M_A a_t of each contraction.\n");
			return 0;
		case ':':
			return hs_usage(cmd, "%s: expected a value", argv[optind - 1]);
		default:
			return hs_usage(cmd, "unknown option '%s'", argv[optind - 1]);
		}
	}
	if (optind != argc)
		return hs_usage(cmd, "unexpected argument '%s'", argv[optind]);
	if (!have_group)
		return hs_usage(cmd, "--group is required (extensor or flexor)");

	struct sim_fatigue_params p;
	sim_fatigue_params_default(g, &p);
	char err[SIM_ERR_LEN];
	double *peaks = NULL, ma, mf;
	int n = 0;
	if (sim_fatigue_protocol(&p, work, rest, 60 * minutes, &peaks, &n, &ma, &mf, err) != 0)
		return hs_fail(cmd, err);
	json_t *cy = json_array();
	for (int i = 0; cy != NULL && i < n; i++)
		json_array_append_new(cy, json_real(peaks[i]));
	free(peaks);
	json_t *j = json_pack("{s:s, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:{s:f, s:f, s:f}, s:i, s:o}", "group",
			      group_name(g), "F", p.F, "R", p.R, "r", p.r, "LD", p.LD, "rest_at", p.rest_at, "minutes",
			      minutes, "work_s", work, "rest_s", rest, "final_strength_fraction", ma, "final_state", "M_A",
			      ma, "M_F", mf, "M_R", fmax(0.0, 1 - ma - mf), "ncycles", n, "cycles", cy);
	return hs_print_json(j);
}

/* ---- calibrate-fatigue ----------------------------------------------------- */

/* htat-sim calibrate-fatigue: see --help.  Returns the exit status (0; 1
 * when the file cannot be read or the fit fails; 2 on bad arguments or bad
 * data, naming the file and line). */
int hs_cmd_calibrate_fatigue(int argc, char **argv)
{
	static const char cmd[] = "calibrate-fatigue";
	static const struct option opts[] = {{"data", required_argument, 0, 'd'},
					     {"group", required_argument, 0, 'g'},
					     {"seed", required_argument, 0, 's'},
					     {"work", required_argument, 0, 'w'},
					     {"rest", required_argument, 0, 'r'},
					     {"help", no_argument, 0, 'h'},
					     {0, 0, 0, 0}};
	const char *data = NULL;
	int have_group = 0, c;
	enum sim_group g = SIM_GROUP_EXTENSOR;
	unsigned long seed = 1;
	double work = 7, rest = 3;
	optind = 1;
	opterr = 0;
	while ((c = getopt_long(argc, argv, ":d:g:s:w:r:h", opts, NULL)) != -1) {
		switch (c) {
		case 'd':
			data = optarg;
			break;
		case 'g':
			if (parse_group(optarg, &g) != 0)
				return hs_usage(cmd, "--group: expected extensor or flexor, got '%s'", optarg);
			have_group = 1;
			break;
		case 's': {
			char *end;
			errno = 0;
			unsigned long long v = strtoull(optarg, &end, 10);
			if (*optarg == '\0' || *optarg == '-' || *end != '\0' || errno != 0 || v > 4294967295ULL)
				return hs_usage(cmd, "--seed: expected an integer in [0, 4294967295], got '%s'", optarg);
			seed = (unsigned long)v;
			break;
		}
		case 'w':
			if (hs_parse_double(optarg, &work) != 0 || !(work >= 0.01 && work <= 3600))
				return hs_usage(cmd, "--work: expected seconds in [0.01, 3600], got '%s'", optarg);
			break;
		case 'r':
			if (hs_parse_double(optarg, &rest) != 0 || !(rest >= 0 && rest <= 3600))
				return hs_usage(cmd, "--rest: expected seconds in [0, 3600], got '%s'", optarg);
			break;
		case 'h':
			printf("usage: htat-sim calibrate-fatigue --data FILE.csv [--group extensor|flexor]\n"
			       "         [--seed N] [--work 7] [--rest 3]\n"
			       "Fit the fatigue parameters F, R, r (docs/design.md §3.3) to the force of a\n"
			       "subject doing the calibration protocol at maximal effort: --work seconds\n"
			       "of contraction (a_t = 1), --rest seconds of rest (a_t = 0), repeated;\n"
			       "time 0 is the onset of the first contraction. FILE.csv has the header\n"
			       "time_s,percent_mvc and at least 10 rows, times increasing, percents in\n"
			       "[0, 150]. The fit minimises the sum of squared errors between 100 M_A and\n"
			       "the data over the samples in work phases (at rest the model's force is\n"
			       "0), by simulated annealing (GSL, mt19937 seeded with --seed, default 1)\n"
			       "on log F, log R, log r within F, R in [1e-5, 0.1] 1/s and r in [1, 100],\n"
			       "then a BOBYQA polish. It starts from the --group's Table 1 values, or\n"
			       "from the middle of the bounds (F = R = 0.001, r = 10) without --group.\n"
			       "With noise of a few %%MVC, F and r R are well determined; R and r alone\n"
			       "much less (their split rests on the small recovery during contractions).\n");
			return 0;
		case ':':
			return hs_usage(cmd, "%s: expected a value", argv[optind - 1]);
		default:
			return hs_usage(cmd, "unknown option '%s'", argv[optind - 1]);
		}
	}
	if (optind != argc)
		return hs_usage(cmd, "unexpected argument '%s'", argv[optind]);
	if (data == NULL)
		return hs_usage(cmd, "--data is required");

	char err[SIM_ERR_LEN];
	double *t = NULL, *y = NULL;
	int n = 0;
	int rc = sim_fatigue_csv_load(data, &t, &y, &n, err);
	if (rc == SIM_EPARSE || rc == SIM_EINVAL)
		return hs_usage(cmd, "--data: %s", err);
	if (rc != 0)
		return hs_fail(cmd, err);
	struct sim_fatigue_params p;
	sim_fatigue_params_default(have_group ? g : SIM_GROUP_EXTENSOR, &p);
	if (!have_group) {
		p.F = p.R = 1e-3;
		p.r = 10;
	}
	struct sim_fatigue_params start = p;
	double sse;
	int nused;
	rc = sim_fatigue_calibrate(t, y, n, work, rest, seed, &p, &sse, &nused, err);
	free(t);
	free(y);
	if (rc == SIM_EINVAL)
		return hs_usage(cmd, "--data: %s: %s", data, err);
	if (rc != 0)
		return hs_fail(cmd, err);
	json_t *j = json_pack("{s:s, s:o, s:I, s:f, s:f, s:{s:f, s:f, s:f}, s:f, s:f, s:f, s:f, s:f, s:f, s:i, s:i}",
			      "data", data, "group", have_group ? json_string(group_name(g)) : json_null(), "seed",
			      (json_int_t)seed, "work_s", work, "rest_s", rest, "start", "F", start.F, "R", start.R,
			      "r", start.r, "F", p.F, "R", p.R, "r", p.r, "rR", p.r * p.R, "sse", sse,
			      "rmse_percent_mvc", sqrt(sse / nused), "samples", n, "samples_used", nused);
	return hs_print_json(j);
}

/* ---- fatigue-bench ------------------------------------------------------------ */

static int load_model(const char *file, enum sim_fatigue_model m, enum sim_group g, struct sim_fatigue_params *p,
		      char *err)
{
	struct sim_fatigue_params two[2];
	char path[4096];
	if (file == NULL) {
		snprintf(path, sizeof path, "%s/fatigue_models.json", hs_models_dir());
		file = path;
	}
	int rc = sim_fatigue_models_load(file, m, two, err);
	if (rc == 0)
		*p = two[g];
	return rc;
}

/* a number, or null for NaN (never reached) */
static json_t *num_or_null(double v)
{
	return isnan(v) ? json_null() : json_real(v);
}

static json_t *figs_json(const struct sim_fatigue_day_figs *f)
{
	json_t *j = json_object();
	json_object_set_new(j, "loss_5pct_60min", json_real(f->loss_5pct_60min));
	static const char *const k[3] = {"endurance_20pct_s", "endurance_30pct_s", "endurance_50pct_s"};
	static const char *const k1[3] = {"table1_endurance_20pct_s", "table1_endurance_30pct_s",
					  "table1_endurance_50pct_s"};
	for (int i = 0; i < 3; i++) {
		json_object_set_new(j, k[i], num_or_null(f->endurance_s[i]));
		json_object_set_new(j, k1[i], num_or_null(f->endurance_table1_s[i]));
	}
	json_object_set_new(j, "mvc_7s_3s_15min_capacity", json_real(f->mvc_7_3_15min));
	json_object_set_new(j, "failure_8pct_s", num_or_null(f->failure_8pct_s));
	json_object_set_new(j, "endurance_10pct_s", num_or_null(f->endurance_10pct_s));
	json_object_set_new(j, "intermittent_10pct_capacity_7h", json_real(f->int10_cap_7h));
	json_object_set_new(j, "intermittent_14pct_capacity_1h", json_real(f->int14_cap_1h));
	json_object_set_new(j, "intermittent_14pct_capacity_3h", json_real(f->int14_cap_3h));
	json_object_set_new(j, "stand_capacity_30min", json_real(f->stand_cap_30min));
	json_object_set_new(j, "stand_capacity_4h", json_real(f->stand_cap_4h));
	json_object_set_new(j, "stand_fatigued_max_4h", json_real(f->stand_mf_max_4h));
	json_object_set_new(j, "task_2h_capacity", json_real(f->task_capacity_end));
	json_object_set_new(j, "rest_recovered_fraction_5min", num_or_null(f->rest_recovered_5min));
	json_object_set_new(j, "rest_to_95pct_s", num_or_null(f->rest_to_95_s));
	json_object_set_new(j, "score", json_real(sim_fatigue_day_score(f)));
	return j;
}

/* An option's number in (lo, hi] (open_lo) or [lo, hi]: 0, or the usage
 * error naming the option and what it expects (exit 2). */
static int opt_in(const char *cmd, const char *opt, const char *arg, double lo, double hi, int open_lo,
		  const char *what, double *v)
{
	if (hs_parse_double(arg, v) != 0 || !(open_lo ? *v > lo : *v >= lo) || !(*v <= hi))
		return hs_usage(cmd, "%s: expected %s in %c%g, %g], got '%s'", opt, what, open_lo ? '(' : '[', lo, hi,
				arg);
	return 0;
}

/* "D:L,D:L,..." (seconds, percent of strength; L 100 = maximal). */
static int parse_phases(const char *s, struct sim_fatigue_phase *ph, int max, int *n)
{
	*n = 0;
	while (*s) {
		char *end;
		if (*n == max)
			return -1;
		double d = strtod(s, &end);
		if (end == s || *end != ':')
			return -1;
		s = end + 1;
		double l = strtod(s, &end);
		if (end == s || (*end != ',' && *end != '\0'))
			return -1;
		if (!(d > 0 && d <= 86400 && l >= 0 && l <= 100))
			return -1;
		ph[*n].duration_s = d;
		ph[*n].load = l / 100;
		(*n)++;
		s = *end ? end + 1 : end;
	}
	return *n > 0 ? 0 : -1;
}

int hs_cmd_fatigue_bench(int argc, char **argv)
{
	static const char cmd[] = "fatigue-bench";
	static const struct option opts[] = {{"model", required_argument, 0, 'm'},
					     {"group", required_argument, 0, 'g'},
					     {"models-file", required_argument, 0, 'f'},
					     {"protocol", required_argument, 0, 'p'},
					     {"load", required_argument, 0, 'l'},
					     {"on", required_argument, 0, 'o'},
					     {"off", required_argument, 0, 'O'},
					     {"phases", required_argument, 0, 'P'},
					     {"minutes", required_argument, 0, 't'},
					     {"rest-minutes", required_argument, 0, 'R'},
					     {"sample", required_argument, 0, 's'},
					     {"stand-load", required_argument, 0, 'S'},
					     {"help", no_argument, 0, 'h'},
					     {0, 0, 0, 0}};
	enum sim_fatigue_model model = SIM_FATIGUE_MODEL_DAY;
	enum sim_group g = SIM_GROUP_EXTENSOR;
	const char *file = NULL, *proto = "sustained", *phs = NULL;
	double load = 5, on = 10, off = 5, minutes = 60, rest_min = 0, sample = 60, stand = 5;
	int c;
	optind = 1;
	opterr = 0;
	while ((c = getopt_long(argc, argv, ":m:g:f:p:l:o:O:P:t:R:s:S:h", opts, NULL)) != -1) {
		switch (c) {
		case 'm':
			if (sim_fatigue_model_parse(optarg, &model) != 0)
				return hs_usage(cmd, "--model: expected 3cc-day or 3cc-table1, got '%s'", optarg);
			break;
		case 'g':
			if (parse_group(optarg, &g) != 0)
				return hs_usage(cmd, "--group: expected extensor or flexor, got '%s'", optarg);
			break;
		case 'f':
			file = optarg;
			break;
		case 'p':
			if (strcmp(optarg, "sustained") && strcmp(optarg, "intermittent") && strcmp(optarg, "phases") &&
			    strcmp(optarg, "targets"))
				return hs_usage(cmd,
						"--protocol: expected sustained, intermittent, phases or targets, got '%s'",
						optarg);
			proto = optarg;
			break;
		case 'l':
			if (opt_in(cmd, "--load", optarg, 0, 100, 1, "a percent of strength", &load) != 0)
				return HS_EXIT_USAGE;
			break;
		case 'o':
			if (opt_in(cmd, "--on", optarg, 0, 3600, 1, "seconds", &on) != 0)
				return HS_EXIT_USAGE;
			break;
		case 'O':
			if (opt_in(cmd, "--off", optarg, 0, 3600, 0, "seconds", &off) != 0)
				return HS_EXIT_USAGE;
			break;
		case 'P':
			phs = optarg;
			break;
		case 't':
			if (opt_in(cmd, "--minutes", optarg, 0, 10080, 1, "minutes", &minutes) != 0)
				return HS_EXIT_USAGE;
			break;
		case 'R':
			if (opt_in(cmd, "--rest-minutes", optarg, 0, 10080, 0, "minutes", &rest_min) != 0)
				return HS_EXIT_USAGE;
			break;
		case 's':
			if (opt_in(cmd, "--sample", optarg, 0.5, 86400, 0, "seconds", &sample) != 0)
				return HS_EXIT_USAGE;
			break;
		case 'S':
			if (hs_parse_double(optarg, &stand) != 0 || !(stand > 0 && stand < 100))
				return hs_usage(cmd, "--stand-load: expected a percent in (0, 100), got '%s'", optarg);
			break;
		case 'h':
			printf("usage: htat-sim fatigue-bench [--model 3cc-day|3cc-table1] [--group extensor|flexor]\n"
			       "         [--models-file FILE] [--protocol sustained|intermittent|phases|targets]\n"
			       "         [--load P] [--on S --off S] [--phases D:L,...] [--minutes M]\n"
			       "         [--rest-minutes M] [--sample S] [--stand-load P]\n"
			       "The fatigue model alone, one muscle of the group from fresh, through a protocol:\n"
			       "  sustained     a force held at --load percent of the fresh strength (default 5)\n"
			       "  intermittent  --on seconds at a load, --off seconds of rest, the mean --load\n"
			       "  phases        --phases D:L,... seconds at L percent (100 = maximal), repeated\n"
			       "for --minutes (default 60), then --rest-minutes of rest (default 0).  Prints the\n"
			       "model's constants, failure_s (the first time the load could not be held, null if\n"
			       "never), the end state and capacity = 1 - M_F - M_S every --sample seconds.\n"
			       "  targets       the figures of every target of docs/validation.md for the model\n"
			       "(--stand-load: the head-holding muscles' drive when standing, percent, default 5).\n"
			       "Constants from FILE (default $HTAT_MODELS/fatigue_models.json).\n");
			return 0;
		case ':':
			return hs_usage(cmd, "%s: expected a value", argv[optind - 1]);
		default:
			return hs_usage(cmd, "unknown option '%s'", argv[optind - 1]);
		}
	}
	if (optind != argc)
		return hs_usage(cmd, "unexpected argument '%s'", argv[optind]);
	char err[SIM_ERR_LEN];
	struct sim_fatigue_params p;
	int rc = load_model(file, model, g, &p, err);
	if (rc != 0)
		return hs_fail(cmd, err);
	json_t *j = json_pack("{s:s, s:s, s:f, s:f, s:f, s:f}", "model", sim_fatigue_model_name(model), "group",
			      group_name(g), "F", p.F, "R", p.R, "r", p.r, "LD", p.LD);
	if (model == SIM_FATIGUE_MODEL_DAY) {
		json_object_set_new(j, "u_half", json_real(p.u_half));
		json_object_set_new(j, "p", json_real(p.p));
		json_object_set_new(j, "u_f", json_real(p.u_f));
		json_object_set_new(j, "q", json_real(p.q));
		json_object_set_new(j, "Fs", json_real(p.Fs));
		json_object_set_new(j, "Rs", json_real(p.Rs));
		json_object_set_new(j, "s", json_real(p.s));
	} else {
		json_object_set_new(j, "rest_at", json_real(p.rest_at));
	}
	if (strcmp(proto, "targets") == 0) {
		struct sim_fatigue_day_figs f;
		if (sim_fatigue_day_figures(&p, stand / 100, &f, err) != 0) {
			json_decref(j);
			return hs_fail(cmd, err);
		}
		json_object_set_new(j, "stand_load_percent", json_real(stand));
		json_object_set_new(j, "targets", figs_json(&f));
		return hs_print_json(j);
	}
	struct sim_fatigue_phase ph[64];
	int n = 1;
	if (strcmp(proto, "sustained") == 0) {
		ph[0] = (struct sim_fatigue_phase){60 * minutes, load / 100};
	} else if (strcmp(proto, "intermittent") == 0) {
		double l = load * (on + off) / on;
		if (l > 100) {
			json_decref(j);
			return hs_usage(cmd, "--load: a mean of %g %% with --on %g --off %g needs %g %% on", load, on, off,
					l);
		}
		ph[0] = (struct sim_fatigue_phase){on, l / 100};
		ph[1] = (struct sim_fatigue_phase){off, 0};
		n = off > 0 ? 2 : 1;
	} else if (phs == NULL || parse_phases(phs, ph, 64, &n) != 0) {
		json_decref(j);
		return hs_usage(cmd, "--phases: expected D:L,... (seconds > 0, percent in [0, 100]), at most 64");
	}
	struct sim_fatigue_bench b, b2;
	memset(&b2, 0, sizeof b2);
	if (sim_fatigue_bench_run(&p, ph, n, 60 * minutes, NULL, sample, 0, &b, err) != 0) {
		json_decref(j);
		return hs_fail(cmd, err);
	}
	if (rest_min > 0) {
		double s0[3] = {b.ma_end, b.mf_end, b.ms_end};
		struct sim_fatigue_phase rest = {60 * rest_min, 0};
		if (sim_fatigue_bench_run(&p, &rest, 1, 60 * rest_min, s0, sample, 0, &b2, err) != 0) {
			free(b.samples);
			json_decref(j);
			return hs_fail(cmd, err);
		}
	}
	json_t *sa = json_array();
	for (int i = 0; i < b.nsamples; i++)
		json_array_append_new(sa, json_pack("[f,f,f,f]", b.samples[i].t_s, b.samples[i].capacity,
						    b.samples[i].mf, b.samples[i].ms));
	for (int i = 1; i < b2.nsamples; i++)
		json_array_append_new(sa, json_pack("[f,f,f,f]", 60 * minutes + b2.samples[i].t_s,
						    b2.samples[i].capacity, b2.samples[i].mf, b2.samples[i].ms));
	const struct sim_fatigue_bench *e = rest_min > 0 ? &b2 : &b;
	json_object_set_new(j, "protocol", json_string(proto));
	json_object_set_new(j, "failure_s", num_or_null(b.failure_s));
	json_object_set_new(j, "capacity_task_end", json_real(b.capacity_end));
	json_object_set_new(j, "capacity_end", json_real(e->capacity_end));
	json_object_set_new(j, "final_state", json_pack("{s:f, s:f, s:f}", "M_A", e->ma_end, "M_F", e->mf_end, "M_S",
							e->ms_end));
	json_object_set_new(j, "fatigued_max", json_real(fmax(b.mf_max, b2.mf_max)));
	json_object_set_new(j, "samples_columns", json_pack("[s,s,s,s]", "t_s", "capacity", "M_F", "M_S"));
	json_object_set_new(j, "samples", sa);
	free(b.samples);
	free(b2.samples);
	return hs_print_json(j);
}

/* ---- calibrate-day ----------------------------------------------------------------- */

/* The fit's start, per group (an earlier fit's figures): Table 1's F, R,
 * r; recovery falling from r R to R around 3 % (extensors) or 0.6 %
 * (flexors) of drive; phi one half near 6 % or 11 %; a slow pool of time
 * constant one hour (fatigue_day.c sets it). */
static void day_start(enum sim_group g, struct sim_fatigue_params *p)
{
	const int e = g == SIM_GROUP_EXTENSOR;
	sim_fatigue_params_default(g, p);
	p->model = SIM_FATIGUE_MODEL_DAY;
	p->u_half = e ? 0.033 : 0.0059;
	p->p = e ? 7.9 : 17.1;
	p->u_f = e ? 0.058 : 0.106;
	p->q = e ? 1.6 : 2.25;
	p->Rs = 1.0 / 3600;
	p->s = e ? 3.75 : 2.8;
	p->Fs = e ? 1e-4 : 4e-5;
}

int hs_cmd_calibrate_day(int argc, char **argv)
{
	static const char cmd[] = "calibrate-day";
	static const struct option opts[] = {{"stand-load", required_argument, 0, 'S'},
					     {"max-evals", required_argument, 0, 'n'},
					     {"help", no_argument, 0, 'h'},
					     {0, 0, 0, 0}};
	double stand = 5;
	double maxe = 600;
	int c;
	optind = 1;
	opterr = 0;
	while ((c = getopt_long(argc, argv, ":S:n:h", opts, NULL)) != -1) {
		switch (c) {
		case 'S':
			if (hs_parse_double(optarg, &stand) != 0 || !(stand > 0 && stand < 100))
				return hs_usage(cmd, "--stand-load: expected a percent in (0, 100), got '%s'", optarg);
			break;
		case 'n':
			if (hs_parse_double(optarg, &maxe) != 0 || !(maxe >= 1 && maxe <= 100000) || maxe != floor(maxe))
				return hs_usage(cmd, "--max-evals: expected an integer in [1, 100000], got '%s'", optarg);
			break;
		case 'h':
			printf("usage: htat-sim calibrate-day [--stand-load P] [--max-evals N]\n"
			       "Fit the constants of the 3cc-day fatigue model (u_half, p, u_f, q, Fs, s of each\n"
			       "group; F, R, r stay Table 1's, Rs is one hour) to the targets of docs/validation.md on the protocol\n"
			       "bench (htat-sim fatigue-bench --protocol targets), from fixed starts, by NLopt's\n"
			       "Sbplx (deterministic), and print models/fatigue_models.json: both models'\n"
			       "constants with their sources, the fit's figures and score.  --stand-load is\n"
			       "the drive of the head-holding muscles standing without HBE (percent, default\n"
			       "5: the male's largest drive above CMC's floor standing, docs/validation.md).\n");
			return 0;
		case ':':
			return hs_usage(cmd, "%s: expected a value", argv[optind - 1]);
		default:
			return hs_usage(cmd, "unknown option '%s'", argv[optind - 1]);
		}
	}
	if (optind != argc)
		return hs_usage(cmd, "unexpected argument '%s'", argv[optind]);
	char err[SIM_ERR_LEN];
	json_t *t1 = json_object(), *day = json_object(), *fit = json_object();
	/* the extensors first, then the flexors, each from its own start and
	 * the fit's fixed ones (the best wins) */
	for (int i = 0; i < 2; i++) {
		enum sim_group g = i == 0 ? SIM_GROUP_EXTENSOR : SIM_GROUP_FLEXOR;
		const char *gn = group_name(g);
		struct sim_fatigue_params p;
		sim_fatigue_params_default(g, &p);
		json_object_set_new(t1, gn, json_pack("{s:f, s:f, s:f, s:f, s:f}", "F", p.F, "R", p.R, "r", p.r, "LD",
						      p.LD, "rest_at", p.rest_at));
		day_start(g, &p);
		double score;
		if (sim_fatigue_day_fit(&p, stand / 100, (int)maxe, &score, err) != 0) {
			json_decref(t1), json_decref(day), json_decref(fit);
			return hs_fail(cmd, err);
		}
		json_object_set_new(day, gn, json_pack("{s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f}", "F", p.F,
						       "R", p.R, "r", p.r, "LD", p.LD, "u_half", p.u_half, "p", p.p,
						       "u_f", p.u_f, "q", p.q, "Fs", p.Fs, "Rs", p.Rs, "s", p.s));
		struct sim_fatigue_day_figs f;
		if (sim_fatigue_day_figures(&p, stand / 100, &f, err) != 0) {
			json_decref(t1), json_decref(day), json_decref(fit);
			return hs_fail(cmd, err);
		}
		json_object_set_new(fit, gn, figs_json(&f));
	}
	json_t *j = json_pack(
		"{s:s, s:s, s:{s:o, s:o}, s:{s:s, s:f, s:i, s:o}}", "format", "htat-fatigue-models/1", "attribution",
		"3cc-table1: HTAT Table 1 (F, R per group fitted to endurance times at 10-90 % MVC, Frey-Law, Looft & "
		"Heitsman 2012, J Biomech 45:1803; r, the rest recovery multiplier, Looft, Herkert & Frey-Law 2018, J "
		"Biomech 77:16). 3cc-day: Table 1's F, R, r; u_half, p (the load-dependent recovery, after Xia's variable "
		"recovery rate) and Fs, Rs (a slow pool) fitted by `htat-sim calibrate-day` to the targets of "
		"docs/validation.md: Sjogaard et al. 1986 (Acta Physiol Scand 128:475, 5 % MVC for 60 min: -12 %); "
		"Jorgensen et al. 1988 (Eur J Appl Physiol 57:316, intermittent 10 s / 5 s at 10 and 14 %); Bjorksten & "
		"Jonsson 1977 (Scand J Work Environ Health 3:23, 60-min limits); Carroll, Taylor & Gandevia 2017 (J Appl "
		"Physiol 122:1068) and Davies & White 1982 (J Appl Physiol 53:236, recovery on two time scales).",
		"models", "3cc-table1", t1, "3cc-day", day, "fit", "command", "htat-sim calibrate-day", "stand_load_percent",
		stand, "max_evals", (int)maxe, "figures", fit);
	return hs_print_json(j);
}
