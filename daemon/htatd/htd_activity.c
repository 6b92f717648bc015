/*
 * htd_activity.c -- users' own activities in htatd (docs/user-guide.md "Your own
 * activities"): the check of an upload against the model's ranges of
 * motion, setups that name "custom:NAME" (the stored version put into the
 * setup), the file written into a run's directory before the run starts,
 * and the page's frames of an activity, computed once per version and sex
 * by a short `htat-sim frames` child (ex_tool) and kept in the database.
 *
 * A frames request never waits: while the child runs it is answered 503
 * with Retry-After (the API), and the loop (htd_activity_poll, on every
 * wake-up, SIGCHLD included) stores what the child wrote when it ends.
 * Nothing here links Simbody (the frames are computed by the child) or
 * talks HTTP; the database is written only through q_activity_*.
 */
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "ex.h"
#include "htd.h"
#include "sim.h"

#define FRAMES_CPU_S 120 /* s of CPU a frames child may use */

/* One frames child under way. */
struct htd_frames_job {
	struct ex_tool *t;
	int64_t id;            /* the activity */
	char name[Q_NAME_LEN]; /* its name */
	char version[17];
	char sex[8];
	char dir[PATH_MAX];    /* its working directory */
};

int htd_activity_check(struct htd_state *st, const char *text, size_t len, struct sim_activity_info *info,
		       char *err)
{
	int n = 0;
	const struct sim_coord_range *r = htd_models_ranges(st->models, &n);
	char e[SIM_ERR_LEN];
	int rc = sim_activity_check(text, len, r, n, NULL, info, e);
	if (rc != 0)
		snprintf(err, BASE_ERR_LEN, "%s", e);
	return rc;
}

/* The custom activity of o (a setup, or a mission's segment; pre is its
 * fields' prefix): its stored version put into o's "activity_version"
 * (a given one must be it).  0, or -1 with field and err. */
static int resolve_one(struct htd_state *st, json_t *o, const char *pre, char *field, size_t fieldlen, char *err)
{
	json_t *a = json_object_get(o, "activity");
	const char *name = json_is_string(a) ? sim_custom_activity_name(json_string_value(a)) : NULL;
	if (name == NULL)
		return 0;
	struct q_activity *act = NULL;
	char e[BASE_ERR_LEN] = "";
	int rc = q_activity_get(st->q, name, &act, e);
	if (rc != 0) {
		snprintf(field, fieldlen, "%sactivity", pre);
		if (rc == Q_ENOTFOUND)
			snprintf(err, BASE_ERR_LEN, "%sactivity: no uploaded activity \"%s\" (POST /api/v1/activities?name=%s)",
				 pre, name, name);
		else
			snprintf(err, BASE_ERR_LEN, "%sactivity: %s", pre, e);
		return -1;
	}
	json_t *v = json_object_get(o, "activity_version");
	if (json_is_string(v) && strcmp(json_string_value(v), act->version) != 0) {
		snprintf(field, fieldlen, "%sactivity_version", pre);
		snprintf(err, BASE_ERR_LEN, "%sactivity_version: \"%s\" is stored as version %s, not %.20s", pre, name,
			 act->version, json_string_value(v));
		q_activity_free(act);
		return -1;
	}
	json_object_set_new(o, "activity_version", json_string(act->version));
	q_activity_free(act);
	return 0;
}

/* The segments of a setup's mission, or NULL when it has none. */
static json_t *mission_segments(json_t *setup)
{
	json_t *sg = json_object_get(json_object_get(setup, "mission"), "segments");
	return json_is_array(sg) ? sg : NULL;
}

int htd_activity_resolve(struct htd_state *st, json_t *setup, json_t **out, char *field, size_t fieldlen,
			 char *err)
{
	*out = json_deep_copy(setup);
	if (*out == NULL) {
		snprintf(err, BASE_ERR_LEN, "out of memory");
		return -1;
	}
	json_t *sg = mission_segments(*out);
	int rc = 0;
	if (sg == NULL) {
		rc = resolve_one(st, *out, "", field, fieldlen, err);
	} else {
		/* a mission's versions are its segments' (the setup's activity is
		 * its first segment's, and so is a version given beside it) */
		size_t i;
		json_t *g;
		json_array_foreach(sg, i, g)
		{
			char pre[64];
			snprintf(pre, sizeof pre, "mission.segments[%zu].", i);
			if (json_is_object(g) && (rc = resolve_one(st, g, pre, field, fieldlen, err)) != 0)
				break;
		}
	}
	if (rc != 0) {
		json_decref(*out);
		*out = NULL;
	}
	return rc;
}

/* The custom activity name of version (NULL: any) into dir/NAME.sto. */
static int stage_one(struct htd_state *st, const char *name, const char *version, const char *dir, char *err)
{
	struct q_activity *act = NULL;
	char e[BASE_ERR_LEN] = "", path[PATH_MAX];
	int rc = 0;
	if (q_activity_get(st->q, name, &act, e) != 0) {
		snprintf(err, BASE_ERR_LEN, "activity \"%s\": %s", name, e);
		return -1;
	}
	if (version != NULL && strcmp(version, act->version) != 0) {
		snprintf(err, BASE_ERR_LEN, "activity \"%s\" is version %s, the run is of %s", name, act->version, version);
		rc = -1;
	} else if ((rc = base_mkdir_p(dir, 0700)) != 0) {
		snprintf(err, BASE_ERR_LEN, "%s: %s", dir, strerror(-rc));
		rc = -1;
	} else {
		snprintf(path, sizeof path, "%s/%s.sto", dir, name);
		if ((rc = base_write_text(path, act->body)) != 0) {
			snprintf(err, BASE_ERR_LEN, "%s: %s", path, strerror(-rc));
			rc = -1;
		}
	}
	q_activity_free(act);
	return rc;
}

/* Stage the custom activity of o (a setup or a segment) unless an earlier
 * one of names (a JSON object of the names staged) was it. */
static int stage_of(struct htd_state *st, json_t *o, json_t *names, const char *dir, char *err)
{
	json_t *a = json_object_get(o, "activity"), *v = json_object_get(o, "activity_version");
	const char *name = json_is_string(a) ? sim_custom_activity_name(json_string_value(a)) : NULL;
	if (name == NULL || json_object_get(names, name) != NULL)
		return 0;
	json_object_set_new(names, name, json_true());
	return stage_one(st, name, json_is_string(v) ? json_string_value(v) : NULL, dir, err);
}

int htd_activity_stage(struct htd_state *st, const char *setup_json, const char *dir, char *err)
{
	json_t *s = json_loads(setup_json, 0, NULL), *names = json_object();
	json_t *sg = mission_segments(s);
	int rc = 0;
	if (sg == NULL) {
		rc = stage_of(st, s, names, dir, err);
	} else {
		/* every distinct custom activity of the mission, once */
		size_t i;
		json_t *g;
		json_array_foreach(sg, i, g)
		{
			if ((rc = stage_of(st, g, names, dir, err)) != 0)
				break;
		}
	}
	json_decref(names);
	json_decref(s);
	return rc;
}

static struct htd_frames_job *find_job(struct htd_state *st, int64_t id, const char *version, const char *sex)
{
	for (int i = 0; i < st->nfjobs; i++)
		if (st->fjobs[i].id == id && strcmp(st->fjobs[i].version, version) == 0 &&
		    strcmp(st->fjobs[i].sex, sex) == 0)
			return &st->fjobs[i];
	return NULL;
}

/* Record a failure of the frames of act for sex. */
static void frames_failed(struct htd_state *st, int64_t id, const char *version, const char *sex, const char *msg)
{
	char e[BASE_ERR_LEN];
	base_log_warn("activity %" PRId64 " frames (%s): %s", id, sex, msg);
	if (q_activity_frames_set(st->q, id, version, sex, "failed", NULL, msg, e) != 0)
		base_log_error("activity %" PRId64 ": cannot record its frames: %s", id, e);
}

/* Start one frames child for act and sex (its state "running"). */
static void start_job(struct htd_state *st, const struct q_activity *act, const char *sex)
{
	char dir[PATH_MAX], path[PATH_MAX + 16], sim[PATH_MAX], e[BASE_ERR_LEN];
	snprintf(dir, sizeof dir, "%s/activity-frames/%" PRId64 "-%s-%s", st->cfg.state_dir, act->id, act->version,
		 sex);
	base_remove_dir(dir);
	int rc = base_mkdir_p(dir, 0700);
	snprintf(path, sizeof path, "%s/activity.sto", dir);
	if (rc == 0)
		rc = base_write_text(path, act->body);
	if (rc != 0) {
		snprintf(e, sizeof e, "%s: %s", dir, strerror(-rc));
		frames_failed(st, act->id, act->version, sex, e);
		return;
	}
	if (realpath(st->cfg.sim_path, sim) == NULL) {
		snprintf(e, sizeof e, "%s: %s", st->cfg.sim_path, strerror(errno));
		frames_failed(st, act->id, act->version, sex, e);
		return;
	}
	/* the child works in dir: a relative models dir would not be found */
	char md[PATH_MAX] = "";
	if (st->cfg.models_dir[0] && realpath(st->cfg.models_dir, md) == NULL) {
		snprintf(e, sizeof e, "%s: %s", st->cfg.models_dir, strerror(errno));
		frames_failed(st, act->id, act->version, sex, e);
		return;
	}
	char id[SIM_NAME_LEN];
	snprintf(id, sizeof id, "%s%s", SIM_CUSTOM_PREFIX, act->name);
	char a1[] = "frames", a2[] = "--activity", a4[] = "--activity-file", a5[] = "activity.sto", a6[] = "--sex",
	     a8[] = "-o", a9[] = ".", sx[8];
	snprintf(sx, sizeof sx, "%s", sex);
	char *argv[] = {sim, a1, a2, id, a4, a5, a6, sx, a8, a9, NULL};
	struct ex_tool_spec spec = {.path = sim,
				    .argv = argv,
				    .dir = dir,
				    .models_dir = md[0] ? md : NULL,
				    .mem_limit = st->cfg.worker_mem_mb << 20,
				    .cpu_limit_s = FRAMES_CPU_S,
				    .nice = st->cfg.worker_nice};
	struct ex_tool *t = NULL;
	if (ex_tool_start(&spec, &t, e) != 0) {
		frames_failed(st, act->id, act->version, sex, e);
		return;
	}
	if (q_activity_frames_set(st->q, act->id, act->version, sex, "running", NULL, NULL, e) != 0)
		base_log_error("activity %" PRId64 ": cannot record its frames: %s", act->id, e);
	st->fjobs = base_xrealloc(st->fjobs, (size_t)(st->nfjobs + 1) * sizeof *st->fjobs);
	struct htd_frames_job *j = &st->fjobs[st->nfjobs++];
	memset(j, 0, sizeof *j);
	j->t = t;
	j->id = act->id;
	snprintf(j->name, sizeof j->name, "%s", act->name);
	snprintf(j->version, sizeof j->version, "%s", act->version);
	snprintf(j->sex, sizeof j->sex, "%s", sex);
	snprintf(j->dir, sizeof j->dir, "%s", dir);
	base_log_info("activity %s: computing its %s frames", act->name, sex);
}

/* Start the frames of act for sex unless they are done or under way. */
static void ensure_job(struct htd_state *st, const struct q_activity *act, const char *sex)
{
	char state[Q_FRAMES_STATE_LEN], *frames = NULL, *error = NULL, e[BASE_ERR_LEN];
	int rc = q_activity_frames_get(st->q, act->id, act->version, sex, state, &frames, &error, e);
	free(frames);
	free(error);
	if (rc == 0 && (strcmp(state, "done") == 0 || strcmp(state, "failed") == 0))
		return;
	if (find_job(st, act->id, act->version, sex))
		return;
	if (rc == 0 || rc == Q_ENOTFOUND)
		start_job(st, act, sex); /* none yet, or "running" left by an htatd that stopped */
}

void htd_activity_frames_start(struct htd_state *st, const char *name)
{
	struct q_activity *act = NULL;
	char e[BASE_ERR_LEN];
	if (q_activity_get(st->q, name, &act, e) != 0)
		return;
	ensure_job(st, act, "female");
	ensure_job(st, act, "male");
	q_activity_free(act);
}

/* The last bytes of a child's stderr.log, one line. */
static void stderr_tail(const char *dir, char *out, size_t n)
{
	char path[PATH_MAX + 16], buf[400];
	snprintf(path, sizeof path, "%s/stderr.log", dir);
	out[0] = '\0';
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0)
		return;
	off_t end = lseek(fd, 0, SEEK_END);
	lseek(fd, end > (off_t)sizeof buf - 1 ? end - (off_t)sizeof buf + 1 : 0, SEEK_SET);
	ssize_t k = read(fd, buf, sizeof buf - 1);
	close(fd);
	if (k <= 0)
		return;
	buf[k] = '\0';
	while (k > 0 && (buf[k - 1] == '\n' || buf[k - 1] == '\r'))
		buf[--k] = '\0';
	for (char *p = buf; *p; p++)
		if (*p == '\n')
			*p = ' ';
	snprintf(out, n, "%s", buf);
}

/* A child has ended with status: store its frames or why not. */
static void job_ended(struct htd_state *st, struct htd_frames_job *j, int status)
{
	char path[PATH_MAX + 64], e[BASE_ERR_LEN], tail[320];
	snprintf(path, sizeof path, "%s/%s-%s.json", j->dir, j->name, j->sex);
	if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
		stderr_tail(j->dir, tail, sizeof tail);
		snprintf(e, sizeof e, "htat-sim frames %s %d: %s", WIFEXITED(status) ? "exited" : "killed by signal",
			 WIFEXITED(status) ? WEXITSTATUS(status) : WTERMSIG(status), tail);
		frames_failed(st, j->id, j->version, j->sex, e);
		return;
	}
	struct sim_frames *f = NULL;
	struct sim_frames_info info;
	char se[SIM_ERR_LEN];
	if (sim_frames_load(path, &f, &info, se) != 0) {
		frames_failed(st, j->id, j->version, j->sex, se);
		return;
	}
	sim_frames_free(f);
	FILE *fp = fopen(path, "rb");
	char *text = NULL;
	size_t len = 0;
	if (fp) {
		FILE *m = open_memstream(&text, &len);
		char buf[65536];
		size_t k;
		while (m && (k = fread(buf, 1, sizeof buf, fp)) > 0)
			fwrite(buf, 1, k, m);
		if (m)
			fclose(m);
		fclose(fp);
	}
	if (text == NULL) {
		frames_failed(st, j->id, j->version, j->sex, "the frames file cannot be read back");
		return;
	}
	if (q_activity_frames_set(st->q, j->id, j->version, j->sex, "done", text, NULL, e) != 0)
		base_log_error("activity %s: cannot store its frames: %s", j->name, e);
	else
		base_log_info("activity %s: %s frames stored", j->name, j->sex);
	free(text);
}

void htd_activity_poll(struct htd_state *st)
{
	for (int i = 0; i < st->nfjobs;) {
		int status;
		struct htd_frames_job *j = &st->fjobs[i];
		if (ex_tool_poll(j->t, &status) == 0) {
			i++;
			continue;
		}
		job_ended(st, j, status);
		ex_tool_free(j->t);
		base_remove_dir(j->dir);
		st->fjobs[i] = st->fjobs[--st->nfjobs];
	}
}

void htd_activity_close(struct htd_state *st)
{
	for (int i = 0; i < st->nfjobs; i++) {
		ex_tool_free(st->fjobs[i].t);
		base_remove_dir(st->fjobs[i].dir);
	}
	free(st->fjobs);
	st->fjobs = NULL;
	st->nfjobs = 0;
}

json_t *htd_activity_frames(struct htd_state *st, const char *name, const char *sex, const double *hbe_com_m,
			    char *field, size_t fieldlen, int *notfound, char *err)
{
	*notfound = 0;
	enum sim_sex sx;
	if (!sex || sim_sex_parse(sex, &sx) != 0) {
		snprintf(field, fieldlen, "sex");
		snprintf(err, BASE_ERR_LEN, "sex: must be female or male");
		return NULL;
	}
	struct q_activity *act = NULL;
	char e[BASE_ERR_LEN] = "";
	/* by its bare name or by its id, custom:NAME */
	int rc = q_activity_get(st->q, sim_custom_activity_name(name) ? sim_custom_activity_name(name) : name, &act, e);
	if (rc != 0) {
		*notfound = 1;
		snprintf(field, fieldlen, "name");
		snprintf(err, BASE_ERR_LEN, "%s", rc == Q_ENOTFOUND ? "no built-in or uploaded activity of that name" : e);
		return NULL;
	}
	char state[Q_FRAMES_STATE_LEN] = "", *frames = NULL, *error = NULL;
	rc = q_activity_frames_get(st->q, act->id, act->version, sim_sex_name(sx), state, &frames, &error, e);
	json_t *j = NULL;
	snprintf(field, fieldlen, "name");
	if (rc == 0 && strcmp(state, "done") == 0) {
		struct sim_frames *f = NULL;
		struct sim_frames_info info;
		char se[SIM_ERR_LEN];
		if (sim_frames_parse(frames, strlen(frames), &f, &info, se) == 0) {
			j = htd_frames_json(f, &info, name, hbe_com_m);
			sim_frames_free(f);
		} else {
			*notfound = 2;
			snprintf(err, BASE_ERR_LEN, "stored frames: %s", se);
		}
	} else if (rc == 0 && strcmp(state, "failed") == 0) {
		*notfound = 2;
		snprintf(err, BASE_ERR_LEN, "the frames of \"%s\" could not be computed: %s", name, error ? error : "");
	} else {
		ensure_job(st, act, sim_sex_name(sx));
		*notfound = 3;
		snprintf(err, BASE_ERR_LEN, "the frames of \"%s\" (%s) are being computed: ask again shortly", name,
			 sim_sex_name(sx));
	}
	free(frames);
	free(error);
	q_activity_free(act);
	return j;
}
