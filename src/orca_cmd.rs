//! `dcmrta orca`: run an open-space ORCA scenario file and dump positions as CSV.

use std::time::Instant;

use dcmrta_orca::scenario::{CSV_HEADER, Scenario, ScenarioRun, write_csv_rows};
use dcmrta_orca::{Governor, Way};

use crate::args::OrcaArgs;
use crate::error::CliError;
use crate::{output, parallel};

pub fn run(a: &OrcaArgs) -> Result<(), CliError> {
    let text = std::fs::read_to_string(&a.scenario).map_err(CliError::io(&a.scenario))?;
    let mut scenario = Scenario::from_json(&text)
        .map_err(|e| CliError::Usage(format!("{}: {e}", a.scenario.display())))?;
    if a.no_speed_clamp {
        scenario.speed_clamp = false;
    }
    let every = a.every.max(1);
    let mut run =
        scenario.start().map_err(|e| CliError::Usage(format!("{}: {e}", a.scenario.display())))?;
    let mut csv = a.dump.as_ref().map(|_| String::from(CSV_HEADER));
    if let Some(out) = csv.as_mut() {
        let _ = write_csv_rows(out, 0, run.simulator());
    }
    // One pool for the whole run; one thread is the plain sequential step. With a pool, the
    // governor runs each step on it or on this thread, whichever recent steps say is faster
    // (a loaded machine can make the pool slower than one thread); results are identical.
    // A crowd too small to share out steps on one thread whatever the way: no pool, nothing to
    // govern.
    let shared = run.simulator().threads_for(a.threads) > 1;
    let pool = if shared { Some(parallel::pool(a.threads)?) } else { None };
    let mut governor = Governor::new();
    let start = Instant::now();
    let mut reached_at = None;
    let mut steps = |pool: Option<&rayon::ThreadPool>| {
        for step in 1..=a.steps {
            match pool {
                Some(pool) => {
                    let t = Instant::now();
                    match governor.next() {
                        Way::Pool => run.advance_in(pool),
                        Way::Caller => run.advance(),
                    }
                    governor.record(t.elapsed().as_secs_f64());
                }
                None => run.advance(),
            }
            if let Some(out) = csv.as_mut()
                && (step % every == 0 || step == a.steps)
            {
                let _ = write_csv_rows(out, step, run.simulator());
            }
            if reached_at.is_none()
                && at_goal(&run, a.goal_tolerance) == run.simulator().num_agents()
            {
                reached_at = Some(step);
            }
        }
    };
    // The loop itself runs on one of the pool's threads: each step's visit to the pool is
    // then a plain call, not a hand-off to the pool and back to this thread (two wake-ups per
    // step).
    match &pool {
        Some(p) => p.install(|| steps(Some(p))),
        None => steps(None),
    }
    let wall = start.elapsed().as_secs_f64();
    let sim = run.simulator();
    let n = sim.num_agents();
    // The deepest overlap between any two agents in the final state, as a fraction of the
    // smaller radius.
    let mut deepest: f64 = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            let r = sim.params(i).radius + sim.params(j).radius;
            let depth = r - (sim.position(i) - sim.position(j)).norm();
            deepest = deepest.max(depth / sim.params(i).radius.min(sim.params(j).radius));
        }
    }
    if let (Some(path), Some(text)) = (&a.dump, &csv) {
        std::fs::write(path, text).map_err(CliError::io(path))?;
    }
    output::print(&format!(
        "{n} agents, {} steps of {} s in {wall:.3} s ({:.2} M agent-steps/s, {} thread(s), \
         speed clamp {})\n\
         agents at their goals at the end: {} of {n}; all at their goals: {}\n\
         deepest overlap in the final state: {:.1}% of the radius\n{}",
        a.steps,
        sim.time_step(),
        (n * a.steps) as f64 / wall.max(1e-9) / 1e6,
        a.threads.max(1),
        if sim.speed_clamp() { "on" } else { "off" },
        at_goal(&run, a.goal_tolerance),
        match reached_at {
            Some(s) => format!("yes, from step {s}"),
            None => "no".into(),
        },
        100.0 * deepest.max(0.0),
        if a.threads > 1 && pool.is_none() {
            format!("{n} agents are too few to share out (512 or more): every step on one thread\n")
        } else if pool.is_some() {
            format!(
                "steps on the pool: {}, on one thread: {} ({} switches)\n",
                governor.pool_steps(),
                governor.caller_steps(),
                governor.switches()
            )
        } else {
            String::new()
        }
    ))
}

/// How many agents are within the tolerance (default: their own radius) of their goals.
fn at_goal(run: &ScenarioRun, tolerance: Option<f64>) -> usize {
    let sim = run.simulator();
    run.goals()
        .iter()
        .enumerate()
        .filter(|&(i, g)| (sim.position(i) - g).norm() <= tolerance.unwrap_or(sim.params(i).radius))
        .count()
}
