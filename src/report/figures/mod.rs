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

mod averages;
mod finite_size;
pub mod forecast;
mod hardcore;
mod scaling;
mod windows;

use std::collections::BTreeMap;

use averages::{params, raw, sop};
use finite_size::finitesize;
use hardcore::hardcore_fig;
use scaling::{scaled, sogdotq, sop_vs_gdot};
use windows::{Variant, window_fig};

use super::frame::{Frame, StatePoint, fmt_num};
use super::input::ReportInput;
use super::plot::{Axis, Dash, Figure, LegendAt, Line, Panel, Pt, Series};
use super::plot::{extent, sci};
use super::style::{Ladder, hollow, phi_color, ramp_mark, same};
use plotters::style::RGBColor;

use crate::analysis::average::{Average, Observable, main_n, mu_with_err};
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

/// An observable's symbol in labels: `p`, `σ`.
fn sym(o: Observable) -> &'static str {
    match o {
        Observable::P => "p",
        Observable::Sigma => "σ",
    }
}

/// A panel's letter in a figure of two columns (p left, σ right): row 0
/// is (a), (b), row 1 (c), (d).
fn letter(o: Observable, row: usize) -> String {
    let i = 2 * row + usize::from(o == Observable::Sigma);
    let c = char::from(b'a' + u8::try_from(i % 26).unwrap_or(0));
    format!("({c})")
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
struct FigureData<'a> {
    input: &'a ReportInput,
    avgs: Vec<StatePoint>,
    avg_reason: Option<String>,
    main_n: Option<u64>,
    gdots: Ladder,
    crit: Crit,
}

fn col(f: &Frame, name: &str) -> Option<Vec<f64>> {
    f.f64s(name)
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
                phi_j_txt: plus_minus(p.0, p.1),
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

impl<'a> FigureData<'a> {
    fn new(input: &'a ReportInput) -> Self {
        let (all, avg_reason) = match input.table("averages") {
            None => (
                Vec::new(),
                Some("the store has no averages table".to_string()),
            ),
            Some(f) => match f.averages() {
                Ok(v) if v.is_empty() => (
                    v,
                    Some(f.reason().unwrap_or_else(|| "averages has no rows".into())),
                ),
                Ok(v) => (v, None),
                Err(e) => (Vec::new(), Some(e)),
            },
        };
        let rows: Vec<Average> = all.iter().map(|a| a.avg).collect();
        let main_n = main_n(&rows).filter(|&n| n > 0);
        let avgs: Vec<StatePoint> = match main_n {
            Some(n) => all.iter().copied().filter(|a| a.n == n).collect(),
            None => all.clone(),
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
        self.main_n.map_or(String::new(), |n| format!(" (N = {n})"))
    }

    /// One series per γ̇ (largest first), points sorted by φ.
    fn by_gdot(&self, rows: &[StatePoint], y: impl Fn(&StatePoint) -> (f64, f64)) -> Vec<Series> {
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
    fn by_gdot_xy(&self, rows: &[StatePoint], pt: impl Fn(&StatePoint) -> Pt) -> Vec<Series> {
        let mut out = Vec::new();
        for &g in self.gdots.values() {
            for steady in [true, false] {
                let mut pts: Vec<Pt> = rows
                    .iter()
                    .filter(|a| same(a.gdot, g) && a.usable() == steady)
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
        self.avgs.iter().filter(|a| !a.usable()).count()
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
pub fn plus_minus(v: f64, e: f64) -> String {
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
    let c = FigureData::new(input);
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

/// The caption's sentence on hollow state points (none: nothing said).
fn unsteady_sentence(c: &FigureData) -> String {
    match c.n_unsteady() {
        0 => String::new(),
        n => format!(
            " Hollow markers: the {n} state point{} that failed the steady-state (drift) test or whose blocking \
             found no error plateau (errors are lower bounds); they are shown, not used as results.",
            if n == 1 { "" } else { "s" }
        ),
    }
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
        assert_eq!(plus_minus(0.84323, 0.024178), "0.843 ± 0.024");
        assert_eq!(plus_minus(4.513162, 0.180526), "4.51 ± 0.18");
        assert_eq!(plus_minus(0.84335, 0.0001), "0.84335 ± 0.00010");
        assert_eq!(plus_minus(5.0, f64::NAN), "5");
    }

    #[test]
    fn every_paper_figure_is_built_once_in_order() {
        let figs = all(&ReportInput::default());
        let names: Vec<&str> = figs.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, NAMES);
        assert!(figs.iter().all(|f| !f.caption.is_empty()));
    }
}
