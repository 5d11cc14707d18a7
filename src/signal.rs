//! Probe signals: the centred moving mean and the noise figure reported
//! beside every pressure (`docs/pressure.md`).
//!
//! A probe's *noise* is the RMS of its raw signal minus the signal's centred
//! moving mean over a stated window (2 ms for the wedge cases). Samples are
//! one per time step, and steps may differ in length, so each sample is
//! weighted by the time it stands for (half the gap to each neighbour).

/// Centred moving mean of the samples `(times[k], values[k])` over a window
/// `width` s wide: at each sample, the time-weighted mean of the samples
/// within `width/2` of it (fewer near the ends of the record). `times` must
/// ascend. Returns one value per sample.
pub fn moving_mean(times: &[f64], values: &[f64], width: f64) -> Vec<f64> {
    let n = times.len().min(values.len());
    if n == 0 {
        return Vec::new();
    }
    let half = 0.5 * width;
    // Time each sample stands for.
    let span: Vec<f64> = (0..n)
        .map(|k| {
            let before = if k > 0 { times[k] - times[k - 1] } else { 0.0 };
            let after = if k + 1 < n {
                times[k + 1] - times[k]
            } else {
                0.0
            };
            let s = 0.5 * (before + after);
            if s > 0.0 { s } else { 1.0 }
        })
        .collect();
    let (mut low, mut high) = (0usize, 0usize);
    let (mut weight, mut sum) = (0.0, 0.0);
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        while high < n && times[high] <= times[k] + half {
            weight += span[high];
            sum += span[high] * values[high];
            high += 1;
        }
        while times[low] < times[k] - half {
            weight -= span[low];
            sum -= span[low] * values[low];
            low += 1;
        }
        out.push(if weight > 0.0 {
            sum / weight
        } else {
            values[k]
        });
    }
    out
}

/// A signal's noise and its smoothed extremes over a window of `width` s.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseFigure {
    /// Width of the centred moving mean, s.
    pub window: f64,
    /// RMS of raw minus the moving mean, in the signal's unit.
    pub noise: f64,
    /// Largest value of the moving mean.
    pub smoothed_max: f64,
    /// Time of that largest smoothed value, s.
    pub time_of_smoothed_max: f64,
    /// Smallest value of the moving mean.
    pub smoothed_min: f64,
}

/// Median spacing of the sample times, s.
fn median_interval(times: &[f64]) -> Option<f64> {
    let mut steps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    if steps.is_empty() {
        return None;
    }
    let mid = steps.len() / 2;
    let (_, median, _) = steps.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*median)
}

/// The noise figure of `(times, values)` with a centred moving mean of
/// `width` s (see [`moving_mean`]); all zero for an empty record. A window
/// under 1.5 median sample intervals would hold the sample alone and read
/// no noise at all: it is widened to two intervals (a sample and its two
/// neighbours), and `window` says so.
pub fn noise_figure(times: &[f64], values: &[f64], width: f64) -> NoiseFigure {
    let width = match median_interval(times) {
        Some(dt) if width < 1.5 * dt => 2.0 * dt,
        _ => width,
    };
    let smoothed = moving_mean(times, values, width);
    if smoothed.is_empty() {
        return NoiseFigure {
            window: width,
            ..NoiseFigure::default()
        };
    }
    let squares: f64 = values
        .iter()
        .zip(&smoothed)
        .map(|(v, m)| (v - m) * (v - m))
        .sum();
    let (mut max_k, mut min) = (0, f64::INFINITY);
    for (k, m) in smoothed.iter().enumerate() {
        if *m > smoothed[max_k] {
            max_k = k;
        }
        min = min.min(*m);
    }
    NoiseFigure {
        window: width,
        noise: (squares / smoothed.len() as f64).sqrt(),
        smoothed_max: smoothed[max_k],
        time_of_smoothed_max: times[max_k],
        smoothed_min: min,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_window_narrower_than_the_steps_is_widened_to_see_the_noise() {
        // Samples 2 ms apart wiggling ±1 step to step: a 2 ms window holds
        // each sample alone and would read no noise.
        let times: Vec<f64> = (0..200).map(|k| k as f64 * 2e-3).collect();
        let values: Vec<f64> = (0..200)
            .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let figure = noise_figure(&times, &values, 2e-3);
        assert!((figure.window - 4e-3).abs() < 1e-12, "{}", figure.window);
        assert!(figure.noise > 0.5, "{}", figure.noise);
        // A window of two steps or more is kept as given.
        let fine: Vec<f64> = (0..200).map(|k| k as f64 * 1e-3).collect();
        assert_eq!(noise_figure(&fine, &values, 2e-3).window, 2e-3);
    }

    #[test]
    fn moving_mean_keeps_a_line_and_removes_a_fast_wiggle() {
        let times: Vec<f64> = (0..2000).map(|k| k as f64 * 1e-4).collect();
        // A slope plus a ±1 wiggle of period 2 steps (0.2 ms).
        let values: Vec<f64> = times
            .iter()
            .enumerate()
            .map(|(k, t)| 10.0 * t + if k % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let smoothed = moving_mean(&times, &values, 2e-3);
        for k in 20..1980 {
            assert!(
                (smoothed[k] - 10.0 * times[k]).abs() < 0.06,
                "sample {k}: {}",
                smoothed[k]
            );
        }
        // An odd number of samples (21) in each window leaves 1/21 of the
        // wiggle in the mean: noise 1 - 1/21.
        let figure = noise_figure(&times, &values, 2e-3);
        assert!((figure.noise - 20.0 / 21.0).abs() < 0.01, "{figure:?}");
        assert!((figure.smoothed_max - 2.0).abs() < 0.06, "{figure:?}");
    }

    #[test]
    fn uneven_steps_are_weighted_by_the_time_they_stand_for() {
        // 1 over 1 ms in steps of 0.01 ms, then one step of 1 ms to a 0.
        // Each sample stands for half the gap to each neighbour: the ones
        // for 1.5 ms, the zero for 0.5 ms, so the mean over the record is
        // 0.75 (unweighted it would be 101/102).
        let mut times: Vec<f64> = (0..=100).map(|k| k as f64 * 1e-5).collect();
        let mut values = vec![1.0; times.len()];
        times.push(2e-3);
        values.push(0.0);
        let smoothed = moving_mean(&times, &values, 10.0);
        assert!((smoothed[50] - 0.75).abs() < 1e-9, "{}", smoothed[50]);
    }

    #[test]
    fn an_empty_record_has_no_noise() {
        let figure = noise_figure(&[], &[], 2e-3);
        assert_eq!(figure.noise, 0.0);
        assert_eq!(figure.window, 2e-3);
    }
}
