//! Do the A/B designs give the right verdict? Checked against the truth the simulator knows.
//!
//! Every experiment is one simulated fleet (layout A, 10 robots, A* travel) whose decisions are
//! routed to arms and analysed exactly as `dcmrta serve` does (`dcmrta_sim::experiment`, the
//! service's routing and report code), in process so that hundreds of them take minutes:
//!
//! - **truth**: each policy alone on the whole fleet, the same seeds and length: the mean TTD
//!   per task and each treatment's true effect against MPDM;
//! - **A/A**: MPDM against itself under the switchback design: the share of experiments that
//!   call a winner is the false-positive rate, given with its 95% Wilson interval;
//! - **A/B**: MPDM against each treatment under the switchback design at several budgets of
//!   simulated hours: the share of experiments whose verdict is significant and agrees with the
//!   truth (the power curve);
//! - **negative control**: the same A/B with unit `request` (every decision drawn on its own),
//!   whose per-decision comparison is biased by interference: how often it points the wrong
//!   way, and that its report carries the warning.
//!
//! ```text
//! cargo bench --bench ab_designs [-- [--aa N] [--ab N] [--hours H,H,..] [--window S]
//!     [--burn-in S] [--seed-offset K] [--csv FILE] [--curve FILE]]
//! (default: --aa 200 --ab 100 --hours 2,4,8,16 --window 600 --burn-in 120)
//! ```
//!
//! Seeds: truth runs use K+7001.., A/A K+8001.., A/B K+9001.., the negative control K+9501..
//! (K = `--seed-offset`, default 0); none is an evaluation seed of the paper's tables or a
//! training seed. The window and burn-in (the defaults) were chosen on offset 0; the README's
//! figures are from offset 100000, seeds the choice never saw. A bench binary, not criterion:
//! the quantities are rates of verdicts, not times.

use std::sync::Arc;
use std::time::Instant;

use dcmrta_alloc::{Mpdm, Policy, Rbts};
use dcmrta_api::{Arm, Experiment, Unit};
use dcmrta_layout::Layout;
use dcmrta_nav::{Connectivity, GridNav};
use dcmrta_policy::OnnxPolicy;
use dcmrta_sim::experiment::run_experiment;
use dcmrta_sim::{SimConfig, TaskMode, generate_tasks, simulate};
use rayon::prelude::*;

/// Robots of every fleet.
const ROBOTS: usize = 10;

struct Options {
    aa: usize,
    ab: usize,
    hours: Vec<f64>,
    window_s: f64,
    burn_in_s: f64,
    csv: Option<String>,
    curve: Option<String>,
    /// Added to every seed: the design was chosen on offset 0, the README's figures are on
    /// another offset.
    offset: u64,
}

fn options() -> Options {
    let mut o = Options {
        aa: 200,
        ab: 100,
        hours: vec![2.0, 4.0, 8.0, 16.0],
        window_s: 600.0,
        burn_in_s: 120.0,
        csv: None,
        curve: None,
        offset: 0,
    };
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let value = it.next().unwrap_or_else(|| usage(&format!("{flag} needs a value")));
        let bad = |e: &dyn std::fmt::Display| -> ! { usage(&format!("{flag} {value}: {e}")) };
        match flag.as_str() {
            "--aa" => o.aa = value.parse().unwrap_or_else(|e| bad(&e)),
            "--ab" => o.ab = value.parse().unwrap_or_else(|e| bad(&e)),
            "--hours" => {
                o.hours =
                    value.split(',').map(|h| h.trim().parse().unwrap_or_else(|e| bad(&e))).collect()
            }
            "--window" => o.window_s = value.parse().unwrap_or_else(|e| bad(&e)),
            "--burn-in" => o.burn_in_s = value.parse().unwrap_or_else(|e| bad(&e)),
            "--seed-offset" => o.offset = value.parse().unwrap_or_else(|e| bad(&e)),
            "--csv" => o.csv = Some(value.clone()),
            "--curve" => o.curve = Some(value.clone()),
            _ => usage(&format!("unknown flag {flag}")),
        }
    }
    if !(o.window_s > 0.0 && (0.0..o.window_s).contains(&o.burn_in_s)) || o.hours.is_empty() {
        usage("--window must be > 0, --burn-in in 0 ..< --window, and --hours not empty");
    }
    o
}

fn usage(problem: &str) -> ! {
    eprintln!(
        "ab_designs: {problem}\nusage: cargo bench --bench ab_designs -- [--aa N] [--ab N] \
         [--hours H,H,..] [--window S] [--burn-in S] [--seed-offset K] [--csv FILE] [--curve FILE]"
    );
    std::process::exit(2)
}

/// The policies by name: the baselines and the shipped learned policy `dcmrta/A`.
fn policy(name: &str) -> Box<dyn Policy> {
    match name {
        // An A/A experiment's second arm: the same policy under another arm name.
        "mpdm" | "mpdm-again" => Box::new(Mpdm),
        "rbts" => Box::new(Rbts),
        "dcmrta/A" => {
            let shipped = dcmrta_policy::shipped_policy("A").expect("dcmrta/A is shipped");
            Box::new(OnnxPolicy::from_bytes("dcmrta/A", shipped.model).expect("it loads"))
        }
        _ => panic!("no policy {name}"),
    }
}

struct World {
    layout: Arc<Layout>,
    nav: GridNav,
    /// Tasks per simulated hour of the fleet (measured on MPDM, with a margin).
    tasks_per_hour: f64,
}

impl World {
    fn tasks(&self, hours: f64, seed: u64) -> Vec<dcmrta_alloc::Task> {
        let n = (self.tasks_per_hour * hours).ceil() as usize + 50;
        generate_tasks(&self.layout, TaskMode::Gaussian, n, seed).expect("tasks")
    }
}

fn experiment(name: String, arms: [&str; 2], unit: Unit, o: &Options, hours: f64) -> Experiment {
    let switchback = unit == Unit::Switchback;
    let windows = (hours * 3600.0 / o.window_s).floor() as u64;
    Experiment {
        name,
        arms: arms.iter().map(|p| Arm { policy: (*p).to_owned(), weight: 1 }).collect(),
        unit,
        status: "running".to_owned(),
        window_s: switchback.then_some(o.window_s),
        burn_in_s: switchback.then_some(o.burn_in_s),
        planned_units: switchback.then_some((windows / 2).max(2)),
        allow_interference: !switchback,
        min_outcomes: 30,
        created_at_ms: 0,
        starts_at_ms: None,
        stops_at_ms: None,
        stopped_at_ms: None,
    }
}

/// What one experiment concluded.
#[derive(Clone, Copy)]
struct Verdict {
    /// Treatment − control of the test's unit means, seconds.
    difference: f64,
    /// Significant at the report's level.
    significant: bool,
    /// The report reached its horizon.
    complete: bool,
    /// The report carried a warning.
    warned: bool,
}

fn run_one(w: &World, e: &Experiment, hours: f64, seed: u64) -> Verdict {
    let arms: Vec<Box<dyn Policy>> = e.arms.iter().map(|a| policy(&a.policy)).collect();
    let refs: Vec<&dyn Policy> = arms.iter().map(|p| p.as_ref()).collect();
    let tasks = w.tasks(hours, seed);
    let config = SimConfig { robots: ROBOTS, seed, ..SimConfig::default() };
    let run = run_experiment(e, &refs, "sim", |p, obs| {
        simulate(&w.layout, &w.nav, p, &tasks, &config, Some(obs))
    })
    .expect("the run completes");
    let r = &run.report;
    let c = r.comparisons.first();
    Verdict {
        difference: c.map_or(f64::NAN, |c| c.difference),
        significant: r.horizon_reached && c.is_some_and(|c| c.p_value < r.significance),
        complete: r.horizon_reached,
        warned: r.warning.is_some(),
    }
}

/// The whole-fleet mean TTD per task of `name` over `seeds`, `hours` long each.
fn truth(w: &World, name: &str, hours: f64, seeds: std::ops::Range<u64>) -> f64 {
    let runs: Vec<(f64, usize)> = seeds
        .into_par_iter()
        .map(|seed| {
            let p = policy(name);
            let tasks = w.tasks(hours, seed);
            let config = SimConfig { robots: ROBOTS, seed, ..SimConfig::default() };
            let r = simulate(&w.layout, &w.nav, p.as_ref(), &tasks, &config, None).expect("run");
            (r.ttd, r.decisions)
        })
        .collect();
    runs.iter().map(|r| r.0).sum::<f64>() / runs.iter().map(|r| r.1 as f64).sum::<f64>()
}

/// The 95% Wilson interval of `k` successes in `n`.
fn wilson(k: usize, n: usize) -> (f64, f64) {
    let (k, n, z) = (k as f64, n as f64, 1.959_964);
    let p = k / n;
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / (1.0 + z * z / n);
    (centre - half, centre + half)
}

fn main() {
    let o = options();
    let started = Instant::now();
    let layout = Arc::new(dcmrta_layout::builtin("A").expect("layout A"));
    let nav = GridNav::new(Arc::clone(&layout), Connectivity::Four);
    let mut w = World { layout, nav, tasks_per_hour: 0.0 };
    // The fleet's rate, from one MPDM run: enough tasks that no run ends before its horizon.
    {
        let tasks = generate_tasks(&w.layout, TaskMode::Gaussian, 2000, 7000).expect("tasks");
        let config = SimConfig { robots: ROBOTS, seed: 7000, ..SimConfig::default() };
        let r = simulate(&w.layout, &w.nav, &Mpdm, &tasks, &config, None).expect("run");
        w.tasks_per_hour = 1.25 * 2000.0 * 3600.0 / r.makespan;
    }
    println!(
        "layout A, {ROBOTS} robots, A*; switchback windows {} s with {} s burn-in; about {:.0} \
         tasks per simulated hour",
        o.window_s,
        o.burn_in_s,
        w.tasks_per_hour / 1.25
    );
    let longest = o.hours.iter().copied().fold(0.0, f64::max);
    let treatments = ["dcmrta/A", "rbts"];
    let control_ttd = truth(&w, "mpdm", longest, o.offset + 7001..o.offset + 7021);
    let mut truths = Vec::new();
    println!("\n## Truth: whole fleets, 20 seeds × {longest} h");
    println!("mpdm      {control_ttd:.3} s per task");
    for t in treatments {
        let ttd = truth(&w, t, longest, o.offset + 7001..o.offset + 7021);
        println!(
            "{t:<9} {ttd:.3} s per task ({:+.1}% against mpdm)",
            100.0 * (ttd / control_ttd - 1.0)
        );
        truths.push(ttd - control_ttd);
    }

    let mut csv = String::from(
        "design,control,treatment,hours,experiments,true_effect_s,significant,agree,wrong_sign_significant\n",
    );
    println!("\n## A/A: mpdm against mpdm, switchback");
    let mut aa_rows = Vec::new();
    for &hours in &o.hours {
        let e = |i: u64| {
            experiment(format!("aa-{i}"), ["mpdm", "mpdm-again"], Unit::Switchback, &o, hours)
        };
        let verdicts: Vec<Verdict> = (0..o.aa as u64)
            .into_par_iter()
            .map(|i| run_one(&w, &e(i), hours, o.offset + 8001 + i))
            .collect();
        let complete = verdicts.iter().filter(|v| v.complete).count();
        let positives = verdicts.iter().filter(|v| v.significant).count();
        let (lo, hi) = wilson(positives, o.aa);
        let se = (0.05 * 0.95 / o.aa as f64).sqrt();
        println!(
            "{hours:>4} h: {positives} of {} called a winner: false-positive rate {:.3} (95% CI \
             {lo:.3}–{hi:.3}; α = 0.05 ± 2 SE is {:.3}–{:.3}); {complete} reached the horizon",
            o.aa,
            positives as f64 / o.aa as f64,
            0.05 - 2.0 * se,
            0.05 + 2.0 * se
        );
        csv += &format!("switchback,mpdm,mpdm,{hours},{},0,{positives},,\n", o.aa);
        aa_rows.push((hours, positives as f64 / o.aa as f64));
    }

    let mut curves: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for (t, &effect) in treatments.iter().zip(&truths) {
        println!("\n## A/B: mpdm against {t}, switchback (true effect {effect:+.3} s)");
        let mut curve = Vec::new();
        for &hours in &o.hours {
            let e =
                |i: u64| experiment(format!("ab-{i}"), ["mpdm", t], Unit::Switchback, &o, hours);
            let verdicts: Vec<Verdict> = (0..o.ab as u64)
                .into_par_iter()
                .map(|i| run_one(&w, &e(i), hours, o.offset + 9001 + i))
                .collect();
            let significant = verdicts.iter().filter(|v| v.significant).count();
            let agree = verdicts
                .iter()
                .filter(|v| v.significant && v.difference.signum() == effect.signum())
                .count();
            let wrong = significant - agree;
            println!(
                "{hours:>4} h: verdict agrees with the truth in {agree} of {} ({:.0}%), wrong sign \
                 and significant in {wrong}",
                o.ab,
                100.0 * agree as f64 / o.ab as f64
            );
            csv += &format!(
                "switchback,mpdm,{t},{hours},{},{effect},{significant},{agree},{wrong}\n",
                o.ab
            );
            curve.push((hours, agree as f64 / o.ab as f64));
        }
        curves.push((format!("mpdm vs {t}"), curve));
    }

    println!("\n## Negative control: mpdm against dcmrta/A, unit request (per decision)");
    for &hours in &o.hours {
        let e =
            |i: u64| experiment(format!("nc-{i}"), ["mpdm", "dcmrta/A"], Unit::Request, &o, hours);
        let n = (o.ab / 2).max(1);
        let verdicts: Vec<Verdict> = (0..n as u64)
            .into_par_iter()
            .map(|i| run_one(&w, &e(i), hours, o.offset + 9501 + i))
            .collect();
        let wrong_sign = verdicts.iter().filter(|v| v.difference > 0.0).count();
        let wrong_significant =
            verdicts.iter().filter(|v| v.significant && v.difference > 0.0).count();
        let warned = verdicts.iter().filter(|v| v.warned).count();
        let mean = verdicts.iter().map(|v| v.difference).sum::<f64>() / n as f64;
        println!(
            "{hours:>4} h: per-decision difference {mean:+.2} s on average (truth {:+.2} s); \
             wrong sign in {wrong_sign} of {n}, significant with the wrong sign in \
             {wrong_significant}; warning in {warned} of {n} reports",
            truths[0]
        );
        csv += &format!(
            "request,mpdm,dcmrta/A,{hours},{n},{},{},{},{wrong_significant}\n",
            truths[0],
            verdicts.iter().filter(|v| v.significant).count(),
            verdicts.iter().filter(|v| v.significant && v.difference < 0.0).count()
        );
    }
    if let Some(path) = &o.csv {
        std::fs::write(path, &csv).expect("the CSV is written");
        println!("\nwrote {path}");
    }
    if let Some(path) = &o.curve {
        std::fs::write(path, curve_csv(&curves, &aa_rows)).expect("the curve is written");
        println!("wrote {path} (draw it with `dcmrta plot curve {path} --out FILE.svg`)");
    }
    println!("\n{:.0} s in all", started.elapsed().as_secs_f64());
}

/// The power curves and the A/A false-positive rate against simulated hours, in the CSV form
/// `dcmrta plot curve` draws (first column the x axis, one column per series).
fn curve_csv(curves: &[(String, Vec<(f64, f64)>)], aa: &[(f64, f64)]) -> String {
    let mut text = String::from("simulated_hours");
    for (label, _) in curves {
        text += &format!(",agrees_{}", label.replace([' ', '/'], "_"));
    }
    text += ",aa_false_positive_rate\n";
    for (i, (hours, rate)) in aa.iter().enumerate() {
        text += &format!("{hours}");
        for (_, points) in curves {
            text += &format!(",{}", points.get(i).map_or(f64::NAN, |p| p.1));
        }
        text += &format!(",{rate}\n");
    }
    text
}
