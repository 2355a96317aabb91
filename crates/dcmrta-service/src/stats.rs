//! The statistics of an experiment report: Student's t distribution and Welch's two-sample t
//! test.
//!
//! Written here rather than taken from a statistics crate: the report needs only the t CDF and
//! its inverse, ~80 lines, while `statrs` brings `nalgebra` and `approx` into the service's
//! build on two cores. The CDF is the regularized incomplete beta function evaluated by its
//! continued fraction (modified Lentz, as in Numerical Recipes §6.4), with `ln Γ` from the
//! Lanczos approximation; both are accurate to about 1e-10 in the range a report meets, and a
//! test pins them against tabulated values.

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, n = 9).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 − x) = π / sin(πx).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The continued fraction of the incomplete beta function (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=300 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// The regularized incomplete beta function `I_x(a, b)` for `a, b > 0`, `0 ≤ x ≤ 1`.
pub fn beta_inc(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let front = ln_front.exp();
    // The fraction converges fast for x < (a + 1) / (a + b + 2); use the symmetry otherwise.
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// `P(T ≤ t)` for Student's t with `df > 0` degrees of freedom (fractional allowed).
pub fn t_cdf(t: f64, df: f64) -> f64 {
    if t.is_nan() || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    let tail = 0.5 * beta_inc(df / 2.0, 0.5, df / (df + t * t));
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The `p` quantile of Student's t with `df` degrees of freedom, by bisection of [`t_cdf`].
pub fn t_quantile(p: f64, df: f64) -> f64 {
    if !(p > 0.0 && p < 1.0) || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    let (mut lo, mut hi) = (-1e3, 1e3);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 {
            break;
        }
    }
    0.5 * (lo + hi)
}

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
    Some(Welch { difference, ci95_half_width: t_quantile(0.975, df) * se, t, df, p_value })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b}");
    }

    #[test]
    fn t_cdf_matches_tables() {
        // Two-sided 95% critical values (the table in dcmrta-sim's stats).
        for (df, t) in [(1.0, 12.706), (2.0, 4.303), (5.0, 2.571), (10.0, 2.228), (30.0, 2.042)] {
            close(t_cdf(t, df), 0.975, 2e-5);
            close(t_quantile(0.975, df), t, 1e-3);
        }
        close(t_cdf(0.0, 3.0), 0.5, 1e-12);
        // mpmath: P(T ≤ 2) with 10 df = 0.963305982614 (two-sided p 0.07338803).
        close(t_cdf(2.0, 10.0), 0.963_305_982_614, 1e-9);
        close(2.0 * (1.0 - t_cdf(2.0, 10.0)), 0.073_388_03, 1e-8);
        // Large df approaches the normal: Φ(1.959964) = 0.975.
        close(t_cdf(1.959_964, 1e7), 0.975, 1e-6);
        assert!(t_cdf(f64::NAN, 3.0).is_nan());
    }

    #[test]
    fn beta_inc_matches_closed_forms() {
        // I_x(1, 1) = x; I_x(a, 1) = x^a; I_x(1, b) = 1 − (1 − x)^b.
        for x in [0.1, 0.5, 0.9] {
            close(beta_inc(1.0, 1.0, x), x, 1e-12);
            close(beta_inc(3.0, 1.0, x), x.powi(3), 1e-12);
            close(beta_inc(1.0, 4.0, x), 1.0 - (1.0 - x).powi(4), 1e-12);
        }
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
        let sample = |v: &[f64]| {
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            Sample::from_moments(v.len() as u64, mean, v.iter().map(|x| (x - mean).powi(2)).sum())
        };
        let w = welch(&sample(&b), &sample(&a)).unwrap();
        close(w.t, -2.219_240_916, 1e-8);
        close(w.df, 24.496_223_124, 1e-7);
        close(w.p_value, 0.035_972_271, 1e-8);
        assert!(welch(&Sample::from_moments(1, 1.0, 0.0), &sample(&a)).is_none());
        assert!(
            welch(&Sample::from_moments(5, 1.0, 0.0), &Sample::from_moments(5, 1.0, 0.0)).is_none()
        );
    }
}
