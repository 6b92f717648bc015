/*
 * frames.c -- the activity frames file, models/frames/ACTIVITY-SEX.json
 * ("htat-frames/1", models/README.md): what the page's animation of a
 * built-in activity needs, derived once by `htat-sim frames` from the
 * model's forward kinematics (sim_activity_frames) so that htatd can answer
 * GET /api/v1/activities/{name}/frames without a model or Simbody.
 *
 * Writing (sim_frames_to_json), reading with every value checked
 * (sim_frames_parse, sim_frames_load), the one transform that places a
 * point fixed on the skull -- the HBE's centre of mass -- in ground from a
 * frame's two poses (sim_frames_skull_point, also used by
 * sim_activity_frames, so the tool and htatd place it with the same
 * operations), and the model version such a file is derived from.
 *
 * Part of CORE_CONTRACT, linked by htatd: plain C and jansson only, no
 * model, no Simbody, nothing global; files are read here, never written.
 */
#include "sim.h"

#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FRAMES_FORMAT "htat-frames/1"
#define FRAMES_MAX_POINTS 64
#define FRAMES_MAX_FRAMES 100000

static const char frames_ground[] = "ground: x anterior (direction of travel), y superior; metres";
static const char frames_pose[] =
	"torso and skull: origin x, y, z (m), then the rotation matrix row by row; torso is the torso's "
	"(T1's) frame in ground, skull the skull's frame in the torso's; a point x of the skull frame is at "
	"torso.origin + torso.R (skull.origin + skull.R x) in ground";

/* Free frames; NULL is a no-op. */
void sim_frames_free(struct sim_frames *f)
{
	if (!f)
		return;
	free(f->names);
	free(f->xy);
	free(f->torso);
	free(f->skull);
	free(f);
}

/* Ground x, y of the point head_com + off of the skull frame in frame i. */
void sim_frames_skull_point(const struct sim_frames *f, int i, const double off[3], double xy[2])
{
	const double *T = &f->torso[(size_t)i * 12], *S = &f->skull[(size_t)i * 12];
	double x[3], p[3];
	for (int a = 0; a < 3; a++)
		x[a] = f->head_com[a] + off[a];
	/* in the torso frame, then in ground: the order of sim_model_pose's
	 * body points under the torso pose, operation for operation */
	for (int a = 0; a < 3; a++)
		p[a] = S[a] + S[3 + 3 * a] * x[0] + S[3 + 3 * a + 1] * x[1] + S[3 + 3 * a + 2] * x[2];
	for (int a = 0; a < 2; a++)
		xy[a] = T[a] + T[3 + 3 * a] * p[0] + T[3 + 3 * a + 1] * p[1] + T[3 + 3 * a + 2] * p[2];
}

/* frames_dir/ACTIVITY-SEX.json into buf; -1 if it does not fit. */
int sim_frames_path(const char *frames_dir, const char *activity, enum sim_sex sex, char *buf, size_t len)
{
	int n = snprintf(buf, len, "%s/%s-%s.json", frames_dir, activity, sim_sex_name(sex));
	return n >= 0 && (size_t)n < len ? 0 : -1;
}

/* The content version of the files a run of a built-in activity reads, in
 * sim_prepare's order (hyoid.json, subjects.json, hbe.json,
 * fatigue_models.json, fatigue_levels.json, activities/ACTIVITY.sto).  `htat-sim frames`
 * refuses to write a file when this differs from sim_prepare's version. */
unsigned long long sim_frames_model_version(const char *models_dir, const char *activity)
{
	static const char *const files[] = {"hyoid.json", "subjects.json", "hbe.json", "fatigue_models.json", "fatigue_levels.json"};
	char path[4096];
	unsigned long long h = SIM_HASH64_INIT;
	for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
		snprintf(path, sizeof path, "%s/%s", models_dir, files[i]);
		h = sim_hash_file(path, h);
	}
	snprintf(path, sizeof path, "%s/activities/%s.sto", models_dir, activity);
	return sim_hash_file(path, h);
}

static json_t *reals(const double *v, int n)
{
	json_t *a = json_array();
	for (int i = 0; a && i < n; i++)
		if (json_array_append_new(a, json_real(v[i])) != 0) {
			json_decref(a);
			return NULL;
		}
	return a;
}

/* Append s to the buffer *b of *len bytes used, *cap allocated. */
static int append(char **b, size_t *len, size_t *cap, const char *s)
{
	size_t n = strlen(s);
	if (*len + n + 1 > *cap) {
		size_t c = (*cap ? *cap : 4096);
		while (c < *len + n + 1)
			c *= 2;
		char *nb = realloc(*b, c);
		if (!nb)
			return -1;
		*b = nb;
		*cap = c;
	}
	memcpy(*b + *len, s, n + 1);
	*len += n;
	return 0;
}

/* The file's text: the header keys indented, one frame per line, every
 * number with 17 significant digits (so reading gives back every bit).
 * f must have no "hbe" point.  Heap string, free() it; NULL when out of
 * memory. */
char *sim_frames_to_json(const struct sim_frames *f, const struct sim_frames_info *info)
{
	char ver[17];
	snprintf(ver, sizeof ver, "%016llx", info->model_version);
	json_t *names = json_array();
	for (int j = 0; names && j < f->npoints; j++)
		json_array_append_new(names, json_string(f->names[j]));
	json_t *hdr = json_pack("{s:s, s:s, s:s, s:s, s:f, s:s, s:f, s:s, s:o, s:o, s:s}", "format", FRAMES_FORMAT,
				"activity", info->activity, "sex", sim_sex_name(info->sex), "subject", info->subject,
				"stature_m", info->stature_m, "model_version", ver, "dt_s", f->dt, "frame",
				frames_ground, "points", names, "head_com_m", reals(f->head_com, 3), "pose", frames_pose);
	const size_t flags = JSON_REAL_PRECISION(17);
	char *head = hdr ? json_dumps(hdr, JSON_INDENT(2) | flags) : NULL;
	json_decref(hdr);
	char *out = NULL;
	size_t len = 0, cap = 0;
	/* the header without its closing "\n}", then the frames */
	char *close = head ? strrchr(head, '}') : NULL;
	if (!close || close == head || close[-1] != '\n')
		goto fail;
	close[-1] = '\0';
	if (append(&out, &len, &cap, head) != 0 || append(&out, &len, &cap, ",\n  \"frames\": [\n") != 0)
		goto fail;
	for (int i = 0; i < f->nframes; i++) {
		json_t *xy = json_array();
		for (int j = 0; xy && j < f->npoints; j++)
			json_array_append_new(xy, reals(&f->xy[((size_t)i * (size_t)f->npoints + (size_t)j) * 2], 2));
		json_t *fr = json_pack("{s:o, s:o, s:o}", "xy", xy, "torso", reals(&f->torso[(size_t)i * 12], 12),
				       "skull", reals(&f->skull[(size_t)i * 12], 12));
		char *line = fr ? json_dumps(fr, JSON_COMPACT | flags) : NULL;
		json_decref(fr);
		int bad = !line || append(&out, &len, &cap, "    ") != 0 || append(&out, &len, &cap, line) != 0 ||
			  append(&out, &len, &cap, i + 1 < f->nframes ? ",\n" : "\n") != 0;
		free(line);
		if (bad)
			goto fail;
	}
	if (append(&out, &len, &cap, "  ]\n}\n") != 0)
		goto fail;
	free(head);
	return out;
fail:
	free(head);
	free(out);
	return NULL;
}

/* n finite numbers of the array a into out: 0, or -1. */
static int numbers(const json_t *a, double *out, size_t n)
{
	if (!json_is_array(a) || json_array_size(a) != n)
		return -1;
	for (size_t i = 0; i < n; i++) {
		const json_t *v = json_array_get(a, i);
		if (!json_is_number(v) || !isfinite(json_number_value(v)))
			return -1;
		out[i] = json_number_value(v);
	}
	return 0;
}

/* A 3x3 rotation (row-major): orthonormal within 1e-9. */
static int rotation_ok(const double *R)
{
	for (int r = 0; r < 3; r++)
		for (int c = 0; c < 3; c++) {
			double d = R[3 * r] * R[3 * c] + R[3 * r + 1] * R[3 * c + 1] + R[3 * r + 2] * R[3 * c + 2];
			if (fabs(d - (r == c)) > 1e-9)
				return 0;
		}
	return 1;
}

/* Parse a frames file's text, checking every value (see sim.h). */
/* The file's parts other than the frames, checked into info and *dt; the
 * points, head_com_m and frames are borrowed from root. */
static int parse_header(json_t *root, struct sim_frames_info *info, double *dt, json_t **points, json_t **com,
			json_t **frames, char *err)
{
	json_error_t je;
	const char *format, *activity, *sex, *subject, *ver, *frame, *pose;
	double stature;
	if (json_unpack_ex(root, &je, JSON_STRICT, "{s:s, s:s, s:s, s:s, s:F, s:s, s:F, s:s, s:o, s:o, s:s, s:o}",
			   "format", &format, "activity", &activity, "sex", &sex, "subject", &subject, "stature_m",
			   &stature, "model_version", &ver, "dt_s", dt, "frame", &frame, "points", points,
			   "head_com_m", com, "pose", &pose, "frames", frames) != 0)
		return sim_error(err, SIM_EINVAL, "%s", je.text);
	(void)frame, (void)pose;
	if (strcmp(format, FRAMES_FORMAT) != 0)
		return sim_error(err, SIM_EINVAL, "format: expected \"%s\", got \"%.40s\"", FRAMES_FORMAT, format);
	if (strlen(activity) >= SIM_NAME_LEN || strlen(subject) >= SIM_NAME_LEN)
		return sim_error(err, SIM_EINVAL, "activity and subject: at most %d bytes", SIM_NAME_LEN - 1);
	snprintf(info->activity, sizeof info->activity, "%s", activity);
	snprintf(info->subject, sizeof info->subject, "%s", subject);
	if (sim_sex_parse(sex, &info->sex) != 0)
		return sim_error(err, SIM_EINVAL, "sex: must be female or male");
	char *end;
	errno = 0;
	info->model_version = strtoull(ver, &end, 16);
	if (strlen(ver) != 16 || *end || errno)
		return sim_error(err, SIM_EINVAL, "model_version: expected 16 hex digits");
	if (!(stature > 0.5 && stature < 2.5))
		return sim_error(err, SIM_EINVAL, "stature_m: must be between 0.5 and 2.5 m");
	info->stature_m = stature;
	if (!(*dt > 0) || !isfinite(*dt))
		return sim_error(err, SIM_EINVAL, "dt_s: must be positive");
	size_t np = json_array_size(*points), nf = json_array_size(*frames);
	if (!json_is_array(*points) || np < 1 || np > FRAMES_MAX_POINTS)
		return sim_error(err, SIM_EINVAL, "points: 1 to %d names", FRAMES_MAX_POINTS);
	if (!json_is_array(*frames) || nf < 1 || nf > FRAMES_MAX_FRAMES)
		return sim_error(err, SIM_EINVAL, "frames: 1 to %d frames", FRAMES_MAX_FRAMES);
	return 0;
}

/* Room for nf frames of np points, or NULL. */
static struct sim_frames *frames_alloc(size_t np, size_t nf)
{
	struct sim_frames *f = calloc(1, sizeof *f);
	if (f) {
		f->names = calloc(np, sizeof *f->names);
		f->xy = malloc(nf * np * 2 * sizeof *f->xy);
		f->torso = malloc(nf * 12 * sizeof *f->torso);
		f->skull = malloc(nf * 12 * sizeof *f->skull);
	}
	if (f && (!f->names || !f->xy || !f->torso || !f->skull)) {
		sim_frames_free(f);
		f = NULL;
	}
	if (f) {
		f->nframes = (int)nf;
		f->npoints = (int)np;
	}
	return f;
}

/* The points' names and the head's centre of mass. */
static int parse_points(json_t *points, json_t *com, struct sim_frames *f, char *err)
{
	for (int j = 0; j < f->npoints; j++) {
		const char *s = json_string_value(json_array_get(points, (size_t)j));
		if (!s || !*s || strlen(s) >= SIM_NAME_LEN || strcmp(s, "hbe") == 0)
			return sim_error(err, SIM_EINVAL, "points[%d]: a name of 1 to %d bytes other than \"hbe\"", j,
					 SIM_NAME_LEN - 1);
		snprintf(f->names[j], SIM_NAME_LEN, "%s", s);
	}
	if (numbers(com, f->head_com, 3) != 0 || fabs(f->head_com[0]) + fabs(f->head_com[1]) + fabs(f->head_com[2]) > 1)
		return sim_error(err, SIM_EINVAL, "head_com_m: three numbers within 1 m of the skull's origin");
	return 0;
}

/* Frame i: its points' [x, y] and the torso's and skull's placements. */
static int parse_frame(json_t *fr, size_t i, struct sim_frames *f, char *err)
{
	json_error_t je;
	json_t *xy, *torso, *skull;
	size_t np = (size_t)f->npoints;
	if (json_unpack_ex(fr, &je, JSON_STRICT, "{s:o, s:o, s:o}", "xy", &xy, "torso", &torso, "skull", &skull) != 0)
		return sim_error(err, SIM_EINVAL, "frames[%zu]: %s", i, je.text);
	if (!json_is_array(xy) || json_array_size(xy) != np)
		return sim_error(err, SIM_EINVAL, "frames[%zu].xy: one [x, y] per point", i);
	for (size_t j = 0; j < np; j++)
		if (numbers(json_array_get(xy, j), &f->xy[(i * np + j) * 2], 2) != 0)
			return sim_error(err, SIM_EINVAL, "frames[%zu].xy[%zu]: two finite numbers", i, j);
	if (numbers(torso, &f->torso[i * 12], 12) != 0 || !rotation_ok(&f->torso[i * 12 + 3]))
		return sim_error(err, SIM_EINVAL, "frames[%zu].torso: an origin and a rotation matrix", i);
	if (numbers(skull, &f->skull[i * 12], 12) != 0 || !rotation_ok(&f->skull[i * 12 + 3]))
		return sim_error(err, SIM_EINVAL, "frames[%zu].skull: an origin and a rotation matrix", i);
	return 0;
}

int sim_frames_parse(const char *text, size_t len, struct sim_frames **out, struct sim_frames_info *info,
		     char *err)
{
	*out = NULL;
	memset(info, 0, sizeof *info);
	json_error_t je;
	json_t *root = json_loadb(text, len, JSON_REJECT_DUPLICATES, &je);
	if (!root)
		return sim_error(err, SIM_EPARSE, "line %d, column %d: %s", je.line, je.column, je.text);
	json_t *points, *com, *frames;
	double dt;
	struct sim_frames *f = NULL;
	int rc = parse_header(root, info, &dt, &points, &com, &frames, err);
	if (rc == 0 && (f = frames_alloc(json_array_size(points), json_array_size(frames))) == NULL)
		rc = sim_error(err, SIM_ENOMEM, "frames: out of memory");
	if (rc == 0) {
		f->dt = dt;
		rc = parse_points(points, com, f, err);
	}
	for (int i = 0; rc == 0 && i < f->nframes; i++)
		rc = parse_frame(json_array_get(frames, (size_t)i), (size_t)i, f, err);
	json_decref(root);
	if (rc != 0) {
		sim_frames_free(f);
		return rc;
	}
	*out = f;
	return 0;
}

/* Read and parse a frames file; errors are prefixed with the path. */
int sim_frames_load(const char *path, struct sim_frames **out, struct sim_frames_info *info, char *err)
{
	*out = NULL;
	FILE *fp = fopen(path, "rb");
	if (!fp)
		return sim_error(err, SIM_EIO, "%s: %s", path, strerror(errno));
	char *buf = NULL;
	size_t len = 0, cap = 0, n;
	int rc = 0;
	do {
		if (len + 65536 > cap) {
			char *nb = cap > ((size_t)64 << 20) ? NULL : realloc(buf, cap = len + 65536);
			if (!nb) {
				rc = sim_error(err, SIM_ENOMEM, "%s: too large or out of memory", path);
				break;
			}
			buf = nb;
		}
		n = fread(buf + len, 1, cap - len, fp);
		len += n;
	} while (n > 0);
	if (rc == 0 && ferror(fp))
		rc = sim_error(err, SIM_EIO, "%s: read error", path);
	fclose(fp);
	if (rc == 0) {
		char e[SIM_ERR_LEN];
		rc = sim_frames_parse(buf, len, out, info, e);
		if (rc != 0)
			sim_error(err, rc, "%s: %s", path, e);
	}
	free(buf);
	return rc;
}
