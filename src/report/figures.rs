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
use super::figure::{extent, sci};
use super::frame::{Frame, fmt_num};
use super::input::ReportInput;
use super::style::{Ladder, hollow, phi_color, ramp_mark, same};
use plotters::style::RGBColor;

use crate::analysis::paper;
use crate::store::units;

/// The paper's values (Table I, Bagnoldian), used where this run has none,
/// and always named as such in the caption.
pub const PAPER_PHIJ: f64 = paper::BAGNOLDIAN[0].value;
pub const PAPER_INV_ZNU: f64 = paper::BAGNOLDIAN[2].value;
pub const PAPER_Q: f64 = paper::BAGNOLDIAN[1].value;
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
/// Axis labels with their units, from the one table of units
/// (`store::units`).
fn gd_axis() -> String {
    format!("{GD}{}", units::RATE.axis())
}
fn gdmax_axis() -> String {
    format!("{GD}_{{max}}{}", units::RATE.axis())
}
fn stress_unit() -> String {
    units::STRESS.axis()
}
fn bagnold_unit() -> String {
    units::BAGNOLD.axis()
}
const BLACK: RGBColor = RGBColor(0, 0, 0);
const FIT_RED: RGBColor = RGBColor(200, 30, 30);
/// Fits and points that are shown but are not results.
const GREY: RGBColor = RGBColor(130, 130, 130);
/// The paper's own law, where a figure draws it beside this run's data.
const PAPER_BLUE: RGBColor = RGBColor(30, 80, 190);

/// The legend's label of a hollow marker: a state point the exclusion rule
/// (`analysis::average::exclusion`) leaves out of every analysis.
const EXCLUDED_KEY: &str = "hollow: excluded (drift / no plateau)";

/// The legend's mark for [`EXCLUDED_KEY`]: a grey hollow circle (the
/// points themselves keep their γ̇'s colour and shape).
fn excluded_mark() -> super::style::Mark {
    hollow(super::style::Mark {
        color: GREY,
        shape: super::style::Shape::Circle,
        filled: true,
    })
}

/// A usable point outside one fit's range (a plateau mean above the
/// hard-core fit's I range): a result, filled, but not fitted.
fn outside_mark() -> super::style::Mark {
    super::style::Mark {
        color: GREY,
        shape: super::style::Shape::Diamond,
        filled: true,
    }
}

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
    /// Passed the steady-state drift test (`steady`, issue 10) and found an
    /// error plateau in blocking (`plateau`); either column may be absent
    /// (an import), which counts as passed.
    steady: bool,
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
    /// φ_J as a caption prints it: to its error's precision when it has one.
    phi_j_txt: String,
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
    // Hollow = left out by the analyses' one exclusion rule.
    let steady = f.bools("steady");
    let plateau = f.bools("plateau");
    let usable: Vec<bool> = (0..phi.len())
        .map(|i| {
            crate::analysis::average::exclusion(
                steady.as_ref().map(|v| v[i]),
                plateau.as_ref().map(|v| v[i]),
            )
            .is_none()
        })
        .collect();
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
                steady: usable[i],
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
            // The row's own status: a provisional φ_J must not read as a
            // result in every caption that draws it.
            let status = t
                .strs("status")
                .and_then(|v| v.get(i).cloned())
                .filter(|v| !v.is_empty() && v != "ok")
                .map_or(String::new(), |v| format!("; {v}"));
            let label = label.trim_start_matches("this run").trim();
            let label = label.trim_start_matches('(').trim_end_matches(')');
            return Crit {
                phi_j: p.0,
                phi_j_txt: pm(p.0, p.1),
                inv_znu: z.0,
                q: q.0,
                source: format!("this run's Table I, {label}{status}"),
            };
        }
    }
    Crit {
        phi_j: PAPER_PHIJ,
        phi_j_txt: fmt_num(PAPER_PHIJ),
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

    /// One series per γ̇ (largest first), points sorted by x; state points
    /// that failed the steady-state or plateau check go into a second,
    /// hollow, unlabelled and unjoined series of the same colour.
    fn by_gdot_xy(&self, rows: &[Avg], pt: impl Fn(&Avg) -> Pt) -> Vec<Series> {
        let mut out = Vec::new();
        for &g in self.gdots.values() {
            for steady in [true, false] {
                let mut pts: Vec<Pt> = rows
                    .iter()
                    .filter(|a| same(a.gdot, g) && a.steady == steady)
                    .map(&pt)
                    .collect();
                if pts.is_empty() {
                    continue;
                }
                pts.sort_by(|a, b| a.x.total_cmp(&b.x));
                let m = self.gdots.mark(g);
                out.push(Series {
                    label: if steady {
                        format!("{GD} = {}", short_g(g))
                    } else {
                        String::new()
                    },
                    mark: if steady { m } else { hollow(m) },
                    points: pts,
                    connect: steady,
                });
            }
        }
        out
    }

    /// The legend's one entry for hollow markers, when the panel draws any
    /// (each γ̇ keeps its colour and shape; hollow means the one exclusion
    /// rule left the point out).
    fn hollow_key(&self, p: &mut Panel) {
        if p.series
            .iter()
            .any(|s| !s.mark.filled && !s.points.is_empty())
        {
            p.keys.push((EXCLUDED_KEY.to_string(), excluded_mark()));
        }
    }

    /// State points drawn hollow (not steady or no error plateau), for the
    /// panel's note and the caption.
    fn n_unsteady(&self) -> usize {
        self.avgs.iter().filter(|a| !a.steady).count()
    }

    /// The φ window the plain fits took their points from: the campaign's
    /// `[fits]` setting when the report has it (the laptop campaign fits
    /// 0.82–0.86, and a collapse cut to the paper's 0.838–0.846 would hide
    /// fitted points), else the paper's; `true` when it is the campaign's.
    fn fit_phi(&self) -> ((f64, f64), bool) {
        let get = |k: &str| {
            [format!("fits_plain.{k}"), format!("fits.{k}")]
                .iter()
                .find_map(|k| self.input.settings.get(k))
                .and_then(|v| v.trim().parse::<f64>().ok())
        };
        match (get("phi_min"), get("phi_max")) {
            (Some(lo), Some(hi)) if lo < hi => ((lo, hi), true),
            _ => (FIT_PHI, false),
        }
    }

    fn no_avgs(&self) -> Option<String> {
        self.avg_reason
            .clone()
            .or_else(|| self.avgs.is_empty().then(|| "no state points".to_string()))
    }
}

/// A γ̇ (or other small number) as the paper writes it: 10⁻⁵, 5×10⁻⁶.
fn short_g(g: f64) -> String {
    sci(g)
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

/// The x_max the campaign's scaling fits use, and where they were read:
/// the fitted windows' own `x_max` (plain and corrected), else the `[fits]`
/// setting, else the paper's 0.2, 0.4.
fn campaign_xmax(c: &Ctx) -> (Vec<f64>, &'static str) {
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

fn params(c: &Ctx) -> Figure {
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

/// p-s-raw (p, σ vs φ) or Bp-Bs (p/γ̇², σ/γ̇² vs φ).
fn raw(c: &Ctx, name: &str) -> Figure {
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
    let panels = Obs::BOTH
        .iter()
        .map(|&o| {
            let ylab = match (bagnold, o) {
                // γ̇ in the label's first run: resvg loses the glyphs around
                // a combining mark (the dot of γ̇) that follows a sub- or
                // superscript ("B_p = p/γ̇²" rasterised as "B_p = p/[…").
                (true, Obs::P) => format!("p/{GD}^{{2}} ≡ B_{{p}}{}", bagnold_unit()),
                (true, Obs::Sigma) => format!("σ/{GD}^{{2}} ≡ B_{{σ}}{}", bagnold_unit()),
                (false, o) => format!("{}{}", o.sym(), stress_unit()),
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
                p.legend = LegendAt::UpperLeft;
                c.hollow_key(&mut p);
            }
            p
        })
        .collect();
    fig(name, caption + &unsteady_sentence(c), 2, panels)
}

/// The caption's sentence on hollow state points (none: nothing said).
fn unsteady_sentence(c: &Ctx) -> String {
    match c.n_unsteady() {
        0 => String::new(),
        n => format!(
            " Hollow markers: the {n} state point{} that failed the steady-state (drift) test or whose blocking \
             found no error plateau (errors are lower bounds); they are shown, not used as results.",
            if n == 1 { "" } else { "s" }
        ),
    }
}

fn sop(c: &Ctx) -> Figure {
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
        p.series = c.by_gdot(&c.avgs, |a| (a.mu, a.mu_err));
        p.vlines.push((c.crit.phi_j, Dash::Dashed));
        p.legend = LegendAt::UpperRight;
        c.hollow_key(&mut p);
    }
    fig("sop", caption + &unsteady_sentence(c), 1, vec![p])
}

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
fn sogdotq_fit(t: &Frame, o: Obs) -> Option<(usize, String, f64, f64, f64)> {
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
fn sogdotq(c: &Ctx) -> Figure {
    let all_phis: Vec<f64> = Ladder::new(c.avgs.iter().map(|a| a.phi)).values().to_vec();
    let fits = c
        .input
        .find(&["fits_corrected"], &["observable", "a0", "q", "phiJ"]);
    let mut said: Vec<String> = Vec::new();
    let panels = Obs::BOTH
        .iter()
        .map(|&o| {
            let mut p = Panel::new(
                &o.letter(0),
                Axis::log(&gd_axis()),
                Axis::log(&format!("{}/{GD}^{{q}}", o.sym())),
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
                        o.letter(0),
                        o.sym(),
                        pm(q.0, q.1),
                        pm(pj.0, pj.1),
                        short_g(get("gdot_max").0),
                        fmt_num(get("x_max").0),
                    ));
                }
                None => said.push(format!(
                    "{} {}: q = {} from {}; no corrected fit of {} with verdict ok, so no dashed line",
                    o.letter(0),
                    o.sym(),
                    fmt_num(q),
                    c.crit.source,
                    o.sym()
                )),
            }
            // Largest φ first (top of the plot), each φ its colour on the
            // viridis scale over the φ drawn.
            for &f in &phis {
                for steady in [true, false] {
                    let mut pts: Vec<Pt> = c
                        .avgs
                        .iter()
                        .filter(|a| same(a.phi, f) && a.steady == steady)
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
                    if pts.is_empty() {
                        continue;
                    }
                    pts.sort_by(|a, b| a.x.total_cmp(&b.x));
                    let m = super::style::Mark {
                        color: phi_color(f, range),
                        shape: super::style::Shape::Circle,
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
            if let Some((_, (_, _, _, _, a0))) = fit {
                p.hlines.push((a0.exp(), Dash::Dashed));
                p.notes.push(format!("φ_{{J}} = {}", fmt_num(phi_j)));
                p.notes.push(format!("q = {}", fmt_num(q)));
                p.notes.push(format!("dashed: exp(a_{{0}}) = {}", fmt_num(a0.exp())));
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

/// The fit's verdict (issue 11's `verdict`); tables without it: `ok` when
/// converged, else `not_converged`.
/// A window that repeats an earlier window's point set (`same_points_as`)
/// reads `repeat`: the same fit, drawn once, at the earlier window.
fn verdicts(t: &Frame) -> Vec<String> {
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

fn is_ok(t: &Frame, i: usize) -> bool {
    verdicts(t).get(i).is_some_and(|v| v == "ok")
}

/// The verdict in words, for notes and captions.
fn verdict_words(v: &str) -> String {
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
fn chosen_window(t: &Frame, o: Obs) -> Option<(usize, String)> {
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
                o.sym(),
                verdict_words(&verdict[i])
            ),
        )
    })
}

fn scaled(c: &Ctx) -> Figure {
    let (window, campaigns) = c.fit_phi();
    let fits = c.input.find(
        &["fits_plain"],
        &["observable", "gdot_max", "x_max", "phiJ", "q", "inv_znu"],
    );
    let mut chosen_txt: Vec<String> = Vec::new();
    let panels: Vec<Panel> = Obs::BOTH
        .iter()
        .map(|&o| {
            let mut p = Panel::new(
                &o.letter(0),
                // δφ = φ − φ_J (caption): γ̇ before any subscript, as above.
                Axis::lin(&format!("x = δφ/{GD}^{{1/zν}}")),
                Axis::log(&format!("{}/{GD}^{{q}}", o.sym())),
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
                p.empty = Some(format!("no converged plain fit of {}", o.sym()));
                return p;
            };
            let ok = is_ok(t, i);
            let verdict = verdicts(t).get(i).cloned().unwrap_or_default();
            let get = |n: &str| val_err(t, i, n).unwrap_or((f64::NAN, f64::NAN));
            let (pj, q, z, gmax) = (get("phiJ"), get("q"), get("inv_znu"), get("gdot_max").0);
            let xmax = get("x_max").0;
            chosen_txt.push(format!(
                "({}) {}: {why} ({GD}_{{max}} = {}, x_{{max}} = {}{})",
                if o == Obs::P { 'a' } else { 'b' },
                o.sym(),
                short_g(gmax),
                fmt_num(xmax),
                if ok {
                    String::new()
                } else {
                    format!("; verdict: {}", verdict_words(&verdict))
                }
            ));
            let rows: Vec<Avg> = c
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
                format!("φ_{{J}} = {}", pm(pj.0, pj.1)),
                format!("q = {}", pm(q.0, q.1)),
                format!("1/zν = {}", pm(z.0, z.1)),
                format!("β = {}", pm(beta.0, beta.1)),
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

/// `n + 1` points of `f` on [lo, hi].
fn curve(lo: f64, hi: f64, n: u32, f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
    (0..=n)
        .map(|k| {
            let x = lo + (hi - lo) * f64::from(k) / f64::from(n);
            (x, f(x))
        })
        .collect()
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
fn window_fig(
    c: &Ctx,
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
        for &o in &Obs::BOTH {
            let log_y = param == "chi2_dof" && name == "fA4";
            let ylab = param_label(param);
            let mut p = Panel::new(
                &o.letter(r),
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
                        format!("no {} rows for {:?} in `{table}`", o.sym(), v).to_lowercase()
                    }
                    None => t
                        .reason()
                        .unwrap_or_else(|| format!("no {} rows in `{table}`", o.sym())),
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
            if r == 0 && o == Obs::P {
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
    o: Obs,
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
            o.sym(),
            param_label(param),
            if param == "chi2_dof" {
                fmt_num(v)
            } else {
                pm(v, e)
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
        o.sym()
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
                p.notes.push(format!("ω/z = {}", pm(w.0, w.1)));
                p.notes.push(format!("h_{{1}} = {}", pm(h1.0, h1.1)));
                caption.push_str(&format!(
                    " Red: the fit of Eq. (38), μ = h_{{1}} + h_{{2}} {GD}^{{ω/z}}, over the data's {GD} range. This run: \
                     ω/z = {} (paper: {}).",
                    pm(w.0, w.1),
                    paper::MU_GDOT_OMEGA_Z.printed
                ));
                p.legend = LegendAt::UpperLeft;
            }
        }
    }
    fig("sop-vs-gdot", caption, 1, vec![p])
}

/// The hard-core analysis' overall verdict: the `verdict` column or
/// metadata of the `hardcore` table (issue 11: "hard-core limit not
/// reached"), else `None`.
fn hardcore_verdict(input: &ReportInput) -> Option<String> {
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
    c: &Ctx,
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
        mark: super::style::Mark {
            color: BLACK,
            shape: super::style::Shape::Circle,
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
            p.notes.push(format!("φ_{{J}} = {}", pm(pj.0, pj.1)));
            p.notes.push(format!("{sym} = {}", pm(ex.0, ex.1)));
            if !ok {
                p.notes.push(format!("fit {status}: not a result"));
            }
            caption.push_str(&format!(
                " This run: φ_{{J}} = {}, {sym} = {} (paper: {paper}){}.",
                pm(pj.0, pj.1),
                pm(ex.0, ex.1),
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

fn finitesize(c: &Ctx) -> Figure {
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
    if let (Some(f), Some(n)) = (phi, c.main_n.filter(|n| n.is_finite()))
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
    let panels = Obs::BOTH
        .iter()
        .map(|&o| {
            let mut p = Panel::new(
                &o.letter(0),
                Axis::log(&gd_axis()),
                Axis::log(&format!("{}{}", o.sym(), stress_unit())),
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
                        let (v, e) = if o == Obs::P { (r.2, r.3) } else { (r.4, r.5) };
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

    /// A window-scan column with one window or none says so in a sentence
    /// (issue 12): which window, its value and verdict, or the commonest
    /// reason the fits failed.
    #[test]
    fn a_scan_with_one_window_or_none_gets_a_sentence() {
        let input = super::super::synthetic::campaign();
        let t = &input.tables["fits_plain"];
        let obs = t.strs("observable").expect("obs");
        let sel: Vec<usize> = (0..t.n_rows()).filter(|&i| obs[i] == "p").collect();
        assert!(sel.len() >= 3, "the synthetic scan has windows");
        let mut verdict = verdicts(t);
        for &i in &sel[1..] {
            verdict[i] = "not_converged".into();
        }
        let one = single_or_none(t, &sel, &verdict, "phiJ", Obs::P, sel.len() - 1);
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
        let none = single_or_none(t, &sel, &verdict, "phiJ", Obs::P, sel.len());
        assert!(
            none.starts_with(&format!("none of the {} windows of p converged", sel.len())),
            "{none}"
        );
        // Converged fits without the parameter: "gave a finite …".
        let all_ok = vec!["ok".to_string(); t.n_rows()];
        let missing = single_or_none(t, &sel, &all_ok, "no_such_param", Obs::P, 0);
        assert!(missing.contains("gave a finite"), "{missing}");
    }

    /// The dashed small-γ̇ limit belongs to the curves it overlays: drawn
    /// from the fit whose q scales them, it lies within 3× of the curve at
    /// the φ nearest that fit's φ_J at its smallest γ̇, whatever Table I
    /// says; scaled by another q (Table I's 0.133 against the fit's 0.38)
    /// the line sat 30× off at γ̇ = 10⁻⁶. A φ above φ_J is drawn.
    #[test]
    fn the_dashed_limit_is_drawn_from_the_fit_that_scales_the_data() {
        let mut input = super::super::synthetic::campaign();
        let t1 = input.tables.get_mut("table1").expect("table1");
        t1.push("q", super::super::frame::Column::F64(vec![0.133]));
        let c = Ctx::new(&input);
        let f = sogdotq(&c);
        let fits = &input.tables["fits_corrected"];
        for (o, p) in Obs::BOTH.iter().zip(&f.panels) {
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
            assert!(r > 1.0 / 3.0 && r < 3.0, "{}: curve/line = {r}", o.sym());
            assert!(p.series.iter().any(|s| phi(s) > pj), "a φ above φ_J");
        }
        assert!(f.caption.contains("q = 0.380"), "{}", f.caption);
        // The campaign's φ above its φ_J are drawn though the paper's range
        // ends below it.
        let v = phis_around(&[0.80, 0.838, 0.842, 0.846, 0.848, 0.86], 0.8463);
        assert_eq!(v, [0.848, 0.846, 0.842]);
    }

    /// Fig. params draws a contour at each x_max the campaign's fits use
    /// (the synthetic scans': 0.15, 0.2, 0.3, 0.4; it drew 0.2, 0.4 for
    /// every campaign) and its legend explains the hollow markers.
    #[test]
    fn params_contours_are_the_campaigns_x_max() {
        let input = super::super::synthetic::campaign();
        let c = Ctx::new(&input);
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
        let legend = crate::report::figure::legend_labels(p);
        assert!(legend.iter().any(|l| l == EXCLUDED_KEY), "{legend:?}");
        assert!(f.caption.contains("0.15, 0.2, 0.3, 0.4"), "{}", f.caption);
    }

    /// The hard-core figures draw only points in the hard-core limit (on a
    /// B_p plateau); a plateau point outside the fit's range has its own
    /// filled marker, not the hollow of an excluded point; the legend names
    /// plateau means, not one γ̇.
    #[test]
    fn hardcore_figures_draw_hard_core_points_with_one_meaning_per_marker() {
        let mut input = super::super::synthetic::campaign();
        let t = input.tables.get_mut("hardcore_points").expect("points");
        t.push(
            "selected",
            super::super::frame::Column::Bool(vec![false, true, true, true, false]),
        );
        let c = Ctx::new(&input);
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
            let legend = crate::report::figure::legend_labels(p);
            assert!(legend.iter().all(|l| !l.contains(GD)), "{name}: {legend:?}");
        }
    }

    #[test]
    fn chosen_window_prefers_the_papers_then_the_smallest_good_one() {
        let input = super::super::synthetic::campaign();
        let t = &input.tables["fits_plain"];
        let (i, why) = chosen_window(t, Obs::P).expect("a window");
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
        only_big.push("gdot_max", super::super::frame::Column::F64(g));
        let (j, why) = chosen_window(&only_big, Obs::Sigma).expect("a window");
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
            super::super::frame::Column::Str(vec!["implausible".into(); t.n_rows()]),
        );
        let (_, why) = chosen_window(&none_ok, Obs::P).expect("a window");
        assert!(
            why.contains("no fit of p is ok") && why.contains("implausible"),
            "{why}"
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
