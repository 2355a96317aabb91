//! The report of an A/B experiment from per-arm decision counts and outcome moments: each
//! arm's mean TTD with its 95% CI, Welch's test of every treatment against the control (the
//! first arm) at a Bonferroni-corrected level, and a verdict in words.

use std::collections::HashMap;

use dcmrta_api::{ArmReport, Comparison, Experiment, Report};

use crate::welch::{Sample, welch};

/// Significance level of the report's verdict (before the Bonferroni correction).
pub const ALPHA: f64 = 0.05;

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

fn fmt_s(x: f64) -> String {
    format!("{x:.2}")
}

fn fmt_p(p: f64) -> String {
    if p < 0.001 { "p < 0.001".to_owned() } else { format!("p = {p:.3}") }
}

/// The report from the per-arm counts and outcome moments.
pub fn build_report(
    e: &Experiment,
    decisions: &HashMap<String, i64>,
    outcomes: &[ArmOutcomes],
) -> Report {
    let samples: Vec<Option<Sample>> = e
        .arms
        .iter()
        .map(|a| {
            outcomes.iter().find(|o| o.arm == a.policy).map(|o| {
                Sample::from_moments(u64::try_from(o.n).unwrap_or(0), o.mean, o.sum_sq_dev)
            })
        })
        .collect();
    let arms: Vec<ArmReport> = e
        .arms
        .iter()
        .zip(&samples)
        .map(|(a, s)| ArmReport {
            policy: a.policy.clone(),
            weight: a.weight,
            decisions: decisions.get(&a.policy).map_or(0, |&n| u64::try_from(n).unwrap_or(0)),
            outcomes: s.map_or(0, |s| s.n),
            mean_ttd: s.filter(|s| s.n > 0).map(|s| s.mean),
            sd_ttd: s.filter(|s| s.n > 1).map(|s| s.var.sqrt()),
            ci95: s.and_then(|s| s.ci95_half_width().map(|h| [s.mean - h, s.mean + h])),
        })
        .collect();
    let comparisons_wanted = e.arms.len().saturating_sub(1).max(1);
    let significance = ALPHA / comparisons_wanted as f64;
    let control = samples[0];
    let mut comparisons = Vec::new();
    for (i, s) in samples.iter().enumerate().skip(1) {
        if let (Some(c), Some(s)) = (control, s)
            && let Some(w) = welch(&c, s)
        {
            comparisons.push(Comparison {
                control: e.arms[0].policy.clone(),
                treatment: e.arms[i].policy.clone(),
                difference: w.difference,
                ci95: [w.difference - w.ci95_half_width, w.difference + w.ci95_half_width],
                t: w.t,
                df: w.df,
                p_value: w.p_value,
            });
        }
    }
    let short: Vec<&ArmReport> = arms.iter().filter(|a| a.outcomes < e.min_outcomes).collect();
    let verdict = if !short.is_empty() {
        format!(
            "Not enough data to call a winner: {} {} fewer than the {} outcomes per arm needed ({}).",
            short.iter().map(|a| a.policy.as_str()).collect::<Vec<_>>().join(", "),
            if short.len() == 1 { "has" } else { "have" },
            e.min_outcomes,
            arms.iter()
                .map(|a| format!("{}: {}", a.policy, a.outcomes))
                .collect::<Vec<_>>()
                .join(", ")
        )
    } else if comparisons.len() < e.arms.len() - 1 {
        "No comparison is possible: an arm's TTDs have no spread.".to_owned()
    } else {
        comparisons
            .iter()
            .map(|c| {
                let ci = format!(
                    "{} s (95% CI {} to {} s, {})",
                    fmt_s(c.difference),
                    fmt_s(c.ci95[0]),
                    fmt_s(c.ci95[1]),
                    fmt_p(c.p_value)
                );
                if c.p_value < significance {
                    let better =
                        if c.difference < 0.0 { "lower (better)" } else { "higher (worse)" };
                    format!("{} has a {better} mean TTD than {}: {ci}.", c.treatment, c.control)
                } else {
                    format!(
                        "No significant difference between {} and {}: {ci}; keep collecting or \
                         accept that they perform alike.",
                        c.treatment, c.control
                    )
                }
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    Report {
        experiment: e.name.clone(),
        status: e.status.clone(),
        min_outcomes: e.min_outcomes,
        significance,
        arms,
        comparisons,
        verdict,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arms(weights: &[u32]) -> Vec<Arm> {
        weights
            .iter()
            .enumerate()
            .map(|(i, &w)| Arm { policy: format!("p{i}"), weight: w })
            .collect()
    }

    use dcmrta_api::{Arm, Unit};

    fn experiment(arms: Vec<Arm>, min_outcomes: u64) -> Experiment {
        Experiment {
            name: "e".into(),
            arms,
            unit: Unit::Request,
            status: "running".into(),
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

    /// Three arms: two comparisons, each at 0.05 / 2; one clear, one not.
    #[test]
    fn reports_correct_for_several_comparisons_and_refuse_small_samples() {
        let e = experiment(arms(&[1, 1, 1]), 30);
        let decisions = HashMap::from([("p0".to_owned(), 100), ("p1".to_owned(), 100)]);
        let outcomes = [
            moments("p0", 100, 10.0, 3.0),
            moments("p1", 100, 8.0, 3.0),
            moments("p2", 100, 9.7, 3.0),
        ];
        let r = build_report(&e, &decisions, &outcomes);
        assert_eq!(r.significance, 0.025);
        assert_eq!(r.comparisons.len(), 2);
        assert_eq!(r.arms[2].decisions, 0, "no decision rows for p2");
        let c = &r.comparisons[0];
        assert!((c.difference + 2.0).abs() < 1e-12 && c.p_value < 1e-4, "{c:?}");
        assert!(r.comparisons[1].p_value > 0.025, "{:?}", r.comparisons[1]);
        assert!(r.verdict.starts_with("p1 has a lower (better) mean TTD than p0"), "{}", r.verdict);
        assert!(r.verdict.contains("No significant difference between p2 and p0"), "{}", r.verdict);
        let ci = r.arms[0].ci95.unwrap();
        assert!(
            (ci[1] - ci[0] - 2.0 * 1.984_217 * 0.3).abs() < 1e-5,
            "t(0.975, 99) · sd/√n: {ci:?}"
        );
        // Below the minimum sample the verdict refuses, whatever the p-value.
        let r = build_report(&experiment(arms(&[1, 1]), 200), &decisions, &outcomes[..2]);
        assert!(r.verdict.starts_with("Not enough data"), "{}", r.verdict);
        assert_eq!(r.comparisons.len(), 1, "the numbers are still shown");
        // No outcomes at all.
        let r = build_report(&experiment(arms(&[1, 1]), 30), &HashMap::new(), &[]);
        assert!(r.comparisons.is_empty() && r.arms[0].mean_ttd.is_none());
        // No spread in either arm: nothing to test.
        let flat = [moments("p0", 40, 5.0, 0.0), moments("p1", 40, 5.0, 0.0)];
        let r = build_report(&experiment(arms(&[1, 1]), 30), &decisions, &flat);
        assert!(r.verdict.starts_with("No comparison is possible"), "{}", r.verdict);
    }
}
