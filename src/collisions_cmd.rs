//! `dcmrta collisions`: the paper's Table III — robot–robot collisions per run when robots
//! follow A* paths without avoidance and with ORCA, per layout, mean ± 95% CI over seeds.

use std::time::Instant;

use dcmrta_sim::NoiseModel;
use dcmrta_sim::stats::Summary;

use crate::args::{CollisionArgs, RunArgs};
use crate::error::CliError;
use crate::table_cmd::Row;
use crate::{output, parallel, resolve};

const MODES: [(&str, &str); 2] = [("astar-continuous", "A* (no avoidance)"), ("orca", "A*+ORCA")];

pub fn run(a: &CollisionArgs) -> Result<(), CliError> {
    let seeds = resolve::seeds(&a.seeds)?;
    let policy = resolve::Allocator::Policy(resolve::policy(&a.policy)?.into());
    if a.robots == 0 {
        return Err(CliError::Usage("--robots must be at least 1".into()));
    }
    let run =
        RunArgs { tasks: a.tasks, queue: a.queue, task_mode: a.task_mode, noise: NoiseModel::None };
    // rows[mode][layout]
    let rows: Vec<Vec<Row>> = MODES
        .iter()
        .map(|(nav, _)| a.layouts.iter().map(|l| Row::new(l, nav)).collect::<Result<Vec<_>, _>>())
        .collect::<Result<_, _>>()?;
    let mut jobs: Vec<(usize, usize, u64)> = Vec::new();
    for m in 0..MODES.len() {
        for l in 0..a.layouts.len() {
            jobs.extend(seeds.iter().map(|&s| (m, l, s)));
        }
    }
    let threads = parallel::threads(a.jobs);
    let start = Instant::now();
    let reports = parallel::run(&jobs, threads, |&(m, l, seed)| {
        rows[m][l].run(&policy, a.robots, seed, &run)
    })?;
    let wall = start.elapsed().as_secs_f64();

    let stat = |m: usize, l: usize, f: &dyn Fn(&dcmrta_sim::MotionStats) -> f64| {
        let v: Vec<f64> = jobs
            .iter()
            .zip(&reports)
            .filter(|((jm, jl, _), _)| *jm == m && *jl == l)
            .map(|(_, r)| f(r.motion.as_ref().expect("continuous modes report motion")))
            .collect();
        Summary::of(&v).expect("seeds are non-empty")
    };
    let fmt = |s: Summary| match s.ci95 {
        Some(ci) => format!("{:.1} ± {:.1}", s.mean, ci),
        None => format!("{:.1}", s.mean),
    };
    let robot = |m: &dcmrta_sim::MotionStats| m.robot_collisions as f64;
    let wall_hits = |m: &dcmrta_sim::MotionStats| m.wall_collisions as f64;
    let incomplete =
        reports.iter().filter(|r| r.motion.as_ref().is_some_and(|m| m.incomplete)).count();
    let mut text = String::new();
    if a.csv {
        text += "navigation,layout,seeds,robot_collisions_mean,robot_collisions_ci95,wall_collisions_mean,wall_collisions_ci95\n";
        for (m, (nav, _)) in MODES.iter().enumerate() {
            for (l, name) in a.layouts.iter().enumerate() {
                let (r, w) = (stat(m, l, &robot), stat(m, l, &wall_hits));
                let ci = |s: Summary| s.ci95.map_or(String::new(), |c| format!("{c:.4}"));
                text += &format!(
                    "{nav},{name},{},{:.4},{},{:.4},{}\n",
                    seeds.len(),
                    r.mean,
                    ci(r),
                    w.mean,
                    ci(w)
                );
            }
        }
    } else {
        for (title, f) in [
            ("Robot–robot collisions", &robot as &dyn Fn(&_) -> f64),
            ("Robot–wall contacts", &wall_hits),
        ] {
            text += &format!(
                "| {title} | {} |\n|---|{}\n",
                a.layouts.join(" | "),
                "---|".repeat(a.layouts.len())
            );
            for (m, (_, label)) in MODES.iter().enumerate() {
                let cells: Vec<String> = (0..a.layouts.len()).map(|l| fmt(stat(m, l, f))).collect();
                text += &format!("| {label} | {} |\n", cells.join(" | "));
            }
            text += "\n";
        }
        text += &format!(
            "Per run of {} robots and {} tasks ({} policy), mean ± 95% CI over {} seed(s). A collision is a pair \
             of robots overlapping by more than 1% of the radius, counted once per contiguous overlap.\n",
            a.robots,
            a.tasks,
            a.policy,
            seeds.len()
        );
        if incomplete > 0 {
            text += &format!("WARNING: {incomplete} run(s) hit the simulated-time cap.\n");
        }
    }
    output::print(&text)?;
    eprintln!("{} runs on {threads} threads in {wall:.2} s", jobs.len());
    Ok(())
}
