//! Metrics of the paper's Tables 2 and 3 (paper §4.2): correct keyframes,
//! mean absolute errors, consistency between repeated sequences, and paired
//! t-tests of estimates against references.

use statrs::distribution::{ContinuousCDF, StudentsT};

/// A paired two-sided t-test of `a` against `b`: (t, degrees of freedom, p).
/// `None` with fewer than two pairs or no spread in the differences.
pub fn paired_t_test(a: &[f64], b: &[f64]) -> Option<(f64, f64, f64)> {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len();
    if n < 2 {
        return None;
    }
    let mean = d.iter().sum::<f64>() / n as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
    if var <= 0.0 {
        return None;
    }
    let t = mean / (var / n as f64).sqrt();
    let df = n as f64 - 1.0;
    let dist = StudentsT::new(0.0, 1.0, df).ok()?;
    let p = 2.0 * (1.0 - dist.cdf(t.abs()));
    Some((t, df, p))
}

/// Mean absolute error of paired values, `None` when empty.
pub fn mae(pairs: &[(f64, f64)]) -> Option<f64> {
    (!pairs.is_empty())
        .then(|| pairs.iter().map(|(e, r)| (e - r).abs()).sum::<f64>() / pairs.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paired_t_test_matches_the_sleep_data() {
        // Student's sleep data (Cushny and Peebles): R's
        // t.test(extra ~ group, data = sleep, paired = TRUE) gives t = -4.0621, df = 9, p = 0.002833.
        let g1 = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0];
        let g2 = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4];
        let (t, df, p) = paired_t_test(&g1, &g2).unwrap();
        assert!((t + 4.0621).abs() < 1e-4, "t {t}");
        assert_eq!(df, 9.0);
        assert!((p - 0.002833).abs() < 1e-6, "p {p}");
        assert!(paired_t_test(&[1.0], &[2.0]).is_none());
    }

    #[test]
    fn mae_of_pairs() {
        assert_eq!(mae(&[(1.0, 2.0), (5.0, 2.0)]), Some(2.0));
        assert_eq!(mae(&[]), None);
    }
}
