//! `/v1/policies`: the policy registry — uploads validated by loading, versions, resolution
//! of `dcmrta/<name>[@<version>]` in allocation requests, replicas sharing uploads through the
//! database, the built-in policies and a policies directory over them, and learned policies as
//! experiment arms.
//!
//! Each scenario runs on a fresh SQLite file and, when `DCMRTA_TEST_POSTGRES_URL` is set, on a
//! fresh PostgreSQL database (without it the PostgreSQL variants say they did not run).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use dcmrta_alloc::{RobotState, Task};
use dcmrta_api::{
    AllocateBody, BatchDecision, Decision, NewExperiment, PolicyInfo, PolicyList, PolicyUpload,
    ProblemKind, Ready, Unit,
};
use dcmrta_policy::{Card, Init, Network, export};
use serde_json::json;

use super::postgres::TestDatabase;
use super::support::*;
use crate::db::Db;
use crate::decision_log::{DecisionLog, LogConfig, LogWriter};
use crate::policies::{PolicyRegistry, Shipped, natural_cmp};
use crate::registry::Registry;
use crate::{AppState, Limits, app};

/// A replica over `url` with the shipped policies of `dir` (none if `None`).
async fn replica(url: &str, ttl: Duration, dir: Option<&Path>) -> (Router, LogWriter) {
    let shipped = dir.map_or_else(|| Ok(Shipped::default()), Shipped::load_dir).unwrap();
    replica_shipping(url, ttl, shipped).await
}

/// A replica over `url` with the shipped policies `shipped`.
async fn replica_shipping(url: &str, ttl: Duration, shipped: Shipped) -> (Router, LogWriter) {
    let db = Db::connect(url, 2).await.unwrap();
    let (log, writer) = DecisionLog::start(db.clone(), LogConfig::default());
    let limits = Limits { max_policy_bytes: 1 << 20, ..Limits::default() };
    let state = AppState::new(
        Arc::new(Registry::new(db.clone(), ttl, 8 << 20)),
        log,
        Some(Arc::from(TOKEN)),
        limits,
    )
    .with_policies(PolicyRegistry::new(db, ttl, shipped));
    (app(state), writer)
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("dcmrta-policies-{tag}-{}", uuid::Uuid::new_v4().simple()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn sqlite_url(dir: &Path) -> String {
    format!("sqlite://{}?mode=rwc", dir.join("db.sqlite").display())
}

/// `PUT uri` with a model's bytes and `Authorization: auth` if given.
async fn upload_with(app: &Router, uri: &str, auth: Option<&str>, bytes: &[u8]) -> Answer {
    let mut request = Request::put(uri).header(header::CONTENT_TYPE, "application/octet-stream");
    if let Some(a) = auth {
        request = request.header(header::AUTHORIZATION, a);
    }
    send(app, request.body(Body::from(bytes.to_vec())).unwrap()).await
}

/// `PUT uri` with a model's bytes and the admin token.
async fn upload(app: &Router, uri: &str, bytes: &[u8]) -> Answer {
    upload_with(app, uri, Some(&bearer()), bytes).await
}

/// A valid model: a randomly initialised network of hidden width 8 (a different one per
/// `seed`), with `card` inside it if given.
fn model(seed: u64, card: Option<&Card>) -> Vec<u8> {
    export(&Network::init(8, Init::Random, seed), card).unwrap()
}

fn card(name: &str, version: &str) -> Card {
    let mut card =
        Card::from_json(&format!(r#"{{"name": "{name}", "version": "{version}", "hidden": 8}}"#))
            .unwrap();
    card.description = format!("test policy {name}");
    card
}

/// Robots and a queue on layout A, from its main area (deterministic).
fn scene() -> (Vec<RobotState>, Vec<Task>) {
    let layout = dcmrta_layout::builtin("A").unwrap();
    let cells = layout.main_area();
    let pick = |i: usize| cells[(i * 7919 + 13) % cells.len()];
    let robots = (0..5)
        .map(|i| RobotState {
            id: i as u32 + 1,
            position: pick(i),
            remaining_time: i as f64 * 1.5,
            destination: None,
        })
        .collect();
    let queue = (0..9)
        .map(|i| Task { id: 100 + i as u64, origin: pick(20 + i), destination: pick(40 + i) })
        .collect();
    (robots, queue)
}

/// [`scene`] with robot 1 free, decided by `policy`.
fn allocate_body(policy: &str) -> AllocateBody {
    let (robots, queue) = scene();
    scene_body("A", &robots, &queue, policy)
}

/// The in-process choice (the model file loaded as `dcmrta sim --policy FILE.onnx` loads it) for
/// [`scene`] with robot 1 free: the chosen task id and the scores.
fn in_process_choice(model_file: &Path) -> (u64, Vec<Option<f32>>) {
    let name = model_file.to_str().unwrap();
    let policy =
        dcmrta_policy::OnnxPolicy::from_bytes(name, &std::fs::read(model_file).unwrap()).unwrap();
    let (robots, queue) = scene();
    let choice = choose_in_process(&policy, "A", &robots, &queue);
    (
        queue[choice.index].id,
        choice.scores.iter().map(|s| s.is_finite().then_some(*s as f32)).collect(),
    )
}

/// The decision's scores, as the model's `f32` probabilities: serde_json's float parsing may
/// be one unit in the last place off the `f64` sent, which rounding to `f32` removes.
fn scores(decision: &Decision) -> Vec<Option<f32>> {
    decision.scores.iter().map(|s| s.score.map(|s| s as f32)).collect()
}

/// The versions of a policy and their sources.
fn versions(info: &PolicyInfo) -> Vec<(String, String)> {
    info.versions.iter().map(|v| (v.version.clone(), v.source.clone())).collect()
}

/// Uploads, versions, conflicts, resolution and deletion, seen by two replicas of one
/// database (the second re-reads the database on every request: TTL 0).
async fn registry_round_trip(url: &str) {
    let (a, _wa) = replica(url, Duration::from_secs(60), None).await;
    let (b, _wb) = replica(url, Duration::ZERO, None).await;
    let dir = temp_dir("files");
    let m1 = model(1, None);
    let m2 = model(2, None);
    let m10 = model(10, Some(&card("m", "10")));

    // Admin only.
    let put = |auth: Option<&'static str>| upload_with(&a, "/v1/policies/m", auth, &m1);
    assert_problem(
        &put(None).await,
        401,
        ProblemKind::Unauthorized,
        "missing Authorization",
        "no token",
    );
    assert_problem(
        &put(Some("Bearer nope")).await,
        401,
        ProblemKind::Unauthorized,
        "wrong",
        "wrong token",
    );

    // Validated by loading: the loader's reason comes back.
    assert_problem(
        &upload(&a, "/v1/policies/m", b"definitely not onnx").await,
        422,
        ProblemKind::InvalidPolicy,
        "the model does not load: not an ONNX model",
        "garbage",
    );
    assert_problem(
        &upload(&a, "/v1/policies/m", b"").await,
        422,
        ProblemKind::InvalidPolicy,
        "no bytes",
        "empty",
    );
    assert_problem(
        &upload(&a, "/v1/policies/m", &vec![0u8; (1 << 20) + 1]).await,
        413,
        ProblemKind::TooLarge,
        "larger than the limit of 1048576 bytes",
        "too large",
    );
    assert_problem(
        &upload(&a, "/v1/policies/mpdm", &m1).await,
        409,
        ProblemKind::Conflict,
        "baseline",
        "baseline name",
    );
    assert_problem(
        &upload(&a, "/v1/policies/.hidden", &m1).await,
        422,
        ProblemKind::InvalidPolicyName,
        "beginning with a letter or a digit",
        "bad name",
    );
    assert_problem(
        &upload(&a, "/v1/policies/m?version=a%2Fb", &m1).await,
        422,
        ProblemKind::InvalidPolicyVersion,
        "\"a/b\"",
        "bad version",
    );
    assert_problem(
        &upload(&a, "/v1/policies/m?v=2", &m1).await,
        422,
        ProblemKind::InvalidQuery,
        "unknown field `v`, expected `version`",
        "bad query",
    );

    // No card, no ?version=: version 1. The same bytes again: 200, not a new version.
    let r = upload(&a, "/v1/policies/m", &m1).await;
    assert_eq!(r.status, StatusCode::CREATED, "{r}");
    let uploaded: PolicyUpload = r.json();
    assert_eq!((uploaded.name.as_str(), uploaded.version.version.as_str()), ("dcmrta/m", "1"));
    assert_eq!(uploaded.version.source, "uploaded");
    assert_eq!(uploaded.version.size_bytes, m1.len() as u64);
    let r = upload(&b, "/v1/policies/m?version=1", &m1).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    assert_problem(
        &upload(&b, "/v1/policies/m", &m2).await,
        409,
        ProblemKind::Conflict,
        "already has a version '1' with other bytes",
        "duplicate version",
    );
    assert_eq!(upload(&a, "/v1/policies/m?version=2", &m2).await.status, StatusCode::CREATED);
    // The card's version, and natural order: 10 is the latest, not 2.
    let r = upload(&b, "/v1/policies/dcmrta%2Fm", &m10).await;
    assert_eq!(
        (r.status, r.json::<PolicyUpload>().version.version.as_str()),
        (StatusCode::CREATED, "10")
    );

    // Listed, with versions and the latest's card, on both replicas.
    for app in [&a, &b] {
        let list = get(app, "/v1/policies").await;
        assert_eq!(list.status, StatusCode::OK);
        let list: PolicyList = list.json();
        let names: Vec<&str> = list.policies.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["random", "mpdm", "rbts", "lookahead", "dcmrta/m"]);
        let mpdm = &list.policies[1];
        assert_eq!(
            (mpdm.kind.as_str(), mpdm.latest.as_str()),
            ("baseline", env!("CARGO_PKG_VERSION"))
        );
        let m = &list.policies[4];
        assert_eq!(m.kind, "learned");
        assert_eq!(m.latest, "10");
        assert_eq!(
            versions(m),
            [("1", "uploaded"), ("2", "uploaded"), ("10", "uploaded")]
                .map(|(v, s)| (v.to_owned(), s.to_owned()))
        );
        assert_eq!(m.card.as_ref().unwrap()["description"], "test policy m");
        for path in ["/v1/policies/m", "/v1/policies/dcmrta%2Fm"] {
            assert_eq!(get(app, path).await.json::<PolicyInfo>(), *m, "{path}");
        }
    }
    assert_eq!(get(&a, "/v1/policies/rbts").await.json::<PolicyInfo>().kind, "baseline");
    assert_problem(
        &get(&a, "/v1/policies/zz").await,
        404,
        ProblemKind::NotFound,
        "'zz'",
        "unknown get",
    );

    // Allocation: latest, a pinned version, the version reported; the choice is the CLI's.
    std::fs::write(dir.join("m1.onnx"), &m1).unwrap();
    std::fs::write(dir.join("m10.onnx"), &m10).unwrap();
    for (app, spec, version, file) in [
        (&a, "dcmrta/m", "10", "m10.onnx"),
        (&b, "dcmrta/m", "10", "m10.onnx"),
        (&a, "dcmrta/m@1", "1", "m1.onnx"),
        (&b, "dcmrta/m@1", "1", "m1.onnx"),
    ] {
        let r = post(app, "/v1/allocate", &allocate_body(spec)).await;
        assert_eq!(r.status, StatusCode::OK, "{spec}: {r}");
        let d: Decision = r.json();
        assert_eq!((d.policy.as_str(), d.version.as_str()), ("dcmrta/m", version));
        let (task, expected) = in_process_choice(&dir.join(file));
        assert_eq!(d.task_id, task, "{spec}");
        assert_eq!(scores(&d), expected, "{spec}");
    }
    let batch = batch_of(allocate_body("dcmrta/m@2"), vec![1, 2]);
    let r = post(&b, "/v1/allocate/batch", &batch).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    for d in r.json::<BatchDecision>().decisions {
        assert_eq!((d.policy.as_str(), d.version.as_str()), ("dcmrta/m", "2"));
    }
    assert_problem(
        &post(&a, "/v1/allocate", &allocate_body("dcmrta/m@7")).await,
        422,
        ProblemKind::UnknownPolicyVersion,
        "policy 'dcmrta/m' has no version '7'; its versions: 1, 2, 10",
        "unknown version",
    );
    assert_problem(
        &post(&a, "/v1/allocate", &allocate_body("dcmrta/zz")).await,
        422,
        ProblemKind::UnknownPolicy,
        "no learned policy is named 'zz'; learned policies: dcmrta/m",
        "unknown learned",
    );
    assert_problem(
        &post(&a, "/v1/allocate", &allocate_body("dcmrta/m@")).await,
        422,
        ProblemKind::UnknownPolicy,
        "bad policy 'dcmrta/m@'",
        "empty version",
    );
    assert_problem(
        &post(&a, "/v1/allocate", &allocate_body("greedy")).await,
        422,
        ProblemKind::UnknownPolicy,
        "unknown policy 'greedy', expected one of random, mpdm, rbts, lookahead, dcmrta/<name> \
         or dcmrta/<name>@<version>; learned policies: dcmrta/m",
        "unknown baseline",
    );

    // Deletion: one version, then the rest; seen at once by the replica that deleted and,
    // through the database, by the other.
    assert_problem(
        &delete(&a, "/v1/policies/mpdm").await,
        409,
        ProblemKind::Conflict,
        "baseline",
        "baseline",
    );
    assert_eq!(delete(&a, "/v1/policies/m?version=10").await.status, StatusCode::NO_CONTENT);
    assert_problem(
        &delete(&a, "/v1/policies/m?version=10").await,
        404,
        ProblemKind::NotFound,
        "version '10'",
        "gone",
    );
    for app in [&a, &b] {
        let r = post(app, "/v1/allocate", &allocate_body("dcmrta/m")).await;
        assert_eq!(r.json::<Decision>().version, "2", "{r}");
    }
    assert_eq!(delete(&b, "/v1/policies/m").await.status, StatusCode::NO_CONTENT);
    assert_problem(
        &delete(&b, "/v1/policies/m").await,
        404,
        ProblemKind::NotFound,
        "'m'",
        "all gone",
    );
    assert_problem(
        &post(&b, "/v1/allocate", &allocate_body("dcmrta/m@1")).await,
        422,
        ProblemKind::UnknownPolicy,
        "no learned policy is named 'm'",
        "deleted",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[tokio::test]
async fn sqlite_uploads_are_validated_versioned_shared_and_used() {
    let dir = temp_dir("sqlite");
    registry_round_trip(&sqlite_url(&dir)).await;
    std::fs::remove_dir_all(&dir).unwrap();
}

#[tokio::test]
async fn postgres_uploads_are_validated_versioned_shared_and_used() {
    let Some(database) = TestDatabase::create() else { return };
    registry_round_trip(database.url()).await;
}

/// The policies directory: cards from the sidecar first, versions from the cards, unusable
/// files named in the error, and decisions equal to the CLI's for the same model file.
async fn shipped_directory(url: &str) {
    let dir = temp_dir("shipped");
    let plain = model(3, None);
    std::fs::write(dir.join("plain.onnx"), &plain).unwrap();
    std::fs::write(dir.join("carded.onnx"), model(4, Some(&card("carded", "3")))).unwrap();
    let mut sidecar = card("carded", "4");
    sidecar.evaluation = json!({"A": {"ttd": 12.5}});
    std::fs::write(dir.join("carded.card.json"), sidecar.to_json()).unwrap();
    // Not models: ignored.
    std::fs::write(dir.join("notes.txt"), "hello").unwrap();
    std::fs::write(dir.join("plain.curve.csv"), "iteration,ttd\n").unwrap();

    let (app, _w) = replica(url, Duration::from_secs(60), Some(&dir)).await;
    let list: PolicyList = get(&app, "/v1/policies").await.json();
    let learned: Vec<&PolicyInfo> = list.policies.iter().filter(|p| p.kind == "learned").collect();
    assert_eq!(learned.len(), 2, "{list:?}");
    assert_eq!(learned[0].name, "dcmrta/carded");
    assert_eq!(versions(learned[0]), [("4".to_owned(), "shipped".to_owned())]);
    let card = learned[0].card.as_ref().unwrap();
    assert_eq!(card["evaluation"]["A"]["ttd"], 12.5, "the sidecar card wins");
    assert_eq!(learned[1].name, "dcmrta/plain");
    assert_eq!(learned[1].latest, "1");
    assert!(learned[1].card.is_none());

    let r = post(&app, "/v1/allocate", &allocate_body("dcmrta/plain")).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let d: Decision = r.json();
    assert_eq!((d.policy.as_str(), d.version.as_str()), ("dcmrta/plain", "1"));
    let (task, expected) = in_process_choice(&dir.join("plain.onnx"));
    assert_eq!(d.task_id, task);
    assert_eq!(scores(&d), expected);
    let version = |policy: &str| {
        let app = app.clone();
        let body = allocate_body(policy);
        async move { post(&app, "/v1/allocate", &body).await.json::<Decision>().version }
    };
    assert_eq!(version("dcmrta/carded@4").await, "4");

    // A shipped version is fixed: the same bytes are accepted, others refused; it cannot be
    // deleted. Uploading a new version beside it works, and becomes the latest.
    assert_eq!(upload(&app, "/v1/policies/plain?version=1", &plain).await.status, StatusCode::OK);
    assert_problem(
        &upload(&app, "/v1/policies/plain", &model(5, None)).await,
        409,
        ProblemKind::Conflict,
        "version '1'",
        "shipped version",
    );
    assert_problem(
        &delete(&app, "/v1/policies/plain?version=1").await,
        409,
        ProblemKind::Conflict,
        "shipped",
        "delete shipped",
    );
    assert_problem(
        &delete(&app, "/v1/policies/plain").await,
        409,
        ProblemKind::Conflict,
        "shipped",
        "delete shipped name",
    );
    assert_eq!(
        upload(&app, "/v1/policies/plain?version=2", &model(5, None)).await.status,
        StatusCode::CREATED
    );
    assert_eq!(version("dcmrta/plain").await, "2");
    let info: PolicyInfo = get(&app, "/v1/policies/plain").await.json();
    assert_eq!(
        versions(&info),
        [("1", "shipped"), ("2", "uploaded")].map(|(v, s)| (v.to_owned(), s.to_owned()))
    );
    // Deleting the uploads leaves the shipped version.
    assert_eq!(delete(&app, "/v1/policies/plain").await.status, StatusCode::NO_CONTENT);
    assert_eq!(version("dcmrta/plain").await, "1");

    // A shipped name with no uploads is remembered for the TTL like any other version list,
    // not looked up in the database on every decision: a version uploaded through another
    // replica shows here only once the list is re-read.
    let (other, _w2) = replica(url, Duration::from_secs(60), Some(&dir)).await;
    assert_eq!(
        upload(&other, "/v1/policies/plain?version=3", &model(6, None)).await.status,
        StatusCode::CREATED
    );
    assert_eq!(version("dcmrta/plain").await, "1", "the cached list, within the TTL");
    let (fresh, _w3) = replica(url, Duration::ZERO, Some(&dir)).await;
    let r = post(&fresh, "/v1/allocate", &allocate_body("dcmrta/plain")).await;
    assert_eq!(r.json::<Decision>().version, "3", "a replica that re-reads every time");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[tokio::test]
async fn sqlite_shipped_policies_are_loaded_and_decide_as_the_cli() {
    let dir = temp_dir("sqlite-shipped");
    shipped_directory(&sqlite_url(&dir)).await;
    std::fs::remove_dir_all(&dir).unwrap();
}

#[tokio::test]
async fn postgres_shipped_policies_are_loaded_and_decide_as_the_cli() {
    let Some(database) = TestDatabase::create() else { return };
    shipped_directory(database.url()).await;
}

/// The learned policies of a replica without a policies directory are the built-in ones,
/// listed exactly as the repository's `policies` directory would list them, and they decide.
#[tokio::test]
async fn builtin_policies_are_the_repository_directory() {
    let dir = temp_dir("builtin");
    let url = sqlite_url(&dir);
    let ttl = Duration::from_secs(60);
    let (builtin, _w) = replica_shipping(&url, ttl, Shipped::builtin_and_dir(None).unwrap()).await;
    let repository = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies");
    let (from_files, _w2) = replica(&url, ttl, Some(&repository)).await;

    let list = get(&builtin, "/v1/policies").await;
    assert_eq!(list.status, StatusCode::OK, "{list}");
    assert_eq!(list.bytes, get(&from_files, "/v1/policies").await.bytes);
    let list: PolicyList = list.json();
    let learned: Vec<&PolicyInfo> = list.policies.iter().filter(|p| p.kind == "learned").collect();
    let names: Vec<&str> = learned.iter().map(|p| p.name.as_str()).collect();
    let expected: Vec<String> =
        dcmrta_policy::shipped().iter().map(|p| format!("dcmrta/{}", p.name)).collect();
    assert_eq!(names, expected);
    assert_eq!(names.len(), 7, "{names:?}");
    for (info, shipped) in learned.iter().zip(dcmrta_policy::shipped()) {
        let card = Card::from_json(shipped.card.unwrap()).unwrap();
        assert_eq!(versions(info), [(card.version.clone(), "shipped".to_owned())]);
        assert_eq!(info.latest, card.version);
        assert_eq!(info.versions[0].size_bytes, shipped.model.len() as u64);
        assert_eq!(info.card, Some(serde_json::to_value(&card).unwrap()), "{}", shipped.name);
    }
    let ready: Ready = get(&builtin, "/readyz").await.json();
    let ready_files: Ready = get(&from_files, "/readyz").await.json();
    assert_eq!(ready.policies, ready_files.policies);
    assert_eq!(ready.policies[4], "dcmrta/A@2");

    let r = post(&builtin, "/v1/allocate", &allocate_body("dcmrta/A")).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let decision: Decision = r.json();
    let (task, expected) = in_process_choice(&repository.join("A.onnx"));
    assert_eq!(decision.task_id, task);
    assert_eq!(scores(&decision), expected);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A policies directory adds to the built-in policies, and its `NAME.onnx` replaces the
/// built-in `dcmrta/NAME` (with its own card or none, not the built-in one's).
#[tokio::test]
async fn a_policies_directory_adds_and_overrides() {
    let dir = temp_dir("override");
    std::fs::write(dir.join("A.onnx"), model(3, None)).unwrap();
    std::fs::write(dir.join("extra.onnx"), model(4, Some(&card("extra", "7")))).unwrap();
    let shipped = Shipped::builtin_and_dir(Some(&dir)).unwrap();
    let (app, _w) = replica_shipping(&sqlite_url(&dir), Duration::from_secs(60), shipped).await;
    let list: PolicyList = get(&app, "/v1/policies").await.json();
    let learned: Vec<&PolicyInfo> = list.policies.iter().filter(|p| p.kind == "learned").collect();
    let names: Vec<&str> = learned.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "dcmrta/A",
            "dcmrta/B",
            "dcmrta/C",
            "dcmrta/D",
            "dcmrta/Direct",
            "dcmrta/E",
            "dcmrta/extra",
            "dcmrta/general"
        ]
    );
    let a = learned[0];
    assert_eq!(versions(a), [("1".to_owned(), "shipped".to_owned())]);
    assert!(a.card.is_none(), "the file's model has no card: {a:?}");
    assert_eq!(a.versions[0].size_bytes, model(3, None).len() as u64);
    assert_eq!(versions(learned[6]), [("7".to_owned(), "shipped".to_owned())]);
    let b_card = learned[1].card.as_ref().unwrap();
    assert_eq!(b_card["name"], "B", "the built-in card stays with the built-in B");

    let r = post(&app, "/v1/allocate", &allocate_body("dcmrta/A")).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let decision: Decision = r.json();
    let (task, expected) = in_process_choice(&dir.join("A.onnx"));
    assert_eq!(decision.task_id, task);
    assert_eq!(scores(&decision), expected);
    let r = post(&app, "/v1/allocate", &allocate_body("dcmrta/extra")).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    assert_eq!(r.json::<Decision>().version, "7");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every unusable file of the policies directory stops the start with its name and reason;
/// a missing directory is no policy.
#[test]
fn unusable_policy_files_are_named() {
    let missing = std::env::temp_dir().join("dcmrta-no-such-policies-dir");
    let error = Shipped::load_dir(&missing).err().expect("a missing directory is an error");
    let expected = format!("policies directory {}: ", missing.display());
    assert!(error.starts_with(&expected), "expected '{expected}…', got '{error}'");
    assert!(Shipped::builtin_and_dir(Some(&missing)).is_err());
    let check = |files: &[(&str, Vec<u8>)], expected: &str| {
        let dir = temp_dir("bad");
        for (name, bytes) in files {
            std::fs::write(dir.join(name), bytes).unwrap();
        }
        let error = match Shipped::load_dir(&dir) {
            Ok(_) => panic!("{expected}: loaded"),
            Err(e) => e,
        };
        let expected = expected.replace("DIR", &dir.display().to_string());
        assert!(error.starts_with(&expected), "expected '{expected}…', got '{error}'");
        std::fs::remove_dir_all(&dir).unwrap();
    };
    let good = model(1, None);
    check(
        &[("ok.onnx", good.clone()), ("bad.onnx", b"junk".to_vec())],
        "policy file DIR/bad.onnx: not an ONNX model",
    );
    check(&[("a b.onnx", good.clone())], "policy file DIR/a b.onnx: policy name \"a b\" must be");
    check(
        &[("ok.onnx", good.clone()), ("ok.card.json", b"{".to_vec())],
        "card DIR/ok.card.json: invalid card",
    );
    let wide = card("ok", "1");
    let wide = Card { hidden: 32, ..wide };
    check(
        &[
            ("ok.onnx", model(1, Some(&card("ok", "1")))),
            ("ok.card.json", wide.to_json().into_bytes()),
        ],
        "card DIR/ok.card.json: it says hidden width 32, the model DIR/ok.onnx has 8",
    );
    check(
        &[("ok.onnx", model(1, Some(&card("ok", "v 1"))))],
        "policy file DIR/ok.onnx: policy version \"v 1\"",
    );
}

#[test]
fn versions_are_in_natural_order() {
    let mut v = ["10", "2", "1", "2026-12-15", "2026-01-31", "1.10", "1.9", "01", "b", "a"];
    v.sort_by(|a, b| natural_cmp(a, b));
    assert_eq!(v, ["01", "1", "1.9", "1.10", "2", "10", "2026-01-31", "2026-12-15", "a", "b"]);
}

/// `/readyz` lists the shipped learned policies, and an experiment may compare learned policies (shipped or uploaded, with a version or not)
/// with the baselines; an arm naming a policy the service cannot run is refused.
#[tokio::test]
async fn experiments_take_learned_arms() {
    let dir = temp_dir("experiment-arms");
    std::fs::write(dir.join("carded.onnx"), model(4, Some(&card("carded", "3")))).unwrap();
    let (app, _log) = replica(&sqlite_url(&dir), Duration::from_secs(5), Some(&dir)).await;
    let create = |name: &str, arm: &str| {
        let mut experiment = two_arms(name, Unit::Request);
        experiment.arms[1].policy = arm.to_owned();
        experiment
    };
    let admin_post = |body: NewExperiment| {
        let app = app.clone();
        async move { post_admin(&app, "/v1/experiments", &body).await }
    };
    let ready = get(&app, "/readyz").await;
    assert_eq!(ready.status.as_u16(), 200, "{ready}");
    assert_eq!(
        ready.json::<Ready>().policies,
        ["random", "mpdm", "rbts", "lookahead", "dcmrta/carded@3"]
    );
    for (name, arm) in [("learned", "dcmrta/carded"), ("pinned", "dcmrta/carded@3")] {
        let r = admin_post(create(name, arm)).await;
        assert_eq!(r.status.as_u16(), 201, "{arm}: {r}");
        let body = AllocateBody {
            policy: None,
            experiment: Some(name.to_owned()),
            ..allocate_body("mpdm")
        };
        let r = post(&app, "/v1/allocate", &body).await;
        assert_eq!(r.status.as_u16(), 200, "{arm}: {r}");
    }
    assert_problem(
        &admin_post(create("unknown", "dcmrta/nope")).await,
        422,
        ProblemKind::UnknownPolicy,
        "'nope'",
        "unknown learned arm",
    );
    assert_problem(
        &admin_post(create("badversion", "dcmrta/carded@9")).await,
        422,
        ProblemKind::UnknownPolicyVersion,
        "no version '9'",
        "unknown version",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
