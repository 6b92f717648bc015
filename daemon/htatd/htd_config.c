/*
 * htd_config.c -- htatd's configuration: defaults, the config file
 * ("key = value" lines, # comments), the listen address, and the
 * executor's settings (struct ex_config) made from them.
 *
 * Only parsing and checking lives here; nothing opens sockets, the
 * database or starts runs.  Every error is -EINVAL (or -errno for a file
 * that cannot be read) with a message naming the key (and the line).
 */
#include <arpa/inet.h>
#include <ctype.h>
#include <errno.h>
#include <libgen.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "api.h"
#include "ex.h"
#include "htd.h"

#ifndef HTAT_MODELS_DIR
#define HTAT_MODELS_DIR "models"
#endif
#ifndef HTAT_STATIC_DIR
#define HTAT_STATIC_DIR "static"
#endif
#define HTD_VENDOR_DIR "/usr/share/javascript/chart.js"

static void copy(char *dst, size_t n, const char *src)
{
	snprintf(dst, n, "%s", src);
}

/* Fill c with the defaults; argv0 locates htat-sim beside htatd. */
void htd_config_defaults(struct htd_config *c, const char *argv0)
{
	memset(c, 0, sizeof *c);
	copy(c->state_dir, sizeof c->state_dir, "var");
	copy(c->listen_addr, sizeof c->listen_addr, "127.0.0.1");
	c->port = 8080;
	long n = sysconf(_SC_NPROCESSORS_ONLN);
	c->workers = n > 0 ? (int)n : 1;
	c->max_attempts = 5;
	c->run_timeout_s = 3600;
	c->worker_mem_mb = 2048;
	c->worker_nice = 10;
	c->shutdown_grace_s = 30;
	c->cancel_grace_s = 5;
	c->log_level = BASE_LOG_INFO;
	c->max_queued = 10000;
	c->rate_limit = 50;
	c->rate_burst = 100;
	c->max_priority = 5;
	copy(c->executor, sizeof c->executor, "local");
	c->slurm_poll_s = 2;
	copy(c->models_dir, sizeof c->models_dir, HTAT_MODELS_DIR);
	copy(c->static_dir, sizeof c->static_dir, HTAT_STATIC_DIR);
	copy(c->vendor_dir, sizeof c->vendor_dir, HTD_VENDOR_DIR);
	/* htat-sim lives beside htatd (build/ or the install's bin/) */
	char self[PATH_MAX];
	ssize_t len = readlink("/proc/self/exe", self, sizeof self - 1);
	if (len > 0) {
		self[len] = '\0';
	} else {
		copy(self, sizeof self, argv0 ? argv0 : "htatd");
	}
	snprintf(c->sim_path, sizeof c->sim_path, "%s/htat-sim", dirname(self));
}

static int parse_int(const char *v, long lo, long hi, long *out)
{
	char *end;
	errno = 0;
	long x = strtol(v, &end, 10);
	if (errno || end == v || *end || x < lo || x > hi)
		return -EINVAL;
	*out = x;
	return 0;
}

static int parse_num(const char *v, double lo, double hi, double *out)
{
	char *end;
	errno = 0;
	double x = strtod(v, &end);
	if (errno || end == v || *end || !isfinite(x) || x < lo || x > hi)
		return -EINVAL;
	*out = x;
	return 0;
}

static int set_path(char *dst, size_t n, const char *key, const char *v, char *err)
{
	if (!*v || strlen(v) >= n) {
		snprintf(err, BASE_ERR_LEN, "%s: must be a path of 1 to %zu characters", key, n - 1);
		return -EINVAL;
	}
	copy(dst, n, v);
	return 0;
}

/* Set key from its text value: 0, or -EINVAL with err naming the key. */
/* The keys that are a number, a yes/no or a path, by where they go: one
 * row per key, so a new one is a line here (and one in htd.h). */
enum key_kind { KEY_INT, KEY_U64, KEY_I64, KEY_NUM, KEY_BOOL, KEY_PATH };

struct key_rule {
	const char *name;
	enum key_kind kind;
	size_t offset, size; /* of the field in struct htd_config */
	double lo, hi;       /* KEY_INT, KEY_U64, KEY_NUM: the accepted range */
};

#define KEY(name, kind, field, lo, hi) \
	{name, kind, offsetof(struct htd_config, field), sizeof(((struct htd_config *)0)->field), lo, hi}

static const struct key_rule key_rules[] = {
    KEY("workers", KEY_INT, workers, 1, 1024),
    KEY("max_attempts", KEY_INT, max_attempts, 1, 100),
    KEY("run_timeout_s", KEY_NUM, run_timeout_s, 1, 7 * 86400),
    KEY("worker_mem_mb", KEY_U64, worker_mem_mb, 0, 1L << 30),
    KEY("worker_nice", KEY_INT, worker_nice, 0, 19),
    KEY("keep_run_dirs", KEY_BOOL, keep_run_dirs, 0, 1),
    KEY("allow_plain_http", KEY_BOOL, allow_plain_http, 0, 1),
    KEY("shutdown_grace_s", KEY_NUM, shutdown_grace_s, 0, 3600),
    KEY("cancel_grace_s", KEY_NUM, cancel_grace_s, 0, 600),
    KEY("slurm_time_min", KEY_INT, slurm_time_min, 0, 60 * 24 * 30),
    KEY("slurm_mem_mb", KEY_INT, slurm_mem_mb, 0, 1 << 24),
    KEY("slurm_poll_s", KEY_INT, slurm_poll_s, 1, 3600),
    KEY("slurm_bin_dir", KEY_PATH, slurm_bin_dir, 0, 0),
    KEY("slurm_sim_path", KEY_PATH, slurm_sim_path, 0, 0),
    KEY("slurm_models_dir", KEY_PATH, slurm_models_dir, 0, 0),
    KEY("token_file", KEY_PATH, token_file, 0, 0),
    KEY("models_dir", KEY_PATH, models_dir, 0, 0),
    KEY("static_dir", KEY_PATH, static_dir, 0, 0),
    KEY("vendor_dir", KEY_PATH, vendor_dir, 0, 0),
    KEY("sim_path", KEY_PATH, sim_path, 0, 0),
    KEY("state_dir", KEY_PATH, state_dir, 0, 0),
    /* a team's htatd: tokens, quotas, TLS, backups */
    KEY("max_queued", KEY_I64, max_queued, 1, 1000000000L),
    KEY("rate_limit", KEY_NUM, rate_limit, 0, 1e6),
    KEY("rate_burst", KEY_NUM, rate_burst, 1, 1e6),
    KEY("max_priority", KEY_INT, max_priority, 0, API_MAX_PRIORITY),
    KEY("tokens_file", KEY_PATH, tokens_file, 0, 0),
    KEY("tls_cert_file", KEY_PATH, tls_cert_file, 0, 0),
    KEY("tls_key_file", KEY_PATH, tls_key_file, 0, 0),
    KEY("backup_dir", KEY_PATH, backup_dir, 0, 0),
};

static int parse_bool(const char *v, int *out)
{
	if (strcmp(v, "yes") == 0 || strcmp(v, "true") == 0 || strcmp(v, "1") == 0)
		*out = 1;
	else if (strcmp(v, "no") == 0 || strcmp(v, "false") == 0 || strcmp(v, "0") == 0)
		*out = 0;
	else
		return -1;
	return 0;
}

/* Set the table's key r from v: 0, 1 for a value out of its range or
 * form, or set_path's error. */
static int set_rule(struct htd_config *c, const struct key_rule *r, const char *v, char *err)
{
	char *f = (char *)c + r->offset;
	long l;
	double d;
	int b;
	switch (r->kind) {
	case KEY_INT:
		if (parse_int(v, (long)r->lo, (long)r->hi, &l) != 0)
			return 1;
		*(int *)(void *)f = (int)l;
		return 0;
	case KEY_U64:
		if (parse_int(v, (long)r->lo, (long)r->hi, &l) != 0)
			return 1;
		*(uint64_t *)(void *)f = (uint64_t)l;
		return 0;
	case KEY_I64:
		if (parse_int(v, (long)r->lo, (long)r->hi, &l) != 0)
			return 1;
		*(int64_t *)(void *)f = l;
		return 0;
	case KEY_NUM:
		if (parse_num(v, r->lo, r->hi, &d) != 0)
			return 1;
		*(double *)(void *)f = d;
		return 0;
	case KEY_BOOL:
		if (parse_bool(v, &b) != 0)
			return 1;
		*(int *)(void *)f = b;
		return 0;
	case KEY_PATH:
		return set_path(f, r->size, r->name, v, err);
	}
	return 1;
}

/* The keys with a form of their own: 0, -EINVAL, 1 for a bad value, 2 for
 * not one of them. */
static int set_special(struct htd_config *c, const char *key, const char *v, char *err)
{
	if (strcmp(key, "listen") == 0)
		return htd_parse_listen(v, c->listen_addr, sizeof c->listen_addr, &c->port, err);
	if (strcmp(key, "log_level") == 0)
		return base_log_parse_level(v, &c->log_level) != 0;
	if (strcmp(key, "executor") == 0) {
		if (strcmp(v, "local") != 0 && strcmp(v, "slurm") != 0)
			return 1;
		copy(c->executor, sizeof c->executor, v);
		return 0;
	}
	if (strcmp(key, "slurm_partition") == 0 || strcmp(key, "slurm_account") == 0) {
		char *dst = key[6] == 'p' ? c->slurm_partition : c->slurm_account;
		if (strlen(v) >= 64 || strpbrk(v, " \t'\"\\;$`"))
			return 1;
		snprintf(dst, 64, "%s", v);
		return 0;
	}
	return 2;
}

int htd_config_set(struct htd_config *c, const char *key, const char *v, char *err)
{
	int rc = 2;
	for (size_t i = 0; i < sizeof key_rules / sizeof key_rules[0] && rc == 2; i++)
		if (strcmp(key, key_rules[i].name) == 0)
			rc = set_rule(c, &key_rules[i], v, err);
	if (rc == 2)
		rc = set_special(c, key, v, err);
	if (rc == 2) {
		snprintf(err, BASE_ERR_LEN, "%s: unknown key", key);
		return -EINVAL;
	}
	if (rc == 1) {
		snprintf(err, BASE_ERR_LEN, "%s: invalid value '%.64s'", key, v);
		return -EINVAL;
	}
	return rc;
}

static char *trim(char *s)
{
	while (isspace((unsigned char)*s))
		s++;
	char *e = s + strlen(s);
	while (e > s && isspace((unsigned char)e[-1]))
		*--e = '\0';
	return s;
}

/* Read the config file at path into c: 0, or -EINVAL (-errno when it
 * cannot be opened) with err. */
int htd_config_load(struct htd_config *c, const char *path, char *err)
{
	FILE *f = fopen(path, "r");
	if (!f) {
		int e = errno;
		snprintf(err, BASE_ERR_LEN, "%s: %s", path, strerror(e));
		return -e;
	}
	char line[4096], e[BASE_ERR_LEN];
	int n = 0, rc = 0;
	while (fgets(line, sizeof line, f)) {
		n++;
		char *hash = strchr(line, '#');
		if (hash)
			*hash = '\0';
		char *s = trim(line);
		if (!*s)
			continue;
		char *eq = strchr(s, '=');
		if (!eq) {
			snprintf(err, BASE_ERR_LEN, "%s:%d: expected 'key = value'", path, n);
			rc = -EINVAL;
			break;
		}
		*eq = '\0';
		char *key = trim(s), *val = trim(eq + 1);
		if (htd_config_set(c, key, val, e) != 0) {
			snprintf(err, BASE_ERR_LEN, "%s:%d: %s", path, n, e);
			rc = -EINVAL;
			break;
		}
	}
	fclose(f);
	return rc;
}

/* The token of a token file (htd.h). */
char *htd_read_token(const char *path, char *err)
{
	FILE *f = fopen(path, "r");
	if (!f) {
		snprintf(err, BASE_ERR_LEN, "token file %s: %s", path, strerror(errno));
		return NULL;
	}
	char buf[512];
	size_t n = fread(buf, 1, sizeof buf - 1, f);
	fclose(f);
	buf[n] = '\0';
	while (n && (buf[n - 1] == '\n' || buf[n - 1] == '\r' || buf[n - 1] == ' ' || buf[n - 1] == '\t'))
		buf[--n] = '\0';
	if (n < 16 || strpbrk(buf, " \t\r\n")) {
		snprintf(err, BASE_ERR_LEN, "token file %s: the token must be one line of at least 16 characters",
			 path);
		return NULL;
	}
	return base_xstrdup(buf);
}

/* Split "ADDR:PORT" or "[v6]:PORT" and check both. */
int htd_parse_listen(const char *s, char *addr, size_t addrlen, int *port, char *err)
{
	char a[64];
	const char *colon;
	if (s[0] == '[') {
		const char *close = strchr(s, ']');
		if (!close || close[1] != ':' || (size_t)(close - s - 1) >= sizeof a)
			goto bad;
		memcpy(a, s + 1, (size_t)(close - s - 1));
		a[close - s - 1] = '\0';
		colon = close + 1;
	} else {
		colon = strrchr(s, ':');
		if (!colon || (size_t)(colon - s) >= sizeof a)
			goto bad;
		memcpy(a, s, (size_t)(colon - s));
		a[colon - s] = '\0';
	}
	unsigned char buf[16];
	if (inet_pton(AF_INET, a, buf) != 1 && inet_pton(AF_INET6, a, buf) != 1)
		goto bad;
	long p;
	if (parse_int(colon + 1, 0, 65535, &p) != 0)
		goto bad;
	if (strlen(a) >= addrlen)
		goto bad;
	copy(addr, addrlen, a);
	*port = (int)p;
	return 0;
bad:
	snprintf(err, BASE_ERR_LEN, "listen: '%.64s' is not ADDR:PORT with a numeric address and a port 0-65535", s);
	return -EINVAL;
}

/* 1 for 127.0.0.0/8 and ::1. */
int htd_addr_is_loopback(const char *addr)
{
	struct in_addr v4;
	struct in6_addr v6;
	if (inet_pton(AF_INET, addr, &v4) == 1)
		return (ntohl(v4.s_addr) >> 24) == 127;
	if (inet_pton(AF_INET6, addr, &v6) == 1)
		return IN6_IS_ADDR_LOOPBACK(&v6);
	return 0;
}

/* The executor's settings: its kind; the local worker's limits (memory
 * worker_mem_mb, CPU time the wall-time limit + 30 s, files 1 GiB); the
 * slurm_* keys, with htat-sim and the models defaulting to the local
 * paths (the nodes see the same files). */
void htd_config_executor(const struct htd_config *c, struct ex_config *o)
{
	memset(o, 0, sizeof *o);
	copy(o->kind, sizeof o->kind, c->executor);
	struct ex_local_config *l = &o->local;
	copy(l->sim_path, sizeof l->sim_path, c->sim_path);
	copy(l->models_dir, sizeof l->models_dir, c->models_dir);
	l->mem_mb = c->worker_mem_mb;
	l->nice = c->worker_nice;
	l->cpu_limit_s = (uint64_t)c->run_timeout_s + 30;
	l->file_limit = (uint64_t)1 << 30;
	struct ex_slurm_config *s = &o->slurm;
	copy(s->partition, sizeof s->partition, c->slurm_partition);
	copy(s->account, sizeof s->account, c->slurm_account);
	s->time_limit_min = c->slurm_time_min;
	s->mem_mb = c->slurm_mem_mb;
	copy(s->bin_dir, sizeof s->bin_dir, c->slurm_bin_dir);
	copy(s->sim_path, sizeof s->sim_path, c->slurm_sim_path[0] ? c->slurm_sim_path : c->sim_path);
	copy(s->models_dir, sizeof s->models_dir, c->slurm_models_dir[0] ? c->slurm_models_dir : c->models_dir);
	s->poll_s = c->slurm_poll_s;
}
