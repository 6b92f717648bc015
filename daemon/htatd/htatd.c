/*
 * htatd.c -- the HTAT daemon's main(): the command line over the config
 * file over the defaults, the start-up (tokens, TLS files, the state
 * directory and its lock, models, database and its recovery, the
 * executor, signals, the HTTP server), the one-shot --backup and
 * --restore (htd_backup.c), and
 * the clean stop after the event loop (htd_loop.c) has ended (docs/design.md
 * §2).  The daemon's one state object, struct htd_state, lives here and
 * is passed to everything explicitly.  Nothing here claims or runs
 * simulations, or knows which executor runs them (ex.h).
 */
#include <errno.h>
#include <getopt.h>
#include <inttypes.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include "api.h"
#include "ex.h"
#include "htd.h"
#include "q.h"

#define EXIT_USAGE 2

static void usage(FILE *f)
{
	fprintf(f, "usage: htatd [--state-dir DIR] [--listen ADDR:PORT] [--workers N] [--config FILE]\n"
	           "             [--port-file FILE] [--token-file FILE] [--log-level LEVEL]\n"
	           "             [--models-dir DIR] [--static-dir DIR] [--sim PATH]\n"
	           "             [--tokens-file FILE] [--tls-cert FILE --tls-key FILE] [--allow-plain-http]\n"
	           "       htatd --backup FILE|DIR [--state-dir DIR]\n"
	           "       htatd --restore FILE [--state-dir DIR]\n"
	           "\n"
	           "The HTAT daemon: a queue of neck-loading simulations on SQLite, worker\n"
	           "processes, and the HTTP/JSON API and web page.\n"
	           "\n"
	           "  --state-dir DIR    database (htatd.db) and run directories (default ./var)\n"
	           "  --listen ADDR:PORT numeric address and port (default 127.0.0.1:8080; port 0 = any free)\n"
	           "  --workers N        runs at once (default: the number of CPUs)\n"
	           "  --config FILE      key = value settings (see systemd/htatd.conf.example)\n"
	           "  --port-file FILE   write the bound port there once listening\n"
	           "  --token-file FILE  one bearer token (an admin named \"default\") required on\n"
	           "                     every request but /healthz\n"
	           "  --tokens-file FILE tokens with roles: lines \"name read|submit|admin SHA256\n"
	           "                     [max_queued=N] [rate=R] [burst=B] [max_priority=P]\"; re-read\n"
	           "                     on SIGHUP.\n"
	           "                     A token (either file) is mandatory when ADDR is not loopback\n"
	           "  --tls-cert FILE    PEM certificate: serve HTTPS only (with --tls-key)\n"
	           "  --tls-key FILE     its PEM private key (relative: in $CREDENTIALS_DIRECTORY)\n"
	           "  --allow-plain-http let a non-loopback ADDR serve plain HTTP without TLS\n"
	           "  --backup FILE|DIR  copy the state directory's database (while htatd serves it)\n"
	           "  --restore FILE     check FILE and make it the state directory's database\n"
	           "                     (refused while an htatd runs on it)\n"
	           "  --log-level LEVEL  error, warn, info (default) or debug\n"
	           "  --models-dir DIR   models (default: the built-in path)\n"
	           "  --static-dir DIR   the web page's files\n"
	           "  --sim PATH         the htat-sim executable (default: beside htatd)\n");
}

static int write_port_file(const char *path, int port)
{
	char tmp[PATH_MAX + 8];
	snprintf(tmp, sizeof tmp, "%s.tmp", path);
	FILE *f = fopen(tmp, "w");
	if (!f)
		return -errno;
	fprintf(f, "%d\n", port);
	if (fclose(f) != 0 || rename(tmp, path) != 0)
		return -errno;
	return 0;
}

/* The one-shot command of the command line: --backup or --restore. */
struct oneshot {
	const char *backup, *restore;
};

/* Apply the command line (argv) over st->cfg; 0, or an exit status. */
/* The options that set a config key (htd_config_set judges the value;
 * its message then names the option as the user wrote it). */
static const struct {
	const char *flag, *key;
} flag_keys[] = {
	{"state-dir", "state_dir"},   {"listen", "listen"},       {"workers", "workers"},
	{"token-file", "token_file"}, {"log-level", "log_level"}, {"models-dir", "models_dir"},
	{"static-dir", "static_dir"}, {"sim", "sim_path"},        {"tokens-file", "tokens_file"},
	{"tls-cert", "tls_cert_file"}, {"tls-key", "tls_key_file"},
};
#define N_FLAG_KEYS ((int)(sizeof flag_keys / sizeof flag_keys[0]))

/* The config file(s) of --config, before the other options so that the
 * command line wins. */
static int load_configs(struct htd_state *st, int argc, char **argv)
{
	char err[BASE_ERR_LEN];
	for (int i = 1; i < argc; i++) {
		const char *v = NULL;
		if (strcmp(argv[i], "--config") == 0 && i + 1 < argc)
			v = argv[i + 1];
		else if (strncmp(argv[i], "--config=", 9) == 0)
			v = argv[i] + 9;
		if (v && htd_config_load(&st->cfg, v, err) != 0) {
			fprintf(stderr, "htatd: %s\n", err);
			return EXIT_USAGE;
		}
	}
	return 0;
}

/* --FLAG VALUE of flag_keys[i]. */
static int set_flag(struct htd_state *st, int i, const char *v)
{
	char err[BASE_ERR_LEN];
	if (htd_config_set(&st->cfg, flag_keys[i].key, v, err) == 0)
		return 0;
	size_t kl = strlen(flag_keys[i].key);
	const char *rest = strncmp(err, flag_keys[i].key, kl) == 0 ? err + kl : NULL;
	if (rest)
		fprintf(stderr, "htatd: --%s%s\n", flag_keys[i].flag, rest);
	else
		fprintf(stderr, "htatd: --%s: %s\n", flag_keys[i].flag, err);
	return EXIT_USAGE;
}

static int parse_args(struct htd_state *st, int argc, char **argv, struct oneshot *one)
{
	enum { O_KEY = 1000, O_CONFIG = 1100, O_PORTFILE, O_PLAIN, O_BACKUP, O_RESTORE };
	struct option opts[N_FLAG_KEYS + 8];
	for (int i = 0; i < N_FLAG_KEYS; i++)
		opts[i] = (struct option){flag_keys[i].flag, required_argument, NULL, O_KEY + i};
	const struct option more[] = {
		{"config", required_argument, NULL, O_CONFIG},   {"port-file", required_argument, NULL, O_PORTFILE},
		{"allow-plain-http", no_argument, NULL, O_PLAIN}, {"backup", required_argument, NULL, O_BACKUP},
		{"restore", required_argument, NULL, O_RESTORE},  {"help", no_argument, NULL, 'h'},
		{"version", no_argument, NULL, 'V'},              {NULL, 0, NULL, 0},
	};
	memcpy(opts + N_FLAG_KEYS, more, sizeof more);
	int c, rc = load_configs(st, argc, argv);
	opterr = 0;
	while (rc == 0 && (c = getopt_long(argc, argv, "hV", opts, NULL)) != -1) {
		if (c >= O_KEY && c < O_KEY + N_FLAG_KEYS) {
			rc = set_flag(st, c - O_KEY, optarg);
		} else if (c == O_PORTFILE) {
			snprintf(st->cfg.port_file, sizeof st->cfg.port_file, "%s", optarg);
		} else if (c == O_PLAIN) {
			st->cfg.allow_plain_http = 1;
		} else if (c == O_BACKUP) {
			one->backup = optarg;
		} else if (c == O_RESTORE) {
			one->restore = optarg;
		} else if (c == 'h') {
			usage(stdout);
			exit(0);
		} else if (c == 'V') {
			printf("htatd %s\n", HTD_VERSION);
			exit(0);
		} else if (c != O_CONFIG) {
			fprintf(stderr, "htatd: unknown or incomplete option '%s' (see htatd --help)\n",
				argv[optind - 1]);
			rc = EXIT_USAGE;
		}
	}
	if (rc == 0 && optind < argc) {
		fprintf(stderr, "htatd: unexpected argument '%s' (see htatd --help)\n", argv[optind]);
		rc = EXIT_USAGE;
	}
	if (rc == 0 && one->backup && one->restore) {
		fprintf(stderr, "htatd: --backup and --restore: one at a time\n");
		rc = EXIT_USAGE;
	}
	return rc;
}

/* A TLS file of the config: relative names are in $CREDENTIALS_DIRECTORY
 * (systemd's LoadCredential=) when it is set.  The PEM text (free()), or
 * NULL with err naming the key. */
static char *read_pem(const char *key, const char *name, char *err)
{
	const char *cred = getenv("CREDENTIALS_DIRECTORY");
	char path[2 * PATH_MAX];
	if (name[0] != '/' && cred && *cred)
		snprintf(path, sizeof path, "%s/%s", cred, name);
	else
		snprintf(path, sizeof path, "%s", name);
	FILE *f = fopen(path, "r");
	if (!f) {
		snprintf(err, BASE_ERR_LEN, "%s: %s: %s", key, path, strerror(errno));
		return NULL;
	}
	size_t cap = 1 << 20, n;
	char *buf = base_xmalloc(cap + 1);
	n = fread(buf, 1, cap, f);
	int big = !feof(f);
	fclose(f);
	buf[n] = '\0';
	if (big || n == 0 || !strstr(buf, "-----BEGIN ")) {
		snprintf(err, BASE_ERR_LEN, "%s: %s: not a PEM file of at most 1 MiB", key, path);
		explicit_bzero(buf, n);
		free(buf);
		return NULL;
	}
	return buf;
}

/* The tokens (st->auth) and the TLS files (st->tls_cert, st->tls_key),
 * and whether the listen address may be served with them: 0, or an exit
 * status. */
static int open_security(struct htd_state *st)
{
	char err[BASE_ERR_LEN] = "";
	if (st->cfg.token_file[0] && !(st->token = htd_read_token(st->cfg.token_file, err))) {
		base_log_error("%s", err);
		return EXIT_USAGE;
	}
	struct api_quota qd = {st->cfg.max_queued, st->cfg.rate_limit, st->cfg.rate_burst, st->cfg.max_priority};
	if (!(st->auth = api_auth_load(st->cfg.tokens_file, st->token, &qd, err))) {
		base_log_error("%s", err);
		return EXIT_USAGE;
	}
	if (!st->cfg.tls_cert_file[0] != !st->cfg.tls_key_file[0]) {
		base_log_error("%s: needed with %s (HTTPS needs both)", st->cfg.tls_cert_file[0] ? "tls_key_file" :
				      "tls_cert_file", st->cfg.tls_cert_file[0] ? "tls_cert_file" : "tls_key_file");
		return EXIT_USAGE;
	}
	if (st->cfg.tls_cert_file[0] && (!(st->tls_cert = read_pem("tls_cert_file", st->cfg.tls_cert_file, err)) ||
					 !(st->tls_key = read_pem("tls_key_file", st->cfg.tls_key_file, err)))) {
		base_log_error("%s", err);
		return EXIT_USAGE;
	}
	/* a key of another certificate: named here, not "cannot listen ...: File exists" */
	if (st->tls_cert && api_tls_check(st->tls_cert, st->tls_key, err) != 0) {
		base_log_error("%s", err);
		return EXIT_USAGE;
	}
	if (htd_addr_is_loopback(st->cfg.listen_addr))
		return 0;
	if (api_auth_count(st->auth) == 0) {
		base_log_error("refusing to listen on %s without a token: give --token-file or --tokens-file (or "
			      "token_file / tokens_file in the config)",
			      st->cfg.listen_addr);
		return EXIT_USAGE;
	}
	if (!st->tls_cert && !st->cfg.allow_plain_http) {
		base_log_error("refusing to listen on %s over plain HTTP: tokens would cross the network in clear "
			      "text; give tls_cert_file and tls_key_file, or allow_plain_http = yes",
			      st->cfg.listen_addr);
		return EXIT_USAGE;
	}
	if (!st->tls_cert)
		base_log_warn("listening on %s over plain HTTP (allow_plain_http = yes): tokens and data cross the "
			     "network in clear text",
			     st->cfg.listen_addr);
	return 0;
}

/* The token, the state directory, the models and the database (recovered
 * from an earlier htatd's end): 0, or an exit status. */
static int open_state(struct htd_state *st)
{
	char err[BASE_ERR_LEN] = "";
	int rc = open_security(st);
	if (rc)
		return rc;
	if (access(st->cfg.sim_path, X_OK) != 0) {
		base_log_error("the simulator %s is not executable: %s (set --sim or sim_path)", st->cfg.sim_path,
			      strerror(errno));
		return 1;
	}
	snprintf(st->runs_dir, sizeof st->runs_dir, "%s/runs", st->cfg.state_dir);
	snprintf(st->db_path, sizeof st->db_path, "%s/htatd.db", st->cfg.state_dir);
	if (base_mkdir_p(st->cfg.state_dir, 0750) != 0 || base_mkdir_p(st->runs_dir, 0750) != 0) {
		base_log_error("state directory %s: %s", st->cfg.state_dir, strerror(errno));
		return 1;
	}
	if (htd_lock_state(st->cfg.state_dir, &st->lock_fd) != 0)
		return 1;
	if (!(st->models = htd_models_load(st->cfg.models_dir, err))) {
		base_log_error("models: %s", err);
		return 1;
	}
	int code = 0;
	if (!(st->q = q_open(st->db_path, &code, err))) {
		base_log_error("database %s: %s", st->db_path, err);
		return 1;
	}
	int requeued = 0, failed = 0;
	if (q_recover(st->q, base_now_ms(), &requeued, &failed, err) != 0) {
		base_log_error("database %s: recovery: %s", st->db_path, err);
		return 1;
	}
	if (requeued || failed)
		base_log_info("runs left running by an earlier htatd: %d queued again, %d failed (attempts used up)",
			     requeued, failed);
	return 0;
}

/* The executor of the config, and the runs an earlier htatd left with it:
 * 0, or an exit status. */
static int start_executor(struct htd_state *st)
{
	struct ex_config xc;
	char err[BASE_ERR_LEN] = "", line[PATH_MAX + 128];
	htd_config_executor(&st->cfg, &xc);
	if (!(st->ex = ex_new(&xc, err))) {
		base_log_error("executor %s: %s", xc.kind, err);
		return 1;
	}
	ex_describe(st->ex, st->runs_dir, line, sizeof line);
	base_log_info("%s", line);
	if (!ex_detached(st->ex)) {
		/* no run of ours is alive now: leftover run directories are stale */
		base_remove_dir(st->runs_dir);
		base_mkdir_p(st->runs_dir, 0750);
	}
	htd_reattach(st);
	htd_envelope_recover(st);
	return 0;
}

/* Signals through the signalfd only; SIGPIPE ignored. */
static void take_signals(struct htd_state *st)
{
	sigset_t mask;
	sigemptyset(&mask);
	sigaddset(&mask, SIGCHLD);
	sigaddset(&mask, SIGTERM);
	sigaddset(&mask, SIGINT);
	sigaddset(&mask, SIGHUP);
	sigprocmask(SIG_BLOCK, &mask, NULL);
	signal(SIGPIPE, SIG_IGN);
	st->sigfd = signalfd(-1, &mask, SFD_NONBLOCK | SFD_CLOEXEC);
	if (st->sigfd < 0)
		base_fatal("signalfd");
}

/* Bind the HTTP server and say where: 0, or an exit status. */
static int start_api(struct htd_state *st)
{
	char err[BASE_ERR_LEN] = "";
	struct api_hooks hooks;
	htd_hooks(st, &hooks);
	struct api_config acfg = {
		.addr = st->cfg.listen_addr,
		.port = st->cfg.port,
		.auth = st->auth,
		.tls_cert = st->tls_cert,
		.tls_key = st->tls_key,
		.static_dir = st->cfg.static_dir,
		.vendor_dir = st->cfg.vendor_dir,
		.version = HTD_VERSION,
		.max_attempts = st->cfg.max_attempts,
	};
	st->auth = NULL; /* the server's now */
	if (!(st->api = api_start(&acfg, st->q, &hooks, err))) {
		base_log_error("%s", err);
		return 1;
	}
	int port = api_port(st->api);
	if (st->cfg.port_file[0] && write_port_file(st->cfg.port_file, port) != 0)
		base_fatal("port file %s", st->cfg.port_file);
	const char *shown = strchr(st->cfg.listen_addr, ':') ? "[%s]" : "%s";
	char host[80];
	snprintf(host, sizeof host, shown, st->cfg.listen_addr);
	base_log_info("htatd %s listening on %s://%s:%d/ (state %s, %d workers, %d tokens)", HTD_VERSION,
		     st->tls_cert ? "https" : "http", host, port, st->cfg.state_dir, st->cfg.workers,
		     api_auth_count(acfg.auth));
	return 0;
}

int main(int argc, char **argv)
{
	static struct htd_state st; /* the daemon's one state object */
	htd_config_defaults(&st.cfg, argv[0]);
	st.lock_fd = -1;
	struct oneshot one = {NULL, NULL};
	int rc = parse_args(&st, argc, argv, &one);
	if (rc)
		return rc;
	base_log_init(st.cfg.log_level);
	if (one.backup)
		return htd_backup_cli(&st.cfg, one.backup);
	if (one.restore)
		return htd_restore_cli(&st.cfg, one.restore);
	if ((rc = open_state(&st)) != 0 || (rc = start_executor(&st)) != 0)
		return rc;
	take_signals(&st);
	if ((rc = start_api(&st)) != 0)
		return rc;
	htd_loop(&st);
	base_log_info("stopped cleanly");
	htd_state_close(&st);
	return 0;
}
