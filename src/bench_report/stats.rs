//! Order statistics over repetitions: medians and nearest-rank percentiles.
//!
//! Benchmarks report medians and p95 rather than means because one descheduled run on a
//! shared machine would otherwise move the headline figure.

/// The `p`-th percentile (`p` in `[0, 100]`) by the nearest-rank method: the smallest sample
/// with at least `p` % of the samples at or below it, so the answer is always an observed
/// value. `None` for no samples; NaN samples sort last.
pub fn percentile(samples: &[f64], p: f64) -> Option<f64> {
    if samples.is_empty() {
        return None;
    }
    let mut sorted = samples.to_vec();
    sorted.sort_by(f64::total_cmp);
    let rank = ((p.clamp(0.0, 100.0) / 100.0) * sorted.len() as f64).ceil() as usize;
    Some(sorted[rank.clamp(1, sorted.len()) - 1])
}

/// The median: the mean of the two middle samples for an even count. `None` for no samples.
pub fn median(samples: &[f64]) -> Option<f64> {
    if samples.is_empty() {
        return None;
    }
    let mut sorted = samples.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    Some(if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    })
}

/// The lower median of counts: an observed value, so a node count stays a whole number.
pub fn lower_median(samples: &[usize]) -> Option<usize> {
    if samples.is_empty() {
        return None;
    }
    let mut sorted = samples.to_vec();
    sorted.sort_unstable();
    Some(sorted[(sorted.len() - 1) / 2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn p95_is_an_observed_sample_near_the_top() {
        let samples: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&samples, 95.0), Some(95.0));
        assert_eq!(percentile(&samples, 100.0), Some(100.0));
        assert_eq!(percentile(&samples, 0.0), Some(1.0));
        assert_eq!(percentile(&[7.0, 1.0], 95.0), Some(7.0));
        assert_eq!(percentile(&[], 95.0), None);
    }

    #[test]
    fn lower_median_of_counts_is_a_whole_observed_count() {
        assert_eq!(lower_median(&[5, 1, 9, 3]), Some(3));
        assert_eq!(lower_median(&[5]), Some(5));
        assert_eq!(lower_median(&[]), None);
    }
}
