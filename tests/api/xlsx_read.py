#!/usr/bin/env python3
"""xlsx_read.py -- read an XLSX workbook with openpyxl and print it as JSON.

Used by tests/api/test_export.c to check api_export_xlsx with a reader that
is not libxlsxwriter.  Usage: xlsx_read.py FILE [MAXROWS]

Prints one JSON object on stdout:
  {"sheets": [names in workbook order],
   "sheet": {NAME: {"rows": max_row, "cols": max_column,
                    "freeze": "A2" or null, "bold_header": true if every
                    non-empty cell of row 1 is bold,
                    "cells": [[[type, value], ...], ...]}}}
"cells" holds the first MAXROWS rows (default 50), every column; type is
openpyxl's data_type ("n" number, "s" string, "b" boolean, "f" formula...)
or null for an empty cell.  Floats are printed by json (repr), so they read
back exactly.  Exit status 2 when openpyxl is missing, 1 on a bad file.
"""
import json
import sys

try:
    import openpyxl
except ImportError:
    sys.stderr.write("xlsx_read.py: openpyxl is not installed\n")
    sys.exit(2)


def main():
    if len(sys.argv) not in (2, 3):
        sys.stderr.write("usage: xlsx_read.py FILE [MAXROWS]\n")
        return 1
    maxrows = int(sys.argv[2]) if len(sys.argv) == 3 else 50
    try:
        wb = openpyxl.load_workbook(sys.argv[1], data_only=False)
    except Exception as e:  # any parse error is the file's fault
        sys.stderr.write("xlsx_read.py: %s: %s\n" % (sys.argv[1], e))
        return 1
    out = {"sheets": wb.sheetnames, "sheet": {}}
    for ws in wb.worksheets:
        cells = []
        for row in ws.iter_rows(min_row=1, max_row=min(ws.max_row, maxrows)):
            cells.append([[None, None] if c.value is None else [c.data_type, c.value] for c in row])
        header = [c for c in next(ws.iter_rows(min_row=1, max_row=1), ()) if c.value is not None]
        out["sheet"][ws.title] = {
            "rows": ws.max_row,
            "cols": ws.max_column,
            "freeze": ws.freeze_panes,
            "bold_header": bool(header) and all(bool(c.font and c.font.b) for c in header),
            "cells": cells,
        }
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
