/*
 * test_wk_slurm.c -- the Slurm executor (daemon/exec/ex_slurm.c, ex.h)
 * against fake sbatch, squeue, scontrol and scancel: /bin/sh scripts in a
 * temporary bin_dir that record their arguments and print canned answers
 * from files beside them.  Covered: the job script (its #SBATCH lines, the
 * quoting of paths with a space and a quote, and running it), sbatch's
 * arguments and --parsable answers, squeue and `scontrol -o` parsing, jobs
 * Slurm no longer knows, every verdict, progress files with a partial last
 * line, a command that hangs (killed at the limit), a missing command; and
 * the same executor through ex.h: a run started, polled to its progress
 * and its end with results, re-attached runs that are cancelled (scancel),
 * requeued (NODE_FAIL) or have a malformed job id.
 *
 * With HTAT_SLURM_CONF naming the slurm.conf of a running cluster
 * (tests/slurm/cluster.sh start DIR) and HTAT_SIM the simulator, one more
 * test runs real jobs: a prone run to EX_DONE and its results, a cancelled
 * job, and the overhead per run against htat-sim run directly (printed).
 * Without them that test is a TAP skip ("ok N - name # SKIP reason"):
 * cmocka 1.1's skip() prints "not ok", which tests/run.sh counts as failed.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "slurp.h"
#include "summary_ok.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "ex_int.h"
#include "q.h"
#include "skip.h"

struct fx {
	char root[256];      /* the temporary directory of this run of the tests */
	char bin[PATH_MAX];  /* the fake commands */
	char data[PATH_MAX]; /* their canned answers and recorded arguments */
};

/* Write text to path. */
static void put(const char *path, const char *text)
{
	FILE *f = fopen(path, "wb");
	assert_non_null(f);
	size_t len = strlen(text);
	assert_int_equal(fwrite(text, 1, len, f), len);
	assert_int_equal(fclose(f), 0);
}

/* dir/name into buf (PATH_MAX). */
static const char *in(const char *dir, const char *name, char *buf)
{
	snprintf(buf, PATH_MAX, "%s/%s", dir, name);
	return buf;
}

/* Set the fake's canned file name (e.g. "sbatch.out") to text; NULL removes it. */
static void canned(const struct fx *fx, const char *name, const char *text)
{
	char p[PATH_MAX];
	in(fx->data, name, p);
	if (text)
		put(p, text);
	else
		unlink(p);
}

/* What the fakes recorded in file name (malloc'd; "" when nothing). */
static char *recorded(const struct fx *fx, const char *name)
{
	char p[PATH_MAX];
	char *s = slurp(in(fx->data, name, p));
	return s ? s : strdup("");
}

/* Forget every canned answer and recording. */
static void reset(const struct fx *fx)
{
	static const char *const names[] = {"sbatch", "squeue", "scontrol", "scancel"};
	static const char *const kinds[] = {"out", "err", "rc", "sleep", "args", "calls", "sleeppid"};
	char p[PATH_MAX], f[64];
	for (int i = 0; i < 4; i++)
		for (int k = 0; k < 7; k++) {
			snprintf(f, sizeof f, "%s.%s", names[i], kinds[k]);
			unlink(in(fx->data, f, p));
		}
	for (int id = 0; id < 100; id++) {
		snprintf(f, sizeof f, "scontrol.job.%d", id);
		unlink(in(fx->data, f, p));
	}
}

/* The fake command: NAME.args gets its arguments one a line (NAME.calls
 * every call's, space-separated), it sleeps NAME.sleep seconds, prints
 * NAME.out and NAME.err and exits NAME.rc.  scontrol answers
 * `-o show job ID` from scontrol.job.ID or else says the id is invalid. */
static const char fake_body[] = "#!/bin/sh\n"
                                "n=${0##*/}\n"
                                "printf '%s\\n' \"$@\" >\"$D/$n.args\"\n"
                                "echo \"$*\" >>\"$D/$n.calls\"\n"
                                "if [ -f \"$D/$n.sleep\" ]; then\n"
                                "  sleep \"$(cat \"$D/$n.sleep\")\" & echo $! >\"$D/$n.sleeppid\"; wait $!\n"
                                "fi\n"
                                "if [ \"$n\" = scontrol ] && [ $# -eq 4 ] && [ \"$1 $2 $3\" = '-o show job' ]; then\n"
                                "  if [ -f \"$D/scontrol.job.$4\" ]; then cat \"$D/scontrol.job.$4\"; exit 0; fi\n"
                                "  if [ ! -f \"$D/scontrol.rc\" ]; then\n"
                                "    echo 'slurm_load_jobs error: Invalid job id specified' >&2; exit 1\n"
                                "  fi\n"
                                "fi\n"
                                "[ -f \"$D/$n.out\" ] && cat \"$D/$n.out\"\n"
                                "[ -f \"$D/$n.err\" ] && cat \"$D/$n.err\" >&2\n"
                                "exit $(cat \"$D/$n.rc\" 2>/dev/null || echo 0)\n";

/* Write the fake named name into fx->bin. */
static void make_fake(const struct fx *fx, const char *name)
{
	char p[PATH_MAX], text[4096];
	snprintf(text, sizeof text, "#!/bin/sh\nD='%s'\n%s", fx->data, fake_body + strlen("#!/bin/sh\n"));
	in(fx->bin, name, p);
	put(p, text);
	assert_int_equal(chmod(p, 0755), 0);
}

static int group_setup(void **state)
{
	struct fx *fx = calloc(1, sizeof *fx);
	if (fx == NULL)
		return -1;
	const char *tmp = getenv("TMPDIR");
	snprintf(fx->root, sizeof fx->root, "%s/test_wk_slurm.XXXXXX", tmp && *tmp ? tmp : "/tmp");
	if (mkdtemp(fx->root) == NULL)
		return -1;
	snprintf(fx->bin, sizeof fx->bin, "%s/bin", fx->root);
	snprintf(fx->data, sizeof fx->data, "%s/fake", fx->root);
	if (mkdir(fx->bin, 0755) != 0 || mkdir(fx->data, 0755) != 0)
		return -1;
	*state = fx;
	return 0;
}

static int group_teardown(void **state)
{
	struct fx *fx = *state;
	int rc = base_remove_dir(fx->root);
	free(fx);
	return rc;
}

/* All four fakes and an executor on them (with partition, account, time,
 * memory and models set when full). */
static struct ex_slurm *fake_slurm(const struct fx *fx, int full)
{
	static const char *const names[] = {"sbatch", "squeue", "scontrol", "scancel"};
	for (int i = 0; i < 4; i++)
		make_fake(fx, names[i]);
	reset(fx);
	struct ex_slurm_config c = {.poll_s = 3};
	snprintf(c.bin_dir, sizeof c.bin_dir, "%s", fx->bin);
	snprintf(c.sim_path, sizeof c.sim_path, "%s/sim dir/htat'sim", fx->root);
	if (full) {
		snprintf(c.partition, sizeof c.partition, "short");
		snprintf(c.account, sizeof c.account, "neck-lab");
		c.time_limit_min = 30;
		c.mem_mb = 1500;
		snprintf(c.models_dir, sizeof c.models_dir, "%s/mod els/it's", fx->root);
	}
	char err[BASE_ERR_LEN] = "";
	struct ex_slurm *s = ex_slurm_new(&c, err);
	if (s == NULL)
		print_error("%s\n", err);
	assert_non_null(s);
	return s;
}

/* A missing command fails ex_slurm_new with its name; a bad config too. */
static void test_new_missing_command(void **state)
{
	struct fx *fx = *state;
	struct ex_slurm_config c = {.poll_s = 1};
	char err[BASE_ERR_LEN] = "", p[PATH_MAX];
	snprintf(c.sim_path, sizeof c.sim_path, "/usr/bin/htat-sim");
	snprintf(c.bin_dir, sizeof c.bin_dir, "%s/partial", fx->root);
	assert_int_equal(mkdir(c.bin_dir, 0755), 0);
	assert_null(ex_slurm_new(&c, err));
	assert_non_null(strstr(err, "sbatch"));
	put(in(c.bin_dir, "sbatch", p), "#!/bin/sh\n");
	chmod(p, 0755);
	put(in(c.bin_dir, "squeue", p), "#!/bin/sh\n");
	chmod(p, 0755);
	put(in(c.bin_dir, "scancel", p), "#!/bin/sh\n");
	chmod(p, 0755);
	assert_null(ex_slurm_new(&c, err));
	assert_non_null(strstr(err, "scontrol"));
	put(in(c.bin_dir, "scontrol", p), "#!/bin/sh\n");
	assert_null(ex_slurm_new(&c, err)); /* not executable */
	assert_non_null(strstr(err, "scontrol"));
	chmod(p, 0755);
	struct ex_slurm *s = ex_slurm_new(&c, err);
	assert_non_null(s);
	assert_int_equal(ex_slurm_poll_s(s), 1);
	ex_slurm_free(s);
	ex_slurm_free(NULL);

	/* $PATH is searched when bin_dir is "" */
	char *old = getenv("PATH") ? strdup(getenv("PATH")) : NULL;
	setenv("PATH", "/nonexistent:/also/not", 1);
	struct ex_slurm_config cp = c;
	cp.bin_dir[0] = '\0';
	assert_null(ex_slurm_new(&cp, err));
	assert_non_null(strstr(err, "sbatch"));
	assert_non_null(strstr(err, "PATH"));
	setenv("PATH", c.bin_dir, 1);
	cp.poll_s = 0;
	s = ex_slurm_new(&cp, err);
	assert_non_null(s);
	assert_int_equal(ex_slurm_poll_s(s), 5);
	ex_slurm_free(s);
	if (old) {
		setenv("PATH", old, 1);
		free(old);
	}

	struct ex_slurm_config bad = c;
	snprintf(bad.partition, sizeof bad.partition, "debug --uid=0");
	assert_null(ex_slurm_new(&bad, err));
	bad = c;
	bad.poll_s = -1;
	assert_null(ex_slurm_new(&bad, err));
	bad = c;
	bad.sim_path[0] = '\0';
	assert_null(ex_slurm_new(&bad, err));
	assert_null(ex_slurm_new(NULL, err));
}

/* The job script: #SBATCH lines, quoting, and what it does when run. */
static void test_submit_script(void **state)
{
	struct fx *fx = *state;
	struct ex_slurm *s = fake_slurm(fx, 1);
	char dir[PATH_MAX], p[PATH_MAX], err[BASE_ERR_LEN] = "", jobid[EX_JOBID_LEN] = "";
	snprintf(dir, sizeof dir, "%s/runs/it's a dir/7", fx->root);
	canned(fx, "sbatch.out", "4242\n");
	int rc = ex_slurm_submit(s, 7, dir, "{\"activity\": \"prone\"}\n", jobid, err);
	if (rc != 0)
		print_error("%s\n", err);
	assert_int_equal(rc, 0);
	assert_string_equal(jobid, "4242");

	char *args = recorded(fx, "sbatch.args");
	char want[2 * PATH_MAX];
	snprintf(want, sizeof want, "--parsable\n%s/job.sh\n", dir);
	assert_string_equal(args, want);
	free(args);

	struct stat st;
	assert_int_equal(stat(dir, &st), 0);
	assert_int_equal(st.st_mode & 0777, 0700);
	assert_int_equal(stat(in(dir, "job.sh", p), &st), 0);
	assert_int_equal(st.st_mode & 0777, 0700);
	assert_int_equal(stat(in(dir, "setup.json", p), &st), 0);
	assert_int_equal(st.st_mode & 0777, 0600);
	char *setup = slurp(p);
	assert_string_equal(setup, "{\"activity\": \"prone\"}\n");
	free(setup);

	char *job = slurp(in(dir, "job.sh", p));
	assert_non_null(job);
	char q[PATH_MAX]; /* the run directory as quoted: ' becomes '\'' */
	snprintf(q, sizeof q, "%s/runs/it'\\''s a dir/7", fx->root);
	char line[3 * PATH_MAX];
	assert_int_equal(strncmp(job, "#!/bin/sh\n", 10), 0);
	assert_non_null(strstr(job, "\n#SBATCH --job-name=htat-7\n"));
	snprintf(line, sizeof line, "\n#SBATCH --output='%s/slurm.out'\n", q);
	assert_non_null(strstr(job, line));
	snprintf(line, sizeof line, "\n#SBATCH --chdir='%s'\n", q);
	assert_non_null(strstr(job, line));
	assert_non_null(strstr(job, "\n#SBATCH --partition=short\n"));
	assert_non_null(strstr(job, "\n#SBATCH --account=neck-lab\n"));
	assert_non_null(strstr(job, "\n#SBATCH --time=30\n"));
	assert_non_null(strstr(job, "\n#SBATCH --mem=1500M\n"));
	assert_non_null(strstr(job, "\n#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n"));
	assert_non_null(strstr(job, "\nexec 3>>progress\n"));
	snprintf(line, sizeof line, "\nHTAT_MODELS='%s/mod els/it'\\''s'\nexport HTAT_MODELS\n", fx->root);
	assert_non_null(strstr(job, line));
	snprintf(line, sizeof line,
	         "\nexec '%s/sim dir/htat'\\''sim' run --setup setup.json --out out --progress-fd 3 >stdout.log "
	         "2>stderr.log\n",
	         fx->root);
	assert_non_null(strstr(job, line));
	/* every #SBATCH line comes before the first command (sbatch stops reading there) */
	const char *last = strstr(job, "#SBATCH --cpus-per-task");
	const char *cmd = strstr(job, "\ncd ");
	assert_true(last != NULL && cmd != NULL && last < cmd);
	free(job);

	/* run the script as Slurm would (from elsewhere): a fake simulator in
	 * the quoted path sees its arguments, the directory, the models */
	char simdir[PATH_MAX], sim[PATH_MAX];
	snprintf(simdir, sizeof simdir, "%s/sim dir", fx->root);
	assert_int_equal(mkdir(simdir, 0755), 0);
	put(in(simdir, "htat'sim", sim), "#!/bin/sh\n"
	                                 "printf '%s\\n' \"$@\" >args\n"
	                                 "pwd >cwd\n"
	                                 "echo \"$HTAT_MODELS\" >models\n"
	                                 "echo 'progress 0.5' >&3\n"
	                                 "echo 'progress 0.7' >&3\n"
	                                 "printf 'progress 0.8' >&3\n"
	                                 "echo out-text\n"
	                                 "echo err-text >&2\n");
	chmod(sim, 0755);
	char cmdline[PATH_MAX + 64];
	snprintf(cmdline, sizeof cmdline, "cd / && /bin/sh \"$JOB\"");
	setenv("JOB", in(dir, "job.sh", p), 1);
	assert_int_equal(system(cmdline), 0);
	char *a = slurp(in(dir, "args", p));
	assert_string_equal(a, "run\n--setup\nsetup.json\n--out\nout\n--progress-fd\n3\n");
	free(a);
	a = slurp(in(dir, "cwd", p));
	snprintf(want, sizeof want, "%s\n", dir);
	assert_string_equal(a, want);
	free(a);
	a = slurp(in(dir, "models", p));
	snprintf(want, sizeof want, "%s/mod els/it's\n", fx->root);
	assert_string_equal(a, want);
	free(a);
	a = slurp(in(dir, "stdout.log", p));
	assert_string_equal(a, "out-text\n");
	free(a);
	a = slurp(in(dir, "stderr.log", p));
	assert_string_equal(a, "err-text\n");
	free(a);
	double v = -1;
	assert_int_equal(ex_slurm_progress(dir, &v), 1);
	assert_true(v == 0.7); /* "progress 0.8" has no '\n' yet */

	/* a second submission empties progress and removes out/ */
	assert_int_equal(mkdir(in(dir, "out", p), 0700), 0);
	put(in(p, "summary.json", want), "{}");
	canned(fx, "sbatch.out", "4243\n");
	assert_int_equal(ex_slurm_submit(s, 7, dir, "{}", jobid, err), 0);
	assert_string_equal(jobid, "4243");
	assert_int_equal(access(in(dir, "out", p), F_OK), -1);
	assert_int_equal(ex_slurm_progress(dir, &v), 0);
	ex_slurm_free(s);
}

/* A config without partition, account, limits or models: no such lines. */
static void test_submit_minimal(void **state)
{
	struct fx *fx = *state;
	struct ex_slurm *s = fake_slurm(fx, 0);
	char dir[PATH_MAX], p[PATH_MAX], err[BASE_ERR_LEN] = "", jobid[EX_JOBID_LEN] = "";
	snprintf(dir, sizeof dir, "%s/runs/plain/a/b", fx->root);
	canned(fx, "sbatch.out", "17;cluster-west\n");
	assert_int_equal(ex_slurm_submit(s, 123456789012LL, dir, "{}", jobid, err), 0);
	assert_string_equal(jobid, "17");
	char *job = slurp(in(dir, "job.sh", p));
	assert_non_null(strstr(job, "#SBATCH --job-name=htat-123456789012\n"));
	assert_null(strstr(job, "--partition"));
	assert_null(strstr(job, "--account"));
	assert_null(strstr(job, "--time"));
	assert_null(strstr(job, "--mem"));
	assert_null(strstr(job, "HTAT_MODELS"));
	free(job);

	/* a relative run directory becomes absolute in the script */
	char cwd[PATH_MAX];
	assert_non_null(getcwd(cwd, sizeof cwd));
	assert_int_equal(chdir(fx->root), 0);
	canned(fx, "sbatch.out", "18\n");
	int rc = ex_slurm_submit(s, 2, "runs/relative", "{}", jobid, err);
	assert_int_equal(chdir(cwd), 0);
	assert_int_equal(rc, 0);
	snprintf(dir, sizeof dir, "%s/runs/relative", fx->root);
	job = slurp(in(dir, "job.sh", p));
	char line[2 * PATH_MAX];
	snprintf(line, sizeof line, "#SBATCH --chdir='%s'\n", dir);
	assert_non_null(strstr(job, line));
	free(job);

	/* a path with a line break cannot go into the script */
	snprintf(dir, sizeof dir, "%s/runs/bad\nname", fx->root);
	assert_int_equal(ex_slurm_submit(s, 3, dir, "{}", jobid, err), -EINVAL);
	ex_slurm_free(s);
}

/* sbatch's answers: warnings, a failure with its message, the controller
 * down, no job id. */
static void test_submit_answers(void **state)
{
	struct fx *fx = *state;
	struct ex_slurm *s = fake_slurm(fx, 0);
	char dir[PATH_MAX], err[BASE_ERR_LEN] = "", jobid[EX_JOBID_LEN] = "";
	snprintf(dir, sizeof dir, "%s/runs/answers", fx->root);

	canned(fx, "sbatch.out", "  99  \n\n");
	canned(fx, "sbatch.err", "sbatch: warning: something harmless\n");
	assert_int_equal(ex_slurm_submit(s, 1, dir, "{}", jobid, err), 0);
	assert_string_equal(jobid, "99");

	canned(fx, "sbatch.out", NULL);
	canned(fx, "sbatch.err",
	       "sbatch: error: Batch job submission failed: Invalid account or account/partition "
	       "combination specified\n");
	canned(fx, "sbatch.rc", "1");
	strcpy(jobid, "unchanged");
	assert_int_equal(ex_slurm_submit(s, 1, dir, "{}", jobid, err), -EIO);
	assert_non_null(strstr(err, "sbatch"));
	assert_non_null(strstr(err, "exit 1"));
	assert_non_null(strstr(err, "Invalid account"));
	assert_string_equal(jobid, "unchanged");

	canned(fx, "sbatch.err",
	       "sbatch: error: Batch job submission failed: Unable to contact slurm controller "
	       "(connect failure)\n");
	assert_int_equal(ex_slurm_submit(s, 1, dir, "{}", jobid, err), -EAGAIN);
	assert_non_null(strstr(err, "Unable to contact"));

	canned(fx, "sbatch.err", NULL);
	canned(fx, "sbatch.rc", NULL);
	canned(fx, "sbatch.out", "");
	assert_int_equal(ex_slurm_submit(s, 1, dir, "{}", jobid, err), -EPROTO);
	canned(fx, "sbatch.out", "Submitted batch job 12\n");
	assert_int_equal(ex_slurm_submit(s, 1, dir, "{}", jobid, err), -EPROTO);
	assert_non_null(strstr(err, "Submitted batch job"));
	canned(fx, "sbatch.out", "12x;c\n");
	assert_int_equal(ex_slurm_submit(s, 1, dir, "{}", jobid, err), -EPROTO);
	ex_slurm_free(s);
}

/* One scontrol -o line (shortened) for job id. */
static void scontrol_line(const struct fx *fx, int id, const char *state, const char *reason, const char *exitcode)
{
	char name[64], text[2048];
	snprintf(name, sizeof name, "scontrol.job.%d", id);
	snprintf(text, sizeof text,
	         "JobId=%d JobName=htat-%d UserId=u(1000) GroupId=g(1000) MCS_label=N/A Priority=4294901758 "
	         "Nice=0 Account=(null) QOS=(null) JobState=%s Reason=%s Dependency=(null) Requeue=1 Restarts=0 "
	         "BatchFlag=1 Reboot=0 ExitCode=%s RunTime=00:00:01 TimeLimit=UNLIMITED Command=/runs/a b/job.sh "
	         "WorkDir=/runs/a JobState=BOGUS b StdOut=/runs/a b/slurm.out Power= \n",
	         id, id, state, reason, exitcode);
	canned(fx, name, text);
}

/* squeue for all, scontrol for those it no longer lists or lists final. */
static void test_query(void **state)
{
	struct fx *fx = *state;
	struct ex_slurm *s = fake_slurm(fx, 0);
	canned(fx, "squeue.out",
	       "11|RUNNING|None\n"
	       "12|PENDING|Resources\n"
	       "17|CANCELLED|None\n"
	       "99|RUNNING|None\n"
	       "garbage line\n"
	       "16|COMPLETING|None");
	scontrol_line(fx, 13, "COMPLETED", "None", "0:0");
	scontrol_line(fx, 14, "FAILED", "NonZeroExitCode", "3:0");
	scontrol_line(fx, 17, "CANCELLED", "None", "0:15");
	struct ex_slurm_job jobs[7];
	memset(jobs, 0, sizeof jobs);
	const char *ids[] = {"11", "12", "13", "14", "15", "16", "17"};
	for (int i = 0; i < 7; i++)
		snprintf(jobs[i].jobid, sizeof jobs[i].jobid, "%s", ids[i]);
	char err[BASE_ERR_LEN] = "";
	int rc = ex_slurm_query(s, jobs, 7, err);
	if (rc != 0)
		print_error("%s\n", err);
	assert_int_equal(rc, 0);
	char *args = recorded(fx, "squeue.args");
	assert_string_equal(args, "-h\n-j\n11,12,13,14,15,16,17\n-o\n%i|%T|%r\n");
	free(args);
	char *calls = recorded(fx, "scontrol.calls");
	assert_string_equal(calls, "-o show job 13\n-o show job 14\n-o show job 15\n-o show job 17\n");
	free(calls);
	assert_string_equal(jobs[0].state, "RUNNING");
	assert_string_equal(jobs[0].reason, "");
	assert_string_equal(jobs[1].state, "PENDING");
	assert_string_equal(jobs[1].reason, "Resources");
	assert_string_equal(jobs[2].state, "COMPLETED");
	assert_int_equal(jobs[2].exit_code, 0);
	assert_int_equal(jobs[2].signal, 0);
	assert_string_equal(jobs[3].state, "FAILED");
	assert_string_equal(jobs[3].reason, "NonZeroExitCode");
	assert_int_equal(jobs[3].exit_code, 3);
	assert_string_equal(jobs[4].state, "UNKNOWN");
	assert_string_equal(jobs[5].state, "COMPLETING");
	assert_string_equal(jobs[6].state, "CANCELLED");
	assert_int_equal(jobs[6].signal, 15);
	for (int i = 0; i < 7; i++)
		assert_int_equal(ex_slurm_final(jobs[i].state), i >= 2 && i != 5);
	ex_slurm_free(s);
}

/* squeue fails for ids it does not know at all; other failures are errors
 * that leave the jobs alone. */
static void test_query_failures(void **state)
{
	struct fx *fx = *state;
	struct ex_slurm *s = fake_slurm(fx, 0);
	struct ex_slurm_job jobs[2];
	memset(jobs, 0, sizeof jobs);
	strcpy(jobs[0].jobid, "21");
	strcpy(jobs[1].jobid, "22");
	char err[BASE_ERR_LEN] = "";

	canned(fx, "squeue.err", "slurm_load_jobs error: Invalid job id specified\n");
	canned(fx, "squeue.rc", "1");
	scontrol_line(fx, 21, "TIMEOUT", "TimeLimit", "0:15");
	assert_int_equal(ex_slurm_query(s, jobs, 2, err), 0);
	assert_string_equal(jobs[0].state, "TIMEOUT");
	assert_string_equal(jobs[0].reason, "TimeLimit");
	assert_string_equal(jobs[1].state, "UNKNOWN");

	memset(jobs[0].state, 0, sizeof jobs[0].state);
	memset(jobs[1].state, 0, sizeof jobs[1].state);
	canned(fx, "squeue.err", "squeue: error: Unable to contact slurm controller (connect failure)\n");
	assert_int_equal(ex_slurm_query(s, jobs, 2, err), -EAGAIN);
	assert_non_null(strstr(err, "squeue"));
	assert_string_equal(jobs[0].state, "");
	assert_string_equal(jobs[1].state, "");

	/* scontrol down for the second job: nothing becomes UNKNOWN */
	canned(fx, "squeue.err", NULL);
	canned(fx, "squeue.rc", NULL);
	canned(fx, "squeue.out", "");
	canned(fx, "scontrol.rc", "1");
	canned(fx, "scontrol.err", "scontrol: error: Socket timed out on send/recv operation\n");
	assert_int_equal(ex_slurm_query(s, jobs, 2, err), -EAGAIN);
	assert_non_null(strstr(err, "scontrol"));
	assert_string_equal(jobs[1].state, "");

	strcpy(jobs[1].jobid, "22,23");
	assert_int_equal(ex_slurm_query(s, jobs, 2, err), -EINVAL);
	strcpy(jobs[1].jobid, "-x");
	assert_int_equal(ex_slurm_query(s, jobs, 2, err), -EINVAL);
	strcpy(jobs[1].jobid, "22_3");
	canned(fx, "scontrol.rc", NULL);
	canned(fx, "scontrol.err", NULL);
	assert_int_equal(ex_slurm_query(s, jobs, 2, err), 0);
	assert_int_equal(ex_slurm_query(s, jobs, 0, err), 0);
	ex_slurm_free(s);
}

/* Every state of the issue and a few more to their verdicts. */
static void test_verdicts(void **state)
{
	(void)state;
	static const struct {
		const char *state;
		int code, sig;
		enum ex_verdict v;
		const char *reason;
		const char *in_message;
	} cases[] = {
	    {"COMPLETED", 0, 0, EX_DONE, "", "COMPLETED"},
	    {"COMPLETED", 2, 0, EX_FAILED, "nonzero_exit", "exit code 2"},
	    {"FAILED", 1, 0, EX_FAILED, "nonzero_exit", "FAILED"},
	    {"FAILED", 0, 9, EX_FAILED, "signal", "signal 9"},
	    {"FAILED", 0, 0, EX_FAILED, "slurm", "FAILED"},
	    {"TIMEOUT", 0, 15, EX_FAILED, "timeout", "TIMEOUT"},
	    {"OUT_OF_MEMORY", 0, 125, EX_FAILED, "oom", "OUT_OF_MEMORY"},
	    {"CANCELLED", 0, 15, EX_CANCELED, "canceled", "CANCELLED"},
	    {"NODE_FAIL", 0, 0, EX_REQUEUE, "node_fail", "NODE_FAIL"},
	    {"BOOT_FAIL", 0, 0, EX_REQUEUE, "node_fail", "BOOT_FAIL"},
	    {"PREEMPTED", 0, 0, EX_REQUEUE, "preempted", "PREEMPTED"},
	    {"DEADLINE", 0, 0, EX_FAILED, "slurm", "DEADLINE"},
	    {"UNKNOWN", 0, 0, EX_FAILED, "slurm", "Slurm no longer knows job 4711"},
	    {"RUNNING", 0, 0, EX_FAILED, "slurm", "has not ended"},
	};
	for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
		struct ex_slurm_job j = {.jobid = "4711", .exit_code = cases[i].code, .signal = cases[i].sig};
		snprintf(j.state, sizeof j.state, "%s", cases[i].state);
		if (strcmp(cases[i].state, "TIMEOUT") == 0)
			snprintf(j.reason, sizeof j.reason, "TimeLimit");
		char reason[32] = "x", message[BASE_ERR_LEN] = "";
		enum ex_verdict v = ex_slurm_verdict(&j, reason, sizeof reason, message, sizeof message);
		if (v != cases[i].v || strcmp(reason, cases[i].reason) != 0 || !strstr(message, cases[i].in_message))
			fail_msg("%s %d:%d: verdict %d reason '%s' message '%s'", cases[i].state, cases[i].code,
			         cases[i].sig, v, reason, message);
		assert_non_null(strstr(message, "4711"));
		if (j.reason[0])
			assert_non_null(strstr(message, "TimeLimit"));
		assert_int_equal(ex_slurm_final(cases[i].state), strcmp(cases[i].state, "RUNNING") != 0);
	}
	static const char *const not_final[] = {"PENDING",   "RUNNING",  "COMPLETING", "CONFIGURING", "REQUEUED",
	                                        "SUSPENDED", "RESIZING", "SIGNALING",  "STAGE_OUT",   ""};
	for (size_t i = 0; i < sizeof not_final / sizeof not_final[0]; i++)
		assert_int_equal(ex_slurm_final(not_final[i]), 0);
	assert_int_equal(ex_slurm_final(NULL), 0);
	/* NULL buffers are fine */
	struct ex_slurm_job j = {.jobid = "1", .state = "COMPLETED"};
	assert_int_equal(ex_slurm_verdict(&j, NULL, 0, NULL, 0), EX_DONE);
}

/* The progress file: last complete valid line, partial and bad lines. */
static void test_progress(void **state)
{
	struct fx *fx = *state;
	char dir[PATH_MAX], p[PATH_MAX];
	snprintf(dir, sizeof dir, "%s/progress-run", fx->root);
	assert_int_equal(mkdir(dir, 0700), 0);
	double v = -1;
	assert_int_equal(ex_slurm_progress(dir, &v), 0); /* no file */
	in(dir, "progress", p);
	put(p, "");
	assert_int_equal(ex_slurm_progress(dir, &v), 0);
	put(p, "progress 0.1");
	assert_int_equal(ex_slurm_progress(dir, &v), 0); /* not ended yet */
	put(p, "progress 0.1\nprogress 0.25\nprogress 0.3");
	assert_int_equal(ex_slurm_progress(dir, &v), 1);
	assert_true(v == 0.25);
	put(p, "progress 0.1\nprogress 0.25\nprogress 2\nnonsense\nprogress  0.4\nprogress 0.5x\n\n");
	assert_int_equal(ex_slurm_progress(dir, &v), 1);
	assert_true(v == 0.25);
	put(p, "progress 0.6\r\nprogress 1\n");
	assert_int_equal(ex_slurm_progress(dir, &v), 1);
	assert_true(v == 1.0);
	/* a long file: only its end is read, and a line cut by that read is not trusted */
	FILE *f = fopen(p, "wb");
	assert_non_null(f);
	for (int i = 0; i < 5000; i++)
		fprintf(f, "progress %.4f\n", i / 5000.0);
	fprintf(f, "progress 0.99");
	fclose(f);
	assert_int_equal(ex_slurm_progress(dir, &v), 1);
	assert_true(fabs(v - 4999 / 5000.0) < 1e-9);
	f = fopen(p, "wb");
	fprintf(f, "progress 0.2\n");
	for (int i = 0; i < 5000; i++)
		fputc('x', f);
	fclose(f);
	assert_int_equal(ex_slurm_progress(dir, &v), 0);
	/* a directory where the file should be */
	unlink(p);
	assert_int_equal(mkdir(p, 0700), 0);
	assert_true(ex_slurm_progress(dir, &v) < 0);
}

/* A command that hangs is killed at the limit, with its children. */
static void test_hang_killed(void **state)
{
	struct fx *fx = *state;
	struct ex_slurm *s = fake_slurm(fx, 0);
	ex_slurm_set_timeout_ms(s, 400);
	canned(fx, "squeue.sleep", "30");
	struct ex_slurm_job j = {.jobid = "5"};
	char err[BASE_ERR_LEN] = "";
	struct timespec t0, t1;
	clock_gettime(CLOCK_MONOTONIC, &t0);
	int rc = ex_slurm_query(s, &j, 1, err);
	clock_gettime(CLOCK_MONOTONIC, &t1);
	double el = (double)(t1.tv_sec - t0.tv_sec) + (double)(t1.tv_nsec - t0.tv_nsec) * 1e-9;
	assert_int_equal(rc, -ETIMEDOUT);
	assert_non_null(strstr(err, "squeue"));
	assert_non_null(strstr(err, "400 ms"));
	assert_true(el >= 0.35 && el < 3);
	assert_string_equal(j.state, "");
	/* its sleep (same process group) is gone too */
	char *pidtext = recorded(fx, "squeue.sleeppid");
	pid_t sleeper = (pid_t)atoi(pidtext);
	free(pidtext);
	assert_true(sleeper > 1);
	int gone = 0;
	for (int i = 0; i < 50 && !gone; i++) {
		char stat[64], *text;
		snprintf(stat, sizeof stat, "/proc/%d/stat", (int)sleeper);
		text = slurp(stat); /* a zombie waiting for init counts as gone */
		gone = text == NULL || strstr(text, ") Z ") != NULL;
		free(text);
		if (!gone)
			usleep(20000);
	}
	assert_true(gone);
	assert_int_equal(waitpid(-1, NULL, WNOHANG), -1);

	canned(fx, "squeue.sleep", NULL);
	canned(fx, "sbatch.sleep", "30");
	char dir[PATH_MAX], jobid[EX_JOBID_LEN];
	snprintf(dir, sizeof dir, "%s/runs/hang", fx->root);
	assert_int_equal(ex_slurm_submit(s, 1, dir, "{}", jobid, err), -ETIMEDOUT);
	assert_non_null(strstr(err, "sbatch"));
	ex_slurm_free(s);
}

/* scancel: its argument, quiet for ended jobs, errors with the message. */
static void test_cancel(void **state)
{
	struct fx *fx = *state;
	struct ex_slurm *s = fake_slurm(fx, 0);
	char err[BASE_ERR_LEN] = "";
	assert_int_equal(ex_slurm_cancel(s, "77", err), 0);
	char *args = recorded(fx, "scancel.args");
	assert_string_equal(args, "77\n");
	free(args);
	canned(fx, "scancel.rc", "1");
	canned(fx, "scancel.err", "scancel: error: Invalid job id specified\n");
	assert_int_equal(ex_slurm_cancel(s, "78", err), 0);
	canned(fx, "scancel.err", "scancel: error: Kill job error on job id 79: Access/permission denied\n");
	assert_int_equal(ex_slurm_cancel(s, "79", err), -EIO);
	assert_non_null(strstr(err, "permission denied"));
	assert_int_equal(ex_slurm_cancel(s, "--user=x", err), -EINVAL);
	assert_int_equal(ex_slurm_cancel(s, "", err), -EINVAL);
	ex_slurm_free(s);
}

/* The next event of x at now (1 and *ev, 0 when none). */
static int event_at(struct ex_executor *x, double now, struct ex_event *ev)
{
	return ex_poll(x, now, ev);
}

/* Through ex.h: start (sbatch), poll every poll_s (squeue, scontrol),
 * progress and end events; re-attach; stop (scancel); a requeue. */
static void test_executor_slurm(void **state)
{
	struct fx *fx = *state;
	static const char *const names[] = {"sbatch", "squeue", "scontrol", "scancel"};
	for (int i = 0; i < 4; i++)
		make_fake(fx, names[i]);
	reset(fx);
	struct ex_config c = {.kind = "slurm"};
	c.slurm.poll_s = 2;
	snprintf(c.slurm.bin_dir, sizeof c.slurm.bin_dir, "%s", fx->bin);
	snprintf(c.slurm.sim_path, sizeof c.slurm.sim_path, "/shared/htat-sim");
	char err[BASE_ERR_LEN] = "", dir[PATH_MAX], p[PATH_MAX], q[PATH_MAX];
	struct ex_executor *x = ex_new(&c, err);
	if (x == NULL)
		print_error("%s\n", err);
	assert_non_null(x);
	assert_int_equal(ex_detached(x), 1);
	char line[PATH_MAX + 128];
	ex_describe(x, "RUNS", line, sizeof line);
	assert_non_null(strstr(line, "slurm"));

	snprintf(dir, sizeof dir, "%s/ex-runs/1", fx->root);
	canned(fx, "sbatch.out", "500\n");
	struct ex_run *r = NULL;
	assert_int_equal(ex_start(x, 1, dir, "{}", &r, err), 0);
	assert_string_equal(ex_run_key(r), "500");
	assert_string_equal(ex_run_what(r), "Slurm job 500");
	assert_int_equal(ex_run_pid(r), 0);
	assert_int_equal(ex_run_fd(r), -1);
	assert_int_equal(ex_run_id(r), 1);

	/* running, no progress yet: nothing; the next query waits poll_s */
	struct ex_event ev;
	double t = 1000;
	canned(fx, "squeue.out", "500|RUNNING|None\n");
	assert_int_equal(event_at(x, t, &ev), 0);
	char *calls = recorded(fx, "squeue.calls");
	assert_non_null(strstr(calls, "-j 500"));
	free(calls);
	put(in(dir, "progress", p), "progress 0.5\n");
	assert_int_equal(event_at(x, t + 1, &ev), 0); /* not asked again yet */
	assert_int_equal(event_at(x, t + 2, &ev), 1);
	assert_int_equal(ev.kind, EX_EV_PROGRESS);
	assert_ptr_equal(ev.run, r);
	assert_true(ex_run_progress(r) == 0.5);
	assert_int_equal(event_at(x, t + 2, &ev), 0);

	/* completed with results: the end, ok */
	canned(fx, "squeue.out", "");
	canned(fx, "scontrol.job.500", "JobId=500 JobName=htat-1 JobState=COMPLETED Reason=None ExitCode=0:0\n");
	assert_int_equal(mkdir(in(dir, "out", p), 0700), 0);
	{
		json_t *sum = summary_ok(1);
		json_object_set_new(sum, "a", json_integer(2));
		summary_put(in(p, "summary.json", q), sum);
	}
	put(in(p, "series.csv", q), "time_s,b_N\n0,1\n0.1,2\n");
	put(in(dir, "progress", p), "progress 0.5\nprogress 1\n");
	assert_int_equal(event_at(x, t + 4, &ev), 1);
	assert_int_equal(ev.kind, EX_EV_PROGRESS);
	assert_int_equal(event_at(x, t + 4, &ev), 1);
	assert_int_equal(ev.kind, EX_EV_END);
	assert_ptr_equal(ev.run, r);
	assert_int_equal(ev.out.ok, 1);
	assert_int_equal(json_integer_value(json_object_get(ev.out.summary, "a")), 2);
	assert_int_equal(ev.out.series->nrows, 2);
	ex_outcome_clear(&ev.out);
	ex_run_free(r);
	assert_int_equal(event_at(x, t + 6, &ev), 0);

	/* re-attached: a malformed key, then a job cancelled by htatd */
	assert_int_equal(ex_reattach(x, 2, dir, "5;1", &r, err), -EINVAL);
	assert_null(r);
	snprintf(dir, sizeof dir, "%s/ex-runs/2", fx->root);
	assert_int_equal(ex_reattach(x, 2, dir, "501", &r, err), 0);
	assert_string_equal(ex_run_what(r), "Slurm job 501");
	struct ex_run *r3 = NULL;
	snprintf(q, sizeof q, "%s/ex-runs/3", fx->root);
	assert_int_equal(ex_reattach(x, 3, q, "502", &r3, err), 0);
	assert_int_equal(ex_stop(r, 5, err), 0);
	char *args = recorded(fx, "scancel.args");
	assert_string_equal(args, "501\n");
	free(args);
	canned(fx, "scontrol.job.501", "JobId=501 JobState=CANCELLED Reason=None ExitCode=0:15\n");
	canned(fx, "scontrol.job.502", "JobId=502 JobState=NODE_FAIL Reason=NodeDown ExitCode=0:0\n");
	int ends = 0;
	while (event_at(x, t + 10, &ev) == 1) {
		assert_int_equal(ev.kind, EX_EV_END);
		assert_int_equal(ev.out.ok, 0);
		assert_null(ev.out.summary);
		if (ev.run == r) {
			assert_string_equal(json_string_value(json_object_get(ev.out.error, "reason")), "canceled");
			assert_string_equal(json_string_value(json_object_get(ev.out.error, "slurm_state")), "CANCELLED");
			assert_string_equal(json_string_value(json_object_get(ev.out.error, "slurm_job")), "501");
			assert_int_equal(ev.out.requeue, 0);
		} else {
			assert_ptr_equal(ev.run, r3);
			assert_string_equal(json_string_value(json_object_get(ev.out.error, "reason")), "node_fail");
			assert_int_equal(ev.out.requeue, 1);
		}
		ex_outcome_clear(&ev.out);
		ex_run_free(ev.run);
		ends++;
	}
	assert_int_equal(ends, 2);

	/* a submission sbatch refuses: no handle */
	canned(fx, "sbatch.rc", "1");
	canned(fx, "sbatch.err", "sbatch: error: invalid partition\n");
	snprintf(dir, sizeof dir, "%s/ex-runs/4", fx->root);
	assert_int_equal(ex_start(x, 4, dir, "{}", &r, err), -EIO);
	assert_null(r);
	assert_non_null(strstr(err, "invalid partition"));
	ex_free(x);
}

/* Seconds of the monotonic clock. */
static double mono(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* Poll job until it is final (every 50 ms, at most limit s); returns the
 * seconds it took, and first_running when it was first seen running. */
static double until_final(struct ex_slurm *s, struct ex_slurm_job *j, double limit, int want_running)
{
	double t0 = mono();
	char err[BASE_ERR_LEN];
	for (;;) {
		int rc = ex_slurm_query(s, j, 1, err);
		if (rc != 0)
			fail_msg("query: %s", err);
		if (ex_slurm_final(j->state) || (want_running && strcmp(j->state, "RUNNING") == 0))
			return mono() - t0;
		if (mono() - t0 > limit)
			fail_msg("job %s still %s after %g s", j->jobid, j->state, limit);
		usleep(50000);
	}
}

#define PRONE                                                                                                          \
	"{\"sex\":\"female\",\"activity\":\"prone\",\"hbe\":{\"mass_kg\":1,\"com_m\":[0.02,0.05,0]},"                  \
	"\"strength_percentile\":50,\"fatigue\":\"none\"}"

/* Run htat-sim directly in dir: the seconds it took. */
static double direct_run(const char *simpath, const char *dir)
{
	char p[PATH_MAX], sim[PATH_MAX];
	assert_non_null(realpath(simpath, sim)); /* it runs in dir */
	assert_int_equal(mkdir(dir, 0700), 0);
	put(in(dir, "setup.json", p), PRONE);
	double t0 = mono();
	pid_t pid = fork();
	if (pid == 0) {
		if (chdir(dir) != 0 || !freopen("/dev/null", "w", stdout) || !freopen("stderr.log", "w", stderr))
			_exit(127);
		execl(sim, sim, "run", "--setup", "setup.json", "--out", "out", (char *)NULL);
		_exit(127);
	}
	int status;
	assert_int_equal(waitpid(pid, &status, 0), pid);
	double el = mono() - t0;
	assert_true(WIFEXITED(status) && WEXITSTATUS(status) == 0);
	return el;
}

/* Real Slurm: prone runs to EX_DONE with results, the overhead per run,
 * a cancelled job. */
static void test_real_cluster(void **state)
{
	struct fx *fx = *state;
	setenv("SLURM_CONF", getenv("HTAT_SLURM_CONF"), 1);
	struct ex_slurm_config c = {.poll_s = 1};
	snprintf(c.sim_path, sizeof c.sim_path, "%s", getenv("HTAT_SIM"));
	char err[BASE_ERR_LEN] = "", dir[PATH_MAX], p[PATH_MAX];
	struct ex_slurm *s = ex_slurm_new(&c, err);
	if (s == NULL)
		fail_msg("%s", err);

	/* the direct runs first (also warms the file cache) */
	enum { N = 3 };
	double direct[N], slurm[N];
	for (int i = 0; i < N; i++) {
		snprintf(dir, sizeof dir, "%s/direct-%d", fx->root, i);
		direct[i] = direct_run(c.sim_path, dir);
	}
	for (int i = 0; i < N; i++) {
		/* a path sbatch must unquote: a space and a quote */
		snprintf(dir, sizeof dir, "%s/real runs/it's %d", fx->root, i);
		struct ex_slurm_job j = {0};
		double t0 = mono();
		int rc = ex_slurm_submit(s, 100 + i, dir, PRONE, j.jobid, err);
		if (rc != 0)
			fail_msg("submit: %s", err);
		until_final(s, &j, 120, 0);
		slurm[i] = mono() - t0;
		char reason[32], message[BASE_ERR_LEN];
		enum ex_verdict v = ex_slurm_verdict(&j, reason, sizeof reason, message, sizeof message);
		if (v != EX_DONE) {
			char *out = slurp(in(dir, "slurm.out", p));
			char *se = slurp(in(dir, "stderr.log", p));
			fail_msg("%s (%s); slurm.out: %s; stderr.log: %s", message, reason, out ? out : "-",
			         se ? se : "-");
		}
		json_t *summary = NULL, *error = NULL;
		struct q_series *series = NULL;
		rc = ex_outcome_read(dir, 0, &summary, &series, &error);
		if (rc != 0)
			fail_msg("outcome: %s", error ? json_dumps(error, 0) : "?");
		assert_true(json_number_value(json_object_get(summary, "t1c7_impulse_Ns")) > 0);
		assert_true(series->nrows > 1);
		json_decref(summary);
		q_series_free(series);
		double pr = 0;
		assert_int_equal(ex_slurm_progress(dir, &pr), 1);
		assert_true(pr == 1.0);
		assert_int_equal(access(in(dir, "slurm.out", p), F_OK), 0);
	}
	double dsum = 0, ssum = 0;
	for (int i = 0; i < N; i++)
		dsum += direct[i], ssum += slurm[i];
	print_message("# overhead: htat-sim directly %.3f s per run, through Slurm (submit -> COMPLETED seen, "
	              "polled every 50 ms) %.3f s per run: %.3f s overhead (runs: %.3f %.3f %.3f s)\n",
	              dsum / N, ssum / N, (ssum - dsum) / N, slurm[0], slurm[1], slurm[2]);

	/* a long job, cancelled while it runs */
	char wrap[PATH_MAX];
	snprintf(wrap, sizeof wrap, "%s/slow-sim", fx->root);
	char text[PATH_MAX + 64];
	snprintf(text, sizeof text, "#!/bin/sh\nsleep 120\nexec '%s' \"$@\"\n", c.sim_path);
	put(wrap, text);
	chmod(wrap, 0755);
	snprintf(c.sim_path, sizeof c.sim_path, "%s", wrap);
	struct ex_slurm *slow = ex_slurm_new(&c, err);
	assert_non_null(slow);
	snprintf(dir, sizeof dir, "%s/real runs/cancel", fx->root);
	struct ex_slurm_job j = {0};
	assert_int_equal(ex_slurm_submit(slow, 200, dir, PRONE, j.jobid, err), 0);
	until_final(slow, &j, 60, 1);
	assert_string_equal(j.state, "RUNNING");
	double t0 = mono();
	if (ex_slurm_cancel(slow, j.jobid, err) != 0)
		fail_msg("cancel: %s", err);
	until_final(slow, &j, 60, 0);
	print_message("# cancel: scancel -> CANCELLED seen after %.3f s\n", mono() - t0);
	char reason[32], message[BASE_ERR_LEN];
	assert_string_equal(j.state, "CANCELLED");
	assert_int_equal(ex_slurm_verdict(&j, reason, sizeof reason, message, sizeof message), EX_CANCELED);
	/* cancelling again is quiet */
	assert_int_equal(ex_slurm_cancel(slow, j.jobid, err), 0);
	ex_slurm_free(slow);
	ex_slurm_free(s);
}

int main(void)
{
	struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_new_missing_command),
	    cmocka_unit_test(test_submit_script),
	    cmocka_unit_test(test_submit_minimal),
	    cmocka_unit_test(test_submit_answers),
	    cmocka_unit_test(test_query),
	    cmocka_unit_test(test_query_failures),
	    cmocka_unit_test(test_verdicts),
	    cmocka_unit_test(test_progress),
	    cmocka_unit_test(test_hang_killed),
	    cmocka_unit_test(test_cancel),
	    cmocka_unit_test(test_executor_slurm),
	    cmocka_unit_test(test_real_cluster),
	};
	const char *conf = getenv("HTAT_SLURM_CONF"), *sim = getenv("HTAT_SIM");
	const size_t nt = sizeof tests / sizeof tests[0];
	if (conf == NULL || *conf == '\0' || access(conf, R_OK) != 0)
		tap_skip(tests, nt, test_real_cluster,
			 "HTAT_SLURM_CONF does not name a running cluster's slurm.conf "
			 "(tests/slurm/cluster.sh start DIR, then HTAT_SLURM_CONF=DIR/slurm.conf)");
	else if (sim == NULL || *sim == '\0' || access(sim, X_OK) != 0)
		tap_skip(tests, nt, test_real_cluster, "HTAT_SIM is not set to an executable");
	return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
