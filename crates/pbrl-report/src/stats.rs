//! The statistics of `pbrl report`, chosen for the few seeds a study has (3 to 10), each with
//! the coverage it claims at that n:
//!
//! - **Deviations** are sample standard deviations (n − 1 in the denominator).
//! - **Where a series lies**: the median of the seeds' final returns with its distribution-free
//!   interval from order statistics, `[x₍ₖ₎, x₍ₙ₊₁₋ₖ₎]`. Its coverage is at least
//!   1 − 2·P(Bin(n, ½) < k) for any distribution of the returns, ties and caps included; the
//!   widest such interval reaches 95 % from n = 6 (96.9 %), so below 6 seeds there is none and
//!   the report prints the seeds' values instead.
//! - **A paired change** (each seed's last evaluation minus its first): the sign test and its
//!   interval, the order-statistic interval of the differences' median (the same construction).
//! - **Two independent sets of seeds** (a series against a control, a directory against
//!   another): the Wilcoxon–Mann–Whitney rank-sum test, exact (its null distribution enumerated,
//!   ties given mid-ranks), and the Hodges–Lehmann shift with its exact interval (Lehmann 1975,
//!   §2.6): a 95 % interval under the location-shift model, for any shape. With 3 seeds against
//!   3 the test's smallest p is 0.1: nothing can be shown at 5 %, and the comparison is labelled
//!   descriptive.
//! - **A trend against ε**: the least-squares slope over every seed, with a Welch-type interval
//!   (the slope as a contrast of the per-ε means, each with its own variance, Satterthwaite's
//!   degrees of freedom), which keeps its coverage when the spread differs between ε.
//! - **Equivalence**: two one-sided tests at 5 % each, i.e. the 90 % Hodges–Lehmann interval
//!   inside ±margin, with the margin fixed per task in advance ([`equivalence_margin`]).
//! - **Many verdicts**: Holm–Bonferroni over a report's family ([`holm`]).
//!
//! `tests/coverage.rs` measures every interval's coverage by simulation (normal and skewed
//! samples, n = 3, 5, 10) and writes `docs/statistics.md`'s table.
//!
//! Written here rather than taken from a crate: the exact rank distributions are a few lines of
//! dynamic programming and no maintained Rust crate gives Hodges–Lehmann intervals or Holm's
//! adjustment; Student's t distribution comes from `statrs`.

use statrs::distribution::{ContinuousCDF, StudentsT};

/// The level of every interval the report calls "95 %", and of every test's verdict.
pub const ALPHA: f64 = 0.05;

/// The mean and the sample standard deviation (n − 1); the deviation is NaN below 2 values,
/// both are NaN for none.
pub fn mean_sd(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let v: Vec<f64> = values.collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (mean, f64::NAN);
    }
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// The median (the mean of the two middle values for an even count); NaN for no values.
pub fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let v = sorted(values);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn sorted(values: &[f64]) -> Vec<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// An estimate with its interval and the interval's guaranteed coverage (under the method's
/// assumptions: none for the median, a location shift for two sets of seeds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub estimate: f64,
    pub low: f64,
    pub high: f64,
    /// At least this share of such intervals contain the true value (e.g. 0.969 at n = 6).
    pub coverage: f64,
}

/// A test of "no difference" (or "no trend"): its estimate, its 95 % interval where one exists
/// at this n, its two-sided p-value, and whether any outcome at this n could reach p ≤ 5 %.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Test {
    pub estimate: f64,
    pub interval: Option<Interval>,
    pub p: f64,
    /// False where the smallest p the test can give at this n exceeds [`ALPHA`]: the data can
    /// only be described, and the test stays out of the Holm family.
    pub attainable: bool,
}

/// P(Bin(n, ½) ≤ k) for k = 0..=n.
fn binomial_half_cdf(n: usize) -> Vec<f64> {
    // Pascal's row in f64: exact up to n = 1000 or so, far beyond any seed count.
    let mut row = vec![1.0_f64];
    for _ in 0..n {
        let mut next = vec![1.0; row.len() + 1];
        for i in 1..row.len() {
            next[i] = row[i - 1] + row[i];
        }
        row = next;
    }
    let total: f64 = row.iter().sum();
    row.iter()
        .scan(0.0, |acc, c| {
            *acc += c / total;
            Some(*acc)
        })
        .collect()
}

/// The largest k ≥ 1 whose two tails `2·cdf[k − 1]` stay within `1 − level`, with the
/// coverage `1 − 2·cdf[k − 1]`; `None` when even k = 1 does not.
fn order_rank(cdf: &[f64], level: f64) -> Option<(usize, f64)> {
    let tails = 1.0 - level + 1e-12;
    let k = cdf.iter().take_while(|&&c| 2.0 * c <= tails).count();
    (k >= 1).then(|| (k, 1.0 - 2.0 * cdf[k - 1]))
}

/// The order-statistic rank k of the median's interval at `level` for n values, with the
/// interval's coverage (which depends on n alone); `None` for no values or too few.
fn median_rank(n: usize, level: f64) -> Option<(usize, f64)> {
    if n == 0 {
        return None;
    }
    order_rank(&binomial_half_cdf(n), level)
}

/// The coverage of [`median_interval`]'s interval at `level` for `n` values, `None` where
/// there is none.
pub fn median_coverage(n: usize, level: f64) -> Option<f64> {
    median_rank(n, level).map(|r| r.1)
}

/// The median of `values` with its distribution-free interval at `level` (0.95 for the
/// report): the order statistics `x₍ₖ₎` and `x₍ₙ₊₁₋ₖ₎` for the largest k that keeps the
/// coverage at or above `level`. `None` for an empty sample or one too small for any such
/// interval (n < 6 at 95 %).
pub fn median_interval(values: &[f64], level: f64) -> Option<Interval> {
    let n = values.len();
    let (k, coverage) = median_rank(n, level)?;
    let v = sorted(values);
    Some(Interval {
        estimate: median(&v),
        low: v[k - 1],
        high: v[n - k],
        coverage,
    })
}

/// A figure's band for a series: the median with its 95 % interval, or, with too few seeds
/// for one, with the seeds' range (a description, not an interval). `None` for no values.
pub fn band(values: &[f64]) -> Option<(f64, f64, f64)> {
    if values.is_empty() {
        return None;
    }
    Some(match median_interval(values, 1.0 - ALPHA) {
        Some(i) => (i.estimate, i.low, i.high),
        None => {
            let v = sorted(values);
            (median(&v), v[0], v[v.len() - 1])
        }
    })
}

/// What [`band`] draws, for a figure's axis: "median, 95 % interval" or, where some series has
/// fewer than 6 seeds, that the band is then their range.
pub fn band_label(min_seeds: usize) -> &'static str {
    if min_seeds >= 6 {
        "final return (median, 95 % interval)"
    } else {
        "final return (median; band: the seeds' range)"
    }
}

/// The sign test of "the median of `diffs` is 0" (each seed's paired change), two-sided and
/// exact, with the median's 95 % interval. A zero difference counts against the direction
/// tested on each side, which keeps the p-value consistent with the interval (which excludes
/// 0 exactly when p ≤ 5 %).
pub fn sign_test(diffs: &[f64]) -> Option<Test> {
    let n = diffs.len();
    if n == 0 || diffs.iter().any(|d| d.is_nan()) {
        return None;
    }
    let cdf = binomial_half_cdf(n);
    let pos = diffs.iter().filter(|&&d| d > 0.0).count();
    let neg = diffs.iter().filter(|&&d| d < 0.0).count();
    // P(B ≥ c) = P(B ≤ n − c) by symmetry.
    let upper = |c: usize| if c == 0 { 1.0 } else { cdf[n - c] };
    let p = (2.0 * upper(pos).min(upper(neg))).min(1.0);
    Some(Test {
        estimate: median(diffs),
        interval: median_interval(diffs, 1.0 - ALPHA),
        p,
        attainable: 2.0 * cdf[0] <= ALPHA + 1e-12,
    })
}

/// The number of ways to choose `m` of the items with each total of their (doubled) ranks:
/// `counts[s]` for a doubled rank sum `s`. Doubled so that mid-ranks of ties stay integers.
fn rank_sum_counts(doubled_ranks: &[usize], m: usize) -> Vec<f64> {
    let max: usize = doubled_ranks.iter().sum();
    // ways[j][s]: subsets of size j of the items seen so far with doubled sum s.
    let mut ways = vec![vec![0.0_f64; max + 1]; m + 1];
    ways[0][0] = 1.0;
    for &r in doubled_ranks {
        for j in (1..=m).rev() {
            for s in (r..=max).rev() {
                ways[j][s] += ways[j - 1][s - r];
            }
        }
    }
    ways.swap_remove(m)
}

/// Doubled mid-ranks of `values` (1-based ranks, ties sharing their mean rank).
fn doubled_midranks(values: &[f64]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..values.len()).collect();
    idx.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
    let mut ranks = vec![0; values.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && values[idx[j + 1]] == values[idx[i]] {
            j += 1;
        }
        // Ranks i + 1 ..= j + 1 share their mean; doubled: i + j + 2.
        for &k in &idx[i..=j] {
            ranks[k] = i + j + 2;
        }
        i = j + 1;
    }
    ranks
}

/// The exact two-sided p-value of the rank-sum test of `a` against `b` and the smallest p any
/// arrangement of these ranks could give: over every way of choosing |a| of the pooled ranks,
/// the share whose sum lies at least as far from its expectation as `a`'s.
fn rank_sum_p(a: &[f64], b: &[f64]) -> (f64, f64) {
    let pooled: Vec<f64> = a.iter().chain(b).copied().collect();
    let ranks = doubled_midranks(&pooled);
    let m = a.len();
    let counts = rank_sum_counts(&ranks, m);
    let total: f64 = counts.iter().sum();
    // The expected doubled sum is m·(N + 1): integers throughout.
    let centre = m * (pooled.len() + 1);
    let dist = |s: usize| s.abs_diff(centre);
    let observed = dist(ranks[..m].iter().sum());
    let tail = |d: usize| {
        counts
            .iter()
            .enumerate()
            .filter(|&(s, &c)| c > 0.0 && dist(s) >= d)
            .map(|(_, c)| c)
            .sum::<f64>()
            / total
    };
    let extreme = counts
        .iter()
        .enumerate()
        .filter(|&(_, &c)| c > 0.0)
        .map(|(s, _)| dist(s))
        .max()
        .unwrap_or(0);
    (tail(observed), tail(extreme))
}

/// P(U ≤ u) for u = 0..=m·n, U the Mann–Whitney count of two untied samples of sizes m and n
/// under the null.
fn mann_whitney_cdf(m: usize, n: usize) -> Vec<f64> {
    let ranks: Vec<usize> = (1..=m + n).map(|r| 2 * r).collect();
    let counts = rank_sum_counts(&ranks, m);
    // The doubled rank sum of the smallest choice is m(m + 1); U = (sum − m(m + 1)) / 2.
    let total: f64 = counts.iter().sum();
    let low = m * (m + 1);
    let mut cdf = Vec::with_capacity(m * n + 1);
    let mut acc = 0.0;
    for u in 0..=m * n {
        acc += counts.get(low + 2 * u).copied().unwrap_or(0.0) / total;
        cdf.push(acc);
    }
    cdf
}

/// The m·n differences aᵢ − bⱼ, sorted: the Hodges–Lehmann shift is their median.
fn differences(a: &[f64], b: &[f64]) -> Vec<f64> {
    sorted(
        &a.iter()
            .flat_map(|x| b.iter().map(move |y| x - y))
            .collect::<Vec<f64>>(),
    )
}

/// The Hodges–Lehmann shift of `a` from `b` (the median of the m·n differences aᵢ − bⱼ) with
/// its exact interval at `level`: the k-th smallest and k-th largest difference, k from the
/// Mann–Whitney null distribution. `None` where the samples are too small for one.
pub fn shift_interval(a: &[f64], b: &[f64], level: f64) -> Option<Interval> {
    if a.is_empty() || b.is_empty() {
        return None;
    }
    let d = differences(a, b);
    let (k, coverage) = order_rank(&mann_whitney_cdf(a.len(), b.len()), level)?;
    Some(Interval {
        estimate: median(&d),
        low: d[k - 1],
        high: d[d.len() - k],
        coverage,
    })
}

/// The rank-sum test of `a` against `b` (two independent sets of seeds), with the
/// Hodges–Lehmann shift and its 95 % interval.
pub fn rank_sum(a: &[f64], b: &[f64]) -> Option<Test> {
    if a.is_empty() || b.is_empty() || a.iter().chain(b).any(|x| x.is_nan()) {
        return None;
    }
    let (p, smallest) = rank_sum_p(a, b);
    Some(Test {
        estimate: median(&differences(a, b)),
        interval: shift_interval(a, b, 1.0 - ALPHA),
        p,
        attainable: smallest <= ALPHA + 1e-12,
    })
}

/// The least-squares slope of the returns against ε over every seed of `groups` (`(ε, the
/// seeds' final returns)`), with its Welch-type 95 % interval and p-value: the slope is
/// `Σ_g c_g·ȳ_g` with `c_g = n_g(ε_g − ε̄)/Σ n_h(ε_h − ε̄)²`, its variance `Σ c_g² s_g²/n_g`
/// with each ε's own sample variance, and Student's t with Satterthwaite's degrees of freedom.
/// `None` with fewer than two ε or a ε with fewer than two seeds.
pub fn slope_test(groups: &[(f64, Vec<f64>)]) -> Option<Test> {
    let c = slope_weights(groups)?;
    contrast_test(
        &groups
            .iter()
            .zip(c)
            .map(|(g, c)| (c, &g.1[..]))
            .collect::<Vec<_>>(),
    )
}

/// The difference of two slopes against ε, `a`'s minus `b`'s (two independent sets of
/// cells), with its Welch-type 95 % interval and p-value: the contrast of both slopes'
/// weights (`b`'s negated), its variance the sum over every group of both, Satterthwaite's
/// degrees of freedom. `None` where either slope is.
pub fn slope_difference(a: &[(f64, Vec<f64>)], b: &[(f64, Vec<f64>)]) -> Option<Test> {
    let (ca, cb) = (slope_weights(a)?, slope_weights(b)?);
    let terms: Vec<(f64, &[f64])> = a
        .iter()
        .zip(ca)
        .map(|(g, c)| (c, &g.1[..]))
        .chain(b.iter().zip(cb).map(|(g, c)| (-c, &g.1[..])))
        .collect();
    contrast_test(&terms)
}

/// The least-squares slope's weight of each group's mean, `c_g = n_g(ε_g − ε̄)/Σ n_h(ε_h −
/// ε̄)²`; `None` with fewer than two ε, a ε with fewer than two seeds or a NaN return.
fn slope_weights(groups: &[(f64, Vec<f64>)]) -> Option<Vec<f64>> {
    if groups.len() < 2
        || groups
            .iter()
            .any(|g| g.1.len() < 2 || g.1.iter().any(|y| y.is_nan()))
    {
        return None;
    }
    let n_all: f64 = groups.iter().map(|g| g.1.len() as f64).sum();
    let xbar = groups.iter().map(|g| g.0 * g.1.len() as f64).sum::<f64>() / n_all;
    let sxx: f64 = groups
        .iter()
        .map(|g| g.1.len() as f64 * (g.0 - xbar).powi(2))
        .sum();
    if sxx == 0.0 {
        return None;
    }
    Some(
        groups
            .iter()
            .map(|g| g.1.len() as f64 * (g.0 - xbar) / sxx)
            .collect(),
    )
}

/// The contrast `Σ c_g·ȳ_g` of independent groups, its variance `Σ c_g² s_g²/n_g` with each
/// group's own sample variance, and Student's t with Satterthwaite's degrees of freedom.
fn contrast_test(terms: &[(f64, &[f64])]) -> Option<Test> {
    let (mut est, mut var, mut df_den) = (0.0, 0.0, 0.0);
    for &(c, ys) in terms {
        let n = ys.len() as f64;
        let (mean, sd) = mean_sd(ys.iter().copied());
        est += c * mean;
        let v = c * c * sd * sd / n;
        var += v;
        df_den += v * v / (n - 1.0);
    }
    let se = var.sqrt();
    let (p, interval) = if se > 0.0 {
        let df = var * var / df_den;
        let t = StudentsT::new(0.0, 1.0, df).ok()?;
        let q = t.inverse_cdf(1.0 - ALPHA / 2.0);
        let p = (2.0 * (1.0 - t.cdf((est / se).abs()))).min(1.0);
        (
            p,
            Interval {
                estimate: est,
                low: est - q * se,
                high: est + q * se,
                coverage: 1.0 - ALPHA,
            },
        )
    } else {
        // Every group's seeds identical: the contrast is known exactly.
        let p = if est == 0.0 { 1.0 } else { 0.0 };
        (
            p,
            Interval {
                estimate: est,
                low: est,
                high: est,
                coverage: 1.0,
            },
        )
    };
    Some(Test {
        estimate: est,
        interval: Some(interval),
        p,
        attainable: true,
    })
}

/// Holm–Bonferroni adjusted p-values, in the order given: the i-th smallest p times the
/// number of tests not yet passed, made monotone and capped at 1. A verdict "after Holm" is
/// an adjusted p ≤ 5 %, which keeps the chance of any false verdict in the family at 5 %.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let mut out = vec![f64::NAN; m];
    let mut running: f64 = 0.0;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        out[i] = running;
    }
    out
}

/// The equivalence margin of a task's final return, fixed by a rule that reads no result (and
/// chosen before any equivalence test was computed): 5 % of the task's return range. CartPole-v1 [0, 500] and Acrobot-v1 [−500, 0] (their episode limits);
/// InvertedPendulum-v4 [0, 1000] (its limit); HalfCheetah-v4 has no bounded return, so its
/// range is from the random policy's return (−280, D4RL's reference score) to the 1 M-step
/// PPO threshold of `cargo xtask bench ppo` (1300, from CleanRL's published runs): 79.
/// The action-type study's tasks by the same rule, from the uniform random policy's mean
/// return in Gymnasium 1.4.0 (`assets/gymnasium/random_returns.py`, 100 episodes) to the task's
/// `bench ppo` threshold (docs/benchmarks.md: RL Zoo's published mean minus its standard
/// deviation, Reacher's Gymnasium `reward_threshold`), rounded to a whole number:
/// LunarLander-v3 [−191.0, 210.3] 20, LunarLanderContinuous-v3 [−206.7, 238.8] 22,
/// Pendulum-v1 [−1197.2, −276.4] 46, Swimmer-v4 [3.2, 271.9] 13, Reacher-v4 [−42.9, −3.75] 2.
/// (These five were fixed after the label-budget study and part of the action-type study had
/// run; the rule reads none of their results.)
/// `None` for a task without one (equivalence is then not assessed).
pub fn equivalence_margin(task: &str) -> Option<f64> {
    match task {
        "CartPole-v1" | "Acrobot-v1" => Some(25.0),
        "InvertedPendulum-v4" => Some(50.0),
        "HalfCheetah-v4" => Some(79.0),
        "LunarLander-v3" => Some(20.0),
        "LunarLanderContinuous-v3" => Some(22.0),
        "Pendulum-v1" => Some(46.0),
        "Swimmer-v4" => Some(13.0),
        "Reacher-v4" => Some(2.0),
        _ => None,
    }
}

/// The best final return a task allows, where it has one (its episode limit): a comparison
/// with a series near it has no room to show a difference.
pub fn return_cap(task: &str) -> Option<f64> {
    match task {
        "CartPole-v1" => Some(500.0),
        "InvertedPendulum-v4" => Some(1000.0),
        _ => None,
    }
}

/// Two sets of seeds' equivalence within ±`margin` by two one-sided tests at 5 % each: the
/// 90 % Hodges–Lehmann interval of the shift. `Some(true)` when it lies inside (−margin,
/// margin), `Some(false)` when it reaches beyond, `None` where no 90 % interval exists.
pub fn equivalent(a: &[f64], b: &[f64], margin: f64) -> Option<(bool, Interval)> {
    let i = shift_interval(a, b, 1.0 - 2.0 * ALPHA)?;
    Some((i.low > -margin && i.high < margin, i))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_deviation_divides_by_n_minus_one() {
        let (m, s) = mean_sd([1.0, 2.0, 3.0, 4.0].into_iter());
        assert_eq!(m, 2.5);
        assert!((s - (5.0_f64 / 3.0).sqrt()).abs() < 1e-15);
        let (m, s) = mean_sd(std::iter::once(7.0));
        assert_eq!(m, 7.0);
        assert!(s.is_nan());
        assert!(mean_sd(std::iter::empty()).0.is_nan());
    }

    #[test]
    fn medians_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    /// The coverages of the order-statistic interval are textbook values: n = 6 gives the
    /// range, 1 − 2/64; n = 10 gives [x₍₂₎, x₍₉₎], 1 − 2·11/1024; n = 5 has none at 95 %.
    #[test]
    fn order_statistic_intervals() {
        let v: Vec<f64> = (1..=10).map(f64::from).collect();
        let i = median_interval(&v, 0.95).expect("n = 10");
        assert_eq!((i.estimate, i.low, i.high), (5.5, 2.0, 9.0));
        assert!((i.coverage - (1.0 - 22.0 / 1024.0)).abs() < 1e-12);
        let i = median_interval(&v[..6], 0.95).expect("n = 6");
        assert_eq!((i.low, i.high), (1.0, 6.0));
        assert!((i.coverage - (1.0 - 2.0 / 64.0)).abs() < 1e-12);
        assert!(median_interval(&v[..5], 0.95).is_none());
        assert!(median_interval(&v[..3], 0.95).is_none());
    }

    /// 9 of 10 positive: p = 2·P(B ≥ 9) = 2·11/1024; all three of 3 positive: p = 2/8, not
    /// attainable at 5 %.
    #[test]
    fn sign_test_p_values() {
        let mut d: Vec<f64> = (1..=10).map(f64::from).collect();
        d[0] = -1.0;
        let t = sign_test(&d).expect("data");
        assert!((t.p - 22.0 / 1024.0).abs() < 1e-12);
        assert!(t.attainable);
        let t = sign_test(&[1.0, 2.0, 3.0]).expect("data");
        assert_eq!(t.p, 0.25);
        assert!(!t.attainable);
        // A zero counts against both directions: 9 positive and 1 zero is p = 2·P(B ≥ 9).
        d[0] = 0.0;
        assert!((sign_test(&d).expect("data").p - 22.0 / 1024.0).abs() < 1e-12);
    }

    /// Fully separated samples of 3 and 4: the one arrangement at each extreme of C(7, 3) = 35
    /// gives p = 2/35; 3 against 3 can at best give 2/20.
    #[test]
    fn rank_sum_is_exact() {
        let t = rank_sum(&[10.0, 11.0, 12.0], &[1.0, 2.0, 3.0, 4.0]).expect("data");
        assert!((t.p - 2.0 / 35.0).abs() < 1e-12);
        // 2/35 = 0.057: no arrangement of 3 against 4 reaches 5 %.
        assert!(!t.attainable);
        let t = rank_sum(&[10.0, 11.0, 12.0], &[1.0, 2.0, 3.0]).expect("data");
        assert!((t.p - 0.1).abs() < 1e-12);
        assert!(!t.attainable);
        assert!(t.interval.is_none());
        // Identical samples: every arrangement is as extreme as the observed one.
        let t = rank_sum(&[5.0; 4], &[5.0; 4]).expect("data");
        assert_eq!(t.p, 1.0);
    }

    /// The dynamic programme against brute force: every 5-subset of the 11 pooled ranks.
    #[test]
    fn rank_sum_matches_enumeration() {
        let a = [1.3, 4.2, 2.2, 7.5, 3.3];
        let b = [2.0, 5.1, 6.4, 8.8, 9.0, 5.5];
        let (p, _) = rank_sum_p(&a, &b);
        // Enumerate every 5-subset of the 11 pooled values directly.
        let pooled: Vec<f64> = a.iter().chain(&b).copied().collect();
        let ranks = doubled_midranks(&pooled);
        let centre = 5 * 12;
        let obs = ranks[..5].iter().sum::<usize>().abs_diff(centre);
        let (mut hits, mut all) = (0, 0);
        for mask in 0u32..(1 << 11) {
            if mask.count_ones() != 5 {
                continue;
            }
            let s: usize = (0..11)
                .filter(|i| mask >> i & 1 == 1)
                .map(|i| ranks[i])
                .sum();
            all += 1;
            if s.abs_diff(centre) >= obs {
                hits += 1;
            }
        }
        assert!((p - hits as f64 / all as f64).abs() < 1e-12);
    }

    #[test]
    fn midranks_share_ties() {
        assert_eq!(doubled_midranks(&[5.0, 1.0, 5.0, 3.0]), vec![7, 2, 7, 4]);
    }

    /// m = n = 10: the two-sided 5 % critical value of U is 23 (standard tables), so the
    /// interval is the 24th smallest and 24th largest of the 100 differences.
    #[test]
    fn hodges_lehmann_interval_ranks() {
        let cdf = mann_whitney_cdf(10, 10);
        let (k, cov) = order_rank(&cdf, 0.95).expect("attainable");
        assert_eq!(k, 24);
        assert!(cov >= 0.95);
        assert!(order_rank(&mann_whitney_cdf(3, 3), 0.95).is_none());
        assert_eq!(
            order_rank(&mann_whitney_cdf(3, 3), 0.90).map(|r| r.0),
            Some(1)
        );
        let i = shift_interval(&[3.0, 4.0, 5.0], &[0.0, 1.0, 2.0], 0.90).expect("90 %");
        assert_eq!((i.estimate, i.low, i.high), (3.0, 1.0, 5.0));
    }

    /// Balanced groups on a line with symmetric noise: the slope is exact, and the Welch
    /// interval reduces to a pooled one.
    #[test]
    fn slope_is_least_squares_with_welch_interval() {
        let g = vec![
            (0.0, vec![1.0, 3.0]),
            (1.0, vec![-2.0, 0.0]),
            (2.0, vec![-5.0, -3.0]),
        ];
        let t = slope_test(&g).expect("data");
        assert!((t.estimate + 3.0).abs() < 1e-12);
        let i = t.interval.expect("interval");
        assert!(i.low < -3.0 && i.high > -3.0);
        // Var = Σ c² s²/n with s² = 2, n = 2, c = (−½, 0, ½): ¼ + ¼ = ½, df = ¼/(2·1/16) = 2.
        let t2 = StudentsT::new(0.0, 1.0, 2.0).unwrap().inverse_cdf(0.975);
        assert!((i.high - i.low - 2.0 * t2 * 0.5_f64.sqrt()).abs() < 1e-9);
        assert!(slope_test(&[(0.0, vec![1.0]), (1.0, vec![2.0, 3.0])]).is_none());
    }

    /// The difference of two slopes: the difference of the estimates, its variance the sum of
    /// theirs, Satterthwaite's degrees of freedom over both sets of groups.
    #[test]
    fn a_slope_difference_adds_the_variances_of_independent_slopes() {
        let a = vec![
            (0.0, vec![1.0, 3.0]),
            (1.0, vec![-2.0, 0.0]),
            (2.0, vec![-5.0, -3.0]),
        ];
        // b: flat (slope 0) with the same spread, var ½ as a's.
        let b = vec![
            (0.0, vec![1.0, 3.0]),
            (1.0, vec![1.0, 3.0]),
            (2.0, vec![1.0, 3.0]),
        ];
        let d = slope_difference(&a, &b).expect("data");
        assert!((d.estimate + 3.0).abs() < 1e-12);
        // Var = ½ + ½ = 1; df = 1² / (2 · (¼)² / 1 · 2) = 4 (each slope's two ¼ terms, n − 1 = 1).
        let i = d.interval.expect("interval");
        let t4 = StudentsT::new(0.0, 1.0, 4.0).unwrap().inverse_cdf(0.975);
        assert!((i.high - i.low - 2.0 * t4).abs() < 1e-9, "{i:?}");
        // A slope against itself: no difference.
        let same = slope_difference(&a, &a).expect("data");
        assert!(same.estimate.abs() < 1e-12 && same.p > 0.999);
        assert!(slope_difference(&a, &[(0.0, vec![1.0, 2.0])]).is_none());
    }

    /// Holm on (0.01, 0.04, 0.03, 0.5): sorted 0.01·4, 0.03·3, 0.04·2, 0.5·1, made monotone.
    #[test]
    fn holm_adjusts_stepwise() {
        let a = holm(&[0.01, 0.04, 0.03, 0.5]);
        let want = [0.04, 0.09, 0.09, 0.5];
        for (x, y) in a.iter().zip(want) {
            assert!((x - y).abs() < 1e-12, "{a:?}");
        }
        assert!(holm(&[]).is_empty());
    }
}
