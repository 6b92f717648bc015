-- 001_init.sql -- the first schema of htatd's simulation queue (docs/design.md §4).
--
-- Migration 1 of schema/: htatd (daemon/q_sql.c) runs it inside BEGIN
-- IMMEDIATE ... COMMIT and then sets PRAGMA user_version = 1.  Every table
-- is STRICT; foreign keys are enforced because htatd opens the database with
-- PRAGMA foreign_keys = ON.  Times are integer milliseconds since the Unix
-- epoch (UTC).  Stored JSON (setups, errors, summaries, sweep specs) is text
-- checked with json_valid().
--
-- Only htatd writes this database.  A later change of the schema is a new
-- file schema/NNN_name.sql; this one is never edited once released.

-- A group of runs submitted together: a list of setups ("batch") or a sweep
-- expanded server-side ("sweep", with the request that was expanded).
CREATE TABLE batches (
	id         INTEGER PRIMARY KEY,
	kind       TEXT NOT NULL CHECK (kind IN ('batch', 'sweep')),
	spec       TEXT CHECK (spec IS NULL OR json_valid(spec)),
	created_at INTEGER NOT NULL
) STRICT;

-- One simulation and its life: queued -> running -> done | failed | canceled.
-- AUTOINCREMENT so that the id of a deleted run is never handed out again
-- (ids appear in ETags, event streams and result directories).
CREATE TABLE runs (
	id               INTEGER PRIMARY KEY AUTOINCREMENT,
	state            TEXT NOT NULL DEFAULT 'queued'
	                 CHECK (state IN ('queued', 'running', 'done', 'failed', 'canceled')),
	setup            TEXT NOT NULL CHECK (json_valid(setup)),  -- canonical setup JSON
	setup_hash       TEXT NOT NULL,                            -- 16 hex digits over setup
	label            TEXT NOT NULL DEFAULT '',
	batch_id         INTEGER REFERENCES batches (id) ON DELETE SET NULL,
	priority         INTEGER NOT NULL DEFAULT 5 CHECK (priority BETWEEN 0 AND 9),
	created_at       INTEGER NOT NULL,
	started_at       INTEGER,                                  -- of the current attempt
	finished_at      INTEGER,
	updated_at       INTEGER NOT NULL,
	attempts         INTEGER NOT NULL DEFAULT 0 CHECK (attempts >= 0),
	max_attempts     INTEGER NOT NULL DEFAULT 1 CHECK (max_attempts >= 1),
	progress         REAL NOT NULL DEFAULT 0 CHECK (progress BETWEEN 0 AND 1),
	pid              INTEGER,                                  -- worker of a running run
	error            TEXT CHECK (error IS NULL OR json_valid(error)),
	cancel_requested INTEGER NOT NULL DEFAULT 0 CHECK (cancel_requested IN (0, 1)),
	version          INTEGER NOT NULL DEFAULT 0,               -- bumped with every change logged
	seq              INTEGER NOT NULL DEFAULT 0                -- changes.seq of the last change
) STRICT;

-- The claim: the next queued run, priority DESC, id ASC, read off the index
-- without a sort.  (A partial index WHERE state = 'queued' loses to
-- runs_state in SQLite's planner when there are no statistics.)
CREATE INDEX runs_claim ON runs (state, priority DESC, id);
-- Listing and counting by state, newest or oldest first.
CREATE INDEX runs_state ON runs (state, id);
-- Listing and counting one batch; also the child index of batch_id.
CREATE INDEX runs_batch ON runs (batch_id, id);
-- Finding an earlier run of the same setup (result reuse).
CREATE INDEX runs_setup_hash ON runs (setup_hash);

-- The result of a done run: the whole summary.json plus a few of its
-- metrics as real columns for SQL queries and exports.
CREATE TABLE results (
	run_id          INTEGER PRIMARY KEY REFERENCES runs (id) ON DELETE CASCADE,
	summary         TEXT NOT NULL CHECK (json_valid(summary)),
	model_version   TEXT,
	t1c7_impulse_Ns REAL,
	t1c7_peak_N     REAL,
	t1c7_mean_N     REAL
) STRICT;

-- The time series of a done run, one row per channel (ord 0 is time_s):
-- data holds nrows IEEE 754 doubles, little-endian, 8 bytes each.
CREATE TABLE series (
	run_id INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
	ord    INTEGER NOT NULL CHECK (ord >= 0),
	name   TEXT NOT NULL,
	unit   TEXT NOT NULL,
	data   BLOB NOT NULL CHECK (length(data) % 8 = 0),
	PRIMARY KEY (run_id, ord)
) STRICT;

-- Idempotency-Key of POST requests: the first response to a key, replayed
-- for a request with the same body hash.
CREATE TABLE idempotency (
	key        TEXT PRIMARY KEY,
	body_hash  TEXT NOT NULL,
	status     INTEGER NOT NULL,
	response   TEXT NOT NULL,
	created_at INTEGER NOT NULL
) STRICT;

CREATE INDEX idempotency_created ON idempotency (created_at);

-- The change sequence: one row per change of a run (created, state,
-- progress, deleted), with the run's state and progress after it.  No
-- foreign key: the events of a deleted run outlive it.  htatd keeps the
-- newest 10,000 rows; AUTOINCREMENT keeps seq growing across the pruning.
CREATE TABLE changes (
	seq      INTEGER PRIMARY KEY AUTOINCREMENT,
	run_id   INTEGER NOT NULL,
	kind     TEXT NOT NULL CHECK (kind IN ('created', 'state', 'progress', 'deleted')),
	state    TEXT NOT NULL,
	progress REAL NOT NULL,
	at       INTEGER NOT NULL
) STRICT;
