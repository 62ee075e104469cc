//! What this run is, in a few lines: the banner at the top of `index.html`
//! and `report.md`, and what `jamming run` prints at its end. The campaign,
//! every way it departs from the paper, and one verdict per analysis, read
//! from the stage tables' status columns (absent columns: said so, not
//! guessed).

use std::collections::BTreeMap;

use super::frame::{Frame, fmt_num};
use super::input::ReportInput;
use super::plot::sci;
use super::style::same;
use crate::analysis::paper;

/// The paper's campaign (Sec. "Model and simulation method", "Results").
pub const PAPER_N: u64 = 262_144;
pub const PAPER_GDOT: (f64, f64) = (2e-8, 1e-4);
pub const PAPER_PHI_WINDOW: (f64, f64) = (0.838, 0.846);
/// The paper's chosen window (Fig. p-s-scaled).
pub const PAPER_WINDOW: (f64, f64) = (5e-6, 0.4);
/// Upper end of the inertial numbers of the paper's hard-core fits.
pub const PAPER_I_MAX: f64 = 1e-2;

/// One analysis' verdict, one line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Verdict {
    pub analysis: String,
    pub text: String,
}

fn distinct(v: &[f64], desc: bool) -> Vec<f64> {
    let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(|a, b| if desc { b.total_cmp(a) } else { a.total_cmp(b) });
    v.dedup_by(|a, b| same(*a, *b));
    v
}

fn list(v: &[f64], f: impl Fn(f64) -> String) -> String {
    v.iter().map(|&x| f(x)).collect::<Vec<_>>().join(", ")
}

/// The campaign in one or two lines: N, γ̇ range, strain, core-hours.
#[must_use]
pub fn campaign(input: &ReportInput) -> Vec<String> {
    let mut out = Vec::new();
    let preset = input
        .campaign
        .iter()
        .find(|(k, _)| k == "preset")
        .map_or("(none)", |(_, v)| v.as_str());
    let Some(a) = input.table("averages") else {
        out.push(format!("preset `{preset}`: no averages in the store yet."));
        return out;
    };
    let ns = distinct(&a.f64s("N").unwrap_or_default(), false);
    #[allow(clippy::cast_precision_loss)]
    let main = a.main_n().map(|n| n as f64);
    let g = distinct(&a.f64s("gdot").unwrap_or_default(), true);
    let phis = distinct(&a.f64s("phi").unwrap_or_default(), false);
    let mut line = format!("preset `{preset}`: {} state points", a.n_rows());
    if let Some(m) = main {
        let others: Vec<f64> = ns.iter().copied().filter(|n| !same(*n, m)).collect();
        line.push_str(&format!(", N = {}", fmt_num(m)));
        if !others.is_empty() {
            line.push_str(&format!(
                " (also N = {} for finite size)",
                list(&others, fmt_num)
            ));
        }
    }
    if let (Some(lo), Some(hi)) = (g.last(), g.first()) {
        line.push_str(&format!(
            ", {} ≤ γ̇ ≤ {} ({} rates)",
            sci(*lo),
            sci(*hi),
            g.len()
        ));
    }
    if let (Some(lo), Some(hi)) = (phis.first(), phis.last()) {
        line.push_str(&format!(", {} ≤ φ ≤ {}", fmt_num(*lo), fmt_num(*hi)));
    }
    if let Some(st) = a.f64s("strain") {
        let total: f64 = st.iter().filter(|s| s.is_finite()).sum();
        let d = distinct(&st, false);
        if let (Some(lo), Some(hi)) = (d.first(), d.last()) {
            line.push_str(&format!(
                ", strain per run {}–{} (total {})",
                fmt_num(*lo),
                fmt_num(*hi),
                fmt_num(total.round())
            ));
        }
    }
    out.push(line + ".");
    let sims: f64 = {
        // One record per simulate run; wall time × threads is its core time.
        let mut seen: BTreeMap<&str, f64> = BTreeMap::new();
        for r in input.provenance.iter().filter(|r| r.stage == "simulate") {
            #[allow(clippy::cast_precision_loss)]
            let core_s = r.wall_s * r.threads.max(1) as f64;
            seen.insert(r.key.as_str(), core_s);
        }
        seen.values().sum()
    };
    if sims > 0.0 {
        out.push(format!(
            "Simulation cost: {} core-hours (wall time × threads of the stored runs).",
            fmt_num((sims / 3600.0 * 1000.0).round() / 1000.0)
        ));
    } else if input.campaign.iter().any(|(k, _)| k == "averages source") {
        out.push("Averages imported from CSV: no simulation cost recorded here.".into());
    }
    out
}

fn setting(input: &ReportInput, keys: &[&str]) -> Option<String> {
    keys.iter().find_map(|k| input.settings.get(*k).cloned())
}

/// Every way this run departs from the paper's.
#[must_use]
pub fn departures(input: &ReportInput) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(a) = input.table("averages") {
        if let Some(m) = a.main_n()
            && m != PAPER_N
        {
            out.push(format!(
                "N = {m} (paper: {PAPER_N}); finite-size effects are not excluded (Fig. finitesize)."
            ));
        }
        let g = distinct(&a.f64s("gdot").unwrap_or_default(), true);
        if let (Some(lo), Some(hi)) = (g.last(), g.first())
            && (!same(*lo, PAPER_GDOT.0) || !same(*hi, PAPER_GDOT.1))
        {
            out.push(format!(
                "γ̇ from {} to {} (paper: {} to {}).",
                sci(*lo),
                sci(*hi),
                sci(PAPER_GDOT.0),
                sci(PAPER_GDOT.1)
            ));
        }
    }
    let window = match (
        setting(input, &["fits_plain.phi_min", "fits.phi_min"]),
        setting(input, &["fits_plain.phi_max", "fits.phi_max"]),
    ) {
        (Some(lo), Some(hi)) => Some(format!("{lo}–{hi}")),
        _ => None,
    };
    let paper_window = format!("{}–{}", PAPER_PHI_WINDOW.0, PAPER_PHI_WINDOW.1);
    match window {
        Some(w) if w != paper_window => {
            out.push(format!("Fit φ window {w} (paper: {paper_window})."));
        }
        Some(_) => {}
        None => out.push(format!(
            "Fit φ window not recorded in the report's settings (paper: {paper_window})."
        )),
    }
    if let Some(t) = input.table("fits_plain") {
        let g = distinct(&t.f64s("gdot_max").unwrap_or_default(), true);
        let x = distinct(&t.f64s("x_max").unwrap_or_default(), false);
        let has_paper = g.iter().any(|v| same(*v, PAPER_WINDOW.0))
            && x.iter().any(|v| same(*v, PAPER_WINDOW.1));
        if !g.is_empty() && !has_paper {
            out.push(format!(
                "γ̇_{{max}} grid {}, x_{{max}} grid {}: the paper's window (γ̇_{{max}} = {}, x_{{max}} = {}) is not among them.",
                list(&g, sci),
                list(&x, fmt_num),
                sci(PAPER_WINDOW.0),
                fmt_num(PAPER_WINDOW.1)
            ));
        }
    }
    if let Some(i) = setting(input, &["hardcore.i_max"])
        && i.parse::<f64>().is_ok_and(|v| !same(v, PAPER_I_MAX))
    {
        out.push(format!(
            "Hard-core points up to I_{{max}} = {i} (paper: I ≤ {}).",
            sci(PAPER_I_MAX)
        ));
    }
    if let Some(line) = hardcore_gap(input) {
        out.push(line);
    }
    if input.campaign.iter().any(|(k, _)| k == "averages source") {
        out.push("The averages are imported, not simulated by this program.".into());
    }
    if let Some(a) = input.table("averages") {
        out.extend(averages_departures(a));
    }
    out.extend(input.declared_departures.iter().cloned());
    out
}

/// The paper's strains per run at γ̇ ≥ 10⁻⁵ (its protocol: ~10–30).
const PAPER_STRAIN: (f64, f64) = (10.0, 30.0);

/// Departures read off the averages themselves: seeds and how single-seed
/// errors were obtained, strains against the paper's, and the points the
/// exclusion rule leaves out.
fn averages_departures(a: &Frame) -> Vec<String> {
    let mut out = Vec::new();
    let n = a.n_rows();
    if n == 0 {
        return out;
    }
    if let Some(seeds) = a.f64s("n_seeds") {
        let one = seeds.iter().filter(|&&s| s < 2.0).count();
        let src = a.strs("err_source").unwrap_or_default();
        let how = src
            .iter()
            .find(|s| s.starts_with("blocking x r"))
            .map_or_else(
                || "their errors are blocking errors alone".to_owned(),
                |s| format!("their errors are {s}, the ratio measured at the multi-seed points"),
            );
        if one > 0 {
            out.push(format!(
                "{one} of {n} state points have one seed (the paper averages many runs): {how}."
            ));
        }
    } else {
        out.push(
            "One seed per state point: errors are blocking errors alone (no seed scatter measured)."
                .into(),
        );
    }
    if let (Some(g), Some(st)) = (a.f64s("gdot"), a.f64s("strain")) {
        let s: Vec<f64> = g
            .iter()
            .zip(&st)
            .filter(|(g, _)| **g >= 1e-5)
            .map(|(_, s)| *s)
            .collect();
        if let (Some(lo), Some(hi)) = (
            s.iter().copied().reduce(f64::min),
            s.iter().copied().reduce(f64::max),
        ) && lo < PAPER_STRAIN.0
        {
            out.push(format!(
                "Strain per run {}–{} at γ̇ ≥ 10⁻⁵ (paper: ~{}–{}).",
                fmt_num(lo),
                fmt_num(hi),
                PAPER_STRAIN.0,
                PAPER_STRAIN.1
            ));
        }
    }
    use crate::analysis::average::{Exclusion, exclusion};
    let (steady, plateau) = (a.bools("steady"), a.bools("plateau"));
    // Each point's exclusion under the one rule, once.
    let excluded: Vec<Option<Exclusion>> = (0..n)
        .map(|i| {
            exclusion(
                steady.as_ref().map(|v| v[i]),
                plateau.as_ref().map(|v| v[i]),
            )
        })
        .collect();
    let count = |e: Exclusion| excluded.iter().filter(|x| **x == Some(e)).count();
    let (unsteady, no_plateau) = (count(Exclusion::Unsteady), count(Exclusion::NoPlateau));
    if unsteady + no_plateau > 0 {
        out.push(format!(
            "{} of {n} state points are excluded from every analysis and drawn hollow: {unsteady} not steady (drift test), \
             {no_plateau} without a blocking plateau (errors are lower bounds).",
            unsteady + no_plateau
        ));
    }
    if let Some(g) = a.f64s("gdot")
        && let Some(lo) = g.iter().copied().reduce(f64::min)
    {
        let usable = (0..n)
            .filter(|&i| same(g[i], lo) && excluded[i].is_none())
            .count();
        out.push(format!(
            "At the lowest rate, γ̇ = {}, {usable} usable state point{}.",
            sci(lo),
            if usable == 1 { "" } else { "s" }
        ));
    }
    out.push(
        "Δt = 0.1 τ_e (the paper's); its bias at the campaign's own state points is measured in \
         reports/validation/controls, where that exists."
            .into(),
    );
    out
}

/// How far the hard-core I(φ) fit extrapolates to its φ_J, when further
/// than the paper's. The law holds below φ_J, so φ_J always lies above the
/// fitted points; what the campaign decides is the gap, over which φ_J and
/// a rest on the law alone (the paper's: 0.0006).
fn hardcore_gap(input: &ReportInput) -> Option<String> {
    let t = input.table("hardcore")?;
    let i = t
        .strs("quantity")?
        .iter()
        .position(|q| q.eq_ignore_ascii_case("I"))?;
    let ok = t.strs("status").and_then(|s| s.get(i).cloned());
    if ok.as_deref().is_some_and(|s| s != "ok") {
        return None;
    }
    let get = |c: &str| {
        t.f64s(c)
            .and_then(|v| v.get(i).copied())
            .filter(|v| v.is_finite())
    };
    let (pj, top) = (get("phiJ")?, get("phi_max")?);
    let paper_gap = paper::HARDCORE_I_PHIJ - paper::HARDCORE_PHI_MAX;
    (pj - top > paper_gap).then(|| {
        format!(
            "Hard-core points reach φ = {}, {:.4} below this run's hard-core φ_{{J}} = {:.5} (paper: up to φ = {}, {:.4} below its φ_{{J}} = {}): φ_{{J}} and a extrapolate the law over that gap.",
            fmt_num(top),
            pj - top,
            pj,
            paper::HARDCORE_PHI_MAX,
            paper_gap,
            paper::HARDCORE_I_PHIJ
        )
    })
}

/// Counts of a fits table's `verdict` column (or `converged` when absent).
fn fit_counts(t: &Frame) -> (usize, BTreeMap<String, usize>, bool) {
    let (v, has) = match t.strs("verdict") {
        Some(v) => (v, true),
        None => (
            t.bools("converged")
                .unwrap_or_else(|| vec![true; t.n_rows()])
                .into_iter()
                .map(|c| if c { "ok" } else { "not_converged" }.to_string())
                .collect(),
            false,
        ),
    };
    // A window that repeats an earlier window's point set is one fit,
    // counted once (its own entry says so).
    let repeats = t.strs("same_points_as");
    // A window that could not be fitted for want of points is not a fit
    // that failed to converge: small data say so in their own words.
    let status = t.strs("status");
    let mut m: BTreeMap<String, usize> = BTreeMap::new();
    let mut n = 0;
    for (i, x) in v.iter().enumerate() {
        if repeats.as_ref().is_some_and(|r| !r[i].is_empty()) {
            *m.entry("repeat an earlier window's points".into())
                .or_default() += 1;
            continue;
        }
        n += 1;
        let too_few = x != "ok"
            && status
                .as_ref()
                .is_some_and(|st| st[i].contains("too few points"));
        let word = if too_few {
            TOO_FEW.to_string()
        } else {
            x.replace('_', " ")
        };
        *m.entry(word).or_default() += 1;
    }
    (n, m, has)
}

/// How [`fit_counts`] names the windows with too few points to fit.
const TOO_FEW: &str = "with too few points";

fn fits_line(t: &Frame) -> String {
    let (n, m, has) = fit_counts(t);
    if n == 0 {
        return t.reason().unwrap_or_else(|| "no windows".into());
    }
    let ok = m.get("ok").copied().unwrap_or(0);
    if m.get(TOO_FEW) == Some(&n) {
        return format!(
            "too few points: each of the {n} windows holds no more points than the fit has parameters"
        );
    }
    let rest: Vec<String> = m
        .iter()
        .filter(|(k, _)| k.as_str() != "ok")
        .map(|(k, c)| format!("{c} {k}"))
        .collect();
    let head = if ok == 0 {
        "no window gives a result".to_string()
    } else {
        format!("{ok} of {n} distinct windows ok")
    };
    let mut s = if rest.is_empty() {
        head
    } else {
        format!("{head} ({})", rest.join(", "))
    };
    if !has {
        s.push_str("; no `verdict` column: only convergence is known");
    }
    s
}

/// How the fit quality moves as the window shrinks: the median χ²_dof over
/// x_max of the converged, distinct windows at each γ̇_max (largest first),
/// whether it rises as γ̇_max falls (every step up, the last above the
/// first: the opposite of the paper, whose χ²_dof falls toward 1), and the
/// χ² p-values of the smallest γ̇_max's windows, the significance of the
/// misfit where the scaling form should hold best. `None` with fewer than
/// two γ̇_max.
fn chi2_trend(t: &Frame) -> Option<String> {
    let (g, chi) = (t.f64s("gdot_max")?, t.f64s("chi2_dof")?);
    let pv = t.f64s("p_value");
    let v = t
        .strs("verdict")
        .unwrap_or_else(|| vec!["ok".into(); g.len()]);
    let rep = t.strs("same_points_as");
    let keep = |i: usize| {
        chi[i].is_finite()
            && v[i] != "not_converged"
            && rep.as_ref().is_none_or(|r| r[i].is_empty())
    };
    let mut gs = distinct(&g, true);
    gs.retain(|&x| (0..g.len()).any(|i| keep(i) && same(g[i], x)));
    if gs.len() < 2 {
        return None;
    }
    let med = |x: f64| {
        let mut c: Vec<f64> = (0..g.len())
            .filter(|&i| keep(i) && same(g[i], x))
            .map(|i| chi[i])
            .collect();
        c.sort_by(f64::total_cmp);
        let m = c.len();
        if m % 2 == 1 {
            c[m / 2]
        } else {
            0.5 * (c[m / 2 - 1] + c[m / 2])
        }
    };
    let meds: Vec<f64> = gs.iter().map(|&x| med(x)).collect();
    let rising = meds.windows(2).all(|w| w[1] >= w[0]) && meds[meds.len() - 1] > meds[0];
    let falling = meds.windows(2).all(|w| w[1] <= w[0]) && meds[meds.len() - 1] < meds[0];
    let last = gs[gs.len() - 1];
    let ps: Vec<f64> = pv
        .map(|pv| {
            (0..g.len())
                .filter(|&i| keep(i) && same(g[i], last) && pv[i].is_finite())
                .map(|i| pv[i])
                .collect()
        })
        .unwrap_or_default();
    let (plo, phi) = ps
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
            (l.min(x), h.max(x))
        });
    let sig = if ps.is_empty() {
        String::new()
    } else {
        format!(
            "; at γ̇_{{max}} = {} the χ² p-values are {}",
            sci(last),
            if same(plo, phi) {
                format!("{plo:.1e}")
            } else {
                format!("{plo:.1e}–{phi:.1e}")
            }
        )
    };
    Some(format!(
        "median χ²_{{dof}} over x_{{max}} at γ̇_{{max}} = {}: {}, {}{sig}",
        list(&gs, sci),
        meds.iter()
            .map(|m| format!("{m:.2}"))
            .collect::<Vec<_>>()
            .join(", "),
        if rising {
            "rising as γ̇_{max} falls, the opposite of the paper (its χ²_{dof} falls toward 1): the scaling form fits the lowest rates worst"
        } else if falling {
            "falling as γ̇_{max} falls, as in the paper"
        } else {
            "not monotonic in γ̇_{max}"
        }
    ))
}

/// One line per analysis.
#[must_use]
pub fn verdicts(input: &ReportInput) -> Vec<Verdict> {
    let mut out = Vec::new();
    let mut push = |a: &str, t: String| {
        out.push(Verdict {
            analysis: a.into(),
            text: t,
        });
    };
    match input.table("table1") {
        Some(t) if t.n_rows() > 0 => {
            let src = t.strs("source").unwrap_or_default();
            let st = t.strs("status").unwrap_or_default();
            let why = t.strs("reason").unwrap_or_default();
            let row = (0..t.n_rows()).find(|&i| {
                src.get(i).is_some_and(|s| {
                    let s = s.to_lowercase();
                    s.contains("this run") && (s.contains("corrected") || !s.contains('('))
                })
            });
            let text = match row {
                Some(i) => {
                    let s = st.get(i).cloned().unwrap_or_else(|| "no status".into());
                    let (s, mut r) = match why.get(i).filter(|r| !r.is_empty()) {
                        Some(r) => (s, r.clone()),
                        None => match s.split_once(':') {
                            Some((a, b)) => (a.trim().to_string(), b.trim().to_string()),
                            None => (s, String::new()),
                        },
                    };
                    // Small data: no corrected-fit window had enough
                    // points to be fitted at all, which says more than
                    // "none converged".
                    if s != "ok"
                        && let Some(c) = input.table("fits_corrected")
                        && let (n, m, _) = fit_counts(c)
                        && n > 0
                        && m.get(TOO_FEW) == Some(&n)
                    {
                        r = format!(
                            "too few points: each of the {n} corrected-fit windows holds no more points than the fit has parameters"
                        );
                    }
                    if r.is_empty() {
                        s
                    } else {
                        format!("{s} — {r}")
                    }
                }
                None => "no row of this run's scaling fit".into(),
            };
            push("Table I", text);
        }
        Some(t) => push("Table I", t.reason().unwrap_or_else(|| "no rows".into())),
        None => push("Table I", "not computed".into()),
    }
    for (name, table) in [
        ("plain fits", "fits_plain"),
        ("corrected fits", "fits_corrected"),
        ("log corrections", "logcorr"),
    ] {
        if let Some(t) = input.table(table) {
            push(name, fits_line(t));
            if table != "logcorr"
                && let Some(trend) = chi2_trend(t)
            {
                push(&format!("{name}: χ² vs window"), trend);
            }
        }
    }
    if let Some(t) = input.table("stability") {
        let v = t.strs("verdict").unwrap_or_default();
        let mut m: BTreeMap<&str, usize> = BTreeMap::new();
        for x in &v {
            *m.entry(x.as_str()).or_default() += 1;
        }
        let stable = m.get("stable").copied().unwrap_or(0);
        let txt = if v.is_empty() {
            t.reason().unwrap_or_else(|| "nothing audited".into())
        } else if stable == 0 {
            format!(
                "no parameter stable as the window shrinks ({})",
                m.iter()
                    .map(|(k, c)| format!("{c} {k}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        } else {
            m.iter()
                .map(|(k, c)| format!("{c} {k}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        push("stability", txt);
    }
    if input.table("hardcore").is_some() || input.table("hardcore_points").is_some() {
        push("hard-core", hardcore_line(input));
    }
    if let Some(t) = input.table("mu_at_phiJ") {
        let st = t.strs("status").and_then(|v| v.first().cloned());
        let w = t.f64s("omega_z").and_then(|v| v.first().copied());
        let we = t.f64s("omega_z_err").and_then(|v| v.first().copied());
        let txt = match (st.as_deref(), w) {
            (Some(s), _) if s != "ok" => format!(
                "{s}{}",
                t.reason().map_or(String::new(), |r| format!(" — {r}"))
            ),
            (_, Some(w)) if w.is_finite() => format!(
                "ω/z = {} (paper: 0.41 ± 0.01)",
                super::figures::plus_minus(w, we.unwrap_or(f64::NAN))
            ),
            _ => t.reason().unwrap_or_else(|| "no fit".into()),
        };
        push("μ(γ̇) at φ_{J}", txt);
    }
    if let Some(t) = input.table("finite_size")
        && let (Some(ns), Some(pl)) = (t.f64s("N"), t.bools("has_plateau"))
    {
        // The test behind each word: the stage's reason for p (the
        // observable the paper's Fig. finitesize reads), and how many
        // rates a plateau rests on.
        let obs = t.strs("observable");
        let why = t.strs("reason").unwrap_or_default();
        let npl = t.f64s("n_plateau");
        let rows: Vec<usize> = (0..ns.len())
            .filter(|&i| obs.as_ref().is_none_or(|o| o[i] == "p"))
            .collect();
        let mut with: Vec<String> = Vec::new();
        let mut without: Vec<f64> = Vec::new();
        for &i in &rows {
            if pl[i] {
                let k = npl.as_ref().map_or(f64::NAN, |v| v[i]);
                with.push(format!(
                    "N = {} ({}{})",
                    fmt_num(ns[i]),
                    why.get(i).cloned().unwrap_or_default(),
                    if k.is_finite() && k <= 2.0 {
                        "; two rates only, the least the test accepts"
                    } else {
                        ""
                    }
                ));
            } else {
                without.push(ns[i]);
            }
        }
        let without = distinct(&without, false);
        let txt = if rows.is_empty() {
            t.reason()
                .unwrap_or_else(|| "no N compared (the campaign has one N)".into())
        } else {
            format!(
                "low-γ̇ plateau (L ~ ξ; test: the lowest γ̇ of p agree within 2σ) for {}{}",
                if with.is_empty() {
                    "no N".into()
                } else {
                    with.join(", ")
                },
                if without.is_empty() {
                    String::new()
                } else {
                    format!("; none for N = {}", list(&without, fmt_num))
                }
            )
        };
        push("finite size", txt);
    }
    out
}

fn hardcore_line(input: &ReportInput) -> String {
    if let Some(t) = input.table("hardcore") {
        if let Some(v) = t
            .meta
            .get("verdict")
            .cloned()
            .filter(|v| !v.is_empty())
            .or_else(|| {
                t.strs("verdict")?
                    .into_iter()
                    .find(|v| !v.is_empty() && v != "ok")
            })
        {
            return v;
        }
        if let Some(q) = t.strs("quantity")
            && let Some(i) = q.iter().position(|q| q.eq_ignore_ascii_case("I"))
        {
            let st = t
                .strs("status")
                .and_then(|v| v.get(i).cloned())
                .unwrap_or_else(|| "ok".into());
            // Not fitted: the stage's own reason, which counts the usable
            // points as Table I does.
            if st != "ok"
                && let Some(r) = t
                    .strs("reason")
                    .and_then(|v| v.get(i).cloned())
                    .filter(|r| !r.is_empty())
            {
                let n = t
                    .f64s("n_points")
                    .and_then(|v| v.get(i).copied())
                    .filter(|n| *n > 0.0);
                return match n {
                    Some(n) => format!("{st} from {} points: {r}", fmt_num(n)),
                    None => format!("{st}: {r}"),
                };
            }
            let get = |c: &str| t.f64s(c).and_then(|v| v.get(i).copied());
            let plus_minus = |c: &str| match (get(c), get(&format!("{c}_err"))) {
                (Some(v), Some(e)) => super::figures::plus_minus(v, e),
                (Some(v), None) => fmt_num(v),
                _ => "—".into(),
            };
            let n =
                get("n_points").map_or(String::new(), |n| format!(" from {} points", fmt_num(n)));
            return format!(
                "{st}: φ_{{J}} = {}, a = {}{n} (paper: φ_{{J}} = {}, a = {})",
                plus_minus("phiJ"),
                plus_minus("exponent"),
                paper::HARDCORE_I_PHIJ,
                paper::HARDCORE_I_A.printed
            );
        }
        if let Some(r) = t.reason() {
            return r;
        }
    }
    "no hard-core fit".into()
}

#[cfg(test)]
mod tests;
