//! The one expiring cache of what the service reads from the database (registered layouts,
//! experiments, policy versions): each value is used for a time-to-live, then re-read; while
//! the database fails, a stale value serves rather than failing the request.

use std::collections::HashMap;
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

use crate::db::Db;
use crate::problem::ApiError;

/// A cached value and whether its time-to-live has not yet run out.
#[derive(Debug, Clone)]
pub struct Cached<V> {
    /// The value.
    pub value: V,
    /// Read from the database less than the time-to-live ago.
    pub fresh: bool,
}

/// Values by name, each kept for a time-to-live.
#[derive(Debug)]
pub struct Expiring<V> {
    ttl: Duration,
    map: Mutex<HashMap<String, (V, Instant)>>,
}

impl<V: Clone> Expiring<V> {
    /// An empty cache whose values are re-read after `ttl`.
    pub fn new(ttl: Duration) -> Self {
        Expiring { ttl, map: Mutex::new(HashMap::new()) }
    }

    /// The value cached under `key`, fresh or stale.
    pub fn peek(&self, key: &str) -> Option<Cached<V>> {
        let map = self.map.lock().unwrap_or_else(PoisonError::into_inner);
        map.get(key).map(|(value, checked)| Cached {
            value: value.clone(),
            fresh: checked.elapsed() < self.ttl,
        })
    }

    /// The value under `key` if it is fresh.
    pub fn fresh(&self, key: &str) -> Option<V> {
        self.peek(key).filter(|c| c.fresh).map(|c| c.value)
    }

    /// Caches `value` under `key`, fresh from now.
    pub fn put(&self, key: &str, value: V) {
        let mut map = self.map.lock().unwrap_or_else(PoisonError::into_inner);
        map.insert(key.to_owned(), (value, Instant::now()));
    }

    /// Drops `key` (deleted, or changed through this replica).
    pub fn forget(&self, key: &str) {
        self.map.lock().unwrap_or_else(PoisonError::into_inner).remove(key);
    }
}

/// What to answer when reading from `db` failed with `error`: the stale value if there is one
/// (better than failing the request while the database is down), else the 503.
pub fn stale_or_unavailable<V>(
    cached: Option<Cached<V>>,
    db: &Db,
    error: sqlx::Error,
) -> Result<V, ApiError> {
    match cached {
        Some(c) => {
            tracing::warn!(error = %error, "database error; serving a cached copy");
            Ok(c.value)
        }
        None => Err(db.unavailable(error)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_go_stale_after_their_ttl() {
        let cache = Expiring::new(Duration::from_millis(30));
        assert!(cache.peek("a").is_none());
        cache.put("a", 1);
        assert_eq!(cache.fresh("a"), Some(1));
        std::thread::sleep(Duration::from_millis(40));
        let stale = cache.peek("a").unwrap();
        assert_eq!((stale.value, stale.fresh), (1, false));
        assert_eq!(cache.fresh("a"), None);
        cache.forget("a");
        assert!(cache.peek("a").is_none());
    }
}
