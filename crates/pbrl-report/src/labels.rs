//! A labels file's annotators held against the true-reward teacher (`pbrl label-summary`, and
//! the report of a study taught by a human): the measured flip rate, the human's ε, with its
//! exact interval, and the agreement between annotators.

#[cfg(test)]
use pbrl_results::labels::Side;
use pbrl_results::labels::{Choice, LabelRecord, Preference};

/// One annotator's labels held against the true-reward teacher's.
#[derive(Debug, Clone, PartialEq)]
pub struct AnnotatorSummary {
    pub annotator: String,
    pub labels: usize,
    /// Labels choosing a segment where the true returns differ: the flip rate's denominator.
    pub decided: usize,
    /// Of them, those choosing the segment with the lower true return.
    pub flipped: usize,
    /// The flip rate with its exact (Clopper–Pearson) 95 % interval: the annotator's ε.
    pub flip_rate: (f64, f64, f64),
    /// Share of "equally good" choices among all labels, with its exact 95 % interval.
    pub equal_rate: (f64, f64, f64),
    /// Share of "can't tell".
    pub cant_tell: usize,
    pub median_ms: u64,
}

/// The exact (Clopper–Pearson) interval of a binomial proportion `k / n` at 95 %: the
/// 2.5 % and 97.5 % quantiles of Beta(k, n − k + 1) and Beta(k + 1, n − k); (NaN, NaN, NaN)
/// for n = 0.
pub fn clopper_pearson(k: usize, n: usize) -> (f64, f64, f64) {
    use statrs::distribution::{Beta, ContinuousCDF};
    if n == 0 {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let (kf, nf) = (k as f64, n as f64);
    let low = if k == 0 {
        0.0
    } else {
        Beta::new(kf, nf - kf + 1.0)
            .expect("positive shapes")
            .inverse_cdf(0.025)
    };
    let high = if k == n {
        1.0
    } else {
        Beta::new(kf + 1.0, nf - kf)
            .expect("positive shapes")
            .inverse_cdf(0.975)
    };
    (kf / nf, low, high)
}

/// Per annotator of `labels`, in order of first appearance: the flip rate against the
/// true-reward teacher (over the labels choosing a segment of a pair whose true returns
/// differ), the share of "equally good", "can't tell", the median time per label.
pub fn summarise(labels: &[LabelRecord]) -> Vec<AnnotatorSummary> {
    let mut names: Vec<&str> = Vec::new();
    for l in labels {
        if !names.contains(&l.annotator.as_str()) {
            names.push(&l.annotator);
        }
    }
    names
        .into_iter()
        .map(|a| {
            let mine: Vec<&LabelRecord> = labels.iter().filter(|l| l.annotator == a).collect();
            let decided: Vec<&&LabelRecord> = mine
                .iter()
                .filter(|l| {
                    l.synthetic != Preference::Equal
                        && matches!(l.preference, Some(Preference::A | Preference::B))
                })
                .collect();
            let flipped = decided
                .iter()
                .filter(|l| l.preference != Some(l.synthetic))
                .count();
            let equal = mine
                .iter()
                .filter(|l| l.preference == Some(Preference::Equal))
                .count();
            let mut ms: Vec<u64> = mine.iter().map(|l| l.ms).collect();
            ms.sort_unstable();
            AnnotatorSummary {
                annotator: a.to_string(),
                labels: mine.len(),
                decided: decided.len(),
                flipped,
                flip_rate: clopper_pearson(flipped, decided.len()),
                equal_rate: clopper_pearson(equal, mine.len()),
                cant_tell: mine.iter().filter(|l| l.choice == Choice::CantTell).count(),
                median_ms: ms.get(ms.len() / 2).copied().unwrap_or(0),
            }
        })
        .collect()
}

/// Two annotators, the pairs both chose on, and their agreement (share, exact interval).
pub type Agreement = (String, String, usize, (f64, f64, f64));

/// Between every two annotators: the pairs both labelled with a preference, and the share on
/// which they agree, with its exact 95 % interval.
pub fn agreement(labels: &[LabelRecord]) -> Vec<Agreement> {
    let names: Vec<String> = summarise(labels).into_iter().map(|s| s.annotator).collect();
    let mut out = Vec::new();
    for (i, x) in names.iter().enumerate() {
        for y in &names[i + 1..] {
            let of = |who: &str| -> std::collections::HashMap<&str, Preference> {
                labels
                    .iter()
                    .filter(|l| l.annotator == who)
                    .filter_map(|l| l.preference.map(|p| (l.pair.as_str(), p)))
                    .collect()
            };
            let (a, b) = (of(x), of(y));
            let common: Vec<(&&str, &Preference)> =
                a.iter().filter(|(p, _)| b.contains_key(**p)).collect();
            let same = common.iter().filter(|(p, v)| b[**p] == **v).count();
            out.push((
                x.clone(),
                y.clone(),
                common.len(),
                clopper_pearson(same, common.len()),
            ));
        }
    }
    out
}

/// The summary of a labels file as Markdown: per annotator the flip rate against the
/// true-reward teacher with its exact interval, the "equally good" share, "can't tell", the
/// median time; then the agreement between annotators.
pub fn summary_markdown(labels: &[LabelRecord]) -> String {
    use std::fmt::Write as _;
    let pct = |(p, lo, hi): (f64, f64, f64)| {
        if p.is_nan() {
            "—".to_string()
        } else {
            format!("{:.1} % [{:.1}, {:.1}]", 100.0 * p, 100.0 * lo, 100.0 * hi)
        }
    };
    let mut md = String::from(
        "| annotator | labels | decided | flipped | flip rate (ε) [exact 95 %] | equally good [exact 95 %] | can't tell | median s per label |\n|---|---|---|---|---|---|---|---|\n",
    );
    for s in summarise(labels) {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {:.1} |",
            s.annotator,
            s.labels,
            s.decided,
            s.flipped,
            pct(s.flip_rate),
            pct(s.equal_rate),
            s.cant_tell,
            s.median_ms as f64 / 1000.0
        );
    }
    let pairs = agreement(labels);
    if !pairs.is_empty() {
        md.push_str(
            "\n| annotators | pairs both chose on | agreement [exact 95 %] |\n|---|---|---|\n",
        );
        for (a, b, n, share) in pairs {
            let _ = writeln!(md, "| {a}, {b} | {n} | {} |", pct(share));
        }
    }
    md.push_str(
        "\n\"Decided\": labels choosing a segment of a pair whose true returns differ; \
         \"flipped\": of them, those choosing the lower return. Intervals are Clopper–Pearson's, \
         exact at every n.\n",
    );
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference values: R's `binom.test(3, 10)$conf.int` = [0.06673951, 0.65245285].
    #[test]
    fn clopper_pearson_matches_the_exact_binomial_interval() {
        let (p, lo, hi) = clopper_pearson(3, 10);
        assert!((p - 0.3).abs() < 1e-12);
        assert!((lo - 0.066_739_51).abs() < 1e-6, "{lo}");
        assert!((hi - 0.652_452_85).abs() < 1e-6, "{hi}");
        assert_eq!(clopper_pearson(0, 5).1, 0.0);
        assert_eq!(clopper_pearson(5, 5).2, 1.0);
        assert!(clopper_pearson(0, 0).0.is_nan());
    }

    fn label(annotator: &str, pair: &str, choice: Choice, synthetic: Preference) -> LabelRecord {
        LabelRecord {
            pair: pair.into(),
            annotator: annotator.into(),
            left: Side::A,
            choice,
            preference: choice.preference(Side::A),
            synthetic,
            ms: 1000,
        }
    }

    #[test]
    fn an_annotators_flip_rate_counts_choices_against_the_true_returns() {
        let ls = vec![
            label("x", "p0", Choice::Left, Preference::A),
            label("x", "p1", Choice::Left, Preference::B),
            label("x", "p2", Choice::Equal, Preference::A),
            label("x", "p3", Choice::CantTell, Preference::B),
            label("x", "p4", Choice::Right, Preference::Equal),
            label("y", "p0", Choice::Right, Preference::A),
            label("y", "p1", Choice::Left, Preference::B),
        ];
        let s = summarise(&ls);
        assert_eq!((s[0].labels, s[0].decided, s[0].flipped), (5, 2, 1));
        assert_eq!((s[0].cant_tell, s[0].equal_rate.0), (1, 0.2));
        assert_eq!((s[1].decided, s[1].flipped), (2, 2));
        let a = agreement(&ls);
        // x and y both chose on p0 (A against B) and p1 (A and A): one agreement in two.
        assert_eq!((a[0].2, a[0].3.0), (2, 0.5));
    }
}
