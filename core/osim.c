/*
 * osim.c -- importer for the subset of OpenSim 4 .osim XML that the
 * Mortensen 2018 HYOID head-neck model uses, producing a struct sim_model
 * (models/README.md lists the rules: what is carried, dropped, rejected).
 *
 * The file is read with libxml2 without network access and without
 * substituting entities (XML_PARSE_NONET, no XML_PARSE_NOENT / DTDLOAD).
 * Anything the model format cannot carry faithfully -- wrapping, moving or
 * conditional path points, nonlinear coupling, other joint, constraint or
 * muscle types, enabled actuators -- is refused with SIM_EUNSUPPORTED naming
 * the element, never approximated.  Nothing here writes files or uses
 * globals; kinematics come from model.c.
 *
 * Like sim_model_parse(), sim_osim_import() sets errno to the magnitude of
 * the SIM_E* code when it returns NULL (sim.h's constructors cannot return
 * the code): SIM_EIO unreadable file, SIM_EPARSE malformed XML or a missing
 * or malformed required element, SIM_EUNSUPPORTED, SIM_EINVAL bad options or
 * a physically invalid model, SIM_ENOMEM.
 */
#include "sim_int.h"

#include <errno.h>
#include <libxml/parser.h>
#include <libxml/tree.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <strings.h>
#include <string.h>
#include <strings.h>

#define MAX_FILE (256L << 20) /* refuse .osim files above 256 MiB */
#define MAX_LOCAL_FRAMES 8    /* PhysicalOffsetFrames per joint */
#define MAX_KNOTS 4096        /* points of a spline */
#define LINE_TOL 1e-9         /* collinearity of spline points, relative */
#define AXIS_TOL 1e-9         /* orthonormality of gimbal axes */
#define GROUP_DLDTHETA 1e-7   /* m/rad: a muscle crosses a level above this */

/* ------------------------------------------------------------------------ */
/* the importer's state                                                      */
/* ------------------------------------------------------------------------ */

struct ox_frame {
	int body;          /* file body index, -1 = ground */
	double loc[3], ori[3];
};

struct ox_body {
	char name[SIM_NAME_LEN];
	xmlNodePtr node;
	double mass, com[3], inertia[6];
	int joint;         /* the joint whose child it is, -1 none */
	int npts;          /* path points on it */
	bool bushed;       /* named by a bushing */
	bool keep;
	int out;           /* index in the model, -1 dropped */
};

struct ox_coord {
	char name[SIM_NAME_LEN];
	xmlNodePtr node;
	int joint;         /* defining joint (file index) */
	double range[2], def;
	bool locked, prescribed;
	int out;           /* master index in the model, -1 */
};

struct ox_joint {
	char name[SIM_NAME_LEN];
	xmlNodePtr node;
	bool custom;       /* CustomJoint, else WeldJoint */
	struct ox_frame pf, cf;
	xmlNodePtr ta[6];  /* rotation1..3, translation1..3 */
	double axes[3][3], ratio[3], k[3], d[3];
	int master[3];     /* ox_coord index, -1 locked */
};

struct ox_coupler {
	xmlNodePtr node;
	int dep, indep;    /* ox_coord indices */
	double slope;
};

struct ox_bushing {
	xmlNodePtr node;
	int b1, b2;
	double k[3], d[3];
};

struct ox_muscle {
	char name[SIM_NAME_LEN];
	xmlNodePtr node;
	struct sim_muscle_params mp;
	struct sim_curve_params cp;
	int npts;
	struct sim_path_point pts[SIM_MAX_PATH]; /* body = file index */
};

struct sbuf {
	char *s;
	size_t len, cap;
	bool oom;
};

struct ox {
	const char *file;  /* basename, for messages */
	char *err;
	xmlNodePtr model;
	int nb, nj, nc, ncpl, nbush, nmus;
	struct ox_body *b;
	struct ox_joint *j;
	struct ox_coord *c;
	struct ox_coupler *cpl;
	struct ox_bushing *bush;
	struct ox_muscle *mus;
	int root;          /* file joint index of the ground joint */
	struct sbuf ignored; /* disabled components, for the attribution */
	struct sbuf notes;   /* other remarks for the attribution */
	struct sbuf replaced; /* names of the bodies whose inertias were replaced */
};

static void sb_printf(struct sbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

static void sb_printf(struct sbuf *b, const char *fmt, ...)
{
	va_list ap;
	if (b->oom)
		return;
	va_start(ap, fmt);
	int n = vsnprintf(NULL, 0, fmt, ap);
	va_end(ap);
	if (n < 0) {
		b->oom = true;
		return;
	}
	if (b->len + (size_t)n + 1 > b->cap) {
		size_t cap = b->cap ? b->cap : 256;
		while (cap < b->len + (size_t)n + 1)
			cap *= 2;
		char *s = realloc(b->s, cap);
		if (s == NULL) {
			b->oom = true;
			return;
		}
		b->s = s;
		b->cap = cap;
	}
	va_start(ap, fmt);
	vsnprintf(b->s + b->len, b->cap - b->len, fmt, ap);
	va_end(ap);
	b->len += (size_t)n;
}

/* ------------------------------------------------------------------------ */
/* XML helpers                                                               */
/* ------------------------------------------------------------------------ */

/* Append prefix and the trimmed text of n, if n has any. */
static void sb_text(struct sbuf *b, const char *prefix, xmlNodePtr n)
{
	if (n == NULL)
		return;
	xmlChar *v = xmlNodeGetContent(n);
	const char *s = v != NULL ? (const char *)v : "";
	while (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r')
		s++;
	int k = (int)strlen(s);
	while (k > 0 && (s[k - 1] == ' ' || s[k - 1] == '\t' || s[k - 1] == '\n' || s[k - 1] == '\r'))
		k--;
	if (k > 0)
		sb_printf(b, "%s%.*s", prefix, k, s);
	xmlFree(v);
}

static bool is_el(xmlNodePtr n, const char *name)
{
	return n != NULL && n->type == XML_ELEMENT_NODE && strcmp((const char *)n->name, name) == 0;
}

static xmlNodePtr next_el(xmlNodePtr n)
{
	while (n != NULL && n->type != XML_ELEMENT_NODE)
		n = n->next;
	return n;
}

static xmlNodePtr first_el(xmlNodePtr n)
{
	return n != NULL ? next_el(n->children) : NULL;
}

static xmlNodePtr child(xmlNodePtr n, const char *name)
{
	for (xmlNodePtr c = first_el(n); c != NULL; c = next_el(c->next))
		if (is_el(c, name))
			return c;
	return NULL;
}

static const char *tag(xmlNodePtr n)
{
	return (const char *)n->name;
}

/* The element's name attribute copied into out (empty if none). */
static void name_attr(xmlNodePtr n, char *out, size_t len)
{
	xmlChar *v = xmlGetProp(n, (const xmlChar *)"name");
	out[0] = '\0';
	if (v != NULL) {
		snprintf(out, len, "%s", (const char *)v);
		xmlFree(v);
	}
}

/* A name worth quoting: present and not just the tag in lower case, as
 * OpenSim names its property objects ("geometrypath", "wrapobjectset"). */
static bool proper_name(xmlNodePtr n, char *nm, size_t len)
{
	name_attr(n, nm, len);
	return nm[0] != '\0' && strcasecmp(nm, tag(n)) != 0;
}

/* "Tag \"name\"" of n, then " of Tag \"name\"" of its nearest properly
 * named ancestor below the model-level component it belongs to (a member
 * of a Set, or Ground), then " in Tag \"name\"" of that component. */
static void describe(xmlNodePtr n, char *out, size_t len)
{
	char nm[96], tn[96];
	xmlNodePtr top = NULL, mid = NULL;
	for (xmlNodePtr a = n; a != NULL && a->parent != NULL && a->parent->type == XML_ELEMENT_NODE; a = a->parent) {
		xmlNodePtr p = a->parent;
		if (is_el(p, "Model")) {
			top = a;
			break;
		}
		if (is_el(p, "objects") && p->parent != NULL && p->parent->parent != NULL &&
		    is_el(p->parent->parent, "Model")) {
			top = a;
			break;
		}
	}
	for (xmlNodePtr a = n->parent; top != NULL && top != n && a != NULL && a != top && mid == NULL; a = a->parent)
		if (a->type == XML_ELEMENT_NODE && proper_name(a, tn, sizeof(tn)))
			mid = a;
	name_attr(n, nm, sizeof(nm));
	int k;
	if (nm[0] != '\0')
		k = snprintf(out, len, "%s \"%s\"", tag(n), nm);
	else
		k = snprintf(out, len, "%s", tag(n));
	if (mid != NULL && k >= 0 && (size_t)k < len) {
		proper_name(mid, tn, sizeof(tn));
		int k2 = snprintf(out + k, len - (size_t)k, " of %s \"%s\"", tag(mid), tn);
		k = k2 < 0 ? k2 : k + k2;
	}
	if (top != NULL && top != n && k >= 0 && (size_t)k < len) {
		name_attr(top, tn, sizeof(tn));
		if (tn[0] != '\0')
			snprintf(out + k, len - (size_t)k, " in %s \"%s\"", tag(top), tn);
		else
			snprintf(out + k, len - (size_t)k, " in %s", tag(top));
	}
}

static int fail(struct ox *x, int code, xmlNodePtr n, const char *fmt, ...) __attribute__((format(printf, 4, 5)));

/* Fill err with "file:line: Element \"name\" in Owner \"name\": message". */
static int fail(struct ox *x, int code, xmlNodePtr n, const char *fmt, ...)
{
	char what[160], msg[SIM_ERR_LEN];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof(msg), fmt, ap);
	va_end(ap);
	if (n == NULL)
		return sim_error(x->err, code, "%s: %s", x->file, msg);
	describe(n, what, sizeof(what));
	return sim_error(x->err, code, "%s:%ld: %s: %s", x->file, xmlGetLineNo(n), what, msg);
}

/* Whitespace-trimmed text content of n into out; false if it does not fit. */
static bool text_of(xmlNodePtr n, char *out, size_t len)
{
	xmlChar *v = xmlNodeGetContent(n);
	const char *s = v != NULL ? (const char *)v : "";
	while (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r')
		s++;
	size_t k = strlen(s);
	while (k > 0 && (s[k - 1] == ' ' || s[k - 1] == '\t' || s[k - 1] == '\n' || s[k - 1] == '\r'))
		k--;
	bool ok = k < len;
	if (ok) {
		memcpy(out, s, k);
		out[k] = '\0';
	}
	xmlFree(v);
	return ok;
}

/* Numbers in n's text: up to max into out, the count in *count. */
static int num_list(struct ox *x, xmlNodePtr n, double *out, int max, int *count)
{
	xmlChar *v = xmlNodeGetContent(n);
	const char *s = v != NULL ? (const char *)v : "";
	int k = 0, rc = 0;
	for (;;) {
		char *end;
		while (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r')
			s++;
		if (*s == '\0')
			break;
		double d = strtod(s, &end);
		if (end == s || !isfinite(d) || (*end != '\0' && *end != ' ' && *end != '\t' && *end != '\n' && *end != '\r')) {
			rc = fail(x, SIM_EPARSE, n, "not a list of finite numbers");
			break;
		}
		if (k >= max) {
			rc = fail(x, SIM_EUNSUPPORTED, n, "more than %d numbers", max);
			break;
		}
		out[k++] = d;
		s = end;
	}
	xmlFree(v);
	*count = k;
	return rc;
}

/* Exactly n numbers from child element `name` of p; if it is absent, an
 * error when required, else out is left as it is. */
static int nums(struct ox *x, xmlNodePtr p, const char *name, int n, double *out, bool required)
{
	xmlNodePtr c = child(p, name);
	double tmp[16];
	int k, rc;
	if (c == NULL) {
		if (required)
			return fail(x, SIM_EPARSE, p, "missing <%s>", name);
		return 0;
	}
	if ((rc = num_list(x, c, tmp, 16, &k)) != 0)
		return rc;
	if (k != n)
		return fail(x, SIM_EPARSE, c, "must hold %d number%s, not %d", n, n == 1 ? "" : "s", k);
	memcpy(out, tmp, (size_t)n * sizeof(double));
	return 0;
}

/* Boolean child element (true/false); def when absent. */
static int boolean(struct ox *x, xmlNodePtr p, const char *name, bool def, bool *out)
{
	char t[16];
	xmlNodePtr c = child(p, name);
	*out = def;
	if (c == NULL)
		return 0;
	if (!text_of(c, t, sizeof(t)))
		return fail(x, SIM_EPARSE, c, "must be true or false");
	if (strcmp(t, "true") == 0 || strcmp(t, "1") == 0)
		*out = true;
	else if (strcmp(t, "false") == 0 || strcmp(t, "0") == 0)
		*out = false;
	else
		return fail(x, SIM_EPARSE, c, "must be true or false, not \"%s\"", t);
	return 0;
}

/* The element's name attribute, which must exist and fit. */
static int get_name(struct ox *x, xmlNodePtr n, char out[SIM_NAME_LEN])
{
	xmlChar *v = xmlGetProp(n, (const xmlChar *)"name");
	int rc = 0;
	if (v == NULL || v[0] == '\0')
		rc = fail(x, SIM_EPARSE, n, "missing name attribute");
	else if (strlen((const char *)v) >= SIM_NAME_LEN)
		rc = fail(x, SIM_EINVAL, n, "name longer than %d bytes", SIM_NAME_LEN - 1);
	else
		memcpy(out, v, strlen((const char *)v) + 1);
	xmlFree(v);
	return rc;
}

static int body_index(const struct ox *x, const char *name)
{
	for (int i = 0; i < x->nb; i++)
		if (strcmp(x->b[i].name, name) == 0)
			return i;
	return -2;
}

static int coord_index(const struct ox *x, const char *name)
{
	for (int i = 0; i < x->nc; i++)
		if (strcmp(x->c[i].name, name) == 0)
			return i;
	return -1;
}

/* A socket path ("/bodyset/skull", "../skull", "/ground") naming a body or
 * ground: the file body index or -1 for ground, else -2. */
static int path_body(const struct ox *x, const char *path)
{
	const char *s = strrchr(path, '/');
	s = s != NULL ? s + 1 : path;
	if (strcmp(s, "ground") == 0)
		return -1;
	return body_index(x, s);
}

/* Body (or ground when allowed) named by the text of child `name` of p. */
static int socket_body(struct ox *x, xmlNodePtr p, const char *name, bool allow_ground, int *out)
{
	char t[256];
	xmlNodePtr c = child(p, name);
	if (c == NULL)
		return fail(x, SIM_EPARSE, p, "missing <%s>", name);
	if (!text_of(c, t, sizeof(t)) || t[0] == '\0')
		return fail(x, SIM_EPARSE, c, "empty or too long");
	*out = path_body(x, t);
	if (*out == -2)
		return fail(x, SIM_EUNSUPPORTED, c, "\"%s\" is not a body (only body frames are supported here)", t);
	if (*out == -1 && !allow_ground)
		return fail(x, SIM_EUNSUPPORTED, c, "attachment to ground is not supported here");
	return 0;
}

/* A non-empty objects list of a WrapObjectSet or PathWrapSet under p. */
static int no_wrap(struct ox *x, xmlNodePtr p, const char *set)
{
	xmlNodePtr w = child(p, set);
	xmlNodePtr o = w != NULL ? child(w, "objects") : NULL;
	xmlNodePtr e = first_el(o);
	if (e != NULL)
		return fail(x, SIM_EUNSUPPORTED, e, "wrapping (%s) is not supported", set);
	return 0;
}

/* ------------------------------------------------------------------------ */
/* functions: every supported one must be a straight line through 0          */
/* ------------------------------------------------------------------------ */

/* Slope of function element f, which must be f(x) = slope * x. */
static int fn_slope(struct ox *x, xmlNodePtr f, double *slope, int depth)
{
	const char *t = tag(f);
	int rc, n;
	if (depth > 4)
		return fail(x, SIM_EUNSUPPORTED, f, "functions nested too deeply");
	if (strcmp(t, "LinearFunction") == 0) {
		double c[2];
		if ((rc = nums(x, f, "coefficients", 2, c, true)) != 0)
			return rc;
		if (c[1] != 0)
			return fail(x, SIM_EUNSUPPORTED, f, "intercept %g: offsets are not supported (must be 0)", c[1]);
		*slope = c[0];
		return 0;
	}
	if (strcmp(t, "Constant") == 0) {
		double v;
		if ((rc = nums(x, f, "value", 1, &v, true)) != 0)
			return rc;
		if (v != 0)
			return fail(x, SIM_EUNSUPPORTED, f, "constant %g: only 0 is supported", v);
		*slope = 0;
		return 0;
	}
	if (strcmp(t, "MultiplierFunction") == 0) {
		double s = 1;
		xmlNodePtr in = first_el(child(f, "function"));
		if ((rc = nums(x, f, "scale", 1, &s, false)) != 0)
			return rc;
		if (in == NULL)
			return fail(x, SIM_EPARSE, f, "missing <function>");
		if ((rc = fn_slope(x, in, slope, depth + 1)) != 0)
			return rc;
		*slope *= s;
		return 0;
	}
	if (strcmp(t, "PolynomialFunction") == 0) {
		double c[16];
		xmlNodePtr cn = child(f, "coefficients");
		if (cn == NULL)
			return fail(x, SIM_EPARSE, f, "missing <coefficients>");
		if ((rc = num_list(x, cn, c, 16, &n)) != 0)
			return rc;
		/* highest power first: only c[n-2] x may be non-zero */
		for (int i = 0; i < n; i++)
			if (i != n - 2 && c[i] != 0)
				return fail(x, SIM_EUNSUPPORTED, f, "not a straight line through the origin (nonlinear functions are not supported)");
		*slope = n >= 2 ? c[n - 2] : 0;
		return 0;
	}
	if (strcmp(t, "SimmSpline") == 0 || strcmp(t, "NaturalCubicSpline") == 0 ||
	    strcmp(t, "PiecewiseLinearFunction") == 0) {
		double *px = malloc(2 * MAX_KNOTS * sizeof(double)), *py, ymax = 0, xbest = 0, ybest = 0;
		int ny;
		xmlNodePtr xn = child(f, "x"), yn = child(f, "y");
		if (px == NULL)
			return fail(x, SIM_ENOMEM, f, "out of memory");
		py = px + MAX_KNOTS;
		rc = 0;
		if (xn == NULL || yn == NULL)
			rc = fail(x, SIM_EPARSE, f, "missing <x> or <y>");
		if (rc == 0)
			rc = num_list(x, xn, px, MAX_KNOTS, &n);
		if (rc == 0)
			rc = num_list(x, yn, py, MAX_KNOTS, &ny);
		if (rc == 0 && (n != ny || n < 2))
			rc = fail(x, SIM_EPARSE, f, "<x> and <y> must hold the same number (>= 2) of values");
		for (int i = 0; rc == 0 && i < n; i++) {
			ymax = fmax(ymax, fabs(py[i]));
			if (fabs(px[i]) > fabs(xbest)) {
				xbest = px[i];
				ybest = py[i];
			}
		}
		if (rc == 0 && xbest == 0)
			rc = fail(x, SIM_EUNSUPPORTED, f, "all x are 0");
		if (rc == 0) {
			*slope = ybest / xbest;
			for (int i = 0; i < n; i++)
				if (fabs(py[i] - *slope * px[i]) > LINE_TOL * ymax + 1e-15) {
					rc = fail(x, SIM_EUNSUPPORTED, f,
						  "points are not on a straight line through the origin (nonlinear functions are not supported)");
					break;
				}
		}
		free(px);
		return rc;
	}
	return fail(x, SIM_EUNSUPPORTED, f, "function type not supported (only linear ones through the origin)");
}

/* ------------------------------------------------------------------------ */
/* reading the sets                                                          */
/* ------------------------------------------------------------------------ */

static int count_objects(xmlNodePtr set)
{
	int n = 0;
	for (xmlNodePtr e = first_el(child(set, "objects")); e != NULL; e = next_el(e->next))
		n++;
	return n;
}

static int read_bodies(struct ox *x, xmlNodePtr set)
{
	int n = count_objects(set), rc;
	x->b = calloc((size_t)(n > 0 ? n : 1), sizeof(*x->b));
	if (x->b == NULL)
		return fail(x, SIM_ENOMEM, set, "out of memory");
	for (xmlNodePtr e = first_el(child(set, "objects")); e != NULL; e = next_el(e->next)) {
		struct ox_body *b = &x->b[x->nb];
		if (!is_el(e, "Body"))
			return fail(x, SIM_EUNSUPPORTED, e, "only Body elements are supported in the BodySet");
		if ((rc = get_name(x, e, b->name)) != 0)
			return rc;
		if (strcmp(b->name, "ground") == 0 || body_index(x, b->name) >= 0)
			return fail(x, SIM_EPARSE, e, "duplicate or reserved body name");
		b->node = e;
		b->joint = -1;
		b->out = -1;
		if ((rc = nums(x, e, "mass", 1, &b->mass, true)) != 0 ||
		    (rc = nums(x, e, "mass_center", 3, b->com, true)) != 0 ||
		    (rc = nums(x, e, "inertia", 6, b->inertia, true)) != 0 || (rc = no_wrap(x, e, "WrapObjectSet")) != 0)
			return rc;
		x->nb++;
	}
	if (x->nb == 0)
		return fail(x, SIM_EPARSE, set, "no bodies");
	return 0;
}

/* The frame a joint socket names: one of the joint's own offset frames, or
 * a body frame directly. */
static int joint_frame(struct ox *x, xmlNodePtr jn, const char *socket, struct ox_frame *out)
{
	char want[256], nm[SIM_NAME_LEN + 16];
	xmlNodePtr s = child(jn, socket);
	int rc;
	if (s == NULL)
		return fail(x, SIM_EPARSE, jn, "missing <%s>", socket);
	if (!text_of(s, want, sizeof(want)) || want[0] == '\0')
		return fail(x, SIM_EPARSE, s, "empty or too long");
	const char *w = strncmp(want, "./", 2) == 0 ? want + 2 : want;
	memset(out, 0, sizeof(*out));
	for (xmlNodePtr f = first_el(child(jn, "frames")); f != NULL; f = next_el(f->next)) {
		name_attr(f, nm, sizeof(nm));
		if (strcmp(nm, w) != 0)
			continue;
		if (!is_el(f, "PhysicalOffsetFrame"))
			return fail(x, SIM_EUNSUPPORTED, f, "only PhysicalOffsetFrame joint frames are supported");
		if ((rc = socket_body(x, f, "socket_parent", true, &out->body)) != 0 ||
		    (rc = nums(x, f, "translation", 3, out->loc, false)) != 0 ||
		    (rc = nums(x, f, "orientation", 3, out->ori, false)) != 0)
			return rc;
		return 0;
	}
	out->body = path_body(x, want);
	if (out->body == -2)
		return fail(x, SIM_EUNSUPPORTED, s, "\"%s\" is neither one of the joint's frames nor a body", want);
	return 0;
}

static int read_coords(struct ox *x, xmlNodePtr jn, int ji)
{
	int rc;
	for (xmlNodePtr e = first_el(child(jn, "coordinates")); e != NULL; e = next_el(e->next)) {
		struct ox_coord *c;
		if (!is_el(e, "Coordinate"))
			return fail(x, SIM_EUNSUPPORTED, e, "unknown coordinate element");
		struct ox_coord *nc = realloc(x->c, (size_t)(x->nc + 1) * sizeof(*x->c));
		if (nc == NULL)
			return fail(x, SIM_ENOMEM, e, "out of memory");
		x->c = nc;
		c = &x->c[x->nc];
		memset(c, 0, sizeof(*c));
		if ((rc = get_name(x, e, c->name)) != 0)
			return rc;
		if (coord_index(x, c->name) >= 0)
			return fail(x, SIM_EPARSE, e, "duplicate coordinate name");
		c->node = e;
		c->joint = ji;
		c->out = -1;
		if ((rc = nums(x, e, "range", 2, c->range, true)) != 0 ||
		    (rc = nums(x, e, "default_value", 1, &c->def, false)) != 0 ||
		    (rc = boolean(x, e, "locked", false, &c->locked)) != 0 ||
		    (rc = boolean(x, e, "prescribed", false, &c->prescribed)) != 0)
			return rc;
		x->nc++;
	}
	return 0;
}

static int read_joints(struct ox *x, xmlNodePtr set)
{
	static const char *const ta_names[6] = {"rotation1",    "rotation2",    "rotation3",
						"translation1", "translation2", "translation3"};
	int n = count_objects(set), rc;
	x->j = calloc((size_t)(n > 0 ? n : 1), sizeof(*x->j));
	if (x->j == NULL)
		return fail(x, SIM_ENOMEM, set, "out of memory");
	for (xmlNodePtr e = first_el(child(set, "objects")); e != NULL; e = next_el(e->next)) {
		struct ox_joint *j = &x->j[x->nj];
		if (is_el(e, "CustomJoint"))
			j->custom = true;
		else if (!is_el(e, "WeldJoint"))
			return fail(x, SIM_EUNSUPPORTED, e, "only CustomJoint and WeldJoint are supported");
		if ((rc = get_name(x, e, j->name)) != 0)
			return rc;
		j->node = e;
		if ((rc = joint_frame(x, e, "socket_parent_frame", &j->pf)) != 0 ||
		    (rc = joint_frame(x, e, "socket_child_frame", &j->cf)) != 0)
			return rc;
		if (j->cf.body < 0)
			return fail(x, SIM_EUNSUPPORTED, e, "ground as the child frame is not supported");
		if (j->cf.body == j->pf.body)
			return fail(x, SIM_EPARSE, e, "parent and child are the same body");
		if (j->custom) {
			if ((rc = read_coords(x, e, x->nj)) != 0)
				return rc;
			xmlNodePtr st = child(e, "SpatialTransform");
			if (st == NULL)
				return fail(x, SIM_EPARSE, e, "missing <SpatialTransform>");
			for (xmlNodePtr t = first_el(st); t != NULL; t = next_el(t->next)) {
				char nm[32];
				int k = -1;
				name_attr(t, nm, sizeof(nm));
				for (int i = 0; i < 6; i++)
					if (strcmp(nm, ta_names[i]) == 0)
						k = i;
				if (!is_el(t, "TransformAxis") || k < 0)
					return fail(x, SIM_EPARSE, t, "expected TransformAxis rotation1..3 or translation1..3");
				j->ta[k] = t;
			}
		}
		x->nj++;
	}
	return 0;
}

static int read_constraints(struct ox *x, xmlNodePtr set)
{
	int n = count_objects(set), rc;
	x->cpl = calloc((size_t)(n > 0 ? n : 1), sizeof(*x->cpl));
	if (x->cpl == NULL)
		return fail(x, SIM_ENOMEM, set, "out of memory");
	for (xmlNodePtr e = first_el(child(set, "objects")); e != NULL; e = next_el(e->next)) {
		struct ox_coupler *c = &x->cpl[x->ncpl];
		char t[256], nm[SIM_NAME_LEN + 16];
		bool on;
		double scale = 1;
		if ((rc = boolean(x, e, "isEnforced", true, &on)) != 0)
			return rc;
		name_attr(e, nm, sizeof(nm));
		if (!on) {
			sb_printf(&x->ignored, "%s%s \"%s\"", x->ignored.len ? ", " : "", tag(e), nm);
			continue;
		}
		if (!is_el(e, "CoordinateCouplerConstraint"))
			return fail(x, SIM_EUNSUPPORTED, e, "only CoordinateCouplerConstraint constraints are supported");
		xmlNodePtr f = first_el(child(e, "coupled_coordinates_function"));
		xmlNodePtr in = child(e, "independent_coordinate_names");
		xmlNodePtr dn = child(e, "dependent_coordinate_name");
		if (f == NULL || in == NULL || dn == NULL)
			return fail(x, SIM_EPARSE, e,
				    "needs coupled_coordinates_function, independent_coordinate_names and dependent_coordinate_name");
		if ((rc = fn_slope(x, f, &c->slope, 0)) != 0 || (rc = nums(x, e, "scale_factor", 1, &scale, false)) != 0)
			return rc;
		c->slope *= scale;
		if (!text_of(in, t, sizeof(t)) || t[0] == '\0' || strpbrk(t, " \t\n\r") != NULL)
			return fail(x, SIM_EUNSUPPORTED, in, "exactly one independent coordinate is supported");
		if ((c->indep = coord_index(x, t)) < 0)
			return fail(x, SIM_EPARSE, in, "unknown coordinate \"%s\"", t);
		if (!text_of(dn, t, sizeof(t)) || (c->dep = coord_index(x, t)) < 0)
			return fail(x, SIM_EPARSE, dn, "unknown coordinate \"%s\"", t);
		for (int i = 0; i < x->ncpl; i++)
			if (x->cpl[i].dep == c->dep)
				return fail(x, SIM_EUNSUPPORTED, e, "coordinate \"%s\" is coupled twice", t);
		c->node = e;
		x->ncpl++;
	}
	return 0;
}

/* The curve parameters in the XML, by element (NULL: the muscle itself). */
#define XC(e, p, f) {e, p, offsetof(struct sim_curve_params, f)}
static const struct {
	const char *elem, *prop;
	size_t off;
} xcurve[] = {
	XC("ActiveForceLengthCurve", "min_norm_active_fiber_length", fl_min_len),
	XC("ActiveForceLengthCurve", "transition_norm_fiber_length", fl_transition),
	XC("ActiveForceLengthCurve", "max_norm_active_fiber_length", fl_max_len),
	XC("ActiveForceLengthCurve", "shallow_ascending_slope", fl_shallow_slope),
	XC("ActiveForceLengthCurve", "minimum_value", fl_min_value),
	XC("ForceVelocityCurve", "concentric_slope_at_vmax", fv_conc_slope_vmax),
	XC("ForceVelocityCurve", "concentric_slope_near_vmax", fv_conc_slope_near),
	XC("ForceVelocityCurve", "isometric_slope", fv_iso_slope),
	XC("ForceVelocityCurve", "eccentric_slope_at_vmax", fv_ecc_slope_vmax),
	XC("ForceVelocityCurve", "eccentric_slope_near_vmax", fv_ecc_slope_near),
	XC("ForceVelocityCurve", "max_eccentric_velocity_force_multiplier", fv_ecc_multiplier),
	XC("ForceVelocityCurve", "concentric_curviness", fv_conc_curviness),
	XC("ForceVelocityCurve", "eccentric_curviness", fv_ecc_curviness),
	XC("FiberForceLengthCurve", "strain_at_zero_force", fpe_strain_zero),
	XC("FiberForceLengthCurve", "strain_at_one_norm_force", fpe_strain_one),
	XC("TendonForceLengthCurve", "strain_at_one_norm_force", fse_strain_one),
	XC(NULL, "max_contraction_velocity", vmax),
	XC(NULL, "fiber_damping", fiber_damping),
	XC(NULL, "maximum_pennation_angle", max_pennation),
	XC(NULL, "minimum_activation", min_activation),
	XC(NULL, "activation_time_constant", tau_act),
	XC(NULL, "deactivation_time_constant", tau_deact),
};
#undef XC
#define NXCURVE ((int)(sizeof(xcurve) / sizeof(xcurve[0])))

int sim_osim_curve_prop(int i, const char **elem, const char **prop, size_t *off)
{
	if (i < 0 || i >= NXCURVE)
		return -1;
	*elem = xcurve[i].elem;
	*prop = xcurve[i].prop;
	*off = xcurve[i].off;
	return 0;
}

static double *cfield(struct sim_curve_params *p, int i)
{
	return (double *)(void *)((char *)p + xcurve[i].off);
}

/* Muscle properties that are read elsewhere or do not change the model. */
static const char *const muscle_known[] = {
	"appliesForce",   "GeometryPath",       "max_isometric_force", "optimal_fiber_length",
	"tendon_slack_length", "pennation_angle_at_optimal", "ignore_tendon_compliance",
	"ignore_activation_dynamics", "default_activation", "default_fiber_length", "min_control",
	"max_control",    "optimal_force",      NULL};

static bool in_list(const char *const *l, const char *s)
{
	for (int i = 0; l[i] != NULL; i++)
		if (strcmp(l[i], s) == 0)
			return true;
	return false;
}

static int read_curve_props(struct ox *x, xmlNodePtr mn, struct sim_curve_params *cp)
{
	int rc;
	sim_curve_params_default(cp);
	for (xmlNodePtr e = first_el(mn); e != NULL; e = next_el(e->next)) {
		const char *t = tag(e);
		bool curve = strcmp(t, "ActiveForceLengthCurve") == 0 || strcmp(t, "ForceVelocityCurve") == 0 ||
			     strcmp(t, "FiberForceLengthCurve") == 0 || strcmp(t, "TendonForceLengthCurve") == 0;
		if (curve) {
			for (xmlNodePtr p = first_el(e); p != NULL; p = next_el(p->next)) {
				int k = -1;
				for (int i = 0; i < NXCURVE; i++)
					if (xcurve[i].elem != NULL && strcmp(xcurve[i].elem, t) == 0 &&
					    strcmp(xcurve[i].prop, tag(p)) == 0)
						k = i;
				if (k < 0)
					return fail(x, SIM_EUNSUPPORTED, p, "curve property not supported (HTAT's curves cannot carry it)");
				if ((rc = nums(x, e, tag(p), 1, cfield(cp, k), true)) != 0)
					return rc;
			}
			continue;
		}
		int k = -1;
		for (int i = 0; i < NXCURVE; i++)
			if (xcurve[i].elem == NULL && strcmp(xcurve[i].prop, t) == 0)
				k = i;
		if (k >= 0) {
			if ((rc = nums(x, mn, t, 1, cfield(cp, k), true)) != 0)
				return rc;
		} else if (!in_list(muscle_known, t)) {
			return fail(x, SIM_EUNSUPPORTED, e, "muscle property not supported");
		}
	}
	return 0;
}

static int read_muscle(struct ox *x, xmlNodePtr e, struct ox_muscle *m)
{
	int rc;
	bool rigid, noact;
	if ((rc = get_name(x, e, m->name)) != 0)
		return rc;
	for (int i = 0; i < x->nmus; i++)
		if (strcmp(x->mus[i].name, m->name) == 0)
			return fail(x, SIM_EPARSE, e, "duplicate muscle name");
	m->node = e;
	if ((rc = nums(x, e, "max_isometric_force", 1, &m->mp.fmax, true)) != 0 ||
	    (rc = nums(x, e, "optimal_fiber_length", 1, &m->mp.lopt, true)) != 0 ||
	    (rc = nums(x, e, "tendon_slack_length", 1, &m->mp.lts, true)) != 0 ||
	    (rc = nums(x, e, "pennation_angle_at_optimal", 1, &m->mp.pennation, false)) != 0 ||
	    (rc = boolean(x, e, "ignore_tendon_compliance", false, &rigid)) != 0 ||
	    (rc = boolean(x, e, "ignore_activation_dynamics", false, &noact)) != 0)
		return rc;
	if (!rigid)
		return fail(x, SIM_EUNSUPPORTED, e, "compliant tendons are not supported (ignore_tendon_compliance must be true)");
	if (noact)
		return fail(x, SIM_EUNSUPPORTED, e, "ignore_activation_dynamics=true is not supported");
	if ((rc = read_curve_props(x, e, &m->cp)) != 0)
		return rc;
	xmlNodePtr gp = child(e, "GeometryPath");
	if (gp == NULL)
		return fail(x, SIM_EPARSE, e, "missing <GeometryPath>");
	if ((rc = no_wrap(x, gp, "PathWrapSet")) != 0)
		return rc;
	xmlNodePtr pps = child(gp, "PathPointSet");
	for (xmlNodePtr p = first_el(child(pps, "objects")); p != NULL; p = next_el(p->next)) {
		if (!is_el(p, "PathPoint"))
			return fail(x, SIM_EUNSUPPORTED, p, "only fixed PathPoints are supported");
		if (m->npts >= SIM_MAX_PATH)
			return fail(x, SIM_EUNSUPPORTED, e, "more than %d path points", SIM_MAX_PATH);
		struct sim_path_point *pt = &m->pts[m->npts];
		if ((rc = socket_body(x, p, "socket_parent_frame", false, &pt->body)) != 0 ||
		    (rc = nums(x, p, "location", 3, pt->p, true)) != 0)
			return rc;
		x->b[pt->body].npts++;
		m->npts++;
	}
	if (m->npts < 2)
		return fail(x, SIM_EPARSE, e, "a path needs at least 2 points");
	return 0;
}

static int read_bushing(struct ox *x, xmlNodePtr e, struct ox_bushing *bu)
{
	double ts[3] = {0, 0, 0}, td[3] = {0, 0, 0};
	int rc;
	bu->node = e;
	if ((rc = socket_body(x, e, "socket_frame1", false, &bu->b1)) != 0 ||
	    (rc = socket_body(x, e, "socket_frame2", false, &bu->b2)) != 0 ||
	    (rc = nums(x, e, "rotational_stiffness", 3, bu->k, false)) != 0 ||
	    (rc = nums(x, e, "rotational_damping", 3, bu->d, false)) != 0 ||
	    (rc = nums(x, e, "translational_stiffness", 3, ts, false)) != 0 ||
	    (rc = nums(x, e, "translational_damping", 3, td, false)) != 0)
		return rc;
	if (ts[0] != 0 || ts[1] != 0 || ts[2] != 0 || td[0] != 0 || td[1] != 0 || td[2] != 0)
		return fail(x, SIM_EUNSUPPORTED, e, "translational stiffness and damping must be 0");
	for (int k = 0; k < 3; k++)
		if (!(bu->k[k] >= 0 && bu->d[k] >= 0))
			return fail(x, SIM_EINVAL, e, "rotational stiffness and damping must be >= 0");
	x->b[bu->b1].bushed = x->b[bu->b2].bushed = true;
	return 0;
}

static int read_forces(struct ox *x, xmlNodePtr set)
{
	int n = count_objects(set), rc;
	x->mus = calloc((size_t)(n > 0 ? n : 1), sizeof(*x->mus));
	x->bush = calloc((size_t)(n > 0 ? n : 1), sizeof(*x->bush));
	if (x->mus == NULL || x->bush == NULL)
		return fail(x, SIM_ENOMEM, set, "out of memory");
	for (xmlNodePtr e = first_el(child(set, "objects")); e != NULL; e = next_el(e->next)) {
		char nm[SIM_NAME_LEN + 16];
		bool on;
		if ((rc = boolean(x, e, "appliesForce", true, &on)) != 0)
			return rc;
		if (!on) {
			name_attr(e, nm, sizeof(nm));
			sb_printf(&x->ignored, "%s%s \"%s\"", x->ignored.len ? ", " : "", tag(e), nm);
			continue;
		}
		if (is_el(e, "Millard2012EquilibriumMuscle")) {
			if ((rc = read_muscle(x, e, &x->mus[x->nmus])) != 0)
				return rc;
			x->nmus++;
		} else if (is_el(e, "BushingForce")) {
			if ((rc = read_bushing(x, e, &x->bush[x->nbush])) != 0)
				return rc;
			x->nbush++;
		} else if (is_el(e, "CoordinateActuator")) {
			/* reserves (osim_write.c writes HTAT's): controls, no passive force */
			name_attr(e, nm, sizeof(nm));
			sb_printf(&x->ignored, "%s%s \"%s\"", x->ignored.len ? ", " : "", tag(e), nm);
		} else if (strstr(tag(e), "Muscle") != NULL) {
			return fail(x, SIM_EUNSUPPORTED, e, "only Millard2012EquilibriumMuscle muscles are supported");
		} else {
			return fail(x, SIM_EUNSUPPORTED, e, "force type not supported (only disabled actuators are ignored)");
		}
	}
	return 0;
}

/* ------------------------------------------------------------------------ */
/* topology and joints                                                       */
/* ------------------------------------------------------------------------ */

static int link_bodies(struct ox *x)
{
	x->root = -1;
	for (int i = 0; i < x->nj; i++) {
		struct ox_joint *j = &x->j[i];
		if (x->b[j->cf.body].joint >= 0)
			return fail(x, SIM_EUNSUPPORTED, j->node, "body \"%s\" is the child of two joints (closed loops are not supported)",
				    x->b[j->cf.body].name);
		x->b[j->cf.body].joint = i;
		if (j->pf.body == -1) {
			if (x->root >= 0)
				return fail(x, SIM_EUNSUPPORTED, j->node, "a second joint to ground (joint \"%s\" is the first)",
					    x->j[x->root].name);
			x->root = i;
		}
	}
	if (x->root < 0)
		return fail(x, SIM_EUNSUPPORTED, x->model, "no joint connects a body to ground");
	for (int i = 0; i < x->nb; i++) {
		if (x->b[i].joint < 0)
			return fail(x, SIM_EUNSUPPORTED, x->b[i].node, "no joint connects this body");
		/* every body must reach ground */
		int b = i, guard = 0;
		while (b >= 0 && guard++ <= x->nb)
			b = x->j[x->b[b].joint].pf.body;
		if (b != -1)
			return fail(x, SIM_EUNSUPPORTED, x->b[i].node, "its joints form a loop");
	}
	return 0;
}

static bool has_kept_child(const struct ox *x, int b)
{
	for (int i = 0; i < x->nj; i++)
		if (x->j[i].pf.body == b && x->b[x->j[i].cf.body].keep)
			return true;
	return false;
}

/* Drop welded leaves with no mass, no path points and no bushing. */
static void drop_bodies(struct ox *x)
{
	bool changed = true;
	for (int i = 0; i < x->nb; i++)
		x->b[i].keep = true;
	while (changed) {
		changed = false;
		for (int i = 0; i < x->nb; i++) {
			struct ox_body *b = &x->b[i];
			if (b->keep && b->mass == 0 && b->npts == 0 && !b->bushed && b->joint != x->root &&
			    !x->j[b->joint].custom && !has_kept_child(x, i)) {
				b->keep = false;
				changed = true;
			}
		}
	}
}

static double norm3(const double a[3])
{
	return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
}

/* Rotation k of joint j: axis, master coordinate and ratio. */
static int resolve_rotation(struct ox *x, struct ox_joint *j, int k)
{
	char cn[256];
	xmlNodePtr t = j->ta[k], cx, f = NULL;
	double slope;
	int rc;
	if (t == NULL)
		return fail(x, SIM_EUNSUPPORTED, j->node, "a CustomJoint must have TransformAxis rotation1, rotation2 and rotation3");
	if ((rc = nums(x, t, "axis", 3, j->axes[k], true)) != 0)
		return rc;
	double n = norm3(j->axes[k]);
	if (!(n > 0))
		return fail(x, SIM_EPARSE, t, "axis is zero");
	for (int i = 0; i < 3; i++)
		j->axes[k][i] /= n;
	for (xmlNodePtr e = first_el(t); e != NULL && f == NULL; e = next_el(e->next))
		if (!is_el(e, "coordinates") && !is_el(e, "axis"))
			f = e;
	if (f == NULL)
		return fail(x, SIM_EPARSE, t, "missing function");
	if ((rc = fn_slope(x, f, &slope, 0)) != 0)
		return rc;
	cx = child(t, "coordinates");
	cn[0] = '\0';
	if (cx != NULL && !text_of(cx, cn, sizeof(cn)))
		return fail(x, SIM_EPARSE, cx, "too long");
	if (strpbrk(cn, " \t\n\r") != NULL)
		return fail(x, SIM_EUNSUPPORTED, cx, "only one coordinate per TransformAxis is supported");
	j->master[k] = -1;
	j->ratio[k] = 0;
	if (cn[0] == '\0' || slope == 0)
		return 0; /* a rotation fixed at 0 */
	int c = coord_index(x, cn);
	if (c < 0)
		return fail(x, SIM_EPARSE, cx, "unknown coordinate \"%s\"", cn);
	double ratio = slope;
	for (int guard = 0;; guard++) {
		struct ox_coord *co = &x->c[c];
		int q = -1;
		if (co->prescribed)
			return fail(x, SIM_EUNSUPPORTED, co->node, "prescribed coordinates are not supported");
		if (co->joint == x->root)
			return fail(x, SIM_EUNSUPPORTED, t, "coupling to the ground joint's coordinate \"%s\" is not supported",
				    co->name);
		for (int i = 0; i < x->ncpl; i++)
			if (x->cpl[i].dep == c)
				q = i;
		if (q < 0)
			break;
		if (guard > x->ncpl)
			return fail(x, SIM_EUNSUPPORTED, x->cpl[q].node, "coupling loop");
		ratio *= x->cpl[q].slope;
		c = x->cpl[q].indep;
	}
	if (x->c[c].locked) {
		if (x->c[c].def != 0)
			return fail(x, SIM_EUNSUPPORTED, x->c[c].node, "a coordinate locked at a non-zero value is not supported");
		return 0;
	}
	j->master[k] = c;
	j->ratio[k] = ratio;
	return 0;
}

static int gimbal(struct ox *x, struct ox_joint *j)
{
	int rc;
	for (int k = 0; k < 3; k++)
		if ((rc = resolve_rotation(x, j, k)) != 0)
			return rc;
	for (int k = 3; k < 6; k++) {
		xmlNodePtr t = j->ta[k], f = NULL;
		double slope;
		if (t == NULL)
			continue;
		for (xmlNodePtr e = first_el(t); e != NULL && f == NULL; e = next_el(e->next))
			if (!is_el(e, "coordinates") && !is_el(e, "axis"))
				f = e;
		if (f == NULL)
			continue;
		rc = fn_slope(x, f, &slope, 0);
		if (rc == SIM_EUNSUPPORTED || (rc == 0 && slope != 0))
			return fail(x, SIM_EUNSUPPORTED, t, "joint translations are not supported (must be 0)");
		if (rc != 0)
			return rc;
	}
	const double (*a)[3] = (const double (*)[3])j->axes;
	double c[3] = {a[0][1] * a[1][2] - a[0][2] * a[1][1], a[0][2] * a[1][0] - a[0][0] * a[1][2],
		       a[0][0] * a[1][1] - a[0][1] * a[1][0]};
	double d01 = a[0][0] * a[1][0] + a[0][1] * a[1][1] + a[0][2] * a[1][2];
	double e2 = sqrt((c[0] - a[2][0]) * (c[0] - a[2][0]) + (c[1] - a[2][1]) * (c[1] - a[2][1]) +
			 (c[2] - a[2][2]) * (c[2] - a[2][2]));
	if (fabs(d01) > AXIS_TOL || e2 > AXIS_TOL)
		return fail(x, SIM_EUNSUPPORTED, j->node, "the rotation axes must be orthonormal and right-handed");
	return 0;
}

/* Bushing stiffness onto the joint between its two bodies, per axis. */
static int map_bushings(struct ox *x)
{
	for (int i = 0; i < x->nbush; i++) {
		struct ox_bushing *bu = &x->bush[i];
		struct ox_joint *j = NULL;
		for (int k = 0; k < x->nj; k++) {
			struct ox_joint *c = &x->j[k];
			if ((c->pf.body == bu->b1 && c->cf.body == bu->b2) || (c->pf.body == bu->b2 && c->cf.body == bu->b1))
				j = c;
		}
		if (j == NULL || !j->custom || j == &x->j[x->root])
			return fail(x, SIM_EUNSUPPORTED, bu->node, "a bushing must connect the parent and child of a rotational joint");
		for (int k = 0; k < 3; k++)
			if (j->pf.ori[k] != 0 || j->cf.ori[k] != 0)
				return fail(x, SIM_EUNSUPPORTED, bu->node, "joint \"%s\" has rotated frames: the bushing's axes would differ from the joint's",
					    j->name);
		for (int k = 0; k < 3; k++) {
			int c = -1;
			for (int a = 0; a < 3; a++)
				if (fabs(fabs(j->axes[k][a]) - 1) < AXIS_TOL)
					c = a;
			if (c < 0)
				return fail(x, SIM_EUNSUPPORTED, bu->node, "joint \"%s\" rotates about an oblique axis", j->name);
			j->k[k] += bu->k[c];
			j->d[k] += bu->d[c];
		}
	}
	return 0;
}

/* ------------------------------------------------------------------------ */
/* assembling the model                                                      */
/* ------------------------------------------------------------------------ */

static bool glob_match(const char *pat, const char *name)
{
	size_t n = strlen(pat);
	if (n > 0 && pat[n - 1] == '*')
		return strncmp(pat, name, n - 1) == 0;
	return strcmp(pat, name) == 0;
}

static int check_opts(struct ox *x, const struct sim_osim_options *o)
{
	if (o->nunscale < 0 || o->nunscale > SIM_OSIM_MAX_UNSCALE)
		return sim_error(x->err, SIM_EINVAL, "opts.nunscale: must be 0 to %d", SIM_OSIM_MAX_UNSCALE);
	for (int i = 0; i < o->nunscale; i++) {
		if (strnlen(o->unscale[i].body, SIM_NAME_LEN) == 0 || strnlen(o->unscale[i].body, SIM_NAME_LEN) == SIM_NAME_LEN)
			return sim_error(x->err, SIM_EINVAL, "opts.unscale[%d].body: must be a body name or prefix*", i);
		if (!(isfinite(o->unscale[i].factor) && o->unscale[i].factor > 0))
			return sim_error(x->err, SIM_EINVAL, "opts.unscale[%d].factor: must be > 0", i);
	}
	if (!(isfinite(o->vertebra_gyration_m) && o->vertebra_gyration_m >= 0))
		return sim_error(x->err, SIM_EINVAL, "opts.vertebra_gyration_m: must be >= 0");
	if (!(isfinite(o->stature_m) && o->stature_m > 0))
		return sim_error(x->err, SIM_EINVAL, "opts.stature_m: must be > 0");
	if (!(isfinite(o->body_mass_kg) && o->body_mass_kg >= 0))
		return sim_error(x->err, SIM_EINVAL, "opts.body_mass_kg: must be >= 0 (0 = the model's mass)");
	if (o->name != NULL && (o->name[0] == '\0' || strlen(o->name) >= SIM_NAME_LEN))
		return sim_error(x->err, SIM_EINVAL, "opts.name: must be 1 to %d bytes", SIM_NAME_LEN - 1);
	return 0;
}

static double unscale_factor(const struct sim_osim_options *o, const char *body)
{
	for (int i = 0; i < o->nunscale; i++)
		if (glob_match(o->unscale[i].body, body))
			return o->unscale[i].factor;
	return 1.0;
}

static bool triangle_ok(const double I[6])
{
	double slop = fmax(I[0] + I[1] + I[2], 1.0) * 1e-14;
	return I[0] + I[1] + slop >= I[2] && I[0] + I[2] + slop >= I[1] && I[1] + I[2] + slop >= I[0];
}

/* Path lengths of every muscle at the neutral pose into L. */
static int neutral_lengths(const struct sim_model *m, double *L)
{
	double(*R)[9] = malloc((size_t)m->nbodies * sizeof(*R));
	double(*p)[3] = malloc((size_t)m->nbodies * sizeof(*p));
	if (R == NULL || p == NULL) {
		free(R);
		free(p);
		return SIM_ENOMEM;
	}
	sim_model_pose(m, NULL, R, p);
	for (int k = 0; k < m->nmuscles; k++)
		L[k] = sim_model_path_length(m, k, (const double(*)[9])R, (const double(*)[3])p);
	free(R);
	free(p);
	return 0;
}

/* Flexor or extensor (docs/design.md §3.3): by the sign of the moment arm about
 * T1-C7 flexion at the neutral posture for a muscle that crosses T1-C7.  A
 * muscle that does not cross it (hyoids, sub-occipitals, longus capitis...)
 * is classed by its moment arm about flexion of the whole neck: every
 * flexion-extension master moved together, i.e. the sum over the levels of
 * ratio * dL/dtheta about each level's +-z rotation (positive z = extension,
 * so a flexor lengthens with +z). */
static void classify(struct sim_model *m)
{
	int chain[64], n = 0;
	for (int b = m->head_body; b >= 0 && n < 64; b = m->joints[b].parent) {
		chain[n++] = b;
		if (b == m->base_joint)
			break;
	}
	for (int k = 0; k < m->nmuscles; k++) {
		double base = 0, whole = 0;
		for (int i = n - 1; i >= 0; i--) {
			const struct sim_joint *j = &m->joints[chain[i]];
			int a = -1;
			if (j->kind != SIM_JOINT_GIMBAL)
				continue;
			for (int c = 0; c < 3; c++)
				if (fabs(fabs(j->axes[c][2]) - 1) < AXIS_TOL)
					a = c;
			if (a < 0)
				continue;
			double dl = sim_model_level_dldtheta(m, k, chain[i], a, NULL) * j->axes[a][2];
			if (chain[i] == m->base_joint)
				base = dl;
			if (j->coord[a] >= 0)
				whole += j->ratio[a] * dl;
		}
		double d = fabs(base) > GROUP_DLDTHETA ? base : whole;
		m->muscles[k].group = d > 0 ? SIM_GROUP_FLEXOR : SIM_GROUP_EXTENSOR;
	}
}

/* The bodies in output order, parents first (file order where possible):
 * ord[i] is the file body of output body i; *no of them. */
static int order_bodies(struct ox *x, int *ord, int *no_out)
{
	int no = 0;
	int torso = x->j[x->root].cf.body;
	x->b[torso].out = no;
	ord[no++] = torso;
	for (bool progress = true; progress;) {
		progress = false;
		for (int i = 0; i < x->nb; i++) {
			struct ox_body *b = &x->b[i];
			int pb = x->j[b->joint].pf.body;
			if (b->keep && b->out < 0 && pb >= 0 && x->b[pb].out >= 0) {
				b->out = no;
				ord[no++] = i;
				progress = true;
			}
		}
	}
	*no_out = no;
	return 0;
}

/* The master coordinates: in the order of their defining joints, then of
 * their Coordinate elements; only those some rotation uses. */
static int assemble_masters(struct ox *x, struct sim_model *m, const int *ord, int no)
{
	for (int i = 0; i < no; i++) {
		int ji = x->b[ord[i]].joint;
		for (int c = 0; c < x->nc; c++) {
			bool used = false;
			if (x->c[c].joint != ji || x->c[c].out >= 0)
				continue;
			for (int k = 0; k < x->nj && !used; k++)
				if (k != x->root && x->j[k].custom && x->b[x->j[k].cf.body].keep)
					used = x->j[k].master[0] == c || x->j[k].master[1] == c || x->j[k].master[2] == c;
			if (!used)
				continue;
			if (m->ncoords >= SIM_MAX_COORDS) {
				return fail(x, SIM_EUNSUPPORTED, x->c[c].node, "more than %d master coordinates",
				            SIM_MAX_COORDS);
			}
			x->c[c].out = m->ncoords;
			snprintf(m->coords[m->ncoords].name, SIM_NAME_LEN, "%s", x->c[c].name);
			memcpy(m->coords[m->ncoords].range, x->c[c].range, sizeof(x->c[c].range));
			m->ncoords++;
		}
	}
	return 0;
}

/* Bodies and the joints to them (the root holds T1 at the base joint's
 * parent frame). */
static int assemble_bodies(struct ox *x, struct sim_model *m, const int *ord, int no, int base)
{
	for (int i = 0; i < no; i++) {
		const struct ox_body *fb = &x->b[ord[i]];
		const struct ox_joint *fj = &x->j[fb->joint];
		struct sim_body *b = &m->bodies[i];
		struct sim_joint *j = &m->joints[i];
		if (!(fb->mass > 0)) {
			return fail(x, SIM_EINVAL, fb->node, "mass must be > 0");
		}
		memcpy(b->name, fb->name, SIM_NAME_LEN);
		b->mass = fb->mass;
		memcpy(b->com, fb->com, sizeof(b->com));
		memcpy(b->inertia, fb->inertia, sizeof(b->inertia));
		memcpy(j->name, fj->name, SIM_NAME_LEN);
		j->child = i;
		for (int k = 0; k < 3; k++)
			j->coord[k] = -1;
		if (i == 0) {
			j->kind = SIM_JOINT_ROOT;
			j->parent = -1;
			memcpy(j->child_loc, x->j[base].pf.loc, sizeof(j->child_loc));
			continue;
		}
		j->kind = fj->custom ? SIM_JOINT_GIMBAL : SIM_JOINT_WELD;
		j->parent = x->b[fj->pf.body].out;
		memcpy(j->parent_loc, fj->pf.loc, sizeof(j->parent_loc));
		memcpy(j->parent_ori, fj->pf.ori, sizeof(j->parent_ori));
		memcpy(j->child_loc, fj->cf.loc, sizeof(j->child_loc));
		memcpy(j->child_ori, fj->cf.ori, sizeof(j->child_ori));
		if (!fj->custom)
			continue;
		memcpy(j->axes, fj->axes, sizeof(j->axes));
		for (int k = 0; k < 3; k++) {
			j->coord[k] = fj->master[k] >= 0 ? x->c[fj->master[k]].out : -1;
			j->ratio[k] = fj->master[k] >= 0 ? fj->ratio[k] : 0;
			j->stiffness[k] = fj->k[k];
			j->damping[k] = fj->d[k];
		}
	}
	return 0;
}

/* Muscles, with curve parameters common to all (rigid tendon). */
static int assemble_muscles(struct ox *x, struct sim_model *m)
{
	sim_curve_params_default(&m->curves);
	for (int k = 0; k < x->nmus; k++) {
		const struct ox_muscle *fm = &x->mus[k];
		struct sim_muscle *mu = &m->muscles[k];
		if (k == 0)
			m->curves = fm->cp;
		for (int i = 0; i < NXCURVE; i++) {
			struct sim_curve_params a = fm->cp, b0 = x->mus[0].cp;
			if (*cfield(&a, i) != *cfield(&b0, i)) {
				return fail(x, SIM_EUNSUPPORTED, fm->node,
				            "%s%s%s = %g differs from the first muscle's (%g): per-muscle curve "
				            "parameters are not supported",
				            xcurve[i].elem ? xcurve[i].elem : "", xcurve[i].elem ? "/" : "",
				            xcurve[i].prop, *cfield(&a, i), *cfield(&b0, i));
			}
		}
		memcpy(mu->name, fm->name, SIM_NAME_LEN);
		mu->mp = fm->mp;
		mu->npts = fm->npts;
		for (int i = 0; i < fm->npts; i++) {
			mu->pts[i].body = x->b[fm->pts[i].body].out;
			memcpy(mu->pts[i].p, fm->pts[i].p, sizeof(mu->pts[i].p));
		}
	}
	m->nmuscles = x->nmus;
	{
		/* rigid tendon: OpenSim sets the fL floor and the fV end slopes to 0 */
		struct sim_curve_params *cp = &m->curves;
		if (x->nmus > 0 && (cp->fl_min_value != 0 || cp->fv_conc_slope_vmax != 0 || cp->fv_ecc_slope_vmax != 0)) {
			sb_printf(&x->notes,
				  " Rigid tendons: the active force-length minimum (%g) and the force-velocity end slopes (%g, %g) set to 0, as OpenSim does.",
				  cp->fl_min_value, cp->fv_conc_slope_vmax, cp->fv_ecc_slope_vmax);
			cp->fl_min_value = 0;
			cp->fv_conc_slope_vmax = 0;
			cp->fv_ecc_slope_vmax = 0;
		}
	}

	return 0;
}

/* Un-scaling (o->unscale), then l_opt and l_ts in proportion to the
 * neutral path length. */
static int unscale_model(struct ox *x, const struct sim_osim_options *o, struct sim_model *m, int no)
{
	if (o->nunscale <= 0)
		return 0;
	double *L0 = calloc((size_t)(m->nmuscles + 1) * 2, sizeof(double)), *L1;
	if (L0 == NULL || neutral_lengths(m, L0) != 0) {
		free(L0);
		return fail(x, SIM_ENOMEM, NULL, "out of memory");
	}
	L1 = L0 + m->nmuscles + 1;
	for (int i = 0; i < no; i++) {
		double f = unscale_factor(o, m->bodies[i].name);
		struct sim_joint *j = &m->joints[i];
		for (int c = 0; c < 3; c++) {
			m->bodies[i].com[c] /= f;
			j->child_loc[c] /= f;
			if (j->parent >= 0)
				j->parent_loc[c] /= unscale_factor(o, m->bodies[j->parent].name);
		}
	}
	for (int k = 0; k < m->nmuscles; k++)
		for (int i = 0; i < m->muscles[k].npts; i++)
			for (int c = 0; c < 3; c++)
				m->muscles[k].pts[i].p[c] /=
				    unscale_factor(o, m->bodies[m->muscles[k].pts[i].body].name);
	if (neutral_lengths(m, L1) != 0) {
		free(L0);
		return fail(x, SIM_ENOMEM, NULL, "out of memory");
	}
	for (int k = 0; k < m->nmuscles; k++) {
		double r = L1[k] / L0[k];
		m->muscles[k].mp.lopt *= r;
		m->muscles[k].mp.lts *= r;
	}
	free(L0);
	return 0;
}

/* Inertias that Simbody would refuse: replaced by m k^2 when
 * o->vertebra_gyration_m is set (listed in *inert), else SIM_EINVAL. */
static int fix_inertias(struct ox *x, const struct sim_osim_options *o, struct sim_model *m, const int *ord, int no,
                        struct sbuf *inert)
{
	for (int i = 0; i < no; i++) {
		struct sim_body *b = &m->bodies[i];
		if (triangle_ok(b->inertia))
			continue;
		if (o->vertebra_gyration_m == 0) {
			xmlNodePtr bn = x->b[ord[i]].node;
			return fail(x, SIM_EINVAL, bn,
				    "inertia (%g %g %g) violates the triangle inequality; set opts.vertebra_gyration_m to replace it",
				    b->inertia[0], b->inertia[1], b->inertia[2]);
		}
		double I = b->mass * o->vertebra_gyration_m * o->vertebra_gyration_m;
		sb_printf(inert, "%s%s (%g %g %g)", inert->len ? ", " : "", b->name, b->inertia[0], b->inertia[1],
		          b->inertia[2]);
		sb_printf(&x->replaced, "%s%s", x->replaced.len ? ", " : "", b->name);
		b->inertia[0] = b->inertia[1] = b->inertia[2] = I;
		b->inertia[3] = b->inertia[4] = b->inertia[5] = 0;
	}

	return 0;
}

/* The model's attribution: the file's credits and publications and every
 * change the import made. */
static int attribute(struct ox *x, const struct sim_osim_options *o, struct sim_model *m, const char *src,
                     const char *t, int base, const struct sbuf *inert)
{
	struct sbuf a = {0};
	const char *base_src = strrchr(src, '/');
	base_src = base_src != NULL ? base_src + 1 : src;
	sb_printf(&a, "Imported by HTAT from the OpenSim model \"%s\" in %s.", t, base_src);
	sb_text(&a, "\nCredits: ", child(x->model, "credits"));
	sb_text(&a, "\nPublications: ", child(x->model, "publications"));
	if (o->nunscale > 0) {
		sb_printf(&a, "\nUn-scaled: body-local translations (centres of mass, joint frames, path points) divided by");
		for (int i = 0; i < o->nunscale; i++)
			sb_printf(&a, "%s %s %.6g", i ? "," : "", o->unscale[i].body, o->unscale[i].factor);
		sb_printf(&a, "; each muscle's l_opt and l_ts multiplied by its neutral path length after / before.");
	}
	if (inert->len > 0)
		sb_printf(&a,
		          "\nInertias replaced by m k^2 on each axis with k = %g m (the file's violate the triangle "
		          "inequality): %s.",
		          o->vertebra_gyration_m, inert->s);
	{
		struct sbuf d = {0};
		for (int i = 0; i < x->nb; i++)
			if (!x->b[i].keep)
				sb_printf(&d, "%s%s", d.len ? ", " : "", x->b[i].name);
		if (d.len > 0)
			sb_printf(&a, "\nDropped bodies (welded, massless, no path points): %s.", d.s);
		free(d.s);
	}
	if (x->ignored.len > 0)
		sb_printf(&a, "\nIgnored disabled components: %s.", x->ignored.s);
	{
		struct sbuf g = {0};
		for (int c = 0; c < x->nc; c++)
			if (x->c[c].joint == x->root && fabs(x->c[c].def) > 1e-9)
				sb_printf(&g, "%s%s", g.len ? ", " : "", x->c[c].name);
		sb_printf(&a, "\nTorso upright (%s not carried): the root joint \"%s\" holds the T1 frame of \"%s\" at the ground origin, torso unrotated.",
			  g.len ? g.s : "the ground joint's coordinates", x->j[x->root].name, x->j[base].name);
		for (int c = 0; c < x->nc; c++)
			if (x->c[c].joint == x->root && fabs(x->c[c].def) > 1e-9)
				sb_printf(&a, " The file's default %s is %g.", x->c[c].name, x->c[c].def);
		free(g.s);
	}
	sb_printf(&a, "\nCoupled levels carry fixed ratios of %d master coordinates; default coordinate values are not carried (neutral = 0).",
		  m->ncoords);
	if (x->notes.len > 0)
		sb_printf(&a, "\n%s", x->notes.s + 1);
	if (a.oom) {
		free(a.s);
		return fail(x, SIM_ENOMEM, NULL, "out of memory");
	}
	m->attribution = a.s;
	return 0;
}

static int assemble(struct ox *x, const struct sim_osim_options *o, const char *src, struct sim_model **out)
{
	struct sim_model *m;
	int *ord, no = 0, rc = 0, head = -1, torso, base = -1;
	char t[1024];

	/* bodies, parents first, in file order where possible */
	ord = malloc((size_t)x->nb * sizeof(*ord));
	if (ord == NULL)
		return fail(x, SIM_ENOMEM, NULL, "out of memory");
	torso = x->j[x->root].cf.body;
	order_bodies(x, ord, &no);
	/* the head: "skull", else the last body; base: first CustomJoint above the torso */
	head = body_index(x, "skull");
	if (head < 0 || !x->b[head].keep)
		head = ord[no - 1];
	for (int b = head; b != torso; b = x->j[x->b[b].joint].pf.body)
		if (x->j[x->b[b].joint].custom)
			base = x->b[b].joint;
	if (base < 0) {
		free(ord);
		return fail(x, SIM_EUNSUPPORTED, x->b[head].node, "no rotational joint between the torso and the head");
	}
	if (x->j[base].pf.body != torso) {
		free(ord);
		return fail(x, SIM_EUNSUPPORTED, x->j[base].node,
		            "the first cervical joint must be attached to the torso body \"%s\"", x->b[torso].name);
	}

	/* gimbals, masters, bushings */
	for (int i = 0; i < x->nj && rc == 0; i++)
		if (i != x->root && x->j[i].custom && x->b[x->j[i].cf.body].keep)
			rc = gimbal(x, &x->j[i]);
	if (rc == 0)
		rc = map_bushings(x);
	m = rc == 0 ? calloc(1, sizeof(*m)) : NULL;
	if (rc == 0 && m == NULL)
		rc = fail(x, SIM_ENOMEM, NULL, "out of memory");
	if (rc != 0) {
		free(ord);
		return rc;
	}
	*out = m;
	m->nbodies = no;
	m->bodies = calloc((size_t)no, sizeof(*m->bodies));
	m->joints = calloc((size_t)no, sizeof(*m->joints));
	m->muscles = calloc((size_t)(x->nmus > 0 ? x->nmus : 1), sizeof(*m->muscles));
	if (m->bodies == NULL || m->joints == NULL || m->muscles == NULL) {
		free(ord);
		return fail(x, SIM_ENOMEM, NULL, "out of memory");
	}
	if ((rc = assemble_masters(x, m, ord, no)) != 0 || (rc = assemble_bodies(x, m, ord, no, base)) != 0) {
		free(ord);
		return rc;
	}
	m->head_body = x->b[head].out;
	m->base_joint = x->b[x->j[base].cf.body].out;
	if ((rc = assemble_muscles(x, m)) != 0 || (rc = unscale_model(x, o, m, no)) != 0) {
		free(ord);
		return rc;
	}
	struct sbuf inert = {0};
	if ((rc = fix_inertias(x, o, m, ord, no, &inert)) != 0) {
		free(ord);
		free(inert.s);
		return rc;
	}

	/* subject, name, gravity */
	m->stature_m = o->stature_m;
	m->body_mass_kg = o->body_mass_kg > 0 ? o->body_mass_kg : sim_model_total_mass(m);
	m->gravity[1] = -9.80665;
	if ((rc = nums(x, x->model, "gravity", 3, m->gravity, false)) != 0) {
		free(ord);
		free(inert.s);
		return rc;
	}
	name_attr(x->model, t, sizeof(t));
	const char *mname = o->name != NULL ? o->name : t;
	if (mname[0] == '\0' || strlen(mname) >= SIM_NAME_LEN) {
		free(ord);
		free(inert.s);
		return fail(x, SIM_EINVAL, x->model, "model name missing or longer than %d bytes (set opts.name)",
		            SIM_NAME_LEN - 1);
	}
	memcpy(m->name, mname, strlen(mname) + 1);

	rc = attribute(x, o, m, src, t, base, &inert);
	free(inert.s);
	free(ord);
	if (rc != 0)
		return rc;
	/* muscle groups need the final geometry */
	if ((rc = sim_model_validate(m, t)) != 0)
		return fail(x, rc, NULL, "imported model is invalid: %s", t);
	classify(m);
	return 0;
}

/* ------------------------------------------------------------------------ */
/* entry point                                                               */
/* ------------------------------------------------------------------------ */

static int read_model(struct ox *x, xmlDocPtr doc)
{
	xmlNodePtr r = xmlDocGetRootElement(doc), e;
	char t[64];
	int rc;
	if (!is_el(r, "OpenSimDocument"))
		return fail(x, SIM_EPARSE, r, "not an OpenSimDocument");
	xmlChar *v = xmlGetProp(r, (const xmlChar *)"Version");
	long ver = v != NULL ? strtol((const char *)v, NULL, 10) : 0;
	xmlFree(v);
	if (ver < 40000)
		return fail(x, SIM_EUNSUPPORTED, r, "Version %ld: only OpenSim 4 files (Version >= 40000) are supported", ver);
	x->model = child(r, "Model");
	if (x->model == NULL)
		return fail(x, SIM_EPARSE, r, "missing <Model>");
	if ((e = child(x->model, "length_units")) != NULL && (!text_of(e, t, sizeof(t)) || strcmp(t, "meters") != 0))
		return fail(x, SIM_EUNSUPPORTED, e, "only meters are supported");
	if ((e = child(x->model, "force_units")) != NULL && (!text_of(e, t, sizeof(t)) || strcmp(t, "N") != 0))
		return fail(x, SIM_EUNSUPPORTED, e, "only N are supported");
	if ((e = child(x->model, "Ground")) != NULL && (rc = no_wrap(x, e, "WrapObjectSet")) != 0)
		return rc;
	/* a ComponentSet may hold forces and other components: refuse any */
	if ((e = first_el(child(child(x->model, "ComponentSet"), "objects"))) != NULL)
		return fail(x, SIM_EUNSUPPORTED, e, "components in the ComponentSet are not supported");
	if ((e = child(x->model, "BodySet")) == NULL)
		return fail(x, SIM_EPARSE, x->model, "missing <BodySet>");
	if ((rc = read_bodies(x, e)) != 0)
		return rc;
	if ((e = child(x->model, "JointSet")) == NULL)
		return fail(x, SIM_EPARSE, x->model, "missing <JointSet>");
	if ((rc = read_joints(x, e)) != 0)
		return rc;
	if ((e = child(x->model, "ConstraintSet")) != NULL && (rc = read_constraints(x, e)) != 0)
		return rc;
	if ((e = child(x->model, "ForceSet")) != NULL && (rc = read_forces(x, e)) != 0)
		return rc;
	if ((rc = link_bodies(x)) != 0)
		return rc;
	drop_bodies(x);
	return 0;
}

static char *read_file(const char *path, size_t *len, char *err, int *rc)
{
	FILE *f = fopen(path, "rb");
	long n;
	char *buf;
	if (f == NULL) {
		*rc = sim_error(err, SIM_EIO, "%s: %s", path, strerror(errno));
		return NULL;
	}
	if (fseek(f, 0, SEEK_END) != 0 || (n = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
		*rc = sim_error(err, SIM_EIO, "%s: %s", path, strerror(errno));
		fclose(f);
		return NULL;
	}
	if (n > MAX_FILE) {
		*rc = sim_error(err, SIM_EIO, "%s: larger than %ld bytes", path, MAX_FILE);
		fclose(f);
		return NULL;
	}
	buf = malloc((size_t)n + 1);
	if (buf == NULL) {
		*rc = sim_error(err, SIM_ENOMEM, "%s: out of memory", path);
		fclose(f);
		return NULL;
	}
	*len = fread(buf, 1, (size_t)n, f);
	if (*len != (size_t)n || ferror(f)) {
		*rc = sim_error(err, SIM_EIO, "%s: read error", path);
		fclose(f);
		free(buf);
		return NULL;
	}
	fclose(f);
	buf[*len] = '\0';
	return buf;
}

/* Import an OpenSim 4 .osim file under the rules of models/README.md, with
 * the un-scaling, inertia and subject options of o (NULL = none, which fails
 * for want of a stature).  Returns a validated model (free with
 * sim_model_free) or NULL with err ("file:line: Element \"name\": reason")
 * and errno set to the code's magnitude: SIM_EIO (cannot read path, named),
 * SIM_EPARSE, SIM_EUNSUPPORTED, SIM_EINVAL, SIM_ENOMEM. */
struct sim_model *sim_osim_import(const char *path, const struct sim_osim_options *o, char *err)
{
	return sim_osim_import_warn(path, o, NULL, err);
}

void sim_osim_options_default(struct sim_osim_options *o)
{
	memset(o, 0, sizeof *o);
	o->vertebra_gyration_m = SIM_OSIM_DEFAULT_GYRATION_M;
	o->stature_m = SIM_OSIM_DEFAULT_STATURE_M;
}

static bool is_osim(const char *path)
{
	size_t n = strlen(path);
	return n >= 5 && strcasecmp(path + n - 5, ".osim") == 0;
}

struct sim_model *sim_model_open(const char *path, char *warn, char *err)
{
	if (warn != NULL)
		warn[0] = '\0';
	if (!is_osim(path))
		return sim_model_load(path, err);
	struct sim_osim_options o;
	sim_osim_options_default(&o);
	return sim_osim_import_warn(path, &o, warn, err);
}

struct sim_model *sim_osim_import_warn(const char *path, const struct sim_osim_options *o, char *warn, char *err)
{
	static const struct sim_osim_options none = {0};
	struct ox x;
	struct sim_model *m = NULL;
	xmlParserCtxtPtr ctxt = NULL;
	xmlDocPtr doc = NULL;
	size_t len = 0;
	char *buf = NULL;
	int rc;

	memset(&x, 0, sizeof(x));
	x.err = err;
	if (path == NULL) {
		errno = -SIM_EINVAL;
		sim_error(err, SIM_EINVAL, "path: NULL");
		return NULL;
	}
	x.file = strrchr(path, '/') != NULL ? strrchr(path, '/') + 1 : path;
	if (o == NULL)
		o = &none;
	if ((rc = check_opts(&x, o)) != 0)
		goto out;
	if ((buf = read_file(path, &len, err, &rc)) == NULL)
		goto out;
	if (len > (size_t)0x7fffffff) {
		rc = sim_error(err, SIM_EIO, "%s: too large", path);
		goto out;
	}
	xmlInitParser();
	ctxt = xmlNewParserCtxt();
	if (ctxt == NULL) {
		rc = sim_error(err, SIM_ENOMEM, "%s: out of memory", path);
		goto out;
	}
	doc = xmlCtxtReadMemory(ctxt, buf, (int)len, path, NULL,
				XML_PARSE_NONET | XML_PARSE_NOERROR | XML_PARSE_NOWARNING | XML_PARSE_BIG_LINES);
	if (doc == NULL) {
		const xmlError *e = xmlCtxtGetLastError(ctxt);
		char msg[200] = "not well-formed XML";
		if (e != NULL && e->message != NULL) {
			snprintf(msg, sizeof(msg), "%s", e->message);
			size_t k = strlen(msg);
			while (k > 0 && (msg[k - 1] == '\n' || msg[k - 1] == ' '))
				msg[--k] = '\0';
		}
		rc = sim_error(err, SIM_EPARSE, "%s:%d: %s", x.file, e != NULL ? e->line : 0, msg);
		goto out;
	}
	if ((rc = read_model(&x, doc)) != 0)
		goto out;
	for (int i = 0; i < o->nunscale; i++) {
		bool any = false;
		for (int b = 0; b < x.nb && !any; b++)
			any = glob_match(o->unscale[i].body, x.b[b].name);
		if (!any) {
			rc = sim_error(err, SIM_EINVAL, "opts.unscale[%d].body: \"%s\" matches no body of %s", i,
				       o->unscale[i].body, x.file);
			goto out;
		}
	}
	rc = assemble(&x, o, path, &m);
	if (rc == 0 && warn != NULL && x.replaced.len > 0)
		snprintf(warn, SIM_ERR_LEN,
		         "%s: the inertias of %s violate the triangle inequality and were replaced by m k^2 with "
		         "k = %g m",
		         x.file, x.replaced.s, o->vertebra_gyration_m);
out:
	if (warn != NULL && rc != 0)
		warn[0] = '\0';
	if (rc != 0) {
		sim_model_free(m);
		m = NULL;
	}
	free(x.b);
	free(x.j);
	free(x.c);
	free(x.cpl);
	free(x.bush);
	free(x.mus);
	free(x.ignored.s);
	free(x.notes.s);
	free(x.replaced.s);
	if (doc != NULL)
		xmlFreeDoc(doc);
	if (ctxt != NULL)
		xmlFreeParserCtxt(ctxt);
	free(buf);
	if (rc != 0)
		errno = -rc;
	return m;
}
