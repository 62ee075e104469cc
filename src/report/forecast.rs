//! The budget figure of `jamming forecast` (issue 17): the predicted error
//! of β and ω/z against the core-hours of the preset and its variants, so a
//! reader sees where the precision of a campaign comes from.
//!
//! The table `forecast_budget` is computed from the campaign and the
//! shipped noise calibration when the report is assembled ([`add_budget`]:
//! Fisher matrices only, well under a second for the laptop preset); the
//! figure is drawn from that table like every other figure.

use super::figure::{Axis, Figure, LegendAt, Panel, Pt, Series};
use super::input::ReportInput;
use super::style;
use crate::pipeline::config::Config;

/// Name of the figure (file `figures/forecast-budget.{svg,png}`).
pub const NAME: &str = "forecast-budget";

/// Adds the `forecast_budget` table for `config` priced at `throughput`
/// (particle-steps per core-second) to `input`; a campaign without planned
/// simulations (an import) gets none and the figure says so.
pub fn add_budget(input: &mut ReportInput, config: &Config, throughput: f64) {
    let Ok(cal) = crate::forecast::Calibration::shipped() else {
        return;
    };
    if let Ok(t) = crate::forecast::budget_table(&cal, config, throughput) {
        input.add_table(&t, None);
    }
}

/// The figure, when the report has a `forecast_budget` table.
#[must_use]
pub fn figure(input: &ReportInput) -> Option<Figure> {
    let t = input.table("forecast_budget")?;
    let base = "Forecast before you spend (`jamming forecast --budget`): predicted one-σ error of β (left) \
                   and ω/z (right) of the corrected fits to p, best window of the campaign's grid, from the Fisher \
                   matrix at the paper's Table I exponents with point errors from the noise model calibrated on \
                   the laptop campaign, against the core-hours of the whole campaign: the preset (single marker), its \
                   strains scaled by ¼…4, N divided by 4 and 16 or multiplied by 4, and the lowest one or two γ̇ \
                   dropped. Dashed: the paper's quoted errors (β ± 0.4, ω/z ± 0.07). Statistical errors only: \
                   the forecast assumes the corrected model at those parameters describes the data, so a systematic \
                   misfit (a fit the tables call implausible or not self-consistent) is not in it.";
    // The errors are for every planned point at the fits' N; the fits drop
    // the runs that turn out unsteady.
    let lost = t.meta.get("steady_check").map_or_else(String::new, |lost| {
        format!(
            " Errors for every planned point at the fits' N; the fits leave out runs that fail the \
             steady-state check ({lost} did), which raises their errors by about the square root of the \
             inverse surviving fraction."
        )
    });
    let caption = format!("{base}{lost}");
    let x = Axis::log("core-hours");
    let (fam, ch) = (
        t.strs("family").unwrap_or_default(),
        t.f64s("core_hours").unwrap_or_default(),
    );
    let mut panels = Vec::new();
    for (col, label, paper) in [
        ("beta_err_corrected_p", "σ(β), corrected fit of p", 0.4),
        (
            "omega_z_err_corrected_p",
            "σ(ω/z), corrected fit of p",
            0.07,
        ),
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
        p.hlines.push((paper, super::figure::Dash::Dashed));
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
