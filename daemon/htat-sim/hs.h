/*
 * hs.h -- the htat-sim tool's subcommands and the helpers they share
 * (prefix hs_).  htat-sim is core's command line: it links core/ and
 * nothing of htatd.
 *
 * Each takes the subcommand's argc/argv (argv[0] is the subcommand name),
 * prints JSON on stdout, and returns the exit status: 0 success, 1 failure
 * of a computation or a file, 2 bad arguments (after printing one line that
 * names the argument, "htat-sim CMD: ... (see 'htat-sim CMD --help')").
 */
#ifndef HTAT_HS_H
#define HTAT_HS_H

#include <jansson.h>

#define HS_EXIT_USAGE 2

/* cli.c -- shared by the subcommands */
/* "htat-sim CMD: message (see 'htat-sim CMD --help')" on stderr; returns 2. */
int hs_usage(const char *cmd, const char *fmt, ...)
#if defined(__GNUC__)
	__attribute__((format(printf, 2, 3)))
#endif
	;
/* "htat-sim CMD: msg" on stderr; returns 1. */
int hs_fail(const char *cmd, const char *msg);
/* A whole string as a finite double: 0, or -1. */
int hs_parse_double(const char *s, double *out);
/* "a,b,c" as exactly n finite doubles: 0, or -1. */
int hs_parse_list(const char *s, double *out, int n);
/* An importer message (SIM_ERR_LEN bytes, rewritten in place) with the
 * options' C names (opts.stature_m, ...) replaced by import-osim's flags
 * (--stature, ...); returns msg. */
char *hs_osim_flags(char *msg);
/* The flag of run, model and strength that gives setup field f ("hbe.com_m[1]"
 * -> "--hbe-com"), or NULL. */
const char *hs_field_flag(const char *f);
/* $HTAT_MODELS, or the compiled-in models directory. */
const char *hs_models_dir(void);
/* Print j indented on stdout and release it; the exit status. */
int hs_print_json(json_t *j);
/* The same into path (atomically) when path is not NULL, else on stdout. */
int hs_output_json(const char *cmd, json_t *j, const char *path);

/* cmd_run.c */
int hs_cmd_run(int argc, char **argv);

/* cmd_activity.c */
int hs_cmd_derive_activity(int argc, char **argv);

/* cmd_population.c */
int hs_cmd_derive_population(int argc, char **argv);
int hs_cmd_sample_population(int argc, char **argv);

/* cmd_frames.c */
int hs_cmd_frames(int argc, char **argv);

/* cmd_fatigue.c */
int hs_cmd_fatigue_protocol(int argc, char **argv);
int hs_cmd_calibrate_fatigue(int argc, char **argv);
int hs_cmd_fatigue_bench(int argc, char **argv);
int hs_cmd_calibrate_day(int argc, char **argv);

#endif
