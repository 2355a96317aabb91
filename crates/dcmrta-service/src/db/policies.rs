//! The `policies` table: learned policies uploaded through `PUT /v1/policies/{name}`, one row
//! per (name, version) with the model's bytes.

use sqlx::Row;

use super::Db;

/// A version as stored in the `policies` table, without the model bytes.
#[derive(Debug, Clone)]
pub struct StoredVersion {
    /// The version (immutable once stored).
    pub version: String,
    /// Changes on every insert, so a deleted and re-uploaded version is reloaded.
    pub revision: String,
    /// Unix milliseconds of the upload.
    pub created_at_ms: i64,
    /// Size of the model in bytes.
    pub size_bytes: i64,
    /// The model's card as JSON text, if it has one.
    pub card: Option<String>,
}

/// The version columns, in [`stored_version`]'s order.
const VERSION_COLUMNS: &str = "version, revision, created_at_ms, size_bytes, card";

/// The version columns of `r` from column `first` on.
fn stored_version(r: &sqlx::any::AnyRow, first: usize) -> Result<StoredVersion, sqlx::Error> {
    Ok(StoredVersion {
        version: r.try_get(first)?,
        revision: r.try_get(first + 1)?,
        created_at_ms: r.try_get(first + 2)?,
        size_bytes: r.try_get(first + 3)?,
        card: r.try_get(first + 4)?,
    })
}

impl Db {
    /// The names that have at least one uploaded version.
    pub async fn policy_names(&self) -> Result<Vec<String>, sqlx::Error> {
        let rows = sqlx::query("SELECT DISTINCT name FROM policies").fetch_all(&self.pool).await?;
        rows.iter().map(|r| r.try_get(0)).collect()
    }

    /// The uploaded versions of `name`, in no particular order.
    pub async fn policy_versions(&self, name: &str) -> Result<Vec<StoredVersion>, sqlx::Error> {
        let sql = format!("SELECT {VERSION_COLUMNS} FROM policies WHERE name = $1");
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(name.to_owned())
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(|r| stored_version(r, 0)).collect()
    }

    /// Every uploaded version with its name, in no particular order.
    pub async fn all_policy_versions(&self) -> Result<Vec<(String, StoredVersion)>, sqlx::Error> {
        let sql = format!("SELECT name, {VERSION_COLUMNS} FROM policies");
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql)).fetch_all(&self.pool).await?;
        rows.iter().map(|r| Ok((r.try_get(0)?, stored_version(r, 1)?))).collect()
    }

    /// The model bytes of `name`'s `stored` version, if that revision is still stored.
    pub async fn policy_model(
        &self,
        name: &str,
        stored: &StoredVersion,
    ) -> Result<Option<Vec<u8>>, sqlx::Error> {
        let row = sqlx::query(
            "SELECT model FROM policies WHERE name = $1 AND version = $2 AND revision = $3",
        )
        .bind(name.to_owned())
        .bind(stored.version.clone())
        .bind(stored.revision.clone())
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| r.try_get(0)).transpose()
    }

    /// `name`'s `version` with its model bytes, if stored.
    pub async fn policy_version_with_model(
        &self,
        name: &str,
        version: &str,
    ) -> Result<Option<(StoredVersion, Vec<u8>)>, sqlx::Error> {
        let sql = format!(
            "SELECT model, {VERSION_COLUMNS} FROM policies WHERE name = $1 AND version = $2"
        );
        let row = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(name.to_owned())
            .bind(version.to_owned())
            .fetch_optional(&self.pool)
            .await?;
        row.map(|r| Ok((stored_version(&r, 1)?, r.try_get(0)?))).transpose()
    }

    /// Stores a new version of `name`; `false` (and nothing written) if that version exists.
    pub async fn insert_policy(
        &self,
        name: &str,
        stored: &StoredVersion,
        model: &[u8],
    ) -> Result<bool, sqlx::Error> {
        let done = sqlx::query(
            "INSERT INTO policies (name, version, model, card, size_bytes, revision, \
             created_at_ms) VALUES ($1, $2, $3, $4, $5, $6, $7) \
             ON CONFLICT (name, version) DO NOTHING",
        )
        .bind(name.to_owned())
        .bind(stored.version.clone())
        .bind(model.to_vec())
        .bind(stored.card.clone())
        .bind(stored.size_bytes)
        .bind(stored.revision.clone())
        .bind(stored.created_at_ms)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() > 0)
    }

    /// Deletes `name`'s uploaded versions (only `version`, if given); whether any existed.
    pub async fn delete_policy(
        &self,
        name: &str,
        version: Option<&str>,
    ) -> Result<bool, sqlx::Error> {
        let done = match version {
            Some(v) => {
                sqlx::query("DELETE FROM policies WHERE name = $1 AND version = $2")
                    .bind(name.to_owned())
                    .bind(v.to_owned())
                    .execute(&self.pool)
                    .await
            }
            None => {
                sqlx::query("DELETE FROM policies WHERE name = $1")
                    .bind(name.to_owned())
                    .execute(&self.pool)
                    .await
            }
        }?;
        Ok(done.rows_affected() > 0)
    }
}
