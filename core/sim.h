/*
 * sim.h -- the public interface of core/, HTAT's simulation library.
 *
 * core/ holds the head-neck model (its file format, the OpenSim importer,
 * subjects, headborne equipment), the Millard muscle curves, the Simbody
 * bridge and the strength computation.  It has no globals, no SQLite and no
 * HTTP; daemon/, api/, bench/ and the fuzz targets use it only through this
 * header.  What only core's own files share is declared in sim_int.h, which
 * nothing outside core/ and tests/core/ includes.
 *
 * Conventions used throughout:
 *   - errors, one shape for all of core: functions that can fail return 0
 *     (or a count, where the comment says so) or a negative SIM_E* code --
 *     never -1 or a bare errno -- and, when `err` is not NULL, write a
 *     one-line message of at most SIM_ERR_LEN bytes that names the offending
 *     field, argument or file (sim_error() does both); a system call's
 *     failure is SIM_EIO (SIM_ENOMEM for allocation) with strerror(errno)
 *     in the message.  Inside core, codes travel as return values (static
 *     helpers return the code and their result through an out parameter);
 *   - constructors (x_new, x_load, x_import, x_parse, x_read) return NULL on
 *     failure and fill `err`; those whose comment says so also leave the
 *     code's magnitude (-code) in errno, set once at the public boundary, so
 *     that a caller can tell the kinds apart.  Their results are freed with
 *     the matching x_free, and x_free(NULL) is a no-op;
 *   - units are SI (m, kg, s, N, N·m, rad) unless a name says otherwise
 *     (_Ncm, _deg); frames are OpenSim's: x anterior, y superior, z right;
 *     a positive rotation about z (pitch) is extension.
 */
#ifndef HTAT_SIM_H
#define HTAT_SIM_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ------------------------------------------------------------------------ */
/* sim_err.c -- error codes and their messages                               */
/* ------------------------------------------------------------------------ */

#define SIM_ERR_LEN 256

/* X(name, value, message): the one list the enum and the tables come from. */
#define SIM_ERRNO_MAP(X)                                                      \
	X(SIM_EINVAL, -1001, "invalid input")                                 \
	X(SIM_ENOMEM, -1002, "out of memory")                                 \
	X(SIM_EIO, -1003, "input/output error")                               \
	X(SIM_EPARSE, -1004, "malformed file")                                \
	X(SIM_ENUMERIC, -1005, "numerical failure")                           \
	X(SIM_ENOTFOUND, -1006, "not found")                                  \
	X(SIM_EUNSUPPORTED, -1007, "unsupported model feature")

enum sim_errcode {
	SIM_OK = 0,
#define SIM__ERR_ENUM(name, value, msg) name = value,
	SIM_ERRNO_MAP(SIM__ERR_ENUM)
#undef SIM__ERR_ENUM
};

/* fileio.c: write len bytes to path atomically (temp file beside it,
 * fsync, rename; mode 0644). 0 or SIM_EIO/SIM_ENOMEM naming the path. */
int sim_write_atomic(const char *path, const void *data, size_t len, char *err);
/* fileio.c: fold a file's bytes into the content hash h (sim_hash64); an
 * unreadable file leaves h. */
unsigned long long sim_hash_file(const char *path, unsigned long long h);
/* Write a formatted message into err (if not NULL) and return code. */
int sim_error(char *err, int code, const char *fmt, ...)
#if defined(__GNUC__)
	__attribute__((format(printf, 3, 4)))
#endif
	;

/* ------------------------------------------------------------------------ */
/* muscle.c -- Millard 2012 curves and the rigid-tendon muscle force          */
/* ------------------------------------------------------------------------ */

/* Curve and muscle-wide parameters, with OpenSim's names in the comments.
 * sim_curve_params_default() fills the defaults of algorithms.md §3 for the
 * damped / rigid-tendon configuration (fL minimum 0, fV end slopes 0). */
struct sim_curve_params {
	double fl_min_len;       /* min_norm_active_fiber_length, 0.4441 */
	double fl_transition;    /* transition_norm_fiber_length, 0.73 */
	double fl_max_len;       /* max_norm_active_fiber_length, 1.8123 */
	double fl_shallow_slope; /* shallow_ascending_slope, 0.8616 */
	double fl_min_value;     /* minimum_value, 0 (rigid/damped) */
	double fv_conc_slope_vmax;  /* concentric_slope_at_vmax, 0 */
	double fv_conc_slope_near;  /* concentric_slope_near_vmax, 0.25 */
	double fv_iso_slope;        /* isometric_slope, 5 */
	double fv_ecc_slope_vmax;   /* eccentric_slope_at_vmax, 0 */
	double fv_ecc_slope_near;   /* eccentric_slope_near_vmax, 0.15 */
	double fv_ecc_multiplier;   /* max_eccentric_velocity_force_multiplier, 1.4 */
	double fv_conc_curviness;   /* concentric_curviness, 0.6 */
	double fv_ecc_curviness;    /* eccentric_curviness, 0.9 */
	double fpe_strain_zero;     /* strain_at_zero_force, 0 */
	double fpe_strain_one;      /* strain_at_one_norm_force, 0.7 */
	double fse_strain_one;      /* tendon strain_at_one_norm_force, 0.049 */
	double vmax;                /* max_contraction_velocity, 10 l_opt/s */
	double fiber_damping;       /* fiber_damping beta, 0.1 */
	double max_pennation;       /* maximum_pennation_angle, acos(0.1) */
	double min_activation;      /* minimum_activation, 0.01 */
	double tau_act;             /* activation_time_constant, 0.010 s */
	double tau_deact;           /* deactivation_time_constant, 0.040 s */
};

/* The four curves built from the parameters (quintic Bezier corner
 * segments, C2, linear extrapolation with the end slopes). Opaque. */
struct sim_curves;

struct sim_curves *sim_curves_new(const struct sim_curve_params *p, char *err);
void sim_curves_free(struct sim_curves *c);

/* Each returns the curve value; if dydx is not NULL the slope goes there. */
double sim_curve_fl(const struct sim_curves *c, double lnorm, double *dydx);
double sim_curve_fv(const struct sim_curves *c, double vnorm, double *dydx);

/* The muscle's own parameters (one muscle-tendon unit). */
struct sim_muscle_params {
	double fmax;      /* max_isometric_force, N */
	double lopt;      /* optimal_fiber_length, m */
	double lts;       /* tendon_slack_length, m */
	double pennation; /* pennation_angle_at_optimal, rad */
};

/* ------------------------------------------------------------------------ */
/* model.c -- the project's model format (JSON), loading, checks, kinematics  */
/* ------------------------------------------------------------------------ */

#define SIM_NAME_LEN 48
#define SIM_MAX_PATH 8     /* path points per muscle */
#define SIM_MAX_COORDS 12  /* master coordinates */

enum sim_joint_kind {
	SIM_JOINT_ROOT = 0, /* ground -> torso, 6 dof, motion prescribed */
	SIM_JOINT_WELD,     /* rigid */
	SIM_JOINT_GIMBAL,   /* three rotations, each driven by a master coordinate */
};

enum sim_group { SIM_GROUP_FLEXOR = 0, SIM_GROUP_EXTENSOR = 1 };

struct sim_body {
	char name[SIM_NAME_LEN];
	double mass;       /* kg */
	double com[3];     /* m, in the body frame */
	double inertia[6]; /* Ixx Iyy Izz Ixy Ixz Iyz about the COM, kg m^2 */
};

/* A joint connects a frame on the parent (location and body-fixed x-y-z
 * orientation in the parent body) to a frame on the child.  A gimbal joint
 * rotates the child frame about axes[0], then the new axes[1], then the new
 * axes[2] (body-fixed sequence; the axes must form a right-handed orthonormal
 * set, e.g. z, x, y for the HYOID model).  Rotation k is
 * ratio[k] * (value of master coordinate coord[k]); coord[k] = -1 locks it at
 * 0.  A linear rotational spring-damper (the model's bushing) acts on each
 * rotation: torque = -stiffness[k] * angle - damping[k] * rate. */
struct sim_joint {
	char name[SIM_NAME_LEN];
	enum sim_joint_kind kind;
	int parent;            /* body index, -1 = ground */
	int child;             /* body index */
	double parent_loc[3], parent_ori[3];
	double child_loc[3], child_ori[3];
	double axes[3][3];     /* gimbal only */
	int coord[3];          /* gimbal only */
	double ratio[3];       /* gimbal only */
	double stiffness[3];   /* N m / rad, gimbal only */
	double damping[3];     /* N m s / rad, gimbal only */
};

struct sim_coord {
	char name[SIM_NAME_LEN];
	double range[2];       /* rad, [min, max] */
};

struct sim_path_point {
	int body;
	double p[3];           /* m, in the body frame */
};

struct sim_muscle {
	char name[SIM_NAME_LEN];
	struct sim_muscle_params mp;
	enum sim_group group;
	int npts;
	struct sim_path_point pts[SIM_MAX_PATH];
};

/* A whole model. Bodies are listed parents first; joints[i] has child body i
 * for every body (so njoints == nbodies), joints[0] is the root. */
struct sim_model {
	char name[SIM_NAME_LEN];
	char *attribution;     /* heap, may be NULL: where the figures come from */
	double gravity[3];     /* m/s^2 in ground */
	int nbodies;
	struct sim_body *bodies;     /* heap */
	struct sim_joint *joints;    /* heap, nbodies entries */
	int ncoords;
	struct sim_coord coords[SIM_MAX_COORDS];
	int nmuscles;
	struct sim_muscle *muscles;  /* heap */
	struct sim_curve_params curves;
	int head_body;         /* the skull: HBE is welded to it, C0-C1 is its origin */
	int base_joint;        /* the T1-C7 joint */
	double stature_m;      /* stature of the person the geometry represents */
	double body_mass_kg;   /* that person's body mass */
};

/* Parse / load / save the JSON form (models/README.md documents it). */
struct sim_model *sim_model_parse(const char *json, size_t len, char *err);
struct sim_model *sim_model_load(const char *path, char *err);
/* JSON text of the model; free with free(). NULL on allocation failure. */
char *sim_model_to_json(const struct sim_model *m);
int sim_model_save(const struct sim_model *m, const char *path, char *err);
/* Deep copy; NULL on allocation failure. */
struct sim_model *sim_model_dup(const struct sim_model *m);
void sim_model_free(struct sim_model *m);
/* Structural and physical checks (indices, masses, inertia triangle
 * inequality, axes, ranges, muscle parameters); names the field. */
int sim_model_validate(const struct sim_model *m, char *err);
/* Pose of every body in ground for master coordinate values q (ncoords
 * values; NULL = all 0) with the root frame at the ground origin and
 * unrotated: R[i] row-major 3x3 (body -> ground), p[i] body origin in
 * ground.  Arrays of nbodies entries owned by the caller.  This is plain C
 * forward kinematics, independent of the Simbody bridge. */
void sim_model_pose(const struct sim_model *m, const double *q, double (*R)[9], double (*p)[3]);
/* Path length of muscle k in a pose from sim_model_pose(). */
double sim_model_path_length(const struct sim_model *m, int k, const double (*R)[9], const double (*p)[3]);

/* ------------------------------------------------------------------------ */
/* osim.c -- importer for the subset of OpenSim 4 .osim that HYOID uses       */
/* ------------------------------------------------------------------------ */

#define SIM_OSIM_MAX_UNSCALE 32

struct sim_osim_options {
	const char *name;      /* model name to record, NULL = the file's */
	int nunscale;
	struct {
		char body[SIM_NAME_LEN]; /* body name, or "cerv*"-style prefix glob */
		double factor;           /* body-local translations are divided by it */
	} unscale[SIM_OSIM_MAX_UNSCALE];
	double vertebra_gyration_m; /* radius of gyration replacing invalid
				       vertebral inertias (0 = keep the file's) */
	double stature_m, body_mass_kg; /* the person the geometry represents */
};

struct sim_model *sim_osim_import(const char *path, const struct sim_osim_options *o, char *err);
/* The same; warn (SIM_ERR_LEN bytes, may be NULL) receives "" or a one-line
 * warning naming the bodies whose inertias were replaced. */
struct sim_model *sim_osim_import_warn(const char *path, const struct sim_osim_options *o, char *warn, char *err);

struct sim_hbe;
/* osim_write.c: the model with the HBE (NULL or mass 0 = none) welded to
 * the skull as an OpenSim 4 model file: bodies, joints (the root a 6-dof
 * CustomJoint with the activity's torso coordinates, gimbals as
 * CustomJoints whose dependent rotations follow their master through
 * CoordinateCouplerConstraints), bushings as BushingForces, muscles as
 * rigid-tendon Millard2012EquilibriumMuscles, and a CoordinateActuator
 * reserve of optimal force reserve_opt (N m) on every master coordinate.
 * sim_osim_import reads it back into the same model (plus the HBE body).
 * *out is heap text (free()), 0 or SIM_EINVAL / SIM_ENOMEM. */
int sim_osim_write(const struct sim_model *m, const struct sim_hbe *hbe, double reserve_opt, char **out, size_t *len,
                   char *err);
int sim_osim_save(const struct sim_model *m, const struct sim_hbe *hbe, double reserve_opt, const char *path,
                  char *err);

/* The documented defaults of an import on the fly (models/README.md): the
 * HYOID reference stature, and the radius of gyration derive.sh uses for the
 * vertebrae. */
#define SIM_OSIM_DEFAULT_STATURE_M 1.755
#define SIM_OSIM_DEFAULT_GYRATION_M 0.015
void sim_osim_options_default(struct sim_osim_options *o);
/* A model file of either kind: FILE.osim (any case) imported with
 * sim_osim_options_default, anything else HTAT's JSON.  warn as above. */
struct sim_model *sim_model_open(const char *path, char *warn, char *err);

/* ------------------------------------------------------------------------ */
/* hbe.c -- headborne equipment and subjects                                  */
/* ------------------------------------------------------------------------ */

/* Headborne equipment: a rigid body welded to the skull. com_m is relative
 * to the head's centre of mass in the skull frame; inertia about its own COM. */
struct sim_hbe {
	double mass_kg;
	double com_m[3];
	double inertia_kgm2[6]; /* Ixx Iyy Izz Ixy Ixz Iyz */
};

#define SIM_HBE_GYRATION_M 0.075 /* radius of gyration of the default inertia */

/* Inertia estimate from mass alone: m k^2 on each axis, k = SIM_HBE_GYRATION_M. */
void sim_hbe_default_inertia(double mass_kg, double inertia[6]);
/* 0 or SIM_EINVAL naming "hbe.mass_kg", "hbe.com_m[1]", "hbe.inertia_kgm2"... */
int sim_hbe_validate(const struct sim_hbe *h, char *err);
/* Magnitude of the HBE's weight moment about C0-C1 (the skull origin) in
 * the neutral upright posture, N cm (scale.c). */
double sim_hbe_weight_moment_Ncm(const struct sim_model *m, const struct sim_hbe *h);

struct sim_hbe_preset {
	char id[SIM_NAME_LEN];
	char label[96];
	char source[512];
	struct sim_hbe hbe;
};

/* Load models/hbe.json; *out is a heap array of *n presets, free() it. */
int sim_hbe_presets_load(const char *path, struct sim_hbe_preset **out, int *n, char *err);
const struct sim_hbe_preset *sim_hbe_preset_find(const struct sim_hbe_preset *p, int n, const char *id);

enum sim_sex { SIM_FEMALE = 0, SIM_MALE = 1 };

/* A subject: how the base model is scaled to one person. */
struct sim_subject {
	char id[SIM_NAME_LEN];  /* "female50" */
	enum sim_sex sex;
	double stature_m, mass_kg;
	double extensor_scale;  /* Fmax multipliers at the 50th percentile */
	double flexor_scale;
};

/* Load models/subjects.json; heap array, free() it. */
int sim_subjects_load(const char *path, struct sim_subject **out, int *n, char *err);
const struct sim_subject *sim_subject_find(const struct sim_subject *s, int n, enum sim_sex sex);
int sim_sex_parse(const char *s, enum sim_sex *out);
const char *sim_sex_name(enum sim_sex s);
/* scale.c -- new model: the base geometrically scaled by stature / base stature
 * (lengths, path points, l_opt, l_ts), masses by mass / base mass
 * (distribution preserved), inertias by mass ratio * length ratio^2.
 * Fmax is left as in the base. */
struct sim_model *sim_subject_scale(const struct sim_model *base, double stature_m, double mass_kg, char *err);
/* Multiply Fmax of the extensor and flexor groups in place (scale.c). */
void sim_model_scale_strength(struct sim_model *m, double extensor, double flexor);

/* ------------------------------------------------------------------------ */
/* mbs.cpp -- the Simbody bridge (the only C++ in HTAT)                       */
/* ------------------------------------------------------------------------ */

struct sim_mbs;

/* Build the multibody system for a model with an optional HBE (NULL = none)
 * welded to the head.  The torso is held at the zero pose until
 * sim_mbs_set_torso() (sim_int.h) is called. */
struct sim_mbs *sim_mbs_new(const struct sim_model *m, const struct sim_hbe *hbe, char *err);
void sim_mbs_free(struct sim_mbs *b);
int sim_mbs_ncoords(const struct sim_mbs *b);
int sim_mbs_nmuscles(const struct sim_mbs *b);
/* Cervical (gimbal) joints, base first: their model joint indices. */
int sim_mbs_njoints(const struct sim_mbs *b);

/* Set time, master coordinates q and their rates u; everything below
 * refers to this state until the next call. */
int sim_mbs_set_state(struct sim_mbs *b, double t, const double *q, const double *u, char *err);
/* Path lengths (m) and lengthening velocities (m/s) of every muscle. */
void sim_mbs_muscle_lengths(struct sim_mbs *b, double *len, double *vel);
/* Moment arms about the master coordinates, R[i*nmuscles + k] = -dL_k/dq_i. */
void sim_mbs_moment_arms(struct sim_mbs *b, double *R);
/* Moment arms about each cervical joint's three rotations (in joint order,
 * axes[0..2]), R[(3*j + a)*nmuscles + k]. */
void sim_mbs_joint_moment_arms(struct sim_mbs *b, double *R);
/* Mass matrix of the master coordinates (ncoords^2, row-major). */
void sim_mbs_mass_matrix(struct sim_mbs *b, double *M);
/* Bias forces h such that M qdd = R f + tau - h: Coriolis, gravity, the
 * torso's prescribed acceleration and the bushings. */
void sim_mbs_bias(struct sim_mbs *b, double *h);
/* Forward dynamics with muscle tensions f (N, may be NULL = 0) and
 * generalised forces tau on the masters (may be NULL): qdd (ncoords). */
int sim_mbs_forward(struct sim_mbs *b, const double *f, const double *tau, double *qdd, char *err);
/* Joint reactions at every cervical joint for tensions f and master forces
 * tau with accelerations from forward dynamics: the force and moment the
 * joint applies to its child at the child-side joint centre, as
 * {Fx,Fy,Fz,Mx,My,Mz}. in_ground and in_child (either may be NULL) get
 * njoints*6 values, expressed in ground and in the child body frame. */
int sim_mbs_reactions(struct sim_mbs *b, const double *f, const double *tau,
		      double *in_ground, double *in_child, char *err);
/* Total mass and centre of mass in ground of all bodies (HBE included). */
void sim_mbs_mass_properties(struct sim_mbs *b, double *mass, double com[3]);
/* A point fixed on model body `body` (or -1 for the HBE centre of mass), in ground. */
void sim_mbs_station(struct sim_mbs *b, int body, const double p[3], double out[3]);

/* ------------------------------------------------------------------------ */
/* strength.c -- maximal isometric neck strength about T1-C7                  */
/* ------------------------------------------------------------------------ */

struct sim_strength_ctx;

struct sim_strength {
	double extension_Nm, flexion_Nm;
	double extensor_scale, flexor_scale;
};

/* Precompute the linear program for a model at the neutral posture. */
struct sim_strength_ctx *sim_strength_new(const struct sim_model *m, char *err);
void sim_strength_free(struct sim_strength_ctx *c);
/* Strengths with Fmax of the groups multiplied by the scales and the
 * available fractions m_a (1 = fresh; M_A = 1 - M_F of the fatigue model). */
int sim_strength_eval(struct sim_strength_ctx *c, double extensor_scale, double flexor_scale,
		      double ma_extensor, double ma_flexor, struct sim_strength *out, char *err);
/* The same with each muscle's own available fraction ma[k] (nmuscles
 * values in [0, 1]): the strength of a neck fatigued muscle by muscle.  A
 * direction whose muscles cannot hold the neutral posture at all (the
 * linear program infeasible with no test force) has strength 0. */
int sim_strength_eval_muscles(struct sim_strength_ctx *c, double extensor_scale, double flexor_scale,
			      const double *ma, struct sim_strength *out, char *err);
/* Find the scales that give the target strengths (relative tolerance tol). */
int sim_strength_fit(struct sim_strength_ctx *c, double target_ext, double target_flex,
		     double ma_extensor, double ma_flexor, double tol,
		     struct sim_strength *out, char *err);

enum sim_direction { SIM_EXTENSION = 0, SIM_FLEXION = 1 };
/* Population target strength (N m) of a sex and direction at a percentile
 * (5..95): mean * (1 + z_p * CV), model-data.md §4. */
double sim_strength_target(enum sim_sex sex, enum sim_direction d, double percentile);

/* Fatigue levels: none, mild, moderate, severe = 100, 83, 67, 50 % of
 * baseline strength; f (initial M_F) per group from a sensitivity analysis. */
#define SIM_NFATIGUE 4
enum sim_fatigue_level { SIM_FATIGUE_NONE = 0, SIM_FATIGUE_MILD, SIM_FATIGUE_MODERATE, SIM_FATIGUE_SEVERE };
/* The level names (setup.c, so that htatd has them without strength.c). */
int sim_fatigue_parse(const char *s, enum sim_fatigue_level *out);
const char *sim_fatigue_name(enum sim_fatigue_level l);

struct sim_fatigue_group_fit {
	double slope, intercept; /* strength fraction = intercept + slope * f */
	double r2;
	double f_regression[SIM_NFATIGUE]; /* the line inverted at each level */
	double f[SIM_NFATIGUE];  /* initial M_F for each level: the inverses
				    refined with both groups fatigued (1e-7) */
};
struct sim_fatigue_table {
	struct sim_fatigue_group_fit extensor, flexor; /* one per sex in the file */
};
/* Sensitivity analysis for a subject's scales: f from 0 to 0.75
 * (extensors) / 0.70 (flexors) in steps of 0.05, linear regression,
 * inverted at the level fractions; the inverses are then refined together
 * on the strength with both groups fatigued (the LP's strength is piecewise
 * linear in f and couples the groups, so the straight line alone is off by
 * up to about 2.5 %). */
int sim_fatigue_table_derive(struct sim_strength_ctx *c, double extensor_scale, double flexor_scale,
			     struct sim_fatigue_table *out, char *err);
/* Load the table of one sex from models/fatigue_levels.json. */
int sim_fatigue_table_load(const char *path, enum sim_sex sex, struct sim_fatigue_table *out, char *err);


/* ------------------------------------------------------------------------ */
/* sto.c -- OpenSim storage (.sto/.mot) and marker (.trc) tables             */
/* ------------------------------------------------------------------------ */

/* A table of numbers with labelled columns; column 0 is time (s). */
struct sim_table {
	int ncols, nrows;
	char **labels;      /* heap, ncols strings */
	double *data;       /* heap, nrows * ncols, row-major */
	int in_degrees;     /* .sto/.mot header inDegrees=yes */
	char *header;       /* heap, may be NULL: the header lines before
			       endheader, without the version/nRows/nColumns/
			       inDegrees lines, newline-separated */
	char name[SIM_NAME_LEN]; /* first header line of a .sto/.mot */
};

void sim_table_free(struct sim_table *t);
static inline double sim_table_get(const struct sim_table *t, int row, int col)
{
	return t->data[(size_t)row * (size_t)t->ncols + (size_t)col];
}

/* Read an OpenSim .sto or .mot file (version 1, "endheader", tab- or
 * space-separated, a "time" column first).  Numbers are returned as
 * written; in_degrees says what the header said.  Errors name the file, the
 * line and the column. */
struct sim_table *sim_sto_parse(const char *text, size_t len, const char *name, char *err);
/* Write t as an OpenSim .sto (version=1, nRows, nColumns, inDegrees, the
 * header lines, endheader, a tab-separated label row, %.10g numbers);
 * atomically (temp file + rename). */
int sim_sto_write(const struct sim_table *t, const char *path, char *err);
/* Read a .trc marker file: columns "time" then "Marker.X", "Marker.Y",
 * "Marker.Z" for every marker, converted to metres (Units mm or m). */
struct sim_table *sim_trc_read(const char *path, char *err);

/* ------------------------------------------------------------------------ */
/* activity.c -- activities: torso motion and master coordinates over time   */
/* ------------------------------------------------------------------------ */

/* The columns of an activity file, after "time" (all in radians and metres):
 *   torso_rz torso_rx torso_ry torso_tx torso_ty torso_tz   -- pose of the
 *       T1 frame in ground, body-fixed z-x-y rotations, translation
 *   then one column per master coordinate of the model, by name
 *       (pitch2 roll2 yaw2 pitch1 roll1 yaw1 for HYOID).
 * Header keys (one "key=value" per line): activity=NAME, source_stature_m=X
 * (the stature the translations belong to), and free-text provenance. */
struct sim_activity;

const char *sim_activity_name(const struct sim_activity *a);
/* The activity drawn in the sagittal plane, for the page's animation:
 * every dt seconds from t0 to t1, the ground x (anterior) and y (superior)
 * of points named "T1" (the T1-C7 joint centre), one per body of the chain
 * from the base joint to the skull by the body's name ("cerv7" -> "C7"),
 * "C0" (the skull's joint centre), "head" (the skull's centre of mass) and,
 * when hbe_com_m is not NULL, "hbe" (head + hbe_com_m in the skull frame).
 * Computed with the model's forward kinematics (sim_model_pose) under the
 * activity's torso pose; torso, skull and head_com are filled too, and
 * "hbe" is placed from them by sim_frames_skull_point. */
struct sim_frames {
	int nframes, npoints;
	double dt;                      /* s */
	char (*names)[SIM_NAME_LEN];    /* npoints */
	double *xy;                     /* nframes x npoints x {x, y}, m */
	double *torso;                  /* nframes x 12: the torso's (T1's) frame in ground: origin, R row-major */
	double *skull;                  /* nframes x 12: the skull's frame in the torso's: origin, R */
	double head_com[3];             /* the skull's centre of mass in the skull frame, m */
};
int sim_activity_frames(const struct sim_model *m, const struct sim_activity *a, const double *hbe_com_m, double dt,
			struct sim_frames **out, char *err);

/* frames.c -- the frames file models/frames/ACTIVITY-SEX.json
 * ("htat-frames/1", models/README.md) that `htat-sim frames` derives and
 * htatd serves; no model or Simbody needed to read it (CORE_CONTRACT). */
struct sim_frames_info {
	char activity[SIM_NAME_LEN];
	enum sim_sex sex;
	char subject[SIM_NAME_LEN];        /* "female50" */
	double stature_m;                  /* the subject's */
	unsigned long long model_version;  /* sim_prepare's version of the files it is derived from */
};
/* Free frames; NULL is a no-op. */
void sim_frames_free(struct sim_frames *f);
/* Ground x, y in frame i of the point head_com + off (skull frame, m):
 * the HBE's centre of mass for off = hbe_com_m. */
void sim_frames_skull_point(const struct sim_frames *f, int i, const double off[3], double xy[2]);
/* "frames_dir/ACTIVITY-SEX.json" into buf (the built-in ones are in
 * models_dir/frames): 0, or -1 if too long. */
int sim_frames_path(const char *frames_dir, const char *activity, enum sim_sex sex, char *buf, size_t len);
/* The model version (sim_prepare's) of a built-in activity's run, from
 * the files' contents alone. */
unsigned long long sim_frames_model_version(const char *models_dir, const char *activity);
/* The file's text (frames without an "hbe" point, 17 significant digits);
 * heap string, free() it; NULL when out of memory. */
char *sim_frames_to_json(const struct sim_frames *f, const struct sim_frames_info *info);
/* Parse or load a frames file, every value checked: 0, or SIM_EPARSE (not
 * JSON), SIM_EINVAL (naming the key), SIM_EIO (unreadable, naming the
 * path), SIM_ENOMEM.  *out is freed with sim_frames_free. */
int sim_frames_parse(const char *text, size_t len, struct sim_frames **out, struct sim_frames_info *info,
		     char *err);
int sim_frames_load(const char *path, struct sim_frames **out, struct sim_frames_info *info, char *err);
/* Derive an activity table ("walk", "run" from a .trc marker table;
 * "prone", "stand" and the comparison variant "prone-flat" without one) as models/activities/README.md describes; source
 * names the input in the header. */
struct sim_table *sim_activity_derive(const char *kind, const struct sim_table *trc, const char *source,
				      const struct sim_model *m, char *err);

/* ------------------------------------------------------------------------ */
/* activity_check.c -- a user's own activity file, checked before it is kept */
/* ------------------------------------------------------------------------ */

#define SIM_ACTIVITY_MAX_BYTES (1u << 20) /* an uploaded activity file: at most 1 MiB */
#define SIM_ACTIVITY_MAX_S 60.0           /* and at most 60 s long */

/* A master coordinate's name and range (rad) as a model file gives it. */
struct sim_coord_range {
	char name[SIM_NAME_LEN];
	double range[2];
};
/* The "coordinates" of a model file (models/hyoid.json) without building
 * the model: 0 and a heap array (free()) of *n, or SIM_EIO / SIM_EINVAL
 * naming the file. */
int sim_model_ranges_load(const char *path, struct sim_coord_range **out, int *n, char *err);

/* What a checked activity file holds. */
struct sim_activity_info {
	int nrows, in_degrees;
	double t0, duration_s;  /* first time, last - first, s */
	int ncolumns;           /* the columns used: time, the torso's six, the masters */
	char columns[1 + 6 + SIM_MAX_COORDS][SIM_NAME_LEN];
};
/* Check an uploaded .sto/.mot (len bytes of text) against the masters'
 * ranges r[nr]: it parses (sim_sto_parse), has every column of
 * models/activities/README.md (time, torso_rz/rx/ry/tx/ty/tz and every
 * master; others are ignored), at least 3 rows, time strictly increasing
 * over at most SIM_ACTIVITY_MAX_S, no NaN or Inf, at most
 * SIM_ACTIVITY_MAX_BYTES, plausible units (an angle above 2 pi in a
 * radians file, a torso_ty beyond 3 m) and every master inside its range
 * (inDegrees=yes honoured for every angle column).  0 with *info and, when
 * out is not NULL, *out: the used columns in that order with angles in
 * radians (sim_table_free).  Else SIM_EPARSE / SIM_EINVAL with err as
 * `line 12, column "time": time 0.31 is not after 0.32`. */
int sim_activity_check(const char *text, size_t len, const struct sim_coord_range *r, int nr, struct sim_table **out,
		       struct sim_activity_info *info, char *err);

/* ------------------------------------------------------------------------ */
/* fatigue.c -- the three-compartment muscle fatigue model (docs/design.md §3.3)  */
/* ------------------------------------------------------------------------ */

/* The fatigue models a setup may name ("fatigue_model"): HTAT Table 1's
 * three-compartment model as published (fitted to endurance at 10-90 %
 * MVC) and the day model (the default: calibrated for hours at low load,
 * models/fatigue_models.json, docs/validation.md). */
enum sim_fatigue_model { SIM_FATIGUE_MODEL_DAY = 0, SIM_FATIGUE_MODEL_TABLE1 = 1 };
#define SIM_NFATIGUE_MODELS 2
/* "3cc-day" / "3cc-table1"; 0 or SIM_EINVAL. */
int sim_fatigue_model_parse(const char *s, enum sim_fatigue_model *out);
const char *sim_fatigue_model_name(enum sim_fatigue_model m);

struct sim_fatigue_params {
	double F;      /* fatigue rate, 1/s */
	double R;      /* recovery rate while working hard, 1/s */
	double r;      /* rest recovery multiplier */
	double LD;     /* resting -> available rate, 1/s (10) */
	double rest_at; /* 3cc-table1: target activation below which the muscle rests */
	/* 3cc-day (model == SIM_FATIGUE_MODEL_DAY); unused by 3cc-table1: */
	int model;     /* enum sim_fatigue_model */
	double floor;  /* drive u = max(0, a_t - floor) / (1 - floor): CMC's control floor, 0 alone */
	double u_half; /* recovery R_e = R (1 + (r - 1) w), w = 1 / (1 + (u / u_half)^p) */
	double p;
	double u_f;    /* fatigue rate F phi(u), phi = (1 + u_f^q) u^q / (u^q + u_f^q): 1 at u = 1 */
	double q;
	double Fs;     /* slow (long-lasting) fatigue: dM_S/dt = Fs M_A u^s - Rs M_S, 1/s */
	double Rs;     /* 1/s */
	double s;      /* the slow pool's exponent: it spares low forces (u^s, s >= 1) */
};

void sim_fatigue_params_default(enum sim_group g, struct sim_fatigue_params *p);
/* Both groups' parameters of a model from models/fatigue_models.json
 * (format "htat-fatigue-models/1"): p[SIM_GROUP_FLEXOR], p[SIM_GROUP_EXTENSOR].
 * 3cc-table1's are checked equal to sim_fatigue_params_default.  0, a
 * negated errno (the file), SIM_EPARSE naming the key. */
int sim_fatigue_models_load(const char *path, enum sim_fatigue_model m, struct sim_fatigue_params p[2], char *err);
/* The fatigue drive of a target activation, the flux being F M_A times it:
 * a_t itself for 3cc-table1; for 3cc-day u phi(u), u the part of a_t above
 * the floor; and the recovery rate R_e at a_t. */
double sim_fatigue_drive(const struct sim_fatigue_params *p, double a_t);
double sim_fatigue_recovery(const struct sim_fatigue_params *p, double a_t);
/* 3cc-day's slow drive u^s (the slow flux is Fs M_A times it); 0 for
 * 3cc-table1, which has no slow pool. */
double sim_fatigue_slow_drive(const struct sim_fatigue_params *p, double a_t);
/* 0, or SIM_EINVAL naming the first parameter out of its domain. */
int sim_fatigue_params_check(const struct sim_fatigue_params *p, char *err);

/* The protocol bench: one muscle from fresh through phases, each a
 * duration and a load: load in (0, 1) is a force held at that fraction of
 * the fresh muscle's strength (a = M_A a_t = load while the muscle can,
 * a_t = load / M_A), load >= 1 is a maximal effort (a_t = 1), 0 is rest.
 * The state is (M_A, M_F, M_S), M_R = 1 - M_A - M_F - M_S; the capacity
 * (the strength fraction a maximal contraction could reach) is
 * 1 - M_F - M_S.  Steps of at most 0.5 s with a_t held over each (the
 * fast pair exactly, sim_fatigue_step; the slow pool exactly). */
struct sim_fatigue_phase {
	double duration_s;
	double load;
};
struct sim_fatigue_sample {
	double t_s, capacity, mf, ms;
};
struct sim_fatigue_bench {
	double failure_s;        /* first time a held load exceeded M_A + M_R, NaN if never */
	double capacity_end, mf_end, ms_end, ma_end;
	double mf_max;           /* largest M_F + M_S over the protocol */
	int nsamples;            /* capacity every sample_s (and at the end) */
	struct sim_fatigue_sample *samples; /* malloc'd, free() */
};
/* The phases (nphases, repeated until duration_s; the state may start
 * from ma0, mf0, ms0 instead of fresh when start is not NULL: {M_A, M_F,
 * M_S}).  sample_s <= 0: no samples.  stop_at_failure: end at the first
 * failure.  0, SIM_EINVAL naming the argument, SIM_ENOMEM. */
int sim_fatigue_bench_run(const struct sim_fatigue_params *p, const struct sim_fatigue_phase *ph, int nphases,
			  double duration_s, const double *start, double sample_s, int stop_at_failure,
			  struct sim_fatigue_bench *out, char *err);
/* The figures of the targets of docs/validation.md on the bench (one
 * muscle, no control floor): loss after 60 min at 5 %; endurance at a
 * sustained 20, 30, 50 % and Table 1's (the same F, R, r); capacity after
 * 15 min of 7 s maximal / 3 s rest; failure time at 8 % and 10 % (NaN:
 * held 8 h); intermittent 10 s on / 5 s off at a mean 10 % (7 h) and 14 %
 * (1 h, 3 h); a sustained stand_load (the head-holding muscles' drive when
 * standing) for 30 min and 4 h and its largest M_F + M_S; the
 * intermittent 14 % for 2 h then rest: the fraction of the loss back
 * after 5 min and the time to 95 % of fresh. */
struct sim_fatigue_day_figs {
	double loss_5pct_60min;
	double endurance_s[3], endurance_table1_s[3];
	double mvc_7_3_15min;
	double failure_8pct_s, endurance_10pct_s;
	double int10_cap_7h, int14_cap_1h, int14_cap_3h;
	double stand_cap_30min, stand_cap_4h, stand_mf_max_4h;
	double task_capacity_end, rest_recovered_5min, rest_to_95_s;
	int held_forever_10pct; /* R / F >= 0.10: Table 1's rates hold 10 % for ever */
};
int sim_fatigue_day_figures(const struct sim_fatigue_params *p, double stand_load, struct sim_fatigue_day_figs *f,
			    char *err);
/* The fit's objective: squared distances to the targets' centres and
 * hinges past their bounds, each scaled by its tolerance. */
double sim_fatigue_day_score(const struct sim_fatigue_day_figs *f);
/* Fit u_half, p, u_f, q, Fs, s of p (3cc-day; F, R, r kept, Rs one hour) to the targets from p
 * as the start (NLopt Sbplx, deterministic).  0, SIM_EINVAL, SIM_ENUMERIC. */
int sim_fatigue_day_fit(struct sim_fatigue_params *p, double stand_load, int max_evals, double *score, char *err);

/* The calibration protocol: work_s at a_t = 1, rest_s at a_t = 0, repeated
 * for duration_s from a fresh muscle. *peaks (free(), may be NULL) gets the
 * peak activation of each contraction; ma_end, mf_end the final state. */
int sim_fatigue_protocol(const struct sim_fatigue_params *p, double work_s, double rest_s, double duration_s,
			 double **peaks, int *npeaks, double *ma_end, double *mf_end, char *err);
/* Read a "time_s,percent_mvc" CSV; heap arrays (free()). SIM_EPARSE names
 * FILE:LINE. */
int sim_fatigue_csv_load(const char *path, double **time_s, double **percent_mvc, int *n, char *err);
/* Fit F, R, r (p in: start, out: fit) to a %MVC series of the protocol by
 * simulated annealing (gsl_siman) and a BOBYQA polish; deterministic for a
 * seed. */
int sim_fatigue_calibrate(const double *time_s, const double *percent_mvc, int n, double work_s, double rest_s,
			  unsigned long seed, struct sim_fatigue_params *p, double *sse, int *nused, char *err);

/* ------------------------------------------------------------------------ */
/* qp.c -- the static-optimisation quadratic program                         */
/* ------------------------------------------------------------------------ */

/* minimise sum_i w_i x_i^2  subject to  A x = b (m rows, A row-major m x n),
 *                                       lb <= x <= ub  (ub may be +-HUGE_VAL)
 * w_i > 0. Dense, for n ~ 100, m <= 12. */
struct sim_qp;

struct sim_qp *sim_qp_new(int n, int m);
void sim_qp_free(struct sim_qp *q);
/* x (not NULL): out = the solution; in = a starting point, used only when
 * the solver holds no multipliers yet (first solve, or after a failure) and
 * only if finite and within the bounds. The multipliers of the previous
 * solve are the warm start. Returns 0; SIM_EINVAL for bad input (x
 * untouched); SIM_ENUMERIC when the constraints cannot be met within the
 * bounds (err gives a proven lower bound of the residual). sim_qp_new
 * takes 1 <= n <= 2^20 and 0 <= m <= 64. */
int sim_qp_solve(struct sim_qp *q, const double *w, const double *A, const double *b, const double *lb,
		 const double *ub, double *x, char *err);
/* Iterations of the last solve (for the benchmark). */
int sim_qp_iterations(const struct sim_qp *q);


/* ------------------------------------------------------------------------ */
/* setup.c -- the setup of one run (docs/design.md §5), parsed and canonical      */
/* ------------------------------------------------------------------------ */

#define SIM_LABEL_LEN 128

/* A mission's segment (setup key "mission": {"segments": [...]}). */
#define SIM_SETUP_MAX_SEGMENTS 100
#define SIM_SETUP_MAX_MISSION_S 86400.0
struct sim_setup_segment {
	char activity[SIM_NAME_LEN];   /* walk, run, prone, stand or "custom:NAME" */
	char activity_version[17];     /* a custom activity's content hash, "" = not given */
	double duration_s;
	int has_hbe;                   /* 0: the setup's HBE */
	char hbe_preset[SIM_NAME_LEN]; /* as sim_setup's, when has_hbe */
	struct sim_hbe hbe;
};

struct sim_setup {
	enum sim_sex sex;
	double stature_m;              /* 0 = the sex's subject (models/subjects.json) */
	double body_mass_kg;           /* 0 = the sex's subject */
	char activity[SIM_NAME_LEN];   /* walk, run, prone, stand, "custom:NAME"; a mission's first segment's */
	char activity_version[17];     /* a custom activity's content hash (16 hex digits), "" = not given; a mission's: its first segment's */
	char hbe_preset[SIM_NAME_LEN]; /* "" for custom mass properties */
	struct sim_hbe hbe;            /* mass 0 = no HBE */
	double strength_percentile;    /* 5..95 */
	enum sim_fatigue_level fatigue;
	enum sim_fatigue_model fatigue_model; /* "fatigue_model", default 3cc-day */
	char label[SIM_LABEL_LEN];
	double min_control;            /* advanced: "cmc": {"min_control": X}, CMC's control floor, 0..0.1 */
	int nsegments;                 /* 0: one cycle of the activity; else a mission */
	struct sim_setup_segment segments[SIM_SETUP_MAX_SEGMENTS];
};

/* The default control floor of CMC (docs/design.md §3.4), and its range. */
#define SIM_MIN_CONTROL_DEFAULT 0.02
#define SIM_MIN_CONTROL_MAX 0.1

/* Names of the built-in activities (NULL-terminated). */
extern const char *const sim_activity_names[];
/* A user's own activity is named "custom:NAME" (NAME: 1 to
 * SIM_CUSTOM_NAME_MAX of [a-z0-9_-]).  The name part of such an id, or
 * NULL when id is not one. */
#define SIM_CUSTOM_PREFIX "custom:"
#define SIM_CUSTOM_NAME_MAX 40
const char *sim_custom_activity_name(const char *id);

/* The defaults of a setup not written out: female, walk, no HBE, strength
 * percentile 50, no fatigue, the default control floor.  Code that builds a
 * setup field by field starts here (a zeroed struct would mean a control
 * floor of 0, another run). */
void sim_setup_defaults(struct sim_setup *s);

/* Parse a setup object. presets resolve "hbe": {"preset": ID}. On error
 * returns SIM_EINVAL (or SIM_EPARSE for malformed JSON), writes the
 * offending field's path ("hbe.mass_kg", "sex", "" for the whole document)
 * into field (SIM_NAME_LEN bytes, may be NULL) and a message into err. */
int sim_setup_parse(const char *json, size_t len, const struct sim_hbe_preset *presets, int npresets,
		    struct sim_setup *out, char *field, char *err);
/* 64-bit FNV-1a of len bytes, continuing from h (start with
 * SIM_HASH64_INIT): content versions of model files and setups. */
#define SIM_HASH64_INIT 0xcbf29ce484222325ULL
unsigned long long sim_hash64(const void *data, size_t len, unsigned long long h);
/* The canonical JSON of a setup (fixed key order, HBE mass properties
 * always written, the preset id kept): equal setups give equal text.
 * free() it; NULL on allocation failure. */
char *sim_setup_to_json(const struct sim_setup *s);

/* ------------------------------------------------------------------------ */
/* population.c -- the ANSUR II fit, the subject range, the sampler          */
/* ------------------------------------------------------------------------ */

/* One sex's bivariate normal of stature and ln(body mass), from
 * models/population.json (htat-sim derive-population). */
struct sim_pop_fit {
	enum sim_sex sex;
	int n;                               /* soldiers the fit is of */
	double stature_mean_m, stature_sd_m;
	double ln_mass_mean, ln_mass_sd;     /* ln of the mass in kg */
	double rho;                          /* correlation of stature and ln(mass) */
};
/* A setup may ask for a stature and body mass within this many SDs. */
#define SIM_POP_RANGE_SD 4.0
/* fits[SIM_FEMALE], fits[SIM_MALE]; 0 or SIM_EIO / SIM_EPARSE / SIM_EINVAL. */
int sim_population_load(const char *path, struct sim_pop_fit fits[2], char *err);
/* mean +- k SD of stature (m) and of ln(mass) (as kg). */
void sim_pop_range(const struct sim_pop_fit *f, double k, double *smin, double *smax, double *mmin, double *mmax);
/* A parsed setup's stature_m and body_mass_kg (when given) within the
 * sex's +-4 SD: 0, or SIM_EINVAL naming the field. */
int sim_setup_check_subject(const struct sim_setup *s, const struct sim_pop_fit fits[2], char *field, char *err);

/* xoshiro256** seeded by splitmix64; uniform [0,1) of 53 bits; a pair of
 * standard normals by Box-Muller.  Defined bit for bit in population.c. */
struct sim_rng {
	uint64_t s[4];
};
void sim_rng_seed(struct sim_rng *r, uint64_t seed);
uint64_t sim_rng_next(struct sim_rng *r);
double sim_rng_uniform(struct sim_rng *r);
void sim_rng_normal2(struct sim_rng *r, double *z1, double *z2);

/* One sampled person. */
struct sim_person {
	double stature_m, body_mass_kg, strength_percentile;
};
#define SIM_SAMPLE_STATURE 1u
#define SIM_SAMPLE_MASS 2u
#define SIM_SAMPLE_STRENGTH 4u
/* n people of seed from fit f: the quantities in what are sampled (see
 * population.c for the method), the others are base's. */
void sim_population_sample(const struct sim_pop_fit *f, uint64_t seed, int n, unsigned what,
			   const struct sim_person *base, struct sim_person *out);
/* "stature_m", "body_mass_kg", "strength_percentile" -> SIM_SAMPLE_*; else SIM_EINVAL. */
int sim_sample_key(const char *k, unsigned *bit);

/* ------------------------------------------------------------------------ */
/* cmc.c -- computed muscle control with fatigue, joint reactions, summary   */
/* ------------------------------------------------------------------------ */

/* How sim_cmc_run integrates.  SIM_CMC_SPLIT (the default): CVODE
 * integrates the skeleton's q and qd only; every muscle's target activation
 * and fatigue states, which the skeleton does not feed back into, are
 * integrated per window on their own (RK4 sub-steps).  SIM_CMC_COUPLED:
 * all of them in one CVODE system (the accuracy tests' reference). */
enum sim_cmc_scheme { SIM_CMC_SPLIT = 0, SIM_CMC_COUPLED = 1 };

struct sim_cmc_opts {
	double window;       /* s, 0.010 */
	double kp, kv;       /* 100 s^-2, 20 s^-1 */
	double reserve_opt;  /* N m: reserve cost (tau / reserve_opt)^2, 0.1 */
	double min_control;  /* lower bound of muscle controls, 0.02 */
	struct sim_fatigue_params fatigue[2]; /* per enum sim_group; default 3cc-table1 (Table 1) */
	double rtol, atol;   /* CVODE tolerances, 1e-4 and 2e-5 (rates: 100 atol) */
	enum sim_cmc_scheme scheme; /* SIM_CMC_SPLIT */
	/* Called after every window with the fraction done; may be NULL. A
	 * non-zero return stops the run (SIM_EINVAL "stopped"). */
	int (*progress)(double fraction, void *ud);
	void *progress_ud;
};

void sim_cmc_opts_default(struct sim_cmc_opts *o);

/* Results at every window boundary (frame 0 is the initial state). */
struct sim_cmc_out {
	int nframes, ncoords, nmuscles, njoints;
	int *joints;              /* njoints: model joint index of each cervical joint, base first */
	double *t;                /* nframes */
	double *q_des, *q;        /* nframes x ncoords, rad */
	double *act;              /* nframes x nmuscles: a = M_A a_t */
	double *force;            /* nframes x nmuscles, N */
	double *ma, *mf;          /* nframes x nmuscles */
	double *reserve;          /* nframes x ncoords, N m */
	double *net;              /* nframes x ncoords: M qdd* + h the controls met, N m */
	double *react_g, *react_c; /* nframes x njoints x {Fx,Fy,Fz,Mx,My,Mz}, N and N m */
	double time_opt, time_integ, time_react; /* wall time spent, s */
	long rhs_evals, qp_iterations;
};

/* Run CMC of the activity on the model (already scaled to the subject and
 * its strength) with the HBE (NULL or mass 0 = none) and the initial
 * fatigued fraction mf0[k] of every muscle (NULL = fresh). */
int sim_cmc_run(const struct sim_model *m, const struct sim_hbe *hbe, const struct sim_activity *a,
		const double *mf0, const struct sim_cmc_opts *o, struct sim_cmc_out **out, char *err);
void sim_cmc_out_free(struct sim_cmc_out *o);

struct sim_summary {
	double duration_s;
	int frames;
	double t1c7_impulse_Ns;    /* time integral of |F| at T1-C7 */
	double t1c7_peak_N, t1c7_mean_N;
	double t1c7_compression_peak_N, t1c7_compression_mean_N; /* along C7's +y */
	double t1c7_shear_peak_N, t1c7_shear_mean_N;             /* in C7's x-z plane */
	double tracking_rms_deg, tracking_max_deg;
	double reserve_peak_Nm, net_moment_peak_Nm;
	double hbe_weight_moment_Ncm; /* not set by sim_cmc_summary: the caller's sim_hbe_weight_moment_Ncm */
	/* effort.c (sim_effort_summary), not sim_cmc_summary: fractions */
	double extension_effort_peak, extension_effort_mean; /* net T1-C7 moment / strength */
	double flexion_effort_peak, flexion_effort_mean;
	double extension_strength_Nm, flexion_strength_Nm;   /* the strength at the run's start M_A */
	double muscle_effort_peak;                           /* max over muscles and frames of a / M_A */
	char muscle_effort_peak_muscle[SIM_NAME_LEN];
	double passive_fraction_peak;                        /* max passive force / Fmax */
	char passive_fraction_peak_muscle[SIM_NAME_LEN];
	/* a mission's (core/mission.h; NaN = never reached): */
	double mission_duration_s, mission_t1c7_impulse_Ns;
	double final_extension_strength_fraction, final_flexion_strength_fraction;
	double time_to_mild_s, time_to_moderate_s, time_to_severe_s;
	double mission_effort_peak, mission_effort_peak_time_s;
};

void sim_cmc_summary(const struct sim_cmc_out *o, struct sim_summary *s);

/* ------------------------------------------------------------------------ */
/* effort.c -- the share of the available strength a run uses                */
/* ------------------------------------------------------------------------ */

/* Fill the effort fields of s from the CMC result o of model m (the run's
 * model, Fmax scaled) with the HBE (NULL = none) under activity a's torso
 * pose: the moment about T1-C7 the load demands (gravity and inertia of
 * everything above it) over the
 * strength (strength.c's LP with the groups' M_A at the run's start) in
 * each direction, peak and mean; the peak of a / M_A and of the passive
 * force / Fmax with their muscles.  0, or SIM_EINVAL / SIM_ENUMERIC /
 * SIM_ENOMEM with err. */
int sim_effort_summary(const struct sim_model *m, const struct sim_hbe *hbe, const struct sim_activity *a,
		       const struct sim_cmc_out *o, struct sim_summary *s, char *err);
/* The peaks over o's frames of the T1-C7 moment the load demands (the
 * definition of sim_effort_summary): extension max(moment, 0) and flexion
 * max(-moment, 0), N m.  0, or SIM_EINVAL / SIM_ENOMEM with err. */
int sim_effort_demand_peaks(const struct sim_model *m, const struct sim_hbe *hbe, const struct sim_activity *a,
			    const struct sim_cmc_out *o, double *extension_Nm, double *flexion_Nm, char *err);
/* An effort: the demand over the strength of that direction (HUGE_VAL
 * when there is none). */
double sim_effort_fraction(double demand_Nm, double strength_Nm);


/* ------------------------------------------------------------------------ */
/* prepare.c -- everything one run needs, from a setup and the models dir    */
/* ------------------------------------------------------------------------ */

struct sim_prepared {
	struct sim_model *model;       /* subject-scaled, Fmax scaled for the percentile */
	struct sim_activity *activity;
	double *mf0;                   /* nmuscles: initial M_F from the fatigue level */
	struct sim_subject subject;    /* zero when a model file is used as it is */
	struct sim_strength strength;  /* fresh strength and the scale factors used */
	double mf_extensor, mf_flexor; /* the level's initial M_F per group */
	struct sim_fatigue_params fatigue[2]; /* the setup's fatigue model, per enum sim_group (floor = min_control) */
	unsigned long long version;    /* content hash of every file used */
	char model_warning[SIM_ERR_LEN]; /* "" or what an .osim model file's import changed */
};

/* Build the run of setup s from the models in models_dir: the subject's
 * model (base model scaled to the ANSUR subject, strength fitted to the
 * percentile exactly), the initial fatigue of the level (the committed
 * table at the 50th percentile, derived for others), the activity scaled to
 * the subject's stature.  model_file (NULL = none) runs that model as it is
 * (no subject or strength scaling; an .osim is imported with
 * sim_osim_options_default, see sim_model_open); activity_file (NULL = the setup's
 * built-in activity) runs the user's kinematics.  SIM_EINVAL names the
 * file that is wrong. */
int sim_prepare(const char *models_dir, const struct sim_setup *s, const char *model_file, const char *activity_file,
		struct sim_prepared *out, char *err);
void sim_prepared_close(struct sim_prepared *p);

#ifdef __cplusplus
}
#endif

#endif /* HTAT_SIM_H */
