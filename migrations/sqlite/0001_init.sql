-- Layouts registered through `PUT /v1/layouts/{name}`, shared by every replica.
-- `source` is the text as uploaded (MovingAI .map, SBPL .cfg or JSON grid); it is parsed again
-- when a replica loads it, so the loaders stay the single definition of a valid layout.
-- `revision` changes on every write; replicas compare it to know when a cached copy is stale.
CREATE TABLE layouts (
    name          TEXT    PRIMARY KEY,
    source        TEXT    NOT NULL,
    width         BIGINT  NOT NULL,
    height        BIGINT  NOT NULL,
    revision      TEXT    NOT NULL,
    updated_at_ms BIGINT  NOT NULL
);

-- One row per allocation decision, written in batches by the decision log.
-- Times are Unix milliseconds; ids of tasks and robots are at most 2^53 - 1, so they fit.
CREATE TABLE decisions (
    id            TEXT    PRIMARY KEY,
    decided_at_ms BIGINT  NOT NULL,
    layout        TEXT    NOT NULL,
    policy        TEXT    NOT NULL,
    version       TEXT    NOT NULL,
    free_robot    BIGINT  NOT NULL,
    task_id       BIGINT  NOT NULL,
    candidates    BIGINT  NOT NULL,
    latency_us    BIGINT  NOT NULL
);

CREATE INDEX decisions_decided_at ON decisions (decided_at_ms);
