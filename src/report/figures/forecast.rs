//! The budget figure of `jamming forecast` (issue 17): the predicted error
//! of β and ω/z against the core-hours of the preset and its variants, so a
//! reader sees where the precision of a campaign comes from.
//!
//! The table `forecast_budget` is computed from the campaign and the
//! shipped noise calibration when the report is assembled ([`add_budget`]:
//! Fisher matrices only, well under a second for the laptop preset); the
//! figure is drawn from that table like every other figure.

use crate::pipeline::config::Config;
use crate::pipeline::pricing::Pricing;
use crate::report::frame::{Frame, fmt_num};
use crate::report::input::ReportInput;
use crate::report::plot::{Axis, Figure, LegendAt, Panel, Pt, Series};
use crate::report::style;

/// Name of the figure (file `figures/forecast-budget.{svg,png}`).
pub const NAME: &str = "forecast-budget";

/// Adds the `forecast_budget` table for `config`, priced by `pricing` (the
/// one pricing module: the store's `jamming bench` record where there is
/// one, else `[cost]`), to `input`, with what its caption states: the
/// pricing, the calibration's misfit and validation, the N it was
/// calibrated on. A campaign without planned simulations (an import) gets
/// none and the figure says so.
pub fn add_budget(input: &mut ReportInput, config: &Config, pricing: &Pricing) {
    let Ok(cal) = crate::forecast::Calibration::shipped() else {
        return;
    };
    let Ok(t) = crate::forecast::budget_table(&cal, config, pricing.rate) else {
        return;
    };
    let priced = match &pricing.bench {
        Some(b) => format!(
            "priced at {:.2e} particle-steps per core-second, measured by `jamming bench` (1 thread, N = {}: the store's bench record)",
            pricing.rate, b.n
        ),
        None => format!(
            "priced at {:.2e} particle-steps per core-second, the campaign's `[cost]` (the store has no `jamming bench` record)",
            pricing.rate
        ),
    };
    let v = &cal.validation;
    let t = t
        .with_meta("pricing", priced)
        .with_meta(
            "misfit",
            format!(
                "χ²_{{dof}} = {:.1} (p) and {:.1} (σ) for the corrected reference shapes, {:.0} and {:.0} plain",
                cal.shape_p.corrected_chi2_dof,
                cal.shape_sigma.corrected_chi2_dof,
                cal.shape_p.plain_chi2_dof,
                cal.shape_sigma.plain_chi2_dof
            ),
        )
        .with_meta(
            "validation",
            format!(
                "{} of {} runs ({:.0} %) on alternating held-out halves of the calibration campaign",
                v.within,
                v.compared,
                100.0 * v.fraction
            ),
        )
        .with_meta(
            "n_range",
            format!("{}–{}", cal.p.n_range[0], cal.p.n_range[1]),
        );
    input.add_table(&t, None);
}

/// Core-hours the stored simulation runs took (wall time × threads, as
/// their provenance records them), when the report has any.
fn spent_core_hours(input: &ReportInput) -> Option<f64> {
    let runs: Vec<f64> = input
        .provenance
        .iter()
        .filter(|r| r.stage == "simulate" && r.wall_s.is_finite())
        .map(|r| {
            #[allow(clippy::cast_precision_loss)]
            let threads = r.threads.max(1) as f64;
            r.wall_s * threads
        })
        .collect();
    (!runs.is_empty()).then(|| runs.iter().sum::<f64>() / 3600.0)
}

/// The N of each drawn N variant (parsed from its label `N = …`), in order.
fn n_variants(t: &Frame) -> Vec<u64> {
    let (fam, var) = (
        t.strs("family").unwrap_or_default(),
        t.strs("variant").unwrap_or_default(),
    );
    fam.iter()
        .zip(&var)
        .filter(|(f, _)| *f == "N")
        .filter_map(|(_, v)| v.strip_prefix("N = ")?.trim().parse().ok())
        .collect()
}

/// "÷4" or "×4": `n` as a factor of `base`.
fn factor(n: u64, base: u64) -> String {
    if n >= base {
        format!("×{}", fmt_num(n as f64 / base as f64))
    } else {
        format!("÷{}", fmt_num(base as f64 / n as f64))
    }
}

/// The figure, when the report has a `forecast_budget` table.
#[must_use]
pub fn figure(input: &ReportInput) -> Option<Figure> {
    let t = input.table("forecast_budget")?;
    let meta = |k: &str| t.meta.get(k).cloned().unwrap_or_default();
    let base_n: u64 = meta("base_n").parse().unwrap_or(0);
    let ns = n_variants(t);
    let n_text = if ns.is_empty() || base_n == 0 {
        "no N variant".to_string()
    } else {
        format!(
            "every chain at N = {} ({} of the campaign's main N = {base_n})",
            ns.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
            ns.iter()
                .map(|&n| factor(n, base_n))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let n_range = meta("n_range");
    let outside: Vec<String> = ns
        .iter()
        .filter(|&&n| {
            n_range
                .split_once('–')
                .and_then(|(a, b)| Some((a.parse::<u64>().ok()?, b.parse::<u64>().ok()?)))
                .is_some_and(|(a, b)| n < a || n > b)
        })
        .map(u64::to_string)
        .collect();
    let spent = spent_core_hours(input);
    let mut caption = format!(
        "Forecast before you spend (`jamming forecast --budget`): predicted one-σ error of β (left) and ω/z \
         (right) by Table I's rule (the corrected fits of p and σ pooled, the median single-window error at the \
         grid's smallest γ̇_{{max}}; not the grid's best window), from the Fisher matrix at the paper's Table I \
         exponents with point errors from the noise model calibrated on the laptop campaign, against the \
         core-hours of the whole campaign ({}): the preset (single marker), its strains scaled by ¼…4, {n_text}, \
         and the lowest one or two γ̇ dropped. Dashed: the paper's quoted errors (β ± 0.4, ω/z ± 0.07).",
        meta("pricing")
    );
    if let Some(h) = spent {
        caption.push_str(&format!(
            " Dotted vertical: the stored runs' recorded wall time × threads, {:.2} core-hours (on a shared host \
             that is above their CPU time).",
            h
        ));
    }
    caption.push_str(&format!(
        " Limits: statistical errors only, for a model that describes the data; the reference shapes misfit \
         the calibration runs ({}), so where the data depart from the corrected form the real errors are \
         larger (a fit the tables call implausible, not self-consistent or not converged is not in the \
         forecast). Point errors: predicted/measured within ×1.5 for {} (in sample: the same campaign). \
         Point errors scale as 1/√N: assumed, not checked; the calibration spans N = {n_range}{}.",
        meta("misfit"),
        meta("validation"),
        if outside.is_empty() {
            String::new()
        } else {
            format!(", so N = {} is an extrapolation", outside.join(", "))
        }
    ));
    // The errors are for every planned point at the fits' N; the fits drop
    // the runs that turn out unsteady.
    if let Some(lost) = t.meta.get("steady_check") {
        caption.push_str(&format!(
            " Errors for every planned point at the fits' N; the fits leave out runs that fail the \
             steady-state check ({lost} did), which raises their errors by about the square root of the \
             inverse surviving fraction."
        ));
    }
    let x = Axis::log("core-hours");
    let (fam, ch) = (
        t.strs("family").unwrap_or_default(),
        t.f64s("core_hours").unwrap_or_default(),
    );
    let mut panels = Vec::new();
    for (col, label, paper) in [
        ("beta_err_table1", "σ(β), Table I rule", 0.4),
        ("omega_z_err_table1", "σ(ω/z), Table I rule", 0.07),
    ] {
        let ys = t.f64s(col).unwrap_or_default();
        let mut p = Panel::new(label, x.clone(), Axis::log(label));
        let mut families: Vec<String> = Vec::new();
        for f in &fam {
            if !families.contains(f) {
                families.push(f.clone());
            }
        }
        for (i, f) in families.iter().enumerate() {
            let mut pts: Vec<Pt> = fam
                .iter()
                .zip(ch.iter().zip(&ys))
                .filter(|(g, _)| *g == f)
                .map(|(_, (&x, &y))| Pt { x, y, yerr: None })
                .collect();
            pts.sort_by(|a, b| a.x.total_cmp(&b.x));
            p.series.push(Series {
                label: f.clone(),
                mark: style::mark(i),
                points: pts,
                connect: f != "preset",
            });
        }
        p.hlines.push((paper, crate::report::plot::Dash::Dashed));
        if let Some(h) = spent {
            p.vlines.push((h, crate::report::plot::Dash::Dotted));
        }
        p.legend = LegendAt::UpperRight;
        panels.push(p);
    }
    Some(Figure {
        name: NAME.into(),
        caption,
        columns: 2,
        panels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The caption's N variants are the drawn ones, as factors of the
    /// campaign's main N (the fits' N = 512 on the laptop, not its largest
    /// chain's 1024, which made "÷4, ÷16, ×4" read ÷2, ÷8, ×8 of 512).
    #[test]
    fn the_caption_names_the_n_variants_drawn_as_factors_of_the_main_n() {
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        let config =
            Config::load(&root.join("pipeline.toml"), Some("laptop")).expect("laptop preset");
        let base = crate::forecast::budget_base_n(&config);
        let planned = crate::forecast::planned(&config, &crate::forecast::Variant::default());
        assert_eq!(base, crate::forecast::fit_n(&config, &planned));
        let largest = config.chains.iter().map(|c| c.n).max().expect("chains");
        assert!(largest > base, "the laptop has larger finite-size chains");
        let mut input = ReportInput::default();
        let pricing = Pricing {
            rate: 2e7,
            basis: String::new(),
            bench: None,
        };
        add_budget(&mut input, &config, &pricing);
        let fig = figure(&input).expect("a budget figure");
        let t = input.table("forecast_budget").expect("table");
        let ns = n_variants(t);
        assert!(!ns.is_empty());
        let factors: Vec<String> = ns.iter().map(|&n| factor(n, base)).collect();
        assert_eq!(factors, ["÷16", "÷4", "×4"], "{ns:?} of {base}");
        let listed = format!(
            "N = {} ({} of the campaign's main N = {base})",
            ns.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
            factors.join(", ")
        );
        assert!(fig.caption.contains(&listed), "{}", fig.caption);
        assert!(fig.caption.contains("`[cost]`"), "the pricing is named");
        assert!(fig.caption.contains("χ²_{dof} = "), "the misfit is stated");
        assert!(fig.caption.contains("1/√N: assumed"), "{}", fig.caption);
    }
}
