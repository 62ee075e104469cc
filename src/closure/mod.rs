//! `jamming closure`: does Table I recover a known truth, and do its errors
//! cover it?
//!
//! M synthetic campaigns ([`synth`]) are drawn on a preset's own design —
//! the state points, N, strains and seeds its config expands into chains,
//! pooled per state point as the forecast plans them — from the corrected
//! scaling form at the paper's Table I values, each point carrying the
//! error the pipeline would state and drawn with the scatter real data
//! have. Each campaign is analysed by the real stages ([`analyse`]); the
//! pulls of Table I's corrected row and of every fit window against the
//! truth give the bias and the coverage of the stated errors
//! ([`summary`]), beside the forecast's predicted errors and the realised
//! scatter of the estimates ([`output`] writes the tables, the figure and
//! the README of `reports/closure/<design>/`).
//!
//! Campaign k is drawn from a stream seeded by (`seed`, k) alone and the
//! stages are deterministic, so the results are bit-identical for any
//! thread count; campaigns run in parallel on the current rayon pool.

pub mod analyse;
pub mod output;
pub mod rng;
pub mod summary;
pub mod synth;

use std::collections::BTreeMap;

use rayon::prelude::*;

use crate::analysis::average::Observable;
use crate::analysis::fit::row::Estimate;
use crate::analysis::forecast::ForecastWindow;
use crate::analysis::table1::Param;
use crate::forecast::{self as fc, Calibration, Forecast, Variant};
use crate::pipeline::config::Config;
use crate::pipeline::stages::StageError;
use crate::store::{StoreError, TableError};

pub use analyse::Estimates;
pub use summary::PullStats;
pub use synth::{Noise, SynthPoint, Truth};

/// Default campaigns (the binomial error of a 1σ coverage is then 0.047).
pub const DEFAULT_CAMPAIGNS: usize = 100;
/// Default scatter/blocking ratio, measured in the campaign's own
/// conditions (chained steady starts, laptop strains): the physics
/// controls' three-seed points give 1.12 for p and 1.06 for σ (median),
/// the laptop's three-seed points 1.13 and 1.01. (The earlier 1.33 was
/// the 8-seed validation runs from random starts at strain 2.)
pub const DEFAULT_SCATTER_RATIO: f64 = 1.1;

/// Why a closure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ClosureError {
    /// An option or design that cannot be used (bad input).
    #[error("closure setting `{field}`: {reason}")]
    Setting {
        /// The option or input.
        field: String,
        /// Why.
        reason: String,
    },
    /// A stage failed on a synthetic campaign.
    #[error("analysis of a synthetic campaign: {0}")]
    Stage(#[from] StageError),
    /// A table could not be built or read.
    #[error("{what}: {source}")]
    Table {
        /// Which table.
        what: String,
        /// The error.
        #[source]
        source: TableError,
    },
    /// A stage's output is missing (a DAG bug).
    #[error("stage `{0}` did not run")]
    Missing(String),
    /// The forecast (noise model, design) failed.
    #[error("forecast: {0}")]
    Forecast(#[from] fc::ForecastFileError),
    /// Writing the outputs failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A figure could not be drawn.
    #[error("figure {name}: {reason}")]
    Figure {
        /// The figure.
        name: String,
        /// Why.
        reason: String,
    },
}

fn setting(field: &str, reason: impl Into<String>) -> ClosureError {
    ClosureError::Setting {
        field: field.into(),
        reason: reason.into(),
    }
}

/// How many campaigns, from which seed, with which noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Campaigns M.
    pub campaigns: usize,
    /// Seed of campaign k's stream (with k).
    pub seed: u64,
    /// The noise.
    pub noise: Noise,
}

/// A preset's design at the truth: the synthetic points, the fit windows and
/// the forecast's predicted errors of every window.
#[derive(Debug, Clone)]
pub struct Design {
    /// The preset (the directory name under `reports/closure/`).
    pub preset: String,
    /// The truth.
    pub truth: Truth,
    /// Every planned state point with its true values and stated errors.
    pub points: Vec<SynthPoint>,
    /// Runs the preset plans (chains × γ̇), pooled into `points`.
    pub runs: usize,
    /// The N the scaling fits use.
    pub fit_n: u64,
    /// The fit windows of `[fits]`.
    pub windows: Vec<ForecastWindow>,
    /// The closure widening the preset's Table I already applies
    /// ([`Param::ALL`] order, 1 where none): the campaigns' total errors
    /// carry it, so a widening measured here is on top of it.
    pub applied_widen: [f64; 7],
    /// The forecast (Fisher errors at the truth) of every window and model.
    pub forecast: Forecast,
}

impl Design {
    /// Median stated/blocking error ratio of p and σ over the points: the
    /// factor the averages stage's error rule puts on a blocking error.
    #[must_use]
    pub fn stated_over_blocking(&self) -> (f64, f64) {
        use crate::analysis::stats::median;
        (
            median(self.points.iter().map(|p| p.p_err / p.p_blocking)),
            median(self.points.iter().map(|p| p.sigma_err / p.sigma_blocking)),
        )
    }
}

/// The `closure_widen` of the preset's `[table1]` settings.
fn applied_widen(config: &Config) -> [f64; 7] {
    config
        .stages()
        .into_iter()
        .find(|(st, _)| st.name() == crate::pipeline::stages::names::TABLE1)
        .and_then(|(_, s)| {
            s.get::<crate::pipeline::stages::table1::Settings>()
                .map(|t| t.widen())
        })
        .unwrap_or(crate::analysis::table1::NO_WIDEN)
}

impl Design {
    /// The design of `config` with the truth and noise model of `cal`.
    ///
    /// # Errors
    /// A preset with no planned simulations (an import), a calibration
    /// whose exponents are not the paper's Table I values, or windows the
    /// forecast cannot read.
    pub fn new(config: &Config, cal: &Calibration) -> Result<Design, ClosureError> {
        if config.chains.is_empty() {
            return Err(setting(
                "preset",
                format!(
                    "`{}` plans no simulations (a [source] import?): the closure needs a design",
                    config.preset
                ),
            ));
        }
        let paper = crate::analysis::paper::BAGNOLDIAN;
        let e = cal.exponents;
        // φ_J, q, 1/zν, ω/z are Table I's columns 0, 1, 2, 5.
        for (k, col) in [0usize, 1, 2, 5].into_iter().enumerate() {
            if e[k].to_bits() != paper[col].value.to_bits() {
                return Err(setting(
                    "calibration",
                    format!(
                        "its reference exponents {e:?} are not the paper's Table I values (φ_J, q, 1/zν, ω/z)"
                    ),
                ));
            }
        }
        let truth = Truth::new(
            cal.shape_p.corrected.clone(),
            cal.shape_sigma.corrected.clone(),
        )
        .map_err(|r| setting("calibration", r))?;
        let variant = Variant::default();
        let planned = fc::planned(config, &variant);
        let windows = fc::windows(config)?;
        let fit_n = fc::fit_n(config, &planned);
        let forecast = fc::forecast(
            cal,
            &variant,
            &planned,
            &windows,
            &fc::Options {
                draws: 0,
                seed: 0,
                throughput: config.cost.particle_steps_per_core_second,
                check_all: false,
                fit_n,
            },
        );
        let points = synth::points(&truth, &forecast.points);
        Ok(Design {
            preset: config.preset.clone(),
            truth,
            points,
            runs: config.chains.iter().map(|c| c.runs.len()).sum(),
            fit_n,
            windows,
            forecast,
            applied_widen: applied_widen(config),
        })
    }

    /// The forecast's error of quantity `param` for one window (NaN where
    /// it has none).
    #[must_use]
    pub fn forecast_err(
        &self,
        model: &str,
        observable: &str,
        gdot_max: f64,
        x_max: f64,
        param: Param,
    ) -> f64 {
        self.forecast
            .windows
            .iter()
            .find(|w| {
                w.model == model
                    && w.observable.name() == observable
                    && w.window.gdot_max.to_bits() == gdot_max.to_bits()
                    && w.window.x_max.to_bits() == x_max.to_bits()
            })
            .and_then(|w| w.errors[param as usize])
            .unwrap_or(f64::NAN)
    }

    /// The forecast's statistical error for Table I's corrected row, by
    /// the stage's own pooling of the grid's corrected windows
    /// ([`crate::forecast::tables::table1_rule_error`]).
    #[must_use]
    pub fn forecast_table1_err(&self, param: Param) -> f64 {
        crate::forecast::tables::table1_rule_error(&self.forecast, param as usize)
            .unwrap_or(f64::NAN)
    }
}

/// Draws and analyses campaigns 0…M−1, in parallel, results in campaign
/// order.
///
/// # Errors
/// Bad settings, or the first stage failure.
pub fn run(
    config: &Config,
    design: &Design,
    settings: &Settings,
) -> Result<Vec<Estimates>, ClosureError> {
    settings.noise.check().map_err(|r| setting("noise", r))?;
    if settings.campaigns == 0 {
        return Err(setting("campaigns", "must be at least 1"));
    }
    (0..settings.campaigns as u64)
        .into_par_iter()
        .map(|k| {
            let rows = synth::draw(&design.points, &settings.noise, settings.seed, k);
            let mut e = analyse::analyse(config, &rows)?;
            truth_chi2(design, &rows, &mut e);
            Ok(e)
        })
        .collect()
}

/// Fills each corrected window's χ² of the truth (see
/// [`analyse::WindowEstimate::truth_chi2`]).
fn truth_chi2(design: &Design, rows: &[crate::analysis::average::Average], e: &mut Estimates) {
    use crate::analysis::fit::model::{Corrected, DataPoint, ScalingModel};
    use crate::analysis::forecast::fisher::window_points;
    let at_n: Vec<_> = rows
        .iter()
        .filter(|a| a.n == design.fit_n)
        .copied()
        .collect();
    let mut g = vec![0.0; Corrected.n_params()];
    for w in e.windows.iter_mut().filter(|w| w.model == "corrected") {
        let Some(obs) = Observable::ALL
            .into_iter()
            .find(|o| o.name() == w.observable)
        else {
            continue;
        };
        let Some(win) = design.windows.iter().find(|d| {
            d.gdot_max.to_bits() == w.gdot_max.to_bits() && d.x_max.to_bits() == w.x_max.to_bits()
        }) else {
            continue;
        };
        let theta = match obs {
            Observable::P => &design.truth.p,
            Observable::Sigma => &design.truth.sigma,
        };
        let pts = window_points(
            &Corrected,
            theta,
            &DataPoint::from_averages(&at_n, obs),
            win,
        );
        w.truth_points = pts.len() as u64;
        w.truth_chi2 = pts
            .iter()
            .map(|d| ((d.y - Corrected.eval(theta, d.phi, d.gdot, &mut g)) / d.err).powi(2))
            .sum();
    }
}

/// One row of the closure table: a quantity of Table I's row or of one fit
/// window, its truth, forecast error and statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// `table1` (Table I's statistical errors), `table1_tot` (its total
    /// errors, statistical and systematic), `window` (fits with verdict
    /// `ok`) or `window_any` (corrected fits with numbers, whatever their
    /// verdict: what the verdicts' selection does to the bias).
    pub scope: &'static str,
    /// `corrected` or `plain`.
    pub model: &'static str,
    /// `p`, `sigma`, or `p+sigma` (Table I pools both).
    pub observable: String,
    /// γ̇_max (NaN for Table I).
    pub gdot_max: f64,
    /// x_max (NaN for Table I).
    pub x_max: f64,
    /// The quantity.
    pub param: Param,
    /// Its true value.
    pub truth: f64,
    /// The forecast's predicted error.
    pub forecast_err: f64,
    /// Bias and coverage over the campaigns with a result.
    pub stats: PullStats,
    /// Mean number of points the fits with a result selected (NaN for
    /// Table I) …
    pub mean_points: f64,
    /// … and the number the truth's x selects, as the forecast counts them.
    pub forecast_points: f64,
    /// Fraction of the windows with a result that selected the truth's
    /// point count and still ended with a χ² above the truth's on those
    /// points: fits stopped at a local minimum (corrected windows; NaN
    /// otherwise).
    pub local_min: f64,
}

/// The quantities a model has: the plain form has no ω/z (nor ων).
fn params_of(model: &str) -> &'static [Param] {
    if model == "plain" {
        &Param::ALL[..5]
    } else {
        &Param::ALL
    }
}

/// The closure table: Table I's corrected row (campaigns whose row is `ok`
/// or `provisional`) with its statistical and with its total errors; then
/// every window of the corrected and the plain fits (campaigns whose window
/// verdict is `ok`), observable-major, γ̇_max falling, x_max rising; then
/// the corrected windows again over every fit with numbers, whatever its
/// verdict.
#[must_use]
pub fn summarise(design: &Design, campaigns: &[Estimates]) -> Vec<Row> {
    let truth = &design.truth.values;
    let mut rows = Vec::new();
    for (scope, total) in [("table1", false), ("table1_tot", true)] {
        for &param in &Param::ALL {
            let est: Vec<Estimate> = campaigns
                .iter()
                .filter(|c| table1_has_result(&c.table1.status))
                .map(|c| {
                    if total {
                        c.table1.total[param as usize]
                    } else {
                        c.table1.values[param as usize]
                    }
                })
                .collect();
            rows.push(Row {
                scope,
                model: "corrected",
                observable: "p+sigma".into(),
                gdot_max: f64::NAN,
                x_max: f64::NAN,
                param,
                truth: truth[param as usize],
                forecast_err: design.forecast_table1_err(param),
                stats: summary::pull_stats(&est, truth[param as usize]),
                mean_points: f64::NAN,
                forecast_points: f64::NAN,
                local_min: f64::NAN,
            });
        }
    }
    for (scope, model) in [
        ("window", "corrected"),
        ("window", "plain"),
        ("window_any", "corrected"),
    ] {
        let any = scope == "window_any";
        for obs in Observable::ALL {
            let mut gs: Vec<f64> = design.windows.iter().map(|w| w.gdot_max).collect();
            gs.sort_by(|a, b| b.total_cmp(a));
            gs.dedup_by(|a, b| a.to_bits() == b.to_bits());
            let mut xs: Vec<f64> = design.windows.iter().map(|w| w.x_max).collect();
            xs.sort_by(f64::total_cmp);
            xs.dedup_by(|a, b| a.to_bits() == b.to_bits());
            for &g in &gs {
                for &x in &xs {
                    let ok: Vec<&analyse::WindowEstimate> = campaigns
                        .iter()
                        .filter_map(|c| {
                            c.windows.iter().find(|w| {
                                w.model == model
                                    && w.observable == obs.name()
                                    && w.gdot_max.to_bits() == g.to_bits()
                                    && w.x_max.to_bits() == x.to_bits()
                                    && (any || w.verdict == "ok")
                            })
                        })
                        .collect();
                    let n_ok = ok.len() as f64;
                    let mean_points = ok.iter().map(|w| w.n_points as f64).sum::<f64>() / n_ok;
                    let forecast_points = design
                        .forecast
                        .windows
                        .iter()
                        .find(|f| {
                            f.model == model
                                && f.observable == obs
                                && f.window.gdot_max.to_bits() == g.to_bits()
                                && f.window.x_max.to_bits() == x.to_bits()
                        })
                        .map_or(f64::NAN, |f| f.n_points as f64);
                    let same: Vec<&&analyse::WindowEstimate> = ok
                        .iter()
                        .filter(|w| w.truth_points > 0 && w.truth_points == w.n_points)
                        .collect();
                    // A relative margin of 1e-9 keeps a fit that reached the
                    // truth's χ² to rounding from counting as stuck.
                    let local_min = if model == "corrected" && !same.is_empty() {
                        same.iter()
                            .filter(|w| w.chi2 > w.truth_chi2 * (1.0 + 1e-9))
                            .count() as f64
                            / same.len() as f64
                    } else {
                        f64::NAN
                    };
                    for &param in params_of(model) {
                        let est: Vec<Estimate> =
                            ok.iter().map(|w| w.values[param as usize]).collect();
                        rows.push(Row {
                            scope,
                            model,
                            observable: obs.name().into(),
                            gdot_max: g,
                            x_max: x,
                            param,
                            truth: truth[param as usize],
                            forecast_err: design.forecast_err(model, obs.name(), g, x, param),
                            stats: summary::pull_stats(&est, truth[param as usize]),
                            mean_points,
                            forecast_points,
                            local_min,
                        });
                    }
                }
            }
        }
    }
    rows
}

/// Table I's corrected row is a result when `ok` or `provisional` (the
/// fallback over the smallest-γ̇_max windows when none is judged stable:
/// what Table I prints).
#[must_use]
pub fn table1_has_result(status: &str) -> bool {
    status == "ok" || status == "provisional"
}

/// How often each Table I status occurred.
#[must_use]
pub fn status_counts(campaigns: &[Estimates]) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for c in campaigns {
        *m.entry(c.table1.status.clone()).or_insert(0) += 1;
    }
    m
}
