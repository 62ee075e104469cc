//! The hard-core limit: I and μ against φ at the B_p plateau means, with
//! the fitted laws and the paper's (I-vs-phi, mu-vs-phi).

use super::*;

/// The hard-core analysis' overall verdict: the `verdict` column or
/// metadata of the `hardcore` table (e.g. "hard-core limit not
/// reached"), else `None`.
pub(super) fn hardcore_verdict(input: &ReportInput) -> Option<String> {
    let t = input.table("hardcore")?;
    if let Some(v) = t.meta.get("verdict").filter(|v| !v.is_empty()) {
        return Some(v.clone());
    }
    t.strs("verdict")?
        .into_iter()
        .find(|v| !v.is_empty() && v != "ok")
}

#[allow(clippy::too_many_lines)]
/// The paper's hard-core law over this run's plateau points (dotted blue),
/// and in the caption each point's pull against it (`hardcore_paper`).
fn paper_law_overlay(
    c: &FigureData,
    p: &mut Panel,
    caption: &mut String,
    phis: impl Iterator<Item = f64>,
) {
    // Over this run's plateau points only (below the paper's anchor): the
    // comparison is where the data are.
    let (lo, top) = extent(phis);
    let hi = top.min(paper::HARDCORE_I_ANCHOR.0);
    if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) {
        return;
    }
    p.lines.push(Line {
        label: Some("paper law".into()),
        color: PAPER_BLUE,
        dash: Dash::Dotted,
        points: curve(lo, hi, 80, |f| crate::analysis::hardcore::paper_law_i(f).0),
    });
    caption.push_str(&format!(
        " Dotted blue: the paper's law I = C(φ_{{J}} − φ)^{{1/a}} (φ_{{J}} = {}, a = {}), its C pinned at the paper's \
         I_{{min}} ≈ 5×10^{{−5}} at φ = {} (the paper quotes no C).",
        paper::HARDCORE_I_PHIJ,
        paper::HARDCORE_I_A.printed,
        paper::HARDCORE_I_ANCHOR.0
    ));
    let Some(t) = c.input.table("hardcore_paper") else {
        return;
    };
    let (Some(phi), Some(pull), Some(inw)) =
        (col(t, "phi"), col(t, "pull"), t.bools("in_paper_window"))
    else {
        return;
    };
    if phi.is_empty() {
        return;
    }
    let list: Vec<String> = phi
        .iter()
        .zip(&pull)
        .map(|(f, q)| format!("{} {:+.1}", fmt_num(*f), q))
        .collect();
    let inside = inw.iter().filter(|&&b| b).count();
    caption.push_str(&format!(
        " Pulls of the plateau points against it, (I − I_{{paper}})/σ: {} ({inside} of {} inside the paper's I ≤ 10^{{−2}}).",
        list.join(", "),
        phi.len()
    ));
}

pub(super) fn hardcore_fig(c: &FigureData, name: &str) -> Figure {
    let is_i = name == "I-vs-phi";
    let pts_tab = c
        .input
        .find(&["hardcore_points", "hardcore"], &["phi", "gdot", "i"]);
    let fits = c.input.find(
        &["hardcore", "hardcore_fits"],
        &["quantity", "phiJ", "exponent"],
    );
    let quantity = if is_i { "I" } else { "mu" };
    let fit_row = fits.and_then(|t| {
        let q = t.strs("quantity")?;
        (0..q.len()).find(|&i| q[i].eq_ignore_ascii_case(quantity))
    });
    let ylab = if is_i {
        format!("I = {GD}/√p")
    } else {
        "μ = σ/p".to_string()
    };
    let mut p = Panel::new(
        "",
        Axis::lin("φ"),
        if is_i {
            Axis::log(&ylab)
        } else {
            Axis::lin(&ylab)
        },
    );
    let mut caption = if is_i {
        format!(
            "Inertial number I = {GD}/√p vs packing fraction φ in the hard-core limit (φ < φ_{{J}}, B_{{p}} independent \
             of {GD}){}: only the φ whose B_{{p}} has a plateau in {GD}, each point the plateau's mean (its rates are \
             table hardcore_points' gdot to gdot_hi; the state points the exclusion rule leaves out never enter it). \
             Filled black: fitted; grey diamonds: on a plateau but outside the fit's range (the reason is in the table).",
            c.n_label()
        )
    } else {
        format!(
            "Macroscopic friction μ ≡ σ/p vs packing fraction φ for the same hard-core points as Fig. I-vs-phi{} (the \
             B_{{p}} plateau means; filled black: fitted; grey diamonds: on a plateau but outside the fit's range).",
            c.n_label()
        )
    };
    // Said only when a curve is drawn: a caption naming a red fit over a
    // figure without one is what a referee reads as a broken figure.
    let law = if is_i {
        "fit of I = C(φ_{J} − φ)^{1/a} (Eq. (25) inverted)"
    } else {
        "fit of μ = μ_{J} + C_{μ}(φ_{J} − φ)^{ων} (Eq. (32))"
    };
    let verdict = hardcore_verdict(c.input);
    let Some(t) = pts_tab else {
        p.empty = Some(
            verdict
                .clone()
                .or_else(|| fits.and_then(Frame::reason))
                .unwrap_or_else(|| reason_of(c.input, "hardcore_points")),
        );
        return fig(name, caption, 1, vec![p]);
    };
    let n = t.n_rows();
    let sel = t
        .bools("selected")
        .or_else(|| t.bools("hardcore"))
        .unwrap_or_else(|| vec![true; n]);
    let phi = col(t, "phi").unwrap_or_default();
    let (yv, ye) = if is_i {
        (
            col(t, "i").unwrap_or_default(),
            col(t, "i_err").unwrap_or_else(|| vec![f64::NAN; n]),
        )
    } else {
        (
            col(t, "mu").unwrap_or_else(|| vec![f64::NAN; n]),
            col(t, "mu_err").unwrap_or_else(|| vec![f64::NAN; n]),
        )
    };
    // On a B_p plateau (the hard-core limit) or not; the latter are not
    // drawn in a figure of the hard-core limit.
    let hard = t.bools("hardcore").unwrap_or_else(|| sel.clone());
    let rows: Vec<usize> = (0..n).filter(|&i| sel[i]).collect();
    if rows.is_empty() {
        let why = fits
            .zip(fit_row)
            .and_then(|(f, i)| f.strs("reason").and_then(|r| r.get(i).cloned()));
        p.empty = Some(
            verdict
                .clone()
                .or_else(|| why.filter(|r| !r.is_empty()))
                .unwrap_or_else(|| {
                    "hard-core limit not reached: no state point is on a B_p plateau".into()
                }),
        );
        return fig(name, caption, 1, vec![p]);
    }
    let group = |keep: &dyn Fn(usize) -> bool| -> Vec<Pt> {
        let mut pts: Vec<Pt> = (0..n)
            .filter(|&i| keep(i))
            .map(|i| Pt {
                x: phi[i],
                y: yv[i],
                yerr: Some(ye[i]),
            })
            .collect();
        pts.sort_by(|a, b| a.x.total_cmp(&b.x));
        pts
    };
    p.series.push(Series {
        label: "plateau mean, fitted".into(),
        mark: crate::report::style::Mark {
            color: BLACK,
            shape: crate::report::style::Shape::Circle,
            filled: true,
        },
        points: group(&|i| sel[i]),
        connect: false,
    });
    let outside = group(&|i| hard[i] && !sel[i]);
    if !outside.is_empty() {
        p.series.push(Series {
            label: "plateau mean, outside the fit's range".into(),
            mark: outside_mark(),
            points: outside,
            connect: false,
        });
    }
    let not_hard = (0..n).filter(|&i| !hard[i]).count();
    if not_hard > 0 {
        caption.push_str(&format!(
            " {not_hard} simulated φ without a B_{{p}} plateau (not in the hard-core limit) are not drawn; Fig. Bp-Bs shows them."
        ));
    }
    p.legend = LegendAt::LowerLeft;
    if is_i {
        paper_law_overlay(c, &mut p, &mut caption, rows.iter().map(|&i| phi[i]));
    }
    if let (Some(f), Some(i)) = (fits, fit_row) {
        let get = |n: &str| val_err(f, i, n);
        let status = f
            .strs("status")
            .and_then(|v| v.get(i).cloned())
            .unwrap_or_else(|| "ok".into());
        let ok = status == "ok" || status.is_empty();
        if let (Some(pj), Some(ex)) = (get("phiJ"), get("exponent")) {
            let amp = get("amplitude").or_else(|| get("c")).map(|v| v.0);
            let mu_j = get("mu_j").map(|v| v.0);
            // The law holds where it was fitted: over the selected points'
            // φ (the stage's phi_min..phi_max when it records them).
            let (lo, hi) = extent(rows.iter().map(|&i| phi[i]));
            let lo = get("phi_min").map_or(lo, |v| v.0);
            let hi = get("phi_max").map_or(hi, |v| v.0).min(pj.0);
            if lo < hi {
                caption.push_str(&if ok {
                    format!(" Red: {law} over the fitted φ range; dashed: its φ_{{J}}.")
                } else {
                    format!(
                        " Grey dashed: {law} over the fitted φ range, status {status}, not a result; \
                         dashed vertical: its φ_{{J}}."
                    )
                });
                p.lines.push(Line {
                    label: Some(if ok {
                        "fit".to_string()
                    } else {
                        format!("fit ({status}): not a result")
                    }),
                    color: if ok { FIT_RED } else { GREY },
                    dash: if ok { Dash::Solid } else { Dash::Dashed },
                    points: curve(lo, hi, 80, |f| {
                        let d = pj.0 - f;
                        if is_i {
                            amp.map_or(f64::NAN, |a| a * d.powf(1.0 / ex.0))
                        } else {
                            match (mu_j, amp) {
                                (Some(m), Some(a)) => m + a * d.powf(ex.0),
                                _ => f64::NAN,
                            }
                        }
                    }),
                });
            } else {
                caption.push_str(&format!(
                    " No {law} curve is drawn: its φ range is empty; dashed: its φ_{{J}}."
                ));
            }
            p.vlines.push((pj.0, Dash::Dashed));
            let (sym, paper) = if is_i {
                (
                    "a",
                    format!(
                        "φ_{{J}} = {}, a = {}",
                        paper::HARDCORE_I_PHIJ,
                        paper::HARDCORE_I_A.printed
                    ),
                )
            } else {
                (
                    "ων",
                    format!(
                        "φ_{{J}} ≈ {}, ων = {}",
                        paper::HARDCORE_MU_PHIJ,
                        paper::HARDCORE_MU_OMEGA_NU.printed
                    ),
                )
            };
            p.notes
                .push(format!("φ_{{J}} = {}", plus_minus(pj.0, pj.1)));
            p.notes.push(format!("{sym} = {}", plus_minus(ex.0, ex.1)));
            if !ok {
                p.notes.push(format!("fit {status}: not a result"));
            }
            caption.push_str(&format!(
                " This run: φ_{{J}} = {}, {sym} = {} (paper: {paper}){}.",
                plus_minus(pj.0, pj.1),
                plus_minus(ex.0, ex.1),
                if ok {
                    String::new()
                } else {
                    format!("; fit status {status}")
                }
            ));
            if let Some(src) = f.strs("phiJ_source").and_then(|v| v.get(i).cloned())
                && src.contains("fixed")
            {
                caption.push_str(" φ_{J} was fixed from the I(φ) fit.");
            }
        }
    } else if let Some(r) = verdict.clone().or_else(|| fits.and_then(Frame::reason)) {
        p.notes.push(format!("no fit: {r}"));
        caption.push_str(&format!(" No fit is drawn: {r}."));
    }
    fig(name, caption, 1, vec![p])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hard-core figures draw only points in the hard-core limit (on a
    /// B_p plateau); a plateau point outside the fit's range has its own
    /// filled marker, not the hollow of an excluded point; the legend names
    /// plateau means, not one γ̇.
    #[test]
    fn hardcore_figures_draw_hard_core_points_with_one_meaning_per_marker() {
        let mut input = crate::report::synthetic::campaign();
        let t = input.tables.get_mut("hardcore_points").expect("points");
        t.push(
            "selected",
            crate::report::frame::Column::Bool(vec![false, true, true, true, false]),
        );
        let c = FigureData::new(&input);
        for name in ["I-vs-phi", "mu-vs-phi"] {
            let f = hardcore_fig(&c, name);
            let p = &f.panels[0];
            let xs: Vec<f64> = p
                .series
                .iter()
                .flat_map(|s| &s.points)
                .map(|q| q.x)
                .collect();
            assert_eq!(
                xs.len(),
                4,
                "{name}: the off-plateau φ = 0.842 is not drawn"
            );
            assert!(xs.iter().all(|&x| x < 0.841), "{name}: {xs:?}");
            assert!(
                p.series.iter().all(|s| s.mark.filled),
                "{name}: nothing hollow"
            );
            let out = p
                .series
                .iter()
                .find(|s| s.mark == outside_mark())
                .expect("the outside-range marker");
            assert_eq!(out.points.len(), 1);
            assert!((out.points[0].x - 0.834).abs() < 1e-12);
            let legend = crate::report::plot::legend_labels(p);
            assert!(legend.iter().all(|l| !l.contains(GD)), "{name}: {legend:?}");
        }
    }
}
