//! The controls' figures: p, σ, μ against Δt with the fitted model, and
//! the finite-size effect of each against γ̇.

use crate::report::plot::{Axis, Dash, Figure, LegendAt, Line, Panel, Pt, Series};
use crate::report::style;

use super::effects::{SizeRow, by_state};
use super::reading::pct;
use super::{DT_PRODUCTION, MIN_SEEDS, N_MAIN, Point, dt_limit};

/// The figure's axis labels of p, σ, μ.
const AXIS: [&str; 3] = ["p", "σ", "μ = σ/p"];

/// The symbols of p, σ, μ, for labels that name a ratio of each.
const SYMBOL: [&str; 3] = ["p", "σ", "μ"];

/// Largest γ̇ drawn in the figure: the fits' low-rate end (the tables
/// have every rate).
pub const FIGURE_GDOT_MAX: f64 = 1e-4;

/// p, σ and μ against Δt: one row of three panels per state point (N, φ,
/// γ̇ ≤ [`FIGURE_GDOT_MAX`]) with two Δt or more, error bars from the
/// seeds' scatter, and the fitted Δt model (dashed) down to Δt = 0.
#[must_use]
pub fn figure(points: &[Point]) -> Figure {
    let mut panels = Vec::new();
    let low: Vec<Point> = points
        .iter()
        .filter(|p| p.gdot <= FIGURE_GDOT_MAX * (1.0 + 1e-9))
        .cloned()
        .collect();
    for pts in by_state(&low).into_values() {
        let usable: Vec<&Point> = pts
            .iter()
            .copied()
            .filter(|p| p.seeds.len() >= MIN_SEEDS)
            .collect();
        if usable.len() < 2 {
            continue;
        }
        let p0 = usable[0];
        let xmax = usable.iter().map(|p| p.dt).fold(0.0, f64::max);
        for (q, axis) in AXIS.iter().enumerate() {
            let title = format!("{}: N = {}, φ = {}, γ̇ = {:e}", axis, p0.n, p0.phi, p0.gdot);
            let mut panel = Panel::new(&title, Axis::lin("Δt"), Axis::lin(axis));
            panel.x.range = Some((0.0, xmax * 1.1));
            let mark = style::mark(q);
            let pts: Vec<Pt> = usable
                .iter()
                .map(|p| Pt {
                    x: p.dt,
                    y: p.mean[q],
                    yerr: Some(p.fit_err(q)),
                })
                .collect();
            let xy: Vec<(f64, f64, f64)> = pts
                .iter()
                .map(|p| (p.x, p.y, p.yerr.unwrap_or(f64::NAN)))
                .collect();
            if let Some(f) = dt_limit(&xy, DT_PRODUCTION) {
                // The model from its limit to the largest Δt.
                let line_pts: Vec<(f64, f64)> = (0..=20)
                    .map(|i| {
                        let dt = xmax * f64::from(i) / 20.0;
                        (dt, f.at(dt))
                    })
                    .collect();
                panel.lines.push(Line {
                    label: None,
                    color: mark.color,
                    dash: Dash::Dashed,
                    points: line_pts,
                });
                panel
                    .notes
                    .push(format!("Δt = 0.1 bias {}", pct((f.bias, f.bias_err))));
            }
            panel.series.push(Series {
                label: format!(
                    "{} seeds",
                    usable.iter().map(|p| p.seeds.len()).min().unwrap_or(0)
                ),
                mark,
                points: pts,
                connect: false,
            });
            panel.legend = LegendAt::UpperRight;
            panels.push(panel);
        }
    }
    if panels.is_empty() {
        panels.push(Panel::empty(
            "controls",
            Axis::lin("Δt"),
            Axis::lin("p"),
            "no state point with two Δt of 3 seeds or more yet",
        ));
    }
    Figure {
        name: "controls".into(),
        caption: "p, σ and μ = σ/p against the time step at the laptop campaign's state points with γ̇ ≤ 1e-4 (chained steady runs), \
                  seed means with errors from the scatter over seeds; dashed: the fitted Δt model from Δt → 0 to Δt = 0.1. \
                  The tables have every rate."
            .into(),
        columns: 3,
        panels,
    }
}

/// The finite-size effect against γ̇: one panel per quantity (p, σ, μ),
/// one joined series per (φ, N) at the production Δt, the relative
/// difference to N = [`N_MAIN`] in per cent with its one-sigma error, and
/// zero dashed. The rates run along a log axis, so the effect's growth
/// towards the lowest γ̇ below φ_J reads at a glance.
#[must_use]
pub fn size_figure(rows: &[SizeRow]) -> Figure {
    let prod: Vec<&SizeRow> = rows
        .iter()
        .filter(|r| style::same(r.dt, DT_PRODUCTION))
        .collect();
    let mut keys: Vec<(u64, u64)> = prod.iter().map(|r| (r.phi.to_bits(), r.n)).collect();
    keys.sort_by(|a, b| {
        f64::from_bits(a.0)
            .total_cmp(&f64::from_bits(b.0))
            .then(a.1.cmp(&b.1))
    });
    keys.dedup();
    let mut panels = Vec::new();
    for (q, axis) in SYMBOL.iter().enumerate() {
        let title = format!("{axis}: N against N = {N_MAIN}, Δt = {DT_PRODUCTION}");
        let y = format!("{axis}(N) / {axis}({N_MAIN}) − 1 (%)");
        if keys.is_empty() {
            panels.push(Panel::empty(
                &title,
                Axis::log("γ̇"),
                Axis::lin(&y),
                &format!("no size pair with {MIN_SEEDS} seeds of N = {N_MAIN} yet"),
            ));
            continue;
        }
        let mut panel = Panel::new(&title, Axis::log("γ̇"), Axis::lin(&y));
        panel.hlines.push((0.0, Dash::Dashed));
        for (i, &(phi_bits, n)) in keys.iter().enumerate() {
            let mut pts: Vec<Pt> = prod
                .iter()
                .filter(|r| r.q == q && r.n == n && r.phi.to_bits() == phi_bits)
                .map(|r| Pt {
                    x: r.gdot,
                    y: 100.0 * r.diff.0,
                    yerr: Some(100.0 * r.diff.1),
                })
                .collect();
            pts.sort_by(|a, b| a.x.total_cmp(&b.x));
            panel.series.push(Series {
                label: format!("φ = {}, N = {n}", f64::from_bits(phi_bits)),
                mark: style::mark(i),
                points: pts,
                connect: true,
            });
        }
        panel.legend = if q == 2 {
            LegendAt::UpperRight
        } else {
            LegendAt::LowerRight
        };
        panels.push(panel);
    }
    Figure {
        name: "controls_size".into(),
        caption: format!(
            "The finite-size effect at Δt = {DT_PRODUCTION}: p, σ and μ = σ/p at each larger N relative to N = {N_MAIN} \
             in the same chains (φ, γ̇), in per cent, with one-sigma errors from the seeds' scatter \
             (blocking errors scaled where the larger N has fewer than {MIN_SEEDS} seeds); dashed: no effect."
        ),
        columns: 3,
        panels,
    }
}
