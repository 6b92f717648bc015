/*
 * htd_log.c -- htatd's levelled log on stderr and its allocation wrappers.
 *
 * The log level is the one piece of file-static state (daemon/ only, set
 * once at start-up).  Nothing here touches the database or HTTP.
 */
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "htd.h"

static enum htd_level log_level = HTD_LOG_INFO; /* messages above it are dropped */
static int log_journal;                          /* 1: stderr goes to journald */

/* Set the level and whether lines carry "<N>" prefixes (under systemd). */
void htd_log_init(enum htd_level level)
{
	log_level = level;
	log_journal = getenv("JOURNAL_STREAM") != NULL;
}

/* Parse a level's name: 0 and *out, or -1. */
int htd_log_parse_level(const char *s, enum htd_level *out)
{
	static const struct {
		const char *name;
		enum htd_level level;
	} levels[] = {{"error", HTD_LOG_ERROR}, {"warn", HTD_LOG_WARN}, {"info", HTD_LOG_INFO}, {"debug", HTD_LOG_DEBUG}};
	for (size_t i = 0; i < sizeof levels / sizeof levels[0]; i++)
		if (strcmp(s, levels[i].name) == 0) {
			*out = levels[i].level;
			return 0;
		}
	return -1;
}

static const char *level_name(enum htd_level l)
{
	switch (l) {
	case HTD_LOG_ERROR:
		return "error";
	case HTD_LOG_WARN:
		return "warn";
	case HTD_LOG_INFO:
		return "info";
	default:
		return "debug";
	}
}

static void vlog(enum htd_level level, const char *suffix, const char *fmt, va_list ap)
{
	char msg[2048];
	vsnprintf(msg, sizeof msg, fmt, ap);
	if (log_journal) {
		fprintf(stderr, "<%d>%s%s%s\n", (int)level, msg, suffix ? ": " : "", suffix ? suffix : "");
		return;
	}
	struct timespec ts;
	struct tm tm;
	char when[32];
	clock_gettime(CLOCK_REALTIME, &ts);
	gmtime_r(&ts.tv_sec, &tm);
	strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%S", &tm);
	fprintf(stderr, "%s.%03ldZ htatd %s: %s%s%s\n", when, ts.tv_nsec / 1000000, level_name(level), msg,
		suffix ? ": " : "", suffix ? suffix : "");
}

/* Log one line at level (dropped above the configured level). */
void htd_log(enum htd_level level, const char *fmt, ...)
{
	if (level > log_level)
		return;
	va_list ap;
	va_start(ap, fmt);
	vlog(level, NULL, fmt, ap);
	va_end(ap);
}

/* Log with strerror(errno) appended and exit(1). */
void htd_fatal(const char *fmt, ...)
{
	const char *e = strerror(errno);
	va_list ap;
	va_start(ap, fmt);
	vlog(HTD_LOG_ERROR, e, fmt, ap);
	va_end(ap);
	exit(1);
}

/* Log and exit(1). */
void htd_fatalx(const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	vlog(HTD_LOG_ERROR, NULL, fmt, ap);
	va_end(ap);
	exit(1);
}

static void oom(size_t n)
{
	fprintf(stderr, "htatd: out of memory allocating %zu bytes\n", n);
	abort();
}

/* malloc that never returns NULL; a zero size is a bug. */
void *htd_xmalloc(size_t n)
{
	if (n == 0)
		abort();
	void *p = malloc(n);
	if (!p)
		oom(n);
	return p;
}

/* calloc that never returns NULL and refuses an overflowing product. */
void *htd_xcalloc(size_t n, size_t size)
{
	if (n == 0 || size == 0 || n > (size_t)-1 / size)
		abort();
	void *p = calloc(n, size);
	if (!p)
		oom(n * size);
	return p;
}

/* realloc that never returns NULL; the old pointer is invalid afterwards. */
void *htd_xrealloc(void *p, size_t n)
{
	if (n == 0)
		abort();
	void *q = realloc(p, n);
	if (!q)
		oom(n);
	return q;
}

/* strdup that never returns NULL. */
char *htd_xstrdup(const char *s)
{
	char *p = strdup(s);
	if (!p)
		oom(strlen(s) + 1);
	return p;
}
