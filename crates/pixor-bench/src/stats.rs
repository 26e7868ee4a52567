//! Summaries of repeated timings: median and spread, in milliseconds.

use std::time::Duration;

/// Median, 10th/90th percentile, min and max of a set of samples (milliseconds).
///
/// Percentiles interpolate linearly between order statistics (numpy's default), so the
/// median of an even count is the mean of the two middle samples.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    pub median_ms: f64,
    pub p10_ms: f64,
    pub p90_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    pub samples: usize,
}

impl Summary {
    /// The summary of `ms`; `None` when empty.
    pub fn of_ms(ms: &[f64]) -> Option<Summary> {
        if ms.is_empty() {
            return None;
        }
        let mut sorted = ms.to_vec();
        sorted.sort_by(f64::total_cmp);
        Some(Summary {
            median_ms: percentile(&sorted, 0.5),
            p10_ms: percentile(&sorted, 0.1),
            p90_ms: percentile(&sorted, 0.9),
            min_ms: sorted[0],
            max_ms: sorted[sorted.len() - 1],
            samples: sorted.len(),
        })
    }

    pub fn of_durations(samples: &[Duration]) -> Option<Summary> {
        Self::of_ms(
            &samples
                .iter()
                .map(|d| d.as_secs_f64() * 1e3)
                .collect::<Vec<_>>(),
        )
    }

    /// `median [p10–p90]`, with a precision that suits the magnitude.
    pub fn cell(&self) -> String {
        format!(
            "{} [{}–{}]",
            fmt_ms(self.median_ms),
            fmt_ms(self.p10_ms),
            fmt_ms(self.p90_ms)
        )
    }
}

/// Milliseconds with three significant digits or more.
pub fn fmt_ms(ms: f64) -> String {
    match ms {
        m if m >= 100.0 => format!("{m:.0}"),
        m if m >= 10.0 => format!("{m:.1}"),
        m if m >= 1.0 => format!("{m:.2}"),
        m => format!("{m:.3}"),
    }
}

/// The `q` quantile of sorted samples, linear between neighbours.
fn percentile(sorted: &[f64], q: f64) -> f64 {
    let position = q * (sorted.len() - 1) as f64;
    let (low, high) = (position.floor() as usize, position.ceil() as usize);
    sorted[low] + (sorted[high] - sorted[low]) * (position - low as f64)
}

/// `numerator / denominator` as `12.3×`, or `—` when undefined.
pub fn ratio(numerator: f64, denominator: f64) -> String {
    if denominator > 0.0 && numerator.is_finite() {
        format!("{:.1}×", numerator / denominator)
    } else {
        "—".to_string()
    }
}

/// `met` or `NOT met` for a goal line.
pub fn verdict(met: bool) -> &'static str {
    if met {
        "met"
    } else {
        "NOT met"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_match_numpy_linear_interpolation() {
        // numpy.percentile([4, 1, 3, 2], [10, 50, 90]) == [1.3, 2.5, 3.7]
        let s = Summary::of_ms(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        for (got, want) in [
            (s.p10_ms, 1.3),
            (s.median_ms, 2.5),
            (s.p90_ms, 3.7),
            (s.min_ms, 1.0),
            (s.max_ms, 4.0),
        ] {
            assert!((got - want).abs() < 1e-12, "{got} != {want}");
        }
        assert!(Summary::of_ms(&[]).is_none());
    }
}
