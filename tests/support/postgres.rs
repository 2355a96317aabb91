//! PostgreSQL scaffolding shared by the service's unit tests (`crates/dcmrta-service`) and the
//! CLI's integration tests (`tests/cli`): a fresh database per test on the server that
//! `DCMRTA_TEST_POSTGRES_URL` names, dropped when the test ends, a failed assertion included.
//!
//! Both test sites include this file by path (`#[path = "…/tests/support/postgres.rs"]`); it
//! needs only `sqlx` (with `any` and `postgres`), `tokio` and `uuid`, which both have.
//! Without the variable a PostgreSQL test prints a `SKIPPED` line and passes without running.

/// The variable naming the PostgreSQL server: a URL whose database the test may connect to in
/// order to create and drop others.
pub const POSTGRES_URL_VARIABLE: &str = "DCMRTA_TEST_POSTGRES_URL";

/// A database of its own for one test, dropped (`WITH (FORCE)`) when this is dropped.
pub struct TestDatabase {
    url: String,
    base: String,
    name: String,
}

impl TestDatabase {
    /// A fresh database, or `None` after printing that the calling test did not run when
    /// [`POSTGRES_URL_VARIABLE`] is not set. Callable from a plain test and from inside a
    /// test's runtime alike.
    pub fn create() -> Option<TestDatabase> {
        let Ok(base) = std::env::var(POSTGRES_URL_VARIABLE) else {
            let test = std::thread::current().name().unwrap_or("this test").to_owned();
            println!("SKIPPED: {POSTGRES_URL_VARIABLE} is not set, so {test} did not run");
            return None;
        };
        let name = format!("dcmrta_test_{}", uuid::Uuid::new_v4().simple());
        admin_sql(&base, format!("CREATE DATABASE {name}")).expect("the test database is created");
        let (prefix, _) = base.rsplit_once('/').expect("the URL names a database");
        Some(TestDatabase { url: format!("{prefix}/{name}"), base, name })
    }

    /// The URL of the fresh database.
    pub fn url(&self) -> &str {
        &self.url
    }
}

impl Drop for TestDatabase {
    fn drop(&mut self) {
        // A failure here is not a second panic (that would abort a test already failing).
        let _ =
            admin_sql(&self.base, format!("DROP DATABASE IF EXISTS {} WITH (FORCE)", self.name));
    }
}

/// Runs `sql` on the database of `base`, on a thread and a runtime of its own: the caller may
/// be a plain test or a test's runtime (or be dropping a guard inside one). `Err` when it
/// panicked (the panic message is printed).
fn admin_sql(base: &str, sql: String) -> std::thread::Result<()> {
    let base = base.to_owned();
    std::thread::spawn(move || {
        tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap().block_on(
            async {
                sqlx::any::install_default_drivers();
                let pool = sqlx::AnyPool::connect(&base)
                    .await
                    .unwrap_or_else(|e| panic!("{POSTGRES_URL_VARIABLE} does not connect: {e}"));
                sqlx::query(sqlx::AssertSqlSafe(sql.clone()))
                    .execute(&pool)
                    .await
                    .unwrap_or_else(|e| panic!("{sql}: {e}"));
                pool.close().await;
            },
        )
    })
    .join()
}
