//! The budget figure of `jamming forecast`: the predicted error
//! of β and ω/z against the core-hours of the preset and its variants, so a
//! reader sees where the precision of a campaign comes from.
//!
//! The table `forecast_budget` is computed from the campaign and the
//! shipped noise calibration when the report is assembled ([`add_budget`]:
//! Fisher matrices only, well under a second for the laptop preset); the
//! figure is drawn from that table like every other figure.

use crate::analysis::forecast::Exponents;
use crate::analysis::forecast::noise::{self, Run, Validation};
use crate::forecast::calibration::run_of;
use crate::pipeline::config::Config;
use crate::pipeline::pricing::Pricing;
use crate::report::frame::{Frame, fmt_num};
use crate::report::input::ReportInput;
use crate::report::plot::{Axis, Figure, LegendAt, Line, Panel, Pt, Series};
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
    // The preset's own forecast per fit window, for the forecast-versus-fits
    // figure (the windows the campaign's fits took).
    let v = crate::forecast::Variant::default();
    let planned = crate::forecast::planned(config, &v);
    if let Ok(ws) = crate::forecast::windows(config) {
        let opts = crate::forecast::Options {
            draws: 0,
            seed: 0,
            throughput: pricing.rate,
            check_all: false,
            fit_n: crate::forecast::fit_n(config, &planned),
        };
        let f = crate::forecast::forecast(&cal, &v, &planned, &ws, &opts);
        if let Ok(w) = crate::forecast::windows_table(&f) {
            input.add_table(&w, None);
        }
    }
    let t = match input
        .table("averages")
        .and_then(|a| out_of_sample(a, config.trim.fraction))
    {
        Some(s) => t.with_meta("out_of_sample", s),
        None => t,
    };
    input.add_table(&t, None);
}

/// Name of the forecast-versus-fits figure.
pub const VS_FITS: &str = "forecast-vs-fits";

/// The parameters compared in [`vs_fits`]: (column, label).
const COMPARED: [(&str, &str); 2] = [("phiJ", "φ_{J}"), ("beta", "β")];

/// Per fit window of the campaign: the forecast's error (table
/// `forecast_table1`, the preset's own forecast) beside the error the fit
/// of that window reports, with the fit's verdict; (model, observable,
/// predicted, realised, ok) for `param`.
fn window_pairs(input: &ReportInput, param: &str) -> Vec<(String, String, f64, f64, bool)> {
    let Some(fc) = input.table("forecast_table1") else {
        return Vec::new();
    };
    let (Some(model), Some(obs), Some(g), Some(x), Some(pred)) = (
        fc.strs("model"),
        fc.strs("observable"),
        fc.f64s("gdot_max"),
        fc.f64s("x_max"),
        fc.f64s(&format!("{param}_err")),
    ) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for i in 0..model.len() {
        let Some(fits) = input.table(&format!("fits_{}", model[i])) else {
            continue;
        };
        let (Some(fo), Some(fg), Some(fx), Some(err)) = (
            fits.strs("observable"),
            fits.f64s("gdot_max"),
            fits.f64s("x_max"),
            fits.f64s(&format!("{param}_err")),
        ) else {
            continue;
        };
        let verdict = super::windows::verdicts(fits);
        let same = crate::report::style::same;
        if let Some(j) = (0..fo.len()).find(|&j| {
            fo[j] == obs[i] && same(fg[j], g[i]) && same(fx[j], x[i]) && verdict[j] != "repeat"
        }) && pred[i].is_finite()
            && pred[i] > 0.0
            && err[j].is_finite()
            && err[j] > 0.0
        {
            out.push((
                model[i].clone(),
                obs[i].clone(),
                pred[i],
                err[j],
                verdict[j] == "ok",
            ));
        }
    }
    out
}

/// Forecast versus fits: each fit window's reported error of φ_J and β
/// against the error the preset's forecast predicted for that window,
/// when the report has both.
#[must_use]
pub fn vs_fits(input: &ReportInput) -> Option<Figure> {
    input.table("forecast_table1")?;
    let mut panels = Vec::new();
    let mut said = Vec::new();
    for (param, label) in COMPARED {
        let pairs = window_pairs(input, param);
        let mut p = Panel::new(
            &format!("σ({label})"),
            Axis::log(&format!("forecast σ({label})")),
            Axis::log(&format!("fit's σ({label})")),
        );
        if pairs.is_empty() {
            p.empty = Some("no fit window with both a forecast and a fitted error".into());
            panels.push(p);
            continue;
        }
        let mut k = 0;
        for model in ["plain", "corrected"] {
            for obs in ["p", "sigma"] {
                let mut labelled = false;
                for ok in [true, false] {
                    let pts: Vec<Pt> = pairs
                        .iter()
                        .filter(|r| r.0 == model && r.1 == obs && r.4 == ok)
                        .map(|r| Pt {
                            x: r.2,
                            y: r.3,
                            yerr: None,
                        })
                        .collect();
                    let m = style::mark(k);
                    if !pts.is_empty() {
                        let name = format!("{model}, {}", if obs == "p" { "p" } else { "σ" });
                        p.series.push(Series {
                            label: match (ok, labelled) {
                                (true, _) => name,
                                (false, false) => format!("{name} (none ok)"),
                                (false, true) => String::new(),
                            },
                            mark: if ok { m } else { style::hollow(m) },
                            points: pts,
                            connect: false,
                        });
                        labelled = true;
                    }
                }
                k += 1;
            }
        }
        let (lo, hi) = crate::report::plot::extent(pairs.iter().flat_map(|r| [r.2, r.3]));
        for (f, dash, name) in [
            (
                1.0,
                crate::report::plot::Dash::Solid,
                Some("fit = forecast"),
            ),
            (
                WITHIN,
                crate::report::plot::Dash::Dotted,
                Some("×1.5, ÷1.5"),
            ),
            (1.0 / WITHIN, crate::report::plot::Dash::Dotted, None),
        ] {
            p.lines.push(Line {
                label: name.map(str::to_string),
                color: plotters::style::RGBColor(90, 90, 90),
                dash,
                points: vec![(lo, lo * f), (hi, hi * f)],
            });
        }
        if p.series.iter().any(|s| !s.mark.filled) {
            p.keys.push((
                "hollow: fit not ok".into(),
                style::hollow(style::Mark {
                    color: plotters::style::RGBColor(130, 130, 130),
                    shape: style::Shape::Circle,
                    filled: true,
                }),
            ));
        }
        // One key for both panels (the markers mean the same in each).
        if panels.is_empty() {
            p.legend = LegendAt::UpperLeft;
        }
        let ok: Vec<f64> = pairs.iter().filter(|r| r.4).map(|r| r.3 / r.2).collect();
        let within = ok.iter().filter(|r| r.ln().abs() <= WITHIN.ln()).count();
        let median = crate::analysis::stats::median(ok.iter().copied());
        said.push(if ok.is_empty() {
            format!("{label}: no ok window")
        } else {
            format!(
                "{label}: {within} of {} ok windows within ×1.5, median fit/forecast {}",
                ok.len(),
                fmt_num((median * 100.0).round() / 100.0)
            )
        });
        panels.push(p);
    }
    let caption = format!(
        "Forecast versus fits, per fit window of this campaign: the one-σ error of φ_{{J}} (left) and β (right) \
         that each plain and corrected fit reports (scaled by √χ²_{{dof}} where it exceeds 1), against the error \
         the preset's forecast predicted for that window before running (Fisher matrix at the paper's Table I \
         exponents, point errors from the shipped noise calibration; table forecast_table1). Solid: fit = \
         forecast; dotted: ×1.5 and ÷1.5. Filled: fits with verdict ok; hollow: not ok (converged, shown); \
         windows that did not converge or repeat an earlier window are not drawn. {}. A fit whose error \
         exceeds the forecast by more than its χ² scaling misses the model the forecast assumes.",
        said.join("; ")
    );
    Some(Figure {
        name: VS_FITS.into(),
        caption,
        columns: 2,
        panels,
    })
}

/// The factor the point-error checks count within.
const WITHIN: f64 = 1.5;

/// A campaign's averages as the noise model's runs, as the calibration
/// reads a stored averages table: the blocking errors and the seeds'
/// summed kept strain where the table has them, else the stated errors of
/// one run. `None` without the columns.
fn runs_of(a: &Frame, trim: f64) -> Option<Vec<Run>> {
    let rows = a.averages().ok()?;
    let strain = a.f64s("strain")?;
    let blocking = match (
        a.f64s("p_blocking_err"),
        a.f64s("sigma_blocking_err"),
        a.f64s("n_seeds"),
    ) {
        (Some(p), Some(s), Some(n)) => Some((p, s, n)),
        _ => None,
    };
    let flag = |c: &str| a.bools(c);
    let (steady, plateau) = (flag("steady"), flag("plateau"));
    let ok = |f: &Option<Vec<bool>>, i: usize| f.as_ref().is_none_or(|v| v[i]);
    Some(
        rows.iter()
            .enumerate()
            .map(|(i, r)| {
                run_of(
                    r.avg,
                    strain[i],
                    blocking.as_ref().map(|(bp, bs, ns)| [bp[i], bs[i], ns[i]]),
                    trim,
                    [ok(&plateau, i), ok(&steady, i)],
                )
            })
            .collect(),
    )
}

/// "p 9 of 10, σ 8 of 10" within [`WITHIN`].
fn fractions(v: &[Validation; 2]) -> String {
    format!(
        "p {} of {}, σ {} of {}",
        v[0].within, v[0].compared, v[1].within, v[1].compared
    )
}

/// The point errors' out-of-sample check on the campaign's own runs: the
/// noise model calibrated without the runs at every N but the main one
/// (a check of its 1/√N) and without the paper's fit band of φ, each
/// predicting the runs it left out, beside a calibration on every run
/// predicting the same runs (in sample). `None` when the table cannot
/// give runs or a calibration fails (too few runs).
fn out_of_sample(a: &Frame, trim: f64) -> Option<String> {
    let runs = runs_of(a, trim)?;
    let main = a.main_n()?;
    let e = Exponents::paper();
    let check = |held: &dyn Fn(&Run) -> bool, what: String| -> Option<String> {
        let h = noise::held_out(&runs, &e, noise::DEFAULT_DEGREE, WITHIN, held).ok()?;
        (h.held > 0).then(|| {
            format!(
                "calibrated without {what} ({} runs) and predicting them, {} (in sample, calibrated with them: {})",
                h.held,
                fractions(&h.out_of_sample),
                fractions(&h.in_sample)
            )
        })
    };
    let mut others: Vec<u64> = runs
        .iter()
        .map(|r| r.average.n)
        .filter(|&n| n != main)
        .collect();
    others.sort_unstable();
    others.dedup();
    let (lo, hi) = super::FIT_PHI;
    let band = |r: &Run| r.average.phi >= lo - 1e-9 && r.average.phi <= hi + 1e-9;
    let parts: Vec<String> = [
        (!others.is_empty())
            .then(|| {
                let ns = others.iter().map(u64::to_string).collect::<Vec<_>>();
                check(
                    &|r: &Run| r.average.n != main,
                    format!("N = {}", ns.join(", ")),
                )
            })
            .flatten(),
        check(&band, format!("the band {lo} ≤ φ ≤ {hi}")),
    ]
    .into_iter()
    .flatten()
    .collect();
    (!parts.is_empty()).then(|| parts.join("; "))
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
         (right) by Table I's rule (the grid's corrected fits of p and σ pooled, every window taken as stable, the \
         standard error of their weighted mean from the points they share; not the grid's best window; statistical \
         only: a systematic error comes from the data's departure from the scaling form, which no forecast knows), from the Fisher matrix at the paper's Table I \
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
         forecast). Point errors, predicted/measured within ×1.5: {} (the shipped calibration's own check, \
         in sample: it was made from this campaign); {}. Point errors scale as 1/√N: assumed in the forecast \
         (the N check above tests it); the calibration spans N = {n_range}{}.",
        meta("misfit"),
        meta("validation"),
        t.meta.get("out_of_sample").map_or_else(
            || "not checked out of sample here (no averages with strains)".to_string(),
            |s| format!("out of sample on this campaign's runs, {s}")
        ),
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

    /// Averages whose errors follow one law exactly, rel² ∝ τ(φ, γ̇)/(N·strain):
    /// 16 φ × 5 rates at N = 512 and N = 128, 1024 at φ = 0.8433.
    fn lawful_averages(odd_n: f64) -> Frame {
        use crate::report::frame::Column;
        let e = Exponents::paper();
        let mut cols: [Vec<f64>; 6] = Default::default();
        let mut ns = Vec::new();
        let mut push = |phi: f64, gdot: f64, n: u64| {
            let x = e.x(phi, gdot);
            let ln_tau = -3.0 - 0.45 * gdot.ln() - 4.0 * x - 2.0 * x * x;
            #[allow(clippy::cast_precision_loss)]
            let mut rel = (0.5 * (ln_tau - (n as f64).ln() - 4f64.ln())).exp();
            if n != 512 {
                rel *= odd_n;
            }
            for (c, v) in cols.iter_mut().zip([phi, gdot, 1.0, rel, 2.0, 2.0 * rel]) {
                c.push(v);
            }
            ns.push(n);
        };
        for i in 0..16 {
            for g in [1e-3, 4e-4, 1e-4, 4e-5, 1e-5] {
                push(0.80 + 0.004 * f64::from(i), g, 512);
            }
        }
        for n in [128, 1024] {
            for g in [1e-3, 4e-4, 1e-4, 4e-5, 1e-5] {
                push(0.8433, g, n);
            }
        }
        let rows = ns.len();
        let mut f = Frame::new();
        for (name, c) in ["phi", "gdot", "p", "p_err", "sigma", "sigma_err"]
            .iter()
            .zip(cols)
        {
            f.push(name, Column::F64(c));
        }
        // strain 5 with the 20 % trim: 4 kept, as the law above assumes.
        f.with("N", Column::U64(ns))
            .with("strain", Column::F64(vec![5.0; rows]))
    }

    /// The point errors are checked out of sample on the campaign's own
    /// runs and the caption says so: with errors that scale as 1/√N the
    /// runs at N = 128, 1024 are predicted (10 of 10 each) by a calibration
    /// on N = 512 alone; made 2× larger than the law (the deliberately
    /// wrong input), none is.
    #[test]
    fn point_errors_are_checked_out_of_sample() {
        let s = out_of_sample(&lawful_averages(1.0), 0.2).expect("a check");
        assert!(
            s.starts_with("calibrated without N = 128, 1024 (10 runs) and predicting them, p 10 of 10, σ 10 of 10"),
            "{s}"
        );
        assert!(s.contains("without the band 0.838 ≤ φ ≤ 0.846"), "{s}");
        let odd = out_of_sample(&lawful_averages(2.0), 0.2).expect("a check");
        assert!(
            odd.contains("predicting them, p 0 of 10, σ 0 of 10"),
            "{odd}"
        );
    }

    /// Each fit window is drawn at (its forecast error, its fit's error),
    /// matched by model, observable, γ̇_max and x_max; a window the fits
    /// do not have is not drawn, a fit that is not ok is hollow, and the
    /// caption counts the ok windows within ×1.5.
    #[test]
    fn forecast_versus_fits_pairs_each_window_with_its_fit() {
        use crate::report::frame::Column;
        let s = |v: &[&str]| Column::Str(v.iter().map(|x| (*x).to_string()).collect());
        let f = |v: &[f64]| Column::F64(v.to_vec());
        let mut input = ReportInput::default();
        input.tables.insert(
            "forecast_table1".into(),
            Frame::new()
                .with("model", s(&["plain", "plain", "plain"]))
                .with("observable", s(&["p", "p", "sigma"]))
                .with("gdot_max", f(&[1e-3, 1e-4, 1e-3]))
                .with("x_max", f(&[0.3, 0.3, 0.3]))
                .with("phiJ_err", f(&[1e-4, 2e-4, 1e-4]))
                .with("beta_err", f(&[0.1, 0.2, 0.1])),
        );
        input.tables.insert(
            "fits_plain".into(),
            Frame::new()
                .with("observable", s(&["p", "p"]))
                .with("gdot_max", f(&[1e-3, 1e-4]))
                .with("x_max", f(&[0.3, 0.3]))
                .with("phiJ_err", f(&[1.2e-4, 8e-4]))
                .with("beta_err", f(&[0.12, 0.9]))
                .with("verdict", s(&["ok", "poor_fit"])),
        );
        let pairs = window_pairs(&input, "phiJ");
        assert_eq!(pairs.len(), 2, "σ's window has no fit: {pairs:?}");
        assert!((pairs[0].2 - 1e-4).abs() < 1e-18 && (pairs[0].3 - 1.2e-4).abs() < 1e-18);
        assert!(pairs[0].4 && !pairs[1].4);
        let fig = vs_fits(&input).expect("a figure");
        assert_eq!(fig.panels.len(), 2);
        let p = &fig.panels[0];
        assert_eq!(p.series.len(), 2);
        assert!(p.series[0].mark.filled && !p.series[1].mark.filled);
        // 1.2 is within ×1.5; the poor fit's 4× is not counted (not ok).
        assert!(
            fig.caption
                .contains("φ_{J}: 1 of 1 ok windows within ×1.5, median fit/forecast 1.2"),
            "{}",
            fig.caption
        );
        assert!(
            vs_fits(&ReportInput::default()).is_none(),
            "no forecast: no figure"
        );
    }

    /// The caption's N variants are the drawn ones, as factors of the
    /// campaign's main N (the fits' N, not the largest chain's: with a
    /// finite-size chain at twice the main N, "÷4, ÷16, ×4" read ÷8, ÷32,
    /// ×2 of it). The laptop preset with one larger finite-size N added, so
    /// that the largest chain is not the main N.
    #[test]
    fn the_caption_names_the_n_variants_drawn_as_factors_of_the_main_n() {
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        let path = root.join("pipeline.toml");
        let text = std::fs::read_to_string(&path).expect("pipeline.toml");
        let sizes = "n = [128, 256, 512, 1024, 2048]\nphi = [0.8433]";
        assert!(text.contains(sizes), "the laptop's finite-size group moved");
        let text = text.replace(
            sizes,
            "n = [128, 256, 512, 1024, 2048, 4096]\nphi = [0.8433]",
        );
        let config = Config::from_str(&text, &path, Some("laptop")).expect("laptop preset");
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
        // Without averages there is nothing to check out of sample: said.
        assert!(
            fig.caption.contains("not checked out of sample"),
            "{}",
            fig.caption
        );
    }
}
