//! The figures drawn straight from the averages: the state points in the
//! (φ, γ̇) plane (Fig. params), p and σ and their Bagnold coefficients
//! against φ (p-s-raw, Bp-Bs), and μ against φ (sop).

use super::hardcore::hardcore_verdict;
use super::*;

/// The x_max the campaign's scaling fits use, and where they were read:
/// the fitted windows' own `x_max` (plain and corrected), else the `[fits]`
/// setting, else the paper's 0.2, 0.4.
fn campaign_xmax(c: &FigureData) -> (Vec<f64>, &'static str) {
    let mut v: Vec<f64> = ["fits_plain", "fits_corrected"]
        .iter()
        .filter_map(|t| c.input.table(t).and_then(|f| col(f, "x_max")))
        .flatten()
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    let from = if v.is_empty() {
        v = ["fits_plain.x_max", "fits.x_max"]
            .iter()
            .find_map(|k| c.input.settings.get(*k))
            .map(|s| {
                s.split(',')
                    .filter_map(|x| x.trim().parse::<f64>().ok())
                    .collect()
            })
            .unwrap_or_default();
        if v.is_empty() {
            v = vec![0.2, 0.4];
            "of the paper's Fig. 1 (this campaign records none)"
        } else {
            "of the campaign's [fits] setting"
        }
    } else {
        "of this campaign's scaling-fit windows"
    };
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| same(*a, *b));
    (v, from)
}

pub(super) fn params(c: &FigureData) -> Figure {
    let mut p = Panel::new("", Axis::lin("φ"), Axis::log(&gd_axis()));
    let cr = &c.crit;
    let (xmax, xmax_from) = campaign_xmax(c);
    let caption = format!(
        "Control parameter phase space (φ, {GD}){}. Data points indicate the state points simulated; points with the same \
         shape and colour are at a common {GD} (this key holds in every figure). Dotted curves: contours of constant \
         |x| = |δφ|/{GD}^{{1/zν}} = {} (Eq. (11)), the x_{{max}} {}. Dashed line: φ_{{J}} (x = 0). φ_{{J}} = {} and \
         1/zν = {} from {}.",
        c.n_label(),
        xmax.iter()
            .map(|&x| fmt_num(x))
            .collect::<Vec<_>>()
            .join(", "),
        xmax_from,
        cr.phi_j_txt,
        fmt_num(cr.inv_znu),
        cr.source
    );
    if let Some(r) = c.no_avgs() {
        p.empty = Some(r);
        return fig("params", caption, 1, vec![p]);
    }
    p.series = c
        .by_gdot(&c.avgs, |a| (a.gdot, f64::NAN))
        .into_iter()
        .map(|mut s| {
            s.connect = false;
            for q in &mut s.points {
                q.yerr = None;
            }
            s
        })
        .collect();
    let (glo, ghi) = c
        .gdots
        .values()
        .iter()
        .fold((f64::INFINITY, 0f64), |(l, h), &g| (l.min(g), h.max(g)));
    let (plo, phi_hi) = extent(c.avgs.iter().map(|a| a.phi));
    let caption = caption + &contour_reach(&xmax, cr.phi_j, cr.inv_znu, (plo, phi_hi), ghi);
    for &x in &xmax {
        for sign in [-1.0, 1.0] {
            let pts: Vec<(f64, f64)> = (0..=60)
                .map(|k| {
                    let g = glo * (ghi / glo).powf(f64::from(k) / 60.0);
                    (cr.phi_j + sign * x * g.powf(cr.inv_znu), g)
                })
                .filter(|&(f, _)| {
                    f >= plo - 0.2 * (phi_hi - plo) && f <= phi_hi + 0.2 * (phi_hi - plo)
                })
                .collect();
            p.lines.push(Line {
                label: None,
                color: BLACK,
                dash: Dash::Dotted,
                points: pts,
            });
        }
    }
    p.vlines.push((cr.phi_j, Dash::Dashed));
    p.legend = LegendAt::UpperRight;
    // The points fill the (φ, γ̇) plane: the key (the legend every later
    // figure refers to) goes beside the plot.
    c.hollow_key(&mut p);
    fig("params", caption + &unsteady_sentence(c), 1, vec![p])
}

/// Where the |x| = x_max contours leave the simulated φ range, said in
/// words: at φ_J ± x γ̇^{1/zν} a small 1/zν keeps γ̇^{1/zν} near 1, so a
/// contour lies inside the range only below γ̇* = (w/x)^{zν}, w the range's
/// larger distance from φ_J. Empty when every contour stays inside up to
/// the largest γ̇ simulated (`g_top`).
fn contour_reach(
    xmax: &[f64],
    phi_j: f64,
    inv_znu: f64,
    (lo, hi): (f64, f64),
    g_top: f64,
) -> String {
    let w = (phi_j - lo).max(hi - phi_j);
    if !(w > 0.0 && inv_znu > 0.0 && g_top > 0.0) {
        return String::new();
    }
    let out: Vec<String> = xmax
        .iter()
        .filter_map(|&x| {
            let g = (w / x).powf(1.0 / inv_znu);
            (g < g_top).then(|| format!("|x| = {} only for {GD} ≤ {}", fmt_num(x), sci(g)))
        })
        .collect();
    if out.is_empty() {
        return String::new();
    }
    format!(
        " With 1/zν = {} the contours lie inside the simulated φ range {}–{} ({}): a window |x| ≤ x_{{max}} at \
         larger {GD} holds every φ simulated there.",
        fmt_num(inv_znu),
        fmt_num(lo),
        fmt_num(hi),
        out.join("; ")
    )
}

/// p-s-raw (p, σ vs φ) or Bp-Bs (p/γ̇², σ/γ̇² vs φ).
pub(super) fn raw(c: &FigureData, name: &str) -> Figure {
    let bagnold = name == "Bp-Bs";
    let caption = if bagnold {
        format!(
            "Bagnold coefficients (a) B_{{p}} ≡ p/{GD}² and (b) B_{{σ}} ≡ σ/{GD}² vs packing fraction φ at different {GD}{}; \
             {GD} increases from top to bottom. In the hard-core limit (φ < φ_{{J}}, {GD} → 0) the curves collapse onto \
             a γ̇-independent B_{{p}}(φ); {} Dashed line: φ_{{J}} = {} ({}).",
            c.n_label(),
            match hardcore_verdict(c.input) {
                Some(v) => format!("in this campaign: {v}."),
                None if c.input.table("hardcore_points").is_some() => {
                    "the points this campaign finds on a B_{p} plateau are those of Fig. I-vs-phi."
                        .to_string()
                }
                None => "this campaign has no hard-core analysis.".to_string(),
            },
            c.crit.phi_j_txt,
            c.crit.source
        )
    } else {
        format!(
            "(a) Pressure p and (b) shear stress σ vs packing fraction φ at different strain rates {GD}{}; {GD} decreases \
             from top to bottom. Dashed line: φ_{{J}} = {} ({}).",
            c.n_label(),
            c.crit.phi_j_txt,
            c.crit.source
        )
    };
    let panels = Observable::ALL
        .iter()
        .map(|&o| {
            let ylab = match (bagnold, o) {
                // γ̇ in the label's first run: resvg loses the glyphs around
                // a combining mark (the dot of γ̇) that follows a sub- or
                // superscript ("B_p = p/γ̇²" rasterised as "B_p = p/[…").
                (true, Observable::P) => format!("p/{GD}^{{2}} ≡ B_{{p}}{}", bagnold_unit()),
                (true, Observable::Sigma) => format!("σ/{GD}^{{2}} ≡ B_{{σ}}{}", bagnold_unit()),
                (false, o) => format!("{}{}", sym(o), stress_unit()),
            };
            let mut p = Panel::new(&letter(o, 0), Axis::lin("φ"), Axis::log(&ylab));
            if let Some(r) = c.no_avgs() {
                p.empty = Some(r);
                return p;
            }
            p.series = c.by_gdot(&c.avgs, |a| {
                let (v, e) = o.of(a);
                if bagnold {
                    (v / (a.gdot * a.gdot), e / (a.gdot * a.gdot))
                } else {
                    (v, e)
                }
            });
            p.vlines.push((c.crit.phi_j, Dash::Dashed));
            if o == Observable::P {
                p.legend = LegendAt::UpperLeft;
                c.hollow_key(&mut p);
            }
            p
        })
        .collect();
    fig(name, caption + &unsteady_sentence(c), 2, panels)
}

pub(super) fn sop(c: &FigureData) -> Figure {
    let caption = format!(
        "Macroscopic friction μ ≡ σ/p vs packing fraction φ for different {GD}{}. Dashed line: φ_{{J}} = {} ({}). \
         {GD} decreases from top to bottom.",
        c.n_label(),
        c.crit.phi_j_txt,
        c.crit.source
    );
    let mut p = Panel::new("", Axis::lin("φ"), Axis::lin("μ = σ/p"));
    if let Some(r) = c.no_avgs() {
        p.empty = Some(r);
    } else {
        p.series = c.by_gdot(&c.avgs, |a| mu_with_err(a));
        p.vlines.push((c.crit.phi_j, Dash::Dashed));
        p.legend = LegendAt::UpperRight;
        c.hollow_key(&mut p);
    }
    fig("sop", caption + &unsteady_sentence(c), 1, vec![p])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fig. params draws a contour at each x_max the campaign's fits use
    /// (the synthetic scans': 0.15, 0.2, 0.3, 0.4; it drew 0.2, 0.4 for
    /// every campaign) and its legend explains the hollow markers.
    #[test]
    fn contours_that_leave_the_phi_range_are_said_to() {
        // φ_J = 0.84, range 0.80–0.86 (w = 0.04), 1/zν = 0.15: |x| = 0.3
        // stays inside only below (0.04/0.3)^(1/0.15) ≈ 1.4·10⁻⁶.
        let t = contour_reach(&[0.3], 0.84, 0.15, (0.80, 0.86), 1e-3);
        let g: f64 = (0.04f64 / 0.3).powf(1.0 / 0.15);
        assert!(t.contains(&sci(g)), "{t}");
        // Deliberately wrong input for the rule: the paper's 1/zν = 0.32
        // at |x| = 0.04 keeps the contour inside up to γ̇ = 1: no sentence.
        assert_eq!(contour_reach(&[0.04], 0.84, 0.32, (0.80, 0.86), 1e-3), "");
    }

    #[test]
    fn params_contours_are_the_campaigns_x_max() {
        let input = crate::report::synthetic::campaign();
        let c = FigureData::new(&input);
        let f = params(&c);
        let p = &f.panels[0];
        let mut drawn: Vec<f64> = p
            .lines
            .iter()
            .filter_map(|l| l.points.first())
            .map(|&(phi, g)| ((phi - c.crit.phi_j) / g.powf(c.crit.inv_znu)).abs())
            .collect();
        drawn.sort_by(f64::total_cmp);
        drawn.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        let want = [0.15, 0.2, 0.3, 0.4];
        assert_eq!(drawn.len(), want.len(), "{drawn:?}");
        for (d, w) in drawn.iter().zip(want) {
            // Rounding only: x is recomputed from the drawn (φ, γ̇).
            assert!((d - w).abs() < 1e-9, "{drawn:?}");
        }
        assert!(
            c.n_unsteady() > 0,
            "the synthetic campaign has a hollow point"
        );
        let legend = crate::report::plot::legend_labels(p);
        assert!(legend.iter().any(|l| l == EXCLUDED_KEY), "{legend:?}");
        assert!(f.caption.contains("0.15, 0.2, 0.3, 0.4"), "{}", f.caption);
    }
}
