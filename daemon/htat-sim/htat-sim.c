/*
 * htat-sim.c -- the command-line tool: one subcommand per job.
 *
 * import-osim, model, strength, derive-subjects, fatigue-table here; run,
 * derive-activity, frames, fatigue-protocol and calibrate-fatigue in their
 * cmd_*.c files (the table in main()).  Each subcommand parses its own
 * options, calls core/ through sim.h and prints JSON on stdout.  Bad
 * arguments print one line naming the argument and exit 2; a failure of the
 * computation or of a file exits 1.  This file never writes the database
 * and holds no state beyond one invocation.
 */
#include "sim.h"
#include "hs.h"

#include <errno.h>
#include <getopt.h>
#include <jansson.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>




static void model_path(char *buf, size_t len, const char *file)
{
	snprintf(buf, len, "%s/%s", hs_models_dir(), file);
}

/* ---- the subject's model ------------------------------------------------ */

/* Everything a subcommand needs about one sex: the scaled model (Fmax of the
 * base, strength scales not applied) and the subject's 50th scales. */
struct subject_ctx {
	struct sim_model *base;
	struct sim_model *model;
	struct sim_subject subj;
};

static void subject_ctx_close(struct subject_ctx *s)
{
	sim_model_free(s->base);
	sim_model_free(s->model);
}

static int subject_ctx_init(struct subject_ctx *s, enum sim_sex sex, const char *model_file, char *err)
{
	char p[1024];
	memset(s, 0, sizeof *s);
	if (model_file == NULL)
		model_path(p, sizeof p, "hyoid.json");
	s->base = model_file ? sim_model_open(model_file, NULL, err) : sim_model_load(p, err);
	if (s->base == NULL) {
		hs_osim_flags(err);
		return -1;
	}
	struct sim_subject *all = NULL;
	int n = 0;
	model_path(p, sizeof p, "subjects.json");
	if (sim_subjects_load(p, &all, &n, err) != 0)
		return -1;
	const struct sim_subject *f = sim_subject_find(all, n, sex);
	if (f == NULL) {
		free(all);
		sim_error(err, SIM_ENOTFOUND, "%s: no %s subject", p, sim_sex_name(sex));
		return -1;
	}
	s->subj = *f;
	free(all);
	s->model = sim_subject_scale(s->base, s->subj.stature_m, s->subj.mass_kg, err);
	return s->model ? 0 : -1;
}

/* ---- import-osim --------------------------------------------------------- */

static int cmd_import_osim(int argc, char **argv)
{
	static const struct option opts[] = {{"output", required_argument, 0, 'o'},
					     {"name", required_argument, 0, 'n'},
					     {"unscale", required_argument, 0, 'u'},
					     {"vertebra-gyration", required_argument, 0, 'g'},
					     {"stature", required_argument, 0, 's'},
					     {"body-mass", required_argument, 0, 'm'},
					     {"help", no_argument, 0, 'h'},
					     {0, 0, 0, 0}};
	struct sim_osim_options o;
	sim_osim_options_default(&o);
	const char *out = NULL;
	int c;
	optind = 1;
	while ((c = getopt_long(argc, argv, "o:n:u:g:s:m:h", opts, NULL)) != -1) {
		switch (c) {
		case 'o':
			out = optarg;
			break;
		case 'n':
			o.name = optarg;
			break;
		case 'u': {
			/* BODY[,BODY...]=FACTOR */
			char *eq = strrchr(optarg, '=');
			double f;
			if (eq == NULL || hs_parse_double(eq + 1, &f) != 0 || !(f > 0))
				return hs_usage("import-osim", "--unscale: expected BODY[,BODY...]=FACTOR > 0, got '%s'",
						   optarg);
			*eq = '\0';
			for (char *save = NULL, *t = strtok_r(optarg, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
				if (o.nunscale >= SIM_OSIM_MAX_UNSCALE || strlen(t) >= SIM_NAME_LEN)
					return hs_usage("import-osim", "--unscale: too many bodies or name too long");
				strcpy(o.unscale[o.nunscale].body, t);
				o.unscale[o.nunscale].factor = f;
				o.nunscale++;
			}
			break;
		}
		case 'g':
			if (hs_parse_double(optarg, &o.vertebra_gyration_m) != 0 || !(o.vertebra_gyration_m > 0))
				return hs_usage("import-osim", "--vertebra-gyration: expected metres > 0, got '%s'", optarg);
			break;
		case 's':
			if (hs_parse_double(optarg, &o.stature_m) != 0 || !(o.stature_m > 0.5 && o.stature_m < 2.5))
				return hs_usage("import-osim", "--stature: expected metres in (0.5, 2.5), got '%s'", optarg);
			break;
		case 'm':
			if (hs_parse_double(optarg, &o.body_mass_kg) != 0 || !(o.body_mass_kg > 0))
				return hs_usage("import-osim", "--body-mass: expected kg > 0, got '%s'", optarg);
			break;
		case 'h':
			fputs("usage: htat-sim import-osim FILE.osim [-o OUT.json] [--name NAME]\n"
			       "         [--unscale BODY[,BODY...]=FACTOR]... [--vertebra-gyration M]\n"
			       "         [--stature M] [--body-mass KG]\n"
			       "Read an OpenSim 4 neck model (the subset the HYOID model uses) and write\n"
			       "HTAT's model JSON (models/README.md). --unscale divides the translations\n"
			       "of the named bodies ('cerv*' globs a prefix) by FACTOR; invalid vertebral\n"
			       "inertias are replaced by m*k^2 with k = --vertebra-gyration (default 0.015 m,\n"
			       "with a warning on stderr); --stature (default 1.755 m, the HYOID reference)\n"
			       "and --body-mass record the person the geometry represents (default body\n"
			       "mass: the model's total mass).  run, model and strength take an .osim as\n"
			       "--model directly, imported with these defaults.\n",
			      stdout);
			return 0;
		default:
			return hs_usage("import-osim", "unknown option '%s'", argv[optind - 1]);
		}
	}
	if (optind != argc - 1)
		return hs_usage("import-osim", "expected one FILE.osim");
	char err[SIM_ERR_LEN], warn[SIM_ERR_LEN];
	struct sim_model *m = sim_osim_import_warn(argv[optind], &o, warn, err);
	if (m == NULL)
		return hs_fail("import-osim", hs_osim_flags(err));
	if (warn[0])
		fprintf(stderr, "htat-sim import-osim: warning: %s\n", warn);
	int rc = 0;
	if (out) {
		if (sim_model_save(m, out, err) != 0)
			rc = hs_fail("import-osim", err);
	} else {
		char *s = sim_model_to_json(m);
		if (s == NULL)
			rc = hs_fail("import-osim", "out of memory");
		else
			fputs(s, stdout), fputc('\n', stdout);
		free(s);
	}
	sim_model_free(m);
	return rc;
}

/* ---- shared options ------------------------------------------------------ */

struct common_opts {
	int have_sex;
	enum sim_sex sex;
	double percentile;
	enum sim_fatigue_level fatigue;
	const char *model;   /* --model FILE overrides models/hyoid.json */
	const char *preset;  /* --hbe */
	int have_hbe_mass;
	struct sim_hbe hbe;
	int have_inertia;
	const char *output;
	const char *osim;    /* model --osim OUT.osim */
};

/* Handle one of the common options; returns 1 if consumed, 0 if not ours,
 * or HS_EXIT_USAGE + 100 on a bad value (after printing). */
static int common_opt(const char *cmd, int c, struct common_opts *o)
{
	switch (c) {
	case 'S':
		if (sim_sex_parse(optarg, &o->sex) != 0) {
			hs_usage(cmd, "--sex: expected female or male, got '%s'", optarg);
			return 102;
		}
		o->have_sex = 1;
		return 1;
	case 'P':
		if (hs_parse_double(optarg, &o->percentile) != 0 || o->percentile < 5 || o->percentile > 95) {
			hs_usage(cmd, "--percentile: expected a number from 5 to 95, got '%s'", optarg);
			return 102;
		}
		return 1;
	case 'F':
		if (sim_fatigue_parse(optarg, &o->fatigue) != 0) {
			hs_usage(cmd, "--fatigue: expected none, mild, moderate or severe, got '%s'", optarg);
			return 102;
		}
		return 1;
	case 'M':
		o->model = optarg;
		return 1;
	case 'H':
		o->preset = optarg;
		return 1;
	case 'W':
		if (hs_parse_double(optarg, &o->hbe.mass_kg) != 0) {
			hs_usage(cmd, "--hbe-mass: expected kg, got '%s'", optarg);
			return 102;
		}
		o->have_hbe_mass = 1;
		return 1;
	case 'C':
		if (hs_parse_list(optarg, o->hbe.com_m, 3) != 0) {
			hs_usage(cmd, "--hbe-com: expected X,Y,Z in metres, got '%s'", optarg);
			return 102;
		}
		return 1;
	case 'I': {
		double v[6] = {0};
		if (hs_parse_list(optarg, v, 6) == 0) {
			memcpy(o->hbe.inertia_kgm2, v, sizeof v);
		} else if (hs_parse_list(optarg, v, 3) == 0) {
			memcpy(o->hbe.inertia_kgm2, v, 3 * sizeof *v);
			o->hbe.inertia_kgm2[3] = o->hbe.inertia_kgm2[4] = o->hbe.inertia_kgm2[5] = 0;
		} else {
			hs_usage(cmd, "--hbe-inertia: expected IXX,IYY,IZZ[,IXY,IXZ,IYZ] in kg m^2, got '%s'", optarg);
			return 102;
		}
		o->have_inertia = 1;
		return 1;
	}
	case 'o':
		o->output = optarg;
		return 1;
	case 'X':
		o->osim = optarg;
		return 1;
	default:
		return 0;
	}
}

#define COMMON_LONG_OPTS                                                                                       \
	{"sex", required_argument, 0, 'S'}, {"percentile", required_argument, 0, 'P'},                          \
		{"fatigue", required_argument, 0, 'F'}, {"model", required_argument, 0, 'M'},                   \
		{"hbe", required_argument, 0, 'H'}, {"hbe-mass", required_argument, 0, 'W'},                    \
		{"hbe-com", required_argument, 0, 'C'}, {"hbe-inertia", required_argument, 0, 'I'},             \
		{"output", required_argument, 0, 'o'}, {"help", no_argument, 0, 'h'},                          \
		{"osim", required_argument, 0, 'X'},                                                           \
	{                                                                                                      \
		0, 0, 0, 0                                                                                     \
	}

/* Parse argv into o; returns -1 to go on, else the exit code. */
static int parse_common(const char *cmd, int argc, char **argv, struct common_opts *o, const char *help)
{
	static const struct option opts[] = {COMMON_LONG_OPTS};
	memset(o, 0, sizeof *o);
	o->percentile = 50;
	int c;
	optind = 1;
	opterr = 0;
	while ((c = getopt_long(argc, argv, "o:h", opts, NULL)) != -1) {
		if (c == 'h') {
			fputs(help, stdout);
			return 0;
		}
		if (c == '?' || c == ':')
			return hs_usage(cmd, "unknown option or missing value '%s'", argv[optind - 1]);
		int r = common_opt(cmd, c, o);
		if (r == 102)
			return HS_EXIT_USAGE;
		if (r == 0)
			return hs_usage(cmd, "option '%s' is not for this command", argv[optind - 1]);
	}
	if (optind != argc)
		return hs_usage(cmd, "unexpected argument '%s'", argv[optind]);
	return -1;
}

/* Resolve the HBE options into h (mass 0 if none given). */
static int resolve_hbe(const char *cmd, struct common_opts *o, struct sim_hbe *h, char *label, size_t llen)
{
	char err[SIM_ERR_LEN], p[1024];
	memset(h, 0, sizeof *h);
	snprintf(label, llen, "none");
	if (o->preset && o->have_hbe_mass)
		return hs_usage(cmd, "--hbe and --hbe-mass: give a preset or custom mass properties, not both");
	if (o->preset) {
		struct sim_hbe_preset *ps = NULL;
		int n = 0;
		model_path(p, sizeof p, "hbe.json");
		if (sim_hbe_presets_load(p, &ps, &n, err) != 0)
			return hs_fail(cmd, err);
		const struct sim_hbe_preset *f = sim_hbe_preset_find(ps, n, o->preset);
		if (f == NULL) {
			free(ps);
			return hs_usage(cmd, "--hbe: unknown preset '%s'", o->preset);
		}
		*h = f->hbe;
		snprintf(label, llen, "%s", f->id);
		free(ps);
		return -1;
	}
	if (o->have_hbe_mass) {
		*h = o->hbe;
		if (!o->have_inertia)
			sim_hbe_default_inertia(h->mass_kg, h->inertia_kgm2);
		if (sim_hbe_validate(h, err) != 0) {
			/* "hbe.mass_kg: ..." as the flag the user wrote, "--hbe-mass: ..." */
			size_t fl = strcspn(err, ":");
			char f[SIM_NAME_LEN];
			snprintf(f, sizeof f, "%.*s", (int)(fl < sizeof f ? fl : sizeof f - 1), err);
			const char *flag = hs_field_flag(f);
			return flag ? hs_usage(cmd, "%s%s", flag, err + fl) : hs_usage(cmd, "%s", err);
		}
		snprintf(label, llen, "custom");
	} else if (o->have_inertia) {
		return hs_usage(cmd, "--hbe-inertia needs --hbe-mass");
	}
	return -1;
}

static json_t *vec3(const double v[3])
{
	return json_pack("[fff]", v[0], v[1], v[2]);
}

/* ---- model --------------------------------------------------------------- */

/* htat-sim model --osim: the run's model, built by sim_prepare as `htat-sim
 * run` builds it, written as an OpenSim 4 file (and -o as HTAT's JSON). */
static int model_osim(const struct common_opts *o, const struct sim_hbe *h)
{
	struct sim_setup st;
	char err[SIM_ERR_LEN];
	sim_setup_defaults(&st);
	st.sex = o->sex;
	snprintf(st.activity, sizeof st.activity, "prone");
	st.hbe = *h;
	st.strength_percentile = o->percentile;
	st.fatigue = SIM_FATIGUE_NONE;
	struct sim_prepared pp;
	struct sim_cmc_opts co;
	sim_cmc_opts_default(&co);
	if (sim_prepare(hs_models_dir(), &st, o->model, NULL, &pp, err) != 0)
		return hs_fail("model", hs_osim_flags(err));
	int rc = sim_osim_save(pp.model, h, co.reserve_opt, o->osim, err) != 0 ? hs_fail("model", err) : 0;
	if (rc == 0 && o->output && sim_model_save(pp.model, o->output, err) != 0)
		rc = hs_fail("model", err);
	if (rc == 0 && pp.model_warning[0])
		fprintf(stderr, "htat-sim model: warning: %s\n", pp.model_warning);
	sim_prepared_close(&pp);
	return rc;
}

/* Each muscle's name, group, Fmax and moment arm about T1-C7 flexion at
 * neutral, or NULL (out of memory). */
static json_t *model_muscles(const struct sim_model *m, struct sim_mbs *b)
{
	int nj = sim_mbs_njoints(b), nm = m->nmuscles;
	double *R = calloc((size_t)(3 * nj * nm), sizeof *R);
	if (R == NULL)
		return NULL;
	sim_mbs_joint_moment_arms(b, R);
	int pa = 0; /* the base joint's rotation about z: flexion is its negative */
	double zsign = 1;
	for (int a = 0; a < 3; a++)
		if (fabs(fabs(m->joints[m->base_joint].axes[a][2]) - 1) < 1e-9)
			pa = a, zsign = m->joints[m->base_joint].axes[a][2];
	json_t *mus = json_array();
	for (int k = 0; k < nm; k++) {
		double r_flex = -zsign * R[pa * nm + k];
		json_array_append_new(mus, json_pack("{s:s, s:s, s:f, s:f}", "name", m->muscles[k].name, "group",
						     m->muscles[k].group == SIM_GROUP_FLEXOR ? "flexor" : "extensor",
						     "fmax_N", m->muscles[k].mp.fmax, "moment_arm_t1c7_flexion_m",
						     r_flex));
	}
	free(R);
	return mus;
}

/* The subject's bodies, mass properties, head and HBE as JSON. */
static json_t *model_json(const struct subject_ctx *s, enum sim_sex sex, struct sim_mbs *b, const struct sim_hbe *h,
			  const char *label)
{
	const struct sim_model *m = s->model;
	json_t *root = json_object();
	json_object_set_new(root, "subject", json_string(s->subj.id));
	json_object_set_new(root, "sex", json_string(sim_sex_name(sex)));
	json_object_set_new(root, "stature_m", json_real(m->stature_m));
	json_object_set_new(root, "body_mass_kg", json_real(m->body_mass_kg));
	json_object_set_new(root, "model", json_string(m->name));
	json_t *bodies = json_array();
	for (int i = 0; i < m->nbodies; i++)
		json_array_append_new(bodies, json_pack("{s:s, s:f}", "name", m->bodies[i].name, "mass_kg",
							m->bodies[i].mass));
	json_object_set_new(root, "bodies", bodies);
	double mass, com[3], zero[3] = {0, 0, 0}, hg[3], eg[3];
	const double usaarl_threshold_Ncm = 134.0; /* the USAARL performance threshold (docs/method.md, Sources) */
	sim_mbs_mass_properties(b, &mass, com);
	json_object_set_new(root, "total_mass_kg", json_real(mass));
	json_object_set_new(root, "center_of_mass_m", vec3(com));
	const struct sim_body *head = &m->bodies[m->head_body];
	sim_mbs_station(b, m->head_body, head->com, hg);
	json_object_set_new(root, "head", json_pack("{s:s, s:f, s:o, s:o}", "body", head->name, "mass_kg", head->mass,
						   "com_m", vec3(head->com), "com_ground_m", vec3(hg)));
	sim_mbs_station(b, -1, h->mass_kg > 0 ? zero : h->com_m, eg);
	json_object_set_new(root, "hbe",
			    json_pack("{s:s, s:f, s:o, s:o, s:[ffffff], s:o, s:f}", "preset", label, "mass_kg",
				      h->mass_kg, "com_m", vec3(h->com_m), "com_ground_m", vec3(eg), "inertia_kgm2",
				      h->inertia_kgm2[0], h->inertia_kgm2[1], h->inertia_kgm2[2], h->inertia_kgm2[3],
				      h->inertia_kgm2[4], h->inertia_kgm2[5], "weight_moment_Ncm",
				      json_real(sim_hbe_weight_moment_Ncm(m, h)), "weight_moment_threshold_Ncm",
				      usaarl_threshold_Ncm));
	return root;
}

static int cmd_model(int argc, char **argv)
{
	static const char help[] =
		"usage: htat-sim model --sex female|male [--hbe PRESET | --hbe-mass KG\n"
		"         [--hbe-com X,Y,Z] [--hbe-inertia IXX,IYY,IZZ[,IXY,IXZ,IYZ]]] [--model FILE]\n"
		"Print the subject's model as JSON: body masses, the head's and the HBE's\n"
		"centre of mass (in the skull frame, and in ground at the neutral posture),\n"
		"the HBE's weight moment about C0-C1, and each muscle's name, group, Fmax\n"
		"(with the subject's 50th-percentile strength scaling) and moment arm about\n"
		"T1-C7 flexion at neutral (m; positive for flexors).\n"
		"--osim OUT.osim writes instead the model a run of this setup uses (the\n"
		"subject, Fmax for --percentile, the HBE welded to the skull, the coupling,\n"
		"bushings and reserves) as an OpenSim 4 model file; with --model FILE the file\n"
		"as it is (--sex then optional); -o OUT.json writes the same model (without\n"
		"the HBE) in HTAT's format beside it.\n";
	struct common_opts o;
	int rc = parse_common("model", argc, argv, &o, help);
	if (rc >= 0)
		return rc;
	if (!o.have_sex && !(o.osim && o.model))
		return hs_usage("model", "--sex is required");
	struct sim_hbe h;
	char label[SIM_NAME_LEN], err[SIM_ERR_LEN];
	if ((rc = resolve_hbe("model", &o, &h, label, sizeof label)) >= 0)
		return rc;
	if (o.osim)
		return model_osim(&o, &h);
	struct subject_ctx s;
	if (subject_ctx_init(&s, o.sex, o.model, err) != 0) {
		subject_ctx_close(&s);
		return hs_fail("model", err);
	}
	struct sim_model *m = s.model;
	sim_model_scale_strength(m, s.subj.extensor_scale, s.subj.flexor_scale);
	struct sim_mbs *b = sim_mbs_new(m, h.mass_kg > 0 ? &h : NULL, err);
	if (b == NULL) {
		subject_ctx_close(&s);
		return hs_fail("model", err);
	}
	json_t *mus = model_muscles(m, b);
	if (mus == NULL) {
		sim_mbs_free(b);
		subject_ctx_close(&s);
		return hs_fail("model", "out of memory");
	}
	json_t *root = model_json(&s, o.sex, b, &h, label);
	json_object_set_new(root, "muscles", mus);
	sim_mbs_free(b);
	subject_ctx_close(&s);
	return hs_print_json(root);
}

/* ---- strength ------------------------------------------------------------ */

/* Scales that give the percentile's targets on the subject's model. */
static int fit_percentile(struct sim_strength_ctx *c, enum sim_sex sex, double pct, struct sim_strength *out,
			  char *err)
{
	return sim_strength_fit(c, sim_strength_target(sex, SIM_EXTENSION, pct),
				sim_strength_target(sex, SIM_FLEXION, pct), 1, 1, 1e-9, out, err);
}

static int cmd_strength(int argc, char **argv)
{
	static const char help[] =
		"usage: htat-sim strength --sex female|male [--percentile P] [--fatigue LEVEL] [--model FILE]\n"
		"Maximal isometric extension and flexion strength about T1-C7 at the neutral\n"
		"posture (N m), with the flexor and extensor Fmax scale factors that make the\n"
		"model match the population target at percentile P (5..95, default 50), and\n"
		"with the fatigue level's initial fatigued fraction M_F per group\n"
		"(none, mild, moderate, severe; default none).\n";
	struct common_opts o;
	int rc = parse_common("strength", argc, argv, &o, help);
	if (rc >= 0)
		return rc;
	if (!o.have_sex)
		return hs_usage("strength", "--sex is required");
	if (o.preset || o.have_hbe_mass || o.have_inertia)
		return hs_usage("strength", "--hbe options do not apply: strength is the subject's own");
	if (o.osim)
		return hs_usage("strength", "--osim is for the model command");
	char err[SIM_ERR_LEN], p[1024];
	struct subject_ctx s;
	if (subject_ctx_init(&s, o.sex, o.model, err) != 0) {
		subject_ctx_close(&s);
		return hs_fail("strength", err);
	}
	struct sim_strength_ctx *c = sim_strength_new(s.model, err);
	struct sim_strength fresh, st;
	struct sim_fatigue_table ft;
	rc = 0;
	if (c == NULL || fit_percentile(c, o.sex, o.percentile, &fresh, err) != 0) {
		rc = hs_fail("strength", err);
		goto out;
	}
	st = fresh;
	double fe = 0, ff = 0;
	if (o.fatigue != SIM_FATIGUE_NONE) {
		/* The committed table is the 50th percentile's; any other
		 * percentile derives its own the same way (a few ms). */
		model_path(p, sizeof p, "fatigue_levels.json");
		if (o.percentile == 50 ? sim_fatigue_table_load(p, o.sex, &ft, err) != 0
				       : sim_fatigue_table_derive(c, fresh.extensor_scale, fresh.flexor_scale, &ft, err) != 0) {
			rc = hs_fail("strength", err);
			goto out;
		}
		fe = ft.extensor.f[o.fatigue];
		ff = ft.flexor.f[o.fatigue];
		if (sim_strength_eval(c, fresh.extensor_scale, fresh.flexor_scale, 1 - fe, 1 - ff, &st, err) != 0) {
			rc = hs_fail("strength", err);
			goto out;
		}
	}
	json_t *root = json_pack(
		"{s:s, s:s, s:f, s:s, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f, s:f}", "subject", s.subj.id, "sex",
		sim_sex_name(o.sex), "percentile", o.percentile, "fatigue", sim_fatigue_name(o.fatigue), "extension_Nm",
		st.extension_Nm, "flexion_Nm", st.flexion_Nm, "extensor_scale", st.extensor_scale, "flexor_scale",
		st.flexor_scale, "target_extension_Nm", sim_strength_target(o.sex, SIM_EXTENSION, o.percentile),
		"target_flexion_Nm", sim_strength_target(o.sex, SIM_FLEXION, o.percentile), "fresh_extension_Nm",
		fresh.extension_Nm, "fresh_flexion_Nm", fresh.flexion_Nm, "extensor_initial_MF", fe,
		"flexor_initial_MF", ff);
	rc = hs_print_json(root);
out:
	sim_strength_free(c);
	subject_ctx_close(&s);
	return rc;
}

/* ---- derive-subjects and fatigue-table ----------------------------------- */

/* ANSUR II 50th-percentile subjects (model-data.md §3). */
static const struct {
	const char *id;
	enum sim_sex sex;
	double stature_m, mass_kg;
	const char *source;
} ansur[] = {
	{"female50", SIM_FEMALE, 1.6285, 67.8,
	 "ANSUR II (Gordon et al. 2014) female means: stature 1628.5 mm, body mass 67.8 kg (n = 1986)"},
	{"male50", SIM_MALE, 1.755, 85.5,
	 "ANSUR II male: stature 1755 mm (P50); body mass 85.5 kg is the recalled published mean, "
	 "marked unverified in model-data.md §3"},
};

static int cmd_derive_subjects(int argc, char **argv)
{
	static const char help[] =
		"usage: htat-sim derive-subjects [--model FILE] [-o models/subjects.json]\n"
		"Scale the base model to the ANSUR II 50th-percentile female and male and fit\n"
		"their extensor and flexor Fmax scale factors to the 50th-percentile strength\n"
		"targets (female 21/15 N m, male 52/20 N m extension/flexion) to 1e-9.\n";
	struct common_opts o;
	int rc = parse_common("derive-subjects", argc, argv, &o, help);
	if (rc >= 0)
		return rc;
	char err[SIM_ERR_LEN], p[1024];
	if (o.model == NULL)
		model_path(p, sizeof p, "hyoid.json");
	struct sim_model *base = sim_model_load(o.model ? o.model : p, err);
	if (base == NULL)
		return hs_fail("derive-subjects", err);
	json_t *arr = json_array();
	for (size_t i = 0; i < sizeof ansur / sizeof ansur[0]; i++) {
		struct sim_model *m = sim_subject_scale(base, ansur[i].stature_m, ansur[i].mass_kg, err);
		struct sim_strength_ctx *c = m ? sim_strength_new(m, err) : NULL;
		struct sim_strength raw, fit;
		if (c == NULL || sim_strength_eval(c, 1, 1, 1, 1, &raw, err) != 0 ||
		    fit_percentile(c, ansur[i].sex, 50, &fit, err) != 0) {
			sim_strength_free(c);
			sim_model_free(m);
			sim_model_free(base);
			json_decref(arr);
			return hs_fail("derive-subjects", err);
		}
		json_array_append_new(
			arr, json_pack("{s:s, s:s, s:f, s:f, s:f, s:f, s:f, s:f, s:s}", "id", ansur[i].id, "sex",
				       sim_sex_name(ansur[i].sex), "stature_m", ansur[i].stature_m, "mass_kg",
				       ansur[i].mass_kg, "extensor_scale", fit.extensor_scale, "flexor_scale",
				       fit.flexor_scale, "unscaled_extension_Nm", raw.extension_Nm,
				       "unscaled_flexion_Nm", raw.flexion_Nm, "source", ansur[i].source));
		sim_strength_free(c);
		sim_model_free(m);
	}
	json_t *root = json_pack("{s:s, s:s, s:s, s:o}", "format", "htat-subjects/1", "base_model", base->name,
				 "method",
				 "Uniform geometric scaling by stature / reference stature, mass scaling by body mass / "
				 "reference body mass (distribution preserved); extensor and flexor Fmax scale factors "
				 "fitted so that the maximal isometric strength about T1-C7 (htat-sim strength) equals "
				 "the 50th-percentile targets. Regenerate with: htat-sim derive-subjects -o "
				 "models/subjects.json",
				 "subjects", arr);
	sim_model_free(base);
	return hs_output_json("derive-subjects", root, o.output);
}

static json_t *group_json(const struct sim_fatigue_group_fit *g)
{
	json_t *f = json_object(), *fr = json_object();
	for (int l = 0; l < SIM_NFATIGUE; l++) {
		json_object_set_new(f, sim_fatigue_name((enum sim_fatigue_level)l), json_real(g->f[l]));
		json_object_set_new(fr, sim_fatigue_name((enum sim_fatigue_level)l), json_real(g->f_regression[l]));
	}
	return json_pack("{s:f, s:f, s:f, s:o, s:o}", "slope", g->slope, "intercept", g->intercept, "r2", g->r2,
			 "f_regression", fr, "f", f);
}

static int cmd_fatigue_table(int argc, char **argv)
{
	static const char help[] =
		"usage: htat-sim fatigue-table [--model FILE] [-o models/fatigue_levels.json]\n"
		"Sensitivity analysis of each subject's 50th-percentile strength to the initial\n"
		"fatigued fraction M_F of each group (extensors 0..0.75, flexors 0..0.70, steps\n"
		"of 0.05), a linear regression, and its inversion at 83, 67 and 50 % of\n"
		"baseline strength (mild, moderate, severe).\n";
	struct common_opts o;
	int rc = parse_common("fatigue-table", argc, argv, &o, help);
	if (rc >= 0)
		return rc;
	char err[SIM_ERR_LEN];
	json_t *root = json_pack("{s:s, s:s, s:{s:f, s:f, s:f, s:f}}", "format", "htat-fatigue-levels/1", "method",
				 "Initial M_F per muscle group of the 50th-percentile subjects from a sensitivity "
				 "analysis of the strength about T1-C7 (M_A = 1 - M_F caps the group's activation), "
				 "linear regression, inverted at the level's strength fraction (f_regression) and "
				 "refined on the strength itself (f). Other percentiles derive theirs the same way "
				 "at run time. Regenerate with: htat-sim fatigue-table -o "
				 "models/fatigue_levels.json",
				 "strength_fraction", "none", 1.0, "mild", 0.83, "moderate", 0.67, "severe", 0.5);
	for (int sx = 0; sx < 2; sx++) {
		struct subject_ctx s;
		if (subject_ctx_init(&s, (enum sim_sex)sx, o.model, err) != 0) {
			subject_ctx_close(&s);
			json_decref(root);
			return hs_fail("fatigue-table", err);
		}
		struct sim_strength_ctx *c = sim_strength_new(s.model, err);
		struct sim_fatigue_table t;
		if (c == NULL || sim_fatigue_table_derive(c, s.subj.extensor_scale, s.subj.flexor_scale, &t, err) != 0) {
			sim_strength_free(c);
			subject_ctx_close(&s);
			json_decref(root);
			return hs_fail("fatigue-table", err);
		}
		json_object_set_new(root, sim_sex_name((enum sim_sex)sx),
				    json_pack("{s:o, s:o}", "extensor", group_json(&t.extensor), "flexor",
					      group_json(&t.flexor)));
		sim_strength_free(c);
		subject_ctx_close(&s);
	}
	return hs_output_json("fatigue-table", root, o.output);
}

/* ---- main ---------------------------------------------------------------- */

static const struct {
	const char *name;
	int (*fn)(int, char **);
	const char *what;
} commands[] = {
	{"run", hs_cmd_run, "run one simulation: CMC with fatigue, joint reactions, summary"},
	{"import-osim", cmd_import_osim, "convert an OpenSim neck model to HTAT's model JSON"},
	{"model", cmd_model, "print a subject's model: masses, centres of mass, muscles"},
	{"strength", cmd_strength, "neck strength about T1-C7 for a sex, percentile and fatigue level"},
	{"derive-subjects", cmd_derive_subjects, "regenerate models/subjects.json"},
	{"fatigue-table", cmd_fatigue_table, "regenerate models/fatigue_levels.json"},
	{"derive-population", hs_cmd_derive_population, "regenerate models/population.json (ANSUR II fit)"},
	{"sample-population", hs_cmd_sample_population, "the people a population's seed draws, as CSV"},
	{"derive-activity", hs_cmd_derive_activity, "derive models/activities/ from marker data (walk, run, prone, stand)"},
	{"frames", hs_cmd_frames, "derive models/frames/: the activities drawn for htatd's animation"},
	{"fatigue-protocol", hs_cmd_fatigue_protocol, "the fatigue calibration protocol (7 s work, 3 s rest)"},
	{"calibrate-fatigue", hs_cmd_calibrate_fatigue, "fit F, R, r to a measured %MVC series"},
	{"fatigue-bench", hs_cmd_fatigue_bench, "the fatigue model alone: one muscle through a protocol"},
	{"calibrate-day", hs_cmd_calibrate_day, "fit 3cc-day's constants; prints models/fatigue_models.json"},
};

static void main_help(FILE *f)
{
	fprintf(f,
		"usage: htat-sim COMMAND [OPTIONS]   (htat-sim COMMAND --help for each)\n"
		"HTAT's simulation tool. Models are read from $HTAT_MODELS (now %s).\n\n",
		hs_models_dir());
	for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
		fprintf(f, "  %-16s %s\n", commands[i].name, commands[i].what);
}

int main(int argc, char **argv)
{
	if (argc < 2) {
		fprintf(stderr, "htat-sim: expected a command (see 'htat-sim --help' for usage)\n");
		return HS_EXIT_USAGE;
	}
	if (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "help") == 0) {
		main_help(stdout);
		return 0;
	}
	for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
		if (strcmp(argv[1], commands[i].name) == 0)
			return commands[i].fn(argc - 1, argv + 1);
	fprintf(stderr, "htat-sim: unknown command '%s' (see 'htat-sim --help')\n", argv[1]);
	return HS_EXIT_USAGE;
}
