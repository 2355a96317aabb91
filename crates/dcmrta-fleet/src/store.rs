//! The transport orders in the database (SQLite by default, PostgreSQL by URL), so a restart
//! loses nothing: an order is answered `201` only once its row is committed, and every status
//! change the manager makes is written in order by one writer.
//!
//! Migrations are compiled in (`migrations/fleet/{sqlite,postgres}`) and recorded in their own
//! table, `_dcmrta_fleet_migrations`, so the adapter can share a database with `dcmrta serve`.
//! Queries use `$N` placeholders, which both backends accept.

use std::borrow::Cow;
use std::time::Duration;

use dcmrta_api::{Point, TransportOrder, TransportStatus};
use sqlx::any::{AnyPoolOptions, AnyRow};
use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::{AnyPool, Row, SqlStr};

use crate::manager::Stored;

/// A connected, migrated database of transport orders.
#[derive(Debug, Clone)]
pub struct Store {
    pool: AnyPool,
}

/// What inserting an order found.
#[derive(Debug, Clone, PartialEq)]
pub enum Inserted {
    /// A new row.
    New,
    /// The same id with the same body: the stored order.
    Existing(Box<TransportOrder>),
    /// The same id with another body.
    Conflict,
}

fn migrator(url: &str) -> Migrator {
    let sql = if url.starts_with("postgres") {
        include_str!("../../../migrations/fleet/postgres/0001_transport_orders.sql")
    } else {
        include_str!("../../../migrations/fleet/sqlite/0001_transport_orders.sql")
    };
    let mut migrator = Migrator::with_migrations(vec![Migration::new(
        1,
        Cow::Borrowed("transport orders"),
        MigrationType::Simple,
        SqlStr::from_static(sql),
        false,
    )]);
    // The service's migrations live in sqlx's default table; ours must not meet them there.
    migrator.dangerous_set_table_name("_dcmrta_fleet_migrations");
    migrator
}

const COLUMNS: &str = "id, seq, pickup_x, pickup_y, drop_x, drop_y, status, vehicle, \
    vda_order_id, vda_order, attempts, failure, submitted_at_ms, assigned_at_ms, picked_at_ms, \
    delivered_at_ms, ttd_s";

impl Store {
    /// Connects to `url` (`sqlite://FILE?mode=rwc`, `sqlite::memory:`, `postgres://…`) and
    /// applies the migrations.
    pub async fn connect(url: &str, max_connections: u32) -> Result<Store, sqlx::Error> {
        sqlx::any::install_default_drivers();
        let pool = AnyPoolOptions::new()
            .max_connections(max_connections.max(1))
            .acquire_timeout(Duration::from_secs(5))
            .connect(url)
            .await?;
        migrator(url).run(&pool).await?;
        if url.starts_with("sqlite") && !url.contains(":memory:") {
            sqlx::query("PRAGMA journal_mode = WAL").execute(&pool).await?;
        }
        Ok(Store { pool })
    }

    /// Whether the database answers within a second.
    pub async fn ping(&self) -> bool {
        let query = sqlx::query("SELECT 1").execute(&self.pool);
        matches!(tokio::time::timeout(Duration::from_secs(1), query).await, Ok(Ok(_)))
    }

    /// The largest queue position stored (0 if none).
    pub async fn max_seq(&self) -> Result<u64, sqlx::Error> {
        let row = sqlx::query("SELECT COALESCE(MAX(seq), 0) FROM transport_orders")
            .fetch_one(&self.pool)
            .await?;
        Ok(u64::try_from(row.try_get::<i64, _>(0)?).unwrap_or(0))
    }

    /// Inserts a new queued order with its posted `body`, unless its id exists.
    pub async fn insert(
        &self,
        order: &TransportOrder,
        seq: u64,
        body: &str,
    ) -> Result<Inserted, sqlx::Error> {
        let done = sqlx::query(
            "INSERT INTO transport_orders (id, seq, body, pickup_x, pickup_y, drop_x, drop_y, \
             status, attempts, submitted_at_ms) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, 0, $9) \
             ON CONFLICT (id) DO NOTHING",
        )
        .bind(&order.id)
        .bind(i64::try_from(seq).unwrap_or(i64::MAX))
        .bind(body)
        .bind(i64::from(order.pickup.x))
        .bind(i64::from(order.pickup.y))
        .bind(i64::from(order.drop.x))
        .bind(i64::from(order.drop.y))
        .bind(TransportStatus::Queued.as_str())
        .bind(order.submitted_at_ms)
        .execute(&self.pool)
        .await?;
        if done.rows_affected() == 1 {
            return Ok(Inserted::New);
        }
        let row = sqlx::query("SELECT body FROM transport_orders WHERE id = $1")
            .bind(&order.id)
            .fetch_one(&self.pool)
            .await?;
        if row.try_get::<String, _>(0)? != body {
            return Ok(Inserted::Conflict);
        }
        match self.get(&order.id).await? {
            Some(existing) => Ok(Inserted::Existing(Box::new(existing))),
            None => Ok(Inserted::Conflict),
        }
    }

    /// Writes the orders' new statuses, in order, in one transaction: all or none (a VDA 5050
    /// order is kept unless a new one is given).
    pub async fn save_all(&self, batch: &[Stored]) -> Result<(), sqlx::Error> {
        let mut tx = self.pool.begin().await?;
        for stored in batch {
            let o = &stored.order;
            sqlx::query(
                "UPDATE transport_orders SET status = $2, vehicle = $3, vda_order_id = $4, \
                 vda_order = COALESCE($5, vda_order), attempts = $6, failure = $7, \
                 assigned_at_ms = $8, picked_at_ms = $9, delivered_at_ms = $10, ttd_s = $11 \
                 WHERE id = $1",
            )
            .bind(&o.id)
            .bind(o.status.as_str())
            .bind(o.vehicle.as_deref())
            .bind(o.vda_order_id.as_deref())
            .bind(stored.vda_order.as_deref())
            .bind(i64::from(o.attempts))
            .bind(o.failure.as_deref())
            .bind(o.assigned_at_ms)
            .bind(o.picked_at_ms)
            .bind(o.delivered_at_ms)
            .bind(o.ttd_s)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await
    }

    /// The order `id`, if stored.
    pub async fn get(&self, id: &str) -> Result<Option<TransportOrder>, sqlx::Error> {
        let sql = format!("SELECT {COLUMNS} FROM transport_orders WHERE id = $1");
        let row = sqlx::query(sqlx::AssertSqlSafe(sql)).bind(id).fetch_optional(&self.pool).await?;
        row.map(|r| read(&r).map(|s| s.order)).transpose()
    }

    /// Every order not delivered or failed, oldest first: what a restarted adapter takes up.
    pub async fn active(&self) -> Result<Vec<Stored>, sqlx::Error> {
        let sql = format!(
            "SELECT {COLUMNS} FROM transport_orders WHERE status NOT IN ('delivered', 'failed') \
             ORDER BY seq"
        );
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql)).fetch_all(&self.pool).await?;
        rows.iter().map(read).collect()
    }

    /// Closes the pool.
    pub async fn close(&self) {
        self.pool.close().await;
    }
}

fn read(row: &AnyRow) -> Result<Stored, sqlx::Error> {
    let u32_of = |name: &str| -> Result<u32, sqlx::Error> {
        let v: i64 = row.try_get(name)?;
        u32::try_from(v).map_err(|e| sqlx::Error::Decode(Box::new(e)))
    };
    let status: String = row.try_get("status")?;
    let status = TransportStatus::parse(&status)
        .ok_or_else(|| sqlx::Error::Decode(format!("unknown status '{status}'").into()))?;
    let order = TransportOrder {
        id: row.try_get("id")?,
        pickup: Point { x: u32_of("pickup_x")?, y: u32_of("pickup_y")? },
        drop: Point { x: u32_of("drop_x")?, y: u32_of("drop_y")? },
        status,
        vehicle: row.try_get("vehicle")?,
        vda_order_id: row.try_get("vda_order_id")?,
        attempts: u32_of("attempts")?,
        failure: row.try_get("failure")?,
        submitted_at_ms: row.try_get("submitted_at_ms")?,
        assigned_at_ms: row.try_get("assigned_at_ms")?,
        picked_at_ms: row.try_get("picked_at_ms")?,
        delivered_at_ms: row.try_get("delivered_at_ms")?,
        ttd_s: row.try_get("ttd_s")?,
    };
    let seq: i64 = row.try_get("seq")?;
    Ok(Stored { order, seq: u64::try_from(seq).unwrap_or(0), vda_order: row.try_get("vda_order")? })
}
