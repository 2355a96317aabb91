//! Turning argument strings into domain values: layouts, metrics, policies, seeds, tasks.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use dcmrta_alloc::{Policy, Task, baseline};
use dcmrta_layout::Layout;
use dcmrta_nav::{Connectivity, Direct, DistanceOracle, GridNav};
use dcmrta_policy::{OnnxPolicy, PolicySpec};
use dcmrta_sim::{
    MotionConfig, NavKind, Observer, Report, Rollout, SimConfig, TaskMode, generate_tasks,
    parse_tasks, simulate, simulate_motion, simulate_rollout,
};
use dcmrta_vda5050::MapFrame;

use crate::args::MapArgs;
use crate::error::CliError;

/// A built-in layout by name, or a layout file if `spec` names an existing file.
pub fn layout(spec: &str) -> Result<Layout, CliError> {
    let path = Path::new(spec);
    if path.is_file() {
        let text = std::fs::read_to_string(path).map_err(CliError::io(path))?;
        return Ok(dcmrta_layout::parse(&text, spec)?);
    }
    match dcmrta_layout::builtin(spec) {
        Ok(l) => Ok(l),
        Err(e) if spec.contains(['/', '\\']) || Path::new(spec).extension().is_some() => {
            Err(CliError::Usage(format!(
                "'{spec}' is neither a layout file nor a built-in layout ({e})"
            )))
        }
        Err(e) => Err(e.into()),
    }
}

/// How `layout`'s grid lies on the VDA 5050 map `map` describes: the map id defaults to the
/// layout's name, cells are the layout's `cell_size_m()`.
pub fn map_frame(layout: &Layout, map: &MapArgs) -> Result<MapFrame, CliError> {
    let map_id = map.map_id.as_deref().unwrap_or(layout.name());
    MapFrame::for_layout(map_id, layout, map.origin_x_m, map.origin_y_m, layout.cell_size_m())
        .map_err(|e| CliError::Usage(format!("the map frame: {e}")))
}

/// How robots move: an event-driven metric, or continuous motion on A* paths.
pub enum Navigation {
    /// Travel time is the metric's distance (`direct`, `astar`, `astar8`).
    Metric(Arc<dyn DistanceOracle>),
    /// Robots move in continuous space (`orca`, `astar-continuous`).
    Motion(Arc<GridNav>, MotionConfig),
}

/// The navigation `name` ([`NavKind`]) on `layout`.
pub fn navigation(name: &str, layout: &Arc<Layout>) -> Result<Navigation, CliError> {
    let kind: NavKind = name.parse().map_err(CliError::Usage)?;
    let grid = |c| Arc::new(GridNav::new(Arc::clone(layout), c));
    Ok(match (kind, kind.motion()) {
        (_, Some(mode)) => Navigation::Motion(grid(Connectivity::Four), MotionConfig::new(mode)),
        (NavKind::Direct, None) => Navigation::Metric(Arc::new(Direct)),
        (NavKind::Astar8, None) => Navigation::Metric(grid(Connectivity::Eight)),
        (_, None) => Navigation::Metric(grid(Connectivity::Four)),
    })
}

impl Navigation {
    /// Whether `name` is one of the continuous motion modes.
    pub fn is_motion(name: &str) -> bool {
        name.parse::<NavKind>().is_ok_and(|k| k.motion().is_some())
    }

    /// Runs one simulation decided by `allocator`; a rollout reference runs only with an
    /// event-driven metric.
    pub fn run(
        &self,
        layout: &Layout,
        allocator: &Allocator,
        tasks: &[Task],
        config: &SimConfig,
        observer: Option<&mut dyn Observer>,
    ) -> Result<Report, CliError> {
        match (allocator, self) {
            (Allocator::Policy(policy), _) => {
                self.simulate(layout, policy.as_ref(), tasks, config, observer)
            }
            (Allocator::Rollout(oracle), Navigation::Metric(nav)) => {
                Ok(simulate_rollout(layout, nav.as_ref(), oracle, tasks, config, observer)?)
            }
            (Allocator::Rollout(oracle), Navigation::Motion(..)) => Err(needs_events(oracle)),
        }
    }

    /// Whether `allocator` can decide runs with this navigation: a rollout reference needs an
    /// event-driven metric. Callers check before any work; [`Navigation::run`] checks
    /// too.
    pub fn check(&self, allocator: &Allocator) -> Result<(), CliError> {
        match (allocator, self) {
            (Allocator::Rollout(oracle), Navigation::Motion(..)) => Err(needs_events(oracle)),
            _ => Ok(()),
        }
    }

    /// Runs one simulation.
    pub fn simulate(
        &self,
        layout: &Layout,
        policy: &dyn Policy,
        tasks: &[Task],
        config: &SimConfig,
        observer: Option<&mut dyn Observer>,
    ) -> Result<Report, CliError> {
        Ok(match self {
            Navigation::Metric(nav) => {
                simulate(layout, nav.as_ref(), policy, tasks, config, observer)?
            }
            Navigation::Motion(nav, motion) => {
                simulate_motion(layout, nav, policy, tasks, config, motion, observer)?
            }
        })
    }
}

/// Why `rollout` cannot run with continuous motion.
fn needs_events(rollout: &Rollout) -> CliError {
    CliError::Usage(format!(
        "{rollout} is a rollout reference of the event-driven simulator: run it with --nav \
         direct, astar or astar8"
    ))
}

/// What makes a simulated run's decisions: a policy, or one of the simulator's rollout
/// references.
#[derive(Clone)]
pub enum Allocator {
    /// A baseline or learned policy ([`policy`]).
    Policy(Arc<dyn Policy>),
    /// `oracle-rollout:H` or `sampled-rollout:H:S`, which run copies of the simulation and so
    /// exist only in the simulator.
    Rollout(Rollout),
}

/// What decides the runs named `name`: `oracle-rollout[:H]` and `sampled-rollout[:H[:S]]`
/// are the rollout references, anything else a [`policy`].
pub fn allocator(name: &str) -> Result<Allocator, CliError> {
    if Rollout::is_named(name) {
        let rollout = name
            .parse()
            .map_err(|e: dcmrta_sim::rollout::RolloutError| CliError::Usage(e.to_string()))?;
        return Ok(Allocator::Rollout(rollout));
    }
    Ok(Allocator::Policy(Arc::from(policy(name)?)))
}

/// The environment variable naming a directory of learned policies that add to or replace
/// the built-in ones.
pub const POLICIES_DIR_VAR: &str = "DCMRTA_POLICIES_DIR";

/// The directory of `$DCMRTA_POLICIES_DIR`, if it is set and not empty: its `<name>.onnx`
/// files are `dcmrta/<name>`, before the built-in policies.
pub fn policies_dir() -> Option<PathBuf> {
    std::env::var_os(POLICIES_DIR_VAR).filter(|d| !d.is_empty()).map(PathBuf::from)
}

/// The policy `name`: a baseline, a learned policy `dcmrta/<name>` or an ONNX model file
/// `*.onnx`. `dcmrta/<name>` is `<name>.onnx` of [`policies_dir`] when that directory has it,
/// else the built-in policy `<name>` ([`dcmrta_policy::shipped`]).
///
/// The policy's name, and so its table column, is `name` as given.
pub fn policy(name: &str) -> Result<Box<dyn Policy>, CliError> {
    let spec: PolicySpec =
        name.parse().map_err(|e: dcmrta_policy::PolicySpecError| CliError::Usage(e.to_string()))?;
    let stem = match spec {
        PolicySpec::Baseline(b) => {
            return baseline(b).ok_or_else(|| CliError::Usage(format!("unknown policy '{name}'")));
        }
        PolicySpec::File(path) => return onnx_policy(name, Path::new(&path)),
        PolicySpec::Learned { version: Some(_), .. } => {
            return Err(CliError::Usage(format!(
                "policy '{name}': versions name policies uploaded to a service; here name \
                 dcmrta/<name> or a .onnx file"
            )));
        }
        PolicySpec::Learned { name: stem, version: None } => stem,
    };
    let dir = policies_dir();
    if let Some(dir) = &dir {
        if !dir.is_dir() {
            return Err(CliError::Usage(format!(
                "{POLICIES_DIR_VAR} is {}, which is not a directory",
                dir.display()
            )));
        }
        let path = dir.join(format!("{stem}.onnx"));
        if path.exists() {
            return onnx_policy(name, &path);
        }
    }
    if let Some(shipped) = dcmrta_policy::shipped_policy(&stem) {
        let policy = OnnxPolicy::from_bytes(name, shipped.model).map_err(|e| {
            CliError::Usage(format!("cannot load the built-in policy '{name}': {e}"))
        })?;
        return Ok(Box::new(policy));
    }
    let builtin: Vec<String> =
        dcmrta_policy::shipped().iter().map(|p| format!("dcmrta/{}", p.name)).collect();
    let extra = match &dir {
        None => format!("set {POLICIES_DIR_VAR} to a directory with {stem}.onnx to add it"),
        Some(dir) => match dir_names(dir).as_slice() {
            [] => format!("{} ({POLICIES_DIR_VAR}) has no policy", dir.display()),
            names => format!("{} ({POLICIES_DIR_VAR}) has {}", dir.display(), names.join(", ")),
        },
    };
    Err(CliError::Usage(format!(
        "unknown policy '{name}': the built-in policies are {}; {extra}",
        builtin.join(", ")
    )))
}

/// `dcmrta/<stem>` for every `<stem>.onnx` in `dir`, sorted; none when `dir` is unreadable.
fn dir_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| {
            let path = e.ok()?.path();
            let stem = path.file_stem()?.to_str()?.to_owned();
            (path.extension()? == "onnx").then(|| format!("dcmrta/{stem}"))
        })
        .collect();
    names.sort();
    names
}

/// Loads the ONNX policy at `path`; every failure is one line naming the path and the reason.
fn onnx_policy(name: &str, path: &Path) -> Result<Box<dyn Policy>, CliError> {
    let fail = |reason: String| {
        CliError::Usage(format!("cannot load policy '{name}' from {}: {reason}", path.display()))
    };
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    let policy = OnnxPolicy::from_bytes(name, &bytes).map_err(|e| fail(e.to_string()))?;
    Ok(Box::new(policy))
}

/// Seeds from `A..B` (inclusive), `A..=B`, or a comma-separated list.
pub fn seeds(spec: &str) -> Result<Vec<u64>, CliError> {
    let bad = || {
        CliError::Usage(format!(
            "bad --seeds '{spec}': expected A..B (inclusive) or a list like 1,2,5"
        ))
    };
    let parse = |s: &str| s.trim().parse::<u64>().map_err(|_| bad());
    let seeds: Vec<u64> = if let Some((a, b)) = spec.split_once("..") {
        let (a, b) = (parse(a)?, parse(b.strip_prefix('=').unwrap_or(b))?);
        if a > b || b - a >= 100_000 {
            return Err(bad());
        }
        (a..=b).collect()
    } else {
        spec.split(',').map(parse).collect::<Result<_, _>>()?
    };
    if seeds.is_empty() {
        return Err(bad());
    }
    Ok(seeds)
}

/// The run's tasks: read from `file`, or `count` generated from `seed`.
pub fn tasks(
    layout: &Layout,
    file: Option<&Path>,
    mode: TaskMode,
    count: usize,
    seed: u64,
) -> Result<Vec<Task>, CliError> {
    match file {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(CliError::io(path))?;
            Ok(parse_tasks(&text, &path.display().to_string(), layout)?)
        }
        None => {
            if count == 0 {
                return Err(CliError::Usage("--tasks must be at least 1".into()));
            }
            Ok(generate_tasks(layout, mode, count, seed)?)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_specs() {
        assert_eq!(seeds("1..10").unwrap(), (1..=10).collect::<Vec<_>>());
        assert_eq!(seeds("3..=4").unwrap(), vec![3, 4]);
        assert_eq!(seeds("7").unwrap(), vec![7]);
        assert_eq!(seeds("1, 5,9").unwrap(), vec![1, 5, 9]);
        for bad in ["", "5..1", "a..b", "1,,2", "0..1000000"] {
            assert!(seeds(bad).is_err(), "{bad}");
        }
    }

    fn policy_error(name: &str) -> String {
        match policy(name) {
            Ok(_) => panic!("{name} resolved"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn learned_policy_names() {
        assert_eq!(
            policy_error("dcmrta/../x"),
            "bad policy 'dcmrta/../x': expected dcmrta/<name> or dcmrta/<name>@<version> with \
             plain names"
        );
        let e = policy_error("missing-policy.onnx");
        assert!(
            e.starts_with("cannot load policy 'missing-policy.onnx' from missing-policy.onnx: "),
            "{e}"
        );
        assert!(policy_error("nope").ends_with("lookahead, dcmrta/<name> or a .onnx file"));

        // A file path ending in `.onnx` loads; the policy keeps the name as given.
        let dir = std::env::temp_dir().join(format!("dcmrta-resolve-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("p.onnx");
        let net = dcmrta_policy::Network::init(4, dcmrta_policy::Init::Random, 1);
        std::fs::write(&good, dcmrta_policy::export(&net, None).unwrap()).unwrap();
        let name = good.to_str().unwrap();
        assert_eq!(policy(name).unwrap().name(), name);
        let bad = dir.join("bad.onnx");
        std::fs::write(&bad, b"").unwrap();
        let name = bad.to_str().unwrap();
        assert_eq!(
            policy_error(name),
            format!("cannot load policy '{name}' from {name}: not an ONNX model: no bytes")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
