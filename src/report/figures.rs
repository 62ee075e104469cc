//! One builder per figure of the paper, each drawing what the caption
//! describes from the stage tables (read by column name). A figure whose data
//! are missing still exists and says why in its panels.
//!
//! Table names read (the first one present with the needed columns wins):
//! `averages`; `fits_plain`; `fits_corrected`; `logcorr`;
//! `hardcore_points` (or `hardcore` with per-point columns `phi,gdot,i`);
//! `hardcore` (fits: `quantity,phiJ,exponent`, optional `amplitude`, `mu_j`);
//! `mu_at_phiJ` (`h1,h2,omega_z`, optional `phi`) and `mu_at_phiJ_points`
//! (`gdot,mu,mu_err`); `finite_size` / `finite_size_points`
//! (`N,phi,gdot,p,p_err,sigma,sigma_err`); `table1` (`source,phiJ,q,inv_znu`).

use std::collections::BTreeMap;

use super::figure::{Axis, Dash, Figure, LegendAt, Line, Panel, Pt, Series};
use super::frame::{Frame, fmt_num};
use super::input::ReportInput;
use super::style::{Ladder, mark, same};
use plotters::style::RGBColor;

/// The paper's values (Table I, Bagnoldian), used where this run has none,
/// and always named as such in the caption.
pub const PAPER_PHIJ: f64 = 0.84335;
pub const PAPER_INV_ZNU: f64 = 0.32;
pub const PAPER_Q: f64 = 0.38;
/// The φ window of the paper's fits (Sec. "Without corrections-to-scaling").
pub const FIT_PHI: (f64, f64) = (0.838, 0.846);

/// The figure labels of the paper, in the paper's order.
pub const NAMES: [&str; 21] = [
    "params",
    "p-s-raw",
    "Bp-Bs",
    "chisq-p-s",
    "p-s-scaled",
    "fitparams",
    "fitparams2",
    "p-sogdotq",
    "chi-p-s-corr",
    "fitparams-corr",
    "fitparams2-corr",
    "omeganu",
    "sop",
    "sop-vs-gdot",
    "I-vs-phi",
    "mu-vs-phi",
    "finitesize",
    "fA1",
    "fA2",
    "fA3",
    "fA4",
];

const GD: &str = "γ̇";
const BLACK: RGBColor = RGBColor(0, 0, 0);
const FIT_RED: RGBColor = RGBColor(200, 30, 30);

/// One state point of `averages`.
#[derive(Debug, Clone, Copy)]
struct Avg {
    phi: f64,
    gdot: f64,
    n: f64,
    p: f64,
    p_err: f64,
    sigma: f64,
    sigma_err: f64,
    mu: f64,
    mu_err: f64,
}

impl Avg {
    fn obs(&self, o: Obs) -> (f64, f64) {
        match o {
            Obs::P => (self.p, self.p_err),
            Obs::Sigma => (self.sigma, self.sigma_err),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Obs {
    P,
    Sigma,
}

impl Obs {
    const BOTH: [Obs; 2] = [Obs::P, Obs::Sigma];
    fn name(self) -> &'static str {
        match self {
            Obs::P => "p",
            Obs::Sigma => "sigma",
        }
    }
    fn sym(self) -> &'static str {
        match self {
            Obs::P => "p",
            Obs::Sigma => "σ",
        }
    }
    fn letter(self, row: usize) -> String {
        let i = 2 * row + usize::from(self == Obs::Sigma);
        let c = char::from(b'a' + u8::try_from(i % 26).unwrap_or(0));
        format!("({c})")
    }
}

/// The critical point used to draw x contours and collapses, and where it
/// came from (said in captions).
#[derive(Debug, Clone)]
struct Crit {
    phi_j: f64,
    inv_znu: f64,
    q: f64,
    source: String,
}

/// Shared state for all figures: averages of the main N, the γ̇ ladder that
/// fixes colours, the critical point.
struct Ctx<'a> {
    input: &'a ReportInput,
    avgs: Vec<Avg>,
    avg_reason: Option<String>,
    main_n: Option<f64>,
    gdots: Ladder,
    crit: Crit,
}

fn col(f: &Frame, name: &str) -> Option<Vec<f64>> {
    f.f64s(name)
}

fn read_avgs(f: &Frame) -> Result<Vec<Avg>, String> {
    let need = |c: &str| col(f, c).ok_or_else(|| format!("averages has no column `{c}`"));
    let (phi, gdot, p, pe, s, se) = (
        need("phi")?,
        need("gdot")?,
        need("p")?,
        need("p_err")?,
        need("sigma")?,
        need("sigma_err")?,
    );
    let n = col(f, "N").unwrap_or_else(|| vec![f64::NAN; phi.len()]);
    let mu = col(f, "mu");
    let mue = col(f, "mu_err");
    Ok((0..phi.len())
        .map(|i| {
            // μ = σ/p comes from the averages stage (jackknife); only if a
            // foreign table lacks it is it formed here, with uncorrelated errors.
            let (m, me) = match (&mu, &mue) {
                (Some(m), Some(e)) => (m[i], e[i]),
                _ => {
                    let m = s[i] / p[i];
                    (
                        m,
                        m.abs() * ((se[i] / s[i]).powi(2) + (pe[i] / p[i]).powi(2)).sqrt(),
                    )
                }
            };
            Avg {
                phi: phi[i],
                gdot: gdot[i],
                n: n[i],
                p: p[i],
                p_err: pe[i],
                sigma: s[i],
                sigma_err: se[i],
                mu: m,
                mu_err: me,
            }
        })
        .collect())
}

/// The campaign's main N: the one with most state points (ties: largest N).
fn main_n(avgs: &[Avg]) -> Option<f64> {
    let mut counts: Vec<(f64, usize)> = Vec::new();
    for a in avgs {
        match counts
            .iter_mut()
            .find(|(n, _)| same(*n, a.n) || (n.is_nan() && a.n.is_nan()))
        {
            Some(c) => c.1 += 1,
            None => counts.push((a.n, 1)),
        }
    }
    counts
        .into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(a.0.total_cmp(&b.0)))
        .map(|(n, _)| n)
}

fn val_err(f: &Frame, row: usize, name: &str) -> Option<(f64, f64)> {
    let v = col(f, name)?.get(row).copied()?;
    let e = col(f, &format!("{name}_err"))
        .and_then(|c| c.get(row).copied())
        .unwrap_or(f64::NAN);
    v.is_finite().then_some((v, e))
}

fn crit_point(input: &ReportInput) -> Crit {
    if let Some(t) = input.find(&["table1"], &["phiJ", "inv_znu", "q"]) {
        let src = t.strs("source").unwrap_or_default();
        // This run's scaling row: the corrected-fit row if named so, else
        // the first row that is neither the paper's nor another analysis'.
        let lower: Vec<String> = src.iter().map(|s| s.to_lowercase()).collect();
        let scaling = |s: &str| {
            !(s.contains("paper")
                || s.contains("newton")
                || s.contains("hard")
                || s.contains("μ")
                || s.contains("mu"))
        };
        let row = (0..t.n_rows())
            .find(|&i| {
                lower
                    .get(i)
                    .is_some_and(|s| s.contains("corrected") && !s.contains("paper"))
            })
            .or_else(|| (0..t.n_rows()).find(|&i| lower.get(i).is_none_or(|s| scaling(s))));
        if let Some(i) = row
            && let (Some(p), Some(z), Some(q)) = (
                val_err(t, i, "phiJ"),
                val_err(t, i, "inv_znu"),
                val_err(t, i, "q"),
            )
        {
            let label = src.get(i).cloned().unwrap_or_default();
            return Crit {
                phi_j: p.0,
                inv_znu: z.0,
                q: q.0,
                source: format!("this run's Table I ({label})"),
            };
        }
    }
    Crit {
        phi_j: PAPER_PHIJ,
        inv_znu: PAPER_INV_ZNU,
        q: PAPER_Q,
        source: "the paper's Table I (this run has no Table I values)".into(),
    }
}

impl<'a> Ctx<'a> {
    fn new(input: &'a ReportInput) -> Self {
        let (all, avg_reason) = match input.table("averages") {
            None => (
                Vec::new(),
                Some("the store has no averages table".to_string()),
            ),
            Some(f) => match read_avgs(f) {
                Ok(v) if v.is_empty() => (
                    v,
                    Some(f.reason().unwrap_or_else(|| "averages has no rows".into())),
                ),
                Ok(v) => (v, None),
                Err(e) => (Vec::new(), Some(e)),
            },
        };
        let main_n = main_n(&all);
        let avgs: Vec<Avg> = match main_n {
            Some(n) if n.is_finite() => all.iter().copied().filter(|a| same(a.n, n)).collect(),
            _ => all.clone(),
        };
        let gdots = Ladder::new(all.iter().map(|a| a.gdot));
        Self {
            input,
            avgs,
            avg_reason,
            main_n,
            gdots,
            crit: crit_point(input),
        }
    }

    fn n_label(&self) -> String {
        self.main_n
            .filter(|n| n.is_finite())
            .map_or(String::new(), |n| format!(" (N = {n})"))
    }

    /// One series per γ̇ (largest first), points sorted by φ.
    fn by_gdot(&self, rows: &[Avg], y: impl Fn(&Avg) -> (f64, f64)) -> Vec<Series> {
        self.by_gdot_xy(rows, |a| {
            let (v, e) = y(a);
            Pt {
                x: a.phi,
                y: v,
                yerr: Some(e),
            }
        })
    }

    /// One series per γ̇ (largest first), points sorted by x.
    fn by_gdot_xy(&self, rows: &[Avg], pt: impl Fn(&Avg) -> Pt) -> Vec<Series> {
        self.gdots
            .values()
            .iter()
            .filter_map(|&g| {
                let mut pts: Vec<Pt> = rows.iter().filter(|a| same(a.gdot, g)).map(&pt).collect();
                if pts.is_empty() {
                    return None;
                }
                pts.sort_by(|a, b| a.x.total_cmp(&b.x));
                Some(Series {
                    label: format!("{GD} = {}", short_g(g)),
                    mark: self.gdots.mark(g),
                    points: pts,
                    connect: true,
                })
            })
            .collect()
    }

    fn no_avgs(&self) -> Option<String> {
        self.avg_reason
            .clone()
            .or_else(|| self.avgs.is_empty().then(|| "no state points".to_string()))
    }
}

fn short_g(g: f64) -> String {
    let s = format!("{g:.0e}");
    if (s.parse::<f64>().unwrap_or(f64::NAN) - g).abs() <= 1e-9 * g.abs() {
        s
    } else {
        format!("{g:.2e}")
    }
}

/// `value ± error` with the error to two significant digits and the value to
/// the same decimal place, as a paper prints it.
#[must_use]
pub fn pm(v: f64, e: f64) -> String {
    if !(e.is_finite() && e > 0.0 && v.is_finite()) {
        return fmt_num(v);
    }
    let mag = e.log10().floor() as i32;
    let decimals = (1 - mag).clamp(0, 12);
    let d = usize::try_from(decimals).unwrap_or(0);
    if v.abs() >= 1e5 || (v.abs() < 1e-4 && e < 1e-4) {
        return format!("{v:.2e} ± {e:.1e}");
    }
    format!("{v:.d$} ± {e:.d$}")
}

/// Builds every figure of the paper, in the paper's order.
#[must_use]
pub fn all(input: &ReportInput) -> Vec<Figure> {
    let c = Ctx::new(input);
    vec![
        params(&c),
        raw(&c, "p-s-raw"),
        raw(&c, "Bp-Bs"),
        window_fig(&c, "chisq-p-s", "fits_plain", None, &["chi2_dof"]),
        scaled(&c),
        window_fig(
            &c,
            "fitparams",
            "fits_plain",
            None,
            &["phiJ", "q", "inv_znu"],
        ),
        window_fig(&c, "fitparams2", "fits_plain", None, &["beta", "y"]),
        sogdotq(&c),
        window_fig(&c, "chi-p-s-corr", "fits_corrected", None, &["chi2_dof"]),
        window_fig(
            &c,
            "fitparams-corr",
            "fits_corrected",
            None,
            &["phiJ", "q", "inv_znu"],
        ),
        window_fig(
            &c,
            "fitparams2-corr",
            "fits_corrected",
            None,
            &["beta", "y"],
        ),
        window_fig(
            &c,
            "omeganu",
            "fits_corrected",
            None,
            &["omega_z", "omega_nu"],
        ),
        sop(&c),
        sop_vs_gdot(&c),
        hardcore_fig(&c, "I-vs-phi"),
        hardcore_fig(&c, "mu-vs-phi"),
        finitesize(&c),
        window_fig(
            &c,
            "fA1",
            "logcorr",
            Some(Variant::Free),
            &["chi2_dof", "phiJ", "q", "inv_znu"],
        ),
        window_fig(
            &c,
            "fA2",
            "logcorr",
            Some(Variant::Free),
            &["beta", "y", "c1", "c2"],
        ),
        window_fig(
            &c,
            "fA3",
            "logcorr",
            Some(Variant::Oh),
            &["chi2_dof", "phiJ", "c1", "c2"],
        ),
        window_fig(
            &c,
            "fA4",
            "logcorr",
            Some(Variant::DeGiuli),
            &["chi2_dof", "phiJ", "c1", "c2"],
        ),
    ]
}

fn fig(name: &str, caption: String, columns: usize, panels: Vec<Panel>) -> Figure {
    Figure {
        name: name.into(),
        caption,
        columns,
        panels,
    }
}

fn params(c: &Ctx) -> Figure {
    let mut p = Panel::new("", Axis::lin("φ"), Axis::log(GD));
    let cr = &c.crit;
    let caption = format!(
        "Control parameter phase space (φ, {GD}){}. Data points indicate the state points simulated; points with the same \
         shape and colour are at a common {GD} (this key holds in every figure). Dotted curves: contours of constant \
         |x| = |δφ|/{GD}^(1/zν) = 0.2, 0.4. Dashed line: φ_J (x = 0). φ_J = {} and 1/zν = {} from {}.",
        c.n_label(),
        fmt_num(cr.phi_j),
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
    let (plo, phi_hi) = c
        .avgs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), a| {
            (l.min(a.phi), h.max(a.phi))
        });
    for x in [0.2, 0.4] {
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
    // Points fill the (φ, γ̇) plane: widen the φ axis so the key (the
    // legend every later figure refers to) sits beside the data.
    let span = (phi_hi - plo).max(1e-3);
    p.x.range = Some((plo - 0.04 * span, phi_hi + 0.45 * span));
    fig("params", caption, 1, vec![p])
}

/// p-s-raw (p, σ vs φ) or Bp-Bs (p/γ̇², σ/γ̇² vs φ).
fn raw(c: &Ctx, name: &str) -> Figure {
    let bagnold = name == "Bp-Bs";
    let caption = if bagnold {
        format!(
            "Bagnold coefficients (a) B_p ≡ p/{GD}² and (b) B_σ ≡ σ/{GD}² vs packing fraction φ at different {GD}{}; \
             {GD} increases from top to bottom below φ_J, where the curves collapse in the hard-core limit. Dashed line: φ_J = {} ({}).",
            c.n_label(),
            fmt_num(c.crit.phi_j),
            c.crit.source
        )
    } else {
        format!(
            "(a) Pressure p and (b) shear stress σ vs packing fraction φ at different strain rates {GD}{}; {GD} decreases \
             from top to bottom. Dashed line: φ_J = {} ({}).",
            c.n_label(),
            fmt_num(c.crit.phi_j),
            c.crit.source
        )
    };
    let panels = Obs::BOTH
        .iter()
        .map(|&o| {
            let ylab = match (bagnold, o) {
                (true, Obs::P) => format!("B_p = p/{GD}²"),
                (true, Obs::Sigma) => format!("B_σ = σ/{GD}²"),
                (false, o) => o.sym().to_string(),
            };
            let mut p = Panel::new(&o.letter(0), Axis::lin("φ"), Axis::log(&ylab));
            if let Some(r) = c.no_avgs() {
                p.empty = Some(r);
                return p;
            }
            p.series = c.by_gdot(&c.avgs, |a| {
                let (v, e) = a.obs(o);
                if bagnold {
                    (v / (a.gdot * a.gdot), e / (a.gdot * a.gdot))
                } else {
                    (v, e)
                }
            });
            p.vlines.push((c.crit.phi_j, Dash::Dashed));
            if o == Obs::P {
                p.legend = if bagnold {
                    LegendAt::UpperLeft
                } else {
                    LegendAt::LowerRight
                };
            }
            p
        })
        .collect();
    fig(name, caption, 2, panels)
}

fn sop(c: &Ctx) -> Figure {
    let caption = format!(
        "Macroscopic friction μ ≡ σ/p vs packing fraction φ for different {GD}{}. Dashed line: φ_J = {} ({}). \
         {GD} decreases from top to bottom.",
        c.n_label(),
        fmt_num(c.crit.phi_j),
        c.crit.source
    );
    let mut p = Panel::new("", Axis::lin("φ"), Axis::lin("μ = σ/p"));
    if let Some(r) = c.no_avgs() {
        p.empty = Some(r);
    } else {
        p.series = c.by_gdot(&c.avgs, |a| (a.mu, a.mu_err));
        p.vlines.push((c.crit.phi_j, Dash::Dashed));
        p.legend = LegendAt::UpperRight;
    }
    fig("sop", caption, 1, vec![p])
}

fn sogdotq(c: &Ctx) -> Figure {
    let q = c.crit.q;
    let caption = format!(
        "(a) p/{GD}^q and (b) σ/{GD}^q vs {GD} for different φ{}, with q = {} from {}. φ decreases from top to bottom. \
         Dashed lines: the small-{GD} limit exactly at φ_J, exp(a0) of the corrected fit's leading scaling function f1(0), \
         when the fit table carries a0.",
        c.n_label(),
        fmt_num(q),
        c.crit.source
    );
    let phis = Ladder::new(c.avgs.iter().map(|a| a.phi));
    let fits = c.input.find(&["fits_corrected"], &["observable", "a0"]);
    let panels = Obs::BOTH
        .iter()
        .map(|&o| {
            let mut p = Panel::new(
                &o.letter(0),
                Axis::log(GD),
                Axis::log(&format!("{}/{GD}^q", o.sym())),
            );
            if let Some(r) = c.no_avgs() {
                p.empty = Some(r);
                return p;
            }
            for (i, &f) in phis.values().iter().enumerate() {
                let mut pts: Vec<Pt> = c
                    .avgs
                    .iter()
                    .filter(|a| same(a.phi, f))
                    .map(|a| {
                        let (v, e) = a.obs(o);
                        let s = a.gdot.powf(q);
                        Pt {
                            x: a.gdot,
                            y: v / s,
                            yerr: Some(e / s),
                        }
                    })
                    .collect();
                pts.sort_by(|a, b| a.x.total_cmp(&b.x));
                p.series.push(Series {
                    label: format!("φ = {}", fmt_num(f)),
                    mark: mark(i),
                    points: pts,
                    connect: true,
                });
            }
            if let Some(t) = fits
                && let Some(i) = chosen_window(t, o)
                && let Some((a0, _)) = val_err(t, i, "a0")
            {
                p.hlines.push((a0.exp(), Dash::Dashed));
            }
            if o == Obs::P && phis.values().len() <= 14 {
                p.legend = LegendAt::UpperLeft;
            }
            p
        })
        .collect();
    fig("p-sogdotq", caption, 2, panels)
}

/// The window a collapse is drawn with: the paper's (γ̇_max = 5e-6,
/// x_max = 0.4) when that fit converged; else the converged window with the
/// most points (ties: smaller χ²_dof, then the earlier row).
fn chosen_window(t: &Frame, o: Obs) -> Option<usize> {
    let obs = t.strs("observable")?;
    let g = col(t, "gdot_max")?;
    let x = col(t, "x_max")?;
    let conv = t
        .bools("converged")
        .unwrap_or_else(|| vec![true; obs.len()]);
    let n = col(t, "n_points").unwrap_or_else(|| vec![0.0; obs.len()]);
    let chi = col(t, "chi2_dof").unwrap_or_else(|| vec![f64::NAN; obs.len()]);
    let ok: Vec<usize> = (0..obs.len())
        .filter(|&i| obs[i] == o.name() && conv[i])
        .collect();
    if let Some(&i) = ok.iter().find(|&&i| same(g[i], 5e-6) && same(x[i], 0.4)) {
        return Some(i);
    }
    ok.into_iter().max_by(|&a, &b| {
        n[a].total_cmp(&n[b])
            .then(chi[b].total_cmp(&chi[a]))
            .then(b.cmp(&a))
    })
}

fn scaled(c: &Ctx) -> Figure {
    let fits = c.input.find(
        &["fits_plain"],
        &["observable", "gdot_max", "x_max", "phiJ", "q", "inv_znu"],
    );
    let mut caption = format!(
        "Scaling collapse (a) p/{GD}^q and (b) σ/{GD}^q vs x = (φ − φ_J)/{GD}^(1/zν){}, from the plain fit (no \
         corrections to scaling) of each observable. Data restricted to {} ≤ φ ≤ {} and {GD} ≤ {GD}_max of the chosen \
         window: the paper's ({GD}_max = 5e-6, x_max = 0.4) when that fit exists and converged, else the converged window \
         with most points. Only |x| ≤ x_max (between the dashed lines) entered the fit; all x are shown. Red: the fitted \
         scaling function exp(Σ a_n x^n).",
        c.n_label(),
        FIT_PHI.0,
        FIT_PHI.1
    );
    let panels: Vec<Panel> = Obs::BOTH
        .iter()
        .map(|&o| {
            let mut p = Panel::new(
                &o.letter(0),
                Axis::lin("x = (φ − φ_J)/γ̇^(1/zν)"),
                Axis::log(&format!("{}/{GD}^q", o.sym())),
            );
            if let Some(r) = c.no_avgs() {
                p.empty = Some(r);
                return p;
            }
            let Some(t) = fits else {
                p.empty = Some(reason_of(c.input, "fits_plain"));
                return p;
            };
            let Some(i) = chosen_window(t, o) else {
                p.empty = Some(format!("no converged plain fit of {}", o.sym()));
                return p;
            };
            let get = |n: &str| val_err(t, i, n).unwrap_or((f64::NAN, f64::NAN));
            let (pj, q, z, gmax) = (get("phiJ"), get("q"), get("inv_znu"), get("gdot_max").0);
            let xmax = get("x_max").0;
            let rows: Vec<Avg> = c
                .avgs
                .iter()
                .copied()
                .filter(|a| {
                    a.phi >= FIT_PHI.0 - 1e-12
                        && a.phi <= FIT_PHI.1 + 1e-12
                        && a.gdot <= gmax * (1.0 + 1e-9)
                })
                .collect();
            p.series = c
                .by_gdot_xy(&rows, |a| {
                    let (v, e) = a.obs(o);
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
            let coeffs: Vec<f64> = (0..=5)
                .map_while(|k| val_err(t, i, &format!("a{k}")).map(|v| v.0))
                .collect();
            if !coeffs.is_empty() {
                let xs: Vec<f64> = p
                    .series
                    .iter()
                    .flat_map(|s| s.points.iter().map(|q| q.x))
                    .collect();
                let (lo, hi) = xs
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                        (l.min(x), h.max(x))
                    });
                let pts = (0..=100)
                    .map(|k| {
                        let x = lo + (hi - lo) * f64::from(k) / 100.0;
                        let e: f64 = coeffs.iter().rev().fold(0.0, |acc, a| acc * x + a);
                        (x, e.exp())
                    })
                    .collect();
                p.lines.push(Line {
                    label: None,
                    color: FIT_RED,
                    dash: Dash::Solid,
                    points: pts,
                });
            }
            let beta = val_err(t, i, "beta").unwrap_or_else(|| ((2.0 - q.0) / z.0, f64::NAN));
            p.notes = vec![
                format!("{GD}_max = {}, x_max = {}", short_g(gmax), fmt_num(xmax)),
                format!("φ_J = {}", pm(pj.0, pj.1)),
                format!("q = {}", pm(q.0, q.1)),
                format!("1/zν = {}", pm(z.0, z.1)),
                format!("β = {}", pm(beta.0, beta.1)),
            ];
            p
        })
        .collect();
    if fits.is_none() {
        caption.push_str(" (No plain fits in this run.)");
    }
    fig("p-s-scaled", caption, 2, panels)
}

/// Why a table is missing or empty, for a panel.
fn reason_of(input: &ReportInput, table: &str) -> String {
    match input.table(table) {
        None => format!("the store has no `{table}` table"),
        Some(f) if f.reason().is_some() => f.reason().unwrap_or_default(),
        Some(f) if f.n_rows() == 0 => format!("`{table}` has no rows"),
        Some(_) => format!("`{table}` lacks the columns this figure needs"),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Variant {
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
            Variant::Free => "with φ_J, q, 1/zν, c1, c2 all free",
            Variant::Oh => "with q = 1/zν = 0.4 fixed (Otsuki–Hayakawa)",
            Variant::DeGiuli => "with β = 5.7, y = 1 fixed, i.e. q = 1/zν = 2/6.7 (DeGiuli et al.)",
        }
    }
}

fn param_label(p: &str) -> String {
    match p {
        "chi2_dof" => "χ²_dof".into(),
        "phiJ" => "φ_J".into(),
        "inv_znu" => "1/zν".into(),
        "beta" => "β = (2 − q)zν".into(),
        "y" => "y = q zν".into(),
        "omega_z" => "ω/z".into(),
        "omega_nu" => "ων".into(),
        "c1" => "c₁".into(),
        "c2" => "c₂".into(),
        other => other.into(),
    }
}

/// A window-scan figure: parameters vs γ̇_max, one curve per x_max, p left
/// and σ right, one row per parameter.
#[allow(clippy::too_many_lines)]
fn window_fig(
    c: &Ctx,
    name: &str,
    table: &str,
    variant: Option<Variant>,
    params: &[&str],
) -> Figure {
    let model = match table {
        "fits_plain" => "the scaling form without corrections to scaling (Eq. escale1 with w = 0; f1 = exp of a 5th-order polynomial)".to_string(),
        "fits_corrected" => "the scaling form with the leading correction to scaling (Eq. ecorrection; f1, f2 as Eq. escalfun2)".to_string(),
        _ => format!(
            "the scaling form with logarithmic corrections (Eq. eA2) {}",
            variant.map_or("", Variant::describe)
        ),
    };
    let what: Vec<String> = params.iter().map(|p| param_label(p)).collect();
    let mut caption = format!(
        "{} from fits of pressure p (left column) and shear stress σ (right column) to {model}, vs the strain-rate cutoff \
         {GD}_max (only {GD} ≤ {GD}_max used), one curve per cutoff x_max on |x| = |δφ|/{GD}^(1/zν). Error bars: one \
         standard error from the covariance (JᵀWJ)⁻¹, not rescaled by χ²_dof. Only converged fits are drawn; curves are \
         shifted slightly along {GD}_max so error bars do not overlap.",
        what.join(", ")
    );
    if name == "fA4" {
        caption.push_str(" χ²_dof is on a log axis, as in the paper.");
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
        for &o in &Obs::BOTH {
            let log_y = param == "chi2_dof" && name == "fA4";
            let ylab = param_label(param);
            let mut p = Panel::new(
                &o.letter(r),
                Axis::log(&format!("{GD}_max")),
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
                        format!("no {} rows for {:?} in `{table}`", o.sym(), v).to_lowercase()
                    }
                    None => t
                        .reason()
                        .unwrap_or_else(|| format!("no {} rows in `{table}`", o.sym())),
                });
                panels.push(p);
                continue;
            }
            let conv = t
                .bools("converged")
                .unwrap_or_else(|| vec![true; t.n_rows()]);
            let g = col(t, "gdot_max").unwrap_or_default();
            let x = col(t, "x_max").unwrap_or_default();
            let values = derived(t, param);
            let xl = Ladder::new(sel.iter().map(|&i| x[i]));
            let k = xl.values().len();
            for (j, &xm) in xl.values().iter().enumerate() {
                let shift = 10f64.powf(0.02 * (j as f64 - (k as f64 - 1.0) / 2.0));
                let mut pts: Vec<Pt> = sel
                    .iter()
                    .filter(|&&i| same(x[i], xm) && conv[i])
                    .filter_map(|&i| {
                        let (v, e) = values.get(i).copied().flatten()?;
                        Some(Pt {
                            x: g[i] * shift,
                            y: v,
                            yerr: (param != "chi2_dof").then_some(e),
                        })
                    })
                    .collect();
                pts.sort_by(|a, b| a.x.total_cmp(&b.x));
                p.series.push(Series {
                    label: format!("x_max = {}", fmt_num(xm)),
                    mark: mark(j),
                    points: pts,
                    connect: true,
                });
            }
            let n_bad = sel.iter().filter(|&&i| !conv[i]).count();
            if p.series.iter().all(|s| s.points.is_empty()) {
                // The most common status (up to its first ':'-clause), so
                // the panel says why the fits failed, not just that they did.
                let statuses = t.strs("status").unwrap_or_default();
                let mut counts: BTreeMap<String, usize> = BTreeMap::new();
                for &i in &sel {
                    if let Some(s) = statuses.get(i) {
                        let short: String =
                            s.split(" (").next().unwrap_or(s).chars().take(90).collect();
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
                p.empty = Some(format!(
                    "none of the {} windows of {} {what}{example}",
                    sel.len(),
                    o.sym()
                ));
                panels.push(p);
                continue;
            }
            if n_bad > 0 {
                p.notes
                    .push(format!("{n_bad} of {} windows not converged", sel.len()));
            }
            if param == "chi2_dof" {
                p.hlines.push((1.0, Dash::Dotted));
            }
            if r == 0 && o == Obs::P {
                p.legend = LegendAt::UpperLeft;
            }
            panels.push(p);
        }
    }
    fig(name, caption, 2, panels)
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

fn sop_vs_gdot(c: &Ctx) -> Figure {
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
    let mut p = Panel::new("", Axis::log(GD), Axis::lin("μ = σ/p"));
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
                    y: a.mu,
                    yerr: Some(a.mu_err),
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
    let mut caption = format!(
        "Macroscopic friction μ ≡ σ/p vs shear strain rate {GD} at {phi_txt} ≈ φ_J{}. Red: the fit of Eq. esop-vs-gdot, \
         μ = h1 + h2 {GD}^(ω/z).",
        c.n_label()
    );
    if pts.is_empty() {
        p.empty = Some(reason_of(c.input, "mu_at_phiJ"));
    } else {
        let mut pts = pts;
        pts.sort_by(|a, b| a.x.total_cmp(&b.x));
        p.series.push(Series {
            label: phi_txt.clone(),
            mark: mark(0),
            points: pts.clone(),
            connect: false,
        });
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
                    label: None,
                    color: FIT_RED,
                    dash: Dash::Solid,
                    points: curve,
                });
                p.notes.push(format!("ω/z = {}", pm(w.0, w.1)));
                p.notes.push(format!("h1 = {}", pm(h1.0, h1.1)));
                caption.push_str(&format!(
                    " This run: ω/z = {} (paper: 0.41 ± 0.01).",
                    pm(w.0, w.1)
                ));
            }
        }
    }
    fig("sop-vs-gdot", caption, 1, vec![p])
}

fn hardcore_fig(c: &Ctx, name: &str) -> Figure {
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
            "Inertial number I = {GD}/√p vs packing fraction φ for the data in the hard-core limit (φ < φ_J, B_p independent \
             of {GD}){}. Red: fit of I = C(φ_J − φ)^(1/a) (Eq. ec1 inverted); dashed: its φ_J.",
            c.n_label()
        )
    } else {
        format!(
            "Macroscopic friction μ ≡ σ/p vs packing fraction φ for the same hard-core points as Fig. I-vs-phi{}. Red: fit of \
             μ = μ_J + C_μ(φ_J − φ)^(ων) (Eq. emuphi); dashed: its φ_J.",
            c.n_label()
        )
    };
    let Some(t) = pts_tab else {
        p.empty = Some(match fits.and_then(Frame::reason) {
            Some(r) => r,
            None => reason_of(c.input, "hardcore_points"),
        });
        return fig(name, caption, 1, vec![p]);
    };
    let n = t.n_rows();
    let sel = t
        .bools("selected")
        .or_else(|| t.bools("hardcore"))
        .unwrap_or_else(|| vec![true; n]);
    let (phi, g) = (
        col(t, "phi").unwrap_or_default(),
        col(t, "gdot").unwrap_or_default(),
    );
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
    let rows: Vec<usize> = (0..n).filter(|&i| sel[i]).collect();
    if rows.is_empty() {
        // The fit row says why nothing was selected; the points table's
        // `reason` column explains single points only.
        let why = fits
            .zip(fit_row)
            .and_then(|(f, i)| f.strs("reason").and_then(|r| r.get(i).cloned()));
        p.empty = Some(
            why.filter(|r| !r.is_empty())
                .unwrap_or_else(|| "no state point is in the hard-core limit".into()),
        );
        return fig(name, caption, 1, vec![p]);
    }
    let gl = Ladder::new(rows.iter().map(|&i| g[i]));
    for &gv in gl.values() {
        let mut pts: Vec<Pt> = rows
            .iter()
            .filter(|&&i| same(g[i], gv))
            .map(|&i| Pt {
                x: phi[i],
                y: yv[i],
                yerr: Some(ye[i]),
            })
            .collect();
        pts.sort_by(|a, b| a.x.total_cmp(&b.x));
        p.series.push(Series {
            label: format!("{GD} = {}", short_g(gv)),
            mark: c.gdots.mark(gv),
            points: pts,
            connect: false,
        });
    }
    // Both laws fall with φ: the lower left is free (the notes go upper right).
    p.legend = LegendAt::LowerLeft;
    if let (Some(f), Some(i)) = (fits, fit_row) {
        let get = |n: &str| val_err(f, i, n);
        if let (Some(pj), Some(ex)) = (get("phiJ"), get("exponent")) {
            let amp = get("amplitude").or_else(|| get("c")).map(|v| v.0);
            let mu_j = get("mu_j").map(|v| v.0);
            let (lo, _) = rows
                .iter()
                .fold((f64::INFINITY, 0.0), |(l, h), &i| (l.min(phi[i]), h));
            let y_min = rows
                .iter()
                .map(|&i| yv[i])
                .filter(|v| *v > 0.0)
                .fold(f64::INFINITY, f64::min);
            let curve: Vec<(f64, f64)> = (0..=80)
                .map(|k| {
                    let f = lo + (pj.0 - lo) * f64::from(k) / 80.0;
                    let d = pj.0 - f;
                    let y = if is_i {
                        amp.map_or(f64::NAN, |a| a * d.powf(1.0 / ex.0))
                    } else {
                        match (mu_j, amp) {
                            (Some(m), Some(a)) => m + a * d.powf(ex.0),
                            _ => f64::NAN,
                        }
                    };
                    (f, y)
                })
                // I → 0 at φ_J: stop the curve a factor 3 below the lowest
                // point so the axis stays on the data.
                .filter(|&(_, y)| !is_i || y >= y_min / 3.0)
                .collect();
            p.lines.push(Line {
                label: None,
                color: FIT_RED,
                dash: Dash::Solid,
                points: curve,
            });
            p.vlines.push((pj.0, Dash::Dashed));
            let (sym, paper) = if is_i {
                ("a", "φ_J = 0.84314, a = 0.526 ± 0.006")
            } else {
                ("ων", "φ_J ≈ 0.84308, ων = 0.96 ± 0.19")
            };
            p.notes.push(format!("φ_J = {}", pm(pj.0, pj.1)));
            p.notes.push(format!("{sym} = {}", pm(ex.0, ex.1)));
            caption.push_str(&format!(
                " This run: φ_J = {}, {sym} = {} (paper: {paper}).",
                pm(pj.0, pj.1),
                pm(ex.0, ex.1)
            ));
        }
    } else if let Some(r) = fits.and_then(Frame::reason) {
        p.notes.push(format!("no fit: {r}"));
    }
    fig(name, caption, 1, vec![p])
}

fn finitesize(c: &Ctx) -> Figure {
    let cols = ["N", "phi", "gdot", "p", "p_err", "sigma", "sigma_err"];
    let t = c.input.find(&["finite_size_points", "finite_size"], &cols);
    let phi = t
        .and_then(|t| col(t, "phi"))
        .and_then(|v| v.first().copied());
    let caption = format!(
        "(a) Pressure p and (b) shear stress σ vs shear strain rate {GD} for different numbers of particles N at φ = {}, just \
         below φ_J. A plateau at small {GD} signals the correlation length reaching the box size.",
        phi.map_or("0.8433 (none simulated)".into(), fmt_num)
    );
    let panels = Obs::BOTH
        .iter()
        .map(|&o| {
            let mut p = Panel::new(&o.letter(0), Axis::log(GD), Axis::log(o.sym()));
            let Some(t) = t else {
                p.empty = Some(reason_of(c.input, "finite_size"));
                return p;
            };
            let data = |n: &str| col(t, n).unwrap_or_default();
            let (ns, g, v, e) = (
                data("N"),
                data("gdot"),
                data(o.name()),
                data(&format!("{}_err", o.name())),
            );
            let nl = Ladder::new(ns.iter().copied());
            if nl.values().is_empty() {
                p.empty = Some(t.reason().unwrap_or_else(|| "no finite-size points".into()));
                return p;
            }
            for (j, &nv) in nl.values().iter().rev().enumerate() {
                let mut pts: Vec<Pt> = (0..ns.len())
                    .filter(|&i| same(ns[i], nv))
                    .map(|i| Pt {
                        x: g[i],
                        y: v[i],
                        yerr: Some(e[i]),
                    })
                    .collect();
                pts.sort_by(|a, b| a.x.total_cmp(&b.x));
                p.series.push(Series {
                    label: format!("N = {nv}"),
                    mark: mark(j),
                    points: pts,
                    connect: true,
                });
            }
            if o == Obs::P {
                p.legend = LegendAt::UpperLeft;
            }
            p
        })
        .collect();
    fig("finitesize", caption, 2, panels)
}

/// The figures' data-set counts, for tests and the report's summary.
#[must_use]
pub fn summary(figs: &[Figure]) -> BTreeMap<String, (usize, usize)> {
    figs.iter()
        .map(|f| {
            let empty = f.panels.iter().filter(|p| p.empty.is_some()).count();
            (f.name.clone(), (f.panels.len(), empty))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_print_to_the_precision_of_their_errors() {
        assert_eq!(pm(0.84323, 0.024178), "0.843 ± 0.024");
        assert_eq!(pm(4.513162, 0.180526), "4.51 ± 0.18");
        assert_eq!(pm(0.84335, 0.0001), "0.84335 ± 0.00010");
        assert_eq!(pm(5.0, f64::NAN), "5");
    }

    #[test]
    fn chosen_window_prefers_the_papers_then_the_largest() {
        let input = super::super::synthetic::campaign();
        let t = &input.tables["fits_plain"];
        let i = chosen_window(t, Obs::P).expect("a window");
        assert!(
            same(col(t, "gdot_max").expect("g")[i], 5e-6)
                && same(col(t, "x_max").expect("x")[i], 0.4)
        );
        let mut only_big = t.clone();
        let g: Vec<f64> = col(t, "gdot_max")
            .expect("g")
            .iter()
            .map(|g| g * 10.0)
            .collect();
        only_big.push("gdot_max", super::super::frame::Column::F64(g));
        let j = chosen_window(&only_big, Obs::Sigma).expect("a window");
        let n = col(t, "n_points").expect("n");
        let obs = t.strs("observable").expect("obs");
        let conv = t.bools("converged").expect("conv");
        let best = (0..n.len())
            .filter(|&k| obs[k] == "sigma" && conv[k])
            .map(|k| n[k])
            .fold(0.0, f64::max);
        assert!(
            (n[j] - best).abs() < 1e-9,
            "took n = {} not the largest {best}",
            n[j]
        );
    }

    #[test]
    fn every_paper_figure_is_built_once_in_order() {
        let figs = all(&ReportInput::default());
        let names: Vec<&str> = figs.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, NAMES);
        assert!(figs.iter().all(|f| !f.caption.is_empty()));
    }
}
