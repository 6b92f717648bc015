/*
 * sim_int.h -- core/'s internal interface: what core's own files share and
 * nothing outside uses.
 *
 * Core-internal: include it only from the files of core/ and from core's unit
 * tests (tests/core/); every other room uses sim.h alone (tests/layout.sh
 * checks this).  It includes sim.h, whose conventions (error codes and the
 * `err` buffer, ownership, SI units, OpenSim frames) hold here too.  The
 * sections follow sim.h's, one per file of core/.
 */
#ifndef HTAT_SIM_INT_H
#define HTAT_SIM_INT_H

#include "sim.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ------------------------------------------------------------------------ */
/* sim_err.c -- error codes and their messages                              */
/* ------------------------------------------------------------------------ */

/* Message for a SIM_E* code (or a negated errno); never NULL, static. */
const char *sim_strerror(int code);
/* Symbolic name ("SIM_EINVAL"); never NULL, static. */
const char *sim_errname(int code);

/* ------------------------------------------------------------------------ */
/* muscle.c -- Millard 2012 curves and the rigid-tendon muscle force        */
/* ------------------------------------------------------------------------ */

void sim_curve_params_default(struct sim_curve_params *p);
/* 0, or SIM_EINVAL naming the first parameter out of its domain. */
int sim_curve_params_validate(const struct sim_curve_params *p, char *err);
/* The parameters the curves were built from. */
const struct sim_curve_params *sim_curves_params(const struct sim_curves *c);
/* As sim_curve_fl(): the passive fibre and the tendon curves. */
double sim_curve_fpe(const struct sim_curves *c, double lnorm, double *dydx);
double sim_curve_fse(const struct sim_curves *c, double ltnorm, double *dydx);

/* Rigid-tendon Millard muscle at path length lmt (m), lengthening velocity
 * vmt (m/s).  The tendon force is linear in the activation a:
 *   force = a * active + passive   (floored at 0),
 * with active = Fmax fL fV cos(phi) and passive = Fmax (fPE + beta v~) cos(phi). */
struct sim_muscle_eval {
	double lm_norm;   /* fibre length / l_opt */
	double vm_norm;   /* fibre velocity / (l_opt vmax), lengthening > 0 */
	double cos_penn;  /* cos of the pennation angle */
	double fl, fv, fpe;
	double active;    /* N along the tendon at a = 1, excluding passive */
	double passive;   /* N along the tendon, passive + damping */
};

void sim_muscle_eval(const struct sim_curves *c, const struct sim_muscle_params *mp,
		     double lmt, double vmt, struct sim_muscle_eval *out);
/* a * e->active + e->passive, floored at 0 as Millard's rigid tendon is. */
double sim_muscle_force(const struct sim_muscle_eval *e, double a);
/* First-order activation dynamics da/dt for excitation u (algorithms.md §3.6). */
double sim_activation_deriv(const struct sim_curve_params *p, double a, double u);
/* Mean activation over dt from a0 under constant excitation u (n RK4 steps,
 * trapezoid rule over them); *dmdu (may be NULL) gets its derivative in u. */
double sim_activation_mean(const struct sim_curve_params *p, double a0, double u, double dt, int n, double *dmdu);

/* ------------------------------------------------------------------------ */
/* model.c -- the project's model format (JSON), loading, checks, kinematics */
/* ------------------------------------------------------------------------ */

int sim_model_find_body(const struct sim_model *m, const char *name);
int sim_model_find_coord(const struct sim_model *m, const char *name);
int sim_model_find_muscle(const struct sim_model *m, const char *name);
double sim_model_total_mass(const struct sim_model *m);
/* osim.c: the i-th curve property the importer reads (elem NULL = the
 * muscle's own), its offset in struct sim_curve_params; -1 past the end. */
int sim_osim_curve_prop(int i, const char **elem, const char **prop, size_t *off);
/* dL/dtheta (m/rad) of muscle k about rotation `axis` (0..2) of gimbal joint
 * j at pose q (NULL = neutral), by central differences of the level angle. */
double sim_model_level_dldtheta(const struct sim_model *m, int k, int j, int axis, const double *q);

/* ------------------------------------------------------------------------ */
/* hbe.c -- headborne equipment and subjects                                */
/* ------------------------------------------------------------------------ */

/* Combine the head body and the HBE into one body: total mass, combined
 * centre of mass, inertia about it by the parallel-axis theorem. */
void sim_hbe_compose(const struct sim_body *head, const struct sim_hbe *h, struct sim_body *out);

/* ------------------------------------------------------------------------ */
/* mbs.cpp -- the Simbody bridge (the only C++ in HTAT)                     */
/* ------------------------------------------------------------------------ */

/* Torso motion: pose of the root joint's child frame (at T1) in ground as
 * q = {rot about z, x, y (body-fixed, rad), x, y, z (m)}, with qd and qdd. */
typedef void (*sim_torso_fn)(double t, double q[6], double qd[6], double qdd[6], void *ud);

/* fn may be NULL (zero pose); fn and ud must outlive b. Call
 * sim_mbs_set_state() afterwards: the queries below read the state last set. */
void sim_mbs_set_torso(struct sim_mbs *b, sim_torso_fn fn, void *ud);
/* Model joint index of cervical joint k (0 = the base, < sim_mbs_njoints()). */
int sim_mbs_joint_index(const struct sim_mbs *b, int k);
/* Generalised forces on each cervical joint's three rotations (same layout
 * as sim_mbs_joint_moment_arms, 3*njoints values) of a force F (N, in
 * ground) applied at point p fixed on model body `body`. */
void sim_mbs_joint_point_force(struct sim_mbs *b, int body, const double p[3], const double F[3], double *g);
/* sim_mbs_reactions() through Simbody's constrained forward dynamics and
 * calcMobilizerReactionForces: about ten times slower; the reference the
 * tests hold sim_mbs_reactions to. */
int sim_mbs_reactions_simbody(struct sim_mbs *b, const double *f, const double *tau, double *in_ground,
			      double *in_child, char *err);

/* ------------------------------------------------------------------------ */
/* strength.c -- maximal isometric neck strength about T1-C7                */
/* ------------------------------------------------------------------------ */

/* Strength fraction of each fatigue level (1, 0.83, 0.67, 0.50). */
extern const double sim_fatigue_strength_fraction[SIM_NFATIGUE];

/* ------------------------------------------------------------------------ */
/* sto.c -- OpenSim storage (.sto/.mot) and marker (.trc) tables            */
/* ------------------------------------------------------------------------ */

/* New empty table of ncols labelled columns and nrows rows (zeroed);
 * labels are copied. NULL on allocation failure. */
struct sim_table *sim_table_new(int ncols, int nrows, const char *const *labels);
/* Column index of a label, or -1. */
int sim_table_col(const struct sim_table *t, const char *label);
/* sim_sto_parse() of a file's contents; errors name the file. */
struct sim_table *sim_sto_read(const char *path, char *err);

/* ------------------------------------------------------------------------ */
/* activity.c -- activities: torso motion and master coordinates over time  */
/* ------------------------------------------------------------------------ */

/* The torso columns of an activity file (sim.h), in order. */
#define SIM_TORSO_NQ 6
extern const char *const sim_torso_columns[SIM_TORSO_NQ];

/* Build an activity from a table for a model: every master coordinate of
 * the model and every torso column must be present (a missing torso column
 * means 0); values in degrees are converted when in_degrees is set; torso
 * translations are multiplied by stature_scale.  Values are interpolated
 * by cubic splines (C2) whose first and second derivatives give velocities
 * and accelerations. */
struct sim_activity *sim_activity_from_table(const struct sim_table *t, const struct sim_model *m,
					     double stature_scale, char *err);
/* Read a file (sim_sto_read) and build it; stature_m > 0 scales the torso
 * translations by stature_m / source_stature_m of the file's header. */
struct sim_activity *sim_activity_load(const char *path, const struct sim_model *m, double stature_m, char *err);
void sim_activity_free(struct sim_activity *a);
/* First and last time of the activity, s. */
double sim_activity_t0(const struct sim_activity *a);
double sim_activity_t1(const struct sim_activity *a);
/* Master coordinates, their rates and accelerations at time t (clamped to
 * [t0, t1]); any output may be NULL. */
void sim_activity_eval(const struct sim_activity *a, double t, double *q, double *qd, double *qdd);
/* The torso's pose, rate and acceleration; signature of sim_torso_fn with
 * ud = the activity, so it can be passed to sim_mbs_set_torso(). */
void sim_activity_torso(double t, double q[6], double qd[6], double qdd[6], void *ud);
/* A 4th-order Butterworth low-pass as two biquads (bilinear transform,
 * pre-warped): sos = {b0 b1 b2 a1 a2} x 2. */
int sim_butter4_design(double fc_hz, double fs_hz, double sos[10], char *err);
/* Zero-phase filtering (forward and backward) with reflection padding of
 * pad samples at each end; y may not alias x. */
int sim_filtfilt(const double sos[10], int pad, const double *x, int n, double *y, char *err);

/* ------------------------------------------------------------------------ */
/* fatigue.c -- the three-compartment muscle fatigue model (docs/design.md §3.3) */
/* ------------------------------------------------------------------------ */

/* Derivatives of M_A and M_F (M_R = 1 - M_A - M_F) for target activation
 * a_t: a = M_A a_t, dM_F = F a - R_e M_F, dM_R = R_e M_F - L_D M_R,
 * dM_A = L_D M_R - F a, R_e = r R at rest, R in work, blended smoothly. */
void sim_fatigue_deriv(const struct sim_fatigue_params *p, double ma, double mf, double a_t, double *dma,
		       double *dmf);
/* Advance (ma, mf) by dt with a_t held constant, accurately (the model is
 * linear for constant a_t: exact or sub-stepped). */
void sim_fatigue_step(const struct sim_fatigue_params *p, double *ma, double *mf, double a_t, double dt);

#ifdef __cplusplus
}
#endif

#endif /* HTAT_SIM_INT_H */
