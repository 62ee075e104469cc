//! The fit-window scans: each fit parameter against γ̇_max, one curve per
//! x_max (chisq-p-s, fitparams…, omeganu, fA1–fA4), and the verdict rules
//! that say which windows are results and which one a collapse draws.

use super::*;

/// The fit's verdict (the fit tables' `verdict` column); tables without it: `ok` when
/// converged, else `not_converged`.
/// A window that repeats an earlier window's point set (`same_points_as`)
/// reads `repeat`: the same fit, drawn once, at the earlier window.
pub(super) fn verdicts(t: &Frame) -> Vec<String> {
    let mut v = t.strs("verdict").unwrap_or_else(|| {
        t.bools("converged")
            .unwrap_or_else(|| vec![true; t.n_rows()])
            .into_iter()
            .map(|c| if c { "ok" } else { "not_converged" }.to_string())
            .collect()
    });
    if let Some(rep) = t.strs("same_points_as") {
        for (v, r) in v.iter_mut().zip(rep) {
            if !r.is_empty() {
                *v = "repeat".into();
            }
        }
    }
    v
}

pub(super) fn is_ok(t: &Frame, i: usize) -> bool {
    verdicts(t).get(i).is_some_and(|v| v == "ok")
}

/// The verdict in words, for notes and captions.
pub(super) fn verdict_words(v: &str) -> String {
    match v {
        "ok" => "ok".into(),
        "not_self_consistent" => "not self-consistent".into(),
        "implausible" => "implausible".into(),
        "not_converged" => "not converged".into(),
        "poor_fit" => "poor fit (χ² improbable at its dof)".into(),
        "repeat" => "the same points as an earlier window".into(),
        other => other.replace('_', " "),
    }
}

/// The window a collapse is drawn with, and the rule that chose it: the
/// paper's (γ̇_max = 5×10⁻⁶, x_max = 0.4) when that fit is ok; else the
/// smallest ok window (fewest points, then smaller γ̇_max) with χ²_dof ≤ 2;
/// else the ok window of smallest χ²_dof; else (no ok fit) the converged
/// window of smallest χ²_dof, which the figure then marks as not a result.
pub(super) fn chosen_window(t: &Frame, o: Observable) -> Option<(usize, String)> {
    let obs = t.strs("observable")?;
    let g = col(t, "gdot_max")?;
    let x = col(t, "x_max")?;
    let verdict = verdicts(t);
    let n = col(t, "n_points").unwrap_or_else(|| vec![0.0; obs.len()]);
    let chi = col(t, "chi2_dof").unwrap_or_else(|| vec![f64::NAN; obs.len()]);
    let mine: Vec<usize> = (0..obs.len()).filter(|&i| obs[i] == o.name()).collect();
    let ok: Vec<usize> = mine
        .iter()
        .copied()
        .filter(|&i| verdict[i] == "ok")
        .collect();
    if let Some(&i) = ok.iter().find(|&&i| same(g[i], 5e-6) && same(x[i], 0.4)) {
        return Some((i, "the paper's window".into()));
    }
    let smallest = ok
        .iter()
        .copied()
        .filter(|&i| chi[i] <= 2.0)
        .min_by(|&a, &b| {
            n[a].total_cmp(&n[b])
                .then(g[a].total_cmp(&g[b]))
                .then(a.cmp(&b))
        });
    if let Some(i) = smallest {
        return Some((
            i,
            "the paper's window has no ok fit; the smallest ok window with χ²_{dof} ≤ 2".into(),
        ));
    }
    let least_chi = |set: &[usize]| {
        set.iter()
            .copied()
            .filter(|&i| chi[i].is_finite())
            .min_by(|&a, &b| chi[a].total_cmp(&chi[b]).then(a.cmp(&b)))
    };
    if let Some(i) = least_chi(&ok) {
        return Some((
            i,
            "no ok window has χ²_{dof} ≤ 2; the ok window of smallest χ²_{dof}".into(),
        ));
    }
    let converged: Vec<usize> = mine
        .iter()
        .copied()
        .filter(|&i| verdict[i] != "not_converged")
        .collect();
    least_chi(&converged).map(|i| {
        (
            i,
            format!(
                "no fit of {} is ok; the window of smallest χ²_{{dof}}, {}",
                sym(o),
                verdict_words(&verdict[i])
            ),
        )
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Variant {
    Free,
    Oh,
    DeGiuli,
}

impl Variant {
    /// Matches the `variant` column loosely: stage authors may write
    /// `free`, `oh` / `OH-fixed` / `otsuki`, `degiuli` / `DeGiuli-fixed`.
    fn matches(self, s: &str) -> bool {
        let s = s.to_lowercase().replace(['-', '_', ' '], "");
        match self {
            Variant::Free => s.contains("free"),
            Variant::Oh => s.starts_with("oh") || s.contains("otsuki") || s.contains("hayakawa"),
            Variant::DeGiuli => s.contains("degiuli") || s.contains("dg"),
        }
    }
    fn describe(self) -> &'static str {
        match self {
            Variant::Free => "with φ_{J}, q, 1/zν, c_{1}, c_{2} all free",
            Variant::Oh => "with q = 1/zν = 0.4 fixed (Otsuki–Hayakawa)",
            Variant::DeGiuli => "with β = 5.7, y = 1 fixed, i.e. q = 1/zν = 2/6.7 (DeGiuli et al.)",
        }
    }
}

fn param_label(p: &str) -> String {
    match p {
        "chi2_dof" => "χ²_{dof}".into(),
        "phiJ" => "φ_{J}".into(),
        "inv_znu" => "1/zν".into(),
        "beta" => "β = (2 − q)zν".into(),
        "y" => "y = q zν".into(),
        "omega_z" => "ω/z".into(),
        "omega_nu" => "ων".into(),
        "c1" => "c_{1}".into(),
        "c2" => "c_{2}".into(),
        other => other.into(),
    }
}

/// A window-scan figure: parameters vs γ̇_max, one curve per x_max, p left
/// and σ right, one row per parameter.
#[allow(clippy::too_many_lines)]
pub(super) fn window_fig(
    c: &FigureData,
    name: &str,
    table: &str,
    variant: Option<Variant>,
    params: &[&str],
) -> Figure {
    let model = match table {
        "fits_plain" => "the scaling form without corrections to scaling (Eq. (11) with w = 0; f_{1} = exp of a 5th-order polynomial, Eq. (35))".to_string(),
        "fits_corrected" => "the scaling form with the leading correction to scaling (Eq. (18); f_{1}, f_{2} as in Eq. (36))".to_string(),
        _ => format!(
            "the scaling form with logarithmic corrections (Eq. (47)) {}",
            variant.map_or("", Variant::describe)
        ),
    };
    let what: Vec<String> = params.iter().map(|p| param_label(p)).collect();
    let mut caption = format!(
        "{} from fits of pressure p (left column) and shear stress σ (right column) to {model}, vs the strain-rate cutoff \
         {GD}_{{max}} (only {GD} ≤ {GD}_{{max}} used), one colour and marker per cutoff x_{{max}} on |x| = \
         |δφ|/{GD}^{{1/zν}} (dark: small x_{{max}}; this key is not the {GD} key of Fig. params). Error bars: one standard \
         error from the covariance (JᵀWJ)⁻¹, scaled by √χ²_{{dof}} where it exceeds 1. Filled markers joined by lines: fits with verdict \
         ok; hollow, unjoined: converged fits that are not self-consistent, implausible or poor fits (χ² improbable at its dof; shown, not results); \
         a window that selected the same points as an earlier one is that fit and is drawn once; fits \
         that did not converge are not drawn and break the line. Markers are shifted slightly along {GD}_{{max}} so \
         error bars do not overlap. The y axes span the ok fits (with their errors) and the hollow ones near them; an \
         arrow at the frame marks a hollow point or an error bar beyond it.",
        what.join(", ")
    );
    if name == "fA4" {
        caption.push_str(" χ²_{dof} is on a log axis, as in the paper.");
    }
    let frame = c.input.find(&[table], &["observable", "gdot_max", "x_max"]);
    let rows = frame.map(|t| {
        let n = t.n_rows();
        let keep: Vec<bool> = match (variant, t.strs("variant")) {
            (Some(v), Some(vs)) => vs.iter().map(|s| v.matches(s)).collect(),
            (Some(_), None) => vec![false; n],
            (None, _) => vec![true; n],
        };
        (t, keep)
    });
    let mut panels = Vec::new();
    for (r, &param) in params.iter().enumerate() {
        for &o in &Observable::ALL {
            let log_y = param == "chi2_dof" && name == "fA4";
            let ylab = param_label(param);
            let mut p = Panel::new(
                &letter(o, r),
                Axis::log(&gdmax_axis()),
                if log_y {
                    Axis::log(&ylab)
                } else {
                    Axis::lin(&ylab)
                },
            );
            let Some((t, keep)) = &rows else {
                p.empty = Some(reason_of(c.input, table));
                panels.push(p);
                continue;
            };
            let obs = t.strs("observable").unwrap_or_default();
            let sel: Vec<usize> = (0..t.n_rows())
                .filter(|&i| keep[i] && obs[i] == o.name())
                .collect();
            if sel.is_empty() {
                p.empty = Some(match variant {
                    Some(v) => {
                        format!("no {} rows for {:?} in `{table}`", sym(o), v).to_lowercase()
                    }
                    None => t
                        .reason()
                        .unwrap_or_else(|| format!("no {} rows in `{table}`", sym(o))),
                });
                panels.push(p);
                continue;
            }
            let verdict = verdicts(t);
            let g = col(t, "gdot_max").unwrap_or_default();
            let x = col(t, "x_max").unwrap_or_default();
            let values = derived(t, param);
            // x_max keeps its mark across the panels of the figure: the
            // ladder is the whole table's, not this panel's.
            let xl = Ladder::new(
                (0..t.n_rows())
                    .filter(|&i| keep[i])
                    .map(|i| x.get(i).copied().unwrap_or(f64::NAN)),
            );
            let k = xl.values().len();
            let (mut n_ok, mut n_hollow) = (0usize, 0usize);
            for (j, &xm) in xl.values().iter().enumerate() {
                let shift = 10f64.powf(0.02 * (j as f64 - (k as f64 - 1.0) / 2.0));
                let m = ramp_mark(k - 1 - j, k);
                let mut rows: Vec<usize> =
                    sel.iter().copied().filter(|&i| same(x[i], xm)).collect();
                rows.sort_by(|&a, &b| g[a].total_cmp(&g[b]));
                // Runs of consecutive ok windows are joined; a window that
                // failed (any verdict but ok) breaks the line.
                let mut runs: Vec<Vec<Pt>> = vec![Vec::new()];
                let mut bad: Vec<Pt> = Vec::new();
                for &i in &rows {
                    if verdict[i] == "repeat" {
                        continue;
                    }
                    let pt = values.get(i).copied().flatten().map(|(v, e)| Pt {
                        x: g[i] * shift,
                        y: v,
                        yerr: (param != "chi2_dof").then_some(e),
                    });
                    match (verdict[i].as_str(), pt) {
                        ("ok", Some(pt)) => {
                            if let Some(r) = runs.last_mut() {
                                r.push(pt);
                            }
                        }
                        (v, pt) => {
                            runs.push(Vec::new());
                            if let (false, Some(pt)) = (v == "not_converged", pt) {
                                bad.push(pt);
                            }
                        }
                    }
                }
                let label = format!("x_{{max}} = {}", fmt_num(xm));
                let mut labelled = false;
                for run in runs.into_iter().filter(|r| !r.is_empty()) {
                    n_ok += run.len();
                    p.series.push(Series {
                        label: if labelled {
                            String::new()
                        } else {
                            label.clone()
                        },
                        mark: m,
                        points: run,
                        connect: true,
                    });
                    labelled = true;
                }
                if !bad.is_empty() {
                    n_hollow += bad.len();
                    p.series.push(Series {
                        label: if labelled {
                            String::new()
                        } else {
                            format!("{label} (none ok)")
                        },
                        mark: hollow(m),
                        points: bad,
                        connect: false,
                    });
                }
            }
            let n_bad = sel
                .iter()
                .filter(|&&i| verdict[i] == "not_converged")
                .count();
            if n_ok + n_hollow <= 1 {
                p.empty = Some(single_or_none(t, &sel, &verdict, param, o, n_bad));
                p.series.clear();
                panels.push(p);
                continue;
            }
            if n_bad > 0 {
                p.notes
                    .push(format!("{n_bad} of {} not converged", sel.len()));
            }
            if n_hollow > 0 {
                p.notes.push(format!("{n_hollow} hollow: not ok"));
            }
            if n_ok == 0 {
                p.notes.push("no window ok".into());
            }
            if param == "chi2_dof" {
                p.hlines.push((1.0, Dash::Dotted));
            }
            if r == 0 && o == Observable::P {
                p.legend = LegendAt::UpperLeft;
            }
            panels.push(p);
        }
    }
    fig(name, caption, 2, panels)
}

/// The sentence of a window-scan panel with one drawable window or none.
fn single_or_none(
    t: &Frame,
    sel: &[usize],
    verdict: &[String],
    param: &str,
    o: Observable,
    n_bad: usize,
) -> String {
    let values = derived(t, param);
    let g = col(t, "gdot_max").unwrap_or_default();
    let x = col(t, "x_max").unwrap_or_default();
    let drawn: Vec<usize> = sel
        .iter()
        .copied()
        .filter(|&i| verdict[i] != "not_converged" && values.get(i).copied().flatten().is_some())
        .collect();
    if let [i] = drawn[..] {
        let (v, e) = values[i].unwrap_or((f64::NAN, f64::NAN));
        return format!(
            "only one of the {} windows of {} gave a value: {} = {} at {GD}_{{max}} = {}, x_{{max}} = {} (verdict: {}); \
             a single window cannot show a trend",
            sel.len(),
            sym(o),
            param_label(param),
            if param == "chi2_dof" {
                fmt_num(v)
            } else {
                plus_minus(v, e)
            },
            short_g(g[i]),
            fmt_num(x[i]),
            verdict_words(&verdict[i])
        );
    }
    // The most common reason (up to its first clause), so the panel says
    // why the fits failed, not just that they did.
    let reasons = t
        .strs("verdict_reason")
        .filter(|r| r.iter().any(|s| !s.is_empty()))
        .or_else(|| t.strs("status"))
        .unwrap_or_default();
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for &i in sel {
        if let Some(s) = reasons.get(i).filter(|s| !s.is_empty()) {
            let short: String = s.split(" (").next().unwrap_or(s).chars().take(90).collect();
            *counts.entry(short).or_default() += 1;
        }
    }
    let top = counts
        .into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)));
    let example = top.map_or(String::new(), |(s, n)| format!("; {n}× {s}"));
    let what = if n_bad == sel.len() {
        "converged".to_string()
    } else {
        format!("gave a finite {}", param_label(param))
    };
    format!(
        "none of the {} windows of {} {what}{example}",
        sel.len(),
        sym(o)
    )
}

/// A parameter column with its error, per row; β and y are formed from q and
/// 1/zν (errors without their covariance) only when the table lacks them.
fn derived(t: &Frame, param: &str) -> Vec<Option<(f64, f64)>> {
    let n = t.n_rows();
    if col(t, param).is_some() {
        return (0..n).map(|i| val_err(t, i, param)).collect();
    }
    let (Some(q), Some(z)) = (col(t, "q"), col(t, "inv_znu")) else {
        return vec![None; n];
    };
    let qe = col(t, "q_err").unwrap_or_else(|| vec![f64::NAN; n]);
    let ze = col(t, "inv_znu_err").unwrap_or_else(|| vec![f64::NAN; n]);
    (0..n)
        .map(|i| {
            let num = if param == "beta" {
                2.0 - q[i]
            } else if param == "y" {
                q[i]
            } else {
                return None;
            };
            let v = num / z[i];
            let e = v.abs() * ((qe[i] / num).powi(2) + (ze[i] / z[i]).powi(2)).sqrt();
            v.is_finite().then_some((v, e))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A window-scan column with one window or none says so in a sentence:
    /// which window, its value and verdict, or the commonest
    /// reason the fits failed.
    #[test]
    fn a_scan_with_one_window_or_none_gets_a_sentence() {
        let input = crate::report::synthetic::campaign();
        let t = &input.tables["fits_plain"];
        let obs = t.strs("observable").expect("obs");
        let sel: Vec<usize> = (0..t.n_rows()).filter(|&i| obs[i] == "p").collect();
        assert!(sel.len() >= 3, "the synthetic scan has windows");
        let mut verdict = verdicts(t);
        for &i in &sel[1..] {
            verdict[i] = "not_converged".into();
        }
        let one = single_or_none(t, &sel, &verdict, "phiJ", Observable::P, sel.len() - 1);
        let g = col(t, "gdot_max").expect("g")[sel[0]];
        assert!(
            one.starts_with(&format!(
                "only one of the {} windows of p gave a value: φ_{{J}} = ",
                sel.len()
            )) && one.contains(&format!("{GD}_{{max}} = {}", short_g(g)))
                && one.ends_with("a single window cannot show a trend"),
            "{one}"
        );
        verdict[sel[0]] = "not_converged".into();
        let none = single_or_none(t, &sel, &verdict, "phiJ", Observable::P, sel.len());
        assert!(
            none.starts_with(&format!("none of the {} windows of p converged", sel.len())),
            "{none}"
        );
        // Converged fits without the parameter: "gave a finite …".
        let all_ok = vec!["ok".to_string(); t.n_rows()];
        let missing = single_or_none(t, &sel, &all_ok, "no_such_param", Observable::P, 0);
        assert!(missing.contains("gave a finite"), "{missing}");
    }

    #[test]
    fn chosen_window_prefers_the_papers_then_the_smallest_good_one() {
        let input = crate::report::synthetic::campaign();
        let t = &input.tables["fits_plain"];
        let (i, why) = chosen_window(t, Observable::P).expect("a window");
        assert!(
            same(col(t, "gdot_max").expect("g")[i], 5e-6)
                && same(col(t, "x_max").expect("x")[i], 0.4),
            "{why}"
        );
        let mut only_big = t.clone();
        let g: Vec<f64> = col(t, "gdot_max")
            .expect("g")
            .iter()
            .map(|g| g * 10.0)
            .collect();
        only_big.push("gdot_max", crate::report::frame::Column::F64(g));
        let (j, why) = chosen_window(&only_big, Observable::Sigma).expect("a window");
        assert!(why.contains("smallest ok window"), "{why}");
        let n = col(t, "n_points").expect("n");
        let chi = col(t, "chi2_dof").expect("chi");
        let obs = t.strs("observable").expect("obs");
        let v = verdicts(t);
        let least = (0..n.len())
            .filter(|&k| obs[k] == "sigma" && v[k] == "ok" && chi[k] <= 2.0)
            .map(|k| n[k])
            .fold(f64::INFINITY, f64::min);
        assert_eq!(v[j], "ok");
        assert!(chi[j] <= 2.0, "χ²_dof = {}", chi[j]);
        assert!(
            (n[j] - least).abs() < 1e-9,
            "took n = {} not the smallest {least}",
            n[j]
        );
        // With no ok fit at all the figure falls back and says so.
        let mut none_ok = t.clone();
        none_ok.push(
            "verdict",
            crate::report::frame::Column::Str(vec!["implausible".into(); t.n_rows()]),
        );
        let (_, why) = chosen_window(&none_ok, Observable::P).expect("a window");
        assert!(
            why.contains("no fit of p is ok") && why.contains("implausible"),
            "{why}"
        );
    }
}
