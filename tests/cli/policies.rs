//! The learned policies are built into the binary: `dcmrta/NAME` works from any directory, and
//! `DCMRTA_POLICIES_DIR` adds policies or replaces built-in ones.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use super::{stderr, stdout};

/// Runs `args` with `cwd` as the current directory and `DCMRTA_POLICIES_DIR` set to
/// `policies` (unset when `None`).
fn dcmrta_in(cwd: &Path, policies: Option<&Path>, args: &[&str]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_dcmrta"));
    command.args(args).current_dir(cwd).env_remove("DCMRTA_POLICIES_DIR");
    if let Some(dir) = policies {
        command.env("DCMRTA_POLICIES_DIR", dir);
    }
    command.output().expect("the binary runs")
}

/// A fresh empty directory (no `policies/` in it).
fn empty_dir(tag: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("dcmrta-cli-policies-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn repository() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The JSON report of `dcmrta sim` with `policy` on layout A, without its wall time.
fn report(cwd: &Path, policies: Option<&Path>, policy: &str) -> serde_json::Value {
    let args = [
        "sim", "--json", "--layout", "A", "--nav", "astar", "--robots", "10", "--tasks", "120",
        "--seed", "3", "--policy", policy,
    ];
    let o = dcmrta_in(cwd, policies, &args);
    assert!(o.status.success(), "{policy} in {}: {}", cwd.display(), stderr(&o));
    let mut report: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    report.as_object_mut().unwrap().remove("wall_time_s");
    report
}

/// `ttd` of a report.
fn ttd(report: &serde_json::Value) -> f64 {
    report["ttd"].as_f64().unwrap()
}

#[test]
fn policies_are_built_in_and_work_from_any_directory() {
    let elsewhere = empty_dir("elsewhere");
    assert!(!elsewhere.join("policies").exists());
    let root = report(repository(), None, "dcmrta/B");
    assert!(ttd(&root) > 0.0, "{root}");
    assert_eq!(report(&elsewhere, None, "dcmrta/B"), root);

    // `table`'s per-row `dcmrta` too.
    let o = dcmrta_in(
        &elsewhere,
        None,
        &[
            "table",
            "--layouts",
            "A",
            "--robots",
            "5",
            "--tasks",
            "40",
            "--seeds",
            "1",
            "--policies",
            "mpdm,dcmrta",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));

    let o = dcmrta_in(&elsewhere, None, &["sim", "--policy", "dcmrta/Nope"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(
            "unknown policy 'dcmrta/Nope': the built-in policies are dcmrta/A, dcmrta/B, \
             dcmrta/C, dcmrta/D, dcmrta/Direct, dcmrta/E, dcmrta/general; set \
             DCMRTA_POLICIES_DIR to a directory with Nope.onnx to add it"
        ),
        "{}",
        stderr(&o)
    );
    std::fs::remove_dir_all(&elsewhere).unwrap();
}

#[test]
fn policies_dir_overrides_and_adds() {
    let cwd = empty_dir("override-cwd");
    let dir = empty_dir("override");
    let b = repository().join("policies/B.onnx");
    std::fs::copy(&b, dir.join("A.onnx")).unwrap();
    std::fs::copy(&b, dir.join("Extra.onnx")).unwrap();

    let builtin_a = report(&cwd, None, "dcmrta/A");
    let builtin_b = report(&cwd, None, "dcmrta/B");
    assert_ne!(ttd(&builtin_a), ttd(&builtin_b), "A and B must differ for this test");
    // `A.onnx` of the directory (B's model) replaces the built-in A; `Extra.onnx` is new.
    let over_a = report(&cwd, Some(&dir), "dcmrta/A");
    assert_eq!(ttd(&over_a), ttd(&builtin_b), "{over_a}");
    let extra = report(&cwd, Some(&dir), "dcmrta/Extra");
    assert_eq!(ttd(&extra), ttd(&builtin_b), "{extra}");
    // A built-in policy the directory does not have stays.
    assert_eq!(report(&cwd, Some(&dir), "dcmrta/B"), builtin_b);

    let o = dcmrta_in(&cwd, Some(&dir), &["sim", "--policy", "dcmrta/Nope"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let expected = format!(
        "unknown policy 'dcmrta/Nope': the built-in policies are dcmrta/A, dcmrta/B, dcmrta/C, \
         dcmrta/D, dcmrta/Direct, dcmrta/E, dcmrta/general; {} (DCMRTA_POLICIES_DIR) has \
         dcmrta/A, dcmrta/Extra",
        dir.display()
    );
    assert!(stderr(&o).contains(&expected), "expected '{expected}' in: {}", stderr(&o));

    let missing = dir.join("missing");
    let o = dcmrta_in(&cwd, Some(&missing), &["sim", "--policy", "dcmrta/A"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let expected =
        format!("DCMRTA_POLICIES_DIR is {}, which is not a directory", missing.display());
    assert!(stderr(&o).contains(&expected), "expected '{expected}' in: {}", stderr(&o));
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&cwd).unwrap();
}
