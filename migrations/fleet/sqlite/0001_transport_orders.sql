-- The fleet adapter's transport orders (`dcmrta fleet`), one row per order the warehouse system
-- posted. The adapter keeps its own migration table (_dcmrta_fleet_migrations), so it can share a
-- database with `dcmrta serve`.
-- `body` is the order as posted (canonical JSON): a second post of the same id is compared with
-- it. `seq` orders the queue (older first). `vda_order` is the VDA 5050 order of the current
-- attempt, so a restarted adapter can follow a vehicle that is still driving it.
-- Times are Unix milliseconds; `ttd_s` is fleet seconds from sending the order to the pick.
CREATE TABLE transport_orders (
    id              TEXT    PRIMARY KEY,
    seq             BIGINT  NOT NULL,
    body            TEXT    NOT NULL,
    pickup_x        BIGINT  NOT NULL,
    pickup_y        BIGINT  NOT NULL,
    drop_x          BIGINT  NOT NULL,
    drop_y          BIGINT  NOT NULL,
    status          TEXT    NOT NULL,
    vehicle         TEXT,
    vda_order_id    TEXT,
    vda_order       TEXT,
    attempts        BIGINT  NOT NULL,
    failure         TEXT,
    submitted_at_ms BIGINT  NOT NULL,
    assigned_at_ms  BIGINT,
    picked_at_ms    BIGINT,
    delivered_at_ms BIGINT,
    ttd_s           REAL
);

CREATE INDEX transport_orders_status ON transport_orders (status);
