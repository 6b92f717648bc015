/*
 * strength.c -- maximal isometric neck strength about T1-C7, its scaling to
 * population targets, and the fatigue-level table.
 *
 * Strength is a linear program (docs/design.md §3.5, the HTAT paper's "300 N
 * method" in its exact form): at the neutral posture a horizontal force P
 * acts at the head's centre of mass -- posteriorly for flexion (a push on
 * the forehead), anteriorly for extension (a push on the occiput) -- and
 * every rotation of every cervical level must be in static equilibrium
 * under that force, the muscles' active forces (activation 0..M_A of the
 * muscle's group, force-length and pennation at neutral) and their passive
 * forces.  The largest such P times its lever about the T1-C7 flexion axis
 * is the strength.  Gravity is left out: a dynamometer is zeroed with the
 * head at rest, so measured strengths exclude the head's weight.  The LP is
 * solved with GLPK's simplex.
 *
 * Nothing here touches files except sim_fatigue_table_load (read only), and
 * nothing is global.
 */
#include "sim_int.h"

#include <glpk.h>
#include <gsl/gsl_cdf.h>
#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

struct sim_strength_ctx {
	int nm;            /* muscles */
	int nr;            /* equilibrium rows: 3 per cervical joint */
	double *R;         /* nr x nm generalised force per unit tension */
	double *act;       /* nm: active force at a = 1 with the model's Fmax, N */
	double *pas;       /* nm: passive force with the model's Fmax, N */
	int *ext;          /* nm: 1 for the extensor group */
	double *e;         /* nr: generalised force of a unit +x force at the head COM */
	double lever;      /* m: |moment about T1-C7 flexion| of that unit force */
};

void sim_strength_free(struct sim_strength_ctx *c)
{
	if (c == NULL)
		return;
	free(c->R);
	free(c->act);
	free(c->pas);
	free(c->ext);
	free(c->e);
	free(c);
}

struct sim_strength_ctx *sim_strength_new(const struct sim_model *m, char *err)
{
	struct sim_mbs *b = sim_mbs_new(m, NULL, err);
	if (b == NULL)
		return NULL;
	struct sim_curves *cv = sim_curves_new(&m->curves, err);
	struct sim_strength_ctx *c = calloc(1, sizeof *c);
	double *len = NULL;
	if (cv == NULL || c == NULL) {
		if (cv != NULL)
			sim_error(err, SIM_ENOMEM, "strength: out of memory");
		goto fail;
	}
	c->nm = m->nmuscles;
	c->nr = 3 * sim_mbs_njoints(b);
	c->R = calloc((size_t)(c->nr * c->nm), sizeof *c->R);
	c->act = calloc((size_t)c->nm, sizeof *c->act);
	c->pas = calloc((size_t)c->nm, sizeof *c->pas);
	c->ext = calloc((size_t)c->nm, sizeof *c->ext);
	c->e = calloc((size_t)c->nr, sizeof *c->e);
	len = calloc((size_t)c->nm, sizeof *len);
	if (!c->R || !c->act || !c->pas || !c->ext || !c->e || !len) {
		sim_error(err, SIM_ENOMEM, "strength: out of memory");
		goto fail;
	}
	if (sim_mbs_njoints(b) == 0 || sim_mbs_joint_index(b, 0) != m->base_joint) {
		sim_error(err, SIM_EINVAL, "base_joint: must be the first cervical joint");
		goto fail;
	}
	sim_mbs_joint_moment_arms(b, c->R);
	sim_mbs_muscle_lengths(b, len, NULL);
	for (int k = 0; k < c->nm; k++) {
		struct sim_muscle_eval ev;
		/* the model's Fmax; each solve multiplies by the group's scale */
		sim_muscle_eval(cv, &m->muscles[k].mp, len[k], 0.0, &ev);
		c->act[k] = ev.active;
		c->pas[k] = ev.passive;
		c->ext[k] = m->muscles[k].group == SIM_GROUP_EXTENSOR;
	}
	const double F[3] = {1, 0, 0};
	sim_mbs_joint_point_force(b, m->head_body, m->bodies[m->head_body].com, F, c->e);
	/* The T1-C7 flexion axis: the base joint's rotation about +-z. */
	const struct sim_joint *bj = &m->joints[m->base_joint];
	int pa = -1;
	for (int a = 0; a < 3; a++)
		if (fabs(fabs(bj->axes[a][2]) - 1) < 1e-9)
			pa = a;
	if (pa < 0) {
		sim_error(err, SIM_EINVAL, "joints[%d]: the base joint has no rotation about z", m->base_joint);
		goto fail;
	}
	c->lever = fabs(c->e[pa]);
	if (!(c->lever > 1e-6)) {
		sim_error(err, SIM_EINVAL, "head_body: its centre of mass has no lever about T1-C7");
		goto fail;
	}
	free(len);
	sim_curves_free(cv);
	sim_mbs_free(b);
	return c;
fail:
	free(len);
	sim_strength_free(c);
	sim_curves_free(cv);
	sim_mbs_free(b);
	return NULL;
}

/* solve_lp's answer for per-muscle fractions that cannot hold the neutral
 * posture even with no test force (positive: not one of sim.h's errors). */
#define LP_CANNOT_HOLD 1

/* Largest P (N) in direction dir (+1: +x, extension test; -1: flexion).
 * mak (NULL = by group: mae, maf) is each muscle's own available fraction;
 * with mak, infeasibility is LP_CANNOT_HOLD (err says it), else an error. */
static int solve_lp(struct sim_strength_ctx *c, double dir, double se, double sf, double mae, double maf,
		    const double *mak, double *P, char *err)
{
	int nm = c->nm, nr = c->nr, rc = 0;
	glp_term_out(GLP_OFF); /* GLPK prints scaling and solver chatter otherwise */
	glp_prob *lp = glp_create_prob();
	int cap = nr * (nm + 1) + 1;
	int *ia = malloc((size_t)cap * sizeof *ia), *ja = malloc((size_t)cap * sizeof *ja);
	double *ar = malloc((size_t)cap * sizeof *ar);
	if (!ia || !ja || !ar) {
		rc = sim_error(err, SIM_ENOMEM, "strength: out of memory");
		goto out;
	}
	glp_set_obj_dir(lp, GLP_MAX);
	glp_add_rows(lp, nr);
	glp_add_cols(lp, nm + 1);
	for (int k = 0; k < nm; k++) {
		double ub = mak ? mak[k] : c->ext[k] ? mae : maf;
		if (ub > 0)
			glp_set_col_bnds(lp, k + 1, GLP_DB, 0.0, ub);
		else
			glp_set_col_bnds(lp, k + 1, GLP_FX, 0.0, 0.0);
	}
	glp_set_col_bnds(lp, nm + 1, GLP_LO, 0.0, 0.0);
	glp_set_obj_coef(lp, nm + 1, 1.0);
	int nz = 0;
	for (int i = 0; i < nr; i++) {
		double rhs = 0;
		for (int k = 0; k < nm; k++) {
			double s = c->ext[k] ? se : sf;
			double r = c->R[i * nm + k];
			rhs -= s * c->pas[k] * r;
			double v = s * c->act[k] * r;
			if (fabs(v) > 1e-12) {
				nz++;
				ia[nz] = i + 1, ja[nz] = k + 1, ar[nz] = v;
			}
		}
		if (fabs(c->e[i]) > 1e-12) {
			nz++;
			ia[nz] = i + 1, ja[nz] = nm + 1, ar[nz] = dir * c->e[i];
		}
		glp_set_row_bnds(lp, i + 1, GLP_FX, rhs, rhs);
	}
	glp_load_matrix(lp, nz, ia, ja, ar);
	glp_smcp parm;
	glp_init_smcp(&parm);
	parm.msg_lev = GLP_MSG_OFF;
	parm.presolve = GLP_ON;
	glp_scale_prob(lp, GLP_SF_AUTO);
	int r = glp_simplex(lp, &parm);
	if (r == GLP_ENOPFS || r == GLP_ENODFS) {
		/* the presolver's verdict, from its own tolerances: ask the
		 * simplex itself, from the standard basis */
		parm.presolve = GLP_OFF;
		glp_std_basis(lp);
		r = glp_simplex(lp, &parm);
		if (r == 0 && glp_get_status(lp) == GLP_NOFEAS)
			r = GLP_ENOPFS;
	}
	if (r == GLP_ENOPFS) {
		rc = sim_error(err, SIM_ENUMERIC, "strength: no muscle forces hold the neck in equilibrium");
		if (mak != NULL) /* a fatigued neck: sim_strength_eval_muscles says 0 */
			rc = LP_CANNOT_HOLD;
		goto out;
	}
	if (r != 0 || glp_get_status(lp) != GLP_OPT) {
		rc = sim_error(err, SIM_ENUMERIC, "strength: linear program failed (glpk %d, status %d)", r,
			       glp_get_status(lp));
		goto out;
	}
	*P = glp_get_obj_val(lp);
out:
	free(ia);
	free(ja);
	free(ar);
	glp_delete_prob(lp);
	return rc;
}

int sim_strength_eval(struct sim_strength_ctx *c, double extensor_scale, double flexor_scale, double ma_extensor,
		      double ma_flexor, struct sim_strength *out, char *err)
{
	if (!(extensor_scale > 0) || !(flexor_scale > 0) || !isfinite(extensor_scale) || !isfinite(flexor_scale))
		return sim_error(err, SIM_EINVAL, "strength: scale factors must be > 0");
	if (!(ma_extensor >= 0 && ma_extensor <= 1) || !(ma_flexor >= 0 && ma_flexor <= 1))
		return sim_error(err, SIM_EINVAL, "strength: available fractions M_A must be in [0, 1]");
	double pe, pf;
	int rc = solve_lp(c, +1.0, extensor_scale, flexor_scale, ma_extensor, ma_flexor, NULL, &pe, err);
	if (rc == 0)
		rc = solve_lp(c, -1.0, extensor_scale, flexor_scale, ma_extensor, ma_flexor, NULL, &pf, err);
	if (rc != 0)
		return rc;
	out->extension_Nm = pe * c->lever;
	out->flexion_Nm = pf * c->lever;
	out->extensor_scale = extensor_scale;
	out->flexor_scale = flexor_scale;
	return 0;
}

int sim_strength_eval_muscles(struct sim_strength_ctx *c, double extensor_scale, double flexor_scale,
			      const double *ma, struct sim_strength *out, char *err)
{
	if (!(extensor_scale > 0) || !(flexor_scale > 0) || !isfinite(extensor_scale) || !isfinite(flexor_scale))
		return sim_error(err, SIM_EINVAL, "strength: scale factors must be > 0");
	for (int k = 0; k < c->nm; k++)
		if (!(ma[k] >= 0 && ma[k] <= 1))
			return sim_error(err, SIM_EINVAL, "strength: available fraction M_A of muscle %d must be in [0, 1]", k);
	double pe = 0, pf = 0;
	/* muscles too fatigued to hold the neutral posture at all have no
	 * strength left in that direction: 0, not an error (a mission runs on) */
	int rc = solve_lp(c, +1.0, extensor_scale, flexor_scale, 1, 1, ma, &pe, err);
	if (rc == LP_CANNOT_HOLD)
		pe = 0, rc = 0;
	if (rc == 0)
		rc = solve_lp(c, -1.0, extensor_scale, flexor_scale, 1, 1, ma, &pf, err);
	if (rc == LP_CANNOT_HOLD)
		pf = 0, rc = 0;
	if (rc != 0)
		return rc;
	out->extension_Nm = pe * c->lever;
	out->flexion_Nm = pf * c->lever;
	out->extensor_scale = extensor_scale;
	out->flexor_scale = flexor_scale;
	return 0;
}

int sim_strength_fit(struct sim_strength_ctx *c, double target_ext, double target_flex, double ma_extensor,
		     double ma_flexor, double tol, struct sim_strength *out, char *err)
{
	if (!(target_ext > 0) || !(target_flex > 0))
		return sim_error(err, SIM_EINVAL, "strength: targets must be > 0");
	double se = 1, sf = 1;
	struct sim_strength s;
	/* Each strength is nearly proportional to its own group's scale, so a
	 * multiplicative fixed-point step converges in a few iterations; the
	 * small cross-effects (co-contraction, passive forces) are iterated out. */
	for (int it = 0; it < 100; it++) {
		int rc = sim_strength_eval(c, se, sf, ma_extensor, ma_flexor, &s, err);
		if (rc != 0)
			return rc;
		double ee = s.extension_Nm / target_ext - 1, ef = s.flexion_Nm / target_flex - 1;
		if (fabs(ee) <= tol && fabs(ef) <= tol) {
			*out = s;
			return 0;
		}
		if (!(s.extension_Nm > 0) || !(s.flexion_Nm > 0))
			return sim_error(err, SIM_ENUMERIC, "strength: model has no strength to scale");
		se *= target_ext / s.extension_Nm;
		sf *= target_flex / s.flexion_Nm;
	}
	return sim_error(err, SIM_ENUMERIC, "strength: scale factors did not converge");
}

/* Population norms (model-data.md §4): means are HTAT's 50th-percentile
 * targets; coefficients of variation from the cited studies' mean and SD. */
static const struct {
	double mean, sd, sd_of; /* CV = sd / sd_of */
} norms[2][2] = {
	[SIM_FEMALE] = {[SIM_EXTENSION] = {21.0, 31.3, 190.8}, [SIM_FLEXION] = {15.0, 20.0, 73.8}},
	[SIM_MALE] = {[SIM_EXTENSION] = {52.0, 11.0, 51.0}, [SIM_FLEXION] = {20.0, 6.0, 30.0}},
};

double sim_strength_target(enum sim_sex sex, enum sim_direction d, double percentile)
{
	double z = gsl_cdf_ugaussian_Pinv(percentile / 100.0);
	double cv = norms[sex][d].sd / norms[sex][d].sd_of;
	return norms[sex][d].mean * (1.0 + z * cv);
}

/* ---- fatigue levels ---------------------------------------------------- */

const double sim_fatigue_strength_fraction[SIM_NFATIGUE] = {1.00, 0.83, 0.67, 0.50};
/* Least-squares line through (x, y); r2 its coefficient of determination. */
static void linfit(const double *x, const double *y, int n, struct sim_fatigue_group_fit *g)
{
	double sx = 0, sy = 0, sxx = 0, sxy = 0;
	for (int i = 0; i < n; i++)
		sx += x[i], sy += y[i], sxx += x[i] * x[i], sxy += x[i] * y[i];
	g->slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
	g->intercept = (sy - g->slope * sx) / n;
	double my = sy / n, ssr = 0, sst = 0;
	for (int i = 0; i < n; i++) {
		double r = y[i] - (g->intercept + g->slope * x[i]);
		ssr += r * r;
		sst += (y[i] - my) * (y[i] - my);
	}
	g->r2 = sst > 0 ? 1 - ssr / sst : 1;
}

/* A fatigue level fatigues both groups at once, and each strength depends a
 * little on the other group (co-contraction keeps every level in
 * equilibrium), so the regression's inverses (fe, fm) are refined together:
 * a fixed-point step with the regression slopes as the (diagonal)
 * Jacobian, until both fractions equal `want` within 1e-7. */
static int refine(struct sim_strength_ctx *c, double se, double sf, const struct sim_strength *base, double want,
		  double slope_e, double slope_f, double *fe, double *ff, char *err)
{
	struct sim_strength s;
	for (int it = 0; it < 200; it++) {
		int rc = sim_strength_eval(c, se, sf, 1 - *fe, 1 - *ff, &s, err);
		if (rc != 0)
			return rc;
		double de = s.extension_Nm / base->extension_Nm - want;
		double df = s.flexion_Nm / base->flexion_Nm - want;
		if (fabs(de) < 1e-7 && fabs(df) < 1e-7)
			return 0;
		*fe = fmin(fmax(*fe + de / -slope_e, 0.0), 0.99);
		*ff = fmin(fmax(*ff + df / -slope_f, 0.0), 0.99);
	}
	return sim_error(err, SIM_ENUMERIC, "fatigue table: no M_F gives %.0f %% strength", 100 * want);
}

int sim_fatigue_table_derive(struct sim_strength_ctx *c, double extensor_scale, double flexor_scale,
			     struct sim_fatigue_table *out, char *err)
{
	struct sim_strength base, s;
	int rc = sim_strength_eval(c, extensor_scale, flexor_scale, 1, 1, &base, err);
	if (rc != 0)
		return rc;
	double x[16], ye[16], yf[16];
	int ne = 0, nf = 0;
	for (int i = 0; i <= 15; i++) { /* extensors f = 0 .. 0.75 */
		double f = 0.05 * i;
		if ((rc = sim_strength_eval(c, extensor_scale, flexor_scale, 1 - f, 1, &s, err)) != 0)
			return rc;
		x[i] = f;
		ye[ne++] = s.extension_Nm / base.extension_Nm;
	}
	linfit(x, ye, ne, &out->extensor);
	for (int i = 0; i <= 14; i++) { /* flexors f = 0 .. 0.70 */
		double f = 0.05 * i;
		if ((rc = sim_strength_eval(c, extensor_scale, flexor_scale, 1, 1 - f, &s, err)) != 0)
			return rc;
		yf[nf++] = s.flexion_Nm / base.flexion_Nm;
	}
	linfit(x, yf, nf, &out->flexor);
	struct sim_fatigue_group_fit *g[2] = {&out->extensor, &out->flexor};
	for (int k = 0; k < 2; k++) {
		if (!(g[k]->slope < 0))
			return sim_error(err, SIM_ENUMERIC, "fatigue table: strength does not fall with M_F");
		g[k]->f[SIM_FATIGUE_NONE] = g[k]->f_regression[SIM_FATIGUE_NONE] = 0; /* baseline by definition */
		for (int l = 1; l < SIM_NFATIGUE; l++)
			g[k]->f_regression[l] = (sim_fatigue_strength_fraction[l] - g[k]->intercept) / g[k]->slope;
	}
	for (int l = 1; l < SIM_NFATIGUE; l++) {
		double fe = out->extensor.f_regression[l], ff = out->flexor.f_regression[l];
		if ((rc = refine(c, extensor_scale, flexor_scale, &base, sim_fatigue_strength_fraction[l],
				 out->extensor.slope, out->flexor.slope, &fe, &ff, err)) != 0)
			return rc;
		out->extensor.f[l] = fe;
		out->flexor.f[l] = ff;
	}
	return 0;
}

static int load_group(json_t *sexo, const char *grp, struct sim_fatigue_group_fit *g, const char *path, char *err)
{
	json_t *o = json_object_get(sexo, grp);
	json_t *f = json_object_get(o, "f");
	if (!json_is_object(o) || !json_is_object(f))
		return sim_error(err, SIM_EPARSE, "%s: %s: must be an object with \"f\"", path, grp);
	json_t *sl = json_object_get(o, "slope"), *ic = json_object_get(o, "intercept"), *r2 = json_object_get(o, "r2");
	if (!json_is_number(sl) || !json_is_number(ic) || !json_is_number(r2))
		return sim_error(err, SIM_EPARSE, "%s: %s: slope, intercept and r2 must be numbers", path, grp);
	g->slope = json_number_value(sl);
	g->intercept = json_number_value(ic);
	g->r2 = json_number_value(r2);
	for (int l = 0; l < SIM_NFATIGUE; l++) {
		json_t *v = json_object_get(f, sim_fatigue_name((enum sim_fatigue_level)l));
		if (!json_is_number(v) || json_number_value(v) < 0 || json_number_value(v) >= 1)
			return sim_error(err, SIM_EPARSE, "%s: %s.f.%s: must be a number in [0, 1)", path, grp,
					 sim_fatigue_name((enum sim_fatigue_level)l));
		g->f[l] = json_number_value(v);
	}
	return 0;
}

int sim_fatigue_table_load(const char *path, enum sim_sex sex, struct sim_fatigue_table *out, char *err)
{
	json_error_t je;
	json_t *root = json_load_file(path, JSON_REJECT_DUPLICATES, &je);
	if (root == NULL)
		/* jansson fails without a word when memory runs out (a worker's limit) */
		return (json_error_code(&je) == json_error_out_of_memory || je.text[0] == '\0')
			       ? sim_error(err, SIM_ENOMEM, "%s: out of memory", path)
			       : sim_error(err, SIM_EPARSE, "%s:%d:%d: %s", path, je.line, je.column, je.text);
	int rc = 0;
	json_t *fmt = json_object_get(root, "format");
	json_t *so = json_object_get(root, sim_sex_name(sex));
	if (!json_is_string(fmt) || strcmp(json_string_value(fmt), "htat-fatigue-levels/1") != 0)
		rc = sim_error(err, SIM_EPARSE, "%s: format: expected \"htat-fatigue-levels/1\"", path);
	else if (!json_is_object(so))
		rc = sim_error(err, SIM_EPARSE, "%s: %s: missing", path, sim_sex_name(sex));
	else if ((rc = load_group(so, "extensor", &out->extensor, path, err)) == 0)
		rc = load_group(so, "flexor", &out->flexor, path, err);
	json_decref(root);
	return rc;
}
