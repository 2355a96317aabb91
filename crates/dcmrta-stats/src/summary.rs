//! Summaries of a sample of values (the seeds of a table cell): mean, sample standard
//! deviation and the 95% confidence interval of the mean from Student's t; percentiles.

use serde::Serialize;

use crate::t::t_quantile;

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
        let ci95 = Some(t_quantile(0.975, (n - 1) as f64) * std_dev / (n as f64).sqrt());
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
        // mean 5, sample variance (9+1+1+9)/3 = 20/3, sd 2.5820, t(3) = 3.182446, ci = t·sd/2.
        let s = Summary::of(&[2.0, 4.0, 6.0, 8.0]).unwrap();
        assert_eq!(s.n, 4);
        assert!((s.mean - 5.0).abs() < 1e-12);
        assert!((s.std_dev - (20.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((s.ci95.unwrap() - 3.182_446 * (20.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-5);
        assert_eq!(Summary::of(&[3.0]).unwrap().ci95, None);
        assert_eq!(Summary::of(&[]), None);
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
