//! The validation figure: p against Δt, one panel per φ, both codes with
//! their Δt → 0 lines.

use super::*;

/// p against Δt, one panel per φ, both codes with their Δt → 0 lines.
#[must_use]
pub fn figure(spec: &Spec, rows: &BTreeMap<Key, Row>) -> Figure {
    let mut panels = Vec::new();
    for &phi in &spec.phis {
        let mut panel = Panel::new(&format!("φ = {phi}"), Axis::lin("Δt"), Axis::lin("p"));
        let mut xr = spec.dts.clone();
        xr.push(0.0);
        let xmax = xr.iter().copied().fold(0.0, f64::max) * 1.1;
        panel.x.range = Some((0.0, xmax));
        for (ci, c) in CODES.iter().enumerate() {
            let pts: Vec<Pt> = spec
                .dts
                .iter()
                .filter_map(|&dt| {
                    rows.get(&((*c).to_string(), phi.to_bits(), dt.to_bits()))
                        .map(|r| Pt {
                            x: dt,
                            y: r.mean[0],
                            yerr: Some(err_of(r, 0)),
                        })
                })
                .collect();
            let DtLine { a, b, .. } = limit(
                &pts.iter()
                    .map(|p| (p.x, p.y, p.yerr.unwrap_or(1.0)))
                    .collect::<Vec<_>>(),
            );
            let mark = style::mark(ci);
            if a.is_finite() {
                // The fitted line, from Δt = 0 to the largest Δt.
                panel.lines.push(Line {
                    label: None,
                    color: mark.color,
                    dash: crate::report::figure::Dash::Dashed,
                    points: vec![(0.0, a), (xmax / 1.1, a + b * xmax / 1.1)],
                });
            }
            panel.series.push(Series {
                label: (*c).to_string(),
                mark,
                points: pts,
                connect: false,
            });
        }
        panel.legend = LegendAt::UpperRight;
        panels.push(panel);
    }
    Figure {
        name: "validation".into(),
        caption: format!(
            "Elastic pressure p against the time step, jamming and LAMMPS, with weighted straight lines to Δt → 0 (dashed); error bars from the scatter over seeds. {}",
            spec.describe()
        ),
        columns: 2,
        panels,
    }
}
