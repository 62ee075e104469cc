//! Forecast before you spend: a campaign's predicted point errors and
//! Table I errors from its plan alone (`jamming forecast`,
//! `jamming run --dry-run --forecast`, the report's budget figure).
//!
//! The statistics live in `analysis::forecast` (noise model, Fisher
//! matrices, synthetic refits); this module connects them to the campaign
//! (`Config` → planned state points and fit windows), to the calibration
//! file (TOML, shipped from the committed laptop campaign and regenerable
//! with `jamming forecast --calibrate <averages.csv | store> --write <file>`)
//! and to tables.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::analysis::average::Observable;
use crate::analysis::fit::model::{Corrected, DataPoint, Plain, Role, ScalingModel};
use crate::analysis::forecast::fisher::{fisher, quantities, quantity_errors, window_points};
use crate::analysis::forecast::noise::{self, NoiseModel, Run, TauModel};
use crate::analysis::forecast::refit::{self, RefitCheck};
use crate::analysis::forecast::{
    Exponents, ForecastError, ForecastWindow, PAPER_TABLE_I, QUANTITIES,
};
use crate::pipeline::config::Config;
use crate::store::{Table, TableError};

/// The calibration shipped with the program: the committed laptop campaign
/// (`reports/tables/averages.csv`), made by
/// `jamming forecast --calibrate reports/tables/averages.csv --write src/forecast/laptop_calibration.toml`.
pub const SHIPPED: &str = include_str!("laptop_calibration.toml");

/// Reference shapes are fitted to runs with |x| ≤ this at the reference
/// exponents: the paper's windows reach x_max = 0.4; beyond ~1 the
/// exp-polynomial of degree 5 no longer describes the laptop data.
pub const REFERENCE_X_MAX: f64 = 1.0;

/// Draws per window for the refit check unless told otherwise ("a few
/// dozen"): the scatter is then known to ±15 %.
pub const DEFAULT_DRAWS: usize = 24;

/// Format version of the calibration file.
const FILE_VERSION: u32 = 2;

/// Errors of reading runs or a calibration; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ForecastFileError {
    /// Unreadable file or not the expected format.
    #[error("{path}: {reason}")]
    File {
        /// File.
        path: String,
        /// Why.
        reason: String,
    },
    /// A required column is missing.
    #[error(
        "{path}: line 1: missing column `{column}` (the calibration needs phi,gdot,N,p,p_err,sigma,sigma_err,strain; plateau and steady are used when present)"
    )]
    MissingColumn {
        /// File.
        path: String,
        /// Column.
        column: String,
    },
    /// One bad value.
    #[error("{path}: line {line}, column `{column}`: {reason}")]
    Value {
        /// File.
        path: String,
        /// 1-based line.
        line: usize,
        /// Column.
        column: String,
        /// Why.
        reason: String,
    },
    /// The runs cannot be calibrated.
    #[error("{path}: {source}")]
    Calibration {
        /// Where the runs came from.
        path: String,
        /// Why.
        source: ForecastError,
    },
    /// A bad option or setting.
    #[error("{field}: {reason}")]
    Setting {
        /// Option or settings field.
        field: String,
        /// Why.
        reason: String,
    },
}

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
            "# Noise model and reference shapes of `jamming forecast` (issue 17).\n\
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

    fn shape(&self, obs: Observable) -> &ShapeFile {
        match obs {
            Observable::P => &self.shape_p,
            Observable::Sigma => &self.shape_sigma,
        }
    }
}

fn parse_bool(s: &str) -> Option<bool> {
    match s.trim() {
        "true" | "True" | "TRUE" | "1" => Some(true),
        "false" | "False" | "FALSE" | "0" => Some(false),
        _ => None,
    }
}

/// Runs from an averages CSV (`reports/tables/averages.csv` or an import):
/// columns `phi,gdot,N,p,p_err,sigma,sigma_err,strain`; `plateau` and
/// `steady` (issue 10) mark reliable errors when present, else every row
/// counts as reliable. Kept strain = (1 − `trim`)·strain.
///
/// # Errors
/// A missing column or a bad value, naming the file, line and column.
pub fn runs_from_csv(path: &Path, trim: f64) -> Result<Vec<Run>, ForecastFileError> {
    use polars::prelude::*;
    let p = path.display().to_string();
    let file = |reason: String| ForecastFileError::File {
        path: p.clone(),
        reason,
    };
    let bytes = crate::store::read_bytes(path).map_err(|e| file(e.to_string()))?;
    let df = CsvReadOptions::default()
        .with_has_header(true)
        .with_infer_schema_length(Some(0))
        .into_reader_with_file_handle(std::io::Cursor::new(bytes))
        .finish()
        .map_err(|e| file(format!("not a readable CSV: {e}")))?;
    let text =
        |c: &str, required: bool| -> Result<Option<Vec<Option<String>>>, ForecastFileError> {
            match df.column(c) {
                Ok(col) => {
                    let s = col.str().map_err(|e| file(format!("column `{c}`: {e}")))?;
                    Ok(Some(s.iter().map(|v| v.map(str::to_string)).collect()))
                }
                Err(_) if required => Err(ForecastFileError::MissingColumn {
                    path: p.clone(),
                    column: c.to_string(),
                }),
                Err(_) => Ok(None),
            }
        };
    let names = [
        "phi",
        "gdot",
        "N",
        "p",
        "p_err",
        "sigma",
        "sigma_err",
        "strain",
    ];
    let mut cols = Vec::new();
    for c in names {
        cols.push(text(c, true)?.unwrap_or_default());
    }
    let plateau = text("plateau", false)?;
    let steady = text("steady", false)?;
    if df.height() == 0 {
        return Err(file("no data rows".into()));
    }
    let mut runs = Vec::with_capacity(df.height());
    for r in 0..df.height() {
        let line = r + 2;
        let bad = |column: &str, reason: String| ForecastFileError::Value {
            path: p.clone(),
            line,
            column: column.to_string(),
            reason,
        };
        let mut v = [0.0; 8];
        for (j, c) in names.iter().enumerate() {
            let s = cols[j][r].as_deref().map(str::trim).unwrap_or_default();
            let x: f64 = s
                .parse()
                .map_err(|_| bad(c, format!("`{s}` is not a number")))?;
            if !x.is_finite() {
                return Err(bad(c, format!("`{s}` is not finite")));
            }
            v[j] = x;
        }
        // Every value is finite here (checked above), so `<=` is the negation.
        if v[1] <= 0.0 {
            return Err(bad("gdot", format!("{} must be > 0", v[1])));
        }
        if !(v[2] >= 1.0 && v[2].fract() == 0.0) {
            return Err(bad("N", format!("{} is not a positive integer", v[2])));
        }
        if v[7] <= 0.0 {
            return Err(bad("strain", format!("{} must be > 0", v[7])));
        }
        let flag =
            |col: &Option<Vec<Option<String>>>, name: &str| -> Result<bool, ForecastFileError> {
                match col {
                    None => Ok(true),
                    Some(c) => {
                        let s = c[r].as_deref().unwrap_or_default();
                        parse_bool(s).ok_or_else(|| bad(name, format!("`{s}` is not true/false")))
                    }
                }
            };
        let (plateau, steady) = (flag(&plateau, "plateau")?, flag(&steady, "steady")?);
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // checked integer ≥ 1
        runs.push(Run {
            phi: v[0],
            gdot: v[1],
            n: v[2] as u64,
            p: v[3],
            p_err: v[4],
            sigma: v[5],
            sigma_err: v[6],
            strain_kept: (1.0 - trim) * v[7],
            plateau,
            steady,
        });
    }
    Ok(runs)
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
        let col = |c: &str| -> Result<Vec<f64>, ForecastFileError> {
            t.f64(c)
                .map(<[f64]>::to_vec)
                .map_err(|err| file(format!("{}: {err}", e.path.display())))
        };
        let (phi, gdot, p, pe, s, se, strain) = (
            col("phi")?,
            col("gdot")?,
            col("p")?,
            col("p_err")?,
            col("sigma")?,
            col("sigma_err")?,
            col("strain")?,
        );
        let n = t
            .u64("N")
            .map(<[u64]>::to_vec)
            .map_err(|err| file(format!("{}: {err}", e.path.display())))?;
        let flag = |c: &str| t.bool(c).ok().map(<[bool]>::to_vec);
        let plateau = flag("plateau");
        let steady = flag("steady");
        for i in 0..phi.len() {
            let key = [phi[i], gdot[i], p[i], pe[i], s[i], se[i], strain[i]].map(f64::to_bits);
            if !seen.insert((key, n[i])) {
                continue;
            }
            let ok = |f: &Option<Vec<bool>>| f.as_ref().is_none_or(|v| v[i]);
            runs.push(Run {
                phi: phi[i],
                gdot: gdot[i],
                n: n[i],
                p: p[i],
                p_err: pe[i],
                sigma: s[i],
                sigma_err: se[i],
                strain_kept: (1.0 - trim) * strain[i],
                plateau: ok(&plateau),
                steady: ok(&steady),
            });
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
fn shape_points(runs: &[Run], e: &Exponents, obs: Observable) -> Vec<DataPoint> {
    let mut pts: Vec<DataPoint> = runs
        .iter()
        .filter(|r| r.reliable() && e.x(r.phi, r.gdot).abs() <= REFERENCE_X_MAX)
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
const VALIDATION_SEED: u64 = 17;
/// Random halvings recorded with a calibration.
const VALIDATION_SPLITS: usize = 200;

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
    })
}

/// Both shapes are pushed above; this is never reached.
fn unreachable_shape() -> ShapeFile {
    ShapeFile {
        plain: Vec::new(),
        corrected: Vec::new(),
        plain_chi2_dof: f64::NAN,
        corrected_chi2_dof: f64::NAN,
        n_points: 0,
    }
}

/// A modified campaign, without editing the file.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Multiply every run's strain.
    pub strain_scale: f64,
    /// Drop the k lowest γ̇ of the campaign's ladder.
    pub drop_lowest: usize,
    /// Every chain at this N instead.
    pub n: Option<u64>,
}

impl Default for Variant {
    fn default() -> Self {
        Variant {
            strain_scale: 1.0,
            drop_lowest: 0,
            n: None,
        }
    }
}

impl Variant {
    /// `preset`, `strain ×2`, `drop 1 lowest γ̇`, `N = 4096`, combined with `, `.
    #[must_use]
    pub fn label(&self) -> String {
        let mut parts = Vec::new();
        if (self.strain_scale - 1.0).abs() > 1e-12 {
            parts.push(format!("strain ×{}", self.strain_scale));
        }
        if self.drop_lowest > 0 {
            parts.push(format!("drop {} lowest γ̇", self.drop_lowest));
        }
        if let Some(n) = self.n {
            parts.push(format!("N = {n}"));
        }
        if parts.is_empty() {
            "preset".into()
        } else {
            parts.join(", ")
        }
    }

    /// Range checks.
    ///
    /// # Errors
    /// A non-positive scale or N.
    pub fn check(&self) -> Result<(), ForecastFileError> {
        if !(self.strain_scale.is_finite() && self.strain_scale > 0.0) {
            return Err(ForecastFileError::Setting {
                field: "--scale-strain".into(),
                reason: format!("{} must be finite and > 0", self.strain_scale),
            });
        }
        if self.n == Some(0) {
            return Err(ForecastFileError::Setting {
                field: "--n".into(),
                reason: "must be > 0".into(),
            });
        }
        Ok(())
    }
}

/// One planned state point (seeds pooled).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planned {
    /// φ.
    pub phi: f64,
    /// γ̇.
    pub gdot: f64,
    /// N.
    pub n: u64,
    /// Kept strain summed over seeds.
    pub strain_kept: f64,
    /// Runs pooled (seeds).
    pub runs: u32,
    /// Particle-steps of those runs.
    pub particle_steps: f64,
}

/// The campaign's state points under `variant`, sorted by (φ, γ̇, N).
#[must_use]
pub fn planned(config: &Config, variant: &Variant) -> Vec<Planned> {
    let mut ladder: Vec<f64> = config
        .chains
        .iter()
        .flat_map(|c| c.runs.iter().map(|r| r.gdot))
        .collect();
    ladder.sort_by(f64::total_cmp);
    ladder.dedup();
    let dropped: Vec<f64> = ladder.iter().take(variant.drop_lowest).copied().collect();
    let keep = 1.0 - config.trim.fraction;
    let mut by: BTreeMap<(u64, u64, u64), Planned> = BTreeMap::new();
    for c in &config.chains {
        let n = variant.n.unwrap_or(c.n);
        for r in &c.runs {
            if dropped.iter().any(|d| d.to_bits() == r.gdot.to_bits()) {
                continue;
            }
            let strain = r.strain * variant.strain_scale;
            #[allow(clippy::cast_precision_loss)]
            let steps = (strain / (r.gdot * config.model.dt)).round() * n as f64;
            // Sort key: φ and γ̇ are positive, so their bit patterns order
            // like the values.
            let e = by
                .entry((c.phi.to_bits(), r.gdot.to_bits(), n))
                .or_insert(Planned {
                    phi: c.phi,
                    gdot: r.gdot,
                    n,
                    strain_kept: 0.0,
                    runs: 0,
                    particle_steps: 0.0,
                });
            e.strain_kept += keep * strain;
            e.runs += 1;
            e.particle_steps += steps;
        }
    }
    by.into_values().collect()
}

/// The fit windows of the campaign's `[fits]` (shared by both models).
///
/// # Errors
/// When `[fits]` lacks a field (a build whose settings were renamed).
pub fn windows(config: &Config) -> Result<Vec<ForecastWindow>, ForecastFileError> {
    let bad = |field: &str| ForecastFileError::Setting {
        field: format!("[fits].{field}"),
        reason: "missing or not a number (list)".into(),
    };
    let s = config
        .stage_settings
        .get("fits_plain")
        .ok_or_else(|| bad("(table)"))?;
    let num = |v: &toml::Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
    let list = |f: &str| -> Result<Vec<f64>, ForecastFileError> {
        s.get(f)
            .and_then(toml::Value::as_array)
            .ok_or_else(|| bad(f))?
            .iter()
            .map(|v| num(v).ok_or_else(|| bad(f)))
            .collect()
    };
    let one = |f: &str| s.get(f).and_then(num).ok_or_else(|| bad(f));
    let (g, x, lo, hi) = (
        list("gdot_max")?,
        list("x_max")?,
        one("phi_min")?,
        one("phi_max")?,
    );
    Ok(g.iter()
        .flat_map(|&gdot_max| {
            x.iter().map(move |&x_max| ForecastWindow {
                gdot_max,
                x_max,
                phi_min: lo,
                phi_max: hi,
            })
        })
        .collect())
}

/// The system size the campaign's scaling fits use: `[fits] n` (when the
/// plan has points there), or (0, the default) the main N of the planned points — the one with the most state
/// points, ties → the larger — as the fits stage picks it from the
/// averages. Other sizes belong to the finite-size stage and are not in any
/// fit window.
#[must_use]
pub fn fit_n(config: &Config, planned: &[Planned]) -> u64 {
    let set = config
        .stage_settings
        .get("fits_plain")
        .and_then(|s| s.get("n"))
        .and_then(toml::Value::as_integer)
        .and_then(|n| u64::try_from(n).ok())
        .unwrap_or(0);
    // A what-if at another N plans no point at the configured one.
    if set > 0 && planned.iter().any(|p| p.n == set) {
        return set;
    }
    main_n(planned)
}

/// The N with the most planned state points (ties → the larger); 0 for none.
#[must_use]
pub fn main_n(planned: &[Planned]) -> u64 {
    let mut count: BTreeMap<u64, usize> = BTreeMap::new();
    for p in planned {
        *count.entry(p.n).or_default() += 1;
    }
    count
        .into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(a.0.cmp(&b.0)))
        .map_or(0, |(n, _)| n)
}

/// Predicted errors at one planned point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointForecast {
    /// The point.
    pub planned: Planned,
    /// x at the reference exponents.
    pub x: f64,
    /// Reference value of p (corrected model).
    pub p: f64,
    /// Predicted relative error of p.
    pub p_rel: f64,
    /// Uncertainty of ln(p_rel).
    pub p_ln_sd: f64,
    /// Reference value of σ.
    pub sigma: f64,
    /// Predicted relative error of σ.
    pub sigma_rel: f64,
    /// Uncertainty of ln(sigma_rel).
    pub sigma_ln_sd: f64,
    /// Outside the calibrated (x, γ̇, N) range.
    pub extrapolated: bool,
}

/// The forecast of one window for one model and observable.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowForecast {
    /// `plain` or `corrected`.
    pub model: &'static str,
    /// Observable.
    pub observable: Observable,
    /// The window.
    pub window: ForecastWindow,
    /// Planned points it selects at the reference (at the fits' N).
    pub n_points: usize,
    /// Of those, how many the fits are expected to keep: `n_points` times
    /// the fraction of the calibration's runs that passed the steady-state
    /// check (the fits leave unsteady runs out; the errors here are those
    /// of all `n_points`, ×√(n_points/expected) for the expected subset).
    pub expected_fit_points: f64,
    /// Predicted errors, [`QUANTITIES`] order (`None`: not in this model,
    /// or no forecast).
    pub errors: Vec<Option<f64>>,
    /// Condition number of JᵀWJ.
    pub condition: f64,
    /// How nonlinear the fit is over its one-σ region: the largest Fisher
    /// error of an exponent (q, 1/zν, ω/z) times ln(γ̇_max/γ̇_min) of the
    /// window's points — the change of ln γ̇^{exponent} across the window
    /// when the exponent moves by one σ — or, if larger, the shift of x at
    /// the smallest γ̇ by one σ of φ_J, σ(φ_J)·γ̇_min^{−1/zν}, relative to
    /// the window's x_max. Well below 1 the model is linear
    /// over the errors and (JᵀWJ)⁻¹ is the fit's covariance; near or above
    /// ~½ the refit scatter departs from it (skewed, long-tailed ω/z and
    /// b₀…), and the refit check, not the Fisher error, is the forecast.
    pub nonlinearity: f64,
    /// Why there is no forecast, if none.
    pub failure: Option<String>,
    /// Synthetic-refit check, if made.
    pub check: Option<RefitCheck>,
}

/// What the plain fit of one window converges to when the truth is the
/// corrected reference (no noise): its expected drift with γ̇_max.
#[derive(Debug, Clone, PartialEq)]
pub struct DriftForecast {
    /// Observable.
    pub observable: Observable,
    /// The window.
    pub window: ForecastWindow,
    /// Points.
    pub n_points: usize,
    /// Expected plain estimates of φ_J, q, 1/zν, β, y (`None`: fit failed).
    pub expected: Vec<Option<f64>>,
    /// Their forecast errors (plain Fisher at the expected estimate).
    pub errors: Vec<Option<f64>>,
    /// Expected χ²_dof of the plain fit: 1 + misfit/dof.
    pub chi2_dof: f64,
}

/// A whole forecast.
#[derive(Debug, Clone, PartialEq)]
pub struct Forecast {
    /// The variant.
    pub variant: Variant,
    /// Core-hours of the whole campaign at the throughput given.
    pub core_hours: f64,
    /// Per planned point.
    pub points: Vec<PointForecast>,
    /// Per (model, observable, window).
    pub windows: Vec<WindowForecast>,
    /// Plain-fit drift per (observable, window).
    pub drift: Vec<DriftForecast>,
}

/// Options of one forecast.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Refit draws per window (0 = no check).
    pub draws: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// Particle-steps per core-second.
    pub throughput: f64,
    /// Refit-check every window; otherwise only the two ends of the grid
    /// (largest x_max at the largest and at the smallest γ̇_max), which
    /// keeps the laptop forecast under a second.
    pub check_all: bool,
    /// The N the fit windows take points of ([`fit_n`]); 0: the main N of
    /// the planned points.
    pub fit_n: u64,
}

impl Calibration {
    /// Fraction of the calibration's runs that passed the steady-state
    /// check: what a planned point's chance of entering the fits is taken
    /// to be (the laptop campaign: 106 of 118).
    #[must_use]
    pub fn steady_fraction(&self) -> f64 {
        if self.runs == 0 {
            return 1.0;
        }
        #[allow(clippy::cast_precision_loss)]
        let f = 1.0 - self.excluded.not_steady as f64 / self.runs as f64;
        f
    }
}

fn point_forecasts(cal: &Calibration, planned: &[Planned]) -> Vec<PointForecast> {
    let model = cal.noise();
    let e = cal.exponents();
    let mut g = vec![0.0; Corrected.n_params()];
    planned
        .iter()
        .map(|pl| {
            let pp = model.predict(Observable::P, pl.phi, pl.gdot, pl.n, pl.strain_kept);
            let ps = model.predict(Observable::Sigma, pl.phi, pl.gdot, pl.n, pl.strain_kept);
            PointForecast {
                planned: *pl,
                x: e.x(pl.phi, pl.gdot),
                p: Corrected.eval(&cal.shape_p.corrected, pl.phi, pl.gdot, &mut g),
                p_rel: pp.rel,
                p_ln_sd: pp.ln_sd,
                sigma: Corrected.eval(&cal.shape_sigma.corrected, pl.phi, pl.gdot, &mut g),
                sigma_rel: ps.rel,
                sigma_ln_sd: ps.ln_sd,
                extrapolated: pp.extrapolated || ps.extrapolated,
            }
        })
        .collect()
}

/// Data points of a model at its reference: value f(θ), error rel·f(θ).
fn model_points<M: ScalingModel>(
    m: &M,
    theta: &[f64],
    pts: &[PointForecast],
    obs: Observable,
) -> Vec<DataPoint> {
    let mut g = vec![0.0; m.n_params()];
    let mut out: Vec<DataPoint> = pts
        .iter()
        .map(|p| {
            let y = m.eval(theta, p.planned.phi, p.planned.gdot, &mut g);
            let rel = match obs {
                Observable::P => p.p_rel,
                Observable::Sigma => p.sigma_rel,
            };
            DataPoint {
                phi: p.planned.phi,
                gdot: p.planned.gdot,
                y,
                err: rel * y,
            }
        })
        .filter(|d| d.y.is_finite() && d.err.is_finite() && d.err > 0.0)
        .collect();
    crate::analysis::fit::model::sort_canonical(&mut out);
    out
}

#[allow(clippy::too_many_arguments)]
fn window_forecast<M: ScalingModel>(
    m: &M,
    theta: &[f64],
    all: &[DataPoint],
    obs: Observable,
    w: &ForecastWindow,
    draws: usize,
    seed: u64,
    keep: f64,
) -> WindowForecast {
    let sel = window_points(m, theta, all, w);
    #[allow(clippy::cast_precision_loss)]
    let expected_fit_points = keep * sel.len() as f64;
    let base = WindowForecast {
        model: m.name(),
        observable: obs,
        window: *w,
        n_points: sel.len(),
        expected_fit_points,
        errors: vec![None; QUANTITIES.len()],
        condition: f64::NAN,
        nonlinearity: f64::NAN,
        failure: None,
        check: None,
    };
    let (g_lo, g_hi) = sel.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), p| {
        (lo.min(p.gdot), hi.max(p.gdot))
    });
    match fisher(m, theta, &sel) {
        Ok(f) => {
            let errors = quantity_errors(m, theta, &f);
            // q, 1/zν, ω/z: the exponents, in the model as γ̇^q, γ̇^{−1/zν}
            // (inside x) and γ̇^{ω/z}; φ_J shifts x by σ·γ̇^{−1/zν}, most at
            // the smallest γ̇, against the window's x extent.
            let worst = [1usize, 2, 5]
                .iter()
                .filter_map(|&k| errors[k])
                .fold(0.0f64, f64::max);
            let inv_znu = m.index(Role::InvZnu).map_or(f64::NAN, |i| theta[i]);
            let shift = errors[0].unwrap_or(f64::NAN) * (-inv_znu * g_lo.ln()).exp() / w.x_max;
            WindowForecast {
                nonlinearity: (worst * (g_hi / g_lo).ln()).max(shift),
                errors,
                condition: f.condition,
                check: (draws > 0).then(|| refit::check(m, theta, &sel, &f, draws, seed)),
                ..base
            }
        }
        Err(e) => WindowForecast {
            failure: Some(e.to_string()),
            ..base
        },
    }
}

/// The forecast of `planned` (from [`planned`]) over `windows`.
#[must_use]
pub fn forecast(
    cal: &Calibration,
    variant: &Variant,
    planned: &[Planned],
    windows: &[ForecastWindow],
    opts: &Options,
) -> Forecast {
    use rayon::prelude::*;
    let points = point_forecasts(cal, planned);
    let n_fit = if opts.fit_n > 0 {
        opts.fit_n
    } else {
        main_n(planned)
    };
    let fit_points: Vec<PointForecast> = points
        .iter()
        .filter(|p| p.planned.n == n_fit)
        .copied()
        .collect();
    let keep = cal.steady_fraction();
    let mut jobs = Vec::new();
    for obs in Observable::ALL {
        for (wi, w) in windows.iter().enumerate() {
            for corrected in [false, true] {
                jobs.push((obs, wi, *w, corrected));
            }
        }
    }
    let per_obs: Vec<(Observable, Vec<DataPoint>, Vec<DataPoint>)> = Observable::ALL
        .iter()
        .map(|&obs| {
            let s = cal.shape(obs);
            (
                obs,
                model_points(&Plain, &s.plain, &fit_points, obs),
                model_points(&Corrected, &s.corrected, &fit_points, obs),
            )
        })
        .collect();
    let find = |obs: Observable| {
        per_obs
            .iter()
            .find(|(o, _, _)| *o == obs)
            .map(|(_, p, c)| (p, c))
    };
    let x_top = windows
        .iter()
        .map(|w| w.x_max)
        .fold(f64::NEG_INFINITY, f64::max);
    let g_hi = windows
        .iter()
        .map(|w| w.gdot_max)
        .fold(f64::NEG_INFINITY, f64::max);
    let g_lo = windows
        .iter()
        .map(|w| w.gdot_max)
        .fold(f64::INFINITY, f64::min);
    let checked = |w: &ForecastWindow| {
        opts.check_all
            || (w.x_max.to_bits() == x_top.to_bits()
                && (w.gdot_max.to_bits() == g_hi.to_bits()
                    || w.gdot_max.to_bits() == g_lo.to_bits()))
    };
    let windows_out: Vec<WindowForecast> = jobs
        .par_iter()
        .filter_map(|&(obs, wi, w, corrected)| {
            let (pp, cp) = find(obs)?;
            let s = cal.shape(obs);
            let draws = if checked(&w) { opts.draws } else { 0 };
            // One seed per (observable, window, model): reproducible and
            // independent of the thread count.
            let seed = opts
                .seed
                .wrapping_add(1_000_000 * u64::from(obs == Observable::Sigma))
                .wrapping_add(10_000 * wi as u64)
                .wrapping_add(u64::from(corrected) * 5_000);
            Some(if corrected {
                window_forecast(&Corrected, &s.corrected, cp, obs, &w, draws, seed, keep)
            } else {
                window_forecast(&Plain, &s.plain, pp, obs, &w, draws, seed, keep)
            })
        })
        .collect();
    let drift = windows
        .iter()
        .flat_map(|w| Observable::ALL.map(|o| (o, *w)))
        .collect::<Vec<_>>()
        .par_iter()
        .filter_map(|&(obs, w)| {
            let (_, cp) = find(obs)?;
            let s = cal.shape(obs);
            // The corrected truth's points, selected with the plain
            // reference's x (the same exponents).
            let sel = window_points(&Plain, &s.plain, cp, &w);
            let sol = refit::plain_on_corrected(&s.corrected, &s.plain, &sel);
            let (expected, errors, chi2_dof) = match &sol {
                Some(sol) => {
                    let vals: Vec<Option<f64>> = quantities(&Plain, &sol.params)
                        .into_iter()
                        .take(5)
                        .map(|q| q.map(|(v, _)| v))
                        .collect();
                    let errs = fisher(&Plain, &sol.params, &sel)
                        .map(|f| {
                            quantity_errors(&Plain, &sol.params, &f)
                                .into_iter()
                                .take(5)
                                .collect()
                        })
                        .unwrap_or_else(|_| vec![None; 5]);
                    #[allow(clippy::cast_precision_loss)]
                    let dof = sel.len().saturating_sub(Plain.n_params()).max(1) as f64;
                    (vals, errs, 1.0 + sol.chi2 / dof)
                }
                None => (vec![None; 5], vec![None; 5], f64::NAN),
            };
            Some(DriftForecast {
                observable: obs,
                window: w,
                n_points: sel.len(),
                expected,
                errors,
                chi2_dof,
            })
        })
        .collect();
    let steps: f64 = planned.iter().map(|p| p.particle_steps).sum();
    Forecast {
        variant: variant.clone(),
        core_hours: steps / opts.throughput / 3600.0,
        points,
        windows: windows_out,
        drift,
    }
}

/// Plain-fit drift of one quantity from the largest to the smallest
/// γ̇_max (at one x_max), in units of the smallest window's error.
#[derive(Debug, Clone, PartialEq)]
pub struct DriftSummary {
    /// Observable.
    pub observable: Observable,
    /// x_max.
    pub x_max: f64,
    /// Quantity (φ_J, q, 1/zν, β, y).
    pub quantity: &'static str,
    /// Largest γ̇_max.
    pub gdot_hi: f64,
    /// Smallest γ̇_max with an estimate.
    pub gdot_lo: f64,
    /// Expected estimate at the largest γ̇_max minus that at the smallest.
    pub drift: f64,
    /// Forecast error at the smallest γ̇_max.
    pub err: f64,
}

impl DriftSummary {
    /// |drift| / err: above 1 the drift exceeds the errors.
    #[must_use]
    pub fn ratio(&self) -> f64 {
        (self.drift / self.err).abs()
    }
}

/// The drift of every quantity per (observable, x_max).
#[must_use]
pub fn drift_summary(f: &Forecast) -> Vec<DriftSummary> {
    let mut out = Vec::new();
    let mut xs: Vec<f64> = f.drift.iter().map(|d| d.window.x_max).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    for obs in Observable::ALL {
        for &x in &xs {
            let mut rows: Vec<&DriftForecast> = f
                .drift
                .iter()
                .filter(|d| d.observable == obs && d.window.x_max.to_bits() == x.to_bits())
                .collect();
            rows.sort_by(|a, b| b.window.gdot_max.total_cmp(&a.window.gdot_max));
            for (k, name) in QUANTITIES.iter().enumerate().take(5) {
                let with: Vec<(&DriftForecast, f64, f64)> = rows
                    .iter()
                    .filter_map(|r| match (r.expected[k], r.errors[k]) {
                        (Some(v), Some(e)) => Some((*r, v, e)),
                        _ => None,
                    })
                    .collect();
                if let (Some(hi), Some(lo)) = (with.first(), with.last())
                    && with.len() >= 2
                {
                    out.push(DriftSummary {
                        observable: obs,
                        x_max: x,
                        quantity: name,
                        gdot_hi: hi.0.window.gdot_max,
                        gdot_lo: lo.0.window.gdot_max,
                        drift: hi.1 - lo.1,
                        err: lo.2,
                    });
                }
            }
        }
    }
    out
}

fn opt(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

/// Table `forecast_points`: predicted errors per planned state point.
///
/// # Errors
/// Never for consistent columns.
pub fn points_table(f: &Forecast) -> Result<Table, TableError> {
    let p = &f.points;
    let col = |g: &dyn Fn(&PointForecast) -> f64| p.iter().map(g).collect::<Vec<f64>>();
    let t = Table::new("forecast_points")
        .with_f64("phi", "1", "packing fraction", col(&|r| r.planned.phi))?
        .with_f64("gdot", "1/tau_e", "strain rate", col(&|r| r.planned.gdot))?
        .with_u64(
            "N",
            "1",
            "particles",
            p.iter().map(|r| r.planned.n).collect(),
        )?
        .with_f64(
            "strain_kept",
            "1",
            "strain averaged over (after the trim, seeds summed)",
            col(&|r| r.planned.strain_kept),
        )?
        .with_f64(
            "x",
            "1",
            "(φ − φ_J)/γ̇^{1/zν} at the reference exponents",
            col(&|r| r.x),
        )?
        .with_f64(
            "p",
            "k_e/d_s",
            "reference p (corrected model)",
            col(&|r| r.p),
        )?
        .with_f64(
            "p_err",
            "k_e/d_s",
            "predicted blocking error of p",
            col(&|r| r.p * r.p_rel),
        )?
        .with_f64(
            "p_rel_err",
            "1",
            "predicted relative error of p",
            col(&|r| r.p_rel),
        )?
        .with_f64(
            "p_factor",
            "1",
            "one-σ uncertainty factor of the predicted p error: exp(sd of its ln)",
            col(&|r| r.p_ln_sd.exp()),
        )?
        .with_f64(
            "sigma",
            "k_e/d_s",
            "reference σ (corrected model)",
            col(&|r| r.sigma),
        )?
        .with_f64(
            "sigma_err",
            "k_e/d_s",
            "predicted blocking error of σ",
            col(&|r| r.sigma * r.sigma_rel),
        )?
        .with_f64(
            "sigma_rel_err",
            "1",
            "predicted relative error of σ",
            col(&|r| r.sigma_rel),
        )?
        .with_f64(
            "sigma_factor",
            "1",
            "one-σ uncertainty factor of the predicted σ error",
            col(&|r| r.sigma_ln_sd.exp()),
        )?
        .with_bool(
            "extrapolated",
            "",
            "outside the calibrated x, γ̇ or N range (τ frozen at the x edge, power law in γ̇)",
            p.iter().map(|r| r.extrapolated).collect(),
        )?;
    Ok(t.with_meta("variant", f.variant.label()))
}

/// Table `forecast_table1`: predicted Table I errors per window and model,
/// with the synthetic-refit scatter beside them.
///
/// # Errors
/// Never for consistent columns.
pub fn windows_table(f: &Forecast) -> Result<Table, TableError> {
    let w = &f.windows;
    let mut t = Table::new("forecast_table1")
        .with_str(
            "model",
            "",
            "plain or corrected",
            w.iter().map(|r| r.model.to_string()).collect(),
        )?
        .with_str(
            "observable",
            "",
            "p or sigma",
            w.iter().map(|r| r.observable.name().to_string()).collect(),
        )?
        .with_f64(
            "gdot_max",
            "1/tau_e",
            "window: γ̇ ≤ gdot_max",
            w.iter().map(|r| r.window.gdot_max).collect(),
        )?
        .with_f64(
            "x_max",
            "1",
            "window: |x| ≤ x_max at the reference",
            w.iter().map(|r| r.window.x_max).collect(),
        )?
        .with_u64(
            "n_points",
            "1",
            "planned points in the window (at the fits' N)",
            w.iter().map(|r| r.n_points as u64).collect(),
        )?
        .with_f64(
            "expected_fit_points",
            "1",
            "of those, expected to pass the steady-state check (the fraction of the calibration's runs that did)",
            w.iter().map(|r| r.expected_fit_points).collect(),
        )?
        .with_f64(
            "condition",
            "1",
            "condition number of JᵀWJ",
            w.iter().map(|r| r.condition).collect(),
        )?
        .with_f64(
            "nonlinearity",
            "1",
            "max of: largest Fisher error of q, 1/zν, ω/z times ln(γ̇_max/γ̇_min) of the window; σ(φ_J)·γ̇_min^(−1/zν)/x_max. ≪ 1: linear regime, Fisher = fit covariance",
            w.iter().map(|r| r.nonlinearity).collect(),
        )?;
    for (k, q) in QUANTITIES.iter().enumerate() {
        t = t.with_f64(
            &format!("{q}_err"),
            "1",
            &format!("forecast error of {q} (Fisher)"),
            w.iter().map(|r| opt(r.errors[k])).collect(),
        )?;
    }
    for (k, q) in QUANTITIES.iter().enumerate() {
        t = t.with_f64(
            &format!("{q}_refit"),
            "1",
            &format!("scatter of {q} over synthetic refits"),
            w.iter()
                .map(|r| r.check.as_ref().map_or(f64::NAN, |c| opt(c.scatter[k])))
                .collect(),
        )?;
    }
    for (k, q) in QUANTITIES.iter().enumerate() {
        t = t.with_f64(
            &format!("{q}_refit_robust"),
            "1",
            &format!(
                "robust scatter of {q} over the refits, 1.4826·MAD (differs from {q}_refit where refits have tails)"
            ),
            w.iter()
                .map(|r| r.check.as_ref().map_or(f64::NAN, |c| opt(c.robust[k])))
                .collect(),
        )?;
    }
    t = t
        .with_u64(
            "draws",
            "1",
            "synthetic draws refitted (0 = no check)",
            w.iter()
                .map(|r| r.check.as_ref().map_or(0, |c| c.draws as u64))
                .collect(),
        )?
        .with_u64(
            "refits_converged",
            "1",
            "refits that converged",
            w.iter()
                .map(|r| r.check.as_ref().map_or(0, |c| c.converged as u64))
                .collect(),
        )?
        .with_str(
            "reason",
            "",
            "why a window has no forecast (empty: it has one)",
            w.iter()
                .map(|r| r.failure.clone().unwrap_or_default())
                .collect(),
        )?;
    Ok(t.with_meta("variant", f.variant.label()))
}

/// Table `forecast_drift`: expected plain-fit estimates per window when the
/// truth is the corrected reference.
///
/// # Errors
/// Never for consistent columns.
pub fn drift_table(f: &Forecast) -> Result<Table, TableError> {
    let d = &f.drift;
    let mut t = Table::new("forecast_drift")
        .with_str(
            "observable",
            "",
            "p or sigma",
            d.iter().map(|r| r.observable.name().to_string()).collect(),
        )?
        .with_f64(
            "gdot_max",
            "1/tau_e",
            "window: γ̇ ≤ gdot_max",
            d.iter().map(|r| r.window.gdot_max).collect(),
        )?
        .with_f64(
            "x_max",
            "1",
            "window: |x| ≤ x_max",
            d.iter().map(|r| r.window.x_max).collect(),
        )?
        .with_u64(
            "n_points",
            "1",
            "points",
            d.iter().map(|r| r.n_points as u64).collect(),
        )?
        .with_f64(
            "chi2_dof",
            "1",
            "expected χ²_dof of the plain fit (1 + misfit of the correction)",
            d.iter().map(|r| r.chi2_dof).collect(),
        )?;
    for (k, q) in QUANTITIES.iter().enumerate().take(5) {
        t = t
            .with_f64(
                q,
                "1",
                &format!("expected plain estimate of {q}"),
                d.iter().map(|r| opt(r.expected[k])).collect(),
            )?
            .with_f64(
                &format!("{q}_err"),
                "1",
                &format!("forecast error of {q}"),
                d.iter().map(|r| opt(r.errors[k])).collect(),
            )?;
    }
    Ok(t.with_meta("variant", f.variant.label()))
}

/// The smallest forecast error of quantity `k` over the windows of one
/// model and observable (the best any window of the grid gives).
#[must_use]
pub fn best_error(f: &Forecast, model: &str, obs: Observable, k: usize) -> Option<f64> {
    f.windows
        .iter()
        .filter(|w| w.model == model && w.observable == obs)
        .filter_map(|w| w.errors[k])
        .filter(|e| e.is_finite())
        .min_by(f64::total_cmp)
}

/// The variants of the budget figure: the preset, strains ×¼…×4, N ÷4…×4,
/// the lowest one or two γ̇ dropped.
#[must_use]
pub fn budget_variants(config: &Config) -> Vec<(String, Variant)> {
    let main_n = config.chains.iter().map(|c| c.n).max().unwrap_or(1);
    let mut v = vec![("preset".to_string(), Variant::default())];
    for s in [0.25, 0.5, 2.0, 4.0] {
        v.push((
            "strain".into(),
            Variant {
                strain_scale: s,
                ..Variant::default()
            },
        ));
    }
    for k in [1, 2] {
        v.push((
            "drop lowest γ̇".into(),
            Variant {
                drop_lowest: k,
                ..Variant::default()
            },
        ));
    }
    for m in [4u64, 16] {
        if main_n / m >= 16 {
            v.push((
                "N".into(),
                Variant {
                    n: Some(main_n / m),
                    ..Variant::default()
                },
            ));
        }
    }
    v.push((
        "N".into(),
        Variant {
            n: Some(main_n * 4),
            ..Variant::default()
        },
    ));
    v
}

/// Table `forecast_budget`: per variant its cost and the best forecast
/// errors of β and ω/z (Fisher only, no refits: this is the cheap scan).
///
/// # Errors
/// When the campaign has no fit windows or no chains.
pub fn budget_table(
    cal: &Calibration,
    config: &Config,
    throughput: f64,
) -> Result<Table, ForecastFileError> {
    let ws = windows(config)?;
    if config.chains.is_empty() {
        return Err(ForecastFileError::Setting {
            field: "[campaign]".into(),
            reason: "no planned simulations (an imported campaign has nothing to forecast)".into(),
        });
    }
    let mut rows = Vec::new();
    for (family, v) in budget_variants(config) {
        let pl = planned(config, &v);
        let opts = Options {
            draws: 0,
            seed: 0,
            throughput,
            check_all: false,
            fit_n: fit_n(config, &pl),
        };
        let f = forecast(cal, &v, &pl, &ws, &opts);
        rows.push((family, v.label(), f));
    }
    let col = |model: &str, obs: Observable, k: usize| -> Vec<f64> {
        rows.iter()
            .map(|(_, _, f)| opt(best_error(f, model, obs, k)))
            .collect()
    };
    let mut t = Table::new("forecast_budget")
        .with_str(
            "family",
            "",
            "variant family",
            rows.iter().map(|r| r.0.clone()).collect(),
        )
        .and_then(|t| {
            t.with_str(
                "variant",
                "",
                "the change to the preset",
                rows.iter().map(|r| r.1.clone()).collect(),
            )
        })
        .and_then(|t| {
            t.with_f64(
                "core_hours",
                "h",
                "core-hours of the whole campaign",
                rows.iter().map(|r| r.2.core_hours).collect(),
            )
        })
        .map_err(table_err)?;
    for (model, obs, k, name) in [
        ("corrected", Observable::P, 3, "beta_err_corrected_p"),
        (
            "corrected",
            Observable::Sigma,
            3,
            "beta_err_corrected_sigma",
        ),
        ("plain", Observable::P, 3, "beta_err_plain_p"),
        ("corrected", Observable::P, 5, "omega_z_err_corrected_p"),
        (
            "corrected",
            Observable::Sigma,
            5,
            "omega_z_err_corrected_sigma",
        ),
    ] {
        t = t
            .with_f64(
                name,
                "1",
                &format!(
                    "smallest forecast error over the {model} {} windows",
                    obs.name()
                ),
                col(model, obs, k),
            )
            .map_err(table_err)?;
    }
    Ok(t.with_meta(
        "throughput",
        format!("{throughput:e} particle-steps per core-second"),
    )
    .with_meta(
        "steady_check",
        format!(
            "{} of {} calibration runs",
            cal.excluded.not_steady, cal.runs
        ),
    ))
}

fn table_err(e: TableError) -> ForecastFileError {
    ForecastFileError::Setting {
        field: "forecast table".into(),
        reason: e.to_string(),
    }
}

/// The paper's quoted error of quantity `k` (for printing beside forecasts).
#[must_use]
pub fn paper_error(k: usize) -> f64 {
    PAPER_TABLE_I[k].err
}

/// Where a reference θ came from, for printing.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceChoice {
    /// `plain` or `corrected`.
    pub model: &'static str,
    /// Observable.
    pub observable: Observable,
    /// The window of the fit used, or `None` when the calibration's Table I
    /// shape was kept (no usable fit).
    pub window: Option<(f64, f64)>,
}

/// Replaces the calibration's reference shapes with fitted parameter
/// vectors from a directory holding `fits_plain.csv` and `fits_corrected.csv`
/// (a `reports/tables` of a finished campaign): per model and observable the
/// converged row with the most points (corrected: ω/z in (0.02, 5), i.e.
/// resolved). Where none qualifies the Table I shape stays, and says so.
///
/// # Errors
/// A missing file or column, naming it.
pub fn reference_from_fits(
    cal: &Calibration,
    dir: &Path,
) -> Result<(Calibration, Vec<ReferenceChoice>), ForecastFileError> {
    use polars::prelude::*;
    let mut out = cal.clone();
    let mut choices = Vec::new();
    for (model, file, names) in [
        ("plain", "fits_plain.csv", Plain.param_names().to_vec()),
        (
            "corrected",
            "fits_corrected.csv",
            Corrected.param_names().to_vec(),
        ),
    ] {
        let path = dir.join(file);
        let p = path.display().to_string();
        let ferr = |reason: String| ForecastFileError::File {
            path: p.clone(),
            reason,
        };
        let bytes = crate::store::read_bytes(&path).map_err(|e| ferr(e.to_string()))?;
        let df = CsvReadOptions::default()
            .with_has_header(true)
            .with_infer_schema_length(Some(0))
            .into_reader_with_file_handle(std::io::Cursor::new(bytes))
            .finish()
            .map_err(|e| ferr(format!("not a readable CSV: {e}")))?;
        let text = |c: &str| -> Result<Vec<String>, ForecastFileError> {
            let col = df.column(c).map_err(|_| ForecastFileError::MissingColumn {
                path: p.clone(),
                column: c.to_string(),
            })?;
            let s = col.str().map_err(|e| ferr(format!("column `{c}`: {e}")))?;
            Ok(s.iter()
                .map(|v| v.unwrap_or_default().trim().to_string())
                .collect())
        };
        let num = |c: &str| -> Result<Vec<f64>, ForecastFileError> {
            Ok(text(c)?
                .iter()
                .map(|s| s.parse().unwrap_or(f64::NAN))
                .collect())
        };
        let obs = text("observable")?;
        let conv = text("converged")?;
        let npts = num("n_points")?;
        let (g, x) = (num("gdot_max")?, num("x_max")?);
        let mut cols = Vec::new();
        for n in &names {
            cols.push(num(n)?);
        }
        for o in Observable::ALL {
            let best = (0..obs.len())
                .filter(|&i| obs[i] == o.name() && conv[i] == "true")
                .filter(|&i| cols.iter().all(|c| c[i].is_finite()))
                .filter(|&i| model == "plain" || (cols[3][i] > 0.02 && cols[3][i] < 5.0))
                .max_by(|&a, &b| npts[a].total_cmp(&npts[b]).then(b.cmp(&a)));
            let shape = match o {
                Observable::P => &mut out.shape_p,
                Observable::Sigma => &mut out.shape_sigma,
            };
            if let Some(i) = best {
                let theta: Vec<f64> = cols.iter().map(|c| c[i]).collect();
                if model == "plain" {
                    shape.plain = theta;
                } else {
                    shape.corrected = theta;
                }
            }
            choices.push(ReferenceChoice {
                model,
                observable: o,
                window: best.map(|i| (g[i], x[i])),
            });
        }
    }
    Ok((out, choices))
}
