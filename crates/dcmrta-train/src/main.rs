//! `dcmrta-train`: trains a DC-MRTA policy and writes it as ONNX with its card and learning
//! curve. The edge of the trainer: arguments, files, progress bar, wall time.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use clap::Parser;
use dcmrta_alloc::{Mpdm, Policy, Rbts};
use dcmrta_nav::{Connectivity, Direct, DistanceOracle, GridNav};
use dcmrta_policy::{Card, Network, NetworkPolicy, golden};
use dcmrta_sim::{NoiseModel, SimConfig, TaskMode, generate_tasks, simulate};
use dcmrta_train::train::run_parallel;
use dcmrta_train::{Checkpoint, Setting, TrainConfig, Trainer};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::ThreadPool;
use serde_json::json;

/// First validation seed: validation picks the exported weights, so its seeds are training-side
/// seeds (≥ 1 000 000), apart from the episode seeds, and never evaluation seeds.
const VALIDATION_SEED: u64 = 9_000_000;

#[derive(Parser, Debug)]
#[command(name = "dcmrta-train", version, about = "Train a DC-MRTA allocation policy")]
struct Args {
    /// Layouts to train on, comma-separated (`direct`, `A`–`E`, any built-in name).
    #[arg(long, default_value = "A", value_delimiter = ',')]
    layout: Vec<String>,
    /// Navigation on grid layouts: `astar` (4-connected) or `direct`. `direct` layouts always
    /// use the direct metric.
    #[arg(long, default_value = "astar")]
    nav: String,
    /// Fleet sizes to train on, comma-separated.
    #[arg(long, default_value = "10,100", value_delimiter = ',')]
    robots: Vec<usize>,
    /// Visible queue length N.
    #[arg(long, default_value_t = 10)]
    queue: usize,
    /// Tasks per episode.
    #[arg(long, default_value_t = 500)]
    tasks: usize,
    /// Training iterations.
    #[arg(long, default_value_t = 60)]
    iterations: usize,
    /// Episodes per iteration.
    #[arg(long, default_value_t = 8)]
    episodes: usize,
    /// Hidden width.
    #[arg(long, default_value_t = 32)]
    hidden: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// Learning rate of the last iteration: the rate falls linearly from --lr to it. Without
    /// it the rate stays --lr.
    #[arg(long)]
    lr_end: Option<f64>,
    /// Discount γ.
    #[arg(long, default_value_t = 0.95)]
    gamma: f32,
    /// Entropy bonus.
    #[arg(long, default_value_t = 0.01)]
    entropy: f32,
    /// Minibatch size in decisions.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// Passes over each iteration's decisions.
    #[arg(long, default_value_t = 1)]
    epochs: usize,
    /// `ppo` (clipped surrogate with GAE advantages, the paper's algorithm), `reinforce`
    /// (discounted returns minus the critic's value) or `distill` (imitate the clairvoyant
    /// reference `oracle-rollout:H` on the states the policy visits; its labels see the
    /// future, the policy's inputs never do).
    #[arg(long, default_value = "ppo")]
    algorithm: String,
    /// GAE's λ (PPO).
    #[arg(long, default_value_t = 0.95)]
    gae_lambda: f32,
    /// PPO's clip ε.
    #[arg(long, default_value_t = 0.2)]
    clip: f32,
    /// `distill`: the horizon H of the reference's rollouts, in decisions.
    #[arg(long, default_value_t = 30)]
    horizon: usize,
    /// `distill`: the targets' temperature τ, in seconds of rollout travel delay (0: all the
    /// weight on the reference's choice).
    #[arg(long, default_value_t = 0.5)]
    temperature: f32,
    /// `distill`: 0 imitates the clairvoyant `oracle-rollout:H`; S imitates
    /// `sampled-rollout:H:S`, which knows only the plan and the tasks seen so far.
    #[arg(long, default_value_t = 0)]
    samples: usize,
    /// Execution-time noise models, comma-separated (`none`, `paper`, `exp:F`): each training
    /// episode draws one from its seed; validation seed i of every setting runs model i mod
    /// their number, so every model is validated alike.
    #[arg(long, default_value = "none", value_delimiter = ',')]
    noise: Vec<String>,
    /// Initial policy: `regret` (c − k), `nearest` (−k), `lookahead` (a), `blend` (c − k and a)
    /// or `random`.
    #[arg(long, default_value = "regret")]
    init: String,
    /// Logit gain of the heuristic start (regret, nearest; the regret part of blend).
    #[arg(long, default_value_t = 20.0)]
    init_gain: f32,
    /// Logit gain of the look-ahead advantage (lookahead; the look-ahead part of blend).
    #[arg(long, default_value_t = 20.0)]
    init_lookahead_gain: f32,
    /// Training seed (≥ 1 000 000; lower seeds are evaluation seeds).
    #[arg(long, default_value_t = 1_000_000)]
    seed: u64,
    /// Validate (greedy, on validation seeds from 9 000 000) every this many iterations; the
    /// best validated weights are exported. 0: export the last weights.
    #[arg(long, default_value_t = 5)]
    validate_every: usize,
    /// Validation episodes per setting.
    #[arg(long, default_value_t = 4)]
    validation_seeds: u64,
    /// Worker threads for rollouts and validation.
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Output ONNX file; the card and curve go next to it (`NAME.card.json`, `NAME.curve.csv`).
    #[arg(long)]
    out: PathBuf,
    /// Checkpoint file, written after every iteration.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Resume from `--checkpoint`.
    #[arg(long, requires = "checkpoint")]
    resume: bool,
    /// Policy description for the card.
    #[arg(long, default_value = "")]
    description: String,
    /// Policy version for the card.
    #[arg(long, default_value = "1")]
    policy_version: String,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dcmrta-train: {e}");
            ExitCode::from(2)
        }
    }
}

fn settings(args: &Args) -> Result<Vec<Setting>, String> {
    let mut out = Vec::new();
    for name in &args.layout {
        let layout = Arc::new(
            dcmrta_layout::builtin(if name == "Direct" { "direct" } else { name })
                .map_err(|e| format!("--layout {name}: {e}"))?,
        );
        let direct = name.eq_ignore_ascii_case("direct") || name.starts_with("direct:");
        let nav: Arc<dyn DistanceOracle> = match (direct, args.nav.as_str()) {
            (true, _) | (false, "direct") => Arc::new(Direct),
            (false, "astar") => Arc::new(GridNav::new(Arc::clone(&layout), Connectivity::Four)),
            (false, other) => return Err(format!("--nav '{other}': expected astar or direct")),
        };
        for &robots in &args.robots {
            if robots == 0 {
                return Err("--robots needs positive counts".into());
            }
            out.push(Setting {
                label: format!("{name}/{robots}"),
                layout: Arc::clone(&layout),
                nav: Arc::clone(&nav),
                robots,
            });
        }
    }
    Ok(out)
}

/// Total TTD of `policy` on every (setting, validation seed), in that order, run on `pool`;
/// validation seed i runs noise model `noise[i mod len]`.
fn validate(
    pool: &ThreadPool,
    settings: &[Setting],
    policy: &dyn Policy,
    noise: &[NoiseModel],
    args: &Args,
) -> Result<Vec<f64>, String> {
    let jobs: Vec<(usize, u64)> = (0..settings.len())
        .flat_map(|s| (0..args.validation_seeds).map(move |i| (s, VALIDATION_SEED + i)))
        .collect();
    run_parallel(pool, &jobs, |&(s, seed)| {
        let st = &settings[s];
        let tasks = generate_tasks(&st.layout, TaskMode::Gaussian, args.tasks, seed)
            .map_err(|e| e.to_string())?;
        let config = SimConfig {
            robots: st.robots,
            queue: args.queue,
            seed,
            noise: noise[((seed - VALIDATION_SEED) % noise.len() as u64) as usize],
            starts: None,
        };
        simulate(&st.layout, st.nav.as_ref(), policy, &tasks, &config, None)
            .map(|r| r.ttd)
            .map_err(|e| e.to_string())
    })
}

/// Mean over validation runs of `ttd / best baseline ttd`: below 1 beats both baselines.
fn ratio(ttd: &[f64], best: &[f64]) -> f64 {
    ttd.iter().zip(best).map(|(a, b)| a / b).sum::<f64>() / ttd.len() as f64
}

fn sibling(out: &Path, suffix: &str) -> PathBuf {
    let stem = out.file_stem().and_then(|s| s.to_str()).unwrap_or("policy");
    out.with_file_name(format!("{stem}{suffix}"))
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    std::fs::write(path, bytes).map_err(|e| format!("{}: {e}", path.display()))
}

fn run(args: &Args) -> Result<(), String> {
    let started = Instant::now();
    let config = TrainConfig {
        hidden: args.hidden,
        init: args.init.clone(),
        init_gain: args.init_gain,
        init_lookahead_gain: args.init_lookahead_gain,
        seed: args.seed,
        iterations: args.iterations,
        episodes: args.episodes,
        tasks: args.tasks,
        queue: args.queue,
        gamma: args.gamma,
        lr: args.lr,
        lr_end: args.lr_end,
        entropy: args.entropy,
        value_coef: 0.5,
        batch: args.batch,
        epochs: args.epochs,
        algorithm: args.algorithm.clone(),
        gae_lambda: args.gae_lambda,
        clip: args.clip,
        noise: args.noise.clone(),
        horizon: args.horizon,
        temperature: args.temperature,
        samples: args.samples,
    };
    config.validate()?;
    let noise = config.noise_models()?;
    let settings = settings(args)?;
    let checkpoint = match (&args.checkpoint, args.resume) {
        (Some(path), true) => {
            let text =
                std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
            Some(
                serde_json::from_str::<Checkpoint>(&text)
                    .map_err(|e| format!("{}: not a checkpoint: {e}", path.display()))?,
            )
        }
        _ => None,
    };
    let mut trainer = Trainer::new(config.clone(), settings.clone(), checkpoint)?;
    // One pool for the whole run: rollouts and validation alike.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs.max(1))
        .build()
        .map_err(|e| format!("cannot start {} worker threads: {e}", args.jobs))?;
    let name = args.out.file_stem().and_then(|s| s.to_str()).unwrap_or("policy").to_string();

    let validating = args.validate_every > 0 && args.validation_seeds > 0;
    let (mpdm, rbts) = if validating {
        (
            validate(&pool, &settings, &Mpdm, &noise, args)?,
            validate(&pool, &settings, &Rbts, &noise, args)?,
        )
    } else {
        (Vec::new(), Vec::new())
    };
    let best_baseline: Vec<f64> = mpdm.iter().zip(&rbts).map(|(a, b)| a.min(*b)).collect();
    let mut best: Option<(f64, usize, Network)> = None;
    let mut curve = String::from(
        "iteration,mean_ttd,policy_loss,value_loss,entropy,validation_ratio,validation_ttd\n",
    );
    let bar = ProgressBar::new(args.iterations as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} iterations, {elapsed} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(trainer.iteration() as u64);
    let check = |trainer: &Trainer,
                 curve_row: &mut String,
                 best: &mut Option<(f64, usize, Network)>|
     -> Result<(), String> {
        if !validating {
            return Ok(());
        }
        let net = trainer.network();
        let policy = NetworkPolicy::new(name.clone(), net.clone());
        let ttd = validate(&pool, &settings, &policy, &noise, args)?;
        let r = ratio(&ttd, &best_baseline);
        let mean = ttd.iter().sum::<f64>() / ttd.len() as f64;
        curve_row.push_str(&format!(",{r:.5},{mean:.1}"));
        if best.as_ref().is_none_or(|(b, _, _)| r < *b) {
            *best = Some((r, trainer.iteration(), net));
        }
        Ok(())
    };
    let mut row = format!("{},,,,", trainer.iteration());
    check(&trainer, &mut row, &mut best)?;
    curve.push_str(&row);
    curve.push('\n');
    while trainer.iteration() < args.iterations {
        let episodes = trainer.rollouts(&pool).map_err(|e| e.to_string())?;
        let stats = trainer.update(&episodes);
        let mut row = format!(
            "{},{:.1},{:.5},{:.5},{:.4}",
            trainer.iteration(),
            stats.mean_ttd,
            stats.policy_loss,
            stats.value_loss,
            stats.entropy
        );
        if validating && trainer.iteration() % args.validate_every == 0 {
            check(&trainer, &mut row, &mut best)?;
        } else {
            row.push_str(",,");
        }
        curve.push_str(&row);
        curve.push('\n');
        if let Some(path) = &args.checkpoint {
            let json = serde_json::to_vec(&trainer.checkpoint()).map_err(|e| e.to_string())?;
            write(path, &json)?;
        }
        write(&sibling(&args.out, ".curve.csv"), curve.as_bytes())?;
        if !std::io::stderr().is_terminal() && trainer.iteration() % 10 == 0 {
            // No bar without a terminal: a line every ten iterations, for logs.
            eprintln!(
                "iteration {}/{}: mean TTD {:.0}, entropy {:.3}{} ({:.0} s)",
                trainer.iteration(),
                args.iterations,
                stats.mean_ttd,
                stats.entropy,
                best.as_ref()
                    .map(|(r, i, _)| format!(", best validation ratio {r:.4} at {i}"))
                    .unwrap_or_default(),
                started.elapsed().as_secs_f64()
            );
        }
        bar.set_message(format!(
            "ttd {:.0}, entropy {:.3}{}",
            stats.mean_ttd,
            stats.entropy,
            best.as_ref()
                .map(|(r, i, _)| format!(", best validation {r:.4} @ {i}"))
                .unwrap_or_default()
        ));
        bar.inc(1);
    }
    bar.finish();

    let (chosen_ratio, chosen_iteration, network) = match best {
        Some((r, i, net)) => (Some(r), i, net),
        None => (None, trainer.iteration(), trainer.network()),
    };
    let wall = started.elapsed().as_secs_f64();
    let mut training = serde_json::to_value(&config).map_err(|e| e.to_string())?;
    training["selected_iteration"] = json!(chosen_iteration);
    // What the policy was shown: the simulator tells every policy the planned remaining times.
    training["information"] = json!(
        "planned remaining times: each busy robot's k + l from its decision minus the time since, clipped at 0 (never the realised times)"
    );
    training["validation_ratio_to_best_baseline"] = json!(chosen_ratio);
    training["curve"] = json!(
        sibling(&args.out, ".curve.csv").file_name().map(|f| f.to_string_lossy().into_owned())
    );
    let card = Card {
        name: name.clone(),
        version: args.policy_version.clone(),
        description: args.description.clone(),
        layouts: args.layout.clone(),
        navigation: args.nav.clone(),
        robots: args.robots.clone(),
        queue: args.queue,
        hidden: network.hidden,
        parameters: network.parameters(),
        training,
        seeds: seeds_text(args),
        iterations: args.iterations as u64,
        wall_seconds: (wall * 10.0).round() / 10.0,
        commit: commit(),
        created: created(),
        evaluation: serde_json::Value::Null,
    };
    let onnx = dcmrta_policy::export(&network, Some(&card)).map_err(|e| e.to_string())?;
    write(&args.out, &onnx)?;
    write(&sibling(&args.out, ".card.json"), card.to_json().as_bytes())?;
    write(&sibling(&args.out, ".golden.json"), golden(&network, args.seed).to_json().as_bytes())?;
    eprintln!(
        "dcmrta-train: wrote {} (iteration {chosen_iteration}{}) in {wall:.0} s",
        args.out.display(),
        chosen_ratio
            .map(|r| format!(", validation TTD {:.2}% of the better baseline", r * 100.0))
            .unwrap_or_default()
    );
    Ok(())
}

/// Which seeds training and validation drew, for the card.
fn seeds_text(args: &Args) -> String {
    let episodes = (args.iterations * args.episodes) as u64;
    let training = if episodes == 0 {
        "no training episodes".to_string()
    } else {
        format!("training episodes {}..={}", args.seed, args.seed + episodes - 1)
    };
    let validation = if args.validate_every == 0 || args.validation_seeds == 0 {
        "no validation".to_string()
    } else {
        format!(
            "validation {}..={} per setting",
            VALIDATION_SEED,
            VALIDATION_SEED + args.validation_seeds - 1
        )
    };
    format!("{training}; {validation}; no evaluation seed (1..=100000) is used")
}

/// The commit the trainer ran at (`DCMRTA_COMMIT`, else `git rev-parse`), for the card.
fn commit() -> String {
    if let Ok(c) = std::env::var("DCMRTA_COMMIT") {
        return c;
    }
    std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Now as RFC 3339 UTC (seconds), for the card.
fn created() -> String {
    let now = time::OffsetDateTime::now_utc();
    let now = now.replace_nanosecond(0).unwrap_or(now);
    now.format(&time::format_description::well_known::Rfc3339).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    use super::*;

    #[test]
    fn arguments_are_consistent() {
        Args::command().debug_assert();
    }

    #[test]
    fn dates_are_civil() {
        let d = created();
        assert_eq!(d.len(), 20, "{d}");
        assert!(d.starts_with("20") && d.ends_with('Z'), "{d}");
    }
}
