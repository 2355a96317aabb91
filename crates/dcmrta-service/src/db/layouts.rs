//! The `layouts` table: layouts registered through `PUT /v1/layouts/{name}`.

use sqlx::Row;

use super::Db;

/// A registered layout as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredLayout {
    /// Registry name.
    pub name: String,
    /// The uploaded text.
    pub source: String,
    /// Columns.
    pub width: i64,
    /// Rows.
    pub height: i64,
    /// Changes on every write.
    pub revision: String,
    /// Unix milliseconds of the last write.
    pub updated_at_ms: i64,
}

impl Db {
    /// The registered layout `name`, if any.
    pub async fn layout(&self, name: &str) -> Result<Option<StoredLayout>, sqlx::Error> {
        let row = sqlx::query(
            "SELECT name, source, width, height, revision, updated_at_ms FROM layouts \
             WHERE name = $1",
        )
        .bind(name.to_owned())
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| {
            Ok(StoredLayout {
                name: r.try_get(0)?,
                source: r.try_get(1)?,
                width: r.try_get(2)?,
                height: r.try_get(3)?,
                revision: r.try_get(4)?,
                updated_at_ms: r.try_get(5)?,
            })
        })
        .transpose()
    }

    /// The revision of the registered layout `name`, if any (cheaper than [`Db::layout`]).
    pub async fn layout_revision(&self, name: &str) -> Result<Option<String>, sqlx::Error> {
        let row = sqlx::query("SELECT revision FROM layouts WHERE name = $1")
            .bind(name.to_owned())
            .fetch_optional(&self.pool)
            .await?;
        row.map(|r| r.try_get(0)).transpose()
    }

    /// All registered layouts without their source, ordered by name.
    pub async fn layouts(&self) -> Result<Vec<StoredLayout>, sqlx::Error> {
        let rows = sqlx::query(
            "SELECT name, width, height, revision, updated_at_ms FROM layouts ORDER BY name",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter()
            .map(|r| {
                Ok(StoredLayout {
                    name: r.try_get(0)?,
                    source: String::new(),
                    width: r.try_get(1)?,
                    height: r.try_get(2)?,
                    revision: r.try_get(3)?,
                    updated_at_ms: r.try_get(4)?,
                })
            })
            .collect()
    }

    /// Inserts or replaces a layout; returns whether it existed before.
    pub async fn put_layout(&self, layout: &StoredLayout) -> Result<bool, sqlx::Error> {
        let mut tx = self.pool.begin().await?;
        let existed = sqlx::query("SELECT 1 FROM layouts WHERE name = $1")
            .bind(layout.name.clone())
            .fetch_optional(&mut *tx)
            .await?
            .is_some();
        sqlx::query(
            "INSERT INTO layouts (name, source, width, height, revision, updated_at_ms) \
             VALUES ($1, $2, $3, $4, $5, $6) \
             ON CONFLICT (name) DO UPDATE SET source = excluded.source, \
             width = excluded.width, height = excluded.height, revision = excluded.revision, \
             updated_at_ms = excluded.updated_at_ms",
        )
        .bind(layout.name.clone())
        .bind(layout.source.clone())
        .bind(layout.width)
        .bind(layout.height)
        .bind(layout.revision.clone())
        .bind(layout.updated_at_ms)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(existed)
    }

    /// Deletes a layout; returns whether it existed.
    pub async fn delete_layout(&self, name: &str) -> Result<bool, sqlx::Error> {
        let done = sqlx::query("DELETE FROM layouts WHERE name = $1")
            .bind(name.to_owned())
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected() > 0)
    }
}
