//! The report of an A/B experiment, analysed at its unit of randomisation.
//!
//! - `switchback`: the unit is one complete window of one fleet (decisions in its burn-in are
//!   not analysed); its outcome is the window's mean TTD (the fleet's TTD per task) and its
//!   throughput (tasks assigned per hour).
//! - `fleet`: the unit is one fleet with at least `min_outcomes` outcomes.
//! - `robot`, `request`: the unit is one decision (biased when the arms share a fleet: the
//!   report says so).
//!
//! Each treatment is compared with the control (the first arm) by Welch's t test on the unit
//! means, degrees of freedom from the number of units, at a Bonferroni-corrected level, with
//! confidence intervals at that same level. `switchback` and `fleet` are fixed-horizon
//! designs: no verdict before every arm has `planned_units` units, and the test uses exactly
//! the first `planned_units` of each (in window order), so reading the report early or often
//! cannot change its verdict.

use std::collections::HashMap;

use dcmrta_api::{ArmReport, Comparison, Experiment, Report, Unit};

use crate::t::t_quantile;
use crate::welch::{Sample, welch};

/// Significance level of the report's verdict (before the Bonferroni correction).
pub const ALPHA: f64 = 0.05;
/// Power the report's detectable difference is stated at.
pub const POWER: f64 = 0.8;
/// Default units per arm of the fixed horizon (`planned_units`).
pub const DEFAULT_PLANNED_UNITS: u64 = 20;

/// One arm's outcomes as aggregated by the database.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmOutcomes {
    /// Arm (policy name).
    pub arm: String,
    /// Number of outcomes.
    pub n: i64,
    /// Mean TTD.
    pub mean: f64,
    /// Sum of squared deviations from `mean` (a second pass, so no cancellation).
    pub sum_sq_dev: f64,
}

/// One candidate unit of analysis as aggregated from the decision log: the analysed decisions
/// (burn-in excluded) of one window of one fleet (switchback) or of one fleet (fleet).
#[derive(Debug, Clone, PartialEq)]
pub struct UnitOutcomes {
    /// Arm (policy name).
    pub arm: String,
    /// Fleet id (empty when the requests carried none).
    pub fleet: String,
    /// Window index (switchback).
    pub window: Option<i64>,
    /// Analysed decisions.
    pub decisions: i64,
    /// Outcomes reported for them.
    pub outcomes: i64,
    /// Their mean TTD; `None` without outcomes.
    pub mean_ttd: Option<f64>,
    /// Earliest `time_s` of the decisions, if the requests carried it.
    pub first_s: Option<f64>,
    /// Latest `time_s` of the decisions, if the requests carried it.
    pub last_s: Option<f64>,
}

/// What [`build_report`] reads: per-arm decision counts and outcome moments (all designs),
/// the candidate units (switchback, fleet), and each fleet's clock, the latest `time_s` of
/// any of its decisions (switchback: a window is complete once the clock has passed its end).
#[derive(Debug, Clone, Default)]
pub struct ReportInput {
    /// Decisions logged per arm.
    pub decisions: HashMap<String, i64>,
    /// Outcome moments per arm.
    pub outcomes: Vec<ArmOutcomes>,
    /// Candidate units.
    pub units: Vec<UnitOutcomes>,
    /// Latest `time_s` per fleet.
    pub clocks: HashMap<String, f64>,
}

/// One decision as the decision log keeps it, for an experiment run in process:
/// [`ReportInput::from_log`] computes from these what the service's queries compute from its
/// tables.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedDecision {
    /// Arm (policy name).
    pub arm: String,
    /// Fleet id (empty for none).
    pub fleet: String,
    /// The request's clock, seconds.
    pub time_s: Option<f64>,
    /// Switchback window.
    pub window: Option<i64>,
    /// Outside a window's burn-in.
    pub analysed: bool,
    /// The reported outcome's TTD, if one was reported.
    pub ttd: Option<f64>,
}

impl ReportInput {
    /// The report's input from every logged decision of an experiment.
    pub fn from_log(log: &[LoggedDecision]) -> ReportInput {
        use std::collections::BTreeMap;
        let mut input = ReportInput::default();
        // Per arm: outcome count and sum, then the squared deviations in a second pass.
        let mut sums: BTreeMap<&str, (i64, f64)> = BTreeMap::new();
        let mut units: BTreeMap<(&str, &str, Option<i64>), UnitOutcomes> = BTreeMap::new();
        for d in log {
            *input.decisions.entry(d.arm.clone()).or_default() += 1;
            if let Some(t) = d.time_s {
                let clock = input.clocks.entry(d.fleet.clone()).or_insert(t);
                *clock = clock.max(t);
            }
            if let Some(ttd) = d.ttd {
                let s = sums.entry(&d.arm).or_default();
                s.0 += 1;
                s.1 += ttd;
            }
            if !d.analysed {
                continue;
            }
            let u = units.entry((&d.arm, &d.fleet, d.window)).or_insert_with(|| UnitOutcomes {
                arm: d.arm.clone(),
                fleet: d.fleet.clone(),
                window: d.window,
                decisions: 0,
                outcomes: 0,
                mean_ttd: None,
                first_s: None,
                last_s: None,
            });
            u.decisions += 1;
            if let Some(ttd) = d.ttd {
                // A running sum here, divided below.
                u.outcomes += 1;
                u.mean_ttd = Some(u.mean_ttd.unwrap_or(0.0) + ttd);
            }
            if let Some(t) = d.time_s {
                u.first_s = Some(u.first_s.map_or(t, |f| f.min(t)));
                u.last_s = Some(u.last_s.map_or(t, |l| l.max(t)));
            }
        }
        for (arm, (n, sum)) in sums {
            let mean = sum / n as f64;
            let sum_sq_dev = log
                .iter()
                .filter(|d| d.arm == arm)
                .filter_map(|d| d.ttd)
                .map(|t| (t - mean).powi(2))
                .sum();
            input.outcomes.push(ArmOutcomes { arm: arm.to_owned(), n, mean, sum_sq_dev });
        }
        input.units = units
            .into_values()
            .map(|mut u| {
                u.mean_ttd = u.mean_ttd.map(|sum| sum / u.outcomes as f64);
                u
            })
            .collect();
        input
    }
}

fn fmt_s(x: f64) -> String {
    format!("{x:.2}")
}

fn fmt_p(p: f64) -> String {
    if p < 0.001 { "p < 0.001".to_owned() } else { format!("p = {p:.3}") }
}

/// One arm's analysed units: their mean TTDs and throughputs.
#[derive(Default)]
struct ArmUnits {
    complete: u64,
    ttd: Vec<f64>,
    throughput: Vec<f64>,
}

/// The units of every arm that enter the test, in window (then fleet) order, at most
/// `planned` per arm.
fn analysed_units(e: &Experiment, input: &ReportInput, planned: u64) -> Vec<ArmUnits> {
    let mut units: Vec<&UnitOutcomes> = input
        .units
        .iter()
        .filter(|u| u.outcomes > 0 && u.mean_ttd.is_some_and(f64::is_finite))
        .filter(|u| match (e.unit, u.window, e.window_s) {
            (Unit::Switchback, Some(w), Some(len)) => {
                input.clocks.get(&u.fleet).is_some_and(|&clock| clock >= (w + 1) as f64 * len)
            }
            (Unit::Fleet, ..) => u.outcomes >= i64::try_from(e.min_outcomes).unwrap_or(i64::MAX),
            _ => false,
        })
        .collect();
    units.sort_by(|a, b| a.window.cmp(&b.window).then_with(|| a.fleet.cmp(&b.fleet)));
    let analysed_s = e.window_s.map(|w| w - e.burn_in_s.unwrap_or(0.0));
    let mut arms: Vec<ArmUnits> = e.arms.iter().map(|_| ArmUnits::default()).collect();
    for u in units {
        let Some(i) = e.arms.iter().position(|a| a.policy == u.arm) else { continue };
        let arm = &mut arms[i];
        arm.complete += 1;
        if arm.ttd.len() as u64 >= planned {
            continue;
        }
        arm.ttd.push(u.mean_ttd.unwrap_or(0.0));
        let span = match e.unit {
            Unit::Switchback => analysed_s,
            _ => u.first_s.zip(u.last_s).map(|(a, b)| b - a),
        };
        if let Some(span) = span.filter(|s| *s > 0.0) {
            arm.throughput.push(u.decisions as f64 * 3600.0 / span);
        }
    }
    arms
}

/// Welch's comparison of `t` against `c` on `metric` at `significance`.
fn compare(
    metric: &str,
    (control, c): (&str, &Sample),
    (treatment, t): (&str, &Sample),
    significance: f64,
) -> Option<Comparison> {
    let w = welch(c, t)?;
    let half = t_quantile(1.0 - significance / 2.0, w.df) * w.se;
    Some(Comparison {
        metric: metric.to_owned(),
        control: control.to_owned(),
        treatment: treatment.to_owned(),
        difference: w.difference,
        relative: w.difference / c.mean,
        ci: [w.difference - half, w.difference + half],
        confidence: 1.0 - significance,
        t: w.t,
        df: w.df,
        p_value: w.p_value,
    })
}

/// The smallest TTD difference Welch's test at `significance` detects with [`POWER`] given
/// `planned` units per arm and the units' spread seen so far (the arms' variances pooled).
fn detectable(samples: &[Sample], planned: u64, significance: f64) -> Option<f64> {
    let spread: Vec<f64> = samples.iter().filter(|s| s.n >= 2).map(|s| s.var).collect();
    if spread.len() < 2 || planned < 2 {
        return None;
    }
    let var = spread.iter().sum::<f64>() / spread.len() as f64;
    let df = 2.0 * (planned as f64 - 1.0);
    let z = t_quantile(1.0 - significance / 2.0, df) + t_quantile(POWER, df);
    Some(z * (2.0 * var / planned as f64).sqrt())
}

fn design_sentence(e: &Experiment, planned: u64) -> String {
    let blocks = e.arms.iter().map(|a| a.weight).sum::<u32>();
    match e.unit {
        Unit::Switchback => format!(
            "switchback: the whole fleet runs one arm per {} s window of its clock (blocks of {} \
             windows, each arm `weight` times in a seeded random order); the first {} s of \
             every window are burn-in, not analysed. Unit of analysis: one complete window; \
             Welch's t test on the window means, degrees of freedom from the number of \
             windows; fixed horizon of {planned} windows per arm.",
            e.window_s.unwrap_or(0.0),
            blocks,
            e.burn_in_s.unwrap_or(0.0),
        ),
        Unit::Fleet => format!(
            "cluster randomisation: every fleet runs one arm, by the hash of its id. Unit of \
             analysis: one fleet with at least {} outcomes; Welch's t test on the fleet means, \
             degrees of freedom from the number of fleets; fixed horizon of {planned} fleets \
             per arm.",
            e.min_outcomes
        ),
        Unit::Robot | Unit::Request => format!(
            "per-{} randomisation: every {} is assigned on its own. Unit of analysis: one \
             decision; Welch's t test on the decisions' TTDs; no verdict below {} outcomes per \
             arm.",
            e.unit,
            if e.unit == Unit::Robot { "robot" } else { "decision" },
            e.min_outcomes
        ),
    }
}

/// The report from what the decision log holds.
pub fn build_report(e: &Experiment, input: &ReportInput) -> Report {
    let comparisons_wanted = e.arms.len().saturating_sub(1).max(1);
    let significance = ALPHA / comparisons_wanted as f64;
    let per_decision = e.unit.interferes();
    let planned = e.planned_units.unwrap_or(DEFAULT_PLANNED_UNITS);
    let moments: Vec<Option<Sample>> = e
        .arms
        .iter()
        .map(|a| {
            input.outcomes.iter().find(|o| o.arm == a.policy).map(|o| {
                Sample::from_moments(u64::try_from(o.n).unwrap_or(0), o.mean, o.sum_sq_dev)
            })
        })
        .collect();
    let units = if per_decision { Vec::new() } else { analysed_units(e, input, planned) };
    // The samples the test runs on: decisions (robot, request) or unit means.
    let ttd: Vec<Sample> = if per_decision {
        moments.iter().map(|m| m.unwrap_or(Sample { n: 0, mean: 0.0, var: 0.0 })).collect()
    } else {
        units.iter().map(|u| Sample::of(&u.ttd)).collect()
    };
    let throughput: Vec<Sample> = units.iter().map(|u| Sample::of(&u.throughput)).collect();
    let arms: Vec<ArmReport> = e
        .arms
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let m = moments[i];
            let s = ttd[i];
            ArmReport {
                policy: a.policy.clone(),
                weight: a.weight,
                decisions: input
                    .decisions
                    .get(&a.policy)
                    .map_or(0, |&n| u64::try_from(n).unwrap_or(0)),
                outcomes: m.map_or(0, |m| m.n),
                mean_ttd: m.filter(|m| m.n > 0).map(|m| m.mean),
                sd_ttd: m.filter(|m| m.n > 1).map(|m| m.var.sqrt()),
                ci95: m.and_then(|m| m.ci95_half_width().map(|h| [m.mean - h, m.mean + h])),
                units: if per_decision { s.n } else { units[i].complete },
                analysed_units: s.n,
                unit_mean_ttd: (s.n > 0).then_some(s.mean),
                unit_sd_ttd: (s.n > 1).then(|| s.var.sqrt()),
                throughput_per_h: throughput.get(i).filter(|t| t.n > 0).map(|t| t.mean),
            }
        })
        .collect();
    let control = e.arms[0].policy.as_str();
    let pairs = |samples: &[Sample], metric: &str| -> Vec<Comparison> {
        (1..e.arms.len())
            .filter_map(|i| {
                compare(
                    metric,
                    (control, samples.first()?),
                    (&e.arms[i].policy, samples.get(i)?),
                    significance,
                )
            })
            .collect()
    };
    let comparisons = pairs(&ttd, "ttd");
    let throughput_comparisons =
        if per_decision { Vec::new() } else { pairs(&throughput, "throughput") };
    let detectable_difference =
        if per_decision { None } else { detectable(&ttd, planned, significance) };
    let short: Vec<&ArmReport> = arms
        .iter()
        .filter(
            |a| if per_decision { a.outcomes < e.min_outcomes } else { a.analysed_units < planned },
        )
        .collect();
    let horizon_reached = short.is_empty();
    let unit_word = match e.unit {
        Unit::Switchback => "windows",
        Unit::Fleet => "fleets",
        _ => "outcomes",
    };
    let counts = arms
        .iter()
        .map(|a| format!("{}: {}", a.policy, a.analysed_units))
        .collect::<Vec<_>>()
        .join(", ");
    let power = detectable_difference.map(|d| {
        format!(
            " At {planned} {unit_word} per arm the test detects a TTD difference of {} s with \
             {:.0}% power (from the spread of the {unit_word} seen so far).",
            fmt_s(d),
            POWER * 100.0
        )
    });
    let verdict = if !horizon_reached {
        let needed = if per_decision { e.min_outcomes } else { planned };
        let mut v = format!(
            "No verdict yet: {} {} fewer than the {needed} {unit_word} per arm needed ({counts}).",
            short.iter().map(|a| a.policy.as_str()).collect::<Vec<_>>().join(", "),
            if short.len() == 1 { "has" } else { "have" },
        );
        if !per_decision {
            v += " This is a fixed-horizon test: no winner is called before the horizon, so \
                  reading the report early changes nothing.";
        }
        v + power.as_deref().unwrap_or("")
    } else if comparisons.len() < e.arms.len() - 1 {
        format!("No comparison is possible: an arm's {unit_word} have no spread.")
    } else {
        let mut v = comparisons
            .iter()
            .map(|c| {
                let ci = format!(
                    "{} s ({:+.1}%, {:.1}% CI {} to {} s, {}, df {:.1})",
                    fmt_s(c.difference),
                    c.relative * 100.0,
                    c.confidence * 100.0,
                    fmt_s(c.ci[0]),
                    fmt_s(c.ci[1]),
                    fmt_p(c.p_value),
                    c.df
                );
                if c.p_value < significance {
                    let better =
                        if c.difference < 0.0 { "lower (better)" } else { "higher (worse)" };
                    format!("{} has a {better} mean TTD than {}: {ci}.", c.treatment, c.control)
                } else {
                    format!(
                        "No significant difference between {} and {}: {ci}.",
                        c.treatment, c.control
                    )
                }
            })
            .collect::<Vec<_>>()
            .join(" ");
        if !per_decision {
            v += &format!(" Analysed: {counts} {unit_word}.");
            v += power.as_deref().unwrap_or("");
        }
        v
    };
    let warning = per_decision.then(|| {
        format!(
            "Biased under interference: with unit `{}` the arms share one fleet and one queue, so \
             each arm's decisions change what the other's robots can take next, and the \
             per-decision TTD credits one arm with the other's effect (it favours greedy \
             choices). Trust it only for policies that do not interact; compare fleet policies \
             with unit `switchback` or `fleet`.",
            e.unit
        )
    });
    Report {
        experiment: e.name.clone(),
        status: e.status.clone(),
        unit: e.unit,
        design: design_sentence(e, planned),
        unit_of_analysis: match e.unit {
            Unit::Switchback => "window",
            Unit::Fleet => "fleet",
            _ => "decision",
        }
        .to_owned(),
        planned_units: (!per_decision).then_some(planned),
        horizon_reached,
        min_outcomes: e.min_outcomes,
        significance,
        arms,
        comparisons,
        throughput: throughput_comparisons,
        detectable_difference,
        warning,
        verdict,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use dcmrta_api::{Arm, Unit};

    fn arms(weights: &[u32]) -> Vec<Arm> {
        weights
            .iter()
            .enumerate()
            .map(|(i, &w)| Arm { policy: format!("p{i}"), weight: w })
            .collect()
    }

    fn experiment(arms: Vec<Arm>, unit: Unit, min_outcomes: u64) -> Experiment {
        let switchback = unit == Unit::Switchback;
        Experiment {
            name: "e".into(),
            arms,
            unit,
            status: "running".into(),
            window_s: switchback.then_some(600.0),
            burn_in_s: switchback.then_some(100.0),
            planned_units: (!unit.interferes()).then_some(4),
            allow_interference: unit.interferes(),
            min_outcomes,
            created_at_ms: 0,
            starts_at_ms: None,
            stops_at_ms: None,
            stopped_at_ms: None,
        }
    }

    fn moments(arm: &str, n: i64, mean: f64, sd: f64) -> ArmOutcomes {
        ArmOutcomes { arm: arm.into(), n, mean, sum_sq_dev: sd * sd * (n - 1) as f64 }
    }

    fn per_decision(outcomes: Vec<ArmOutcomes>) -> ReportInput {
        let decisions = outcomes.iter().map(|o| (o.arm.clone(), o.n)).collect();
        ReportInput { decisions, outcomes, ..ReportInput::default() }
    }

    /// Three arms per request: two comparisons, each at 0.05 / 2 with intervals at 97.5%; one
    /// clear, one not; the interference warning on every such report.
    #[test]
    fn per_decision_reports_adjust_intervals_warn_and_refuse_small_samples() {
        let e = experiment(arms(&[1, 1, 1]), Unit::Request, 30);
        let input = per_decision(vec![
            moments("p0", 100, 10.0, 3.0),
            moments("p1", 100, 8.0, 3.0),
            moments("p2", 100, 9.7, 3.0),
        ]);
        let r = build_report(&e, &input);
        assert_eq!(r.significance, 0.025);
        assert_eq!(r.comparisons.len(), 2);
        let c = &r.comparisons[0];
        assert!((c.difference + 2.0).abs() < 1e-12 && c.p_value < 1e-4, "{c:?}");
        assert_eq!(c.confidence, 0.975);
        // t(0.9875, 198) · √(0.09 + 0.09): the interval at the test's own level.
        let half = (c.ci[1] - c.ci[0]) / 2.0;
        assert!((half - t_quantile(0.9875, c.df) * 0.18f64.sqrt()).abs() < 1e-12, "{c:?}");
        assert!(half > 1.972 * 0.18f64.sqrt(), "wider than the 95% interval");
        assert!(r.comparisons[1].p_value > 0.025, "{:?}", r.comparisons[1]);
        assert!(r.verdict.starts_with("p1 has a lower (better) mean TTD than p0"), "{}", r.verdict);
        assert!(r.verdict.contains("No significant difference between p2 and p0"), "{}", r.verdict);
        assert!(r.warning.as_deref().unwrap().starts_with("Biased under interference"));
        let ci = r.arms[0].ci95.unwrap();
        assert!(
            (ci[1] - ci[0] - 2.0 * 1.984_217 * 0.3).abs() < 1e-5,
            "t(0.975, 99) · sd/√n: {ci:?}"
        );
        // Below the minimum sample the verdict refuses, whatever the p-value.
        let two = per_decision(input.outcomes[..2].to_vec());
        let r = build_report(&experiment(arms(&[1, 1]), Unit::Robot, 200), &two);
        assert!(r.verdict.starts_with("No verdict yet"), "{}", r.verdict);
        assert!(!r.horizon_reached);
        assert_eq!(r.comparisons.len(), 1, "the numbers are still shown");
        // No outcomes at all.
        let e = experiment(arms(&[1, 1]), Unit::Request, 30);
        let r = build_report(&e, &ReportInput::default());
        assert!(r.comparisons.is_empty() && r.arms[0].mean_ttd.is_none());
        // No spread in either arm: nothing to test.
        let flat = per_decision(vec![moments("p0", 40, 5.0, 0.0), moments("p1", 40, 5.0, 0.0)]);
        let r = build_report(&e, &flat);
        assert!(r.verdict.starts_with("No comparison is possible"), "{}", r.verdict);
    }

    fn window(arm: usize, w: i64, decisions: i64, ttd: f64) -> UnitOutcomes {
        UnitOutcomes {
            arm: format!("p{arm}"),
            fleet: "f".into(),
            window: Some(w),
            decisions,
            outcomes: decisions,
            mean_ttd: Some(ttd),
            first_s: None,
            last_s: None,
        }
    }

    /// Switchback: complete windows only, the first 4 per arm, Welch on window means with df
    /// from the windows, throughput per hour of analysed time, no verdict before the horizon.
    #[test]
    fn switchback_reports_test_window_means_at_a_fixed_horizon() {
        let e = experiment(arms(&[1, 1]), Unit::Switchback, 30);
        let ttd0 = [10.0, 11.0, 10.5, 11.5, 30.0];
        let ttd1 = [8.0, 8.5, 9.0, 9.5];
        let mut units = Vec::new();
        for (i, t) in ttd0.iter().enumerate() {
            units.push(window(0, 2 * i as i64, 50 + i as i64, *t));
        }
        for (i, t) in ttd1.iter().enumerate() {
            units.push(window(1, 2 * i as i64 + 1, 60 + 2 * i as i64, *t));
        }
        // Window 9 is open (the clock is at 5900 s < 6000 s): not counted.
        units.push(window(1, 9, 60, 1.0));
        let input = ReportInput {
            decisions: HashMap::from([("p0".into(), 260), ("p1".into(), 300)]),
            outcomes: vec![moments("p0", 250, 14.0, 5.0), moments("p1", 300, 8.6, 4.0)],
            units,
            clocks: HashMap::from([("f".into(), 5900.0)]),
        };
        let r = build_report(&e, &input);
        assert!(r.horizon_reached, "{}", r.verdict);
        assert_eq!(
            (r.arms[0].units, r.arms[0].analysed_units),
            (5, 4),
            "window 8 is past the horizon"
        );
        assert_eq!((r.arms[1].units, r.arms[1].analysed_units), (4, 4), "window 9 is open");
        assert_eq!(r.arms[0].unit_mean_ttd, Some(10.75));
        let c = &r.comparisons[0];
        assert!((c.difference + 2.0).abs() < 1e-12, "{c:?}");
        let w = welch(&Sample::of(&ttd0[..4]), &Sample::of(&ttd1)).unwrap();
        assert_eq!((c.df, c.p_value), (w.df, w.p_value));
        assert!(c.df < 7.0, "df from 8 windows, not from 500 decisions: {c:?}");
        // 50..=53 decisions over 500 analysed seconds: 370.8 per hour on average; 63 for p1.
        assert!((r.arms[0].throughput_per_h.unwrap() - 51.5 * 7.2).abs() < 1e-9, "{r:?}");
        assert!((r.throughput[0].difference - 11.5 * 7.2).abs() < 1e-9, "{r:?}");
        assert_eq!(r.throughput[0].metric, "throughput");
        assert!(r.verdict.starts_with("p1 has a lower (better) mean TTD than p0"), "{}", r.verdict);
        assert!(r.detectable_difference.is_some());
        assert!(r.warning.is_none());
        // One window short of the horizon: the same numbers, no verdict.
        let mut early = input.clone();
        early.clocks.insert("f".into(), 4700.0);
        let r = build_report(&e, &early);
        assert!(!r.horizon_reached);
        assert!(
            r.verdict.starts_with("No verdict yet: p1 has fewer than the 4 windows"),
            "{}",
            r.verdict
        );
        assert!(r.verdict.contains("fixed-horizon"), "{}", r.verdict);
    }

    /// Fleet: one unit per fleet with enough outcomes, throughput from its clock span.
    #[test]
    fn cluster_reports_test_fleet_means() {
        let e = experiment(arms(&[1, 1]), Unit::Fleet, 10);
        let fleet = |arm: usize, name: &str, outcomes: i64, ttd: f64| UnitOutcomes {
            arm: format!("p{arm}"),
            fleet: name.into(),
            window: None,
            decisions: outcomes,
            outcomes,
            mean_ttd: Some(ttd),
            first_s: Some(0.0),
            last_s: Some(3600.0),
        };
        let units = vec![
            fleet(0, "a", 100, 12.0),
            fleet(0, "b", 100, 13.0),
            fleet(0, "c", 100, 12.5),
            fleet(0, "d", 100, 13.5),
            fleet(0, "tiny", 5, 99.0),
            fleet(1, "e", 100, 14.0),
            fleet(1, "f", 100, 15.0),
            fleet(1, "g", 100, 14.5),
            fleet(1, "h", 100, 15.5),
        ];
        let input = ReportInput { units, ..ReportInput::default() };
        let r = build_report(&e, &input);
        assert_eq!(r.arms[0].units, 4, "a fleet below min_outcomes is not a unit");
        assert_eq!(r.unit_of_analysis, "fleet");
        assert_eq!(r.arms[0].throughput_per_h, Some(100.0));
        assert!((r.comparisons[0].difference - 2.0).abs() < 1e-12);
        assert!(r.verdict.starts_with("p1 has a higher (worse) mean TTD than p0"), "{}", r.verdict);
    }
}
