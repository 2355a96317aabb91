//! Layouts the service can allocate on, and one navigator per layout shared by all requests.
//!
//! Built-in layouts are compiled in and built on first use. Registered layouts live in the
//! database so that every replica sees them; a replica keeps each one it has loaded, with its
//! `GridNav` (and so its distance-field cache), and re-checks the stored revision after
//! `ttl`, so a layout replaced through another replica is picked up within `ttl`. While the
//! database is unavailable a cached copy keeps being used.
//!
//! The `direct` metric needs no grid: a [`Map::Direct`] is only its bounds.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use dcmrta_layout::{BUILTIN_NAMES, BuiltinSpec, Cell, CellKind, Layout, LayoutError, MAX_SIDE};
use dcmrta_nav::{Connectivity, Direct, DistanceOracle, GridNav};

use super::cache::{Cached, Expiring, stale_or_unavailable};
use super::db::{Db, StoredLayout, now_ms};
use super::problem::{ApiError, ProblemKind};

/// What distances are measured on.
pub enum Map {
    /// An obstacle-free `width × height` grid with the Euclidean metric.
    Direct {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// A grid layout with 4-connected shortest paths from a shared cache.
    Grid(Arc<GridNav>),
}

/// A resolved layout: its name and navigator.
pub struct Entry {
    /// The name decisions are logged under (`direct:WxH` for the direct metric).
    pub name: String,
    /// The map.
    pub map: Map,
    /// For registered layouts, the stored revision this entry was built from.
    pub revision: Option<String>,
}

impl Entry {
    /// The metric.
    pub fn oracle(&self) -> &dyn DistanceOracle {
        match &self.map {
            Map::Direct { .. } => &Direct,
            Map::Grid(nav) => nav.as_ref(),
        }
    }

    /// Width and height of the grid.
    pub fn extent(&self) -> (u32, u32) {
        match &self.map {
            Map::Direct { width, height } => (*width, *height),
            Map::Grid(nav) => (nav.layout().width(), nav.layout().height()),
        }
    }

    /// Checks that `cell` can be used as a robot position or task end: on the grid and in the
    /// main area (so every distance between two usable cells is finite). `what` names the cell
    /// in the message; it is formatted only when the cell is refused.
    pub fn check_cell(&self, cell: Cell, what: std::fmt::Arguments<'_>) -> Result<(), ApiError> {
        let (width, height) = self.extent();
        if cell.x >= width || cell.y >= height {
            return Err(ApiError::unprocessable(
                ProblemKind::OffGrid,
                format!(
                    "{what} ({}, {}) is outside the {width}×{height} layout '{}'",
                    cell.x, cell.y, self.name
                ),
            ));
        }
        if let Map::Grid(nav) = &self.map {
            let layout = nav.layout();
            if !layout.is_passable(cell) {
                return Err(ApiError::unprocessable(
                    ProblemKind::BlockedCell,
                    format!(
                        "{what} ({}, {}) is a blocked cell of layout '{}'",
                        cell.x, cell.y, self.name
                    ),
                ));
            }
            if !layout.in_main_area(cell) {
                return Err(ApiError::unprocessable(
                    ProblemKind::UnreachableCell,
                    format!(
                        "{what} ({}, {}) cannot be reached from the main area of layout '{}'",
                        cell.x, cell.y, self.name
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Summary of a layout for listings.
pub fn summary_counts(layout: &Layout) -> (usize, usize, usize) {
    (
        layout.main_area().len(),
        layout.cells_of(CellKind::Pickup).len(),
        layout.cells_of(CellKind::Drop).len(),
    )
}

/// Most generated (`gen:WxH`) layouts kept with their navigators (least recently used
/// first out): each holds its grid and a distance-field cache of up to `--nav-cache-mib`.
pub const MAX_GENERATED: usize = 8;

/// Default of `--max-generated-cells`: the largest `gen:WxH` a request may name, W × H
/// (1024 × 1024 builds in a fraction of a second and takes a few MB).
pub const DEFAULT_MAX_GENERATED_CELLS: u64 = 1 << 20;

/// Whether `name` is a built-in layout name (the parametric `direct:WxH` and `gen:WxH`
/// included, whatever their size).
pub fn is_builtin(name: &str) -> bool {
    BuiltinSpec::reserves(name)
}

/// Checks a name for registration: the service's name rule, and not a built-in.
pub fn check_new_name(name: &str) -> Result<(), ApiError> {
    if is_builtin(name) {
        return Err(ApiError::Conflict(format!(
            "'{name}' is a built-in layout; built-ins cannot be replaced or deleted"
        )));
    }
    super::names::check(name, "layout name", ProblemKind::InvalidLayoutName)
}

/// The layouts of one service instance.
pub struct Registry {
    db: Db,
    ttl: Duration,
    cache_bytes: usize,
    max_generated_cells: u64,
    builtins: Mutex<HashMap<&'static str, Arc<Entry>>>,
    /// Generated layouts by canonical name (`gen:64x64`), least recently used first out.
    generated: Mutex<lru::LruCache<String, Arc<Entry>>>,
    registered: Expiring<Arc<Entry>>,
}

impl Registry {
    /// A registry over `db`; `cache_bytes` is each grid navigator's distance-field budget.
    pub fn new(db: Db, ttl: Duration, cache_bytes: usize) -> Self {
        Registry {
            db,
            ttl,
            cache_bytes,
            max_generated_cells: DEFAULT_MAX_GENERATED_CELLS,
            builtins: Mutex::new(HashMap::new()),
            generated: Mutex::new(lru::LruCache::new(
                std::num::NonZeroUsize::new(MAX_GENERATED).unwrap_or(std::num::NonZeroUsize::MIN),
            )),
            registered: Expiring::new(ttl),
        }
    }

    /// This registry refusing `gen:WxH` names with W × H above `cells`.
    pub fn with_max_generated_cells(mut self, cells: u64) -> Self {
        self.max_generated_cells = cells;
        self
    }

    /// How long a cached registered layout (or experiment) is used before it is re-checked.
    pub fn ttl(&self) -> Duration {
        self.ttl
    }

    /// The database the registry stores layouts in.
    pub fn db(&self) -> &Db {
        &self.db
    }

    fn grid_entry(&self, name: &str, layout: Layout, revision: Option<String>) -> Arc<Entry> {
        let nav = GridNav::with_cache_bytes(Arc::new(layout), Connectivity::Four, self.cache_bytes);
        Arc::new(Entry { name: name.to_owned(), map: Map::Grid(Arc::new(nav)), revision })
    }

    /// The fixed built-in layout `name` (`direct` not included), built once. These are
    /// compiled in and at most 256 × 256, so building one on first use is cheap.
    pub fn builtin(&self, name: &str) -> Option<Arc<Entry>> {
        let Ok(BuiltinSpec::Fixed(fixed)) = BuiltinSpec::parse(name) else {
            return None;
        };
        if fixed == "direct" {
            return None;
        }
        let mut builtins = self.builtins.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(e) = builtins.get(fixed) {
            return Some(Arc::clone(e));
        }
        let layout = BuiltinSpec::Fixed(fixed).build(fixed).ok()?;
        let entry = self.grid_entry(fixed, layout, None);
        builtins.insert(fixed, Arc::clone(&entry));
        Some(entry)
    }

    /// `direct:WxH` or `gen:WxH`, named as the CLI names them; the size is checked before
    /// anything is built. A `direct` floor is only its bounds. A generated layout is built on
    /// the blocking pool (never on an async worker) once, and kept under its canonical name
    /// (`gen:0064X64` is `gen:64x64`), at most [`MAX_GENERATED`] of them.
    async fn parametric(&self, name: &str) -> Result<Arc<Entry>, ApiError> {
        let spec = BuiltinSpec::parse(name).map_err(|e| match e {
            LayoutError::Dimensions(m) => {
                ApiError::unprocessable(ProblemKind::InvalidSize, format!("layout {name}: {m}"))
            }
            other => ApiError::unprocessable(ProblemKind::UnknownLayout, other.to_string()),
        })?;
        let (width, height) = spec.size();
        match spec {
            BuiltinSpec::Direct { .. } => return Ok(direct_entry(width, height)),
            BuiltinSpec::Generated { .. } => {}
            BuiltinSpec::Fixed(_) => return Err(unknown_layout(name)),
        }
        let cells = u64::from(width) * u64::from(height);
        if cells > self.max_generated_cells {
            return Err(ApiError::unprocessable(
                ProblemKind::LayoutTooLarge,
                format!(
                    "layout {name} has {cells} cells; generated layouts in requests are limited                      to {} cells (--max-generated-cells)",
                    self.max_generated_cells
                ),
            ));
        }
        let canonical = spec.to_string();
        if let Some(e) =
            self.generated.lock().unwrap_or_else(PoisonError::into_inner).get(&canonical)
        {
            return Ok(Arc::clone(e));
        }
        let built = {
            let canonical = canonical.clone();
            tokio::task::spawn_blocking(move || spec.build(&canonical))
        };
        let layout = built
            .await
            .map_err(|e| ApiError::Internal(format!("building layout {canonical} failed: {e}")))?
            .map_err(|e| {
                ApiError::unprocessable(ProblemKind::InvalidSize, format!("layout {name}: {e}"))
            })?;
        let entry = self.grid_entry(&canonical, layout, None);
        let mut generated = self.generated.lock().unwrap_or_else(PoisonError::into_inner);
        // Another request may have built it meanwhile: keep the first, so one cache serves all.
        Ok(Arc::clone(generated.get_or_insert(canonical, || entry)))
    }

    /// The layout a request names: `direct` (with its optional size) or `direct:WxH`, a
    /// built-in (`gen:WxH` included) or a registered layout.
    pub async fn resolve(
        &self,
        name: &str,
        width: Option<u32>,
        height: Option<u32>,
    ) -> Result<Arc<Entry>, ApiError> {
        if name == "direct" {
            let (width, height) = (width.unwrap_or(64), height.unwrap_or(64));
            dcmrta_layout::check_size(width, height).map_err(|_| {
                ApiError::unprocessable(
                    ProblemKind::InvalidSize,
                    format!(
                        "direct layout {width}×{height} is outside 1×1 ..= {MAX_SIDE}×{MAX_SIDE}"
                    ),
                )
            })?;
            return Ok(direct_entry(width, height));
        }
        if width.is_some() || height.is_some() {
            return Err(ApiError::unprocessable(
                ProblemKind::InvalidSize,
                format!("width and height apply only to layout \"direct\", not to '{name}'"),
            ));
        }
        if let Some(entry) = self.builtin(name) {
            return Ok(entry);
        }
        if BuiltinSpec::is_parametric(name) {
            return self.parametric(name).await;
        }
        if is_builtin(name) {
            return Err(unknown_layout(name));
        }
        self.registered(name).await?.ok_or_else(|| unknown_layout(name))
    }

    /// A registered layout, from the local cache while fresh, else from the database.
    pub async fn registered(&self, name: &str) -> Result<Option<Arc<Entry>>, ApiError> {
        let cached = self.registered.peek(name);
        if let Some(Cached { value, fresh: true }) = &cached {
            return Ok(Some(Arc::clone(value)));
        }
        let revision = match self.db.layout_revision(name).await {
            Ok(r) => r,
            Err(e) => return stale_or_unavailable(cached, &self.db, e).map(Some),
        };
        let Some(revision) = revision else {
            self.forget(name);
            return Ok(None);
        };
        if let Some(Cached { value: entry, .. }) = cached
            && entry.revision.as_deref() == Some(revision.as_str())
        {
            self.registered.put(name, Arc::clone(&entry));
            return Ok(Some(entry));
        }
        let Some(stored) = self.db.layout(name).await.map_err(|e| self.db.unavailable(e))? else {
            self.forget(name);
            return Ok(None);
        };
        let layout = dcmrta_layout::parse(&stored.source, name).map_err(|e| {
            ApiError::Internal(format!("stored layout '{name}' no longer parses: {e}"))
        })?;
        let entry = self.grid_entry(name, layout, Some(stored.revision));
        self.remember(name, Arc::clone(&entry));
        Ok(Some(entry))
    }

    /// Parses and stores a layout; returns its entry and whether it replaced one.
    pub async fn put(&self, name: &str, source: String) -> Result<(Arc<Entry>, bool), ApiError> {
        check_new_name(name)?;
        let layout = parse_upload(&source)?;
        let stored = StoredLayout {
            name: name.to_owned(),
            source,
            width: i64::from(layout.width()),
            height: i64::from(layout.height()),
            revision: uuid::Uuid::new_v4().to_string(),
            updated_at_ms: now_ms(),
        };
        let existed = self.db.put_layout(&stored).await.map_err(|e| self.db.unavailable(e))?;
        let entry = self.grid_entry(name, layout.with_name(name), Some(stored.revision));
        self.remember(name, Arc::clone(&entry));
        Ok((entry, existed))
    }

    /// Deletes a registered layout; `false` if there was none.
    pub async fn delete(&self, name: &str) -> Result<bool, ApiError> {
        if is_builtin(name) {
            return Err(ApiError::Conflict(format!(
                "'{name}' is a built-in layout; built-ins cannot be replaced or deleted"
            )));
        }
        let existed = self.db.delete_layout(name).await.map_err(|e| self.db.unavailable(e))?;
        self.forget(name);
        Ok(existed)
    }

    fn remember(&self, name: &str, entry: Arc<Entry>) {
        self.registered.put(name, entry);
    }

    fn forget(&self, name: &str) {
        self.registered.forget(name);
    }
}

/// Parses uploaded layout text; syntax errors are 400, invalid layouts 422.
pub fn parse_upload(source: &str) -> Result<Layout, ApiError> {
    dcmrta_layout::parse(source, "<request body>").map_err(|e| match e {
        LayoutError::Parse(p) => ApiError::BadLayout(p.to_string()),
        other => ApiError::unprocessable(ProblemKind::InvalidLayout, other.to_string()),
    })
}

/// The obstacle-free `width × height` floor (sides already checked): only its bounds.
fn direct_entry(width: u32, height: u32) -> Arc<Entry> {
    Arc::new(Entry {
        name: format!("direct:{width}x{height}"),
        map: Map::Direct { width, height },
        revision: None,
    })
}

fn unknown_layout(name: &str) -> ApiError {
    ApiError::unprocessable(
        ProblemKind::UnknownLayout,
        format!(
            "unknown layout '{name}': expected direct, a built-in ({}) or a registered layout",
            BUILTIN_NAMES
                .iter()
                .filter(|n| **n != "direct")
                .copied()
                .collect::<Vec<_>>()
                .join(", ")
        ),
    )
}
