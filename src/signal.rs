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

/// The smoothing width [`noise_figure`] uses on samples at `times`: `width`,
/// or twice the median sample interval where `width` is under 1.5 of it (a
/// mean over fewer than about two samples removes nothing). A run with a
/// coarse step is therefore smoothed over a wider window than a fine one,
/// and two runs' smoothed peaks compare only when both are taken over the
/// wider of their two widths (`FineReference` in `validation.rs`).
pub fn effective_width(times: &[f64], width: f64) -> f64 {
    match median_interval(times) {
        Some(dt) if width < 1.5 * dt => 2.0 * dt,
        _ => width,
    }
}

/// The noise figure of `(times, values)` with a centred moving mean of
/// `width` s (see [`moving_mean`]); all zero for an empty record. A window
/// under 1.5 median sample intervals would hold the sample alone and read
/// no noise at all: it is widened to two intervals (a sample and its two
/// neighbours), and `window` says so.
pub fn noise_figure(times: &[f64], values: &[f64], width: f64) -> NoiseFigure {
    let width = effective_width(times, width);
    let smoothed = moving_mean(times, values, width);
    figure_of_smoothed(times, values, &smoothed, width)
}

/// [`noise_figure`] from a moving mean already taken: `smoothed` is
/// [`moving_mean`]`(times, values, width)` with `width` already through
/// [`effective_width`] (the window's plots draw that mean and read their
/// figures off it, rather than smoothing each signal twice a frame).
pub fn figure_of_smoothed(
    times: &[f64],
    values: &[f64],
    smoothed: &[f64],
    width: f64,
) -> NoiseFigure {
    if smoothed.is_empty() {
        return NoiseFigure {
            window: width,
            ..NoiseFigure::default()
        };
    }
    let squares: f64 = values
        .iter()
        .zip(smoothed)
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

/// At most `2 × buckets` points of `(times, values)` for drawing: the rows
/// split into `buckets` runs of consecutive rows, each kept as its lowest
/// and highest point in time order (every row if there are few). Unlike
/// taking every k-th row, the drawn line keeps every peak and trough, which
/// is what a faint raw signal under its moving mean is there to show.
pub fn min_max_points(times: &[f64], values: &[f64], buckets: usize) -> Vec<[f64; 2]> {
    let n = times.len().min(values.len());
    if n <= 2 * buckets.max(1) {
        return (0..n).map(|i| [times[i], values[i]]).collect();
    }
    let per = n.div_ceil(buckets.max(1));
    let mut points = Vec::with_capacity(2 * buckets + 1);
    for start in (0..n).step_by(per) {
        let end = (start + per).min(n);
        let (mut lo, mut hi) = (start, start);
        for i in start..end {
            if values[i] < values[lo] {
                lo = i;
            }
            if values[i] > values[hi] {
                hi = i;
            }
        }
        let (a, b) = (lo.min(hi), lo.max(hi));
        points.push([times[a], values[a]]);
        if b != a {
            points.push([times[b], values[b]]);
        }
    }
    points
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

    #[test]
    fn min_max_points_keep_every_peak() {
        // A slow ramp with one-row spikes the drawing must not drop.
        let times: Vec<f64> = (0..10_000).map(|i| i as f64 * 1e-4).collect();
        let mut values: Vec<f64> = times.clone();
        values[1234] = 50.0;
        values[7777] = -50.0;
        let points = min_max_points(&times, &values, 300);
        assert!(points.len() <= 600, "{}", points.len());
        assert!(points.iter().any(|p| p[1] == 50.0 && p[0] == times[1234]));
        assert!(points.iter().any(|p| p[1] == -50.0 && p[0] == times[7777]));
        // In time order, first and last rows' buckets included.
        assert!(points.windows(2).all(|w| w[0][0] < w[1][0]));
        assert_eq!(points[0][0], 0.0);
        assert!(points.last().expect("points")[0] > 0.99);
        // Few rows: all of them.
        assert_eq!(min_max_points(&times[..5], &values[..5], 300).len(), 5);
        assert!(min_max_points(&[], &[], 300).is_empty());
    }
}
