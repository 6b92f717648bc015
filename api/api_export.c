/*
 * api_export.c -- the export formats of htatd: a summary table of runs as
 * CSV or XLSX, and one run's time series as CSV, OpenSim storage (.sto) or
 * JSON.  Everything here is a pure conversion from run objects (q_get's
 * JSON, daemon/q.h) and struct q_series to bytes or to one file; nothing
 * here opens the database, reads a request or writes to a connection, and
 * nothing keeps state between calls.  An envelope's sheet is written from
 * its table as api_envelope.c makes it.
 *
 * The summary table has the setup columns of api_int.h, then the numeric
 * metrics of core/metric.h in the table's order, then two text columns taken from a done
 * run's summary: "model_version" and "warnings" (the warnings joined with
 * "; ").  Cells of runs that are not done are empty in the last three
 * groups.  Numbers are printed with %.10g (the C locale is assumed: htatd
 * never calls setlocale); a non-finite number gives an empty cell, except
 * in .sto, whose readers (OpenSim's, strtod) take "nan" and "inf".
 */
#include "api_int.h"
#include "metric.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <xlsxwriter.h>

/* Excel's limit on the characters of one cell (libxlsxwriter's LXW_STR_MAX). */
#define XLSX_STR_MAX 32767

/* ------------------------------------------------------------------------ */
/* A growing byte buffer; an allocation failure sticks and is seen at the end */
/* ------------------------------------------------------------------------ */

struct buf {
	char *p;    /* NUL-terminated once anything was added */
	size_t len; /* bytes used, without the NUL */
	size_t cap; /* bytes allocated */
	int oom;    /* 1 after an allocation failed: every later add is a no-op */
};

static void buf_add(struct buf *b, const char *s, size_t n)
{
	if (b->oom)
		return;
	if (b->len + n + 1 > b->cap) {
		size_t cap = b->cap ? b->cap : 4096;
		while (cap < b->len + n + 1) {
			if (cap > SIZE_MAX / 2) {
				b->oom = 1;
				return;
			}
			cap *= 2;
		}
		char *p = realloc(b->p, cap);
		if (p == NULL) {
			b->oom = 1;
			return;
		}
		b->p = p;
		b->cap = cap;
	}
	memcpy(b->p + b->len, s, n);
	b->len += n;
	b->p[b->len] = '\0';
}

static void buf_str(struct buf *b, const char *s)
{
	buf_add(b, s, strlen(s));
}

/* %.10g, or nothing for a non-finite v when sto is 0 ("nan", "inf", "-inf" when it is 1). */
static void buf_num(struct buf *b, double v, int sto)
{
	char t[40];
	if (isnan(v)) {
		if (sto)
			buf_str(b, "nan");
		return;
	}
	if (isinf(v)) {
		if (sto)
			buf_str(b, v > 0 ? "inf" : "-inf");
		return;
	}
	int n = snprintf(t, sizeof t, "%.10g", v);
	buf_add(b, t, (size_t)n);
}

static void buf_int(struct buf *b, json_int_t v)
{
	char t[32];
	int n = snprintf(t, sizeof t, "%" JSON_INTEGER_FORMAT, v);
	buf_add(b, t, (size_t)n);
}

/* The bytes, NUL-terminated (an empty buffer gives ""), and *len; NULL after an allocation failure. */
static char *buf_finish(struct buf *b, size_t *len)
{
	if (!b->oom && b->p == NULL)
		buf_add(b, "", 0);
	if (b->oom) {
		free(b->p);
		b->p = NULL;
		return NULL;
	}
	if (len != NULL)
		*len = b->len;
	return b->p;
}

/* One CSV field (RFC 4180): quoted when it holds , " CR or LF, with " doubled. */
static void csv_field(struct buf *b, const char *s, size_t n)
{
	if (strcspn(s, ",\"\r\n") >= n) {
		buf_add(b, s, n);
		return;
	}
	buf_add(b, "\"", 1);
	for (size_t i = 0; i < n; i++) {
		if (s[i] == '"')
			buf_add(b, "\"", 1);
		buf_add(b, s + i, 1);
	}
	buf_add(b, "\"", 1);
}

/* ------------------------------------------------------------------------ */
/* The columns of the summary table                                          */
/* ------------------------------------------------------------------------ */

enum col_kind {
	COL_RUN,      /* run[key] */
	COL_LABEL,    /* run["label"], else setup["label"] */
	COL_SETUP,    /* setup[key] */
	COL_HBE,      /* setup.hbe[key] */
	COL_HBE_ITEM, /* setup.hbe[key][index] */
	COL_SUMMARY,  /* summary[key] of a done run */
	COL_SUBJECT,  /* setup[key] when given, else summary.subject[key] of a done run */
};

struct column {
	const char *name;   /* header cell */
	enum col_kind kind; /* where the value lives */
	const char *key;    /* its key there (NULL: the name) */
	int index;          /* for COL_HBE_ITEM */
};

static const struct column setup_columns[] = {
	{"id", COL_RUN, NULL, 0},
	{"state", COL_RUN, NULL, 0},
	{"batch", COL_RUN, NULL, 0},
	{"label", COL_LABEL, NULL, 0},
	{"sex", COL_SETUP, NULL, 0},
	{"stature_m", COL_SUBJECT, NULL, 0},
	{"body_mass_kg", COL_SUBJECT, NULL, 0},
	{"activity", COL_SETUP, NULL, 0},
	{"hbe_preset", COL_HBE, "preset", 0},
	{"hbe_mass_kg", COL_HBE, "mass_kg", 0},
	{"hbe_com_x_m", COL_HBE_ITEM, "com_m", 0},
	{"hbe_com_y_m", COL_HBE_ITEM, "com_m", 1},
	{"hbe_com_z_m", COL_HBE_ITEM, "com_m", 2},
	{"hbe_Ixx_kgm2", COL_HBE_ITEM, "inertia_kgm2", 0},
	{"hbe_Iyy_kgm2", COL_HBE_ITEM, "inertia_kgm2", 1},
	{"hbe_Izz_kgm2", COL_HBE_ITEM, "inertia_kgm2", 2},
	{"hbe_Ixy_kgm2", COL_HBE_ITEM, "inertia_kgm2", 3},
	{"hbe_Ixz_kgm2", COL_HBE_ITEM, "inertia_kgm2", 4},
	{"hbe_Iyz_kgm2", COL_HBE_ITEM, "inertia_kgm2", 5},
	{"strength_percentile", COL_SETUP, NULL, 0},
	{"fatigue", COL_SETUP, NULL, 0},
	{"created_at", COL_RUN, NULL, 0},
	{"started_at", COL_RUN, NULL, 0},
	{"finished_at", COL_RUN, NULL, 0},
};

static const struct column text_columns[] = {
	{"model_version", COL_SUMMARY, NULL, 0},
	{"warnings", COL_SUMMARY, NULL, 0},
	{"submitted_by", COL_RUN, NULL, 0}, /* the token's name (teams), empty without tokens */
};

#define N_SETUP_COLUMNS (sizeof setup_columns / sizeof setup_columns[0])
#define N_TEXT_COLUMNS (sizeof text_columns / sizeof text_columns[0])

static size_t n_metrics(void)
{
	return (size_t)sim_metric_count();
}

/* Column i of the table (setup, metrics, text), written into *tmp for the metrics. */
static const struct column *column_at(size_t i, struct column *tmp)
{
	if (i < N_SETUP_COLUMNS)
		return &setup_columns[i];
	i -= N_SETUP_COLUMNS;
	size_t nm = n_metrics();
	if (i < nm) {
		*tmp = (struct column){sim_metric_at((int)i)->name, COL_SUMMARY, NULL, 0};
		return tmp;
	}
	return &text_columns[i - nm];
}

static size_t n_columns(void)
{
	return N_SETUP_COLUMNS + n_metrics() + N_TEXT_COLUMNS;
}

/* The value of column c in run (borrowed), or NULL for an empty cell. */
static json_t *column_value(json_t *run, const struct column *c)
{
	const char *key = c->key ? c->key : c->name;
	json_t *setup = json_object_get(run, "setup");
	json_t *hbe = json_object_get(setup, "hbe");
	json_t *v = NULL;
	switch (c->kind) {
	case COL_RUN:
		v = json_object_get(run, key);
		break;
	case COL_LABEL:
		v = json_object_get(run, "label");
		if (v == NULL)
			v = json_object_get(setup, "label");
		break;
	case COL_SETUP:
		v = json_object_get(setup, key);
		break;
	case COL_HBE:
		v = json_object_get(hbe, key);
		break;
	case COL_HBE_ITEM:
		v = json_array_get(json_object_get(hbe, key), (size_t)c->index);
		break;
	case COL_SUBJECT:
	case COL_SUMMARY: {
		if (c->kind == COL_SUBJECT && (v = json_object_get(setup, key)) != NULL)
			break;
		const char *state = json_string_value(json_object_get(run, "state"));
		json_t *sum = json_object_get(run, "summary");
		/* a size left out of the setup: the subject the done run had */
		if (state != NULL && strcmp(state, "done") == 0)
			v = json_object_get(c->kind == COL_SUBJECT ? json_object_get(sum, "subject") : sum, key);
		break;
	}
	}
	return json_is_null(v) ? NULL : v;
}

/* A cell of the table: empty, a number or text. */
enum cell_type { CELL_EMPTY, CELL_REAL, CELL_INT, CELL_TEXT };

/*
 * The cell of value v: numbers stay numbers; strings, booleans, arrays of
 * strings (joined with "; ") and other arrays or objects (compact JSON)
 * become text, appended to text (whose len is reset first).
 */
static enum cell_type cell_of(json_t *v, double *real, json_int_t *integer, struct buf *text)
{
	text->len = 0;
	if (text->p != NULL)
		text->p[0] = '\0';
	if (v == NULL)
		return CELL_EMPTY;
	if (json_is_integer(v)) {
		*integer = json_integer_value(v);
		return CELL_INT;
	}
	if (json_is_real(v)) {
		*real = json_real_value(v);
		return isfinite(*real) ? CELL_REAL : CELL_EMPTY;
	}
	if (json_is_string(v)) {
		buf_add(text, json_string_value(v), json_string_length(v));
	} else if (json_is_boolean(v)) {
		buf_str(text, json_is_true(v) ? "true" : "false");
	} else {
		int strings = json_is_array(v);
		size_t i;
		json_t *e;
		json_array_foreach(v, i, e)
			strings = strings && json_is_string(e);
		if (strings) {
			json_array_foreach(v, i, e) {
				if (i > 0)
					buf_str(text, "; ");
				buf_add(text, json_string_value(e), json_string_length(e));
			}
		} else {
			char *s = json_dumps(v, JSON_COMPACT | JSON_ENCODE_ANY);
			if (s == NULL)
				text->oom = 1;
			else
				buf_str(text, s);
			free(s);
		}
	}
	if (text->p == NULL)
		buf_add(text, "", 0);
	return CELL_TEXT;
}

/* ------------------------------------------------------------------------ */
/* CSV                                                                       */
/* ------------------------------------------------------------------------ */

/*
 * One text cell of the CSV summary.  Spreadsheets run a cell that starts
 * with = + - @ (or a tab or CR, which some strip first) as a formula, so a
 * text cell that starts with one of them gets a leading apostrophe: a
 * label "=HYPERLINK(...)" is exported as "'=HYPERLINK(...)".  Only text
 * cells: numbers (a negative one starts with -) are printed as they are.
 */
static void csv_text_cell(struct buf *b, const char *s, size_t n)
{
	if (n > 0 && strchr("=+-@\t\r", s[0]) != NULL) {
		struct buf t = {0};
		buf_add(&t, "'", 1);
		buf_add(&t, s, n);
		if (t.oom)
			b->oom = 1;
		else
			csv_field(b, t.p, t.len);
		free(t.p);
		return;
	}
	csv_field(b, s, n);
}

/*
 * The summary table of runs (a JSON array of q_get's run objects; anything
 * else gives the header alone) as CSV: RFC 4180 with CRLF line ends, the
 * header line, then one line per run.  Columns as described at the top of
 * this file; text cells are quoted when they hold , " CR or LF and guarded
 * against formula injection (csv_text_cell).  malloc'd (free()), *len
 * bytes, NUL-terminated; NULL on allocation failure.
 */
char *api_export_csv(json_t *runs, size_t *len)
{
	struct buf b = {0}, text = {0};
	struct column tmp;
	size_t nc = n_columns();
	for (size_t c = 0; c < nc; c++) {
		if (c > 0)
			buf_add(&b, ",", 1);
		const char *name = column_at(c, &tmp)->name;
		csv_field(&b, name, strlen(name));
	}
	buf_add(&b, "\r\n", 2);
	size_t i;
	json_t *run;
	json_array_foreach(runs, i, run) {
		for (size_t c = 0; c < nc; c++) {
			double real = 0;
			json_int_t integer = 0;
			if (c > 0)
				buf_add(&b, ",", 1);
			switch (cell_of(column_value(run, column_at(c, &tmp)), &real, &integer, &text)) {
			case CELL_EMPTY:
				break;
			case CELL_REAL:
				buf_num(&b, real, 0);
				break;
			case CELL_INT:
				buf_int(&b, integer);
				break;
			case CELL_TEXT:
				csv_text_cell(&b, text.p ? text.p : "", text.len);
				break;
			}
		}
		buf_add(&b, "\r\n", 2);
	}
	if (text.oom)
		b.oom = 1;
	free(text.p);
	return buf_finish(&b, len);
}

/* ------------------------------------------------------------------------ */
/* XLSX                                                                      */
/* ------------------------------------------------------------------------ */

static int xlsx_error(char *err, const char *what, lxw_error e)
{
	if (err != NULL)
		snprintf(err, BASE_ERR_LEN, "xlsx: %s: %s", what, lxw_strerror(e));
	return -1;
}

static int fail(char *err, const char *msg)
{
	if (err != NULL)
		snprintf(err, BASE_ERR_LEN, "xlsx: %s", msg);
	return -1;
}

/* The length of s cut to Excel's cell limit, at a UTF-8 character boundary. */
static size_t xlsx_cut(const char *s, size_t n)
{
	if (n <= XLSX_STR_MAX)
		return n;
	n = XLSX_STR_MAX;
	while (n > 0 && ((unsigned char)s[n] & 0xC0) == 0x80)
		n--;
	return n;
}

/* A string cell (text longer than Excel's limit is cut); an empty string writes nothing. */
static lxw_error xlsx_string(lxw_worksheet *ws, lxw_row_t row, lxw_col_t col, struct buf *text,
			     lxw_format *fmt)
{
	if (text->p == NULL || text->len == 0)
		return LXW_NO_ERROR;
	size_t n = xlsx_cut(text->p, text->len);
	char keep = text->p[n];
	text->p[n] = '\0';
	lxw_error e = worksheet_write_string(ws, row, col, text->p, fmt);
	text->p[n] = keep;
	return e;
}

static int xlsx_summary(lxw_workbook *wb, json_t *runs, lxw_format *bold, char *err)
{
	lxw_worksheet *ws = workbook_add_worksheet(wb, "Summary");
	if (ws == NULL)
		return fail(err, "cannot add the sheet \"Summary\"");
	size_t nc = n_columns();
	size_t nr = json_array_size(runs);
	if (nr + 1 > LXW_ROW_MAX)
		return fail(err, "too many runs for one sheet");
	struct buf text = {0};
	struct column tmp;
	lxw_error e = LXW_NO_ERROR;
	for (size_t c = 0; c < nc && e == LXW_NO_ERROR; c++)
		e = worksheet_write_string(ws, 0, (lxw_col_t)c, column_at(c, &tmp)->name, bold);
	for (size_t r = 0; r < nr && e == LXW_NO_ERROR; r++) {
		json_t *run = json_array_get(runs, r);
		for (size_t c = 0; c < nc && e == LXW_NO_ERROR; c++) {
			double real = 0;
			json_int_t integer = 0;
			lxw_row_t row = (lxw_row_t)(r + 1);
			switch (cell_of(column_value(run, column_at(c, &tmp)), &real, &integer, &text)) {
			case CELL_EMPTY:
				break;
			case CELL_REAL:
				e = worksheet_write_number(ws, row, (lxw_col_t)c, real, NULL);
				break;
			case CELL_INT:
				e = worksheet_write_number(ws, row, (lxw_col_t)c, (double)integer, NULL);
				break;
			case CELL_TEXT:
				if (text.oom) {
					free(text.p);
					return fail(err, "out of memory");
				}
				e = xlsx_string(ws, row, (lxw_col_t)c, &text, NULL);
				break;
			}
		}
	}
	free(text.p);
	if (e != LXW_NO_ERROR)
		return xlsx_error(err, "Summary", e);
	worksheet_freeze_panes(ws, 1, 0);
	return 0;
}

static int xlsx_series(lxw_workbook *wb, json_int_t id, const struct q_series *s, lxw_format *bold, char *err)
{
	char name[64], msg[160];
	snprintf(name, sizeof name, "run %" JSON_INTEGER_FORMAT, id);
	if (s->nchannels < 0 || s->nrows < 0 || (s->nchannels > 0 && s->ch == NULL)) {
		snprintf(msg, sizeof msg, "%s: malformed series", name);
		return fail(err, msg);
	}
	if ((size_t)s->nrows + 1 > LXW_ROW_MAX || s->nchannels > LXW_COL_MAX) {
		snprintf(msg, sizeof msg, "%s: %d frames of %d channels do not fit in a sheet", name, s->nrows,
			 s->nchannels);
		return fail(err, msg);
	}
	for (int c = 0; c < s->nchannels; c++) {
		if (s->nrows > 0 && s->ch[c].values == NULL) {
			snprintf(msg, sizeof msg, "%s: channel %d has no values", name, c);
			return fail(err, msg);
		}
	}
	lxw_error e = workbook_validate_sheet_name(wb, name);
	if (e != LXW_NO_ERROR)
		return xlsx_error(err, name, e);
	lxw_worksheet *ws = workbook_add_worksheet(wb, name);
	if (ws == NULL) {
		snprintf(msg, sizeof msg, "cannot add the sheet \"%s\"", name);
		return fail(err, msg);
	}
	struct buf head = {0};
	for (int c = 0; c < s->nchannels && e == LXW_NO_ERROR; c++) {
		const struct q_channel *ch = &s->ch[c];
		head.len = 0;
		buf_str(&head, ch->name ? ch->name : "");
		if (ch->unit != NULL && ch->unit[0] != '\0') {
			buf_str(&head, " (");
			buf_str(&head, ch->unit);
			buf_str(&head, ")");
		}
		if (head.oom) {
			free(head.p);
			return fail(err, "out of memory");
		}
		e = xlsx_string(ws, 0, (lxw_col_t)c, &head, bold);
	}
	free(head.p);
	/* row by row: constant_memory mode flushes each row when the next one starts */
	for (int r = 0; r < s->nrows && e == LXW_NO_ERROR; r++) {
		for (int c = 0; c < s->nchannels && e == LXW_NO_ERROR; c++) {
			double v = s->ch[c].values[r];
			if (isfinite(v))
				e = worksheet_write_number(ws, (lxw_row_t)r + 1, (lxw_col_t)c, v, NULL);
		}
	}
	if (e != LXW_NO_ERROR)
		return xlsx_error(err, name, e);
	worksheet_freeze_panes(ws, 1, 0);
	return 0;
}

/* The header of the Timeline sheet: "id", then core's timeline columns,
 * "name (unit)". */
static lxw_error timeline_header(lxw_worksheet *ws, lxw_format *bold, int *oom)
{
	struct buf head = {0};
	buf_str(&head, "id");
	lxw_error e = xlsx_string(ws, 0, 0, &head, bold);
	for (int c = 0; c < sim_timeline_count() && e == LXW_NO_ERROR; c++) {
		const struct sim_timeline_column *tc = sim_timeline_at(c);
		head.len = 0;
		buf_str(&head, tc->name);
		if (tc->unit[0] != '\0') {
			buf_str(&head, " (");
			buf_str(&head, tc->unit);
			buf_str(&head, ")");
		}
		*oom = *oom || head.oom;
		e = *oom ? LXW_ERROR_MEMORY_MALLOC_FAILED : xlsx_string(ws, 0, (lxw_col_t)(c + 1), &head, bold);
	}
	free(head.p);
	return e;
}

/* One run's block of the Timeline sheet from row *row on. */
static lxw_error timeline_block(lxw_worksheet *ws, json_int_t id, const struct api_timeline *t, lxw_row_t *row,
				int *oom)
{
	int at[256];
	int nc = sim_timeline_count() < 256 ? sim_timeline_count() : 256;
	for (int c = 0; c < nc; c++)
		at[c] = api_timeline_col(t, sim_timeline_at(c)->name);
	lxw_error e = LXW_NO_ERROR;
	struct buf text = {0};
	for (int r = 0; r < t->rows && e == LXW_NO_ERROR; r++, (*row)++) {
		e = worksheet_write_number(ws, *row, 0, (double)id, NULL);
		for (int c = 0; c < nc && e == LXW_NO_ERROR; c++) {
			if (at[c] < 0)
				continue; /* a column this run's file does not have */
			size_t k = (size_t)r * (size_t)t->ncols + (size_t)at[c];
			if (t->text[k] != NULL) {
				text.len = 0;
				buf_str(&text, t->text[k]);
				*oom = *oom || text.oom;
				e = *oom ? LXW_ERROR_MEMORY_MALLOC_FAILED
					 : xlsx_string(ws, *row, (lxw_col_t)(c + 1), &text, NULL);
			} else if (isfinite(t->num[k])) {
				e = worksheet_write_number(ws, *row, (lxw_col_t)(c + 1), t->num[k], NULL);
			}
		}
	}
	free(text.p);
	return e;
}

/* The sheet "Timeline": every mission run's timeline, one block after the
 * other, a column "id" saying whose. */
static int xlsx_timeline(lxw_workbook *wb, json_t *runs, struct api_timeline *const *timelines, lxw_format *bold,
			 char *err)
{
	size_t rows = 1;
	int any = 0;
	for (size_t i = 0; i < json_array_size(runs); i++)
		if (timelines[i] != NULL) {
			rows += (size_t)timelines[i]->rows;
			any = 1;
		}
	if (!any)
		return 0;
	if (rows > LXW_ROW_MAX)
		return fail(err, "Timeline: the mission runs' timelines have more rows than a sheet holds");
	lxw_worksheet *ws = workbook_add_worksheet(wb, "Timeline");
	if (ws == NULL)
		return fail(err, "cannot add the sheet \"Timeline\"");
	int oom = 0;
	lxw_error e = timeline_header(ws, bold, &oom);
	lxw_row_t row = 1;
	for (size_t i = 0; i < json_array_size(runs) && e == LXW_NO_ERROR; i++) {
		if (timelines[i] == NULL)
			continue;
		json_t *id = json_object_get(json_array_get(runs, i), "id");
		if (!json_is_integer(id))
			return fail(err, "a run with a timeline has no integer \"id\"");
		e = timeline_block(ws, json_integer_value(id), timelines[i], &row, &oom);
	}
	if (oom)
		return fail(err, "out of memory");
	if (e != LXW_NO_ERROR)
		return xlsx_error(err, "Timeline", e);
	worksheet_freeze_panes(ws, 1, 0);
	return 0;
}

/* The sheet "Envelope": an envelope's per-CoM table (api_envelope_table). */
static int xlsx_envelope(lxw_workbook *wb, const json_t *table, lxw_format *bold, char *err)
{
	lxw_worksheet *ws = workbook_add_worksheet(wb, "Envelope");
	if (ws == NULL)
		return fail(err, "cannot add the sheet \"Envelope\"");
	lxw_error e = LXW_NO_ERROR;
	for (size_t r = 0; r < json_array_size(table) && r < LXW_ROW_MAX && e == LXW_NO_ERROR; r++) {
		json_t *row = json_array_get(table, r);
		for (size_t c = 0; c < json_array_size(row) && e == LXW_NO_ERROR; c++) {
			json_t *v = json_array_get(row, c);
			if (json_is_number(v) && isfinite(json_number_value(v)))
				e = worksheet_write_number(ws, (lxw_row_t)r, (lxw_col_t)c, json_number_value(v), NULL);
			else if (json_is_string(v) && json_string_value(v)[0])
				e = worksheet_write_string(ws, (lxw_row_t)r, (lxw_col_t)c, json_string_value(v),
							   r == 0 ? bold : NULL);
			else if (json_is_boolean(v))
				e = worksheet_write_string(ws, (lxw_row_t)r, (lxw_col_t)c, json_is_true(v) ? "true" : "false",
							   NULL);
		}
	}
	if (e != LXW_NO_ERROR)
		return xlsx_error(err, "Envelope", e);
	worksheet_freeze_panes(ws, 1, 0);
	return 0;
}

/* The sheets of the workbook; 0 or -1 with err filled.  The caller closes wb either way. */
static int xlsx_fill(lxw_workbook *wb, json_t *runs, struct q_series *const *series,
		     struct api_timeline *const *timelines, int max_series_sheets, const json_t *table, char *err)
{
	lxw_format *bold = workbook_add_format(wb);
	if (bold == NULL)
		return fail(err, "cannot add a format");
	format_set_bold(bold);
	if (xlsx_summary(wb, runs, bold, err) != 0)
		return -1;
	int sheets = 0;
	for (size_t i = 0; series != NULL && i < json_array_size(runs) && sheets < max_series_sheets; i++) {
		if (series[i] == NULL)
			continue;
		json_t *id = json_object_get(json_array_get(runs, i), "id");
		if (!json_is_integer(id))
			return fail(err, "a run with a series has no integer \"id\"");
		if (xlsx_series(wb, json_integer_value(id), series[i], bold, err) != 0)
			return -1;
		sheets++;
	}
	if (timelines != NULL && xlsx_timeline(wb, runs, timelines, bold, err) != 0)
		return -1;
	return table != NULL ? xlsx_envelope(wb, table, bold, err) : 0;
}

static int sys_error(char *err, const char *path, const char *what)
{
	if (err != NULL)
		snprintf(err, BASE_ERR_LEN, "xlsx: %s: %s: %s", path, what, strerror(errno));
	return -1;
}

/* The workbook written by libxlsxwriter to file (errors name path). */
static int xlsx_write(const char *file, const char *path, json_t *runs, struct q_series *const *series,
		      struct api_timeline *const *timelines, int max_series_sheets, const json_t *table, char *err)
{
	lxw_workbook_options opt = {.constant_memory = LXW_TRUE, .tmpdir = NULL, .use_zip64 = LXW_FALSE};
	lxw_workbook *wb = workbook_new_opt(file, &opt);
	if (wb == NULL)
		return fail(err, "cannot create the workbook");
	int rc = xlsx_fill(wb, runs, series, timelines, max_series_sheets, table, err);
	lxw_error e = workbook_close(wb); /* frees wb, whatever it returns */
	if (rc == 0 && e != LXW_NO_ERROR)
		rc = xlsx_error(err, path, e);
	return rc;
}

/*
 * The XLSX workbook of runs at path: a sheet "Summary" with the columns of
 * api_export_csv (numbers as numeric cells, text and RFC 3339 times as
 * string cells, never formulas, so no apostrophe guard is needed; a bold
 * header row, frozen), then a sheet "run <id>" for each of the first
 * max_series_sheets runs whose series[i] is not NULL (series itself may be
 * NULL): a bold frozen header "name (unit)" and one row per frame, with
 * empty cells for non-finite values.  Written in libxlsxwriter's
 * constant_memory mode (one row in memory per sheet; each sheet buffers in
 * a temporary file of $TMPDIR until the end) to a temporary file beside
 * path, then fsync'd and renamed over it (mode 0644): a failure leaves path
 * as it was.  0, or -1 with err (BASE_ERR_LEN bytes, may be NULL) filled:
 * a sheet that cannot be added (two runs with one id), a series too large
 * for a sheet, or libxlsxwriter's error.
 */
int api_export_xlsx(json_t *runs, struct q_series *const *series, struct api_timeline *const *timelines,
		    int max_series_sheets, const char *path, char *err)
{
	return api_export_xlsx_envelope(runs, series, timelines, max_series_sheets, NULL, path, err);
}

int api_export_xlsx_envelope(json_t *runs, struct q_series *const *series, struct api_timeline *const *timelines,
			     int max_series_sheets, const json_t *table, const char *path, char *err)
{
	if (path == NULL)
		return fail(err, "path: NULL");
	size_t n = strlen(path);
	char *tmp = malloc(n + 16);
	if (tmp == NULL)
		return fail(err, "out of memory");
	memcpy(tmp, path, n);
	memcpy(tmp + n, ".tmp.XXXXXX", 12);
	int fd = mkstemp(tmp);
	if (fd < 0) {
		sys_error(err, path, "cannot create a temporary file");
		free(tmp);
		return -1;
	}
	/* libxlsxwriter reopens the name and truncates it: the mode set here stays */
	int rc = fchmod(fd, 0644) == 0 ? 0 : sys_error(err, path, "chmod");
	close(fd);
	if (rc == 0)
		rc = xlsx_write(tmp, path, runs, series, timelines, max_series_sheets, table, err);
	if (rc == 0) {
		fd = open(tmp, O_RDONLY | O_CLOEXEC);
		if (fd < 0 || fsync(fd) != 0)
			rc = sys_error(err, path, "fsync");
		if (fd >= 0)
			close(fd);
	}
	if (rc == 0 && rename(tmp, path) != 0)
		rc = sys_error(err, path, "rename");
	if (rc != 0)
		unlink(tmp);
	free(tmp);
	return rc;
}

/* ------------------------------------------------------------------------ */
/* One series: CSV, .sto, JSON                                               */
/* ------------------------------------------------------------------------ */

static int series_ok(const struct q_series *s)
{
	if (s == NULL || s->nchannels < 0 || s->nrows < 0 || (s->nchannels > 0 && s->ch == NULL))
		return 0;
	for (int c = 0; c < s->nchannels; c++)
		if (s->nrows > 0 && s->ch[c].values == NULL)
			return 0;
	return 1;
}

/*
 * The series as CSV (RFC 4180, LF line ends like series.csv): a header of
 * the channel names (quoted when needed), then one line per frame, numbers
 * with %.10g, an empty cell for a non-finite value.  malloc'd (free()), *len
 * bytes, NUL-terminated; NULL on allocation failure or a malformed series.
 */
char *api_series_csv(const struct q_series *s, size_t *len)
{
	if (!series_ok(s))
		return NULL;
	struct buf b = {0};
	for (int c = 0; c < s->nchannels; c++) {
		const char *name = s->ch[c].name ? s->ch[c].name : "";
		if (c > 0)
			buf_add(&b, ",", 1);
		csv_field(&b, name, strlen(name));
	}
	buf_add(&b, "\n", 1);
	for (int r = 0; r < s->nrows && s->nchannels > 0; r++) {
		for (int c = 0; c < s->nchannels; c++) {
			if (c > 0)
				buf_add(&b, ",", 1);
			buf_num(&b, s->ch[c].values[r], 0);
		}
		buf_add(&b, "\n", 1);
	}
	return buf_finish(&b, len);
}

/* s with tab, CR and LF replaced by repl, which would break a .sto line. */
static void sto_word(struct buf *b, const char *s, char repl)
{
	for (; s != NULL && *s != '\0'; s++) {
		if (*s == '\t' || *s == '\r' || *s == '\n')
			buf_add(b, &repl, 1);
		else
			buf_add(b, s, 1);
	}
}

/* The value of state column c at frame r: a * x + b, or its derivative
 * by central differences (one-sided at the ends; 0 for one frame). */
static double state_value(const struct q_series *s, const struct api_state_col *c, int r)
{
	const double *x = s->ch[c->ch].values, *t = s->ch[0].values;
	if (!c->speed)
		return c->a * x[r] + c->b;
	int lo = r > 0 ? r - 1 : r, hi = r + 1 < s->nrows ? r + 1 : r;
	double dt = t[hi] - t[lo];
	return hi > lo && dt > 0 ? c->a * (x[hi] - x[lo]) / dt : 0.0;
}

/*
 * The series as an OpenSim storage file: name (tabs and line ends replaced
 * by spaces; "htat" when NULL or empty) on the first line, "version=1",
 * "nRows=N", "nColumns=M" (M counts time), "inDegrees=no", "endheader",
 * then the tab-separated header "time" and the columns, then one line per
 * frame; LF line ends, numbers with %.10g ("nan", "inf" for non-finite
 * values).  The columns are cols (the model's state variables, see
 * api_osim_states) when cols is not NULL, else channels 1.. under their
 * own names.  malloc'd (free()), *len bytes, NUL-terminated; NULL on
 * allocation failure, a malformed series or a column of no channel.
 */
char *api_series_sto(const struct q_series *s, const char *name, const struct api_state_col *cols, int ncols,
		     size_t *len)
{
	if (!series_ok(s) || ncols < 0 || (cols != NULL && s->nchannels == 0))
		return NULL;
	for (int c = 0; cols != NULL && c < ncols; c++)
		if (cols[c].ch < 1 || cols[c].ch >= s->nchannels)
			return NULL;
	struct buf b = {0};
	sto_word(&b, name != NULL && name[0] != '\0' ? name : "htat", ' ');
	int nrows = s->nchannels > 0 ? s->nrows : 0;
	int ncol = cols != NULL ? ncols + 1 : s->nchannels > 0 ? s->nchannels : 1;
	buf_str(&b, "\nversion=1\nnRows=");
	buf_int(&b, nrows);
	buf_str(&b, "\nnColumns=");
	buf_int(&b, ncol);
	buf_str(&b, "\ninDegrees=no\nendheader\ntime");
	for (int c = 1; c < ncol; c++) {
		buf_add(&b, "\t", 1);
		sto_word(&b, cols != NULL ? cols[c - 1].path : s->ch[c].name, '_');
	}
	buf_add(&b, "\n", 1);
	for (int r = 0; r < nrows; r++) {
		buf_num(&b, s->ch[0].values[r], 1);
		for (int c = 1; c < ncol; c++) {
			buf_add(&b, "\t", 1);
			buf_num(&b, cols != NULL ? state_value(s, &cols[c - 1], r) : s->ch[c].values[r], 1);
		}
		buf_add(&b, "\n", 1);
	}
	return buf_finish(&b, len);
}

/* An array of the n values as JSON reals, null for a non-finite one; NULL on allocation failure. */
static json_t *json_values(const double *v, int n)
{
	json_t *a = json_array();
	for (int i = 0; a != NULL && i < n; i++) {
		json_t *x = isfinite(v[i]) ? json_real(v[i]) : json_null();
		if (json_array_append_new(a, x) != 0) {
			json_decref(a);
			a = NULL;
		}
	}
	return a;
}

/*
 * The series as JSON: {"frames": nrows, "time_s": [channel 0's values],
 * "channels": [{"name", "unit", "values": [...]} for channels 1..]}, the
 * values as JSON reals and null for a non-finite one (never NaN or Inf).
 * A series without channels gives frames 0 and empty arrays.  New
 * reference; NULL on allocation failure or a malformed series.
 */
json_t *api_series_json(const struct q_series *s)
{
	if (!series_ok(s))
		return NULL;
	int nrows = s->nchannels > 0 ? s->nrows : 0;
	json_t *chans = json_array();
	json_t *o = json_object();
	int bad = chans == NULL || o == NULL;
	bad = bad || json_object_set_new(o, "frames", json_integer(nrows)) != 0;
	bad = bad || json_object_set_new(o, "time_s", json_values(s->nchannels > 0 ? s->ch[0].values : NULL, nrows));
	for (int c = 1; c < s->nchannels && !bad; c++) {
		const struct q_channel *ch = &s->ch[c];
		json_t *j = json_pack("{s:s, s:s, s:o}", "name", ch->name ? ch->name : "", "unit",
				      ch->unit ? ch->unit : "", "values", json_values(ch->values, nrows));
		bad = j == NULL || json_array_append_new(chans, j) != 0;
	}
	if (bad || json_object_set(o, "channels", chans) != 0) {
		json_decref(chans);
		json_decref(o);
		return NULL;
	}
	json_decref(chans);
	return o;
}
