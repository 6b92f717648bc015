/*
 * api_auth.c -- who is asking: the API's tokens with their roles and
 * quotas (the tokens file, or the single --token-file token as an admin
 * named "default"), the constant-time lookup of a request's bearer token,
 * and the per-token request rate (a token bucket).
 *
 * Only SHA-256 digests of tokens are kept; a token itself is hashed as it
 * arrives and then forgotten.  Nothing here may log, copy or return a
 * token, or a digest, or touch the database or a connection: the caller
 * (api_http.c) turns the answers into 401, 403 and 429.
 */
#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <gnutls/crypto.h>
#include <gnutls/gnutls.h>

#include "api_int.h"
#include "base.h"

#define DIGEST_LEN 32

struct api_token {
	char name[Q_NAME_LEN];
	enum api_role role;
	unsigned char digest[DIGEST_LEN]; /* SHA-256 of the token */
	struct api_quota quota;
	double level; /* requests left in the bucket */
	double at;    /* monotonic s of the last refill */
};

struct api_auth {
	struct api_token *t;
	int n;
};

const char *api_role_name(enum api_role r)
{
	switch (r) {
	case API_ROLE_READ:
		return "read";
	case API_ROLE_SUBMIT:
		return "submit";
	case API_ROLE_ADMIN:
		return "admin";
	default:
		return "none";
	}
}

static int parse_role(const char *s, enum api_role *out)
{
	static const enum api_role all[] = {API_ROLE_READ, API_ROLE_SUBMIT, API_ROLE_ADMIN};
	for (size_t i = 0; i < sizeof all / sizeof all[0]; i++)
		if (strcmp(s, api_role_name(all[i])) == 0) {
			*out = all[i];
			return 0;
		}
	return -EINVAL;
}

static int hexval(int c)
{
	if (c >= '0' && c <= '9')
		return c - '0';
	c = tolower(c);
	return c >= 'a' && c <= 'f' ? c - 'a' + 10 : -1;
}

static int parse_digest(const char *s, unsigned char out[DIGEST_LEN])
{
	if (strlen(s) != 2 * DIGEST_LEN)
		return -EINVAL;
	for (int i = 0; i < DIGEST_LEN; i++) {
		int hi = hexval((unsigned char)s[2 * i]), lo = hexval((unsigned char)s[2 * i + 1]);
		if (hi < 0 || lo < 0)
			return -EINVAL;
		out[i] = (unsigned char)(hi << 4 | lo);
	}
	return 0;
}

static int sha256(const void *data, size_t len, unsigned char out[DIGEST_LEN])
{
	return gnutls_hash_fast(GNUTLS_DIG_SHA256, data, len, out) == 0 ? 0 : -EIO;
}

/* A name: 1 to Q_NAME_LEN - 1 of [A-Za-z0-9_.-]. */
static int name_ok(const char *s)
{
	size_t n = strlen(s);
	if (n == 0 || n >= Q_NAME_LEN)
		return 0;
	for (; *s; s++)
		if (!isalnum((unsigned char)*s) && *s != '_' && *s != '.' && *s != '-')
			return 0;
	return 1;
}

/* "max_queued=N", "rate=R", "burst=B", "max_priority=P" of one line into q. */
static int parse_option(const char *opt, struct api_quota *q, char *what, size_t whatlen)
{
	const char *eq = strchr(opt, '=');
	char *end;
	if (!eq)
		goto bad;
	errno = 0;
	double v = strtod(eq + 1, &end);
	if (errno || end == eq + 1 || *end || !isfinite(v) || v < 0)
		goto bad;
	if (strncmp(opt, "max_queued=", 11) == 0 && v == floor(v) && v <= 1e9)
		q->max_queued = (int64_t)v;
	else if (strncmp(opt, "rate=", 5) == 0 && v <= 1e6)
		q->rate = v;
	else if (strncmp(opt, "burst=", 6) == 0 && v >= 1 && v <= 1e6)
		q->burst = v;
	else if (strncmp(opt, "max_priority=", 13) == 0 && v == floor(v) && v <= API_MAX_PRIORITY)
		q->max_priority = (int)v;
	else
		goto bad;
	return 0;
bad:
	snprintf(what, whatlen,
	         "'%.40s' is not max_queued=N, rate=R, burst=B or max_priority=P (N, R, B >= 0, burst >= 1, P 0 to %d)",
	         opt, API_MAX_PRIORITY);
	return -EINVAL;
}

/* One line "name role sha256 [options]" into t: 0, or -EINVAL with why. */
static int parse_line(char *line, const struct api_quota *defaults, struct api_token *t, char *why, size_t whylen)
{
	char *save = NULL, *f[3];
	for (int i = 0; i < 3; i++)
		if (!(f[i] = strtok_r(i ? NULL : line, " \t", &save))) {
			snprintf(why, whylen,
			         "expected 'name role sha256-hex [max_queued=N] [rate=R] [burst=B] [max_priority=P]'");
			return -EINVAL;
		}
	memset(t, 0, sizeof *t);
	if (!name_ok(f[0])) {
		snprintf(why, whylen, "name: 1 to %d of A-Z a-z 0-9 _ . -", Q_NAME_LEN - 1);
		return -EINVAL;
	}
	snprintf(t->name, sizeof t->name, "%s", f[0]);
	if (parse_role(f[1], &t->role) != 0) {
		snprintf(why, whylen, "token %s: role must be read, submit or admin", t->name);
		return -EINVAL;
	}
	if (parse_digest(f[2], t->digest) != 0) {
		snprintf(why, whylen, "token %s: the third column must be the token's SHA-256 in 64 hex digits "
				      "(sha256sum), never the token itself",
			 t->name);
		return -EINVAL;
	}
	t->quota = *defaults;
	if (t->role == API_ROLE_ADMIN)
		t->quota.max_priority = API_MAX_PRIORITY; /* the config's ceiling is for the others */
	for (char *o; (o = strtok_r(NULL, " \t", &save));) {
		char what[128];
		if (parse_option(o, &t->quota, what, sizeof what) != 0) {
			snprintf(why, whylen, "token %s: %s", t->name, what);
			return -EINVAL;
		}
	}
	return 0;
}

static void add(struct api_auth *a, const struct api_token *t, double now)
{
	a->t = base_xrealloc(a->t, (size_t)(a->n + 1) * sizeof *a->t);
	a->t[a->n] = *t;
	a->t[a->n].level = t->quota.burst;
	a->t[a->n].at = now;
	a->n++;
}

/* 0 when t's name and digest are new in a, else -EINVAL with why. */
static int unique(const struct api_auth *a, const struct api_token *t, char *why, size_t whylen)
{
	for (int i = 0; i < a->n; i++) {
		if (strcmp(a->t[i].name, t->name) == 0) {
			snprintf(why, whylen, "token %s: the name is used twice", t->name);
			return -EINVAL;
		}
		if (memcmp(a->t[i].digest, t->digest, DIGEST_LEN) == 0) {
			snprintf(why, whylen, "token %s: the same token as %s", t->name, a->t[i].name);
			return -EINVAL;
		}
	}
	return 0;
}

/* The largest tokens file read (about 40,000 tokens). */
#define AUTH_FILE_MAX (4u << 20)

/* The whole tokens file into *text (*len bytes), or -errno with err.  A
 * file that changes while it is read, or whose last line has no newline,
 * is refused: it is being written (rewritten in place while SIGHUP read
 * it, a partial file gave 6,071 good tokens 401), and the tokens in use
 * stay until a whole one is there. */
static int slurp(const char *path, char **text, size_t *len, char *err)
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	struct stat a, b;
	if (fd < 0 || fstat(fd, &a) != 0) {
		int e = errno;
		snprintf(err, BASE_ERR_LEN, "tokens_file %s: %s", path, strerror(e));
		if (fd >= 0)
			close(fd);
		return -e;
	}
	if (!S_ISREG(a.st_mode) || (size_t)a.st_size > AUTH_FILE_MAX) {
		snprintf(err, BASE_ERR_LEN, "tokens_file %s: not a regular file of at most %u MiB", path,
		         AUTH_FILE_MAX >> 20);
		close(fd);
		return -EINVAL;
	}
	char *buf = base_xmalloc((size_t)a.st_size + 1);
	size_t n = 0;
	ssize_t got = 1;
	while (n <= (size_t)a.st_size && (got = read(fd, buf + n, (size_t)a.st_size + 1 - n)) > 0)
		n += (size_t)got;
	int e = got < 0 ? errno : 0;
	int same = fstat(fd, &b) == 0 && a.st_ino == b.st_ino && a.st_size == b.st_size &&
	           a.st_mtim.tv_sec == b.st_mtim.tv_sec && a.st_mtim.tv_nsec == b.st_mtim.tv_nsec &&
	           n == (size_t)a.st_size;
	close(fd);
	if (e || !same || (n > 0 && buf[n - 1] != '\n')) {
		if (e)
			snprintf(err, BASE_ERR_LEN, "tokens_file %s: %s", path, strerror(e));
		else
			snprintf(err, BASE_ERR_LEN,
			         "tokens_file %s: %s: it is being written? (read it again once it is "
			         "whole and ends with a newline)",
			         path, same ? "its last line has no newline" : "it changed while it was read");
		explicit_bzero(buf, n);
		free(buf);
		return e ? -e : -EAGAIN;
	}
	buf[n] = '\0';
	*text = buf;
	*len = n;
	return 0;
}

static int load_file(struct api_auth *a, const char *path, const struct api_quota *defaults, char *err)
{
	char *text = NULL;
	size_t tlen = 0;
	int src = slurp(path, &text, &tlen, err);
	if (src != 0)
		return src;
	FILE *f = tlen ? fmemopen(text, tlen, "r") : NULL;
	if (!f) {
		free(text);
		snprintf(err, BASE_ERR_LEN, "tokens_file %s: no tokens in it (every request would be refused)", path);
		return -EINVAL;
	}
	char line[1024], why[200];
	int n = 0, rc = 0;
	double now = base_mono_s();
	while (rc == 0 && fgets(line, sizeof line, f)) {
		n++;
		if (!strchr(line, '\n') && !feof(f)) {
			/* not split into two lines, the second's error naming the wrong line */
			snprintf(err, BASE_ERR_LEN, "tokens_file %s:%d: longer than %zu characters", path, n,
			         sizeof line - 2);
			rc = -EINVAL;
			break;
		}
		char *hash = strchr(line, '#');
		if (hash)
			*hash = '\0';
		line[strcspn(line, "\r\n")] = '\0';
		if (strspn(line, " \t") == strlen(line))
			continue;
		struct api_token t;
		if (parse_line(line, defaults, &t, why, sizeof why) != 0 || unique(a, &t, why, sizeof why) != 0) {
			snprintf(err, BASE_ERR_LEN, "tokens_file %s:%d: %s", path, n, why);
			rc = -EINVAL;
		} else {
			add(a, &t, now);
		}
	}
	fclose(f);
	explicit_bzero(text, tlen);
	free(text);
	if (rc == 0 && a->n == 0) {
		snprintf(err, BASE_ERR_LEN, "tokens_file %s: no tokens in it (every request would be refused)", path);
		rc = -EINVAL;
	}
	return rc;
}

/* The tokens of tokens_file (NULL or "" = none) and the single token
 * (NULL = none) as admin "default": a new table, or NULL with err. */
struct api_auth *api_auth_load(const char *tokens_file, const char *single, const struct api_quota *defaults,
			       char *err)
{
	struct api_auth *a = base_xcalloc(1, sizeof *a);
	if (tokens_file && *tokens_file && load_file(a, tokens_file, defaults, err) != 0) {
		api_auth_free(a);
		return NULL;
	}
	if (single) {
		struct api_token t = {.role = API_ROLE_ADMIN, .quota = *defaults};
		t.quota.max_priority = API_MAX_PRIORITY;
		char why[200];
		snprintf(t.name, sizeof t.name, "default");
		if (sha256(single, strlen(single), t.digest) != 0) {
			snprintf(err, BASE_ERR_LEN, "token_file: SHA-256 failed");
			api_auth_free(a);
			return NULL;
		}
		if (unique(a, &t, why, sizeof why) != 0) {
			snprintf(err, BASE_ERR_LEN, "token_file and tokens_file: %s", why);
			api_auth_free(a);
			return NULL;
		}
		add(a, &t, base_mono_s());
	}
	return a;
}

void api_auth_free(struct api_auth *a)
{
	if (!a)
		return;
	explicit_bzero(a->t, (size_t)a->n * sizeof *a->t);
	free(a->t);
	free(a);
}

int api_auth_count(const struct api_auth *a)
{
	return a ? a->n : 0;
}

/* Keep the buckets of the names that stay (a reload must not refill them). */
void api__auth_carry(struct api_auth *to, const struct api_auth *from)
{
	for (int i = 0; to && from && i < to->n; i++)
		for (int j = 0; j < from->n; j++)
			if (strcmp(to->t[i].name, from->t[j].name) == 0) {
				to->t[i].level = fmin(from->t[j].level, to->t[i].quota.burst);
				to->t[i].at = from->t[j].at;
			}
}

/* 1 when the token named name in from is in to too, the same token (its
 * digest) with a role, else 0: it was revoked or replaced. */
int api__auth_kept(const struct api_auth *from, const struct api_auth *to, const char *name)
{
	const struct api_token *a = NULL, *b = NULL;
	for (int i = 0; from && i < from->n; i++)
		if (strcmp(from->t[i].name, name) == 0)
			a = &from->t[i];
	for (int i = 0; to && i < to->n; i++)
		if (strcmp(to->t[i].name, name) == 0)
			b = &to->t[i];
	return a && b && b->role >= API_ROLE_READ && memcmp(a->digest, b->digest, DIGEST_LEN) == 0;
}

/* The entry whose digest is SHA-256(token), or NULL.  Every digest is
 * compared in full, whatever matched: no early exit on a byte or an
 * entry. */
struct api_token *api__auth_find(struct api_auth *a, const char *token, size_t len)
{
	unsigned char d[DIGEST_LEN];
	if (!a || sha256(token, len, d) != 0)
		return NULL;
	struct api_token *found = NULL;
	for (int i = 0; i < a->n; i++) {
		unsigned diff = 0;
		for (int k = 0; k < DIGEST_LEN; k++)
			diff |= (unsigned)(a->t[i].digest[k] ^ d[k]);
		if (diff == 0)
			found = &a->t[i];
	}
	explicit_bzero(d, sizeof d);
	return found;
}

/* Take one request from t's bucket: 0, or the seconds until one is there
 * (rounded up, at least 1). */
int api__auth_take(struct api_token *t)
{
	if (t->quota.rate <= 0)
		return 0;
	double now = base_mono_s();
	t->level = fmin(t->quota.burst, t->level + (now - t->at) * t->quota.rate);
	t->at = now;
	if (t->level >= 1) {
		t->level -= 1;
		return 0;
	}
	double wait = (1 - t->level) / t->quota.rate;
	return wait < 1 ? 1 : (int)ceil(wait);
}

struct api_authfail *api__authfail_of(struct api_authfail *tab, const char *addr, double now, int create)
{
	struct api_authfail *f = NULL, *idle = &tab[0];
	for (int i = 0; i < API_AUTHFAIL_SLOTS && !f; i++) {
		if (tab[i].addr[0] && strcmp(tab[i].addr, addr) == 0)
			f = &tab[i];
		else if (!tab[i].addr[0] && idle->addr[0])
			idle = &tab[i]; /* a free slot first */
		else if (tab[i].addr[0] && idle->addr[0] && tab[i].at < idle->at)
			idle = &tab[i]; /* else the one refilled least recently */
	}
	if (!f && !create)
		return NULL;
	if (!f) {
		f = idle;
		memset(f, 0, sizeof *f);
		snprintf(f->addr, sizeof f->addr, "%s", addr);
		f->level = API_AUTHFAIL_BURST;
		f->at = now;
		f->logged_at = now - 10; /* its first refusal is logged */
		return f;
	}
	f->level = fmin(API_AUTHFAIL_BURST, f->level + (now - f->at) * API_AUTHFAIL_RATE);
	f->at = now;
	return f;
}

int api__authfail_wait(const struct api_authfail *f)
{
	if (f->level >= 1)
		return 0;
	double wait = (1 - f->level) / API_AUTHFAIL_RATE;
	return wait < 1 ? 1 : (int)ceil(wait);
}

const char *api__token_name(const struct api_token *t)
{
	return t->name;
}

enum api_role api__token_role(const struct api_token *t)
{
	return t->role;
}

const struct api_quota *api__token_quota(const struct api_token *t)
{
	return &t->quota;
}
