//! Stability audit: does a fitted parameter stay put as the window shrinks
//! towards the critical point? The paper's central lesson is that a good
//! χ²_dof and a nice collapse are not enough; parameters that keep moving with
//! γ̇_max are not the critical ones.
//!
//! Per (model, observable, parameter, x_max), over the `k` smallest γ̇_max
//! windows whose fit converged: a weighted straight line of the parameter
//! against log₁₀ γ̇_max gives the slope and its error; the drift is
//! |slope|/error. Windows are nested (a smaller γ̇_max uses a subset of the
//! larger one's data), so treating them as independent *overestimates* the
//! slope error: a reported drift is conservative, never inflated.

use super::row::{Estimate, FitRow};
use crate::average::Observable;

/// Audit controls.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct AuditSettings {
    /// How many of the smallest converged γ̇_max windows to use.
    pub k_smallest: usize,
    /// Fewer usable windows than this → `unresolved` (a slope from two
    /// points has no error of its own worth quoting).
    pub min_windows: usize,
    /// Drift (|slope|/error) above this → `drifting`. 3 keeps false alarms
    /// at ~0.3 % per row over the ~80 rows of a full audit.
    pub drift_sigma: f64,
    /// Parameters audited (fit parameter names or the derived `beta`, `y`,
    /// `omega_nu`); missing ones are skipped for models that lack them.
    #[cfg_attr(feature = "serde", serde(skip))]
    pub parameters: Vec<String>,
}

impl Default for AuditSettings {
    fn default() -> Self {
        AuditSettings {
            k_smallest: 4,
            min_windows: 3,
            drift_sigma: 3.0,
            parameters: ["phiJ", "q", "inv_znu", "beta", "y", "omega_z", "omega_nu"]
                .iter()
                .map(|s| (*s).to_owned())
                .collect(),
        }
    }
}

/// The audit's judgement of one parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Constant within errors over the smallest windows.
    Stable,
    /// Slope against log γ̇_max significantly nonzero.
    Drifting,
    /// Too few converged windows, or the parameter is not determined there.
    Unresolved,
}

impl Verdict {
    /// `stable`, `drifting`, `unresolved`.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Stable => "stable",
            Verdict::Drifting => "drifting",
            Verdict::Unresolved => "unresolved",
        }
    }
}

/// One row of `stability.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct StabilityRow {
    /// Model name (`plain`, `corrected`, …).
    pub model: String,
    /// Observable.
    pub observable: Observable,
    /// Parameter audited.
    pub parameter: String,
    /// x_max of the windows.
    pub x_max: f64,
    /// Windows used.
    pub n_windows: usize,
    /// Smallest γ̇_max used (NaN when none).
    pub gdot_max_min: f64,
    /// Largest γ̇_max used (NaN when none).
    pub gdot_max_max: f64,
    /// Weighted mean (weights 1/err²) over the windows used.
    pub mean: f64,
    /// Its error: the smallest single-window error, because nested windows
    /// cannot know more than the largest of them (the 1/√Σw of independent
    /// data would be too small) — or, when larger, the windows' scatter
    /// (sample sd about the mean). The scatter covers fits whose covariance
    /// errors are known to be too small: the corrected model's q and ω/z at
    /// 1 % noise have pulls of sd 1.9 and 2.6 (model nonlinearity), so their
    /// single-window errors alone would overstate agreement tests.
    pub mean_err: f64,
    /// Slope of the parameter per decade of γ̇_max.
    pub slope: f64,
    /// Its standard error (windows treated as independent; conservative).
    pub slope_err: f64,
    /// |slope| / slope_err.
    pub drift_sigma: f64,
    /// χ²/dof of the windows about their weighted mean (≫ 1: inconsistent).
    pub chi2_const: f64,
    /// (this − other observable)/√(err² + err²) for the same model,
    /// parameter and x_max; NaN when the other has no mean.
    pub p_sigma_diff: f64,
    /// The paper's narrower-φ-window check: the largest |change| of the
    /// parameter, in its error, when each window used is refitted on the
    /// middle of its φ range (NaN when no refit was available). ≤ 1: the
    /// narrower window leaves it unchanged within errors.
    pub narrow_sigma: f64,
    /// The verdict.
    pub verdict: Verdict,
    /// One sentence for the report.
    pub sentence: String,
}

/// What the audit needs of one fitted window: enough to rebuild it from a
/// stored table as well as from a [`FitRow`].
#[derive(Debug, Clone, PartialEq)]
pub struct AuditPoint {
    /// Model name.
    pub model: String,
    /// Observable.
    pub observable: Observable,
    /// γ̇_max of the window.
    pub gdot_max: f64,
    /// x_max of the window.
    pub x_max: f64,
    /// The `converged` column (fit converged, well conditioned, selection
    /// self-consistent).
    pub converged: bool,
    /// ω/z resolved, for models that have it.
    pub omega_resolved: Option<bool>,
    /// Parameter name → estimate, for every audited name the model has.
    pub values: Vec<(String, Estimate)>,
    /// The same from the fit on a narrower φ window (empty when not done,
    /// or when that refit is not a result).
    pub narrow: Vec<(String, Estimate)>,
    /// The narrower-φ refit was done but is not a result (implausible, not
    /// converged, not self-consistent): the check failed rather than was
    /// skipped, and the sentence says so.
    pub narrow_failed: bool,
}

impl AuditPoint {
    /// From a fitted row: its parameters plus the derived `beta`, `y`,
    /// `omega_nu` (errors through the full covariance).
    #[must_use]
    pub fn from_row(row: &FitRow) -> Self {
        // Failed windows keep the names with NaN, so a parameter whose every
        // window failed is still audited (as unresolved) rather than dropped.
        let nan = Estimate {
            value: f64::NAN,
            err: f64::NAN,
        };
        let names = &row.param_names;
        let mut values: Vec<(String, Estimate)> = names
            .iter()
            .map(|n| ((*n).to_owned(), row.param(n).unwrap_or(nan)))
            .collect();
        let has = |n: &str| names.contains(&n);
        if has("q") && has("inv_znu") {
            values.push(("beta".to_owned(), row.beta().unwrap_or(nan)));
            values.push(("y".to_owned(), row.y().unwrap_or(nan)));
        }
        if has("omega_z") && has("inv_znu") {
            values.push(("omega_nu".to_owned(), row.omega_nu().unwrap_or(nan)));
        }
        AuditPoint {
            model: row.model.clone(),
            observable: row.observable,
            gdot_max: row.gdot_max,
            x_max: row.x_max,
            converged: row.is_counted_result(),
            omega_resolved: row.omega_resolved,
            values,
            narrow: Vec::new(),
            narrow_failed: false,
        }
    }

    /// Adds the narrower-φ-window refit's values (see
    /// [`super::scan::narrow_refits`]).
    #[must_use]
    pub fn with_narrow(mut self, narrow: Option<&FitRow>) -> Self {
        match narrow {
            Some(n) if n.is_ok() => self.narrow = Self::from_row(n).values,
            Some(_) => self.narrow_failed = true,
            None => {}
        }
        self
    }

    fn get(&self, parameter: &str) -> Option<Estimate> {
        self.values
            .iter()
            .find(|(n, _)| n == parameter)
            .map(|(_, e)| *e)
    }

    /// |narrow − full| / full error, when the narrow refit has the value.
    fn narrow_shift(&self, parameter: &str, full: &Estimate) -> Option<f64> {
        let n = self.narrow.iter().find(|(k, _)| k == parameter)?.1;
        (n.value.is_finite() && full.err > 0.0).then(|| (n.value - full.value).abs() / full.err)
    }
}

/// Whether the window is usable for this parameter: converged, and for the
/// ω/z family also resolved; a parameter held fixed (error 0) is not audited.
fn usable(row: &AuditPoint, parameter: &str, e: &Estimate) -> bool {
    let omega = matches!(parameter, "omega_z" | "omega_nu");
    row.converged
        && e.value.is_finite()
        && e.err.is_finite()
        && e.err > 0.0
        && (!omega || row.omega_resolved == Some(true))
}

/// Rounds a value to the precision its error supports (two significant
/// digits of the error), e.g. `5.0 ± 0.4`, `0.84335 ± 0.00010`.
#[must_use]
pub fn format_pm(value: f64, err: f64) -> String {
    if !(err.is_finite() && err > 0.0) {
        return format!("{value:.4}");
    }
    let mag = err.log10().floor() as i32;
    let lead = err / 10f64.powi(mag);
    // Two significant digits when the error starts with 1 or 2, else one.
    let digits = if lead < 3.0 { 1 - mag } else { -mag };
    let d = usize::try_from(digits.max(0)).unwrap_or(0);
    format!("{value:.d$} ± {err:.d$}")
}

/// Audits every (model, observable, parameter, x_max) found in `rows`.
#[must_use]
pub fn audit(rows: &[FitRow], settings: &AuditSettings) -> Vec<StabilityRow> {
    let pts: Vec<AuditPoint> = rows.iter().map(AuditPoint::from_row).collect();
    audit_points(&pts, settings)
}

/// Audits every (model, observable, parameter, x_max) found in `rows`.
/// Output order: model, parameter (settings order), x_max, observable — so
/// the p and σ rows of one parameter sit together.
#[must_use]
pub fn audit_points(rows: &[AuditPoint], settings: &AuditSettings) -> Vec<StabilityRow> {
    let mut models: Vec<String> = rows.iter().map(|r| r.model.clone()).collect();
    models.sort();
    models.dedup();
    let mut xs: Vec<f64> = rows.iter().map(|r| r.x_max).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup_by(|a, b| a.to_bits() == b.to_bits());
    let mut out = Vec::new();
    for model in &models {
        for parameter in &settings.parameters {
            for &x_max in &xs {
                let mut pair: Vec<StabilityRow> = Vec::new();
                for obs in Observable::ALL {
                    let group: Vec<&AuditPoint> = rows
                        .iter()
                        .filter(|r| {
                            &r.model == model
                                && r.observable == obs
                                && r.x_max.to_bits() == x_max.to_bits()
                        })
                        .collect();
                    if group.is_empty() {
                        continue;
                    }
                    let has_param = group.iter().any(|r| r.get(parameter).is_some());
                    if !has_param {
                        continue;
                    }
                    pair.push(audit_one(model, obs, parameter, x_max, &group, settings));
                }
                if pair.len() == 2 {
                    let (a, b) = (&pair[0], &pair[1]);
                    let d = (a.mean - b.mean) / a.mean_err.hypot(b.mean_err);
                    pair[0].p_sigma_diff = d;
                    pair[1].p_sigma_diff = -d;
                    for (k, other) in [(0, Observable::Sigma), (1, Observable::P)] {
                        if d.is_finite() {
                            let s = if d.abs() <= 2.0 {
                                format!("; agrees with {} within {:.1}σ", other.name(), d.abs())
                            } else {
                                format!("; differs from {} by {:.1}σ", other.name(), d.abs())
                            };
                            pair[k].sentence.push_str(&s);
                        }
                    }
                }
                out.extend(pair);
            }
        }
    }
    out
}

fn audit_one(
    model: &str,
    obs: Observable,
    parameter: &str,
    x_max: f64,
    group: &[&AuditPoint],
    settings: &AuditSettings,
) -> StabilityRow {
    let mut used: Vec<(f64, Estimate, Option<f64>, bool)> = group
        .iter()
        .filter_map(|r| {
            let e = r.get(parameter)?;
            usable(r, parameter, &e).then(|| {
                (
                    r.gdot_max,
                    e,
                    r.narrow_shift(parameter, &e),
                    r.narrow_failed,
                )
            })
        })
        .collect();
    used.sort_by(|a, b| a.0.total_cmp(&b.0));
    used.truncate(settings.k_smallest);
    let narrow_failed = used.iter().filter(|u| u.3).count();
    let narrow_sigma = used
        .iter()
        .filter_map(|u| u.2)
        .fold(f64::NAN, |m, v| if m.is_nan() { v } else { m.max(v) });
    let pts: Vec<(f64, Estimate)> = used.iter().map(|u| (u.0, u.1)).collect();
    let n = pts.len();
    let nan = f64::NAN;
    let mut row = StabilityRow {
        model: model.to_owned(),
        observable: obs,
        parameter: parameter.to_owned(),
        x_max,
        n_windows: n,
        gdot_max_min: pts.first().map_or(nan, |p| p.0),
        gdot_max_max: pts.last().map_or(nan, |p| p.0),
        mean: nan,
        mean_err: nan,
        slope: nan,
        slope_err: nan,
        drift_sigma: nan,
        chi2_const: nan,
        p_sigma_diff: nan,
        narrow_sigma,
        verdict: Verdict::Unresolved,
        sentence: String::new(),
    };
    let head = format!("{parameter} from {} ({model}, x_max = {x_max})", obs.name());
    if n == 0 {
        row.sentence = format!("{head}: unresolved (no converged window)");
        return row;
    }
    let (mut sw, mut swx, mut swy, mut swxx, mut swxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (g, e) in &pts {
        let w = 1.0 / (e.err * e.err);
        let x = g.log10();
        sw += w;
        swx += w * x;
        swy += w * e.value;
        swxx += w * x * x;
        swxy += w * x * e.value;
    }
    row.mean = swy / sw;
    let min_err = pts.iter().map(|p| p.1.err).fold(f64::INFINITY, f64::min);
    row.mean_err = if n >= 2 {
        let ss: f64 = pts.iter().map(|(_, e)| (e.value - row.mean).powi(2)).sum();
        let scatter = (ss / (n - 1) as f64).sqrt();
        min_err.max(scatter)
    } else {
        min_err
    };
    if n >= 2 {
        let chi2: f64 = pts
            .iter()
            .map(|(_, e)| ((e.value - row.mean) / e.err).powi(2))
            .sum();
        let dof = (n - 1) as f64;
        row.chi2_const = chi2 / dof;
        let det = sw * swxx - swx * swx;
        if det > 0.0 {
            row.slope = (sw * swxy - swx * swy) / det;
            row.slope_err = (sw / det).sqrt();
            row.drift_sigma = row.slope.abs() / row.slope_err;
        }
    }
    let value = format_pm(row.mean, row.mean_err);
    let rel_unresolved = row.mean_err > row.mean.abs();
    if n < settings.min_windows || !row.drift_sigma.is_finite() {
        row.sentence = format!(
            "{head}: unresolved (only {n} converged window{} among the smallest)",
            if n == 1 { "" } else { "s" }
        );
    } else if row.drift_sigma > settings.drift_sigma {
        row.verdict = Verdict::Drifting;
        row.sentence = format!(
            "{head}: drifts by {:.1}σ ({:+.3e} per decade of γ̇_max) over the {n} smallest windows",
            row.drift_sigma, row.slope
        );
    } else if rel_unresolved {
        row.sentence = format!("{head}: unresolved ({value}, error exceeds the value)");
    } else {
        row.verdict = Verdict::Stable;
        row.sentence = format!("{head}: stable at {value} over the {n} smallest windows");
    }
    if row.narrow_sigma.is_finite() {
        let word = if row.narrow_sigma <= 1.0 {
            "unchanged"
        } else {
            "changed"
        };
        row.sentence.push_str(&format!(
            "; a narrower φ window leaves it {word} (at most {:.1}σ)",
            row.narrow_sigma
        ));
    }
    if narrow_failed > 0 {
        row.sentence.push_str(&format!(
            "; the narrower-φ refit is not a result in {narrow_failed} of the {n} windows used"
        ));
    }
    row
}
