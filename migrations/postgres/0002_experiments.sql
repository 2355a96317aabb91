-- A/B experiments (issue 6). An experiment routes allocation requests to one of its arms by a
-- deterministic hash of (experiment name, unit id), so every replica routes alike with no
-- shared memory; the arms and their weights are fixed at creation. `arms` is JSON:
-- [{"policy": "mpdm", "weight": 1}, ...]. `unit` is robot, fleet or request. Times are Unix
-- milliseconds; `starts_at_ms`/`stops_at_ms` bound when the experiment takes requests, and
-- `stopped_at_ms` is set by POST /v1/experiments/{name}/stop.
CREATE TABLE experiments (
    name          TEXT    PRIMARY KEY,
    arms          TEXT    NOT NULL,
    unit          TEXT    NOT NULL,
    min_outcomes  BIGINT  NOT NULL,
    created_at_ms BIGINT  NOT NULL,
    starts_at_ms  BIGINT,
    stops_at_ms   BIGINT,
    stopped_at_ms BIGINT
);

-- The experiment and arm a decision was made under (NULL for a plain policy request).
ALTER TABLE decisions ADD COLUMN experiment TEXT;
ALTER TABLE decisions ADD COLUMN arm TEXT;
CREATE INDEX decisions_experiment ON decisions (experiment, arm);

-- Observed outcomes, one per decision, reported by POST /v1/decisions/{id}/outcome. Decisions
-- are logged asynchronously, so the handler waits briefly for a decision still in a replica's
-- buffer; once its row is there, its experiment and arm are copied here, so a report reads the
-- outcome statistics from this table alone. No foreign key: the decision log may be pruned
-- independently of the outcomes. `ttd` is the observed travel delay to the pickup in seconds,
-- `completion_s` the optional time to complete the task.
CREATE TABLE outcomes (
    decision_id    TEXT    PRIMARY KEY,
    experiment     TEXT,
    arm            TEXT,
    ttd            DOUBLE PRECISION NOT NULL,
    completion_s   DOUBLE PRECISION,
    reported_at_ms BIGINT  NOT NULL
);

CREATE INDEX outcomes_experiment ON outcomes (experiment, arm);
