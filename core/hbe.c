/*
 * hbe.c -- headborne equipment and subjects.
 *
 * The HBE's checks, its default inertia, its composition with the head and
 * the HBE presets and subjects files (models/hbe.json, models/subjects.json).
 * Pure computation on structs: no Simbody, no model (the weight moment and
 * the subject's scaling of the model are in scale.c), nothing global; files
 * are only read here, never written.  Part of CORE_CONTRACT: htatd links
 * it.
 */
#include "sim_int.h"

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Limits of a plausible HBE. They catch unit mistakes (grams, centimetres)
 * rather than encode any equipment standard. */
#define HBE_MAX_MASS_KG 10.0
#define HBE_MAX_OFFSET_M 0.5
#define HBE_MAX_INERTIA 1.0

void sim_hbe_default_inertia(double mass_kg, double inertia[6])
{
	double i = mass_kg * SIM_HBE_GYRATION_M * SIM_HBE_GYRATION_M;
	inertia[0] = inertia[1] = inertia[2] = i;
	inertia[3] = inertia[4] = inertia[5] = 0;
}

/* The eigenvalues of the symmetric inertia I (xx yy zz xy xz yz, the
 * matrix's entries as inertia_mat below), largest first: the principal
 * moments (the closed form for symmetric 3x3 matrices). */
static void principal_moments(const double I[6], double e[3])
{
	double p1 = I[3] * I[3] + I[4] * I[4] + I[5] * I[5];
	if (p1 == 0) {
		e[0] = fmax(I[0], fmax(I[1], I[2]));
		e[2] = fmin(I[0], fmin(I[1], I[2]));
		e[1] = I[0] + I[1] + I[2] - e[0] - e[2];
		return;
	}
	double q = (I[0] + I[1] + I[2]) / 3;
	double a = I[0] - q, b = I[1] - q, c = I[2] - q;
	double p = sqrt((a * a + b * b + c * c + 2 * p1) / 6);
	/* det((I - qE) / p) / 2 */
	double det = a * (b * c - I[5] * I[5]) - I[3] * (I[3] * c - I[5] * I[4]) + I[4] * (I[3] * I[5] - b * I[4]);
	double r = det / (2 * p * p * p);
	double phi = r <= -1 ? M_PI / 3 : r >= 1 ? 0 : acos(r) / 3;
	e[0] = q + 2 * p * cos(phi);
	e[2] = q + 2 * p * cos(phi + 2 * M_PI / 3);
	e[1] = 3 * q - e[0] - e[2];
}

int sim_hbe_validate(const struct sim_hbe *h, char *err)
{
	if (!isfinite(h->mass_kg) || h->mass_kg < 0 || h->mass_kg > HBE_MAX_MASS_KG)
		return sim_error(err, SIM_EINVAL, "hbe.mass_kg: must be between 0 and %g kg", HBE_MAX_MASS_KG);
	for (int i = 0; i < 3; i++) {
		if (!isfinite(h->com_m[i]) || fabs(h->com_m[i]) > HBE_MAX_OFFSET_M)
			return sim_error(err, SIM_EINVAL, "hbe.com_m[%d]: must be within +-%g m of the head's centre of mass",
					 i, HBE_MAX_OFFSET_M);
	}
	const double *I = h->inertia_kgm2;
	for (int i = 0; i < 6; i++) {
		if (!isfinite(I[i]) || fabs(I[i]) > HBE_MAX_INERTIA)
			return sim_error(err, SIM_EINVAL, "hbe.inertia_kgm2[%d]: must be finite and below %g kg m^2", i,
					 HBE_MAX_INERTIA);
	}
	for (int i = 0; i < 3; i++) {
		if (I[i] < 0)
			return sim_error(err, SIM_EINVAL, "hbe.inertia_kgm2[%d]: moments of inertia must be >= 0", i);
	}
	/* Principal-moment triangle inequality, with a tolerance for rounding. */
	double tol = 1e-12 + 1e-9 * (I[0] + I[1] + I[2]);
	if (I[0] + I[1] + tol < I[2] || I[1] + I[2] + tol < I[0] || I[0] + I[2] + tol < I[1])
		return sim_error(err, SIM_EINVAL, "hbe.inertia_kgm2: violates the triangle inequality");
	/* With products of inertia the diagonal alone says little: the
	 * principal moments must be >= 0 and meet the triangle inequality too
	 * ([0.1, 0.1, 0.1, 0.06, 0, 0] has 0.16, 0.1, 0.04, and failed every
	 * run in Simbody instead of at submission). */
	double e[3];
	principal_moments(I, e);
	if (e[2] < -tol)
		return sim_error(err, SIM_EINVAL,
		                 "hbe.inertia_kgm2: the products of inertia are too large: a principal moment is %.3g "
		                 "(must be >= 0)",
		                 e[2]);
	if (e[1] + e[2] + tol < e[0])
		return sim_error(
		    err, SIM_EINVAL,
		    "hbe.inertia_kgm2: the principal moments %.3g, %.3g, %.3g violate the triangle inequality "
		    "(the products of inertia are too large)",
		    e[0], e[1], e[2]);
	return 0;
}

/* Inertia (about the COM, 6 components) as a symmetric 3x3. */
static void inertia_mat(const double I[6], double M[3][3])
{
	M[0][0] = I[0], M[1][1] = I[1], M[2][2] = I[2];
	M[0][1] = M[1][0] = I[3];
	M[0][2] = M[2][0] = I[4];
	M[1][2] = M[2][1] = I[5];
}

/* Add the parallel-axis term of mass m displaced by d to M. */
static void parallel_axis(double M[3][3], double m, const double d[3])
{
	double dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
	for (int r = 0; r < 3; r++)
		for (int c = 0; c < 3; c++)
			M[r][c] += m * ((r == c ? dd : 0) - d[r] * d[c]);
}

void sim_hbe_compose(const struct sim_body *head, const struct sim_hbe *h, struct sim_body *out)
{
	struct sim_body o = *head;
	double mh = head->mass, me = h->mass_kg, mt = mh + me;
	double ce[3], c[3];
	for (int i = 0; i < 3; i++) {
		ce[i] = head->com[i] + h->com_m[i];
		c[i] = mt > 0 ? (mh * head->com[i] + me * ce[i]) / mt : head->com[i];
	}
	double Mh[3][3], Me[3][3], dh[3], de[3];
	inertia_mat(head->inertia, Mh);
	inertia_mat(h->inertia_kgm2, Me);
	for (int i = 0; i < 3; i++) {
		dh[i] = head->com[i] - c[i];
		de[i] = ce[i] - c[i];
	}
	parallel_axis(Mh, mh, dh);
	parallel_axis(Me, me, de);
	o.mass = mt;
	memcpy(o.com, c, sizeof c);
	o.inertia[0] = Mh[0][0] + Me[0][0];
	o.inertia[1] = Mh[1][1] + Me[1][1];
	o.inertia[2] = Mh[2][2] + Me[2][2];
	o.inertia[3] = Mh[0][1] + Me[0][1];
	o.inertia[4] = Mh[0][2] + Me[0][2];
	o.inertia[5] = Mh[1][2] + Me[1][2];
	*out = o;
}

/* ---- files ------------------------------------------------------------- */

/* Read a number array of n entries from obj[key] into out. */
static int get_vec(json_t *obj, const char *key, double *out, int n, const char *where, char *err)
{
	json_t *a = json_object_get(obj, key);
	if (!json_is_array(a) || (int)json_array_size(a) != n)
		return sim_error(err, SIM_EINVAL, "%s.%s: must be an array of %d numbers", where, key, n);
	for (int i = 0; i < n; i++) {
		json_t *v = json_array_get(a, (size_t)i);
		if (!json_is_number(v))
			return sim_error(err, SIM_EINVAL, "%s.%s[%d]: must be a number", where, key, i);
		out[i] = json_number_value(v);
	}
	return 0;
}

static int get_num(json_t *obj, const char *key, double *out, const char *where, char *err)
{
	json_t *v = json_object_get(obj, key);
	if (!json_is_number(v))
		return sim_error(err, SIM_EINVAL, "%s.%s: must be a number", where, key);
	*out = json_number_value(v);
	return 0;
}

static int get_str(json_t *obj, const char *key, char *out, size_t len, const char *where, char *err)
{
	json_t *v = json_object_get(obj, key);
	if (!json_is_string(v))
		return sim_error(err, SIM_EINVAL, "%s.%s: must be a string", where, key);
	if (json_string_length(v) >= len)
		return sim_error(err, SIM_EINVAL, "%s.%s: longer than %zu characters", where, key, len - 1);
	memcpy(out, json_string_value(v), json_string_length(v) + 1);
	return 0;
}

static json_t *load_list(const char *path, const char *format, const char *key, char *err, int *rc)
{
	json_error_t je;
	json_t *root = json_load_file(path, JSON_REJECT_DUPLICATES, &je);
	if (root == NULL) {
		/* jansson fails without a word when memory runs out (a worker's limit) */
		*rc = (json_error_code(&je) == json_error_out_of_memory || je.text[0] == '\0')
			      ? sim_error(err, SIM_ENOMEM, "%s: out of memory", path)
			      : sim_error(err, SIM_EPARSE, "%s:%d:%d: %s", path, je.line, je.column, je.text);
		return NULL;
	}
	json_t *f = json_object_get(root, "format");
	if (!json_is_string(f) || strcmp(json_string_value(f), format) != 0) {
		*rc = sim_error(err, SIM_EPARSE, "%s: format: expected \"%s\"", path, format);
		json_decref(root);
		return NULL;
	}
	if (!json_is_array(json_object_get(root, key))) {
		*rc = sim_error(err, SIM_EPARSE, "%s: %s: must be an array", path, key);
		json_decref(root);
		return NULL;
	}
	return root;
}

int sim_hbe_presets_load(const char *path, struct sim_hbe_preset **out, int *n, char *err)
{
	int rc = 0;
	*out = NULL;
	*n = 0;
	json_t *root = load_list(path, "htat-hbe/1", "presets", err, &rc);
	if (root == NULL)
		return rc;
	json_t *arr = json_object_get(root, "presets");
	size_t cnt = json_array_size(arr);
	struct sim_hbe_preset *p = calloc(cnt ? cnt : 1, sizeof *p);
	if (p == NULL) {
		json_decref(root);
		return sim_error(err, SIM_ENOMEM, "%s: out of memory", path);
	}
	for (size_t i = 0; i < cnt && rc == 0; i++) {
		json_t *o = json_array_get(arr, i);
		char where[64];
		snprintf(where, sizeof where, "presets[%zu]", i);
		if (!json_is_object(o)) {
			rc = sim_error(err, SIM_EPARSE, "%s: %s: must be an object", path, where);
			break;
		}
		if ((rc = get_str(o, "id", p[i].id, sizeof p[i].id, where, err)) != 0 ||
		    (rc = get_str(o, "label", p[i].label, sizeof p[i].label, where, err)) != 0 ||
		    (rc = get_str(o, "source", p[i].source, sizeof p[i].source, where, err)) != 0 ||
		    (rc = get_num(o, "mass_kg", &p[i].hbe.mass_kg, where, err)) != 0 ||
		    (rc = get_vec(o, "com_m", p[i].hbe.com_m, 3, where, err)) != 0)
			break;
		if (json_object_get(o, "inertia_kgm2") != NULL) {
			if ((rc = get_vec(o, "inertia_kgm2", p[i].hbe.inertia_kgm2, 6, where, err)) != 0)
				break;
		} else {
			sim_hbe_default_inertia(p[i].hbe.mass_kg, p[i].hbe.inertia_kgm2);
		}
		char e2[SIM_ERR_LEN];
		if ((rc = sim_hbe_validate(&p[i].hbe, e2)) != 0) {
			sim_error(err, SIM_EINVAL, "%s: %s (%s): %s", path, where, p[i].id, e2);
			break;
		}
	}
	json_decref(root);
	if (rc != 0) {
		free(p);
		return rc < 0 ? rc : SIM_EINVAL;
	}
	*out = p;
	*n = (int)cnt;
	return 0;
}

const struct sim_hbe_preset *sim_hbe_preset_find(const struct sim_hbe_preset *p, int n, const char *id)
{
	for (int i = 0; i < n; i++)
		if (strcmp(p[i].id, id) == 0)
			return &p[i];
	return NULL;
}

int sim_sex_parse(const char *s, enum sim_sex *out)
{
	if (strcmp(s, "female") == 0)
		*out = SIM_FEMALE;
	else if (strcmp(s, "male") == 0)
		*out = SIM_MALE;
	else
		return SIM_EINVAL;
	return 0;
}

const char *sim_sex_name(enum sim_sex s) { return s == SIM_MALE ? "male" : "female"; }

int sim_subjects_load(const char *path, struct sim_subject **out, int *n, char *err)
{
	int rc = 0;
	*out = NULL;
	*n = 0;
	json_t *root = load_list(path, "htat-subjects/1", "subjects", err, &rc);
	if (root == NULL)
		return rc;
	json_t *arr = json_object_get(root, "subjects");
	size_t cnt = json_array_size(arr);
	struct sim_subject *s = calloc(cnt ? cnt : 1, sizeof *s);
	if (s == NULL) {
		json_decref(root);
		return sim_error(err, SIM_ENOMEM, "%s: out of memory", path);
	}
	for (size_t i = 0; i < cnt && rc == 0; i++) {
		json_t *o = json_array_get(arr, i);
		char where[64], sex[16];
		snprintf(where, sizeof where, "subjects[%zu]", i);
		if (!json_is_object(o)) {
			rc = sim_error(err, SIM_EPARSE, "%s: %s: must be an object", path, where);
			break;
		}
		if ((rc = get_str(o, "id", s[i].id, sizeof s[i].id, where, err)) != 0 ||
		    (rc = get_str(o, "sex", sex, sizeof sex, where, err)) != 0 ||
		    (rc = get_num(o, "stature_m", &s[i].stature_m, where, err)) != 0 ||
		    (rc = get_num(o, "mass_kg", &s[i].mass_kg, where, err)) != 0 ||
		    (rc = get_num(o, "extensor_scale", &s[i].extensor_scale, where, err)) != 0 ||
		    (rc = get_num(o, "flexor_scale", &s[i].flexor_scale, where, err)) != 0)
			break;
		if (sim_sex_parse(sex, &s[i].sex) != 0) {
			rc = sim_error(err, SIM_EINVAL, "%s: %s.sex: must be \"female\" or \"male\"", path, where);
			break;
		}
		if (!(s[i].stature_m > 0.5 && s[i].stature_m < 2.5) || !(s[i].mass_kg > 20 && s[i].mass_kg < 250) ||
		    !(s[i].extensor_scale > 0) || !(s[i].flexor_scale > 0)) {
			rc = sim_error(err, SIM_EINVAL, "%s: %s: stature, mass or scales out of range", path, where);
			break;
		}
	}
	json_decref(root);
	if (rc != 0) {
		free(s);
		return rc < 0 ? rc : SIM_EINVAL;
	}
	*out = s;
	*n = (int)cnt;
	return 0;
}

const struct sim_subject *sim_subject_find(const struct sim_subject *s, int n, enum sim_sex sex)
{
	for (int i = 0; i < n; i++)
		if (s[i].sex == sex)
			return &s[i];
	return NULL;
}
