//! The statistics `pbrl report` gives beside the paper's mean ± std: the interquartile mean of
//! the seeds' final returns with a 95 % bootstrap confidence interval, and the slope of final
//! return against ε with its interval — as Agarwal et al., "Deep Reinforcement Learning at the
//! Edge of the Statistical Precipice" (NeurIPS 2021, the `rliable` library) recommend for few
//! runs.
//!
//! Written here (a few dozen lines) rather than taken from a crate: no maintained Rust crate
//! does the stratified bootstrap, and the report must give the same numbers on every run, so
//! the resampling draws from a generator seeded with a constant.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// Bootstrap resamples per interval.
pub const REPS: usize = 2000;

/// The seed of every bootstrap: the report's intervals are the same on every run.
const SEED: u64 = 0x5EED_B007;

/// The interquartile mean: the mean of the values left after removing `⌊n/4⌋` from each end of
/// the sorted sample (`scipy.stats.trim_mean(x, 0.25)`, rliable's IQM). NaN for no values.
pub fn iqm(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    let kept = &v[cut..v.len() - cut];
    kept.iter().sum::<f64>() / kept.len() as f64
}

/// The ordinary least-squares slope of `y` against `x` over the points `(x, y)`; NaN when
/// every `x` is the same.
pub fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = points.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    if sxx == 0.0 { f64::NAN } else { sxy / sxx }
}

/// A point estimate with its 95 % percentile-bootstrap interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub estimate: f64,
    pub low: f64,
    pub high: f64,
}

/// `statistic` of `strata` with its 95 % stratified-bootstrap interval: each of [`REPS`]
/// resamples draws, within every stratum, as many values as it holds, with replacement; the
/// interval is the 2.5th and 97.5th percentiles (nearest rank) of the resampled statistics.
/// Strata are what must keep their size: the seeds of one ε for a slope, the seeds of one task
/// for a mean over tasks. `None` where a stratum is empty.
pub fn stratified_bootstrap(
    strata: &[Vec<f64>],
    statistic: impl Fn(&[Vec<f64>]) -> f64,
) -> Option<Interval> {
    if strata.is_empty() || strata.iter().any(Vec::is_empty) {
        return None;
    }
    let mut rng = StdRng::seed_from_u64(SEED);
    let mut resample: Vec<Vec<f64>> = strata.iter().map(|s| vec![0.0; s.len()]).collect();
    let mut stats: Vec<f64> = (0..REPS)
        .map(|_| {
            for (r, s) in resample.iter_mut().zip(strata) {
                for x in r.iter_mut() {
                    *x = s[rng.random_range(0..s.len())];
                }
            }
            statistic(&resample)
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    let rank = |q: f64| stats[((q * REPS as f64).ceil() as usize).clamp(1, REPS) - 1];
    Some(Interval {
        estimate: statistic(strata),
        low: rank(0.025),
        high: rank(0.975),
    })
}

/// The IQM of `values` (one task's seeds) with its bootstrap interval.
pub fn iqm_interval(values: &[f64]) -> Option<Interval> {
    stratified_bootstrap(&[values.to_vec()], |s| iqm(&s[0]))
}

/// The slope of final return against ε with its bootstrap interval, the seeds resampled
/// within each ε: `groups` holds `(ε, the seeds' final returns)`.
pub fn slope_interval(groups: &[(f64, Vec<f64>)]) -> Option<Interval> {
    let eps: Vec<f64> = groups.iter().map(|g| g.0).collect();
    let strata: Vec<Vec<f64>> = groups.iter().map(|g| g.1.clone()).collect();
    stratified_bootstrap(&strata, |s| {
        let points: Vec<(f64, f64)> = eps
            .iter()
            .zip(s)
            .flat_map(|(&e, ys)| ys.iter().map(move |&y| (e, y)))
            .collect();
        slope(&points)
    })
}

/// The mean of `values` (e.g. each seed's change from its first evaluation to its last) with
/// its bootstrap interval.
pub fn mean_interval(values: &[f64]) -> Option<Interval> {
    stratified_bootstrap(&[values.to_vec()], |s| {
        s[0].iter().sum::<f64>() / s[0].len() as f64
    })
}

/// IQM(a) − IQM(b) of two independent sets of seeds, with its bootstrap interval (each set
/// resampled within itself).
pub fn difference_interval(a: &[f64], b: &[f64]) -> Option<Interval> {
    stratified_bootstrap(&[a.to_vec(), b.to_vec()], |s| iqm(&s[0]) - iqm(&s[1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_trims_a_quarter_from_each_end() {
        // n = 8: two removed from each end, the mean of 3, 4, 5, 6.
        assert_eq!(iqm(&[8.0, 1.0, 7.0, 2.0, 6.0, 3.0, 5.0, 4.0]), 4.5);
        // n = 10 (the paper's seeds): two from each end, six kept.
        let v: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(iqm(&v), (3..=8).map(f64::from).sum::<f64>() / 6.0);
        // n = 3: nothing trimmed.
        assert_eq!(iqm(&[0.0, 0.0, 9.0]), 3.0);
        assert!(iqm(&[]).is_nan());
    }

    #[test]
    fn slope_is_least_squares() {
        // y = 2 − 3x exactly, and with symmetric noise that leaves the slope unchanged.
        assert_eq!(slope(&[(0.0, 2.0), (1.0, -1.0), (2.0, -4.0)]), -3.0);
        assert_eq!(
            slope(&[(0.0, 1.0), (0.0, 3.0), (1.0, 0.0), (1.0, 2.0)]),
            -1.0
        );
        assert!(slope(&[(1.0, 0.0), (1.0, 5.0)]).is_nan());
    }

    /// The mean of two draws from {0, 1} is 0, ½ or 1 with probabilities ¼, ½, ¼: the 2.5th
    /// and 97.5th percentiles are 0 and 1 exactly.
    #[test]
    fn bootstrap_percentiles_of_a_two_point_sample() {
        let mean = |s: &[Vec<f64>]| s[0].iter().sum::<f64>() / s[0].len() as f64;
        let ci = stratified_bootstrap(&[vec![0.0, 1.0]], mean).expect("a sample");
        assert_eq!((ci.estimate, ci.low, ci.high), (0.5, 0.0, 1.0));
        // A constant sample has a degenerate interval.
        let ci = stratified_bootstrap(&[vec![2.0; 5]], mean).expect("a sample");
        assert_eq!((ci.low, ci.high), (2.0, 2.0));
        assert!(stratified_bootstrap(&[vec![]], mean).is_none());
    }

    /// Seeds {1, 3} at ε = 0 and {0, 2} at ε = 1, resampled within each ε: the slope is the
    /// difference of the two resampled means, −3 with probability 1/16 and +1 with 1/16, so the
    /// interval is [−3, 1] around the sample's −1; resampling across ε would not keep two
    /// points per ε and could leave a slope undefined.
    #[test]
    fn slope_interval_resamples_within_each_epsilon() {
        let ci = slope_interval(&[(0.0, vec![1.0, 3.0]), (1.0, vec![0.0, 2.0])]).expect("data");
        assert_eq!((ci.estimate, ci.low, ci.high), (-1.0, -3.0, 1.0));
    }

    /// {0, 1} against {5}: the difference of IQMs (nothing trimmed at n ≤ 3) is the resampled
    /// mean of {0, 1} minus 5: −5, −4.5 or −4 with probabilities ¼, ½, ¼, so the interval is
    /// [−5, −4] around −4.5; the mean of {0, 1} alone is ½ in [0, 1].
    #[test]
    fn differences_and_means_of_two_point_samples() {
        let d = difference_interval(&[0.0, 1.0], &[5.0]).expect("data");
        assert_eq!((d.estimate, d.low, d.high), (-4.5, -5.0, -4.0));
        let m = mean_interval(&[0.0, 1.0]).expect("data");
        assert_eq!((m.estimate, m.low, m.high), (0.5, 0.0, 1.0));
        assert!(difference_interval(&[], &[1.0]).is_none());
    }

    #[test]
    fn the_same_data_gives_the_same_interval_every_time() {
        let v = [3.0, 9.0, 1.0, 4.0, 7.0, 2.0, 8.0, 5.0, 6.0, 0.5];
        let a = iqm_interval(&v).expect("data");
        assert_eq!(a, iqm_interval(&v).expect("data"));
        assert!(a.low <= a.estimate && a.estimate <= a.high && a.low < a.high);
    }
}
