-- Learned policies uploaded through `PUT /v1/policies/{name}`, shared by every replica.
-- A version is immutable once stored: a replica that has loaded (name, version) keeps its
-- model, and `revision` (new on every insert) tells it when a deleted and re-uploaded version
-- has different bytes. `model` is the ONNX file as uploaded, loaded again by each replica, so
-- the loader stays the single definition of a valid model; `card` is the model's embedded card
-- as JSON text, kept apart so listings need not read the model bytes.
CREATE TABLE policies (
    name          TEXT    NOT NULL,
    version       TEXT    NOT NULL,
    model         BLOB    NOT NULL,
    card          TEXT,
    size_bytes    BIGINT  NOT NULL,
    revision      TEXT    NOT NULL,
    created_at_ms BIGINT  NOT NULL,
    PRIMARY KEY (name, version)
);
