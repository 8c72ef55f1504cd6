//! Every interval `pbrl report` prints as "95 %" (and the 90 % one behind its equivalence
//! verdicts) is measured by simulation: 4,000 replicates per cell, normal and skewed samples
//! (exponential, skewness 2; log-normal σ = 1, skewness 6.2) at n = 3, 5 and 10 seeds per
//! series, from a seeded generator. The test fails if any coverage falls more than 3 points
//! below its nominal level, if an interval appears at an n where the report says none exists,
//! or if a test marked descriptive could reach p ≤ 0.05. It also measures each test's rate of
//! false verdicts (p ≤ 0.05 under its null), which may not exceed 5 % by more than the
//! simulation's noise.
//!
//! The table it computes is `docs/statistics.md`'s; the test fails if the file differs, and
//! `PBRL_STATISTICS=record` writes it.

use pbrl_report::stats::{self, ALPHA};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Exp, LogNormal, StandardNormal};
use std::fmt::Write as _;
use std::path::Path;

const REPLICATES: usize = 4000;
const NS: [usize; 3] = [3, 5, 10];
/// The study's ε grid: the slope is over these.
const EPSILONS: [f64; 4] = [0.0, 0.05, 0.2, 0.5];

#[derive(Clone, Copy)]
enum Shape {
    Normal,
    Exponential,
    LogNormal,
}

impl Shape {
    fn name(self) -> &'static str {
        match self {
            Shape::Normal => "normal",
            Shape::Exponential => "exponential",
            Shape::LogNormal => "log-normal",
        }
    }

    fn draw(self, rng: &mut impl Rng) -> f64 {
        match self {
            Shape::Normal => StandardNormal.sample(rng),
            Shape::Exponential => Exp::new(1.0).unwrap().sample(rng),
            Shape::LogNormal => LogNormal::new(0.0, 1.0).unwrap().sample(rng),
        }
    }

    fn median(self) -> f64 {
        match self {
            Shape::Normal => 0.0,
            Shape::Exponential => std::f64::consts::LN_2,
            Shape::LogNormal => 1.0,
        }
    }

    fn sample(self, n: usize, rng: &mut impl Rng) -> Vec<f64> {
        (0..n).map(|_| self.draw(rng)).collect()
    }
}

const SHAPES: [Shape; 3] = [Shape::Normal, Shape::Exponential, Shape::LogNormal];

/// One measured cell: the share of replicates whose interval held the truth, or `None` where
/// the method gave no interval at that n (in every replicate).
type Cell = Option<f64>;

/// `interval(replicate's rng)` returns `Some(held the truth)` or `None` (no interval): the
/// share held, requiring that an interval exists in every replicate or in none.
fn coverage(rng: &mut StdRng, mut interval: impl FnMut(&mut StdRng) -> Option<bool>) -> Cell {
    let results: Vec<Option<bool>> = (0..REPLICATES).map(|_| interval(rng)).collect();
    let given = results.iter().filter(|r| r.is_some()).count();
    assert!(
        given == 0 || given == REPLICATES,
        "an interval exists in {given} of {REPLICATES} replicates: it must depend on n alone"
    );
    (given > 0)
        .then(|| results.iter().filter(|r| **r == Some(true)).count() as f64 / REPLICATES as f64)
}

/// The share of replicates where `p(rng)` ≤ 0.05.
fn rejections(rng: &mut StdRng, mut p: impl FnMut(&mut StdRng) -> f64) -> f64 {
    (0..REPLICATES).filter(|_| p(rng) <= ALPHA).count() as f64 / REPLICATES as f64
}

struct Row {
    what: String,
    nominal: f64,
    cells: Vec<Cell>,
}

fn measure() -> (Vec<Row>, Vec<Row>) {
    let mut rng = StdRng::seed_from_u64(0xC0FE_2026);
    let mut intervals = Vec::new();
    let mut sizes = Vec::new();
    for shape in SHAPES {
        let name = shape.name();
        let cells = NS
            .iter()
            .map(|&n| {
                coverage(&mut rng, |r| {
                    let v = shape.sample(n, r);
                    stats::median_interval(&v, 0.95)
                        .map(|i| i.low <= shape.median() && shape.median() <= i.high)
                })
            })
            .collect();
        intervals.push(Row {
            what: format!("median of one series (also a paired change's, the sign test's), {name}"),
            nominal: 0.95,
            cells,
        });
        for level in [0.95, 0.90] {
            let cells = NS
                .iter()
                .map(|&n| {
                    coverage(&mut rng, |r| {
                        // A location shift of 1 between two sets of n seeds.
                        let a: Vec<f64> = shape.sample(n, r).iter().map(|x| x + 1.0).collect();
                        let b = shape.sample(n, r);
                        stats::shift_interval(&a, &b, level).map(|i| i.low <= 1.0 && 1.0 <= i.high)
                    })
                })
                .collect();
            intervals.push(Row {
                what: format!(
                    "Hodges–Lehmann shift, {} (two sets of n seeds), {name}",
                    if level == 0.95 {
                        "95 %"
                    } else {
                        "90 %: the equivalence test's"
                    }
                ),
                nominal: level,
                cells,
            });
        }
        let cells = NS
            .iter()
            .map(|&n| {
                coverage(&mut rng, |r| {
                    let g = groups(shape, n, -100.0, &[1.0; 4], r);
                    stats::slope_test(&g)
                        .and_then(|t| t.interval)
                        .map(|i| i.low <= -100.0 && -100.0 <= i.high)
                })
            })
            .collect();
        intervals.push(Row {
            what: format!("slope against ε (n seeds at each of 4 ε), {name}"),
            nominal: 0.95,
            cells,
        });
    }
    // Spreads that differ between ε (as they do in the studies: HalfCheetah's seeds spread
    // more at some ε than at others).
    let cells = NS
        .iter()
        .map(|&n| {
            coverage(&mut rng, |r| {
                let g = groups(Shape::Normal, n, -100.0, &[1.0, 1.0, 2.0, 4.0], r);
                stats::slope_test(&g)
                    .and_then(|t| t.interval)
                    .map(|i| i.low <= -100.0 && -100.0 <= i.high)
            })
        })
        .collect();
    intervals.push(Row {
        what: "slope against ε, normal with standard deviations 1, 1, 2, 4 by ε".into(),
        nominal: 0.95,
        cells,
    });

    // False verdicts under each test's null, descriptive tests marked as such.
    for shape in SHAPES {
        let name = shape.name();
        let sign = NS
            .iter()
            .map(|&n| {
                let t = stats::sign_test(&vec![1.0; n]).unwrap();
                t.attainable.then(|| {
                    rejections(&mut rng, |r| {
                        let d: Vec<f64> = shape
                            .sample(n, r)
                            .iter()
                            .map(|x| x - shape.median())
                            .collect();
                        stats::sign_test(&d).unwrap().p
                    })
                })
            })
            .collect();
        sizes.push(Row {
            what: format!("sign test (paired change), {name}"),
            nominal: ALPHA,
            cells: sign,
        });
        let ranks = NS
            .iter()
            .map(|&n| {
                let t = stats::rank_sum(&vec![1.0; n], &vec![2.0; n]).unwrap();
                t.attainable.then(|| {
                    rejections(&mut rng, |r| {
                        let (a, b) = (shape.sample(n, r), shape.sample(n, r));
                        stats::rank_sum(&a, &b).unwrap().p
                    })
                })
            })
            .collect();
        sizes.push(Row {
            what: format!("rank-sum test (two sets of n seeds), {name}"),
            nominal: ALPHA,
            cells: ranks,
        });
        let slope = NS
            .iter()
            .map(|&n| {
                Some(rejections(&mut rng, |r| {
                    stats::slope_test(&groups(shape, n, 0.0, &[1.0; 4], r))
                        .unwrap()
                        .p
                }))
            })
            .collect();
        sizes.push(Row {
            what: format!("slope test against ε, {name}"),
            nominal: ALPHA,
            cells: slope,
        });
    }
    (intervals, sizes)
}

/// n seeds at each of the study's ε, returns `slope·ε + spread_ε·noise`.
fn groups(
    shape: Shape,
    n: usize,
    slope: f64,
    spread: &[f64; 4],
    rng: &mut StdRng,
) -> Vec<(f64, Vec<f64>)> {
    EPSILONS
        .iter()
        .zip(spread)
        .map(|(&e, &s)| {
            (
                e,
                shape
                    .sample(n, rng)
                    .iter()
                    .map(|x| slope * e + s * x)
                    .collect(),
            )
        })
        .collect()
}

fn pct(c: Cell, none: &str) -> String {
    c.map_or(none.to_string(), |x| format!("{:.1} %", 100.0 * x))
}

fn table(intervals: &[Row], sizes: &[Row]) -> String {
    let mut md = String::new();
    let head = format!(
        "| {} | nominal | n = 3 | n = 5 | n = 10 |\n|---|---|---|---|---|",
        "interval"
    );
    writeln!(md, "{head}").unwrap();
    for r in intervals {
        let cells: Vec<String> = r
            .cells
            .iter()
            .map(|c| pct(*c, "none (descriptive)"))
            .collect();
        writeln!(
            md,
            "| {} | {:.0} % | {} |",
            r.what,
            100.0 * r.nominal,
            cells.join(" | ")
        )
        .unwrap();
    }
    writeln!(
        md,
        "\n| test: share of false verdicts (p ≤ 0.05 under its null) | nominal | n = 3 | n = 5 | n = 10 |\n|---|---|---|---|---|"
    )
    .unwrap();
    for r in sizes {
        let cells: Vec<String> = r
            .cells
            .iter()
            .map(|c| pct(*c, "cannot reach 0.05 (descriptive)"))
            .collect();
        writeln!(
            md,
            "| {} | ≤ {:.0} % | {} |",
            r.what,
            100.0 * r.nominal,
            cells.join(" | ")
        )
        .unwrap();
    }
    md
}

const BEGIN: &str = "<!-- coverage table: written by crates/pbrl-report/tests/coverage.rs -->\n";
const END: &str = "<!-- end of coverage table -->";

#[test]
fn every_interval_has_the_coverage_it_claims() {
    let (intervals, sizes) = measure();
    let mut failures = Vec::new();
    for r in &intervals {
        for (c, n) in r.cells.iter().zip(NS) {
            if let Some(c) = c
                && *c < r.nominal - 0.03
            {
                failures.push(format!("{} at n = {n}: {:.1} %", r.what, 100.0 * c));
            }
        }
    }
    // Binomial noise of 4,000 replicates at 5 %: a standard error of 0.34 points; allow 1
    // point (three standard errors).
    for r in &sizes {
        for (c, n) in r.cells.iter().zip(NS) {
            if let Some(c) = c
                && *c > r.nominal + 0.01
            {
                failures.push(format!(
                    "{} at n = {n}: {:.1} % false verdicts",
                    r.what,
                    100.0 * c
                ));
            }
        }
    }
    // Where the report says no interval exists, none does: the median below 6 seeds, the
    // 95 % shift at 3 against 3; and the descriptive tests cannot reach 0.05 at all.
    let median_rows: Vec<&Row> = intervals
        .iter()
        .filter(|r| r.what.starts_with("median"))
        .collect();
    assert!(
        median_rows
            .iter()
            .all(|r| r.cells[0].is_none() && r.cells[1].is_none() && r.cells[2].is_some())
    );
    let shift95: Vec<&Row> = intervals
        .iter()
        .filter(|r| r.what.contains("shift, 95"))
        .collect();
    assert!(
        shift95
            .iter()
            .all(|r| r.cells[0].is_none() && r.cells[1].is_some())
    );
    let best_sign = stats::sign_test(&[1.0; 5]).unwrap();
    assert!(!best_sign.attainable && best_sign.p > ALPHA);
    let best_rank = stats::rank_sum(&[1.0; 3], &[2.0; 3]).unwrap();
    assert!(!best_rank.attainable && best_rank.p > ALPHA);
    assert!(
        failures.is_empty(),
        "intervals or tests below their claim:\n{}",
        failures.join("\n")
    );

    let table = table(&intervals, &sizes);
    let doc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/statistics.md");
    let text = std::fs::read_to_string(&doc).unwrap_or_default();
    let (Some(a), Some(b)) = (text.find(BEGIN), text.find(END)) else {
        panic!("{} lacks the coverage table's markers", doc.display());
    };
    let current = &text[a + BEGIN.len()..b];
    if std::env::var("PBRL_STATISTICS").as_deref() == Ok("record") {
        let new = format!("{}{BEGIN}{table}{}", &text[..a], &text[b..]);
        std::fs::write(&doc, new).unwrap();
    } else {
        assert!(
            current == table,
            "docs/statistics.md's coverage table is not what this test measures \
             (PBRL_STATISTICS=record rewrites it):\n{table}"
        );
    }
}
