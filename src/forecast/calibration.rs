//! The calibration file: the noise model τ(φ, γ̇) and the reference shapes
//! of the scaling functions, fitted to measured runs (an averages CSV or a
//! store) and checked on held-out runs; shipped from the laptop campaign.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::analysis::average::{Average, Observable};
use crate::analysis::fit::model::{Corrected, DataPoint, Plain, ScalingModel};
use crate::analysis::forecast::noise::{self, NoiseModel, Run, TauModel};
use crate::analysis::forecast::refit::{self};
use crate::analysis::forecast::{Exponents, ForecastError};

use super::*;

/// One τ model as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TauFile {
    /// c₀, c₁ (ln γ̇), then x¹…x^d.
    pub coeffs: Vec<f64>,
    /// Their covariance, row-major.
    pub cov: Vec<f64>,
    /// Residual sd of ln τ at kept strain `strain_ref` (∝ 1/√γ_kept).
    pub scatter: f64,
    /// Kept strain of `scatter`.
    pub strain_ref: f64,
    /// Runs fitted.
    pub n_runs: usize,
    /// Calibrated x range.
    pub x_range: [f64; 2],
    /// Calibrated γ̇ range.
    pub gdot_range: [f64; 2],
    /// Calibrated N range.
    pub n_range: [u64; 2],
}

impl TauFile {
    fn of(t: &TauModel) -> Self {
        TauFile {
            coeffs: t.coeffs.clone(),
            cov: t.cov.clone(),
            scatter: t.scatter,
            strain_ref: t.strain_ref,
            n_runs: t.n_runs,
            x_range: [t.x_range.0, t.x_range.1],
            gdot_range: [t.gdot_range.0, t.gdot_range.1],
            n_range: [t.n_range.0, t.n_range.1],
        }
    }
    fn model(&self) -> TauModel {
        TauModel {
            coeffs: self.coeffs.clone(),
            cov: self.cov.clone(),
            scatter: self.scatter,
            strain_ref: self.strain_ref,
            n_runs: self.n_runs,
            x_range: (self.x_range[0], self.x_range[1]),
            gdot_range: (self.gdot_range[0], self.gdot_range[1]),
            n_range: (self.n_range[0], self.n_range[1]),
        }
    }
}

/// Reference scaling functions of one observable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeFile {
    /// Plain θ: φ_J, q, 1/zν, a₀…a₅.
    pub plain: Vec<f64>,
    /// Corrected θ: φ_J, q, 1/zν, ω/z, a₀…a₄, b₀…b₃.
    pub corrected: Vec<f64>,
    /// χ²/dof of the plain shape fit.
    pub plain_chi2_dof: f64,
    /// χ²/dof of the corrected shape fit.
    pub corrected_chi2_dof: f64,
    /// Runs the shapes were fitted to.
    pub n_points: usize,
}

/// Held-out validation of the noise model, recorded with the calibration:
/// calibrate on half of the reliable (steady, plateau) runs, predict the
/// other half.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValidationFile {
    /// The factor (1.5).
    pub factor: f64,
    /// Alternating halves of the reliable runs: predictions compared.
    pub compared: usize,
    /// Of those within the factor.
    pub within: usize,
    /// Fraction within.
    pub fraction: f64,
    /// The fraction the model's own per-run uncertainty expects within the
    /// factor (equal to `fraction` up to counting noise when that
    /// uncertainty is honest).
    pub expected: f64,
    /// The same calibration predicting the held-out half's runs that were
    /// *not* fitted (unsteady or without a plateau): fraction within, for
    /// the record (their errors are not measurements of the noise).
    pub fraction_excluded_runs: f64,
    /// Median |ln(predicted/measured)|.
    pub median_abs_ln: f64,
    /// Random halvings of the reliable runs: mean fraction within.
    pub random_mean: f64,
    /// Random halvings: smallest.
    pub random_min: f64,
    /// Random halvings: 10th percentile.
    pub random_p10: f64,
    /// Random halvings: median.
    pub random_median: f64,
    /// Random halvings: 90th percentile.
    pub random_p90: f64,
    /// Random halvings: largest.
    pub random_max: f64,
    /// Random halvings: mean expected fraction.
    pub random_expected: f64,
    /// Random halvings made.
    pub random_splits: usize,
    /// Fraction within the factor that the blocking error's own scatter
    /// at the fewest blocks a plateau has (16: 1/√30 = 0.183 in ln err)
    /// would allow a perfect model.
    pub blocking_floor_fraction: f64,
}

/// Runs the calibration left out, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExcludedFile {
    /// Failed the drift test after the trim (still relaxing): their error
    /// contains the drift. The fits leave these out too.
    pub not_steady: usize,
    /// Blocking without a plateau: their error is a lower bound.
    pub no_plateau: usize,
    /// Counted in both.
    pub both: usize,
}

/// Stated error over blocking error, the median over the calibration's
/// reliable rows, by how the averages stage states a row's error: a single
/// run's (its blocking error times the campaign's scatter/blocking ratio,
/// at least 1) and a pooled point's of three seeds or more (the larger of
/// the seeds' scatter and the blocking error of the mean). The noise model
/// predicts blocking errors; a forecast of the errors the fits will use
/// multiplies by these. 1 where the calibration had no such rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatedFile {
    /// Single runs, p.
    pub single_p: f64,
    /// Single runs, σ.
    pub single_sigma: f64,
    /// Rows pooled from this many seeds up are "pooled".
    pub pooled_min_seeds: u32,
    /// Pooled points, p.
    pub pooled_p: f64,
    /// Pooled points, σ.
    pub pooled_sigma: f64,
}

impl Default for StatedFile {
    fn default() -> Self {
        StatedFile {
            single_p: 1.0,
            single_sigma: 1.0,
            pooled_min_seeds: 3,
            pooled_p: 1.0,
            pooled_sigma: 1.0,
        }
    }
}

impl StatedFile {
    /// From the reliable rows of a calibration.
    fn of(runs: &[Run]) -> Self {
        let d = StatedFile::default();
        let median = |pooled: bool, k: usize| -> f64 {
            let m = crate::analysis::stats::median(
                runs.iter()
                    .filter(|r| r.reliable() && (r.seeds >= d.pooled_min_seeds) == pooled)
                    .map(|r| {
                        let blocking = if k == 0 {
                            r.average.p_err
                        } else {
                            r.average.sigma_err
                        };
                        r.stated[k] / blocking
                    })
                    .filter(|x| *x > 0.0),
            );
            if m.is_nan() { 1.0 } else { m }
        };
        StatedFile {
            single_p: median(false, 0),
            single_sigma: median(false, 1),
            pooled_min_seeds: d.pooled_min_seeds,
            pooled_p: median(true, 0),
            pooled_sigma: median(true, 1),
        }
    }

    /// The factor for a planned point of `seeds` runs, p (`sigma` false)
    /// or σ.
    #[must_use]
    pub fn factor(&self, seeds: u32, sigma: bool) -> f64 {
        match (seeds >= self.pooled_min_seeds, sigma) {
            (false, false) => self.single_p,
            (false, true) => self.single_sigma,
            (true, false) => self.pooled_p,
            (true, true) => self.pooled_sigma,
        }
    }
}

/// The calibration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Format version.
    pub version: u32,
    /// Where the runs came from.
    pub source: String,
    /// Rows read.
    pub runs: usize,
    /// Rows with a blocking plateau and steady, the ones fitted.
    pub reliable_runs: usize,
    /// The rows left out, by reason.
    pub excluded: ExcludedFile,
    /// Trim fraction: kept strain = (1 − trim)·strain.
    pub trim_fraction: f64,
    /// Degree of the polynomial in x.
    pub degree: usize,
    /// Reference exponents [φ_J, q, 1/zν, ω/z] (x is written with these).
    pub exponents: [f64; 4],
    /// τ of p.
    pub p: TauFile,
    /// τ of σ.
    pub sigma: TauFile,
    /// Reference shapes of p.
    pub shape_p: ShapeFile,
    /// Reference shapes of σ.
    pub shape_sigma: ShapeFile,
    /// Held-out validation.
    pub validation: ValidationFile,
    /// Stated over blocking errors (absent in a calibration made from
    /// single runs only: then 1).
    #[serde(default)]
    pub stated: StatedFile,
}

impl Calibration {
    /// The shipped calibration.
    ///
    /// # Errors
    /// Only if the shipped file is corrupt (a build problem).
    pub fn shipped() -> Result<Calibration, ForecastFileError> {
        Calibration::parse(SHIPPED, "shipped laptop_calibration.toml")
    }

    /// Parses calibration TOML; `path` names it in errors.
    ///
    /// # Errors
    /// Syntax, unknown or missing fields, wrong version.
    pub fn parse(text: &str, path: &str) -> Result<Calibration, ForecastFileError> {
        let c: Calibration = toml::from_str(text).map_err(|e| ForecastFileError::File {
            path: path.to_string(),
            reason: e.to_string().trim_end().to_string(),
        })?;
        if c.version != FILE_VERSION {
            return Err(ForecastFileError::File {
                path: path.to_string(),
                reason: format!(
                    "calibration format version {} (this program reads {FILE_VERSION})",
                    c.version
                ),
            });
        }
        let k = c.degree + 2;
        for (name, t) in [("p", &c.p), ("sigma", &c.sigma)] {
            if t.coeffs.len() != k || t.cov.len() != k * k {
                return Err(ForecastFileError::File {
                    path: path.to_string(),
                    reason: format!(
                        "[{name}]: {} coefficients and {} covariance entries for degree {} (need {k} and {})",
                        t.coeffs.len(),
                        t.cov.len(),
                        c.degree,
                        k * k
                    ),
                });
            }
        }
        for (name, s) in [("shape_p", &c.shape_p), ("shape_sigma", &c.shape_sigma)] {
            if s.plain.len() != Plain.n_params() || s.corrected.len() != Corrected.n_params() {
                return Err(ForecastFileError::File {
                    path: path.to_string(),
                    reason: format!(
                        "[{name}]: plain needs {} and corrected {} parameters",
                        Plain.n_params(),
                        Corrected.n_params()
                    ),
                });
            }
        }
        Ok(c)
    }

    /// TOML text (what `--write` stores).
    ///
    /// # Errors
    /// Never for a calibration this program made.
    pub fn to_toml(&self) -> Result<String, ForecastFileError> {
        let body = toml::to_string(self).map_err(|e| ForecastFileError::File {
            path: "calibration".into(),
            reason: e.to_string(),
        })?;
        Ok(format!(
            "# Noise model and reference shapes of `jamming forecast`.\n\
             # Regenerate: jamming forecast --calibrate <averages.csv | store dir> --write <this file>\n\
             # rel. error of a run = sqrt(tau/(N * strain_kept)),\n\
             # ln tau = coeffs . [1, ln gdot, x, x^2, ..., x^degree],  x = (phi - phiJ)/gdot^(1/znu);\n\
             # sd of ln tau for one run = scatter * sqrt(strain_ref/strain_kept) (plus the coefficients' cov).\n\
             # Fitted on the steady runs with a blocking plateau only ([excluded] counts the others).\n\n{body}"
        ))
    }

    /// The reference exponents.
    #[must_use]
    pub fn exponents(&self) -> Exponents {
        Exponents {
            phi_j: self.exponents[0],
            q: self.exponents[1],
            inv_znu: self.exponents[2],
            omega_z: self.exponents[3],
        }
    }

    /// The noise model.
    #[must_use]
    pub fn noise(&self) -> NoiseModel {
        NoiseModel {
            phi_j: self.exponents[0],
            inv_znu: self.exponents[2],
            degree: self.degree,
            p: self.p.model(),
            sigma: self.sigma.model(),
        }
    }

    pub(super) fn shape(&self, obs: Observable) -> &ShapeFile {
        match obs {
            Observable::P => &self.shape_p,
            Observable::Sigma => &self.shape_sigma,
        }
    }
}

/// Runs from an averages CSV (`reports/tables/averages.csv` or an import):
/// columns `phi,gdot,N,p,p_err,sigma,sigma_err,strain`; `plateau` and
/// `steady` mark reliable errors when present, else every row
/// counts as reliable. Kept strain = (1 − `trim`)·strain.
///
/// The noise model predicts a blocking error, so where the table has the
/// seed columns (`n_seeds`, `p_blocking_err`, `sigma_blocking_err`) those
/// are what it is calibrated on: a pooled point's stated `p_err` may be its
/// seeds' scatter (or a blocking error scaled by the campaign's
/// scatter/blocking ratio), which the model must not absorb, and the
/// blocking error of a mean of n seeds is that of one run n times as long,
/// so its kept strain is `strain` (the per-seed mean) times `n_seeds`.
///
/// # Errors
/// A missing column or a bad value, naming the file, line and column.
pub fn runs_from_csv(path: &Path, trim: f64) -> Result<Vec<Run>, ForecastFileError> {
    use crate::store::csv::{CsvText, averages_of};
    let csv = CsvText::read(path)?;
    let rows = averages_of(&csv)?;
    let strain = csv
        .numbers("strain")?
        .ok_or_else(|| ForecastFileError::MissingColumn {
            path: csv.path().to_string(),
            column: "strain".into(),
        })?;
    let plateau = csv.flags("plateau")?;
    let steady = csv.flags("steady")?;
    // The seed columns count where all three are present.
    let seeds = match (
        csv.numbers("n_seeds")?,
        csv.numbers("p_blocking_err")?,
        csv.numbers("sigma_blocking_err")?,
    ) {
        (Some(n), Some(p), Some(s)) => Some((n, p, s)),
        _ => None,
    };
    let mut runs = Vec::with_capacity(rows.len());
    for (r, average) in rows.into_iter().enumerate() {
        if strain[r] <= 0.0 {
            return Err(csv
                .bad_value(r, "strain", format!("{} must be > 0", strain[r]))
                .into());
        }
        let blocking = match &seeds {
            None => None,
            Some((n, p, s)) => {
                for (column, x) in [
                    ("n_seeds", n[r]),
                    ("p_blocking_err", p[r]),
                    ("sigma_blocking_err", s[r]),
                ] {
                    if x <= 0.0 {
                        return Err(csv.bad_value(r, column, format!("{x} must be > 0")).into());
                    }
                }
                if n[r].fract() != 0.0 {
                    return Err(csv
                        .bad_value(r, "n_seeds", format!("{} is not a positive integer", n[r]))
                        .into());
                }
                Some([p[r], s[r], n[r]])
            }
        };
        let flag = |f: &Option<Vec<bool>>| f.as_ref().is_none_or(|v| v[r]);
        runs.push(run_of(
            average,
            strain[r],
            blocking,
            trim,
            [flag(&plateau), flag(&steady)],
        ));
    }
    Ok(runs)
}

/// A calibration run from an averages row as its table states it, the
/// one rule every reader of averages (CSV, store, report) applies: where
/// the row has `[p_blocking_err, sigma_blocking_err, n_seeds]` with at
/// least one seed, those errors are the run's blocking ones and its kept
/// strain is the per-seed `strain` after the trim times the seeds (the
/// blocking error of a mean of n seeds is that of one run n times as
/// long); else the stated errors of one run. The stated errors are kept
/// beside them; `[plateau, steady]` its flags.
pub fn run_of(
    average: Average,
    strain: f64,
    blocking: Option<[f64; 3]>,
    trim: f64,
    [plateau, steady]: [bool; 2],
) -> Run {
    let [p_err, sigma_err, seeds] = match blocking {
        Some(b @ [_, _, n]) if n >= 1.0 => b,
        _ => [average.p_err, average.sigma_err, 1.0],
    };
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // a count ≥ 1
    Run {
        stated: [average.p_err, average.sigma_err],
        average: Average {
            p_err,
            sigma_err,
            ..average
        },
        strain_kept: (1.0 - trim) * strain * seeds,
        plateau,
        steady,
        seeds: seeds as u32,
    }
}

/// Runs from every `averages` table in a store (all campaigns it holds),
/// identical rows once.
///
/// # Errors
/// An unreadable store file, or a table without the needed columns.
pub fn runs_from_store(
    store: &crate::store::Store,
    trim: f64,
) -> Result<Vec<Run>, ForecastFileError> {
    let root = store.root().display().to_string();
    let file = |reason: String| ForecastFileError::File {
        path: root.clone(),
        reason,
    };
    let mut seen = std::collections::BTreeSet::new();
    let mut runs = Vec::new();
    for e in store.list().map_err(|e| file(e.to_string()))? {
        if e.stage != "averages"
            || e.path.file_name().and_then(|n| n.to_str()) != Some(&format!("{}.parquet", e.key))
        {
            continue;
        }
        let t = store
            .read_primary("averages", &e.key)
            .map_err(|err| file(err.to_string()))?;
        let table_error =
            |err: crate::store::TableError| file(format!("{}: {err}", e.path.display()));
        let rows = crate::pipeline::stages::averages_rows(&t).map_err(table_error)?;
        let strain = t.f64("strain").map_err(table_error)?;
        let flag = |c: &str| t.bool(c).ok();
        let (plateau, steady) = (flag("plateau"), flag("steady"));
        // As in `runs_from_csv`: blocking errors, and the seeds' summed
        // strain, where the table has them.
        let seeds = match (
            t.f64("p_blocking_err"),
            t.f64("sigma_blocking_err"),
            t.u64("n_seeds"),
        ) {
            (Ok(bp), Ok(bs), Ok(ns)) => Some((bp, bs, ns)),
            _ => None,
        };
        for (i, average) in rows.into_iter().enumerate() {
            let a = &average;
            let key =
                [a.phi, a.gdot, a.p, a.p_err, a.sigma, a.sigma_err, strain[i]].map(f64::to_bits);
            if !seen.insert((key, a.n)) {
                continue;
            }
            let ok = |f: Option<&[bool]>| f.is_none_or(|v| v[i]);
            #[allow(clippy::cast_precision_loss)] // a seed count
            let blocking = seeds.map(|(bp, bs, ns)| [bp[i], bs[i], ns[i] as f64]);
            runs.push(run_of(
                average,
                strain[i],
                blocking,
                trim,
                [ok(plateau), ok(steady)],
            ));
        }
    }
    if runs.is_empty() {
        return Err(file(
            "no averages table in the store (run a campaign first)".into(),
        ));
    }
    Ok(runs)
}

/// Points for the reference shape fit: reliable runs of `obs` with |x| ≤
/// [`REFERENCE_X_MAX`] at the reference exponents.
pub(super) fn shape_points(runs: &[Run], e: &Exponents, obs: Observable) -> Vec<DataPoint> {
    let mut pts: Vec<DataPoint> = runs
        .iter()
        .filter(|r| r.reliable() && e.x(r.average.phi, r.average.gdot).abs() <= REFERENCE_X_MAX)
        .map(|r| &r.average)
        .filter_map(|r| {
            let (y, err) = match obs {
                Observable::P => (r.p, r.p_err),
                Observable::Sigma => (r.sigma, r.sigma_err),
            };
            (y > 0.0 && err > 0.0 && y.is_finite() && err.is_finite()).then_some(DataPoint {
                phi: r.phi,
                gdot: r.gdot,
                y,
                err,
            })
        })
        .collect();
    crate::analysis::fit::model::sort_canonical(&mut pts);
    pts
}

/// Seed of the random halvings recorded with a calibration.
pub(super) const VALIDATION_SEED: u64 = 17;
/// Random halvings recorded with a calibration.
pub(super) const VALIDATION_SPLITS: usize = 200;

/// Calibrates the noise model and the reference shapes on `runs` (exponents:
/// the paper's Table I), and validates the noise model on held-out halves.
///
/// # Errors
/// Too few reliable runs or degenerate data, naming `source`.
pub fn calibrate(runs: &[Run], trim: f64, source: &str) -> Result<Calibration, ForecastFileError> {
    let e = Exponents::paper();
    let wrap = |err: ForecastError| ForecastFileError::Calibration {
        path: source.to_string(),
        source: err,
    };
    let degree = noise::DEFAULT_DEGREE;
    let model = NoiseModel::calibrate(runs, &e, degree).map_err(wrap)?;
    let mut shapes = Vec::new();
    for obs in Observable::ALL {
        let pts = shape_points(runs, &e, obs);
        let r = refit::reference(&e, &pts).ok_or_else(|| {
            wrap(ForecastError::Degenerate {
                observable: obs.name(),
                reason: format!(
                    "the reference scaling functions cannot be fitted to the {} runs with |x| <= {REFERENCE_X_MAX}",
                    pts.len()
                ),
            })
        })?;
        shapes.push(ShapeFile {
            plain: r.plain,
            corrected: r.corrected,
            plain_chi2_dof: r.plain_chi2_dof,
            corrected_chi2_dof: r.corrected_chi2_dof,
            n_points: r.n_points,
        });
    }
    let (a, b) = noise::reliable_halves(runs);
    let half = NoiseModel::calibrate(&a, &e, degree).map_err(wrap)?;
    let v = noise::validate(&half, &b, 1.5, true);
    // The other half's runs that were not fitted, predicted by the same half.
    let (_, b_all) = noise::halves(runs);
    let b_excluded: Vec<Run> = b_all.into_iter().filter(|r| !r.reliable()).collect();
    let v_excluded = noise::validate(&half, &b_excluded, 1.5, false);
    let spread = noise::random_halves(runs, &e, degree, 1.5, VALIDATION_SPLITS, VALIDATION_SEED)
        .map_err(wrap)?;
    let ex = noise::exclusions(runs);
    let shape_sigma = shapes.pop().unwrap_or_else(unreachable_shape);
    let shape_p = shapes.pop().unwrap_or_else(unreachable_shape);
    Ok(Calibration {
        version: FILE_VERSION,
        source: source.to_string(),
        runs: runs.len(),
        reliable_runs: ex.fitted,
        excluded: ExcludedFile {
            not_steady: ex.not_steady,
            no_plateau: ex.no_plateau,
            both: ex.both,
        },
        trim_fraction: trim,
        degree,
        exponents: [e.phi_j, e.q, e.inv_znu, e.omega_z],
        p: TauFile::of(&model.p),
        sigma: TauFile::of(&model.sigma),
        shape_p,
        shape_sigma,
        validation: ValidationFile {
            factor: 1.5,
            compared: v.compared,
            within: v.within,
            fraction: v.fraction,
            expected: v.expected,
            fraction_excluded_runs: v_excluded.fraction,
            median_abs_ln: v.median_abs_ln,
            random_mean: spread.mean,
            random_min: spread.min,
            random_p10: spread.p10,
            random_median: spread.median,
            random_p90: spread.p90,
            random_max: spread.max,
            random_expected: spread.expected_mean,
            random_splits: VALIDATION_SPLITS,
            blocking_floor_fraction: noise::within_probability(
                1.5f64.ln(),
                noise::blocking_error_scatter(crate::analysis::stats::MIN_PLATEAU_BLOCKS),
            ),
        },
        stated: StatedFile::of(runs),
    })
}

/// Both shapes are pushed above; this is never reached.
pub(super) fn unreachable_shape() -> ShapeFile {
    ShapeFile {
        plain: Vec::new(),
        corrected: Vec::new(),
        plain_chi2_dof: f64::NAN,
        corrected_chi2_dof: f64::NAN,
        n_points: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(seeds: u32, blocking: f64, stated: f64, steady: bool) -> Run {
        Run {
            average: Average {
                phi: 0.84,
                gdot: 1e-4,
                n: 512,
                p: 1.0,
                p_err: blocking,
                sigma: 1.0,
                sigma_err: blocking,
                mu: f64::NAN,
                mu_err: f64::NAN,
            },
            strain_kept: 4.0,
            plateau: true,
            steady,
            seeds,
            stated: [stated, 0.5 * stated],
        }
    }

    #[test]
    fn stated_factors_are_the_medians_of_each_kind_of_row() {
        let runs = [
            row(1, 0.1, 0.11, true),
            row(1, 0.1, 0.13, true),
            row(1, 0.1, 0.12, true),
            row(3, 0.1, 0.2, true),
            row(3, 0.1, 0.3, true),
            // Unreliable: its ratio (50) must not move the median.
            row(3, 0.1, 5.0, false),
        ];
        let s = StatedFile::of(&runs);
        // Medians of 1.1, 1.3, 1.2 and of 2, 3; σ's stated error is half.
        // Ratios of decimals: 1e-12 absorbs their rounding.
        assert!((s.single_p - 1.2).abs() < 1e-12, "{s:?}");
        assert!((s.single_sigma - 0.6).abs() < 1e-12, "{s:?}");
        assert!((s.pooled_p - 2.5).abs() < 1e-12, "{s:?}");
        assert!((s.factor(3, false) - 2.5).abs() < 1e-12);
        assert!((s.factor(2, true) - 0.6).abs() < 1e-12);
    }

    #[test]
    fn without_pooled_rows_the_pooled_factor_is_one() {
        // The deliberately wrong input: a table of single runs only cannot
        // say anything about pooled points, so their factor stays 1 (not the
        // single runs' 1.2).
        let runs = [row(1, 0.1, 0.12, true)];
        let s = StatedFile::of(&runs);
        assert!((s.single_p - 1.2).abs() < 1e-12);
        assert_eq!(s.pooled_p.to_bits(), 1f64.to_bits());
    }
}
