/*
 * mission.h -- missions: a sequence of activities over hours, with the
 * three-compartment fatigue state of every muscle carried from cycle to
 * cycle and from segment to segment (docs/design.md §3.2), advanced by a
 * multi-rate scheme (core/mission.c).
 *
 * Needs CMC (Simbody, SUNDIALS): not part of core's contract.
 */
#ifndef HTAT_MISSION_H
#define HTAT_MISSION_H

#include "sim.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SIM_MISSION_MAX_SEGMENTS 100
#define SIM_MISSION_MAX_S 86400.0 /* 24 h in all */

/* Fatigue thresholds of the timeline: the weaker direction's strength as a
 * fraction of fresh (docs/design.md §3.3's levels mild, moderate, severe). */
#define SIM_MISSION_NLEVELS 3
extern const double sim_mission_level_fraction[SIM_MISSION_NLEVELS]; /* 0.83, 0.67, 0.50 */

/* One segment as the mission runs it: its activity (one cycle of it is
 * what CMC simulates), its HBE (NULL or mass 0 = none) and duration. */
struct sim_mission_segment {
	const struct sim_activity *activity;
	const struct sim_hbe *hbe;
	double duration_s;
};

struct sim_mission_opts {
	struct sim_cmc_opts cmc;  /* CMC of each cycle (its progress hook is not used) */
	double dmf_max;           /* largest change of any muscle's M_F per macro step, 0.02 */
	double err_max;           /* the step controller's target: predictor - corrector in M_F, 0.001 */
	double step_max_s;        /* longest macro step, 120 s */
	int every_cycle;          /* 1: the reference -- CMC of every cycle, carrying its state */
	/* Called after every macro step with the fraction of mission time done;
	 * a non-zero return stops the mission (SIM_EINVAL "stopped"). */
	int (*progress)(double fraction, void *ud);
	void *progress_ud;
};

void sim_mission_opts_default(struct sim_mission_opts *o);

/* One row per macro step: the state at time_s and the CMC cycle simulated
 * there, the step lasting until the next row (step_s; 0 in the last row,
 * which is the state at the end of the mission). */
struct sim_mission_row {
	double time_s;
	int segment;                       /* index into the segments */
	double step_s;                     /* duration this row's cycle stands for */
	double extension_strength_fraction, flexion_strength_fraction; /* of fresh */
	double extension_strength_Nm, flexion_strength_Nm;
	double extension_effort_peak, flexion_effort_peak; /* demand peak / current strength (effort.c) */
	double t1c7_impulse_per_cycle_Ns, t1c7_impulse_per_min_Ns, t1c7_peak_N, t1c7_mean_N;
	double cycle_s;                    /* the cycle's duration */
	double extension_demand_peak_Nm, flexion_demand_peak_Nm; /* the load's T1-C7 moment (effort.c) */
	double cumulative_t1c7_impulse_Ns; /* from 0 to time_s */
	double mf_extensor_max, mf_flexor_max; /* the most fatigued muscle of each group */
};

struct sim_mission_result {
	int nrows, nmuscles;
	struct sim_mission_row *rows;  /* heap */
	double *ma, *mf;               /* nmuscles: the final state */
	double fresh_extension_Nm, fresh_flexion_Nm;
	double duration_s;
	double t1c7_impulse_Ns;        /* cumulative over the mission */
	double final_extension_strength_fraction, final_flexion_strength_fraction;
	double time_to_level_s[SIM_MISSION_NLEVELS]; /* NAN: never reached */
	double effort_peak, effort_peak_time_s;      /* the larger direction's peak effort and when */
	long cmc_cycles;               /* CMC cycles simulated */
	struct sim_cmc_out *last_cycle; /* the last cycle (at the end state), owned */
	struct sim_summary last_summary; /* its summary (hbe_weight_moment_Ncm not set) */
};

/* Run the mission on the model (scaled to the subject and its strength)
 * from the initial fatigued fraction mf0[k] of every muscle (NULL = fresh).
 * 0, SIM_EINVAL (bad segments, naming them; "stopped"), SIM_ENOMEM, or
 * CMC's and strength's errors with the time of the failure. */
int sim_mission_run(const struct sim_model *m, const struct sim_mission_segment *segs, int nsegs, const double *mf0,
		    const struct sim_mission_opts *o, struct sim_mission_result **out, char *err);
void sim_mission_result_free(struct sim_mission_result *r);

/* A setup's mission made runnable: each segment's activity loaded from
 * models_dir/activities/NAME.sto, or for "custom:NAME" (an uploaded
 * activity) from custom_dir/NAME.sto, where htatd writes it into the run
 * directory (scaled to the model's stature, as sim_prepare does), and its
 * HBE (the segment's, or the setup's). */
struct sim_mission_plan {
	int nsegs;
	struct sim_mission_segment segs[SIM_SETUP_MAX_SEGMENTS];
	struct sim_activity *acts[SIM_SETUP_MAX_SEGMENTS]; /* owned, one per segment */
	unsigned long long version; /* the prepared run's version with these activity files folded in */
};
/* 0, or SIM_EINVAL with field (SIM_NAME_LEN, may be NULL) naming
 * mission.segments[i].activity when its file cannot be loaded (or is
 * custom and custom_dir is NULL), or mission.segments[i].activity_version
 * when the file's content hash is not the segment's version; free with
 * sim_mission_plan_close. */
int sim_mission_plan_open(const char *models_dir, const char *custom_dir, const struct sim_setup *s,
			  const struct sim_prepared *pp, struct sim_mission_plan *out, char *field, char *err);
void sim_mission_plan_close(struct sim_mission_plan *p);
/* The mission's metrics of r into sum (the fields after hbe_weight_moment_Ncm). */
void sim_mission_summary(const struct sim_mission_result *r, struct sim_summary *sum);

/* The macro step of one muscle: advance (ma, mf) over dt with the cycle's
 * mean activation abar (a = M_A a_t) and mean recovery rate rebar held
 * constant, exactly (closed form), for fatigue rate F and L_D. */
void sim_mission_advance(double F, double LD, double abar, double rebar, double dt, double *ma, double *mf);

#ifdef __cplusplus
}
#endif

#endif
