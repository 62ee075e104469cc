//! The validation figure: p, σ and μ against Δt per φ, both codes with
//! their Δt → 0 models.

use super::controls::dt_limit;
use super::limits::{PROD_DT, points};
use super::*;

/// p, σ and μ against Δt, one row of panels per φ, both codes with their
/// Δt → 0 models (a line, or the curved fit where the line is rejected).
#[must_use]
pub fn figure(spec: &Spec, rows: &BTreeMap<Key, Row>) -> Figure {
    let mut panels = Vec::new();
    let ylabel = ["p", "σ", "μ"];
    for &phi in &spec.phis {
        for (q, yl) in ylabel.iter().enumerate() {
            let mut panel = Panel::new(&format!("φ = {phi}"), Axis::lin("Δt"), Axis::lin(yl));
            let xmax = spec.dts.iter().copied().fold(0.0, f64::max) * 1.1;
            panel.x.range = Some((0.0, xmax));
            for (ci, c) in CODES.iter().enumerate() {
                let pts = points(spec, rows, c, phi, q);
                let mark = style::mark(ci);
                if let Some(f) = dt_limit(&pts, PROD_DT) {
                    // The fitted model, from Δt = 0 to the largest Δt, in
                    // 20 pieces so a curved fit is drawn curved.
                    let top = xmax / 1.1;
                    panel.lines.push(Line {
                        label: None,
                        color: mark.color,
                        dash: crate::report::plot::Dash::Dashed,
                        points: (0..=20)
                            .map(|i| {
                                let x = top * f64::from(i) / 20.0;
                                (x, f.at(x))
                            })
                            .collect(),
                    });
                }
                panel.series.push(Series {
                    label: (*c).to_string(),
                    mark,
                    points: pts
                        .iter()
                        .map(|&(x, y, e)| Pt {
                            x,
                            y,
                            yerr: Some(e),
                        })
                        .collect(),
                    connect: false,
                });
            }
            panel.legend = LegendAt::UpperRight;
            panels.push(panel);
        }
    }
    Figure {
        name: "validation".into(),
        caption: format!(
            "Elastic pressure p, shear stress σ and μ = σ/p against the time step, jamming and LAMMPS, with each code's weighted fit to Δt → 0 (dashed: a line, curved where the line's χ² rejects it and a fourth Δt allows a Δt² term); error bars from the scatter over seeds. {}",
            spec.describe()
        ),
        columns: 3,
        panels,
    }
}
