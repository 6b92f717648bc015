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

/* cmd_run.c */
int htat_cmd_run(int argc, char **argv);

/* cmd_activity.c */
int htat_cmd_derive_activity(int argc, char **argv);

/* cmd_fatigue.c */
int htat_cmd_fatigue_protocol(int argc, char **argv);
int htat_cmd_calibrate_fatigue(int argc, char **argv);

#endif
