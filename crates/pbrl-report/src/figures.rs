//! The paper's figures from the recorded results (`pbrl plot`), each as PNG and SVG:
//!
//! - `fig1`: 2×2 panels, one per task: mean evaluation return against agent steps, a curve per
//!   ε and the task-reward baseline, ±1 std bands over seeds;
//! - `fig3`–`fig6`: CartPole, Acrobot, InvertedPendulum, HalfCheetah alone, larger;
//! - `fig7`: Acrobot, one panel per ε, one curve per seed (the failing seeds);
//! - `fig8`: reward-model accuracy after the last outer iteration that trained it, bars by
//!   task × ε: the paper's
//!   number as the authors computed it (mean of per-batch accuracies, delivered labels), and
//!   the pooled accuracy against the delivered and against the true labels;
//! - `fig8-ties`, Fig. 8's companion: the share of tied pairs in every outer iteration, a panel
//!   per task and a line per ε (a tie is labelled "A preferred" by the paper's teacher and no
//!   corruption changes it, so where every pair is a tie ε cannot act);
//! - `fig9` (appendix-E results only, instead of the above): SAC on the two MuJoCo tasks, two
//!   panels in Fig. 1's style;
//! - `final-returns` (every study): the statistics of `results.md` drawn, a panel per task: the
//!   median of the final returns against ε with its distribution-free 95 % interval (below 6
//!   seeds, where none exists, the band is the seeds' range and the axis says so), the
//!   controls and the baseline as flat lines with theirs, the slope against ε in the title;
//! - and, from several directories (`pbrl compare`, [`plot_comparison`]): their final returns
//!   side by side, a panel per task, a bar per directory in each series' group.
//!
//! Text is rendered with `ab_glyph` from a system TrueType font ([`load_font`]); no font file
//! is shipped.

use crate::report::{Curve, Series, TASK_ORDER, accuracies, curves, tasks, tie_shares};
use anyhow::{Context, Result, anyhow};
use pbrl_results::CellReward;
use pbrl_results::{CellRecord, read_study};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Where a sans-serif TrueType font is usually found; `PBRL_FONT` overrides.
const FONT_CANDIDATES: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
    "/Library/Fonts/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// Registers the figures' font once per process.
pub fn load_font() -> Result<()> {
    static LOADED: OnceLock<Result<(), String>> = OnceLock::new();
    LOADED
        .get_or_init(|| {
            let path = match std::env::var_os("PBRL_FONT") {
                Some(p) => PathBuf::from(p),
                None => FONT_CANDIDATES
                    .iter()
                    .map(PathBuf::from)
                    .find(|p| p.is_file())
                    .ok_or_else(|| {
                        "no TrueType font found for the figures' text; install DejaVu Sans \
                         (Debian/Ubuntu: apt install fonts-dejavu-core) or set \
                         PBRL_FONT=/path/to/font.ttf"
                            .to_string()
                    })?,
            };
            let bytes =
                std::fs::read(&path).map_err(|e| format!("PBRL_FONT {}: {e}", path.display()))?;
            // plotters keeps registered fonts for the life of the process.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                .map_err(|_| format!("{} is not a TrueType font", path.display()))
        })
        .clone()
        .map_err(|e| anyhow!(e))
}

fn ge(e: impl std::fmt::Debug) -> anyhow::Error {
    anyhow!("drawing a figure: {e:?}")
}

/// Colour of a series: ε from blue (clean) to red (most corrupted), the baseline black.
fn colour(series: Series, rank: usize) -> RGBColor {
    const PBRL: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    match series {
        Series::Baseline => RGBColor(0, 0, 0),
        Series::Control(CellReward::Constant) => RGBColor(150, 100, 40),
        Series::Control(_) => RGBColor(130, 130, 130),
        Series::Pbrl { .. } => PBRL[rank % PBRL.len()],
    }
}

const SEED_COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

struct Line {
    label: String,
    colour: RGBColor,
    x: Vec<f64>,
    /// (mean, std); std 0 draws no band.
    y: Vec<(f64, f64)>,
    /// An interval per point instead of mean ± std (low, high), e.g. a median's interval.
    band: Option<Vec<(f64, f64)>>,
}

struct CurvePanel {
    title: String,
    x_desc: &'static str,
    y_desc: String,
    lines: Vec<Line>,
}

/// One colour of bars: label, colour, and per group (mean (NaN = absent), std).
type BarSeries = (String, RGBColor, Vec<(f64, f64)>);

struct BarPanel {
    title: String,
    groups: Vec<String>,
    series: Vec<BarSeries>,
    /// The value axis: accuracies (0 to 1.05) unless given.
    y: Option<(String, f64, f64)>,
}

enum Figure {
    Curves {
        title: Option<String>,
        cols: usize,
        panels: Vec<CurvePanel>,
    },
    Bars(Vec<BarPanel>),
}

fn curve_lines(cs: &[Curve], learner: &str) -> Vec<Line> {
    let mut rank = 0;
    cs.iter()
        .map(|c| {
            let col = colour(c.series, rank);
            if matches!(c.series, Series::Pbrl { .. }) {
                rank += 1;
            }
            Line {
                label: format!("{} ({} seeds)", c.series.name(learner), c.seeds.len()),
                colour: col,
                x: c.steps.clone(),
                y: c.mean_std(),
                band: None,
            }
        })
        .collect()
}

fn draw_curves<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &CurvePanel,
    font: u32,
) -> Result<()> {
    let finite = |v: f64| v.is_finite();
    let xmax = p
        .lines
        .iter()
        .flat_map(|l| l.x.iter().copied())
        .filter(|v| finite(*v))
        .fold(0.0, f64::max);
    // Data ending below 1 (an ε axis) is drawn to its end; an empty panel to 1.
    let xmax = match xmax {
        x if x <= 0.0 => 1.0,
        x if x < 1.0 => x * 1.05,
        x => x,
    };
    let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
    for l in &p.lines {
        for &(m, s) in &l.y {
            if m.is_finite() {
                ymin = ymin.min(m - s);
                ymax = ymax.max(m + s);
            }
        }
        for &(lo, hi) in l.band.iter().flatten() {
            if lo.is_finite() && hi.is_finite() {
                ymin = ymin.min(lo);
                ymax = ymax.max(hi);
            }
        }
    }
    if !ymin.is_finite() {
        (ymin, ymax) = (0.0, 1.0);
    }
    // A flat line (Acrobot at −500) still gets a readable range: 1 % of its level.
    let pad = ((ymax - ymin) * 0.05)
        .max(0.01 * ymin.abs().max(ymax.abs()))
        .max(1e-3);
    let entries: Vec<(&str, RGBColor)> = p
        .lines
        .iter()
        .map(|l| (l.label.as_str(), l.colour))
        .collect();
    let area = with_legend_strip(area, &entries, Swatch::Line)?;
    let mut chart = ChartBuilder::on(&area)
        .caption(&p.title, ("sans-serif", font + 6))
        .margin(12)
        .x_label_area_size(font * 2 + 10)
        .y_label_area_size(font * 3 + 20)
        .build_cartesian_2d(0f64..xmax, (ymin - pad)..(ymax + pad))
        .map_err(ge)?;
    chart
        .configure_mesh()
        .x_desc(p.x_desc)
        .y_desc(p.y_desc.as_str())
        .x_label_formatter(&|x| {
            let k = x / 1000.0;
            if x.abs() < 1.0 && (x - x.round()).abs() > 1e-9 {
                format!("{x:.2}")
            } else if x.abs() < 1000.0 && (x - x.round()).abs() > 1e-9 {
                format!("{x:.1}")
            } else if x.abs() < 1000.0 {
                format!("{x:.0}")
            } else if (k - k.round()).abs() < 1e-9 {
                format!("{k:.0}k")
            } else {
                format!("{k:.1}k")
            }
        })
        .label_style(("sans-serif", font))
        .axis_desc_style(("sans-serif", font))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(ge)?;
    for l in &p.lines {
        let pts: Vec<(f64, f64, f64)> =
            l.x.iter()
                .zip(&l.y)
                .filter(|(x, (m, _))| x.is_finite() && m.is_finite())
                .map(|(&x, &(m, s))| (x, m, s))
                .collect();
        if let Some(band) = &l.band {
            let pts: Vec<(f64, (f64, f64))> =
                l.x.iter()
                    .zip(band)
                    .filter(|(x, (lo, hi))| x.is_finite() && lo.is_finite() && hi.is_finite())
                    .map(|(&x, &b)| (x, b))
                    .collect();
            let mut poly: Vec<(f64, f64)> = pts.iter().map(|&(x, (_, hi))| (x, hi)).collect();
            poly.extend(pts.iter().rev().map(|&(x, (lo, _))| (x, lo)));
            chart
                .draw_series(std::iter::once(Polygon::new(
                    poly,
                    l.colour.mix(0.15).filled(),
                )))
                .map_err(ge)?;
        } else if pts.iter().any(|p| p.2 > 0.0) {
            let mut poly: Vec<(f64, f64)> = pts.iter().map(|&(x, m, s)| (x, m + s)).collect();
            poly.extend(pts.iter().rev().map(|&(x, m, s)| (x, m - s)));
            chart
                .draw_series(std::iter::once(Polygon::new(
                    poly,
                    l.colour.mix(0.15).filled(),
                )))
                .map_err(ge)?;
        }
        let c = l.colour;
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|&(x, m, _)| (x, m)),
                c.stroke_width(2),
            ))
            .map_err(ge)?;
    }
    Ok(())
}

fn draw_bars<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &BarPanel) -> Result<()> {
    let n = p.groups.len().max(1);
    let (y_desc, y_lo, y_hi) =
        p.y.clone()
            .unwrap_or_else(|| ("validation accuracy".to_string(), 0.0, 1.05));
    let entries: Vec<(&str, RGBColor)> =
        p.series.iter().map(|(l, c, _)| (l.as_str(), *c)).collect();
    let area = with_legend_strip(area, &entries, Swatch::Bar)?;
    let mut chart = ChartBuilder::on(&area)
        .caption(&p.title, ("sans-serif", 26))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..n as f64, y_lo..y_hi)
        .map_err(ge)?;
    let groups = p.groups.clone();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .y_desc(y_desc)
        // Tick marks fall every half group; only the group centres are named.
        .x_labels(2 * n + 1)
        .x_label_formatter(&|x| {
            let i = x.floor() as usize;
            if (x - x.floor() - 0.5).abs() < 1e-6 {
                groups.get(i).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(ge)?;
    let k = p.series.len().max(1) as f64;
    let width = 0.8 / k;
    for (j, (_, col, vals)) in p.series.iter().enumerate() {
        let col = *col;
        let bars = vals
            .iter()
            .enumerate()
            .filter(|(_, v)| v.0.is_finite())
            .map(|(i, &(m, _))| {
                let x0 = i as f64 + 0.1 + j as f64 * width;
                let base = 0f64.clamp(y_lo, y_hi);
                Rectangle::new([(x0, base), (x0 + width * 0.9, m)], col.filled())
            });
        chart.draw_series(bars).map_err(ge)?;
        let whiskers = vals
            .iter()
            .enumerate()
            .filter(|(_, v)| v.0.is_finite())
            .map(|(i, &(m, s))| {
                let xc = i as f64 + 0.1 + (j as f64 + 0.45) * width;
                PathElement::new(
                    vec![(xc, (m - s).max(y_lo)), (xc, (m + s).min(y_hi))],
                    BLACK.stroke_width(1),
                )
            });
        chart.draw_series(whiskers).map_err(ge)?;
    }
    Ok(())
}

/// How a legend entry shows its series: a filled square (a bar) or a short line (a curve).
#[derive(Clone, Copy)]
enum Swatch {
    Bar,
    Line,
}

/// Font size of a legend strip's labels.
const LEGEND_FONT: u32 = 16;
/// Height of one row of a legend strip.
const LEGEND_ROW_PX: u32 = 26;
/// A legend entry's swatch width, the gap after it, and the space between entries.
const LEGEND_SWATCH_PX: i32 = 20;
const LEGEND_GAP_PX: i32 = 6;
const LEGEND_SPACE_PX: i32 = 24;

/// One row of a legend strip: its entries (index into the entries, the entry's width in
/// pixels) and the row's width.
type LegendRow = (Vec<(usize, i32)>, i32);

/// The legend entries laid out in rows that fit `width` pixels; one row where they all fit.
fn legend_rows<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(&str, RGBColor)],
    font: &TextStyle,
    width: u32,
) -> Result<Vec<LegendRow>> {
    let mut rows: Vec<LegendRow> = Vec::new();
    for (i, (label, _)) in entries.iter().enumerate() {
        let (w, _) = area.estimate_text_size(label, font).map_err(ge)?;
        let w = LEGEND_SWATCH_PX + LEGEND_GAP_PX + w as i32;
        match rows.last_mut() {
            Some((row, used)) if *used + LEGEND_SPACE_PX + w <= width as i32 => {
                row.push((i, w));
                *used += LEGEND_SPACE_PX + w;
            }
            _ => rows.push((vec![(i, w)], w)),
        }
    }
    Ok(rows)
}

/// Splits `area` into the panel and a strip under it holding the legend of `entries`
/// (label, colour), in as many centred rows as the width needs: inside the plot any corner
/// can hide data (the last ε, the last iterations, a bar that reaches the top or the bottom).
fn with_legend_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(&str, RGBColor)],
    swatch: Swatch,
) -> Result<DrawingArea<DB, Shift>> {
    let (w, h) = area.dim_in_pixel();
    let font: TextStyle = ("sans-serif", LEGEND_FONT).into_font().into();
    let rows = legend_rows(area, entries, &font, w.saturating_sub(24))?;
    let strip_h = (rows.len() as u32 * LEGEND_ROW_PX + 8).min(h / 2);
    let (panel, strip) = area.split_vertically(h.saturating_sub(strip_h));
    for (r, (row, used)) in rows.iter().enumerate() {
        let y = 4 + r as i32 * LEGEND_ROW_PX as i32 + LEGEND_ROW_PX as i32 / 2;
        let mut x = ((w as i32 - used) / 2).max(0);
        for &(i, width) in row {
            let (label, col) = entries[i];
            match swatch {
                Swatch::Bar => strip.draw(&Rectangle::new(
                    [(x + 3, y - 7), (x + 17, y + 7)],
                    col.filled(),
                )),
                Swatch::Line => strip.draw(&PathElement::new(
                    vec![(x, y), (x + LEGEND_SWATCH_PX, y)],
                    col.stroke_width(2),
                )),
            }
            .map_err(ge)?;
            strip
                .draw(&Text::new(
                    label,
                    (x + LEGEND_SWATCH_PX + LEGEND_GAP_PX, y),
                    font.pos(Pos::new(HPos::Left, VPos::Center)),
                ))
                .map_err(ge)?;
            x += width + LEGEND_SPACE_PX;
        }
    }
    Ok(panel)
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure) -> Result<()> {
    root.fill(&WHITE).map_err(ge)?;
    match fig {
        Figure::Curves {
            title,
            cols,
            panels,
        } => {
            let inner = match title {
                Some(t) => root.titled(t, ("sans-serif", 30)).map_err(ge)?,
                None => root.clone(),
            };
            let rows = panels.len().div_ceil(*cols).max(1);
            let areas = inner.split_evenly((rows, *cols));
            let font = if panels.len() > 1 { 16 } else { 20 };
            for (p, a) in panels.iter().zip(areas.iter()) {
                draw_curves(a, p, font)?;
            }
        }
        Figure::Bars(panels) => {
            let areas = root.split_evenly((1, panels.len().max(1)));
            for (p, a) in panels.iter().zip(areas.iter()) {
                draw_bars(a, p)?;
            }
        }
    }
    root.present().map_err(ge)
}

fn render(dir: &Path, name: &str, size: (u32, u32), fig: &Figure) -> Result<Vec<PathBuf>> {
    let png = dir.join(format!("{name}.png"));
    let svg = dir.join(format!("{name}.svg"));
    draw(BitMapBackend::new(&png, size).into_drawing_area(), fig)
        .with_context(|| png.display().to_string())?;
    draw(SVGBackend::new(&svg, size).into_drawing_area(), fig)
        .with_context(|| svg.display().to_string())?;
    Ok(vec![png, svg])
}

fn short(task: &str) -> String {
    task.rsplit_once("-v").map_or(task, |(n, _)| n).to_string()
}

fn task_panel(records: &[CellRecord], task: &str) -> CurvePanel {
    CurvePanel {
        title: short(task),
        x_desc: "agent steps",
        y_desc: "evaluation return".into(),
        lines: curve_lines(&curves(records, task), crate::report::learner(records)),
    }
}

/// Draws every figure the results allow into `root/figures`; returns the files written. In a
/// study with a methods axis: each method's figures in `figures/METHOD/`, and `methods` (final
/// return against ε, a line per method, per task) in `figures/`.
pub fn plot_all(root: &Path) -> Result<Vec<PathBuf>> {
    load_font()?;
    let records = read_study(root)?;
    anyhow::ensure!(
        !records.is_empty(),
        "{} holds no completed cell",
        root.display()
    );
    let methods = crate::report::methods(&records);
    if methods.is_empty() {
        return plot_records(&root.join("figures"), &records);
    }
    let mut out = Vec::new();
    for m in &methods {
        let dir = root.join("figures").join(m);
        out.extend(plot_records(&dir, &crate::report::of_method(&records, m))?);
    }
    out.extend(plot_methods(&root.join("figures"), &records, &methods)?);
    out.extend(plot_methods_accuracy(
        &root.join("figures"),
        &records,
        &methods,
    )?);
    Ok(out)
}

/// A point of a per-method line against ε: (ε, estimate, band low, band high).
type MethodPoint = (f64, f64, f64, f64);

/// Reference lines of a task's panel that belong to no method (e.g. a control), given the
/// panel's ε range.
type References<'a> = &'a dyn Fn(&str, (f64, f64)) -> Vec<Line>;

/// A per-method figure's file name, title and value axis.
struct MethodFigure<'a> {
    name: &'a str,
    title: &'a str,
    y_desc: &'a str,
}

/// A figure of panels per task, a line per method against ε with a band: `points` gives a
/// method's points from its cells of a task, `references` the task's other lines.
fn plot_per_method(
    dir: &Path,
    figure: MethodFigure,
    records: &[pbrl_results::CellRecord],
    methods: &[String],
    points: &dyn Fn(&[pbrl_results::CellRecord], &str) -> Vec<MethodPoint>,
    references: References,
) -> Result<Vec<PathBuf>> {
    let MethodFigure {
        name,
        title,
        y_desc,
    } = figure;
    let tasks = tasks(records);
    let panels = tasks
        .iter()
        .map(|task| {
            let mut lines: Vec<Line> = methods
                .iter()
                .enumerate()
                .map(|(j, m)| {
                    let mut pts = points(&crate::report::of_method(records, m), task);
                    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                    Line {
                        label: m.clone(),
                        colour: SEED_COLOURS[j % SEED_COLOURS.len()],
                        x: pts.iter().map(|p| p.0).collect(),
                        y: pts.iter().map(|p| (p.1, 0.0)).collect(),
                        band: Some(pts.iter().map(|p| (p.2, p.3)).collect()),
                    }
                })
                .collect();
            let xs = lines.iter().flat_map(|l| l.x.iter().copied());
            let span = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x), hi.max(x))
            });
            if span.0 <= span.1 {
                lines.extend(references(task, span));
            }
            CurvePanel {
                title: short(task),
                x_desc: "ε (label flip rate)",
                y_desc: y_desc.into(),
                lines,
            }
        })
        .collect();
    let fig = Figure::Curves {
        title: Some(title.into()),
        cols: tasks.len().clamp(1, 2),
        panels,
    };
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let rows = tasks.len().div_ceil(2).max(1) as u32;
    render(dir, name, (1600, 600 * rows), &fig)
}

/// The fewest seeds of any series in `records`: whether the figures' bands are intervals.
fn min_seeds(records: &[CellRecord]) -> usize {
    tasks(records)
        .iter()
        .map(|t| fewest_seeds(&crate::report::final_returns(records, t)))
        .min()
        .unwrap_or(0)
}

/// The fewest seeds of any of one task's series (`final_returns`); 0 without any.
fn fewest_seeds(finals: &[(Series, Vec<f64>)]) -> usize {
    finals.iter().map(|(_, v)| v.len()).min().unwrap_or(0)
}

/// Per task, the median of the final returns against ε, a line per method with its 95 %
/// interval (or the seeds' range, below 6 seeds) as a band.
fn plot_methods(
    dir: &Path,
    records: &[pbrl_results::CellRecord],
    methods: &[String],
) -> Result<Vec<PathBuf>> {
    plot_per_method(
        dir,
        MethodFigure {
            name: "methods",
            title: "Final return against the label flip rate, per method",
            y_desc: crate::stats::band_label(min_seeds(records)),
        },
        records,
        methods,
        &|cells, task| {
            crate::report::final_returns(cells, task)
                .into_iter()
                .filter_map(|(s, v)| match s {
                    Series::Pbrl { epsilon } => {
                        crate::stats::band(&v).map(|(m, lo, hi)| (epsilon, m, lo, hi))
                    }
                    _ => None,
                })
                .collect()
        },
        // Each control (no preferences read) as a flat line across the ε range with its
        // interval: the level a method must beat to have learnt anything from the labels.
        &|task, span| reference_lines(records, task, span),
    )
}

/// The series of `task` that do not vary with ε (the controls, the task-reward baseline), each
/// as a flat line across the ε range `(lo, hi)` at the median of its final returns, with its
/// 95 % interval (or the seeds' range, below 6 seeds) as a band.
fn reference_lines(records: &[CellRecord], task: &str, (lo, hi): (f64, f64)) -> Vec<Line> {
    let learner = crate::report::learner(records);
    crate::report::final_returns(records, task)
        .into_iter()
        .filter(|(s, _)| !matches!(s, Series::Pbrl { .. }))
        .filter_map(|(s, v)| Some((s, crate::stats::band(&v)?)))
        .map(|(s, (m, low, high))| Line {
            label: s.name(learner),
            colour: colour(s, 0),
            x: vec![lo, hi],
            y: vec![(m, 0.0); 2],
            band: Some(vec![(low, high); 2]),
        })
        .collect()
}

/// The statistics of `results.md` as a figure: per task, the median of the PbRL agents' final
/// returns against ε with its 95 % interval (or the seeds' range), the controls and the
/// task-reward baseline as flat lines with theirs, and the slope against ε in the title
/// (marked where the report's gate withholds its verdict).
fn final_returns_figure(records: &[CellRecord]) -> Figure {
    let tasks = tasks(records);
    let gates = crate::report::gates(records, &tasks);
    let panels = tasks
        .iter()
        .map(|task| {
            let finals = crate::report::final_returns(records, task);
            let mut pts: Vec<MethodPoint> = finals
                .iter()
                .filter_map(|(s, v)| match s {
                    Series::Pbrl { epsilon } => {
                        crate::stats::band(v).map(|(m, lo, hi)| (*epsilon, m, lo, hi))
                    }
                    _ => None,
                })
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            let span = (
                pts.first().map_or(0.0, |p| p.0),
                pts.last().map_or(0.5, |p| p.0),
            );
            let mut lines = vec![Line {
                label: "PbRL (median)".into(),
                colour: colour(Series::Pbrl { epsilon: 0.0 }, 0),
                x: pts.iter().map(|p| p.0).collect(),
                y: pts.iter().map(|p| (p.1, 0.0)).collect(),
                band: Some(pts.iter().map(|p| (p.2, p.3)).collect()),
            }];
            lines.extend(reference_lines(records, task, span));
            let slope = crate::report::slope_test(records, task).and_then(|t| t.interval);
            let withheld = gates
                .iter()
                .any(|(t, g)| t == task && matches!(g, crate::report::Gate::Failed(_)));
            let title = match slope {
                Some(i) if !i.estimate.is_nan() => format!(
                    "{}: slope {:.0} [{:.0}, {:.0}]{}",
                    short(task),
                    i.estimate,
                    i.low,
                    i.high,
                    if withheld {
                        ", verdict withheld (gate)"
                    } else {
                        ""
                    }
                ),
                _ => short(task),
            };
            CurvePanel {
                title,
                x_desc: "ε (label flip rate)",
                // This task's seeds: a study may give tasks different numbers of them.
                y_desc: crate::stats::band_label(fewest_seeds(&finals)).into(),
                lines,
            }
        })
        .collect();
    Figure::Curves {
        title: Some("Final return against the label flip rate".into()),
        cols: tasks.len().clamp(1, 2),
        panels,
    }
}

/// Per task, the reward model's validation accuracy against the true labels at the last outer
/// iteration against ε, a line per method (mean over seeds, ± one std as a band).
fn plot_methods_accuracy(
    dir: &Path,
    records: &[pbrl_results::CellRecord],
    methods: &[String],
) -> Result<Vec<PathBuf>> {
    plot_per_method(
        dir,
        MethodFigure {
            name: "methods-accuracy",
            title: "Reward-model accuracy against the true labels, per method",
            y_desc: "accuracy vs true labels (last outer)",
        },
        records,
        methods,
        &|cells, task| {
            let cells: Vec<&pbrl_results::CellRecord> = cells
                .iter()
                .filter(|r| r.spec.task.env_id == task && r.spec.reward.is_learned())
                .collect();
            let mut eps: Vec<f64> = cells.iter().map(|r| r.spec.epsilon).collect();
            eps.sort_by(f64::total_cmp);
            eps.dedup();
            eps.iter()
                .map(|&e| {
                    let v = cells
                        .iter()
                        .filter(|r| r.spec.epsilon == e)
                        .filter_map(|r| crate::report::last_trained(r).map(|o| o.val_accuracy_true))
                        .filter(|x| x.is_finite());
                    let (m, sd) = crate::stats::mean_sd(v);
                    (e, m, m - sd, m + sd)
                })
                .filter(|p| p.1.is_finite())
                .collect()
        },
        &|_, _| Vec::new(),
    )
}

/// The figures of one set of cells (a study, or one method of it) into `dir`.
fn plot_records(dir: &Path, records: &[pbrl_results::CellRecord]) -> Result<Vec<PathBuf>> {
    let records = records.to_vec();
    let dir = dir.to_path_buf();
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let tasks = tasks(&records);
    let mut out = Vec::new();
    if crate::report::learner(&records) == "SAC" {
        // Appendix E: Fig. 9, the two MuJoCo tasks side by side, in Fig. 1's style.
        let fig9 = Figure::Curves {
            title: Some("SAC on preference data with different error rates".into()),
            cols: tasks.len().clamp(1, 2),
            panels: tasks.iter().map(|t| task_panel(&records, t)).collect(),
        };
        out.extend(render(&dir, "fig9", (1600, 650), &fig9)?);
        let rows = tasks.len().div_ceil(2).max(1) as u32;
        let finals = final_returns_figure(&records);
        out.extend(render(&dir, "final-returns", (1600, 600 * rows), &finals)?);
        return Ok(out);
    }
    let fig1 = Figure::Curves {
        title: Some("PPO on preference data with different error rates".into()),
        cols: if tasks.len() == 1 { 1 } else { 2 },
        panels: tasks.iter().map(|t| task_panel(&records, t)).collect(),
    };
    out.extend(render(&dir, "fig1", (1600, 1200), &fig1)?);
    for t in &tasks {
        if let Some(i) = TASK_ORDER.iter().position(|o| o == t) {
            let fig = Figure::Curves {
                title: None,
                cols: 1,
                panels: vec![task_panel(&records, t)],
            };
            out.extend(render(&dir, &format!("fig{}", 3 + i), (1000, 700), &fig)?);
        }
    }
    if tasks.iter().any(|t| t == "Acrobot-v1") {
        let panels = curves(&records, "Acrobot-v1")
            .into_iter()
            .filter(|c| matches!(c.series, Series::Pbrl { .. }))
            .map(|c| CurvePanel {
                title: format!("Acrobot, {}", c.series.name("PPO")),
                x_desc: "agent steps",
                y_desc: "evaluation return".into(),
                lines: c
                    .seeds
                    .iter()
                    .enumerate()
                    .map(|(i, (seed, v))| Line {
                        label: format!("seed {seed}"),
                        colour: SEED_COLOURS[i % SEED_COLOURS.len()],
                        x: c.steps.clone(),
                        y: v.iter().map(|&m| (m, 0.0)).collect(),
                        band: None,
                    })
                    .collect(),
            })
            .collect();
        let fig7 = Figure::Curves {
            title: Some("Acrobot: every seed of the PbRL agent".into()),
            cols: 2,
            panels,
        };
        out.extend(render(&dir, "fig7", (1600, 1200), &fig7)?);
    }
    let accs: Vec<_> = tasks.iter().map(|t| accuracies(&records, t)).collect();
    let mut epsilons: Vec<f64> = accs.iter().flatten().map(|a| a.epsilon).collect();
    epsilons.sort_by(f64::total_cmp);
    epsilons.dedup();
    let bars = |title: &str, pick: fn(&crate::report::Accuracy) -> (f64, f64)| BarPanel {
        title: title.into(),
        groups: tasks.iter().map(|t| short(t)).collect(),
        series: epsilons
            .iter()
            .enumerate()
            .map(|(j, &e)| {
                (
                    format!("ε = {e}"),
                    colour(Series::Pbrl { epsilon: e }, j),
                    accs.iter()
                        .map(|a| {
                            a.iter()
                                .find(|x| x.epsilon == e)
                                .map_or((f64::NAN, 0.0), pick)
                        })
                        .collect(),
                )
            })
            .collect(),
        y: None,
    };
    let fig8 = Figure::Bars(vec![
        bars("paper: mean of batch accuracies, delivered labels", |a| {
            a.paper
        }),
        bars("pooled, against the delivered labels", |a| a.delivered),
        bars("pooled, against the true labels", |a| a.true_labels),
    ]);
    out.extend(render(&dir, "fig8", (2400, 700), &fig8)?);
    let ties = Figure::Curves {
        title: Some("Share of tied pairs in each outer iteration".into()),
        cols: if tasks.len() == 1 { 1 } else { 2 },
        panels: tasks
            .iter()
            .map(|t| CurvePanel {
                title: short(t),
                x_desc: "outer iteration",
                y_desc: "tied pairs / pairs".into(),
                lines: tie_shares(&records, t)
                    .into_iter()
                    .enumerate()
                    .map(|(j, (e, per))| Line {
                        label: format!("ε = {e}"),
                        colour: colour(Series::Pbrl { epsilon: e }, j),
                        x: (1..=per.len()).map(|d| d as f64).collect(),
                        y: per,
                        band: None,
                    })
                    .collect(),
            })
            .collect(),
    };
    out.extend(render(&dir, "fig8-ties", (1600, 1200), &ties)?);
    let rows = tasks.len().div_ceil(2).max(1) as u32;
    let finals = final_returns_figure(&records);
    out.extend(render(&dir, "final-returns", (1600, 600 * rows), &finals)?);
    Ok(out)
}

/// Final returns of several results directories side by side (`pbrl compare`): a panel per
/// task, a group of bars per series (each ε, the controls, the baseline), a bar per directory
/// (mean ± std over seeds of the last evaluation). Written as `NAME.png` and `NAME.svg` in
/// `out`; `studies` pairs a label with a directory.
pub fn plot_comparison(
    studies: &[(String, PathBuf)],
    out: &Path,
    name: &str,
) -> Result<Vec<PathBuf>> {
    anyhow::ensure!(!studies.is_empty(), "compare: no results directory given");
    let _ = load_font();
    let records: Vec<Vec<pbrl_results::CellRecord>> = studies
        .iter()
        .map(|(_, d)| pbrl_results::read_study(d))
        .collect::<Result<_>>()?;
    let all: Vec<pbrl_results::CellRecord> = records.iter().flatten().cloned().collect();
    let tasks = tasks(&all);
    let learner = crate::report::learner(&all);
    let mut panels = Vec::new();
    for task in &tasks {
        let per_dir: Vec<Vec<(Series, (f64, f64))>> = records
            .iter()
            .map(|rs| {
                crate::report::final_returns(rs, task)
                    .into_iter()
                    .map(|(s, v)| (s, crate::stats::mean_sd(v.into_iter())))
                    .collect()
            })
            .collect();
        let mut series: Vec<Series> = per_dir.iter().flatten().map(|(s, _)| *s).collect();
        series.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
        series.dedup();
        let values = |d: &Vec<(Series, (f64, f64))>| -> Vec<(f64, f64)> {
            series
                .iter()
                .map(|s| {
                    d.iter()
                        .find(|(x, _)| x == s)
                        .map_or((f64::NAN, 0.0), |(_, v)| *v)
                })
                .collect()
        };
        let (lo, hi) = per_dir
            .iter()
            .flatten()
            .fold((0f64, 0f64), |(lo, hi), (_, (m, s))| {
                (lo.min(m - s), hi.max(m + s))
            });
        let pad = 0.08 * (hi - lo).max(1.0);
        panels.push(BarPanel {
            title: short(task),
            groups: series
                .iter()
                .map(|s| match s {
                    Series::Pbrl { epsilon } => format!("ε = {epsilon}"),
                    Series::Control(c) => c.name().to_string(),
                    Series::Baseline => "task reward".to_string(),
                })
                .collect(),
            series: studies
                .iter()
                .zip(&per_dir)
                .enumerate()
                .map(|(j, ((label, _), d))| {
                    (
                        label.clone(),
                        SEED_COLOURS[j % SEED_COLOURS.len()],
                        values(d),
                    )
                })
                .collect(),
            y: Some((format!("final return ({learner})"), lo - pad, hi + pad)),
        });
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let width = 800 * panels.len().max(1) as u32;
    render(out, name, (width, 700), &Figure::Bars(panels))
}

/// Each task's threshold in the benchmark's `summary.csv` (`task,seed,score,reading,threshold,
/// source`), when the directory has one.
fn bench_thresholds(dir: &Path) -> Result<std::collections::BTreeMap<String, f64>> {
    let path = dir.join("summary.csv");
    let mut out = std::collections::BTreeMap::new();
    if !path.exists() {
        return Ok(out);
    }
    let mut r = csv::Reader::from_path(&path).with_context(|| path.display().to_string())?;
    let headers = r.headers()?.clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{} has no {name} column", path.display()))
    };
    let (task, threshold) = (column("task")?, column("threshold")?);
    for (i, row) in r.records().enumerate() {
        let row = row.with_context(|| format!("{} row {}", path.display(), i + 2))?;
        let th: f64 = row[threshold].parse().with_context(|| {
            format!(
                "{} row {}: threshold {:?}",
                path.display(),
                i + 2,
                &row[threshold]
            )
        })?;
        out.insert(row[task].to_string(), th);
    }
    Ok(out)
}

/// Points of a binned training curve.
const BINS: usize = 40;

/// The learning curves of a learning benchmark from its recorded files: `cargo xtask bench ppo`'s
/// training episodes (`TASK-seedK.csv`: `global_step,episode_return`; per task the mean
/// training-episode return in 40 step bins) or `cargo xtask bench sac`'s evaluations
/// (`step,eval_mean`; per task the evaluations as recorded), mean ± std over seeds, with the
/// benchmark's threshold (from its `summary.csv`). Writes `learning_curves.png` and `.svg` into
/// `dir`.
pub fn plot_learning_curves(dir: &Path) -> Result<Vec<PathBuf>> {
    const PPO: &str = "global_step,episode_return";
    const SAC: &str = "step,eval_mean";
    load_font()?;
    let thresholds = bench_thresholds(dir)?;
    let mut runs: std::collections::BTreeMap<String, Vec<Vec<(f64, f64)>>> = Default::default();
    let mut kind: Option<(String, PathBuf)> = None;
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let p = entry?.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let Some((task, _)) = name
            .strip_suffix(".csv")
            .and_then(|n| n.rsplit_once("-seed"))
        else {
            continue;
        };
        let mut r = csv::Reader::from_path(&p).with_context(|| p.display().to_string())?;
        let header = r
            .headers()
            .with_context(|| p.display().to_string())?
            .iter()
            .collect::<Vec<_>>()
            .join(",");
        anyhow::ensure!(
            header == PPO || header == SAC,
            "{}: header {header:?}, expected {PPO:?} (bench ppo) or {SAC:?} (bench sac)",
            p.display()
        );
        match &kind {
            None => kind = Some((header.clone(), p.clone())),
            Some((k, first)) => anyhow::ensure!(
                *k == header,
                "{} ({header}) and {} ({k}) are of two benchmarks; plot each directory alone",
                p.display(),
                first.display()
            ),
        }
        let rows: Vec<(f64, f64)> = r
            .deserialize()
            .collect::<Result<_, _>>()
            .with_context(|| format!("{}: expected {header} rows", p.display()))?;
        runs.entry(task.to_string()).or_default().push(rows);
    }
    let Some((kind, _)) = kind else {
        anyhow::bail!(
            "{} holds no TASK-seedK.csv files (run `cargo xtask bench ppo` or `bench sac` first)",
            dir.display()
        );
    };
    let sac = kind == SAC;
    let mut order: Vec<&String> = runs.keys().collect();
    order.sort_by_key(|t| TASK_ORDER.iter().position(|o| o == t).unwrap_or(usize::MAX));
    let panels = order
        .iter()
        .map(|task| {
            let seeds = &runs[*task];
            let max_step = seeds
                .iter()
                .flat_map(|s| s.iter().map(|e| e.0))
                .fold(0.0, f64::max);
            let (x, y) = if sac {
                evaluation_curve(seeds)
            } else {
                binned_episodes(seeds, max_step)
            };
            let mut lines = vec![Line {
                label: format!(
                    "{}, published settings ({} seeds)",
                    if sac { "SAC" } else { "PPO" },
                    seeds.len()
                ),
                colour: RGBColor(31, 119, 180),
                x,
                y,
                band: None,
            }];
            if let Some(&th) = thresholds.get(task.as_str()) {
                lines.push(Line {
                    label: format!("threshold {th}"),
                    colour: RGBColor(214, 39, 40),
                    x: vec![0.0, max_step],
                    y: vec![(th, 0.0), (th, 0.0)],
                    band: None,
                });
            }
            CurvePanel {
                title: short(task),
                x_desc: "environment steps",
                y_desc: if sac {
                    "evaluation return (10 episodes, deterministic)".into()
                } else {
                    "training episode return".into()
                },
                lines,
            }
        })
        .collect();
    let fig = Figure::Curves {
        title: Some(format!(
            "{} learning benchmark on the environment reward",
            if sac { "SAC" } else { "PPO" }
        )),
        cols: 2,
        panels,
    };
    render(dir, "learning_curves", (1600, 1200), &fig)
}

/// Per seed, the mean return of the episodes that ended in each of 40 step bins, carried
/// forward over bins where none ended; mean ± std over seeds.
fn binned_episodes(seeds: &[Vec<(f64, f64)>], max_step: f64) -> (Vec<f64>, Vec<(f64, f64)>) {
    let width = max_step / BINS as f64;
    let x: Vec<f64> = (0..BINS).map(|b| (b as f64 + 1.0) * width).collect();
    let binned: Vec<Vec<f64>> = seeds
        .iter()
        .map(|eps| {
            let mut last = f64::NAN;
            (0..BINS)
                .map(|b| {
                    let (lo, hi) = (b as f64 * width, (b as f64 + 1.0) * width);
                    let v: Vec<f64> = eps
                        .iter()
                        .filter(|e| e.0 > lo && e.0 <= hi)
                        .map(|e| e.1)
                        .collect();
                    if !v.is_empty() {
                        last = v.iter().sum::<f64>() / v.len() as f64;
                    }
                    last
                })
                .collect()
        })
        .collect();
    let y = (0..BINS)
        .map(|b| crate::stats::mean_sd(binned.iter().map(|s| s[b]).filter(|v| v.is_finite())))
        .collect();
    (x, y)
}

/// The evaluations at each step some seed recorded, mean ± std over the seeds that have one.
fn evaluation_curve(seeds: &[Vec<(f64, f64)>]) -> (Vec<f64>, Vec<(f64, f64)>) {
    let mut steps: Vec<f64> = seeds.iter().flat_map(|s| s.iter().map(|e| e.0)).collect();
    steps.sort_by(f64::total_cmp);
    steps.dedup();
    let y = steps
        .iter()
        .map(|&x| {
            crate::stats::mean_sd(
                seeds
                    .iter()
                    .filter_map(|s| s.iter().find(|e| e.0 == x).map(|e| e.1)),
            )
        })
        .collect();
    (steps, y)
}

/// The label-budget curve (`label-budget.png`, `.svg` in `out`): per task, the median of the
/// ε = 0 agents' final returns against the total number of labels with its 95 % interval (or
/// the seeds' range, below 6 seeds), the controls and the task-reward baseline as flat lines
/// with theirs.
pub fn plot_label_budget(
    points: &[crate::report::BudgetPoint],
    out: &Path,
) -> Result<Vec<PathBuf>> {
    let _ = load_font();
    let all: Vec<CellRecord> = points.iter().flat_map(|p| p.1.iter().cloned()).collect();
    let learner = crate::report::learner(&all);
    let tasks = tasks(&all);
    let span = (
        points.first().map_or(0.0, |p| p.0 as f64),
        points.last().map_or(1.0, |p| p.0 as f64),
    );
    let panels = tasks
        .iter()
        .map(|task| {
            let pts: Vec<(f64, f64, f64, f64)> = crate::report::budget_finals(points, task)
                .into_iter()
                .filter_map(|(b, v)| {
                    crate::stats::band(&v).map(|(m, lo, hi)| (b as f64, m, lo, hi))
                })
                .collect();
            let mut lines = vec![Line {
                label: "PbRL, ε = 0 (median)".into(),
                colour: colour(Series::Pbrl { epsilon: 0.0 }, 0),
                x: pts.iter().map(|p| p.0).collect(),
                y: pts.iter().map(|p| (p.1, 0.0)).collect(),
                band: Some(pts.iter().map(|p| (p.2, p.3)).collect()),
            }];
            for (s, v) in crate::report::budget_references(points, task) {
                if let Some((m, lo, hi)) = crate::stats::band(&v) {
                    lines.push(Line {
                        label: s.name(learner),
                        colour: colour(s, 0),
                        x: vec![span.0, span.1],
                        y: vec![(m, 0.0); 2],
                        band: Some(vec![(lo, hi); 2]),
                    });
                }
            }
            CurvePanel {
                title: short(task),
                x_desc: "labels in all",
                y_desc: crate::stats::band_label(min_seeds(&all)).into(),
                lines,
            }
        })
        .collect();
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let fig = Figure::Curves {
        title: Some("Final return against the label budget (clean labels)".into()),
        cols: tasks.len().clamp(1, 2),
        panels,
    };
    render(out, "label-budget", (1600, 700), &fig)
}
