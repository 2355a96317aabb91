//! Summary statistics over seeds: mean, sample standard deviation and a 95% confidence
//! interval from Student's t distribution.

use serde::Serialize;

/// Two-sided 95% critical values of Student's t for 1..=30 degrees of freedom.
///
/// A table rather than a statistics crate: this is the only quantile the project needs, and the
/// crates that compute it pull in a linear-algebra stack.
const T975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
    2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
    2.052, 2.048, 2.045, 2.042,
];

/// The two-sided 95% critical value of t with `df` degrees of freedom (`df ≥ 1`).
pub fn t_critical_95(df: usize) -> f64 {
    match df {
        0 => f64::NAN,
        1..=30 => T975[df - 1],
        // Beyond the table, the Cornish–Fisher expansion around the normal quantile is
        // accurate to 1e-3 or better.
        _ => {
            let z: f64 = 1.959_964;
            let d = df as f64;
            z + (z.powi(3) + z) / (4.0 * d)
                + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * d * d)
        }
    }
}

/// Mean, spread and 95% confidence interval of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1 in the denominator); 0 for one value.
    pub std_dev: f64,
    /// Half-width of the 95% confidence interval of the mean; `None` for fewer than 2 values.
    pub ci95: Option<f64>,
}

impl Summary {
    /// Summarises `values`; `None` if it is empty.
    pub fn of(values: &[f64]) -> Option<Summary> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        if n == 1 {
            return Some(Summary { n, mean, std_dev: 0.0, ci95: None });
        }
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let std_dev = var.sqrt();
        let ci95 = Some(t_critical_95(n - 1) * std_dev / (n as f64).sqrt());
        Some(Summary { n, mean, std_dev, ci95 })
    }
}

/// Percentile by the nearest-rank method (`p` in 0..=100) of an unsorted sample.
pub fn percentile(values: &[f64], p: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * v.len() as f64).ceil().max(1.0) as usize;
    Some(v[rank.min(v.len()) - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_matches_hand_computation() {
        // mean 5, sample variance (9+1+1+9)/3 = 20/3, sd 2.5820, t(3) = 3.182, ci = 3.182·2.582/2.
        let s = Summary::of(&[2.0, 4.0, 6.0, 8.0]).unwrap();
        assert_eq!(s.n, 4);
        assert!((s.mean - 5.0).abs() < 1e-12);
        assert!((s.std_dev - (20.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((s.ci95.unwrap() - 3.182 * (20.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-9);
        assert_eq!(Summary::of(&[3.0]).unwrap().ci95, None);
        assert_eq!(Summary::of(&[]), None);
    }

    #[test]
    fn t_critical_beyond_table_is_close() {
        // Reference values: t(40) = 2.021, t(60) = 2.000, t(120) = 1.980.
        for (df, t) in [(40, 2.021), (60, 2.000), (120, 1.980), (31, 2.040)] {
            assert!((t_critical_95(df) - t).abs() < 2e-3, "df {df}: {}", t_critical_95(df));
        }
    }

    #[test]
    fn nearest_rank_percentile() {
        let v: Vec<f64> = (1..=20).map(f64::from).collect();
        assert_eq!(percentile(&v, 95.0), Some(19.0));
        assert_eq!(percentile(&v, 100.0), Some(20.0));
        assert_eq!(percentile(&v, 0.0), Some(1.0));
        assert_eq!(percentile(&[], 50.0), None);
    }
}
