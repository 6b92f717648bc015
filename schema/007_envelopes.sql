-- 007_envelopes.sql -- HBE guidance envelopes (issue 22): for a base setup,
-- a population and a list of HBE centre-of-mass positions, the largest HBE
-- mass each person stays within a limit at, found by a search over mass
-- whose runs are ordinary runs of one batch.
--
-- envelopes has one row per envelope: batch_id is the batch holding every
-- run of it (the batch's spec says {"envelope": id}); spec is the request
-- as resolved (the people drawn, the defaults filled in).  state is
-- 'running' while any of its runs is queued or running, 'done' once none
-- is (a retry of one of its runs makes it 'running' again).
CREATE TABLE envelopes (
	id          INTEGER PRIMARY KEY,
	batch_id    INTEGER REFERENCES batches (id) ON DELETE SET NULL,
	spec        TEXT NOT NULL CHECK (json_valid(spec)),
	state       TEXT NOT NULL DEFAULT 'running' CHECK (state IN ('running', 'done')),
	created_at  INTEGER NOT NULL,
	finished_at INTEGER
) STRICT;

-- One row per run of an envelope: which person (index into spec.people)
-- and which CoM position (index into spec.com.values_m) it probes, at which
-- HBE mass.  What the run found is its result (results.summary); the
-- search state of a (person, CoM) cell is derived from its rows each time
-- (core/envelope.c), so nothing here can disagree with the runs.  A
-- deleted run takes its row with it.
CREATE TABLE envelope_runs (
	run_id      INTEGER PRIMARY KEY REFERENCES runs (id) ON DELETE CASCADE,
	envelope_id INTEGER NOT NULL REFERENCES envelopes (id) ON DELETE CASCADE,
	person      INTEGER NOT NULL CHECK (person >= 0),
	com         INTEGER NOT NULL CHECK (com >= 0),
	mass_kg     REAL NOT NULL
) STRICT;

-- A cell's runs, and an envelope's runs in cell order.
CREATE INDEX envelope_runs_cell ON envelope_runs (envelope_id, person, com, run_id);
