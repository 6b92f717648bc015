-- 002_slurm_jobs.sql -- the Slurm job of a run (issue "Beyond one machine").
--
-- With the slurm executor a running run is a Slurm job rather than a child
-- of htatd: its job id is kept so that a restarted htatd re-attaches to the
-- job instead of submitting the run again.  NULL for local runs and for
-- every run that is not running.
ALTER TABLE runs ADD COLUMN job_id TEXT;

CREATE INDEX runs_job ON runs (job_id) WHERE job_id IS NOT NULL;
