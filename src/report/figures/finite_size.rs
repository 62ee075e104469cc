//! p and σ against γ̇ at one φ for each N (Fig. finitesize).

use super::*;

pub(super) fn finitesize(c: &FigureData) -> Figure {
    let cols = ["N", "phi", "gdot", "p", "p_err", "sigma", "sigma_err"];
    let t = c.input.find(&["finite_size_points", "finite_size"], &cols);
    let phi = t
        .and_then(|t| col(t, "phi"))
        .and_then(|v| v.first().copied());
    // The campaign's main N belongs in the comparison: taken from the
    // averages at the same φ when the stage's table lacks it.
    let mut rows: Vec<(f64, f64, f64, f64, f64, f64)> = Vec::new();
    if let Some(t) = t {
        let data = |n: &str| col(t, n).unwrap_or_default();
        let (ns, g, pv, pe, sv, se) = (
            data("N"),
            data("gdot"),
            data("p"),
            data("p_err"),
            data("sigma"),
            data("sigma_err"),
        );
        for i in 0..ns.len() {
            rows.push((ns[i], g[i], pv[i], pe[i], sv[i], se[i]));
        }
    }
    let mut added_main = false;
    #[allow(clippy::cast_precision_loss)]
    let main_n = c.main_n.map(|n| n as f64);
    if let (Some(f), Some(n)) = (phi, main_n)
        && !rows.iter().any(|r| same(r.0, n))
    {
        for a in c.avgs.iter().filter(|a| same(a.phi, f)) {
            rows.push((n, a.gdot, a.p, a.p_err, a.sigma, a.sigma_err));
            added_main = true;
        }
    }
    let rel = phi.map_or(String::new(), |f| {
        let pj = c.crit.phi_j;
        let side = if f < pj { "below" } else { "above" };
        format!(
            ", {side} φ_{{J}} = {} ({})",
            c.crit.phi_j_txt, c.crit.source
        )
    });
    let mut caption = format!(
        "(a) Pressure p and (b) shear stress σ vs shear strain rate {GD} for different numbers of particles N at φ = {}{rel}. \
         A plateau at small {GD} signals the correlation length reaching the box size. Marker and colour key N (dark: \
         small N); it is not the {GD} key of Fig. params.",
        phi.map_or("0.8433 (none simulated)".into(), fmt_num)
    );
    if added_main {
        caption.push_str(" The campaign's main N is taken from the averages at that φ.");
    }
    let nl = Ladder::new(rows.iter().map(|r| r.0));
    let k = nl.values().len();
    let panels = Observable::ALL
        .iter()
        .map(|&o| {
            let mut p = Panel::new(
                &letter(o, 0),
                Axis::log(&gd_axis()),
                Axis::log(&format!("{}{}", sym(o), stress_unit())),
            );
            if t.is_none() {
                p.empty = Some(reason_of(c.input, "finite_size"));
                return p;
            }
            if k == 0 {
                p.empty = Some(
                    t.and_then(Frame::reason)
                        .unwrap_or_else(|| "no finite-size points".into()),
                );
                return p;
            }
            // Smallest N first (darkest).
            for (j, &nv) in nl.values().iter().rev().enumerate() {
                let mut pts: Vec<Pt> = rows
                    .iter()
                    .filter(|r| same(r.0, nv))
                    .map(|r| {
                        let (v, e) = if o == Observable::P {
                            (r.2, r.3)
                        } else {
                            (r.4, r.5)
                        };
                        Pt {
                            x: r.1,
                            y: v,
                            yerr: Some(e),
                        }
                    })
                    .collect();
                pts.sort_by(|a, b| a.x.total_cmp(&b.x));
                p.series.push(Series {
                    label: format!("N = {nv}"),
                    mark: ramp_mark(j, k),
                    points: pts,
                    connect: true,
                });
            }
            if o == Observable::P {
                p.legend = LegendAt::UpperLeft;
            }
            p
        })
        .collect();
    fig("finitesize", caption, 2, panels)
}
