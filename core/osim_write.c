/*
 * osim_write.c -- an HTAT model (the subject's geometry and masses, the
 * strength-scaled Fmax, the HBE) back to OpenSim: an OpenSim 4 .osim that
 * OpenSim opens and that sim_osim_import (osim.c) reads back into the same
 * model.  models/README.md "Export to OpenSim" documents the mapping:
 *   - the root joint: a 6-dof CustomJoint "spine" whose coordinates
 *     torso_rz, torso_rx, torso_ry (body-fixed z-x-y), torso_tx/ty/tz are the
 *     activity's torso columns; its child frame is T1 on the torso;
 *   - a gimbal joint: a CustomJoint; the first rotation that uses a master
 *     coordinate carries it (LinearFunction of slope = its ratio), every other
 *     rotation has a coordinate of its own, JOINT_MASTER, that a
 *     CoordinateCouplerConstraint ties to the master with slope = its ratio;
 *     locked rotations are Constant 0;
 *   - the joint stiffness and damping: a BushingForce between the two bodies;
 *   - the HBE: a body "hbe" welded to the skull at the head's centre of mass
 *     plus com_m;
 *   - reserves: a CoordinateActuator per master coordinate (reserve_<coord>).
 * Numbers are written with 17 significant digits, so the import gives back
 * every bit.  Text only; no Simbody.
 */
#include "sim_int.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* XML text of s (names and free text) */
static void esc(FILE *f, const char *s)
{
	for (; s && *s; s++) {
		switch (*s) {
		case '<': fputs("&lt;", f); break;
		case '>': fputs("&gt;", f); break;
		case '&': fputs("&amp;", f); break;
		case '"': fputs("&quot;", f); break;
		default:
			if ((unsigned char)*s >= 0x20 || *s == '\n' || *s == '\t')
				fputc(*s, f);
		}
	}
}

static void vec(FILE *f, const double *v, int n)
{
	for (int i = 0; i < n; i++)
		fprintf(f, "%s%.17g", i ? " " : "", v[i] == 0 ? 0.0 : v[i]);
}

static void frame(FILE *f, const char *name, const char *body, const double loc[3], const double ori[3])
{
	fprintf(f, "\t\t\t\t\t\t<PhysicalOffsetFrame name=\"%s\">\n\t\t\t\t\t\t\t<socket_parent>%s</socket_parent>\n"
	           "\t\t\t\t\t\t\t<translation>",
	        name, body);
	vec(f, loc, 3);
	fputs("</translation>\n\t\t\t\t\t\t\t<orientation>", f);
	vec(f, ori, 3);
	fputs("</orientation>\n\t\t\t\t\t\t</PhysicalOffsetFrame>\n", f);
}

static void body_path(char *b, size_t n, const struct sim_model *m, int i)
{
	if (i < 0)
		snprintf(b, n, "/ground");
	else
		snprintf(b, n, "/bodyset/%s", m->bodies[i].name);
}

static void coordinate(FILE *f, const char *name, const double range[2], int locked)
{
	fprintf(f, "\t\t\t\t\t\t<Coordinate name=\"%s\">\n\t\t\t\t\t\t\t<default_value>0</default_value>\n"
	           "\t\t\t\t\t\t\t<range>",
	        name);
	vec(f, range, 2);
	fprintf(f, "</range>\n\t\t\t\t\t\t\t<clamped>false</clamped>\n\t\t\t\t\t\t\t<locked>%s</locked>\n"
	           "\t\t\t\t\t\t</Coordinate>\n",
	        locked ? "true" : "false");
}

static void transform_axis(FILE *f, const char *name, const double axis[3], const char *coord, double slope)
{
	fprintf(f, "\t\t\t\t\t\t<TransformAxis name=\"%s\">\n\t\t\t\t\t\t\t<coordinates>%s</coordinates>\n"
	           "\t\t\t\t\t\t\t<axis>",
	        name, coord ? coord : "");
	vec(f, axis, 3);
	fputs("</axis>\n", f);
	if (coord)
		fprintf(f, "\t\t\t\t\t\t\t<LinearFunction><coefficients>%.17g 0</coefficients></LinearFunction>\n", slope);
	else
		fputs("\t\t\t\t\t\t\t<Constant><value>0</value></Constant>\n", f);
	fputs("\t\t\t\t\t\t</TransformAxis>\n", f);
}

/* Joint i's rotation k: 1 when it carries its master coordinate itself (the
 * first rotation of the model that uses it), 0 when it follows by coupler. */
static int owns_master(const struct sim_model *m, int i, int k)
{
	int c = m->joints[i].coord[k];
	for (int a = 1; a < m->nbodies; a++)
		for (int b = 0; b < 3; b++)
			if (m->joints[a].kind == SIM_JOINT_GIMBAL && m->joints[a].coord[b] == c)
				return a == i && b == k;
	return 0;
}

/* A gimbal joint's bushing components by axis (x, y, z of the joint frame):
 * 0, or -1 when an axis is oblique. */
static int bushing_xyz(const struct sim_joint *j, double k[3], double d[3])
{
	k[0] = k[1] = k[2] = d[0] = d[1] = d[2] = 0;
	for (int r = 0; r < 3; r++) {
		int c = -1;
		for (int a = 0; a < 3; a++)
			if (fabs(fabs(j->axes[r][a]) - 1) < 1e-9)
				c = a;
		if (c < 0)
			return -1;
		k[c] += j->stiffness[r];
		d[c] += j->damping[r];
	}
	return 0;
}

static void joints(FILE *f, const struct sim_model *m, const struct sim_hbe *hbe)
{
	static const char *const rot[3] = {"rotation1", "rotation2", "rotation3"};
	static const char *const tr[3] = {"translation1", "translation2", "translation3"};
	static const double ex[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
	char pb[SIM_NAME_LEN + 16], cb[SIM_NAME_LEN + 16];
	fputs("\t\t<JointSet name=\"jointset\">\n\t\t\t<objects>\n", f);
	for (int i = 0; i < m->nbodies; i++) {
		const struct sim_joint *j = &m->joints[i];
		body_path(pb, sizeof pb, m, j->parent);
		body_path(cb, sizeof cb, m, j->child);
		const char *kind = j->kind == SIM_JOINT_WELD ? "WeldJoint" : "CustomJoint";
		fprintf(f, "\t\t\t\t<%s name=\"%s\">\n\t\t\t\t\t<socket_parent_frame>%s_offset</socket_parent_frame>\n"
		           "\t\t\t\t\t<socket_child_frame>%s_offset</socket_child_frame>\n",
		        kind, j->name, j->parent < 0 ? "ground" : m->bodies[j->parent].name, m->bodies[j->child].name);
		if (j->kind == SIM_JOINT_ROOT) {
			static const char *const tc[6] = {"torso_rz", "torso_rx", "torso_ry",
			                                  "torso_tx", "torso_ty", "torso_tz"};
			static const double ang[2] = {-3.14159265358979, 3.14159265358979}, len[2] = {-10, 10};
			static const int order[3] = {2, 0, 1}; /* z, x, y: the activity's torso angles */
			fputs("\t\t\t\t\t<coordinates>\n", f);
			for (int c = 0; c < 6; c++)
				coordinate(f, tc[c], c < 3 ? ang : len, 0);
			fputs("\t\t\t\t\t</coordinates>\n\t\t\t\t\t<SpatialTransform>\n", f);
			for (int c = 0; c < 3; c++)
				transform_axis(f, rot[c], ex[order[c]], tc[c], 1);
			for (int c = 0; c < 3; c++)
				transform_axis(f, tr[c], ex[c], tc[3 + c], 1);
			fputs("\t\t\t\t\t</SpatialTransform>\n", f);
		} else if (j->kind == SIM_JOINT_GIMBAL) {
			char cn[3][2 * SIM_NAME_LEN + 2];
			fputs("\t\t\t\t\t<coordinates>\n", f);
			for (int k = 0; k < 3; k++) {
				int c = j->coord[k];
				cn[k][0] = '\0';
				if (c < 0)
					continue;
				if (owns_master(m, i, k))
					snprintf(cn[k], sizeof cn[k], "%s", m->coords[c].name);
				else
					snprintf(cn[k], sizeof cn[k], "%s_%s", j->name, m->coords[c].name);
				double r[2] = {m->coords[c].range[0], m->coords[c].range[1]};
				if (!owns_master(m, i, k)) {
					r[0] = fmin(j->ratio[k] * m->coords[c].range[0], j->ratio[k] * m->coords[c].range[1]);
					r[1] = fmax(j->ratio[k] * m->coords[c].range[0], j->ratio[k] * m->coords[c].range[1]);
				}
				coordinate(f, cn[k], r, 0);
			}
			fputs("\t\t\t\t\t</coordinates>\n\t\t\t\t\t<SpatialTransform>\n", f);
			for (int k = 0; k < 3; k++) {
				int c = j->coord[k];
				transform_axis(f, rot[k], j->axes[k], c < 0 ? NULL : cn[k],
				               c >= 0 && owns_master(m, i, k) ? j->ratio[k] : 1);
			}
			for (int k = 0; k < 3; k++)
				transform_axis(f, tr[k], ex[k], NULL, 0);
			fputs("\t\t\t\t\t</SpatialTransform>\n", f);
		}
		fputs("\t\t\t\t\t<frames>\n", f);
		char fn[SIM_NAME_LEN + 16];
		static const double zero[3] = {0, 0, 0};
		snprintf(fn, sizeof fn, "%s_offset", j->parent < 0 ? "ground" : m->bodies[j->parent].name);
		frame(f, fn, pb, j->kind == SIM_JOINT_ROOT ? zero : j->parent_loc, j->kind == SIM_JOINT_ROOT ? zero : j->parent_ori);
		snprintf(fn, sizeof fn, "%s_offset", m->bodies[j->child].name);
		frame(f, fn, cb, j->child_loc, j->kind == SIM_JOINT_ROOT ? zero : j->child_ori);
		fprintf(f, "\t\t\t\t\t</frames>\n\t\t\t\t</%s>\n", kind);
	}
	if (hbe != NULL && hbe->mass_kg > 0) {
		const struct sim_body *h = &m->bodies[m->head_body];
		double loc[3] = {h->com[0] + hbe->com_m[0], h->com[1] + hbe->com_m[1], h->com[2] + hbe->com_m[2]};
		static const double zero[3] = {0, 0, 0};
		body_path(pb, sizeof pb, m, m->head_body);
		fprintf(f, "\t\t\t\t<WeldJoint name=\"hbe_weld\">\n\t\t\t\t\t<socket_parent_frame>%s_hbe_offset"
		           "</socket_parent_frame>\n\t\t\t\t\t<socket_child_frame>hbe_offset</socket_child_frame>\n"
		           "\t\t\t\t\t<frames>\n",
		        h->name);
		char fn[SIM_NAME_LEN + 16];
		snprintf(fn, sizeof fn, "%s_hbe_offset", h->name);
		frame(f, fn, pb, loc, zero);
		frame(f, "hbe_offset", "/bodyset/hbe", zero, zero);
		fputs("\t\t\t\t\t</frames>\n\t\t\t\t</WeldJoint>\n", f);
	}
	fputs("\t\t\t</objects>\n\t\t</JointSet>\n", f);
}

static void constraints(FILE *f, const struct sim_model *m)
{
	fputs("\t\t<ConstraintSet name=\"constraintset\">\n\t\t\t<objects>\n", f);
	for (int i = 1; i < m->nbodies; i++) {
		const struct sim_joint *j = &m->joints[i];
		if (j->kind != SIM_JOINT_GIMBAL)
			continue;
		for (int k = 0; k < 3; k++) {
			int c = j->coord[k];
			if (c < 0 || owns_master(m, i, k))
				continue;
			fprintf(f,
			        "\t\t\t\t<CoordinateCouplerConstraint name=\"%s_%s_con\">\n"
			        "\t\t\t\t\t<isEnforced>true</isEnforced>\n"
			        "\t\t\t\t\t<coupled_coordinates_function><LinearFunction><coefficients>%.17g 0"
			        "</coefficients></LinearFunction></coupled_coordinates_function>\n"
			        "\t\t\t\t\t<independent_coordinate_names>%s</independent_coordinate_names>\n"
			        "\t\t\t\t\t<dependent_coordinate_name>%s_%s</dependent_coordinate_name>\n"
			        "\t\t\t\t\t<scale_factor>1</scale_factor>\n\t\t\t\t</CoordinateCouplerConstraint>\n",
			        j->name, m->coords[c].name, j->ratio[k], m->coords[c].name, j->name, m->coords[c].name);
		}
	}
	fputs("\t\t\t</objects>\n\t\t</ConstraintSet>\n", f);
}

static void muscle(FILE *f, const struct sim_model *m, const struct sim_muscle *mu)
{
	fprintf(f, "\t\t\t\t<Millard2012EquilibriumMuscle name=\"%s\">\n\t\t\t\t\t<appliesForce>true</appliesForce>\n"
	           "\t\t\t\t\t<min_control>0.01</min_control>\n\t\t\t\t\t<max_control>1</max_control>\n"
	           "\t\t\t\t\t<GeometryPath name=\"path\">\n\t\t\t\t\t\t<PathPointSet>\n\t\t\t\t\t\t\t<objects>\n",
	        mu->name);
	for (int p = 0; p < mu->npts; p++) {
		fprintf(f, "\t\t\t\t\t\t\t\t<PathPoint name=\"%s-P%d\">\n\t\t\t\t\t\t\t\t\t<socket_parent_frame>/bodyset/%s"
		           "</socket_parent_frame>\n\t\t\t\t\t\t\t\t\t<location>",
		        mu->name, p + 1, m->bodies[mu->pts[p].body].name);
		vec(f, mu->pts[p].p, 3);
		fputs("</location>\n\t\t\t\t\t\t\t\t</PathPoint>\n", f);
	}
	fprintf(f, "\t\t\t\t\t\t\t</objects>\n\t\t\t\t\t\t</PathPointSet>\n\t\t\t\t\t</GeometryPath>\n"
	           "\t\t\t\t\t<max_isometric_force>%.17g</max_isometric_force>\n"
	           "\t\t\t\t\t<optimal_fiber_length>%.17g</optimal_fiber_length>\n"
	           "\t\t\t\t\t<tendon_slack_length>%.17g</tendon_slack_length>\n"
	           "\t\t\t\t\t<pennation_angle_at_optimal>%.17g</pennation_angle_at_optimal>\n"
	           "\t\t\t\t\t<ignore_tendon_compliance>true</ignore_tendon_compliance>\n"
	           "\t\t\t\t\t<ignore_activation_dynamics>false</ignore_activation_dynamics>\n",
	        mu->mp.fmax, mu->mp.lopt, mu->mp.lts, mu->mp.pennation);
	const char *elem, *prop, *open = NULL;
	size_t off;
	for (int i = 0; sim_osim_curve_prop(i, &elem, &prop, &off) == 0; i++) {
		double v = *(const double *)(const void *)((const char *)&m->curves + off);
		if (open && (!elem || strcmp(open, elem) != 0)) {
			fprintf(f, "\t\t\t\t\t</%s>\n", open);
			open = NULL;
		}
		if (elem && !open) {
			fprintf(f, "\t\t\t\t\t<%s>\n", elem);
			open = elem;
		}
		fprintf(f, "\t\t\t\t\t%s<%s>%.17g</%s>\n", open ? "\t" : "", prop, v, prop);
	}
	if (open)
		fprintf(f, "\t\t\t\t\t</%s>\n", open);
	fputs("\t\t\t\t</Millard2012EquilibriumMuscle>\n", f);
}

static int forces(FILE *f, const struct sim_model *m, double reserve_opt, char *err)
{
	fputs("\t\t<ForceSet name=\"forceset\">\n\t\t\t<objects>\n", f);
	for (int i = 1; i < m->nbodies; i++) {
		const struct sim_joint *j = &m->joints[i];
		double k[3], d[3];
		if (j->kind != SIM_JOINT_GIMBAL)
			continue;
		if (bushing_xyz(j, k, d) != 0)
			return sim_error(err, SIM_EINVAL, "joint %s: an oblique axis; its bushing cannot be written", j->name);
		if (k[0] == 0 && k[1] == 0 && k[2] == 0 && d[0] == 0 && d[1] == 0 && d[2] == 0)
			continue;
		fprintf(f, "\t\t\t\t<BushingForce name=\"%s_bushing\">\n\t\t\t\t\t<socket_frame1>/bodyset/%s</socket_frame1>\n"
		           "\t\t\t\t\t<socket_frame2>/bodyset/%s</socket_frame2>\n\t\t\t\t\t<rotational_stiffness>",
		        j->name, m->bodies[j->parent].name, m->bodies[j->child].name);
		vec(f, k, 3);
		fputs("</rotational_stiffness>\n\t\t\t\t\t<translational_stiffness>0 0 0</translational_stiffness>\n"
		      "\t\t\t\t\t<rotational_damping>",
		      f);
		vec(f, d, 3);
		fputs("</rotational_damping>\n\t\t\t\t\t<translational_damping>0 0 0</translational_damping>\n"
		      "\t\t\t\t</BushingForce>\n",
		      f);
	}
	for (int k = 0; k < m->nmuscles; k++)
		muscle(f, m, &m->muscles[k]);
	for (int c = 0; c < m->ncoords; c++)
		fprintf(f, "\t\t\t\t<CoordinateActuator name=\"reserve_%s\">\n\t\t\t\t\t<appliesForce>true</appliesForce>\n"
		           "\t\t\t\t\t<min_control>-inf</min_control>\n\t\t\t\t\t<max_control>inf</max_control>\n"
		           "\t\t\t\t\t<coordinate>%s</coordinate>\n\t\t\t\t\t<optimal_force>%.17g</optimal_force>\n"
		           "\t\t\t\t</CoordinateActuator>\n",
		        m->coords[c].name, m->coords[c].name, reserve_opt);
	fputs("\t\t\t</objects>\n\t\t</ForceSet>\n", f);
	return 0;
}

static void body(FILE *f, const char *name, double mass, const double com[3], const double I[6])
{
	fprintf(f, "\t\t\t\t<Body name=\"%s\">\n\t\t\t\t\t<mass>%.17g</mass>\n\t\t\t\t\t<mass_center>", name, mass);
	vec(f, com, 3);
	fputs("</mass_center>\n\t\t\t\t\t<inertia>", f);
	vec(f, I, 6);
	fputs("</inertia>\n\t\t\t\t</Body>\n", f);
}

int sim_osim_write(const struct sim_model *m, const struct sim_hbe *hbe, double reserve_opt, char **out, size_t *len,
                   char *err)
{
	char *buf = NULL;
	size_t n = 0;
	FILE *f = open_memstream(&buf, &n);
	if (f == NULL)
		return sim_error(err, SIM_ENOMEM, "osim: out of memory");
	fprintf(f, "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<OpenSimDocument Version=\"40000\">\n"
	           "\t<Model name=\"");
	esc(f, m->name);
	fputs("\">\n\t\t<credits>Written by HTAT (htat-sim, core/osim_write.c)", f);
	if (hbe != NULL && hbe->mass_kg > 0)
		fprintf(f, " with headborne equipment of %.6g kg welded to the skull", hbe->mass_kg);
	fputs(". ", f);
	esc(f, m->attribution);
	fprintf(f, "</credits>\n\t\t<length_units>meters</length_units>\n\t\t<force_units>N</force_units>\n"
	           "\t\t<gravity>");
	vec(f, m->gravity, 3);
	fputs("</gravity>\n\t\t<Ground name=\"ground\" />\n\t\t<BodySet name=\"bodyset\">\n\t\t\t<objects>\n", f);
	for (int i = 0; i < m->nbodies; i++)
		body(f, m->bodies[i].name, m->bodies[i].mass, m->bodies[i].com, m->bodies[i].inertia);
	if (hbe != NULL && hbe->mass_kg > 0) {
		static const double zero[3] = {0, 0, 0};
		body(f, "hbe", hbe->mass_kg, zero, hbe->inertia_kgm2);
	}
	fputs("\t\t\t</objects>\n\t\t</BodySet>\n", f);
	joints(f, m, hbe);
	constraints(f, m);
	int rc = forces(f, m, reserve_opt, err);
	fputs("\t</Model>\n</OpenSimDocument>\n", f);
	if (fclose(f) != 0 && rc == 0)
		rc = sim_error(err, SIM_ENOMEM, "osim: out of memory");
	if (rc != 0) {
		free(buf);
		return rc;
	}
	*out = buf;
	*len = n;
	return 0;
}

int sim_osim_save(const struct sim_model *m, const struct sim_hbe *hbe, double reserve_opt, const char *path,
                  char *err)
{
	char *t;
	size_t n;
	int rc = sim_osim_write(m, hbe, reserve_opt, &t, &n, err);
	if (rc != 0)
		return rc;
	rc = sim_write_atomic(path, t, n, err);
	free(t);
	return rc;
}
