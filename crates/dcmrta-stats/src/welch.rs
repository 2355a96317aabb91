//! Welch's unequal-variance two-sample t test, on sample moments.

use crate::t::{t_cdf, t_quantile};

/// Summary of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Size.
    pub n: u64,
    /// Mean.
    pub mean: f64,
    /// Sample variance (n − 1 in the denominator); 0 for fewer than 2 values.
    pub var: f64,
}

impl Sample {
    /// A sample from its size, mean and sum of squared deviations from the mean.
    pub fn from_moments(n: u64, mean: f64, sum_sq_dev: f64) -> Sample {
        let var = if n > 1 { (sum_sq_dev / (n - 1) as f64).max(0.0) } else { 0.0 };
        Sample { n, mean, var }
    }

    /// The sample of `values` (mean 0 when empty).
    pub fn of(values: &[f64]) -> Sample {
        let n = values.len();
        let mean = if n == 0 { 0.0 } else { values.iter().sum::<f64>() / n as f64 };
        Sample::from_moments(n as u64, mean, values.iter().map(|v| (v - mean).powi(2)).sum())
    }

    /// Half-width of the 95% confidence interval of the mean; `None` below 2 values.
    pub fn ci95_half_width(&self) -> Option<f64> {
        (self.n >= 2)
            .then(|| t_quantile(0.975, (self.n - 1) as f64) * (self.var / self.n as f64).sqrt())
    }
}

/// Welch's unequal-variance t test of `b.mean − a.mean`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Welch {
    /// `b.mean − a.mean`.
    pub difference: f64,
    /// Standard error of the difference.
    pub se: f64,
    /// Half-width of its 95% confidence interval.
    pub ci95_half_width: f64,
    /// The t statistic.
    pub t: f64,
    /// Welch–Satterthwaite degrees of freedom.
    pub df: f64,
    /// Two-sided p-value.
    pub p_value: f64,
}

/// Welch's test of `b` against `a`; `None` unless both have at least 2 values and some spread.
pub fn welch(a: &Sample, b: &Sample) -> Option<Welch> {
    if a.n < 2 || b.n < 2 {
        return None;
    }
    let (va, vb) = (a.var / a.n as f64, b.var / b.n as f64);
    let se2 = va + vb;
    if se2.is_nan() || se2 <= 0.0 || !se2.is_finite() {
        return None;
    }
    let se = se2.sqrt();
    let difference = b.mean - a.mean;
    let t = difference / se;
    let df = se2 * se2 / (va * va / (a.n - 1) as f64 + vb * vb / (b.n - 1) as f64);
    let p_value = (2.0 * (1.0 - t_cdf(t.abs(), df))).clamp(0.0, 1.0);
    Some(Welch { difference, se, ci95_half_width: t_quantile(0.975, df) * se, t, df, p_value })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b}");
    }

    #[test]
    fn welch_matches_a_worked_example() {
        // Reference values computed with mpmath at 30 digits (Welch–Satterthwaite df and the
        // t CDF through betainc):
        // a = [19.8, 20.4, 19.6, 17.8, 18.5, 18.9, 18.3, 18.9, 19.5, 22.0]
        // b = [28.2, 26.6, 20.1, 23.3, 25.2, 22.1, 17.7, 27.6, 20.6, 13.7, 23.2, 17.5, 20.6, 18.0,
        //      23.9, 21.6, 24.3, 20.4, 24.0, 13.2] → t = −2.219241, df = 24.496223,
        //      p = 0.035972271.
        let a = [19.8, 20.4, 19.6, 17.8, 18.5, 18.9, 18.3, 18.9, 19.5, 22.0];
        let b = [
            28.2, 26.6, 20.1, 23.3, 25.2, 22.1, 17.7, 27.6, 20.6, 13.7, 23.2, 17.5, 20.6, 18.0,
            23.9, 21.6, 24.3, 20.4, 24.0, 13.2,
        ];
        let w = welch(&Sample::of(&b), &Sample::of(&a)).unwrap();
        close(w.t, -2.219_240_916, 1e-8);
        close(w.df, 24.496_223_124, 1e-7);
        close(w.p_value, 0.035_972_271, 1e-8);
        assert!(welch(&Sample::from_moments(1, 1.0, 0.0), &Sample::of(&a)).is_none());
        assert!(
            welch(&Sample::from_moments(5, 1.0, 0.0), &Sample::from_moments(5, 1.0, 0.0)).is_none()
        );
    }
}
