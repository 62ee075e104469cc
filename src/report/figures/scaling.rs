//! The critical-scaling figures: the collapse of the plain fit
//! (p-s-scaled), p/γ̇^q at the corrected fit's φ_J (p-sogdotq), and μ against
//! γ̇ at φ_J with its fit of Eq. (38) (sop-vs-gdot).

use super::windows::{chosen_window, is_ok, verdict_words, verdicts};
use super::*;

/// The φ a Fig. p-sogdotq panel draws around a φ_J: the paper's range
/// placed as the paper places it about its own φ_J (0.838–0.846 about
/// 0.84335), and the simulated φ nearest φ_J above and below it where that
/// range holds none (the curves that bend up and down are the figure).
fn phis_around(all: &[f64], phi_j: f64) -> Vec<f64> {
    let lo = phi_j - (PAPER_PHIJ - FIT_PHI.0);
    let hi = phi_j + (FIT_PHI.1 - PAPER_PHIJ);
    let mut v: Vec<f64> = all
        .iter()
        .copied()
        .filter(|&f| f >= lo - 1e-9 && f <= hi + 1e-9)
        .collect();
    let above = all
        .iter()
        .copied()
        .filter(|&f| f > phi_j)
        .min_by(f64::total_cmp);
    let below = all
        .iter()
        .copied()
        .filter(|&f| f < phi_j)
        .max_by(f64::total_cmp);
    for f in [above, below].into_iter().flatten() {
        if !v.iter().any(|&g| same(g, f)) {
            v.push(f);
        }
    }
    v.sort_by(|a, b| b.total_cmp(a));
    v
}

/// The corrected fit a p-sogdotq panel is drawn from: its q scales the
/// data and its exp(a₀) is the dashed line, so the line is the limit of
/// the very curves it overlays; (row, window rule, φ_J, q, a₀).
fn sogdotq_fit(t: &Frame, o: Observable) -> Option<(usize, String, f64, f64, f64)> {
    let (i, why) = chosen_window(t, o)?;
    if !is_ok(t, i) {
        return None;
    }
    let (pj, _) = val_err(t, i, "phiJ")?;
    let (q, _) = val_err(t, i, "q")?;
    let (a0, _) = val_err(t, i, "a0")?;
    Some((i, why, pj, q, a0))
}

#[allow(clippy::too_many_lines)]
pub(super) fn sogdotq(c: &FigureData) -> Figure {
    let all_phis: Vec<f64> = Ladder::new(c.avgs.iter().map(|a| a.phi)).values().to_vec();
    let fits = c
        .input
        .find(&["fits_corrected"], &["observable", "a0", "q", "phiJ"]);
    let mut said: Vec<String> = Vec::new();
    let panels = Observable::ALL
        .iter()
        .map(|&o| {
            let mut p = Panel::new(
                &letter(o, 0),
                Axis::log(&gd_axis()),
                Axis::log(&format!("{}/{GD}^{{q}}", sym(o))),
            );
            if let Some(r) = c.no_avgs() {
                p.empty = Some(r);
                return p;
            }
            let fit = fits.and_then(|t| Some((t, sogdotq_fit(t, o)?)));
            let (phi_j, q) = fit
                .as_ref()
                .map_or((c.crit.phi_j, c.crit.q), |(_, f)| (f.2, f.3));
            let phis = phis_around(&all_phis, phi_j);
            let range = extent(phis.iter().copied());
            match &fit {
                Some((t, (i, why, _, _, _))) => {
                    let get = |n: &str| val_err(t, *i, n).unwrap_or((f64::NAN, f64::NAN));
                    let (q, pj) = (get("q"), get("phiJ"));
                    said.push(format!(
                        "{} {}: q = {} and φ_{{J}} = {} of the corrected fit at {GD}_{{max}} = {}, x_{{max}} = {} ({why})",
                        letter(o, 0),
                        sym(o),
                        plus_minus(q.0, q.1),
                        plus_minus(pj.0, pj.1),
                        short_g(get("gdot_max").0),
                        fmt_num(get("x_max").0),
                    ));
                }
                None => said.push(format!(
                    "{} {}: q = {} from {}; no corrected fit of {} with verdict ok, so no dashed line",
                    letter(o, 0),
                    sym(o),
                    fmt_num(q),
                    c.crit.source,
                    sym(o)
                )),
            }
            // Largest φ first (top of the plot), each φ its colour on the
            // viridis scale over the φ drawn.
            for &f in &phis {
                for steady in [true, false] {
                    let mut pts: Vec<Pt> = c
                        .avgs
                        .iter()
                        .filter(|a| same(a.phi, f) && a.usable() == steady)
                        .map(|a| {
                            let (v, e) = o.of(a);
                            let s = a.gdot.powf(q);
                            Pt {
                                x: a.gdot,
                                y: v / s,
                                yerr: Some(e / s),
                            }
                        })
                        .collect();
                    if pts.is_empty() {
                        continue;
                    }
                    pts.sort_by(|a, b| a.x.total_cmp(&b.x));
                    let m = crate::report::style::Mark {
                        color: phi_color(f, range),
                        shape: crate::report::style::Shape::Circle,
                        filled: true,
                    };
                    p.series.push(Series {
                        label: if steady {
                            format!("φ = {}", fmt_num(f))
                        } else {
                            String::new()
                        },
                        mark: if steady { m } else { hollow(m) },
                        points: pts,
                        connect: steady,
                    });
                }
            }
            if let Some((t, (i, _, _, _, a0))) = fit {
                // Each to the precision of its own error, as in the caption.
                let get = |n: &str| val_err(t, i, n).unwrap_or((f64::NAN, f64::NAN));
                let (pj, qe, a0e) = (get("phiJ"), get("q"), get("a0").1);
                let line = a0.exp();
                p.hlines.push((line, Dash::Dashed));
                p.notes.push(format!("φ_{{J}} = {}", plus_minus(pj.0, pj.1)));
                p.notes.push(format!("q = {}", plus_minus(qe.0, qe.1)));
                // exp(a₀ ± δ) ≈ exp(a₀)(1 ± δ) to first order.
                p.notes.push(format!(
                    "dashed: exp(a_{{0}}) = {}",
                    plus_minus(line, line * a0e)
                ));
            }
            p.legend = LegendAt::UpperLeft;
            c.hollow_key(&mut p);
            p
        })
        .collect();
    let mut caption = format!(
        "(a) p/{GD}^{{q}} and (b) σ/{GD}^{{q}} vs {GD}{} for the φ about each panel's φ_{{J}} as the paper's 0.838–0.846 lie \
         about its φ_{{J}} = 0.84335, with the nearest simulated φ above and below φ_{{J}} (colour runs from dark, low φ, to \
         yellow, high φ; φ decreases from top to bottom). Each panel's q and φ_{{J}} are those of one corrected fit (Eq. (18)), \
         whose exp(a_{{0}}) = f_{{1}}(0) is the dashed line: the small-{GD} limit exactly at φ_{{J}}, which the curves just \
         above and below φ_{{J}} approach from either side. {}.",
        c.n_label(),
        said.join("; ")
    );
    caption.push_str(&unsteady_sentence(c));
    fig("p-sogdotq", caption, 2, panels)
}

pub(super) fn scaled(c: &FigureData) -> Figure {
    let (window, campaigns) = c.fit_phi();
    let fits = c.input.find(
        &["fits_plain"],
        &["observable", "gdot_max", "x_max", "phiJ", "q", "inv_znu"],
    );
    let mut chosen_txt: Vec<String> = Vec::new();
    let panels: Vec<Panel> = Observable::ALL
        .iter()
        .map(|&o| {
            let mut p = Panel::new(
                &letter(o, 0),
                // δφ = φ − φ_J (caption): γ̇ before any subscript, as above.
                Axis::lin(&format!("x = δφ/{GD}^{{1/zν}}")),
                Axis::log(&format!("{}/{GD}^{{q}}", sym(o))),
            );
            if let Some(r) = c.no_avgs() {
                p.empty = Some(r);
                return p;
            }
            let Some(t) = fits else {
                p.empty = Some(reason_of(c.input, "fits_plain"));
                return p;
            };
            let Some((i, why)) = chosen_window(t, o) else {
                p.empty = Some(format!("no converged plain fit of {}", sym(o)));
                return p;
            };
            let ok = is_ok(t, i);
            let verdict = verdicts(t).get(i).cloned().unwrap_or_default();
            let get = |n: &str| val_err(t, i, n).unwrap_or((f64::NAN, f64::NAN));
            let (pj, q, z, gmax) = (get("phiJ"), get("q"), get("inv_znu"), get("gdot_max").0);
            let xmax = get("x_max").0;
            chosen_txt.push(format!(
                "({}) {}: {why} ({GD}_{{max}} = {}, x_{{max}} = {}{})",
                if o == Observable::P { 'a' } else { 'b' },
                sym(o),
                short_g(gmax),
                fmt_num(xmax),
                if ok {
                    String::new()
                } else {
                    format!("; verdict: {}", verdict_words(&verdict))
                }
            ));
            let rows: Vec<StatePoint> = c
                .avgs
                .iter()
                .copied()
                .filter(|a| {
                    a.phi >= window.0 - 1e-12
                        && a.phi <= window.1 + 1e-12
                        && a.gdot <= gmax * (1.0 + 1e-9)
                })
                .collect();
            p.series = c
                .by_gdot_xy(&rows, |a| {
                    let (v, e) = o.of(a);
                    let s = a.gdot.powf(q.0);
                    Pt {
                        x: (a.phi - pj.0) / a.gdot.powf(z.0),
                        y: v / s,
                        yerr: Some(e / s),
                    }
                })
                .into_iter()
                .map(|mut s| {
                    s.connect = false;
                    s
                })
                .collect();
            p.vlines.push((-xmax, Dash::Dashed));
            p.vlines.push((xmax, Dash::Dashed));
            // The fit runs through the densest part of the collapse.
            p.cased_curves = true;
            let coeffs: Vec<f64> = (0..=5)
                .map_while(|k| val_err(t, i, &format!("a{k}")).map(|v| v.0))
                .collect();
            if !coeffs.is_empty() {
                // The scaling function exists only where it was fitted:
                // the window's |x| ≤ x_max, and within the data's x.
                let xs: Vec<f64> = p
                    .series
                    .iter()
                    .flat_map(|s| s.points.iter().map(|q| q.x))
                    .filter(|x| x.abs() <= xmax)
                    .collect();
                let (lo, hi) = extent(xs.iter().copied());
                if lo < hi {
                    p.lines.push(Line {
                        label: Some(if ok {
                            "fit, Eq. (35)".to_string()
                        } else {
                            format!("fit ({}): not a result", verdict_words(&verdict))
                        }),
                        color: if ok { FIT_RED } else { GREY },
                        dash: if ok { Dash::Solid } else { Dash::Dashed },
                        points: curve(lo, hi, 100, |x| {
                            coeffs.iter().rev().fold(0.0, |acc, a| acc * x + a).exp()
                        }),
                    });
                }
            }
            let beta = val_err(t, i, "beta").unwrap_or_else(|| ((2.0 - q.0) / z.0, f64::NAN));
            p.notes = vec![
                format!(
                    "{GD}_{{max}} = {}, x_{{max}} = {}",
                    short_g(gmax),
                    fmt_num(xmax)
                ),
                format!("φ_{{J}} = {}", plus_minus(pj.0, pj.1)),
                format!("q = {}", plus_minus(q.0, q.1)),
                format!("1/zν = {}", plus_minus(z.0, z.1)),
                format!("β = {}", plus_minus(beta.0, beta.1)),
            ];
            if !ok {
                p.notes
                    .insert(0, format!("fit {}: not a result", verdict_words(&verdict)));
            }
            p.legend = LegendAt::UpperLeft;
            c.hollow_key(&mut p);
            p
        })
        .collect();
    let mut caption = format!(
        "Scaling collapse (a) p/{GD}^{{q}} and (b) σ/{GD}^{{q}} vs x = δφ/{GD}^{{1/zν}} (δφ = φ − φ_{{J}}){}, from the plain fit \
         (Eq. (11) with w = 0, no corrections to scaling) of each observable. Data restricted to {} ≤ φ ≤ {} ({}) and \
         {GD} ≤ {GD}_{{max}} of the window shown; only |x| ≤ x_{{max}} (between the dashed lines) entered the fit, all x \
         are shown. Red: the fitted scaling function f_{{1}}(x) = exp(Σ a_{{n}} x^{{n}}) (Eq. (35)), drawn only over the \
         fitted |x| ≤ x_{{max}}; a grey dashed curve is a fit whose verdict is not ok.",
        c.n_label(),
        window.0,
        window.1,
        if campaigns {
            if window == FIT_PHI {
                "the campaign's fit window, the paper's".to_string()
            } else {
                format!(
                    "the campaign's fit window; the paper's is {}–{}",
                    FIT_PHI.0, FIT_PHI.1
                )
            }
        } else {
            "the paper's fit window; the campaign's is not recorded".to_string()
        }
    );
    if fits.is_none() {
        caption.push_str(" (No plain fits in this run.)");
    } else if !chosen_txt.is_empty() {
        caption.push_str(&format!(" Windows shown: {}.", chosen_txt.join("; ")));
    }
    caption.push_str(&unsteady_sentence(c));
    fig("p-s-scaled", caption, 2, panels)
}

pub(super) fn sop_vs_gdot(c: &FigureData) -> Figure {
    let fit = c
        .input
        .find(&["mu_at_phiJ", "mu_at_phij"], &["h1", "h2", "omega_z"]);
    let pts_tab = c.input.find(
        &[
            "mu_at_phiJ_points",
            "mu_at_phij_points",
            "mu_at_phiJ",
            "mu_at_phij",
        ],
        &["gdot", "mu", "mu_err"],
    );
    let phi = fit
        .and_then(|t| col(t, "phi"))
        .and_then(|v| v.first().copied());
    let mut p = Panel::new("", Axis::log(&gd_axis()), Axis::lin("μ = σ/p"));
    let (pts, phi_used): (Vec<Pt>, Option<f64>) = if let Some(t) = pts_tab {
        let (g, m, e) = (
            col(t, "gdot").unwrap_or_default(),
            col(t, "mu").unwrap_or_default(),
            col(t, "mu_err").unwrap_or_default(),
        );
        (
            (0..g.len())
                .map(|i| Pt {
                    x: g[i],
                    y: m[i],
                    yerr: Some(e[i]),
                })
                .collect(),
            phi,
        )
    } else if let Some(f) = phi {
        // The stage recorded its φ but not its points: the points are the
        // averages at that φ (a selection, not a computation).
        (
            c.avgs
                .iter()
                .filter(|a| same(a.phi, f))
                .map(|a| Pt {
                    x: a.gdot,
                    y: mu_with_err(a).0,
                    yerr: Some(mu_with_err(a).1),
                })
                .collect(),
            Some(f),
        )
    } else {
        (Vec::new(), None)
    };
    let phi_txt = phi_used.map_or("the φ chosen by the mu_at_phiJ stage".to_string(), |f| {
        format!("φ = {}", fmt_num(f))
    });
    let pj = c.crit.phi_j;
    let near = phi_used.map_or(String::new(), |f| {
        format!(
            " (φ_{{J}} = {} from {}; φ − φ_{{J}} = {})",
            c.crit.phi_j_txt,
            c.crit.source,
            sci(f - pj)
        )
    });
    let mut caption = format!(
        "Macroscopic friction μ ≡ σ/p vs shear strain rate {GD} at {phi_txt}{near}{}.",
        c.n_label()
    );
    if pts.is_empty() {
        p.empty = Some(reason_of(c.input, "mu_at_phiJ"));
    } else {
        let mut pts = pts;
        pts.sort_by(|a, b| a.x.total_cmp(&b.x));
        // Each point in its γ̇'s mark (the key of Fig. params); the axis
        // already names γ̇, so the legend lists only the fit.
        for q in &pts {
            p.series.push(Series {
                label: String::new(),
                mark: c.gdots.mark(q.x),
                points: vec![*q],
                connect: false,
            });
        }
        if let Some(t) = fit {
            let g = |n: &str| val_err(t, 0, n);
            if let (Some(h1), Some(h2), Some(w)) = (g("h1"), g("h2"), g("omega_z")) {
                let (lo, hi) = pts
                    .iter()
                    .fold((f64::INFINITY, 0f64), |(l, h), q| (l.min(q.x), h.max(q.x)));
                let curve = (0..=80)
                    .map(|k| {
                        let x = lo * (hi / lo).powf(f64::from(k) / 80.0);
                        (x, h1.0 + h2.0 * x.powf(w.0))
                    })
                    .collect();
                p.lines.push(Line {
                    label: Some("fit, Eq. (38)".to_string()),
                    color: FIT_RED,
                    dash: Dash::Solid,
                    points: curve,
                });
                p.notes.push(format!("ω/z = {}", plus_minus(w.0, w.1)));
                p.notes
                    .push(format!("h_{{1}} = {}", plus_minus(h1.0, h1.1)));
                caption.push_str(&format!(
                    " Red: the fit of Eq. (38), μ = h_{{1}} + h_{{2}} {GD}^{{ω/z}}, over the data's {GD} range. This run: \
                     ω/z = {} (paper: {}).",
                    plus_minus(w.0, w.1),
                    paper::MU_GDOT_OMEGA_Z.printed
                ));
                p.legend = LegendAt::UpperLeft;
            }
        }
    }
    fig("sop-vs-gdot", caption, 1, vec![p])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fitted f₁(x) of the collapse is drawn over the markers with a
    /// white casing: in the SVG the red curve comes after every marker
    /// and right after a wider white curve through the same points (it
    /// was drawn bare and vanished under the points at |x| ≤ x_max).
    /// Fig. sop-vs-gdot's fit, whose points sit on it, has no casing.
    #[test]
    fn the_fitted_scaling_function_is_drawn_on_top_of_the_points() {
        let input = crate::report::synthetic::campaign();
        let c = FigureData::new(&input);
        let svg = scaled(&c).to_svg().expect("svg");
        let red = format!(
            "stroke=\"#{:02X}{:02X}{:02X}\"",
            FIT_RED.0, FIT_RED.1, FIT_RED.2
        );
        let lines: Vec<&str> = svg.split('<').collect();
        let fit = lines
            .iter()
            .position(|l| l.starts_with("polyline") && l.contains(&red))
            .expect("a red fit curve");
        fn points(l: &str) -> Option<&str> {
            l.split("points=\"").nth(1)?.split('"').next()
        }
        let casing = lines[fit - 1];
        assert!(
            casing.starts_with("polyline")
                && casing.contains("stroke=\"#FFFFFF\"")
                && casing.contains(&format!(
                    "stroke-width=\"{}\"",
                    crate::report::plot::render::HALO_W
                ))
                && points(casing) == points(lines[fit]),
            "{casing}"
        );
        // The panel's markers (polygons) come first; what follows the
        // curve in its panel is the legend's, drawn beside the plot.
        assert!(
            lines[..fit].iter().any(|l| l.starts_with("polygon")),
            "the fit is drawn before the markers"
        );
        let mu = sop_vs_gdot(&c).to_svg().expect("svg");
        assert!(mu.contains(&red), "sop-vs-gdot draws its fit");
        let cased = |l: &&str| {
            l.starts_with("polyline")
                && l.contains("stroke=\"#FFFFFF\"")
                && l.contains(&format!(
                    "stroke-width=\"{}\"",
                    crate::report::plot::render::HALO_W
                ))
        };
        assert!(!mu.split('<').any(|l| cased(&l)), "no casing there");
    }

    /// p-sogdotq's notes give φ_J, q and the dashed line with their errors
    /// at the precision of those errors (they were printed to six digits
    /// with none).
    #[test]
    fn sogdotq_notes_carry_their_errors() {
        let mut input = crate::report::synthetic::campaign();
        let t = input.tables.get_mut("fits_corrected").expect("fits");
        let n = t.n_rows();
        // The stage writes a0_err; the synthetic table lacks it.
        t.push("a0_err", crate::report::frame::Column::F64(vec![0.05; n]));
        let f = sogdotq(&FigureData::new(&input));
        for p in &f.panels {
            for key in ["φ_{J} = ", "q = ", "dashed: exp(a_{0}) = "] {
                let note = p
                    .notes
                    .iter()
                    .find(|n| n.starts_with(key))
                    .unwrap_or_else(|| panic!("no note {key}: {:?}", p.notes));
                assert!(note.contains(" ± "), "{note}");
                // Two significant digits of the error: never six decimals.
                let err = note.rsplit(" ± ").next().unwrap_or_default();
                let digits = err.chars().filter(char::is_ascii_digit).count();
                assert!(digits <= 6 && !err.contains("00000"), "{note}");
            }
        }
    }

    /// The dashed small-γ̇ limit belongs to the curves it overlays: drawn
    /// from the fit whose q scales them, it lies within 3× of the curve at
    /// the φ nearest that fit's φ_J at its smallest γ̇, whatever Table I
    /// says; scaled by another q (Table I's 0.133 against the fit's 0.38)
    /// the line sat 30× off at γ̇ = 10⁻⁶. A φ above φ_J is drawn.
    #[test]
    fn the_dashed_limit_is_drawn_from_the_fit_that_scales_the_data() {
        let mut input = crate::report::synthetic::campaign();
        let t1 = input.tables.get_mut("table1").expect("table1");
        t1.push("q", crate::report::frame::Column::F64(vec![0.133]));
        let c = FigureData::new(&input);
        let f = sogdotq(&c);
        let fits = &input.tables["fits_corrected"];
        for (o, p) in Observable::ALL.iter().zip(&f.panels) {
            let (_, _, pj, _, _) = sogdotq_fit(fits, *o).expect("an ok fit");
            let (line, _) = p.hlines.first().copied().expect("a dashed line");
            let phi = |s: &Series| {
                s.label
                    .trim_start_matches("φ = ")
                    .parse::<f64>()
                    .unwrap_or(f64::NAN)
            };
            let near = p
                .series
                .iter()
                .filter(|s| !s.label.is_empty())
                .min_by(|a, b| (phi(a) - pj).abs().total_cmp(&(phi(b) - pj).abs()))
                .expect("curves");
            let low = near
                .points
                .iter()
                .min_by(|a, b| a.x.total_cmp(&b.x))
                .expect("points");
            let r = low.y / line;
            assert!(r > 1.0 / 3.0 && r < 3.0, "{}: curve/line = {r}", sym(*o));
            assert!(p.series.iter().any(|s| phi(s) > pj), "a φ above φ_J");
        }
        assert!(f.caption.contains("q = 0.380"), "{}", f.caption);
        // The campaign's φ above its φ_J are drawn though the paper's range
        // ends below it.
        let v = phis_around(&[0.80, 0.838, 0.842, 0.846, 0.848, 0.86], 0.8463);
        assert_eq!(v, [0.848, 0.846, 0.842]);
    }
}
