/*
 * api_int.h -- what the files of api/ share and nothing outside api/ uses.
 *
 * The export formats below are pure: they turn runs (the JSON objects of
 * q_get, see daemon/q.h) and series (struct q_series) into bytes, and never
 * touch the database or a connection.
 */
#ifndef HTAT_API_INT_H
#define HTAT_API_INT_H

#include <stddef.h>
#include <jansson.h>

#include "q.h"

#define API_ERR_LEN 256

/* ------------------------------------------------------------------------ */
/* api_export.c -- CSV, XLSX and OpenSim storage files                       */
/* ------------------------------------------------------------------------ */

/* The setup columns of a summary table, in order, with units in the names:
 * "id", "state", "batch", "label", "sex", "activity", "hbe_preset",
 * "hbe_mass_kg", "hbe_com_x_m", "hbe_com_y_m", "hbe_com_z_m",
 * "hbe_Ixx_kgm2" ... "hbe_Iyz_kgm2", "strength_percentile", "fatigue",
 * "created_at", "started_at", "finished_at"; then the metric columns: every
 * numeric key of a done run's "summary" object, in the order of
 * api_metric_names (NULL-terminated, static). */
extern const char *const api_metric_names[];

/* One row per run (runs: a JSON array of run objects): the setup columns,
 * then the metrics (empty cells for runs that are not done).  RFC 4180
 * (CRLF, fields with , " CR LF quoted; cells that start with = + - @ are
 * not altered: they are numbers or text in quotes).  malloc'd, *len bytes,
 * NUL-terminated; NULL on allocation failure. */
char *api_export_csv(json_t *runs, size_t *len);

/* An XLSX workbook at path: a "Summary" sheet like api_export_csv (numbers
 * as numbers, a bold header row, frozen), then one sheet per run named
 * "run <id>" with its series (series[i] for runs[i]; NULL entries and runs
 * past max_series_sheets get no sheet).  0, or -1 with err filled. */
int api_export_xlsx(json_t *runs, struct q_series *const *series, int max_series_sheets, const char *path,
		    char *err);

/* The series as CSV: header of channel names, a row per frame, numbers
 * with %.10g.  malloc'd, *len bytes; NULL on allocation failure. */
char *api_series_csv(const struct q_series *s, size_t *len);
/* The series as an OpenSim storage file (.sto, version=1, tab-separated,
 * inDegrees=no, "time" as the first column); name goes on its first line.
 * malloc'd, *len bytes; NULL on allocation failure. */
char *api_series_sto(const struct q_series *s, const char *name, size_t *len);
/* {"frames": n, "time_s": [...], "channels": [{"name", "unit", "values":
 * [...]}, ...]} (time not repeated among the channels). New reference. */
json_t *api_series_json(const struct q_series *s);

/* ------------------------------------------------------------------------ */
/* api_sweep.c -- expanding a sweep into its runs                            */
/* ------------------------------------------------------------------------ */

/* Expand a sweep request {"base": setup, "vary": {PATH: [v1, v2, ...], ...}}
 * into a new JSON array of setup objects: the Cartesian product of the
 * lists, the first key of "vary" varying slowest, each run being a deep
 * copy of base with every PATH set to its value.  PATH is dotted, with an
 * optional index: "sex", "hbe.mass_kg", "hbe.com_m[0]", "fatigue".
 * Unknown keys in the request, a missing or non-object base, an empty
 * vary, a PATH that is malformed or repeated, a list that is empty, not an
 * array or has duplicate values, or more than max_runs runs: NULL, the
 * offending field ("vary.hbe.mass_kg", "vary.hbe.mass_kg[3]", "base",
 * "vary") in field (fieldlen bytes) and a message in err.  The values
 * themselves are not validated here: each expanded setup goes through the
 * setup parser, which names its own fields. */
json_t *api_sweep_expand(json_t *req, size_t max_runs, char *field, size_t fieldlen, char *err);
/* The values of the varied paths in one expanded setup, as an object
 * {PATH: value} (new reference), for the sweep's table. */
json_t *api_sweep_varied(json_t *req, json_t *setup);

/* ------------------------------------------------------------------------ */
/* api_static.c -- the files of static/                                      */
/* ------------------------------------------------------------------------ */

/* Map a decoded URL path ("/", "/index.html", "/js/app.js") onto a regular
 * file under root: "/" and directories give their index.html.  Rejects
 * "..", ".", empty or hidden segments, NUL, backslashes and anything that
 * resolves (realpath) outside root.  0 with *fs_path (free()) and
 * *content_type (static, e.g. "text/html; charset=utf-8"), -ENOENT when
 * there is no such file, -EACCES for a path that is refused. */
int api_static_resolve(const char *root, const char *url_path, char **fs_path, const char **content_type);

#endif
