//! A/B experiments in process: one simulated fleet whose decisions are routed to arms exactly
//! as the service routes them (switchback windows of the simulated clock, fleets, robots,
//! requests), each decision's travel delay reported as its outcome, and the service's report
//! ([`dcmrta_stats::report::build_report`]) computed from that log. `dcmrta ab` runs the same
//! experiment through a running service; benches/ab_designs.rs runs hundreds of them to check
//! the designs against the whole-fleet truth.

use std::sync::Mutex;

use dcmrta_alloc::{AllocationRequest, Choice, Policy, PolicyError};
use dcmrta_api::Experiment;
use dcmrta_stats::assign::{Route, route};
use dcmrta_stats::report::{LoggedDecision, ReportInput, build_report};
use rand::RngCore;

use crate::config::SimError;
use crate::report::{DecisionRecord, Report};
use crate::trace::Observer;

/// A policy that hands every decision to one arm's policy, routed by the service's rule
/// ([`route`]).
struct Router<'a> {
    experiment: &'a Experiment,
    arms: &'a [&'a dyn Policy],
    fleet: &'a str,
    routed: Mutex<Vec<Route>>,
}

impl Policy for Router<'_> {
    fn name(&self) -> &str {
        "experiment"
    }

    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        rng: &mut dyn RngCore,
    ) -> Result<Choice, PolicyError> {
        let mut routed = self.routed.lock().unwrap_or_else(|p| p.into_inner());
        let robot = request.robots.get(request.free_robot).map_or(0, |r| r.id);
        // The service hashes a fresh decision UUID; a counter draws just as independently.
        let decision = format!("decision-{}", routed.len());
        let r = route(self.experiment, self.fleet, robot, &decision, request.time);
        routed.push(r);
        drop(routed);
        self.arms[r.arm].choose(request, rng)
    }

    fn cost(&self, robots: usize, tasks: usize) -> u64 {
        self.arms.iter().map(|p| p.cost(robots, tasks)).max().unwrap_or(0)
    }

    fn draws_randomness(&self) -> bool {
        self.arms.iter().any(|p| p.draws_randomness())
    }
}

/// Every decision's time and travel delay, in order.
#[derive(Default)]
struct Delays(Vec<(f64, f64)>);

impl Observer for Delays {
    fn decision(&mut self, d: &DecisionRecord) {
        self.0.push((d.time, d.ttd));
    }
}

/// One experiment over one simulated fleet.
#[derive(Debug, Clone)]
pub struct ExperimentRun {
    /// The run as a whole.
    pub run: Report,
    /// Every decision as the service would log it, its TTD reported as the outcome.
    pub log: Vec<LoggedDecision>,
    /// The experiment's report.
    pub report: dcmrta_api::Report,
}

/// Runs `experiment` over one fleet: `simulate` runs the simulator (event-driven or continuous)
/// with the policy and observer it is given; `arms` are the arms' policies in the experiment's
/// order; `fleet` is the fleet id the requests carry.
pub fn run_experiment<F>(
    experiment: &Experiment,
    arms: &[&dyn Policy],
    fleet: &str,
    simulate: F,
) -> Result<ExperimentRun, SimError>
where
    F: FnOnce(&dyn Policy, &mut dyn Observer) -> Result<Report, SimError>,
{
    if arms.len() != experiment.arms.len() {
        return Err(SimError::Config(format!(
            "{} policies for the {} arms of experiment '{}'",
            arms.len(),
            experiment.arms.len(),
            experiment.name
        )));
    }
    let router = Router { experiment, arms, fleet, routed: Mutex::new(Vec::new()) };
    let mut delays = Delays::default();
    let run = simulate(&router, &mut delays)?;
    let routed = router.routed.into_inner().unwrap_or_else(|p| p.into_inner());
    let log: Vec<LoggedDecision> = routed
        .iter()
        .zip(&delays.0)
        .map(|(r, &(time, ttd))| LoggedDecision {
            arm: experiment.arms[r.arm].policy.clone(),
            fleet: fleet.to_owned(),
            time_s: Some(time),
            window: r.window,
            analysed: r.analysed,
            ttd: Some(ttd),
        })
        .collect();
    let report = build_report(experiment, &ReportInput::from_log(&log));
    Ok(ExperimentRun { run, log, report })
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use dcmrta_alloc::Mpdm;
    use dcmrta_api::{Arm, Unit};
    use dcmrta_layout::builtin;
    use dcmrta_nav::{Connectivity, GridNav};
    use dcmrta_stats::assign::{switchback_arm, window_of};

    use super::*;
    use crate::{SimConfig, TaskMode, generate_tasks, simulate};

    /// A switchback experiment of `hours` simulated hours in `window_s` windows.
    pub(crate) fn switchback(name: &str, arms: &[&str], window_s: f64, planned: u64) -> Experiment {
        Experiment {
            name: name.to_owned(),
            arms: arms.iter().map(|p| Arm { policy: (*p).to_owned(), weight: 1 }).collect(),
            unit: Unit::Switchback,
            status: "running".to_owned(),
            window_s: Some(window_s),
            burn_in_s: Some(window_s / 6.0),
            planned_units: Some(planned),
            allow_interference: false,
            min_outcomes: 30,
            created_at_ms: 0,
            starts_at_ms: None,
            stops_at_ms: None,
            stopped_at_ms: None,
        }
    }

    /// An A/A experiment (MPDM in both arms) on layout A with 10 robots.
    fn a_a(seed: u64, tasks: usize, e: &Experiment) -> ExperimentRun {
        let layout = Arc::new(builtin("A").unwrap());
        let nav = GridNav::new(Arc::clone(&layout), Connectivity::Four);
        let stream = generate_tasks(&layout, TaskMode::Gaussian, tasks, seed).unwrap();
        let config = SimConfig { robots: 10, seed, ..SimConfig::default() };
        let (a, b) = (Mpdm, Mpdm);
        let arms: [&dyn Policy; 2] = [&a, &b];
        run_experiment(e, &arms, "sim", |policy, observer| {
            simulate(&layout, &nav, policy, &stream, &config, Some(observer))
        })
        .unwrap()
    }

    /// Decisions go where the service would send them: the window of the simulated clock, the
    /// balanced order, burn-in not analysed; the same seed gives the same report.
    #[test]
    fn switchback_runs_route_like_the_service_and_repeat() {
        let e = switchback("aa", &["a", "b"], 600.0, 3);
        let run = a_a(1, 2000, &e);
        assert_eq!(run.log.len(), run.run.decisions);
        for d in &run.log {
            let (w, analysed) = window_of(d.time_s.unwrap(), 600.0, 100.0);
            assert_eq!((d.window, d.analysed), (Some(w), analysed));
            let arm = switchback_arm("aa", "sim", w, &[1, 1]);
            assert_eq!(d.arm, ["a", "b"][arm]);
        }
        assert!(run.log.iter().any(|d| !d.analysed) && run.log.iter().any(|d| d.arm == "b"));
        assert!(run.report.horizon_reached, "{}", run.report.verdict);
        assert_eq!(run.report.arms[0].analysed_units, 3);
        let again = a_a(1, 2000, &e);
        assert_eq!(again.report, run.report);
    }

    /// The short A/A check (benches/ab_designs.rs runs 200): 20 switchback experiments of
    /// MPDM against itself, 6 windows of 10 minutes per arm each; at α = 0.05 a calibrated test
    /// calls about one winner. Deterministic: the count is a fact of these seeds, and more than
    /// 4 of 20 would have probability below 0.3% for a calibrated test.
    #[test]
    fn twenty_a_a_switchbacks_rarely_call_a_winner() {
        let mut winners = 0;
        for seed in 0..20 {
            let e = switchback(&format!("aa-{seed}"), &["a", "b"], 600.0, 6);
            let run = a_a(5000 + seed, 2500, &e);
            assert!(run.report.horizon_reached, "seed {seed}: {}", run.report.verdict);
            let c = &run.report.comparisons[0];
            assert!(c.df > 5.0 && c.df < 11.0, "df from 12 windows: {c:?}");
            if c.p_value < run.report.significance {
                winners += 1;
            }
        }
        assert!(winners <= 4, "{winners} of 20 A/A experiments called a winner");
    }
}
