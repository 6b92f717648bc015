/*
 * sto.c -- tables of numbers: the OpenSim storage format (.sto/.mot), read
 * and written, and the .trc marker format, read.
 *
 * The readers take hostile input: every buffer grows on the heap (nothing
 * of fixed size is filled from the file), files above STO_MAX_BYTES are
 * refused, row and column counts are checked against the header where it
 * gives them, and only plain decimal numbers are accepted (NaN and Inf text,
 * hex floats and overflowing values are errors naming file:line:column).  A
 * .trc may leave a marker cell empty (the marker was not seen): that cell
 * becomes NaN; a .sto may not.  Numbers are read and written in the C
 * locale whatever the process's locale is.  The writer replaces its file
 * atomically (temporary file in the same directory, fsync, rename).
 *
 * This file knows nothing of models or activities (activity.c gives the
 * columns their meaning), prints nothing and keeps no state between calls.
 * Constructors return NULL with err filled and errno set to the magnitude
 * of the SIM_E* code (errno == -SIM_EPARSE, ...), as model.c does.
 */
#include "sim_int.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define STO_MAX_BYTES ((size_t)256 << 20) /* refuse inputs above 256 MiB */
#define TOK_SHOW 40                       /* bytes of a bad token quoted in messages */

/* ------------------------------------------------------------------------ */
/* tables                                                                    */
/* ------------------------------------------------------------------------ */

static char *dup_range(const char *s, size_t n)
{
	char *d = malloc(n + 1);
	if (d != NULL) {
		memcpy(d, s, n);
		d[n] = '\0';
	}
	return d;
}

/* New table, zeroed; labels (may be NULL: empty labels) are copied.  NULL
 * for negative sizes, more than INT_MAX cells (16 GiB) or out of memory. */
struct sim_table *sim_table_new(int ncols, int nrows, const char *const *labels)
{
	if (ncols < 0 || nrows < 0)
		return NULL;
	size_t cells = (size_t)ncols * (size_t)nrows;
	if (ncols > 0 && cells / (size_t)ncols != (size_t)nrows)
		return NULL;
	if (cells > (size_t)INT_MAX)
		return NULL;
	struct sim_table *t = calloc(1, sizeof(*t));
	if (t == NULL)
		return NULL;
	t->ncols = ncols;
	t->nrows = nrows;
	t->labels = calloc(ncols > 0 ? (size_t)ncols : 1, sizeof(char *));
	t->data = calloc(cells > 0 ? cells : 1, sizeof(double));
	if (t->labels == NULL || t->data == NULL) {
		sim_table_free(t);
		return NULL;
	}
	for (int i = 0; i < ncols; i++) {
		const char *l = labels != NULL && labels[i] != NULL ? labels[i] : "";
		t->labels[i] = dup_range(l, strlen(l));
		if (t->labels[i] == NULL) {
			sim_table_free(t);
			return NULL;
		}
	}
	return t;
}

/* Free a table and everything it owns; NULL is a no-op. */
void sim_table_free(struct sim_table *t)
{
	if (t == NULL)
		return;
	if (t->labels != NULL)
		for (int i = 0; i < t->ncols; i++)
			free(t->labels[i]);
	free(t->labels);
	free(t->data);
	free(t->header);
	free(t);
}

/* Index of the first column labelled exactly `label`, or -1. */
int sim_table_col(const struct sim_table *t, const char *label)
{
	if (t == NULL || label == NULL || t->labels == NULL)
		return -1;
	for (int i = 0; i < t->ncols; i++)
		if (t->labels[i] != NULL && strcmp(t->labels[i], label) == 0)
			return i;
	return -1;
}

/* ------------------------------------------------------------------------ */
/* growable buffers                                                          */
/* ------------------------------------------------------------------------ */

struct sbuf {
	char *p;    /* NUL-terminated when len > 0 */
	size_t len; /* bytes used, excluding the NUL */
	size_t cap; /* bytes allocated */
	bool oom;   /* an append failed */
};

static bool sbuf_reserve(struct sbuf *b, size_t extra)
{
	if (b->oom)
		return false;
	if (extra > SIZE_MAX - b->len - 1) {
		b->oom = true;
		return false;
	}
	size_t need = b->len + extra + 1;
	if (need <= b->cap)
		return true;
	size_t cap = b->cap > 0 ? b->cap : 256;
	while (cap < need)
		cap = cap > SIZE_MAX / 2 ? need : cap * 2;
	char *p = realloc(b->p, cap);
	if (p == NULL) {
		b->oom = true;
		return false;
	}
	b->p = p;
	b->cap = cap;
	return true;
}

static void sbuf_add(struct sbuf *b, const char *s, size_t n)
{
	if (!sbuf_reserve(b, n))
		return;
	memcpy(b->p + b->len, s, n);
	b->len += n;
	b->p[b->len] = '\0';
}

static void sbuf_printf(struct sbuf *b, const char *fmt, ...)
#if defined(__GNUC__)
	__attribute__((format(printf, 2, 3)))
#endif
	;
static void sbuf_printf(struct sbuf *b, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(NULL, 0, fmt, ap);
	va_end(ap);
	if (n < 0 || !sbuf_reserve(b, (size_t)n)) {
		b->oom = true;
		return;
	}
	va_start(ap, fmt);
	vsnprintf(b->p + b->len, (size_t)n + 1, fmt, ap);
	va_end(ap);
	b->len += (size_t)n;
}

/* A growing array of doubles (the cells) and of strings (the labels). */
struct dvec {
	double *v;
	size_t n, cap;
};

static bool dvec_push(struct dvec *d, double x)
{
	if (d->n == d->cap) {
		size_t cap = d->cap > 0 ? d->cap * 2 : 1024;
		if (cap > SIZE_MAX / sizeof(double))
			return false;
		double *v = realloc(d->v, cap * sizeof(double));
		if (v == NULL)
			return false;
		d->v = v;
		d->cap = cap;
	}
	d->v[d->n++] = x;
	return true;
}

struct svec {
	char **v;
	size_t n, cap;
};

static bool svec_push(struct svec *s, const char *p, size_t n)
{
	if (s->n == s->cap) {
		size_t cap = s->cap > 0 ? s->cap * 2 : 64;
		if (cap > SIZE_MAX / sizeof(char *))
			return false;
		char **v = realloc(s->v, cap * sizeof(char *));
		if (v == NULL)
			return false;
		s->v = v;
		s->cap = cap;
	}
	char *d = dup_range(p, n);
	if (d == NULL)
		return false;
	s->v[s->n++] = d;
	return true;
}

static void svec_free(struct svec *s)
{
	for (size_t i = 0; i < s->n; i++)
		free(s->v[i]);
	free(s->v);
	s->v = NULL;
	s->n = s->cap = 0;
}

/* Duplicate names (column labels, markers) are found by sorting, not by
 * comparing each name with every earlier one: that took 95,000 labels 21 s
 * on htatd's event loop (issue 24).  A span is a name of n bytes and the
 * position i of its column; first_dup answers what the pairwise loop did. */
struct span {
	const char *b;
	size_t n, i;
};

static int span_cmp(const void *pa, const void *pb)
{
	const struct span *a = pa, *b = pb;
	int c = memcmp(a->b, b->b, a->n < b->n ? a->n : b->n);
	if (c != 0)
		return c;
	if (a->n != b->n)
		return a->n < b->n ? -1 : 1;
	return a->i < b->i ? -1 : a->i > b->i;
}

/* The span with the lowest position whose name equals that of a span of a
 * lower position, or NULL when all n names differ.  Sorts s (by name, then
 * position): O(n log n) whatever the names. */
static const struct span *first_dup(struct span *s, size_t n)
{
	const struct span *d = NULL;
	if (n < 2)
		return NULL;
	qsort(s, n, sizeof(*s), span_cmp);
	for (size_t k = 1; k < n; k++)
		if (s[k].n == s[k - 1].n && memcmp(s[k].b, s[k - 1].b, s[k].n) == 0 && (d == NULL || s[k].i < d->i))
			d = &s[k];
	return d;
}

/* A growing array of spans; false when out of memory. */
struct spanv {
	struct span *v;
	size_t n, cap;
};

static bool spanv_push(struct spanv *s, const char *b, size_t n, size_t i)
{
	if (s->n == s->cap) {
		size_t cap = s->cap > 0 ? s->cap * 2 : 64;
		if (cap > SIZE_MAX / sizeof(struct span))
			return false;
		struct span *v = realloc(s->v, cap * sizeof(struct span));
		if (v == NULL)
			return false;
		s->v = v;
		s->cap = cap;
	}
	s->v[s->n++] = (struct span){.b = b, .n = n, .i = i};
	return true;
}

/* ------------------------------------------------------------------------ */
/* lines, fields, numbers                                                    */
/* ------------------------------------------------------------------------ */

/* A cursor over NUL-terminated text of known length (no NUL inside). */
struct cursor {
	const char *s, *end; /* next unread byte, end of the text */
	const char *name;    /* the file name for messages */
	int line;            /* number of the line last returned, 1-based */
	const char *lb, *le; /* that line: [lb, le), no '\n', trailing '\r' removed */
};

static bool next_line(struct cursor *c)
{
	if (c->s >= c->end)
		return false;
	const char *nl = memchr(c->s, '\n', (size_t)(c->end - c->s));
	c->lb = c->s;
	c->le = nl != NULL ? nl : c->end;
	c->s = nl != NULL ? nl + 1 : c->end;
	if (c->le > c->lb && c->le[-1] == '\r')
		c->le--;
	c->line++;
	return true;
}

static bool is_ws(char ch)
{
	return ch == ' ' || ch == '\t' || ch == '\r' || ch == '\v' || ch == '\f';
}

static void trim(const char **b, const char **e)
{
	while (*b < *e && is_ws(**b))
		(*b)++;
	while (*e > *b && is_ws((*e)[-1]))
		(*e)--;
}

static bool blank(const char *b, const char *e)
{
	trim(&b, &e);
	return b == e;
}

/* Next whitespace-separated token of [*p, e): false at the end. */
static bool next_token(const char **p, const char *e, const char **tb, const char **te)
{
	const char *s = *p;
	while (s < e && is_ws(*s))
		s++;
	if (s >= e)
		return false;
	*tb = s;
	while (s < e && !is_ws(*s))
		s++;
	*te = s;
	*p = s;
	return true;
}

/* Next tab-separated field of [*p, e) (trimmed of other blanks); *p is set
 * past the tab, or to NULL after the last field.  False when none is left. */
static bool next_field(const char **p, const char *e, const char **fb, const char **fe)
{
	if (*p == NULL)
		return false;
	const char *s = *p;
	const char *tab = memchr(s, '\t', (size_t)(e - s));
	const char *fend = tab != NULL ? tab : e;
	*fb = s;
	*fe = fend;
	while (*fb < *fe && (**fb == ' ' || **fb == '\r'))
		(*fb)++;
	while (*fe > *fb && ((*fe)[-1] == ' ' || (*fe)[-1] == '\r'))
		(*fe)--;
	*p = tab != NULL ? tab + 1 : NULL;
	return true;
}

enum numrc { NUM_OK = 0, NUM_SYNTAX = -1, NUM_NONFINITE = -2, NUM_RANGE = -3 };

static bool is_digit(char ch)
{
	return ch >= '0' && ch <= '9';
}

static bool word_ci(const char *b, const char *e, const char *w)
{
	size_t n = strlen(w);
	if ((size_t)(e - b) != n)
		return false;
	for (size_t i = 0; i < n; i++) {
		char ch = b[i];
		if (ch >= 'A' && ch <= 'Z')
			ch = (char)(ch - 'A' + 'a');
		if (ch != w[i])
			return false;
	}
	return true;
}

/* Parse [b, e) as a plain decimal number: [+-] digits [. digits] [e [+-]
 * digits] (a leading or trailing point allowed).  The byte at e must not
 * continue a number (it is a blank, a tab, a newline or the final NUL),
 * which strtod() relies on. */
static enum numrc parse_number(const char *b, const char *e, double *out)
{
	const char *s = b;
	if (s < e && (*s == '+' || *s == '-'))
		s++;
	if (word_ci(s, e, "nan") || word_ci(s, e, "inf") || word_ci(s, e, "infinity") ||
	    (e - s > 3 && word_ci(s, s + 3, "nan") && s[3] == '('))
		return NUM_NONFINITE;
	int digits = 0;
	while (s < e && is_digit(*s))
		s++, digits++;
	if (s < e && *s == '.') {
		s++;
		while (s < e && is_digit(*s))
			s++, digits++;
	}
	if (digits == 0)
		return NUM_SYNTAX;
	if (s < e && (*s == 'e' || *s == 'E')) {
		s++;
		if (s < e && (*s == '+' || *s == '-'))
			s++;
		int ed = 0;
		while (s < e && is_digit(*s))
			s++, ed++;
		if (ed == 0)
			return NUM_SYNTAX;
	}
	if (s != e)
		return NUM_SYNTAX;
	char *endp;
	errno = 0;
	double v = strtod(b, &endp);
	if (endp != e)
		return NUM_SYNTAX;
	if (!isfinite(v) || (errno == ERANGE && fabs(v) > 1.0))
		return NUM_RANGE;
	*out = v;
	return NUM_OK;
}

/* Message for a number that failed to parse at line:column. */
static int number_error(char *err, const struct cursor *c, const char *b, const char *e, enum numrc rc,
			const char *what)
{
	int col = (int)(b - c->lb) + 1;
	int n = (int)(e - b) > TOK_SHOW ? TOK_SHOW : (int)(e - b);
	const char *why = rc == NUM_NONFINITE ? "NaN or Inf is not allowed"
			  : rc == NUM_RANGE   ? "number out of range"
					      : "not a number";
	return sim_error(err, SIM_EPARSE, "%s:%d:%d: %s: %s '%.*s%s'", c->name, c->line, col, what, why, n, b,
			 (int)(e - b) > TOK_SHOW ? "..." : "");
}

/* Strict integer value of a header key (0 .. INT_MAX). */
static bool parse_count(const char *b, const char *e, int *out)
{
	trim(&b, &e);
	if (b == e || (e - b) > 10)
		return false;
	long long v = 0;
	for (const char *s = b; s < e; s++) {
		if (!is_digit(*s))
			return false;
		v = v * 10 + (*s - '0');
	}
	if (v > INT_MAX)
		return false;
	*out = (int)v;
	return true;
}

/* The whole text, NUL-terminated, with a check for NUL bytes inside. */
static int check_text(const char *text, size_t len, const char *name, char *err)
{
	if (len > STO_MAX_BYTES)
		return sim_error(err, SIM_EINVAL, "%s: larger than the %zu MiB limit", name, STO_MAX_BYTES >> 20);
	const char *z = memchr(text, '\0', len);
	if (z != NULL) {
		int line = 1, col = 1;
		for (const char *s = text; s < z; s++) {
			if (*s == '\n')
				line++, col = 1;
			else
				col++;
		}
		return sim_error(err, SIM_EPARSE, "%s:%d:%d: NUL byte in a text file", name, line, col);
	}
	return 0;
}

static struct sim_table *fail_null(int rc)
{
	errno = -rc;
	return NULL;
}

/* Read a whole file (at most STO_MAX_BYTES) into a NUL-terminated heap buffer. */
static int slurp(const char *path, char **out, size_t *len, char *err)
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0)
		return sim_error(err, SIM_EIO, "%s: %s", path, strerror(errno));
	struct stat st;
	if (fstat(fd, &st) != 0) {
		int e = errno;
		close(fd);
		return sim_error(err, SIM_EIO, "%s: %s", path, strerror(e));
	}
	if (S_ISDIR(st.st_mode)) {
		close(fd);
		return sim_error(err, SIM_EIO, "%s: is a directory", path);
	}
	if (S_ISREG(st.st_mode) && (uintmax_t)st.st_size > STO_MAX_BYTES) {
		close(fd);
		return sim_error(err, SIM_EINVAL, "%s: larger than the %zu MiB limit", path, STO_MAX_BYTES >> 20);
	}
	size_t cap = S_ISREG(st.st_mode) ? (size_t)st.st_size + 1 : 65536, n = 0;
	char *buf = malloc(cap);
	if (buf == NULL) {
		close(fd);
		return sim_error(err, SIM_ENOMEM, "%s: out of memory", path);
	}
	for (;;) {
		if (n + 1 >= cap) {
			if (cap > STO_MAX_BYTES + 1) {
				free(buf);
				close(fd);
				return sim_error(err, SIM_EINVAL, "%s: larger than the %zu MiB limit", path,
						 STO_MAX_BYTES >> 20);
			}
			char *nb = realloc(buf, cap * 2);
			if (nb == NULL) {
				free(buf);
				close(fd);
				return sim_error(err, SIM_ENOMEM, "%s: out of memory", path);
			}
			buf = nb;
			cap *= 2;
		}
		ssize_t r = read(fd, buf + n, cap - n - 1);
		if (r < 0 && errno == EINTR)
			continue;
		if (r < 0) {
			int e = errno;
			free(buf);
			close(fd);
			return sim_error(err, SIM_EIO, "%s: read: %s", path, strerror(e));
		}
		if (r == 0)
			break;
		n += (size_t)r;
		if (n > STO_MAX_BYTES) {
			free(buf);
			close(fd);
			return sim_error(err, SIM_EINVAL, "%s: larger than the %zu MiB limit", path, STO_MAX_BYTES >> 20);
		}
	}
	close(fd);
	buf[n] = '\0';
	*out = buf;
	*len = n;
	return 0;
}

static const char *base_name(const char *path)
{
	const char *s = strrchr(path, '/');
	return s != NULL ? s + 1 : path;
}

/* Copy at most SIM_NAME_LEN - 1 bytes of [b, e) into name, not cutting a
 * UTF-8 sequence. */
static void set_name(char name[SIM_NAME_LEN], const char *b, const char *e)
{
	size_t n = (size_t)(e - b);
	if (n > SIM_NAME_LEN - 1) {
		n = SIM_NAME_LEN - 1;
		while (n > 0 && ((unsigned char)b[n] & 0xC0) == 0x80)
			n--;
	}
	memcpy(name, b, n);
	name[n] = '\0';
}

/* Build the table from the parsed pieces (the cells and labels move in). */
static struct sim_table *make_table(struct svec *labels, struct dvec *cells, int nrows, struct sbuf *header,
				    int in_degrees, const char *name, char *err)
{
	struct sim_table *t = calloc(1, sizeof(*t));
	if (t == NULL) {
		svec_free(labels);
		free(cells->v);
		free(header->p);
		return fail_null(sim_error(err, SIM_ENOMEM, "%s: out of memory", name));
	}
	t->ncols = (int)labels->n;
	t->nrows = nrows;
	t->labels = labels->v;
	labels->v = NULL;
	labels->n = labels->cap = 0;
	t->data = cells->v != NULL ? cells->v : calloc(1, sizeof(double));
	cells->v = NULL;
	t->header = header->len > 0 ? header->p : NULL;
	if (header->len == 0)
		free(header->p);
	header->p = NULL;
	t->in_degrees = in_degrees;
	if (t->data == NULL) {
		sim_table_free(t);
		return fail_null(sim_error(err, SIM_ENOMEM, "%s: out of memory", name));
	}
	return t;
}

/* Runs fn with the C numeric locale of this thread (strtod, printf). */
struct c_locale {
	locale_t c, old;
};

static void c_locale_enter(struct c_locale *l)
{
	l->c = newlocale(LC_NUMERIC_MASK, "C", (locale_t)0);
	l->old = l->c != (locale_t)0 ? uselocale(l->c) : (locale_t)0;
}

static void c_locale_leave(struct c_locale *l)
{
	if (l->c != (locale_t)0) {
		uselocale(l->old);
		freelocale(l->c);
	}
}

/* ------------------------------------------------------------------------ */
/* .sto / .mot                                                               */
/* ------------------------------------------------------------------------ */

static bool key_is(const char *b, const char *e, const char *key, const char **val)
{
	size_t n = strlen(key);
	if ((size_t)(e - b) < n || memcmp(b, key, n) != 0)
		return false;
	*val = b + n;
	return true;
}

/* What the header says about the table. */
struct sto_hdr {
	char tname[SIM_NAME_LEN];
	int nrows, ncols, in_degrees, version, have_deg;
};

/* The length of a token shown in a message. */
#define SHOWN(b, e) (int)((e) - (b) > TOK_SHOW ? TOK_SHOW : (e) - (b))

/* One "key=value" line of the header, or an extra line kept in header. */
static int sto_header_line(struct cursor *c, const char *b, const char *e, struct sto_hdr *h, struct sbuf *header,
			   char *err)
{
	const char *v, *name = c->name;
	if (key_is(b, e, "version=", &v)) {
		if (h->version >= 0 || !parse_count(v, e, &h->version) || h->version < 1 || h->version > 3)
			return sim_error(err, SIM_EPARSE, "%s:%d:1: version: expected 1 (or 2, 3), got '%.*s'", name,
					 c->line, SHOWN(b, e), b);
	} else if (key_is(b, e, "nRows=", &v)) {
		if (h->nrows >= 0 || !parse_count(v, e, &h->nrows))
			return sim_error(err, SIM_EPARSE, "%s:%d:1: nRows: expected one count >= 0, got '%.*s'", name,
					 c->line, SHOWN(b, e), b);
	} else if (key_is(b, e, "nColumns=", &v)) {
		if (h->ncols >= 0 || !parse_count(v, e, &h->ncols) || h->ncols < 1)
			return sim_error(err, SIM_EPARSE, "%s:%d:1: nColumns: expected one count >= 1, got '%.*s'", name,
					 c->line, SHOWN(b, e), b);
	} else if (key_is(b, e, "inDegrees=", &v)) {
		const char *vb = v, *ve = e;
		trim(&vb, &ve);
		if (h->have_deg || !(word_ci(vb, ve, "yes") || word_ci(vb, ve, "no")))
			return sim_error(err, SIM_EPARSE, "%s:%d:1: inDegrees: expected one 'yes' or 'no', got '%.*s'",
					 name, c->line, SHOWN(b, e), b);
		h->have_deg = 1;
		h->in_degrees = word_ci(vb, ve, "yes");
	} else {
		if (header->len > 0)
			sbuf_add(header, "\n", 1);
		sbuf_add(header, b, (size_t)(e - b));
	}
	return 0;
}

/* The header, up to and including "endheader". */
static int sto_header(struct cursor *c, struct sto_hdr *h, struct sbuf *header, char *err)
{
	bool ended = false;
	while (!ended && next_line(c)) {
		const char *b = c->lb, *e = c->le;
		trim(&b, &e);
		if (c->line == 1 && memchr(b, '=', (size_t)(e - b)) == NULL) {
			if (e - b != 9 || memcmp(b, "endheader", 9) != 0) {
				set_name(h->tname, b, e);
				continue;
			}
		}
		if (b == e)
			continue;
		if (e - b == 9 && memcmp(b, "endheader", 9) == 0) {
			ended = true;
			break;
		}
		int rc = sto_header_line(c, b, e, h, header, err);
		if (rc != 0)
			return rc;
	}
	if (header->oom)
		return sim_error(err, SIM_ENOMEM, "%s: out of memory", c->name);
	if (!ended)
		return sim_error(err, SIM_EPARSE, "%s:%d: no 'endheader' line", c->name, c->line);
	return 0;
}

/* The column labels: tab-separated if the line has a tab, else
 * blank-separated; the first must be "time". */
static int sto_labels(struct cursor *c, const struct sto_hdr *h, struct svec *labels, char *err)
{
	const char *name = c->name;
	bool have_labels = false;
	while (next_line(c)) {
		if (blank(c->lb, c->le))
			continue;
		have_labels = true;
		const char *b = c->lb, *e = c->le;
		trim(&b, &e);
		bool tabs = memchr(b, '\t', (size_t)(e - b)) != NULL;
		const char *p = b, *fb, *fe;
		/* The first error of the scan wins; a duplicate is one too, found
		 * after the scan among the labels before the other error's column
		 * (first_dup), so the message is the one a pairwise check gives. */
		enum { LAB_OK, LAB_EMPTY, LAB_TIME, LAB_NOMEM } bad = LAB_OK;
		const char *bb = NULL, *be = NULL;
		struct spanv seen = {0};
		while (tabs ? next_field(&p, e, &fb, &fe) : next_token(&p, e, &fb, &fe)) {
			bb = fb;
			be = fe;
			if (fb == fe) {
				bad = LAB_EMPTY;
				break;
			}
			if (labels->n == 0 && !word_ci(fb, fe, "time")) {
				bad = LAB_TIME;
				break;
			}
			if (!spanv_push(&seen, labels->n == 0 ? "time" : fb, labels->n == 0 ? 4 : (size_t)(fe - fb),
			                labels->n) ||
			    labels->n >= (size_t)INT_MAX ||
			    !svec_push(labels, labels->n == 0 ? "time" : fb, labels->n == 0 ? 4 : (size_t)(fe - fb))) {
				bad = LAB_NOMEM;
				break;
			}
		}
		const struct span *d = first_dup(seen.v, seen.n);
		int rc = 0;
		if (d != NULL)
			rc = sim_error(err, SIM_EPARSE, "%s:%d:%d: duplicate column label '%.*s'", name, c->line,
			               (int)(d->b - c->lb) + 1, SHOWN(d->b, d->b + d->n), d->b);
		else if (bad == LAB_EMPTY)
			rc = sim_error(err, SIM_EPARSE, "%s:%d:%d: empty column label (column %zu)", name, c->line,
			               (int)(bb - c->lb) + 1, labels->n + 1);
		else if (bad == LAB_TIME)
			rc = sim_error(err, SIM_EPARSE, "%s:%d:%d: the first column must be 'time', got '%.*s'", name,
			               c->line, (int)(bb - c->lb) + 1, SHOWN(bb, be), bb);
		else if (bad == LAB_NOMEM)
			rc = sim_error(err, SIM_ENOMEM, "%s: out of memory", name);
		free(seen.v);
		if (rc != 0)
			return rc;
		break;
	}
	if (!have_labels)
		return sim_error(err, SIM_EPARSE, "%s:%d: no column labels after 'endheader'", name, c->line);
	if (h->ncols >= 0 && (size_t)h->ncols != labels->n)
		return sim_error(err, SIM_EPARSE, "%s:%d: nColumns=%d but the label line has %zu labels", name, c->line,
				 h->ncols, labels->n);
	return 0;
}

/* The rows of numbers, ncols each, into cells; their count in *nrows. */
static int sto_rows(struct cursor *c, const struct sto_hdr *h, int ncols, struct dvec *cells, int *nrows, char *err)
{
	const char *name = c->name;
	*nrows = 0;
	while (next_line(c)) {
		if (blank(c->lb, c->le))
			continue;
		if (h->nrows >= 0 && *nrows >= h->nrows)
			return sim_error(err, SIM_EPARSE, "%s:%d:1: more data rows than nRows=%d", name, c->line, h->nrows);
		const char *p = c->lb, *tb, *te;
		int k = 0;
		while (next_token(&p, c->le, &tb, &te)) {
			if (k >= ncols)
				return sim_error(err, SIM_EPARSE, "%s:%d:%d: more than the %d values of the label line",
						 name, c->line, (int)(tb - c->lb) + 1, ncols);
			double v;
			enum numrc nr = parse_number(tb, te, &v);
			if (nr != NUM_OK) {
				char what[64];
				snprintf(what, sizeof what, "column %d", k + 1);
				return number_error(err, c, tb, te, nr, what);
			}
			if (!dvec_push(cells, v))
				return sim_error(err, SIM_ENOMEM, "%s: out of memory", name);
			k++;
		}
		if (k < ncols)
			return sim_error(err, SIM_EPARSE, "%s:%d:%d: %d values, the label line has %d", name, c->line,
					 (int)(c->le - c->lb) + 1, k, ncols);
		(*nrows)++;
	}
	if (h->nrows >= 0 && *nrows != h->nrows)
		return sim_error(err, SIM_EPARSE, "%s:%d: nRows=%d but %d data rows", name, c->line, h->nrows, *nrows);
	return 0;
}

/* The parser proper; text is NUL-terminated at text[len]. */
static struct sim_table *sto_parse(const char *text, size_t len, const char *name, char *err)
{
	struct cursor c = {.s = text, .end = text + len, .name = name, .line = 0};
	struct sbuf header = {0};
	struct svec labels = {0};
	struct dvec cells = {0};
	struct sto_hdr h = {.tname = "", .nrows = -1, .ncols = -1, .version = -1};
	int nrows = 0;
	int rc = sto_header(&c, &h, &header, err);
	if (rc == 0)
		rc = sto_labels(&c, &h, &labels, err);
	if (rc == 0)
		rc = sto_rows(&c, &h, (int)labels.n, &cells, &nrows, err);
	if (rc != 0) {
		svec_free(&labels);
		free(cells.v);
		free(header.p);
		return fail_null(rc);
	}
	struct sim_table *t = make_table(&labels, &cells, nrows, &header, h.in_degrees, name, err);
	if (t != NULL)
		memcpy(t->name, h.tname, sizeof h.tname);
	return t;
}

/* Parse .sto/.mot text of len bytes (need not be NUL-terminated); name is
 * used in messages ("file:line:column: ...").  New table (sim_table_free)
 * or NULL with errno = -SIM_EPARSE (malformed), -SIM_EINVAL (too large or
 * NULL text), -SIM_ENOMEM. */
struct sim_table *sim_sto_parse(const char *text, size_t len, const char *name, char *err)
{
	if (name == NULL)
		name = "<input>";
	if (text == NULL)
		return fail_null(sim_error(err, SIM_EINVAL, "%s: no text", name));
	int rc = check_text(text, len, name, err);
	if (rc != 0)
		return fail_null(rc);
	char *copy = dup_range(text, len);
	if (copy == NULL)
		return fail_null(sim_error(err, SIM_ENOMEM, "%s: out of memory", name));
	struct c_locale loc;
	c_locale_enter(&loc);
	struct sim_table *t = sto_parse(copy, len, name, err);
	int e = errno;
	c_locale_leave(&loc);
	free(copy);
	errno = e;
	return t;
}

/* Read a whole file, check it is text, and parse it with parser in the C
 * locale; NULL with errno set as the parser sets it. */
static struct sim_table *read_file(const char *path,
				   struct sim_table *(*parser)(const char *, size_t, const char *, char *), char *err)
{
	if (path == NULL)
		return fail_null(sim_error(err, SIM_EINVAL, "path: NULL"));
	char *buf = NULL;
	size_t len = 0;
	int rc = slurp(path, &buf, &len, err);
	if (rc != 0)
		return fail_null(rc);
	rc = check_text(buf, len, path, err);
	if (rc != 0) {
		free(buf);
		return fail_null(rc);
	}
	struct c_locale loc;
	c_locale_enter(&loc);
	struct sim_table *t = parser(buf, len, path, err);
	int e = errno;
	c_locale_leave(&loc);
	free(buf);
	errno = e;
	return t;
}

/* Read and parse a .sto/.mot file: as sim_sto_parse(), plus SIM_EIO when
 * the file cannot be read. */
struct sim_table *sim_sto_read(const char *path, char *err)
{
	return read_file(path, sto_parse, err);
}

static bool reserved_header_line(const char *b, const char *e)
{
	const char *v;
	return key_is(b, e, "version=", &v) || key_is(b, e, "nRows=", &v) || key_is(b, e, "nColumns=", &v) ||
	       key_is(b, e, "inDegrees=", &v) || (e - b == 9 && memcmp(b, "endheader", 9) == 0);
}

/* Check a table for writing: labels, header lines, finite values. */
static int check_writable(const struct sim_table *t, const char *path, char *err)
{
	if (t == NULL || t->ncols < 1 || t->nrows < 0 || t->labels == NULL || (t->nrows > 0 && t->data == NULL))
		return sim_error(err, SIM_EINVAL, "%s: table: no columns", path);
	if (strpbrk(t->name, "\n\r=") != NULL)
		return sim_error(err, SIM_EINVAL, "%s: table name '%s': no newline or '=' allowed", path, t->name);
	{
		/* the first blank label, and the first duplicate before it (first_dup) */
		int blank_at = t->ncols;
		for (int i = 0; i < t->ncols && blank_at == t->ncols; i++) {
			const char *l = t->labels[i];
			if (l == NULL || l[0] == '\0' || strpbrk(l, " \t\n\r\v\f") != NULL)
				blank_at = i;
		}
		struct span *sp = malloc((size_t)(blank_at > 0 ? blank_at : 1) * sizeof(*sp));
		if (sp == NULL)
			return sim_error(err, SIM_ENOMEM, "%s: out of memory", path);
		for (int i = 0; i < blank_at; i++)
			sp[i] = (struct span){.b = t->labels[i], .n = strlen(t->labels[i]), .i = (size_t)i};
		const struct span *d = first_dup(sp, (size_t)blank_at);
		int di = d != NULL ? (int)d->i : -1;
		free(sp);
		if (di >= 0)
			return sim_error(err, SIM_EINVAL, "%s: labels[%d] '%s': duplicate", path, di, t->labels[di]);
		if (blank_at < t->ncols) {
			const char *l = t->labels[blank_at];
			return sim_error(err, SIM_EINVAL, "%s: labels[%d] '%s': empty or contains a blank", path,
			                 blank_at, l != NULL ? l : "");
		}
	}
	if (strcmp(t->labels[0], "time") != 0)
		return sim_error(err, SIM_EINVAL, "%s: labels[0] must be 'time', is '%s'", path, t->labels[0]);
	if (t->header != NULL) {
		int line = 0;
		for (const char *s = t->header; *s != '\0';) {
			const char *nl = strchr(s, '\n');
			const char *b = s, *e = nl != NULL ? nl : s + strlen(s);
			line++;
			trim(&b, &e);
			if (reserved_header_line(b, e))
				return sim_error(err, SIM_EINVAL,
						 "%s: header line %d '%.*s': written by sim_sto_write itself", path, line,
						 (int)(e - b > TOK_SHOW ? TOK_SHOW : e - b), b);
			if (line == 1 && t->name[0] == '\0' && memchr(b, '=', (size_t)(e - b)) == NULL && b != e)
				return sim_error(err, SIM_EINVAL,
						 "%s: header line 1 '%.*s' would be read as the name: set t->name", path,
						 (int)(e - b > TOK_SHOW ? TOK_SHOW : e - b), b);
			s = nl != NULL ? nl + 1 : e;
			if (nl == NULL)
				break;
		}
	}
	for (int r = 0; r < t->nrows; r++)
		for (int k = 0; k < t->ncols; k++)
			if (!isfinite(sim_table_get(t, r, k)))
				return sim_error(err, SIM_EINVAL, "%s: row %d, column '%s': not a finite number", path, r,
						 t->labels[k]);
	return 0;
}

/* Format the whole file into b. */
static void sto_format(const struct sim_table *t, struct sbuf *b)
{
	sbuf_printf(b, "%s\nversion=1\nnRows=%d\nnColumns=%d\ninDegrees=%s\n", t->name[0] ? t->name : "untitled",
		    t->nrows, t->ncols, t->in_degrees ? "yes" : "no");
	if (t->header != NULL) {
		for (const char *s = t->header; *s != '\0';) {
			const char *nl = strchr(s, '\n');
			const char *lb = s, *le = nl != NULL ? nl : s + strlen(s);
			trim(&lb, &le);
			if (lb < le) {
				sbuf_add(b, lb, (size_t)(le - lb));
				sbuf_add(b, "\n", 1);
			}
			if (nl == NULL)
				break;
			s = nl + 1;
		}
	}
	sbuf_add(b, "endheader\n", 10);
	for (int k = 0; k < t->ncols; k++) {
		if (k > 0)
			sbuf_add(b, "\t", 1);
		sbuf_add(b, t->labels[k], strlen(t->labels[k]));
	}
	sbuf_add(b, "\n", 1);
	for (int r = 0; r < t->nrows; r++) {
		for (int k = 0; k < t->ncols; k++)
			sbuf_printf(b, k > 0 ? "\t%.10g" : "%.10g", sim_table_get(t, r, k));
		sbuf_add(b, "\n", 1);
	}
}

/* Write t as an OpenSim .sto (see sim.h) atomically.  0; SIM_EINVAL for a
 * table that cannot be written faithfully (blank or duplicate labels, a
 * first label other than "time", header lines the writer owns, values that
 * are not finite); SIM_EIO for file errors; SIM_ENOMEM. */
int sim_sto_write(const struct sim_table *t, const char *path, char *err)
{
	if (path == NULL)
		return sim_error(err, SIM_EINVAL, "path: NULL");
	int rc = check_writable(t, path, err);
	if (rc != 0)
		return rc;
	struct sbuf b = {0};
	struct c_locale loc;
	c_locale_enter(&loc);
	sto_format(t, &b);
	c_locale_leave(&loc);
	if (b.oom) {
		free(b.p);
		return sim_error(err, SIM_ENOMEM, "%s: out of memory", path);
	}
	rc = sim_write_atomic(path, b.p, b.len, err);
	free(b.p);
	return rc;
}

/* ------------------------------------------------------------------------ */
/* .trc                                                                      */
/* ------------------------------------------------------------------------ */

/* Split a line into fields: by tabs when it has one (empty fields kept),
 * else by runs of blanks.  Appends (begin, end) pairs to *f. */
struct fields {
	const char **b, **e;
	size_t n, cap;
};

static bool split_fields(const char *lb, const char *le, struct fields *f)
{
	f->n = 0;
	bool tabs = memchr(lb, '\t', (size_t)(le - lb)) != NULL;
	const char *p = lb, *fb, *fe;
	while (tabs ? next_field(&p, le, &fb, &fe) : next_token(&p, le, &fb, &fe)) {
		if (f->n == f->cap) {
			size_t cap = f->cap > 0 ? f->cap * 2 : 128;
			if (cap > SIZE_MAX / sizeof(char *))
				return false;
			const char **nb = realloc(f->b, cap * sizeof(char *));
			if (nb == NULL)
				return false;
			f->b = nb;
			const char **ne = realloc(f->e, cap * sizeof(char *));
			if (ne == NULL)
				return false;
			f->e = ne;
			f->cap = cap;
		}
		f->b[f->n] = fb;
		f->e[f->n] = fe;
		f->n++;
	}
	return true;
}

/* A .trc file's three header lines (PathFileType; the keys; their
 * values), copied into *header: the Units scale to metres and NumFrames /
 * NumMarkers (-1 when absent). */
static int trc_header(struct cursor *c, struct sbuf *header, struct fields *keys, struct fields *f, double *scale,
                      int *numframes, int *nummarkers, const char *name, char *err)
{
	int rc;
	/* line 1: PathFileType */
	if (!next_line(c) || !split_fields(c->lb, c->le, f) || f->n < 1 || !word_ci(f->b[0], f->e[0], "pathfiletype")) {
		rc = sim_error(err, SIM_EPARSE, "%s:1:1: not a .trc file (expected 'PathFileType')", name);
		return rc;
	}
	{
		const char *b = c->lb, *e = c->le;
		trim(&b, &e);
		sbuf_add(header, b, (size_t)(e - b));
	}
	/* lines 2 and 3: keys and their values */
	if (!next_line(c) || !split_fields(c->lb, c->le, keys) || keys->n < 1) {
		rc = sim_error(err, SIM_EPARSE, "%s:2:1: expected the header keys (DataRate ... Units ...)", name);
		return rc;
	}
	{
		const char *b = c->lb, *e = c->le;
		trim(&b, &e);
		sbuf_add(header, "\n", 1);
		sbuf_add(header, b, (size_t)(e - b));
	}
	if (!next_line(c) || !split_fields(c->lb, c->le, f)) {
		rc = sim_error(err, SIM_EPARSE, "%s:3:1: expected the header values", name);
		return rc;
	}
	{
		const char *b = c->lb, *e = c->le;
		trim(&b, &e);
		sbuf_add(header, "\n", 1);
		sbuf_add(header, b, (size_t)(e - b));
	}
	for (size_t i = 0; i < keys->n; i++) {
		const char *vb = i < f->n ? f->b[i] : NULL, *ve = i < f->n ? f->e[i] : NULL;
		int col = vb != NULL ? (int)(vb - c->lb) + 1 : (int)(c->le - c->lb) + 1;
		if (word_ci(keys->b[i], keys->e[i], "units")) {
			if (vb != NULL && word_ci(vb, ve, "mm"))
				*scale = 1e-3;
			else if (vb != NULL && word_ci(vb, ve, "cm"))
				*scale = 1e-2;
			else if (vb != NULL && word_ci(vb, ve, "m"))
				*scale = 1;
			else {
				rc = sim_error(err, SIM_EUNSUPPORTED, "%s:3:%d: Units: expected mm, cm or m, got '%.*s'",
					       name, col, vb != NULL ? (int)(ve - vb > TOK_SHOW ? TOK_SHOW : ve - vb) : 0,
					       vb != NULL ? vb : "");
				return rc;
			}
		} else if (word_ci(keys->b[i], keys->e[i], "numframes") ||
		           word_ci(keys->b[i], keys->e[i], "nummarkers")) {
			int v;
			if (vb == NULL || !parse_count(vb, ve, &v)) {
				rc = sim_error(err, SIM_EPARSE, "%s:3:%d: %.*s: expected a count", name, col,
				               (int)(keys->e[i] - keys->b[i]), keys->b[i]);
				return rc;
			}
			if (word_ci(keys->b[i], keys->e[i], "numframes"))
				*numframes = v;
			else
				*nummarkers = v;
		}
	}
	if (*scale == 0) {
		rc = sim_error(err, SIM_EPARSE, "%s:2: no Units key", name);
		return rc;
	}
	return 0;
}

/* The marker lines (Frame# Time M1 ...; X1 Y1 Z1 ...): the labels "time",
 * then "M.X", "M.Y", "M.Z" for every marker, checked against NumMarkers. */
static int trc_markers(struct cursor *c, struct svec *labels, struct fields *f, struct sbuf *lab, int nummarkers,
                       int *nmarkers, const char *name, char *err)
{
	int rc;
	/* line 4: Frame# Time M1 (3 columns) M2 ... */
	if (!next_line(c) || !split_fields(c->lb, c->le, f) || f->n < 2 || !word_ci(f->b[0], f->e[0], "frame#") ||
	    !word_ci(f->b[1], f->e[1], "time")) {
		rc = sim_error(err, SIM_EPARSE, "%s:%d:1: expected 'Frame#', 'Time' and the marker names", name,
		               c->line);
		return rc;
	}
	if (!svec_push(labels, "time", 4)) {
		rc = sim_error(err, SIM_ENOMEM, "%s: out of memory", name);
		return rc;
	}
	{
		/* the first marker named as an earlier one (first_dup) */
		struct spanv seen = {0};
		bool oom = false;
		for (size_t i = 2; i < f->n && !oom; i++)
			if (f->b[i] != f->e[i])
				oom = !spanv_push(&seen, f->b[i], (size_t)(f->e[i] - f->b[i]), i);
		const struct span *d = oom ? NULL : first_dup(seen.v, seen.n);
		if (oom)
			rc = sim_error(err, SIM_ENOMEM, "%s: out of memory", name);
		else if (d != NULL)
			rc = sim_error(err, SIM_EPARSE, "%s:%d:%d: duplicate marker '%.*s'", name, c->line,
			               (int)(d->b - c->lb) + 1, (int)(d->n > TOK_SHOW ? TOK_SHOW : d->n), d->b);
		free(seen.v);
		if (oom || d != NULL)
			return rc;
	}
	for (size_t i = 2; i < f->n; i++) {
		if (f->b[i] == f->e[i])
			continue;
		for (int a = 0; a < 3; a++) {
			lab->len = 0;
			sbuf_add(lab, f->b[i], (size_t)(f->e[i] - f->b[i]));
			sbuf_add(lab, a == 0 ? ".X" : a == 1 ? ".Y" : ".Z", 2);
			if (lab->oom || !svec_push(labels, lab->p, lab->len)) {
				rc = sim_error(err, SIM_ENOMEM, "%s: out of memory", name);
				return rc;
			}
		}
		(*nmarkers)++;
	}
	if (*nmarkers == 0 || (nummarkers >= 0 && nummarkers != *nmarkers)) {
		rc = sim_error(err, SIM_EPARSE, "%s:%d: %d marker names, NumMarkers says %d", name, c->line, *nmarkers,
		               nummarkers);
		return rc;
	}
	/* line 5: X1 Y1 Z1 ... */
	if (!next_line(c) || !split_fields(c->lb, c->le, f)) {
		rc = sim_error(err, SIM_EPARSE, "%s:%d: expected the X1 Y1 Z1 ... line", name, c->line);
		return rc;
	}
	{
		size_t nonempty = 0;
		for (size_t i = 0; i < f->n; i++)
			nonempty += f->b[i] != f->e[i];
		if (nonempty != 3 * (size_t)*nmarkers) {
			rc = sim_error(err, SIM_EPARSE, "%s:%d: %zu coordinate labels for %d markers (expected %d)",
			               name, c->line, nonempty, *nmarkers, 3 * *nmarkers);
			return rc;
		}
	}
	return 0;
}

static struct sim_table *trc_parse(const char *text, size_t len, const char *name, char *err)
{
	struct cursor c = {.s = text, .end = text + len, .name = name, .line = 0};
	struct sbuf header = {0};
	struct svec labels = {0};
	struct dvec cells = {0};
	struct fields f = {0}, keys = {0};
	struct sbuf lab = {0};
	int rc = 0, nrows = 0, nmarkers = 0, numframes = -1, nummarkers = -1;
	double scale = 0;

	if ((rc = trc_header(&c, &header, &keys, &f, &scale, &numframes, &nummarkers, name, err)) != 0 ||
	    (rc = trc_markers(&c, &labels, &f, &lab, nummarkers, &nmarkers, name, err)) != 0)
		goto fail;
	/* data rows: Frame#, Time, then 3 values per marker; empty cell = NaN */
	size_t want = 2 + 3 * (size_t)nmarkers;
	while (next_line(&c)) {
		if (blank(c.lb, c.le))
			continue;
		const char *le = c.le;
		/* trailing blanks are not cells, trailing tabs may be */
		while (le > c.lb && (le[-1] == ' ' || le[-1] == '\r'))
			le--;
		if (!split_fields(c.lb, le, &f)) {
			rc = sim_error(err, SIM_ENOMEM, "%s: out of memory", name);
			goto fail;
		}
		if (f.n < want) {
			rc = sim_error(err, SIM_EPARSE, "%s:%d:%d: %zu fields, expected %zu (Frame#, Time, 3 per marker)",
				       name, c.line, (int)(le - c.lb) + 1, f.n, want);
			goto fail;
		}
		for (size_t i = want; i < f.n; i++)
			if (f.b[i] != f.e[i]) {
				rc = sim_error(err, SIM_EPARSE, "%s:%d:%d: more than the %zu fields of the marker line",
					       name, c.line, (int)(f.b[i] - c.lb) + 1, want);
				goto fail;
			}
		for (size_t i = 0; i < want; i++) {
			double v = NAN;
			if (f.b[i] == f.e[i] && i >= 2) {
				/* a missing marker */
			} else {
				enum numrc nr = f.b[i] == f.e[i] ? NUM_SYNTAX : parse_number(f.b[i], f.e[i], &v);
				if (nr != NUM_OK) {
					char what[64];
					if (i == 0)
						snprintf(what, sizeof what, "Frame#");
					else if (i == 1)
						snprintf(what, sizeof what, "Time");
					else
						snprintf(what, sizeof what, "%s", labels.v[i - 1]);
					rc = number_error(err, &c, f.b[i], f.e[i], nr, what);
					goto fail;
				}
			}
			if (i == 0)
				continue;
			if (!dvec_push(&cells, i == 1 ? v : v * scale)) {
				rc = sim_error(err, SIM_ENOMEM, "%s: out of memory", name);
				goto fail;
			}
		}
		if (nrows == INT_MAX) {
			rc = sim_error(err, SIM_EPARSE, "%s:%d: too many rows", name, c.line);
			goto fail;
		}
		nrows++;
	}
	if (numframes >= 0 && numframes != nrows) {
		rc = sim_error(err, SIM_EPARSE, "%s:%d: NumFrames=%d but %d data rows", name, c.line, numframes, nrows);
		goto fail;
	}
	if (header.oom) {
		rc = sim_error(err, SIM_ENOMEM, "%s: out of memory", name);
		goto fail;
	}
	free(f.b);
	free(f.e);
	free(keys.b);
	free(keys.e);
	free(lab.p);
	struct sim_table *t = make_table(&labels, &cells, nrows, &header, 0, name, err);
	if (t != NULL) {
		const char *bn = base_name(name);
		set_name(t->name, bn, bn + strlen(bn));
	}
	return t;
fail:
	free(f.b);
	free(f.e);
	free(keys.b);
	free(keys.e);
	free(lab.p);
	svec_free(&labels);
	free(cells.v);
	free(header.p);
	return fail_null(rc);
}

/* Read a .trc marker file (see sim.h): columns "time", then "M.X", "M.Y",
 * "M.Z" per marker in metres; empty cells (missing markers) are NaN.  The
 * first three lines go to t->header, the file's base name to t->name.
 * NULL with errno = -SIM_EIO (unreadable), -SIM_EPARSE (malformed, with
 * file:line:column), -SIM_EUNSUPPORTED (Units other than mm, cm, m),
 * -SIM_EINVAL (too large), -SIM_ENOMEM. */
struct sim_table *sim_trc_read(const char *path, char *err)
{
	return read_file(path, trc_parse, err);
}
