//! The closure's files: `closure.csv`/`.md` (bias and coverage per Table I
//! quantity and per fit window), `closure_campaigns.csv`/`.md` (every
//! campaign's Table I row), the figure `closure.svg`/`.png`, and
//! `README.md` with the command that made them. Everything is written by
//! the store's atomic writer and is a function of the inputs alone (no
//! timings), so a rerun with the same command gives the same bytes.

use std::path::{Path, PathBuf};

use crate::analysis::table1::Param;
use crate::report::plot::{Axis, Dash, Figure, LegendAt, Panel, Pt, Series};
use crate::report::style;
use crate::store::{Store, Table, TableError, atomic};

use super::summary::GAUSS_COVER;
use super::{ClosureError, Design, Estimates, Row, Settings};

/// Name of the figure (`closure.svg`, `closure.png`).
pub const FIGURE: &str = "closure";

/// Everything the files say besides the numbers.
#[derive(Debug, Clone)]
pub struct Context<'a> {
    /// The exact command that made the files.
    pub command: String,
    /// Where the p–σ correlation came from, in words.
    pub corr_source: String,
    /// The design.
    pub design: &'a Design,
    /// The settings.
    pub settings: &'a Settings,
}

fn te(what: &str) -> impl Fn(TableError) -> ClosureError + '_ {
    move |source| ClosureError::Table {
        what: what.to_string(),
        source,
    }
}

/// `value ± error` with the error to two significant digits.
fn plus_minus(v: f64, e: f64) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    if !e.is_finite() || e <= 0.0 {
        return format!("{v:.3}");
    }
    let digits = (1 - e.log10().floor() as i32).clamp(0, 8) as usize;
    format!("{v:.digits$} ± {e:.digits$}")
}

fn g3(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3e}")
    } else {
        "—".into()
    }
}

/// Table `closure`: one row per (scope, window, quantity).
///
/// # Errors
/// Never for rows from [`super::summarise`].
pub fn table(rows: &[Row], ctx: &Context<'_>) -> Result<Table, ClosureError> {
    let s = |f: &dyn Fn(&Row) -> String| rows.iter().map(f).collect::<Vec<String>>();
    let f = |g: &dyn Fn(&Row) -> f64| rows.iter().map(g).collect::<Vec<f64>>();
    let t = Table::new("closure")
        .with_str(
            "scope",
            "",
            "table1: Table I's corrected row with its statistical errors; table1_tot: with its total errors; window: one fit window (verdict ok); window_any: one corrected window, any verdict",
            s(&|r| r.scope.into()),
        )
        .and_then(|t| t.with_str("model", "", "scaling form fitted", s(&|r| r.model.into())))
        .and_then(|t| {
            t.with_str(
                "observable",
                "",
                "observable fitted (Table I pools p and sigma)",
                s(&|r| r.observable.clone()),
            )
        })
        .and_then(|t| t.with_f64("gdot_max", "1/tau_e", "window's largest strain rate", f(&|r| r.gdot_max)))
        .and_then(|t| t.with_f64("x_max", "1", "window's largest |x|", f(&|r| r.x_max)))
        .and_then(|t| t.with_str("parameter", "", "Table I quantity", s(&|r| r.param.name().into())))
        .and_then(|t| t.with_f64("truth", "1", "value the campaigns were drawn at", f(&|r| r.truth)))
        .and_then(|t| {
            t.with_u64(
                "n",
                "",
                "campaigns with a result (Table I ok or provisional; window verdict ok)",
                rows.iter().map(|r| r.stats.n as u64).collect(),
            )
        })
        .and_then(|t| t.with_f64("mean_pull", "1", "mean of (estimate - truth)/error", f(&|r| r.stats.mean_pull)))
        .and_then(|t| t.with_f64("mean_pull_err", "1", "its standard error", f(&|r| r.stats.mean_pull_err)))
        .and_then(|t| t.with_f64("pull_sd", "1", "standard deviation of the pulls", f(&|r| r.stats.pull_sd)))
        .and_then(|t| t.with_f64("cover1", "1", "fraction with |pull| <= 1 (0.683 for honest errors)", f(&|r| r.stats.cover1)))
        .and_then(|t| t.with_f64("cover1_err", "1", "its binomial error", f(&|r| r.stats.cover1_err)))
        .and_then(|t| t.with_f64("cover2", "1", "fraction with |pull| <= 2 (0.954 for honest errors)", f(&|r| r.stats.cover2)))
        .and_then(|t| t.with_f64("cover2_err", "1", "its binomial error", f(&|r| r.stats.cover2_err)))
        .and_then(|t| t.with_f64("mean_value", "1", "mean estimate", f(&|r| r.stats.mean_value)))
        .and_then(|t| t.with_f64("value_sd", "1", "realised scatter of the estimates", f(&|r| r.stats.value_sd)))
        .and_then(|t| t.with_f64("median_err", "1", "median stated error", f(&|r| r.stats.median_err)))
        .and_then(|t| {
            t.with_f64(
                "widen",
                "1",
                "factor on the stated errors that gives a 1-sigma coverage of 0.683 (the 68.3 % quantile of |pull|, at least 1)",
                f(&|r| r.stats.widen),
            )
        })
        .and_then(|t| {
            t.with_f64(
                "forecast_err",
                "1",
                "forecast's Fisher error at the truth (Table I: median over the corrected windows)",
                f(&|r| r.forecast_err),
            )
        })
        .and_then(|t| t.with_f64("mean_points", "", "mean points the fits with a result selected", f(&|r| r.mean_points)))
        .and_then(|t| t.with_f64("forecast_points", "", "points the truth's x selects in the window", f(&|r| r.forecast_points)))
        .and_then(|t| {
            t.with_f64(
                "local_min",
                "1",
                "fraction of fits on the truth's point count whose chi2 exceeds the truth's on those points",
                f(&|r| r.local_min),
            )
        })
        .map_err(te("closure"))?;
    Ok(t.with_meta("markdown", markdown(rows, ctx)))
}

/// The factors that bring Table I's total errors to a 1σ coverage of
/// 0.683, as the `[table1]` setting that applies them.
fn widen_section(rows: &[Row], ctx: &Context<'_>) -> String {
    let tot: Vec<&Row> = rows
        .iter()
        .filter(|r| r.scope == "table1_tot" && r.stats.n > 0 && r.stats.widen.is_finite())
        .collect();
    if tot.is_empty() {
        return String::new();
    }
    let applied = |r: &Row| ctx.design.applied_widen[r.param as usize];
    let cells: Vec<String> = tot
        .iter()
        .map(|r| format!("{} = {:.2}", r.param.name(), applied(r) * r.stats.widen))
        .collect();
    let already: Vec<String> = tot
        .iter()
        .filter(|r| applied(r).to_bits() != 1f64.to_bits())
        .map(|r| format!("{} ×{:.2}", r.param.label(), applied(r)))
        .collect();
    let on_top = if already.is_empty() {
        String::new()
    } else {
        format!(
            " These campaigns' total errors already carried the preset's widening ({}): the factor measured \
             here is on top of it, and the setting below is the product.",
            already.join(", ")
        )
    };
    format!(
        "## Widening of Table I's total errors\n\n\
         The factor each total error (`_tot`) must grow by for a 1σ coverage of 0.683 (the 68.3 % \
         quantile of |pull| over the {} campaigns with a result; at least 1: over-covering errors are \
         not narrowed).{on_top} A campaign of this design applies them by\n\n\
         ```toml\n[preset.{}.table1]\nclosure_widen = {{ {} }}\n\
         closure_widen_from = \"closure of the {} design, {} campaigns\"\n```\n\n\
         They do not remove a bias: the mean pulls above stay what they are, divided by the factor.\n\n",
        tot[0].stats.n,
        ctx.design.preset,
        cells.join(", "),
        ctx.design.preset,
        ctx.settings.campaigns,
    )
}

fn stat_cells(r: &Row) -> String {
    let s = &r.stats;
    format!(
        "{} | {} | {} | {} | {} | {} | {} | {}",
        s.n,
        plus_minus(s.mean_pull, s.mean_pull_err),
        if s.pull_sd.is_finite() {
            format!("{:.2}", s.pull_sd)
        } else {
            "—".into()
        },
        plus_minus(s.cover1, s.cover1_err),
        plus_minus(s.cover2, s.cover2_err),
        g3(s.value_sd),
        g3(s.median_err),
        g3(r.forecast_err)
    )
}

/// The markdown body: Table I's row, then the corrected windows' φ_J, q
/// and 1/zν (where under-coverage enters); every row is in the CSV.
fn markdown(rows: &[Row], ctx: &Context<'_>) -> String {
    let n = ctx.settings.campaigns;
    let mut out = format!(
        "Closure of the `{}` design: {n} synthetic campaigns. Pull = (estimate − truth)/stated error; \
         coverage = fraction with |pull| ≤ 1 (honest: 0.683) and ≤ 2 (0.954), ± binomial error; \
         scatter = standard deviation of the estimates over the campaigns; error = median stated error; \
         forecast = Fisher error at the truth. Windows: points = mean points the fits selected / points the truth's x \
         selects; local min = fraction of fits on the truth's point count whose χ² exceeds the truth's on those \
         points (a fit stopped short of the global minimum).\n\n",
        ctx.design.preset
    );
    let head = "| n | mean pull | pull sd | cover 1σ | cover 2σ | scatter | error | forecast |";
    for (scope, title) in [
        (
            "table1",
            "Table I, corrected row, statistical errors (`_err`)",
        ),
        (
            "table1_tot",
            "Table I, corrected row, total errors (`_tot`: statistical and systematic — the window spread beyond statistics — in quadrature)",
        ),
    ] {
        if !rows.iter().any(|r| r.scope == scope && r.stats.n > 0) {
            continue;
        }
        out.push_str(&format!("## {title}\n\n"));
        out.push_str(&format!("| quantity | truth {head}\n"));
        out.push_str(&format!("|{}\n", "---|".repeat(10)));
        for r in rows.iter().filter(|r| r.scope == scope) {
            out.push_str(&format!(
                "| {} | {:.5} | {} |\n",
                r.param.label(),
                r.truth,
                stat_cells(r)
            ));
        }
        out.push('\n');
    }
    out.push_str(&widen_section(rows, ctx));
    out.push_str("## Corrected fit windows (verdict ok), φ_J, q and 1/zν\n\n");
    out.push_str(&format!(
        "| observable | γ̇_max | x_max | quantity {head} points (fit/truth) | local min |\n"
    ));
    out.push_str(&format!("|{}\n", "---|".repeat(14)));
    for r in rows.iter().filter(|r| {
        r.scope == "window"
            && r.model == "corrected"
            && matches!(r.param, Param::PhiJ | Param::Q | Param::InvZnu)
    }) {
        let pts = if r.mean_points.is_finite() {
            format!("{:.1}/{}", r.mean_points, r.forecast_points)
        } else {
            format!("—/{}", r.forecast_points)
        };
        let lm = if r.local_min.is_finite() {
            format!("{:.2}", r.local_min)
        } else {
            "—".into()
        };
        out.push_str(&format!(
            "| {} | {:e} | {} | {} | {} | {pts} | {lm} |\n",
            r.observable,
            r.gdot_max,
            r.x_max,
            r.param.label(),
            stat_cells(r)
        ));
    }
    out.push_str(
        "\n## Corrected fit windows, every fit with numbers whatever its verdict, q and ω/z\n\n\
         The same windows without the verdicts' selection (`not_self_consistent`, `implausible`, \
         `poor_fit`, ω/z unresolved… included): where these differ from the rows above, the selection \
         by verdict shapes the bias.\n\n",
    );
    out.push_str(&format!("| observable | γ̇_max | x_max | quantity {head}\n"));
    out.push_str(&format!("|{}\n", "---|".repeat(12)));
    for r in rows.iter().filter(|r| {
        r.scope == "window_any" && matches!(r.param, Param::Q | Param::OmegaZ) && r.stats.n > 0
    }) {
        out.push_str(&format!(
            "| {} | {:e} | {} | {} | {} |\n",
            r.observable,
            r.gdot_max,
            r.x_max,
            r.param.label(),
            stat_cells(r)
        ));
    }
    out.push_str(
        "\nEvery quantity, the plain fits (a form without the correction, so biased by design) and \
         the mean estimates: `closure.csv`.\n",
    );
    out
}

/// Table `closure_campaigns`: each campaign's Table I corrected row.
///
/// # Errors
/// Never for consistent campaigns.
pub fn campaigns_table(campaigns: &[Estimates]) -> Result<Table, ClosureError> {
    let mut t = Table::new("closure_campaigns")
        .with_u64(
            "campaign",
            "",
            "campaign index (its noise stream is seeded by --seed and this index)",
            (0..campaigns.len() as u64).collect(),
        )
        .and_then(|t| {
            t.with_str(
                "status",
                "",
                "Table I corrected row's status",
                campaigns.iter().map(|c| c.table1.status.clone()).collect(),
            )
        })
        .and_then(|t| {
            t.with_u64(
                "n_windows",
                "",
                "windows Table I combined",
                campaigns.iter().map(|c| c.table1.n_windows).collect(),
            )
        })
        .map_err(te("closure_campaigns"))?;
    for p in Param::ALL {
        let k = p as usize;
        t = t
            .with_f64(
                p.name(),
                "1",
                p.label(),
                campaigns.iter().map(|c| c.table1.values[k].value).collect(),
            )
            .and_then(|t| {
                t.with_f64(
                    &format!("{}_err", p.name()),
                    "1",
                    "stated error",
                    campaigns.iter().map(|c| c.table1.values[k].err).collect(),
                )
            })
            .map_err(te("closure_campaigns"))?;
    }
    Ok(t)
}

/// Half-range of the windows' mean-pull panels.
const PULL_RANGE: f64 = 6.0;

const LABELS: &str = "1 φ_J, 2 q, 3 1/zν, 4 β, 5 y, 6 ω/z, 7 ων";

/// The figure: Table I's coverage and mean pull per quantity, and the
/// corrected windows' mean pull and 1σ coverage of q and φ_J against γ̇_max.
#[must_use]
pub fn figure(rows: &[Row], ctx: &Context<'_>) -> Figure {
    let t1: Vec<&Row> = rows.iter().filter(|r| r.scope == "table1").collect();
    let tot: Vec<&Row> = rows
        .iter()
        .filter(|r| r.scope == "table1_tot" && r.stats.n > 0)
        .collect();
    let idx = |r: &Row| (r.param as usize + 1) as f64;
    let qaxis = || Axis {
        label: format!("quantity: {LABELS}"),
        log: false,
        range: Some((0.5, 7.5)),
    };
    let mut cover = Panel::new(
        "Table I row: coverage",
        qaxis(),
        Axis {
            label: "fraction of campaigns".into(),
            log: false,
            range: Some((0.0, 1.05)),
        },
    );
    let mut sets: Vec<(usize, &str, &Vec<&Row>)> =
        vec![(1, "|pull| ≤ 1, stat.", &t1), (2, "|pull| ≤ 2, stat.", &t1)];
    if !tot.is_empty() {
        sets.push((1, "|pull| ≤ 1, total", &tot));
        sets.push((2, "|pull| ≤ 2, total", &tot));
    }
    for (i, &(k, label, set)) in sets.iter().enumerate() {
        cover.series.push(Series {
            label: label.into(),
            mark: style::mark(i),
            points: set
                .iter()
                .map(|r| {
                    let (c, e) = if k == 1 {
                        (r.stats.cover1, r.stats.cover1_err)
                    } else {
                        (r.stats.cover2, r.stats.cover2_err)
                    };
                    Pt {
                        x: idx(r),
                        y: c,
                        yerr: Some(e),
                    }
                })
                .collect(),
            connect: false,
        });
    }
    for c in GAUSS_COVER {
        cover.hlines.push((c, Dash::Dashed));
    }
    cover.legend = LegendAt::LowerRight;
    let mut pull = Panel::new(
        "Table I row: mean pull ± s.e.",
        qaxis(),
        Axis::lin("mean pull"),
    );
    for (i, (label, set)) in [("stat.", &t1), ("total", &tot)].into_iter().enumerate() {
        if set.is_empty() {
            continue;
        }
        pull.series.push(Series {
            label: format!("{label} errors"),
            mark: style::mark(i),
            points: set
                .iter()
                .map(|r| Pt {
                    x: idx(r),
                    y: r.stats.mean_pull,
                    yerr: Some(r.stats.mean_pull_err),
                })
                .collect(),
            connect: false,
        });
    }
    pull.legend = LegendAt::UpperRight;
    pull.hlines.push((0.0, Dash::Dashed));
    let mut panels = vec![cover, pull];
    for param in [Param::Q, Param::PhiJ] {
        for what in ["mean pull", "coverage 1σ"] {
            // A few windows fail by tens of σ; a fixed range keeps the
            // rest readable (the CSV has every value).
            let y = if what == "mean pull" {
                Axis {
                    label: what.into(),
                    log: false,
                    range: Some((-PULL_RANGE, PULL_RANGE)),
                }
            } else {
                Axis {
                    label: what.into(),
                    log: false,
                    range: Some((0.0, 1.05)),
                }
            };
            let mut p = Panel::new(
                &format!("corrected windows: {} of {}", what, param.label()),
                Axis::log("γ̇_max"),
                y,
            );
            let mut keys: Vec<(String, f64)> = Vec::new();
            for r in rows
                .iter()
                .filter(|r| r.scope == "window" && r.model == "corrected" && r.param == param)
            {
                if !keys
                    .iter()
                    .any(|(o, x)| *o == r.observable && x.to_bits() == r.x_max.to_bits())
                {
                    keys.push((r.observable.clone(), r.x_max));
                }
            }
            for (i, (obs, x)) in keys.iter().enumerate() {
                let mut pts: Vec<Pt> = rows
                    .iter()
                    .filter(|r| {
                        r.scope == "window"
                            && r.model == "corrected"
                            && r.param == param
                            && r.observable == *obs
                            && r.x_max.to_bits() == x.to_bits()
                            && r.stats.n > 0
                    })
                    .map(|r| {
                        if what == "mean pull" {
                            Pt {
                                x: r.gdot_max,
                                y: r.stats.mean_pull,
                                yerr: Some(r.stats.mean_pull_err),
                            }
                        } else {
                            Pt {
                                x: r.gdot_max,
                                y: r.stats.cover1,
                                yerr: Some(r.stats.cover1_err),
                            }
                        }
                    })
                    .collect();
                pts.sort_by(|a, b| a.x.total_cmp(&b.x));
                p.series.push(Series {
                    label: format!("{obs}, x_max = {x}"),
                    mark: style::mark(i),
                    points: pts,
                    connect: true,
                });
            }
            p.hlines.push((
                if what == "mean pull" {
                    0.0
                } else {
                    GAUSS_COVER[0]
                },
                Dash::Dashed,
            ));
            p.legend = LegendAt::UpperRight;
            if p.drawable_points() == 0 {
                p.empty = Some("no window with verdict ok in any campaign".into());
            }
            panels.push(p);
        }
    }
    let s = ctx.settings;
    Figure {
        name: FIGURE.into(),
        caption: format!(
            "Closure of the `{}` design, {} synthetic campaigns drawn from the corrected scaling form at the paper's \
             Table I values (scatter {} × the blocking errors, p–σ correlation {:.2}) and analysed by the pipeline's \
             stages. Top: Table I's corrected row, coverage at 1σ and 2σ with binomial errors (dashed: 0.683, 0.954) \
             and mean pull with its standard error. Below: the corrected fit windows with verdict ok, mean pull and \
             1σ coverage of q and φ_J against γ̇_max, per observable and x_max (mean pulls beyond ±{PULL_RANGE} \
             lie off the panel: closure.csv has them).",
            ctx.design.preset, s.campaigns, s.noise.scatter_ratio, s.noise.p_sigma_corr
        ),
        columns: 2,
        panels,
    }
}

/// README.md: what was run, on what, and the Table I result.
fn readme(rows: &[Row], campaigns: &[Estimates], ctx: &Context<'_>) -> String {
    let d = ctx.design;
    let s = ctx.settings;
    let tv = &d.truth.values;
    let counts = super::status_counts(campaigns);
    let counts: Vec<String> = counts.iter().map(|(k, v)| format!("{v} {k}")).collect();
    let mut ws: Vec<String> = d
        .windows
        .iter()
        .map(|w| format!("({:e}, {})", w.gdot_max, w.x_max))
        .collect();
    ws.dedup();
    let n_fit = d.points.iter().filter(|p| p.n == d.fit_n).count();
    let mut out = format!(
        "# Closure test: the `{}` design\n\n\
         Made by\n\n```\n{}\n```\n\n\
         ({}; bit-identical for any `--threads`.)\n\n",
        d.preset, ctx.command, "the seed fixes every campaign's noise"
    );
    out.push_str(&format!(
        "**Design.** The preset's own campaign as its config expands it: {} runs pooled into {} state points \
         ({} at the fits' N = {}), strains and seeds as planned; fit windows (γ̇_max, x_max) of `[fits]`: {}.\n\n",
        d.runs,
        d.points.len(),
        n_fit,
        d.fit_n,
        ws.join(", ")
    ));
    out.push_str(&format!(
        "**Truth.** The corrected scaling form at the paper's Table I values φ_J = {}, q = {}, 1/zν = {}, \
         ω/z = {} (so β = {:.4}, y = {:.4}, ων = {:.4}), with the amplitudes a₀…a₄, b₀…b₃ of the forecast's \
         shipped calibration (`src/forecast/laptop_calibration.toml`, `[shape_p]` and `[shape_sigma]`): \
         fitted to the committed laptop averages `reports/tables/averages.csv` with the exponents held at \
         those values.\n\n",
        tv[0], tv[1], tv[2], tv[5], tv[3], tv[4], tv[6]
    ));
    let (fp, fs) = ctx.design.stated_over_blocking();
    out.push_str(&format!(
        "**Errors and noise.** Every point states the error the pipeline would compute for it: the \
         forecast's noise model (predicted blocking error from φ, γ̇, N and the kept strain, seeds \
         summed) times the averages stage's stated/blocking factor (the calibration's `[stated]`; \
         median over this design's points: p ×{fp:.2}, σ ×{fs:.2}) times the true value{}. The noise \
         drawn is not that error: it is {} × the predicted blocking error (the between-seed \
         scatter over the blocking error measured in the campaign's conditions), with a p–σ \
         correlation of {:.3} ({}). Each campaign is imported (`import` stage table) and analysed by \
         the pipeline's own stages (fits_plain, fits_corrected, stability, hard-core, μ(γ̇), table1) \
         with the preset's settings.\n\n",
        if (s.noise.stated_scale - 1.0).abs() > 0.0 {
            format!(", here multiplied by {} (deliberately wrong errors)", s.noise.stated_scale)
        } else {
            String::new()
        },
        s.noise.scatter_ratio,
        s.noise.p_sigma_corr,
        ctx.corr_source
    ));
    out.push_str(&format!(
        "**Table I status** over the {} campaigns: {}. Only `ok` and `provisional` rows are results \
         and enter the statistics below.\n\n",
        campaigns.len(),
        counts.join(", ")
    ));
    out.push_str(&format!(
        "Binomial error of a coverage from n campaigns: √(c(1 − c)/n) (at n = {} and c = 0.683: {:.3}).\n\n",
        s.campaigns,
        super::summary::binomial_err(GAUSS_COVER[0], s.campaigns)
    ));
    out.push_str(&markdown(rows, ctx));
    out.push_str(&format!(
        "\nFigure: `{FIGURE}.svg` / `{FIGURE}.png`. Every campaign's Table I row: `closure_campaigns.csv`.\n"
    ));
    out
}

/// Writes every file into `dir`; returns the paths written.
///
/// # Errors
/// A table, the figure or a file that cannot be made.
pub fn write(
    dir: &Path,
    rows: &[Row],
    campaigns: &[Estimates],
    ctx: &Context<'_>,
) -> Result<Vec<PathBuf>, ClosureError> {
    let main = table(rows, ctx)?;
    let per = campaigns_table(campaigns)?;
    Store::export_table(dir, &main)?;
    Store::export_table(dir, &per)?;
    let fig = figure(rows, ctx);
    let ferr = |reason: String| ClosureError::Figure {
        name: FIGURE.into(),
        reason,
    };
    let svg = fig.to_svg().map_err(ferr)?;
    let png = fig.to_png().map_err(ferr)?;
    let mut written = vec![
        dir.join("closure.csv"),
        dir.join("closure.md"),
        dir.join("closure_campaigns.csv"),
        dir.join("closure_campaigns.md"),
    ];
    for (name, bytes) in [
        (format!("{FIGURE}.svg"), svg.into_bytes()),
        (format!("{FIGURE}.png"), png),
        (
            "README.md".to_string(),
            readme(rows, campaigns, ctx).into_bytes(),
        ),
    ] {
        let path = dir.join(name);
        atomic::write_atomic(&path, &bytes).map_err(|e| {
            ClosureError::Store(crate::store::StoreError::Io {
                action: "cannot write",
                path: path.clone(),
                cause: e,
            })
        })?;
        written.push(path);
    }
    Ok(written)
}
