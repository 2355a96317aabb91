//! The policy registry: the baselines, the learned policies compiled into the binary (and
//! those of a policies directory), and learned policies uploaded through
//! `PUT /v1/policies/{name}`. Its handlers, `GET /v1/policies` and
//! `GET|PUT|DELETE /v1/policies/{name}`, are in [`policy_routes`](crate::policy_routes).
//!
//! **Names.** An allocation request names a baseline (`random`, `mpdm`, `rbts`, `lookahead`),
//! a learned policy `dcmrta/<name>` (its latest version) or one version of it,
//! `dcmrta/<name>@<version>`. The registry's paths take the bare `<name>` (`/v1/policies/A`),
//! because a `/` inside a path segment has to be percent-encoded; `dcmrta%2FA` is accepted
//! too. Names are 1–64 characters of `A–Z a–z 0–9 _ - .`, not starting with `.` and not a
//! baseline's name; versions are 1–64 of the same characters.
//!
//! **Sources.** At start the service loads the policies compiled into the binary
//! ([`Shipped::builtin`]) and every `*.onnx` file of its policies directory, if it has one
//! ([`Shipped::load_dir`]; a file replaces the built-in policy of its name); those live in
//! this replica's memory and cannot be replaced or deleted through the API. Uploads are
//! validated by loading them (the loader is the one definition of a valid model) and stored in
//! the database's `policies` table, so every replica serves them. A version is immutable:
//! uploading an existing one again is accepted only with identical bytes. Where a shipped
//! policy and an upload have the same name and version, the shipped one wins (it is what the
//! operator deployed with the binary).
//!
//! **Latest.** A name's latest version is the greatest in natural order: runs of digits compare
//! as numbers, so `2 < 10`, and ISO dates (`2026-12-15`) order by time.
//!
//! **Caching.** Each replica keeps the version list of every name it has resolved for the
//! registry's TTL (so uploads and deletions made through another replica are seen within it)
//! and each loaded model, an `Arc<OnnxPolicy>`, per (name, version) for as long as that
//! version's stored revision stays the same. While the database is unavailable, a cached list
//! keeps being used, and without one the shipped versions are.

use std::cmp::Ordering;
use std::collections::{BTreeMap, HashMap};
use std::path::Path as FsPath;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use dcmrta_alloc::{BASELINE_NAMES, Policy, baseline};
use dcmrta_api::{PolicyInfo, PolicyVersion};
use dcmrta_policy::{Card, OnnxPolicy, PolicySpec, PolicySpecError};

use super::cache::{Cached, Expiring, stale_or_unavailable};
use super::db::{Db, StoredVersion, now_ms};
use super::problem::{ApiError, ProblemKind};

/// The version reported for the baseline policies.
pub const POLICY_VERSION: &str = env!("CARGO_PKG_VERSION");

/// The prefix of learned policies' names in requests.
pub use dcmrta_policy::LEARNED_PREFIX;

/// The version of a learned policy whose card names none (and of an upload without
/// `?version=` and without a card).
pub const DEFAULT_VERSION: &str = "1";

/// A policy ready to decide, and the version reported with its decisions.
#[derive(Clone)]
pub struct Resolved {
    /// The policy; its name is what decisions report (`mpdm`, `dcmrta/A`).
    pub policy: Arc<dyn Policy>,
    /// The baselines' version is the service's; a learned policy's is its registry version.
    pub version: String,
}

/// Where a learned policy version comes from.
#[derive(Debug, Clone, PartialEq)]
enum Origin {
    /// Built into the binary, or a file of this replica's policies directory.
    Shipped {
        /// The model's bytes, to tell an identical upload from a conflicting one.
        bytes: Arc<[u8]>,
    },
    /// A row of the `policies` table.
    Uploaded {
        /// Changes on every insert, so a deleted and re-uploaded version is reloaded.
        revision: String,
        /// Unix milliseconds of the upload.
        created_at_ms: i64,
    },
}

/// One loaded version of a learned policy.
struct Model {
    version: String,
    policy: Arc<OnnxPolicy>,
    card: Option<serde_json::Value>,
    size_bytes: u64,
    origin: Origin,
}

impl Model {
    fn resolved(&self) -> Resolved {
        Resolved {
            policy: Arc::clone(&self.policy) as Arc<dyn Policy>,
            version: self.version.clone(),
        }
    }

    fn describe(&self) -> PolicyVersion {
        let created_at_ms = match &self.origin {
            Origin::Shipped { .. } => None,
            Origin::Uploaded { created_at_ms, .. } => Some(*created_at_ms),
        };
        PolicyVersion {
            version: self.version.clone(),
            source: match self.origin {
                Origin::Shipped { .. } => "shipped",
                Origin::Uploaded { .. } => "uploaded",
            }
            .to_owned(),
            size_bytes: self.size_bytes,
            created_at_ms,
            card: self.card.clone(),
        }
    }
}

/// The shipped learned policies, loaded once at start: the built-in ones
/// ([`dcmrta_policy::shipped`]) and those of a policies directory.
#[derive(Default)]
pub struct Shipped {
    models: BTreeMap<String, Arc<Model>>,
}

impl Shipped {
    /// The policies compiled into the binary, each `dcmrta/<name>` with its card file's card
    /// (which has the evaluation the card inside the model lacks), else the model's own. The
    /// version is the card's, else [`DEFAULT_VERSION`].
    pub fn builtin() -> Result<Shipped, String> {
        let mut models = BTreeMap::new();
        for p in dcmrta_policy::shipped() {
            let what = format!("built-in policy {LEARNED_PREFIX}{}", p.name);
            let card_label = format!("the card of {what}");
            let card = p.card.map(|text| (text, card_label.as_str()));
            let model = load_model(p.name, p.model.to_vec(), card, &what, &what)?;
            models.insert(p.name.to_owned(), Arc::new(model));
        }
        Ok(Shipped { models })
    }

    /// The built-in policies ([`Shipped::builtin`]), with those of `dir` ([`Shipped::load_dir`])
    /// added, or in place of the built-in ones of the same name.
    pub fn builtin_and_dir(dir: Option<&FsPath>) -> Result<Shipped, String> {
        let mut shipped = Shipped::builtin()?;
        if let Some(dir) = dir {
            shipped.models.extend(Shipped::load_dir(dir)?.models);
        }
        Ok(shipped)
    }

    /// Loads every `*.onnx` file of `dir` as the policy `dcmrta/<stem>`, with the card of
    /// `<stem>.card.json` next to it when there is one, else the model's own. The version is
    /// the card's, else [`DEFAULT_VERSION`]. A missing directory and every unusable file are
    /// errors naming them and the reason.
    pub fn load_dir(dir: &FsPath) -> Result<Shipped, String> {
        let entries = std::fs::read_dir(dir)
            .map_err(|e| format!("policies directory {}: {e}", dir.display()))?;
        let mut files = Vec::new();
        for entry in entries {
            let path =
                entry.map_err(|e| format!("policies directory {}: {e}", dir.display()))?.path();
            if path.extension().is_some_and(|x| x == "onnx") && path.is_file() {
                files.push(path);
            }
        }
        // Sorted, so the first error reported does not depend on the directory's order.
        files.sort();
        let mut models = BTreeMap::new();
        for path in files {
            let what = format!("policy file {}", path.display());
            let stem = path
                .file_stem()
                .and_then(|s| s.to_str())
                .ok_or_else(|| format!("{what}: the file name is not UTF-8"))?;
            let bytes = std::fs::read(&path).map_err(|e| format!("{what}: {e}"))?;
            let sidecar = path.with_file_name(format!("{stem}.card.json"));
            let card_label = format!("card {}", sidecar.display());
            let card = match std::fs::read_to_string(&sidecar) {
                Ok(text) => Some(text),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
                Err(e) => return Err(format!("{card_label}: {e}")),
            };
            let card = card.as_deref().map(|text| (text, card_label.as_str()));
            let model =
                load_model(stem, bytes, card, &what, &format!("the model {}", path.display()))?;
            models.insert(stem.to_owned(), Arc::new(model));
        }
        Ok(Shipped { models })
    }

    /// The policies' request names and versions (`dcmrta/A@1`), for the start-up log.
    pub fn describe(&self) -> Vec<String> {
        self.models.iter().map(|(n, m)| format!("{LEARNED_PREFIX}{n}@{}", m.version)).collect()
    }

    /// Whether no policy was loaded.
    pub fn is_empty(&self) -> bool {
        self.models.is_empty()
    }
}

/// Loads the shipped policy `dcmrta/<stem>` from `bytes`, with the card of `card` (its text
/// and how errors name it) when given, else the model's own. Errors start with `what` (how
/// they name the model), or the card's label; `model` names the model inside a card's error.
fn load_model(
    stem: &str,
    bytes: Vec<u8>,
    card: Option<(&str, &str)>,
    what: &str,
    model: &str,
) -> Result<Model, String> {
    let fail = |reason: String| format!("{what}: {reason}");
    check_name(stem).map_err(|e| fail(e.problem().detail))?;
    let policy = OnnxPolicy::from_bytes(&format!("{LEARNED_PREFIX}{stem}"), &bytes)
        .map_err(|e| fail(e.to_string()))?;
    let card = match card {
        Some((text, label)) => {
            let fail = |reason: String| format!("{label}: {reason}");
            let card = Card::from_json(text).map_err(|e| fail(e.to_string()))?;
            if let Some(hidden) = policy.hidden()
                && hidden != card.hidden
            {
                return Err(fail(format!(
                    "it says hidden width {}, {model} has {hidden}",
                    card.hidden
                )));
            }
            Some(card)
        }
        None => policy.card().cloned(),
    };
    let version = card.as_ref().map_or(DEFAULT_VERSION, |c| c.version.as_str()).to_owned();
    check_version(&version).map_err(|e| fail(e.problem().detail))?;
    Ok(Model {
        version,
        card: card.as_ref().and_then(|c| serde_json::to_value(c).ok()),
        size_bytes: bytes.len() as u64,
        policy: Arc::new(policy),
        origin: Origin::Shipped { bytes: Arc::from(bytes) },
    })
}

impl StoredVersion {
    fn describe(&self) -> PolicyVersion {
        PolicyVersion {
            version: self.version.clone(),
            source: "uploaded".to_owned(),
            size_bytes: u64::try_from(self.size_bytes).unwrap_or(0),
            created_at_ms: Some(self.created_at_ms),
            card: self.card.as_deref().and_then(|c| serde_json::from_str(c).ok()),
        }
    }
}

/// Every policy one service instance can decide with.
pub struct PolicyRegistry {
    db: Db,
    shipped: Shipped,
    /// Uploaded versions per name, as last read from the database.
    listed: Expiring<Arc<[StoredVersion]>>,
    /// Loaded uploaded models per (name, version).
    loaded: Mutex<HashMap<(String, String), Arc<Model>>>,
}

impl PolicyRegistry {
    /// The shipped learned policies' request names and versions (`dcmrta/A@1`), loaded at
    /// start; uploads are not listed (they live in the database and load on first use).
    pub fn shipped(&self) -> Vec<String> {
        self.shipped.describe()
    }

    /// A registry of the baselines, `shipped` and the uploads stored in `db`; version lists
    /// are re-read from the database after `ttl`.
    pub fn new(db: Db, ttl: Duration, shipped: Shipped) -> Self {
        PolicyRegistry {
            db,
            shipped,
            listed: Expiring::new(ttl),
            loaded: Mutex::new(HashMap::new()),
        }
    }

    /// The policy a request names: a baseline, `dcmrta/<name>` or `dcmrta/<name>@<version>`.
    pub async fn resolve(&self, spec: &str) -> Result<Resolved, ApiError> {
        let bad = || {
            ApiError::unprocessable(
                ProblemKind::UnknownPolicy,
                format!(
                    "bad policy '{spec}': expected {LEARNED_PREFIX}<name> or \
                     {LEARNED_PREFIX}<name>@<version>, names and versions being {}",
                    super::names::RULE
                ),
            )
        };
        let (name, version) = match spec.parse::<PolicySpec>() {
            Ok(PolicySpec::Baseline(b)) => {
                let policy =
                    baseline(b).ok_or_else(|| ApiError::Internal(format!("baseline {b}")))?;
                return Ok(Resolved {
                    policy: Arc::from(policy),
                    version: POLICY_VERSION.to_owned(),
                });
            }
            Ok(PolicySpec::Learned { name, version }) => (name, version),
            Err(PolicySpecError::BadName(_)) => return Err(bad()),
            Ok(PolicySpec::File(_)) | Err(PolicySpecError::Unknown(_)) => {
                return Err(ApiError::unprocessable(
                    ProblemKind::UnknownPolicy,
                    format!(
                        "unknown policy '{spec}', expected one of {}, {LEARNED_PREFIX}<name> or \
                         {LEARNED_PREFIX}<name>@<version>; {}",
                        BASELINE_NAMES.join(", "),
                        self.learned_summary().await
                    ),
                ));
            }
        };
        let (name, version) = (name.as_str(), version.as_deref());
        if check_name(name).is_err() || version.is_some_and(|v| check_version(v).is_err()) {
            return Err(bad());
        }
        let uploaded = self.uploaded_versions(name).await?;
        let shipped = self.shipped.models.get(name);
        let mut versions: Vec<&str> = uploaded.iter().map(|v| v.version.as_str()).collect();
        versions.extend(shipped.map(|m| m.version.as_str()));
        versions.sort_by(|a, b| natural_cmp(a, b));
        versions.dedup();
        let Some(&latest) = versions.last() else {
            return Err(ApiError::unprocessable(
                ProblemKind::UnknownPolicy,
                format!(
                    "unknown policy '{spec}': no learned policy is named '{name}'; {}",
                    self.learned_summary().await
                ),
            ));
        };
        let wanted = version.unwrap_or(latest);
        if let Some(model) = shipped.filter(|m| m.version == wanted) {
            return Ok(model.resolved());
        }
        let Some(stored) = uploaded.iter().find(|v| v.version == wanted) else {
            return Err(ApiError::unprocessable(
                ProblemKind::UnknownPolicyVersion,
                format!(
                    "policy '{LEARNED_PREFIX}{name}' has no version '{wanted}'; its versions: {}",
                    versions.join(", ")
                ),
            ));
        };
        Ok(self.load_uploaded(name, stored).await?.resolved())
    }

    /// "learned policies: dcmrta/A, dcmrta/B" (or "no learned policy is loaded"), for errors.
    async fn learned_summary(&self) -> String {
        let mut names: Vec<String> = self.shipped.models.keys().cloned().collect();
        // On the error path only: a database failure just leaves the uploads out.
        if let Ok(uploaded) = self.db.policy_names().await {
            names.extend(uploaded);
        }
        names.sort();
        names.dedup();
        if names.is_empty() {
            "no learned policy is loaded".to_owned()
        } else {
            let names: Vec<String> = names.iter().map(|n| format!("{LEARNED_PREFIX}{n}")).collect();
            format!("learned policies: {}", names.join(", "))
        }
    }

    /// The uploaded versions of `name`, from the cache while fresh, else from the database.
    async fn uploaded_versions(&self, name: &str) -> Result<Arc<[StoredVersion]>, ApiError> {
        let cached = self.listed.peek(name);
        if let Some(Cached { value, fresh: true }) = &cached {
            return Ok(Arc::clone(value));
        }
        match self.db.policy_versions(name).await {
            Ok(versions) => {
                let versions: Arc<[StoredVersion]> = versions.into();
                self.remember_list(name, Arc::clone(&versions));
                Ok(versions)
            }
            // Stale knowledge is better than failing decisions while the database is down;
            // without any, the shipped versions still serve.
            Err(e) if cached.is_none() && self.shipped.models.contains_key(name) => {
                tracing::warn!(error = %e, policy = name, "database error; shipped only");
                Ok(Arc::from(Vec::new()))
            }
            Err(e) => stale_or_unavailable(cached, &self.db, e),
        }
    }

    fn remember_list(&self, name: &str, versions: Arc<[StoredVersion]>) {
        // Models of versions gone from the list (deleted, or re-uploaded with other bytes)
        // are dropped, so memory follows the database.
        self.loaded.lock().unwrap_or_else(PoisonError::into_inner).retain(|(n, v), model| {
            n != name
                || versions.iter().any(|s| {
                    s.version == *v
                        && matches!(&model.origin, Origin::Uploaded { revision, .. } if *revision == s.revision)
                })
        });
        // Only names the database holds, or that ship with the service, are kept: a miss on
        // any other name is not remembered, so requests naming ever new unknown policies
        // cannot grow the cache (each costs one lookup). A shipped name is remembered even
        // with no uploads (a fixed set of names): otherwise every decision of a shipped
        // policy would cost a database round trip.
        if versions.is_empty() && !self.shipped.models.contains_key(name) {
            self.listed.forget(name);
        } else {
            self.listed.put(name, versions);
        }
    }

    fn forget(&self, name: &str) {
        self.listed.forget(name);
        self.loaded.lock().unwrap_or_else(PoisonError::into_inner).retain(|(n, _), _| n != name);
    }

    /// The model of an uploaded version, loaded once per revision.
    async fn load_uploaded(
        &self,
        name: &str,
        stored: &StoredVersion,
    ) -> Result<Arc<Model>, ApiError> {
        let key = (name.to_owned(), stored.version.clone());
        if let Some(model) = self.loaded.lock().unwrap_or_else(PoisonError::into_inner).get(&key)
            && matches!(&model.origin, Origin::Uploaded { revision, .. } if *revision == stored.revision)
        {
            return Ok(Arc::clone(model));
        }
        let bytes = self.db.policy_model(name, stored).await.map_err(|e| self.db.unavailable(e))?;
        let Some(bytes) = bytes else {
            // Deleted (or replaced) since the list was read: read it again next time.
            self.forget(name);
            return Err(ApiError::unprocessable(
                ProblemKind::UnknownPolicyVersion,
                format!(
                    "policy '{LEARNED_PREFIX}{name}' version '{}' was just deleted",
                    stored.version
                ),
            ));
        };
        let policy = load(name, bytes).await?.0.map_err(|e| {
            ApiError::Internal(format!(
                "stored policy '{LEARNED_PREFIX}{name}@{}' no longer loads: {e}",
                stored.version
            ))
        })?;
        let model = Arc::new(Model {
            version: stored.version.clone(),
            policy: Arc::new(policy),
            card: stored.card.as_deref().and_then(|c| serde_json::from_str(c).ok()),
            size_bytes: u64::try_from(stored.size_bytes).unwrap_or(0),
            origin: Origin::Uploaded {
                revision: stored.revision.clone(),
                created_at_ms: stored.created_at_ms,
            },
        });
        self.loaded.lock().unwrap_or_else(PoisonError::into_inner).insert(key, Arc::clone(&model));
        Ok(model)
    }

    /// Every policy: the baselines, then the learned policies by name.
    pub async fn list(&self) -> Result<Vec<PolicyInfo>, ApiError> {
        let mut policies: Vec<PolicyInfo> =
            BASELINE_NAMES.iter().map(|n| baseline_info(n)).collect();
        let rows = self.db.all_policy_versions().await.map_err(|e| self.db.unavailable(e))?;
        let mut uploaded: BTreeMap<String, Vec<StoredVersion>> = BTreeMap::new();
        for (name, version) in rows {
            uploaded.entry(name).or_default().push(version);
        }
        for name in self.shipped.models.keys() {
            uploaded.entry(name.clone()).or_default();
        }
        for (name, stored) in uploaded {
            policies.push(self.learned_info(&name, &stored));
        }
        Ok(policies)
    }

    /// The policy `name` (bare, or with the `dcmrta/` prefix); `None` if there is none.
    pub async fn info(&self, name: &str) -> Result<Option<PolicyInfo>, ApiError> {
        if BASELINE_NAMES.contains(&name) {
            return Ok(Some(baseline_info(name)));
        }
        let name = name.strip_prefix(LEARNED_PREFIX).unwrap_or(name);
        if check_name(name).is_err() {
            return Ok(None);
        }
        let stored = self.db.policy_versions(name).await.map_err(|e| self.db.unavailable(e))?;
        if stored.is_empty() && !self.shipped.models.contains_key(name) {
            return Ok(None);
        }
        Ok(Some(self.learned_info(name, &stored)))
    }

    fn learned_info(&self, name: &str, stored: &[StoredVersion]) -> PolicyInfo {
        let shipped = self.shipped.models.get(name);
        let mut versions: Vec<PolicyVersion> = stored
            .iter()
            .filter(|s| shipped.is_none_or(|m| m.version != s.version))
            .map(StoredVersion::describe)
            .collect();
        versions.extend(shipped.map(|m| m.describe()));
        versions.sort_by(|a, b| natural_cmp(&a.version, &b.version));
        let latest = versions.last().map(|v| v.version.clone()).unwrap_or_default();
        let card = versions.last().and_then(|v| v.card.clone());
        PolicyInfo {
            name: format!("{LEARNED_PREFIX}{name}"),
            kind: "learned".to_owned(),
            latest,
            card,
            versions,
        }
    }

    /// Validates and stores an upload; `true` if it is new, `false` if the same bytes were
    /// stored (or shipped) under that version already.
    pub async fn put(
        &self,
        name: &str,
        version: Option<String>,
        bytes: Vec<u8>,
    ) -> Result<(PolicyVersion, bool), ApiError> {
        check_new_name(name)?;
        if let Some(v) = &version {
            check_version(v)?;
        }
        let (policy, bytes) = load(name, bytes).await?;
        let policy = policy.map_err(|e| {
            ApiError::unprocessable(
                ProblemKind::InvalidPolicy,
                format!("the model does not load: {e}"),
            )
        })?;
        let version = match version {
            Some(v) => v,
            None => {
                let v = policy.version().unwrap_or(DEFAULT_VERSION).to_owned();
                check_version(&v).map_err(|_| {
                    ApiError::unprocessable(
                        ProblemKind::InvalidPolicyVersion,
                        format!(
                            "the model's card has version {v:?}, which is not 1 to 64 letters, \
                             digits, '_', '-' and '.'; pass ?version="
                        ),
                    )
                })?;
                v
            }
        };
        let conflict = || {
            ApiError::Conflict(format!(
                "policy '{LEARNED_PREFIX}{name}' already has a version '{version}' with other \
                 bytes; versions are immutable: upload under another ?version="
            ))
        };
        if let Some(model) = self.shipped.models.get(name).filter(|m| m.version == version) {
            return match &model.origin {
                Origin::Shipped { bytes: shipped } if **shipped == *bytes => {
                    Ok((model.describe(), false))
                }
                _ => Err(conflict()),
            };
        }
        let card = policy.card().map(Card::to_json);
        let stored = StoredVersion {
            version: version.clone(),
            revision: uuid::Uuid::new_v4().to_string(),
            created_at_ms: now_ms(),
            size_bytes: i64::try_from(bytes.len()).unwrap_or(i64::MAX),
            card,
        };
        let size_bytes = bytes.len() as u64;
        let inserted = self
            .db
            .insert_policy(name, &stored, &bytes)
            .await
            .map_err(|e| self.db.unavailable(e))?;
        if !inserted {
            let existing = self
                .db
                .policy_version_with_model(name, &version)
                .await
                .map_err(|e| self.db.unavailable(e))?;
            // Deleted again in between: a retry will insert it.
            let Some((existing, existing_bytes)) = existing else { return Err(conflict()) };
            if existing_bytes != bytes {
                return Err(conflict());
            }
            return Ok((existing.describe(), false));
        }
        let model = Arc::new(Model {
            version: version.clone(),
            card: stored.card.as_deref().and_then(|c| serde_json::from_str(c).ok()),
            policy: Arc::new(policy),
            size_bytes,
            origin: Origin::Uploaded {
                revision: stored.revision.clone(),
                created_at_ms: stored.created_at_ms,
            },
        });
        let described = model.describe();
        // The next request re-reads the version list, so this replica sees the upload at
        // once; the model itself is already loaded.
        self.listed.forget(name);
        self.loaded
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .insert((name.to_owned(), version), model);
        Ok((described, true))
    }

    /// Deletes the uploaded versions of `name` (only `version`, if given); `false` if there
    /// was none.
    pub async fn delete(&self, name: &str, version: Option<&str>) -> Result<bool, ApiError> {
        let name = name.strip_prefix(LEARNED_PREFIX).unwrap_or(name);
        if BASELINE_NAMES.contains(&name) {
            return Err(ApiError::Conflict(format!(
                "'{name}' is a baseline policy; baselines cannot be deleted"
            )));
        }
        if let (Some(model), Some(v)) = (self.shipped.models.get(name), version)
            && v == model.version
        {
            return Err(ApiError::Conflict(format!(
                "policy '{LEARNED_PREFIX}{name}' version '{}' is shipped with the service (built \
                 in or in its policies directory) and cannot be deleted",
                model.version
            )));
        }
        let deleted =
            self.db.delete_policy(name, version).await.map_err(|e| self.db.unavailable(e))?;
        self.forget(name);
        if !deleted && version.is_none() && self.shipped.models.contains_key(name) {
            return Err(ApiError::Conflict(format!(
                "policy '{LEARNED_PREFIX}{name}' is shipped with the service (built in or \
                 in its policies directory) and has no uploaded version"
            )));
        }
        Ok(deleted)
    }
}

/// Loads `bytes` as `dcmrta/<name>` on the blocking pool (tract's optimisation costs
/// milliseconds of CPU that must not stall the async workers); gives the bytes back.
async fn load(
    name: &str,
    bytes: Vec<u8>,
) -> Result<(Result<OnnxPolicy, dcmrta_policy::ModelError>, Vec<u8>), ApiError> {
    let full = format!("{LEARNED_PREFIX}{name}");
    tokio::task::spawn_blocking(move || (OnnxPolicy::from_bytes(&full, &bytes), bytes))
        .await
        .map_err(|e| ApiError::Internal(format!("loading the model failed: {e}")))
}

fn baseline_info(name: &str) -> PolicyInfo {
    PolicyInfo {
        name: name.to_owned(),
        kind: "baseline".to_owned(),
        latest: POLICY_VERSION.to_owned(),
        versions: vec![PolicyVersion {
            version: POLICY_VERSION.to_owned(),
            source: "builtin".to_owned(),
            size_bytes: 0,
            created_at_ms: None,
            card: None,
        }],
        card: None,
    }
}

/// Checks a learned policy's bare name by the service's one name rule (the name is also a
/// file stem in the policies directory).
pub fn check_name(name: &str) -> Result<(), ApiError> {
    super::names::check(name, "policy name", ProblemKind::InvalidPolicyName)
}

/// [`check_name`], and not a baseline's name (`GET /v1/policies/mpdm` must stay unambiguous).
fn check_new_name(name: &str) -> Result<(), ApiError> {
    if BASELINE_NAMES.contains(&name) {
        return Err(ApiError::Conflict(format!(
            "'{name}' is a baseline policy; baselines cannot be replaced"
        )));
    }
    check_name(name)
}

/// Checks a version by the service's one name rule.
pub fn check_version(version: &str) -> Result<(), ApiError> {
    super::names::check(version, "policy version", ProblemKind::InvalidPolicyVersion)
}

/// Natural order of versions: runs of digits compare as numbers (`2 < 10`), other runs as
/// text; versions equal that way (`01` and `1`) fall back to plain text order.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    fn runs(s: &str) -> Vec<&str> {
        let mut out = Vec::new();
        let mut start = 0;
        let bytes = s.as_bytes();
        for i in 1..=bytes.len() {
            if i == bytes.len() || bytes[i].is_ascii_digit() != bytes[i - 1].is_ascii_digit() {
                out.push(&s[start..i]);
                start = i;
            }
        }
        out
    }
    let (ra, rb) = (runs(a), runs(b));
    for (x, y) in ra.iter().zip(&rb) {
        let both_digits = x.as_bytes()[0].is_ascii_digit() && y.as_bytes()[0].is_ascii_digit();
        let order = if both_digits {
            let (x, y) = (x.trim_start_matches('0'), y.trim_start_matches('0'));
            x.len().cmp(&y.len()).then_with(|| x.cmp(y))
        } else {
            x.cmp(y)
        };
        if order != Ordering::Equal {
            return order;
        }
    }
    ra.len().cmp(&rb.len()).then_with(|| a.cmp(b))
}
