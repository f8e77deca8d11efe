-- The PostgreSQL job store, version 1: the SQLite store's tables (api/store.py), with what
-- several service instances need to share them: who submitted a job, who runs it and until
-- when (a lease), and a cancel request that any instance may make.
-- Times are seconds since the epoch, as in the SQLite store; leases use the server's clock.

CREATE TABLE jobs (
    id TEXT COLLATE "C" PRIMARY KEY,
    status TEXT NOT NULL,
    created_at DOUBLE PRECISION NOT NULL,
    updated_at DOUBLE PRECISION NOT NULL,
    started_at DOUBLE PRECISION,
    finished_at DOUBLE PRECISION,
    attempts INTEGER NOT NULL DEFAULT 0,
    scenario_name TEXT NOT NULL,
    scenario JSON NOT NULL,
    progress JSON,
    result JSON,
    error TEXT,
    -- the instance that accepted the job, the one that has claimed it (NULL: waiting for a
    -- worker), the end of that claim's lease, and whether a cancel has been asked for
    submitted_by TEXT,
    owner TEXT,
    lease_until DOUBLE PRECISION,
    cancel_requested BOOLEAN NOT NULL DEFAULT FALSE
);
CREATE INDEX jobs_status ON jobs (status, created_at);
CREATE INDEX jobs_created ON jobs (created_at);
CREATE INDEX jobs_finished ON jobs (finished_at);
-- what a worker claims next: the oldest job nobody has claimed
CREATE INDEX jobs_waiting ON jobs (created_at, id) WHERE status = 'queued' AND owner IS NULL;
CREATE INDEX jobs_owner ON jobs (owner) WHERE owner IS NOT NULL;

CREATE TABLE uploads (
    id TEXT COLLATE "C" PRIMARY KEY,
    job_id TEXT COLLATE "C" NOT NULL REFERENCES jobs (id),
    created_at DOUBLE PRECISION NOT NULL,
    endpoint TEXT NOT NULL,
    verify BOOLEAN NOT NULL,
    status TEXT NOT NULL,
    ack TEXT,
    verified BOOLEAN,
    items INTEGER NOT NULL,
    partial BOOLEAN NOT NULL,
    error TEXT,
    elapsed_s DOUBLE PRECISION NOT NULL,
    forced BOOLEAN NOT NULL DEFAULT FALSE,
    forced_reasons JSON NOT NULL DEFAULT '[]'
);
CREATE INDEX uploads_job ON uploads (job_id, created_at);

CREATE TABLE idempotency (
    scope TEXT COLLATE "C" NOT NULL,
    key TEXT COLLATE "C" NOT NULL,
    fingerprint TEXT NOT NULL,
    created_at DOUBLE PRECISION NOT NULL,
    resource TEXT,
    status INTEGER,
    PRIMARY KEY (scope, key)
);
CREATE INDEX idempotency_created ON idempotency (created_at);
