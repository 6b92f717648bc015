/*
 * sim_cmds.h -- htat-sim subcommands that live in their own files.
 *
 * Each takes the subcommand's argc/argv (argv[0] is the subcommand name),
 * prints JSON on stdout, and returns the exit status: 0 success, 1 failure
 * of a computation or a file, 2 bad arguments (after printing one line that
 * names the argument, "htat-sim CMD: ... (see 'htat-sim CMD --help')").
 */
#ifndef HTAT_SIM_CMDS_H
#define HTAT_SIM_CMDS_H

#include <jansson.h>

#define CLI_EXIT_USAGE 2

/* cli.c -- shared by the subcommands */
/* "htat-sim CMD: message (see 'htat-sim CMD --help')" on stderr; returns 2. */
int cli_usage(const char *cmd, const char *fmt, ...)
#if defined(__GNUC__)
	__attribute__((format(printf, 2, 3)))
#endif
	;
/* "htat-sim CMD: msg" on stderr; returns 1. */
int cli_fail(const char *cmd, const char *msg);
/* A whole string as a finite double: 0, or -1. */
int cli_parse_double(const char *s, double *out);
/* "a,b,c" as exactly n finite doubles: 0, or -1. */
int cli_parse_list(const char *s, double *out, int n);
/* $HTAT_MODELS, or the compiled-in models directory. */
const char *cli_models_dir(void);
/* Print j indented on stdout and release it; the exit status. */
int cli_print_json(json_t *j);
/* The same into path (atomically) when path is not NULL, else on stdout. */
int cli_output_json(const char *cmd, json_t *j, const char *path);

/* cmd_run.c */
int htat_cmd_run(int argc, char **argv);

/* cmd_activity.c */
int htat_cmd_derive_activity(int argc, char **argv);

/* cmd_fatigue.c */
int htat_cmd_fatigue_protocol(int argc, char **argv);
int htat_cmd_calibrate_fatigue(int argc, char **argv);

#endif
