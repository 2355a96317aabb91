//! Paper-style comparison tables (the DC-MRTA paper's Table I): a grid of runs — rows ×
//! robot counts × policies × seeds — aggregated into mean total TTD ± 95% CI per cell, with the
//! candidate policy's % improvement over each other policy.
//!
//! Runs for one seed share the task stream and robot starts across policies, so the
//! improvement is computed per seed (a paired comparison) and its mean and CI are reported.
//! Running the jobs is the caller's business (the CLI spreads them over threads); this module
//! only enumerates and aggregates, so a table is the same however the jobs were scheduled.

use serde::Serialize;

use crate::rollout::Rollout;
use crate::stats::Summary;

/// One table row: a label, the layout to run on and the navigation metric.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowSpec {
    /// Row label (`Direct`, `A`, ...).
    pub label: String,
    /// Layout name (a built-in name or a file).
    pub layout: String,
    /// Navigation metric (`direct`, `astar`, `astar8`).
    pub nav: String,
}

/// What to run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TableSpec {
    /// Rows, in order.
    pub rows: Vec<RowSpec>,
    /// Robot counts; each row is run at each.
    pub robots: Vec<usize>,
    /// Policy names, one column each.
    pub policies: Vec<String>,
    /// Index into `policies` of the policy whose improvement is reported.
    pub candidate: usize,
    /// Seeds; each cell is the mean over these.
    pub seeds: Vec<u64>,
    /// Tasks per run.
    pub tasks: usize,
    /// Visible queue length.
    pub queue: usize,
}

/// One run of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Job {
    /// Index into [`TableSpec::rows`].
    pub row: usize,
    /// Robot count.
    pub robots: usize,
    /// Index into [`TableSpec::policies`].
    pub policy: usize,
    /// Seed.
    pub seed: u64,
}

impl TableSpec {
    /// The paper's Table I: `Direct` (the obstacle-free 64×64 layout with the direct metric)
    /// and layouts A–E with metric `nav`.
    pub fn paper_table1(
        nav: &str,
        robots: Vec<usize>,
        policies: Vec<String>,
        seeds: Vec<u64>,
        tasks: usize,
        queue: usize,
    ) -> Self {
        let mut rows =
            vec![RowSpec { label: "Direct".into(), layout: "direct".into(), nav: "direct".into() }];
        rows.extend(["A", "B", "C", "D", "E"].map(|l| RowSpec {
            label: l.into(),
            layout: l.into(),
            nav: nav.into(),
        }));
        let candidate = policies.len().saturating_sub(1);
        Self { rows, robots, policies, candidate, seeds, tasks, queue }
    }

    /// Every run, in a fixed order (row, robots, seed, policy).
    pub fn jobs(&self) -> Vec<Job> {
        let mut jobs = Vec::new();
        for row in 0..self.rows.len() {
            for &robots in &self.robots {
                for &seed in &self.seeds {
                    for policy in 0..self.policies.len() {
                        jobs.push(Job { row, robots, policy, seed });
                    }
                }
            }
        }
        jobs
    }
}

/// One aggregated line of the table: a row at one robot count.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TableLine {
    /// Row label.
    pub label: String,
    /// Robot count.
    pub robots: usize,
    /// Total TTD over seeds, per policy (in `spec.policies` order).
    pub ttd: Vec<Summary>,
    /// Per-seed % improvement of the candidate over each policy (`None` for the candidate).
    pub improvement: Vec<Option<Summary>>,
}

/// An aggregated table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table {
    /// What was run.
    pub spec: TableSpec,
    /// One line per row and robot count.
    pub lines: Vec<TableLine>,
}

/// Aggregates `(job, total TTD)` results. Every job of `spec.jobs()` must be present once.
pub fn aggregate(spec: &TableSpec, results: &[(Job, f64)]) -> Result<Table, String> {
    let lookup = |row: usize, robots: usize, policy: usize, seed: u64| {
        results
            .iter()
            .find(|(j, _)| {
                j.row == row && j.robots == robots && j.policy == policy && j.seed == seed
            })
            .map(|&(_, ttd)| ttd)
            .ok_or_else(|| {
                format!(
                    "missing result for row {row}, {robots} robots, policy {policy}, seed {seed}"
                )
            })
    };
    let mut lines = Vec::new();
    for (row, row_spec) in spec.rows.iter().enumerate() {
        for &robots in &spec.robots {
            let mut per_policy = Vec::new();
            for policy in 0..spec.policies.len() {
                let v: Result<Vec<f64>, String> =
                    spec.seeds.iter().map(|&s| lookup(row, robots, policy, s)).collect();
                per_policy.push(v?);
            }
            let ttd = per_policy
                .iter()
                .map(|v| Summary::of(v).ok_or("no seeds"))
                .collect::<Result<Vec<_>, _>>()?;
            let cand = &per_policy[spec.candidate];
            let improvement = per_policy
                .iter()
                .enumerate()
                .map(|(p, other)| {
                    (p != spec.candidate).then(|| {
                        let imp: Vec<f64> =
                            other.iter().zip(cand).map(|(o, c)| 100.0 * (o - c) / o).collect();
                        Summary::of(&imp).expect("seeds are non-empty")
                    })
                })
                .collect();
            lines.push(TableLine { label: row_spec.label.clone(), robots, ttd, improvement });
        }
    }
    Ok(Table { spec: spec.clone(), lines })
}

fn fmt_summary(s: &Summary, decimals: usize) -> String {
    match s.ci95 {
        Some(ci) => format!("{:.*} ± {:.*}", decimals, s.mean, decimals, ci),
        None => format!("{:.*}", decimals, s.mean),
    }
}

impl Table {
    fn candidate_name(&self) -> &str {
        &self.spec.policies[self.spec.candidate]
    }

    /// The table as GitHub markdown: mean total TTD ± 95% CI per policy, then the candidate's
    /// % improvement (mean ± 95% CI over paired seeds) over each other policy.
    pub fn to_markdown(&self) -> String {
        let cand = self.candidate_name().to_uppercase();
        let mut head = vec!["Layout".to_string(), "Robots".to_string()];
        head.extend(self.spec.policies.iter().map(|p| p.to_uppercase()));
        for (p, name) in self.spec.policies.iter().enumerate() {
            if p != self.spec.candidate {
                head.push(format!("% imp. {cand} vs {}", name.to_uppercase()));
            }
        }
        let mut out = format!("| {} |\n|{}\n", head.join(" | "), "---|".repeat(head.len()));
        // A rollout reference is a column, never the best policy.
        let reference: Vec<bool> =
            self.spec.policies.iter().map(|p| Rollout::is_named(p)).collect();
        for line in &self.lines {
            let mut cells = vec![line.label.clone(), line.robots.to_string()];
            let best = line
                .ttd
                .iter()
                .zip(&reference)
                .filter(|&(_, &r)| !r)
                .map(|(s, _)| s.mean)
                .fold(f64::INFINITY, f64::min);
            cells.extend(line.ttd.iter().zip(&reference).map(|(s, &r)| {
                let text = fmt_summary(s, 1);
                if s.mean == best && !r { format!("**{text}**") } else { text }
            }));
            cells.extend(line.improvement.iter().flatten().map(|s| fmt_summary(s, 2)));
            out.push_str(&format!("| {} |\n", cells.join(" | ")));
        }
        out.push_str(&format!(
            "\nTotal TTD in seconds for {} tasks (queue {}), mean ± 95% CI over {} seed(s); bold = lowest mean. \
             % imp. = 100·(other − {})/other per seed, mean ± 95% CI.\n",
            self.spec.tasks,
            self.spec.queue,
            self.spec.seeds.len(),
            self.candidate_name()
        ));
        let rollouts: Vec<Rollout> =
            self.spec.policies.iter().filter_map(|p| p.parse().ok()).collect();
        if rollouts.iter().any(Rollout::is_clairvoyant) {
            out.push_str(
                "oracle-rollout is a clairvoyant reference, not a policy: it sees the future \
                 tasks and delays; it is not counted for bold.\n",
            );
        }
        if rollouts.iter().any(|r| !r.is_clairvoyant()) {
            out.push_str(
                "sampled-rollout is a planning reference of the simulator, not a policy: it \
                 knows only the plan and the tasks seen so far, and rolls copies of the \
                 simulation on sampled futures; it is not counted for bold.\n",
            );
        }
        out
    }

    /// The table as CSV, one line per row and robot count.
    pub fn to_csv(&self) -> String {
        let cand = self.candidate_name();
        let mut head = vec!["layout".to_string(), "robots".to_string(), "seeds".to_string()];
        for p in &self.spec.policies {
            head.extend([format!("{p}_ttd_mean"), format!("{p}_ttd_sd"), format!("{p}_ttd_ci95")]);
        }
        for (i, p) in self.spec.policies.iter().enumerate() {
            if i != self.spec.candidate {
                head.extend([
                    format!("imp_{cand}_vs_{p}_pct_mean"),
                    format!("imp_{cand}_vs_{p}_pct_ci95"),
                ]);
            }
        }
        let ci = |s: &Summary| s.ci95.map_or(String::new(), |c| format!("{c:.4}"));
        let mut out = head.join(",") + "\n";
        for line in &self.lines {
            let mut cells = vec![
                line.label.clone(),
                line.robots.to_string(),
                self.spec.seeds.len().to_string(),
            ];
            for s in &line.ttd {
                cells.extend([format!("{:.4}", s.mean), format!("{:.4}", s.std_dev), ci(s)]);
            }
            for s in line.improvement.iter().flatten() {
                cells.extend([format!("{:.4}", s.mean), ci(s)]);
            }
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aggregates_paired_improvement() {
        let spec = TableSpec {
            rows: vec![RowSpec { label: "X".into(), layout: "x".into(), nav: "direct".into() }],
            robots: vec![10],
            policies: vec!["mpdm".into(), "rbts".into()],
            candidate: 1,
            seeds: vec![1, 2],
            tasks: 5,
            queue: 3,
        };
        assert_eq!(spec.jobs().len(), 4);
        let ttd = |j: &Job| match (j.policy, j.seed) {
            (0, 1) => 100.0,
            (0, _) => 200.0,
            (_, 1) => 90.0,
            _ => 190.0,
        };
        let results: Vec<_> = spec.jobs().iter().map(|j| (*j, ttd(j))).collect();
        let t = aggregate(&spec, &results).unwrap();
        assert_eq!(t.lines.len(), 1);
        assert_eq!(t.lines[0].ttd[0].mean, 150.0);
        let imp = t.lines[0].improvement[0].unwrap();
        assert!((imp.mean - 7.5).abs() < 1e-9, "(10% + 5%)/2, got {}", imp.mean);
        assert_eq!(t.lines[0].improvement[1], None);
        let md = t.to_markdown();
        assert!(
            // t(1) = 12.7062: 12.7062 · 50 = 635.3 and 12.7062 · 2.5 = 31.77.
            md.contains("| X | 10 | 150.0 ± 635.3 | **140.0 ± 635.3** | 7.50 ± 31.77 |"),
            "{md}"
        );
        let mut with_reference = t.clone();
        with_reference.spec.policies[1] = "oracle-rollout:30".into();
        let md = with_reference.to_markdown();
        assert!(md.contains("| X | 10 | **150.0 ± 635.3** | 140.0 ± 635.3 |"), "{md}");
        assert!(md.contains("clairvoyant reference"), "{md}");
        let csv = t.to_csv();
        assert!(csv.starts_with("layout,robots,seeds,mpdm_ttd_mean,"), "{csv}");
        assert_eq!(csv.lines().count(), 2);
        assert!(aggregate(&spec, &results[..3]).is_err());
    }
}
