/*
 * ex_outcome.c -- the one outcome reader of both executors: what a
 * finished run left in its directory (its wait status, out/summary.json,
 * out/series.bin or else out/series.csv, out/timeline.csv, out/model.osim and the tail of
 * stderr.log) becomes either a result to import (summary + struct
 * q_series + the files it keeps) or an error object saying why the
 * run failed.  Everything read here was written by the run and is input:
 * it is checked, never asserted.  It runs on htatd's event loop, so every
 * file is opened O_NONBLOCK|O_NOFOLLOW (a FIFO left by a worker must not
 * block the open, a symbolic link is not followed), must be a regular file
 * (fstat) and is read only up to its limit; summary.json must hold every
 * key metric of core's table (metric.h), so that "{}" is no done run.
 * Nothing here waits for, signals or forks a process, touches the
 * database or HTTP, knows which executor ran the run, or keeps state
 * between calls.
 */
#include "ex_int.h"
#include "metric.h"
#include "q.h"

#include <errno.h>
#include <fcntl.h>
#include <ftw.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <sys/wait.h>
#include <unistd.h>

/* How much of stderr.log goes into the error object. */
#define EX_TAIL_LEN 2048
/* How much of stderr.log is searched for htat-sim's invalid-setup line. */
#define EX_HEAD_LEN 16384
/* The longest series.csv read (1 GiB). */
#define EX_SERIES_MAX ((size_t)1 << 30)
/* The longest summary.json read (a real one is about 2 kB). */
#define EX_SUMMARY_MAX ((size_t)1 << 20)
/* How every output of a run is opened: never blocking, never through a link. */
#define EX_OPEN_FLAGS (O_RDONLY | O_CLOEXEC | O_NOFOLLOW | O_NONBLOCK)

/* dir + "/" + name into buf; 0, or -ENAMETOOLONG. */
static int path_in(char *buf, size_t size, const char *dir, const char *name)
{
	int n = snprintf(buf, size, "%s/%s", dir, name);
	return n < 0 || (size_t)n >= size ? -ENAMETOOLONG : 0;
}

/* Read at most max bytes of the file at path starting at off (from the end
 * when from_end): 0 and *out (malloc'd, NUL-terminated, *len bytes) and
 * *cut = 1 when the text starts inside the file, or -errno. */
static int read_part(const char *path, size_t max, int from_end, char **out, size_t *len, int *cut)
{
	int fd = open(path, EX_OPEN_FLAGS);
	if (fd < 0)
		return errno == ELOOP ? -EINVAL : -errno; /* a symbolic link: not a regular file */
	struct stat st;
	int rc = fstat(fd, &st) != 0 ? -errno : !S_ISREG(st.st_mode) ? -EINVAL : 0;
	if (rc != 0) {
		close(fd);
		return rc;
	}
	size_t size = (size_t)st.st_size;
	off_t off = from_end && size > max ? (off_t)(size - max) : 0;
	size_t want = size - (size_t)off < max ? size - (size_t)off : max;
	char *buf = malloc(want + 1);
	if (buf == NULL) {
		close(fd);
		return -ENOMEM;
	}
	size_t got = 0;
	while (got < want) {
		ssize_t r = pread(fd, buf + got, want - got, off + (off_t)got);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0) {
			rc = -errno;
			free(buf);
			close(fd);
			return rc;
		}
		if (r == 0)
			break; /* the file shrank */
		got += (size_t)r;
	}
	close(fd);
	buf[got] = '\0';
	*out = buf;
	*len = got;
	*cut = off > 0;
	return 0;
}

/* The length of the valid UTF-8 sequence at s (n bytes left), or 0. */
static size_t utf8_len(const unsigned char *s, size_t n)
{
	unsigned c = s[0];
	size_t k;
	unsigned min;
	if (c < 0x80)
		return 1;
	else if (c >= 0xc2 && c <= 0xdf)
		k = 2, min = 0x80;
	else if (c >= 0xe0 && c <= 0xef)
		k = 3, min = 0x800;
	else if (c >= 0xf0 && c <= 0xf4)
		k = 4, min = 0x10000;
	else
		return 0;
	if (n < k)
		return 0;
	unsigned cp = c & (0x7f >> k);
	for (size_t i = 1; i < k; i++) {
		if ((s[i] & 0xc0) != 0x80)
			return 0;
		cp = cp << 6 | (s[i] & 0x3f);
	}
	if (cp < min || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff))
		return 0;
	return k;
}

/* text as valid UTF-8 in a new string: when cut, the bytes of a character
 * the cut went through are dropped from the start; every other invalid
 * byte becomes U+FFFD.  NULL when out of memory. */
static char *utf8_clean(const char *text, size_t len, int cut, size_t *outlen)
{
	const unsigned char *s = (const unsigned char *)text;
	size_t i = 0;
	if (cut)
		while (i < len && i < 3 && (s[i] & 0xc0) == 0x80)
			i++;
	char *o = malloc(3 * (len - i) + 1);
	if (o == NULL)
		return NULL;
	size_t n = 0;
	while (i < len) {
		size_t k = utf8_len(s + i, len - i);
		if (k == 0) {
			memcpy(o + n, "\xef\xbf\xbd", 3);
			n += 3;
			i++;
		} else {
			memcpy(o + n, s + i, k);
			n += k;
			i += k;
		}
	}
	o[n] = '\0';
	*outlen = n;
	return o;
}

/* The last EX_TAIL_LEN bytes of stderr.log as a JSON string, or NULL when
 * the file is missing or empty. */
static json_t *stderr_tail(const char *dir)
{
	char path[PATH_MAX];
	char *raw;
	size_t len, clen;
	int cut;
	if (path_in(path, sizeof path, dir, "stderr.log") != 0 ||
	    read_part(path, EX_TAIL_LEN, 1, &raw, &len, &cut) != 0)
		return NULL;
	char *clean = len > 0 ? utf8_clean(raw, len, cut, &clen) : NULL;
	free(raw);
	json_t *j = clean && clen > 0 ? json_stringn(clean, clen) : NULL;
	free(clean);
	return j;
}

/* htat-sim's invalid-setup report: the first line of stderr.log that is a
 * JSON object with a string "detail".  New reference or NULL. */
static json_t *invalid_setup(const char *dir)
{
	char path[PATH_MAX];
	char *raw;
	size_t len;
	int cut;
	if (path_in(path, sizeof path, dir, "stderr.log") != 0 ||
	    read_part(path, EX_HEAD_LEN, 0, &raw, &len, &cut) != 0)
		return NULL;
	json_t *found = NULL;
	for (char *line = raw; line < raw + len && found == NULL;) {
		char *nl = memchr(line, '\n', (size_t)(raw + len - line));
		size_t n = nl ? (size_t)(nl - line) : (size_t)(raw + len - line);
		json_t *j = n > 0 && line[0] == '{' ? json_loadb(line, n, 0, NULL) : NULL;
		if (json_is_object(j) && json_is_string(json_object_get(j, "detail")))
			found = j;
		else
			json_decref(j);
		line += n + 1;
	}
	free(raw);
	return found;
}

/* The last non-empty line of stderr.log, at most 160 bytes of it, into buf
 * (valid UTF-8); "" when there is none. */
static void last_line(const char *dir, char *buf, size_t size)
{
	buf[0] = '\0';
	json_t *t = stderr_tail(dir);
	const char *s = json_string_value(t);
	size_t n = s ? strlen(s) : 0;
	while (n > 0 && (s[n - 1] == '\n' || s[n - 1] == '\r' || s[n - 1] == ' '))
		n--;
	size_t b = n;
	while (b > 0 && s[b - 1] != '\n')
		b--;
	size_t m = n - b;
	if (m > 160) {
		m = 160;
		while (m > 0 && ((unsigned char)s[b + m] & 0xc0) == 0x80)
			m--; /* do not split a character */
	}
	if (m >= size)
		m = size - 1;
	if (m > 0)
		memcpy(buf, s + b, m);
	buf[m] = '\0';
	json_decref(t);
}

/* The signal's name, "SIGKILL", into buf; "" when the libc knows none. */
static void signal_name(int sig, char *buf, size_t size)
{
	const char *abbr = sigabbrev_np(sig);
	if (abbr)
		snprintf(buf, size, "SIG%s", abbr);
	else
		buf[0] = '\0';
}

/* 0 when summary s has every key metric of core's table (metric.h) with a
 * value of its type (a mission's metrics only in a mission's summary, so
 * not asked for), else -EINVAL with msg naming the ones missing. */
static int summary_complete(const json_t *s, char *msg)
{
	char names[160];
	size_t len = 0;
	int missing = 0, full = 0;
	names[0] = '\0';
	for (int i = 0; i < sim_metric_count(); i++) {
		const struct sim_metric *m = sim_metric_at(i);
		if (!m->key || m->mission)
			continue;
		const json_t *v = json_object_get(s, m->name);
		int good = m->type == SIM_METRIC_STRING ? json_is_string(v)
		           : m->type == SIM_METRIC_INT  ? json_is_integer(v)
		                                        : json_is_number(v);
		if (good)
			continue;
		size_t n = strlen(m->name) + (missing ? 2 : 0);
		if (!full && len + n + 5 < sizeof names)
			len += (size_t)snprintf(names + len, sizeof names - len, "%s%s", missing ? ", " : "", m->name);
		else if (!full) {
			len += (size_t)snprintf(names + len, sizeof names - len, ", ...");
			full = 1;
		}
		missing++;
	}
	if (missing == 0)
		return 0;
	return ex__fail(msg, -EINVAL, "out/summary.json: %d key metric%s of core's table missing or not %s: %s",
	                missing, missing == 1 ? "" : "s", missing == 1 ? "a value" : "values", names);
}

/* Load and check the results of a run that exited 0.  0 and both filled,
 * or -errno with msg saying what is wrong. */
static int load_results(const char *dir, json_t **summary, struct q_series **series, char *msg)
{
	char path[PATH_MAX];
	if (path_in(path, sizeof path, dir, "out/summary.json") != 0)
		return ex__fail(msg, -ENAMETOOLONG, "%s: path too long", dir);
	char *text;
	size_t tlen;
	int cut;
	int rrc = read_part(path, EX_SUMMARY_MAX + 1, 0, &text, &tlen, &cut);
	if (rrc == -EINVAL)
		return ex__fail(msg, rrc, "out/summary.json: not a regular file");
	if (rrc != 0)
		return ex__fail(msg, rrc == -ENOMEM ? rrc : -EIO, "out/summary.json: %s", strerror(-rrc));
	if (tlen > EX_SUMMARY_MAX) {
		free(text);
		return ex__fail(msg, -EINVAL, "out/summary.json: larger than %zu MiB", EX_SUMMARY_MAX >> 20);
	}
	json_error_t je;
	json_t *s = json_loadb(text, tlen, JSON_REJECT_DUPLICATES, &je);
	free(text);
	if (s == NULL)
		return ex__fail(msg, -EINVAL, "out/summary.json: %s", je.text);
	if (!json_is_object(s)) {
		json_decref(s);
		return ex__fail(msg, -EINVAL, "out/summary.json: not a JSON object");
	}
	if (summary_complete(s, msg) != 0) {
		json_decref(s);
		return -EINVAL;
	}
	char serr[BASE_ERR_LEN];
	struct q_series *q = NULL;
	const char *which = "out/series.bin";
	int rc = path_in(path, sizeof path, dir, which);
	if (rc == 0)
		rc = ex_series_bin_load(path, &q, serr);
	if (rc == -ENOENT) { /* a worker that writes series.csv only (older, or a Slurm node's) */
		which = "out/series.csv";
		rc = path_in(path, sizeof path, dir, which);
		if (rc == 0)
			rc = ex_series_load(path, &q, serr);
	}
	if (rc == -ENAMETOOLONG)
		snprintf(serr, sizeof serr, "path too long");
	if (rc != 0) {
		json_decref(s);
		return ex__fail(msg, rc, "%s: %s", which, serr);
	}
	*summary = s;
	*series = q;
	return 0;
}

/* The outcome of the run in dir that ended with status (see ex.h): 0 with
 * *summary and *series (the caller owns both: json_decref,
 * q_series_free); 1 with *error (json_decref); -EINVAL for a NULL
 * argument, -ENOMEM when the error object cannot be built. */
int ex_outcome_read(const char *dir, int status, json_t **summary, struct q_series **series, json_t **error)
{
	if (summary)
		*summary = NULL;
	if (series)
		*series = NULL;
	if (error)
		*error = NULL;
	if (dir == NULL || summary == NULL || series == NULL || error == NULL)
		return -EINVAL;
	char msg[BASE_ERR_LEN + 64], line[200];
	json_t *e = json_object();
	if (e == NULL)
		return -ENOMEM;
	int ok = 0;
	if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
		char why[BASE_ERR_LEN];
		if (load_results(dir, summary, series, why) == 0) {
			json_decref(e);
			return 0;
		}
		snprintf(msg, sizeof msg, "the worker exited 0 but its results are unusable: %s", why);
		ok = !json_object_set_new(e, "reason", json_string("bad_results")) &&
		     !json_object_set_new(e, "message", json_string(msg)) &&
		     !json_object_set_new(e, "exit_code", json_integer(0));
	} else if (WIFEXITED(status)) {
		int code = WEXITSTATUS(status);
		json_t *inv = code == 2 ? invalid_setup(dir) : NULL;
		ok = !json_object_set_new(e, "reason", json_string("nonzero_exit")) &&
		     !json_object_set_new(e, "exit_code", json_integer(code));
		if (inv) {
			ok = ok && !json_object_set(e, "message", json_object_get(inv, "detail"));
			json_t *field = json_object_get(inv, "field");
			if (json_is_string(field))
				ok = ok && !json_object_set(e, "field", field);
			json_decref(inv);
		} else {
			last_line(dir, line, sizeof line);
			if (line[0])
				snprintf(msg, sizeof msg, "the worker exited with status %d: %s", code, line);
			else
				snprintf(msg, sizeof msg, "the worker exited with status %d", code);
			ok = ok && !json_object_set_new(e, "message", json_string(msg));
		}
	} else if (WIFSIGNALED(status)) {
		int sig = WTERMSIG(status);
		char name[32];
		signal_name(sig, name, sizeof name);
		if (name[0])
			snprintf(msg, sizeof msg, "killed by signal %d (%s)", sig, name);
		else
			snprintf(msg, sizeof msg, "killed by signal %d", sig);
		ok = !json_object_set_new(e, "reason", json_string("signal")) &&
		     !json_object_set_new(e, "signal", json_integer(sig)) &&
		     !json_object_set_new(e, "message", json_string(msg));
	} else {
		snprintf(msg, sizeof msg, "the worker has not ended (wait status 0x%x)", (unsigned)status);
		ok = !json_object_set_new(e, "reason", json_string("nonzero_exit")) &&
		     !json_object_set_new(e, "message", json_string(msg));
	}
	json_t *tail = stderr_tail(dir);
	if (tail)
		ok = ok && !json_object_set_new(e, "stderr_tail", tail);
	if (!ok) {
		json_decref(e);
		return -ENOMEM;
	}
	*error = e;
	return 1;
}

/* Read out/NAME of dir, at most max bytes, into f (as it is, or gzip'd):
 * 1 when stored, 0 when the run did not write it, -errno with msg. */
static int read_kept(const char *dir, const char *name, size_t max, int gzip, struct q_file *f, char *msg)
{
	char path[PATH_MAX], rel[80];
	snprintf(rel, sizeof rel, "out/%s", name);
	if (path_in(path, sizeof path, dir, rel) != 0)
		return ex__fail(msg, -ENAMETOOLONG, "%s: path too long", rel);
	char *buf;
	size_t len;
	int cut;
	int rc = read_part(path, max + 1, 0, &buf, &len, &cut);
	if (rc == -ENOENT)
		return 0;
	if (rc == -EINVAL)
		return ex__fail(msg, rc, "%s: not a regular file", rel);
	if (rc != 0)
		return ex__fail(msg, rc == -ENOMEM ? rc : -EIO, "%s: %s", rel, strerror(-rc));
	if (len > max) {
		free(buf);
		return ex__fail(msg, -EINVAL, "%s: larger than %zu MiB", rel, max >> 20);
	}
	if (memchr(buf, '\0', len)) {
		free(buf);
		return ex__fail(msg, -EINVAL, "%s: contains a NUL byte", rel);
	}
	memset(f, 0, sizeof *f);
	snprintf(f->name, sizeof f->name, "%s", name);
	f->size = len;
	if (!gzip) {
		snprintf(f->encoding, sizeof f->encoding, "identity");
		f->body = (unsigned char *)buf;
		f->len = len;
		return 1;
	}
	char zerr[BASE_ERR_LEN];
	rc = q_gzip(buf, len, &f->body, &f->len, zerr);
	free(buf);
	if (rc != 0)
		return ex__fail(msg, -ENOMEM, "%s: %s", rel, zerr);
	snprintf(f->encoding, sizeof f->encoding, "gzip");
	return 1;
}

/* The files a done run keeps (ex.h). */
int ex_outcome_files(const char *dir, struct q_file **files, int *n, char *msg)
{
	static const struct {
		const char *name;
		size_t max;
		int gzip;
	} kept[] = {{"timeline.csv", EX_TIMELINE_MAX, 0}, {"model.osim", EX_MODEL_MAX, 1}};
	*files = NULL;
	*n = 0;
	struct q_file *f = calloc(sizeof kept / sizeof kept[0], sizeof *f);
	if (f == NULL)
		return ex__fail(msg, -ENOMEM, "out of memory");
	int k = 0, rc = 0;
	for (size_t i = 0; i < sizeof kept / sizeof kept[0] && rc >= 0; i++) {
		rc = read_kept(dir, kept[i].name, kept[i].max, kept[i].gzip, &f[k], msg);
		k += rc > 0;
	}
	if (rc < 0 || k == 0) {
		q_files_clear(f, k);
		free(f);
		return rc < 0 ? rc : 0;
	}
	*files = f;
	*n = k;
	return 0;
}

/* ex_outcome_read into *o, with the files of a done run; a negative
 * result, or a file refused, becomes "bad_results". */
void ex_outcome_from_dir(const char *dir, int status, struct ex_outcome *o)
{
	memset(o, 0, sizeof *o);
	int rc = ex_outcome_read(dir, status, &o->summary, &o->series, &o->error);
	if (rc < 0)
		o->error = json_pack("{s:s, s:s}", "reason", "bad_results", "message", strerror(-rc));
	char why[BASE_ERR_LEN];
	if (rc == 0 && ex_outcome_files(dir, &o->files, &o->nfiles, why) != 0) {
		char m[BASE_ERR_LEN + 64];
		snprintf(m, sizeof m, "the worker exited 0 but its results are unusable: %s", why);
		json_decref(o->summary);
		q_series_free(o->series);
		o->summary = NULL;
		o->series = NULL;
		o->error = json_pack("{s:s, s:s, s:i}", "reason", "bad_results", "message", m, "exit_code", 0);
		json_t *tail = stderr_tail(dir);
		if (tail && o->error)
			json_object_set_new(o->error, "stderr_tail", tail);
		else
			json_decref(tail);
		rc = 1;
	}
	o->ok = rc == 0;
}

/* Release what an outcome holds and zero it (see ex.h). */
void ex_outcome_clear(struct ex_outcome *o)
{
	json_decref(o->summary);
	json_decref(o->error);
	q_series_free(o->series);
	q_files_clear(o->files, o->nfiles);
	free(o->files);
	memset(o, 0, sizeof *o);
}

/* The unit of a series column from its name's last "_" suffix. */
static const char *unit_of(const char *name)
{
	static const char *const map[][2] = {{"s", "s"}, {"rad", "rad"}, {"deg", "deg"},
	                                     {"N", "N"}, {"Nm", "N m"},  {"Ncm", "N cm"}};
	const char *u = strrchr(name, '_');
	if (u == NULL)
		return "1";
	for (size_t i = 0; i < sizeof map / sizeof map[0]; i++)
		if (strcmp(u + 1, map[i][0]) == 0)
			return map[i][1];
	return "1";
}

/* A new series with n channels named from the header fields (NUL-separated
 * in hdr), each with room for rows values; NULL when out of memory. */
static struct q_series *series_new(char *hdr, int n, size_t rows)
{
	struct q_series *s = calloc(1, sizeof *s);
	if (s == NULL)
		return NULL;
	s->ch = calloc((size_t)n, sizeof *s->ch);
	if (s->ch == NULL) {
		free(s);
		return NULL;
	}
	s->nchannels = n;
	for (int c = 0; c < n; c++) {
		s->ch[c].name = strdup(hdr);
		s->ch[c].unit = strdup(unit_of(hdr));
		s->ch[c].values = malloc((rows ? rows : 1) * sizeof(double));
		if (s->ch[c].name == NULL || s->ch[c].unit == NULL || s->ch[c].values == NULL) {
			q_series_free(s);
			return NULL;
		}
		hdr += strlen(hdr) + 1;
	}
	return s;
}

/* Split the line [p, end) in place at commas (each becomes NUL); the
 * number of fields. */
static int split(char *p, char *end)
{
	int n = 1;
	for (; p < end; p++)
		if (*p == ',') {
			*p = '\0';
			n++;
		}
	*end = '\0';
	return n;
}

/* Parse a series.csv (see ex.h): a header line of channel names, the first
 * time_s, then one row of numbers per frame.  0 and *out (q_series_free),
 * -EIO when the file cannot be read, -EINVAL with the line and column of
 * the first problem, -ENOMEM. */
int ex_series_load(const char *path, struct q_series **out, char *err)
{
	if (path == NULL || out == NULL)
		return ex__fail(err, -EINVAL, "ex_series_load: NULL argument");
	*out = NULL;
	char *buf;
	size_t len;
	int cut;
	int rc = read_part(path, EX_SERIES_MAX, 0, &buf, &len, &cut);
	if (rc == -ENOMEM)
		return ex__fail(err, rc, "%s: out of memory", path);
	if (rc == -EINVAL)
		return ex__fail(err, -EIO, "%s: not a regular file", path);
	if (rc != 0)
		return ex__fail(err, -EIO, "%s: %s", path, strerror(-rc));
	if (len == EX_SERIES_MAX) {
		free(buf);
		return ex__fail(err, -EINVAL, "%s: larger than 1 GiB", path);
	}
	if (memchr(buf, '\0', len)) {
		free(buf);
		return ex__fail(err, -EINVAL, "%s: contains a NUL byte", path);
	}
	size_t lines = 0;
	for (size_t i = 0; i < len; i++)
		lines += buf[i] == '\n';
	if (lines >= INT_MAX) {
		free(buf);
		return ex__fail(err, -EINVAL, "%s: too many lines", path);
	}

	/* The header. */
	char *end = buf + len, *p = buf;
	char *nl = memchr(p, '\n', (size_t)(end - p));
	char *le = nl ? nl : end;
	if (le > p && le[-1] == '\r')
		le--;
	if (le == p) {
		free(buf);
		return ex__fail(err, -EINVAL, "%s: line 1: empty header", path);
	}
	char *hdr = p;
	int n = split(p, le);
	const char *f = hdr;
	for (int c = 0; c < n; f += strlen(f) + 1, c++) {
		if (f[0] == '\0') {
			free(buf);
			return ex__fail(err, -EINVAL, "%s: line 1, column %d: empty channel name", path, c + 1);
		}
		if (c == 0 && strcmp(f, "time_s") != 0) {
			rc = ex__fail(err, -EINVAL, "%s: line 1, column 1: the first channel is '%.64s', not time_s", path,
			          f);
			free(buf);
			return rc;
		}
	}
	struct q_series *s = series_new(hdr, n, lines);
	if (s == NULL) {
		free(buf);
		return ex__fail(err, -ENOMEM, "%s: out of memory", path);
	}

	/* The rows. */
	int row = 0, lineno = 1;
	p = nl ? nl + 1 : end;
	while (p < end) {
		lineno++;
		nl = memchr(p, '\n', (size_t)(end - p));
		le = nl ? nl : end;
		char *next = nl ? nl + 1 : end;
		if (le > p && le[-1] == '\r')
			le--;
		int m = split(p, le);
		if (m != n || le == p) {
			rc = ex__fail(err, -EINVAL, "%s: line %d: %d columns, the header has %d", path, lineno,
			          le == p ? 0 : m, n);
			goto bad;
		}
		f = p;
		for (int c = 0; c < n; f += strlen(f) + 1, c++) {
			/* strtod would skip leading blanks and take "" as nothing */
			char *e = (char *)f;
			double v = f[0] != '\0' && f[0] != ' ' && f[0] != '\t' ? strtod(f, &e) : NAN;
			if (e == f || *e != '\0' || !isfinite(v)) {
				rc = ex__fail(err, -EINVAL, "%s: line %d, column %d: '%.32s' is not a finite number", path,
				          lineno, c + 1, f);
				goto bad;
			}
			s->ch[c].values[row] = v;
		}
		row++;
		p = next;
	}
	s->nrows = row;
	free(buf);
	*out = s;
	return 0;
bad:
	q_series_free(s);
	free(buf);
	return rc;
}


/* series.bin (htat-sim run --series-bin; the format is described above
 * series_bin in daemon/htat-sim/cmd_run.c and in the README): limits. */
#define EX_BIN_HEAD 24
#define EX_BIN_CHANNELS_MAX 65536
#define EX_BIN_NAME_MAX 1024
#define EX_BIN_UNIT_MAX 32

/* The n-byte little-endian integer at p. */
static uint64_t get_le(const unsigned char *p, int n)
{
	uint64_t u = 0;
	for (int b = 0; b < n; b++)
		u |= (uint64_t)p[b] << (8 * b);
	return u;
}

/* A name or unit of series.bin: n bytes of valid UTF-8 with no control
 * character and no comma (what a series.csv header field can hold). */
static int bin_text_ok(const unsigned char *s, size_t n)
{
	for (size_t i = 0; i < n;) {
		size_t k = utf8_len(s + i, n - i);
		if (k == 0 || s[i] < 0x20 || s[i] == 0x7f || s[i] == ',')
			return 0;
		i += k;
	}
	return 1;
}

/* The counts of series.bin's header (its first EX_BIN_HEAD bytes, of a file
 * of size bytes), checked against the limits and the size: 0, or -EINVAL. */
static int bin_header(const unsigned char *buf, size_t size, uint64_t *nch, uint64_t *nr, uint64_t *off, char *err)
{
	if (size < EX_BIN_HEAD || memcmp(buf, "HTATSBIN", 8) != 0)
		return ex__fail(err, -EINVAL, "%s", size < EX_BIN_HEAD ? "shorter than its header" : "not a series.bin (magic)");
	uint64_t ver = get_le(buf + 8, 4);
	*nch = get_le(buf + 12, 4), *nr = get_le(buf + 16, 4), *off = get_le(buf + 20, 4);
	if (ver != 1)
		return ex__fail(err, -EINVAL, "version %llu, this htatd reads version 1", (unsigned long long)ver);
	if (*nch == 0 || *nch > EX_BIN_CHANNELS_MAX)
		return ex__fail(err, -EINVAL, "%llu channels (1..%d)", (unsigned long long)*nch, EX_BIN_CHANNELS_MAX);
	if (*nr > INT_MAX / 8)
		return ex__fail(err, -EINVAL, "%llu rows (at most %d)", (unsigned long long)*nr, INT_MAX / 8);
	if (*off < EX_BIN_HEAD + 3 * *nch || *off % 8 != 0 || *off > size)
		return ex__fail(err, -EINVAL, "data offset %llu (a multiple of 8 after the channel table, within %zu bytes)",
				(unsigned long long)*off, size);
	/* nch <= 2^16 and nr < 2^28: the product of bytes fits 64 bits */
	if (*nch * *nr * 8 != size - *off)
		return ex__fail(err, -EINVAL, "%zu bytes of values, %llu channels x %llu rows need %llu",
				size - (size_t)*off, (unsigned long long)*nch, (unsigned long long)*nr,
				(unsigned long long)(*nch * *nr * 8));
	return 0;
}

/* The channel table of series.bin (bytes EX_BIN_HEAD..off of buf) into s's
 * names and units.  0, or -EINVAL/-ENOMEM with err. */
static int bin_channels(const unsigned char *buf, size_t off, struct q_series *s, char *err)
{
	size_t p = EX_BIN_HEAD;
	for (int c = 0; c < s->nchannels; c++) {
		if (p + 2 > off)
			return ex__fail(err, -EINVAL, "channel %d: the channel table runs past the data offset", c);
		size_t nl = (size_t)get_le(buf + p, 2);
		if (nl == 0 || nl > EX_BIN_NAME_MAX || p + 2 + nl + 1 > off)
			return ex__fail(err, -EINVAL, "channel %d: name length %zu (1..%d, within the table)", c, nl,
					EX_BIN_NAME_MAX);
		const unsigned char *name = buf + p + 2;
		size_t ul = buf[p + 2 + nl];
		const unsigned char *unit = name + nl + 1;
		if (ul > EX_BIN_UNIT_MAX || p + 3 + nl + ul > off)
			return ex__fail(err, -EINVAL, "channel %d: unit length %zu (0..%d, within the table)", c, ul,
					EX_BIN_UNIT_MAX);
		if (!bin_text_ok(name, nl) || !bin_text_ok(unit, ul))
			return ex__fail(err, -EINVAL, "channel %d: the name or unit is not text (UTF-8, no control "
					"character or comma)", c);
		if (c == 0 && (nl != 6 || memcmp(name, "time_s", 6) != 0))
			return ex__fail(err, -EINVAL, "channel 0 is '%.*s', not time_s", (int)(nl < 64 ? nl : 64),
					(const char *)name);
		s->ch[c].name = strndup((const char *)name, nl);
		s->ch[c].unit = strndup((const char *)unit, ul);
		if (s->ch[c].name == NULL || s->ch[c].unit == NULL)
			return ex__fail(err, -ENOMEM, "out of memory");
		p += 3 + nl + ul;
	}
	if (off - p >= 8)
		return ex__fail(err, -EINVAL, "%zu bytes between the channel table and the data offset %zu (at most 7)",
				off - p, off);
	for (; p < off; p++)
		if (buf[p] != 0)
			return ex__fail(err, -EINVAL, "byte %zu: padding before the data is not zero", p);
	return 0;
}

/* A new series of nch channels of nr rows named by the table of buf (off
 * bytes, header included), its values still to be filled: 0 and *out, or
 * -EINVAL/-ENOMEM with err. */
static int bin_series(const unsigned char *buf, size_t off, uint64_t nch, uint64_t nr, struct q_series **out,
		      char *err)
{
	struct q_series *s = calloc(1, sizeof *s);
	if (s == NULL || (s->ch = calloc((size_t)nch, sizeof *s->ch)) == NULL) {
		free(s);
		return ex__fail(err, -ENOMEM, "out of memory");
	}
	s->nchannels = (int)nch;
	s->nrows = (int)nr;
	int rc = 0;
	for (int c = 0; c < s->nchannels && rc == 0; c++)
		if ((s->ch[c].values = malloc((size_t)(nr ? nr : 1) * sizeof(double))) == NULL)
			rc = ex__fail(err, -ENOMEM, "out of memory");
	if (rc == 0)
		rc = bin_channels(buf, off, s, err);
	if (rc != 0) {
		q_series_free(s);
		return rc;
	}
	*out = s;
	return 0;
}

/* s's values hold the file's value bytes as they are: into host doubles
 * (nothing to do on a little-endian host), each checked finite
 * (series.csv's rule).  0, or -EINVAL naming the row and channel. */
static int bin_values(struct q_series *s, char *err)
{
	size_t nr = (size_t)s->nrows;
	for (int c = 0; c < s->nchannels; c++) {
		double *v = s->ch[c].values;
#if !(defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__)
		for (size_t r = 0; r < nr; r++) {
			unsigned char b[8];
			memcpy(b, &v[r], 8);
			uint64_t u = get_le(b, 8);
			memcpy(&v[r], &u, sizeof u);
		}
#endif
		for (size_t r = 0; r < nr; r++)
			if (!isfinite(v[r]))
				return ex__fail(err, -EINVAL, "row %zu, channel %d (%.64s): not a finite number", r + 1, c,
						s->ch[c].name);
	}
	return 0;
}

/* Parse the len bytes of a series.bin (see ex.h). */
int ex_series_bin_parse(const void *data, size_t len, struct q_series **out, char *err)
{
	if (out == NULL || (data == NULL && len > 0))
		return ex__fail(err, -EINVAL, "ex_series_bin_parse: NULL argument");
	*out = NULL;
	const unsigned char *buf = data;
	uint64_t nch, nr, off;
	struct q_series *s = NULL;
	int rc = bin_header(buf, len, &nch, &nr, &off, err);
	if (rc == 0)
		rc = bin_series(buf, (size_t)off, nch, nr, &s, err);
	if (rc != 0)
		return rc;
	for (int c = 0; c < s->nchannels; c++)
		memcpy(s->ch[c].values, buf + off + (size_t)c * (size_t)nr * 8, (size_t)nr * 8);
	if ((rc = bin_values(s, err)) != 0) {
		q_series_free(s);
		return rc;
	}
	*out = s;
	return 0;
}

/* len bytes of fd at off into buf: 0, or -errno (-EIO when the file is
 * shorter than it said). */
static int pread_all(int fd, void *buf, size_t len, off_t off)
{
	size_t got = 0;
	while (got < len) {
		ssize_t r = pread(fd, (char *)buf + got, len - got, off + (off_t)got);
		if (r < 0 && errno == EINTR)
			continue;
		if (r <= 0)
			return r < 0 ? -errno : -EIO;
		got += (size_t)r;
	}
	return 0;
}

/* The values of s from fd at off, straight into each channel's values
 * (preadv, IOV_MAX channels a call; a short read is completed channel by
 * channel): 0, or -errno. */
static int bin_read_values(int fd, struct q_series *s, off_t off)
{
	size_t bytes = (size_t)s->nrows * 8;
	struct iovec iov[IOV_MAX];
	for (int c0 = 0; c0 < s->nchannels && bytes > 0;) {
		int n = s->nchannels - c0 < IOV_MAX ? s->nchannels - c0 : IOV_MAX;
		for (int i = 0; i < n; i++)
			iov[i] = (struct iovec){s->ch[c0 + i].values, bytes};
		ssize_t r = preadv(fd, iov, n, off);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0)
			return -errno;
		size_t got = (size_t)r;
		for (int i = 0; i < n; i++) {
			size_t have = got < bytes ? got : bytes;
			got -= have;
			int rc = have < bytes ? pread_all(fd, (char *)s->ch[c0 + i].values + have, bytes - have,
							  off + (off_t)((size_t)i * bytes + have))
					      : 0;
			if (rc != 0)
				return rc;
		}
		c0 += n;
		off += (off_t)((size_t)n * bytes);
	}
	return 0;
}

/* series.bin from the open fd (size bytes): the header and the table read
 * and checked, then the values read straight into the series, the one copy
 * of them.  0 and *out, or -E* with err. */
static int bin_read(int fd, size_t size, struct q_series **out, char *err)
{
	unsigned char head[EX_BIN_HEAD];
	uint64_t nch, nr, off;
	int rc = size < EX_BIN_HEAD ? 0 : pread_all(fd, head, EX_BIN_HEAD, 0);
	if (rc != 0)
		return ex__fail(err, -EIO, "%s", strerror(-rc));
	if ((rc = bin_header(head, size, &nch, &nr, &off, err)) != 0)
		return rc;
	unsigned char *table = malloc((size_t)off);
	if (table == NULL)
		return ex__fail(err, -ENOMEM, "out of memory");
	struct q_series *s = NULL;
	rc = pread_all(fd, table, (size_t)off, 0);
	if (rc != 0)
		rc = ex__fail(err, -EIO, "%s", strerror(-rc));
	else
		rc = bin_series(table, (size_t)off, nch, nr, &s, err);
	free(table);
	if (rc == 0 && (rc = bin_read_values(fd, s, (off_t)off)) != 0)
		rc = ex__fail(err, -EIO, "%s", strerror(-rc));
	if (rc == 0)
		rc = bin_values(s, err);
	if (rc != 0) {
		q_series_free(s);
		return rc;
	}
	*out = s;
	return 0;
}

/* Read and parse a series.bin (see ex.h). */
int ex_series_bin_load(const char *path, struct q_series **out, char *err)
{
	if (path == NULL || out == NULL)
		return ex__fail(err, -EINVAL, "ex_series_bin_load: NULL argument");
	*out = NULL;
	int fd = open(path, EX_OPEN_FLAGS);
	if (fd < 0 && errno == ELOOP)
		return ex__fail(err, -EIO, "%s: not a regular file (a symbolic link)", path);
	if (fd < 0)
		return ex__fail(err, errno == ENOENT ? -ENOENT : -EIO, "%s: %s", path, strerror(errno));
	struct stat st;
	char perr[BASE_ERR_LEN];
	int rc = fstat(fd, &st) != 0	       ? ex__fail(perr, -EIO, "%s", strerror(errno))
		 : !S_ISREG(st.st_mode)	       ? ex__fail(perr, -EIO, "not a regular file")
		 : (size_t)st.st_size >= EX_SERIES_MAX ? ex__fail(perr, -EINVAL, "larger than 1 GiB")
						       : bin_read(fd, (size_t)st.st_size, out, perr);
	close(fd);
	if (rc != 0)
		return ex__fail(err, rc, "%s: %s", path, perr);
	return 0;
}
